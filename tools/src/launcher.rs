//! `kestrel up`: start the five services of a topology as child processes, wait until
//! every one is connected, start tick 0, supervise, stop cleanly, report.
//!
//! Guarantees: a child that exits or dies ends the run (exit 1) with a report naming
//! it; SIGINT/SIGTERM stop everything cleanly; every child is ended by its pid and
//! reaped; and the instance's iceoryx2 resources are cleaned up, including those a
//! SIGKILLed process of an earlier run left behind.

use crate::summary::{IpcSummary, LoggerRestart, PerCycle, ProcSched, RunSummary, SchedAsked, SchedReported, ServiceFaults, ServiceView, ServicesReport};
use kestrel_common::config::{Config, FaultKind, Mode};
use kestrel_common::results::ServiceResult;
use kestrel_common::samples::{Header, RunCommand, RunControl, ServiceKind, ServiceState, ServiceStatus};
use kestrel_common::topology;
use kestrel_runtime::ipc::{self, Bus, Depth, Sub};
use kestrel_runtime::rt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct UpOptions {
    pub config: PathBuf,
    pub mode: Option<Mode>,
    pub duration: Option<f64>,
    pub instance: Option<String>,
    /// Record every topic to this MCAP file (the logger service writes it).
    pub log: Option<PathBuf>,
    /// The ground links to serve beside the topology (`kestrel bridge`), if any.
    pub ground: kestrel_bridge::GroundLinks,
    /// How long the services may take to connect.
    pub ready_timeout: Duration,
    /// How many times a dead logger is started again before the run fails
    /// ([`MAX_LOGGER_RESTARTS`]; `kestrel soak` adds the kills it schedules).
    pub max_logger_restarts: u32,
    /// Sample every service's resident memory and open descriptors once a second
    /// (`RunSummary::resources`), for `kestrel soak`'s flatness check.
    pub watch_resources: bool,
}

/// What went wrong, for the exit code.
#[derive(Debug)]
pub enum UpError {
    /// Bad input: exit 2.
    Input(String),
    /// The run failed: exit 1.
    Failed(String, Option<Box<RunSummary>>),
}

/// What went wrong inside `up` (and in reading an instance's scenario); [`UpError`]
/// is what `up` returns, with the exit code: see `From<LaunchError> for UpError`.
#[derive(Debug)]
pub enum LaunchError {
    /// The `kestrel` binary cannot find itself.
    OwnBinary(std::io::Error),
    /// The `kestrel` binary's path has no directory.
    NoBinaryDir,
    /// A service binary is not beside the `kestrel` binary.
    ServiceBinaryMissing(PathBuf),
    /// The emulated MTi: the `kestrel` binary to run it cannot be found.
    EmulatorBinary(std::io::Error),
    /// The emulated MTi could not be started.
    EmulatorSpawn(std::io::Error),
    /// The emulated MTi ended before it served its socket.
    EmulatorEnded(std::process::ExitStatus),
    /// The emulated MTi served no socket within 5 s.
    EmulatorNoSocket,
    /// A service reported Failed before tick 0.
    FailedToStart(ServiceKind),
    /// A termination signal came before tick 0.
    InterruptedBeforeStart,
    /// Services still not ready after the ready timeout (these did not report).
    NotReady { after: Duration, missing: Vec<&'static str> },
    /// A service ended (a plant only if it failed).
    ServiceEnded { kind: ServiceKind, status: std::process::ExitStatus, pid: u32 },
    /// A dead logger could not be started again.
    LoggerRespawn(std::io::Error),
    /// The logger died once more after its last allowed restart.
    LoggerKeptDying { status: std::process::ExitStatus, pid: u32, restarts: u32 },
    /// A termination signal during the flight.
    Terminated,
    /// A service still running 10 s after the Stop.
    DidNotStop(ServiceKind),
    /// A service's result file, unread.
    Result(ResultFileError),
    /// The plant's result carries no plant figures.
    NoPlantFigures,
    /// The logger's result carries no logger figures.
    NoLoggerFigures,
    /// The plant did not fly every tick.
    PlantStoppedShort { steps: u64, of: u64 },
    /// This user's runtime directory (where the instance locks are).
    RuntimeDir(std::io::Error),
    /// An instance's lock file could not be read.
    LockFile { instance: String, path: PathBuf, source: std::io::Error },
    /// An instance's lock file names no scenario.
    NoScenarioRecorded { instance: String },
}

/// A service's result file that could not be read: missing, or not a result. Its
/// sources are shared, so that the summary can report the same error again.
#[derive(Debug, Clone)]
pub enum ResultFileError {
    Missing { kind: ServiceKind, path: PathBuf, source: std::sync::Arc<std::io::Error> },
    Malformed { kind: ServiceKind, path: PathBuf, source: std::sync::Arc<serde_json::Error> },
}

impl std::fmt::Display for ResultFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Missing { kind, path, source } => write!(f, "{} left no result ({}): {source}", kind.name(), path.display()),
            Self::Malformed { kind, path, source } => write!(f, "{}'s result {}: {source}", kind.name(), path.display()),
        }
    }
}

impl std::fmt::Display for LaunchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::OwnBinary(e) => write!(f, "cannot find my own binary: {e}"),
            Self::NoBinaryDir => f.write_str("binary has no directory"),
            Self::ServiceBinaryMissing(p) => write!(
                f,
                "service binary {} not found: build every binary of the workspace (`cargo build --release` at its root)",
                p.display()
            ),
            Self::EmulatorBinary(e) => write!(f, "the emulated MTi: cannot find the kestrel binary: {e}"),
            Self::EmulatorSpawn(e) => write!(f, "cannot start the emulated MTi: {e}"),
            Self::EmulatorEnded(s) => write!(f, "the emulated MTi {} before it served its socket", describe(s)),
            Self::EmulatorNoSocket => f.write_str("the emulated MTi served no socket within 5 s"),
            Self::FailedToStart(k) => write!(f, "{} failed to start", k.name()),
            Self::InterruptedBeforeStart => f.write_str("interrupted before start"),
            Self::NotReady { after, missing } => write!(f, "services not ready after {after:?}: {}", missing.join(", ")),
            Self::ServiceEnded { kind, status, pid } => write!(f, "{} {} (pid {pid})", kind.name(), describe(status)),
            Self::LoggerRespawn(e) => write!(f, "cannot restart the logger: {e}"),
            Self::LoggerKeptDying { status, pid, restarts } => {
                write!(f, "logger {} (pid {pid}), after {restarts} restarts", describe(status))
            }
            Self::Terminated => f.write_str("stopped by a termination signal"),
            Self::DidNotStop(k) => write!(f, "{} did not stop within 10 s of the stop command", k.name()),
            Self::Result(e) => write!(f, "{e}"),
            Self::NoPlantFigures => f.write_str("the plant wrote no plant figures"),
            Self::NoLoggerFigures => f.write_str("the logger wrote no logger figures"),
            Self::PlantStoppedShort { steps, of } => write!(f, "the plant stopped after {steps} of {of} ticks"),
            Self::RuntimeDir(e) => write!(f, "the runtime directory: {e}"),
            Self::LockFile { instance, path, source } => write!(f, "instance `{instance}`: {}: {source}", path.display()),
            Self::NoScenarioRecorded { instance } => write!(f, "instance `{instance}`: its launcher recorded no scenario"),
        }
    }
}

impl std::error::Error for LaunchError {}

impl LaunchError {
    /// Bad input (exit 2): a workspace built without its service binaries, or an
    /// instance whose scenario cannot be found; anything else fails the run (exit 1).
    fn is_input(&self) -> bool {
        matches!(
            self,
            Self::OwnBinary(_)
                | Self::NoBinaryDir
                | Self::ServiceBinaryMissing(_)
                | Self::RuntimeDir(_)
                | Self::LockFile { .. }
                | Self::NoScenarioRecorded { .. }
        )
    }
}

impl From<LaunchError> for UpError {
    fn from(e: LaunchError) -> Self {
        if e.is_input() {
            UpError::Input(e.to_string())
        } else {
            UpError::Failed(e.to_string(), None)
        }
    }
}

impl From<LaunchError> for crate::CliError {
    fn from(e: LaunchError) -> Self {
        if e.is_input() {
            crate::CliError::Input(e.to_string())
        } else {
            crate::CliError::Failed(e.to_string())
        }
    }
}

struct Running {
    kind: ServiceKind,
    child: Child,
    exited: Option<std::process::ExitStatus>,
}

/// Directory of the `kestrel` binary: the service binaries sit beside it.
fn service_binary(kind: ServiceKind) -> Result<PathBuf, LaunchError> {
    let exe = std::env::current_exe().map_err(LaunchError::OwnBinary)?;
    let dir = exe.parent().ok_or(LaunchError::NoBinaryDir)?;
    let p = dir.join(format!("kestrel-{}", kind.name()));
    if p.exists() {
        Ok(p)
    } else {
        Err(LaunchError::ServiceBinaryMissing(p))
    }
}

fn describe(status: &std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => "ended".into(),
    }
}

pub fn up(opts: &UpOptions, cfg: &Config) -> Result<RunSummary, UpError> {
    let instance = opts.instance.clone().unwrap_or_else(|| format!("k{}", std::process::id()));
    check_inputs(opts, cfg, &instance)?;
    let mut binaries = Vec::new();
    for k in ServiceKind::ALL {
        binaries.push(service_binary(k)?);
    }
    let idle_latency = hold_cpu_dma_latency(cfg)?; // held until `up` returns
    let inst = Instance::claim(&instance, cfg, &opts.config)?;
    rt::install_termination_handler();
    eprintln!(
        "kestrel up: instance `{instance}`, {} mode (watch it live: kestrel topics --instance {instance})",
        cfg.run.mode.as_str()
    );
    let (control, status_subs, results_dir) = (inst.control(), inst.status(), inst.scratch.clone());

    // `rig.port = "emulated"`: our own MTi on a socket in the scratch directory, on its
    // ball-joint rig, for this run only; the rig service opens it instead of rig.port.
    let mti = if cfg.emulated_mti() {
        Some(EmulatedMti::start(opts, cfg, &instance, &results_dir)?)
    } else {
        None
    };
    let rig_port = mti.as_ref().map(|m| m.link.clone());
    let services = ServiceCommands { opts, cfg, instance: &instance, results_dir: &results_dir, rig_port };
    let mut children = start_services(&services, &binaries, control)?;
    let mut link = start_ground_link(opts, &instance, &results_dir, control, &mut children)?;

    // A dead logger is started again into the next segment of the log. Its dead
    // node's ports go first, so no publisher keeps waiting on its full buffer.
    let logger_bin = binaries[ServiceKind::Logger as usize].clone();
    let mut respawn_logger = |segment: u32| -> Result<Child, LaunchError> {
        let _ = Bus::cleanup_dead_nodes(&instance);
        services.command(ServiceKind::Logger, &logger_bin, segment).spawn().map_err(LaunchError::LoggerRespawn)
    };
    // The ground link is not critical: if it ends, its dead node's ports go at once
    // (in lockstep its full buffers would otherwise hold every publisher back), and
    // the flight goes on without it.
    let mut watch_link = || {
        if let Some(l) = link.as_mut() {
            if let Ok(Some(s)) = l.child.0.try_wait() {
                eprintln!("kestrel up: the ground link {}; the flight goes on without it", describe(&s));
                let _ = Bus::cleanup_dead_nodes(&instance);
                link = None;
            }
        }
    };
    let outcome = supervise(&instance, opts, cfg, control, status_subs, &mut children, &mut respawn_logger, &mut watch_link);
    // Whatever happened, every child is ended by its pid and reaped; the emulated
    // MTi last (its node must be gone before the instance's files are removed).
    stop_all(control, &mut children);
    let ground_link = link.map(GroundLink::finish);
    let rig_truth = end_emulated_mti(mti, &results_dir);
    let (wall_s, mut ready_info, flown) = outcome?;
    // Every service's result, where it wrote one: the plant's and the logger's carry
    // the run's figures; the others' only their cycle and allocation counts.
    let results: Vec<Result<ServiceResult, ResultFileError>> = ServiceKind::ALL.iter().map(|k| services.read_result(*k)).collect();
    // The instance's shared memory and scratch directory go here, children gone.
    drop(inst);
    // A service that died is the first thing to say, before any missing result.
    let died: Vec<String> = children
        .iter()
        .filter_map(|c| c.exited.filter(|s| !s.success()).map(|s| format!("{} {}", c.kind.name(), describe(&s))))
        .collect();
    add_service_figures(&mut ready_info, &results);
    ready_info.cpu_dma_latency_us = idle_latency.as_ref().map(rt::CpuDmaLatencyRequest::us);
    let assembled = assemble(cfg, &results, wall_s, ready_info).map(|mut s| {
        if !flown.restarts.is_empty() {
            s.logger_restarts = Some(flown.restarts);
        }
        if !flown.process_faults.is_empty() {
            s.process_faults = Some(flown.process_faults);
        }
        s.resources = flown.resources;
        s.ground_link = ground_link.flatten();
        s.rig_truth = rig_truth;
        s
    });
    verdict(assembled, &died)
}

/// `sched.cpu_dma_latency_us` for a realtime flight: the PM QoS request, held by the
/// caller until the flight is over. A refusal stops the run (exit 1) under
/// `sched.require_rt`, as a service's refused scheduling does, and is said otherwise.
fn hold_cpu_dma_latency(cfg: &Config) -> Result<Option<rt::CpuDmaLatencyRequest>, UpError> {
    let Some(us) = cfg.sched.cpu_dma_latency_us.held_us().filter(|_| cfg.run.mode == Mode::Realtime) else {
        return Ok(None);
    };
    match rt::CpuDmaLatencyRequest::hold(us) {
        Ok(r) => Ok(Some(r)),
        Err(e) if cfg.sched.require_rt => Err(UpError::Failed(format!("sched.cpu_dma_latency_us = {us} refused: {e} (sched.require_rt = true)"), None)),
        Err(e) => {
            eprintln!("kestrel up: scheduling: sched.cpu_dma_latency_us = {us} refused: {e}; idle CPUs may halt, and every tick pays to wake them");
            Ok(None)
        }
    }
}

/// The run's outcome: a service that died fails it, even with a summary assembled.
fn verdict(assembled: Result<RunSummary, LaunchError>, died: &[String]) -> Result<RunSummary, UpError> {
    match (assembled, died.is_empty()) {
        (Ok(s), true) => Ok(s),
        (Ok(s), false) => Err(UpError::Failed(died.join("; "), Some(Box::new(s)))),
        (Err(e), true) => Err(UpError::Failed(e.to_string(), None)),
        (Err(e), false) => Err(UpError::Failed(format!("{} ({e})", died.join("; ")), None)),
    }
}

/// `--foxglove`: the ground link, at normal priority off the real-time CPUs. It
/// opens its observers before tick 0 (the run starts once it listens), and a link
/// that cannot listen (a port in use) stops the run before anything flies.
fn start_ground_link(
    opts: &UpOptions,
    instance: &str,
    results_dir: &Path,
    control: &kestrel_runtime::ipc::Pub<RunControl>,
    children: &mut [Running],
) -> Result<Option<GroundLink>, UpError> {
    if !opts.ground.any() {
        return Ok(None);
    }
    match GroundLink::start(opts, instance, results_dir) {
        Ok(l) => Ok(Some(l)),
        Err(e) => {
            stop_all(control, children);
            Err(e)
        }
    }
}

/// The checks `up` makes before it claims anything: bad input, exit 2.
fn check_inputs(opts: &UpOptions, cfg: &Config, instance: &str) -> Result<(), UpError> {
    if !kestrel_runtime::ipc::valid_instance(instance) {
        return Err(UpError::Input(format!("argument `--instance {instance}`: use 1..32 of [A-Za-z0-9-]")));
    }
    // `drop`, `kill` and `pause` act on the wall clock; a lockstep chain would only
    // wait for what they take away.
    if cfg.run.mode == Mode::Lockstep {
        if let Some((i, f)) = cfg.fault.iter().enumerate().find(|(_, f)| f.kind.realtime_only()) {
            let e = kestrel_common::config::ConfigError::at_field(
                &opts.config,
                &format!("fault[{i}].kind"),
                format!("`{}` faults are realtime only (run with --mode realtime)", f.kind.as_str()),
            );
            return Err(UpError::Input(e.to_string()));
        }
    }
    if let Some(l) = &opts.log {
        let dir = l.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(UpError::Input(format!("argument `--log {}`: directory {} does not exist", l.display(), dir.display())));
        }
    }
    Ok(())
}

/// How a service of this run is started, and where it writes its result.
struct ServiceCommands<'a> {
    opts: &'a UpOptions,
    cfg: &'a Config,
    instance: &'a str,
    results_dir: &'a Path,
    /// The emulated MTi's socket, which the rig service opens instead of rig.port.
    rig_port: Option<PathBuf>,
}

impl ServiceCommands<'_> {
    fn result_of(&self, k: ServiceKind) -> PathBuf {
        self.results_dir.join(format!("{}.json", k.name()))
    }

    /// The command line of service `k`; the logger's writes log segment `segment`.
    fn command(&self, k: ServiceKind, bin: &Path, segment: u32) -> Command {
        let mut cmd = Command::new(bin);
        kestrel_runtime::rt::spawned_by_us(&mut cmd)
            .arg("--config")
            .arg(&self.opts.config)
            .args(["--instance", self.instance, "--mode", self.cfg.run.mode.as_str(), "--duration"])
            .arg(self.cfg.run.duration_s.to_string())
            .arg("--result")
            .arg(self.result_of(k))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        if let (ServiceKind::Logger, Some(l)) = (k, &self.opts.log) {
            cmd.arg("--log").arg(segment_path(l, segment)).arg("--segment").arg(segment.to_string());
        }
        if let (ServiceKind::Rig, Some(p)) = (k, &self.rig_port) {
            cmd.arg("--rig-port").arg(p);
        }
        cmd
    }

    fn read_result(&self, k: ServiceKind) -> Result<ServiceResult, ResultFileError> {
        let p = self.result_of(k);
        let text = match std::fs::read_to_string(&p) {
            Ok(t) => t,
            Err(e) => return Err(ResultFileError::Missing { kind: k, path: p, source: e.into() }),
        };
        serde_json::from_str(&text).map_err(|e| ResultFileError::Malformed { kind: k, path: p, source: e.into() })
    }
}

/// Every service, in `ServiceKind::ALL` order; if one cannot start, those already
/// started are stopped.
fn start_services(
    services: &ServiceCommands,
    binaries: &[PathBuf],
    control: &kestrel_runtime::ipc::Pub<RunControl>,
) -> Result<Vec<Running>, UpError> {
    let mut children: Vec<Running> = Vec::new();
    for (k, bin) in ServiceKind::ALL.iter().zip(binaries) {
        match services.command(*k, bin, 0).spawn() {
            Ok(child) => children.push(Running { kind: *k, child, exited: None }),
            Err(e) => {
                stop_all(control, &mut children);
                return Err(UpError::Failed(format!("cannot start {}: {e}", bin.display()), None));
            }
        }
    }
    Ok(children)
}

/// Ends the emulated MTi, if the run had one, and reads the rig's true attitude it
/// writes as it ends.
fn end_emulated_mti(mti: Option<EmulatedMti>, results_dir: &Path) -> Option<crate::summary::RigTruth> {
    let had_mti = mti.is_some();
    drop(mti);
    let rig_truth: Option<crate::summary::RigTruth> = had_mti
        .then(|| std::fs::read_to_string(results_dir.join("rig-truth.json")).ok())
        .flatten()
        .and_then(|t| serde_json::from_str(&t).ok());
    if had_mti && rig_truth.is_none() {
        eprintln!("kestrel up: the emulated rig reported no true attitude: the attitude bounds are checked on the MTi's measurement");
    }
    rig_truth
}

/// Each service's own figures from its result into its view of the run.
fn add_service_figures(ready_info: &mut ServicesReport, results: &[Result<ServiceResult, ResultFileError>]) {
    for (k, r) in ServiceKind::ALL.iter().zip(results) {
        if let (Some(m), Ok(r)) = (ready_info.by_service.get_mut(k.name()), r) {
            let per = |n: u64| if r.cycles > 0 { n as f64 / r.cycles as f64 } else { 0.0 };
            m.steady_state = Some(r.steady_state);
            m.deadline_misses = Some(r.deadline_misses);
            m.cpu_time_s = Some(r.cpu_time_s);
            m.timing_dropped = Some(r.timing_dropped);
            m.memory = Some(r.memory);
            m.context_switches_per_cycle =
                Some(PerCycle { voluntary: per(r.context_switches.voluntary), involuntary: per(r.context_switches.involuntary) });
        }
    }
}

/// One claimed instance, for the life of a `kestrel up`: its lock (one launcher per
/// name; the kernel frees it when we die), the launcher's node on its bus (the
/// management segment closed to other users, the futex inboxes made), the
/// launcher/control publisher and the status subscriptions, and the private scratch
/// directory the services write their results into. Dropped — on every return of
/// `up`, once the children are gone — it closes its ports, removes the instance's
/// shared memory and the scratch directory.
struct Instance {
    name: String,
    ports: Option<(kestrel_runtime::ipc::Pub<RunControl>, Vec<Sub<ServiceStatus>>)>,
    bus: Option<Bus>,
    scratch: PathBuf,
    _lock: std::fs::File,
}

impl Instance {
    fn claim(name: &str, cfg: &Config, config: &Path) -> Result<Self, UpError> {
        let failed = |m: String| UpError::Failed(m, None);
        // A second `up` of the same name fails at once and leaves the first untouched.
        // Only a held lock means the name is taken; anything else is the runtime
        // directory's fault, which no other instance name would mend.
        let mut lock = rt::lock_exclusive(&format!("instance-{name}")).map_err(|e| {
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                failed(format!("instance `{name}` is taken (another `kestrel up` holds it); pick another --instance"))
            } else {
                failed(format!("cannot lock instance `{name}`: {e}"))
            }
        })?;
        // Whatever a SIGKILLed earlier run of this instance left behind goes first (a
        // squatted file of another user's is removed where we may, refused by
        // secure_shared_memory where not); a live topology of the same name is refused.
        if !Bus::remove_stale(name) {
            return Err(failed(format!("instance `{name}` is already running; pick another --instance")));
        }
        // The scratch directory: a unique name made by mkdtemp (mode 0700) in this
        // user's runtime directory, so no other user can pre-create, read or redirect
        // it; the lock file names it, so a launcher killed before it could remove it
        // has it removed, by that exact path, by the next `up` of the instance.
        remove_scratch_named_in(&mut lock);
        let scratch = rt::user_runtime_dir()
            .and_then(|base| rt::private_dir_in(&base, &format!("up-{name}")))
            .map_err(|e| failed(format!("scratch directory: {e}")))?;
        record_scratch_in(&mut lock, &scratch, config);
        let mut me = Instance { name: name.to_string(), ports: None, bus: None, scratch, _lock: lock };
        let bus = Bus::open(name, "launcher", cfg.run.mode).map_err(|e| failed(e.to_string()))?;
        me.bus = Some(bus);
        let bus = me.bus.as_ref().expect("just opened");
        // Our node just created the instance's management segment; close it to other
        // users before any service joins.
        ipc::secure_shared_memory(name).map_err(|e| failed(e.to_string()))?;
        // `ipc.events = "futex"`: every inbox exists before any service opens a port,
        // so each one finds the same wake-ups.
        if cfg.ipc.events == kestrel_common::config::EventsBackend::Futex {
            Bus::create_futex_inboxes(name).map_err(|e| failed(e.to_string()))?;
        }
        let control = bus.publisher(topology::LAUNCHER_CONTROL).map_err(|e| failed(e.to_string()))?;
        let mut status = Vec::new();
        for k in ServiceKind::ALL {
            status.push(bus.subscriber(topology::status(k), Depth::Consumer).map_err(|e| failed(e.to_string()))?);
        }
        me.ports = Some((control, status));
        Ok(me)
    }

    fn control(&self) -> &kestrel_runtime::ipc::Pub<RunControl> {
        &self.ports.as_ref().expect("claimed").0
    }

    fn status(&self) -> &[Sub<ServiceStatus>] {
        &self.ports.as_ref().expect("claimed").1
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // Ports, then the node: with no node of the instance alive any more, its
        // files (iceoryx2 keeps a small per-prefix management segment) are ours to
        // remove, so nothing is left behind.
        self.ports = None;
        self.bus = None;
        Bus::remove_stale(&self.name);
        let _ = std::fs::remove_dir_all(&self.scratch);
    }
}

fn send_control(control: &kestrel_runtime::ipc::Pub<RunControl>, cmd: RunCommand) -> u64 {
    let t0_mono_ns = if cmd == RunCommand::Start { rt::mono_now_ns() + kestrel_runtime::service::START_LEAD_NS } else { 0 };
    send_control_at(control, cmd, t0_mono_ns);
    t0_mono_ns
}

fn send_control_at(control: &kestrel_runtime::ipc::Pub<RunControl>, cmd: RunCommand, t0_mono_ns: u64) {
    let _ = control.send(RunControl { header: Header::default(), command: cmd as u32, reserved: 0, t0_mono_ns });
}

/// Segment `n` of a log: the file itself for 0, then `x.1.mcap`, `x.2.mcap`, ….
pub fn segment_path(log: &Path, n: u32) -> PathBuf {
    if n == 0 {
        log.to_path_buf()
    } else {
        log.with_extension(format!("{n}.mcap"))
    }
}

/// The scenario's `kill` and `pause` faults, carried out on the wall clock from
/// tick 0 (realtime runs only; `up` refuses them in lockstep).
struct ProcessFaults {
    faults: Vec<ProcessFault>,
}

struct ProcessFault {
    start_s: f64,
    end_s: f64,
    kind: FaultKind,
    service: ServiceKind,
    started: bool,
    ended: bool,
    /// CLOCK_MONOTONIC when it was signalled (SIGKILL/SIGSTOP), and SIGCONT for a pause.
    signalled_ns: Option<u64>,
    continued_ns: Option<u64>,
    signalled_wall_s: f64,
}

impl ProcessFaults {
    fn new(cfg: &Config) -> Self {
        let faults = cfg
            .fault
            .iter()
            .filter(|f| f.kind.on_process())
            .filter_map(|f| {
                let service = ServiceKind::ALL.into_iter().find(|k| Some(k.name()) == f.service.as_deref())?;
                Some(ProcessFault {
                    start_s: f.at_s,
                    end_s: f.at_s + f.duration_s,
                    kind: f.kind,
                    service,
                    started: false,
                    ended: false,
                    signalled_ns: None,
                    continued_ns: None,
                    signalled_wall_s: 0.0,
                })
            })
            .collect();
        Self { faults }
    }

    fn carry_out(&mut self, now_s: f64, children: &mut [Running]) {
        for f in self.faults.iter_mut() {
            let pid = children[f.service as usize].child.id() as i32;
            let signal = |sig: i32| {
                // SAFETY: signalling our own child by pid.
                unsafe { libc::kill(pid, sig) };
            };
            if !f.started && now_s >= f.start_s {
                f.started = true;
                eprintln!("kestrel up: fault: {} of {} at {now_s:.3} s", f.kind.as_str(), f.service.name());
                signal(if f.kind == FaultKind::Kill { libc::SIGKILL } else { libc::SIGSTOP });
                f.signalled_ns = Some(rt::mono_now_ns());
                f.signalled_wall_s = now_s;
            }
            if f.kind == FaultKind::Pause && f.started && !f.ended && now_s >= f.end_s {
                f.ended = true;
                signal(libc::SIGCONT);
                f.continued_ns = Some(rt::mono_now_ns());
            }
        }
    }

    /// What was carried out, in ticks of the run that started at `t0_mono_ns`.
    fn done(&self, t0_mono_ns: u64, dt_ns: u64) -> Vec<ProcessFaultDone> {
        // The first tick whose deadline follows the signal: the first one the
        // service could miss.
        let tick = |ns: u64| ns.saturating_sub(t0_mono_ns).div_ceil(dt_ns);
        self.faults
            .iter()
            .filter_map(|f| {
                let from = f.signalled_ns?;
                Some(ProcessFaultDone {
                    kind: f.kind.as_str().to_string(),
                    service: f.service.name().to_string(),
                    at_s: f.start_s,
                    signalled_wall_s: f.signalled_wall_s,
                    from_tick: tick(from),
                    to_tick: f.continued_ns.map(tick),
                })
            })
            .collect()
    }
}

/// A `kill` or `pause` fault as the launcher carried it out.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProcessFaultDone {
    pub kind: String,
    pub service: String,
    /// When the scenario asked for it, s.
    pub at_s: f64,
    /// When the launcher signalled it, wall seconds after the start (as
    /// [`LoggerRestart::at_wall_s`]).
    pub signalled_wall_s: f64,
    /// The first tick due after the signal.
    pub from_tick: u64,
    /// A pause: the first tick due after its SIGCONT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub to_tick: Option<u64>,
}

/// One look at a service's resources (`UpOptions::watch_resources`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResourceSample {
    pub service: ServiceKind,
    pub pid: u32,
    /// Wall seconds after the start.
    pub t_s: f64,
    pub rss_kib: u64,
    pub fds: u32,
}

/// VmRSS and the open descriptors of a process, from /proc.
fn proc_resources(pid: u32) -> Option<(u64, u32)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss_kib = status.lines().find_map(|l| l.strip_prefix("VmRSS:"))?.trim().trim_end_matches("kB").trim().parse().ok()?;
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u32;
    Some((rss_kib, fds))
}

/// How often `watch_resources` looks.
const RESOURCE_EVERY: Duration = Duration::from_secs(1);

/// At most this many logger restarts in one run; a logger that keeps dying is a
/// failure of the run.
pub const MAX_LOGGER_RESTARTS: u32 = 3;

/// Wait for Ready, start, watch. Returns the run's wall time and, per service, its
/// status and /proc view at start.
fn supervise(
    instance: &str,
    opts: &UpOptions,
    cfg: &Config,
    control: &kestrel_runtime::ipc::Pub<RunControl>,
    subs: &[Sub<ServiceStatus>],
    children: &mut [Running],
    respawn_logger: &mut dyn FnMut(u32) -> Result<Child, LaunchError>,
    watch_link: &mut dyn FnMut(),
) -> Result<(f64, ServicesReport, Flown), LaunchError> {
    let sv = Supervisor { opts, cfg, control, subs };
    // 1. Every service connected (ports open) before tick 0: every segment made.
    let mut ready_info = sv.wait_until_ready(children)?;
    ready_info.shm_kib = Some(Bus::shm_kib(instance));

    // 2. Tick 0.
    let t0_mono_ns = send_control(control, RunCommand::Start);
    let t0 = Instant::now();

    // 3. Until the plant has flown every tick.
    let flown = sv.fly(children, respawn_logger, watch_link, t0_mono_ns, t0)?;
    let wall_s = t0.elapsed().as_secs_f64();
    // The others finish on Stop; their exit codes are checked in `up`.
    send_control(control, RunCommand::Stop);
    let deadline = Instant::now() + Duration::from_secs(10);
    while children.iter().any(|c| c.exited.is_none()) && Instant::now() < deadline {
        for c in children.iter_mut().filter(|c| c.exited.is_none()) {
            if let Ok(Some(s)) = c.child.try_wait() {
                c.exited = Some(s);
            }
        }
        std::thread::sleep(SUPERVISE_POLL);
    }
    if let Some(c) = children.iter().find(|c| c.exited.is_none()) {
        return Err(LaunchError::DidNotStop(c.kind));
    }
    Ok((wall_s, ready_info, flown))
}

/// How often the supervisor looks at the children and their status.
const SUPERVISE_POLL: Duration = Duration::from_millis(5);

/// What supervising a run reads from: the scenario and the launcher's ports.
struct Supervisor<'a> {
    opts: &'a UpOptions,
    cfg: &'a Config,
    control: &'a kestrel_runtime::ipc::Pub<RunControl>,
    subs: &'a [Sub<ServiceStatus>],
}

impl Supervisor<'_> {
    /// A child that ended is an error of the run, except a plant that finished its
    /// ticks; a dead attitude service has the motors cut at once.
    fn check_children(&self, children: &mut [Running]) -> Result<(), LaunchError> {
        for c in children.iter_mut() {
            if c.exited.is_none() {
                if let Ok(Some(s)) = c.child.try_wait() {
                    c.exited = Some(s);
                    if c.kind == ServiceKind::Attitude && !s.success() {
                        cut_motors(self.cfg);
                    }
                    if c.kind != ServiceKind::Plant || !s.success() {
                        return Err(LaunchError::ServiceEnded { kind: c.kind, status: s, pid: c.child.id() });
                    }
                }
            }
        }
        Ok(())
    }

    /// Until every service says Ready (or one failed, died, or took too long); then
    /// each one's status and /proc view.
    fn wait_until_ready(&self, children: &mut [Running]) -> Result<ServicesReport, LaunchError> {
        let mut last: Vec<Option<ServiceStatus>> = vec![None; ServiceKind::ALL.len()];
        let t_ready = Instant::now();
        loop {
            for (i, s) in self.subs.iter().enumerate() {
                while let Ok(Some(v)) = s.try_recv() {
                    last[i] = Some(v);
                }
            }
            if let Some(i) = last.iter().position(|s| s.is_some_and(|s| s.state == ServiceState::Failed as u32)) {
                return Err(LaunchError::FailedToStart(ServiceKind::ALL[i]));
            }
            if last.iter().all(|s| s.is_some_and(|s| s.state >= ServiceState::Ready as u32)) {
                break;
            }
            self.check_children(children)?;
            if rt::termination_requested() {
                return Err(LaunchError::InterruptedBeforeStart);
            }
            if t_ready.elapsed() > self.opts.ready_timeout {
                let missing: Vec<&'static str> = last
                    .iter()
                    .zip(ServiceKind::ALL)
                    .filter(|(s, _)| s.is_none())
                    .map(|(_, k)| k.name())
                    .collect();
                return Err(LaunchError::NotReady { after: self.opts.ready_timeout, missing });
            }
            std::thread::sleep(SUPERVISE_POLL);
        }
        Ok(sched_view(self.cfg, &last, children))
    }

    /// From tick 0 until the plant has flown every tick, carrying out the process
    /// faults. The logger is not critical: a dead one is restarted at once into a new
    /// segment, and told the run's start again. Returns the logger's restarts.
    fn fly(
        &self,
        children: &mut [Running],
        respawn_logger: &mut dyn FnMut(u32) -> Result<Child, LaunchError>,
        watch_link: &mut dyn FnMut(),
        t0_mono_ns: u64,
        t0: Instant,
    ) -> Result<Flown, LaunchError> {
        let mut logger = LoggerWatch { restarts: Vec::new(), starting: None, max: self.opts.max_logger_restarts };
        let mut process_faults = ProcessFaults::new(self.cfg);
        let mut resources = Vec::new();
        let mut looked: Option<Instant> = None;
        loop {
            process_faults.carry_out(t0.elapsed().as_secs_f64(), children);
            if self.opts.watch_resources && looked.is_none_or(|l| l.elapsed() >= RESOURCE_EVERY) {
                looked = Some(Instant::now());
                for c in children.iter().filter(|c| c.exited.is_none()) {
                    let pid = c.child.id();
                    if let Some((rss_kib, fds)) = proc_resources(pid) {
                        resources.push(ResourceSample { service: c.kind, pid, t_s: t0.elapsed().as_secs_f64(), rss_kib, fds });
                    }
                }
            }
            // An observer that joins mid-run (`kestrel mti-emulator`, `kestrel echo
            // launcher/control`) gets the start from the control topic's history now,
            // not at the stop.
            self.control.connect_late_subscribers();
            logger.confirm_start(self, t0_mono_ns);
            logger.restart_if_dead(self, &mut children[ServiceKind::Logger as usize], respawn_logger, t0)?;
            self.check_children(children)?;
            watch_link();
            let plant = &children[ServiceKind::Plant as usize];
            if plant.exited.is_some() {
                break;
            }
            if rt::termination_requested() {
                return Err(LaunchError::Terminated);
            }
            std::thread::sleep(SUPERVISE_POLL);
        }
        let process_faults = process_faults.done(t0_mono_ns, self.cfg.dt_ns());
        Ok(Flown { restarts: logger.restarts, process_faults, resources })
    }
}

/// What the launcher did and saw while the run flew.
#[derive(Default)]
struct Flown {
    restarts: Vec<LoggerRestart>,
    process_faults: Vec<ProcessFaultDone>,
    resources: Vec<ResourceSample>,
}

/// The logger's restarts in one run.
struct LoggerWatch {
    restarts: Vec<LoggerRestart>,
    /// A restarted logger joins late: the start is sent again (the same t0; the
    /// others ignore a second one) until its status says it runs. When it was last sent.
    starting: Option<Instant>,
    /// Restarts allowed.
    max: u32,
}

impl LoggerWatch {
    /// Sends the start again every 50 ms until a restarted logger runs.
    fn confirm_start(&mut self, sv: &Supervisor, t0_mono_ns: u64) {
        let Some(sent) = self.starting else { return };
        let mut running = false;
        while let Ok(Some(v)) = sv.subs[ServiceKind::Logger as usize].try_recv() {
            running |= v.state == ServiceState::Running as u32;
        }
        if running {
            self.starting = None;
        } else if sent.elapsed() >= Duration::from_millis(50) {
            send_control_at(sv.control, RunCommand::Start, t0_mono_ns);
            self.starting = Some(Instant::now());
        }
    }

    /// A logger that died is started again into the next segment, up to `max`
    /// times; one more death fails the run.
    fn restart_if_dead(
        &mut self,
        sv: &Supervisor,
        logger: &mut Running,
        respawn_logger: &mut dyn FnMut(u32) -> Result<Child, LaunchError>,
        t0: Instant,
    ) -> Result<(), LaunchError> {
        let Ok(Some(s)) = logger.child.try_wait() else { return Ok(()) };
        let segment = self.restarts.len() as u32 + 1;
        if segment > self.max {
            logger.exited = Some(s);
            return Err(LaunchError::LoggerKeptDying { status: s, pid: logger.child.id(), restarts: self.max });
        }
        // What the dead one last said must not pass for the new one's status.
        while let Ok(Some(_)) = sv.subs[ServiceKind::Logger as usize].try_recv() {}
        logger.child = respawn_logger(segment)?;
        self.starting = Some(Instant::now() - Duration::from_secs(1));
        let why = describe(&s);
        eprintln!("kestrel up: the logger {why}; restarted into segment {segment}");
        let log = sv.opts.log.as_ref().map(|l| segment_path(l, segment).display().to_string());
        self.restarts.push(LoggerRestart { segment, died: why, at_wall_s: t0.elapsed().as_secs_f64(), log });
        Ok(())
    }
}

/// Per service: the config's request, the service's own report, and /proc.
fn sched_view(cfg: &Config, last: &[Option<ServiceStatus>], children: &[Running]) -> ServicesReport {
    let mut r = ServicesReport::default();
    for (i, k) in ServiceKind::ALL.iter().enumerate() {
        let pid = children[i].child.id();
        let st = last[i].unwrap_or_default();
        let want = cfg.sched.of(*k);
        let view = ServiceView {
            pid,
            tid: st.tid,
            config: SchedAsked { cpu: want.cpu.clone(), priority: want.priority },
            status: SchedReported {
                policy: st.policy,
                priority: st.priority,
                cpu: (st.cpu != u32::MAX).then_some(st.cpu),
                memory_locked: st.memory_locked == 1,
                sched_problems: st.sched_problems,
            },
            proc: rt::read_proc_sched(pid as i32, Some(st.tid as i32)).ok().map(|(policy, priority, cpu)| ProcSched { policy, priority, cpu }),
            steady_state: None,
            deadline_misses: None,
            cpu_time_s: None,
            timing_dropped: None,
            memory: None,
            context_switches_per_cycle: None,
        };
        r.by_service.insert(k.name().into(), view);
    }
    r
}

/// SIGTERM every live child by its pid, then SIGKILL what is left after 3 s; reap all.
/// The attitude service owns the motors and died: a SIGKILL leaves the PWM
/// repeating its last pulse, so the supervisor writes the minimum pulse on every
/// channel and disables them, at once (5 ms poll).
fn cut_motors(cfg: &Config) {
    if cfg.motors.output != kestrel_common::config::MotorOutput::SysfsPwm {
        return;
    }
    match kestrel_pwm::force_safe(&kestrel_attitude::motors::sysfs_config(cfg)) {
        Ok(()) => eprintln!("kestrel up: the attitude service died: every motor cut to {} µs, PWM disabled", cfg.motors.pulse_min_us),
        Err(e) => eprintln!("kestrel up: the attitude service died and the motors could NOT be cut: {e}"),
    }
}

/// The launcher's own emulated MTi (`rig.port = "emulated"`): `kestrel mti-emulator
/// --rig` on a Unix socket in the run's private scratch directory, joined to the
/// instance. Ended by its pid on drop (SIGTERM, SIGKILL after 2 s).
struct EmulatedMti {
    child: AuxProcess,
    link: PathBuf,
}

/// A process the launcher starts beside the services (the emulated MTi, the ground
/// link): ended by its pid on drop, SIGTERM first, SIGKILL after 2 s, and reaped.
struct AuxProcess(Child);

impl Drop for AuxProcess {
    fn drop(&mut self) {
        let c = &mut self.0;
        if let Ok(None) = c.try_wait() {
            // SAFETY: signalling our own child by its pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            let t = Instant::now();
            while matches!(c.try_wait(), Ok(None)) && t.elapsed() < Duration::from_secs(2) {
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = c.kill();
        }
        let _ = c.wait();
    }
}

/// `kestrel up --foxglove`: `kestrel bridge` on the instance, its report in the
/// scratch directory.
struct GroundLink {
    child: AuxProcess,
    report: PathBuf,
}

impl GroundLink {
    /// Started, and listening: its `ws://` line seen (forwarded to our stderr).
    fn start(opts: &UpOptions, instance: &str, dir: &Path) -> Result<Self, UpError> {
        use std::io::BufRead;
        let exe = std::env::current_exe().map_err(|e| UpError::Failed(format!("the ground link: {e}"), None))?;
        let report = dir.join("bridge.json");
        let mut cmd = Command::new(exe);
        let links = &opts.ground;
        kestrel_runtime::rt::spawned_by_us(&mut cmd).arg("bridge");
        if let Some(addr) = links.foxglove {
            cmd.arg(addr.to_string());
        }
        if let Some(to) = links.flightgear {
            cmd.arg("--flightgear").arg(to.to_string());
        }
        if let Some(p) = &links.kml {
            cmd.arg("--kml").arg(p);
        }
        if let Some(to) = links.mavlink {
            cmd.arg("--mavlink").arg(format!("udpout:{to}"));
        }
        cmd.args(["--instance", instance, "--with-parent", "--config"])
            .arg(&opts.config)
            .arg("--json")
            .arg(&report)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if links.foxglove.iter().chain(&links.flightgear).chain(&links.mavlink).any(|a| !a.ip().is_loopback()) {
            cmd.arg("--allow-remote");
        }
        let mut child = cmd.spawn().map_err(|e| UpError::Failed(format!("cannot start the ground link: {e}"), None))?;
        let stdout = child.stdout.take().expect("piped");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
                eprintln!("{line}");
                if line.contains(kestrel_bridge::link::READY_LINE) {
                    let _ = tx.send(());
                }
            }
        });
        let mut child = AuxProcess(child);
        let t = Instant::now();
        loop {
            if rx.recv_timeout(Duration::from_millis(20)).is_ok() {
                return Ok(Self { child, report });
            }
            if let Ok(Some(s)) = child.0.try_wait() {
                let msg = format!("the ground links {} before they were ready", describe(&s));
                return Err(if s.code() == Some(2) { UpError::Input(msg) } else { UpError::Failed(msg, None) });
            }
            if t.elapsed() > Duration::from_secs(15) {
                return Err(UpError::Failed("the ground links were not ready within 15 s".into(), None));
            }
        }
    }

    /// Ended (the run is over), and what it did.
    fn finish(self) -> Option<kestrel_bridge::link::BridgeReport> {
        let GroundLink { child, report } = self;
        drop(child);
        let text = std::fs::read_to_string(&report).ok()?;
        serde_json::from_str(&text).ok()
    }
}

impl EmulatedMti {
    fn start(opts: &UpOptions, cfg: &Config, instance: &str, dir: &Path) -> Result<Self, LaunchError> {
        let exe = std::env::current_exe().map_err(LaunchError::EmulatorBinary)?;
        // A Unix socket, not a pty: a pty's bytes reach the rig through a kernel worker
        // at normal priority, which the flight's own load on two CPUs held back for
        // milliseconds (IMU watchdog trips, deadline misses). A real MTi is a tty; the
        // pty path is flown by `kestrel mti-emulator --link` and its tests.
        let link = dir.join("mti.sock");
        let mut cmd = Command::new(exe);
        cmd.arg("mti-emulator")
            .arg("--config")
            .arg(&opts.config)
            .args(["--rig", "--instance", instance, "--socket"])
            .arg(&link)
            .arg("--json")
            .arg(dir.join("rig-truth.json"))
            .stdin(Stdio::null())
            .stderr(Stdio::inherit());
        // Its end-of-run report goes to our stderr: stdout is the run's report.
        if let Ok(fd) = std::os::fd::AsFd::as_fd(&std::io::stderr()).try_clone_to_owned() {
            cmd.stdout(Stdio::from(fd));
        }
        if let Some(p) = emulator_priority(cfg) {
            cmd.arg("--priority").arg(p.to_string());
        }
        let child = cmd.spawn().map_err(LaunchError::EmulatorSpawn)?;
        let mut m = EmulatedMti { child: AuxProcess(child), link };
        let t = Instant::now();
        while std::fs::symlink_metadata(&m.link).is_err() {
            if let Ok(Some(s)) = m.child.0.try_wait() {
                return Err(LaunchError::EmulatorEnded(s));
            }
            if t.elapsed() > Duration::from_secs(5) {
                return Err(LaunchError::EmulatorNoSocket);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(m)
    }
}

/// The emulated MTi's SCHED_FIFO priority: a real device keeps its own clock, so
/// above anything at normal priority, but 4 below the lowest real-time service, so
/// it never delays the flight. None when no service runs real-time.
fn emulator_priority(cfg: &Config) -> Option<i32> {
    [ServiceKind::Plant, ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude]
        .iter()
        .filter_map(|k| cfg.sched.of(*k).priority)
        .min()
        .map(|p| (p - 4).max(1))
}

fn stop_all(control: &kestrel_runtime::ipc::Pub<RunControl>, children: &mut [Running]) {
    send_control(control, RunCommand::Stop);
    for c in children.iter_mut().filter(|c| c.exited.is_none()) {
        if let Ok(Some(s)) = c.child.try_wait() {
            c.exited = Some(s);
            continue;
        }
        // SAFETY: signalling our own child by pid. SIGCONT first: a service a
        // `pause` fault (or anyone) stopped must run to act on the SIGTERM.
        unsafe {
            libc::kill(c.child.id() as i32, libc::SIGCONT);
            libc::kill(c.child.id() as i32, libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    while children.iter().any(|c| c.exited.is_none()) && Instant::now() < deadline {
        for c in children.iter_mut().filter(|c| c.exited.is_none()) {
            if let Ok(Some(s)) = c.child.try_wait() {
                c.exited = Some(s);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for c in children.iter_mut().filter(|c| c.exited.is_none()) {
        let _ = c.child.kill();
        c.exited = c.child.wait().ok();
    }
}

/// The run summary from the services' typed results: the plant's and the logger's
/// are required, and a plant that stopped short of its last tick fails the run.
fn assemble(
    cfg: &Config,
    results: &[Result<ServiceResult, ResultFileError>],
    wall_s: f64,
    mut services: ServicesReport,
) -> Result<RunSummary, LaunchError> {
    let plant_r = results[ServiceKind::Plant as usize].as_ref().map_err(|e| LaunchError::Result(e.clone()))?;
    let logger_r = results[ServiceKind::Logger as usize].as_ref().map_err(|e| LaunchError::Result(e.clone()))?;
    let plant = plant_r.plant.as_ref().ok_or(LaunchError::NoPlantFigures)?;
    let logger = logger_r.logger.as_ref().ok_or(LaunchError::NoLoggerFigures)?;
    if !plant.completed || plant.steps != cfg.steps() {
        return Err(LaunchError::PlantStoppedShort { steps: plant.steps, of: cfg.steps() });
    }
    let mut s = RunSummary::from_parts(
        cfg,
        cfg.run.mode.as_str(),
        plant.steps,
        logger.errors,
        logger.case3,
        logger.finite,
        plant.state_hash.clone(),
        wall_s,
        logger.s_hat_final,
    );
    s.effort = Some(logger.effort);
    // What the logger saw missing, split: ticks a late producer never published,
    // and samples a full buffer dropped.
    let mut ticks_skipped = 0;
    for t in topology::topic_infos().into_iter().filter(|t| t.class == topology::TopicClass::Data) {
        let (topology::Producer::Service(k), Some(c)) = (t.producer, logger.topics.get(t.name)) else { continue };
        let skipped = results[k as usize].as_ref().map_or(0, |r| r.skipped_ticks);
        ticks_skipped += skipped.min(c.lost);
    }
    s.ipc = Some(IpcSummary {
        events: cfg.ipc.events.as_str(),
        deadline_misses: plant_r.deadline_misses,
        samples_lost: logger.samples_lost,
        ticks_skipped,
        samples_dropped: logger.samples_lost.saturating_sub(ticks_skipped),
        e2e_latency_us: plant.e2e_latency_us,
        wall_s,
        realtime_factor: s.realtime_factor,
    });
    services.logger_topics = Some(logger.topics.clone());
    services.logger_ticks_matched = Some(logger.ticks_matched);
    s.services = Some(services);
    s.log = logger.log.clone();
    s.imu_link = results[ServiceKind::Rig as usize].as_ref().ok().and_then(|r| r.serial.clone());
    s.faults = Some(
        ServiceKind::ALL
            .iter()
            .zip(results)
            .filter_map(|(k, r)| r.as_ref().ok().map(|r| (k, r)))
            .map(|(k, r)| {
                (k.name().to_string(), ServiceFaults { counts: r.faults, rejected_inputs: r.rejected_inputs.clone() })
            })
            .collect(),
    );
    Ok(s)
}

/// Remove the scratch directory an earlier launcher of this instance recorded in the
/// lock file, if it is still there: exactly that path, and only if it lies in this
/// user's runtime directory (we hold the instance's lock, so no launcher uses it).
fn remove_scratch_named_in(lock: &mut std::fs::File) {
    use std::io::{Read, Seek};
    let mut text = String::new();
    if lock.seek(std::io::SeekFrom::Start(0)).is_err() || lock.read_to_string(&mut text).is_err() {
        return;
    }
    let recorded = PathBuf::from(text.lines().next().unwrap_or("").trim());
    let Ok(base) = rt::user_runtime_dir() else { return };
    if recorded.parent() == Some(base.as_path()) && recorded.is_dir() && !recorded.is_symlink() {
        let _ = std::fs::remove_dir_all(&recorded);
    }
}

/// Record this run's scratch directory in the instance's lock file, and the
/// scenario it flies (where `kestrel bridge --instance` finds it).
fn record_scratch_in(lock: &mut std::fs::File, dir: &Path, config: &Path) {
    use std::io::{Seek, Write};
    let _ = lock.set_len(0);
    let _ = lock.seek(std::io::SeekFrom::Start(0));
    let config = std::fs::canonicalize(config).unwrap_or_else(|_| config.to_path_buf());
    let _ = writeln!(lock, "{}\n{}", dir.display(), config.display());
}

/// The scenario a running instance's `kestrel up` was given (from its lock file).
pub fn instance_scenario(instance: &str) -> Result<PathBuf, LaunchError> {
    let base = rt::user_runtime_dir().map_err(LaunchError::RuntimeDir)?;
    let path = base.join(format!("instance-{instance}.lock"));
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(source) => return Err(LaunchError::LockFile { instance: instance.to_string(), path, source }),
    };
    text.lines()
        .nth(1)
        .filter(|l| !l.is_empty())
        .map(PathBuf::from)
        .ok_or_else(|| LaunchError::NoScenarioRecorded { instance: instance.to_string() })
}
