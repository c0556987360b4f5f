//! The scenario config (TOML): one file describes the vehicle the controllers know,
//! the plant's truth, the sensors, the reference, the gains and the run.
//!
//! Every table denies unknown keys, every range is validated, and every error names
//! the file, the line and the field (`kestrel` exits 2 on such input). One module per
//! section holds its structs, their defaults and their checks; `docs/config.md` lists
//! every field, and a test keeps it complete.

mod baselines;
mod bounds;
mod error;
mod failsafe;
mod fault;
mod gains;
mod gains_file;
mod imu;
mod ground;
mod ipc;
mod log;
mod locate;
mod motors;
mod perturb;
mod plant;
mod reference;
mod rig;
mod run;
mod sched;
mod validate;
mod vehicle;
mod wind;

pub use baselines::{GeometricGains, Px4Gains};
pub use bounds::{Bounds, Case3Config};
pub use error::ConfigError;
pub use failsafe::FailsafeConfig;
pub use fault::{FaultConfig, FaultKind};
pub use gains::{BetaForm, IiGains, PdGains, PdResolved, RiseGains};
pub use gains_file::GAIN_TABLES;
pub use imu::ImuConfig;
pub use ground::{GeoOrigin, GroundConfig};
pub use ipc::{EventsBackend, IpcConfig};
pub use log::LogConfig;
pub use motors::{ArmingMode, MotorOutput, MotorsConfig};
pub use perturb::{Dist, Leaf, Param, ParamSpec, PerturbFile, Perturbation};
pub use plant::{Axis, Bump, PlantConfig, PlantMode, Profile, RealisticConfig, Sinusoid};
pub use rig::{RigBackend, RigConfig, EMULATED_PORT, MTI_BASE_RATE_HZ, SUPPORTED_BAUDS};
pub use reference::{CircleRef, Figure8Ref, LiftConfig, ReferenceConfig, ReferenceKind, ReferencePath, StepRef};
pub use run::{Mode, RunConfig, MAX_DURATION_S, MAX_STEPS};
pub use sched::{online_cpus, parse_cpu_list, CpuDmaLatency, CpuSel, SchedConfig, ServiceSched};
pub use vehicle::VehicleConfig;
pub use wind::{GustConfig, TurbulenceConfig, TurbulenceLevel, WindConfig};

use locate::{backticked, line_of, Locator};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;
use validate::Validator;

/// Which control laws fly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper: I&I adaptive outer loop, RISE inner loop.
    RiseIi,
    /// Case 2's PD baseline in both loops.
    Pd,
    /// PX4's multicopter cascade: P on position, PID on velocity, quaternion P on
    /// attitude, PID on body rates (`[px4]`).
    Px4Cascade,
    /// Lee, Leok and McClamroch's geometric SE(3) tracking law (`[geometric]`).
    Geometric,
}

impl ControllerKind {
    /// Every law, in the order the command line lists them.
    pub const ALL: [ControllerKind; 4] = [ControllerKind::RiseIi, ControllerKind::Pd, ControllerKind::Px4Cascade, ControllerKind::Geometric];

    /// The law of a TOML spelling (`rise_ii`, `pd`, `px4_cascade`, `geometric`).
    pub fn from_name(name: &str) -> Option<ControllerKind> {
        Self::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// The TOML spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::RiseIi => "rise_ii",
            ControllerKind::Pd => "pd",
            ControllerKind::Px4Cascade => "px4_cascade",
            ControllerKind::Geometric => "geometric",
        }
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One scenario: everything a run needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// A name for reports, e.g. "case1" (required, not empty).
    pub scenario: String,
    /// Which control laws fly: `rise_ii` (the paper), `pd` (Case 2), or for
    /// comparison `px4_cascade` or `geometric` (required).
    pub controller: ControllerKind,
    /// The tick, the run's length, the error window, the timing mode.
    pub run: RunConfig,
    /// What the controllers know of the vehicle.
    #[serde(default)]
    pub vehicle: VehicleConfig,
    /// The emulator's truth.
    #[serde(default)]
    pub plant: PlantConfig,
    /// The emulated IMU.
    #[serde(default)]
    pub imu: ImuConfig,
    /// The rig driver's backend: the emulated IMU (default) or an Xsens MTi.
    #[serde(default)]
    pub rig: RigConfig,
    /// The path to track (required).
    pub reference: ReferenceConfig,
    /// The I&I position-loop gains.
    #[serde(default)]
    pub position: IiGains,
    /// The RISE attitude-loop gains and command filter.
    #[serde(default)]
    pub attitude: RiseGains,
    /// Case 2's PD gains (used when controller = "pd").
    #[serde(default)]
    pub pd: PdGains,
    /// The PX4 cascade's gains (used when controller = "px4_cascade").
    #[serde(default)]
    pub px4: Px4Gains,
    /// The geometric SE(3) law's gains (used when controller = "geometric").
    #[serde(default)]
    pub geometric: GeometricGains,
    /// Bounds the run must keep (exit 1 when broken); absent: report only.
    pub bounds: Option<Bounds>,
    /// Present for a regulation-with-bumps scenario: computes the Case 3 metrics.
    pub case3: Option<Case3Config>,
    /// Per-service CPU, priority and memory locking for `kestrel up`.
    #[serde(default)]
    pub sched: SchedConfig,
    /// Watchdogs and input checks: what a service does when an input is stale or bad.
    #[serde(default)]
    pub failsafe: FailsafeConfig,
    /// Faults injected on purpose (none by default).
    #[serde(default)]
    pub fault: Vec<FaultConfig>,
    /// Where the motor commands go and how the motors arm (default: the emulated
    /// plant, armed from the start).
    #[serde(default)]
    pub motors: MotorsConfig,
    /// How the processes wake each other (`kestrel up`).
    #[serde(default)]
    pub ipc: IpcConfig,
    /// The ground link's per-topic rates and client backlog (`kestrel bridge`).
    #[serde(default)]
    pub ground: GroundConfig,
    /// The flight log's compression and per-topic decimation (`kestrel up --log`).
    #[serde(default)]
    pub log: LogConfig,
}

impl Config {
    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        Self::load_in_mode(path, None)
    }

    /// Read, parse and validate a config file to be run in `mode` when one is given
    /// (a `--mode` that overrides `run.mode`). The checks of what a timing mode rules
    /// out (`Config::hils_combination`, `MotorsConfig::mode_conflict`) are then left
    /// to the caller, who names the flag that chose the mode (`kestrel up`'s
    /// preflight): the file's own `run.mode` is not the one that will run.
    pub fn load_in_mode(path: &Path, mode: Option<Mode>) -> Result<Config, ConfigError> {
        let src = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            line: None,
            field: None,
            message: format!("cannot read the config: {e}"),
        })?;
        // `gains = "FILE"`: its tables appended, its errors named in it.
        let with = gains_file::resolve(&src, path)?;
        Self::parse_in_mode(&with.text, path, mode).map_err(|e| with.relocate(e))
    }

    /// Parse and validate TOML text; `file` only names it in errors.
    pub fn parse(src: &str, file: &Path) -> Result<Config, ConfigError> {
        Self::parse_in_mode(src, file, None)
    }

    /// [`Config::parse`], to be run in `mode` when one is given (see
    /// [`Config::load_in_mode`]).
    pub fn parse_in_mode(src: &str, file: &Path, mode: Option<Mode>) -> Result<Config, ConfigError> {
        let locator = Locator::new(src);
        let mut cfg: Config = toml::from_str(src).map_err(|e| deserialize_error(&e, src, file, &locator))?;
        cfg.require_tables(src, file)?;
        if let Some(m) = mode {
            cfg.run.mode = m;
        }
        let mut v = Validator::new(file, &locator, src);
        cfg.validate(&mut v, mode.is_none());
        v.finish()?;
        Ok(cfg)
    }

    /// The tick, ns.
    pub fn dt_ns(&self) -> u64 {
        (self.run.dt_s * 1e9).round() as u64
    }

    /// Ticks in the run.
    pub fn steps(&self) -> u64 {
        (self.run.duration_s / self.run.dt_s).round() as u64
    }

    /// The PD gains in effect: each `[pd]` gain, or its default from the I&I and
    /// RISE gains (the P and D parts of those laws).
    pub fn pd_resolved(&self) -> PdResolved {
        let (p, a) = (&self.position, &self.attitude);
        let mut r = PdResolved { k_p: [0.0; 3], k_d: [0.0; 3], k_p_eta: [0.0; 3], k_d_eta: [0.0; 3] };
        for i in 0..3 {
            r.k_p[i] = p.k_chi[i] * p.alpha[i] + p.epsilon[i];
            r.k_d[i] = p.k_chi[i] + p.alpha[i];
            r.k_p_eta[i] = (a.k_r[i] + 1.0) * a.lambda[i];
            r.k_d_eta[i] = a.k_r[i] + 1.0;
        }
        if let Some(k) = self.pd.k_p { r.k_p = k; }
        if let Some(k) = self.pd.k_d { r.k_d = k; }
        if let Some(k) = self.pd.k_p_eta { r.k_p_eta = k; }
        if let Some(k) = self.pd.k_d_eta { r.k_d_eta = k; }
        r
    }

    /// Whether the rig reads a serial MTi (HILS).
    pub fn xsens(&self) -> bool {
        self.rig.backend == RigBackend::Xsens
    }

    /// The Xsens backend on the launcher's own emulated MTi (`rig.port = "emulated"`).
    pub fn emulated_mti(&self) -> bool {
        self.xsens() && self.rig.port.as_deref() == Some(rig::EMULATED_PORT)
    }

    /// The rig backend, the plant mode and the timing mode must agree: a real attitude
    /// only makes sense with a plant that integrates the translation from it (and
    /// needs one), and a serial device streams in real time, so it cannot be
    /// lockstepped. The field to blame and why; None when they agree. Checked on the
    /// file, and again by `kestrel up` after `--mode`.
    pub fn hils_combination(&self) -> Option<(&'static str, String)> {
        let hils = self.plant.mode == PlantMode::Hils;
        if hils && !self.xsens() {
            return Some(("plant.mode", format!(
                "plant.mode = \"hils\" integrates the translation from a measured attitude: it needs rig.backend = \"xsens\" (got \"{}\")",
                self.rig.backend
            )));
        }
        if self.xsens() && !hils {
            return Some(("rig.backend", "rig.backend = \"xsens\" measures a real attitude that the emulated plant would not follow: set plant.mode = \"hils\"".into()));
        }
        if hils && self.run.mode != Mode::Realtime {
            return Some(("run.mode", format!(
                "plant.mode = \"hils\" reads a serial device that streams in real time and cannot be lockstepped: needs run.mode = \"realtime\" (got \"{}\")",
                self.run.mode
            )));
        }
        None
    }

    /// The tables a scenario must write out, even when it takes every default in
    /// them: what the controllers know, the truth they fly against and their gains.
    /// A forgotten `[attitude]` must not fly on gains nobody chose. The rest
    /// (`[imu]`, `[sched]`, `[failsafe]`, `[bounds]`, …) are optional.
    pub const REQUIRED_TABLES: [&'static str; 6] = ["run", "vehicle", "plant", "reference", "position", "attitude"];

    fn require_tables(&self, src: &str, file: &Path) -> Result<(), ConfigError> {
        // The text parsed as TOML a moment ago; this second parse only lists its keys.
        let table: toml::Table = toml::from_str(src).unwrap_or_default();
        let mut required: Vec<&str> = Self::REQUIRED_TABLES.to_vec();
        match self.controller {
            ControllerKind::RiseIi => {}
            ControllerKind::Pd => required.push("pd"),
            ControllerKind::Px4Cascade => required.push("px4"),
            ControllerKind::Geometric => required.push("geometric"),
        }
        match required.into_iter().find(|t| !table.contains_key(*t)) {
            None => Ok(()),
            Some(t) => Err(ConfigError {
                file: file.to_path_buf(),
                line: None,
                field: Some(t.to_string()),
                message: format!(
                    "missing table [{t}]: it is required (write `[{t}]` to take the defaults docs/config.md lists)"
                ),
            }),
        }
    }

    /// Section by section; the first failure is the one reported. `mode_checks`: also
    /// what the timing mode of the file rules out.
    fn validate(&self, v: &mut Validator, mode_checks: bool) {
        self.run.validate(v);
        v.check("scenario", !self.scenario.trim().is_empty(), "must not be empty");
        self.vehicle.validate(v);
        self.plant.validate(v, self.run.dt_s);
        self.imu.validate(v);
        self.rig.validate(v, self.run.dt_s);
        if let Some((field, msg)) = self.hils_combination().filter(|_| mode_checks) {
            v.fail(field, &msg);
        }
        self.reference.validate(v);
        self.position.validate(v);
        self.attitude.validate(v, self.run.dt_s);
        self.pd.validate(v);
        self.px4.validate(v);
        self.geometric.validate(v);
        if let Some(b) = &self.bounds {
            b.validate(v, self.case3.is_some());
        }
        self.sched.validate(v);
        self.failsafe.validate(v, self.vehicle.gravity_m_s2);
        self.motors.validate(v, mode_checks.then_some(self.run.mode == Mode::Lockstep));
        self.ground.validate(v);
        self.log.validate(v);
        for (i, f) in self.fault.iter().enumerate() {
            f.validate(v, i, self.run.duration_s);
        }
        if let Some(c) = &self.case3 {
            c.validate(v, &self.reference);
        }
    }
}

/// A serde message in the words of the file's author rather than Rust's: "expected
/// f64" is "expected a number", "expected u32" "expected a whole number ≥ 0".
fn plain_types(msg: &str) -> String {
    let mut m = msg.to_string();
    for (rust, plain) in [
        ("expected f64", "expected a number"),
        ("expected u32", "expected a whole number ≥ 0"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected i64", "expected a whole number"),
        ("expected a sequence", "expected an array, such as [1.0, 2.0, 3.0]"),
        ("expected a boolean", "expected true or false"),
    ] {
        m = m.replace(rust, plain);
    }
    m
}

/// A serde error, located: its span gives the line and the innermost field there;
/// a key that the message names completes the path.
fn deserialize_error(e: &toml::de::Error, src: &str, file: &Path, locator: &Locator) -> ConfigError {
    let span = e.span();
    let mut line = span.as_ref().map(|s| line_of(src, s.start));
    let mut field = span.as_ref().and_then(|s| locator.path_at(s.start));
    let msg = plain_types(e.message().trim());
    if let Some(name) = backticked(&msg) {
        // "missing field" (serde) and "unexpected field" (`ReferenceConfig`'s shape
        // check) name a key of the table at the span; "unknown field" spans the key.
        let key_of_span = msg.starts_with("missing field") || msg.starts_with("unexpected field");
        if key_of_span || msg.starts_with("unknown field") {
            field = Some(match field {
                Some(p) if key_of_span && !p.ends_with(name) => format!("{p}.{name}"),
                Some(p) if !key_of_span => p,
                _ => name.to_string(),
            });
        }
        // An unexpected key is in the file: its own line, not its table's.
        if msg.starts_with("unexpected field") {
            line = field.as_deref().and_then(|f| locator.line_of_path(f, src)).or(line);
        }
    }
    ConfigError { file: file.to_path_buf(), line, field, message: msg }
}

#[cfg(test)]
mod tests;
