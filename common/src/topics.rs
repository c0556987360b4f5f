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
