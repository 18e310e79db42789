//! Folders of rectified pairs, so public datasets feed the pipeline:
//! - the Middlebury 2014 layout: a scene folder with `im0.png`, `im1.png`, `calib.txt`, or a
//!   folder of such scene folders (played in name order);
//! - numbered pairs with one calibration file (`calib.txt` in Middlebury form, or
//!   `calibration.toml`): `left/NNN.png` + `right/NNN.png`, `left_NNN.png` + `right_NNN.png`,
//!   or `NNN_left.png` + `NNN_right.png`.

use crate::calib;
use crate::middlebury::Calib;
use crate::pair::StereoPair;
use crate::{RecordingError, Result, io_err};
use shared_types::{ImageEncoding, Pose, StereoCalibration};
use std::path::{Path, PathBuf};

/// One pair's files and calibration; images are decoded only when the pair is read.
#[derive(Debug, Clone)]
pub struct PairFiles {
    pub left: PathBuf,
    pub right: PathBuf,
    pub calibration: StereoCalibration,
    /// `torso <- camera`, when the calibration file gives it.
    pub camera_to_torso: Option<Pose>,
}

fn is_middlebury_scene(dir: &Path) -> bool {
    dir.join("im0.png").is_file() && dir.join("im1.png").is_file()
}

fn list_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| io_err(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    v.sort();
    Ok(v)
}

fn middlebury_scene(dir: &Path) -> Result<PairFiles> {
    let calib_path = dir.join("calib.txt");
    if !calib_path.is_file() {
        return Err(RecordingError::Calibration {
            path: dir.display().to_string(),
            message: "missing calibration: the Middlebury layout needs calib.txt beside im0.png and im1.png".into(),
        });
    }
    let c = Calib::load(&calib_path)?;
    Ok(PairFiles {
        left: dir.join("im0.png"),
        right: dir.join("im1.png"),
        calibration: c.calibration(),
        camera_to_torso: None,
    })
}

fn folder_calibration(dir: &Path) -> Result<(StereoCalibration, Option<Pose>)> {
    let txt = dir.join("calib.txt");
    let toml = dir.join("calibration.toml");
    if toml.is_file() {
        calib::read_toml(&toml)
    } else if txt.is_file() {
        Ok((Calib::load(&txt)?.calibration(), None))
    } else {
        Err(RecordingError::Calibration {
            path: dir.display().to_string(),
            message: "missing calibration: expected calibration.toml or calib.txt in the folder"
                .into(),
        })
    }
}

/// Key of a numbered file name: the name with the side marker removed.
fn side_key(name: &str, side: &str) -> Option<String> {
    let stem = name.strip_suffix(".png")?;
    if let Some(rest) = stem.strip_prefix(&format!("{side}_")) {
        return Some(rest.to_string());
    }
    stem.strip_suffix(&format!("_{side}")).map(str::to_string)
}

fn numbered_pairs(dir: &Path) -> Result<Vec<(PathBuf, PathBuf)>> {
    let (l, r) = (dir.join("left"), dir.join("right"));
    let mut pairs = Vec::new();
    if l.is_dir() && r.is_dir() {
        for lp in list_dir(&l)? {
            if lp.extension().is_some_and(|e| e == "png") {
                let rp = r.join(lp.file_name().unwrap_or_default());
                if rp.is_file() {
                    pairs.push((lp, rp));
                }
            }
        }
        return Ok(pairs);
    }
    let files = list_dir(dir)?;
    let name = |p: &Path| {
        p.file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_string()
    };
    for lp in &files {
        let Some(key) = side_key(&name(lp), "left") else {
            continue;
        };
        if let Some(rp) = files
            .iter()
            .find(|rp| side_key(&name(rp), "right").as_deref() == Some(key.as_str()))
        {
            pairs.push((lp.clone(), rp.clone()));
        }
    }
    Ok(pairs)
}

/// Finds the pairs of a folder in any supported layout.
pub fn scan(dir: &Path) -> Result<Vec<PairFiles>> {
    if is_middlebury_scene(dir) {
        return Ok(vec![middlebury_scene(dir)?]);
    }
    let scenes: Vec<PathBuf> = list_dir(dir)?
        .into_iter()
        .filter(|p| p.is_dir() && is_middlebury_scene(p))
        .collect();
    if !scenes.is_empty() {
        return scenes.iter().map(|s| middlebury_scene(s)).collect();
    }
    let pairs = numbered_pairs(dir)?;
    if pairs.is_empty() {
        return Err(RecordingError::Invalid {
            path: dir.display().to_string(),
            message: "no stereo pairs: expected im0.png/im1.png (Middlebury), scene folders of them, left/ and right/ folders, or left_N.png/right_N.png".into(),
        });
    }
    let (calibration, camera_to_torso) = folder_calibration(dir)?;
    Ok(pairs
        .into_iter()
        .map(|(left, right)| PairFiles {
            left,
            right,
            calibration,
            camera_to_torso,
        })
        .collect())
}

fn decode_rgb(path: &Path) -> Result<image::RgbImage> {
    let img = image::ImageReader::open(path)
        .map_err(|e| io_err(path, e))?
        .with_guessed_format()
        .map_err(|e| io_err(path, e))?
        .decode()
        .map_err(|e| RecordingError::Image {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
    Ok(img.into_rgb8())
}

/// Decodes a pair's images into `pair` (RGB8).
pub fn load_pair(files: &PairFiles, index: u64, time_ns: u64, pair: &mut StereoPair) -> Result<()> {
    let l = decode_rgb(&files.left)?;
    let r = decode_rgb(&files.right)?;
    if l.dimensions() != r.dimensions() {
        return Err(RecordingError::Invalid {
            path: files.right.display().to_string(),
            message: format!(
                "right image is {}x{} but left is {}x{}",
                r.width(),
                r.height(),
                l.width(),
                l.height()
            ),
        });
    }
    pair.index = index;
    pair.time_ns = time_ns;
    pair.width = l.width();
    pair.height = l.height();
    pair.encoding = ImageEncoding::Rgb8;
    pair.left = l.into_raw();
    pair.right = r.into_raw();
    pair.calibration = files.calibration;
    pair.camera_to_torso = files.camera_to_torso;
    Ok(())
}
