//! Shared helpers of the integration tests.

#![forbid(unsafe_code)]

use kestrel_common::config::Config;
use std::path::{Path, PathBuf};

/// The repository root (the tests crate lives one level below it).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// Load one of the shipped scenarios, e.g. `config("case1")`.
pub fn config(name: &str) -> Config {
    let p = repo_root().join("config").join(format!("{name}.toml"));
    Config::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// Scale the plant's J and K1..K6 (the controllers' configs unchanged).
pub fn scale_plant(cfg: &mut Config, s: f64) {
    for j in cfg.plant.inertia_kg_m2.iter_mut() {
        *j *= s;
    }
    for k in cfg.plant.drag.iter_mut() {
        *k *= s;
    }
}
