//! The mixer: (u_t, τ) → rotor lifts by the inverse of eq. (2), per-motor saturation,
//! and rotor speeds from f_i = k_f ω_i².

use kestrel_common::rotor::{forces_to_wrench, wrench_to_forces};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixerOutput {
    pub motor_force_n: [f64; 4],
    pub motor_speed_rad_s: [f64; 4],
    /// The wrench the clamped forces really give.
    pub wrench: [f64; 4],
    pub saturated: bool,
}

#[derive(Debug, Clone)]
pub struct Mixer {
    f_min_n: f64,
    f_max_n: f64,
    k_f: f64,
}

impl Mixer {
    pub fn new(f_min_n: f64, f_max_n: f64, k_f: f64) -> Self {
        Self { f_min_n, f_max_n, k_f }
    }

    /// Plain per-motor clamp: the paper gives no allocation priority, and at the
    /// paper's operating points (hover 2.45 N a motor, 8 N limit) it rarely bites.
    pub fn mix(&self, u_t: f64, tau: &[f64; 3]) -> MixerOutput {
        let mut f = wrench_to_forces(&[u_t, tau[0], tau[1], tau[2]]);
        let mut saturated = false;
        let mut w = [0.0; 4];
        for i in 0..4 {
            let c = if f[i].is_finite() { f[i].clamp(self.f_min_n, self.f_max_n) } else { self.f_min_n };
            saturated |= c != f[i];
            f[i] = c;
            w[i] = (f[i] / self.k_f).sqrt();
        }
        MixerOutput { motor_force_n: f, motor_speed_rad_s: w, wrench: forces_to_wrench(&f), saturated }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unsaturated_mix_reproduces_the_wrench_and_speeds() {
        let m = Mixer::new(0.0, 8.0, 9e-6);
        let o = m.mix(9.8, &[0.2, -0.1, 0.05]);
        assert!(!o.saturated);
        let want = [9.8, 0.2, -0.1, 0.05];
        for i in 0..4 {
            assert!((o.wrench[i] - want[i]).abs() < 1e-12);
            assert!((9e-6 * o.motor_speed_rad_s[i].powi(2) - o.motor_force_n[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn saturation_clamps_and_flags() {
        let m = Mixer::new(0.0, 8.0, 9e-6);
        let o = m.mix(40.0, &[0.0, 0.0, 0.0]);
        assert!(o.saturated);
        assert_eq!(o.motor_force_n, [8.0; 4]);
        let o = m.mix(0.0, &[5.0, 0.0, 0.0]);
        assert!(o.saturated && o.motor_force_n.iter().all(|&f| f >= 0.0));
    }
}
