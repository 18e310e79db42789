//! `regrasp perceive`: stereo and perception on one rectified pair, offline, as the pipeline
//! runs them: the hypothesis (pixels, torso-frame points and rotations, class, status,
//! search-space sizes) and each component's time.

use anyhow::{Context, Result};
use eval::grasp::FramePipeline;
use eval::stereo::imgio;
use perception::{Models, PerceptionSettings};
use recording::StereoPair;
use recording::middlebury::Calib;
use serde::Deserialize;
use serde_json::json;
use shared_types::{ImageEncoding, Pose};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use stereo::stage::StereoSettings;

/// `regrasp perceive`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Left image (PNG/PNM, rectified).
    #[arg(long)]
    pub left: PathBuf,
    /// Right image.
    #[arg(long)]
    pub right: PathBuf,
    /// Middlebury calib.txt of the pair [default: the calibration of --camera].
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Camera file: its mounted pose on the torso places the cloud (and, without --calib, its
    /// intrinsics are the pair's).
    #[arg(long, default_value = "config/camera.toml")]
    pub camera: PathBuf,
    /// Pipeline config whose stereo and perception settings are used.
    #[arg(long, default_value = "config/pipeline.toml", env = "REGRASP_CONFIG")]
    pub config: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also draw the paper's Fig. 2 (image, C^G, crop, edges with the grasp points and hand
    /// frames) to this PNG.
    #[arg(short = 'o', long, value_name = "PNG")]
    pub output: Option<PathBuf>,
}

pub(crate) fn settings<T: for<'de> Deserialize<'de> + Default>(
    cfg: &runtime::PipelineConfig,
    name: &str,
) -> Result<T> {
    match cfg.processes.iter().find(|p| p.name == name) {
        Some(p) => T::deserialize(toml::Value::Table(p.settings.clone()))
            .with_context(|| format!("{}: process `{name}`.settings", cfg.file.display())),
        None => Ok(T::default()),
    }
}

fn pose_json(p: &Pose) -> serde_json::Value {
    json!({"rotation_row_major": p.rotation, "translation_m": p.translation})
}

/// The stereo and perception settings of a pipeline config's processes (`stereo`,
/// `perception`; defaults when absent) and the perception models it names.
pub fn load_stages(config: &Path) -> Result<(StereoSettings, PerceptionSettings, Models)> {
    let cfg = runtime::PipelineConfig::load(config)?;
    let base = config.parent().unwrap_or(Path::new(".")).to_path_buf();
    let stereo_settings: StereoSettings = settings(&cfg, "stereo")?;
    let perception_settings: PerceptionSettings =
        settings::<PerceptionSettings>(&cfg, "perception")?.resolve_paths(&base);
    let models = Models::load(
        &perception_settings.grasp_point_model,
        &perception_settings.grasp_model,
    )
    .with_context(|| format!("{}: the perception models", config.display()))?;
    Ok((stereo_settings, perception_settings, models))
}

pub fn run(a: Args) -> Result<ExitCode> {
    let (stereo_settings, perception_settings, models) = load_stages(&a.config)?;
    let camera = synth::StereoCamera::load(&a.camera)
        .with_context(|| format!("camera file {}", a.camera.display()))?;
    let left = imgio::load_rgb(&a.left).with_context(|| format!("{}", a.left.display()))?;
    let right = imgio::load_rgb(&a.right).with_context(|| format!("{}", a.right.display()))?;
    anyhow::ensure!(
        (left.width, left.height) == (right.width, right.height),
        "{} is {}x{}, {} is {}x{}",
        a.left.display(),
        left.width,
        left.height,
        a.right.display(),
        right.width,
        right.height
    );
    let calibration = match &a.calib {
        Some(p) => Calib::load(p)?.calibration(),
        None => camera.calibration,
    };
    // A pair without a pose of its own is placed where config/camera.toml mounts the camera.
    let pose = camera.pose();
    eprintln!(
        "perceive: the pair has no camera pose; using the mounted pose of {}",
        a.camera.display()
    );
    let stereo_pair = StereoPair {
        index: 0,
        time_ns: 0,
        width: left.width as u32,
        height: left.height as u32,
        encoding: ImageEncoding::Rgb8,
        left: left.data,
        right: right.data,
        calibration,
        camera_to_torso: Some(pose),
    };
    let mut pipeline = FramePipeline::new(stereo_settings, perception_settings, models)?;
    let out = pipeline.run(&stereo_pair)?;
    let (p, stereo_ms) = (out.perception, out.stereo_ms);
    if let Some(path) = &a.output {
        crate::fig2::write(
            path,
            &crate::fig2::Frame::of(
                &stereo_pair,
                &p,
                pipeline.perceiver(),
                pipeline.pose_of(&stereo_pair),
            ),
        )?;
        eprintln!("wrote {}", path.display());
    }
    let perceiver = pipeline.perceiver();
    let (hyp, pairs) =
        perception::stage::hypothesis(&p, perceiver.object().points.len() as u32, usize::MAX);
    let pair = pairs.first();
    let times: serde_json::Map<String, serde_json::Value> = p
        .timings
        .iter()
        .map(|(c, s, e)| (c.name().to_string(), json!((e - s) as f64 / 1e6)))
        .collect();
    let class = p.class.as_ref().map(|c| c.1.clone());
    if a.json {
        let hand = |g: &shared_types::HandGrasp| json!({"pixel": g.pixel, "probability": g.probability, "roll_symmetry": g.roll_symmetry, "pose_torso": pose_json(&g.pose)});
        let out = json!({
            "status": p.status.name(),
            "reason": p.reason,
            "class": class,
            "direction": pair.as_ref().map(|_| hyp.direction().map(|d| d.name()).unwrap_or("unknown")),
            "object_points": hyp.object_points,
            "search_space": {"image": hyp.search_space[0], "crop": hyp.search_space[1], "region": hyp.search_space[2], "good": hyp.search_space[3]},
            "right": pair.as_ref().map(|p| hand(&p.right)),
            "left": pair.as_ref().map(|p| hand(&p.left)),
            "alternatives": pairs.iter().skip(1).map(|p| json!({"right": hand(&p.right), "left": hand(&p.left), "score": p.score})).collect::<Vec<_>>(),
            "object_box": {"half_extents_m": hyp.object_half_extents, "pose_torso": pose_json(&hyp.object_pose)},
            "camera_to_torso": pose_json(&pose),
            "times_ms": times,
            "stereo_ms": stereo_ms,
        });
        super::common::print_json(&out)?;
        return Ok(ExitCode::SUCCESS);
    }
    println!("status          {}", p.status.name());
    if let Some(r) = &p.reason {
        println!("reason          {r}");
    }
    if let Some(c) = &class {
        println!("class           {c}");
    }
    let [image, crop, region, good] = hyp.search_space;
    println!(
        "search space    {image} px -> {crop} (crop) -> {region} (edge windows) -> {good} good points"
    );
    println!("object points   {}", hyp.object_points);
    if pairs.len() > 1 {
        println!(
            "alternatives    {} more pair(s) for the planner",
            pairs.len() - 1
        );
    }
    if let Some(pair) = &pair {
        for (name, g) in [("right hand", &pair.right), ("left hand", &pair.left)] {
            let t = g.pose.translation;
            let z = [g.pose.rotation[2], g.pose.rotation[5], g.pose.rotation[8]];
            let rolls = match g.roll_symmetry {
                0 | 1 => String::new(),
                n => format!("  any of {n} rolls"),
            };
            println!(
                "{name:<15} pixel ({}, {})  P {:.3}  point ({:.3}, {:.3}, {:.3}) m  approach ({:.2}, {:.2}, {:.2}){rolls}",
                g.pixel[0], g.pixel[1], g.probability, t[0], t[1], t[2], z[0], z[1], z[2]
            );
        }
        println!(
            "direction       {}",
            hyp.direction().map(|d| d.name()).unwrap_or("unknown")
        );
    }
    print!("times (ms)      stereo {stereo_ms:.1}");
    for (c, s, e) in &p.timings {
        print!("  {} {:.2}", c.name(), (e - s) as f64 / 1e6);
    }
    println!();
    Ok(ExitCode::SUCCESS)
}
