//! `[ipc]`: how the processes wake each other. The samples themselves always go
//! through iceoryx2's zero-copy publish-subscribe.

use super::validate::Validator;
use serde::{Deserialize, Serialize};

/// What a publish uses to wake its consumers' inboxes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventsBackend {
    /// A futex word per inbox in shared memory: one atomic add per publish, a
    /// FUTEX_WAKE only when the consumer sleeps.
    Futex,
    /// iceoryx2's default event: a unix datagram socket per listener.
    UnixDatagram,
}

impl EventsBackend {
    pub fn as_str(&self) -> &'static str {
        match self {
            EventsBackend::Futex => "futex",
            EventsBackend::UnixDatagram => "unix_datagram",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcConfig {
    /// `futex` (default) or `unix_datagram`.
    #[serde(default = "d_events")]
    pub events: EventsBackend,
    /// Lockstep, futex inboxes, a service not at SCHED_FIFO: how long a wait first
    /// gives the CPU away with `sched_yield` and looks again, before it sleeps on the
    /// futex. 0: sleep at once.
    #[serde(default = "d_lockstep_yield_us")]
    pub lockstep_yield_us: u32,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self { events: d_events(), lockstep_yield_us: d_lockstep_yield_us() }
    }
}

impl IpcConfig {
    pub(super) fn validate(&self, v: &mut Validator) {
        v.check(
            "ipc.lockstep_yield_us",
            self.lockstep_yield_us <= 10_000,
            &format!("must be 0..=10000 µs (got {}); 0 sleeps at once", self.lockstep_yield_us),
        );
    }
}

/// A lockstep chain on one CPU hands the CPU on at every hop; a waiter that yields
/// and looks again takes its input without the futex's sleep and wake-up (the
/// scheduler's dequeue, enqueue and the notifier's FUTEX_WAKE). 200 µs covers a
/// chain round (about 15 µs) ten times over, also with several instances on the CPU;
/// a chain that stays silent longer (a stopped service) finds its waiters asleep.
fn d_lockstep_yield_us() -> u32 {
    200
}

/// Futex: measured side by side by `kestrel bench` on a 2-core VM, lockstep case 1
/// ran 2.0× faster and state → actuator p50 was 0.60× the unix datagram's.
fn d_events() -> EventsBackend {
    EventsBackend::Futex
}
