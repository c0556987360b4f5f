//! `controller = "geometric"`, inner half: the attitude part of Lee, Leok and
//! McClamroch's SE(3) tracking law (CDC 2010, eqs. (10)–(11), (16)), with the
//! nominal J (`vehicle.inertia_kg_m2`):
//!
//! ```text
//! e_R = ½ (R_cᵀ R − Rᵀ R_c)^∨,   e_Ω = Ω − Rᵀ R_c Ω_c
//! M   = −k_R e_R − k_Ω e_Ω + Ω × J Ω − J (Ω̂ Rᵀ R_c Ω_c − Rᵀ R_c Ω̇_c)
//! f   = F_d · R e3 = ‖F_d‖ (R_c e3 · R e3)
//! ```
//!
//! R and R_c are the ZYX attitudes of the IMU's η and of the filtered setpoint η_d
//! (whose thrust axis is Lee's b3c; its heading is ψ_d as a ZYX yaw, where Lee's b1c
//! projects b1d: the two differ at second order in the tilt). Ω and Ω_c are the body
//! rates of η̇ and η̇_d; Ω̇_c is Ω_c differenced over a tick (Lee differentiates R_c
//! analytically, which needs the reference's jerk and snap). M becomes the mixer's τ
//! of eq. (2) by τ1,2 = M1,2 / l and τ3 = M3 / c (the nominal l and c). The plant's
//! rotation is the paper's eq. (1), J η̈ = l τ − K l η̇ + d: the law is designed for
//! the rigid body, and meets the paper's model as it would a real vehicle.

use kestrel_common::config::GeometricGains;
use kestrel_common::math::{attitude_zyx, body_rates, Vec3};
use nalgebra::Matrix3;

fn vee(m: &Matrix3<f64>) -> Vec3 {
    Vec3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

#[derive(Debug, Clone)]
pub struct GeometricAttitudeController {
    k_r: Vec3,
    k_omega: Vec3,
    inertia: Matrix3<f64>,
    arm_m: f64,
    yaw_moment_m: f64,
    omega_c_prev: Option<Vec3>,
}

/// What one tick commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometricOutput {
    /// The thrust projected on the current thrust axis, N.
    pub thrust_n: f64,
    /// The moment M, N·m.
    pub moment_nm: Vec3,
    /// The mixer's τ of eq. (2), N.
    pub tau: Vec3,
}

impl GeometricAttitudeController {
    pub fn new(g: &GeometricGains, inertia_kg_m2: [f64; 3], arm_m: f64, yaw_moment_m: f64) -> Self {
        Self {
            k_r: g.k_r.into(),
            k_omega: g.k_omega.into(),
            inertia: Matrix3::from_diagonal(&inertia_kg_m2.into()),
            arm_m,
            yaw_moment_m,
            omega_c_prev: None,
        }
    }

    /// One tick: `thrust_n` is ‖F_d‖ (the outer loop's u_t).
    pub fn step(&mut self, eta: &Vec3, eta_rate: &Vec3, eta_d: &Vec3, eta_d_rate: &Vec3, thrust_n: f64, dt_s: f64) -> GeometricOutput {
        let r = attitude_zyx(eta).to_rotation_matrix().into_inner();
        let r_c = attitude_zyx(eta_d).to_rotation_matrix().into_inner();
        let omega = body_rates(eta, eta_rate);
        let omega_c = body_rates(eta_d, eta_d_rate);
        let omega_c_dot = self.omega_c_prev.map_or(Vec3::zeros(), |p| (omega_c - p) / dt_s);
        self.omega_c_prev = Some(omega_c);
        let moment_nm = self.moment(&r, &r_c, &omega, &omega_c, &omega_c_dot);
        let thrust_n = thrust_n * (r_c * Vec3::z()).dot(&(r * Vec3::z()));
        let tau = Vec3::new(moment_nm.x / self.arm_m, moment_nm.y / self.arm_m, moment_nm.z / self.yaw_moment_m);
        GeometricOutput { thrust_n, moment_nm, tau }
    }

    /// Lee's eq. (16).
    pub fn moment(&self, r: &Matrix3<f64>, r_c: &Matrix3<f64>, omega: &Vec3, omega_c: &Vec3, omega_c_dot: &Vec3) -> Vec3 {
        let e_r = 0.5 * vee(&(r_c.transpose() * r - r.transpose() * r_c));
        let rt_rc = r.transpose() * r_c;
        let e_omega = omega - rt_rc * omega_c;
        let j = &self.inertia;
        -e_r.component_mul(&self.k_r) - e_omega.component_mul(&self.k_omega) + omega.cross(&(j * omega))
            - j * (omega.cross(&(rt_rc * omega_c)) - rt_rc * omega_c_dot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    fn law() -> GeometricAttitudeController {
        GeometricAttitudeController::new(&GeometricGains::default(), [0.015, 0.015, 0.026], 0.225, 0.016)
    }

    #[test]
    fn on_the_setpoint_at_rest_it_asks_for_nothing_and_keeps_the_thrust() {
        let mut c = law();
        let eta = Vec3::new(0.2, -0.1, 1.0);
        let out = c.step(&eta, &Vec3::zeros(), &eta, &Vec3::zeros(), 9.8, 0.002);
        assert!(out.moment_nm.norm() < 1e-15 && (out.thrust_n - 9.8).abs() < 1e-12, "{out:?}");
        // Tilted 60° off its thrust axis, it keeps only cos 60° of the thrust.
        let out = c.step(&Vec3::new(60f64.to_radians(), 0.0, 0.0), &Vec3::zeros(), &Vec3::zeros(), &Vec3::zeros(), 9.8, 0.002);
        assert!((out.thrust_n - 4.9).abs() < 1e-12, "{out:?}");
        assert!(out.moment_nm.x < 0.0 && (out.tau.x - out.moment_nm.x / 0.225).abs() < 1e-15, "it turns back: {out:?}");
    }

    #[test]
    fn from_almost_upside_down_the_rigid_body_comes_back_to_its_setpoint() {
        // Lee's almost-global attitude stability: a true rigid body, J Ω̇ = M − Ω × JΩ,
        // Ṙ = R Ω̂, started 170° off about a skew axis and spinning, settles on R_c.
        let c = law();
        let j = Matrix3::from_diagonal(&Vec3::new(0.015, 0.015, 0.026));
        let axis = Unit::new_normalize(Vec3::new(1.0, 0.6, 0.3));
        let mut r = Rotation3::from_axis_angle(&axis, 170f64.to_radians()).into_inner();
        let mut omega = Vec3::new(0.5, -1.0, 0.8);
        let r_c = attitude_zyx(&Vec3::new(0.1, 0.05, 0.4)).to_rotation_matrix().into_inner();
        let h = 1e-4;
        for _ in 0..100_000 {
            let m = c.moment(&r, &r_c, &omega, &Vec3::zeros(), &Vec3::zeros());
            let omega_dot = j.try_inverse().unwrap() * (m - omega.cross(&(j * omega)));
            r *= Rotation3::new(omega * h).into_inner();
            omega += omega_dot * h;
        }
        let err = Rotation3::from_matrix(&(r_c.transpose() * r)).angle();
        assert!(err < 1e-3 && omega.norm() < 1e-3, "after 10 s: {err} rad off, Ω = {omega}");
    }

    #[test]
    fn a_turning_setpoint_is_tracked_with_its_rate_fed_forward() {
        // The setpoint yaws at 1 rad/s; a body already turning with it on the setpoint
        // needs only the gyroscopic and feed-forward terms, which vanish for a pure yaw.
        let mut c = law();
        let (eta, rate) = (Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.0, 0.0, 1.0));
        c.step(&eta, &rate, &eta, &rate, 9.8, 0.002);
        let out = c.step(&eta, &rate, &eta, &rate, 9.8, 0.002);
        assert!(out.moment_nm.norm() < 1e-12, "{out:?}");
        // Lagging the turn, it pushes yaw forward.
        let out = c.step(&eta, &Vec3::zeros(), &eta, &rate, 9.8, 0.002);
        assert!(out.moment_nm.z > 0.0, "{out:?}");
    }
}
