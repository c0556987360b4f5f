//! The scenario config (TOML): one file describes the vehicle the controllers know,
//! the plant's truth, the sensors, the reference, the gains and the run.
//!
//! Every table denies unknown keys, every range is validated, and every error names
//! the file, the line and the field (DESIGN §4: exit code 2 on bad input).

use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// A config problem, located: `file:line: field: message`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: PathBuf,
    /// 1-based line, when the problem sits somewhere in the file.
    pub line: Option<usize>,
    /// Dotted path of the field (`attitude.k_r[1]`), when one is to blame.
    pub field: Option<String>,
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": field `{field}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

// ---------------------------------------------------------------------------
// Schema
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper: I&I adaptive outer loop, RISE inner loop.
    RiseIi,
    /// Case 2's PD baseline in both loops.
    Pd,
}

impl ControllerKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::RiseIi => "rise_ii",
            ControllerKind::Pd => "pd",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    Lockstep,
    Realtime,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Eq. (1) exactly, exact sensing, ideal motors.
    Ideal,
    /// IMU noise and bias, motor lag, truth parameters the controllers don't know.
    Realistic,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaForm {
    /// Eq. (29), the paper's practical form (the default).
    Paper,
    /// β = −γ ξ̇²/(2m), the exact integral for which ζ̇ = −γφ²ζ holds.
    Exact,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    Hold,
    Step,
    Circle,
    Figure8,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    Roll,
    Pitch,
    Yaw,
}

impl Axis {
    pub fn index(&self) -> usize {
        match self {
            Axis::Roll => 0,
            Axis::Pitch => 1,
            Axis::Yaw => 2,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// A name for reports ("case1").
    pub scenario: String,
    pub controller: ControllerKind,
    pub run: RunConfig,
    #[serde(default)]
    pub vehicle: VehicleConfig,
    #[serde(default)]
    pub plant: PlantConfig,
    #[serde(default)]
    pub imu: ImuConfig,
    pub reference: ReferenceConfig,
    #[serde(default)]
    pub position: IiGains,
    #[serde(default)]
    pub attitude: RiseGains,
    #[serde(default)]
    pub pd: PdGains,
    /// Bounds the run must keep (exit 1 when broken); absent: report only.
    pub bounds: Option<Bounds>,
    /// Present for a regulation-with-bumps scenario: computes the `case3` metrics.
    pub case3: Option<Case3Config>,
    /// Per-service CPU, priority and memory locking for `kestrel up`.
    #[serde(default)]
    pub sched: SchedConfig,
}

/// A CPU: an index, or "auto" (see `kestrel_common::rt::auto_cpu`).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum CpuSel {
    Index(usize),
    Name(String),
}

impl Default for CpuSel {
    fn default() -> Self {
        CpuSel::Name("auto".into())
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSched {
    #[serde(default)]
    pub cpu: CpuSel,
    /// SCHED_FIFO priority 1..=99; absent: SCHED_OTHER.
    pub priority: Option<i32>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SchedConfig {
    /// Make an OS refusal of a scheduling setting fatal (a flight computer wants this;
    /// CI containers cannot grant SCHED_FIFO and want it off).
    #[serde(default)]
    pub require_rt: bool,
    #[serde(default = "d_true")]
    pub mlockall: bool,
    #[serde(default = "d_prefault")]
    pub prefault_stack_kib: usize,
    /// Apply SCHED_FIFO in lockstep mode too. Off by default: lockstep is a
    /// simulation that never sleeps, and a busy FIFO chain on a 2-core machine would
    /// starve everything else.
    #[serde(default)]
    pub fifo_in_lockstep: bool,
    #[serde(default = "d_sched_plant")]
    pub plant: ServiceSched,
    #[serde(default = "d_sched_rig")]
    pub rig: ServiceSched,
    #[serde(default = "d_sched_position")]
    pub position: ServiceSched,
    #[serde(default = "d_sched_attitude")]
    pub attitude: ServiceSched,
    #[serde(default = "d_sched_logger")]
    pub logger: ServiceSched,
}

impl Default for SchedConfig {
    fn default() -> Self {
        Self {
            require_rt: false,
            mlockall: true,
            prefault_stack_kib: d_prefault(),
            fifo_in_lockstep: false,
            plant: d_sched_plant(),
            rig: d_sched_rig(),
            position: d_sched_position(),
            attitude: d_sched_attitude(),
            logger: d_sched_logger(),
        }
    }
}

impl SchedConfig {
    pub fn of(&self, service: &str) -> &ServiceSched {
        match service {
            "plant" => &self.plant,
            "rig" => &self.rig,
            "position" => &self.position,
            "attitude" => &self.attitude,
            _ => &self.logger,
        }
    }
}

fn d_true() -> bool { true }
fn d_prefault() -> usize { 256 }
fn rt(p: i32) -> ServiceSched { ServiceSched { cpu: CpuSel::default(), priority: Some(p) } }
// The plant is the time master. The attitude loop sits *below* its two inputs: on a
// shared CPU the rig driver and the position loop then both finish before it runs,
// so it wakes once per tick with both samples there, not twice (measured: lockstep
// with `fifo_in_lockstep` 55× → 76× real time on a 2-core VM).
fn d_sched_plant() -> ServiceSched { rt(80) }
fn d_sched_attitude() -> ServiceSched { rt(74) }
fn d_sched_rig() -> ServiceSched { rt(76) }
fn d_sched_position() -> ServiceSched { rt(76) }
// The logger is not real-time: it drains deep buffers at normal priority.
fn d_sched_logger() -> ServiceSched { ServiceSched { cpu: CpuSel::default(), priority: None } }

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    #[serde(default = "d_dt")]
    pub dt_s: f64,
    pub duration_s: f64,
    /// Errors are measured on t ≥ window_start_s.
    pub window_start_s: f64,
    #[serde(default = "d_mode")]
    pub mode: Mode,
}

/// What the controllers know of the vehicle: m and g (the paper), and the motor data
/// sheet for the mixer.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    #[serde(default = "d_mass")]
    pub mass_kg: f64,
    #[serde(default = "d_g")]
    pub gravity_m_s2: f64,
    #[serde(default = "d_fmax")]
    pub f_max_n: f64,
    #[serde(default)]
    pub f_min_n: f64,
    #[serde(default = "d_kf")]
    pub k_f: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self { mass_kg: d_mass(), gravity_m_s2: d_g(), f_max_n: d_fmax(), f_min_n: 0.0, k_f: d_kf() }
    }
}

/// The emulator's truth (DESIGN §1 defaults).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    #[serde(default = "d_profile")]
    pub profile: Profile,
    /// RK4 substeps per tick.
    #[serde(default = "d_substeps")]
    pub substeps: u32,
    #[serde(default = "d_mass")]
    pub mass_kg: f64,
    #[serde(default = "d_g")]
    pub gravity_m_s2: f64,
    /// K1..K6 of eq. (1).
    #[serde(default = "d_drag")]
    pub drag: [f64; 6],
    /// J1..J3, kg·m².
    #[serde(default = "d_inertia")]
    pub inertia_kg_m2: [f64; 3],
    /// l, m.
    #[serde(default = "d_arm")]
    pub arm_m: f64,
    /// c, the force-to-moment factor, m.
    #[serde(default = "d_c")]
    pub yaw_moment_m: f64,
    #[serde(default = "d_fmax")]
    pub f_max_n: f64,
    #[serde(default = "d_kf")]
    pub k_f: f64,
    #[serde(default)]
    pub initial_position_m: [f64; 3],
    #[serde(default)]
    pub initial_yaw_deg: f64,
    /// The paper's ball-joint rig: roll and pitch limited to ±this many degrees.
    pub rig_limit_deg: Option<f64>,
    #[serde(default)]
    pub realistic: RealisticConfig,
    #[serde(default)]
    pub disturbance: Vec<Sinusoid>,
    #[serde(default)]
    pub bump: Vec<Bump>,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            profile: d_profile(),
            substeps: d_substeps(),
            mass_kg: d_mass(),
            gravity_m_s2: d_g(),
            drag: d_drag(),
            inertia_kg_m2: d_inertia(),
            arm_m: d_arm(),
            yaw_moment_m: d_c(),
            f_max_n: d_fmax(),
            k_f: d_kf(),
            initial_position_m: [0.0; 3],
            initial_yaw_deg: 0.0,
            rig_limit_deg: None,
            realistic: RealisticConfig::default(),
            disturbance: Vec::new(),
            bump: Vec::new(),
        }
    }
}

/// How the `realistic` profile departs from the nominal model.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealisticConfig {
    /// Truth J = inertia_kg_m2 × this (the controllers never see J).
    #[serde(default = "d_inertia_scale")]
    pub inertia_scale: [f64; 3],
    /// Truth K1..K6 = drag × this.
    #[serde(default = "d_drag_scale")]
    pub drag_scale: [f64; 6],
    /// First-order motor lag time constant, s.
    #[serde(default = "d_motor_tau")]
    pub motor_tau_s: f64,
}

impl Default for RealisticConfig {
    fn default() -> Self {
        Self { inertia_scale: d_inertia_scale(), drag_scale: d_drag_scale(), motor_tau_s: d_motor_tau() }
    }
}

/// One term of d(t) (Assumption 1: C², here C^∞): amplitude·sin(2π f t + phase).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sinusoid {
    pub axis: Axis,
    pub amplitude_nm: f64,
    pub freq_hz: f64,
    #[serde(default)]
    pub phase_rad: f64,
}

/// A Case 3 "hand bump": a smooth (sin²) upward force pulse on one motor.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    /// Motor number 1..4 (eq. 2).
    pub motor: u32,
    pub start_s: f64,
    pub duration_s: f64,
    pub force_n: f64,
}

/// The emulated IMU (Xsens MTi-like); active on the `realistic` profile only.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    #[serde(default = "d_att_noise")]
    pub attitude_noise_deg: f64,
    #[serde(default = "d_rate_noise")]
    pub rate_noise_deg_s: f64,
    /// Each axis's constant bias is drawn once from N(0, σ) with the seed.
    #[serde(default = "d_att_bias")]
    pub attitude_bias_sigma_deg: f64,
    #[serde(default = "d_rate_bias")]
    pub rate_bias_sigma_deg_s: f64,
    #[serde(default = "d_seed")]
    pub seed: u64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            attitude_noise_deg: d_att_noise(),
            rate_noise_deg_s: d_rate_noise(),
            attitude_bias_sigma_deg: d_att_bias(),
            rate_bias_sigma_deg_s: d_rate_bias(),
            seed: d_seed(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceConfig {
    pub kind: ReferenceKind,
    /// Horizontal start point of the path (the circle and figure-eight pass through it).
    #[serde(default)]
    pub start_m: [f64; 2],
    #[serde(default)]
    pub yaw_deg: f64,
    #[serde(default)]
    pub lift: LiftConfig,
    /// `hold`: the horizontal point to hold (default: start_m).
    pub hold_m: Option<[f64; 2]>,
    pub step: Option<StepRef>,
    pub circle: Option<CircleRef>,
    pub figure8: Option<Figure8Ref>,
}

/// z_d: a smooth step from `from_m` to `to_m`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiftConfig {
    #[serde(default)]
    pub from_m: f64,
    #[serde(default = "d_lift_to")]
    pub to_m: f64,
    #[serde(default)]
    pub start_s: f64,
    #[serde(default = "d_lift_dur")]
    pub duration_s: f64,
}

impl Default for LiftConfig {
    fn default() -> Self {
        Self { from_m: 0.0, to_m: d_lift_to(), start_s: 0.0, duration_s: d_lift_dur() }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRef {
    pub to_m: [f64; 2],
    pub start_s: f64,
    pub duration_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleRef {
    pub radius_m: f64,
    pub period_s: f64,
    /// Tracking starts here (the paper: after ~10 s of initialisation).
    pub start_s: f64,
    /// The phase rate ramps smoothly from 0 to 2π/period over this long.
    pub ramp_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Figure8Ref {
    /// Half-width in x; the lobes are half as tall in y.
    pub size_m: f64,
    pub period_s: f64,
    pub start_s: f64,
    pub ramp_s: f64,
}

/// The I&I outer-loop gains (paper Section V), per axis x, y, z.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IiGains {
    #[serde(default = "d_alpha")]
    pub alpha: [f64; 3],
    #[serde(default = "d_kchi")]
    pub k_chi: [f64; 3],
    #[serde(default = "d_eps")]
    pub epsilon: [f64; 3],
    #[serde(default = "d_gamma")]
    pub gamma: [f64; 3],
    #[serde(default)]
    pub s_hat0: [f64; 3],
    #[serde(default = "d_beta")]
    pub beta: BetaForm,
}

impl Default for IiGains {
    fn default() -> Self {
        Self { alpha: d_alpha(), k_chi: d_kchi(), epsilon: d_eps(), gamma: d_gamma(), s_hat0: [0.0; 3], beta: d_beta() }
    }
}

/// The RISE inner-loop gains (paper Section V), per axis φ, θ, ψ, and the command
/// filter that gives η_d and η̇_d.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RiseGains {
    /// λ of r2 = ṙ1 + λ r1 (eq. 30).
    #[serde(default = "d_lambda")]
    pub lambda: [f64; 3],
    /// Λ of r3 = ṙ2 + Λ r2 (eq. 30).
    #[serde(default = "d_big_lambda")]
    pub big_lambda: [f64; 3],
    #[serde(default = "d_kr")]
    pub k_r: [f64; 3],
    /// Γ of the sgn term (eq. 35).
    #[serde(default = "d_big_gamma")]
    pub big_gamma: [f64; 3],
    /// Natural frequency of the second-order command filter on η_d, rad/s.
    #[serde(default = "d_filter_omega")]
    pub filter_omega_rad_s: f64,
    #[serde(default = "d_filter_zeta")]
    pub filter_zeta: f64,
}

impl Default for RiseGains {
    fn default() -> Self {
        Self {
            lambda: d_lambda(),
            big_lambda: d_big_lambda(),
            k_r: d_kr(),
            big_gamma: d_big_gamma(),
            filter_omega_rad_s: d_filter_omega(),
            filter_zeta: d_filter_zeta(),
        }
    }
}

/// Case 2's PD gains; each defaults to the P and D parts of the laws above
/// (DESIGN §1): k_p = k_χ α + ε, k_d = k_χ + α, k_pη = (k_r+1) λ, k_dη = k_r + 1.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    pub k_p: Option<[f64; 3]>,
    pub k_d: Option<[f64; 3]>,
    pub k_p_eta: Option<[f64; 3]>,
    pub k_d_eta: Option<[f64; 3]>,
}

/// Resolved PD gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdResolved {
    pub k_p: [f64; 3],
    pub k_d: [f64; 3],
    pub k_p_eta: [f64; 3],
    pub k_d_eta: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    pub pos_err_max_m: Option<[f64; 3]>,
    pub att_err_max_deg: Option<[f64; 3]>,
    /// Case 3 bounds (need a [case3] table).
    pub rise_time_max_s: Option<f64>,
    pub overshoot_max_pct: Option<f64>,
    pub hover_band_max_m: Option<f64>,
    pub recovery_max_s: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case3Config {
    /// The hover band, m (the paper: ±5 cm).
    #[serde(default = "d_band")]
    pub band_m: f64,
}

fn d_dt() -> f64 { 0.002 }
fn d_mode() -> Mode { Mode::Lockstep }
fn d_mass() -> f64 { 1.0 }
fn d_g() -> f64 { 9.8 }
fn d_fmax() -> f64 { 8.0 }
// Hover (2.45 N a motor) at ≈ 520 rad/s (≈ 5000 rpm), typical of an X450 frame.
fn d_kf() -> f64 { 9.0e-6 }
fn d_profile() -> Profile { Profile::Realistic }
fn d_substeps() -> u32 { 4 }
fn d_drag() -> [f64; 6] { [0.01, 0.01, 0.01, 0.012, 0.012, 0.012] }
fn d_inertia() -> [f64; 3] { [0.015, 0.015, 0.026] }
fn d_arm() -> f64 { 0.225 }
fn d_c() -> f64 { 0.016 }
fn d_inertia_scale() -> [f64; 3] { [1.1, 1.1, 1.1] }
fn d_drag_scale() -> [f64; 6] { [1.3; 6] }
fn d_motor_tau() -> f64 { 0.02 }
fn d_att_noise() -> f64 { 0.1 }
fn d_rate_noise() -> f64 { 0.2 }
fn d_att_bias() -> f64 { 0.02 }
fn d_rate_bias() -> f64 { 0.05 }
fn d_seed() -> u64 { 1 }
fn d_lift_to() -> f64 { 1.0 }
fn d_lift_dur() -> f64 { 5.0 }
fn d_alpha() -> [f64; 3] { [0.75, 0.75, 0.75] }
fn d_kchi() -> [f64; 3] { [0.8, 0.8, 0.6] }
fn d_eps() -> [f64; 3] { [0.5, 0.5, 0.5] }
fn d_gamma() -> [f64; 3] { [2.0, 2.0, 8.0] }
fn d_beta() -> BetaForm { BetaForm::Paper }
fn d_lambda() -> [f64; 3] { [1.5, 1.5, 2.0] }
fn d_big_lambda() -> [f64; 3] { [0.08, 0.08, 0.1] }
fn d_kr() -> [f64; 3] { [6.0, 6.0, 4.0] }
fn d_big_gamma() -> [f64; 3] { [1.0, 1.0, 1.5] }
fn d_filter_omega() -> f64 { 40.0 }
fn d_filter_zeta() -> f64 { 1.0 }
fn d_band() -> f64 { 0.05 }

// ---------------------------------------------------------------------------
// Loading and validation
// ---------------------------------------------------------------------------

impl Config {
    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let src = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            line: None,
            field: None,
            message: format!("cannot read the config: {e}"),
        })?;
        Self::parse(&src, path)
    }

    /// Parse and validate TOML text; `file` only names it in errors.
    pub fn parse(src: &str, file: &Path) -> Result<Config, ConfigError> {
        let locator = Locator::new(src);
        let cfg: Config = toml::from_str(src).map_err(|e| {
            let span = e.span();
            let line = span.as_ref().map(|s| line_of(src, s.start));
            let mut field = span.as_ref().and_then(|s| locator.path_at(s.start));
            let msg = e.message().trim().to_string();
            // serde names missing/unknown fields in the message; add them to the path.
            if let Some(name) = backticked(&msg) {
                if msg.starts_with("missing field") || msg.starts_with("unknown field") {
                    field = Some(match field {
                        Some(p) if !p.ends_with(name) && msg.starts_with("missing") => format!("{p}.{name}"),
                        Some(p) if msg.starts_with("unknown") => p,
                        _ => name.to_string(),
                    });
                }
            }
            ConfigError { file: file.to_path_buf(), line, field, message: msg }
        })?;
        let mut v = Validator { file, locator: &locator, src, first: None };
        cfg.validate(&mut v);
        match v.first {
            Some(e) => Err(e),
            None => Ok(cfg),
        }
    }

    pub fn dt_ns(&self) -> u64 {
        (self.run.dt_s * 1e9).round() as u64
    }

    pub fn steps(&self) -> u64 {
        (self.run.duration_s / self.run.dt_s).round() as u64
    }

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

    fn validate(&self, v: &mut Validator) {
        let r = &self.run;
        v.pos("run.dt_s", r.dt_s);
        let dt_ns = r.dt_s * 1e9;
        v.check("run.dt_s", (dt_ns - dt_ns.round()).abs() < 1e-6, "must be a whole number of nanoseconds");
        v.pos("run.duration_s", r.duration_s);
        v.check("run.window_start_s", r.window_start_s >= 0.0 && r.window_start_s < r.duration_s,
            &format!("must lie in [0, run.duration_s = {})", r.duration_s));
        v.check("scenario", !self.scenario.trim().is_empty(), "must not be empty");

        let ve = &self.vehicle;
        v.pos("vehicle.mass_kg", ve.mass_kg);
        v.pos("vehicle.gravity_m_s2", ve.gravity_m_s2);
        v.pos("vehicle.k_f", ve.k_f);
        v.check("vehicle.f_min_n", ve.f_min_n >= 0.0 && ve.f_min_n.is_finite(), "must be ≥ 0");
        v.check("vehicle.f_max_n", ve.f_max_n > ve.f_min_n && ve.f_max_n.is_finite(), "must be > vehicle.f_min_n");
        v.check("vehicle.f_max_n", 4.0 * ve.f_max_n > ve.mass_kg * ve.gravity_m_s2,
            "four motors at f_max cannot lift the vehicle");

        let p = &self.plant;
        v.check("plant.substeps", (1..=1000).contains(&p.substeps), "must be in 1..=1000");
        v.pos("plant.mass_kg", p.mass_kg);
        v.pos("plant.gravity_m_s2", p.gravity_m_s2);
        v.nonneg_arr("plant.drag", &p.drag);
        v.pos_arr("plant.inertia_kg_m2", &p.inertia_kg_m2);
        v.pos("plant.arm_m", p.arm_m);
        v.pos("plant.yaw_moment_m", p.yaw_moment_m);
        v.pos("plant.f_max_n", p.f_max_n);
        v.pos("plant.k_f", p.k_f);
        v.finite_arr("plant.initial_position_m", &p.initial_position_m);
        v.check("plant.initial_position_m[2]", p.initial_position_m[2] >= 0.0, "must be ≥ 0 (the ground is z = 0)");
        v.finite("plant.initial_yaw_deg", p.initial_yaw_deg);
        if let Some(l) = p.rig_limit_deg {
            v.check("plant.rig_limit_deg", l > 0.0 && l < 90.0, "must be in (0, 90)");
        }
        v.pos_arr("plant.realistic.inertia_scale", &p.realistic.inertia_scale);
        v.nonneg_arr("plant.realistic.drag_scale", &p.realistic.drag_scale);
        v.check("plant.realistic.motor_tau_s", p.realistic.motor_tau_s >= 0.0 && p.realistic.motor_tau_s < 1.0,
            "must be in [0, 1) s");
        for (i, d) in p.disturbance.iter().enumerate() {
            v.finite(&format!("plant.disturbance[{i}].amplitude_nm"), d.amplitude_nm);
            v.check(&format!("plant.disturbance[{i}].freq_hz"), d.freq_hz >= 0.0 && d.freq_hz < 0.5 / r.dt_s,
                "must be in [0, Nyquist)");
            v.finite(&format!("plant.disturbance[{i}].phase_rad"), d.phase_rad);
        }
        for (i, b) in p.bump.iter().enumerate() {
            v.check(&format!("plant.bump[{i}].motor"), (1..=4).contains(&b.motor), "must be 1, 2, 3 or 4");
            v.check(&format!("plant.bump[{i}].start_s"), b.start_s >= 0.0 && b.start_s.is_finite(), "must be ≥ 0");
            v.pos(&format!("plant.bump[{i}].duration_s"), b.duration_s);
            v.finite(&format!("plant.bump[{i}].force_n"), b.force_n);
        }

        let imu = &self.imu;
        v.nonneg("imu.attitude_noise_deg", imu.attitude_noise_deg);
        v.nonneg("imu.rate_noise_deg_s", imu.rate_noise_deg_s);
        v.nonneg("imu.attitude_bias_sigma_deg", imu.attitude_bias_sigma_deg);
        v.nonneg("imu.rate_bias_sigma_deg_s", imu.rate_bias_sigma_deg_s);

        let rf = &self.reference;
        v.finite_arr("reference.start_m", &rf.start_m);
        v.finite("reference.yaw_deg", rf.yaw_deg);
        v.check("reference.lift.to_m", rf.lift.to_m >= 0.0 && rf.lift.to_m.is_finite(), "must be ≥ 0");
        v.check("reference.lift.from_m", rf.lift.from_m >= 0.0 && rf.lift.from_m.is_finite(), "must be ≥ 0");
        v.nonneg("reference.lift.start_s", rf.lift.start_s);
        v.pos("reference.lift.duration_s", rf.lift.duration_s);
        match rf.kind {
            ReferenceKind::Hold => {
                if let Some(h) = rf.hold_m {
                    v.finite_arr("reference.hold_m", &h);
                }
            }
            ReferenceKind::Step => match &rf.step {
                None => v.fail("reference.step", "kind = \"step\" needs a [reference.step] table"),
                Some(s) => {
                    v.finite_arr("reference.step.to_m", &s.to_m);
                    v.nonneg("reference.step.start_s", s.start_s);
                    v.pos("reference.step.duration_s", s.duration_s);
                }
            },
            ReferenceKind::Circle => match &rf.circle {
                None => v.fail("reference.circle", "kind = \"circle\" needs a [reference.circle] table"),
                Some(c) => {
                    v.pos("reference.circle.radius_m", c.radius_m);
                    v.pos("reference.circle.period_s", c.period_s);
                    v.nonneg("reference.circle.start_s", c.start_s);
                    v.pos("reference.circle.ramp_s", c.ramp_s);
                }
            },
            ReferenceKind::Figure8 => match &rf.figure8 {
                None => v.fail("reference.figure8", "kind = \"figure8\" needs a [reference.figure8] table"),
                Some(c) => {
                    v.pos("reference.figure8.size_m", c.size_m);
                    v.pos("reference.figure8.period_s", c.period_s);
                    v.nonneg("reference.figure8.start_s", c.start_s);
                    v.pos("reference.figure8.ramp_s", c.ramp_s);
                }
            },
        }

        let g = &self.position;
        v.pos_arr("position.alpha", &g.alpha);
        v.pos_arr("position.k_chi", &g.k_chi);
        v.pos_arr("position.epsilon", &g.epsilon);
        v.pos_arr("position.gamma", &g.gamma);
        v.finite_arr("position.s_hat0", &g.s_hat0);

        let a = &self.attitude;
        v.pos_arr("attitude.lambda", &a.lambda);
        v.pos_arr("attitude.big_lambda", &a.big_lambda);
        v.pos_arr("attitude.k_r", &a.k_r);
        v.pos_arr("attitude.big_gamma", &a.big_gamma);
        v.pos("attitude.filter_omega_rad_s", a.filter_omega_rad_s);
        v.check("attitude.filter_omega_rad_s", a.filter_omega_rad_s * r.dt_s < 0.5,
            "must be well below the tick rate (ω·dt < 0.5)");
        v.pos("attitude.filter_zeta", a.filter_zeta);

        for (name, k) in [("pd.k_p", self.pd.k_p), ("pd.k_d", self.pd.k_d), ("pd.k_p_eta", self.pd.k_p_eta),
            ("pd.k_d_eta", self.pd.k_d_eta)] {
            if let Some(k) = k {
                v.pos_arr(name, &k);
            }
        }
        if let Some(b) = &self.bounds {
            if let Some(x) = &b.pos_err_max_m {
                v.pos_arr("bounds.pos_err_max_m", x);
            }
            if let Some(x) = &b.att_err_max_deg {
                v.pos_arr("bounds.att_err_max_deg", x);
            }
            for (name, x) in [("bounds.rise_time_max_s", b.rise_time_max_s), ("bounds.overshoot_max_pct", b.overshoot_max_pct),
                ("bounds.hover_band_max_m", b.hover_band_max_m), ("bounds.recovery_max_s", b.recovery_max_s)] {
                if let Some(x) = x {
                    v.nonneg(name, x);
                    v.check(name, self.case3.is_some(), "case-3 bounds need a [case3] table");
                }
            }
        }
        for name in ["plant", "rig", "position", "attitude", "logger"] {
            let ss = self.sched.of(name);
            if let CpuSel::Name(n) = &ss.cpu {
                v.check(&format!("sched.{name}.cpu"), n == "auto", "must be a CPU index or \"auto\"");
            }
            if let Some(p) = ss.priority {
                v.check(&format!("sched.{name}.priority"), (1..=99).contains(&p), "must be a SCHED_FIFO priority in 1..=99");
            }
        }
        v.check("sched.prefault_stack_kib", self.sched.prefault_stack_kib <= 512, "must be ≤ 512");
        if let Some(c) = &self.case3 {
            v.pos("case3.band_m", c.band_m);
            v.check("case3", rf.kind == ReferenceKind::Hold, "case-3 metrics need reference.kind = \"hold\"");
        }
    }
}

struct Validator<'a> {
    file: &'a Path,
    locator: &'a Locator,
    src: &'a str,
    first: Option<ConfigError>,
}

impl Validator<'_> {
    fn fail(&mut self, field: &str, msg: &str) {
        if self.first.is_some() {
            return;
        }
        let line = self.locator.line_of_path(field, self.src);
        self.first = Some(ConfigError {
            file: self.file.to_path_buf(),
            line,
            field: Some(field.to_string()),
            message: msg.to_string(),
        });
    }
    fn check(&mut self, field: &str, ok: bool, msg: &str) {
        if !ok {
            self.fail(field, msg);
        }
    }
    fn pos(&mut self, field: &str, x: f64) {
        self.check(field, x > 0.0 && x.is_finite(), &format!("must be > 0 (got {x})"));
    }
    fn nonneg(&mut self, field: &str, x: f64) {
        self.check(field, x >= 0.0 && x.is_finite(), &format!("must be ≥ 0 (got {x})"));
    }
    fn finite(&mut self, field: &str, x: f64) {
        self.check(field, x.is_finite(), &format!("must be finite (got {x})"));
    }
    fn pos_arr(&mut self, field: &str, xs: &[f64]) {
        for (i, &x) in xs.iter().enumerate() {
            self.pos(&format!("{field}[{i}]"), x);
        }
    }
    fn nonneg_arr(&mut self, field: &str, xs: &[f64]) {
        for (i, &x) in xs.iter().enumerate() {
            self.nonneg(&format!("{field}[{i}]"), x);
        }
    }
    fn finite_arr(&mut self, field: &str, xs: &[f64]) {
        for (i, &x) in xs.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), x);
        }
    }
}

// ---------------------------------------------------------------------------
// Locating fields in the source
// ---------------------------------------------------------------------------

fn line_of(src: &str, offset: usize) -> usize {
    src.as_bytes()[..offset.min(src.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

fn backticked(msg: &str) -> Option<&str> {
    let a = msg.find('`')?;
    let b = msg[a + 1..].find('`')?;
    Some(&msg[a + 1..a + 1 + b])
}

/// Every key and array element of the document with its byte span, by dotted path.
struct Locator {
    entries: Vec<(String, std::ops::Range<usize>)>,
}

impl Locator {
    fn new(src: &str) -> Self {
        let mut entries = Vec::new();
        if let Ok(doc) = toml_edit::Document::parse(src.to_string()) {
            walk_table(doc.as_table(), "", &mut entries);
        }
        Self { entries }
    }

    /// The innermost field whose span holds `offset`.
    fn path_at(&self, offset: usize) -> Option<String> {
        self.entries
            .iter()
            .filter(|(_, s)| s.start <= offset && offset < s.end.max(s.start + 1))
            .min_by_key(|(_, s)| s.end - s.start)
            .map(|(p, _)| p.clone())
    }

    /// Line of `path`, or of its nearest present ancestor (a defaulted field has no
    /// line of its own; its table does, if written).
    fn line_of_path(&self, path: &str, src: &str) -> Option<usize> {
        let mut p = path.to_string();
        loop {
            if let Some((_, s)) = self.entries.iter().find(|(q, _)| *q == p) {
                return Some(line_of(src, s.start));
            }
            match p.rfind(['.', '[']) {
                Some(i) => p.truncate(i),
                None => return None,
            }
        }
    }
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") }
}

fn walk_table(t: &toml_edit::Table, prefix: &str, out: &mut Vec<(String, std::ops::Range<usize>)>) {
    for (k, item) in t.iter() {
        let path = join(prefix, k);
        let key_span = t.key(k).and_then(|key| key.span());
        walk_item(item, &path, key_span, out);
    }
}

fn walk_item(
    item: &toml_edit::Item,
    path: &str,
    key_span: Option<std::ops::Range<usize>>,
    out: &mut Vec<(String, std::ops::Range<usize>)>,
) {
    match item {
        toml_edit::Item::Table(t) => {
            if let Some(s) = t.span().or(key_span) {
                out.push((path.to_string(), s));
            }
            walk_table(t, path, out);
        }
        toml_edit::Item::ArrayOfTables(a) => {
            for (i, t) in a.iter().enumerate() {
                let p = format!("{path}[{i}]");
                if let Some(s) = t.span() {
                    out.push((p.clone(), s));
                }
                walk_table(t, &p, out);
            }
        }
        toml_edit::Item::Value(v) => {
            // Key through value: an error on either names this field.
            match (key_span, v.span()) {
                (Some(k), Some(s)) => out.push((path.to_string(), k.start..s.end)),
                (None, Some(s)) | (Some(s), None) => out.push((path.to_string(), s)),
                (None, None) => {}
            }
            walk_value(v, path, out);
        }
        toml_edit::Item::None => {}
    }
}

fn walk_value(v: &toml_edit::Value, path: &str, out: &mut Vec<(String, std::ops::Range<usize>)>) {
    match v {
        toml_edit::Value::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                let p = format!("{path}[{i}]");
                if let Some(s) = e.span() {
                    out.push((p.clone(), s));
                }
                walk_value(e, &p, out);
            }
        }
        toml_edit::Value::InlineTable(t) => {
            for (k, e) in t.iter() {
                let p = join(path, k);
                let ks = t.key(k).and_then(|key| key.span());
                match (ks, e.span()) {
                    (Some(a), Some(b)) => out.push((p.clone(), a.start..b.end)),
                    (_, Some(b)) => out.push((p.clone(), b)),
                    _ => {}
                }
                walk_value(e, &p, out);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = r#"
scenario = "t"
controller = "rise_ii"
[run]
duration_s = 10.0
window_start_s = 1.0
[reference]
kind = "hold"
"#;

    fn err(src: &str) -> ConfigError {
        Config::parse(src, Path::new("t.toml")).expect_err("should fail")
    }

    #[test]
    fn minimal_config_takes_design_defaults() {
        let c = Config::parse(MIN, Path::new("t.toml")).unwrap();
        assert_eq!(c.plant.inertia_kg_m2, [0.015, 0.015, 0.026]);
        assert_eq!(c.attitude.k_r, [6.0, 6.0, 4.0]);
        assert_eq!(c.position.gamma, [2.0, 2.0, 8.0]);
        assert_eq!(c.steps(), 5000);
        assert_eq!(c.dt_ns(), 2_000_000);
        let pd = c.pd_resolved();
        assert!((pd.k_p[0] - (0.8 * 0.75 + 0.5)).abs() < 1e-12);
        assert!((pd.k_d_eta[2] - 5.0).abs() < 1e-12);
    }

    #[test]
    fn negative_gain_names_line_and_field() {
        let src = format!("{MIN}[attitude]\nk_r = [6.0, -1.0, 4.0]\n");
        let e = err(&src);
        assert_eq!(e.field.as_deref(), Some("attitude.k_r[1]"));
        assert_eq!(e.line, Some(10));
        assert!(e.to_string().starts_with("t.toml:10: field `attitude.k_r[1]`"), "{e}");
    }

    #[test]
    fn wrong_type_names_line_and_field() {
        let src = MIN.replace("duration_s = 10.0", "duration_s = \"ten\"");
        let e = err(&src);
        assert_eq!(e.field.as_deref(), Some("run.duration_s"), "{e}");
        assert_eq!(e.line, Some(5));
    }

    #[test]
    fn unknown_key_names_line_and_field() {
        let src = format!("{MIN}[plant]\nmass_kgg = 1.0\n");
        let e = err(&src);
        assert_eq!(e.line, Some(10), "{e}");
        assert!(e.field.as_deref().unwrap().contains("mass_kgg"), "{e}");
        assert!(e.message.contains("unknown field"), "{e}");
    }

    #[test]
    fn bad_enum_value_is_rejected() {
        let src = MIN.replace("\"hold\"", "\"spiral\"");
        let e = err(&src);
        assert_eq!(e.field.as_deref(), Some("reference.kind"), "{e}");
        assert_eq!(e.line, Some(8));
    }

    #[test]
    fn missing_reference_table_is_rejected() {
        let src = MIN.replace("\"hold\"", "\"circle\"");
        let e = err(&src);
        assert_eq!(e.field.as_deref(), Some("reference.circle"), "{e}");
    }

    #[test]
    fn missing_required_field_is_named() {
        let src = MIN.replace("window_start_s = 1.0\n", "");
        let e = err(&src);
        assert!(e.field.as_deref().unwrap().ends_with("window_start_s"), "{e}");
    }
}
