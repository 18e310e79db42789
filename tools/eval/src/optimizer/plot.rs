//! Fig. 5 as a PNG: (a) solution quality, (b) computation time (log scale, so brute force and
//! the hierarchical search fit beside the rest rather than being left out as in the paper).

use std::path::Path;

use plotters::prelude::*;

use crate::optimizer::report::EvalReport;

/// A chart that cannot be drawn.
#[derive(Debug, thiserror::Error)]
#[error("plot {path}: {message}")]
pub struct PlotError {
    path: String,
    message: String,
}

/// Draw `report` to `path` (PNG, 1400 × 560).
pub fn plot_fig5(report: &EvalReport, path: &Path) -> Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (1600, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (left, right) = root.split_horizontally(800);
    let names: Vec<&str> = report
        .algorithms
        .iter()
        .map(|s| s.algorithm.short())
        .collect();
    let n = names.len();
    let label = |v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
            names.get(*i).copied().unwrap_or("").to_string()
        }
        SegmentValue::Last => String::new(),
    };
    let colour = |i: usize| Palette99::pick(i).filled();

    let mut a = ChartBuilder::on(&left)
        .caption("(a) solution quality", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(60)
        .y_label_area_size(60)
        .build_cartesian_2d((0..n.max(1) - 1).into_segmented(), 0.0..105.0)
        .map_err(|e| err(&e))?;
    a.configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&label)
        .x_label_style(("sans-serif", 13))
        .y_desc("quality (% of best)")
        .draw()
        .map_err(|e| err(&e))?;
    a.draw_series(report.algorithms.iter().enumerate().map(|(i, s)| {
        let mut bar = Rectangle::new(
            [
                (SegmentValue::Exact(i), 0.0),
                (SegmentValue::Exact(i + 1), s.quality_mean_pct),
            ],
            colour(i),
        );
        bar.set_margin(0, 0, 6, 6);
        bar
    }))
    .map_err(|e| err(&e))?;

    let times: Vec<f64> = report
        .algorithms
        .iter()
        .map(|s| s.time_median_s.max(1e-6))
        .collect();
    let hi = times.iter().copied().fold(1e-3, f64::max) * 3.0;
    let lo = times.iter().copied().fold(hi, f64::min) / 3.0;
    let mut b = ChartBuilder::on(&right)
        .caption("(b) computation time (median)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d((0..n.max(1) - 1).into_segmented(), (lo..hi).log_scale())
        .map_err(|e| err(&e))?;
    b.configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&label)
        .x_label_style(("sans-serif", 13))
        .y_desc("time (s)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(|e| err(&e))?;
    b.draw_series(times.iter().enumerate().map(|(i, t)| {
        let mut bar = Rectangle::new(
            [
                (SegmentValue::Exact(i), lo),
                (SegmentValue::Exact(i + 1), *t),
            ],
            colour(i),
        );
        bar.set_margin(0, 0, 6, 6);
        bar
    }))
    .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
