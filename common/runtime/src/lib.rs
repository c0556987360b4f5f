//! Kestrel's IO layer, everything a service does besides its control math:
//!
//! * [`ipc`]: the iceoryx2 bus of one topology instance, typed by the topology table;
//!   [`local`]: the bus of one process, for the tasks `kestrel sim` runs side by side;
//! * [`rt`]: CPU pinning, SCHED_FIFO, mlockall, absolute-time sleeps, signals;
//! * [`service`]: the service runtime (command line, config, scheduling, status,
//!   start/stop) and [`task`]: the loop that owns waiting and feeds a [`task::Task`];
//! * [`alloc_count`]: the counting allocator behind the zero-allocation checks.

pub mod alloc_count;
pub mod diag;
pub mod futex;
pub mod ipc;
pub mod local;
pub mod rt;
pub mod service;
pub mod task;

/// The latency histogram every Kestrel measurement uses: 1 ns to 10 s at 3
/// significant digits. Its size is fixed at creation, so `record` never allocates.
pub fn latency_histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("constant, valid bounds")
}

/// p50 … max of a histogram of ns, in µs.
pub fn latency_us(h: &hdrhistogram::Histogram<u64>) -> kestrel_common::results::LatencyUs {
    let q = |p: f64| if h.is_empty() { 0.0 } else { h.value_at_quantile(p) as f64 * 1e-3 };
    kestrel_common::results::LatencyUs {
        p50: q(0.5),
        p99: q(0.99),
        p999: q(0.999),
        max: if h.is_empty() { 0.0 } else { h.max() as f64 * 1e-3 },
        count: h.len(),
    }
}
