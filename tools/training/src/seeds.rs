//! Seed training (paper IV-C): a sparse grid search over many regrasping phases drawn from the
//! scene generator ([`crate::phases`]: the four objects at random places on the table, annotated
//! grasp pairs, both directions), each phase's best configuration stored with its descriptor;
//! `regrasp train seeds` runs [`run_train`]. The planner loads the result with
//! `planner::seed_file`.
//!
//! A grid round is slow (~0.7 s a phase on the coarse grid), so it covers few phases, and the
//! nearest of few phases is often far from a new one. A *refinement round*
//! ([`refine_seeds`], `regrasp train seeds --from DB`) adds many more: each new phase is
//! searched by the planner's own multi-start from the database's nearest seeds, with more
//! candidates and starts than online (~30 ms a phase), and its optimum is added. The shipped
//! database is a grid round of 480 phases and one refinement round of 8,000.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::Context;
use planner::baselines::brute_force_with_progress;
use planner::cost::{COLLISION_PENALTY, cost};
use planner::grid::{Grid, GridError, Workspace};
use planner::multi_start::{MultiStartOptions, multi_start};
use planner::nelder_mead::NelderMeadOptions;
use planner::plan::{PlanOptions, plan};
use planner::problem::{CostOptions, Problem, ProblemError};
use planner::seed_file::{
    SEED_FILE_FORMAT, SEED_FILE_VERSION, SeedFile, SeedHeader, SeedRound, load_seed_database,
    robot_fingerprint,
};
use planner::seeds::{SeedDatabase, SeedEntry, SeedError, descriptor};
use rayon::prelude::*;
use robot::RobotModel;

use crate::phases::{PhaseError, default_objects, default_world, sample_phases};
use crate::support::{load_robot, progress_bar, thread_pool};

/// The default output, relative to the workspace root.
pub const DEFAULT_SEED_PATH: &str = "config/models/seeds.json";

/// Resolution of the training grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainGrid {
    /// 60° and 25 cm, the hierarchical search's first layer (~17 k cells a phase).
    Coarse,
    /// 45° and 15 cm (~10× the cells).
    Fine,
}

impl TrainGrid {
    /// Angle (rad) and position (m) steps.
    pub fn steps(self) -> (f64, f64) {
        match self {
            TrainGrid::Coarse => (60f64.to_radians(), 0.25),
            TrainGrid::Fine => (45f64.to_radians(), 0.15),
        }
    }

    /// The grid over the robot's handover box.
    pub fn grid(self, model: &RobotModel) -> Result<Grid, GridError> {
        let (a, p) = self.steps();
        Grid::over(&Workspace::handover(model)?, a, p)
    }

    /// E.g. `"60deg/0.25m"`.
    pub fn label(self) -> String {
        let (a, p) = self.steps();
        format!("{:.0}deg/{p}m", a.to_degrees())
    }
}

/// What to train.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Phases to sample (spread evenly over the objects, directions alternating).
    pub phases: usize,
    /// Sampling seed.
    pub seed: u64,
    /// Grid of the search.
    pub grid: TrainGrid,
    /// Refine each grid optimum with Nelder–Mead (the stored seed is then a continuous optimum,
    /// what the online planner would find from it; costs ~1% of the grid search).
    pub polish: bool,
    /// How the costs are computed.
    pub cost: CostOptions,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            phases: 480,
            seed: 1,
            grid: TrainGrid::Coarse,
            polish: true,
            cost: CostOptions::default(),
        }
    }
}

/// Training that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The grid cannot be built for this robot.
    #[error("training grid: {0}")]
    Grid(#[from] GridError),
    /// A sampled phase is not a valid problem (should not happen: the sampler validates).
    #[error("phase {index}: {source}")]
    Problem {
        /// Phase index.
        index: usize,
        /// Why.
        source: ProblemError,
    },
    /// The phases cannot be drawn.
    #[error("sampling the phases")]
    Phases(#[from] PhaseError),
    /// The scene generator's world or objects cannot be loaded.
    #[error("loading the scene generator's world: {0:#}")]
    World(anyhow::Error),
    /// The base database of a refinement round does not index.
    #[error("base database: {0}")]
    Base(#[from] SeedError),
    /// A refinement round would sample phases the database already holds.
    #[error(
        "sampling seed {0} was already used by this database's training; choose another --seed"
    )]
    SeedUsed(u64),
}

/// The best configuration of one phase: the grid's best cell, polished when asked by
/// Nelder–Mead from that cell and from the default guess (a coarse grid's best cell can be a
/// colliding one when the feasible region is thin).
pub fn train_phase(
    problem: &Problem<'_>,
    grid: &Grid,
    polish: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> SeedEntry {
    let best = brute_force_with_progress(grid, |x| cost(problem, x), progress);
    let (mut x, mut f) = (best.x, best.f);
    if polish {
        for start in [best.x, problem.default_guess()] {
            let p = plan(problem, &start, &PlanOptions::default());
            if p.evaluation.cost < f {
                (x, f) = (p.x, p.evaluation.cost);
            }
        }
    }
    SeedEntry {
        direction: problem.spec().direction,
        descriptor: descriptor(problem.spec()),
        x,
        cost: f,
    }
}

/// Train a database: sample phases of all four objects, search each. `progress` receives the
/// grid cells done (for a bar of `phases × grid.len()` cells).
pub fn train_seeds(
    model: &RobotModel,
    cfg: &TrainConfig,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SeedFile, TrainError> {
    let start = Instant::now();
    let grid = cfg.grid.grid(model)?;
    let world = default_world(model).map_err(TrainError::World)?;
    let lib = default_objects().map_err(TrainError::World)?;
    let per_object = cfg.phases.div_ceil(lib.objects.len().max(1));
    let phases = sample_phases(model, &world, &lib, per_object, cfg.seed)?;
    let phases_len = phases.len();
    let mut entries = Vec::with_capacity(phases.len());
    for (index, (_, spec)) in phases.into_iter().enumerate() {
        let problem = Problem::with_options(model, spec, cfg.cost.clone())
            .map_err(|source| TrainError::Problem { index, source })?;
        let e = train_phase(&problem, &grid, cfg.polish, progress);
        // an infeasible optimum would seed the search inside a penalty: leave the phase out
        if e.cost < COLLISION_PENALTY {
            entries.push(e);
        }
    }
    Ok(SeedFile {
        header: SeedHeader {
            format: SEED_FILE_FORMAT.into(),
            version: SEED_FILE_VERSION,
            robot_fingerprint: robot_fingerprint(model),
            grid: cfg.grid.label(),
            phases: phases_len,
            seed: cfg.seed,
            polished: cfg.polish,
            seconds: start.elapsed().as_secs_f64(),
            rounds: Vec::new(),
        },
        entries,
    })
}

/// The search of a refinement round: the planner's multi-start with twice its candidates
/// and starts and a restart at a quarter of the simplex too (run on one thread each: the
/// phases are spread over the cores).
pub fn refinement_search() -> MultiStartOptions {
    let online = MultiStartOptions::default();
    MultiStartOptions {
        candidates: 2 * online.candidates,
        starts: 2 * online.starts,
        restart_scales: &[1.0, 0.5, 0.25],
        parallel: false,
        nelder_mead: NelderMeadOptions {
            max_evaluations: 2500,
            ..online.nelder_mead
        },
    }
}

/// What a refinement round samples and how it searches.
#[derive(Debug, Clone, PartialEq)]
pub struct RefineConfig {
    /// Phases to sample (spread evenly over the objects, directions alternating).
    pub phases: usize,
    /// Sampling seed (not one the database was trained on).
    pub seed: u64,
    /// The search of each phase.
    pub search: MultiStartOptions,
    /// How the costs are computed.
    pub cost: CostOptions,
}

/// Rounded to 1e-7 (rad, m, unit-vector components): the stored file stays small, and a
/// seed moves by far less than the simplex (5°, 5 cm).
fn rounded<const N: usize>(v: &[f64; N]) -> [f64; N] {
    v.map(|x| (x * 1e7).round() / 1e7)
}

/// The optimum of one phase by `search` from `base`'s nearest seeds, rounded for storage
/// (its cost recomputed at the rounded pose, the unrounded one kept if rounding loses).
pub fn refine_phase(
    problem: &Problem<'_>,
    base: &SeedDatabase,
    search: &MultiStartOptions,
) -> SeedEntry {
    let guesses = base.guesses(problem, search.candidates);
    let r = multi_start(problem, &guesses, search);
    let x = rounded(&r.x);
    let f = cost(problem, &x);
    let (x, f) = if f <= r.evaluation.cost {
        (x, f)
    } else {
        (r.x, r.evaluation.cost)
    };
    SeedEntry {
        direction: problem.spec().direction,
        descriptor: rounded(&descriptor(problem.spec())),
        x,
        cost: f,
    }
}

/// A refinement round on `base`: sample `cfg.phases` new phases, search each from the
/// nearest seeds of `base` ([`refine_phase`], in parallel over the phases), and return
/// `base` with the feasible optima added and the round in its header. `progress` receives
/// the phases done.
pub fn refine_seeds(
    model: &RobotModel,
    base: SeedFile,
    cfg: &RefineConfig,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SeedFile, TrainError> {
    let start = Instant::now();
    let used = std::iter::once(base.header.seed).chain(base.header.rounds.iter().map(|r| r.seed));
    if let Some(s) = used.into_iter().find(|s| *s == cfg.seed) {
        return Err(TrainError::SeedUsed(s));
    }
    let db = SeedDatabase::new(base.entries.clone())?;
    let world = default_world(model).map_err(TrainError::World)?;
    let lib = default_objects().map_err(TrainError::World)?;
    let per_object = cfg.phases.div_ceil(lib.objects.len().max(1));
    let phases = sample_phases(model, &world, &lib, per_object, cfg.seed)?;
    let sampled = phases.len();
    let problems = phases
        .into_iter()
        .enumerate()
        .map(|(index, (_, spec))| {
            Problem::with_options(model, spec, cfg.cost.clone())
                .map_err(|source| TrainError::Problem { index, source })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let new: Vec<SeedEntry> = problems
        .par_iter()
        .filter_map(|p| {
            let e = refine_phase(p, &db, &cfg.search);
            progress(1);
            // an infeasible optimum would seed the search inside a penalty: leave it out
            (e.cost < COLLISION_PENALTY).then_some(e)
        })
        .collect();
    let mut file = base;
    file.header.rounds.push(SeedRound {
        phases: sampled,
        seed: cfg.seed,
        search: format!(
            "multi-start: {} candidates, {} starts, restarts at {:?}",
            cfg.search.candidates, cfg.search.starts, cfg.search.restart_scales
        ),
        added: new.len(),
        seconds: start.elapsed().as_secs_f64(),
    });
    file.entries.extend(new);
    Ok(file)
}

/// What `regrasp train seeds` runs: the training, its worker threads and its output.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSeedsOptions {
    /// Regrasping phases to sample and search (rounded up to a multiple of the objects).
    pub phases: usize,
    /// Sampling seed.
    pub seed: u64,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Output file.
    pub output: PathBuf,
    /// Grid resolution.
    pub grid: TrainGrid,
    /// Store the grid optima as found, without the Nelder–Mead refinement.
    pub no_polish: bool,
    /// Robot configuration (`None`: the built-in HERB model, equal to config/robot.toml).
    pub robot: Option<PathBuf>,
    /// A refinement round on this database instead of a grid round ([`refine_seeds`]).
    pub from: Option<PathBuf>,
}

impl Default for TrainSeedsOptions {
    /// 480 phases (60 per object and direction) of seed 1 on the coarse grid, polished, to [`DEFAULT_SEED_PATH`].
    fn default() -> Self {
        Self {
            phases: 480,
            seed: 1,
            threads: 0,
            output: PathBuf::from(DEFAULT_SEED_PATH),
            grid: TrainGrid::Coarse,
            no_polish: false,
            robot: None,
            from: None,
        }
    }
}

/// Run the training and write the database.
pub fn run_train(args: &TrainSeedsOptions) -> anyhow::Result<()> {
    let model = load_robot(args.robot.as_deref())?;
    if let Some(base) = &args.from {
        return run_refine(args, &model, base);
    }
    let cfg = TrainConfig {
        phases: args.phases,
        seed: args.seed,
        grid: args.grid,
        polish: !args.no_polish,
        ..TrainConfig::default()
    };
    let grid = cfg
        .grid
        .grid(&model)
        .context("building the training grid")?;
    let bar = progress_bar(grid.len() * cfg.phases as u64, "training seeds");
    let done = AtomicU64::new(0);
    let pool = thread_pool(args.threads)?;
    let file = pool
        .install(|| {
            train_seeds(&model, &cfg, &|n| {
                // the bar is cheap, but batching keeps its lock off the hot path
                let before = done.fetch_add(n, Ordering::Relaxed);
                if (before + n) / (1 << 16) != before / (1 << 16) {
                    bar.set_position(before + n);
                }
            })
        })
        .context("training the seed database")?;
    bar.finish_and_clear();
    file.save(&args.output)
        .with_context(|| format!("writing {}", args.output.display()))?;
    let size = std::fs::metadata(&args.output)
        .map(|m| m.len())
        .unwrap_or(0);
    let mean = file.entries.iter().map(|e| e.cost).sum::<f64>() / file.entries.len().max(1) as f64;
    println!(
        "{} seeds of {} phases ({} grid, {} cells a phase) in {:.1} s, mean cost {mean:.3}: {} ({:.1} kB)",
        file.entries.len(),
        cfg.phases,
        file.header.grid,
        grid.len(),
        file.header.seconds,
        args.output.display(),
        size as f64 / 1e3,
    );
    Ok(())
}

/// `run_train` with `--from`: a refinement round on `base`.
fn run_refine(
    args: &TrainSeedsOptions,
    model: &RobotModel,
    base: &std::path::Path,
) -> anyhow::Result<()> {
    // checks the format and the robot before reading the entries
    load_seed_database(base, model)?;
    let file = SeedFile::read(base)?;
    let before = file.entries.len();
    let cfg = RefineConfig {
        phases: args.phases,
        seed: args.seed,
        search: refinement_search(),
        cost: CostOptions::default(),
    };
    let bar = progress_bar(cfg.phases as u64, "refining seeds");
    let pool = thread_pool(args.threads)?;
    let file = pool
        .install(|| refine_seeds(model, file, &cfg, &|n| bar.inc(n)))
        .with_context(|| format!("refining the seed database {}", base.display()))?;
    bar.finish_and_clear();
    file.save(&args.output)
        .with_context(|| format!("writing {}", args.output.display()))?;
    let round = file.header.rounds.last().map_or(0.0, |r| r.seconds);
    println!(
        "{} seeds ({before} from {} and {} of {} new phases) in {round:.1} s: {}",
        file.entries.len(),
        base.display(),
        file.entries.len() - before,
        cfg.phases,
        args.output.display(),
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::grid::Axis;
    use planner::seed_file::load_seed_database;

    #[test]
    fn defaults_and_grid_labels() {
        let o = TrainSeedsOptions::default();
        assert_eq!(o.output, PathBuf::from(DEFAULT_SEED_PATH));
        assert_eq!((o.phases, o.grid), (480, TrainGrid::Coarse));
        assert_eq!(TrainConfig::default().phases, o.phases);
        assert_eq!(TrainGrid::Coarse.label(), "60deg/0.25m");
        assert_eq!(TrainGrid::Fine.label(), "45deg/0.15m");
    }

    #[test]
    fn a_tiny_training_run_writes_a_loadable_database() {
        let m = RobotModel::default_herb();
        let problem = Problem::example(&m).unwrap();
        // a 3^6 grid around the default guess keeps the debug build quick
        let g = problem.default_guess();
        let step = |d: usize| if d < 3 { 0.3 } else { 0.1 };
        let grid = Grid {
            axes: std::array::from_fn(|d| Axis::around(d, g[d], step(d), step(d), None).unwrap()),
        };
        let done = AtomicU64::new(0);
        let e = train_phase(&problem, &grid, true, &|n| {
            done.fetch_add(n, Ordering::Relaxed);
        });
        assert_eq!(done.into_inner(), grid.len());
        let raw = train_phase(&problem, &grid, false, &|_| {});
        assert!(e.cost <= raw.cost && e.cost == cost(&problem, &e.x));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("seeds.json");
        let file = SeedFile {
            header: SeedHeader {
                format: SEED_FILE_FORMAT.into(),
                version: SEED_FILE_VERSION,
                robot_fingerprint: robot_fingerprint(&m),
                grid: "3^6".into(),
                phases: 1,
                seed: 0,
                polished: true,
                seconds: 0.0,
                rounds: Vec::new(),
            },
            entries: vec![e],
        };
        file.save(&path).unwrap();
        let db = load_seed_database(&path, &m).unwrap();
        let guess = db.guess(&problem);
        assert!(
            (0..6).all(|i| (guess[i] - e.x[i]).abs() < 1e-12),
            "{guess:?}"
        );
    }

    #[test]
    fn a_refinement_round_adds_the_optima_of_new_phases() {
        let m = RobotModel::default_herb();
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(DEFAULT_SEED_PATH);
        let base = SeedFile::read(&path).unwrap();
        let n = base.entries.len();
        let fast = CostOptions {
            ik: robot::IkOptions::fast(),
            ..CostOptions::default()
        };
        // a small search keeps the debug build quick
        let cfg = RefineConfig {
            phases: 4,
            seed: 77,
            search: MultiStartOptions {
                candidates: 4,
                starts: 1,
                restart_scales: &[0.5],
                nelder_mead: NelderMeadOptions {
                    max_evaluations: 200,
                    ..NelderMeadOptions::default()
                },
                parallel: false,
            },
            cost: fast.clone(),
        };
        let done = AtomicU64::new(0);
        let out = refine_seeds(&m, base.clone(), &cfg, &|k| {
            done.fetch_add(k, Ordering::Relaxed);
        })
        .unwrap();
        assert_eq!(done.into_inner(), 4, "one tick a phase");
        let round = out.header.rounds.last().unwrap();
        assert_eq!((round.phases, round.seed), (4, 77));
        assert_eq!(out.entries.len(), n + round.added);
        assert_eq!(out.entries[..n], base.entries[..]);
        for e in &out.entries[n..] {
            assert!(e.cost < COLLISION_PENALTY);
            assert!(
                e.descriptor
                    .iter()
                    .all(|v| (v * 1e7 - (v * 1e7).round()).abs() < 1e-6),
                "rounded"
            );
        }
        // each added optimum is no worse than its phase's nearest seed
        let db = SeedDatabase::new(base.entries.clone()).unwrap();
        let world = default_world(&m).unwrap();
        let lib = default_objects().unwrap();
        let phases = sample_phases(&m, &world, &lib, 1, 77).unwrap();
        let p = Problem::with_options(&m, phases[0].1.clone(), fast).unwrap();
        let e = refine_phase(&p, &db, &cfg.search);
        assert!(e.cost <= cost(&p, &db.guess(&p)));
        assert!((e.cost - cost(&p, &e.x)).abs() < 1e-12);
        // the phases of a used seed are refused
        let again = RefineConfig {
            seed: base.header.seed,
            ..cfg
        };
        assert!(matches!(
            refine_seeds(&m, base, &again, &|_| {}),
            Err(TrainError::SeedUsed(1))
        ));
    }

    /// The shipped database, trained on phases of seed 1, seeds Algorithm 1 better than the
    /// geometric default guess on phases it has not seen.
    #[test]
    fn shipped_seeds_beat_the_default_guess_on_held_out_phases() {
        let m = RobotModel::default_herb();
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(DEFAULT_SEED_PATH);
        let db = load_seed_database(&path, &m).unwrap();
        let world = default_world(&m).unwrap();
        let lib = default_objects().unwrap();
        // two per object, one in each direction
        let held_out = sample_phases(&m, &world, &lib, 2, 4242).unwrap();
        assert_eq!(held_out.len(), 8);
        let fast = CostOptions {
            ik: robot::IkOptions::fast(),
            ..CostOptions::default()
        };
        let (mut seeded, mut guessed, mut wins) = (0.0, 0.0, 0);
        for (_, spec) in held_out {
            let p = Problem::with_options(&m, spec, fast.clone()).unwrap();
            let (nearest, distance) = db.nearest(p.spec()).unwrap();
            assert!(
                distance > 0.0,
                "a held-out phase is not in the training set"
            );
            let a = plan(&p, &nearest.x, &PlanOptions::default())
                .evaluation
                .cost;
            let b = plan(&p, &p.default_guess(), &PlanOptions::default())
                .evaluation
                .cost;
            seeded += a;
            guessed += b;
            wins += usize::from(a < b);
        }
        assert!(
            seeded < guessed,
            "seeded {seeded:.3} vs default guess {guessed:.3}"
        );
        assert!(wins >= 4, "the seed won {wins} of 8");
    }
}
