//! The rig driver's `xsens` backend as a runtime task: an Xsens MTi on a serial line.
//!
//! Started, it opens `rig.port` and runs the configuration sequence to measurement
//! (a missing device, a wrong baud rate or a refusal fails the service's start, with
//! the reason). Per tick k — still woken by rig/state[k], the plant's tick — it drains
//! the line without blocking, decodes every MTData2 frame, and publishes imu/sample[k]
//! from the newest sample, converted to Kestrel's η and η̇ (`crate::xsens`). The
//! sample's stamp is the host receive time of that device sample (on the run's time
//! axis, t0 = 0), not the tick's: a 400 Hz device at 500 Hz ticks gives some ticks the
//! previous sample again with its older stamp, and a device that stops (or is
//! unplugged) leaves the last sample going out with a stamp ever older, `HELD` once
//! it is older than `rig.stale_ticks`, so that the attitude loop's IMU watchdog
//! (`failsafe.imu_hold_ticks`) cuts the motors. Every tick also goes out on
//! diag/imu_link with the device's counter, clock and the link's counts.

use crate::xsens::{eta_from_mtdata2, mount_of, output_config};
use kestrel_common::config::Config;
use kestrel_common::results::{FaultCounts, SerialLinkResult};
use kestrel_common::samples::{status, Header, ImuLink, ImuSample, RigState};
use kestrel_common::tick::TickClock;
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::rt::mono_now_ns;
use kestrel_runtime::task::{Inputs, Outbox, Outputs, Task};
use kestrel_xsens::command::{mid, ConfigError, ConfigStep};
use kestrel_xsens::frame::FrameDecoder;
use kestrel_xsens::mount::Mount;
use kestrel_xsens::mtdata2::parse_mtdata2;
use kestrel_xsens::serial::{configure_device, DriverError, SerialError, SerialPort};

/// Reads per tick at most: a line that never runs dry cannot hold the tick.
const MAX_READS_PER_TICK: usize = 16;

/// The newest device sample decoded.
#[derive(Debug, Clone, Copy)]
struct Newest {
    eta: [f64; 3],
    rate: [f64; 3],
    counter: u16,
    stf: u32,
    rx_mono_ns: u64,
}

/// The link's counters, from the run's start.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    unusable: u64,
    counter_gaps: u64,
    stale_ticks: u64,
    ticks_without_sample: u64,
    max_age_ns: u64,
    first_stale_tick: Option<u64>,
    /// The start of the stale stretch that is still running (None once fresh again).
    stale_since_tick: Option<u64>,
    disconnected_at_tick: Option<u64>,
}

pub struct XsensTask {
    port: Option<SerialPort>,
    path: String,
    baud: u32,
    device_id: u32,
    decoder: FrameDecoder,
    mount: Mount,
    newest: Option<Newest>,
    last_counter: Option<u16>,
    t0_mono_ns: u64,
    dt_ns: u64,
    stale_ticks: u64,
    counts: Counts,
    last: Option<ImuSample>,
    buf: [u8; 4096],
}

/// Why the backend could not start, for the service's error line.
#[derive(Debug)]
pub struct StartError(pub String);

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for StartError {}

/// Why the device could not be opened and configured: the `[rig]` field to blame
/// and what happened.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceError {
    pub field: &'static str,
    pub message: String,
}

/// Opens and configures the MTi of `cfg.rig`: the device id, the port (streaming) and
/// the decoder holding whatever followed the last reply. `kestrel up`'s preflight
/// runs the same, so a bad port or baud is found before anything starts.
pub fn open_device(cfg: &Config) -> Result<(SerialPort, FrameDecoder, u32), DeviceError> {
    let rig = &cfg.rig;
    let path = rig.port.clone().unwrap_or_default();
    let err = |field, message| DeviceError { field, message };
    let mut port = SerialPort::open(&path, rig.baud).map_err(|e| match e {
        SerialError::UnsupportedBaud { .. } => err("rig.baud", e.to_string()),
        e => err("rig.port", e.to_string()),
    })?;
    let mut decoder = FrameDecoder::new();
    let timeout_ns = u64::from(rig.config_timeout_ms) * 1_000_000;
    match configure_device(&mut port, &mut decoder, output_config(rig.rate_hz), timeout_ns) {
        Ok(id) => Ok((port, decoder, id)),
        Err(e @ DriverError::NoValidFrame { .. }) => Err(err("rig.baud", format!("{path}: {e} (rig.baud = {})", rig.baud))),
        Err(e @ DriverError::Config(ConfigError::DeviceError { step: ConfigStep::SetOutputConfiguration, .. })) => {
            Err(err("rig.rate_hz", format!("{path}: {e} (rig.rate_hz = {})", rig.rate_hz)))
        }
        Err(e) => Err(err("rig.port", format!("{path}: {e}"))),
    }
}

impl XsensTask {
    /// Opens and configures the device.
    pub fn open(cfg: &Config) -> Result<Self, StartError> {
        let (port, decoder, device_id) = open_device(cfg).map_err(|e| StartError(format!("{}: {}", e.field, e.message)))?;
        eprintln!(
            "rig: MTi {device_id:#010x} on {} at {} baud, streaming {} Hz",
            port.path(),
            cfg.rig.baud,
            cfg.rig.rate_hz
        );
        Ok(Self {
            path: port.path().to_string(),
            port: Some(port),
            baud: cfg.rig.baud,
            device_id,
            decoder,
            mount: mount_of(&cfg.rig),
            newest: None,
            last_counter: None,
            t0_mono_ns: 0,
            dt_ns: cfg.dt_ns(),
            stale_ticks: cfg.rig.stale_ticks.into(),
            counts: Counts::default(),
            last: None,
            buf: [0; 4096],
        })
    }

    /// Reads what the line has now and decodes it; the newest sample wins.
    fn drain(&mut self, k: u64) {
        let Some(port) = self.port.as_mut() else { return };
        for _ in 0..MAX_READS_PER_TICK {
            match port.read_available(&mut self.buf) {
                Ok(0) => return,
                Ok(n) => {
                    let rx = mono_now_ns();
                    let mut input = &self.buf[..n];
                    while let Some(f) = self.decoder.decode(&mut input) {
                        if f.mid != mid::MT_DATA2 {
                            continue;
                        }
                        let parsed = parse_mtdata2(f.payload).ok();
                        let Some((data, (eta, rate))) = parsed.and_then(|d| eta_from_mtdata2(&self.mount, &d).map(|v| (d, v))) else {
                            self.counts.unusable += 1;
                            continue;
                        };
                        let counter = data.packet_counter.unwrap_or(0);
                        if let Some(prev) = self.last_counter {
                            self.counts.counter_gaps += u64::from(counter.wrapping_sub(prev).wrapping_sub(1));
                        }
                        self.last_counter = Some(counter);
                        self.newest = Some(Newest { eta, rate, counter, stf: data.sample_time_fine.unwrap_or(0), rx_mono_ns: rx });
                    }
                }
                Err(e) => {
                    // Unplugged (or the line failed): the last sample goes on, ever older.
                    let why = match e {
                        SerialError::Disconnected => "disconnected".to_string(),
                        other => other.to_string(),
                    };
                    eprintln!("rig: {}: {why} at tick {k}; the last sample is held (the attitude loop's IMU watchdog takes over)", self.path);
                    self.counts.disconnected_at_tick = Some(k);
                    self.port = None;
                    return;
                }
            }
        }
    }

    fn link_sample(&self, k: u64, st: u32, age_ns: u64) -> ImuLink {
        let d = self.decoder.stats();
        let n = self.newest;
        ImuLink {
            header: Header { seq: k, stamp_ns: k * self.dt_ns, pub_mono_ns: 0 },
            status: st,
            reserved: 0,
            device_counter: n.map_or(0, |n| n.counter.into()),
            sample_time_fine: n.map_or(0, |n| n.stf.into()),
            rx_mono_ns: n.map_or(0, |n| n.rx_mono_ns),
            age_ns,
            frames: d.frames,
            garbage_bytes: d.garbage_bytes,
            bad_checksum: d.bad_checksum,
            truncated: d.truncated,
            oversize: d.oversize,
            counter_gaps: self.counts.counter_gaps,
            stale_ticks: self.counts.stale_ticks,
        }
    }
}

impl Task for XsensTask {
    type Input = RigState;
    type Result = SerialLinkResult;

    fn subscribe(&mut self, inputs: &mut Inputs<'_, RigState>) -> Result<(), IpcError> {
        inputs.add(topology::RIG_STATE, |s| s)
    }

    fn advertise(outputs: &mut Outputs<'_>) -> Result<(), IpcError> {
        outputs.add(topology::IMU_SAMPLE)?;
        outputs.add_diagnostic(topology::IMU_LINK)
    }

    /// The run starts: what queued on the line while nobody read it is old, and its
    /// count is not the run's.
    fn on_start(&mut self, clock: TickClock, _out: &mut Outbox<'_>) {
        self.t0_mono_ns = clock.wake_ns(0).unwrap_or_else(mono_now_ns);
        if let Some(p) = &self.port {
            p.discard_input();
        }
        self.decoder = FrameDecoder::new();
        self.newest = None;
        self.last_counter = None;
        self.counts = Counts::default();
    }

    fn on_input(&mut self, s: RigState, now_ns: u64, out: &mut Outbox<'_>) {
        let k = s.header.seq;
        self.drain(k);
        let gone = self.port.is_none();
        let Some(n) = self.newest else {
            // No device sample yet: nothing to say for this tick (the attitude loop's
            // IMU watchdog decides), and a link sample saying so.
            self.counts.ticks_without_sample += 1;
            out.emit(topology::IMU_LINK, self.link_sample(k, if gone { status::FAILSAFE } else { status::HELD }, 0));
            return;
        };
        // On the run's time axis, like every stamp: a sample read before t0 is at 0.
        let stamp_ns = n.rx_mono_ns.saturating_sub(self.t0_mono_ns);
        let age_ticks = k.saturating_sub(stamp_ns / self.dt_ns.max(1));
        let age_ns = now_ns.saturating_sub(n.rx_mono_ns);
        self.counts.max_age_ns = self.counts.max_age_ns.max(age_ns);
        let mut st = status::VALID;
        if age_ticks > self.stale_ticks {
            st |= status::HELD;
            self.counts.stale_ticks += 1;
            self.counts.first_stale_tick.get_or_insert(k);
            self.counts.stale_since_tick.get_or_insert(k);
        } else {
            self.counts.stale_since_tick = None;
        }
        let link_st = if gone { st | status::FAILSAFE } else { st };
        out.emit(topology::IMU_LINK, self.link_sample(k, link_st, age_ns));
        let o = ImuSample {
            header: Header { seq: k, stamp_ns, pub_mono_ns: 0 },
            status: st,
            reserved: 0,
            eta_rad: n.eta,
            eta_rate_rad_s: n.rate,
        };
        self.last = Some(o);
        out.emit(topology::IMU_SAMPLE, o);
    }

    /// Tick `seq`'s rig/state was rejected (a fault on the tick source): the last
    /// output again, `HELD`, its stamp still its data's.
    fn on_rejected(&mut self, _port: usize, seq: u64, _now_ns: u64, out: &mut Outbox<'_>) {
        if let Some(o) = kestrel_common::samples::held_for(self.last, seq) {
            out.emit(topology::IMU_SAMPLE, o);
        }
    }

    fn faults(&self) -> FaultCounts {
        let c = &self.counts;
        FaultCounts {
            held_ticks: c.stale_ticks,
            failsafe_entries: u64::from(c.disconnected_at_tick.is_some()),
            failsafe_ticks: 0,
            first_fault_tick: match (c.first_stale_tick, c.disconnected_at_tick) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
        }
    }

    fn finish(&mut self) -> SerialLinkResult {
        let d = self.decoder.stats();
        let c = &self.counts;
        SerialLinkResult {
            port: self.path.clone(),
            baud: self.baud,
            device_id: self.device_id,
            frames: d.frames,
            garbage_bytes: d.garbage_bytes,
            bad_checksum: d.bad_checksum,
            truncated: d.truncated,
            oversize: d.oversize,
            unusable: c.unusable,
            counter_gaps: c.counter_gaps,
            stale_ticks: c.stale_ticks,
            ticks_without_sample: c.ticks_without_sample,
            max_age_ms: c.max_age_ns as f64 * 1e-6,
            first_stale_tick: c.first_stale_tick,
            silent_from_tick: c.stale_since_tick,
            disconnected_at_tick: c.disconnected_at_tick,
        }
    }
}
