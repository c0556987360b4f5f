//! What every service binary shares: its command line, config loading, the bus,
//! scheduling, the status and timing topics, the launcher's start/stop, the waiting
//! and the typed end-of-run result. The binaries only hand their task to it.

use crate::diag::TimingOutbox;
use crate::ipc::{Bus, Depth, Inbox, IpcError, Pub, Sub};
use crate::task::{run_task, Task};
use crate::rt::{self, mono_now_ns, SchedReport, SchedRequest};
use kestrel_common::config::{Config, CpuSel, Mode};
use kestrel_common::results::{FaultCounts, ServiceResult, SteadyState, TaskResult};
use kestrel_common::samples::{timing, Header, RunCommand, RunControl, ServiceKind, ServiceState, ServiceStatus, TimingSample};
use kestrel_common::tick::TickClock;
use kestrel_common::topology;
use core::time::Duration;
use std::path::PathBuf;
use std::process::ExitCode;

/// The command line every service takes (the launcher fills it in).
#[derive(Debug, Clone, clap::Parser)]
pub struct ServiceArgs {
    /// Scenario config (TOML).
    #[arg(long)]
    pub config: PathBuf,
    /// The topology instance (iceoryx2 prefix) to join.
    #[arg(long)]
    pub instance: String,
    /// Override run.mode.
    #[arg(long, value_parser = parse_mode)]
    pub mode: Option<Mode>,
    /// Override run.duration_s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Write this service's end-of-run results (JSON) here.
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// Logger only: record every topic to this MCAP file.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Logger only: which segment of the run's log this is (0: the first; the
    /// launcher restarts a dead logger into segment 1, 2, …).
    #[arg(long, default_value_t = 0)]
    pub segment: u32,
    /// Rig only: open this serial device instead of `rig.port` (the launcher's own
    /// emulated MTi, for `rig.port = "emulated"`).
    #[arg(long)]
    pub rig_port: Option<String>,
}

/// A `--mode` that is neither timing mode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModeError(pub String);

impl core::fmt::Display for ModeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "`{}`: expected lockstep or realtime", self.0)
    }
}

impl std::error::Error for ModeError {}

pub fn parse_mode(s: &str) -> Result<Mode, ModeError> {
    Mode::from_name(s).ok_or_else(|| ModeError(s.to_string()))
}

/// A bounded wait: every loop wakes at least this often to check for stop and to
/// let a watchdog fire.
pub const WAIT_SLICE: Duration = Duration::from_millis(100);

/// While inputs keep waking a loop, it reads the launcher's word this often at most
/// ([`ServiceRuntime::poll_stop`]).
pub const CONTROL_LOOK_NS: u64 = 10_000_000;

/// Tick 0 is this far after the launcher's start command, so that every service is
/// back asleep in its wait when the first state goes out.
pub const START_LEAD_NS: u64 = 20_000_000;

/// The launcher's start, as a service sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunStart {
    /// CLOCK_MONOTONIC ns of tick 0 (realtime mode schedules from it).
    pub t0_mono_ns: u64,
}

/// Why a loop ended early.
#[derive(Debug)]
pub enum Interrupt {
    /// The launcher said stop, or SIGTERM/SIGINT arrived.
    Stop,
    Ipc(IpcError),
    /// Lockstep: the control chain sent nothing for this long (a service hangs).
    ChainSilent { tick: u64, silent_s: u64 },
    /// A service's own failure (e.g. the logger's file).
    Service(Box<dyn std::error::Error + Send + Sync>),
    /// The task completed its run (the plant's last tick): not a failure.
    Done,
}

impl core::fmt::Display for Interrupt {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Interrupt::Stop => f.write_str("stopped"),
            Interrupt::Ipc(e) => write!(f, "{e}"),
            Interrupt::ChainSilent { tick, silent_s } => {
                write!(f, "no ctrl/actuator[{tick}] for {silent_s} s: the control chain is not answering")
            }
            Interrupt::Service(e) => write!(f, "{e}"),
            Interrupt::Done => f.write_str("done"),
        }
    }
}

impl From<IpcError> for Interrupt {
    fn from(e: IpcError) -> Self {
        Interrupt::Ipc(e)
    }
}

/// Where the loop's timing samples go.
enum TimingPort {
    /// To the diagnostics thread ([`crate::diag`]), which publishes them.
    Ring(TimingOutbox),
    /// The logger's, which publishes none: the topic is only held open.
    Unused(#[allow(dead_code)] Pub<TimingSample>),
}

/// One service process: what the executor ([`crate::task::run_task`]) needs around
/// a task. It knows no service by name.
pub struct ServiceRuntime {
    pub kind: ServiceKind,
    pub cfg: Config,
    pub args: ServiceArgs,
    pub bus: Bus,
    inbox: Inbox,
    sched: SchedReport,
    status: Pub<ServiceStatus>,
    timing: TimingPort,
    control: Sub<RunControl>,
    /// When the launcher's word was last read (see [`Self::poll_stop`]).
    last_control_ns: u64,
    cycles: u64,
    deadline_misses: u64,
    /// Ticks this service's output skipped (a late cycle publishes for the tick due
    /// now, not the ones it missed): what a reader sees as lost, but never sent.
    skipped_ticks: u64,
    last_output_seq: Option<u64>,
    samples_lost: u64,
    /// Allocations of the steady-state loop (the binary installs the counter).
    steady_allocs: crate::alloc_count::SteadyStateAllocs,
    /// The memory as the loop ended, its ports still open (what it flew with).
    memory_in_flight: Option<kestrel_common::results::MemoryFootprint>,
    state: ServiceState,
    stop_seen: bool,
    last_status_ns: u64,
    start: Option<RunStart>,
    rejected_inputs: std::collections::BTreeMap<String, u64>,
    /// What the task's watchdogs did (live while it runs, final at its end).
    faults: FaultCounts,
    /// Inputs rejected so far by the ports of a running loop (the status reports it
    /// live; the per-topic counts come at the end).
    live_rejected: u64,
}

impl ServiceRuntime {
    /// Parse args, load the config, join the bus, apply scheduling. Ready is reported
    /// by [`Self::wait_start`], once the service has opened all its ports.
    /// On failure prints why and returns the exit code (2: bad input, 1: failure).
    pub fn start(kind: ServiceKind) -> Result<Self, ExitCode> {
        use clap::Parser;
        rt::install_termination_handler();
        rt::die_with_parent();
        let args = ServiceArgs::parse();
        let name = kind.name();
        // The launcher's `--mode` is the mode that runs; it checked what the mode rules out.
        let mut cfg = Config::load_in_mode(&args.config, args.mode).map_err(|e| {
            eprintln!("{name}: error: {e}");
            ExitCode::from(2)
        })?;
        if let Some(d) = args.duration {
            cfg.run.duration_s = d;
        }
        if let Some(p) = &args.rig_port {
            cfg.rig.port = Some(p.clone());
        }
        let fail = |e: IpcError| {
            eprintln!("{name}: error: {e}");
            ExitCode::from(1)
        };
        let bus = Bus::open(&args.instance, name, cfg.run.mode).map_err(fail)?;
        let status = bus.publisher(topology::status(kind)).map_err(fail)?;
        // Before the scheduling is applied: the diagnostics thread must not inherit
        // the loop's CPU and priority.
        let timing = match kind {
            // The logger publishes no timing samples (its cycle is a recorded sample).
            ServiceKind::Logger => TimingPort::Unused(bus.publisher(topology::timing(kind)).map_err(fail)?),
            _ => TimingPort::Ring(TimingOutbox::open(&args.instance, kind, cfg.run.mode, off_the_chain(&cfg)).map_err(fail)?),
        };
        let control = bus.subscriber(topology::LAUNCHER_CONTROL, Depth::Consumer).map_err(fail)?;
        let mut inbox = bus.inbox_listener(kind).map_err(fail)?;

        let sched = apply_sched(kind, &cfg);
        inbox.set_yield(lockstep_yield(kind, &cfg, sched.policy));
        for p in &sched.problems {
            eprintln!("{name}: scheduling: {p}");
        }
        let mut me = Self {
            kind,
            cfg,
            args,
            bus,
            inbox,
            sched,
            status,
            timing,
            control,
            last_control_ns: 0,
            cycles: 0,
            deadline_misses: 0,
            skipped_ticks: 0,
            last_output_seq: None,
            samples_lost: 0,
            steady_allocs: Default::default(),
            memory_in_flight: None,
            state: ServiceState::Starting,
            stop_seen: false,
            last_status_ns: 0,
            start: None,
            rejected_inputs: Default::default(),
            faults: FaultCounts::default(),
            live_rejected: 0,
        };
        if !me.sched.problems.is_empty() && me.cfg.sched.require_rt {
            eprintln!("{name}: error: sched.require_rt = true and the OS refused a setting");
            me.set_state(ServiceState::Failed);
            return Err(ExitCode::from(1));
        }
        me.set_state(ServiceState::Starting);
        Ok(me)
    }

    /// A service's whole `main`: start, make its task (a task that cannot be made, a
    /// device that will not open, fails the start before Ready), run it on the
    /// executor, finish with the exit code.
    pub fn main<T: Task>(kind: ServiceKind, make: impl FnOnce(&ServiceRuntime) -> Result<T, Interrupt>) -> ExitCode {
        let rt = match Self::start(kind) {
            Ok(r) => r,
            Err(code) => return code,
        };
        let task = make(&rt);
        rt.run(task)
    }

    /// Run `task` (or report why it could not be made) to the end of the run: its
    /// result written, the final status, the exit code.
    pub fn run<T: Task>(mut self, task: Result<T, Interrupt>) -> ExitCode {
        let mut task = match task {
            Ok(t) => t,
            Err(e) => return self.finish(Err(e), ()),
        };
        let outcome = run_task(&mut self, &mut task);
        self.steady_allocs.freeze(self.cycles);
        let figures = task.finish();
        self.live_rejected = 0;
        self.faults = task.faults();
        self.samples_lost = task.samples_lost();
        // The task goes before anything is written: what it holds (the attitude
        // service's motor output) is made safe at once, not after the disk.
        drop(task);
        self.finish(outcome, figures)
    }

    pub fn name(&self) -> &'static str {
        self.kind.name()
    }

    pub fn mode(&self) -> Mode {
        self.cfg.run.mode
    }

    pub fn set_state(&mut self, s: ServiceState) {
        self.state = s;
        self.publish_status();
    }

    pub fn publish_status(&mut self) {
        let r = &self.sched;
        let st = ServiceStatus {
            header: Header { seq: self.cycles, stamp_ns: 0, pub_mono_ns: 0 },
            service_id: self.kind as u32,
            state: self.state as u32,
            policy: r.policy as u32,
            priority: r.priority as u32,
            cpu: r.cpu.map_or(u32::MAX, |c| c as u32),
            memory_locked: r.locked as u32,
            sched_problems: r.problems.len() as u32,
            tid: rt::gettid() as u32,
            cycles: self.cycles,
            deadline_misses: self.deadline_misses,
            samples_lost: self.samples_lost,
            held_ticks: self.faults.held_ticks,
            failsafe_entries: self.faults.failsafe_entries,
            failsafe_ticks: self.faults.failsafe_ticks,
            rejected_inputs: self.live_rejected + self.rejected_inputs.values().sum::<u64>(),
        };
        if let Ok(t) = self.status.send(st) {
            self.last_status_ns = t;
        }
    }

    /// Whether `tick_status` will publish a status at `now_ns` (about once a second):
    /// what goes into it need only be gathered then.
    #[inline]
    pub fn status_due(&self, now_ns: u64) -> bool {
        now_ns.saturating_sub(self.last_status_ns) > 1_000_000_000
    }

    /// Per-cycle bookkeeping: the status about once a second, the allocation count.
    #[inline]
    pub fn tick_status(&mut self, now_ns: u64) {
        self.steady_allocs.on_cycle(self.cycles);
        if self.status_due(now_ns) {
            self.publish_status();
        }
    }

    pub fn publish_timing(&mut self, t: TimingSample) {
        let mut t = t;
        t.service_id = self.kind as u32;
        // Diagnostics must never stop a loop: a full ring drops the sample, counted.
        if let TimingPort::Ring(r) = &mut self.timing {
            r.push(t);
        }
    }

    /// One cycle output went out at `t_pub` (header `h`): counted, and its timing
    /// sample published. In realtime an output of tick k published after t_k+1 is a
    /// deadline miss for this service, counted the same way the plant counts a late
    /// actuator.
    pub(crate) fn count_output(&mut self, h: Header, t_pub: u64, intended_ns: u64, wake_ns: u64, compute_ns: u64) {
        self.cycles += 1;
        if let Some(last) = self.last_output_seq {
            self.skipped_ticks += h.seq.saturating_sub(last + 1);
        }
        self.last_output_seq = Some(h.seq);
        let mut status = 0;
        if self.deadline_ns(h.seq).is_some_and(|d| t_pub > d) {
            self.deadline_misses += 1;
            status = timing::DEADLINE_MISS;
        }
        self.publish_timing(TimingSample {
            header: h,
            status,
            intended_ns,
            wake_ns,
            compute_ns,
            publish_ns: t_pub,
            ..Default::default()
        });
    }

    /// A cycle a task ended itself ([`crate::task::Cycles::ByTask`]), with its timing
    /// sample if it has one; one marked `DEADLINE_MISS` counts a miss.
    pub(crate) fn count_cycle(&mut self, t: Option<TimingSample>) {
        self.cycles += 1;
        if let Some(t) = t {
            if t.status & timing::DEADLINE_MISS != 0 {
                self.deadline_misses += 1;
            }
            self.publish_timing(t);
        }
    }

    /// The steady-state allocation count ends here.
    pub(crate) fn freeze_steady_state(&mut self) {
        self.steady_allocs.freeze(self.cycles);
        self.memory_in_flight = Some(kestrel_common::results::MemoryFootprint::of_self());
    }

    /// The task's counts so far, for the status.
    pub(crate) fn set_live(&mut self, faults: FaultCounts, rejected: u64) {
        self.faults = faults;
        self.live_rejected = rejected;
    }


    /// Realtime: the deadline of tick k's outputs, t_k+1 on CLOCK_MONOTONIC. None in
    /// lockstep (nothing is late) and before the start.
    pub fn deadline_ns(&self, k: u64) -> Option<u64> {
        self.tick_clock()?.deadline_ns(k)
    }

    /// When ticks happen in this run (None before the start).
    pub fn tick_clock(&self) -> Option<TickClock> {
        let s = self.start?;
        Some(match self.mode() {
            Mode::Realtime => TickClock::Realtime { t0_mono_ns: s.t0_mono_ns, dt_ns: self.cfg.dt_ns() },
            Mode::Lockstep => TickClock::Lockstep,
        })
    }

    /// Block on the inbox until woken, until `until_ns` (CLOCK_MONOTONIC), or for
    /// [`WAIT_SLICE`] at most; true when woken. A signal that cuts the wait short is
    /// not an error.
    pub fn wait_until(&self, until_ns: Option<u64>) -> Result<bool, Interrupt> {
        self.wait_until_for(until_ns, 1)
    }

    /// [`Self::wait_until`] for `n` arrivals (see [`crate::task::Task::inputs_awaited`]).
    pub fn wait_until_for(&self, until_ns: Option<u64>, n: u32) -> Result<bool, Interrupt> {
        let slice = match until_ns {
            Some(t) => Duration::from_nanos(t.saturating_sub(mono_now_ns())).min(WAIT_SLICE),
            None => WAIT_SLICE,
        };
        Ok(self.inbox.wait_for(n, slice)?)
    }

    /// No publisher has notified the inbox since the last wait returned.
    #[inline]
    pub(crate) fn quiet_since_wait(&self) -> bool {
        self.inbox.quiet_since_wait()
    }

    /// The inbox's notify count where the last wait left it (None: iceoryx2's events).
    #[inline]
    pub(crate) fn notifies_seen(&self) -> Option<u32> {
        self.inbox.notifies_seen()
    }

    /// The loop's look for a stop after a wake: a termination signal every time; the
    /// launcher's word when the wake brought no work (no input, not the task's
    /// moment: the launcher's publish wakes every service), and otherwise at most
    /// every [`CONTROL_LOOK_NS`]. A look is a
    /// read of a topic the loop does not otherwise touch, cold in every cache after
    /// the chain's other services ran: at 500 Hz, on the critical path of every tick.
    pub fn poll_stop(&mut self, now_ns: u64, woke_for_work: bool) -> Result<(), Interrupt> {
        let looked_lately = now_ns.saturating_sub(self.last_control_ns) < CONTROL_LOOK_NS;
        if woke_for_work && looked_lately && !rt::termination_requested() && !self.stop_seen {
            return Ok(());
        }
        self.last_control_ns = now_ns;
        self.check_stop().map(drop)
    }

    /// Non-blocking look at the launcher's word; Err(Stop) once stop was said or a
    /// termination signal arrived.
    pub fn check_stop(&mut self) -> Result<Option<RunControl>, Interrupt> {
        if rt::termination_requested() || self.stop_seen {
            self.steady_allocs.freeze(self.cycles);
            return Err(Interrupt::Stop);
        }
        let mut last = None;
        while let Some(c) = self.control.try_recv()? {
            if c.command == RunCommand::Stop as u32 {
                self.stop_seen = true;
                self.steady_allocs.freeze(self.cycles);
                return Err(Interrupt::Stop);
            }
            last = Some(c);
        }
        Ok(last)
    }

    /// Report Ready — call it after every port of the service exists, so that no
    /// sample of tick 0 can go out before its subscriber — and wait for the start.
    pub fn wait_start(&mut self) -> Result<RunStart, Interrupt> {
        self.set_state(ServiceState::Ready);
        loop {
            if let Some(c) = self.check_stop()? {
                if c.command == RunCommand::Start as u32 {
                    // Every service takes the launcher's t0 as given, so that all agree on
                    // when tick k is due (a service that read the start late sees its first
                    // ticks late, and counts them so). Without one: a lead from now.
                    let t0_mono_ns = if c.t0_mono_ns != 0 { c.t0_mono_ns } else { mono_now_ns() + START_LEAD_NS };
                    let s = RunStart { t0_mono_ns };
                    self.start = Some(s);
                    self.set_state(ServiceState::Running);
                    return Ok(s);
                }
            }
            self.wait_until(None)?;
        }
    }

    /// Input samples of `topic` rejected over the run (told once, at the end).
    pub(crate) fn note_rejected(&mut self, topic: &str, n: u64) {
        if n > 0 {
            *self.rejected_inputs.entry(topic.to_string()).or_insert(0) += n;
        }
    }

    /// This service's typed result, with the steady-state allocation count and the
    /// task's own figures.
    fn result(&mut self, figures: impl TaskResult) -> ServiceResult {
        self.steady_allocs.freeze(self.cycles);
        let mut r = ServiceResult {
            service: self.name().to_string(),
            cycles: self.cycles,
            deadline_misses: self.deadline_misses,
            skipped_ticks: self.skipped_ticks,
            rejected_inputs: std::mem::take(&mut self.rejected_inputs),
            faults: self.faults,
            steady_state: self.steady_allocs.report(self.cycles).map(|r| SteadyState {
                cycles: r.cycles,
                allocations: r.allocations,
                iceoryx2_loans: r.iceoryx2_loans,
                own_allocations: r.own(),
            }),
            plant: None,
            logger: None,
            serial: None,
            timing_dropped: match &self.timing {
                TimingPort::Ring(r) => r.dropped(),
                TimingPort::Unused(_) => 0,
            },
            context_switches: context_switches(),
            cpu_time_s: cpu_time_s(),
            memory: self.memory_in_flight.unwrap_or_else(kestrel_common::results::MemoryFootprint::of_self),
        };
        figures.fill(&mut r);
        r
    }

    /// Write the result where the launcher asked for it: write then rename, so a
    /// reader never sees half a file.
    fn write_result(&mut self, figures: impl TaskResult) {
        let r = self.result(figures);
        let Some(p) = &self.args.result else { return };
        let tmp = p.with_extension("tmp");
        let written = serde_json::to_string_pretty(&r)
            .map_err(|e| e.to_string())
            .and_then(|text| std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, p)).map_err(|e| e.to_string()));
        if let Err(e) = written {
            eprintln!("{}: cannot write {}: {e}", self.name(), p.display());
        }
    }

    /// End the run: the last timing samples out, the result, the final status, the
    /// exit code.
    fn finish(mut self, outcome: Result<(), Interrupt>, figures: impl TaskResult) -> ExitCode {
        if let TimingPort::Ring(r) = &mut self.timing {
            r.close();
        }
        self.write_result(figures);
        match outcome {
            Ok(()) | Err(Interrupt::Stop) | Err(Interrupt::Done) => {
                self.set_state(ServiceState::Done);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("{}: error: {e}", self.name());
                self.set_state(ServiceState::Failed);
                ExitCode::from(1)
            }
        }
    }
}

/// The CPUs no chain service is pinned to (the OS's, on "auto"), where a helper
/// thread beside a loop wakes without evicting the chain's caches; empty when the
/// chain takes them all (the kernel then chooses).
pub fn off_the_chain(cfg: &Config) -> Vec<usize> {
    let chain: Vec<usize> = ServiceKind::REALTIME.iter().filter_map(|k| cpu_of(*k, cfg)).collect();
    rt::allowed_cpus().into_iter().filter(|c| !chain.contains(c)).collect()
}

/// The CPU "auto" gives a real-time service: the real-time services share the CPUs
/// the rule of [`rt::auto_cpu`] gives them.
pub fn auto_cpu_of(kind: ServiceKind) -> usize {
    // A non-real-time service given a priority anyway (the logger) shares the first
    // real-time service's CPU.
    let index = ServiceKind::REALTIME.iter().position(|k| *k == kind).unwrap_or(0);
    rt::auto_cpu(index, ServiceKind::REALTIME.len())
}

/// The CPU a service's config asks for, with "auto" resolved; None: a
/// normal-priority service on "auto" is left to the kernel's balancing.
pub fn cpu_of(kind: ServiceKind, cfg: &Config) -> Option<usize> {
    let me = cfg.sched.of(kind);
    match &me.cpu {
        CpuSel::Index(i) => Some(*i),
        CpuSel::Name(_) if me.priority.is_some() => Some(auto_cpu_of(kind)),
        CpuSel::Name(_) => None,
    }
}

/// Whether this service's waits yield the CPU once before they sleep: only in
/// lockstep, only a service the chain's data wakes (not the logger, which drains on
/// its own period), only at a normal policy (`policy`, as applied: a SCHED_FIFO
/// thread's yield passes its CPU to no lower one), and not when it is pinned to a CPU
/// no other chain service is on (its yield would find no one to pass the CPU to).
pub fn lockstep_yield(kind: ServiceKind, cfg: &Config, policy: i32) -> bool {
    // Only the time-sharing policies: a FIFO or RR thread's yield passes its CPU to no
    // lower one, a DEADLINE thread's gives up its runtime until the next period.
    let normal = [libc::SCHED_OTHER, libc::SCHED_BATCH, libc::SCHED_IDLE].contains(&policy);
    let shares_cpu = match cpu_of(kind, cfg) {
        Some(c) => ServiceKind::ALL.iter().any(|k| *k != kind && topology::in_chain(*k) && cpu_of(*k, cfg).is_none_or(|o| o == c)),
        None => true,
    };
    cfg.ipc.lockstep_yield && cfg.run.mode == Mode::Lockstep && topology::in_chain(kind) && normal && shares_cpu
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_lockstep_chain_service_at_normal_policy_yields() {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        let mut cfg = Config::load(&p).unwrap();
        cfg.run.mode = Mode::Lockstep;
        // All four on one CPU, as "auto" has them on two (the answer must not depend
        // on the machine the test runs on).
        for s in [&mut cfg.sched.plant, &mut cfg.sched.rig, &mut cfg.sched.position, &mut cfg.sched.attitude] {
            s.cpu = CpuSel::Index(1);
        }
        for k in [ServiceKind::Plant, ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude] {
            assert!(lockstep_yield(k, &cfg, libc::SCHED_OTHER), "{k:?}");
        }
        assert!(!lockstep_yield(ServiceKind::Logger, &cfg, libc::SCHED_OTHER), "the logger drains on its period");
        assert!(!lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_FIFO), "never at SCHED_FIFO");
        assert!(!lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_RR), "nor RR");
        assert!(lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_BATCH), "BATCH is time-sharing");
        cfg.ipc.lockstep_yield = false;
        assert!(!lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_OTHER), "off: sleep at once");
        cfg.ipc.lockstep_yield = true;
        // A plant alone on its CPU: no one to pass it to.
        cfg.sched.plant.cpu = CpuSel::Index(7);
        assert!(!lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_OTHER), "alone on its CPU");
        assert!(lockstep_yield(ServiceKind::Rig, &cfg, libc::SCHED_OTHER), "the other three still share theirs");
        cfg.sched.rig.cpu = CpuSel::Index(7);
        assert!(lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_OTHER), "sharing CPU 7 with the rig");
        // A normal-priority rig on "auto" is left to the kernel's balancing.
        cfg.sched.rig.priority = None;
        cfg.sched.rig.cpu = CpuSel::default();
        assert!(lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_OTHER), "an unpinned rig may come to CPU 7");
        cfg.run.mode = Mode::Realtime;
        assert!(!lockstep_yield(ServiceKind::Plant, &cfg, libc::SCHED_OTHER), "never in realtime");
    }
}

/// The config's scheduling for this service, applied to the calling thread.
fn apply_sched(kind: ServiceKind, cfg: &Config) -> SchedReport {
    let s = &cfg.sched;
    let me = s.of(kind);
    let fifo = match cfg.run.mode {
        Mode::Realtime => me.priority,
        Mode::Lockstep if s.fifo_in_lockstep => me.priority,
        Mode::Lockstep => None,
    };
    rt::apply(&SchedRequest {
        cpu: cpu_of(kind, cfg),
        fifo_priority: fifo,
        mlockall: s.mlockall,
        prefault_stack_bytes: s.prefault_stack_kib * 1024,
    })
}

/// The bad-input checks every service binary's tests run (exit 2, the file named,
/// before any shared memory is touched).
pub mod testing {
    use std::process::Command;

    pub fn assert_rejects_bad_input(binary: &str) {
        let out = Command::new(binary)
            .args(["--config", "/nonexistent/k.toml", "--instance", "badinput"])
            .output()
            .expect("the service binary runs");
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("/nonexistent/k.toml"), "{err}");
        let out = Command::new(binary).arg("--bogus").output().expect("runs");
        assert_eq!(out.status.code(), Some(2), "unknown argument");
    }

    /// A service whose launcher died before the service asked to die with it (the
    /// kernel then sends it nothing) ends at once, instead of waiting for a start no
    /// one will send: its `KESTREL_PARENT_PID` is not its parent's.
    pub fn assert_ends_when_orphaned_at_birth(binary: &str, config: &std::path::Path) {
        let gone = std::process::id() + 1; // not the child's parent, which is us
        let mut child = Command::new(binary)
            .arg("--config")
            .arg(config)
            .args(["--instance", &format!("orphan{}", std::process::id())])
            .env(crate::rt::PARENT_PID_ENV, gone.to_string())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("the service binary runs");
        let t0 = std::time::Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().expect("wait") {
                break Some(s);
            }
            if t0.elapsed() > std::time::Duration::from_secs(10) {
                break None;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        };
        let Some(status) = status else {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{binary}: an orphan still waits for its start after 10 s");
        };
        assert_eq!(status.code(), Some(0));
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().expect("piped"), &mut err).expect("stderr");
        assert!(err.contains("is gone: not starting"), "{err}");
    }
}

/// This process's CPU time so far, user + system (getrusage RUSAGE_SELF), s.
fn cpu_time_s() -> f64 {
    // SAFETY: getrusage fills the struct we pass; zeroed is a valid rusage.
    let mut u: libc::rusage = unsafe { core::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(u.ru_utime) + s(u.ru_stime)
}

/// The loop thread's context switches so far (getrusage RUSAGE_THREAD; this is
/// called on it): what each cycle costs the scheduler, without the diagnostics
/// thread's own wake-ups.
fn context_switches() -> kestrel_common::results::ContextSwitches {
    // SAFETY: getrusage fills the struct we pass; zeroed is a valid rusage.
    let mut u: libc::rusage = unsafe { core::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut u) } != 0 {
        return Default::default();
    }
    kestrel_common::results::ContextSwitches { voluntary: u.ru_nvcsw as u64, involuntary: u.ru_nivcsw as u64 }
}
