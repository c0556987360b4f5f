//! `kestrel compare`: several laws flown over the same runs of one sweep, side by side
//! (docs/design.md §1.11). Each contender is a law and, optionally, a gains file; its
//! runs are the sweep's, drawn from (the perturbation's seed, the run) alone, so every
//! law meets the very same plants, winds and noise.

use crate::plot::LawRuns;
use crate::sweep::{self, RunRecord, Sweep, SweepError, SweepSummary};
use kestrel_common::config::{Config, ControllerKind, GAIN_TABLES};
use std::path::Path;

/// A law to fly: its label in the table, and the scenario it flies.
#[derive(Debug, Clone)]
pub struct Contender {
    pub label: String,
    pub cfg: Config,
}

/// `LAW` or `LAW=GAINS.toml`: the base scenario flown by LAW, with the gains file's
/// tables laid over the scenario's (each key it sets replaces the scenario's).
pub fn contender(base: &Config, spec: &str) -> Result<Contender, String> {
    let (law, gains) = match spec.split_once('=') {
        Some((l, g)) => (l, Some(g)),
        None => (spec, None),
    };
    let kind = ControllerKind::from_name(law).ok_or_else(|| format!("argument `--law {spec}`: `{law}` is no law: rise_ii, pd, px4_cascade or geometric"))?;
    let mut cfg = base.clone();
    cfg.controller = kind;
    let mut label = kind.as_str().to_string();
    if let Some(g) = gains {
        let text = std::fs::read_to_string(g).map_err(|e| format!("argument `--law {spec}`: cannot read {g}: {e}"))?;
        let table: toml::Table = toml::from_str(&text).map_err(|e| format!("{g}: {}", e.message().trim()))?;
        // The gains laid over the scenario's own tables, key by key.
        let mut doc = toml::Table::try_from(&cfg).map_err(|e| e.to_string())?;
        for (name, t) in &table {
            let Some(t) = t.as_table().filter(|_| GAIN_TABLES.contains(&name.as_str())) else {
                return Err(format!("{g}: `{name}`: a gains file holds gain tables only: {}", GAIN_TABLES.join(", ")));
            };
            let dst = doc.entry(name.as_str()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let Some(dst) = dst.as_table_mut() {
                dst.extend(t.iter().map(|(k, v)| (k.clone(), v.clone())));
            }
        }
        // Back through the scenario's own checks, so a bad gain is refused here (the
        // text checked is the merged one: the field names the culprit, not a line).
        let merged = toml::to_string(&doc).map_err(|e| e.to_string())?;
        cfg = Config::parse(&merged, Path::new(g))
            .map_err(|e| format!("{g}: field `{}`: {}", e.field.as_deref().unwrap_or("?"), e.message))?;
        let file = Path::new(g).file_stem().map_or(g.to_string(), |s| s.to_string_lossy().into_owned());
        label = format!("{label} ({file})");
    }
    Ok(Contender { label, cfg })
}

/// The contenders flown when none is named: the paper's law with its own gains, and
/// every law with its gains from `config/gains/<law>_case1.toml` where that file is.
pub fn default_specs(gains_dir: &Path) -> Vec<String> {
    let mut v = vec!["rise_ii".to_string()];
    for law in ["rise_ii", "px4_cascade", "geometric", "pd"] {
        let f = gains_dir.join(format!("{law}_case1.toml"));
        if f.is_file() {
            v.push(format!("{law}={}", f.display()));
        } else if law != "rise_ii" {
            v.push(law.to_string());
        }
    }
    v
}

/// One contender's sweep.
#[derive(Debug, Clone)]
pub struct LawResult {
    pub label: String,
    pub summary: SweepSummary,
    pub records: Vec<RunRecord>,
    /// One tick of its two laws (position and attitude steps), ns, measured beside the
    /// other contenders' ([`step_ns`]).
    pub step_ns: f64,
}

/// Fly `runs` runs of the sweep (`config_path` with `perturb_path`) for each contender.
pub fn fly(contenders: &[Contender], config_path: &Path, perturb_path: &Path, runs: u64, jobs: usize, mut progress: impl FnMut(&str, u64, u64)) -> Result<Vec<LawResult>, SweepError> {
    let mut out = Vec::new();
    for c in contenders {
        let sw = Sweep::new(c.cfg.clone(), config_path, perturb_path, runs)?;
        let records = sw.fly_range(0..runs, jobs, |done, total| progress(&c.label, done, total))?;
        let summary = sweep::summarize(&sw, &records);
        out.push(LawResult { label: c.label.clone(), summary, records, step_ns: f64::NAN });
    }
    for (r, ns) in out.iter_mut().zip(step_ns(contenders)) {
        r.step_ns = ns;
    }
    Ok(out)
}

/// The laws' two loops on one thread, stepped along a hover.
struct Stepper {
    pos: kestrel_position::PositionLoop,
    att: kestrel_attitude::AttitudeLoop,
    dt_ns: u64,
    k: u64,
}

impl Stepper {
    fn batch(&mut self, ticks: u64) -> f64 {
        use kestrel_common::samples::{status, Header, ImuSample, NavPosition};
        let t0 = std::time::Instant::now();
        for _ in 0..ticks {
            let h = Header::at_tick(self.k, self.dt_ns);
            let wobble = 1e-3 * (self.k as f64 * 0.01).sin();
            let nav = NavPosition { header: h, status: status::VALID, pos_m: [wobble, -wobble, 1.0], ..Default::default() };
            let sp = self.pos.step(&nav);
            let imu = ImuSample { header: h, status: status::VALID, eta_rad: [wobble, wobble, 0.0], ..Default::default() };
            std::hint::black_box(self.att.step(&imu, &sp));
            self.k += 1;
        }
        t0.elapsed().as_nanos() as f64 / ticks as f64
    }
}

/// The time of one tick of each contender's two laws alone (the position and the
/// attitude loop's `step`), ns: 15 rounds of one 20 000-tick batch of each law in
/// turn, side by side on one thread, and each law's median batch.
pub fn step_ns(contenders: &[Contender]) -> Vec<f64> {
    let mut steppers: Vec<Stepper> = contenders
        .iter()
        .map(|c| Stepper { pos: kestrel_position::PositionLoop::from_config(&c.cfg), att: kestrel_attitude::AttitudeLoop::from_config(&c.cfg), dt_ns: c.cfg.dt_ns(), k: 0 })
        .collect();
    let mut times = vec![Vec::new(); steppers.len()];
    for _ in 0..15 {
        for (s, t) in steppers.iter_mut().zip(times.iter_mut()) {
            t.push(s.batch(20_000));
        }
    }
    times
        .into_iter()
        .map(|mut t| {
            t.sort_by(f64::total_cmp);
            t[t.len() / 2]
        })
        .collect()
}

/// Per run, the largest error over the axes: position (m) and attitude (°), +∞ for a
/// diverged run.
pub fn worst_axis(r: &RunRecord) -> (f64, f64) {
    let e = sweep::max_errors(r);
    (e[0].max(e[1]).max(e[2]), e[3].max(e[4]).max(e[5]))
}

/// p50, p95 and the largest, as the sweep's summary takes them (nearest rank).
fn percentiles(mut v: Vec<f64>) -> [f64; 3] {
    v.sort_by(f64::total_cmp);
    [sweep::percentile(&v, 50.0), sweep::percentile(&v, 95.0), sweep::percentile(&v, 100.0)]
}

/// The markdown table of a comparison: per law, the pass rate of every bound, p50 /
/// p95 / max of the worst-axis errors, the effort, and the step time against the
/// first law's.
pub fn table(results: &[LawResult]) -> String {
    let Some(first) = results.first() else { return String::new() };
    let bound_names: Vec<&str> = first.summary.bounds.iter().map(|b| b.name.as_str()).collect();
    let mut s = String::from("| law | all bounds |");
    for b in &bound_names {
        s += &format!(" {b} |");
    }
    s += " position max p50 / p95 / max, m | attitude max p50 / p95 / max, ° | ∫‖M‖dt p50, N·m·s | thrust / hover p50 | clipped ticks p50 / max | one step, ns (× first) |\n|---|---|";
    s += &"---|".repeat(bound_names.len() + 6);
    s.push('\n');
    let fmt3 = |p: [f64; 3], d: usize| p.map(|x| if x.is_finite() { format!("{x:.d$}") } else { "∞".into() }).join(" / ");
    for r in results {
        let (pos, att): (Vec<f64>, Vec<f64>) = r.records.iter().map(worst_axis).unzip();
        let eff = |f: fn(&RunRecord) -> f64| percentiles(r.records.iter().map(|x| if x.finite { f(x) } else { f64::INFINITY }).collect());
        let (moment, thrust, clip) = (eff(|x| x.effort.moment_integral_nm_s), eff(|x| x.effort.thrust_over_hover_mean), eff(|x| x.effort.saturated_share));
        s += &format!("| {} | {:.1} % |", r.label, 100.0 * r.summary.pass_rate);
        for b in &bound_names {
            let rate = r.summary.bounds.iter().find(|x| x.name == *b).map_or(f64::NAN, |x| x.rate);
            s += &format!(" {:.1} % |", 100.0 * rate);
        }
        s += &format!(
            " {} | {} | {:.2} | {:.3} | {:.2} % / {:.2} % | {:.0} ({:.2}) |\n",
            fmt3(percentiles(pos), 4),
            fmt3(percentiles(att), 2),
            moment[0],
            thrust[0],
            100.0 * clip[0],
            100.0 * clip[2],
            r.step_ns,
            r.step_ns / first.step_ns
        );
    }
    s
}

/// The comparison's figure data.
pub fn law_runs(results: &[LawResult]) -> Vec<LawRuns> {
    results
        .iter()
        .map(|r| {
            let (pos, att) = r.records.iter().map(worst_axis).unzip();
            LawRuns { label: r.label.clone(), pos_err_max_m: pos, att_err_max_deg: att }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Config {
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/case1.toml")).unwrap()
    }

    #[test]
    fn a_contender_is_a_law_and_its_gains_file_laid_over_the_scenario() {
        let c = contender(&base(), "px4_cascade").unwrap();
        assert_eq!((c.label.as_str(), c.cfg.controller), ("px4_cascade", ControllerKind::Px4Cascade));
        let dir = kestrel_runtime::rt::private_dir("kestrel-compare").unwrap();
        let g = dir.join("fast.toml");
        std::fs::write(&g, "[px4]\nrate_p = [0.3, 0.3, 0.4]\n").unwrap();
        let c = contender(&base(), &format!("px4_cascade={}", g.display())).unwrap();
        assert_eq!(c.label, "px4_cascade (fast)");
        assert_eq!(c.cfg.px4.rate_p, [0.3, 0.3, 0.4]);
        assert_eq!(c.cfg.px4.att_p, base().px4.att_p, "the keys it leaves alone stay");
        std::fs::write(&g, "[px4]\nrate_p = [0.3, -0.3, 0.4]\n").unwrap();
        let e = contender(&base(), &format!("px4_cascade={}", g.display())).unwrap_err();
        assert!(e.contains("px4.rate_p[1]"), "{e}");
        std::fs::write(&g, "[plant]\nmass_kg = 3.0\n").unwrap();
        assert!(contender(&base(), &format!("px4_cascade={}", g.display())).unwrap_err().contains("gain tables only"));
        assert!(contender(&base(), "lqr").unwrap_err().contains("no law"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
