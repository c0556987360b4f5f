//! The paper's virtual clients (`--flightgear`, `--kml`, `kestrel flightgear`,
//! `kestrel kml`), checked with code we did not write (tools/tests/ground_check.py):
//! FlightGear's packet decoded with Python's `struct` from its published layout, the
//! KML validated against the KML 2.2 schema and parsed by fastkml, both compared with
//! the log through the mcap reader and pymap3d. Each flight is its own instance,
//! every child is ended by its pid, and nothing is left behind.

use crate::support::{assert_clean, root, Scratch};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn kestrel() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kestrel"))
}

/// The checker's Python, None (said) when the packages install-deps.sh installs are
/// missing.
fn python() -> Option<Command> {
    let ok = Command::new("python3")
        .args(["-c", "import fastkml, lxml, pymap3d, mcap, mcap_ros2.decoder"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        println!("skipped: python3 with fastkml, lxml, pymap3d and mcap-ros2-support is not installed (tools/scripts/install-deps.sh installs them)");
        return None;
    }
    let mut c = Command::new("python3");
    c.arg(root().join("tools/tests/ground_check.py"));
    Some(c)
}

/// The origin the flights are placed at (not the default: the test sees it used).
const ORIGIN: [&str; 3] = ["47.26", "11.35", "574.0"];

/// case1 with its window from 1 s and no bounds, at [`ORIGIN`]; `with_failsafe`, with
/// a NaN burst on the IMU at 1.5 s (the attitude loop's failsafe: a placemark in the
/// KML; `kestrel sim` flies no faults, so such a flight has no sim hash to keep).
fn scenario(dir: &Path, with_failsafe: bool) -> PathBuf {
    let s = std::fs::read_to_string(root().join("config/case1.toml")).unwrap();
    let s = s
        .replace("pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]", "")
        .replace("window_start_s = 30.0", "window_start_s = 1.0");
    let mut s = format!("{s}\n[ground]\norigin = {{ lat_deg = {}, lon_deg = {}, alt_m = {} }}\n", ORIGIN[0], ORIGIN[1], ORIGIN[2]);
    if with_failsafe {
        s += "\n[[fault]]\nat_s = 1.5\nduration_s = 0.2\nkind = \"nan\"\ntopic = \"imu/sample\"\n";
    }
    let p = dir.join("case1_ground.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// ground_check.py's UDP receiver: started, its port read.
struct Receiver {
    child: Child,
    port: u16,
    packets: PathBuf,
}

impl Receiver {
    fn start(mut py: Command, packets: PathBuf) -> Receiver {
        let mut child = py.arg("fg-recv").arg(&packets).stdout(Stdio::piped()).spawn().unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        Receiver { port: line.trim().parse().unwrap(), child, packets }
    }

    /// Ended (it stops a second after the last packet), its packets' file.
    fn finish(mut self) -> PathBuf {
        let t = std::time::Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            if t.elapsed() > std::time::Duration::from_secs(70) {
                let _ = self.child.kill();
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        self.packets
    }
}

fn json_of(out: &std::process::Output) -> Value {
    assert!(out.status.success(), "the checker failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("checker output {e}: {}", String::from_utf8_lossy(&out.stdout)))
}

fn run_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn sim_hash(cfg: &Path, dir: &Path) -> Value {
    let json = dir.join("sim.json");
    let sim = kestrel().arg("sim").arg(cfg).args(["--duration", "4"]).arg("--json").arg(&json).output().unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    run_json(&json)["state_hash"].clone()
}

fn check_fg(py: Command, packets: &Path, log: &Path) -> Value {
    let mut py = py;
    json_of(&py.arg("fg").arg(packets).arg(log).args(ORIGIN).arg("9.0e-6").output().unwrap())
}

fn check_kml(py: Command, kml: &Path, log: &Path) -> Value {
    let mut py = py;
    json_of(&py.arg("kml").arg(kml).arg(log).args(ORIGIN).arg("10").output().unwrap())
}

/// Every FlightGear packet: FGNetFDM v24's size and version, each filled field equal
/// to the log's truth at one tick, 60 of them per flown second.
fn assert_packets_match(v: &Value, what: &str) {
    assert_eq!(v["sizes"], serde_json::json!([408]), "{what}: {v}");
    let n = v["packets"].as_u64().unwrap();
    assert!((239..=241).contains(&n), "{what}: 4 s at 60 Hz, got {n}: {v}");
    assert_eq!(v["matched"].as_u64(), Some(n), "{what}: {v}");
    assert_eq!(v["first_seq"], 0, "{what}: {v}");
    // 500 Hz ticks at 60 Hz: every 8th or 9th.
    assert_eq!(v["seq_steps"], serde_json::json!([8, 9]), "{what}: {v}");
}

/// The KML: schema-valid, a point per sample at 10 Hz whose time, coordinates and
/// angles are the log's, and a placemark at the start, the end and the failsafe entry
/// (where the vehicle was at its tick); `dated_from_log`, the first point's time is the
/// log's recorded start.
fn assert_kml_matches(v: &Value, what: &str, dated_from_log: bool) {
    assert_eq!(v["valid"], true, "{what}: {v}");
    assert_eq!(v["altitude_mode"], "AltitudeMode.absolute", "{what}");
    assert_eq!(v["points"], 40, "{what}: 4 s at 10 Hz: {v}");
    assert_eq!(v["points"], v["expected_points"], "{what}: {v}");
    assert_eq!(v["seqs_as_expected"], true, "{what}: {v}");
    assert_eq!(v["mismatched"], serde_json::json!([]), "{what}: {v}");
    assert_eq!(v["failsafe_entries_in_log"], 1, "{what}: the NaN burst is one failsafe entry: {v}");
    assert_eq!(v["marks"], serde_json::json!({"start": 1, "failsafe 1": 1, "end": 1}), "{what}: {v}");
    assert_eq!(v["failsafe_at_entry"], serde_json::json!([true]), "{what}: {v}");
    if dated_from_log {
        assert_eq!(v["first_when_is_log_start"], true, "{what}: {v}");
    }
    assert_eq!(v["start_at_first_point"], true, "{what}: {v}");
    assert_eq!(v["end_at_last_sample"], true, "{what}: {v}");
    assert!(v["reference_points"].as_u64().unwrap() > 2, "{what}: {v}");
}

#[test]
fn flightgear_and_kml_carry_the_flight_live_and_from_its_log_as_independent_decoders_read_it() {
    let _flights = crate::support::shared();
    let Some(py) = python() else { return };
    let dir = Scratch::new("ground");
    let cfg = scenario(&dir.0, true);
    let (log, json, live_kml) = (dir.0.join("f.mcap"), dir.0.join("run.json"), dir.0.join("live.kml"));
    let inst = format!("gf{}", std::process::id());
    let rx = Receiver::start(python().unwrap(), dir.0.join("live.json"));
    let up = kestrel()
        .arg("up")
        .arg(&cfg)
        .args(["--duration", "4", "--instance", &inst, "--flightgear", &format!("127.0.0.1:{}", rx.port), "--kml"])
        .arg(&live_kml)
        .arg("--log")
        .arg(&log)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let packets = rx.finish();
    assert_eq!(up.status.code(), Some(0), "{}", String::from_utf8_lossy(&up.stderr));
    assert_clean(&inst);
    assert_packets_match(&check_fg(python().unwrap(), &packets, &log), "live");
    assert_kml_matches(&check_kml(py, &live_kml, &log), "live KML", false);
    let run = run_json(&json);
    let link = &run["ground_link"];
    assert_eq!(link["flightgear"]["send_errors"], 0, "{link}");
    assert!(link["kml"]["writes"].as_u64().unwrap() >= 2, "written at the start and the end: {link}");

    // From the log: the same document, and the flight replayed 20× as fast.
    let kml = dir.0.join("log.kml");
    let out = kestrel().arg("kml").arg(&log).arg("-o").arg(&kml).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("40 track points at 10 Hz"));
    assert_kml_matches(&check_kml(python().unwrap(), &kml, &log), "kestrel kml", true);
    let rx = Receiver::start(python().unwrap(), dir.0.join("replay.json"));
    let replay = kestrel().arg("flightgear").arg(&log).args(["--speed", "20", "--to", &format!("127.0.0.1:{}", rx.port)]).output().unwrap();
    let packets = rx.finish();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    assert_packets_match(&check_fg(python().unwrap(), &packets, &log), "kestrel flightgear");
}

#[test]
fn a_lockstep_flight_whose_flightgear_peer_is_gone_keeps_the_simulators_state_hash() {
    let _flights = crate::support::shared();
    let dir = Scratch::new("fg-gone");
    let cfg = scenario(&dir.0, false);
    // A port nobody listens on: each packet is refused (ICMP port unreachable).
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let (json, kml) = (dir.0.join("run.json"), dir.0.join("f.kml"));
    let inst = format!("gg{}", std::process::id());
    let up = kestrel()
        .arg("up")
        .arg(&cfg)
        .args(["--duration", "4", "--instance", &inst, "--flightgear", &format!("127.0.0.1:{port}"), "--kml"])
        .arg(&kml)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert_eq!(up.status.code(), Some(0), "{}", String::from_utf8_lossy(&up.stderr));
    assert_clean(&inst);
    let run = run_json(&json);
    let fg = &run["ground_link"]["flightgear"];
    let (sent, errors) = (fg["sent"].as_u64().unwrap(), fg["send_errors"].as_u64().unwrap());
    assert!(errors > 0, "the refusals are counted: {fg}");
    assert!((239..=241).contains(&(sent + errors)), "every frame was tried: {fg}");
    assert!(String::from_utf8_lossy(&up.stderr).contains("send error(s)"), "and said");
    assert_eq!(run["state_hash"], sim_hash(&cfg, &dir.0), "a gone peer changed the flight");
    let names: Vec<_> = std::fs::read_dir(&dir.0).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().to_string()).collect();
    assert!(!names.iter().any(|n| n.contains(".partial")), "no temporary KML left: {names:?}");
}

#[test]
fn a_bad_ground_link_argument_exits_2_naming_it_before_anything_flies() {
    let dir = Scratch::new("ground-bad");
    let cfg = scenario(&dir.0, false);
    let missing = dir.0.join("no/such/dir/f.kml");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["up".into(), cfg.display().to_string(), "--kml".into(), missing.display().to_string()], "argument `--kml"),
        (vec!["up".into(), cfg.display().to_string(), "--flightgear".into(), "192.0.2.7:5500".into()], "--allow-remote"),
        (vec!["up".into(), cfg.display().to_string(), "--flightgear".into(), "nowhere".into()], "argument `--flightgear`"),
        (vec!["up".into(), cfg.display().to_string(), "--mavlink".into(), "udpout:192.0.2.7:14550".into()], "arm the motors"),
        (vec!["up".into(), cfg.display().to_string(), "--mavlink".into(), "udpout:nowhere".into()], "argument `--mavlink`"),
        (vec!["kml".into(), dir.0.join("none.mcap").display().to_string(), "-o".into(), dir.0.join("x.kml").display().to_string()], "none.mcap"),
        (vec!["kml".into(), cfg.display().to_string(), "-o".into(), dir.0.join("x.kml").display().to_string(), "--rate".into(), "0".into()], "--rate 0"),
        (vec!["flightgear".into(), cfg.display().to_string(), "--speed".into(), "0".into()], "--speed 0"),
    ];
    for (args, named) in cases {
        let out = kestrel().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?} names {named}: {err}");
    }
    assert!(!dir.0.join("x.kml").exists(), "nothing written");
}

/// ground_check.py's pymavlink ground station: started, its port read.
struct GroundStation {
    rx: Receiver,
}

impl GroundStation {
    fn start(out: PathBuf, arm: bool) -> GroundStation {
        let mut py = python().unwrap();
        py.arg("mav-gcs").arg(&out);
        if arm {
            py.arg("--arm");
        }
        let mut child = py.stdout(Stdio::piped()).spawn().unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        GroundStation { rx: Receiver { port: line.trim().parse().unwrap(), child, packets: out } }
    }

    fn finish(self) -> Value {
        serde_json::from_str(&std::fs::read_to_string(self.rx.finish()).unwrap()).unwrap()
    }
}

#[test]
fn a_pymavlink_ground_station_reads_every_telemetry_message_as_the_log_holds_it_and_the_flight_keeps_its_hash() {
    let _flights = crate::support::shared();
    let Some(py) = python() else { return };
    if !Command::new("python3").args(["-c", "import pymavlink"]).status().is_ok_and(|s| s.success()) {
        println!("skipped: pymavlink is not installed (tools/scripts/install-deps.sh installs it)");
        return;
    }
    let dir = Scratch::new("mavlink");
    let cfg = scenario(&dir.0, false);
    let (log, json) = (dir.0.join("f.mcap"), dir.0.join("run.json"));
    let inst = format!("gm{}", std::process::id());
    let gcs = GroundStation::start(dir.0.join("gcs.json"), false);
    let up = kestrel()
        .arg("up")
        .arg(&cfg)
        .args(["--duration", "4", "--instance", &inst, "--mavlink", &format!("udpout:127.0.0.1:{}", gcs.rx.port), "--log"])
        .arg(&log)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let got = gcs.rx.finish();
    assert_eq!(up.status.code(), Some(0), "{}", String::from_utf8_lossy(&up.stderr));
    assert_clean(&inst);
    let mut py = py;
    let v = json_of(&py.arg("mav-check").arg(&got).arg(&log).args(ORIGIN).output().unwrap());
    for kind in ["ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "HIGHRES_IMU", "SERVO_OUTPUT_RAW"] {
        // 4 s of flight at [ground] mavlink_rate_hz = 10, each checked against the log.
        assert_eq!(v["counts"][kind], 40, "{kind}: {v}");
        assert_eq!(v["checked"][kind], 40, "{kind}: {v}");
    }
    assert_eq!(v["mismatched"], serde_json::json!([]), "{v}");
    assert_eq!(v["heartbeat_types"], serde_json::json!([2]), "MAV_TYPE_QUADROTOR: {v}");
    assert!(v["sys_status"].as_u64().unwrap() >= 1, "{v}");
    let run = run_json(&json);
    assert_eq!(run["ground_link"]["mavlink"]["send_errors"], 0, "{}", run["ground_link"]);
    assert_eq!(run["state_hash"], sim_hash(&cfg, &dir.0), "the link changed the flight");
}

/// A realtime flight of `scenario` armed by command (`extra` in its [motors]), with the
/// ground station arming it: what it received, and the run.
fn arm_over_mavlink(dir: &Scratch, tag: &str, extra: &str) -> (Value, Value) {
    let s = std::fs::read_to_string(scenario(&dir.0, false)).unwrap().replacen("mode = \"lockstep\"", "mode = \"realtime\"", 1);
    let cfg = dir.0.join(format!("{tag}.toml"));
    std::fs::write(&cfg, format!("{s}\n[motors]\narming = \"command\"\n{extra}")).unwrap();
    let json = dir.0.join(format!("{tag}.json"));
    let inst = format!("g{tag}{}", std::process::id());
    let gcs = GroundStation::start(dir.0.join(format!("{tag}-gcs.json")), true);
    let up = kestrel()
        .arg("up")
        .arg(&cfg)
        .args(["--duration", "5", "--instance", &inst, "--mavlink", &format!("udpout:127.0.0.1:{}", gcs.rx.port), "--json"])
        .arg(&json)
        .output()
        .unwrap();
    let got = gcs.finish();
    assert_eq!(up.status.code(), Some(0), "{}", String::from_utf8_lossy(&up.stderr));
    assert_clean(&inst);
    (got, run_json(&json))
}

const MAV_RESULT_ACCEPTED: u64 = 0;
const MAV_RESULT_DENIED: u64 = 2;
const MAV_RESULT_IN_PROGRESS: u64 = 5;
const MAV_MODE_FLAG_SAFETY_ARMED: u64 = 128;

#[test]
fn a_ground_stations_arm_goes_through_the_arming_path_accepted_or_denied_with_its_reason_and_garbage_is_dropped() {
    let _one = crate::support::exclusive();
    if python().is_none() || !Command::new("python3").args(["-c", "import pymavlink"]).status().is_ok_and(|s| s.success()) {
        println!("skipped: pymavlink is not installed (tools/scripts/install-deps.sh installs it)");
        return;
    }
    let dir = Scratch::new("mav-arm");
    let armed = |hb: &Value| hb["base_mode"].as_u64().unwrap() & MAV_MODE_FLAG_SAFETY_ARMED != 0;

    let (got, run) = arm_over_mavlink(&dir, "ok", "");
    // IN_PROGRESS at once, then the answer.
    let acks: Vec<(u64, u64)> = got["acks"].as_array().unwrap().iter().map(|a| (a["command"].as_u64().unwrap(), a["result"].as_u64().unwrap())).collect();
    assert_eq!(acks, [(400, MAV_RESULT_IN_PROGRESS), (400, MAV_RESULT_ACCEPTED)], "{got}");
    // The attitude loop's own change of state, not only the answer.
    assert!(got["statustexts"].as_array().unwrap().iter().any(|t| t.as_str().unwrap() == "arming state: armed"), "{}", got["statustexts"]);
    let hb = got["messages"]["HEARTBEAT"].as_array().unwrap();
    assert!(!armed(&hb[0]) && armed(hb.last().unwrap()), "disarmed, then armed: {hb:?}");
    let m = &run["ground_link"]["mavlink"];
    assert_eq!((m["malformed"].as_u64(), m["arm_accepted"].as_u64()), (Some(1), Some(1)), "the garbage counted, the flight went on: {m}");

    // Tilted past the arming limit (0°: the IMU's noise is tilt enough).
    let (got, run) = arm_over_mavlink(&dir, "tilt", "arm_max_tilt_deg = 0.0\n");
    let acks: Vec<u64> = got["acks"].as_array().unwrap().iter().map(|a| a["result"].as_u64().unwrap()).collect();
    assert_eq!(acks, [MAV_RESULT_IN_PROGRESS, MAV_RESULT_DENIED], "{got}");
    // A long answer comes in several STATUSTEXTs, split between words.
    let texts: Vec<&str> = got["statustexts"].as_array().unwrap().iter().map(|t| t.as_str().unwrap()).collect();
    assert!(texts.join(" ").contains("arming refused: attitude outside the arming limits (roll"), "the reason: {texts:?}");
    assert!(got["messages"]["HEARTBEAT"].as_array().unwrap().iter().all(|h| !armed(h)), "never armed");
    let servos = got["messages"]["SERVO_OUTPUT_RAW"].as_array().unwrap();
    assert!(servos.iter().all(|s| (1..=4).all(|i| s[format!("servo{i}_raw")] == 1000)), "every motor at its minimum");
    assert_eq!(run["ground_link"]["mavlink"]["arm_denied"], 1, "{}", run["ground_link"]);
}
