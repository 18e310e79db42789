//! Wall and CPU time of rendering 640x480 pairs with all ground truth (a quick check beside the
//! criterion bench; CPU time is what the process used, so it is meaningful on a loaded machine).
//!
//! `cargo run --release -p synth --example render_time -- [frames]`

use std::time::Instant;
use synth::{ObjectLibrary, RenderOptions, Renderer, SceneParams, StereoCamera, World};

/// User + system CPU time of this process (s), from /proc/self/stat (Linux).
fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn main() -> anyhow::Result<()> {
    let frames: u32 = std::env::args()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    let cfg = synth::config_dir();
    let robot = robot::RobotConfig::from_toml_file(cfg.join("robot.toml"))?;
    let camera = StereoCamera::load(&cfg.join("camera.toml"))?;
    let world = World::new(robot, camera, &cfg.join("camera.toml"))?;
    let lib = ObjectLibrary::load(&[cfg.join("objects")], None)?;
    let mut renderer = Renderer::new();
    let scenes: Vec<_> = (0..frames)
        .map(|i| world.sample_scene(&lib, &SceneParams::default(), 0, i))
        .collect::<Result<_, _>>()?;
    let opts = RenderOptions::for_camera(&world.camera);
    world.render(&mut renderer, &lib, &scenes[0], &opts)?;
    let (t0, c0) = (Instant::now(), cpu_s());
    let mut best = f64::MAX;
    for s in &scenes {
        let t = Instant::now();
        std::hint::black_box(world.render(&mut renderer, &lib, s, &opts)?);
        best = best.min(t.elapsed().as_secs_f64());
    }
    let wall = t0.elapsed().as_secs_f64() / frames as f64;
    let cpu = (cpu_s() - c0) / frames as f64;
    println!(
        "{frames} pairs 640x480 + ground truth: wall {:.1} ms/pair (best {:.1} ms), CPU {:.1} ms/pair on {} rayon threads",
        wall * 1e3,
        best * 1e3,
        cpu * 1e3,
        rayon::current_num_threads()
    );
    Ok(())
}
