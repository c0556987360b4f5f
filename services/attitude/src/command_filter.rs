//! The command filter that turns the outer loop's (φ_d, θ_d, ψ_d) into the smooth
//! η_d and η̇_d the RISE law needs (docs/design.md §1): per axis a critically damped (by
//! default) second-order low-pass, ẍ = ω²(u − x) − 2ζω ẋ, advanced one tick by RK4
//! with u held. Its output η̇_d is the filter's own state, so it is exactly the
//! derivative of its η_d — no numerical differentiation of a noisy signal.

use kestrel_common::math::{wrap_pi, Vec3};

#[derive(Debug, Clone)]
pub struct CommandFilter {
    omega: f64,
    zeta: f64,
    x: Vec3,
    xd: Vec3,
    started: bool,
}

impl CommandFilter {
    pub fn new(omega_rad_s: f64, zeta: f64) -> Self {
        Self { omega: omega_rad_s, zeta, x: Vec3::zeros(), xd: Vec3::zeros(), started: false }
    }

    /// Feed η_d,raw[k]; returns (η_d, η̇_d) for tick k. The first call starts the
    /// filter at rest on its input.
    pub fn step(&mut self, u: &Vec3, dt_s: f64) -> (Vec3, Vec3) {
        if !self.started {
            self.started = true;
            self.x = *u;
            self.xd = Vec3::zeros();
            return (self.x, self.xd);
        }
        let (w, z) = (self.omega, self.zeta);
        for i in 0..3 {
            // Yaw (i = 2) is filtered along the short way round.
            let ui = if i == 2 { self.x[i] + wrap_pi(u[i] - self.x[i]) } else { u[i] };
            let f = |x: f64, xd: f64| (xd, w * w * (ui - x) - 2.0 * z * w * xd);
            let (x0, v0) = (self.x[i], self.xd[i]);
            let (k1x, k1v) = f(x0, v0);
            let (k2x, k2v) = f(x0 + 0.5 * dt_s * k1x, v0 + 0.5 * dt_s * k1v);
            let (k3x, k3v) = f(x0 + 0.5 * dt_s * k2x, v0 + 0.5 * dt_s * k2v);
            let (k4x, k4v) = f(x0 + dt_s * k3x, v0 + dt_s * k3v);
            self.x[i] = x0 + dt_s / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            self.xd[i] = v0 + dt_s / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        }
        self.x[2] = wrap_pi(self.x[2]);
        (self.x, self.xd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_response_is_critically_damped_and_rate_is_its_derivative() {
        let dt = 0.002;
        let w = 40.0;
        let mut f = CommandFilter::new(w, 1.0);
        f.step(&Vec3::zeros(), dt);
        let u = Vec3::new(0.1, -0.2, 0.3);
        let (mut prev, mut prev_rate) = (Vec3::zeros(), Vec3::zeros());
        for k in 1..=500 {
            let (x, xd) = f.step(&u, dt);
            let t = k as f64 * dt;
            // x(t) = u (1 − (1 + ωt) e^{−ωt}) for ζ = 1.
            let want = u * (1.0 - (1.0 + w * t) * (-w * t).exp());
            assert!((x - want).norm() < 1e-6, "t={t}: {x:?} vs {want:?}");
            // η̇_d is the derivative of η_d: the tick's difference quotient equals the
            // mean of the rates at its ends to O(dt²).
            let fd = (x - prev) / dt;
            assert!((fd - 0.5 * (xd + prev_rate)).norm() < 0.02, "t={t}: rate {xd:?} vs {fd:?}");
            prev = x;
            prev_rate = xd;
        }
    }

    #[test]
    fn yaw_goes_the_short_way() {
        let mut f = CommandFilter::new(40.0, 1.0);
        f.step(&Vec3::new(0.0, 0.0, 3.1), 0.002);
        let (x, _) = f.step(&Vec3::new(0.0, 0.0, -3.1), 0.002);
        // From 3.1 toward −3.1 ≡ 3.183: it moves up, not down through zero.
        assert!(x.z > 3.1 || x.z < -3.1, "{}", x.z);
    }
}
