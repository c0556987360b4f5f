//! What the logger does with each sample, without the bus: record it to the MCAP
//! file, and join truth, setpoint and actuator by tick into the run metrics.

use kestrel_common::config::{Config, Mode};
use kestrel_common::join::TickJoin;
use kestrel_common::metrics::Metrics;
use kestrel_common::results::{LogFileResult, LoggerResult, TopicCounts};
use kestrel_common::topology::{Sample, Topic, TopicClass};
use kestrel_flightlog::McapRecorder;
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
}

impl Recorder {
    pub fn new(cfg: &Config, log: Option<(McapRecorder, String)>) -> Self {
        let (log, log_path) = match log {
            Some((l, p)) => (Some(l), Some(p)),
            None => (None, None),
        };
        Self {
            log,
            log_path,
            log_error: None,
            simulated_time: log_time_basis(cfg.run.mode) == "simulated",
            messages: 0,
            metrics: Metrics::new(cfg),
            join: TickJoin::new(),
            s_hat_final: [0.0; 3],
            max_data_seq: None,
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
    pub fn record<T: Sample>(&mut self, topic: &Topic<T>, channel: Option<u16>, s: &T, receive_ns: u64) {
        let h = s.header();
        if topic.class == TopicClass::Data {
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
        if let Some(j) = self.join.offer(s) {
            self.metrics.update(&j.truth, &j.setpoint, &j.actuator);
            self.s_hat_final = j.setpoint.s_hat;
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
            case3: self.metrics.case3(),
            log: self.log_path.map(|path| LogFileResult { path, messages, error: self.log_error }),
        }
    }
}
