//! The single-process simulator: the very step types the services run, composed in
//! one deterministic loop with the tick semantics of docs/design.md §3:
//! state[k] out → IMU and both controllers → actuator[k] → plant integrates
//! [t_k, t_k+1] with it.

use crate::summary::RunSummary;
use kestrel_common::metrics::Metrics;
use kestrel_attitude::AttitudeLoop;
use kestrel_common::config::Config;
use kestrel_common::samples::{ActuatorCommand, AttitudeSetpoint, ImuSample};
use kestrel_plant::{PlantEmulator, PlantOutputs};
use kestrel_position::PositionLoop;
use kestrel_rig::EmulatedImu;

/// One process has no serial device: a HILS scenario (`rig.backend = "xsens"`,
/// `plant.mode = "hils"`) flies all emulated in `kestrel sim` and `kestrel sweep`.
/// Returns whether it changed the scenario.
pub fn all_emulated(cfg: &mut Config) -> bool {
    if cfg.xsens() || cfg.plant.mode == kestrel_common::config::PlantMode::Hils {
        cfg.rig.backend = kestrel_common::config::RigBackend::Emulated;
        cfg.plant.mode = kestrel_common::config::PlantMode::Emulated;
        return true;
    }
    false
}

/// Everything published in one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickSamples {
    pub plant: PlantOutputs,
    pub imu: ImuSample,
    pub setpoint: AttitudeSetpoint,
    pub actuator: ActuatorCommand,
}

pub struct Simulation {
    pub plant: PlantEmulator,
    pub imu: EmulatedImu,
    pub position: PositionLoop,
    pub attitude: AttitudeLoop,
    pub metrics: Metrics,
}

impl Simulation {
    pub fn new(cfg: &Config) -> Self {
        Self {
            plant: PlantEmulator::from_config(cfg),
            imu: EmulatedImu::from_config(cfg),
            position: PositionLoop::from_config(cfg),
            attitude: AttitudeLoop::from_config(cfg),
            metrics: Metrics::new(cfg),
        }
    }

    /// One tick; allocation-free.
    #[inline]
    pub fn tick(&mut self) -> TickSamples {
        let plant = self.plant.publish();
        let imu = self.imu.step(&plant.rig);
        let setpoint = self.position.step(&plant.nav);
        let actuator = self.attitude.step(&imu, &setpoint);
        self.plant.apply(&actuator);
        self.metrics.update(&plant.truth, &setpoint, &actuator);
        TickSamples { plant, imu, setpoint, actuator }
    }

    /// Run `steps` ticks (stopping early if the state goes non-finite).
    pub fn run(cfg: &Config, steps: u64) -> RunSummary {
        let mut sim = Simulation::new(cfg);
        let t0 = std::time::Instant::now();
        let mut last = TickSamples::default();
        for _ in 0..steps {
            last = sim.tick();
            if !sim.metrics.finite() {
                break;
            }
        }
        let wall_s = t0.elapsed().as_secs_f64();
        let m = &sim.metrics;
        RunSummary::from_parts(
            cfg,
            "sim",
            sim.plant.tick(),
            m.errors(),
            m.case3(),
            m.finite(),
            sim.plant.state_hash(),
            wall_s,
            last.setpoint.s_hat,
        )
    }
}
