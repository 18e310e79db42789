//! Accuracy helper: `cargo run --release -p eval --example acc -- [stripes] [paths]` prints
//! bad-2 (non-occluded, invalid = bad) of `SgmParams::default()` (with the given stripe and path
//! counts) on every Middlebury pair in `shared/data/stereo` and the 640x480 crop.

use eval::stereo::{Scene, score};
use std::path::PathBuf;
use stereo::{SgmMatcher, SgmParams};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut params = SgmParams::default();
    if let Some(s) = args.get(1).and_then(|s| s.parse().ok()) {
        params.stripes = s;
    }
    if let Some(p) = args.get(2).and_then(|s| s.parse().ok()) {
        params.paths = p;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/stereo");
    let mut scenes = Vec::new();
    for group in ["middlebury2014_Q", "middlebury2001", "middlebury2003"] {
        let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join(group))
            .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.path()).collect())
            .unwrap_or_default();
        dirs.sort();
        for d in dirs {
            if let Ok(s) = Scene::load(&d) {
                scenes.push((format!("{group}/{}", s.name), s));
            }
        }
    }
    if let Some(ad) = scenes
        .iter()
        .find(|(_, s)| s.name == "Adirondack")
        .map(|(_, s)| s.clone())
        && let Some(mut c) = ad.crop((ad.width - 640) / 2, (ad.height - 480) / 2, 640, 480)
    {
        c.ndisp = 64;
        scenes.push(("640x480 crop".into(), c));
    }
    for (label, s) in &scenes {
        let (l, r) = (s.left.to_gray(), s.right.to_gray());
        let mut m = SgmMatcher::new(s.width, s.height, s.ndisp, params.clone()).expect("matcher");
        let mut d = vec![0f32; s.width * s.height];
        m.compute(&l.data, &r.data, &mut d).expect("compute");
        let sc = score(&d, &s.gt, &s.mask).expect("score");
        println!("{label:<32} bad-2 {:6.2}", sc.bad2);
    }
}
