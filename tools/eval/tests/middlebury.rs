//! Loading and scoring the Middlebury pairs in `../shared/data/stereo` (skipped when absent): the
//! regression of the matcher's accuracy on every scene. The stereo crate is optimised in the
//! test profile (root Cargo.toml), so this runs in plain `cargo test -p eval`.

use eval::stereo::evaluate_scene;
use eval::stereo::{Layout, Scene};
use std::path::PathBuf;
use stereo::SgmParams;

fn data() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/stereo");
    if d.is_dir() {
        Some(d)
    } else {
        println!("SKIP: no Middlebury data at {}", d.display());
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
            println!("SKIP {dir}: missing");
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

/// bad-2 (%) on non-occluded pixels (invalid counted as bad) and density (%) with the default
/// parameters: the bad-2 bound sits a little above what the matcher reaches, the density bound a
/// little below (OpenCV SGBM_3WAY is far above on the 2014 scenes: see the vs_opencv bench).
/// Every scene directory under the data folder needs a row here. Columns: scene, bad-2 bound,
/// density bound; the comment gives what the matcher measured when the bounds were set.
const BOUNDS: [(&str, f64, f64); 9] = [
    ("middlebury2014_Q/Adirondack", 5.5, 97.0), // measured 4.61 % / 98.1 %
    ("middlebury2014_Q/ArtL", 14.0, 92.5),      // measured 13.05 % / 93.7 %
    ("middlebury2014_Q/Jadeplant", 19.0, 86.5), // measured 17.87 % / 88.0 %
    ("middlebury2014_Q/Piano", 15.0, 91.5),     // measured 14.23 % / 92.5 %
    ("middlebury2014_Q/Pipes", 12.0, 93.5),     // measured 10.93 % / 94.6 %
    ("middlebury2014_Q/Teddy", 5.5, 97.0),      // measured 4.67 % / 97.9 %
    ("middlebury2003/Teddy", 6.0, 97.0),        // measured 5.07 % / 97.8 %
    ("middlebury2001/Tsukuba", 4.5, 98.0),      // measured 3.98 % / 98.7 %
    ("middlebury2001/Venus", 2.0, 98.5),        // measured 1.42 % / 99.1 %
];

#[test]
fn matcher_accuracy_on_every_middlebury_scene() {
    let Some(d) = data() else { return };
    let mut found: Vec<String> = Vec::new();
    for group in ["middlebury2014_Q", "middlebury2003", "middlebury2001"] {
        for e in std::fs::read_dir(d.join(group))
            .into_iter()
            .flatten()
            .flatten()
        {
            if e.path().is_dir() {
                found.push(format!("{group}/{}", e.file_name().to_string_lossy()));
            }
        }
    }
    for f in &found {
        assert!(
            BOUNDS.iter().any(|(dir, _, _)| dir == f),
            "{f}: a scene without bounds in this test"
        );
    }
    let mut failures = Vec::new();
    for (dir, max_bad2, min_density) in BOUNDS {
        let p = d.join(dir);
        assert!(p.is_dir(), "{dir}: missing from {}", d.display());
        let s = Scene::load(&p).unwrap();
        let t = std::time::Instant::now();
        let (rep, _) = evaluate_scene(&s, s.ndisp, &SgmParams::default(), 1).unwrap();
        println!(
            "{dir}: bad2 {:.2}% (bound {max_bad2}) density {:.1}% (bound {min_density}), {} disparities, {:.0} ms",
            rep.scores.bad2,
            rep.scores.density,
            s.ndisp,
            t.elapsed().as_secs_f64() * 1e3
        );
        if rep.scores.bad2 >= max_bad2 || rep.scores.density <= min_density {
            failures.push(format!(
                "{dir}: bad-2 {:.2}% (must be < {max_bad2}%), density {:.1}% (must be > {min_density}%)",
                rep.scores.bad2, rep.scores.density
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
