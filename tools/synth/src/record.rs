//! `regrasp synth`: N random scenes rendered and written as a replayable recording with ground
//! truth ([`crate::gt`]). Deterministic for a seed: scene i depends only on (seed, i).

use crate::error::Result;
use crate::gt;
use crate::objects::ObjectLibrary;
use crate::render::{RenderOptions, Renderer};
use crate::scene::{SceneParams, World};
use recording::mcap_write::{Compression, RecordingWriter};
use std::path::Path;

#[derive(Debug, Clone)]
pub struct RecordOptions {
    pub scenes: u32,
    pub seed: u64,
    /// Frame rate of the recording's timestamps.
    pub fps: f64,
    pub compression: Compression,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    pub frames: u32,
    pub messages: u64,
    /// Scenes per object name.
    pub per_object: Vec<(String, u32)>,
}

/// Samples, renders and writes `opts.scenes` scenes to `path`; `progress(i)` after each.
pub fn write_recording(
    path: &Path,
    world: &World,
    lib: &ObjectLibrary,
    params: &SceneParams,
    opts: &RecordOptions,
    mut progress: impl FnMut(u32),
) -> Result<RecordSummary> {
    let mut w = RecordingWriter::create(path, opts.compression)?;
    let mut renderer = Renderer::new();
    let mut per_object: Vec<(String, u32)> =
        lib.objects.iter().map(|o| (o.name.clone(), 0)).collect();
    let camera = world.camera_for(params.direction);
    let fps = if opts.fps > 0.0 { opts.fps } else { 10.0 };
    for i in 0..opts.scenes {
        let scene = world.sample_scene(lib, params, opts.seed, i)?;
        let mut ro = RenderOptions::for_camera(&camera);
        ro.noise_seed = scene.seed;
        let pair = world.render(&mut renderer, lib, &scene, &ro)?;
        let obj = world.scene_object(lib, &scene)?;
        let meta = gt::meta_for(
            &scene,
            &camera,
            obj.grasps.iter().map(|g| g.name.clone()).collect(),
        );
        gt::write_frame(&mut w, (i as f64 * 1e9 / fps) as u64, &camera, &pair, &meta)?;
        if let Some(e) = per_object.iter_mut().find(|e| e.0 == scene.object) {
            e.1 += 1;
        }
        progress(i + 1);
    }
    let messages = w.messages();
    w.finish()?;
    Ok(RecordSummary {
        frames: opts.scenes,
        messages,
        per_object,
    })
}
