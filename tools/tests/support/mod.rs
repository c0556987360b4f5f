//! What the tools' integration tests share: the repository root and a private
//! scratch directory removed by its exact path.

#![allow(dead_code)] // each test binary uses its own part of it

use std::path::{Path, PathBuf};

/// The repository's root (config/, docs/, README.md).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A private scratch directory (mkdtemp, mode 0700), removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// `kestrel-<tag>-XXXXXX` under $XDG_RUNTIME_DIR or the temp directory.
    pub fn new(tag: &str) -> Self {
        Scratch(kestrel_runtime::rt::private_dir(&format!("kestrel-{tag}")).unwrap())
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
