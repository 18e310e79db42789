//! Criterion bench of `SgmMatcher::compute` at 640x480 with 64 disparities, on 1 and 2 threads.
//! Input: Adirondack (Middlebury 2014 quarter size, 718x496) centre-cropped to 640x480 when
//! `../shared/data/stereo` is present, otherwise a generated random-dot pair.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::PathBuf;
use stereo::eval::Scene;
use stereo::{SgmMatcher, SgmParams, synth};

fn pair() -> (Vec<u8>, Vec<u8>, &'static str) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/stereo/middlebury2014_Q/Adirondack");
    if let Ok(s) = Scene::load(&dir)
        && let Some(c) = s.crop((s.width - 640) / 2, (s.height - 480) / 2, 640, 480)
    {
        return (
            c.left.to_gray().data,
            c.right.to_gray().data,
            "adirondack-crop",
        );
    }
    let p = synth::random_dot_pair(640, 480, 10, 40, (200, 440, 120, 360), 1);
    (p.left, p.right, "random-dot")
}

fn bench(c: &mut Criterion) {
    let (l, r, what) = pair();
    let mut g = c.benchmark_group(format!("sgm_640x480_d64_{what}"));
    g.sample_size(30);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut m = SgmMatcher::new(640, 480, 64, SgmParams::default()).unwrap();
        let mut out = vec![0f32; 640 * 480];
        g.bench_function(format!("{threads}_threads"), |b| {
            b.iter(|| {
                pool.install(|| m.compute(black_box(&l), black_box(&r), &mut out))
                    .unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
