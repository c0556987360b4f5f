//! The `kestrel` tools as a library: the simulator, the metrics and the run summary,
//! shared by the CLI, the integration tests and the benchmarks.

pub mod sim;
pub mod summary;
pub mod bench;
pub mod introspect;
pub mod jitter;
pub mod launcher;
pub mod report;
pub mod plot;
