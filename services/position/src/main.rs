//! The position service: nav/position[k] → reference, I&I (or PD), eq. (9) →
//! ctrl/attitude_setpoint[k].

use kestrel_common::samples::{AttitudeSetpoint, NavPosition, ServiceKind};
use kestrel_common::service::{run_pipe, ServiceRuntime};
use kestrel_common::topics;
use kestrel_position::PositionLoop;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_common::alloc_count::CountingAllocator = kestrel_common::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    let mut rt = match ServiceRuntime::start(ServiceKind::Position) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let mut law = PositionLoop::from_config(&rt.cfg);
    let outcome =
        run_pipe(&mut rt, topics::NAV_POSITION, topics::ATTITUDE_SETPOINT, |n: &NavPosition| -> AttitudeSetpoint { law.step(n) });
    rt.finish(outcome)
}
