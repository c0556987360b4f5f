//! `kestrel report LOG.mcap`: the run metrics of DESIGN §4 from a log alone. The log
//! is self-describing — the logger stores the scenario's TOML in its `kestrel.run`
//! metadata — and plant/truth holds the whole plant state, so the state_hash is
//! recomputed bit for bit.

use crate::summary::RunSummary;
use kestrel_common::config::Config;
use kestrel_common::hash::StateHasher;
use kestrel_common::metrics::Metrics;
use kestrel_common::samples::*;
use kestrel_flightlog::{decode, read_log, read_metadata};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// A log, decoded.
pub struct LogContents {
    pub cfg: Config,
    pub mode: String,
    pub truth: BTreeMap<u64, PlantTruth>,
    pub setpoint: BTreeMap<u64, AttitudeSetpoint>,
    pub actuator: BTreeMap<u64, ActuatorCommand>,
    /// diag/timing/<service> → samples in file order.
    pub timing: HashMap<String, Vec<TimingSample>>,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// False when the writer did not finish the file (killed).
    pub complete: bool,
}

pub fn load(path: &Path) -> Result<LogContents, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let metadata = read_metadata(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    let run = metadata.get("kestrel.run").ok_or_else(|| format!("{}: no kestrel.run metadata", path.display()))?;
    let toml = run.get("config_toml").ok_or_else(|| format!("{}: the log holds no config", path.display()))?;
    let mut cfg = Config::parse(toml, Path::new(&format!("{} (embedded config)", path.display()))).map_err(|e| e.to_string())?;
    if let Some(steps) = run.get("steps").and_then(|s| s.parse::<u64>().ok()) {
        cfg.run.duration_s = steps as f64 * cfg.run.dt_s;
    }
    let mut c = LogContents {
        cfg,
        mode: run.get("mode").cloned().unwrap_or_default(),
        truth: BTreeMap::new(),
        setpoint: BTreeMap::new(),
        actuator: BTreeMap::new(),
        timing: HashMap::new(),
        counts: BTreeMap::new(),
        metadata: BTreeMap::new(),
        complete: false,
    };
    let (_, complete) = read_log(&bytes, |m| {
        *c.counts.entry(m.topic.to_string()).or_insert(0) += 1;
        match m.topic {
            kestrel_common::topics::PLANT_TRUTH => {
                if let Some(s) = decode::<PlantTruth>(m) {
                    c.truth.insert(s.header.seq, s);
                }
            }
            kestrel_common::topics::ATTITUDE_SETPOINT => {
                if let Some(s) = decode::<AttitudeSetpoint>(m) {
                    c.setpoint.insert(s.header.seq, s);
                }
            }
            kestrel_common::topics::ACTUATOR => {
                if let Some(s) = decode::<ActuatorCommand>(m) {
                    c.actuator.insert(s.header.seq, s);
                }
            }
            t if t.starts_with(kestrel_common::topics::DIAG_TIMING_PREFIX) => {
                if let Some(s) = decode::<TimingSample>(m) {
                    c.timing.entry(t.to_string()).or_default().push(s);
                }
            }
            _ => {}
        }
    })
    .map_err(|e| format!("{}: {e}", path.display()))?;
    c.complete = complete;
    c.metadata = metadata;
    Ok(c)
}

/// The run summary a log gives.
pub fn summarize(c: &LogContents) -> RunSummary {
    let mut m = Metrics::new(&c.cfg);
    let mut h = StateHasher::new();
    let mut s_hat = [0.0; 3];
    for (seq, t) in &c.truth {
        let mut x = [0.0; 16];
        x[0..3].copy_from_slice(&t.pos_m);
        x[3..6].copy_from_slice(&t.vel_m_s);
        x[6..9].copy_from_slice(&t.eta_rad);
        x[9..12].copy_from_slice(&t.eta_rate_rad_s);
        x[12..16].copy_from_slice(&t.motor_force_n);
        h.update_tick(*seq, &x);
        if let (Some(sp), Some(a)) = (c.setpoint.get(seq), c.actuator.get(seq)) {
            m.update(t, sp, a);
            s_hat = sp.s_hat;
        }
    }
    let mode = match c.mode.as_str() {
        "realtime" => "realtime",
        _ => "lockstep",
    };
    RunSummary::from_parts(&c.cfg, mode, c.truth.len() as u64, m.errors(), m.case3(), m.finite(), h.hex(), 0.0, s_hat)
}
