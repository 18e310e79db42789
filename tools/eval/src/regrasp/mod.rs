//! `regrasp eval regrasp`: simulated regrasp success over generated scenes, per object and
//! direction, with the stage and reason of each failure (paper Sec. V: 10 trials per object on
//! the robot, 87.5% with the optimizer alone, 75% end to end).
//!
//! The scenes of each object and direction are rendered by the scene generator (object in the
//! giving arm's reach, seeds apart from the training's) into one recording each, kept and reused
//! so a failing scene can be replayed or inspected.

mod report;
mod run;

pub use report::{RegraspReport, Tally};
pub use run::{RegraspOutcome, RegraspRunner, Stage, true_box};

use anyhow::{Context, Result, ensure};
use recording::StereoPair;
use shared_types::Direction;
use std::path::{Path, PathBuf};
use synth::record::{RecordOptions, write_recording};
use synth::{ObjectLibrary, SceneParams, World};

/// Where and what to render.
#[derive(Debug, Clone)]
pub struct SceneSet {
    /// Folder of the recordings.
    pub dir: PathBuf,
    /// Scenes per object and direction.
    pub per_object: u32,
    /// Base seed (each object and direction adds its own offset).
    pub seed: u64,
}

/// The recording of `object`'s scenes in `direction`, rendered when not there yet.
pub fn scene_recording(
    set: &SceneSet,
    world: &World,
    params: &SceneParams,
    object: &synth::ObjectModel,
    object_index: usize,
    direction: Direction,
) -> Result<PathBuf> {
    let params = SceneParams {
        direction,
        ..params.clone()
    };
    let path = set.dir.join(format!(
        "{}_{}_seed{}_n{}_{:016x}.mcap",
        object.name,
        direction.name(),
        set.seed,
        set.per_object,
        fingerprint(world, &params, object)
    ));
    if path.is_file() {
        return Ok(path);
    }
    std::fs::create_dir_all(&set.dir).with_context(|| format!("creating {}", set.dir.display()))?;
    let lib = ObjectLibrary::from_objects(vec![object.clone()]);
    let dir_offset = match direction {
        Direction::RightToLeft => 0,
        Direction::LeftToRight => 1,
    };
    // Under a temporary name, so an interrupted run never leaves a half recording behind
    // that the next run would take for a finished one.
    let tmp = path.with_extension("mcap.part");
    write_recording(
        &tmp,
        world,
        &lib,
        &params,
        &RecordOptions {
            scenes: set.per_object,
            seed: set.seed + 1000 * object_index as u64 + 100 * dir_offset,
            fps: 10.0,
            compression: recording::mcap_write::Compression::Lz4,
        },
        |_| {},
    )
    .with_context(|| format!("rendering {}", path.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// A hash of everything the scenes are rendered from besides the seed and count (the object
/// with its mesh, materials and grasp regions, the scene parameters, the robot, camera and
/// table): part of a recording's name, so an edited object file or camera renders new scenes
/// instead of reusing stale ones ([`synth::render_fingerprint`]; a change of the renderer's
/// code is not seen: delete the folder then).
fn fingerprint(world: &World, params: &SceneParams, object: &synth::ObjectModel) -> u64 {
    synth::render_fingerprint(format_args!("{world:?}|{params:?}|{object:?}"))
}

/// Runs every scene of `recording` (one object's, one direction's) through `runner`;
/// `progress()` after each.
pub fn evaluate_scenes(
    recording: &Path,
    runner: &mut RegraspRunner,
    object: &synth::ObjectModel,
    libraries: &[ObjectLibrary],
    direction: Direction,
    progress: &mut dyn FnMut(),
) -> Result<Vec<RegraspOutcome>> {
    let frames = synth::gt::read_ground_truth(recording)?;
    ensure!(
        !frames.is_empty(),
        "{}: no ground truth in the recording",
        recording.display()
    );
    let mut source = recording::FrameSource::open(recording, 10.0)
        .with_context(|| format!("{}: opening the stereo pairs", recording.display()))?;
    let mut pair = StereoPair::default();
    let mut out = Vec::with_capacity(frames.len());
    for (i, frame) in frames.iter().enumerate() {
        let more = source
            .next_into(&mut pair)
            .with_context(|| format!("{}: reading stereo pair {i}", recording.display()))?;
        ensure!(
            more,
            "{}: {} ground-truth frames but only {i} stereo pairs",
            recording.display(),
            frames.len()
        );
        let o = runner
            .run(&pair, frame, object, libraries, direction)
            .with_context(|| format!("{}: scene {i}", recording.display()))?;
        tracing::debug!(
            object = %o.object,
            direction = o.direction,
            success = o.success,
            "scene {i}: {:?}",
            o.failure
        );
        out.push(o);
        progress();
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recording_name_follows_the_object_and_the_scene_parameters() {
        let objects = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/objects");
        let (world, lib) =
            training::grasps::load_world(&[objects], &synth::shared_data_root(), 1.0).unwrap();
        let object = &lib.objects[0];
        let params = SceneParams::default();
        let f = fingerprint(&world, &params, object);
        assert_eq!(f, fingerprint(&world, &params, object), "not deterministic");
        let mut edited = object.clone();
        edited.vertices[0][0] += 1e-3;
        assert_ne!(f, fingerprint(&world, &params, &edited));
        let other = SceneParams {
            direction: match params.direction {
                Direction::RightToLeft => Direction::LeftToRight,
                Direction::LeftToRight => Direction::RightToLeft,
            },
            ..params.clone()
        };
        assert_ne!(f, fingerprint(&world, &other, object));
    }
}
