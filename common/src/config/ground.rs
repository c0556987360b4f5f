//! `[ground]`: the ground link (`kestrel bridge`, `kestrel up --foxglove`), which
//! serves the flight live over the Foxglove WebSocket protocol. It runs outside the
//! real-time set and never slows the flight; these settings only shape what a
//! client receives.

use super::validate::Validator;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The 3D view's topics, which `rate_hz` may also name.
pub const VIEW_TOPICS: [&str; 2] = ["/tf", "/scene"];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// The most samples a second sent per topic, e.g. `{ "plant/truth" = 50 }` for
    /// a remote client (0: every sample). Keys: the topology's topics, `/tf`, `/scene`.
    #[serde(default)]
    pub rate_hz: BTreeMap<String, f64>,
    /// The rate of every topology topic `rate_hz` does not name (0: every sample);
    /// `/tf` and `/scene` keep the view's own rates (50 Hz, 1 Hz) unless named.
    #[serde(default)]
    pub default_rate_hz: f64,
    /// Messages queued per client; past it, the oldest are dropped (a slow client
    /// is decimated, never waited for).
    #[serde(default = "d_backlog")]
    pub client_backlog: usize,
}

fn d_backlog() -> usize {
    1024
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self { rate_hz: BTreeMap::new(), default_rate_hz: 0.0, client_backlog: d_backlog() }
    }
}

impl GroundConfig {
    /// The rate limit of a topic, Hz (0: none).
    pub fn rate_of(&self, topic: &str) -> f64 {
        self.rate_hz.get(topic).copied().unwrap_or(self.default_rate_hz)
    }

    pub(super) fn validate(&self, v: &mut Validator) {
        // What the link serves: the logged topics and the view's.
        let mut served: Vec<&str> = crate::topology::topic_infos().iter().filter(|t| t.logged).map(|t| t.name).collect();
        served.extend(VIEW_TOPICS);
        for (name, hz) in &self.rate_hz {
            let field = format!("ground.rate_hz.{name}");
            if !served.contains(&name.as_str()) {
                v.fail(&field, &format!("unknown topic `{name}`: the link serves {}", served.join(", ")));
            }
            v.nonneg(&field, *hz);
        }
        v.nonneg("ground.default_rate_hz", self.default_rate_hz);
        v.check("ground.client_backlog", (16..=1 << 20).contains(&self.client_backlog), "must be 16..=1048576 messages");
    }
}
