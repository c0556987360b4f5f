//! `[reference]`: the path the position loop tracks — ξ_d(t) horizontally, a smooth
//! lift in z, and a constant yaw ψ_d.
//!
//! The file names the path by `kind` and configures it in the table of that name
//! (`kind = "circle"` with `[reference.circle]`). In memory the path is one enum
//! variant holding its own parameters, so no code has to trust that the table is there.

use super::validate::Validator;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Which path: the TOML `reference.kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// Hold a point (`reference.hold_m`).
    Hold,
    /// A smooth step (`[reference.step]`).
    Step,
    /// A circle (`[reference.circle]`).
    Circle,
    /// A figure-eight (`[reference.figure8]`).
    Figure8,
}

impl ReferenceKind {
    /// The TOML spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            ReferenceKind::Hold => "hold",
            ReferenceKind::Step => "step",
            ReferenceKind::Circle => "circle",
            ReferenceKind::Figure8 => "figure8",
        }
    }

    /// The `[reference]` key that configures this kind.
    fn key(&self) -> &'static str {
        match self {
            ReferenceKind::Hold => "hold_m",
            k => k.as_str(),
        }
    }
}

/// The reference, checked to describe exactly one path. It is read and written in
/// the TOML layout (`kind` plus that kind's table) through a private raw struct.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "RawReference", into = "RawReference")]
pub struct ReferenceConfig {
    /// Horizontal start point of the path, m; the step, circle and figure-eight leave
    /// from it (default [0, 0]).
    pub start_m: [f64; 2],
    /// Constant yaw reference ψ_d, deg (default 0).
    pub yaw_deg: f64,
    /// z_d(t), a smooth step up.
    pub lift: LiftConfig,
    /// The horizontal path and its parameters.
    pub path: ReferencePath,
}

/// The horizontal path ξ_d(t) and its parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferencePath {
    /// Stay at one point, m.
    Hold { hold_m: [f64; 2] },
    /// A smooth step from `start_m`.
    Step(StepRef),
    /// A circle through `start_m`.
    Circle(CircleRef),
    /// A figure-eight through `start_m`.
    Figure8(Figure8Ref),
}

impl ReferencePath {
    /// The `reference.kind` that names this path.
    pub fn kind(&self) -> ReferenceKind {
        match self {
            ReferencePath::Hold { .. } => ReferenceKind::Hold,
            ReferencePath::Step(_) => ReferenceKind::Step,
            ReferencePath::Circle(_) => ReferenceKind::Circle,
            ReferencePath::Figure8(_) => ReferenceKind::Figure8,
        }
    }
}

/// z_d(t): a smooth step from `from_m` to `to_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiftConfig {
    /// Height before the lift, m, ≥ 0 (default 0).
    #[serde(default)]
    pub from_m: f64,
    /// Height after the lift, m, ≥ 0 (default 1.0).
    #[serde(default = "d_lift_to")]
    pub to_m: f64,
    /// When the lift starts, s (default 0).
    #[serde(default)]
    pub start_s: f64,
    /// How long it takes, s (default 5.0).
    #[serde(default = "d_lift_dur")]
    pub duration_s: f64,
}

impl Default for LiftConfig {
    fn default() -> Self {
        Self { from_m: 0.0, to_m: d_lift_to(), start_s: 0.0, duration_s: d_lift_dur() }
    }
}

fn d_lift_to() -> f64 { 1.0 }
fn d_lift_dur() -> f64 { 5.0 }

/// `kind = "step"`: a smooth step of the horizontal position from `start_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRef {
    /// Where the step ends, m (required).
    pub to_m: [f64; 2],
    /// When it starts, s (required).
    pub start_s: f64,
    /// How long it takes, s (required).
    pub duration_s: f64,
}

/// `kind = "circle"`: a circle whose θ = 0 point is `start_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleRef {
    /// Radius, m (required).
    pub radius_m: f64,
    /// One lap at full speed, s (required).
    pub period_s: f64,
    /// Tracking starts here, s (required; the paper: after ~10 s of initialisation).
    pub start_s: f64,
    /// The phase rate ramps smoothly from 0 to 2π/period over this long, s (required).
    pub ramp_s: f64,
}

/// `kind = "figure8"`: a figure-eight (a 1:2 Lissajous curve) through `start_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Figure8Ref {
    /// Half-width in x, m; the lobes are half as tall in y (required).
    pub size_m: f64,
    /// One figure-eight at full speed, s (required).
    pub period_s: f64,
    /// Tracking starts here, s (required).
    pub start_s: f64,
    /// The phase rate ramps smoothly from 0 to 2π/period over this long, s (required).
    pub ramp_s: f64,
}

/// `[reference]` as written: the kind, and a slot for every kind's table.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReference {
    /// `hold`, `step`, `circle` or `figure8` (required).
    kind: ReferenceKind,
    /// [`ReferenceConfig::start_m`].
    #[serde(default)]
    start_m: [f64; 2],
    /// [`ReferenceConfig::yaw_deg`].
    #[serde(default)]
    yaw_deg: f64,
    /// [`ReferenceConfig::lift`].
    #[serde(default)]
    lift: LiftConfig,
    /// `kind = "hold"` only: the horizontal point to hold, m (default: start_m).
    hold_m: Option<[f64; 2]>,
    /// `kind = "step"` only, and then required.
    step: Option<StepRef>,
    /// `kind = "circle"` only, and then required.
    circle: Option<CircleRef>,
    /// `kind = "figure8"` only, and then required.
    figure8: Option<Figure8Ref>,
}

/// A `[reference]` table that does not describe exactly one path. Serde carries only
/// the text out of `try_from`, so it is phrased like serde's own "missing field `x`":
/// `Config::parse` then names the key, under `reference`, and its line.
#[derive(Debug)]
pub(super) enum ShapeError {
    /// `kind` names a path whose table is absent (never `hold`: hold_m defaults).
    Missing(ReferenceKind),
    /// A table (or `hold_m`) for another kind than `kind` is present.
    Foreign { kind: ReferenceKind, other: ReferenceKind },
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShapeError::Missing(k) => {
                write!(f, "missing field `{0}`: kind = \"{0}\" needs a [reference.{0}] table", k.as_str())
            }
            ShapeError::Foreign { kind, other } => {
                let what = match other {
                    ReferenceKind::Hold => "hold_m".to_string(),
                    k => format!("[reference.{}]", k.as_str()),
                };
                write!(f, "unexpected field `{}`: {what} is for kind = \"{}\", not \"{}\"", other.key(), other.as_str(),
                    kind.as_str())
            }
        }
    }
}

impl TryFrom<RawReference> for ReferenceConfig {
    type Error = ShapeError;

    fn try_from(r: RawReference) -> Result<Self, ShapeError> {
        let kind = r.kind;
        // Another kind's table would be silently ignored: most likely a typo in `kind`.
        let present = [
            (ReferenceKind::Hold, r.hold_m.is_some()),
            (ReferenceKind::Step, r.step.is_some()),
            (ReferenceKind::Circle, r.circle.is_some()),
            (ReferenceKind::Figure8, r.figure8.is_some()),
        ];
        if let Some((other, _)) = present.into_iter().find(|&(k, there)| there && k != kind) {
            return Err(ShapeError::Foreign { kind, other });
        }
        let missing = ShapeError::Missing(kind);
        let path = match kind {
            ReferenceKind::Hold => ReferencePath::Hold { hold_m: r.hold_m.unwrap_or(r.start_m) },
            ReferenceKind::Step => ReferencePath::Step(r.step.ok_or(missing)?),
            ReferenceKind::Circle => ReferencePath::Circle(r.circle.ok_or(missing)?),
            ReferenceKind::Figure8 => ReferencePath::Figure8(r.figure8.ok_or(missing)?),
        };
        Ok(Self { start_m: r.start_m, yaw_deg: r.yaw_deg, lift: r.lift, path })
    }
}

impl From<ReferenceConfig> for RawReference {
    fn from(c: ReferenceConfig) -> Self {
        let mut r = RawReference {
            kind: c.path.kind(),
            start_m: c.start_m,
            yaw_deg: c.yaw_deg,
            lift: c.lift,
            hold_m: None,
            step: None,
            circle: None,
            figure8: None,
        };
        match c.path {
            ReferencePath::Hold { hold_m } => r.hold_m = Some(hold_m),
            ReferencePath::Step(s) => r.step = Some(s),
            ReferencePath::Circle(s) => r.circle = Some(s),
            ReferencePath::Figure8(s) => r.figure8 = Some(s),
        }
        r
    }
}

impl ReferenceConfig {
    pub(super) fn validate(&self, v: &mut Validator) {
        v.finite_arr("reference.start_m", &self.start_m);
        v.finite("reference.yaw_deg", self.yaw_deg);
        self.lift.validate(v);
        match &self.path {
            ReferencePath::Hold { hold_m } => v.finite_arr("reference.hold_m", hold_m),
            ReferencePath::Step(s) => {
                v.finite_arr("reference.step.to_m", &s.to_m);
                v.nonneg("reference.step.start_s", s.start_s);
                v.pos("reference.step.duration_s", s.duration_s);
            }
            ReferencePath::Circle(c) => {
                v.pos("reference.circle.radius_m", c.radius_m);
                v.pos("reference.circle.period_s", c.period_s);
                v.nonneg("reference.circle.start_s", c.start_s);
                v.pos("reference.circle.ramp_s", c.ramp_s);
            }
            ReferencePath::Figure8(c) => {
                v.pos("reference.figure8.size_m", c.size_m);
                v.pos("reference.figure8.period_s", c.period_s);
                v.nonneg("reference.figure8.start_s", c.start_s);
                v.pos("reference.figure8.ramp_s", c.ramp_s);
            }
        }
    }
}

impl LiftConfig {
    fn validate(&self, v: &mut Validator) {
        v.check("reference.lift.to_m", self.to_m >= 0.0 && self.to_m.is_finite(), "must be ≥ 0");
        v.check("reference.lift.from_m", self.from_m >= 0.0 && self.from_m.is_finite(), "must be ≥ 0");
        v.nonneg("reference.lift.start_s", self.start_s);
        v.pos("reference.lift.duration_s", self.duration_s);
    }
}
