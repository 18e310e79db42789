//! The seed database on disk: versioned JSON, with a header naming the robot configuration it
//! was trained for (a fingerprint of `RobotConfig`) and how it was trained. Loading checks
//! the header and builds the k-d trees; every failure names the file.

use std::path::{Path, PathBuf};

use robot::RobotModel;
use serde::{Deserialize, Serialize};

use crate::seeds::{SeedDatabase, SeedEntry, SeedError};

/// The `format` field of every seed file.
pub const SEED_FILE_FORMAT: &str = "regrasp-seeds";
/// The version this crate writes and reads.
pub const SEED_FILE_VERSION: u32 = 1;

/// How a database was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedHeader {
    /// Always [`SEED_FILE_FORMAT`].
    pub format: String,
    /// [`SEED_FILE_VERSION`] when written.
    pub version: u32,
    /// [`robot_fingerprint`] of the robot the costs were computed for.
    pub robot_fingerprint: String,
    /// The training grid, e.g. `"60deg/0.25m"`.
    pub grid: String,
    /// Phases asked for and the sampling seed.
    pub phases: usize,
    /// Sampling seed.
    pub seed: u64,
    /// Whether each grid optimum was refined by Nelder–Mead.
    pub polished: bool,
    /// Wall time of the training (s).
    pub seconds: f64,
    /// Refinement rounds after the grid round, in order (absent in a grid-only database).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rounds: Vec<SeedRound>,
}

/// A refinement round: more phases, each searched by the planner's multi-start from the
/// nearest seeds of the database so far; their optima are added to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedRound {
    /// Phases sampled.
    pub phases: usize,
    /// Their sampling seed.
    pub seed: u64,
    /// The search, e.g. `"multi-start: 64 candidates, 4 starts"`.
    pub search: String,
    /// Entries added (the phases with a feasible optimum).
    pub added: usize,
    /// Wall time (s).
    pub seconds: f64,
}

/// A database as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedFile {
    /// What it is and for which robot.
    pub header: SeedHeader,
    /// The examples.
    pub entries: Vec<SeedEntry>,
}

/// A seed file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SeedFileError {
    /// Reading or writing failed.
    #[error("seed database {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not JSON of the expected shape.
    #[error("seed database {path}: not a valid seed file: {source}")]
    Parse {
        /// File.
        path: PathBuf,
        /// Where and why.
        source: serde_json::Error,
    },
    /// Another format or version.
    #[error(
        "seed database {path}: format {format:?} version {version}, expected {SEED_FILE_FORMAT:?} version {SEED_FILE_VERSION}"
    )]
    Version {
        /// File.
        path: PathBuf,
        /// Format found.
        format: String,
        /// Version found.
        version: u32,
    },
    /// Trained for another robot configuration.
    #[error(
        "seed database {path}: trained for robot {found}, this robot is {expected} (retrain with `regrasp train seeds`)"
    )]
    RobotMismatch {
        /// File.
        path: PathBuf,
        /// This robot's fingerprint.
        expected: String,
        /// The file's.
        found: String,
    },
    /// The entries do not make a database.
    #[error("seed database {path}: {source}")]
    Database {
        /// File.
        path: PathBuf,
        /// Why.
        source: SeedError,
    },
}

/// FNV-1a, 64 bit: a stable hash (std's `DefaultHasher` may change between releases).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// A fingerprint of the robot's configuration: the FNV-1a hash of its JSON, in hex.
pub fn robot_fingerprint(model: &RobotModel) -> String {
    // RobotConfig is plain data; serialising it cannot fail
    let json = serde_json::to_string(model.config()).unwrap_or_default();
    format!("{:016x}", fnv1a(json.as_bytes()))
}

impl SeedFile {
    /// Write as pretty-free JSON (one line per entry would not be smaller), creating the
    /// parent directory.
    pub fn save(&self, path: &Path) -> Result<(), SeedFileError> {
        let io = |source| SeedFileError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let json = serde_json::to_string(self).map_err(|source| SeedFileError::Parse {
            path: path.to_path_buf(),
            source,
        })?;
        std::fs::write(path, json).map_err(io)
    }

    /// Read and check the format and version (not the robot).
    pub fn read(path: &Path) -> Result<Self, SeedFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| SeedFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let file: SeedFile =
            serde_json::from_str(&text).map_err(|source| SeedFileError::Parse {
                path: path.to_path_buf(),
                source,
            })?;
        if file.header.format != SEED_FILE_FORMAT || file.header.version != SEED_FILE_VERSION {
            return Err(SeedFileError::Version {
                path: path.to_path_buf(),
                format: file.header.format,
                version: file.header.version,
            });
        }
        Ok(file)
    }
}

/// Load a seed file trained for `model` and index it.
pub fn load_seed_database(path: &Path, model: &RobotModel) -> Result<SeedDatabase, SeedFileError> {
    let file = SeedFile::read(path)?;
    let expected = robot_fingerprint(model);
    if file.header.robot_fingerprint != expected {
        return Err(SeedFileError::RobotMismatch {
            path: path.to_path_buf(),
            expected,
            found: file.header.robot_fingerprint,
        });
    }
    SeedDatabase::new(file.entries).map_err(|source| SeedFileError::Database {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::{Direction, Problem};
    use crate::seeds::{DESCRIPTOR_LEN, descriptor};

    fn file(model: &RobotModel) -> SeedFile {
        let spec = Problem::example(model).unwrap().spec().clone();
        let entries = (0..5)
            .map(|k| SeedEntry {
                direction: Direction::RightToLeft,
                descriptor: std::array::from_fn(|i| descriptor(&spec)[i] + 0.1 * k as f64),
                x: [0.1 * k as f64, -0.2, 1.0 / 3.0, 0.7, -0.1, 0.9],
                cost: 1.0 + k as f64,
            })
            .collect();
        SeedFile {
            header: SeedHeader {
                format: SEED_FILE_FORMAT.into(),
                version: SEED_FILE_VERSION,
                robot_fingerprint: robot_fingerprint(model),
                grid: "test".into(),
                phases: 5,
                seed: 1,
                polished: false,
                seconds: 0.5,
                rounds: Vec::new(),
            },
            entries,
        }
    }

    /// serde_json parses floats to within an ulp or so (its exact mode is a feature off here).
    fn close(a: &SeedEntry, b: &SeedEntry) -> bool {
        let near = |x: f64, y: f64| (x - y).abs() <= 1e-14 * x.abs().max(1.0);
        a.direction == b.direction
            && near(a.cost, b.cost)
            && a.x.iter().zip(&b.x).all(|(x, y)| near(*x, *y))
            && a.descriptor
                .iter()
                .zip(&b.descriptor)
                .all(|(x, y)| near(*x, *y))
    }

    #[test]
    fn round_trips_and_indexes_the_entries() {
        let m = RobotModel::default_herb();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/seeds.json");
        let f = file(&m);
        f.save(&path).unwrap();
        let back = SeedFile::read(&path).unwrap();
        assert_eq!(back.header, f.header);
        let db = load_seed_database(&path, &m).unwrap();
        assert_eq!(db.entries().len(), f.entries.len());
        assert!(
            db.entries()
                .iter()
                .zip(&f.entries)
                .all(|(a, b)| close(a, b))
        );
        let p = Problem::example(&m).unwrap();
        let (nearest, d) = db.nearest(p.spec()).unwrap();
        assert!(close(nearest, &f.entries[0]));
        assert!(d < 1e-12);
        assert_eq!(f.entries[0].descriptor.len(), DESCRIPTOR_LEN);
    }

    #[test]
    fn missing_corrupt_foreign_and_other_robot_files_are_errors_naming_the_path() {
        let m = RobotModel::default_herb();
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("none.json");
        let e = load_seed_database(&missing, &m).unwrap_err();
        assert!(matches!(e, SeedFileError::Io { .. }));
        assert!(e.to_string().contains("none.json"), "{e}");

        let corrupt = dir.path().join("corrupt.json");
        std::fs::write(&corrupt, "{\"header\": {\"format\": ").unwrap();
        let e = load_seed_database(&corrupt, &m).unwrap_err();
        assert!(matches!(e, SeedFileError::Parse { .. }));
        assert!(e.to_string().contains("corrupt.json"), "{e}");

        let mut f = file(&m);
        f.header.version = 99;
        let other = dir.path().join("v99.json");
        f.save(&other).unwrap();
        let e = load_seed_database(&other, &m).unwrap_err();
        assert!(
            matches!(e, SeedFileError::Version { version: 99, .. }),
            "{e}"
        );

        let mut f = file(&m);
        f.header.robot_fingerprint = "0123456789abcdef".into();
        let foreign = dir.path().join("foreign.json");
        f.save(&foreign).unwrap();
        let e = load_seed_database(&foreign, &m).unwrap_err();
        assert!(matches!(e, SeedFileError::RobotMismatch { .. }));
        assert!(e.to_string().contains("foreign.json"));

        // a NaN cannot be written as JSON; a null where a number belongs is a parse error
        let f = file(&m);
        let text = serde_json::to_string(&f)
            .unwrap()
            .replacen("\"cost\":1.0", "\"cost\":null", 1);
        let nulls = dir.path().join("null.json");
        std::fs::write(&nulls, text).unwrap();
        assert!(matches!(
            load_seed_database(&nulls, &m).unwrap_err(),
            SeedFileError::Parse { .. }
        ));
    }

    #[test]
    fn fingerprint_follows_the_robot_config() {
        let m = RobotModel::default_herb();
        assert_eq!(robot_fingerprint(&m), robot_fingerprint(&m.clone()));
        let mut cfg = m.config().clone();
        cfg.table.center[0] += 0.1;
        let other = RobotModel::from_config(cfg).unwrap();
        assert_ne!(robot_fingerprint(&m), robot_fingerprint(&other));
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
