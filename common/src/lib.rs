//! Kestrel's shared vocabulary: the fixed-size samples the processes exchange,
//! the topic names, the scenario config schema, and the state hash.
//!
//! Nothing here does control math or IO beyond reading a config file.

pub mod config;
pub mod hash;
pub mod math;
pub mod metrics;
pub mod rotor;
pub mod samples;
pub mod topics;

pub use config::{Config, ConfigError};
pub use samples::*;
