//! One entry point for every kind of recording: an MCAP file or a folder of pairs.

use crate::folder::{self, PairFiles};
use crate::mcap_read::McapPairReader;
use crate::pair::StereoPair;
use crate::{RecordingError, Result};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    Mcap,
    Folder,
}

enum Inner {
    Mcap(Box<McapPairReader>),
    Folder {
        pairs: Vec<PairFiles>,
        next: usize,
        period_ns: u64,
    },
}

/// A stream of stereo pairs.
pub struct FrameSource {
    inner: Inner,
    description: String,
}

impl FrameSource {
    /// Opens `path`: an `.mcap` file, or a folder (pairs are timed at `folder_fps`).
    pub fn open(path: &Path, folder_fps: f64) -> Result<FrameSource> {
        if path.is_dir() {
            let pairs = folder::scan(path)?;
            if !(folder_fps > 0.0 && folder_fps.is_finite()) {
                return Err(RecordingError::Invalid {
                    path: path.display().to_string(),
                    message: format!("frame rate must be > 0, got {folder_fps}"),
                });
            }
            let description = format!(
                "{} ({} pair(s), folder at {folder_fps} fps)",
                path.display(),
                pairs.len()
            );
            Ok(FrameSource {
                inner: Inner::Folder {
                    pairs,
                    next: 0,
                    period_ns: (1e9 / folder_fps) as u64,
                },
                description,
            })
        } else if path.is_file() {
            let reader = McapPairReader::open(path, None)?;
            Ok(FrameSource {
                inner: Inner::Mcap(Box::new(reader)),
                description: format!("{} (MCAP)", path.display()),
            })
        } else {
            Err(RecordingError::Io {
                path: path.display().to_string(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
            })
        }
    }

    pub fn kind(&self) -> SourceKind {
        match self.inner {
            Inner::Mcap(_) => SourceKind::Mcap,
            Inner::Folder { .. } => SourceKind::Folder,
        }
    }

    pub fn describe(&self) -> &str {
        &self.description
    }

    /// Number of pairs, when known without reading the whole source.
    pub fn len_hint(&self) -> Option<usize> {
        match &self.inner {
            Inner::Mcap(_) => None,
            Inner::Folder { pairs, .. } => Some(pairs.len()),
        }
    }

    /// Reads the next pair into `pair`; `Ok(false)` at the end.
    pub fn next_into(&mut self, pair: &mut StereoPair) -> Result<bool> {
        match &mut self.inner {
            Inner::Mcap(r) => r.next_into(pair),
            Inner::Folder {
                pairs,
                next,
                period_ns,
            } => {
                let Some(files) = pairs.get(*next) else {
                    return Ok(false);
                };
                folder::load_pair(files, *next as u64, *next as u64 * *period_ns, pair)?;
                *next += 1;
                Ok(true)
            }
        }
    }
}
