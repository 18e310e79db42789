//! Shared set-up of the integration tests: the shipped configuration at reduced resolution.
#![allow(dead_code)]

use std::path::PathBuf;
use synth::{ObjectLibrary, RenderOptions, SceneParams, StereoCamera, World};

pub fn config() -> PathBuf {
    synth::config_dir()
}

pub fn camera_file() -> PathBuf {
    config().join("camera.toml")
}

/// The shipped camera scaled by `s`, the shipped robot's table.
pub fn world(s: f64) -> World {
    let robot = robot::RobotConfig::from_toml_file(config().join("robot.toml")).unwrap();
    let camera = StereoCamera::load(&camera_file()).unwrap().scaled(s);
    World::new(robot, camera, &camera_file()).unwrap()
}

pub fn procedural() -> ObjectLibrary {
    ObjectLibrary::load(&[config().join("objects")], None).unwrap()
}

/// The library with only the object called `name`.
pub fn only(name: &str) -> ObjectLibrary {
    let lib = procedural();
    ObjectLibrary::from_objects(lib.objects.into_iter().filter(|o| o.name == name).collect())
}

pub fn noiseless(world: &World) -> RenderOptions {
    let mut o = RenderOptions::for_camera(&world.camera);
    o.noise_sigma = 0.0;
    o.blur_sigma = 0.0;
    o
}

pub fn params() -> SceneParams {
    SceneParams::default()
}
