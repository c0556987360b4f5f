//! The fixed-size samples of docs/design.md §2.
//!
//! Every sample is `#[repr(C)]`, holds only u64/u32/f64 fields, and is laid out so
//! that each f64 sits on an 8-byte boundary with no implicit padding: the bytes are
//! then also valid little-endian CDR (after a 4-byte encapsulation header), which lets
//! the logger write them to MCAP as ROS 2 messages without per-field serialisation.
//! The explicit `reserved` word after each `status` keeps that true.

use iceoryx2::prelude::ZeroCopySend;

/// Common header of every sample.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend, serde::Serialize)]
#[repr(C)]
pub struct Header {
    /// Tick index k (the plant's tick the sample belongs to).
    pub seq: u64,
    /// The sample's tick time t_k = k·dt, in ns since the start of the run.
    pub stamp_ns: u64,
    /// CLOCK_MONOTONIC at publish, in ns (0 in the single-process simulator).
    pub pub_mono_ns: u64,
}

impl Header {
    pub fn at_tick(seq: u64, dt_ns: u64) -> Self {
        Self { seq, stamp_ns: seq * dt_ns, pub_mono_ns: 0 }
    }
    pub fn t_s(&self) -> f64 {
        self.stamp_ns as f64 * 1e-9
    }
}

/// Where the `status` word sits in every data sample: right after the header (the
/// CDR bytes add their 4-byte encapsulation header in front). Checked by a test.
pub const STATUS_OFFSET: usize = 24;

/// Bits of the `status` word every sample carries (docs/design.md §5 shapes them).
pub mod status {
    /// The sample holds fresh, valid data.
    pub const VALID: u32 = 1 << 0;
    /// At least one motor command hit its limit in the mixer.
    pub const SATURATED: u32 = 1 << 1;
    /// An input was stale and the previous value was held.
    pub const HELD: u32 = 1 << 2;
    /// The producer is flying (or commanding) its failsafe.
    pub const FAILSAFE: u32 = 1 << 3;
    /// An input sample was rejected (non-finite or out of range).
    pub const REJECTED_INPUT: u32 = 1 << 4;
    /// The vehicle is resting on the ground (plant only).
    pub const ON_GROUND: u32 = 1 << 5;
    /// The rig's ±limit on roll/pitch is active (plant only).
    pub const RIG_LIMIT: u32 = 1 << 6;
    /// The motors are not armed: every motor commanded stopped (ctrl/actuator). On
    /// the plant's samples: the command it applied last was so (or, arming by
    /// command, there has been none yet).
    pub const DISARMED: u32 = 1 << 7;

    /// Every bit with its name, for people reading a sample.
    pub const NAMES: [(u32, &str); 8] = [
        (VALID, "VALID"),
        (SATURATED, "SATURATED"),
        (HELD, "HELD"),
        (FAILSAFE, "FAILSAFE"),
        (REJECTED_INPUT, "REJECTED_INPUT"),
        (ON_GROUND, "ON_GROUND"),
        (RIG_LIMIT, "RIG_LIMIT"),
        (DISARMED, "DISARMED"),
    ];

    /// `VALID|SATURATED`, or `-` when no bit is set.
    pub fn describe(word: u32) -> String {
        let names: Vec<&str> = NAMES.iter().filter(|(b, _)| word & b != 0).map(|(_, n)| *n).collect();
        if names.is_empty() {
            "-".into()
        } else {
            names.join("|")
        }
    }
}

/// Declares a bus sample once: the `#[repr(C)]` struct, and from the same field list
/// its ros2msg definition ([`LogSample::FIELDS`], the CDR layout the logger writes and
/// the bridge serves), its field names ([`LogSample::FIELD_NAMES`], what `echo` and
/// `replay` print) and its float fields by name ([`LogSample::floats`]). A field
/// renamed or retyped here changes all of them together.
macro_rules! sample {
    ($(#[$m:meta])* pub struct $name:ident { $( $(#[$fm:meta])* pub $f:ident : $t:tt ),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize)]
        #[repr(C)]
        pub struct $name { $( $(#[$fm])* pub $f: $t ),* }

        impl LogSample for $name {
            const SCHEMA_NAME: &'static str = concat!("kestrel_msgs/msg/", stringify!($name));
            const FIELDS: &'static str = concat!($( ros2msg_type!($t), " ", stringify!($f), "\n" ),*);
            const FIELD_NAMES: &'static [&'static str] = &[$(stringify!($f)),*];
            fn floats(&self, f: &mut dyn FnMut(&'static str, &[f64])) {
                $( FieldValue::floats(&self.$f, stringify!($f), f); )*
            }
            fn integers(&self, f: &mut dyn FnMut(&'static str, u64)) {
                $( FieldValue::integer(&self.$f, stringify!($f), f); )*
            }
        }

        impl Stamped for $name {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        }
    };
}

/// The ros2msg type of a sample field.
macro_rules! ros2msg_type {
    (u32) => { "uint32" };
    (u64) => { "uint64" };
    (f64) => { "float64" };
    (Header) => { "kestrel_msgs/Header" };
    ([f64; $n:literal]) => { concat!("float64[", stringify!($n), "]") };
}

/// A field's floats, if it holds any (f64 and arrays of them), or its integer (u32,
/// u64; the header is neither).
trait FieldValue {
    fn floats(&self, _name: &'static str, _f: &mut dyn FnMut(&'static str, &[f64])) {}
    fn integer(&self, _name: &'static str, _f: &mut dyn FnMut(&'static str, u64)) {}
}
impl FieldValue for u32 {
    fn integer(&self, name: &'static str, f: &mut dyn FnMut(&'static str, u64)) {
        f(name, (*self).into())
    }
}
impl FieldValue for u64 {
    fn integer(&self, name: &'static str, f: &mut dyn FnMut(&'static str, u64)) {
        f(name, *self)
    }
}
impl FieldValue for Header {}
impl FieldValue for f64 {
    fn floats(&self, name: &'static str, f: &mut dyn FnMut(&'static str, &[f64])) {
        f(name, core::slice::from_ref(self))
    }
}
impl<const N: usize> FieldValue for [f64; N] {
    fn floats(&self, name: &'static str, f: &mut dyn FnMut(&'static str, &[f64])) {
        f(name, self)
    }
}

sample! {
    /// Attitude and rates as the rig senses them (plant → rig driver), topic `rig/state`.
    pub struct RigState {
        pub header: Header,
        pub status: u32,
        pub reserved: u32,
        /// η = (φ, θ, ψ), rad.
        pub eta_rad: [f64; 3],
        /// η̇, Euler-angle rates of the paper's model (1), rad/s.
        pub eta_rate_rad_s: [f64; 3],
    }
}

sample! {
    /// Position and velocity (plant → position controller), topic `nav/position`.
    /// In flight a GNSS or motion-capture driver takes the plant's role.
    pub struct NavPosition {
        pub header: Header,
        pub status: u32,
        pub reserved: u32,
        /// ξ = (x, y, z), m, z up.
        pub pos_m: [f64; 3],
        /// ξ̇, m/s.
        pub vel_m_s: [f64; 3],
    }
}

sample! {
    /// The emulator's full truth, topic `plant/truth` (for logs and metrics only: no
    /// controller subscribes to it).
    pub struct PlantTruth {
        pub header: Header,
        pub status: u32,
        pub reserved: u32,
        pub pos_m: [f64; 3],
        pub vel_m_s: [f64; 3],
        pub eta_rad: [f64; 3],
        pub eta_rate_rad_s: [f64; 3],
        /// Rotor lift actually produced (after lag and saturation), N.
        pub motor_force_n: [f64; 4],
        /// d(t) of eq. (1), N·m.
        pub disturbance_nm: [f64; 3],
        /// External "hand bump" force on each motor (Case 3), N.
        pub bump_force_n: [f64; 4],
    }
}

sample! {
    /// One IMU reading (rig driver → attitude controller), topic `imu/sample`.
    pub struct ImuSample {
        pub header: Header,
        pub status: u32,
        pub reserved: u32,
        pub eta_rad: [f64; 3],
        pub eta_rate_rad_s: [f64; 3],
    }
}

sample! {
    /// The serial IMU link as the rig driver's `xsens` backend saw it at one tick, topic
    /// `diag/imu_link` (absent with the emulated backend). The counters run from the
    /// start of the run. It carries what [`ImuSample`] has no room for (its layout is
    /// part of the logs and the state hashes): the device's own counter and clock and
    /// the host receive time of the sample the tick used.
    pub struct ImuLink {
        pub header: Header,
        /// `VALID` when the tick's sample is fresh, `HELD` when it is older than
        /// `rig.stale_ticks`, `FAILSAFE` once the device is gone (unplugged).
        pub status: u32,
        pub reserved: u32,
        /// The MTData2 PacketCounter of the sample the tick used.
        pub device_counter: u64,
        /// Its SampleTimeFine (10 kHz device clock).
        pub sample_time_fine: u64,
        /// CLOCK_MONOTONIC ns at which the host read it.
        pub rx_mono_ns: u64,
        /// How old it was when the tick's imu/sample went out, ns.
        pub age_ns: u64,
        /// MTData2 frames decoded, bytes discarded as garbage, candidates with a bad
        /// checksum, cut short, or announcing an oversize payload (the decoder's counts).
        pub frames: u64,
        pub garbage_bytes: u64,
        pub bad_checksum: u64,
        pub truncated: u64,
        pub oversize: u64,
        /// Device samples missing by the PacketCounter (gaps between consecutive frames).
        pub counter_gaps: u64,
        /// Ticks published with a sample older than `rig.stale_ticks`.
        pub stale_ticks: u64,
    }
}

sample! {
    /// The outer loop's output (position → attitude), topic `ctrl/attitude_setpoint`.
    pub struct AttitudeSetpoint {
        pub header: Header,
        pub status: u32,
        pub reserved: u32,
        /// u_t of eq. (9), N.
        pub thrust_n: f64,
        /// (φ_d, θ_d, ψ_d) of eq. (9), rad, before the attitude loop's command filter.
        pub eta_d_rad: [f64; 3],
        /// The reference ξ_d, ξ̇_d, ξ̈_d.
        pub xi_d_m: [f64; 3],
        pub xi_d_dot_m_s: [f64; 3],
        pub xi_d_ddot_m_s2: [f64; 3],
        /// The virtual control v of eq. (28) (or the PD law), m/s².
        pub v_m_s2: [f64; 3],
        /// The I&I estimate ŝ of s = (K1, K2, K3) (zero for PD), N·s/m.
        pub s_hat: [f64; 3],
        /// β of eq. (29) (or the exact variant), N·s/m.
        pub beta: [f64; 3],
        /// How many nav/position samples the loop had received (accepted or rejected)
        /// when it computed this setpoint: what `kestrel replay` feeds it, a realtime
        /// loop that fell behind having lost some to its full queue.
        pub nav_in: u64,
    }
}

sample! {
    /// The inner loop's output (attitude → plant), topic `ctrl/actuator`.
    pub struct ActuatorCommand {
        pub header: Header,
        pub status: u32,
        pub reserved: u32,
        /// u_t and τ = (τ1, τ2, τ3) of eq. (2) after the mixer's saturation, N.
        pub thrust_n: f64,
        pub tau_n: [f64; 3],
        /// Commanded rotor lift f1..f4, N.
        pub motor_force_n: [f64; 4],
        /// Rotor speeds from f_i = k_f ω_i², rad/s.
        pub motor_speed_rad_s: [f64; 4],
        /// η_d and η̇_d after the command filter: what the inner loop tracked, rad, rad/s.
        pub eta_d_rad: [f64; 3],
        pub eta_d_rate_rad_s: [f64; 3],
        /// What the command was decided on: how many imu/sample, ctrl/attitude_setpoint
        /// and ctrl/arm_request samples the loop had received (accepted or rejected),
        /// and the ticks of the newest IMU sample and setpoint it had accepted
        /// (u64::MAX: none yet). A realtime loop decides some ticks on the clock, an
        /// input late, and loses samples to a full queue when it falls behind;
        /// `kestrel replay` feeds it what these say to reproduce its flight.
        pub imu_in: u64,
        pub imu_seq: u64,
        pub setpoint_in: u64,
        pub setpoint_seq: u64,
        pub arm_in: u64,
    }
}

/// The services of a topology, numbered once (timing and status samples carry it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ServiceKind {
    Plant = 0,
    Rig = 1,
    Position = 2,
    Attitude = 3,
    Logger = 4,
}

impl ServiceKind {
    pub const ALL: [ServiceKind; 5] =
        [ServiceKind::Plant, ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude, ServiceKind::Logger];

    /// The services of the real-time chain (all but the logger).
    pub const REALTIME: [ServiceKind; 4] =
        [ServiceKind::Plant, ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude];

    pub fn name(&self) -> &'static str {
        match self {
            ServiceKind::Plant => "plant",
            ServiceKind::Rig => "rig",
            ServiceKind::Position => "position",
            ServiceKind::Attitude => "attitude",
            ServiceKind::Logger => "logger",
        }
    }

    pub fn from_id(id: u32) -> Option<Self> {
        Self::ALL.get(id as usize).copied()
    }

    /// A critical service's death ends the run; the logger is not critical.
    pub fn critical(&self) -> bool {
        !matches!(self, ServiceKind::Logger)
    }
}

sample! {
    /// One loop cycle of one service, topic `diag/timing/<service>` (docs/design.md §3).
    /// All times are CLOCK_MONOTONIC ns.
    pub struct TimingSample {
        pub header: Header,
        /// `ServiceKind as u32`.
        pub service_id: u32,
        pub status: u32,
        /// When the cycle was meant to start: the plant's absolute tick deadline in
        /// realtime mode; the input's publish time for event-driven services.
        pub intended_ns: u64,
        /// When the loop thread woke for this cycle.
        pub wake_ns: u64,
        /// Time spent in `step` (control math or integration), ns.
        pub compute_ns: u64,
        /// When the cycle's output was published.
        pub publish_ns: u64,
        /// Plant only: state[k] published → actuator[k] received, ns (0 elsewhere or on a miss).
        pub e2e_ns: u64,
    }
}

/// Bits of `TimingSample::status`.
pub mod timing {
    /// The actuator of this tick missed its deadline and the previous one was held.
    pub const DEADLINE_MISS: u32 = 1 << 0;
}

sample! {
    /// What a service reports about itself, topic `diag/status/<service>`.
    pub struct ServiceStatus {
        pub header: Header,
        pub service_id: u32,
        /// `ServiceState as u32`.
        pub state: u32,
        /// The scheduling really in effect on the loop thread: libc SCHED_* policy, its
        /// priority, and the CPU it is pinned to (u32::MAX: not pinned to one CPU).
        pub policy: u32,
        pub priority: u32,
        pub cpu: u32,
        /// 1 when mlockall succeeded.
        pub memory_locked: u32,
        /// OS refusals while applying the config's scheduling (count; details on stderr).
        pub sched_problems: u32,
        /// The loop thread's Linux tid, so that a tester can read /proc for it.
        pub tid: u32,
        pub cycles: u64,
        pub deadline_misses: u64,
        pub samples_lost: u64,
        /// The watchdogs so far (`FaultCounts`): ticks flown on held inputs, failsafe
        /// entries, ticks in failsafe; and input samples rejected, every topic together.
        pub held_ticks: u64,
        pub failsafe_entries: u64,
        pub failsafe_ticks: u64,
        pub rejected_inputs: u64,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ServiceState {
    Starting = 0,
    /// Ports open, waiting for the launcher's start.
    Ready = 1,
    Running = 2,
    /// The run is over (the plant flew every tick).
    Done = 3,
    Failed = 4,
}

impl ServiceState {
    pub const ALL: [ServiceState; 5] =
        [ServiceState::Starting, ServiceState::Ready, ServiceState::Running, ServiceState::Done, ServiceState::Failed];

    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.get(v as usize).copied()
    }

    pub fn name(&self) -> &'static str {
        match self {
            ServiceState::Starting => "starting",
            ServiceState::Ready => "ready",
            ServiceState::Running => "running",
            ServiceState::Done => "done",
            ServiceState::Failed => "failed",
        }
    }
}

sample! {
    /// The launcher's word to the topology, topic `launcher/control`.
    pub struct RunControl {
        pub header: Header,
        /// `RunCommand as u32`.
        pub command: u32,
        pub reserved: u32,
        /// CLOCK_MONOTONIC ns of tick 0 in realtime mode (a little in the future).
        pub t0_mono_ns: u64,
    }
}

sample! {
    /// `kestrel arm` / `kestrel disarm` to the attitude service, topic `ctrl/arm_request`.
    pub struct ArmRequest {
        pub header: Header,
        /// `ArmCommand as u32`.
        pub command: u32,
        /// 1 when the requester saw every service of the topology running (the preflight
        /// check only it can make); the attitude service checks the IMU and the attitude.
        pub all_services_running: u32,
        /// Echoed in the [`ArmState`] that answers it.
        pub request_id: u64,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ArmCommand {
    Arm = 1,
    Disarm = 2,
}

sample! {
    /// The motors' arming state, topic `ctrl/arm_state`: sent by the attitude service at
    /// the start, on every change and in answer to every request.
    pub struct ArmState {
        pub header: Header,
        /// `ArmStateKind as u32`.
        pub state: u32,
        /// The preflight checks the last refused request failed (`arm_refused::*` bits),
        /// 0 when it was granted.
        pub refused: u32,
        /// The request answered (0: a change of the service's own, e.g. at the start).
        pub request_id: u64,
        /// Roll and pitch the arming check saw, rad.
        pub tilt_rad: [f64; 2],
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ArmStateKind {
    Disarmed = 0,
    Armed = 1,
    /// The motor output lost its commands while armed: stopped, until re-armed.
    SignalLost = 2,
}

impl ArmStateKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Disarmed),
            1 => Some(Self::Armed),
            2 => Some(Self::SignalLost),
            _ => None,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Self::Disarmed => "disarmed",
            Self::Armed => "armed",
            Self::SignalLost => "signal lost",
        }
    }
}

/// The preflight checks of [`ArmState::refused`].
pub mod arm_refused {
    pub const IMU_NOT_FRESH: u32 = 1 << 0;
    pub const ATTITUDE_OUTSIDE_LIMITS: u32 = 1 << 1;
    pub const SERVICES_NOT_RUNNING: u32 = 1 << 2;

    pub const NAMES: [(u32, &str); 3] = [
        (IMU_NOT_FRESH, "IMU data not fresh"),
        (ATTITUDE_OUTSIDE_LIMITS, "attitude outside the arming limits"),
        (SERVICES_NOT_RUNNING, "not every service running"),
    ];
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RunCommand {
    Start = 1,
    Stop = 2,
}

/// A sample the logger records: its ROS 2 message name and `ros2msg` definition.
/// The definition lists the struct's fields in order with their CDR types, so that
/// the `#[repr(C)]` bytes behind a little-endian CDR encapsulation header *are* the
/// CDR serialisation (checked by `schemas_match_the_layout`).
pub trait LogSample: Stamped + Copy + 'static {
    /// `kestrel_msgs/msg/<Type>`
    const SCHEMA_NAME: &'static str;
    /// The `ros2msg` text, with `kestrel_msgs/Header` appended as a dependency.
    fn schema() -> String {
        format!("{}\n{}\nMSG: kestrel_msgs/Header\n{}", Self::FIELDS, SCHEMA_SEPARATOR, HEADER_FIELDS)
    }
    /// The message's own field list.
    const FIELDS: &'static str;
    /// The struct's field names, in order.
    const FIELD_NAMES: &'static [&'static str];
    /// Each field that holds floats, by name, with its values.
    fn floats(&self, f: &mut dyn FnMut(&'static str, &[f64]));
    /// Each integer field (`status`, `reserved`, counts), by name, with its value.
    fn integers(&self, f: &mut dyn FnMut(&'static str, u64));
}

/// The separator ROS 2 tooling puts between a message and its dependencies.
pub const SCHEMA_SEPARATOR: &str =
    "================================================================================";

pub const HEADER_FIELDS: &str = "uint64 seq\nuint64 stamp_ns\nuint64 pub_mono_ns\n";

/// The 4-byte CDR encapsulation header of a little-endian plain CDR payload.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The CDR bytes of a sample: the encapsulation header, then its `#[repr(C)]` bytes.
pub fn to_cdr<T: LogSample>(s: &T, out: &mut Vec<u8>) {
    const { assert!(cfg!(target_endian = "little"), "the CDR_LE view needs a little-endian host") };
    out.clear();
    out.extend_from_slice(&CDR_LE_HEADER);
    // SAFETY: T is #[repr(C)] of u64/u32/f64 only with no padding (samples tests),
    // so every byte is initialised.
    let bytes = unsafe { core::slice::from_raw_parts(s as *const T as *const u8, core::mem::size_of::<T>()) };
    out.extend_from_slice(bytes);
}

/// A sample back from its CDR bytes; None if the header or the length is wrong.
pub fn from_cdr<T: LogSample>(data: &[u8]) -> Option<T> {
    if data.len() != 4 + core::mem::size_of::<T>() || data[..4] != CDR_LE_HEADER {
        return None;
    }
    // SAFETY: length checked; every bit pattern is a valid u64/u32/f64, and
    // read_unaligned copes with the 4-byte offset.
    Some(unsafe { core::ptr::read_unaligned(data[4..].as_ptr() as *const T) })
}

/// A sample with a `status` word (the bits of [`status`]).
pub trait HasStatus {
    fn status(&self) -> u32;
    fn status_mut(&mut self) -> &mut u32;
}

macro_rules! has_status {
    ($($t:ty),*) => {$(
        impl HasStatus for $t {
            fn status(&self) -> u32 { self.status }
            fn status_mut(&mut self) -> &mut u32 { &mut self.status }
        }
    )*};
}
has_status!(RigState, NavPosition, PlantTruth, ImuSample, AttitudeSetpoint, ActuatorCommand);

/// A data sample whose floats can all be overwritten: fault injection (`[[fault]]`).
pub trait Corrupt {
    fn corrupt(&mut self, value: f64);
}

macro_rules! corrupt {
    ($($t:ty: $($f:ident),+;)*) => {$(
        impl Corrupt for $t {
            fn corrupt(&mut self, value: f64) {
                $( corrupt!(@field self.$f, value); )+
            }
        }
    )*};
    (@field $x:expr, $v:expr) => { corrupt_field(&mut $x, $v) };
}

/// One float field, or every element of an array of them.
fn corrupt_field<F: CorruptField>(f: &mut F, v: f64) {
    f.set_all(v);
}

trait CorruptField {
    fn set_all(&mut self, v: f64);
}
impl CorruptField for f64 {
    fn set_all(&mut self, v: f64) {
        *self = v;
    }
}
impl<const N: usize> CorruptField for [f64; N] {
    fn set_all(&mut self, v: f64) {
        self.iter_mut().for_each(|x| *x = v);
    }
}

corrupt! {
    RigState: eta_rad, eta_rate_rad_s;
    NavPosition: pos_m, vel_m_s;
    PlantTruth: pos_m, vel_m_s, eta_rad, eta_rate_rad_s, motor_force_n, disturbance_nm, bump_force_n;
    ImuSample: eta_rad, eta_rate_rad_s;
    AttitudeSetpoint: thrust_n, eta_d_rad, xi_d_m, xi_d_dot_m_s, xi_d_ddot_m_s2, v_m_s2, s_hat, beta;
    ActuatorCommand: thrust_n, tau_n, motor_force_n, motor_speed_rad_s, eta_d_rad, eta_d_rate_rad_s;
}

/// Anything with a header.
pub trait Stamped {
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

/// The last output sent again for tick `seq` whose input was rejected: the chain
/// still needs that tick, so it goes out `HELD`, its stamp still the time of its data
/// (so the consumer's watchdog sees how old it is). None before any output.
pub fn held_for<T: Stamped + HasStatus + Copy>(last: Option<T>, seq: u64) -> Option<T> {
    let mut o = last?;
    o.header_mut().seq = seq;
    *o.status_mut() |= status::HELD;
    Some(o)
}


/// Something done to one sample, whatever its type (see [`AnySample::visit`]).
pub trait SampleFn {
    fn call<T: crate::topology::Sample>(&mut self, s: &T);
}

macro_rules! any_sample {
    ($($t:ident),*) => {
        /// A sample of any of the bus's types, by value: what a task that takes every
        /// topic (the logger) receives. `From` each sample type.
        #[derive(Debug, Clone, Copy)]
        pub enum AnySample { $($t($t)),* }
        $(impl From<$t> for AnySample {
            fn from(s: $t) -> Self { AnySample::$t(s) }
        })*
        impl AnySample {
            /// `f` on the sample, at its own type.
            pub fn visit(&self, f: &mut impl SampleFn) {
                match self { $(AnySample::$t(s) => f.call(s)),* }
            }
            pub fn header(&self) -> &Header {
                match self { $(AnySample::$t(s) => &s.header),* }
            }
        }
    };
}
any_sample!(RigState, NavPosition, PlantTruth, ImuSample, ImuLink, AttitudeSetpoint, ActuatorCommand, TimingSample, ServiceStatus, RunControl, ArmRequest, ArmState);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    #[test]
    fn every_data_sample_has_its_status_word_at_the_same_offset() {
        use core::mem::offset_of;
        assert_eq!(offset_of!(RigState, status), STATUS_OFFSET);
        assert_eq!(offset_of!(NavPosition, status), STATUS_OFFSET);
        assert_eq!(offset_of!(PlantTruth, status), STATUS_OFFSET);
        assert_eq!(offset_of!(ImuSample, status), STATUS_OFFSET);
        assert_eq!(offset_of!(AttitudeSetpoint, status), STATUS_OFFSET);
        assert_eq!(offset_of!(ActuatorCommand, status), STATUS_OFFSET);
        assert_eq!(offset_of!(ImuLink, status), STATUS_OFFSET);
    }

    #[test]
    fn samples_have_no_implicit_padding() {
        // Header 24 + status/reserved 8 + the f64 payload: any padding would show here.
        assert_eq!(size_of::<Header>(), 24);
        assert_eq!(size_of::<RigState>(), 32 + 6 * 8);
        assert_eq!(size_of::<NavPosition>(), 32 + 6 * 8);
        assert_eq!(size_of::<PlantTruth>(), 32 + (3 * 5 + 8) * 8);
        assert_eq!(size_of::<ImuSample>(), 32 + 6 * 8);
        assert_eq!(size_of::<AttitudeSetpoint>(), 32 + (1 + 3 * 7 + 1) * 8);
        assert_eq!(size_of::<ActuatorCommand>(), 32 + (1 + 3 + 4 + 4 + 3 + 3 + 5) * 8);
        assert_eq!(align_of::<ActuatorCommand>(), 8);
        assert_eq!(size_of::<TimingSample>(), 32 + 5 * 8);
        assert_eq!(size_of::<ServiceStatus>(), 24 + 8 * 4 + 7 * 8);
        assert_eq!(size_of::<RunControl>(), 32 + 8);
        assert_eq!(size_of::<ImuLink>(), 32 + 11 * 8);
        assert_eq!(size_of::<ArmRequest>(), 24 + 2 * 4 + 8);
        assert_eq!(size_of::<ArmState>(), 24 + 2 * 4 + 8 + 2 * 8);
    }

    /// Bytes a ros2msg field list describes, checking CDR alignment field by field.
    fn cdr_size(fields: &str) -> usize {
        let mut off = 0usize;
        for line in fields.lines().filter(|l| !l.trim().is_empty()) {
            let ty = line.split_whitespace().next().unwrap();
            let (base, n) = match ty.split_once('[') {
                Some((b, rest)) => (b, rest.trim_end_matches(']').parse::<usize>().unwrap()),
                None => (ty, 1),
            };
            let size = match base {
                "uint64" | "float64" => 8,
                "uint32" => 4,
                "kestrel_msgs/Header" => {
                    off += cdr_size(HEADER_FIELDS);
                    continue;
                }
                other => panic!("unexpected type {other}"),
            };
            assert_eq!(off % size, 0, "{line}: CDR would pad here, repr(C) would not");
            off += size * n;
        }
        off
    }

    /// Every sample type of the topology table: its schema, field names and serde
    /// fields agree, and its schema's CDR is its layout.
    fn check_every_topic_type() {
        struct V<'a>(&'a mut dyn FnMut(&'static str, usize, &'static str, &'static [&'static str], serde_json::Value));
        impl crate::topology::TopicVisitor for V<'_> {
            fn visit<T: crate::topology::Sample>(&mut self, _: crate::topology::Topic<T>) {
                let d = T::default();
                (self.0)(T::SCHEMA_NAME, size_of::<T>(), T::FIELDS, T::FIELD_NAMES, serde_json::to_value(d).unwrap());
            }
        }
        let mut f = |name: &'static str, size: usize, fields: &'static str, names: &'static [&'static str], json: serde_json::Value| {
            // The CDR the schema describes is the struct's bytes.
            assert_eq!(cdr_size(fields), size, "{name}");
            // The schema, the field names and the serialised struct name the same
            // fields in the same order: they come from one declaration.
            let schema_names: Vec<&str> = fields.lines().map(|l| l.split_whitespace().nth(1).unwrap()).collect();
            assert_eq!(schema_names, names, "{name}: schema against field names");
            let obj = json.as_object().expect("a struct serialises to an object");
            let mut keys: Vec<&str> = obj.keys().map(|k| k.as_str()).collect();
            let mut sorted = names.to_vec();
            keys.sort_unstable();
            sorted.sort_unstable();
            assert_eq!(keys, sorted, "{name}: serde fields against field names");
        };
        crate::topology::for_each_topic(&mut V(&mut f));
    }

    #[test]
    fn schemas_match_the_layout() {
        check_every_topic_type();
        assert!(RigState::schema().contains("MSG: kestrel_msgs/Header"));
    }

    #[test]
    fn floats_name_every_float_field_with_its_values() {
        let s = ActuatorCommand { thrust_n: 9.5, tau_n: [1.0, 2.0, 3.0], status: 7, ..Default::default() };
        let mut seen = Vec::new();
        s.floats(&mut |name, xs| seen.push((name, xs.to_vec())));
        let names: Vec<&str> = seen.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["thrust_n", "tau_n", "motor_force_n", "motor_speed_rad_s", "eta_d_rad", "eta_d_rate_rad_s"]);
        assert_eq!(seen[0].1, [9.5]);
        assert_eq!(seen[1].1, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn cdr_round_trips() {
        let s = PlantTruth { header: Header { seq: 7, stamp_ns: 14, pub_mono_ns: 99 }, pos_m: [1.0, -2.0, 3.5], ..Default::default() };
        let mut buf = Vec::new();
        to_cdr(&s, &mut buf);
        assert_eq!(&buf[..4], &CDR_LE_HEADER);
        assert_eq!(&buf[4..12], &7u64.to_le_bytes());
        assert_eq!(from_cdr::<PlantTruth>(&buf), Some(s));
        assert_eq!(from_cdr::<RigState>(&buf), None);
    }
}
