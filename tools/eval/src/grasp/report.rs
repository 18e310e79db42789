//! Figures over scenes: overall and per object, the status counts, search-space medians and
//! component times beside the budgets; a human table ([`std::fmt::Display`]) and JSON
//! ([`serde::Serialize`]).

use super::score::{SceneScore, TOLERANCE_PX};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;

/// Precision below which isolation counts as having isolated the wrong thing.
pub const WRONG_ISOLATION_PRECISION: f64 = 0.5;

/// The q-quantile (nearest rank) of `v`; NaN when empty.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let rank = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[rank - 1]
}

/// The median (mean of the middle two for an even count); NaN when empty.
pub fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

fn share(k: usize, n: usize) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        k as f64 / n as f64
    }
}

/// Figures of a set of scenes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenes.
    pub scenes: usize,
    /// Scenes with a pair (status ok).
    pub pairs: usize,
    /// Share of scenes whose two selected pixels both have grasp label > 0 (no pair = failure).
    pub both_in_region: f64,
    /// The same within [`TOLERANCE_PX`].
    pub both_in_region_tolerant: f64,
    /// Share of scenes whose predicted class is the object's (no class = wrong).
    pub class_accuracy: f64,
    /// Scenes with a predicted class.
    pub classified: usize,
    /// Share of the classified scenes classified right.
    pub class_accuracy_of_classified: f64,
    /// Hand orientations with an annotation at their point (R_Rini and R_Lini each count).
    pub orientations: usize,
    /// Median hand-orientation error (deg).
    pub orientation_error_median_deg: f64,
    /// 90th percentile (deg).
    pub orientation_error_p90_deg: f64,
    /// Scenes with an isolated object.
    pub isolated: usize,
    /// Median precision of C^G.
    pub precision_median: f64,
    /// Median recall of C^G.
    pub recall_median: f64,
    /// Isolated scenes with precision < [`WRONG_ISOLATION_PRECISION`].
    pub wrong_isolation: usize,
}

impl Summary {
    /// Over `scenes`.
    pub fn of<'a>(scenes: impl IntoIterator<Item = &'a SceneScore>) -> Summary {
        let s: Vec<&SceneScore> = scenes.into_iter().collect();
        let n = s.len();
        let classified = s.iter().filter(|x| x.predicted_class.is_some()).count();
        let right_class = s
            .iter()
            .filter(|x| x.predicted_class.as_deref() == Some(x.class.as_str()))
            .count();
        let errors: Vec<f64> = s
            .iter()
            .flat_map(|x| [&x.right, &x.left])
            .filter_map(|h| h.as_ref()?.orientation_error_deg.map(f64::from))
            .collect();
        let iso: Vec<_> = s.iter().filter_map(|x| x.isolation).collect();
        let precision: Vec<f64> = iso.iter().map(|i| i.precision).collect();
        let recall: Vec<f64> = iso.iter().map(|i| i.recall).collect();
        Summary {
            scenes: n,
            pairs: s.iter().filter(|x| x.right.is_some()).count(),
            both_in_region: share(s.iter().filter(|x| x.both_in_region).count(), n),
            both_in_region_tolerant: share(
                s.iter().filter(|x| x.both_in_region_tolerant).count(),
                n,
            ),
            class_accuracy: share(right_class, n),
            classified,
            class_accuracy_of_classified: share(right_class, classified),
            orientations: errors.len(),
            orientation_error_median_deg: median(&errors),
            orientation_error_p90_deg: quantile(&errors, 0.9),
            isolated: iso.len(),
            precision_median: median(&precision),
            recall_median: median(&recall),
            wrong_isolation: iso
                .iter()
                .filter(|i| i.precision < WRONG_ISOLATION_PRECISION)
                .count(),
        }
    }
}

/// One component's times against the budgets.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComponentRow {
    /// Component (or sum of components).
    pub component: String,
    /// Frames it ran on.
    pub frames: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// The budget (ms), if it has one for this row.
    pub budget_ms: Option<f64>,
    /// The paper's time (ms), if it reports one for this row.
    pub paper_ms: Option<f64>,
}

/// The whole evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraspReport {
    /// The recording.
    pub recording: String,
    /// Overall figures.
    pub overall: Summary,
    /// Per object name (sorted).
    pub per_object: BTreeMap<String, Summary>,
    /// Scenes per perception status.
    pub status: BTreeMap<String, usize>,
    /// Medians of image, crop, region R and good points over the scenes that got that far,
    /// and the paper's.
    pub search_space_median: [f64; 4],
    pub search_space_paper: [usize; 4],
    /// Component times.
    pub times: Vec<ComponentRow>,
    /// Every scene.
    pub scenes: Vec<SceneScore>,
}

/// The paper's search space (image → crop → R → good points).
pub const PAPER_SEARCH_SPACE: [usize; 4] = [307_200, 38_339, 12_429, 0];

impl GraspReport {
    /// Aggregates `scenes`.
    pub fn new(recording: String, scenes: Vec<SceneScore>) -> GraspReport {
        let mut per: BTreeMap<String, Vec<&SceneScore>> = BTreeMap::new();
        let mut status = BTreeMap::new();
        for s in &scenes {
            per.entry(s.object.clone()).or_default().push(s);
            *status.entry(s.status.clone()).or_insert(0) += 1;
        }
        let per_object = per.into_iter().map(|(k, v)| (k, Summary::of(v))).collect();
        let spaces: Vec<[usize; 4]> = scenes.iter().filter_map(|s| s.search_space).collect();
        let search_space_median = std::array::from_fn(|i| {
            median(&spaces.iter().map(|s| s[i] as f64).collect::<Vec<_>>())
        });
        type Get = fn(&super::score::ComponentTimes) -> Option<f64>;
        let rows: [(&str, Get, Option<f64>, Option<f64>); 6] = [
            ("denoising", |t| t.denoising, Some(3.0), Some(42.0)),
            (
                "pixel selection",
                |t| t.pixel_selection,
                Some(8.0),
                Some(130.0),
            ),
            ("classification", |t| t.classification, None, None),
            ("orientation", |t| t.orientation, None, None),
            ("nearest neighbour", |t| t.nearest_neighbour, None, None),
            ("cls + ori + NN", |t| t.synthesis(), Some(2.0), Some(117.0)),
        ];
        let times = rows
            .iter()
            .map(|(name, get, budget, paper)| {
                let v: Vec<f64> = scenes.iter().filter_map(|s| get(&s.times_ms)).collect();
                ComponentRow {
                    component: name.to_string(),
                    frames: v.len(),
                    p50_ms: quantile(&v, 0.5),
                    p99_ms: quantile(&v, 0.99),
                    budget_ms: *budget,
                    paper_ms: *paper,
                }
            })
            .collect();
        GraspReport {
            recording,
            overall: Summary::of(&scenes),
            per_object,
            status,
            search_space_median,
            search_space_paper: PAPER_SEARCH_SPACE,
            times,
            scenes,
        }
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.0}%", 100.0 * v)
    } else {
        "-".into()
    }
}

fn num(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "-".into()
    }
}

impl fmt::Display for GraspReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = &self.overall;
        writeln!(
            f,
            "grasp evaluation of {}: {} scenes, {} with a pair",
            self.recording, o.scenes, o.pairs
        )?;
        writeln!(f)?;
        writeln!(
            f,
            "{:<22} {:>6} {:>6} {:>8} {:>8} {:>7} {:>9} {:>9} {:>6} {:>6} {:>6} {:>5}",
            "object",
            "scenes",
            "pairs",
            "both-in",
            "±2px",
            "class",
            "ori p50",
            "ori p90",
            "n ori",
            "prec",
            "recall",
            "wrong"
        )?;
        let row = |f: &mut fmt::Formatter<'_>, name: &str, s: &Summary| {
            writeln!(
                f,
                "{:<22} {:>6} {:>6} {:>8} {:>8} {:>7} {:>9} {:>9} {:>6} {:>6} {:>6} {:>5}",
                name,
                s.scenes,
                s.pairs,
                pct(s.both_in_region),
                pct(s.both_in_region_tolerant),
                pct(s.class_accuracy),
                num(s.orientation_error_median_deg, 1),
                num(s.orientation_error_p90_deg, 1),
                s.orientations,
                num(s.precision_median, 2),
                num(s.recall_median, 2),
                s.wrong_isolation
            )
        };
        for (name, s) in &self.per_object {
            row(f, name, s)?;
        }
        row(f, "all", o)?;
        writeln!(
            f,
            "  both-in: both selected pixels have grasp label > 0 (no pair counts as a failure); ±2px: within {TOLERANCE_PX} px of one;"
        )?;
        writeln!(
            f,
            "  class: predicted = the object's class (no class = wrong; {} of the classified); ori: deg to the nearest",
            pct(o.class_accuracy_of_classified)
        )?;
        writeln!(
            f,
            "  annotation at the chosen point (R_Rini and R_Lini); prec/recall: medians over {} isolated scenes; wrong: precision < {WRONG_ISOLATION_PRECISION}",
            o.isolated
        )?;
        writeln!(f)?;
        let st: Vec<String> = self
            .status
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        writeln!(f, "status          {}", st.join(", "))?;
        let m = &self.search_space_median;
        let p = &self.search_space_paper;
        writeln!(
            f,
            "search space    median {} px -> {} (crop) -> {} (R) -> {} good points; paper {} -> {} -> {}",
            num(m[0], 0),
            num(m[1], 0),
            num(m[2], 0),
            num(m[3], 0),
            p[0],
            p[1],
            p[2]
        )?;
        writeln!(f)?;
        writeln!(
            f,
            "{:<18} {:>6} {:>9} {:>9} {:>10} {:>9}",
            "component", "frames", "p50 ms", "p99 ms", "budget ms", "paper ms"
        )?;
        for r in &self.times {
            let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v}"));
            let over = match r.budget_ms {
                Some(b) if r.p99_ms > b => "  over budget (p99)",
                _ => "",
            };
            writeln!(
                f,
                "{:<18} {:>6} {:>9} {:>9} {:>10} {:>9}{over}",
                r.component,
                r.frames,
                num(r.p50_ms, 2),
                num(r.p99_ms, 2),
                opt(r.budget_ms),
                opt(r.paper_ms)
            )?;
        }
        Ok(())
    }
}
