//! Renders scenes of the shipped world at 640x480 and writes, per scene, the pair as PNGs with
//! the ground-truth disparity as Middlebury PFM, so OpenCV (or anything) can be run on them:
//!
//! ```text
//! <out>/scene_N/left.png right.png          the rendered pair (RGB8)
//! <out>/scene_N/disp_gt.pfm                 ground-truth left disparity (px, inf = none)
//! <out>/scene_N/object_mask.png             255 = object pixel visible in the right image
//! <out>/scene_N/disp_ours.pfm               stereo::SgmMatcher (default parameters)
//! <out>/scene_N/disp_opencv.pfm             OpenCV StereoSGBM via tools/eval/benches/opencv_sgbm.py
//! ```
//!
//! and prints bad-2 (error > 2 px or no disparity) on the object mask for both matchers, and
//! how many scenes meet the scene generator's target (OpenCV's bad-2 ≤ 5% on the object: the
//! texture is good enough for stereo; OpenCV: `pip install opencv-python-headless numpy`):
//!
//! `cargo bench -p synth --bench object_stereo -- [--out DIR] [--scenes N] [--seed S] [--ndisp 128] [--blur PX] [--noise GREY] [--no-opencv]`

use eval::stereo::score;
use recording::middlebury::pfm;
use std::path::{Path, PathBuf};
use std::process::Command;
use stereo::{SgmMatcher, SgmParams};
use synth::render::instance;
use synth::{ObjectLibrary, RenderOptions, Renderer, SceneParams, StereoCamera, World, imgio};

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn opencv(script: &Path, dir: &Path, ndisp: usize) -> Result<Vec<f32>, String> {
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let out = dir.join("disp_opencv.pfm");
    let o = Command::new(&python)
        .arg(script)
        .args(["--left", &dir.join("left.png").display().to_string()])
        .args(["--right", &dir.join("right.png").display().to_string()])
        .args([
            "--ndisp",
            &ndisp.to_string(),
            "--block",
            "5",
            "--repeat",
            "1",
        ])
        .args(["--out", &out.display().to_string()])
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !o.status.success() {
        return Err(String::from_utf8_lossy(&o.stderr).trim().to_string());
    }
    Ok(pfm::read(&out).map_err(|e| e.to_string())?.data)
}

/// `mask` without the pixels within `r` px (Chebyshev) of a pixel outside it.
fn erode(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    let mut out = vec![false; w * h];
    for y in r..h.saturating_sub(r) {
        for x in r..w.saturating_sub(r) {
            out[y * w + x] = (y - r..=y + r).all(|yy| (x - r..=x + r).all(|xx| mask[yy * w + xx]));
        }
    }
    out
}

/// The scene generator's target: bad-2 on the object mask (%).
const TARGET_BAD2: f64 = 5.0;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(arg(
        &args,
        "--out",
        "target/synth_object_stereo".to_string(),
    ));
    let scenes: u32 = arg(&args, "--scenes", 4);
    let seed: u64 = arg(&args, "--seed", 7);
    let ndisp: usize = arg(&args, "--ndisp", 128);
    let use_cv = !args.iter().any(|a| a == "--no-opencv");
    let blur: f64 = arg(&args, "--blur", -1.0);
    let noise: f64 = arg(&args, "--noise", -1.0);
    let cfg = synth::config_dir();
    let robot = robot::RobotConfig::from_toml_file(cfg.join("robot.toml"))?;
    let mut camera = StereoCamera::load(&cfg.join("camera.toml"))?;
    if blur >= 0.0 {
        camera.sensor.blur_sigma = blur;
    }
    if noise >= 0.0 {
        camera.sensor.noise_sigma = noise;
    }
    let world = World::new(robot, camera, &cfg.join("camera.toml"))?;
    let lib = ObjectLibrary::load(&[cfg.join("objects")], None)?;
    let script = cfg.join("../tools/eval/benches/opencv_sgbm.py");
    let (w, h) = (world.camera.width as usize, world.camera.height as usize);
    let mut matcher = SgmMatcher::new(w, h, ndisp, SgmParams::default())?;
    let mut renderer = Renderer::new();
    let mut disp = vec![0f32; w * h];
    let (mut ours_ok, mut cv_ok, mut cv_runs) = (0u32, 0u32, 0u32);
    println!(
        "scene  object        pixels  max_gt_disp  ours_bad2%  ours_density%  opencv_bad2%  opencv_density%  opencv_bad2%_inside"
    );
    for i in 0..scenes {
        let scene = world.sample_scene(&lib, &SceneParams::default(), seed, i)?;
        let mut o = RenderOptions::for_camera(&world.camera);
        o.noise_seed = scene.seed;
        let pair = world.render(&mut renderer, &lib, &scene, &o)?;
        let g = &pair.gt;
        let dir = out.join(format!("scene_{i}"));
        std::fs::create_dir_all(&dir)?;
        imgio::save_rgb_png(&dir.join("left.png"), w, h, &pair.left)?;
        imgio::save_rgb_png(&dir.join("right.png"), w, h, &pair.right)?;
        pfm::write(&dir.join("disp_gt.pfm"), w, h, &g.disparity)?;
        let mask: Vec<bool> = (0..w * h)
            .map(|k| g.instance[k] == instance::OBJECT && g.visible_right[k] == 1)
            .collect();
        let mask8: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
        imgio::save_gray_png(&dir.join("object_mask.png"), w, h, &mask8)?;
        matcher.compute(&pair.left, &pair.right, &mut disp)?;
        pfm::write(&dir.join("disp_ours.pfm"), w, h, &disp)?;
        let ours = score(&disp, &g.disparity, &mask)?;
        let max_gt = g
            .disparity
            .iter()
            .filter(|d| d.is_finite())
            .fold(0f32, |a, &b| a.max(b));
        ours_ok += (ours.bad2 <= TARGET_BAD2) as u32;
        let cv = if use_cv {
            match opencv(&script, &dir, ndisp) {
                Ok(d) => {
                    let s = score(&d, &g.disparity, &mask)?;
                    cv_ok += (s.bad2 <= TARGET_BAD2) as u32;
                    cv_runs += 1;
                    // the same without the 2 px band along the outline, where block matching
                    // fattens the foreground whatever the texture
                    let inside = erode(&mask, w, h, 2);
                    let si = score(&d, &g.disparity, &inside)?;
                    format!("{:>12.2}  {:>15.1}  {:>19.2}", s.bad2, s.density, si.bad2)
                }
                Err(e) => format!("(opencv unavailable: {e})"),
            }
        } else {
            "(skipped)".into()
        };
        println!(
            "{i:>5}  {:<12}  {:>6}  {:>11.1}  {:>10.2}  {:>13.1}  {cv}",
            scene.object, ours.eval_pixels, max_gt, ours.bad2, ours.density
        );
    }
    println!(
        "bad-2 <= {TARGET_BAD2}% on the object: ours in {ours_ok} of {scenes} scenes, OpenCV in {cv_ok} of {cv_runs}"
    );
    println!("files in {}", out.display());
    Ok(())
}
