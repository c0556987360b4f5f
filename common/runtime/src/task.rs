//! The one executor every service runs on, and the task it drives.
//!
//! A [`Task`] is a service's logic without IO, in the manner of quinn-proto's
//! `handle_*` / `poll_timeout`: it declares its typed inputs ([`Task::subscribe`]) and
//! outputs ([`Task::advertise`]); the executor hands it every input sample as it
//! arrives, and what the task emits through its [`Outbox`] is published; when the
//! task asks for a moment ([`Task::poll_timeout`]: a watchdog's, the plant's next
//! tick, the logger's next drain) the executor wakes it then even if nothing arrived.
//! Waiting, fault injection, timing samples, deadline accounting, status and stop
//! belong to [`run_task`]. The law inside a task is the same step type the simulator
//! calls, and an [`Outbox`] can collect instead of publish ([`Collected`]), so a task
//! can be driven by a test with no bus at all.

use crate::ipc::{Bus, Depth, IpcError, Pub, Sub};
use crate::local::{LocalBus, LocalPub, LocalSub};
use crate::rt::{mono_now_ns, sleep_until_ns};
use crate::service::{Interrupt, ServiceRuntime};
use kestrel_common::checks::{Checked, InputGate, InputLimits};
use kestrel_common::inject::Injector;
use kestrel_common::results::{FaultCounts, TaskResult};
use kestrel_common::samples::{status, Corrupt, HasStatus, Header, ServiceKind, TimingSample};
use kestrel_common::tick::TickClock;
use kestrel_common::topology::{Sample, Topic};
use std::any::Any;

/// What the executor counts as one of the task's cycles, and who times it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cycles {
    /// Each emitted cycle output is a cycle: published with its timing sample, late
    /// after its tick's deadline, flagged `REJECTED_INPUT` after a rejected input.
    PerOutput,
    /// The task says when a cycle ends and times it itself ([`Outbox::cycle`]): the
    /// plant (a tick, timed from its publish to the actuator's arrival), the logger
    /// (a recorded sample).
    ByTask,
}

/// A service's logic as the executor sees it.
pub trait Task {
    /// One arrival on any of the task's inputs (an enum when it has several).
    type Input: Copy + 'static;
    /// Its own end-of-run figures, for the service's result (`()`: none).
    type Result: TaskResult;
    /// See [`Cycles`].
    const CYCLES: Cycles = Cycles::PerOutput;
    /// Whether the task takes what is still buffered on its inputs once stopped (the
    /// logger does: the tail of the run belongs in the log).
    const DRAIN_ON_STOP: bool = false;
    /// Samples taken from one input before the next input's turn. 1: strictly
    /// round-robin, as a control task wants its inputs; a recorder takes a batch (as
    /// recorders do: fewer empty polls of its many topics).
    const BATCH: usize = 1;

    /// Declare the inputs: `inputs.add(topology::IMU_SAMPLE, MyInput::Imu)`.
    fn subscribe(&mut self, inputs: &mut Inputs<'_, Self::Input>) -> Result<(), IpcError>;

    /// Declare the outputs: `outputs.add(topology::ACTUATOR)`.
    fn advertise(outputs: &mut Outputs<'_>) -> Result<(), IpcError>;

    /// The run has started; `clock` says when each tick is due.
    fn on_start(&mut self, _clock: TickClock, _out: &mut Outbox<'_>) {}

    /// One sample arrived and passed its checks (inputs are read round-robin, one
    /// sample at a time). `now_ns` is CLOCK_MONOTONIC.
    fn on_input(&mut self, input: Self::Input, now_ns: u64, out: &mut Outbox<'_>);

    /// Input `port` (in the order [`Task::subscribe`] added them) brought a sample for
    /// tick `seq` that failed its checks (a stage of the chain that must answer every
    /// tick holds its last output).
    fn on_rejected(&mut self, _port: usize, _seq: u64, _now_ns: u64, _out: &mut Outbox<'_>) {}

    /// When the task must be woken even if nothing arrives (CLOCK_MONOTONIC ns).
    fn poll_timeout(&self) -> Option<u64> {
        None
    }

    /// The moment of [`Task::poll_timeout`] has come.
    fn on_timeout(&mut self, _now_ns: u64, _out: &mut Outbox<'_>) {}

    /// How many arrivals the task awaits before it can act: a task that joins two
    /// inputs of a tick and has neither says 2, and the futex inbox lets it sleep
    /// through the first. Never more than will surely come (the timeout still
    /// bounds the wait); 1 is always safe. 0: nothing until the timeout, which the
    /// executor then sleeps to on an absolute clock (the plant's next tick).
    fn inputs_awaited(&self) -> u32 {
        1
    }

    /// The task is through: Ok when its run is complete (the plant's last tick), Err
    /// when it cannot go on. Asked after every call.
    fn take_end(&mut self) -> Option<Result<(), Interrupt>> {
        None
    }

    /// What the task's watchdogs did so far, for the status and the result.
    fn faults(&self) -> FaultCounts {
        FaultCounts::default()
    }

    /// Samples its inputs lost over the run (the logger's sequence accounting), once
    /// [`Task::finish`] has run.
    fn samples_lost(&self) -> u64 {
        0
    }

    /// The run is over (completed, stopped or failed): the task's own figures.
    fn finish(&mut self) -> Self::Result;
}

// ---------------------------------------------------------------------------------
// Inputs

/// What came from an input port.
enum Arrival<I> {
    Accepted(I, Header),
    /// Checked and rejected: never handed to the task. `seq` is the tick it stood
    /// for ([`InputGate::stands_for`]).
    Rejected { seq: u64 },
}

/// A subscribed input whose samples, once checked, become the task's `Input`.
trait InputPort<I> {
    fn try_recv(&mut self, limits: &InputLimits) -> Result<Option<Arrival<I>>, IpcError>;
    fn topic(&self) -> &'static str;
    fn rejected(&self) -> u64;
    /// Read whenever the task is handed a waking input, never waited for.
    fn sampled(&self) -> bool;
}

/// Where an input's samples come from: the bus, or the process's own ([`LocalBus`]).
trait Source<T> {
    fn try_recv(&mut self) -> Result<Option<T>, IpcError>;
}

impl<T: Sample> Source<T> for Sub<T> {
    #[inline]
    fn try_recv(&mut self) -> Result<Option<T>, IpcError> {
        Sub::try_recv(self)
    }
}

impl<T: Copy> Source<T> for LocalSub<T> {
    #[inline]
    fn try_recv(&mut self) -> Result<Option<T>, IpcError> {
        Ok(LocalSub::try_recv(self))
    }
}

struct Port<T: Sample, I, F, S> {
    topic: &'static str,
    sub: S,
    wrap: F,
    _input: core::marker::PhantomData<fn() -> (I, T)>,
    gate: InputGate,
    sampled: bool,
}

impl<T: Sample + Checked, I, F: Fn(T) -> I, S: Source<T>> InputPort<I> for Port<T, I, F, S> {
    fn try_recv(&mut self, limits: &InputLimits) -> Result<Option<Arrival<I>>, IpcError> {
        let Some(s) = self.sub.try_recv()? else { return Ok(None) };
        let h = *s.header();
        Ok(Some(match self.gate.admit(&s, h.seq, limits) {
            Ok(()) => Arrival::Accepted((self.wrap)(s), h),
            Err(r) => Arrival::Rejected { seq: self.gate.stands_for(h.seq, r) },
        }))
    }
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn rejected(&self) -> u64 {
        self.gate.rejected
    }
    fn sampled(&self) -> bool {
        self.sampled
    }
}

/// A recorder's input: every sample as it was sent, unchecked.
struct RecordPort<T: Sample, I, F, S> {
    topic: &'static str,
    sub: S,
    wrap: F,
    _input: core::marker::PhantomData<fn() -> (I, T)>,
}

impl<T: Sample, I, F: Fn(T) -> I, S: Source<T>> InputPort<I> for RecordPort<T, I, F, S> {
    fn try_recv(&mut self, _limits: &InputLimits) -> Result<Option<Arrival<I>>, IpcError> {
        let Some(s) = self.sub.try_recv()? else { return Ok(None) };
        let h = *s.header();
        Ok(Some(Arrival::Accepted((self.wrap)(s), h)))
    }
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn rejected(&self) -> u64 {
        0
    }
    fn sampled(&self) -> bool {
        false
    }
}

/// What a task's ports open on: the bus of a topology instance ([`run_task`]), or
/// one process's ([`Wired`]).
#[derive(Clone, Copy)]
enum Wiring<'a> {
    Bus(&'a Bus),
    Local(&'a LocalBus),
}

/// The inputs a task declares, opened on the bus as it declares them.
pub struct Inputs<'a, I> {
    wiring: Wiring<'a>,
    kind: ServiceKind,
    ports: Vec<Box<dyn InputPort<I>>>,
    /// Inputs read on a wake without waking the task themselves (a recorder's, a
    /// read-only one): a drain cannot trust the inbox to tell it of their samples.
    silent: usize,
}

impl<I: 'static> Inputs<'_, I> {
    /// Subscribe to `topic`; its samples reach the task as `wrap(sample)`, once they
    /// pass their checks (finite, in range, tick moving forward). The topology table
    /// must route the topic to this service (it is what wakes it).
    pub fn add<T: Sample + Checked>(&mut self, topic: Topic<T>, wrap: impl Fn(T) -> I + 'static) -> Result<(), IpcError> {
        if !topic.wakes_service(self.kind) {
            return Err(IpcError::Open {
                what: "input",
                name: topic.name.to_string(),
                cause: format!("the topology table does not route it to {} (it would never wake it)", self.kind.name()),
            });
        }
        self.push(topic, Depth::Consumer, wrap, false)
    }

    /// Read `topic` without being woken by it (the table lists this service among its
    /// readers): every sample is checked and handed to the task before any waking
    /// input is, so the task always holds the newest when it acts (the plant in HILS,
    /// the measured attitude once the actuator is in).
    pub fn sample<T: Sample + Checked>(&mut self, topic: Topic<T>, wrap: impl Fn(T) -> I + 'static) -> Result<(), IpcError> {
        if !topic.read_by_service(self.kind) {
            return Err(IpcError::Open {
                what: "reader",
                name: topic.name.to_string(),
                cause: format!("the topology table does not list {} among its readers", self.kind.name()),
            });
        }
        self.push(topic, Depth::Consumer, wrap, true)
    }

    /// Record `topic`: the recorder's deep buffer, every sample handed over as it is
    /// (no checks: a recorder keeps what was sent), never woken by it. Only a topic
    /// the table marks as logged.
    pub fn record<T: Sample>(&mut self, topic: Topic<T>, wrap: impl Fn(T) -> I + 'static) -> Result<(), IpcError> {
        if !topic.logged {
            return Err(IpcError::Open { what: "recorder input", name: topic.name.to_string(), cause: "the topology table does not log it".into() });
        }
        let name = topic.name;
        self.silent += usize::from(!topic.wakes.contains(&self.kind));
        self.ports.push(match self.wiring {
            Wiring::Bus(bus) => {
                let sub = bus.subscriber(topic, Depth::Recorder)?;
                Box::new(RecordPort { topic: name, sub, wrap, _input: core::marker::PhantomData })
            }
            Wiring::Local(bus) => Box::new(RecordPort { topic: name, sub: bus.subscriber(topic), wrap, _input: core::marker::PhantomData }),
        });
        Ok(())
    }

    fn push<T: Sample + Checked>(&mut self, topic: Topic<T>, depth: Depth, wrap: impl Fn(T) -> I + 'static, sampled: bool) -> Result<(), IpcError> {
        let (name, gate) = (topic.name, InputGate::default());
        self.silent += usize::from(!sampled && !topic.wakes.contains(&self.kind));
        self.ports.push(match self.wiring {
            Wiring::Bus(bus) => {
                let sub = bus.subscriber(topic, depth)?;
                Box::new(Port { topic: name, sub, wrap, _input: core::marker::PhantomData, gate, sampled })
            }
            Wiring::Local(bus) => Box::new(Port { topic: name, sub: bus.subscriber(topic), wrap, _input: core::marker::PhantomData, gate, sampled }),
        });
        Ok(())
    }
}

// ---------------------------------------------------------------------------------
// Outputs

/// A published topic of the task.
trait OutputPort {
    fn topic(&self) -> &'static str;
    /// Publish the sample behind `s` (of this port's type): its publish time, None
    /// when a fault dropped it. `flag` is ORed into its status.
    fn send(&mut self, s: &dyn Any, flag: u32) -> Result<Option<(u64, Header)>, IpcError>;
    /// A cycle output (timed, injectable), not an event.
    fn cycle(&self) -> bool;
    fn connect_late_subscribers(&self);
}

/// Where an output's samples go: the bus, or the process's own ([`LocalBus`]).
trait Dest<T> {
    /// Stamp, send, wake: the publish time.
    fn send(&mut self, s: T) -> Result<u64, IpcError>;
    fn connect_late_subscribers(&self) {}
}

impl<T: Sample> Dest<T> for Pub<T> {
    #[inline]
    fn send(&mut self, s: T) -> Result<u64, IpcError> {
        Pub::send(self, s)
    }
    fn connect_late_subscribers(&self) {
        Pub::connect_late_subscribers(self)
    }
}

impl<T: Sample> Dest<T> for LocalPub<T> {
    #[inline]
    fn send(&mut self, s: T) -> Result<u64, IpcError> {
        LocalPub::send(self, s);
        Ok(0)
    }
}

struct CyclePort<T: Sample + HasStatus + Corrupt, D> {
    topic: &'static str,
    publisher: D,
    inject: Injector<T>,
}

impl<T: Sample + HasStatus + Corrupt, D: Dest<T>> OutputPort for CyclePort<T, D> {
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn send(&mut self, s: &dyn Any, flag: u32) -> Result<Option<(u64, Header)>, IpcError> {
        let mut s = *s.downcast_ref::<T>().expect("the sample's type is its topic's");
        *s.status_mut() |= flag;
        // A `drop` fault sends nothing: the tick goes by unpublished.
        let Some(s) = self.inject.apply(s) else { return Ok(None) };
        Ok(Some((self.publisher.send(s)?, *s.header())))
    }
    fn cycle(&self) -> bool {
        true
    }
    fn connect_late_subscribers(&self) {}
}

struct EventPort<T: Sample, D> {
    topic: &'static str,
    publisher: D,
    /// A diagnostic: a failed send is dropped, never an end of the run.
    best_effort: bool,
    _sample: core::marker::PhantomData<fn(T)>,
}

impl<T: Sample, D: Dest<T>> OutputPort for EventPort<T, D> {
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn send(&mut self, s: &dyn Any, _flag: u32) -> Result<Option<(u64, Header)>, IpcError> {
        let s = *s.downcast_ref::<T>().expect("the sample's type is its topic's");
        match self.publisher.send(s) {
            Ok(t) => Ok(Some((t, *s.header()))),
            Err(_) if self.best_effort => Ok(None),
            Err(e) => Err(e),
        }
    }
    fn cycle(&self) -> bool {
        false
    }
    fn connect_late_subscribers(&self) {
        self.publisher.connect_late_subscribers();
    }
}

/// The outputs a task declares, opened on the bus as it declares them.
pub struct Outputs<'a> {
    wiring: Wiring<'a>,
    cfg: &'a kestrel_common::config::Config,
    ports: Vec<Box<dyn OutputPort>>,
}

impl Outputs<'_> {
    /// A cycle output: what the task computes each tick, with its timing sample and
    /// the scenario's `[[fault]]`s on the topic applied.
    pub fn add<T: Sample + HasStatus + Corrupt>(&mut self, topic: Topic<T>) -> Result<(), IpcError> {
        let (name, inject) = (topic.name, Injector::new(self.cfg, topic.name));
        self.ports.push(match self.wiring {
            Wiring::Bus(bus) => Box::new(CyclePort { topic: name, publisher: bus.publisher(topic)?, inject }),
            Wiring::Local(bus) => Box::new(CyclePort { topic: name, publisher: bus.publisher(topic), inject }),
        });
        Ok(())
    }

    /// An event output: sent as it is, untimed (the arming state, the serial link's
    /// counts). A subscriber that comes late is handed the newest again, about once a
    /// second.
    pub fn add_event<T: Sample>(&mut self, topic: Topic<T>) -> Result<(), IpcError> {
        self.add_untimed(topic, false)
    }

    /// A diagnostic output (the serial link's counts): an event output whose failed
    /// send is dropped, as the timing samples' are: diagnostics never stop a loop.
    pub fn add_diagnostic<T: Sample>(&mut self, topic: Topic<T>) -> Result<(), IpcError> {
        self.add_untimed(topic, true)
    }

    fn add_untimed<T: Sample>(&mut self, topic: Topic<T>, best_effort: bool) -> Result<(), IpcError> {
        let (name, _sample) = (topic.name, core::marker::PhantomData);
        self.ports.push(match self.wiring {
            Wiring::Bus(bus) => Box::new(EventPort { topic: name, publisher: bus.publisher(topic)?, best_effort, _sample }),
            Wiring::Local(bus) => Box::new(EventPort { topic: name, publisher: bus.publisher(topic), best_effort, _sample }),
        });
        Ok(())
    }
}

/// A sample handed to a [`Sink`], at its own type behind the object: the bus port
/// downcasts it, a collection keeps it as an [`kestrel_common::samples::AnySample`].
pub trait Emitted {
    fn as_any(&self) -> &dyn Any;
    fn to_any_sample(&self) -> kestrel_common::samples::AnySample;
}

impl<T: Sample> Emitted for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn to_any_sample(&self) -> kestrel_common::samples::AnySample {
        (*self).into()
    }
}

/// Where a task's emissions go: the bus ([`run_task`]) or a collection ([`Collected`]).
pub trait Sink {
    /// Send `s` on `topic`: its publish time, None if nothing went out.
    fn send(&mut self, topic: &'static str, s: &dyn Emitted) -> Option<u64>;
    /// A [`Cycles::ByTask`] cycle ended, with its timing sample if it has one.
    fn cycle(&mut self, timing: Option<TimingSample>);
    fn now_ns(&self) -> u64;
}

/// What a task emits through: a typed front to a [`Sink`].
pub struct Outbox<'a> {
    sink: &'a mut dyn Sink,
}

impl<'a> Outbox<'a> {
    pub fn new(sink: &'a mut dyn Sink) -> Self {
        Self { sink }
    }

    /// Emit `s` on `topic` (one the task advertised): its publish time, None when
    /// nothing went out (a `drop` fault).
    #[inline]
    pub fn emit<T: Sample>(&mut self, topic: Topic<T>, s: T) -> Option<u64> {
        self.sink.send(topic.name, &s)
    }

    /// A [`Cycles::ByTask`] cycle ended; a timing sample with `DEADLINE_MISS` counts a
    /// miss.
    #[inline]
    pub fn cycle(&mut self, timing: Option<TimingSample>) {
        self.sink.cycle(timing)
    }

    /// CLOCK_MONOTONIC now (what a task times its own work with).
    #[inline]
    pub fn now_ns(&self) -> u64 {
        self.sink.now_ns()
    }
}

/// A [`Sink`] that keeps what a task emits, for driving a task with no bus (tests,
/// `kestrel replay`).
#[derive(Default)]
pub struct Collected {
    samples: Vec<(&'static str, kestrel_common::samples::AnySample)>,
    pub cycles: Vec<Option<TimingSample>>,
    pub now_ns: u64,
}

impl Collected {
    /// Everything emitted on `topic` since the last take, in order.
    pub fn take<T: Sample>(&mut self, topic: Topic<T>) -> Vec<T> {
        let mut out = Vec::new();
        self.samples.retain(|(name, s)| {
            if *name != topic.name {
                return true;
            }
            let mut f = Downcast::<T>(None);
            s.visit(&mut f);
            out.extend(f.0);
            false
        });
        out
    }

    /// Forget everything emitted so far.
    pub fn clear(&mut self) {
        self.samples.clear();
        self.cycles.clear();
    }

    /// The one sample emitted on `topic` since the last take, if exactly one was.
    pub fn one<T: Sample>(&mut self, topic: Topic<T>) -> Option<T> {
        let mut v = self.take(topic);
        assert!(v.len() <= 1, "{}: {} samples emitted, expected at most one", topic.name, v.len());
        v.pop()
    }

    /// `f` with an outbox on this collection.
    pub fn with<R>(&mut self, f: impl FnOnce(&mut Outbox<'_>) -> R) -> R {
        f(&mut Outbox::new(self))
    }
}

struct Downcast<T>(Option<T>);
impl<T: Sample> kestrel_common::samples::SampleFn for Downcast<T> {
    fn call<S: Sample>(&mut self, s: &S) {
        self.0 = (s as &dyn Any).downcast_ref::<T>().copied();
    }
}

impl Sink for Collected {
    fn send(&mut self, topic: &'static str, s: &dyn Emitted) -> Option<u64> {
        self.samples.push((topic, s.to_any_sample()));
        Some(self.now_ns)
    }
    fn cycle(&mut self, timing: Option<TimingSample>) {
        self.cycles.push(timing);
    }
    fn now_ns(&self) -> u64 {
        self.now_ns
    }
}

/// The executor's clock, and what it tells the service about each cycle: the
/// runtime's CLOCK_MONOTONIC, counts, timing samples and deadline accounting
/// ([`run_task`]), or none of them ([`Wired`]: one process runs in lockstep, with no
/// clock to hold a cycle to, and its tasks see time 0).
trait Accounting {
    fn now_ns(&self) -> u64;
    fn count_output(&mut self, h: Header, t_pub: u64, intended_ns: u64, wake_ns: u64, compute_ns: u64);
    fn count_cycle(&mut self, timing: Option<TimingSample>);
    /// No publisher has notified the inbox since the last wait returned (false where
    /// there is no such word to read).
    fn quiet_since_wait(&self) -> bool {
        false
    }
}

impl Accounting for ServiceRuntime {
    #[inline]
    fn quiet_since_wait(&self) -> bool {
        ServiceRuntime::quiet_since_wait(self)
    }
    #[inline]
    fn now_ns(&self) -> u64 {
        mono_now_ns()
    }
    #[inline]
    fn count_output(&mut self, h: Header, t_pub: u64, intended_ns: u64, wake_ns: u64, compute_ns: u64) {
        ServiceRuntime::count_output(self, h, t_pub, intended_ns, wake_ns, compute_ns)
    }
    #[inline]
    fn count_cycle(&mut self, timing: Option<TimingSample>) {
        ServiceRuntime::count_cycle(self, timing)
    }
}

struct Untimed;

impl Accounting for Untimed {
    fn now_ns(&self) -> u64 {
        0
    }
    fn count_output(&mut self, _: Header, _: u64, _: u64, _: u64, _: u64) {}
    fn count_cycle(&mut self, _: Option<TimingSample>) {}
}

/// The sink of the executor: publishes on the task's ports (injecting the scenario's
/// faults, flagging an output after a rejected input), and times and counts.
struct PortSink<'r, A> {
    acc: &'r mut A,
    ports: &'r mut [Box<dyn OutputPort>],
    cycles: Cycles,
    /// The newest publish time among the inputs that led to the next output: when
    /// that output's cycle was meant to start.
    intended: u64,
    wake: u64,
    compute_start: u64,
    /// An input was rejected since the last cycle output.
    rejected: bool,
    error: Option<IpcError>,
}

impl<A: Accounting> Sink for PortSink<'_, A> {
    fn send(&mut self, topic: &'static str, s: &dyn Emitted) -> Option<u64> {
        let Some(port) = self.ports.iter_mut().find(|p| p.topic() == topic) else {
            panic!("{topic}: the task emits on a topic it did not advertise");
        };
        let timed = port.cycle() && self.cycles == Cycles::PerOutput;
        let flag = if timed && std::mem::take(&mut self.rejected) { status::REJECTED_INPUT } else { 0 };
        let c1 = self.acc.now_ns();
        match port.send(s.as_any(), flag) {
            Ok(Some((t_pub, h))) => {
                if timed {
                    self.acc.count_output(h, t_pub, self.intended, self.wake, c1 - self.compute_start);
                    self.intended = 0;
                }
                Some(t_pub)
            }
            Ok(None) => {
                if timed {
                    self.intended = 0;
                }
                None
            }
            Err(e) => {
                self.error.get_or_insert(e);
                None
            }
        }
    }
    fn cycle(&mut self, timing: Option<TimingSample>) {
        self.acc.count_cycle(timing);
    }
    fn now_ns(&self) -> u64 {
        self.acc.now_ns()
    }
}

// ---------------------------------------------------------------------------------
// The executor

/// A task that drains on stop ([`Task::DRAIN_ON_STOP`]) goes on until nothing has
/// come for this long: three periods of the diagnostics threads
/// ([`crate::diag::DIAG_PERIOD`]).
const STOP_QUIET_NS: u64 = 3 * crate::diag::DIAG_PERIOD.as_nanos() as u64;

/// Drain rounds per wake-up at most (see `Executor::drain`).
const MAX_ROUNDS: usize = 64;

/// A task's opened ports, and where the executor is between its calls.
struct Ports<I> {
    ins: Vec<Box<dyn InputPort<I>>>,
    outs: Vec<Box<dyn OutputPort>>,
    limits: InputLimits,
    /// Any input is read without waking the task ([`Inputs::sample`]).
    has_sampled: bool,
    /// An input was rejected since the last cycle output.
    rejected: bool,
    /// The newest publish time among the inputs that led to the next output (reset
    /// when it goes out): when that output's cycle was meant to start.
    intended: u64,
    /// The last drain stopped at its bound with input still buffered: look again
    /// before waiting.
    pending: bool,
    /// Every input that is not sampled wakes the task: a drain may end once it has
    /// read as many samples as notifies came, and none came since the wait.
    every_input_wakes: bool,
    /// Notifies not yet matched by a sample read (an upper bound: a notify without a
    /// sample, or a sample lost to a full buffer, only makes it larger). u32::MAX
    /// before the first wait's count.
    unread: u32,
    /// The inbox's notify count where the last wait left it (futex inboxes only).
    last_seen: Option<u32>,
}

impl<I: 'static> Ports<I> {
    /// The task's outputs, then its inputs, opened on `wiring`.
    fn open<T: Task<Input = I>>(task: &mut T, wiring: Wiring<'_>, kind: ServiceKind, cfg: &kestrel_common::config::Config) -> Result<Self, IpcError> {
        let mut outputs = Outputs { wiring, cfg, ports: Vec::new() };
        T::advertise(&mut outputs)?;
        let mut inputs = Inputs { wiring, kind, ports: Vec::new(), silent: 0 };
        task.subscribe(&mut inputs)?;
        let has_sampled = inputs.ports.iter().any(|p| p.sampled());
        let every_input_wakes = inputs.silent == 0;
        Ok(Self { ins: inputs.ports, outs: outputs.ports, limits: InputLimits::from_config(cfg), has_sampled, rejected: false, intended: 0, pending: false, every_input_wakes, unread: u32::MAX, last_seen: None })
    }
}

impl<I> Ports<I> {
    /// A wait returned with the inbox's notify count at `seen`: the notifies since
    /// the last wait are samples still to read.
    fn note_wait(&mut self, seen: Option<u32>) {
        self.unread = match (seen, self.last_seen) {
            (Some(g), Some(l)) => self.unread.saturating_add(g.wrapping_sub(l)),
            _ => u32::MAX,
        };
        self.last_seen = seen;
    }
}

/// Run `task` until it is through or the launcher says stop: wait on the inbox
/// (bounded by the task's timeout and the runtime's slice, or an absolute sleep to
/// the timeout when the task awaits nothing before it), feed every buffered input
/// that passes its checks, publish what it emits. Ok when the task completed its run
/// or was stopped; the task's figures are then [`Task::finish`]'s.
pub fn run_task<T: Task>(rt: &mut ServiceRuntime, task: &mut T) -> Result<(), Interrupt> {
    let mut ports = Ports::open(task, Wiring::Bus(&rt.bus), rt.kind, &rt.cfg)?;
    let mut ex = Executor { task, p: &mut ports };
    let r = ex.serve(rt);
    // The loop is over: what follows (the ports' teardown, in iceoryx2 an allocation
    // or two each) is not steady state.
    rt.freeze_steady_state();
    if T::DRAIN_ON_STOP {
        // Stopped: take what is still buffered (its sends may fail now; the run is
        // over), and what comes until the bus has been quiet for a while: each
        // service's diagnostics thread publishes its last timing samples as that
        // service stops, at the same moment as this one.
        let mut quiet_since = mono_now_ns();
        while mono_now_ns().saturating_sub(quiet_since) < STOP_QUIET_NS {
            match ex.drain(rt, mono_now_ns()) {
                Ok(n) if n > 0 => quiet_since = mono_now_ns(),
                Ok(_) => std::thread::sleep(std::time::Duration::from_millis(1)),
                Err(_) => break,
            }
        }
    }
    for p in ports.ins.iter() {
        rt.note_rejected(p.topic(), p.rejected());
    }
    r
}

struct Executor<'a, T: Task> {
    task: &'a mut T,
    p: &'a mut Ports<T::Input>,
}

impl<T: Task> Executor<'_, T> {
    /// Call the task with an outbox on its ports; an IPC error of a send ends the run.
    fn call<A: Accounting>(&mut self, acc: &mut A, times: (u64, u64, u64), f: impl FnOnce(&mut T, &mut Outbox<'_>)) -> Result<(), Interrupt> {
        let (intended, wake, compute_start) = times;
        let p = &mut *self.p;
        let mut sink = PortSink { acc, ports: &mut p.outs, cycles: T::CYCLES, intended, wake, compute_start, rejected: p.rejected, error: None };
        f(self.task, &mut Outbox::new(&mut sink));
        let (rejected, intended, error) = (sink.rejected, sink.intended, sink.error);
        p.rejected = rejected;
        p.intended = intended;
        if let Some(e) = error {
            return Err(e.into());
        }
        match self.task.take_end() {
            Some(end) => Err(end.err().unwrap_or(Interrupt::Done)),
            None => Ok(()),
        }
    }

    /// Hand over every buffered input, round-robin [`Task::BATCH`] samples at a time,
    /// the sampled inputs read before each waking one; how many. At most
    /// [`MAX_ROUNDS`] rounds: a lockstep chain that answers as fast as the plant
    /// publishes would otherwise keep one drain going for ever, with no status and
    /// no look at the launcher's stop.
    fn drain<A: Accounting>(&mut self, acc: &mut A, wake: u64) -> Result<u64, Interrupt> {
        let mut n = 0;
        self.p.pending = false;
        for _ in 0..MAX_ROUNDS {
            let mut fresh = false;
            for i in 0..self.p.ins.len() {
                for _ in 0..T::BATCH {
                    let Some(arrival) = self.p.ins[i].try_recv(&self.p.limits)? else { break };
                    // Received now: the task's receive time, before the sampled inputs
                    // are read.
                    let received = acc.now_ns();
                    if self.p.ins[i].sampled() {
                        // Read here only when a waking one is not: handed over as it is.
                        self.hand_over(acc, i, arrival, wake, received)?;
                        continue;
                    }
                    fresh = true;
                    n += 1;
                    self.p.unread = self.p.unread.saturating_sub(1);
                    self.drain_sampled(acc, wake)?;
                    if let Arrival::Accepted(_, h) = &arrival {
                        self.p.intended = self.p.intended.max(h.pub_mono_ns);
                    }
                    self.hand_over(acc, i, arrival, wake, received)?;
                }
            }
            if !fresh {
                // Everything buffered was read: what comes next notifies again.
                self.p.unread = 0;
                return Ok(n);
            }
            // A round with input is followed by one that finds none, unless as many
            // samples were read as notifies came and none came since the wait: every
            // notified sample is then read, and one sent before its notify will wake
            // the next wait at once. In the chain that saves a look at every input a
            // tick; a backlog (a service resumed after a pause) still drains whole.
            if self.p.every_input_wakes && self.p.unread == 0 && acc.quiet_since_wait() {
                return Ok(n);
            }
        }
        self.p.pending = true;
        Ok(n)
    }

    /// One arrival of input `i` to the task, received at `received`.
    #[inline]
    fn hand_over<A: Accounting>(&mut self, acc: &mut A, i: usize, arrival: Arrival<T::Input>, wake: u64, received: u64) -> Result<(), Interrupt> {
        let times = (self.p.intended, wake, received);
        match arrival {
            Arrival::Accepted(input, _) => self.call(acc, times, |t, out| t.on_input(input, received, out)),
            Arrival::Rejected { seq } => {
                self.p.rejected = true;
                self.call(acc, times, |t, out| t.on_rejected(i, seq, received, out))
            }
        }
    }

    /// Every sample of the sampled inputs, in order, to the task.
    fn drain_sampled<A: Accounting>(&mut self, acc: &mut A, wake: u64) -> Result<(), Interrupt> {
        if !self.p.has_sampled {
            return Ok(());
        }
        for i in 0..self.p.ins.len() {
            if !self.p.ins[i].sampled() {
                continue;
            }
            while let Some(arrival) = self.p.ins[i].try_recv(&self.p.limits)? {
                let received = acc.now_ns();
                self.hand_over(acc, i, arrival, wake, received)?;
            }
        }
        Ok(())
    }

    /// The task's moment, if it has come: the sampled inputs first, then `on_timeout`.
    /// Whether it had come.
    fn fire_timeout(&mut self, rt: &mut ServiceRuntime, wake: u64) -> Result<bool, Interrupt> {
        let Some(t) = self.task.poll_timeout() else { return Ok(false) };
        let now = mono_now_ns();
        if now < t {
            return Ok(false);
        }
        self.drain_sampled(rt, wake)?;
        // An output of the timeout was meant for its moment, t; the inputs' publish
        // times gathered so far still stand for the next output of an input.
        let gathered = self.p.intended;
        let r = self.call(rt, (t, wake, now), |task, out| task.on_timeout(now, out));
        self.p.intended = gathered;
        r.map(|()| true)
    }

    fn serve(&mut self, rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
        rt.wait_start()?;
        let clock = rt.tick_clock().unwrap_or(TickClock::Lockstep);
        let now = mono_now_ns();
        let r = self.call(rt, (0, now, now), |t, out| t.on_start(clock, out));
        if let Err(Interrupt::Done) = r {
            return Ok(());
        }
        r?;
        loop {
            match self.cycle(rt) {
                Err(Interrupt::Done) => return Ok(()),
                r => r?,
            }
        }
    }

    /// One wait and everything it brought.
    fn cycle(&mut self, rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
        let timeout = self.task.poll_timeout();
        let mut fired = false;
        match (self.task.inputs_awaited(), timeout) {
            // Input still buffered from a drain that hit its bound: no wait.
            _ if self.p.pending => {}
            // Nothing can come that the task awaits: sleep to its moment on the
            // absolute clock (bounded, to see a stop), and act at once on waking (the
            // plant's tick: its state goes out before anything is read).
            (0, Some(t)) => {
                sleep_until_ns(t.min(mono_now_ns() + crate::service::WAIT_SLICE.as_nanos() as u64));
                fired = self.fire_timeout(rt, mono_now_ns())?;
            }
            (n, t) => {
                rt.wait_until_for(t, n.max(1))?;
                self.p.note_wait(rt.notifies_seen());
            }
        }
        let wake = mono_now_ns();
        let drained = self.drain(rt, wake)?;
        fired |= self.fire_timeout(rt, wake)?;
        // The watchdogs' counts so far, for the status `kestrel topics` shows: gathered
        // only when a status goes out, not every tick.
        if rt.status_due(wake) {
            // A late `kestrel echo ctrl/arm_state` gets the current state now, not
            // at the next change.
            for p in self.p.outs.iter() {
                p.connect_late_subscribers();
            }
            let rejected = self.p.ins.iter().map(|p| p.rejected()).sum();
            rt.set_live(self.task.faults(), rejected);
        }
        rt.tick_status(wake);
        // A wake that brought work (an input, the task's moment) reads the launcher's
        // word only now and then; one that brought nothing, at once.
        rt.poll_stop(wake, drained > 0 || fired)?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------
// One process

/// A task wired to a [`LocalBus`]: the same ports, checks, fault injection and
/// rejected-input flags as [`run_task`] gives it, without the waiting, the clock
/// (its time is 0, and its samples' pub_mono_ns too: lockstep has only ticks), the
/// timing samples and the status. The lockstep executor of one process
/// (`kestrel sim`, `kestrel replay`) wires each task so and calls [`Wired::drain`]
/// on them in the chain's order: every call hands the task what is queued for it.
pub struct Wired<T: Task> {
    task: T,
    ports: Ports<T::Input>,
    end: Option<Result<(), Interrupt>>,
}

impl<T: Task> Wired<T> {
    /// Open `task`'s ports on `bus`, as service `kind` on scenario `cfg` (its input
    /// limits and its `[[fault]]`s).
    pub fn new(bus: &LocalBus, kind: ServiceKind, cfg: &kestrel_common::config::Config, mut task: T) -> Result<Self, IpcError> {
        let ports = Ports::open(&mut task, Wiring::Local(bus), kind, cfg)?;
        Ok(Self { task, ports, end: None })
    }

    /// The run starts, in lockstep.
    pub fn start(&mut self) {
        self.start_on(TickClock::Lockstep);
    }

    /// The run starts on `clock`: lockstep, or a realtime flight's ticks (as
    /// `kestrel replay` reproduces one, firing the task's timeouts where it did).
    pub fn start_on(&mut self, clock: TickClock) {
        let r = Executor { task: &mut self.task, p: &mut self.ports }.call(&mut Untimed, (0, 0, 0), |t, out| t.on_start(clock, out));
        self.note(r);
    }

    /// The task's timeout at `now_ns` on its clock: what the realtime executor does
    /// when [`Task::poll_timeout`]'s moment has come.
    pub fn timeout(&mut self, now_ns: u64) {
        if self.end.is_none() {
            let r = Executor { task: &mut self.task, p: &mut self.ports }.call(&mut Untimed, (0, 0, 0), |t, out| t.on_timeout(now_ns, out));
            self.note(r);
        }
    }

    /// Hand the task everything queued on its inputs; how many (the sampled inputs
    /// not counted). Nothing once the task is through.
    pub fn drain(&mut self) -> u64 {
        let mut n = 0;
        while self.end.is_none() {
            let r = Executor { task: &mut self.task, p: &mut self.ports }.drain(&mut Untimed, 0);
            match r {
                Ok(k) => n += k,
                Err(e) => self.note(Err(e)),
            }
            if !self.ports.pending {
                break;
            }
        }
        n
    }

    fn note(&mut self, r: Result<(), Interrupt>) {
        match r {
            Ok(()) => {}
            Err(Interrupt::Done) => self.end = Some(Ok(())),
            Err(e) => self.end = Some(Err(e)),
        }
    }

    /// The task is through: Ok when its run completed (the plant's last tick).
    pub fn end(&self) -> Option<&Result<(), Interrupt>> {
        self.end.as_ref()
    }

    pub fn task(&self) -> &T {
        &self.task
    }

    /// Inputs that failed their checks, per topic, so far.
    pub fn rejected_inputs(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        self.ports.ins.iter().map(|p| (p.topic(), p.rejected())).filter(|(_, n)| *n > 0)
    }

    /// The run is over: what is still queued first if the task takes its tail
    /// ([`Task::DRAIN_ON_STOP`]), then its figures.
    pub fn finish(mut self) -> T::Result {
        if T::DRAIN_ON_STOP {
            self.end = None;
            self.drain();
        }
        self.task.finish()
    }
}
