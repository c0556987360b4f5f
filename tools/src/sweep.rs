//! `kestrel sweep`: a Monte Carlo robustness study on the single-process simulator.
//!
//! Run k of a sweep flies the scenario with the perturbation file's fields drawn by a
//! generator seeded from (the file's `seed`, k) alone, so any run is reproducible on
//! its own, in any shard, on any machine: `--write-config K` writes the very text run
//! k flew, and `kestrel sim` on it gives its `state_hash`. Each run is
//! [`Simulation::run`], the loop `kestrel sim` runs (the services' step types).
//!
//! The runs are spread over `jobs` threads; the results are ordered by run, and every
//! figure of the summary is a function of the set of runs alone, so the shards of a
//! sweep merged ([`merge`]) give the summary one process gives.

use crate::sim::Simulation;
use crate::summary::RunSummary;
use kestrel_common::config::{Config, ConfigError, Dist, Perturbation};
use kestrel_common::metrics::{Case3Metrics, EffortSummary, ErrorSummary};
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The files a sweep writes in its output directory.
pub const RESULTS_CSV: &str = "results.csv";
pub const SUMMARY_JSON: &str = "summary.json";
/// What `merge` needs to rebuild the sweep: the scenario, the perturbation, the slice.
pub const SWEEP_JSON: &str = "sweep.json";
/// How many of the worst runs the summary lists.
pub const WORST: usize = 10;

/// A failure, with the exit code it means.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SweepError {
    /// Bad input (a config, a perturbation file, a directory to merge): exit 2.
    Input(String),
    /// The sweep could not do its job (a file not written): exit 1.
    Failed(String),
}

impl std::fmt::Display for SweepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SweepError::Input(m) | SweepError::Failed(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for SweepError {}

impl From<ConfigError> for SweepError {
    fn from(e: ConfigError) -> Self {
        SweepError::Input(e.to_string())
    }
}

/// `--shard I/N`: the I-th (from 0) of N disjoint, contiguous slices of the runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    /// Parse `I/N`, 0 ≤ I < N.
    pub fn parse(s: &str) -> Result<Shard, SweepError> {
        let bad = || SweepError::Input(format!("`{s}`: a shard is I/N with 0 ≤ I < N, e.g. 0/4"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u64, u64) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The runs of this slice of `runs`: [I·R/N, (I+1)·R/N).
    pub fn range(&self, runs: u64) -> std::ops::Range<u64> {
        let at = |i: u64| ((i as u128 * runs as u128) / self.count as u128) as u64;
        at(self.index)..at(self.index + 1)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A sweep: a scenario, its perturbation, the number of runs.
#[derive(Debug)]
pub struct Sweep {
    pub base: Config,
    pub perturb: Perturbation,
    pub runs: u64,
    /// What `sweep.json` records, so that `merge` can rebuild this sweep.
    pub plan: Plan,
}

/// The sweep as `sweep.json` records it: enough to rebuild it anywhere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The scenario's file name (its directory left out: shards run from anywhere).
    pub config: String,
    /// The scenario, every field written out (what the runs perturb).
    pub config_toml: String,
    /// The perturbation file's name and text.
    pub perturb: String,
    pub perturb_toml: String,
    pub runs: u64,
    /// The slice these results are, if one.
    pub shard: Option<Shard>,
}

impl Sweep {
    /// A sweep of `runs` runs of `base` (loaded and checked) under the perturbation
    /// file at `perturb_path`.
    pub fn new(base: Config, config_path: &Path, perturb_path: &Path, runs: u64) -> Result<Sweep, SweepError> {
        let perturb_toml = std::fs::read_to_string(perturb_path)
            .map_err(|e| SweepError::Input(format!("{}: cannot read the perturbation file: {e}", perturb_path.display())))?;
        let config_toml = toml::to_string(&base).map_err(|e| SweepError::Input(format!("the scenario does not serialize: {e}")))?;
        let plan = Plan {
            config: file_name(config_path),
            config_toml,
            perturb: file_name(perturb_path),
            perturb_toml,
            runs,
            shard: None,
        };
        Self::from_plan(plan, Some(perturb_path))
    }

    /// Rebuild a sweep from its `sweep.json`; `perturb_path` names the file in errors.
    pub fn from_plan(plan: Plan, perturb_path: Option<&Path>) -> Result<Sweep, SweepError> {
        let base = Config::parse(&plan.config_toml, Path::new(&plan.config))?;
        let pp = perturb_path.map_or_else(|| PathBuf::from(&plan.perturb), Path::to_path_buf);
        let perturb = Perturbation::parse(&plan.perturb_toml, &pp, &base)?;
        if plan.runs == 0 {
            return Err(SweepError::Input("argument `--runs 0`: a sweep flies at least one run".into()));
        }
        Ok(Sweep { base, perturb, runs: plan.runs, plan })
    }

    /// Run k's draws, one per `[[param]]` in file order: the value, or the factor
    /// with `scale`. From a PCG64 whose state comes from (seed, k) and whose stream
    /// is k, so the draws of a run depend on nothing else.
    pub fn draw(&self, k: u64) -> Vec<f64> {
        let seed = self.perturb.file.seed;
        let state = ((splitmix64(seed) as u128) << 64) | splitmix64(seed ^ splitmix64(k)) as u128;
        let mut rng = Pcg64::new(state, k as u128);
        self.perturb
            .params
            .iter()
            .map(|p| {
                let s = &p.spec;
                if p.integer() {
                    return rng.random_range(s.low as u64..=s.high as u64) as f64;
                }
                match s.dist {
                    Dist::Uniform => s.low + (s.high - s.low) * rng.random::<f64>(),
                    Dist::LogUniform => (s.low.ln() + (s.high.ln() - s.low.ln()) * rng.random::<f64>()).exp().clamp(s.low, s.high),
                    Dist::Normal => {
                        let (m, sd) = (s.mean.expect("checked: normal has a mean"), s.sigma.expect("checked: normal has a sigma"));
                        // Truncated by rejection: validation keeps the mean inside and
                        // [low, high] ≥ σ wide, so each try is accepted with p ≥ 19 %.
                        loop {
                            let z: f64 = rng.sample(StandardNormal);
                            let x = m + sd * z;
                            if (s.low..=s.high).contains(&x) {
                                break x;
                            }
                        }
                    }
                }
            })
            .collect()
    }

    /// Run k's scenario: its TOML text (what `--write-config` writes) and the config
    /// it parses to (what the run flies).
    pub fn run_config(&self, k: u64) -> Result<(String, Config), SweepError> {
        let (text, cfg) = self.perturb.apply(&self.draw(k)).map_err(|e| {
            SweepError::Input(format!("run {k}: the drawn scenario is invalid: {}: {}", e.field.unwrap_or_default(), e.message))
        })?;
        Ok((text, cfg))
    }

    /// Run k's scenario as a file: a header naming the run, then its text.
    pub fn run_config_file(&self, k: u64) -> Result<String, SweepError> {
        let (text, _) = self.run_config(k)?;
        let mut head = format!(
            "# Run {k} of `kestrel sweep {} --perturb {} --runs {}` (seed {}): the scenario it flew.\n# `kestrel sim` on this file gives the run's state_hash.\n",
            self.plan.config, self.plan.perturb, self.runs, self.perturb.file.seed
        );
        for (p, x) in self.perturb.params.iter().zip(self.draw(k)) {
            let how = match (p.spec.scale, p.integer()) {
                (true, _) => format!("× {x:?}"),
                (false, true) => format!("= {}", x as u64),
                (false, false) => format!("= {x:?}"),
            };
            head.push_str(&format!("# {} {how}\n", p.spec.field));
        }
        Ok(head + "\n" + &text)
    }

    /// Fly run k.
    pub fn fly(&self, k: u64) -> Result<RunRecord, SweepError> {
        let (_, cfg) = self.run_config(k)?;
        let s = Simulation::run(&cfg, cfg.steps());
        Ok(RunRecord {
            run: k,
            values: self.draw(k),
            steps: s.steps,
            finite: s.finite,
            errors: ErrorSummary {
                pos_err_max_m: s.pos_err_max_m,
                pos_err_rms_m: s.pos_err_rms_m,
                att_err_max_deg: s.att_err_max_deg,
                att_err_rms_deg: s.att_err_rms_deg,
            },
            effort: s.effort.unwrap_or_default(),
            case3: s.case3,
            state_hash: s.state_hash,
        })
    }

    /// Fly the runs of `range` on `jobs` threads, calling `progress(done, total)` from
    /// this thread as they finish; the records come back in run order.
    pub fn fly_range(&self, range: std::ops::Range<u64>, jobs: usize, mut progress: impl FnMut(u64, u64)) -> Result<Vec<RunRecord>, SweepError> {
        let total = range.end - range.start;
        let next = AtomicU64::new(range.start);
        let stop = AtomicBool::new(false);
        let (tx, rx) = std::sync::mpsc::channel::<Result<RunRecord, SweepError>>();
        let mut out = Vec::with_capacity(total as usize);
        let mut first_err = None;
        std::thread::scope(|scope| {
            for _ in 0..jobs.max(1).min(total.max(1) as usize) {
                let tx = tx.clone();
                let (next, stop) = (&next, &stop);
                let end = range.end;
                scope.spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        if k >= end {
                            break;
                        }
                        if tx.send(self.fly(k)).is_err() {
                            break;
                        }
                    }
                });
            }
            drop(tx);
            loop {
                match rx.recv_timeout(Duration::from_millis(200)) {
                    Ok(Ok(r)) => out.push(r),
                    Ok(Err(e)) => {
                        stop.store(true, Ordering::Relaxed);
                        first_err.get_or_insert(e);
                    }
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
                }
                progress(out.len() as u64, total);
            }
        });
        if let Some(e) = first_err {
            return Err(e);
        }
        out.sort_by_key(|r| r.run);
        Ok(out)
    }
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// SplitMix64's finaliser: spreads nearby seeds and run numbers over all 64 bits.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What one run measured: a row of `results.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    pub run: u64,
    /// Its draws, one per `[[param]]`.
    pub values: Vec<f64>,
    pub steps: u64,
    pub finite: bool,
    pub errors: ErrorSummary,
    /// What its commands cost over the window.
    pub effort: EffortSummary,
    pub case3: Option<Case3Metrics>,
    pub state_hash: String,
}

impl RunRecord {
    /// The run's summary as `kestrel sim` would give it, for its verdicts.
    fn summary(&self, cfg: &Config) -> RunSummary {
        RunSummary::from_parts(cfg, "sim", self.steps, self.errors, self.case3, self.finite, self.state_hash.clone(), 0.0, [0.0; 3])
    }
}

const XYZ: [&str; 3] = ["x", "y", "z"];
/// The effort figures' columns, in [`EffortSummary`]'s order.
const EFFORT_COLUMNS: [&str; 3] = ["moment_integral_nm_s", "thrust_over_hover_mean", "saturated_share"];

fn effort_values(e: &EffortSummary) -> [f64; 3] {
    [e.moment_integral_nm_s, e.thrust_over_hover_mean, e.saturated_share]
}
const ANGLES: [&str; 3] = ["roll", "pitch", "yaw"];

/// The names of the error columns, in order.
fn error_columns(case3: bool) -> Vec<String> {
    let mut c = Vec::new();
    for (what, unit) in [("pos_err_max", "m"), ("pos_err_rms", "m")] {
        c.extend(XYZ.iter().map(|a| format!("{what}_{a}_{unit}")));
    }
    for (what, unit) in [("att_err_max", "deg"), ("att_err_rms", "deg")] {
        c.extend(ANGLES.iter().map(|a| format!("{what}_{a}_{unit}")));
    }
    c.extend(EFFORT_COLUMNS.map(String::from));
    if case3 {
        c.extend(["rise_time_s", "overshoot_pct", "hover_band_m", "recovery_s"].map(String::from));
    }
    c
}

fn param_column(p: &kestrel_common::config::Param) -> String {
    if p.spec.scale {
        format!("{} (scale)", p.spec.field)
    } else {
        p.spec.field.clone()
    }
}

/// `results.csv`: one row per run, every number exact (Rust's shortest round-trip
/// form), an absent Case 3 time empty.
pub fn write_csv(sweep: &Sweep, records: &[RunRecord]) -> String {
    let case3 = sweep.base.case3.is_some();
    let mut head = vec!["run".to_string()];
    head.extend(sweep.perturb.params.iter().map(param_column));
    head.extend(["finite", "steps"].map(String::from));
    head.extend(error_columns(case3));
    head.extend(["pass", "state_hash"].map(String::from));
    let mut s = head.join(",") + "\n";
    for r in records {
        let mut row = vec![r.run.to_string()];
        for (p, x) in sweep.perturb.params.iter().zip(&r.values) {
            row.push(if p.integer() { format!("{}", *x as u64) } else { format!("{x:?}") });
        }
        row.push(r.finite.to_string());
        row.push(r.steps.to_string());
        let e = &r.errors;
        for a in [e.pos_err_max_m, e.pos_err_rms_m, e.att_err_max_deg, e.att_err_rms_deg, effort_values(&r.effort)] {
            row.extend(a.iter().map(|x| format!("{x:?}")));
        }
        if case3 {
            let c = r.case3.unwrap_or_default();
            let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:?}"));
            row.extend([opt(c.rise_time_s), format!("{:?}", c.overshoot_pct), format!("{:?}", c.hover_band_m), opt(c.recovery_s)]);
        }
        row.push(r.summary(&sweep.base).violations(&sweep.base).is_empty().to_string());
        row.push(r.state_hash.clone());
        s += &(row.join(",") + "\n");
    }
    s
}

/// Read back a `results.csv` of this sweep; `file` names it in errors.
pub fn read_csv(sweep: &Sweep, text: &str, file: &Path) -> Result<Vec<RunRecord>, SweepError> {
    let want = write_csv(sweep, &[]);
    let mut lines = text.lines();
    let head = lines.next().unwrap_or_default();
    if head != want.trim_end() {
        return Err(SweepError::Input(format!("{}:1: its columns are not this sweep's (expected `{}`)", file.display(), want.trim_end())));
    }
    let n = sweep.perturb.params.len();
    let case3 = sweep.base.case3.is_some();
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let at = |col: &str| SweepError::Input(format!("{}:{}: column `{col}` unreadable", file.display(), i + 2));
        let c: Vec<&str> = line.split(',').collect();
        let expect = 1 + n + 2 + 12 + 3 + if case3 { 4 } else { 0 } + 2;
        if c.len() != expect {
            return Err(SweepError::Input(format!("{}:{}: {} columns, expected {expect}", file.display(), i + 2, c.len())));
        }
        let f = |j: usize, col: &str| c[j].parse::<f64>().map_err(|_| at(col));
        let run = c[0].parse().map_err(|_| at("run"))?;
        let values = (0..n).map(|j| f(1 + j, "a draw")).collect::<Result<Vec<_>, _>>()?;
        let finite = c[1 + n].parse().map_err(|_| at("finite"))?;
        let steps = c[2 + n].parse().map_err(|_| at("steps"))?;
        let mut e = [[0.0; 3]; 4];
        for (a, arr) in e.iter_mut().enumerate() {
            for (b, x) in arr.iter_mut().enumerate() {
                *x = f(3 + n + 3 * a + b, "an error")?;
            }
        }
        let effort = EffortSummary {
            moment_integral_nm_s: f(3 + n + 12, EFFORT_COLUMNS[0])?,
            thrust_over_hover_mean: f(3 + n + 13, EFFORT_COLUMNS[1])?,
            saturated_share: f(3 + n + 14, EFFORT_COLUMNS[2])?,
        };
        let mut j = 3 + n + 15;
        let case3 = if case3 {
            let opt = |k: usize| if c[k].is_empty() { Ok(None) } else { f(k, "a case 3 figure").map(Some) };
            let m = Case3Metrics { rise_time_s: opt(j)?, overshoot_pct: f(j + 1, "overshoot_pct")?, hover_band_m: f(j + 2, "hover_band_m")?, recovery_s: opt(j + 3)? };
            j += 4;
            Some(m)
        } else {
            None
        };
        let errors = ErrorSummary { pos_err_max_m: e[0], pos_err_rms_m: e[1], att_err_max_deg: e[2], att_err_rms_deg: e[3] };
        out.push(RunRecord { run, values, steps, finite, errors, effort, case3, state_hash: c[j + 1].to_string() });
    }
    Ok(out)
}

/// p50, p95 and the largest value of one figure over the runs (nearest rank; a
/// diverged run counts as +∞, written `null`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spread {
    pub name: String,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
}

/// One bound's pass rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundRate {
    pub name: String,
    pub bound: String,
    pub passed: u64,
    pub rate: f64,
}

/// A run among the worst.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstRun {
    pub run: u64,
    /// Its largest error as a share of its bound (1 = at the bound; +∞, `null`, diverged).
    pub score: f64,
    pub failed: Vec<String>,
    /// Its draws, by field (a factor where the param scales).
    pub params: Vec<(String, f64)>,
    pub pos_err_max_m: [f64; 3],
    pub att_err_max_deg: [f64; 3],
}

/// `summary.json`: a function of the scenario, the perturbation and the set of runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepSummary {
    pub scenario: String,
    pub controller: &'static str,
    pub config: String,
    /// SHA-256 of the scenario as the sweep perturbs it (every field written out).
    pub config_sha256: String,
    pub perturb: String,
    pub perturb_sha256: String,
    pub seed: u64,
    /// The runs of the sweep, and how many of them these figures cover.
    pub runs: u64,
    pub runs_flown: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    pub duration_s: f64,
    pub params: Vec<kestrel_common::config::ParamSpec>,
    pub diverged: u64,
    /// Runs that kept every bound (and stayed finite).
    pub passed: u64,
    pub pass_rate: f64,
    pub bounds: Vec<BoundRate>,
    pub errors: Vec<Spread>,
    pub worst: Vec<WorstRun>,
}

fn sha256_hex(s: &str) -> String {
    Sha256::digest(s.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
}

/// Nearest-rank percentile of sorted values.
pub(crate) fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted[rank.min(sorted.len()) - 1]
}

/// Each error bound (position, attitude) of the scenario: (verdict name, its index in
/// the run's errors, the bound).
fn error_bounds(cfg: &Config) -> Vec<(usize, f64)> {
    let mut v = Vec::new();
    if let Some(b) = &cfg.bounds {
        if let Some(p) = b.pos_err_max_m {
            v.extend((0..3).map(|i| (i, p[i])));
        }
        if let Some(a) = b.att_err_max_deg {
            v.extend((0..3).map(|i| (3 + i, a[i])));
        }
    }
    v
}

pub(crate) fn max_errors(r: &RunRecord) -> [f64; 6] {
    let (p, a) = (r.errors.pos_err_max_m, r.errors.att_err_max_deg);
    // A diverged run's figures stop where it did: it counts as the worst.
    if !r.finite {
        return [f64::INFINITY; 6];
    }
    [p[0], p[1], p[2], a[0], a[1], a[2]]
}

/// How bad a run is: its largest error as a share of its bound; without error bounds,
/// its largest position error in m.
fn score(cfg: &Config, r: &RunRecord) -> f64 {
    let e = max_errors(r);
    let b = error_bounds(cfg);
    if b.is_empty() {
        return e[0].max(e[1]).max(e[2]);
    }
    b.iter().map(|&(i, lim)| e[i] / lim).fold(0.0, f64::max)
}

/// Each figure's values over the runs, by name: the max errors per axis, the effort,
/// and the Case 3 figures when the scenario has them.
fn figure_columns(cfg: &Config, records: &[RunRecord]) -> Vec<(String, Vec<f64>)> {
    let mut columns: Vec<(String, Vec<f64>)> = error_columns(false)
        .into_iter()
        .filter(|c| c.contains("_max_"))
        .enumerate()
        .map(|(i, c)| (c, records.iter().map(|r| max_errors(r)[i]).collect()))
        .collect();
    for (i, name) in EFFORT_COLUMNS.iter().enumerate() {
        // A diverged run's effort stops where it did: it counts as the most.
        columns.push((name.to_string(), records.iter().map(|r| if r.finite { effort_values(&r.effort)[i] } else { f64::INFINITY }).collect()));
    }
    if cfg.case3.is_some() {
        let never = f64::INFINITY;
        let c3 = |f: &dyn Fn(&Case3Metrics) -> f64| records.iter().map(|r| if r.finite { r.case3.as_ref().map_or(never, f) } else { never }).collect();
        columns.push(("rise_time_s".into(), c3(&|c| c.rise_time_s.unwrap_or(never))));
        columns.push(("overshoot_pct".into(), c3(&|c| c.overshoot_pct)));
        columns.push(("hover_band_m".into(), c3(&|c| c.hover_band_m)));
        columns.push(("recovery_s".into(), c3(&|c| c.recovery_s.unwrap_or(never))));
    }
    columns
}

/// The summary of `records` (in run order) of `sweep`.
pub fn summarize(sweep: &Sweep, records: &[RunRecord]) -> SweepSummary {
    let cfg = &sweep.base;
    let verdicts: Vec<Vec<crate::summary::Verdict>> = records.iter().map(|r| r.summary(cfg).verdicts(cfg)).collect();
    // Every bound of the scenario, named as `kestrel sim` names it; a finite state first.
    let mut names: Vec<(String, String)> = vec![("state finite".into(), "finite".into())];
    // The verdicts' names hang on the bounds alone: any finite run names them all.
    let zero = ErrorSummary { pos_err_max_m: [0.0; 3], pos_err_rms_m: [0.0; 3], att_err_max_deg: [0.0; 3], att_err_rms_deg: [0.0; 3] };
    let case3 = cfg.case3.as_ref().map(|_| Case3Metrics::default());
    let template = RunRecord { run: 0, values: vec![], steps: 0, finite: true, errors: zero, effort: EffortSummary::default(), case3, state_hash: String::new() };
    names.extend(template.summary(cfg).verdicts(cfg).into_iter().map(|v| (v.name, v.bound)));
    let n = records.len() as u64;
    let rate = |k: u64| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    let bounds = names
        .iter()
        .map(|(name, bound)| {
            let passed = verdicts.iter().filter(|vs| vs.iter().all(|v| &v.name != name || v.ok)).count() as u64;
            BoundRate { name: name.clone(), bound: bound.clone(), passed, rate: rate(passed) }
        })
        .collect();
    let passed = verdicts.iter().filter(|vs| vs.iter().all(|v| v.ok)).count() as u64;
    let columns = figure_columns(cfg, records);
    let errors = columns
        .into_iter()
        .map(|(name, mut v)| {
            v.sort_by(f64::total_cmp);
            Spread { name, p50: percentile(&v, 50.0), p95: percentile(&v, 95.0), max: v.last().copied().unwrap_or(f64::NAN) }
        })
        .collect();
    let mut ranked: Vec<(f64, &RunRecord, &Vec<crate::summary::Verdict>)> =
        records.iter().zip(&verdicts).map(|(r, v)| (score(cfg, r), r, v)).collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.run.cmp(&b.1.run)));
    let worst = ranked
        .iter()
        .take(WORST)
        .map(|(s, r, vs)| WorstRun {
            run: r.run,
            score: *s,
            failed: vs.iter().filter(|v| !v.ok).map(|v| v.name.clone()).collect(),
            params: sweep.perturb.params.iter().zip(&r.values).map(|(p, x)| (param_column(p), *x)).collect(),
            pos_err_max_m: r.errors.pos_err_max_m,
            att_err_max_deg: r.errors.att_err_max_deg,
        })
        .collect();
    SweepSummary {
        scenario: cfg.scenario.clone(),
        controller: cfg.controller.as_str(),
        config: sweep.plan.config.clone(),
        config_sha256: sha256_hex(&sweep.plan.config_toml),
        perturb: sweep.plan.perturb.clone(),
        perturb_sha256: sha256_hex(&sweep.plan.perturb_toml),
        seed: sweep.perturb.file.seed,
        runs: sweep.runs,
        runs_flown: n,
        shard: sweep.plan.shard,
        duration_s: cfg.run.duration_s,
        params: sweep.perturb.params.iter().map(|p| p.spec.clone()).collect(),
        diverged: records.iter().filter(|r| !r.finite).count() as u64,
        passed,
        pass_rate: rate(passed),
        bounds,
        errors,
        worst,
    }
}

impl SweepSummary {
    /// The table a person reads.
    pub fn human(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let slice = self.shard.map_or(String::new(), |sh| format!(", shard {sh}"));
        let _ = writeln!(
            s,
            "kestrel sweep — {} ({}), {} runs of {} s{slice}: {} perturbed by {} (seed {})",
            self.scenario, self.controller, self.runs_flown, self.duration_s, self.config, self.perturb, self.seed
        );
        for p in &self.params {
            let how = match p.dist {
                Dist::Normal => format!("normal(μ {}, σ {}) in [{}, {}]", p.mean.unwrap_or_default(), p.sigma.unwrap_or_default(), p.low, p.high),
                d => format!("{d} [{}, {}]", p.low, p.high),
            };
            let _ = writeln!(s, "  {:<40} {}{how}", p.field, if p.scale { "× " } else { "" });
        }
        let _ = writeln!(s, "pass rate per bound");
        for b in &self.bounds {
            let _ = writeln!(s, "  {:<32} {:>10}  {:>6.1} %  ({}/{})", b.name, b.bound, 100.0 * b.rate, b.passed, self.runs_flown);
        }
        let _ = writeln!(s, "  {:<32} {:>10}  {:>6.1} %  ({}/{})", "every bound", "", 100.0 * self.pass_rate, self.passed, self.runs_flown);
        let _ = writeln!(s, "errors over the runs                p50          p95          max");
        let num = |x: f64| if x.is_finite() { format!("{x:>12.4}") } else { format!("{:>12}", "diverged") };
        for e in &self.errors {
            let _ = writeln!(s, "  {:<28}{}{}{}", e.name, num(e.p50), num(e.p95), num(e.max));
        }
        if !self.worst.is_empty() {
            let _ = writeln!(s, "worst runs (largest error / its bound; `--write-config K` writes run K's scenario)");
            for w in self.worst.iter().take(5) {
                let params: Vec<String> = w.params.iter().map(|(f, x)| format!("{f} {}", short(*x))).collect();
                let failed = if w.failed.is_empty() { "passed".to_string() } else { format!("failed: {}", w.failed.join(", ")) };
                let _ = writeln!(
                    s,
                    "  run {:>5}: {} ({failed}); pos max {} m, att max {}°\n             {}",
                    w.run,
                    if w.score.is_finite() { format!("{:.2}×", w.score) } else { "diverged".into() },
                    w.pos_err_max_m.map(short).join("/"),
                    w.att_err_max_deg.map(short).join("/"),
                    params.join(", ")
                );
            }
        }
        s
    }
}

fn short(x: f64) -> String {
    if x.is_finite() && x != 0.0 && !(1e-3..1e4).contains(&x.abs()) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

/// Write `results.csv`, `summary.json`, `sweep.json` and the figures into `dir`;
/// returns the summary and the figures written.
pub fn write_outputs(sweep: &Sweep, records: &[RunRecord], dir: &Path) -> Result<(SweepSummary, Vec<PathBuf>), SweepError> {
    let failed = |p: &Path, e: &dyn std::fmt::Display| SweepError::Failed(format!("cannot write {}: {e}", p.display()));
    std::fs::create_dir_all(dir).map_err(|e| failed(dir, &e))?;
    let summary = summarize(sweep, records);
    let write = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| failed(&p, &e))
    };
    write(RESULTS_CSV, write_csv(sweep, records))?;
    write(SUMMARY_JSON, serde_json::to_string_pretty(&summary).expect("a summary serializes") + "\n")?;
    write(SWEEP_JSON, serde_json::to_string_pretty(&sweep.plan).expect("a plan serializes") + "\n")?;
    let figures = crate::plot::sweep_figures(dir, &figure_data(sweep, records)).map_err(|e| SweepError::Failed(e.to_string()))?;
    Ok((summary, figures))
}

fn figure_data(sweep: &Sweep, records: &[RunRecord]) -> crate::plot::SweepFigures {
    let cfg = &sweep.base;
    let b = cfg.bounds.as_ref();
    crate::plot::SweepFigures {
        title: format!("{} ({}) under {}, {} runs", cfg.scenario, cfg.controller.as_str(), sweep.plan.perturb, records.len()),
        pos_bound_m: b.and_then(|b| b.pos_err_max_m),
        att_bound_deg: b.and_then(|b| b.att_err_max_deg),
        params: sweep.perturb.params.iter().map(|p| (p.spec.field.clone(), param_column(p))).collect(),
        runs: records
            .iter()
            .map(|r| crate::plot::SweepRun {
                finite: r.finite,
                pos_err_max_m: r.errors.pos_err_max_m,
                att_err_max_deg: r.errors.att_err_max_deg,
                passed: r.summary(cfg).violations(cfg).is_empty(),
                values: r.values.clone(),
            })
            .collect(),
    }
}

/// `kestrel sweep merge DIR…`: the shards' results as one sweep. Every directory must
/// hold the same sweep (scenario, perturbation, runs), and together every run once.
pub fn merge(dirs: &[PathBuf]) -> Result<(Sweep, Vec<RunRecord>), SweepError> {
    let mut sweep: Option<Sweep> = None;
    let mut records = Vec::new();
    for d in dirs {
        let pj = d.join(SWEEP_JSON);
        let text = std::fs::read_to_string(&pj).map_err(|e| SweepError::Input(format!("{}: {e} (is {} a sweep's --out directory?)", pj.display(), d.display())))?;
        let mut plan: Plan = serde_json::from_str(&text).map_err(|e| SweepError::Input(format!("{}: {e}", pj.display())))?;
        let shard = plan.shard.take();
        match &sweep {
            None => sweep = Some(Sweep::from_plan(plan, None)?),
            Some(s) => {
                let mut theirs = s.plan.clone();
                theirs.shard = None;
                if theirs != plan {
                    return Err(SweepError::Input(format!(
                        "{}: another sweep than {}'s (its scenario, perturbation or runs differ)",
                        d.display(),
                        dirs[0].display()
                    )));
                }
            }
        }
        let s = sweep.as_ref().expect("set above");
        let csv = d.join(RESULTS_CSV);
        let text = std::fs::read_to_string(&csv).map_err(|e| SweepError::Input(format!("{}: {e}", csv.display())))?;
        let rows = read_csv(s, &text, &csv)?;
        if let Some(sh) = shard {
            let r = sh.range(s.runs);
            if let Some(x) = rows.iter().find(|x| !r.contains(&x.run)) {
                return Err(SweepError::Input(format!("{}: run {} is not in shard {sh} (runs {}..{})", csv.display(), x.run, r.start, r.end)));
            }
        }
        records.extend(rows);
    }
    let Some(sweep) = sweep else { return Err(SweepError::Input("kestrel sweep merge: no directory given".into())) };
    records.sort_by_key(|r| r.run);
    if let Some(w) = records.windows(2).find(|w| w[0].run == w[1].run) {
        return Err(SweepError::Input(format!("run {} is in two of the directories", w[0].run)));
    }
    let missing: Vec<u64> = (0..sweep.runs).filter(|k| records.binary_search_by_key(k, |r| r.run).is_err()).collect();
    if !missing.is_empty() {
        let list: Vec<String> = missing.iter().take(10).map(u64::to_string).collect();
        return Err(SweepError::Input(format!(
            "{} of the {} runs are in no directory (runs {}{}): is a shard missing?",
            missing.len(),
            sweep.runs,
            list.join(", "),
            if missing.len() > 10 { ", …" } else { "" }
        )));
    }
    Ok((sweep, records))
}

/// The progress line on stderr: `\r`-updated on a terminal, a line every 10 % (or
/// minute) in a log, with the rate and the time left.
pub struct Progress {
    t0: Instant,
    last: Option<Instant>,
    last_decile: u64,
    tty: bool,
    /// The last line (all runs done) is out.
    finished: bool,
}

impl Default for Progress {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress {
    pub fn new() -> Self {
        use std::io::IsTerminal;
        Progress { t0: Instant::now(), last: None, last_decile: 0, tty: std::io::stderr().is_terminal(), finished: false }
    }

    pub fn update(&mut self, done: u64, total: u64) {
        if self.finished {
            return;
        }
        let now = Instant::now();
        let every = Duration::from_millis(if self.tty { 200 } else { 60_000 });
        let due = self.last.is_none_or(|l| now - l >= every);
        let decile = (done * 10).checked_div(total).unwrap_or(10);
        self.finished = done == total;
        if !(due || decile > self.last_decile || self.finished) {
            return;
        }
        self.last = Some(now);
        self.last_decile = decile;
        let el = self.t0.elapsed().as_secs_f64();
        let eta = if done > 0 { el / done as f64 * (total - done) as f64 } else { f64::NAN };
        let eta = if eta.is_finite() { format!("ETA {:.0} s", eta) } else { "ETA …".into() };
        let line = format!("sweep: {done}/{total} runs ({:.0} %), {el:.1} s, {:.1} runs/s, {eta}", 100.0 * done as f64 / total.max(1) as f64, done as f64 / el.max(1e-9));
        if self.tty {
            eprint!("\r{line}\x1b[K");
            if self.finished {
                eprintln!();
            }
        } else {
            eprintln!("{line}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_the_runs_into_disjoint_slices() {
        for (runs, n) in [(10, 3), (1000, 7), (2, 5), (1, 1)] {
            let mut seen = Vec::new();
            for i in 0..n {
                seen.extend(Shard { index: i, count: n }.range(runs));
            }
            assert_eq!(seen, (0..runs).collect::<Vec<_>>(), "{runs} runs in {n} shards");
        }
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        for bad in ["4/4", "1/0", "x/2", "3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 50.0);
        assert_eq!(percentile(&v, 95.0), 95.0);
        assert_eq!(percentile(&[3.0], 95.0), 3.0);
        assert_eq!(percentile(&[1.0, 2.0, f64::INFINITY], 95.0), f64::INFINITY);
    }
}

impl From<SweepError> for crate::CliError {
    fn from(e: SweepError) -> Self {
        match e {
            SweepError::Input(m) => crate::CliError::Input(m),
            SweepError::Failed(m) => crate::CliError::Failed(m),
        }
    }
}

/// A word for a POSIX shell, single-quoted (a `'` inside as `'\''`).
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What `kestrel sweep --slurm N` submits: a job array of N shards (one `--shard i/N`
/// each, `cpus` cores a task, its output beside the scripts) and the merge of their
/// directories, run after the whole array has succeeded. Every path absolute, so the
/// jobs run from wherever Slurm starts them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlurmScripts {
    pub array: String,
    pub merge: String,
}

/// The two batch scripts of a sweep of `runs` in `shards` (≥ 1) shards into `out`
/// (`out/shard-i`, merged into `out/all`). `#SBATCH` lines are not shell: `out` must
/// hold no whitespace and no `%` (the caller checks, [`slurm_path_problem`]).
pub fn slurm_scripts(kestrel: &Path, config: &Path, perturb: &Path, runs: u64, shards: u64, cpus: usize, out: &Path) -> SlurmScripts {
    let q = |p: &Path| sh_quote(&p.display().to_string());
    let logs = out.join("slurm");
    let array = format!(
        "#!/bin/bash\n\
         # Written by `kestrel sweep --slurm {shards}`: shard $SLURM_ARRAY_TASK_ID of {shards}.\n\
         #SBATCH --job-name=kestrel-sweep\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --output={logs}/shard-%a.out\n\
         set -euo pipefail\n\
         exec {kestrel} sweep {config} --runs {runs} --perturb {perturb} \\\n    \
         --jobs \"$SLURM_CPUS_PER_TASK\" \\\n    \
         --shard \"$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT\" --out {out}/shard-\"$SLURM_ARRAY_TASK_ID\"\n",
        last = shards.max(1) - 1,
        logs = logs.display(),
        kestrel = q(kestrel),
        config = q(config),
        perturb = q(perturb),
        out = q(out),
    );
    let dirs: Vec<String> = (0..shards).map(|i| q(&out.join(format!("shard-{i}")))).collect();
    let merge = format!(
        "#!/bin/bash\n\
         # Written by `kestrel sweep --slurm {shards}`: the shards as one sweep, once the array succeeded.\n\
         #SBATCH --job-name=kestrel-sweep-merge\n\
         #SBATCH --output={logs}/merge.out\n\
         #SBATCH --kill-on-invalid-dep=yes\n\
         set -euo pipefail\n\
         exec {kestrel} sweep merge {dirs} --out {all}\n",
        logs = logs.display(),
        kestrel = q(kestrel),
        dirs = dirs.join(" "),
        all = q(&out.join("all")),
    );
    SlurmScripts { array, merge }
}

/// Why `path` cannot stand in an `#SBATCH --output=` line (which sbatch reads without a
/// shell: whitespace ends it, `%` starts a filename pattern), or None.
pub fn slurm_path_problem(path: &Path) -> Option<String> {
    let s = path.display().to_string();
    let bad: Vec<char> = s.chars().filter(|c| c.is_whitespace() || *c == '%').collect();
    (!bad.is_empty()).then(|| format!("{s} holds {bad:?}, which an #SBATCH --output line cannot take; choose another --out"))
}

#[cfg(test)]
mod slurm_tests {
    use super::*;

    #[test]
    fn the_array_has_one_task_a_shard_and_the_merge_takes_each_shard_once() {
        let s = slurm_scripts(Path::new("/opt/k/kestrel"), Path::new("/r/case1.toml"), Path::new("/r/it's.toml"), 100, 4, 2, Path::new("/res"));
        assert!(s.array.contains("#SBATCH --array=0-3\n#SBATCH --cpus-per-task=2\n"), "{}", s.array);
        assert!(s.array.contains("exec '/opt/k/kestrel' sweep '/r/case1.toml' --runs 100 --perturb '/r/it'\\''s.toml'"), "{}", s.array);
        assert!(s.array.contains("--shard \"$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT\" --out '/res'/shard-\"$SLURM_ARRAY_TASK_ID\""), "{}", s.array);
        assert!(s.merge.ends_with("sweep merge '/res/shard-0' '/res/shard-1' '/res/shard-2' '/res/shard-3' --out '/res/all'\n"), "{}", s.merge);
        assert!(s.merge.contains("#SBATCH --kill-on-invalid-dep=yes\n"), "a failed shard cancels the merge: {}", s.merge);
        assert!(slurm_path_problem(Path::new("/res/a b")).is_some() && slurm_path_problem(Path::new("/res/100%")).is_some());
        assert_eq!(slurm_path_problem(Path::new("/res/all")), None);
    }
}
