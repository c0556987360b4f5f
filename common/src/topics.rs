//! Topic names, defined once (DESIGN §2). QoS lives beside them when the IPC layer
//! lands.

pub const RIG_STATE: &str = "rig/state";
pub const NAV_POSITION: &str = "nav/position";
pub const PLANT_TRUTH: &str = "plant/truth";
pub const IMU_SAMPLE: &str = "imu/sample";
pub const ATTITUDE_SETPOINT: &str = "ctrl/attitude_setpoint";
pub const ACTUATOR: &str = "ctrl/actuator";
/// Prefix of the per-service timing topics, `diag/timing/<service>`.
pub const DIAG_TIMING_PREFIX: &str = "diag/timing/";

pub const DATA_TOPICS: [&str; 6] =
    [RIG_STATE, NAV_POSITION, PLANT_TRUTH, IMU_SAMPLE, ATTITUDE_SETPOINT, ACTUATOR];

pub const LAUNCHER_CONTROL: &str = "launcher/control";

/// `diag/timing/<service>`
pub fn timing_topic(service: &str) -> String {
    format!("{DIAG_TIMING_PREFIX}{service}")
}

/// `diag/status/<service>`
pub fn status_topic(service: &str) -> String {
    format!("diag/status/{service}")
}

/// Whose inbox a topic's publisher wakes (DESIGN §2's graph). The logger is not
/// woken per sample: it drains its deep buffers on a short period, as recorders do,
/// so the real-time chain pays no notification for it.
pub fn wakes(topic: &str) -> &'static [&'static str] {
    match topic {
        RIG_STATE => &["rig"],
        NAV_POSITION => &["position"],
        IMU_SAMPLE | ATTITUDE_SETPOINT => &["attitude"],
        ACTUATOR => &["plant"],
        LAUNCHER_CONTROL => &["plant", "rig", "position", "attitude", "logger"],
        _ => &[],
    }
}
