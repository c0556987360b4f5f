//! `kestrel mti-emulator`: an Xsens MTi on a pseudo-terminal, so that the rig's
//! serial backend and the HILS topology fly in CI with every box in software.
//!
//! It opens a pty (`kestrel_xsens::pty`), names its slave (and, with `--link PATH`, a
//! symlink to it at PATH, removed on exit by that exact path), and speaks XBus on the
//! master like the device. With `--socket PATH` it serves a Unix stream socket at PATH
//! instead (one host at a time; removed on exit by that exact path), which the serial
//! driver connects to like a port: no kernel worker between the device's write and the
//! host's wake-up, which a pty has (`kestrel_xsens::serial`). Either way: [`EmulatedMti`] answers the host's configuration and, in
//! measurement state, streams MTData2 at its 400 Hz base rate (decimated as the host
//! configured), paced by absolute sleeps. What it reports:
//!
//! * `--rig`: the paper's ball-joint rig in software ([`BallJointRig`]: the rotation of
//!   eq. (1) with the scenario's truth parameters, motor lag, d(t), ±40° roll and pitch,
//!   free yaw), driven by ctrl/actuator of the instance it joins — as `kestrel echo`
//!   does, a tool's observer — integrated at 2 kHz; on the `realistic` profile the
//!   reading carries the `[imu]` noise and bias, as a real MTi's does. It joins the
//!   instance once `kestrel up` has created it, starts the rig at rest on the
//!   launcher's start (t = 0 at its t0), and leaves it on the stop, so the launcher
//!   can clean the instance up; then it waits for the next run.
//! * otherwise a fixed attitude (`--attitude-deg`), for tests.
//!
//! Faults for tests, counted on the run's clock with `--rig` (the tick time of the
//! newest ctrl/actuator command, so neither the start lead nor this process running
//! late moves them) or from the emulator's start otherwise:
//! `--garbage-every N` (line noise before every Nth frame), `--corrupt-every N` (a bad
//! checksum), `--split-every N` (the frame in pieces, 0.5 ms apart), `--stop-after-s S`
//! (measuring but silent) and `--close-after-s S` (the master closes: an unplug).
//!
//! A 2 kHz loop of absolute sleeps, at normal priority unless `--priority` asks for
//! SCHED_FIFO (then memory locked too): a real device keeps its clock whatever the
//! host's load, and a starved emulator shows up as a late IMU, not as a fault of ours.

use kestrel_common::config::{Config, Mode, Profile};
use kestrel_common::samples::{ActuatorCommand, RigState, RunCommand, RunControl};
use kestrel_common::topology;
use kestrel_plant::BallJointRig;
use kestrel_rig::xsens::{mount_of, truth_of};
use kestrel_rig::EmulatedImu;
use kestrel_runtime::ipc::{Bus, Sub};
use kestrel_runtime::rt;
use kestrel_xsens::device::{EmulatedMti, EmulatorStats, Mode as DeviceMode, TruthSample, DEFAULT_BASE_RATE_HZ};
use kestrel_xsens::mount::Mount;
use kestrel_xsens::pty::{open_pty, Pty};
use std::collections::VecDeque;
use std::io::Write;
use std::os::fd::AsRawFd;
use std::path::PathBuf;

/// The device id it reports (an MTi-300's id range).
pub const DEVICE_ID: u32 = 0x0370_03F8;
/// Physics steps per device base-rate tick: 2 kHz against 400 Hz.
const STEPS_PER_DEVICE_TICK: u64 = 5;
/// Line noise with no preamble in it (as a wrong baud rate or EMI would give).
const NOISE: &[u8] = &[0x00, 0x11, 0x22, 0x33, 0xFF, 0x44, 0x55, 0x66, 0x77, 0x88, 0x99, 0xAB, 0xFF];

#[derive(Debug, Clone)]
pub struct EmulatorOptions {
    /// The scenario: `rig.mount_deg` (how the emulated MTi sits on the body) and, with
    /// `--rig`, the plant's truth and `[imu]`.
    pub config: PathBuf,
    pub rig: bool,
    pub instance: Option<String>,
    pub link: Option<PathBuf>,
    /// Serve a Unix stream socket here instead of a pty.
    pub socket: Option<PathBuf>,
    pub attitude_deg: [f64; 3],
    pub garbage_every: Option<u64>,
    pub corrupt_every: Option<u64>,
    pub split_every: Option<u64>,
    pub stop_after_s: Option<f64>,
    pub close_after_s: Option<f64>,
    /// End after this long (s); None: until SIGTERM/SIGINT.
    pub duration_s: Option<f64>,
    /// SCHED_FIFO priority of the device loop; None: normal priority.
    pub priority: Option<i32>,
}

/// What the emulator did, printed at its end.
#[derive(Debug, Clone, Copy, Default)]
pub struct EmulatorReport {
    pub device: EmulatorStats,
    pub runs: u64,
    pub bytes_dropped: u64,
    pub actuators: u64,
    /// |η − η_d| max per axis over the last run's window (t ≥ run.window_start_s),
    /// the rig's true attitude against what the attitude loop tracked (the η_d each
    /// ctrl/actuator carries), deg: the attitude error without the sensor's noise.
    pub truth_err_max_deg: [f64; 3],
    /// Commands that went into it.
    pub truth_err_samples: u64,
}

/// Where the rig's commands come from: the instance, once it flies.
enum Link {
    /// No run of the instance yet (or the last one is over and cleaned up).
    Waiting,
    // The bus last: the observers are dropped before the node they live on.
    Joined { actuator: Sub<ActuatorCommand>, control: Sub<RunControl>, _bus: Bus },
    /// The run stopped; we left; the instance is not yet cleaned up.
    Left,
}

struct Writer {
    pending: VecDeque<(Vec<u8>, bool)>,
    dropped: u64,
}

impl Writer {
    /// Writes what is pending, stopping after a piece marked as a pause (a split
    /// frame's pieces go out one physics step apart). A full line drops bytes, as a
    /// UART nobody reads does, and so does no host on the socket; it never blocks the
    /// emulator.
    fn flush(&mut self, fd: Option<i32>, socket: bool) {
        while let Some((bytes, pause)) = self.pending.pop_front() {
            let Some(fd) = fd else {
                self.dropped += bytes.len() as u64;
                continue;
            };
            let mut off = 0;
            while off < bytes.len() {
                let rest = &bytes[off..];
                // SAFETY: a valid fd and a buffer valid for its length. A socket whose
                // host left answers EPIPE, never SIGPIPE (MSG_NOSIGNAL).
                let n = unsafe {
                    if socket {
                        libc::send(fd, rest.as_ptr().cast(), rest.len(), libc::MSG_NOSIGNAL)
                    } else {
                        libc::write(fd, rest.as_ptr().cast(), rest.len())
                    }
                };
                if n > 0 {
                    off += n as usize;
                    continue;
                }
                let e = std::io::Error::last_os_error();
                if n < 0 && e.kind() == std::io::ErrorKind::Interrupted {
                    continue;
                }
                self.dropped += (bytes.len() - off) as u64;
                break;
            }
            if pause {
                return;
            }
        }
    }
}

/// Non-blocking read of what the host wrote: `None` when the host closed its end.
fn read_host(fd: i32, buf: &mut [u8]) -> Option<usize> {
    loop {
        // SAFETY: a valid fd and a buffer valid for its length.
        let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
        if n > 0 {
            return Some(n as usize);
        }
        if n == 0 {
            return None;
        }
        match std::io::Error::last_os_error().kind() {
            std::io::ErrorKind::Interrupted => continue,
            std::io::ErrorKind::WouldBlock => return Some(0),
            _ => return None,
        }
    }
}

/// Binds a Unix stream socket at `p`. A socket file already there that nobody accepts
/// on (an emulator killed before it could remove it) is removed first, so that a kill
/// never stops the next start; one that a live emulator serves is left alone.
fn bind_socket(p: &std::path::Path) -> std::io::Result<std::os::unix::net::UnixListener> {
    use std::os::unix::fs::FileTypeExt;
    use std::os::unix::net::{UnixListener, UnixStream};
    match UnixListener::bind(p) {
        Err(e) if e.kind() == std::io::ErrorKind::AddrInUse => {
            let stale = std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_socket())
                && UnixStream::connect(p).is_err_and(|c| c.kind() == std::io::ErrorKind::ConnectionRefused);
            if !stale {
                return Err(e);
            }
            std::fs::remove_file(p)?;
            UnixListener::bind(p)
        }
        r => r,
    }
}

/// The device's end of the line to the host.
enum Line {
    /// The pty's master. The pair keeps its own slave open (never released), so the
    /// master never reads EIO between two hosts (the preflight's open, then the rig
    /// service's).
    Pty(Pty),
    /// A Unix stream socket served at `path`: one host at a time, the next accepted
    /// when it leaves (the preflight's connection, then the rig service's). The
    /// socket file is removed by that exact path on drop.
    Socket { listener: std::os::unix::net::UnixListener, host: Option<std::os::unix::net::UnixStream>, path: PathBuf },
}

impl Line {
    /// The fd to write the device's bytes to, if a host is there.
    fn host_fd(&mut self) -> Option<i32> {
        match self {
            Line::Pty(p) => Some(p.master.as_raw_fd()),
            Line::Socket { listener, host, .. } => {
                if host.is_none() {
                    if let Ok((s, _)) = listener.accept() {
                        if s.set_nonblocking(true).is_ok() {
                            *host = Some(s);
                        }
                    }
                }
                host.as_ref().map(|s| s.as_raw_fd())
            }
        }
    }

    /// What the host wrote since the last call (nothing when no host is there).
    fn read(&mut self, buf: &mut [u8]) -> usize {
        let Some(fd) = self.host_fd() else { return 0 };
        match (read_host(fd, buf), self) {
            (Some(n), _) => n,
            // The host closed its end: the next one is accepted later.
            (None, Line::Socket { host, .. }) => {
                *host = None;
                0
            }
            (None, Line::Pty(_)) => 0,
        }
    }
}

impl Drop for Line {
    fn drop(&mut self) {
        if let Line::Socket { listener, path, .. } = self {
            // Ours only: the socket at `path` is still the one we bound.
            use std::os::unix::fs::MetadataExt;
            let ours = listener.as_raw_fd();
            // SAFETY: fstat on our own listening fd into plain data.
            let mut st: libc::stat = unsafe { std::mem::zeroed() };
            if unsafe { libc::fstat(ours, &mut st) } == 0
                && std::fs::symlink_metadata(&*path).is_ok_and(|m| m.ino() == st.st_ino && m.dev() == st.st_dev)
            {
                let _ = std::fs::remove_file(&*path);
            }
        }
    }
}

fn set_nonblocking(fd: i32) -> std::io::Result<()> {
    // SAFETY: valid fd; F_GETFL/F_SETFL with flag values.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// The symlink `--link` made, removed by its exact path if it still points at our pty.
struct LinkFile {
    path: PathBuf,
    target: String,
}

impl Drop for LinkFile {
    fn drop(&mut self) {
        if std::fs::read_link(&self.path).is_ok_and(|t| t.as_os_str() == self.target.as_str()) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// The attitude source.
enum Source {
    Fixed { eta: [f64; 3] },
    Rig { rig: Box<BallJointRig>, imu: EmulatedImu, noisy: bool, cmd: ActuatorCommand, running: bool },
}

/// Runs the emulator until a signal, `--duration-s`, or the unplug. Errors are bad
/// input (exit 2) or a failure to set up (exit 1), told apart by the caller.
pub fn run(opts: &EmulatorOptions, cfg: &Config) -> Result<EmulatorReport, crate::CliError> {
    validate(opts)?;
    rt::install_termination_handler();
    let (mut line, _link, named) = open_line(opts)?;
    {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "mti-emulator: MTi {DEVICE_ID:#010x} on {named}");
        let _ = out.flush();
    }
    if let Some(p) = opts.priority {
        let got = rt::apply(&rt::SchedRequest { cpu: None, fifo_priority: Some(p), mlockall: true, prefault_stack_bytes: 64 * 1024 });
        for problem in &got.problems {
            eprintln!("mti-emulator: {problem} (the device loop runs at normal priority)");
        }
    }
    let mut emu = Emulator::new(opts, cfg);
    let mut link = Link::Waiting;
    let mut buf = [0u8; 1024];
    let mut j: u64 = 0;
    loop {
        let t = emu.start + j * emu.step_ns;
        rt::sleep_until_ns(t);
        if rt::termination_requested() || opts.duration_s.is_some_and(|d| (t - emu.start) as f64 * 1e-9 >= d) {
            break;
        }
        if emu.timed_faults(t) {
            break;
        }
        let n = line.read(&mut buf);
        if n > 0 {
            emu.dev.receive(&buf[..n]);
        }
        emu.follow_instance(&mut link, t, j);
        // Physics: the rig moves from the run's t0 on, with the newest command held.
        if let Source::Rig { rig, running: true, cmd, .. } = &mut emu.source {
            if emu.fault_t0.is_some_and(|t0| t >= t0) {
                rig.step(cmd);
            }
        }
        emu.queue_device_writes(j);
        let socket = matches!(line, Line::Socket { .. });
        emu.writer.flush(line.host_fd(), socket);
        j += 1;
    }
    // Leave the instance (so that it can be cleaned up), and clean it if we are last.
    let was_joined = matches!(link, Link::Joined { .. } | Link::Left);
    drop(link);
    if let (true, Some(inst)) = (was_joined, &opts.instance) {
        Bus::remove_stale(inst);
    }
    let mut report = emu.report;
    report.device = emu.dev.stats();
    report.bytes_dropped = emu.writer.dropped;
    drop(line);
    Ok(report)
}

/// The checks on the arguments that need no device: bad input, exit 2.
fn validate(opts: &EmulatorOptions) -> Result<(), crate::CliError> {
    use crate::CliError;
    if opts.rig && opts.instance.is_none() {
        return Err(CliError::Input("--rig needs --instance NAME: the instance whose ctrl/actuator drives the rig".into()));
    }
    if let Some(i) = &opts.instance {
        if !kestrel_runtime::ipc::valid_instance(i) {
            return Err(CliError::Input(format!("argument `--instance {i}`: use 1..32 of [A-Za-z0-9-]")));
        }
    }
    for (flag, v) in [("--garbage-every", opts.garbage_every), ("--corrupt-every", opts.corrupt_every), ("--split-every", opts.split_every)] {
        if v == Some(0) {
            return Err(CliError::Input(format!("argument `{flag} 0`: must be ≥ 1")));
        }
    }
    Ok(())
}

/// Opens the device's end of the line (the socket, or a pty and its `--link`), and
/// names it for the banner.
fn open_line(opts: &EmulatorOptions) -> Result<(Line, Option<LinkFile>, String), crate::CliError> {
    use crate::CliError;
    Ok(match &opts.socket {
        Some(p) => {
            let bad = |e: std::io::Error| CliError::Input(format!("argument `--socket {}`: cannot serve it: {e}", p.display()));
            let listener = bind_socket(p).map_err(bad)?;
            listener.set_nonblocking(true).map_err(bad)?;
            (Line::Socket { listener, host: None, path: p.clone() }, None, format!("socket {}", p.display()))
        }
        None => {
            let pty: Pty = open_pty().map_err(|e| CliError::Failed(format!("cannot open a pty: {e}")))?;
            set_nonblocking(pty.master.as_raw_fd()).map_err(|e| CliError::Failed(format!("pty: {e}")))?;
            let link = match &opts.link {
                Some(p) => {
                    std::os::unix::fs::symlink(&pty.slave_path, p)
                        .map_err(|e| CliError::Input(format!("argument `--link {}`: cannot create it: {e}", p.display())))?;
                    Some(LinkFile { path: p.clone(), target: pty.slave_path.clone() })
                }
                None => None,
            };
            let link_s = opts.link.as_ref().map(|p| format!(" (link {})", p.display())).unwrap_or_default();
            let named = format!("{}{link_s}", pty.slave_path);
            (Line::Pty(pty), link, named)
        }
    })
}

/// The device loop's state, carried from one physics step to the next.
struct Emulator<'a> {
    opts: &'a EmulatorOptions,
    cfg: &'a Config,
    mount: Mount,
    dev: EmulatedMti,
    step_ns: u64,
    source: Source,
    writer: Writer,
    report: EmulatorReport,
    start: u64,
    /// The rig moves from the run's t0 (wall clock) on.
    fault_t0: Option<u64>,
    /// Faults count on the run's own clock with --rig: the newest actuator command's
    /// tick time, so a start lead or this process running late on a loaded machine
    /// never moves a fault off its tick. Without --rig, from our start.
    run_ns: Option<u64>,
    /// `--stop-after-s` has silenced the device.
    stopped: bool,
}

impl<'a> Emulator<'a> {
    fn new(opts: &'a EmulatorOptions, cfg: &'a Config) -> Self {
        let mount: Mount = mount_of(&cfg.rig);
        let dev = EmulatedMti::new(DEVICE_ID);
        let step_ns = 1_000_000_000 / (u64::from(DEFAULT_BASE_RATE_HZ) * STEPS_PER_DEVICE_TICK);
        let source = if opts.rig {
            Source::Rig {
                rig: Box::new(BallJointRig::from_config(cfg, step_ns)),
                imu: EmulatedImu::from_config(cfg),
                noisy: cfg.plant.profile == Profile::Realistic,
                cmd: ActuatorCommand::default(),
                running: false,
            }
        } else {
            Source::Fixed { eta: opts.attitude_deg.map(f64::to_radians) }
        };
        let writer = Writer { pending: VecDeque::new(), dropped: 0 };
        let start = rt::mono_now_ns();
        let fault_t0 = if opts.rig { None } else { Some(start) };
        Emulator { opts, cfg, mount, dev, step_ns, source, writer, report: EmulatorReport::default(), start, fault_t0, run_ns: None, stopped: false }
    }

    /// Applies `--stop-after-s` once its time has come; true when `--close-after-s`
    /// has (the unplug: the loop ends).
    fn timed_faults(&mut self, t: u64) -> bool {
        let opts = self.opts;
        let since_fault_t0 = if opts.rig {
            self.run_ns.map(|ns| ns as f64 * 1e-9)
        } else {
            Some((t - self.start) as f64 * 1e-9)
        };
        if let Some(s) = opts.close_after_s.zip(since_fault_t0).filter(|(c, s)| s >= c).map(|(_, s)| s) {
            eprintln!("mti-emulator: unplugged (the line closes) {s:.3} s after the start");
            return true;
        }
        if let Some(s) = opts.stop_after_s.zip(since_fault_t0).filter(|(c, s)| !self.stopped && s >= c).map(|(_, s)| s) {
            self.dev.stop_streaming();
            self.stopped = true;
            let wall = self.fault_t0.map_or(0.0, |t0| rt::mono_now_ns().saturating_sub(t0) as f64 * 1e-9);
            eprintln!(
                "mti-emulator: stopped streaming (still in measurement state) at run time {s:.3} s, {wall:.3} s of wall clock after t0"
            );
        }
        false
    }

    /// The instance: join it once it flies, follow its start and stop.
    fn follow_instance(&mut self, link: &mut Link, t: u64, j: u64) {
        let (Some(inst), Source::Rig { .. }) = (&self.opts.instance, &self.source) else { return };
        let poll_bus = j % 40 == 0; // every 20 ms
        match link {
            Link::Waiting if poll_bus => {
                if let Some(l) = join(inst) {
                    *link = l;
                }
            }
            Link::Left if poll_bus => {
                // Back to waiting once every process of that run is gone and its
                // files are removed (ours are the last: we have left).
                if Bus::remove_stale(inst) {
                    *link = Link::Waiting;
                }
            }
            Link::Joined { actuator, control, .. } => {
                let leave = self.take_run_control(control, t);
                self.take_actuator_commands(actuator);
                if leave {
                    if let Source::Rig { cmd, running, .. } = &mut self.source {
                        *running = false;
                        *cmd = ActuatorCommand::default();
                    }
                    *link = Link::Left;
                }
            }
            _ => {}
        }
    }

    /// The launcher's start and stop: a start sets the rig at rest at t = 0 of the
    /// run, as the plant starts. True when the run stopped (time to leave).
    fn take_run_control(&mut self, control: &Sub<RunControl>, t: u64) -> bool {
        let Source::Rig { rig, imu, cmd, running, .. } = &mut self.source else { return false };
        let mut leave = false;
        while let Ok(Some(c)) = control.try_recv() {
            if c.command == RunCommand::Start as u32 && !*running {
                self.report.truth_err_max_deg = [0.0; 3];
                self.report.truth_err_samples = 0;
                **rig = BallJointRig::from_config(self.cfg, self.step_ns);
                *imu = EmulatedImu::from_config(self.cfg);
                *cmd = ActuatorCommand::default();
                *running = true;
                self.report.runs += 1;
                self.fault_t0 = Some(if c.t0_mono_ns != 0 { c.t0_mono_ns } else { t });
                self.run_ns = Some(0);
            } else if c.command == RunCommand::Stop as u32 {
                leave = true;
            }
        }
        leave
    }

    /// The attitude loop's commands: the newest is held for the physics, and while a
    /// run flies they move the run's clock and, in its window, the truth error.
    fn take_actuator_commands(&mut self, actuator: &Sub<ActuatorCommand>) {
        let Source::Rig { rig, cmd, running, .. } = &mut self.source else { return };
        while let Ok(Some(a)) = actuator.try_recv() {
            if *running {
                self.run_ns = Some(a.header.stamp_ns);
                if a.header.stamp_ns as f64 * 1e-9 >= self.cfg.run.window_start_s {
                    self.report.record_truth_err(rig.eta(), a.eta_d_rad);
                }
            }
            *cmd = a;
            self.report.actuators += 1;
        }
    }

    /// Queues what the device writes this step: on a base-rate tick its measurement
    /// (with the frame faults due), otherwise its replies to the host, at once.
    fn queue_device_writes(&mut self, j: u64) {
        if j % STEPS_PER_DEVICE_TICK != 0 {
            while let Some(w) = self.dev.pop_write() {
                self.writer.pending.push_back((w, false));
            }
            return;
        }
        self.inject_frame_faults();
        let truth = self.truth();
        let dev = &mut self.dev;
        let before = dev.queued_writes();
        dev.tick(&truth);
        let pieces = dev.queued_writes() - before;
        let mut i = 0;
        while let Some(w) = dev.pop_write() {
            i += 1;
            // The pieces of a split frame (the last `pieces` writes) pause between.
            let pause = pieces > 1 && i > before && i < before + pieces;
            self.writer.pending.push_back((w, pause));
        }
    }

    /// `--garbage-every`, `--corrupt-every` and `--split-every` on the next frame.
    fn inject_frame_faults(&mut self) {
        let frame_no = self.dev.stats().mtdata2_frames + 1;
        if self.dev.mode() == DeviceMode::Measurement && !self.stopped {
            let every = |n: Option<u64>| n.is_some_and(|n| frame_no % n == 0);
            if every(self.opts.garbage_every) {
                self.dev.inject_garbage(NOISE);
            }
            if every(self.opts.corrupt_every) {
                self.dev.corrupt_next_frame();
            }
            if every(self.opts.split_every) {
                self.dev.split_next_frame(&[1, 4, 30]);
            }
        }
    }

    /// What the device measures this tick (the rig's reading through the `[imu]`
    /// model on the realistic profile).
    fn truth(&mut self) -> TruthSample {
        match &mut self.source {
            Source::Fixed { eta } => truth_of(&self.mount, *eta, [0.0; 3]),
            Source::Rig { rig, imu, noisy, .. } => {
                let (eta, rate) = (rig.eta(), rig.eta_rate());
                let (eta, rate) = if *noisy {
                    let r = imu.step(&RigState { eta_rad: eta, eta_rate_rad_s: rate, ..Default::default() });
                    (r.eta_rad, r.eta_rate_rad_s)
                } else {
                    (eta, rate)
                };
                truth_of(&self.mount, eta, rate)
            }
        }
    }
}

/// Joins `inst` once its launcher and services have made its topics: never before,
/// so that the launcher finds no live node of the instance when it starts.
fn join(inst: &str) -> Option<Link> {
    let topics = Bus::list_topics(inst).ok()?;
    let has = |n: &str| topics.iter().any(|t| t == n);
    if !(has(topology::ACTUATOR.name) && has(topology::LAUNCHER_CONTROL.name)) {
        return None;
    }
    let bus = Bus::open(inst, "mti-emulator", Mode::Realtime).ok()?;
    let (actuator, _) = bus.observer(topology::ACTUATOR).ok()?;
    let (control, _) = bus.observer(topology::LAUNCHER_CONTROL).ok()?;
    eprintln!("mti-emulator: joined instance `{inst}`: the rig follows its ctrl/actuator");
    Some(Link::Joined { actuator, control, _bus: bus })
}

impl EmulatorReport {
    /// |η − η_d| of one command into the per-axis max; yaw wraps the shortest way round.
    fn record_truth_err(&mut self, eta: [f64; 3], eta_d: [f64; 3]) {
        for (i, (m, (e, d))) in self.truth_err_max_deg.iter_mut().zip(eta.iter().zip(eta_d)).enumerate() {
            let mut err = e - d;
            if i == 2 {
                err = (err + core::f64::consts::PI).rem_euclid(2.0 * core::f64::consts::PI) - core::f64::consts::PI;
            }
            *m = m.max(err.abs().to_degrees());
        }
        self.truth_err_samples += 1;
    }

    pub fn human(&self) -> String {
        let d = &self.device;
        format!(
            "mti-emulator: {} MTData2 frames ({} corrupted, {} cut), {} noise bytes, {} replies; {} bytes dropped on a full line; {} run(s), {} actuator commands\n",
            d.mtdata2_frames, d.corrupted_frames, d.truncated_frames, d.garbage_bytes, d.reply_frames, self.bytes_dropped, self.runs, self.actuators
        ) + &if self.truth_err_samples > 0 {
            let e = self.truth_err_max_deg;
            format!(
                "mti-emulator: the rig's true attitude against η_d over the window: max {:.3} / {:.3} / {:.3} deg (φ / θ / ψ, {} commands; no sensor noise)\n",
                e[0], e[1], e[2], self.truth_err_samples
            )
        } else {
            String::new()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::bind_socket;

    #[test]
    fn a_socket_left_by_a_killed_emulator_is_replaced_and_a_live_one_is_not() {
        let dir = kestrel_runtime::rt::private_dir("kestrel-emu-sock").unwrap();
        let p = dir.join("mti.sock");
        // A listener dropped without removing its file: what SIGKILL leaves.
        drop(std::os::unix::net::UnixListener::bind(&p).unwrap());
        assert!(p.exists());
        let live = bind_socket(&p).expect("a stale socket is replaced");
        // While that one serves, a second emulator on the same path is refused.
        let e = bind_socket(&p).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::AddrInUse, "{e}");
        drop(live);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
