//! The position service: nav/position[k] → reference, I&I (or PD), eq. (9) →
//! ctrl/attitude_setpoint[k].

#![forbid(unsafe_code)]

use kestrel_common::samples::ServiceKind;
use kestrel_position::task::PositionTask;
use kestrel_runtime::service::ServiceRuntime;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Position, |rt| Ok(PositionTask::from_config(&rt.cfg)))
}
