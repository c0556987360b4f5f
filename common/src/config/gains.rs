//! `[position]`, `[attitude]` and `[pd]`: the gains of the two control laws and of
//! Case 2's PD baseline. Defaults are the paper's (Section V).

use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// Which β(ξ, ξ̇) the I&I estimator uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaForm {
    /// Eq. (29), the paper's practical form (the default).
    Paper,
    /// β = −γ ξ̇²/(2m), the exact integral for which ζ̇ = −γφ²ζ holds.
    Exact,
}

/// The I&I outer-loop gains (Section III-A, eqs. (11), (27)–(29)), per axis x, y, z.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IiGains {
    /// α of χ2 = χ̇1 + α χ1, eq. (11), 1/s (default [0.75, 0.75, 0.75]).
    #[serde(default = "d_alpha")]
    pub alpha: [f64; 3],
    /// k_χ, the χ2 gain of v in eq. (28) (default [0.8, 0.8, 0.6]).
    #[serde(default = "d_kchi")]
    pub k_chi: [f64; 3],
    /// ε, the χ1 gain of v in eq. (28) (default [0.5, 0.5, 0.5]).
    #[serde(default = "d_eps")]
    pub epsilon: [f64; 3],
    /// γ, the adaptation gain of eqs. (27) and (29) (default [2.0, 2.0, 8.0]).
    #[serde(default = "d_gamma")]
    pub gamma: [f64; 3],
    /// ŝ(0), the start of the estimate integrated by eq. (27) (default [0, 0, 0]).
    #[serde(default)]
    pub s_hat0: [f64; 3],
    /// `paper` (eq. (29)) or `exact`; see [`BetaForm`] (default paper).
    #[serde(default = "d_beta")]
    pub beta: BetaForm,
    /// Beyond the paper: also estimate a constant acceleration bias per axis (an
    /// unknown payload, a thrust-curve error), regressor 1 beside φ = −ξ̇/m, in the
    /// I&I form of eqs. (27)–(29) (docs/design.md §1.3). Off by default: the paper's law.
    #[serde(default)]
    pub estimate_thrust_bias: bool,
    /// γ_b, the adaptation gain of that bias estimate, 1/s (default [0.5, 0.5, 1.0]);
    /// used only with `estimate_thrust_bias`.
    #[serde(default = "d_gamma_bias")]
    pub gamma_bias: [f64; 3],
    /// Beyond the paper: estimate the mass eq. (9) turns v into thrust with, by the
    /// gradient law m̂̇ = −γ_m χ2 · (v + g e3), m̂ held to [¼, 4] × `vehicle.mass_kg`
    /// (docs/design.md §1.3, "Mass"). Off by default: the paper's law.
    #[serde(default)]
    pub estimate_mass: bool,
    /// γ_m, the adaptation gain of that estimate, kg·s/m² (default 0.2); used only
    /// with `estimate_mass`.
    #[serde(default = "d_gamma_mass")]
    pub gamma_mass: f64,
}

impl Default for IiGains {
    fn default() -> Self {
        Self {
            alpha: d_alpha(),
            k_chi: d_kchi(),
            epsilon: d_eps(),
            gamma: d_gamma(),
            s_hat0: [0.0; 3],
            beta: d_beta(),
            estimate_thrust_bias: false,
            gamma_bias: d_gamma_bias(),
            estimate_mass: false,
            gamma_mass: d_gamma_mass(),
        }
    }
}

fn d_alpha() -> [f64; 3] { [0.75, 0.75, 0.75] }
fn d_kchi() -> [f64; 3] { [0.8, 0.8, 0.6] }
fn d_eps() -> [f64; 3] { [0.5, 0.5, 0.5] }
fn d_gamma() -> [f64; 3] { [2.0, 2.0, 8.0] }
fn d_beta() -> BetaForm { BetaForm::Paper }
fn d_gamma_bias() -> [f64; 3] { [0.5, 0.5, 1.0] }
fn d_gamma_mass() -> f64 { 0.2 }

/// The RISE inner-loop gains (Section III-B, eqs. (30), (35)), per axis φ, θ, ψ, and
/// the command filter that gives η_d and η̇_d.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RiseGains {
    /// λ of r2 = ṙ1 + λ r1, eq. (30) (default [1.5, 1.5, 2.0]).
    #[serde(default = "d_lambda")]
    pub lambda: [f64; 3],
    /// Λ of r3 = ṙ2 + Λ r2, eq. (30) (default [0.08, 0.08, 0.1]).
    #[serde(default = "d_big_lambda")]
    pub big_lambda: [f64; 3],
    /// k_r of the (k_r + I) r3 term, eq. (35) (default [6.0, 6.0, 4.0]).
    #[serde(default = "d_kr")]
    pub k_r: [f64; 3],
    /// Γ of the 2Γ sgn(r2) term, eq. (35) (default [1.0, 1.0, 1.5]).
    #[serde(default = "d_big_gamma")]
    pub big_gamma: [f64; 3],
    /// Natural frequency of the second-order command filter on η_d, rad/s; ω·dt < 0.5
    /// (default 40.0).
    #[serde(default = "d_filter_omega")]
    pub filter_omega_rad_s: f64,
    /// Damping ratio of that filter (default 1.0, critical).
    #[serde(default = "d_filter_zeta")]
    pub filter_zeta: f64,
    /// Beyond the paper: a boundary layer on the sgn(r2) of eq. (35), per axis, rad/s:
    /// sgn(r2) becomes sat(r2/δ), so the robust term is linear within ±δ and the yaw
    /// limit cycle against the motor lag dies out (docs/design.md §1.5). 0 on an axis
    /// keeps the paper's sgn there. Absent (the default): the paper's sgn on every axis.
    pub sgn_boundary_layer: Option<[f64; 3]>,
}

impl Default for RiseGains {
    fn default() -> Self {
        Self {
            lambda: d_lambda(),
            big_lambda: d_big_lambda(),
            k_r: d_kr(),
            big_gamma: d_big_gamma(),
            filter_omega_rad_s: d_filter_omega(),
            filter_zeta: d_filter_zeta(),
            sgn_boundary_layer: None,
        }
    }
}

fn d_lambda() -> [f64; 3] { [1.5, 1.5, 2.0] }
fn d_big_lambda() -> [f64; 3] { [0.08, 0.08, 0.1] }
fn d_kr() -> [f64; 3] { [6.0, 6.0, 4.0] }
fn d_big_gamma() -> [f64; 3] { [1.0, 1.0, 1.5] }
fn d_filter_omega() -> f64 { 40.0 }
fn d_filter_zeta() -> f64 { 1.0 }

/// Case 2's PD gains; each absent one is the P or D part of the laws above:
/// k_p = k_χ α + ε, k_d = k_χ + α, k_pη = (k_r + 1) λ, k_dη = k_r + 1
/// (see [`PdResolved`] and `Config::pd_resolved`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    /// Position P gain per axis x, y, z, 1/s² (default k_χ α + ε).
    pub k_p: Option<[f64; 3]>,
    /// Position D gain per axis x, y, z, 1/s (default k_χ + α).
    pub k_d: Option<[f64; 3]>,
    /// Attitude P gain per axis φ, θ, ψ (default (k_r + 1) λ).
    pub k_p_eta: Option<[f64; 3]>,
    /// Attitude D gain per axis φ, θ, ψ (default k_r + 1).
    pub k_d_eta: Option<[f64; 3]>,
}

/// The PD gains in effect: each configured one, or its default from the other laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdResolved {
    /// Position P gain per axis x, y, z, 1/s².
    pub k_p: [f64; 3],
    /// Position D gain per axis x, y, z, 1/s.
    pub k_d: [f64; 3],
    /// Attitude P gain per axis φ, θ, ψ.
    pub k_p_eta: [f64; 3],
    /// Attitude D gain per axis φ, θ, ψ.
    pub k_d_eta: [f64; 3],
}

impl IiGains {
    pub(super) fn validate(&self, v: &mut Validator) {
        v.pos_arr("position.alpha", &self.alpha);
        v.pos_arr("position.k_chi", &self.k_chi);
        v.pos_arr("position.epsilon", &self.epsilon);
        v.pos_arr("position.gamma", &self.gamma);
        v.finite_arr("position.s_hat0", &self.s_hat0);
        v.pos_arr("position.gamma_bias", &self.gamma_bias);
        v.pos("position.gamma_mass", self.gamma_mass);
    }
}

impl RiseGains {
    /// `dt_s` bounds the command filter's bandwidth.
    pub(super) fn validate(&self, v: &mut Validator, dt_s: f64) {
        v.pos_arr("attitude.lambda", &self.lambda);
        v.pos_arr("attitude.big_lambda", &self.big_lambda);
        v.pos_arr("attitude.k_r", &self.k_r);
        v.pos_arr("attitude.big_gamma", &self.big_gamma);
        v.pos("attitude.filter_omega_rad_s", self.filter_omega_rad_s);
        v.check("attitude.filter_omega_rad_s", self.filter_omega_rad_s * dt_s < 0.5,
            "must be well below the tick rate (ω·dt < 0.5)");
        v.pos("attitude.filter_zeta", self.filter_zeta);
        if let Some(d) = &self.sgn_boundary_layer {
            v.nonneg_arr("attitude.sgn_boundary_layer", d);
        }
    }
}

impl PdGains {
    pub(super) fn validate(&self, v: &mut Validator) {
        for (name, k) in [("pd.k_p", self.k_p), ("pd.k_d", self.k_d), ("pd.k_p_eta", self.k_p_eta),
            ("pd.k_d_eta", self.k_d_eta)] {
            if let Some(k) = k {
                v.pos_arr(name, &k);
            }
        }
    }
}
