//! The paper's virtual clients as live ground links: FlightGear's native FDM over UDP
//! and a Google Earth KML file kept up to date. Each takes the plant's truth as the
//! bridge reads it, and neither can hold the flight back: a UDP send that fails (no
//! listener, a full buffer) is counted and the next frame goes on; a KML write that
//! fails is counted and the next second tries again.

use crate::fgfdm::{self, FdmFrame, FG_NET_FDM_SIZE};
use crate::geodetic::{ned_state, Geodetic};
use crate::kml::{self, FlightTrack, KmlHeader};
use kestrel_common::config::{Config, GeoOrigin};
pub use kestrel_scene::Pacer;
use kestrel_common::samples::{status, ActuatorCommand, ArmCommand, PlantTruth};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// Which ground links a bridge serves.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroundLinks {
    /// The Foxglove WebSocket server's address.
    pub foxglove: Option<SocketAddr>,
    /// Where FlightGear listens for native FDM packets.
    pub flightgear: Option<SocketAddr>,
    /// The live KML file.
    pub kml: Option<PathBuf>,
    /// Where the MAVLink ground station listens (`udpout:`).
    pub mavlink: Option<SocketAddr>,
}

impl GroundLinks {
    pub fn any(&self) -> bool {
        self.foxglove.is_some() || self.flightgear.is_some() || self.kml.is_some() || self.mavlink.is_some()
    }
}

/// A non-blocking UDP socket on an ephemeral port of `to`'s family.
fn ephemeral_udp(to: SocketAddr) -> std::io::Result<UdpSocket> {
    let any = match to {
        SocketAddr::V4(_) => SocketAddr::from((std::net::Ipv4Addr::UNSPECIFIED, 0)),
        SocketAddr::V6(_) => SocketAddr::from((std::net::Ipv6Addr::UNSPECIFIED, 0)),
    };
    let sock = UdpSocket::bind(any)?;
    sock.set_nonblocking(true)?;
    Ok(sock)
}

/// A rotor's lift f = k_f ω² as its speed, rev/min.
pub fn rotor_rpm(lift_n: f64, k_f: f64) -> f64 {
    (lift_n.max(0.0) / k_f).sqrt() * 60.0 / std::f64::consts::TAU
}

/// The FDM frame of one truth sample: placed at `origin`, the rotors turning at the
/// speed of their lift unless the motors are disarmed.
pub fn fdm_frame(origin: &GeoOrigin, k_f: f64, truth: &PlantTruth, unix_time_s: u32) -> FdmFrame {
    let running = truth.status & status::DISARMED == 0;
    FdmFrame {
        state: ned_state(origin, truth),
        rotor_rpm: truth.motor_force_n.map(|f| if running { rotor_rpm(f, k_f) } else { 0.0 }),
        running,
        unix_time_s,
    }
}

fn unix_now_s() -> u32 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_secs() as u32)
}

/// What the FlightGear link did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightGearReport {
    /// udp://HOST:PORT it sent to.
    pub to: String,
    pub rate_hz: f64,
    /// Packets sent.
    pub sent: u64,
    /// Sends that failed (no listener: ECONNREFUSED; a full socket buffer).
    pub send_errors: u64,
}

/// FGNetFDM v24 packets to one peer, at a rate.
pub struct FlightGearLink {
    sock: UdpSocket,
    origin: GeoOrigin,
    k_f: f64,
    gate: Pacer,
    buf: [u8; FG_NET_FDM_SIZE],
    report: FlightGearReport,
}

impl FlightGearLink {
    /// A non-blocking UDP socket on an ephemeral port of `to`'s family, connected to
    /// `to` (the peer's ICMP "port unreachable" then comes back as a send error).
    pub fn open(to: SocketAddr, cfg: &Config) -> std::io::Result<Self> {
        let sock = ephemeral_udp(to)?;
        sock.connect(to)?;
        let rate_hz = cfg.ground.flightgear_rate_hz;
        Ok(Self {
            sock,
            origin: cfg.ground.origin,
            k_f: cfg.plant.k_f,
            gate: Pacer::new(rate_hz),
            buf: [0; FG_NET_FDM_SIZE],
            report: FlightGearReport { to: format!("udp://{to}"), rate_hz, ..Default::default() },
        })
    }

    /// One truth sample: a packet when the rate gate passes it.
    pub fn offer(&mut self, truth: &PlantTruth) {
        if !self.gate.pass(truth.header.stamp_ns) {
            return;
        }
        self.send(truth);
    }

    /// One truth sample as a packet, now.
    pub fn send(&mut self, truth: &PlantTruth) {
        fgfdm::encode(&fdm_frame(&self.origin, self.k_f, truth, unix_now_s()), &mut self.buf);
        loop {
            match self.sock.send(&self.buf) {
                Ok(_) => self.report.sent += 1,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(_) => self.report.send_errors += 1,
            }
            return;
        }
    }

    pub fn report(&self) -> &FlightGearReport {
        &self.report
    }
}

/// Writes `bytes` to `path` atomically: a new file beside it under a name no one can
/// guess (created exclusively, so no file or link already there is followed or
/// removed), then a rename over `path`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::hash::{BuildHasher, Hasher};
    use std::io::Write;
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let mut attempt = 0;
    let (tmp, mut file) = loop {
        // std's RandomState is seeded from the OS's random source.
        let salt = std::collections::hash_map::RandomState::new().build_hasher().finish();
        let tmp = dir.join(format!(".{name}.{salt:016x}.partial"));
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 8 => attempt += 1,
            Err(e) => return Err(e),
        }
    };
    let written = file.write_all(bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        // Ours: created above.
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// What the live KML link did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KmlReport {
    pub path: String,
    pub rate_hz: f64,
    /// Track points in the last document written.
    pub points: u64,
    pub writes: u64,
    pub write_errors: u64,
    /// The last write error, if any.
    pub last_error: Option<String>,
    /// Samples the writer thread was too far behind to take (its queue full).
    #[serde(default)]
    pub samples_dropped: u64,
}

/// How often the live KML file is rewritten (a Google Earth NetworkLink's refresh).
pub const KML_REFRESH: Duration = Duration::from_secs(1);

/// Samples queued for the KML writer: seconds of both topics at 500 Hz.
const KML_QUEUE: usize = 16_384;

enum KmlInput {
    Truth(PlantTruth),
    Actuator(ActuatorCommand),
}

/// A KML file of the flight so far, rewritten every [`KML_REFRESH`] by a thread of
/// its own: the reader only queues samples (never waiting: a full queue drops and
/// counts), so rendering and writing a long flight's document never holds the bus
/// back.
pub struct LiveKml {
    tx: Option<std::sync::mpsc::SyncSender<KmlInput>>,
    writer: Option<std::thread::JoinHandle<KmlReport>>,
    dropped: u64,
}

/// The writer thread's side.
struct KmlWriter {
    path: PathBuf,
    name: String,
    epoch: SystemTime,
    track: FlightTrack,
    reference: Vec<Geodetic>,
    report: KmlReport,
}

impl KmlWriter {
    fn write(&mut self) {
        let doc = kml::render(&KmlHeader { name: &self.name, epoch: self.epoch }, &self.track, &self.reference);
        match write_atomically(&self.path, doc.as_bytes()) {
            Ok(()) => {
                self.report.writes += 1;
                self.report.points = self.track.points().len() as u64;
            }
            Err(e) => {
                self.report.write_errors += 1;
                self.report.last_error = Some(e.to_string());
            }
        }
    }

    fn run(mut self, rx: std::sync::mpsc::Receiver<KmlInput>) -> KmlReport {
        use std::sync::mpsc::RecvTimeoutError;
        let mut next = Instant::now() + KML_REFRESH;
        loop {
            match rx.recv_timeout(next.saturating_duration_since(Instant::now())) {
                Ok(KmlInput::Truth(t)) => {
                    if t.header.seq == 0 {
                        // Flight time 0 is now: the track is dated from the wall
                        // clock at tick 0 (plus flight time, which in lockstep runs
                        // faster than the wall's).
                        self.epoch = SystemTime::now();
                    }
                    self.track.push_truth(&t);
                }
                Ok(KmlInput::Actuator(c)) => self.track.push_actuator(&c),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    self.write();
                    return self.report;
                }
            }
            if Instant::now() >= next {
                self.write();
                next = Instant::now() + KML_REFRESH;
            }
        }
    }
}

impl LiveKml {
    /// The file is written at once (the reference path, no track yet), so a bad path
    /// is known before the flight starts; then the writer thread starts. Attached to
    /// a flight under way, the track is dated from when the link attached.
    pub fn open(path: PathBuf, cfg: &Config) -> std::io::Result<Self> {
        let rate_hz = cfg.ground.kml_rate_hz;
        let mut w = KmlWriter {
            name: format!("kestrel {} (live)", cfg.scenario),
            epoch: SystemTime::now(),
            track: FlightTrack::new(cfg.ground.origin, rate_hz),
            reference: kml::reference_path(cfg, rate_hz.min(10.0)),
            report: KmlReport { path: path.display().to_string(), rate_hz, ..Default::default() },
            path,
        };
        w.write();
        if let Some(e) = w.report.last_error.take() {
            return Err(std::io::Error::other(e));
        }
        let (tx, rx) = std::sync::mpsc::sync_channel(KML_QUEUE);
        let writer = std::thread::Builder::new().name("kml-writer".into()).spawn(move || w.run(rx))?;
        Ok(Self { tx: Some(tx), writer: Some(writer), dropped: 0 })
    }

    fn queue(&mut self, input: KmlInput) {
        if let Some(tx) = &self.tx {
            if tx.try_send(input).is_err() {
                self.dropped += 1;
            }
        }
    }

    pub fn offer_truth(&mut self, truth: &PlantTruth) {
        self.queue(KmlInput::Truth(*truth));
    }

    pub fn offer_actuator(&mut self, cmd: &ActuatorCommand) {
        self.queue(KmlInput::Actuator(*cmd));
    }

    /// The last document written (what was queued, rendered), and the account.
    pub fn finish(&mut self) -> KmlReport {
        drop(self.tx.take());
        let mut r = self.writer.take().and_then(|h| h.join().ok()).unwrap_or_default();
        r.samples_dropped = self.dropped;
        r
    }
}

/// What the arming path answered a ground station's arm or disarm.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmReply {
    pub granted: bool,
    /// The attitude loop answered (false: no answer in time; it may have acted).
    pub answered: bool,
    /// What `kestrel arm` would print: the state, or every failed check.
    pub text: String,
}

/// The arming path `kestrel arm` and `kestrel disarm` take (the tools give it: it asks
/// every service's status and the attitude loop's preflight checks, and waits up to
/// about two seconds).
pub type ArmRequester = std::sync::Arc<dyn Fn(ArmCommand) -> ArmReply + Send + Sync>;

/// How many datagrams one poll reads, at most (every 2 ms: 16 000 a second).
pub const MAX_DATAGRAMS_PER_POLL: usize = 32;

/// What the MAVLink link did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MavlinkReport {
    /// udp://HOST:PORT it sent to.
    pub to: String,
    pub rate_hz: f64,
    pub sent: u64,
    pub send_errors: u64,
    /// Datagrams from the ground station.
    pub received: u64,
    /// Datagrams that held no MAVLink message (dropped).
    pub malformed: u64,
    /// Datagrams from any other address (dropped unread).
    pub foreign: u64,
    /// Receive errors other than "nothing there".
    #[serde(default)]
    pub recv_errors: u64,
    /// Messages that ask nothing of us.
    pub ignored: u64,
    /// Commands answered UNSUPPORTED.
    pub unsupported: u64,
    pub arm_accepted: u64,
    pub arm_denied: u64,
}

/// MAVLink 2 to one ground station over UDP, and its arm and disarm commands through
/// the arming path. Only the ground station's own address is read; every other
/// command is answered UNSUPPORTED and changes nothing.
pub struct MavlinkLink {
    sock: UdpSocket,
    peer: SocketAddr,
    telemetry: crate::mavlink::Telemetry,
    sequence: u8,
    out: Vec<mavlink::dialects::common::MavMessage>,
    frame: Vec<u8>,
    last_heartbeat: Option<Instant>,
    arm: Option<ArmRequester>,
    /// Arms or disarms being answered, each on a thread of its own.
    pending: Vec<(ArmCommand, std::sync::mpsc::Receiver<ArmReply>)>,
    report: MavlinkReport,
}

impl MavlinkLink {
    /// A non-blocking UDP socket on an ephemeral port of `to`'s family.
    pub fn open(to: SocketAddr, cfg: &Config, arm: Option<ArmRequester>) -> std::io::Result<Self> {
        let sock = ephemeral_udp(to)?;
        Ok(Self {
            sock,
            peer: to,
            telemetry: crate::mavlink::Telemetry::new(cfg),
            sequence: 0,
            out: Vec::with_capacity(8),
            frame: Vec::with_capacity(300),
            last_heartbeat: None,
            arm,
            pending: Vec::new(),
            report: MavlinkReport { to: format!("udp://{to}"), rate_hz: cfg.ground.mavlink_rate_hz, ..Default::default() },
        })
    }

    fn flush(&mut self) {
        for m in self.out.drain(..) {
            crate::mavlink::frame(&m, self.sequence, &mut self.frame);
            self.sequence = self.sequence.wrapping_add(1);
            loop {
                match self.sock.send_to(&self.frame, self.peer) {
                    Ok(_) => self.report.sent += 1,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(_) => self.report.send_errors += 1,
                }
                break;
            }
        }
    }

    pub fn offer_truth(&mut self, t: &PlantTruth) {
        self.telemetry.on_truth(t, &mut self.out);
        self.flush();
    }

    pub fn offer_imu(&mut self, s: &kestrel_common::samples::ImuSample) {
        self.telemetry.on_imu(s, &mut self.out);
        self.flush();
    }

    pub fn offer_actuator(&mut self, c: &ActuatorCommand) {
        self.telemetry.on_actuator(c, &mut self.out);
        self.flush();
    }

    pub fn offer_arm_state(&mut self, a: &kestrel_common::samples::ArmState) {
        self.telemetry.on_arm_state(a, &mut self.out);
        self.flush();
    }

    /// The heartbeat when due, the ground station's datagrams (at most
    /// [`MAX_DATAGRAMS_PER_POLL`]: a flood cannot keep the bus reader away), and the
    /// arming answers that have come.
    pub fn poll(&mut self) {
        use crate::mavlink::{inbound, Inbound};
        use mavlink::dialects::common::MavResult;
        if self.last_heartbeat.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
            self.last_heartbeat = Some(Instant::now());
            self.telemetry.heartbeat(&mut self.out);
        }
        let mut buf = [0u8; 512];
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            let (n, from) = match self.sock.recv_from(&mut buf) {
                Ok(r) => r,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(_) => {
                    self.report.recv_errors += 1;
                    break;
                }
            };
            if from != self.peer {
                self.report.foreign += 1;
                continue;
            }
            self.report.received += 1;
            match inbound(&buf[..n]) {
                Inbound::Malformed => self.report.malformed += 1,
                Inbound::Ignored => self.report.ignored += 1,
                Inbound::Unsupported(cmd) => {
                    self.report.unsupported += 1;
                    self.out.push(crate::mavlink::unsupported_ack(cmd));
                }
                Inbound::BadArmParam => {
                    self.report.arm_denied += 1;
                    self.out.push(crate::mavlink::arm_ack(MavResult::MAV_RESULT_DENIED));
                }
                Inbound::Arm { command, .. } => self.ask_arming(command),
            }
        }
        self.answer_arming();
        self.flush();
    }

    /// Asks the arming path on a thread of its own (it waits for the services'
    /// statuses). A request like one being asked (a ground station's retry) is told it
    /// is IN_PROGRESS; a disarm never waits for an arm.
    fn ask_arming(&mut self, command: ArmCommand) {
        use mavlink::dialects::common::MavResult;
        let Some(arm) = self.arm.clone() else {
            self.out.push(crate::mavlink::arm_ack(MavResult::MAV_RESULT_UNSUPPORTED));
            return;
        };
        self.out.push(crate::mavlink::arm_ack(MavResult::MAV_RESULT_IN_PROGRESS));
        if self.pending.iter().any(|(c, _)| *c == command) {
            return;
        }
        let (tx, rx) = std::sync::mpsc::channel();
        let spawned = std::thread::Builder::new().name("mavlink-arm".into()).spawn(move || {
            let _ = tx.send(arm(command));
        });
        match spawned {
            Ok(_) => self.pending.push((command, rx)),
            Err(_) => self.out.push(crate::mavlink::arm_ack(MavResult::MAV_RESULT_FAILED)),
        }
    }

    /// COMMAND_ACK and the answer's text for each arming request answered.
    fn answer_arming(&mut self) {
        use crate::mavlink::{arm_ack, statustexts};
        use mavlink::dialects::common::{MavResult, MavSeverity};
        let mut i = 0;
        while i < self.pending.len() {
            let Ok(reply) = self.pending[i].1.try_recv() else {
                i += 1;
                continue;
            };
            self.pending.swap_remove(i);
            let (result, severity) = match (reply.answered, reply.granted) {
                (true, true) => (MavResult::MAV_RESULT_ACCEPTED, MavSeverity::MAV_SEVERITY_INFO),
                (true, false) => (MavResult::MAV_RESULT_DENIED, MavSeverity::MAV_SEVERITY_WARNING),
                (false, _) => (MavResult::MAV_RESULT_FAILED, MavSeverity::MAV_SEVERITY_ERROR),
            };
            if reply.granted {
                self.report.arm_accepted += 1;
            } else {
                self.report.arm_denied += 1;
            }
            self.out.push(arm_ack(result));
            self.out.extend(statustexts(severity, reply.text.trim()));
        }
    }

    pub fn report(&self) -> &MavlinkReport {
        &self.report
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hovering_rotor_turns_at_the_speed_of_its_lift() {
        // f = k_f ω²: 2.4525 N at k_f = 9e-6 is ω = 522.0 rad/s, 4985 rev/min.
        let rpm = rotor_rpm(2.4525, 9.0e-6);
        assert!((rpm - 522.02 * 60.0 / std::f64::consts::TAU).abs() < 0.5, "{rpm}");
        assert_eq!(rotor_rpm(-0.1, 9.0e-6), 0.0, "no lift, no turn");
        let mut t = PlantTruth { motor_force_n: [2.4525; 4], ..Default::default() };
        let origin = GeoOrigin { lat_deg: 0.0, lon_deg: 0.0, alt_m: 0.0 };
        assert!(fdm_frame(&origin, 9.0e-6, &t, 0).running);
        t.status = status::DISARMED;
        let f = fdm_frame(&origin, 9.0e-6, &t, 0);
        assert!(!f.running && f.rotor_rpm == [0.0; 4], "disarmed rotors stand still");
    }

    #[test]
    fn an_atomic_write_leaves_the_whole_file_and_no_partial() {
        let dir = kestrel_runtime::rt::private_dir("kestrel-kml-test").unwrap();
        let p = dir.join("f.kml");
        write_atomically(&p, b"one").unwrap();
        write_atomically(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["f.kml"], "no temporary file left");
        assert!(write_atomically(&dir.join("missing/f.kml"), b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
