//! One full 2 ms tick (plant RK4 + IMU + I&I + RISE + mixer + metrics), and the plant
//! alone, so the controllers' share is visible side by side.

use criterion::{criterion_group, criterion_main, Criterion};
use kestrel_common::config::Config;
use kestrel_common::samples::ActuatorCommand;
use kestrel_tools::sim::Simulation;
use std::hint::black_box;
use std::path::Path;

fn case1() -> Config {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/case1.toml");
    Config::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let cfg = case1();
    let mut sim = Simulation::new(&cfg);
    // Fly into the circle first so the bench measures a representative state.
    for _ in 0..10_000 {
        sim.tick();
    }
    c.bench_function("tick: controllers + plant (case 1)", |b| b.iter(|| black_box(sim.tick())));

    let mut plant = kestrel_plant::PlantEmulator::from_config(&cfg);
    let cmd = ActuatorCommand { motor_force_n: [2.45; 4], ..Default::default() };
    c.bench_function("tick: plant alone (RK4, 4 substeps)", |b| {
        b.iter(|| {
            black_box(plant.publish());
            plant.apply(black_box(&cmd));
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
