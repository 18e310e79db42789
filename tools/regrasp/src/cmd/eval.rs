use anyhow::{Context as _, Result};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Debug, clap::Subcommand)]
pub enum Eval {
    /// IK: TRAC-IK's protocol (random configurations -> FK -> IK from mid-limits), ours vs the k crate.
    Ik(IkArgs),
    /// Stereo: bad-1, bad-2, mean error on non-occluded pixels, density and time on Middlebury
    /// scenes and on generated ones (`--synth N`).
    Stereo(StereoArgs),
    /// Handover optimisers (paper Fig. 5): quality against the best solution, time, and how
    /// often each beats brute force, on 10 configurations of each of 4 objects.
    Optimizer(planner::eval::EvalOptimizerArgs),
}

#[derive(Debug, clap::Args)]
pub struct StereoArgs {
    #[command(flatten)]
    pub eval: super::stereo::EvalArgs,
    /// Also score this many scenes rendered by the scene generator from config/objects,
    /// config/camera.toml and config/robot.toml (exact ground truth; scored: every pixel whose
    /// surface point both eyes see).
    #[arg(long, default_value_t = 0)]
    pub synth: u32,
    /// Sampling seed of the generated scenes.
    #[arg(long, default_value_t = 7)]
    pub synth_seed: u64,
}

/// Renders `n` scenes as stereo evaluation scenes.
fn generated_scenes(n: u32, seed: u64) -> Result<Vec<eval::stereo::Scene>> {
    use clap::Parser as _;
    if n == 0 {
        return Ok(Vec::new());
    }
    #[derive(clap::Parser)]
    struct Defaults {
        #[command(flatten)]
        scene: synth::cli::SceneArgs,
    }
    let args = Defaults::try_parse_from(["synth"]).context("scene generator defaults")?;
    let (world, lib, params) = synth::cli::load(&args.scene)?;
    let (w, h) = (world.camera.width as usize, world.camera.height as usize);
    let mut renderer = synth::Renderer::new();
    let image = |data: Vec<u8>| eval::stereo::Image8 {
        width: w,
        height: h,
        channels: 3,
        data,
    };
    let mut scenes = Vec::with_capacity(n as usize);
    for i in 0..n {
        let scene = world.sample_scene(&lib, &params, seed, i)?;
        let mut o = synth::RenderOptions::for_camera(&world.camera);
        o.noise_seed = scene.seed;
        let pair = world.render(&mut renderer, &lib, &scene, &o)?;
        let g = &pair.gt;
        let gt: Vec<f32> = g
            .disparity
            .iter()
            .map(|&d| if d.is_finite() { d } else { f32::NAN })
            .collect();
        let mask: Vec<bool> = (0..w * h)
            .map(|k| gt[k].is_finite() && g.visible_right[k] == 1)
            .collect();
        let max = gt
            .iter()
            .filter(|d| d.is_finite())
            .fold(0f32, |a, &b| a.max(b));
        scenes.push(eval::stereo::Scene {
            name: format!("synth_{i}_{}", scene.object),
            dir: std::path::PathBuf::from("<generated>"),
            layout: eval::stereo::Layout::Generated,
            width: w,
            height: h,
            left: image(pair.left.clone()),
            right: image(pair.right.clone()),
            gt,
            mask,
            ndisp: eval::stereo::round16(max.ceil() as usize + 1),
            calib: None,
        });
    }
    Ok(scenes)
}

#[derive(Debug, clap::Args)]
pub struct IkArgs {
    /// Number of random poses.
    #[arg(long, default_value_t = 10_000)]
    pub poses: usize,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Robot config.
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    /// Arm: right or left.
    #[arg(long, default_value = "right")]
    pub side: String,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time cap of k's random restarts per pose, ms.
    #[arg(long, default_value_t = 5.0)]
    pub k_cap_ms: f64,
    /// Skip the k baseline.
    #[arg(long)]
    pub no_k: bool,
    /// Poses (the first ones) also solved by a dense arm-angle sweep, to score how often each
    /// solver returns the solution nearest the seed (about 1.5 ms each; 0 skips).
    #[arg(long, default_value_t = 1000)]
    pub nearest_poses: usize,
    /// Also draw the solve-time distributions (CDF per solver) to this PNG.
    #[arg(long, value_name = "PNG")]
    pub plot: Option<PathBuf>,
}

pub fn run(e: Eval) -> Result<ExitCode> {
    match e {
        Eval::Ik(a) => ik(a),
        Eval::Stereo(a) => {
            let generated = generated_scenes(a.synth, a.synth_seed)?;
            super::stereo::run_eval_with(&a.eval, generated)?;
            Ok(ExitCode::SUCCESS)
        }
        Eval::Optimizer(a) => {
            planner::eval::run_eval_optimizer(&a)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn ik(a: IkArgs) -> Result<ExitCode> {
    let model = robot::RobotModel::from_toml_file(&a.robot)
        .with_context(|| format!("loading {}", a.robot.display()))?;
    let side = match a.side.as_str() {
        "right" => robot::Side::Right,
        "left" => robot::Side::Left,
        other => anyhow::bail!("--side: expected `right` or `left`, got `{other}`"),
    };
    anyhow::ensure!(a.poses > 0, "--poses must be at least 1");
    anyhow::ensure!(
        a.k_cap_ms.is_finite() && a.k_cap_ms > 0.0,
        "--k-cap-ms: expected a positive number of milliseconds, got {}",
        a.k_cap_ms
    );
    let opts = robot::eval::ik::IkEvalOptions {
        poses: a.poses,
        seed: a.seed,
        side,
        k_time_cap: Duration::from_secs_f64(a.k_cap_ms * 1e-3),
        run_k: !a.no_k,
        nearest_poses: a.nearest_poses,
        ..Default::default()
    };
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.set_message(format!("solving {} poses with each solver", a.poses));
    spinner.enable_steady_tick(Duration::from_millis(120));
    let report = robot::eval::ik::run(&model, &opts)?;
    spinner.finish_and_clear();
    if let Some(path) = &a.plot {
        let series = [&report.ours, &report.ours_fast]
            .into_iter()
            .chain(report.k.iter())
            .map(|s| crate::plot::Series {
                name: &s.solver,
                samples_us: &s.times_us,
            })
            .collect();
        let panel = crate::plot::Panel {
            title: format!(
                "{} poses, {} arm, from the mid-limits seed",
                report.poses, report.side
            ),
            series,
        };
        crate::plot::latency_cdfs(path, "IK solve time", &[panel])?;
        eprintln!("wrote {}", path.display());
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    Ok(ExitCode::SUCCESS)
}
