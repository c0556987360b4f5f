//! The `xsens` backend's pure part: the output configuration the driver asks the MTi
//! for, and the frames between the device and Kestrel's η (docs/config.md, `[rig]`).
//!
//! The MTi (through [`Mount`]) gives the body attitude relative to NED with body axes
//! forward-right-down (FRD). Kestrel's η is that of eq. (1): world z up (north, west,
//! up), body forward-left-up. The two differ by D = diag(1, −1, −1) on both sides,
//! R_K = D·R_NED·D, and since D·Rz(ψ)·D = Rz(−ψ), D·Ry(θ)·D = Ry(−θ), D·Rx(φ)·D = Rx(φ),
//! η = (φ, −θ, −ψ) and the body rates (p, −q, −r). The paper's η̇ are Euler-angle
//! rates: η̇ = W(η)⁻¹ ω by the ZYX kinematics ([`euler_rates`]); [`body_rates`] is its
//! inverse, which the emulated device uses.

use kestrel_common::config::RigConfig;
use kestrel_xsens::command::{OutputConfig, RATE_EVERY_MESSAGE};
use kestrel_xsens::device::TruthSample;
use kestrel_xsens::mount::{dcm_to_quat, euler_zyx_to_dcm, mat_mul, mat_vec, transpose, Mount};
use kestrel_xsens::mtdata2::{data_id, CoordinateFrame, MtData2};

/// The outputs the driver configures: counter, device time and status in every
/// message; the quaternion (ENU, the device's default frame) and rate of turn at
/// `rate_hz`.
pub fn output_config(rate_hz: u32) -> OutputConfig {
    let rate = rate_hz as u16;
    let mut c = OutputConfig::new();
    for (id, r) in [
        (data_id::PACKET_COUNTER, RATE_EVERY_MESSAGE),
        (data_id::SAMPLE_TIME_FINE, RATE_EVERY_MESSAGE),
        (data_id::QUATERNION | CoordinateFrame::Enu.id_bits(), rate),
        (data_id::RATE_OF_TURN, rate),
        (data_id::STATUS_WORD, RATE_EVERY_MESSAGE),
    ] {
        c.push(id, r).expect("5 entries fit");
    }
    c
}

/// The mounting `rig.mount_deg` describes.
pub fn mount_of(rig: &RigConfig) -> Mount {
    let [r, p, y] = rig.mount_deg;
    Mount::from_offsets_deg(r, p, y)
}

/// Kestrel's (η, η̇) from one parsed message; None without a usable orientation and
/// rate of turn (or at the ZYX singularity, |θ| = 90°, where η̇ has no value).
pub fn eta_from_mtdata2(mount: &Mount, data: &MtData2) -> Option<([f64; 3], [f64; 3])> {
    let body = mount.body_sample(data);
    let [phi, theta_n, psi_n] = body.attitude_rad?;
    let [p, q, r] = body.rates_rad_s?;
    let eta = [phi, -theta_n, -psi_n];
    let rates = euler_rates(eta, [p, -q, -r])?;
    Some((eta, rates))
}

/// η̇ = W(η)⁻¹ ω for ZYX Euler angles and body rates ω; None where cos θ ≈ 0.
pub fn euler_rates([phi, theta, _]: [f64; 3], [p, q, r]: [f64; 3]) -> Option<[f64; 3]> {
    let (sp, cp) = phi.sin_cos();
    let ct = theta.cos();
    if ct.abs() < 1e-6 {
        return None;
    }
    let tt = theta.tan();
    Some([p + sp * tt * q + cp * tt * r, cp * q - sp * r, (sp * q + cp * r) / ct])
}

/// ω = W(η) η̇: the body rates of ZYX Euler-angle rates.
pub fn body_rates([phi, theta, _]: [f64; 3], [dphi, dtheta, dpsi]: [f64; 3]) -> [f64; 3] {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    [dphi - st * dpsi, cp * dtheta + sp * ct * dpsi, -sp * dtheta + cp * ct * dpsi]
}

/// What an MTi mounted by `mount` reports for Kestrel attitude η with rates η̇: its
/// orientation relative to NED and its rate of turn in sensor axes (the emulated
/// device's truth; specific force: at rest under gravity, 9.8 m/s² up).
pub fn truth_of(mount: &Mount, eta: [f64; 3], eta_rate: [f64; 3]) -> TruthSample {
    let r_ned_frd = euler_zyx_to_dcm([eta[0], -eta[1], -eta[2]]);
    let r_bs = mount.body_from_sensor();
    let r_ned_s = mat_mul(&r_ned_frd, &r_bs);
    let [p, q, r] = body_rates(eta, eta_rate);
    let w_s = mat_vec(&transpose(&r_bs), [p, -q, -r]);
    // Specific force reads "up" (−z in NED) at rest.
    let f_s = mat_vec(&transpose(&r_ned_s), [0.0, 0.0, -9.8]);
    TruthSample {
        quaternion: dcm_to_quat(&r_ned_s).map(|c| c as f32),
        frame: CoordinateFrame::Ned,
        rate_of_turn_rad_s: w_s.map(|c| c as f32),
        acceleration_m_s2: f_s.map(|c| c as f32),
        ..TruthSample::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_xsens::command::MAX_CONFIG_FRAME_LEN;
    use kestrel_xsens::device::EmulatedMti;
    use kestrel_xsens::frame::FrameDecoder;
    use kestrel_xsens::mtdata2::parse_mtdata2;

    #[test]
    fn the_baud_list_is_the_drivers() {
        assert_eq!(kestrel_common::config::SUPPORTED_BAUDS, kestrel_xsens::serial::SUPPORTED_BAUDS);
        assert_eq!(kestrel_common::config::MTI_BASE_RATE_HZ, u32::from(kestrel_xsens::device::DEFAULT_BASE_RATE_HZ));
    }

    #[test]
    fn euler_rates_invert_body_rates() {
        for (eta, rate) in [([0.3, -0.2, 2.0], [0.5, -1.0, 0.3]), ([0.0; 3], [1.0, 2.0, 3.0]), ([-0.6, 0.6, -3.0], [0.0, 0.2, -0.7])] {
            let back = euler_rates(eta, body_rates(eta, rate)).unwrap();
            for i in 0..3 {
                assert!((back[i] - rate[i]).abs() < 1e-12, "{eta:?}: {back:?} vs {rate:?}");
            }
        }
        assert_eq!(euler_rates([0.0, std::f64::consts::FRAC_PI_2, 0.0], [0.0; 3]), None);
    }

    #[test]
    fn eta_survives_the_device_and_the_wire_for_every_mount() {
        // Kestrel η → what the mounted MTi reports → its MTData2 frame (float32) →
        // parsed → η back, to float32 precision.
        let eta = [0.2, -0.35, 2.5];
        let rate = [0.4, -0.1, 0.8];
        for mount_deg in [[180.0, 0.0, 0.0], [0.0, 0.0, 0.0], [180.0, 0.0, 90.0], [10.0, -5.0, 30.0]] {
            let mount = Mount::from_offsets_deg(mount_deg[0], mount_deg[1], mount_deg[2]);
            let mut dev = EmulatedMti::new(1);
            dev.start_measuring(output_config(400)).unwrap();
            assert!(dev.tick(&truth_of(&mount, eta, rate)));
            let bytes = dev.pop_write().unwrap();
            let mut dec = FrameDecoder::new();
            let mut input = &bytes[..];
            let frame = dec.decode(&mut input).expect("a frame");
            let data = parse_mtdata2(frame.payload).unwrap();
            assert_eq!(data.orientation_frame, Some(CoordinateFrame::Enu), "configured in ENU");
            let (e, r) = eta_from_mtdata2(&mount, &data).unwrap();
            for i in 0..3 {
                assert!((e[i] - eta[i]).abs() < 1e-6, "{mount_deg:?}: η {e:?} vs {eta:?}");
                assert!((r[i] - rate[i]).abs() < 1e-5, "{mount_deg:?}: η̇ {r:?} vs {rate:?}");
            }
        }
        assert!(MAX_CONFIG_FRAME_LEN > 4 * 5 + 5);
    }

    #[test]
    fn a_level_mti_label_up_heading_north_is_eta_zero() {
        // Label up (z up), x north: in NED that is a roll of 180° of S; mounted
        // UPRIGHT the body is level, heading north: η = 0 in Kestrel's frame.
        let q_ned_s = dcm_to_quat(&euler_zyx_to_dcm([std::f64::consts::PI, 0.0, 0.0]));
        let data = MtData2 {
            quaternion: Some(q_ned_s.map(|c| c as f32)),
            orientation_frame: Some(CoordinateFrame::Ned),
            rate_of_turn_rad_s: Some([0.0, 0.0, 0.1]),
            ..MtData2::default()
        };
        let (eta, rate) = eta_from_mtdata2(&Mount::UPRIGHT, &data).unwrap();
        for a in eta {
            assert!(a.abs() < 1e-6, "{eta:?}");
        }
        // Turning about the sensor's z (up) is turning about Kestrel's z (up): +ψ̇.
        assert!((rate[2] - 0.1).abs() < 1e-6, "{rate:?}");
    }
}
