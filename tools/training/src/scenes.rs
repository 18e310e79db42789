//! Generated scenes as the perception stage meets them: rendered with randomised lighting,
//! exposure, colour balance, sensor noise and blur (so a model does not learn one renderer's
//! look), matched by the stereo stage into a torso-frame cloud, and isolated.

use anyhow::{Context, Result};
use glam::Vec3;
use perception::isolate::{Isolation, IsolationParams, IsolationScratch, isolate};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use shared_types::{Header, ImageEncoding, StereoCalibration, StereoFrameMeta};
use stereo::stage::{CloudFrame, StereoSettings, StereoStage};
use synth::ObjectLibrary;
use synth::render::{RenderOptions, RenderedPair, Renderer};
use synth::scene::{Direction, Scene, SceneParams, World};

/// One generated scene after stereo and isolation.
pub struct SceneView {
    /// The scene drawn.
    pub scene: Scene,
    /// The rendered pair (after augmentation) and its ground truth.
    pub pair: RenderedPair,
    /// The stereo cloud, torso frame, one point per left pixel (NaN = none).
    pub cloud: Vec<Vec3>,
    /// C^G, or why isolation failed.
    pub isolation: Result<Isolation, perception::isolate::IsolationFailure>,
}

/// Renders, augments, matches and isolates generated scenes.
pub struct SceneMaker<'a> {
    world: &'a World,
    lib: &'a ObjectLibrary,
    renderer: Renderer,
    stereo: StereoStage,
    isolation: IsolationParams,
    scratch: IsolationScratch,
    /// Randomise lighting, exposure, colour, noise and blur per scene.
    pub augment: bool,
}

impl<'a> SceneMaker<'a> {
    /// A maker for the world and objects; the stereo stage as `config/pipeline.toml` runs it.
    pub fn new(world: &'a World, lib: &'a ObjectLibrary, augment: bool) -> Result<Self> {
        let stereo = stereo_stage()?;
        Ok(SceneMaker {
            world,
            lib,
            renderer: Renderer::new(),
            stereo,
            isolation: IsolationParams::default(),
            scratch: IsolationScratch::default(),
            augment,
        })
    }

    /// Scene `index` of `seed`, the direction alternating with the index.
    pub fn make(&mut self, seed: u64, index: u32) -> Result<SceneView> {
        let direction = if index.is_multiple_of(2) {
            Direction::RightToLeft
        } else {
            Direction::LeftToRight
        };
        let params = SceneParams {
            direction,
            ..SceneParams::default()
        };
        let scene = self.world.sample_scene(self.lib, &params, seed, index)?;
        let camera = self.world.camera_for(direction);
        let mut opts = RenderOptions::for_camera(&camera);
        let mut rng = StdRng::seed_from_u64(scene.seed ^ 0xA06_3E27);
        opts.noise_seed = scene.seed;
        if self.augment {
            let az = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let el = rng.random_range(0.5..1.4f64);
            opts.light_dir = [az.cos() * el.cos(), az.sin() * el.cos(), el.sin()];
            opts.ambient = rng.random_range(0.2..0.5);
            opts.diffuse = rng.random_range(0.45..0.85);
            opts.noise_sigma = rng.random_range(0.5..5.0);
            opts.blur_sigma = rng.random_range(0.0..1.2);
        }
        let mut pair = self
            .world
            .render(&mut self.renderer, self.lib, &scene, &opts)?;
        if self.augment {
            let gain = rng.random_range(0.7..1.3f32);
            let gamma = rng.random_range(0.8..1.25f32);
            let tint: [f32; 3] = std::array::from_fn(|_| rng.random_range(0.9..1.1f32));
            let lut: [[u8; 256]; 3] = std::array::from_fn(|c| {
                std::array::from_fn(|v| {
                    let x = (v as f32 / 255.0).powf(gamma) * gain * tint[c];
                    (x * 255.0).round().clamp(0.0, 255.0) as u8
                })
            });
            for img in [&mut pair.left, &mut pair.right] {
                for px in img.chunks_exact_mut(3) {
                    for (c, v) in px.iter_mut().enumerate() {
                        *v = lut[c][*v as usize];
                    }
                }
            }
        }
        let cloud = self.cloud(&pair, &camera.calibration)?;
        let (w, h) = (pair.width, pair.height);
        let isolation = isolate(
            &cloud,
            w,
            h,
            viewpoint(&pair),
            &self.isolation,
            &mut self.scratch,
        );
        Ok(SceneView {
            scene,
            pair,
            cloud,
            isolation,
        })
    }

    fn cloud(&mut self, pair: &RenderedPair, calibration: &StereoCalibration) -> Result<Vec<Vec3>> {
        stereo_cloud(&mut self.stereo, pair, calibration)
    }
}

/// The stereo matcher as `config/pipeline.toml` runs it (torso-frame cloud, one thread).
pub fn stereo_stage() -> Result<StereoStage> {
    StereoStage::new(StereoSettings {
        num_disparities: 96,
        frame: CloudFrame::Torso,
        threads: 1,
        ..StereoSettings::default()
    })
    .context("starting the stereo matcher")
}

/// The torso-frame cloud of a rendered pair, one point per left pixel (NaN = none).
pub fn stereo_cloud(
    stereo: &mut StereoStage,
    pair: &RenderedPair,
    calibration: &StereoCalibration,
) -> Result<Vec<Vec3>> {
    let meta = StereoFrameMeta {
        header: Header::new(0, 0),
        width: pair.width as u32,
        height: pair.height as u32,
        encoding: ImageEncoding::Rgb8.into(),
        source_index: 0,
        calibration: *calibration,
        camera_to_torso: synth::camera::iso_to_pose(&pair.camera_to_torso),
    };
    let mut data = Vec::with_capacity(pair.left.len() * 2);
    data.extend_from_slice(&pair.left);
    data.extend_from_slice(&pair.right);
    let mut out = vec![[f32::NAN; 3]; pair.width * pair.height];
    stereo
        .run(&meta, &data, &mut out)
        .context("stereo on a generated pair")?;
    Ok(out.into_iter().map(Vec3::from_array).collect())
}

/// The camera's position in the torso frame.
pub fn viewpoint(pair: &RenderedPair) -> Vec3 {
    let t = pair.camera_to_torso.translation.vector;
    Vec3::new(t.x as f32, t.y as f32, t.z as f32)
}
