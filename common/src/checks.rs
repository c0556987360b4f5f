//! What a consumer accepts as an input: finite, inside its physical range, and with
//! its tick moving forward. A rejected sample is never used; the consumer counts it
//! and marks its own output `REJECTED_INPUT`. Pure and allocation-free.

use crate::config::Config;
use crate::samples::{ActuatorCommand, ArmCommand, ArmRequest, AttitudeSetpoint, ImuSample, NavPosition, RigState};

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// A NaN or an infinity in a field.
    NotFinite,
    /// A field outside its physical range.
    OutOfRange,
    /// Its tick did not move forward (a repeat, or older than one already used).
    Stale,
}

/// The ranges inputs must keep, from the scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputLimits {
    pub max_tilt_rad: f64,
    pub max_rate_rad_s: f64,
    pub position_box_m: [f64; 3],
    /// Motor commands within [f_min, f_max] of the vehicle, N.
    pub f_min_n: f64,
    pub f_max_n: f64,
}

impl InputLimits {
    pub fn from_config(cfg: &Config) -> Self {
        let f = &cfg.failsafe;
        Self {
            max_tilt_rad: f.max_tilt_deg.to_radians(),
            max_rate_rad_s: f.max_rate_deg_s.to_radians(),
            position_box_m: f.position_box_m,
            f_min_n: cfg.vehicle.f_min_n,
            f_max_n: cfg.vehicle.f_max_n,
        }
    }
}

/// A sample the consumers check before use.
pub trait Checked {
    fn check(&self, l: &InputLimits) -> Result<(), Reject>;
}

fn finite(xs: &[f64]) -> Result<(), Reject> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Reject::NotFinite)
    }
}

fn within(ok: bool) -> Result<(), Reject> {
    if ok {
        Ok(())
    } else {
        Err(Reject::OutOfRange)
    }
}

fn attitude(eta: &[f64; 3], rate: &[f64; 3], l: &InputLimits) -> Result<(), Reject> {
    finite(eta)?;
    finite(rate)?;
    // Yaw is free (wrapped downstream); roll and pitch are bounded by the frame.
    within(eta[0].abs() <= l.max_tilt_rad && eta[1].abs() <= l.max_tilt_rad)?;
    within(rate.iter().all(|r| r.abs() <= l.max_rate_rad_s))
}

impl Checked for RigState {
    fn check(&self, l: &InputLimits) -> Result<(), Reject> {
        attitude(&self.eta_rad, &self.eta_rate_rad_s, l)
    }
}

impl Checked for ImuSample {
    fn check(&self, l: &InputLimits) -> Result<(), Reject> {
        attitude(&self.eta_rad, &self.eta_rate_rad_s, l)
    }
}

impl Checked for NavPosition {
    fn check(&self, l: &InputLimits) -> Result<(), Reject> {
        finite(&self.pos_m)?;
        finite(&self.vel_m_s)?;
        within((0..3).all(|i| self.pos_m[i].abs() <= l.position_box_m[i]))
    }
}

impl Checked for AttitudeSetpoint {
    fn check(&self, l: &InputLimits) -> Result<(), Reject> {
        finite(&[self.thrust_n])?;
        finite(&self.eta_d_rad)?;
        // More thrust than the motors have is a legitimate demand (the mixer clamps it);
        // a negative one is not.
        within(self.thrust_n >= 0.0)?;
        within(self.eta_d_rad[0].abs() <= l.max_tilt_rad && self.eta_d_rad[1].abs() <= l.max_tilt_rad)
    }
}

impl Checked for ArmRequest {
    fn check(&self, _l: &InputLimits) -> Result<(), Reject> {
        within(self.command == ArmCommand::Arm as u32 || self.command == ArmCommand::Disarm as u32)?;
        within(self.all_services_running <= 1)
    }
}

impl Checked for ActuatorCommand {
    fn check(&self, l: &InputLimits) -> Result<(), Reject> {
        finite(&self.motor_force_n)?;
        // Not armed: every motor stopped, zero lift (below any f_min).
        if self.status & crate::samples::status::DISARMED != 0 {
            return within(self.motor_force_n == [0.0; 4]);
        }
        // The mixer clamps to [f_min, f_max]; allow rounding at the edges.
        let tol = 1e-9 * l.f_max_n.max(1.0);
        within(self.motor_force_n.iter().all(|f| *f >= l.f_min_n - tol && *f <= l.f_max_n + tol))
    }
}

/// Per-input acceptance: the check, and the tick moving forward.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputGate {
    last_seq: Option<u64>,
    /// Stale samples in a row since the last accepted one.
    stale_run: u64,
    pub accepted: u64,
    pub rejected: u64,
}

impl InputGate {
    /// The tick of the last accepted sample.
    pub fn last_seq(&self) -> Option<u64> {
        self.last_seq
    }

    /// Accept `s` (of tick `seq`) or say why not; counts either way.
    pub fn admit<T: Checked>(&mut self, s: &T, seq: u64, l: &InputLimits) -> Result<(), Reject> {
        let r = match self.last_seq {
            Some(last) if seq <= last => Err(Reject::Stale),
            _ => s.check(l),
        };
        match r {
            Ok(()) => {
                self.last_seq = Some(seq);
                self.stale_run = 0;
                self.accepted += 1;
            }
            Err(e) => {
                self.rejected += 1;
                if e == Reject::Stale {
                    self.stale_run += 1;
                }
            }
        }
        r
    }

    /// The tick a sample just rejected as `r` stood for: its own, or — for an old
    /// sample sent again — the n-th tick after the last accepted one for the n-th
    /// repeat in a row (a producer sends one sample a tick).
    pub fn stands_for(&self, seq: u64, r: Reject) -> u64 {
        match (r, self.last_seq) {
            (Reject::Stale, Some(last)) => last + self.stale_run,
            _ => seq,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> InputLimits {
        InputLimits {
            max_tilt_rad: 90f64.to_radians(),
            max_rate_rad_s: 2000f64.to_radians(),
            position_box_m: [1000.0, 1000.0, 500.0],
            f_min_n: 0.0,
            f_max_n: 8.0,
        }
    }

    #[test]
    fn non_finite_and_out_of_range_samples_are_rejected() {
        let l = limits();
        let good = ImuSample { eta_rad: [0.1, -0.1, 3.0], eta_rate_rad_s: [1.0, 0.0, -1.0], ..Default::default() };
        assert_eq!(good.check(&l), Ok(()));
        let mut nan = good;
        nan.eta_rate_rad_s[1] = f64::NAN;
        assert_eq!(nan.check(&l), Err(Reject::NotFinite));
        let mut tilted = good;
        tilted.eta_rad[0] = 2.0;
        assert_eq!(tilted.check(&l), Err(Reject::OutOfRange));
        let far = NavPosition { pos_m: [0.0, 0.0, 600.0], ..Default::default() };
        assert_eq!(far.check(&l), Err(Reject::OutOfRange));
        let inf = ActuatorCommand { motor_force_n: [1.0, f64::INFINITY, 1.0, 1.0], ..Default::default() };
        assert_eq!(inf.check(&l), Err(Reject::NotFinite));
        let over = ActuatorCommand { motor_force_n: [1.0, 9.0, 1.0, 1.0], ..Default::default() };
        assert_eq!(over.check(&l), Err(Reject::OutOfRange));
        let sp = AttitudeSetpoint { thrust_n: -1.0, ..Default::default() };
        assert_eq!(sp.check(&l), Err(Reject::OutOfRange));
    }

    #[test]
    fn the_gate_wants_ticks_moving_forward_and_counts() {
        let l = limits();
        let s = RigState::default();
        let mut g = InputGate::default();
        assert_eq!(g.admit(&s, 0, &l), Ok(()));
        assert_eq!(g.admit(&s, 1, &l), Ok(()));
        assert_eq!(g.admit(&s, 1, &l), Err(Reject::Stale), "a repeat");
        assert_eq!(g.admit(&s, 0, &l), Err(Reject::Stale), "older");
        assert_eq!(g.admit(&s, 5, &l), Ok(()), "a gap is fine: the watchdogs judge it");
        let mut bad = s;
        bad.eta_rad[1] = f64::NAN;
        assert_eq!(g.admit(&bad, 6, &l), Err(Reject::NotFinite));
        assert_eq!(g.admit(&s, 6, &l), Ok(()), "a rejected sample does not advance the tick");
        assert_eq!((g.accepted, g.rejected), (4, 3));
        // Repeats of tick 6 stand for ticks 7, 8, … in turn.
        assert_eq!(g.admit(&s, 6, &l), Err(Reject::Stale));
        assert_eq!(g.stands_for(6, Reject::Stale), 7);
        assert_eq!(g.admit(&s, 6, &l), Err(Reject::Stale));
        assert_eq!(g.stands_for(6, Reject::Stale), 8);
        assert_eq!(g.stands_for(9, Reject::NotFinite), 9);
    }
}
