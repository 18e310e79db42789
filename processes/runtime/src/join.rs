//! Pairing two input streams by sequence number (perception reads the frame and the cloud of the
//! same seq). Pure bookkeeping, independent of IPC: items are held in two bounded windows until
//! their partner arrives.

use std::collections::VecDeque;

/// Holds up to `window` unmatched items per side.
pub struct SeqJoiner<A, B> {
    a: VecDeque<(u64, A)>,
    b: VecDeque<(u64, B)>,
    window: usize,
    /// Items dropped without a partner (evicted from a full window or older than a match).
    pub dropped: u64,
}

impl<A, B> SeqJoiner<A, B> {
    pub fn new(window: usize) -> Self {
        SeqJoiner {
            a: VecDeque::new(),
            b: VecDeque::new(),
            window: window.max(1),
            dropped: 0,
        }
    }

    /// Adds an item of the first stream; returns a matched pair if its partner is held.
    pub fn push_a(&mut self, seq: u64, item: A) -> Option<(u64, A, B)> {
        if let Some(pos) = self.b.iter().position(|(s, _)| *s == seq) {
            let (_, b) = self.b.remove(pos).expect("position is in range");
            self.forget_up_to(seq);
            return Some((seq, item, b));
        }
        Self::hold(&mut self.a, seq, item, self.window, &mut self.dropped);
        None
    }

    /// Adds an item of the second stream; returns a matched pair if its partner is held.
    pub fn push_b(&mut self, seq: u64, item: B) -> Option<(u64, A, B)> {
        if let Some(pos) = self.a.iter().position(|(s, _)| *s == seq) {
            let (_, a) = self.a.remove(pos).expect("position is in range");
            self.forget_up_to(seq);
            return Some((seq, a, item));
        }
        Self::hold(&mut self.b, seq, item, self.window, &mut self.dropped);
        None
    }

    /// Number of held, unmatched items (first stream, second stream).
    pub fn held(&self) -> (usize, usize) {
        (self.a.len(), self.b.len())
    }

    fn hold<T>(q: &mut VecDeque<(u64, T)>, seq: u64, item: T, window: usize, dropped: &mut u64) {
        q.push_back((seq, item));
        while q.len() > window {
            q.pop_front();
            *dropped += 1;
        }
    }

    // After a match at `seq`, older items can never match (sources count upwards).
    fn forget_up_to(&mut self, seq: u64) {
        let before = self.a.len() + self.b.len();
        self.a.retain(|(s, _)| *s > seq);
        self.b.retain(|(s, _)| *s > seq);
        self.dropped += (before - self.a.len() - self.b.len()) as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_by_seq_in_any_order() {
        let mut j = SeqJoiner::new(4);
        assert!(j.push_a(1, "f1").is_none());
        assert!(j.push_a(2, "f2").is_none());
        assert_eq!(j.push_b(2, "c2"), Some((2, "f2", "c2")));
        // f1 can no longer match: it was forgotten.
        assert_eq!(j.held(), (0, 0));
        assert_eq!(j.dropped, 1);
        assert!(j.push_b(3, "c3").is_none());
        assert_eq!(j.push_a(3, "f3"), Some((3, "f3", "c3")));
    }

    #[test]
    fn window_is_bounded() {
        let mut j: SeqJoiner<u64, u64> = SeqJoiner::new(2);
        for s in 0..5 {
            assert!(j.push_a(s, s).is_none());
        }
        assert_eq!(j.held(), (2, 0));
        assert_eq!(j.dropped, 3);
        assert_eq!(j.push_b(4, 40), Some((4, 4, 40)));
        assert!(j.push_b(0, 0).is_none(), "evicted partner never matches");
    }
}
