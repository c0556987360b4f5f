//! The RISE attitude law (Section III-B) in integral form (docs/design.md §1).
//!
//! Eq. (35), τ̇ = −(k_r+I) r3 − 2Γ sgn(r2), needs ṙ2 (and so η̈). Integrated once it
//! needs only η, η̇, η_d, η̇_d:
//!   τ(t) = τ(0) − (k_r+I)(r2(t) − r2(0)) − w(t),
//!   ẇ = (k_r+I) Λ r2 + 2Γ sgn(r2),  w(0) = 0,
//! with r1 = η − η_d, r2 = ṙ1 + λ r1 (eq. 30). w is advanced by explicit Euler, the
//! integral a 500 Hz controller can run. Pure, per axis, allocation-free.

use kestrel_common::config::RiseGains;
use kestrel_common::math::{sgn, wrap_pi, Vec3};

/// τ(0) of the integral form: the loop starts from zero torque.
const TAU_0: f64 = 0.0;

#[derive(Debug, Clone)]
pub struct RiseAttitudeController {
    lambda: Vec3,
    big_lambda: Vec3,
    k_r: Vec3,
    big_gamma: Vec3,
    r2_0: Option<Vec3>,
    w: Vec3,
    /// Beyond the paper (`attitude.sgn_boundary_layer`): δ per axis; None, or 0 on an
    /// axis, is the paper's sgn.
    boundary_layer: Option<Vec3>,
}

/// Attitude errors r1 and ṙ1, with the yaw error wrapped to (−π, π].
#[inline]
pub fn attitude_error(eta: &Vec3, eta_rate: &Vec3, eta_d: &Vec3, eta_d_rate: &Vec3) -> (Vec3, Vec3) {
    let mut r1 = eta - eta_d;
    r1.z = wrap_pi(r1.z);
    (r1, eta_rate - eta_d_rate)
}

impl RiseAttitudeController {
    pub fn new(g: &RiseGains) -> Self {
        Self {
            lambda: g.lambda.into(),
            big_lambda: g.big_lambda.into(),
            k_r: g.k_r.into(),
            big_gamma: g.big_gamma.into(),
            r2_0: None,
            w: Vec3::zeros(),
            boundary_layer: g.sgn_boundary_layer.map(Vec3::from),
        }
    }

    /// The integral state w (for logs and tests).
    pub fn w(&self) -> Vec3 {
        self.w
    }

    /// τ = (τ1, τ2, τ3) of eq. (2) for this tick, in N.
    pub fn step(&mut self, eta: &Vec3, eta_rate: &Vec3, eta_d: &Vec3, eta_d_rate: &Vec3, dt_s: f64) -> Vec3 {
        let (r1, r1_dot) = attitude_error(eta, eta_rate, eta_d, eta_d_rate);
        let r2 = r1_dot + self.lambda.component_mul(&r1); // (30)
        let r2_0 = *self.r2_0.get_or_insert(r2);
        let mut tau = Vec3::zeros();
        for i in 0..3 {
            let kr1 = self.k_r[i] + 1.0;
            tau[i] = TAU_0 - kr1 * (r2[i] - r2_0[i]) - self.w[i];
            let robust = match self.boundary_layer {
                // Beyond the paper: sat(r2/δ) in place of sgn(r2), linear within ±δ, so the
                // 2Γ term no longer switches every tick against the motor lag (docs/design.md §1.5).
                Some(d) if d[i] > 0.0 => (r2[i] / d[i]).clamp(-1.0, 1.0),
                _ => sgn(r2[i]),
            };
            self.w[i] += dt_s * (kr1 * self.big_lambda[i] * r2[i] + 2.0 * self.big_gamma[i] * robust); // (35)
        }
        tau
    }
}

/// Case 2's PD inner law: τ = −k_pη r1 − k_dη ṙ1; no integral, no feed-forward.
#[derive(Debug, Clone)]
pub struct PdAttitudeController {
    k_p: Vec3,
    k_d: Vec3,
}

impl PdAttitudeController {
    pub fn new(k_p: [f64; 3], k_d: [f64; 3]) -> Self {
        Self { k_p: k_p.into(), k_d: k_d.into() }
    }

    pub fn step(&mut self, eta: &Vec3, eta_rate: &Vec3, eta_d: &Vec3, eta_d_rate: &Vec3) -> Vec3 {
        let (r1, r1_dot) = attitude_error(eta, eta_rate, eta_d, eta_d_rate);
        -self.k_p.component_mul(&r1) - self.k_d.component_mul(&r1_dot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> RiseGains {
        RiseGains {
            lambda: [1.5, 1.5, 2.0],
            big_lambda: [0.08, 0.08, 0.1],
            k_r: [6.0, 6.0, 4.0],
            big_gamma: [1.0, 1.0, 1.5],
            filter_omega_rad_s: 40.0,
            filter_zeta: 1.0,
            sgn_boundary_layer: None,
        }
    }

    /// η(t) = A sin(ωt) on every axis, η_d = 0: r2 and r3 are known in closed form, so
    /// (35) can be integrated finely and compared with the integral form.
    fn compare(dt: f64, tol: f64) {
        let g = gains();
        let c = RiseAttitudeController::new(&g);
        let (a, om) = (0.1, 2.0);
        let t_end = 5.0;
        let steps = (t_end / dt) as usize;
        let r2 = |t: f64, l: f64| a * om * (om * t).cos() + l * a * (om * t).sin();
        let r2dot = |t: f64, l: f64| -a * om * om * (om * t).sin() + l * a * om * (om * t).cos();
        for axis in 0..3 {
            let (l, bl, kr1, bg) = (g.lambda[axis], g.big_lambda[axis], g.k_r[axis] + 1.0, g.big_gamma[axis]);
            // Fine explicit integration of τ̇ = −(k_r+1) r3 − 2Γ sgn(r2), r3 = ṙ2 + Λ r2.
            let h = 1e-6;
            let mut tau_ref = 0.0;
            let mut t = 0.0;
            let mut c2 = c.clone();
            let mut worst: f64 = 0.0;
            for k in 0..steps {
                let tk = k as f64 * dt;
                while t < tk - 1e-12 {
                    let r3 = r2dot(t + 0.5 * h, l) + bl * r2(t + 0.5 * h, l);
                    tau_ref += h * (-kr1 * r3 - 2.0 * bg * sgn(r2(t + 0.5 * h, l)));
                    t += h;
                }
                let e = Vec3::repeat(a * (om * tk).sin());
                let ed = Vec3::repeat(a * om * (om * tk).cos());
                let tau = c2.step(&e, &ed, &Vec3::zeros(), &Vec3::zeros(), dt);
                worst = worst.max((tau[axis] - tau_ref).abs());
            }
            assert!(worst < tol, "axis {axis}, dt {dt}: integral form departs from (35) by {worst}");
        }
        assert_eq!(c.w(), Vec3::zeros(), "the template controller was not stepped");
    }

    #[test]
    fn integral_form_matches_differential_law() {
        // Converges with dt: the only difference is the Euler sum of the sgn term.
        compare(2e-3, 2e-2);
        compare(1e-4, 1.5e-3);
    }

    #[test]
    fn rise_removes_a_constant_disturbance_that_pd_cannot() {
        // J φ̈ = d + l τ, one axis, a constant disturbance torque: RISE's integral
        // drives the error to zero; the PD law leaves d/(l k_p) behind.
        let g = gains();
        let (j, l, d, dt) = (0.015, 0.225, 0.02, 0.002);
        let mut rise = RiseAttitudeController::new(&g);
        let mut pd = PdAttitudeController::new([10.5; 3], [7.0; 3]);
        let (mut x, mut xd, mut y, mut yd) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..30_000 {
            let t1 = rise.step(&Vec3::new(x, 0.0, 0.0), &Vec3::new(xd, 0.0, 0.0), &Vec3::zeros(), &Vec3::zeros(), dt)[0];
            let t2 = pd.step(&Vec3::new(y, 0.0, 0.0), &Vec3::new(yd, 0.0, 0.0), &Vec3::zeros(), &Vec3::zeros())[0];
            xd += dt * (d + l * t1) / j;
            x += dt * xd;
            yd += dt * (d + l * t2) / j;
            y += dt * yd;
        }
        assert!(x.abs() < 1e-4, "RISE residual {x}");
        let pd_static = d / (l * 10.5);
        assert!((y - pd_static).abs() < 1e-4, "PD residual {y} vs {pd_static}");
    }
}
