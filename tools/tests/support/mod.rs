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

/// The processes whose command line carries `--instance <inst>`: (pid, command line).
pub fn processes_of(inst: &str) -> Vec<(i32, String)> {
    let me = format!("--instance\0{inst}\0");
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let c = String::from_utf8_lossy(&cmd).to_string();
            if c.contains(&me) {
                out.push((pid, c));
            }
        }
    }
    out
}

/// Nothing of the instance left: no process (the caller ended its own), and, within
/// 3 s (the last process out removes them), no files.
pub fn assert_clean(inst: &str) {
    let left = processes_of(inst);
    assert!(left.is_empty(), "processes of {inst} left: {left:?}");
    let t = std::time::Instant::now();
    loop {
        let files = kestrel_runtime::ipc::Bus::files_of(inst);
        if files.is_empty() {
            return;
        }
        assert!(t.elapsed() < std::time::Duration::from_secs(3), "shared memory left behind: {files:?}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// Until the instance flies (its first ctrl/actuator is out): the processes
/// existing is not yet tick 0 on a loaded machine.
pub fn wait_flying(inst: &str) {
    let t = std::time::Instant::now();
    loop {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_kestrel"))
            .args(["echo", "ctrl/actuator", "--once", "--instance", inst])
            .output()
            .unwrap();
        if out.status.success() {
            return;
        }
        assert!(t.elapsed() < std::time::Duration::from_secs(20), "{inst} never flew");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}
