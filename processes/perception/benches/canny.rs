//! Criterion: `perception::canny` (L1 and L2) against `imageproc::edges::canny` on a 640x480
//! frame and a 240x200 crop (the size of a typical object crop), thresholds 50 / 150.
//! imageproc blurs (σ 1.4) inside; ours does not, as OpenCV.
//!
//! `cargo bench -p perception --bench canny`

mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use perception::canny::{CannyParams, CannyScratch, canny};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let frame = common::frame_640x480();
    let crop = frame.centre_crop(240, 200);
    for img in [&frame, &crop] {
        let (w, h) = (img.width, img.height);
        eprintln!("canny {w}x{h}: {}", img.label);
        let mut g = c.benchmark_group(format!("canny {w}x{h}"));
        let mut sc = CannyScratch::default();
        let mut out = vec![0u8; w * h];
        for l2 in [false, true] {
            let p = CannyParams {
                l2_gradient: l2,
                ..CannyParams::default()
            };
            g.bench_function(if l2 { "ours L2" } else { "ours L1" }, |b| {
                b.iter(|| {
                    canny(black_box(&img.data), w, h, &p, &mut sc, &mut out).expect("canny");
                    black_box(&out);
                })
            });
        }
        let gi = image::GrayImage::from_raw(w as u32, h as u32, img.data.clone()).expect("image");
        let p = CannyParams::default();
        g.sample_size(20);
        g.bench_function("imageproc", |b| {
            b.iter(|| black_box(imageproc::edges::canny(black_box(&gi), p.low, p.high)))
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
