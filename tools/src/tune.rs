//! `kestrel tune`: a law's gains searched by CMA-ES on one scenario, every law under
//! the same budget and the same objective (docs/design.md §1.11).
//!
//! The search runs in the log of each gain's factor on the law's shipped default,
//! x = ln(g / g₀), started at x = 0 with step 0.3 and held to |x| ≤ 3 (a factor of
//! 1/20 to 20); the x and y gains (roll and pitch) share one factor, z (yaw) has its
//! own, and a gain whose default is zero stays zero. Each candidate flies the whole
//! scenario in the single-process simulator and is scored by [`objective`]; the
//! defaults are scored too, and the best of all is kept. CMA-ES is seeded and the
//! flights are deterministic, so a seed gives its gains back exactly.

use crate::sim::Simulation;
use kestrel_common::config::{Config, ControllerKind};
use kestrel_common::metrics::{EffortSummary, ErrorSummary};

/// One tuned gain array: its table and key in the scenario, and the field itself.
#[derive(Clone, Copy)]
pub struct GainArray {
    pub table: &'static str,
    pub key: &'static str,
    /// The array in a scenario (PD's, written out by [`GainSpace::new`]).
    field: fn(&mut Config) -> &mut [f64; 3],
}

impl std::fmt::Debug for GainArray {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.table, self.key)
    }
}

const fn g(table: &'static str, key: &'static str, field: fn(&mut Config) -> &mut [f64; 3]) -> GainArray {
    GainArray { table, key, field }
}

const RISE_II: [GainArray; 8] = [
    g("position", "alpha", |c| &mut c.position.alpha),
    g("position", "k_chi", |c| &mut c.position.k_chi),
    g("position", "epsilon", |c| &mut c.position.epsilon),
    g("position", "gamma", |c| &mut c.position.gamma),
    g("attitude", "lambda", |c| &mut c.attitude.lambda),
    g("attitude", "big_lambda", |c| &mut c.attitude.big_lambda),
    g("attitude", "k_r", |c| &mut c.attitude.k_r),
    g("attitude", "big_gamma", |c| &mut c.attitude.big_gamma),
];
// PD's gains are optional in a scenario; the space writes the resolved ones out first.
const PD: [GainArray; 4] = [
    g("pd", "k_p", |c| c.pd.k_p.get_or_insert([0.0; 3])),
    g("pd", "k_d", |c| c.pd.k_d.get_or_insert([0.0; 3])),
    g("pd", "k_p_eta", |c| c.pd.k_p_eta.get_or_insert([0.0; 3])),
    g("pd", "k_d_eta", |c| c.pd.k_d_eta.get_or_insert([0.0; 3])),
];
const PX4: [GainArray; 8] = [
    g("px4", "pos_p", |c| &mut c.px4.pos_p),
    g("px4", "vel_p_acc", |c| &mut c.px4.vel_p_acc),
    g("px4", "vel_i_acc", |c| &mut c.px4.vel_i_acc),
    g("px4", "vel_d_acc", |c| &mut c.px4.vel_d_acc),
    g("px4", "att_p", |c| &mut c.px4.att_p),
    g("px4", "rate_p", |c| &mut c.px4.rate_p),
    g("px4", "rate_i", |c| &mut c.px4.rate_i),
    g("px4", "rate_d", |c| &mut c.px4.rate_d),
];
const GEOMETRIC: [GainArray; 4] = [
    g("geometric", "k_x", |c| &mut c.geometric.k_x),
    g("geometric", "k_v", |c| &mut c.geometric.k_v),
    g("geometric", "k_r", |c| &mut c.geometric.k_r),
    g("geometric", "k_omega", |c| &mut c.geometric.k_omega),
];

/// The gains a law's tuning searches (each an array per axis).
pub fn tuned_gains(kind: ControllerKind) -> &'static [GainArray] {
    match kind {
        ControllerKind::RiseIi => &RISE_II,
        ControllerKind::Pd => &PD,
        ControllerKind::Px4Cascade => &PX4,
        ControllerKind::Geometric => &GEOMETRIC,
    }
}

/// The search bound on ln(g / g₀).
pub const MAX_LOG_FACTOR: f64 = 3.0;
/// CMA-ES's initial step in ln(g / g₀).
pub const INITIAL_STEP: f64 = 0.3;

/// What one flight of a candidate scored, and what went into the score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    pub objective: f64,
    pub errors: ErrorSummary,
    pub effort: EffortSummary,
    pub bounds_broken: usize,
    pub finite: bool,
}

/// The objective, smaller is better, each term as a fraction of what the paper
/// allows:
///
/// ```text
/// J = ‖pos_rms‖ / 0.1 m + ‖att_rms‖ / 0.5° + 10 · saturated_share + broken bounds
/// ```
///
/// over the scenario's window (after the transient), ‖·‖ the Euclidean norm over the
/// three axes, `saturated_share` the share of ticks the mixer clipped, and each broken
/// bound of `[bounds]` adding 1 (as much as an RMS error at its bound). A flight that
/// diverged scores 10⁶.
pub fn objective(e: &ErrorSummary, effort: &EffortSummary, bounds_broken: usize, finite: bool) -> f64 {
    let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let j = norm(e.pos_err_rms_m) / 0.1 + norm(e.att_err_rms_deg) / 0.5 + 10.0 * effort.saturated_share + bounds_broken as f64;
    if finite && j.is_finite() { j } else { 1e6 }
}

/// Fly `cfg` once in the simulator and score it.
pub fn evaluate(cfg: &Config) -> Evaluation {
    let summary = Simulation::run(cfg, cfg.steps());
    let errors = ErrorSummary {
        pos_err_max_m: summary.pos_err_max_m,
        pos_err_rms_m: summary.pos_err_rms_m,
        att_err_max_deg: summary.att_err_max_deg,
        att_err_rms_deg: summary.att_err_rms_deg,
    };
    let effort = summary.effort.unwrap_or_default();
    let bounds_broken = summary.verdicts(cfg).iter().filter(|v| !v.ok).count();
    Evaluation { objective: objective(&errors, &effort, bounds_broken, summary.finite), errors, effort, bounds_broken, finite: summary.finite }
}

/// One search dimension: which array, and which of its entries share the factor.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dim {
    array: usize,
    entries: &'static [usize],
}

/// The search space of `base` (a law's gains, as the scenario sets them, or the
/// law's defaults where it does not).
#[derive(Debug, Clone)]
pub struct GainSpace {
    base: Config,
    arrays: &'static [GainArray],
    /// The starting gains, per array.
    start: Vec<[f64; 3]>,
    dims: Vec<Dim>,
}

impl GainSpace {
    /// The space of `cfg.controller`'s gains around the values `cfg` flies.
    pub fn new(cfg: &Config) -> Self {
        let mut base = cfg.clone();
        if base.controller == ControllerKind::Pd {
            // The PD gains in effect, written out, so that each is a number to scale.
            let r = base.pd_resolved();
            (base.pd.k_p, base.pd.k_d, base.pd.k_p_eta, base.pd.k_d_eta) = (Some(r.k_p), Some(r.k_d), Some(r.k_p_eta), Some(r.k_d_eta));
        }
        let arrays = tuned_gains(base.controller);
        let start: Vec<[f64; 3]> = arrays.iter().map(|a| *(a.field)(&mut base)).collect();
        let mut dims = Vec::new();
        for (array, s) in start.iter().enumerate() {
            for entries in [&[0usize, 1][..], &[2usize][..]] {
                if entries.iter().all(|&i| s[i] != 0.0) {
                    dims.push(Dim { array, entries });
                }
            }
        }
        Self { base, arrays, start, dims }
    }

    /// How many numbers the search moves.
    pub fn dims(&self) -> usize {
        self.dims.len()
    }

    /// The gains at log factors `x` (held to ±[`MAX_LOG_FACTOR`]), per array.
    pub fn gains(&self, x: &[f64]) -> Vec<[f64; 3]> {
        let mut out = self.start.clone();
        for (d, &xi) in self.dims.iter().zip(x) {
            let f = xi.clamp(-MAX_LOG_FACTOR, MAX_LOG_FACTOR).exp();
            for &i in d.entries {
                out[d.array][i] = self.start[d.array][i] * f;
            }
        }
        out
    }

    /// The scenario flying the gains at `x`.
    pub fn config(&self, x: &[f64]) -> Config {
        self.with(&self.gains(x))
    }

    /// The scenario flying the gains at `x` as the gains file writes them (rounded).
    pub fn config_as_written(&self, x: &[f64]) -> Config {
        self.with(&self.gains(x).into_iter().map(|v| v.map(round6)).collect::<Vec<_>>())
    }

    fn with(&self, gains: &[[f64; 3]]) -> Config {
        let mut cfg = self.base.clone();
        for (a, v) in self.arrays.iter().zip(gains) {
            *(a.field)(&mut cfg) = *v;
        }
        cfg
    }

    /// The gains at `x` as a gains file's tables (TOML).
    pub fn toml(&self, x: &[f64]) -> String {
        let mut out = String::new();
        let mut table = "";
        for (a, v) in self.arrays.iter().zip(self.gains(x)) {
            if a.table != table {
                out.push_str(&format!("{}[{}]\n", if table.is_empty() { "" } else { "\n" }, a.table));
                table = a.table;
            }
            out.push_str(&format!("{} = [{:?}, {:?}, {:?}]\n", a.key, round6(v[0]), round6(v[1]), round6(v[2])));
        }
        out
    }
}

/// Six significant digits: a gains file a person reads (the scores are recomputed
/// from the file's own numbers).
fn round6(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = 10f64.powi(5 - x.abs().log10().floor() as i32);
    (x * e).round() / e
}

/// What a search found.
#[derive(Debug, Clone)]
pub struct TuneResult {
    /// The shipped gains, scored.
    pub start: Evaluation,
    /// The best gains, scored by flying the gains file's own (rounded) numbers.
    pub best: Evaluation,
    /// The gains file's tables.
    pub gains_toml: String,
    /// Flights flown, the defaults' included.
    pub evaluations: usize,
}

/// Search `cfg.controller`'s gains on `cfg` with `budget` flights, from `seed`.
pub fn tune(cfg: &Config, budget: usize, seed: u64) -> Result<TuneResult, String> {
    let space = GainSpace::new(cfg);
    let n = space.dims();
    let start = evaluate(&space.config(&vec![0.0; n]));
    let score = |x: &cmaes::DVector<f64>| evaluate(&space.config(x.as_slice())).objective;
    // CMA-ES's default population, 4 + ⌊3 ln n⌋, and as many whole generations as the
    // budget holds beside the defaults' flight: no law gets a flight more.
    let lambda = 4 + (3.0 * (n as f64).ln()).floor() as usize;
    let generations = budget.saturating_sub(1) / lambda;
    if generations == 0 {
        return Err(format!("argument `--budget {budget}`: one generation of this law's search is {lambda} flights, beside the defaults' one: give at least {}", lambda + 1));
    }
    let mut state = cmaes::CMAESOptions::new(vec![0.0; n], INITIAL_STEP)
        .seed(seed)
        .population_size(lambda)
        .max_generations(generations)
        .build(score)
        .map_err(|e| format!("the search could not start: {e:?}"))?;
    let result = state.run_parallel();
    let mut evaluations = 1 + state.function_evals();
    let (mut x, mut best) = (vec![0.0; n], start);
    if let Some(found) = result.overall_best.filter(|b| b.value < start.objective) {
        x = found.point.as_slice().to_vec();
        // The file's rounded numbers are what a scenario will fly: score those.
        best = evaluate(&space.config_as_written(&x));
        evaluations += 1;
    }
    Ok(TuneResult { start, best, gains_toml: space.toml(&x), evaluations })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case1(kind: &str) -> Config {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/case1.toml");
        let mut c = Config::load(&p).unwrap();
        c.controller = match kind {
            "pd" => ControllerKind::Pd,
            "px4" => ControllerKind::Px4Cascade,
            "geometric" => ControllerKind::Geometric,
            _ => ControllerKind::RiseIi,
        };
        c
    }

    #[test]
    fn each_law_searches_its_own_gains_x_and_y_together_and_leaves_zero_gains_at_zero() {
        let s = GainSpace::new(&case1("rise"));
        assert_eq!(s.dims(), 16);
        // PX4's z velocity D and yaw rate D default to zero: 16 − 2.
        let px4 = GainSpace::new(&case1("px4"));
        assert_eq!(px4.dims(), 14);
        let mut x = vec![0.0; px4.dims()];
        x[0] = 2f64.ln(); // pos_p, x and y
        x[1] = 10.0; // pos_p z, past the bound
        let c = px4.config(&x);
        assert!((c.px4.pos_p[0] - 1.9).abs() < 1e-12 && (c.px4.pos_p[1] - 1.9).abs() < 1e-12, "{:?}", c.px4.pos_p);
        assert!((c.px4.pos_p[2] - 3f64.exp()).abs() < 1e-12, "held to e³: {:?}", c.px4.pos_p);
        assert_eq!(c.px4.vel_d_acc[2], 0.0);
        // PD's gains are the resolved ones.
        let pd = GainSpace::new(&case1("pd"));
        assert_eq!(pd.config(&vec![0.0; pd.dims()]).pd.k_p, Some([1.1, 1.1, 0.95]));
    }

    #[test]
    fn the_gains_file_holds_the_tuned_tables_and_parses_back_as_the_same_gains() {
        let s = GainSpace::new(&case1("geometric"));
        let x: Vec<f64> = (0..s.dims()).map(|i| 0.1 * i as f64 - 0.3).collect();
        let text = s.toml(&x);
        assert!(text.starts_with("[geometric]\nk_x = ["), "{text}");
        let t: toml::Table = toml::from_str(&text).unwrap();
        let k_v = t["geometric"]["k_v"].as_array().unwrap();
        let want = s.gains(&x)[1];
        assert!((k_v[2].as_float().unwrap() / want[2] - 1.0).abs() < 1e-5, "{k_v:?} vs {want:?}");
    }

    #[test]
    fn the_objective_weighs_each_error_by_the_papers_bound_and_a_diverged_flight_last() {
        let e = ErrorSummary { pos_err_max_m: [0.0; 3], pos_err_rms_m: [0.03, 0.04, 0.0], att_err_max_deg: [0.0; 3], att_err_rms_deg: [0.0, 0.0, 0.5] };
        let effort = EffortSummary { saturated_share: 0.01, ..Default::default() };
        assert!((objective(&e, &effort, 2, true) - (0.5 + 1.0 + 0.1 + 2.0)).abs() < 1e-12);
        assert_eq!(objective(&e, &effort, 0, false), 1e6);
    }
}
