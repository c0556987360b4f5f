//! `kestrel jitter` and `kestrel latency`: the timing of the loops, from the
//! `diag/timing/<service>` samples of a log, and a bare timer loop (with cyclictest
//! beside it when installed) to tell what the machine gives from what Kestrel adds.
//!
//! All distributions go through HdrHistogram (1 ns .. 10 s, 3 significant digits), so a
//! percentile is exact to 0.1 %; they are reported in µs.

use hdrhistogram::Histogram;
use kestrel_runtime::rt::{self, mono_now_ns, SchedRequest};
use kestrel_common::samples::{timing as timing_status, TimingSample};
use kestrel_common::samples::ServiceKind;
use kestrel_common::topology;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};


/// The probe never sleeps less than this per cycle: below it a `SCHED_FIFO` thread
/// whose deadlines are always already past would effectively spin.
pub const PROBE_MIN_PERIOD_NS: u64 = 100_000;
/// The probe (and cyclictest beside it) never runs longer than this.
pub const PROBE_MAX_NS: u64 = 60_000_000_000;

fn new_hist() -> Histogram<u64> {
    kestrel_runtime::latency_histogram()
}

fn us(ns: f64) -> f64 {
    ns * 1e-3
}

/// A distribution's upper tail, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Percentiles {
    pub count: u64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub p9999: f64,
    pub max: f64,
}

impl Percentiles {
    fn of(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return Self::default();
        }
        let q = |p: f64| us(h.value_at_quantile(p) as f64);
        Self { count: h.len(), p50: q(0.5), p99: q(0.99), p999: q(0.999), p9999: q(0.9999), max: us(h.max() as f64) }
    }
}

/// Slack to the deadline, µs. Small slack is the bad end, so this is the LOWER tail:
/// `p1` is the slack that 99 % of cycles beat. Negative: the cycle ended late.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Slack {
    pub count: u64,
    pub p50: f64,
    pub p1: f64,
    pub p0_1: f64,
    pub p0_01: f64,
    pub min: f64,
}

impl Slack {
    /// From the histogram of the deadline budget used (cycle end − intended start),
    /// which unlike slack is never negative and so fits an HdrHistogram.
    fn from_used(used: &Histogram<u64>, dt_ns: u64) -> Self {
        if used.is_empty() {
            return Self::default();
        }
        let s = |ns: u64| us(dt_ns as f64 - ns as f64);
        let q = |p: f64| s(used.value_at_quantile(p));
        Self { count: used.len(), p50: q(0.5), p1: q(0.99), p0_1: q(0.999), p0_01: q(0.9999), min: s(used.max()) }
    }
}

/// One service's loop timing.
#[derive(Debug, Clone, Serialize)]
pub struct ServiceJitter {
    /// `plant`, `rig`, `position`, `attitude` (the topic without `diag/timing/`).
    pub service: String,
    pub cycles: u64,
    /// Cycles with `timing::DEADLINE_MISS` set: in realtime, the plant's actuator
    /// after t_k+1, and any other service's output of tick k published after t_k+1.
    pub deadline_misses: u64,
    /// wake − intended: for the plant in realtime mode the timer's wake-up latency,
    /// for the event-driven services input published → thread awake.
    pub wake_latency_us: Percentiles,
    /// |Δwake − dt| between consecutive ticks (only meaningful for the plant's timer
    /// loop; the event-driven services inherit their input's jitter).
    pub period_jitter_us: Percentiles,
    pub compute_us: Percentiles,
    /// Plant: (intended + dt) − (actuator received + integration), i.e.
    /// `publish_ns + e2e_ns + compute_ns`, the moment the tick's work is done and the
    /// next tick may start; on a miss the wait gave up at the deadline, so the end is
    /// `intended + dt + compute_ns`. Others: t_k+1 − publish_ns, with t_k the plant's
    /// intended start of the tick (the input's publish time when the plant's timing is
    /// absent): negative exactly when the service counted a deadline miss.
    pub slack_us: Slack,
}

/// `kestrel jitter LOG`: every service's loop timing against the tick period.
#[derive(Debug, Clone, Serialize)]
pub struct JitterReport {
    pub dt_ns: u64,
    pub services: Vec<ServiceJitter>,
}

/// The service whose diag/timing topic this is (the topic itself if none).
fn service_name(topic: &str) -> &str {
    ServiceKind::ALL.iter().find(|k| topology::timing(**k).name == topic).map_or(topic, |k| k.name())
}

/// The timing streams keyed by service name, each sorted by tick, in chain order.
fn ordered(timing: &HashMap<String, Vec<TimingSample>>) -> Vec<(&str, Vec<TimingSample>)> {
    // The services in chain order (the table's); any other timing stream comes after.
    let rank = |n: &str| ServiceKind::ALL.iter().position(|s| s.name() == n).unwrap_or(ServiceKind::ALL.len());
    let mut v: Vec<(&str, Vec<TimingSample>)> = timing
        .iter()
        .map(|(t, s)| {
            let mut s = s.clone();
            // The logger writes in arrival order; ticks are what Δwake is taken over.
            s.sort_by_key(|x| x.header.seq);
            (service_name(t), s)
        })
        .collect();
    v.sort_by(|a, b| rank(a.0).cmp(&rank(b.0)).then(a.0.cmp(b.0)));
    v
}

pub fn analyze_timing(timing: &HashMap<String, Vec<TimingSample>>, dt_ns: u64) -> JitterReport {
    // When each tick started: the plant's intended time of it (in realtime its
    // absolute deadline t_k), so every service's slack is taken to the same t_k+1.
    let tick_start: HashMap<u64, u64> = timing
        .get(topology::timing(ServiceKind::Plant).name)
        .map(|p| p.iter().map(|s| (s.header.seq, s.intended_ns)).collect())
        .unwrap_or_default();
    let services = ordered(timing)
        .into_iter()
        .map(|(name, samples)| {
            let is_plant = name == "plant";
            let (mut wake, mut period, mut compute, mut used) = (new_hist(), new_hist(), new_hist(), new_hist());
            let mut misses = 0;
            let mut prev: Option<&TimingSample> = None;
            for s in &samples {
                wake.saturating_record(s.wake_ns.saturating_sub(s.intended_ns));
                compute.saturating_record(s.compute_ns);
                if let Some(p) = prev.filter(|p| s.header.seq == p.header.seq + 1) {
                    let d = s.wake_ns as i128 - p.wake_ns as i128 - dt_ns as i128;
                    period.saturating_record(u64::try_from(d.unsigned_abs()).unwrap_or(u64::MAX));
                }
                prev = Some(s);
                let miss = s.status & timing_status::DEADLINE_MISS != 0;
                misses += u64::from(miss);
                let (start, end) = if !is_plant {
                    (tick_start.get(&s.header.seq).copied().unwrap_or(s.intended_ns), s.publish_ns)
                } else if miss || s.e2e_ns == 0 {
                    (s.intended_ns, (s.intended_ns + dt_ns).max(s.publish_ns) + s.compute_ns)
                } else {
                    (s.intended_ns, s.publish_ns + s.e2e_ns + s.compute_ns)
                };
                used.saturating_record(end.saturating_sub(start));
            }
            ServiceJitter {
                service: name.to_string(),
                cycles: samples.len() as u64,
                deadline_misses: misses,
                wake_latency_us: Percentiles::of(&wake),
                period_jitter_us: Percentiles::of(&period),
                compute_us: Percentiles::of(&compute),
                slack_us: Slack::from_used(&used, dt_ns),
            }
        })
        .collect();
    JitterReport { dt_ns, services }
}

fn row(out: &mut String, label: &str, v: [f64; 5]) {
    let _ = writeln!(out, "  {label:<18}{:>10.1}{:>10.1}{:>10.1}{:>10.1}{:>10.1}", v[0], v[1], v[2], v[3], v[4]);
}

fn prow(out: &mut String, label: &str, p: &Percentiles) {
    row(out, label, [p.p50, p.p99, p.p999, p.p9999, p.max]);
}

impl JitterReport {
    pub fn human(&self) -> String {
        let mut out = String::new();
        let dt_us = us(self.dt_ns as f64);
        let _ = writeln!(out, "loop timing against the {dt_us:.0} µs tick ({:.0} Hz), µs", 1e9 / self.dt_ns.max(1) as f64);
        let _ = writeln!(out, "  {:<18}{:>10}{:>10}{:>10}{:>10}{:>10}", "", "p50", "p99", "p99.9", "p99.99", "max");
        for s in &self.services {
            let _ = writeln!(out, "{}: {} cycles, {} deadline misses", s.service, s.cycles, s.deadline_misses);
            prow(&mut out, "wake-up latency", &s.wake_latency_us);
            prow(&mut out, "period jitter", &s.period_jitter_us);
            prow(&mut out, "compute", &s.compute_us);
            let k = &s.slack_us;
            row(&mut out, "slack (low tail)", [k.p50, k.p1, k.p0_1, k.p0_01, k.min]);
        }
        let _ = writeln!(out, "slack columns are its low tail: p50, p1, p0.1, p0.01, min (negative = late)");
        out
    }
}

/// A cyclictest-style (`cyclictest -h`) histogram of every service's wake-up latency:
/// one row per `bucket_us` bucket (labelled by its lower edge, µs), one column of
/// counts per service, then the totals, min/avg/max and overflows (≥ `max_us`).
/// Unlike cyclictest, empty rows are left out so that a 2 ms range stays readable.
pub fn text_histogram(timing: &HashMap<String, Vec<TimingSample>>, bucket_us: u64, max_us: u64) -> String {
    let bucket_us = bucket_us.max(1);
    let streams = ordered(timing);
    let n = streams.len();
    let mut rows: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
    let (mut total, mut min, mut sum, mut max, mut over) = (vec![0u64; n], vec![u64::MAX; n], vec![0u64; n], vec![0u64; n], vec![0u64; n]);
    for (j, (_, samples)) in streams.iter().enumerate() {
        for s in samples {
            let lat = s.wake_ns.saturating_sub(s.intended_ns) / 1000;
            total[j] += 1;
            min[j] = min[j].min(lat);
            max[j] = max[j].max(lat);
            sum[j] += lat;
            if lat >= max_us {
                over[j] += 1;
            } else {
                rows.entry(lat / bucket_us * bucket_us).or_insert_with(|| vec![0; n])[j] += 1;
            }
        }
    }
    let cols = |v: &[u64], w: usize| v.iter().map(|x| format!(" {x:0w$}")).collect::<String>();
    let mut out = String::new();
    let names: Vec<&str> = streams.iter().map(|(n, _)| *n).collect();
    let _ = writeln!(out, "# wake-up latency, {bucket_us} µs buckets; columns: {}", names.join(" "));
    let _ = writeln!(out, "# Histogram");
    for (b, counts) in &rows {
        let c: Vec<String> = counts.iter().map(|x| format!("{x:06}")).collect();
        let _ = writeln!(out, "{b:06} {}", c.join("\t"));
    }
    let min: Vec<u64> = min.iter().map(|&m| if m == u64::MAX { 0 } else { m }).collect();
    let avg: Vec<u64> = sum.iter().zip(&total).map(|(s, t)| if *t == 0 { 0 } else { s / t }).collect();
    let _ = writeln!(out, "# Total:{}", cols(&total, 9));
    let _ = writeln!(out, "# Min Latencies:{}", cols(&min, 5));
    let _ = writeln!(out, "# Avg Latencies:{}", cols(&avg, 5));
    let _ = writeln!(out, "# Max Latencies:{}", cols(&max, 5));
    let _ = writeln!(out, "# Histogram Overflows:{}", cols(&over, 5));
    out
}

/// One hop of the control chain.
#[derive(Debug, Clone, Serialize)]
pub struct HopLatency {
    /// `plant->rig`, `plant->position`, `rig->attitude`, `position->attitude`,
    /// `attitude->plant`, `end-to-end`.
    pub hop: String,
    pub latency_us: Percentiles,
}

/// `kestrel latency LOG`: where the state→actuator time goes, hop by hop.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyReport {
    pub hops: Vec<HopLatency>,
}

/// Hops are matched by tick (`header.seq`) across the services' timing streams:
/// - plant→rig, plant→position: the consumer's wake − its input's publish time
///   (`intended_ns` of the event-driven services);
/// - rig→attitude, position→attitude: attitude's wake − that input's `publish_ns`
///   (the attitude loop wakes for the pair, so the earlier input also waits for the later);
/// - attitude→plant: actuator received by the plant (`publish_ns + e2e_ns`) − attitude's
///   `publish_ns`;
/// - end-to-end: the plant's `e2e_ns`, state published → actuator received;
/// - within rig, position, attitude: each one's own part, woken → its output
///   published (`publish_ns − wake_ns`: the input's receipt, the step, the publish).
///
/// On a CPU the chain's services share they run one after another, so the chain's
/// time is plant → rig, within the rig, rig → attitude, within the attitude,
/// attitude → plant (docs/design.md §3.6).
///
/// Deadline misses (e2e 0) have no end and are left out; a wake that precedes its input
/// (the input arrived while the consumer was already draining) counts as 0.
pub fn analyze_latency(timing: &HashMap<String, Vec<TimingSample>>) -> LatencyReport {
    let mut streams: HashMap<&str, Vec<TimingSample>> = HashMap::new();
    for (t, s) in timing {
        streams.entry(service_name(t)).or_default().extend_from_slice(s);
    }
    let empty = Vec::new();
    let get = |n: &str| streams.get(n).unwrap_or(&empty);
    let by_seq = |n: &str| get(n).iter().map(|s| (s.header.seq, *s)).collect::<HashMap<u64, TimingSample>>();
    let (rig, position, attitude) = (by_seq("rig"), by_seq("position"), by_seq("attitude"));
    let mut hops = Vec::new();
    let mut hop = |name: &str, values: &mut dyn Iterator<Item = u64>| {
        let mut h = new_hist();
        for v in values {
            h.saturating_record(v);
        }
        hops.push(HopLatency { hop: name.to_string(), latency_us: Percentiles::of(&h) });
    };
    hop("plant->rig", &mut get("rig").iter().map(|s| s.wake_ns.saturating_sub(s.intended_ns)));
    hop("plant->position", &mut get("position").iter().map(|s| s.wake_ns.saturating_sub(s.intended_ns)));
    let into_attitude = |from: &HashMap<u64, TimingSample>| -> Vec<u64> {
        get("attitude")
            .iter()
            .filter_map(|a| from.get(&a.header.seq).map(|i| a.wake_ns.saturating_sub(i.publish_ns)))
            .collect()
    };
    hop("rig->attitude", &mut into_attitude(&rig).into_iter());
    hop("position->attitude", &mut into_attitude(&position).into_iter());
    let plant = get("plant");
    hop(
        "attitude->plant",
        &mut plant
            .iter()
            .filter(|p| p.e2e_ns > 0)
            .filter_map(|p| attitude.get(&p.header.seq).map(|a| (p.publish_ns + p.e2e_ns).saturating_sub(a.publish_ns))),
    );
    hop("end-to-end", &mut plant.iter().filter(|p| p.e2e_ns > 0).map(|p| p.e2e_ns));
    for service in ["rig", "position", "attitude"] {
        hop(&format!("within {service}"), &mut get(service).iter().map(|s| s.publish_ns.saturating_sub(s.wake_ns)));
    }
    LatencyReport { hops }
}

impl LatencyReport {
    pub fn human(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "{:<22}{:>8}{:>10}{:>10}{:>10}{:>10}  µs", "hop", "n", "p50", "p99", "p99.9", "max");
        for h in &self.hops {
            let p = &h.latency_us;
            let name = h.hop.replace("->", " → ");
            let _ = writeln!(out, "{name:<22}{:>8}{:>10.1}{:>10.1}{:>10.1}{:>10.1}", p.count, p.p50, p.p99, p.p999, p.max);
        }
        out
    }
}

/// The bare timer loop's result.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ProbeReport {
    /// The period and cycle count really used (after the bounds).
    pub period_ns: u64,
    pub cycles: u64,
    pub requested_cpu: Option<usize>,
    pub requested_priority: Option<i32>,
    /// The scheduling in effect on the probe thread, read back from the kernel.
    pub policy: String,
    pub priority: i32,
    pub cpu: Option<usize>,
    pub problems: Vec<String>,
    /// Deadlines skipped because the loop woke after the next one had already passed.
    pub overruns: u64,
    /// clock_nanosleep wake − absolute deadline.
    pub wake_latency_us: Percentiles,
}

/// (period, cycles) within [`PROBE_MIN_PERIOD_NS`] and [`PROBE_MAX_NS`].
fn probe_bounds(period_ns: u64, cycles: u64) -> (u64, u64) {
    let period = period_ns.max(PROBE_MIN_PERIOD_NS);
    (period, cycles.min(PROBE_MAX_NS / period))
}

/// A bare absolute-deadline timer loop on a thread of its own, scheduled as asked —
/// what the machine gives a loop that does nothing, for comparison with Kestrel's.
/// Takes `cycles × period_ns` (bounded by [`PROBE_MAX_NS`]).
pub fn probe(cpu: Option<usize>, fifo_priority: Option<i32>, period_ns: u64, cycles: u64) -> ProbeReport {
    let (period, cycles) = probe_bounds(period_ns, cycles);
    probe_beside(cpu, fifo_priority, period, mono_now_ns(), cycles * period).0
}

fn sched_label(policy: &str, priority: i32, cpu: Option<usize>) -> String {
    let cpu = cpu.map_or("unpinned".to_string(), |c| format!("CPU {c}"));
    if priority > 0 {
        format!("{policy} {priority}, {cpu}")
    } else {
        format!("{policy}, {cpu}")
    }
}

impl ProbeReport {
    pub fn human(&self) -> String {
        let p = &self.wake_latency_us;
        let mut out = format!(
            "bare timer loop: {} cycles of {:.0} µs ({}), {} overruns\n  wake-up latency µs: p50 {:.1}, p99 {:.1}, p99.9 {:.1}, p99.99 {:.1}, max {:.1}\n",
            self.cycles,
            us(self.period_ns as f64),
            sched_label(&self.policy, self.priority, self.cpu),
            self.overruns,
            p.p50,
            p.p99,
            p.p999,
            p.p9999,
            p.max
        );
        for pr in &self.problems {
            let _ = writeln!(out, "  scheduling: {pr}");
        }
        out
    }
}

/// cyclictest's final summary line for its one thread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CyclictestStats {
    pub priority: i32,
    pub interval_us: u64,
    pub cycles: u64,
    pub min_us: f64,
    pub avg_us: f64,
    pub max_us: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct CyclictestReport {
    /// The command line run.
    pub command: String,
    /// None when cyclictest failed (see `error`), e.g. SCHED_FIFO refused.
    pub stats: Option<CyclictestStats>,
    pub error: Option<String>,
}

/// The value after `key` in a cyclictest status line (`C:   1000` or `C:12345678`).
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    let mut from = 0;
    while let Some(i) = line[from..].find(key).map(|i| i + from) {
        let at_token = i == 0 || line[..i].ends_with(|c: char| c.is_whitespace() || c == ')');
        if at_token {
            return line[i + key.len()..].split_whitespace().next();
        }
        from = i + key.len();
    }
    None
}

/// The last complete `T: 0 ( 1234) P:80 I:1000 C: 1000 Min: 3 Act: 5 Avg: 6 Max: 40`
/// line of cyclictest's output.
pub fn parse_cyclictest(output: &str) -> Option<CyclictestStats> {
    output.lines().rev().filter(|l| l.trim_start().starts_with("T:")).find_map(|l| {
        Some(CyclictestStats {
            priority: field(l, "P:")?.parse().ok()?,
            interval_us: field(l, "I:")?.parse().ok()?,
            cycles: field(l, "C:")?.parse().ok()?,
            min_us: field(l, "Min:")?.parse().ok()?,
            avg_us: field(l, "Avg:")?.parse().ok()?,
            max_us: field(l, "Max:")?.parse().ok()?,
        })
    })
}

pub(crate) fn on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let is_exe = |p: &Path| std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0);
    std::env::split_paths(&std::env::var_os("PATH")?).map(|d| d.join(name)).find(|p| is_exe(p))
}

/// Runs `cyclictest` with one thread scheduled like the probe (no mlockall, as the probe
/// does not lock either), bounded like the probe; None when it is not installed.
/// As root cyclictest also holds /dev/cpu_dma_latency at 0 while it runs, which helps
/// any loop measured in the same window.
pub fn cyclictest(cpu: Option<usize>, priority: Option<i32>, period_us: u64, loops: u64) -> Option<CyclictestReport> {
    let exe = on_path("cyclictest")?;
    let (period_ns, loops) = probe_bounds(period_us.saturating_mul(1000), loops);
    let mut args = vec!["-q".to_string(), "-t1".into(), format!("-i{}", period_ns / 1000), format!("-l{loops}")];
    if let Some(p) = priority {
        args.push(format!("-p{p}"));
    }
    if let Some(c) = cpu {
        args.push(format!("-a{c}"));
    }
    let command = format!("cyclictest {}", args.join(" "));
    let fail = |e: String| Some(CyclictestReport { command: command.clone(), stats: None, error: Some(e) });
    let mut child = match Command::new(&exe).args(&args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn() {
        Ok(c) => c,
        Err(e) => return fail(format!("starting {}: {e}", exe.display())),
    };
    // Drain the pipes on their own threads so a chatty cyclictest can never block.
    let drain = |r: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut r) = r {
                let _ = r.read_to_string(&mut s);
            }
            s
        })
    };
    let out = drain(child.stdout.take().map(|r| Box::new(r) as Box<dyn Read + Send>));
    let err = drain(child.stderr.take().map(|r| Box::new(r) as Box<dyn Read + Send>));
    let limit = Instant::now() + Duration::from_nanos(period_ns * loops) + Duration::from_secs(10);
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Ok(s),
            Ok(None) if Instant::now() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                break Err("cyclictest did not finish in time and was stopped".to_string());
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => break Err(format!("waiting for cyclictest: {e}")),
        }
    };
    let (out, err) = (out.join().unwrap_or_default(), err.join().unwrap_or_default());
    match status {
        Err(e) => fail(e),
        Ok(s) => match parse_cyclictest(&out) {
            Some(stats) if s.success() => Some(CyclictestReport { command, stats: Some(stats), error: None }),
            _ => fail(format!("cyclictest {s}: {}", err.trim())),
        },
    }
}

/// One of Kestrel's loops, for the side-by-side table.
#[derive(Debug, Clone, Serialize)]
pub struct LoopLatency {
    pub service: String,
    pub wake_latency_us: Percentiles,
}

/// Kestrel's loops (from a log), the bare probe and cyclictest, measured in one window.
#[derive(Debug, Clone, Serialize)]
pub struct SideBySide {
    pub ours: Vec<LoopLatency>,
    pub probe: ProbeReport,
    pub cyclictest: Option<CyclictestReport>,
}

/// Runs [`probe`] and [`cyclictest`] concurrently (same scheduling, same window; each
/// thread only sleeps, so on 2 cores they do not starve each other).
pub fn probe_side_by_side(
    cpu: Option<usize>,
    fifo_priority: Option<i32>,
    period_ns: u64,
    cycles: u64,
    ours: Option<&JitterReport>,
) -> SideBySide {
    let (period, cycles) = probe_bounds(period_ns, cycles);
    let (probe, cyclictest) = std::thread::scope(|s| {
        let ct = s.spawn(|| cyclictest(cpu, fifo_priority, period / 1000, cycles));
        let p = probe(cpu, fifo_priority, period, cycles);
        (p, ct.join().unwrap_or(None))
    });
    let ours = ours
        .map(|r| r.services.iter().map(|s| LoopLatency { service: s.service.clone(), wake_latency_us: s.wake_latency_us }).collect())
        .unwrap_or_default();
    SideBySide { ours, probe, cyclictest }
}

impl SideBySide {
    pub fn human(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "wake-up latency, µs{:<21}{:>10}{:>10}{:>10}{:>10}{:>10}", "", "p50", "p99", "p99.9", "p99.99", "max");
        let line = |out: &mut String, label: &str, p: &Percentiles| {
            let _ = writeln!(out, "  {label:<38}{:>10.1}{:>10.1}{:>10.1}{:>10.1}{:>10.1}", p.p50, p.p99, p.p999, p.p9999, p.max);
        };
        for l in &self.ours {
            let kind = if l.service == "plant" { "timer" } else { "input → wake" };
            line(&mut out, &format!("kestrel {} ({kind})", l.service), &l.wake_latency_us);
        }
        let p = &self.probe;
        line(&mut out, &format!("bare loop ({})", sched_label(&p.policy, p.priority, p.cpu)), &p.wake_latency_us);
        match &self.cyclictest {
            None => {
                let _ = writeln!(out, "  cyclictest: not installed (rt-tests)");
            }
            Some(CyclictestReport { stats: Some(c), .. }) => {
                let _ = writeln!(
                    out,
                    "  cyclictest (P:{}, {} cycles): min {:.0}, avg {:.0}, max {:.0}",
                    c.priority, c.cycles, c.min_us, c.avg_us, c.max_us
                );
            }
            Some(CyclictestReport { command, error, .. }) => {
                let _ = writeln!(out, "  cyclictest failed ({command}): {}", error.as_deref().unwrap_or("no result"));
            }
        }
        let _ = writeln!(out, "bare loop: {} cycles of {:.0} µs, {} overruns", p.cycles, us(p.period_ns as f64), p.overruns);
        for pr in &p.problems {
            let _ = writeln!(out, "  scheduling: {pr}");
        }
        out
    }
}

/// The in-flight probe's SCHED_FIFO priority: one below the lowest real-time
/// service's; normal priority when that is already 1 (or nothing runs real-time).
pub fn priority_below(lowest: Option<i32>) -> Option<i32> {
    lowest.filter(|p| *p > 1).map(|p| p - 1)
}

/// One wake-up of the in-flight probe: its absolute deadline and how late it woke.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeWake {
    pub deadline_ns: u64,
    pub late_ns: u64,
}

/// The bare loop of [`probe`], run *during* a flight for `duration_ns`: its deadlines
/// are `phase_ns + (k + ½)·period`, half a tick out of phase with the plant's, so the
/// two never contend for the CPU at the same instant (the chain runs in the first
/// few hundred µs of a tick); at a priority below every real-time service, so it
/// never delays the flight. Returns each wake-up (allocated up front: no allocation
/// in the loop).
pub fn probe_beside(cpu: Option<usize>, fifo_priority: Option<i32>, period_ns: u64, phase_ns: u64, duration_ns: u64) -> (ProbeReport, Vec<ProbeWake>) {
    let (period, cycles) = probe_bounds(period_ns, duration_ns / period_ns.max(1));
    let base = ProbeReport { period_ns: period, requested_cpu: cpu, requested_priority: fifo_priority, ..Default::default() };
    let worker = base.clone();
    let spawned = std::thread::Builder::new().name("kestrel-probe".into()).spawn(move || {
        let mut r = worker;
        let mut wakes = Vec::with_capacity(cycles as usize);
        let sched = rt::apply(&SchedRequest { cpu, fifo_priority, mlockall: false, prefault_stack_bytes: 64 * 1024 });
        r.policy = sched.policy_name().to_string();
        r.priority = sched.priority;
        r.cpu = sched.cpu;
        r.problems = sched.problems;
        let mut h = new_hist();
        // The first deadline half a tick after a tick of the plant, in the future.
        let now = mono_now_ns();
        let half = period / 2;
        let k = now.saturating_sub(phase_ns) / period + 1;
        let mut deadline = phase_ns + k * period + half;
        for _ in 0..cycles {
            rt::sleep_until_ns(deadline);
            let woke = mono_now_ns();
            let late = woke.saturating_sub(deadline);
            h.saturating_record(late);
            wakes.push(ProbeWake { deadline_ns: deadline, late_ns: late });
            r.cycles += 1;
            deadline += period;
            if woke >= deadline {
                let missed = (woke - deadline) / period + 1;
                r.overruns += missed;
                deadline += missed * period;
            }
        }
        r.wake_latency_us = Percentiles::of(&h);
        (r, wakes)
    });
    match spawned.map(|h| h.join()) {
        Ok(Ok(r)) => r,
        Ok(Err(_)) => (ProbeReport { problems: vec!["the probe thread panicked".into()], ..base }, Vec::new()),
        Err(e) => (ProbeReport { problems: vec![format!("spawning the probe thread failed: {e}")], ..base }, Vec::new()),
    }
}

/// One window of the same-window comparison.
#[derive(Debug, Clone, Serialize)]
pub struct WindowRow {
    /// Start, s from the first window's.
    pub start_s: f64,
    /// The plant's timer wake-ups (wake − its absolute deadline).
    pub plant_wake_us: Percentiles,
    /// The bare loop's, in the same window.
    pub probe_wake_us: Percentiles,
    /// cyclictest's run in this window, when it ran.
    pub cyclictest: Option<CyclictestStats>,
    /// The plant's ticks whose actuator missed the deadline.
    pub deadline_misses: u64,
    /// The bare loop's wake-ups later than a whole tick: what the machine took away.
    pub probe_over_tick: u64,
}

/// The plant's timing samples and the probe's wake-ups, cut into windows of
/// `window_ns` from `start_ns` (a sample belongs to the window of its deadline).
pub fn same_window_rows(
    plant: &[TimingSample],
    probe: &[ProbeWake],
    cyclictest: &[(u64, CyclictestStats)],
    start_ns: u64,
    window_ns: u64,
    tick_ns: u64,
) -> Vec<WindowRow> {
    let end = probe.iter().map(|w| w.deadline_ns).chain(plant.iter().map(|t| t.intended_ns)).max().unwrap_or(start_ns);
    let n = (end.saturating_sub(start_ns) / window_ns.max(1) + 1) as usize;
    let index = |t: u64| (t >= start_ns).then(|| ((t - start_ns) / window_ns) as usize).filter(|i| *i < n);
    let mut ph: Vec<Histogram<u64>> = (0..n).map(|_| new_hist()).collect();
    let mut bh: Vec<Histogram<u64>> = (0..n).map(|_| new_hist()).collect();
    let mut misses = vec![0u64; n];
    let mut over = vec![0u64; n];
    for t in plant {
        if let Some(i) = index(t.intended_ns) {
            ph[i].saturating_record(t.wake_ns.saturating_sub(t.intended_ns));
            misses[i] += u64::from(t.status & timing_status::DEADLINE_MISS != 0);
        }
    }
    for w in probe {
        if let Some(i) = index(w.deadline_ns) {
            bh[i].saturating_record(w.late_ns);
            over[i] += u64::from(w.late_ns > tick_ns);
        }
    }
    // A window the listen only began or ended in (under half its ticks) says little.
    let half = window_ns / tick_ns.max(1) / 2;
    (0..n)
        .filter(|i| ph[*i].len() >= half && bh[*i].len() >= half)
        .map(|i| WindowRow {
            start_s: (i as u64 * window_ns) as f64 * 1e-9,
            plant_wake_us: Percentiles::of(&ph[i]),
            probe_wake_us: Percentiles::of(&bh[i]),
            cyclictest: cyclictest.iter().find(|(t, _)| index(*t) == Some(i)).map(|(_, c)| *c),
            deadline_misses: misses[i],
            probe_over_tick: over[i],
        })
        .collect()
}

/// `kestrel jitter --probe` on a flying topology: its loops and a bare loop (and
/// cyclictest, when installed), measured in the same windows.
#[derive(Debug, Clone, Serialize)]
pub struct SameWindow {
    pub window_s: f64,
    pub probe: ProbeReport,
    pub rows: Vec<WindowRow>,
    /// Over the whole listen: the plant's wake-up p99 over the bare loop's.
    pub plant_p99_over_probe_p99: f64,
    pub deadline_misses: u64,
    pub probe_over_tick: u64,
    pub cyclictest: Option<String>,
}

/// Listens to `instance` for `listen` while the bare loop runs beside it (and
/// cyclictest, in consecutive runs of one window each), on the plant's CPU below
/// every real-time service. The timing streams it heard, and the comparison.
pub fn same_window(
    instance: &str,
    listen: Duration,
    window: Duration,
    cpu: Option<usize>,
    fifo_priority: Option<i32>,
) -> Result<(HashMap<String, Vec<TimingSample>>, SameWindow), crate::CliError> {
    // The plant's phase and tick, from its first samples.
    let first = crate::introspect::collect_timing(instance, Duration::from_millis(200))?;
    let plant_topic = topology::timing(ServiceKind::Plant).name;
    let tick = crate::introspect::tick_period_ns(&first).unwrap_or(2_000_000);
    let phase = first.get(plant_topic).and_then(|v| v.last()).map(|t| t.intended_ns).unwrap_or_else(mono_now_ns);
    let listen_ns = listen.as_nanos() as u64;
    let window_ns = (window.as_nanos() as u64).max(tick);
    let start = mono_now_ns();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (timing, (probe, wakes), cyclic) = std::thread::scope(|s| {
        let cyc = s.spawn(|| {
            let mut runs = Vec::new();
            let mut note = None;
            while mono_now_ns() + window_ns <= start + listen_ns && !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let at = mono_now_ns();
                match cyclictest(cpu, fifo_priority, tick / 1000, window_ns / tick) {
                    None => {
                        note = Some("not installed (rt-tests)".to_string());
                        break;
                    }
                    Some(CyclictestReport { stats: Some(c), command, .. }) => {
                        note = Some(command);
                        runs.push((at, c));
                    }
                    Some(CyclictestReport { command, error, .. }) => {
                        note = Some(format!("{command} failed: {}", error.unwrap_or_default()));
                        break;
                    }
                }
            }
            (runs, note)
        });
        let probe = s.spawn(|| probe_beside(cpu, fifo_priority, tick, phase, listen_ns));
        let timing = crate::introspect::collect_timing(instance, listen);
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        (timing, probe.join().unwrap_or_default(), cyc.join().unwrap_or_default())
    });
    let timing = timing?;
    let plant: &[TimingSample] = timing.get(plant_topic).map_or(&[], |v| v.as_slice());
    let rows = same_window_rows(plant, &wakes, &cyclic.0, start, window_ns, tick);
    let mut ph = new_hist();
    for t in plant {
        ph.saturating_record(t.wake_ns.saturating_sub(t.intended_ns));
    }
    let plant_p99 = if ph.is_empty() { f64::NAN } else { ph.value_at_quantile(0.99) as f64 * 1e-3 };
    let report = SameWindow {
        window_s: window_ns as f64 * 1e-9,
        plant_p99_over_probe_p99: plant_p99 / probe.wake_latency_us.p99,
        deadline_misses: rows.iter().map(|r| r.deadline_misses).sum(),
        probe_over_tick: rows.iter().map(|r| r.probe_over_tick).sum(),
        cyclictest: cyclic.1,
        probe,
        rows,
    };
    Ok((timing, report))
}

impl SameWindow {
    pub fn human(&self) -> String {
        let p = &self.probe;
        let mut out = format!(
            "same windows of {:.1} s: the plant's timer wake-up beside a bare loop ({}, half a tick out of phase) [µs]\n",
            self.window_s,
            sched_label(&p.policy, p.priority, p.cpu)
        );
        out += "   window │ plant  p50    p99  p99.9     max │ bare  p50    p99  p99.9     max │ cyclictest avg    max │ misses  bare > tick\n";
        for r in &self.rows {
            let (a, b) = (&r.plant_wake_us, &r.probe_wake_us);
            let c = r.cyclictest.map_or("                    ".to_string(), |c| format!("{:>14.0} {:>6.0}", c.avg_us, c.max_us));
            let _ = writeln!(
                out,
                "  {:>5.1} s │ {:>10.1} {:>6.1} {:>6.1} {:>7.1} │ {:>9.1} {:>6.1} {:>6.1} {:>7.1} │ {c} │ {:>6} {:>12}",
                r.start_s, a.p50, a.p99, a.p999, a.max, b.p50, b.p99, b.p999, b.max, r.deadline_misses, r.probe_over_tick
            );
        }
        let _ = writeln!(
            out,
            "over the listen: plant p99 / bare-loop p99 = {:.2} (aim ≤ 1.5); deadline misses {} against {} bare-loop wake-ups later than a tick",
            self.plant_p99_over_probe_p99, self.deadline_misses, self.probe_over_tick
        );
        if let Some(c) = &self.cyclictest {
            let _ = writeln!(out, "cyclictest: {c}");
        }
        for pr in &p.problems {
            let _ = writeln!(out, "  scheduling: {pr}");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::samples::Header;

    const DT: u64 = 2_000_000;
    const T0: u64 = 1_000_000_000;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 0.002 * b.abs().max(1.0)
    }

    fn sample(seq: u64, intended: u64, wake: u64, compute: u64, publish: u64, e2e: u64, status: u32) -> TimingSample {
        TimingSample {
            header: Header { seq, stamp_ns: seq * DT, pub_mono_ns: publish },
            service_id: 0,
            status,
            intended_ns: intended,
            wake_ns: wake,
            compute_ns: compute,
            publish_ns: publish,
            e2e_ns: e2e,
        }
    }

    fn timing(streams: Vec<(&str, Vec<TimingSample>)>) -> HashMap<String, Vec<TimingSample>> {
        streams.into_iter().map(|(n, s)| (format!("diag/timing/{n}"), s)).collect()
    }

    #[test]
    fn constant_wake_latency_no_jitter_misses_counted() {
        let misses = [100u64, 200, 300];
        let plant: Vec<_> = (0..1000u64)
            .map(|k| {
                let i = T0 + k * DT;
                let miss = misses.contains(&k);
                sample(k, i, i + 50_000, 10_000, i + 51_000, if miss { 0 } else { 100_000 }, u32::from(miss))
            })
            .collect();
        // Reversed: the analysis must not depend on file order.
        let rig: Vec<_> = (0..1000u64).rev().map(|k| sample(k, T0 + k * DT, T0 + k * DT + 20_000, 3_000, T0 + k * DT + 25_000, 0, 0)).collect();
        let r = analyze_timing(&timing(vec![("rig", rig), ("plant", plant)]), DT);
        assert_eq!(r.services.iter().map(|s| s.service.as_str()).collect::<Vec<_>>(), ["plant", "rig"]);
        let p = &r.services[0];
        assert_eq!((p.cycles, p.deadline_misses), (1000, 3));
        assert!(close(p.wake_latency_us.p50, 50.0) && close(p.wake_latency_us.max, 50.0), "{:?}", p.wake_latency_us);
        assert_eq!(p.period_jitter_us.max, 0.0);
        assert_eq!(p.period_jitter_us.count, 999);
        assert!(close(p.compute_us.p50, 10.0));
        // Hit: 2000 − (50 + 1 + 100 + 10); miss: the wait ran to the deadline, then 10 µs of integration.
        assert!(close(p.slack_us.p50, 1839.0), "{:?}", p.slack_us);
        assert!((p.slack_us.min - -10.0).abs() < 2.5, "{:?}", p.slack_us);
        let g = &r.services[1];
        assert_eq!((g.cycles, g.deadline_misses), (1000, 0));
        assert!(close(g.wake_latency_us.p50, 20.0));
        assert_eq!(g.period_jitter_us.max, 0.0);
        assert!(close(g.slack_us.p50, 1975.0) && close(g.slack_us.min, 1975.0), "{:?}", g.slack_us);
        assert!(r.human().contains("plant: 1000 cycles, 3 deadline misses"));
    }

    #[test]
    fn period_jitter_measures_wake_spacing() {
        // Wakes alternately 0 and 30 µs late: every Δwake is dt ± 30 µs.
        let plant: Vec<_> = (0..100u64)
            .map(|k| {
                let i = T0 + k * DT;
                let w = i + if k % 2 == 0 { 0 } else { 30_000 };
                sample(k, i, w, 1_000, w + 1_000, 50_000, 0)
            })
            .collect();
        let p = &analyze_timing(&timing(vec![("plant", plant)]), DT).services[0];
        assert!(close(p.period_jitter_us.p50, 30.0) && close(p.period_jitter_us.max, 30.0), "{:?}", p.period_jitter_us);
    }

    #[test]
    fn hop_latencies_of_a_known_chain() {
        let (mut plant, mut rig, mut pos, mut att) = (vec![], vec![], vec![], vec![]);
        let us = 1_000u64;
        for k in 0..500u64 {
            let i = T0 + k * DT;
            let p = i + us; // state published
            rig.push(sample(k, p, p + 20 * us, us, p + 30 * us, 0, 0));
            pos.push(sample(k, p + 2 * us, p + 25 * us, us, p + 40 * us, 0, 0));
            att.push(sample(k, p + 40 * us, p + 45 * us, us, p + 60 * us, 0, 0));
            let miss = k == 7;
            plant.push(sample(k, i, i, us, p, if miss { 0 } else { 70 * us }, u32::from(miss)));
        }
        let r = analyze_latency(&timing(vec![("plant", plant), ("rig", rig), ("position", pos), ("attitude", att)]));
        let want = [
            ("plant->rig", 20.0, 500),
            ("plant->position", 23.0, 500),
            ("rig->attitude", 15.0, 500),
            ("position->attitude", 5.0, 500),
            ("attitude->plant", 10.0, 499),
            ("end-to-end", 70.0, 499),
            ("within rig", 10.0, 500),
            ("within position", 15.0, 500),
            ("within attitude", 15.0, 500),
        ];
        assert_eq!(r.hops.len(), want.len());
        for (h, (name, v, n)) in r.hops.iter().zip(want) {
            assert_eq!(h.hop, name);
            assert_eq!(h.latency_us.count, n, "{name}");
            assert!(close(h.latency_us.p50, v) && close(h.latency_us.max, v), "{name}: {:?}", h.latency_us);
        }
        assert!(r.human().contains("plant → rig"));
    }

    #[test]
    fn text_histogram_buckets() {
        let lat = [3u64, 3, 3, 3, 3, 7, 7, 500];
        let plant: Vec<_> = lat.iter().enumerate().map(|(k, l)| sample(k as u64, T0, T0 + l * 1000 + 400, 0, 0, 0, 0)).collect();
        let rig = vec![sample(0, T0, T0 + 7_999, 0, 0, 0, 0)];
        let h = text_histogram(&timing(vec![("plant", plant), ("rig", rig)]), 1, 100);
        let lines: Vec<&str> = h.lines().collect();
        assert!(lines[0].ends_with("columns: plant rig"), "{h}");
        assert_eq!(lines[1], "# Histogram");
        assert_eq!(lines[2], "000003 000005\t000000");
        assert_eq!(lines[3], "000007 000002\t000001");
        assert_eq!(lines[4], "# Total: 000000008 000000001");
        assert_eq!(lines[5], "# Min Latencies: 00003 00007");
        assert_eq!(lines[6], "# Avg Latencies: 00066 00007");
        assert_eq!(lines[7], "# Max Latencies: 00500 00007");
        assert_eq!(lines[8], "# Histogram Overflows: 00001 00000");
        // 5 µs buckets gather 3 and 7 µs apart: rows 0 and 5.
        let h5 = text_histogram(&timing(vec![("plant", (0..4).map(|k| sample(k, T0, T0 + [3, 4, 7, 9][k as usize] * 1000, 0, 0, 0, 0)).collect())]), 5, 100);
        assert!(h5.contains("\n000000 000002\n000005 000002\n"), "{h5}");
    }

    #[test]
    fn same_window_rows_put_each_sample_in_the_window_of_its_deadline() {
        // Two 1 s windows: the plant late by 10 µs then 500 µs with a miss; the probe
        // late by 5 µs, then once by more than a tick.
        let w = 1_000_000_000;
        let mut plant = Vec::new();
        let mut probe = Vec::new();
        for k in 0..1000u64 {
            let t = T0 + k * DT;
            let late = if t < T0 + w { 10_000 } else { 500_000 };
            let status = if k == 700 { timing_status::DEADLINE_MISS } else { 0 };
            plant.push(sample(k, t, t + late, 0, 0, 0, status));
            probe.push(ProbeWake { deadline_ns: t + DT / 2, late_ns: if k == 900 { 3 * DT } else { 5_000 } });
        }
        let rows = same_window_rows(&plant, &probe, &[], T0, w, DT);
        assert_eq!(rows.len(), 2);
        assert!(close(rows[0].plant_wake_us.p99, 10.0) && close(rows[1].plant_wake_us.p50, 500.0), "{rows:?}");
        assert!(close(rows[0].probe_wake_us.max, 5.0));
        assert_eq!((rows[0].deadline_misses, rows[1].deadline_misses), (0, 1));
        assert_eq!((rows[0].probe_over_tick, rows[1].probe_over_tick), (0, 1));
        assert_eq!(rows[1].start_s, 1.0);
    }

    #[test]
    fn probe_runs_its_cycles() {
        let r = probe(None, None, 1_000_000, 200);
        assert_eq!(r.cycles, 200);
        assert_eq!(r.wake_latency_us.count, 200);
        assert!(r.wake_latency_us.p50 >= 0.0);
        assert!(!r.policy.is_empty());
        assert!(r.human().contains("200 cycles"));
    }

    #[test]
    fn probe_bounds_never_spin_nor_run_forever() {
        assert_eq!(probe_bounds(0, 10), (PROBE_MIN_PERIOD_NS, 10));
        assert_eq!(probe_bounds(1_000_000, u64::MAX), (1_000_000, PROBE_MAX_NS / 1_000_000));
    }

    #[test]
    fn parses_cyclictest_summary() {
        let out = "# /dev/cpu_dma_latency set to 0us\n\
                   policy: fifo: loadavg: 0.52 0.40 0.31 1/312 4242\n\
                   T: 0 ( 1234) P:80 I:1000 C:   1000 Min:      3 Act:    5 Avg:    6 Max:      40\n";
        let s = parse_cyclictest(out).expect("parsed");
        assert_eq!(s, CyclictestStats { priority: 80, interval_us: 1000, cycles: 1000, min_us: 3.0, avg_us: 6.0, max_us: 40.0 });
        // Wide counters leave no space after the key.
        let s = parse_cyclictest("T: 0 (99999) P:0 I:2000 C:12345678 Min:      1 Act:    2 Avg:    3 Max:   1234\n").expect("parsed");
        assert_eq!((s.cycles, s.max_us), (12_345_678, 1234.0));
        assert_eq!(parse_cyclictest("cyclictest: unable to change scheduling policy\n"), None);
    }

    #[test]
    fn side_by_side_lists_every_source() {
        let plant: Vec<_> = (0..10u64).map(|k| sample(k, T0 + k * DT, T0 + k * DT + 40_000, 0, 0, 0, 0)).collect();
        let ours = analyze_timing(&timing(vec![("plant", plant)]), DT);
        let r = probe_side_by_side(None, None, 1_000_000, 50, Some(&ours));
        assert_eq!(r.probe.cycles, 50);
        let h = r.human();
        assert!(h.contains("kestrel plant (timer)") && h.contains("bare loop") && h.contains("cyclictest"), "{h}");
    }
}
