//! The plant service: the time master. Per tick k it publishes rig/state[k],
//! nav/position[k] and plant/truth[k], waits for ctrl/actuator[k] and integrates
//! [t_k, t_k+1] with it. Lockstep: it waits as long as the chain needs. Realtime: it
//! wakes on absolute CLOCK_MONOTONIC deadlines and an actuator that has not arrived
//! by t_k+1 is a deadline miss — counted, and the previous command is held.

use hdrhistogram::Histogram;
use kestrel_common::config::Mode;
use kestrel_runtime::rt::{mono_now_ns, sleep_until_ns};
use kestrel_common::samples::{timing, ActuatorCommand, Header, NavPosition, PlantTruth, RigState, ServiceKind, TimingSample};
use kestrel_runtime::service::{Interrupt, ServiceRuntime, WAIT_SLICE};
use kestrel_common::topics::{self, wakes};
use kestrel_plant::PlantEmulator;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

/// Lockstep: how long the chain may stay silent before the plant gives up on it.
const LOCKSTEP_SILENCE_NS: u64 = 5_000_000_000;
/// Realtime: tick 0 is this far after the start command, so every service is asleep
/// in its wait when the first state goes out.
const REALTIME_LEAD_NS: u64 = 20_000_000;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Plant, run)
}

fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let cfg = rt.cfg.clone();
    let mut plant = PlantEmulator::from_config(&cfg);
    let rig = rt.bus.publisher::<RigState>(topics::RIG_STATE, wakes(topics::RIG_STATE))?;
    let nav = rt.bus.publisher::<NavPosition>(topics::NAV_POSITION, wakes(topics::NAV_POSITION))?;
    let truth = rt.bus.publisher::<PlantTruth>(topics::PLANT_TRUTH, wakes(topics::PLANT_TRUTH))?;
    let act = rt.bus.subscriber::<ActuatorCommand>(topics::ACTUATOR, false)?;
    // 1 ns .. 10 s at 3 significant digits: fixed size, so `record` never allocates.
    let mut e2e = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("valid histogram bounds");
    let steps = cfg.steps();
    let dt_ns = cfg.dt_ns();
    let realtime = rt.mode() == Mode::Realtime;

    let start = rt.wait_start()?;
    let wall0 = mono_now_ns();
    // Tick 0 at the launcher's t0 when it gave one in the future, else a little ahead.
    let t0 = if start.t0_mono_ns > wall0 { start.t0_mono_ns } else { wall0 + REALTIME_LEAD_NS };
    let mut held = ActuatorCommand::default();
    let mut result = Ok(());
    for k in 0..steps {
        let intended = if realtime {
            let t = t0 + k * dt_ns;
            sleep_until_ns(t);
            t
        } else {
            mono_now_ns()
        };
        let wake = mono_now_ns();
        let out = plant.publish();
        let t_pub = rig.send(out.rig)?;
        nav.send(out.nav)?;
        truth.send(out.truth)?;

        let deadline = if realtime { Some(t0 + (k + 1) * dt_ns) } else { None };
        let (mut status, mut e2e_ns) = (0, 0);
        match wait_actuator(rt, &act, k, deadline) {
            Ok(Some((cmd, t_recv))) => {
                held = cmd;
                e2e_ns = t_recv.saturating_sub(t_pub).max(1);
                let _ = e2e.record(e2e_ns);
            }
            Ok(None) => {
                rt.deadline_misses += 1;
                status = timing::DEADLINE_MISS;
            }
            Err(e) => {
                result = Err(e);
                break;
            }
        }
        let c0 = mono_now_ns();
        plant.apply(&held);
        let c1 = mono_now_ns();
        rt.cycles += 1;
        rt.publish_timing(TimingSample {
            header: Header::at_tick(k, dt_ns),
            service_id: 0,
            status,
            intended_ns: intended,
            wake_ns: wake,
            compute_ns: c1 - c0,
            publish_ns: t_pub,
            e2e_ns,
        });
        rt.tick_status(c1);
    }
    rt.steady_allocs.freeze(rt.cycles);
    let wall_s = (mono_now_ns() - wall0) as f64 * 1e-9;
    let q = |p: f64| if e2e.is_empty() { 0.0 } else { e2e.value_at_quantile(p) as f64 * 1e-3 };
    rt.write_result(&serde_json::json!({
        "state_hash": plant.state_hash(),
        "steps": plant.tick(),
        "deadline_misses": rt.deadline_misses,
        "e2e_latency_us": {
            "p50": q(0.5), "p99": q(0.99), "p999": q(0.999),
            "max": if e2e.is_empty() { 0.0 } else { e2e.max() as f64 * 1e-3 },
            "count": e2e.len(),
        },
        "wall_s": wall_s,
        "completed": result.is_ok(),
    }));
    result
}

/// actuator[k], with its receive time; None when the realtime deadline passed.
fn wait_actuator(
    rt: &mut ServiceRuntime,
    act: &kestrel_runtime::ipc::Sub<ActuatorCommand>,
    k: u64,
    deadline: Option<u64>,
) -> Result<Option<(ActuatorCommand, u64)>, Interrupt> {
    let since = mono_now_ns();
    loop {
        while let Some(a) = act.try_recv()? {
            if a.header.seq == k {
                return Ok(Some((a, mono_now_ns())));
            }
            // An older seq is a late actuator whose tick was already held: drop it.
        }
        let now = mono_now_ns();
        match deadline {
            Some(d) if now >= d => return Ok(None),
            Some(d) => {
                rt.inbox.wait(core::time::Duration::from_nanos(d - now).min(WAIT_SLICE))?;
            }
            None => {
                if now - since > LOCKSTEP_SILENCE_NS {
                    return Err(Interrupt::Ipc(kestrel_runtime::ipc::IpcError(format!(
                        "no ctrl/actuator[{k}] for {} s: the control chain is not answering",
                        LOCKSTEP_SILENCE_NS / 1_000_000_000
                    ))));
                }
                rt.inbox.wait(WAIT_SLICE)?;
            }
        }
        rt.check_stop()?;
    }
}
