//! The run JSON of docs/design.md §4 and the human summary beside the paper's figures.

use kestrel_common::config::{Bounds, Config, ControllerKind};
use std::fmt::Write;
use kestrel_common::metrics::{Case3Metrics, EffortSummary, ErrorSummary};
pub use kestrel_common::results::LatencyUs;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub scenario: String,
    pub controller: &'static str,
    pub mode: &'static str,
    pub profile: &'static str,
    pub sim_time_s: f64,
    pub steps: u64,
    pub window_start_s: f64,
    pub pos_err_max_m: [f64; 3],
    pub pos_err_rms_m: [f64; 3],
    pub att_err_max_deg: [f64; 3],
    pub att_err_rms_deg: [f64; 3],
    pub state_hash: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case3: Option<Case3Metrics>,
    /// What the commands cost over the window (absent where only the errors were
    /// kept, as in a sweep's record).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effort: Option<EffortSummary>,
    /// ŝ at the end of the run (the paper's Figs. 9 and 17).
    pub s_hat_final: [f64; 3],
    /// False when the state went non-finite (the run diverged and stopped early).
    pub finite: bool,
    pub wall_s: f64,
    pub realtime_factor: f64,
    /// `kestrel up` only: the IPC figures of docs/design.md §4.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ipc: Option<IpcSummary>,
    /// `kestrel up` only: per service, what its watchdogs did and the inputs it
    /// rejected (all zero in a healthy run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<std::collections::BTreeMap<String, ServiceFaults>>,
    /// `kestrel report` only: per data topic, the logged samples flagged HELD,
    /// FAILSAFE or REJECTED_INPUT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log_faults: Option<std::collections::BTreeMap<String, kestrel_flightlog::FlaggedSamples>>,
    /// `kestrel up --log` only: the MCAP file the logger wrote.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<kestrel_common::results::LogFileResult>,
    /// `kestrel up --foxglove` only: what the ground link did (clients, messages
    /// offered per topic, slow-client reports, peak memory).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_link: Option<kestrel_bridge::link::BridgeReport>,
    /// `kestrel up` only: loggers that died and were restarted into a new segment.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub logger_restarts: Option<Vec<LoggerRestart>>,
    /// `kestrel up` only: the scenario's `kill` and `pause` faults as the launcher
    /// carried them out, with the ticks they began and ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub process_faults: Option<Vec<crate::launcher::ProcessFaultDone>>,
    /// `UpOptions::watch_resources` only: every service's memory and descriptors,
    /// once a second (for `kestrel soak`; not in the JSON).
    #[serde(skip)]
    pub resources: Vec<crate::launcher::ResourceSample>,
    /// `kestrel up` only: per service, the scheduling it asked for, what it reported
    /// and what /proc says.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub services: Option<ServicesReport>,
    /// `kestrel up` with `rig.backend = "xsens"` only: the serial IMU link as the rig
    /// saw it (frames, resynchronisations, counter gaps, stale ticks, unplug).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu_link: Option<kestrel_common::results::SerialLinkResult>,
    /// HILS on the launcher's emulated rig only: the rig's true attitude against η_d
    /// over the window (no sensor noise), what the attitude bounds are checked on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig_truth: Option<RigTruth>,
}

/// `kestrel up`'s per-service view: each service by name, and the logger's per-topic
/// accounting beside them.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct ServicesReport {
    #[serde(flatten)]
    pub by_service: std::collections::BTreeMap<String, ServiceView>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub logger_topics: Option<std::collections::BTreeMap<String, kestrel_common::results::TopicCounts>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub logger_ticks_matched: Option<u64>,
    /// The instance's shared memory in /dev/shm once every service was ready, KiB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shm_kib: Option<u64>,
    /// The PM QoS request the launcher held on /dev/cpu_dma_latency while the flight
    /// ran, µs (`sched.cpu_dma_latency_us`; absent: none held).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_dma_latency_us: Option<u32>,
}

impl ServicesReport {
    /// What the flight held in memory, once every service reported its figures.
    pub fn footprint(&self) -> Option<Footprint> {
        let services = self.by_service.iter().filter_map(|(k, s)| Some((k.clone(), s.memory?))).collect();
        Some(Footprint { services, shm_kib: self.shm_kib? })
    }
}

/// What a flight held in memory: each service's footprint as its loop ended, and the
/// instance's shared memory once every service was ready.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Footprint {
    pub services: std::collections::BTreeMap<String, kestrel_common::results::MemoryFootprint>,
    pub shm_kib: u64,
}

impl Footprint {
    /// Each service's locked memory, MB, in the topology's order.
    pub fn locked_mb_each(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        kestrel_common::samples::ServiceKind::ALL
            .iter()
            .filter_map(|k| Some((k.name(), self.services.get(k.name())?.locked_kib as f64 / 1024.0)))
    }

    /// All five services' locked memory, MB.
    pub fn locked_mb(&self) -> f64 {
        self.locked_mb_each().map(|(_, l)| l).sum()
    }
}

/// One service of a run: its process, the scheduling it asked for, what it reported
/// and what /proc says; from its result, its cycles' costs.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct ServiceView {
    pub pid: u32,
    pub tid: u32,
    pub config: SchedAsked,
    pub status: SchedReported,
    /// /proc/PID/task/TID's view (None when it could not be read).
    pub proc: Option<ProcSched>,
    /// From the service's result (absent when it wrote none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steady_state: Option<Option<kestrel_common::results::SteadyState>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline_misses: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_time_s: Option<f64>,
    /// Timing samples its loop dropped at a full ring to its diagnostics thread.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timing_dropped: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub context_switches_per_cycle: Option<PerCycle>,
    /// From the service's result: its memory at the end of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory: Option<kestrel_common::results::MemoryFootprint>,
}

/// The scenario's `[sched.<service>]`.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct SchedAsked {
    pub cpu: kestrel_common::config::CpuSel,
    pub priority: Option<i32>,
}

/// The scheduling a service reported on its status topic.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize, PartialEq)]
pub struct SchedReported {
    pub policy: u32,
    pub priority: u32,
    /// None: not pinned to one CPU.
    pub cpu: Option<u32>,
    pub memory_locked: bool,
    pub sched_problems: u32,
}

/// The scheduling /proc shows for a service's loop thread.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize, PartialEq)]
pub struct ProcSched {
    pub policy: i32,
    pub priority: i32,
    pub cpu: Option<usize>,
}

/// Context switches per loop cycle.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize, PartialEq)]
pub struct PerCycle {
    pub voluntary: f64,
    pub involuntary: f64,
}

/// The emulated rig's true attitude error over the window (`kestrel mti-emulator
/// --rig --json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct RigTruth {
    pub att_err_max_deg: [f64; 3],
    /// ctrl/actuator commands in the window.
    pub samples: u64,
}

/// A logger that died mid-run and was started again into the next log segment.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LoggerRestart {
    /// The segment it continued into (1 for the first restart).
    pub segment: u32,
    /// How the previous one ended.
    pub died: String,
    /// Wall seconds after tick 0.
    pub at_wall_s: f64,
    /// The segment's file, when the run logs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
}

/// One service's faults in the run JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServiceFaults {
    #[serde(flatten)]
    pub counts: kestrel_common::results::FaultCounts,
    /// Rejected input samples per topic.
    pub rejected_inputs: std::collections::BTreeMap<String, u64>,
}

/// One bound of the scenario against what the run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub name: String,
    pub measured: String,
    pub bound: String,
    /// The paper's figure for the same quantity ("" if it has none).
    pub paper: &'static str,
    pub ok: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct IpcSummary {
    /// The wake-ups the instance used: "futex" or "unix_datagram" (`ipc.events`).
    pub events: &'static str,
    pub deadline_misses: u64,
    /// Sequence gaps the logger saw on the data topics: `ticks_skipped` +
    /// `samples_dropped`.
    pub samples_lost: u64,
    /// Of those, ticks a late producer never published (it went on with the tick due).
    pub ticks_skipped: u64,
    /// And samples that were sent but a full buffer dropped.
    pub samples_dropped: u64,
    /// state[k] published → actuator[k] received by the plant.
    pub e2e_latency_us: LatencyUs,
    pub wall_s: f64,
    pub realtime_factor: f64,
}

impl RunSummary {
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        cfg: &Config,
        mode: &'static str,
        steps: u64,
        e: ErrorSummary,
        case3: Option<Case3Metrics>,
        finite: bool,
        state_hash: String,
        wall_s: f64,
        s_hat_final: [f64; 3],
    ) -> Self {
        let sim_time_s = steps as f64 * cfg.run.dt_s;
        Self {
            scenario: cfg.scenario.clone(),
            controller: cfg.controller.as_str(),
            mode,
            profile: cfg.plant.profile.as_str(),
            sim_time_s,
            steps,
            window_start_s: cfg.run.window_start_s,
            pos_err_max_m: e.pos_err_max_m,
            pos_err_rms_m: e.pos_err_rms_m,
            att_err_max_deg: e.att_err_max_deg,
            att_err_rms_deg: e.att_err_rms_deg,
            state_hash,
            case3,
            effort: None,
            s_hat_final,
            finite,
            wall_s,
            realtime_factor: if wall_s > 0.0 { sim_time_s / wall_s } else { f64::INFINITY },
            ipc: None,
            faults: None,
            log_faults: None,
            log: None,
            logger_restarts: None,
            process_faults: None,
            resources: Vec::new(),
            ground_link: None,
            services: None,
            imu_link: None,
            rig_truth: None,
        }
    }

    /// Each bound of the scenario's `[bounds]` that applies, with what was measured
    /// and the paper's figure for it. One place: the printed table and the exit code
    /// both come from here.
    pub fn verdicts(&self, cfg: &Config) -> Vec<Verdict> {
        let mut v = Vec::new();
        if !self.finite {
            v.push(Verdict {
                name: "state finite".into(),
                measured: format!("diverged at t = {:.3} s", self.sim_time_s),
                bound: "finite".into(),
                paper: "",
                ok: false,
            });
        }
        let Some(b) = &cfg.bounds else { return v };
        let (paper_pos, paper_att) = match cfg.controller {
            ControllerKind::RiseIi => ("within ±0.1 m", "within ±0.5°"),
            ControllerKind::Pd => ("beyond ±0.5 m", "beyond ±1.5°"),
            // The comparison's laws: the paper does not fly them.
            ControllerKind::Px4Cascade | ControllerKind::Geometric => ("not in the paper", "not in the paper"),
        };
        // One verdict per axis: `unit` follows the value (" m", "°"), `digits` its precision.
        let mut per_axis = |names: [String; 3], measured: &[f64; 3], lim: &[f64; 3], unit: &str, digits: usize, paper| {
            for (i, name) in names.into_iter().enumerate() {
                let m = measured[i];
                v.push(Verdict {
                    name,
                    measured: format!("{m:.digits$}{unit}"),
                    bound: format!("≤ {}{unit}", lim[i]),
                    paper,
                    ok: m <= lim[i],
                });
            }
        };
        if let Some(lim) = &b.pos_err_max_m {
            per_axis(["x", "y", "z"].map(|a| format!("|e_{a}| max")), &self.pos_err_max_m, lim, " m", 4, paper_pos);
        }
        if let Some(lim) = &b.att_err_max_deg {
            // HILS on the emulated rig: the vehicle's true attitude is known, and the
            // bound is the vehicle's (as the all-emulated run's is on the plant's
            // truth); the IMU's measured error, its noise included, is reported beside.
            match &self.rig_truth {
                Some(t) => per_axis(["roll", "pitch", "yaw"].map(|a| format!("{a} error max (rig)")), &t.att_err_max_deg, lim, "°", 3, paper_att),
                None => per_axis(["roll", "pitch", "yaw"].map(|a| format!("{a} error max")), &self.att_err_max_deg, lim, "°", 3, paper_att),
            }
        }
        if let Some(c) = &self.case3 {
            case3_verdicts(c, b, &mut v);
        }
        v
    }

    /// Broken bounds of the config, one line each (empty: the run passed).
    pub fn violations(&self, cfg: &Config) -> Vec<String> {
        self.verdicts(cfg)
            .into_iter()
            .filter(|v| !v.ok)
            .map(|v| format!("{} {} (bound {})", v.name, v.measured, v.bound))
            .collect()
    }

    /// `kestrel up`: the memory the flight held, for sizing a board: each service's
    /// locked memory (all of a real-time service's is locked) and the instance's
    /// shared memory.
    fn write_memory(&self, s: &mut String) {
        let Some(f) = self.services.as_ref().and_then(ServicesReport::footprint) else { return };
        let each: Vec<String> = f.locked_mb_each().map(|(n, l)| format!("{n} {l:.1}")).collect();
        let _ = writeln!(s, "memory: {:.1} MB locked ({} MB), /dev/shm {:.1} MB", f.locked_mb(), each.join(", "), f.shm_kib as f64 / 1024.0);
    }

    /// The summary a person reads, with the paper's figures beside ours.
    pub fn human(&self, cfg: &Config) -> String {
        let mut s = String::new();
        self.write_errors(&mut s, cfg);
        self.write_bounds(&mut s, cfg);
        self.write_ipc(&mut s);
        self.write_memory(&mut s);
        self.write_faults(&mut s);
        self.write_imu_link(&mut s);
        self.write_log_faults(&mut s);
        self.write_logger_restarts(&mut s);
        let _ = writeln!(s, "state_hash {}", self.state_hash);
        s
    }

    /// The headline, the error table (with ŝ for RISE-II), and case 3's figures.
    fn write_errors(&self, s: &mut String, cfg: &Config) {
        if self.wall_s > 0.0 {
            let _ = writeln!(
                s,
                "Kestrel {} — {} ({}, {} profile): {:.1} s simulated in {} ticks, {:.2} s wall ({:.0}× real time)",
                self.mode, self.scenario, self.controller, self.profile, self.sim_time_s, self.steps, self.wall_s,
                self.realtime_factor
            );
        } else {
            let _ = writeln!(
                s,
                "Kestrel {} log — {} ({}, {} profile): {:.1} s simulated in {} ticks",
                self.mode, self.scenario, self.controller, self.profile, self.sim_time_s, self.steps
            );
        }
        let _ = writeln!(s, "errors on t ≥ {:.1} s            x / φ       y / θ       z / ψ", self.window_start_s);
        let row = |s: &mut String, name: &str, v: &[f64; 3], unit: &str| {
            let _ = writeln!(s, "  {name:<22}{:>10.4}  {:>10.4}  {:>10.4} {unit}", v[0], v[1], v[2]);
        };
        row(s, "position max", &self.pos_err_max_m, "m");
        row(s, "position rms", &self.pos_err_rms_m, "m");
        row(s, "attitude max", &self.att_err_max_deg, "deg");
        row(s, "attitude rms", &self.att_err_rms_deg, "deg");
        if let Some(t) = &self.rig_truth {
            row(s, "attitude max, rig", &t.att_err_max_deg, "deg");
            let _ = writeln!(s, "  (HILS: the rows above are the MTi's measured attitude, its noise included; \"rig\" is the emulated rig's true attitude, which the bounds are checked on)");
        }
        if let Some(e) = &self.effort {
            let _ = writeln!(
                s,
                "  effort                ∫‖M‖dt {:.3} N·m·s, thrust {:.3} × hover, mixer clipped {:.2} % of ticks",
                e.moment_integral_nm_s,
                e.thrust_over_hover_mean,
                100.0 * e.saturated_share
            );
        }
        if cfg.controller == ControllerKind::RiseIi {
            let k = &cfg.plant.drag;
            let _ = writeln!(
                s,
                "  ŝ at the end          {:>10.4}  {:>10.4}  {:>10.4}      (model K1..K3 = {}, {}, {}; no convergence promised, Remark 5)",
                self.s_hat_final[0], self.s_hat_final[1], self.s_hat_final[2], k[0], k[1], k[2]
            );
        }
        if let Some(c) = &self.case3 {
            let f = |x: Option<f64>| x.map_or("never".to_string(), |v| format!("{v:.2} s"));
            let _ = writeln!(
                s,
                "case 3: rise time {}, overshoot {:.1} %, hover band ±{:.3} m, back in the band {} after the last bump",
                f(c.rise_time_s),
                c.overshoot_pct,
                c.hover_band_m,
                f(c.recovery_s)
            );
        }
    }

    /// The bounds table (the verdicts), and the note on the PD baseline.
    fn write_bounds(&self, s: &mut String, cfg: &Config) {
        let verdicts = self.verdicts(cfg);
        if verdicts.is_empty() {
            let _ = writeln!(s, "bounds: none in this scenario (add a [bounds] table to check any)");
        } else {
            let _ = writeln!(s, "bounds of this scenario            measured                 bound      the paper");
            for v in &verdicts {
                let mark = if v.ok { "✓" } else { "✗" };
                let _ = writeln!(s, "  {mark} {:<30}{:>22}  {:>10}      {}", v.name, v.measured, v.bound, v.paper);
            }
        }
        if cfg.controller == ControllerKind::Pd {
            let _ = writeln!(
                s,
                "note: the paper reports the PD baseline beyond ±0.5 m; this PD (the P and D parts of the \
                 paper's own gains) does better, yet its error is ~20× case 1's: the circle's centripetal \
                 acceleration, which PD has no term for, is the main error source"
            );
        }
    }

    fn write_ipc(&self, s: &mut String) {
        let Some(i) = &self.ipc else { return };
        let l = &i.e2e_latency_us;
        let _ = writeln!(
            s,
            "ipc: {} deadline misses, {} samples lost{}; state→actuator latency p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
            i.deadline_misses,
            i.samples_lost,
            if i.samples_lost > 0 {
                format!(" ({} ticks skipped by a late producer, {} dropped by a full buffer)", i.ticks_skipped, i.samples_dropped)
            } else {
                String::new()
            },
            l.p50,
            l.p99,
            l.p999,
            l.max
        );
    }

    /// Per service, what its watchdogs did and the inputs it rejected.
    fn write_faults(&self, s: &mut String) {
        let Some(f) = &self.faults else { return };
        let mut lines = Vec::new();
        for (name, sf) in f {
            let c = &sf.counts;
            let rejected: u64 = sf.rejected_inputs.values().sum();
            if c.any() || rejected > 0 {
                let first = c.first_fault_tick.map_or(String::new(), |k| format!(", first at tick {k}"));
                lines.push(format!(
                    "{name}: {} ticks held, {} failsafe entries, {} ticks in failsafe, {rejected} inputs rejected{first}",
                    c.held_ticks, c.failsafe_entries, c.failsafe_ticks
                ));
            }
        }
        if lines.is_empty() {
            let _ = writeln!(s, "faults: none");
        } else {
            for l in lines {
                let _ = writeln!(s, "faults: {l}");
            }
        }
    }

    /// The serial link to the IMU: its counters, and whether the device fell silent,
    /// behind, or was unplugged.
    fn write_imu_link(&self, s: &mut String) {
        let Some(l) = &self.imu_link else { return };
        let _ = writeln!(
            s,
            "imu link: {} at {} baud, MTi {:#010x}: {} frames, {} garbage bytes, {} bad checksums, {} cut short, {} oversize, {} unusable; {} device samples missing; {} stale ticks; newest sample at most {:.2} ms old",
            l.port, l.baud, l.device_id, l.frames, l.garbage_bytes, l.bad_checksum, l.truncated, l.oversize, l.unusable,
            l.counter_gaps, l.stale_ticks, l.max_age_ms
        );
        match (l.silent_from_tick, l.first_stale_tick) {
            (Some(k), _) => {
                let _ = writeln!(s, "imu link: the device fell silent: its sample stale from tick {k} to the end (held, the attitude loop's IMU watchdog takes over)");
            }
            (None, Some(k)) => {
                let _ = writeln!(s, "imu link: the device fell behind: {} ticks stale, the first at tick {k}", l.stale_ticks);
            }
            (None, None) => {}
        }
        if let Some(k) = l.disconnected_at_tick {
            let _ = writeln!(s, "imu link: the device was disconnected (unplugged) at tick {k}");
        }
    }

    fn write_log_faults(&self, s: &mut String) {
        let Some(f) = &self.log_faults else { return };
        if f.is_empty() {
            let _ = writeln!(s, "faults in the log: none");
        }
        for (topic, x) in f {
            let first = x.first_tick.map_or(String::new(), |k| format!(", first at tick {k}"));
            let _ = writeln!(
                s,
                "faults in the log: {topic}: {} held, {} failsafe, {} after a rejected input{first}",
                x.held, x.failsafe, x.rejected_input
            );
        }
    }

    fn write_logger_restarts(&self, s: &mut String) {
        for r in self.logger_restarts.iter().flatten() {
            let into = r.log.as_deref().map_or(String::new(), |l| format!(", logging on into {l}"));
            let _ = writeln!(
                s,
                "supervision: the logger {} {:.2} s into the run; restarted as segment {}{into} (the metrics cover what it saw; `kestrel report` reads the segments together)",
                r.died, r.at_wall_s, r.segment
            );
        }
    }
}

/// The verdicts of case 3's step response, for the bounds the scenario sets.
fn case3_verdicts(c: &Case3Metrics, b: &Bounds, v: &mut Vec<Verdict>) {
    let secs = |x: Option<f64>, none: &str| x.map_or(none.to_string(), |v| format!("{v:.2} s"));
    if let Some(lim) = b.rise_time_max_s {
        v.push(Verdict {
            name: "rise time (10→90 %)".into(),
            measured: secs(c.rise_time_s, "never reached the goal"),
            bound: format!("≤ {lim} s"),
            paper: "< 2.5 s",
            ok: c.rise_time_s.is_some_and(|r| r <= lim),
        });
    }
    if let Some(lim) = b.overshoot_max_pct {
        v.push(Verdict {
            name: "overshoot".into(),
            measured: format!("{:.1} %", c.overshoot_pct),
            bound: format!("≤ {lim} %"),
            paper: "< 20 %",
            ok: c.overshoot_pct <= lim,
        });
    }
    if let Some(lim) = b.hover_band_max_m {
        v.push(Verdict {
            name: "hover band before the bumps".into(),
            measured: format!("±{:.4} m", c.hover_band_m),
            bound: format!("≤ {lim} m"),
            paper: "±0.05 m",
            ok: c.hover_band_m <= lim,
        });
    }
    if let Some(lim) = b.recovery_max_s {
        v.push(Verdict {
            name: "back in the band after the last bump".into(),
            measured: secs(c.recovery_s, "never"),
            bound: format!("≤ {lim} s"),
            paper: "recovers",
            ok: c.recovery_s.is_some_and(|r| r <= lim),
        });
    }
}
