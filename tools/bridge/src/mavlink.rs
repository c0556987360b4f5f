//! MAVLink 2 for ground stations (QGroundControl, MAVProxy): the flight as the
//! common dialect's telemetry, and the one command a ground station may give, arming.
//! Pure: [`Telemetry`] turns the bus's samples into messages, [`inbound`] reads a
//! datagram; the socket is the caller's.

use crate::geodetic::{geodetic_of, ned_of, ned_state, NedState};
use kestrel_common::config::{Config, GeoOrigin};
use kestrel_common::samples::{status, ActuatorCommand, ArmCommand, ArmState, ArmStateKind, ImuSample, PlantTruth};
use kestrel_pwm::MotorCurve;
use kestrel_scene::Pacer;
use mavlink::dialects::common::*;

/// Kestrel's system and component on the link (the usual autopilot's).
pub const SYSTEM_ID: u8 = 1;
pub const COMPONENT_ID: u8 = 1;

/// ZYX Euler rates η̇ (of the north-west-up / forward-left-up angles) as the body's
/// angular velocity in forward-right-down axes: ω = W(η) η̇, then y and z flipped.
pub fn body_rates_frd(eta: &[f64; 3], eta_rate: &[f64; 3]) -> [f64; 3] {
    let (sr, cr) = eta[0].sin_cos();
    let (sp, cp) = eta[1].sin_cos();
    let [dr, dp, dy] = *eta_rate;
    let p = dr - dy * sp;
    let q = dp * cr + dy * sr * cp;
    let r = -dp * sr + dy * cr * cp;
    [p, -q, -r]
}

/// The NED attitude as a unit quaternion (w, x, y, z), ZYX.
pub fn quaternion_ned(s: &NedState) -> [f64; 4] {
    let (sr, cr) = (0.5 * s.roll_rad).sin_cos();
    let (sp, cp) = (0.5 * s.pitch_rad).sin_cos();
    let (sy, cy) = (0.5 * s.heading_rad).sin_cos();
    [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
}

fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn ms(stamp_ns: u64) -> u32 {
    (stamp_ns / 1_000_000) as u32
}

/// A STATUSTEXT of at most 50 bytes (the rest cut at a character boundary).
pub fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    statustexts(severity, text).swap_remove(0)
}

/// `text` as STATUSTEXTs of at most 50 bytes each, split between words (or at a
/// character boundary in a word longer than that; the field is UTF-8, sent here
/// without its chunk extension).
pub fn statustexts(severity: MavSeverity, text: &str) -> Vec<MavMessage> {
    let mut out = Vec::new();
    let mut rest = text;
    loop {
        let mut n = rest.len().min(50);
        while !rest.is_char_boundary(n) {
            n -= 1;
        }
        // Between words where one fits.
        if n < rest.len() {
            if let Some(space) = rest[..n].rfind(' ').filter(|&i| i > 0) {
                n = space;
            }
        }
        let mut bytes = [0u8; 50];
        bytes[..n].copy_from_slice(&rest.as_bytes()[..n]);
        out.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: bytes.into() }));
        rest = rest[n..].trim_start();
        if rest.is_empty() {
            return out;
        }
    }
}

/// What the link sends, as the samples come: the streams at one rate of flight time,
/// and a STATUSTEXT for each fault, failsafe entry and arming change.
pub struct Telemetry {
    origin: GeoOrigin,
    mass_kg: f64,
    gravity: f64,
    curve: Option<MotorCurve>,
    truth_gate: Pacer,
    imu_gate: Pacer,
    servo_gate: Pacer,
    /// The last truth's total lift, N (the IMU's specific force), and whether the
    /// vehicle rested on the ground.
    lift_n: f64,
    on_ground: bool,
    armed: bool,
    in_failsafe: bool,
    last_status: u32,
    arm_state: Option<u32>,
}

impl Telemetry {
    pub fn new(cfg: &Config) -> Self {
        let v = &cfg.vehicle;
        let m = &cfg.motors;
        Self {
            origin: cfg.ground.origin,
            mass_kg: cfg.plant.mass_kg,
            gravity: cfg.plant.gravity_m_s2,
            curve: MotorCurve::new(v.k_f, v.f_min_n, v.f_max_n, m.pulse_min_us, m.pulse_max_us).ok(),
            truth_gate: Pacer::new(cfg.ground.mavlink_rate_hz),
            imu_gate: Pacer::new(cfg.ground.mavlink_rate_hz),
            servo_gate: Pacer::new(cfg.ground.mavlink_rate_hz),
            lift_n: 0.0,
            on_ground: true,
            armed: false,
            in_failsafe: false,
            last_status: 0,
            arm_state: None,
        }
    }

    /// ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED and GLOBAL_POSITION_INT.
    pub fn on_truth(&mut self, t: &PlantTruth, out: &mut Vec<MavMessage>) {
        self.lift_n = t.motor_force_n.iter().sum();
        self.on_ground = t.status & status::ON_GROUND != 0;
        if !self.truth_gate.pass(t.header.stamp_ns) || !t.pos_m.iter().all(|x| x.is_finite()) {
            return;
        }
        let s = ned_state(&self.origin, t);
        let time_boot_ms = ms(t.header.stamp_ns);
        let [p, q, r] = body_rates_frd(&t.eta_rad, &t.eta_rate_rad_s).map(|x| x as f32);
        let (roll, pitch, yaw) = (s.roll_rad as f32, s.pitch_rad as f32, wrap_pi(s.heading_rad) as f32);
        out.push(MavMessage::ATTITUDE(ATTITUDE_DATA { time_boot_ms, roll, pitch, yaw, rollspeed: p, pitchspeed: q, yawspeed: r }));
        let [q1, q2, q3, q4] = quaternion_ned(&s).map(|x| x as f32);
        out.push(MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA { time_boot_ms, q1, q2, q3, q4, rollspeed: p, pitchspeed: q, yawspeed: r }));
        let [x, y, z] = ned_of(&t.pos_m).map(|v| v as f32);
        let [vx, vy, vz] = s.vel_ned_m_s.map(|v| v as f32);
        out.push(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms, x, y, z, vx, vy, vz }));
        let g = geodetic_of(&self.origin, &t.pos_m);
        let cm_s = |v: f64| (v * 100.0).round().clamp(i16::MIN as f64, i16::MAX as f64) as i16;
        out.push(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms,
            lat: (g.lat_deg() * 1e7).round() as i32,
            lon: (g.lon_deg() * 1e7).round() as i32,
            alt: (g.alt_m * 1000.0).round() as i32,
            relative_alt: (t.pos_m[2] * 1000.0).round() as i32,
            vx: cm_s(s.vel_ned_m_s[0]),
            vy: cm_s(s.vel_ned_m_s[1]),
            vz: cm_s(s.vel_ned_m_s[2]),
            hdg: ((s.heading_rad.to_degrees() * 100.0).round() as u16) % 36_000,
        }));
    }

    /// HIGHRES_IMU: the gyro from the IMU's sample; the accelerometer is the specific
    /// force of the rotors' lift along the body's down axis, or of the ground holding
    /// the vehicle up where that is more (drag aside: the plant's IMU measures
    /// attitude, not acceleration).
    pub fn on_imu(&mut self, s: &ImuSample, out: &mut Vec<MavMessage>) {
        if !self.imu_gate.pass(s.header.stamp_ns) {
            return;
        }
        let [xgyro, ygyro, zgyro] = body_rates_frd(&s.eta_rad, &s.eta_rate_rad_s).map(|x| x as f32);
        out.push(MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
            time_usec: s.header.stamp_ns / 1000,
            zacc: (-(self.lift_n / self.mass_kg).max(if self.on_ground { self.gravity } else { 0.0 })) as f32,
            xgyro,
            ygyro,
            zgyro,
            fields_updated: HighresImuUpdatedFlags::from_bits_truncate(0x3F),
            ..Default::default()
        }));
    }

    /// SERVO_OUTPUT_RAW (the pulses the motor curve gives each commanded lift), and
    /// STATUSTEXT for a failsafe entry or a fault the command carries.
    pub fn on_actuator(&mut self, c: &ActuatorCommand, out: &mut Vec<MavMessage>) {
        self.armed = c.status & status::DISARMED == 0;
        let rising = |bit: u32| c.status & bit != 0 && self.last_status & bit == 0;
        if rising(status::FAILSAFE) {
            out.push(statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "failsafe: the attitude loop cut the motors"));
        }
        if rising(status::HELD) {
            out.push(statustext(MavSeverity::MAV_SEVERITY_WARNING, "fault: a stale input held"));
        }
        if rising(status::REJECTED_INPUT) {
            out.push(statustext(MavSeverity::MAV_SEVERITY_WARNING, "fault: an input sample rejected"));
        }
        self.in_failsafe = c.status & status::FAILSAFE != 0;
        self.last_status = c.status;
        if !self.servo_gate.pass(c.header.stamp_ns) {
            return;
        }
        let pulse = |f: f64| match &self.curve {
            Some(curve) if self.armed => curve.pulse_us(f),
            Some(curve) => curve.pulse_us(0.0),
            None => 0,
        };
        let [s1, s2, s3, s4] = c.motor_force_n.map(pulse);
        out.push(MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            time_usec: (c.header.stamp_ns / 1000) as u32,
            servo1_raw: s1,
            servo2_raw: s2,
            servo3_raw: s3,
            servo4_raw: s4,
            ..Default::default()
        }));
    }

    /// A STATUSTEXT when the arming state changes.
    pub fn on_arm_state(&mut self, a: &ArmState, out: &mut Vec<MavMessage>) {
        if self.arm_state.is_some_and(|s| s != a.state) {
            let name = ArmStateKind::from_u32(a.state).map_or("unknown", |k| k.name());
            out.push(statustext(MavSeverity::MAV_SEVERITY_NOTICE, &format!("arming state: {name}")));
        }
        self.arm_state = Some(a.state);
    }

    /// HEARTBEAT and SYS_STATUS, once a second of wall time (a ground station's link
    /// timeout is on its own clock).
    pub fn heartbeat(&self, out: &mut Vec<MavMessage>) {
        // Stabilized, and flying its reference path on its own.
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED | MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
        if self.armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        // The failsafe cuts the motors: an emergency, not a degraded flight.
        let system_status = if self.in_failsafe {
            MavState::MAV_STATE_EMERGENCY
        } else if self.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        out.push(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode,
            system_status,
            mavlink_version: 3,
        }));
        let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
        let health = if self.in_failsafe { MavSysStatusSensor::empty() } else { sensors };
        out.push(MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: health,
            // No battery model: unknown, as MAVLink spells it.
            voltage_battery: u16::MAX,
            current_battery: -1,
            battery_remaining: -1,
            ..Default::default()
        }));
    }
}

/// What a ground station's datagram asks.
#[derive(Debug, Clone, PartialEq)]
pub enum Inbound {
    /// COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM for us: through the arming path.
    Arm { command: ArmCommand, confirmation: u8 },
    /// Another COMMAND_LONG, or any COMMAND_INT, for us: answered UNSUPPORTED,
    /// nothing changes.
    Unsupported(MavCmd),
    /// ARM_DISARM whose param1 is neither 1 (arm) nor 0 (disarm): answered DENIED.
    BadArmParam,
    /// A well-formed message that asks nothing of us (its HEARTBEAT, a command for
    /// another system): nothing changes.
    Ignored,
    /// Bytes that are no MAVLink message (a bad CRC, truncated, noise).
    Malformed,
}

/// One datagram: the first MAVLink (1 or 2) message in it.
pub fn inbound(datagram: &[u8]) -> Inbound {
    let mut reader = mavlink::MavlinkReader::new(datagram);
    match reader.read_any_message::<MavMessage>() {
        Ok((_, MavMessage::COMMAND_LONG(c))) => {
            let for_us = (c.target_system == SYSTEM_ID || c.target_system == 0) && (c.target_component == COMPONENT_ID || c.target_component == 0);
            if !for_us {
                Inbound::Ignored
            } else if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM {
                match c.param1 {
                    1.0 => Inbound::Arm { command: ArmCommand::Arm, confirmation: c.confirmation },
                    0.0 => Inbound::Arm { command: ArmCommand::Disarm, confirmation: c.confirmation },
                    _ => Inbound::BadArmParam,
                }
            } else {
                Inbound::Unsupported(c.command)
            }
        }
        Ok((_, MavMessage::COMMAND_INT(c))) if (c.target_system == SYSTEM_ID || c.target_system == 0) => Inbound::Unsupported(c.command),
        Ok(_) => Inbound::Ignored,
        Err(_) => Inbound::Malformed,
    }
}

/// The frame of `msg` as MAVLink 2, with our ids and `sequence`.
pub fn frame(msg: &MavMessage, sequence: u8, out: &mut Vec<u8>) {
    out.clear();
    let header = mavlink::MavHeader { system_id: u32::from(SYSTEM_ID), component_id: COMPONENT_ID, sequence };
    // Writing to a Vec cannot fail.
    let _ = mavlink::write_v2_msg(out, header, msg);
}

/// COMMAND_ACK for the arm command: ACCEPTED; DENIED (a preflight check failed, or a
/// bad param1: the contract, with the reason in a STATUSTEXT); IN_PROGRESS
/// while the arming path is asked; FAILED when it did not answer (the vehicle may
/// have armed all the same).
pub fn arm_ack(result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, result })
}

/// COMMAND_ACK UNSUPPORTED for `command`.
pub fn unsupported_ack(command: MavCmd) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result: MavResult::MAV_RESULT_UNSUPPORTED })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_arm_command_long_is_read_and_noise_is_malformed() {
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            param1: 1.0,
            ..Default::default()
        });
        let mut buf = Vec::new();
        frame(&cmd, 7, &mut buf);
        assert_eq!(inbound(&buf), Inbound::Arm { command: ArmCommand::Arm, confirmation: 0 });
        let half = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            param1: 0.3,
            ..Default::default()
        });
        let mut b = Vec::new();
        frame(&half, 9, &mut b);
        assert_eq!(inbound(&b), Inbound::BadArmParam, "neither arm nor disarm");
        let mut bad = buf.clone();
        let n = bad.len();
        bad[n - 1] ^= 0xFF;
        assert_eq!(inbound(&bad), Inbound::Malformed, "a bad CRC");
        assert_eq!(inbound(b"hello"), Inbound::Malformed);
        assert_eq!(inbound(&buf[..buf.len() - 3]), Inbound::Malformed, "truncated");
        let other = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA { command: MavCmd::MAV_CMD_NAV_TAKEOFF, target_system: 1, target_component: 1, ..Default::default() });
        frame(&other, 8, &mut buf);
        assert_eq!(inbound(&buf), Inbound::Unsupported(MavCmd::MAV_CMD_NAV_TAKEOFF));
    }

    #[test]
    fn a_long_text_is_split_at_character_boundaries() {
        let t = "arming refused: attitude outside the arming limits (roll 0.1°, pitch 0.0°); the motors stay disarmed";
        let parts = statustexts(MavSeverity::MAV_SEVERITY_WARNING, t);
        let mut joined = String::new();
        for p in &parts {
            let MavMessage::STATUSTEXT(s) = p else { panic!() };
            let bytes: &[u8] = &s.text[..];
            let end = bytes.iter().position(|&b| b == 0).unwrap_or(50);
            let piece = std::str::from_utf8(&bytes[..end]).expect("whole characters");
            joined += piece;
            joined.push(' ');
        }
        assert_eq!(parts.len(), 3);
        assert_eq!(joined.split_whitespace().collect::<Vec<_>>(), t.split_whitespace().collect::<Vec<_>>());
    }

    #[test]
    fn a_pure_yaw_rate_is_a_body_rate_about_down_of_the_opposite_sign() {
        // NWU yaw rate +1 (nose turning left, toward west) is FRD r = −1.
        assert_eq!(body_rates_frd(&[0.0; 3], &[0.0, 0.0, 1.0]), [0.0, -0.0, -1.0]);
        let s = NedState {
            position: crate::geodetic::Geodetic { lat_rad: 0.0, lon_rad: 0.0, alt_m: 0.0 },
            agl_m: 0.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            heading_rad: std::f64::consts::FRAC_PI_2,
            euler_rate_rad_s: [0.0; 3],
            vel_ned_m_s: [0.0; 3],
        };
        let q = quaternion_ned(&s);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - h).abs() < 1e-12 && (q[3] - h).abs() < 1e-12, "90° about down: {q:?}");
    }
}
