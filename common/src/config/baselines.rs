//! `[px4]` and `[geometric]`: the gains of the two laws Kestrel flies beside the paper's
//! for comparison, `controller = "px4_cascade"` (PX4's multicopter cascade) and
//! `controller = "geometric"` (Lee, Leok and McClamroch's SE(3) law). Defaults: PX4's
//! parameter defaults, and Lee et al.'s example gains scaled to the nominal vehicle.

use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// PX4's multicopter cascade: the position, velocity, attitude and rate loops, each
/// gain named after the PX4 parameter it stands for (per axis x, y, z, or roll, pitch,
/// yaw). Thrust and torque are PX4's normalized ones: thrust 1 is 4 · `vehicle.f_max_n`,
/// torque 1 on an axis is two motors at full lift against two at none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Px4Gains {
    /// Position P, m/s per m: MPC_XY_P, MPC_XY_P, MPC_Z_P (default [0.95, 0.95, 1.0]).
    #[serde(default = "d_pos_p")]
    pub pos_p: [f64; 3],
    /// Velocity P, m/s² per m/s: MPC_XY_VEL_P_ACC ×2, MPC_Z_VEL_P_ACC (default [1.8, 1.8, 4.0]).
    #[serde(default = "d_vel_p")]
    pub vel_p_acc: [f64; 3],
    /// Velocity I, m/s² per m: MPC_XY_VEL_I_ACC ×2, MPC_Z_VEL_I_ACC (default [0.4, 0.4, 2.0]).
    #[serde(default = "d_vel_i")]
    pub vel_i_acc: [f64; 3],
    /// Velocity D, m/s² per m/s²: MPC_XY_VEL_D_ACC ×2, MPC_Z_VEL_D_ACC (default [0.2, 0.2, 0.0]).
    #[serde(default = "d_vel_d")]
    pub vel_d_acc: [f64; 3],
    /// The low-pass on the velocity derivative, Hz: MPC_VELD_LP (default 5.0).
    #[serde(default = "d_veld_lp")]
    pub vel_d_lp_hz: f64,
    /// Horizontal velocity setpoint limit, m/s: MPC_XY_VEL_MAX (default 12.0).
    #[serde(default = "d_vel_max_xy")]
    pub vel_max_xy_m_s: f64,
    /// Climb rate limit, m/s: MPC_Z_VEL_MAX_UP (default 3.0).
    #[serde(default = "d_vel_max_up")]
    pub vel_max_up_m_s: f64,
    /// Descent rate limit, m/s: MPC_Z_VEL_MAX_DN (default 1.5).
    #[serde(default = "d_vel_max_down")]
    pub vel_max_down_m_s: f64,
    /// Tilt limit, deg: MPC_TILTMAX_AIR (default 45.0).
    #[serde(default = "d_tilt_max")]
    pub tilt_max_deg: f64,
    /// Smallest normalized collective thrust: MPC_THR_MIN (default 0.12).
    #[serde(default = "d_thr_min")]
    pub thr_min: f64,
    /// Largest normalized thrust: MPC_THR_MAX (default 1.0).
    #[serde(default = "d_thr_max")]
    pub thr_max: f64,
    /// Attitude P, rad/s per rad: MC_ROLL_P, MC_PITCH_P, MC_YAW_P (default [6.5, 6.5, 2.8]).
    #[serde(default = "d_att_p")]
    pub att_p: [f64; 3],
    /// How much of the yaw error the attitude loop corrects beside the tilt:
    /// MC_YAW_WEIGHT, in [0, 1] (default 0.4).
    #[serde(default = "d_yaw_weight")]
    pub yaw_weight: f64,
    /// The command filter's rate fed forward into the rate setpoint, as PX4 feeds its
    /// attitude reference model's, a factor in [0, 1] (default 1.0).
    #[serde(default = "d_att_rate_ff")]
    pub att_rate_ff: f64,
    /// Rate setpoint limits, °/s: MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX
    /// (default [220.0, 220.0, 200.0]).
    #[serde(default = "d_rate_max")]
    pub rate_max_deg_s: [f64; 3],
    /// Rate P, torque per rad/s: MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    /// (default [0.15, 0.15, 0.2]).
    #[serde(default = "d_rate_p")]
    pub rate_p: [f64; 3],
    /// Rate I, torque per rad: MC_*RATE_I (default [0.2, 0.2, 0.1]).
    #[serde(default = "d_rate_i")]
    pub rate_i: [f64; 3],
    /// Rate D, torque per rad/s²: MC_*RATE_D (default [0.003, 0.003, 0.0]).
    #[serde(default = "d_rate_d")]
    pub rate_d: [f64; 3],
    /// Rate feed-forward, torque per rad/s: MC_*RATE_FF (default [0, 0, 0]).
    #[serde(default)]
    pub rate_ff: [f64; 3],
    /// Rate integrator limits, torque: MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM
    /// (default [0.3, 0.3, 0.3]).
    #[serde(default = "d_rate_int_lim")]
    pub rate_int_lim: [f64; 3],
    /// The low-pass on the angular acceleration of the D term, Hz: IMU_DGYRO_CUTOFF
    /// (default 30.0).
    #[serde(default = "d_dgyro_lp")]
    pub dgyro_lp_hz: f64,
}

impl Default for Px4Gains {
    fn default() -> Self {
        Self {
            pos_p: d_pos_p(),
            vel_p_acc: d_vel_p(),
            vel_i_acc: d_vel_i(),
            vel_d_acc: d_vel_d(),
            vel_d_lp_hz: d_veld_lp(),
            vel_max_xy_m_s: d_vel_max_xy(),
            vel_max_up_m_s: d_vel_max_up(),
            vel_max_down_m_s: d_vel_max_down(),
            tilt_max_deg: d_tilt_max(),
            thr_min: d_thr_min(),
            thr_max: d_thr_max(),
            att_p: d_att_p(),
            yaw_weight: d_yaw_weight(),
            att_rate_ff: d_att_rate_ff(),
            rate_max_deg_s: d_rate_max(),
            rate_p: d_rate_p(),
            rate_i: d_rate_i(),
            rate_d: d_rate_d(),
            rate_ff: [0.0; 3],
            rate_int_lim: d_rate_int_lim(),
            dgyro_lp_hz: d_dgyro_lp(),
        }
    }
}

fn d_pos_p() -> [f64; 3] { [0.95, 0.95, 1.0] }
fn d_vel_p() -> [f64; 3] { [1.8, 1.8, 4.0] }
fn d_vel_i() -> [f64; 3] { [0.4, 0.4, 2.0] }
fn d_vel_d() -> [f64; 3] { [0.2, 0.2, 0.0] }
fn d_veld_lp() -> f64 { 5.0 }
fn d_vel_max_xy() -> f64 { 12.0 }
fn d_vel_max_up() -> f64 { 3.0 }
fn d_vel_max_down() -> f64 { 1.5 }
fn d_tilt_max() -> f64 { 45.0 }
fn d_thr_min() -> f64 { 0.12 }
fn d_thr_max() -> f64 { 1.0 }
fn d_att_p() -> [f64; 3] { [6.5, 6.5, 2.8] }
fn d_yaw_weight() -> f64 { 0.4 }
fn d_att_rate_ff() -> f64 { 1.0 }
fn d_rate_max() -> [f64; 3] { [220.0, 220.0, 200.0] }
fn d_rate_p() -> [f64; 3] { [0.15, 0.15, 0.2] }
fn d_rate_i() -> [f64; 3] { [0.2, 0.2, 0.1] }
fn d_rate_d() -> [f64; 3] { [0.003, 0.003, 0.0] }
fn d_rate_int_lim() -> [f64; 3] { [0.3, 0.3, 0.3] }
fn d_dgyro_lp() -> f64 { 30.0 }

/// Lee, Leok and McClamroch's SE(3) tracking law (CDC 2010), per axis. The defaults
/// are the paper's example gains (k_x = 16, k_v = 5.6, k_R = 8.81, k_Ω = 2.54 for a
/// 4.34 kg vehicle with J = diag(0.0820, 0.0845, 0.1377)) scaled to the nominal
/// 1 kg, J = diag(0.015, 0.015, 0.026): the same closed-loop frequencies and damping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometricGains {
    /// k_x, N/m (default [3.69, 3.69, 3.69]).
    #[serde(default = "d_kx")]
    pub k_x: [f64; 3],
    /// k_v, N·s/m (default [1.29, 1.29, 1.29]).
    #[serde(default = "d_kv")]
    pub k_v: [f64; 3],
    /// k_R, N·m/rad (default [1.61, 1.61, 1.66]).
    #[serde(default = "d_kr")]
    pub k_r: [f64; 3],
    /// k_Ω, N·m·s/rad (default [0.465, 0.465, 0.48]).
    #[serde(default = "d_komega")]
    pub k_omega: [f64; 3],
}

impl Default for GeometricGains {
    fn default() -> Self {
        Self { k_x: d_kx(), k_v: d_kv(), k_r: d_kr(), k_omega: d_komega() }
    }
}

// 16/4.34, 5.6/4.34; 8.81 · 0.015/0.0820, 8.81 · 0.026/0.1377; 2.54 likewise.
fn d_kx() -> [f64; 3] { [3.69; 3] }
fn d_kv() -> [f64; 3] { [1.29; 3] }
fn d_kr() -> [f64; 3] { [1.61, 1.61, 1.66] }
fn d_komega() -> [f64; 3] { [0.465, 0.465, 0.48] }

impl Px4Gains {
    pub(super) fn validate(&self, v: &mut Validator) {
        for (name, k) in [("px4.pos_p", &self.pos_p), ("px4.vel_p_acc", &self.vel_p_acc), ("px4.att_p", &self.att_p),
            ("px4.rate_p", &self.rate_p)] {
            v.pos_arr(name, k);
        }
        for (name, k) in [("px4.vel_i_acc", &self.vel_i_acc), ("px4.vel_d_acc", &self.vel_d_acc), ("px4.rate_i", &self.rate_i),
            ("px4.rate_d", &self.rate_d), ("px4.rate_ff", &self.rate_ff), ("px4.rate_int_lim", &self.rate_int_lim)] {
            v.nonneg_arr(name, k);
        }
        v.pos_arr("px4.rate_max_deg_s", &self.rate_max_deg_s);
        for (name, x) in [("px4.vel_d_lp_hz", self.vel_d_lp_hz), ("px4.dgyro_lp_hz", self.dgyro_lp_hz),
            ("px4.vel_max_xy_m_s", self.vel_max_xy_m_s), ("px4.vel_max_up_m_s", self.vel_max_up_m_s),
            ("px4.vel_max_down_m_s", self.vel_max_down_m_s)] {
            v.pos(name, x);
        }
        v.check("px4.tilt_max_deg", self.tilt_max_deg > 0.0 && self.tilt_max_deg < 90.0, "must be in (0, 90)");
        v.check("px4.thr_min", self.thr_min > 0.0 && self.thr_min < self.thr_max, "must be in (0, px4.thr_max)");
        v.check("px4.thr_max", self.thr_max > 0.0 && self.thr_max <= 1.0, "must be in (0, 1]");
        v.check("px4.yaw_weight", (0.0..=1.0).contains(&self.yaw_weight), "must be in [0, 1]");
        v.check("px4.att_rate_ff", (0.0..=1.0).contains(&self.att_rate_ff), "must be in [0, 1]");
    }
}

impl GeometricGains {
    pub(super) fn validate(&self, v: &mut Validator) {
        v.pos_arr("geometric.k_x", &self.k_x);
        v.pos_arr("geometric.k_v", &self.k_v);
        v.pos_arr("geometric.k_r", &self.k_r);
        v.pos_arr("geometric.k_omega", &self.k_omega);
    }
}
