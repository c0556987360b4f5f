//! The rig driver as a runtime task: rig/state[k] → the IMU model → imu/sample[k].

use crate::EmulatedImu;
use kestrel_common::samples::{ImuSample, RigState};
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::task::{Inputs, Outbox, Outputs, Task};

pub struct RigTask {
    /// The last output, held (restamped, `HELD`) for a tick whose input was rejected.
    pub last: Option<ImuSample>,
    pub imu: EmulatedImu,
}

impl RigTask {
    pub fn from_config(cfg: &kestrel_common::config::Config) -> Self {
        Self { last: None, imu: EmulatedImu::from_config(cfg) }
    }
}

impl Task for RigTask {
    type Input = RigState;
    type Result = ();

    fn subscribe(&mut self, inputs: &mut Inputs<'_, RigState>) -> Result<(), IpcError> {
        inputs.add(topology::RIG_STATE, |s| s)
    }

    fn advertise(outputs: &mut Outputs<'_>) -> Result<(), IpcError> {
        outputs.add(topology::IMU_SAMPLE)
    }

    fn on_input(&mut self, s: RigState, _now_ns: u64, out: &mut Outbox<'_>) {
        let o = self.imu.step(&s);
        self.last = Some(o);
        out.emit(topology::IMU_SAMPLE, o);
    }

    /// Tick `seq`'s input was rejected: the chain still needs this tick, so the last
    /// output goes out again for it, `HELD`, its stamp still the time of its data (so
    /// the consumer's watchdog sees how old it is).
    fn on_rejected(&mut self, _port: usize, seq: u64, _now_ns: u64, out: &mut Outbox<'_>) {
        if let Some(o) = kestrel_common::samples::held_for(self.last, seq) {
            out.emit(topology::IMU_SAMPLE, o);
        }
    }

    fn finish(&mut self) {}
}
