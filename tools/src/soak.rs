//! `kestrel soak`: a realtime chaos run. A seeded schedule of faults, one at a time
//! with recovery time between them, flown by the five services as `kestrel up` flies
//! them; then the invariants checked on what the run reported and what it logged.
//!
//! The schedule ([`schedule`]) and the checks ([`analyze`]) are pure: the runner
//! ([`run`]) only writes the scenario, flies it and reads the log.

use crate::launcher::{self, ProcessFaultDone, ResourceSample, UpError, UpOptions};
use crate::summary::RunSummary;
use kestrel_common::config::{Config, FaultConfig, FaultKind, Mode};
use kestrel_common::reference::ReferenceGenerator;
use kestrel_common::samples::{status, PlantTruth, ServiceKind};
use kestrel_common::topology;
use kestrel_flightlog::{decode, read_log, read_metadata, seq_and_status, sequence_accounting};
use rand::RngExt;
use rand_pcg::Pcg64;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The first fault comes this long after tick 0: the vehicle is flying.
pub const WARMUP_S: f64 = 5.0;
/// The longest fault the schedule draws (a 2 s SIGSTOP).
pub const MAX_FAULT_S: f64 = 2.0;
/// At least this long between a fault's end and the next one's start.
pub const MIN_RECOVERY_S: f64 = 2.0;
/// The shortest `--fault-every`.
pub const MIN_FAULT_EVERY_S: f64 = MAX_FAULT_S + MIN_RECOVERY_S;
/// The longest data fault, in ticks (1 s at 500 Hz); the shortest is one tick.
pub const MAX_DATA_FAULT_TICKS: u64 = 500;
/// The shortest and longest SIGSTOP.
pub const PAUSE_S: (f64, f64) = (0.001, MAX_FAULT_S);
/// A pause at least this many ticks long must be felt (a shorter one may fall where
/// the service sleeps anyway, and nothing is late).
pub const FELT_PAUSE_TICKS: u64 = 2;
/// A watchdog acts on the tick its input is missing or bad; this many ticks of slack.
pub const DETECT_BUDGET_TICKS: u64 = 2;
/// The launcher sees a dead logger within its 5 ms poll and starts another: 50 ms.
pub const RESTART_BUDGET_S: f64 = 0.05;
/// Back on the normal law within the failsafe's `recover_ticks` of fresh inputs after
/// the fault's end, plus this many ticks.
pub const RECOVERY_SLACK_TICKS: u64 = 10;
/// A clean run this long (ticks with no output HELD, FAILSAFE or REJECTED_INPUT)
/// marks the normal law back.
pub const CLEAN_RUN_TICKS: u64 = 50;
/// A service's resident memory may grow this much from its first look after the
/// warm-up to its last (the logger's MCAP writer keeps its chunk index; iceoryx2 and
/// the allocator settle in the first seconds).
pub const RSS_GROWTH_KIB: u64 = 4096;
/// A process started during the run (a restarted logger) settles this long before
/// its memory and descriptors are held flat.
pub const PROCESS_WARMUP_S: f64 = 2.0;
/// The logger loses what did not fit its buffers while it was paused or dead, and the
/// unflushed second before a kill: missing ticks this close to a logger fault are its.
pub const LOGGER_WINDOW_S: (f64, f64) = (1.5, 1.0);

/// The kinds of fault a soak draws, each equally often.
const KINDS: [FaultKind; 7] =
    [FaultKind::Nan, FaultKind::Inf, FaultKind::Range, FaultKind::Stale, FaultKind::Drop, FaultKind::Pause, FaultKind::Kill];

/// The seeded schedule: one fault every `fault_every_s` from [`WARMUP_S`], of every
/// kind the scenario can express, each kind once in every seven faults — nan, inf, range, stale and drop on
/// each injectable topic (1 tick to 1 s, log-uniform), a SIGSTOP of any service
/// (1 ms to 2 s, log-uniform), a SIGKILL of the logger — the last one ending
/// [`MIN_RECOVERY_S`] before the run does. Data faults start and end on ticks.
pub fn schedule(seed: u64, duration_s: f64, fault_every_s: f64, dt_s: f64) -> Vec<FaultConfig> {
    let mut rng = Pcg64::new(0xcafe_f00d_d15e_a5e5_u128 ^ (u128::from(seed) << 64), 0xa02b_dbf7_bb3c_0a7a_c28f_a644_1f85_a3d7);
    let topics = topology::fault_topic_names();
    let mut out = Vec::new();
    let mut at = WARMUP_S;
    let log_uniform = |rng: &mut Pcg64, lo: f64, hi: f64| (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp().clamp(lo, hi);
    // Kinds come in rounds, each kind once a round in a shuffled order: a short soak
    // meets every kind, a long one each as often.
    let mut round = KINDS;
    while at + MAX_FAULT_S + MIN_RECOVERY_S <= duration_s {
        if out.len() % KINDS.len() == 0 {
            for i in (1..round.len()).rev() {
                round.swap(i, rng.random_range(0..=i));
            }
        }
        let kind = round[out.len() % KINDS.len()];
        let tick = (at / dt_s).round();
        let mut f = FaultConfig { at_s: tick * dt_s, duration_s: dt_s, kind, topic: None, service: None };
        match kind {
            FaultKind::Pause => {
                f.service = Some(ServiceKind::ALL[rng.random_range(0..ServiceKind::ALL.len())].name().to_string());
                f.duration_s = log_uniform(&mut rng, PAUSE_S.0, PAUSE_S.1);
            }
            FaultKind::Kill => f.service = Some(ServiceKind::Logger.name().to_string()),
            _ => {
                f.topic = Some(topics[rng.random_range(0..topics.len())].to_string());
                let ticks = log_uniform(&mut rng, 1.0, MAX_DATA_FAULT_TICKS as f64).round();
                f.duration_s = ticks * dt_s;
            }
        }
        out.push(f);
        at += fault_every_s;
    }
    out
}

/// A fault's name in the report: its kind and what it hits.
pub fn fault_name(f: &FaultConfig) -> String {
    format!("{} {}", f.kind.as_str(), f.topic.as_deref().or(f.service.as_deref()).unwrap_or(""))
}

/// The control chain's four outputs, each the one its service's watchdogs and input
/// checks flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// imu/sample: the rig's.
    Imu = 0,
    /// ctrl/attitude_setpoint: the position loop's.
    Setpoint = 1,
    /// ctrl/actuator: the attitude loop's.
    Actuator = 2,
    /// plant/truth: the actuator side's (what it did with actuator[k] shows on
    /// truth[k+1]; [`Observed`] files it under k).
    Truth = 3,
}

impl Output {
    pub const ALL: [Output; 4] = [Output::Imu, Output::Setpoint, Output::Actuator, Output::Truth];

    fn of(service: ServiceKind) -> Option<Output> {
        match service {
            ServiceKind::Rig => Some(Output::Imu),
            ServiceKind::Position => Some(Output::Setpoint),
            ServiceKind::Attitude => Some(Output::Actuator),
            ServiceKind::Plant => Some(Output::Truth),
            ServiceKind::Logger => None,
        }
    }

    fn topic(self) -> &'static str {
        match self {
            Output::Imu => topology::IMU_SAMPLE.name,
            Output::Setpoint => topology::ATTITUDE_SETPOINT.name,
            Output::Actuator => topology::ACTUATOR.name,
            Output::Truth => topology::PLANT_TRUTH.name,
        }
    }
}

/// Flags of one output at one tick, compact.
pub const HELD: u8 = 1;
pub const FAILSAFE: u8 = 2;
pub const REJECTED: u8 = 4;
/// The tick is not in the log.
pub const UNLOGGED: u8 = 0x80;

fn compact(st: u32) -> u8 {
    u8::from(st & status::HELD != 0) * HELD
        | u8::from(st & status::FAILSAFE != 0) * FAILSAFE
        | u8::from(st & status::REJECTED_INPUT != 0) * REJECTED
}

/// Which watchdog or check is meant to catch a fault, and by which flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detector {
    /// A flag on a chain output.
    Flag { output: Output, flag: u8 },
    /// The launcher, restarting the logger.
    LoggerRestart,
    /// Nothing in the chain: a paused logger is caught up or counts what it lost.
    None,
}

/// The service whose own watchdog sees a topic go missing: its consumer, or, where
/// the consumer only runs when its input comes (the rig and the position loop are
/// driven by their input, with no watchdog of their own), the next one down.
fn missing_watchdog(topic: &str) -> ServiceKind {
    let consumer = topology::topic_infos().into_iter().find(|t| t.name == topic).and_then(|t| t.wakes.first().copied());
    match consumer {
        Some(ServiceKind::Rig) => missing_watchdog(topology::IMU_SAMPLE.name),
        Some(ServiceKind::Position) => missing_watchdog(topology::ATTITUDE_SETPOINT.name),
        Some(k) => k,
        None => ServiceKind::Attitude,
    }
}

/// The detector of a fault, from the topology.
pub fn detector(f: &FaultConfig) -> Detector {
    let service = || ServiceKind::ALL.into_iter().find(|k| Some(k.name()) == f.service.as_deref());
    match f.kind {
        FaultKind::Nan | FaultKind::Inf | FaultKind::Range | FaultKind::Stale => {
            // The topic's consumer rejects the sample itself.
            let topic = f.topic.as_deref().unwrap_or("");
            let consumer = topology::topic_infos().into_iter().find(|t| t.name == topic).and_then(|t| t.wakes.first().copied());
            match consumer.and_then(Output::of) {
                Some(output) => Detector::Flag { output, flag: REJECTED },
                None => Detector::None,
            }
        }
        FaultKind::Drop => match Output::of(missing_watchdog(f.topic.as_deref().unwrap_or(""))) {
            Some(output) => Detector::Flag { output, flag: HELD },
            None => Detector::None,
        },
        FaultKind::Pause => match service() {
            Some(ServiceKind::Logger) | None => Detector::None,
            // A paused plant publishes no state: the rig has nothing to pass on.
            Some(ServiceKind::Plant) => Detector::Flag { output: Output::Actuator, flag: HELD },
            Some(k) => {
                let out = Output::of(k).map(Output::topic).unwrap_or("");
                match Output::of(missing_watchdog(out)) {
                    Some(output) => Detector::Flag { output, flag: HELD },
                    None => Detector::None,
                }
            }
        },
        FaultKind::Kill => Detector::LoggerRestart,
    }
}

/// What the log shows, per tick of the run.
#[derive(Debug, Clone, Default)]
pub struct Observed {
    /// Per [`Output`], per tick: its flags, or [`UNLOGGED`].
    pub flags: [Vec<u8>; 4],
    /// |ξ − ξ_d(t)| per tick, m (NaN: not logged).
    pub err_m: Vec<f32>,
}

impl Observed {
    pub fn new(steps: u64) -> Self {
        let n = steps as usize;
        Self { flags: std::array::from_fn(|_| vec![UNLOGGED; n]), err_m: vec![f32::NAN; n] }
    }

    fn flag(&self, o: Output, k: u64) -> u8 {
        self.flags[o as usize].get(k as usize).copied().unwrap_or(UNLOGGED)
    }

    /// Whether tick k is on the normal law: every output logged and clean (None: no
    /// output of it is in the log, so the log cannot say).
    fn clean(&self, k: u64) -> Option<bool> {
        let logged: Vec<u8> = Output::ALL.iter().map(|o| self.flag(*o, k)).filter(|f| *f != UNLOGGED).collect();
        if logged.is_empty() {
            return None;
        }
        Some(logged.iter().all(|f| f & (HELD | FAILSAFE | REJECTED) == 0))
    }
}

/// One fault of the schedule as it went.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FaultOutcome {
    pub name: String,
    pub at_s: f64,
    pub duration_s: f64,
    /// The ticks it covered (a process fault: from its signal to its SIGCONT).
    pub ticks: Option<(u64, u64)>,
    /// What is meant to catch it.
    pub detector: String,
    /// Whether it had to be caught (a data fault, a pause of at least
    /// [`FELT_PAUSE_TICKS`], a kill).
    pub must_detect: bool,
    /// Ticks from its first tick to its detection.
    pub detected_after_ticks: Option<u64>,
    /// Ticks from its end to the normal law on every output.
    pub recovered_after_ticks: Option<u64>,
    /// The largest |ξ − ξ_d| from its start to the next fault, m.
    pub max_deviation_m: Option<f64>,
}

/// A broken invariant, named and placed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Violation {
    pub invariant: &'static str,
    pub what: String,
}

/// What the log files say of themselves.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LogCheck {
    pub segments: usize,
    /// Segments that ended cleanly (summary and footer).
    pub complete_segments: usize,
    /// Segments that fail to read anywhere but a torn tail (a damaged chunk).
    pub damaged: Vec<String>,
    /// Ticks of the run in no segment.
    pub missing_ticks: u64,
    /// Of these, the ones outside every logger fault's window, as (first, count).
    pub missing_outside_logger_faults: Vec<(u64, u64)>,
    /// Per finished segment and topic: messages in the file against the logger's
    /// `received`, where they differ.
    pub count_mismatches: Vec<String>,
    /// plant/truth ticks the finished segments' loggers counted lost, and the ones
    /// missing inside them.
    pub counted_lost: u64,
    pub missing_inside_finished: u64,
}

/// A service's memory and descriptors over the run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ResourceTrend {
    pub service: String,
    pub pid: u32,
    pub first_rss_kib: u64,
    pub last_rss_kib: u64,
    pub max_rss_kib: u64,
    pub first_fds: u32,
    pub last_fds: u32,
    pub max_fds: u32,
    pub looks: usize,
}

/// Per fault kind and target: the report's table.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct KindRow {
    pub fault: String,
    pub injected: u64,
    pub must_detect: u64,
    pub detected: u64,
    pub worst_detection_ticks: Option<u64>,
    pub worst_recovery_ticks: Option<u64>,
    pub worst_deviation_m: Option<f64>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct SoakReport {
    pub scenario: String,
    pub seed: u64,
    pub duration_s: f64,
    pub fault_every_s: f64,
    pub instance: String,
    pub rows: Vec<KindRow>,
    pub faults: Vec<FaultOutcome>,
    pub log: LogCheck,
    pub resources: Vec<ResourceTrend>,
    pub leftovers: Vec<String>,
    /// What the run itself reported, when it failed (a service died).
    pub run_error: Option<String>,
    pub violations: Vec<Violation>,
}

/// The ticks a data fault covers: the ones its publisher alters (`active_at`).
fn data_fault_ticks(f: &FaultConfig, dt_s: f64) -> Option<(u64, u64)> {
    let lo = ((f.at_s / dt_s).floor() as u64).saturating_sub(1);
    let hi = ((f.at_s + f.duration_s) / dt_s).ceil() as u64 + 1;
    let active: Vec<u64> = (lo..=hi).filter(|k| f.active_at(*k, dt_s)).collect();
    Some((*active.first()?, *active.last()?))
}

/// Everything a soak checks, from what it scheduled, what the launcher did, what the
/// log shows and what was left behind. Pure.
#[allow(clippy::too_many_arguments)]
pub fn analyze(
    cfg: &Config,
    plan: &[FaultConfig],
    done: &[ProcessFaultDone],
    restarts: &[crate::summary::LoggerRestart],
    obs: &Observed,
    mut log: LogCheck,
    resources: &[ResourceSample],
    flown: u64,
) -> (Vec<FaultOutcome>, LogCheck, Vec<ResourceTrend>, Vec<Violation>) {
    // A run that ended early (a service died, an interrupt) is checked up to where it
    // flew; the faults it never reached are not its.
    let judge = Judge::new(cfg, plan, done, obs, flown);
    let mut violations = Vec::new();
    let mut kills = done.iter().filter(|d| d.kind == FaultKind::Kill.as_str());
    let mut restarts = restarts.iter();
    let mut outcomes = Vec::new();
    for (i, f) in plan.iter().enumerate() {
        let (kill, restart) = if f.kind == FaultKind::Kill { (kills.next(), restarts.next()) } else { (None, None) };
        outcomes.push(judge.fault(i, f, kill, restart, &mut violations));
    }
    judge.check_log(plan, &mut log, &mut violations);
    let trends = check_resources(resources, &mut violations);
    (outcomes, log, trends, violations)
}

/// What each fault is judged against: the run's ticks, each fault's, the log.
struct Judge<'a> {
    obs: &'a Observed,
    dt: f64,
    /// Ticks flown.
    steps: u64,
    full_run: bool,
    recovery_budget: u64,
    /// Each fault's ticks, in schedule order (the launcher carries out process faults
    /// in the same order).
    ticks: Vec<Option<(u64, u64)>>,
}

impl<'a> Judge<'a> {
    fn new(cfg: &Config, plan: &[FaultConfig], done: &[ProcessFaultDone], obs: &'a Observed, flown: u64) -> Self {
        let dt = cfg.run.dt_s;
        let mut process = done.iter();
        let ticks = plan
            .iter()
            .map(|f| {
                if f.kind.on_process() {
                    let d = process.next()?;
                    Some((d.from_tick, d.to_tick.map_or(d.from_tick, |t| t.saturating_sub(1).max(d.from_tick))))
                } else {
                    data_fault_ticks(f, dt)
                }
            })
            .collect();
        Judge {
            obs,
            dt,
            steps: flown.min(cfg.steps()),
            full_run: flown >= cfg.steps(),
            recovery_budget: u64::from(cfg.failsafe.recover_ticks) + RECOVERY_SLACK_TICKS,
            ticks,
        }
    }

    /// Fault i: when it hit, who caught it and when, when the law came back.
    fn fault(
        &self,
        i: usize,
        f: &FaultConfig,
        kill: Option<&ProcessFaultDone>,
        restart: Option<&crate::summary::LoggerRestart>,
        violations: &mut Vec<Violation>,
    ) -> FaultOutcome {
        let det = detector(f);
        let placed = format!("fault {} ({}, {:.3} s at t = {:.3} s)", i + 1, fault_name(f), f.duration_s, f.at_s);
        let mut o = FaultOutcome {
            name: fault_name(f),
            at_s: f.at_s,
            duration_s: f.duration_s,
            ticks: self.ticks[i],
            detector: match det {
                Detector::Flag { output, flag } => {
                    format!("{} {}", output.topic(), if flag == REJECTED { "REJECTED_INPUT" } else { "HELD" })
                }
                Detector::LoggerRestart => "the launcher's logger restart".into(),
                Detector::None => "none (the logger)".into(),
            },
            must_detect: false,
            detected_after_ticks: None,
            recovered_after_ticks: None,
            max_deviation_m: None,
        };
        if (f.at_s / self.dt).round() as u64 >= self.steps {
            return o;
        }
        let Some((a, b)) = self.ticks[i] else {
            violations.push(Violation { invariant: "every fault injected", what: format!("{placed}: never carried out") });
            return o;
        };
        let next = self.ticks.get(i + 1).copied().flatten().map_or(self.steps, |(na, _)| na);
        match det {
            Detector::Flag { output, flag } => {
                o.must_detect = !f.kind.on_process() || b + 1 - a >= FELT_PAUSE_TICKS;
                o.detected_after_ticks = (a..=(b + DETECT_BUDGET_TICKS).min(next.saturating_sub(1)))
                    .find(|k| self.obs.flag(output, *k) != UNLOGGED && self.obs.flag(output, *k) & flag != 0)
                    .map(|k| k - a);
                match o.detected_after_ticks {
                    None if o.must_detect => violations.push(Violation {
                        invariant: "every fault detected by its watchdog",
                        what: format!("{placed}: {} never flagged", o.detector),
                    }),
                    Some(d) if o.must_detect && d > DETECT_BUDGET_TICKS => violations.push(Violation {
                        invariant: "every fault detected within its tick budget",
                        what: format!("{placed}: {} after {d} ticks (budget {DETECT_BUDGET_TICKS})", o.detector),
                    }),
                    _ => {}
                }
            }
            Detector::LoggerRestart => {
                o.must_detect = true;
                o.detected_after_ticks = self.restart_ticks(&placed, kill, restart, violations);
            }
            Detector::None => {}
        }
        o.recovered_after_ticks = self.recovery(&placed, b, next, violations);
        o.max_deviation_m = self.obs.err_m.get(a as usize..next as usize).and_then(|e| {
            e.iter().filter(|x| x.is_finite()).map(|x| f64::from(*x)).reduce(f64::max)
        });
        o
    }

    /// How long the launcher took to restart a killed logger, in ticks.
    fn restart_ticks(
        &self,
        placed: &str,
        kill: Option<&ProcessFaultDone>,
        restart: Option<&crate::summary::LoggerRestart>,
        violations: &mut Vec<Violation>,
    ) -> Option<u64> {
        let (Some(k), Some(r)) = (kill, restart) else {
            violations.push(Violation {
                invariant: "every fault detected by its watchdog",
                what: format!("{placed}: the launcher did not restart the logger"),
            });
            return None;
        };
        let after_s = r.at_wall_s - k.signalled_wall_s;
        if after_s > RESTART_BUDGET_S {
            violations.push(Violation {
                invariant: "every fault detected within its tick budget",
                what: format!(
                    "{placed}: the logger restarted {:.0} ms after its kill (budget {:.0} ms)",
                    after_s * 1e3,
                    RESTART_BUDGET_S * 1e3
                ),
            });
        }
        Some((after_s.max(0.0) / self.dt).ceil() as u64)
    }

    /// Back on the normal law: the first run of [`CLEAN_RUN_TICKS`] logged clean ticks
    /// after the fault's last tick `b`, before the next fault (at `next`); ticks after
    /// `b` to the run's first. A tick the log does not hold neither counts nor breaks it.
    fn recovery(&self, placed: &str, b: u64, next: u64, violations: &mut Vec<Violation>) -> Option<u64> {
        let mut run: Option<(u64, u64)> = None;
        let mut recovered = None;
        let need = CLEAN_RUN_TICKS.min(next.saturating_sub(b + 1)).max(1);
        for k in (b + 1)..next {
            match self.obs.clean(k) {
                None => continue,
                Some(false) => run = None,
                Some(true) => {
                    let (start, n) = run.get_or_insert((k, 0));
                    *n += 1;
                    if *n >= need {
                        recovered = Some(*start - (b + 1));
                        break;
                    }
                }
            }
        }
        match recovered {
            None => violations.push(Violation {
                invariant: "back on the normal law within the recovery time",
                what: format!("{placed}: still flagged when the next fault came"),
            }),
            Some(r) if r > self.recovery_budget => violations.push(Violation {
                invariant: "back on the normal law within the recovery time",
                what: format!("{placed}: after {r} ticks (budget {}: recover_ticks + {RECOVERY_SLACK_TICKS})", self.recovery_budget),
            }),
            _ => {}
        }
        recovered
    }

    /// The log: whole segments, the last one finished, nothing missing but what the
    /// logger's own faults lost, the loggers' accounting closing.
    fn check_log(&self, plan: &[FaultConfig], log: &mut LogCheck, violations: &mut Vec<Violation>) {
        let dt = self.dt;
        let logger_windows: Vec<(u64, u64)> = plan
            .iter()
            .zip(&self.ticks)
            .filter(|(f, _)| f.service.as_deref() == Some(ServiceKind::Logger.name()))
            .filter_map(|(_, t)| *t)
            .map(|(a, b)| (a.saturating_sub((LOGGER_WINDOW_S.0 / dt) as u64), b + (LOGGER_WINDOW_S.1 / dt) as u64))
            .collect();
        let truth = &self.obs.flags[Output::Truth as usize];
        let mut outside: Vec<(u64, u64)> = Vec::new();
        log.missing_ticks = 0;
        // What the plant published for the last tick is filed under the one before
        // (a shifted truth), so the run's ticks are 0..steps−1 here.
        for k in 0..self.steps.saturating_sub(1) {
            if truth.get(k as usize).copied().unwrap_or(UNLOGGED) != UNLOGGED {
                continue;
            }
            log.missing_ticks += 1;
            if logger_windows.iter().any(|(a, b)| k >= *a && k <= *b) {
                continue;
            }
            match outside.last_mut() {
                Some((s, n)) if *s + *n == k => *n += 1,
                _ => outside.push((k, 1)),
            }
        }
        log.missing_outside_logger_faults = outside;
        let mut broken = |invariant: &'static str, what: String| violations.push(Violation { invariant, what });
        let kills = plan.iter().filter(|f| f.kind == FaultKind::Kill).count();
        if log.segments != kills + 1 {
            broken("the log is complete", format!("{} segments for {kills} logger kills (one more is whole)", log.segments));
        }
        if log.complete_segments == 0 && self.full_run {
            broken("the log is complete", "its last segment did not end cleanly".into());
        }
        for d in &log.damaged {
            broken("the log's segments are whole", d.clone());
        }
        for (first, n) in &log.missing_outside_logger_faults {
            broken(
                "the log is complete",
                format!("{n} ticks missing from tick {first} (t = {:.3} s), away from every logger fault", *first as f64 * dt),
            );
        }
        for m in &log.count_mismatches {
            broken("the log's accounting closes", m.clone());
        }
        if log.counted_lost != log.missing_inside_finished {
            broken(
                "the log's accounting closes",
                format!(
                    "the finished segments' loggers counted {} plant/truth samples lost, {} are missing from them",
                    log.counted_lost, log.missing_inside_finished
                ),
            );
        }
    }
}

/// Resources: per process, from its first look after the warm-up (the run's, and a
/// restarted logger's own) to its last.
fn check_resources(resources: &[ResourceSample], violations: &mut Vec<Violation>) -> Vec<ResourceTrend> {
    let mut born: BTreeMap<u32, f64> = BTreeMap::new();
    for r in resources {
        born.entry(r.pid).or_insert(r.t_s);
    }
    let mut trends: BTreeMap<(usize, u32), Vec<&ResourceSample>> = BTreeMap::new();
    for r in resources.iter().filter(|r| r.t_s >= WARMUP_S.max(born[&r.pid] + PROCESS_WARMUP_S)) {
        trends.entry((r.service as usize, r.pid)).or_default().push(r);
    }
    let mut out = Vec::new();
    for ((service, pid), looks) in trends {
        let (first, last) = (looks[0], looks[looks.len() - 1]);
        let t = ResourceTrend {
            service: ServiceKind::ALL[service].name().into(),
            pid,
            first_rss_kib: first.rss_kib,
            last_rss_kib: last.rss_kib,
            max_rss_kib: looks.iter().map(|r| r.rss_kib).max().unwrap_or(0),
            first_fds: first.fds,
            last_fds: last.fds,
            max_fds: looks.iter().map(|r| r.fds).max().unwrap_or(0),
            looks: looks.len(),
        };
        if t.max_rss_kib > t.first_rss_kib + RSS_GROWTH_KIB {
            violations.push(Violation {
                invariant: "RSS stays flat",
                what: format!("{} (pid {pid}): {} KiB after the warm-up, up to {} KiB", t.service, t.first_rss_kib, t.max_rss_kib),
            });
        }
        if t.max_fds > t.first_fds {
            violations.push(Violation {
                invariant: "open file descriptors stay flat",
                what: format!("{} (pid {pid}): {} after the warm-up, up to {}", t.service, t.first_fds, t.max_fds),
            });
        }
        out.push(t);
    }
    out
}

/// The report's table: per fault kind and target, sorted by name.
pub fn rows(outcomes: &[FaultOutcome]) -> Vec<KindRow> {
    let mut rows: Vec<KindRow> = Vec::new();
    for o in outcomes {
        let i = match rows.iter().position(|r| r.fault == o.name) {
            Some(i) => i,
            None => {
                rows.push(KindRow { fault: o.name.clone(), ..Default::default() });
                rows.len() - 1
            }
        };
        let r = &mut rows[i];
        r.injected += 1;
        r.must_detect += u64::from(o.must_detect);
        r.detected += u64::from(o.must_detect && o.detected_after_ticks.is_some());
        let worst = |a: Option<u64>, b: Option<u64>| match (a, b) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, y) => x.or(y),
        };
        if o.must_detect {
            r.worst_detection_ticks = worst(r.worst_detection_ticks, o.detected_after_ticks);
        }
        r.worst_recovery_ticks = worst(r.worst_recovery_ticks, o.recovered_after_ticks);
        r.worst_deviation_m = match (r.worst_deviation_m, o.max_deviation_m) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, y) => x.or(y),
        };
    }
    rows.sort_by(|a, b| a.fault.cmp(&b.fault));
    rows
}

impl SoakReport {
    pub fn human(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "kestrel soak: {} — {:.0} s realtime, a fault every {:.1} s (seed {}), {} faults",
            self.scenario,
            self.duration_s,
            self.fault_every_s,
            self.seed,
            self.faults.len()
        );
        let _ = writeln!(s, "{:<30} {:>8} {:>10} {:>10} {:>10} {:>11}", "fault", "injected", "detected", "detect ≤", "recover ≤", "deviation");
        let dash = |x: Option<u64>| x.map_or("—".to_string(), |v| format!("{v} ticks"));
        for r in &self.rows {
            let det = if r.must_detect == 0 { "—".to_string() } else { format!("{}/{}", r.detected, r.must_detect) };
            let _ = writeln!(
                s,
                "{:<30} {:>8} {:>10} {:>10} {:>10} {:>11}",
                r.fault,
                r.injected,
                det,
                dash(r.worst_detection_ticks),
                dash(r.worst_recovery_ticks),
                r.worst_deviation_m.map_or("—".to_string(), |d| format!("{d:.3} m"))
            );
        }
        let l = &self.log;
        let _ = writeln!(
            s,
            "log: {} segments ({} ended cleanly, {} damaged); {} ticks missing, all in logger faults' windows: {}; the loggers counted {} lost, {} missing inside their segments",
            l.segments,
            l.complete_segments,
            l.damaged.len(),
            l.missing_ticks,
            if l.missing_outside_logger_faults.is_empty() { "yes" } else { "no" },
            l.counted_lost,
            l.missing_inside_finished
        );
        let mut res = String::new();
        for t in self.resources.iter().filter(|t| t.service != "logger" || t.looks > 1) {
            let _ = write!(
                res,
                "{}{} {}→{} KiB {}→{} fds",
                if res.is_empty() { "" } else { ", " },
                t.service,
                t.first_rss_kib,
                t.last_rss_kib,
                t.first_fds,
                t.last_fds
            );
        }
        let _ = writeln!(s, "resources after the warm-up (first→last look): {res}");
        let _ = writeln!(
            s,
            "left behind: {}",
            if self.leftovers.is_empty() { "nothing (no /dev/shm file, no scratch directory)".to_string() } else { self.leftovers.join(", ") }
        );
        if let Some(e) = &self.run_error {
            let _ = writeln!(s, "the run failed: {e}");
        }
        if self.violations.is_empty() {
            let _ = writeln!(s, "soak: every invariant held");
        } else {
            for v in &self.violations {
                let _ = writeln!(s, "broken: {}: {}", v.invariant, v.what);
            }
        }
        s
    }
}

/// What `kestrel soak` is asked.
pub struct SoakOptions {
    pub config: PathBuf,
    pub duration_s: f64,
    pub fault_every_s: f64,
    pub seed: u64,
    /// Keep the log here (else it is written to a private directory and removed).
    pub log: Option<PathBuf>,
    pub instance: Option<String>,
}

/// Read every segment of a run's log into `obs`, and what the files say of
/// themselves.
pub fn read_segments(cfg: &Config, paths: &[PathBuf], obs: &mut Observed) -> LogCheck {
    let mut check = LogCheck { segments: paths.len(), ..Default::default() };
    let reference = ReferenceGenerator::from_config(&cfg.reference);
    let dt = cfg.run.dt_s;
    let topics: [(&str, Output); 4] = Output::ALL.map(|o| (o.topic(), o));
    for p in paths {
        let bytes = match std::fs::read(p) {
            Ok(b) => b,
            Err(e) => {
                check.damaged.push(format!("{}: {e}", p.display()));
                continue;
            }
        };
        let mut counts: BTreeMap<String, u64> = BTreeMap::new();
        let mut truth_ticks: Option<(u64, u64)> = None;
        let mut truth_n = 0u64;
        let result = read_log(&bytes, |m| {
            *counts.entry(m.topic.to_string()).or_default() += 1;
            let Some(&(_, output)) = topics.iter().find(|(t, _)| *t == m.topic) else { return };
            let Some((seq, st)) = seq_and_status(m) else { return };
            let k = if output == Output::Truth { seq.wrapping_sub(1) } else { seq };
            if let Some(f) = obs.flags[output as usize].get_mut(k as usize) {
                *f = if *f == UNLOGGED { compact(st) } else { *f | compact(st) };
            }
            if output == Output::Truth {
                truth_n += 1;
                truth_ticks = Some(truth_ticks.map_or((seq, seq), |(a, b)| (a.min(seq), b.max(seq))));
                if let (Some(t), Some(e)) = (decode::<PlantTruth>(m), obs.err_m.get_mut(seq as usize)) {
                    let r = reference.at(seq as f64 * dt).pos;
                    let d = [t.pos_m[0] - r[0], t.pos_m[1] - r[1], t.pos_m[2] - r[2]];
                    *e = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() as f32;
                }
            }
        });
        match result {
            Err(e) => check.damaged.push(format!("{}: {e}", p.display())),
            Ok((_, false)) => {}
            Ok((_, true)) => {
                check.complete_segments += 1;
                // A finished segment carries its logger's sequence accounting.
                let meta = read_metadata(&bytes).unwrap_or_default();
                for (topic, account) in sequence_accounting(&meta).unwrap_or_default() {
                    let in_file = counts.get(&topic).copied().unwrap_or(0);
                    if cfg.log.decimate.get(&topic).is_none_or(|n| *n <= 1) && account.received != in_file {
                        check.count_mismatches.push(format!(
                            "{}: {topic}: {in_file} messages in the file, the logger received {}",
                            p.display(),
                            account.received
                        ));
                    }
                    if topic == topology::PLANT_TRUTH.name {
                        check.counted_lost += account.lost;
                        if let Some((a, b)) = truth_ticks {
                            check.missing_inside_finished += (b + 1 - a).saturating_sub(truth_n);
                        }
                    }
                }
            }
        }
    }
    check
}

/// Fly the soak and check it. Bad input is `Err(UpError::Input)`; a run that failed
/// (a service died) is reported as a broken invariant, not an error.
pub fn run(opts: &SoakOptions) -> Result<SoakReport, UpError> {
    let input = |m: String| UpError::Input(m);
    if !(opts.fault_every_s >= MIN_FAULT_EVERY_S) {
        return Err(input(format!(
            "argument `--fault-every {}`: must be at least {MIN_FAULT_EVERY_S} s (the longest fault, {MAX_FAULT_S} s, and {MIN_RECOVERY_S} s to recover)",
            opts.fault_every_s
        )));
    }
    let min_s = WARMUP_S + MAX_FAULT_S + MIN_RECOVERY_S;
    if !(opts.duration_s >= min_s) {
        return Err(input(format!("argument `--duration {}`: must be at least {min_s} s (the warm-up and one fault)", opts.duration_s)));
    }
    let text = std::fs::read_to_string(&opts.config).map_err(|e| input(format!("{}: {e}", opts.config.display())))?;
    let mut cfg = Config::parse_in_mode(&text, &opts.config, Some(Mode::Realtime)).map_err(|e| input(e.to_string()))?;
    cfg.run.mode = Mode::Realtime;
    cfg.run.duration_s = opts.duration_s;
    cfg.run.window_start_s = cfg.run.window_start_s.min(opts.duration_s / 2.0);
    // The schedule takes the place of the scenario's own faults.
    cfg.fault = schedule(opts.seed, opts.duration_s, opts.fault_every_s, cfg.run.dt_s);
    let plan = cfg.fault.clone();
    let kills = plan.iter().filter(|f| f.kind == FaultKind::Kill).count() as u32;

    // The scenario as flown, and the log when none is asked for, in a private
    // directory of our own (mkdtemp, 0700), removed by its exact path at the end.
    let work = kestrel_runtime::rt::private_dir_in(&std::env::temp_dir(), "kestrel-soak")
        .map_err(|e| UpError::Failed(format!("scratch directory: {e}"), None))?;
    let result = fly_and_check(opts, &cfg, &plan, kills, &work);
    let _ = std::fs::remove_dir_all(&work);
    result
}

fn fly_and_check(opts: &SoakOptions, cfg: &Config, plan: &[FaultConfig], kills: u32, work: &Path) -> Result<SoakReport, UpError> {
    let toml = toml::to_string(cfg).map_err(|e| UpError::Input(format!("the scenario does not serialize: {e}")))?;
    let scenario = work.join("soak.toml");
    // What the services will read, checked as they will check it.
    Config::parse(&toml, &scenario).map_err(|e| UpError::Input(format!("the soak's scenario: {e}")))?;
    std::fs::write(&scenario, toml).map_err(|e| UpError::Failed(format!("{}: {e}", scenario.display()), None))?;
    let log = opts.log.clone().unwrap_or_else(|| work.join("soak.mcap"));
    let instance = opts.instance.clone().unwrap_or_else(|| format!("soak{}", std::process::id()));
    let up = UpOptions {
        config: scenario,
        mode: Some(Mode::Realtime),
        duration: None,
        instance: Some(instance.clone()),
        log: Some(log.clone()),
        ground: Default::default(),
        ready_timeout: std::time::Duration::from_secs(20),
        max_logger_restarts: launcher::MAX_LOGGER_RESTARTS + kills,
        watch_resources: true,
    };
    let (summary, run_error): (Option<RunSummary>, Option<String>) = match launcher::up(&up, cfg) {
        Ok(s) => (Some(s), None),
        Err(UpError::Input(m)) => return Err(UpError::Input(m)),
        Err(UpError::Failed(m, s)) => (s.map(|b| *b), Some(m)),
    };
    // Nothing of the instance left: its shared memory and node files, and the
    // launcher's scratch directory (named `up-<instance>-XXXXXX`).
    let mut leftovers: Vec<String> = kestrel_runtime::ipc::Bus::files_of(&instance).iter().map(|p| p.display().to_string()).collect();
    if let Ok(dir) = kestrel_runtime::rt::user_runtime_dir() {
        let prefix = format!("up-{instance}-");
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    leftovers.push(e.path().display().to_string());
                }
            }
        }
    }
    let restarts = summary.as_ref().and_then(|s| s.logger_restarts.clone()).unwrap_or_default();
    let done = summary.as_ref().and_then(|s| s.process_faults.clone()).unwrap_or_default();
    let resources = summary.as_ref().map(|s| s.resources.clone()).unwrap_or_default();
    let segments: Vec<PathBuf> = (0..=restarts.len() as u32).map(|n| launcher::segment_path(&log, n)).filter(|p| p.exists()).collect();
    let mut obs = Observed::new(cfg.steps());
    let log_check = read_segments(cfg, &segments, &mut obs);
    // How far the run flew: all of it, or (it failed) up to its last logged tick.
    let flown = if run_error.is_none() {
        cfg.steps()
    } else {
        obs.flags[Output::Truth as usize].iter().rposition(|f| *f != UNLOGGED).map_or(0, |k| k as u64 + 2)
    };
    let (faults, log_check, resources, mut violations) = analyze(cfg, plan, &done, &restarts, &obs, log_check, &resources, flown);
    if let Some(e) = &run_error {
        violations.insert(0, Violation { invariant: "no process dies but the ones the schedule kills", what: e.clone() });
    }
    for l in &leftovers {
        violations.push(Violation { invariant: "nothing left behind", what: l.clone() });
    }
    Ok(SoakReport {
        scenario: cfg.scenario.clone(),
        seed: opts.seed,
        duration_s: opts.duration_s,
        fault_every_s: opts.fault_every_s,
        instance,
        rows: rows(&faults),
        faults,
        log: log_check,
        resources,
        leftovers,
        run_error,
        violations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.002;

    #[test]
    fn the_schedule_is_the_seeds_and_spaced_for_recovery() {
        let a = schedule(7, 600.0, 6.0, DT);
        assert_eq!(a, schedule(7, 600.0, 6.0, DT), "the same seed, the same schedule");
        assert_ne!(a, schedule(8, 600.0, 6.0, DT), "another seed, another schedule");
        assert_eq!(a.len(), ((600.0 - WARMUP_S - MAX_FAULT_S - MIN_RECOVERY_S) / 6.0) as usize + 1);
        for w in a.windows(2) {
            assert!(w[0].at_s + w[0].duration_s + MIN_RECOVERY_S <= w[1].at_s, "{w:?}");
        }
        let last = a.last().unwrap();
        assert!(last.at_s + last.duration_s + MIN_RECOVERY_S <= 600.0);
        // Every kind once in every seven faults.
        for round in a.chunks(KINDS.len()).filter(|r| r.len() == KINDS.len()) {
            for k in KINDS {
                assert_eq!(round.iter().filter(|f| f.kind == k).count(), 1, "{k:?} once in {round:?}");
            }
        }
        let topics: std::collections::BTreeSet<_> = a.iter().filter_map(|f| f.topic.as_deref()).collect();
        let services: std::collections::BTreeSet<_> = a.iter().filter_map(|f| f.service.as_deref()).collect();
        assert_eq!((topics.len(), services.len()), (5, 5), "every topic and service hit in 10 minutes");
        for f in &a {
            match f.kind {
                FaultKind::Pause => assert!(f.duration_s >= PAUSE_S.0 && f.duration_s <= PAUSE_S.1),
                FaultKind::Kill => assert_eq!(f.service.as_deref(), Some("logger")),
                _ => {
                    let ticks = f.duration_s / DT;
                    assert!((ticks - ticks.round()).abs() < 1e-9 && (1.0..=MAX_DATA_FAULT_TICKS as f64).contains(&ticks.round()), "{f:?}");
                    let (a, b) = data_fault_ticks(f, DT).unwrap();
                    assert_eq!(b + 1 - a, ticks.round() as u64, "{f:?}: covers its ticks");
                }
            }
        }
    }

    #[test]
    fn each_fault_is_meant_for_the_watchdog_that_sees_it() {
        let f = |kind: FaultKind, topic: Option<&str>, service: Option<&str>| FaultConfig {
            at_s: 1.0,
            duration_s: 0.1,
            kind,
            topic: topic.map(String::from),
            service: service.map(String::from),
        };
        let flag = |output, flag| Detector::Flag { output, flag };
        assert_eq!(detector(&f(FaultKind::Nan, Some("rig/state"), None)), flag(Output::Imu, REJECTED));
        assert_eq!(detector(&f(FaultKind::Stale, Some("nav/position"), None)), flag(Output::Setpoint, REJECTED));
        assert_eq!(detector(&f(FaultKind::Inf, Some("imu/sample"), None)), flag(Output::Actuator, REJECTED));
        assert_eq!(detector(&f(FaultKind::Range, Some("ctrl/actuator"), None)), flag(Output::Truth, REJECTED));
        // The rig and the position loop run when their input comes: a missing one is
        // the attitude loop's watchdog's.
        assert_eq!(detector(&f(FaultKind::Drop, Some("rig/state"), None)), flag(Output::Actuator, HELD));
        assert_eq!(detector(&f(FaultKind::Drop, Some("nav/position"), None)), flag(Output::Actuator, HELD));
        assert_eq!(detector(&f(FaultKind::Drop, Some("ctrl/actuator"), None)), flag(Output::Truth, HELD));
        assert_eq!(detector(&f(FaultKind::Pause, None, Some("attitude")), ), flag(Output::Truth, HELD));
        assert_eq!(detector(&f(FaultKind::Pause, None, Some("rig"))), flag(Output::Actuator, HELD));
        assert_eq!(detector(&f(FaultKind::Pause, None, Some("plant"))), flag(Output::Actuator, HELD));
        assert_eq!(detector(&f(FaultKind::Pause, None, Some("logger"))), Detector::None);
        assert_eq!(detector(&f(FaultKind::Kill, None, Some("logger"))), Detector::LoggerRestart);
    }

    fn case(duration_s: f64) -> Config {
        let src = format!(
            "scenario = \"t\"\ncontroller = \"rise_ii\"\n[run]\nduration_s = {duration_s}\nwindow_start_s = 1.0\nmode = \"realtime\"\n[reference]\nkind = \"hold\"\n[vehicle]\n[plant]\n[position]\n[attitude]\n"
        );
        Config::parse(&src, Path::new("t.toml")).unwrap()
    }

    fn whole_log(steps: u64) -> (Observed, LogCheck) {
        let mut obs = Observed::new(steps);
        for o in Output::ALL {
            obs.flags[o as usize].iter_mut().for_each(|f| *f = 0);
        }
        obs.err_m.iter_mut().for_each(|e| *e = 0.01);
        (obs, LogCheck { segments: 1, complete_segments: 1, ..Default::default() })
    }

    fn nan_on_imu(at_s: f64, ticks: u64) -> FaultConfig {
        FaultConfig { at_s, duration_s: ticks as f64 * DT, kind: FaultKind::Nan, topic: Some("imu/sample".into()), service: None }
    }

    #[test]
    fn a_fault_caught_at_once_and_recovered_breaks_nothing() {
        let cfg = case(20.0);
        let (mut obs, log) = whole_log(cfg.steps());
        // NaN on imu/sample at t = 6 s for 5 ticks: rejected on each, held, then
        // failsafe for 50 fresh ticks after it.
        let a = 3000usize;
        for k in a..a + 5 {
            obs.flags[Output::Actuator as usize][k] = HELD | REJECTED;
        }
        for k in a + 5..a + 5 + 50 {
            obs.flags[Output::Actuator as usize][k] = FAILSAFE;
        }
        obs.err_m[a + 20] = 0.3;
        let (out, _, _, v) = analyze(&cfg, &[nan_on_imu(6.0, 5)], &[], &[], &obs, log, &[], cfg.steps());
        assert!(v.is_empty(), "{v:?}");
        assert_eq!(out[0].ticks, Some((3000, 3004)));
        assert_eq!(out[0].detected_after_ticks, Some(0));
        assert_eq!(out[0].recovered_after_ticks, Some(50));
        assert_eq!(out[0].max_deviation_m, Some(0.30000001192092896));
    }

    #[test]
    fn a_fault_nobody_flags_or_a_law_that_does_not_come_back_is_named() {
        let cfg = case(20.0);
        let (obs, log) = whole_log(cfg.steps());
        let (_, _, _, v) = analyze(&cfg, &[nan_on_imu(6.0, 5)], &[], &[], &obs, log.clone(), &[], cfg.steps());
        assert_eq!(v.len(), 1, "{v:?}");
        assert_eq!(v[0].invariant, "every fault detected by its watchdog");
        assert!(v[0].what.contains("fault 1 (nan imu/sample, 0.010 s at t = 6.000 s)"), "{}", v[0].what);

        let (mut obs, _) = whole_log(cfg.steps());
        for k in 3003..3200 {
            obs.flags[Output::Actuator as usize][k] = FAILSAFE | REJECTED;
        }
        let (out, _, _, v) = analyze(&cfg, &[nan_on_imu(6.0, 5)], &[], &[], &obs, log, &[], cfg.steps());
        assert_eq!(out[0].detected_after_ticks, Some(3), "late");
        let names: Vec<&str> = v.iter().map(|v| v.invariant).collect();
        assert_eq!(names, ["every fault detected within its tick budget", "back on the normal law within the recovery time"], "{v:?}");
    }

    #[test]
    fn ticks_missing_from_the_log_are_the_loggers_faults_or_counted() {
        let cfg = case(20.0);
        let kill = FaultConfig { at_s: 6.0, duration_s: DT, kind: FaultKind::Kill, topic: None, service: Some("logger".into()) };
        let done = [ProcessFaultDone {
            kind: "kill".into(),
            service: "logger".into(),
            at_s: 6.0,
            signalled_wall_s: 6.0,
            from_tick: 3001,
            to_tick: None,
        }];
        let restart = crate::summary::LoggerRestart { segment: 1, died: "was killed".into(), at_wall_s: 6.01, log: None };
        let (mut obs, mut log) = whole_log(cfg.steps());
        log.segments = 2;
        // The unflushed half second before the kill is gone: the logger's window.
        for k in 2750..3010 {
            obs.flags[Output::Truth as usize][k] = UNLOGGED;
        }
        let (out, log_out, _, v) = analyze(&cfg, &[kill.clone()], &done, std::slice::from_ref(&restart), &obs, log.clone(), &[], cfg.steps());
        assert!(v.is_empty(), "{v:?}");
        assert_eq!(out[0].detected_after_ticks, Some(5));
        assert_eq!(log_out.missing_ticks, 260);
        // A tick lost far from it is not.
        obs.flags[Output::Truth as usize][8000] = UNLOGGED;
        let (_, _, _, v) = analyze(&cfg, &[kill], &done, &[restart], &obs, log, &[], cfg.steps());
        assert_eq!(v.len(), 1, "{v:?}");
        assert!(v[0].what.starts_with("1 ticks missing from tick 8000"), "{}", v[0].what);
    }

    #[test]
    fn growing_memory_or_descriptors_are_named() {
        let cfg = case(20.0);
        let (obs, log) = whole_log(cfg.steps());
        let look = |t_s: f64, rss_kib: u64, fds: u32| ResourceSample { service: ServiceKind::Attitude, pid: 9, t_s, rss_kib, fds };
        let flat = [look(1.0, 1000, 3), look(6.0, 20_000, 12), look(19.0, 20_100, 12)];
        let restarted = |t_s: f64, fds: u32| ResourceSample { service: ServiceKind::Logger, pid: 10, t_s, rss_kib: 30_000, fds };
        let flat = [flat.as_slice(), &[restarted(10.0, 90), restarted(11.0, 101), restarted(12.5, 101), restarted(19.0, 101)]].concat();
        let (_, _, t, v) = analyze(&cfg, &[], &[], &[], &obs, log.clone(), &flat, cfg.steps());
        assert!(v.is_empty(), "the warm-up's growth is not counted: {v:?}");
        assert_eq!((t[0].first_rss_kib, t[0].last_rss_kib), (20_000, 20_100));
        assert_eq!((t[1].first_fds, t[1].looks), (101, 2), "a restarted logger counts from its own warm-up");
        let growing = [look(1.0, 1000, 3), look(6.0, 20_000, 12), look(19.0, 20_000 + RSS_GROWTH_KIB + 1, 13)];
        let (_, _, _, v) = analyze(&cfg, &[], &[], &[], &obs, log, &growing, cfg.steps());
        let names: Vec<&str> = v.iter().map(|v| v.invariant).collect();
        assert_eq!(names, ["RSS stays flat", "open file descriptors stay flat"]);
    }
}
