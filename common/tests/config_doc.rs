//! `docs/config.md` against the schema: every config field is documented, nothing
//! else is, and every default the page writes as a `value` is the schema's. The field
//! list comes from the schema itself (a parsed `Config`, serialized), so a field added
//! to a struct and not to the page fails here. Also: every shipped config parses.

use kestrel_common::config::Config;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("common/ has a parent").to_path_buf()
}

/// Only the required keys, one table of each array of tables and every optional
/// table, so every other key serializes with its default (or as null when absent).
const BASE: &str = r#"
scenario = "doc"
controller = "rise_ii"
[run]
duration_s = 10.0
window_start_s = 1.0
[vehicle]
[plant]
[position]
[attitude]
[[plant.disturbance]]
axis = "roll"
amplitude_nm = 0.01
freq_hz = 0.3
[[plant.bump]]
motor = 1
start_s = 2.0
duration_s = 0.5
force_n = 1.0
[plant.wind]
[plant.wind.turbulence]
intensity = "light"
[[plant.wind.gust]]
start_s = 2.0
duration_s = 1.0
peak_m_s = [1.0, 0.0, 0.0]
[bounds]
[[fault]]
at_s = 2.0
duration_s = 1.0
kind = "nan"
topic = "imu/sample"
"#;

/// One config per reference kind, so every kind's table is seen; the first is the one
/// the defaults are read from.
fn schema_configs() -> Vec<Config> {
    let kinds = [
        "[case3]\n[reference]\nkind = \"hold\"\n",
        "[reference]\nkind = \"step\"\n[reference.step]\nto_m = [1.0, 0.0]\nstart_s = 1.0\nduration_s = 2.0\n",
        "[reference]\nkind = \"circle\"\n[reference.circle]\nradius_m = 1.0\nperiod_s = 10.0\nstart_s = 1.0\nramp_s = 2.0\n",
        "[reference]\nkind = \"figure8\"\n[reference.figure8]\nsize_m = 1.0\nperiod_s = 10.0\nstart_s = 1.0\nramp_s = 2.0\n",
    ];
    kinds
        .iter()
        .map(|k| Config::parse(&format!("{BASE}{k}"), Path::new("doc.toml")).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

/// Dotted path → value of every leaf; `[]` stands for each table of an array of tables.
fn leaves(v: &Value, path: &str, out: &mut BTreeMap<String, Value>) {
    let join = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
    match v {
        // An empty table (a map field left at its default) is a field of its own.
        Value::Object(m) if !m.is_empty() => m.iter().for_each(|(k, x)| leaves(x, &join(k), out)),
        Value::Array(a) if a.iter().any(Value::is_object) => a.iter().for_each(|x| leaves(x, &format!("{path}[]"), out)),
        _ => {
            out.entry(path.to_string()).or_insert_with(|| v.clone());
        }
    }
}

/// The schema's fields: the leaves of every config, less the absent tables (a null
/// `reference.step` where another config has `reference.step.to_m`).
fn schema_fields() -> BTreeSet<String> {
    let mut all = BTreeMap::new();
    for c in schema_configs() {
        leaves(&serde_json::to_value(&c).expect("a Config serializes"), "", &mut all);
    }
    let paths: Vec<String> = all.into_keys().collect();
    paths
        .iter()
        .filter(|p| !paths.iter().any(|q| q.starts_with(&format!("{p}.")) || q.starts_with(&format!("{p}["))))
        .cloned()
        .collect()
}

/// The heading of the page's last part, the perturbation file of `kestrel sweep`.
const PERTURB_HEADING: &str = "# The perturbation file";

/// The page's scenario part (before [`PERTURB_HEADING`]) and its perturbation part.
fn page_parts() -> (String, String) {
    let page = std::fs::read_to_string(root().join("docs/config.md")).expect("docs/config.md");
    let at = page.find(&format!("\n{PERTURB_HEADING}")).expect("docs/config.md documents the perturbation file");
    (page[..at].to_string(), page[at..].to_string())
}

/// The scenario part's field rows: first cell a backticked path → the default cell.
fn documented() -> BTreeMap<String, String> {
    rows_of(&page_parts().0)
}

fn rows_of(page: &str) -> BTreeMap<String, String> {
    let mut rows = BTreeMap::new();
    for line in page.lines() {
        let cells: Vec<&str> = line.split(" | ").map(|c| c.trim_matches(|ch| ch == '|' || ch == ' ')).collect();
        let [field, _ty, default, ..] = cells[..] else { continue };
        let Some(path) = field.strip_prefix('`').and_then(|f| f.strip_suffix('`')) else { continue };
        let dup = rows.insert(path.to_string(), default.to_string());
        assert!(dup.is_none(), "docs/config.md documents `{path}` twice");
    }
    rows
}

#[test]
fn every_config_field_is_documented_and_nothing_else() {
    let schema = schema_fields();
    let doc = documented();
    let undocumented: Vec<_> = schema.iter().filter(|f| !doc.contains_key(*f)).collect();
    assert!(undocumented.is_empty(), "fields missing from docs/config.md: {undocumented:?}");
    let stale: Vec<_> = doc.keys().filter(|f| !schema.contains(*f)).collect();
    assert!(stale.is_empty(), "docs/config.md documents fields the schema lacks: {stale:?}");
}

/// Numbers compare as f64: the page writes `1.0` where the schema may hold an integer.
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => x.as_f64() == y.as_f64(),
        (Value::Array(x), Value::Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b)),
        _ => a == b,
    }
}

#[test]
fn documented_defaults_are_the_schemas() {
    let mut defaults = BTreeMap::new();
    let first = schema_configs().remove(0);
    leaves(&serde_json::to_value(&first).expect("a Config serializes"), "", &mut defaults);
    let mut checked = 0;
    for (path, cell) in documented() {
        let want = if cell == "—" {
            Value::Null
        } else if let Some(lit) = cell.strip_prefix('`').and_then(|c| c.strip_suffix('`')) {
            let t: toml::Table = toml::from_str(&format!("v = {lit}"))
                .unwrap_or_else(|e| panic!("docs/config.md: default of `{path}` is no TOML value: {e}"));
            serde_json::to_value(&t["v"]).expect("a TOML value converts")
        } else {
            continue; // "required", or a rule in words
        };
        let got = defaults.get(&path).unwrap_or_else(|| panic!("`{path}` has no default in the schema"));
        assert!(same(got, &want), "docs/config.md: default of `{path}` is {want}, the schema's is {got}");
        checked += 1;
    }
    assert!(checked > 50, "only {checked} defaults were checked: is the table format still parsed?");
}

#[test]
fn every_shipped_config_parses() {
    let mut n = 0;
    for e in std::fs::read_dir(root().join("config")).expect("config/") {
        let p = e.expect("a directory entry").path();
        if p.extension().is_some_and(|x| x == "toml") {
            Config::load(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 3, "only {n} configs in config/");
}

#[test]
fn the_perturbation_file_is_documented_field_for_field() {
    use kestrel_common::config::{Dist, ParamSpec, PerturbFile};
    // Every optional key set, so every key serializes.
    let full = PerturbFile {
        seed: 1,
        param: vec![ParamSpec { field: "plant.mass_kg".into(), dist: Dist::Normal, low: 0.8, high: 1.2, mean: Some(1.0), sigma: Some(0.1), scale: true }],
    };
    let mut schema = BTreeMap::new();
    leaves(&serde_json::to_value(&full).expect("a perturbation file serializes"), "", &mut schema);
    let doc = rows_of(&page_parts().1);
    let (s, d): (BTreeSet<&String>, BTreeSet<&String>) = (schema.keys().collect(), doc.keys().collect());
    assert_eq!(s, d, "docs/config.md's perturbation table against PerturbFile");
    // The defaults written as values are the schema's.
    let defaults: PerturbFile = toml::from_str("").expect("an empty file parses (its check is another matter)");
    assert_eq!(doc["seed"], format!("`{}`", defaults.seed));
    assert_eq!(doc["param[].scale"], "`false`");
}
