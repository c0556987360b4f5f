//! `kestrel budget LOG`: a timing budget from a flight log — fixed-priority
//! response-time analysis per CPU, and the state → actuator chain bound against the
//! tick.
//!
//! For each real-time service the log gives its cycles (`diag/timing/<service>`):
//! * C, its execution demand per tick: its largest compute time (the step) plus the
//!   p99.9 of the rest of its cycle (wake → publish less the step: reading inputs,
//!   publishing). `--quantile Q` takes the Q-quantile instead of the max. The rest includes whatever preempted it on a shared CPU, so the
//!   analysis counts some interference twice: pessimistic, never optimistic.
//! * J, its release jitter: the largest wake-up latency (wake − intended: the tick
//!   deadline for the plant, the input's publish time for the others, so it holds
//!   the IPC hop).
//!
//! Each CPU's SCHED_FIFO services are analysed with the classic recurrence
//! R = C + Σ_{j ∈ hp} ⌈(R + J_j) / T_j⌉ C_j (Joseph & Pandya; Audsley et al. with
//! jitter), all at the tick's period T and deadline D = T. Services of equal
//! priority on one CPU (FIFO order) are counted as interfering with each other. The
//! chain bound is max(J_rig + R_rig, J_position + R_position) + J_attitude +
//! R_attitude: the controllers start when the plant publishes the state, the
//! attitude loop when both of its inputs are in.

use kestrel_common::config::Config;
use kestrel_common::samples::{ServiceKind, TimingSample};
use serde::Serialize;
use std::collections::HashMap;

/// One fixed-priority task of the analysis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RtTask {
    pub name: String,
    pub cpu: usize,
    /// SCHED_FIFO priority: higher runs first.
    pub priority: i32,
    pub c_ns: u64,
    pub t_ns: u64,
    pub d_ns: u64,
    pub j_ns: u64,
}

/// The worst-case response time of each task (None: it does not converge within its
/// deadline, i.e. it can miss), in the order given.
pub fn response_times(tasks: &[RtTask]) -> Vec<Option<u64>> {
    tasks
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let hp: Vec<&RtTask> = tasks
                .iter()
                .enumerate()
                .filter(|(j, o)| *j != i && o.cpu == t.cpu && o.priority >= t.priority)
                .map(|(_, o)| o)
                .collect();
            let mut r = t.c_ns;
            loop {
                let next = t.c_ns + hp.iter().map(|o| (r + o.j_ns).div_ceil(o.t_ns.max(1)) * o.c_ns).sum::<u64>();
                if next > t.d_ns {
                    return None;
                }
                if next == r {
                    return Some(r);
                }
                r = next;
            }
        })
        .collect()
}

#[derive(Debug, Clone, Serialize)]
pub struct ServiceBudget {
    #[serde(flatten)]
    pub task: RtTask,
    pub compute_max_ns: u64,
    pub cycles: usize,
    /// Worst-case response time; None when it can exceed its deadline.
    pub response_ns: Option<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Budget {
    /// Which quantile of the measurements stood for the worst case (1: the max).
    pub quantile: f64,
    pub services: Vec<ServiceBudget>,
    /// max(J + R) of rig and position, plus J + R of attitude; None if one diverges.
    pub chain_bound_ns: Option<u64>,
    pub deadline_ns: u64,
    /// Deadline − bound (negative: the chain can miss the tick).
    pub margin_ns: Option<i64>,
    /// The measured largest state → actuator time in the log, for comparison.
    pub e2e_max_measured_ns: u64,
    /// What to move or speed up, when the margin is negative.
    pub advice: Option<String>,
}

const CHAIN: [ServiceKind; 4] = [ServiceKind::Plant, ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude];

/// The budget of a flight: the scenario it flew (CPUs, priorities, the tick) and its
/// timing samples per `diag/timing/<service>`.
/// The q-quantile of `v` (q = 1: the max), 0 when empty.
fn quantile(mut v: Vec<u64>, q: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    v.sort_unstable();
    let i = ((v.len() as f64 * q).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// Why a log has no budget to give.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BudgetError {
    /// A task of the chain left no timing samples in the log.
    NoTiming { topic: &'static str },
    /// A task of the chain ran at normal priority.
    NoPriority { service: &'static str },
}

impl std::fmt::Display for BudgetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BudgetError::NoTiming { topic } => write!(f, "the log has no {topic}"),
            BudgetError::NoPriority { service } => {
                write!(f, "{service} runs at normal priority in this scenario: a response-time analysis needs SCHED_FIFO priorities ([sched])")
            }
        }
    }
}

impl std::error::Error for BudgetError {}

/// `quantile`: which of the measured compute times and release jitters stand for
/// the worst case — 1.0, the max (a hard budget), or e.g. 0.999 (what the flight
/// needs 999 ticks in 1000, on a machine whose rare spikes are not the control
/// loop's).
pub fn budget(cfg: &Config, timing: &HashMap<String, Vec<TimingSample>>, quantile_q: f64) -> Result<Budget, BudgetError> {
    let t_ns = cfg.dt_ns();
    let mut tasks = Vec::new();
    let mut extra = Vec::new();
    for k in CHAIN {
        let topic = kestrel_common::topology::timing(k).name;
        let samples = timing.get(topic).filter(|v| !v.is_empty()).ok_or(BudgetError::NoTiming { topic })?;
        let prio = cfg.sched.of(k).priority.ok_or(BudgetError::NoPriority { service: k.name() })?;
        let cpu = kestrel_runtime::service::cpu_of(k, cfg).unwrap_or_else(|| kestrel_runtime::service::auto_cpu_of(k));
        let compute_max = quantile(samples.iter().map(|s| s.compute_ns).collect(), quantile_q);
        let io: Vec<u64> = samples
            .iter()
            .filter(|s| s.publish_ns >= s.wake_ns)
            .map(|s| (s.publish_ns - s.wake_ns).saturating_sub(s.compute_ns))
            .collect();
        let c = compute_max + quantile(io, quantile_q.min(0.999));
        let j = quantile(samples.iter().filter(|s| s.intended_ns > 0).map(|s| s.wake_ns.saturating_sub(s.intended_ns)).collect(), quantile_q);
        tasks.push(RtTask { name: k.name().into(), cpu, priority: prio, c_ns: c, t_ns, d_ns: t_ns, j_ns: j });
        extra.push((compute_max, samples.len()));
    }
    let r = response_times(&tasks);
    let e2e_max = timing
        .get(kestrel_common::topology::timing(ServiceKind::Plant).name)
        .map_or(0, |v| v.iter().map(|s| s.e2e_ns).fold(0, u64::max));
    let at = |k: ServiceKind| CHAIN.iter().position(|c| *c == k).expect("in the chain");
    let jr = |k: ServiceKind| r[at(k)].map(|r| r + tasks[at(k)].j_ns);
    let chain = match (jr(ServiceKind::Rig), jr(ServiceKind::Position), jr(ServiceKind::Attitude)) {
        (Some(a), Some(b), Some(c)) => Some(a.max(b) + c),
        _ => None,
    };
    let margin = chain.map(|c| t_ns as i64 - c as i64);
    let advice = match (margin, chain) {
        (Some(m), _) if m >= 0 => None,
        _ => {
            // The biggest contributor on the critical path: the largest J + R (a
            // diverging one first).
            let worst = [ServiceKind::Rig, ServiceKind::Position, ServiceKind::Attitude]
                .into_iter()
                .max_by_key(|k| jr(*k).unwrap_or(u64::MAX))
                .expect("three services");
            let t = &tasks[at(worst)];
            let shared: Vec<&str> = tasks.iter().filter(|o| o.cpu == t.cpu && o.name != t.name).map(|o| o.name.as_str()).collect();
            Some(format!(
                "{} contributes most (C {:.0} µs, J {:.0} µs on CPU {} with {}): move it to a CPU of its own, or make its cycle shorter",
                t.name,
                t.c_ns as f64 * 1e-3,
                t.j_ns as f64 * 1e-3,
                t.cpu,
                if shared.is_empty() { "nothing else".to_string() } else { shared.join(", ") }
            ))
        }
    };
    let services = tasks
        .into_iter()
        .zip(r)
        .zip(extra)
        .map(|((task, response_ns), (compute_max_ns, cycles))| ServiceBudget { task, compute_max_ns, cycles, response_ns })
        .collect();
    Ok(Budget { quantile: quantile_q, services, chain_bound_ns: chain, deadline_ns: t_ns, margin_ns: margin, e2e_max_measured_ns: e2e_max, advice })
}

pub fn human(b: &Budget) -> String {
    let us = |ns: u64| ns as f64 * 1e-3;
    let q = if b.quantile >= 1.0 { "max".to_string() } else { format!("p{}", b.quantile * 100.0) };
    let mut s = format!(
        "timing budget (fixed-priority response-time analysis per CPU, period = deadline = the tick; C and J at their {q})\n  service     cpu  prio   cycles  compute {q:<4}  C (+ I/O)         J (release)   R (worst case)   R ≤ D\n",
    );
    for v in &b.services {
        let t = &v.task;
        let r = v.response_ns.map_or("> D".to_string(), |r| format!("{:.1} µs", us(r)));
        s += &format!(
            "  {:<10} {:>4} {:>5} {:>8} {:>10.1} µs {:>14.1} µs {:>10.1} µs {:>16} {:>7}\n",
            t.name,
            t.cpu,
            t.priority,
            v.cycles,
            us(v.compute_max_ns),
            us(t.c_ns),
            us(t.j_ns),
            r,
            if v.response_ns.is_some() { "yes" } else { "NO" }
        );
    }
    match (b.chain_bound_ns, b.margin_ns) {
        (Some(c), Some(m)) => {
            s += &format!(
                "state → actuator chain bound: {:.1} µs against the {:.0} µs deadline: margin {:.1} µs ({})\n",
                us(c),
                us(b.deadline_ns),
                m as f64 * 1e-3,
                if m >= 0 { "the chain meets its deadline" } else { "the chain CAN MISS its deadline" }
            );
        }
        _ => s += "state → actuator chain bound: none (a service on the chain can exceed its deadline)\n",
    }
    s += &format!("measured in the log: state → actuator max {:.1} µs\n", us(b.e2e_max_measured_ns));
    if let Some(a) = &b.advice {
        s += &format!("advice: {a}\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(name: &str, prio: i32, c: u64, t: u64) -> RtTask {
        RtTask { name: name.into(), cpu: 0, priority: prio, c_ns: c, t_ns: t, d_ns: t, j_ns: 0 }
    }

    #[test]
    fn the_textbook_task_set_gets_its_known_response_times() {
        // Burns & Wellings, "Real-Time Systems and Programming Languages", the
        // response-time example: (C, T) = (3, 7), (3, 12), (5, 20), rate-monotonic:
        // R = 3, 6, 20.
        let set = [task("a", 3, 3, 7), task("b", 2, 3, 12), task("c", 1, 5, 20)];
        assert_eq!(response_times(&set), [Some(3), Some(6), Some(20)]);
        // One unit more for the lowest: it misses (R would be 26 > 20).
        let set = [task("a", 3, 3, 7), task("b", 2, 3, 12), task("c", 1, 6, 20)];
        assert_eq!(response_times(&set)[2], None);
    }

    #[test]
    fn other_cpus_do_not_interfere_and_jitter_adds_releases() {
        let mut set = [task("a", 3, 3, 7), task("b", 2, 3, 12), task("c", 1, 5, 20)];
        set[0].cpu = 1;
        assert_eq!(response_times(&set), [Some(3), Some(3), Some(8)]);
        // Jitter on the high-priority task: R_c = 5 + ⌈(R + 5)/7⌉·3 → 5, 11, 14, 14
        // (three releases of a in c's window, against two without jitter: R = 11).
        let mut set = [task("a", 3, 3, 7), task("c", 1, 5, 20)];
        assert_eq!(response_times(&set)[1], Some(11));
        set[0].j_ns = 5;
        assert_eq!(response_times(&set)[1], Some(14));
    }

    #[test]
    fn equal_priorities_on_one_cpu_interfere_both_ways() {
        let set = [task("rig", 76, 100, 2000), task("position", 76, 150, 2000)];
        assert_eq!(response_times(&set), [Some(250), Some(250)]);
    }
}
