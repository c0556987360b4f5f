//! The plant's tick logic, without IO: when tick k happens, when its actuator is
//! due, and which command the plant integrates with.
//!
//! * lockstep: tick k+1 starts as soon as tick k is integrated; the plant waits for
//!   actuator[k] as long as the chain needs (nothing is ever late).
//! * realtime: tick k starts at t0 + k·dt on CLOCK_MONOTONIC and actuator[k] must
//!   arrive before t0 + (k+1)·dt. If it does not, that is a deadline miss: counted,
//!   and the previous command is held for [t_k, t_k+1].

use kestrel_common::samples::ActuatorCommand;
pub use kestrel_common::tick::TickClock;

/// The command the plant integrates tick k with: actuator[k] when it came in time,
/// else the last one that did.
#[derive(Debug, Clone, Default)]
pub struct CommandHold {
    held: ActuatorCommand,
    k: u64,
    misses: u64,
}

impl CommandHold {
    /// Tick k begins: from now on only actuator[k] is accepted.
    pub fn begin(&mut self, k: u64) {
        self.k = k;
    }

    /// An actuator arrived. True when it is this tick's: it becomes the command. An
    /// older tick's is a late actuator whose tick was already held: dropped.
    pub fn offer(&mut self, a: &ActuatorCommand) -> bool {
        if a.header.seq == self.k {
            self.held = *a;
            true
        } else {
            false
        }
    }

    /// The deadline passed without actuator[k]: the previous command stays.
    pub fn miss(&mut self) {
        self.misses += 1;
    }

    pub fn command(&self) -> &ActuatorCommand {
        &self.held
    }

    pub fn misses(&self) -> u64 {
        self.misses
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::samples::Header;

    fn act(k: u64, thrust_n: f64) -> ActuatorCommand {
        ActuatorCommand { header: Header::at_tick(k, 2_000_000), thrust_n, ..Default::default() }
    }

    #[test]
    fn a_missed_tick_holds_the_previous_command_and_drops_the_late_one() {
        let mut h = CommandHold::default();
        h.begin(0);
        assert!(h.offer(&act(0, 9.0)));
        h.begin(1);
        h.miss();
        assert_eq!(h.command().thrust_n, 9.0, "held");
        assert_eq!(h.misses(), 1);
        h.begin(2);
        assert!(!h.offer(&act(1, 5.0)), "tick 1's actuator came too late");
        assert_eq!(h.command().thrust_n, 9.0);
        assert!(h.offer(&act(2, 7.0)));
        assert_eq!(h.command().header.seq, 2);
    }
}
