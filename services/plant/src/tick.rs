//! The plant's tick logic, without IO: which command the plant integrates tick k
//! with (when ticks happen is [`TickClock`]'s).
//!
//! * lockstep: the plant waits for actuator[k] as long as the chain needs (nothing is
//!   ever late).
//! * realtime: actuator[k] must arrive before t0 + (k+1)·dt. If it does not, that is
//!   a deadline miss: counted, and the previous command is held for [t_k, t_k+1]. After
//!   `failsafe.actuator_hold_ticks` misses in a row the actuator side cuts to idle on
//!   its own, like an ESC's signal-loss failsafe, until a fresh command arrives.

use kestrel_common::samples::ActuatorCommand;
pub use kestrel_common::tick::TickClock;

/// The command the plant integrates tick k with: actuator[k] when it came in time,
/// else the last one that did, and idle once none came for `cut_after` ticks.
#[derive(Debug, Clone)]
pub struct CommandHold {
    held: ActuatorCommand,
    idle: ActuatorCommand,
    k: u64,
    misses: u64,
    misses_in_a_row: u64,
    cut_after: u64,
    cuts: u64,
}

impl CommandHold {
    /// Hold for up to `cut_after` missed ticks, then fly `idle`.
    pub fn new(cut_after: u32, idle: ActuatorCommand) -> Self {
        Self {
            held: ActuatorCommand::default(),
            idle,
            k: 0,
            misses: 0,
            misses_in_a_row: 0,
            cut_after: u64::from(cut_after),
            cuts: 0,
        }
    }

    /// What is held before the first command arrives: zero lift, and with arming by
    /// command the motors stopped (`DISARMED`), as they are until the arming.
    pub fn before_the_first(mut self, disarmed: bool) -> Self {
        if disarmed {
            self.held.status = kestrel_common::samples::status::DISARMED;
        }
        self
    }

    /// The idle command: every motor at `f_min_n`, flagged FAILSAFE.
    pub fn idle_command(f_min_n: f64) -> ActuatorCommand {
        ActuatorCommand {
            status: kestrel_common::samples::status::FAILSAFE,
            thrust_n: 4.0 * f_min_n,
            motor_force_n: [f_min_n; 4],
            ..Default::default()
        }
    }

    /// Tick k begins: from now on only actuator[k] is accepted.
    pub fn begin(&mut self, k: u64) {
        self.k = k;
    }

    /// An actuator arrived. True when it is this tick's: it becomes the command. An
    /// older tick's is a late actuator whose tick was already held: dropped.
    pub fn offer(&mut self, a: &ActuatorCommand) -> bool {
        if a.header.seq == self.k {
            self.held = *a;
            self.misses_in_a_row = 0;
            true
        } else {
            false
        }
    }

    /// The deadline passed without actuator[k]: the previous command stays, or idle
    /// once too many ticks went by without one.
    pub fn miss(&mut self) {
        self.misses += 1;
        self.misses_in_a_row += 1;
        if self.misses_in_a_row == self.cut_after + 1 {
            self.cuts += 1;
        }
    }

    /// Whether the actuator side has cut to idle (signal lost).
    pub fn cut(&self) -> bool {
        self.misses_in_a_row > self.cut_after
    }

    pub fn command(&self) -> &ActuatorCommand {
        if self.cut() {
            &self.idle
        } else {
            &self.held
        }
    }

    pub fn misses(&self) -> u64 {
        self.misses
    }

    /// Times the signal-loss cut engaged.
    pub fn cuts(&self) -> u64 {
        self.cuts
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
        let mut h = CommandHold::new(10, CommandHold::idle_command(0.0));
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

    #[test]
    fn signal_loss_cuts_to_idle_after_the_hold_and_a_fresh_command_restores() {
        let mut h = CommandHold::new(3, CommandHold::idle_command(0.5));
        h.begin(0);
        assert!(h.offer(&act(0, 9.0)));
        for k in 1..=3 {
            h.begin(k);
            h.miss();
            assert_eq!(h.command().thrust_n, 9.0, "tick {k}: held");
            assert!(!h.cut());
        }
        h.begin(4);
        h.miss();
        assert!(h.cut(), "the 4th missed tick is past the 3-tick hold");
        assert_eq!(h.command().motor_force_n, [0.5; 4]);
        assert_ne!(h.command().status & kestrel_common::samples::status::FAILSAFE, 0);
        h.begin(5);
        h.miss();
        assert_eq!(h.cuts(), 1, "one cut, however long it lasts");
        h.begin(6);
        assert!(h.offer(&act(6, 8.0)));
        assert!(!h.cut());
        assert_eq!(h.command().thrust_n, 8.0);
    }
}
