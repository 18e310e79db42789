//! Percentiles and ratios of the measured hops.

use serde::Serialize;

#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Latency {
    pub samples: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl Latency {
    pub fn of(ns: &[u64]) -> Latency {
        let mut v = ns.to_vec();
        v.sort_unstable();
        let q = |q: f64| {
            if v.is_empty() {
                return 0.0;
            }
            let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
            v[rank - 1] as f64 / 1e3
        };
        Latency {
            samples: v.len(),
            p50_us: q(0.5),
            p99_us: q(0.99),
            max_us: v.last().map_or(0.0, |x| *x as f64 / 1e3),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct SizeReport {
    pub label: String,
    pub bytes: usize,
    pub raw: Latency,
    pub runtime: Latency,
    /// runtime / raw.
    pub ratio_p50: f64,
    pub ratio_p99: f64,
    /// Every hop measured (µs), for plots; not in the JSON report.
    #[serde(skip)]
    pub raw_us: Vec<f64>,
    #[serde(skip)]
    pub runtime_us: Vec<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct HopReport {
    pub sizes: Vec<SizeReport>,
    pub interval_us: u64,
}

impl HopReport {
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "one IPC hop, publisher process -> subscriber process (WaitSet wake-up), one sample every {} us",
            self.interval_us
        );
        let _ = writeln!(
            s,
            "{:<22} {:>8} | {:>9} {:>9} {:>9} | {:>9} {:>9} {:>9} | {:>6} {:>6}",
            "payload", "samples", "raw p50", "p99", "max", "rt p50", "p99", "max", "x p50", "x p99"
        );
        for r in &self.sizes {
            let _ = writeln!(
                s,
                "{:<22} {:>8} | {:>7.1}us {:>7.1}us {:>7.1}us | {:>7.1}us {:>7.1}us {:>7.1}us | {:>6.2} {:>6.2}",
                r.label,
                r.runtime.samples,
                r.raw.p50_us,
                r.raw.p99_us,
                r.raw.max_us,
                r.runtime.p50_us,
                r.runtime.p99_us,
                r.runtime.max_us,
                r.ratio_p50,
                r.ratio_p99
            );
        }
        s
    }
}
