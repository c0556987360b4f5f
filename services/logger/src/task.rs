//! The logger as a runtime task: its inputs are every topic the topology table marks
//! as logged, on the recorder's deep buffers. It is woken by none of them: every few
//! ms (its [`Task::poll_timeout`]) the executor drains them round-robin (batching, as
//! recorders do, so no real-time publisher is ever woken for it). Each sample's
//! sequence is accounted per topic and the sample handed to the [`Recorder`].
//! Lockstep: the publishers' backpressure makes it lossless. Realtime: buffers
//! overflow rather than block, and every lost sample shows as a sequence gap — in
//! the run result and in the log's metadata.

use crate::recorder::Recorder;
use crate::SeqTracker;
use kestrel_common::config::{Config, LogConfig};
use kestrel_common::results::{LoggerResult, TopicCounts};
use kestrel_common::samples::{AnySample, SampleFn};
use kestrel_common::topology::{self, Sample, Topic, TopicClass, TopicVisitor};
use kestrel_flightlog::McapRecorder;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::service::{Interrupt, ServiceArgs};
use kestrel_runtime::task::{Cycles, Inputs, Outbox, Outputs, Task};
use std::collections::BTreeMap;

/// How often the buffers are drained.
const DRAIN_PERIOD_NS: u64 = 5_000_000;
/// A chunk reaches the disk at least this often: a killed logger loses about this much.
const FLUSH_PERIOD_NS: u64 = 1_000_000_000;
/// Samples taken from one topic per drain round: well under the tick join's ring,
/// so the three samples of a tick meet there however deep the buffers got.
const BATCH: usize = 32;
const _: () = assert!(BATCH < kestrel_common::join::TickJoin::SLOTS);

/// One logged sample, and the input port (the logger's channel) it came on.
#[derive(Debug, Clone, Copy)]
pub struct Logged {
    pub channel: u16,
    pub sample: AnySample,
}

/// One logged topic: its log channel and its sequence accounting.
struct Channel {
    name: &'static str,
    class: TopicClass,
    mcap: Option<u16>,
    /// `[log] decimate`: the file keeps the ticks that are multiples of this.
    keep_one_in: u64,
    seq: SeqTracker,
}

pub struct LoggerTask {
    rec: Option<Recorder>,
    log: LogConfig,
    channels: Vec<Channel>,
    /// The run's last tick: a realtime attitude loop's watchdog can still answer
    /// after the plant's end, and the others' tails are not lost for it.
    last_tick: u64,
    next_drain_ns: u64,
    last_flush_ns: u64,
    samples_lost: u64,
}

impl LoggerTask {
    /// Opens the log file (`--log`), with the run's metadata; without one it still
    /// accounts every topic and joins the run's metrics.
    pub fn open(cfg: &Config, args: &ServiceArgs) -> Result<Self, Interrupt> {
        let svc = |e: kestrel_flightlog::LogError| Interrupt::Service(Box::new(e));
        let log = match &args.log {
            Some(path) => {
                let mut l = McapRecorder::create_with(path, cfg.log.zstd_level).map_err(svc)?;
                l.metadata("kestrel.run", run_metadata(cfg, args)).map_err(svc)?;
                // Which part of the run this file holds: a logger restarted mid-flight
                // continues into segment 1, 2, … (`kestrel report` reads them together).
                let seg = BTreeMap::from([("index".to_string(), args.segment.to_string())]);
                l.metadata("kestrel.segment", seg).map_err(svc)?;
                Some((l, path.display().to_string()))
            }
            None => None,
        };
        Ok(Self::with_recorder(cfg, Recorder::new(cfg, log)))
    }

    /// A logger with no file: it accounts every topic and computes the run's metrics
    /// (the one `kestrel sim` composes).
    pub fn without_file(cfg: &Config) -> Self {
        Self::with_recorder(cfg, Recorder::new(cfg, None))
    }

    fn with_recorder(cfg: &Config, rec: Recorder) -> Self {
        Self {
            rec: Some(rec),
            log: cfg.log.clone(),
            channels: Vec::new(),
            last_tick: cfg.steps().saturating_sub(1),
            next_drain_ns: 0,
            last_flush_ns: 0,
            samples_lost: 0,
        }
    }

    /// Every state the metrics joined so far was finite.
    pub fn finite(&self) -> bool {
        self.rec.as_ref().is_some_and(Recorder::finite)
    }

    fn rec(&mut self) -> &mut Recorder {
        self.rec.as_mut().expect("the recorder lives until finish")
    }
}

/// Declares an input and a log channel for every logged topic of the table.
struct OpenChannels<'a, 'b> {
    task: &'a mut LoggerTask,
    inputs: &'a mut Inputs<'b, Logged>,
    error: Option<IpcError>,
}

impl TopicVisitor for OpenChannels<'_, '_> {
    fn visit<T: Sample>(&mut self, topic: Topic<T>) {
        if !topic.logged || self.error.is_some() {
            return;
        }
        let channel = self.task.channels.len() as u16;
        if let Err(e) = self.inputs.record(topic, move |s: T| Logged { channel, sample: s.into() }) {
            self.error = Some(e);
            return;
        }
        let mcap = self.task.rec().channel(topic);
        let keep_one_in = self.task.log.keep_one_in(topic.name);
        self.task.channels.push(Channel { name: topic.name, class: topic.class, mcap, keep_one_in, seq: SeqTracker::default() });
    }
}

/// The recorder's `record` at the sample's own type.
struct RecordOne<'a> {
    rec: &'a mut Recorder,
    class: TopicClass,
    mcap: Option<u16>,
    now_ns: u64,
}

impl SampleFn for RecordOne<'_> {
    fn call<T: Sample>(&mut self, s: &T) {
        self.rec.record(self.class, self.mcap, s, self.now_ns);
    }
}

impl Task for LoggerTask {
    type Input = Logged;
    type Result = LoggerResult;
    // A cycle is a recorded sample.
    const CYCLES: Cycles = Cycles::ByTask;
    const DRAIN_ON_STOP: bool = true;
    const BATCH: usize = BATCH;

    fn subscribe(&mut self, inputs: &mut Inputs<'_, Logged>) -> Result<(), IpcError> {
        let mut open = OpenChannels { task: self, inputs, error: None };
        topology::for_each_topic(&mut open);
        if let Some(e) = open.error {
            return Err(e);
        }
        // The file's header and channels reach the disk before the run starts.
        self.rec().flush();
        Ok(())
    }

    fn advertise(_outputs: &mut Outputs<'_>) -> Result<(), IpcError> {
        Ok(())
    }

    fn on_start(&mut self, _clock: kestrel_common::tick::TickClock, out: &mut Outbox<'_>) {
        let now = out.now_ns();
        self.next_drain_ns = now + DRAIN_PERIOD_NS;
        self.last_flush_ns = now;
    }

    fn on_input(&mut self, l: Logged, now_ns: u64, out: &mut Outbox<'_>) {
        let c = &mut self.channels[usize::from(l.channel)];
        let seq = l.sample.header().seq;
        c.seq.observe(seq);
        // A decimated tick is read, counted and joined, not written.
        let mcap = if seq % c.keep_one_in == 0 { c.mcap } else { None };
        let class = c.class;
        let rec = self.rec.as_mut().expect("the recorder lives until finish");
        l.sample.visit(&mut RecordOne { rec, class, mcap, now_ns });
        out.cycle(None);
    }

    fn poll_timeout(&self) -> Option<u64> {
        Some(self.next_drain_ns)
    }

    fn on_timeout(&mut self, now_ns: u64, _out: &mut Outbox<'_>) {
        if now_ns - self.last_flush_ns >= FLUSH_PERIOD_NS {
            self.rec().flush();
            self.last_flush_ns = now_ns;
        }
        self.next_drain_ns = now_ns + DRAIN_PERIOD_NS;
    }

    fn samples_lost(&self) -> u64 {
        self.samples_lost
    }

    /// The tail accounted (a data topic that stopped short of the newest tick any
    /// topic reached lost its tail), the file finished with it as metadata.
    fn finish(&mut self) -> LoggerResult {
        let rec = self.rec.take().expect("finish runs once");
        let mut topics = BTreeMap::new();
        let mut lost = 0;
        for c in self.channels.iter_mut() {
            let t = &mut c.seq;
            if c.class == TopicClass::Data {
                if let Some(m) = rec.max_data_seq() {
                    t.finish(m.min(self.last_tick));
                }
                lost += t.lost;
            }
            topics.insert(c.name.to_string(), TopicCounts { received: t.received, lost: t.lost, gaps: t.gaps, out_of_order: t.out_of_order });
        }
        self.samples_lost = lost;
        rec.finish(topics, lost)
    }
}

fn started_unix_ns() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos())
}

/// The `kestrel.run` metadata: enough for `kestrel report` to recompute the run from
/// the log alone (it embeds the scenario itself).
fn run_metadata(c: &Config, args: &ServiceArgs) -> BTreeMap<String, String> {
    [
        ("scenario", c.scenario.clone()),
        ("controller", c.controller.as_str().to_string()),
        ("mode", c.run.mode.as_str().to_string()),
        ("dt_ns", c.dt_ns().to_string()),
        ("steps", c.steps().to_string()),
        ("config", args.config.display().to_string()),
        ("config_toml", std::fs::read_to_string(&args.config).unwrap_or_default()),
        ("log_time", crate::recorder::log_time_basis(c.run.mode).to_string()),
        // The wall clock as the log opened, just before tick 0: what a KML track's
        // time stamps count from.
        ("started_unix_ns", started_unix_ns().to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::samples::{ActuatorCommand, AttitudeSetpoint, Header, PlantTruth};
    use kestrel_runtime::task::Collected;

    /// A logger without a file, with channels for the three joined topics.
    fn logger() -> LoggerTask {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        let cfg = Config::load(&p).unwrap();
        let args = ServiceArgs { config: p.clone(), instance: "t".into(), mode: None, duration: None, result: None, log: None, segment: 0, rig_port: None };
        let mut t = LoggerTask::open(&cfg, &args).unwrap();
        for (name, class) in [("plant/truth", TopicClass::Data), ("ctrl/attitude_setpoint", TopicClass::Data), ("ctrl/actuator", TopicClass::Data)] {
            t.channels.push(Channel { name, class, mcap: None, keep_one_in: 1, seq: SeqTracker::default() });
        }
        t
    }

    fn offer(t: &mut LoggerTask, out: &mut Collected, channel: u16, sample: AnySample) {
        out.with(|o| t.on_input(Logged { channel, sample }, 0, o));
    }

    #[test]
    fn every_sample_is_a_cycle_and_a_gap_is_a_loss_joined_ticks_are_counted() {
        let mut t = logger();
        let mut out = Collected::default();
        let h = |k| Header::at_tick(k, 2_000_000);
        for k in [0, 1, 3] {
            offer(&mut t, &mut out, 0, PlantTruth { header: h(k), ..Default::default() }.into());
            offer(&mut t, &mut out, 1, AttitudeSetpoint { header: h(k), ..Default::default() }.into());
            offer(&mut t, &mut out, 2, ActuatorCommand { header: h(k), ..Default::default() }.into());
        }
        // One cycle per recorded sample, timed by no one.
        assert_eq!(out.cycles.len(), 9);
        assert!(out.cycles.iter().all(Option::is_none));
        let r = t.finish();
        // Tick 2 is missing on each of the three data topics.
        assert_eq!(r.topics["plant/truth"].lost, 1);
        assert_eq!(r.samples_lost, 3);
        assert_eq!(t.samples_lost(), 3);
        assert_eq!(r.ticks_matched, 3);
        assert!(r.log.is_none(), "no --log, no file");
    }
}
