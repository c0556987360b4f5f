//! The attitude loop as a runtime task: imu/sample[k] + ctrl/attitude_setpoint[k] →
//! command filter, RISE (or PD), mixer → ctrl/actuator[k]. The two inputs are paired
//! by tick: an actuator is computed only from the IMU reading and the setpoint of the
//! same k, once per k.

use crate::AttitudeLoop;
use kestrel_common::join::TickPair;
use kestrel_common::samples::{ActuatorCommand, AttitudeSetpoint, ImuSample};
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::task::{Inputs, Task};

#[derive(Debug, Clone, Copy)]
pub enum AttitudeInput {
    Imu(ImuSample),
    Setpoint(AttitudeSetpoint),
}

pub struct AttitudeTask {
    pub law: AttitudeLoop,
    pair: TickPair<ImuSample, AttitudeSetpoint>,
}

impl AttitudeTask {
    pub fn new(law: AttitudeLoop) -> Self {
        Self { law, pair: TickPair::new() }
    }
}

impl Task for AttitudeTask {
    type Input = AttitudeInput;
    type Output = ActuatorCommand;
    const OUTPUT: topology::Topic<ActuatorCommand> = topology::ACTUATOR;

    fn subscribe(inputs: &mut Inputs<'_, AttitudeInput>) -> Result<(), IpcError> {
        inputs.add(topology::IMU_SAMPLE, AttitudeInput::Imu)?;
        inputs.add(topology::ATTITUDE_SETPOINT, AttitudeInput::Setpoint)
    }

    fn on_input(&mut self, input: AttitudeInput, _now_ns: u64) -> Option<ActuatorCommand> {
        match input {
            AttitudeInput::Imu(s) => self.pair.offer_a(s),
            AttitudeInput::Setpoint(s) => self.pair.offer_b(s),
        }
        let (imu, sp) = self.pair.take()?;
        Some(self.law.step(&imu, &sp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::samples::Header;

    fn cfg() -> kestrel_common::Config {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        kestrel_common::Config::load(&p).unwrap()
    }

    #[test]
    fn one_actuator_per_tick_from_the_inputs_of_that_tick() {
        let c = cfg();
        let mut task = AttitudeTask::new(AttitudeLoop::from_config(&c));
        let mut reference = AttitudeLoop::from_config(&c);
        let h = |k| Header::at_tick(k, c.dt_ns());
        let imu = |k| ImuSample { header: h(k), ..Default::default() };
        let sp = |k| AttitudeSetpoint { header: h(k), thrust_n: 9.8, ..Default::default() };
        // Tick 0: the IMU first, then the setpoint completes the pair.
        assert!(task.on_input(AttitudeInput::Imu(imu(0)), 0).is_none());
        let a0 = task.on_input(AttitudeInput::Setpoint(sp(0)), 0).expect("pair of tick 0");
        assert_eq!(a0, reference.step(&imu(0), &sp(0)));
        // Tick 1 in the other order; a repeated sample of tick 1 makes no second actuator.
        assert!(task.on_input(AttitudeInput::Setpoint(sp(1)), 0).is_none());
        let a1 = task.on_input(AttitudeInput::Imu(imu(1)), 0).expect("pair of tick 1");
        assert_eq!(a1.header.seq, 1);
        assert_eq!(a1, reference.step(&imu(1), &sp(1)));
        assert!(task.on_input(AttitudeInput::Imu(imu(1)), 0).is_none());
    }
}
