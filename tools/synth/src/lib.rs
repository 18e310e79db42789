//! regrasp's own world: objects with human-style grasp annotations, rendered as the torso's
//! stereo camera sees them, with ground truth.
//!
//! * [`objects`]: object files (`config/objects/*.toml`: procedural [`shape`]s; `ycb/*.toml`:
//!   OBJ meshes via [`obj`]), materials ([`texture`]), grasp regions and hand orientations.
//! * [`camera`]: `config/camera.toml`, the rectified stereo camera and its pose on the torso.
//! * [`raster`], [`render`]: z-buffer rasterisation of both eyes, Lambert + ambient shading,
//!   sensor noise and blur; per-pixel ground truth of the left image.
//! * [`scene`]: the table, floor and reach model, random scenes.
//! * [`gt`]: recordings with ground truth beside each frame, and reading it back.
//! * [`dataset`]: training sets for the grasp-point classifier, the object classifier and the
//!   orientation database; [`imgio`]: PNG writers (PFM: `recording::middlebury`).
//! * [`cli`]: `regrasp synth` and `regrasp synth dataset`.

pub mod camera;
pub mod cli;
pub mod dataset;
pub mod error;
pub mod gt;
pub mod imgio;
pub mod mesh;
pub mod obj;
pub mod objects;
pub mod raster;
pub mod record;
pub mod render;
pub mod scene;
pub mod shape;
pub mod texture;

pub use camera::StereoCamera;
pub use error::{Result, SynthError};
pub use objects::{ObjectLibrary, ObjectModel};
pub use render::{GroundTruth, RenderOptions, RenderedPair, Renderer};
pub use scene::{Direction, Scene, SceneParams, World};

use std::path::PathBuf;

/// A hash of everything scenes are rendered from, given as the Debug forms of the world, scene
/// parameters and objects (plain data, no hash maps, so deterministic): part of a cached
/// recording's name or beside it, so an edited object file, camera or robot renders new scenes
/// instead of reusing stale ones. (A change of the renderer's code is not seen.)
pub fn render_fingerprint(inputs: std::fmt::Arguments<'_>) -> u64 {
    use std::hash::Hasher as _;
    struct Hashing(std::collections::hash_map::DefaultHasher);
    impl std::fmt::Write for Hashing {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            self.0.write(s.as_bytes());
            Ok(())
        }
    }
    // `DefaultHasher::new()` has fixed keys: the same inputs give the same value across runs
    let mut h = Hashing(std::collections::hash_map::DefaultHasher::new());
    let _ = std::fmt::Write::write_fmt(&mut h, inputs);
    h.0.finish()
}

/// `../shared/data` of this checkout (the YCB meshes and Middlebury pairs), or
/// `$REGRASP_SHARED_DATA`. It may not exist: callers check and skip.
pub fn shared_data_root() -> PathBuf {
    std::env::var_os("REGRASP_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"))
}

/// The workspace's `config/` folder.
pub fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config")
}
