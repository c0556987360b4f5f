//! `kestrel bench`: the topology's figures measured side by side in one run, on the
//! same machine and CPUs — the lockstep topology against the single-process
//! simulator, and realtime end-to-end latency against a raw iceoryx2 ping-pong with
//! the same scheduling (ratios, not bare times: these machines are shared and noisy).

use crate::launcher::{up, UpError, UpOptions, MAX_LOGGER_RESTARTS};
use crate::sim::Simulation;
use hdrhistogram::Histogram;
use kestrel_common::config::{Config, Mode};
use kestrel_runtime::ipc::Bus;
use kestrel_runtime::rt::{self, mono_now_ns, SchedRequest};
use kestrel_common::samples::{RigState, ServiceKind};
use kestrel_common::topology::{Producer, Topic, TopicClass};
use kestrel_runtime::ipc::Depth;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

// The ping-pong's own topics, in an instance of their own: the parent plays the
// plant (the time master), the echo the attitude service.
const PING: Topic<RigState> = Topic::new("bench/ping", Producer::Service(ServiceKind::Plant), &[ServiceKind::Attitude], TopicClass::Data, false);
const PONG: Topic<RigState> = Topic::new("bench/pong", Producer::Service(ServiceKind::Attitude), &[ServiceKind::Plant], TopicClass::Data, false);

/// Why `kestrel bench` (or its ping-pong echo) could not measure.
#[derive(Debug)]
pub enum BenchError {
    /// An IPC call of the ping-pong failed.
    Ipc(kestrel_runtime::ipc::IpcError),
    /// An I/O call without a file to name (the own binary, a child, a write).
    Io(std::io::Error),
    /// A file, named, that could not be read.
    File { path: PathBuf, source: std::io::Error },
    /// The ping-pong's parent thread panicked.
    PingThreadPanicked,
    /// A flight of the bench failed (its message as `kestrel up` says it).
    Flight(UpError),
    /// A run's JSON is not a run object.
    RunJson { path: PathBuf, source: serde_json::Error },
    /// A realtime flight reported no ipc block.
    NoIpcBlock,
    /// A run of `--scale` reported no ipc block.
    NoIpcBlockIn(PathBuf),
    /// The logged run of `--scale` reported no ipc block.
    LoggedRunNoIpcBlock,
    /// The logged run of `--scale` reported no logger CPU time.
    LoggedRunNoLoggerCpu,
    /// The `kestrel` binary cannot find itself.
    KestrelBinary(std::io::Error),
    /// A scratch directory could not be made.
    ScratchDir(std::io::Error),
    /// A scenario could not be written out as TOML.
    Toml(toml::ser::Error),
    /// The scenario of `--scale` does not load.
    Config(kestrel_common::config::ConfigError),
    /// No free loopback port for the ground link.
    FreePort(std::io::Error),
    /// The stalled client of the load runs.
    StalledClient(crate::stalled_client::StalledClientError),
    /// One of the three load runs is missing.
    LoadRunMissing,
    /// A `kestrel up` of `--scale` could not be started.
    SpawnUp(std::io::Error),
    /// One of `n` instances flying side by side failed.
    InstanceFailed { n: usize, status: std::process::ExitStatus },
    /// The logged instance of `--scale` failed.
    LoggedInstanceFailed(std::process::ExitStatus),
    /// The log of `--scale` could not be read.
    Log(kestrel_flightlog::LogError),
    /// A `kestrel` build wrote no run JSON.
    NoRunJson { kestrel: PathBuf, status: std::process::ExitStatus, source: std::io::Error },
    /// A `kestrel` build wrote a run JSON that is not one.
    BadRunJson { kestrel: PathBuf, source: serde_json::Error },
    /// `--against DIR`: there is no `DIR/kestrel`.
    NoOtherBuild(PathBuf),
}

impl std::fmt::Display for BenchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Io(e) => write!(f, "{e}"),
            Self::File { path, source } => write!(f, "{}: {source}", path.display()),
            Self::PingThreadPanicked => f.write_str("ping thread panicked"),
            Self::Flight(UpError::Input(m) | UpError::Failed(m, _)) => f.write_str(m),
            Self::RunJson { path, source } => write!(f, "{}: {source}", path.display()),
            Self::NoIpcBlock => f.write_str("no ipc block"),
            Self::NoIpcBlockIn(p) => write!(f, "{}: no ipc block", p.display()),
            Self::LoggedRunNoIpcBlock => f.write_str("the logged run has no ipc block"),
            Self::LoggedRunNoLoggerCpu => f.write_str("the logged run reports no logger CPU time"),
            Self::KestrelBinary(e) => write!(f, "cannot find the kestrel binary: {e}"),
            Self::ScratchDir(e) => write!(f, "scratch directory: {e}"),
            Self::Toml(e) => write!(f, "{e}"),
            Self::Config(e) => write!(f, "{e}"),
            Self::FreePort(e) => write!(f, "a free port: {e}"),
            Self::StalledClient(e) => write!(f, "{e}"),
            Self::LoadRunMissing => f.write_str("a load run is missing"),
            Self::SpawnUp(e) => write!(f, "cannot start kestrel up: {e}"),
            Self::InstanceFailed { n, status } => write!(f, "an instance of {n} failed ({status})"),
            Self::LoggedInstanceFailed(status) => write!(f, "the logged instance failed ({status})"),
            Self::Log(e) => write!(f, "{e}"),
            Self::NoRunJson { kestrel, status, source } => write!(f, "{} wrote no run JSON ({status}): {source}", kestrel.display()),
            Self::BadRunJson { kestrel, source } => write!(f, "{}: bad run JSON: {source}", kestrel.display()),
            Self::NoOtherBuild(p) => write!(f, "{} does not exist", p.display()),
        }
    }
}

impl std::error::Error for BenchError {}

/// A bench that could not measure failed (exit 1), as `kestrel bench` says today.
impl From<BenchError> for crate::CliError {
    fn from(e: BenchError) -> Self {
        crate::CliError::Failed(e.to_string())
    }
}

impl From<kestrel_runtime::ipc::IpcError> for BenchError {
    fn from(e: kestrel_runtime::ipc::IpcError) -> Self {
        BenchError::Ipc(e)
    }
}

/// Why a syscall count could not be made (written into the report as its text).
#[derive(Debug)]
enum CountError {
    NoPerf,
    Perf(std::io::Error),
    PerfFailed(std::process::ExitStatus),
    CountedRun(BenchError),
    NoTicks,
    Counts(std::io::Error),
    NoCount,
    BadCount(String),
}

impl std::fmt::Display for CountError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoPerf => f.write_str("perf is not installed"),
            Self::Perf(e) => write!(f, "perf: {e}"),
            Self::PerfFailed(status) => write!(f, "perf stat -- kestrel up: {status}"),
            Self::CountedRun(e) => write!(f, "the counted run: {e}"),
            Self::NoTicks => f.write_str("the counted run flew no ticks"),
            Self::Counts(e) => write!(f, "perf's counts: {e}"),
            Self::NoCount => f.write_str("perf counted no raw_syscalls:sys_enter"),
            Self::BadCount(field) => write!(
                f,
                "raw_syscalls:sys_enter: `{field}` (is the tracepoint open to this user? kernel.perf_event_paranoid)"
            ),
        }
    }
}

/// The echo side of the ping-pong (a hidden subcommand, run as a child process):
/// pinned and prioritised like the attitude service.
pub fn pingpong_echo(instance: &str, cpu: Option<usize>, priority: Option<i32>) -> Result<(), BenchError> {
    rt::install_termination_handler();
    rt::die_with_parent();
    let bus = Bus::open(instance, "echo", Mode::Realtime)?;
    let ping = bus.subscriber(PING, Depth::Consumer)?;
    let pong = bus.publisher(PONG)?;
    let inbox = bus.inbox_listener(ServiceKind::Attitude)?;
    let r = rt::apply(&SchedRequest { cpu, fifo_priority: priority, mlockall: true, prefault_stack_bytes: 64 * 1024 });
    for p in &r.problems {
        eprintln!("echo: scheduling: {p}");
    }
    while !rt::termination_requested() {
        inbox.wait(Duration::from_millis(100))?;
        while let Some(s) = ping.try_recv()? {
            if s.header.seq == u64::MAX {
                return Ok(());
            }
            pong.send(s)?;
        }
    }
    Ok(())
}

/// One-hop latency distribution (round trip / 2) of `n` pings at the tick rate.
fn pingpong(cfg: &Config, n: u64) -> Result<Histogram<u64>, BenchError> {
    // Under the idle-state request a realtime flight of `cfg` holds, as that flight
    // had it: the raw hops and the chain's are measured on the same machine state.
    let _idle = cfg.sched.cpu_dma_latency_us.held_us().and_then(|us| rt::CpuDmaLatencyRequest::hold(us).ok());
    let instance = format!("b{}", std::process::id());
    let _ = Bus::cleanup_dead_nodes(&instance);
    let cpu = Some(kestrel_runtime::service::auto_cpu_of(ServiceKind::Plant));
    let (p_prio, e_prio) = (cfg.sched.plant.priority, cfg.sched.attitude.priority);
    let exe = std::env::current_exe().map_err(BenchError::Io)?;
    let mut cmd = Command::new(exe);
    kestrel_runtime::rt::spawned_by_us(&mut cmd).args(["__pingpong-echo", "--instance", &instance]);
    if let Some(c) = cpu {
        cmd.args(["--cpu", &c.to_string()]);
    }
    if let Some(p) = e_prio {
        cmd.args(["--priority", &p.to_string()]);
    }
    if cfg.ipc.events == kestrel_common::config::EventsBackend::Futex {
        Bus::create_futex_inboxes(&instance)?;
    }
    let mut child = match cmd.stdin(Stdio::null()).stdout(Stdio::null()).spawn() {
        Ok(c) => c,
        Err(e) => {
            Bus::remove_stale(&instance);
            return Err(BenchError::Io(e));
        }
    };
    // Apply our scheduling on a thread of its own, so the caller's thread keeps its.
    let dt = cfg.dt_ns();
    // iceoryx2 ports stay on the thread that made them: the whole parent side lives
    // on this thread.
    let inst = instance.clone();
    let h = std::thread::scope(|s| {
        s.spawn(move || ping_side(&inst, cpu, p_prio, dt, n))
            .join()
            .unwrap_or_else(|_| Err(BenchError::PingThreadPanicked))
    });
    if h.is_err() {
        let _ = child.kill();
    }
    let _ = child.wait();
    Bus::remove_stale(&instance);
    h
}

/// The parent side of the ping-pong, on a thread of its own (its scheduling applied
/// to it alone): `n` pings at one per tick `dt`, each answered within a tick or lost.
fn ping_side(inst: &str, cpu: Option<usize>, p_prio: Option<i32>, dt: u64, n: u64) -> Result<Histogram<u64>, BenchError> {
    let bus = Bus::open(inst, "parent", Mode::Realtime)?;
    let ping = bus.publisher(PING)?;
    let pong = bus.subscriber(PONG, Depth::Consumer)?;
    let inbox = bus.inbox_listener(ServiceKind::Plant)?;
    let r = rt::apply(&SchedRequest { cpu, fifo_priority: p_prio, mlockall: true, prefault_stack_bytes: 64 * 1024 });
    for p in &r.problems {
        eprintln!("bench: scheduling: {p}");
    }
    let mut h = kestrel_runtime::latency_histogram();
    std::thread::sleep(Duration::from_millis(200)); // the echo connects
    let t0 = mono_now_ns() + 10_000_000;
    let mut k = 0;
    let mut lost = 0;
    while k < n {
        rt::sleep_until_ns(t0 + k * dt);
        let sent = ping
            .send(RigState { header: kestrel_common::samples::Header { seq: k, ..Default::default() }, ..Default::default() })?;
        let deadline = sent + dt;
        let mut got = false;
        while !got && mono_now_ns() < deadline {
            inbox.wait(Duration::from_nanos(deadline.saturating_sub(mono_now_ns())))?;
            while let Some(s) = pong.try_recv()? {
                if s.header.seq == k {
                    let _ = h.record(((mono_now_ns() - sent) / 2).max(1));
                    got = true;
                }
            }
        }
        lost += !got as u64;
        k += 1;
    }
    if lost > 0 {
        eprintln!("bench: {lost} of {n} pings got no answer within a tick");
    }
    let _ = ping.send(RigState {
        header: kestrel_common::samples::Header { seq: u64::MAX, ..Default::default() },
        ..Default::default()
    });
    Ok(h)
}

/// A figure that may be missing from a run (NaN: it could not be measured), written
/// as JSON `null` and read back as NaN.
mod nan_f64 {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(*v)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// p50 … max of a latency, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    #[serde(with = "nan_f64")]
    pub p50: f64,
    #[serde(with = "nan_f64")]
    pub p99: f64,
    #[serde(with = "nan_f64")]
    pub p999: f64,
    #[serde(with = "nan_f64")]
    pub max: f64,
}

impl Quantiles {
    fn of(h: &Histogram<u64>, scale: f64) -> Self {
        let q = |p: f64| h.value_at_quantile(p) as f64 * 1e-3 * scale;
        Self { p50: q(0.5), p99: q(0.99), p999: q(0.999), max: h.max() as f64 * 1e-3 * scale }
    }
    fn from_us(l: &kestrel_common::results::LatencyUs) -> Self {
        Self { p50: l.p50, p99: l.p99, p999: l.p999, max: l.max }
    }
}

/// `kestrel bench`: the targets first, then both event backends side by side, the
/// lockstep waits and the observers' cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub targets: Targets,
    pub lockstep_s: f64,
    pub realtime_s: f64,
    #[serde(with = "nan_f64")]
    pub sim_realtime_factor: f64,
    pub backends: Backends,
    pub futex_over_unix_datagram: BackendRatios,
    pub lockstep_waits: LockstepWaits,
    pub load: LoadRuns,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Backends {
    pub unix_datagram: BackendRuns,
    pub futex: BackendRuns,
}

/// One event backend: a lockstep and a realtime flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BackendRuns {
    pub lockstep: LockstepFlight,
    pub realtime: RealtimeFlight,
}

/// Per real-time service, context switches (voluntary + involuntary) per cycle;
/// None where the service reported none.
pub type SwitchesPerCycle = std::collections::BTreeMap<String, Option<f64>>;

/// The lockstep topology against the single-process sim: [`ROUNDS`] rounds of the
/// sim then the topology; the figures are the median round's (by the ratio).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LockstepFlight {
    pub context_switches_per_cycle: SwitchesPerCycle,
    #[serde(with = "nan_f64")]
    pub topology_realtime_factor: f64,
    #[serde(with = "nan_f64")]
    pub sim_realtime_factor: f64,
    #[serde(with = "nan_f64")]
    pub topology_over_sim: f64,
    /// Every round's topology / sim, in the order flown.
    pub topology_over_sim_rounds: Vec<f64>,
    /// In every round.
    pub same_state_hash: bool,
}

/// The realtime chain against the raw ping-pong: [`ROUNDS`] rounds of a flight then
/// the ping-pong; the latencies are the median round's (by the p50 ratio), the p99
/// ratio the median of the rounds'.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealtimeFlight {
    pub context_switches_per_cycle: SwitchesPerCycle,
    /// Over all rounds.
    pub deadline_misses: u64,
    pub samples_lost: u64,
    pub e2e_latency_us: Quantiles,
    pub raw_hop_latency_us: Quantiles,
    pub raw_three_hops_us: Quantiles,
    #[serde(with = "nan_f64")]
    pub e2e_p50_over_three_raw_hops: f64,
    #[serde(with = "nan_f64")]
    pub e2e_p99_over_three_raw_hops_p99: f64,
    /// Every round's (p50 ratio, p99 ratio), in the order flown.
    pub rounds: Vec<(f64, f64)>,
}

/// One figure against its target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Target {
    #[serde(with = "nan_f64")]
    pub value: f64,
    /// The value must be at most this …
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_most: Option<f64>,
    /// … or at least this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_least: Option<f64>,
    pub met: bool,
}

impl Target {
    fn at_most(value: f64, bound: f64) -> Self {
        Self { value, at_most: Some(bound), at_least: None, met: value <= bound }
    }
    fn at_least(value: f64, bound: f64) -> Self {
        Self { value, at_most: None, at_least: Some(bound), met: value >= bound }
    }
}

impl std::fmt::Display for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mark = if self.met { '✓' } else { '✗' };
        match (self.at_most, self.at_least) {
            (Some(b), _) => write!(f, "{:.2} (≤ {b}) {mark}", self.value),
            (_, Some(b)) => write!(f, "{:.3} (≥ {b}) {mark}", self.value),
            _ => write!(f, "{:.2}", self.value),
        }
    }
}

/// What the chain is held to, on the default wake-ups (futex), in this run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Targets {
    /// Realtime state → actuator p50 against three raw hops' p50.
    pub e2e_p50_over_three_raw_hops: Target,
    /// Its p99 against three raw hops' p99.
    pub e2e_p99_over_three_raw_hops_p99: Target,
    /// The lockstep topology's speed against the single-process sim's.
    pub lockstep_topology_over_sim: Target,
}

/// The targets (the chain's floor on one CPU is four process switches against the
/// raw hops' three; see docs/design.md §3.4).
pub const E2E_P50_TARGET: f64 = 1.3;
pub const E2E_P99_TARGET: f64 = 1.5;
pub const LOCKSTEP_TARGET: f64 = 0.2;

impl Targets {
    fn of(futex: &BackendRuns) -> Self {
        Self {
            e2e_p50_over_three_raw_hops: Target::at_most(futex.realtime.e2e_p50_over_three_raw_hops, E2E_P50_TARGET),
            e2e_p99_over_three_raw_hops_p99: Target::at_most(futex.realtime.e2e_p99_over_three_raw_hops_p99, E2E_P99_TARGET),
            lockstep_topology_over_sim: Target::at_least(futex.lockstep.topology_over_sim, LOCKSTEP_TARGET),
        }
    }
}

/// futex / unix_datagram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BackendRatios {
    #[serde(with = "nan_f64")]
    pub lockstep_speed: f64,
    #[serde(with = "nan_f64")]
    pub e2e_p50: f64,
    #[serde(with = "nan_f64")]
    pub e2e_p99: f64,
    #[serde(with = "nan_f64")]
    pub raw_hop_p50: f64,
    #[serde(with = "nan_f64")]
    pub raw_hop_p99: f64,
}

/// Lockstep waits that yield once against waits that sleep at once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LockstepWaits {
    pub syscalls_per_tick: SyscallCounts,
    pub yielding_services: Vec<String>,
    pub runs: u32,
    #[serde(rename = "yield")]
    pub yielding: Factors,
    #[serde(rename = "sleep")]
    pub sleeping: Factors,
    #[serde(with = "nan_f64")]
    pub yield_over_sleep: f64,
    pub same_state_hash: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyscallCounts {
    #[serde(rename = "yield")]
    pub yielding: Counted,
    #[serde(rename = "sleep")]
    pub sleeping: Counted,
}

/// A count, or why it could not be made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Counted {
    Count(f64),
    NotCounted { error: String },
}

impl std::fmt::Display for Counted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Counted::Count(n) => write!(f, "{n:.2}"),
            Counted::NotCounted { error } => write!(f, "not counted ({error})"),
        }
    }
}

/// Realtime factors of runs, and their median.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Factors {
    pub realtime_factor: Vec<f64>,
    #[serde(with = "nan_f64")]
    pub median: f64,
}

/// Realtime case 1 plain, with `--log`, with a stalled ground-link client, and with
/// each of the virtual clients and the ground station alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadRuns {
    pub plain: LoadRun,
    pub log: LoadRun,
    pub stalled_client: LoadRun,
    /// `--flightgear` to a peer that never reads.
    pub flightgear: LoadRun,
    /// `--mavlink` to a ground station that never reads.
    pub mavlink: LoadRun,
    /// `--kml`.
    pub kml: LoadRun,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadRun {
    pub deadline_misses: u64,
    pub ticks_skipped: u64,
    pub samples_dropped: u64,
    pub e2e_latency_us: Quantiles,
    /// The plain flight: the bare loop beside it in the same windows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_window: Option<SameWindowFigures>,
    /// `--log`: the log's growth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_mb_per_s: Option<f64>,
    /// The stalled client: what the link offered it.
    #[serde(flatten)]
    pub client: Option<ClientLoad>,
    /// The virtual clients: what they sent and wrote.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub virtual_clients: Option<VirtualClientsLoad>,
    /// What the flight held in memory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint: Option<Footprint>,
}

pub use crate::summary::Footprint;

/// What a small board can afford (issue targets): all five services' locked
/// memory, the logger's, and the instance's /dev/shm, MB.
pub const LOCKED_TARGET_MB: f64 = 100.0;
pub const LOGGER_TARGET_MB: f64 = 40.0;
pub const SHM_TARGET_MB: f64 = 16.0;

/// The table `kestrel bench` prints, with the targets.
fn footprint_table(f: &Footprint, flight: &str) -> String {
    let mb = |kib: u64| kib as f64 / 1024.0;
    let mut s = format!("memory ({flight}): per service at its end, MB\n");
    s += "  service      peak RSS    locked  shared (iceoryx2)  threads\n";
    for k in ServiceKind::ALL {
        if let Some(m) = f.services.get(k.name()) {
            s += &format!("  {:<10}{:>11.1}{:>10.1}{:>19.1}{:>9}\n", k.name(), mb(m.peak_rss_kib), mb(m.locked_kib), mb(m.shmem_kib), m.threads);
        }
    }
    let logger = f.services.get(ServiceKind::Logger.name()).map_or(0.0, |m| mb(m.locked_kib));
    let mark = |ok: bool| if ok { "✓" } else { "✗" };
    s += &format!(
        "  {} all five locked {:.1} MB (target ≤ {LOCKED_TARGET_MB}); {} the logger {:.1} MB (≤ {LOGGER_TARGET_MB}); {} the instance's /dev/shm {:.1} MB (≤ {SHM_TARGET_MB})\n",
        mark(f.locked_mb() <= LOCKED_TARGET_MB),
        f.locked_mb(),
        mark(logger <= LOGGER_TARGET_MB),
        logger,
        mark(mb(f.shm_kib) <= SHM_TARGET_MB),
        mb(f.shm_kib)
    );
    s
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SameWindowFigures {
    #[serde(with = "nan_f64")]
    pub plant_p99_over_probe_p99: f64,
    pub deadline_misses: u64,
    pub probe_over_tick: u64,
    pub windows: usize,
    pub probe_wake_us: crate::jitter::Percentiles,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClientLoad {
    pub client_channels: usize,
    pub offered: u64,
    pub slow_client_reports: u64,
    pub bridge_max_rss_mib: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VirtualClientsLoad {
    pub flightgear_sent: u64,
    pub flightgear_send_errors: u64,
    pub kml_writes: u64,
    pub kml_points: u64,
    #[serde(default)]
    pub mavlink_sent: u64,
    pub bridge_max_rss_mib: f64,
}

/// What a run object is read back for here.
#[derive(Debug, Clone, Deserialize)]
struct RunFigures {
    steps: u64,
    #[serde(with = "nan_f64")]
    realtime_factor: f64,
    state_hash: String,
    ipc: Option<RunWall>,
    services: Option<crate::summary::ServicesReport>,
}

#[derive(Debug, Clone, Deserialize)]
struct RunWall {
    wall_s: f64,
}

fn read_run(json: &Path) -> Result<RunFigures, BenchError> {
    let text = std::fs::read_to_string(json).map_err(|source| BenchError::File { path: json.to_path_buf(), source })?;
    serde_json::from_str(&text).map_err(|source| BenchError::RunJson { path: json.to_path_buf(), source })
}

fn switches(s: &crate::summary::RunSummary) -> SwitchesPerCycle {
    ServiceKind::REALTIME
        .iter()
        .map(|k| {
            let c = s.services.as_ref().and_then(|v| v.by_service.get(k.name())).and_then(|v| v.context_switches_per_cycle);
            (k.name().to_string(), c.map(|c| c.voluntary + c.involuntary))
        })
        .collect()
}

/// Both event backends side by side in one run: per backend [`ROUNDS`] rounds of the
/// single-process sim and a lockstep flight, and as many of a realtime flight and the
/// raw ping-pong; then the ratios futex / unix datagram (of the median rounds).
/// What `kestrel bench` flies, and how long (the CLI's defaults, and the README's
/// account of the run: `tools/tests/it/readme.rs` checks it against these).
pub const LOCKSTEP_S: f64 = 140.0;
pub const REALTIME_S: f64 = 6.0;
/// Lockstep flights of each kind of wait (yield first, sleep at once).
pub const WAIT_RUNS: u32 = 3;
/// The realtime flights of what observing costs: not observed, `--log`, and a
/// Foxglove client that reads nothing.
pub const OBSERVED: [&str; 6] = ["plain", "log", "stalled_client", "flightgear", "mavlink", "kml"];

pub fn bench(config: &Path, cfg: &Config, lockstep_s: f64, realtime_s: f64) -> Result<BenchReport, BenchError> {
    use kestrel_common::config::EventsBackend;
    let fly = |events| -> Result<BackendRuns, BenchError> {
        Ok(BackendRuns { lockstep: lockstep_rounds(config, cfg, events, lockstep_s)?, realtime: realtime_rounds(config, cfg, events, realtime_s)? })
    };
    let backends = Backends { unix_datagram: fly(EventsBackend::UnixDatagram)?, futex: fly(EventsBackend::Futex)? };
    let (u, f) = (&backends.unix_datagram, &backends.futex);
    let ratios = BackendRatios {
        lockstep_speed: f.lockstep.topology_realtime_factor / u.lockstep.topology_realtime_factor,
        e2e_p50: f.realtime.e2e_latency_us.p50 / u.realtime.e2e_latency_us.p50,
        e2e_p99: f.realtime.e2e_latency_us.p99 / u.realtime.e2e_latency_us.p99,
        raw_hop_p50: f.realtime.raw_hop_latency_us.p50 / u.realtime.raw_hop_latency_us.p50,
        raw_hop_p99: f.realtime.raw_hop_latency_us.p99 / u.realtime.raw_hop_latency_us.p99,
    };
    let lockstep_waits = yield_against_sleep(cfg, lockstep_s, WAIT_RUNS)?;
    let load = load_runs(config, cfg, realtime_s)?;
    Ok(BenchReport {
        targets: Targets::of(f),
        lockstep_s,
        realtime_s,
        sim_realtime_factor: f.lockstep.sim_realtime_factor,
        backends,
        futex_over_unix_datagram: ratios,
        lockstep_waits,
        load,
    })
}

/// Rounds of each side-by-side comparison. A round measures its two figures one
/// right after the other and the report takes the median round's ratio: on a shared
/// machine the speed drifts by a third over minutes, and a ratio of figures taken
/// minutes apart measures the drift.
pub const ROUNDS: usize = 3;

/// The bench's `kestrel up` of `config` in `mode` for `duration` s.
fn bench_up(config: &Path, mode: Mode, duration: f64) -> UpOptions {
    UpOptions {
        config: config.to_path_buf(),
        mode: Some(mode),
        duration: Some(duration),
        instance: None,
        log: None,
        ground: Default::default(),
        ready_timeout: Duration::from_secs(20),
        max_logger_restarts: MAX_LOGGER_RESTARTS,
        watch_resources: false,
    }
}

/// `cfg` for a bench flight in `mode` of `duration` s on the wake-ups `events` (the
/// launcher's config decides the instance's: it creates the futex inboxes, or not).
fn flight_config(cfg: &Config, mode: Mode, duration: f64, events: kestrel_common::config::EventsBackend) -> Config {
    let mut c = cfg.clone();
    c.run.mode = mode;
    c.run.duration_s = duration;
    c.run.window_start_s = c.run.window_start_s.min(duration * 0.5);
    c.ipc.events = events;
    c
}

/// The index of the median of `v` (the lower one of an even count).
fn median_index(v: &[f64]) -> usize {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    order[(v.len().max(1) - 1) / 2]
}

/// [`ROUNDS`] rounds of the single-process sim then the lockstep topology.
fn lockstep_rounds(config: &Path, cfg: &Config, events: kestrel_common::config::EventsBackend, lockstep_s: f64) -> Result<LockstepFlight, BenchError> {
    let c = flight_config(cfg, Mode::Lockstep, lockstep_s, events);
    let (mut sims, mut flights) = (Vec::new(), Vec::new());
    for _ in 0..ROUNDS {
        sims.push(Simulation::run(&c, c.steps()));
        flights.push(up(&bench_up(config, Mode::Lockstep, lockstep_s), &c).map_err(BenchError::Flight)?);
    }
    let ratios: Vec<f64> = sims.iter().zip(&flights).map(|(s, f)| f.realtime_factor / s.realtime_factor).collect();
    let i = median_index(&ratios);
    Ok(LockstepFlight {
        context_switches_per_cycle: switches(&flights[i]),
        topology_realtime_factor: flights[i].realtime_factor,
        sim_realtime_factor: sims[i].realtime_factor,
        topology_over_sim: ratios[i],
        same_state_hash: sims.iter().zip(&flights).all(|(s, f)| f.state_hash == s.state_hash),
        topology_over_sim_rounds: ratios,
    })
}

/// [`ROUNDS`] rounds of a realtime flight then the raw ping-pong (half as long).
fn realtime_rounds(config: &Path, cfg: &Config, events: kestrel_common::config::EventsBackend, realtime_s: f64) -> Result<RealtimeFlight, BenchError> {
    let c = flight_config(cfg, Mode::Realtime, realtime_s, events);
    let (mut flights, mut hops, mut rounds) = (Vec::new(), Vec::new(), Vec::new());
    let (mut misses, mut lost) = (0, 0);
    for _ in 0..ROUNDS {
        let real = up(&bench_up(config, Mode::Realtime, realtime_s), &c).map_err(BenchError::Flight)?;
        let hop = pingpong(&c, (realtime_s * 0.5 / cfg.run.dt_s) as u64)?;
        let ipc = real.ipc.as_ref().ok_or(BenchError::NoIpcBlock)?;
        let three = |q: f64| hop.value_at_quantile(q) as f64 * 1e-3 * 3.0;
        rounds.push((ipc.e2e_latency_us.p50 / three(0.5), ipc.e2e_latency_us.p99 / three(0.99)));
        misses += ipc.deadline_misses;
        lost += ipc.samples_lost;
        flights.push(Quantiles::from_us(&ipc.e2e_latency_us));
        hops.push((hop, switches(&real)));
    }
    let i = median_index(&rounds.iter().map(|r| r.0).collect::<Vec<_>>());
    let p99s: Vec<f64> = rounds.iter().map(|r| r.1).collect();
    let (hop, sw) = &hops[i];
    Ok(RealtimeFlight {
        context_switches_per_cycle: sw.clone(),
        deadline_misses: misses,
        samples_lost: lost,
        e2e_latency_us: flights[i],
        raw_hop_latency_us: Quantiles::of(hop, 1.0),
        raw_three_hops_us: Quantiles::of(hop, 3.0),
        e2e_p50_over_three_raw_hops: rounds[i].0,
        e2e_p99_over_three_raw_hops_p99: p99s[median_index(&p99s)],
        rounds,
    })
}

/// Lockstep on the futex inboxes, waits that yield once before they sleep
/// (`ipc.lockstep_yield`) against waits that sleep at once, `runs` flights each,
/// alternating, with this build.
fn yield_against_sleep(cfg: &Config, lockstep_s: f64, runs: u32) -> Result<LockstepWaits, BenchError> {
    let me = std::env::current_exe().map_err(BenchError::KestrelBinary)?;
    let dir = rt::private_dir("kestrel-bench-waits").map_err(BenchError::ScratchDir)?;
    let result = (|| {
        let write = |name: &str, yield_first: bool| -> Result<std::path::PathBuf, BenchError> {
            let mut c = flight_config(cfg, Mode::Lockstep, lockstep_s, kestrel_common::config::EventsBackend::Futex);
            c.ipc.lockstep_yield = yield_first;
            // At SCHED_FIFO nothing yields: both would fly alike.
            c.sched.fifo_in_lockstep = false;
            let path = dir.join(name);
            std::fs::write(&path, toml::to_string(&c).map_err(BenchError::Toml)?).map_err(BenchError::Io)?;
            Ok(path)
        };
        let yielding = write("yield.toml", true)?;
        let sleeping = write("sleep.toml", false)?;
        let (mut y, mut z, mut hashes) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..runs {
            // Each goes first every other time, so neither always follows the other.
            for yielding_now in [i % 2 == 1, i % 2 == 0] {
                let (config, tag) = if yielding_now { (&yielding, "by") } else { (&sleeping, "bz") };
                let (f, h) = lockstep_run(&me, config, lockstep_s, &format!("{tag}{i}x"))?;
                if yielding_now { y.push(f) } else { z.push(f) }
                hashes.push(h);
            }
        }
        // Which chain services yield under that config (at a normal policy, as forced).
        let mut c = cfg.clone();
        c.run.mode = Mode::Lockstep;
        c.sched.fifo_in_lockstep = false;
        let yielders: Vec<String> = ServiceKind::ALL
            .iter()
            .filter(|k| kestrel_runtime::service::lockstep_yield(**k, &c, libc::SCHED_OTHER))
            .map(|k| k.name().to_string())
            .collect();
        let (my, mz) = (median(y.clone()), median(z.clone()));
        // Counted in runs of their own, so the count never slows the timed ones.
        let per_tick = |config: &Path, tag: &str| match syscalls_per_tick(&me, config, lockstep_s, &dir, tag) {
            Ok(n) => Counted::Count(n),
            Err(error) => Counted::NotCounted { error: error.to_string() },
        };
        Ok(LockstepWaits {
            syscalls_per_tick: SyscallCounts { yielding: per_tick(&yielding, "bsy"), sleeping: per_tick(&sleeping, "bss") },
            yielding_services: yielders,
            runs,
            yielding: Factors { realtime_factor: y, median: my },
            sleeping: Factors { realtime_factor: z, median: mz },
            yield_over_sleep: my / mz,
            same_state_hash: hashes.windows(2).all(|w| w[0] == w[1]),
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// The ground links of one observed flight: for the stalled client a free loopback
/// port for the Foxglove link (bound, read, released); for FlightGear and MAVLink
/// their peer, a socket that is never read (its buffer fills, the kernel drops the
/// rest), returned to be held for the flight; for KML a file in `dir`.
fn observed_links(variant: &str, dir: &Path) -> Result<(kestrel_bridge::GroundLinks, Option<std::net::UdpSocket>), BenchError> {
    let mut links = kestrel_bridge::GroundLinks::default();
    let mut peer = None;
    if variant == "stalled_client" {
        let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(BenchError::FreePort)?;
        links.foxglove = Some(l.local_addr().map_err(BenchError::Io)?);
    } else if variant == "flightgear" || variant == "mavlink" {
        let p = std::net::UdpSocket::bind("127.0.0.1:0").map_err(BenchError::FreePort)?;
        let at = Some(p.local_addr().map_err(BenchError::Io)?);
        if variant == "flightgear" {
            links.flightgear = at;
        } else {
            links.mavlink = at;
        }
        peer = Some(p);
    } else if variant == "kml" {
        links.kml = Some(dir.join("bench.kml"));
    }
    Ok((links, peer))
}

impl VirtualClientsLoad {
    fn none() -> Self {
        VirtualClientsLoad { flightgear_sent: 0, flightgear_send_errors: 0, kml_writes: 0, kml_points: 0, mavlink_sent: 0, bridge_max_rss_mib: 0.0 }
    }

    fn of(g: &kestrel_bridge::BridgeReport) -> Self {
        VirtualClientsLoad {
            flightgear_sent: g.flightgear.as_ref().map_or(0, |f| f.sent),
            flightgear_send_errors: g.flightgear.as_ref().map_or(0, |f| f.send_errors),
            kml_writes: g.kml.as_ref().map_or(0, |k| k.writes),
            kml_points: g.kml.as_ref().map_or(0, |k| k.points),
            mavlink_sent: g.mavlink.as_ref().map_or(0, |m| m.sent),
            bridge_max_rss_mib: g.max_rss_kib as f64 / 1024.0,
        }
    }
}

/// What the flight's observers cost the real-time loops: realtime case 1 on the
/// default wake-ups, one after another in one run, plain, with `--log`, with the
/// ground link and a client that subscribes to every channel and reads nothing, and
/// with the virtual clients (FlightGear to a peer that never reads, and KML).
fn load_runs(config: &Path, cfg: &Config, realtime_s: f64) -> Result<LoadRuns, BenchError> {
    let dir = rt::private_dir("kestrel-bench-load").map_err(BenchError::ScratchDir)?;
    let result = (|| {
        let c = flight_config(cfg, Mode::Realtime, realtime_s, cfg.ipc.events);
        let mut out = Vec::new();
        for variant in OBSERVED {
            let log = (variant == "log").then(|| dir.join("bench.mcap"));
            let (ground, fg_peer) = observed_links(variant, &dir)?;
            let link = ground.foxglove;
            let instance = format!("bl{}{}", std::process::id(), &variant[..1]);
            let opts = UpOptions {
                config: config.to_path_buf(),
                mode: Some(Mode::Realtime),
                duration: Some(realtime_s),
                instance: Some(instance.clone()),
                log: log.clone(),
                ground,
                ready_timeout: Duration::from_secs(20),
        max_logger_restarts: MAX_LOGGER_RESTARTS,
        watch_resources: false,
            };
            let client = link.map(crate::stalled_client::StalledClient::start);
            // The plain flight also has the machine's floor measured beside it, in the
            // same windows (`kestrel jitter --probe`'s method).
            let probe = (variant == "plain" && realtime_s >= 4.0).then(|| {
                let inst = instance.clone();
                let cfg = c.clone();
                std::thread::spawn(move || same_window_beside(&inst, &cfg, realtime_s - 2.5))
            });
            let run = up(&opts, &c);
            let same = probe.and_then(|h| h.join().ok()).flatten();
            let subscribed = client.map(|c| c.finish()).transpose().map_err(BenchError::StalledClient)?;
            let run = run.map_err(BenchError::Flight)?;
            let ipc = run.ipc.as_ref().ok_or(BenchError::NoIpcBlock)?;
            let log_mb_per_s = match &log {
                Some(l) => Some(std::fs::metadata(l).map_err(|source| BenchError::File { path: l.clone(), source })?.len() as f64 / 1e6 / realtime_s),
                None => None,
            };
            out.push(LoadRun {
                deadline_misses: ipc.deadline_misses,
                ticks_skipped: ipc.ticks_skipped,
                samples_dropped: ipc.samples_dropped,
                e2e_latency_us: Quantiles::from_us(&ipc.e2e_latency_us),
                same_window: same.map(|w| SameWindowFigures {
                    plant_p99_over_probe_p99: w.plant_p99_over_probe_p99,
                    deadline_misses: w.deadline_misses,
                    probe_over_tick: w.probe_over_tick,
                    windows: w.rows.len(),
                    probe_wake_us: w.probe.wake_latency_us,
                }),
                log_mb_per_s,
                client: subscribed.zip(run.ground_link.as_ref()).map(|(n, g)| ClientLoad {
                    client_channels: n,
                    offered: g.offered.values().sum(),
                    slow_client_reports: g.slow_client_reports,
                    bridge_max_rss_mib: g.max_rss_kib as f64 / 1024.0,
                }),
                virtual_clients: run.ground_link.as_ref().filter(|_| matches!(variant, "flightgear" | "mavlink" | "kml")).map(VirtualClientsLoad::of),
                footprint: run.services.as_ref().and_then(crate::summary::ServicesReport::footprint),
            });
            drop(fg_peer);
        }
        let mut runs = out.into_iter();
        let mut next = || runs.next().ok_or(BenchError::LoadRunMissing);
        Ok(LoadRuns { plain: next()?, log: next()?, stalled_client: next()?, flightgear: next()?, mavlink: next()?, kml: next()? })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// [`crate::jitter::same_window`] on `instance` once it flies, for `listen_s`, the
/// bare loop on the plant's CPU below every real-time service; None if it never flew.
fn same_window_beside(instance: &str, cfg: &Config, listen_s: f64) -> Option<crate::jitter::SameWindow> {
    let t = std::time::Instant::now();
    // Opening a node on an instance not yet launched would make the launcher take it
    // for a running one: wait, creating nothing, until it is alive.
    while !Bus::instance_alive(instance) || crate::introspect::collect_timing(instance, Duration::from_millis(100)).is_err() {
        if t.elapsed() > Duration::from_secs(20) {
            return None;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let cpu = kestrel_runtime::service::cpu_of(ServiceKind::Plant, cfg);
    let below = crate::jitter::priority_below(ServiceKind::REALTIME.iter().filter_map(|k| cfg.sched.of(*k).priority).min());
    crate::jitter::same_window(instance, Duration::from_secs_f64(listen_s.max(1.0)), Duration::from_secs(1), cpu, below)
        .ok()
        .map(|(_, w)| w)
}

pub fn human(v: &BenchReport) -> String {
    let mut s = human_targets(&v.targets);
    s += &human_lockstep(v);
    s += &human_realtime(v);
    s += &human_load(v);
    s
}

/// The first line: the targets, each ✓ or ✗.
pub fn human_targets(t: &Targets) -> String {
    format!(
        "targets (futex, median of {ROUNDS} rounds): state → actuator p50 / three raw hops {}; p99 / three raw hops' p99 {}; lockstep topology / sim {}\n",
        t.e2e_p50_over_three_raw_hops, t.e2e_p99_over_three_raw_hops_p99, t.lockstep_topology_over_sim
    )
}

/// Context switches per cycle of each real-time service, one backend a row.
fn switches_rows(a: &SwitchesPerCycle, b: &SwitchesPerCycle) -> String {
    let row = |m: &SwitchesPerCycle| {
        ServiceKind::REALTIME
            .iter()
            .map(|k| format!("{} {:.2}", k.name(), m.get(k.name()).copied().flatten().unwrap_or(f64::NAN)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!("  context switches per cycle: unix_datagram {}\n                              futex         {}\n", row(a), row(b))
}

/// The lockstep flights against the sim, and the waits that yield against sleeping.
fn human_lockstep(v: &BenchReport) -> String {
    let (u, x) = (&v.backends.unix_datagram, &v.backends.futex);
    let r = &v.futex_over_unix_datagram;
    let mut s = format!(
        "lockstep, {} s simulated, {ROUNDS} rounds of the sim then the topology (the median round's); single-process sim {:.0}× real time\n                                  unix_datagram      futex   futex / unix_datagram\n",
        v.lockstep_s, v.sim_realtime_factor
    );
    s += &format!(
        "  five-process topology           {:>10.0}×  {:>8.0}×   {:>8.2}\n",
        u.lockstep.topology_realtime_factor, x.lockstep.topology_realtime_factor, r.lockstep_speed
    );
    s += &format!(
        "  topology / sim                  {:>11.3}  {:>9.3}   rounds: {} | {}\n  same state_hash as the sim      {:>11}  {:>9}\n",
        u.lockstep.topology_over_sim,
        x.lockstep.topology_over_sim,
        list3(&u.lockstep.topology_over_sim_rounds),
        list3(&x.lockstep.topology_over_sim_rounds),
        u.lockstep.same_state_hash,
        x.lockstep.same_state_hash
    );
    s += &switches_rows(&u.lockstep.context_switches_per_cycle, &x.lockstep.context_switches_per_cycle);
    let w = &v.lockstep_waits;
    s += &format!(
        "  futex waits that yield once before they sleep (ipc.lockstep_yield), against sleeping at once, {} runs each, alternating: median {:.0}× against {:.0}× = {:.2} (same state_hash: {})\n",
        w.runs, w.yielding.median, w.sleeping.median, w.yield_over_sleep, w.same_state_hash
    );
    let names = if w.yielding_services.is_empty() { "none".to_string() } else { w.yielding_services.join(", ") };
    s += &format!("  the services that yield on this machine's CPUs: {names}\n");
    s += &format!(
        "  syscalls per tick, whole topology with its start and stop (perf stat, a run of each): yielding {}, sleeping {}\n",
        w.syscalls_per_tick.yielding, w.syscalls_per_tick.sleeping
    );
    s
}

/// The realtime flights: their latency against the raw ping-pong's, per backend.
fn human_realtime(v: &BenchReport) -> String {
    let (u, x) = (&v.backends.unix_datagram, &v.backends.futex);
    let r = &v.futex_over_unix_datagram;
    let mut s = format!("realtime, {ROUNDS} rounds of a {} s flight at 500 Hz then a {} s ping-pong (the median round's)\n", v.realtime_s, v.realtime_s * 0.5);
    s += &switches_rows(&u.realtime.context_switches_per_cycle, &x.realtime.context_switches_per_cycle);
    s += &format!(
        "  deadline misses / samples lost {:>7} / {:<5} {:>4} / {}\n",
        u.realtime.deadline_misses, u.realtime.samples_lost, x.realtime.deadline_misses, x.realtime.samples_lost
    );
    let row = |name: &str, q: fn(&RealtimeFlight) -> &Quantiles| {
        let (a, b) = (q(&u.realtime), q(&x.realtime));
        format!(
            "  {name:<30}{:>6.1}  {:>6.1}  {:>6.1}  {:>6.1} │ {:>6.1}  {:>6.1}  {:>6.1}  {:>6.1}\n",
            a.p50, a.p99, a.p999, a.max, b.p50, b.p99, b.p999, b.max
        )
    };
    s += "                                ──────── unix_datagram ────────   ──────────── futex ────────────\n";
    s += "  latency [µs]                   p50     p99   p99.9     max │    p50     p99   p99.9     max\n";
    s += &row("state → actuator (topology)", |r| &r.e2e_latency_us);
    s += &row("raw hop (ping-pong / 2)", |r| &r.raw_hop_latency_us);
    s += &row("three raw hops", |r| &r.raw_three_hops_us);
    s += &format!(
        "  topology p50 / three raw hops   {:>6.2}                           {:>6.2}\n  topology p99 / three raw hops'  {:>6.2}                           {:>6.2}\n",
        u.realtime.e2e_p50_over_three_raw_hops,
        x.realtime.e2e_p50_over_three_raw_hops,
        u.realtime.e2e_p99_over_three_raw_hops_p99,
        x.realtime.e2e_p99_over_three_raw_hops_p99
    );
    let rounds = |r: &RealtimeFlight| r.rounds.iter().map(|(a, b)| format!("{a:.2}/{b:.2}")).collect::<Vec<_>>().join(" ");
    s += &format!("  rounds (p50 / p99 ratios): unix_datagram {} | futex {}\n", rounds(&u.realtime), rounds(&x.realtime));
    s += &format!(
        "futex / unix_datagram: lockstep speed {:.2}×; state → actuator p50 {:.2}, p99 {:.2}; raw hop p50 {:.2}, p99 {:.2}\n",
        r.lockstep_speed, r.e2e_p50, r.e2e_p99, r.raw_hop_p50, r.raw_hop_p99
    );
    s
}

/// What the observers (the logger, the ground link and its stalled client) cost.
fn human_load(v: &BenchReport) -> String {
    let l = &v.load;
    let mut s = format!("what observing costs the loops: realtime, {} s each, futex, one after another\n", v.realtime_s);
    s += "                                         misses  skipped  dropped   state → actuator p50 / p99 / p99.9 / max [µs]\n";
    for (x, name) in [
        (&l.plain, "no logger, no link"),
        (&l.log, "--log"),
        (&l.stalled_client, "--foxglove, a client reading nothing"),
        (&l.flightgear, "--flightgear, a peer reading nothing"),
        (&l.mavlink, "--mavlink, a station reading nothing"),
        (&l.kml, "--kml"),
    ] {
        let e = &x.e2e_latency_us;
        s += &format!(
            "  {name:<38}{:>7}  {:>7}  {:>7}   {:>6.1} / {:>6.1} / {:>6.1} / {:>7.1}\n",
            x.deadline_misses, x.ticks_skipped, x.samples_dropped, e.p50, e.p99, e.p999, e.max
        );
    }
    if let Some(w) = &l.plain.same_window {
        s += &format!(
            "  the plain flight beside a bare loop in the same {} windows: plant wake-up p99 / bare-loop p99 = {:.2} (aim ≤ 1.5); deadline misses {} against {} bare-loop wake-ups later than a tick\n",
            w.windows, w.plant_p99_over_probe_p99, w.deadline_misses, w.probe_over_tick
        );
    }
    let p = |x: &LoadRun, q: fn(&Quantiles) -> f64| q(&x.e2e_latency_us) / q(&l.plain.e2e_latency_us);
    s += "  against none:";
    for (x, name) in [(&l.log, "--log"), (&l.stalled_client, "stalled client"), (&l.flightgear, "FlightGear"), (&l.mavlink, "MAVLink"), (&l.kml, "KML")] {
        s += &format!(" {name} p50 {:.2}, p99 {:.2};", p(x, |q| q.p50), p(x, |q| q.p99));
    }
    s.pop();
    s.push('\n');
    let of = |x: &LoadRun| x.virtual_clients.clone().unwrap_or(VirtualClientsLoad::none());
    let (fg, mav, kml) = (of(&l.flightgear), of(&l.mavlink), of(&l.kml));
    s += &format!(
        "  FlightGear: {} packets sent, {} send errors; MAVLink: {} messages sent; KML: {} writes, {} track points\n",
        fg.flightgear_sent, fg.flightgear_send_errors, mav.mavlink_sent, kml.kml_writes, kml.kml_points
    );
    let mb = l.log.log_mb_per_s.map_or("-".to_string(), |m| format!("{m:.2}"));
    s += &match &l.stalled_client.client {
        Some(c) => format!(
            "  the log grew {mb} MB/s; the link offered the client {} messages, on {} channels; the SDK reported it slow {} time(s); the link peaked at {:.1} MiB\n",
            c.offered, c.client_channels, c.slow_client_reports, c.bridge_max_rss_mib
        ),
        None => format!("  the log grew {mb} MB/s; the ground link reported nothing\n"),
    };
    if let Some(f) = &l.log.footprint {
        s += &footprint_table(f, "the realtime flight with --log");
    }
    s
}

/// `kestrel bench --scale`: lockstep throughput (ticks/s, summed) of 1, 2 and 4
/// instances flying side by side, each a `kestrel up` of its own; then one instance
/// with `--log`: the logger's CPU, the MB/s it wrote and the zstd ratio, against one
/// topology's data rate, and how many topologies flying in real time one logger
/// keeps up with (its CPU seconds per flight second, on one core).
pub fn scale(config: &Path, lockstep_s: f64) -> Result<ScaleReport, BenchError> {
    let exe = std::env::current_exe().map_err(BenchError::KestrelBinary)?;
    let dir = rt::private_dir("kestrel-bench-scale").map_err(BenchError::ScratchDir)?;
    let result = (|| {
        // The scenario with its error window inside the flight, as the other benches
        // fly it, written out for the `kestrel up`s.
        let loaded = Config::load(config).map_err(BenchError::Config)?;
        let c = flight_config(&loaded, loaded.run.mode, lockstep_s, loaded.ipc.events);
        let config = dir.join("scenario.toml");
        std::fs::write(&config, toml::to_string(&c).map_err(BenchError::Toml)?).map_err(BenchError::Io)?;
        let flights = ScaleFlights { exe: &exe, dir: &dir, config: &config, lockstep_s };
        let mut rows = Vec::new();
        for n in [1usize, 2, 4] {
            rows.push(flights.side_by_side(n)?);
        }
        Ok(ScaleReport { lockstep_s, instances: rows, logger: flights.logger_cost()? })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// The `kestrel up`s of `kestrel bench --scale`: lockstep flights of the written-out
/// scenario, each writing its run JSON into the scratch directory.
struct ScaleFlights<'a> {
    exe: &'a Path,
    dir: &'a Path,
    config: &'a Path,
    lockstep_s: f64,
}

impl ScaleFlights<'_> {
    /// Starts one flight, tagged `tag` (its instance and JSON), recording to `log`.
    fn spawn(&self, tag: &str, log: Option<&Path>) -> Result<(std::process::Child, std::path::PathBuf), BenchError> {
        let json = self.dir.join(format!("{tag}.json"));
        let mut cmd = Command::new(self.exe);
        lockstep_up(&mut cmd, self.config, self.lockstep_s, &format!("bs{}-{tag}", std::process::id()), &json);
        if let Some(l) = log {
            cmd.arg("--log").arg(l);
        }
        let child = cmd.spawn().map_err(BenchError::SpawnUp)?;
        Ok((child, json))
    }

    /// `n` instances flying side by side: each one's ticks/s, and their sum.
    fn side_by_side(&self, n: usize) -> Result<ScaleRow, BenchError> {
        let mut runs = Vec::new();
        let mut spawned = Ok(());
        for i in 0..n {
            match self.spawn(&format!("{n}-{i}"), None) {
                Ok(r) => runs.push(r),
                Err(e) => {
                    spawned = Err(e);
                    break;
                }
            }
        }
        // Every child started is waited for (ended by its pid first if the rest
        // could not start), so none outlives the bench.
        if spawned.is_err() {
            for (c, _) in runs.iter_mut() {
                let _ = c.kill();
            }
        }
        let statuses: Vec<_> = runs.iter_mut().map(|(c, _)| c.wait()).collect();
        spawned?;
        let mut per_instance = Vec::new();
        for ((_, json), status) in runs.iter().zip(statuses) {
            let status = status.map_err(BenchError::Io)?;
            if !status.success() {
                return Err(BenchError::InstanceFailed { n, status });
            }
            let v = read_run(json)?;
            let wall = v.ipc.as_ref().ok_or_else(|| BenchError::NoIpcBlockIn(json.clone()))?.wall_s;
            per_instance.push(v.steps as f64 / wall);
        }
        let total: f64 = per_instance.iter().sum();
        Ok(ScaleRow { instances: n, ticks_per_s: total, per_instance_ticks_per_s: per_instance })
    }

    /// The logger on one topology: its CPU, what it wrote, and the zstd ratio.
    fn logger_cost(&self) -> Result<LoggerCost, BenchError> {
        let lockstep_s = self.lockstep_s;
        let log = self.dir.join("scale.mcap");
        let (mut child, json) = self.spawn("log", Some(&log))?;
        let status = child.wait().map_err(BenchError::Io)?;
        if !status.success() {
            return Err(BenchError::LoggedInstanceFailed(status));
        }
        let v = read_run(&json)?;
        let file_bytes = std::fs::metadata(&log).map_err(|source| BenchError::File { path: log.clone(), source })?.len() as f64;
        let bytes = std::fs::read(&log).map_err(BenchError::Io)?;
        let mut raw = 0u64;
        kestrel_flightlog::read_log(&bytes, |m| raw += m.data.len() as u64).map_err(BenchError::Log)?;
        let wall = v.ipc.as_ref().ok_or(BenchError::LoggedRunNoIpcBlock)?.wall_s;
        let cpu = v
            .services
            .as_ref()
            .and_then(|s| s.by_service.get(ServiceKind::Logger.name()))
            .and_then(|l| l.cpu_time_s)
            .ok_or(BenchError::LoggedRunNoLoggerCpu)?;
        let cpu_per_flight_s = cpu / lockstep_s;
        Ok(LoggerCost {
            cpu_time_s: cpu,
            cpu_pct_of_one_core: 100.0 * cpu / wall,
            wall_s: wall,
            written_mb_per_wall_s: file_bytes / 1e6 / wall,
            data_mb_per_flight_s: raw as f64 / 1e6 / lockstep_s,
            file_mb_per_flight_s: file_bytes / 1e6 / lockstep_s,
            zstd_ratio: raw as f64 / file_bytes,
            cpu_s_per_flight_s: cpu_per_flight_s,
            realtime_topologies_one_logger_keeps_up_with: (1.0 / cpu_per_flight_s).floor(),
        })
    }
}

/// `kestrel bench --scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleReport {
    pub lockstep_s: f64,
    pub instances: Vec<ScaleRow>,
    pub logger: LoggerCost,
}

/// `instances` topologies flying side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleRow {
    pub instances: usize,
    pub ticks_per_s: f64,
    pub per_instance_ticks_per_s: Vec<f64>,
}

/// The logger on one topology (lockstep, `--log`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoggerCost {
    pub cpu_time_s: f64,
    pub cpu_pct_of_one_core: f64,
    pub wall_s: f64,
    pub written_mb_per_wall_s: f64,
    pub data_mb_per_flight_s: f64,
    pub file_mb_per_flight_s: f64,
    #[serde(with = "nan_f64")]
    pub zstd_ratio: f64,
    pub cpu_s_per_flight_s: f64,
    #[serde(with = "nan_f64")]
    pub realtime_topologies_one_logger_keeps_up_with: f64,
}

pub fn human_scale(v: &ScaleReport) -> String {
    let mut s = format!("lockstep, {} s simulated each, instances side by side\n  instances   ticks/s (summed)   per instance\n", v.lockstep_s);
    let one = v.instances.first().map_or(f64::NAN, |r| r.ticks_per_s);
    for r in &v.instances {
        let per: Vec<String> = r.per_instance_ticks_per_s.iter().map(|x| format!("{x:.0}")).collect();
        s += &format!("  {:>9}   {:>10.0} ({:.2}×)   {}\n", r.instances, r.ticks_per_s, r.ticks_per_s / one, per.join(", "));
    }
    let l = &v.logger;
    s += &format!(
        "the logger on one topology (lockstep, --log)\n  data {:.3} MB per flight second, file {:.3} MB (zstd ratio {:.1}); it wrote {:.1} MB/s at {:.0}% of one core\n  {:.3} CPU s per flight second: one logger keeps up with {:.0} topologies flying in real time\n",
        l.data_mb_per_flight_s, l.file_mb_per_flight_s, l.zstd_ratio, l.written_mb_per_wall_s,
        l.cpu_pct_of_one_core, l.cpu_s_per_flight_s, l.realtime_topologies_one_logger_keeps_up_with
    );
    s
}

/// `cmd` (a `kestrel`, or a wrapper whose arguments end with one) made a quiet
/// `kestrel up CONFIG` in lockstep for `lockstep_s`, as `instance`, writing its run
/// JSON to `json`.
fn lockstep_up<'c>(cmd: &'c mut Command, config: &Path, lockstep_s: f64, instance: &str, json: &Path) -> &'c mut Command {
    up_cmd(cmd, config, Mode::Lockstep, lockstep_s, instance, json)
}

fn up_cmd<'c>(cmd: &'c mut Command, config: &Path, mode: Mode, secs: f64, instance: &str, json: &Path) -> &'c mut Command {
    cmd.arg("up")
        .arg(config)
        .args(["--mode", mode.as_str(), "--duration", &secs.to_string(), "--instance", instance, "--json"])
        .arg(json)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
}

/// One lockstep `kestrel up` of the binary `kestrel`: its realtime factor and state hash.
fn lockstep_run(kestrel: &Path, config: &Path, lockstep_s: f64, tag: &str) -> Result<(f64, String), BenchError> {
    let v: RunFigures = run_of(kestrel, config, Mode::Lockstep, lockstep_s, tag)?;
    Ok((v.realtime_factor, v.state_hash))
}

/// What a realtime run object says of its latency.
#[derive(Debug, Clone, Deserialize)]
struct RealtimeFigures {
    ipc: RealtimeIpc,
}

#[derive(Debug, Clone, Deserialize)]
struct RealtimeIpc {
    e2e_latency_us: kestrel_common::results::LatencyUs,
}

/// One `kestrel up` of the binary `kestrel`, its run object read as `F`.
fn run_of<F: serde::de::DeserializeOwned>(kestrel: &Path, config: &Path, mode: Mode, secs: f64, tag: &str) -> Result<F, BenchError> {
    let dir = rt::private_dir("kestrel-bench").map_err(BenchError::ScratchDir)?;
    let json = dir.join("run.json");
    let instance = format!("{tag}{}", std::process::id());
    let out = up_cmd(&mut Command::new(kestrel), config, mode, secs, &instance, &json)
        .status()
        .map_err(|source| BenchError::File { path: kestrel.to_path_buf(), source });
    let text = std::fs::read_to_string(&json);
    let _ = std::fs::remove_dir_all(&dir);
    let status = out?;
    let text = text.map_err(|source| BenchError::NoRunJson { kestrel: kestrel.to_path_buf(), status, source })?;
    serde_json::from_str(&text).map_err(|source| BenchError::BadRunJson { kestrel: kestrel.to_path_buf(), source })
}

/// Syscalls a tick of a whole lockstep topology (every process of one `kestrel up`,
/// the launcher and logger too, their start and stop included), counted by `perf
/// stat` on the `raw_syscalls:sys_enter` tracepoint; why not, when it cannot (no perf,
/// the tracepoint closed to this user by `kernel.perf_event_paranoid`, a failed run).
fn syscalls_per_tick(kestrel: &Path, config: &Path, lockstep_s: f64, dir: &Path, tag: &str) -> Result<f64, CountError> {
    let perf = crate::jitter::on_path("perf").ok_or(CountError::NoPerf)?;
    let (counts, json) = (dir.join(format!("{tag}.perf")), dir.join(format!("{tag}.json")));
    let instance = format!("{tag}{}", std::process::id());
    let mut cmd = Command::new(perf);
    cmd.args(["stat", "-x", ",", "-e", "raw_syscalls:sys_enter", "-o"]).arg(&counts).arg("--").arg(kestrel);
    let status = lockstep_up(&mut cmd, config, lockstep_s, &instance, &json)
        .status()
        .map_err(CountError::Perf)?;
    if !status.success() {
        return Err(CountError::PerfFailed(status));
    }
    let run = read_run(&json).map_err(CountError::CountedRun)?;
    let steps = Some(run.steps as f64).filter(|s| *s > 0.0).ok_or(CountError::NoTicks)?;
    let text = std::fs::read_to_string(&counts).map_err(CountError::Counts)?;
    let line = text.lines().find(|l| l.contains("raw_syscalls:sys_enter")).ok_or(CountError::NoCount)?;
    let field = line.split(',').next().unwrap_or("").trim();
    let n: f64 = field.parse().map_err(|_| CountError::BadCount(field.to_string()))?;
    Ok(n / steps)
}

/// Ratios, three decimals, space-separated.
fn list3(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" ")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { (v[n / 2 - 1] + v[n / 2]) / 2.0 }
}

/// This build's lockstep topology against another build's (`DIR/kestrel`), flown
/// alternately `runs` times each on the same machine, so that both see the same load.
pub fn against(config: &Path, dir: &Path, runs: u32, lockstep_s: f64, realtime_s: f64) -> Result<AgainstReport, BenchError> {
    let me = std::env::current_exe().map_err(BenchError::Io)?;
    let other = dir.join("kestrel");
    if !other.is_file() {
        return Err(BenchError::NoOtherBuild(other));
    }
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    let (mut our_hash, mut their_hash) = (String::new(), String::new());
    for i in 0..runs {
        let (f, h) = lockstep_run(&other, config, lockstep_s, &format!("ba{i}x"))?;
        theirs.push(f);
        their_hash = h;
        let (f, h) = lockstep_run(&me, config, lockstep_s, &format!("bb{i}x"))?;
        ours.push(f);
        our_hash = h;
    }
    let (m_ours, m_theirs) = (median(ours.clone()), median(theirs.clone()));
    let realtime = against_realtime(config, &me, &other, runs, realtime_s)?;
    Ok(AgainstReport {
        realtime,
        sim_time_s: lockstep_s,
        runs,
        this_build: BuildRuns { path: me.display().to_string(), realtime_factor: ours, median: m_ours },
        other_build: BuildRuns { path: other.display().to_string(), realtime_factor: theirs, median: m_theirs },
        this_over_other: m_ours / m_theirs,
        same_state_hash: our_hash == their_hash,
    })
}

/// Realtime flights of both builds, alternately, each round with the raw ping-pong
/// (this build's) between them: each flight's state → actuator against the three raw
/// hops of its own round.
fn against_realtime(config: &Path, me: &Path, other: &Path, runs: u32, realtime_s: f64) -> Result<AgainstRealtime, BenchError> {
    let cfg = Config::load(config).map_err(BenchError::Config)?;
    let c = flight_config(&cfg, Mode::Realtime, realtime_s, cfg.ipc.events);
    // The scenario as both builds fly it (its error window inside the short flight).
    let dir = rt::private_dir("kestrel-bench-against").map_err(BenchError::ScratchDir)?;
    let scenario = dir.join("realtime.toml");
    let written = scenario_for_both(&c).and_then(|t| std::fs::write(&scenario, t).map_err(BenchError::Io));
    let r = written.and_then(|()| against_rounds(&scenario, &c, me, other, runs, realtime_s));
    let _ = std::fs::remove_dir_all(&dir);
    r
}

/// `c` as TOML that a build from before `sched.cpu_dma_latency_us` also reads: the
/// field left out where it is the default (such a build refuses a field it lacks).
fn scenario_for_both(c: &Config) -> Result<String, BenchError> {
    let mut v = toml::Value::try_from(c).map_err(BenchError::Toml)?;
    if c.sched.cpu_dma_latency_us == kestrel_common::config::CpuDmaLatency::default() {
        if let Some(t) = v.get_mut("sched").and_then(toml::Value::as_table_mut) {
            t.remove("cpu_dma_latency_us");
        }
    }
    toml::to_string(&v).map_err(BenchError::Toml)
}

fn against_rounds(scenario: &Path, c: &Config, me: &Path, other: &Path, runs: u32, realtime_s: f64) -> Result<AgainstRealtime, BenchError> {
    let (mut ours, mut theirs, mut three) = (LatencyRuns::default(), LatencyRuns::default(), Vec::new());
    for i in 0..runs {
        // Each build goes first every other round, the ping-pong between them.
        let (first, second) = if i % 2 == 0 { (other, me) } else { (me, other) };
        let a: RealtimeFigures = run_of(first, scenario, Mode::Realtime, realtime_s, &format!("ra{i}x"))?;
        let hop = pingpong(c, (realtime_s * 0.5 / c.run.dt_s) as u64)?;
        let b: RealtimeFigures = run_of(second, scenario, Mode::Realtime, realtime_s, &format!("rb{i}x"))?;
        let (t, o) = if i % 2 == 0 { (a, b) } else { (b, a) };
        let (h50, h99) = (hop.value_at_quantile(0.5) as f64 * 3e-3, hop.value_at_quantile(0.99) as f64 * 3e-3);
        three.push((h50, h99));
        theirs.push(&t.ipc.e2e_latency_us, h50, h99);
        ours.push(&o.ipc.e2e_latency_us, h50, h99);
    }
    // Paired by round: the same ping-pong and the same minutes on both sides.
    let paired: Vec<f64> = ours.e2e_p50_us.iter().zip(&theirs.e2e_p50_us).map(|(a, b)| a / b).collect();
    Ok(AgainstRealtime { realtime_s, raw_three_hops_p50_p99_us: three, this_build: ours, other_build: theirs, this_over_other_p50_ratio: median(paired) })
}

/// `--against`'s realtime flights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgainstRealtime {
    pub realtime_s: f64,
    /// Each round's three raw hops, (p50, p99) µs.
    pub raw_three_hops_p50_p99_us: Vec<(f64, f64)>,
    pub this_build: LatencyRuns,
    pub other_build: LatencyRuns,
    /// The median over rounds of this build's p50 over the other's, in the same round.
    #[serde(with = "nan_f64")]
    pub this_over_other_p50_ratio: f64,
}

/// One build's realtime flights: state → actuator, and against its round's three raw hops.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyRuns {
    pub e2e_p50_us: Vec<f64>,
    pub e2e_p99_us: Vec<f64>,
    pub p50_over_three_raw_hops: Vec<f64>,
    pub p99_over_three_raw_hops_p99: Vec<f64>,
}

impl LatencyRuns {
    fn push(&mut self, e2e: &kestrel_common::results::LatencyUs, three_p50: f64, three_p99: f64) {
        self.e2e_p50_us.push(e2e.p50);
        self.e2e_p99_us.push(e2e.p99);
        self.p50_over_three_raw_hops.push(e2e.p50 / three_p50);
        self.p99_over_three_raw_hops_p99.push(e2e.p99 / three_p99);
    }
}

/// `kestrel bench --against DIR`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgainstReport {
    pub sim_time_s: f64,
    pub runs: u32,
    pub this_build: BuildRuns,
    pub other_build: BuildRuns,
    #[serde(with = "nan_f64")]
    pub this_over_other: f64,
    pub same_state_hash: bool,
    pub realtime: AgainstRealtime,
}

/// One build's lockstep runs: their realtime factors and the median.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildRuns {
    pub path: String,
    pub realtime_factor: Vec<f64>,
    #[serde(with = "nan_f64")]
    pub median: f64,
}

pub fn human_against(v: &AgainstReport) -> String {
    let list = |x: &[f64]| x.iter().map(|v| format!("{v:.1}")).collect::<Vec<_>>().join(" ");
    let r = &v.realtime;
    let build = |name: &str, b: &LatencyRuns| {
        format!(
            "  {name}  state → actuator p50 median {:.1} µs ({}), p99 median {:.1} µs; p50 / three raw hops median {:.2} ({}); p99 / three raw hops' p99 median {:.2}\n",
            median(b.e2e_p50_us.clone()),
            list(&b.e2e_p50_us),
            median(b.e2e_p99_us.clone()),
            median(b.p50_over_three_raw_hops.clone()),
            list3(&b.p50_over_three_raw_hops),
            median(b.p99_over_three_raw_hops_p99.clone())
        )
    };
    let hops = r.raw_three_hops_p50_p99_us.iter().map(|(a, b)| format!("{a:.1}/{b:.1}")).collect::<Vec<_>>().join(" ");
    let realtime = format!(
        "realtime, {} s flights, {} rounds of both builds (each first every other round) with the raw ping-pong between them:\n{}{}  three raw hops p50/p99 µs per round: {hops}\n  this / other, state → actuator p50, median of the rounds: {:.3}\n",
        r.realtime_s,
        v.runs,
        build("this build ", &r.this_build),
        build("other build", &r.other_build),
        r.this_over_other_p50_ratio
    );
    realtime + &format!(
        "lockstep topology, {} s simulated, {} runs each, alternating (× real time):\n  this build   median {:.1}  ({})\n  other build  median {:.1}  ({})\n  this / other = {:.3} (same state_hash: {})\n",
        v.sim_time_s,
        v.runs,
        v.this_build.median,
        list(&v.this_build.realtime_factor),
        v.other_build.median,
        list(&v.other_build.realtime_factor),
        v.this_over_other,
        v.same_state_hash
    )
}

/// What `kestrel bench` measured, by its mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Measured {
    Bench(Box<BenchReport>),
    Scale(ScaleReport),
    Against(AgainstReport),
}

impl Measured {
    /// The report for a person.
    pub fn human(&self) -> String {
        match self {
            Measured::Bench(v) => human(v),
            Measured::Scale(v) => human_scale(v),
            Measured::Against(v) => human_against(v),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_round_trips_through_its_json_with_a_missing_figure_as_nan() {
        let v = Measured::Against(AgainstReport {
            sim_time_s: 40.0,
            runs: 1,
            this_build: BuildRuns { path: "a".into(), realtime_factor: vec![46.0], median: 46.0 },
            other_build: BuildRuns { path: "b".into(), realtime_factor: vec![], median: f64::NAN },
            this_over_other: f64::NAN,
            same_state_hash: true,
            realtime: AgainstRealtime {
                realtime_s: 6.0,
                raw_three_hops_p50_p99_us: vec![(40.0, 70.0)],
                this_build: LatencyRuns::default(),
                other_build: LatencyRuns::default(),
                this_over_other_p50_ratio: f64::NAN,
            },
        });
        let text = serde_json::to_string(&v).unwrap();
        assert!(text.contains(r#""this_over_other":null"#), "{text}");
        let Measured::Against(back) = serde_json::from_str::<Measured>(&text).unwrap() else { panic!("read back as another report: {text}") };
        assert!(back.this_over_other.is_nan() && back.other_build.median.is_nan());
        assert_eq!(back.this_build.realtime_factor, [46.0]);
        assert!(back.realtime.this_over_other_p50_ratio.is_nan());
    }

    #[test]
    fn a_scenario_for_another_build_leaves_the_idle_request_out_only_at_its_default() {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/case1.toml");
        let mut c = Config::load(&p).unwrap();
        let t = scenario_for_both(&c).unwrap();
        assert!(!t.contains("cpu_dma_latency_us") && t.contains("[sched"), "{t}");
        let back = Config::parse(&t, &p).unwrap();
        assert_eq!((back.sched.cpu_dma_latency_us.clone(), back.run.duration_s), (c.sched.cpu_dma_latency_us.clone(), c.run.duration_s), "read back");
        c.sched.cpu_dma_latency_us = kestrel_common::config::CpuDmaLatency::Us(0);
        assert!(scenario_for_both(&c).unwrap().contains("cpu_dma_latency_us = 0"));
    }

    #[test]
    fn the_targets_lead_the_report_and_say_met_or_not() {
        let t = Targets {
            e2e_p50_over_three_raw_hops: Target::at_most(1.21, E2E_P50_TARGET),
            e2e_p99_over_three_raw_hops_p99: Target::at_most(1.62, E2E_P99_TARGET),
            lockstep_topology_over_sim: Target::at_least(0.2134, LOCKSTEP_TARGET),
        };
        let line = human_targets(&t);
        assert!(line.contains("1.21 (≤ 1.3) ✓") && line.contains("1.62 (≤ 1.5) ✗") && line.contains("0.213 (≥ 0.2) ✓"), "{line}");
        let json = serde_json::to_value(&t).unwrap();
        assert_eq!(json["e2e_p99_over_three_raw_hops_p99"]["met"], false);
        assert_eq!(json["lockstep_topology_over_sim"]["at_least"], 0.2);
        assert_eq!(median_index(&[3.0, 1.0, 2.0]), 2, "the median of three");
        assert_eq!(median_index(&[5.0]), 0);
    }

    #[test]
    fn a_count_that_could_not_be_made_says_why() {
        let c: Counted = serde_json::from_str(r#"{"error":"perf is not installed"}"#).unwrap();
        assert_eq!(c.to_string(), "not counted (perf is not installed)");
        assert_eq!(serde_json::from_str::<Counted>("5.625").unwrap().to_string(), "5.62");
    }
}
