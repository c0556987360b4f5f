//! The ground-link process: observers on the bus, one Foxglove channel per logged
//! topic (the log's `ros2msg` schema and CDR bytes), `/tf` and `/scene` from the
//! plant's truth, the SDK's WebSocket server; FlightGear's native FDM and the live
//! KML file from the same truth; and an account of what it did.

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, Context, FoxgloveError, PartialMetadata, RawChannel, Schema, WebSocketServer};
use kestrel_common::config::Config;
use crate::clients::{ArmRequester, FlightGearLink, FlightGearReport, GroundLinks, KmlReport, LiveKml, MavlinkLink, MavlinkReport};
use kestrel_common::samples::{to_cdr, ActuatorCommand, ArmState, ImuSample, PlantTruth, RunCommand};
use kestrel_common::topology::{self, Sample, Topic, TopicVisitor};
use kestrel_runtime::ipc::{Bus, Depth, IpcError, Sub};
use kestrel_runtime::rt;
use kestrel_scene::{RateGate, SceneView, ViewMessage, ViewRates};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub struct BridgeOptions {
    pub instance: String,
    /// The scenario the instance flies (the reference path and the airframe).
    pub cfg: Config,
    /// The links to serve (at least one).
    pub links: GroundLinks,
    /// The arming path a MAVLink ground station's arm and disarm take.
    pub arm: Option<ArmRequester>,
    /// Where to write the [`BridgeReport`] as JSON at the end.
    pub json: Option<PathBuf>,
}

/// What the link did, printed at the end (and written with `--json`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BridgeReport {
    pub instance: String,
    /// ws://ADDR:PORT it served ("" without the Foxglove link).
    pub url: String,
    pub clients_connected: u64,
    pub subscriptions: u64,
    /// Per topic: samples read from the bus.
    pub read: BTreeMap<String, u64>,
    /// Per topic: messages handed to the server while a client was subscribed
    /// (after the rate limit).
    pub offered: BTreeMap<String, u64>,
    /// Messages queued per client before its oldest are dropped.
    pub client_backlog: usize,
    /// The SDK's reports that a client's queue was full and its oldest messages
    /// were dropped (it reports at most once every 30 s, and does not count the
    /// messages: a client's drop count is what it was offered less what it received).
    pub slow_client_reports: u64,
    /// Clients the server dropped (a full control queue, a failed handshake).
    pub clients_dropped: u64,
    /// The link's peak resident memory, KiB.
    pub max_rss_kib: u64,
    /// The CPUs it ran on (the real-time services' CPUs excluded where possible).
    pub cpus: Vec<usize>,
    pub wall_s: f64,
    /// The FlightGear link, when served.
    #[serde(default)]
    pub flightgear: Option<FlightGearReport>,
    /// The live KML file, when kept.
    #[serde(default)]
    pub kml: Option<KmlReport>,
    /// The MAVLink link, when served.
    #[serde(default)]
    pub mavlink: Option<MavlinkReport>,
}

/// What went wrong, for the exit code.
#[derive(Debug)]
pub enum BridgeError {
    /// Bad input (an address that cannot be bound, a port in use): exit 2.
    Input(String),
    /// Anything else: exit 1.
    Failed(String),
}

impl std::fmt::Display for BridgeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BridgeError::Input(m) | BridgeError::Failed(m) => f.write_str(m),
        }
    }
}

impl From<IpcError> for BridgeError {
    fn from(e: IpcError) -> Self {
        BridgeError::Failed(e.to_string())
    }
}

/// The SDK's reports, counted where they bear on the flight's account.
static SLOW_CLIENT: AtomicU64 = AtomicU64::new(0);
static DROPPED_CLIENT: AtomicU64 = AtomicU64::new(0);

struct SdkLog;

impl log::Log for SdkLog {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= log::Level::Info && m.target().starts_with("foxglove")
    }
    fn log(&self, r: &log::Record) {
        if !self.enabled(r.metadata()) {
            return;
        }
        let text = r.args().to_string();
        if text.contains("outbox for client") {
            SLOW_CLIENT.fetch_add(1, Ordering::Relaxed);
        } else if text.starts_with("Dropping client") || text.contains("disconnecting") {
            DROPPED_CLIENT.fetch_add(1, Ordering::Relaxed);
        } else if r.level() > log::Level::Warn {
            // The SDK's routine info (client connected, subscribed…) stays quiet.
            return;
        }
        eprintln!("kestrel bridge: foxglove: {text}");
    }
    fn flush(&self) {}
}

/// Clients and subscriptions, from the server's callbacks.
#[derive(Default)]
struct Counts {
    clients: AtomicU64,
    subscriptions: AtomicU64,
}

impl ServerListener for Counts {
    fn on_client_connect(&self) {
        self.clients.fetch_add(1, Ordering::Relaxed);
    }
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.subscriptions.fetch_add(1, Ordering::Relaxed);
    }
}

/// One topic forwarded: its observer, its channel, its rate limit.
struct Forward<T: Sample> {
    topic: &'static str,
    sub: Sub<T>,
    channel: Arc<RawChannel>,
    gate: RateGate,
    buf: Vec<u8>,
    read: u64,
    offered: u64,
}

/// A [`Forward`] of any sample type.
trait Pump {
    /// Everything buffered, forwarded; how many samples.
    fn pump(&mut self, view: &mut ViewChannels) -> Result<u64, IpcError>;
    fn counts(&self) -> (&'static str, u64, u64);
}

impl<T: Sample> Pump for Forward<T> {
    fn pump(&mut self, view: &mut ViewChannels) -> Result<u64, IpcError> {
        let mut n = 0;
        while let Some(s) = self.sub.try_recv()? {
            n += 1;
            self.read += 1;
            let stamp_ns = s.header().stamp_ns;
            let any = &s as &dyn std::any::Any;
            if let Some(truth) = any.downcast_ref::<PlantTruth>() {
                view.offer(truth);
            } else if let Some(cmd) = any.downcast_ref::<ActuatorCommand>() {
                view.offer_actuator(cmd);
            } else if let Some(imu) = any.downcast_ref::<ImuSample>() {
                if let Some(m) = &mut view.mavlink {
                    m.offer_imu(imu);
                }
            } else if let Some(a) = any.downcast_ref::<ArmState>() {
                if let Some(m) = &mut view.mavlink {
                    m.offer_arm_state(a);
                }
            }
            // The gate runs whether or not anyone listens, so a client that joins
            // sees the same decimation as one that was there from the start.
            if self.gate.pass(stamp_ns) && self.channel.has_sinks() {
                to_cdr(&s, &mut self.buf);
                // Log time = the tick's time, in both modes: a live plot's time axis
                // is the flight's.
                self.channel.log_with_meta(&self.buf, PartialMetadata { log_time: Some(stamp_ns) });
                self.offered += 1;
            }
        }
        Ok(n)
    }
    fn counts(&self) -> (&'static str, u64, u64) {
        (self.topic, self.read, self.offered)
    }
}

/// Everything made of the plant's truth: the 3D view and its two channels, and the
/// FlightGear and KML links.
struct ViewChannels {
    view: SceneView,
    tf: Arc<RawChannel>,
    scene: Arc<RawChannel>,
    offered: [u64; 2],
    flightgear: Option<FlightGearLink>,
    kml: Option<LiveKml>,
    mavlink: Option<MavlinkLink>,
}

impl ViewChannels {
    fn offer_actuator(&mut self, cmd: &ActuatorCommand) {
        if let Some(k) = &mut self.kml {
            k.offer_actuator(cmd);
        }
        if let Some(m) = &mut self.mavlink {
            m.offer_actuator(cmd);
        }
    }

    fn offer(&mut self, truth: &PlantTruth) {
        if let Some(fg) = &mut self.flightgear {
            fg.offer(truth);
        }
        if let Some(k) = &mut self.kml {
            k.offer_truth(truth);
        }
        if let Some(m) = &mut self.mavlink {
            m.offer_truth(truth);
        }
        let (tf, scene, offered) = (&self.tf, &self.scene, &mut self.offered);
        self.view.offer(truth, |m, stamp_ns| {
            let (ch, i, bytes) = match m {
                ViewMessage::Tf(b) => (tf, 0, b),
                ViewMessage::Scene(b) => (scene, 1, b),
            };
            if ch.has_sinks() {
                ch.log_with_meta(bytes, PartialMetadata { log_time: Some(stamp_ns) });
                offered[i] += 1;
            }
        });
    }
}

struct OpenForwards<'a> {
    bus: &'a Bus,
    ctx: &'a Arc<Context>,
    cfg: &'a Config,
    out: Vec<Box<dyn Pump>>,
    error: Option<BridgeError>,
}

impl TopicVisitor for OpenForwards<'_> {
    fn visit<T: Sample>(&mut self, topic: Topic<T>) {
        if !topic.logged || self.error.is_some() {
            return;
        }
        // The recorder's depth: in lockstep, where a full buffer holds the chain back,
        // it absorbs seconds of this thread being descheduled.
        let sub = match self.bus.observer_with_depth(topic, Depth::Recorder) {
            Ok((s, _)) => s,
            Err(e) => {
                self.error = Some(e.into());
                return;
            }
        };
        let channel = ChannelBuilder::new(topic.name)
            .context(self.ctx)
            .message_encoding("cdr")
            .schema(Schema::new(T::SCHEMA_NAME, "ros2msg", T::schema().into_bytes()))
            .build_raw();
        match channel {
            Ok(channel) => self.out.push(Box::new(Forward {
                topic: topic.name,
                sub,
                channel,
                gate: RateGate::new(self.cfg.ground.rate_of(topic.name)),
                buf: Vec::with_capacity(512),
                read: 0,
                offered: 0,
            })),
            Err(e) => self.error = Some(BridgeError::Failed(format!("channel {}: {e}", topic.name))),
        }
    }
}

fn view_channel(ctx: &Arc<Context>, topic: &str, s: kestrel_scene::ViewSchema) -> Result<Arc<RawChannel>, BridgeError> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("protobuf")
        .schema(Schema::new(s.name, s.encoding, s.data))
        .build_raw()
        .map_err(|e| BridgeError::Failed(format!("channel {topic}: {e}")))
}

/// Off the real-time services' CPUs where another is allowed: the whole process
/// (the SDK's threads inherit it). The CPUs it may run on.
fn place_off_realtime(cfg: &Config) -> Vec<usize> {
    use kestrel_common::samples::ServiceKind;
    let allowed = rt::allowed_cpus();
    let rt_cpus: Vec<usize> = ServiceKind::REALTIME
        .iter()
        .filter(|k| cfg.sched.of(**k).priority.is_some())
        .filter_map(|k| kestrel_runtime::service::cpu_of(*k, cfg))
        .collect();
    let mine: Vec<usize> = allowed.iter().copied().filter(|c| !rt_cpus.contains(c)).collect();
    if mine.is_empty() || mine.len() == allowed.len() {
        return allowed;
    }
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes within it;
    // sched_setaffinity reads the size we pass.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in &mine {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return allowed;
        }
    }
    mine
}

fn max_rss_kib() -> u64 {
    // SAFETY: getrusage fills the struct we pass.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } == 0 {
        u.ru_maxrss.max(0) as u64
    } else {
        0
    }
}

/// Whether no `kestrel up` holds the instance's lock any more (we take and drop it).
fn launcher_gone(instance: &str) -> bool {
    rt::lock_exclusive(&format!("instance-{instance}")).is_ok()
}

/// How long the link waits for a starting topology's topics.
const OPEN_TIMEOUT: Duration = Duration::from_secs(10);

/// How often the link drains the bus: a few ticks' worth, far inside the buffers.
const DRAIN_PERIOD: Duration = Duration::from_millis(2);

/// Serve `opts.instance` until it stops (or we are told to). Prints
/// `kestrel bridge: instance `…` ground links ready: …` ([`READY_LINE`]) on stdout
/// once every link is open.
pub fn run(opts: &BridgeOptions) -> Result<BridgeReport, BridgeError> {
    let _ = log::set_logger(&SdkLog).map(|()| log::set_max_level(log::LevelFilter::Info));
    let cpus = place_off_realtime(&opts.cfg);
    rt::install_termination_handler();
    let bus = Bus::open(&opts.instance, &format!("bridge-{}", std::process::id()), opts.cfg.run.mode)?;
    let (control, _) = bus.observer(topology::LAUNCHER_CONTROL)?;
    let (ctx, mut forwards) = open_forwards(&bus, &opts.cfg)?;
    let mut view = open_view(&ctx, opts)?;
    let counts = Arc::new(Counts::default());
    let server = opts.links.foxglove.map(|addr| start_server(opts, addr, &ctx, &counts)).transpose()?;
    let url = server.as_ref().map(|(_, url)| url.clone()).unwrap_or_default();
    say_ready(opts, &url);

    let t0 = Instant::now();
    let outcome = forward_until_stop(&opts.instance, &control, &mut forwards, &mut view);
    let mut report = BridgeReport {
        instance: opts.instance.clone(),
        url,
        clients_connected: counts.clients.load(Ordering::Relaxed),
        subscriptions: counts.subscriptions.load(Ordering::Relaxed),
        client_backlog: opts.cfg.ground.client_backlog,
        slow_client_reports: SLOW_CLIENT.load(Ordering::Relaxed),
        clients_dropped: DROPPED_CLIENT.load(Ordering::Relaxed),
        max_rss_kib: max_rss_kib(),
        cpus,
        wall_s: t0.elapsed().as_secs_f64(),
        ..Default::default()
    };
    report.flightgear = view.flightgear.as_ref().map(|f| f.report().clone());
    report.kml = view.kml.as_mut().map(LiveKml::finish);
    report.mavlink = view.mavlink.as_ref().map(|m| m.report().clone());
    for f in &forwards {
        let (t, read, offered) = f.counts();
        report.read.insert(t.to_string(), read);
        report.offered.insert(t.to_string(), offered);
    }
    report.offered.insert(kestrel_scene::TF_TOPIC.into(), view.offered[0]);
    report.offered.insert(kestrel_scene::SCENE_TOPIC.into(), view.offered[1]);
    let written = opts.json.as_ref().map_or(Ok(()), |p| {
        let text = serde_json::to_string_pretty(&report).map_err(|e| BridgeError::Failed(e.to_string()))?;
        std::fs::write(p, text + "\n").map_err(|e| BridgeError::Failed(format!("{}: {e}", p.display())))
    });
    // A client that stopped reading holds its connection's task in a socket write:
    // the server gets a second to close, and the process ends either way.
    if let Some((server, _)) = server {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            server.stop().wait_blocking();
            let _ = tx.send(());
        });
        let _ = rx.recv_timeout(Duration::from_secs(1));
    }
    // Attached to an instance that has ended: what our own node kept of it goes
    // (`remove_stale` touches nothing while any node of it lives).
    drop(forwards);
    drop(control);
    drop(bus);
    if !Bus::instance_alive(&opts.instance) {
        Bus::remove_stale(&opts.instance);
    }
    written?;
    outcome.map(|()| report)
}

/// An observer and a channel per logged topic, in a context of their own. The
/// topics exist once their publishers do: a link started beside a topology that is
/// still starting waits for them (a few seconds at most).
fn open_forwards(bus: &Bus, cfg: &Config) -> Result<(Arc<Context>, Vec<Box<dyn Pump>>), BridgeError> {
    let t = Instant::now();
    loop {
        let ctx = Context::new();
        let mut open = OpenForwards { bus, ctx: &ctx, cfg, out: Vec::new(), error: None };
        topology::for_each_topic(&mut open);
        let OpenForwards { out, error, .. } = open;
        match error {
            None => return Ok((ctx, out)),
            Some(e) if t.elapsed() > OPEN_TIMEOUT || rt::termination_requested() => return Err(e),
            Some(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// The line `kestrel up` waits for (on stdout): every link this bridge serves is open.
pub const READY_LINE: &str = "ground links ready";

fn say_ready(opts: &BridgeOptions, url: &str) {
    use std::io::Write;
    let mut links = Vec::new();
    if !url.is_empty() {
        links.push(format!("{url} (Foxglove: Open connection → Foxglove WebSocket)"));
    }
    if let Some(to) = opts.links.flightgear {
        links.push(format!("FlightGear native FDM to udp://{to} at {} Hz", opts.cfg.ground.flightgear_rate_hz));
    }
    if let Some(p) = &opts.links.kml {
        links.push(format!("KML {} (rewritten every second)", p.display()));
    }
    if let Some(to) = opts.links.mavlink {
        links.push(format!("MAVLink 2 to udp://{to}"));
    }
    let mut out = std::io::stdout();
    let _ = writeln!(out, "kestrel bridge: instance `{}` {READY_LINE}: {}", opts.instance, links.join("; "));
    let _ = out.flush();
}

/// The 3D view's `/tf` and `/scene` channels, at the rates `[ground]` asks for, and
/// the FlightGear and KML links asked for.
fn open_view(ctx: &Arc<Context>, opts: &BridgeOptions) -> Result<ViewChannels, BridgeError> {
    let cfg = &opts.cfg;
    let flightgear = match opts.links.flightgear {
        Some(to) => Some(FlightGearLink::open(to, cfg).map_err(|e| BridgeError::Input(format!("cannot send to FlightGear at {to}: {e}")))?),
        None => None,
    };
    let mavlink = match opts.links.mavlink {
        Some(to) => Some(MavlinkLink::open(to, cfg, opts.arm.clone()).map_err(|e| BridgeError::Input(format!("cannot send MAVLink to {to}: {e}")))?),
        None => None,
    };
    let kml = match &opts.links.kml {
        Some(p) => Some(LiveKml::open(p.clone(), cfg).map_err(|e| BridgeError::Input(format!("cannot write the KML file {}: {e}", p.display())))?),
        None => None,
    };
    let g = &cfg.ground;
    let view_rate = |topic: &str, default: f64| g.rate_hz.get(topic).copied().unwrap_or(default);
    let d = ViewRates::default();
    let rates = ViewRates {
        tf_hz: view_rate(kestrel_scene::TF_TOPIC, d.tf_hz),
        scene_hz: view_rate(kestrel_scene::SCENE_TOPIC, d.scene_hz),
        ..d
    };
    Ok(ViewChannels {
        view: SceneView::new(cfg, rates),
        tf: view_channel(ctx, kestrel_scene::TF_TOPIC, kestrel_scene::tf_schema())?,
        scene: view_channel(ctx, kestrel_scene::SCENE_TOPIC, kestrel_scene::scene_schema())?,
        offered: [0; 2],
        flightgear,
        kml,
        mavlink,
    })
}

/// The SDK's WebSocket server on `addr`, and the `ws://` URL it serves.
fn start_server(opts: &BridgeOptions, addr: SocketAddr, ctx: &Arc<Context>, counts: &Arc<Counts>) -> Result<(foxglove::WebSocketServerHandle, String), BridgeError> {
    let server = WebSocketServer::new()
        .context(ctx)
        .name(format!("kestrel {}", opts.instance))
        .bind(addr.ip().to_string(), addr.port())
        .message_backlog_size(opts.cfg.ground.client_backlog)
        .listener(counts.clone())
        .start_blocking()
        .map_err(|e| match e {
            FoxgloveError::Bind(io) => BridgeError::Input(format!("cannot listen on {addr}: {io}")),
            other => BridgeError::Failed(format!("the WebSocket server: {other}")),
        })?;
    let host = match addr {
        SocketAddr::V6(a) => format!("[{}]", a.ip()),
        SocketAddr::V4(a) => a.ip().to_string(),
    };
    let url = format!("ws://{host}:{}", server.port());
    Ok((server, url))
}

/// Drains the bus into the channels every [`DRAIN_PERIOD`] until the launcher's
/// Stop, a termination signal, or a launcher that is gone.
fn forward_until_stop(
    instance: &str,
    control: &Sub<kestrel_common::samples::RunControl>,
    forwards: &mut [Box<dyn Pump>],
    view: &mut ViewChannels,
) -> Result<(), BridgeError> {
    let mut last_alive_check = Instant::now();
    loop {
        let mut stop = false;
        match control.try_recv() {
            Ok(Some(c)) if c.command == RunCommand::Stop as u32 => stop = true,
            Ok(_) => {}
            Err(e) => return Err(e.into()),
        }
        forwards.iter_mut().try_for_each(|f| f.pump(view).map(drop))?;
        if let Some(m) = &mut view.mavlink {
            m.poll();
        }
        if stop || rt::termination_requested() {
            return Ok(());
        }
        // A launcher killed before its Stop: its instance lock is free (our own node
        // keeps the instance "alive" in iceoryx2's eyes, so that cannot tell).
        if last_alive_check.elapsed() > Duration::from_secs(1) {
            last_alive_check = Instant::now();
            if launcher_gone(instance) {
                eprintln!("kestrel bridge: the instance's launcher is gone");
                return Ok(());
            }
        }
        std::thread::sleep(DRAIN_PERIOD);
    }
}

/// The end-of-run lines of `kestrel bridge`.
pub fn human(r: &BridgeReport) -> String {
    let offered: u64 = r.offered.values().sum();
    let read: u64 = r.read.values().sum();
    let mut s = if r.url.is_empty() {
        format!("kestrel bridge: read {read} samples over {:.1} s", r.wall_s)
    } else {
        format!(
            "kestrel bridge: {} client(s), {} subscription(s) over {:.1} s; read {read} samples, offered {offered} messages to subscribed clients",
            r.clients_connected, r.subscriptions, r.wall_s
        )
    };
    // Two different things, each said only when it happened: a slow client (its
    // queue dropped its oldest), and a connection the server dropped (a failed
    // WebSocket handshake, such as a plain HTTP request, or a full control queue).
    if r.slow_client_reports > 0 {
        s += &format!(
            "\nkestrel bridge: a client fell behind ({} report(s)): its queue of {} messages dropped its oldest",
            r.slow_client_reports, r.client_backlog
        );
    }
    if r.clients_dropped > 0 {
        s += &format!(
            "\nkestrel bridge: {} connection(s) dropped by the server (a failed WebSocket handshake, such as a plain HTTP request, or a full control queue)",
            r.clients_dropped
        );
    }
    if let Some(f) = &r.flightgear {
        s += &format!("\nkestrel bridge: FlightGear: {} packet(s) sent to {} at {} Hz, {} send error(s)", f.sent, f.to, f.rate_hz, f.send_errors);
    }
    if let Some(m) = &r.mavlink {
        s += &format!(
            "\nkestrel bridge: MAVLink: {} message(s) sent to {}, {} send error(s); {} datagram(s) received ({} malformed, {} from elsewhere, dropped); arming {} accepted, {} denied; {} command(s) unsupported",
            m.sent, m.to, m.send_errors, m.received, m.malformed, m.foreign, m.arm_accepted, m.arm_denied, m.unsupported
        );
    }
    if let Some(k) = &r.kml {
        s += &format!("\nkestrel bridge: KML: {} written {} time(s), {} track point(s) at {} Hz", k.path, k.writes, k.points, k.rate_hz);
        if let Some(e) = &k.last_error {
            s += &format!(", {} failed write(s) (last: {e})", k.write_errors);
        }
        if k.samples_dropped > 0 {
            s += &format!(", {} sample(s) dropped (its writer fell behind)", k.samples_dropped);
        }
    }
    s += &format!("\nkestrel bridge: peak memory {:.1} MiB, on CPU(s) {:?}", r.max_rss_kib as f64 / 1024.0, r.cpus);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_says_a_dropped_connection_and_a_slow_client_apart() {
        let probed = BridgeReport { clients_dropped: 1, ..Default::default() };
        let s = human(&probed);
        assert!(s.contains("1 connection(s) dropped by the server"), "{s}");
        assert!(!s.contains("fell behind"), "a plain HTTP probe is no slow client: {s}");
        let slow = BridgeReport { slow_client_reports: 2, client_backlog: 1024, ..Default::default() };
        let s = human(&slow);
        assert!(s.contains("a client fell behind (2 report(s)): its queue of 1024 messages"), "{s}");
        assert!(!s.contains("dropped by the server"), "{s}");
    }
}
