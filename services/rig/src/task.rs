//! The rig driver as a runtime task: rig/state[k] → the IMU model → imu/sample[k].

use crate::EmulatedImu;
use kestrel_common::samples::{ImuSample, RigState};
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::task::{Inputs, Task};

pub struct RigTask {
    /// The last output, held (restamped, `HELD`) for a tick whose input was rejected.
    pub last: Option<ImuSample>,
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
        let o = self.imu.step(&s);
        self.last = Some(o);
        Some(o)
    }

    /// Tick `seq`'s input was rejected: the chain still needs this tick, so the last
    /// output goes out again for it, `HELD`, its stamp still the time of its data (so
    /// the consumer's watchdog sees how old it is).
    fn on_rejected(&mut self, _port: usize, seq: u64, _now_ns: u64) -> Option<ImuSample> {
        kestrel_common::samples::held_for(self.last, seq)
    }
}
