//! `[bounds]` and `[case3]`: what a run must keep to pass (`kestrel` exits 1 when a
//! bound breaks), and the Case 3 metrics (rise time, overshoot, hover band, recovery).

use super::reference::{ReferenceConfig, ReferenceKind};
use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// Each bound is checked only when present; errors are measured on
/// t ≥ run.window_start_s.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Largest |ξ − ξ_d| per axis x, y, z, m (default: not checked).
    pub pos_err_max_m: Option<[f64; 3]>,
    /// Largest |η − η_d| per axis φ, θ, ψ, deg (default: not checked).
    pub att_err_max_deg: Option<[f64; 3]>,
    /// Case 3: largest horizontal 10 %→90 % rise time, s (needs `[case3]`; default: not checked).
    pub rise_time_max_s: Option<f64>,
    /// Case 3: largest overshoot, % of the start distance (needs `[case3]`; default: not checked).
    pub overshoot_max_pct: Option<f64>,
    /// Case 3: largest distance from the goal while hovering before the first bump, m
    /// (needs `[case3]`; default: not checked).
    pub hover_band_max_m: Option<f64>,
    /// Case 3: longest time after the last bump until back within case3.band_m, s
    /// (needs `[case3]`; default: not checked).
    pub recovery_max_s: Option<f64>,
}

/// Present for a regulation-with-bumps scenario (`reference.kind = "hold"`): the run
/// computes the Case 3 metrics toward the hold point.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case3Config {
    /// The hover band around the goal, m (default 0.05: the paper's ±5 cm).
    #[serde(default = "d_band")]
    pub band_m: f64,
}

fn d_band() -> f64 { 0.05 }

impl Bounds {
    pub(super) fn validate(&self, v: &mut Validator, has_case3: bool) {
        if let Some(x) = &self.pos_err_max_m {
            v.pos_arr("bounds.pos_err_max_m", x);
        }
        if let Some(x) = &self.att_err_max_deg {
            v.pos_arr("bounds.att_err_max_deg", x);
        }
        for (name, x) in [("bounds.rise_time_max_s", self.rise_time_max_s), ("bounds.overshoot_max_pct", self.overshoot_max_pct),
            ("bounds.hover_band_max_m", self.hover_band_max_m), ("bounds.recovery_max_s", self.recovery_max_s)] {
            if let Some(x) = x {
                v.nonneg(name, x);
                v.check(name, has_case3, "case-3 bounds need a [case3] table");
            }
        }
    }
}

impl Case3Config {
    pub(super) fn validate(&self, v: &mut Validator, reference: &ReferenceConfig) {
        v.pos("case3.band_m", self.band_m);
        v.check("case3", reference.path.kind() == ReferenceKind::Hold, "case-3 metrics need reference.kind = \"hold\"");
    }
}
