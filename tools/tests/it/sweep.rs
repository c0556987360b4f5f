//! `kestrel sweep`: every run reproducible alone, shards that are the same runs, a
//! merge that is the single run's summary, and bad perturbation files refused. On a
//! short case 1 (12 s) and a handful of runs, in process but for one CLI round trip.

use crate::support::{root, Scratch};

use kestrel_common::config::Config;
use kestrel_tools::sim::Simulation;
use kestrel_tools::sweep::{self, RunRecord, Shard, Sweep};
use std::path::{Path, PathBuf};
use std::process::Command;

const RUNS: u64 = 6;

/// Case 1 cut to 12 s (errors from 6 s), and the real-world perturbation, in `dir`.
fn inputs(dir: &Path) -> (PathBuf, PathBuf) {
    let text = std::fs::read_to_string(root().join("config/case1.toml")).unwrap();
    let text = text.replace("duration_s = 140.0", "duration_s = 12.0").replace("window_start_s = 30.0", "window_start_s = 6.0");
    let cfg = dir.join("short_case1.toml");
    std::fs::write(&cfg, text).unwrap();
    let perturb = dir.join("real_world.toml");
    std::fs::copy(root().join("config/sweeps/real_world.toml"), &perturb).unwrap();
    (cfg, perturb)
}

fn sweep_of(cfg: &Path, perturb: &Path, runs: u64) -> Sweep {
    let base = Config::load(cfg).unwrap_or_else(|e| panic!("{e}"));
    Sweep::new(base, cfg, perturb, runs).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn each_run_is_reproducible_alone_from_its_written_config() {
    let _flights = crate::support::shared();
    let s = Scratch::new("sweep-alone");
    let (cfg, perturb) = inputs(&s.0);
    let sw = sweep_of(&cfg, &perturb, RUNS);
    let records = sw.fly_range(0..RUNS, 2, |_, _| {}).unwrap();
    assert_eq!(records.iter().map(|r| r.run).collect::<Vec<_>>(), (0..RUNS).collect::<Vec<_>>());
    // The draws differ from run to run (the seed is per run) ...
    assert!(records.windows(2).all(|w| w[0].values != w[1].values && w[0].state_hash != w[1].state_hash));
    for r in &records {
        // ... and the file `--write-config K` writes, loaded as any scenario, flies
        // to the run's hash.
        let path = s.0.join(format!("run-{}.toml", r.run));
        std::fs::write(&path, sw.run_config_file(r.run).unwrap()).unwrap();
        let alone = Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(alone.plant.mass_kg, 1.0 * r.values[0], "run {}", r.run);
        assert_eq!(alone.plant.realistic.motor_tau_s, r.values[1], "run {}", r.run);
        assert_eq!(alone.imu.seed, r.values[5] as u64, "run {}", r.run);
        assert_eq!(Simulation::run(&alone, alone.steps()).state_hash, r.state_hash, "run {}", r.run);
    }
    // The unperturbed fields are the scenario's.
    let (_, c) = sw.run_config(3).unwrap();
    let base = Config::load(&cfg).unwrap();
    assert_eq!(c.plant.inertia_kg_m2, base.plant.inertia_kg_m2);
    assert_eq!(c.attitude.k_r, base.attitude.k_r);
}

#[test]
fn jobs_do_not_change_the_runs() {
    let _flights = crate::support::shared();
    let s = Scratch::new("sweep-jobs");
    let (cfg, perturb) = inputs(&s.0);
    let sw = sweep_of(&cfg, &perturb, 4);
    assert_eq!(sw.fly_range(0..4, 1, |_, _| {}).unwrap(), sw.fly_range(0..4, 3, |_, _| {}).unwrap());
}

#[test]
fn shards_merged_give_the_single_runs_summary() {
    let _flights = crate::support::shared();
    let s = Scratch::new("sweep-shards");
    let (cfg, perturb) = inputs(&s.0);
    let sw = sweep_of(&cfg, &perturb, RUNS);
    let all = sw.fly_range(0..RUNS, 2, |_, _| {}).unwrap();
    let single = s.0.join("single");
    sweep::write_outputs(&sw, &all, &single).unwrap();
    // Three shards of unequal sizes, each flown on its own with the sweep's seeds.
    let mut dirs = Vec::new();
    let mut flown: Vec<RunRecord> = Vec::new();
    for i in 0..3 {
        let mut part = sweep_of(&cfg, &perturb, RUNS);
        let shard = Shard { index: i, count: 3 };
        part.plan.shard = Some(shard);
        let recs = part.fly_range(shard.range(RUNS), 1, |_, _| {}).unwrap();
        let dir = s.0.join(format!("shard{i}"));
        let (summary, _) = sweep::write_outputs(&part, &recs, &dir).unwrap();
        assert_eq!(summary.runs_flown, recs.len() as u64);
        flown.extend(recs);
        dirs.push(dir);
    }
    assert_eq!(flown, all, "a shard's runs are the single sweep's runs");
    let (merged_sweep, merged) = sweep::merge(&dirs).unwrap();
    assert_eq!(merged, all, "results.csv read back is what was flown");
    let out = s.0.join("merged");
    sweep::write_outputs(&merged_sweep, &merged, &out).unwrap();
    for f in [sweep::SUMMARY_JSON, sweep::RESULTS_CSV, sweep::SWEEP_JSON] {
        let (a, b) = (std::fs::read(single.join(f)).unwrap(), std::fs::read(out.join(f)).unwrap());
        assert!(a == b, "{f} of the merged shards differs from the single run's");
    }
    // A shard missing, or one twice, is refused.
    let e = sweep::merge(&dirs[..2]).unwrap_err().to_string();
    assert!(e.contains("in no directory"), "{e}");
    let e = sweep::merge(&[dirs[0].clone(), dirs[0].clone(), dirs[1].clone(), dirs[2].clone()]).unwrap_err().to_string();
    assert!(e.contains("in two of the directories"), "{e}");
}

#[test]
fn the_summary_counts_what_the_runs_measured() {
    let _flights = crate::support::shared();
    let s = Scratch::new("sweep-summary");
    let (cfg, perturb) = inputs(&s.0);
    let sw = sweep_of(&cfg, &perturb, RUNS);
    let recs = sw.fly_range(0..RUNS, 2, |_, _| {}).unwrap();
    let (summary, figures) = sweep::write_outputs(&sw, &recs, &s.0.join("out")).unwrap();
    // Per bound, the runs whose error is within it.
    let ez: Vec<f64> = recs.iter().map(|r| r.errors.pos_err_max_m[2]).collect();
    let z = summary.bounds.iter().find(|b| b.name == "|e_z| max").expect("the z bound");
    assert_eq!(z.passed, ez.iter().filter(|e| **e <= 0.1).count() as u64);
    let every = recs.iter().filter(|r| r.finite && (0..3).all(|i| r.errors.pos_err_max_m[i] <= 0.1 && r.errors.att_err_max_deg[i] <= 0.5)).count();
    assert_eq!(summary.passed, every as u64);
    let spread = summary.errors.iter().find(|e| e.name == "pos_err_max_z_m").unwrap();
    assert_eq!(spread.max, ez.iter().cloned().fold(0.0, f64::max));
    let mut sorted = ez.clone();
    sorted.sort_by(f64::total_cmp);
    assert_eq!(spread.p50, sorted[2], "nearest rank of 6: the 3rd");
    // The worst run first, by its largest error over its bound.
    let worst = summary.worst[0].run as usize;
    let score = |r: &RunRecord| (0..3).map(|i| (r.errors.pos_err_max_m[i] / 0.1).max(r.errors.att_err_max_deg[i] / 0.5)).fold(0.0, f64::max);
    assert!(recs.iter().all(|r| score(r) <= score(&recs[worst])));
    // Two CDFs and one figure per parameter, each a PNG.
    assert_eq!(figures.len(), 2 + sw.perturb.params.len());
    for f in &figures {
        let bytes = std::fs::read(f).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", f.display());
    }
}

fn kestrel() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kestrel"))
}

#[test]
fn the_cli_writes_a_run_that_kestrel_sim_reproduces() {
    let _flights = crate::support::shared();
    let s = Scratch::new("sweep-cli");
    let (cfg, perturb) = inputs(&s.0);
    let out = s.0.join("out");
    let o = kestrel()
        .args(["sweep", cfg.to_str().unwrap(), "--runs", "3", "--perturb", perturb.to_str().unwrap(), "--jobs", "2", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("pass rate per bound") && stdout.contains("worst runs"), "{stdout}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("sweep: 3/3 runs"), "the progress line");
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let row2 = csv.lines().nth(3).expect("run 2's row");
    assert!(row2.starts_with("2,"));
    let hash = row2.rsplit(',').next().unwrap();
    let o = kestrel()
        .args(["sweep", cfg.to_str().unwrap(), "--runs", "3", "--perturb", perturb.to_str().unwrap(), "--out", out.to_str().unwrap(), "--write-config", "2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = kestrel().args(["sim", out.join("run-2.toml").to_str().unwrap()]).output().unwrap();
    let sim = String::from_utf8_lossy(&o.stdout);
    assert!(sim.contains(&format!("state_hash {hash}")), "kestrel sim of run 2's config: {sim}");
}

#[test]
fn a_bad_perturbation_file_exits_2_naming_file_line_and_field() {
    let s = Scratch::new("sweep-bad");
    let (cfg, perturb) = inputs(&s.0);
    let good = std::fs::read_to_string(&perturb).unwrap();
    // (what, the file, the field the error names, a text on the line it names)
    let cases = [
        ("an unknown key", good.replacen("scale = true", "scale = true\nscael = 1", 1), "param[0].scael", "scael = 1"),
        ("an unknown field", good.replace("\"plant.mass_kg\"", "\"plant.mass_kgg\""), "param[0].field", "plant.mass_kgg"),
        ("a bound outside its range", good.replace("low = 0.010", "low = -0.010"), "param[1].low", "low = -0.010"),
        ("low above high", good.replace("low = 0.010", "low = 0.050"), "param[1].low", "low = 0.050"),
    ];
    for (what, text, field, on_line) in cases {
        let bad = s.0.join("bad.toml");
        std::fs::write(&bad, &text).unwrap();
        let out = s.0.join("never");
        let o = kestrel()
            .args(["sweep", cfg.to_str().unwrap(), "--runs", "2", "--perturb", bad.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        let line = text.lines().position(|l| l.contains(on_line)).unwrap() + 1;
        assert!(err.contains(&format!("bad.toml:{line}: field `{field}`")), "{what}: {err}");
        assert!(!out.exists(), "{what}: nothing written");
    }
}

#[test]
fn compare_flies_every_law_on_the_same_runs_and_writes_its_table_json_and_figure() {
    let _flights = crate::support::shared();
    let s = Scratch::new("compare");
    let (cfg, perturb) = inputs(&s.0);
    let out = s.0.join("out");
    let gains = s.0.join("stiff.toml");
    std::fs::write(&gains, "[geometric]\nk_x = [7.0, 7.0, 7.0]\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .arg("compare")
        .arg(&cfg)
        .args(["--perturb"]).arg(&perturb)
        .args(["--runs", "4", "--jobs", "2", "--law", "rise_ii", "--law", "px4_cascade", "--law"])
        .arg(format!("geometric={}", gains.display()))
        .arg("--out").arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| law")).collect();
    assert_eq!(rows.len(), 3, "{md}");
    assert!(rows[0].starts_with("| rise_ii |") && rows[1].starts_with("| px4_cascade |") && rows[2].starts_with("| geometric (stiff) |"), "{md}");
    // The same runs for every law: the same draws, other flights.
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    let laws = json.as_array().unwrap();
    assert_eq!(laws[0]["summary"]["params"], laws[2]["summary"]["params"]);
    assert_eq!(laws[0]["summary"]["runs_flown"], 4);
    assert_ne!(laws[0]["summary"]["worst"], laws[1]["summary"]["worst"]);
    assert!(laws.iter().all(|l| l["step_ns"].as_f64().unwrap() > 0.0));
    // One run of the sweep flown alone by that law is the comparison's run.
    let base = Config::load(&cfg).unwrap();
    let c = kestrel_tools::compare::contender(&base, "px4_cascade").unwrap();
    let sw = Sweep::new(c.cfg, &cfg, &perturb, 4).unwrap();
    let r2 = sw.fly(2).unwrap();
    let worst = laws[1]["summary"]["worst"].as_array().unwrap();
    let listed = worst.iter().find(|w| w["run"] == 2).expect("all four runs are listed among the worst");
    assert_eq!(listed["pos_err_max_m"][0].as_f64().unwrap(), r2.errors.pos_err_max_m[0]);
    let png = std::fs::read(out.join("compare.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}
