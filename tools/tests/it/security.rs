//! A root-run flight against a second local user, created here: that user can
//! neither read, write, join nor block anything of it, and names squatted in advance
//! neither stop nor capture a start. Skipped, with the reason printed, when the tests
//! do not run as root (only root can create the second user and fly as root).

use kestrel_runtime::ipc::Bus;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const PROBE: &str = "kestrel-probe";

use crate::support::root;

/// The second user, created for the test and removed again if we created it.
struct ProbeUser {
    uid: u32,
    gid: u32,
    created: bool,
}

impl ProbeUser {
    fn get() -> Option<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            eprintln!("skipped: the security tests need root (to create a second user and fly as root)");
            return None;
        }
        let id = |flag: &str| -> Option<u32> {
            let o = Command::new("id").args([flag, PROBE]).output().ok()?;
            String::from_utf8_lossy(&o.stdout).trim().parse().ok()
        };
        let mut created = false;
        if id("-u").is_none() {
            let s = Command::new("useradd")
                .args(["--system", "--no-create-home", "--shell", "/usr/sbin/nologin", PROBE])
                .status()
                .expect("useradd runs");
            assert!(s.success(), "useradd {PROBE}");
            created = true;
        }
        Some(ProbeUser { uid: id("-u").unwrap(), gid: id("-g").unwrap(), created })
    }

    /// A command run as the probe user (std drops root's supplementary groups with the uid).
    fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.uid(self.uid).gid(self.gid).env("HOME", "/").current_dir("/");
        c
    }

    /// Files the probe user owns among `paths`.
    fn owned(&self, paths: &[PathBuf]) -> Vec<PathBuf> {
        paths.iter().filter(|p| std::fs::symlink_metadata(p).map(|m| m.uid() == self.uid).unwrap_or(false)).cloned().collect()
    }
}

impl Drop for ProbeUser {
    fn drop(&mut self) {
        // The probe's own `kestrel` made its runtime directory; it goes by its exact name.
        let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("kestrel-{}", self.uid)));
        if self.created {
            let _ = Command::new("userdel").arg(PROBE).status();
        }
    }
}

/// A directory both users may read (the config file must be readable by the probe
/// user's own `kestrel`), removed on drop.
struct Shared(PathBuf);
impl Shared {
    fn new(tag: &str) -> Self {
        let d = kestrel_runtime::rt::private_dir_in(&std::env::temp_dir(), &format!("kestrel-sec-{tag}")).unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o755)).unwrap();
        Shared(d)
    }
    fn config(&self) -> PathBuf {
        let s = std::fs::read_to_string(root().join("config/case1.toml"))
            .unwrap()
            .replace("pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]", "")
            .replace("window_start_s = 30.0", "window_start_s = 1.0");
        let p = self.0.join("case1.toml");
        std::fs::write(&p, s).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        p
    }
}
impl Drop for Shared {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn up(cfg: &Path, inst: &str, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_kestrel"));
    c.arg("up").arg(cfg).args(["--instance", inst]).args(args);
    c
}

fn wait_exit(mut child: Child, within: Duration) -> Output {
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > within {
            let _ = child.kill();
            let _ = child.wait();
            panic!("kestrel up did not end within {within:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// The instance's shared memory files, once the flight has set up (the logger's
/// topics exist once every service runs).
fn wait_flying(inst: &str) -> Vec<PathBuf> {
    let t = Instant::now();
    loop {
        let shm: Vec<PathBuf> = Bus::files_of(inst).into_iter().filter(|p| p.starts_with("/dev/shm")).collect();
        if shm.len() >= 40 {
            std::thread::sleep(Duration::from_millis(300));
            return Bus::files_of(inst).into_iter().filter(|p| p.starts_with("/dev/shm")).collect();
        }
        assert!(t.elapsed() < Duration::from_secs(20), "{inst} never set up: {shm:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// How many of `files` the probe user could open for reading and for writing.
fn probe_opens(probe: &ProbeUser, files: &[PathBuf]) -> (usize, usize) {
    let script = "import sys\nr = w = 0\nfor f in sys.argv[1:]:\n    for mode in ('rb', 'r+b'):\n        try:\n            open(f, mode).close()\n            if mode == 'rb': r += 1\n            else: w += 1\n        except OSError:\n            pass\nprint(r, w)\n";
    let o = probe.command("python3").arg("-c").arg(script).args(files).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let mut it = text.split_whitespace().map(|n| n.parse::<usize>().unwrap());
    (it.next().unwrap(), it.next().unwrap())
}

#[test]
fn another_user_can_neither_read_nor_write_nor_join_nor_take_over_a_flight() {
    let _one = crate::support::exclusive();
    let Some(probe) = ProbeUser::get() else { return };
    let dir = Shared::new("join");
    let cfg = dir.config();
    let inst = format!("sec{}", std::process::id());
    let flight = up(&cfg, &inst, &["--mode", "realtime", "--duration", "6"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let shm = wait_flying(&inst);

    // Not one shared memory segment is open to the other user, for reading or writing.
    assert_eq!(probe_opens(&probe, &shm), (0, 0), "of {} segments", shm.len());
    for f in &shm {
        let mode = std::fs::metadata(f).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode & 0o077, 0, "{} is mode {mode:o}", f.display());
    }
    // Nor root's runtime directory (instance locks, iceoryx2's node records).
    let runtime = kestrel_runtime::rt::user_runtime_dir().unwrap();
    let ls = probe.command("ls").arg(&runtime).output().unwrap();
    assert!(!ls.status.success(), "the other user listed {}", runtime.display());

    // The other user's `kestrel` does not see the flight...
    let topics = probe.command(env!("CARGO_BIN_EXE_kestrel")).args(["topics", "--instance", &inst]).output().unwrap();
    let seen = String::from_utf8_lossy(&topics.stdout);
    assert!(!topics.status.success() && !seen.contains("rig/state"), "{seen}{}", String::from_utf8_lossy(&topics.stderr));
    // ...and cannot start one under its name.
    let mut takeover = up(&cfg, &inst, &["--mode", "lockstep", "--duration", "2"]);
    takeover.uid(probe.uid).gid(probe.gid).env("HOME", "/").current_dir("/");
    let t = takeover.output().unwrap();
    assert!(!t.status.success(), "the other user flew on a flying instance: {}", String::from_utf8_lossy(&t.stderr));

    let out = wait_exit(flight, Duration::from_secs(40));
    assert_eq!(out.status.code(), Some(0), "the flight flew on: {}", String::from_utf8_lossy(&out.stderr));
    let left = Bus::files_of(&inst);
    assert!(left.is_empty(), "left behind: {left:?}");
    // Nor anything of the other user's under this instance's names.
    let ours: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| kestrel_runtime::ipc::instance_of_file(&p.file_name().unwrap().to_string_lossy()) == Some(inst.as_str()))
        .collect();
    assert!(probe.owned(&ours).is_empty(), "the other user left files of the instance in /dev/shm");
}

#[test]
fn names_squatted_in_advance_neither_stop_nor_capture_a_start() {
    let _one = crate::support::exclusive();
    let Some(probe) = ProbeUser::get() else { return };
    let dir = Shared::new("squat");
    let cfg = dir.config();
    let inst = format!("sq{}", std::process::id());

    // Learn every shared memory name a flight of this instance uses.
    let first = up(&cfg, &inst, &["--mode", "realtime", "--duration", "3"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let names = wait_flying(&inst);
    assert!(wait_exit(first, Duration::from_secs(30)).status.success());
    assert!(Bus::files_of(&inst).is_empty());

    // The other user creates all of them first, world-writable, with garbage inside.
    let script = "import os, sys\nfor f in sys.argv[1:]:\n    with open(f, 'wb') as h: h.write(b'\\xff' * 64)\n    os.chmod(f, 0o666)\n";
    let s = probe.command("python3").arg("-c").arg(script).args(&names).status().unwrap();
    assert!(s.success());
    assert_eq!(probe.owned(&names).len(), names.len(), "squatted");

    // Root's start removes them and flies on files of its own.
    let flight = up(&cfg, &inst, &["--mode", "realtime", "--duration", "3"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let during = wait_flying(&inst);
    assert!(probe.owned(&during).is_empty(), "the flight ran on the other user's files");
    assert_eq!(probe_opens(&probe, &during), (0, 0));
    let out = wait_exit(flight, Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(Bus::files_of(&inst).is_empty());

    // A runtime directory the other user made first is refused before anything starts.
    let base = Shared::new("tmp");
    std::fs::set_permissions(&base.0, std::fs::Permissions::from_mode(0o1777)).unwrap();
    let squatted = base.0.join("kestrel-0");
    let s = probe.command("mkdir").arg("-m").arg("0777").arg(&squatted).status().unwrap();
    assert!(s.success());
    let t = Instant::now();
    let o = up(&cfg, &inst, &["--mode", "lockstep", "--duration", "2"]).env("TMPDIR", &base.0).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    // It says what is wrong with the directory and how to mend it, not that the
    // instance name is taken (no other name would help).
    assert!(err.contains("is not this user's private directory: it belongs to uid"), "{err}");
    assert!(err.contains("set TMPDIR"), "{err}");
    assert!(!err.contains("pick another --instance"), "{err}");
    assert!(t.elapsed() < Duration::from_secs(3), "refused at once");
    assert!(Bus::files_of(&inst).is_empty(), "nothing started");
}
