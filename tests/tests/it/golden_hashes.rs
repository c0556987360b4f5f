//! The state hashes of the shipped scenarios, recorded before the architecture
//! refactor: any change to the control math, the plant, the config defaults or the
//! tick order changes them. The topology tests check that `kestrel up` in lockstep
//! gives the simulator's hash, so these pin both.
//!
//! If a change is *meant* to alter a trajectory, update the hash here in the same
//! commit and say why in its message.

use kestrel_tests::config;
use kestrel_tools::sim::Simulation;

fn hash_of(name: &str) -> String {
    let cfg = config(name);
    Simulation::run(&cfg, cfg.steps()).state_hash
}

#[test]
fn case1_state_hash_is_unchanged() {
    assert_eq!(hash_of("case1"), "40e878eb1d7892e7a69afb6c55d2f828f25fb0b849e8bd2f86ed710f66c61e73");
}

#[test]
fn case2_pd_state_hash_is_unchanged() {
    assert_eq!(hash_of("case2_pd"), "84a33965a6a27d77e79d9dc46188d7e636dc8c4e04f37a4e7c7986e70287d00d");
}

#[test]
fn case3_state_hash_is_unchanged() {
    assert_eq!(hash_of("case3"), "b01f12063b4c988f5143b388cbf3e33ea3daf59cb4ad21467c952eeeb45185fc");
}
