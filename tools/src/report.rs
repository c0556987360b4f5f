//! `kestrel report LOG.mcap`: the run metrics (the `--json` run object of
//! docs/design.md) from a log alone. The log is self-describing — the logger stores
//! the scenario's TOML in its `kestrel.run` metadata — and plant/truth holds the
//! whole plant state, so the state_hash is recomputed bit for bit.

use crate::summary::RunSummary;
use kestrel_common::hash::StateHasher;
use kestrel_common::metrics::Metrics;
use kestrel_common::plant_state;
use kestrel_flightlog::LogContents;

/// The run summary a log gives.
pub fn summarize(c: &LogContents) -> RunSummary {
    let mut h = StateHasher::new();
    for (seq, t) in &c.truth {
        h.update_tick(*seq, &plant_state::from_truth(t));
    }
    let mut m = Metrics::new(&c.cfg);
    let mut s_hat = [0.0; 3];
    for j in &c.ticks {
        m.update(&j.truth, &j.setpoint, &j.actuator);
        s_hat = j.setpoint.s_hat;
    }
    let mode = match c.mode.as_str() {
        "realtime" => "realtime",
        _ => "lockstep",
    };
    let mut r = RunSummary::from_parts(&c.cfg, mode, c.truth.len() as u64, m.errors(), m.case3(), m.finite(), h.hex(), 0.0, s_hat);
    r.effort = Some(m.effort());
    r.log_faults = Some(c.flagged.clone());
    r
}

/// Which part of the flight a log covers, and how much of it the metrics saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogWindow {
    /// First and last tick of plant/truth in the log.
    pub ticks: Option<(u64, u64)>,
    /// Joined ticks at t ≥ window_start_s: what the error metrics are over.
    pub metric_ticks: u64,
}

pub fn window(c: &LogContents) -> LogWindow {
    let first = c.truth.keys().next().copied();
    let last = c.truth.keys().next_back().copied();
    let w = c.cfg.run.window_start_s;
    LogWindow {
        ticks: first.zip(last),
        metric_ticks: c.ticks.iter().filter(|j| j.truth.header.t_s() >= w).count() as u64,
    }
}
