//! The emulated-plant topology: five processes over iceoryx2, started by `kestrel up`.
//! Every test runs its own instance (its own iceoryx2 prefix), ends every child by
//! its pid, and checks that nothing is left behind.

use kestrel_common::config::Config;
use kestrel_common::samples::ServiceKind;
use kestrel_tools::sim::Simulation;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The paper's bounds of case 1, removed where a test measures something else (a
/// realtime run on a shared machine may miss deadlines, hold commands and break them).
const CASE1_BOUNDS: &str = "pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]";

use crate::support::root;

fn instance(tag: &str) -> String {
    format!("t{tag}{}", std::process::id())
}

fn tmp(tag: &str) -> PathBuf {
    crate::support::named_scratch(&format!("topo-{tag}"))
}

/// A copy of a shipped config with some lines replaced.
fn config_with(tag: &str, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut s = std::fs::read_to_string(root().join("config").join(format!("{name}.toml"))).unwrap();
    for (a, b) in edits {
        assert!(s.contains(a), "{a} not in {name}");
        s = s.replace(a, b);
    }
    let p = tmp(tag).join(format!("{name}.toml"));
    std::fs::write(&p, s).unwrap();
    p
}

fn up(cfg: &Path, inst: &str, extra: &[&str]) -> (Output, Value) {
    let json = tmp(inst).join("run.json");
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(cfg)
        .args(["--instance", inst, "--json"])
        .arg(&json)
        .args(extra)
        .output()
        .unwrap();
    println!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let v = std::fs::read_to_string(&json).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(Value::Null);
    let _ = std::fs::remove_dir_all(tmp(inst));
    assert_clean(inst);
    (out, v)
}

fn sim_run(cfg: &Path) -> kestrel_tools::summary::RunSummary {
    let c = Config::load(cfg).unwrap();
    Simulation::run(&c, c.steps())
}

fn sim_hash(cfg: &Path) -> String {
    sim_run(cfg).state_hash
}

/// Pids whose command line names this instance.
fn processes_of(inst: &str) -> Vec<i32> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        if let Ok(c) = std::fs::read(e.path().join("cmdline")) {
            let c = String::from_utf8_lossy(&c).replace('\0', " ");
            if c.contains(&format!("--instance {inst} ")) && !c.contains("kestrel up") && pid != std::process::id() as i32
            {
                v.push(pid);
            }
        }
    }
    v
}

fn shm_files_of(inst: &str) -> Vec<String> {
    let prefix = kestrel_runtime::ipc::prefix_of(inst);
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

fn assert_clean(inst: &str) {
    let procs = processes_of(inst);
    assert!(procs.is_empty(), "processes left behind: {procs:?}");
    let files = shm_files_of(inst);
    assert!(files.is_empty(), "shared memory left behind: {files:?}");
}

fn topic_counts(v: &Value) -> Vec<(String, u64, u64)> {
    v["services"]["logger_topics"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, t)| (k.clone(), t["received"].as_u64().unwrap(), t["lost"].as_u64().unwrap()))
        .collect()
}

#[test]
fn lockstep_case1_flies_in_five_processes_like_sim() {
    let _flights = crate::support::shared();
    let inst = instance("c1");
    let cfg = root().join("config/case1.toml");
    let (out, v) = up(&cfg, &inst, &["--mode", "lockstep"]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(v["mode"], "lockstep");
    assert_eq!(v["steps"], 70_000);
    let sim = sim_run(&cfg);
    assert_eq!(v["state_hash"].as_str().unwrap(), sim.state_hash, "lockstep ≠ sim");
    // The logger, from the samples alone, computes the simulator's metrics exactly.
    for i in 0..3 {
        assert_eq!(v["pos_err_max_m"][i].as_f64().unwrap(), sim.pos_err_max_m[i]);
        assert_eq!(v["att_err_max_deg"][i].as_f64().unwrap(), sim.att_err_max_deg[i]);
        assert_eq!(v["att_err_rms_deg"][i].as_f64().unwrap(), sim.att_err_rms_deg[i]);
    }
    for i in 0..3 {
        assert!(v["pos_err_max_m"][i].as_f64().unwrap() <= 0.1);
        assert!(v["att_err_max_deg"][i].as_f64().unwrap() <= 0.5);
    }
    assert_eq!(v["ipc"]["deadline_misses"], 0);
    assert_eq!(v["ipc"]["samples_lost"], 0);
    // Lossless logging: every data topic (the control chain's) holds every tick.
    let data: Vec<&str> = kestrel_common::topology::topic_infos()
        .into_iter()
        .filter(|t| t.class == kestrel_common::topology::TopicClass::Data)
        .map(|t| t.name)
        .collect();
    for (topic, received, lost) in topic_counts(&v) {
        if data.contains(&topic.as_str()) {
            assert_eq!((received, lost), (70_000, 0), "{topic}");
        }
    }
    // No allocation of ours in any service's steady-state loop (iceoryx2 0.10's
    // one Arc per loan is counted apart, see kestrel_runtime::ipc::loans).
    // The services block reads back as the launcher's typed report.
    let services: kestrel_tools::summary::ServicesReport = serde_json::from_value(v["services"].clone()).expect("a typed services block");
    for s in ["plant", "rig", "position", "attitude", "logger"] {
        let ss = services.by_service[s].steady_state.flatten().unwrap_or_else(|| panic!("{s}: no steady state"));
        assert!(ss.cycles >= 10_000, "{s}: {ss:?}");
        assert_eq!(ss.own_allocations, 0, "{s} allocates in its loop: {ss:?}");
    }
    assert_eq!(services.logger_ticks_matched, Some(70_000));
    assert_eq!(services.cpu_dma_latency_us, None, "a lockstep flight holds no idle-state request");
}

#[test]
fn lockstep_case3_matches_sim() {
    let _flights = crate::support::shared();
    let inst = instance("c3");
    let cfg = root().join("config/case3.toml");
    let (out, v) = up(&cfg, &inst, &[]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(v["state_hash"].as_str().unwrap(), sim_hash(&cfg));
    assert!(v["case3"]["overshoot_pct"].as_f64().unwrap() <= 20.0);
}

#[test]
fn realtime_run_matches_lockstep_unless_it_missed_a_deadline() {
    let _one = crate::support::exclusive();
    // 6 s: the lift under way and every loop's state (filters, the I&I estimate, RISE's
    // integral) in the hash; a held command at any tick would change it.
    let cfg = config_with("rt6", "case1", &[("window_start_s = 30.0", "window_start_s = 2.0"), (CASE1_BOUNDS, "")]);
    let (out_l, l) = up(&cfg, &instance("rtl"), &["--mode", "lockstep", "--duration", "6"]);
    assert_eq!(out_l.status.code(), Some(0));
    let (out_r, r) = up(&cfg, &instance("rtr"), &["--mode", "realtime", "--duration", "6"]);
    assert_eq!(out_r.status.code(), Some(0));
    assert_eq!(r["mode"], "realtime");
    assert_eq!(r["steps"], 3_000);
    let misses = r["ipc"]["deadline_misses"].as_u64().unwrap();
    let wall = r["ipc"]["wall_s"].as_f64().unwrap();
    assert!(wall >= 5.9, "a realtime run of 6 s took {wall} s");
    let _ = std::fs::remove_dir_all(tmp("rt6"));
    // A watchdog that acted (a held input, a failsafe) changes the trajectory as a miss
    // does, and is counted under its own name.
    let watchdogs: u64 = r["faults"]
        .as_object()
        .map(|f| f.values().map(|s| ["held_ticks", "failsafe_entries", "failsafe_ticks"].iter().map(|k| s[k].as_u64().unwrap_or(0)).sum::<u64>()).sum())
        .unwrap_or(0);
    if misses == 0 && watchdogs == 0 {
        println!("realtime: no deadline miss, no watchdog acted — the hash must equal lockstep's");
        assert_eq!(r["state_hash"], l["state_hash"]);
    } else {
        println!("realtime: {misses} deadline misses, {watchdogs} watchdog ticks — the trajectories may differ");
        assert_ne!(r["state_hash"], l["state_hash"], "a held command should change the trajectory");
    }
}

#[test]
fn realtime_reports_latency_and_applies_the_configured_scheduling() {
    let _one = crate::support::exclusive();
    let cfg = config_with("rt5", "case1", &[("window_start_s = 30.0", "window_start_s = 2.0"), (CASE1_BOUNDS, "")]);
    let log = tmp("rt5").join("rt.mcap");
    let (out, v) = up(&cfg, &instance("sch"), &["--mode", "realtime", "--duration", "5", "--log", log.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0));
    jitter_and_latency_from_the_log(&log, &v);
    let ipc = &v["ipc"];
    println!("ipc: {ipc}");
    for k in ["deadline_misses", "samples_lost", "wall_s", "realtime_factor"] {
        assert!(ipc.get(k).is_some(), "ipc.{k}");
    }
    let e2e = &ipc["e2e_latency_us"];
    let (p50, p99, max) = (e2e["p50"].as_f64().unwrap(), e2e["p99"].as_f64().unwrap(), e2e["max"].as_f64().unwrap());
    assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{e2e}");
    let rf = ipc["realtime_factor"].as_f64().unwrap();
    assert!((0.9..1.05).contains(&rf), "realtime factor {rf}");

    let c = Config::load(&cfg).unwrap();
    let _ = std::fs::remove_dir_all(tmp("rt5"));
    let root_user = crate::support::is_root();
    // The launcher held the default idle-state request through the flight ("auto": 0
    // on bare metal, none under a hypervisor; root can open /dev/cpu_dma_latency,
    // others are told at start and fly without it).
    if root_user {
        let held = c.sched.cpu_dma_latency_us.held_us();
        assert_eq!(v["services"]["cpu_dma_latency_us"].as_u64(), held.map(u64::from), "{}", v["services"]);
    }
    for (index, kind) in ServiceKind::ALL.into_iter().enumerate() {
        let s = kind.name();
        let sv = &v["services"][s];
        let (st, pr) = (&sv["status"], &sv["proc"]);
        println!("{s}: {sv}");
        // The service's own report and /proc (read by the launcher from outside)
        // agree ...
        assert_eq!(st["policy"], pr["policy"], "{s}");
        assert_eq!(st["priority"], pr["priority"], "{s}");
        assert_eq!(st["cpu"], pr["cpu"], "{s}");
        // ... and match the config where the OS granted it.
        let want = c.sched.of(kind);
        match want.priority {
            Some(p) if st["sched_problems"] == 0 => {
                assert_eq!(st["policy"], libc::SCHED_FIFO, "{s}");
                assert_eq!(st["priority"], p, "{s}");
                let cpu = kestrel_runtime::service::auto_cpu_of(kestrel_common::samples::ServiceKind::ALL[index]);
                assert_eq!(st["cpu"], cpu, "{s}: auto CPU");
            }
            Some(_) => assert!(!root_user, "{s}: root was refused SCHED_FIFO"),
            None => {
                assert_eq!(st["policy"], libc::SCHED_OTHER, "{s}");
                assert!(st["cpu"].is_null(), "{s}: a normal-priority auto service is not pinned");
            }
        }
    }
}

/// `kestrel jitter --probe` and `kestrel latency` on a realtime log.
fn jitter_and_latency_from_the_log(log: &Path, run: &Value) {
    let j = log.with_extension("jitter.json");
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("jitter")
        .arg(log)
        .args(["--probe", "--probe-s", "1", "--json"])
        .arg(&j)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    println!("{text}");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for s in ["plant", "rig", "position", "attitude"] {
        assert!(text.contains(&format!("{s}: ")), "{s} missing");
    }
    assert!(text.contains("bare loop"), "no probe beside our loops");
    assert!(text.contains("# Histogram"), "no text histogram");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    let plant = &v["jitter"]["services"][0];
    assert_eq!(plant["service"], "plant");
    assert_eq!(plant["cycles"], 2500);
    assert_eq!(plant["deadline_misses"], run["ipc"]["deadline_misses"]);
    assert_eq!(v["probe"]["probe"]["cycles"], 500);
    for k in ["p50", "p99", "p999", "p9999", "max"] {
        assert!(plant["wake_latency_us"][k].as_f64().is_some(), "{k}");
    }
    let l = log.with_extension("latency.json");
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("latency").arg(log).arg("--json").arg(&l).output().unwrap();
    println!("{}", String::from_utf8_lossy(&out.stdout));
    assert!(out.status.success());
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&l).unwrap()).unwrap();
    let hops: Vec<&str> = v["hops"].as_array().unwrap().iter().map(|h| h["hop"].as_str().unwrap()).collect();
    assert_eq!(
        hops,
        ["plant->rig", "plant->position", "rig->attitude", "position->attitude", "attitude->plant", "end-to-end", "within rig", "within position", "within attitude"]
    );
    // From the log's timing samples, the plant's own end-to-end figure.
    let e2e = v["hops"][5]["latency_us"]["p50"].as_f64().unwrap();
    let want = run["ipc"]["e2e_latency_us"]["p50"].as_f64().unwrap();
    assert!((e2e - want).abs() <= 0.01 * want, "log e2e p50 {e2e} vs run {want}");
}

fn spawn_up(cfg: &Path, inst: &str) -> Child {
    Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(cfg)
        .args(["--instance", inst])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until the five services of `inst` run; their pids by name.
fn wait_services(inst: &str) -> Vec<(String, i32)> {
    let t = Instant::now();
    loop {
        let procs: Vec<(String, i32)> = processes_of(inst)
            .into_iter()
            .filter_map(|p| {
                let c = std::fs::read(format!("/proc/{p}/cmdline")).ok()?;
                let exe = String::from_utf8_lossy(&c).split('\0').next()?.rsplit('/').next()?.to_string();
                Some((exe, p))
            })
            .collect();
        if procs.len() == 5 {
            // Give them time to connect and start flying.
            std::thread::sleep(Duration::from_millis(500));
            return procs;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "services of {inst} never all ran: {procs:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn wait_exit(child: &mut Child, within: Duration) -> (Option<i32>, String) {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            let mut err = String::new();
            use std::io::Read;
            child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            return (s.code(), err);
        }
        if t.elapsed() > within {
            let _ = child.kill();
            let _ = child.wait();
            panic!("kestrel up did not end within {within:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_dead_service_ends_the_run_with_a_report_naming_it() {
    let _flights = crate::support::shared();
    let inst = instance("die");
    let mut up = spawn_up(&root().join("config/case1.toml"), &inst);
    let procs = wait_services(&inst);
    let (_, pid) = procs.iter().find(|(n, _)| n == "kestrel-attitude").unwrap();
    crate::support::signal(*pid, libc::SIGKILL);
    let (code, err) = wait_exit(&mut up, Duration::from_secs(30));
    println!("{err}");
    assert_eq!(code, Some(1));
    assert!(err.contains("attitude") && err.contains("signal 9"), "{err}");
    assert_clean(&inst);
}

#[test]
fn sigterm_stops_everything_cleanly() {
    let _flights = crate::support::shared();
    let inst = instance("term");
    let mut up = spawn_up(&root().join("config/case1.toml"), &inst);
    wait_services(&inst);
    crate::support::signal(up.id() as i32, libc::SIGTERM);
    let (code, err) = wait_exit(&mut up, Duration::from_secs(30));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("stopped"), "{err}");
    assert_clean(&inst);
}

#[test]
fn a_sigkilled_topology_does_not_stop_the_next_start() {
    let _flights = crate::support::shared();
    let inst = instance("kill");
    let cfg = root().join("config/case1.toml");
    let mut up1 = spawn_up(&cfg, &inst);
    let procs = wait_services(&inst);
    // Kill everything at once, launcher first: nothing gets to clean up.
    crate::support::signal(up1.id() as i32, libc::SIGKILL);
    for (_, p) in &procs {
        crate::support::signal(*p, libc::SIGKILL);
    }
    let _ = up1.wait();
    let t = Instant::now();
    while !processes_of(&inst).is_empty() && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!shm_files_of(&inst).is_empty(), "the kill should have left shared memory behind");
    // The next start of the same instance cleans up and flies.
    let (out, v) = up(&cfg, &inst, &["--duration", "31"]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(v["steps"], 15_500);
}

#[test]
fn two_instances_fly_side_by_side() {
    let _flights = crate::support::shared();
    let cfg = root().join("config/case2_pd.toml");
    let (a, b) = (instance("sa"), instance("sb"));
    let ja = tmp(&a).join("run.json");
    let jb = tmp(&b).join("run.json");
    // b on iceoryx2's unix-datagram wake-ups, a on the default futex ones: the same
    // flight, neither seeing the other's.
    let cfg_b = tmp(&b).join("case2_pd_unix_datagram.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg_b, format!("{text}\n[ipc]\nevents = \"unix_datagram\"\n")).unwrap();
    let run = |inst: &str, j: &Path| {
        Command::new(env!("CARGO_BIN_EXE_kestrel"))
            .arg("up")
            .arg(if inst == b { &cfg_b } else { &cfg })
            .args(["--instance", inst, "--duration", "31", "--json"])
            .arg(j)
            .stdout(Stdio::null())
            .spawn()
            .unwrap()
    };
    let (mut pa, mut pb) = (run(&a, &ja), run(&b, &jb));
    assert!(pa.wait().unwrap().success());
    assert!(pb.wait().unwrap().success());
    let va: Value = serde_json::from_str(&std::fs::read_to_string(&ja).unwrap()).unwrap();
    let vb: Value = serde_json::from_str(&std::fs::read_to_string(&jb).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(tmp(&a));
    let _ = std::fs::remove_dir_all(tmp(&b));
    assert_eq!(va["state_hash"], vb["state_hash"]);
    assert_eq!((va["ipc"]["events"].as_str(), vb["ipc"]["events"].as_str()), (Some("futex"), Some("unix_datagram")));
    assert_eq!(va["ipc"]["samples_lost"], 0);
    assert_clean(&a);
    assert_clean(&b);
}

#[test]
fn lockstep_log_holds_every_tick_and_report_reproduces_the_run() {
    let _flights = crate::support::shared();
    let inst = instance("log");
    let log = tmp("log").join("case1.mcap");
    let cfg = root().join("config/case1.toml");
    let (out, v) = up(&cfg, &inst, &["--duration", "40", "--log", log.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0));
    // What the flight held in memory, per service and in /dev/shm; the logger
    // compresses in its own thread (no zstd workers, each a locked 8 MB stack).
    let services: kestrel_tools::summary::ServicesReport = serde_json::from_value(v["services"].clone()).unwrap();
    for k in kestrel_common::samples::ServiceKind::ALL {
        let m = services.by_service[k.name()].memory.unwrap_or_else(|| panic!("{}: no memory figures", k.name()));
        assert!(m.peak_rss_kib > 0 && m.locked_kib > 0 && m.shmem_kib > 0 && m.threads >= 1, "{}: {m:?}", k.name());
    }
    assert_eq!(services.by_service["logger"].memory.unwrap().threads, 1, "the logger writing a log runs one thread");
    assert!(services.shm_kib.is_some_and(|k| k > 0), "{:?}", services.shm_kib);
    assert!(String::from_utf8_lossy(&out.stdout).contains("MB locked (plant "), "the summary says it");
    let c = kestrel_flightlog::LogContents::load(&log).unwrap();
    assert!(c.complete, "the logger finished the file");
    // No loop of a lockstep flight slept on a deadline: there is no budget to give.
    let b = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("budget").arg(&log).output().unwrap();
    let bt = String::from_utf8_lossy(&b.stderr);
    assert_eq!(b.status.code(), Some(2), "budget of a lockstep log: {bt}");
    assert!(bt.contains("a lockstep log") && bt.contains("--mode realtime"), "{bt}");
    // Lockstep log time is simulated time: the log spans the flight's 40 s, however
    // fast the chain flew it (tick 0 at 0, the last tick at 39.998 s).
    assert_eq!(c.log_time_ns, Some((0, 19_999 * 2_000_000)));
    // Every data topic holds exactly `steps` messages, and the metadata says no gap.
    for t in kestrel_common::topology::data_topic_names() {
        assert_eq!(c.counts.get(t).copied(), Some(20_000), "{t}");
        let line = &c.metadata["kestrel.sequence"][t];
        assert_eq!(line, "received=20000 lost=0 gaps=0 out_of_order=0", "{t}");
    }
    assert_eq!(c.metadata["kestrel.sequence"]["samples_lost"], "0");
    // The Python MCAP reader (seeking, through the summary) counts the same messages.
    let total: u64 = c.counts.values().sum();
    match Command::new("python3").args(["-c", "import mcap"]).status() {
        Ok(s) if s.success() => {
            let py = "import sys\nfrom mcap.reader import make_reader\nr = make_reader(open(sys.argv[1], 'rb'))\nprint(r.get_summary().statistics.message_count, sum(1 for _ in r.iter_messages()))\n";
            let out = Command::new("python3").args(["-c", py]).arg(&log).output().unwrap();
            let text = String::from_utf8_lossy(&out.stdout).to_string();
            assert!(out.status.success(), "python: {}", String::from_utf8_lossy(&out.stderr));
            assert_eq!(text.trim(), format!("{total} {total}"), "statistics and messages read by Python");
        }
        _ => println!("skipped the Python MCAP check: python3 with `mcap` is not installed (tools/scripts/install-deps.sh installs it)"),
    }
    let r = kestrel_tools::report::summarize(&c);
    assert_eq!(v["state_hash"].as_str().unwrap(), r.state_hash);
    for k in ["pos_err_max_m", "pos_err_rms_m", "att_err_max_deg", "att_err_rms_deg"] {
        let want: Vec<f64> = serde_json::from_value(v[k].clone()).unwrap();
        let got: Vec<f64> = serde_json::from_value(serde_json::to_value(&r).unwrap()[k].clone()).unwrap();
        assert_eq!(want, got, "{k}");
    }
    assert_eq!(v["steps"], r.steps);

    // The mcap crate's own reader: every channel's schema, and its CDR decodes into
    // the sample type.
    let bytes = std::fs::read(&log).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished log has a summary");
    let mut seen = std::collections::BTreeSet::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        seen.insert(ch.topic.clone());
        // The 3D view: the Foxglove SDK's protobuf well-known types.
        if ch.topic == "/tf" || ch.topic == "/scene" {
            assert_eq!((schema.encoding.as_str(), ch.message_encoding.as_str()), ("protobuf", "protobuf"));
            let want = if ch.topic == "/tf" { "foxglove.FrameTransform" } else { "foxglove.SceneUpdate" };
            assert_eq!(schema.name, want);
            continue;
        }
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(ch.message_encoding, "cdr");
        assert!(schema.name.starts_with("kestrel_msgs/msg/"), "{}", schema.name);
        let text = std::str::from_utf8(&schema.data).unwrap();
        assert!(text.contains("kestrel_msgs/Header header") && text.contains("MSG: kestrel_msgs/Header"), "{text}");
    }
    // The 10 topics a run writes, the arming pair (ctrl/arm_state's start, and
    // ctrl/arm_request, open empty without a `kestrel arm`), and diag/imu_link, whose
    // channel an emulated-rig run opens empty; and the 3D view's /tf and /scene.
    assert_eq!(seen.len(), 15, "{seen:?}");
    let mut decoded = std::collections::BTreeMap::<String, u64>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let name = m.channel.schema.as_ref().unwrap().name.clone();
        use kestrel_common::samples::*;
        let ok = match name.as_str() {
            "kestrel_msgs/msg/RigState" => from_cdr::<RigState>(&m.data).map(|s| s.header.seq),
            "kestrel_msgs/msg/NavPosition" => from_cdr::<NavPosition>(&m.data).map(|s| s.header.seq),
            "kestrel_msgs/msg/PlantTruth" => from_cdr::<PlantTruth>(&m.data).map(|s| s.header.seq),
            "kestrel_msgs/msg/ImuSample" => from_cdr::<ImuSample>(&m.data).map(|s| s.header.seq),
            "kestrel_msgs/msg/AttitudeSetpoint" => from_cdr::<AttitudeSetpoint>(&m.data).map(|s| s.header.seq),
            "kestrel_msgs/msg/ActuatorCommand" => from_cdr::<ActuatorCommand>(&m.data).map(|s| s.header.seq),
            "kestrel_msgs/msg/TimingSample" => from_cdr::<TimingSample>(&m.data).map(|s| s.header.seq),
            "kestrel_msgs/msg/ArmState" => from_cdr::<ArmState>(&m.data).map(|s| s.header.seq),
            // The view's stamps are the truth's: seq is its own count of messages.
            "foxglove.FrameTransform" => {
                use foxglove::Decode;
                let tf = foxglove::messages::FrameTransform::decode(&m.data[..]).expect("/tf decodes");
                assert_eq!(tf.timestamp.unwrap().total_nanos(), m.log_time, "/tf stamp = log time (simulated)");
                Some(m.sequence as u64)
            }
            "foxglove.SceneUpdate" => {
                use foxglove::Decode;
                let s = foxglove::messages::SceneUpdate::decode(&m.data[..]).expect("/scene decodes");
                assert!(s.entities.iter().any(|e| e.id == "airframe"));
                Some(m.sequence as u64)
            }
            other => panic!("unknown schema {other}"),
        };
        let seq = ok.unwrap_or_else(|| panic!("{name} on {} did not decode", m.channel.topic));
        assert_eq!(seq as u32, m.sequence, "MCAP sequence = seq");
        *decoded.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    assert_eq!(decoded["plant/truth"], 20_000);
    // The logger, 3D view included, allocates nothing per message: only the mcap
    // crate's chunk close allocates (its compressed buffer grows, about 130 times a
    // chunk), so the count follows the chunks, not the 200 000 messages.
    let ss = &v["services"]["logger"]["steady_state"];
    let chunks = summary.chunk_indexes.len() as u64;
    let own = ss["own_allocations"].as_u64().unwrap();
    println!("logger: {own} allocations in its loop over {chunks} chunks");
    assert!(own <= 200 * chunks, "the logger allocates per message: {own} allocations for {chunks} chunks: {ss}");
    // 40 s of the 3D view: the transform at 50 Hz, the scene once a second.
    assert_eq!((decoded["/tf"], decoded["/scene"]), (2_000, 40));
    let _ = std::fs::remove_dir_all(tmp("log"));
}

#[test]
fn a_sigkilled_logger_is_restarted_into_a_second_segment_and_both_read_as_one_log() {
    let _one = crate::support::exclusive();
    let inst = instance("klog");
    let log = tmp("klog").join("killed.mcap");
    // Realtime, so the run lasts long enough to kill the logger mid-way.
    let cfg = config_with("klog", "case1", &[(CASE1_BOUNDS, ""), ("window_start_s = 30.0", "window_start_s = 1.0")]);
    let json = tmp("klog").join("run.json");
    let mut upc = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(&cfg)
        .args(["--instance", &inst, "--mode", "realtime", "--duration", "8", "--log"])
        .arg(&log)
        .arg("--json")
        .arg(&json)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let procs = wait_services(&inst);
    crate::support::wait_flying(&inst);
    std::thread::sleep(Duration::from_secs(2));
    let (_, logger) = procs.iter().find(|(n, _)| n == "kestrel-logger").unwrap();
    crate::support::signal(*logger, libc::SIGKILL);
    // The flight goes on; the launcher restarts the logger into killed.1.mcap.
    let (code, text) = wait_exit(&mut upc, Duration::from_secs(40));
    assert_eq!(code, Some(0), "a logger's death does not end the flight: {text}");
    assert!(text.contains("restarted into segment 1"), "{text}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let restarts = v["logger_restarts"].as_array().expect("the restart is in the run object");
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    assert!(restarts[0]["died"].as_str().unwrap().contains("signal 9"), "{restarts:?}");
    let second = tmp("klog").join("killed.1.mcap");
    assert_eq!(restarts[0]["log"].as_str().unwrap(), second.display().to_string());

    let first = kestrel_flightlog::LogContents::load(&log).expect("the killed segment opens");
    assert!(!first.complete, "the first segment ends where its logger died");
    let next = kestrel_flightlog::LogContents::load(&second).expect("the second segment opens");
    assert!(next.complete);
    // Restarted within a second of the kill: its first tick is due less than 1 s
    // after the launcher saw the death.
    let died_s = restarts[0]["at_wall_s"].as_f64().unwrap();
    let first_tick_s = *next.truth.keys().next().unwrap() as f64 * 0.002;
    println!("logger died {died_s:.3} s into the run; its successor logged from t = {first_tick_s:.3} s");
    assert!(first_tick_s - died_s < 1.0, "restarted {:.3} s after", first_tick_s - died_s);

    // A reader we did not write: the Python MCAP stream reader reads both segments
    // (the first up to its cut, where a torn chunk of length 2^64−1 would stop it
    // with RecordLengthLimitExceeded).
    const PY: &str = "import sys\nfrom mcap.stream_reader import StreamReader\nfrom mcap.records import Message\nn = 0\nerr = 'none'\ntry:\n    for r in StreamReader(open(sys.argv[1], 'rb')).records:\n        n += isinstance(r, Message)\nexcept Exception as e:\n    err = type(e).__name__\nprint(n, err)\n";
    match Command::new("python3").args(["-c", "import mcap"]).status() {
        Ok(s) if s.success() => {
            for seg in [&log, &second] {
                let out = Command::new("python3").args(["-c", PY]).arg(seg).output().unwrap();
                let text = String::from_utf8_lossy(&out.stdout).to_string();
                println!("python mcap stream reader on {}: {text}", seg.display());
                let mut it = text.split_whitespace();
                let n: u64 = it.next().and_then(|x| x.parse().ok()).unwrap_or(0);
                let err = it.next().unwrap_or("");
                assert!(n >= 5_000, "the Python reader read {n} messages of {}", seg.display());
                assert!(err == "EndOfFile" || err == "none", "the Python reader stopped with {err}");
            }
        }
        _ => println!("skipped the Python MCAP check: python3 with `mcap` is not installed (tools/scripts/install-deps.sh installs it)"),
    }
    // `kestrel report` reads the two as one log, names the gap between them, and
    // (the last segment being whole) passes.
    let rep = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("report").arg(&log).arg(&second).output().unwrap();
    let out = String::from_utf8_lossy(&rep.stdout);
    assert_eq!(rep.status.code(), Some(0), "{out}{}", String::from_utf8_lossy(&rep.stderr));
    assert!(out.contains("cut short (its logger died)") && out.contains("gap: ticks"), "{out}");
    let both = kestrel_flightlog::LogContents::load_segments(&[log.clone(), second.clone()]).unwrap();
    assert_eq!(both.truth.len(), first.truth.len() + next.truth.len());
    let gap: u64 = both.gaps().iter().map(|(a, b)| b - a + 1).sum();
    assert_eq!(both.truth.len() as u64 + gap, 4000, "every tick is in a segment or in the gap");
    assert!(gap < 1000, "at most 2 s unlogged (the unflushed second and the restart): {gap} ticks");
    // Alone, the cut first segment is an incomplete log: exit 1.
    let rep = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("report").arg(&log).output().unwrap();
    assert_eq!(rep.status.code(), Some(1));
    let _ = std::fs::remove_dir_all(tmp("klog"));
    assert_clean(&inst);
}

#[test]
fn topics_and_echo_see_a_live_topology() {
    let _one = crate::support::exclusive();
    let inst = instance("intro");
    let cfg = config_with("intro", "case1", &[(CASE1_BOUNDS, "")]);
    let mut upc = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("up")
        .arg(&cfg)
        .args(["--instance", &inst, "--mode", "realtime", "--duration", "40"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_services(&inst);
    let asked = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .args(["topics", "--instance", &inst, "--window", "1"])
        .output()
        .unwrap();
    let took = asked.elapsed();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    println!("{text}{}(in {took:?})", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success());
    // The services' statuses are read beside the window, not after it: about the
    // window (the README's claim), where reading them after took 2.2 s.
    assert!(took < Duration::from_millis(1900), "`topics --window 1` took {took:?}");
    // Every topic in one window: the data topics' last ticks are from the same moment
    // (one stage of the chain apart at most, plus what one 2 ms drain round takes).
    let last_of = |t: &str| -> u64 {
        let line = text.lines().find(|l| l.starts_with(&format!("{t} "))).unwrap();
        line.split_whitespace().nth(4).unwrap().parse().unwrap()
    };
    let lasts: Vec<u64> = kestrel_common::topology::data_topic_names().iter().map(|t| last_of(t)).collect();
    let spread = lasts.iter().max().unwrap() - lasts.iter().min().unwrap();
    assert!(spread <= 25, "last seqs {lasts:?} span {spread} ticks: not one window");
    // The services table: every service, running, with its faults block.
    for k in kestrel_common::samples::ServiceKind::ALL {
        let line = text.lines().find(|l| l.starts_with(&format!("{} ", k.name()))).unwrap_or_else(|| panic!("{} missing", k.name()));
        assert!(line.contains("running"), "{line}");
    }
    assert!(text.contains("failsafe") && text.contains("rejected"), "{text}");
    for t in kestrel_common::topology::data_topic_names() {
        let line = text.lines().find(|l| l.starts_with(&format!("{t} "))).unwrap_or_else(|| panic!("{t} missing"));
        let cols: Vec<&str> = line.split_whitespace().collect();
        let rate: f64 = cols[3].parse().unwrap();
        let last_seq: u64 = cols[4].parse().unwrap_or_else(|_| panic!("{t}: no last sample"));
        assert!(last_seq > 0, "{t}");
        let publishers: u32 = line.split_whitespace().nth(2).unwrap().parse().unwrap();
        // The plant ticks on absolute deadlines: its own topics run at 500 Hz. A
        // consumer that a machine stall delayed past its buffer skips ticks (counted
        // as losses elsewhere), so downstream rates are only bounded loosely.
        let plant_topic = kestrel_common::topology::topic_infos()
            .iter()
            .any(|i| i.name == t && i.producer == kestrel_common::topology::Producer::Service(kestrel_common::samples::ServiceKind::Plant));
        let range = if plant_topic { 450.0..550.0 } else { 250.0..550.0 };
        assert!(range.contains(&rate), "{t}: {rate} Hz");
        assert_eq!(publishers, 1, "{t}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .args(["echo", "ctrl/actuator", "--instance", &inst, "--window", "0.5"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(text.contains("ActuatorCommand {") && text.contains("motor_force_n"), "{text}");
    // --once --json: exactly one line, a JSON object with the sample's fields.
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .args(["echo", "nav/position", "--instance", &inst, "--once", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().count(), 1, "{text}");
    let v: Value = serde_json::from_str(text.trim()).unwrap();
    assert!(v["header"]["seq"].as_u64().is_some() && v["pos_m"].as_array().map(Vec::len) == Some(3), "{v}");
    let bad = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .args(["echo", "no/such/topic", "--instance", &inst, "--window", "0.1"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    crate::support::signal(upc.id() as i32, libc::SIGTERM);
    let _ = wait_exit(&mut upc, Duration::from_secs(30));
    let _ = std::fs::remove_dir_all(tmp("intro"));
    assert_clean(&inst);
}

#[test]
fn log_decimation_thins_the_file_but_not_the_accounting_or_the_run() {
    let _flights = crate::support::shared();
    let inst = instance("dec");
    let log = tmp("dec").join("thin.mcap");
    let bounds = "pos_err_max_m = [0.1, 0.1, 0.1]\natt_err_max_deg = [0.5, 0.5, 0.5]";
    let cfg = config_with("dec", "case1", &[(bounds, &format!("{bounds}\n\n[log]\nzstd_level = 1\ndecimate = {{ \"diag/timing/rig\" = 10, \"imu/sample\" = 4 }}"))]);
    let (out, v) = up(&cfg, &inst, &["--duration", "40", "--log", log.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0));
    let c = kestrel_flightlog::LogContents::load(&log).unwrap();
    // imu/sample is a data topic, lossless in lockstep: exactly one tick in four.
    assert_eq!(c.counts.get("imu/sample").copied(), Some(5_000));
    assert_eq!(c.counts.get("plant/truth").copied(), Some(20_000), "the others whole");
    // diag/timing/rig overflows rather than hold a loop back, in lockstep too: a logger
    // the host delays for a few ms (another flight beside this one) may lose some, and
    // the accounting says how many. The file keeps the ticks that are multiples of 10
    // of those it received: 2000 of 20 000, less at most the ones lost.
    let line = c.metadata["kestrel.sequence"]["diag/timing/rig"].clone();
    let field = |k: &str| -> u64 {
        let f = line.split_whitespace().find_map(|w| w.strip_prefix(&format!("{k}="))).unwrap_or_else(|| panic!("{k} in `{line}`"));
        f.parse().unwrap()
    };
    let (received, lost) = (field("received"), field("lost"));
    assert_eq!(received + lost, 20_000, "every tick accounted for: {line}");
    assert_eq!(field("out_of_order"), 0, "{line}");
    let logged = c.counts.get("diag/timing/rig").copied().unwrap_or(0);
    assert!(logged <= 2_000 && logged + lost >= 2_000, "one in ten of 20 000: {logged} logged, {line}");
    println!("diag/timing/rig: {logged} logged; {line}");
    let r = kestrel_tools::report::summarize(&c);
    assert_eq!(v["state_hash"].as_str().unwrap(), r.state_hash);
    let _ = std::fs::remove_dir_all(tmp("dec"));
}
