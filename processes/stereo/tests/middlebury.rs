//! Loading and scoring the Middlebury pairs in `../shared/data/stereo` (skipped when absent).
//! The accuracy test runs the full-size matcher and is ignored in debug builds; run it with
//! `cargo test -p stereo --release`.

use std::path::PathBuf;
use stereo::SgmParams;
use stereo::cli::evaluate_scene;
use stereo::eval::{Layout, Scene};

fn data() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/stereo");
    if d.is_dir() {
        Some(d)
    } else {
        println!("skipping: no Middlebury data at {}", d.display());
        None
    }
}

#[test]
fn all_three_layouts_load_with_sane_ground_truth() {
    let Some(d) = data() else { return };
    let cases = [
        (
            "middlebury2014_Q/Teddy",
            Layout::Middlebury2014,
            450,
            375,
            64,
        ),
        (
            "middlebury2014_Q/Adirondack",
            Layout::Middlebury2014,
            718,
            496,
            80,
        ),
        (
            "middlebury2001/Tsukuba",
            Layout::Middlebury2001Truedisp,
            384,
            288,
            16,
        ),
        (
            "middlebury2001/Venus",
            Layout::Middlebury2001Disp,
            434,
            383,
            32,
        ),
        ("middlebury2003/Teddy", Layout::Middlebury2003, 450, 375, 64),
    ];
    for (dir, layout, w, h, ndisp) in cases {
        let p = d.join(dir);
        if !p.is_dir() {
            println!("skipping {dir}: missing");
            continue;
        }
        let s = Scene::load(&p).unwrap();
        assert_eq!(
            (s.layout, s.width, s.height, s.ndisp),
            (layout, w, h, ndisp),
            "{dir}"
        );
        let n = s.mask.iter().filter(|m| **m).count();
        assert!(n > w * h / 2, "{dir}: only {n} scored pixels");
        let max =
            s.gt.iter()
                .filter(|v| v.is_finite())
                .fold(0f32, |a, &b| a.max(b));
        assert!(max > 10.0 && max < ndisp as f32, "{dir}: max GT {max}");
        if layout == Layout::Middlebury2014 {
            let c = s.calib.as_ref().unwrap();
            assert_eq!((c.width, c.height), (w, h));
            assert!(c.baseline_m > 0.05 && c.baseline_m < 0.5);
        }
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "full-size matching: run with --release")]
fn matcher_accuracy_on_middlebury() {
    let Some(d) = data() else { return };
    // bad-2 (%) on non-occluded pixels, invalid counted as bad, with the default parameters;
    // bounds sit a little above what the matcher reaches (OpenCV SGBM_3WAY is far above on the
    // 2014 scenes: see the vs_opencv bench).
    let bounds = [
        ("middlebury2014_Q/Teddy", 6.0),
        ("middlebury2014_Q/Adirondack", 6.0),
        ("middlebury2014_Q/Pipes", 12.5),
        ("middlebury2001/Venus", 2.0),
        ("middlebury2001/Tsukuba", 4.5),
        ("middlebury2003/Teddy", 6.0),
    ];
    for (dir, bound) in bounds {
        let p = d.join(dir);
        if !p.is_dir() {
            continue;
        }
        let s = Scene::load(&p).unwrap();
        let (rep, _) = evaluate_scene(&s, s.ndisp, &SgmParams::default(), 1).unwrap();
        println!(
            "{dir}: bad2 {:.2}% density {:.1}%",
            rep.scores.bad2, rep.scores.density
        );
        assert!(
            rep.scores.bad2 < bound,
            "{dir}: bad-2 {:.2}% >= {bound}%",
            rep.scores.bad2
        );
    }
}
