//! `[failsafe]`: what a service does when an input goes stale or is rejected, and
//! what it accepts as an input at all. The defaults never act in a healthy run (every
//! input arrives every tick), so they leave the paper's trajectories unchanged.

use super::validate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailsafeConfig {
    /// Attitude: ticks without a fresh setpoint before the failsafe attitude is flown
    /// (level, yaw held, a slow descent) (default 10 = 20 ms at 500 Hz).
    #[serde(default = "d_setpoint_timeout")]
    pub setpoint_timeout_ticks: u32,
    /// Attitude: ticks the last command is held without a fresh IMU sample, after
    /// which the motors are commanded to their minimum (default 5).
    #[serde(default = "d_imu_hold")]
    pub imu_hold_ticks: u32,
    /// Actuator side (the plant, or the motor output): ticks the last command is held
    /// without a fresh one, after which it cuts to idle on its own, like an ESC's
    /// signal-loss failsafe (default 10).
    #[serde(default = "d_actuator_hold")]
    pub actuator_hold_ticks: u32,
    /// Attitude: fresh ticks in a row before the failsafe attitude is left (default 50).
    #[serde(default = "d_recover")]
    pub recover_ticks: u32,
    /// The failsafe thrust is m (g − this): a slow, level descent, m/s² (default 0.3).
    #[serde(default = "d_descent")]
    pub descent_accel_m_s2: f64,
    /// Realtime: how far into tick k the attitude loop waits for tick k's inputs before
    /// it acts on what it has, as a share of the tick (default 0.6).
    #[serde(default = "d_wait")]
    pub input_wait_frac: f64,
    /// Inputs: the largest |roll| and |pitch| accepted, deg (default 90).
    #[serde(default = "d_tilt")]
    pub max_tilt_deg: f64,
    /// Inputs: the largest angular rate accepted, deg/s (default 2000).
    #[serde(default = "d_rate")]
    pub max_rate_deg_s: f64,
    /// Inputs: positions accepted, |x|, |y|, |z| ≤ this, m (default [1000, 1000, 500]).
    #[serde(default = "d_box")]
    pub position_box_m: [f64; 3],
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            setpoint_timeout_ticks: d_setpoint_timeout(),
            imu_hold_ticks: d_imu_hold(),
            actuator_hold_ticks: d_actuator_hold(),
            recover_ticks: d_recover(),
            descent_accel_m_s2: d_descent(),
            input_wait_frac: d_wait(),
            max_tilt_deg: d_tilt(),
            max_rate_deg_s: d_rate(),
            position_box_m: d_box(),
        }
    }
}

fn d_setpoint_timeout() -> u32 { 10 }
fn d_imu_hold() -> u32 { 5 }
fn d_actuator_hold() -> u32 { 10 }
fn d_recover() -> u32 { 50 }
fn d_descent() -> f64 { 0.3 }
fn d_wait() -> f64 { 0.6 }
fn d_tilt() -> f64 { 90.0 }
fn d_rate() -> f64 { 2000.0 }
fn d_box() -> [f64; 3] { [1000.0, 1000.0, 500.0] }

impl FailsafeConfig {
    pub(super) fn validate(&self, v: &mut Validator, gravity_m_s2: f64) {
        v.check("failsafe.setpoint_timeout_ticks", self.setpoint_timeout_ticks >= 1, "must be ≥ 1");
        v.check("failsafe.imu_hold_ticks", self.imu_hold_ticks >= 1, "must be ≥ 1");
        v.check("failsafe.actuator_hold_ticks", self.actuator_hold_ticks >= 1, "must be ≥ 1");
        v.check("failsafe.recover_ticks", self.recover_ticks >= 1, "must be ≥ 1");
        v.check(
            "failsafe.descent_accel_m_s2",
            self.descent_accel_m_s2 >= 0.0 && self.descent_accel_m_s2 < gravity_m_s2,
            &format!("must be in [0, g = {gravity_m_s2}) m/s² (got {})", self.descent_accel_m_s2),
        );
        v.check(
            "failsafe.input_wait_frac",
            self.input_wait_frac > 0.0 && self.input_wait_frac < 1.0,
            &format!("must be in (0, 1) (got {})", self.input_wait_frac),
        );
        v.check("failsafe.max_tilt_deg", self.max_tilt_deg > 0.0 && self.max_tilt_deg <= 180.0, "must be in (0, 180]");
        v.pos("failsafe.max_rate_deg_s", self.max_rate_deg_s);
        v.pos_arr("failsafe.position_box_m", &self.position_box_m);
    }
}
