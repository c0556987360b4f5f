//! `kestrel topics` and `kestrel echo TOPIC`: live introspection of a running
//! topology, in the manner of `ros2 topic hz` / `ros2 topic echo`.

use kestrel_common::config::Mode;
use kestrel_runtime::ipc::{Bus, ZeroCopySend};
use kestrel_common::samples::*;
use kestrel_common::topics;
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// The instance to look at: the one given, or the only one on this machine.
pub fn pick_instance(given: Option<String>) -> Result<String, String> {
    if let Some(i) = given {
        return Ok(i);
    }
    let all = Bus::instances();
    match all.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err("no Kestrel topology is running (no kst_* files in /dev/shm)".into()),
        many => Err(format!("several instances exist ({}); pick one with --instance", many.join(", "))),
    }
}

pub struct TopicStats {
    pub topic: String,
    pub type_name: &'static str,
    pub publishers: usize,
    pub count: u64,
    pub rate_hz: f64,
    /// The newest sample's tick (seq) and its full text.
    pub last_seq: Option<u64>,
    pub last: Option<String>,
}

fn observe<T: ZeroCopySend + Debug + Copy + Stamped + 'static>(
    bus: &Bus,
    topic: &str,
    type_name: &'static str,
    window: Duration,
    mut each: impl FnMut(&T),
) -> Result<TopicStats, String> {
    let (sub, publishers) = bus.observer::<T>(topic).map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let (mut count, mut first_ns, mut last_ns, mut last) = (0u64, None, 0u64, None);
    while t0.elapsed() < window {
        while let Some(s) = sub.try_recv().map_err(|e| e.to_string())? {
            let t = s.header().pub_mono_ns;
            first_ns.get_or_insert(t);
            last_ns = t;
            count += 1;
            each(&s);
            last = Some(s);
        }
        // A tool, not a loop under a deadline: a short sleep between drains is fine.
        std::thread::sleep(Duration::from_millis(2));
    }
    let span_s = first_ns.map_or(0.0, |f| (last_ns.saturating_sub(f)) as f64 * 1e-9);
    Ok(TopicStats {
        topic: topic.to_string(),
        type_name,
        publishers,
        count,
        rate_hz: if count > 1 && span_s > 0.0 { (count - 1) as f64 / span_s } else { 0.0 },
        last_seq: last.as_ref().map(|s| s.header().seq),
        last: last.map(|s| format!("{s:?}")),
    })
}

/// Run `f` with the sample type of `topic`.
macro_rules! with_type {
    ($topic:expr, $f:ident, $($arg:expr),*) => {{
        let t: &str = $topic;
        match t {
            topics::RIG_STATE => $f::<RigState>($($arg,)* "RigState"),
            topics::NAV_POSITION => $f::<NavPosition>($($arg,)* "NavPosition"),
            topics::PLANT_TRUTH => $f::<PlantTruth>($($arg,)* "PlantTruth"),
            topics::IMU_SAMPLE => $f::<ImuSample>($($arg,)* "ImuSample"),
            topics::ATTITUDE_SETPOINT => $f::<AttitudeSetpoint>($($arg,)* "AttitudeSetpoint"),
            topics::ACTUATOR => $f::<ActuatorCommand>($($arg,)* "ActuatorCommand"),
            topics::LAUNCHER_CONTROL => $f::<RunControl>($($arg,)* "RunControl"),
            t if t.starts_with(topics::DIAG_TIMING_PREFIX) => $f::<TimingSample>($($arg,)* "TimingSample"),
            t if t.starts_with("diag/status/") => $f::<ServiceStatus>($($arg,)* "ServiceStatus"),
            other => Err(format!("unknown topic `{other}` (see `kestrel topics`)")),
        }
    }};
}

fn stats_of<T: ZeroCopySend + Debug + Copy + Stamped + 'static>(
    bus: &Bus,
    topic: &str,
    window: Duration,
    type_name: &'static str,
) -> Result<TopicStats, String> {
    observe::<T>(bus, topic, type_name, window, |_| {})
}

/// Every topic of the instance, with its rate over `window`.
pub fn topics(instance: &str, window: Duration) -> Result<Vec<TopicStats>, String> {
    let names = Bus::list_topics(instance).map_err(|e| e.to_string())?;
    if names.is_empty() {
        return Err(format!("instance `{instance}` has no topics"));
    }
    let bus = Bus::open(instance, "kestrel-topics", Mode::Lockstep).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for n in names.iter().filter(|n| !n.starts_with("bench/")) {
        out.push(with_type!(n.as_str(), stats_of, &bus, n, window)?);
    }
    Ok(out)
}

pub fn human_topics(stats: &[TopicStats]) -> String {
    let mut s = format!("{:<26}{:<18}{:>11}{:>11}{:>12}\n", "topic", "type", "publishers", "rate [Hz]", "last seq");
    for t in stats {
        let last = t.last_seq.map_or("-".to_string(), |q| q.to_string());
        s += &format!("{:<26}{:<18}{:>11}{:>11.1}{:>12}\n", t.topic, t.type_name, t.publishers, t.rate_hz, last);
    }
    s += "(`kestrel echo TOPIC` prints the samples themselves)\n";
    s
}

fn echo_of<T: ZeroCopySend + Debug + Copy + Stamped + 'static>(
    bus: &Bus,
    topic: &str,
    window: Duration,
    max_hz: f64,
    type_name: &'static str,
) -> Result<TopicStats, String> {
    let min_gap = if max_hz > 0.0 { Duration::from_secs_f64(1.0 / max_hz) } else { Duration::ZERO };
    let mut last_print: Option<Instant> = None;
    observe::<T>(bus, topic, type_name, window, |s| {
        if last_print.is_none_or(|t| t.elapsed() >= min_gap) {
            use std::io::Write;
            // A closed pipe (`| head`) just ends the printing.
            let _ = writeln!(std::io::stdout().lock(), "{s:#?}\n---");
            last_print = Some(Instant::now());
        }
    })
}

/// Print the samples of `topic` (at most `max_hz` a second) for `window`.
pub fn echo(instance: &str, topic: &str, window: Duration, max_hz: f64) -> Result<TopicStats, String> {
    let bus = Bus::open(instance, "kestrel-echo", Mode::Lockstep).map_err(|e| e.to_string())?;
    with_type!(topic, echo_of, &bus, topic, window, max_hz)
}

/// The four services' diag/timing samples of a live topology over `window`.
pub fn collect_timing(instance: &str, window: Duration) -> Result<std::collections::HashMap<String, Vec<TimingSample>>, String> {
    let bus = Bus::open(instance, "kestrel-jitter", Mode::Lockstep).map_err(|e| e.to_string())?;
    let mut out = std::collections::HashMap::new();
    let mut subs = Vec::new();
    for s in ["plant", "rig", "position", "attitude"] {
        let t = topics::timing_topic(s);
        let (sub, _) = bus.observer::<TimingSample>(&t).map_err(|e| e.to_string())?;
        subs.push((t, sub));
    }
    let t0 = Instant::now();
    while t0.elapsed() < window {
        for (t, sub) in &subs {
            while let Some(s) = sub.try_recv().map_err(|e| e.to_string())? {
                out.entry(t.clone()).or_insert_with(Vec::new).push(s);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if out.values().all(|v| v.is_empty()) {
        return Err(format!("no timing samples from instance `{instance}` in {window:?}: is it flying?"));
    }
    Ok(out)
}

/// The tick period from the plant's consecutive stamps (the smallest positive step).
pub fn tick_period_ns(timing: &std::collections::HashMap<String, Vec<TimingSample>>) -> Option<u64> {
    let p = timing.get("diag/timing/plant")?;
    p.windows(2).filter_map(|w| w[1].header.stamp_ns.checked_sub(w[0].header.stamp_ns)).filter(|d| *d > 0).min()
}
