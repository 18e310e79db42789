//! A sliding time window of samples and its percentiles.

use std::collections::VecDeque;

/// Values (ns) with their arrival times (ns), kept for `span_ns`.
#[derive(Debug, Clone)]
pub struct Window {
    span_ns: u64,
    items: VecDeque<(u64, u64)>,
}

/// Summary of a window.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    pub count: usize,
    /// Events per second over the window.
    pub rate_hz: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

/// The `q`-quantile (0..=1) of sorted values, nearest-rank.
pub fn quantile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

impl Window {
    pub fn new(span_ns: u64) -> Self {
        Window {
            span_ns,
            items: VecDeque::new(),
        }
    }

    pub fn push(&mut self, at_ns: u64, value_ns: u64) {
        self.items.push_back((at_ns, value_ns));
    }

    /// Drops what is older than the span before `now_ns`.
    pub fn prune(&mut self, now_ns: u64) {
        while self
            .items
            .front()
            .is_some_and(|(t, _)| now_ns.saturating_sub(*t) > self.span_ns)
        {
            self.items.pop_front();
        }
    }

    /// The most recent value, to revise it.
    pub fn items_mut_last(&mut self) -> Option<&mut u64> {
        self.items.back_mut().map(|(_, v)| v)
    }

    pub fn summary(&self) -> Summary {
        let mut v: Vec<u64> = self.items.iter().map(|(_, x)| *x).collect();
        v.sort_unstable();
        let rate_hz = match (self.items.front(), self.items.back()) {
            (Some(a), Some(b)) if self.items.len() > 1 && b.0 > a.0 => {
                (self.items.len() - 1) as f64 * 1e9 / (b.0 - a.0) as f64
            }
            _ => 0.0,
        };
        let ms = |x: u64| x as f64 / 1e6;
        Summary {
            count: v.len(),
            rate_hz,
            p50_ms: ms(quantile(&v, 0.5)),
            p99_ms: ms(quantile(&v, 0.99)),
            max_ms: ms(v.last().copied().unwrap_or(0)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_nearest_rank() {
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(quantile(&v, 0.5), 50);
        assert_eq!(quantile(&v, 0.99), 99);
        assert_eq!(quantile(&v, 1.0), 100);
        assert_eq!(quantile(&[7], 0.99), 7);
        assert_eq!(quantile(&[], 0.5), 0);
    }

    #[test]
    fn window_slides_and_rates() {
        let mut w = Window::new(1_000_000_000);
        for i in 0..11 {
            w.push(i * 100_000_000, 2_000_000);
        }
        let s = w.summary();
        assert_eq!(s.count, 11);
        assert!((s.rate_hz - 10.0).abs() < 1e-9);
        assert_eq!(s.p50_ms, 2.0);
        w.prune(2_500_000_000);
        assert_eq!(w.summary().count, 0);
    }
}
