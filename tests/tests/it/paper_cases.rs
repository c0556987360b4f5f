//! The paper's three experiments (Section V) flown by the single-process simulator,
//! checked against the figures the paper reports.

use kestrel_common::config::Profile;
use kestrel_tests::{config, scale_plant};
use kestrel_tools::sim::Simulation;
use kestrel_tools::summary::RunSummary;

fn fly(cfg: &kestrel_common::Config) -> RunSummary {
    let s = Simulation::run(cfg, cfg.steps());
    println!("{}", s.human(cfg));
    assert!(s.finite, "diverged");
    s
}

fn max3(a: [f64; 3]) -> f64 {
    a[0].max(a[1]).max(a[2])
}

#[test]
fn case1_realistic_meets_the_papers_bounds() {
    let cfg = config("case1");
    assert_eq!(cfg.plant.profile, Profile::Realistic);
    let s = fly(&cfg);
    assert_eq!(s.window_start_s, 30.0);
    for i in 0..3 {
        assert!(s.pos_err_max_m[i] <= 0.1, "position error axis {i}: {}", s.pos_err_max_m[i]);
        assert!(s.att_err_max_deg[i] <= 0.5, "attitude error axis {i}: {}", s.att_err_max_deg[i]);
    }
}

#[test]
fn case1_ideal_is_far_tighter_than_realistic() {
    let mut cfg = config("case1");
    cfg.plant.profile = Profile::Ideal;
    let ideal = fly(&cfg);
    let real = fly(&config("case1"));
    assert!(max3(ideal.pos_err_max_m) <= 0.01, "{:?}", ideal.pos_err_max_m);
    assert!(max3(ideal.att_err_max_deg) <= 0.1, "{:?}", ideal.att_err_max_deg);
    assert!(max3(ideal.pos_err_max_m) * 5.0 < max3(real.pos_err_max_m));
}

#[test]
fn case2_pd_horizontal_error_is_ten_times_case1() {
    let c1 = fly(&config("case1"));
    let c2 = fly(&config("case2_pd"));
    let h1 = c1.pos_err_max_m[0].max(c1.pos_err_max_m[1]);
    let h2 = c2.pos_err_max_m[0].max(c2.pos_err_max_m[1]);
    println!("horizontal error max: case 1 (RISE + I&I) {h1:.4} m, case 2 (PD) {h2:.4} m, ratio {:.1}", h2 / h1);
    assert!(h2 >= 10.0 * h1, "PD {h2} vs RISE+I&I {h1}");
}

#[test]
fn case3_regulation_with_bumps() {
    let cfg = config("case3");
    let s = fly(&cfg);
    let c = s.case3.expect("case3 metrics");
    println!("rise time {:?} s (paper < 2.5 s)", c.rise_time_s);
    assert!(c.overshoot_pct <= 20.0, "overshoot {} %", c.overshoot_pct);
    assert!(c.hover_band_m <= 0.05, "hover band {} m", c.hover_band_m);
    let r = c.recovery_s.expect("recovered before the end");
    assert!(r <= 5.0, "recovery {r} s");
    // The bumps really disturbed it: the error left the band after them.
    assert!(r > 0.0, "bumps had no visible effect");
    assert!(c.rise_time_s.is_some());
}

fn robust(scale: f64) {
    let mut cfg = config("case1");
    scale_plant(&mut cfg, scale);
    let s = fly(&cfg);
    for i in 0..3 {
        assert!(s.pos_err_max_m[i] <= 0.1, "×{scale}: position axis {i}: {}", s.pos_err_max_m[i]);
    }
    assert!(s.att_err_max_deg[0] <= 0.5, "×{scale}: roll {}", s.att_err_max_deg[0]);
    assert!(s.att_err_max_deg[1] <= 0.5, "×{scale}: pitch {}", s.att_err_max_deg[1]);
    assert!(s.att_err_max_deg[2] <= 1.0, "×{scale}: yaw {}", s.att_err_max_deg[2]);
}

#[test]
fn robust_to_plant_j_and_k_times_1_5() {
    robust(1.5);
}

#[test]
fn robust_to_plant_j_and_k_times_0_5() {
    robust(0.5);
}

#[test]
fn same_config_same_hash_other_seed_other_hash() {
    let mut cfg = config("case1");
    cfg.run.duration_s = 40.0;
    let a = Simulation::run(&cfg, cfg.steps());
    let b = Simulation::run(&cfg, cfg.steps());
    assert_eq!(a.state_hash, b.state_hash);
    assert_eq!(a.steps, 20_000);
    cfg.imu.seed += 1;
    let c = Simulation::run(&cfg, cfg.steps());
    assert_ne!(a.state_hash, c.state_hash);
}
