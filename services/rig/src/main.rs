//! The rig driver service, emulated backend: rig/state → sensor model → imu/sample.

use kestrel_common::rt::mono_now_ns;
use kestrel_common::samples::{ImuSample, RigState, ServiceKind, TimingSample};
use kestrel_common::service::{Interrupt, ServiceRuntime, WAIT_SLICE};
use kestrel_common::topics::{self, wakes};
use kestrel_rig::EmulatedImu;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_common::alloc_count::CountingAllocator = kestrel_common::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    let mut rt = match ServiceRuntime::start(ServiceKind::Rig) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let outcome = run(&mut rt);
    rt.finish(outcome)
}

fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let mut imu = EmulatedImu::from_config(&rt.cfg);
    let sub = rt.bus.subscriber::<RigState>(topics::RIG_STATE, false)?;
    let out = rt.bus.publisher::<ImuSample>(topics::IMU_SAMPLE, wakes(topics::IMU_SAMPLE))?;
    rt.wait_start()?;
    loop {
        rt.inbox.wait(WAIT_SLICE)?;
        let wake = mono_now_ns();
        while let Some(s) = sub.try_recv()? {
            let c0 = mono_now_ns();
            let reading = imu.step(&s);
            let c1 = mono_now_ns();
            let t_pub = out.send(reading)?;
            rt.cycles += 1;
            rt.publish_timing(TimingSample {
                header: s.header,
                intended_ns: s.header.pub_mono_ns,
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
