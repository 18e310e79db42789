//! `regrasp camera list` and `regrasp camera check`: which cameras the robot PC sees, and how
//! the configured one behaves, before the pipeline runs on it.

use anyhow::{Context as _, Result};
use camera::check::{CheckReport, check};
use camera::config::CaptureConfig;
use camera::v4l2::{self, DeviceInfo};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Debug, clap::Subcommand)]
pub enum Camera {
    /// The V4L2 devices: card, driver, bus, and each format with its sizes and frame rates.
    List(ListArgs),
    /// Open the configured camera, capture a few seconds, and print the rate, frames dropped
    /// by the driver, frames that did not decode, timestamp jitter and (two devices) the offset
    /// between the eyes. Needs no calibration.
    Check(CheckArgs),
}

#[derive(Debug, clap::Args)]
pub struct ListArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Camera file with a `[capture]` section.
    #[arg(long, default_value = "config/camera.toml")]
    pub camera: PathBuf,
    /// Seconds to capture.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(c: Camera) -> Result<ExitCode> {
    match c {
        Camera::List(a) => list(&a),
        Camera::Check(a) => run_check(&a),
    }
}

fn print_device(d: &DeviceInfo) {
    println!("{}  {} ({}, {})", d.path.display(), d.card, d.driver, d.bus);
    if !d.capture {
        println!("    no video capture (a metadata node)");
        return;
    }
    for f in &d.formats {
        println!("    {} ({})", f.fourcc, f.description);
        for (size, rates) in &f.sizes {
            let rates: Vec<String> = rates.iter().map(|r| format!("{r:.0}")).collect();
            if rates.is_empty() {
                println!("        {size}");
            } else {
                println!("        {size} at {} fps", rates.join(", "));
            }
        }
    }
}

fn list(a: &ListArgs) -> Result<ExitCode> {
    anyhow::ensure!(
        v4l2::SUPPORTED,
        "this regrasp was built without V4L2 support (the camera crate's default `v4l2` feature; it needs libclang: apt install libclang-dev)"
    );
    let nodes = v4l2::device_nodes();
    let mut devices = Vec::new();
    for n in &nodes {
        match v4l2::describe_device(n) {
            Ok(d) => devices.push(d),
            Err(e) => eprintln!("{e}"),
        }
    }
    if a.json {
        let v: Vec<_> = devices
            .iter()
            .map(|d| {
                serde_json::json!({
                    "path": d.path, "card": d.card, "driver": d.driver, "bus": d.bus,
                    "capture": d.capture,
                    "formats": d.formats.iter().map(|f| serde_json::json!({
                        "fourcc": f.fourcc, "description": f.description,
                        "sizes": f.sizes.iter().map(|(s, r)| serde_json::json!({"size": s, "fps": r})).collect::<Vec<_>>(),
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        super::common::print_json(&v)?;
    } else if nodes.is_empty() {
        println!(
            "no /dev/video* devices (is the camera plugged in, and is its driver, e.g. uvcvideo, loaded?)"
        );
    } else {
        for d in &devices {
            print_device(d);
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn print_report(r: &CheckReport) {
    println!("captured {:.1} s", r.seconds);
    for d in &r.devices {
        println!("{}:", d.device);
        println!("    frames            {} ({:.2} fps)", d.frames, d.fps);
        println!(
            "    interval          p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; jitter p99 {:.2} ms",
            d.interval_ms[0], d.interval_ms[1], d.interval_ms[2], d.jitter_p99_ms
        );
        println!(
            "    delivery          p50 {:.2} ms, p99 {:.2} ms (dequeue − buffer timestamp)",
            d.delivery_ms[0], d.delivery_ms[1]
        );
        println!("    dropped by driver {}", d.driver_dropped);
        println!(
            "    corrupt           {} flagged, {} did not decode{}",
            d.flagged_corrupt,
            d.decode_failures,
            d.first_decode_error
                .as_deref()
                .map(|e| format!(" (first: {e})"))
                .unwrap_or_default()
        );
        for e in &d.errors {
            println!("    error             {e}");
        }
    }
    if let Some(p) = r.pair_offset_ms {
        println!(
            "left/right offset    p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            p[0], p[1], p[2]
        );
    }
}

fn run_check(a: &CheckArgs) -> Result<ExitCode> {
    anyhow::ensure!(
        a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0,
        "--seconds must be in (0, 3600], got {}",
        a.seconds
    );
    let cfg = CaptureConfig::load(&a.camera)?;
    eprintln!(
        "camera check: {} {}x{} {} at {} fps for {} s ...",
        cfg.devices()
            .iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(" + "),
        cfg.width,
        cfg.height,
        cfg.format,
        cfg.fps,
        a.seconds
    );
    let report = check(
        camera::process::openers(&cfg),
        cfg.format,
        cfg.width,
        cfg.height,
        Duration::from_secs_f64(a.seconds),
    )
    .with_context(|| format!("camera file {}", a.camera.display()))?;
    if a.json {
        super::common::print_json(&report)?;
    } else {
        print_report(&report);
    }
    let healthy = report
        .devices
        .iter()
        .all(|d| d.frames > 0 && d.errors.is_empty());
    Ok(if healthy {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
