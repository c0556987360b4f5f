//! The rig driver service, emulated backend: rig/state → sensor model → imu/sample.

use kestrel_common::samples::ServiceKind;
use kestrel_rig::{task::RigTask, EmulatedImu};
use kestrel_runtime::service::ServiceRuntime;
use kestrel_runtime::task::run_task;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Rig, |rt| {
        let task = RigTask { last: None, imu: EmulatedImu::from_config(&rt.cfg) };
        run_task(rt, task)
    })
}
