//! Two devices, one pair: the newest left and right frames whose buffer timestamps lie within a
//! tolerance. Frames arrive in timestamp order per eye, so when the two pending frames are too
//! far apart the older one can never pair with anything newer of the other eye and is dropped.

use crate::source::RawFrame;

/// Which eye a frame is from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Eye {
    /// The left eye (the reference image of the pipeline).
    Left,
    /// The right eye.
    Right,
}

impl Eye {
    /// 0 for left, 1 for right.
    pub fn index(self) -> usize {
        match self {
            Eye::Left => 0,
            Eye::Right => 1,
        }
    }
}

/// What one offer gave: perhaps a pair, and up to two frames that will never be paired (the
/// caller recycles their buffers and counts them).
#[derive(Debug, Default)]
pub struct Offer {
    /// A matched pair, left first.
    pub pair: Option<(RawFrame, RawFrame)>,
    /// Frames dropped by this offer.
    pub dropped: [Option<RawFrame>; 2],
}

/// Pairs frames of two devices by timestamp.
#[derive(Debug)]
pub struct Pairer {
    tolerance_ns: u64,
    pending: [Option<RawFrame>; 2],
}

impl Pairer {
    /// A pairer accepting pairs at most `tolerance_ns` apart.
    pub fn new(tolerance_ns: u64) -> Pairer {
        Pairer {
            tolerance_ns,
            pending: [None, None],
        }
    }

    /// Offers the newest frame of `eye`.
    pub fn offer(&mut self, eye: Eye, frame: RawFrame) -> Offer {
        let mut out = Offer::default();
        // A newer frame of the same eye replaces the pending one: latest only.
        out.dropped[0] = self.pending[eye.index()].replace(frame);
        let (Some(l), Some(r)) = (&self.pending[0], &self.pending[1]) else {
            return out;
        };
        if l.timestamp_ns.abs_diff(r.timestamp_ns) <= self.tolerance_ns {
            if let (Some(l), Some(r)) = (self.pending[0].take(), self.pending[1].take()) {
                out.pair = Some((l, r));
            }
        } else {
            let older = if l.timestamp_ns < r.timestamp_ns {
                0
            } else {
                1
            };
            out.dropped[1] = self.pending[older].take();
        }
        out
    }

    /// Drops whatever is pending (after a device was re-opened).
    pub fn clear(&mut self) -> [Option<RawFrame>; 2] {
        [self.pending[0].take(), self.pending[1].take()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(t_ms: u64) -> RawFrame {
        RawFrame {
            timestamp_ns: t_ms * 1_000_000,
            ..RawFrame::default()
        }
    }

    fn dropped(o: &Offer) -> Vec<u64> {
        o.dropped
            .iter()
            .flatten()
            .map(|f| f.timestamp_ns / 1_000_000)
            .collect()
    }

    #[test]
    fn pairs_within_tolerance_drops_the_rest() {
        let mut p = Pairer::new(5_000_000);
        assert!(p.offer(Eye::Left, f(100)).pair.is_none());
        // 102 is within 5 ms of 100: a pair.
        let o = p.offer(Eye::Right, f(102));
        let (l, r) = o.pair.unwrap();
        assert_eq!((l.timestamp_ns, r.timestamp_ns), (100_000_000, 102_000_000));
        // Left 133, right 170: the left can never pair with a newer right: dropped.
        assert!(p.offer(Eye::Left, f(133)).pair.is_none());
        let o = p.offer(Eye::Right, f(170));
        assert!(o.pair.is_none());
        assert_eq!(dropped(&o), vec![133]);
        // A newer right replaces the pending one; then a left near it pairs.
        let o = p.offer(Eye::Right, f(200));
        assert_eq!(dropped(&o), vec![170]);
        let o = p.offer(Eye::Left, f(197));
        assert!(o.pair.is_some());
        assert!(dropped(&o).is_empty());
    }

    #[test]
    fn clear_drops_pending() {
        let mut p = Pairer::new(1);
        p.offer(Eye::Left, f(1));
        assert_eq!(p.clear().iter().flatten().count(), 1);
        assert!(p.offer(Eye::Right, f(1)).pair.is_none());
    }
}
