//! `[[fault]]`: faults injected into a run on purpose, by the service that publishes
//! the topic, at the ticks the scenario names — so a lockstep fault run is as
//! reproducible as any other (the same `state_hash` twice).

use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// What the publisher does to its samples while the fault is active.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Every float of the sample becomes NaN.
    Nan,
    /// Every float becomes +∞.
    Inf,
    /// Every float becomes 1e6: finite, and outside every physical range.
    Range,
    /// The previous sample is sent again instead (its tick does not move forward).
    Stale,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// When the fault starts, s of simulated time (required).
    pub at_s: f64,
    /// How long it lasts, s (required).
    pub duration_s: f64,
    /// What the publisher does (required): "nan", "inf", "range" or "stale".
    pub kind: FaultKind,
    /// The data topic it hits (required): rig/state, nav/position, imu/sample,
    /// ctrl/attitude_setpoint or ctrl/actuator.
    pub topic: String,
}

/// The topics a fault may hit: the control chain's inputs.
pub const FAULT_TOPICS: [&str; 5] = ["rig/state", "nav/position", "imu/sample", "ctrl/attitude_setpoint", "ctrl/actuator"];

impl FaultConfig {
    pub(super) fn validate(&self, v: &mut Validator, i: usize, duration_s: f64) {
        let f = |n: &str| format!("fault[{i}].{n}");
        v.check(&f("at_s"), self.at_s >= 0.0 && self.at_s < duration_s, &format!("must lie in [0, run.duration_s = {duration_s})"));
        v.pos(&f("duration_s"), self.duration_s);
        v.check(&f("topic"), FAULT_TOPICS.contains(&self.topic.as_str()), &format!("must be one of {}", FAULT_TOPICS.join(", ")));
    }

    /// Whether the fault is active at tick `seq` (t = seq·dt).
    pub fn active_at(&self, seq: u64, dt_s: f64) -> bool {
        let t = seq as f64 * dt_s;
        t >= self.at_s && t < self.at_s + self.duration_s
    }
}
