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
use kestrel_common::samples::{Header, ServiceKind};
use kestrel_common::topology::{Sample, Topic};

/// A service's logic as the runtime sees it.
pub trait Task {
    /// One arrival on any of the task's inputs (an enum when it has several).
    type Input: Copy + 'static;
    /// What the task publishes.
    type Output: Sample;
    /// The topic of its output.
    const OUTPUT: Topic<Self::Output>;

    /// Declare the inputs: `inputs.add(topology::IMU_SAMPLE, MyInput::Imu)`.
    fn subscribe(inputs: &mut Inputs<'_, Self::Input>) -> Result<(), IpcError>;

    /// One sample arrived (inputs are read round-robin, one sample at a time); the
    /// output it completes, if any. `now_ns` is CLOCK_MONOTONIC.
    fn on_input(&mut self, input: Self::Input, now_ns: u64) -> Option<Self::Output>;

    /// When the task must be woken even if nothing arrives (CLOCK_MONOTONIC ns).
    fn poll_timeout(&self) -> Option<u64> {
        None
    }

    /// The moment of [`Task::poll_timeout`] has come; the output it decides, if any.
    fn on_timeout(&mut self, _now_ns: u64) -> Option<Self::Output> {
        None
    }
}

/// A subscribed input whose samples become the task's `Input`.
trait InputPort<I> {
    fn try_recv(&self) -> Result<Option<(I, Header)>, IpcError>;
}

struct Port<T: Sample, I> {
    sub: Sub<T>,
    wrap: fn(T) -> I,
}

impl<T: Sample, I> InputPort<I> for Port<T, I> {
    fn try_recv(&self) -> Result<Option<(I, Header)>, IpcError> {
        Ok(self.sub.try_recv()?.map(|s| (((self.wrap)(s)), *s.header())))
    }
}

/// The inputs a task declares, opened on the bus as it declares them.
pub struct Inputs<'a, I> {
    bus: &'a Bus,
    kind: ServiceKind,
    ports: Vec<Box<dyn InputPort<I>>>,
}

impl<I: 'static> Inputs<'_, I> {
    /// Subscribe to `topic`; its samples reach the task as `wrap(sample)`. The
    /// topology table must route the topic to this service (it is what wakes it).
    pub fn add<T: Sample>(&mut self, topic: Topic<T>, wrap: fn(T) -> I) -> Result<(), IpcError> {
        if !topic.wakes_service(self.kind) {
            return Err(IpcError::Open {
                what: "input",
                name: topic.name.to_string(),
                cause: format!("the topology table does not route it to {} (it would never wake it)", self.kind.name()),
            });
        }
        let sub = self.bus.subscriber(topic, Depth::Consumer)?;
        self.ports.push(Box::new(Port { sub, wrap }));
        Ok(())
    }
}

/// Run `task` until the launcher says stop: wait on the inbox (bounded by the task's
/// timeout and the runtime's slice), feed every buffered input, publish each output
/// with its timing sample.
pub fn run_task<T: Task>(rt: &mut ServiceRuntime, mut task: T) -> Result<(), Interrupt> {
    let out = rt.bus.publisher(T::OUTPUT)?;
    let ports = {
        let mut inputs = Inputs { bus: &rt.bus, kind: rt.kind, ports: Vec::new() };
        T::subscribe(&mut inputs)?;
        inputs.ports
    };
    rt.wait_start()?;
    // The newest publish time among the inputs that led to the next output: when
    // that output's cycle was meant to start.
    let mut intended = 0u64;
    loop {
        rt.wait_until(task.poll_timeout())?;
        let wake = mono_now_ns();
        loop {
            let mut fresh = false;
            for p in &ports {
                let Some((input, h)) = p.try_recv()? else { continue };
                fresh = true;
                intended = intended.max(h.pub_mono_ns);
                let c0 = mono_now_ns();
                if let Some(o) = task.on_input(input, c0) {
                    rt.publish_output(&out, o, intended, wake, c0)?;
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
                if let Some(o) = task.on_timeout(now) {
                    rt.publish_output(&out, o, t, wake, now)?;
                }
            }
        }
        rt.tick_status(wake);
        rt.check_stop()?;
    }
}
