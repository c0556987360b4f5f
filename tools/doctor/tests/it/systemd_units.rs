//! The deploy kit (tools/deploy/systemd, tools/deploy/sysctl, tools/deploy/install.sh): the unit's
//! required settings, `systemd-analyze verify`, the sysusers/tmpfiles files applied to
//! a scratch root, and install.sh's dry run and idempotence. The systemd tools are
//! optional: a test that needs one says "skipped" when it is not on PATH.

use crate::common::TempDir;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The units' shared TMPDIR, made by tmpfiles.
const RUN_DIR: &str = "/run/kestrel";

fn deploy_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy")
}

fn read(rel: &str) -> String {
    let p = deploy_dir().join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// systemd's unit syntax as far as these files use it: `[Section]`, `Key=Value`,
/// `#`/`;` comments, keys that may repeat. No line continuations are used (checked).
fn parse_ini(text: &str) -> Vec<(String, String, String)> {
    let mut section = String::new();
    let mut out = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        assert!(!line.ends_with('\\'), "line {}: continuation lines are not expected", n + 1);
        if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = s.to_string();
            continue;
        }
        let (k, v) = line.split_once('=').unwrap_or_else(|| panic!("line {}: not Key=Value: {line}", n + 1));
        assert!(!section.is_empty(), "line {}: key outside a section", n + 1);
        out.push((section.clone(), k.trim().to_string(), v.trim().to_string()));
    }
    out
}

struct Unit(Vec<(String, String, String)>);

impl Unit {
    fn all(&self, section: &str, key: &str) -> Vec<&str> {
        self.0.iter().filter(|(s, k, _)| s == section && k == key).map(|(_, _, v)| v.as_str()).collect()
    }

    /// The single value of a key (systemd: the last assignment wins; we want exactly one).
    fn one(&self, section: &str, key: &str) -> &str {
        match self.all(section, key).as_slice() {
            [v] => v,
            other => panic!("[{section}] {key}: expected one assignment, found {other:?}"),
        }
    }
}

#[test]
fn the_unit_has_the_settings_real_time_needs() {
    let u = Unit(parse_ini(&read("systemd/kestrel@.service")));
    let s = "Service";
    assert_eq!(u.one(s, "User"), "kestrel");
    assert_eq!(u.one(s, "Group"), "kestrel");
    let exec = u.one(s, "ExecStart");
    assert!(exec.starts_with("/usr/local/bin/kestrel up /etc/kestrel/%i.toml "), "{exec}");
    for flag in ["--mode realtime", "--instance %i", "--log /var/lib/kestrel/%i.mcap"] {
        assert!(exec.contains(flag), "ExecStart lacks {flag}: {exec}");
    }
    assert_eq!(u.one(s, "LimitRTPRIO"), "90");
    assert_eq!(u.one(s, "LimitMEMLOCK"), "infinity");
    for key in ["AmbientCapabilities", "CapabilityBoundingSet"] {
        let caps: Vec<&str> = u.one(s, key).split_whitespace().collect();
        assert!(caps.contains(&"CAP_SYS_NICE") && caps.contains(&"CAP_IPC_LOCK"), "{key}: {caps:?}");
        assert_eq!(caps.len(), 2, "{key} grants only the two: {caps:?}");
    }
    assert_eq!(u.one(s, "NoNewPrivileges"), "yes");
    assert_eq!(u.one(s, "Restart"), "on-failure");
    assert!(!u.one(s, "RestartSec").is_empty());
    assert_eq!(u.one(s, "RestartPreventExitStatus"), "2");
    assert_eq!(u.one(s, "KillMode"), "mixed");
    assert_eq!(u.one("Unit", "StartLimitBurst"), "3");
    assert!(!u.one("Unit", "StartLimitIntervalSec").is_empty());
    // Hardening that leaves shared memory, the state and the runtime directory usable.
    assert_eq!(u.one(s, "ProtectSystem"), "strict");
    assert_eq!(u.one(s, "StateDirectory"), "kestrel");
    // One TMPDIR for every instance, so a shell tool with that TMPDIR sees any of them:
    // Kestrel keeps iceoryx2's records, the locks and the scratch files in
    // $TMPDIR/kestrel-<uid>/. It is writable under ProtectSystem=strict.
    assert_eq!(u.one(s, "Environment"), format!("TMPDIR={RUN_DIR}"));
    let rw: Vec<&str> = u.one(s, "ReadWritePaths").split_whitespace().collect();
    assert_eq!(rw, [RUN_DIR], "no `-` prefix: a missing directory must fail the start, not be skipped");
    // tmpfiles makes it, not RuntimeDirectory= (systemd would remove a shared one when the
    // first of several instances stops), and nothing is left of the /tmp/iceoryx2 design.
    for key in ["RuntimeDirectory", "RuntimeDirectoryMode", "RuntimeDirectoryPreserve"] {
        assert!(u.all(s, key).is_empty(), "{key} must not be set: {:?}", u.all(s, key));
    }
    let text = read("systemd/kestrel@.service");
    let settings: Vec<&str> = text.lines().filter(|l| !l.trim_start().starts_with('#')).collect();
    assert!(settings.iter().all(|l| !l.contains("iceoryx2") && !l.contains("%t")), "{settings:#?}");
    // Settings that would break real time, the IMU or iceoryx2 must stay off; PrivateTmp
    // stays off so a stray /tmp write fails (read-only) instead of hiding in a private
    // /tmp; CPUAffinity= may be set by the user, but not by default.
    for key in ["RestrictRealtime", "PrivateDevices", "PrivateTmp", "ProtectKernelTunables", "CPUAffinity"] {
        assert!(u.all(s, key).is_empty(), "{key} must not be set: {:?}", u.all(s, key));
    }
    assert!(text.lines().any(|l| l.starts_with("#CPUAffinity=")), "the commented-out example stays");
    // The doctor's table before every start; `-`: a warning (exit 1) never blocks it.
    let pre = u.all(s, "ExecStartPre");
    assert!(pre.contains(&"-/usr/local/bin/kestrel doctor /etc/kestrel/%i.toml"), "{pre:?}");
    assert!(pre.iter().all(|v| v.starts_with('-')), "no ExecStartPre may block the start: {pre:?}");
    assert_eq!(u.one("Install", "WantedBy"), "multi-user.target");
}

#[test]
fn the_unit_uses_flags_the_cli_has() {
    // A subcommand's flags are the fields of its `Args` (tools/src/cmd/<name>.rs).
    let args_of = |name: &str| {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../src/cmd/{name}.rs"));
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let start = text.find("pub struct Args {").unwrap_or_else(|| panic!("{}: no Args", p.display()));
        text[start..start + text[start..].find("\n}").expect("end of Args")].to_string()
    };
    let up = args_of("up");
    for field in ["config: PathBuf", "mode: Option<", "instance: Option<String>", "log: Option<PathBuf>"] {
        assert!(up.contains(field), "`kestrel up` has no {field}:\n{up}");
    }
    // The unit's ExecStartPre runs `kestrel doctor CONFIG`: a positional scenario.
    let doctor = args_of("doctor");
    assert!(doctor.contains("pub config: PathBuf"), "`kestrel doctor` takes no scenario:\n{doctor}");
}

#[test]
fn the_docs_tell_the_same_tmpdir_as_the_unit() {
    // How to reach a unit's instance from a shell: its user and its TMPDIR.
    let cmd = format!("sudo -u kestrel env TMPDIR={RUN_DIR} kestrel topics --instance case1");
    for file in ["README.md", "systemd/kestrel@.service", "install.sh"] {
        assert!(read(file).contains(&cmd), "{file} does not show `{cmd}`");
    }
    let readme = read("README.md");
    assert!(readme.contains(&format!("ReadWritePaths={RUN_DIR}")), "README: the unit's writable path");
    assert!(readme.contains("is not a private directory"), "README: the runtime directory refusal");
    for stale in ["ReadWritePaths=/tmp/iceoryx2", "%t/kestrel", "not wired into", "being wired"] {
        assert!(!readme.contains(stale), "README still says {stale}");
    }
}

#[test]
fn the_sysusers_tmpfiles_and_sysctl_files_say_what_the_unit_needs() {
    let sysusers = read("systemd/kestrel.sysusers.conf");
    let lines: Vec<&str> = sysusers.lines().filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty()).collect();
    assert_eq!(lines, ["u kestrel - \"Kestrel flight control\" /var/lib/kestrel /usr/sbin/nologin", "m kestrel dialout"]);
    let tmpfiles = read("systemd/kestrel.tmpfiles.conf");
    let entries: Vec<&str> = tmpfiles.lines().filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty()).collect();
    // 0700: Kestrel refuses a runtime directory open to group/other; no age: never cleaned.
    assert_eq!(entries, [format!("d {RUN_DIR} 0700 kestrel kestrel -")], "{tmpfiles}");
    let sysctl = read("sysctl/90-kestrel.conf");
    let settings: Vec<&str> = sysctl.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()).collect();
    assert_eq!(settings, ["kernel.sched_rt_runtime_us = -1"]);
}

fn on_path(tool: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {tool}")]).output().is_ok_and(|o| o.status.success())
}

#[test]
fn systemd_analyze_verify_accepts_the_unit() {
    if !on_path("systemd-analyze") {
        println!("skipped: systemd-analyze not found");
        return;
    }
    let tmp = TempDir::new("units");
    // verify checks that the executables exist: point ExecStart at one that does.
    let unit = read("systemd/kestrel@.service").replace("/usr/local/bin/kestrel ", "/bin/true ");
    assert!(unit.contains("ExecStart=/bin/true up "), "the replacement took");
    for name in ["kestrel@.service", "kestrel@case1.service"] {
        std::fs::write(tmp.path().join(name), &unit).unwrap();
    }
    let out = Command::new("systemd-analyze").arg("verify").arg(tmp.path().join("kestrel@case1.service")).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("systemd-analyze verify: {}\n{stderr}", out.status);
    assert!(out.status.success(), "{stderr}");
    // Unknown keys and bad values are only warnings to verify (exit 0): none may name our unit.
    let ours: Vec<&str> = stderr.lines().filter(|l| l.contains("kestrel@")).collect();
    assert!(ours.is_empty(), "warnings about the unit: {ours:#?}");
}

#[test]
fn sysusers_and_tmpfiles_create_the_user_and_the_runtime_directory() {
    if !on_path("systemd-sysusers") {
        println!("skipped: systemd-sysusers not found");
        return;
    }
    let root = TempDir::new("sysroot");
    std::fs::create_dir(root.path().join("etc")).unwrap();
    let stdin = |rel: &str| std::fs::File::open(deploy_dir().join(rel)).unwrap();
    let out = Command::new("systemd-sysusers").arg(format!("--root={}", root.path().display())).arg("-")
        .stdin(stdin("systemd/kestrel.sysusers.conf")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let passwd = std::fs::read_to_string(root.path().join("etc/passwd")).unwrap();
    let entry = passwd.lines().find(|l| l.starts_with("kestrel:")).unwrap_or_else(|| panic!("{passwd}"));
    assert!(entry.ends_with(":Kestrel flight control:/var/lib/kestrel:/usr/sbin/nologin"), "{entry}");
    let group = std::fs::read_to_string(root.path().join("etc/group")).unwrap();
    assert!(group.lines().any(|l| l.starts_with("dialout:") && l.ends_with(":kestrel")), "{group}");

    // tmpfiles chowns to kestrel: only root can.
    // SAFETY: geteuid has no preconditions.
    if !on_path("systemd-tmpfiles") || unsafe { libc::geteuid() } != 0 {
        println!("skipped: systemd-tmpfiles (needs the tool and root to chown)");
        return;
    }
    let out = Command::new("systemd-tmpfiles").arg(format!("--root={}", root.path().display())).args(["--create", "-"])
        .stdin(stdin("systemd/kestrel.tmpfiles.conf")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::symlink_metadata(root.path().join(RUN_DIR.trim_start_matches('/'))).unwrap();
    let uid: u32 = entry.split(':').nth(2).unwrap().parse().unwrap();
    let gid: u32 = entry.split(':').nth(3).unwrap().parse().unwrap();
    assert_eq!((m.is_dir(), m.mode() & 0o7777, m.uid(), m.gid()), (true, 0o700, uid, gid));
    assert!(!root.path().join("tmp/iceoryx2").exists(), "the old /tmp/iceoryx2 is not made any more");
}

#[test]
fn install_sh_is_valid_bash() {
    let out = Command::new("bash").arg("-n").arg(deploy_dir().join("install.sh")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

const BINARIES: [&str; 6] = ["kestrel", "kestrel-plant", "kestrel-rig", "kestrel-position", "kestrel-attitude", "kestrel-logger"];

/// Stand-ins for the release binaries (the test does not build them).
fn fake_bin_dir(tmp: &TempDir) -> PathBuf {
    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    for b in BINARIES {
        let p = bin.join(b);
        std::fs::write(&p, "#!/bin/sh\nexit 0\n").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    bin
}

fn install(args: &[&str]) -> (bool, String, String) {
    let out = Command::new("bash").arg(deploy_dir().join("install.sh")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

const DESTS: [(&str, &str); 6] = [
    ("0644", "/etc/systemd/system/kestrel@.service"),
    ("0644", "/etc/sysusers.d/kestrel.conf"),
    ("0644", "/etc/tmpfiles.d/kestrel.conf"),
    ("0644", "/etc/sysctl.d/90-kestrel.conf"),
    ("0644", "/etc/udev/rules.d/60-kestrel.rules"),
    ("0644", "/usr/local/share/doc/kestrel/README.md"),
];

#[test]
fn install_dry_run_prints_every_action_and_changes_nothing() {
    let tmp = TempDir::new("install-dry");
    let bin = fake_bin_dir(&tmp);
    let prefix = tmp.path().join("root");
    std::fs::create_dir(&prefix).unwrap();
    let (p, b) = (prefix.to_str().unwrap(), bin.to_str().unwrap());
    let (ok, stdout, stderr) = install(&["--dry-run", "--prefix", p, "--bin-dir", b]);
    println!("{stdout}{stderr}");
    assert!(ok, "{stderr}");
    for x in BINARIES {
        assert!(stdout.contains(&format!("would install -m 0755 {b}/{x} {p}/usr/local/bin/{x}\n")), "{x}:\n{stdout}");
    }
    for (mode, dest) in DESTS {
        assert!(stdout.contains(&format!("would install -m {mode} ")) && stdout.contains(&format!(" {p}{dest}\n")), "{dest}:\n{stdout}");
    }
    assert!(stdout.contains(&format!(" {p}/etc/kestrel/case1.toml\n")));
    // Unit instance names allow no `_`.
    assert!(stdout.contains(&format!("config/case2_pd.toml {p}/etc/kestrel/case2-pd.toml\n")), "{stdout}");
    for step in ["systemd-sysusers", "sysctl -p /etc/sysctl.d/90-kestrel.conf"] {
        assert!(stdout.contains(&format!("skipped (--prefix): {step}")), "{step}:\n{stdout}");
    }
    assert_eq!(std::fs::read_dir(&prefix).unwrap().count(), 0, "a dry run writes nothing");

    // Without the binaries it says what to build, and stops.
    let (ok, _, stderr) = install(&["--dry-run", "--prefix", p, "--bin-dir", tmp.path().to_str().unwrap()]);
    assert!(!ok && stderr.contains("cargo build --release"), "{stderr}");
    let (ok, _, stderr) = install(&["--frobnicate"]);
    assert!(!ok && stderr.contains("unknown argument: --frobnicate"), "{stderr}");
}

#[test]
fn install_into_a_prefix_is_idempotent_or_refused_without_root() {
    let tmp = TempDir::new("install");
    let bin = fake_bin_dir(&tmp);
    let prefix = tmp.path().join("root");
    std::fs::create_dir(&prefix).unwrap();
    let (p, b) = (prefix.to_str().unwrap(), bin.to_str().unwrap());
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        let (ok, _, stderr) = install(&["--prefix", p, "--bin-dir", b]);
        assert!(!ok && stderr.contains("run as root"), "{stderr}");
        println!("skipped: a real install into a prefix needs root (refusal checked)");
        return;
    }
    let (ok, first, stderr) = install(&["--prefix", p, "--bin-dir", b]);
    assert!(ok, "{stderr}");
    assert!(first.contains(&format!("install -m 0755 {b}/kestrel {p}/usr/local/bin/kestrel\n")), "{first}");
    let mode = |rel: &str| std::fs::metadata(prefix.join(rel.trim_start_matches('/'))).unwrap().permissions().mode() & 0o7777;
    for x in BINARIES {
        assert_eq!(mode(&format!("usr/local/bin/{x}")), 0o755, "{x}");
    }
    for (_, dest) in DESTS {
        assert_eq!(mode(dest), 0o644, "{dest}");
    }
    assert_eq!(std::fs::read_to_string(prefix.join("etc/systemd/system/kestrel@.service")).unwrap(), read("systemd/kestrel@.service"));

    // A scenario the user edited survives a re-install; everything else is unchanged.
    std::fs::write(prefix.join("etc/kestrel/case1.toml"), "# mine\n").unwrap();
    let (ok, second, stderr) = install(&["--prefix", p, "--bin-dir", b]);
    assert!(ok, "{stderr}");
    assert!(!second.contains("install -m"), "nothing reinstalled:\n{second}");
    for x in BINARIES {
        assert!(second.contains(&format!("unchanged {p}/usr/local/bin/{x}\n")), "{x}:\n{second}");
    }
    for (_, dest) in DESTS {
        assert!(second.contains(&format!("unchanged {p}{dest}\n")), "{dest}:\n{second}");
    }
    assert!(second.contains(&format!("kept {p}/etc/kestrel/case1.toml")));
    assert_eq!(std::fs::read_to_string(prefix.join("etc/kestrel/case1.toml")).unwrap(), "# mine\n");
}
