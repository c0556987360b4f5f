//! The IMU/rig driver's emulated backend: rig/state → sensor model → imu/sample.
//!
//! On the `realistic` profile the model adds, per axis, a constant bias (drawn once
//! from the seed) and white Gaussian noise (Xsens MTi-like: attitude σ ≈ 0.1°, rate
//! σ ≈ 0.2°/s); on `ideal` it passes the rig's state through unchanged. Seeded with a
//! portable PRNG (PCG64), so a run is bit-for-bit reproducible on any machine.

#![forbid(unsafe_code)]

pub mod task;
pub mod xsens;
pub mod xsens_task;

use kestrel_common::config::{Config, Profile};
use kestrel_common::samples::{status, ImuSample, RigState};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

pub struct EmulatedImu {
    noisy: bool,
    att_sigma_rad: f64,
    rate_sigma_rad_s: f64,
    att_bias_rad: [f64; 3],
    rate_bias_rad_s: [f64; 3],
    rng: Pcg64,
}

impl EmulatedImu {
    pub fn from_config(cfg: &Config) -> Self {
        let i = &cfg.imu;
        Self::new(
            cfg.plant.profile == Profile::Realistic,
            i.attitude_noise_deg.to_radians(),
            i.rate_noise_deg_s.to_radians(),
            i.attitude_bias_sigma_deg.to_radians(),
            i.rate_bias_sigma_deg_s.to_radians(),
            i.seed,
        )
    }

    pub fn new(noisy: bool, att_sigma: f64, rate_sigma: f64, att_bias_sigma: f64, rate_bias_sigma: f64, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut att_bias_rad = [0.0; 3];
        let mut rate_bias_rad_s = [0.0; 3];
        if noisy {
            for b in att_bias_rad.iter_mut() {
                *b = att_bias_sigma * gauss(&mut rng);
            }
            for b in rate_bias_rad_s.iter_mut() {
                *b = rate_bias_sigma * gauss(&mut rng);
            }
        }
        Self { noisy, att_sigma_rad: att_sigma, rate_sigma_rad_s: rate_sigma, att_bias_rad, rate_bias_rad_s, rng }
    }

    pub fn attitude_bias_rad(&self) -> [f64; 3] {
        self.att_bias_rad
    }
    pub fn rate_bias_rad_s(&self) -> [f64; 3] {
        self.rate_bias_rad_s
    }

    /// One reading of the rig's state.
    pub fn step(&mut self, rig: &RigState) -> ImuSample {
        let mut out = ImuSample {
            header: rig.header,
            status: status::VALID,
            reserved: 0,
            eta_rad: rig.eta_rad,
            eta_rate_rad_s: rig.eta_rate_rad_s,
        };
        if self.noisy {
            for a in 0..3 {
                out.eta_rad[a] += self.att_bias_rad[a] + self.att_sigma_rad * gauss(&mut self.rng);
                out.eta_rate_rad_s[a] += self.rate_bias_rad_s[a] + self.rate_sigma_rad_s * gauss(&mut self.rng);
            }
        }
        out
    }
}

fn gauss(rng: &mut Pcg64) -> f64 {
    StandardNormal.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig(phi: f64) -> RigState {
        RigState { eta_rad: [phi, 0.0, 0.0], ..Default::default() }
    }

    #[test]
    fn ideal_passes_through() {
        let mut imu = EmulatedImu::new(false, 0.1, 0.2, 0.1, 0.1, 7);
        let s = imu.step(&rig(0.3));
        assert_eq!(s.eta_rad, [0.3, 0.0, 0.0]);
        assert_eq!(s.eta_rate_rad_s, [0.0; 3]);
    }

    #[test]
    fn noise_has_the_configured_spread_and_bias() {
        let sigma = 0.1f64.to_radians();
        let mut imu = EmulatedImu::new(true, sigma, 0.0, 0.05f64.to_radians(), 0.0, 3);
        let n = 20_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let e = imu.step(&rig(0.0)).eta_rad[0];
            sum += e;
            sq += e * e;
        }
        let mean = sum / n as f64;
        let sd = (sq / n as f64 - mean * mean).sqrt();
        assert!((sd / sigma - 1.0).abs() < 0.03, "sd {sd} vs {sigma}");
        assert!((mean - imu.attitude_bias_rad()[0]).abs() < 4.0 * sigma / (n as f64).sqrt());
    }

    #[test]
    fn seeds_reproduce_and_differ() {
        let mut a = EmulatedImu::new(true, 0.01, 0.01, 0.01, 0.01, 1);
        let mut b = EmulatedImu::new(true, 0.01, 0.01, 0.01, 0.01, 1);
        let mut c = EmulatedImu::new(true, 0.01, 0.01, 0.01, 0.01, 2);
        let (sa, sb, sc) = (a.step(&rig(0.0)), b.step(&rig(0.0)), c.step(&rig(0.0)));
        assert_eq!(sa, sb);
        assert_ne!(sa, sc);
    }
}
