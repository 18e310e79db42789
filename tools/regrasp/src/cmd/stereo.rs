//! `regrasp stereo` and `regrasp eval stereo`: clap argument structs and their implementations,
//! ready to be mounted as subcommands (`#[command(flatten)]` or as a variant's payload). The
//! matcher is the stereo stage's; scenes, scores and pictures come from `eval::stereo`, PFM and
//! calib.txt from `recording::middlebury`.

use anyhow::{Context, bail};
use eval::stereo::{Report, Scene, evaluate_scene, format_report, imgio, viz};
use recording::middlebury::{Calib, pfm};
use std::path::PathBuf;
use std::time::Instant;
use stereo::{SgmMatcher, SgmParams};

/// Matcher parameters on the command line (defaults = [`SgmParams::default`]).
#[derive(Debug, Clone, clap::Args)]
pub struct SgmArgs {
    /// Penalty for a 1-pixel disparity change between neighbours (census cost units, 0..62).
    #[arg(long, default_value_t = SgmParams::default().p1)]
    pub p1: u16,
    /// Penalty for larger disparity changes.
    #[arg(long, default_value_t = SgmParams::default().p2)]
    pub p2: u16,
    /// Adaptive P2: penalty max(p1, p2·α/(α+ΔI)) across intensity steps ΔI (0 = constant).
    #[arg(long, default_value_t = SgmParams::default().p2_alpha)]
    pub p2_alpha: u16,
    /// Uniqueness margin in percent (0..=99).
    #[arg(long, default_value_t = SgmParams::default().uniqueness_ratio)]
    pub uniqueness: u32,
    /// Left–right check tolerance in pixels; negative disables the check.
    #[arg(long, default_value_t = 2, allow_hyphen_values = true)]
    pub lr_max_diff: i32,
    /// Speckle filter: regions smaller than this many pixels are removed (0 = off).
    #[arg(long, default_value_t = SgmParams::default().speckle_window)]
    pub speckle_window: usize,
    /// Speckle filter: largest disparity step inside one region (pixels).
    #[arg(long, default_value_t = SgmParams::default().speckle_range)]
    pub speckle_range: f32,
    /// Disable sub-pixel refinement.
    #[arg(long)]
    pub no_subpixel: bool,
    /// Smooth the census centre pixels with a [1 2 1] kernel.
    #[arg(long)]
    pub smooth: bool,
    /// Aggregation paths: 5, or 4 (drops the top-right diagonal).
    #[arg(long, default_value_t = SgmParams::default().paths)]
    pub paths: u8,
    /// Clip of the Sobel-x gradients whose truncated difference is added to the census cost (0 = census only).
    #[arg(long, default_value_t = SgmParams::default().grad_cap)]
    pub grad_cap: u8,
    /// Keep disparities inside saturated / black plateaus of the left image.
    #[arg(long)]
    pub keep_saturated: bool,
    /// Disable the 3x3 median filter.
    #[arg(long)]
    pub no_median: bool,
    /// Horizontal stripes processed in parallel (fixed, so results do not depend on threads).
    #[arg(long, default_value_t = SgmParams::default().stripes)]
    pub stripes: usize,
    /// Rows of path warm-up above each stripe.
    #[arg(long, default_value_t = SgmParams::default().stripe_overlap)]
    pub stripe_overlap: usize,
    /// Worker threads (default: rayon's default, one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl Default for SgmArgs {
    fn default() -> Self {
        let p = SgmParams::default();
        Self {
            p1: p.p1,
            p2: p.p2,
            p2_alpha: p.p2_alpha,
            uniqueness: p.uniqueness_ratio,
            lr_max_diff: p.lr_max_diff.map_or(-1, |v| v as i32),
            speckle_window: p.speckle_window,
            speckle_range: p.speckle_range,
            no_subpixel: !p.subpixel,
            no_median: !p.median,
            keep_saturated: !p.mask_saturated,
            smooth: p.smooth,
            grad_cap: p.grad_cap,
            paths: p.paths,
            stripes: p.stripes,
            stripe_overlap: p.stripe_overlap,
            threads: None,
        }
    }
}

impl SgmArgs {
    /// The matcher parameters these arguments select.
    pub fn params(&self) -> SgmParams {
        SgmParams {
            p1: self.p1,
            p2: self.p2,
            p2_alpha: self.p2_alpha,
            uniqueness_ratio: self.uniqueness,
            lr_max_diff: u32::try_from(self.lr_max_diff).ok(),
            speckle_window: self.speckle_window,
            speckle_range: self.speckle_range,
            subpixel: !self.no_subpixel,
            median: !self.no_median,
            mask_saturated: !self.keep_saturated,
            smooth: self.smooth,
            grad_cap: self.grad_cap,
            paths: self.paths,
            stripes: self.stripes,
            stripe_overlap: self.stripe_overlap,
        }
    }

    /// A rayon pool with the requested thread count.
    pub fn pool(&self) -> anyhow::Result<rayon::ThreadPool> {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(n) = self.threads {
            if n == 0 {
                bail!("--threads must be at least 1");
            }
            b = b.num_threads(n);
        }
        b.build().context("cannot start the worker threads")
    }
}

/// `regrasp stereo`: left disparity of a rectified pair, written as a Middlebury PFM.
#[derive(Debug, Clone, clap::Args)]
pub struct StereoArgs {
    /// Left image (PNG/PGM/PPM).
    #[arg(long)]
    pub left: PathBuf,
    /// Right image (PNG/PGM/PPM), same size, rectified.
    #[arg(long)]
    pub right: PathBuf,
    /// Middlebury calib.txt: checks rectification and size, gives the default disparity range.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Number of disparities searched (0..N); defaults to the calib's ndisp.
    #[arg(long, short = 'd')]
    pub disparities: Option<usize>,
    /// Output PFM (little-endian float32, bottom row first, inf = invalid).
    #[arg(long, short = 'o')]
    pub output: PathBuf,
    /// Also write a colour-mapped picture of the disparity (black = invalid).
    #[arg(long)]
    pub png: Option<PathBuf>,
    #[command(flatten)]
    pub sgm: SgmArgs,
}

/// What [`run_stereo_report`] measured.
#[derive(Debug, Clone)]
pub struct StereoRun {
    pub width: usize,
    pub height: usize,
    pub ndisp: usize,
    pub density: f64,
    pub time_ms: f64,
}

/// Run `regrasp stereo` and return what it measured.
pub fn run_stereo_report(args: &StereoArgs) -> anyhow::Result<StereoRun> {
    let calib = match &args.calib {
        Some(p) => {
            Some(Calib::load(p).with_context(|| format!("reading calibration {}", p.display()))?)
        }
        None => None,
    };
    let left = imgio::load_gray(&args.left)?;
    let right = imgio::load_gray(&args.right)?;
    if (left.width, left.height) != (right.width, right.height) {
        bail!(
            "left image {} is {}x{} but right image {} is {}x{}",
            args.left.display(),
            left.width,
            left.height,
            args.right.display(),
            right.width,
            right.height
        );
    }
    if let Some(c) = &calib
        && (c.width, c.height) != (left.width, left.height)
    {
        bail!(
            "images are {}x{} but the calibration is for {}x{}",
            left.width,
            left.height,
            c.width,
            c.height
        );
    }
    let ndisp = match (args.disparities, &calib) {
        (Some(n), _) => n,
        (None, Some(c)) => c.ndisp,
        (None, None) => bail!("--disparities is required when no --calib is given"),
    };
    let pool = args.sgm.pool()?;
    let mut m = SgmMatcher::new(left.width, left.height, ndisp, args.sgm.params())?;
    let mut disp = vec![0f32; left.width * left.height];
    let t = Instant::now();
    pool.install(|| m.compute(&left.data, &right.data, &mut disp))?;
    let time_ms = t.elapsed().as_secs_f64() * 1e3;
    pfm::write(&args.output, left.width, left.height, &disp)?;
    if let Some(png) = &args.png {
        imgio::save_png(
            png,
            &viz::disparity_image(&disp, left.width, left.height, ndisp as f32),
        )?;
    }
    let valid = disp.iter().filter(|d| d.is_finite()).count();
    Ok(StereoRun {
        width: left.width,
        height: left.height,
        ndisp,
        density: 100.0 * valid as f64 / disp.len() as f64,
        time_ms,
    })
}

/// Run `regrasp stereo`; prints one summary line to stderr.
pub fn run_stereo(args: &StereoArgs) -> anyhow::Result<()> {
    let r = run_stereo_report(args)?;
    eprintln!(
        "{}: {}x{}, {} disparities, density {:.1}%, {:.1} ms",
        args.output.display(),
        r.width,
        r.height,
        r.ndisp,
        r.density,
        r.time_ms
    );
    Ok(())
}

/// `regrasp eval stereo`: score the matcher on Middlebury scene directories.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// Scene directories (Middlebury 2014 `im0.png`/`disp0GT.pfm`/`mask0nocc.png`, 2001 or 2003 layouts).
    #[arg(num_args = 0..)]
    pub scenes: Vec<PathBuf>,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Override the disparity range of every scene.
    #[arg(long, short = 'd')]
    pub disparities: Option<usize>,
    /// Timed repetitions per scene (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Also write each scene's disparity as `<dir>/<scene>.pfm`, and `<dir>/<scene>.png`: ours |
    /// ground truth | errors (white within 2 px, red beyond or invalid, grey not scored).
    #[arg(long)]
    pub save_dir: Option<PathBuf>,
    #[command(flatten)]
    pub sgm: SgmArgs,
}

/// Evaluate the scene directories of `args` and then already loaded scenes (e.g. generated
/// ones), without printing.
pub fn evaluate_with(args: &EvalArgs, loaded: Vec<Scene>) -> anyhow::Result<Report> {
    anyhow::ensure!(
        !args.scenes.is_empty() || !loaded.is_empty(),
        "no scenes: give scene directories (or generated scenes)"
    );
    let params = args.sgm.params();
    params.validate()?;
    let pool = args.sgm.pool()?;
    if let Some(d) = &args.save_dir {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let from_dirs = args
        .scenes
        .iter()
        .map(|dir| Scene::load(dir).with_context(|| format!("loading scene {}", dir.display())));
    let mut scenes = Vec::new();
    for scene in from_dirs.chain(loaded.into_iter().map(Ok)) {
        let scene = scene?;
        let ndisp = args.disparities.unwrap_or(scene.ndisp);
        let (rep, disp) = pool.install(|| evaluate_scene(&scene, ndisp, &params, args.repeat))?;
        if let Some(d) = &args.save_dir {
            pfm::write(
                &d.join(format!("{}.pfm", scene.name)),
                scene.width,
                scene.height,
                &disp,
            )?;
            let panel = viz::scene_panel(
                &disp,
                &scene.gt,
                &scene.mask,
                scene.width,
                scene.height,
                ndisp as f32,
            );
            imgio::save_png(&d.join(format!("{}.png", scene.name)), &panel)?;
        }
        scenes.push(rep);
    }
    Ok(Report::new(params, scenes))
}

/// Run `regrasp eval stereo` on the scene directories of `args` and then on already loaded
/// scenes: evaluate, print the table (or JSON with `--json`) to stdout, and return the report.
pub fn run_eval_with(args: &EvalArgs, loaded: Vec<Scene>) -> anyhow::Result<Report> {
    let r = evaluate_with(args, loaded)?;
    if args.json {
        super::common::print_json(&r)?;
    } else {
        print!("{}", format_report(&r));
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    //! The `regrasp stereo` / `regrasp eval stereo` implementations on generated files.

    use super::*;
    use clap::Parser;
    use eval::stereo::imgio::{Image8, save_png};
    use std::path::{Path, PathBuf};
    use stereo::synth;

    fn evaluate(args: &EvalArgs) -> anyhow::Result<Report> {
        evaluate_with(args, Vec::new())
    }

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
        let e = evaluate(&EvalCmd::parse_from(["x", dir.join("nothing").to_str().unwrap()]).a)
            .unwrap_err();
        assert!(format!("{e:#}").contains("nothing"), "{e:#}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
