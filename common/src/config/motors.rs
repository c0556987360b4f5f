//! `[motors]`: where the attitude loop's motor commands go, and how the motors arm.
//! Absent, everything flies as it always has: the emulated plant reads ctrl/actuator,
//! armed from the start.

use super::validate::Validator;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Where the motor commands go.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotorOutput {
    /// ctrl/actuator only: the emulated plant (or rig) is the motors.
    Emulated,
    /// ESC pulses on Linux sysfs PWM channels, as well as ctrl/actuator.
    SysfsPwm,
}

impl MotorOutput {
    pub fn as_str(&self) -> &'static str {
        match self {
            MotorOutput::Emulated => "emulated",
            MotorOutput::SysfsPwm => "sysfs_pwm",
        }
    }
}

impl fmt::Display for MotorOutput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How the motors arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmingMode {
    /// Armed by the config at tick 0, without preflight checks: the emulator only
    /// (what every paper scenario flies).
    AtStart,
    /// Disarmed at start; `kestrel arm` arms once every preflight check passes.
    Command,
}

impl ArmingMode {
    pub fn as_str(&self) -> &'static str {
        match self {
            ArmingMode::AtStart => "at_start",
            ArmingMode::Command => "command",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorsConfig {
    /// `emulated` (default) or `sysfs_pwm`.
    #[serde(default = "d_output")]
    pub output: MotorOutput,
    /// `at_start` (default with the emulated output) or `command` (required with
    /// `sysfs_pwm`: real motors never spin on a config flag).
    pub arming: Option<ArmingMode>,
    /// Arming is refused while roll or pitch exceeds this, deg (default 10).
    #[serde(default = "d_tilt")]
    pub arm_max_tilt_deg: f64,
    /// The PWM class directory (default /sys/class/pwm).
    #[serde(default = "d_root")]
    pub pwm_root: String,
    /// The N of /sys/class/pwm/pwmchipN (default 0).
    #[serde(default)]
    pub pwm_chip: u32,
    /// The channel of motor 1..4, in the order of eq. (2)'s f1..f4 (default [0, 1, 2, 3]).
    #[serde(default = "d_channels")]
    pub pwm_channels: [u32; 4],
    /// PWM period, ns (default 2 500 000: 400 Hz, what most ESCs take).
    #[serde(default = "d_period")]
    pub pwm_period_ns: u32,
    /// The pulse of a stopped motor (and the ESC's idle), µs (default 1000).
    #[serde(default = "d_pmin")]
    pub pulse_min_us: u16,
    /// The pulse of full speed, √(f_max / k_f), µs (default 2000).
    #[serde(default = "d_pmax")]
    pub pulse_max_us: u16,
}

impl Default for MotorsConfig {
    fn default() -> Self {
        Self {
            output: d_output(),
            arming: None,
            arm_max_tilt_deg: d_tilt(),
            pwm_root: d_root(),
            pwm_chip: 0,
            pwm_channels: d_channels(),
            pwm_period_ns: d_period(),
            pulse_min_us: d_pmin(),
            pulse_max_us: d_pmax(),
        }
    }
}

fn d_output() -> MotorOutput { MotorOutput::Emulated }
fn d_tilt() -> f64 { 10.0 }
fn d_root() -> String { "/sys/class/pwm".into() }
fn d_channels() -> [u32; 4] { [0, 1, 2, 3] }
fn d_period() -> u32 { 2_500_000 }
fn d_pmin() -> u16 { 1000 }
fn d_pmax() -> u16 { 2000 }

impl MotorsConfig {
    /// The arming in effect: as set, else `at_start` for the emulated output.
    pub fn arming(&self) -> ArmingMode {
        self.arming.unwrap_or(match self.output {
            MotorOutput::Emulated => ArmingMode::AtStart,
            MotorOutput::SysfsPwm => ArmingMode::Command,
        })
    }

    /// What a timing mode rules out: real motors and arming by command need real
    /// time. The field and the message, or None.
    pub fn mode_conflict(&self, lockstep: bool) -> Option<(&'static str, &'static str)> {
        if lockstep && self.output == MotorOutput::SysfsPwm {
            return Some(("motors.output", "motors.output = \"sysfs_pwm\" drives real motors in real time: set run.mode = \"realtime\""));
        }
        if lockstep && self.arming() == ArmingMode::Command {
            return Some(("motors.arming", "arming by command waits for a person: set run.mode = \"realtime\" (lockstep flies on its own)"));
        }
        None
    }

    /// `lockstep`: the timing mode to check the stage against, None when the caller
    /// checks it (see `Config::load_in_mode`).
    pub(super) fn validate(&self, v: &mut Validator, lockstep: Option<bool>) {
        v.check(
            "motors.arm_max_tilt_deg",
            self.arm_max_tilt_deg.is_finite() && (0.0..=90.0).contains(&self.arm_max_tilt_deg),
            &format!("must be in 0..=90 deg (got {})", self.arm_max_tilt_deg),
        );
        if self.output == MotorOutput::SysfsPwm && self.arming == Some(ArmingMode::AtStart) {
            v.fail("motors.arming", "real motors (motors.output = \"sysfs_pwm\") arm only by command: set motors.arming = \"command\"");
        }
        if let Some((field, msg)) = lockstep.and_then(|l| self.mode_conflict(l)) {
            v.fail(field, msg);
        }
        v.check("motors.pwm_root", !self.pwm_root.trim().is_empty(), "must not be empty");
        let mut ch = self.pwm_channels;
        ch.sort_unstable();
        v.check("motors.pwm_channels", ch.windows(2).all(|w| w[0] != w[1]), "four different channels");
        v.check(
            "motors.pulse_max_us",
            self.pulse_min_us < self.pulse_max_us,
            &format!("must exceed motors.pulse_min_us = {} µs (got {})", self.pulse_min_us, self.pulse_max_us),
        );
        v.check(
            "motors.pwm_period_ns",
            u64::from(self.pwm_period_ns) >= u64::from(self.pulse_max_us) * 1000,
            &format!("must be at least motors.pulse_max_us = {} µs (got {} ns)", self.pulse_max_us, self.pwm_period_ns),
        );
    }
}
