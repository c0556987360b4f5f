//! The attitude service: imu/sample[k] + ctrl/attitude_setpoint[k] → command filter,
//! RISE (or PD), mixer → ctrl/actuator[k]. The two inputs are paired by tick: an
//! actuator is computed only from the IMU reading and the setpoint of the same k.

use kestrel_attitude::AttitudeLoop;
use kestrel_runtime::rt::mono_now_ns;
use kestrel_common::samples::{ActuatorCommand, AttitudeSetpoint, ImuSample, ServiceKind, TimingSample};
use kestrel_runtime::service::{Interrupt, ServiceRuntime, WAIT_SLICE};
use kestrel_common::topics::{self, wakes};
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Attitude, run)
}

fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let mut law = AttitudeLoop::from_config(&rt.cfg);
    let imu_sub = rt.bus.subscriber::<ImuSample>(topics::IMU_SAMPLE, false)?;
    let sp_sub = rt.bus.subscriber::<AttitudeSetpoint>(topics::ATTITUDE_SETPOINT, false)?;
    let out = rt.bus.publisher::<ActuatorCommand>(topics::ACTUATOR, wakes(topics::ACTUATOR))?;
    let (mut imu, mut sp): (Option<ImuSample>, Option<AttitudeSetpoint>) = (None, None);
    let mut next_k = 0u64;
    rt.wait_start()?;
    loop {
        rt.inbox.wait(WAIT_SLICE)?;
        let wake = mono_now_ns();
        loop {
            // Keep the newest of each input; pair them when their ticks agree.
            let mut fresh = false;
            if let Some(s) = imu_sub.try_recv()? {
                imu = Some(s);
                fresh = true;
            }
            if let Some(s) = sp_sub.try_recv()? {
                sp = Some(s);
                fresh = true;
            }
            if let (Some(i), Some(s)) = (imu, sp) {
                let k = i.header.seq;
                if k == s.header.seq && k >= next_k {
                    let c0 = mono_now_ns();
                    let cmd = law.step(&i, &s);
                    let c1 = mono_now_ns();
                    let t_pub = out.send(cmd)?;
                    next_k = k + 1;
                    rt.cycles += 1;
                    rt.publish_timing(TimingSample {
                        header: i.header,
                        intended_ns: i.header.pub_mono_ns.max(s.header.pub_mono_ns),
                        wake_ns: wake,
                        compute_ns: c1 - c0,
                        publish_ns: t_pub,
                        ..Default::default()
                    });
                }
            }
            if !fresh {
                break;
            }
        }
        rt.tick_status(wake);
        rt.check_stop()?;
    }
}
