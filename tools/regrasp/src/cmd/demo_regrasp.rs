//! The demo's regrasps: each scene of the recording regrasped in the simulation, as `regrasp
//! eval regrasp` does it: stereo, perception and the planner on the scene's frame, and the
//! planned sequence run by the arm adapter's simulated arms (`arm::offline`, simulated time)
//! around the object as it truly stands in the recording's ground truth.
//!
//! Why not the launched arms: one regrasp is 20–40 s of arm motion, and the demo plays a
//! scene a second; the live process set plans every frame as it comes (the latency the demo
//! measures), and the same planner and arm adapter code performs each regrasp here, in
//! simulated time (about 0.2 s a scene).

use anyhow::{Context as _, Result};
use eval::regrasp::RegraspOutcome;
use recording::{FrameSource, StereoPair};
use std::path::Path;

/// What became of each frame's regrasp, by frame index; `None` when the recording has no
/// ground truth (a recording of a real camera, a folder of pairs): nothing to simulate.
pub fn simulate(source: &Path, config: &Path) -> Result<Option<Vec<RegraspOutcome>>> {
    let frames = match synth::gt::read_ground_truth(source) {
        Ok(f) if !f.is_empty() => f,
        _ => return Ok(None),
    };
    let objects = config.parent().unwrap_or(Path::new(".")).join("objects");
    let (_, lib) = training::grasps::load_world(&[objects], &synth::shared_data_root(), 1.0)
        .context("the demo's objects")?;
    let libraries = [lib];
    let mut runner = super::eval::regrasp_runner(config, 120.0, false)?;
    let mut src = FrameSource::open(source, 10.0)
        .with_context(|| format!("{}: opening the stereo pairs", source.display()))?;
    let mut pair = StereoPair::default();
    let bar = indicatif::ProgressBar::new(frames.len() as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "regrasping the scenes in the simulation [{bar:30}] {pos}/{len}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    let mut out = Vec::with_capacity(frames.len());
    for (i, frame) in frames.iter().enumerate() {
        anyhow::ensure!(
            src.next_into(&mut pair)?,
            "{}: {} ground-truth frames but only {i} stereo pairs",
            source.display(),
            frames.len()
        );
        let scene = &frame.meta.scene;
        let object = libraries[0]
            .objects
            .iter()
            .find(|o| o.name == scene.object)
            .with_context(|| {
                format!(
                    "{}: frame {i}: object `{}` is not among the demo's objects",
                    source.display(),
                    scene.object
                )
            })?;
        let o = runner
            .run(&pair, frame, object, &libraries, scene.direction)
            .with_context(|| format!("{}: frame {i}", source.display()))?;
        out.push(o);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(Some(out))
}

/// A short text of a simulated regrasp: `done`, or the stage that failed.
pub fn outcome_text(o: &RegraspOutcome) -> String {
    match &o.failure {
        None => "done".into(),
        Some((stage, _)) => format!("failed: {}", stage.name()),
    }
}
