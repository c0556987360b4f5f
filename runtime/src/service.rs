//! What every service binary shares: its command line, config loading, the bus,
//! scheduling, the status and timing topics and the launcher's start/stop. The
//! binaries themselves only wire their step type to their topics.

use kestrel_common::config::{Config, CpuSel, Mode};
use crate::ipc::{Bus, Inbox, IpcError, Pub, Sub};
use crate::rt::{self, SchedReport, SchedRequest};
use kestrel_common::samples::{Header, RunCommand, RunControl, ServiceKind, ServiceState, ServiceStatus, TimingSample};
use kestrel_common::topics;
use core::time::Duration;
use std::path::PathBuf;
use std::process::ExitCode;

/// The command line every service takes (the launcher fills it in).
#[derive(Debug, Clone, clap::Parser)]
pub struct ServiceArgs {
    /// Scenario config (TOML).
    #[arg(long)]
    pub config: PathBuf,
    /// The topology instance (iceoryx2 prefix) to join.
    #[arg(long)]
    pub instance: String,
    /// Override run.mode.
    #[arg(long, value_parser = parse_mode)]
    pub mode: Option<Mode>,
    /// Override run.duration_s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Write this service's end-of-run results (JSON) here.
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// Logger only: record every topic to this MCAP file.
    #[arg(long)]
    pub log: Option<PathBuf>,
}

pub fn parse_mode(s: &str) -> Result<Mode, String> {
    match s {
        "lockstep" => Ok(Mode::Lockstep),
        "realtime" => Ok(Mode::Realtime),
        _ => Err(format!("`{s}`: expected lockstep or realtime")),
    }
}

/// A bounded wait: every loop wakes at least this often to check for stop and
/// (DESIGN §5) to let a watchdog fire.
pub const WAIT_SLICE: Duration = Duration::from_millis(100);

pub struct ServiceRuntime {
    pub kind: ServiceKind,
    pub cfg: Config,
    pub args: ServiceArgs,
    pub bus: Bus,
    pub inbox: Inbox,
    pub sched: SchedReport,
    status: Pub<ServiceStatus>,
    timing: Pub<TimingSample>,
    control: Sub<RunControl>,
    pub cycles: u64,
    pub deadline_misses: u64,
    pub samples_lost: u64,
    /// Allocations of the steady-state loop (the binary installs the counter).
    pub steady_allocs: crate::alloc_count::SteadyStateAllocs,
    state: ServiceState,
    stop_seen: bool,
    last_status_ns: u64,
}

/// Why a loop ended early.
#[derive(Debug)]
pub enum Interrupt {
    /// The launcher said stop, or SIGTERM/SIGINT arrived.
    Stop,
    Ipc(IpcError),
}

impl From<IpcError> for Interrupt {
    fn from(e: IpcError) -> Self {
        Interrupt::Ipc(e)
    }
}

impl ServiceRuntime {
    /// Parse args, load the config, join the bus, apply scheduling. Ready is reported
    /// by [`Self::wait_start`], once the service has opened all its ports.
    /// On failure prints why and returns the exit code (2: bad input, 1: failure).
    pub fn start(kind: ServiceKind) -> Result<Self, ExitCode> {
        use clap::Parser;
        rt::install_termination_handler();
        rt::die_with_parent();
        let args = ServiceArgs::parse();
        let name = kind.name();
        let mut cfg = Config::load(&args.config).map_err(|e| {
            eprintln!("{name}: error: {e}");
            ExitCode::from(2)
        })?;
        if let Some(m) = args.mode {
            cfg.run.mode = m;
        }
        if let Some(d) = args.duration {
            cfg.run.duration_s = d;
        }
        let fail = |e: IpcError| {
            eprintln!("{name}: error: {e}");
            ExitCode::from(1)
        };
        let bus = Bus::open(&args.instance, name, cfg.run.mode).map_err(fail)?;
        let status = bus.publisher::<ServiceStatus>(&topics::status_topic(name), &[]).map_err(fail)?;
        let timing = bus.publisher::<TimingSample>(&topics::timing_topic(name), &[]).map_err(fail)?;
        let control = bus.subscriber::<RunControl>(topics::LAUNCHER_CONTROL, false).map_err(fail)?;
        let inbox = bus.inbox_listener(name).map_err(fail)?;

        let sched = apply_sched(kind, &cfg);
        for p in &sched.problems {
            eprintln!("{name}: scheduling: {p}");
        }
        let mut me = Self {
            kind,
            cfg,
            args,
            bus,
            inbox,
            sched,
            status,
            timing,
            control,
            cycles: 0,
            deadline_misses: 0,
            samples_lost: 0,
            steady_allocs: Default::default(),
            state: ServiceState::Starting,
            stop_seen: false,
            last_status_ns: 0,
        };
        if !me.sched.problems.is_empty() && me.cfg.sched.require_rt {
            eprintln!("{name}: error: sched.require_rt = true and the OS refused a setting");
            me.set_state(ServiceState::Failed);
            return Err(ExitCode::from(1));
        }
        me.set_state(ServiceState::Starting);
        Ok(me)
    }

    /// A service's whole `main`: start, run its loop, finish with the exit code.
    pub fn main(kind: ServiceKind, run: impl FnOnce(&mut ServiceRuntime) -> Result<(), Interrupt>) -> ExitCode {
        let mut rt = match Self::start(kind) {
            Ok(r) => r,
            Err(code) => return code,
        };
        let outcome = run(&mut rt);
        rt.finish(outcome)
    }

    pub fn name(&self) -> &'static str {
        self.kind.name()
    }

    pub fn mode(&self) -> Mode {
        self.cfg.run.mode
    }

    pub fn set_state(&mut self, s: ServiceState) {
        self.state = s;
        self.publish_status();
    }

    pub fn publish_status(&mut self) {
        let r = &self.sched;
        let st = ServiceStatus {
            header: Header { seq: self.cycles, stamp_ns: 0, pub_mono_ns: 0 },
            service_id: self.kind as u32,
            state: self.state as u32,
            policy: r.policy as u32,
            priority: r.priority as u32,
            cpu: r.cpu.map_or(u32::MAX, |c| c as u32),
            memory_locked: r.locked as u32,
            sched_problems: r.problems.len() as u32,
            tid: rt::gettid() as u32,
            cycles: self.cycles,
            deadline_misses: self.deadline_misses,
            samples_lost: self.samples_lost,
        };
        if let Ok(t) = self.status.send(st) {
            self.last_status_ns = t;
        }
    }

    /// Per-cycle bookkeeping: the status about once a second, the allocation count.
    #[inline]
    pub fn tick_status(&mut self, now_ns: u64) {
        self.steady_allocs.on_cycle(self.cycles);
        if now_ns.saturating_sub(self.last_status_ns) > 1_000_000_000 {
            self.publish_status();
        }
    }

    pub fn publish_timing(&self, t: TimingSample) {
        let mut t = t;
        t.service_id = self.kind as u32;
        // Diagnostics must never stop a loop: a failed send is dropped.
        let _ = self.timing.send(t);
    }

    /// Non-blocking look at the launcher's word; Err(Stop) once stop was said or a
    /// termination signal arrived.
    pub fn check_stop(&mut self) -> Result<Option<RunControl>, Interrupt> {
        if rt::termination_requested() || self.stop_seen {
            self.steady_allocs.freeze(self.cycles);
            return Err(Interrupt::Stop);
        }
        let mut last = None;
        while let Some(c) = self.control.try_recv()? {
            if c.command == RunCommand::Stop as u32 {
                self.stop_seen = true;
                self.steady_allocs.freeze(self.cycles);
                return Err(Interrupt::Stop);
            }
            last = Some(c);
        }
        Ok(last)
    }

    /// Report Ready — call it after every port of the service exists, so that no
    /// sample of tick 0 can go out before its subscriber — and wait for the start.
    pub fn wait_start(&mut self) -> Result<RunControl, Interrupt> {
        self.set_state(ServiceState::Ready);
        loop {
            if let Some(c) = self.check_stop()? {
                if c.command == RunCommand::Start as u32 {
                    self.set_state(ServiceState::Running);
                    return Ok(c);
                }
            }
            self.inbox.wait(WAIT_SLICE)?;
        }
    }

    /// Write this service's results, if the launcher asked for them. Every result
    /// carries the steady-state allocation count.
    pub fn write_result(&mut self, v: &serde_json::Value) {
        self.steady_allocs.freeze(self.cycles);
        let mut v = v.clone();
        if let serde_json::Value::Object(m) = &mut v {
            let ss = match self.steady_allocs.report(self.cycles) {
                Some(r) => serde_json::json!({
                    "cycles": r.cycles, "allocations": r.allocations,
                    "iceoryx2_loans": r.iceoryx2_loans, "own_allocations": r.own(),
                }),
                None => serde_json::json!({"cycles": 0}),
            };
            m.insert("steady_state".into(), ss);
        }
        if let Some(p) = &self.args.result {
            let tmp = p.with_extension("tmp");
            let text = serde_json::to_string_pretty(&v).unwrap_or_default();
            // Write then rename: a reader never sees half a file.
            if std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, p)).is_err() {
                eprintln!("{}: cannot write {}", self.name(), p.display());
            }
        }
    }

    /// End the run: final status, exit code. A service that wrote no result of its
    /// own gets the common one (cycles, allocations).
    pub fn finish(mut self, outcome: Result<(), Interrupt>) -> ExitCode {
        self.steady_allocs.freeze(self.cycles);
        if let Some(p) = &self.args.result {
            if !p.exists() {
                self.write_result(&serde_json::json!({"cycles": self.cycles}));
            }
        }
        match outcome {
            Ok(()) | Err(Interrupt::Stop) => {
                self.set_state(ServiceState::Done);
                ExitCode::SUCCESS
            }
            Err(Interrupt::Ipc(e)) => {
                eprintln!("{}: error: {e}", self.name());
                self.set_state(ServiceState::Failed);
                ExitCode::from(1)
            }
        }
    }
}

/// The config's scheduling for this service, applied to the calling thread.
fn apply_sched(kind: ServiceKind, cfg: &Config) -> SchedReport {
    let s = &cfg.sched;
    let me = s.of(kind);
    let fifo = match cfg.run.mode {
        Mode::Realtime => me.priority,
        Mode::Lockstep if s.fifo_in_lockstep => me.priority,
        Mode::Lockstep => None,
    };
    let cpu = match &me.cpu {
        CpuSel::Index(i) => Some(*i),
        // "auto": real-time services share the CPUs the rule gives them; a
        // normal-priority service is left to the kernel's balancing.
        CpuSel::Name(_) if me.priority.is_some() => Some(rt::auto_cpu(kind as usize, 4)),
        CpuSel::Name(_) => None,
    };
    rt::apply(&SchedRequest {
        cpu,
        fifo_priority: fifo,
        mlockall: s.mlockall,
        prefault_stack_bytes: s.prefault_stack_kib * 1024,
    })
}

/// The loop of a one-input, one-output service (the rig driver, the position
/// controller): wait on the inbox, step every buffered input, publish its output with
/// a timing sample, until stopped.
pub fn run_pipe<I, O>(
    rt: &mut ServiceRuntime,
    input_topic: &str,
    output_topic: &str,
    mut step: impl FnMut(&I) -> O,
) -> Result<(), Interrupt>
where
    I: iceoryx2::prelude::ZeroCopySend + core::fmt::Debug + Copy + kestrel_common::samples::Stamped + 'static,
    O: iceoryx2::prelude::ZeroCopySend + core::fmt::Debug + Copy + kestrel_common::samples::Stamped + 'static,
{
    let sub = rt.bus.subscriber::<I>(input_topic, false)?;
    let out = rt.bus.publisher::<O>(output_topic, topics::wakes(output_topic))?;
    rt.wait_start()?;
    loop {
        rt.inbox.wait(WAIT_SLICE)?;
        let wake = rt::mono_now_ns();
        while let Some(s) = sub.try_recv()? {
            let c0 = rt::mono_now_ns();
            let o = step(&s);
            let c1 = rt::mono_now_ns();
            let t_pub = out.send(o)?;
            rt.cycles += 1;
            let h = *s.header();
            rt.publish_timing(TimingSample {
                header: h,
                intended_ns: h.pub_mono_ns,
                wake_ns: wake,
                compute_ns: c1 - c0,
                publish_ns: t_pub,
                ..Default::default()
            });
        }
        rt.tick_status(wake);
        rt.check_stop()?;
    }
}

/// The bad-input checks every service binary's tests run (exit 2, the file named,
/// before any shared memory is touched).
pub mod testing {
    use std::process::Command;

    pub fn assert_rejects_bad_input(binary: &str) {
        let out = Command::new(binary)
            .args(["--config", "/nonexistent/k.toml", "--instance", "badinput"])
            .output()
            .expect("the service binary runs");
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("/nonexistent/k.toml"), "{err}");
        let out = Command::new(binary).arg("--bogus").output().expect("runs");
        assert_eq!(out.status.code(), Some(2), "unknown argument");
    }
}
