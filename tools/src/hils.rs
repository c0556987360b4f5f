//! `kestrel up`'s preflight for the serial IMU (`rig.backend = "xsens"`): before any
//! service starts, the timing mode must be realtime, the port must open as a tty at
//! `rig.baud`, and the device must answer the configuration sequence. A missing
//! device, a wrong baud rate (bytes but never a valid frame) or a refusal is bad
//! input, exit 2, named by its `[rig]` field; nothing has flown.

use kestrel_common::config::{Config, ConfigError};
use std::path::Path;

/// What the preflight found: the device's id, for the start line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preflight {
    pub device_id: u32,
}

/// Why a HILS scenario cannot start: a field of its file, or the `--mode` that
/// overrode it.
#[derive(Debug)]
pub enum PreflightError {
    Config(ConfigError),
    ModeFlag { mode: String, message: String },
}

impl std::fmt::Display for PreflightError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PreflightError::Config(e) => write!(f, "{e}"),
            PreflightError::ModeFlag { mode, message } => write!(f, "argument `--mode {mode}`: {message}"),
        }
    }
}

impl std::error::Error for PreflightError {}

/// Checks an xsens scenario before `kestrel up` starts anything; None for the
/// emulated backend (nothing to check). `mode_flag` is `--mode` when given, so that
/// an override that breaks the combination is named as the argument it is.
pub fn preflight(path: &Path, cfg: &Config, mode_flag: Option<&str>) -> Result<Option<Preflight>, PreflightError> {
    let flag = |m: &str, message: &str| PreflightError::ModeFlag { mode: m.to_string(), message: message.to_string() };
    if let Some((field, msg)) = cfg.motors.mode_conflict(cfg.run.mode == kestrel_common::config::Mode::Lockstep) {
        return Err(match mode_flag {
            Some(m) => flag(m, msg),
            None => PreflightError::Config(ConfigError::at_field(path, field, msg.to_string())),
        });
    }
    if let Some((field, msg)) = cfg.hils_combination() {
        return Err(match (field, mode_flag) {
            ("run.mode", Some(m)) => flag(m, &msg),
            _ => PreflightError::Config(ConfigError::at_field(path, field, msg)),
        });
    }
    // No device to check: `rig.port = "emulated"` is the launcher's own.
    if !cfg.xsens() || cfg.emulated_mti() {
        return Ok(None);
    }
    // Open, configure, close: the rig service does it again at its start; a device
    // left measuring is what the sequence expects to find.
    match kestrel_rig::xsens_task::open_device(cfg) {
        Ok((_port, _decoder, device_id)) => Ok(Some(Preflight { device_id })),
        Err(e) => Err(PreflightError::Config(ConfigError::at_field(path, e.field, e.message))),
    }
}
