//! The rig driver service, emulated backend: rig/state → sensor model → imu/sample.

use kestrel_common::samples::{ImuSample, RigState, ServiceKind};
use kestrel_runtime::service::{run_pipe, ServiceRuntime};
use kestrel_common::topics;
use kestrel_rig::EmulatedImu;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Rig, |rt| {
        let mut imu = EmulatedImu::from_config(&rt.cfg);
        run_pipe(rt, topics::RIG_STATE, topics::IMU_SAMPLE, |s: &RigState| -> ImuSample { imu.step(s) })
    })
}
