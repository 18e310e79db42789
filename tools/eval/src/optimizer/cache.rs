//! Brute-force results on disk, keyed by a hash of everything the result depends on (the
//! crate version, the robot, the problem, the cost options, the grid), so a repeated
//! evaluation reuses them. A file that cannot be read is recomputed, never trusted.

use std::path::{Path, PathBuf};

use planner::grid::Grid;
use planner::problem::Problem;
use planner::seed_file::{fnv1a, robot_fingerprint};

use crate::optimizer::algorithms::Run;

/// What a cached result is stored with.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Entry {
    /// The key's full text, checked on load (a hash collision cannot return another result).
    key: String,
    /// Worker threads of the run that took `run.seconds`.
    threads: usize,
    run: Run,
}

/// A directory of cached brute-force runs.
#[derive(Debug, Clone)]
pub struct BruteForceCache {
    dir: PathBuf,
}

/// The text a result depends on. It still starts with `planner`, where the evaluation lived
/// first, so results cached then stay valid (the version is the workspace's).
pub fn key_text(problem: &Problem<'_>, grid: &Grid) -> String {
    format!(
        "planner {}|robot {}|{:?}|{:?}|{:?}",
        env!("CARGO_PKG_VERSION"),
        robot_fingerprint(problem.model()),
        problem.spec(),
        problem.options(),
        grid
    )
}

impl BruteForceCache {
    /// Results under `dir` (created on the first store).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, key: &str) -> PathBuf {
        self.dir
            .join(format!("bf-{:016x}.json", fnv1a(key.as_bytes())))
    }

    /// The cached run of `problem` on `grid`, and the threads it ran on.
    pub fn load(&self, problem: &Problem<'_>, grid: &Grid) -> Option<(Run, usize)> {
        let key = key_text(problem, grid);
        let text = std::fs::read_to_string(self.path(&key)).ok()?;
        let e: Entry = serde_json::from_str(&text).ok()?;
        (e.key == key).then_some((e.run, e.threads))
    }

    /// Store a run (atomically: written beside, then renamed).
    pub fn store(
        &self,
        problem: &Problem<'_>,
        grid: &Grid,
        run: &Run,
        threads: usize,
    ) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.dir)?;
        let key = key_text(problem, grid);
        let path = self.path(&key);
        let e = Entry {
            key,
            threads,
            run: run.clone(),
        };
        let tmp = path.with_extension("json.tmp");
        std::fs::write(
            &tmp,
            serde_json::to_string(&e).map_err(std::io::Error::other)?,
        )?;
        std::fs::rename(tmp, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::grid::Workspace;
    use robot::RobotModel;

    #[test]
    fn stores_and_reloads_by_problem_and_grid() {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let ws = Workspace::handover(&m).unwrap();
        let coarse = Grid::over(&ws, 1.0, 0.3).unwrap();
        let fine = Grid::over(&ws, 0.5, 0.3).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let cache = BruteForceCache::new(dir.path().join("c"));
        assert!(cache.load(&p, &coarse).is_none());
        let run = Run {
            x: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            cost: 1.25,
            seconds: 3.5,
            evaluations: coarse.len(),
            trace: Vec::new(),
        };
        cache.store(&p, &coarse, &run, 2).unwrap();
        assert_eq!(cache.load(&p, &coarse), Some((run, 2)));
        assert!(cache.load(&p, &fine).is_none());
        // a damaged file is a miss
        let path = cache.path(&key_text(&p, &coarse));
        std::fs::write(&path, "{").unwrap();
        assert!(cache.load(&p, &coarse).is_none());
    }
}
