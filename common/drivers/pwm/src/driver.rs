//! [`MotorDriver`]: the curve, the arming state machine and an output, with the
//! actuator signal-loss failsafe.

use crate::arming::{ArmRefusal, ArmState, Arming, Preflight};
use crate::curve::{CurveError, MotorCurve};
use crate::output::{ActuatorOutput, OutputError};
use std::fmt;

/// Why a [`MotorDriver`] cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub enum DriverError {
    /// The motor curve is invalid.
    Curve(CurveError),
    /// The output's safe pulse is not the curve's minimum pulse, so "disarmed" and
    /// "zero lift" would be different pulses.
    SafePulseMismatch {
        /// [`ActuatorOutput::safe_pulse_us`].
        output_us: u16,
        /// [`MotorCurve::pulse_min_us`].
        curve_us: u16,
    },
}

impl fmt::Display for DriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DriverError::Curve(e) => e.fmt(f),
            DriverError::SafePulseMismatch { output_us, curve_us } => write!(
                f,
                "the output's safe pulse {output_us} µs is not the motor curve's minimum pulse {curve_us} µs"
            ),
        }
    }
}

impl std::error::Error for DriverError {}

/// Motor output with arming and the signal-loss failsafe of an ESC.
///
/// Every call writes the output once, in the same call: lifts through the curve
/// while armed, the safe (minimum) pulse on every motor otherwise. A command is
/// expected every tick; on a tick without one the last command is held for
/// `hold_ticks` ticks, and the tick after that cuts to the minimum pulse and latches
/// [`ArmState::SignalLost`] until an explicit re-arm.
pub struct MotorDriver<O: ActuatorOutput> {
    curve: MotorCurve,
    arming: Arming,
    output: O,
    hold_ticks: u32,
    ticks_without_command: u32,
    last_pulses_us: [u16; 4],
}

impl<O: ActuatorOutput> MotorDriver<O> {
    /// Disarmed, writing nothing until the first call. `hold_ticks`: how many ticks
    /// without a command still repeat the last one (0: the first such tick cuts).
    pub fn new(curve: MotorCurve, output: O, hold_ticks: u32) -> Result<MotorDriver<O>, DriverError> {
        curve.validate().map_err(DriverError::Curve)?;
        if output.safe_pulse_us() != curve.pulse_min_us {
            return Err(DriverError::SafePulseMismatch { output_us: output.safe_pulse_us(), curve_us: curve.pulse_min_us });
        }
        let min = curve.pulse_min_us;
        Ok(MotorDriver { curve, arming: Arming::new(), output, hold_ticks, ticks_without_command: 0, last_pulses_us: [min; 4] })
    }

    /// Arms when every preflight check passes; the motors stay at the minimum pulse
    /// until the next command, and the signal-loss count starts afresh.
    pub fn request_arm(&mut self, preflight: &Preflight) -> Result<(), ArmRefusal> {
        self.arming.request_arm(preflight)?;
        self.ticks_without_command = 0;
        self.last_pulses_us = [self.curve.pulse_min_us; 4];
        Ok(())
    }

    /// Disarms and writes the minimum pulse on every motor, at once.
    pub fn disarm(&mut self) -> Result<(), OutputError> {
        self.arming.disarm();
        self.output.safe()
    }

    /// A new command, lift per motor in N. Returns the pulses written, µs.
    pub fn on_command(&mut self, thrust_n: &[f64; 4]) -> Result<[u16; 4], OutputError> {
        self.ticks_without_command = 0;
        if !self.arming.is_armed() {
            return self.write_safe();
        }
        let pulses = thrust_n.map(|f| self.curve.pulse_us(f));
        self.last_pulses_us = pulses;
        self.output.apply(&pulses)?;
        Ok(pulses)
    }

    /// A tick passed with no command: hold the last one, or after `hold_ticks` such
    /// ticks in a row cut to the minimum pulse (signal lost). Returns the pulses written.
    pub fn on_tick_without_command(&mut self) -> Result<[u16; 4], OutputError> {
        self.ticks_without_command = self.ticks_without_command.saturating_add(1);
        if !self.arming.is_armed() {
            return self.write_safe();
        }
        if self.ticks_without_command > self.hold_ticks {
            self.arming.signal_lost();
            return self.write_safe();
        }
        self.output.apply(&self.last_pulses_us)?;
        Ok(self.last_pulses_us)
    }

    fn write_safe(&mut self) -> Result<[u16; 4], OutputError> {
        self.output.safe()?;
        Ok([self.output.safe_pulse_us(); 4])
    }

    /// The arming state.
    pub fn state(&self) -> ArmState {
        self.arming.state()
    }

    /// The motor curve.
    pub fn curve(&self) -> &MotorCurve {
        &self.curve
    }

    /// The output (e.g. a [`crate::RecordingOutput`]'s writes).
    pub fn output(&self) -> &O {
        &self.output
    }

    /// The output, to shut it down explicitly ([`crate::SysfsPwm::shutdown`]).
    pub fn output_mut(&mut self) -> &mut O {
        &mut self.output
    }
}
