//! The rig driver as a runtime task: rig/state[k] → the IMU model → imu/sample[k].

use crate::EmulatedImu;
use kestrel_common::samples::{ImuSample, RigState};
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::task::{Inputs, Task};

pub struct RigTask {
    pub imu: EmulatedImu,
}

impl Task for RigTask {
    type Input = RigState;
    type Output = ImuSample;
    const OUTPUT: topology::Topic<ImuSample> = topology::IMU_SAMPLE;

    fn subscribe(inputs: &mut Inputs<'_, RigState>) -> Result<(), IpcError> {
        inputs.add(topology::RIG_STATE, |s| s)
    }

    fn on_input(&mut self, s: RigState, _now_ns: u64) -> Option<ImuSample> {
        Some(self.imu.step(&s))
    }
}
