//! The attitude controller: command filter, RISE (or Case 2's PD, or for comparison
//! the inner half of PX4's cascade or of the geometric SE(3) law) and the mixer,
//! composed into one pure step imu/sample[k] + setpoint[k] → ctrl/actuator[k].

#![forbid(unsafe_code)]

pub mod command_filter;
pub mod geometric;
pub mod mixer;
pub mod motors;
pub mod px4;
pub mod rise;
pub mod task;

use geometric::GeometricAttitudeController;
use px4::Px4AttitudeController;

use command_filter::CommandFilter;
use kestrel_common::config::{Config, ControllerKind};
use kestrel_common::math::{arr3, v3};
use kestrel_common::samples::{status, ActuatorCommand, AttitudeSetpoint, ImuSample};
use mixer::Mixer;
use rise::{PdAttitudeController, RiseAttitudeController};

#[derive(Debug, Clone)]
enum InnerLaw {
    Rise(RiseAttitudeController),
    Pd(PdAttitudeController),
    Px4(Px4AttitudeController),
    Geometric(GeometricAttitudeController),
}

#[derive(Debug, Clone)]
pub struct AttitudeLoop {
    filter: CommandFilter,
    law: InnerLaw,
    mixer: Mixer,
    dt_s: f64,
    /// The mixer clipped the last command (the PX4 rate integrator's anti-windup).
    saturated: bool,
}

impl AttitudeLoop {
    pub fn from_config(cfg: &Config) -> Self {
        let law = match cfg.controller {
            ControllerKind::RiseIi => InnerLaw::Rise(RiseAttitudeController::new(&cfg.attitude)),
            ControllerKind::Pd => {
                let g = cfg.pd_resolved();
                InnerLaw::Pd(PdAttitudeController::new(g.k_p_eta, g.k_d_eta))
            }
            ControllerKind::Px4Cascade => InnerLaw::Px4(Px4AttitudeController::new(&cfg.px4, cfg.vehicle.f_max_n, cfg.run.dt_s)),
            ControllerKind::Geometric => {
                let v = &cfg.vehicle;
                InnerLaw::Geometric(GeometricAttitudeController::new(&cfg.geometric, v.inertia_kg_m2, v.arm_m, v.yaw_moment_m))
            }
        };
        Self {
            filter: CommandFilter::new(cfg.attitude.filter_omega_rad_s, cfg.attitude.filter_zeta),
            law,
            mixer: Mixer::new(cfg.vehicle.f_min_n, cfg.vehicle.f_max_n, cfg.vehicle.k_f),
            dt_s: cfg.run.dt_s,
            saturated: false,
        }
    }

    pub fn step(&mut self, imu: &ImuSample, sp: &AttitudeSetpoint) -> ActuatorCommand {
        let dt = self.dt_s;
        let (eta_d, eta_d_rate) = self.filter.step(&v3(sp.eta_d_rad), dt);
        let (eta, rate) = (v3(imu.eta_rad), v3(imu.eta_rate_rad_s));
        let mut thrust_n = sp.thrust_n;
        let tau = match &mut self.law {
            InnerLaw::Rise(c) => c.step(&eta, &rate, &eta_d, &eta_d_rate, dt),
            InnerLaw::Pd(c) => c.step(&eta, &rate, &eta_d, &eta_d_rate),
            InnerLaw::Px4(c) => c.step(&eta, &rate, &eta_d, &eta_d_rate, self.saturated, dt),
            InnerLaw::Geometric(c) => {
                let out = c.step(&eta, &rate, &eta_d, &eta_d_rate, sp.thrust_n, dt);
                thrust_n = out.thrust_n;
                out.tau
            }
        };
        let m = self.mixer.mix(thrust_n, &[tau.x, tau.y, tau.z]);
        self.saturated = m.saturated;
        ActuatorCommand {
            header: imu.header,
            status: status::VALID | if m.saturated { status::SATURATED } else { 0 },
            reserved: 0,
            thrust_n: m.wrench[0],
            tau_n: [m.wrench[1], m.wrench[2], m.wrench[3]],
            motor_force_n: m.motor_force_n,
            motor_speed_rad_s: m.motor_speed_rad_s,
            eta_d_rad: arr3(&eta_d),
            eta_d_rate_rad_s: arr3(&eta_d_rate),
            // What the command was decided on is the task's to say (it counts the arrivals).
            ..Default::default()
        }
    }
}
