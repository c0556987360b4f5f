//! `[plant]`: the emulator's truth — eq. (1)'s parameters, the motors, the start
//! state, the rig, and what the `realistic` profile, d(t) and Case 3's bumps add.

use super::validate::Validator;
use super::vehicle::{d_arm, d_c, d_fmax, d_g, d_inertia, d_kf, d_mass};
use super::wind::WindConfig;
use serde::{Deserialize, Serialize};
use std::fmt;

/// How far the emulator departs from the paper's model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Eq. (1) exactly, exact sensing, ideal motors.
    Ideal,
    /// IMU noise and bias, motor lag, truth parameters the controllers don't know.
    Realistic,
}

impl Profile {
    /// The TOML spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Profile::Ideal => "ideal",
            Profile::Realistic => "realistic",
        }
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the plant service integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantMode {
    /// All of eq. (1): translation and rotation.
    Emulated,
    /// The paper's testbed: only the translation of eq. (1), driven by the measured
    /// attitude (imu/sample from a real MTi on a ball-joint rig) and the commanded thrust.
    Hils,
}

impl PlantMode {
    /// The TOML spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            PlantMode::Emulated => "emulated",
            PlantMode::Hils => "hils",
        }
    }
}

/// An attitude axis of eq. (1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// φ.
    Roll,
    /// θ.
    Pitch,
    /// ψ.
    Yaw,
}

impl Axis {
    /// Index into (φ, θ, ψ).
    pub fn index(&self) -> usize {
        match self {
            Axis::Roll => 0,
            Axis::Pitch => 1,
            Axis::Yaw => 2,
        }
    }
}

/// The truth the emulator integrates; the controllers never read it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// `emulated` (default: all of eq. (1)) or `hils` (translation only, from the
    /// measured attitude); see [`PlantMode`].
    #[serde(default = "d_mode")]
    pub mode: PlantMode,
    /// `ideal` or `realistic` (default realistic); see [`Profile`].
    #[serde(default = "d_profile")]
    pub profile: Profile,
    /// RK4 substeps per tick, 1..=1000 (default 4).
    #[serde(default = "d_substeps")]
    pub substeps: u32,
    /// Truth mass m, kg (default 1.0).
    #[serde(default = "d_mass")]
    pub mass_kg: f64,
    /// Truth gravity g, m/s² (default 9.8).
    #[serde(default = "d_g")]
    pub gravity_m_s2: f64,
    /// Drag K1..K6 of eq. (1): x, y, z, then φ, θ, ψ (default [0.01 ×3, 0.012 ×3]).
    #[serde(default = "d_drag")]
    pub drag: [f64; 6],
    /// Inertia J1..J3 of eq. (1), kg·m² (default [0.015, 0.015, 0.026]).
    #[serde(default = "d_inertia")]
    pub inertia_kg_m2: [f64; 3],
    /// Arm length l of eq. (1), m (default 0.225).
    #[serde(default = "d_arm")]
    pub arm_m: f64,
    /// c of eq. (1), the rotor force-to-yaw-moment factor, m (default 0.016).
    #[serde(default = "d_c")]
    pub yaw_moment_m: f64,
    /// Truth motor saturation: commanded lifts clamp to [0, this], N (default 8.0).
    #[serde(default = "d_fmax")]
    pub f_max_n: f64,
    /// Truth lift coefficient, f = k_f ω², N·s²/rad² (default 9.0e-6); the plant
    /// integrates lifts in N, so it does not enter eq. (1).
    #[serde(default = "d_kf")]
    pub k_f: f64,
    /// Start position ξ(0), m; z ≥ 0, the ground (default [0, 0, 0]).
    #[serde(default)]
    pub initial_position_m: [f64; 3],
    /// Start yaw ψ(0), deg (default 0).
    #[serde(default)]
    pub initial_yaw_deg: f64,
    /// The paper's ball-joint rig: roll and pitch limited to ±this, deg, in (0, 90)
    /// (default: absent, free flight).
    pub rig_limit_deg: Option<f64>,
    /// How the `realistic` profile departs from the nominal model.
    #[serde(default)]
    pub realistic: RealisticConfig,
    /// d(t) of eq. (1): a sum of sinusoids (default none).
    #[serde(default)]
    pub disturbance: Vec<Sinusoid>,
    /// Case 3's motor bumps (default none).
    #[serde(default)]
    pub bump: Vec<Bump>,
    /// Beyond the paper: wind on the translation through the drag (default: none,
    /// the paper's plant); see [`WindConfig`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wind: Option<WindConfig>,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            mode: d_mode(),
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
            wind: None,
        }
    }
}

fn d_profile() -> Profile { Profile::Realistic }
fn d_mode() -> PlantMode { PlantMode::Emulated }
fn d_substeps() -> u32 { 4 }
fn d_drag() -> [f64; 6] { [0.01, 0.01, 0.01, 0.012, 0.012, 0.012] }

/// How the `realistic` profile departs from the nominal model (ignored on `ideal`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealisticConfig {
    /// Truth J = inertia_kg_m2 × this, per axis (default [1.1, 1.1, 1.1]); the
    /// controllers never see J.
    #[serde(default = "d_inertia_scale")]
    pub inertia_scale: [f64; 3],
    /// Truth K1..K6 = drag × this (default [1.3 ×6]).
    #[serde(default = "d_drag_scale")]
    pub drag_scale: [f64; 6],
    /// First-order motor lag time constant, s, in [0, 1); 0 is no lag (default 0.02).
    #[serde(default = "d_motor_tau")]
    pub motor_tau_s: f64,
}

impl Default for RealisticConfig {
    fn default() -> Self {
        Self { inertia_scale: d_inertia_scale(), drag_scale: d_drag_scale(), motor_tau_s: d_motor_tau() }
    }
}

fn d_inertia_scale() -> [f64; 3] { [1.1, 1.1, 1.1] }
fn d_drag_scale() -> [f64; 6] { [1.3; 6] }
fn d_motor_tau() -> f64 { 0.02 }

/// One term of d(t) (Assumption 1: C², here C^∞): amplitude·sin(2π f t + phase).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sinusoid {
    /// The axis whose moment it adds to (required).
    pub axis: Axis,
    /// Amplitude, N·m (required).
    pub amplitude_nm: f64,
    /// Frequency, Hz, in [0, Nyquist of run.dt_s) (required).
    pub freq_hz: f64,
    /// Phase, rad (default 0).
    #[serde(default)]
    pub phase_rad: f64,
}

/// A Case 3 "hand bump": a smooth (sin²) upward force pulse on one motor.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    /// Motor number 1..=4, as numbered in eq. (2) (required).
    pub motor: u32,
    /// When the pulse starts, s (required).
    pub start_s: f64,
    /// How long it lasts, s (required).
    pub duration_s: f64,
    /// Peak force, N (required).
    pub force_n: f64,
}

impl PlantConfig {
    /// `dt_s` bounds the disturbance frequencies (Nyquist).
    pub(super) fn validate(&self, v: &mut Validator, dt_s: f64) {
        v.check("plant.substeps", (1..=1000).contains(&self.substeps), "must be in 1..=1000");
        v.pos("plant.mass_kg", self.mass_kg);
        v.pos("plant.gravity_m_s2", self.gravity_m_s2);
        v.nonneg_arr("plant.drag", &self.drag);
        v.pos_arr("plant.inertia_kg_m2", &self.inertia_kg_m2);
        v.pos("plant.arm_m", self.arm_m);
        v.pos("plant.yaw_moment_m", self.yaw_moment_m);
        v.pos("plant.f_max_n", self.f_max_n);
        v.pos("plant.k_f", self.k_f);
        v.finite_arr("plant.initial_position_m", &self.initial_position_m);
        v.check("plant.initial_position_m[2]", self.initial_position_m[2] >= 0.0, "must be ≥ 0 (the ground is z = 0)");
        v.finite("plant.initial_yaw_deg", self.initial_yaw_deg);
        if let Some(l) = self.rig_limit_deg {
            v.check("plant.rig_limit_deg", l > 0.0 && l < 90.0, "must be in (0, 90)");
        }
        self.realistic.validate(v);
        for (i, d) in self.disturbance.iter().enumerate() {
            d.validate(v, &format!("plant.disturbance[{i}]"), dt_s);
        }
        for (i, b) in self.bump.iter().enumerate() {
            b.validate(v, &format!("plant.bump[{i}]"));
        }
        if let Some(w) = &self.wind {
            w.validate(v);
        }
    }
}

impl RealisticConfig {
    fn validate(&self, v: &mut Validator) {
        v.pos_arr("plant.realistic.inertia_scale", &self.inertia_scale);
        v.nonneg_arr("plant.realistic.drag_scale", &self.drag_scale);
        v.check("plant.realistic.motor_tau_s", self.motor_tau_s >= 0.0 && self.motor_tau_s < 1.0,
            "must be in [0, 1) s");
    }
}

impl Sinusoid {
    fn validate(&self, v: &mut Validator, at: &str, dt_s: f64) {
        v.finite(&format!("{at}.amplitude_nm"), self.amplitude_nm);
        v.check(&format!("{at}.freq_hz"), self.freq_hz >= 0.0 && self.freq_hz < 0.5 / dt_s,
            "must be in [0, Nyquist)");
        v.finite(&format!("{at}.phase_rad"), self.phase_rad);
    }
}

impl Bump {
    fn validate(&self, v: &mut Validator, at: &str) {
        v.check(&format!("{at}.motor"), (1..=4).contains(&self.motor), "must be 1, 2, 3 or 4");
        v.check(&format!("{at}.start_s"), self.start_s >= 0.0 && self.start_s.is_finite(), "must be ≥ 0");
        v.pos(&format!("{at}.duration_s"), self.duration_s);
        v.finite(&format!("{at}.force_n"), self.force_n);
    }
}
