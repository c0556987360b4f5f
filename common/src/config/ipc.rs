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
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self { events: d_events() }
    }
}

/// Futex: measured side by side by `kestrel bench` on a 2-core VM, lockstep case 1
/// ran 2.0× faster and state → actuator p50 was 0.60× the unix datagram's.
fn d_events() -> EventsBackend {
    EventsBackend::Futex
}
