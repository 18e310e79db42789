//! Replay timing: when frame `t` (recording time) is due on the wall clock, at rate `r`.

/// Maps recording time to monotonic time: `start_mono + (t - start_rec) / rate`.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    start_rec_ns: u64,
    start_mono_ns: u64,
    rate: f64,
}

impl Pacer {
    pub fn new(start_rec_ns: u64, start_mono_ns: u64, rate: f64) -> Self {
        Pacer {
            start_rec_ns,
            start_mono_ns,
            rate,
        }
    }

    /// Monotonic ns at which a frame recorded at `rec_ns` is due; `None` when the rate is 0
    /// (as fast as the first stage takes frames).
    pub fn due(&self, rec_ns: u64) -> Option<u64> {
        if self.rate <= 0.0 {
            return None;
        }
        let dt = rec_ns.saturating_sub(self.start_rec_ns) as f64 / self.rate;
        Some(self.start_mono_ns + dt as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_inter_frame_time() {
        let p = Pacer::new(1_000, 50_000, 2.0);
        assert_eq!(p.due(1_000), Some(50_000));
        assert_eq!(p.due(3_000), Some(51_000));
        assert_eq!(Pacer::new(0, 0, 0.5).due(100), Some(200));
        assert_eq!(Pacer::new(0, 0, 0.0).due(100), None);
    }
}
