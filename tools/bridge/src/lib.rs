//! Between recordings and live topics: `replay` publishes recorded stereo pairs into the
//! pipeline with their original timing; `record` writes live topics to MCAP.

pub mod pacing;
pub mod record;
pub mod replay;
pub mod to_json;
