//! Timing helper: `cargo run --release -p eval --example prof -- [threads] [runs] [paths]`
//! runs `SgmMatcher::compute` on the 640x480 Adirondack crop (64 disparities) and prints the
//! minimum and median time.

use eval::stereo::Scene;
use std::path::PathBuf;
use std::time::Instant;
use stereo::{SgmMatcher, SgmParams};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let threads: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let runs: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(50);
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/stereo/middlebury2014_Q/Adirondack");
    let s = Scene::load(&dir).expect("Adirondack");
    let c = s
        .crop((s.width - 640) / 2, (s.height - 480) / 2, 640, 480)
        .expect("crop");
    let (l, r) = (c.left.to_gray().data, c.right.to_gray().data);
    let mut params = SgmParams::default();
    if let Some(p) = args.get(3).and_then(|s| s.parse().ok()) {
        params.paths = p;
    }
    if std::env::var("NOLR").is_ok() {
        params.lr_max_diff = None;
    }
    if std::env::var("NOPOST").is_ok() {
        params.median = false;
        params.speckle_window = 0;
        params.mask_saturated = false;
    }
    if std::env::var("NOGRAD").is_ok() {
        params.grad_cap = 0;
    }
    if let Some(st) = std::env::var("STRIPES").ok().and_then(|s| s.parse().ok()) {
        params.stripes = st;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut m = SgmMatcher::new(640, 480, 64, params).unwrap();
    let mut out = vec![0f32; 640 * 480];
    if let Ok(isa) = std::env::var("ISA") {
        m.set_isa(match isa.as_str() {
            "avx2" => stereo::Isa::Avx2,
            "base" => stereo::Isa::Baseline,
            _ => stereo::Isa::Avx512,
        });
    }
    let mut t = Vec::new();
    let mut cpu = Vec::new();
    let mut total = 0u64;
    pool.install(|| {
        m.compute(&l, &r, &mut out).unwrap();
        let c0 = oncpu_ns();
        for _ in 0..runs {
            let c = oncpu_ns();
            let s = Instant::now();
            m.compute(&l, &r, &mut out).unwrap();
            t.push(s.elapsed().as_secs_f64() * 1e3);
            cpu.push((oncpu_ns() - c) as f64 * 1e-6);
        }
        total = oncpu_ns() - c0;
    });
    t.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    println!(
        "threads {threads}: min {:.2} ms, median {:.2} ms; this thread on-CPU mean {:.2} ms ({runs} runs)",
        t[0],
        t[t.len() / 2],
        total as f64 * 1e-6 / runs as f64
    );
}

/// Time this thread spent on a CPU (ns), from /proc/thread-self/schedstat.
fn oncpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}
