//! The plant as a runtime task: the time master, driven by its own clock. Per tick k
//! it publishes rig/state[k] and nav/position[k], waits for ctrl/actuator[k] (until
//! the deadline, in realtime), publishes plant/truth[k] and integrates [t_k, t_k+1]
//! with the command [`CommandHold`] gives: held through a few missed ticks, then idle
//! (the signal-loss cut, flagged FAILSAFE on plant/truth). In HILS
//! (`plant.mode = "hils"`) the attitude it integrates with is the newest measured one
//! (imu/sample, read, never waited for). The decisions are in [`crate::tick`], the
//! physics in [`PlantEmulator`]; the executor does the waiting.

use crate::tick::{CommandHold, TickClock};
use crate::PlantEmulator;
use kestrel_common::config::Config;
use kestrel_common::results::{FaultCounts, PlantResult};
use kestrel_common::samples::{status, timing, ActuatorCommand, Header, ImuSample, PlantTruth, TimingSample};
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::service::Interrupt;
use kestrel_runtime::task::{Cycles, Inputs, Outbox, Outputs, Task};

/// Lockstep: how long the chain may stay silent before the plant gives up on it.
const LOCKSTEP_SILENCE_NS: u64 = 5_000_000_000;

#[derive(Debug, Clone, Copy)]
pub enum PlantInput {
    Actuator(ActuatorCommand),
    /// HILS: the measured attitude.
    Imu(ImuSample),
}

/// What became of actuator[k].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Command {
    InTime { received_ns: u64 },
    /// It came, and failed its checks.
    Rejected,
    /// The deadline passed without it (realtime).
    Late,
}

/// Where the plant is in tick k.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// State[k] is due at the clock's wake time (realtime).
    Publish,
    /// State[k] went out; actuator[k] is awaited.
    Await { intended_ns: u64, wake_ns: u64, t_pub_ns: u64 },
    /// The run's last tick is integrated (or the chain went silent).
    Done,
}

pub struct PlantTask {
    plant: PlantEmulator,
    hold: CommandHold,
    clock: TickClock,
    steps: u64,
    dt_ns: u64,
    k: u64,
    phase: Phase,
    /// The newest measured attitude (HILS).
    imu: Option<ImuSample>,
    e2e: hdrhistogram::Histogram<u64>,
    wall0_ns: u64,
    wall_s: f64,
    ticks_cut: u64,
    held_ticks: u64,
    first_fault_tick: Option<u64>,
    /// What was done with actuator[k], for plant/truth[k+1] (the first state taken
    /// after the decision; truth[k] was taken before it): HELD for a held command,
    /// REJECTED_INPUT for an unusable one.
    last_command_flags: u32,
    /// State[k]'s truth, published once actuator[k] is decided: no input of the
    /// chain, so it is kept out of the chain's time (on a CPU the chain shares, a
    /// publish before the plant's wait is one more the rig waits for).
    truth: Option<PlantTruth>,
    end: Option<Result<(), Interrupt>>,
}

impl PlantTask {
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            plant: PlantEmulator::from_config(cfg),
            hold: CommandHold::new(cfg.failsafe.actuator_hold_ticks, CommandHold::idle_command(cfg.vehicle.f_min_n))
                .before_the_first(cfg.motors.arming() == kestrel_common::config::ArmingMode::Command),
            clock: TickClock::Lockstep,
            steps: cfg.steps(),
            dt_ns: cfg.dt_ns(),
            k: 0,
            phase: Phase::Publish,
            imu: None,
            e2e: kestrel_runtime::latency_histogram(),
            wall0_ns: 0,
            wall_s: 0.0,
            ticks_cut: 0,
            held_ticks: 0,
            first_fault_tick: None,
            last_command_flags: 0,
            truth: None,
            end: None,
        }
    }

    /// Publish state[k]'s inputs of the chain: rig/state, nav/position (the truth
    /// follows with the decision on actuator[k], [`Self::complete`]). A `drop` fault
    /// sends nothing on its topic; then the other's publish time, or now, stands for
    /// the tick's.
    fn publish(&mut self, intended_ns: u64, out: &mut Outbox<'_>) {
        let wake_ns = out.now_ns();
        let mut s = self.plant.publish();
        if self.hold.cut() {
            s.truth.status |= status::FAILSAFE;
        }
        s.truth.status |= std::mem::take(&mut self.last_command_flags);
        let t_rig = out.emit(topology::RIG_STATE, s.rig);
        let t_nav = out.emit(topology::NAV_POSITION, s.nav);
        self.truth = Some(s.truth);
        self.hold.begin(self.k);
        let t_pub_ns = t_rig.or(t_nav).unwrap_or_else(|| out.now_ns());
        self.phase = Phase::Await { intended_ns, wake_ns, t_pub_ns };
    }

    /// Actuator[k] came in time, came unusable, or did not come by the deadline:
    /// integrate [t_k, t_k+1] with what the hold gives, time the tick, go on to k+1.
    fn complete(&mut self, command: Command, out: &mut Outbox<'_>) {
        let Phase::Await { intended_ns, wake_ns, t_pub_ns } = self.phase else { return };
        // Sent last, after the next state (lockstep): no sample of the chain waits for it.
        let truth = self.truth.take();
        let k = self.k;
        let (mut st, mut e2e_ns) = (0, 0);
        match command {
            // In time. A command the attitude loop made from held inputs or in its
            // failsafe is not a miss here: the attitude loop counts those ticks under
            // their own names (held, failsafe), and a lockstep run has no misses.
            Command::InTime { received_ns } => {
                e2e_ns = received_ns.saturating_sub(t_pub_ns).max(1);
                let _ = self.e2e.record(e2e_ns);
            }
            // Held (then cut), counted as held; a miss only when it was late.
            Command::Rejected | Command::Late => {
                self.hold.miss();
                self.held_ticks += u64::from(!self.hold.cut());
                self.last_command_flags = if self.hold.cut() { 0 } else { status::HELD }
                    | if command == Command::Rejected { status::REJECTED_INPUT } else { 0 };
                if command == Command::Late {
                    st = timing::DEADLINE_MISS;
                }
                self.first_fault_tick.get_or_insert(k);
            }
        }
        self.ticks_cut += u64::from(self.hold.cut());
        // HILS: the newest admitted reading (imu/sample[k] went out before actuator[k],
        // and the executor reads it before it hands over the actuator).
        if let Some(s) = self.imu.take() {
            self.plant.set_attitude(s.eta_rad, s.eta_rate_rad_s);
        }
        let c0 = out.now_ns();
        self.plant.apply(self.hold.command());
        let c1 = out.now_ns();
        out.cycle(Some(TimingSample {
            header: Header::at_tick(k, self.dt_ns),
            status: st,
            intended_ns,
            wake_ns,
            compute_ns: c1 - c0,
            publish_ns: t_pub_ns,
            e2e_ns,
            ..Default::default()
        }));
        self.k += 1;
        self.phase = Phase::Publish;
        if self.k >= self.steps {
            self.phase = Phase::Done;
            self.end = Some(Ok(()));
        } else if self.clock == TickClock::Lockstep {
            // Lockstep: the next state goes out at once.
            let now = out.now_ns();
            self.publish(now, out);
        }
        if let Some(truth) = truth {
            out.emit(topology::PLANT_TRUTH, truth);
        }
    }
}

impl Task for PlantTask {
    type Input = PlantInput;
    type Result = PlantResult;
    const CYCLES: Cycles = Cycles::ByTask;

    fn subscribe(&mut self, inputs: &mut Inputs<'_, PlantInput>) -> Result<(), IpcError> {
        inputs.add(topology::ACTUATOR, PlantInput::Actuator)?;
        if self.plant.hils() {
            inputs.sample(topology::IMU_SAMPLE, PlantInput::Imu)?;
        }
        Ok(())
    }

    fn advertise(outputs: &mut Outputs<'_>) -> Result<(), IpcError> {
        outputs.add(topology::RIG_STATE)?;
        outputs.add(topology::NAV_POSITION)?;
        outputs.add(topology::PLANT_TRUTH)
    }

    fn on_start(&mut self, clock: TickClock, out: &mut Outbox<'_>) {
        self.clock = clock;
        self.wall0_ns = out.now_ns();
        if self.steps == 0 {
            self.phase = Phase::Done;
            self.end = Some(Ok(()));
        } else if clock == TickClock::Lockstep {
            let now = out.now_ns();
            self.publish(now, out);
        }
    }

    fn on_input(&mut self, input: PlantInput, now_ns: u64, out: &mut Outbox<'_>) {
        match input {
            PlantInput::Imu(s) => self.imu = Some(s),
            PlantInput::Actuator(a) => {
                if matches!(self.phase, Phase::Await { .. }) && self.hold.offer(&a) {
                    self.complete(Command::InTime { received_ns: now_ns }, out);
                }
            }
        }
    }

    /// Tick k's command came and is unusable (non-finite, out of [f_min, f_max], not
    /// moving forward): never applied, and the tick held now, not at the deadline (in
    /// lockstep there is none), so a fault run stays reproducible. Held, not late: no
    /// deadline miss.
    fn on_rejected(&mut self, port: usize, seq: u64, _now_ns: u64, out: &mut Outbox<'_>) {
        if port == 0 && seq == self.k && matches!(self.phase, Phase::Await { .. }) {
            self.complete(Command::Rejected, out);
        }
    }

    fn poll_timeout(&self) -> Option<u64> {
        match self.phase {
            Phase::Publish => self.clock.wake_ns(self.k),
            Phase::Await { wake_ns, .. } => match self.clock.deadline_ns(self.k) {
                Some(d) => Some(d),
                None => Some(wake_ns + LOCKSTEP_SILENCE_NS),
            },
            Phase::Done => None,
        }
    }

    fn on_timeout(&mut self, _now_ns: u64, out: &mut Outbox<'_>) {
        match self.phase {
            Phase::Publish => {
                let intended = self.clock.wake_ns(self.k).unwrap_or_else(|| out.now_ns());
                self.publish(intended, out);
            }
            Phase::Await { .. } if self.clock == TickClock::Lockstep => {
                // The state the chain never answered still belongs in the log.
                if let Some(truth) = self.truth.take() {
                    out.emit(topology::PLANT_TRUTH, truth);
                }
                self.phase = Phase::Done;
                self.end = Some(Err(Interrupt::ChainSilent { tick: self.k, silent_s: LOCKSTEP_SILENCE_NS / 1_000_000_000 }));
            }
            // The deadline passed without actuator[k]: the hold's command.
            Phase::Await { .. } => self.complete(Command::Late, out),
            Phase::Done => {}
        }
    }

    /// Before its tick's wake time the plant awaits nothing: the executor sleeps to it
    /// on the absolute clock.
    fn inputs_awaited(&self) -> u32 {
        match self.phase {
            Phase::Publish => 0,
            _ => 1,
        }
    }

    fn take_end(&mut self) -> Option<Result<(), Interrupt>> {
        let end = self.end.take();
        if end.is_some() {
            self.wall_s = kestrel_runtime::rt::mono_now_ns().saturating_sub(self.wall0_ns) as f64 * 1e-9;
        }
        end
    }

    fn faults(&self) -> FaultCounts {
        FaultCounts {
            held_ticks: self.held_ticks,
            failsafe_entries: self.hold.cuts(),
            failsafe_ticks: self.ticks_cut,
            first_fault_tick: self.first_fault_tick,
        }
    }

    fn finish(&mut self) -> PlantResult {
        if self.wall_s == 0.0 {
            self.wall_s = kestrel_runtime::rt::mono_now_ns().saturating_sub(self.wall0_ns) as f64 * 1e-9;
        }
        PlantResult {
            state_hash: self.plant.state_hash(),
            steps: self.plant.tick(),
            e2e_latency_us: kestrel_runtime::latency_us(&self.e2e),
            wall_s: self.wall_s,
            completed: self.k >= self.steps && self.phase == Phase::Done,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_runtime::task::Collected;

    fn cfg() -> Config {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        let mut c = Config::load(&p).unwrap();
        c.run.duration_s = 3.0 * c.run.dt_s;
        c
    }

    /// The actuator the attitude loop would answer tick k with: hover thrust.
    fn actuator(k: u64, c: &Config) -> ActuatorCommand {
        let f = c.vehicle.mass_kg * 9.81 / 4.0;
        ActuatorCommand { header: Header::at_tick(k, c.dt_ns()), thrust_n: 4.0 * f, motor_force_n: [f; 4], ..Default::default() }
    }

    #[test]
    fn lockstep_publishes_each_tick_once_its_actuator_came_and_ends_after_the_last() {
        let c = cfg();
        let mut t = PlantTask::from_config(&c);
        let mut out = Collected::default();
        out.with(|o| t.on_start(TickClock::Lockstep, o));
        // State[0]'s inputs of the chain at the start, nothing integrated yet; its
        // truth waits for the decision on actuator[0].
        assert_eq!(out.one(topology::RIG_STATE).map(|s| s.header.seq), Some(0));
        assert_eq!(out.one(topology::NAV_POSITION).map(|s| s.header.seq), Some(0));
        assert!(out.take(topology::PLANT_TRUTH).is_empty(), "the truth is not in the chain's time");
        assert!(out.cycles.is_empty());
        assert_eq!(t.inputs_awaited(), 1, "actuator[0] awaited");
        // A stale actuator (no tick) is not applied.
        out.with(|o| t.on_input(PlantInput::Actuator(actuator(7, &c)), 0, o));
        assert!(out.take(topology::RIG_STATE).is_empty());
        for k in 0..3 {
            out.with(|o| t.on_input(PlantInput::Actuator(actuator(k, &c)), 0, o));
            let timing = out.cycles.pop().flatten().expect("a timed tick");
            assert_eq!((timing.header.seq, timing.status), (k, 0), "tick {k} in time");
            assert_eq!(out.one(topology::PLANT_TRUTH).map(|s| s.header.seq), Some(k), "truth[{k}] with its decision");
            // The next state goes out at once, until the last tick.
            let next = out.one(topology::RIG_STATE).map(|s| s.header.seq);
            assert_eq!(next, (k < 2).then_some(k + 1));
        }
        assert!(matches!(t.take_end(), Some(Ok(()))));
        let r = t.finish();
        assert!(r.completed);
        assert_eq!(r.steps, 3);
    }

    #[test]
    fn realtime_holds_the_command_at_a_missed_deadline_and_counts_it() {
        let c = cfg();
        let (t0, dt) = (1_000_000_000, c.dt_ns());
        let mut t = PlantTask::from_config(&c);
        let mut out = Collected::default();
        out.with(|o| t.on_start(TickClock::Realtime { t0_mono_ns: t0, dt_ns: dt }, o));
        // Nothing before tick 0's wake time: the executor sleeps to it.
        assert!(out.take(topology::RIG_STATE).is_empty());
        assert_eq!((t.poll_timeout(), t.inputs_awaited()), (Some(t0), 0));
        out.with(|o| t.on_timeout(t0, o));
        assert_eq!(out.one(topology::RIG_STATE).map(|s| s.header.seq), Some(0));
        // Then actuator[0] is awaited until its deadline, t_1.
        assert_eq!((t.poll_timeout(), t.inputs_awaited()), (Some(t0 + dt), 1));
        out.with(|o| t.on_timeout(t0 + dt, o));
        let timing = out.cycles.pop().flatten().unwrap();
        assert_eq!(timing.status, timing::DEADLINE_MISS);
        assert_eq!(t.faults().held_ticks, 1);
        assert_eq!(t.faults().first_fault_tick, Some(0));
        // Tick 1 is due now.
        assert_eq!((t.poll_timeout(), t.inputs_awaited()), (Some(t0 + dt), 0));
    }

    #[test]
    fn a_rejected_actuator_of_the_tick_is_held_at_once_not_a_miss_and_lockstep_silence_ends_the_run() {
        let c = cfg();
        let mut t = PlantTask::from_config(&c);
        let mut out = Collected::default();
        out.with(|o| t.on_start(TickClock::Lockstep, o));
        out.take(topology::RIG_STATE);
        out.with(|o| t.on_rejected(0, 0, 0, o));
        assert_eq!(out.cycles.pop().flatten().map(|s| s.status), Some(0), "held, and not late");
        assert_eq!((t.faults().held_ticks, t.faults().first_fault_tick), (1, Some(0)));
        assert_eq!(out.one(topology::RIG_STATE).map(|s| s.header.seq), Some(1), "tick 1 went out");
        // Silence: the lockstep plant gives up on the chain at its timeout.
        let at = t.poll_timeout().expect("a silence timeout");
        out.with(|o| t.on_timeout(at, o));
        assert!(matches!(t.take_end(), Some(Err(Interrupt::ChainSilent { tick: 1, .. }))));
        assert!(!t.finish().completed);
    }
}
