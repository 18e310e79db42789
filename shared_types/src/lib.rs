//! regrasp wire types.
//!
//! Everything that crosses a process boundary lives here, because iceoryx2 identifies a payload
//! type by its name, size and alignment: both sides must use the very same definition.
//!
//! Every topic has the same shape: a fixed-size *meta* block (the iceoryx2 user header, which
//! starts with the common [`Header`]) followed by a slice of plain-old-data elements (image bytes,
//! cloud points, grasp pairs, ...). Big payloads are loaned in shared memory and never copied.
//!
//! All types are `repr(C)`, hold no pointers, and use SI units: metres, radians, seconds,
//! nanoseconds of `CLOCK_MONOTONIC`.

#![warn(missing_docs)]

pub mod clock;
pub mod geometry;
pub mod header;
pub mod messages;
pub mod names;
pub mod topic;
pub mod wire_enum;

pub use geometry::{FrameId, Pose};
pub use header::{COMPONENT_COUNT, Component, Header, MAX_LINKS, Stamp};
pub use messages::*;
pub use names::ServiceNames;
pub use topic::{Pod, Topic, TopicKind};
pub use wire_enum::UnknownValue;
