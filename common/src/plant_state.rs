//! The plant's state vector, laid out once: the emulator integrates it, the state
//! hash digests it, and `kestrel report` rebuilds it from a log's plant/truth.

use crate::samples::PlantTruth;

/// ξ (0..3), ξ̇ (3..6), η (6..9), η̇ (9..12), rotor lifts f1..f4 (12..16).
pub const NX: usize = 16;
pub type State = [f64; NX];

pub const POS: usize = 0;
pub const VEL: usize = 3;
pub const ETA: usize = 6;
pub const RATE: usize = 9;
pub const MOT: usize = 12;

/// The state a plant/truth sample was published from (it carries all of it).
pub fn from_truth(t: &PlantTruth) -> State {
    let mut x = [0.0; NX];
    x[POS..POS + 3].copy_from_slice(&t.pos_m);
    x[VEL..VEL + 3].copy_from_slice(&t.vel_m_s);
    x[ETA..ETA + 3].copy_from_slice(&t.eta_rad);
    x[RATE..RATE + 3].copy_from_slice(&t.eta_rate_rad_s);
    x[MOT..MOT + 4].copy_from_slice(&t.motor_force_n);
    x
}
