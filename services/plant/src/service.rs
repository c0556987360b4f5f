//! The plant service's loop: the time master. Per tick k it publishes rig/state[k],
//! nav/position[k] and plant/truth[k], waits for ctrl/actuator[k] (until the
//! deadline, in realtime) and integrates [t_k, t_k+1] with the command
//! [`CommandHold`] gives: held through a few missed ticks, then idle (the
//! signal-loss cut, flagged FAILSAFE on plant/truth). In HILS (`plant.mode = "hils"`)
//! the attitude it integrates with is the newest measured one (imu/sample). Only IO and timing here; the
//! decisions are in [`crate::tick`], the physics in [`PlantEmulator`].

use crate::tick::{CommandHold, TickClock};
use crate::PlantEmulator;
use kestrel_common::results::{FaultCounts, PlantResult};
use kestrel_common::checks::{InputGate, InputLimits};
use kestrel_common::inject::Injector;
use kestrel_common::samples::{status, timing, ActuatorCommand, Header, ServiceKind, TimingSample};
use kestrel_common::topology;
use kestrel_runtime::ipc::{Depth, Sub};
use kestrel_runtime::rt::{mono_now_ns, sleep_until_ns};
use kestrel_runtime::service::{Interrupt, ServiceRuntime};

/// Lockstep: how long the chain may stay silent before the plant gives up on it.
const LOCKSTEP_SILENCE_NS: u64 = 5_000_000_000;

pub fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let mut plant = PlantEmulator::from_config(&rt.cfg);
    let rig = rt.bus.publisher(topology::RIG_STATE)?;
    let nav = rt.bus.publisher(topology::NAV_POSITION)?;
    let truth = rt.bus.publisher(topology::PLANT_TRUTH)?;
    let act = rt.bus.subscriber(topology::ACTUATOR, Depth::Consumer)?;
    // HILS: the measured attitude, read (never waited for) once the actuator is in.
    let imu = match plant.hils() {
        true => Some(rt.bus.reader(topology::IMU_SAMPLE, ServiceKind::Plant, Depth::Consumer)?),
        false => None,
    };
    let mut imu_gate = InputGate::default();
    let mut e2e = kestrel_runtime::latency_histogram();
    let (steps, dt_ns) = (rt.cfg.steps(), rt.cfg.dt_ns());

    rt.wait_start()?;
    let clock = rt.tick_clock().unwrap_or(TickClock::Lockstep);
    let wall0 = mono_now_ns();
    let mut hold = CommandHold::new(rt.cfg.failsafe.actuator_hold_ticks, CommandHold::idle_command(rt.cfg.vehicle.f_min_n));
    let limits = InputLimits::from_config(&rt.cfg);
    let mut gate = InputGate::default();
    let mut inject_rig = Injector::new(&rt.cfg, topology::RIG_STATE.name);
    let mut inject_nav = Injector::new(&rt.cfg, topology::NAV_POSITION.name);
    let mut result = Ok(());
    let (mut ticks_cut, mut held_ticks, mut first_fault_tick) = (0, 0, None);
    for k in 0..steps {
        let intended = match clock.wake_ns(k) {
            Some(t) => {
                sleep_until_ns(t);
                t
            }
            None => mono_now_ns(),
        };
        let wake = mono_now_ns();
        let mut out = plant.publish();
        if hold.cut() {
            out.truth.status |= status::FAILSAFE;
        }
        // A `drop` fault sends nothing on its topic; the truth (not an input of the
        // chain) always goes out, and its publish time stands for the tick's.
        let t_rig = inject_rig.apply(out.rig).map(|s| rig.send(s)).transpose()?;
        if let Some(n) = inject_nav.apply(out.nav) {
            nav.send(n)?;
        }
        let t_truth = truth.send(out.truth)?;
        let t_pub = t_rig.unwrap_or(t_truth);

        hold.begin(k);
        let (mut status, mut e2e_ns) = (0, 0);
        match wait_actuator(rt, &act, &mut hold, &mut gate, &limits, k, clock.deadline_ns(k)) {
            Ok(Some(t_recv)) => {
                e2e_ns = t_recv.saturating_sub(t_pub).max(1);
                let _ = e2e.record(e2e_ns);
                // A command the attitude loop made from held inputs or its failsafe
                // came in time, but this tick's fresh command did not: a miss too
                // (so a run without misses is the lockstep trajectory).
                if hold.command().status & (status::HELD | status::FAILSAFE) != 0 {
                    rt.deadline_misses += 1;
                    status = timing::DEADLINE_MISS;
                    first_fault_tick.get_or_insert(k);
                }
            }
            Ok(None) => {
                hold.miss();
                rt.deadline_misses += 1;
                held_ticks += u64::from(!hold.cut());
                status = timing::DEADLINE_MISS;
                first_fault_tick.get_or_insert(k);
            }
            Err(e) => {
                result = Err(e);
                break;
            }
        }
        ticks_cut += u64::from(hold.cut());
        if let Some(sub) = &imu {
            // The newest admitted reading: imu/sample[k] went out before actuator[k].
            let mut newest = None;
            while let Some(s) = sub.try_recv()? {
                if imu_gate.admit(&s, s.header.seq, &limits).is_ok() {
                    newest = Some(s);
                }
            }
            if let Some(s) = newest {
                plant.set_attitude(s.eta_rad, s.eta_rate_rad_s);
            }
        }
        let c0 = mono_now_ns();
        plant.apply(hold.command());
        let c1 = mono_now_ns();
        rt.cycles += 1;
        rt.publish_timing(TimingSample {
            header: Header::at_tick(k, dt_ns),
            status,
            intended_ns: intended,
            wake_ns: wake,
            compute_ns: c1 - c0,
            publish_ns: t_pub,
            e2e_ns,
            ..Default::default()
        });
        if rt.status_due(c1) {
            rt.faults = FaultCounts { held_ticks, failsafe_entries: hold.cuts(), failsafe_ticks: ticks_cut, first_fault_tick };
            rt.live_rejected = gate.rejected;
        }
        rt.tick_status(c1);
    }
    rt.steady_allocs.freeze(rt.cycles);
    rt.live_rejected = 0;
    rt.note_rejected(topology::ACTUATOR.name, gate.rejected);
    rt.note_rejected(topology::IMU_SAMPLE.name, imu_gate.rejected);
    rt.set_plant_result(PlantResult {
        state_hash: plant.state_hash(),
        steps: plant.tick(),
        e2e_latency_us: kestrel_runtime::latency_us(&e2e),
        wall_s: (mono_now_ns() - wall0) as f64 * 1e-9,
        completed: result.is_ok(),
    });
    rt.faults = FaultCounts {
        held_ticks,
        failsafe_entries: hold.cuts(),
        failsafe_ticks: ticks_cut,
        first_fault_tick,
    };
    result
}

/// Wait for actuator[k]: its receive time, or None when the realtime deadline passed.
/// A rejected actuator (non-finite, out of [f_min, f_max], not moving forward) is
/// never applied: for the plant it is as if none had come.
fn wait_actuator(
    rt: &mut ServiceRuntime,
    act: &Sub<ActuatorCommand>,
    hold: &mut CommandHold,
    gate: &mut InputGate,
    limits: &InputLimits,
    k: u64,
    deadline: Option<u64>,
) -> Result<Option<u64>, Interrupt> {
    let since = mono_now_ns();
    loop {
        while let Some(a) = act.try_recv()? {
            match gate.admit(&a, a.header.seq, limits) {
                Ok(()) if hold.offer(&a) => return Ok(Some(mono_now_ns())),
                Ok(()) => {}
                // Tick k's command came and is unusable: a miss now, not at the deadline
                // (in lockstep there is none), so a fault run stays reproducible.
                Err(r) if gate.stands_for(a.header.seq, r) == k => return Ok(None),
                Err(_) => {}
            }
        }
        let now = mono_now_ns();
        match deadline {
            Some(d) if now >= d => return Ok(None),
            Some(_) => {}
            None if now - since > LOCKSTEP_SILENCE_NS => {
                return Err(Interrupt::ChainSilent { tick: k, silent_s: LOCKSTEP_SILENCE_NS / 1_000_000_000 })
            }
            None => {}
        }
        rt.wait_until(deadline)?;
        rt.check_stop()?;
    }
}
