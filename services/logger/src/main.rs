//! The logger service: the flight recorder of a topology.

#![forbid(unsafe_code)]

use kestrel_common::samples::ServiceKind;
use kestrel_runtime::service::ServiceRuntime;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Logger, |rt| kestrel_logger::task::LoggerTask::open(&rt.cfg, &rt.args))
}
