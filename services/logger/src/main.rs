//! The logger service: subscribes to every data and timing topic with deep buffers,
//! checks each topic's sequence numbers, computes the run metrics from the samples it
//! saw, and (with `--log`) records everything to one MCAP file. It drains its
//! buffers every few ms (batching, as recorders do), so no real-time publisher is
//! ever woken for it. Lockstep: the publishers' backpressure makes it lossless.
//! Realtime: buffers overflow rather than block, and every lost sample shows as a
//! sequence gap — in the run JSON and in the log's metadata.

use kestrel_runtime::ipc::Sub;
use kestrel_common::metrics::Metrics;
use kestrel_runtime::rt::mono_now_ns;
use kestrel_common::samples::*;
use kestrel_runtime::service::{Interrupt, ServiceRuntime};
use kestrel_common::topics;
use kestrel_flightlog::McapRecorder;
use kestrel_logger::SeqTracker;
use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::Duration;

#[global_allocator]
static ALLOC: kestrel_runtime::alloc_count::CountingAllocator = kestrel_runtime::alloc_count::CountingAllocator;

const DRAIN_PERIOD: Duration = Duration::from_millis(5);
/// A chunk reaches the disk at least this often: a killed logger loses about this much.
const FLUSH_PERIOD_NS: u64 = 1_000_000_000;
/// Ticks in flight between the three samples a metric needs.
const SLOTS: usize = 256;
/// Samples taken from one topic per drain round (well under SLOTS).
const BATCH: usize = 32;

fn main() -> ExitCode {
    ServiceRuntime::main(ServiceKind::Logger, run)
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
    log: Option<McapRecorder>,
    channels: Vec<u16>,
    log_error: Option<String>,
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

    fn log<T: LogSample>(&mut self, topic: usize, s: &T) {
        if let Some(l) = &mut self.log {
            if let Err(e) = l.record(self.channels[topic], s, mono_now_ns()) {
                // A full disk must not stop the run: stop logging, say why at the end.
                self.log_error = Some(e.to_string());
                self.log = None;
            }
        }
    }
}

/// Up to BATCH samples of one topic: account, log, hand to `on`.
fn take<T: LogSample + kestrel_runtime::ipc::ZeroCopySend + core::fmt::Debug>(
    sub: &Sub<T>,
    topic: usize,
    rec: &mut Recorder,
    mut on: impl FnMut(&mut Recorder, &T),
) -> Result<u64, Interrupt> {
    let mut n = 0;
    while n < BATCH as u64 {
        let Some(s) = sub.try_recv()? else { break };
        rec.see(topic, s.header().seq);
        rec.log(topic, &s);
        on(rec, &s);
        n += 1;
    }
    Ok(n)
}

fn run(rt: &mut ServiceRuntime) -> Result<(), Interrupt> {
    let bus = &rt.bus;
    let rig = bus.subscriber::<RigState>(topics::RIG_STATE, true)?;
    let nav = bus.subscriber::<NavPosition>(topics::NAV_POSITION, true)?;
    let truth = bus.subscriber::<PlantTruth>(topics::PLANT_TRUTH, true)?;
    let imu = bus.subscriber::<ImuSample>(topics::IMU_SAMPLE, true)?;
    let sp = bus.subscriber::<AttitudeSetpoint>(topics::ATTITUDE_SETPOINT, true)?;
    let act = bus.subscriber::<ActuatorCommand>(topics::ACTUATOR, true)?;
    const TIMED: [ServiceKind; 4] = [ServiceKind::Plant, ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude];
    const TIMING_TOPICS: [&str; 4] = ["diag/timing/plant", "diag/timing/rig", "diag/timing/position", "diag/timing/attitude"];
    let mut timing = Vec::new();
    for (s, t) in TIMED.iter().zip(TIMING_TOPICS) {
        debug_assert_eq!(t, topics::timing_topic(s.name()));
        timing.push(bus.subscriber::<TimingSample>(t, true)?);
    }
    let mut names: Vec<String> = topics::DATA_TOPICS.iter().map(|s| s.to_string()).collect();
    names.extend(TIMING_TOPICS.iter().map(|s| s.to_string()));

    let mut log = None;
    let mut channels = Vec::new();
    if let Some(path) = rt.args.log.clone() {
        let mut l = McapRecorder::create(&path).map_err(|e| Interrupt::Ipc(kestrel_runtime::ipc::IpcError(e.0)))?;
        let err = |e: kestrel_flightlog::LogError| Interrupt::Ipc(kestrel_runtime::ipc::IpcError(e.0));
        channels.push(l.channel::<RigState>(topics::RIG_STATE).map_err(err)?);
        channels.push(l.channel::<NavPosition>(topics::NAV_POSITION).map_err(err)?);
        channels.push(l.channel::<PlantTruth>(topics::PLANT_TRUTH).map_err(err)?);
        channels.push(l.channel::<ImuSample>(topics::IMU_SAMPLE).map_err(err)?);
        channels.push(l.channel::<AttitudeSetpoint>(topics::ATTITUDE_SETPOINT).map_err(err)?);
        channels.push(l.channel::<ActuatorCommand>(topics::ACTUATOR).map_err(err)?);
        for t in TIMING_TOPICS {
            channels.push(l.channel::<TimingSample>(t).map_err(err)?);
        }
        let c = &rt.cfg;
        let run_info: BTreeMap<String, String> = [
            ("scenario", c.scenario.clone()),
            ("controller", c.controller.as_str().to_string()),
            ("mode", format!("{:?}", c.run.mode).to_lowercase()),
            ("dt_ns", c.dt_ns().to_string()),
            ("steps", c.steps().to_string()),
            ("config", rt.args.config.display().to_string()),
            ("config_toml", std::fs::read_to_string(&rt.args.config).unwrap_or_default()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        l.metadata("kestrel.run", run_info).map_err(err)?;
        l.flush().map_err(err)?;
        log = Some(l);
    }
    let mut rec = Recorder {
        trackers: vec![SeqTracker::default(); names.len()],
        names,
        metrics: Metrics::new(&rt.cfg),
        slots: vec![Slot { seq: u64::MAX, ..Default::default() }; SLOTS],
        matched: 0,
        max_seq: None,
        s_hat_final: [0.0; 3],
        log,
        channels,
        log_error: None,
    };
    rt.wait_start()?;

    // Drain round-robin, a bounded batch per topic per round, so the three samples of
    // a tick reach the matching ring together however deep the buffers got.
    let drain = |rec: &mut Recorder| -> Result<u64, Interrupt> {
        let mut total = 0;
        loop {
            let mut n = take(&rig, 0, rec, |_, _| {})?;
            n += take(&nav, 1, rec, |_, _| {})?;
            n += take(&truth, 2, rec, |r, s| {
                r.slot(s.header.seq).truth = Some(*s);
                r.try_match(s.header.seq);
            })?;
            n += take(&imu, 3, rec, |_, _| {})?;
            n += take(&sp, 4, rec, |r, s| {
                r.slot(s.header.seq).sp = Some(*s);
                r.try_match(s.header.seq);
            })?;
            n += take(&act, 5, rec, |r, s| {
                r.slot(s.header.seq).act = Some(*s);
                r.try_match(s.header.seq);
            })?;
            for (i, t) in timing.iter().enumerate() {
                n += take(t, 6 + i, rec, |_, _| {})?;
            }
            total += n;
            if n == 0 {
                return Ok(total);
            }
        }
    };

    let mut last_flush = mono_now_ns();
    let outcome = loop {
        let r = rt.inbox.wait(DRAIN_PERIOD).map_err(Interrupt::from).and_then(|_| drain(&mut rec));
        match r {
            // The logger's cycle is a recorded sample.
            Ok(n) => rt.cycles += n,
            Err(e) => break Err(e),
        }
        let now = mono_now_ns();
        if now - last_flush >= FLUSH_PERIOD_NS {
            if let Some(l) = &mut rec.log {
                if let Err(e) = l.flush() {
                    rec.log_error = Some(e.to_string());
                    rec.log = None;
                }
            }
            last_flush = now;
        }
        rt.tick_status(now);
        if let Err(e) = rt.check_stop() {
            break Err(e);
        }
    };
    rt.steady_allocs.freeze(rt.cycles);
    // Stopped: take what is still buffered, then account for the tail.
    while matches!(drain(&mut rec), Ok(n) if n > 0) {}
    let mut topics_json = serde_json::Map::new();
    let mut seq_meta = BTreeMap::new();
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
        seq_meta.insert(
            rec.names[i].clone(),
            format!("received={} lost={} gaps={} out_of_order={}", t.received, t.lost, t.gaps, t.out_of_order),
        );
    }
    rt.samples_lost = lost;
    let mut log_json = serde_json::Value::Null;
    if let Some(mut l) = rec.log.take() {
        seq_meta.insert("samples_lost".into(), lost.to_string());
        let messages = l.messages();
        let done = l.metadata("kestrel.sequence", seq_meta).and_then(|_| l.finish());
        log_json = serde_json::json!({
            "path": rt.args.log.as_ref().map(|p| p.display().to_string()),
            "messages": messages,
            "error": done.err().map(|e| e.to_string()),
        });
    } else if let Some(e) = &rec.log_error {
        log_json = serde_json::json!({"error": e});
    }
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
        "log": log_json,
    }));
    match outcome {
        Err(Interrupt::Stop) => Ok(()),
        other => other,
    }
}
