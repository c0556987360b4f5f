//! The event-driven service loop, and the task it drives.
//!
//! A [`Task`] is a service's logic without IO, in the manner of quinn-proto's
//! `handle_*` / `poll_timeout`: the runtime hands it every input sample as it
//! arrives and publishes what it returns; when the task asks for a moment
//! ([`Task::poll_timeout`], e.g. a watchdog's), the runtime wakes it then even if
//! nothing arrived. Waiting, timing samples, deadline accounting, status and stop
//! belong to [`run_task`]. The control law inside a task is the same step type the
//! simulator calls, so a task can be driven by a test with no bus at all.

use crate::ipc::{Bus, Depth, IpcError, Sub};
use crate::rt::mono_now_ns;
use crate::service::{Interrupt, ServiceRuntime};
use kestrel_common::checks::{Checked, InputGate, InputLimits};
use kestrel_common::inject::Injector;
use kestrel_common::results::{FaultCounts, SerialLinkResult};
use kestrel_common::samples::{status, ArmState, Corrupt, HasStatus, Header, ServiceKind};
use kestrel_common::tick::TickClock;
use kestrel_common::topology::{self, Sample, Topic};

/// A service's logic as the runtime sees it.
pub trait Task {
    /// One arrival on any of the task's inputs (an enum when it has several).
    type Input: Copy + 'static;
    /// What the task publishes.
    type Output: Sample + HasStatus + Corrupt;
    /// The topic of its output.
    const OUTPUT: Topic<Self::Output>;

    /// Declare the inputs: `inputs.add(topology::IMU_SAMPLE, MyInput::Imu)`.
    fn subscribe(inputs: &mut Inputs<'_, Self::Input>) -> Result<(), IpcError>;

    /// One sample arrived (inputs are read round-robin, one sample at a time); the
    /// output it completes, if any. `now_ns` is CLOCK_MONOTONIC.
    fn on_input(&mut self, input: Self::Input, now_ns: u64) -> Option<Self::Output>;

    /// The run has started; `clock` says when each tick is due.
    fn on_start(&mut self, _clock: TickClock) {}

    /// When the task must be woken even if nothing arrives (CLOCK_MONOTONIC ns).
    fn poll_timeout(&self) -> Option<u64> {
        None
    }

    /// How many arrivals the task awaits before it can act: a task that joins two
    /// inputs of a tick and has neither says 2, and the futex inbox lets it sleep
    /// through the first. Never more than will surely come (the timeout still
    /// bounds the wait); 1 is always safe.
    fn inputs_awaited(&self) -> u32 {
        1
    }

    /// Input `port` (in the order [`Task::subscribe`] added them) brought a sample for
    /// tick `seq` that failed its checks; the output that tick still needs, if any
    /// (a stage of the chain that must answer every tick holds its last output).
    fn on_rejected(&mut self, _port: usize, _seq: u64, _now_ns: u64) -> Option<Self::Output> {
        None
    }

    /// The moment of [`Task::poll_timeout`] has come; the output it decides, if any.
    fn on_timeout(&mut self, _now_ns: u64) -> Option<Self::Output> {
        None
    }

    /// What the task's watchdogs did, for the run's result.
    fn faults(&self) -> FaultCounts {
        FaultCounts::default()
    }

    /// A serial sensor link's figures, for the run's result (the rig's `xsens` backend).
    fn serial_link(&self) -> Option<SerialLinkResult> {
        None
    }

    /// The task owns the motors' arming and publishes its state on ctrl/arm_state
    /// (the attitude loop).
    const ARM_STATE: bool = false;

    /// The arming state to publish, when it has news: taken after every input and
    /// timeout.
    fn take_arm_state(&mut self) -> Option<ArmState> {
        None
    }
}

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
}

struct Port<T: Sample, I> {
    topic: &'static str,
    sub: Sub<T>,
    wrap: fn(T) -> I,
    gate: InputGate,
}

impl<T: Sample + Checked, I> InputPort<I> for Port<T, I> {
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
}

/// The inputs a task declares, opened on the bus as it declares them.
pub struct Inputs<'a, I> {
    bus: &'a Bus,
    kind: ServiceKind,
    ports: Vec<Box<dyn InputPort<I>>>,
}

impl<I: 'static> Inputs<'_, I> {
    /// Subscribe to `topic`; its samples reach the task as `wrap(sample)`, once they
    /// pass their checks (finite, in range, tick moving forward). The topology table
    /// must route the topic to this service (it is what wakes it).
    pub fn add<T: Sample + Checked>(&mut self, topic: Topic<T>, wrap: fn(T) -> I) -> Result<(), IpcError> {
        if !topic.wakes_service(self.kind) {
            return Err(IpcError::Open {
                what: "input",
                name: topic.name.to_string(),
                cause: format!("the topology table does not route it to {} (it would never wake it)", self.kind.name()),
            });
        }
        let sub = self.bus.subscriber(topic, Depth::Consumer)?;
        self.ports.push(Box::new(Port { topic: topic.name, sub, wrap, gate: InputGate::default() }));
        Ok(())
    }
}

/// Run `task` until the launcher says stop: wait on the inbox (bounded by the task's
/// timeout and the runtime's slice), feed every buffered input that passes its
/// checks, publish each output with its timing sample. An output that follows a
/// rejected input carries `REJECTED_INPUT`.
pub fn run_task<T: Task>(rt: &mut ServiceRuntime, mut task: T) -> Result<(), Interrupt> {
    let out = rt.bus.publisher(T::OUTPUT)?;
    let arm_state = if T::ARM_STATE { Some(rt.bus.publisher(topology::ARM_STATE)?) } else { None };
    let mut ports = {
        let mut inputs = Inputs { bus: &rt.bus, kind: rt.kind, ports: Vec::new() };
        T::subscribe(&mut inputs)?;
        inputs.ports
    };
    let r = serve(rt, &mut task, &out, arm_state.as_ref(), &mut ports);
    for p in &ports {
        rt.note_rejected(p.topic(), p.rejected());
    }
    rt.live_rejected = 0;
    rt.faults = task.faults();
    if let Some(s) = task.serial_link() {
        rt.set_serial_result(s);
    }
    r
}

fn serve<T: Task>(
    rt: &mut ServiceRuntime,
    task: &mut T,
    out: &crate::ipc::Pub<T::Output>,
    arm_state: Option<&crate::ipc::Pub<ArmState>>,
    ports: &mut [Box<dyn InputPort<T::Input>>],
) -> Result<(), Interrupt> {
    let announce = |task: &mut T| -> Result<(), Interrupt> {
        if let Some(p) = arm_state {
            while let Some(s) = task.take_arm_state() {
                p.send(s)?;
            }
        }
        Ok(())
    };
    let limits = InputLimits::from_config(&rt.cfg);
    let mut inject = Injector::<T::Output>::new(&rt.cfg, T::OUTPUT.name);
    rt.wait_start()?;
    task.on_start(rt.tick_clock().unwrap_or(TickClock::Lockstep));
    announce(task)?;
    // The newest publish time among the inputs that led to the next output: when
    // that output's cycle was meant to start.
    let mut intended = 0u64;
    let mut rejected = false;
    loop {
        rt.wait_until_for(task.poll_timeout(), task.inputs_awaited())?;
        let wake = mono_now_ns();
        loop {
            let mut fresh = false;
            for (i, p) in ports.iter_mut().enumerate() {
                let Some(arrival) = p.try_recv(&limits)? else { continue };
                fresh = true;
                let c0 = mono_now_ns();
                let o = match arrival {
                    Arrival::Accepted(input, h) => {
                        intended = intended.max(h.pub_mono_ns);
                        task.on_input(input, c0)
                    }
                    Arrival::Rejected { seq } => {
                        rejected = true;
                        task.on_rejected(i, seq, c0)
                    }
                };
                if let Some(mut o) = o {
                    if std::mem::take(&mut rejected) {
                        *o.status_mut() |= status::REJECTED_INPUT;
                    }
                    // A `drop` fault sends nothing: the tick goes by unpublished.
                    if let Some(o) = inject.apply(o) {
                        rt.publish_output(out, o, intended, wake, c0)?;
                    }
                    intended = 0;
                }
            }
            if !fresh {
                break;
            }
        }
        if let Some(t) = task.poll_timeout() {
            let now = mono_now_ns();
            if now >= t {
                if let Some(mut o) = task.on_timeout(now) {
                    if std::mem::take(&mut rejected) {
                        *o.status_mut() |= status::REJECTED_INPUT;
                    }
                    if let Some(o) = inject.apply(o) {
                        rt.publish_output(out, o, t, wake, now)?;
                    }
                }
            }
        }
        announce(task)?;
        // The watchdogs' counts so far, for the status `kestrel topics` shows: gathered
        // only when a status goes out, not every tick.
        if rt.status_due(wake) {
            // A late `kestrel echo ctrl/arm_state` gets the current state now, not
            // at the next change.
            if let Some(p) = arm_state {
                p.connect_late_subscribers();
            }
            rt.faults = task.faults();
            rt.live_rejected = ports.iter().map(|p| p.rejected()).sum();
        }
        rt.tick_status(wake);
        rt.check_stop()?;
    }
}
