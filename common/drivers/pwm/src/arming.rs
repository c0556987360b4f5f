//! Arming: the motors spin only after preflight checks pass, and stop at once on
//! disarm or signal loss.

use std::fmt;

/// Where the arming state machine is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmState {
    /// At start and after [`Arming::disarm`]: minimum pulse on every motor.
    Disarmed,
    /// Commands reach the motors.
    Armed,
    /// The actuator command stopped arriving while armed: minimum pulse, latched until
    /// an explicit re-arm (a command that comes back must not restart the motors on its own).
    SignalLost,
}

/// What must hold before the motors may spin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preflight {
    /// IMU samples are arriving at rate and recent.
    pub imu_fresh: bool,
    /// Roll and pitch are within the arming limits (the vehicle is level enough).
    pub attitude_within_limits: bool,
    /// Every service of the topology is up.
    pub all_services_running: bool,
}

/// One preflight condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PreflightCheck {
    /// [`Preflight::imu_fresh`].
    ImuFresh,
    /// [`Preflight::attitude_within_limits`].
    AttitudeWithinLimits,
    /// [`Preflight::all_services_running`].
    AllServicesRunning,
}

impl PreflightCheck {
    /// What failing it means, for the refusal message.
    pub fn failure(self) -> &'static str {
        match self {
            PreflightCheck::ImuFresh => "IMU data not fresh",
            PreflightCheck::AttitudeWithinLimits => "attitude outside the arming limits",
            PreflightCheck::AllServicesRunning => "not every service running",
        }
    }
}

impl Preflight {
    /// The checks that fail, in the order of the struct's fields.
    pub fn failed(&self) -> Vec<PreflightCheck> {
        [
            (self.imu_fresh, PreflightCheck::ImuFresh),
            (self.attitude_within_limits, PreflightCheck::AttitudeWithinLimits),
            (self.all_services_running, PreflightCheck::AllServicesRunning),
        ]
        .into_iter()
        .filter_map(|(ok, c)| (!ok).then_some(c))
        .collect()
    }
}

/// An arming request refused: every preflight check that failed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArmRefusal {
    /// The failed checks, never empty.
    pub failed: Vec<PreflightCheck>,
}

impl fmt::Display for ArmRefusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let why: Vec<&str> = self.failed.iter().map(|c| c.failure()).collect();
        write!(f, "arming refused: {}", why.join(", "))
    }
}

impl std::error::Error for ArmRefusal {}

/// The arming state machine (pure: it decides, [`crate::MotorDriver`] writes).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Arming {
    state: ArmState,
}

impl Default for Arming {
    fn default() -> Self {
        Self::new()
    }
}

impl Arming {
    /// Disarmed.
    pub fn new() -> Arming {
        Arming { state: ArmState::Disarmed }
    }

    /// The current state.
    pub fn state(&self) -> ArmState {
        self.state
    }

    /// Whether commands may reach the motors.
    pub fn is_armed(&self) -> bool {
        self.state == ArmState::Armed
    }

    /// Arms if every preflight check passes (also from [`ArmState::SignalLost`]: the
    /// explicit re-arm); otherwise stays as it is and names every failed check.
    pub fn request_arm(&mut self, preflight: &Preflight) -> Result<(), ArmRefusal> {
        let failed = preflight.failed();
        if !failed.is_empty() {
            return Err(ArmRefusal { failed });
        }
        self.state = ArmState::Armed;
        Ok(())
    }

    /// Disarms, from any state.
    pub fn disarm(&mut self) {
        self.state = ArmState::Disarmed;
    }

    /// The actuator signal-loss failsafe: cut at once. Only an armed machine changes
    /// state (a disarmed one stays disarmed).
    pub fn signal_lost(&mut self) {
        if self.state == ArmState::Armed {
            self.state = ArmState::SignalLost;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: Preflight = Preflight { imu_fresh: true, attitude_within_limits: true, all_services_running: true };

    #[test]
    fn arming_needs_every_preflight_check_and_names_each_failure() {
        let mut a = Arming::new();
        assert_eq!(a.state(), ArmState::Disarmed);
        let none = Preflight { imu_fresh: false, attitude_within_limits: false, all_services_running: false };
        let r = a.request_arm(&none).unwrap_err();
        assert_eq!(
            r.failed,
            [PreflightCheck::ImuFresh, PreflightCheck::AttitudeWithinLimits, PreflightCheck::AllServicesRunning]
        );
        assert_eq!(
            r.to_string(),
            "arming refused: IMU data not fresh, attitude outside the arming limits, not every service running"
        );
        assert_eq!(a.state(), ArmState::Disarmed);
        let r = a.request_arm(&Preflight { attitude_within_limits: false, ..GOOD }).unwrap_err();
        assert_eq!(r.to_string(), "arming refused: attitude outside the arming limits");
        a.request_arm(&GOOD).unwrap();
        assert!(a.is_armed());
    }

    #[test]
    fn signal_loss_latches_until_an_explicit_rearm() {
        let mut a = Arming::new();
        a.signal_lost();
        assert_eq!(a.state(), ArmState::Disarmed, "a disarmed machine stays disarmed");
        a.request_arm(&GOOD).unwrap();
        a.signal_lost();
        assert_eq!(a.state(), ArmState::SignalLost);
        assert!(!a.is_armed());
        // A refused re-arm leaves the failsafe in place.
        assert!(a.request_arm(&Preflight { imu_fresh: false, ..GOOD }).is_err());
        assert_eq!(a.state(), ArmState::SignalLost);
        a.request_arm(&GOOD).unwrap();
        assert!(a.is_armed());
        a.disarm();
        assert_eq!(a.state(), ArmState::Disarmed);
    }
}
