//! The logger service's loop: subscribes with deep buffers to every topic the
//! topology table marks as logged, drains them round-robin every few ms (batching,
//! as recorders do, so no real-time publisher is ever woken for it), accounts each
//! topic's sequence and hands every sample to the [`Recorder`].
//! Lockstep: the publishers' backpressure makes it lossless. Realtime: buffers
//! overflow rather than block, and every lost sample shows as a sequence gap — in
//! the run result and in the log's metadata.

use crate::recorder::Recorder;
use crate::SeqTracker;
use kestrel_common::results::TopicCounts;
use kestrel_common::topology::{self, Sample, Topic, TopicClass, TopicVisitor};
use kestrel_flightlog::McapRecorder;
use kestrel_runtime::ipc::{Bus, Depth, IpcError, Sub};
use kestrel_runtime::rt::mono_now_ns;
use kestrel_runtime::service::{Interrupt, ServiceRuntime};
use std::collections::BTreeMap;
use std::time::Duration;

const DRAIN_PERIOD: Duration = Duration::from_millis(5);
/// A chunk reaches the disk at least this often: a killed logger loses about this much.
const FLUSH_PERIOD_NS: u64 = 1_000_000_000;
/// Samples taken from one topic per drain round: well under the tick join's ring,
/// so the three samples of a tick meet there however deep the buffers got.
const BATCH: usize = 32;
const _: () = assert!(BATCH < kestrel_common::join::TickJoin::SLOTS);

/// One logged topic: its subscriber, its log channel, its sequence accounting.
struct Channel<T: Sample> {
    topic: Topic<T>,
    sub: Sub<T>,
    mcap: Option<u16>,
    /// `[log] decimate`: the file keeps the ticks that are multiples of this.
    keep_one_in: u64,
    seq: SeqTracker,
}

/// A [`Channel`] of any sample type.
trait Drain {
    /// Up to `max` samples into the recorder; how many.
    fn drain(&mut self, rec: &mut Recorder, max: usize) -> Result<u64, IpcError>;
    fn name(&self) -> &'static str;
    fn class(&self) -> TopicClass;
    fn seq(&mut self) -> &mut SeqTracker;
}

impl<T: Sample> Drain for Channel<T> {
    fn drain(&mut self, rec: &mut Recorder, max: usize) -> Result<u64, IpcError> {
        let mut n = 0;
        while n < max as u64 {
            let Some(s) = self.sub.try_recv()? else { break };
            let seq = s.header().seq;
            self.seq.observe(seq);
            // A decimated tick is read, counted and joined, not written.
            let mcap = if seq % self.keep_one_in == 0 { self.mcap } else { None };
            rec.record(&self.topic, mcap, &s, mono_now_ns());
            n += 1;
        }
        Ok(n)
    }
    fn name(&self) -> &'static str {
        self.topic.name
    }
    fn class(&self) -> TopicClass {
        self.topic.class
    }
    fn seq(&mut self) -> &mut SeqTracker {
        &mut self.seq
    }
}

/// Opens a channel for every logged topic of the table.
struct OpenChannels<'a> {
    bus: &'a Bus,
    log: &'a kestrel_common::config::LogConfig,
    rec: &'a mut Recorder,
    channels: Vec<Box<dyn Drain>>,
    error: Option<IpcError>,
}

impl TopicVisitor for OpenChannels<'_> {
    fn visit<T: Sample>(&mut self, topic: Topic<T>) {
        if !topic.logged || self.error.is_some() {
            return;
        }
        match self.bus.subscriber(topic, Depth::Recorder) {
            Ok(sub) => {
                let mcap = self.rec.channel(topic);
                let keep_one_in = self.log.keep_one_in(topic.name);
                self.channels.push(Box::new(Channel { topic, sub, mcap, keep_one_in, seq: SeqTracker::default() }));
            }
            Err(e) => self.error = Some(e),
        }
    }
}

pub fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let log = match rt.args.log.clone() {
        Some(path) => {
            let mut l = McapRecorder::create_with(&path, rt.cfg.log.zstd_level).map_err(|e| Interrupt::Service(Box::new(e)))?;
            l.metadata("kestrel.run", run_metadata(rt)).map_err(|e| Interrupt::Service(Box::new(e)))?;
            // Which part of the run this file holds: a logger restarted mid-flight
            // continues into segment 1, 2, … (`kestrel report` reads them together).
            let seg = BTreeMap::from([("index".to_string(), rt.args.segment.to_string())]);
            l.metadata("kestrel.segment", seg).map_err(|e| Interrupt::Service(Box::new(e)))?;
            Some((l, path.display().to_string()))
        }
        None => None,
    };
    let mut rec = Recorder::new(&rt.cfg, log);
    let log_cfg = rt.cfg.log.clone();
    let mut open = OpenChannels { bus: &rt.bus, log: &log_cfg, rec: &mut rec, channels: Vec::new(), error: None };
    topology::for_each_topic(&mut open);
    let OpenChannels { mut channels, error, .. } = open;
    if let Some(e) = error {
        return Err(e.into());
    }
    rec.flush();
    rt.wait_start()?;

    // Round-robin, a bounded batch per topic per round, until every buffer is empty.
    let drain = |channels: &mut Vec<Box<dyn Drain>>, rec: &mut Recorder| -> Result<u64, Interrupt> {
        let mut total = 0;
        loop {
            let mut n = 0;
            for c in channels.iter_mut() {
                n += c.drain(rec, BATCH)?;
            }
            total += n;
            if n == 0 {
                return Ok(total);
            }
        }
    };

    let mut last_flush = mono_now_ns();
    let outcome = loop {
        let r = rt.inbox.wait(DRAIN_PERIOD).map_err(Interrupt::from).and_then(|_| drain(&mut channels, &mut rec));
        match r {
            // The logger's cycle is a recorded sample.
            Ok(n) => rt.cycles += n,
            Err(e) => break Err(e),
        }
        let now = mono_now_ns();
        if now - last_flush >= FLUSH_PERIOD_NS {
            rec.flush();
            last_flush = now;
        }
        rt.tick_status(now);
        if let Err(e) = rt.check_stop() {
            break Err(e);
        }
    };
    rt.steady_allocs.freeze(rt.cycles);
    // Stopped: take what is still buffered, then account for the tail.
    while matches!(drain(&mut channels, &mut rec), Ok(n) if n > 0) {}
    let mut topics = BTreeMap::new();
    let mut lost = 0;
    // The run's last tick: a realtime attitude loop's watchdog can still answer
    // after the plant's end, and the others' tails are not lost for it.
    let last_tick = rt.cfg.steps().saturating_sub(1);
    for c in channels.iter_mut() {
        let data = c.class() == TopicClass::Data;
        let name = c.name();
        let t = c.seq();
        // A data topic that stopped short of the newest tick any topic reached lost
        // its tail.
        if data {
            if let Some(m) = rec.max_data_seq() {
                t.finish(m.min(last_tick));
            }
            lost += t.lost;
        }
        topics.insert(
            name.to_string(),
            TopicCounts { received: t.received, lost: t.lost, gaps: t.gaps, out_of_order: t.out_of_order },
        );
    }
    rt.samples_lost = lost;
    rt.set_logger_result(rec.finish(topics, lost));
    match outcome {
        Err(Interrupt::Stop) => Ok(()),
        other => other,
    }
}

/// The `kestrel.run` metadata: enough for `kestrel report` to recompute the run from
/// the log alone (it embeds the scenario itself).
fn run_metadata(rt: &ServiceRuntime) -> BTreeMap<String, String> {
    let c = &rt.cfg;
    [
        ("scenario", c.scenario.clone()),
        ("controller", c.controller.as_str().to_string()),
        ("mode", c.run.mode.as_str().to_string()),
        ("dt_ns", c.dt_ns().to_string()),
        ("steps", c.steps().to_string()),
        ("config", rt.args.config.display().to_string()),
        ("config_toml", std::fs::read_to_string(&rt.args.config).unwrap_or_default()),
        ("log_time", crate::recorder::log_time_basis(c.run.mode).to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}
