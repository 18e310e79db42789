//! The perception stage: a StereoFrame and the PointCloud of the same sequence number in, one
//! GraspHypothesis out, whatever happened: a frame without a pair gets a hypothesis whose
//! status says why, so the planner and the monitor always hear about every frame.

use crate::crop::Channels;
use crate::perceive::{FrameInput, LoadError, Models, Perceiver, Perception, PerceptionSettings};
use glam::{Mat3, Vec3};
use runtime::{Fault, Join, Msg, Out, Port, Stage, StageFault, StepContext, Writer};
use shared_types::{
    FrameId, GraspHypothesis, GraspHypothesisMeta, GraspPair, HandGrasp, ImageEncoding,
    PerceptionStatus, Point3f, PointCloud, Pose, StereoFrame,
};

/// What the perception stage can fail at; every input problem becomes a status instead.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionStageError {
    /// A model file (start-up).
    #[error(transparent)]
    Load(#[from] LoadError),
}

impl StageFault for PerceptionStageError {
    fn fault(&self) -> Fault {
        Fault::Stage
    }
}

/// The stage: a [`Perceiver`] and the torso-frame copy of the cloud.
pub struct PerceptionStage {
    perceiver: Perceiver,
    cloud: Vec<Vec3>,
}

impl PerceptionStage {
    /// Loads the models named in the settings.
    pub fn new(settings: PerceptionSettings) -> Result<Self, PerceptionStageError> {
        let models = Models::load(&settings.grasp_point_model, &settings.grasp_model)?;
        Ok(Self::with_models(settings, models))
    }

    /// A stage on models in memory.
    pub fn with_models(settings: PerceptionSettings, models: Models) -> Self {
        PerceptionStage {
            perceiver: Perceiver::new(settings, models),
            cloud: Vec::new(),
        }
    }

    /// Perception of one frame and cloud (the stage's pure part).
    pub fn run(
        &mut self,
        frame: Msg<'_, StereoFrame>,
        cloud: Msg<'_, PointCloud>,
    ) -> (Perception, u32) {
        let bad = |reason: String| Perception {
            status: PerceptionStatus::BadInput,
            reason: Some(reason),
            ..Perception::default()
        };
        let (fm, cm) = (frame.meta, cloud.meta);
        let channels = match fm.encoding() {
            Ok(ImageEncoding::Rgb8) => Channels::Rgb,
            Ok(ImageEncoding::Mono8) => Channels::Gray,
            Err(e) => return (bad(e.to_string()), 0),
        };
        if (fm.width, fm.height) != (cm.width, cm.height) {
            return (
                bad(format!(
                    "frame {}x{} and cloud {}x{} differ",
                    fm.width, fm.height, cm.width, cm.height
                )),
                0,
            );
        }
        let (w, h) = (fm.width as usize, fm.height as usize);
        if frame.data.len() != fm.payload_len() || cloud.data.len() != w * h {
            return (
                bad(format!(
                    "frame carries {} bytes (expected {}), cloud {} points (expected {})",
                    frame.data.len(),
                    fm.payload_len(),
                    cloud.data.len(),
                    w * h
                )),
                0,
            );
        }
        if !cm.camera_to_torso.is_finite() {
            return (bad("the cloud's camera_to_torso is not finite".into()), 0);
        }
        let (rot, t) = pose_parts(&cm.camera_to_torso);
        let to_torso = match cm.frame() {
            Ok(FrameId::Torso) => None,
            Ok(FrameId::Camera) => Some((rot, t)),
            Ok(other) => {
                return (bad(format!("cloud in the {} frame", other.name())), 0);
            }
            Err(e) => return (bad(e.to_string()), 0),
        };
        self.cloud.clear();
        self.cloud.extend(cloud.data.iter().map(|p: &Point3f| {
            let v = Vec3::new(p.x, p.y, p.z);
            match to_torso {
                Some((r, t)) => r * v + t,
                None => v,
            }
        }));
        let image = &frame.data[..fm.image_len()];
        let p = self.perceiver.perceive(FrameInput {
            image,
            channels,
            width: w,
            height: h,
            cloud: &self.cloud,
            viewpoint: t,
            oracle: None,
        });
        let n = self.perceiver.object().points.len() as u32;
        (p, n)
    }
}

fn pose_parts(p: &Pose) -> (Mat3, Vec3) {
    let r = p.rotation.map(|v| v as f32);
    (
        Mat3::from_cols_array(&r).transpose(),
        Vec3::new(
            p.translation[0] as f32,
            p.translation[1] as f32,
            p.translation[2] as f32,
        ),
    )
}

fn pose_of(rotation: Mat3, translation: Vec3) -> Pose {
    // Pose rotations are row-major: the transpose of glam's column-major array.
    let r = rotation.transpose().to_cols_array().map(|v| v as f64);
    Pose {
        rotation: r,
        translation: translation.to_array().map(|v| v as f64),
    }
}

/// The hypothesis meta block and pairs of a perception result (header left to the caller):
/// the paper's pair first, then the alternatives by falling score, at most `max_pairs`.
pub fn hypothesis(
    p: &Perception,
    object_points: u32,
    max_pairs: usize,
) -> (GraspHypothesisMeta, Vec<GraspPair>) {
    let space = p.selection.as_ref().map(|s| s.space).unwrap_or_default();
    let mut meta = GraspHypothesisMeta {
        status: p.status.into(),
        object_class: p.class.as_ref().map_or(u32::MAX, |c| c.0 as u32),
        object_points,
        search_space: [space.image, space.crop, space.region, space.good].map(|v| v as u32),
        ..Default::default()
    };
    if let Some(b) = &p.object_box {
        meta.object_half_extents = b.half_extents.to_array().map(|v| v as f64);
        meta.object_pose = pose_of(b.axes, b.center);
    }
    if let Some(g) = &p.grasps {
        meta.direction = g.direction.into();
    }
    let hand = |c: &crate::pair::Candidate, o: &crate::synthesis::GraspOrientation| HandGrasp {
        pose: pose_of(o.matrix(), c.point),
        probability: c.probability as f64,
        pixel: c.pixel,
        roll_symmetry: o.roll_symmetry,
        _reserved: 0,
    };
    let pairs = p
        .grasps
        .iter()
        .chain(&p.alternatives)
        .take(max_pairs)
        .map(|g| GraspPair {
            right: hand(&g.right, &g.right_rotation),
            left: hand(&g.left, &g.left_rotation),
            score: g.score as f64,
        })
        .collect();
    (meta, pairs)
}

impl Stage for PerceptionStage {
    type Input = Join<StereoFrame, PointCloud>;
    type Output = Out<GraspHypothesis>;
    type Error = PerceptionStageError;
    const INPUTS: &'static [Port] = &[Port::new("frame"), Port::new("cloud")];
    const OUTPUTS: &'static [Port] = &[Port::new("hypothesis")];

    fn process(
        &mut self,
        ctx: &StepContext,
        (frame, cloud): (Msg<'_, StereoFrame>, Msg<'_, PointCloud>),
        out: &mut Writer<'_, GraspHypothesis>,
    ) -> Result<(), Self::Error> {
        let (p, object_points) = self.run(frame, cloud);
        match &p.reason {
            None => tracing::debug!(seq = ctx.seq, "grasp pair"),
            Some(r) => tracing::info!(
                seq = ctx.seq,
                status = p.status.name(),
                "no grasp pair: {r}"
            ),
        }
        let (meta, pairs) = hypothesis(&p, object_points, out.max_elements());
        out.publish(pairs.len(), |m| {
            let header = m.meta.header;
            *m.meta = GraspHypothesisMeta { header, ..meta };
            for &(c, start, end) in &p.timings {
                m.meta.header.set_stamp(c, start, end);
            }
            m.data.copy_from_slice(&pairs);
        });
        Ok(())
    }
}
