//! `regrasp train`: the offline parts that learn from example regrasps.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser as _;
use training::grasp_points::TrainGraspPointsOptions;
use training::grasps::{DEFAULT_GRASPS_PATH, TrainGraspsOptions};
use training::seeds::{DEFAULT_SEED_PATH, TrainGrid, TrainSeedsOptions};

#[derive(Debug, clap::Subcommand)]
pub enum Train {
    /// Seed database of the planner: a sparse grid search over regrasp phases from the scene
    /// generator (the four objects at random on the table, annotated grasp pairs, both
    /// directions), each best configuration stored for the nearest-neighbour guess
    /// (config/models/seeds.json).
    Seeds(SeedsArgs),
    /// Grasp-point classifier of the perception stage: generated scenes (randomised lighting,
    /// exposure, colour, noise, blur) through stereo and isolation, a logistic regression on the
    /// labelled pixels of the search region (config/models/grasp_points.json).
    GraspPoints(GraspPointsArgs),
    /// Grasp synthesis: the object classifier (one-against-one SVM) and the per-class grasp
    /// databases from generator scenes, evaluated on held-out scenes
    /// (config/models/grasps.json).
    Grasps(GraspsArgs),
}

/// `regrasp train grasp-points`.
#[derive(Debug, Clone, clap::Args)]
pub struct GraspPointsArgs {
    /// Training scenes (both directions, the objects of --objects at random; each class's own θ
    /// sees only its share, hence more than one θ alone would need).
    #[arg(long, default_value_t = 320)]
    pub scenes: u32,
    /// Held-out test scenes (another seed).
    #[arg(long, default_value_t = 40)]
    pub test_scenes: u32,
    /// Seed of the training scenes.
    #[arg(long, default_value_t = 11)]
    pub seed: u64,
    /// Labelled pixels sampled per training scene.
    #[arg(long, default_value_t = 400)]
    pub pixels_per_scene: usize,
    /// Filters kept by the feature selection.
    #[arg(long, default_value_t = 6)]
    pub selected_filters: usize,
    /// Render every scene with the camera's default look (no augmentation).
    #[arg(long)]
    pub no_augment: bool,
    /// Raw energies instead of their square roots (Saxena's original features).
    #[arg(long)]
    pub raw_energies: bool,
    /// Image filters only: leave out the shape features of the isolated cloud (position along
    /// its principal axis, height, surface normal against the axis and the table).
    #[arg(long)]
    pub no_shape_features: bool,
    /// One shared θ only: no per-class θ (by default each trained class also gets its own,
    /// fitted on its scenes, which perception uses once it has classified the object).
    #[arg(long)]
    pub no_class_models: bool,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Output file.
    #[arg(short, long, default_value = training::grasp_points::DEFAULT_MODEL_PATH)]
    pub output: PathBuf,
    /// Object files or folders (the trained classes).
    #[arg(long, value_delimiter = ',', default_value = "config/objects")]
    pub objects: Vec<PathBuf>,
}

impl From<&GraspPointsArgs> for TrainGraspPointsOptions {
    fn from(a: &GraspPointsArgs) -> Self {
        TrainGraspPointsOptions {
            train_scenes: a.scenes,
            test_scenes: a.test_scenes,
            seed: a.seed,
            pixels_per_scene: a.pixels_per_scene,
            selected_filters: a.selected_filters,
            augment: !a.no_augment,
            sqrt: !a.raw_energies,
            shape: !a.no_shape_features,
            class_models: !a.no_class_models,
            threads: a.threads,
            output: a.output.clone(),
            ..TrainGraspPointsOptions::default()
        }
    }
}

fn grasp_points(a: &GraspPointsArgs) -> Result<()> {
    #[derive(clap::Parser)]
    struct Defaults {
        #[command(flatten)]
        scene: synth::cli::SceneArgs,
    }
    let scene_args = synth::cli::SceneArgs {
        objects: a.objects.clone(),
        ..Defaults::parse_from(["synth"]).scene
    };
    let (world, lib, _) = synth::cli::load(&scene_args)?;
    let opts = TrainGraspPointsOptions::from(a);
    let r = training::grasp_points::train(&opts, &world, &lib)?;
    let row = |name: &str, s: &training::grasp_points::Scores| {
        println!(
            "  {name:<20} {:>4} features  accuracy {:.3}  balanced {:.3}  precision@0.9 {:.3}  recall@0.9 {:.3}",
            s.features, s.accuracy, s.balanced_accuracy, s.precision_at_0_9, s.recall_at_0_9
        )
    };
    println!(
        "grasp-point classifier: {} train / {} test scenes ({} / {} skipped: no object isolated)",
        r.model.training.train_scenes, r.model.training.test_scenes, r.skipped.0, r.skipped.1
    );
    row("saxena", &r.full);
    row("selected", &r.selected);
    if let Some(w) = &r.without_shape {
        row("no shape", w);
    }
    println!(
        "  graspable share of the test pixels: {:.3}",
        r.full.positive_share
    );
    if !r.classes.is_empty() {
        println!("  per class, its own θ against the shared one on its test pixels:");
        for c in &r.classes {
            row(&format!("{} own", c.class), &c.own);
            row(&format!("{} shared", c.class), &c.shared);
        }
    }
    let ranking: Vec<String> = r
        .ranking
        .iter()
        .map(|(n, s)| format!("{n} {:.0}%", s * 100.0))
        .collect();
    println!("  filter weight shares: {}", ranking.join(", "));
    println!(
        "wrote {} ({} features)",
        opts.output.display(),
        r.model.features.len()
    );
    Ok(())
}

/// `regrasp train grasps`.
#[derive(Debug, Clone, clap::Args)]
pub struct GraspsArgs {
    /// Training scenes (directions alternate).
    #[arg(long, default_value_t = 400)]
    pub scenes: u32,
    /// Held-out scenes.
    #[arg(long, default_value_t = 120)]
    pub test_scenes: u32,
    /// Seed of the training scenes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seed of the held-out scenes [default: derived from --seed, never equal to it].
    #[arg(long)]
    pub test_seed: Option<u64>,
    /// Labelled grasp points per training scene.
    #[arg(long, default_value_t = 24)]
    pub points_per_scene: usize,
    /// Labelled grasp points per held-out scene.
    #[arg(long, default_value_t = 8)]
    pub test_points_per_scene: usize,
    /// Render at this fraction of the camera's resolution.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Held-out scenes of the YCB objects (never trained on; skipped without the shared data).
    #[arg(long, default_value_t = 40)]
    pub unseen_scenes: u32,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// SVM box constraint C.
    #[arg(long, default_value_t = 10.0)]
    pub svm_c: f64,
    /// RBF kernel width (exp(-|x-y|^2 / eps) on standardised descriptors).
    #[arg(long, default_value_t = 8.0)]
    pub kernel_eps: f64,
    /// Where C^G comes from: `stereo` (the stereo stage and isolation, as deployed) or
    /// `ground-truth` (the renderer's depth and mask with stereo-like noise).
    #[arg(long, value_enum, default_value_t = Clouds::Stereo)]
    pub clouds: Clouds,
    /// Output file.
    #[arg(short, long, default_value = DEFAULT_GRASPS_PATH)]
    pub output: PathBuf,
    /// No progress bars.
    #[arg(long, short = 'q')]
    pub quiet: bool,
}

/// `--clouds` of `regrasp train grasps`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Clouds {
    /// The stereo stage and isolation.
    Stereo,
    /// Rendered depth and mask with noise.
    GroundTruth,
}

impl From<GraspsArgs> for TrainGraspsOptions {
    fn from(a: GraspsArgs) -> Self {
        Self {
            scenes: a.scenes,
            test_scenes: a.test_scenes,
            seed: a.seed,
            test_seed: a.test_seed,
            points_per_scene: a.points_per_scene,
            test_points_per_scene: a.test_points_per_scene,
            scale: a.scale,
            unseen_scenes: a.unseen_scenes,
            threads: a.threads,
            svm: training::grasps::SvmParams {
                c: a.svm_c,
                kernel_eps: a.kernel_eps,
            },
            clouds: match a.clouds {
                Clouds::Stereo => training::grasps::CloudChoice::Stereo,
                Clouds::GroundTruth => training::grasps::CloudChoice::GroundTruth,
            },
            output: a.output,
            quiet: a.quiet,
            ..TrainGraspsOptions::default()
        }
    }
}

/// `regrasp train seeds`.
#[derive(Debug, Clone, clap::Args)]
pub struct SeedsArgs {
    /// Regrasping phases to sample and search, spread over the objects and both directions
    /// (rounded up to a multiple of the objects).
    #[arg(long, default_value_t = 480)]
    pub phases: usize,
    /// Sampling seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Output file.
    #[arg(short, long, default_value = DEFAULT_SEED_PATH)]
    pub output: PathBuf,
    /// Grid resolution.
    #[arg(long, value_enum, default_value_t = GridArg::Coarse)]
    pub grid: GridArg,
    /// Store the grid optima as found, without the Nelder–Mead refinement.
    #[arg(long)]
    pub no_polish: bool,
    /// Robot configuration (default: the built-in HERB model, equal to config/robot.toml).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// A refinement round instead of a grid round: search each of `--phases` new phases with
    /// the planner's multi-start from this database's nearest seeds, and write the database
    /// with their optima added (~30 ms a phase). The shipped one: `regrasp train seeds` then
    /// `regrasp train seeds --from config/models/seeds.json --phases 8000 --seed 2`.
    #[arg(long, value_name = "DB", conflicts_with_all = ["grid", "no_polish"])]
    pub from: Option<PathBuf>,
}

/// Resolution of the training grid ([`TrainGrid`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GridArg {
    /// 60° and 25 cm, the hierarchical search's first layer (~17 k cells a phase).
    Coarse,
    /// 45° and 15 cm (~10× the cells).
    Fine,
}

impl From<GridArg> for TrainGrid {
    fn from(g: GridArg) -> Self {
        match g {
            GridArg::Coarse => TrainGrid::Coarse,
            GridArg::Fine => TrainGrid::Fine,
        }
    }
}

impl From<SeedsArgs> for TrainSeedsOptions {
    fn from(a: SeedsArgs) -> Self {
        Self {
            phases: a.phases,
            seed: a.seed,
            threads: a.threads,
            output: a.output,
            grid: a.grid.into(),
            no_polish: a.no_polish,
            robot: a.robot,
            from: a.from,
        }
    }
}

pub fn run(t: Train) -> Result<ExitCode> {
    match t {
        Train::Seeds(a) => training::seeds::run_train(&a.into())?,
        Train::GraspPoints(a) => grasp_points(&a)?,
        Train::Grasps(a) => {
            training::grasps::run_train(&a.into())?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        train: SeedsArgs,
    }

    #[test]
    fn args_parse_with_the_library_defaults() {
        let c = Cli::parse_from(["x"]);
        assert_eq!(
            TrainSeedsOptions::from(c.train),
            TrainSeedsOptions::default()
        );
        let c = Cli::parse_from(["x", "--phases", "3", "-o", "/tmp/s.json", "--grid", "fine"]);
        let o = TrainSeedsOptions::from(c.train);
        assert_eq!((o.phases, o.grid), (3, TrainGrid::Fine));
        assert_eq!(o.output, PathBuf::from("/tmp/s.json"));
        assert!(Cli::try_parse_from(["x", "--grid", "huge"]).is_err());
    }

    #[derive(clap::Parser)]
    struct GraspsCli {
        #[command(flatten)]
        train: GraspsArgs,
    }

    #[test]
    fn grasps_args_parse_with_the_library_defaults() {
        let c = GraspsCli::parse_from(["x"]);
        assert_eq!(
            TrainGraspsOptions::from(c.train),
            TrainGraspsOptions::default()
        );
        let c = GraspsCli::parse_from(["x", "--scenes", "8", "--seed", "3", "-o", "/tmp/g.json"]);
        let o = TrainGraspsOptions::from(c.train);
        assert_eq!((o.scenes, o.seed), (8, 3));
        assert_eq!(o.output, PathBuf::from("/tmp/g.json"));
    }
}
