//! The comparison's laws (PX4's cascade, the geometric SE(3) law) and the wind, on the
//! shipped scenarios: each law flies, and the wind pushes through the drag as a force
//! the paper's regressor has no term for.

use kestrel_tests::config;
use kestrel_tools::sim::Simulation;
use kestrel_tools::summary::RunSummary;

fn fly(cfg: &kestrel_common::Config) -> RunSummary {
    let s = Simulation::run(cfg, cfg.steps());
    assert!(s.finite, "{}: diverged", cfg.scenario);
    s
}

fn max3(a: [f64; 3]) -> f64 {
    a[0].max(a[1]).max(a[2])
}

#[test]
fn the_comparison_laws_fly_case_1s_circle_within_half_the_papers_bound() {
    // PX4's defaults and Lee et al.'s example gains, untuned: 0.025 and 0.033 m.
    for name in ["case1_px4", "case1_geometric"] {
        let s = fly(&config(name));
        println!("{name}: position error max {:?} m, attitude {:?}°", s.pos_err_max_m, s.att_err_max_deg);
        assert!(max3(s.pos_err_max_m) < 0.05, "{name}: {:?} m", s.pos_err_max_m);
        assert!(max3(s.att_err_max_deg) < 1.0, "{name}: {:?}°", s.att_err_max_deg);
    }
}

#[test]
fn the_px4_cascades_integrators_carry_a_payload_the_papers_law_cannot_lift() {
    // 1.1 kg against a law that assumes 1.0: the paper's never leaves the ground
    // (beyond_paper.rs); the cascade's velocity integrator takes up the weight.
    let mut cfg = config("case1_px4");
    cfg.plant.mass_kg = 1.1;
    cfg.run.duration_s = 60.0;
    let s = fly(&cfg);
    assert!(max3(s.pos_err_max_m) < 0.1, "{:?} m", s.pos_err_max_m);
}

#[test]
fn a_steady_wind_is_a_force_the_papers_estimator_cannot_hold_and_the_bias_estimate_can() {
    // The figure-eight's mean wind alone (no turbulence, no gust): −K (ξ̇ − w) has a
    // constant part K w, which ŝ (drag ∝ ξ̇) cannot express; the thrust-bias estimate,
    // a constant per axis, can. Without the wind the same path is flown closely.
    let mut cfg = config("figure8_wind");
    cfg.run.duration_s = 50.0;
    let wind = cfg.plant.wind.as_mut().expect("figure8_wind has wind");
    wind.turbulence = None;
    wind.gust.clear();
    let steady = fly(&cfg);
    let mut calm = cfg.clone();
    calm.plant.wind = None;
    let calm = fly(&calm);
    let mut bias = cfg.clone();
    bias.position.estimate_thrust_bias = true;
    let bias = fly(&bias);
    println!("figure-eight: calm {:?}, steady wind {:?}, with the bias estimate {:?} m", calm.pos_err_max_m, steady.pos_err_max_m, bias.pos_err_max_m);
    assert!(max3(calm.pos_err_max_m) < 0.05, "calm: {:?}", calm.pos_err_max_m);
    assert!(max3(steady.pos_err_max_m) > 0.3, "steady wind: {:?}", steady.pos_err_max_m);
    assert!(max3(bias.pos_err_max_m) < 0.05, "bias estimate: {:?}", bias.pos_err_max_m);
}

#[test]
fn the_hard_sweep_draws_every_field_it_names_within_its_range_on_the_figure_eight() {
    let root = kestrel_tests::repo_root();
    let base = config("figure8_wind");
    let sweep = kestrel_tools::sweep::Sweep::new(base.clone(), &root.join("config/figure8_wind.toml"), &root.join("config/sweeps/hard.toml"), 64)
        .unwrap_or_else(|e| panic!("{e}"));
    let (mut heavy, mut light, mut calm) = (false, false, false);
    let mut seeds = std::collections::BTreeSet::new();
    for k in 0..64 {
        let (_, c) = sweep.run_config(k).unwrap_or_else(|e| panic!("{e}"));
        let m = c.plant.mass_kg / base.plant.mass_kg;
        assert!((0.5..=2.0).contains(&m), "run {k}: mass ×{m}");
        assert!((0.010..=0.050).contains(&c.plant.realistic.motor_tau_s), "run {k}: lag");
        let j = c.plant.inertia_kg_m2[2] / base.plant.inertia_kg_m2[2];
        assert!((0.5..=1.5).contains(&j) && (c.plant.inertia_kg_m2[0] / base.plant.inertia_kg_m2[0] - j).abs() < 1e-12, "run {k}: J ×{j}, one factor");
        let w = c.plant.wind.as_ref().expect("the wind stays");
        let t = w.turbulence.as_ref().expect("and its turbulence");
        seeds.insert(t.seed);
        (heavy, light) = (heavy || m > 1.8, light || m < 0.7);
        calm |= w.mean_m_s[0].abs() < 0.3;
        // The controllers still assume the nominal vehicle.
        assert_eq!(c.vehicle.mass_kg, base.vehicle.mass_kg);
    }
    assert!(heavy && light && calm, "64 runs reach both ends of the mass range and a calm day");
    assert!(seeds.len() > 60, "a fresh turbulence sequence per run");
}

/// A scenario beside a gains file in a private scratch directory.
fn scratch(scenario: &str, gains: &str) -> std::path::PathBuf {
    let d = kestrel_runtime::rt::private_dir("kestrel-gains").unwrap();
    std::fs::write(d.join("s.toml"), scenario).unwrap();
    std::fs::write(d.join("g.toml"), gains).unwrap();
    d
}

#[test]
fn a_tuned_search_gives_its_gains_back_from_its_seed_and_a_scenario_flies_them_by_name() {
    // The search itself (a short window, the smallest budget of two generations) …
    let mut cfg = config("case1_geometric");
    cfg.run.duration_s = 36.0;
    let a = kestrel_tools::tune::tune(&cfg, 21, 7).unwrap();
    let b = kestrel_tools::tune::tune(&cfg, 21, 7).unwrap();
    assert_eq!(a.gains_toml, b.gains_toml, "the same seed, the same gains");
    assert_eq!(a.evaluations, b.evaluations);
    assert!(a.evaluations <= 21 + 1, "{} flights for a budget of 21 (and the file's own score)", a.evaluations);
    assert!(a.best.objective <= a.start.objective, "the start is among the candidates");
    // … and the file it writes, taken by a scenario with `gains = "g.toml"`: the same
    // score, from the file's numbers.
    let src = std::fs::read_to_string(kestrel_tests::repo_root().join("config/case1_geometric.toml")).unwrap();
    let i = src.find("\n[geometric]").unwrap();
    let j = src[i..].find("\n[bounds]").unwrap() + i;
    let scenario = format!("gains = \"g.toml\"\n{}{}", &src[..i], &src[j..]);
    let d = scratch(&scenario, &a.gains_toml);
    let mut flown = kestrel_common::Config::load(&d.join("s.toml")).unwrap_or_else(|e| panic!("{e}"));
    flown.run.duration_s = 36.0;
    assert_eq!(kestrel_tools::tune::evaluate(&flown).objective, a.best.objective);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_gains_file_error_names_the_gains_file_and_its_line_and_a_table_set_twice_is_refused() {
    let src = std::fs::read_to_string(kestrel_tests::repo_root().join("config/case1_geometric.toml")).unwrap();
    let scenario = format!("gains = \"g.toml\"\n{src}");
    // [geometric] in both: refused, naming both places.
    let d = scratch(&scenario, "[geometric]\nk_x = [1.0, 1.0, 1.0]\n");
    let e = kestrel_common::Config::load(&d.join("s.toml")).unwrap_err();
    assert_eq!((e.file.file_name().unwrap().to_str(), e.line, e.field.as_deref()), (Some("g.toml"), Some(1), Some("geometric")), "{e}");
    assert!(e.message.contains("s.toml:"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
    // A bad gain in the file: its own line, after the scenario's have been counted.
    let i = scenario.find("\n[geometric]").unwrap();
    let j = scenario[i..].find("\n[bounds]").unwrap() + i;
    let scenario = format!("{}{}", &scenario[..i], &scenario[j..]);
    let d = scratch(&scenario, "# tuned\n[geometric]\nk_x = [1.0, 1.0, 1.0]\nk_v = [1.0, -2.0, 1.0]\n");
    let e = kestrel_common::Config::load(&d.join("s.toml")).unwrap_err();
    assert_eq!((e.file.file_name().unwrap().to_str(), e.line, e.field.as_deref()), (Some("g.toml"), Some(4), Some("geometric.k_v[1]")), "{e}");
    // Another table than a gain table: refused.
    std::fs::write(d.join("g.toml"), "[plant]\nmass_kg = 2.0\n").unwrap();
    let e = kestrel_common::Config::load(&d.join("s.toml")).unwrap_err();
    assert_eq!((e.line, e.field.as_deref()), (Some(1), Some("plant")), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}
