//! The position loop as a runtime task: nav/position[k] → reference, I&I (or PD),
//! eq. (9) → ctrl/attitude_setpoint[k].

use crate::PositionLoop;
use kestrel_common::samples::{AttitudeSetpoint, NavPosition};
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::task::{Inputs, Outbox, Outputs, Task};

pub struct PositionTask {
    /// The last output, held (restamped, `HELD`) for a tick whose input was rejected.
    pub last: Option<AttitudeSetpoint>,
    pub law: PositionLoop,
    /// Arrivals so far, accepted or rejected (stamped on every setpoint).
    received: u64,
}

impl PositionTask {
    pub fn from_config(cfg: &kestrel_common::config::Config) -> Self {
        Self { last: None, law: PositionLoop::from_config(cfg), received: 0 }
    }
}

impl Task for PositionTask {
    type Input = NavPosition;
    type Result = ();

    fn subscribe(&mut self, inputs: &mut Inputs<'_, NavPosition>) -> Result<(), IpcError> {
        inputs.add(topology::NAV_POSITION, |s| s)
    }

    fn advertise(outputs: &mut Outputs<'_>) -> Result<(), IpcError> {
        outputs.add(topology::ATTITUDE_SETPOINT)
    }

    fn on_input(&mut self, nav: NavPosition, _now_ns: u64, out: &mut Outbox<'_>) {
        self.received += 1;
        let o = AttitudeSetpoint { nav_in: self.received, ..self.law.step(&nav) };
        self.last = Some(o);
        out.emit(topology::ATTITUDE_SETPOINT, o);
    }

    /// Tick `seq`'s input was rejected: the chain still needs this tick, so the last
    /// output goes out again for it, `HELD`, its stamp still the time of its data (so
    /// the consumer's watchdog sees how old it is).
    fn on_rejected(&mut self, _port: usize, seq: u64, _now_ns: u64, out: &mut Outbox<'_>) {
        self.received += 1;
        if let Some(o) = kestrel_common::samples::held_for(self.last, seq) {
            out.emit(topology::ATTITUDE_SETPOINT, AttitudeSetpoint { nav_in: self.received, ..o });
        }
    }

    fn finish(&mut self) {}
}
