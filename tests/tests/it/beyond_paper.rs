//! The options beyond the paper, on case 1: what each is for, measured, and that the
//! paper's law is what runs without them.

use kestrel_tests::config;
use kestrel_tools::sim::Simulation;
use kestrel_tools::summary::RunSummary;

fn fly(cfg: &kestrel_common::Config) -> RunSummary {
    let s = Simulation::run(cfg, cfg.steps());
    assert!(s.finite, "diverged");
    s
}

fn max3(a: [f64; 3]) -> f64 {
    a[0].max(a[1]).max(a[2])
}

#[test]
fn thrust_bias_estimate_holds_case1_from_0_8_to_1_3_kg() {
    // The controllers assume 1.0 kg throughout; only the plant's truth changes.
    for mass_kg in [0.8, 0.9, 1.1, 1.2, 1.3] {
        let mut cfg = config("case1");
        cfg.plant.mass_kg = mass_kg;
        cfg.position.estimate_thrust_bias = true;
        let s = fly(&cfg);
        println!("plant {mass_kg} kg, bias estimated: position error max {:?} m", s.pos_err_max_m);
        for (i, e) in s.pos_err_max_m.iter().enumerate() {
            assert!(*e <= 0.1, "plant {mass_kg} kg: position error axis {i} = {e} m");
        }
    }
}

#[test]
fn the_papers_law_cannot_fly_an_unknown_payload() {
    // What the option is for: the same 1.1 kg plant without it never leaves the ground.
    let mut cfg = config("case1");
    cfg.plant.mass_kg = 1.1;
    let s = fly(&cfg);
    assert!(s.pos_err_max_m[2] > 0.5, "z error {} m", s.pos_err_max_m[2]);
}

#[test]
fn sgn_boundary_layer_ends_the_yaw_limit_cycle() {
    let paper = fly(&config("case1"));
    let layer = |cfg: &mut kestrel_common::Config| cfg.attitude.sgn_boundary_layer = Some([0.01, 0.01, 0.1]);
    let mut cfg = config("case1");
    layer(&mut cfg);
    let on = fly(&cfg);
    println!("yaw error max: paper {:.3}°, boundary layer {:.3}°", paper.att_err_max_deg[2], on.att_err_max_deg[2]);
    assert!(paper.att_err_max_deg[2] > 0.3, "the limit cycle this is about: {}°", paper.att_err_max_deg[2]);
    assert!(on.att_err_max_deg[2] <= 0.2, "yaw {}°", on.att_err_max_deg[2]);
    // Roll, pitch and position no worse than the paper's law.
    for i in 0..2 {
        assert!(on.att_err_max_deg[i] <= paper.att_err_max_deg[i], "axis {i}: {} vs {}", on.att_err_max_deg[i], paper.att_err_max_deg[i]);
    }
    assert!(max3(on.pos_err_max_m) <= max3(paper.pos_err_max_m), "{:?} vs {:?}", on.pos_err_max_m, paper.pos_err_max_m);
    // J × 1.5: the paper's law breaks the 0.5° bound, the layer holds it.
    let heavy = |cfg: &mut kestrel_common::Config| cfg.plant.inertia_kg_m2.iter_mut().for_each(|j| *j *= 1.5);
    let mut cfg = config("case1");
    heavy(&mut cfg);
    let paper_heavy = fly(&cfg);
    layer(&mut cfg);
    let on_heavy = fly(&cfg);
    println!("J × 1.5, yaw error max: paper {:.3}°, boundary layer {:.3}°", paper_heavy.att_err_max_deg[2], on_heavy.att_err_max_deg[2]);
    assert!(paper_heavy.att_err_max_deg[2] > 0.5, "{}", paper_heavy.att_err_max_deg[2]);
    assert!(max3(on_heavy.att_err_max_deg) <= 0.5, "{:?}", on_heavy.att_err_max_deg);
}

#[test]
fn options_off_are_the_papers_trajectory() {
    // Written out at their defaults, the options change nothing (the golden hash of
    // case 1 is pinned in golden_hashes.rs; here: the explicit "off" is the same run).
    let base = fly(&config("case1"));
    let mut cfg = config("case1");
    cfg.position.estimate_thrust_bias = false;
    cfg.attitude.sgn_boundary_layer = Some([0.0; 3]);
    assert_eq!(fly(&cfg).state_hash, base.state_hash);
}

#[test]
fn the_mass_estimate_holds_case1_and_the_calm_figure_eight_from_half_to_twice_the_mass() {
    // The controllers assume 1.0 kg throughout; the plant from 0.5 to 2.0 kg. With the
    // options on (the mass and the thrust-bias estimates), within 0.05 m after the
    // transient, on the paper's circle and on hard.toml's figure-eight, calm (its wind
    // is a disturbance of its own: a 0.5 kg vehicle feels twice the gusts).
    for name in ["case1", "figure8_wind"] {
        for mass_kg in [0.5, 0.7, 1.4, 2.0] {
            let mut cfg = config(name);
            cfg.plant.wind = None;
            cfg.plant.mass_kg = mass_kg;
            cfg.position.estimate_thrust_bias = true;
            cfg.position.estimate_mass = true;
            let s = fly(&cfg);
            println!("{name}, plant {mass_kg} kg: position error max {:?} m", s.pos_err_max_m);
            assert!(max3(s.pos_err_max_m) <= 0.05, "{name}, plant {mass_kg} kg: {:?} m", s.pos_err_max_m);
        }
    }
}
