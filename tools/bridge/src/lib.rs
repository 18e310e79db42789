//! Between recordings and live topics: `replay` publishes recorded stereo pairs into the
//! pipeline with their original timing; `record` writes live topics to MCAP. Between hosts:
//! [`zenoh`], the bridge that carries chosen services over Zenoh.

pub mod pacing;
pub mod record;
pub mod replay;
pub mod to_json;
pub mod zenoh;
