//! Kestrel's IO layer, everything a service does besides its control math:
//!
//! * [`ipc`]: the iceoryx2 bus of one topology instance, typed by the topology table;
//! * [`rt`]: CPU pinning, SCHED_FIFO, mlockall, absolute-time sleeps, signals;
//! * [`service`]: the service runtime (command line, config, scheduling, status,
//!   start/stop) and [`task`]: the loop that owns waiting and feeds a [`task::Task`];
//! * [`alloc_count`]: the counting allocator behind the zero-allocation checks.

pub mod alloc_count;
pub mod ipc;
pub mod rt;
pub mod service;
