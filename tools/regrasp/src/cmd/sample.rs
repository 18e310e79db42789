use anyhow::Result;
use recording::sample::{self, SampleSpec};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output MCAP file.
    #[arg(short, long, default_value = "target/regrasp/sample.mcap")]
    pub output: PathBuf,
    #[arg(long, default_value_t = 30)]
    pub frames: u32,
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Frame rate stored in the recording.
    #[arg(long, default_value_t = 15.0)]
    pub fps: f64,
}

/// Writes the sample with a progress bar.
pub fn write(path: &Path, spec: &SampleSpec) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let bar = indicatif::ProgressBar::new(spec.frames as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("rendering sample {bar:30} {pos}/{len} frames")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let tmp = path.with_extension("mcap.tmp");
    sample::write(&tmp, spec, |i| bar.set_position(i as u64))?;
    std::fs::rename(&tmp, path)?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} ({} frames {}x{})",
        path.display(),
        spec.frames,
        spec.width,
        spec.height
    );
    Ok(())
}

pub fn run(a: Args) -> Result<ExitCode> {
    anyhow::ensure!(
        a.frames > 0 && a.width >= 16 && a.height >= 16,
        "need at least 1 frame of 16x16 pixels"
    );
    anyhow::ensure!(a.fps > 0.0, "--fps must be > 0");
    write(
        &a.output,
        &SampleSpec {
            width: a.width,
            height: a.height,
            frames: a.frames,
            fps: a.fps,
        },
    )?;
    Ok(ExitCode::SUCCESS)
}
