//! The attitude service: imu/sample[k] + ctrl/attitude_setpoint[k] → command filter,
//! RISE (or PD), mixer → ctrl/actuator[k].

use kestrel_attitude::task::AttitudeTask;
use kestrel_common::samples::ServiceKind;
use kestrel_runtime::service::ServiceRuntime;
use kestrel_runtime::task::run_task;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Attitude, |rt| run_task(rt, AttitudeTask::from_config(&rt.cfg)))
}
