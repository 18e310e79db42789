//! Running the matcher on evaluation scenes: one timed, scored line per scene, the means over
//! the scenes, and the text table of `regrasp eval stereo`.

use super::scene::{EvalError, Layout, Scene};
use super::score::{Scores, score};
use ::stereo::{SgmMatcher, SgmParams};
use serde::Serialize;
use std::time::Instant;

/// One scene's line of an evaluation report.
#[derive(Debug, Clone, Serialize)]
pub struct SceneReport {
    pub scene: String,
    pub dir: String,
    pub layout: Layout,
    pub width: usize,
    pub height: usize,
    pub ndisp: usize,
    #[serde(flatten)]
    pub scores: Scores,
    /// Median wall time of `SgmMatcher::compute` (ms).
    pub time_ms: f64,
    /// Fastest repetition (ms): less sensitive to other load on the machine.
    pub min_time_ms: f64,
    /// Threads of the rayon pool that ran it.
    pub threads: usize,
}

/// The result of an evaluation over several scenes.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub params: SgmParams,
    pub scenes: Vec<SceneReport>,
    /// Means over the scenes (%).
    pub mean_bad1: f64,
    pub mean_bad2: f64,
    pub mean_density: f64,
}

impl Report {
    /// The report of `scenes`, evaluated with `params`, with the means over them.
    pub fn new(params: SgmParams, scenes: Vec<SceneReport>) -> Report {
        let n = scenes.len().max(1) as f64;
        Report {
            mean_bad1: scenes.iter().map(|s| s.scores.bad1).sum::<f64>() / n,
            mean_bad2: scenes.iter().map(|s| s.scores.bad2).sum::<f64>() / n,
            mean_density: scenes.iter().map(|s| s.scores.density).sum::<f64>() / n,
            params,
            scenes,
        }
    }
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

/// Evaluate one loaded scene with the given parameters on the current rayon pool (`repeat`
/// timed runs, at least one); returns the report line and the disparity map.
pub fn evaluate_scene(
    scene: &Scene,
    ndisp: usize,
    params: &SgmParams,
    repeat: usize,
) -> Result<(SceneReport, Vec<f32>), EvalError> {
    let left = scene.left.to_gray();
    let right = scene.right.to_gray();
    let mut m =
        SgmMatcher::new(scene.width, scene.height, ndisp, params.clone()).map_err(|source| {
            EvalError::Matcher {
                scene: scene.name.clone(),
                source,
            }
        })?;
    let mut disp = vec![0f32; scene.width * scene.height];
    let mut times = Vec::with_capacity(repeat.max(1));
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        m.compute(&left.data, &right.data, &mut disp)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let scores = score(&disp, &scene.gt, &scene.mask)?;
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
