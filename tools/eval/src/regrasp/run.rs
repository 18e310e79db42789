//! One scene through the whole regrasp: the rendered stereo pair through stereo and perception
//! (as the pipeline runs them), the hypothesis through the planner from the simulated arms'
//! measured state, and the planned sequence executed by the arm adapter on the simulated robot
//! with the object placed where it truly stands (the ground truth's box, not the perceived one).
//! A grasp that misses the true object closes on nothing; one that enters it is a collision.

use crate::grasp::{FramePipeline, score_frame};
use anyhow::{Context, Result};
use arm::offline::{Cmd, Rig, execute};
use arm::settings::ArmSettings;
use nalgebra::{Isometry3, Point3};
use planner::stage::{PlannerStage, encode_commands};
use recording::StereoPair;
use serde::Serialize;
use shared_types::{Direction, Header, PerceptionStatus, PlanStatus, Pose};
use synth::gt::GroundTruthFrame;
use synth::{ObjectLibrary, ObjectModel};

/// How far (m) outside the taker's goal region the object may be set down: the planner aims
/// with the perceived box, the true object is off by the perception error.
pub const PLACE_TOLERANCE_M: f64 = 0.03;

/// Where a regrasp failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// No pair, or a grasp point outside the object's graspable regions.
    Perception,
    /// No feasible handover or sequence.
    Plan,
    /// The sequence was refused, collided, dropped the object or did not end.
    Execution,
}

impl Stage {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Perception => "perception",
            Stage::Plan => "plan",
            Stage::Execution => "execution",
        }
    }
}

/// What became of one scene in one direction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegraspOutcome {
    /// Frame index in its recording.
    pub index: u32,
    /// Object name.
    pub object: String,
    /// How the object rested on the table (`upright`, `lying`).
    pub placement: &'static str,
    /// Who gives.
    pub direction: &'static str,
    /// Perception status.
    pub perception: String,
    /// Both grasp pixels in annotated graspable regions (of the pair planned for, when the
    /// planner took an alternative).
    pub both_in_region: bool,
    /// Index of the hypothesis's pair the handover was planned for (0: the paper's).
    pub pair: Option<usize>,
    /// Pairs perception offered (the paper's and the alternatives).
    pub pairs: usize,
    /// Distance between the two grasp points of the paper's pair (m).
    pub separation_m: Option<f64>,
    /// Plan status (absent when perception gave no pair).
    pub plan: Option<String>,
    /// The sequence ran whole in the simulation (absent when not executed).
    pub executed: Option<bool>,
    /// Handed over and set down: both points graspable, feasible, run whole.
    pub success: bool,
    /// The sequence ran whole in the simulation, whatever the grasp regions (the simulation
    /// holds a box; it cannot tell a nozzle from a handle).
    pub sim_success: bool,
    /// The first stage that failed, and why.
    pub failure: Option<(Stage, String)>,
    /// Simulated seconds the sequence took.
    pub sequence_s: Option<f64>,
    /// Perception (stereo included) and planning wall time (ms).
    pub perception_ms: f64,
    /// Planning wall time (ms).
    pub plan_ms: f64,
}

/// The object's box as it truly stands: half extents and `torso <- box` (centre, axes), from
/// the mesh's bounding box and the ground truth's poses.
pub fn true_box(frame: &GroundTruthFrame, object: &ObjectModel) -> ([f64; 3], Pose) {
    let m = &frame.meta;
    let torso_object: Isometry3<f64> = synth::camera::pose_to_iso(&m.camera_to_torso)
        * synth::camera::pose_to_iso(&m.object_to_camera);
    let b = &object.bbox;
    let centre = Point3::from(std::array::from_fn::<f64, 3, _>(|k| {
        0.5 * (b.min[k] + b.max[k])
    }));
    let half = std::array::from_fn(|k| 0.5 * (b.max[k] - b.min[k]));
    let c = torso_object * centre;
    let r = torso_object.rotation.to_rotation_matrix();
    let pose = Pose {
        rotation: std::array::from_fn(|i| r[(i / 3, i % 3)]),
        translation: [c.x, c.y, c.z],
    };
    (half, pose)
}

/// The stages of a whole regrasp, run one scene at a time.
pub struct RegraspRunner {
    /// Stereo and perception.
    pub pipeline: FramePipeline,
    /// The planner (executing: it builds the regrasp sequence).
    pub planner: PlannerStage,
    /// The arm adapter's settings (the offline run sets its own clock and publishing).
    pub arm: ArmSettings,
    /// Simulated seconds a sequence may take.
    pub timeout_s: f64,
    /// Ground-truth grasp labels in place of the classifier (perfect grasp points): the share
    /// the planner, the hands and the simulation reach when perception's points are right.
    pub oracle: bool,
}

impl RegraspRunner {
    /// Runs `pair` (with its ground truth `frame`, object `object`) with `direction`.
    pub fn run(
        &mut self,
        pair: &StereoPair,
        frame: &GroundTruthFrame,
        object: &ObjectModel,
        libraries: &[ObjectLibrary],
        direction: Direction,
    ) -> Result<RegraspOutcome> {
        let t0 = std::time::Instant::now();
        let oracle = self.oracle.then_some(frame.grasp.as_slice());
        let out = self
            .pipeline
            .run_with_oracle(pair, oracle)
            .context("stereo and perception")?;
        let perception_ms = t0.elapsed().as_secs_f64() * 1e3;
        let p = &out.perception;
        let score = score_frame(
            frame,
            libraries,
            p,
            &self.pipeline.perceiver().object().pixels,
            self.pipeline.cloud(),
        );
        let mut o = RegraspOutcome {
            index: frame.meta.index,
            object: object.name.clone(),
            placement: frame.meta.scene.placement.name(),
            direction: direction.name(),
            perception: p.status.name().to_string(),
            both_in_region: score.both_in_region,
            pair: None,
            pairs: 0,
            separation_m: None,
            plan: None,
            executed: None,
            success: false,
            sim_success: false,
            failure: None,
            sequence_s: None,
            perception_ms,
            plan_ms: 0.0,
        };
        let n = self.pipeline.perceiver().object().points.len() as u32;
        let (mut meta, pairs) = perception::stage::hypothesis(p, n, usize::MAX);
        // where the pair's points fell: a rim missed by a pixel or two, or another part
        let not_graspable = |pair: Option<usize>| {
            let k = pair.unwrap_or(0);
            let which = if k > 0 {
                format!(" (alternative pair {k})")
            } else {
                String::new()
            };
            let truth = crate::grasp::run::truth_of(frame);
            let wrong: Vec<String> = pairs
                .get(k)
                .into_iter()
                .flat_map(|g| [("right", g.right.pixel), ("left", g.left.pixel)])
                .filter(|(_, px)| crate::grasp::score::label_at(&truth, *px) == 0)
                .map(|(hand, px)| {
                    format!(
                        "{hand} {}",
                        crate::grasp::score::describe_pixel(&truth, px, 20)
                    )
                })
                .collect();
            let wrong = if wrong.is_empty() {
                String::new()
            } else {
                format!(": {}", wrong.join("; "))
            };
            (
                Stage::Perception,
                format!("a grasp point outside the graspable regions{which}{wrong}"),
            )
        };
        if p.status != PerceptionStatus::Ok {
            o.failure = Some((
                Stage::Perception,
                format!(
                    "{}: {}",
                    p.status.name(),
                    p.reason.as_deref().unwrap_or("no pair")
                ),
            ));
            return Ok(o);
        }
        meta.direction = direction.into();
        o.pairs = pairs.len();
        o.separation_m = pairs.first().map(|p| {
            let (a, b) = (p.right.pose.translation, p.left.pose.translation);
            (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
        });

        let mut rig = Rig::new(ArmSettings {
            publish_divisor: 1,
            ..self.arm.clone()
        });
        let (half, pose) = true_box(frame, object);
        rig.place_object(half, &pose);
        let joints = rig.joint_states();
        let t1 = std::time::Instant::now();
        let planned = self.planner.plan(&meta, &pairs, Some(&joints));
        o.plan_ms = t1.elapsed().as_secs_f64() * 1e3;
        o.plan = Some(format!("{:?}", planned.status));
        if planned.status != PlanStatus::Feasible {
            let why = planned
                .reason
                .as_ref()
                .map_or_else(|| format!("{:?}", planned.status), |r| r.to_string());
            o.failure = Some(if score.both_in_region {
                (Stage::Plan, why)
            } else {
                not_graspable(None)
            });
            return Ok(o);
        }
        // The pair the handover was planned for: its two pixels must be graspable.
        if let Some(k) = planned.pair.filter(|&k| k > 0) {
            let truth = crate::grasp::run::truth_of(frame);
            let graspable = |px: [u32; 2]| crate::grasp::score::label_at(&truth, px) > 0;
            o.both_in_region = graspable(pairs[k].right.pixel) && graspable(pairs[k].left.pixel);
        }
        o.pair = planned.pair;
        let cmds: Vec<Cmd> = encode_commands(&planned, Header::new(1, 0), 1)
            .into_iter()
            .map(Cmd::from)
            .collect();
        let ex = execute(&mut rig, &cmds, self.timeout_s, 25);
        let region = self
            .planner
            .settings()
            .sequence
            .place
            .region(direction.taker().into());
        // The planner sets the object down by its perceived box; the true one lands off by the
        // perception error, so the region is checked with that much slack.
        let failed = ex.failure(|x, y| region.contains(x, y, PLACE_TOLERANCE_M));
        o.executed = Some(failed.is_none());
        o.sequence_s = ex.finished.then_some(ex.seconds);
        o.sim_success = failed.is_none();
        o.success = o.sim_success && o.both_in_region;
        o.failure = if o.both_in_region {
            failed.map(|f| (Stage::Execution, f))
        } else {
            Some(not_graspable(planned.pair))
        };
        Ok(o)
    }
}
