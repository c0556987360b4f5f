//! The rig driver service: the emulated IMU on rig/state (`rig.backend = "emulated"`),
//! or an Xsens MTi on a serial line (`"xsens"`), → imu/sample.

#![forbid(unsafe_code)]

use kestrel_common::config::RigBackend;
use kestrel_common::samples::ServiceKind;
use kestrel_rig::xsens_task::XsensTask;
use kestrel_rig::task::RigTask;
use kestrel_runtime::service::{Interrupt, ServiceRuntime};
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    let rt = match ServiceRuntime::start(ServiceKind::Rig) {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    match rt.cfg.rig.backend {
        RigBackend::Emulated => {
            let task = RigTask::from_config(&rt.cfg);
            rt.run(Ok(task))
        }
        RigBackend::Xsens => {
            // A device that cannot be configured fails the start (before Ready).
            let task = XsensTask::open(&rt.cfg).map_err(|e| Interrupt::Service(Box::new(e)));
            rt.run(task)
        }
    }
}
