//! The perturbation file of `kestrel sweep`: which numeric fields of a scenario's
//! plant and IMU a Monte Carlo study draws, from which distribution, within which
//! bounds (docs/config.md, "The perturbation file").
//!
//! Fields are named by their dotted config path (`plant.mass_kg`,
//! `plant.inertia_kg_m2[2]`; a whole array, `plant.inertia_kg_m2`, or every table of
//! an array of tables, `plant.disturbance[].amplitude_nm`, takes one draw for all its
//! numbers). With `scale = true` the draw is a factor on the scenario's own value.
//! The file is checked like a scenario: unknown keys are refused, and a bound that
//! puts a field outside the range the scenario's own validation allows is an error
//! naming the file, the line and the field (`param[1].high`), exit 2.
//!
//! A run's config is the scenario serialized, its drawn fields set, and parsed back
//! ([`Perturbation::apply`]): the text `kestrel sweep --write-config` writes is the
//! very text the sweep flew.

use super::locate::Locator;
use super::validate::Validator;
use super::{deserialize_error, Config, ConfigError};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// The distribution of one perturbed number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dist {
    /// Uniform on [low, high] (an integer field: every whole number in it equally).
    Uniform,
    /// N(mean, sigma) truncated to [low, high].
    Normal,
    /// ln x uniform on [ln low, ln high]; low > 0.
    LogUniform,
}

impl Dist {
    /// The TOML spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Dist::Uniform => "uniform",
            Dist::Normal => "normal",
            Dist::LogUniform => "log_uniform",
        }
    }
}

impl fmt::Display for Dist {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One `[[param]]` table: a field and how to draw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSpec {
    /// Dotted config path of the field(s), under `plant.` or `imu.` (required).
    pub field: String,
    /// `uniform`, `normal` or `log_uniform` (required).
    pub dist: Dist,
    /// Lower bound of the draw (a factor with `scale`) (required).
    pub low: f64,
    /// Upper bound of the draw (required).
    pub high: f64,
    /// `normal` only: its mean (required there).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean: Option<f64>,
    /// `normal` only: its standard deviation (required there).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// The draw multiplies the scenario's value instead of replacing it (default false).
    #[serde(default)]
    pub scale: bool,
}

/// The file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbFile {
    /// The sweep seed: run k draws from a generator seeded by (seed, k) (default 1).
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// The perturbed fields, drawn in this order (at least one).
    #[serde(default)]
    pub param: Vec<ParamSpec>,
}

fn d_seed() -> u64 {
    1
}

/// One step of a field path.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Seg {
    Key(String),
    Index(usize),
    /// `[]`: every element.
    All,
}

/// One number a param sets: its concrete path, the scenario's value, its type.
#[derive(Debug, Clone, PartialEq)]
pub struct Leaf {
    path: Vec<Seg>,
    /// The scenario's own value (what `scale` multiplies).
    pub base: f64,
    /// An integer field (`imu.seed`, `plant.substeps`): drawn as a whole number.
    pub integer: bool,
}

impl Leaf {
    /// The dotted path, e.g. `plant.disturbance[3].amplitude_nm`.
    pub fn path(&self) -> String {
        show(&self.path)
    }
}

/// A checked `[[param]]`: its spec and every number it sets.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub spec: ParamSpec,
    pub leaves: Vec<Leaf>,
}

impl Param {
    /// Whether the draw is a whole number (an integer field).
    pub fn integer(&self) -> bool {
        self.leaves[0].integer
    }
}

/// A perturbation file checked against the scenario it perturbs.
#[derive(Debug, Clone)]
pub struct Perturbation {
    pub file: PerturbFile,
    pub params: Vec<Param>,
    /// The scenario as a TOML table, every field written out.
    base: toml::Table,
}

/// The tables whose numbers may be drawn: the truth the controllers must be robust to.
const ROOTS: [&str; 2] = ["plant", "imu"];

impl Perturbation {
    /// Read and check a perturbation file against `base`.
    pub fn load(path: &Path, base: &Config) -> Result<Perturbation, ConfigError> {
        let src = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            line: None,
            field: None,
            message: format!("cannot read the perturbation file: {e}"),
        })?;
        Self::parse(&src, path, base)
    }

    /// Parse and check perturbation TOML; `file` only names it in errors.
    pub fn parse(src: &str, file: &Path, base: &Config) -> Result<Perturbation, ConfigError> {
        let locator = Locator::new(src);
        let pf: PerturbFile = toml::from_str(src).map_err(|e| deserialize_error(&e, src, file, &locator))?;
        let base_table = toml::Table::try_from(base).map_err(|e| ConfigError {
            file: file.to_path_buf(),
            line: None,
            field: None,
            message: format!("the scenario does not serialize: {e}"),
        })?;
        let mut v = Validator::new(file, &locator, src);
        let mut params = Vec::new();
        if pf.param.is_empty() {
            v.fail("param", "no [[param]] table: a sweep perturbs at least one field");
        }
        for (i, spec) in pf.param.iter().enumerate() {
            if let Some(p) = check_param(&mut v, i, spec, &base_table, &params) {
                params.push(p);
            }
        }
        v.finish()?;
        let p = Perturbation { file: pf, params, base: base_table };
        // Each bound, alone, through the scenario's own validation: the ranges live in
        // one place (common/src/config/*), and every range there is an interval, so
        // both ends inside it puts every draw inside it.
        let mut v = Validator::new(file, &locator, src);
        for (i, param) in p.params.iter().enumerate() {
            for (end, x) in [("low", param.spec.low), ("high", param.spec.high)] {
                let mut values: Vec<Option<f64>> = vec![None; p.params.len()];
                values[i] = Some(x);
                if let Err(e) = p.apply_some(&values) {
                    let at = e.field.as_deref().unwrap_or(&param.spec.field);
                    v.fail(&format!("param[{i}].{end}"), &format!("{x} puts `{at}` outside its range: {}", e.message));
                }
            }
        }
        v.finish()?;
        Ok(p)
    }

    /// The scenario with draw `values[i]` applied by param i (the value, or the
    /// factor with `scale`), as TOML text and the config it parses to.
    pub fn apply(&self, values: &[f64]) -> Result<(String, Config), ConfigError> {
        let some: Vec<Option<f64>> = values.iter().map(|&x| Some(x)).collect();
        self.apply_some(&some)
    }

    fn apply_some(&self, values: &[Option<f64>]) -> Result<(String, Config), ConfigError> {
        let mut t = self.base.clone();
        for (param, x) in self.params.iter().zip(values) {
            let Some(x) = *x else { continue };
            for leaf in &param.leaves {
                let slot = lookup_mut(&mut t, &leaf.path).expect("a checked leaf exists");
                *slot = if leaf.integer {
                    toml::Value::Integer(x as i64)
                } else {
                    toml::Value::Float(if param.spec.scale { leaf.base * x } else { x })
                };
            }
        }
        let text = toml::to_string(&t).map_err(|e| ConfigError {
            file: "sweep".into(),
            line: None,
            field: None,
            message: format!("the perturbed scenario does not serialize: {e}"),
        })?;
        let cfg = Config::parse(&text, Path::new("perturbed scenario"))?;
        Ok((text, cfg))
    }
}

/// The checks of one `[[param]]` that need no other run: its path, its distribution's
/// parameters, and no overlap with an earlier param.
fn check_param(v: &mut Validator, i: usize, s: &ParamSpec, base: &toml::Table, earlier: &[Param]) -> Option<Param> {
    let at = |k: &str| format!("param[{i}].{k}");
    let path = match parse_path(&s.field) {
        Ok(p) => p,
        Err(m) => {
            v.fail(&at("field"), &m.to_string());
            return None;
        }
    };
    match &path[0] {
        Seg::Key(k) if ROOTS.contains(&k.as_str()) => {}
        _ => {
            v.fail(&at("field"), &format!("`{}`: only the plant's truth and the IMU are perturbed (a field under plant. or imu.)", s.field));
            return None;
        }
    }
    let mut leaves = Vec::new();
    if let Err(m) = expand(&toml::Value::Table(base.clone()), &path, 0, &mut Vec::new(), &mut leaves) {
        v.fail(&at("field"), &format!("`{}`: {m}", s.field));
        return None;
    }
    if leaves.is_empty() {
        v.fail(&at("field"), &format!("`{}` names no number in this scenario (an empty array of tables)", s.field));
        return None;
    }
    let integer = leaves[0].integer;
    for (end, x) in [("low", s.low), ("high", s.high)] {
        v.check(&at(end), x.is_finite(), &format!("must be finite (got {x})"));
    }
    v.check(&at("low"), s.low <= s.high, &format!("low ({}) is above high ({})", s.low, s.high));
    if integer {
        v.check(&at("dist"), s.dist == Dist::Uniform, &format!("`{}` is an integer field: only dist = \"uniform\" (every whole number in [low, high])", s.field));
        v.check(&at("scale"), !s.scale, &format!("`{}` is an integer field: it cannot be scaled", s.field));
        for (end, x) in [("low", s.low), ("high", s.high)] {
            v.check(&at(end), x.fract() == 0.0 && (0.0..=9.007_199_254_740_992e15).contains(&x), &format!("an integer field's bound must be a whole number in [0, 2^53] (got {x})"));
        }
    }
    match s.dist {
        Dist::Normal => match (s.mean, s.sigma) {
            (Some(m), Some(sd)) => {
                v.check(&at("sigma"), sd > 0.0 && sd.is_finite(), &format!("must be > 0 (got {sd})"));
                v.check(&at("mean"), (s.low..=s.high).contains(&m), &format!("must lie in [low, high] = [{}, {}] (got {m})", s.low, s.high));
                // Truncation by rejection: with the mean inside and the interval at least
                // σ wide, a draw is accepted with probability ≥ 19 %.
                v.check(&at("sigma"), s.high - s.low >= sd, &format!("[low, high] must be at least sigma wide (got {} < {sd}); for a narrower range use dist = \"uniform\"", s.high - s.low));
            }
            (None, _) => v.fail(&at("mean"), "dist = \"normal\" needs mean and sigma"),
            (_, None) => v.fail(&at("sigma"), "dist = \"normal\" needs mean and sigma"),
        },
        d => {
            v.check(&at("mean"), s.mean.is_none(), &format!("mean applies to dist = \"normal\" only (this is \"{d}\")"));
            v.check(&at("sigma"), s.sigma.is_none(), &format!("sigma applies to dist = \"normal\" only (this is \"{d}\")"));
            if d == Dist::LogUniform {
                v.check(&at("low"), s.low > 0.0, &format!("log_uniform needs low > 0 (got {})", s.low));
            }
        }
    }
    for (j, e) in earlier.iter().enumerate() {
        if let Some(l) = leaves.iter().find(|l| e.leaves.iter().any(|m| m.path == l.path)) {
            v.fail(&at("field"), &format!("`{}` is already perturbed by param[{j}] (`{}`)", l.path(), e.spec.field));
        }
    }
    Some(Param { spec: s.clone(), leaves })
}

/// Why a `[[param]] field` names nothing to perturb (the validator reports it at
/// the param's `field`).
#[derive(Debug, Clone, PartialEq, Eq)]
enum PathError {
    NoPath(String),
    NotANumber(String),
    NoField(String),
    NoElement { array: String, len: usize, index: usize },
    NotInside { at: String, wanted: Seg },
}

impl core::fmt::Display for PathError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PathError::NoPath(s) => write!(f, "`{s}` is no field path (e.g. plant.mass_kg, plant.inertia_kg_m2[2], plant.disturbance[].amplitude_nm)"),
            PathError::NotANumber(at) => write!(f, "`{at}` is not a number (or an array of numbers)"),
            PathError::NoField(at) => write!(
                f,
                "no field `{at}` in this scenario (docs/config.md lists the fields; an optional one, e.g. plant.rig_limit_deg, must be set in the scenario to be perturbed)"
            ),
            PathError::NoElement { array, len, index } => write!(f, "`{array}` has {len} elements: no [{index}]"),
            PathError::NotInside { at, wanted: Seg::Key(k) } => write!(f, "`{at}` has no field `{k}`"),
            PathError::NotInside { at, .. } => write!(f, "`{at}` has no elements (it is not an array)"),
        }
    }
}

/// `plant.inertia_kg_m2[2]`, `plant.disturbance[].amplitude_nm` → steps.
fn parse_path(s: &str) -> Result<Vec<Seg>, PathError> {
    let bad = || PathError::NoPath(s.to_string());
    let mut out = Vec::new();
    for part in s.split('.') {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if name.is_empty() || !name.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_') {
            return Err(bad());
        }
        out.push(Seg::Key(name.to_string()));
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(bad)?;
            if !rest.starts_with('[') {
                return Err(bad());
            }
            let inner = &rest[1..close];
            out.push(if inner.is_empty() { Seg::All } else { Seg::Index(inner.parse().map_err(|_| bad())?) });
            rest = &rest[close + 1..];
        }
    }
    Ok(out)
}

fn show(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) if s.is_empty() => s.push_str(k),
            Seg::Key(k) => {
                s.push('.');
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
            Seg::All => s.push_str("[]"),
        }
    }
    s
}

/// Every number `path[at..]` names below `v` (whose own path is `here`).
fn expand(v: &toml::Value, path: &[Seg], at: usize, here: &mut Vec<Seg>, out: &mut Vec<Leaf>) -> Result<(), PathError> {
    let number = |v: &toml::Value| match v {
        toml::Value::Float(x) => Some((*x, false)),
        toml::Value::Integer(n) => Some((*n as f64, true)),
        _ => None,
    };
    if at == path.len() {
        if let Some((base, integer)) = number(v) {
            out.push(Leaf { path: here.clone(), base, integer });
            return Ok(());
        }
        // A whole array of numbers: one draw for every element.
        if let toml::Value::Array(a) = v {
            if !a.is_empty() && a.iter().all(|x| number(x).is_some()) {
                for (i, x) in a.iter().enumerate() {
                    let (base, integer) = number(x).expect("checked a number");
                    let mut p = here.clone();
                    p.push(Seg::Index(i));
                    out.push(Leaf { path: p, base, integer });
                }
                return Ok(());
            }
        }
        return Err(PathError::NotANumber(show(here)));
    }
    match (&path[at], v) {
        (Seg::Key(k), toml::Value::Table(t)) => match t.get(k) {
            Some(x) => {
                here.push(Seg::Key(k.clone()));
                let r = expand(x, path, at + 1, here, out);
                here.pop();
                r
            }
            None => Err(PathError::NoField(show(&[here.as_slice(), &[Seg::Key(k.clone())]].concat()))),
        },
        (Seg::Index(i), toml::Value::Array(a)) => match a.get(*i) {
            Some(x) => {
                here.push(Seg::Index(*i));
                let r = expand(x, path, at + 1, here, out);
                here.pop();
                r
            }
            None => Err(PathError::NoElement { array: show(here), len: a.len(), index: *i }),
        },
        (Seg::All, toml::Value::Array(a)) => {
            for (i, x) in a.iter().enumerate() {
                here.push(Seg::Index(i));
                let r = expand(x, path, at + 1, here, out);
                here.pop();
                r?;
            }
            Ok(())
        }
        (seg, _) => Err(PathError::NotInside { at: show(here), wanted: seg.clone() }),
    }
}

fn lookup_mut<'a>(t: &'a mut toml::Table, path: &[Seg]) -> Option<&'a mut toml::Value> {
    let (Seg::Key(first), rest) = path.split_first()? else { return None };
    let mut v = t.get_mut(first)?;
    for seg in rest {
        v = match (seg, v) {
            (Seg::Key(k), toml::Value::Table(t)) => t.get_mut(k)?,
            (Seg::Index(i), toml::Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENARIO: &str = r#"
scenario = "t"
controller = "rise_ii"
[run]
duration_s = 10.0
window_start_s = 1.0
[vehicle]
[plant]
[[plant.disturbance]]
axis = "yaw"
amplitude_nm = 0.002
freq_hz = 0.2
[[plant.disturbance]]
axis = "roll"
amplitude_nm = 0.01
freq_hz = 0.3
[position]
[attitude]
[reference]
kind = "hold"
"#;

    fn base() -> Config {
        Config::parse(SCENARIO, Path::new("s.toml")).unwrap()
    }

    fn err(src: &str) -> ConfigError {
        Perturbation::parse(src, Path::new("p.toml"), &base()).expect_err("should fail")
    }

    fn line_of(src: &str, needle: &str) -> usize {
        src[..src.find(needle).unwrap()].matches('\n').count() + 1
    }

    #[test]
    fn the_scenario_round_trips_through_its_toml() {
        let b = base();
        let p = Perturbation::parse("[[param]]\nfield = \"plant.mass_kg\"\ndist = \"uniform\"\nlow = 1.0\nhigh = 1.0\n", Path::new("p.toml"), &b).unwrap();
        let (_, c) = p.apply(&[1.0]).unwrap();
        assert_eq!(serde_json::to_value(&c).unwrap(), serde_json::to_value(&b).unwrap());
    }

    #[test]
    fn values_and_factors_land_where_the_paths_say() {
        let src = r#"
seed = 7
[[param]]
field = "plant.inertia_kg_m2"
dist = "uniform"
low = 0.5
high = 1.5
scale = true
[[param]]
field = "plant.disturbance[].amplitude_nm"
dist = "log_uniform"
low = 0.5
high = 2.0
scale = true
[[param]]
field = "plant.mass_kg"
dist = "normal"
mean = 1.0
sigma = 0.1
low = 0.8
high = 1.2
[[param]]
field = "imu.seed"
dist = "uniform"
low = 0
high = 1000
"#;
        let p = Perturbation::parse(src, Path::new("p.toml"), &base()).unwrap();
        assert_eq!(p.file.seed, 7);
        assert_eq!(p.params[0].leaves.len(), 3);
        assert_eq!(p.params[1].leaves.iter().map(Leaf::path).collect::<Vec<_>>(), ["plant.disturbance[0].amplitude_nm", "plant.disturbance[1].amplitude_nm"]);
        assert!(p.params[3].integer());
        let (_, c) = p.apply(&[2.0, 0.5, 0.9, 42.0]).unwrap();
        assert_eq!(c.plant.inertia_kg_m2, [0.03, 0.03, 0.052]);
        assert_eq!(c.plant.disturbance[0].amplitude_nm, 0.001);
        assert_eq!(c.plant.disturbance[1].amplitude_nm, 0.005);
        assert_eq!(c.plant.mass_kg, 0.9);
        assert_eq!(c.imu.seed, 42);
    }

    #[test]
    fn an_unknown_key_names_its_line() {
        let src = "[[param]]\nfield = \"plant.mass_kg\"\ndist = \"uniform\"\nlow = 0.9\nhigh = 1.1\nscael = true\n";
        let e = err(src);
        assert_eq!(e.line, Some(line_of(src, "scael")), "{e}");
        assert!(e.to_string().starts_with("p.toml:6: field `"), "{e}");
        assert!(e.message.contains("unknown field"), "{e}");
    }

    #[test]
    fn an_unknown_field_path_is_refused() {
        let src = "[[param]]\nfield = \"plant.mass_kgg\"\ndist = \"uniform\"\nlow = 0.9\nhigh = 1.1\n";
        let e = err(src);
        assert_eq!(e.field.as_deref(), Some("param[0].field"), "{e}");
        assert_eq!(e.line, Some(2));
        assert!(e.message.contains("no field `plant.mass_kgg`"), "{e}");
        let e = err(&src.replace("plant.mass_kgg", "position.gamma"));
        assert!(e.message.contains("only the plant's truth and the IMU"), "{e}");
        let e = err(&src.replace("plant.mass_kgg", "plant.profile"));
        assert!(e.message.contains("not a number"), "{e}");
        let e = err(&src.replace("plant.mass_kgg", "plant.inertia_kg_m2[3]"));
        assert!(e.message.contains("no [3]"), "{e}");
    }

    #[test]
    fn a_bound_outside_the_physical_range_names_the_bound() {
        let src = "[[param]]\nfield = \"plant.mass_kg\"\ndist = \"uniform\"\nlow = -0.1\nhigh = 1.1\n";
        let e = err(src);
        assert_eq!(e.field.as_deref(), Some("param[0].low"), "{e}");
        assert_eq!(e.line, Some(4));
        assert!(e.message.contains("plant.mass_kg") && e.message.contains("must be > 0"), "{e}");
        // As a factor: 1.1 × 0.02 s is fine, 60 × 0.02 s is past the lag's [0, 1) s.
        let src = "[[param]]\nfield = \"plant.realistic.motor_tau_s\"\ndist = \"uniform\"\nlow = 0.5\nhigh = 60.0\nscale = true\n";
        let e = err(src);
        assert_eq!(e.field.as_deref(), Some("param[0].high"), "{e}");
        assert!(e.message.contains("plant.realistic.motor_tau_s"), "{e}");
    }

    #[test]
    fn low_above_high_is_refused() {
        let src = "[[param]]\nfield = \"plant.mass_kg\"\ndist = \"uniform\"\nlow = 1.2\nhigh = 0.8\n";
        let e = err(src);
        assert_eq!(e.field.as_deref(), Some("param[0].low"), "{e}");
        assert_eq!(e.line, Some(4));
        assert!(e.message.contains("above high"), "{e}");
    }

    #[test]
    fn distribution_parameters_are_checked() {
        let n = "[[param]]\nfield = \"plant.mass_kg\"\ndist = \"normal\"\nlow = 0.8\nhigh = 1.2\n";
        assert_eq!(err(n).field.as_deref(), Some("param[0].mean"));
        assert_eq!(err(&format!("{n}mean = 1.5\nsigma = 0.1\n")).field.as_deref(), Some("param[0].mean"));
        assert_eq!(err(&format!("{n}mean = 1.0\nsigma = 0.0\n")).field.as_deref(), Some("param[0].sigma"));
        assert_eq!(err(&format!("{n}mean = 1.0\nsigma = 1.0\n")).field.as_deref(), Some("param[0].sigma"));
        let u = "[[param]]\nfield = \"plant.mass_kg\"\ndist = \"uniform\"\nlow = 0.8\nhigh = 1.2\nsigma = 0.1\n";
        assert_eq!(err(u).field.as_deref(), Some("param[0].sigma"));
        let l = "[[param]]\nfield = \"plant.drag[0]\"\ndist = \"log_uniform\"\nlow = 0.0\nhigh = 1.2\n";
        assert_eq!(err(l).field.as_deref(), Some("param[0].low"));
        let i = "[[param]]\nfield = \"imu.seed\"\ndist = \"uniform\"\nlow = 0.5\nhigh = 10\n";
        assert_eq!(err(i).field.as_deref(), Some("param[0].low"));
        assert_eq!(err("seed = 3\n").field.as_deref(), Some("param"));
    }

    #[test]
    fn a_field_is_perturbed_once() {
        let src = "[[param]]\nfield = \"plant.inertia_kg_m2\"\ndist = \"uniform\"\nlow = 0.5\nhigh = 1.5\nscale = true\n[[param]]\nfield = \"plant.inertia_kg_m2[2]\"\ndist = \"uniform\"\nlow = 0.01\nhigh = 0.02\n";
        let e = err(src);
        assert_eq!(e.field.as_deref(), Some("param[1].field"), "{e}");
        assert_eq!(e.line, Some(line_of(src, "field = \"plant.inertia_kg_m2[2]\"")));
    }
}
