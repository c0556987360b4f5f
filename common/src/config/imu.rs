//! `[imu]`: the emulated IMU (Xsens MTi-like). Noise and bias apply on the `realistic`
//! profile only; on `ideal` the rig's state passes through exactly.

use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// The sensor model of the rig driver's emulated backend.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// σ of the white noise on each attitude angle, deg (default 0.1).
    #[serde(default = "d_att_noise")]
    pub attitude_noise_deg: f64,
    /// σ of the white noise on each attitude rate, deg/s (default 0.2).
    #[serde(default = "d_rate_noise")]
    pub rate_noise_deg_s: f64,
    /// σ from which each angle's constant bias is drawn once, deg (default 0.02).
    #[serde(default = "d_att_bias")]
    pub attitude_bias_sigma_deg: f64,
    /// σ from which each rate's constant bias is drawn once, deg/s (default 0.05).
    #[serde(default = "d_rate_bias")]
    pub rate_bias_sigma_deg_s: f64,
    /// Seed of the portable PRNG behind noise and biases (default 1): a run is
    /// bit-for-bit reproducible on any machine.
    #[serde(default = "d_seed")]
    pub seed: u64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            attitude_noise_deg: d_att_noise(),
            rate_noise_deg_s: d_rate_noise(),
            attitude_bias_sigma_deg: d_att_bias(),
            rate_bias_sigma_deg_s: d_rate_bias(),
            seed: d_seed(),
        }
    }
}

fn d_att_noise() -> f64 { 0.1 }
fn d_rate_noise() -> f64 { 0.2 }
fn d_att_bias() -> f64 { 0.02 }
fn d_rate_bias() -> f64 { 0.05 }
fn d_seed() -> u64 { 1 }

impl ImuConfig {
    pub(super) fn validate(&self, v: &mut Validator) {
        v.nonneg("imu.attitude_noise_deg", self.attitude_noise_deg);
        v.nonneg("imu.rate_noise_deg_s", self.rate_noise_deg_s);
        v.nonneg("imu.attitude_bias_sigma_deg", self.attitude_bias_sigma_deg);
        v.nonneg("imu.rate_bias_sigma_deg_s", self.rate_bias_sigma_deg_s);
    }
}
