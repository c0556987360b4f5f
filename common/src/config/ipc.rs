//! `[ipc]`: how the processes wake each other. The samples themselves always go
//! through iceoryx2's zero-copy publish-subscribe.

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
    /// Lockstep, futex inboxes, a chain service not at SCHED_FIFO: a wait first gives
    /// the CPU away once with `sched_yield` and looks again before it sleeps on the
    /// futex. false: sleep at once.
    #[serde(default = "d_lockstep_yield")]
    pub lockstep_yield: bool,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self { events: d_events(), lockstep_yield: d_lockstep_yield() }
    }
}

/// The chain's four processes share one CPU in lockstep and each waits for the one
/// before it; a wait that yields once lets that one run, and they settle into taking
/// turns in the chain's order, each finding its input there: no FUTEX_WAKE, no sleep
/// and wake-up. `kestrel bench` flies both side by side.
fn d_lockstep_yield() -> bool {
    true
}

/// Futex: measured side by side by `kestrel bench` on a 2-core VM, lockstep case 1
/// ran 2.0× faster on sleeping waits (3.2× with `lockstep_yield`) and state →
/// actuator p50 was 0.60–0.70× the unix datagram's.
fn d_events() -> EventsBackend {
    EventsBackend::Futex
}
