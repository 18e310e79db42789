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
    Optimizer(OptimizerArgs),
    /// Perception on a recording with ground truth (`regrasp synth -o rec.mcap`): both grasp
    /// points in graspable regions, class accuracy, hand-orientation error, isolation quality,
    /// search space and component times against the budgets.
    Grasp(GraspArgs),
    /// Whole regrasps in the simulation: generated scenes of each object in each direction
    /// through stereo, perception, the planner and the arm adapter on the simulated robot;
    /// success per object and direction, and the stage and reason of every failure.
    Regrasp(RegraspArgs),
}

/// `regrasp eval regrasp`.
#[derive(Debug, Clone, clap::Args)]
pub struct RegraspArgs {
    /// Scenes per object and direction (the paper ran 10 per object on the robot).
    #[arg(long, default_value_t = 10)]
    pub scenes_per_object: u32,
    /// Base seed of the scenes (apart from the training's seeds).
    #[arg(long, default_value_t = 52_000)]
    pub seed: u64,
    /// Only this direction (default: both).
    #[arg(long)]
    pub direction: Option<shared_types::Direction>,
    /// Print the report (with every scene) as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Pipeline config whose stereo, perception, planner and arm settings and models are used.
    #[arg(long, default_value = "config/pipeline.toml", env = "REGRASP_CONFIG")]
    pub config: PathBuf,
    /// Object files or folders of the objects to hand over.
    #[arg(long, value_delimiter = ',', default_value = "config/objects")]
    pub objects: Vec<PathBuf>,
    /// Root that mesh paths of object files are relative to.
    #[arg(long, default_value = "../shared/data")]
    pub data_root: PathBuf,
    /// Where the rendered scenes are kept (one recording per object and direction, reused).
    #[arg(long, default_value = "target/regrasp/eval_regrasp")]
    pub scene_dir: PathBuf,
    /// Simulated seconds a regrasp sequence may take.
    #[arg(long, default_value_t = 120.0)]
    pub timeout_s: f64,
    /// Take the ground truth's graspable pixels as the classifier's output (P = 1 inside the
    /// annotated regions, 0 elsewhere): what the rest of the pipeline reaches with perfect
    /// grasp points, to tell perception's share of the failures from the planner's and hands'.
    #[arg(long)]
    pub oracle_grasp_points: bool,
}

/// `regrasp eval grasp`.
#[derive(Debug, Clone, clap::Args)]
pub struct GraspArgs {
    /// A recording with ground truth, written by `regrasp synth`.
    pub recording: PathBuf,
    /// Print the report (with every scene) as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Pipeline config whose stereo and perception settings and models are used.
    #[arg(long, default_value = "config/pipeline.toml", env = "REGRASP_CONFIG")]
    pub config: PathBuf,
    /// Only the first N frames.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Object files or folders with the grasp annotations of the recording's objects
    /// (folders that fail to load, e.g. YCB without its meshes, are skipped with a warning).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "config/objects,config/objects/ycb"
    )]
    pub objects: Vec<PathBuf>,
    /// Root that mesh paths of object files are relative to.
    #[arg(long, default_value = "../shared/data")]
    pub data_root: PathBuf,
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
    /// Poses (the first ones) also solved by a dense arm-angle sweep per metric (weighted L2
    /// and largest joint displacement), to score how often each solver returns the solution
    /// nearest the seed under each (about 1.5 ms per pose and metric; 0 skips).
    #[arg(long, default_value_t = 1000)]
    pub nearest_poses: usize,
    /// Skip our solver's rows ranking by the largest joint displacement (the planner's cost)
    /// and the scores under it: the weighted L2 only.
    #[arg(long)]
    pub l2_only: bool,
    /// Also draw the solve-time distributions (CDF per solver) to this PNG.
    #[arg(long, value_name = "PNG")]
    pub plot: Option<PathBuf>,
}

/// `regrasp eval optimizer`.
#[derive(Debug, Clone, clap::Args)]
pub struct OptimizerArgs {
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also draw Fig. 5 (quality and time bars) to this PNG.
    #[arg(long, value_name = "PNG")]
    pub plot: Option<PathBuf>,
    /// Brute-force grid (also searched by the random-grid and reachability baselines).
    #[arg(long, value_enum, default_value_t = OptimizerGrid::Paper)]
    pub grid: OptimizerGrid,
    /// A smoke run: two configurations per object (one each way), tiny grids, short anytime runs.
    #[arg(long)]
    pub quick: bool,
    /// Configurations per object from the scene generator, directions alternating.
    #[arg(long, default_value_t = 10)]
    pub configs: usize,
    /// Trained seed database.
    #[arg(long, default_value = training::seeds::DEFAULT_SEED_PATH)]
    pub seeds: PathBuf,
    /// Directory of cached brute-force results.
    #[arg(long, default_value = eval::optimizer::DEFAULT_CACHE_DIR)]
    pub cache: PathBuf,
    /// Directory of the committed brute-force optima, read before the cache.
    #[arg(long, value_name = "DIR", default_value = eval::optimizer::DEFAULT_REFERENCE_DIR)]
    pub reference: PathBuf,
    /// Also store new brute-force results in the reference directory (to recompute the
    /// committed optima: `--no-cache --write-reference`).
    #[arg(long)]
    pub write_reference: bool,
    /// Recompute brute force even when cached or committed (the new results are still stored).
    #[arg(long)]
    pub no_cache: bool,
    /// Worker threads of the grid searches (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Sampling seed of the configurations (the training uses others).
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Robot configuration (default: the built-in HERB model).
    #[arg(long)]
    pub robot: Option<PathBuf>,
}

/// The brute-force grid ([`eval::optimizer::EvalGrid`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OptimizerGrid {
    /// 45° and 15 cm (~0.3 M cells, about a second a problem on 2 cores).
    Coarse,
    /// The paper's 10° and 5 cm (~5·10⁸ cells, minutes a problem; optima of the shipped
    /// problems committed).
    Paper,
}

impl From<OptimizerGrid> for eval::optimizer::EvalGrid {
    fn from(g: OptimizerGrid) -> Self {
        match g {
            OptimizerGrid::Coarse => Self::Coarse,
            OptimizerGrid::Paper => Self::Paper,
        }
    }
}

impl From<OptimizerArgs> for eval::optimizer::OptimizerEvalOptions {
    fn from(a: OptimizerArgs) -> Self {
        Self {
            json: a.json,
            plot: a.plot,
            grid: a.grid.into(),
            quick: a.quick,
            configs: a.configs,
            seeds: a.seeds,
            cache: a.cache,
            reference: a.reference,
            write_reference: a.write_reference,
            no_cache: a.no_cache,
            threads: a.threads,
            seed: a.seed,
            robot: a.robot,
        }
    }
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
            eval::optimizer::run_eval_optimizer(&a.into())?;
            Ok(ExitCode::SUCCESS)
        }
        Eval::Grasp(a) => grasp(a),
        Eval::Regrasp(a) => regrasp(a),
    }
}

fn grasp(a: GraspArgs) -> Result<ExitCode> {
    anyhow::ensure!(
        a.recording.is_file(),
        "{}: no such recording file",
        a.recording.display()
    );
    let libraries: Vec<synth::ObjectLibrary> = a
        .objects
        .iter()
        .filter_map(|p| {
            synth::ObjectLibrary::load(std::slice::from_ref(p), Some(a.data_root.as_path()))
                .map_err(|e| eprintln!("warning: object files {} skipped: {e}", p.display()))
                .ok()
        })
        .collect();
    let (stereo, perception, models) = super::perceive::load_stages(&a.config)?;
    let mut pipeline = eval::grasp::FramePipeline::new(stereo, perception, models)?;
    let bar = indicatif::ProgressBar::new(0);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "perceiving [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    let report = eval::grasp::evaluate_recording(
        &a.recording,
        &mut pipeline,
        &libraries,
        eval::grasp::GraspEvalOptions { limit: a.limit },
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    )?;
    bar.finish_and_clear();
    super::common::print_report(&report, a.json)?;
    Ok(ExitCode::SUCCESS)
}

fn regrasp(a: RegraspArgs) -> Result<ExitCode> {
    use shared_types::Direction;
    anyhow::ensure!(
        a.scenes_per_object > 0,
        "--scenes-per-object must be at least 1"
    );
    anyhow::ensure!(
        a.timeout_s.is_finite() && a.timeout_s > 0.0,
        "--timeout-s must be a positive number of seconds"
    );
    let scene_args = synth::cli::SceneArgs {
        objects: a.objects.clone(),
        data_root: a.data_root.clone(),
        camera: None,
        robot: None,
        scenes: a.scenes_per_object,
        seed: a.seed,
        direction: Direction::RightToLeft,
        clutter: 0,
        placement: None,
        noise: None,
        blur: None,
        scale: 1.0,
        quiet: true,
    };
    let (world, lib, params) = synth::cli::load(&scene_args)?;
    anyhow::ensure!(
        !lib.objects.is_empty(),
        "--objects {:?}: no object files",
        a.objects
    );
    let mut runner = regrasp_runner(&a.config, a.timeout_s, a.oracle_grasp_points)?;
    let directions: Vec<Direction> = match a.direction {
        Some(d) => vec![d],
        None => vec![Direction::RightToLeft, Direction::LeftToRight],
    };
    let set = eval::regrasp::SceneSet {
        dir: a.scene_dir.clone(),
        per_object: a.scenes_per_object,
        seed: a.seed,
    };
    let libraries = [lib.clone()];
    let total = lib.objects.len() * directions.len() * a.scenes_per_object as usize;
    let bar = indicatif::ProgressBar::new(total as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg:<34} [{bar:30}] {pos}/{len} scenes, {elapsed} (eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    let mut scenes = Vec::with_capacity(total);
    let mut recordings = Vec::new();
    for (k, object) in lib.objects.iter().enumerate() {
        for &d in &directions {
            bar.set_message(format!("rendering {} {}", object.name, d.name()));
            let path = eval::regrasp::scene_recording(&set, &world, &params, object, k, d)?;
            recordings.push(path.display().to_string());
            bar.set_message(format!("regrasping {} {}", object.name, d.name()));
            scenes.extend(eval::regrasp::evaluate_scenes(
                &path,
                &mut runner,
                object,
                &libraries,
                d,
                &mut || bar.inc(1),
            )?);
        }
    }
    bar.finish_and_clear();
    let mut report =
        eval::regrasp::RegraspReport::new(a.scenes_per_object as usize, recordings, scenes);
    report.oracle_grasp_points = a.oracle_grasp_points;
    super::common::print_report(&report, a.json)?;
    Ok(ExitCode::SUCCESS)
}

/// Stereo, perception, the planner (executing) and the arm adapter's offline simulation with
/// the settings and models of `config`: whole regrasps of `timeout_s` simulated seconds at most.
pub(super) fn regrasp_runner(
    config: &std::path::Path,
    timeout_s: f64,
    oracle: bool,
) -> Result<eval::regrasp::RegraspRunner> {
    let (stereo, perception, models) = super::perceive::load_stages(config)?;
    let cfg = runtime::PipelineConfig::load(config)?;
    let base = config.parent().unwrap_or(std::path::Path::new("."));
    let planner_settings = planner::stage::PlannerSettings {
        execute: true,
        ..super::perceive::settings::<planner::stage::PlannerSettings>(&cfg, "planner")?
            .resolve_paths(base)
    };
    let planner = planner::stage::PlannerStage::new(planner_settings)
        .with_context(|| format!("{}: the planner", config.display()))?;
    // the config's arm limits and simulation; the offline rig runs no real-time thread
    let arm = super::perceive::settings::<arm::settings::ArmSettings>(&cfg, "arm")?;
    Ok(eval::regrasp::RegraspRunner {
        pipeline: eval::grasp::FramePipeline::new(stereo, perception, models)?,
        planner,
        arm,
        timeout_s,
        oracle,
    })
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
    let opts = eval::ik::IkEvalOptions {
        poses: a.poses,
        seed: a.seed,
        side,
        k_time_cap: Duration::from_secs_f64(a.k_cap_ms * 1e-3),
        run_k: !a.no_k,
        nearest_poses: a.nearest_poses,
        other_metrics: if a.l2_only {
            Vec::new()
        } else {
            vec![robot::NearestMetric::MaxDisplacement]
        },
        ..Default::default()
    };
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.set_message(format!("solving {} poses with each solver", a.poses));
    spinner.enable_steady_tick(Duration::from_millis(120));
    let report = eval::ik::run(&model, &opts)?;
    spinner.finish_and_clear();
    if let Some(path) = &a.plot {
        let series = report
            .solvers()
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
        super::common::print_json(&report)?;
    } else {
        println!("{report}");
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use eval::optimizer::{EvalGrid, OptimizerEvalOptions};

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        optimizer: OptimizerArgs,
    }

    #[test]
    fn optimizer_args_parse_with_the_library_defaults() {
        let a = Cli::parse_from(["x"]).optimizer;
        assert_eq!(
            OptimizerEvalOptions::from(a),
            OptimizerEvalOptions::default()
        );
        // the paper's grid is the reference unless asked otherwise
        assert_eq!(OptimizerEvalOptions::default().grid, EvalGrid::Paper);
        let a = Cli::parse_from([
            "x",
            "--quick",
            "--json",
            "--plot",
            "f.png",
            "--grid",
            "coarse",
            "--write-reference",
        ]);
        let o = OptimizerEvalOptions::from(a.optimizer);
        assert_eq!(o.plot, Some(PathBuf::from("f.png")));
        assert_eq!((o.grid, o.quick, o.json), (EvalGrid::Coarse, true, true));
        assert!(o.write_reference);
        assert!(Cli::try_parse_from(["x", "--grid", "fine"]).is_err());
    }
}
