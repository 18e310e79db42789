//! `regrasp inspect`: stereo and perception on one frame of a recording, drawn as the paper's
//! Fig. 2 ([`crate::fig2`]).

use anyhow::{Context, Result, bail};
use eval::grasp::FramePipeline;
use recording::{FrameSource, StereoPair};
use std::path::PathBuf;
use std::process::ExitCode;

/// `regrasp inspect`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// A replayable recording (MCAP from `regrasp synth` or `regrasp record`, or a folder of
    /// pairs).
    pub recording: PathBuf,
    /// Frame index (from 0).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Output PNG.
    #[arg(short = 'o', long, default_value = "fig2.png")]
    pub output: PathBuf,
    /// Panel (c) shows the classifier's P at each pixel of R instead of the crop: red above
    /// the good-point level (`min_probability`), orange above the alternatives' level, blue to
    /// cyan below.
    #[arg(long)]
    pub probabilities: bool,
    /// Pipeline config whose stereo and perception settings are used.
    #[arg(long, default_value = "config/pipeline.toml", env = "REGRASP_CONFIG")]
    pub config: PathBuf,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let (stereo, perception, models) = super::perceive::load_stages(&a.config)?;
    let mut source = FrameSource::open(&a.recording, 10.0)
        .with_context(|| format!("opening {}", a.recording.display()))?;
    let mut pair = StereoPair::default();
    let mut seen = 0usize;
    loop {
        let more = source
            .next_into(&mut pair)
            .with_context(|| format!("{}: reading frame {seen}", a.recording.display()))?;
        if !more {
            bail!(
                "{}: --frame {} but the recording has {seen} frame(s)",
                a.recording.display(),
                a.frame
            );
        }
        if seen == a.frame {
            break;
        }
        seen += 1;
    }
    let mut pipeline = FramePipeline::new(stereo, perception, models)?;
    let out = pipeline
        .run(&pair)
        .with_context(|| format!("{}: frame {}", a.recording.display(), a.frame))?;
    let p = &out.perception;
    crate::fig2::write(
        &a.output,
        &crate::fig2::Frame::of(&pair, p, pipeline.perceiver(), pipeline.pose_of(&pair))
            .with_probabilities(a.probabilities),
    )?;
    let class = p.class.as_ref().map_or("-", |c| c.1.as_str());
    println!(
        "frame {}: status {}, class {class}, stereo {:.1} ms; wrote {}",
        a.frame,
        p.status.name(),
        out.stereo_ms,
        a.output.display()
    );
    Ok(ExitCode::SUCCESS)
}
