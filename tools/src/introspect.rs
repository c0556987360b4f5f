//! `kestrel topics` and `kestrel echo TOPIC`: live introspection of a running
//! topology, in the manner of `ros2 topic hz` / `ros2 topic echo`.

use kestrel_common::config::Mode;
use kestrel_common::samples::*;
use kestrel_common::topology::{self, Sample, Topic, TopicVisitor};
use crate::CliError;
use kestrel_runtime::ipc::Bus;
use std::time::{Duration, Instant};

/// What to do when there is nothing to look at.
const START_ONE: &str = " (start one, e.g. `kestrel up config/case1.toml --mode realtime`, and look again while it flies)";

/// The instance to look at: the one given, or the only live one on this machine.
/// Liveness is iceoryx2's node liveness; what stale instances left behind is
/// removed on the way. Nothing is created for an instance that is not running.
pub fn pick_instance(given: Option<String>) -> Result<String, CliError> {
    if let Some(i) = given {
        if !kestrel_runtime::ipc::valid_instance(&i) {
            return Err(CliError::Input(format!("argument `--instance {i}`: use 1..32 of [A-Za-z0-9-]")));
        }
        if !Bus::instance_alive(&i) {
            return Err(CliError::Failed(format!("instance `{i}` is not running{START_ONE}")));
        }
        return Ok(i);
    }
    let mut live = Vec::new();
    for i in Bus::instances() {
        if Bus::instance_alive(&i) {
            live.push(i);
        } else {
            Bus::remove_stale(&i);
        }
    }
    match live.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(CliError::Failed(format!("no Kestrel topology is running{START_ONE}"))),
        many => Err(CliError::Failed(format!("several topologies are running ({}); pick one with --instance", many.join(", ")))),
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

fn observe<T: Sample>(
    bus: &Bus,
    topic: Topic<T>,
    window: Duration,
    mut each: impl FnMut(&T) -> bool,
) -> Result<TopicStats, CliError> {
    let (sub, publishers) = bus.observer(topic)?;
    let t0 = Instant::now();
    let (mut count, mut first_ns, mut last_ns, mut last) = (0u64, None, 0u64, None);
    'window: while t0.elapsed() < window {
        while let Some(s) = sub.try_recv()? {
            let t = s.header().pub_mono_ns;
            first_ns.get_or_insert(t);
            last_ns = t;
            count += 1;
            let more = each(&s);
            last = Some(s);
            if !more {
                break 'window;
            }
        }
        // A tool, not a loop under a deadline: a short sleep between drains is fine.
        std::thread::sleep(Duration::from_millis(2));
    }
    let span_s = first_ns.map_or(0.0, |f| (last_ns.saturating_sub(f)) as f64 * 1e-9);
    Ok(TopicStats {
        topic: topic.name.to_string(),
        type_name: topology::type_name(T::SCHEMA_NAME),
        publishers,
        count,
        rate_hz: if count > 1 && span_s > 0.0 { (count - 1) as f64 / span_s } else { 0.0 },
        last_seq: last.as_ref().map(|s| s.header().seq),
        last: last.map(|s| format!("{s:?}")),
    })
}

/// The error for a topic the table does not have, listing the ones it has.
fn unknown_topic(name: &str) -> CliError {
    let known: Vec<&str> = topology::topic_infos().iter().map(|t| t.name).collect();
    // The nearest name, if it is a typo away (an `s` too many, a letter swapped).
    let nearest = known.iter().map(|k| (edit_distance(name, k), *k)).min().filter(|(d, _)| *d <= 3);
    let hint = nearest.map(|(_, k)| format!(" (did you mean `{k}`?)")).unwrap_or_default();
    CliError::Input(format!("unknown topic `{name}`{hint}; the topics are: {}", known.join(", ")))
}

/// Levenshtein distance: insertions, deletions and substitutions, one each.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let up = row[j + 1];
            row[j + 1] = (up + 1).min(row[j] + 1).min(diag + usize::from(ca != *cb));
            diag = up;
        }
    }
    row[b.len()]
}

/// Ok when the topology table has a topic of that name; else the list of those it has.
pub fn known_topic(name: &str) -> Result<(), CliError> {
    if topology::topic_infos().iter().any(|t| t.name == name) {
        Ok(())
    } else {
        Err(unknown_topic(name))
    }
}

/// How `kestrel echo` prints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EchoFormat {
    /// At most this many samples a second (0: every one).
    pub max_hz: f64,
    /// One JSON object per line (for jq and scripts) instead of the Rust debug form.
    pub json: bool,
    /// Stop after the first sample.
    pub once: bool,
}

/// Watches one topic (whatever its type) for a window, optionally printing samples.
struct Watch<'a> {
    bus: &'a Bus,
    window: Duration,
    /// How to print (None: print nothing).
    print: Option<EchoFormat>,
    out: Option<Result<TopicStats, CliError>>,
}

impl TopicVisitor for Watch<'_> {
    fn visit<T: Sample>(&mut self, topic: Topic<T>) {
        let Some(fmt) = self.print else {
            self.out = Some(observe(self.bus, topic, self.window, |_| true));
            return;
        };
        let min_gap = if fmt.max_hz > 0.0 { Duration::from_secs_f64(1.0 / fmt.max_hz) } else { Duration::ZERO };
        let mut last_print: Option<Instant> = None;
        self.out = Some(observe(self.bus, topic, self.window, |s: &T| {
            if last_print.is_none_or(|t| t.elapsed() >= min_gap) {
                use std::io::Write;
                // A closed pipe (`| head`) just ends the printing.
                let mut out = std::io::stdout().lock();
                if fmt.json {
                    let _ = writeln!(out, "{}", serde_json::to_string(s).unwrap_or_default());
                } else {
                    let _ = writeln!(out, "{s:#?}");
                    if let Some(note) = names_of(s) {
                        let _ = writeln!(out, "  ({note})");
                    }
                    let _ = writeln!(out, "---");
                }
                last_print = Some(Instant::now());
            }
            // Go on unless one sample was all that was asked for.
            !fmt.once
        }));
    }
}

/// The codes of a sample spelt out: status bits, service, state, policy, command.
fn names_of<T: 'static>(s: &T) -> Option<String> {
    let any = s as &dyn std::any::Any;
    let service = |id: u32| ServiceKind::from_id(id).map_or("?", |k| k.name());
    if let Some(st) = any.downcast_ref::<ServiceStatus>() {
        let state = ServiceState::from_u32(st.state).map_or("?", |s| s.name());
        let cpu = if st.cpu == u32::MAX { "any".to_string() } else { st.cpu.to_string() };
        return Some(format!(
            "service {}, state {state}, policy {} priority {}, cpu {cpu}",
            service(st.service_id),
            kestrel_runtime::rt::policy_name(st.policy as i32),
            st.priority
        ));
    }
    if let Some(t) = any.downcast_ref::<TimingSample>() {
        let miss = if t.status & timing::DEADLINE_MISS != 0 { "DEADLINE_MISS" } else { "-" };
        return Some(format!("service {}, status {miss}", service(t.service_id)));
    }
    if let Some(c) = any.downcast_ref::<RunControl>() {
        let cmd = match c.command {
            x if x == RunCommand::Start as u32 => "start",
            x if x == RunCommand::Stop as u32 => "stop",
            _ => "?",
        };
        return Some(format!("command {cmd}"));
    }
    let word = if let Some(x) = any.downcast_ref::<RigState>() {
        x.status
    } else if let Some(x) = any.downcast_ref::<NavPosition>() {
        x.status
    } else if let Some(x) = any.downcast_ref::<PlantTruth>() {
        x.status
    } else if let Some(x) = any.downcast_ref::<ImuSample>() {
        x.status
    } else if let Some(x) = any.downcast_ref::<AttitudeSetpoint>() {
        x.status
    } else if let Some(x) = any.downcast_ref::<ActuatorCommand>() {
        x.status
    } else {
        return None;
    };
    Some(format!("status {}", status::describe(word)))
}

fn watch(bus: &Bus, topic: &str, window: Duration, print: Option<EchoFormat>) -> Result<TopicStats, CliError> {
    let mut w = Watch { bus, window, print, out: None };
    if !topology::visit_named(topic, &mut w) {
        return Err(unknown_topic(topic));
    }
    w.out.unwrap_or_else(|| Err(unknown_topic(topic)))
}

/// One topic observed while others are: drained in turn within one window.
trait Observed {
    fn drain(&mut self) -> Result<(), CliError>;
    fn stats(&self) -> TopicStats;
}

struct Observer<T: Sample> {
    topic: Topic<T>,
    sub: kestrel_runtime::ipc::Sub<T>,
    publishers: usize,
    count: u64,
    first_ns: Option<u64>,
    last_ns: u64,
    last_seq: Option<u64>,
}

impl<T: Sample> Observed for Observer<T> {
    fn drain(&mut self) -> Result<(), CliError> {
        while let Some(s) = self.sub.try_recv()? {
            let t = s.header().pub_mono_ns;
            self.first_ns.get_or_insert(t);
            self.last_ns = t;
            self.count += 1;
            self.last_seq = Some(s.header().seq);
        }
        Ok(())
    }
    fn stats(&self) -> TopicStats {
        let span_s = self.first_ns.map_or(0.0, |f| (self.last_ns.saturating_sub(f)) as f64 * 1e-9);
        TopicStats {
            topic: self.topic.name.to_string(),
            type_name: topology::type_name(T::SCHEMA_NAME),
            publishers: self.publishers,
            count: self.count,
            rate_hz: if self.count > 1 && span_s > 0.0 { (self.count - 1) as f64 / span_s } else { 0.0 },
            last_seq: self.last_seq,
            last: None,
        }
    }
}

/// Subscribes to each named topic, whatever its type.
struct Subscribe<'a> {
    bus: &'a Bus,
    out: Vec<Box<dyn Observed>>,
    error: Option<CliError>,
}

impl TopicVisitor for Subscribe<'_> {
    fn visit<T: Sample>(&mut self, topic: Topic<T>) {
        match self.bus.observer(topic) {
            Ok((sub, publishers)) => self.out.push(Box::new(Observer {
                topic,
                sub,
                publishers,
                count: 0,
                first_ns: None,
                last_ns: 0,
                last_seq: None,
            })),
            Err(e) => self.error = self.error.take().or(Some(e.into())),
        }
    }
}

/// Every topic of the instance, with its rate, all measured in the same window (so
/// their "last seq" columns are from the same moment).
pub fn topics(instance: &str, window: Duration) -> Result<Vec<TopicStats>, CliError> {
    let names = Bus::list_topics(instance)?;
    if names.is_empty() {
        return Err(CliError::Failed(format!("instance `{instance}` has no topics")));
    }
    let bus = Bus::open(instance, "kestrel-topics", Mode::Lockstep)?;
    let mut subscribe = Subscribe { bus: &bus, out: Vec::new(), error: None };
    // Only the table's topics: anything else (a bench's ping-pong) has no known type.
    for n in names.iter().filter(|n| topology::topic_infos().iter().any(|t| t.name == n.as_str())) {
        topology::visit_named(n, &mut subscribe);
    }
    if let Some(e) = subscribe.error {
        return Err(e);
    }
    let mut observed = subscribe.out;
    let t0 = Instant::now();
    while t0.elapsed() < window {
        for o in observed.iter_mut() {
            o.drain()?;
        }
        // A tool, not a loop under a deadline: a short sleep between drains is fine.
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(observed.iter().map(|o| o.stats()).collect())
}

pub fn human_topics(stats: &[TopicStats]) -> String {
    let mut s = format!("{:<26}{:<18}{:>11}{:>11}{:>12}\n", "topic", "type", "publishers", "rate [Hz]", "last seq");
    for t in stats {
        let last = t.last_seq.map_or("-".to_string(), |q| q.to_string());
        s += &format!("{:<26}{:<18}{:>11}{:>11.1}{:>12}\n", t.topic, t.type_name, t.publishers, t.rate_hz, last);
    }
    if stats.iter().any(|t| t.rate_hz == 0.0) {
        s += "(0.0 Hz: fewer than two samples in the window; diag/status/* publish about once a second and \
              launcher/control only at start and stop, so a longer --window shows their rate)\n";
    }
    s += "(`kestrel echo TOPIC` prints the samples themselves)\n";
    s
}

/// Print the samples of `topic` for `window` (or until the first, with `once`).
pub fn echo(instance: &str, topic: &str, window: Duration, fmt: EchoFormat) -> Result<TopicStats, CliError> {
    known_topic(topic)?;
    let bus = Bus::open(instance, "kestrel-echo", Mode::Lockstep)?;
    watch(&bus, topic, window, Some(fmt))
}

/// The four services' diag/timing samples of a live topology over `window`.
pub fn collect_timing(instance: &str, window: Duration) -> Result<std::collections::HashMap<String, Vec<TimingSample>>, CliError> {
    let bus = Bus::open(instance, "kestrel-jitter", Mode::Lockstep)?;
    let mut out = std::collections::HashMap::new();
    let mut subs = Vec::new();
    for k in ServiceKind::REALTIME {
        let t = topology::timing(k);
        let (sub, _) = bus.observer(t)?;
        subs.push((t.name.to_string(), sub));
    }
    let t0 = Instant::now();
    while t0.elapsed() < window {
        for (t, sub) in &subs {
            while let Some(s) = sub.try_recv()? {
                out.entry(t.clone()).or_insert_with(Vec::new).push(s);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if out.values().all(|v| v.is_empty()) {
        return Err(CliError::Failed(format!("no timing samples from instance `{instance}` in {window:?}: is it flying?")));
    }
    Ok(out)
}

/// The tick period from the plant's consecutive stamps (the smallest positive step).
pub fn tick_period_ns(timing: &std::collections::HashMap<String, Vec<TimingSample>>) -> Option<u64> {
    let p = timing.get(topology::timing(ServiceKind::Plant).name)?;
    p.windows(2).filter_map(|w| w[1].header.stamp_ns.checked_sub(w[0].header.stamp_ns)).filter(|d| *d > 0).min()
}

/// Each service's status (they publish about once a second): its state and what its
/// watchdogs and input checks did so far. As soon as every service has sent one, or
/// after `window` with those that did.
pub fn service_statuses(instance: &str, window: Duration) -> Result<Vec<(ServiceKind, Option<ServiceStatus>)>, CliError> {
    let bus = Bus::open(instance, "kestrel-status", Mode::Lockstep)?;
    let mut subs = Vec::new();
    for k in ServiceKind::ALL {
        let (sub, _) = bus.observer(topology::status(k))?;
        subs.push((k, sub, None));
    }
    let t0 = Instant::now();
    while t0.elapsed() < window {
        for (_, sub, last) in subs.iter_mut() {
            while let Some(s) = sub.try_recv()? {
                *last = Some(s);
            }
        }
        if subs.iter().all(|(_, _, s)| s.is_some()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(subs.into_iter().map(|(k, _, s)| (k, s)).collect())
}

/// How long a status can take to come: the services publish about once a second.
pub const STATUS_WINDOW: Duration = Duration::from_millis(1100);

/// Both of `kestrel topics`' tables, measured side by side: the topics' rates over
/// `window`, and the services' statuses on a thread beside them (so the whole takes
/// the window, not the window and then a status period). The statuses are None
/// when they could not be read (a service whose status topic is not there yet).
pub fn snapshot(instance: &str, window: Duration) -> Result<(Vec<TopicStats>, Option<Vec<(ServiceKind, Option<ServiceStatus>)>>), CliError> {
    std::thread::scope(|scope| {
        let statuses = scope.spawn(|| service_statuses(instance, window.max(STATUS_WINDOW)));
        let measured = topics(instance, window);
        let st = statuses.join().map_err(|_| CliError::Failed("the status reader panicked".into()))?;
        Ok((measured?, st.ok()))
    })
}

/// `kestrel topics --watch`: both tables, measured in one window (the services'
/// statuses on a thread beside the topics), redrawn each window until Ctrl-C or the
/// instance ends.
pub fn watch_tables(instance: &str, window: Duration) -> Result<(), CliError> {
    use std::io::{IsTerminal, Write};
    kestrel_runtime::rt::install_termination_handler();
    let tty = std::io::stdout().is_terminal();
    loop {
        // The instance may end between two redraws: that is the watch's end, not an error.
        let (topics, st) = match snapshot(instance, window) {
            Ok(both) => both,
            Err(e) => {
                // A topic gone while the instance lives: its services are stopping one
                // after another (or something is wrong, if it lives on).
                if !ended_within(instance, Duration::from_secs(2)) {
                    return Err(e);
                }
                Bus::remove_stale(instance);
                println!("instance `{instance}` has ended");
                return Ok(());
            }
        };
        let mut out = std::io::stdout().lock();
        let screen = format!(
            "{}kestrel topics --watch: instance `{instance}` (every {:.1} s; Ctrl-C to stop)\n\n{}\n{}",
            if tty { "\x1b[H\x1b[2J" } else { "" },
            window.as_secs_f64(),
            human_topics(&topics),
            st.as_deref().map(human_services).unwrap_or_default()
        );
        // A closed pipe ends the watch.
        if out.write_all(screen.as_bytes()).and_then(|_| out.flush()).is_err() {
            return Ok(());
        }
        drop(out);
        if kestrel_runtime::rt::termination_requested() {
            return Ok(());
        }
        if !Bus::instance_alive(instance) {
            // Our own readers may have outlived the launcher's cleanup: what they
            // kept of the dead instance goes (nothing of a live one is touched).
            Bus::remove_stale(instance);
            println!("instance `{instance}` has ended");
            return Ok(());
        }
    }
}

/// Whether `instance` has ended, or ends within `limit`.
fn ended_within(instance: &str, limit: Duration) -> bool {
    let t0 = Instant::now();
    while Bus::instance_alive(instance) {
        if t0.elapsed() > limit {
            return false;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    true
}

/// The services table `kestrel topics` prints under the topics: state, deadline
/// misses and the watchdogs' faults block, live.
pub fn human_services(st: &[(ServiceKind, Option<ServiceStatus>)]) -> String {
    let mut s = format!(
        "{:<10}{:>9}{:>10}{:>10}{:>9}{:>10}{:>11}{:>10}\n",
        "service", "state", "cycles", "misses", "held", "failsafe", "fs ticks", "rejected"
    );
    for (k, v) in st {
        match v {
            Some(v) => {
                let state = match v.state {
                    0 => "starting",
                    1 => "ready",
                    2 if v.failsafe_ticks > 0 && v.failsafe_entries > 0 => "running*",
                    2 => "running",
                    3 => "done",
                    _ => "failed",
                };
                s += &format!(
                    "{:<10}{:>9}{:>10}{:>10}{:>9}{:>10}{:>11}{:>10}\n",
                    k.name(),
                    state,
                    v.cycles,
                    v.deadline_misses,
                    v.held_ticks,
                    v.failsafe_entries,
                    v.failsafe_ticks,
                    v.rejected_inputs
                );
            }
            None => s += &format!("{:<10}{:>9}\n", k.name(), "silent"),
        }
    }
    s += "(running*: has been in a failsafe; held/failsafe/fs ticks are its watchdogs' counts, rejected its input checks')\n";
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_topic_a_typo_away_is_named_and_a_far_one_is_not() {
        assert_eq!(edit_distance("ctrl/actuators", "ctrl/actuator"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        let m = unknown_topic("ctrl/actuators").to_string();
        assert!(m.contains("did you mean `ctrl/actuator`?"), "{m}");
        let m = unknown_topic("motors").to_string();
        assert!(!m.contains("did you mean"), "{m}");
        assert!(m.contains("ctrl/actuator"), "every topic still listed: {m}");
    }
}
