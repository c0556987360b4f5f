//! The yaw limit cycle of case 1 measured: its amplitude and frequency against the
//! motor lag τ_m and Γ₃, and what `attitude.sgn_boundary_layer` does to it
//! (docs/design.md §1.5). Each row is one `kestrel sim` run of config/case1.toml with
//! the named changes, measured on t ≥ run.window_start_s.
//!
//! cargo run --release -p kestrel-tools --example yaw_limit_cycle

use kestrel_common::config::Config;
use kestrel_common::metrics::{attitude_error_rad, position_error_m};
use kestrel_tools::sim::Simulation;
use std::path::Path;

/// What one run measured.
struct Row {
    yaw_max_deg: f64,
    /// The strongest spectral line of the yaw error in 0.2..10 Hz, and its amplitude.
    freq_hz: f64,
    line_amp_deg: f64,
    roll_pitch_max_deg: f64,
    pos_max_m: f64,
}

fn fly(cfg: &Config) -> Row {
    let mut sim = Simulation::new(cfg);
    let first = (cfg.run.window_start_s / cfg.run.dt_s).round() as u64;
    let mut yaw = Vec::new();
    let (mut rp, mut pos) = (0.0f64, 0.0f64);
    for k in 0..cfg.steps() {
        let t = sim.tick();
        if k < first {
            continue;
        }
        let e = attitude_error_rad(&t.plant.truth, &t.actuator);
        yaw.push(e[2].to_degrees());
        rp = rp.max(e[0].abs().to_degrees()).max(e[1].abs().to_degrees());
        let p = position_error_m(&t.plant.truth, &t.setpoint);
        pos = pos.max(p[0].abs()).max(p[1].abs()).max(p[2].abs());
    }
    let yaw_max_deg = yaw.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mean = yaw.iter().sum::<f64>() / yaw.len() as f64;
    // Goertzel-free: a plain DFT on a 0.01 Hz grid; amplitude of a sinusoid = 2|X|/N.
    let (mut best_f, mut best_a) = (0.0, 0.0);
    let n = yaw.len() as f64;
    let mut f = 0.2;
    while f <= 10.0 {
        let w = 2.0 * std::f64::consts::PI * f * cfg.run.dt_s;
        let (mut re, mut im) = (0.0, 0.0);
        for (i, y) in yaw.iter().enumerate() {
            let (s, c) = (w * i as f64).sin_cos();
            re += (y - mean) * c;
            im += (y - mean) * s;
        }
        let a = 2.0 * (re * re + im * im).sqrt() / n;
        if a > best_a {
            (best_f, best_a) = (f, a);
        }
        f += 0.01;
    }
    Row { yaw_max_deg, freq_hz: best_f, line_amp_deg: best_a, roll_pitch_max_deg: rp, pos_max_m: pos }
}

fn main() {
    let base = Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/case1.toml")).unwrap_or_else(|e| panic!("{e}"));
    println!("case 1, realistic; yaw error on t ≥ {} s", base.run.window_start_s);
    println!("{:<44} {:>9} {:>8} {:>10} {:>12} {:>9}", "variant", "yaw max°", "line Hz", "line amp°", "roll/pitch°", "pos max m");
    let row = |name: String, cfg: &Config| {
        let r = fly(cfg);
        println!(
            "{name:<44} {:>9.3} {:>8.2} {:>10.3} {:>12.3} {:>9.4}",
            r.yaw_max_deg, r.freq_hz, r.line_amp_deg, r.roll_pitch_max_deg, r.pos_max_m
        );
    };
    let with = |f: &dyn Fn(&mut Config)| {
        let mut c = base.clone();
        f(&mut c);
        c
    };
    println!("-- the paper's sgn, against the motor lag τ_m (Γ₃ = 1.5)");
    for tau_ms in [0.0, 10.0, 20.0, 30.0, 40.0] {
        row(format!("τ_m = {tau_ms} ms"), &with(&|c| c.plant.realistic.motor_tau_s = tau_ms / 1000.0));
    }
    println!("-- the paper's sgn, against Γ₃ (τ_m = 20 ms)");
    for g3 in [0.5, 1.0, 1.5, 2.0, 3.0] {
        row(format!("Γ₃ = {g3}"), &with(&|c| c.attitude.big_gamma[2] = g3));
    }
    println!("-- the paper's sgn, heavier or slower (τ_m = 20 ms)");
    row("J × 1.5".into(), &with(&|c| c.plant.inertia_kg_m2.iter_mut().for_each(|j| *j *= 1.5)));
    row("yaw drag K6 × 2".into(), &with(&|c| c.plant.drag[5] *= 2.0));
    println!("-- attitude.sgn_boundary_layer = [δ, δ, δ] rad/s: every axis");
    for d in [0.02, 0.1] {
        row(format!("δ = {d} on φ, θ, ψ"), &with(&|c| c.attitude.sgn_boundary_layer = Some([d; 3])));
    }
    println!("-- attitude.sgn_boundary_layer = [0, 0, δ] rad/s: yaw only");
    for d in [0.02, 0.05, 0.1, 0.2] {
        let on = |c: &mut Config| c.attitude.sgn_boundary_layer = Some([0.0, 0.0, d]);
        row(format!("δ = {d}"), &with(&on));
        row(format!("δ = {d}, J × 1.5"), &with(&|c| {
            on(c);
            c.plant.inertia_kg_m2.iter_mut().for_each(|j| *j *= 1.5);
        }));
    }
    println!("-- attitude.sgn_boundary_layer = [0.01, 0.01, 0.1] rad/s: the recommended layer");
    let on = |c: &mut Config| c.attitude.sgn_boundary_layer = Some([0.01, 0.01, 0.1]);
    row("nominal".into(), &with(&on));
    row("J × 1.5".into(), &with(&|c| {
        on(c);
        c.plant.inertia_kg_m2.iter_mut().for_each(|j| *j *= 1.5);
    }));
    for tau_ms in [10.0, 30.0, 40.0] {
        row(format!("τ_m = {tau_ms} ms"), &with(&|c| {
            on(c);
            c.plant.realistic.motor_tau_s = tau_ms / 1000.0;
        }));
    }
    row("J × 1.5, τ_m = 40 ms".into(), &with(&|c| {
        on(c);
        c.plant.inertia_kg_m2.iter_mut().for_each(|j| *j *= 1.5);
        c.plant.realistic.motor_tau_s = 0.04;
    }));
    row("Γ₃ = 3".into(), &with(&|c| {
        on(c);
        c.attitude.big_gamma[2] = 3.0;
    }));
}
