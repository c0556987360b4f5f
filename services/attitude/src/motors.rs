//! The motors' end of the attitude loop: arming and the motor output (`[motors]`).
//!
//! Every actuator command the loop emits passes [`MotorStage::gate`]: armed, its rotor
//! lifts go to the output (ESC pulses through the `f = k_f ω²` curve) and on to the
//! plant unchanged; not armed, every motor is commanded stopped (the minimum pulse,
//! and zero lift with `DISARMED` on ctrl/actuator). Arming is an explicit request
//! (`kestrel arm`) that every preflight check must pass: the IMU fresh, roll and
//! pitch within `motors.arm_max_tilt_deg`, every service running (the requester's
//! check). A disarm writes the minimum pulse at once, not at the next tick.
//!
//! With `motors.arming = "at_start"` (the emulator's default) the stage is armed
//! before tick 0 and passes every command through untouched: the paper's runs are
//! bit for bit what they were.

use kestrel_common::config::{ArmingMode, Config};
use kestrel_common::samples::{arm_refused, status, ActuatorCommand, ArmCommand, ArmRequest, ArmState, ArmStateKind, Header};
use kestrel_pwm::{ActuatorOutput, ArmState as DriverState, MotorCurve, MotorDriver, OutputError, Preflight, PreflightCheck};

/// The output the stage writes: picked by the service at start (sysfs PWM, or none
/// when the emulated plant is the motors).
pub type MotorOutputBox = Box<dyn ActuatorOutput + Send>;

/// What an arming request changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmTransition {
    /// From not armed to armed: the loop starts afresh (no integral wound up on the
    /// ground).
    Armed,
    /// Anything else (a refusal, a disarm, a repeat).
    Other,
}

pub struct MotorStage {
    driver: MotorDriver<MotorOutputBox>,
    max_tilt_rad: f64,
    /// The state to announce on ctrl/arm_state, once.
    pending: Option<ArmState>,
    /// Writes the output refused (each also disarms).
    pub output_errors: u64,
    /// The first refused write, for the run's end.
    pub first_output_error: Option<String>,
}

/// The sysfs PWM channels of `[motors]`.
pub fn sysfs_config(cfg: &Config) -> kestrel_pwm::SysfsPwmConfig {
    let m = &cfg.motors;
    let mut c = kestrel_pwm::SysfsPwmConfig::new(kestrel_pwm::ChannelMap::on_chip(m.pwm_chip, m.pwm_channels), m.pulse_min_us);
    c.root = m.pwm_root.clone().into();
    c.period_ns = m.pwm_period_ns;
    c
}

/// The motor curve of `[vehicle]` and `[motors]`.
pub fn motor_curve(cfg: &Config) -> Result<MotorCurve, kestrel_pwm::CurveError> {
    let (v, m) = (&cfg.vehicle, &cfg.motors);
    MotorCurve::new(v.k_f, v.f_min_n, v.f_max_n, m.pulse_min_us, m.pulse_max_us)
}

fn kind_of(s: DriverState) -> ArmStateKind {
    match s {
        DriverState::Disarmed => ArmStateKind::Disarmed,
        DriverState::Armed => ArmStateKind::Armed,
        DriverState::SignalLost => ArmStateKind::SignalLost,
    }
}

/// Why the motor stage could not be set up.
#[derive(Debug)]
pub enum MotorError {
    /// `[motors]` gives no valid curve.
    Curve(kestrel_pwm::CurveError),
    Driver(kestrel_pwm::DriverError),
    /// `arming = "at_start"` and the driver refused to arm.
    Arm(kestrel_pwm::ArmRefusal),
    /// The `sysfs_pwm` output would not open.
    Output(OutputError),
}

impl core::fmt::Display for MotorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MotorError::Curve(e) => write!(f, "motors: {e}"),
            MotorError::Driver(e) => write!(f, "motors: {e}"),
            MotorError::Arm(e) => write!(f, "motors: {e}"),
            MotorError::Output(e) => write!(f, "motors.output = \"sysfs_pwm\": {e}"),
        }
    }
}

impl std::error::Error for MotorError {}

fn refused_bits(failed: &[PreflightCheck]) -> u32 {
    failed.iter().fold(0, |b, c| {
        b | match c {
            PreflightCheck::ImuFresh => arm_refused::IMU_NOT_FRESH,
            PreflightCheck::AttitudeWithinLimits => arm_refused::ATTITUDE_OUTSIDE_LIMITS,
            PreflightCheck::AllServicesRunning => arm_refused::SERVICES_NOT_RUNNING,
        }
    })
}

impl MotorStage {
    /// Disarmed (or armed, for `arming = "at_start"`), writing nothing until the first
    /// command. The output's safe pulse must be the curve's minimum.
    pub fn new(cfg: &Config, output: MotorOutputBox) -> Result<Self, MotorError> {
        let curve = motor_curve(cfg).map_err(MotorError::Curve)?;
        // Signal loss is the loop's own IMU watchdog here (module doc of `task`): the
        // stage gets a command every tick it runs.
        let mut driver = MotorDriver::new(curve, output, 0).map_err(MotorError::Driver)?;
        if cfg.motors.arming() == ArmingMode::AtStart {
            let all = Preflight { imu_fresh: true, attitude_within_limits: true, all_services_running: true };
            driver.request_arm(&all).map_err(MotorError::Arm)?;
        }
        let max_tilt_rad = cfg.motors.arm_max_tilt_deg.to_radians();
        let mut s = Self { driver, max_tilt_rad, pending: None, output_errors: 0, first_output_error: None };
        s.announce(0, 0, [0.0; 2]);
        Ok(s)
    }

    /// No motors of its own: the emulated plant reads ctrl/actuator (and the
    /// simulator, replay and tests use this).
    pub fn emulated(cfg: &Config) -> Result<Self, MotorError> {
        Self::new(cfg, Box::new(kestrel_pwm::NoMotors { safe_pulse_us: cfg.motors.pulse_min_us }))
    }

    pub fn state(&self) -> ArmStateKind {
        kind_of(self.driver.state())
    }

    fn announce(&mut self, request_id: u64, refused: u32, tilt_rad: [f64; 2]) {
        self.pending = Some(ArmState { header: Header::default(), state: self.state() as u32, refused, request_id, tilt_rad });
    }

    fn output_failed(&mut self, e: OutputError) {
        self.output_errors += 1;
        self.first_output_error.get_or_insert_with(|| e.to_string());
        self.driver.disarm().ok();
    }

    /// An arming request, checked against the newest attitude (`eta_rad`, None before
    /// any IMU sample) and whether it is fresh.
    pub fn on_request(&mut self, r: &ArmRequest, eta_rad: Option<[f64; 3]>, imu_fresh: bool) -> ArmTransition {
        let tilt = eta_rad.map_or([f64::NAN; 2], |e| [e[0], e[1]]);
        if r.command == ArmCommand::Disarm as u32 {
            if let Err(e) = self.driver.disarm() {
                self.output_failed(e);
            }
            self.announce(r.request_id, 0, tilt);
            return ArmTransition::Other;
        }
        let was_armed = self.state() == ArmStateKind::Armed;
        let preflight = Preflight {
            imu_fresh: imu_fresh && eta_rad.is_some(),
            attitude_within_limits: tilt.iter().all(|a| a.abs() <= self.max_tilt_rad),
            all_services_running: r.all_services_running == 1,
        };
        let refused = match self.driver.request_arm(&preflight) {
            Ok(()) => 0,
            Err(why) => refused_bits(&why.failed),
        };
        self.announce(r.request_id, refused, tilt);
        if refused == 0 && !was_armed {
            ArmTransition::Armed
        } else {
            ArmTransition::Other
        }
    }

    /// The tick's command, through the arming: unchanged while armed (its lifts
    /// written to the output), every motor stopped otherwise.
    pub fn gate(&mut self, cmd: &mut ActuatorCommand) {
        let before = self.driver.state();
        if let Err(e) = self.driver.on_command(&cmd.motor_force_n) {
            self.output_failed(e);
        }
        if self.driver.state() != before {
            self.announce(0, 0, [f64::NAN; 2]);
        }
        if self.state() != ArmStateKind::Armed {
            // Beyond the paper: the stopped vehicle. Zero lift, not f_min: a motor
            // that is not armed does not turn.
            cmd.thrust_n = 0.0;
            cmd.tau_n = [0.0; 3];
            cmd.motor_force_n = [0.0; 4];
            cmd.motor_speed_rad_s = [0.0; 4];
            cmd.status |= status::DISARMED;
        }
    }

    /// The state to publish on ctrl/arm_state, if it has news.
    pub fn take_state(&mut self) -> Option<ArmState> {
        self.pending.take()
    }

    /// The minimum pulse on every motor, then the output closed (sysfs: disabled).
    pub fn shutdown(&mut self) {
        let _ = self.driver.disarm();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_pwm::RecordingOutput;
    use std::sync::{Arc, Mutex};

    fn cfg(arming: ArmingMode) -> Config {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        let mut c = Config::load(&p).unwrap();
        c.motors.arming = Some(arming);
        c
    }

    /// A recording output the test can read while the stage owns it.
    #[derive(Clone)]
    struct Shared(Arc<Mutex<RecordingOutput>>);
    impl ActuatorOutput for Shared {
        fn apply(&mut self, p: &[u16; 4]) -> Result<(), OutputError> {
            self.0.lock().unwrap().apply(p)
        }
        fn safe(&mut self) -> Result<(), OutputError> {
            self.0.lock().unwrap().safe()
        }
        fn safe_pulse_us(&self) -> u16 {
            self.0.lock().unwrap().safe_pulse_us()
        }
    }

    fn hover() -> ActuatorCommand {
        ActuatorCommand { thrust_n: 9.81, motor_force_n: [2.45; 4], motor_speed_rad_s: [521.75; 4], status: status::VALID, ..Default::default() }
    }

    fn arm(id: u64) -> ArmRequest {
        ArmRequest { command: ArmCommand::Arm as u32, all_services_running: 1, request_id: id, ..Default::default() }
    }

    #[test]
    fn armed_at_start_passes_every_command_through_untouched() {
        let c = cfg(ArmingMode::AtStart);
        let rec = Shared(Arc::new(Mutex::new(RecordingOutput::new(1000))));
        let mut m = MotorStage::new(&c, Box::new(rec.clone())).unwrap();
        assert_eq!(m.state(), ArmStateKind::Armed);
        let mut cmd = hover();
        m.gate(&mut cmd);
        assert_eq!(cmd, hover(), "bit for bit");
        assert_eq!(m.take_state().unwrap().state, ArmStateKind::Armed as u32);
    }

    #[test]
    fn by_command_nothing_spins_until_every_check_passes_and_a_disarm_cuts_at_once() {
        let c = cfg(ArmingMode::Command);
        let rec = Shared(Arc::new(Mutex::new(RecordingOutput::new(1000))));
        let mut m = MotorStage::new(&c, Box::new(rec.clone())).unwrap();
        assert_eq!(m.take_state().unwrap().state, ArmStateKind::Disarmed as u32);
        let mut cmd = hover();
        m.gate(&mut cmd);
        assert_eq!(cmd.motor_force_n, [0.0; 4]);
        assert_ne!(cmd.status & status::DISARMED, 0);
        assert_eq!(rec.0.lock().unwrap().last_pulses_us(), Some([1000; 4]));

        // Tilted 12° (limit 10°), a stale IMU, a service down: each named.
        let tilted = Some([0.0, 12f64.to_radians(), 0.3]);
        assert_eq!(m.on_request(&arm(7), tilted, true), ArmTransition::Other);
        let s = m.take_state().unwrap();
        assert_eq!((s.state, s.refused, s.request_id), (ArmStateKind::Disarmed as u32, arm_refused::ATTITUDE_OUTSIDE_LIMITS, 7));
        assert!((s.tilt_rad[1] - 12f64.to_radians()).abs() < 1e-12);
        let level = Some([0.01, -0.02, 0.3]);
        m.on_request(&arm(8), level, false);
        assert_eq!(m.take_state().unwrap().refused, arm_refused::IMU_NOT_FRESH);
        // No IMU sample yet: not fresh, and no attitude to be within limits.
        m.on_request(&ArmRequest { all_services_running: 0, ..arm(9) }, None, true);
        let all = arm_refused::IMU_NOT_FRESH | arm_refused::ATTITUDE_OUTSIDE_LIMITS | arm_refused::SERVICES_NOT_RUNNING;
        assert_eq!(m.take_state().unwrap().refused, all);
        let mut cmd = hover();
        m.gate(&mut cmd);
        assert_eq!(cmd.motor_force_n, [0.0; 4], "refused: still stopped");

        assert_eq!(m.on_request(&arm(10), level, true), ArmTransition::Armed);
        let s = m.take_state().unwrap();
        assert_eq!((s.state, s.refused, s.request_id), (ArmStateKind::Armed as u32, 0, 10));
        let mut cmd = hover();
        m.gate(&mut cmd);
        assert_eq!(cmd, hover());
        // 2.45 N: ω = √(f / k_f) = 521.7 rad/s of ω_max = √(8 / 9e-6) = 942.8: 1553 µs.
        assert_eq!(rec.0.lock().unwrap().last_pulses_us(), Some([1553; 4]));
        assert_eq!(m.on_request(&arm(11), level, true), ArmTransition::Other, "already armed");

        let n = rec.0.lock().unwrap().writes.len();
        m.on_request(&ArmRequest { command: ArmCommand::Disarm as u32, ..arm(12) }, level, true);
        let w = rec.0.lock().unwrap().writes.clone();
        assert_eq!(w.len(), n + 1, "the disarm writes at once, before any next tick");
        assert!(w[n].via_safe && w[n].pulses_us == [1000; 4]);
        assert_eq!(m.take_state().unwrap().state, ArmStateKind::Disarmed as u32);
    }
}
