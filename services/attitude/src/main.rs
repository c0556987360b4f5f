//! The attitude service: imu/sample[k] + ctrl/attitude_setpoint[k] → command filter,
//! RISE (or PD), mixer → the motor stage (arming, `[motors]` output) → ctrl/actuator[k].

#![forbid(unsafe_code)]

use kestrel_attitude::motors::{sysfs_config, MotorError, MotorOutputBox, MotorStage};
use kestrel_attitude::task::AttitudeTask;
use kestrel_common::config::{Config, MotorOutput};
use kestrel_common::samples::ServiceKind;
use kestrel_pwm::{NoMotors, SysfsPwm};
use kestrel_runtime::service::{Interrupt, ServiceRuntime};
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

/// The `[motors]` output, opened before the start: a PWM channel that cannot be
/// set up fails the start (before Ready), every channel at the minimum pulse.
fn open_output(cfg: &Config) -> Result<MotorOutputBox, MotorError> {
    let m = &cfg.motors;
    Ok(match m.output {
        MotorOutput::Emulated => Box::new(NoMotors { safe_pulse_us: m.pulse_min_us }),
        MotorOutput::SysfsPwm => {
            Box::new(SysfsPwm::open(&sysfs_config(cfg)).map_err(MotorError::Output)?)
        }
    })
}

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Attitude, |rt| {
        let motors = open_output(&rt.cfg).and_then(|o| MotorStage::new(&rt.cfg, o)).map_err(|e| Interrupt::Service(Box::new(e)))?;
        // When the run ends the task shuts the output down (the minimum pulse on every
        // channel, then disabled), before the service writes anything.
        Ok(AttitudeTask::from_config(&rt.cfg, motors))
    })
}
