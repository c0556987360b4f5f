//! The plant service: the emulated quadrotor, the topology's time master.

#![forbid(unsafe_code)]

use kestrel_common::samples::ServiceKind;
use kestrel_runtime::service::ServiceRuntime;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Plant, |rt| Ok(kestrel_plant::task::PlantTask::from_config(&rt.cfg)))
}
