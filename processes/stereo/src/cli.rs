//! `regrasp stereo` and `regrasp eval stereo`: clap argument structs and their implementations,
//! ready to be mounted as subcommands (`#[command(flatten)]` or as a variant's payload).

use crate::calib::Calib;
use crate::eval::{self, Scene, SceneReport};
use crate::imgio;
use crate::matcher::{SgmMatcher, SgmParams};
use crate::pfm;
use anyhow::{Context, bail};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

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
#[derive(Debug, Clone, Serialize)]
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
            &crate::viz::disparity_image(&disp, left.width, left.height, ndisp as f32),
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

/// The result of `regrasp eval stereo`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub params: SgmParams,
    pub scenes: Vec<SceneReport>,
    /// Means over the scenes (%).
    pub mean_bad1: f64,
    pub mean_bad2: f64,
    pub mean_density: f64,
}

/// Median of a slice (sorted in place); NaN for an empty slice.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Evaluate one loaded scene with the given parameters on the current rayon pool; returns the
/// report line and the disparity map.
pub fn evaluate_scene(
    scene: &Scene,
    ndisp: usize,
    params: &SgmParams,
    repeat: usize,
) -> anyhow::Result<(SceneReport, Vec<f32>)> {
    let left = scene.left.to_gray();
    let right = scene.right.to_gray();
    let mut m = SgmMatcher::new(scene.width, scene.height, ndisp, params.clone())
        .with_context(|| format!("scene {}", scene.name))?;
    let mut disp = vec![0f32; scene.width * scene.height];
    let mut times = Vec::with_capacity(repeat.max(1));
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        m.compute(&left.data, &right.data, &mut disp)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let scores = eval::score(&disp, &scene.gt, &scene.mask)?;
    Ok((
        SceneReport {
            scene: scene.name.clone(),
            dir: scene.dir.display().to_string(),
            layout: scene.layout,
            width: scene.width,
            height: scene.height,
            ndisp,
            scores,
            time_ms: median(&mut times),
            min_time_ms: times.iter().copied().fold(f64::INFINITY, f64::min),
            threads: rayon::current_num_threads(),
        },
        disp,
    ))
}

/// Evaluate without printing.
pub fn evaluate(args: &EvalArgs) -> anyhow::Result<Report> {
    evaluate_with(args, Vec::new())
}

/// [`evaluate`] on the scene directories of `args` and then on already loaded scenes (e.g.
/// generated ones).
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
            let panel = crate::viz::scene_panel(
                &disp,
                &scene.gt,
                &scene.mask,
                scene.width,
                scene.height,
                ndisp as f32,
            );
            crate::imgio::save_png(&d.join(format!("{}.png", scene.name)), &panel)?;
        }
        scenes.push(rep);
    }
    let n = scenes.len().max(1) as f64;
    Ok(Report {
        mean_bad1: scenes.iter().map(|s| s.scores.bad1).sum::<f64>() / n,
        mean_bad2: scenes.iter().map(|s| s.scores.bad2).sum::<f64>() / n,
        mean_density: scenes.iter().map(|s| s.scores.density).sum::<f64>() / n,
        params,
        scenes,
    })
}

/// Render a report as a text table.
pub fn format_report(r: &Report) -> String {
    let mut s = format!(
        "{:<16} {:>9} {:>5} {:>7} {:>7} {:>7} {:>8} {:>9} {:>9}\n",
        "scene", "size", "ndisp", "bad1%", "bad2%", "mae px", "dens%", "median ms", "min ms"
    );
    for sc in &r.scenes {
        s += &format!(
            "{:<16} {:>9} {:>5} {:>7.2} {:>7.2} {:>7.3} {:>8.1} {:>9.2} {:>9.2}\n",
            sc.scene,
            format!("{}x{}", sc.width, sc.height),
            sc.ndisp,
            sc.scores.bad1,
            sc.scores.bad2,
            sc.scores.mae_px,
            sc.scores.density,
            sc.time_ms,
            sc.min_time_ms
        );
    }
    s += &format!(
        "{:<16} {:>9} {:>5} {:>7.2} {:>7.2} {:>7} {:>8.1}\n",
        "mean", "", "", r.mean_bad1, r.mean_bad2, "", r.mean_density
    );
    s
}

/// Run `regrasp eval stereo`: evaluate, print the table (or JSON with `--json`) to stdout, and
/// return the report.
pub fn run_eval(args: &EvalArgs) -> anyhow::Result<Report> {
    run_eval_with(args, Vec::new())
}

/// [`run_eval`] with already loaded scenes after the directories.
pub fn run_eval_with(args: &EvalArgs, loaded: Vec<Scene>) -> anyhow::Result<Report> {
    let r = evaluate_with(args, loaded)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print!("{}", format_report(&r));
    }
    Ok(r)
}
