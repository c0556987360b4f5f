//! What the logger does with each sample, without the bus: record it to the MCAP
//! file, and join truth, setpoint and actuator by tick into the run metrics.

use kestrel_common::config::{Config, Mode};
use kestrel_common::join::TickJoin;
use kestrel_common::metrics::Metrics;
use kestrel_common::results::{LogFileResult, LoggerResult, TopicCounts};
use kestrel_common::topology::{Sample, Topic, TopicClass};
use kestrel_common::samples::PlantTruth;
use kestrel_flightlog::McapRecorder;
use kestrel_scene::{SceneView, ViewMessage, ViewRates};
use std::collections::BTreeMap;

/// What a log's log time is: the tick's simulated time in lockstep (a lockstep run is
/// as fast as the chain; replayed by receive time a 140 s flight would last two
/// seconds), the receive time in realtime. Publish time is always the publisher's
/// CLOCK_MONOTONIC.
pub fn log_time_basis(mode: Mode) -> &'static str {
    match mode {
        Mode::Lockstep => "simulated",
        Mode::Realtime => "receive",
    }
}

pub struct Recorder {
    log: Option<McapRecorder>,
    log_path: Option<String>,
    /// Why logging stopped (the run goes on without it).
    log_error: Option<String>,
    /// Log time is simulated time (see [`log_time_basis`]).
    simulated_time: bool,
    /// Messages written to the log (kept here: the writer is dropped on an error).
    messages: u64,
    metrics: Metrics,
    join: TickJoin,
    s_hat_final: [f64; 3],
    max_data_seq: Option<u64>,
    /// The 3D view (`/tf`, `/scene`) drawn from plant/truth, with its two channels.
    scene: Option<SceneChannels>,
}

struct SceneChannels {
    view: SceneView,
    tf: u16,
    scene: u16,
    seq: [u32; 2],
}

impl SceneChannels {
    fn open(cfg: &Config, log: &mut McapRecorder) -> Result<Self, kestrel_flightlog::LogError> {
        let (t, s) = (kestrel_scene::tf_schema(), kestrel_scene::scene_schema());
        let tf = log.raw_channel(kestrel_scene::TF_TOPIC, (&t.name, &t.encoding, t.data), "protobuf")?;
        let scene = log.raw_channel(kestrel_scene::SCENE_TOPIC, (&s.name, &s.encoding, s.data), "protobuf")?;
        Ok(Self { view: SceneView::new(cfg, ViewRates::default()), tf, scene, seq: [0; 2] })
    }
}

impl Recorder {
    pub fn new(cfg: &Config, log: Option<(McapRecorder, String)>) -> Self {
        let (mut log, log_path) = match log {
            Some((l, p)) => (Some(l), Some(p)),
            None => (None, None),
        };
        let mut log_error = None;
        let scene = match log.as_mut().map(|l| SceneChannels::open(cfg, l)) {
            Some(Ok(s)) => Some(s),
            Some(Err(e)) => {
                log_error = Some(e.to_string());
                log = None;
                None
            }
            None => None,
        };
        Self {
            log,
            log_path,
            log_error,
            simulated_time: log_time_basis(cfg.run.mode) == "simulated",
            messages: 0,
            metrics: Metrics::new(cfg),
            join: TickJoin::new(),
            s_hat_final: [0.0; 3],
            max_data_seq: None,
            scene,
        }
    }

    /// Declare `topic` in the log; its channel id (None without a log).
    pub fn channel<T: Sample>(&mut self, topic: Topic<T>) -> Option<u16> {
        let l = self.log.as_mut()?;
        match l.channel::<T>(topic.name) {
            Ok(id) => Some(id),
            Err(e) => {
                self.stop_logging(e.to_string());
                None
            }
        }
    }

    /// One received sample, logged with the log time of [`log_time_basis`].
    pub fn record<T: Sample>(&mut self, class: TopicClass, channel: Option<u16>, s: &T, receive_ns: u64) {
        let h = s.header();
        if class == TopicClass::Data {
            self.max_data_seq = Some(self.max_data_seq.map_or(h.seq, |m| m.max(h.seq)));
        }
        if let (Some(l), Some(ch)) = (&mut self.log, channel) {
            let log_time = if self.simulated_time { h.stamp_ns } else { receive_ns };
            match l.record(ch, s, log_time) {
                Ok(()) => self.messages += 1,
                // A full disk must not stop the run: stop logging, say why at the end.
                Err(e) => self.stop_logging(e.to_string()),
            }
        }
        if let Some(truth) = (s as &dyn std::any::Any).downcast_ref::<PlantTruth>() {
            self.record_view(truth, receive_ns);
        }
        if let Some(j) = self.join.offer(s) {
            self.metrics.update(&j.truth, &j.setpoint, &j.actuator);
            self.s_hat_final = j.setpoint.s_hat;
        }
    }

    /// The 3D view's messages that are due at this truth sample.
    fn record_view(&mut self, truth: &PlantTruth, receive_ns: u64) {
        let (Some(sc), Some(log)) = (&mut self.scene, &mut self.log) else { return };
        let simulated = self.simulated_time;
        let (mut written, mut failed) = (0, None);
        let (tf, scene, seq) = (sc.tf, sc.scene, &mut sc.seq);
        sc.view.offer(truth, |m, stamp_ns| {
            let (ch, i, bytes) = match m {
                ViewMessage::Tf(b) => (tf, 0, b),
                ViewMessage::Scene(b) => (scene, 1, b),
            };
            match log.record_raw(ch, bytes, seq[i], if simulated { stamp_ns } else { receive_ns }) {
                Ok(()) => {
                    seq[i] = seq[i].wrapping_add(1);
                    written += 1;
                }
                Err(e) => failed = Some(e.to_string()),
            }
        });
        self.messages += written;
        if let Some(e) = failed {
            self.stop_logging(e);
        }
    }

    fn stop_logging(&mut self, why: String) {
        self.log_error.get_or_insert(why);
        self.log = None;
    }

    /// Hand the current chunk to the OS (what is flushed survives a SIGKILL).
    pub fn flush(&mut self) {
        if let Some(l) = &mut self.log {
            if let Err(e) = l.flush() {
                self.stop_logging(e.to_string());
            }
        }
    }

    /// The newest tick any data topic reached.
    /// Every joined tick's state was finite.
    pub fn finite(&self) -> bool {
        self.metrics.finite()
    }

    pub fn max_data_seq(&self) -> Option<u64> {
        self.max_data_seq
    }

    /// Finish the file (with the sequence accounting as metadata) and the result.
    pub fn finish(mut self, topics: BTreeMap<String, TopicCounts>, samples_lost: u64) -> LoggerResult {
        let messages = self.messages;
        if let Some(mut l) = self.log.take() {
            let mut meta: BTreeMap<String, String> = topics
                .iter()
                .map(|(k, t)| {
                    (k.clone(), format!("received={} lost={} gaps={} out_of_order={}", t.received, t.lost, t.gaps, t.out_of_order))
                })
                .collect();
            meta.insert("samples_lost".into(), samples_lost.to_string());
            if let Err(e) = l.metadata("kestrel.sequence", meta).and_then(|_| l.finish()) {
                self.log_error.get_or_insert(e.to_string());
            }
        }
        LoggerResult {
            topics,
            samples_lost,
            ticks_matched: self.join.matched(),
            last_seq: self.max_data_seq,
            s_hat_final: self.s_hat_final,
            finite: self.metrics.finite(),
            errors: self.metrics.errors(),
            effort: self.metrics.effort(),
            case3: self.metrics.case3(),
            log: self.log_path.map(|path| LogFileResult { path, messages, error: self.log_error }),
        }
    }
}
