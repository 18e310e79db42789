//! Running the stages on a recording: stereo then perception on each pair, exactly as
//! `regrasp perceive` and the pipeline do, then the per-scene scoring against the ground truth
//! written beside it by `regrasp synth`.

use super::report::GraspReport;
use super::score::{SceneScore, SceneTruth, score_scene};
use anyhow::{Context, Result, bail, ensure};
use glam::{Quat, Vec3};
use perception::crop::Channels;
use perception::perceive::FrameInput;
use perception::{Models, Perceiver, Perception, PerceptionSettings};
use recording::StereoPair;
use shared_types::{Header, ImageEncoding, StereoCalibration, StereoFrameMeta};
use std::path::Path;
use stereo::stage::{CloudFrame, StereoSettings, StereoStage};
use synth::gt::GroundTruthFrame;
use synth::{GroundTruth, ObjectLibrary};

/// Stereo and perception with their buffers: one frame at a time, as the pipeline runs them.
pub struct FramePipeline {
    stereo: StereoStage,
    perceiver: Perceiver,
    points: Vec<[f32; 3]>,
    cloud: Vec<Vec3>,
    mounted_pose: shared_types::Pose,
}

/// What one frame gave.
#[derive(Debug, Clone)]
pub struct FrameOutcome {
    /// The perception outcome.
    pub perception: Perception,
    /// Stereo matching time (ms).
    pub stereo_ms: f64,
}

impl FramePipeline {
    /// The stages of a pipeline config's settings (the cloud is always in the torso frame).
    pub fn new(
        stereo: StereoSettings,
        perception: PerceptionSettings,
        models: Models,
    ) -> Result<Self> {
        Ok(FramePipeline {
            stereo: StereoStage::new(StereoSettings {
                frame: CloudFrame::Torso,
                ..stereo
            })?,
            perceiver: Perceiver::new(perception, models),
            points: Vec::new(),
            cloud: Vec::new(),
            mounted_pose: synth::StereoCamera::default_bumblebee().pose(),
        })
    }

    /// The pose `pair` is placed at: its own, or the mounted pose.
    pub fn pose_of(&self, pair: &StereoPair) -> shared_types::Pose {
        pair.camera_to_torso.unwrap_or(self.mounted_pose)
    }

    /// `torso <- camera` for pairs that carry no pose (default: the built-in camera's mount).
    pub fn with_mounted_pose(mut self, pose: shared_types::Pose) -> Self {
        self.mounted_pose = pose;
        self
    }

    /// Stereo then perception on `pair`.
    pub fn run(&mut self, pair: &StereoPair) -> Result<FrameOutcome> {
        self.run_with_oracle(pair, None)
    }

    /// As [`FramePipeline::run`], with ground-truth grasp labels (one per pixel) in place of
    /// the classifier's P when `oracle` is given: the upper bound perfect grasp points give.
    pub fn run_with_oracle(
        &mut self,
        pair: &StereoPair,
        oracle: Option<&[u8]>,
    ) -> Result<FrameOutcome> {
        pair.check().map_err(anyhow::Error::msg)?;
        let channels = match pair.encoding {
            ImageEncoding::Rgb8 => Channels::Rgb,
            ImageEncoding::Mono8 => Channels::Gray,
        };
        let meta = StereoFrameMeta {
            header: Header::new(pair.index, pair.time_ns),
            width: pair.width,
            height: pair.height,
            encoding: pair.encoding.into(),
            source_index: pair.index as u32,
            calibration: pair.calibration,
            camera_to_torso: self.pose_of(pair),
        };
        let (w, h) = (pair.width as usize, pair.height as usize);
        let mut data = Vec::with_capacity(2 * pair.left.len());
        data.extend_from_slice(&pair.left);
        data.extend_from_slice(&pair.right);
        self.points.clear();
        self.points.resize(w * h, [f32::NAN; 3]);
        let t0 = std::time::Instant::now();
        self.stereo.run(&meta, &data, &mut self.points)?;
        let stereo_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.cloud.clear();
        self.cloud
            .extend(self.points.iter().map(|&p| Vec3::from_array(p)));
        let viewpoint = Vec3::from_array(meta.camera_to_torso.translation.map(|v| v as f32));
        let perception = self.perceiver.perceive(FrameInput {
            image: &pair.left,
            channels,
            width: w,
            height: h,
            cloud: &self.cloud,
            viewpoint,
            oracle,
        });
        Ok(FrameOutcome {
            perception,
            stereo_ms,
        })
    }

    /// The perceiver (C^G and the pixel-selection buffers of the last frame).
    pub fn perceiver(&self) -> &Perceiver {
        &self.perceiver
    }

    /// The organised cloud of the last frame (torso frame, NaN = no depth).
    pub fn cloud(&self) -> &[Vec3] {
        &self.cloud
    }
}

/// The annotated hand rotations (`torso <- hand`) at each pixel of a ground-truth frame, by the
/// training's labelling (`training::grasps::orientation_entry`).
pub struct FrameAnnotations<'a> {
    object: Option<&'a synth::ObjectModel>,
    scene: &'a synth::Scene,
    calibration: StereoCalibration,
    camera_to_object: nalgebra::Isometry3<f64>,
    torso_camera: nalgebra::UnitQuaternion<f64>,
    gt: GroundTruth,
}

impl<'a> FrameAnnotations<'a> {
    /// For `frame`; its object is looked up by name in `libraries` (without it, no pixel has
    /// an annotation).
    pub fn new(frame: &'a GroundTruthFrame, libraries: &'a [ObjectLibrary]) -> Self {
        let m = &frame.meta;
        let c = &m.calibration;
        let object = libraries
            .iter()
            .flat_map(|l| l.objects.iter())
            .find(|o| o.name == m.scene.object);
        FrameAnnotations {
            object,
            scene: &m.scene,
            calibration: StereoCalibration {
                fx: c.fx,
                fy: c.fy,
                cx_left: c.cx_left,
                cx_right: c.cx_right,
                cy: c.cy,
                baseline_m: c.baseline_m,
            },
            camera_to_object: synth::camera::pose_to_iso(&m.object_to_camera),
            torso_camera: synth::camera::pose_to_iso(&m.camera_to_torso).rotation,
            gt: GroundTruth {
                width: m.width as usize,
                height: m.height as usize,
                disparity: Vec::new(),
                depth: frame.depth.clone(),
                instance: frame.instance.clone(),
                grasp: frame.grasp.clone(),
                normal: frame.normal.clone(),
                visible_right: Vec::new(),
            },
        }
    }

    /// Whether the frame's object was found in the libraries.
    pub fn has_object(&self) -> bool {
        self.object.is_some()
    }

    /// The annotations at pixel `k` (row-major).
    pub fn at(&self, k: usize) -> Option<Vec<Quat>> {
        let e = training::grasps::orientation_entry(
            self.object?,
            self.scene,
            &self.calibration,
            &self.camera_to_object,
            &self.gt,
            k,
        )?;
        Some(training::grasps::annotated_in_torso(&e, &self.torso_camera))
    }
}

/// The ground truth of `frame` that grasps are scored against.
pub fn truth_of(frame: &GroundTruthFrame) -> SceneTruth<'_> {
    let m = &frame.meta;
    SceneTruth {
        width: m.width as usize,
        height: m.height as usize,
        instance: &frame.instance,
        grasp: &frame.grasp,
        class: &m.scene.class,
    }
}

/// Scores one frame's outcome against its ground truth.
pub fn score_frame(
    frame: &GroundTruthFrame,
    libraries: &[ObjectLibrary],
    perception: &Perception,
    object_pixels: &[u32],
    cloud: &[Vec3],
) -> SceneScore {
    let m = &frame.meta;
    let truth = truth_of(frame);
    let ann = FrameAnnotations::new(frame, libraries);
    score_scene(
        m.index,
        &m.scene.object,
        &truth,
        perception,
        object_pixels,
        cloud,
        &|k| ann.at(k),
    )
}

/// Options of [`evaluate_recording`].
#[derive(Debug, Clone, Copy, Default)]
pub struct GraspEvalOptions {
    /// Only the first N frames.
    pub limit: Option<usize>,
}

/// Reads the ground truth of `path` (a `regrasp synth` recording), runs `pipeline` on each of
/// its pairs and scores them. `progress(done, total)` after each frame.
pub fn evaluate_recording(
    path: &Path,
    pipeline: &mut FramePipeline,
    libraries: &[ObjectLibrary],
    opts: GraspEvalOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<GraspReport> {
    // Its errors name the file.
    let frames = synth::gt::read_ground_truth(path)?;
    if frames.is_empty() {
        bail!(
            "{}: no ground truth (`/synth/ground_truth` messages): not a recording written by `regrasp synth`",
            path.display()
        );
    }
    let total = opts.limit.map_or(frames.len(), |n| n.min(frames.len()));
    let mut missing: Vec<String> = Vec::new();
    for f in &frames[..total] {
        if !libraries
            .iter()
            .any(|l| l.objects.iter().any(|o| o.name == f.meta.scene.object))
            && !missing.contains(&f.meta.scene.object)
        {
            missing.push(f.meta.scene.object.clone());
        }
    }
    if !missing.is_empty() {
        eprintln!(
            "warning: object(s) {} not in the object files given: their orientation errors are not scored",
            missing.join(", ")
        );
    }
    let mut source = recording::FrameSource::open(path, 10.0)
        .with_context(|| format!("{}: opening the stereo pairs", path.display()))?;
    let mut pair = StereoPair::default();
    let mut scores = Vec::with_capacity(total);
    for (i, frame) in frames.iter().take(total).enumerate() {
        let more = source
            .next_into(&mut pair)
            .with_context(|| format!("{}: reading stereo pair {i}", path.display()))?;
        ensure!(
            more,
            "{}: {} ground-truth frames but only {i} stereo pairs",
            path.display(),
            frames.len()
        );
        let m = &frame.meta;
        ensure!(
            (pair.width, pair.height) == (m.width, m.height),
            "{}: pair {i} is {}x{}, its ground truth {}x{}",
            path.display(),
            pair.width,
            pair.height,
            m.width,
            m.height
        );
        let out = pipeline
            .run(&pair)
            .with_context(|| format!("{}: frame {i}", path.display()))?;
        scores.push(score_frame(
            frame,
            libraries,
            &out.perception,
            &pipeline.perceiver().object().pixels,
            pipeline.cloud(),
        ));
        progress(i + 1, total);
    }
    Ok(GraspReport::new(path.display().to_string(), scores))
}
