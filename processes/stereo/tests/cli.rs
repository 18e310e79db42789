//! The `regrasp stereo` / `regrasp eval stereo` implementations on generated files.

use clap::Parser;
use std::path::{Path, PathBuf};
use stereo::cli::{EvalArgs, StereoArgs, evaluate, run_stereo};
use stereo::imgio::{Image8, save_png};
use stereo::{pfm, synth};

#[derive(Parser)]
struct StereoCmd {
    #[command(flatten)]
    a: StereoArgs,
}

#[derive(Parser)]
struct EvalCmd {
    #[command(flatten)]
    a: EvalArgs,
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stereo-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn gray(w: usize, h: usize, data: Vec<u8>) -> Image8 {
    Image8 {
        width: w,
        height: h,
        channels: 1,
        data,
    }
}

fn write_pair(dir: &Path) -> synth::SynthPair {
    let p = synth::random_dot_pair(96, 72, 5, 12, (30, 80, 20, 55), 21);
    save_png(&dir.join("L.png"), &gray(p.width, p.height, p.left.clone())).unwrap();
    save_png(
        &dir.join("R.png"),
        &gray(p.width, p.height, p.right.clone()),
    )
    .unwrap();
    p
}

const CALIB: &str = "cam0=[100 0 48; 0 100 36; 0 0 1]\ncam1=[100 0 50; 0 100 36; 0 0 1]\ndoffs=2\nbaseline=120\nwidth=96\nheight=72\nndisp=16\n";

#[test]
fn stereo_writes_a_middlebury_pfm() {
    let dir = tmpdir("pfm");
    let p = write_pair(&dir);
    std::fs::write(dir.join("calib.txt"), CALIB).unwrap();
    let out = dir.join("d.pfm");
    let args = StereoCmd::parse_from([
        "x",
        "--left",
        dir.join("L.png").to_str().unwrap(),
        "--right",
        dir.join("R.png").to_str().unwrap(),
        "--calib",
        dir.join("calib.txt").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    run_stereo(&args.a).unwrap();
    let d = pfm::read(&out).unwrap();
    assert_eq!((d.width, d.height), (96, 72));
    let good = d
        .data
        .iter()
        .zip(&p.gt)
        .zip(&p.nonocc)
        .filter(|((v, g), m)| **m && v.is_finite() && (**v - **g).abs() <= 1.0)
        .count();
    let total = p.nonocc.iter().filter(|m| **m).count();
    assert!(good as f64 > 0.9 * total as f64, "{good} of {total}");
    // raw bytes: little-endian float32, bottom row first, invalid as inf
    let bytes = std::fs::read(&out).unwrap();
    assert!(bytes.starts_with(b"Pf\n96 72\n-1.0\n"));
    assert!(
        !bytes[14..]
            .chunks_exact(4)
            .any(|c| f32::from_le_bytes(c.try_into().unwrap()).is_nan())
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn stereo_reports_bad_input_clearly() {
    let dir = tmpdir("bad");
    write_pair(&dir);
    save_png(&dir.join("small.png"), &gray(90, 72, vec![7; 90 * 72])).unwrap();
    std::fs::write(dir.join("broken.png"), b"not a png at all").unwrap();
    std::fs::write(
        dir.join("unrect.txt"),
        CALIB.replace("0 100 36; 0 0 1]\ndoffs", "0 100 39; 0 0 1]\ndoffs"),
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let mut v = vec![
            "x".to_string(),
            "-o".into(),
            dir.join("o.pfm").display().to_string(),
        ];
        v.extend(extra.iter().map(|s| s.to_string()));
        format!("{:#}", run_stereo(&StereoCmd::parse_from(v).a).unwrap_err())
    };
    let l = dir.join("L.png").display().to_string();
    let r = dir.join("R.png").display().to_string();
    let small = dir.join("small.png").display().to_string();
    let broken = dir.join("broken.png").display().to_string();
    let unrect = dir.join("unrect.txt").display().to_string();
    let e = run(&["--left", &l, "--right", &small, "-d", "16"]);
    assert!(e.contains("96x72") && e.contains("90x72"), "{e}");
    let e = run(&["--left", &l, "--right", &broken, "-d", "16"]);
    assert!(e.contains("broken.png"), "{e}");
    let e = run(&["--left", &l, "--right", &r, "--calib", &unrect]);
    assert!(e.contains("not rectified") && e.contains("cy"), "{e}");
    let e = run(&["--left", &l, "--right", &r, "-d", "0"]);
    assert!(e.contains("number of disparities 0"), "{e}");
    let e = run(&["--left", &l, "--right", &r, "-d", "500"]);
    assert!(e.contains("number of disparities 500"), "{e}");
    let e = run(&["--left", &l, "--right", &r]);
    assert!(e.contains("--disparities"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_scores_a_2014_layout_scene() {
    let dir = tmpdir("eval");
    let scene = dir.join("Dots");
    std::fs::create_dir_all(&scene).unwrap();
    let p = synth::random_dot_pair(96, 72, 5, 12, (30, 80, 20, 55), 4);
    save_png(&scene.join("im0.png"), &gray(96, 72, p.left.clone())).unwrap();
    save_png(&scene.join("im1.png"), &gray(96, 72, p.right.clone())).unwrap();
    pfm::write(&scene.join("disp0GT.pfm"), 96, 72, &p.gt).unwrap();
    let mask: Vec<u8> = p
        .nonocc
        .iter()
        .map(|&m| if m { 255 } else { 128 })
        .collect();
    save_png(&scene.join("mask0nocc.png"), &gray(96, 72, mask)).unwrap();
    std::fs::write(scene.join("calib.txt"), CALIB).unwrap();
    let args = EvalCmd::parse_from(["x", scene.to_str().unwrap(), "--json", "--repeat", "1"]);
    let r = evaluate(&args.a).unwrap();
    assert_eq!(r.scenes.len(), 1);
    let s = &r.scenes[0];
    assert_eq!(
        (s.scene.as_str(), s.width, s.height, s.ndisp),
        ("Dots", 96, 72, 16)
    );
    assert!(s.scores.bad2 < 10.0 && s.scores.density > 90.0, "{s:?}");
    let json = serde_json::to_value(&r).unwrap();
    assert!(json["scenes"][0]["bad2"].is_number());
    // an unknown directory is an error naming it
    let e =
        evaluate(&EvalCmd::parse_from(["x", dir.join("nothing").to_str().unwrap()]).a).unwrap_err();
    assert!(format!("{e:#}").contains("nothing"), "{e:#}");
    std::fs::remove_dir_all(&dir).ok();
}
