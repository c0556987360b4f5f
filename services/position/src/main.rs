//! The position service: nav/position[k] → reference, I&I (or PD), eq. (9) →
//! ctrl/attitude_setpoint[k].

use kestrel_common::samples::{AttitudeSetpoint, NavPosition, ServiceKind};
use kestrel_runtime::service::{run_pipe, ServiceRuntime};
use kestrel_common::topics;
use kestrel_position::PositionLoop;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Position, |rt| {
        let mut law = PositionLoop::from_config(&rt.cfg);
        run_pipe(rt, topics::NAV_POSITION, topics::ATTITUDE_SETPOINT, |n: &NavPosition| -> AttitudeSetpoint { law.step(n) })
    })
}
