//! Experiment V-A (paper Fig. 5): the optimisers side by side on 10 configurations of each of
//! the four objects from the scene generator (both directions, held out from the seed
//! training: [`training::phases`]); `regrasp eval optimizer` runs
//! [`run_eval_optimizer`].
//!
//! * [`algorithms`]: each algorithm on one problem, timed.
//! * [`cache`]: brute-force results on disk.
//! * [`report`]: quality normalised to the best solution found, time median and p99.
//! * [`plot`]: the PNG of Fig. 5.
//! * [`argmin_peer`]: argmin's Nelder–Mead, a peer of the planner's.

pub mod algorithms;
pub mod argmin_peer;
pub mod cache;
pub mod plot;
pub mod report;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context as _;
use planner::baselines::{HierarchicalOptions, SearchResult};
use planner::exact::{ExactProgress, exact_brute_force};
use planner::grid::{Grid, GridError, Workspace};
use planner::nelder_mead::NelderMeadOptions;
use planner::problem::{CostOptions, Problem, ProblemError};
use planner::seed_file::load_seed_database;
use planner::seeds::SeedDatabase;
use robot::{IkOptions, RobotModel};
use training::phases::{PhaseError, default_world, sample_phases};
use training::seeds::DEFAULT_SEED_PATH;
use training::support::{load_robot, progress_bar, progress_bar_with_message, thread_pool};

pub use algorithms::{Algorithm, Run, RunSizes};
pub use cache::BruteForceCache;
pub use report::{AlgorithmSummary, EvalReport, ProblemRuns};

/// The brute-force grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EvalGrid {
    /// 45° and 15 cm (~0.3 M cells, about a second a problem on 2 cores).
    Coarse,
    /// The paper's 10° and 5 cm (~5·10⁸ cells; minutes a problem by branch and bound, the
    /// reference optima of the shipped problems are in [`DEFAULT_REFERENCE_DIR`]).
    Paper,
}

impl EvalGrid {
    /// Angle (rad) and position (m) steps.
    pub fn steps(self) -> (f64, f64) {
        match self {
            EvalGrid::Coarse => (45f64.to_radians(), 0.15),
            EvalGrid::Paper => (
                planner::grid::PAPER_ANGLE_STEP,
                planner::grid::PAPER_POSITION_STEP,
            ),
        }
    }
}

/// Where brute-force results are cached by default, relative to the working directory.
pub const DEFAULT_CACHE_DIR: &str = "target/regrasp-cache/eval-optimizer";
/// The committed brute-force optima (read before the cache; `--write-reference` stores there),
/// relative to the working directory (the workspace root).
pub const DEFAULT_REFERENCE_DIR: &str = "config/eval/brute_force";

/// What `regrasp eval optimizer` runs and prints.
#[derive(Debug, Clone, PartialEq)]
pub struct OptimizerEvalOptions {
    /// Print the report as JSON instead of a table.
    pub json: bool,
    /// Also draw Fig. 5 (quality and time bars) to this PNG.
    pub plot: Option<PathBuf>,
    /// Brute-force grid.
    pub grid: EvalGrid,
    /// A smoke run: one configuration per object, tiny grids, short anytime runs.
    pub quick: bool,
    /// Configurations per object.
    pub configs: usize,
    /// Trained seed database.
    pub seeds: PathBuf,
    /// Directory of cached brute-force results.
    pub cache: PathBuf,
    /// Directory of committed brute-force optima, read first.
    pub reference: PathBuf,
    /// Store new brute-force results in `reference` too (to recompute the committed optima).
    pub write_reference: bool,
    /// Recompute brute force even when cached (the new results are still stored).
    pub no_cache: bool,
    /// Worker threads of the grid searches (0: one per core).
    pub threads: usize,
    /// Sampling seed of the configurations (the training uses others).
    pub seed: u64,
    /// Robot configuration (`None`: the built-in HERB model).
    pub robot: Option<PathBuf>,
}

impl Default for OptimizerEvalOptions {
    /// The experiment as in the paper, on its grid: a table, 10 configurations per object, the
    /// shipped seeds, the committed optima, the cache under [`DEFAULT_CACHE_DIR`].
    fn default() -> Self {
        Self {
            json: false,
            plot: None,
            grid: EvalGrid::Paper,
            quick: false,
            configs: 10,
            seeds: PathBuf::from(DEFAULT_SEED_PATH),
            cache: PathBuf::from(DEFAULT_CACHE_DIR),
            reference: PathBuf::from(DEFAULT_REFERENCE_DIR),
            write_reference: false,
            no_cache: false,
            threads: 0,
            seed: 1000,
            robot: None,
        }
    }
}

/// What to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalConfig {
    /// Objects (files or folders of `config/objects/`-style TOML).
    pub objects: Vec<PathBuf>,
    /// Configurations of each, directions alternating.
    pub configs_per_object: usize,
    /// Sampling seed.
    pub seed: u64,
    /// Brute-force steps (rad, m).
    pub grid_steps: (f64, f64),
    /// Sizes of the other runs.
    pub sizes: RunSizes,
    /// Cost options of every problem.
    pub cost: CostOptions,
}

impl EvalConfig {
    /// The experiment: 10 configurations of each object, the paper's anytime and
    /// hierarchical settings.
    pub fn paper(grid: EvalGrid, configs_per_object: usize, seed: u64) -> Self {
        Self {
            objects: vec![synth::config_dir().join("objects")],
            configs_per_object,
            seed,
            grid_steps: grid.steps(),
            sizes: RunSizes {
                anytime_evaluations: 5000,
                random_runs: 10,
                reach_samples: 200_000,
                hierarchical: HierarchicalOptions::default(),
                restarts: 3,
                max_evaluations: NelderMeadOptions::default().max_evaluations,
            },
            cost: CostOptions::default(),
        }
    }

    /// A smoke run for tests: two configurations per object (one each way), a 180°/0.6 m grid
    /// (144 cells),
    /// a one-layer 180°/0.9 m hierarchical search, 100 evaluations per optimiser, the fast IK.
    pub fn quick(seed: u64) -> Self {
        let (a, p) = (std::f64::consts::PI, 0.6);
        Self {
            objects: vec![synth::config_dir().join("objects")],
            configs_per_object: 2,
            seed,
            grid_steps: (a, p),
            sizes: RunSizes {
                anytime_evaluations: 30,
                random_runs: 3,
                reach_samples: 2000,
                hierarchical: HierarchicalOptions {
                    layers: 1,
                    angle_step: a,
                    position_step: 0.9,
                },
                restarts: 1,
                max_evaluations: 100,
            },
            cost: CostOptions {
                ik: IkOptions::fast(),
                ..CostOptions::default()
            },
        }
    }
}

/// An evaluation that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A grid cannot be built for this robot.
    #[error("grid: {0}")]
    Grid(#[from] GridError),
    /// A configuration is not a valid problem.
    #[error("configuration {index}: {source}")]
    Problem {
        /// Index.
        index: usize,
        /// Why.
        source: ProblemError,
    },
    /// The committed optima cannot be written.
    #[error("writing the reference optima to {0}: {1}")]
    Reference(PathBuf, std::io::Error),
    /// The configurations cannot be drawn.
    #[error("sampling the configurations")]
    Phases(#[from] PhaseError),
    /// The scene generator's world or objects cannot be loaded.
    #[error("loading the scene generator's world: {0:#}")]
    World(anyhow::Error),
}

/// Progress callbacks of [`evaluate_optimizers`].
pub struct Progress<'a> {
    /// Brute force of problem `index` (of `count` uncached ones) enters a phase of `units`
    /// (see [`planner::exact`]).
    pub brute_force_phase: &'a (dyn Fn(usize, usize, &'static str, u64) + Sync),
    /// Units of the phase done (from any thread).
    pub brute_force_advance: &'a (dyn Fn(u64) + Sync),
    /// One problem's other algorithms are done: problems done, of how many.
    pub problem_done: &'a dyn Fn(usize, usize),
}

/// Where brute-force optima come from and go.
#[derive(Debug, Clone, Copy, Default)]
pub struct BruteForceStore<'a> {
    /// The cache (read after `reference`, written with every new result).
    pub cache: Option<&'a BruteForceCache>,
    /// The committed optima (read first).
    pub reference: Option<&'a BruteForceCache>,
    /// Write new results to `reference` too.
    pub write_reference: bool,
    /// Recompute even what is stored.
    pub refresh: bool,
}

/// Run every algorithm on every configuration (brute force first, from the store when it
/// holds the optimum).
pub fn evaluate_optimizers(
    model: &RobotModel,
    seeds: &SeedDatabase,
    cfg: &EvalConfig,
    store: BruteForceStore<'_>,
    progress: &Progress<'_>,
) -> Result<EvalReport, EvalError> {
    let ws = Workspace::handover(model)?;
    let bf_grid = Grid::over(&ws, cfg.grid_steps.0, cfg.grid_steps.1)?;
    let world = default_world(model).map_err(EvalError::World)?;
    let lib =
        synth::ObjectLibrary::load(&cfg.objects, None).map_err(|e| EvalError::World(e.into()))?;
    let phases = sample_phases(model, &world, &lib, cfg.configs_per_object, cfg.seed)?;
    let problems = phases
        .iter()
        .enumerate()
        .map(|(index, (_, spec))| {
            Problem::with_options(model, spec.clone(), cfg.cost.clone())
                .map_err(|source| EvalError::Problem { index, source })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let threads = rayon::current_num_threads();

    // brute force: the cached results, then the rest
    let mut bf: Vec<Option<Run>> = problems
        .iter()
        .map(|p| {
            [store.reference, store.cache]
                .into_iter()
                .flatten()
                .filter(|_| !store.refresh)
                .find_map(|c| c.load(p, &bf_grid))
                .map(|r| r.0)
        })
        .collect();
    let missing = bf.iter().filter(|r| r.is_none()).count();
    let mut done = 0;
    // configuration k of every object before configuration k + 1 of any (the phases are
    // object by object), so an interrupted run leaves the first configurations of every
    // object stored: a later `configs_per_object` of that many finds them all
    let per = cfg.configs_per_object.max(1);
    let objects = problems.len() / per;
    for i in (0..problems.len()).map(|j| (j % objects.max(1)) * per + j / objects.max(1)) {
        let (p, slot) = (&problems[i], &mut bf[i]);
        if slot.is_some() {
            continue;
        }
        let t = Instant::now();
        let phase = |name, units| (progress.brute_force_phase)(done, missing, name, units);
        let r = exact_brute_force(
            p,
            &bf_grid,
            &ExactProgress {
                phase: &phase,
                advance: progress.brute_force_advance,
            },
        );
        done += 1;
        let SearchResult { x, f, evaluations } = r.best;
        let run = Run {
            x,
            cost: f,
            seconds: t.elapsed().as_secs_f64(),
            evaluations,
            trace: Vec::new(),
        };
        // a cache that cannot be written only costs time next run
        if let Some(c) = store.cache {
            let _ = c.store(p, &bf_grid, &run, threads);
        }
        if let (true, Some(c)) = (store.write_reference, store.reference) {
            c.store(p, &bf_grid, &run, threads)
                .map_err(|e| EvalError::Reference(c.dir().to_path_buf(), e))?;
        }
        *slot = Some(run);
    }

    let mut per_problem = Vec::with_capacity(problems.len());
    for ((phase, _), (p, bf)) in phases.iter().zip(problems.iter().zip(bf)) {
        let ctx = algorithms::Context {
            problem: p,
            seeds,
            grid: &bf_grid,
            workspace: &ws,
            sizes: &cfg.sizes,
        };
        let runs = Algorithm::ALL
            .iter()
            .map(|&a| {
                let r = if a == Algorithm::BruteForce {
                    bf.clone().into_iter().collect()
                } else {
                    algorithms::run(&ctx, a)
                };
                (a, r)
            })
            .collect();
        per_problem.push(ProblemRuns {
            phase: phase.clone(),
            runs,
        });
        (progress.problem_done)(per_problem.len(), problems.len());
    }
    let algorithms = Algorithm::ALL
        .iter()
        .map(|&a| report::summarise(&per_problem, a))
        .collect();
    let (a, p) = cfg.grid_steps;
    Ok(EvalReport {
        grid: format!("{:.0}deg/{p}m", a.to_degrees()),
        grid_cells: bf_grid.len(),
        threads,
        problems: per_problem.len(),
        infeasible_problems: per_problem.iter().filter(|p| !report::solvable(p)).count(),
        seeds: seeds.entries().len(),
        algorithms,
        per_problem,
    })
}

/// Run `regrasp eval optimizer`: print the table (or JSON), draw the chart when asked.
pub fn run_eval_optimizer(args: &OptimizerEvalOptions) -> anyhow::Result<()> {
    let model = load_robot(args.robot.as_deref())?;
    let seeds = load_seed_database(&args.seeds, &model)
        .context("loading the trained seeds (run `regrasp train seeds` to make them)")?;
    let cfg = if args.quick {
        EvalConfig::quick(args.seed)
    } else {
        EvalConfig::paper(args.grid, args.configs, args.seed)
    };
    let cache = BruteForceCache::new(&args.cache);
    let reference = BruteForceCache::new(&args.reference);
    let pool = thread_pool(args.threads)?;
    let bf_bar = progress_bar_with_message(0, "brute force");
    let opt_bar = progress_bar(0, "optimisers  ");
    opt_bar.set_position(0);
    let report = pool
        .install(|| {
            evaluate_optimizers(
                &model,
                &seeds,
                &cfg,
                BruteForceStore {
                    cache: Some(&cache),
                    reference: Some(&reference),
                    write_reference: args.write_reference,
                    refresh: args.no_cache,
                },
                &Progress {
                    brute_force_phase: &|i, n, name, units| {
                        bf_bar.set_message(format!("{}/{n} {name}", i + 1));
                        bf_bar.set_length(units);
                        bf_bar.set_position(0);
                    },
                    brute_force_advance: &|n| bf_bar.inc(n),
                    problem_done: &|done, total| {
                        opt_bar.set_length(total as u64);
                        opt_bar.set_position(done as u64);
                    },
                },
            )
        })
        .context("evaluating the optimisers")?;
    bf_bar.finish_and_clear();
    opt_bar.finish_and_clear();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).context("serialising the report")?
        );
    } else {
        print!("{}", report.table());
    }
    if let Some(path) = &args.plot {
        plot::plot_fig5(&report, path).context("drawing Fig. 5")?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU64, Ordering};

    fn shipped_seeds() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/models/seeds.json")
    }

    #[test]
    fn quick_eval_makes_a_well_formed_report_table_json_and_png() {
        let dir = tempfile::tempdir().unwrap();
        let cache = BruteForceCache::new(dir.path().join("cache"));
        let model = RobotModel::default_herb();
        let db = load_seed_database(&shipped_seeds(), &model).unwrap();
        let cfg = EvalConfig::quick(1000);
        let phases = AtomicU64::new(0);
        let units = AtomicU64::new(0);
        let progress = Progress {
            brute_force_phase: &|_, n, _, _| {
                assert_eq!(n, 8);
                phases.fetch_add(1, Ordering::Relaxed);
            },
            brute_force_advance: &|n| {
                units.fetch_add(n, Ordering::Relaxed);
            },
            problem_done: &|_, n| assert_eq!(n, 8),
        };
        let store = BruteForceStore {
            cache: Some(&cache),
            ..BruteForceStore::default()
        };
        let r = evaluate_optimizers(&model, &db, &cfg, store, &progress).unwrap();
        assert!(phases.into_inner() >= 16 && units.into_inner() > 0);
        assert_eq!(r.problems, 8);
        assert_eq!(r.grid_cells, 144);
        assert_eq!(r.algorithms.len(), Algorithm::ALL.len());
        for s in &r.algorithms {
            assert!(
                s.quality_mean_pct > 0.0 && s.quality_mean_pct <= 100.0,
                "{s:?}"
            );
            assert!(s.quality_min_pct <= s.quality_mean_pct);
            assert!(s.time_p99_s >= s.time_median_s && s.time_median_s >= 0.0);
            assert_eq!(s.reported_at_evaluations.is_some(), s.algorithm.anytime());
        }
        for p in &r.per_problem {
            assert!(p.best_cost().is_finite());
            let rgs = p
                .runs
                .iter()
                .find(|(a, _)| *a == Algorithm::RandomGrid)
                .unwrap();
            assert_eq!(rgs.1.len(), 3);
        }
        // brute force was cached, one file per problem
        assert_eq!(std::fs::read_dir(cache.dir()).unwrap().count(), 8);
        let table = r.table();
        for a in Algorithm::ALL {
            assert!(table.contains(a.name()), "{table}");
        }
        let json: serde_json::Value = serde_json::to_value(&r).unwrap();
        assert_eq!(
            json["algorithms"].as_array().unwrap().len(),
            Algorithm::ALL.len()
        );
        assert_eq!(json["per_problem"].as_array().unwrap().len(), 8);
        let png = dir.path().join("fig5.png");
        plot::plot_fig5(&r, &png).unwrap();
        assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    }

    #[test]
    fn a_missing_seed_file_is_an_error_naming_it() {
        let args = OptimizerEvalOptions {
            quick: true,
            seeds: PathBuf::from("/nonexistent/seeds.json"),
            ..OptimizerEvalOptions::default()
        };
        let e = run_eval_optimizer(&args).unwrap_err();
        assert!(
            format!("{e:#}").contains("/nonexistent/seeds.json"),
            "{e:#}"
        );
    }
}
