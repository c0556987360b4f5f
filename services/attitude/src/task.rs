//! The attitude loop as a runtime task: imu/sample[k] + ctrl/attitude_setpoint[k] →
//! command filter, RISE (or PD), mixer → ctrl/actuator[k]. The two inputs are paired
//! by tick: an actuator is computed only from the IMU reading and the setpoint of the
//! same k, once per k.
//!
//! The watchdogs (realtime only: in lockstep nothing is ever late). If tick k's pair
//! is not complete `failsafe.input_wait_frac` into the tick, the task acts on what it
//! has, counting staleness in ticks on the samples' own tick numbers:
//! * IMU k there, setpoint older: the last setpoint is held (HELD) for up to
//!   `setpoint_timeout_ticks`; beyond, the failsafe attitude is flown (FAILSAFE):
//!   level, yaw held, thrust m (g − descent_accel) for a slow descent.
//! * no IMU k: the last command is held (HELD) for up to `imu_hold_ticks`; beyond, the
//!   motors are commanded to their minimum (FAILSAFE).
//!
//! Once in failsafe, `recover_ticks` fresh pairs in a row bring the normal law back.
//! These paths are beyond the paper; a healthy run never takes them, so its
//! trajectory is the paper's law bit for bit.
//!
//! Every command then passes the motor stage ([`crate::motors`]): the arming
//! (ctrl/arm_request in, ctrl/arm_state out) and the motor output. Armed at the start
//! (the emulator's default), it changes nothing.

use crate::motors::{ArmTransition, MotorStage};
use crate::AttitudeLoop;
use kestrel_common::config::Config;
use kestrel_common::join::TickPair;
use kestrel_common::results::FaultCounts;
use kestrel_common::samples::{status, ActuatorCommand, ArmRequest, ArmState, AttitudeSetpoint, Header, ImuSample};
use kestrel_common::tick::TickClock;
use kestrel_common::topology;
use kestrel_runtime::ipc::IpcError;
use kestrel_runtime::task::{Inputs, Outbox, Outputs, Task};

#[derive(Debug, Clone, Copy)]
pub enum AttitudeInput {
    Imu(ImuSample),
    Setpoint(AttitudeSetpoint),
    Arm(ArmRequest),
}

impl AttitudeInput {
    /// The input's port: the order of `subscribe`.
    fn port(&self) -> usize {
        match self {
            AttitudeInput::Imu(_) => 0,
            AttitudeInput::Setpoint(_) => 1,
            AttitudeInput::Arm(_) => 2,
        }
    }
}

/// The watchdogs' settings, from `[failsafe]` and `[vehicle]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watchdogs {
    pub setpoint_timeout_ticks: u64,
    pub imu_hold_ticks: u64,
    pub recover_ticks: u64,
    /// How old (in ticks, by its stamp) an IMU sample may be and still be fresh: 0 for
    /// the emulated rig (its samples are of the tick); `rig.stale_ticks` for a serial
    /// MTi, whose stamps are its receive times (a 400 Hz device at 500 Hz ticks).
    pub imu_fresh_ticks: u64,
    /// How far into a tick to wait for its pair, ns.
    pub wait_ns: u64,
    pub failsafe_thrust_n: f64,
    pub f_min_n: f64,
    pub dt_ns: u64,
    /// The run's ticks: no watchdog acts for a tick past the last one (the plant has
    /// ended, and the launcher's stop is on its way: nothing is late).
    pub steps: u64,
}

impl Watchdogs {
    pub fn from_config(cfg: &Config) -> Self {
        let f = &cfg.failsafe;
        Self {
            setpoint_timeout_ticks: f.setpoint_timeout_ticks.into(),
            imu_hold_ticks: f.imu_hold_ticks.into(),
            recover_ticks: f.recover_ticks.into(),
            imu_fresh_ticks: if cfg.xsens() { cfg.rig.stale_ticks.into() } else { 0 },
            wait_ns: (f.input_wait_frac * cfg.dt_ns() as f64) as u64,
            failsafe_thrust_n: cfg.vehicle.mass_kg * (cfg.vehicle.gravity_m_s2 - f.descent_accel_m_s2),
            f_min_n: cfg.vehicle.f_min_n,
            dt_ns: cfg.dt_ns(),
            steps: cfg.steps(),
        }
    }
}

/// What the watchdogs saw over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WatchdogCounts {
    /// Ticks flown on a held setpoint or a held command.
    pub held_ticks: u64,
    /// Entries into the failsafe attitude (setpoint lost) and into motors-safe (IMU lost).
    pub setpoint_trips: u64,
    pub imu_trips: u64,
    /// Ticks flown in failsafe, either kind.
    pub failsafe_ticks: u64,
    /// The first tick that was not flown on fresh inputs.
    pub first_fault_tick: Option<u64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Normal,
    /// The setpoint was lost: level, yaw held at `yaw_rad`; `fresh` pairs in a row so far.
    FailsafeAttitude { yaw_rad: f64, fresh: u64 },
    /// The IMU was lost: motors at their minimum.
    MotorsSafe,
}

pub struct AttitudeTask {
    pub law: AttitudeLoop,
    /// The law as at the start: arming starts it afresh from here.
    law_at_start: AttitudeLoop,
    pub motors: MotorStage,
    pair: TickPair<ImuSample, AttitudeSetpoint>,
    dogs: Watchdogs,
    clock: TickClock,
    /// The tick the task owes an actuator for next.
    next_k: u64,
    last_cmd: Option<ActuatorCommand>,
    mode: Mode,
    /// The newest tick whose IMU sample / setpoint failed its checks.
    bad_imu: Option<u64>,
    bad_setpoint: Option<u64>,
    /// Arrivals so far on each input, accepted or rejected: IMU, setpoint, arming
    /// (stamped on every command as what it was decided on).
    received: [u64; 3],
    pub counts: WatchdogCounts,
}

impl AttitudeTask {
    pub fn new(law: AttitudeLoop, dogs: Watchdogs, motors: MotorStage) -> Self {
        Self {
            law_at_start: law.clone(),
            law,
            motors,
            pair: TickPair::new(),
            dogs,
            clock: TickClock::Lockstep,
            next_k: 0,
            last_cmd: None,
            mode: Mode::Normal,
            bad_imu: None,
            bad_setpoint: None,
            received: [0; 3],
            counts: WatchdogCounts::default(),
        }
    }

    /// The task on `cfg` with its motor output (the service opens it).
    pub fn from_config(cfg: &Config, motors: MotorStage) -> Self {
        Self::new(AttitudeLoop::from_config(cfg), Watchdogs::from_config(cfg), motors)
    }

    /// An arming request: checked on the newest IMU sample, fresh when it is at most
    /// the fresh tolerance plus one tick old and the loop has attitude data.
    fn on_arm(&mut self, r: &ArmRequest) {
        let imu = self.pair.latest().0.copied();
        let fresh = imu.is_some_and(|i| self.next_k.saturating_sub(self.data_tick(&i.header)) <= self.dogs.imu_fresh_ticks + 1)
            && self.mode != Mode::MotorsSafe;
        if self.motors.on_request(r, imu.map(|i| i.eta_rad), fresh) == ArmTransition::Armed {
            // Nothing integrated on the ground carries into the flight.
            self.law = self.law_at_start.clone();
        }
    }

    fn fault(&mut self, k: u64) {
        self.counts.first_fault_tick.get_or_insert(k);
    }

    /// The failsafe setpoint of tick k: level, yaw held, a slow-descent thrust.
    fn failsafe_setpoint(&self, k: u64, yaw_rad: f64) -> AttitudeSetpoint {
        AttitudeSetpoint {
            header: Header::at_tick(k, self.dogs.dt_ns),
            status: status::FAILSAFE,
            thrust_n: self.dogs.failsafe_thrust_n,
            eta_d_rad: [0.0, 0.0, yaw_rad],
            ..Default::default()
        }
    }

    fn emit(&mut self, mut cmd: ActuatorCommand) -> ActuatorCommand {
        self.motors.gate(&mut cmd);
        [cmd.imu_in, cmd.setpoint_in, cmd.arm_in] = self.received;
        let (imu, sp) = self.pair.latest();
        cmd.imu_seq = imu.map_or(u64::MAX, |s| s.header.seq);
        cmd.setpoint_seq = sp.map_or(u64::MAX, |s| s.header.seq);
        self.next_k = cmd.header.seq + 1;
        if cmd.status & status::FAILSAFE != 0 {
            self.counts.failsafe_ticks += 1;
        }
        self.last_cmd = Some(cmd);
        cmd
    }

    /// The tick a sample's data is from (its stamp; a held sample keeps its old one).
    fn data_tick(&self, h: &Header) -> u64 {
        h.stamp_ns / self.dogs.dt_ns.max(1)
    }

    /// Tick k's actuator from the newest of each input, whatever their age: the
    /// paper's law on a fresh pair, else the watchdogs' rules (module doc). Ages are
    /// in ticks, from the samples' own stamps.
    fn decide(&mut self, k: u64) -> ActuatorCommand {
        let (imu, sp) = self.pair.latest();
        let (imu, sp) = (imu.copied(), sp.copied());
        let age = |t: Option<u64>| t.map_or(k + 1, |t| k.saturating_sub(t));
        let imu_age = age(imu.map(|i| self.data_tick(&i.header)));
        let sp_age = age(sp.map(|s| self.data_tick(&s.header)));
        let header = Header::at_tick(k, self.dogs.dt_ns);
        let tol = self.dogs.imu_fresh_ticks;
        let fresh = imu_age <= tol && sp_age == 0 && imu.is_some_and(|i| i.header.seq == k) && sp.is_some_and(|s| s.header.seq == k);
        if !fresh {
            self.fault(k);
        }
        // No fresh attitude data: hold the last command a little, then motors safe.
        let Some(imu) = imu.filter(|_| imu_age <= tol) else {
            if let Some(last) = self.last_cmd {
                if self.mode == Mode::Normal && imu_age <= tol + self.dogs.imu_hold_ticks {
                    self.counts.held_ticks += 1;
                    return ActuatorCommand { header, status: last.status | status::HELD, ..last };
                }
            }
            if self.mode != Mode::MotorsSafe {
                self.counts.imu_trips += 1;
                self.mode = Mode::MotorsSafe;
            }
            return motors_safe(header, self.dogs.f_min_n);
        };
        let imu = ImuSample { header, ..imu };
        let sp_ok = sp.filter(|_| sp_age <= self.dogs.setpoint_timeout_ticks);
        match (self.mode, sp_ok) {
            (Mode::Normal, Some(sp)) => {
                let mut c = self.law.step(&imu, &sp);
                if !fresh {
                    self.counts.held_ticks += 1;
                    c.status |= status::HELD;
                }
                return c;
            }
            // Out of a failsafe only after `recover_ticks` fresh pairs in a row.
            (Mode::FailsafeAttitude { yaw_rad, fresh: n }, Some(sp)) if fresh => {
                if n + 1 >= self.dogs.recover_ticks {
                    self.mode = Mode::Normal;
                    return self.law.step(&imu, &sp);
                }
                self.mode = Mode::FailsafeAttitude { yaw_rad, fresh: n + 1 };
            }
            (Mode::MotorsSafe, Some(_)) if fresh => {
                self.mode = Mode::FailsafeAttitude { yaw_rad: imu.eta_rad[2], fresh: 1 };
            }
            (Mode::Normal, None) => {
                self.counts.setpoint_trips += 1;
                self.mode = Mode::FailsafeAttitude { yaw_rad: imu.eta_rad[2], fresh: 0 };
            }
            (Mode::FailsafeAttitude { yaw_rad, .. }, _) => self.mode = Mode::FailsafeAttitude { yaw_rad, fresh: 0 },
            (Mode::MotorsSafe, _) => self.mode = Mode::FailsafeAttitude { yaw_rad: imu.eta_rad[2], fresh: 0 },
        }
        let Mode::FailsafeAttitude { yaw_rad, .. } = self.mode else { unreachable!("set above") };
        let fs = self.failsafe_setpoint(k, yaw_rad);
        let mut c = self.law.step(&imu, &fs);
        c.status |= status::FAILSAFE;
        c
    }
}

/// Every motor at its minimum: what the attitude loop commands without attitude data.
fn motors_safe(header: Header, f_min_n: f64) -> ActuatorCommand {
    ActuatorCommand {
        header,
        status: status::FAILSAFE,
        thrust_n: 4.0 * f_min_n,
        motor_force_n: [f_min_n; 4],
        ..Default::default()
    }
}

impl AttitudeTask {
    /// The arming state to publish, when it has news (taken after every input and
    /// timeout).
    pub fn take_arm_state(&mut self) -> Option<ArmState> {
        // Stamped with the tick the loop owes next: where it lands in the log.
        let header = Header::at_tick(self.next_k, self.dogs.dt_ns);
        self.motors.take_state().map(|s| ArmState { header, ..s })
    }

    /// Tick next_k's IMU sample and setpoint, less those already here (the chain
    /// sends both, always), in both modes: the loop then sleeps through the first
    /// of the two, and the rig's publish costs no wake-up. In realtime the wait still
    /// ends at the watchdog's moment, [`Self::poll_timeout`], with one or none, and a
    /// data sample's arrival time decides nothing, so handing it over then decides
    /// the same; an arming request waits for the tick's next input (at most a tick).
    /// Past the run's last tick: 1, so the launcher's stop, a single notify, wakes
    /// the loop at once.
    pub fn inputs_awaited(&self) -> u32 {
        if self.next_k >= self.dogs.steps {
            return 1;
        }
        let (imu, sp) = self.pair.latest();
        let here = |seq: Option<u64>| u32::from(seq == Some(self.next_k));
        (2 - here(imu.map(|s| s.header.seq)) - here(sp.map(|s| s.header.seq))).max(1)
    }

    /// Tick k's command has gone out (or the loop has passed it).
    pub fn has_decided(&self, k: u64) -> bool {
        k < self.next_k
    }

    pub fn start(&mut self, clock: TickClock) {
        self.clock = clock;
    }

    /// One arrival; the actuator command it completes, if any.
    pub fn step_input(&mut self, input: AttitudeInput, _now_ns: u64) -> Option<ActuatorCommand> {
        // The tick this arrival may complete: a pair, or one half whose other half of
        // the same tick was rejected (a known-bad input need not be waited for).
        self.received[input.port()] += 1;
        let (k, other_bad) = match input {
            AttitudeInput::Imu(s) => {
                self.pair.offer_a(s);
                (s.header.seq, self.bad_setpoint == Some(s.header.seq))
            }
            AttitudeInput::Setpoint(s) => {
                self.pair.offer_b(s);
                (s.header.seq, self.bad_imu == Some(s.header.seq))
            }
            AttitudeInput::Arm(r) => {
                self.on_arm(&r);
                return None;
            }
        };
        let paired = self.pair.take().is_some();
        if k < self.next_k || !(paired || other_bad) {
            // Not complete, or a tick the watchdog already flew on what it had.
            return None;
        }
        let cmd = self.decide(k);
        Some(self.emit(cmd))
    }

    /// Input `port` brought a rejected sample for tick `seq`; the command it completes.
    pub fn step_rejected(&mut self, port: usize, seq: u64, _now_ns: u64) -> Option<ActuatorCommand> {
        // Port 0 is the IMU, port 1 the setpoint, port 2 arming (the order of
        // `subscribe`): a bad arming request is counted, and arms nothing.
        self.received[port] += 1;
        if port == 2 {
            return None;
        }
        // Act once both halves of the tick are in, good or bad.
        let other_there = if port == 0 {
            self.bad_imu = Some(seq);
            self.bad_setpoint == Some(seq) || self.pair.latest().1.is_some_and(|s| s.header.seq == seq)
        } else {
            self.bad_setpoint = Some(seq);
            self.bad_imu == Some(seq) || self.pair.latest().0.is_some_and(|i| i.header.seq == seq)
        };
        if seq < self.next_k || !other_there {
            return None;
        }
        let cmd = self.decide(seq);
        Some(self.emit(cmd))
    }

    /// The watchdog's moment for the tick the loop owes next (realtime), while the
    /// run has ticks left.
    pub fn poll_timeout(&self) -> Option<u64> {
        if self.next_k >= self.dogs.steps {
            return None;
        }
        Some(self.clock.wake_ns(self.next_k)? + self.dogs.wait_ns)
    }

    pub fn faults(&self) -> FaultCounts {
        let c = &self.counts;
        FaultCounts {
            held_ticks: c.held_ticks,
            failsafe_entries: c.setpoint_trips + c.imu_trips,
            failsafe_ticks: c.failsafe_ticks,
            first_fault_tick: c.first_fault_tick,
        }
    }

    /// The watchdog's moment came; the command it decides.
    pub fn step_timeout(&mut self, now_ns: u64) -> Option<ActuatorCommand> {
        // The tick due now; after a stall (this process paused), the current one.
        let k = match self.clock {
            TickClock::Realtime { t0_mono_ns, dt_ns } => {
                self.next_k.max(now_ns.saturating_sub(t0_mono_ns + self.dogs.wait_ns) / dt_ns.max(1))
            }
            TickClock::Lockstep => return None,
        };
        if k >= self.dogs.steps {
            return None;
        }
        let cmd = self.decide(k);
        Some(self.emit(cmd))
    }
}

/// The attitude service's task: the actuator each tick, the arming state on news.
impl Task for AttitudeTask {
    type Input = AttitudeInput;
    type Result = ();

    fn subscribe(&mut self, inputs: &mut Inputs<'_, AttitudeInput>) -> Result<(), IpcError> {
        inputs.add(topology::IMU_SAMPLE, AttitudeInput::Imu)?;
        inputs.add(topology::ATTITUDE_SETPOINT, AttitudeInput::Setpoint)?;
        inputs.add(topology::ARM_REQUEST, AttitudeInput::Arm)
    }

    fn advertise(outputs: &mut Outputs<'_>) -> Result<(), IpcError> {
        outputs.add(topology::ACTUATOR)?;
        outputs.add_event(topology::ARM_STATE)
    }

    fn on_start(&mut self, clock: TickClock, out: &mut Outbox<'_>) {
        self.start(clock);
        self.announce(out);
    }

    fn on_input(&mut self, input: AttitudeInput, now_ns: u64, out: &mut Outbox<'_>) {
        if let Some(c) = self.step_input(input, now_ns) {
            out.emit(topology::ACTUATOR, c);
        }
        self.announce(out);
    }

    fn on_rejected(&mut self, port: usize, seq: u64, now_ns: u64, out: &mut Outbox<'_>) {
        if let Some(c) = self.step_rejected(port, seq, now_ns) {
            out.emit(topology::ACTUATOR, c);
        }
        self.announce(out);
    }

    fn poll_timeout(&self) -> Option<u64> {
        AttitudeTask::poll_timeout(self)
    }

    fn on_timeout(&mut self, now_ns: u64, out: &mut Outbox<'_>) {
        if let Some(c) = self.step_timeout(now_ns) {
            out.emit(topology::ACTUATOR, c);
        }
        self.announce(out);
    }

    fn inputs_awaited(&self) -> u32 {
        AttitudeTask::inputs_awaited(self)
    }

    fn faults(&self) -> FaultCounts {
        AttitudeTask::faults(self)
    }

    /// The run is over: the motors are stopped and their output disabled now (the
    /// drop would do it too, later).
    fn finish(&mut self) {
        self.motors.shutdown();
    }
}

impl AttitudeTask {
    /// Every arming-state change since the last call, out on ctrl/arm_state.
    fn announce(&mut self, out: &mut Outbox<'_>) {
        while let Some(s) = self.take_arm_state() {
            out.emit(topology::ARM_STATE, s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> Config {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/case1.toml");
        Config::load(&p).unwrap()
    }

    const DT: u64 = 2_000_000;
    const T0: u64 = 1_000_000_000;

    fn h(k: u64) -> Header {
        Header::at_tick(k, DT)
    }
    fn imu(k: u64) -> ImuSample {
        ImuSample { header: h(k), eta_rad: [0.0, 0.0, 0.3], ..Default::default() }
    }
    /// The law's part of a command, without what the task says it was decided on.
    fn law_part(c: ActuatorCommand) -> ActuatorCommand {
        ActuatorCommand { imu_in: 0, imu_seq: 0, setpoint_in: 0, setpoint_seq: 0, arm_in: 0, ..c }
    }
    fn sp(k: u64) -> AttitudeSetpoint {
        AttitudeSetpoint { header: h(k), thrust_n: 9.8, eta_d_rad: [0.05, 0.0, 0.3], ..Default::default() }
    }

    /// A realtime task with tick 0 at T0.
    fn realtime(c: &Config) -> AttitudeTask {
        let mut t = AttitudeTask::from_config(c, MotorStage::emulated(c).unwrap());
        t.start(TickClock::Realtime { t0_mono_ns: T0, dt_ns: DT });
        t
    }

    #[test]
    fn one_actuator_per_tick_from_the_inputs_of_that_tick() {
        let c = cfg();
        let mut task = AttitudeTask::from_config(&c, MotorStage::emulated(&c).unwrap());
        let mut reference = AttitudeLoop::from_config(&c);
        // Tick 0: the IMU first, then the setpoint completes the pair.
        assert!(task.step_input(AttitudeInput::Imu(imu(0)), 0).is_none());
        let a0 = task.step_input(AttitudeInput::Setpoint(sp(0)), 0).expect("pair of tick 0");
        assert_eq!(law_part(a0), reference.step(&imu(0), &sp(0)));
        assert_eq!((a0.imu_in, a0.imu_seq, a0.setpoint_in, a0.setpoint_seq, a0.arm_in), (1, 0, 1, 0, 0), "decided on one of each");
        // Tick 1 in the other order; a repeated sample of tick 1 makes no second actuator.
        assert!(task.step_input(AttitudeInput::Setpoint(sp(1)), 0).is_none());
        let a1 = task.step_input(AttitudeInput::Imu(imu(1)), 0).expect("pair of tick 1");
        assert_eq!(a1.header.seq, 1);
        assert_eq!(law_part(a1), reference.step(&imu(1), &sp(1)));
        assert_eq!((a1.imu_in, a1.imu_seq, a1.setpoint_in, a1.setpoint_seq), (2, 1, 2, 1));
        assert!(task.step_input(AttitudeInput::Imu(imu(1)), 0).is_none());
        assert_eq!(task.poll_timeout(), None, "lockstep: no watchdog moment");
    }

    #[test]
    fn it_awaits_the_inputs_of_the_tick_it_lacks_in_both_modes() {
        let c = cfg();
        for (mode, mut t) in [("lockstep", AttitudeTask::from_config(&c, MotorStage::emulated(&c).unwrap())), ("realtime", realtime(&c))] {
            if mode == "lockstep" {
                t.start(TickClock::Lockstep);
            }
            assert_eq!(t.inputs_awaited(), 2, "{mode}, tick 0: neither is here");
            t.step_input(AttitudeInput::Imu(imu(0)), 0);
            assert_eq!(t.inputs_awaited(), 1, "{mode}: the setpoint of tick 0");
            t.step_input(AttitudeInput::Setpoint(sp(0)), 0).expect("pair of tick 0");
            assert_eq!(t.inputs_awaited(), 2, "{mode}, tick 1: neither");
            t.step_input(AttitudeInput::Setpoint(sp(1)), 0);
            assert_eq!(t.inputs_awaited(), 1, "{mode}: the IMU sample of tick 1");
        }
    }

    #[test]
    fn the_watchdog_wakes_inside_each_tick() {
        let c = cfg();
        let mut t = realtime(&c);
        let wait = Watchdogs::from_config(&c).wait_ns;
        assert_eq!(t.poll_timeout(), Some(T0 + wait));
        t.step_input(AttitudeInput::Imu(imu(0)), 0);
        t.step_input(AttitudeInput::Setpoint(sp(0)), 0).unwrap();
        assert_eq!(t.poll_timeout(), Some(T0 + DT + wait), "the next tick's moment");
    }

    /// The plant ends after the last tick and the launcher's stop takes a moment to
    /// arrive: ticks past the run's end are nobody's, and no watchdog flies them.
    #[test]
    fn no_watchdog_acts_past_the_runs_last_tick() {
        let mut c = cfg();
        c.run.duration_s = 2.0 * c.run.dt_s;
        let mut t = realtime(&c);
        for k in 0..2 {
            t.step_input(AttitudeInput::Imu(imu(k)), 0);
            t.step_input(AttitudeInput::Setpoint(sp(k)), 0).expect("a pair");
        }
        assert_eq!(t.poll_timeout(), None, "tick 2 is past the end");
        // Woken late anyway (a stall): nothing for ticks past the end either.
        assert_eq!(t.step_timeout(T0 + 10 * DT), None);
        assert!(!t.faults().any(), "{:?}", t.faults());
    }

    #[test]
    fn a_lost_setpoint_is_held_then_the_failsafe_attitude_is_flown_then_left() {
        let c = cfg();
        let d = Watchdogs::from_config(&c);
        let mut t = realtime(&c);
        t.step_input(AttitudeInput::Imu(imu(0)), 0);
        assert!(t.step_input(AttitudeInput::Setpoint(sp(0)), 0).is_some());
        // The position loop goes silent; the IMU keeps coming.
        let n = d.setpoint_timeout_ticks;
        for k in 1..=n {
            assert!(t.step_input(AttitudeInput::Imu(imu(k)), 0).is_none());
            let at = t.poll_timeout().unwrap();
            let a = t.step_timeout(at).expect("acts at the watchdog moment");
            assert_eq!(a.header.seq, k);
            assert_ne!(a.status & status::HELD, 0, "tick {k}: the last setpoint held");
            // Decided on the clock: k + 1 IMU samples, the one setpoint of tick 0.
            assert_eq!((a.imu_in, a.imu_seq, a.setpoint_in, a.setpoint_seq), (k + 1, k, 1, 0), "tick {k}: what it was decided on");
        }
        let k = n + 1;
        t.step_input(AttitudeInput::Imu(imu(k)), 0);
        let a = t.step_timeout(t.poll_timeout().unwrap()).unwrap();
        assert_ne!(a.status & status::FAILSAFE, 0, "past the timeout: failsafe");
        assert!((a.thrust_n - d.failsafe_thrust_n).abs() < 1e-9 || a.status & status::SATURATED != 0, "descent thrust {}", a.thrust_n);
        assert!(a.thrust_n < 9.8);
        assert_eq!(t.counts.setpoint_trips, 1);
        assert_eq!(t.counts.first_fault_tick, Some(1));
        // The setpoint comes back: failsafe until recover_ticks fresh pairs in a row.
        for j in 1..d.recover_ticks {
            let k = n + 1 + j;
            t.step_input(AttitudeInput::Imu(imu(k)), 0);
            let a = t.step_input(AttitudeInput::Setpoint(sp(k)), 0).unwrap();
            assert_ne!(a.status & status::FAILSAFE, 0, "fresh pair {j} of {}", d.recover_ticks);
        }
        let k = n + 1 + d.recover_ticks;
        t.step_input(AttitudeInput::Imu(imu(k)), 0);
        let a = t.step_input(AttitudeInput::Setpoint(sp(k)), 0).unwrap();
        assert_eq!(a.status & (status::FAILSAFE | status::HELD), 0, "back to the normal law");
        assert_eq!(t.counts.setpoint_trips, 1);
    }

    #[test]
    fn a_lost_imu_holds_the_command_then_commands_the_motors_safe() {
        let c = cfg();
        let d = Watchdogs::from_config(&c);
        let mut t = realtime(&c);
        t.step_input(AttitudeInput::Imu(imu(0)), 0);
        let first = t.step_input(AttitudeInput::Setpoint(sp(0)), 0).unwrap();
        for k in 1..=d.imu_hold_ticks {
            let a = t.step_timeout(t.poll_timeout().unwrap()).unwrap();
            assert_eq!(a.header.seq, k);
            assert_eq!(a.motor_force_n, first.motor_force_n, "tick {k}: held");
            assert_ne!(a.status & status::HELD, 0);
        }
        let a = t.step_timeout(t.poll_timeout().unwrap()).unwrap();
        assert_eq!(a.motor_force_n, [c.vehicle.f_min_n; 4], "motors safe");
        assert_ne!(a.status & status::FAILSAFE, 0);
        assert_eq!(t.counts.imu_trips, 1);
        // Staying lost stays safe, and is one trip.
        let a = t.step_timeout(t.poll_timeout().unwrap()).unwrap();
        assert_eq!(a.motor_force_n, [c.vehicle.f_min_n; 4]);
        assert_eq!(t.counts.imu_trips, 1);
    }

    #[test]
    fn a_stalled_task_catches_up_to_the_current_tick_and_drops_the_late_pair() {
        let c = cfg();
        let d = Watchdogs::from_config(&c);
        let mut t = realtime(&c);
        t.step_input(AttitudeInput::Imu(imu(0)), 0);
        t.step_input(AttitudeInput::Setpoint(sp(0)), 0).unwrap();
        // Paused for 50 ms: the watchdog acts for the tick due now, not tick 1.
        let now = T0 + 50 * DT + d.wait_ns + 10;
        let a = t.step_timeout(now).unwrap();
        assert_eq!(a.header.seq, 50);
        // Tick 30's pair, arriving now, is history.
        t.step_input(AttitudeInput::Imu(imu(30)), 0);
        assert!(t.step_input(AttitudeInput::Setpoint(sp(30)), 0).is_none());
    }

    #[test]
    fn a_rejected_input_is_not_waited_for_even_in_lockstep() {
        let c = cfg();
        let mut t = AttitudeTask::from_config(&c, MotorStage::emulated(&c).unwrap());
        t.step_input(AttitudeInput::Imu(imu(0)), 0);
        t.step_input(AttitudeInput::Setpoint(sp(0)), 0).unwrap();
        // Tick 1: the IMU arrives, the setpoint fails its checks: act at once.
        assert!(t.step_input(AttitudeInput::Imu(imu(1)), 0).is_none(), "waiting for the setpoint");
        let a = t.step_rejected(1, 1, 0).expect("tick 1 flown on the held setpoint");
        assert_eq!(a.header.seq, 1);
        assert_ne!(a.status & status::HELD, 0);
        // Tick 2 the other way round: the bad IMU first, then the setpoint.
        assert!(t.step_rejected(0, 2, 0).is_none(), "the setpoint of tick 2 is not there yet");
        let a = t.step_input(AttitudeInput::Setpoint(sp(2)), 0).expect("no need to wait for a known-bad IMU");
        assert_eq!(a.header.seq, 2);
        assert_ne!(a.status & status::HELD, 0, "the last command held");
    }

    #[test]
    fn a_serial_imu_sample_a_tick_old_is_fresh_within_rig_stale_ticks_and_older_ones_are_not() {
        let c = cfg();
        let mut dogs = Watchdogs::from_config(&c);
        assert_eq!(dogs.imu_fresh_ticks, 0, "the emulated rig: only the tick's own sample");
        dogs.imu_fresh_ticks = 1;
        let mut t = AttitudeTask::new(AttitudeLoop::from_config(&c), dogs, MotorStage::emulated(&c).unwrap());
        t.start(TickClock::Realtime { t0_mono_ns: T0, dt_ns: DT });
        let mut reference = AttitudeLoop::from_config(&c);
        // A 400 Hz device at 500 Hz ticks: tick 1 carries tick 0's sample (seq 1, stamp t_0).
        let repeat = |k: u64, data_tick: u64| ImuSample { header: Header { seq: k, stamp_ns: data_tick * DT, pub_mono_ns: 0 }, ..imu(k) };
        t.step_input(AttitudeInput::Imu(repeat(0, 0)), 0);
        assert_eq!(law_part(t.step_input(AttitudeInput::Setpoint(sp(0)), 0).unwrap()), reference.step(&imu(0), &sp(0)));
        t.step_input(AttitudeInput::Imu(repeat(1, 0)), 0);
        let a = t.step_input(AttitudeInput::Setpoint(sp(1)), 0).unwrap();
        assert_eq!(law_part(a), reference.step(&imu(1), &sp(1)), "the law runs on the one-tick-old sample");
        assert_eq!(a.status & (status::HELD | status::FAILSAFE), 0);
        assert_eq!(t.counts.first_fault_tick, None);
        // The device stops: two ticks old is beyond the tolerance, the command is held
        // for imu_hold_ticks more, then the motors go safe.
        let hold = Watchdogs::from_config(&c).imu_hold_ticks;
        for k in 2..=1 + hold {
            t.step_input(AttitudeInput::Imu(repeat(k, 0)), 0);
            let a = t.step_input(AttitudeInput::Setpoint(sp(k)), 0).unwrap();
            assert_ne!(a.status & status::HELD, 0, "tick {k}: held");
        }
        let k = 2 + hold;
        t.step_input(AttitudeInput::Imu(repeat(k, 0)), 0);
        let a = t.step_input(AttitudeInput::Setpoint(sp(k)), 0).unwrap();
        assert_ne!(a.status & status::FAILSAFE, 0, "motors safe");
        assert_eq!(t.counts.imu_trips, 1);
    }
}
