//! `[log]`: what `kestrel up --log` writes, for long flights: the zstd level of the
//! MCAP chunks and a per-topic decimation. Defaults write every sample at zstd's
//! default level.

use super::validate::Validator;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// zstd level of the chunks, 1 (fastest) to 19 (smallest); 0: zstd's default (3).
    #[serde(default)]
    pub zstd_level: u32,
    /// Per topic, keep one sample in n (the ticks that are multiples of n), e.g.
    /// `{ "diag/timing/rig" = 10 }`. The logger still reads, counts and joins every
    /// sample; only the file is thinned.
    #[serde(default)]
    pub decimate: BTreeMap<String, u64>,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self { zstd_level: 0, decimate: BTreeMap::new() }
    }
}

impl LogConfig {
    /// 1 keeps every sample.
    pub fn keep_one_in(&self, topic: &str) -> u64 {
        self.decimate.get(topic).copied().unwrap_or(1).max(1)
    }

    pub(super) fn validate(&self, v: &mut Validator) {
        v.check("log.zstd_level", self.zstd_level <= 19, &format!("must be 0..=19 (got {})", self.zstd_level));
        let logged: Vec<&str> = crate::topology::topic_infos().iter().filter(|t| t.logged).map(|t| t.name).collect();
        for (name, n) in &self.decimate {
            let field = format!("log.decimate.{name}");
            if !logged.contains(&name.as_str()) {
                v.fail(&field, &format!("`{name}` is not a logged topic; they are: {}", logged.join(", ")));
            }
            v.check(&field, *n >= 1, "must be ≥ 1 (1 keeps every sample)");
        }
    }
}
