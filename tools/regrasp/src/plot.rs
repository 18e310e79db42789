//! Latency distributions as PNG: one panel per case, the empirical CDF of each series on a
//! log time axis, with p50 and p99 marked. A tail shows where a table of percentiles cannot.

use std::path::Path;

use anyhow::{Context as _, Result};
use plotters::prelude::*;

/// One measured series: its name and its samples (µs).
pub struct Series<'a> {
    pub name: &'a str,
    pub samples_us: &'a [f64],
}

/// One panel: a title and the series compared on it.
pub struct Panel<'a> {
    pub title: String,
    pub series: Vec<Series<'a>>,
}

/// Sorted finite positive samples of a series.
fn sorted(samples: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = samples
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// Draw `panels` side by side into `path` (PNG).
pub fn latency_cdfs(path: &Path, caption: &str, panels: &[Panel<'_>]) -> Result<()> {
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let width = 620 * panels.len().max(1) as u32;
        let root = BitMapBackend::new(path, (width, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(caption, ("sans-serif", 22))?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (panel, area) in panels.iter().zip(areas) {
            let data: Vec<Vec<f64>> = panel.series.iter().map(|s| sorted(s.samples_us)).collect();
            let lo = data
                .iter()
                .filter_map(|v| v.first())
                .copied()
                .fold(f64::INFINITY, f64::min);
            let hi = data
                .iter()
                .filter_map(|v| v.last())
                .copied()
                .fold(0.0, f64::max);
            let (lo, hi) = if lo.is_finite() && hi > lo {
                (lo / 1.2, hi * 1.2)
            } else {
                (1.0, 10.0)
            };
            let mut chart = ChartBuilder::on(&area)
                .caption(&panel.title, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(55)
                .build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0)?;
            chart
                .configure_mesh()
                .x_desc("latency (µs, log scale)")
                .y_desc("fraction of samples ≤ latency")
                .x_label_formatter(&|v| {
                    if *v >= 10.0 {
                        format!("{v:.0}")
                    } else {
                        format!("{v:.2}")
                    }
                })
                .draw()?;
            for (i, (s, v)) in panel.series.iter().zip(&data).enumerate() {
                if v.is_empty() {
                    continue;
                }
                let colour = Palette99::pick(i).to_rgba();
                let n = v.len() as f64;
                let (p50, p99) = (percentile(v, 0.5), percentile(v, 0.99));
                chart
                    .draw_series(LineSeries::new(
                        v.iter().enumerate().map(|(k, x)| (*x, (k + 1) as f64 / n)),
                        colour.stroke_width(2),
                    ))?
                    .label(format!("{}: p50 {p50:.1}, p99 {p99:.1} µs", s.name))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                chart.draw_series(
                    [(p50, 0.5), (p99, 0.99)]
                        .into_iter()
                        .map(|p| Circle::new(p, 4, colour.filled())),
                )?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
        Ok(())
    };
    draw()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("drawing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_png_with_two_panels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cdf.png");
        let a: Vec<f64> = (1..500).map(|i| 10.0 + i as f64 * 0.1).collect();
        let b: Vec<f64> = (1..500).map(|i| 12.0 + i as f64 * 0.2).collect();
        let panels = [
            Panel {
                title: "one".into(),
                series: vec![
                    Series {
                        name: "a",
                        samples_us: &a,
                    },
                    Series {
                        name: "b",
                        samples_us: &b,
                    },
                ],
            },
            Panel {
                title: "empty".into(),
                series: vec![Series {
                    name: "none",
                    samples_us: &[],
                }],
            },
        ];
        latency_cdfs(&path, "test", &panels).unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), (1240, 480));
        // something was drawn besides the white background
        assert!(img.to_rgb8().pixels().any(|p| p.0 != [255, 255, 255]));
    }

    #[test]
    fn percentiles_use_the_nearest_rank() {
        let v = sorted(&[5.0, 1.0, f64::NAN, 3.0, 2.0, 4.0, -1.0]);
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.99), 5.0);
    }
}
