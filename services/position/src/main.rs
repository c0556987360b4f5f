//! The position service: nav/position[k] → reference, I&I (or PD), eq. (9) →
//! ctrl/attitude_setpoint[k].

use kestrel_common::rt::mono_now_ns;
use kestrel_common::samples::{AttitudeSetpoint, NavPosition, ServiceKind, TimingSample};
use kestrel_common::service::{Interrupt, ServiceRuntime, WAIT_SLICE};
use kestrel_common::topics::{self, wakes};
use kestrel_position::PositionLoop;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_common::alloc_count::CountingAllocator = kestrel_common::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    let mut rt = match ServiceRuntime::start(ServiceKind::Position) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let outcome = run(&mut rt);
    rt.finish(outcome)
}

fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let mut law = PositionLoop::from_config(&rt.cfg);
    let sub = rt.bus.subscriber::<NavPosition>(topics::NAV_POSITION, false)?;
    let out = rt.bus.publisher::<AttitudeSetpoint>(topics::ATTITUDE_SETPOINT, wakes(topics::ATTITUDE_SETPOINT))?;
    rt.wait_start()?;
    loop {
        rt.inbox.wait(WAIT_SLICE)?;
        let wake = mono_now_ns();
        while let Some(nav) = sub.try_recv()? {
            let c0 = mono_now_ns();
            let sp = law.step(&nav);
            let c1 = mono_now_ns();
            let t_pub = out.send(sp)?;
            rt.cycles += 1;
            rt.publish_timing(TimingSample {
                header: nav.header,
                intended_ns: nav.header.pub_mono_ns,
                wake_ns: wake,
                compute_ns: c1 - c0,
                publish_ns: t_pub,
                ..Default::default()
            });
        }
        rt.tick_status(wake);
        rt.check_stop()?;
    }
}
