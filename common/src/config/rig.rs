//! `[rig]`: the rig driver's backend. `emulated` (the default) is the sensor model of
//! `[imu]` on the plant's rig/state, as before; `xsens` reads a real (or emulated)
//! Xsens MTi over a serial line. Absent, everything flies as it always has.

use super::validate::Validator;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Where the rig driver's attitude comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigBackend {
    /// The `[imu]` sensor model applied to the plant's rig/state.
    Emulated,
    /// An Xsens MTi (XBus, MTData2) on `rig.port`.
    Xsens,
}

impl RigBackend {
    /// The TOML spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            RigBackend::Emulated => "emulated",
            RigBackend::Xsens => "xsens",
        }
    }
}

impl fmt::Display for RigBackend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Baud rates the serial backend accepts: the MTi-300's, up to 921600. The driver
/// (`kestrel_xsens::serial::SUPPORTED_BAUDS`) holds the same list; a test in the rig
/// crate keeps the two equal.
pub const SUPPORTED_BAUDS: [u32; 8] = [9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600];

/// `rig.port = "emulated"`: no device; `kestrel up` starts `kestrel mti-emulator --rig`
/// on a pty of its own for the run and points the rig service at it.
pub const EMULATED_PORT: &str = "emulated";

/// The MTi's internal base rate, Hz: an output rate must divide it (the device makes
/// its rates by decimation; it refuses others with INVALID_PERIOD).
pub const MTI_BASE_RATE_HZ: u32 = 400;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    /// `emulated` (default) or `xsens`.
    #[serde(default = "d_backend")]
    pub backend: RigBackend,
    /// The MTi's serial device, e.g. /dev/ttyUSB0 (required for `xsens`), or
    /// [`EMULATED_PORT`]: `kestrel up` starts an emulated MTi on its ball-joint rig.
    pub port: Option<String>,
    /// Line speed, one of [`SUPPORTED_BAUDS`] (default 921600).
    #[serde(default = "d_baud")]
    pub baud: u32,
    /// Output rate of the orientation and rate of turn, Hz; divides 400 (default 400).
    #[serde(default = "d_rate")]
    pub rate_hz: u32,
    /// The sensor's mounting: ZYX roll, pitch, yaw offsets of the sensor axes relative
    /// to the body (FRD) axes, deg (default [180, 0, 0]: label up, x forward).
    #[serde(default = "d_mount")]
    pub mount_deg: [f64; 3],
    /// How long each configuration reply may take, ms (default 500).
    #[serde(default = "d_timeout")]
    pub config_timeout_ms: u32,
    /// Ticks a device sample may be old (by its receive time) and still count as the
    /// tick's fresh IMU reading (default 1: a 400 Hz device at 500 Hz ticks).
    #[serde(default = "d_stale")]
    pub stale_ticks: u32,
}

impl Default for RigConfig {
    fn default() -> Self {
        Self {
            backend: d_backend(),
            port: None,
            baud: d_baud(),
            rate_hz: d_rate(),
            mount_deg: d_mount(),
            config_timeout_ms: d_timeout(),
            stale_ticks: d_stale(),
        }
    }
}

fn d_backend() -> RigBackend { RigBackend::Emulated }
fn d_baud() -> u32 { 921_600 }
fn d_rate() -> u32 { 400 }
fn d_mount() -> [f64; 3] { [180.0, 0.0, 0.0] }
fn d_timeout() -> u32 { 500 }
fn d_stale() -> u32 { 1 }

impl RigConfig {
    /// The ticks between two device samples at most, less one: how old the newest
    /// sample can be at a tick while the device streams (rig.stale_ticks must cover it).
    pub fn min_stale_ticks(&self, dt_s: f64) -> u32 {
        if self.rate_hz == 0 {
            return 0;
        }
        let period_ticks = (1.0 / f64::from(self.rate_hz)) / dt_s;
        (period_ticks - 1e-9).ceil().max(1.0) as u32 - 1
    }

    pub(super) fn validate(&self, v: &mut Validator, dt_s: f64) {
        v.check(
            "rig.baud",
            SUPPORTED_BAUDS.contains(&self.baud),
            &format!("must be one of {SUPPORTED_BAUDS:?} (got {})", self.baud),
        );
        v.check(
            "rig.rate_hz",
            self.rate_hz >= 1 && self.rate_hz <= MTI_BASE_RATE_HZ && MTI_BASE_RATE_HZ % self.rate_hz == 0,
            &format!("must divide the MTi's {MTI_BASE_RATE_HZ} Hz base rate (1, 2, 4, 5, 8, 10, …, 200, 400; got {})", self.rate_hz),
        );
        v.finite_arr("rig.mount_deg", &self.mount_deg);
        v.check(
            "rig.config_timeout_ms",
            (10..=10_000).contains(&self.config_timeout_ms),
            &format!("must be in 10..=10000 ms (got {})", self.config_timeout_ms),
        );
        let min = self.min_stale_ticks(dt_s);
        v.check(
            "rig.stale_ticks",
            self.stale_ticks >= min && self.stale_ticks <= 1000,
            &format!(
                "must be in {min}..=1000: at rig.rate_hz = {} the newest sample is up to {min} tick(s) old between updates (got {})",
                self.rate_hz, self.stale_ticks
            ),
        );
        if self.backend == RigBackend::Xsens {
            match &self.port {
                None => v.fail("rig.backend", "rig.backend = \"xsens\" needs rig.port (the MTi's serial device)"),
                Some(p) => v.check("rig.port", !p.trim().is_empty(), "must not be empty"),
            }
        }
    }
}
