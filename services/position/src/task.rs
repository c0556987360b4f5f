//! The position loop as a runtime task: nav/position[k] → reference, I&I (or PD),
//! eq. (9) → ctrl/attitude_setpoint[k].

use crate::PositionLoop;
use kestrel_common::samples::{AttitudeSetpoint, NavPosition};
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::task::{Inputs, Task};

pub struct PositionTask {
    pub law: PositionLoop,
}

impl Task for PositionTask {
    type Input = NavPosition;
    type Output = AttitudeSetpoint;
    const OUTPUT: topology::Topic<AttitudeSetpoint> = topology::ATTITUDE_SETPOINT;

    fn subscribe(inputs: &mut Inputs<'_, NavPosition>) -> Result<(), IpcError> {
        inputs.add(topology::NAV_POSITION, |s| s)
    }

    fn on_input(&mut self, nav: NavPosition, _now_ns: u64) -> Option<AttitudeSetpoint> {
        Some(self.law.step(&nav))
    }
}
