//! Capture to published frame, the camera process's path after the ioctl: a side-by-side
//! 1280x480 frame (YUYV and MJPEG) delivered by an in-memory source at 30 fps and stamped at
//! delivery as a driver stamps its buffer → capture thread → latest-frame slot → decode, split,
//! rectify both eyes (the 640x480 rig of `tests/fixtures/rectify`) into a loaned iceoryx2
//! sample → publish (MJPEG rectified in bands straight from the decoded frame, `camera::bands`,
//! and for comparison with the eyes copied out first, the path before). Measured: buffer timestamp to publish, p50/p99/max, and its parts (decode
//! alone, rectify alone), beside a bare baseline in the same run: the same bytes copied into a
//! loaned sample of the same service and published (what any camera process pays at least).
//!
//! The parts alone run hot, back to back; the real path runs once per 33 ms with the caches
//! taken by whatever ran in between, so rectification is also timed cold (64 MB written
//! before each run), with both weight sets: the default [`Weights::InterTab`] (4-byte taps)
//! and [`Weights::PerPixel`] (12-byte taps).
//!
//! No V4L2 device is involved (none on CI machines): the driver's own transfer time comes on
//! top on a robot.
//!
//! `cargo bench -p camera --bench capture`. `CAPTURE_BENCH_FRAMES` (default 150 per format).

use camera::assemble::Assembler;
use camera::calib::StereoRig;
use camera::capture::Capture;
use camera::config::{CaptureConfig, PixelFormat};
use camera::decode::Decoder;
use camera::live::{Publisher, percentile};
use camera::rectify::{RectifyMap, Weights};
use camera::source::{MemoryOpener, MemorySource};
use iceoryx2::prelude::*;
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sender};
use shared_types::clock::monotonic_ns;
use shared_types::{ServiceNames, StereoFrame};
use std::path::Path;
use std::time::{Duration, Instant};

const W: usize = 1280;
const H: usize = 480;

fn scene() -> Vec<u8> {
    // Texture with edges and gradients, different per eye (JPEG sizes like a real scene's).
    let mut rgb = Vec::with_capacity(W * H * 3);
    for y in 0..H {
        for x in 0..W {
            let e = x % 640;
            let check = ((e / 24 + y / 24) % 2) as u8 * 90;
            let r = (e as f32 * 0.3 + (y as f32 * 0.05).sin() * 40.0) as u8;
            rgb.extend_from_slice(&[
                r.wrapping_add(check),
                (y / 2) as u8,
                check + (x / 640) as u8 * 60,
            ]);
        }
    }
    rgb
}

fn to_yuyv(rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(W * H * 2);
    for px in rgb.chunks_exact(6) {
        let y = |r: u8, g: u8, b: u8| {
            (16.0 + 0.257 * r as f32 + 0.504 * g as f32 + 0.098 * b as f32) as u8
        };
        let (r, g, b) = (px[0] as f32, px[1] as f32, px[2] as f32);
        let u = (128.0 - 0.148 * r - 0.291 * g + 0.439 * b) as u8;
        let v = (128.0 + 0.439 * r - 0.368 * g - 0.071 * b) as u8;
        out.extend_from_slice(&[y(px[0], px[1], px[2]), u, y(px[3], px[4], px[5]), v]);
    }
    out
}

fn to_mjpeg(rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, 85)
        .encode(rgb, W as u16, H as u16, jpeg_encoder::ColorType::Rgb)
        .expect("encode");
    out
}

fn camera_file(dir: &Path, format: &str, threads: usize, fixtures: &Path) -> CaptureConfig {
    let p = dir.join(format!("camera-{format}-{threads}.toml"));
    std::fs::write(
        &p,
        format!(
            r#"
[pose]
position = [0.2, -0.15, 1.3]
look_at = [0.85, -0.45, 0.55]
[capture]
layout = "side-by-side"
device = "memory"
format = "{format}"
width = {W}
height = {H}
fps = 30
threads = {threads}
[capture.calibration]
format = "ros"
files = [{:?}, {:?}]
"#,
            fixtures.join("ros_left.yaml"),
            fixtures.join("ros_right.yaml")
        ),
    )
    .expect("camera file");
    CaptureConfig::load(&p).expect("camera file")
}

fn pipeline(dir: &Path) -> PipelineConfig {
    let p = dir.join("pipeline.toml");
    std::fs::write(
        &p,
        "[pipeline]\nprefix = \"unused\"\n[services.stereo_frame]\ntype = \"StereoFrame\"\nqueue = \"latest\"\n",
    )
    .expect("pipeline file");
    PipelineConfig::load(&p).expect("pipeline file")
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

fn row(name: &str, v: &[u64]) -> [f64; 3] {
    let r = [
        ms(percentile(v, 0.5)),
        ms(percentile(v, 0.99)),
        ms(v.iter().copied().max().unwrap_or(0)),
    ];
    println!(
        "{name:<60} {:>9.3} {:>9.3} {:>9.3} {:>7}",
        r[0],
        r[1],
        r[2],
        v.len()
    );
    r
}

fn main() {
    let frames: usize = std::env::var("CAPTURE_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(150);
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/rectify");
    let dir = tempfile::tempdir().expect("tempdir");
    let rgb = scene();
    let pcfg = pipeline(dir.path());
    let names = ServiceNames::new(&format!("capbench_{}", std::process::id())).expect("names");
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .expect("node");
    let tx: Sender<StereoFrame> =
        Sender::open(&node, &pcfg, &names, "stereo_frame").expect("sender");
    let rx: Receiver<StereoFrame> =
        Receiver::open(&node, &pcfg, &names, "stereo_frame").expect("receiver");
    println!(
        "capture to publish, side-by-side {W}x{H} at 30 fps, two 640x480 rgb8 eyes rectified, {frames} frames per format"
    );
    println!(
        "{:<60} {:>9} {:>9} {:>9} {:>7}",
        "ms", "p50", "p99", "max", "n"
    );
    let mut summary = Vec::new();
    for (fmt, data) in [("YUYV", to_yuyv(&rgb)), ("MJPG", to_mjpeg(&rgb))] {
        let cfg = camera_file(dir.path(), fmt, 2, &fixtures);
        let rig = StereoRig::from_ros_files(&cfg.calibration.files[0], &cfg.calibration.files[1])
            .expect("fixture rig");

        // The parts, alone, on the same frame.
        let format = if fmt == "YUYV" {
            PixelFormat::Yuyv
        } else {
            PixelFormat::Mjpg
        };
        let mut dec = Decoder::new(format, W as u32, H as u32, cfg.encoding);
        let n = 640 * 480 * 3;
        let (mut l, mut r) = (vec![0u8; n], vec![0u8; n]);
        let mut out = vec![0u8; n];
        let map = RectifyMap::new(&rig.left, 640, 480, 640, 480);
        let (mut t_dec, mut t_rect, mut t_bare) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..frames.min(100) {
            let t = Instant::now();
            dec.decode_split(&data, &mut l, &mut r).expect("decode");
            t_dec.push(t.elapsed().as_nanos() as u64);
            let t = Instant::now();
            map.remap(&l, 3, &mut out);
            map.remap(&r, 3, &mut out);
            t_rect.push(t.elapsed().as_nanos() as u64);
            // Bare baseline: the decoded eyes copied into a loaned sample and published.
            let t = Instant::now();
            // SAFETY: both eyes are copied over the whole payload.
            unsafe {
                tx.publish_overwriting(2 * n, |_, d: &mut [u8]| {
                    d[..n].copy_from_slice(&l);
                    d[n..].copy_from_slice(&r);
                    Ok::<_, std::convert::Infallible>(())
                })
            }
            .expect("publish")
            .expect("fill");
            t_bare.push(t.elapsed().as_nanos() as u64);
            while rx.receive().expect("receive").is_some() {}
        }

        // Rectification cold, as in the real path: both eyes' maps, each weight set.
        let mut evict = vec![0u8; 64 << 20];
        let mut t_cold = Vec::new();
        for w in [Weights::InterTab, Weights::PerPixel] {
            let maps =
                [&rig.left, &rig.right].map(|e| RectifyMap::with_weights(e, 640, 480, 640, 480, w));
            let mut t = Vec::new();
            for k in 0..frames.min(60) {
                evict.fill(k as u8);
                std::hint::black_box(&evict);
                let s = Instant::now();
                maps[0].remap(&l, 3, &mut out);
                maps[1].remap(&r, 3, &mut out);
                t.push(s.elapsed().as_nanos() as u64);
            }
            t_cold.push((w, t));
        }
        drop(evict);

        // The whole path through the capture thread, two threads and one; MJPEG also with the
        // eyes copied out of the decoded frame before rectifying (the path before `bands`).
        let mut whole_runs = Vec::new();
        // (each pair back to back, the reference first, so a load that comes and goes on a
        // shared machine weighs on both alike)
        let in_frames: &[bool] = if fmt == "MJPG" {
            &[false, true]
        } else {
            &[true]
        };
        for (threads, in_frame) in [2, 1]
            .into_iter()
            .flat_map(|t| in_frames.iter().map(move |&o| (t, o)))
        {
            let cfg = camera_file(dir.path(), fmt, threads, &fixtures);
            let mut assembler = Assembler::new(&cfg, &rig, cfg.pose);
            if !in_frame {
                assembler.copy_eyes_out();
            }
            let src =
                MemorySource::new("memory", []).repeating(data.clone(), Duration::from_millis(33));
            let mut capture = Capture::start(
                vec![Box::new(MemoryOpener::new("memory", [Some(src)]))],
                camera::process::timing(&cfg),
            )
            .expect("capture");
            let mut publisher = Publisher::new();
            let mut arrival = Vec::new();
            while (publisher.seq() as usize) < frames {
                publisher
                    .step(
                        &mut capture,
                        &mut assembler,
                        &tx,
                        Duration::from_millis(200),
                    )
                    .expect("step");
                while let Some(s) = rx.receive().expect("receive") {
                    arrival.push(monotonic_ns().saturating_sub(s.user_header().header.capture_ns));
                }
            }
            let report = publisher.report(&capture);
            capture.stop();
            whole_runs.push((threads, in_frame, report, arrival));
        }
        println!("{fmt}:");
        let mut whole = [0.0; 3];
        for (threads, in_frame, report, arrival) in &whole_runs {
            let how = if *in_frame { "" } else { ", eyes copied out" };
            let r = row(
                &format!("  buffer timestamp -> published, {threads} thread(s){how}"),
                &report.latency_ns,
            );
            row(
                &format!("  ... -> received by a subscriber, {threads}{how}"),
                arrival,
            );
            if *threads == 2 && *in_frame {
                whole = r;
            }
            if report.counters.overwritten + report.counters.stale > 0 {
                println!(
                    "  ({} overwritten, {} stale)",
                    report.counters.overwritten, report.counters.stale
                );
            }
        }
        let d = row("  decode + split alone (one thread)", &t_dec);
        let rr = row("  rectify both eyes alone (one thread)", &t_rect);
        for (w, t) in &t_cold {
            row(&format!("  ... cold caches, {w:?}"), t);
        }
        let b = row("  bare: copy both eyes into a sample + publish", &t_bare);
        println!(
            "  ratio capture->publish p50 (2 threads) / bare publish p50: {:.1}x",
            whole[0] / b[0].max(1e-9)
        );
        summary.push(serde_json::json!({
            "format": fmt, "capture_to_publish_ms": whole, "decode_ms": d, "rectify_ms": rr,
            "bare_publish_ms": b, "jpeg_bytes": if fmt == "MJPG" { data.len() } else { 0 },
        }));
    }
    if let Ok(p) = std::env::var("CAPTURE_BENCH_JSON") {
        let _ = std::fs::write(
            p,
            serde_json::to_string_pretty(&summary).unwrap_or_default(),
        );
    }
}
