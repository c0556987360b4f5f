//! What the tools' integration tests share: the repository root, private scratch
//! directories removed by their exact path, and the lock that keeps realtime flights
//! apart.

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

/// The scratch directory `tag` of this test process: made private (mkdtemp, 0700) at
/// its first use, the same path at every later one, made anew if it was removed.
pub fn named_scratch(tag: &str) -> PathBuf {
    use std::collections::HashMap;
    use std::sync::Mutex;
    static DIRS: Mutex<Option<HashMap<String, PathBuf>>> = Mutex::new(None);
    let mut dirs = DIRS.lock().unwrap_or_else(|e| e.into_inner());
    let dirs = dirs.get_or_insert_with(HashMap::new);
    if let Some(p) = dirs.get(tag).filter(|p| p.is_dir()) {
        return p.clone();
    }
    let p = kestrel_runtime::rt::private_dir(&format!("kestrel-{tag}")).unwrap();
    dirs.insert(tag.to_string(), p.clone());
    p
}

/// One binary runs every module's tests on two test threads. A realtime flight (or a
/// test that measures wall-clock timing) holds this lock alone: on two cores a second
/// flight or a CPU-bound test beside it would steal the CPUs its deadlines need. A
/// lockstep flight, a `kestrel sim` or a sweep holds it shared: they may run beside
/// each other, but never beside a realtime one.
static FLIGHTS: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// Held by a realtime flight: nothing else that flies or loads the CPUs runs beside it.
pub fn exclusive() -> std::sync::RwLockWriteGuard<'static, ()> {
    FLIGHTS.write().unwrap_or_else(|e| e.into_inner())
}

/// Held by a lockstep flight or CPU-bound work: others of the kind may run beside it.
pub fn shared() -> std::sync::RwLockReadGuard<'static, ()> {
    FLIGHTS.read().unwrap_or_else(|e| e.into_inner())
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

/// Send `sig` to `pid` (a child the test started, found by its pid).
pub fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) takes two integers and touches no memory of ours.
    unsafe { libc::kill(pid, sig) };
}

/// Whether the tests run as root.
pub fn is_root() -> bool {
    // SAFETY: geteuid(2) takes nothing and cannot fail.
    unsafe { libc::geteuid() == 0 }
}
