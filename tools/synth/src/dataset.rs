//! `regrasp synth dataset`: training sets from random scenes, split into train and test by a
//! hash of (seed, scene index), so a seed always holds out the same scenes.
//!
//! Layout under the output folder (all paths in the manifest are relative to it):
//!
//! ```text
//! manifest.json                        DatasetManifest: seed, classes, calibration, entries
//! grasp_points/<split>/scene_NNNNN/    (a) grasp-point classifier, one folder per scene:
//!     left.png right.png                   the rendered pair (RGB8)
//!     depth.pfm disparity.pfm              ground truth (m, px; inf = none; Middlebury PFM)
//!     object_mask.png                      255 = object
//!     grasp_label.png                      1 + grasp region index, 0 = not graspable
//! object_clouds/<split>/scene_NNNNN.ply (b) object classifier: the object's points (camera
//!                                          frame, m, binary little-endian PLY); class in manifest
//! orientations/<split>.json             (c) orientation database: grasp points with their
//!                                          region and the annotated hand orientations
//! ```

use crate::camera::pose_to_iso;
use crate::error::{Result, SynthError, io_err};
use crate::gt::{self, GroundTruthMeta};
use crate::imgio;
use crate::objects::ObjectLibrary;
use crate::render::{RenderOptions, Renderer, instance};
use crate::scene::{SceneParams, World, scene_seed};
use nalgebra::{Point3, Vector3};
use recording::middlebury::pfm;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Test,
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }
}

/// The split of scene `index` for `seed`: test with probability `test_fraction`.
pub fn split_of(seed: u64, index: u32, test_fraction: f64) -> Split {
    let u = (scene_seed(seed ^ 0x5EED_5011_7000_0000, index) >> 11) as f64 / (1u64 << 53) as f64;
    if u < test_fraction {
        Split::Test
    } else {
        Split::Train
    }
}

#[derive(Debug, Clone)]
pub struct DatasetOptions {
    pub scenes: u32,
    pub seed: u64,
    pub test_fraction: f64,
    /// Grasp points per scene in the orientation database (evenly spaced over the labelled pixels).
    pub orientation_points: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspPointEntry {
    pub index: u32,
    pub split: Split,
    pub dir: String,
    pub object: String,
    pub class: String,
    pub object_pixels: usize,
    pub grasp_pixels: usize,
    pub meta: GroundTruthMeta,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CloudEntry {
    pub index: u32,
    pub split: Split,
    pub file: String,
    pub object: String,
    pub class: String,
    pub class_index: usize,
    pub points: usize,
}

/// One annotated hand orientation at a grasp point, in the camera frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrientationLabel {
    /// Hand z axis (approach), camera frame.
    pub approach: [f64; 3],
    /// `camera <- hand`, row-major.
    pub rotation: [f64; 9],
    /// The annotation's roll (rad).
    pub roll: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrientationEntry {
    pub scene: u32,
    pub object: String,
    pub class: String,
    pub region: String,
    /// Left-image pixel (column, row).
    pub pixel: [u32; 2],
    pub point_camera: [f64; 3],
    pub point_object: [f64; 3],
    pub normal_camera: [f32; 3],
    pub orientations: Vec<OrientationLabel>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetManifest {
    pub seed: u64,
    pub scenes: u32,
    pub test_fraction: f64,
    pub classes: Vec<String>,
    pub width: u32,
    pub height: u32,
    pub calibration: gt::CalibrationJson,
    pub grasp_points: Vec<GraspPointEntry>,
    pub object_clouds: Vec<CloudEntry>,
    /// Orientation database files per split and their entry counts.
    pub orientations: Vec<(Split, String, usize)>,
}

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    f.write_all(bytes).map_err(|e| io_err(path, e))
}

fn mkdir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|e| io_err(path, e))
}

/// Binary little-endian PLY of xyz points.
pub fn encode_ply(points: &[[f32; 3]]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Writes the three training sets for `opts.scenes` scenes into `out`.
pub fn write_dataset(
    out: &Path,
    world: &World,
    lib: &ObjectLibrary,
    params: &SceneParams,
    opts: &DatasetOptions,
    mut progress: impl FnMut(u32),
) -> Result<DatasetManifest> {
    if !(0.0..=1.0).contains(&opts.test_fraction) {
        return Err(SynthError::Usage(format!(
            "--test-fraction must be in 0..=1, got {}",
            opts.test_fraction
        )));
    }
    let camera = world.camera_for(params.direction);
    let c = &camera.calibration;
    let mut renderer = Renderer::new();
    let mut grasp_points = Vec::new();
    let mut object_clouds = Vec::new();
    let mut orientations: [Vec<OrientationEntry>; 2] = [Vec::new(), Vec::new()];
    for i in 0..opts.scenes {
        let scene = world.sample_scene(lib, params, opts.seed, i)?;
        let split = split_of(opts.seed, i, opts.test_fraction);
        let obj = world.scene_object(lib, &scene)?;
        let mut ro = RenderOptions::for_camera(&camera);
        ro.noise_seed = scene.seed;
        let pair = world.render(&mut renderer, lib, &scene, &ro)?;
        let (w, h) = (pair.width, pair.height);
        let g = &pair.gt;
        let meta = gt::meta_for(
            &scene,
            &camera,
            obj.grasps.iter().map(|g| g.name.clone()).collect(),
        );
        let name = format!("scene_{i:05}");

        // (a) grasp-point classifier
        let rel = format!("grasp_points/{}/{name}", split.name());
        let dir = out.join(&rel);
        mkdir(&dir)?;
        imgio::save_rgb_png(&dir.join("left.png"), w, h, &pair.left)?;
        imgio::save_rgb_png(&dir.join("right.png"), w, h, &pair.right)?;
        pfm::write(&dir.join("depth.pfm"), w, h, &g.depth)?;
        pfm::write(&dir.join("disparity.pfm"), w, h, &g.disparity)?;
        let mask: Vec<u8> = g
            .instance
            .iter()
            .map(|&v| if v == instance::OBJECT { 255 } else { 0 })
            .collect();
        imgio::save_gray_png(&dir.join("object_mask.png"), w, h, &mask)?;
        imgio::save_gray_png(&dir.join("grasp_label.png"), w, h, &g.grasp)?;
        grasp_points.push(GraspPointEntry {
            index: i,
            split,
            dir: rel,
            object: scene.object.clone(),
            class: scene.class.clone(),
            object_pixels: mask.iter().filter(|&&m| m > 0).count(),
            grasp_pixels: g.grasp.iter().filter(|&&v| v > 0).count(),
            meta: meta.clone(),
        });

        // (b) object classifier: the object's points from the exact depth
        let point = |idx: usize| -> [f64; 3] {
            let (x, y) = ((idx % w) as f64, (idx / w) as f64);
            let z = g.depth[idx] as f64;
            [(x - c.cx_left) / c.fx * z, (y - c.cy) / c.fy * z, z]
        };
        let cloud: Vec<[f32; 3]> = (0..w * h)
            .filter(|&k| g.instance[k] == instance::OBJECT && g.depth[k].is_finite())
            .map(|k| point(k).map(|v| v as f32))
            .collect();
        let rel = format!("object_clouds/{}/{name}.ply", split.name());
        mkdir(&out.join(format!("object_clouds/{}", split.name())))?;
        write_bytes(&out.join(&rel), &encode_ply(&cloud))?;
        object_clouds.push(CloudEntry {
            index: i,
            split,
            file: rel,
            object: scene.object.clone(),
            class: scene.class.clone(),
            class_index: scene.class_index,
            points: cloud.len(),
        });

        // (c) orientation database: evenly spaced grasp pixels and their hand orientations
        let labelled: Vec<usize> = (0..w * h).filter(|&k| g.grasp[k] > 0).collect();
        let take = opts.orientation_points.min(labelled.len());
        let cam_obj = pose_to_iso(&meta.object_to_camera);
        let obj_cam = cam_obj.inverse();
        for s in 0..take {
            let k = labelled[s * labelled.len() / take];
            let pc = point(k);
            let po = obj_cam * Point3::from(pc);
            let region = &obj.grasps[(g.grasp[k] - 1) as usize];
            let labels = region
                .orientations
                .iter()
                .map(|o| {
                    let r = cam_obj.rotation.to_rotation_matrix()
                        * region.hand_rotation(o, po.coords.into());
                    let m = r.matrix();
                    OrientationLabel {
                        approach: (r * Vector3::z()).into(),
                        rotation: std::array::from_fn(|j| m[(j / 3, j % 3)]),
                        roll: o.roll,
                    }
                })
                .collect();
            orientations[(split == Split::Test) as usize].push(OrientationEntry {
                scene: i,
                object: scene.object.clone(),
                class: scene.class.clone(),
                region: region.name.clone(),
                pixel: [(k % w) as u32, (k / w) as u32],
                point_camera: pc,
                point_object: po.coords.into(),
                normal_camera: g.normal[k],
                orientations: labels,
            });
        }
        progress(i + 1);
    }
    mkdir(&out.join("orientations"))?;
    let mut files = Vec::new();
    for (split, entries) in [Split::Train, Split::Test].into_iter().zip(&orientations) {
        let rel = format!("orientations/{}.json", split.name());
        let json =
            serde_json::to_vec_pretty(entries).map_err(|e| SynthError::Usage(e.to_string()))?;
        write_bytes(&out.join(&rel), &json)?;
        files.push((split, rel, entries.len()));
    }
    let manifest = DatasetManifest {
        seed: opts.seed,
        scenes: opts.scenes,
        test_fraction: opts.test_fraction,
        classes: lib.classes.clone(),
        width: camera.width,
        height: camera.height,
        calibration: gt::calibration_json(&camera),
        grasp_points,
        object_clouds,
        orientations: files,
    };
    let json =
        serde_json::to_vec_pretty(&manifest).map_err(|e| SynthError::Usage(e.to_string()))?;
    write_bytes(&out.join("manifest.json"), &json)?;
    Ok(manifest)
}

/// Reads `manifest.json` of a dataset folder.
pub fn read_manifest(dir: &Path) -> Result<DatasetManifest> {
    let p = dir.join("manifest.json");
    let text = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
    serde_json::from_slice(&text).map_err(|e| SynthError::Parse {
        path: p,
        message: e.to_string(),
    })
}
