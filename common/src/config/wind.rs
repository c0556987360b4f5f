//! `[plant.wind]`: wind that pushes the translation through eq. (1)'s drag, beyond the
//! paper (its plant has none). A mean, Dryden turbulence (MIL-F-8785C) and 1-cosine
//! gusts, all seeded and deterministic. Absent (the default), the plant is the paper's.

use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// The wind the plant's drag acts against: −K (ξ̇ − w) in place of eq. (1)'s −K ξ̇.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindConfig {
    /// Mean wind in the world frame (x, y, z up), m/s (default [0, 0, 0]).
    #[serde(default)]
    pub mean_m_s: [f64; 3],
    /// Dryden turbulence on top of the mean (default: none).
    pub turbulence: Option<TurbulenceConfig>,
    /// 1-cosine gusts on top of both (default none).
    #[serde(default)]
    pub gust: Vec<GustConfig>,
}

/// MIL-F-8785C's low-altitude intensities, by the wind speed at 20 ft, W20.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TurbulenceLevel {
    /// W20 = 15 kn.
    Light,
    /// W20 = 30 kn.
    Moderate,
    /// W20 = 45 kn.
    Severe,
}

impl TurbulenceLevel {
    /// W20, m/s.
    pub fn w20_m_s(&self) -> f64 {
        const KNOT_M_S: f64 = 1852.0 / 3600.0;
        KNOT_M_S
            * match self {
                TurbulenceLevel::Light => 15.0,
                TurbulenceLevel::Moderate => 30.0,
                TurbulenceLevel::Severe => 45.0,
            }
    }
}

/// Dryden turbulence (MIL-F-8785C): three shaping filters driven by seeded white noise,
/// u along the mean wind's horizontal direction (x when calm), v across it, w vertical.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurbulenceConfig {
    /// The intensity by level, `light`, `moderate` or `severe`; give this or
    /// `sigma_m_s` (required: one of the two).
    pub intensity: Option<TurbulenceLevel>,
    /// The intensity by σ_u, σ_v, σ_w, m/s, each ≥ 0; instead of `intensity`.
    pub sigma_m_s: Option<[f64; 3]>,
    /// Scale lengths L_u, L_v, L_w, m, each > 0 (default: MIL-F-8785C's low-altitude
    /// ones at `altitude_m`).
    pub scale_length_m: Option<[f64; 3]>,
    /// The altitude the low-altitude formulas take, m, > 0; below the spec's 10 ft
    /// (3.048 m) they take 10 ft (default 1.0).
    #[serde(default = "d_altitude")]
    pub altitude_m: f64,
    /// The airspeed the frozen field is flown through at, m/s, > 0 (default: the mean
    /// wind's speed, at least 1 m/s).
    pub airspeed_m_s: Option<f64>,
    /// The noise seed (default 1).
    #[serde(default = "d_seed")]
    pub seed: u64,
}

fn d_altitude() -> f64 { 1.0 }
fn d_seed() -> u64 { 1 }

/// One 1-cosine gust: w(t) = peak/2 · (1 − cos(2π (t − start)/duration)) on
/// [start, start + duration], calm to peak and back, zero elsewhere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GustConfig {
    /// When it starts, s of the run, ≥ 0 (required).
    pub start_s: f64,
    /// From calm to peak and back, s, > 0 (required).
    pub duration_s: f64,
    /// The wind it adds at its peak, world frame, m/s (required).
    pub peak_m_s: [f64; 3],
}

/// MIL-F-8785C's 10 ft floor of the low-altitude model, m.
pub const LOW_ALTITUDE_FLOOR_M: f64 = 3.048;

impl TurbulenceConfig {
    /// The low-altitude model's h, ft (never below 10 ft).
    fn h_ft(&self) -> f64 {
        self.altitude_m.max(LOW_ALTITUDE_FLOOR_M) / 0.3048
    }

    /// σ_u, σ_v, σ_w, m/s: as given, or MIL-F-8785C's low-altitude ones,
    /// σ_w = 0.1 W20 and σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4.
    pub fn sigma(&self) -> [f64; 3] {
        if let Some(s) = self.sigma_m_s {
            return s;
        }
        let w20 = self.intensity.map_or(0.0, |l| l.w20_m_s());
        let sw = 0.1 * w20;
        let su = sw / (0.177 + 0.000823 * self.h_ft()).powf(0.4);
        [su, su, sw]
    }

    /// L_u, L_v, L_w, m: as given, or MIL-F-8785C's low-altitude ones,
    /// L_w = h and L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (h in ft).
    pub fn scale_length(&self) -> [f64; 3] {
        if let Some(l) = self.scale_length_m {
            return l;
        }
        let h = self.h_ft();
        let lu = h / (0.177 + 0.000823 * h).powf(1.2);
        [lu * 0.3048, lu * 0.3048, h * 0.3048]
    }
}

impl WindConfig {
    /// The airspeed the turbulence is swept at, m/s.
    pub fn airspeed_m_s(&self) -> f64 {
        let t = self.turbulence.as_ref().and_then(|t| t.airspeed_m_s);
        t.unwrap_or_else(|| self.mean_m_s.iter().map(|w| w * w).sum::<f64>().sqrt().max(1.0))
    }

    pub(super) fn validate(&self, v: &mut Validator) {
        v.finite_arr("plant.wind.mean_m_s", &self.mean_m_s);
        if let Some(t) = &self.turbulence {
            let at = "plant.wind.turbulence";
            v.check(&format!("{at}.intensity"), t.intensity.is_some() != t.sigma_m_s.is_some(),
                "give one of intensity (light, moderate, severe) and sigma_m_s");
            if let Some(s) = t.sigma_m_s {
                v.check(&format!("{at}.sigma_m_s"), s.iter().all(|x| x.is_finite() && *x >= 0.0), "each must be ≥ 0");
            }
            if let Some(l) = t.scale_length_m {
                v.pos_arr(&format!("{at}.scale_length_m"), &l);
            }
            v.pos(&format!("{at}.altitude_m"), t.altitude_m);
            if let Some(a) = t.airspeed_m_s {
                v.pos(&format!("{at}.airspeed_m_s"), a);
            }
        }
        for (i, g) in self.gust.iter().enumerate() {
            let at = format!("plant.wind.gust[{i}]");
            v.check(&format!("{at}.start_s"), g.start_s >= 0.0 && g.start_s.is_finite(), "must be ≥ 0");
            v.pos(&format!("{at}.duration_s"), g.duration_s);
            v.finite_arr(&format!("{at}.peak_m_s"), &g.peak_m_s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn turb(level: TurbulenceLevel) -> TurbulenceConfig {
        TurbulenceConfig { intensity: Some(level), sigma_m_s: None, scale_length_m: None, altitude_m: 1.0, airspeed_m_s: None, seed: 1 }
    }

    #[test]
    fn the_low_altitude_model_is_mil_f_8785cs_at_its_10_ft_floor() {
        // At h = 10 ft: 0.177 + 0.00823 = 0.18523; σ_w = 0.1 W20, σ_u = σ_w / 0.18523^0.4,
        // L_w = 10 ft, L_u = 10 ft / 0.18523^1.2.
        let t = turb(TurbulenceLevel::Light);
        let [su, sv, sw] = t.sigma();
        let sw_want = 0.1 * 15.0 * 1852.0 / 3600.0;
        assert!((sw - sw_want).abs() < 1e-12, "{sw}");
        assert!((su - sw_want / 0.18523f64.powf(0.4)).abs() < 1e-12 && su == sv, "{su}");
        assert!((su / sw - 1.963).abs() < 1e-3, "σ_u/σ_w {}", su / sw);
        let [lu, lv, lw] = t.scale_length();
        assert!((lw - 3.048).abs() < 1e-12 && lu == lv, "{lw}");
        assert!((lu - 3.048 / 0.18523f64.powf(1.2)).abs() < 1e-9, "{lu}");
        // Moderate and severe scale σ with W20, not L.
        let m = turb(TurbulenceLevel::Moderate);
        assert!((m.sigma()[2] - 2.0 * sw).abs() < 1e-12 && m.scale_length() == t.scale_length());
        assert!((turb(TurbulenceLevel::Severe).sigma()[0] - 3.0 * su).abs() < 1e-12);
        // Higher up, the lengths grow.
        let high = TurbulenceConfig { altitude_m: 30.0, ..t.clone() };
        assert!(high.scale_length()[2] > 9.0 && high.scale_length()[0] > lu);
    }

    #[test]
    fn the_airspeed_is_the_mean_winds_speed_with_a_floor() {
        let mut w = WindConfig { mean_m_s: [3.0, 4.0, 0.0], turbulence: Some(turb(TurbulenceLevel::Light)), gust: vec![] };
        assert_eq!(w.airspeed_m_s(), 5.0);
        w.mean_m_s = [0.1, 0.0, 0.0];
        assert_eq!(w.airspeed_m_s(), 1.0);
        w.turbulence.as_mut().unwrap().airspeed_m_s = Some(7.0);
        assert_eq!(w.airspeed_m_s(), 7.0);
    }
}
