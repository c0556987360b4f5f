//! Small numeric helpers shared by the laws and the plant.

use nalgebra::{UnitQuaternion, Vector3};

pub type Vec3 = Vector3<f64>;

/// Wrap an angle to (−π, π] (docs/design.md §1: the yaw error is wrapped).
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let mut w = a % two_pi;
    if w > core::f64::consts::PI {
        w -= two_pi;
    } else if w <= -core::f64::consts::PI {
        w += two_pi;
    }
    w
}

#[inline]
pub fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

#[inline]
pub fn arr3(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The attitude of ZYX Euler angles η = (φ, θ, ψ), R = R_z(ψ) R_y(θ) R_x(φ): the
/// rotation of eq. (1), whose third column is the thrust axis there.
#[inline]
pub fn attitude_zyx(eta: &Vec3) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(eta.x, eta.y, eta.z)
}

/// The body rates Ω (what a gyro reads) of ZYX Euler angles η and their rates η̇:
/// p = φ̇ − sθ ψ̇, q = cφ θ̇ + sφ cθ ψ̇, r = −sφ θ̇ + cφ cθ ψ̇.
#[inline]
pub fn body_rates(eta: &Vec3, eta_rate: &Vec3) -> Vec3 {
    let (sf, cf) = eta.x.sin_cos();
    let (st, ct) = eta.y.sin_cos();
    Vec3::new(
        eta_rate.x - st * eta_rate.z,
        cf * eta_rate.y + sf * ct * eta_rate.z,
        -sf * eta_rate.y + cf * ct * eta_rate.z,
    )
}

/// The per-tick coefficient of a first-order low-pass at `cutoff_hz`: y += α (x − y).
#[inline]
pub fn low_pass_alpha(cutoff_hz: f64, dt_s: f64) -> f64 {
    let rc = 1.0 / (2.0 * core::f64::consts::PI * cutoff_hz);
    dt_s / (rc + dt_s)
}

/// sgn as used by RISE (eq. 35): sgn(0) = 0, the midpoint of the Filippov set (38).
#[inline]
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Coefficients of the order-`N` smoothstep polynomial S(u) on [0, 1]: S(0)=0, S(1)=1,
/// derivatives 1..=N zero at both ends, so S is C^N when held at 0 before and at 1
/// after (Remark 3 asks for bounded reference derivatives up to the 6th order).
/// Degree 2N+1. coefficient[i] multiplies u^i.
pub const SMOOTHSTEP_ORDER: usize = 6;
pub const SMOOTHSTEP_DEGREE: usize = 2 * SMOOTHSTEP_ORDER + 1;

/// A C^6 smooth step on [0, 1] with its derivatives and its antiderivative.
#[derive(Clone, Copy, Debug)]
pub struct SmoothStep {
    /// S(u) = Σ c[i] u^i
    c: [f64; SMOOTHSTEP_DEGREE + 2],
}

impl Default for SmoothStep {
    fn default() -> Self {
        Self::new()
    }
}

impl SmoothStep {
    pub fn new() -> Self {
        let n = SMOOTHSTEP_ORDER as i64;
        let mut c = [0.0; SMOOTHSTEP_DEGREE + 2];
        // S_N(u) = u^{N+1} Σ_{k=0}^{N} C(N+k, k) C(2N+1, N−k) (−u)^k
        for k in 0..=n {
            let coef = binom(n + k, k) * binom(2 * n + 1, n - k) * if k % 2 == 0 { 1.0 } else { -1.0 };
            c[(n + 1 + k) as usize] = coef;
        }
        Self { c }
    }

    /// The d-th derivative of S at u ∈ ℝ (clamped: 0 below 0, held 1 above 1).
    pub fn deriv(&self, u: f64, d: usize) -> f64 {
        if u <= 0.0 {
            return 0.0;
        }
        if u >= 1.0 {
            return if d == 0 { 1.0 } else { 0.0 };
        }
        poly_deriv(&self.c, u, d)
    }

    /// ∫_0^u S(σ) dσ, continued linearly (slope 1) beyond u = 1; P(1) = 1/2.
    pub fn integral(&self, u: f64) -> f64 {
        if u <= 0.0 {
            return 0.0;
        }
        if u >= 1.0 {
            return 0.5 + (u - 1.0);
        }
        let mut acc = 0.0;
        for i in (0..self.c.len()).rev() {
            acc = acc * u + self.c[i] / (i as f64 + 1.0);
        }
        acc * u
    }
}

fn binom(n: i64, k: i64) -> f64 {
    let mut r = 1.0;
    for i in 0..k {
        r = r * (n - i) as f64 / (i + 1) as f64;
    }
    r
}

/// d-th derivative of Σ c[i] u^i by Horner.
fn poly_deriv(c: &[f64], u: f64, d: usize) -> f64 {
    let mut acc = 0.0;
    for i in (d..c.len()).rev() {
        let mut f = 1.0;
        for j in 0..d {
            f *= (i - j) as f64;
        }
        acc = acc * u + c[i] * f;
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_rates_are_the_rotations_own_rates_and_its_thrust_axis_is_eq_1s() {
        // Ṙ = R Ω̂: difference R along η + η̇ t and read Ω back.
        let (eta, rate) = (Vec3::new(0.3, -0.4, 1.2), Vec3::new(0.7, -0.2, 0.5));
        let h = 1e-6;
        let r0 = attitude_zyx(&eta).to_rotation_matrix().into_inner();
        let r1 = attitude_zyx(&(eta + rate * h)).to_rotation_matrix().into_inner();
        let w = r0.transpose() * (r1 - r0) / h;
        let omega = Vec3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        assert!((omega - body_rates(&eta, &rate)).norm() < 1e-5, "{omega} vs {}", body_rates(&eta, &rate));
        let (sf, cf) = eta.x.sin_cos();
        let (st, ct) = eta.y.sin_cos();
        let (sp, cp) = eta.z.sin_cos();
        let b3 = Vec3::new(cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct);
        assert!((attitude_zyx(&eta) * Vec3::z() - b3).norm() < 1e-15);
    }

    #[test]
    fn wrap_pi_range() {
        for k in -20..20 {
            let a = k as f64 * 0.7;
            let w = wrap_pi(a);
            assert!(w > -core::f64::consts::PI && w <= core::f64::consts::PI);
            assert!(((a - w) / (2.0 * core::f64::consts::PI)).fract().abs() < 1e-9
                || ((a - w) / (2.0 * core::f64::consts::PI)).fract().abs() > 1.0 - 1e-9);
        }
        assert_eq!(wrap_pi(core::f64::consts::PI), core::f64::consts::PI);
    }

    #[test]
    fn smoothstep_endpoints_and_flat_derivatives() {
        let s = SmoothStep::new();
        assert!((poly_deriv(&s.c, 1.0, 0) - 1.0).abs() < 1e-9);
        assert!(poly_deriv(&s.c, 0.0, 0).abs() < 1e-12);
        for d in 1..=SMOOTHSTEP_ORDER {
            assert!(poly_deriv(&s.c, 0.0, d).abs() < 1e-6, "d{d} at 0");
            assert!(poly_deriv(&s.c, 1.0, d).abs() < 1e-6, "d{d} at 1: {}", poly_deriv(&s.c, 1.0, d));
        }
        // Monotone.
        let mut prev = 0.0;
        for i in 0..=1000 {
            let v = s.deriv(i as f64 / 1000.0, 0);
            assert!(v >= prev - 1e-9, "not monotone at {i}");
            prev = v;
        }
        assert!((s.integral(1.0) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn smoothstep_derivatives_match_finite_differences() {
        let s = SmoothStep::new();
        let h = 1e-5;
        for i in 1..20 {
            let u = i as f64 / 20.0;
            for d in 0..4 {
                let fd = (s.deriv(u + h, d) - s.deriv(u - h, d)) / (2.0 * h);
                let an = s.deriv(u, d + 1);
                assert!((fd - an).abs() < 1e-4 * (1.0 + an.abs()), "u={u} d={d}: {fd} vs {an}");
            }
            let fd = (s.integral(u + h) - s.integral(u - h)) / (2.0 * h);
            assert!((fd - s.deriv(u, 0)).abs() < 1e-7);
        }
    }
}
