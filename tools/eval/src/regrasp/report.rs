//! Success over scenes: overall, per object and direction, failures by stage and by reason; a
//! human table ([`std::fmt::Display`]) and JSON ([`serde::Serialize`]).

use super::run::{RegraspOutcome, Stage};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;

/// The paper's figures (10 scenes per object on the robot).
pub const PAPER_OPTIMIZER_ALONE: f64 = 0.875;
/// End to end, on the robot.
pub const PAPER_END_TO_END: f64 = 0.75;
/// The target.
pub const TARGET: f64 = 0.90;

/// Counts of a group of scenes.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Tally {
    /// Scenes.
    pub scenes: usize,
    /// Regrasps that succeeded (graspable points, feasible, run whole).
    pub successes: usize,
    /// Sequences that ran whole in the simulation, whatever the grasp regions.
    pub sim_successes: usize,
    /// Failures by the stage that failed first.
    pub failures: BTreeMap<&'static str, usize>,
}

impl Tally {
    fn add(&mut self, o: &RegraspOutcome) {
        self.scenes += 1;
        self.successes += o.success as usize;
        self.sim_successes += o.sim_success as usize;
        if let Some((stage, _)) = &o.failure {
            *self.failures.entry(stage.name()).or_default() += 1;
        }
    }

    /// Share of successes (NaN without scenes).
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.scenes as f64
    }

    /// Share of whole simulated runs.
    pub fn sim_rate(&self) -> f64 {
        self.sim_successes as f64 / self.scenes as f64
    }
}

/// The evaluation's report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegraspReport {
    /// Scenes per object and direction.
    pub scenes_per_object: usize,
    /// The recordings the scenes came from.
    pub recordings: Vec<String>,
    /// All scenes.
    pub overall: Tally,
    /// Per object, then direction.
    pub per_object: BTreeMap<String, BTreeMap<&'static str, Tally>>,
    /// Per object, then how it rested on the table (`upright`, `lying`).
    pub per_placement: BTreeMap<String, BTreeMap<&'static str, Tally>>,
    /// Failure reasons (first stage and its words, numbers stripped) and how often.
    pub reasons: Vec<(String, usize)>,
    /// Every scene.
    pub scenes: Vec<RegraspOutcome>,
    /// The grasp points came from the ground truth, not the classifier (an upper bound).
    pub oracle_grasp_points: bool,
}

/// A reason with its figures stripped, so equal causes group: "pair 0: at the grasps fingers
/// and fingers are 0.0123 m apart" and the same with 0.0200 m count as one.
fn reason_key(stage: Stage, why: &str) -> String {
    let mut out = String::with_capacity(why.len());
    let mut in_number = false;
    for ch in why.chars() {
        if ch.is_ascii_digit() || (in_number && (ch == '.' || ch == '-')) {
            if !in_number {
                out.push('#');
            }
            in_number = true;
        } else {
            in_number = false;
            out.push(ch);
        }
    }
    format!("{}: {out}", stage.name())
}

impl RegraspReport {
    /// The report of `scenes`.
    pub fn new(
        scenes_per_object: usize,
        recordings: Vec<String>,
        scenes: Vec<RegraspOutcome>,
    ) -> Self {
        let mut overall = Tally::default();
        let mut per_object: BTreeMap<String, BTreeMap<&'static str, Tally>> = BTreeMap::new();
        let mut per_placement: BTreeMap<String, BTreeMap<&'static str, Tally>> = BTreeMap::new();
        let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
        for o in &scenes {
            overall.add(o);
            per_object
                .entry(o.object.clone())
                .or_default()
                .entry(o.direction)
                .or_default()
                .add(o);
            per_placement
                .entry(o.object.clone())
                .or_default()
                .entry(o.placement)
                .or_default()
                .add(o);
            if let Some((stage, why)) = &o.failure {
                *reasons.entry(reason_key(*stage, why)).or_default() += 1;
            }
        }
        let mut reasons: Vec<(String, usize)> = reasons.into_iter().collect();
        reasons.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        RegraspReport {
            scenes_per_object,
            recordings,
            overall,
            per_object,
            per_placement,
            reasons,
            scenes,
            oracle_grasp_points: false,
        }
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:5.1}%", 100.0 * x)
    } else {
        "    -".into()
    }
}

impl fmt::Display for RegraspReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<4} {:<14} {:<14} {:<16} {:>5} {:>7} {:<6} {:<12} result",
            "#", "object", "direction", "perception", "pairs", "apart", "in", "plan"
        )?;
        for o in &self.scenes {
            let result = match &o.failure {
                None => "handed over".to_string(),
                Some((s, why)) => format!("{}: {why}", s.name()),
            };
            writeln!(
                f,
                "{:<4} {:<14} {:<14} {:<16} {:>5} {:>7} {:<6} {:<12} {result}",
                o.index,
                o.object,
                o.direction,
                o.perception,
                o.pairs,
                o.separation_m
                    .map_or("-".to_string(), |d| format!("{:.0} cm", d * 100.0)),
                if o.both_in_region { "yes" } else { "no" },
                o.plan.as_deref().unwrap_or("-"),
            )?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "{:<14} {:<14} {:>6} {:>8} {:>8} {:>11} {:>6} {:>10}",
            "object",
            "direction",
            "scenes",
            "success",
            "sim run",
            "perception",
            "plan",
            "execution"
        )?;
        let row = |f: &mut fmt::Formatter<'_>, obj: &str, dir: &str, t: &Tally| {
            let k = |s: &str| t.failures.get(s).copied().unwrap_or(0);
            writeln!(
                f,
                "{:<14} {:<14} {:>6} {:>8} {:>8} {:>11} {:>6} {:>10}",
                obj,
                dir,
                t.scenes,
                pct(t.rate()),
                pct(t.sim_rate()),
                k("perception"),
                k("plan"),
                k("execution")
            )
        };
        for (obj, dirs) in &self.per_object {
            for (dir, t) in dirs {
                row(f, obj, dir, t)?;
            }
        }
        row(f, "all", "both", &self.overall)?;
        writeln!(f)?;
        // the same by how the object rested: two hands side by side need room along a part
        writeln!(
            f,
            "{:<14} {:<14} {:>6} {:>8} {:>8} {:>11} {:>6} {:>10}",
            "object", "placement", "", "", "", "", "", ""
        )?;
        for (obj, ps) in &self.per_placement {
            for (p, t) in ps {
                row(f, obj, p, t)?;
            }
        }
        writeln!(f)?;
        if !self.reasons.is_empty() {
            writeln!(f, "failures (first stage that failed):")?;
            for (why, n) in &self.reasons {
                writeln!(f, "  {n:>4}  {why}")?;
            }
            writeln!(f)?;
        }
        if self.oracle_grasp_points {
            writeln!(
                f,
                "grasp points: the ground truth's graspable pixels in place of the classifier's \
                 (--oracle-grasp-points), an upper bound on what perception can give"
            )?;
        }
        writeln!(
            f,
            "success {} over {} scenes (target {}; the paper on the robot: {} with the optimizer alone, {} end to end); \
             {} of the sequences ran whole in the simulation",
            pct(self.overall.rate()).trim(),
            self.overall.scenes,
            pct(TARGET).trim(),
            pct(PAPER_OPTIMIZER_ALONE).trim(),
            pct(PAPER_END_TO_END).trim(),
            pct(self.overall.sim_rate()).trim(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(
        object: &str,
        direction: &'static str,
        failure: Option<(Stage, &str)>,
    ) -> RegraspOutcome {
        RegraspOutcome {
            index: 0,
            object: object.into(),
            placement: "upright",
            direction,
            perception: "ok".into(),
            both_in_region: true,
            pair: Some(0),
            pairs: 1,
            separation_m: Some(0.1),
            plan: Some("Feasible".into()),
            executed: Some(failure.is_none()),
            success: failure.is_none(),
            sim_success: failure.is_none(),
            failure: failure.map(|(s, w)| (s, w.to_string())),
            sequence_s: None,
            perception_ms: 0.0,
            plan_ms: 0.0,
        }
    }

    #[test]
    fn tallies_per_object_direction_and_reason() {
        let r = RegraspReport::new(
            2,
            vec![],
            vec![
                outcome("can", "right-to-left", None),
                outcome(
                    "can",
                    "right-to-left",
                    Some((Stage::Plan, "pair 0: 0.0123 m apart")),
                ),
                outcome(
                    "can",
                    "left-to-right",
                    Some((Stage::Plan, "pair 0: 0.02 m apart")),
                ),
                outcome(
                    "drill",
                    "left-to-right",
                    Some((Stage::Execution, "dropped")),
                ),
            ],
        );
        assert_eq!(r.overall.scenes, 4);
        assert_eq!(r.overall.successes, 1);
        assert_eq!(r.overall.failures.get("plan"), Some(&2));
        assert_eq!(r.per_object["can"]["right-to-left"].successes, 1);
        assert_eq!(r.per_object["can"]["right-to-left"].scenes, 2);
        assert_eq!(r.per_placement["can"]["upright"].scenes, 3);
        assert_eq!(r.per_placement["drill"]["upright"].successes, 0);
        // the two plan failures differ only in their figures: one reason
        assert_eq!(r.reasons[0], ("plan: pair #: # m apart".to_string(), 2));
        assert!(r.to_string().contains("success 25.0% over 4 scenes"));
    }
}
