//! The position controller: the reference generator (`kestrel_common::reference`),
//! the I&I adaptive outer loop (or Case 2's PD, or for comparison the outer half of
//! PX4's cascade or of the geometric SE(3) law) and eq. (9), composed into one pure
//! step nav/position[k] → ctrl/attitude_setpoint[k].

#![forbid(unsafe_code)]

pub mod geometric;
pub mod ii;
pub mod px4;
pub mod thrust;
pub mod task;

use geometric::GeometricPositionController;
use px4::Px4PositionController;

use ii::{IiPositionController, OuterOutput, PdPositionController};
use kestrel_common::config::{ArmingMode, Config, ControllerKind};
use kestrel_common::math::{arr3, v3};
use kestrel_common::samples::{status, AttitudeSetpoint, NavPosition};
use kestrel_common::reference::{FlightClock, ReferenceGenerator};

#[derive(Debug, Clone)]
enum OuterLaw {
    Ii(IiPositionController),
    Pd(PdPositionController),
    Px4(Px4PositionController),
    Geometric(GeometricPositionController),
}

/// What the position service runs each tick.
#[derive(Debug, Clone)]
pub struct PositionLoop {
    law: OuterLaw,
    /// The law as at the start: each arming starts it afresh from here.
    law_at_start: OuterLaw,
    reference: ReferenceGenerator,
    clock: FlightClock,
    dt_ns: u64,
    mass_kg: f64,
    gravity_m_s2: f64,
    dt_s: f64,
}

impl PositionLoop {
    pub fn from_config(cfg: &Config) -> Self {
        let law = match cfg.controller {
            ControllerKind::RiseIi => OuterLaw::Ii(IiPositionController::new(&cfg.position, cfg.vehicle.mass_kg).with_gravity(cfg.vehicle.gravity_m_s2)),
            ControllerKind::Pd => {
                let g = cfg.pd_resolved();
                OuterLaw::Pd(PdPositionController::new(g.k_p, g.k_d))
            }
            ControllerKind::Px4Cascade => {
                let v = &cfg.vehicle;
                OuterLaw::Px4(Px4PositionController::new(&cfg.px4, v.mass_kg, v.gravity_m_s2, v.f_max_n, cfg.run.dt_s))
            }
            ControllerKind::Geometric => OuterLaw::Geometric(GeometricPositionController::new(&cfg.geometric, cfg.vehicle.mass_kg)),
        };
        Self {
            law_at_start: law.clone(),
            law,
            reference: ReferenceGenerator::from_config(&cfg.reference),
            clock: FlightClock::new(cfg.motors.arming() == ArmingMode::AtStart),
            dt_ns: cfg.dt_ns(),
            mass_kg: cfg.vehicle.mass_kg,
            gravity_m_s2: cfg.vehicle.gravity_m_s2,
            dt_s: cfg.run.dt_s,
        }
    }

    pub fn reference(&self) -> &ReferenceGenerator {
        &self.reference
    }

    pub fn step(&mut self, nav: &NavPosition) -> AttitudeSetpoint {
        // Beyond the paper (arming by command only): the reference runs on the
        // flight's clock, and nothing integrated on the ground carries into a flight,
        // as in the attitude loop. nav[k] shows the command of tick k−1, the flight's
        // first when it is the first armed one.
        let stopped = nav.status & status::DISARMED != 0;
        if self.clock.observe(stopped, nav.header.stamp_ns.saturating_sub(self.dt_ns)) {
            self.law = self.law_at_start.clone();
        }
        let r = self.reference.at(self.clock.t_s(nav.header.stamp_ns));
        let (pos, vel) = (v3(nav.pos_m), v3(nav.vel_m_s));
        let out: OuterOutput = match &mut self.law {
            OuterLaw::Ii(c) => c.step(&pos, &vel, &r, self.dt_s),
            OuterLaw::Pd(c) => c.step(&pos, &vel, &r),
            OuterLaw::Px4(c) => OuterOutput::of_v(c.step(&pos, &vel, &r, self.dt_s)),
            OuterLaw::Geometric(c) => OuterOutput::of_v(c.step(&pos, &vel, &r)),
        };
        // Beyond the paper (`position.estimate_mass`): eq. (9) with m̂.
        let mass_kg = out.mass_kg.unwrap_or(self.mass_kg);
        let (u_t, phi_d, theta_d) = thrust::thrust_and_attitude(&out.v, r.yaw_rad, mass_kg, self.gravity_m_s2);
        AttitudeSetpoint {
            header: nav.header,
            status: status::VALID,
            reserved: 0,
            thrust_n: u_t,
            eta_d_rad: [phi_d, theta_d, r.yaw_rad],
            xi_d_m: arr3(&r.pos),
            xi_d_dot_m_s: arr3(&r.vel),
            xi_d_ddot_m_s2: arr3(&r.acc),
            v_m_s2: arr3(&out.v),
            s_hat: arr3(&out.s_hat),
            beta: arr3(&out.beta),
            // What it was computed from is the task's to say (it counts the arrivals).
            nav_in: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::config::Mode;
    use kestrel_common::samples::Header;

    fn cfg(arming: &str) -> Config {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        let src = std::fs::read_to_string(&p).unwrap() + &format!("\n[motors]\narming = \"{arming}\"\n");
        Config::parse_in_mode(&src, &p, Some(Mode::Realtime)).unwrap()
    }

    /// Tick k's nav/position: `pos_m`, the motors stopped over the last tick or not.
    fn nav(k: u64, pos_m: [f64; 3], stopped: bool) -> NavPosition {
        let s = if stopped { status::VALID | status::DISARMED } else { status::VALID };
        NavPosition { header: Header::at_tick(k, 2_000_000), status: s, pos_m, ..Default::default() }
    }

    #[test]
    fn on_the_ground_the_reference_waits_and_each_arming_starts_a_fresh_flight() {
        let c = cfg("command");
        let mut lp = PositionLoop::from_config(&c);
        let start = lp.reference().at(0.0);
        // Disarmed on the ground: the reference holds its start, whatever the tick.
        for k in 0..600 {
            let sp = lp.step(&nav(k, [0.0; 3], true));
            assert_eq!(sp.xi_d_m, arr3(&start.pos), "tick {k}");
        }
        // Armed at tick 600 (nav 601 is the first to show it): from there the loop
        // is a fresh loop started at tick 0, sample for sample.
        let mut fresh = PositionLoop::from_config(&cfg("at_start"));
        let flown = |k: u64| [0.01 * k as f64, -0.002 * k as f64, 0.001 * k as f64];
        assert_eq!(lp.step(&nav(600, [0.0; 3], true)).xi_d_m, arr3(&start.pos));
        fresh.step(&nav(0, [0.0; 3], false));
        for j in 1..400 {
            let a = lp.step(&nav(600 + j, flown(j), false));
            let b = fresh.step(&nav(j, flown(j), false));
            assert_eq!(AttitudeSetpoint { header: b.header, ..a }, b, "flight tick {j}");
        }
        // Disarmed mid-air, then armed again: what the estimator gathered before is
        // gone, and the path starts again from its beginning.
        for k in 1000..1500 {
            lp.step(&nav(k, [0.3, 0.0, 0.0], true));
        }
        let mut fresh = PositionLoop::from_config(&cfg("at_start"));
        fresh.step(&nav(0, [0.0; 3], false));
        lp.step(&nav(1500, [0.0; 3], true));
        for j in 1..100 {
            let a = lp.step(&nav(1500 + j, flown(j), false));
            let b = fresh.step(&nav(j, flown(j), false));
            assert_eq!(AttitudeSetpoint { header: b.header, ..a }, b, "second flight tick {j}");
        }
    }

    #[test]
    fn armed_at_the_start_the_reference_runs_on_the_runs_clock() {
        let mut lp = PositionLoop::from_config(&cfg("at_start"));
        let r = lp.reference().clone();
        for k in [0u64, 1, 2500, 9999] {
            let sp = lp.step(&nav(k, [0.0; 3], false));
            assert_eq!(sp.xi_d_m, arr3(&r.at(Header::at_tick(k, 2_000_000).t_s()).pos), "tick {k}");
        }
    }
}
