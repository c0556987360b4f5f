//! The reference generator: ξ_d(t), ξ̇_d(t), ξ̈_d(t) and ψ_d.
//!
//! Every path is built from the C^6 smooth step of `crate::math` so that
//! ξ_d, ξ̇_d and ξ̈_d never jump and the higher derivatives stay bounded (Remark 3).
//! The circle and the figure-eight start at the configured start point with their
//! phase rate ramped smoothly from zero; the lift is a smooth step in z.

use crate::config::{ReferenceConfig, ReferencePath};
use crate::math::{SmoothStep, Vec3};

/// The reference's clock: the flight's time, from the arming (the paper's t, 0 at the
/// lift-off), held at 0 while the motors are stopped. Beyond the paper, for
/// `motors.arming = "command"`: the vehicle waits on the ground for its arming, and
/// each arming starts the flight, and its path, afresh. Armed at the start (the
/// emulator's default, all the paper's runs) it is the run's clock, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlightClock {
    /// The stamp of the first tick flown armed; None while the motors are stopped.
    armed_at_ns: Option<u64>,
}

impl FlightClock {
    pub fn new(armed_at_start: bool) -> Self {
        Self { armed_at_ns: armed_at_start.then_some(0) }
    }

    /// Whether the motors are stopped at tick stamp `armed_from_ns` on: true when
    /// they were just armed (a new flight begins; `armed_from_ns` is its first tick).
    pub fn observe(&mut self, stopped: bool, armed_from_ns: u64) -> bool {
        match (stopped, self.armed_at_ns) {
            (true, _) => {
                self.armed_at_ns = None;
                false
            }
            (false, None) => {
                self.armed_at_ns = Some(armed_from_ns);
                true
            }
            (false, Some(_)) => false,
        }
    }

    /// The flight's time at tick stamp `stamp_ns`, s.
    pub fn t_s(&self, stamp_ns: u64) -> f64 {
        // With armed_at 0 this is `Header::t_s` exactly.
        self.armed_at_ns.map_or(0.0, |a| stamp_ns.saturating_sub(a) as f64 * 1e-9)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    pub pos: Vec3,
    pub vel: Vec3,
    pub acc: Vec3,
    pub yaw_rad: f64,
}

#[derive(Debug, Clone, Copy)]
enum Horizontal {
    Hold { p: [f64; 2] },
    Step { from: [f64; 2], to: [f64; 2], start_s: f64, duration_s: f64 },
    Circle { center: [f64; 2], radius_m: f64, phase: Phase },
    Figure8 { start: [f64; 2], size_m: f64, phase: Phase },
}

/// θ(t): zero until `start_s`, then its rate ramps 0 → ω over `ramp_s` by the smooth
/// step, then constant: θ̇ = ω S(u), θ = ω T P(u), with P the integral of S.
#[derive(Debug, Clone, Copy)]
struct Phase {
    omega: f64,
    start_s: f64,
    ramp_s: f64,
}

impl Phase {
    /// (θ, θ̇, θ̈)
    fn at(&self, s: &SmoothStep, t: f64) -> (f64, f64, f64) {
        let u = (t - self.start_s) / self.ramp_s;
        (
            self.omega * self.ramp_s * s.integral(u),
            self.omega * s.deriv(u, 0),
            self.omega * s.deriv(u, 1) / self.ramp_s,
        )
    }
}

#[derive(Debug, Clone, Copy)]
pub struct ReferenceGenerator {
    s: SmoothStep,
    h: Horizontal,
    lift_from: f64,
    lift_to: f64,
    lift_start: f64,
    lift_dur: f64,
    yaw_rad: f64,
}

impl ReferenceGenerator {
    pub fn from_config(r: &ReferenceConfig) -> Self {
        let h = match &r.path {
            ReferencePath::Hold { hold_m } => Horizontal::Hold { p: *hold_m },
            ReferencePath::Step(st) => {
                Horizontal::Step { from: r.start_m, to: st.to_m, start_s: st.start_s, duration_s: st.duration_s }
            }
            ReferencePath::Circle(c) => Horizontal::Circle {
                // The start point is the circle's θ = 0 point.
                center: [r.start_m[0] - c.radius_m, r.start_m[1]],
                radius_m: c.radius_m,
                phase: Phase { omega: 2.0 * core::f64::consts::PI / c.period_s, start_s: c.start_s, ramp_s: c.ramp_s },
            },
            ReferencePath::Figure8(c) => Horizontal::Figure8 {
                start: r.start_m,
                size_m: c.size_m,
                phase: Phase { omega: 2.0 * core::f64::consts::PI / c.period_s, start_s: c.start_s, ramp_s: c.ramp_s },
            },
        };
        Self {
            s: SmoothStep::new(),
            h,
            lift_from: r.lift.from_m,
            lift_to: r.lift.to_m,
            lift_start: r.lift.start_s,
            lift_dur: r.lift.duration_s,
            yaw_rad: r.yaw_deg.to_radians(),
        }
    }

    pub fn at(&self, t: f64) -> RefPoint {
        let s = &self.s;
        let mut pos = Vec3::zeros();
        let mut vel = Vec3::zeros();
        let mut acc = Vec3::zeros();
        match self.h {
            Horizontal::Hold { p } => {
                pos.x = p[0];
                pos.y = p[1];
            }
            Horizontal::Step { from, to, start_s, duration_s } => {
                let u = (t - start_s) / duration_s;
                for i in 0..2 {
                    let d = to[i] - from[i];
                    pos[i] = from[i] + d * s.deriv(u, 0);
                    vel[i] = d * s.deriv(u, 1) / duration_s;
                    acc[i] = d * s.deriv(u, 2) / (duration_s * duration_s);
                }
            }
            Horizontal::Circle { center, radius_m: r, phase } => {
                let (th, w, wd) = phase.at(s, t);
                let (sn, cs) = th.sin_cos();
                pos.x = center[0] + r * cs;
                pos.y = center[1] + r * sn;
                vel.x = -r * sn * w;
                vel.y = r * cs * w;
                acc.x = -r * cs * w * w - r * sn * wd;
                acc.y = -r * sn * w * w + r * cs * wd;
            }
            Horizontal::Figure8 { start, size_m: a, phase } => {
                let (th, w, wd) = phase.at(s, t);
                let (s1, c1) = th.sin_cos();
                let (s2, c2) = (2.0 * th).sin_cos();
                pos.x = start[0] + a * s1;
                pos.y = start[1] + 0.5 * a * s2;
                vel.x = a * c1 * w;
                vel.y = a * c2 * w;
                acc.x = -a * s1 * w * w + a * c1 * wd;
                acc.y = -2.0 * a * s2 * w * w + a * c2 * wd;
            }
        }
        let u = (t - self.lift_start) / self.lift_dur;
        let dz = self.lift_to - self.lift_from;
        pos.z = self.lift_from + dz * s.deriv(u, 0);
        vel.z = dz * s.deriv(u, 1) / self.lift_dur;
        acc.z = dz * s.deriv(u, 2) / (self.lift_dur * self.lift_dur);
        RefPoint { pos, vel, acc, yaw_rad: self.yaw_rad }
    }
}

/// A number for a person: fixed point when moderate, scientific when huge.
fn readable(x: f64) -> String {
    if x.abs() < 1e6 { format!("{x:.3}") } else { format!("{x:.3e}") }
}

/// Where a reference path cannot be flown, found by evaluating it before the flight:
/// the config field to blame and what is wrong, for a `ConfigError`.
#[derive(Debug, Clone, PartialEq)]
pub struct PathProblem {
    pub field: String,
    pub message: String,
}

/// Fly the path on paper at every tick (at most 10⁶ evaluations, evenly spaced, for
/// very long runs): ξ_d, ξ̇_d and ξ̈_d must be finite, and ξ_d inside the position box
/// the position loop checks its own input against (a path outside it would have every
/// nav sample rejected). Large but finite parameters (a radius of 1e308 m) overflow
/// here, named, instead of in the flight's metrics.
pub fn check_path(r: &ReferenceConfig, duration_s: f64, dt_s: f64, box_m: [f64; 3]) -> Result<(), PathProblem> {
    let g = ReferenceGenerator::from_config(r);
    let steps = (duration_s / dt_s).round().max(1.0) as u64;
    let stride = steps.div_ceil(1_000_000).max(1);
    let table = format!("reference.{}", r.path.kind().as_str());
    let field = |table: &str| if matches!(r.path, ReferencePath::Hold { .. }) { "reference".to_string() } else { table.to_string() };
    let mut k = 0;
    while k <= steps {
        let t = k as f64 * dt_s;
        let p = g.at(t);
        for (what, v) in [("ξ_d", p.pos), ("ξ̇_d", p.vel), ("ξ̈_d", p.acc)] {
            if let Some(i) = (0..3).find(|&i| !v[i].is_finite()) {
                return Err(PathProblem {
                    field: field(&table),
                    message: format!("the path overflows: {what}[{i}] = {} at t = {t} s", v[i]),
                });
            }
        }
        if let Some(i) = (0..3).find(|&i| p.pos[i].abs() > box_m[i]) {
            return Err(PathProblem {
                field: field(&table),
                message: format!(
                    "the path leaves failsafe.position_box_m: ξ_d[{i}] = {} m at t = {t} s (box ±{} m)",
                    readable(p.pos[i]),
                    box_m[i]
                ),
            });
        }
        k += stride;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{CircleRef, Figure8Ref, LiftConfig, StepRef};

    fn base(path: ReferencePath) -> ReferenceConfig {
        ReferenceConfig {
            start_m: [0.5, -0.5],
            yaw_deg: 0.0,
            lift: LiftConfig { from_m: 0.0, to_m: 1.0, start_s: 0.0, duration_s: 5.0 },
            path,
        }
    }

    fn hold() -> ReferencePath {
        ReferencePath::Hold { hold_m: [0.5, -0.5] }
    }
    fn step() -> ReferencePath {
        ReferencePath::Step(StepRef { to_m: [2.0, 1.0], start_s: 3.0, duration_s: 4.0 })
    }
    fn circle() -> ReferencePath {
        ReferencePath::Circle(CircleRef { radius_m: 10.0, period_s: 40.0, start_s: 10.0, ramp_s: 10.0 })
    }
    fn figure8() -> ReferencePath {
        ReferencePath::Figure8(Figure8Ref { size_m: 3.0, period_s: 30.0, start_s: 2.0, ramp_s: 6.0 })
    }

    #[test]
    fn a_path_that_overflows_or_leaves_the_box_is_named() {
        let box_m = [1000.0, 1000.0, 500.0];
        assert_eq!(check_path(&base(circle()), 140.0, 0.002, box_m), Ok(()));
        let huge = ReferencePath::Circle(CircleRef { radius_m: 100.0, period_s: 1e-307, start_s: 10.0, ramp_s: 10.0 });
        let e = check_path(&base(huge), 140.0, 0.002, box_m).unwrap_err();
        assert_eq!(e.field, "reference.circle");
        assert!(e.message.contains("the path overflows"), "{}", e.message);
        let wide = ReferencePath::Circle(CircleRef { radius_m: 600.0, period_s: 40.0, start_s: 10.0, ramp_s: 10.0 });
        let e = check_path(&base(wide), 140.0, 0.002, box_m).unwrap_err();
        assert!(e.message.contains("leaves failsafe.position_box_m: ξ_d[0] = -"), "{}", e.message);
        let e = check_path(&base(ReferencePath::Circle(CircleRef { radius_m: 1e308, period_s: 40.0, start_s: 10.0, ramp_s: 10.0 })), 140.0, 0.002, box_m).unwrap_err();
        assert!(e.message.contains("= 8.618e280 m"), "huge numbers in scientific notation: {}", e.message);
        let far = ReferencePath::Hold { hold_m: [0.5, 2000.0] };
        assert_eq!(check_path(&base(far), 10.0, 0.002, box_m).unwrap_err().field, "reference");
    }

    fn check_fd(g: &ReferenceGenerator, t_end: f64) {
        let h = 1e-5;
        let mut t = 0.013;
        while t < t_end {
            let (a, b, c) = (g.at(t - h), g.at(t), g.at(t + h));
            for i in 0..3 {
                let fd_v = (c.pos[i] - a.pos[i]) / (2.0 * h);
                let fd_a = (c.vel[i] - a.vel[i]) / (2.0 * h);
                assert!((fd_v - b.vel[i]).abs() < 1e-6 * (1.0 + b.vel[i].abs()), "vel[{i}] at {t}: {fd_v} vs {}", b.vel[i]);
                assert!((fd_a - b.acc[i]).abs() < 1e-5 * (1.0 + b.acc[i].abs()), "acc[{i}] at {t}: {fd_a} vs {}", b.acc[i]);
            }
            t += 0.0973;
        }
    }

    /// ξ_d, ξ̇_d, ξ̈_d never jump: sample finely and bound the change per step.
    fn check_continuous(g: &ReferenceGenerator, t_end: f64) {
        let dt = 1e-4;
        let mut prev = g.at(0.0);
        let mut t = dt;
        while t < t_end {
            let p = g.at(t);
            for i in 0..3 {
                assert!((p.pos[i] - prev.pos[i]).abs() < 1e-2 * dt * 1e2 + 1e-3, "pos jump at {t}");
                assert!((p.vel[i] - prev.vel[i]).abs() < 1e-3, "vel jump at {t}");
                assert!((p.acc[i] - prev.acc[i]).abs() < 1e-3, "acc jump at {t}");
            }
            prev = p;
            t += dt;
        }
    }

    #[test]
    fn every_reference_derivative_matches_finite_differences() {
        for path in [hold(), step(), circle(), figure8()] {
            let g = ReferenceGenerator::from_config(&base(path));
            check_fd(&g, 40.0);
            check_continuous(&g, 25.0);
        }
    }

    #[test]
    fn circle_starts_at_the_start_point_at_rest_and_reaches_full_speed() {
        let g = ReferenceGenerator::from_config(&base(circle()));
        let p0 = g.at(0.0);
        assert!((p0.pos.x - 0.5).abs() < 1e-12 && (p0.pos.y + 0.5).abs() < 1e-12);
        assert_eq!(p0.vel, Vec3::zeros());
        let p = g.at(30.0);
        let speed = (p.vel.x.powi(2) + p.vel.y.powi(2)).sqrt();
        assert!((speed - 10.0 * 2.0 * core::f64::consts::PI / 40.0).abs() < 1e-9);
        let r = ((p.pos.x - (0.5 - 10.0)).powi(2) + (p.pos.y + 0.5).powi(2)).sqrt();
        assert!((r - 10.0).abs() < 1e-9);
        assert!((p.pos.z - 1.0).abs() < 1e-12 && p.vel.z == 0.0);
    }

    #[test]
    fn hold_and_step_end_where_they_say() {
        let g = ReferenceGenerator::from_config(&base(ReferencePath::Hold { hold_m: [0.0, 0.0] }));
        assert_eq!(g.at(50.0).pos, Vec3::new(0.0, 0.0, 1.0));
        let g = ReferenceGenerator::from_config(&base(step()));
        let p = g.at(7.5).pos;
        assert!((p.x - 2.0).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_flight_clock_is_the_runs_when_armed_at_the_start_and_restarts_at_each_arming() {
        let mut c = FlightClock::new(true);
        for k in [0u64, 1, 7, 12_345] {
            assert!(!c.observe(false, k * 2_000_000));
            assert_eq!(c.t_s(k * 2_000_000).to_bits(), crate::samples::Header::at_tick(k, 2_000_000).t_s().to_bits());
        }
        let mut c = FlightClock::new(false);
        assert!(!c.observe(true, 0));
        assert_eq!(c.t_s(4_000_000), 0.0, "held at 0 on the ground");
        assert!(c.observe(false, 10_000_000), "armed: a flight begins");
        assert!(!c.observe(false, 12_000_000));
        assert!((c.t_s(12_000_000) - 0.002).abs() < 1e-15);
        assert!(!c.observe(true, 20_000_000));
        assert_eq!(c.t_s(22_000_000), 0.0);
        assert!(c.observe(false, 30_000_000), "re-armed: a new flight");
        assert_eq!(c.t_s(30_000_000), 0.0);
    }
}
