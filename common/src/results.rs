//! What each service reports at the end of a run, typed: the service writes one
//! [`ServiceResult`] as JSON and the launcher reads it back with the same struct. A
//! missing required field, or any misspelt one (`deny_unknown_fields`), is a parse
//! error naming it, never a silent zero; only `Option` fields may be absent (None).
//! Non-finite floats (a diverged run) travel as JSON `null` and come back as NaN.

use crate::metrics::{Case3Metrics, EffortSummary, ErrorSummary};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One service's end-of-run report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceResult {
    /// `ServiceKind::name()` of the writer.
    pub service: String,
    /// Loop cycles run (the plant: ticks flown; the logger: samples recorded).
    pub cycles: u64,
    /// Outputs published after their tick's deadline t_k+1 (realtime only).
    pub deadline_misses: u64,
    /// Ticks its output skipped: never published, so never in anyone's buffer.
    pub skipped_ticks: u64,
    /// Input samples rejected, per topic (non-finite, out of range, not moving
    /// forward); topics with none are left out.
    pub rejected_inputs: BTreeMap<String, u64>,
    /// What its watchdogs did.
    pub faults: FaultCounts,
    /// Heap allocations of the steady-state loop (None: the loop never reached it).
    pub steady_state: Option<SteadyState>,
    /// The plant's own figures (the plant only).
    pub plant: Option<PlantResult>,
    /// The logger's own figures (the logger only).
    pub logger: Option<LoggerResult>,
    /// The serial IMU link (the rig with `rig.backend = "xsens"` only; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub serial: Option<SerialLinkResult>,
    /// Timing samples its loop dropped because the ring to its diagnostics thread was
    /// full (a diagnostic never waits).
    #[serde(default)]
    pub timing_dropped: u64,
    /// The loop thread's context switches over its life (getrusage RUSAGE_THREAD):
    /// what each cycle costs the scheduler.
    pub context_switches: ContextSwitches,
    /// The process's CPU time over its life, user + system (getrusage), s.
    #[serde(default)]
    pub cpu_time_s: f64,
    /// Its memory as its loop ended, its ports still open (/proc/self/status).
    #[serde(default)]
    pub memory: MemoryFootprint,
}

/// A process's memory, from /proc/self/status: what a flight computer must hold.
/// All of a real-time service's memory is locked (mlockall), so on a small board
/// `locked_kib` is memory nothing else can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryFootprint {
    /// Peak resident set (VmHWM), KiB.
    pub peak_rss_kib: u64,
    /// Locked (VmLck), KiB.
    pub locked_kib: u64,
    /// Of the resident set, shared memory (RssShmem: the iceoryx2 segments it maps), KiB.
    pub shmem_kib: u64,
    /// Its threads (each one's stack is locked in full).
    pub threads: u64,
}

impl MemoryFootprint {
    /// The figures of a /proc/PID/status text (fields it lacks are 0).
    pub fn from_proc_status(text: &str) -> Self {
        let field = |name: &str| -> u64 {
            text.lines()
                .find_map(|l| l.strip_prefix(name)?.strip_prefix(':'))
                .and_then(|v| v.split_whitespace().next()?.parse().ok())
                .unwrap_or(0)
        };
        Self { peak_rss_kib: field("VmHWM"), locked_kib: field("VmLck"), shmem_kib: field("RssShmem"), threads: field("Threads") }
    }

    /// This process's, now.
    pub fn of_self() -> Self {
        std::fs::read_to_string("/proc/self/status").map(|t| Self::from_proc_status(&t)).unwrap_or_default()
    }
}

/// Voluntary (it waited) and involuntary (it was preempted) context switches.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContextSwitches {
    pub voluntary: u64,
    pub involuntary: u64,
}

/// What the rig's serial backend saw of the MTi over a run (from the run's start).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialLinkResult {
    /// The device path and line speed.
    pub port: String,
    pub baud: u32,
    /// The device id its DeviceId reply gave.
    pub device_id: u32,
    /// MTData2 frames decoded, and what the decoder resynchronised past: bytes of
    /// garbage, candidates with a bad checksum, cut short, or oversize.
    pub frames: u64,
    pub garbage_bytes: u64,
    pub bad_checksum: u64,
    pub truncated: u64,
    pub oversize: u64,
    /// MTData2 payloads that did not parse, or had no usable orientation.
    pub unusable: u64,
    /// Device samples missing by the PacketCounter.
    pub counter_gaps: u64,
    /// Ticks published with the newest sample older than `rig.stale_ticks` (HELD).
    pub stale_ticks: u64,
    /// Ticks with no device sample at all yet (nothing published).
    pub ticks_without_sample: u64,
    /// The oldest the tick's sample was when it went out, ms.
    pub max_age_ms: f64,
    /// The first tick published stale: the device stopped streaming (or fell behind).
    pub first_stale_tick: Option<u64>,
    /// The start of a stale stretch that lasted to the run's end: the device fell
    /// silent for good (None when the last tick's sample was fresh).
    pub silent_from_tick: Option<u64>,
    /// The tick at which the device went away (hang-up, unplug), if it did.
    pub disconnected_at_tick: Option<u64>,
}

/// Allocations counted over the steady-state part of a service loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteadyState {
    pub cycles: u64,
    pub allocations: u64,
    /// iceoryx2 0.10 allocates one small Arc per loan; counted apart.
    pub iceoryx2_loans: u64,
    /// Allocations of our own code: `allocations − iceoryx2_loans`.
    pub own_allocations: i64,
}

/// p50 … max of a latency distribution, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatencyUs {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    /// Samples behind the figures.
    pub count: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantResult {
    pub state_hash: String,
    /// Ticks flown.
    pub steps: u64,
    /// state[k] published → actuator[k] received.
    pub e2e_latency_us: LatencyUs,
    /// From tick 0 to the last tick.
    pub wall_s: f64,
    /// False when the plant stopped before its last tick.
    pub completed: bool,
}

/// What a service's watchdogs did over a run (all zero in a healthy run).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultCounts {
    /// Ticks flown on a held input or command (HELD).
    pub held_ticks: u64,
    /// Entries into a failsafe: the failsafe attitude (setpoint lost), motors safe
    /// (IMU lost), the actuator side's cut to idle (commands lost).
    pub failsafe_entries: u64,
    /// Ticks flown in a failsafe.
    pub failsafe_ticks: u64,
    /// The first tick not flown on fresh inputs.
    pub first_fault_tick: Option<u64>,
}

impl FaultCounts {
    pub fn any(&self) -> bool {
        self.held_ticks + self.failsafe_entries + self.failsafe_ticks > 0
    }
}

/// Sequence accounting of one topic as the logger saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicCounts {
    pub received: u64,
    pub lost: u64,
    pub gaps: u64,
    pub out_of_order: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggerResult {
    /// Per logged topic.
    pub topics: BTreeMap<String, TopicCounts>,
    /// Samples lost on the data topics.
    pub samples_lost: u64,
    /// Ticks whose truth, setpoint and actuator all arrived (the metrics' ticks).
    pub ticks_matched: u64,
    /// The newest tick any data topic reached.
    pub last_seq: Option<u64>,
    /// ŝ of the last matched tick.
    #[serde(with = "nan_as_null")]
    pub s_hat_final: [f64; 3],
    /// False once a state went non-finite.
    pub finite: bool,
    pub errors: ErrorSummary,
    pub effort: EffortSummary,
    pub case3: Option<Case3Metrics>,
    /// The MCAP file, when `--log` asked for one.
    pub log: Option<LogFileResult>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogFileResult {
    pub path: String,
    pub messages: u64,
    /// Why logging stopped or the file could not be finished (disk full, …).
    pub error: Option<String>,
}

/// `[f64; 3]` whose non-finite entries are written as `null` (JSON has no NaN) and
/// read back as NaN, so that a diverged run's figures survive the trip.
pub mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64; 3], s: S) -> Result<S::Ok, S::Error> {
        let o: [Option<f64>; 3] = core::array::from_fn(|i| v[i].is_finite().then_some(v[i]));
        o.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        let o = <[Option<f64>; 3]>::deserialize(d)?;
        Ok(core::array::from_fn(|i| o[i].unwrap_or(f64::NAN)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_proc_status_reads_as_a_footprint() {
        let text = "Name:\tkestrel-plant\nVmPeak:\t  200000 kB\nVmLck:\t   48700 kB\nVmHWM:\t   48712 kB\nVmRSS:\t   48000 kB\nRssShmem:\t   30000 kB\nThreads:\t2\n";
        let f = MemoryFootprint::from_proc_status(text);
        assert_eq!(f, MemoryFootprint { peak_rss_kib: 48712, locked_kib: 48700, shmem_kib: 30000, threads: 2 });
        assert_eq!(MemoryFootprint::from_proc_status("Name:\tx\n"), MemoryFootprint::default());
        let me = MemoryFootprint::of_self();
        assert!(me.peak_rss_kib > 0 && me.threads >= 1, "{me:?}");
    }

    #[test]
    fn a_missing_field_is_an_error_not_a_zero() {
        let r = ServiceResult {
            service: "rig".into(),
            cycles: 5,
            deadline_misses: 0,
            skipped_ticks: 0,
            rejected_inputs: BTreeMap::new(),
            faults: FaultCounts::default(),
            steady_state: None,
            plant: None,
            logger: None,
            serial: None,
            timing_dropped: 0,
            context_switches: ContextSwitches { voluntary: 3, involuntary: 1 },
            cpu_time_s: 0.25,
            memory: MemoryFootprint { peak_rss_kib: 4096, locked_kib: 4000, shmem_kib: 1200, threads: 2 },
        };
        let text = serde_json::to_string(&r).unwrap();
        assert_eq!(serde_json::from_str::<ServiceResult>(&text).unwrap(), r);
        let broken = text.replace("\"cycles\"", "\"cycels\"");
        let e = serde_json::from_str::<ServiceResult>(&broken).unwrap_err().to_string();
        assert!(e.contains("cycels") || e.contains("cycles"), "{e}");
    }

    #[test]
    fn a_diverged_runs_figures_come_back_as_nan() {
        #[derive(Serialize, Deserialize)]
        struct T {
            #[serde(with = "nan_as_null")]
            v: [f64; 3],
        }
        let text = serde_json::to_string(&T { v: [1.0, f64::NAN, f64::INFINITY] }).unwrap();
        assert_eq!(text, r#"{"v":[1.0,null,null]}"#);
        let back: T = serde_json::from_str(&text).unwrap();
        assert_eq!(back.v[0], 1.0);
        assert!(back.v[1].is_nan() && back.v[2].is_nan());
    }
}

/// A task's own end-of-run figures, as they go into its [`ServiceResult`] (each kind
/// under its own key, so that the result files keep one shape for every service).
pub trait TaskResult {
    fn fill(self, r: &mut ServiceResult);
}

/// A task with no figures of its own.
impl TaskResult for () {
    fn fill(self, _: &mut ServiceResult) {}
}

impl TaskResult for PlantResult {
    fn fill(self, r: &mut ServiceResult) {
        r.plant = Some(self);
    }
}

impl TaskResult for LoggerResult {
    fn fill(self, r: &mut ServiceResult) {
        r.logger = Some(self);
    }
}

impl TaskResult for SerialLinkResult {
    fn fill(self, r: &mut ServiceResult) {
        r.serial = Some(self);
    }
}
