//! The pipeline messages: StereoFrame, PointCloud, GraspHypothesis, HandoverPlan, ArmCommand,
//! JointState, and the camera's CameraStatus. Each is a [`Topic`]: a meta block (user header) plus a slice of elements.

use crate::geometry::{FrameId, Pose};
use crate::header::Header;
use crate::topic::{Meta, Pod, Topic, TopicKind};
use crate::wire_enum;
use crate::wire_enum::UnknownValue;
use iceoryx2::prelude::ZeroCopySend;

macro_rules! impl_meta {
    ($($t:ty),*) => {$(
        impl Meta for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        }
    )*};
}

// ---------------------------------------------------------------------------------------------
// StereoFrame

wire_enum! {
    /// Pixel layout of each image of a stereo pair.
    #[derive(Default)]
    pub enum ImageEncoding {
        /// Three bytes per pixel, red first.
        #[default]
        Rgb8 = 1,
        /// One byte per pixel.
        Mono8 = 2,
    }
}

impl ImageEncoding {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            ImageEncoding::Rgb8 => 3,
            ImageEncoding::Mono8 => 1,
        }
    }
    /// The ROS / Foxglove encoding string.
    pub fn ros_name(self) -> &'static str {
        match self {
            ImageEncoding::Rgb8 => "rgb8",
            ImageEncoding::Mono8 => "mono8",
        }
    }
}

/// Rectified stereo intrinsics (pixels) and baseline (metres), Middlebury's convention:
/// depth `Z = fx * baseline / (d + doffs)` with `doffs = cx_right - cx_left`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::StereoCalibration")]
pub struct StereoCalibration {
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point x of the left image (px).
    pub cx_left: f64,
    /// Principal point x of the right image (px).
    pub cx_right: f64,
    /// Principal point y of both images (px).
    pub cy: f64,
    /// Distance between the optical centres (m).
    pub baseline_m: f64,
}

impl StereoCalibration {
    /// `cx_right - cx_left`, the disparity offset (px).
    pub fn doffs(&self) -> f64 {
        self.cx_right - self.cx_left
    }

    /// Checks the values a stereo stage divides by or projects with.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        let fields = [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx_left", self.cx_left),
            ("cx_right", self.cx_right),
            ("cy", self.cy),
            ("baseline_m", self.baseline_m),
        ];
        for (field, value) in fields {
            if !value.is_finite() {
                return Err(CalibrationError {
                    field,
                    value,
                    expected: "a finite number",
                });
            }
        }
        for (field, value, expected) in [
            ("fx", self.fx, "a focal length > 0 px"),
            ("fy", self.fy, "a focal length > 0 px"),
            ("baseline_m", self.baseline_m, "a baseline > 0 m"),
        ] {
            if value <= 0.0 {
                return Err(CalibrationError {
                    field,
                    value,
                    expected,
                });
            }
        }
        Ok(())
    }
}

/// A [`StereoCalibration`] value a stereo stage cannot use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationError {
    /// The field, e.g. `baseline_m`.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it should be.
    pub expected: &'static str,
}

impl core::fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "calibration {} is {}; expected {}",
            self.field, self.value, self.expected
        )
    }
}

impl std::error::Error for CalibrationError {}

/// Meta block of a stereo pair. Payload: the left image, then the right image, each
/// `height` rows of `width * channels` bytes, row-major, origin top-left.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::StereoFrameMeta")]
pub struct StereoFrameMeta {
    /// The common header.
    pub header: Header,
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// [`ImageEncoding`] as u32 (read it with [`StereoFrameMeta::encoding`]).
    pub encoding: u32,
    /// Index of the frame in its recording (or 0 for live frames).
    pub source_index: u32,
    /// The rectified calibration of the pair.
    pub calibration: StereoCalibration,
    /// `torso <- camera`.
    pub camera_to_torso: Pose,
}

impl StereoFrameMeta {
    /// The pixel layout.
    pub fn encoding(&self) -> Result<ImageEncoding, UnknownValue> {
        ImageEncoding::try_from(self.encoding)
    }
    /// Bytes of one image (0 for an unknown encoding).
    pub fn image_len(&self) -> usize {
        self.width as usize * self.height as usize * self.encoding().map_or(0, |e| e.channels())
    }
    /// Bytes of the whole payload (both images).
    pub fn payload_len(&self) -> usize {
        2 * self.image_len()
    }
}

/// Topic marker: a rectified stereo pair.
pub struct StereoFrame;
impl Topic for StereoFrame {
    type Meta = StereoFrameMeta;
    type Elem = u8;
    const KIND: TopicKind = TopicKind::StereoFrame;
}

// ---------------------------------------------------------------------------------------------
// PointCloud

/// A 3-D point in metres; all NaN when the pixel has no depth.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::Point3f")]
pub struct Point3f {
    /// x (m).
    pub x: f32,
    /// y (m).
    pub y: f32,
    /// z (m).
    pub z: f32,
}
// SAFETY: `repr(C)` of `f32`/`f64`/`u32` fields (all Pod) without padding, so every bit
// pattern is a valid value.
unsafe impl Pod for Point3f {}

impl Point3f {
    /// A pixel without depth.
    pub const INVALID: Point3f = Point3f {
        x: f32::NAN,
        y: f32::NAN,
        z: f32::NAN,
    };
    /// Whether the point has depth (all three coordinates finite).
    pub fn is_valid(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }

    /// The points as `[x, y, z]` arrays, for code written on plain arrays.
    pub fn as_arrays_mut(points: &mut [Point3f]) -> &mut [[f32; 3]] {
        const _: () = assert!(
            core::mem::size_of::<Point3f>() == core::mem::size_of::<[f32; 3]>()
                && core::mem::align_of::<Point3f>() == core::mem::align_of::<[f32; 3]>()
        );
        // SAFETY: `Point3f` is `repr(C)` of three `f32`, the layout of `[f32; 3]` (size and
        // alignment checked above); the borrow is moved, not duplicated.
        unsafe {
            core::slice::from_raw_parts_mut(points.as_mut_ptr().cast::<[f32; 3]>(), points.len())
        }
    }
}

/// Meta block of an organised cloud: `width * height` points, one per left-image pixel.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::PointCloudMeta")]
pub struct PointCloudMeta {
    /// The common header.
    pub header: Header,
    /// Points per row (the left image's width).
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// [`FrameId`] of the points, as u32 (read it with [`PointCloudMeta::frame`]).
    pub frame: u32,
    /// Number of points with depth.
    pub valid_points: u32,
    /// `torso <- camera`, so a consumer can move points between the two frames.
    pub camera_to_torso: Pose,
}

impl PointCloudMeta {
    /// The frame the points are in.
    pub fn frame(&self) -> Result<FrameId, UnknownValue> {
        FrameId::try_from(self.frame)
    }
}

/// Topic marker: an organised point cloud.
pub struct PointCloud;
impl Topic for PointCloud {
    type Meta = PointCloudMeta;
    type Elem = Point3f;
    const KIND: TopicKind = TopicKind::PointCloud;
}

// ---------------------------------------------------------------------------------------------
// GraspHypothesis

/// One hand's grasp: point and orientation in the torso frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::HandGrasp")]
pub struct HandGrasp {
    /// `torso <- hand` (palm frame, z along the approach).
    pub pose: Pose,
    /// Classifier probability of being a good grasp point.
    pub probability: f64,
    /// The left-image pixel the point came from (column, row).
    pub pixel: [u32; 2],
    /// `n`: the grasp is as good with the hand turned about its approach by any multiple of
    /// 2π/n (a can's lid: 12; the annotation decides). 0 and 1: only as given; the planner
    /// tries at most 36.
    pub roll_symmetry: u32,
    /// Padding, 0.
    pub _reserved: u32,
}
// SAFETY: `repr(C)` of `f32`/`f64`/`u32` fields (all Pod) without padding, so every bit
// pattern is a valid value.
unsafe impl Pod for HandGrasp {}

/// A pair of grasps: the paper's (P_Rini, R_Rini) and (P_Lini, R_Lini).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::GraspPair")]
pub struct GraspPair {
    /// The right hand's grasp.
    pub right: HandGrasp,
    /// The left hand's grasp.
    pub left: HandGrasp,
    /// The pair-selection score (mean probability times pixel distance).
    pub score: f64,
}
// SAFETY: `repr(C)` of `f32`/`f64`/`u32` fields (all Pod) without padding, so every bit
// pattern is a valid value.
unsafe impl Pod for GraspPair {}

wire_enum! {
    /// Which arm hands the object to which. Serialised as `right-to-left` / `left-to-right`
    /// (`RightToLeft` / `LeftToRight` are read too).
    #[derive(Default, serde::Serialize, serde::Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum Direction {
        /// The right arm holds the object and gives it to the left (the paper's case).
        #[default]
        #[serde(alias = "RightToLeft")]
        RightToLeft = 0,
        /// The left arm gives to the right.
        #[serde(alias = "LeftToRight")]
        LeftToRight = 1,
    }
}

impl Direction {
    /// The arm that holds the object before the handover (the paper's R).
    pub fn giver(self) -> ArmId {
        match self {
            Direction::RightToLeft => ArmId::Right,
            Direction::LeftToRight => ArmId::Left,
        }
    }

    /// The arm that takes it (the paper's L).
    pub fn taker(self) -> ArmId {
        self.giver().other()
    }

    /// `right-to-left` or `left-to-right`.
    pub fn name(self) -> &'static str {
        match self {
            Direction::RightToLeft => "right-to-left",
            Direction::LeftToRight => "left-to-right",
        }
    }
}

impl core::fmt::Display for Direction {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for Direction {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Direction::ALL
            .iter()
            .copied()
            .find(|d| d.name() == s)
            .ok_or_else(|| format!("expected right-to-left or left-to-right, got `{s}`"))
    }
}

/// Meta block of the grasp hypotheses of one frame; elements: [`GraspPair`]s, best first.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::GraspHypothesisMeta")]
pub struct GraspHypothesisMeta {
    /// The common header.
    pub header: Header,
    /// Object class index (see config/objects), `u32::MAX` when unknown.
    pub object_class: u32,
    /// [`Direction`] as u32 (read it with [`GraspHypothesisMeta::direction`]).
    pub direction: u32,
    /// The object's bounding box: half extents (m) along its axes, all 0 when unknown.
    pub object_half_extents: [f64; 3],
    /// `torso <- object box` (box centre and axes).
    pub object_pose: Pose,
    /// [`PerceptionStatus`] as u32 (read it with [`GraspHypothesisMeta::status`]): why there
    /// are no grasp pairs, 0 when there are.
    pub status: u32,
    /// Points of the isolated object C^G (0 when isolation failed).
    pub object_points: u32,
    /// The search-space sizes in pixels: the image, the crop around the object, the search
    /// region R (classified), and the good grasp points among them (the paper's 307,200 →
    /// 38,339 → 12,429).
    pub search_space: [u32; 4],
}

impl GraspHypothesisMeta {
    /// Who gives, who takes.
    pub fn direction(&self) -> Result<Direction, UnknownValue> {
        Direction::try_from(self.direction)
    }

    /// Why there is no pair (`Ok` when there is).
    pub fn status(&self) -> Result<PerceptionStatus, UnknownValue> {
        PerceptionStatus::try_from(self.status)
    }
}

wire_enum! {
    /// Why a grasp hypothesis carries no pair (0: it carries one).
    #[derive(Default)]
    pub enum PerceptionStatus {
        /// Two grasp points and hand orientations were found.
        #[default]
        Ok = 0,
        /// The cloud has no (or too few) points with depth.
        NoPoints = 1,
        /// No table plane in view.
        NoTable = 2,
        /// Nothing large enough stands on the table.
        NoObject = 3,
        /// Canny found no edge in the crop.
        NoEdges = 4,
        /// Fewer than two pixels pass P > 0.9 and the 5 cm clearance.
        NoGoodPoints = 5,
        /// The frame and the cloud do not belong together (size, sequence) or are unreadable.
        BadInput = 6,
        /// Grasp synthesis (class, orientation, database) failed.
        NoOrientation = 7,
    }
}

impl PerceptionStatus {
    /// The snake_case name, for logs and reports.
    pub fn name(self) -> &'static str {
        match self {
            PerceptionStatus::Ok => "ok",
            PerceptionStatus::NoPoints => "no_points",
            PerceptionStatus::NoTable => "no_table",
            PerceptionStatus::NoObject => "no_object",
            PerceptionStatus::NoEdges => "no_edges",
            PerceptionStatus::NoGoodPoints => "no_good_points",
            PerceptionStatus::BadInput => "bad_input",
            PerceptionStatus::NoOrientation => "no_orientation",
        }
    }
}

/// Topic marker: grasp hypotheses.
pub struct GraspHypothesis;
impl Topic for GraspHypothesis {
    type Meta = GraspHypothesisMeta;
    type Elem = GraspPair;
    const KIND: TopicKind = TopicKind::GraspHypothesis;
}

// ---------------------------------------------------------------------------------------------
// HandoverPlan

wire_enum! {
    /// Why a plan is infeasible (0 = feasible).
    #[derive(Default)]
    pub enum PlanStatus {
        /// The plan can be executed.
        #[default]
        Feasible = 0,
        /// The hypothesis or the joint state was malformed (NaN, unknown enum value, ...).
        InvalidInput = 1,
        /// A grasp or the handover is out of an arm's reach.
        Unreachable = 2,
        /// The best handover collides.
        Collision = 3,
        /// The hypothesis carried no grasp pair.
        NoHypothesis = 4,
        /// The planner executes (`execute = true`) and no joint state fresher than its
        /// `joint_state_max_age_ms` has arrived: it plans only from the measured arms.
        NoJointState = 5,
        /// The handover is feasible but the regrasp sequence is not: one of its moves has no
        /// collision-free path, or the object can be set down nowhere in the taker's region.
        NoMotion = 6,
        /// The planner executes and the arm adapter is not ready for a new sequence (one is
        /// running, the arms are in fault, or no feedback yet): nothing is planned or
        /// commanded until it is.
        ArmsBusy = 7,
    }
}

/// Number of joints of one arm.
pub const ARM_DOF: usize = 7;

/// A joint configuration of one 7-DOF arm (rad), joint 1 first.
pub type JointVector = [f64; ARM_DOF];

/// The handover, in the paper's notation for the giver R and the taker L (which arm gives is the
/// plan's `direction`): the giver at its grasp on the object (q_Rini) and at the handover
/// (q_Ropt), the taker where it started (q_Lstr) and at the handover (q_Lopt).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("regrasp::HandoverPlanBody")]
pub struct HandoverPlanBody {
    /// q_Rini: the giver at its grasp on the object.
    pub q_giver_initial: JointVector,
    /// q_Ropt: the giver at the handover.
    pub q_giver_optimal: JointVector,
    /// q_Lstr: the taker where it started.
    pub q_taker_start: JointVector,
    /// q_Lopt: the taker at the handover.
    pub q_taker_optimal: JointVector,
    /// `torso <- hand` of the giving hand at the handover.
    pub giver_hand_pose: Pose,
    /// Objective value (max joint displacement sum, or seconds with the timing cost).
    pub cost: f64,
    /// Predicted synchronised move time, seconds.
    pub move_time_s: f64,
}
// SAFETY: `repr(C)` of `f32`/`f64`/`u32` fields (all Pod) without padding, so every bit
// pattern is a valid value.
unsafe impl Pod for HandoverPlanBody {}

impl HandoverPlanBody {
    /// Every field 0 (the pose's rotation too): the body of a plan that is not feasible.
    pub const ZERO: HandoverPlanBody = HandoverPlanBody {
        q_giver_initial: [0.0; ARM_DOF],
        q_giver_optimal: [0.0; ARM_DOF],
        q_taker_start: [0.0; ARM_DOF],
        q_taker_optimal: [0.0; ARM_DOF],
        giver_hand_pose: Pose {
            rotation: [0.0; 9],
            translation: [0.0; 3],
        },
        cost: 0.0,
        move_time_s: 0.0,
    };

    /// Whether every field is 0.
    pub fn is_zero(&self) -> bool {
        *self == Self::ZERO
    }
}

impl Default for HandoverPlanBody {
    /// [`HandoverPlanBody::ZERO`].
    fn default() -> Self {
        Self::ZERO
    }
}

wire_enum! {
    /// What made a plan infeasible, for a consumer to act on (0: nothing, the plan is
    /// feasible). [`PlanStatus`] is the coarse class; [`PlanFailureReason`] carries this with
    /// the arm, the grasp and the bodies it is about.
    #[derive(Default)]
    pub enum FailureKind {
        /// No failure: the plan is feasible.
        #[default]
        None = 0,
        /// The hypothesis, the joint state, the object box or a grasp pose is malformed (NaN,
        /// unknown enum value, out of the joint limits): `role` names the arm of a bad joint
        /// state or the grasp of a non-finite pose (`pair` its pair), else `None`.
        InvalidInput = 1,
        /// A rotation is not orthonormal (checked before any IK): `role` and `pair` name the
        /// grasp (`role` `None` and no pair: the object's pose), `values` = [|RᵀR − I|
        /// (Frobenius), det R].
        NotRotation = 2,
        /// The hypothesis carried no grasp pair.
        NoPairs = 3,
        /// The giver cannot reach its grasp on the object of pair `pair`; `reach[0]` says why.
        GraspUnreachable = 4,
        /// At the best handover found an arm cannot reach its hand pose: `role` says which
        /// (or both), `reach` (giver, taker) why.
        HandoverUnreachable = 5,
        /// At the best handover found two bodies are closer than allowed: `bodies`,
        /// `values` = [signed distance (m), the distance required (m)], `role` the arm(s)
        /// of the bodies.
        Collision = 6,
        /// The handover is feasible but the regrasp sequence could not be built.
        Sequence = 7,
        /// No fresh joint state to execute from: `values` = [its age (ms; NaN when none has
        /// arrived), the age allowed (ms)].
        NoJointState = 8,
        /// The arm adapter is not ready for a new sequence: `values` = [its `ArmMode` as a
        /// number, 0].
        ArmsBusy = 9,
    }
}

impl FailureKind {
    /// The snake_case name, for logs and records.
    pub fn name(self) -> &'static str {
        match self {
            FailureKind::None => "none",
            FailureKind::InvalidInput => "invalid_input",
            FailureKind::NotRotation => "not_rotation",
            FailureKind::NoPairs => "no_pairs",
            FailureKind::GraspUnreachable => "grasp_unreachable",
            FailureKind::HandoverUnreachable => "handover_unreachable",
            FailureKind::Collision => "collision",
            FailureKind::Sequence => "sequence",
            FailureKind::NoJointState => "no_joint_state",
            FailureKind::ArmsBusy => "arms_busy",
        }
    }
}

wire_enum! {
    /// Which arm of the handover (and so which grasp of the pair) a failure is about.
    #[derive(Default)]
    pub enum FailureRole {
        /// Neither in particular (e.g. a malformed hypothesis).
        #[default]
        None = 0,
        /// The giver (the paper's R), or its grasp.
        Giver = 1,
        /// The taker (the paper's L), or its grasp.
        Taker = 2,
        /// Both arms.
        Both = 3,
    }
}

impl FailureRole {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            FailureRole::None => "none",
            FailureRole::Giver => "giver",
            FailureRole::Taker => "taker",
            FailureRole::Both => "both",
        }
    }

    /// The arm of this role when the plan goes in `direction` (`None` for `None` and `Both`).
    pub fn arm(self, direction: Direction) -> Option<ArmId> {
        match self {
            FailureRole::Giver => Some(direction.giver()),
            FailureRole::Taker => Some(direction.taker()),
            FailureRole::None | FailureRole::Both => None,
        }
    }
}

wire_enum! {
    /// Why an arm cannot reach a hand pose (0: it reaches, or was not asked).
    #[derive(Default)]
    pub enum ReachCode {
        /// Reached, or not part of the failure.
        #[default]
        None = 0,
        /// The wrist centre is beyond the arm's reach: `values` = [shoulder–wrist distance,
        /// largest reachable] (m).
        TooFar = 1,
        /// The wrist centre is closer to the shoulder than the folded arm allows: `values` =
        /// [distance, smallest reachable] (m).
        TooClose = 2,
        /// The elbow angle needed is outside joint 4's limits: `joint` = 4, `values` =
        /// [lower, upper] (rad).
        ElbowLimit = 3,
        /// Every sampled arm angle violates a joint limit: `joint` is the joint (1..=7) that
        /// rejected the most samples, `values` = [samples it rejected, samples in total].
        JointLimits = 4,
        /// The best solution misses the pose (near a singularity): `values` = [position
        /// error (m), rotation error (rad)].
        Inaccurate = 5,
        /// The target pose is not finite or not a rotation.
        InvalidPose = 6,
        /// The IK could not run (reference configuration, options or kinematics unusable).
        Other = 7,
    }
}

impl ReachCode {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            ReachCode::None => "none",
            ReachCode::TooFar => "too_far",
            ReachCode::TooClose => "too_close",
            ReachCode::ElbowLimit => "elbow_limit",
            ReachCode::JointLimits => "joint_limits",
            ReachCode::Inaccurate => "inaccurate",
            ReachCode::InvalidPose => "invalid_pose",
            ReachCode::Other => "other",
        }
    }
}

/// Why one arm cannot reach its pose.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::ReachFailure")]
pub struct ReachFailure {
    /// [`ReachCode`] as u32 (read it with [`ReachFailure::code`]).
    pub code: u32,
    /// The joint (1..=7) that blocks, 0 when none in particular.
    pub joint: u32,
    /// Numbers of the code (see [`ReachCode`]), 0 otherwise.
    pub values: [f64; 2],
}

impl ReachFailure {
    /// Why the arm does not reach.
    pub fn code(&self) -> Result<ReachCode, UnknownValue> {
        ReachCode::try_from(self.code)
    }
}

wire_enum! {
    /// What a [`CollisionBody`] is.
    #[derive(Default)]
    pub enum BodyKind {
        /// No body.
        #[default]
        None = 0,
        /// A capsule of an arm or its hand (`index` into the robot description's
        /// `arm_collision.capsules`).
        Arm = 1,
        /// A torso capsule (`index` into `torso.capsules`).
        Torso = 2,
        /// The table.
        Table = 3,
        /// The held object.
        Object = 4,
    }
}

impl BodyKind {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            BodyKind::None => "none",
            BodyKind::Arm => "arm",
            BodyKind::Torso => "torso",
            BodyKind::Table => "table",
            BodyKind::Object => "object",
        }
    }
}

/// Bytes of [`CollisionBody::name`].
pub const BODY_NAME_LEN: usize = 16;

/// One body of a collision: what it is, whose, which capsule.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::CollisionBody")]
pub struct CollisionBody {
    /// [`BodyKind`] as u32 (read it with [`CollisionBody::kind`]).
    pub kind: u32,
    /// [`ArmId`] as u32 of an arm body, 0 otherwise.
    pub arm: u32,
    /// Index of the capsule in the robot description's list of its kind, 0 otherwise.
    pub index: u32,
    /// Padding, 0.
    pub _reserved: u32,
    /// The capsule's name from the robot description (e.g. `fingers`, `column`), UTF-8,
    /// NUL-padded, cut to [`BODY_NAME_LEN`] bytes at a character boundary.
    pub name: [u8; BODY_NAME_LEN],
}

impl CollisionBody {
    /// A body; `name` is cut to [`BODY_NAME_LEN`] bytes at a character boundary.
    pub fn new(kind: BodyKind, arm: ArmId, index: u32, name: &str) -> Self {
        let mut end = name.len().min(BODY_NAME_LEN);
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; BODY_NAME_LEN];
        bytes[..end].copy_from_slice(&name.as_bytes()[..end]);
        CollisionBody {
            kind: kind.into(),
            arm: if kind == BodyKind::Arm { arm.into() } else { 0 },
            index,
            _reserved: 0,
            name: bytes,
        }
    }

    /// What the body is.
    pub fn kind(&self) -> Result<BodyKind, UnknownValue> {
        BodyKind::try_from(self.kind)
    }

    /// The arm of an arm body.
    pub fn arm(&self) -> Result<ArmId, UnknownValue> {
        ArmId::try_from(self.arm)
    }

    /// The capsule's name (up to the first NUL; empty when it is not UTF-8).
    pub fn name(&self) -> &str {
        let end = self
            .name
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(BODY_NAME_LEN);
        core::str::from_utf8(&self.name[..end]).unwrap_or("")
    }
}

/// Why a plan is infeasible, machine-readable: all zero (with `pair` = [`NO_PAIR`]) when the
/// plan is feasible. The fields a [`FailureKind`] does not use are 0.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("regrasp::PlanFailureReason")]
pub struct PlanFailureReason {
    /// [`FailureKind`] as u32 (read it with [`PlanFailureReason::kind`]).
    pub kind: u32,
    /// [`FailureRole`] as u32 (read it with [`PlanFailureReason::role`]): the arm, and so the
    /// grasp of the pair, the failure is about.
    pub role: u32,
    /// Index of the grasp pair in the hypothesis the failure is about, [`NO_PAIR`] when none.
    pub pair: u32,
    /// Padding, 0.
    pub _reserved: u32,
    /// Numbers of the kind (see [`FailureKind`]).
    pub values: [f64; 2],
    /// Why the giver (`[0]`) and the taker (`[1]`) do not reach, for the unreachable kinds.
    pub reach: [ReachFailure; 2],
    /// The two bodies of a collision.
    pub bodies: [CollisionBody; 2],
}

/// [`PlanFailureReason::pair`] of a failure not about one pair.
pub const NO_PAIR: u32 = u32::MAX;

impl PlanFailureReason {
    /// No failure.
    pub const NONE: PlanFailureReason = PlanFailureReason {
        kind: 0,
        role: 0,
        pair: NO_PAIR,
        _reserved: 0,
        values: [0.0; 2],
        reach: [ReachFailure {
            code: 0,
            joint: 0,
            values: [0.0; 2],
        }; 2],
        bodies: [CollisionBody {
            kind: 0,
            arm: 0,
            index: 0,
            _reserved: 0,
            name: [0; BODY_NAME_LEN],
        }; 2],
    };

    /// A failure of `kind` about `role` (the other fields empty).
    pub fn new(kind: FailureKind, role: FailureRole, pair: Option<u32>) -> Self {
        PlanFailureReason {
            kind: kind.into(),
            role: role.into(),
            pair: pair.unwrap_or(NO_PAIR),
            ..Self::NONE
        }
    }

    /// What failed.
    pub fn kind(&self) -> Result<FailureKind, UnknownValue> {
        FailureKind::try_from(self.kind)
    }

    /// Which arm (grasp) it is about.
    pub fn role(&self) -> Result<FailureRole, UnknownValue> {
        FailureRole::try_from(self.role)
    }

    /// The pair index, `None` when the failure is not about one pair.
    pub fn pair(&self) -> Option<u32> {
        (self.pair != NO_PAIR).then_some(self.pair)
    }
}

impl Default for PlanFailureReason {
    fn default() -> Self {
        Self::NONE
    }
}

/// Meta block of a plan; one [`HandoverPlanBody`] element (all zero unless `status` is
/// [`PlanStatus::Feasible`]; `failure` then says why).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::HandoverPlanMeta")]
pub struct HandoverPlanMeta {
    /// The common header.
    pub header: Header,
    /// [`PlanStatus`] as u32 (read it with [`HandoverPlanMeta::status`]).
    pub status: u32,
    /// [`Direction`] as u32 (read it with [`HandoverPlanMeta::direction`]).
    pub direction: u32,
    /// Cost-function evaluations spent.
    pub evaluations: u32,
    /// Which of the hypothesis's pairs the plan is for (0: the paper's pair, k: the k-th
    /// alternative); [`HandoverPlanMeta::NO_PAIR`] when the plan is not feasible. Read it
    /// with [`HandoverPlanMeta::pair`].
    pub pair: u32,
    /// Why the plan is infeasible ([`PlanFailureReason::NONE`] when it is feasible).
    pub failure: PlanFailureReason,
}

impl HandoverPlanMeta {
    /// `pair` of a plan for none of the pairs.
    pub const NO_PAIR: u32 = u32::MAX;

    /// The index of the hypothesis's pair the plan is for, if any.
    pub fn pair(&self) -> Option<usize> {
        (self.pair != Self::NO_PAIR).then_some(self.pair as usize)
    }

    /// Whether the plan is feasible, or why not.
    pub fn status(&self) -> Result<PlanStatus, UnknownValue> {
        PlanStatus::try_from(self.status)
    }
    /// Who gives, who takes.
    pub fn direction(&self) -> Result<Direction, UnknownValue> {
        Direction::try_from(self.direction)
    }
}

/// Topic marker: the handover plan.
pub struct HandoverPlan;
impl Topic for HandoverPlan {
    type Meta = HandoverPlanMeta;
    type Elem = HandoverPlanBody;
    const KIND: TopicKind = TopicKind::HandoverPlan;
}

// ---------------------------------------------------------------------------------------------
// ArmCommand and JointState

wire_enum! {
    /// Which arm (`robot::Side` converts to and from it).
    #[derive(Default)]
    pub enum ArmId {
        /// The right arm (torso −y side).
        #[default]
        Right = 0,
        /// The left arm (torso +y side).
        Left = 1,
    }
}

impl ArmId {
    /// The other arm.
    pub fn other(self) -> ArmId {
        match self {
            ArmId::Right => ArmId::Left,
            ArmId::Left => ArmId::Right,
        }
    }

    /// Index 0 (right) or 1 (left).
    pub fn index(self) -> usize {
        self as usize
    }
}

/// One point of a joint trajectory: time from the start of the command, positions, velocities,
/// and the hand's command (0 = open, 1 = closed).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::JointWaypoint")]
pub struct JointWaypoint {
    /// Seconds from the start of the command.
    pub time_s: f64,
    /// Joint positions (rad).
    pub q: JointVector,
    /// Joint velocities (rad/s).
    pub qd: JointVector,
    /// Hand command: 0 = open, 1 = closed.
    pub hand_close: f64,
}
// SAFETY: `repr(C)` of `f32`/`f64`/`u32` fields (all Pod) without padding, so every bit
// pattern is a valid value.
unsafe impl Pod for JointWaypoint {}

wire_enum! {
    /// What an [`ArmCommand`] asks of the arm adapter.
    #[derive(Default)]
    pub enum CommandKind {
        /// A timed joint trajectory (with the hand's command), command `index` of the `count`
        /// commands of sequence `sequence`; the adapter runs a sequence only once all of its
        /// commands have arrived, in order, and passed its checks.
        #[default]
        Trajectory = 0,
        /// Emergency stop: both arms stop where they are, the adapter goes to `Fault` and
        /// refuses every trajectory until a `Reset`. No waypoints.
        EStop = 1,
        /// Leave `Fault` (or `Holding`) for `Ready`, holding the arms where they are. No
        /// waypoints.
        Reset = 2,
        /// Stop the running sequence under the acceleration limits and hold (`Holding`).
        /// No waypoints.
        Hold = 3,
    }
}

/// Meta block of a command to one arm; elements: its waypoints in time order.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::ArmCommandMeta")]
pub struct ArmCommandMeta {
    /// The common header.
    pub header: Header,
    /// [`ArmId`] as u32 (read it with [`ArmCommandMeta::arm`]).
    pub arm: u32,
    /// Step of the regrasp sequence this command performs.
    pub step: u32,
    /// [`CommandKind`] as u32 (read it with [`ArmCommandMeta::kind`]).
    pub kind: u32,
    /// Position of this command in its sequence, 0 first.
    pub index: u32,
    /// Number of commands in the sequence (every command of a sequence carries the same).
    pub count: u32,
    /// Padding, 0.
    pub _reserved: u32,
    /// Identifier of the regrasp sequence this command belongs to (non-zero; every command of
    /// one sequence carries the same, a new sequence a new one). Waypoint times count from the
    /// start of the sequence.
    pub sequence: u64,
}

impl ArmCommandMeta {
    /// The arm this command moves.
    pub fn arm(&self) -> Result<ArmId, UnknownValue> {
        ArmId::try_from(self.arm)
    }
    /// What the command asks.
    pub fn kind(&self) -> Result<CommandKind, UnknownValue> {
        CommandKind::try_from(self.kind)
    }
}

/// Topic marker: joint commands.
pub struct ArmCommand;
impl Topic for ArmCommand {
    type Meta = ArmCommandMeta;
    type Elem = JointWaypoint;
    const KIND: TopicKind = TopicKind::ArmCommand;
}

/// Measured state of one arm and its hand.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::ArmJointState")]
pub struct ArmJointState {
    /// [`ArmId`] as u32 (read it with [`ArmJointState::arm`]).
    pub arm: u32,
    /// Padding, 0.
    pub _reserved: u32,
    /// Joint positions (rad).
    pub q: JointVector,
    /// Joint velocities (rad/s).
    pub qd: JointVector,
    /// Joint torques (N m).
    pub effort: JointVector,
    /// Hand closure, 0 = open, 1 = closed.
    pub hand: f64,
}
// SAFETY: `repr(C)` of `f32`/`f64`/`u32` fields (all Pod) without padding, so every bit
// pattern is a valid value.
unsafe impl Pod for ArmJointState {}

impl ArmJointState {
    /// The arm this state is of.
    pub fn arm(&self) -> Result<ArmId, UnknownValue> {
        ArmId::try_from(self.arm)
    }
}

wire_enum! {
    /// The arm adapter's mode.
    #[derive(Default)]
    pub enum ArmMode {
        /// Started, no valid feedback from the arms yet: nothing is commanded.
        #[default]
        Idle = 0,
        /// Feedback is fresh, the arms hold still and a sequence may start.
        Ready = 1,
        /// A sequence is running.
        Executing = 2,
        /// A sequence was stopped (watchdog, hold request): the arms decelerate under their
        /// acceleration limits and hold; a new sequence may start from there.
        Holding = 3,
        /// Emergency stop or a backend fault: the arms hold, every trajectory is refused until
        /// a reset.
        Fault = 4,
    }
}

impl ArmMode {
    /// The snake_case name, for logs.
    pub fn name(self) -> &'static str {
        match self {
            ArmMode::Idle => "idle",
            ArmMode::Ready => "ready",
            ArmMode::Executing => "executing",
            ArmMode::Holding => "holding",
            ArmMode::Fault => "fault",
        }
    }
}

wire_enum! {
    /// Why the adapter holds or is in `Fault` (0: it does not).
    #[derive(Default)]
    pub enum ArmFault {
        /// No hold, no fault.
        #[default]
        None = 0,
        /// An emergency stop was requested.
        EStop = 1,
        /// The backend's feedback was not fresh for the watchdog time.
        FeedbackTimeout = 2,
        /// The commanding process stopped (its stream was not valid for the watchdog time).
        StreamLost = 3,
        /// A hold was requested.
        HoldRequested = 4,
        /// The backend reported an error (e.g. a corrupt or invalid feedback value).
        Backend = 5,
    }
}

impl ArmFault {
    /// The snake_case name, for logs.
    pub fn name(self) -> &'static str {
        match self {
            ArmFault::None => "none",
            ArmFault::EStop => "estop",
            ArmFault::FeedbackTimeout => "feedback_timeout",
            ArmFault::StreamLost => "stream_lost",
            ArmFault::HoldRequested => "hold_requested",
            ArmFault::Backend => "backend",
        }
    }
}

wire_enum! {
    /// Why the adapter refused a command or a sequence (0: nothing refused).
    #[derive(Default)]
    pub enum Rejection {
        /// Nothing refused.
        #[default]
        None = 0,
        /// A time, position, velocity or hand value is NaN or infinite: `joint` (1-based, 0
        /// for the time or the hand) and `values[0]` = the waypoint index.
        NotFinite = 1,
        /// Waypoint times do not increase: `values` = [waypoint index, its time (s)].
        TimeNotIncreasing = 2,
        /// The arm id is neither right nor left: `values[0]` = the value.
        UnknownArm = 3,
        /// A trajectory without waypoints.
        Empty = 4,
        /// A trajectory arrived while the adapter is in `Fault`.
        DuringFault = 5,
        /// The trajectory does not start where the arm is: `joint`, `values` = [commanded,
        /// measured] (rad).
        StartMismatch = 6,
        /// A position is outside the joint limits: `joint`, `values` = [value, the limit it
        /// crosses].
        JointLimit = 7,
        /// A velocity (given, or implied by consecutive waypoints) is over the joint's limit:
        /// `joint`, `values` = [|velocity|, limit] (rad/s).
        VelocityLimit = 8,
        /// The arms' path collides (robot model): `values` = [time (s), signed distance (m)].
        Collision = 9,
        /// A sequence did not arrive whole (a command missing or the next one not in time):
        /// `values` = [commands received, commands expected].
        Incomplete = 10,
        /// A command arrived out of order: `values` = [its index, the index expected].
        OutOfOrder = 11,
        /// A sequence arrived while another one runs.
        Busy = 12,
        /// More waypoints than the adapter keeps: `values` = [waypoints, the maximum].
        TooLong = 13,
        /// A hand command is outside 0..1: `values` = [waypoint index, value].
        HandRange = 14,
        /// Two commands of one arm do not join (the next starts elsewhere or earlier than the
        /// last ended): `joint`, `values` = [time (s), jump (rad)].
        Discontinuous = 15,
        /// An unknown command kind, or a malformed sequence header (id 0, count 0, index
        /// beyond count): `values[0]` = the value.
        Malformed = 16,
        /// The adapter is not ready (no fresh feedback yet).
        NotReady = 17,
    }
}

impl Rejection {
    /// The snake_case name, for logs.
    pub fn name(self) -> &'static str {
        match self {
            Rejection::None => "none",
            Rejection::NotFinite => "not_finite",
            Rejection::TimeNotIncreasing => "time_not_increasing",
            Rejection::UnknownArm => "unknown_arm",
            Rejection::Empty => "empty",
            Rejection::DuringFault => "during_fault",
            Rejection::StartMismatch => "start_mismatch",
            Rejection::JointLimit => "joint_limit",
            Rejection::VelocityLimit => "velocity_limit",
            Rejection::Collision => "collision",
            Rejection::Incomplete => "incomplete",
            Rejection::OutOfOrder => "out_of_order",
            Rejection::Busy => "busy",
            Rejection::TooLong => "too_long",
            Rejection::HandRange => "hand_range",
            Rejection::Discontinuous => "discontinuous",
            Rejection::Malformed => "malformed",
            Rejection::NotReady => "not_ready",
        }
    }
}

/// Meta block of the joint state; elements: one [`ArmJointState`] per arm. Published by the
/// arm adapter with its mode, its hold or fault reason, the sequence it executes and the last
/// command it refused.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::JointStateMeta")]
pub struct JointStateMeta {
    /// The common header.
    pub header: Header,
    /// [`ArmMode`] as u32 (read it with [`JointStateMeta::mode`]).
    pub mode: u32,
    /// [`ArmFault`] as u32 (read it with [`JointStateMeta::fault`]): why it holds or faulted.
    pub fault: u32,
    /// Step of the regrasp sequence being executed (the `step` of its commands; 0: none).
    pub step: u32,
    /// [`Rejection`] as u32 of the last refused command (read it with
    /// [`JointStateMeta::rejection`]).
    pub rejection: u32,
    /// [`ArmId`] as u32 of the last refusal's arm, `u32::MAX` when not about one arm.
    pub rejected_arm: u32,
    /// Joint (1-based) of the last refusal, 0 when not about one joint.
    pub rejected_joint: u32,
    /// The sequence being executed (or last executed), 0: none yet.
    pub sequence: u64,
    /// The sequence of the last refusal, 0: none.
    pub rejected_sequence: u64,
    /// Seconds into the executed sequence.
    pub sequence_time_s: f64,
    /// Values of the last refusal (see [`Rejection`]).
    pub rejection_values: [f64; 2],
    /// Sequences run to their end since start.
    pub sequences_done: u32,
    /// Commands and sequences refused since start.
    pub rejections: u32,
}

impl JointStateMeta {
    /// The adapter's mode.
    pub fn mode(&self) -> Result<ArmMode, UnknownValue> {
        ArmMode::try_from(self.mode)
    }
    /// Why it holds or faulted.
    pub fn fault(&self) -> Result<ArmFault, UnknownValue> {
        ArmFault::try_from(self.fault)
    }
    /// Why the last command was refused.
    pub fn rejection(&self) -> Result<Rejection, UnknownValue> {
        Rejection::try_from(self.rejection)
    }
}

/// Topic marker: joint state of both arms.
pub struct JointState;
impl Topic for JointState {
    type Meta = JointStateMeta;
    type Elem = ArmJointState;
    const KIND: TopicKind = TopicKind::JointState;
}

// ---------------------------------------------------------------------------------------------
// CameraStatus

wire_enum! {
    /// What a camera's devices are doing.
    #[derive(Default)]
    pub enum CameraState {
        /// Frames are coming.
        #[default]
        Streaming = 0,
        /// No frame for longer than the stall timeout, or the stream failed.
        Stalled = 1,
        /// Waiting to re-open, or re-opening, the device.
        Reopening = 2,
        /// Stopped on request.
        Stopped = 3,
    }
}

impl CameraState {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            CameraState::Streaming => "streaming",
            CameraState::Stalled => "stalled",
            CameraState::Reopening => "reopening",
            CameraState::Stopped => "stopped",
        }
    }
}

/// Meta block of a camera's status, published about once a second and at every change of
/// state; elements: the last error's text (UTF-8, empty when none).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::CameraStatusMeta")]
pub struct CameraStatusMeta {
    /// The common header (`seq`: status count, `capture_ns`: when it was taken).
    pub header: Header,
    /// [`CameraState`] of the left device as u32 (read it with [`CameraStatusMeta::state`]).
    pub left_state: u32,
    /// The right device's (the left one's again for a side-by-side camera).
    pub right_state: u32,
    /// Frames published since the start.
    pub published: u64,
    /// Good frames the devices delivered.
    pub captured: u64,
    /// Frames replaced by a newer one before they were published (a slow pipeline).
    pub overwritten: u64,
    /// Frames older than the age limit when taken.
    pub stale: u64,
    /// Frames flagged by the driver or that did not decode.
    pub corrupt: u64,
    /// Two devices: frames without a partner.
    pub unpaired: u64,
    /// Frames the driver skipped (sequence gaps).
    pub driver_dropped: u64,
    /// Stalls and stream failures.
    pub failures: u64,
    /// Successful re-opens.
    pub reopens: u64,
    /// Capture (buffer timestamp) to publish over the last frames, p50 and p99 (ns).
    pub latency_p50_ns: u64,
    /// See `latency_p50_ns`.
    pub latency_p99_ns: u64,
    /// Frames published per second since the last status.
    pub fps: f64,
}

impl CameraStatusMeta {
    /// The worse of the two devices' states.
    pub fn state(&self) -> Result<CameraState, UnknownValue> {
        let l = CameraState::try_from(self.left_state)?;
        let r = CameraState::try_from(self.right_state)?;
        Ok(if (l as u32) >= (r as u32) { l } else { r })
    }
}

/// Topic marker: the camera's status.
pub struct CameraStatus;
impl Topic for CameraStatus {
    type Meta = CameraStatusMeta;
    type Elem = u8;
    const KIND: TopicKind = TopicKind::CameraStatus;
}

impl_meta!(
    CameraStatusMeta,
    StereoFrameMeta,
    PointCloudMeta,
    GraspHypothesisMeta,
    HandoverPlanMeta,
    ArmCommandMeta,
    JointStateMeta
);

// The wire layout is part of the protocol: a change of any size here must be deliberate (and
// every process rebuilt), so it fails the build instead of misreading shared memory.
const _: () = {
    use core::mem::size_of;
    assert!(size_of::<Header>() == 176);
    assert!(size_of::<StereoCalibration>() == 48);
    assert!(size_of::<Pose>() == 96);
    assert!(size_of::<StereoFrameMeta>() == 336);
    assert!(size_of::<Point3f>() == 12);
    assert!(size_of::<PointCloudMeta>() == 288);
    assert!(size_of::<HandGrasp>() == 120);
    assert!(size_of::<GraspPair>() == 248);
    assert!(size_of::<GraspHypothesisMeta>() == 328);
    assert!(size_of::<HandoverPlanBody>() == 336);
    assert!(size_of::<ReachFailure>() == 24);
    assert!(size_of::<CollisionBody>() == 32);
    assert!(size_of::<PlanFailureReason>() == 16 + 16 + 2 * 24 + 2 * 32);
    assert!(size_of::<HandoverPlanMeta>() == 160 + 176);
    assert!(size_of::<JointWaypoint>() == 128);
    assert!(size_of::<ArmCommandMeta>() == 176 + 32);
    assert!(size_of::<ArmJointState>() == 184);
    assert!(size_of::<JointStateMeta>() == 176 + 24 + 24 + 16 + 8);
    assert!(size_of::<CameraStatusMeta>() == 176 + 8 + 8 * 11 + 8);
};

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    #[test]
    fn layouts_are_fixed() {
        // The wire layout is part of the protocol: a change here must be deliberate.
        assert_eq!(size_of::<Header>(), 8 * 4 + 16 * (7 + 2));
        assert_eq!(size_of::<Point3f>(), 12);
        assert_eq!(align_of::<StereoFrameMeta>(), 8);
        assert_eq!(size_of::<StereoFrameMeta>() % 8, 0);
    }

    #[test]
    fn a_plan_failure_reason_names_its_arm_grasp_and_bodies() {
        // feasible: no failure, no pair
        let m = HandoverPlanMeta::default();
        assert_eq!(m.failure, PlanFailureReason::NONE);
        assert_eq!(m.failure.kind(), Ok(FailureKind::None));
        assert_eq!(m.failure.pair(), None);
        let mut f = PlanFailureReason::new(FailureKind::Collision, FailureRole::Taker, Some(2));
        f.bodies[0] = CollisionBody::new(BodyKind::Arm, ArmId::Left, 8, "fingers");
        f.bodies[1] = CollisionBody::new(BodyKind::Object, ArmId::Left, 0, "object");
        assert_eq!(f.kind(), Ok(FailureKind::Collision));
        assert_eq!(f.pair(), Some(2));
        assert_eq!(
            f.role().unwrap().arm(Direction::RightToLeft),
            Some(ArmId::Left)
        );
        assert_eq!(
            f.role().unwrap().arm(Direction::LeftToRight),
            Some(ArmId::Right)
        );
        assert_eq!(FailureRole::Both.arm(Direction::RightToLeft), None);
        let b = &f.bodies[0];
        assert_eq!(
            (b.kind(), b.arm(), b.index, b.name()),
            (Ok(BodyKind::Arm), Ok(ArmId::Left), 8, "fingers")
        );
        // only arm bodies carry an arm
        assert_eq!(f.bodies[1].arm, 0);
        // long names are cut at a character boundary
        let long = CollisionBody::new(BodyKind::Torso, ArmId::Right, 1, "a_very_long_namé_indeed");
        assert_eq!(long.name(), "a_very_long_nam");
        let exact = CollisionBody::new(BodyKind::Torso, ArmId::Right, 1, "sixteen_bytes_ab");
        assert_eq!(exact.name(), "sixteen_bytes_ab");
        assert_eq!(FailureKind::try_from(99).unwrap_err().value, 99);
        for k in FailureKind::ALL {
            assert!(!k.name().is_empty());
        }
    }

    #[test]
    fn frame_sizes() {
        let m = StereoFrameMeta {
            width: 640,
            height: 480,
            encoding: ImageEncoding::Rgb8 as u32,
            ..Default::default()
        };
        assert_eq!(m.image_len(), 921_600);
        assert_eq!(m.payload_len(), 1_843_200);
        let bad = StereoFrameMeta { encoding: 9, ..m };
        assert_eq!(bad.payload_len(), 0);
    }

    #[test]
    fn calibration_validation_names_the_field() {
        let mut c = StereoCalibration {
            fx: 500.0,
            fy: 500.0,
            cx_left: 320.0,
            cx_right: 330.0,
            cy: 240.0,
            baseline_m: 0.12,
        };
        assert!(c.validate().is_ok());
        assert_eq!(c.doffs(), 10.0);
        c.cy = f64::NAN;
        assert_eq!(c.validate().unwrap_err().field, "cy");
        c.cy = 240.0;
        c.baseline_m = 0.0;
        let e = c.validate().unwrap_err();
        assert_eq!(e.field, "baseline_m");
        assert!(e.to_string().contains("baseline > 0 m"), "{e}");
    }
}
