//! Side-by-side with OpenCV's StereoSGBM (MODE_SGBM_3WAY, block 5, P1 = 8·25, P2 = 32·25, same
//! disparity range) on the Middlebury pairs in `../shared/data/stereo` and on a 640x480 pair
//! (Adirondack, 718x496, centre-cropped to 640x480, 64 disparities), with 1 and 2 threads.
//!
//! Two configurations are scored: `filtered` (timed; OpenCV with the filters of its
//! `stereo_match` sample: uniquenessRatio 10, disp12MaxDiff 1, speckle 100 px / 2 px,
//! preFilterCap 63; ours with `SgmParams::default()`) and `raw` (accuracy only; OpenCV with
//! uniqueness, left-right check and speckle filter off; ours with the same three off).
//!
//! Both matchers get the same gray images (ours, written to a temp dir as PNG); OpenCV runs in
//! `benches/opencv_sgbm.py` as a subprocess, writes its disparity as PFM, and both maps are
//! scored by `eval::stereo::score` (bad-2 on non-occluded pixels, invalid = bad).
//!
//! Timing: for each thread count, 3 interleaved rounds (ours, then OpenCV) of `repeat/3` runs
//! each; medians (and minima) over all rounds; time ratios are ours / OpenCV medians.
//!
//! `cargo bench -p eval --bench vs_opencv`. Environment: `STEREO_BENCH_REPEAT` (timed runs per
//! configuration, default 21), `STEREO_BENCH_ONLY` (substring filter on scene names),
//! `PYTHON` (default `python3`), `STEREO_BENCH_JSON` (path: also write all rows as JSON).

use eval::stereo::imgio::{Image8, save_png};
use eval::stereo::{Scene, median, score};
use recording::middlebury::pfm;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;
use stereo::{SgmMatcher, SgmParams};

#[derive(Debug, Serialize)]
struct Row {
    scene: String,
    bad2_ours_raw: f64,
    bad2_opencv_raw: f64,
    width: usize,
    height: usize,
    ndisp: usize,
    bad2_ours: f64,
    bad2_opencv: f64,
    bad1_ours: f64,
    bad1_opencv: f64,
    density_ours: f64,
    density_opencv: f64,
    times: Vec<Timing>,
}

#[derive(Debug, Serialize)]
struct Timing {
    threads: usize,
    ours_median_ms: f64,
    opencv_median_ms: f64,
    ours_min_ms: f64,
    opencv_min_ms: f64,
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

struct CvRun {
    times_ms: Vec<f64>,
    disp: Vec<f32>,
}

/// Interleaved timing rounds: each round times ours then OpenCV, so a change of load on the
/// shared machine hits both.
const ROUNDS: usize = 3;

fn min_of(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

const CV_FILTERED: [&str; 8] = [
    "--uniqueness",
    "10",
    "--disp12",
    "1",
    "--speckle-window",
    "100",
    "--speckle-range",
    "2",
];
const CV_RAW: [&str; 6] = [
    "--uniqueness",
    "0",
    "--disp12",
    "-1",
    "--speckle-window",
    "0",
];

fn raw_params() -> SgmParams {
    SgmParams {
        uniqueness_ratio: 0,
        lr_max_diff: None,
        speckle_window: 0,
        ..SgmParams::default()
    }
}

#[allow(clippy::too_many_arguments)]
fn run_opencv(
    script: &Path,
    left: &Path,
    right: &Path,
    ndisp: usize,
    threads: usize,
    repeat: usize,
    out: &Path,
    extra: &[&str],
) -> Result<CvRun, String> {
    let o = Command::new(python())
        .arg(script)
        .args(extra)
        .args([
            "--left",
            &left.display().to_string(),
            "--right",
            &right.display().to_string(),
        ])
        .args([
            "--ndisp",
            &ndisp.to_string(),
            "--threads",
            &threads.to_string(),
            "--repeat",
            &repeat.to_string(),
        ])
        .args(["--out", &out.display().to_string()])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
    if !o.status.success() {
        return Err(format!(
            "opencv_sgbm.py failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)
        .map_err(|e| format!("bad JSON from opencv_sgbm.py: {e}"))?;
    let times_ms: Vec<f64> = v["times_ms"]
        .as_array()
        .ok_or("no times_ms in opencv_sgbm.py output")?
        .iter()
        .filter_map(|t| t.as_f64())
        .collect();
    let disp = pfm::read(out).map_err(|e| e.to_string())?.data;
    Ok(CvRun { times_ms, disp })
}

fn ours(
    scene: &Scene,
    left: &Image8,
    right: &Image8,
    ndisp: usize,
    threads: usize,
    repeat: usize,
    params: SgmParams,
) -> (Vec<f64>, Vec<f32>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let mut m = SgmMatcher::new(scene.width, scene.height, ndisp, params).expect("matcher");
    let mut disp = vec![0f32; scene.width * scene.height];
    pool.install(|| {
        m.compute(&left.data, &right.data, &mut disp)
            .expect("compute"); // warm-up
        let mut t = Vec::with_capacity(repeat);
        for _ in 0..repeat {
            let s = Instant::now();
            m.compute(&left.data, &right.data, &mut disp)
                .expect("compute");
            t.push(s.elapsed().as_secs_f64() * 1e3);
        }
        (t, disp)
    })
}

fn scenes(root: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for group in ["middlebury2014_Q", "middlebury2001", "middlebury2003"] {
        if let Ok(rd) = std::fs::read_dir(root.join(group)) {
            let mut dirs: Vec<PathBuf> = rd
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect();
            dirs.sort();
            v.extend(dirs);
        }
    }
    v
}

fn main() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let root = manifest.join("../../../shared/data/stereo");
    let script = manifest.join("benches/opencv_sgbm.py");
    if !root.is_dir() {
        println!(
            "vs_opencv: no Middlebury data at {}; nothing to compare",
            root.display()
        );
        return;
    }
    let cv_version = match check_python() {
        Ok(v) => v,
        Err(e) => {
            eprintln!(
                "vs_opencv: OpenCV for Python is not available ({e}).\nInstall it with:\n    pip install opencv-python-headless numpy"
            );
            std::process::exit(1);
        }
    };
    let repeat: usize = std::env::var("STEREO_BENCH_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(21)
        .max(1);
    let only = std::env::var("STEREO_BENCH_ONLY").ok();
    let tmp = std::env::temp_dir().join(format!("stereo-vs-opencv-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let probe = SgmMatcher::new(64, 8, 16, SgmParams::default()).expect("matcher");
    println!(
        "vs_opencv: OpenCV {cv_version} StereoSGBM MODE_SGBM_3WAY block 5 P1 200 P2 800 uniqueness 10 disp12MaxDiff 1 speckle 100/2 preFilterCap 63 (gray)"
    );
    println!(
        "           ours: {:?}, kernels {:?}; medians of {repeat} runs after one warm-up",
        SgmParams::default(),
        probe.isa()
    );
    println!(
        "           raw config: OpenCV {CV_RAW:?}; ours uniqueness 0, no left-right check, no speckle filter"
    );

    let mut list: Vec<(Scene, String)> = Vec::new();
    for dir in scenes(&root) {
        match Scene::load(&dir) {
            Ok(s) => {
                let label = format!(
                    "{}/{}",
                    dir.parent()
                        .and_then(|p| p.file_name())
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_default(),
                    s.name
                );
                list.push((s, label));
            }
            Err(e) => eprintln!("vs_opencv: skipping {}: {e}", dir.display()),
        }
    }
    if let Some(ad) = list
        .iter()
        .find(|(s, _)| s.name == "Adirondack")
        .map(|(s, _)| s.clone())
        && let Some(mut c) = ad.crop((ad.width - 640) / 2, (ad.height - 480) / 2, 640, 480)
    {
        {
            c.ndisp = 64;
            let label = format!(
                "640x480 (Adirondack 718x496 centre crop at x={} y={}, 64 disp)",
                (ad.width - 640) / 2,
                (ad.height - 480) / 2
            );
            list.push((c, label));
        }
    }

    let mut rows = Vec::new();
    for (scene, label) in &list {
        if let Some(f) = &only
            && !label.contains(f.as_str())
        {
            continue;
        }
        let left = scene.left.to_gray();
        let right = scene.right.to_gray();
        let tag = label.replace(['/', ' ', '(', ')', ',', '='], "_");
        let (lp, rp, op) = (
            tmp.join(format!("{tag}_l.png")),
            tmp.join(format!("{tag}_r.png")),
            tmp.join(format!("{tag}_cv.pfm")),
        );
        save_png(&lp, &left).expect("write png");
        save_png(&rp, &right).expect("write png");
        let ndisp = scene.ndisp;
        let mut times = Vec::new();
        let (mut d_ours, mut d_cv) = (Vec::new(), Vec::new());
        for threads in [1usize, 2] {
            let (mut t_ours, mut t_cv) = (Vec::new(), Vec::new());
            for _ in 0..ROUNDS {
                let per = repeat.div_ceil(ROUNDS);
                let (t, d) = ours(
                    scene,
                    &left,
                    &right,
                    ndisp,
                    threads,
                    per,
                    SgmParams::default(),
                );
                t_ours.extend(t);
                d_ours = d;
                let cv = match run_opencv(&script, &lp, &rp, ndisp, threads, per, &op, &CV_FILTERED)
                {
                    Ok(c) => c,
                    Err(e) => {
                        eprintln!("vs_opencv: {label}: {e}");
                        std::process::exit(1);
                    }
                };
                t_cv.extend(cv.times_ms);
                d_cv = cv.disp;
            }
            times.push(Timing {
                threads,
                ours_median_ms: median(&mut t_ours.clone()),
                opencv_median_ms: median(&mut t_cv.clone()),
                ours_min_ms: min_of(&t_ours),
                opencv_min_ms: min_of(&t_cv),
            });
        }
        let so = score(&d_ours, &scene.gt, &scene.mask).expect("score");
        let sc = score(&d_cv, &scene.gt, &scene.mask).expect("score");
        let (_, d_raw) = ours(scene, &left, &right, ndisp, 1, 1, raw_params());
        let cv_raw = match run_opencv(&script, &lp, &rp, ndisp, 1, 1, &op, &CV_RAW) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("vs_opencv: {label}: {e}");
                std::process::exit(1);
            }
        };
        let so_raw = score(&d_raw, &scene.gt, &scene.mask).expect("score");
        let sc_raw = score(&cv_raw.disp, &scene.gt, &scene.mask).expect("score");
        println!(
            "\n{label}: {}x{}, {} disparities, {} scored pixels",
            scene.width, scene.height, ndisp, so.eval_pixels
        );
        println!(
            "  {:<10} {:>10} {:>10} {:>8}",
            "", "ours", "OpenCV", "ratio"
        );
        println!(
            "  {:<10} {:>10.2} {:>10.2} {:>8.2}",
            "bad-2 %",
            so.bad2,
            sc.bad2,
            so.bad2 / sc.bad2
        );
        println!(
            "  {:<10} {:>10.2} {:>10.2} {:>8.2}",
            "bad-2 raw",
            so_raw.bad2,
            sc_raw.bad2,
            so_raw.bad2 / sc_raw.bad2
        );
        println!(
            "  {:<10} {:>10.2} {:>10.2} {:>8.2}",
            "bad-1 %",
            so.bad1,
            sc.bad1,
            so.bad1 / sc.bad1
        );
        println!(
            "  {:<10} {:>10.1} {:>10.1} {:>8.2}",
            "density %",
            so.density,
            sc.density,
            so.density / sc.density
        );
        for t in &times {
            println!(
                "  {:<10} {:>10.2} {:>10.2} {:>8.2}   (min {:.2} / {:.2} = {:.2})",
                format!("ms {} thr", t.threads),
                t.ours_median_ms,
                t.opencv_median_ms,
                t.ours_median_ms / t.opencv_median_ms,
                t.ours_min_ms,
                t.opencv_min_ms,
                t.ours_min_ms / t.opencv_min_ms
            );
        }
        rows.push(Row {
            scene: label.clone(),
            bad2_ours_raw: so_raw.bad2,
            bad2_opencv_raw: sc_raw.bad2,
            width: scene.width,
            height: scene.height,
            ndisp,
            bad2_ours: so.bad2,
            bad2_opencv: sc.bad2,
            bad1_ours: so.bad1,
            bad1_opencv: sc.bad1,
            density_ours: so.density,
            density_opencv: sc.density,
            times,
        });
    }
    println!("\nsummary (ratios ours/OpenCV; < 1 is better for us)");
    println!(
        "{:<72} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "scene", "bad2 ours", "bad2 cv", "raw ours", "raw cv", "t1 ratio", "t2 ratio"
    );
    for r in &rows {
        println!(
            "{:<72} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
            r.scene,
            r.bad2_ours,
            r.bad2_opencv,
            r.bad2_ours_raw,
            r.bad2_opencv_raw,
            r.times[0].ours_median_ms / r.times[0].opencv_median_ms,
            r.times[1].ours_median_ms / r.times[1].opencv_median_ms
        );
    }
    if let Ok(p) = std::env::var("STEREO_BENCH_JSON") {
        std::fs::write(&p, serde_json::to_string_pretty(&rows).expect("json")).expect("write json");
        println!("rows written to {p}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
