//! When ticks happen, in both timing modes: one place for t_k and t_k+1.
//!
//! * lockstep: tick k+1 starts as soon as tick k is integrated; nothing is ever late.
//! * realtime: tick k starts at t0 + k·dt on CLOCK_MONOTONIC; its outputs are due by
//!   t_k+1 = t0 + (k+1)·dt.

/// When ticks happen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickClock {
    Lockstep,
    Realtime { t0_mono_ns: u64, dt_ns: u64 },
}

impl TickClock {
    /// When tick k starts; None: at once (lockstep).
    pub fn wake_ns(&self, k: u64) -> Option<u64> {
        match *self {
            TickClock::Lockstep => None,
            TickClock::Realtime { t0_mono_ns, dt_ns } => Some(t0_mono_ns + k * dt_ns),
        }
    }

    /// When tick k's outputs (actuator[k] above all) are due; None: no deadline
    /// (lockstep).
    pub fn deadline_ns(&self, k: u64) -> Option<u64> {
        self.wake_ns(k + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realtime_ticks_and_deadlines_are_absolute() {
        let c = TickClock::Realtime { t0_mono_ns: 1_000, dt_ns: 2_000_000 };
        assert_eq!(c.wake_ns(0), Some(1_000));
        assert_eq!(c.wake_ns(3), Some(6_001_000));
        assert_eq!(c.deadline_ns(3), Some(8_001_000));
        assert_eq!(TickClock::Lockstep.wake_ns(3), None);
        assert_eq!(TickClock::Lockstep.deadline_ns(3), None);
    }

}
