//! `kestrel replay`: a lockstep and a realtime flight's log, faults included, reproduced bit for bit
//! by today's code; a gain change shows where it first diverges.

use crate::support::{root, Scratch};

use std::process::Command;

fn kestrel(args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_kestrel")).args(args).output().unwrap();
    (o.status.code(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

/// config/case1.toml without its bounds, its metrics from 1 s: a short flight's.
fn case1_short() -> String {
    std::fs::read_to_string(root().join("config/case1.toml"))
        .unwrap()
        .replace("pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]", "")
        .replace("window_start_s = 30.0", "window_start_s = 1.0")
}

/// `kestrel replay LOG --json` into `dir`, which must reproduce every output: the
/// JSON's output comparisons.
fn replays_bit_for_bit(dir: &Scratch, log: &std::path::Path) -> Vec<serde_json::Value> {
    let json = dir.0.join("replay.json");
    let (code, text) = kestrel(&["replay", log.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("every logged ctrl/* sample reproduced bit for bit"), "{text}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    r["outputs"].as_array().unwrap().clone()
}

#[test]
fn a_logged_flight_with_faults_replays_bit_for_bit_and_a_gain_change_is_located() {
    let _flights = crate::support::shared();
    let dir = Scratch::new("replay");
    let base = case1_short();
    // A setpoint the position task's own injector corrupts (replayed by the same
    // injector), and an IMU stream gone stale (in the log, rejected by the same gate).
    let faulted = base.clone()
        + "\n[[fault]]\nat_s = 2.0\nduration_s = 0.5\nkind = \"nan\"\ntopic = \"ctrl/attitude_setpoint\"\n"
        + "\n[[fault]]\nat_s = 3.5\nduration_s = 0.3\nkind = \"stale\"\ntopic = \"imu/sample\"\n";
    let cfg = dir.0.join("faulted.toml");
    std::fs::write(&cfg, &faulted).unwrap();
    let log = dir.0.join("flight.mcap");
    let inst = format!("rp{}", std::process::id());
    let (code, text) = kestrel(&["up", cfg.to_str().unwrap(), "--instance", &inst, "--mode", "lockstep", "--duration", "5", "--log", log.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("failsafe"), "the faults were flown: {text}");

    for o in replays_bit_for_bit(&dir, &log) {
        assert_eq!(o["compared"], 2500, "{o}");
        assert_eq!(o["identical"], 2500, "{o}");
    }

    // A stiffer roll gain from t = 0 on: the actuator differs from tick 0 or 1, the
    // setpoints (the outer loop) do not.
    let (stiffer, json) = (dir.0.join("stiffer.toml"), dir.0.join("stiffer.json"));
    std::fs::write(&stiffer, faulted.replace("k_r = [6.0, 6.0, 4.0]", "k_r = [6.5, 6.0, 4.0]")).unwrap();
    let (code, text) = kestrel(&["replay", log.to_str().unwrap(), "--config", stiffer.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    assert_eq!(code, Some(0), "a difference is the answer, not a failure: {text}");
    assert!(text.contains("first diverges at tick"), "{text}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let (sp, act) = (&r["outputs"][0], &r["outputs"][1]);
    assert_eq!(sp["identical"], 2500, "{sp}");
    assert!(act["first_divergence"]["tick"].as_u64().unwrap() <= 1, "{act}");
    assert!(act["first_divergence"]["field"].as_str().unwrap().starts_with("tau_n"), "{act}");
    assert!(act["max_abs_diff"].as_f64().unwrap() > 0.0, "{act}");
    assert!(kestrel_runtime::ipc::Bus::files_of(&inst).is_empty());

    // A log that is not there is bad input.
    let (code, text) = kestrel(&["replay", dir.0.join("missing.mcap").to_str().unwrap()]);
    assert_eq!(code, Some(2), "{text}");
}

/// A realtime flight decides ticks on the clock: a paused position loop (the
/// attitude loop holds its setpoint, and the position loop loses navigation samples
/// to its full queue), a paused attitude loop (it skips ticks and loses inputs), a
/// dropped IMU stream, stale navigation samples and NaN IMU samples. Each command
/// says what it was decided on, and the replay reproduces every one bit for bit.
#[test]
fn a_realtime_flight_with_stalls_and_lost_samples_replays_bit_for_bit() {
    let _cpus = crate::support::exclusive();
    let dir = Scratch::new("replay-rt");
    let faults = [
        ("1.0", "0.03", "pause", "service = \"position\""),
        ("1.3", "0.03", "pause", "service = \"attitude\""),
        ("1.6", "0.01", "drop", "topic = \"imu/sample\""),
        ("1.8", "0.01", "stale", "topic = \"nav/position\""),
        ("2.0", "0.01", "nan", "topic = \"imu/sample\""),
    ];
    let mut cfg = case1_short();
    for (at, d, kind, target) in faults {
        cfg += &format!("\n[[fault]]\nat_s = {at}\nduration_s = {d}\nkind = \"{kind}\"\n{target}\n");
    }
    let path = dir.0.join("stalls.toml");
    std::fs::write(&path, cfg).unwrap();
    let log = dir.0.join("rt.mcap");
    let inst = format!("rr{}", std::process::id());
    let (code, text) = kestrel(&["up", path.to_str().unwrap(), "--instance", &inst, "--mode", "realtime", "--duration", "2.5", "--log", log.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("attitude: ") && text.contains("ticks held"), "the loop decided ticks on the clock: {text}");

    for o in replays_bit_for_bit(&dir, &log) {
        assert!(o["compared"].as_u64().unwrap() > 1150, "nearly every tick has its output: {o}");
        assert_eq!(o["identical"], o["compared"], "{o}");
        assert_eq!(o["only_in_log"], 0, "{o}");
    }
    assert!(kestrel_runtime::ipc::Bus::files_of(&inst).is_empty());
}
