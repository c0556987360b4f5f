//! Motor output for Kestrel: rotor lifts → ESC pulses → Linux sysfs PWM, never
//! spinning a motor unarmed (docs/design.md §6).
//!
//! * [`MotorCurve`] — lift (N) to pulse (µs) through ω = √(f / k_f), linear in ω.
//! * [`Arming`] — disarmed at start; arms only when every [`Preflight`] check passes;
//!   disarm and signal loss cut at once.
//! * [`ActuatorOutput`] — where pulses go: [`SysfsPwm`] (the real one) or
//!   [`RecordingOutput`] (tests, the emulator).
//! * [`MotorDriver`] — the three together, with the signal-loss hold counter.
//!
//! ```
//! use kestrel_pwm::{MotorCurve, MotorDriver, Preflight, RecordingOutput};
//! let curve = MotorCurve::new(9.0e-6, 0.0, 8.0, 1000, 2000).unwrap();
//! let mut motors = MotorDriver::new(curve, RecordingOutput::new(1000), 5).unwrap();
//! assert_eq!(motors.on_command(&[2.45; 4]).unwrap(), [1000; 4]); // disarmed: minimum
//! motors.request_arm(&Preflight { imu_fresh: true, attitude_within_limits: true, all_services_running: true }).unwrap();
//! assert_eq!(motors.on_command(&[2.45; 4]).unwrap(), [1553; 4]); // hover
//! ```

#![forbid(unsafe_code)]

mod arming;
mod curve;
mod driver;
mod output;
mod sysfs;

pub use arming::{ArmRefusal, ArmState, Arming, Preflight, PreflightCheck};
pub use curve::{CurveError, MotorCurve};
pub use driver::{DriverError, MotorDriver};
pub use output::{ActuatorOutput, NoMotors, OutputError, Recorded, RecordingOutput};
pub use sysfs::{force_safe, ChannelMap, PwmChannel, SysfsPwm, SysfsPwmConfig};
