//! `[sched]`: per-service CPU, priority and memory locking for `kestrel up`.

use super::validate::Validator;
use crate::samples::ServiceKind;
use serde::{Deserialize, Serialize};

/// A CPU: an index, or "auto" (the runtime's rule for few cores, which leaves CPU 0
/// to the OS when there are two or more and spreads the services over the rest).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CpuSel {
    /// This CPU.
    Index(usize),
    /// "auto" (validation rejects any other name).
    Name(String),
}

impl Default for CpuSel {
    fn default() -> Self {
        CpuSel::Name("auto".into())
    }
}

/// `sched.cpu_dma_latency_us`: the PM QoS request a realtime flight holds, in µs, or
/// "auto" (0 on bare metal, none under a hypervisor) or "off" (validation rejects any
/// other name).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CpuDmaLatency {
    /// Hold /dev/cpu_dma_latency at this many µs while the flight runs.
    Us(u32),
    /// "auto" or "off".
    Name(String),
}

impl Default for CpuDmaLatency {
    fn default() -> Self {
        CpuDmaLatency::Name("auto".into())
    }
}

impl CpuDmaLatency {
    /// The request to hold on this machine, if any: "auto" is 0 on bare metal and none
    /// under a hypervisor. A virtual CPU that polls when idle never gives its time
    /// back, and the host then takes the whole VM away now and then: on this project's
    /// 2-CPU VM, 0–5 late ticks in 3000 held against none without, for half the p50
    /// latency (docs/design.md §3.6).
    pub fn held_us(&self) -> Option<u32> {
        match self {
            CpuDmaLatency::Us(us) => Some(*us),
            CpuDmaLatency::Name(n) if n == "auto" => (!virtualized()).then_some(0),
            CpuDmaLatency::Name(_) => None,
        }
    }
}

/// Whether this Linux runs under a hypervisor: the CPU says so (x86's `hypervisor`
/// flag in /proc/cpuinfo), or /sys/hypervisor names one (Xen).
pub fn virtualized() -> bool {
    let flagged = std::fs::read_to_string("/proc/cpuinfo")
        .is_ok_and(|t| t.lines().filter(|l| l.starts_with("flags")).any(|l| l.split_whitespace().any(|f| f == "hypervisor")));
    let named = std::fs::read_to_string("/sys/hypervisor/type").is_ok_and(|t| !t.trim().is_empty());
    flagged || named
}

/// One service's `[sched.<service>]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSched {
    /// The CPU to pin the loop thread to, or "auto": the rule's CPU for a SCHED_FIFO
    /// service, the kernel's choice for a normal one (default "auto").
    #[serde(default)]
    pub cpu: CpuSel,
    /// SCHED_FIFO priority 1..=99; absent: SCHED_OTHER (when the whole table is
    /// absent: the service's default priority).
    pub priority: Option<i32>,
}

/// Scheduling of the five services under `kestrel up`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SchedConfig {
    /// Make an OS refusal of a scheduling setting fatal (default false): a flight
    /// computer wants this; CI containers cannot grant SCHED_FIFO and want it off.
    #[serde(default)]
    pub require_rt: bool,
    /// Lock every page in memory (mlockall) so no page fault stalls a tick (default true).
    #[serde(default = "d_true")]
    pub mlockall: bool,
    /// Stack pre-touched at start so the loop never faults it in, KiB, ≤ 512 (default 256).
    #[serde(default = "d_prefault")]
    pub prefault_stack_kib: usize,
    /// Apply SCHED_FIFO in lockstep mode too (default false): a lockstep chain is never
    /// idle, so at FIFO it would starve everything else on a 2-core machine, and it is
    /// slower than the default's turn-taking (`ipc.lockstep_yield`).
    #[serde(default)]
    pub fifo_in_lockstep: bool,
    /// While a realtime flight runs, `kestrel up` holds a PM QoS request on
    /// /dev/cpu_dma_latency: no CPU enters an idle state that takes longer than this
    /// to leave (0: idle CPUs poll instead of halting, as cyclictest holds it while it
    /// measures). Default "auto": 0 on bare metal, none under a hypervisor ("off":
    /// none anywhere). A halted CPU is slow to wake: a tick's first wake-up after an
    /// idle gap, and every hop to a CPU that went idle, pays for it. Lockstep flights
    /// hold nothing (no deadline to meet).
    #[serde(default)]
    pub cpu_dma_latency_us: CpuDmaLatency,
    /// The plant, the time master (default priority 80).
    #[serde(default = "d_sched_plant")]
    pub plant: ServiceSched,
    /// The IMU/rig driver (default priority 76).
    #[serde(default = "d_sched_rig")]
    pub rig: ServiceSched,
    /// The position loop (default priority 76).
    #[serde(default = "d_sched_position")]
    pub position: ServiceSched,
    /// The attitude loop (default priority 74).
    #[serde(default = "d_sched_attitude")]
    pub attitude: ServiceSched,
    /// The logger (default SCHED_OTHER).
    #[serde(default = "d_sched_logger")]
    pub logger: ServiceSched,
}

impl Default for SchedConfig {
    fn default() -> Self {
        Self {
            require_rt: false,
            mlockall: true,
            prefault_stack_kib: d_prefault(),
            fifo_in_lockstep: false,
            cpu_dma_latency_us: CpuDmaLatency::default(),
            plant: d_sched_plant(),
            rig: d_sched_rig(),
            position: d_sched_position(),
            attitude: d_sched_attitude(),
            logger: d_sched_logger(),
        }
    }
}

impl SchedConfig {
    /// The settings of one service.
    pub fn of(&self, kind: ServiceKind) -> &ServiceSched {
        match kind {
            ServiceKind::Plant => &self.plant,
            ServiceKind::Rig => &self.rig,
            ServiceKind::Position => &self.position,
            ServiceKind::Attitude => &self.attitude,
            ServiceKind::Logger => &self.logger,
        }
    }

    pub(super) fn validate(&self, v: &mut Validator) {
        for kind in ServiceKind::ALL {
            self.of(kind).validate(v, &format!("sched.{}", kind.name()));
            // With require_rt a CPU this machine does not have is bad input, found before
            // anything starts (without it, the service warns at start and runs unpinned).
            if let (true, CpuSel::Index(i)) = (self.require_rt, &self.of(kind).cpu) {
                let online = online_cpus();
                v.check(&format!("sched.{}.cpu", kind.name()), online.contains(i),
                    &format!("CPU {i} is not online here (online: {}) and sched.require_rt = true", cpu_list(&online)));
            }
        }
        v.check("sched.prefault_stack_kib", self.prefault_stack_kib <= 512, "must be ≤ 512");
        match &self.cpu_dma_latency_us {
            // The kernel takes an s32 and caps requests at 2000 s (PM_QOS_DEFAULT_VALUE).
            CpuDmaLatency::Us(us) => v.check("sched.cpu_dma_latency_us", *us <= 2_000_000_000, "must be ≤ 2000000000 µs, \"auto\" or \"off\""),
            CpuDmaLatency::Name(n) => v.check("sched.cpu_dma_latency_us", n == "auto" || n == "off", "must be a number of µs, \"auto\" or \"off\""),
        }
    }
}

impl ServiceSched {
    fn validate(&self, v: &mut Validator, at: &str) {
        if let CpuSel::Name(n) = &self.cpu {
            v.check(&format!("{at}.cpu"), n == "auto", "must be a CPU index or \"auto\"");
        }
        if let Some(p) = self.priority {
            v.check(&format!("{at}.priority"), (1..=99).contains(&p), "must be a SCHED_FIFO priority in 1..=99");
        }
    }
}

fn d_true() -> bool { true }
fn d_prefault() -> usize { 256 }
fn rt(p: i32) -> ServiceSched { ServiceSched { cpu: CpuSel::default(), priority: Some(p) } }
// The plant is the time master. The attitude loop sits *below* its two inputs: on a
// shared CPU the rig driver and the position loop then both finish before it runs,
// so it wakes once per tick with both samples there, not twice (realtime; at normal
// priority in lockstep the turns of `ipc.lockstep_yield` give the same order).
fn d_sched_plant() -> ServiceSched { rt(80) }
fn d_sched_attitude() -> ServiceSched { rt(74) }
fn d_sched_rig() -> ServiceSched { rt(76) }
fn d_sched_position() -> ServiceSched { rt(76) }
// The logger is not real-time: it drains deep buffers at normal priority.
fn d_sched_logger() -> ServiceSched { ServiceSched { cpu: CpuSel::default(), priority: None } }

/// The CPUs the kernel has online (`/sys/devices/system/cpu/online`), whatever this
/// process's affinity mask: a unit with `CPUAffinity=2 3` still has CPUs 0 and 1.
/// Falls back to `available_parallelism` where sysfs is not readable.
pub fn online_cpus() -> Vec<usize> {
    let parsed = std::fs::read_to_string("/sys/devices/system/cpu/online").ok().and_then(|t| parse_cpu_list(t.trim()));
    parsed.filter(|v| !v.is_empty()).unwrap_or_else(|| (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect())
}

/// A kernel CPU list (`0-3,6`), as /sys and /proc write them.
pub fn parse_cpu_list(list: &str) -> Option<Vec<usize>> {
    let mut cpus = Vec::new();
    for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.trim().parse::<usize>().ok()?..=b.trim().parse::<usize>().ok()?),
            None => cpus.push(part.parse().ok()?),
        }
    }
    Some(cpus)
}

fn cpu_list(cpus: &[usize]) -> String {
    cpus.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(",")
}

#[cfg(test)]
mod cpu_tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_and_every_online_cpu_is_listed() {
        assert_eq!(parse_cpu_list("0-3,6"), Some(vec![0, 1, 2, 3, 6]));
        assert_eq!(parse_cpu_list("1"), Some(vec![1]));
        assert_eq!(parse_cpu_list("x"), None);
        let online = online_cpus();
        assert!(online.len() >= std::thread::available_parallelism().map_or(1, |n| n.get()), "{online:?}");
    }
}
