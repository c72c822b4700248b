//! Which tick a feedback frame belongs to, and what its arrival says about the link: a frame
//! ahead of the expected tick means the ticks in between are missing (the loop goes on with
//! them held), a frame behind it is a duplicate or, if it was missing, a reordered frame.
//! A missing tick that never arrives is lost; the count is final when the session ends.

use std::collections::BTreeSet;

/// How far back a missing tick is remembered; an older one counts as lost for good.
const MEMORY: u64 = 1 << 16;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Arrival {
    /// The frame of the tick the loop needs next. `skipped` ticks before it are missing.
    Fresh {
        skipped: std::ops::Range<u64>,
    },
    /// Ticks before `end` are missing and this frame is beyond the loop's last tick.
    Beyond {
        skipped: std::ops::Range<u64>,
    },
    Duplicate,
    Reordered,
}

#[derive(Debug, Clone)]
pub struct SequenceTracker {
    expected: u64,
    end: u64,
    missing: BTreeSet<u64>,
    forgotten: u64,
    pub duplicates: u64,
    pub reordered: u64,
}

impl SequenceTracker {
    /// A tracker for ticks `0..end`.
    pub fn new(end: u64) -> Self {
        SequenceTracker {
            expected: 0,
            end,
            missing: BTreeSet::new(),
            forgotten: 0,
            duplicates: 0,
            reordered: 0,
        }
    }

    /// The tick the loop needs next.
    pub fn expected(&self) -> u64 {
        self.expected
    }

    pub fn arrive(&mut self, seq: u64) -> Arrival {
        if seq < self.expected {
            return if self.missing.remove(&seq) {
                self.reordered += 1;
                Arrival::Reordered
            } else {
                self.duplicates += 1;
                Arrival::Duplicate
            };
        }
        let until = seq.min(self.end);
        let skipped = self.expected..until.max(self.expected);
        self.missing.extend(skipped.clone());
        while self.missing.len() as u64 > MEMORY {
            self.missing.pop_first();
            self.forgotten += 1;
        }
        if seq >= self.end {
            self.expected = self.end;
            Arrival::Beyond { skipped }
        } else {
            self.expected = seq + 1;
            Arrival::Fresh { skipped }
        }
    }

    /// Ticks that were missing and never came.
    pub fn lost(&self) -> u64 {
        self.missing.len() as u64 + self.forgotten
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_order_frames_are_fresh() {
        let mut t = SequenceTracker::new(10);
        for k in 0..10 {
            assert_eq!(t.arrive(k), Arrival::Fresh { skipped: k..k });
        }
        assert_eq!((t.lost(), t.duplicates, t.reordered), (0, 0, 0));
    }

    #[test]
    fn a_gap_is_lost_unless_the_frame_comes_late() {
        let mut t = SequenceTracker::new(100);
        t.arrive(0);
        assert_eq!(t.arrive(3), Arrival::Fresh { skipped: 1..3 });
        assert_eq!(t.lost(), 2);
        assert_eq!(t.arrive(2), Arrival::Reordered);
        assert_eq!(t.arrive(2), Arrival::Duplicate);
        assert_eq!(t.arrive(3), Arrival::Duplicate);
        assert_eq!((t.lost(), t.duplicates, t.reordered), (1, 2, 1));
        assert_eq!(t.expected(), 4);
    }

    #[test]
    fn frames_beyond_the_end_only_reveal_gaps() {
        let mut t = SequenceTracker::new(5);
        for k in 0..4 {
            t.arrive(k);
        }
        assert_eq!(t.arrive(6), Arrival::Beyond { skipped: 4..5 });
        assert_eq!(t.arrive(4), Arrival::Reordered);
        assert_eq!(t.lost(), 0);
    }
}
