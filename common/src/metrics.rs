//! The run metrics (the run JSON's errors, effort and `case3`), accumulated online (allocation-free) from the
//! samples of each tick, so the simulator, the launcher and `kestrel report` compute
//! them the same way from the same samples.
//!
//! Position error: truth ξ − ξ_d, ξ_d the reference at the tick's time on the flight's
//! clock (what the position loop's setpoint carries, computed here so that a setpoint
//! a fault corrupted does not stand for the reference). Attitude error: truth η − η_d, where
//! η_d is the command-filtered attitude the inner loop tracks (published in
//! ctrl/actuator; on a tick whose published one is not finite, a fault's, the last
//! finite one), the yaw error wrapped to (−π, π].

use crate::config::{Config, ReferencePath};
use crate::math::wrap_pi;
use crate::reference::{FlightClock, ReferenceGenerator};
use crate::samples::{status, ActuatorCommand, AttitudeSetpoint, PlantTruth};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Case3Metrics {
    /// Horizontal 10 %→90 % rise time toward the goal, s (None: never got there).
    pub rise_time_s: Option<f64>,
    /// Overshoot past the goal along the initial direction, % of the start distance.
    pub overshoot_pct: f64,
    /// Largest per-axis distance from the goal while hovering before the first bump, m.
    pub hover_band_m: f64,
    /// Time after the last bump until the vehicle stays within the band, s
    /// (None: still outside at the end, or the run ended before the last bump).
    pub recovery_s: Option<f64>,
}

#[derive(Debug, Clone)]
struct Case3Tracker {
    goal: [f64; 3],
    band_m: f64,
    start_xy: Option<[f64; 2]>,
    d0: f64,
    t10: Option<f64>,
    t90: Option<f64>,
    overshoot: f64,
    hover_band: f64,
    first_bump_s: f64,
    last_bump_end_s: f64,
    last_outside_after_bumps: Option<f64>,
    outside_at_end: bool,
    seen_after_bumps: bool,
    window_start_s: f64,
}

impl Case3Tracker {
    fn update(&mut self, t: f64, pos: &[f64; 3]) {
        let start = *self.start_xy.get_or_insert([pos[0], pos[1]]);
        if self.d0 == 0.0 {
            self.d0 = ((start[0] - self.goal[0]).powi(2) + (start[1] - self.goal[1]).powi(2)).sqrt();
        }
        let dx = pos[0] - self.goal[0];
        let dy = pos[1] - self.goal[1];
        if self.d0 > 0.0 && t < self.first_bump_s {
            let d = (dx * dx + dy * dy).sqrt();
            if self.t10.is_none() && d <= 0.9 * self.d0 {
                self.t10 = Some(t);
            }
            if self.t90.is_none() && d <= 0.1 * self.d0 {
                self.t90 = Some(t);
            }
            // Progress along the start → goal line; beyond 1 is overshoot.
            let ux = (self.goal[0] - start[0]) / self.d0;
            let uy = (self.goal[1] - start[1]) / self.d0;
            let p = ((pos[0] - start[0]) * ux + (pos[1] - start[1]) * uy) / self.d0;
            self.overshoot = self.overshoot.max((p - 1.0) * 100.0);
        }
        let e = dx.abs().max(dy.abs()).max((pos[2] - self.goal[2]).abs());
        if t >= self.window_start_s && t < self.first_bump_s {
            self.hover_band = self.hover_band.max(e);
        }
        if t >= self.last_bump_end_s {
            self.seen_after_bumps = true;
            self.outside_at_end = e > self.band_m;
            if self.outside_at_end {
                self.last_outside_after_bumps = Some(t);
            }
        }
    }

    fn result(&self) -> Case3Metrics {
        Case3Metrics {
            rise_time_s: match (self.t10, self.t90) {
                (Some(a), Some(b)) => Some(b - a),
                _ => None,
            },
            overshoot_pct: self.overshoot.max(0.0),
            hover_band_m: self.hover_band,
            recovery_s: if self.outside_at_end || !self.seen_after_bumps {
                None
            } else {
                Some(self.last_outside_after_bumps.map_or(0.0, |t| t - self.last_bump_end_s))
            },
        }
    }
}

/// Position error ξ − ξ_d, m: truth against the reference of the same tick.
pub fn position_error_m(truth: &PlantTruth, sp: &AttitudeSetpoint) -> [f64; 3] {
    core::array::from_fn(|i| truth.pos_m[i] - sp.xi_d_m[i])
}

/// Attitude error η − η_d, rad, where η_d is the command-filtered attitude the inner
/// loop tracked (published in ctrl/actuator); the yaw error wrapped to (−π, π].
pub fn attitude_error_rad(truth: &PlantTruth, act: &ActuatorCommand) -> [f64; 3] {
    attitude_error_from(truth, &act.eta_d_rad)
}

fn attitude_error_from(truth: &PlantTruth, eta_d_rad: &[f64; 3]) -> [f64; 3] {
    let mut e: [f64; 3] = core::array::from_fn(|i| truth.eta_rad[i] - eta_d_rad[i]);
    e[2] = wrap_pi(e[2]);
    e
}

#[derive(Debug, Clone)]
pub struct Metrics {
    window_start_s: f64,
    n: u64,
    pos_max: [f64; 3],
    pos_sq: [f64; 3],
    att_max: [f64; 3],
    att_sq: [f64; 3],
    finite: bool,
    case3: Option<Case3Tracker>,
    reference: ReferenceGenerator,
    /// The reference's clock, as the position loop keeps it (from the plant's
    /// `DISARMED` bit), and the tick length.
    clock: FlightClock,
    dt_ns: u64,
    /// The newest finite η_d published.
    eta_d_rad: [f64; 3],
    effort: EffortTracker,
}

/// What the commands cost over the window: the figures a law's accuracy is weighed
/// against when laws are compared.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EffortSummary {
    /// ∫‖M‖ dt over the window, N·m·s: M = (l τ1, l τ2, c τ3), the moment of the
    /// wrench the mixer gave (ctrl/actuator's τ, the nominal l and c of `[vehicle]`).
    pub moment_integral_nm_s: f64,
    /// The window's mean collective thrust over the plant's weight m g (1 is hover).
    pub thrust_over_hover_mean: f64,
    /// The share of the window's ticks whose command the mixer clipped, in [0, 1].
    pub saturated_share: f64,
}

#[derive(Debug, Clone)]
struct EffortTracker {
    arm_m: f64,
    yaw_moment_m: f64,
    weight_n: f64,
    dt_s: f64,
    moment_integral: f64,
    thrust_sum: f64,
    saturated: u64,
}

impl EffortTracker {
    fn update(&mut self, act: &ActuatorCommand) {
        let t = &act.tau_n;
        let m = [self.arm_m * t[0], self.arm_m * t[1], self.yaw_moment_m * t[2]];
        let norm = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
        // A fault's non-finite command is no effort figure (the errors say it diverged).
        if norm.is_finite() && act.thrust_n.is_finite() {
            self.moment_integral += norm * self.dt_s;
            self.thrust_sum += act.thrust_n;
        }
        self.saturated += u64::from(act.status & status::SATURATED != 0);
    }

    fn summary(&self, n: u64) -> EffortSummary {
        let n = n.max(1) as f64;
        EffortSummary {
            moment_integral_nm_s: self.moment_integral,
            thrust_over_hover_mean: self.thrust_sum / n / self.weight_n,
            saturated_share: self.saturated as f64 / n,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorSummary {
    #[serde(with = "crate::results::nan_as_null")]
    pub pos_err_max_m: [f64; 3],
    #[serde(with = "crate::results::nan_as_null")]
    pub pos_err_rms_m: [f64; 3],
    #[serde(with = "crate::results::nan_as_null")]
    pub att_err_max_deg: [f64; 3],
    #[serde(with = "crate::results::nan_as_null")]
    pub att_err_rms_deg: [f64; 3],
}

impl Metrics {
    pub fn new(cfg: &Config) -> Self {
        // Validation gives [case3] to `kind = "hold"` only: its hold point is the goal.
        let hold_m = match cfg.reference.path {
            ReferencePath::Hold { hold_m } => Some(hold_m),
            _ => None,
        };
        let case3 = cfg.case3.as_ref().zip(hold_m).map(|(c, hold)| {
            let bumps = &cfg.plant.bump;
            Case3Tracker {
                goal: [hold[0], hold[1], cfg.reference.lift.to_m],
                band_m: c.band_m,
                start_xy: None,
                d0: 0.0,
                t10: None,
                t90: None,
                overshoot: 0.0,
                hover_band: 0.0,
                first_bump_s: bumps.iter().map(|b| b.start_s).fold(f64::INFINITY, f64::min),
                last_bump_end_s: bumps.iter().map(|b| b.start_s + b.duration_s).fold(0.0, f64::max),
                last_outside_after_bumps: None,
                outside_at_end: false,
                seen_after_bumps: false,
                window_start_s: cfg.run.window_start_s,
            }
        });
        Self {
            window_start_s: cfg.run.window_start_s,
            n: 0,
            pos_max: [0.0; 3],
            pos_sq: [0.0; 3],
            att_max: [0.0; 3],
            att_sq: [0.0; 3],
            finite: true,
            case3,
            reference: ReferenceGenerator::from_config(&cfg.reference),
            clock: FlightClock::new(cfg.motors.arming() == crate::config::ArmingMode::AtStart),
            dt_ns: cfg.dt_ns(),
            eta_d_rad: [0.0; 3],
            effort: EffortTracker {
                arm_m: cfg.vehicle.arm_m,
                yaw_moment_m: cfg.vehicle.yaw_moment_m,
                weight_n: cfg.plant.mass_kg * cfg.plant.gravity_m_s2,
                dt_s: cfg.run.dt_s,
                moment_integral: 0.0,
                thrust_sum: 0.0,
                saturated: 0,
            },
        }
    }

    /// One tick's truth and commands. The setpoint is not read: its ξ_d is the
    /// reference, computed here (see the module doc).
    pub fn update(&mut self, truth: &PlantTruth, _sp: &AttitudeSetpoint, act: &ActuatorCommand) {
        let t = truth.header.t_s();
        let stopped = truth.status & crate::samples::status::DISARMED != 0;
        self.clock.observe(stopped, truth.header.stamp_ns.saturating_sub(self.dt_ns));
        self.finite &= truth.pos_m.iter().chain(truth.eta_rad.iter()).all(|x| x.is_finite());
        if act.eta_d_rad.iter().all(|x| x.is_finite()) {
            self.eta_d_rad = act.eta_d_rad;
        }
        if let Some(c) = &mut self.case3 {
            c.update(t, &truth.pos_m);
        }
        if t < self.window_start_s {
            return;
        }
        self.n += 1;
        self.effort.update(act);
        let xi_d = self.reference.at(self.clock.t_s(truth.header.stamp_ns)).pos;
        let ep: [f64; 3] = core::array::from_fn(|i| truth.pos_m[i] - xi_d[i]);
        let ea = attitude_error_from(truth, &self.eta_d_rad);
        for i in 0..3 {
            let e = ep[i];
            self.pos_max[i] = self.pos_max[i].max(e.abs());
            self.pos_sq[i] += e * e;
            let a = ea[i].to_degrees();
            self.att_max[i] = self.att_max[i].max(a.abs());
            self.att_sq[i] += a * a;
        }
    }

    /// False once any state went non-finite (the run diverged).
    pub fn finite(&self) -> bool {
        self.finite
    }

    pub fn errors(&self) -> ErrorSummary {
        let n = self.n.max(1) as f64;
        let rms = |s: [f64; 3]| [(s[0] / n).sqrt(), (s[1] / n).sqrt(), (s[2] / n).sqrt()];
        ErrorSummary {
            pos_err_max_m: self.pos_max,
            pos_err_rms_m: rms(self.pos_sq),
            att_err_max_deg: self.att_max,
            att_err_rms_deg: rms(self.att_sq),
        }
    }

    pub fn case3(&self) -> Option<Case3Metrics> {
        self.case3.as_ref().map(Case3Tracker::result)
    }

    /// What the commands cost over the window.
    pub fn effort(&self) -> EffortSummary {
        self.effort.summary(self.n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_error_is_wrapped_the_short_way() {
        let truth = PlantTruth { eta_rad: [0.1, 0.0, 3.0], ..Default::default() };
        let act = ActuatorCommand { eta_d_rad: [0.0, 0.0, -3.0], ..Default::default() };
        let e = attitude_error_rad(&truth, &act);
        assert!((e[0] - 0.1).abs() < 1e-15);
        // 3 − (−3) = 6 rad is 6 − 2π ≈ −0.283 rad the short way round.
        assert!((e[2] - (6.0 - 2.0 * core::f64::consts::PI)).abs() < 1e-12, "{e:?}");
    }

    #[test]
    fn effort_integrates_the_moment_averages_the_thrust_and_counts_saturated_ticks_in_the_window() {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/case1.toml");
        let cfg = Config::load(&p).unwrap();
        let mut m = Metrics::new(&cfg);
        let dt = cfg.run.dt_s;
        let window = (cfg.run.window_start_s / dt).round() as u64;
        // Before the window: not counted. In it, 1000 ticks of τ = (1, 0, 10) N at
        // 1.5 m g, every other one clipped.
        for k in 0..window + 1000 {
            let h = crate::samples::Header::at_tick(k, cfg.dt_ns());
            let truth = PlantTruth { header: h, ..Default::default() };
            let sat = if k % 2 == 0 { status::SATURATED } else { 0 };
            let act = ActuatorCommand { header: h, status: status::VALID | sat, thrust_n: 1.5 * 9.8, tau_n: [1.0, 0.0, 10.0], ..Default::default() };
            m.update(&truth, &AttitudeSetpoint::default(), &act);
        }
        let e = m.effort();
        let moment = (0.225f64.powi(2) + 0.16f64.powi(2)).sqrt();
        assert!((e.moment_integral_nm_s - 1000.0 * dt * moment).abs() < 1e-9, "{e:?}");
        assert!((e.thrust_over_hover_mean - 1.5).abs() < 1e-12 && (e.saturated_share - 0.5).abs() < 1e-12, "{e:?}");
    }
}
