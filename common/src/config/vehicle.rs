//! `[vehicle]`: what the controllers know of the vehicle — m and g (the paper's
//! nominal model), the motor data sheet the mixer needs, and the nominal J, l and c
//! that only the geometric law uses (the paper's laws know none of them).

use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// The nominal vehicle of the control laws and the mixer.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// Mass m the controllers assume, kg (default 1.0).
    #[serde(default = "d_mass")]
    pub mass_kg: f64,
    /// Gravity g the controllers assume, m/s² (default 9.8).
    #[serde(default = "d_g")]
    pub gravity_m_s2: f64,
    /// Largest lift one motor gives, N; the mixer clamps to it (default 8.0).
    #[serde(default = "d_fmax")]
    pub f_max_n: f64,
    /// Smallest lift the mixer commands a motor, N (default 0.0).
    #[serde(default)]
    pub f_min_n: f64,
    /// Lift coefficient, f = k_f ω², N·s²/rad² (default 9.0e-6).
    #[serde(default = "d_kf")]
    pub k_f: f64,
    /// Nominal inertia J1..J3, kg·m²: only `controller = "geometric"` uses it
    /// (default [0.015, 0.015, 0.026]).
    #[serde(default = "d_inertia")]
    pub inertia_kg_m2: [f64; 3],
    /// Nominal arm length l, m: the geometric law's moments to τ1, τ2 (default 0.225).
    #[serde(default = "d_arm")]
    pub arm_m: f64,
    /// Nominal c, m: the geometric law's yaw moment to τ3 (default 0.016).
    #[serde(default = "d_c")]
    pub yaw_moment_m: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            mass_kg: d_mass(),
            gravity_m_s2: d_g(),
            f_max_n: d_fmax(),
            f_min_n: 0.0,
            k_f: d_kf(),
            inertia_kg_m2: d_inertia(),
            arm_m: d_arm(),
            yaw_moment_m: d_c(),
        }
    }
}

// The plant's truth defaults to the same nominal vehicle, so these serve both tables.
pub(super) fn d_mass() -> f64 { 1.0 }
pub(super) fn d_g() -> f64 { 9.8 }
pub(super) fn d_fmax() -> f64 { 8.0 }
// Hover (2.45 N a motor) at ≈ 520 rad/s (≈ 5000 rpm), typical of an X450 frame.
pub(super) fn d_kf() -> f64 { 9.0e-6 }
pub(super) fn d_inertia() -> [f64; 3] { [0.015, 0.015, 0.026] }
pub(super) fn d_arm() -> f64 { 0.225 }
pub(super) fn d_c() -> f64 { 0.016 }

impl VehicleConfig {
    pub(super) fn validate(&self, v: &mut Validator) {
        v.pos("vehicle.mass_kg", self.mass_kg);
        v.pos("vehicle.gravity_m_s2", self.gravity_m_s2);
        v.pos("vehicle.k_f", self.k_f);
        v.pos_arr("vehicle.inertia_kg_m2", &self.inertia_kg_m2);
        v.pos("vehicle.arm_m", self.arm_m);
        v.pos("vehicle.yaw_moment_m", self.yaw_moment_m);
        v.check("vehicle.f_min_n", self.f_min_n >= 0.0 && self.f_min_n.is_finite(), "must be ≥ 0");
        v.check("vehicle.f_max_n", self.f_max_n > self.f_min_n && self.f_max_n.is_finite(), "must be > vehicle.f_min_n");
        v.check("vehicle.f_max_n", 4.0 * self.f_max_n > self.mass_kg * self.gravity_m_s2,
            "four motors at f_max cannot lift the vehicle");
    }
}
