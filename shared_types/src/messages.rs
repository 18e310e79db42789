//! The six pipeline messages: StereoFrame, PointCloud, GraspHypothesis, HandoverPlan, ArmCommand,
//! JointState. Each is a [`Topic`]: a meta block (user header) plus a slice of elements.

use crate::geometry::{FrameId, Pose};
use crate::header::Header;
use crate::topic::{Meta, Pod, Topic, TopicKind};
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

/// Pixel layout of each image of a stereo pair.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImageEncoding {
    #[default]
    Rgb8 = 1,
    Mono8 = 2,
}

impl ImageEncoding {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(ImageEncoding::Rgb8),
            2 => Some(ImageEncoding::Mono8),
            _ => None,
        }
    }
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
    pub fx: f64,
    pub fy: f64,
    pub cx_left: f64,
    pub cx_right: f64,
    pub cy: f64,
    pub baseline_m: f64,
}

impl StereoCalibration {
    pub fn doffs(&self) -> f64 {
        self.cx_right - self.cx_left
    }

    /// Checks the values a stereo stage divides by or projects with.
    pub fn validate(&self) -> Result<(), String> {
        let fields = [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx_left", self.cx_left),
            ("cx_right", self.cx_right),
            ("cy", self.cy),
            ("baseline_m", self.baseline_m),
        ];
        for (name, v) in fields {
            if !v.is_finite() {
                return Err(format!("calibration {name} is not finite ({v})"));
            }
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!(
                "calibration focal length must be > 0 (fx {}, fy {})",
                self.fx, self.fy
            ));
        }
        if self.baseline_m <= 0.0 {
            return Err(format!(
                "calibration baseline must be > 0 m (got {})",
                self.baseline_m
            ));
        }
        Ok(())
    }
}

/// Meta block of a stereo pair. Payload: the left image, then the right image, each
/// `height` rows of `width * channels` bytes, row-major, origin top-left.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::StereoFrameMeta")]
pub struct StereoFrameMeta {
    pub header: Header,
    pub width: u32,
    pub height: u32,
    /// [`ImageEncoding`] as u32.
    pub encoding: u32,
    /// Index of the frame in its recording (or 0 for live frames).
    pub source_index: u32,
    pub calibration: StereoCalibration,
    /// `torso <- camera`.
    pub camera_to_torso: Pose,
}

impl StereoFrameMeta {
    pub fn encoding(&self) -> Option<ImageEncoding> {
        ImageEncoding::from_u32(self.encoding)
    }
    /// Bytes of one image.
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
    pub x: f32,
    pub y: f32,
    pub z: f32,
}
unsafe impl Pod for Point3f {}

impl Point3f {
    pub const INVALID: Point3f = Point3f {
        x: f32::NAN,
        y: f32::NAN,
        z: f32::NAN,
    };
    pub fn is_valid(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

/// Meta block of an organised cloud: `width * height` points, one per left-image pixel.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::PointCloudMeta")]
pub struct PointCloudMeta {
    pub header: Header,
    pub width: u32,
    pub height: u32,
    /// [`FrameId`] of the points, as u32.
    pub frame: u32,
    /// Number of points with depth.
    pub valid_points: u32,
    /// `torso <- camera`, so a consumer can move points between the two frames.
    pub camera_to_torso: Pose,
}

impl PointCloudMeta {
    pub fn frame(&self) -> Option<FrameId> {
        FrameId::from_u32(self.frame)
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
}
unsafe impl Pod for HandGrasp {}

/// A pair of grasps: the paper's (P_Rini, R_Rini) and (P_Lini, R_Lini).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::GraspPair")]
pub struct GraspPair {
    pub right: HandGrasp,
    pub left: HandGrasp,
    /// The pair-selection score (mean probability times pixel distance).
    pub score: f64,
}
unsafe impl Pod for GraspPair {}

/// Transfer direction of a regrasp.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Direction {
    #[default]
    RightToLeft = 0,
    LeftToRight = 1,
}

impl Direction {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Direction::RightToLeft),
            1 => Some(Direction::LeftToRight),
            _ => None,
        }
    }
}

/// Meta block of the grasp hypotheses of one frame; elements: [`GraspPair`]s, best first.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::GraspHypothesisMeta")]
pub struct GraspHypothesisMeta {
    pub header: Header,
    /// Object class index (see config/objects), `u32::MAX` when unknown.
    pub object_class: u32,
    /// [`Direction`] as u32.
    pub direction: u32,
    /// The object's bounding box: half extents (m) along its axes, all 0 when unknown.
    pub object_half_extents: [f64; 3],
    /// `torso <- object box` (box centre and axes).
    pub object_pose: Pose,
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

/// Why a plan is infeasible (0 = feasible).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlanStatus {
    #[default]
    Feasible = 0,
    InvalidInput = 1,
    Unreachable = 2,
    Collision = 3,
    NoHypothesis = 4,
}

impl PlanStatus {
    pub fn from_u32(v: u32) -> Option<Self> {
        [
            PlanStatus::Feasible,
            PlanStatus::InvalidInput,
            PlanStatus::Unreachable,
            PlanStatus::Collision,
            PlanStatus::NoHypothesis,
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }
}

/// Joint vector of one 7-DOF arm, radians.
pub type Joints = [f64; 7];

/// The handover, in the paper's notation for the giver R and the taker L (which arm gives is the
/// plan's `direction`): the giver at its grasp on the object (q_Rini) and at the handover
/// (q_Ropt), the taker where it started (q_Lstr) and at the handover (q_Lopt).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::HandoverPlanBody")]
pub struct HandoverPlanBody {
    pub q_giver_initial: Joints,
    pub q_giver_optimal: Joints,
    pub q_taker_start: Joints,
    pub q_taker_optimal: Joints,
    /// `torso <- hand` of the giving hand at the handover.
    pub giver_hand_pose: Pose,
    /// Objective value (max joint displacement sum, or seconds with the timing cost).
    pub cost: f64,
    /// Predicted synchronised move time, seconds.
    pub move_time_s: f64,
}
unsafe impl Pod for HandoverPlanBody {}

/// Meta block of a plan; one [`HandoverPlanBody`] element (all zero unless `status` is
/// [`PlanStatus::Feasible`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::HandoverPlanMeta")]
pub struct HandoverPlanMeta {
    pub header: Header,
    /// [`PlanStatus`] as u32.
    pub status: u32,
    /// [`Direction`] as u32.
    pub direction: u32,
    /// Cost-function evaluations spent.
    pub evaluations: u32,
    pub _reserved: u32,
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

/// Which arm.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ArmId {
    #[default]
    Right = 0,
    Left = 1,
}

impl ArmId {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(ArmId::Right),
            1 => Some(ArmId::Left),
            _ => None,
        }
    }
}

/// One point of a joint trajectory: time from the start of the command, positions, velocities,
/// and the hand's command (0 = open, 1 = closed).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("regrasp::JointWaypoint")]
pub struct JointWaypoint {
    pub time_s: f64,
    pub q: Joints,
    pub qd: Joints,
    pub hand_close: f64,
}
unsafe impl Pod for JointWaypoint {}

/// Meta block of a command to one arm; elements: its waypoints in time order.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::ArmCommandMeta")]
pub struct ArmCommandMeta {
    pub header: Header,
    /// [`ArmId`] as u32.
    pub arm: u32,
    /// Step of the regrasp sequence this command performs.
    pub step: u32,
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
    /// [`ArmId`] as u32.
    pub arm: u32,
    pub _reserved: u32,
    pub q: Joints,
    pub qd: Joints,
    pub effort: Joints,
    /// Hand closure, 0 = open, 1 = closed.
    pub hand: f64,
}
unsafe impl Pod for ArmJointState {}

/// Meta block of the joint state; elements: one [`ArmJointState`] per arm.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("regrasp::JointStateMeta")]
pub struct JointStateMeta {
    pub header: Header,
}

/// Topic marker: joint state of both arms.
pub struct JointState;
impl Topic for JointState {
    type Meta = JointStateMeta;
    type Elem = ArmJointState;
    const KIND: TopicKind = TopicKind::JointState;
}

impl_meta!(
    StereoFrameMeta,
    PointCloudMeta,
    GraspHypothesisMeta,
    HandoverPlanMeta,
    ArmCommandMeta,
    JointStateMeta
);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    #[test]
    fn layouts_are_fixed() {
        // The wire layout is part of the protocol: a change here must be deliberate.
        assert_eq!(size_of::<Header>(), 8 * 4 + 16 * 7);
        assert_eq!(size_of::<Point3f>(), 12);
        assert_eq!(align_of::<StereoFrameMeta>(), 8);
        assert_eq!(size_of::<StereoFrameMeta>() % 8, 0);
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
        assert!(c.validate().unwrap_err().contains("cy"));
        c.cy = 240.0;
        c.baseline_m = 0.0;
        assert!(c.validate().unwrap_err().contains("baseline"));
    }
}
