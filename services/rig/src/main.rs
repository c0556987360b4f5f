//! The rig driver service: the emulated IMU on rig/state (`rig.backend = "emulated"`),
//! or an Xsens MTi on a serial line (`"xsens"`), → imu/sample.

#![forbid(unsafe_code)]

use kestrel_common::config::RigBackend;
use kestrel_common::samples::ServiceKind;
use kestrel_common::topology;
use kestrel_rig::xsens_task::XsensTask;
use kestrel_rig::{task::RigTask, EmulatedImu};
use kestrel_runtime::service::{Interrupt, ServiceRuntime};
use kestrel_runtime::task::run_task;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Rig, |rt| match rt.cfg.rig.backend {
        RigBackend::Emulated => {
            let task = RigTask { last: None, imu: EmulatedImu::from_config(&rt.cfg) };
            run_task(rt, task)
        }
        RigBackend::Xsens => {
            let link = rt.bus.publisher(topology::IMU_LINK)?;
            // A device that cannot be configured fails the start (before Ready).
            let task = XsensTask::open(&rt.cfg, link).map_err(|e| Interrupt::Service(Box::new(e)))?;
            run_task(rt, task)
        }
    })
}
