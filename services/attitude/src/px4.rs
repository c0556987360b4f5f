//! `controller = "px4_cascade"`, inner half: the structure of PX4's multicopter
//! attitude and rate controllers.
//!
//! - Attitude (PX4-Autopilot `src/modules/mc_att_control/AttitudeControl/
//!   AttitudeControl.cpp`, `update`): a quaternion P loop (MC_ROLL_P, MC_PITCH_P,
//!   MC_YAW_P) on the reduced attitude, the yaw error weighted down (MC_YAW_WEIGHT) so
//!   that the thrust axis is corrected first, to a body rate setpoint with the
//!   setpoint's own rate fed forward, limited (MC_*RATE_MAX).
//! - Rate (`src/lib/rate_control/rate_control.cpp`, `update`, `updateIntegral`): PID
//!   on the body rates with feed-forward, u = P e + I − D ω̇ + FF ω_sp (MC_*RATE_P, _I,
//!   _D, _FF), the D term on the filtered measured angular acceleration
//!   (IMU_DGYRO_CUTOFF), the integrator limited (MC_*R_INT_LIM), reduced for large
//!   errors (PX4's i_factor) and stopped from winding further into a saturation.
//!
//! u is PX4's normalized torque; the mixer's τ of eq. (2) is u · 2 f_max, the torque
//! of two motors at full lift against two at none (PX4's normalized roll, pitch and
//! yaw scale). Where Kestrel departs from PX4: the setpoint's rate is the command
//! filter's (it plays PX4's attitude reference model); the mixer reports saturation
//! as one flag, not per axis and sign, so while it is set every axis's integrator may
//! only shrink; the angular acceleration is low-passed to first order (PX4: second).
//! The body rates are the kinematic ones of the IMU's η, η̇ (ZYX): what a gyro reads.

use kestrel_common::config::Px4Gains;
use kestrel_common::math::{attitude_zyx, body_rates, low_pass_alpha, Vec3};
use nalgebra::UnitQuaternion;

/// The attitude P loop: attitude error → body rate setpoint.
#[derive(Debug, Clone)]
pub struct Px4AttitudeControl {
    /// P per axis, the yaw gain already divided by the yaw weight (as PX4 does).
    p: Vec3,
    yaw_weight: f64,
    rate_max: Vec3,
    rate_ff: f64,
}

impl Px4AttitudeControl {
    pub fn new(g: &Px4Gains) -> Self {
        let yaw_weight = g.yaw_weight.clamp(0.0, 1.0);
        let mut p: Vec3 = g.att_p.into();
        if yaw_weight > 1e-4 {
            p.z /= yaw_weight;
        }
        let rate_max = Vec3::from(g.rate_max_deg_s).map(f64::to_radians);
        Self { p, yaw_weight, rate_max, rate_ff: g.att_rate_ff }
    }

    /// The body rate setpoint for attitude `q` toward `qd`, with `omega_d` (the
    /// setpoint's body rate, in its own frame) fed forward.
    pub fn update(&self, q: &UnitQuaternion<f64>, qd: &UnitQuaternion<f64>, omega_d: &Vec3) -> Vec3 {
        // The reduced attitude: the shortest turn of the thrust axis onto the desired one.
        let (e_z, e_z_d) = (q * Vec3::z(), qd * Vec3::z());
        let qd_red = match UnitQuaternion::rotation_between(&e_z, &e_z_d) {
            Some(turn) => turn * q,
            // Thrust axes opposite: full attitude control (PX4's corner case).
            None => *qd,
        };
        // The yaw left over, scaled by the weight, and the attitude recombined.
        let mut dyaw = qd_red.inverse() * qd;
        if dyaw.w < 0.0 {
            dyaw = UnitQuaternion::new_unchecked(-dyaw.into_inner());
        }
        let (w, z) = (dyaw.w.clamp(-1.0, 1.0), dyaw.k.clamp(-1.0, 1.0));
        let yw = self.yaw_weight;
        let scaled = nalgebra::Quaternion::new((yw * w.acos()).cos(), 0.0, 0.0, (yw * z.asin()).sin());
        let qd_w = qd_red * UnitQuaternion::new_normalize(scaled);
        // Error quaternion from q to the weighted setpoint; 2 · its imaginary part,
        // on the short way round.
        let mut qe = (q.inverse() * qd_w).into_inner();
        if qe.w < 0.0 {
            qe = -qe;
        }
        let eq = 2.0 * qe.imag();
        let mut rate_sp = eq.component_mul(&self.p);
        // The setpoint's rate, turned into the current body frame, fed forward.
        rate_sp += (q.inverse() * qd) * omega_d * self.rate_ff;
        for i in 0..3 {
            rate_sp[i] = rate_sp[i].clamp(-self.rate_max[i], self.rate_max[i]);
        }
        rate_sp
    }
}

/// The rate PID: body rate setpoint → normalized torque.
#[derive(Debug, Clone)]
pub struct Px4RateControl {
    p: Vec3,
    i: Vec3,
    d: Vec3,
    ff: Vec3,
    int_lim: Vec3,
    /// Low-pass coefficient of the angular acceleration per tick.
    accel_alpha: f64,
    rate_int: Vec3,
    rate_prev: Option<Vec3>,
    accel: Vec3,
}

impl Px4RateControl {
    pub fn new(g: &Px4Gains, dt_s: f64) -> Self {
        Self {
            p: g.rate_p.into(),
            i: g.rate_i.into(),
            d: g.rate_d.into(),
            ff: g.rate_ff.into(),
            int_lim: g.rate_int_lim.into(),
            accel_alpha: low_pass_alpha(g.dgyro_lp_hz, dt_s),
            rate_int: Vec3::zeros(),
            rate_prev: None,
            accel: Vec3::zeros(),
        }
    }

    /// The integrator's state (PX4's rate_ctrl_status *speed_integ).
    pub fn integral(&self) -> Vec3 {
        self.rate_int
    }

    /// One tick; `saturated`: the mixer clipped last tick's command.
    pub fn update(&mut self, rate: &Vec3, rate_sp: &Vec3, saturated: bool, dt_s: f64) -> Vec3 {
        if let Some(prev) = self.rate_prev {
            let raw = (rate - prev) / dt_s;
            self.accel += (raw - self.accel) * self.accel_alpha;
        }
        self.rate_prev = Some(*rate);
        let err = rate_sp - rate;
        let torque = err.component_mul(&self.p) + self.rate_int - self.accel.component_mul(&self.d) + rate_sp.component_mul(&self.ff);
        for k in 0..3 {
            // Saturated: only what unwinds the integrator (PX4 tells the axis and sign).
            if saturated && err[k] * self.rate_int[k] > 0.0 {
                continue;
            }
            // PX4's i_factor: less integration for large errors (400 °/s scale).
            let f = err[k] / 400f64.to_radians();
            let i_factor = (1.0 - f * f).max(0.0);
            let next = self.rate_int[k] + i_factor * self.i[k] * err[k] * dt_s;
            if next.is_finite() {
                self.rate_int[k] = next.clamp(-self.int_lim[k], self.int_lim[k]);
            }
        }
        torque
    }
}

/// Both loops, from the IMU's η, η̇ and the filtered setpoint η_d, η̇_d to the mixer's τ.
#[derive(Debug, Clone)]
pub struct Px4AttitudeController {
    attitude: Px4AttitudeControl,
    rate: Px4RateControl,
    /// τ of eq. (2) per unit of normalized torque: 2 f_max.
    torque_scale_n: f64,
}

impl Px4AttitudeController {
    pub fn new(g: &Px4Gains, f_max_n: f64, dt_s: f64) -> Self {
        Self { attitude: Px4AttitudeControl::new(g), rate: Px4RateControl::new(g, dt_s), torque_scale_n: 2.0 * f_max_n }
    }

    /// τ (eq. (2)'s units, N) for this tick; `saturated`: the mixer clipped the last.
    pub fn step(&mut self, eta: &Vec3, eta_rate: &Vec3, eta_d: &Vec3, eta_d_rate: &Vec3, saturated: bool, dt_s: f64) -> Vec3 {
        let (q, qd) = (attitude_zyx(eta), attitude_zyx(eta_d));
        let rate_sp = self.attitude.update(&q, &qd, &body_rates(eta_d, eta_d_rate));
        let u = self.rate.update(&body_rates(eta, eta_rate), &rate_sp, saturated, dt_s);
        u * self.torque_scale_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.002;

    #[test]
    fn a_tilt_error_turns_roll_and_pitch_and_a_yaw_error_only_yaw_at_its_gain() {
        let g = Px4Gains::default();
        let c = Px4AttitudeControl::new(&g);
        let level = attitude_zyx(&Vec3::zeros());
        // 0.1 rad of roll asked: roll rate P · 2 sin(0.05), nothing on yaw.
        let sp = c.update(&level, &attitude_zyx(&Vec3::new(0.1, 0.0, 0.0)), &Vec3::zeros());
        assert!((sp.x - g.att_p[0] * 2.0 * 0.05f64.sin()).abs() < 1e-12 && sp.y.abs() < 1e-12 && sp.z.abs() < 1e-12, "{sp}");
        // A pure yaw error: weighted down, then the gain divided by the weight, so a
        // small one gets MC_YAW_P · error back.
        let sp = c.update(&level, &attitude_zyx(&Vec3::new(0.0, 0.0, 0.01)), &Vec3::zeros());
        assert!((sp.z - g.att_p[2] * 0.01).abs() < 1e-5 && sp.x.abs() < 1e-12, "{sp}");
        // Tilt and yaw together: the yaw is corrected less than alone, the tilt not.
        let both = c.update(&level, &attitude_zyx(&Vec3::new(0.3, 0.0, 1.0)), &Vec3::zeros());
        let alone = c.update(&level, &attitude_zyx(&Vec3::new(0.0, 0.0, 1.0)), &Vec3::zeros());
        assert!(both.z.abs() <= alone.z.abs() + 1e-12 && both.x.hypot(both.y) > 1.5, "{both} vs {alone}");
        // And every rate within its limit.
        let big = c.update(&level, &attitude_zyx(&Vec3::new(1.2, -1.0, 3.0)), &Vec3::zeros());
        for i in 0..3 {
            assert!(big[i].abs() <= g.rate_max_deg_s[i].to_radians() + 1e-12, "{big}");
        }
    }

    /// One axis of eq. (1)'s rotation, J φ̈ = d + l τ, under the full controller.
    fn fly_roll(c: &mut Px4AttitudeController, d_nm: f64, target: f64, steps: usize) -> (f64, f64) {
        let (j, l) = (0.015, 0.225);
        let (mut x, mut xd) = (0.0, 0.0);
        for _ in 0..steps {
            let tau = c.step(&Vec3::new(x, 0.0, 0.0), &Vec3::new(xd, 0.0, 0.0), &Vec3::new(target, 0.0, 0.0), &Vec3::zeros(), false, DT);
            xd += DT * (d_nm + l * tau.x) / j;
            x += DT * xd;
        }
        (x, xd)
    }

    #[test]
    fn the_cascade_holds_a_roll_step_and_its_integrator_takes_out_a_constant_torque() {
        let g = Px4Gains::default();
        let (x, xd) = fly_roll(&mut Px4AttitudeController::new(&g, 8.0, DT), 0.0, 0.2, 2_000);
        assert!((x - 0.2).abs() < 1e-3 && xd.abs() < 1e-2, "after 4 s: {x}, {xd}");
        // 0.02 N·m pushing: with I the error goes; without, P alone leaves some.
        let mut with_i = Px4AttitudeController::new(&g, 8.0, DT);
        let (x, _) = fly_roll(&mut with_i, 0.02, 0.0, 15_000);
        assert!(x.abs() < 1e-4, "with I: {x}");
        assert!(with_i.rate.integral().x < 0.0, "the integrator carries the push");
        let mut no_i = Px4AttitudeController::new(&Px4Gains { rate_i: [0.0; 3], ..g.clone() }, 8.0, DT);
        let (x, _) = fly_roll(&mut no_i, 0.02, 0.0, 15_000);
        assert!(x.abs() > 1e-3, "without I: {x}");
    }

    #[test]
    fn a_saturated_mixer_lets_the_integrator_only_unwind() {
        let g = Px4Gains::default();
        let mut r = Px4RateControl::new(&g, DT);
        for _ in 0..100 {
            r.update(&Vec3::zeros(), &Vec3::new(1.0, 0.0, 0.0), false, DT);
        }
        let wound = r.integral().x;
        assert!(wound > 0.0);
        for _ in 0..100 {
            r.update(&Vec3::zeros(), &Vec3::new(1.0, 0.0, 0.0), true, DT);
        }
        assert_eq!(r.integral().x, wound, "no further into the saturation");
        r.update(&Vec3::zeros(), &Vec3::new(-1.0, 0.0, 0.0), true, DT);
        assert!(r.integral().x < wound, "but back out of it");
        for _ in 0..100_000 {
            r.update(&Vec3::zeros(), &Vec3::new(1.0, 0.0, 0.0), false, DT);
        }
        assert_eq!(r.integral().x, g.rate_int_lim[0], "and never past its limit");
    }
}
