//! The state hashes of every shipped scenario (config/*.toml), recorded before the
//! architecture refactor: any change to the control math, the plant, the config
//! defaults or the tick order changes them. The topology tests check that `kestrel up`
//! in lockstep gives the simulator's hash, so these pin both.
//!
//! If a change is *meant* to alter a trajectory, update the hash here in the same
//! commit and say why in its message.
//!
//! They are a property of the code, not of the machine: x86_64 and aarch64 give them
//! bit for bit (`tools/scripts/cross-aarch64.sh` flies this table's scenarios with the
//! aarch64 `kestrel sim` under qemu-aarch64, and reads the table from this file).

use kestrel_tests::{config, repo_root};
use kestrel_tools::sim::Simulation;

/// Every shipped scenario and its state hash.
const GOLDEN: [(&str, &str); 8] = [
    ("case1", "40e878eb1d7892e7a69afb6c55d2f828f25fb0b849e8bd2f86ed710f66c61e73"),
    // The comparison's laws on case 1's circle (recorded when they were added).
    ("case1_geometric", "4353b7a182c15e78a1c299254fa6543cebe59e2fe2e617db0f26737a1e16a257"),
    // The serial-IMU scenario flown all emulated in one process is case 1 itself.
    ("case1_hils", "40e878eb1d7892e7a69afb6c55d2f828f25fb0b849e8bd2f86ed710f66c61e73"),
    ("case1_options", "c1ee6332e92e9e8a980edcbb4f8f8c45af2cb70a7f0a0de55fe47471ed9078b6"),
    ("case1_px4", "f8f59b63a08812dd6c19b1bd0447c497b014a6d98cd4f19d25155bb57d2db779"),
    ("case2_pd", "84a33965a6a27d77e79d9dc46188d7e636dc8c4e04f37a4e7c7986e70287d00d"),
    ("case3", "b01f12063b4c988f5143b388cbf3e33ea3daf59cb4ad21467c952eeeb45185fc"),
    // The paper's law on a figure-eight in wind (recorded when wind was added).
    ("figure8_wind", "6443b56a245d65d2984b100b3fa4357eb2cb46bf91cdf9324c5e98ba7c2906ab"),
];

/// What a hash that differs only on another machine means.
const ACROSS_MACHINES: &str = "A hash that holds on x86_64 and differs on another architecture means \
    floating point rounds differently there: a fused multiply-add (rustc never contracts a*b+c \
    by itself; look for f64::mul_add, or RUSTFLAGS with -C target-cpu / target-feature=+fma \
    reaching an intrinsic), or a libm whose sin, cos, exp or powf rounds differently (Rust's f64 \
    math calls the platform's libm: glibc on both Debian targets; another C library, or a glibc \
    update, may change the last bit). Find the first tick that differs with `kestrel replay` \
    of a log from each machine.";

fn hash_of(name: &str) -> String {
    let mut cfg = config(name);
    // The serial IMU's scenario flies all emulated in one process.
    kestrel_tools::sim::all_emulated(&mut cfg);
    Simulation::run(&cfg, cfg.steps()).state_hash
}

#[test]
fn every_shipped_scenario_has_a_golden_hash() {
    let mut shipped: Vec<String> = std::fs::read_dir(repo_root().join("config"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().to_string())
        .collect();
    shipped.sort();
    assert_eq!(shipped, GOLDEN.map(|(n, _)| n.to_string()), "config/ and the golden table name the same scenarios");
}

#[test]
fn every_shipped_scenario_flies_its_golden_state_hash() {
    let wrong: Vec<String> = GOLDEN
        .iter()
        .filter_map(|(name, want)| {
            let got = hash_of(name);
            (got != *want).then(|| format!("{name}: state_hash {got}, golden {want}"))
        })
        .collect();
    assert!(wrong.is_empty(), "{}\n{ACROSS_MACHINES}", wrong.join("\n"));
}
