//! The shape every topic shares: a meta block (iceoryx2 user header) and a slice of elements.

use crate::header::Header;
use core::fmt::Debug;
use iceoryx2::prelude::ZeroCopySend;

/// Element types for which every bit pattern is a valid value (integers, floats and `repr(C)`
/// structs of them, without padding that matters).
///
/// The runtime relies on this to hand a stage a freshly loaned shared-memory slice as `&mut [T]`
/// without first writing 1.8 MB of zeros into it: the stage overwrites what it publishes.
///
/// # Safety
/// Implement only for `Copy` types with no invalid bit patterns (no `bool`, `char`, enums,
/// references or pointers).
pub unsafe trait Pod: Copy + Debug + ZeroCopySend + 'static {}

macro_rules! primitive_pod {
    ($($t:ty),*) => {$(
        // SAFETY: every bit pattern of an integer or a float is a valid value.
        unsafe impl Pod for $t {}
    )*};
}
primitive_pod!(u8, u16, u32, u64, f32, f64);

/// A meta block: starts with the common [`Header`].
pub trait Meta: Copy + Debug + Default + ZeroCopySend + 'static {
    /// The common header.
    fn header(&self) -> &Header;
    /// The common header, mutably.
    fn header_mut(&mut self) -> &mut Header;
}

/// The topics of the pipeline (DESIGN.md's arrows), as named in config files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TopicKind {
    /// A rectified stereo pair.
    StereoFrame,
    /// An organised point cloud.
    PointCloud,
    /// Grasp pairs of one frame.
    GraspHypothesis,
    /// The handover plan.
    HandoverPlan,
    /// A joint trajectory for one arm.
    ArmCommand,
    /// The joint state of both arms.
    JointState,
    /// The live camera's state and counters.
    CameraStatus,
}

impl TopicKind {
    /// Every topic kind.
    pub const ALL: [TopicKind; 7] = [
        TopicKind::StereoFrame,
        TopicKind::PointCloud,
        TopicKind::GraspHypothesis,
        TopicKind::HandoverPlan,
        TopicKind::ArmCommand,
        TopicKind::JointState,
        TopicKind::CameraStatus,
    ];

    /// The type name used in `pipeline.toml` (`type = "StereoFrame"`).
    pub fn type_name(self) -> &'static str {
        match self {
            TopicKind::StereoFrame => "StereoFrame",
            TopicKind::PointCloud => "PointCloud",
            TopicKind::GraspHypothesis => "GraspHypothesis",
            TopicKind::HandoverPlan => "HandoverPlan",
            TopicKind::ArmCommand => "ArmCommand",
            TopicKind::JointState => "JointState",
            TopicKind::CameraStatus => "CameraStatus",
        }
    }

    /// Parses the `pipeline.toml` type name.
    pub fn from_type_name(name: &str) -> Option<TopicKind> {
        TopicKind::ALL.into_iter().find(|t| t.type_name() == name)
    }
}

/// A pipeline topic: which meta block and which element type travel on it.
pub trait Topic: 'static {
    /// The meta block (iceoryx2 user header).
    type Meta: Meta;
    /// The element type of the payload slice.
    type Elem: Pod;
    /// Which of the pipeline's topics this is.
    const KIND: TopicKind;
}
