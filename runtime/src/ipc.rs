//! The IPC layer over iceoryx2: one instance per topology, the topics' QoS defined
//! once, and event-driven inboxes.
//!
//! * An **instance** name gives every iceoryx2 file of a topology its own prefix
//!   (`kst_<instance>_`), so two topologies (or parallel tests) on one machine never
//!   see each other.
//! * Every topic is a publish-subscribe service with the QoS of [`qos`]: the data
//!   topics are lossless in lockstep (backpressure); everything else — the data
//!   topics in realtime, and the diag and control topics always — overflows rather
//!   than block a publisher.
//! * Every consumer owns an **inbox**: an event service `inbox/<service>`. A
//!   publisher notifies the inboxes of the topic's consumers ([`crate::topics`]), so
//!   each service blocks on exactly one listener with a bounded timeout (the
//!   watchdog's hook) — no polling sleeps.

use kestrel_common::config::Mode;
use kestrel_common::samples::Stamped;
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

#[derive(Debug, Clone, PartialEq)]
pub struct IpcError(pub String);

impl core::fmt::Display for IpcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for IpcError {}

fn err<E: Debug>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError(format!("{what}: {e:?}"))
}

/// The file prefix of an instance. Instance names are short ASCII words.
pub fn prefix_of(instance: &str) -> String {
    format!("kst_{instance}_")
}

pub fn valid_instance(instance: &str) -> bool {
    !instance.is_empty()
        && instance.len() <= 32
        && instance.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// The iceoryx2 config of an instance.
pub fn iox_config(instance: &str) -> Result<Config, IpcError> {
    let mut c = Config::default();
    c.global.prefix = FileName::new(prefix_of(instance).as_bytes()).map_err(err("instance prefix"))?;
    Ok(c)
}

/// How long a lossless publisher waits for a full subscriber before it gives up on
/// that subscriber for this sample (a SIGKILLed logger must not hang the chain).
pub const BACKPRESSURE_TIMEOUT: Duration = Duration::from_secs(2);

/// Topic QoS, one place. `recorder_depth` is the logger's buffer: deep enough that in
/// realtime it rides out a slow disk for seconds (500 Hz × 8 s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub recorder_depth: usize,
    pub consumer_depth: usize,
    pub history: usize,
    /// Realtime: a full buffer drops its oldest sample instead of blocking.
    pub safe_overflow: bool,
}

pub fn qos(mode: Mode, topic: &str) -> Qos {
    let lossless = mode == Mode::Lockstep && kestrel_common::topics::DATA_TOPICS.contains(&topic);
    Qos {
        max_publishers: 2,
        // consumer + logger + launcher + `kestrel echo`/`topics`, with room.
        max_subscribers: 8,
        recorder_depth: 4096,
        consumer_depth: 4,
        history: 1,
        safe_overflow: !lossless,
    }
}

/// One process's connection to an instance.
pub struct Bus {
    node: Node<Svc>,
    mode: Mode,
}

impl Bus {
    pub fn open(instance: &str, node_name: &str, mode: Mode) -> Result<Self, IpcError> {
        if !valid_instance(instance) {
            return Err(IpcError(format!("instance name `{instance}`: use 1..32 of [A-Za-z0-9_-]")));
        }
        let cfg = iox_config(instance)?;
        let name = NodeName::new(node_name).map_err(err("node name"))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&cfg)
            // Our own handler (crate::rt) decides what a signal means for a loop.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(err("create node"))?;
        Ok(Self { node, mode })
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    fn pubsub<T: ZeroCopySend + Debug + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, IpcError> {
        let name = ServiceName::new(topic).map_err(err("service name"))?;
        let q = qos(self.mode, topic);
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .subscriber_max_buffer_size(q.recorder_depth)
            .history_size(q.history)
            .enable_safe_overflow(q.safe_overflow)
            .open_or_create()
            .map_err(|e| IpcError(format!("topic {topic}: {e:?}")))
    }

    fn inbox(&self, service: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        let name = ServiceName::new(&format!("inbox/{service}")).map_err(err("inbox name"))?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(16)
            .max_listeners(2)
            .open_or_create()
            .map_err(|e| IpcError(format!("inbox/{service}: {e:?}")))
    }

    /// A publisher on `topic` that wakes the given consumers' inboxes.
    pub fn publisher<T: ZeroCopySend + Debug + Copy + Stamped + 'static>(
        &self,
        topic: &str,
        wakes: &[&str],
    ) -> Result<Pub<T>, IpcError> {
        let svc = self.pubsub::<T>(topic)?;
        let strategy = if qos(self.mode, topic).safe_overflow {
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
            .map_err(|e| IpcError(format!("publisher {topic}: {e:?}")))?;
        let mut notifiers = Vec::with_capacity(wakes.len());
        for w in wakes {
            notifiers.push(
                self.inbox(w)?.notifier_builder().create().map_err(|e| IpcError(format!("notifier inbox/{w}: {e:?}")))?,
            );
        }
        Ok(Pub { publisher, notifiers })
    }

    /// A subscriber on `topic`; `recorder` asks for the deep logger buffer.
    pub fn subscriber<T: ZeroCopySend + Debug + Copy + 'static>(
        &self,
        topic: &str,
        recorder: bool,
    ) -> Result<Sub<T>, IpcError> {
        let svc = self.pubsub::<T>(topic)?;
        let q = qos(self.mode, topic);
        let depth = if recorder { q.recorder_depth } else { q.consumer_depth };
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(depth)
            .create()
            .map_err(|e| IpcError(format!("subscriber {topic}: {e:?}")))?;
        Ok(Sub { subscriber })
    }

    /// A tool's subscriber on an existing topic, whatever its QoS (`kestrel echo`,
    /// `kestrel topics`), with the number of publishers it has. On a lossless
    /// (lockstep) topic a slow observer slows the chain: drain it promptly.
    pub fn observer<T: ZeroCopySend + Debug + Copy + 'static>(&self, topic: &str) -> Result<(Sub<T>, usize), IpcError> {
        let name = ServiceName::new(topic).map_err(err("service name"))?;
        let svc = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .open()
            .map_err(|e| IpcError(format!("topic {topic}: {e:?}")))?;
        let publishers = svc.dynamic_config().number_of_publishers();
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(256)
            .create()
            .map_err(|e| IpcError(format!("subscriber {topic}: {e:?}")))?;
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
        .map_err(err("list services"))?;
        out.sort();
        Ok(out)
    }

    /// Instances with files in /dev/shm (live or stale).
    pub fn instances() -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir("/dev/shm")
            .map(|rd| {
                rd.flatten()
                    .filter_map(|e| {
                        let n = e.file_name().to_string_lossy().to_string();
                        let rest = n.strip_prefix("kst_")?;
                        Some(rest.split('_').next()?.to_string())
                    })
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v.dedup();
        v
    }

    /// This service's inbox listener.
    pub fn inbox_listener(&self, service: &str) -> Result<Inbox, IpcError> {
        let listener =
            self.inbox(service)?.listener_builder().create().map_err(|e| IpcError(format!("listener inbox/{service}: {e:?}")))?;
        Ok(Inbox { listener })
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
        .map_err(err("list nodes"))?;
        let n = dead.len();
        for d in dead {
            let _ = d.try_remove_stale_resources();
        }
        Ok(n)
    }
}

pub struct Pub<T: ZeroCopySend + Debug + Copy + 'static> {
    publisher: Publisher<Svc, T, ()>,
    notifiers: Vec<Notifier<Svc>>,
}

static LOANS: core::sync::atomic::AtomicU64 = core::sync::atomic::AtomicU64::new(0);

/// Samples this process has loaned from iceoryx2. iceoryx2 0.10 heap-allocates one
/// 48-byte Arc per loan (`ChunkMutSharedState`, sample_mut_uninit.rs:327); counting
/// loans lets a service tell that allocation apart from any of its own.
pub fn loans() -> u64 {
    LOANS.load(core::sync::atomic::Ordering::Relaxed)
}

impl<T: ZeroCopySend + Debug + Copy + Stamped + 'static> Pub<T> {
    /// Stamp pub_mono_ns, send, wake the consumers. Returns the publish time.
    pub fn send(&self, mut v: T) -> Result<u64, IpcError> {
        let now = crate::rt::mono_now_ns();
        v.header_mut().pub_mono_ns = now;
        LOANS.fetch_add(1, core::sync::atomic::Ordering::Relaxed);
        let sample = self.publisher.loan_uninit().map_err(err("loan"))?;
        sample.write_payload(v).send().map_err(err("send"))?;
        for n in &self.notifiers {
            n.notify().map_err(err("notify"))?;
        }
        Ok(now)
    }
}

pub struct Sub<T: ZeroCopySend + Debug + Copy + 'static> {
    subscriber: Subscriber<Svc, T, ()>,
}

impl<T: ZeroCopySend + Debug + Copy + 'static> Sub<T> {
    /// The next buffered sample, copied out of shared memory.
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        Ok(self.subscriber.receive().map_err(err("receive"))?.map(|s| *s))
    }
}

pub struct Inbox {
    listener: Listener<Svc>,
}

impl Inbox {
    /// Block until woken or `timeout`; true when woken.
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        let n = self.listener.timed_wait(|_| {}, timeout).map_err(err("wait"))?;
        Ok(n > 0)
    }

    /// Consume pending wake-ups without blocking.
    pub fn drain(&self) -> Result<(), IpcError> {
        self.listener.try_wait(|_| {}).map_err(err("try_wait"))?;
        Ok(())
    }
}
