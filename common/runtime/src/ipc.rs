//! The IPC layer over iceoryx2: one instance per topology, the topics' QoS defined
//! once, and event-driven inboxes.
//!
//! * An **instance** name gives every iceoryx2 file of a topology its own prefix
//!   (`kst_<instance>_`), so two topologies (or parallel tests) on one machine never
//!   see each other.
//! * Every topic is a publish-subscribe service opened from its entry in the
//!   topology table (`kestrel_common::topology`), with the QoS of its class
//!   ([`qos`]): the data topics are lossless in lockstep (backpressure); everything
//!   else — the data topics in realtime, and the diag and control topics always —
//!   overflows rather than block a publisher.
//! * Every consumer owns an **inbox**: an event service `inbox/<service>`. A
//!   publisher notifies the inboxes of the services its topic wakes, so each service
//!   blocks on exactly one listener with a bounded timeout (the watchdog's hook) —
//!   no polling sleeps.
//! * **Nothing is open to other users.** iceoryx2's node and service records live
//!   in this user's private directory ([`iox_root`], mode 0700) instead of the shared
//!   `/tmp/iceoryx2`, and [`secure_shared_memory`] makes the one segment iceoryx2
//!   creates world-writable (`…global_mgmt`, its node counter) owner-only.

use kestrel_common::config::Mode;
use kestrel_common::samples::ServiceKind;
use kestrel_common::topology::{Sample, Topic, TopicClass};
use core::fmt::Debug;
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

pub type Svc = ipc::Service;

/// The marker every sample type carries (re-exported so services need not name iceoryx2).
pub use iceoryx2::prelude::ZeroCopySend;

/// What went wrong on the bus. iceoryx2's own error (each call has its own type) is
/// kept as its text in `cause`.
#[derive(Debug, Clone, PartialEq)]
pub enum IpcError {
    /// The instance name cannot be an iceoryx2 prefix.
    InvalidInstance(String),
    /// A port (publisher, subscriber, notifier, listener, node) could not be opened.
    Open { what: &'static str, name: String, cause: String },
    /// An operation on an open port failed.
    Io { op: &'static str, cause: String },
}

impl core::fmt::Display for IpcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            IpcError::InvalidInstance(i) => write!(f, "instance name `{i}`: use 1..32 of [A-Za-z0-9-]"),
            IpcError::Open { what, name, cause } => write!(f, "{what} {name}: {cause}"),
            IpcError::Io { op, cause } => write!(f, "{op}: {cause}"),
        }
    }
}
impl std::error::Error for IpcError {}

fn open_err<'a, E: Debug>(what: &'static str, name: &'a str) -> impl FnOnce(E) -> IpcError + 'a {
    move |e| IpcError::Open { what, name: name.to_string(), cause: format!("{e:?}") }
}

fn io_err<E: Debug>(op: &'static str) -> impl FnOnce(E) -> IpcError {
    move |e| IpcError::Io { op, cause: format!("{e:?}") }
}

/// The file prefix of an instance: `kst_<instance>_`.
pub fn prefix_of(instance: &str) -> String {
    format!("kst_{instance}_")
}

/// Instance names are 1..32 of `[A-Za-z0-9-]`. No `_`: the prefix `kst_<instance>_`
/// then names exactly one instance (with `_` allowed, instance `p`'s prefix `kst_p_`
/// would also match every file of an instance `p_q`).
pub fn valid_instance(instance: &str) -> bool {
    !instance.is_empty() && instance.len() <= 32 && instance.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
}

/// The instance a file of ours belongs to (`kst_<instance>_…`), if it is one.
pub fn instance_of_file(name: &str) -> Option<&str> {
    let rest = name.strip_prefix("kst_")?;
    let (inst, _) = rest.split_once('_')?;
    valid_instance(inst).then_some(inst)
}

/// Where iceoryx2 keeps its node and service records and event sockets:
/// `<temp>/kestrel-<uid>/iox`, private to this user (see
/// [`crate::rt::user_runtime_dir`]). The default, `/tmp/iceoryx2`, is a predictable
/// path any user could create first and then own.
pub fn iox_root() -> Result<std::path::PathBuf, IpcError> {
    let base = crate::rt::user_runtime_dir().map_err(io_err("runtime directory"))?;
    crate::rt::private_subdir(&base.join("iox")).map_err(io_err("iceoryx2 directory"))
}

/// The iceoryx2 config of an instance.
pub fn iox_config(instance: &str) -> Result<Config, IpcError> {
    if !valid_instance(instance) {
        return Err(IpcError::InvalidInstance(instance.to_string()));
    }
    let mut c = Config::default();
    c.global.prefix = FileName::new(prefix_of(instance).as_bytes()).map_err(open_err("prefix", instance))?;
    let root = iox_root()?;
    let root = format!("{}/", root.display());
    c.global.set_root_path(&Path::new(root.as_bytes()).map_err(open_err("root path", &root))?);
    Ok(c)
}

/// The directory of POSIX shared memory segments.
const SHM_DIR: &str = "/dev/shm";

/// Make every shared memory segment of the instance owner-only, and refuse any that
/// another user owns. iceoryx2 gives its global management segment mode 0666 on
/// purpose (any user's nodes may join a default domain); a flight has no such
/// users. The launcher calls this right after its own node created the segment and
/// before any service starts. What remains is the microseconds between iceoryx2's
/// chmod and ours, in which a local user could open the 16-byte node counter.
pub fn secure_shared_memory(instance: &str) -> Result<usize, IpcError> {
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
    // SAFETY: geteuid has no preconditions.
    let uid = unsafe { libc::geteuid() };
    let mut changed = 0;
    for path in files_in(std::path::Path::new(SHM_DIR), instance) {
        // O_NOFOLLOW: a link planted under our name is refused, never followed.
        let f = match std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC).open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(IpcError::Io { op: "secure shared memory", cause: format!("{}: {e}", path.display()) }),
        };
        let m = f.metadata().map_err(io_err("secure shared memory"))?;
        if m.uid() != uid {
            return Err(IpcError::Io {
                op: "secure shared memory",
                cause: format!("{} belongs to uid {}, not to this user (uid {uid}): refusing to fly on it", path.display(), m.uid()),
            });
        }
        if m.permissions().mode() & 0o077 != 0 {
            f.set_permissions(std::fs::Permissions::from_mode(0o600)).map_err(io_err("secure shared memory"))?;
            changed += 1;
        }
    }
    Ok(changed)
}

/// The files of exactly this instance under `dir` (recursively, never through links).
fn files_in(dir: &std::path::Path, instance: &str) -> Vec<std::path::PathBuf> {
    fn collect(dir: &std::path::Path, instance: &str, out: &mut Vec<std::path::PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd.flatten() {
            let p = e.path();
            let Ok(ft) = e.file_type() else { continue };
            if ft.is_dir() {
                collect(&p, instance, out);
            } else if instance_of_file(&e.file_name().to_string_lossy()) == Some(instance) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    collect(dir, instance, &mut out);
    out
}

/// How long a lossless publisher waits for a full subscriber before it gives up on
/// that subscriber for this sample (a SIGKILLed logger must not hang the chain).
pub const BACKPRESSURE_TIMEOUT: Duration = Duration::from_secs(2);

/// Topic QoS, one place. `recorder_depth` is the logger's (and the ground link's)
/// buffer on a recorded topic, sized from the drain period and the rates: the logger
/// drains every 5 ms, in which a lockstep chain at ~45 000 ticks/s publishes about
/// 225 samples a topic (so lockstep never waits on it), and 512 is 1 s at 500 Hz: the
/// disk stall a realtime log rides out before it loses its oldest samples (counted,
/// in the log's metadata and the summary). It was 4096 (8 s), but every publisher's
/// segment holds max_subscribers × this depth, and every process that maps a segment
/// locks it: /dev/shm 60 MB and 180 MB locked against 9.5 MB and 80 MB now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub recorder_depth: usize,
    pub consumer_depth: usize,
    pub history: usize,
    /// A full buffer drops its oldest sample instead of blocking the publisher.
    pub safe_overflow: bool,
}

/// A tool's observer's buffer (`kestrel echo`, `topics`): it drains every 2 ms.
pub const OBSERVER_DEPTH: usize = 256;
/// The recorder's buffer on a recorded topic (see [`Qos`]).
pub const RECORDER_DEPTH: usize = 512;

/// The QoS of a topic: of its class, and by whether it is recorded (`logged`). Every
/// publisher's segment holds max_subscribers × the deepest buffer a subscriber may
/// ask for, so only a recorded topic offers the recorder's depth; the others (the
/// statuses, the launcher's control) no more than an observer's, a sixteenth of the
/// shared memory.
pub fn qos(mode: Mode, class: TopicClass, logged: bool) -> Qos {
    let lossless = mode == Mode::Lockstep && class == TopicClass::Data;
    Qos {
        max_publishers: 2,
        // consumer + logger + launcher + `kestrel echo`/`topics`, with room.
        max_subscribers: 8,
        recorder_depth: if logged { RECORDER_DEPTH } else { OBSERVER_DEPTH },
        consumer_depth: 4,
        history: 1,
        safe_overflow: !lossless,
    }
}

/// What iceoryx2's node list says of an instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// At least one node is alive.
    Alive,
    /// The list succeeded and every node in it is dead (or there is none).
    Dead,
    /// It could not be told (a node being created, one we may not inspect, an error).
    Unknown,
}

/// Which buffer a subscriber asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Depth {
    /// A real-time consumer: a few samples (it keeps up, or the newest matters).
    Consumer,
    /// The logger: deep enough to ride out a slow disk.
    Recorder,
}

/// One process's connection to an instance.
pub struct Bus {
    node: Node<Svc>,
    mode: Mode,
    instance: String,
}

impl Bus {
    pub fn open(instance: &str, node_name: &str, mode: Mode) -> Result<Self, IpcError> {
        let cfg = iox_config(instance)?;
        let name = NodeName::new(node_name).map_err(open_err("node name", node_name))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&cfg)
            // Our own handler (crate::rt) decides what a signal means for a loop.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(open_err("node", node_name))?;
        Ok(Self { node, mode, instance: instance.to_string() })
    }

    /// The futex inbox of `service` when the instance has them (`ipc.events =
    /// "futex"`: the launcher creates every inbox before any service starts).
    fn futex_inbox(&self, service: ServiceKind) -> Option<std::path::PathBuf> {
        let p = crate::futex::path_of(&self.instance, service.name());
        std::fs::symlink_metadata(&p).is_ok().then_some(p)
    }

    /// Which wake-ups this instance uses: "futex" or "unix_datagram".
    pub fn events_of(instance: &str) -> &'static str {
        let any = ServiceKind::ALL.iter().any(|k| std::fs::symlink_metadata(crate::futex::path_of(instance, k.name())).is_ok());
        if any {
            "futex"
        } else {
            "unix_datagram"
        }
    }

    /// The launcher, for `ipc.events = "futex"`: every woken service's inbox, created
    /// (exclusively, mode 0600) before any service starts.
    pub fn create_futex_inboxes(instance: &str) -> Result<(), IpcError> {
        for k in ServiceKind::ALL {
            let p = crate::futex::path_of(instance, k.name());
            crate::futex::create(&p).map_err(io_err("futex inbox"))?;
        }
        Ok(())
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    fn pubsub<T: Sample>(
        &self,
        name: &'static str,
        class: TopicClass,
        logged: bool,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, IpcError> {
        let svc_name = ServiceName::new(name).map_err(open_err("topic name", name))?;
        let q = qos(self.mode, class, logged);
        self.node
            .service_builder(&svc_name)
            .publish_subscribe::<T>()
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .subscriber_max_buffer_size(q.recorder_depth)
            .history_size(q.history)
            .enable_safe_overflow(q.safe_overflow)
            .open_or_create()
            .map_err(open_err("topic", name))
    }

    fn inbox(&self, service: ServiceKind) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        let name = format!("inbox/{}", service.name());
        let svc_name = ServiceName::new(&name).map_err(open_err("inbox name", &name))?;
        self.node
            .service_builder(&svc_name)
            .event()
            .max_notifiers(16)
            .max_listeners(2)
            .open_or_create()
            .map_err(open_err("inbox", &name))
    }

    /// A publisher on `topic` that wakes the services the table says it wakes.
    pub fn publisher<T: Sample>(&self, topic: Topic<T>) -> Result<Pub<T>, IpcError> {
        let svc = self.pubsub::<T>(topic.name, topic.class, topic.logged)?;
        let strategy = if qos(self.mode, topic.class, topic.logged).safe_overflow {
            BackpressureStrategy::DiscardData
        } else {
            BackpressureStrategy::RetryUntilDelivered
        };
        let publisher = svc
            .publisher_builder()
            .backpressure_strategy(strategy)
            // iceoryx2 waits adaptively (spin, yield, sleep) between retries; give up
            // on a subscriber that stays full, or when we are asked to stop.
            .set_backpressure_handler(|info: &iceoryx2::port::BackpressureInfo| {
                if info.elapsed_time > BACKPRESSURE_TIMEOUT || crate::rt::termination_requested() {
                    iceoryx2::port::BackpressureAction::DiscardData
                } else {
                    iceoryx2::port::BackpressureAction::FollowBackpressureyStrategy
                }
            })
            .create()
            .map_err(open_err("publisher", topic.name))?;
        let mut notifiers = Vec::with_capacity(topic.wakes.len());
        for w in topic.wakes {
            if let Some(p) = self.futex_inbox(*w) {
                notifiers.push(Wake::Futex(crate::futex::FutexWake::open(&p).map_err(io_err("futex inbox"))?));
                continue;
            }
            let inbox = self.inbox(*w)?;
            let n = inbox.notifier_builder().create().map_err(open_err("notifier", w.name()))?;
            notifiers.push(Wake::Iox(Box::new(IoxWake { inbox, notifier: n, reconnects: 0, backoff: 0 })));
        }
        Ok(Pub { publisher, notifiers: core::cell::RefCell::new(notifiers) })
    }

    /// A subscriber on `topic` with the buffer `depth` asks for.
    pub fn subscriber<T: Sample>(&self, topic: Topic<T>, depth: Depth) -> Result<Sub<T>, IpcError> {
        let svc = self.pubsub::<T>(topic.name, topic.class, topic.logged)?;
        let q = qos(self.mode, topic.class, topic.logged);
        let n = match depth {
            Depth::Consumer => q.consumer_depth,
            Depth::Recorder => q.recorder_depth,
        };
        let subscriber = svc.subscriber_builder().buffer_size(n).create().map_err(open_err("subscriber", topic.name))?;
        Ok(Sub { subscriber })
    }

    /// A tool's subscriber on an existing topic, whatever its QoS (`kestrel echo`,
    /// `kestrel topics`), with the number of publishers it has. On a lossless
    /// (lockstep) topic a slow observer slows the chain: drain it promptly.
    pub fn observer<T: Sample>(&self, topic: Topic<T>) -> Result<(Sub<T>, usize), IpcError> {
        self.observer_buffered(topic, OBSERVER_DEPTH)
    }

    /// An observer (see [`Self::observer`]) with a consumer's or the recorder's
    /// buffer: the ground link's, which must absorb its own scheduling delays.
    pub fn observer_with_depth<T: Sample>(&self, topic: Topic<T>, depth: Depth) -> Result<(Sub<T>, usize), IpcError> {
        let q = qos(self.mode, topic.class, topic.logged);
        self.observer_buffered(topic, match depth {
            Depth::Consumer => q.consumer_depth,
            Depth::Recorder => q.recorder_depth,
        })
    }

    fn observer_buffered<T: Sample>(&self, topic: Topic<T>, buffer: usize) -> Result<(Sub<T>, usize), IpcError> {
        let name = ServiceName::new(topic.name).map_err(open_err("topic name", topic.name))?;
        let svc = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .open()
            .map_err(open_err("topic", topic.name))?;
        let publishers = svc.dynamic_config().number_of_publishers();
        // No deeper than the topic offers (an unrecorded topic: an observer's depth).
        let buffer = buffer.min(svc.static_config().subscriber_max_buffer_size());
        let subscriber = svc.subscriber_builder().buffer_size(buffer).create().map_err(open_err("subscriber", topic.name))?;
        Ok((Sub { subscriber }, publishers))
    }

    /// Names of the publish-subscribe services of an instance.
    pub fn list_topics(instance: &str) -> Result<Vec<String>, IpcError> {
        let cfg = iox_config(instance)?;
        let mut out = Vec::new();
        <Svc as iceoryx2::prelude::Service>::list(&cfg, |d| {
            if matches!(
                d.static_details.messaging_pattern(),
                iceoryx2::service::static_config::messaging_pattern::MessagingPattern::PublishSubscribe(_)
            ) {
                out.push(d.static_details.name().to_string());
            }
            CallbackProgression::Continue
        })
        .map_err(io_err("list services"))?;
        out.sort();
        Ok(out)
    }

    /// Instances with files in /dev/shm (live or stale: see [`Bus::instance_alive`]).
    pub fn instances() -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(SHM_DIR)
            .map(|rd| {
                rd.flatten()
                    .filter_map(|e| instance_of_file(&e.file_name().to_string_lossy()).map(str::to_string))
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v.dedup();
        v
    }

    /// Whether a process of the instance may be alive, by iceoryx2's node liveness
    /// (not by which files exist). Looking creates nothing.
    pub fn instance_alive(instance: &str) -> bool {
        Self::liveness(instance) != Liveness::Dead
    }

    /// The instance's liveness. Only `Dead` — the listing succeeded and every node
    /// it found is dead — allows removing its files; a node being created, one we may
    /// not inspect, or a listing that failed all count as possibly alive.
    pub fn liveness(instance: &str) -> Liveness {
        let Ok(cfg) = iox_config(instance) else { return Liveness::Unknown };
        let (mut alive, mut unsure) = (false, false);
        let listed = Node::<Svc>::list(&cfg, |s| {
            match s {
                NodeState::Alive(_) => alive = true,
                NodeState::Dead(_) => {}
                _ => unsure = true,
            }
            CallbackProgression::Continue
        });
        match (listed, alive, unsure) {
            (Err(_), _, _) | (Ok(_), false, true) => Liveness::Unknown,
            (Ok(_), true, _) => Liveness::Alive,
            // No live node in *our* records. That says "dead" only if the instance
            // was ever ours: our iceoryx2 directory holds records of it (a run killed
            // mid-flight leaves its service records and dead nodes there), or all it
            // left is the management segment (what a finished run leaves). Service
            // segments in /dev/shm with no record here belong to a process with
            // another TMPDIR or user, whose nodes we cannot see: never removed on our say.
            (Ok(_), false, false) => {
                let ours = iox_root().map(|r| !files_in(&r, instance).is_empty()).unwrap_or(false);
                // Only segments of this user count: another user's under our names
                // are squats, removed where we may and refused where not.
                use std::os::unix::fs::MetadataExt;
                // SAFETY: geteuid has no preconditions.
                let me = unsafe { libc::geteuid() };
                let in_shm = files_in(std::path::Path::new(SHM_DIR), instance).iter().any(|p| {
                    // Our futex inboxes are the launcher's, not a node's: no evidence either.
                    !p.to_string_lossy().ends_with(".global_mgmt")
                        && !p.to_string_lossy().ends_with(".futex")
                        && std::fs::symlink_metadata(p).is_ok_and(|m| m.uid() == me)
                });
                if ours || !in_shm {
                    Liveness::Dead
                } else {
                    Liveness::Unknown
                }
            }
        }
    }

    /// The files of exactly this instance in /dev/shm and in its iceoryx2 directory.
    pub fn files_of(instance: &str) -> Vec<std::path::PathBuf> {
        let mut out = files_in(std::path::Path::new(SHM_DIR), instance);
        if let Ok(root) = iox_root() {
            out.extend(files_in(&root, instance));
        }
        out
    }

    /// The shared memory an instance holds in /dev/shm now (pages in use, not the
    /// files' nominal sizes), KiB.
    pub fn shm_kib(instance: &str) -> u64 {
        use std::os::unix::fs::MetadataExt;
        files_in(std::path::Path::new(SHM_DIR), instance).iter().filter_map(|p| std::fs::metadata(p).ok()).map(|m| m.blocks() * 512 / 1024).sum()
    }

    /// Remove what a dead instance left behind: its dead nodes' resources (iceoryx2
    /// removes only what dead nodes own), then, once the instance is certainly dead
    /// ([`Liveness::Dead`]), its remaining files. False when it may still be alive.
    pub fn remove_stale(instance: &str) -> bool {
        let _ = Self::cleanup_dead_nodes(instance);
        if Self::liveness(instance) != Liveness::Dead {
            return false;
        }
        for f in Self::files_of(instance) {
            let _ = std::fs::remove_file(f);
        }
        true
    }

    /// This service's inbox listener.
    pub fn inbox_listener(&self, service: ServiceKind) -> Result<Inbox, IpcError> {
        if let Some(p) = self.futex_inbox(service) {
            return Ok(Inbox::Futex(crate::futex::FutexInbox::open(&p).map_err(io_err("futex inbox"))?));
        }
        let listener = self.inbox(service)?.listener_builder().create().map_err(open_err("listener", service.name()))?;
        Ok(Inbox::Iox(Box::new(listener)))
    }

    /// Remove what SIGKILLed processes of this instance left behind.
    pub fn cleanup_dead_nodes(instance: &str) -> Result<usize, IpcError> {
        let cfg = iox_config(instance)?;
        let mut dead = Vec::new();
        Node::<Svc>::list(&cfg, |state| {
            if let NodeState::Dead(view) = state {
                dead.push(view);
            }
            CallbackProgression::Continue
        })
        .map_err(io_err("list nodes"))?;
        let n = dead.len();
        for d in dead {
            let _ = d.try_remove_stale_resources();
        }
        Ok(n)
    }
}

pub struct Pub<T: Sample> {
    publisher: Publisher<Svc, T, ()>,
    /// A cell: a lost connection is repaired from `send(&self)`.
    notifiers: core::cell::RefCell<Vec<Wake>>,
}

/// One consumer's inbox a publisher wakes.
enum Wake {
    /// iceoryx2's event (unix datagram socket), with the factory to reconnect it
    /// (boxed: its factory is large; made once, at the publisher's creation).
    Iox(Box<IoxWake>),
    /// A futex word in shared memory (`ipc.events = "futex"`).
    Futex(crate::futex::FutexWake),
}

impl Wake {
    fn notify(&mut self) -> Result<(), IpcError> {
        match self {
            Wake::Iox(w) => w.notify(),
            Wake::Futex(w) => {
                w.notify();
                Ok(())
            }
        }
    }
}

struct IoxWake {
    inbox: iceoryx2::service::port_factory::event::PortFactory<Svc>,
    notifier: Notifier<Svc>,
    reconnects: u64,
    /// Sends to skip before trying again after a reconnect that reached no one (a
    /// consumer that died: its listener is listed until it is cleaned up).
    backoff: u32,
}

impl IoxWake {
    /// Notify; if no listener was reached while the inbox has one, reconnect once.
    /// iceoryx2 0.10's notifier drops a connection whose send failed as
    /// "disconnected" and makes a new one only when the inbox's listener list
    /// changes, so a single refused send (seen under heavy load) would otherwise
    /// leave the consumer unwoken for the rest of the run, waking only on its
    /// watchdog slice. A fresh notifier connects to the listeners there are now.
    fn notify(&mut self) -> Result<(), IpcError> {
        let reached = self.notifier.notify().map_err(io_err("notify"))?;
        if reached > 0 {
            self.backoff = 0;
            return Ok(());
        }
        if self.backoff > 0 {
            self.backoff -= 1;
            return Ok(());
        }
        if self.inbox.dynamic_config().number_of_listeners() > 0 {
            self.notifier = self.inbox.notifier_builder().create().map_err(io_err("reconnect notifier"))?;
            self.reconnects += 1;
            // Rare, and worth knowing about: said once per reconnect, on stderr.
            eprintln!("kestrel: a wake-up of {} reached no listener; reconnected ({} so far)", self.inbox.name(), self.reconnects);
            if self.notifier.notify().map_err(io_err("notify"))? == 0 {
                self.backoff = 500;
            }
        }
        Ok(())
    }
}

static LOANS: core::sync::atomic::AtomicU64 = core::sync::atomic::AtomicU64::new(0);

/// Samples this process has loaned from iceoryx2. iceoryx2 0.10 heap-allocates one
/// 48-byte Arc per loan (`ChunkMutSharedState`, sample_mut_uninit.rs:327); counting
/// loans lets a service tell that allocation apart from any of its own.
pub fn loans() -> u64 {
    LOANS.load(core::sync::atomic::Ordering::Relaxed)
}

impl<T: Sample> Pub<T> {
    /// Stamp pub_mono_ns, send, wake the consumers. Returns the publish time.
    pub fn send(&self, mut v: T) -> Result<u64, IpcError> {
        let now = crate::rt::mono_now_ns();
        v.header_mut().pub_mono_ns = now;
        if crate::alloc_count::counted_thread() {
            LOANS.fetch_add(1, core::sync::atomic::Ordering::Relaxed);
        }
        let sample = self.publisher.loan_uninit().map_err(io_err("loan"))?;
        sample.write_payload(v).send().map_err(io_err("send"))?;
        for n in self.notifiers.borrow_mut().iter_mut() {
            n.notify()?;
        }
        Ok(now)
    }

    /// Connects subscribers that joined since the last send and hands them the
    /// topic's history. iceoryx2 does this only inside a send, so on a topic that
    /// is rarely sent (the launcher's control) a late observer would otherwise see
    /// the last command only at the next one.
    pub fn connect_late_subscribers(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }
}

pub struct Sub<T: Sample> {
    subscriber: Subscriber<Svc, T, ()>,
}

impl<T: Sample> Sub<T> {
    /// The next buffered sample, copied out of shared memory.
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        Ok(self.subscriber.receive().map_err(io_err("receive"))?.map(|s| *s))
    }
}

/// A service's inbox: what wakes it.
pub enum Inbox {
    /// iceoryx2's event listener (a unix datagram socket; boxed, made once at start).
    Iox(Box<Listener<Svc>>),
    /// A futex word in shared memory (`ipc.events = "futex"`).
    Futex(crate::futex::FutexInbox),
}

impl Inbox {
    /// Waits first yield the CPU once before they sleep (the futex inbox,
    /// [`crate::futex::FutexInbox::set_yield`]); iceoryx2's events always sleep.
    pub fn set_yield(&mut self, on: bool) {
        if let Inbox::Futex(f) = self {
            f.set_yield(on);
        }
    }

    /// No notify has come since the last wait returned: the futex inbox's generation
    /// word is where that wait left it. iceoryx2's events cannot say (false).
    #[inline]
    pub fn quiet_since_wait(&self) -> bool {
        match self {
            Inbox::Futex(f) => f.quiet_since_wait(),
            Inbox::Iox(_) => false,
        }
    }

    /// The futex inbox's notify count where the last wait left it (None for
    /// iceoryx2's events, which keep no count).
    #[inline]
    pub fn notifies_seen(&self) -> Option<u32> {
        match self {
            Inbox::Futex(f) => Some(f.notifies_seen()),
            Inbox::Iox(_) => None,
        }
    }

    /// Block until woken or `timeout`; true when woken.
    ///
    /// The wait is a `ppoll` on the listener's socket, then a non-blocking drain of
    /// its notifications. Not iceoryx2's `timed_wait`: that sets SO_RCVTIMEO, which
    /// the kernel rounds up to whole jiffies (4 ms at HZ=250), two ticks late for a
    /// watchdog that must act inside a 2 ms tick; `ppoll` sleeps on an hrtimer.
    /// A signal that interrupts the wait (EINTR: a SIGSTOP/SIGCONT, a debugger, a
    /// profiler) is an early return with nothing to do, never an error: the caller's
    /// loop checks its inputs and deadlines and waits again.
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        self.wait_for(1, timeout)
    }

    /// [`Self::wait`] for `n` notifies: the futex inbox sleeps until the n-th (a task
    /// that needs both its inputs is not woken by the first); iceoryx2's events wake
    /// at the first, as for one.
    pub fn wait_for(&self, n: u32, timeout: Duration) -> Result<bool, IpcError> {
        let listener = match self {
            Inbox::Futex(f) => return Ok(f.wait_for(n, timeout)),
            Inbox::Iox(l) => l,
        };
        // SAFETY: the descriptor stays valid as long as the listener (iceoryx2 says so
        // for the port's lifetime); ppoll reads one pollfd and the timespec.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: `pfd` and `ts` live on this stack frame for the call; nfds = 1
        // matches the one pollfd, and a null sigmask leaves the mask unchanged.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
        if rc < 0 {
            let e = std::io::Error::last_os_error();
            return if e.raw_os_error() == Some(libc::EINTR) { Ok(false) } else { Err(io_err("ppoll")(e)) };
        }
        if rc == 0 {
            return Ok(false);
        }
        match listener.try_wait(|_| {}) {
            Ok(n) => Ok(n > 0),
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(io_err("try_wait")(e)),
        }
    }
}
