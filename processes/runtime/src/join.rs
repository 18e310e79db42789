//! Pairing two input streams by sequence number (perception reads the frame and the cloud of the
//! same seq). Pure bookkeeping, independent of IPC.
//!
//! Both sources count upwards, so this is a merge join: it holds at most the head of each stream
//! and only asks for the next item of a stream whose head is empty. Unread items stay in the
//! subscriber's queue, so a fast stream never evicts a partner the slow stream has yet to deliver.

/// Holds the unmatched head of each stream.
pub struct SeqJoiner<A, B> {
    a: Option<(u64, A)>,
    b: Option<(u64, B)>,
    /// Items dropped because the other stream had already moved past their seq.
    pub dropped: u64,
}

impl<A, B> Default for SeqJoiner<A, B> {
    fn default() -> Self {
        SeqJoiner {
            a: None,
            b: None,
            dropped: 0,
        }
    }
}

impl<A, B> SeqJoiner<A, B> {
    /// An empty joiner.
    pub fn new() -> Self {
        Self::default()
    }

    /// True when the first stream's head is empty: read its next item.
    pub fn wants_a(&self) -> bool {
        self.a.is_none()
    }

    /// True when the second stream's head is empty: read its next item.
    pub fn wants_b(&self) -> bool {
        self.b.is_none()
    }

    /// Sets the first stream's head (call only when `wants_a`; a held head is replaced and counted
    /// as dropped).
    pub fn put_a(&mut self, seq: u64, item: A) {
        if self.a.replace((seq, item)).is_some() {
            self.dropped += 1;
        }
    }

    /// Sets the second stream's head (see `put_a`).
    pub fn put_b(&mut self, seq: u64, item: B) {
        if self.b.replace((seq, item)).is_some() {
            self.dropped += 1;
        }
    }

    /// Returns the pair when both heads carry the same seq. Otherwise drops the older head, which
    /// can never match, and returns `None` (read the stream that `wants_*` next).
    pub fn take_match(&mut self) -> Option<(u64, A, B)> {
        let (sa, sb) = match (&self.a, &self.b) {
            (Some((sa, _)), Some((sb, _))) => (*sa, *sb),
            _ => return None,
        };
        if sa < sb {
            self.a = None;
            self.dropped += 1;
            None
        } else if sb < sa {
            self.b = None;
            self.dropped += 1;
            None
        } else {
            let (_, a) = self.a.take()?;
            let (_, b) = self.b.take()?;
            Some((sa, a, b))
        }
    }

    /// Number of held, unmatched items (first stream, second stream).
    pub fn held(&self) -> (usize, usize) {
        (self.a.is_some() as usize, self.b.is_some() as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds two streams the way the stage loop does: read a stream only when its head is empty.
    fn run(a: &[u64], b: &[u64]) -> (Vec<u64>, u64) {
        let (mut ia, mut ib) = (a.iter(), b.iter());
        let mut j: SeqJoiner<u64, u64> = SeqJoiner::new();
        let mut out = vec![];
        loop {
            let mut got = false;
            if j.wants_a()
                && let Some(&s) = ia.next()
            {
                j.put_a(s, s);
                got = true;
            }
            if j.wants_b()
                && let Some(&s) = ib.next()
            {
                j.put_b(s, s * 10);
                got = true;
            }
            if let Some((s, x, y)) = j.take_match() {
                assert_eq!((x, y), (s, s * 10));
                out.push(s);
            } else if !got {
                return (out, j.dropped);
            }
        }
    }

    #[test]
    fn pairs_equal_seqs_and_drops_orphans() {
        let (out, dropped) = run(&[1, 2, 3, 5, 6], &[2, 3, 4, 6, 7]);
        assert_eq!(out, vec![2, 3, 6]);
        // 1 and 5 (first), 4 (second); 7 is still held, waiting for a partner.
        assert_eq!(dropped, 3);
    }

    #[test]
    fn a_long_lead_on_one_stream_loses_nothing() {
        // The fast stream is far ahead (all of it queued before the slow one delivers anything):
        // a windowed join would evict; the merge join only reads what it needs.
        let seqs: Vec<u64> = (1..=100).collect();
        let (out, dropped) = run(&seqs, &seqs);
        assert_eq!(out, seqs);
        assert_eq!(dropped, 0);
    }

    #[test]
    fn holds_at_most_one_item_per_stream() {
        let mut j: SeqJoiner<u64, u64> = SeqJoiner::new();
        j.put_a(3, 3);
        assert!(!j.wants_a() && j.wants_b());
        assert!(j.take_match().is_none());
        j.put_b(1, 1);
        assert!(
            j.take_match().is_none(),
            "1 < 3: the second stream's head is dropped"
        );
        assert_eq!((j.held(), j.dropped), ((1, 0), 1));
        j.put_b(3, 30);
        assert_eq!(j.take_match(), Some((3, 3, 30)));
        assert_eq!(j.held(), (0, 0));
    }
}
