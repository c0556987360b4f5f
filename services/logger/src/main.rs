//! The logger service (minimal, this issue): subscribes to every data and timing
//! topic with deep buffers, checks each topic's sequence numbers, and computes the
//! run metrics from the samples it saw. It drains its buffers every few ms (batching,
//! as recorders do), so no real-time publisher is ever woken for it. Lockstep: the
//! publishers' backpressure makes it lossless. Realtime: buffers overflow rather than
//! block, and every lost sample shows as a sequence gap.

use kestrel_common::metrics::Metrics;
use kestrel_common::samples::*;
use kestrel_common::service::{Interrupt, ServiceRuntime};
use kestrel_common::topics;
use kestrel_logger::SeqTracker;
use std::process::ExitCode;

#[global_allocator]
static ALLOC: kestrel_common::alloc_count::CountingAllocator = kestrel_common::alloc_count::CountingAllocator;
use std::time::Duration;

const DRAIN_PERIOD: Duration = Duration::from_millis(5);
/// Ticks in flight between the three samples a metric needs.
const SLOTS: usize = 256;
/// Samples taken from one topic per drain round (well under SLOTS).
const BATCH: usize = 32;

fn main() -> ExitCode {
    let mut rt = match ServiceRuntime::start(ServiceKind::Logger) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let outcome = run(&mut rt);
    rt.finish(outcome)
}

#[derive(Clone, Copy, Default)]
struct Slot {
    seq: u64,
    truth: Option<PlantTruth>,
    sp: Option<AttitudeSetpoint>,
    act: Option<ActuatorCommand>,
}

struct Recorder {
    names: Vec<String>,
    trackers: Vec<SeqTracker>,
    metrics: Metrics,
    slots: Vec<Slot>,
    matched: u64,
    max_seq: Option<u64>,
    s_hat_final: [f64; 3],
}

impl Recorder {
    fn see(&mut self, topic: usize, seq: u64) {
        self.trackers[topic].observe(seq);
        if topic < topics::DATA_TOPICS.len() {
            self.max_seq = Some(self.max_seq.map_or(seq, |m| m.max(seq)));
        }
    }

    fn slot(&mut self, seq: u64) -> &mut Slot {
        let s = &mut self.slots[(seq % SLOTS as u64) as usize];
        if s.seq != seq {
            *s = Slot { seq, ..Default::default() };
        }
        s
    }

    fn try_match(&mut self, seq: u64) {
        let s = *self.slot(seq);
        if let (Some(t), Some(sp), Some(a)) = (s.truth, s.sp, s.act) {
            self.metrics.update(&t, &sp, &a);
            self.s_hat_final = sp.s_hat;
            self.matched += 1;
            *self.slot(seq) = Slot { seq: u64::MAX, ..Default::default() };
        }
    }
}

fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let bus = &rt.bus;
    let rig = bus.subscriber::<RigState>(topics::RIG_STATE, true)?;
    let nav = bus.subscriber::<NavPosition>(topics::NAV_POSITION, true)?;
    let truth = bus.subscriber::<PlantTruth>(topics::PLANT_TRUTH, true)?;
    let imu = bus.subscriber::<ImuSample>(topics::IMU_SAMPLE, true)?;
    let sp = bus.subscriber::<AttitudeSetpoint>(topics::ATTITUDE_SETPOINT, true)?;
    let act = bus.subscriber::<ActuatorCommand>(topics::ACTUATOR, true)?;
    let timing_services = [ServiceKind::Plant, ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude];
    let mut timing = Vec::new();
    for s in timing_services {
        timing.push(bus.subscriber::<TimingSample>(&topics::timing_topic(s.name()), true)?);
    }
    let mut names: Vec<String> = topics::DATA_TOPICS.iter().map(|s| s.to_string()).collect();
    names.extend(timing_services.iter().map(|s| topics::timing_topic(s.name())));
    let mut rec = Recorder {
        trackers: vec![SeqTracker::default(); names.len()],
        names,
        metrics: Metrics::new(&rt.cfg),
        slots: vec![Slot { seq: u64::MAX, ..Default::default() }; SLOTS],
        matched: 0,
        max_seq: None,
        s_hat_final: [0.0; 3],
    };
    rt.wait_start()?;

    // Drain round-robin, a bounded batch per topic per round, so the three samples of
    // a tick reach the matching ring together however deep the buffers got.
    let drain = |rec: &mut Recorder| -> Result<u64, Interrupt> {
        let mut total = 0;
        loop {
            let mut n = 0;
            for _ in 0..BATCH {
                let Some(s) = rig.try_recv()? else { break };
                rec.see(0, s.header.seq);
                n += 1;
            }
            for _ in 0..BATCH {
                let Some(s) = nav.try_recv()? else { break };
                rec.see(1, s.header.seq);
                n += 1;
            }
            for _ in 0..BATCH {
                let Some(s) = truth.try_recv()? else { break };
                rec.see(2, s.header.seq);
                rec.slot(s.header.seq).truth = Some(s);
                rec.try_match(s.header.seq);
                n += 1;
            }
            for _ in 0..BATCH {
                let Some(s) = imu.try_recv()? else { break };
                rec.see(3, s.header.seq);
                n += 1;
            }
            for _ in 0..BATCH {
                let Some(s) = sp.try_recv()? else { break };
                rec.see(4, s.header.seq);
                rec.slot(s.header.seq).sp = Some(s);
                rec.try_match(s.header.seq);
                n += 1;
            }
            for _ in 0..BATCH {
                let Some(s) = act.try_recv()? else { break };
                rec.see(5, s.header.seq);
                rec.slot(s.header.seq).act = Some(s);
                rec.try_match(s.header.seq);
                n += 1;
            }
            for (i, t) in timing.iter().enumerate() {
                for _ in 0..BATCH {
                    let Some(s) = t.try_recv()? else { break };
                    rec.see(6 + i, s.header.seq);
                    n += 1;
                }
            }
            total += n;
            if n == 0 {
                return Ok(total);
            }
        }
    };

    let outcome = loop {
        let r = rt.inbox.wait(DRAIN_PERIOD).map_err(Interrupt::from).and_then(|_| drain(&mut rec));
        match r {
            // The logger's cycle is a recorded sample.
            Ok(n) => rt.cycles += n,
            Err(e) => break Err(e),
        }
        rt.tick_status(kestrel_common::rt::mono_now_ns());
        if let Err(e) = rt.check_stop() {
            break Err(e);
        }
    };
    // Stopped: take what is still buffered, then account for the tail.
    while matches!(drain(&mut rec), Ok(n) if n > 0) {}
    let mut topics_json = serde_json::Map::new();
    let mut lost = 0;
    for (i, t) in rec.trackers.iter_mut().enumerate() {
        // A data topic that stopped short of the newest tick any topic reached lost
        // its tail.
        if i < topics::DATA_TOPICS.len() {
            if let Some(m) = rec.max_seq {
                t.finish(m);
            }
            lost += t.lost;
        }
        topics_json.insert(
            rec.names[i].clone(),
            serde_json::json!({"received": t.received, "lost": t.lost, "gaps": t.gaps, "out_of_order": t.out_of_order}),
        );
    }
    rt.samples_lost = lost;
    let e = rec.metrics.errors();
    rt.write_result(&serde_json::json!({
        "topics": topics_json,
        "samples_lost": lost,
        "ticks_matched": rec.matched,
        "last_seq": rec.max_seq,
        "s_hat_final": rec.s_hat_final,
        "finite": rec.metrics.finite(),
        "errors": e,
        "case3": rec.metrics.case3(),
    }));
    match outcome {
        Err(Interrupt::Stop) => Ok(()),
        other => other,
    }
}
