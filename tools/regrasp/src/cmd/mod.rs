//! One module per verb: argument parsing and a call into the library that does the work.

pub mod bench;
pub mod bench_faults;
pub mod bench_pipeline;
pub mod bench_soak;
pub mod camera;
pub mod common;
pub mod demo;
pub mod demo_regrasp;
pub mod demo_scenes;
pub mod eval;
pub mod inspect;
pub mod launch;
pub mod monitor;
pub mod perceive;
pub mod record;
pub mod replay;
pub mod sample;
pub mod step;
pub mod stereo;
pub mod train;
