//! The 3D view of a flight, like the paper's virtual simulator clients: the
//! world → body transform (`/tf`, `foxglove.FrameTransform`) and a scene
//! (`/scene`, `foxglove.SceneUpdate`) with the airframe (arms and rotors, locked to
//! the body frame), the reference path and the flown path. Both are protobuf, the
//! Foxglove SDK's well-known schemas, so Foxglove's 3D panel shows them as they are.
//!
//! Pure: plant truth in, encoded messages out, at the view's own rates on the
//! samples' stamps. The logger records them; the ground link serves them live; both
//! use this one type, so a live connection and a log show the same scene.
//! Allocation-free once built: the messages are kept and only their numbers change,
//! and the flown path's storage is reserved for the whole flight.

#![forbid(unsafe_code)]

use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, LinePrimitive, Point3, Pose, Quaternion, SceneEntity,
    SceneUpdate, Timestamp, Vector3,
};
use foxglove::Encode;
use kestrel_common::config::Config;
use kestrel_common::samples::PlantTruth;
use kestrel_common::reference::ReferenceGenerator;

/// The inertial frame (ξ, z up) and the vehicle's body frame.
pub const WORLD_FRAME: &str = "world";
pub const BODY_FRAME: &str = "body";
/// The topics of the 3D view (beside the topology's own).
pub const TF_TOPIC: &str = "/tf";
pub const SCENE_TOPIC: &str = "/scene";

/// The flown path a scene carries: its last this many seconds.
pub const FLOWN_PATH_S: f64 = 120.0;
/// The most points of the reference path a scene carries.
pub const REFERENCE_POINTS: usize = 2001;

/// How often each part of the view is sent, on the samples' stamps. The transform
/// at 50 Hz is smooth to the eye and a tenth of the 500 Hz truth; the scene (whole
/// paths, tens of kB at the end of a flight) once a second, with the reference
/// path, which does not change, every fifth time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewRates {
    pub tf_hz: f64,
    pub scene_hz: f64,
    /// Points a second on the flown path.
    pub path_hz: f64,
    /// The reference path goes out with every n-th scene.
    pub reference_every: u32,
}

impl Default for ViewRates {
    fn default() -> Self {
        Self { tf_hz: 50.0, scene_hz: 1.0, path_hz: 10.0, reference_every: 5 }
    }
}

/// A schema of the view, for a channel: name, encoding ("protobuf"), data.
pub struct ViewSchema {
    pub name: String,
    pub encoding: String,
    pub data: &'static [u8],
}

fn schema_of<T: Encode>() -> ViewSchema {
    let s = T::get_schema().expect("the SDK's well-known types have schemas");
    let data = match s.data {
        std::borrow::Cow::Borrowed(b) => b,
        // The SDK's descriptors are static; keep it that way rather than leak.
        std::borrow::Cow::Owned(_) => unreachable!("foxglove's well-known schemas are static descriptors"),
    };
    ViewSchema { name: s.name, encoding: s.encoding, data }
}

pub fn tf_schema() -> ViewSchema {
    schema_of::<FrameTransform>()
}

pub fn scene_schema() -> ViewSchema {
    schema_of::<SceneUpdate>()
}

/// One encoded message of the view.
pub enum ViewMessage<'a> {
    Tf(&'a [u8]),
    Scene(&'a [u8]),
}

/// Rate gate on stamps: passes a stamp once `period_ns` has gone since the last one
/// it passed (the first always passes). 0 Hz passes every stamp.
#[derive(Debug, Clone, Copy)]
pub struct RateGate {
    period_ns: u64,
    last_ns: Option<u64>,
}

impl RateGate {
    pub fn new(hz: f64) -> Self {
        let period_ns = if hz > 0.0 { (1e9 / hz).round() as u64 } else { 0 };
        Self { period_ns, last_ns: None }
    }

    pub fn pass(&mut self, stamp_ns: u64) -> bool {
        match self.last_ns {
            // A stamp that went back (a new run, a replay) starts the gate again.
            Some(l) if stamp_ns >= l && stamp_ns - l < self.period_ns => false,
            _ => {
                self.last_ns = Some(stamp_ns);
                true
            }
        }
    }
}

/// Passes samples at `hz` on average: a sample is due once its stamp reaches the
/// previous due time plus the period, so a 60 Hz stream of 500 Hz ticks alternates 8
/// and 9 ticks (16 and 18 ms) rather than falling to every 9th (55.6 Hz).
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    period_ns: u64,
    next_ns: Option<u64>,
}

impl Pacer {
    pub fn new(hz: f64) -> Self {
        Self { period_ns: (1e9 / hz).round() as u64, next_ns: None }
    }

    pub fn pass(&mut self, stamp_ns: u64) -> bool {
        match self.next_ns {
            // Not yet due.
            Some(next) if stamp_ns < next && next - stamp_ns <= self.period_ns => false,
            // Due: the next is a period after this one's due time, not its stamp.
            Some(next) if stamp_ns >= next && stamp_ns - next < self.period_ns => {
                self.next_ns = Some(next + self.period_ns);
                true
            }
            // The first sample, a stamp that went back (a new run) or far ahead (a gap).
            _ => {
                self.next_ns = Some(stamp_ns + self.period_ns);
                true
            }
        }
    }
}

/// Rotation of η = (φ, θ, ψ), ZYX (yaw, then pitch, then roll), as a unit quaternion.
pub fn quaternion_of(eta_rad: &[f64; 3]) -> Quaternion {
    let (sr, cr) = (0.5 * eta_rad[0]).sin_cos();
    let (sp, cp) = (0.5 * eta_rad[1]).sin_cos();
    let (sy, cy) = (0.5 * eta_rad[2]).sin_cos();
    Quaternion {
        w: cr * cp * cy + sr * sp * sy,
        x: sr * cp * cy - cr * sp * sy,
        y: cr * sp * cy + sr * cp * sy,
        z: cr * cp * sy - sr * sp * cy,
    }
}

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn v3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn pose(x: f64, y: f64, z: f64, yaw_rad: f64) -> Pose {
    Pose { position: Some(v3(x, y, z)), orientation: Some(quaternion_of(&[0.0, 0.0, yaw_rad])) }
}

/// The rotor positions in the body frame, from the mixer of eq. (2): rotors 3 and 4
/// lift +y (positive roll torque τ1), rotors 1 and 4 lift +x (negative pitch torque
/// τ2 about y, z up): an X frame, each rotor `arm_m` from the centre.
pub fn rotor_positions(arm_m: f64) -> [[f64; 2]; 4] {
    let d = arm_m * std::f64::consts::FRAC_1_SQRT_2;
    [[d, -d], [-d, -d], [-d, d], [d, d]]
}

fn airframe(arm_m: f64) -> SceneEntity {
    let grey = Color { r: 0.25, g: 0.25, b: 0.28, a: 1.0 };
    let mut e = SceneEntity {
        frame_id: BODY_FRAME.into(),
        id: "airframe".into(),
        frame_locked: true,
        ..Default::default()
    };
    e.cubes.push(CubePrimitive { pose: Some(pose(0.0, 0.0, 0.0, 0.0)), size: Some(v3(0.12, 0.12, 0.05)), color: Some(grey) });
    for (i, [x, y]) in rotor_positions(arm_m).into_iter().enumerate() {
        // An arm from the centre to the rotor, as a thin box along its diagonal.
        e.cubes.push(CubePrimitive {
            pose: Some(pose(0.5 * x, 0.5 * y, 0.0, y.atan2(x))),
            size: Some(v3(arm_m, 0.02, 0.015)),
            color: Some(grey),
        });
        // Rotors 1 and 4 (+x, the nose) red, the others blue: the heading reads at a glance.
        let c = if i == 0 || i == 3 { Color { r: 0.85, g: 0.2, b: 0.15, a: 0.8 } } else { Color { r: 0.2, g: 0.4, b: 0.85, a: 0.8 } };
        e.cylinders.push(CylinderPrimitive {
            pose: Some(pose(x, y, 0.02, 0.0)),
            size: Some(v3(0.2, 0.2, 0.01)),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: Some(c),
        });
    }
    e
}

fn line(color: Color, capacity: usize) -> LinePrimitive {
    LinePrimitive {
        r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
        pose: Some(pose(0.0, 0.0, 0.0, 0.0)),
        thickness: 0.04,
        scale_invariant: false,
        points: Vec::with_capacity(capacity),
        color: Some(color),
        ..Default::default()
    }
}

fn path_entity(id: &str, l: LinePrimitive) -> SceneEntity {
    let mut e = SceneEntity { frame_id: WORLD_FRAME.into(), id: id.into(), ..Default::default() };
    e.lines.push(l);
    e
}

/// The 3D view of one flight.
pub struct SceneView {
    rates: ViewRates,
    tf_gate: RateGate,
    scene_gate: RateGate,
    path_gate: RateGate,
    scenes_sent: u32,
    /// Points kept on the flown path.
    path_capacity: usize,
    tf: FrameTransform,
    /// Airframe and flown path (index 0, 1); the reference path apart (sent less often).
    scene: SceneUpdate,
    with_reference: SceneUpdate,
    buf: Vec<u8>,
}

impl SceneView {
    pub fn new(cfg: &Config, rates: ViewRates) -> Self {
        let duration_s = cfg.run.duration_s;
        // The whole reference at 10 Hz, at most REFERENCE_POINTS of it (a long
        // flight's is sampled more sparsely).
        let gen = ReferenceGenerator::from_config(&cfg.reference);
        let n = ((duration_s * rates.path_hz.max(10.0)).ceil() as usize).clamp(1, REFERENCE_POINTS - 1);
        let mut reference = line(Color { r: 0.1, g: 0.75, b: 0.3, a: 0.9 }, n + 1);
        for i in 0..=n {
            let t = duration_s * i as f64 / n as f64;
            let p = gen.at(t).pos;
            reference.points.push(Point3 { x: p[0], y: p[1], z: p[2] });
        }
        // The flown path of the last FLOWN_PATH_S: a scene stays tens of kB however
        // long the flight.
        let path_capacity = ((duration_s.min(FLOWN_PATH_S) * rates.path_hz.max(1.0)).ceil() as usize).saturating_add(2);
        let flown = || line(Color { r: 0.95, g: 0.6, b: 0.1, a: 1.0 }, path_capacity);
        let scene = |flown| SceneUpdate { deletions: Vec::new(), entities: vec![airframe(cfg.plant.arm_m), path_entity("flown_path", flown)] };
        let mut with_reference = scene(flown());
        with_reference.entities.push(path_entity("reference_path", reference));
        // Reserve the largest message once: encoding never grows the buffer.
        let mut full = with_reference.clone();
        // Non-zero points: proto3 leaves zeros out, and the reserve must be a real path's.
        full.entities[1].lines[0].points = vec![Point3 { x: -1234.5, y: 2345.6, z: -345.7 }; path_capacity];
        let buf = Vec::with_capacity(prost_len(&full) + 1024);
        let scene = scene(flown());
        Self {
            rates,
            tf_gate: RateGate::new(rates.tf_hz),
            scene_gate: RateGate::new(rates.scene_hz),
            path_gate: RateGate::new(rates.path_hz),
            scenes_sent: 0,
            path_capacity,
            tf: FrameTransform {
                timestamp: Some(stamp(0)),
                parent_frame_id: WORLD_FRAME.into(),
                child_frame_id: BODY_FRAME.into(),
                translation: Some(v3(0.0, 0.0, 0.0)),
                rotation: Some(quaternion_of(&[0.0; 3])),
            },
            scene,
            with_reference,
            buf,
        }
    }

    pub fn rates(&self) -> ViewRates {
        self.rates
    }

    /// One truth sample: the messages it is time for (at most a transform and a scene),
    /// each handed to `out` encoded, with the sample's stamp.
    pub fn offer(&mut self, truth: &PlantTruth, mut out: impl FnMut(ViewMessage<'_>, u64)) {
        let t_ns = truth.header.stamp_ns;
        let p = truth.pos_m;
        if self.path_gate.pass(t_ns) {
            let point = Point3 { x: p[0], y: p[1], z: p[2] };
            for s in [&mut self.scene, &mut self.with_reference] {
                let pts = &mut s.entities[1].lines[0].points;
                // The last FLOWN_PATH_S only (and a run longer than configured):
                // the oldest point goes.
                if pts.len() >= self.path_capacity {
                    pts.remove(0);
                }
                pts.push(point);
            }
        }
        if self.tf_gate.pass(t_ns) {
            self.tf.timestamp = Some(stamp(t_ns));
            self.tf.translation = Some(v3(p[0], p[1], p[2]));
            self.tf.rotation = Some(quaternion_of(&truth.eta_rad));
            self.buf.clear();
            if self.tf.encode(&mut self.buf).is_ok() {
                out(ViewMessage::Tf(&self.buf), t_ns);
            }
        }
        if self.scene_gate.pass(t_ns) {
            let every = self.rates.reference_every.max(1);
            let s = if self.scenes_sent % every == 0 { &mut self.with_reference } else { &mut self.scene };
            self.scenes_sent = self.scenes_sent.wrapping_add(1);
            for e in s.entities.iter_mut() {
                e.timestamp = Some(stamp(t_ns));
            }
            self.buf.clear();
            if s.encode(&mut self.buf).is_ok() {
                out(ViewMessage::Scene(&self.buf), t_ns);
            }
        }
    }
}

fn prost_len(s: &SceneUpdate) -> usize {
    s.encoded_len().unwrap_or(0)
}

#[cfg(test)]
mod tests;
