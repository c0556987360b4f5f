//! From a rotor's lift to the ESC pulse that asks for it.

use std::fmt;

/// The map from one rotor's lift to the ESC pulse width that commands it.
///
/// f = k_f ω² gives the rotor speed ω = √(f / k_f); the pulse is then linear in ω,
/// from `pulse_min_us` at ω = 0 to `pulse_max_us` at `omega_max_rad_s`. That assumes
/// a linear ESC: one whose steady-state speed is proportional to the pulse above its
/// minimum (true to first order of a closed-loop, governor-mode ESC; an open-loop ESC
/// that maps pulse to voltage is not linear, and would need a measured curve in its
/// place).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorCurve {
    /// Lift coefficient of f = k_f ω², N·s²/rad² (`vehicle.k_f`).
    pub k_f: f64,
    /// Smallest lift commanded while armed, N (`vehicle.f_min_n`).
    pub f_min_n: f64,
    /// Largest lift one motor gives, N (`vehicle.f_max_n`).
    pub f_max_n: f64,
    /// The pulse for ω = 0: motor stopped, and the ESC's arming/idle pulse, µs.
    pub pulse_min_us: u16,
    /// The pulse for ω = `omega_max_rad_s`, µs.
    pub pulse_max_us: u16,
    /// The rotor speed of `pulse_max_us`, rad/s; √(f_max / k_f) by default.
    pub omega_max_rad_s: f64,
}

/// Why a [`MotorCurve`] cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub enum CurveError {
    /// The named field is out of its range.
    Invalid {
        /// The field, e.g. `k_f`.
        field: &'static str,
        /// What it must be.
        must: &'static str,
    },
}

impl fmt::Display for CurveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CurveError::Invalid { field, must } => write!(f, "motor curve: {field} must be {must}"),
        }
    }
}

impl std::error::Error for CurveError {}

impl MotorCurve {
    /// A curve whose `pulse_max_us` is reached at f_max: ω_max = √(f_max / k_f).
    pub fn new(k_f: f64, f_min_n: f64, f_max_n: f64, pulse_min_us: u16, pulse_max_us: u16) -> Result<MotorCurve, CurveError> {
        let c = MotorCurve { k_f, f_min_n, f_max_n, pulse_min_us, pulse_max_us, omega_max_rad_s: (f_max_n / k_f).sqrt() };
        c.validate()?;
        Ok(c)
    }

    /// Checks every field: k_f > 0, 0 ≤ f_min < f_max (finite), pulse_min < pulse_max,
    /// ω_max > 0 (finite).
    pub fn validate(&self) -> Result<(), CurveError> {
        let bad = |field, must| Err(CurveError::Invalid { field, must });
        if !(self.k_f.is_finite() && self.k_f > 0.0) {
            return bad("k_f", "finite and > 0");
        }
        if !(self.f_min_n.is_finite() && self.f_min_n >= 0.0) {
            return bad("f_min_n", "finite and ≥ 0");
        }
        if !(self.f_max_n.is_finite() && self.f_max_n > self.f_min_n) {
            return bad("f_max_n", "finite and > f_min_n");
        }
        if self.pulse_min_us >= self.pulse_max_us {
            return bad("pulse_max_us", "> pulse_min_us");
        }
        if !(self.omega_max_rad_s.is_finite() && self.omega_max_rad_s > 0.0) {
            return bad("omega_max_rad_s", "finite and > 0");
        }
        Ok(())
    }

    /// The rotor speed for a lift, rad/s, after clamping the lift to [f_min, f_max]
    /// (the mixer's limits: a lift beyond them cannot or must not be commanded).
    /// Non-finite lift: 0 (see [`MotorCurve::pulse_us`]).
    pub fn omega_rad_s(&self, thrust_n: f64) -> f64 {
        if !thrust_n.is_finite() {
            return 0.0;
        }
        (thrust_n.clamp(self.f_min_n, self.f_max_n) / self.k_f).sqrt()
    }

    /// The pulse for a lift, µs, rounded to the nearest microsecond. A non-finite lift
    /// (a broken controller, not a big command) gives `pulse_min_us`: stop, never full.
    pub fn pulse_us(&self, thrust_n: f64) -> u16 {
        let frac = self.omega_rad_s(thrust_n) / self.omega_max_rad_s;
        if !frac.is_finite() {
            return self.pulse_min_us;
        }
        let span = f64::from(self.pulse_max_us - self.pulse_min_us);
        // frac ∈ [0, 1] after the clamp, so the sum stays within [pulse_min, pulse_max].
        self.pulse_min_us + (span * frac.clamp(0.0, 1.0)).round() as u16
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve() -> MotorCurve {
        MotorCurve::new(9.0e-6, 0.0, 8.0, 1000, 2000).unwrap()
    }

    #[test]
    fn hover_lift_maps_linearly_in_rotor_speed() {
        // By hand: ω_hover = √(2.45 / 9e-6) = 521.749 rad/s, ω_max = √(8 / 9e-6) = 942.809 rad/s,
        // 1000 + 1000 · 521.749 / 942.809 = 1553.40 → 1553 µs.
        let c = curve();
        assert!((c.omega_max_rad_s - 942.809).abs() < 1e-3);
        assert!((c.omega_rad_s(2.45) - 521.749).abs() < 1e-3);
        assert_eq!(c.pulse_us(2.45), 1553);
        assert_eq!(c.pulse_us(0.0), 1000);
        assert_eq!(c.pulse_us(8.0), 2000);
        // A quarter of f_max is half of ω_max.
        assert_eq!(c.pulse_us(2.0), 1500);
    }

    #[test]
    fn lift_is_clamped_and_non_finite_lift_stops_the_motor() {
        let c = curve();
        assert_eq!(c.pulse_us(100.0), 2000);
        assert_eq!(c.pulse_us(-3.0), 1000);
        assert_eq!(c.pulse_us(f64::NAN), 1000);
        assert_eq!(c.pulse_us(f64::INFINITY), 1000);
        assert_eq!(c.pulse_us(f64::NEG_INFINITY), 1000);
        // f_min = 0.5 N: √(0.5 / 8) = 0.25 of ω_max at the least.
        let idle = MotorCurve::new(9.0e-6, 0.5, 8.0, 1000, 2000).unwrap();
        assert_eq!(idle.pulse_us(0.0), 1250);
        assert_eq!(idle.pulse_us(f64::NAN), 1000);
    }

    #[test]
    fn a_lower_omega_max_saturates_the_pulse_before_f_max() {
        let c = MotorCurve { omega_max_rad_s: 471.4045, ..curve() }; // half of √(8 / 9e-6)
        assert_eq!(c.pulse_us(2.0), 2000);
        assert_eq!(c.pulse_us(0.5), 1500);
    }

    #[test]
    fn invalid_curves_name_their_field() {
        let e = |k_f, f_min, f_max, lo, hi| MotorCurve::new(k_f, f_min, f_max, lo, hi).unwrap_err().to_string();
        assert_eq!(e(0.0, 0.0, 8.0, 1000, 2000), "motor curve: k_f must be finite and > 0");
        assert_eq!(e(9e-6, -1.0, 8.0, 1000, 2000), "motor curve: f_min_n must be finite and ≥ 0");
        assert_eq!(e(9e-6, 8.0, 8.0, 1000, 2000), "motor curve: f_max_n must be finite and > f_min_n");
        assert_eq!(e(9e-6, 0.0, 8.0, 2000, 2000), "motor curve: pulse_max_us must be > pulse_min_us");
        let c = MotorCurve { omega_max_rad_s: f64::NAN, ..curve() };
        assert!(c.validate().is_err());
    }
}
