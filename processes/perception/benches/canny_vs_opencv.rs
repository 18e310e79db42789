//! Side-by-side with OpenCV's `cv2.Canny(img, low, high, apertureSize=3, L2gradient)` and
//! `imageproc::edges::canny`, single thread, on a 640x480 grey frame (Adirondack centre crop,
//! or a generated image without `../shared/data`) and on its 240x200 centre crop (a typical
//! object crop), with L1 and L2 magnitudes, thresholds 50 / 150 (`CannyParams::default()`).
//!
//! All three get the same grey bytes (ours, written to a temp dir as PNG); OpenCV runs in
//! `benches/opencv_canny.py` as a subprocess (timing each call with `perf_counter_ns`) and
//! writes its edge map as PNG, which is compared with ours pixel by pixel (fraction of
//! identical pixels, F-measure of the edge pixels). imageproc blurs (σ 1.4) and always uses L2
//! magnitudes, so its edges are not compared, only timed (the same call in the L1 and L2 rows).
//!
//! Timing: per case, `ROUNDS` interleaved rounds (ours, imageproc, OpenCV) of `repeat / ROUNDS`
//! runs each, after a warm-up; medians, minima and p99 over all runs; ratios are of medians.
//!
//! `cargo bench -p perception --bench canny_vs_opencv`. Environment: `CANNY_BENCH_REPEAT`
//! (timed runs of ours and OpenCV per case, default 300; imageproc gets a tenth, at least 10),
//! `PYTHON` (default `python3`), `CANNY_BENCH_JSON` (path: also write the rows as JSON).

mod common;

use perception::canny::{CannyParams, CannyScratch, canny};
use serde::Serialize;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

const ROUNDS: usize = 5;

#[derive(Debug, Serialize)]
struct Stats {
    median_ms: f64,
    min_ms: f64,
    p99_ms: f64,
    runs: usize,
}

#[derive(Debug, Serialize)]
struct Row {
    case: String,
    width: usize,
    height: usize,
    l2_gradient: bool,
    low: f32,
    high: f32,
    ours: Stats,
    opencv: Stats,
    imageproc: Stats,
    identical_pixels: f64,
    edge_f_measure: f64,
    edges_ours: usize,
    edges_opencv: usize,
}

fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".into())
}

fn check_python() -> Result<String, String> {
    let out = Command::new(python())
        .args(["-c", "import cv2, numpy; print(cv2.__version__)"])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python()))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).trim().to_string());
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn stats(v: &[f64]) -> Stats {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let median = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    // nearest rank
    let p99 = s[((0.99 * n as f64).ceil() as usize).clamp(1, n) - 1];
    Stats {
        median_ms: median,
        min_ms: s[0],
        p99_ms: p99,
        runs: n,
    }
}

struct CvRun {
    times_ms: Vec<f64>,
    edges: Vec<u8>,
}

fn run_opencv(
    script: &Path,
    png: &Path,
    p: &CannyParams,
    repeat: usize,
    out: &Path,
) -> Result<CvRun, String> {
    let mut cmd = Command::new(python());
    // numpy's BLAS threads would otherwise spin next to the timed calls
    cmd.env("OPENBLAS_NUM_THREADS", "1")
        .env("OMP_NUM_THREADS", "1")
        .arg(script)
        .args(["--image", &png.display().to_string()])
        .args(["--low", &p.low.to_string(), "--high", &p.high.to_string()])
        .args(["--threads", "1", "--repeat", &repeat.to_string()])
        .args(["--out", &out.display().to_string()]);
    if p.l2_gradient {
        cmd.arg("--l2");
    }
    let o = cmd
        .output()
        .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
    if !o.status.success() {
        return Err(format!(
            "opencv_canny.py failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)
        .map_err(|e| format!("bad JSON from opencv_canny.py: {e}"))?;
    let times_ms = v["times_ms"]
        .as_array()
        .ok_or("no times_ms in opencv_canny.py output")?
        .iter()
        .filter_map(|t| t.as_f64())
        .collect();
    let edges = image::open(out)
        .map_err(|e| format!("cannot read {}: {e}", out.display()))?
        .to_luma8()
        .into_raw();
    Ok(CvRun { times_ms, edges })
}

/// Fraction of identical pixels and F-measure of the edge pixels (255) of `a` against `b`.
fn agreement(a: &[u8], b: &[u8]) -> (f64, f64, usize, usize) {
    let same = a.iter().zip(b).filter(|(x, y)| x == y).count();
    let ea = a.iter().filter(|&&v| v != 0).count();
    let eb = b.iter().filter(|&&v| v != 0).count();
    let both = a
        .iter()
        .zip(b)
        .filter(|(x, y)| **x != 0 && **y != 0)
        .count();
    let f = if ea + eb == 0 {
        1.0
    } else {
        2.0 * both as f64 / (ea + eb) as f64
    };
    (same as f64 / a.len() as f64, f, ea, eb)
}

fn main() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let script = manifest.join("benches/opencv_canny.py");
    let cv_version = match check_python() {
        Ok(v) => v,
        Err(e) => {
            println!(
                "canny_vs_opencv: OpenCV for Python is not available ({e}).\nInstall it with:\n    pip install opencv-python-headless numpy\nNothing to compare; exiting."
            );
            return;
        }
    };
    let repeat: usize = std::env::var("CANNY_BENCH_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300)
        .max(ROUNDS);
    let per = repeat.div_ceil(ROUNDS);
    let per_ip = (per / 10).max(2);
    let tmp = std::env::temp_dir().join(format!("canny-vs-opencv-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");

    let frame = common::frame_640x480();
    let crop = frame.centre_crop(240, 200);
    println!(
        "canny_vs_opencv: OpenCV {cv_version} cv2.Canny apertureSize 3, 1 thread; imageproc::edges::canny (blur σ 1.4, L2); ours perception::canny"
    );
    println!(
        "                 {ROUNDS} interleaved rounds of {per} runs (imageproc {per_ip}) after a warm-up; times in ms"
    );

    let mut rows = Vec::new();
    for img in [&frame, &crop] {
        let (w, h) = (img.width, img.height);
        let png = tmp.join(format!("gray_{w}x{h}.png"));
        image::GrayImage::from_raw(w as u32, h as u32, img.data.clone())
            .expect("image")
            .save(&png)
            .expect("write png");
        let gi = image::GrayImage::from_raw(w as u32, h as u32, img.data.clone()).expect("image");
        for l2 in [false, true] {
            let p = CannyParams {
                l2_gradient: l2,
                ..CannyParams::default()
            };
            let cv_png = tmp.join(format!("cv_{w}x{h}_{l2}.png"));
            let mut sc = CannyScratch::default();
            let mut out = vec![0u8; w * h];
            canny(&img.data, w, h, &p, &mut sc, &mut out).expect("canny"); // warm-up
            let _ = imageproc::edges::canny(&gi, p.low, p.high);
            let (mut t_ours, mut t_ip, mut t_cv) = (Vec::new(), Vec::new(), Vec::new());
            let mut cv_edges = Vec::new();
            for _ in 0..ROUNDS {
                for _ in 0..per {
                    let s = Instant::now();
                    canny(&img.data, w, h, &p, &mut sc, &mut out).expect("canny");
                    t_ours.push(s.elapsed().as_secs_f64() * 1e3);
                    std::hint::black_box(&out);
                }
                for _ in 0..per_ip {
                    let s = Instant::now();
                    let e = imageproc::edges::canny(&gi, p.low, p.high);
                    t_ip.push(s.elapsed().as_secs_f64() * 1e3);
                    std::hint::black_box(&e);
                }
                match run_opencv(&script, &png, &p, per, &cv_png) {
                    Ok(r) => {
                        t_cv.extend(r.times_ms);
                        cv_edges = r.edges;
                    }
                    Err(e) => {
                        eprintln!("canny_vs_opencv: {e}");
                        std::process::exit(1);
                    }
                }
            }
            assert_eq!(cv_edges.len(), w * h, "OpenCV edge map size");
            let (same, f, eo, ec) = agreement(&out, &cv_edges);
            rows.push(Row {
                case: format!("{} {}", img.label, if l2 { "L2" } else { "L1" }),
                width: w,
                height: h,
                l2_gradient: l2,
                low: p.low,
                high: p.high,
                ours: stats(&t_ours),
                opencv: stats(&t_cv),
                imageproc: stats(&t_ip),
                identical_pixels: same,
                edge_f_measure: f,
                edges_ours: eo,
                edges_opencv: ec,
            });
        }
    }

    for r in &rows {
        println!("\n{}: thresholds {} / {}", r.case, r.low, r.high);
        println!(
            "  {:<10} {:>9} {:>9} {:>9} {:>6} {:>10}",
            "", "median", "min", "p99", "runs", "/ OpenCV"
        );
        for (name, s) in [
            ("ours", &r.ours),
            ("OpenCV", &r.opencv),
            ("imageproc", &r.imageproc),
        ] {
            println!(
                "  {:<10} {:>9.3} {:>9.3} {:>9.3} {:>6} {:>10.2}",
                name,
                s.median_ms,
                s.min_ms,
                s.p99_ms,
                s.runs,
                s.median_ms / r.opencv.median_ms
            );
        }
        println!(
            "  agreement with OpenCV: {:.4} % identical pixels, edge F-measure {:.4} ({} edge pixels ours, {} OpenCV)",
            100.0 * r.identical_pixels,
            r.edge_f_measure,
            r.edges_ours,
            r.edges_opencv
        );
    }
    println!("\nsummary (median ms; ratios of medians, < 1 is faster than OpenCV)");
    println!(
        "{:<52} {:>8} {:>8} {:>9} {:>8} {:>9} {:>10} {:>8}",
        "case", "ours", "OpenCV", "imageproc", "ours/cv", "ip/cv", "identical", "F"
    );
    for r in &rows {
        println!(
            "{:<52} {:>8.3} {:>8.3} {:>9.3} {:>8.2} {:>9.1} {:>9.4}% {:>8.4}",
            r.case,
            r.ours.median_ms,
            r.opencv.median_ms,
            r.imageproc.median_ms,
            r.ours.median_ms / r.opencv.median_ms,
            r.imageproc.median_ms / r.opencv.median_ms,
            100.0 * r.identical_pixels,
            r.edge_f_measure
        );
    }
    if let Ok(p) = std::env::var("CANNY_BENCH_JSON") {
        std::fs::write(&p, serde_json::to_string_pretty(&rows).expect("json")).expect("write json");
        println!("rows written to {p}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
