//! From the device's frames to Kestrel's body frame.
//!
//! Conventions (all right-handed, angles right-hand positive):
//! - **World W**: NED, x north, y east, z down.
//! - **Body B**: Kestrel's body frame, x forward, y right, z down (FRD).
//! - **Sensor S**: the MTi's own frame as its data are expressed (the axes printed on
//!   the housing, z up out of the label, unless the device's RotSensor alignment was
//!   changed). Acceleration and rate of turn are always in S.
//! - **Local L**: the earth-fixed frame the device's orientation refers to, chosen by
//!   the data id's coordinate bits: ENU (default), NED or NWU. Following the Xsens
//!   documentation these bits change L only, never S: a level MTi, label up, reports a
//!   roll of 180° in NED.
//! - **Quaternion** q = (q0, q1, q2, q3), q0 real, rotating S-vectors into L:
//!   `v_L = q ⊗ v_S ⊗ q*`, so its matrix is `R_LS`.
//! - **Euler angles**: ZYX (aerospace) roll φ, pitch θ, yaw ψ: `R = Rz(ψ)·Ry(θ)·Rx(φ)`,
//!   for the device's orientation output and for the body attitude alike.
//! - **Mounting**: roll/pitch/yaw offsets (degrees, ZYX) of S relative to B, so
//!   `R_BS = Rz(ψm)·Ry(θm)·Rx(φm)` and `v_B = R_BS·v_S`. An MTi mounted label up with
//!   its x forward is `Mount::from_offsets_deg(180, 0, 0)` ([`Mount::UPRIGHT`]).
//!
//! Then `R_WB = R_W←L · R_LS · R_BSᵀ`, body rates `ω_B = R_BS·ω_S`, body specific force
//! `a_B = R_BS·a_S`.

use crate::mtdata2::{CoordinateFrame, MtData2};

/// A 3×3 rotation matrix, row-major: `m[row][col]`.
pub type Mat3 = [[f64; 3]; 3];

const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `a · b`.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// `aᵀ`.
pub fn transpose(a: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = a[j][i];
        }
    }
    out
}

/// `a · v`.
pub fn mat_vec(a: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

/// `Rz(yaw)·Ry(pitch)·Rx(roll)`, angles in radians.
pub fn euler_zyx_to_dcm([roll, pitch, yaw]: [f64; 3]) -> Mat3 {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// ZYX Euler angles [roll, pitch, yaw] in radians of a rotation matrix; pitch in
/// [-π/2, π/2], roll and yaw in (-π, π].
pub fn dcm_to_euler_zyx(m: &Mat3) -> [f64; 3] {
    let roll = m[2][1].atan2(m[2][2]);
    let pitch = -m[2][0].clamp(-1.0, 1.0).asin();
    let yaw = m[1][0].atan2(m[0][0]);
    [roll, pitch, yaw]
}

/// Rotation matrix of a unit quaternion (q0 real).
pub fn quat_to_dcm([w, x, y, z]: [f64; 4]) -> Mat3 {
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Unit quaternion (q0 ≥ 0) of a rotation matrix (Shepperd's method: divides by the
/// largest of the four candidates, so it is stable for every rotation).
pub fn dcm_to_quat(m: &Mat3) -> [f64; 4] {
    let trace = m[0][0] + m[1][1] + m[2][2];
    let q = if trace > m[0][0].max(m[1][1]).max(m[2][2]) {
        let s = 2.0 * (1.0 + trace).sqrt();
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] >= m[1][1] && m[0][0] >= m[2][2] {
        let s = 2.0 * (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt();
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] >= m[2][2] {
        let s = 2.0 * (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt();
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt();
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    };
    if q[0] < 0.0 {
        q.map(|c| -c)
    } else {
        q
    }
}

/// `R_NED←L`: rotates vectors in local frame `frame` into NED.
pub fn local_to_ned(frame: CoordinateFrame) -> Mat3 {
    match frame {
        CoordinateFrame::Ned => IDENTITY,
        // N = y_ENU, E = x_ENU, D = -z_ENU.
        CoordinateFrame::Enu => [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
        // N = x_NWU, E = -y_NWU, D = -z_NWU.
        CoordinateFrame::Nwu => [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    }
}

/// A quaternion normalised to unit length in f64; `None` if it is not finite or too far
/// from unit length to be an orientation (norm outside [0.5, 2]).
pub fn normalized(q: [f32; 4]) -> Option<[f64; 4]> {
    let q = q.map(f64::from);
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    (norm.is_finite() && (0.5..=2.0).contains(&norm)).then(|| q.map(|c| c / norm))
}

/// Re-expresses an orientation quaternion `R_{from}S` relative to another local frame:
/// returns `R_{to}S` (q0 ≥ 0). `None` for a quaternion [`normalized`] refuses.
pub fn convert_quaternion(
    q: [f32; 4],
    from: CoordinateFrame,
    to: CoordinateFrame,
) -> Option<[f32; 4]> {
    let r_from_s = quat_to_dcm(normalized(q)?);
    let r_to_from = mat_mul(&transpose(&local_to_ned(to)), &local_to_ned(from));
    Some(dcm_to_quat(&mat_mul(&r_to_from, &r_from_s)).map(|c| c as f32))
}

/// Body-frame values of one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodySample {
    /// Body attitude [φ, θ, ψ] relative to NED, radians; `None` without a usable
    /// orientation field.
    pub attitude_rad: Option<[f64; 3]>,
    /// Body rates [p, q, r], rad/s.
    pub rates_rad_s: Option<[f64; 3]>,
    /// Body specific force, m/s².
    pub acceleration_m_s2: Option<[f64; 3]>,
}

/// The sensor's mounting in the body: `R_BS`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    body_from_sensor: Mat3,
}

impl Mount {
    /// Sensor axes equal to body axes.
    pub const IDENTITY: Mount = Mount {
        body_from_sensor: IDENTITY,
    };
    /// MTi label up, its x along the body's x: roll offset 180°.
    pub const UPRIGHT: Mount = Mount {
        body_from_sensor: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    };

    /// Mounting from the sensor's ZYX roll/pitch/yaw offsets relative to the body, in
    /// degrees.
    pub fn from_offsets_deg(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Self {
        Self {
            body_from_sensor: euler_zyx_to_dcm([roll_deg, pitch_deg, yaw_deg].map(f64::to_radians)),
        }
    }

    /// `R_BS`.
    pub fn body_from_sensor(&self) -> Mat3 {
        self.body_from_sensor
    }

    /// Body attitude [φ, θ, ψ] (rad, ZYX, relative to NED) from the device quaternion
    /// reported relative to `frame`. `None` for a quaternion [`normalized`] refuses.
    pub fn body_attitude(&self, quaternion: [f32; 4], frame: CoordinateFrame) -> Option<[f64; 3]> {
        let r_local_sensor = quat_to_dcm(normalized(quaternion)?);
        Some(self.attitude_from_dcm(&r_local_sensor, frame))
    }

    /// Body attitude from the device's Euler angles (degrees, ZYX) relative to `frame`.
    pub fn body_attitude_from_euler_deg(
        &self,
        euler_deg: [f32; 3],
        frame: CoordinateFrame,
    ) -> [f64; 3] {
        let r_local_sensor = euler_zyx_to_dcm(euler_deg.map(|a| f64::from(a).to_radians()));
        self.attitude_from_dcm(&r_local_sensor, frame)
    }

    fn attitude_from_dcm(&self, r_local_sensor: &Mat3, frame: CoordinateFrame) -> [f64; 3] {
        let r_world_sensor = mat_mul(&local_to_ned(frame), r_local_sensor);
        dcm_to_euler_zyx(&mat_mul(
            &r_world_sensor,
            &transpose(&self.body_from_sensor),
        ))
    }

    /// A sensor-frame vector (rate of turn, acceleration) in body axes.
    pub fn to_body(&self, v_sensor: [f32; 3]) -> [f64; 3] {
        mat_vec(&self.body_from_sensor, v_sensor.map(f64::from))
    }

    /// Body values of a parsed message: attitude from the quaternion (or, without one,
    /// the Euler angles), rates and specific force rotated into the body.
    pub fn body_sample(&self, data: &MtData2) -> BodySample {
        let frame = data.orientation_frame.unwrap_or_default();
        let attitude_rad = match (data.quaternion, data.euler_deg) {
            (Some(q), _) => self.body_attitude(q, frame),
            (None, Some(e)) => Some(self.body_attitude_from_euler_deg(e, frame)),
            (None, None) => None,
        };
        BodySample {
            attitude_rad,
            rates_rad_s: data.rate_of_turn_rad_s.map(|w| self.to_body(w)),
            acceleration_m_s2: data.acceleration_m_s2.map(|a| self.to_body(a)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const IDENTITY_Q: [f32; 4] = [1.0, 0.0, 0.0, 0.0];

    fn assert_close<const N: usize>(got: [f64; N], want: [f64; N], tol: f64) {
        for i in 0..N {
            assert!(
                (got[i] - want[i]).abs() < tol,
                "component {i}: got {got:?}, want {want:?}"
            );
        }
    }

    #[test]
    fn sensor_yawed_90_reporting_identity_gives_body_yaw_minus_90_and_permuted_rates() {
        let mount = Mount::from_offsets_deg(0.0, 0.0, 90.0);
        // The sensor's axes coincide with NED, so the body is turned -90° from it.
        let att = mount
            .body_attitude(IDENTITY_Q, CoordinateFrame::Ned)
            .unwrap();
        assert_close(att, [0.0, 0.0, -FRAC_PI_2], 1e-12);
        // Sensor x is body y, sensor y is body -x.
        assert_close(mount.to_body([1.0, 2.0, 3.0]), [-2.0, 1.0, 3.0], 1e-12);
        // End to end through a parsed message.
        let data = MtData2 {
            quaternion: Some(IDENTITY_Q),
            orientation_frame: Some(CoordinateFrame::Ned),
            rate_of_turn_rad_s: Some([0.1, 0.0, 0.0]),
            ..MtData2::default()
        };
        let body = mount.body_sample(&data);
        assert_close(body.attitude_rad.unwrap(), [0.0, 0.0, -FRAC_PI_2], 1e-12);
        assert_close(body.rates_rad_s.unwrap(), [0.0, 0.1, 0.0], 1e-7);
    }

    #[test]
    fn upright_sensor_aligned_with_enu_is_a_level_body_heading_east() {
        // S = ENU: x east, z up. Mounted label up, x forward: the body heads east.
        let att = Mount::UPRIGHT
            .body_attitude(IDENTITY_Q, CoordinateFrame::Enu)
            .unwrap();
        assert_close(att, [0.0, 0.0, FRAC_PI_2], 1e-12);
        // At rest the accelerometer reads +g on its up axis: body z (down) reads -g.
        assert_close(
            Mount::UPRIGHT.to_body([0.0, 0.0, 9.81]),
            [0.0, 0.0, -9.81],
            1e-6,
        );
        assert_eq!(
            Mount::UPRIGHT,
            Mount::from_offsets_deg(180.0, 0.0, 0.0).rounded()
        );
    }

    #[test]
    fn enu_ned_nwu_conversions_match_the_frame_definitions() {
        // S aligned with ENU, seen from NED: x east (yaw 90°), z up (roll 180°).
        let q_ned =
            convert_quaternion(IDENTITY_Q, CoordinateFrame::Enu, CoordinateFrame::Ned).unwrap();
        let e = dcm_to_euler_zyx(&quat_to_dcm(q_ned.map(f64::from)));
        assert_close(
            [e[0].abs(), e[1], e[2]],
            [std::f64::consts::PI, 0.0, FRAC_PI_2],
            1e-6,
        );
        // Seen from NWU the same x east is yaw -90°, still level and z up.
        let q_nwu =
            convert_quaternion(IDENTITY_Q, CoordinateFrame::Enu, CoordinateFrame::Nwu).unwrap();
        let e = dcm_to_euler_zyx(&quat_to_dcm(q_nwu.map(f64::from)));
        assert_close(e, [0.0, 0.0, -FRAC_PI_2], 1e-6);
        // Round trips, and the body attitude does not depend on the frame reported in.
        let q = [0.664_373_6_f32, -0.421_750_3, 0.027_208_82, 0.616_436_5];
        let mount = Mount::from_offsets_deg(10.0, -5.0, 30.0);
        let att_enu = mount.body_attitude(q, CoordinateFrame::Enu).unwrap();
        for frame in [CoordinateFrame::Ned, CoordinateFrame::Nwu] {
            let there = convert_quaternion(q, CoordinateFrame::Enu, frame).unwrap();
            let back = convert_quaternion(there, frame, CoordinateFrame::Enu).unwrap();
            assert_close(back.map(f64::from), q.map(f64::from), 1e-6);
            assert_close(mount.body_attitude(there, frame).unwrap(), att_enu, 1e-6);
        }
    }

    #[test]
    fn arbitrary_mount_and_attitude_are_recovered() {
        let truth = [0.3, -0.2, 2.5];
        let mount = Mount::from_offsets_deg(15.0, 40.0, -120.0);
        // What the sensor would report in NED: R_WS = R_WB · R_BS.
        let r_ws = mat_mul(&euler_zyx_to_dcm(truth), &mount.body_from_sensor());
        let q = dcm_to_quat(&r_ws).map(|c| c as f32);
        assert_close(
            mount.body_attitude(q, CoordinateFrame::Ned).unwrap(),
            truth,
            1e-6,
        );
        let euler_deg = dcm_to_euler_zyx(&r_ws).map(|a| a.to_degrees() as f32);
        assert_close(
            mount.body_attitude_from_euler_deg(euler_deg, CoordinateFrame::Ned),
            truth,
            1e-5,
        );
        // A body rate seen by the sensor (ω_S = R_BSᵀ ω_B) comes back.
        let w_b = [0.4, -1.0, 2.0];
        let w_s = mat_vec(&transpose(&mount.body_from_sensor()), w_b).map(|c| c as f32);
        assert_close(mount.to_body(w_s), w_b, 1e-6);
    }

    #[test]
    fn quaternion_matrix_conversions_are_inverse_for_every_branch() {
        for euler in [
            [0.0, 0.0, 0.0],
            [3.1, 0.0, 0.0],
            [0.0, 0.0, 3.1],
            [0.0, 1.5, 0.0],
            [1.0, -0.5, -2.0],
        ] {
            let m = euler_zyx_to_dcm(euler);
            let back = quat_to_dcm(dcm_to_quat(&m));
            for i in 0..3 {
                assert_close(back[i], m[i], 1e-12);
            }
        }
    }

    #[test]
    fn degenerate_quaternions_give_no_attitude() {
        let m = Mount::IDENTITY;
        assert_eq!(m.body_attitude([0.0; 4], CoordinateFrame::Enu), None);
        assert_eq!(
            m.body_attitude([f32::NAN, 0.0, 0.0, 1.0], CoordinateFrame::Enu),
            None
        );
        assert_eq!(m.body_sample(&MtData2::default()).attitude_rad, None);
    }

    impl Mount {
        /// Entries rounded to 1e-12, to compare with an exact constant.
        fn rounded(self) -> Self {
            Self {
                body_from_sensor: self
                    .body_from_sensor
                    .map(|r| r.map(|c| (c * 1e12).round() / 1e12 + 0.0)),
            }
        }
    }
}
