//! `controller = "px4_cascade"`, outer half: the structure of PX4's multicopter
//! position controller (PX4-Autopilot `src/modules/mc_pos_control/PositionControl/
//! PositionControl.cpp`, `_positionControl`, `_velocityControl`,
//! `_accelerationControl`, and `ControlMath::limitTilt`), in Kestrel's z-up frame:
//!
//! - a P loop on position with velocity feed-forward (MPC_XY_P, MPC_Z_P), the velocity
//!   setpoint limited (MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN);
//! - a PID loop on velocity with acceleration feed-forward (MPC_*_VEL_{P,I,D}_ACC),
//!   its D term on the filtered measured acceleration (MPC_VELD_LP);
//! - the acceleration to a normalized thrust vector through the hover thrust
//!   (MPC_THR_HOVER), the tilt limited (MPC_TILTMAX_AIR), the collective thrust at
//!   least MPC_THR_MIN and the vertical thrust at most MPC_THR_MAX, the horizontal
//!   getting what is left of MPC_THR_MAX (vertical priority), and PX4's anti-windup: the
//!   vertical integrator stops while its thrust is saturated, the horizontal one
//!   tracks back by 2/MPC_XY_VEL_P_ACC times the acceleration the limits cut.
//!
//! Where Kestrel departs from PX4: the hover thrust is the nominal one,
//! m g / (4 f_max) (PX4 can estimate it in flight); the velocity limit scales the whole
//! horizontal setpoint (PX4 gives the position term priority over the feed-forward);
//! the velocity derivative is filtered by a first-order low-pass (PX4: a second-order
//! one). The thrust vector leaves as the acceleration v it gives, ξ̈ = T/m − g e3, so
//! that eq. (9) turns it into (u_t, φ_d, θ_d) exactly as for the paper's law.

use kestrel_common::config::Px4Gains;
use kestrel_common::math::{low_pass_alpha, Vec3};
use kestrel_common::reference::RefPoint;

#[derive(Debug, Clone)]
pub struct Px4PositionController {
    pos_p: Vec3,
    vel_p: Vec3,
    vel_i: Vec3,
    vel_d: Vec3,
    vel_max_xy: f64,
    vel_max_up: f64,
    vel_max_down: f64,
    tilt_max_rad: f64,
    thr_min: f64,
    thr_max: f64,
    /// Normalized thrust that holds the nominal vehicle in hover.
    hover_thrust: f64,
    /// Newtons of thrust per unit of normalized thrust: 4 f_max.
    thrust_scale_n: f64,
    mass_kg: f64,
    gravity_m_s2: f64,
    /// Low-pass coefficient of the velocity derivative per tick, in (0, 1].
    veld_alpha: f64,
    vel_int: Vec3,
    vel_prev: Option<Vec3>,
    vel_dot: Vec3,
}

impl Px4PositionController {
    pub fn new(g: &Px4Gains, mass_kg: f64, gravity_m_s2: f64, f_max_n: f64, dt_s: f64) -> Self {
        let thrust_scale_n = 4.0 * f_max_n;
        Self {
            pos_p: g.pos_p.into(),
            vel_p: g.vel_p_acc.into(),
            vel_i: g.vel_i_acc.into(),
            vel_d: g.vel_d_acc.into(),
            vel_max_xy: g.vel_max_xy_m_s,
            vel_max_up: g.vel_max_up_m_s,
            vel_max_down: g.vel_max_down_m_s,
            tilt_max_rad: g.tilt_max_deg.to_radians(),
            thr_min: g.thr_min,
            thr_max: g.thr_max,
            hover_thrust: mass_kg * gravity_m_s2 / thrust_scale_n,
            thrust_scale_n,
            mass_kg,
            gravity_m_s2,
            veld_alpha: low_pass_alpha(g.vel_d_lp_hz, dt_s),
            vel_int: Vec3::zeros(),
            vel_prev: None,
            vel_dot: Vec3::zeros(),
        }
    }

    /// The hover thrust, normalized.
    pub fn hover_thrust(&self) -> f64 {
        self.hover_thrust
    }

    /// One tick: the acceleration v the limited thrust vector gives (m/s², z up).
    pub fn step(&mut self, pos: &Vec3, vel: &Vec3, r: &RefPoint, dt_s: f64) -> Vec3 {
        let thr = self.thrust_vector(pos, vel, r, dt_s);
        thr * (self.thrust_scale_n / self.mass_kg) - Vec3::new(0.0, 0.0, self.gravity_m_s2)
    }

    /// The normalized thrust vector (z up) of `_positionControl` and `_velocityControl`.
    pub fn thrust_vector(&mut self, pos: &Vec3, vel: &Vec3, r: &RefPoint, dt_s: f64) -> Vec3 {
        // _positionControl: P on position, the reference velocity fed forward.
        let mut vel_sp = r.vel + (r.pos - pos).component_mul(&self.pos_p);
        let xy = vel_sp.x.hypot(vel_sp.y);
        if xy > self.vel_max_xy {
            vel_sp.x *= self.vel_max_xy / xy;
            vel_sp.y *= self.vel_max_xy / xy;
        }
        vel_sp.z = vel_sp.z.clamp(-self.vel_max_down, self.vel_max_up);

        // The measured acceleration, for the D term: the velocity differenced, low-passed.
        if let Some(prev) = self.vel_prev {
            let raw = (vel - prev) / dt_s;
            self.vel_dot += (raw - self.vel_dot) * self.veld_alpha;
        }
        self.vel_prev = Some(*vel);

        // _velocityControl: PID on velocity, the reference acceleration fed forward.
        let mut vel_err = vel_sp - vel;
        let acc_sp = r.acc + vel_err.component_mul(&self.vel_p) + self.vel_int - self.vel_dot.component_mul(&self.vel_d);
        let (mut thr, at_min) = self.acceleration_control(&acc_sp);

        // Vertical anti-windup: no integration that drives a saturated thrust further.
        if (at_min && vel_err.z <= 0.0) || (thr.z >= self.thr_max && vel_err.z >= 0.0) {
            vel_err.z = 0.0;
        }
        thr.z = thr.z.min(self.thr_max);
        // What is left of the thrust budget goes to the horizontal (vertical priority).
        let xy_max = (self.thr_max * self.thr_max - thr.z * thr.z).max(0.0).sqrt();
        let xy = thr.x.hypot(thr.y);
        if xy > xy_max {
            thr.x *= xy_max / xy;
            thr.y *= xy_max / xy;
        }
        // Horizontal tracking anti-windup (Rundqwist 1990, as PX4): the integrator
        // unwinds by what the limits cut from the acceleration asked for.
        let scale = self.gravity_m_s2 / self.hover_thrust;
        let (ax, ay) = (acc_sp.x, acc_sp.y);
        let (px, py) = (thr.x * scale, thr.y * scale);
        let (lx, ly) = if ax * ax + ay * ay > px * px + py * py { (px, py) } else { (ax, ay) };
        let arw = 2.0 / self.vel_p.x;
        vel_err.x -= arw * (ax - lx);
        vel_err.y -= arw * (ay - ly);
        self.vel_int += vel_err.component_mul(&self.vel_i) * dt_s;
        thr
    }

    /// `_accelerationControl`: the thrust direction from the horizontal acceleration
    /// and g, tilt-limited; its size from the vertical one through the hover thrust,
    /// at least MPC_THR_MIN (so the thrust never turns the vehicle over). Also whether
    /// that minimum bound.
    fn acceleration_control(&self, acc_sp: &Vec3) -> (Vec3, bool) {
        let g = self.gravity_m_s2;
        let mut body_z = Vec3::new(acc_sp.x, acc_sp.y, g).normalize();
        limit_tilt(&mut body_z, self.tilt_max_rad);
        let collective = (acc_sp.z * (self.hover_thrust / g) + self.hover_thrust) / body_z.z;
        (body_z * collective.max(self.thr_min), collective <= self.thr_min)
    }
}

/// `ControlMath::limitTilt`: turn the unit vector `body_z` toward the vertical until it
/// is within `max_rad` of it.
pub fn limit_tilt(body_z: &mut Vec3, max_rad: f64) {
    let up = Vec3::z();
    let dot = body_z.dot(&up).clamp(-1.0, 1.0);
    if dot.acos() <= max_rad {
        return;
    }
    let mut rejection = *body_z - up * dot;
    if rejection.norm_squared() < 1e-12 {
        rejection = Vec3::x();
    }
    *body_z = up * max_rad.cos() + rejection.normalize() * max_rad.sin();
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.002;

    fn law() -> Px4PositionController {
        Px4PositionController::new(&Px4Gains::default(), 1.0, 9.8, 8.0, DT)
    }

    fn hold(pos: [f64; 3]) -> RefPoint {
        RefPoint { pos: pos.into(), vel: Vec3::zeros(), acc: Vec3::zeros(), yaw_rad: 0.0 }
    }

    #[test]
    fn on_the_reference_it_asks_for_the_reference_acceleration_at_hover_thrust() {
        let mut c = law();
        assert!((c.hover_thrust() - 9.8 / 32.0).abs() < 1e-15);
        let thr = c.thrust_vector(&Vec3::new(0.0, 0.0, 1.0), &Vec3::zeros(), &hold([0.0, 0.0, 1.0]), DT);
        assert!((thr - Vec3::new(0.0, 0.0, c.hover_thrust())).norm() < 1e-12, "{thr}");
        let r = RefPoint { acc: Vec3::new(0.3, -0.2, 0.1), ..hold([0.0, 0.0, 1.0]) };
        let v = law().step(&Vec3::new(0.0, 0.0, 1.0), &Vec3::zeros(), &r, DT);
        // The collective, projected, carries the vertical acceleration exactly; the
        // direction, built on standard gravity, the horizontal one × (1 + a_z/g), as
        // PX4's `_accelerationControl` does.
        let want = Vec3::new(0.3 * (1.0 + 0.1 / 9.8), -0.2 * (1.0 + 0.1 / 9.8), 0.1);
        assert!((v - want).norm() < 1e-12, "{v}");
    }

    #[test]
    fn the_tilt_and_the_thrust_stay_within_their_limits() {
        let g = Px4Gains::default();
        let mut c = law();
        // Far off, in every direction: the setpoint saturates.
        for (pos, vel) in [([50.0, 0.0, 1.0], [0.0; 3]), ([-30.0, 40.0, 20.0], [3.0, -2.0, 5.0]), ([0.0, 0.0, -40.0], [0.0, 0.0, -6.0])] {
            for _ in 0..500 {
                let thr = c.thrust_vector(&pos.into(), &vel.into(), &hold([0.0, 0.0, 1.0]), DT);
                let tilt = thr.z.atan2(thr.x.hypot(thr.y));
                assert!(std::f64::consts::FRAC_PI_2 - tilt <= g.tilt_max_deg.to_radians() + 1e-9, "tilt {thr}");
                let floor = g.thr_min * g.tilt_max_deg.to_radians().cos();
                assert!(thr.z >= floor - 1e-12 && thr.norm() <= g.thr_max + 1e-12, "thrust {thr}");
            }
        }
    }

    /// A point mass: ξ̈ = T/m_true − g e3, the law knowing the nominal 1 kg.
    fn fly(c: &mut Px4PositionController, m_true: f64, steps: usize) -> Vec3 {
        let (mut x, mut v) = (Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        for _ in 0..steps {
            let thr = c.thrust_vector(&x, &v, &hold([1.0, -0.5, 1.5]), DT) * 32.0;
            let a = thr / m_true - Vec3::new(0.0, 0.0, 9.8);
            v += a * DT;
            x += v * DT;
        }
        x
    }

    #[test]
    fn the_velocity_integrator_removes_a_mass_error_that_no_integrator_would_leave() {
        // 20 % heavier than the law assumes: the integral carries the extra thrust.
        let x = fly(&mut law(), 1.2, 30_000);
        assert!((x - Vec3::new(1.0, -0.5, 1.5)).norm() < 1e-3, "{x}");
        let mut no_i = Px4PositionController::new(&Px4Gains { vel_i_acc: [0.0; 3], ..Px4Gains::default() }, 1.0, 9.8, 8.0, DT);
        let x = fly(&mut no_i, 1.2, 30_000);
        // Without it, z sags by Δm g / (m k_p k_v) = 0.2 · 9.8 / (1 · 1 · 4) = 0.49 m.
        assert!(x.z < 1.3, "{x}");
    }

    #[test]
    fn limit_tilt_turns_a_vector_to_the_limit_and_leaves_one_within_it() {
        let mut v = Vec3::new(1.0, 1.0, 0.2).normalize();
        limit_tilt(&mut v, 0.5);
        assert!((v.z.acos() - 0.5).abs() < 1e-12 && (v.x - v.y).abs() < 1e-12 && (v.norm() - 1.0).abs() < 1e-12);
        let mut w = Vec3::new(0.1, 0.0, 1.0).normalize();
        let before = w;
        limit_tilt(&mut w, 0.5);
        assert_eq!(w, before);
    }
}
