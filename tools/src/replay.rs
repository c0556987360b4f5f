//! `kestrel replay LOG [--config NEW.toml]`: a recorded flight's controller inputs
//! (nav/position, imu/sample) fed, in one process, through today's position and
//! attitude tasks — the same `PositionTask` and `AttitudeTask` the services run,
//! wired as `kestrel sim` wires them, with the same input checks and the same
//! injected faults, the log standing in for the plant and the rig — and their outputs
//! compared with the logged ctrl/attitude_setpoint and ctrl/actuator, field by
//! field, bit for bit. In the spirit of copper-rs's resim: how a control change is
//! tested against a real flight before it flies.
//!
//! It is open loop: the plant's response is the logged one, so with new gains it
//! shows where the new controller would first have commanded something else and by
//! how much, not the flight it would have flown. What it cannot replay is a decision
//! a realtime run took on the clock (an output the attitude loop sent on a timeout
//! because an input was late); those ticks are counted apart (`only_in_log`).
//! `kestrel arm` / `disarm` requests are replayed where they arrived, between the
//! IMU samples published before and after them.

use kestrel_attitude::task::AttitudeTask;
use kestrel_common::config::Config;
use kestrel_common::samples::{ActuatorCommand, ArmRequest, AttitudeSetpoint, HasStatus, ImuSample, LogSample, NavPosition, ServiceKind};
use kestrel_common::topology;
use kestrel_flightlog::{decode, read_log};
use kestrel_position::task::PositionTask;
use kestrel_runtime::local::LocalBus;
use crate::sim::wire;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The named numbers of a sample, for a field-by-field comparison: its float fields
/// as the sample's declaration names them (`thrust_n`, `eta_d_rad[0]`, …).
fn fields<T: LogSample>(s: &T) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    s.floats(&mut |name, xs| {
        if xs.len() == 1 {
            out.push((name.to_string(), xs[0]));
        } else {
            out.extend(xs.iter().enumerate().map(|(i, x)| (format!("{name}[{i}]"), *x)));
        }
    });
    out
}

/// Where one output first differs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Divergence {
    pub tick: u64,
    pub t_s: f64,
    /// The first differing field ("status" or "stamp_ns" when those differ).
    pub field: String,
    pub logged: f64,
    pub replayed: f64,
}

/// One output topic, compared.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct OutputComparison {
    pub topic: &'static str,
    /// Ticks with both a logged and a replayed sample.
    pub compared: u64,
    /// Of those, identical bit for bit (every field, the status word, seq and stamp).
    pub identical: u64,
    pub only_in_log: u64,
    pub only_in_replay: u64,
    pub first_divergence: Option<Divergence>,
    /// The largest |replayed − logged| over every field and tick, with where.
    pub max_abs_diff: f64,
    pub max_diff_field: Option<String>,
    pub max_diff_tick: Option<u64>,
}

impl OutputComparison {
    pub fn bit_exact(&self) -> bool {
        self.compared > 0 && self.identical == self.compared && self.only_in_replay == 0
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub scenario: String,
    /// "embedded" (the log's own scenario) or the file of `--config`.
    pub config: String,
    pub outputs: Vec<OutputComparison>,
}

impl ReplayReport {
    /// Every output reproduced bit for bit.
    pub fn bit_exact(&self) -> bool {
        self.outputs.iter().all(|o| o.bit_exact() && o.only_in_log == 0)
    }

    /// The lines `kestrel replay` prints.
    pub fn render(&self) -> String {
        let mut s = format!("replay: scenario `{}`, config {}\n", self.scenario, self.config);
        for o in &self.outputs {
            s += &format!("  {:<24} {} ticks compared, {} identical", o.topic, o.compared, o.identical);
            if o.only_in_log > 0 {
                s += &format!(", {} only in the log (sent on a timeout)", o.only_in_log);
            }
            if o.only_in_replay > 0 {
                s += &format!(", {} only in the replay", o.only_in_replay);
            }
            s += "\n";
            if let Some(d) = &o.first_divergence {
                s += &format!(
                    "    first diverges at tick {} (t = {:.3} s): {} logged {} → replayed {}\n",
                    d.tick, d.t_s, d.field, d.logged, d.replayed
                );
                if let (Some(f), Some(k)) = (&o.max_diff_field, o.max_diff_tick) {
                    s += &format!("    max |Δ| {} in {} at tick {}\n", readable(o.max_abs_diff), f, k);
                }
            }
        }
        if self.bit_exact() {
            s += "replay: every logged ctrl/* sample reproduced bit for bit\n";
        }
        s
    }
}

/// A difference for a person: fixed point when moderate, scientific otherwise.
fn readable(x: f64) -> String {
    if (1e-3..1e6).contains(&x.abs()) { format!("{x:.6}") } else { format!("{x:.3e}") }
}

/// Compare logged against replayed samples, by tick.
pub fn compare<T: LogSample + HasStatus>(topic: &'static str, dt_s: f64, logged: &BTreeMap<u64, T>, replayed: &BTreeMap<u64, T>) -> OutputComparison {
    let mut c = OutputComparison {
        topic,
        compared: 0,
        identical: 0,
        only_in_log: logged.keys().filter(|k| !replayed.contains_key(k)).count() as u64,
        only_in_replay: replayed.keys().filter(|k| !logged.contains_key(k)).count() as u64,
        first_divergence: None,
        max_abs_diff: 0.0,
        max_diff_field: None,
        max_diff_tick: None,
    };
    for (k, l) in logged {
        let Some(r) = replayed.get(k) else { continue };
        c.compared += 1;
        let mut first: Option<(String, f64, f64)> = None;
        if l.status() != r.status() {
            first = Some(("status".into(), l.status() as f64, r.status() as f64));
        }
        if l.header().stamp_ns != r.header().stamp_ns {
            first = first.or(Some(("stamp_ns".into(), l.header().stamp_ns as f64, r.header().stamp_ns as f64)));
        }
        for ((name, a), (_, b)) in fields(l).into_iter().zip(fields(r)) {
            if a.to_bits() != b.to_bits() {
                let d = if a.is_nan() && b.is_nan() { 0.0 } else { (a - b).abs() };
                if d > c.max_abs_diff || d.is_nan() && !c.max_abs_diff.is_nan() {
                    c.max_abs_diff = d;
                    c.max_diff_field = Some(name.clone());
                    c.max_diff_tick = Some(*k);
                }
                if first.is_none() {
                    first = Some((name, a, b));
                }
            }
        }
        match first {
            None => c.identical += 1,
            Some((field, logged, replayed)) => {
                if c.first_divergence.is_none() {
                    c.first_divergence = Some(Divergence { tick: *k, t_s: *k as f64 * dt_s, field, logged, replayed });
                    if c.max_diff_field.is_none() {
                        c.max_diff_field = c.first_divergence.as_ref().map(|d| d.field.clone());
                        c.max_diff_tick = Some(*k);
                    }
                }
            }
        }
    }
    c
}

/// Why a log cannot be replayed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ReplayError {
    /// The file would not read, or is no Kestrel log (the message names the file).
    Log(String),
    /// A log without the controller inputs.
    NothingToReplay { log: String },
}

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReplayError::Log(m) => f.write_str(m),
            ReplayError::NothingToReplay { log } => write!(f, "{log}: the log holds no nav/position or imu/sample to replay"),
        }
    }
}

impl std::error::Error for ReplayError {}

/// The controller inputs and outputs of a log, in the order they were published.
#[derive(Default)]
pub struct LoggedChain {
    pub nav: Vec<NavPosition>,
    pub imu: Vec<ImuSample>,
    /// `kestrel arm` / `disarm` requests, in the order they were sent.
    pub arm: Vec<ArmRequest>,
    pub setpoint: BTreeMap<u64, AttitudeSetpoint>,
    pub actuator: BTreeMap<u64, ActuatorCommand>,
}

impl LoggedChain {
    pub fn read(bytes: &[u8]) -> Result<Self, kestrel_flightlog::LogError> {
        let mut c = LoggedChain::default();
        read_log(bytes, |m| match m.topic {
            t if t == topology::NAV_POSITION.name => c.nav.extend(decode::<NavPosition>(m)),
            t if t == topology::IMU_SAMPLE.name => c.imu.extend(decode::<ImuSample>(m)),
            t if t == topology::ARM_REQUEST.name => c.arm.extend(decode::<ArmRequest>(m)),
            t if t == topology::ATTITUDE_SETPOINT.name => {
                if let Some(s) = decode::<AttitudeSetpoint>(m) {
                    c.setpoint.insert(s.header.seq, s);
                }
            }
            t if t == topology::ACTUATOR.name => {
                if let Some(s) = decode::<ActuatorCommand>(m) {
                    c.actuator.insert(s.header.seq, s);
                }
            }
            _ => {}
        })?;
        Ok(c)
    }
}

/// Replay a log's chain through the tasks built from `cfg`, each wired as
/// `kestrel sim` wires it (`kestrel_runtime::task::Wired`: the same input checks, fault injection and
/// rejected-input flags as in `kestrel up`), with the log standing in for the
/// services it replays: the plant's nav/position, the rig's imu/sample and
/// `kestrel arm`'s requests are published from it, one sample at a time, each handed
/// over before the next is sent.
pub fn replay_chain(cfg: &Config, chain: &LoggedChain) -> (BTreeMap<u64, AttitudeSetpoint>, BTreeMap<u64, ActuatorCommand>) {
    // The position loop first, on a bus of its own: every setpoint it sends, in order.
    let bus = LocalBus::new();
    let (nav, sent_setpoints) = (bus.publisher(topology::NAV_POSITION), bus.subscriber(topology::ATTITUDE_SETPOINT));
    let mut position = wire(&bus, ServiceKind::Position, cfg, PositionTask::from_config(cfg));
    position.start();
    let mut setpoints: Vec<AttitudeSetpoint> = Vec::with_capacity(chain.nav.len());
    for n in &chain.nav {
        nav.send(*n);
        position.drain();
        setpoints.extend(std::iter::from_fn(|| sent_setpoints.try_recv()));
    }
    // Then the attitude loop, its inputs sent in the order they arrived: by the tick
    // each one is sent at (a sample sent again keeps its old seq, but goes out a tick
    // after the one before it).
    let bus = LocalBus::new();
    let (imu, setpoint, arm) = (bus.publisher(topology::IMU_SAMPLE), bus.publisher(topology::ATTITUDE_SETPOINT), bus.publisher(topology::ARM_REQUEST));
    let sent_actuators = bus.subscriber(topology::ACTUATOR);
    let motors = kestrel_attitude::motors::MotorStage::emulated(cfg).expect("a loaded config has a valid motor curve");
    let mut attitude = wire(&bus, ServiceKind::Attitude, cfg, AttitudeTask::from_config(cfg, motors));
    attitude.start();
    let arrival = |seqs: &mut dyn Iterator<Item = u64>| -> Vec<u64> {
        let mut last: Option<u64> = None;
        seqs.map(|s| {
            let k = last.map_or(s, |l| s.max(l + 1));
            last = Some(k);
            k
        })
        .collect()
    };
    let imu_at = arrival(&mut chain.imu.iter().map(|s| s.header.seq));
    let sp_at = arrival(&mut setpoints.iter().map(|s| s.header.seq));
    let mut actuators = BTreeMap::new();
    let (mut i, mut j, mut a) = (0, 0, 0);
    while i < chain.imu.len() || j < setpoints.len() {
        // An arming request reached the loop between the IMU samples published
        // before it and those after (by the publish clock).
        while a < chain.arm.len() && chain.imu.get(i).is_none_or(|s| chain.arm[a].header.pub_mono_ns < s.header.pub_mono_ns) {
            arm.send(chain.arm[a]);
            a += 1;
            attitude.drain();
        }
        // The rig's sample of a tick before the setpoint of the same tick: the order
        // the services publish in does not change a pairing, only which one completes it.
        if j >= setpoints.len() || (i < chain.imu.len() && imu_at[i] <= sp_at[j]) {
            imu.send(chain.imu[i]);
            i += 1;
        } else {
            setpoint.send(setpoints[j]);
            j += 1;
        }
        attitude.drain();
        actuators.extend(std::iter::from_fn(|| sent_actuators.try_recv()).map(|a| (a.header.seq, a)));
    }
    let setpoints = setpoints.into_iter().map(|s| (s.header.seq, s)).collect();
    (setpoints, actuators)
}

/// `kestrel replay`: the log's chain through the tasks of `config` (already loaded,
/// with the name to report it by), or of the scenario the log embeds when None.
pub fn replay(log: &Path, config: Option<(Config, String)>) -> Result<ReplayReport, ReplayError> {
    let in_log = |e: &dyn std::fmt::Display| ReplayError::Log(format!("{}: {e}", log.display()));
    let bytes = std::fs::read(log).map_err(|e| in_log(&e))?;
    let metadata = kestrel_flightlog::read_metadata(&bytes).map_err(|e| in_log(&e))?;
    let embedded = kestrel_flightlog::embedded_config(log, &metadata).map_err(|e| ReplayError::Log(e.to_string()))?;
    let chain = LoggedChain::read(&bytes).map_err(|e| in_log(&e))?;
    if chain.nav.is_empty() || chain.imu.is_empty() {
        return Err(ReplayError::NothingToReplay { log: log.display().to_string() });
    }
    let scenario = embedded.scenario.clone();
    let (cfg, name) = config.unwrap_or((embedded, "embedded (the log's own)".to_string()));
    let (sp, act) = replay_chain(&cfg, &chain);
    let dt = cfg.run.dt_s;
    Ok(ReplayReport {
        scenario,
        config: name,
        outputs: vec![
            compare(topology::ATTITUDE_SETPOINT.name, dt, &chain.setpoint, &sp),
            compare(topology::ACTUATOR.name, dt, &chain.actuator, &act),
        ],
    })
}
