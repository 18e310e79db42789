//! Criterion bench of `SgmMatcher::compute` at 640x480 with 64 disparities, on 1 and 2 threads.
//! Input: Adirondack (Middlebury 2014 quarter size, 718x496) centre-cropped to 640x480 when
//! `../shared/data/stereo` is present, otherwise a generated random-dot pair.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::PathBuf;
use stereo::census::rgb_to_gray;
use stereo::{SgmMatcher, SgmParams, synth};

/// The centre 640x480 of a gray `w x h` image.
fn crop_640x480(img: &[u8], w: usize, h: usize) -> Vec<u8> {
    let (x0, y0) = ((w - 640) / 2, (h - 480) / 2);
    (y0..y0 + 480)
        .flat_map(|y| &img[y * w + x0..y * w + x0 + 640])
        .copied()
        .collect()
}

fn pair() -> (Vec<u8>, Vec<u8>, &'static str) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/stereo/middlebury2014_Q/Adirondack");
    let mut p = recording::StereoPair::default();
    if let Ok(files) = recording::folder::scan(&dir)
        && recording::folder::load_pair(&files[0], 0, 0, &mut p).is_ok()
        && p.width >= 640
        && p.height >= 480
    {
        let (w, h) = (p.width as usize, p.height as usize);
        let gray = |rgb: &[u8]| {
            let mut g = vec![0u8; w * h];
            rgb_to_gray(rgb, &mut g);
            crop_640x480(&g, w, h)
        };
        return (gray(&p.left), gray(&p.right), "adirondack-crop");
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
