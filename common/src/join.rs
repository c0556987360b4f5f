//! Joining samples by tick. Every sample carries the plant's tick k in `header.seq`;
//! the consumers that need several samples of one tick meet them here:
//!
//! * [`TickPair`]: the attitude loop's two inputs (imu/sample[k] and
//!   ctrl/attitude_setpoint[k]): a pair is taken only when both are of the same k,
//!   and never twice, nor for a k older than the last pair.
//! * [`TickJoin`]: truth, setpoint and actuator of one tick, for the run metrics
//!   (the logger live, `kestrel report` from a log).
//!
//! Both are allocation-free after construction.

use crate::samples::{ActuatorCommand, AttitudeSetpoint, PlantTruth, Stamped};

/// The newest sample of each of two inputs, paired when their ticks agree.
#[derive(Debug, Clone)]
pub struct TickPair<A, B> {
    a: Option<A>,
    b: Option<B>,
    /// The lowest tick a new pair may have.
    next_k: u64,
}

impl<A: Stamped + Copy, B: Stamped + Copy> Default for TickPair<A, B> {
    fn default() -> Self {
        Self::new()
    }
}

impl<A: Stamped + Copy, B: Stamped + Copy> TickPair<A, B> {
    pub fn new() -> Self {
        Self { a: None, b: None, next_k: 0 }
    }

    pub fn offer_a(&mut self, a: A) {
        self.a = Some(a);
    }

    pub fn offer_b(&mut self, b: B) {
        self.b = Some(b);
    }

    /// The pair of one tick, once both halves are there; each tick pairs at most once.
    pub fn take(&mut self) -> Option<(A, B)> {
        let (a, b) = (self.a?, self.b?);
        let k = a.header().seq;
        if k == b.header().seq && k >= self.next_k {
            self.next_k = k + 1;
            Some((a, b))
        } else {
            None
        }
    }

    /// The newest of each input, paired or not (what a watchdog looks at).
    pub fn latest(&self) -> (Option<&A>, Option<&B>) {
        (self.a.as_ref(), self.b.as_ref())
    }
}

/// Truth, setpoint and actuator of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JoinedTick {
    pub truth: PlantTruth,
    pub setpoint: AttitudeSetpoint,
    pub actuator: ActuatorCommand,
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    seq: u64,
    truth: Option<PlantTruth>,
    setpoint: Option<AttitudeSetpoint>,
    actuator: Option<ActuatorCommand>,
}

impl Slot {
    const EMPTY: Slot = Slot { seq: u64::MAX, truth: None, setpoint: None, actuator: None };
}

/// A ring of the last [`TickJoin::SLOTS`] ticks: the three samples of a tick may
/// arrive in any order and up to that many ticks apart. A tick whose slot is reused
/// before it completes is dropped (in realtime, a lost sample).
#[derive(Debug, Clone)]
pub struct TickJoin {
    slots: Box<[Slot; TickJoin::SLOTS]>,
    matched: u64,
}

impl Default for TickJoin {
    fn default() -> Self {
        Self::new()
    }
}

impl TickJoin {
    pub const SLOTS: usize = 256;

    pub fn new() -> Self {
        Self { slots: Box::new([Slot::EMPTY; Self::SLOTS]), matched: 0 }
    }

    /// Ticks completed so far.
    pub fn matched(&self) -> u64 {
        self.matched
    }

    fn slot(&mut self, seq: u64) -> &mut Slot {
        let s = &mut self.slots[(seq % Self::SLOTS as u64) as usize];
        if s.seq != seq {
            *s = Slot { seq, ..Slot::EMPTY };
        }
        s
    }

    fn complete(&mut self, seq: u64) -> Option<JoinedTick> {
        // Looked at in place: a slot is three samples, and this runs three times a tick.
        let s = self.slot(seq);
        if s.truth.is_none() || s.setpoint.is_none() || s.actuator.is_none() {
            return None;
        }
        let j = JoinedTick { truth: s.truth.take()?, setpoint: s.setpoint.take()?, actuator: s.actuator.take()? };
        s.seq = Slot::EMPTY.seq;
        self.matched += 1;
        Some(j)
    }

    pub fn offer_truth(&mut self, t: &PlantTruth) -> Option<JoinedTick> {
        self.slot(t.header.seq).truth = Some(*t);
        self.complete(t.header.seq)
    }

    pub fn offer_setpoint(&mut self, s: &AttitudeSetpoint) -> Option<JoinedTick> {
        self.slot(s.header.seq).setpoint = Some(*s);
        self.complete(s.header.seq)
    }

    pub fn offer_actuator(&mut self, a: &ActuatorCommand) -> Option<JoinedTick> {
        self.slot(a.header.seq).actuator = Some(*a);
        self.complete(a.header.seq)
    }

    /// Offer any sample; only the three joined types take part.
    pub fn offer<T: 'static>(&mut self, s: &T) -> Option<JoinedTick> {
        let any = s as &dyn core::any::Any;
        if let Some(t) = any.downcast_ref::<PlantTruth>() {
            self.offer_truth(t)
        } else if let Some(sp) = any.downcast_ref::<AttitudeSetpoint>() {
            self.offer_setpoint(sp)
        } else if let Some(a) = any.downcast_ref::<ActuatorCommand>() {
            self.offer_actuator(a)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::{Header, ImuSample};

    fn imu(k: u64) -> ImuSample {
        ImuSample { header: Header::at_tick(k, 2_000_000), ..Default::default() }
    }
    fn sp(k: u64) -> AttitudeSetpoint {
        AttitudeSetpoint { header: Header::at_tick(k, 2_000_000), ..Default::default() }
    }
    fn truth(k: u64) -> PlantTruth {
        PlantTruth { header: Header::at_tick(k, 2_000_000), ..Default::default() }
    }
    fn act(k: u64) -> ActuatorCommand {
        ActuatorCommand { header: Header::at_tick(k, 2_000_000), ..Default::default() }
    }

    #[test]
    fn pairs_only_equal_ticks_once() {
        let mut p = TickPair::<ImuSample, AttitudeSetpoint>::new();
        assert!(p.take().is_none());
        p.offer_a(imu(0));
        assert!(p.take().is_none(), "half a pair");
        p.offer_b(sp(0));
        assert_eq!(p.take().map(|(a, b)| (a.header.seq, b.header.seq)), Some((0, 0)));
        assert!(p.take().is_none(), "tick 0 pairs once");
        // The setpoint runs ahead: no pair until the IMU catches up.
        p.offer_b(sp(1));
        p.offer_b(sp(2));
        p.offer_a(imu(1));
        assert!(p.take().is_none(), "imu 1 with setpoint 2");
        p.offer_a(imu(2));
        assert_eq!(p.take().map(|(a, _)| a.header.seq), Some(2));
        // A late sample of an older tick never pairs.
        p.offer_a(imu(1));
        p.offer_b(sp(1));
        assert!(p.take().is_none());
        assert_eq!(p.latest().0.map(|a| a.header.seq), Some(1));
    }

    #[test]
    fn joins_three_samples_in_any_order() {
        let mut j = TickJoin::new();
        assert!(j.offer(&act(3)).is_none());
        assert!(j.offer(&truth(3)).is_none());
        assert!(j.offer(&imu(3)).is_none(), "not a joined type");
        let t = j.offer(&sp(3)).expect("complete");
        assert_eq!((t.truth.header.seq, t.setpoint.header.seq, t.actuator.header.seq), (3, 3, 3));
        assert_eq!(j.matched(), 1);
        // Completed ticks are gone: a repeat does not complete again.
        assert!(j.offer(&sp(3)).is_none());
    }

    #[test]
    fn a_reused_slot_drops_the_old_tick() {
        let mut j = TickJoin::new();
        j.offer(&truth(1));
        j.offer(&sp(1));
        let later = 1 + TickJoin::SLOTS as u64;
        j.offer(&truth(later));
        assert!(j.offer(&act(1)).is_none(), "tick 1 was overwritten");
        assert_eq!(j.matched(), 0);
    }
}
