//! Side-by-side with OpenCV's `cv2.remap(src, map1, map2, INTER_LINEAR, BORDER_CONSTANT 0)`,
//! single thread: both eyes of a 640x480 stereo pair, rgb8 and mono8, rectified with the
//! committed fixture rig (`tests/fixtures/rectify/stereo_opencv.yml`: 640x480, k1 ~ -0.28,
//! made by `tests/fixtures/make_rectify_fixture.py`) and procedural textured images generated
//! here (no large files).
//!
//! Ours: [`RectifyMap::remap`] with the default [`Weights::InterTab`] (4-byte taps) and
//! with [`Weights::PerPixel`] (12-byte taps), each timed, and compared with each other (so
//! the bench says something without OpenCV too). OpenCV runs in
//! `benches/opencv_remap.py` as a subprocess (timing each call with `perf_counter_ns` after a
//! warm-up, `cv2.setNumThreads(1)`), with (a) the `CV_32FC1` maps of
//! `cv2.initUndistortRectifyMap` and (b) their `CV_16SC2` form from `cv2.convertMaps` (its
//! fastest path). One timed run = both eyes. Outputs are compared sample by sample: ours vs
//! (a), ours vs (b), and ours with [`Weights::InterTab`] vs (b) (which should be identical).
//! Start-up: [`RectifyMap::new`] for both eyes vs `initUndistortRectifyMap` for both.
//!
//! Cold: rgb8 both eyes again, each run after 64 MB of writes, as the camera process runs
//! (once per frame, caches taken by whatever ran in between), for both weight sets.
//!
//! Timing: per case `ROUNDS` interleaved rounds (ours, then OpenCV) of `repeat / ROUNDS` runs
//! each; medians, minima and p99 over all runs; ratios are of medians.
//!
//! `nice -n 10 cargo bench -p camera --no-default-features --bench rectify`. Environment:
//! `RECTIFY_BENCH_REPEAT` (timed runs per side and case, default 300), `PYTHON` (default
//! `python3`), `RECTIFY_BENCH_JSON` (path: also write the results as JSON).

use camera::calib::StereoRig;
use camera::rectify::{RectifyMap, Weights};
use serde::Serialize;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

const ROUNDS: usize = 5;
const W: u32 = 640;
const H: u32 = 480;

#[derive(Debug, Clone, Serialize)]
struct Stats {
    median_ms: f64,
    min_ms: f64,
    p99_ms: f64,
    runs: usize,
}

#[derive(Debug, Serialize)]
struct Agreement {
    against: String,
    mad: f64,
    max_abs_diff: u8,
    differing_samples: usize,
    samples: usize,
}

#[derive(Debug, Serialize)]
struct Row {
    case: String,
    channels: usize,
    ours: Stats,
    other_weights: String,
    other: Stats,
    opencv_32f: Option<Stats>,
    opencv_16s: Option<Stats>,
    agreement: Vec<Agreement>,
}

#[derive(Debug, Serialize)]
struct Report {
    width: u32,
    height: u32,
    opencv: Option<String>,
    new_both_eyes: Stats,
    opencv_init_both_eyes_ms: Option<f64>,
    opencv_convert_maps_both_eyes_ms: Option<f64>,
    rows: Vec<Row>,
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
    let p99 = s[((0.99 * n as f64).ceil() as usize).clamp(1, n) - 1];
    Stats {
        median_ms: median,
        min_ms: s[0],
        p99_ms: p99,
        runs: n,
    }
}

/// A textured rgb image with edges: sinusoids, a checkerboard, flat discs and a little noise
/// (a small LCG, so the bench needs no files).
fn image(w: u32, h: u32, seed: u64) -> Vec<u8> {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut rnd = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 33) as f64 / (1u64 << 31) as f64
    };
    let discs: Vec<(f64, f64, f64, [f64; 3])> = (0..12)
        .map(|_| {
            (
                rnd() * w as f64,
                rnd() * h as f64,
                10.0 + rnd() * 50.0,
                [rnd() * 255.0, rnd() * 255.0, rnd() * 255.0],
            )
        })
        .collect();
    let mut out = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f64, y as f64);
            let mut px = [
                128.0 + 90.0 * (xf / 7.0).sin() * (yf / 11.0).cos(),
                128.0 + 100.0 * ((xf + yf) / 13.0).sin(),
                if ((x / 40) + (y / 40)) % 2 == 1 {
                    210.0
                } else {
                    30.0
                },
            ];
            for (cx, cy, r, c) in &discs {
                if (xf - cx).powi(2) + (yf - cy).powi(2) < r * r {
                    px = *c;
                }
            }
            for v in px {
                out.push((v + (rnd() - 0.5) * 12.0).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    out
}

fn grey(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3)
        .map(|p| {
            ((299 * u32::from(p[0]) + 587 * u32::from(p[1]) + 114 * u32::from(p[2]) + 500) / 1000)
                as u8
        })
        .collect()
}

fn agreement(against: &str, a: &[u8], b: &[u8]) -> Agreement {
    assert_eq!(a.len(), b.len(), "output sizes");
    let mut sum = 0u64;
    let (mut max, mut differing) = (0u8, 0usize);
    for (x, y) in a.iter().zip(b) {
        let d = x.abs_diff(*y);
        sum += u64::from(d);
        max = max.max(d);
        differing += usize::from(d != 0);
    }
    Agreement {
        against: against.into(),
        mad: sum as f64 / a.len() as f64,
        max_abs_diff: max,
        differing_samples: differing,
        samples: a.len(),
    }
}

struct CvRun {
    times: serde_json::Value,
    init_ms: f64,
    convert_ms: f64,
}

fn run_opencv(
    script: &Path,
    calib: &Path,
    dir: &Path,
    repeat: usize,
    write: bool,
) -> Result<CvRun, String> {
    let mut cmd = Command::new(python());
    cmd.env("OPENBLAS_NUM_THREADS", "1")
        .env("OMP_NUM_THREADS", "1")
        .arg(script)
        .args(["--calib", &calib.display().to_string()])
        .args(["--dir", &dir.display().to_string()])
        .args(["--width", &W.to_string(), "--height", &H.to_string()])
        .args(["--threads", "1", "--repeat", &repeat.to_string()]);
    if write {
        cmd.arg("--write");
    }
    let o = cmd
        .output()
        .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
    if !o.status.success() {
        return Err(format!(
            "opencv_remap.py failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)
        .map_err(|e| format!("bad JSON from opencv_remap.py: {e}"))?;
    Ok(CvRun {
        times: v["times_ms"].clone(),
        init_ms: v["init_ms"].as_f64().unwrap_or(f64::NAN),
        convert_ms: v["convert_maps_ms"].as_f64().unwrap_or(f64::NAN),
    })
}

fn times(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .map(|a| a.iter().filter_map(|t| t.as_f64()).collect())
        .unwrap_or_default()
}

fn main() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let script = manifest.join("benches/opencv_remap.py");
    let calib = manifest.join("tests/fixtures/rectify/stereo_opencv.yml");
    let cv_version = match check_python() {
        Ok(v) => Some(v),
        Err(e) => {
            println!(
                "rectify: OpenCV for Python is not available ({e}).\nInstall it with:\n    pip install opencv-python-headless numpy\nOpenCV skipped: timing ours only."
            );
            None
        }
    };
    let repeat: usize = std::env::var("RECTIFY_BENCH_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300)
        .max(ROUNDS);
    let per = repeat.div_ceil(ROUNDS);
    let tmp = std::env::temp_dir().join(format!("rectify-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");

    let rig =
        StereoRig::from_opencv_files(std::slice::from_ref(&calib)).expect("fixture calibration");
    rig.validate(W, H).expect("valid calibration");

    // start-up: both eyes' maps
    let mut t_new = Vec::new();
    let mut maps = None;
    for _ in 0..7 {
        let s = Instant::now();
        let m = [
            RectifyMap::new(&rig.left, W, H, W, H),
            RectifyMap::new(&rig.right, W, H, W, H),
        ];
        t_new.push(s.elapsed().as_secs_f64() * 1e3);
        maps = Some(m);
    }
    let maps = maps.expect("maps");
    let tab = [
        RectifyMap::with_weights(&rig.left, W, H, W, H, Weights::InterTab),
        RectifyMap::with_weights(&rig.right, W, H, W, H, Weights::InterTab),
    ];
    // the weight set that is not the default, timed too
    let other_w = match Weights::default() {
        Weights::PerPixel => Weights::InterTab,
        Weights::InterTab => Weights::PerPixel,
    };
    let other = [
        RectifyMap::with_weights(&rig.left, W, H, W, H, other_w),
        RectifyMap::with_weights(&rig.right, W, H, W, H, other_w),
    ];
    let form = |m: &RectifyMap| {
        if m.is_compact() {
            format!("compact 4-byte taps, {} border pixels", m.border_pixels())
        } else {
            "12-byte taps".to_string()
        }
    };
    println!(
        "ours: default {:?} ({}), other {other_w:?} ({})",
        maps[0].weights(),
        form(&maps[0]),
        form(&other[0])
    );

    let rgb = [image(W, H, 1), image(W, H, 2)];
    let mono = [grey(&rgb[0]), grey(&rgb[1])];
    for (e, eye) in ["left", "right"].iter().enumerate() {
        std::fs::write(tmp.join(format!("{eye}_rgb.u8")), &rgb[e]).expect("write");
        std::fs::write(tmp.join(format!("{eye}_grey.u8")), &mono[e]).expect("write");
    }

    println!(
        "rectify: both eyes of a {W}x{H} pair (fixture rig, k1 {:.3}), 1 thread; ours camera::rectify::RectifyMap::remap; OpenCV {} cv2.remap INTER_LINEAR BORDER_CONSTANT",
        rig.left.distortion[0],
        cv_version.as_deref().unwrap_or("(skipped)")
    );
    println!(
        "         {ROUNDS} interleaved rounds of {per} runs per side after a warm-up; times in ms per pair"
    );

    let n = (W * H) as usize;
    let mut out_rgb = [vec![0u8; n * 3], vec![0u8; n * 3]];
    let mut out_mono = [vec![0u8; n], vec![0u8; n]];
    let mut t_ours_rgb = Vec::new();
    let mut t_ours_mono = Vec::new();
    let (mut t_other_rgb, mut t_other_mono) = (Vec::new(), Vec::new());
    let (mut other_rgb, mut other_mono) = (out_rgb.clone(), out_mono.clone());
    let mut cv: [Vec<f64>; 4] = Default::default();
    let (mut cv_init, mut cv_convert) = (None, None);
    // warm-up
    for e in 0..2 {
        maps[e].remap(&rgb[e], 3, &mut out_rgb[e]);
        maps[e].remap(&mono[e], 1, &mut out_mono[e]);
        other[e].remap(&rgb[e], 3, &mut other_rgb[e]);
        other[e].remap(&mono[e], 1, &mut other_mono[e]);
    }
    for round in 0..ROUNDS {
        for _ in 0..per {
            let s = Instant::now();
            for e in 0..2 {
                maps[e].remap(&rgb[e], 3, &mut out_rgb[e]);
            }
            t_ours_rgb.push(s.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(&out_rgb);
        }
        for _ in 0..per {
            let s = Instant::now();
            for e in 0..2 {
                maps[e].remap(&mono[e], 1, &mut out_mono[e]);
            }
            t_ours_mono.push(s.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(&out_mono);
        }
        for _ in 0..per {
            let s = Instant::now();
            for e in 0..2 {
                other[e].remap(&rgb[e], 3, &mut other_rgb[e]);
            }
            t_other_rgb.push(s.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(&other_rgb);
        }
        for _ in 0..per {
            let s = Instant::now();
            for e in 0..2 {
                other[e].remap(&mono[e], 1, &mut other_mono[e]);
            }
            t_other_mono.push(s.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(&other_mono);
        }
        if cv_version.is_some() {
            match run_opencv(&script, &calib, &tmp, per, round == 0) {
                Ok(r) => {
                    for (i, k) in ["rgb_32f", "rgb_16s", "grey_32f", "grey_16s"]
                        .iter()
                        .enumerate()
                    {
                        cv[i].extend(times(&r.times, k));
                    }
                    cv_init = Some(r.init_ms);
                    cv_convert = Some(r.convert_ms);
                }
                Err(e) => {
                    eprintln!("rectify: {e}");
                    std::process::exit(1);
                }
            }
        }
    }

    let mut rows = Vec::new();
    for (case, cn, ours_t, other_t, cv32, cv16) in [
        (
            "rgb8 both eyes",
            3usize,
            &t_ours_rgb,
            &t_other_rgb,
            &cv[0],
            &cv[1],
        ),
        (
            "mono8 both eyes",
            1,
            &t_ours_mono,
            &t_other_mono,
            &cv[2],
            &cv[3],
        ),
    ] {
        let kind = if cn == 3 { "rgb" } else { "grey" };
        let cat = |a: &[u8], b: &[u8]| [a, b].concat();
        let (ours, theirs) = if cn == 3 {
            (
                cat(&out_rgb[0], &out_rgb[1]),
                cat(&other_rgb[0], &other_rgb[1]),
            )
        } else {
            (
                cat(&out_mono[0], &out_mono[1]),
                cat(&other_mono[0], &other_mono[1]),
            )
        };
        let mut agree = vec![agreement(&format!("ours {other_w:?}"), &ours, &theirs)];
        if cv_version.is_some() {
            let read = |eye: &str, mt: &str| {
                std::fs::read(tmp.join(format!("cv_{eye}_{kind}_{mt}.u8"))).expect("cv output")
            };
            let c32 = cat(&read("left", "32f"), &read("right", "32f"));
            let c16 = cat(&read("left", "16s"), &read("right", "16s"));
            agree.push(agreement("OpenCV CV_32FC1 maps", &ours, &c32));
            agree.push(agreement("OpenCV CV_16SC2 maps", &ours, &c16));
            agree.push(agreement(
                &format!("OpenCV CV_32FC1 maps (ours {other_w:?})"),
                &theirs,
                &c32,
            ));
            let src = if cn == 3 { &rgb } else { &mono };
            let mut t = [vec![0u8; n * cn], vec![0u8; n * cn]];
            for e in 0..2 {
                tab[e].remap(&src[e], cn, &mut t[e]);
            }
            agree.push(agreement(
                "OpenCV CV_16SC2 maps (ours Weights::InterTab)",
                &cat(&t[0], &t[1]),
                &c16,
            ));
        }
        rows.push(Row {
            case: case.into(),
            channels: cn,
            ours: stats(ours_t),
            other_weights: format!("{other_w:?}"),
            other: stats(other_t),
            opencv_32f: (!cv32.is_empty()).then(|| stats(cv32)),
            opencv_16s: (!cv16.is_empty()).then(|| stats(cv16)),
            agreement: agree,
        });
    }

    for r in &rows {
        println!("\n{}:", r.case);
        println!(
            "  {:<22} {:>9} {:>9} {:>9} {:>6} {:>12} {:>12}",
            "", "median", "min", "p99", "runs", "/ cv 32FC1", "/ cv 16SC2"
        );
        let sides = [
            (format!("ours {:?}", maps[0].weights()), Some(&r.ours)),
            (format!("ours {}", r.other_weights), Some(&r.other)),
            ("OpenCV CV_32FC1 maps".to_string(), r.opencv_32f.as_ref()),
            ("OpenCV CV_16SC2 maps".to_string(), r.opencv_16s.as_ref()),
        ];
        for (name, s) in sides {
            let Some(s) = s else { continue };
            let ratio = |o: &Option<Stats>| {
                o.as_ref().map_or("-".to_string(), |o| {
                    format!("{:.2}", s.median_ms / o.median_ms)
                })
            };
            println!(
                "  {:<22} {:>9.3} {:>9.3} {:>9.3} {:>6} {:>12} {:>12}",
                name,
                s.median_ms,
                s.min_ms,
                s.p99_ms,
                s.runs,
                ratio(&r.opencv_32f),
                ratio(&r.opencv_16s)
            );
        }
        for a in &r.agreement {
            println!(
                "  vs {:<46} MAD {:.6}, max |diff| {}, {} of {} samples differ",
                a.against, a.mad, a.max_abs_diff, a.differing_samples, a.samples
            );
        }
    }
    // Cold: the camera process rectifies once per frame after other work took the caches,
    // so also time runs each after 64 MB of writes (rgb8 both eyes, each weight set).
    let mut evict = vec![0u8; 64 << 20];
    println!("\nrgb8 both eyes, cold caches (64 MB written before each run):");
    for (m, name) in [(&maps, "ours default"), (&other, "ours other")] {
        let mut t = Vec::new();
        for k in 0..repeat.min(60) {
            evict.fill(k as u8);
            std::hint::black_box(&evict);
            let s = Instant::now();
            for e in 0..2 {
                m[e].remap(&rgb[e], 3, &mut out_rgb[e]);
            }
            t.push(s.elapsed().as_secs_f64() * 1e3);
        }
        let st = stats(&t);
        println!(
            "  {:<22} {:>9.3} {:>9.3} {:>9.3} {:>6}   ({:?})",
            name,
            st.median_ms,
            st.min_ms,
            st.p99_ms,
            st.runs,
            m[0].weights()
        );
    }
    drop(evict);
    let new_stats = stats(&t_new);
    println!(
        "\nstart-up, both eyes: RectifyMap::new median {:.2} ms (min {:.2}, {} runs); OpenCV initUndistortRectifyMap {} ms, + convertMaps {} ms",
        new_stats.median_ms,
        new_stats.min_ms,
        new_stats.runs,
        cv_init.map_or("-".into(), |v| format!("{v:.2}")),
        cv_convert.map_or("-".into(), |v| format!("{v:.2}"))
    );
    if let Ok(p) = std::env::var("RECTIFY_BENCH_JSON") {
        let report = Report {
            width: W,
            height: H,
            opencv: cv_version,
            new_both_eyes: new_stats,
            opencv_init_both_eyes_ms: cv_init,
            opencv_convert_maps_both_eyes_ms: cv_convert,
            rows,
        };
        std::fs::write(&p, serde_json::to_string_pretty(&report).expect("json"))
            .expect("write json");
        println!("results written to {p}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
