//! `[[fault]]`: faults injected into a run on purpose. The data faults (`nan`,
//! `inf`, `range`, `stale`, `drop`) are carried out by the service that publishes the
//! topic, at the ticks the scenario names — so a lockstep fault run is as
//! reproducible as any other (the same `state_hash` twice). The process faults
//! (`kill`, `pause`) are carried out by the launcher on the wall clock, on a service.
//! `drop`, `kill` and `pause` are realtime only: in lockstep a missing sample is
//! indistinguishable from a slow one, and the chain would only wait for it.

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
    /// Nothing is sent (realtime only).
    Drop,
    /// The launcher SIGKILLs the service (realtime only).
    Kill,
    /// The launcher SIGSTOPs the service, and SIGCONTs it `duration_s` later
    /// (realtime only).
    Pause,
}

impl FaultKind {
    /// Carried out by the launcher on a process, not by a publisher on a topic.
    pub fn on_process(self) -> bool {
        matches!(self, FaultKind::Kill | FaultKind::Pause)
    }

    /// Only meaningful on the wall clock.
    pub fn realtime_only(self) -> bool {
        matches!(self, FaultKind::Drop | FaultKind::Kill | FaultKind::Pause)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::Nan => "nan",
            FaultKind::Inf => "inf",
            FaultKind::Range => "range",
            FaultKind::Stale => "stale",
            FaultKind::Drop => "drop",
            FaultKind::Kill => "kill",
            FaultKind::Pause => "pause",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// When the fault starts, s of simulated time (required).
    pub at_s: f64,
    /// How long it lasts, s (required; for `kill`, unused but still given).
    pub duration_s: f64,
    /// What happens (required): "nan", "inf", "range", "stale", "drop" on a topic;
    /// "kill", "pause" on a service.
    pub kind: FaultKind,
    /// The data topic a data fault hits: rig/state, nav/position, imu/sample,
    /// ctrl/attitude_setpoint or ctrl/actuator.
    #[serde(default)]
    pub topic: Option<String>,
    /// The service a process fault hits: plant, rig, position, attitude or logger.
    #[serde(default)]
    pub service: Option<String>,
}

impl FaultConfig {
    pub(super) fn validate(&self, v: &mut Validator, i: usize, duration_s: f64) {
        let f = |n: &str| format!("fault[{i}].{n}");
        v.check(&f("at_s"), self.at_s >= 0.0 && self.at_s < duration_s, &format!("must lie in [0, run.duration_s = {duration_s})"));
        v.pos(&f("duration_s"), self.duration_s);
        let services: Vec<&str> = crate::samples::ServiceKind::ALL.iter().map(|k| k.name()).collect();
        if self.kind.on_process() {
            let ok = self.service.as_deref().is_some_and(|s| services.contains(&s));
            v.check(&f("service"), ok, &format!("a `{}` fault needs a service: one of {}", self.kind.as_str(), services.join(", ")));
            v.check(&f("topic"), self.topic.is_none(), &format!("a `{}` fault hits a service, not a topic", self.kind.as_str()));
        } else {
            // The topology table says which topics a fault may hit.
            let topics = crate::topology::fault_topic_names();
            let ok = self.topic.as_deref().is_some_and(|t| topics.contains(&t));
            v.check(&f("topic"), ok, &format!("must be one of {}", topics.join(", ")));
            v.check(&f("service"), self.service.is_none(), &format!("a `{}` fault hits a topic, not a service", self.kind.as_str()));
        }
    }

    /// Whether the fault is active at tick `seq` (t = seq·dt).
    pub fn active_at(&self, seq: u64, dt_s: f64) -> bool {
        let t = seq as f64 * dt_s;
        t >= self.at_s && t < self.at_s + self.duration_s
    }
}
