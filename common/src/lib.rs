//! Kestrel's shared vocabulary: the fixed-size samples the processes exchange, the
//! topology table, the scenario config, the plant state layout, the run metrics,
//! the tick joins, the typed end-of-run results and the state hash.
//!
//! Nothing here does IO beyond reading a config file; the bus and the service loop
//! live in `kestrel-runtime`, the control laws in the service crates.

pub mod checks;
pub mod config;
pub mod hash;
pub mod inject;
pub mod join;
pub mod math;
pub mod metrics;
pub mod plant_state;
pub mod reference;
pub mod results;
pub mod rotor;
pub mod samples;
pub mod tick;
pub mod topology;

pub use config::{Config, ConfigError};
pub use samples::*;
