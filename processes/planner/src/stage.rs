//! The planner stage as a pure function: grasp hypotheses and the arms' joint state in, a
//! handover plan (and, when executing, the regrasp sequence's arm commands) out. No IPC here;
//! the `regrasp-planner` binary moves the data.
//!
//! For each hypothesis the best grasp pair whose grasp rotations are orthonormal, whose giving
//! grasp the giver reaches and whose hands keep clear of each other and of the object is
//! planned: `q_Rini` is the IK solution nearest the giver's current configuration, `q_Lstr` is
//! the taker's current configuration (the arms' home before the first joint state arrives).
//! When executing, plans start only from a measured state no older than
//! `joint_state_max_age_ms` ([`PlannerStage::plan_from_state`]); without one the plan's status
//! is `NoJointState` and nothing is commanded. The plan message's body is all zero unless the plan is feasible; its meta's `failure` then
//! says which arm, which grasp pair and why ([`failure_reason`]).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use robot::collision::{Body, CollisionModel, OrientedBox};
use robot::ik::Unreachable;
use robot::math::Frame;
use robot::{IkError, IkOptions, JointError, JointVector, RobotModel, Side};
use runtime::{Msg, Out, Port, Stage, StepContext, WithState, Writer};
use shared_types::topic::Meta as _;
use shared_types::{
    ArmCommand, ArmCommandMeta, ArmId, ArmJointState, ArmMode, BodyKind, CollisionBody,
    FailureKind, FailureRole, GraspHypothesis, GraspHypothesisMeta, GraspPair, HandGrasp,
    HandoverPlan, HandoverPlanBody, HandoverPlanMeta, Header, JointState, JointWaypoint,
    PlanFailureReason, PlanStatus, Pose, ReachCode, ReachFailure, UnknownValue,
};

use crate::PlanOptions;
use crate::cmaes::CmaesOptions;
use crate::cost::{Contact, GraspShapes, Infeasibility};
use crate::multi_start::MultiStartOptions;
use crate::nelder_mead::NelderMeadOptions;
use crate::plan::{Optimizer, optimize_from};
use crate::pose::isometry_of;
use crate::problem::{
    CostMetric, CostOptions, Direction, Grasp, ObjectBox, Problem, ProblemError, ProblemSpec,
    rotation_deviation,
};
use crate::seed_file::SeedFileError;
use crate::seeds::SeedDatabase;
use crate::sequence::{
    ArmStep, SequenceError, SequenceInput, SequenceOptions, blocked_grasp, regrasp_sequence,
};

/// The optimiser the stage runs from the trained seeds. `regrasp eval optimizer` measured one
/// Algorithm 1 run from the nearest seed to miss the paper grid's optimum on most problems
/// (eq. 5 is rugged), CMA-ES to reach better handovers at several times the cost, and the
/// multi-start (Algorithm 1 from the best of the nearest seeds, restarted at smaller
/// simplices) to match or beat the grid on most: it is the default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerChoice {
    /// Algorithm 1 from the best `starts` of the `candidates` nearest seeds, each run
    /// restarted at ½ of the paper's simplex (`planner::multi_start`).
    #[default]
    MultiStart,
    /// CMA-ES only.
    Cmaes,
    /// The paper's Algorithm 1 (with `restarts`) only.
    NelderMead,
    /// Algorithm 1; CMA-ES from the same guess when its best handover is infeasible.
    NelderMeadThenCmaes,
}

/// `[process.settings]` of the planner process.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerSettings {
    /// Robot description (`config/robot.toml`); the built-in HERB-like model when absent.
    pub robot: Option<PathBuf>,
    /// Trained seed database (`regrasp train seeds`); the geometric default guess when absent.
    pub seeds: Option<PathBuf>,
    /// `max_displacement` (eq. 5, the paper's) or `move_time` (the synchronised move time
    /// under the velocity and acceleration limits).
    pub metric: CostMetric,
    /// Which optimiser runs from the guess.
    pub optimizer: OptimizerChoice,
    /// Nelder–Mead restarts from the best point (0: the paper's single run; `nelder_mead`).
    pub restarts: usize,
    /// Nearest seeds scored by `multi_start` (the default guess is scored too).
    pub candidates: usize,
    /// Algorithm 1 runs of `multi_start`, from the best scored seeds.
    pub starts: usize,
    /// Run `multi_start`'s starts on threads of their own (same plans; `eval optimizer`
    /// measured 28-35% less time with two starts on two free cores).
    pub parallel_starts: bool,
    /// Cost evaluations per plan, over all runs.
    pub max_evaluations: usize,
    /// Grasp pairs tried, best first, until one is reachable by the giver and its two hands
    /// keep clear of each other and of the object at their grasps.
    pub max_pairs: usize,
    /// Of those, the pairs whose handover is optimised (and, executing, whose sequence is
    /// built) before the plan gives up: a pair whose best handover is infeasible or whose
    /// sequence cannot be built hands over to the next. Each costs an optimisation.
    pub max_optimized_pairs: usize,
    /// Turns tried per pair when its grasps as perceived fail the checks before the
    /// optimisation (hands collide, giver unreachable or blocked), the grasps as perceived
    /// included: first each hand turned about its approach by the multiples of 2π/n its
    /// annotation allows (`roll_symmetry` n of the hypothesis), smallest total turn first,
    /// then those leaning by `max_tilt_deg`. 1: the grasps as perceived only.
    pub max_roll_variants: usize,
    /// When no roll of a pair passes, each hand may also lean by this much (deg) about its
    /// closing line (the approach tilts along the object, the fingers still close across it):
    /// two hands on a short object splay their wrists apart. 0: off.
    pub max_tilt_deg: f64,
    /// How far (m) a hand may be backed off along its approach so that its palm does not enter
    /// the perceived object box at the grasp (0: grasps as perceived).
    pub max_palm_standoff_m: f64,
    /// The perceived object box is widened by this much (m) on each side of its two horizontal
    /// axes (not in height: its bottom is the table): perception sees one side of the object,
    /// and a box from percentiles of the visible points falls short of its far side and rims.
    /// The arms then keep their margins from the object where it really is, and hands seated
    /// on the wider box stand off its surface a little, clear of each other.
    pub object_box_margin_m: f64,
    /// Publish the regrasp sequence's arm commands with each feasible plan.
    pub execute: bool,
    /// With `execute`, plan only from a joint state at most this old (ms, from its capture
    /// stamp to the step's start); otherwise the plan's status is `NoJointState` and nothing
    /// is commanded. Without `execute`, plans start from the last state, or home.
    pub joint_state_max_age_ms: f64,
    pub sequence: SequenceOptions,
}

impl PlannerSettings {
    /// Makes relative `robot` and `seeds` paths relative to `base` (the pipeline config's
    /// folder), so the process finds them whatever its working directory.
    pub fn resolve_paths(mut self, base: &Path) -> Self {
        for p in [&mut self.robot, &mut self.seeds].into_iter().flatten() {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        self
    }
}

impl Default for PlannerSettings {
    fn default() -> Self {
        PlannerSettings {
            robot: None,
            seeds: None,
            metric: CostMetric::default(),
            optimizer: OptimizerChoice::default(),
            restarts: 0,
            candidates: MultiStartOptions::default().candidates,
            starts: MultiStartOptions::default().starts,
            parallel_starts: MultiStartOptions::default().parallel,
            max_evaluations: 5000,
            max_pairs: 8,
            max_optimized_pairs: 3,
            max_roll_variants: 64,
            max_tilt_deg: 15.0,
            max_palm_standoff_m: 0.03,
            object_box_margin_m: 0.01,
            execute: false,
            joint_state_max_age_ms: 100.0,
            sequence: SequenceOptions::default(),
        }
    }
}

/// Why a hypothesis got no feasible plan; [`PlanFailure::status`] is what the plan carries.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanFailure {
    /// The hypothesis's direction is not a [`Direction`].
    #[error("hypothesis: {0}")]
    Direction(UnknownValue),
    /// The hypothesis carried no grasp pair.
    #[error("no grasp pair")]
    NoPairs,
    /// A joint state names an arm that does not exist.
    #[error("joint state: {0}")]
    UnknownArm(UnknownValue),
    /// A joint state is outside the arm's limits or not finite.
    #[error("joint state of the {side} arm: {source}")]
    JointState {
        /// The arm.
        side: Side,
        /// What is wrong with it.
        source: JointError,
    },
    /// A grasp of the pair has a NaN or infinite pose.
    #[error("pair {pair}: {} grasp pose is not finite", role.name())]
    GraspNotFinite {
        /// Index of the pair in the hypothesis.
        pair: usize,
        /// Whose grasp.
        role: FailureRole,
    },
    /// A grasp rotation of the pair is not orthonormal (found before any IK runs).
    #[error(
        "pair {pair}: {} grasp rotation is not a rotation (|RᵀR − I| = {deviation:.2e}, det = {det:.6})",
        role.name()
    )]
    GraspNotRotation {
        /// Index of the pair in the hypothesis.
        pair: usize,
        /// Whose grasp.
        role: FailureRole,
        /// `|RᵀR − I|` (Frobenius).
        deviation: f64,
        /// `det R`.
        det: f64,
    },
    /// The two hands at their grasps collide with each other, or a palm enters the object:
    /// no handover of the pair is feasible (on the last pair tried).
    #[error(
        "pair {pair}: at the grasps {} and {} are {:.4} m apart (must keep {:.4} m)",
        contact.a, contact.b, contact.distance, contact.required
    )]
    GraspsCollide {
        /// Index of the pair in the hypothesis.
        pair: usize,
        /// The tightest pair.
        contact: Contact,
    },
    /// The giver's arm at its grasp on the object standing on the table touches or enters
    /// something (the table, the object, the other arm): the grasp has no reach.
    #[error(
        "pair {pair}: at the giving grasp on the table {} and {} are {:.4} m apart",
        contact.a, contact.b, contact.distance
    )]
    GraspBlocked {
        /// Index of the pair in the hypothesis.
        pair: usize,
        /// The closest contact.
        contact: robot::collision::Proximity,
    },
    /// The giver cannot reach its grasp on any of the pairs tried (the last one's reason).
    #[error("pair {pair}: giver grasp unreachable: {source}")]
    GiverUnreachable {
        /// Index of the pair in the hypothesis.
        pair: usize,
        /// The IK's reason.
        source: IkError,
    },
    /// The hypothesis's object box is not usable.
    #[error("object box is invalid: half extents {0:?}")]
    ObjectBox([f64; 3]),
    /// The hypothesis's object pose has a rotation that is not orthonormal.
    #[error("object pose is not a rotation (|RᵀR − I| = {deviation:.2e}, det = {det:.6})")]
    ObjectNotRotation {
        /// `|RᵀR − I|` (Frobenius).
        deviation: f64,
        /// `det R`.
        det: f64,
    },
    /// The inputs do not make a valid problem.
    #[error("pair {pair}: {source}")]
    Problem {
        /// Index of the pair in the hypothesis.
        pair: usize,
        /// Why.
        source: ProblemError,
    },
    /// The best handover found is unreachable or collides.
    #[error("pair {pair}: best handover infeasible: {reason:?}")]
    Infeasible {
        /// Index of the pair in the hypothesis.
        pair: usize,
        /// Why, from the cost function.
        reason: Option<Infeasibility>,
    },
    /// The regrasp sequence could not be built for a feasible handover.
    #[error("sequence: {0}")]
    Sequence(SequenceError),
    /// Executing, and no fresh joint state to plan from.
    #[error("{}", match age_ms {
        Some(a) => format!("the last joint state is {a:.1} ms old (at most {max_age_ms} ms to execute from it)"),
        None => format!("no joint state has arrived (executing needs one at most {max_age_ms} ms old)"),
    })]
    NoJointState {
        /// Age of the last joint state (ms), if any arrived.
        age_ms: Option<f64>,
        /// The age allowed (ms).
        max_age_ms: f64,
    },
    /// Executing, and the arm adapter is not ready for a new sequence.
    #[error("the arms are {}: a new sequence waits until they are ready", mode.name())]
    ArmsBusy {
        /// The adapter's mode.
        mode: ArmMode,
    },
}

impl PlanFailure {
    /// The status the plan message carries.
    pub fn status(&self) -> PlanStatus {
        match self {
            PlanFailure::NoPairs => PlanStatus::NoHypothesis,
            PlanFailure::NoJointState { .. } => PlanStatus::NoJointState,
            PlanFailure::ArmsBusy { .. } => PlanStatus::ArmsBusy,
            PlanFailure::GiverUnreachable { .. } => PlanStatus::Unreachable,
            PlanFailure::GraspsCollide { .. }
            | PlanFailure::GraspBlocked { .. }
            | PlanFailure::Infeasible {
                reason: Some(Infeasibility::Collision { .. }),
                ..
            } => PlanStatus::Collision,
            PlanFailure::Infeasible { .. } => PlanStatus::Unreachable,
            PlanFailure::Direction(_)
            | PlanFailure::UnknownArm(_)
            | PlanFailure::JointState { .. }
            | PlanFailure::GraspNotFinite { .. }
            | PlanFailure::GraspNotRotation { .. }
            | PlanFailure::ObjectBox(_)
            | PlanFailure::ObjectNotRotation { .. }
            | PlanFailure::Problem { .. }
            | PlanFailure::Sequence(
                SequenceError::Option { .. }
                | SequenceError::Joint { .. }
                | SequenceError::Object(_),
            ) => PlanStatus::InvalidInput,
            PlanFailure::Sequence(_) => PlanStatus::NoMotion,
        }
    }
}

/// The arms as the adapter last reported them.
#[derive(Debug, Clone, Copy)]
pub struct Measured<'a> {
    /// Both arms' joint states.
    pub joints: &'a [ArmJointState],
    /// Time since their capture (ns).
    pub age_ns: u64,
    /// The adapter's mode.
    pub mode: ArmMode,
}

/// What the stage made of one hypothesis.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// Feasible, or the failure's status.
    pub status: PlanStatus,
    /// Who gives, who takes.
    pub direction: Direction,
    /// Cost evaluations spent.
    pub evaluations: u32,
    /// The handover (also when the sequence failed: the inputs it had).
    pub body: Option<HandoverPlanBody>,
    /// Index of the hypothesis's pair the handover was planned for.
    pub pair: Option<usize>,
    /// The regrasp sequence (empty unless executing a feasible plan).
    pub commands: Vec<ArmStep>,
    /// Why the plan is not feasible.
    pub reason: Option<PlanFailure>,
    /// `reason` as the plan message carries it ([`PlanFailureReason::NONE`] when feasible).
    pub failure: PlanFailureReason,
    /// When building the regrasp sequence began (CLOCK_MONOTONIC ns; executing only): the
    /// optimisation component ends there, so Table I's figure is the paper's optimisation
    /// alone.
    pub sequence_start_ns: Option<u64>,
}

impl Planned {
    fn failed(direction: Direction, reason: PlanFailure) -> Self {
        Planned {
            status: reason.status(),
            direction,
            evaluations: 0,
            body: None,
            pair: None,
            commands: Vec::new(),
            reason: Some(reason),
            failure: PlanFailureReason::NONE,
            sequence_start_ns: None,
        }
    }

    /// The plan message's body: the handover when feasible, all zero otherwise.
    pub fn wire_body(&self) -> HandoverPlanBody {
        match (self.status, self.body) {
            (PlanStatus::Feasible, Some(b)) => b,
            _ => HandoverPlanBody::ZERO,
        }
    }
}

/// What can stop the planner at start-up.
#[derive(Debug, thiserror::Error)]
pub enum PlannerSetupError {
    /// A setting is out of range.
    #[error("settings.{key}: {message}")]
    Setting {
        /// The key under `[process.settings]`.
        key: &'static str,
        /// What was expected.
        message: String,
    },
    /// The robot description cannot be loaded.
    #[error("settings.robot: `{}`", path.display())]
    Robot {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: robot::ConfigError,
    },
    /// The seed database cannot be loaded.
    #[error("settings.seeds: `{}`", path.display())]
    Seeds {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: SeedFileError,
    },
}

/// The planner: the robot, the trained seeds, the settings.
pub struct PlannerStage {
    model: RobotModel,
    seeds: Option<SeedDatabase>,
    settings: PlannerSettings,
    warnings: WarnLimit,
}

/// Infeasible plans are logged at most once a second per status (at 30 Hz a scene without a
/// feasible handover would otherwise print a warning every frame); the next one says how
/// many were left out.
#[derive(Debug, Default)]
struct WarnLimit {
    last: Option<(PlanStatus, u64)>,
    skipped: u64,
}

impl WarnLimit {
    const PERIOD_NS: u64 = 1_000_000_000;

    /// Whether to log a plan of `status` at `now_ns`, and how many were left out before it.
    fn admit(&mut self, status: PlanStatus, now_ns: u64) -> Option<u64> {
        let fresh = self
            .last
            .is_none_or(|(s, at)| s != status || now_ns.saturating_sub(at) >= Self::PERIOD_NS);
        if fresh {
            self.last = Some((status, now_ns));
            Some(std::mem::take(&mut self.skipped))
        } else {
            self.skipped += 1;
            None
        }
    }
}

impl PlannerStage {
    /// Loads the robot and the seed database the settings name; errors name the key and file.
    pub fn new(settings: PlannerSettings) -> Result<Self, PlannerSetupError> {
        settings
            .sequence
            .validate()
            .map_err(|e| PlannerSetupError::Setting {
                key: "sequence",
                message: e.to_string(),
            })?;
        for (key, value) in [
            ("max_evaluations", settings.max_evaluations),
            ("max_pairs", settings.max_pairs),
            ("max_optimized_pairs", settings.max_optimized_pairs),
            ("max_roll_variants", settings.max_roll_variants),
        ] {
            if value == 0 {
                return Err(PlannerSetupError::Setting {
                    key,
                    message: "expected at least 1".into(),
                });
            }
        }
        for (key, value) in [
            ("max_palm_standoff_m", settings.max_palm_standoff_m),
            ("object_box_margin_m", settings.object_box_margin_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(PlannerSetupError::Setting {
                    key,
                    message: format!("expected a finite distance >= 0 m, got {value}"),
                });
            }
        }
        let tilt = settings.max_tilt_deg;
        if !(tilt.is_finite() && (0.0..=45.0).contains(&tilt)) {
            return Err(PlannerSetupError::Setting {
                key: "max_tilt_deg",
                message: format!("expected an angle in 0..=45 deg, got {tilt}"),
            });
        }
        let age = settings.joint_state_max_age_ms;
        if !(age.is_finite() && age > 0.0) {
            return Err(PlannerSetupError::Setting {
                key: "joint_state_max_age_ms",
                message: format!("expected a finite age > 0 ms, got {age}"),
            });
        }
        let model = match &settings.robot {
            Some(p) => {
                RobotModel::from_toml_file(p).map_err(|source| PlannerSetupError::Robot {
                    path: p.clone(),
                    source,
                })?
            }
            None => RobotModel::default_herb(),
        };
        let seeds =
            match &settings.seeds {
                Some(p) => Some(crate::seed_file::load_seed_database(p, &model).map_err(
                    |source| PlannerSetupError::Seeds {
                        path: p.clone(),
                        source,
                    },
                )?),
                None => None,
            };
        Ok(PlannerStage {
            model,
            seeds,
            settings,
            warnings: WarnLimit::default(),
        })
    }

    /// The robot model plans are made for.
    pub fn settings(&self) -> &PlannerSettings {
        &self.settings
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Plans one hypothesis from the measured joint state (its arms and age, ns): when
    /// executing, only from one at most `joint_state_max_age_ms` old.
    pub fn plan_from_state(
        &self,
        meta: &GraspHypothesisMeta,
        pairs: &[GraspPair],
        state: Option<Measured<'_>>,
    ) -> Planned {
        let max_age_ms = self.settings.joint_state_max_age_ms;
        if self.settings.execute {
            let age_ms = state.map(|s| s.age_ns as f64 / 1e6);
            let why = if age_ms.is_none_or(|a| a > max_age_ms) {
                Some(PlanFailure::NoJointState { age_ms, max_age_ms })
            } else {
                // a new sequence starts only from arms that hold still, ready for it
                state
                    .map(|s| s.mode)
                    .filter(|m| !matches!(m, ArmMode::Ready | ArmMode::Holding))
                    .map(|mode| PlanFailure::ArmsBusy { mode })
            };
            if let Some(why) = why {
                let direction = meta.direction().unwrap_or(Direction::RightToLeft);
                let mut planned = Planned::failed(direction, why);
                if let Some(why) = &planned.reason {
                    planned.failure = failure_reason(self.model.collision(), direction, why);
                }
                return planned;
            }
        }
        self.plan(meta, pairs, state.map(|s| s.joints))
    }

    /// Plans one hypothesis (from `joints`, or home without them).
    pub fn plan(
        &self,
        meta: &GraspHypothesisMeta,
        pairs: &[GraspPair],
        joints: Option<&[ArmJointState]>,
    ) -> Planned {
        let mut planned = self.plan_hypothesis(meta, pairs, joints);
        if let Some(why) = &planned.reason {
            planned.failure = failure_reason(self.model.collision(), planned.direction, why);
        }
        planned
    }

    fn plan_hypothesis(
        &self,
        meta: &GraspHypothesisMeta,
        pairs: &[GraspPair],
        joints: Option<&[ArmJointState]>,
    ) -> Planned {
        let direction = match meta.direction() {
            Ok(d) => d,
            Err(e) => return Planned::failed(Direction::RightToLeft, PlanFailure::Direction(e)),
        };
        let fail = |reason| Planned::failed(direction, reason);
        if pairs.is_empty() {
            return fail(PlanFailure::NoPairs);
        }
        let (g, t) = (Side::from(direction.giver()), Side::from(direction.taker()));
        let now = match current_configurations(&self.model, joints) {
            Ok(now) => now,
            Err(why) => return fail(why),
        };
        let (q_giver_now, q_taker_now) = (now[g.index()], now[t.index()]);
        let perceived = match perceived_box(meta, self.settings.object_box_margin_m) {
            Ok(b) => b,
            Err(why) => return fail(why),
        };

        let options = CostOptions {
            metric: self.settings.metric,
            ..CostOptions::default()
        };
        // Pairs by rank: one whose grasps are rotations, whose giving grasp the giver reaches,
        // and whose hands keep clear of each other and of the object (the same at every
        // handover pose, so a pair that fails this is not optimised) is optimised; when its
        // best handover is infeasible or its regrasp sequence cannot be built, the next one is,
        // up to `max_optimized_pairs`.
        let mut last_err = PlanFailure::NoPairs;
        let mut last: Option<Planned> = None;
        let (mut evaluations, mut optimized) = (0u32, 0usize);
        'pairs: for (i, pair) in pairs.iter().take(self.settings.max_pairs).enumerate() {
            let (giver_wire, taker_wire) = match direction {
                Direction::RightToLeft => (&pair.right, &pair.left),
                Direction::LeftToRight => (&pair.left, &pair.right),
            };
            let grasps = grasp_of(giver_wire, i, FailureRole::Giver)
                .and_then(|g| Ok((g, grasp_of(taker_wire, i, FailureRole::Taker)?)));
            let (giver, taker) = match grasps {
                Ok(g) => g,
                Err(why) => {
                    last_err = why;
                    continue;
                }
            };
            let variants = grasp_variants(
                [giver_wire.roll_symmetry, taker_wire.roll_symmetry],
                self.settings.max_tilt_deg.to_radians(),
                self.settings.max_roll_variants,
            );
            for (k, &[turn_g, turn_t]) in variants.iter().enumerate() {
                let (giver, taker, object) = self.turned_pair(
                    direction,
                    (&giver, &taker),
                    [turn_g, turn_t],
                    perceived.as_ref(),
                );
                let prepared = self.prepare_pair(
                    direction,
                    i,
                    (giver, taker),
                    &object,
                    &options,
                    q_giver_now,
                    q_taker_now,
                );
                let (q_giver, problem) = match prepared {
                    Ok(p) => p,
                    Err(why) => {
                        // the reason of the grasps as perceived
                        if k == 0 {
                            last_err = why;
                        }
                        continue;
                    }
                };
                if k > 0 {
                    tracing::debug!(
                        pair = i,
                        giver_roll_deg = turn_g.roll.to_degrees(),
                        giver_tilt_deg = turn_g.tilt.to_degrees(),
                        taker_roll_deg = turn_t.roll.to_degrees(),
                        taker_tilt_deg = turn_t.tilt.to_degrees(),
                        "the grasps as perceived fail; planning them turned"
                    );
                }
                let mut planned =
                    self.optimize_pair(direction, i, q_giver, &problem, q_giver_now, q_taker_now);
                evaluations = evaluations.saturating_add(planned.evaluations);
                planned.evaluations = evaluations;
                if planned.status == PlanStatus::Feasible {
                    return planned;
                }
                last = Some(planned);
                optimized += 1;
                if optimized >= self.settings.max_optimized_pairs {
                    break 'pairs;
                }
                // one optimisation per pair: the next pair differs more than another roll
                continue 'pairs;
            }
        }
        match last {
            Some(planned) => planned,
            None => fail(last_err),
        }
    }

    /// The pair's grasps as perceived turned by `turns` (giver, taker), each palm then seated
    /// on the box, and the object's box in the turned giving hand's frame (every turn of that
    /// hand moves it there; the object stays where perception saw it).
    fn turned_pair(
        &self,
        direction: Direction,
        (giver, taker): (&Grasp, &Grasp),
        turns: [HandTurn; 2],
        perceived: Option<&OrientedBox>,
    ) -> (Grasp, Grasp, ObjectBox) {
        let (g, t) = (Side::from(direction.giver()), Side::from(direction.taker()));
        let (mut giver, mut taker) = (turns[0].apply(giver), turns[1].apply(taker));
        if let Some(b) = perceived {
            // seated after the turn, from the point as perceived: a tilted palm may dip into
            // the box where the upright one did not, and the standoff is bounded once
            let col = self.model.collision();
            let standoff = self.settings.max_palm_standoff_m;
            seat_palm(col, g, &mut giver, b, standoff);
            seat_palm(col, t, &mut taker, b, standoff);
        }
        let object = object_box(perceived, &giver, &taker);
        (giver, taker, object)
    }

    /// The checks a grasp pair passes before its handover is optimised: the hands clear of
    /// each other and of the object at the grasps (the same at every handover pose, and no IK
    /// needed), the giver reaching its grasp, and its arm there clear of the table, the object
    /// and the other arm. The giver's configuration at its grasp and the problem.
    #[allow(clippy::too_many_arguments)]
    fn prepare_pair<'m>(
        &'m self,
        direction: Direction,
        pair: usize,
        (giver, taker): (Grasp, Grasp),
        object: &ObjectBox,
        options: &CostOptions,
        q_giver_now: JointVector,
        q_taker_now: JointVector,
    ) -> Result<([f64; 7], Problem<'m>), PlanFailure> {
        let g = Side::from(direction.giver());
        let (held, held_box) = object
            .shapes(direction)
            .map_err(|source| PlanFailure::Problem { pair, source })?;
        let shapes = GraspShapes {
            direction,
            object: &held,
            object_box: &held_box,
            clearance: options.clearance,
        };
        if let Some(contact) =
            shapes.contact(self.model.collision(), &giver.frame(), &taker.frame())
            && contact.slack() < 0.0
        {
            return Err(PlanFailure::GraspsCollide { pair, contact });
        }
        let q_giver = self
            .model
            .solve_ik(
                g,
                &giver.frame().to_isometry(),
                &q_giver_now,
                &IkOptions::default(),
            )
            .map_err(|source| PlanFailure::GiverUnreachable { pair, source })?
            .q;
        let spec = ProblemSpec {
            direction,
            giver_grasp: giver,
            taker_grasp: taker,
            q_giver,
            q_taker: q_taker_now,
            object: *object,
        };
        let problem = Problem::with_options(&self.model, spec, options.clone())
            .map_err(|source| PlanFailure::Problem { pair, source })?;
        let s = problem.spec();
        if let Some(contact) = blocked_grasp(
            &self.model,
            g,
            &q_giver,
            &q_taker_now,
            &s.object.half_extents,
            &s.object.pose_in_giver_hand,
        ) {
            return Err(PlanFailure::GraspBlocked { pair, contact });
        }
        Ok((q_giver, problem))
    }

    /// Optimises the handover of pair `pair` (its giving grasp reached at `q_giver`) and, when
    /// executing, builds its regrasp sequence.
    fn optimize_pair(
        &self,
        direction: Direction,
        pair: usize,
        q_giver: [f64; 7],
        problem: &Problem<'_>,
        q_giver_now: [f64; 7],
        q_taker_now: [f64; 7],
    ) -> Planned {
        let fail = |reason| Planned::failed(direction, reason);
        let g = Side::from(direction.giver());
        let guesses = match &self.seeds {
            Some(db) => db.guesses(problem, self.settings.candidates),
            None => vec![problem.default_guess()],
        };
        let cmaes = CmaesOptions {
            max_evaluations: self.settings.max_evaluations,
            ..CmaesOptions::default()
        };
        let nelder_mead = PlanOptions {
            nelder_mead: NelderMeadOptions {
                max_evaluations: self.settings.max_evaluations,
                ..NelderMeadOptions::default()
            },
            restarts: self.settings.restarts,
        };
        let starts = self.settings.starts.max(1);
        let multi = MultiStartOptions {
            candidates: self.settings.candidates,
            starts,
            nelder_mead: NelderMeadOptions {
                // the plan's budget shared by the starts
                max_evaluations: (self.settings.max_evaluations / starts).max(1),
                ..NelderMeadOptions::default()
            },
            parallel: self.settings.parallel_starts,
            ..MultiStartOptions::default()
        };
        let optimizer = match self.settings.optimizer {
            OptimizerChoice::MultiStart => Optimizer::MultiStart(multi),
            OptimizerChoice::Cmaes => Optimizer::Cmaes(cmaes),
            OptimizerChoice::NelderMead => Optimizer::NelderMead(nelder_mead),
            OptimizerChoice::NelderMeadThenCmaes => {
                Optimizer::NelderMeadThenCmaes(nelder_mead, cmaes)
            }
        };
        let p = optimize_from(problem, &guesses, &optimizer);
        let evaluations = p.evaluations.min(u32::MAX as usize) as u32;
        let e = &p.evaluation;
        let (Some(q_giver_opt), Some(q_taker_opt), true) = (e.q_giver, e.q_taker, e.feasible)
        else {
            return Planned {
                evaluations,
                ..fail(PlanFailure::Infeasible {
                    pair,
                    reason: e.reason.clone(),
                })
            };
        };
        let (right, left) = match g {
            Side::Right => ((&q_giver, &q_giver_opt), (&q_taker_now, &q_taker_opt)),
            Side::Left => ((&q_taker_now, &q_taker_opt), (&q_giver, &q_giver_opt)),
        };
        let move_time_s = self.model.dual_move_time(right, left).unwrap_or(f64::NAN);
        let body = HandoverPlanBody {
            q_giver_initial: q_giver,
            q_giver_optimal: q_giver_opt,
            q_taker_start: q_taker_now,
            q_taker_optimal: q_taker_opt,
            giver_hand_pose: pose_of(&isometry_of(&p.x)),
            cost: e.cost,
            move_time_s,
        };
        let sequence_start_ns = self
            .settings
            .execute
            .then(shared_types::clock::monotonic_ns);
        let commands = if self.settings.execute {
            let input = SequenceInput {
                direction,
                q_giver_now,
                q_giver_grasp: q_giver,
                q_giver_handover: q_giver_opt,
                q_taker_now,
                q_taker_handover: q_taker_opt,
                object_half_extents: problem.spec().object.half_extents,
                object_in_giver_hand: problem.spec().object.pose_in_giver_hand,
            };
            match regrasp_sequence(&self.model, &input, &self.settings.sequence) {
                Ok(c) => c,
                Err(err) => {
                    return Planned {
                        evaluations,
                        body: Some(body),
                        pair: Some(pair),
                        sequence_start_ns,
                        ..fail(PlanFailure::Sequence(err))
                    };
                }
            }
        } else {
            Vec::new()
        };
        Planned {
            status: PlanStatus::Feasible,
            direction,
            evaluations,
            body: Some(body),
            pair: Some(pair),
            commands,
            reason: None,
            failure: PlanFailureReason::NONE,
            sequence_start_ns,
        }
    }
}

/// The most rolls of one hand tried (every 10°).
const MAX_ROLL_SYMMETRY: u32 = 36;

/// How the planner turns one hand from its grasp as perceived, about the grasp centre.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct HandTurn {
    /// About the approach (the hand's z; rad): one of the rolls the annotation allows.
    roll: f64,
    /// Then about the closing line (the hand's y, the fingers' axis of closure; rad): the
    /// approach leans along the object, the fingers still close across it.
    tilt: f64,
}

impl HandTurn {
    /// `grasp` turned.
    fn apply(&self, grasp: &Grasp) -> Grasp {
        if *self == HandTurn::default() {
            return *grasp;
        }
        let roll = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), self.roll);
        let tilt = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), self.tilt);
        Grasp {
            position: grasp.position,
            rotation: grasp.rotation * *(roll * tilt).matrix(),
        }
    }
}

/// The turns of the giving and the taking hand a pair is tried at: the grasps as perceived
/// first; then the rolls about their approaches that grasps of roll symmetry `n` allow (see
/// `HandGrasp::roll_symmetry`), smallest total turn first; then, with `max_tilt` > 0 (rad),
/// each of those with one hand, then both, tilted by ±`max_tilt` about its closing line. At
/// most `max`.
fn grasp_variants(n: [u32; 2], max_tilt: f64, max: usize) -> Vec<[HandTurn; 2]> {
    let rolls = |n: u32| -> Vec<f64> {
        // more than MAX_ROLL_SYMMETRY (from a bad hypothesis) is read as that many
        let n = n.clamp(1, MAX_ROLL_SYMMETRY);
        let step = std::f64::consts::TAU / n as f64;
        // 0, +step, −step, +2 step, ...: each roll once, the half turn at the end
        (0..n)
            .map(|k| {
                let k = k as i64;
                let m = if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) };
                m as f64 * step
            })
            .collect()
    };
    let tilts: Vec<f64> = if max_tilt > 0.0 {
        vec![0.0, max_tilt, -max_tilt]
    } else {
        vec![0.0]
    };
    let hand = |n: u32| -> Vec<HandTurn> {
        rolls(n)
            .into_iter()
            .flat_map(|roll| tilts.iter().map(move |&tilt| HandTurn { roll, tilt }))
            .collect()
    };
    let (giver, taker) = (hand(n[0]), hand(n[1]));
    let mut variants: Vec<[HandTurn; 2]> = giver
        .iter()
        .flat_map(|&a| taker.iter().map(move |&b| [a, b]))
        .collect();
    let key = |v: &[HandTurn; 2]| {
        let tilted = v.iter().filter(|t| t.tilt != 0.0).count();
        (tilted, v[0].roll.abs() + v[1].roll.abs())
    };
    // stable: among equal keys the giver's smaller roll first
    variants.sort_by(|x, y| {
        let (a, b) = (key(x), key(y));
        a.0.cmp(&b.0).then(a.1.total_cmp(&b.1))
    });
    variants.truncate(max.max(1));
    variants
}

/// Backs the hand of `side` off along its approach until its palm no longer enters the
/// object's box, by at most `max_standoff` (m): the grasp point is a surface point and the
/// approach the surface's normal there, so on a curved or tilted face the palm's edge can dip
/// into the box the planner holds. The fingers reach past the point and still close on it.
/// A palm deeper than that is left for the grasp check to reject.
fn seat_palm(
    col: &CollisionModel,
    side: Side,
    grasp: &mut Grasp,
    object: &OrientedBox,
    max_standoff: f64,
) {
    let approach = grasp.rotation.column(2).into_owned();
    let start = grasp.position;
    // a few steps: the depth along the approach can exceed the signed distance on a slant
    for _ in 0..4 {
        let hand = col.pose_hand(side, &grasp.frame().to_isometry());
        let Some(p) = col.holding_hand_object(&hand, object) else {
            return;
        };
        if p.distance >= 0.0 {
            return;
        }
        let next = grasp.position - approach * (1e-3 - p.distance);
        if (next - start).norm() > max_standoff {
            grasp.position = start;
            return;
        }
        grasp.position = next;
    }
}

/// Both arms' configurations now: from the joint state, or home before the first one.
fn current_configurations(
    model: &RobotModel,
    joints: Option<&[ArmJointState]>,
) -> Result<[JointVector; 2], PlanFailure> {
    let mut now = [model.arm(Side::Right).home, model.arm(Side::Left).home];
    let Some(joints) = joints else {
        return Ok(now);
    };
    for s in joints {
        let side = Side::from(s.arm().map_err(PlanFailure::UnknownArm)?);
        model
            .arm(side)
            .check_configuration(&s.q)
            .map_err(|source| PlanFailure::JointState { side, source })?;
        now[side.index()] = s.q;
    }
    Ok(now)
}

fn rotation_of(p: &Pose) -> Matrix3<f64> {
    Matrix3::from_row_slice(&p.rotation)
}

/// Largest `|RᵀR − I|` and `|det R − 1|` of a rotation in a hypothesis. Perception computes in
/// f32, whose products of rotations drift by a few 1e-7 per operation, so this is looser than
/// the problem's [`ROTATION_TOLERANCE`](crate::problem::ROTATION_TOLERANCE); a rotation within
/// it is made exact (its polar factor) before anything uses it.
pub const WIRE_ROTATION_TOLERANCE: f64 = 1e-4;

/// The rotation matrix nearest `r` (which is within [`WIRE_ROTATION_TOLERANCE`] of one).
fn nearest_rotation(r: &Matrix3<f64>) -> Matrix3<f64> {
    // the orthogonal polar factor U Vᵀ (the closest orthonormal matrix in Frobenius norm); r
    // is within the tolerance of a rotation, so its determinant is positive
    let svd = r.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => u * v_t,
        _ => *r,
    }
}

fn pose_of(iso: &Isometry3<f64>) -> Pose {
    let r = iso.rotation.to_rotation_matrix();
    let m = r.matrix();
    Pose {
        rotation: std::array::from_fn(|i| m[(i / 3, i % 3)]),
        translation: iso.translation.vector.into(),
    }
}

/// The grasp of a hand (pair `pair`, `role`'s): its pose must be finite, its rotation
/// orthonormal within [`WIRE_ROTATION_TOLERANCE`] (checked before any IK sees it), then made
/// exact.
fn grasp_of(h: &HandGrasp, pair: usize, role: FailureRole) -> Result<Grasp, PlanFailure> {
    if !h.pose.is_finite() {
        return Err(PlanFailure::GraspNotFinite { pair, role });
    }
    let rotation = rotation_of(&h.pose);
    let (deviation, det) = rotation_deviation(&rotation);
    if !(deviation <= WIRE_ROTATION_TOLERANCE && (det - 1.0).abs() <= WIRE_ROTATION_TOLERANCE) {
        return Err(PlanFailure::GraspNotRotation {
            pair,
            role,
            deviation,
            det,
        });
    }
    Ok(Grasp {
        position: Vector3::from(h.pose.translation),
        rotation: nearest_rotation(&rotation),
    })
}

/// The hypothesis's object box in the torso frame, widened by `margin` (m) along the two of its
/// axes nearest the horizontal (see `PlannerSettings::object_box_margin_m`): `None` when perception sent
/// none (all half extents zero), an error when what it sent is not a box.
fn perceived_box(
    meta: &GraspHypothesisMeta,
    margin: f64,
) -> Result<Option<OrientedBox>, PlanFailure> {
    let he = meta.object_half_extents;
    if he.iter().all(|v| *v == 0.0) {
        return Ok(None);
    }
    if !(he.iter().all(|v| v.is_finite() && *v > 0.0) && meta.object_pose.is_finite()) {
        return Err(PlanFailure::ObjectBox(he));
    }
    let r = rotation_of(&meta.object_pose);
    let (deviation, det) = rotation_deviation(&r);
    if !(deviation <= WIRE_ROTATION_TOLERANCE && (det - 1.0).abs() <= WIRE_ROTATION_TOLERANCE) {
        return Err(PlanFailure::ObjectNotRotation { deviation, det });
    }
    // widened along the two axes nearest the horizontal, whichever way the box is turned
    // (perception's stands on the table, z up)
    let rotation = nearest_rotation(&r);
    let up = (0..3)
        .max_by(|&i, &j| rotation[(2, i)].abs().total_cmp(&rotation[(2, j)].abs()))
        .unwrap_or(2);
    let half_extents = Vector3::from_fn(|i, _| he[i] + if i == up { 0.0 } else { margin });
    Ok(Some(OrientedBox {
        center: Vector3::from(meta.object_pose.translation),
        rotation,
        half_extents,
    }))
}

/// The held object's box in the giver's hand frame: the perceived one when perception sent
/// one, else a 6 cm thick bar between the two grasp points (stopping 2 cm short of each hand).
fn object_box(perceived: Option<&OrientedBox>, giver: &Grasp, taker: &Grasp) -> ObjectBox {
    let giver_inv = giver.frame().inverse();
    if let Some(b) = perceived {
        let in_hand = giver_inv.mul(&Frame {
            r: b.rotation,
            p: b.center,
        });
        return ObjectBox {
            half_extents: b.half_extents,
            pose_in_giver_hand: in_hand.to_isometry(),
        };
    }
    let along = taker.position - giver.position;
    let length = along.norm();
    let x = if length > 1e-6 {
        along / length
    } else {
        giver.rotation.column(2).into_owned()
    };
    let rotation = UnitQuaternion::rotation_between(&Vector3::x(), &x).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    });
    let centre = giver.position + 0.5 * along;
    let in_torso = Isometry3::from_parts(Translation3::from(centre), rotation);
    ObjectBox {
        half_extents: Vector3::new((0.5 * length - 0.02).max(0.01), 0.03, 0.03),
        pose_in_giver_hand: giver_inv.to_isometry() * in_torso,
    }
}

/// The meta block of the plan message of `planned`.
pub fn plan_meta(header: Header, planned: &Planned) -> HandoverPlanMeta {
    HandoverPlanMeta {
        header,
        status: planned.status.into(),
        direction: planned.direction.into(),
        evaluations: planned.evaluations,
        pair: planned
            .pair
            .filter(|_| planned.status == PlanStatus::Feasible)
            .map_or(HandoverPlanMeta::NO_PAIR, |k| {
                k.min(u32::MAX as usize - 1) as u32
            }),
        failure: planned.failure,
    }
}

/// The plan message's failure reason of `why` (the plan going in `direction`; `col` names the
/// capsules of a collision by their index in the robot description).
pub fn failure_reason(
    col: &CollisionModel,
    direction: Direction,
    why: &PlanFailure,
) -> PlanFailureReason {
    use FailureKind as K;
    use FailureRole as R;
    let giver = Side::from(direction.giver());
    let role_of = |side: Side| if side == giver { R::Giver } else { R::Taker };
    let new = |kind, role, pair: Option<usize>| {
        PlanFailureReason::new(
            kind,
            role,
            pair.map(|p| p.min(u32::MAX as usize - 1) as u32),
        )
    };
    let rotation = |role, pair, deviation: f64, det: f64| PlanFailureReason {
        values: [deviation, det],
        ..new(K::NotRotation, role, pair)
    };
    match why {
        PlanFailure::Direction(_) | PlanFailure::UnknownArm(_) | PlanFailure::ObjectBox(_) => {
            new(K::InvalidInput, R::None, None)
        }
        PlanFailure::NoPairs => new(K::NoPairs, R::None, None),
        PlanFailure::NoJointState { age_ms, max_age_ms } => PlanFailureReason {
            values: [age_ms.unwrap_or(f64::NAN), *max_age_ms],
            ..new(K::NoJointState, R::None, None)
        },
        PlanFailure::ArmsBusy { mode } => PlanFailureReason {
            values: [*mode as u32 as f64, 0.0],
            ..new(K::ArmsBusy, R::None, None)
        },
        PlanFailure::JointState { side, .. } => new(K::InvalidInput, role_of(*side), None),
        PlanFailure::GraspNotFinite { pair, role } => new(K::InvalidInput, *role, Some(*pair)),
        PlanFailure::GraspNotRotation {
            pair,
            role,
            deviation,
            det,
        } => rotation(*role, Some(*pair), *deviation, *det),
        PlanFailure::ObjectNotRotation { deviation, det } => {
            rotation(R::None, None, *deviation, *det)
        }
        PlanFailure::GiverUnreachable { pair, source } => {
            let mut f = new(K::GraspUnreachable, R::Giver, Some(*pair));
            f.reach[0] = reach_failure(source);
            f
        }
        PlanFailure::GraspsCollide { pair, contact } => collision(
            col,
            role_of,
            new(K::Collision, R::None, Some(*pair)),
            (&contact.a, &contact.b),
            [contact.distance, contact.required],
        ),
        PlanFailure::GraspBlocked { pair, contact } => collision(
            col,
            role_of,
            new(K::Collision, R::Giver, Some(*pair)),
            (&contact.a, &contact.b),
            [contact.distance, 0.0],
        ),
        PlanFailure::Problem { pair, source } => match source {
            ProblemError::NotRotation {
                field,
                deviation,
                det,
            } => {
                let role = if field.starts_with("taker") {
                    R::Taker
                } else {
                    R::Giver
                };
                rotation(role, Some(*pair), *deviation, *det)
            }
            _ => new(K::InvalidInput, R::None, Some(*pair)),
        },
        PlanFailure::Infeasible { pair, reason } => {
            let pair = Some(*pair);
            let unreachable = |role| new(K::HandoverUnreachable, role, pair);
            match reason {
                Some(Infeasibility::Collision {
                    a,
                    b,
                    distance,
                    required,
                }) => collision(
                    col,
                    role_of,
                    new(K::Collision, R::None, pair),
                    (a, b),
                    [*distance, *required],
                ),
                Some(Infeasibility::Unreachable { giver, taker }) => {
                    let role = match (giver, taker) {
                        (Some(_), Some(_)) => R::Both,
                        (None, Some(_)) => R::Taker,
                        _ => R::Giver,
                    };
                    let mut f = unreachable(role);
                    for (slot, e) in f.reach.iter_mut().zip([giver, taker]) {
                        if let Some(e) = e {
                            *slot = reach_failure(e);
                        }
                    }
                    f
                }
                Some(Infeasibility::Configuration(robot::collision::CollisionError::Joint(e))) => {
                    let (side, joint) = match e {
                        JointError::NotFinite { side, joint, .. }
                        | JointError::OutOfLimits { side, joint, .. } => (*side, *joint),
                    };
                    let role = role_of(side);
                    let mut f = unreachable(role);
                    f.reach[usize::from(role == R::Taker)] = ReachFailure {
                        code: ReachCode::Other.into(),
                        joint: joint as u32,
                        values: [0.0; 2],
                    };
                    f
                }
                Some(Infeasibility::InvalidVertex) | None => {
                    let mut f = unreachable(R::Both);
                    f.reach = [ReachFailure {
                        code: ReachCode::InvalidPose.into(),
                        ..Default::default()
                    }; 2];
                    f
                }
                Some(Infeasibility::Configuration(_)) => unreachable(R::Giver),
            }
        }
        PlanFailure::Sequence(_) => new(K::Sequence, R::None, None),
    }
}

/// A collision of bodies `a` and `b`: the bodies, `values` = [distance, required], and the
/// role of the arm(s) they belong to.
fn collision(
    col: &CollisionModel,
    role_of: impl Fn(Side) -> FailureRole,
    mut f: PlanFailureReason,
    (a, b): (&Body, &Body),
    values: [f64; 2],
) -> PlanFailureReason {
    let roles: Vec<FailureRole> = [a, b]
        .into_iter()
        .filter_map(|b| match b {
            Body::Arm { side, .. } => Some(role_of(*side)),
            _ => None,
        })
        .collect();
    let role = match roles.as_slice() {
        [] => FailureRole::None,
        [r] => *r,
        [r, s] if r == s => *r,
        _ => FailureRole::Both,
    };
    f.role = role.into();
    f.values = values;
    f.bodies = [wire_body(col, a), wire_body(col, b)];
    f
}

/// A body of the collision model as the wire names it.
fn wire_body(col: &CollisionModel, b: &Body) -> CollisionBody {
    let index = |i: Option<usize>| i.unwrap_or(0) as u32;
    match b {
        Body::Arm { side, name } => CollisionBody::new(
            BodyKind::Arm,
            ArmId::from(*side),
            index(col.arm_shapes().iter().position(|s| &s.name == name)),
            name,
        ),
        Body::Torso { name } => CollisionBody::new(
            BodyKind::Torso,
            ArmId::Right,
            index(col.torso().iter().position(|(n, _)| n == name)),
            name,
        ),
        Body::Table => CollisionBody::new(BodyKind::Table, ArmId::Right, 0, "table"),
        Body::Object => CollisionBody::new(BodyKind::Object, ArmId::Right, 0, "object"),
    }
}

/// Why an arm's IK failed, as the wire says it.
fn reach_failure(e: &IkError) -> ReachFailure {
    let (code, joint, values) = match e {
        IkError::InvalidPose(_) => (ReachCode::InvalidPose, 0, [0.0; 2]),
        IkError::InvalidReference(_)
        | IkError::InvalidOptions(_)
        | IkError::UnsupportedKinematics(_) => (ReachCode::Other, 0, [0.0; 2]),
        IkError::Unreachable { reason, .. } => match reason {
            Unreachable::TooFar { distance, max } => (ReachCode::TooFar, 0, [*distance, *max]),
            Unreachable::TooClose { distance, min } => (ReachCode::TooClose, 0, [*distance, *min]),
            Unreachable::ElbowLimit { lower, upper, .. } => {
                (ReachCode::ElbowLimit, 4, [*lower, *upper])
            }
            Unreachable::Inaccurate {
                position_error,
                rotation_error,
            } => (ReachCode::Inaccurate, 0, [*position_error, *rotation_error]),
            Unreachable::JointLimits {
                rejected_by_joint,
                sampled,
            } => {
                // the joint that rejected the most samples (the first of equals)
                let (k, n) = rejected_by_joint
                    .iter()
                    .enumerate()
                    .fold((0, 0), |b, (k, &n)| if n > b.1 { (k, n) } else { b });
                (
                    ReachCode::JointLimits,
                    if n > 0 { k as u32 + 1 } else { 0 },
                    [n as f64, *sampled as f64],
                )
            }
        },
    };
    ReachFailure {
        code: code.into(),
        joint,
        values,
    }
}

/// The whole regrasp sequence of `planned` as ArmCommands (meta block and waypoints each), as
/// the stage publishes them: sequence number `sequence`, `header` on each.
pub fn encode_commands(
    planned: &Planned,
    header: Header,
    sequence: u64,
) -> Vec<(ArmCommandMeta, Vec<JointWaypoint>)> {
    let count = planned.commands.len();
    planned
        .commands
        .iter()
        .enumerate()
        .map(|(i, step)| {
            let mut meta = ArmCommandMeta::default();
            let mut waypoints = vec![JointWaypoint::default(); step.waypoints.len()];
            encode_command(
                header,
                step,
                (sequence, i, count),
                &mut meta,
                &mut waypoints,
            );
            (meta, waypoints)
        })
        .collect()
}

/// Writes one step of the regrasp sequence as an ArmCommand: its meta block and waypoints
/// (`waypoints` has `step.waypoints.len()` elements). The step is command `index` of the
/// `count` commands of sequence `sequence` (non-zero, the same for all of them).
pub fn encode_command(
    header: Header,
    step: &ArmStep,
    (sequence, index, count): (u64, usize, usize),
    meta: &mut ArmCommandMeta,
    waypoints: &mut [JointWaypoint],
) {
    *meta = ArmCommandMeta {
        header,
        arm: shared_types::ArmId::from(step.side).into(),
        step: step.step as u32,
        kind: shared_types::CommandKind::Trajectory.into(),
        index: index as u32,
        count: count as u32,
        _reserved: 0,
        sequence,
    };
    for (o, w) in waypoints.iter_mut().zip(&step.waypoints) {
        *o = JointWaypoint {
            time_s: w.time_s,
            q: w.q,
            qd: w.qd,
            hand_close: w.hand_close,
        };
    }
}

impl Stage for PlannerStage {
    type Input = WithState<GraspHypothesis, JointState>;
    type Output = (Out<HandoverPlan>, Out<ArmCommand>);
    /// Planning never fails the stage: every hypothesis gets a plan with a status.
    type Error = std::convert::Infallible;
    const INPUTS: &'static [Port] = &[Port::new("hypothesis"), Port::new("joint_state")];
    const OUTPUTS: &'static [Port] = &[Port::new("plan"), Port::optional("commands")];

    fn process(
        &mut self,
        ctx: &StepContext,
        (hypothesis, state): (Msg<'_, GraspHypothesis>, Option<Msg<'_, JointState>>),
        (plan, commands): &mut (Writer<'_, HandoverPlan>, Writer<'_, ArmCommand>),
    ) -> Result<(), Self::Error> {
        // the state's age: from its capture stamp to this step's start; an unknown mode is
        // taken as a fault
        let state = state.map(|s| Measured {
            joints: s.data,
            age_ns: ctx.start_ns.saturating_sub(s.meta.header.capture_ns),
            mode: s.meta.mode().unwrap_or(ArmMode::Fault),
        });
        let planned = self.plan_from_state(hypothesis.meta, hypothesis.data, state);
        match &planned.reason {
            None => tracing::debug!(seq = ctx.seq, evaluations = planned.evaluations, "plan"),
            Some(why) => {
                if let Some(skipped) = self.warnings.admit(planned.status, ctx.start_ns) {
                    let before = if skipped > 0 {
                        format!(" ({skipped} more infeasible plan(s) not logged before this one)")
                    } else {
                        String::new()
                    };
                    tracing::warn!(seq = ctx.seq, status = ?planned.status, "no feasible plan: {why}{before}")
                } else {
                    tracing::debug!(seq = ctx.seq, status = ?planned.status, "no feasible plan: {why}")
                }
            }
        }
        plan.publish(1, |m| {
            *m.meta = plan_meta(*m.meta.header(), &planned);
            // the optimisation ends where the sequence began (the runtime keeps a stamp the
            // stage set); without a sequence it is the step's span
            if let Some(end) = planned.sequence_start_ns {
                m.meta
                    .header
                    .set_stamp(shared_types::Component::Optimization, ctx.start_ns, end);
            }
            // all zero unless feasible; the meta's `failure` says why not
            m.data[0] = planned.wire_body();
        });
        // the sequence's id: when this step began (CLOCK_MONOTONIC ns), unique and non-zero
        let sequence = ctx.start_ns.max(1);
        let count = planned.commands.len();
        for (index, step) in planned.commands.iter().enumerate() {
            commands.publish(step.waypoints.len(), |m| {
                encode_command(
                    *m.meta.header(),
                    step,
                    (sequence, index, count),
                    m.meta,
                    m.data,
                );
            });
        }
        Ok(())
    }
}

/// A hypothesis with one pair, for tests and benches: the example problem's can grasps.
pub fn example_hypothesis(
    model: &RobotModel,
) -> Result<(GraspHypothesisMeta, GraspPair), crate::ProblemError> {
    let p = Problem::example(model)?;
    let s = p.spec();
    let hand = |g: &Grasp| HandGrasp {
        pose: pose_of(&g.frame().to_isometry()),
        probability: 1.0,
        pixel: [0, 0],
        ..Default::default()
    };
    let object = s.object.pose_in_giver_hand;
    let in_torso = s.giver_grasp.frame().to_isometry() * object;
    let meta = GraspHypothesisMeta {
        object_half_extents: s.object.half_extents.into(),
        object_pose: pose_of(&in_torso),
        ..Default::default()
    };
    let pair = GraspPair {
        right: hand(&s.giver_grasp),
        left: hand(&s.taker_grasp),
        score: 1.0,
    };
    Ok((meta, pair))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::ROTATION_TOLERANCE;
    use serde::Deserialize as _;
    use std::f64::consts::FRAC_PI_2;

    fn stage(execute: bool) -> PlannerStage {
        PlannerStage::new(PlannerSettings {
            execute,
            ..Default::default()
        })
        .unwrap()
    }

    /// An executing stage that takes a joint state of any age (the harness's clock is the
    /// host's, which may stall), and both arms at home as that state.
    fn executing_with_state() -> (PlannerStage, runtime::OwnedMsg<JointState>) {
        let s = PlannerStage::new(PlannerSettings {
            execute: true,
            joint_state_max_age_ms: f64::MAX,
            ..Default::default()
        })
        .unwrap();
        let arms = [Side::Right, Side::Left].map(|side| ArmJointState {
            arm: ArmId::from(side).into(),
            q: s.model().arm(side).home,
            ..Default::default()
        });
        let meta = shared_types::JointStateMeta {
            header: Header::new(1, 1),
            mode: ArmMode::Ready.into(),
            ..Default::default()
        };
        (s, runtime::OwnedMsg::new(meta, arms.to_vec()))
    }

    #[test]
    fn the_example_hypothesis_gets_a_feasible_plan_and_its_commands() {
        let s = stage(true);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let out = s.plan(&meta, &[pair], None);
        assert_eq!(out.status, PlanStatus::Feasible, "{:?}", out.reason);
        let body = out.body.unwrap();
        let m = s.model();
        // q_Ropt reaches the planned giver pose; q_Rini reaches the giving grasp
        let reached = m.arm(Side::Right).fk(&body.q_giver_optimal).unwrap();
        let planned = Isometry3::from_parts(
            Translation3::from(Vector3::from(body.giver_hand_pose.translation)),
            UnitQuaternion::from_matrix(&rotation_of(&body.giver_hand_pose)),
        );
        let (dp, dr) = robot::math::pose_error(&reached, &planned);
        assert!(dp < 1e-5 && dr < 1e-5, "{dp} {dr}");
        assert_eq!(body.q_taker_start, m.arm(Side::Left).home);
        assert!(body.move_time_s > 0.0 && body.cost > 0.0);
        assert!(out.evaluations > 7);
        assert_eq!(out.commands.len(), 12);
    }

    #[test]
    fn the_shipped_pipeline_settings_load_with_their_trained_seeds() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let file = root.join("config/pipeline.toml");
        let cfg = runtime::PipelineConfig::load(&file).unwrap();
        let p = cfg.processes.iter().find(|p| p.name == "planner").unwrap();
        let settings = PlannerSettings::deserialize(toml::Value::Table(p.settings.clone()))
            .unwrap()
            .resolve_paths(&root.join("config"));
        assert!(settings.seeds.is_some());
        let s = PlannerStage::new(settings).unwrap();
        assert!(
            s.seeds.is_some(),
            "the seed database matches config/robot.toml"
        );
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        assert_eq!(s.plan(&meta, &[pair], None).status, PlanStatus::Feasible);
    }

    #[test]
    fn every_optimizer_choice_plans_the_example() {
        for optimizer in [
            OptimizerChoice::NelderMead,
            OptimizerChoice::Cmaes,
            OptimizerChoice::NelderMeadThenCmaes,
        ] {
            let s = PlannerStage::new(PlannerSettings {
                optimizer,
                ..Default::default()
            })
            .unwrap();
            let (meta, pair) = example_hypothesis(s.model()).unwrap();
            let out = s.plan(&meta, &[pair], None);
            assert_eq!(
                out.status,
                PlanStatus::Feasible,
                "{optimizer:?}: {:?}",
                out.reason
            );
        }
    }

    #[test]
    fn without_execute_there_are_no_commands() {
        let s = stage(false);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let out = s.plan(&meta, &[pair], None);
        assert_eq!(out.status, PlanStatus::Feasible);
        assert!(out.commands.is_empty());
    }

    #[test]
    fn a_palm_dipping_into_the_box_is_backed_off_along_the_approach() {
        let m = RobotModel::default_herb();
        let col = m.collision();
        // the hand at the origin approaching along +z; the object fills z >= top
        let boxed = |top: f64| OrientedBox {
            center: Vector3::new(0.0, 0.0, top + 0.5),
            rotation: Matrix3::identity(),
            half_extents: Vector3::new(0.3, 0.3, 0.5),
        };
        let palm = |g: &Grasp, b: &OrientedBox| {
            col.holding_hand_object(&col.pose_hand(Side::Right, &g.frame().to_isometry()), b)
                .unwrap()
                .distance
        };
        let at_origin = Grasp {
            position: Vector3::zeros(),
            rotation: Matrix3::identity(),
        };
        let shallow = boxed(-0.035);
        let mut g = at_origin;
        let before = palm(&g, &shallow);
        assert!(before < -0.005, "{before}");
        seat_palm(col, Side::Right, &mut g, &shallow, 0.03);
        assert!(palm(&g, &shallow) >= 0.0, "{g:?}");
        assert!(g.position.x == 0.0 && g.position.y == 0.0);
        assert!(g.position.z < 0.0 && g.position.z > before - 0.002, "{g:?}");
        // deeper than the standoff allows: left as perceived, for the grasp check to reject
        let deep = boxed(-0.08);
        let mut g = at_origin;
        seat_palm(col, Side::Right, &mut g, &deep, 0.03);
        assert_eq!(g.position, Vector3::zeros());
    }

    #[test]
    fn the_perceived_box_is_widened_across_not_up_and_a_bad_margin_is_named() {
        let (meta, _) = example_hypothesis(stage(false).model()).unwrap();
        let he = meta.object_half_extents;
        let b = perceived_box(&meta, 0.01).unwrap().unwrap();
        assert!((b.half_extents.x - (he[0] + 0.01)).abs() < 1e-12);
        assert!((b.half_extents.y - (he[1] + 0.01)).abs() < 1e-12);
        assert_eq!(b.half_extents.z, he[2]);
        assert_eq!(b.center, Vector3::from(meta.object_pose.translation));
        // a box turned so that its x axis points up: x keeps its extent, y and z widen
        let mut turned = meta;
        let r = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0); // Ry(90°)
        turned.object_pose.rotation = std::array::from_fn(|i| r[(i / 3, i % 3)]);
        let b = perceived_box(&turned, 0.01).unwrap().unwrap();
        assert_eq!(b.half_extents.x, he[0]);
        assert!((b.half_extents.y - (he[1] + 0.01)).abs() < 1e-12);
        assert!((b.half_extents.z - (he[2] + 0.01)).abs() < 1e-12);
        let bad = PlannerStage::new(PlannerSettings {
            object_box_margin_m: -0.01,
            ..Default::default()
        });
        assert!(
            matches!(
                bad,
                Err(PlannerSetupError::Setting {
                    key: "object_box_margin_m",
                    ..
                })
            ),
            "{:?}",
            bad.err()
        );
    }

    #[test]
    fn a_pair_without_a_feasible_handover_hands_over_to_the_next() {
        let (meta, pair) = example_hypothesis(stage(false).model()).unwrap();
        // The taker's grasp 1.5 m from the giver's: both hands clear of each other and of the
        // object, the giver reaches its grasp, and no handover pose brings the taker there.
        let mut stretched = pair;
        stretched.left.pose.translation[1] += 1.5;
        let tries = |max_optimized_pairs| {
            PlannerStage::new(PlannerSettings {
                max_optimized_pairs,
                ..Default::default()
            })
            .unwrap()
            .plan(&meta, &[stretched, pair], None)
        };
        let alone = tries(1);
        assert_eq!(alone.status, PlanStatus::Unreachable, "{:?}", alone.reason);
        assert_eq!(alone.pair, None);
        assert!(
            matches!(alone.reason, Some(PlanFailure::Infeasible { pair: 0, .. })),
            "{:?}",
            alone.reason
        );
        let out = tries(2);
        assert_eq!(out.status, PlanStatus::Feasible, "{:?}", out.reason);
        assert_eq!(out.pair, Some(1));
        // the plan message says which pair it is for; the infeasible one names none
        assert_eq!(plan_meta(Header::default(), &out).pair(), Some(1));
        assert_eq!(plan_meta(Header::default(), &alone).pair(), None);
        // the evaluations of both optimisations are counted
        assert!(
            out.evaluations > alone.evaluations,
            "{} {}",
            out.evaluations,
            alone.evaluations
        );
    }

    #[test]
    fn turns_are_tried_from_the_grasps_as_perceived_rolls_before_tilts() {
        let deg = |v: Vec<[HandTurn; 2]>| -> Vec<[(i64, i64); 2]> {
            v.into_iter()
                .map(|t| {
                    t.map(|h| {
                        (
                            h.roll.to_degrees().round() as i64,
                            h.tilt.to_degrees().round() as i64,
                        )
                    })
                })
                .collect()
        };
        let rolls = |v: Vec<[HandTurn; 2]>| -> Vec<(i64, i64)> {
            deg(v).into_iter().map(|[a, b]| (a.0, b.0)).collect()
        };
        assert_eq!(rolls(grasp_variants([1, 1], 0.0, 64)), [(0, 0)]);
        assert_eq!(rolls(grasp_variants([0, 1], 0.0, 64)), [(0, 0)]);
        assert_eq!(rolls(grasp_variants([1, 2], 0.0, 64)), [(0, 0), (0, 180)]);
        assert_eq!(
            rolls(grasp_variants([4, 1], 0.0, 64)),
            [(0, 0), (90, 0), (-90, 0), (180, 0)]
        );
        let twelve = grasp_variants([12, 12], 0.0, 1000);
        assert_eq!(twelve.len(), 144);
        assert_eq!(rolls(twelve[..3].to_vec()), [(0, 0), (0, 30), (0, -30)]);
        assert_eq!(grasp_variants([12, 12], 0.0, 10).len(), 10);
        assert_eq!(grasp_variants([12, 12], 0.0, 0).len(), 1);
        // a nonsense symmetry from the wire is capped, not enumerated
        assert_eq!(
            grasp_variants([u32::MAX, u32::MAX], 0.0, 100_000).len(),
            36 * 36
        );
        // tilts: every roll untilted first, then one hand tilted, then both
        let t = deg(grasp_variants([2, 1], 10f64.to_radians(), 100));
        assert_eq!(t.len(), 2 * 3 * 3);
        assert_eq!(t[..2], [[(0, 0), (0, 0)], [(180, 0), (0, 0)]]);
        assert_eq!(t[2], [(0, 0), (0, 10)]);
        let tilted = |v: &[(i64, i64); 2]| v.iter().filter(|h| h.1 != 0).count();
        assert!(t.windows(2).all(|w| tilted(&w[0]) <= tilted(&w[1])));
        assert_eq!(tilted(t.last().unwrap()), 2);
        // a turn keeps the grasp centre; the tilt keeps the closing line
        let g = Grasp {
            position: Vector3::new(0.5, -0.2, 0.9),
            rotation: Matrix3::identity(),
        };
        let turned = HandTurn {
            roll: 0.3,
            tilt: 0.2,
        }
        .apply(&g);
        assert_eq!(turned.position, g.position);
        let y = turned.rotation.column(1);
        let rolled_y = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3) * Vector3::y();
        assert!((y - rolled_y).norm() < 1e-12);
        assert!((turned.rotation.column(2).z - 0.2f64.cos()).abs() < 1e-12);
    }

    #[test]
    fn a_turned_giving_hand_holds_the_object_where_perception_saw_it() {
        let s = stage(false);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let perceived = perceived_box(&meta, 0.0).unwrap().unwrap();
        let (giver, taker) = (
            grasp_of(&pair.right, 0, FailureRole::Giver).unwrap(),
            grasp_of(&pair.left, 0, FailureRole::Taker).unwrap(),
        );
        let turns = [
            HandTurn {
                roll: 0.5,
                tilt: 0.2,
            },
            HandTurn {
                roll: -1.0,
                tilt: 0.0,
            },
        ];
        let (g, t, object) = s.turned_pair(
            Direction::RightToLeft,
            (&giver, &taker),
            turns,
            Some(&perceived),
        );
        assert!((g.rotation - giver.rotation).norm() > 0.1);
        assert!((t.rotation - taker.rotation).norm() > 0.1);
        let in_torso = g.frame().to_isometry() * object.pose_in_giver_hand;
        assert!((in_torso.translation.vector - perceived.center).norm() < 1e-9);
        let r = in_torso.rotation.to_rotation_matrix();
        assert!((r.matrix() - perceived.rotation).norm() < 1e-9);
    }

    #[test]
    fn a_pair_whose_hands_collide_as_perceived_is_planned_at_an_allowed_roll() {
        let s = stage(false);
        let (meta, mut pair) = example_hypothesis(s.model()).unwrap();
        // the taker on the can's far side at its middle, 8 cm above the giver, turned a quarter
        // about its approach: the two finger envelopes meet
        pair.left.pose.translation[2] -= crate::problem::EXAMPLE_GRASP_OFFSET;
        let perceived = rotation_of(&pair.left.pose)
            * *nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2).matrix();
        pair.left.pose.rotation = std::array::from_fn(|i| perceived[(i / 3, i % 3)]);
        let fixed = s.plan(&meta, &[pair], None);
        assert!(
            matches!(
                fixed.reason,
                Some(PlanFailure::GraspsCollide { pair: 0, .. })
            ),
            "{:?}",
            fixed.reason
        );
        // an annotation allowing quarter turns (a can's lid, say) lets the planner turn it back
        pair.left.roll_symmetry = 4;
        let out = s.plan(&meta, &[pair], None);
        assert_eq!(out.status, PlanStatus::Feasible, "{:?}", out.reason);
        let body = out.body.unwrap();
        let m = s.model();
        let giver = m
            .arm(Side::Right)
            .hand_frame_unchecked(&body.q_giver_optimal);
        let taker = m
            .arm(Side::Left)
            .hand_frame_unchecked(&body.q_taker_optimal);
        let giver_grasp = rotation_of(&pair.right.pose);
        // the taker's hand relative to the giver's: the perceived one turned about its approach
        let planned = giver.r.transpose() * taker.r;
        let asked = giver_grasp.transpose() * perceived;
        let turn = asked.transpose() * planned;
        assert!(turn[(2, 2)] > 1.0 - 1e-4, "turned off its approach: {turn}");
        let angle = turn[(1, 0)].atan2(turn[(0, 0)]).to_degrees();
        assert!((angle.abs() - 90.0).abs() < 0.1, "{angle}");
    }

    #[test]
    fn bad_hypotheses_and_joint_states_get_a_status_not_a_panic() {
        let s = stage(true);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        assert_eq!(s.plan(&meta, &[], None).status, PlanStatus::NoHypothesis);
        let mut nan = pair;
        nan.right.pose.translation[0] = f64::NAN;
        let out = s.plan(&meta, &[nan], None);
        assert_eq!(out.status, PlanStatus::InvalidInput);
        assert!(out.reason.unwrap().to_string().contains("not finite"));
        let mut far = pair;
        far.right.pose.translation[0] += 3.0;
        let out = s.plan(&meta, &[far], None);
        assert_eq!(out.status, PlanStatus::Unreachable);
        // the consumer learns which arm, which grasp, and why
        let f = out.failure;
        assert_eq!(f.kind(), Ok(FailureKind::GraspUnreachable));
        assert_eq!((f.role(), f.pair()), (Ok(FailureRole::Giver), Some(0)));
        let r = f.reach[0];
        assert_eq!(r.code(), Ok(ReachCode::TooFar));
        assert!(
            r.values[0] > r.values[1],
            "wrist distance beyond the reach: {r:?}"
        );
        assert_eq!(f.reach[1], ReachFailure::default());
        // the reachable second pair is used when the first is not
        assert_eq!(
            s.plan(&meta, &[far, pair], None).status,
            PlanStatus::Feasible
        );
        let bad_dir = GraspHypothesisMeta {
            direction: 7,
            ..meta
        };
        assert_eq!(
            s.plan(&bad_dir, &[pair], None).status,
            PlanStatus::InvalidInput
        );
        let mut js = ArmJointState {
            arm: shared_types::ArmId::Left.into(),
            q: s.model().arm(Side::Left).home,
            ..Default::default()
        };
        js.q[3] = 9.0;
        let out = s.plan(&meta, &[pair], Some(&[js]));
        assert_eq!(out.status, PlanStatus::InvalidInput);
        assert!(
            out.reason.unwrap().to_string().contains("left arm"),
            "names the arm"
        );
    }

    #[test]
    fn a_rotation_rounded_through_f32_is_accepted() {
        // perception's rotations come from f32 arithmetic: off by ~1e-6, which must not make
        // a pair invalid
        let s = stage(false);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let mut rounded = pair;
        for v in &mut rounded.left.pose.rotation {
            *v = (*v as f32 * (1.0 + 6e-7)) as f64;
        }
        let (deviation, _) =
            rotation_deviation(&Matrix3::from_row_slice(&rounded.left.pose.rotation));
        assert!(deviation > ROTATION_TOLERANCE && deviation < WIRE_ROTATION_TOLERANCE);
        let out = s.plan(&meta, &[rounded], None);
        assert!(
            !matches!(out.reason, Some(PlanFailure::GraspNotRotation { .. })),
            "{:?}",
            out.reason
        );
        // made exact, and still the rotation it was
        let r = Matrix3::from_row_slice(&pair.left.pose.rotation);
        let exact = nearest_rotation(&Matrix3::from_row_slice(&rounded.left.pose.rotation));
        assert!(rotation_deviation(&exact).0 < 1e-12);
        assert!((exact - r).norm() < 1e-5, "{}", (exact - r).norm());
        for (k, angle) in [(0usize, 3.1), (1, 1.7), (2, -2.9)] {
            let axis = [
                nalgebra::Vector3::x_axis(),
                nalgebra::Vector3::y_axis(),
                nalgebra::Vector3::z_axis(),
            ][k];
            let big = nalgebra::Rotation3::from_axis_angle(&axis, angle).into_inner();
            assert!((nearest_rotation(&big) - big).norm() < 1e-12);
        }
    }

    #[test]
    fn a_rotation_that_is_not_orthonormal_is_rejected_before_any_ik() {
        let s = stage(false);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        // the taker's rotation scaled by 1.001: IK on its orthonormalised quaternion would
        // plan for a grasp perception never gave
        let mut bad = pair;
        for v in &mut bad.left.pose.rotation {
            *v *= 1.001;
        }
        let out = s.plan(&meta, &[bad], None);
        assert_eq!(out.status, PlanStatus::InvalidInput, "{:?}", out.reason);
        assert_eq!(out.evaluations, 0);
        assert!(matches!(
            out.reason,
            Some(PlanFailure::GraspNotRotation {
                pair: 0,
                role: FailureRole::Taker,
                ..
            })
        ));
        let f = out.failure;
        assert_eq!(f.kind(), Ok(FailureKind::NotRotation));
        assert_eq!((f.role(), f.pair()), (Ok(FailureRole::Taker), Some(0)));
        let r = Matrix3::from_row_slice(&bad.left.pose.rotation);
        assert_eq!(f.values, <[f64; 2]>::from(rotation_deviation(&r)));
        assert!(f.values[0] > ROTATION_TOLERANCE && (f.values[1] - 1.003).abs() < 1e-5);
        assert!(out.wire_body().is_zero());
        // a sheared giver rotation (det 1) on the first pair: the second pair is planned
        let mut sheared = pair;
        sheared.right.pose.rotation[1] += 1e-4;
        let out = s.plan(&meta, &[sheared], None);
        assert_eq!(out.failure.kind(), Ok(FailureKind::NotRotation));
        assert_eq!(out.failure.role(), Ok(FailureRole::Giver));
        assert_eq!(
            s.plan(&meta, &[sheared, pair], None).status,
            PlanStatus::Feasible
        );
        // the object's pose too
        let mut skew = meta;
        skew.object_pose.rotation[0] = 0.9;
        let out = s.plan(&skew, &[pair], None);
        assert_eq!(out.failure.kind(), Ok(FailureKind::NotRotation));
        assert_eq!(
            (out.failure.role(), out.failure.pair()),
            (Ok(FailureRole::None), None)
        );
    }

    #[test]
    fn an_infeasible_plan_is_published_all_zero_with_its_reason() {
        use runtime::OwnedMsg;
        use runtime::harness::Harness;
        let (s, state) = executing_with_state();
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let fingers = s
            .model()
            .collision()
            .arm_shapes()
            .iter()
            .position(|s| s.name == "fingers")
            .unwrap() as u32;
        let meta = GraspHypothesisMeta {
            header: Header::new(3, 1),
            ..meta
        };
        // the taker's grasp 16 cm lower, level with the giver's: the finger envelopes overlap at
        // every handover pose
        let mut close = pair;
        close.left.pose.translation[2] -= 0.16;
        let mut h = Harness::new(s);
        let (plans, commands) = h
            .step(&(OwnedMsg::new(meta, vec![close]), Some(state)))
            .unwrap();
        assert!(commands.is_empty());
        let plan = &plans[0];
        assert_eq!(plan.meta.status(), Ok(PlanStatus::Collision));
        assert!(plan.data[0].is_zero(), "{:?}", plan.data[0]);
        assert_eq!(plan.data[0], HandoverPlanBody::ZERO);
        let f = plan.meta.failure;
        assert_eq!(f.kind(), Ok(FailureKind::Collision));
        assert_eq!((f.role(), f.pair()), (Ok(FailureRole::Both), Some(0)));
        for (b, arm) in f.bodies.iter().zip([ArmId::Right, ArmId::Left]) {
            assert_eq!(
                (b.kind(), b.arm(), b.name()),
                (Ok(BodyKind::Arm), Ok(arm), "fingers")
            );
            assert_eq!(b.index, fingers);
        }
        let [distance, required] = f.values;
        assert!(
            distance < 0.0 && required == CostOptions::default().clearance,
            "{f:?}"
        );
        assert_eq!(f.reach, [ReachFailure::default(); 2]);

        // a pair the giver reaches whose handover no pose makes reachable: grasps 2.2 m apart
        let s = PlannerStage::new(PlannerSettings {
            max_evaluations: 200,
            ..Default::default()
        })
        .unwrap();
        let mut apart = pair;
        apart.left.pose.translation[1] += 2.2;
        let out = s.plan(&meta, &[apart], None);
        assert_eq!(out.status, PlanStatus::Unreachable, "{:?}", out.reason);
        assert!(out.evaluations > 0);
        let f = out.failure;
        assert_eq!(f.kind(), Ok(FailureKind::HandoverUnreachable));
        assert_eq!(f.pair(), Some(0));
        let role = f.role().unwrap();
        let failed = |k: usize| f.reach[k].code().unwrap() != ReachCode::None;
        match role {
            FailureRole::Giver => assert!(failed(0) && !failed(1)),
            FailureRole::Taker => assert!(!failed(0) && failed(1)),
            FailureRole::Both => assert!(failed(0) && failed(1)),
            FailureRole::None => panic!("{f:?}"),
        }
        assert!(out.wire_body().is_zero());
        assert_eq!(plan_meta(Header::new(1, 0), &out).failure, f);
    }

    #[test]
    fn the_taker_starts_where_the_joint_state_says() {
        let s = stage(false);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let mut q = s.model().arm(Side::Left).home;
        q[0] += 0.2;
        let js = ArmJointState {
            arm: shared_types::ArmId::Left.into(),
            q,
            ..Default::default()
        };
        let out = s.plan(&meta, &[pair], Some(&[js]));
        assert_eq!(out.status, PlanStatus::Feasible);
        assert_eq!(out.body.unwrap().q_taker_start, q);
    }

    /// Executing, a plan starts only from a fresh measured state: none or a stale one gives
    /// `NoJointState` (its age and the bound in the reason), no body and no commands; a fresh
    /// one plans from it. Not executing, the last state or home serves.
    #[test]
    fn executing_needs_a_fresh_joint_state() {
        let s = stage(true);
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let mut q = s.model().arm(Side::Left).home;
        q[0] += 0.2;
        let js = [ArmJointState {
            arm: shared_types::ArmId::Left.into(),
            q,
            ..Default::default()
        }];
        let ms = 1_000_000;
        let at = |age_ns, mode| {
            Some(Measured {
                joints: &js[..],
                age_ns,
                mode,
            })
        };
        for (state, age) in [(None, None), (at(250 * ms, ArmMode::Ready), Some(250.0))] {
            let out = s.plan_from_state(&meta, &[pair], state);
            assert_eq!(out.status, PlanStatus::NoJointState);
            assert!(out.commands.is_empty());
            assert_eq!(out.wire_body(), HandoverPlanBody::ZERO);
            assert_eq!(out.failure.kind(), Ok(FailureKind::NoJointState));
            let [got_age, bound] = out.failure.values;
            assert_eq!(bound, 100.0);
            match age {
                None => assert!(got_age.is_nan()),
                Some(a) => assert_eq!(got_age, a),
            }
        }
        let out = s.plan_from_state(&meta, &[pair], at(20 * ms, ArmMode::Ready));
        assert_eq!(out.status, PlanStatus::Feasible, "{:?}", out.reason);
        assert_eq!(out.body.unwrap().q_taker_start, q);
        assert!(!out.commands.is_empty());
        // from holding arms too; not while a sequence runs, in fault or without feedback
        let out = s.plan_from_state(&meta, &[pair], at(20 * ms, ArmMode::Holding));
        assert_eq!(out.status, PlanStatus::Feasible, "{:?}", out.reason);
        for mode in [ArmMode::Executing, ArmMode::Fault, ArmMode::Idle] {
            let out = s.plan_from_state(&meta, &[pair], at(20 * ms, mode));
            assert_eq!(out.status, PlanStatus::ArmsBusy);
            assert!(out.commands.is_empty());
            assert_eq!(out.failure.kind(), Ok(FailureKind::ArmsBusy));
            assert_eq!(out.failure.values[0], mode as u32 as f64);
            assert!(out.reason.unwrap().to_string().contains(mode.name()));
        }
        // not executing: no state is needed, and an old one still serves
        let s = stage(false);
        assert_eq!(
            s.plan_from_state(&meta, &[pair], None).status,
            PlanStatus::Feasible
        );
        let out = s.plan_from_state(&meta, &[pair], at(10_000 * ms, ArmMode::Executing));
        assert_eq!(out.body.unwrap().q_taker_start, q);
        // the bound must be a positive age
        for bad in [0.0, -1.0, f64::NAN] {
            let e = PlannerStage::new(PlannerSettings {
                joint_state_max_age_ms: bad,
                ..Default::default()
            })
            .err()
            .unwrap();
            assert!(
                e.to_string().contains("settings.joint_state_max_age_ms"),
                "{e}"
            );
        }
    }

    #[test]
    fn a_missing_seed_file_or_robot_file_is_named() {
        let e = PlannerStage::new(PlannerSettings {
            seeds: Some("/nonexistent/seeds.json".into()),
            ..Default::default()
        })
        .err()
        .unwrap();
        assert!(e.to_string().contains("/nonexistent/seeds.json"));
        let e = PlannerStage::new(PlannerSettings {
            robot: Some("/nonexistent/robot.toml".into()),
            ..Default::default()
        })
        .err()
        .unwrap();
        assert!(e.to_string().contains("settings.robot"));
    }

    #[test]
    fn infeasible_plans_are_logged_once_a_second_per_status() {
        let mut w = WarnLimit::default();
        let s = 1_000_000_000;
        assert_eq!(w.admit(PlanStatus::Collision, 0), Some(0));
        assert_eq!(w.admit(PlanStatus::Collision, s / 2), None);
        assert_eq!(w.admit(PlanStatus::Collision, s / 2 + 1), None);
        // another status is news at once
        assert_eq!(w.admit(PlanStatus::NoHypothesis, s / 2 + 2), Some(2));
        assert_eq!(w.admit(PlanStatus::NoHypothesis, 2 * s), Some(0));
    }

    #[test]
    fn the_stage_publishes_the_plan_and_its_commands() {
        use runtime::OwnedMsg;
        use runtime::harness::Harness;
        let (s, state) = executing_with_state();
        let (meta, pair) = example_hypothesis(s.model()).unwrap();
        let meta = GraspHypothesisMeta {
            header: Header::new(9, 1),
            direction: Direction::RightToLeft.into(),
            ..meta
        };
        let mut h = Harness::new(s).stamping(&[shared_types::Component::Optimization]);
        let (plans, commands) = h
            .step(&(OwnedMsg::new(meta, vec![pair]), Some(state.clone())))
            .unwrap();
        assert_eq!(plans.len(), 1);
        let plan = &plans[0];
        assert_eq!(plan.meta.status(), Ok(PlanStatus::Feasible));
        assert_eq!(plan.meta.direction(), Ok(Direction::RightToLeft));
        assert_eq!(plan.meta.header.seq, 9);
        assert!(
            plan.meta
                .header
                .stamp(shared_types::Component::Optimization)
                .is_set()
        );
        assert!(plan.data[0].cost > 0.0);
        // the sequence: one command per arm and step, each to an arm, waypoints in time order
        assert_eq!(commands.len(), 12);
        for (i, c) in commands.iter().enumerate() {
            assert!(c.meta.arm().is_ok());
            assert!(!c.data.is_empty(), "command {i} has waypoints");
            assert!(c.data.windows(2).all(|w| w[0].time_s <= w[1].time_s));
            assert_eq!(c.meta.header.seq, 9);
        }
        // a hypothesis without pairs is published with its status, and no commands
        let (plans, commands) = h.step(&(OwnedMsg::new(meta, vec![]), Some(state))).unwrap();
        assert_eq!(plans[0].meta.status(), Ok(PlanStatus::NoHypothesis));
        assert_eq!(plans[0].data[0], HandoverPlanBody::default());
        assert!(commands.is_empty());
    }

    #[test]
    fn an_arm_command_carries_its_arm_and_waypoints() {
        let step = ArmStep {
            side: Side::Left,
            step: crate::sequence::Step::Handover,
            waypoints: vec![
                crate::sequence::Waypoint {
                    time_s: 0.0,
                    q: [0.1; 7],
                    qd: [0.0; 7],
                    hand_close: 0.0,
                },
                crate::sequence::Waypoint {
                    time_s: 1.5,
                    q: [0.2; 7],
                    qd: [0.0; 7],
                    hand_close: 1.0,
                },
            ],
        };
        let mut meta = ArmCommandMeta::default();
        let mut wp = [JointWaypoint::default(); 2];
        encode_command(Header::new(4, 0), &step, (9, 2, 7), &mut meta, &mut wp);
        assert_eq!(meta.arm(), Ok(shared_types::ArmId::Left));
        assert_eq!((meta.step, meta.header.seq), (3, 4));
        assert_eq!((meta.sequence, meta.index, meta.count), (9, 2, 7));
        assert_eq!(
            (wp[1].time_s, wp[1].q[0], wp[1].hand_close),
            (1.5, 0.2, 1.0)
        );
    }
}
