//! The position controller: the reference generator (`kestrel_common::reference`),
//! the I&I adaptive outer loop (or Case 2's PD) and eq. (9), composed into one pure step
//! nav/position[k] → ctrl/attitude_setpoint[k].

#![forbid(unsafe_code)]

pub mod ii;
pub mod thrust;
pub mod task;

use ii::{IiPositionController, OuterOutput, PdPositionController};
use kestrel_common::config::{Config, ControllerKind};
use kestrel_common::math::{arr3, v3};
use kestrel_common::samples::{status, AttitudeSetpoint, NavPosition};
use kestrel_common::reference::ReferenceGenerator;

#[derive(Debug, Clone)]
enum OuterLaw {
    Ii(IiPositionController),
    Pd(PdPositionController),
}

/// What the position service runs each tick.
#[derive(Debug, Clone)]
pub struct PositionLoop {
    law: OuterLaw,
    reference: ReferenceGenerator,
    mass_kg: f64,
    gravity_m_s2: f64,
    dt_s: f64,
}

impl PositionLoop {
    pub fn from_config(cfg: &Config) -> Self {
        let law = match cfg.controller {
            ControllerKind::RiseIi => OuterLaw::Ii(IiPositionController::new(&cfg.position, cfg.vehicle.mass_kg)),
            ControllerKind::Pd => {
                let g = cfg.pd_resolved();
                OuterLaw::Pd(PdPositionController::new(g.k_p, g.k_d))
            }
        };
        Self {
            law,
            reference: ReferenceGenerator::from_config(&cfg.reference),
            mass_kg: cfg.vehicle.mass_kg,
            gravity_m_s2: cfg.vehicle.gravity_m_s2,
            dt_s: cfg.run.dt_s,
        }
    }

    pub fn reference(&self) -> &ReferenceGenerator {
        &self.reference
    }

    pub fn step(&mut self, nav: &NavPosition) -> AttitudeSetpoint {
        let r = self.reference.at(nav.header.t_s());
        let (pos, vel) = (v3(nav.pos_m), v3(nav.vel_m_s));
        let out: OuterOutput = match &mut self.law {
            OuterLaw::Ii(c) => c.step(&pos, &vel, &r, self.dt_s),
            OuterLaw::Pd(c) => c.step(&pos, &vel, &r),
        };
        let (u_t, phi_d, theta_d) = thrust::thrust_and_attitude(&out.v, r.yaw_rad, self.mass_kg, self.gravity_m_s2);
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
        }
    }
}
