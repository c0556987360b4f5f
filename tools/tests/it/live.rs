//! The live ground link (`kestrel up --foxglove`, `kestrel bridge`), checked with a
//! client we did not write: Python's `websockets` speaking the Foxglove WebSocket
//! protocol and mcap-ros2-support's CDR decoder (tools/tests/live_client.py).
//! Every test flies its own instance, ends every child by its pid and checks that
//! nothing is left behind.

use crate::support::{assert_clean, root, Scratch};

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn kestrel() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kestrel"))
}

/// Python with the packages tools/scripts/install-deps.sh installs; None (and say so) when
/// they are missing.
fn python() -> Option<Command> {
    let ok = Command::new("python3")
        .args(["-c", "import websockets, mcap_ros2.decoder, mcap"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        println!("skipped: python3 with websockets and mcap-ros2-support is not installed (tools/scripts/install-deps.sh installs them)");
        return None;
    }
    let mut c = Command::new("python3");
    c.arg(root().join("tools/tests/live_client.py"));
    Some(c)
}

/// `kestrel up … --foxglove 127.0.0.1:0` started; its ws:// URL from its stderr (the
/// rest of which is collected for the test's messages).
struct Flight {
    child: Child,
    url: String,
    stderr: std::sync::mpsc::Receiver<String>,
}

/// case1 with its error window from 1 s and no bounds (a short realtime flight on a
/// loaded machine is not held to the paper's), in `dir`.
fn short_case1(dir: &Path) -> std::path::PathBuf {
    let s = std::fs::read_to_string(root().join("config/case1.toml")).unwrap();
    let s = s
        .replace("pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]", "")
        .replace("window_start_s = 30.0", "window_start_s = 1.0");
    let p = dir.join("case1_short.toml");
    std::fs::write(&p, s).unwrap();
    p
}

impl Flight {
    fn start(inst: &str, config: &Path, args: &[&str]) -> Flight {
        let mut child = kestrel()
            .arg("up")
            .arg(config)
            .args(["--instance", inst, "--foxglove", "127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let err = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(err).lines().map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        let t = Instant::now();
        let mut seen = Vec::new();
        loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(l) => {
                    if let Some(at) = l.find("ws://") {
                        let url = l[at..].split_whitespace().next().unwrap().to_string();
                        return Flight { child, url, stderr: rx };
                    }
                    seen.push(l);
                }
                Err(_) if t.elapsed() > Duration::from_secs(30) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    panic!("the ground link never listened: {seen:?}");
                }
                Err(_) => {}
            }
        }
    }

    /// Its exit code, stdout and stderr, within `limit` (killed by its pid past it).
    fn finish(mut self, limit: Duration) -> (Option<i32>, String, String) {
        let t = Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            if t.elapsed() > limit {
                let _ = self.child.kill();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let out = self.child.wait_with_output().unwrap();
        let err: Vec<String> = self.stderr.try_iter().collect();
        (out.status.code(), String::from_utf8_lossy(&out.stdout).to_string(), err.join("\n"))
    }
}

fn json_line(out: &Output) -> Value {
    assert!(out.status.success(), "the client failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("client output {e}: {}", String::from_utf8_lossy(&out.stdout)))
}

/// `kestrel sim` of case 1: the state hash every lockstep flight of it must have.
fn sim_hash(dir: &Scratch) -> Value {
    let json = dir.0.join("sim.json");
    let sim = kestrel().arg("sim").arg(root().join("config/case1.toml")).arg("--json").arg(&json).output().unwrap();
    assert!(sim.status.success());
    run_json(&json)["state_hash"].clone()
}

fn run_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn an_independent_client_receives_the_logged_channels_live_and_their_values_equal_the_log() {
    let _flights = crate::support::shared();
    let Some(mut py) = python() else { return };
    let dir = Scratch::new("live");
    let log = dir.0.join("case1.mcap");
    let json = dir.0.join("run.json");
    let inst = format!("lv{}", std::process::id());
    // plant/truth capped at 50 Hz for the client, as for a remote one.
    let cfg = dir.0.join("case1_rate.toml");
    let text = std::fs::read_to_string(root().join("config/case1.toml")).unwrap() + "\n[ground]\nrate_hz = { \"plant/truth\" = 50.0 }\n";
    std::fs::write(&cfg, text).unwrap();
    let f = Flight::start(&inst, &cfg, &["--log", log.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    let client = py.args(["check", &f.url]).arg(&log).output().unwrap();
    let (code, _, err) = f.finish(Duration::from_secs(120));
    assert_eq!(code, Some(0), "{err}");
    let v = json_line(&client);
    println!("{v}");
    assert_eq!(v["server"], format!("kestrel {inst}"));
    // The log's channels: its ros2msg schemas and CDR, and the 3D view in protobuf.
    let schemas = v["schemas"].as_object().unwrap();
    assert_eq!(schemas["plant/truth"], serde_json::json!(["cdr", "ros2msg", "kestrel_msgs/msg/PlantTruth"]));
    assert_eq!(schemas["/tf"], serde_json::json!(["protobuf", "protobuf", "foxglove.FrameTransform"]));
    assert_eq!(schemas["/scene"], serde_json::json!(["protobuf", "protobuf", "foxglove.SceneUpdate"]));
    for t in kestrel_common::topology::data_topic_names() {
        assert!(schemas.contains_key(t), "{t} is not advertised");
    }
    // Every value the client decoded equals the log's at the same tick.
    for t in ["plant/truth", "ctrl/actuator", "ctrl/attitude_setpoint", "nav/position"] {
        let received = v["received"][t].as_u64().unwrap();
        assert!(received >= 100, "{t}: only {received} messages live");
        assert_eq!(v["matched"][t].as_u64(), Some(received), "{t}: {}", v["mismatched"]);
    }
    assert_eq!(v["mismatched"].as_array().map(Vec::len), Some(0));
    // The rate limit: plant/truth at most every 10th tick (50 Hz of 500), the others
    // unlimited.
    assert!(v["min_seq_step"]["plant/truth"].as_u64().unwrap() >= 10, "{}", v["min_seq_step"]);
    assert_eq!(v["min_seq_step"]["ctrl/actuator"].as_u64(), Some(1), "{}", v["min_seq_step"]);
    // The run reports the link; the flight is the one `kestrel sim` flies.
    let run = run_json(&json);
    assert_eq!(run["ground_link"]["clients_connected"], 1, "{}", run["ground_link"]);
    assert_eq!(run["state_hash"], sim_hash(&dir), "the link changed the flight");
    assert_clean(&inst);
}

#[test]
fn a_client_that_never_reads_is_decimated_the_flight_completes_and_the_drops_are_counted() {
    let _flights = crate::support::shared();
    let Some(mut py) = python() else { return };
    let dir = Scratch::new("stall");
    let json = dir.0.join("run.json");
    let inst = format!("ls{}", std::process::id());
    let f = Flight::start(&inst, &root().join("config/case1.toml"), &["--json", json.to_str().unwrap()]);
    // Reads nothing until the whole lockstep flight is over.
    let mut client = py.args(["stall", &f.url]).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().unwrap();
    let (code, stdout, err) = f.finish(Duration::from_secs(120));
    assert_eq!(code, Some(0), "a stalled client does not stop the flight: {err}");
    // Now it reads what is left for it, until the closed connection ends.
    {
        use std::io::Write;
        let _ = client.stdin.take().unwrap().write_all(b"go\n");
    }
    let t = Instant::now();
    while client.try_wait().unwrap().is_none() && t.elapsed() < Duration::from_secs(40) {
        std::thread::sleep(Duration::from_millis(50));
    }
    if client.try_wait().unwrap().is_none() {
        let _ = client.kill();
    }
    let late = json_line(&client.wait_with_output().unwrap());
    let run = run_json(&json);
    let g = &run["ground_link"];
    println!("{g}\n{err}");
    let offered: u64 = g["offered"].as_object().unwrap().values().map(|x| x.as_u64().unwrap()).sum();
    // The whole flight's samples were offered; the client's queue held at most its
    // backlog, so the rest was dropped, and the SDK said so.
    assert!(offered > 100_000, "offered {offered}");
    let received = late["received"].as_u64().unwrap();
    println!("the stalled client was offered {offered} messages and received {received}: {} dropped", offered - received.min(offered));
    // What it still got is what the kernel's socket buffers and its queue held (some
    // tens of thousands of small messages, whatever the flight), and the link offers
    // per wall second: the faster the lockstep flight, the fewer it offers, so the
    // share kept is bounded loosely.
    assert!(received < offered / 4, "a client that read nothing got {received} of {offered}");
    assert!(g["slow_client_reports"].as_u64().unwrap() >= 1, "{g}");
    assert!(err.contains("fell behind"), "{err}");
    // Memory stays bounded: the queue, not the flight, sets it (700 000 samples of
    // ~200 bytes offered would be > 100 MiB held).
    let rss_mib = g["max_rss_kib"].as_u64().unwrap() as f64 / 1024.0;
    assert!(rss_mib < 64.0, "the bridge grew to {rss_mib:.1} MiB");
    assert!(stdout.contains("state_hash"), "{stdout}");
    assert_eq!(run["state_hash"], sim_hash(&dir), "the stalled client changed the flight");
    assert_clean(&inst);
}

#[test]
fn malformed_json_from_a_client_leaves_the_bridge_serving_and_the_flight_flying() {
    let _one = crate::support::exclusive();
    let Some(mut py) = python() else { return };
    let dir = Scratch::new("garbage");
    let inst = format!("lg{}", std::process::id());
    // Realtime, so the flight lasts while the clients come and go.
    let f = Flight::start(&inst, &short_case1(&dir.0), &["--mode", "realtime", "--duration", "8"]);
    let client = py.args(["garbage", &f.url]).output().unwrap();
    let (code, _, err) = f.finish(Duration::from_secs(60));
    let v = json_line(&client);
    println!("{v}");
    assert!(["answered", "dropped"].contains(&v["first_client"].as_str().unwrap()), "{v}");
    assert!(v["second_client"]["channels"].as_u64().unwrap() >= 10, "the bridge stopped serving: {v}");
    assert_eq!(code, Some(0), "the flight goes on: {err}");
    assert_clean(&inst);
}

#[test]
fn a_bad_address_a_remote_one_not_asked_for_and_a_port_in_use_exit_2_before_anything_flies() {
    let _one = crate::support::exclusive();
    let case1 = root().join("config/case1.toml");
    for (addr, says) in [("1.2.3:x", "no ADDR:PORT"), ("0.0.0.0:8765", "--allow-remote")] {
        let out = kestrel().arg("up").arg(&case1).args(["--foxglove", addr]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{addr}: {err}");
        assert!(err.contains("--foxglove") && err.contains(says), "{addr}: {err}");
    }
    let out = kestrel().args(["bridge", "0.0.0.0:9", "--instance", "nosuch"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = kestrel().args(["bridge", "--instance", "nosuch"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not running"));

    let dir = Scratch::new("port");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let inst = format!("lp{}", std::process::id());
    let out = kestrel()
        .arg("up")
        .arg(short_case1(&dir.0))
        .args(["--instance", &inst, "--duration", "5", "--foxglove", &format!("127.0.0.1:{port}")])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot listen on 127.0.0.1:") && err.contains("before they were ready"), "{err}");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("state_hash"), "nothing flew");
    assert_clean(&inst);
}

#[test]
fn topics_watch_redraws_both_tables_until_the_instance_ends() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("watch");
    let inst = format!("lw{}", std::process::id());
    let f = Flight::start(&inst, &short_case1(&dir.0), &["--mode", "realtime", "--duration", "5"]);
    let watch = kestrel().args(["topics", "--watch", "--window", "0.5", "--instance", &inst]).output().unwrap();
    let (code, _, err) = f.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{err}");
    let text = String::from_utf8_lossy(&watch.stdout);
    assert!(watch.status.success(), "{}", String::from_utf8_lossy(&watch.stderr));
    // Redrawn about once a second for the flight's seconds, then it says the end.
    let frames = text.matches("kestrel topics --watch: instance").count();
    assert!(frames >= 2, "{frames} frames:\n{text}");
    assert!(text.contains("plant/truth") && text.contains("running"), "{text}");
    assert!(text.trim_end().ends_with(&format!("instance `{inst}` has ended")), "{text}");
    assert_clean(&inst);
}

#[test]
fn kestrel_bridge_attaches_to_a_running_instance_finds_its_scenario_and_ends_with_it() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("attach");
    let inst = format!("la{}", std::process::id());
    let json = dir.0.join("bridge.json");
    let f = Flight::start(&inst, &short_case1(&dir.0), &["--mode", "realtime", "--duration", "5"]);
    // No --config: the scenario is the one the instance's `kestrel up` recorded.
    let attached = kestrel().args(["bridge", "127.0.0.1:0", "--instance", &inst, "--json"]).arg(&json).output().unwrap();
    let (code, _, err) = f.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{err}");
    let out = String::from_utf8_lossy(&attached.stdout);
    assert_eq!(attached.status.code(), Some(0), "{}", String::from_utf8_lossy(&attached.stderr));
    assert!(out.contains(&format!("instance `{inst}` ground links ready: ws://127.0.0.1:")), "{out}");
    let r = run_json(&json);
    assert!(r["read"]["plant/truth"].as_u64().unwrap() > 100, "{r}");
    assert_clean(&inst);
}

#[test]
fn jitter_probe_on_a_flying_instance_measures_the_bare_loop_in_the_same_windows() {
    let _one = crate::support::exclusive();
    let dir = Scratch::new("jit");
    let inst = format!("lj{}", std::process::id());
    let json = dir.0.join("jitter.json");
    let f = Flight::start(&inst, &short_case1(&dir.0), &["--mode", "realtime", "--duration", "8"]);
    crate::support::wait_flying(&inst);
    let out = kestrel().args(["jitter", "--probe", "--window", "4", "--instance", &inst, "--json"]).arg(&json).output().unwrap();
    let (code, _, err) = f.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{err}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("same windows of 1.0 s") && text.contains("plant p99 / bare-loop p99"), "{text}");
    let v = run_json(&json);
    let rows = v["same_window"]["rows"].as_array().unwrap();
    assert!(rows.len() >= 3, "{text}");
    for r in rows {
        // Both loops woke about 500 times in each whole window.
        assert!(r["plant_wake_us"]["count"].as_u64().unwrap() >= 250, "{r}");
        assert!(r["probe_wake_us"]["count"].as_u64().unwrap() >= 250, "{r}");
    }
    // Below every real-time service (the default plant 80 … attitude 74).
    assert!(v["same_window"]["probe"]["requested_priority"].as_i64().unwrap() < 74);
    assert_clean(&inst);
}

#[test]
fn a_ground_link_killed_mid_flight_is_cleared_and_the_lockstep_flight_completes_unchanged() {
    let _flights = crate::support::shared();
    let dir = Scratch::new("killlink");
    let json = dir.0.join("run.json");
    let inst = format!("lk{}", std::process::id());
    let f = Flight::start(&inst, &root().join("config/case1.toml"), &["--json", json.to_str().unwrap()]);
    crate::support::wait_flying(&inst);
    let (pid, _) = crate::support::processes_of(&inst).into_iter().find(|(_, c)| c.contains("\0bridge\0")).expect("the ground link runs");
    // SAFETY: signalling a process this test's flight started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let (code, _, err) = f.finish(Duration::from_secs(120));
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("the ground link was killed by signal 9; the flight goes on without it"), "{err}");
    // Its full lossless buffers were cleared: the lockstep flight is the simulator's.
    assert_eq!(run_json(&json)["state_hash"], sim_hash(&dir));
    assert_clean(&inst);
}
