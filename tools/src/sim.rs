//! The single-process simulator: the five services' own tasks — the very values
//! `kestrel up` runs — wired to one process's bus ([`LocalBus`]) and driven in
//! lockstep by one loop, with the tick semantics of docs/design.md §3:
//! state[k] out → IMU and both controllers → actuator[k] → plant integrates
//! [t_k, t_k+1] with it. The logger's task (without a file) joins the run's metrics,
//! as it does in `kestrel up`.

use crate::summary::RunSummary;
use kestrel_attitude::motors::MotorStage;
use kestrel_attitude::task::AttitudeTask;
use kestrel_common::config::{ArmingMode, Config, MotorOutput, PlantMode, RigBackend};
use kestrel_common::samples::{ActuatorCommand, AttitudeSetpoint, ImuSample, NavPosition, PlantTruth, RigState, ServiceKind};
use kestrel_common::topology;
use kestrel_logger::task::LoggerTask;
use kestrel_plant::task::PlantTask;
use kestrel_plant::PlantOutputs;
use kestrel_position::task::PositionTask;
use kestrel_rig::task::RigTask;
use kestrel_runtime::local::{LocalBus, LocalSub};
use kestrel_runtime::task::{Task, Wired};

/// One process has no serial device: a HILS scenario (`rig.backend = "xsens"`,
/// `plant.mode = "hils"`) flies all emulated in `kestrel sim` and `kestrel sweep`.
/// Returns whether it changed the scenario.
pub fn all_emulated(cfg: &mut Config) -> bool {
    if cfg.xsens() || cfg.plant.mode == PlantMode::Hils {
        cfg.rig.backend = RigBackend::Emulated;
        cfg.plant.mode = PlantMode::Emulated;
        return true;
    }
    false
}

/// The scenario as one process flies it: all emulated, the motors emulated and armed
/// from tick 0 (no one is there to arm them), and no `[[fault]]`s (they act in
/// `kestrel up`, where the services are processes to pause, kill and starve).
fn one_process(cfg: &Config) -> Config {
    let mut c = cfg.clone();
    all_emulated(&mut c);
    c.motors.output = MotorOutput::Emulated;
    c.motors.arming = Some(ArmingMode::AtStart);
    c.fault.clear();
    c
}

/// Everything published in one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickSamples {
    pub plant: PlantOutputs,
    pub imu: ImuSample,
    pub setpoint: AttitudeSetpoint,
    pub actuator: ActuatorCommand,
}

/// What a tick published, read off the bus as an observer would.
struct Taps {
    rig: LocalSub<RigState>,
    nav: LocalSub<NavPosition>,
    truth: LocalSub<PlantTruth>,
    imu: LocalSub<ImuSample>,
    setpoint: LocalSub<AttitudeSetpoint>,
    actuator: LocalSub<ActuatorCommand>,
}

pub struct Simulation {
    pub rig: Wired<RigTask>,
    pub position: Wired<PositionTask>,
    pub attitude: Wired<AttitudeTask>,
    pub plant: Wired<PlantTask>,
    pub logger: Wired<LoggerTask>,
    /// For [`Simulation::tick`]'s caller; [`Simulation::run`] reads none.
    taps: Option<Taps>,
}

/// A task on the local bus: its routing is the topology table's, checked as the
/// services' is (a table that does not route a task's inputs is a bug, not an input).
pub(crate) fn wire<T: Task>(bus: &LocalBus, kind: ServiceKind, cfg: &Config, task: T) -> Wired<T> {
    Wired::new(bus, kind, cfg, task).unwrap_or_else(|e| panic!("{}: {e}", kind.name()))
}

impl Simulation {
    /// The simulation of `cfg`, whose [`Simulation::tick`] returns what each tick
    /// published.
    pub fn new(cfg: &Config) -> Self {
        Self::build(cfg, true)
    }

    fn build(cfg: &Config, tapped: bool) -> Self {
        let cfg = &one_process(cfg);
        let bus = LocalBus::new();
        let motors = MotorStage::emulated(cfg).expect("a loaded config has a valid motor curve");
        let taps = tapped.then(|| Taps {
            rig: bus.subscriber(topology::RIG_STATE),
            nav: bus.subscriber(topology::NAV_POSITION),
            truth: bus.subscriber(topology::PLANT_TRUTH),
            imu: bus.subscriber(topology::IMU_SAMPLE),
            setpoint: bus.subscriber(topology::ATTITUDE_SETPOINT),
            actuator: bus.subscriber(topology::ACTUATOR),
        });
        let mut sim = Self {
            rig: wire(&bus, ServiceKind::Rig, cfg, RigTask::from_config(cfg)),
            position: wire(&bus, ServiceKind::Position, cfg, PositionTask::from_config(cfg)),
            attitude: wire(&bus, ServiceKind::Attitude, cfg, AttitudeTask::from_config(cfg, motors)),
            plant: wire(&bus, ServiceKind::Plant, cfg, PlantTask::from_config(cfg)),
            logger: wire(&bus, ServiceKind::Logger, cfg, LoggerTask::without_file(cfg)),
            taps,
        };
        // The consumers first, as the launcher starts them; the plant's start sends
        // state[0].
        sim.logger.start();
        sim.rig.start();
        sim.position.start();
        sim.attitude.start();
        sim.plant.start();
        sim
    }

    /// One tick and what it published; allocation-free.
    pub fn tick(&mut self) -> TickSamples {
        let t = self.taps.as_ref().expect("Simulation::new taps the bus");
        let (rig, nav) = (t.rig.latest().unwrap_or_default(), t.nav.latest().unwrap_or_default());
        self.step();
        let t = self.taps.as_ref().expect("Simulation::new taps the bus");
        // The tick's truth goes out with the decision on its actuator, in the step.
        let plant = PlantOutputs { rig, nav, truth: t.truth.latest().unwrap_or_default() };
        TickSamples { plant, imu: t.imu.latest().unwrap_or_default(), setpoint: t.setpoint.latest().unwrap_or_default(), actuator: t.actuator.latest().unwrap_or_default() }
    }

    /// One tick: every task, in the chain's order, takes what is queued for it (the
    /// plant ends it by integrating and sending the next state).
    #[inline]
    fn step(&mut self) {
        self.rig.drain();
        self.position.drain();
        self.attitude.drain();
        self.plant.drain();
        self.logger.drain();
    }

    /// The plant flew its last tick.
    pub fn done(&self) -> bool {
        self.plant.end().is_some()
    }

    /// Run at most `steps` ticks, stopping early if a state goes non-finite.
    pub fn run(cfg: &Config, steps: u64) -> RunSummary {
        let mut sim = Simulation::build(cfg, false);
        let t0 = std::time::Instant::now();
        for _ in 0..steps {
            if sim.done() {
                break;
            }
            sim.step();
            if !sim.logger.task().finite() {
                break;
            }
        }
        let wall_s = t0.elapsed().as_secs_f64();
        let plant = sim.plant.finish();
        let logger = sim.logger.finish();
        let mut s = RunSummary::from_parts(cfg, "sim", plant.steps, logger.errors, logger.case3, logger.finite, plant.state_hash, wall_s, logger.s_hat_final);
        s.effort = Some(logger.effort);
        s
    }
}
