//! Faults in a flying topology (realtime, where the watchdogs act): the actuator
//! side cuts to idle on its own when the attitude service dies, even with the
//! launcher frozen; a paused position loop trips the failsafe attitude, which is left
//! once the setpoints are back. Every test runs its own instance, ends every child
//! by its pid and checks that nothing is left behind.

use crate::support::{root, wait_flying, Scratch};

use kestrel_common::samples::status;
use kestrel_flightlog::LogContents;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// case1 without its bounds (a faulted flight is not held to the paper's) and with
/// the given window, in `dir`.
fn config(dir: &Path, window_start_s: f64) -> PathBuf {
    let s = std::fs::read_to_string(root().join("config/case1.toml")).unwrap();
    let s = s
        .replace("pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]", "")
        .replace("window_start_s = 30.0", &format!("window_start_s = {window_start_s}"));
    let p = dir.join("case1.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// Pids of the instance's service processes, by binary name.
fn services_of(inst: &str) -> Vec<(String, i32)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(c) = std::fs::read(e.path().join("cmdline")) else { continue };
        let args: Vec<String> = String::from_utf8_lossy(&c).split('\0').map(str::to_string).collect();
        let exe = args[0].rsplit('/').next().unwrap_or("").to_string();
        if exe.starts_with("kestrel-") && args.windows(2).any(|w| w[0] == "--instance" && w[1] == inst) {
            v.push((exe, pid));
        }
    }
    v
}

fn wait_services(inst: &str) -> Vec<(String, i32)> {
    let t = Instant::now();
    loop {
        let v = services_of(inst);
        if v.len() == 5 {
            return v;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "services of {inst} never all ran: {v:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn pid_of(procs: &[(String, i32)], exe: &str) -> i32 {
    procs.iter().find(|(n, _)| n == exe).unwrap_or_else(|| panic!("{exe} not running")).1
}

fn spawn_up(cfg: &Path, inst: &str, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(cfg)
        .args(["--instance", inst, "--mode", "realtime"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_exit(child: &mut Child, within: Duration) -> (Option<i32>, String) {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            let mut text = String::new();
            use std::io::Read;
            child.stdout.take().unwrap().read_to_string(&mut text).unwrap();
            child.stderr.take().unwrap().read_to_string(&mut text).unwrap();
            return (s.code(), text);
        }
        if t.elapsed() > within {
            let _ = child.kill();
            let _ = child.wait();
            panic!("kestrel up did not end within {within:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn assert_clean(inst: &str) {
    assert!(services_of(inst).is_empty(), "processes left behind");
    let files = kestrel_runtime::ipc::Bus::files_of(inst);
    assert!(files.is_empty(), "shared memory left behind: {files:?}");
}

#[test]
fn a_killed_attitude_service_makes_the_plant_cut_to_idle_on_its_own() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("faults-kill");
    let cfg = config(&dir.0, 1.0);
    let log = dir.0.join("kill.mcap");
    let inst = format!("fk{}", std::process::id());
    let mut up = spawn_up(&cfg, &inst, &["--duration", "8", "--log", log.to_str().unwrap()]);
    let procs = wait_services(&inst);
    wait_flying(&inst);
    std::thread::sleep(Duration::from_secs(1));
    // The launcher frozen: whatever follows, it cannot be what reacts.
    crate::support::signal(up.id() as i32, libc::SIGSTOP);
    crate::support::signal(pid_of(&procs, "kestrel-attitude"), libc::SIGKILL);
    std::thread::sleep(Duration::from_millis(1000));
    crate::support::signal(up.id() as i32, libc::SIGCONT);
    let (code, text) = wait_exit(&mut up, Duration::from_secs(30));
    println!("{text}");
    assert_eq!(code, Some(1), "a dead critical service fails the run");
    assert!(text.contains("attitude"), "the report names it: {text}");
    let c = LogContents::load(&log).expect("the log opens");
    let last_cmd = *c.actuator.keys().next_back().expect("commands before the kill");
    let first_cut = c
        .truth
        .iter()
        .find(|(_, t)| t.status & status::FAILSAFE != 0)
        .map(|(k, _)| *k)
        .expect("the plant flagged its cut on plant/truth");
    let hold = kestrel_common::config::FailsafeConfig::default().actuator_hold_ticks as u64;
    println!("last command at tick {last_cmd}, cut flagged at tick {first_cut} (hold {hold} ticks)");
    // The cut takes effect for tick last+hold+1 and shows on the next tick's truth.
    assert!(first_cut > last_cmd && first_cut <= last_cmd + hold + 2, "cut at {first_cut}, last command {last_cmd}");
    // With the motors at idle the lifts decay (20 ms lag): 0.2 s later they are gone.
    let later = c.truth.get(&(first_cut + 100)).expect("the plant kept flying its ticks");
    assert!(later.motor_force_n.iter().all(|f| *f < 0.05), "{:?}", later.motor_force_n);
    assert_clean(&inst);
}

#[test]
fn a_paused_position_loop_trips_the_failsafe_attitude_which_is_left_after_resume() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("faults-pause");
    let cfg = config(&dir.0, 1.0);
    let json = dir.0.join("run.json");
    let log = dir.0.join("pause.mcap");
    let inst = format!("fp{}", std::process::id());
    let mut up = spawn_up(&cfg, &inst, &["--duration", "14", "--json", json.to_str().unwrap(), "--log", log.to_str().unwrap()]);
    let procs = wait_services(&inst);
    wait_flying(&inst);
    // Hovering at 1 m by t ≈ 6 s (the lift takes 5 s); pause the position loop 1 s.
    std::thread::sleep(Duration::from_secs(6));
    let pos = pid_of(&procs, "kestrel-position");
    crate::support::signal(pos, libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(1));
    crate::support::signal(pos, libc::SIGCONT);
    let (code, text) = wait_exit(&mut up, Duration::from_secs(40));
    println!("{text}");
    assert_eq!(code, Some(0), "a paused service is a stale input, not the end of the flight");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let att = &v["faults"]["attitude"];
    let (entries, ticks) = (att["failsafe_entries"].as_u64().unwrap(), att["failsafe_ticks"].as_u64().unwrap());
    println!("attitude: {entries} failsafe entries, {ticks} ticks in failsafe, first fault at tick {}", att["first_fault_tick"]);
    assert!(entries >= 1, "the setpoint watchdog tripped");
    // 1 s is 500 ticks: at least the pause minus the timeout, plus the recovery ticks.
    assert!(ticks >= 400, "{ticks} ticks in failsafe");
    // After resume, the normal law flies again: the last seconds are on fresh inputs,
    // and the vehicle is back on its reference.
    let c = LogContents::load(&log).unwrap();
    let tail: Vec<_> = c.ticks.iter().filter(|j| j.truth.header.t_s() > 11.0).collect();
    assert!(!tail.is_empty());
    assert!(tail.iter().all(|j| j.actuator.status & status::FAILSAFE == 0), "still in failsafe at the end");
    let dev = |j: &&kestrel_common::join::JoinedTick| {
        let e = kestrel_common::metrics::position_error_m(&j.truth, &j.setpoint);
        e.iter().fold(0.0f64, |m, x| m.max(x.abs()))
    };
    let worst = c.ticks.iter().filter(|j| j.truth.header.t_s() > 6.0).map(|j| dev(&j)).fold(0.0, f64::max);
    let end = tail.iter().map(dev).fold(0.0, f64::max);
    println!("max position deviation after the pause {worst:.3} m; in the last 3 s {end:.3} m");
    assert!(end < 0.1, "not back on the reference: {end} m");
    // `kestrel report` finds the same failsafe in the log, from the samples' status bits.
    let rj = dir.0.join("report.json");
    let rep = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("report").arg(&log).arg("--json").arg(&rj).output().unwrap();
    println!("{}", String::from_utf8_lossy(&rep.stdout));
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&rj).unwrap()).unwrap();
    let logged = r["log_faults"]["ctrl/actuator"]["failsafe"].as_u64().unwrap_or(0);
    assert!(logged >= 400, "{logged} failsafe actuators in the log");
    assert!(r["log_faults"]["ctrl/actuator"]["first_tick"].as_u64().is_some());
    assert_clean(&inst);
}

#[test]
fn a_second_up_of_a_flying_instance_fails_at_once_and_leaves_the_first_flying() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("faults-lock");
    let cfg = config(&dir.0, 1.0);
    let inst = format!("fl{}", std::process::id());
    let mut first = spawn_up(&cfg, &inst, &["--duration", "4"]);
    wait_services(&inst);
    let t = Instant::now();
    let second = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(&cfg)
        .args(["--instance", &inst, "--mode", "realtime", "--duration", "4"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert!(err.contains("is taken"), "{err}");
    assert!(t.elapsed() < Duration::from_secs(2), "refused at once, not after a flight");
    let (code, text) = wait_exit(&mut first, Duration::from_secs(30));
    assert_eq!(code, Some(0), "the first flew on: {text}");
    assert_clean(&inst);
}

/// A lockstep case-1 run of 60 s with one `[[fault]]` of 1 s at t = 40 s.
fn lockstep_with_fault(dir: &Path, tag: &str, kind: &str, topic: &str) -> (Option<i32>, Value, String) {
    let mut s = std::fs::read_to_string(config(dir, 30.0)).unwrap();
    s += &format!("\n[[fault]]\nat_s = 40.0\nduration_s = 1.0\nkind = \"{kind}\"\ntopic = \"{topic}\"\n");
    let cfg = dir.join(format!("{tag}.toml"));
    std::fs::write(&cfg, s).unwrap();
    let json = dir.join(format!("{tag}.json"));
    let inst = format!("{tag}{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(&cfg)
        .args(["--instance", &inst, "--mode", "lockstep", "--duration", "60", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let v = serde_json::from_str(&std::fs::read_to_string(&json).unwrap_or_default()).unwrap_or(Value::Null);
    assert_clean(&inst);
    (out.status.code(), v, text)
}

#[test]
fn bad_samples_on_every_input_topic_are_all_rejected_and_the_flight_goes_on_reproducibly() {
    let _flights = crate::support::shared();
    let dir = Scratch::new("faults-nan");
    // Each input topic and the service that consumes it.
    let cases = [
        ("rig/state", "rig", "nan"),
        ("nav/position", "position", "inf"),
        ("imu/sample", "attitude", "range"),
        ("ctrl/attitude_setpoint", "attitude", "nan"),
        ("ctrl/actuator", "plant", "stale"),
    ];
    for (i, (topic, consumer, kind)) in cases.iter().enumerate() {
        let (code, v, text) = lockstep_with_fault(&dir.0, &format!("n{i}x"), kind, topic);
        assert_eq!(code, Some(0), "{topic}: the flight goes on\n{text}");
        assert_eq!(v["finite"], true, "{topic}");
        // 1 s at 500 Hz: every altered sample rejected by its consumer, none used.
        let rejected = v["faults"][consumer]["rejected_inputs"][topic].as_u64().unwrap_or(0);
        assert_eq!(rejected, 500, "{topic} ({kind}): {rejected} of 500 rejected by {consumer}\n{text}");
        let pos: Vec<f64> = serde_json::from_value(v["pos_err_max_m"].clone()).unwrap();
        // The errors are measured against the reference, not a corrupted sample: all
        // finite (a `null` here was a NaN, from an altered setpoint or actuator).
        for k in ["pos_err_max_m", "pos_err_rms_m", "att_err_max_deg", "att_err_rms_deg"] {
            let e: Vec<Option<f64>> = serde_json::from_value(v[k].clone()).unwrap();
            assert!(e.iter().all(|x| x.is_some_and(f64::is_finite)), "{topic} ({kind}): {k} = {e:?}");
        }
        // Lockstep: nothing is late. Held and failsafe ticks are counted as such.
        assert_eq!(v["ipc"]["deadline_misses"], 0, "{topic} ({kind}): a lockstep run has no misses\n{text}");
        println!("{kind} on {topic}: 500/500 rejected by {consumer}; max position error after t = 30 s {pos:?} m; faults {}", v["faults"]);
    }
    // A fault run in lockstep is reproducible bit for bit.
    let (_, a, _) = lockstep_with_fault(&dir.0, "ra", "nan", "ctrl/attitude_setpoint");
    let (_, b, _) = lockstep_with_fault(&dir.0, "rb", "nan", "ctrl/attitude_setpoint");
    assert_eq!(a["state_hash"], b["state_hash"]);
    assert_ne!(a["faults"]["attitude"]["failsafe_ticks"], 0);
}

#[test]
fn twenty_launcher_kills_at_random_moments_never_stop_the_next_start() {
    let _flights = crate::support::shared();
    let dir = Scratch::new("faults-kill20");
    let cfg = config(&dir.0, 1.0);
    let inst = format!("fr{}", std::process::id());
    // A deterministic "random" moment per cycle (no RNG dependency): 0 … 1.9 s after
    // the launcher starts — before, during and after the services connect.
    let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
    for cycle in 0..20 {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let delay = Duration::from_millis(seed % 1900);
        let mut up = spawn_up(&cfg, &inst, &["--duration", "30"]);
        std::thread::sleep(delay);
        crate::support::signal(up.id() as i32, libc::SIGKILL);
        let _ = up.wait();
        // The services end with their launcher (PR_SET_PDEATHSIG).
        let t = Instant::now();
        while !services_of(&inst).is_empty() {
            assert!(t.elapsed() < Duration::from_secs(10), "cycle {cycle}: services outlived their launcher");
            std::thread::sleep(Duration::from_millis(20));
        }
        // The next start of the same instance cleans up after it and flies.
        let json = dir.0.join("next.json");
        let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
            .arg("up")
            .arg(&cfg)
            .args(["--instance", &inst, "--mode", "lockstep", "--duration", "2", "--json"])
            .arg(&json)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "cycle {cycle} (killed after {delay:?}): {err}");
        assert_clean(&inst);
    }
}

#[test]
fn scenario_faults_the_launcher_and_publishers_carry_out_in_realtime() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("faults-scenario");
    let mut s = std::fs::read_to_string(config(&dir.0, 1.0)).unwrap();
    // The position loop paused 0.5 s during the lift, the IMU stream dropped for
    // 0.1 s, then the logger killed: the flight must ride out all three, each on its
    // own, 1 s apart.
    s += "\n[[fault]]\nat_s = 4.0\nduration_s = 0.5\nkind = \"pause\"\nservice = \"position\"\n";
    s += "\n[[fault]]\nat_s = 5.5\nduration_s = 0.1\nkind = \"drop\"\ntopic = \"imu/sample\"\n";
    s += "\n[[fault]]\nat_s = 6.5\nduration_s = 0.1\nkind = \"kill\"\nservice = \"logger\"\n";
    let cfg = dir.0.join("faults.toml");
    std::fs::write(&cfg, &s).unwrap();
    let json = dir.0.join("run.json");
    let log = dir.0.join("f.mcap");
    let inst = format!("fs{}", std::process::id());

    // In lockstep they are refused before anything starts, naming the first one.
    let o = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(&cfg)
        .args(["--instance", &inst, "--mode", "lockstep"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("field `fault[0].kind`") && err.contains("realtime only"), "{err}");
    assert!(kestrel_runtime::ipc::Bus::files_of(&inst).is_empty());

    let mut up = spawn_up(&cfg, &inst, &["--duration", "9", "--json", json.to_str().unwrap(), "--log", log.to_str().unwrap()]);
    let (code, text) = wait_exit(&mut up, Duration::from_secs(60));
    println!("{text}");
    assert_eq!(code, Some(0), "{text}");
    for what in ["pause of position", "kill of logger", "restarted into segment 1"] {
        assert!(text.contains(what), "{what}: {text}");
    }
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let att = &v["faults"]["attitude"];
    println!("attitude faults: {att}");
    // The pause trips the setpoint watchdog (failsafe attitude), the dropped IMU the
    // IMU watchdog (motors safe): two entries at least.
    assert!(att["failsafe_entries"].as_u64().unwrap() >= 2, "{att}");
    assert_eq!(v["logger_restarts"].as_array().map(Vec::len), Some(1));
    // The flight came back: the last 1.5 s of the second segment are on fresh inputs.
    let c = LogContents::load(&log.with_extension("1.mcap")).unwrap();
    let tail: Vec<_> = c.ticks.iter().filter(|j| j.truth.header.t_s() > 7.5).collect();
    assert!(!tail.is_empty());
    assert!(tail.iter().all(|j| j.actuator.status & status::FAILSAFE == 0), "still in failsafe at the end");
    assert_clean(&inst);
}
