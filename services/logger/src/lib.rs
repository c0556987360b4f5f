//! The logger: per-topic sequence accounting ([`SeqTracker`]: every sample carries
//! seq = k; a gap in k is a lost sample, a repeat or step back is counted apart), the
//! [`recorder::Recorder`] that logs and joins samples, and the service loop around
//! them ([`service`]).

#![forbid(unsafe_code)]

pub mod recorder;
pub mod task;

/// Sequence accounting for one topic.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SeqTracker {
    next: Option<u64>,
    pub received: u64,
    /// Samples missing between the ones received.
    pub lost: u64,
    /// Times the sequence jumped forward (one gap may lose many samples).
    pub gaps: u64,
    /// Samples whose seq did not move forward (duplicates, reordering).
    pub out_of_order: u64,
}

impl SeqTracker {
    pub fn observe(&mut self, seq: u64) {
        self.received += 1;
        match self.next {
            None => {}
            Some(n) if seq == n => {}
            Some(n) if seq > n => {
                self.gaps += 1;
                self.lost += seq - n;
            }
            Some(_) => {
                self.out_of_order += 1;
                return;
            }
        }
        self.next = Some(seq + 1);
    }

    /// Samples expected up to `last_seq` inclusive that never arrived at the end
    /// (a tail loss is invisible to `observe`).
    pub fn finish(&mut self, last_seq: u64) {
        let want = last_seq + 1;
        if let Some(n) = self.next {
            if want > n {
                self.gaps += 1;
                self.lost += want - n;
                self.next = Some(want);
            }
        } else {
            self.lost += want;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_gaps_losses_and_reorders() {
        let mut t = SeqTracker::default();
        for s in [0, 1, 2, 5, 6, 6, 9] {
            t.observe(s);
        }
        assert_eq!(t.received, 7);
        assert_eq!(t.lost, 2 + 2);
        assert_eq!(t.gaps, 2);
        assert_eq!(t.out_of_order, 1);
        t.finish(11);
        assert_eq!(t.lost, 6);
    }

    #[test]
    fn a_clean_stream_loses_nothing() {
        let mut t = SeqTracker::default();
        (0..1000).for_each(|s| t.observe(s));
        t.finish(999);
        assert_eq!((t.lost, t.gaps, t.out_of_order), (0, 0, 0));
    }
}
