//! Where the pulses go: the [`ActuatorOutput`] trait, its errors, and
//! [`RecordingOutput`], the test double and emulator backend.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

/// A four-motor pulse output.
pub trait ActuatorOutput {
    /// Drives each motor with its pulse, µs (motor i is f_{i+1} of docs/design.md eq. (2)).
    fn apply(&mut self, pulses_us: &[u16; 4]) -> Result<(), OutputError>;
    /// Drives every motor with [`ActuatorOutput::safe_pulse_us`] now: motors stopped.
    fn safe(&mut self) -> Result<(), OutputError>;
    /// The pulse [`ActuatorOutput::safe`] writes, µs (the motor curve's minimum).
    fn safe_pulse_us(&self) -> u16;
}

/// What went wrong writing pulses; every I/O error names its file.
#[derive(Debug)]
pub enum OutputError {
    /// A file could not be opened, read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done, e.g. `write 2500000 to`.
        action: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A write to a sysfs attribute took fewer bytes than given (the kernel takes an
    /// attribute in one write or not at all).
    ShortWrite {
        /// The file.
        path: PathBuf,
        /// Bytes written.
        written: usize,
        /// Bytes given.
        len: usize,
    },
    /// `export` was written but the kernel did not create the channel directory.
    ChannelDidNotAppear {
        /// The channel directory that should exist, `…/pwmchipN/pwmM`.
        path: PathBuf,
        /// How long it was waited for.
        waited: Duration,
    },
    /// A pulse longer than the PWM period (it would be a constant high level).
    PulseExceedsPeriod {
        /// The pulse asked for, µs.
        pulse_us: u16,
        /// The period, ns.
        period_ns: u32,
    },
    /// The output's configuration cannot work (named in the message).
    Config(String),
}

impl fmt::Display for OutputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OutputError::Io { path, action, source } => write!(f, "{action} {}: {source}", path.display()),
            OutputError::ShortWrite { path, written, len } => {
                write!(f, "short write to {}: {written} of {len} bytes", path.display())
            }
            OutputError::ChannelDidNotAppear { path, waited } => write!(
                f,
                "PWM channel {} did not appear within {} ms after export (no kernel driver behind the chip?)",
                path.display(),
                waited.as_millis()
            ),
            OutputError::PulseExceedsPeriod { pulse_us, period_ns } => {
                write!(f, "pulse {pulse_us} µs is longer than the PWM period {period_ns} ns")
            }
            OutputError::Config(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for OutputError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            OutputError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// One write [`RecordingOutput`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recorded {
    /// The pulses, µs.
    pub pulses_us: [u16; 4],
    /// Whether it came through [`ActuatorOutput::safe`] rather than `apply`.
    pub via_safe: bool,
}

/// An output that keeps every write in memory: the test double, and the backend of
/// the emulated plant (which reads the pulses back). Each write appends to a `Vec`,
/// so it allocates now and then; it is not for a real-time loop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingOutput {
    safe_pulse_us: u16,
    /// Every write, oldest first.
    pub writes: Vec<Recorded>,
}

impl RecordingOutput {
    /// An output whose [`ActuatorOutput::safe`] writes `safe_pulse_us`.
    pub fn new(safe_pulse_us: u16) -> RecordingOutput {
        RecordingOutput { safe_pulse_us, writes: Vec::new() }
    }

    /// The pulses of the latest write.
    pub fn last_pulses_us(&self) -> Option<[u16; 4]> {
        self.writes.last().map(|w| w.pulses_us)
    }
}

impl ActuatorOutput for RecordingOutput {
    fn apply(&mut self, pulses_us: &[u16; 4]) -> Result<(), OutputError> {
        self.writes.push(Recorded { pulses_us: *pulses_us, via_safe: false });
        Ok(())
    }

    fn safe(&mut self) -> Result<(), OutputError> {
        self.writes.push(Recorded { pulses_us: [self.safe_pulse_us; 4], via_safe: true });
        Ok(())
    }

    fn safe_pulse_us(&self) -> u16 {
        self.safe_pulse_us
    }
}

/// A boxed output is an output: the attitude service picks its backend at start.
impl<O: ActuatorOutput + ?Sized> ActuatorOutput for Box<O> {
    fn apply(&mut self, pulses_us: &[u16; 4]) -> Result<(), OutputError> {
        (**self).apply(pulses_us)
    }

    fn safe(&mut self) -> Result<(), OutputError> {
        (**self).safe()
    }

    fn safe_pulse_us(&self) -> u16 {
        (**self).safe_pulse_us()
    }
}

/// No motors of its own: the emulated plant (or rig) reads ctrl/actuator and is the
/// motors. Writes nothing, allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NoMotors {
    /// What [`ActuatorOutput::safe_pulse_us`] says (the curve's minimum).
    pub safe_pulse_us: u16,
}

impl ActuatorOutput for NoMotors {
    fn apply(&mut self, _pulses_us: &[u16; 4]) -> Result<(), OutputError> {
        Ok(())
    }

    fn safe(&mut self) -> Result<(), OutputError> {
        Ok(())
    }

    fn safe_pulse_us(&self) -> u16 {
        self.safe_pulse_us
    }
}
