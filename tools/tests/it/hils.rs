//! The paper's HILS topology with every box in software: `kestrel mti-emulator --rig`
//! (an MTi on a pty, on an emulated ball-joint rig driven by the instance's
//! ctrl/actuator) and `kestrel up config/case1_hils.toml` (the rig service reads it
//! through the serial backend, the plant integrates only the translation). Also the
//! serial link's faults over the pty — line noise, bad checksums, split frames, a
//! device that falls silent, an unplug — and the bad input that must stop a start
//! before anything flies. Every test has its own instance and private scratch
//! directory, ends every child by its pid and checks that nothing is left in
//! /dev/shm. Realtime runs, one at a time (2 cores).
//!
//! Needs the service binaries beside the `kestrel` under test, fresh: `cargo build
//! --workspace` first (as for tests/topology.rs).

use crate::support::{assert_clean, root, Scratch};

use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Where a test's emulated MTi links its pty.
fn port_of(dir: &Scratch) -> PathBuf {
    dir.0.join("mti")
}

fn instance(tag: &str) -> String {
    format!("hils{tag}{}", std::process::id())
}

/// config/case1_hils.toml in `dir` with its port there (the test's own emulator),
/// `edits` applied (text replacements, each of which must match).
fn config(dir: &Scratch, edits: &[(&str, &str)]) -> PathBuf {
    let port = format!("port = \"{}\"", port_of(dir).display());
    config_with_port(dir, &[&[("port = \"emulated\"", port.as_str())], edits].concat())
}

/// config/case1_hils.toml in `dir` as it is (`rig.port = "emulated"`: `kestrel up`
/// starts its own MTi), `edits` applied.
fn config_with_port(dir: &Scratch, edits: &[(&str, &str)]) -> PathBuf {
    let mut s = std::fs::read_to_string(root().join("config/case1_hils.toml")).unwrap();
    for (from, to) in edits {
        assert!(s.contains(from), "edit `{from}` matches nothing");
        s = s.replace(from, to);
    }
    let p = dir.0.join("case1_hils.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// Without the paper's bounds: a faulted flight is not held to them.
const NO_BOUNDS: (&str, &str) = ("pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]", "");

/// The emulator as a child, ended by its pid on drop.
struct Emulator {
    child: Child,
}

impl Emulator {
    fn start(cfg: &Path, dir: &Scratch, inst: &str, extra: &[&str]) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_kestrel"))
            .arg("mti-emulator")
            .arg("--config")
            .arg(cfg)
            // At SCHED_FIFO 70, below the services: a real MTi keeps its own clock
            // whatever else this shared machine runs.
            .args(["--rig", "--priority", "70", "--instance", inst, "--link"])
            .arg(port_of(dir))
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let t = Instant::now();
        while std::fs::symlink_metadata(port_of(dir)).is_err() {
            assert!(t.elapsed() < Duration::from_secs(10), "the emulator made no link");
            std::thread::sleep(Duration::from_millis(10));
        }
        Emulator { child }
    }

    /// SIGTERM by pid, then its output; SIGKILL if it does not end.
    fn stop(mut self) -> String {
        if self.child.try_wait().unwrap().is_none() {
            // SAFETY: signalling our own child by its pid.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        }
        let t = Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            if t.elapsed() > Duration::from_secs(5) {
                let _ = self.child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.wait();
        let mut text = String::new();
        self.child.stdout.take().unwrap().read_to_string(&mut text).unwrap();
        self.child.stderr.take().unwrap().read_to_string(&mut text).unwrap();
        text
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `kestrel up` to its end (killed by its pid past `within`): exit code, stdout +
/// stderr, the run object.
fn up(cfg: &Path, dir: &Scratch, inst: &str, extra: &[&str], within: Duration) -> (Option<i32>, String, Value) {
    let json = dir.0.join("run.json");
    let _ = std::fs::remove_file(&json);
    let mut child = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(cfg)
        .args(["--instance", inst, "--json"])
        .arg(&json)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > within {
            let _ = child.kill();
            let _ = child.wait();
            panic!("kestrel up did not end within {within:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut text = String::new();
    child.stdout.take().unwrap().read_to_string(&mut text).unwrap();
    child.stderr.take().unwrap().read_to_string(&mut text).unwrap();
    let v = std::fs::read_to_string(&json).ok().and_then(|s| serde_json::from_str(&s).ok()).unwrap_or(Value::Null);
    (status.code(), text, v)
}

fn f(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for p in path {
        x = &x[*p];
    }
    x.as_f64().unwrap_or_else(|| panic!("{path:?} not a number in {v}"))
}

fn arr(v: &Value, key: &str) -> [f64; 3] {
    [0, 1, 2].map(|i| v[key][i].as_f64().unwrap_or_else(|| panic!("{key} in {v}")))
}

#[test]
fn case1_in_hils_on_the_emulated_mti_and_rig_meets_the_papers_bounds_beside_the_all_emulated_run() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("hils-case1");
    // 25 s: the circle is entered at 10 s and at full speed from 20 s. The attitude
    // bound is checked on the emulated rig's true attitude (the vehicle's, as the
    // all-emulated run's is on the plant's truth); the MTi's measured error, its noise
    // included, is reported beside it.
    // On the scenario's own `rig.port = "emulated"`: `kestrel up` runs the MTi.
    let cfg = config_with_port(&dir, &[("window_start_s = 30.0", "window_start_s = 15.0")]);
    let inst = instance("c");
    // Flown once: the launcher's MTi is on a Unix socket (no kernel worker between its
    // writes and the rig), so the serial path's timing is the device's, not the host's.
    let (code, text, run) = up(&cfg, &dir, &inst, &["--duration", "25"], Duration::from_secs(90));
    println!("{text}");
    assert!(text.contains("mti-emulator: joined instance"), "kestrel up started its emulated MTi: {text}");
    assert!(text.contains("mti-emulator: MTi 0x037003f8 on socket "), "on a Unix socket: {text}");
    assert!(text.contains("1 run(s)"), "the emulator ended with the run and said what it did: {text}");
    assert_eq!(code, Some(0), "the HILS run flies and keeps ±0.1 m and, on the rig's true attitude, ±0.5°: {text}");
    let truth = arr(&run["rig_truth"], "att_err_max_deg");
    assert!(run["rig_truth"]["samples"].as_u64().unwrap() > 4_000, "{}", run["rig_truth"]);
    assert!(text.contains("attitude max, rig"), "{text}");
    assert_eq!(run["mode"], "realtime");
    // The all-emulated run of the same scenario: `kestrel sim` (no serial device).
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("sim").arg(&cfg).args(["--duration", "25", "--json"]).arg(dir.0.join("sim.json")).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stdout));
    assert!(String::from_utf8_lossy(&out.stdout).contains("all emulated"));
    let sim: Value = serde_json::from_str(&std::fs::read_to_string(dir.0.join("sim.json")).unwrap()).unwrap();
    let (hp, ha, sp, sa) = (arr(&run, "pos_err_max_m"), arr(&run, "att_err_max_deg"), arr(&sim, "pos_err_max_m"), arr(&sim, "att_err_max_deg"));
    println!("errors on t ≥ 15 s, max      position x / y / z (m)          attitude φ / θ / ψ (deg)");
    println!("  HILS (emulated MTi + rig)  {:.4} {:.4} {:.4}          {:.3} {:.3} {:.3} (the MTi's)", hp[0], hp[1], hp[2], ha[0], ha[1], ha[2]);
    println!("                                                          {:.3} {:.3} {:.3} (the rig's truth)", truth[0], truth[1], truth[2]);
    println!("  all emulated (sim)         {:.4} {:.4} {:.4}          {:.3} {:.3} {:.3}", sp[0], sp[1], sp[2], sa[0], sa[1], sa[2]);
    for i in 0..3 {
        assert!(hp[i] <= 0.1, "position axis {i}: {} m beyond the paper's ±0.1 m", hp[i]);
        // The measured attitude carries the MTi's σ 0.1° noise on top of the tracking
        // error: within twice the paper's bound, and reported beside it.
        assert!(ha[i] <= 1.0, "attitude axis {i}: {}°", ha[i]);
        assert!(truth[i] <= 0.5, "attitude axis {i}: the rig's true error {}° beyond the paper's ±0.5°", truth[i]);
    }
    // The serial link: about 400 Hz for 25 s, every sample there.
    let link = &run["imu_link"];
    let frames = f(link, &["frames"]);
    assert!((9_000.0..=10_200.0).contains(&frames), "{frames} MTData2 frames in 25 s at 400 Hz");
    assert_eq!(f(link, &["counter_gaps"]), 0.0, "{link}");
    assert_eq!(f(link, &["unusable"]), 0.0, "{link}");
    assert!(link["disconnected_at_tick"].is_null());
    assert!(text.contains("imu link:"), "the human report has the link line");
    assert_clean(&inst);
}

#[test]
fn line_noise_bad_checksums_and_split_frames_are_resynchronised_and_counted() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("hils-noise");
    let cfg = config(&dir, &[("window_start_s = 30.0", "window_start_s = 1.0"), NO_BOUNDS]);
    let inst = instance("n");
    let emu = Emulator::start(&cfg, &dir, &inst, &["--garbage-every", "40", "--corrupt-every", "60", "--split-every", "25"]);
    let (code, text, run) = up(&cfg, &dir, &inst, &["--duration", "5"], Duration::from_secs(60));
    let emu_text = emu.stop();
    println!("{text}\n{emu_text}");
    assert_eq!(code, Some(0), "{text}");
    let link = &run["imu_link"];
    let frames = f(link, &["frames"]);
    assert!(frames > 1_700.0, "{frames} frames in 5 s");
    // Every 60th frame's checksum broke: the decoder rejects it and resyncs on the next.
    let bad = f(link, &["bad_checksum"]);
    let expect_bad = frames / 59.0;
    assert!(bad >= 0.8 * expect_bad && bad <= 1.2 * expect_bad + 2.0, "{bad} bad checksums, about {expect_bad:.0} expected: {link}");
    // Each one is a device sample missing by the PacketCounter.
    let gaps = f(link, &["counter_gaps"]);
    assert!((gaps - bad).abs() <= 2.0, "gaps {gaps} vs bad checksums {bad}");
    // 13 noise bytes before every 40th frame, and each rejected frame's bytes.
    let garbage = f(link, &["garbage_bytes"]);
    assert!(garbage >= 13.0 * 0.8 * frames / 40.0 + 50.0 * bad, "{garbage} garbage bytes: {link}");
    // Split frames (4 pieces, 0.5 ms apart) decode whole: no frame cut short.
    assert!(f(link, &["truncated"]) <= 1.0, "{link}");
    assert!(text.contains("bad checksums"));
    assert_clean(&inst);
}

#[test]
fn a_device_that_stops_streaming_trips_the_attitude_imu_watchdog_and_the_run_reports_it() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("hils-stop");
    let cfg = config(&dir, &[("window_start_s = 30.0", "window_start_s = 1.0"), NO_BOUNDS]);
    let inst = instance("s");
    let emu = Emulator::start(&cfg, &dir, &inst, &["--stop-after-s", "3"]);
    let (code, text, run) = up(&cfg, &dir, &inst, &["--duration", "5"], Duration::from_secs(60));
    let emu_text = emu.stop();
    println!("{text}\n{emu_text}");
    assert_eq!(code, Some(0), "without bounds the faulted run completes: {text}");
    let link = &run["imu_link"];
    let silent = f(link, &["silent_from_tick"]);
    // The emulator's 3 s are the run's own clock (the newest actuator command's tick):
    // silent from tick ~1500 to the end, stale once the sample is older than
    // `stale_ticks`. (A starved emulator may also have been late before: that is
    // `first_stale_tick`, not this.)
    assert!((1_480.0..=1_580.0).contains(&silent), "silent from t = 3 s: stale from tick {silent} to the end");
    assert!(f(link, &["first_stale_tick"]) <= silent);
    assert!(f(link, &["stale_ticks"]) > 900.0, "held for the last 2 s: {link}");
    assert!(link["disconnected_at_tick"].is_null(), "silent, not unplugged");
    // The attitude loop cut the motors: IMU older than stale_ticks + imu_hold_ticks.
    let att = &run["faults"]["attitude"];
    assert!(f(att, &["failsafe_entries"]) >= 1.0, "motors safe: {att}");
    assert!(f(att, &["failsafe_ticks"]) > 900.0, "{att}");
    assert!(f(&run["faults"]["rig"], &["held_ticks"]) > 900.0);
    assert!(text.contains("fell silent"), "{text}");
    assert_clean(&inst);
}

#[test]
fn an_unplugged_device_is_reported_held_and_the_motors_are_cut() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("hils-unplug");
    let cfg = config(&dir, &[("window_start_s = 30.0", "window_start_s = 1.0"), NO_BOUNDS]);
    let inst = instance("u");
    let emu = Emulator::start(&cfg, &dir, &inst, &["--close-after-s", "3"]);
    let (code, text, run) = up(&cfg, &dir, &inst, &["--duration", "5"], Duration::from_secs(60));
    let emu_text = emu.stop();
    println!("{text}\n{emu_text}");
    assert!(emu_text.contains("unplugged"), "{emu_text}");
    assert_eq!(code, Some(0), "the rig never panics on an unplug: {text}");
    let link = &run["imu_link"];
    let at = f(link, &["disconnected_at_tick"]);
    assert!((1_480.0..=1_560.0).contains(&at), "unplugged at t = 3 s: tick {at}");
    assert!(f(link, &["stale_ticks"]) > 900.0, "the last sample held: {link}");
    let att = &run["faults"]["attitude"];
    assert!(f(att, &["failsafe_entries"]) >= 1.0, "motors safe: {att}");
    assert!(f(&run["faults"]["rig"], &["failsafe_entries"]) >= 1.0, "the rig reports the unplug as its fault");
    assert!(text.contains("disconnected (unplugged) at tick"), "{text}");
    assert_clean(&inst);
}

/// What a wrong baud rate delivers: bytes, never a valid frame (a pty that answers
/// every write with noise, as in the driver's own test).
fn noise_pty() -> (String, std::thread::JoinHandle<()>, kestrel_xsens::pty::Pty) {
    let pty = kestrel_xsens::pty::open_pty().unwrap();
    let path = pty.slave_path.clone();
    let mut master = std::fs::File::from(pty.master.try_clone().unwrap());
    let t = std::thread::spawn(move || {
        use std::io::Write;
        let mut buf = [0u8; 256];
        let mut x = 0x9E37_79B9u32;
        // Ends when the pair is dropped (EIO) or the write fails.
        while let Ok(n @ 1..) = master.read(&mut buf) {
            let noise: Vec<u8> = (0..n * 3)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    (x as u8) & 0xF7
                })
                .collect();
            if master.write_all(&noise).is_err() {
                return;
            }
        }
    });
    (path, t, pty)
}

#[test]
fn a_missing_device_a_wrong_baud_or_lockstep_is_bad_input_before_anything_flies() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("hils-bad");
    let inst = instance("b");
    // No device at the port.
    let cfg = config(&dir, &[]);
    let t = Instant::now();
    let (code, text, _) = up(&cfg, &dir, &inst, &[], Duration::from_secs(20));
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("field `rig.port`") && text.contains("No such file"), "{text}");
    assert!(text.contains(&format!("{}:", cfg.display())), "names the file and line: {text}");
    assert!(!text.contains("instance `"), "nothing started: {text}");
    assert!(t.elapsed() < Duration::from_secs(5));
    // A line of noise (a wrong baud rate): no valid frame within the config timeout.
    let (path, noise, pty) = noise_pty();
    let cfg = config(&dir, &[("config_timeout_ms = 500", "config_timeout_ms = 100")]);
    let s = std::fs::read_to_string(&cfg).unwrap().replace(&port_of(&dir).display().to_string(), &path);
    std::fs::write(&cfg, s).unwrap();
    let (code, text, _) = up(&cfg, &dir, &inst, &[], Duration::from_secs(20));
    drop(pty);
    noise.join().unwrap();
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("field `rig.baud`") && text.contains("wrong baud rate"), "{text}");
    assert!(!text.contains("instance `"), "nothing started: {text}");
    // A serial device cannot be lockstepped.
    let (code, text, _) = up(&cfg, &dir, &inst, &["--mode", "lockstep"], Duration::from_secs(20));
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("argument `--mode lockstep`") && text.contains("cannot be lockstepped"), "{text}");
    // And in the file: hils with the emulated backend.
    let cfg = config(&dir, &[("backend = \"xsens\"", "backend = \"emulated\"")]);
    let (code, text, _) = up(&cfg, &dir, &inst, &[], Duration::from_secs(20));
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("field `plant.mode`"), "{text}");
    assert_clean(&inst);
}
