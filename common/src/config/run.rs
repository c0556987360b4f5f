//! `[run]`: the tick, the length of the run and its error window, the timing mode.

use super::validate::Validator;
use serde::{Deserialize, Serialize};
use std::fmt;

/// How `kestrel up` paces the five processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The plant waits for each tick's actuator command; nothing sleeps, and the run
    /// is bit-for-bit reproducible.
    Lockstep,
    /// The plant ticks on absolute CLOCK_MONOTONIC deadlines; a late command is a
    /// deadline miss and the previous one is held.
    Realtime,
}

impl Mode {
    /// The TOML spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }

    /// The mode of a TOML spelling, if it is one.
    pub fn from_name(s: &str) -> Option<Mode> {
        [Mode::Lockstep, Mode::Realtime].into_iter().find(|m| m.as_str() == s)
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The run: its tick, its length, where errors count, its timing.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Control period, s (default 0.002: the paper's 500 Hz); a whole number of ns.
    #[serde(default = "d_dt")]
    pub dt_s: f64,
    /// Simulated length of the run, s (required).
    pub duration_s: f64,
    /// Errors and bounds are measured on t ≥ this, s, after the transient (required).
    pub window_start_s: f64,
    /// Timing mode of `kestrel up` (default lockstep; `--mode` overrides it).
    #[serde(default = "d_mode")]
    pub mode: Mode,
}

/// The longest run a config may ask for, s.
pub const MAX_DURATION_S: f64 = 7.0 * 24.0 * 3600.0;
/// The most ticks a run may have (2^40: exact in f64, ns stamps far from u64 overflow).
pub const MAX_STEPS: u64 = 1 << 40;

fn d_dt() -> f64 { 0.002 }
fn d_mode() -> Mode { Mode::Lockstep }

impl RunConfig {
    pub(super) fn validate(&self, v: &mut Validator) {
        v.pos("run.dt_s", self.dt_s);
        // 10 µs .. 1 s: below, no machine keeps the deadline; above, it is no control loop.
        v.check("run.dt_s", (1e-5..=1.0).contains(&self.dt_s), &format!("must be in [1e-5, 1] s (got {})", self.dt_s));
        let dt_ns = self.dt_s * 1e9;
        v.check("run.dt_s", (dt_ns - dt_ns.round()).abs() < 1e-6, "must be a whole number of nanoseconds");
        v.pos("run.duration_s", self.duration_s);
        // A week of flight at most, and a tick count that u64 ns stamps and f64 times
        // both hold exactly.
        v.check("run.duration_s", self.duration_s <= MAX_DURATION_S, &format!("must be ≤ {MAX_DURATION_S} s (a week; got {})", self.duration_s));
        v.check("run.duration_s", self.duration_s / self.dt_s <= MAX_STEPS as f64,
            &format!("gives more than {MAX_STEPS} ticks at dt_s = {}", self.dt_s));
        v.check("run.window_start_s", self.window_start_s >= 0.0 && self.window_start_s < self.duration_s,
            &format!("must lie in [0, run.duration_s = {})", self.duration_s));
    }
}
