//! The demo's per-scene table: for each replayed frame, the object perception saw, its grasp
//! pair, and what the planner made of it (the handover, or why there is none), with the
//! frame's latency from capture to plan. Collected on a thread of its own while the monitor
//! runs.

use anyhow::Result;
use iceoryx2::prelude::*;
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver};
use serde::Serialize;
use shared_types::clock::monotonic_ns;
use shared_types::topic::Meta as _;
use shared_types::{
    FailureKind, GraspHypothesis, HandoverPlan, PlanFailureReason, ServiceNames, TopicKind,
};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// One scene (frame) of the demo.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SceneRow {
    pub seq: u64,
    /// The class perception gave the object (`-` before a hypothesis arrived).
    pub object: String,
    /// Perception's status (`ok`: a grasp pair was found).
    pub perception: String,
    /// The planned pair's pixels (right hand, left hand) in the left image: the paper's pair
    /// until a feasible plan says which pair it took.
    pub pixels: Option<[[u32; 2]; 2]>,
    /// Which of the hypothesis's pairs the plan is for (0: the paper's).
    pub pair: Option<usize>,
    /// Every pair's pixels, the paper's first.
    #[serde(skip)]
    pub pairs: Vec<[[u32; 2]; 2]>,
    /// The planner's status.
    pub plan: String,
    /// Why the plan is not feasible (empty when it is).
    pub reason: String,
    /// The giver's hand at the handover, torso frame (m).
    pub handover_m: Option<[f64; 3]>,
    /// Capture to the plan's arrival here (ms).
    pub latency_ms: Option<f64>,
    /// The scene's regrasp performed in the simulation (`demo_regrasp`): `done`, or the
    /// stage that failed; absent without ground truth.
    pub regrasp: Option<String>,
    /// Why the simulated regrasp failed (empty when it was done).
    pub regrasp_reason: String,
}

/// Attaches to each row the simulated regrasp of its frame (`outcomes` by frame index; seq 1
/// is frame 0, and a looped replay comes round to frame 0 again).
pub fn attach_regrasps(rows: &mut [SceneRow], outcomes: &[eval::regrasp::RegraspOutcome]) {
    if outcomes.is_empty() {
        return;
    }
    for r in rows {
        let k = (r.seq.saturating_sub(1) % outcomes.len() as u64) as usize;
        let o = &outcomes[k];
        r.regrasp = Some(super::demo_regrasp::outcome_text(o));
        r.regrasp_reason = o
            .failure
            .as_ref()
            .map_or(String::new(), |(_, why)| why.clone());
    }
}

/// A short text of a plan's failure.
fn reason_text(f: &PlanFailureReason) -> String {
    match f.kind() {
        Ok(FailureKind::None) => String::new(),
        Ok(kind) => {
            let mut s = kind.name().to_string();
            let bodies: Vec<String> = f
                .bodies
                .iter()
                .map(|b| b.name().to_string())
                .filter(|n| !n.is_empty())
                .collect();
            if !bodies.is_empty() {
                s.push_str(&format!(" ({})", bodies.join(" / ")));
            }
            s
        }
        Err(e) => format!("{e}"),
    }
}

pub struct SceneCollector {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Result<Vec<SceneRow>>>,
}

impl SceneCollector {
    /// Subscribes to the config's grasp-hypothesis and plan services; `classes` names the
    /// perception model's class indices.
    pub fn start(
        cfg: &PipelineConfig,
        names: &ServiceNames,
        classes: Vec<String>,
    ) -> Result<SceneCollector> {
        let one = |kind: TopicKind| -> Result<String> {
            cfg.services_of(kind)
                .first()
                .map(|s| s.to_string())
                .ok_or_else(|| anyhow::anyhow!("no {} service in the config", kind.type_name()))
        };
        let (hyp_service, plan_service) = (
            one(TopicKind::GraspHypothesis)?,
            one(TopicKind::HandoverPlan)?,
        );
        let (cfg, names) = (cfg.clone(), names.clone());
        let stop = Arc::new(AtomicBool::new(false));
        let stopping = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || -> Result<Vec<SceneRow>> {
            let node = NodeBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<Ipc>()
                .map_err(|e| anyhow::anyhow!("node: {e:?}"))?;
            let hyps: Receiver<GraspHypothesis> =
                Receiver::open(&node, &cfg, &names, &hyp_service)?;
            let plans: Receiver<HandoverPlan> = Receiver::open(&node, &cfg, &names, &plan_service)?;
            let _ = ready_tx.send(());
            let mut rows: BTreeMap<u64, SceneRow> = BTreeMap::new();
            let blank = |seq| SceneRow {
                seq,
                object: "-".into(),
                perception: "-".into(),
                plan: "-".into(),
                ..Default::default()
            };
            while !stopping.load(Ordering::Relaxed) {
                let mut idle = true;
                while let Some(s) = hyps.receive()? {
                    idle = false;
                    let m = s.user_header();
                    let seq = m.header().seq;
                    let r = rows.entry(seq).or_insert_with(|| blank(seq));
                    r.object = classes
                        .get(m.object_class as usize)
                        .cloned()
                        .unwrap_or_else(|| "unknown".into());
                    r.perception = m.status().map_or("unknown", |s| s.name()).to_string();
                    r.pairs = s
                        .payload()
                        .iter()
                        .map(|p| [p.right.pixel, p.left.pixel])
                        .collect();
                }
                while let Some(s) = plans.receive()? {
                    idle = false;
                    let m = s.user_header();
                    let seq = m.header().seq;
                    let r = rows.entry(seq).or_insert_with(|| blank(seq));
                    r.plan = m
                        .status()
                        .map_or_else(|e| format!("{e}"), |st| format!("{st:?}"));
                    r.reason = reason_text(&m.failure);
                    r.pair = m.pair();
                    r.handover_m = s
                        .payload()
                        .first()
                        .filter(|_| r.reason.is_empty())
                        .map(|b| b.giver_hand_pose.translation);
                    r.latency_ms =
                        Some(monotonic_ns().saturating_sub(m.header().capture_ns) as f64 / 1e6);
                }
                if idle {
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            // the planned pair's pixels, once both messages are in (the paper's pair
            // without a feasible plan)
            for r in rows.values_mut() {
                r.pixels = r.pair.map_or(r.pairs.first(), |k| r.pairs.get(k)).copied();
            }
            Ok(rows.into_values().collect())
        });
        // Subscribed before the first frame goes out, so no scene is missed.
        let _ = ready_rx.recv_timeout(Duration::from_secs(10));
        Ok(SceneCollector { stop, handle })
    }

    pub fn finish(self) -> Result<Vec<SceneRow>> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .join()
            .map_err(|_| anyhow::anyhow!("the scene collector panicked"))?
    }
}

/// The per-scene table, one line a scene.
pub fn render(rows: &[SceneRow]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>5} {:<14} {:<16} {:<27} {:<13} {:<24} {:>9}  {:<20} why not",
        "scene",
        "object",
        "perception",
        "grasp pixels (R, L) [alt]",
        "plan",
        "handover (m, torso)",
        "latency",
        "regrasp (simulated)"
    );
    for r in rows {
        // an alternative pair (not the paper's) is marked with its index
        let alt = r
            .pair
            .filter(|k| *k > 0)
            .map_or(String::new(), |k| format!(" [{k}]"));
        let px = r.pixels.map_or("-".into(), |[a, b]| {
            format!("({},{}) ({},{}){alt}", a[0], a[1], b[0], b[1])
        });
        let at = r.handover_m.map_or("-".into(), |t| {
            format!("{:+.2} {:+.2} {:+.2}", t[0], t[1], t[2])
        });
        let lat = r.latency_ms.map_or("-".into(), |l| format!("{l:.1}ms"));
        let done = r.regrasp.as_deref().unwrap_or("-");
        // the plan's own reason first; a feasible plan that failed later, the regrasp's
        let why = if r.reason.is_empty() {
            &r.regrasp_reason
        } else {
            &r.reason
        };
        let _ = writeln!(
            s,
            "{:>5} {:<14} {:<16} {:<27} {:<13} {:<24} {:>9}  {:<20} {}",
            r.seq, r.object, r.perception, px, r.plan, at, lat, done, why
        );
    }
    let feasible = rows.iter().filter(|r| r.plan == "Feasible").count();
    let _ = writeln!(
        s,
        "{feasible} of {} scene(s) have a feasible handover",
        rows.len()
    );
    let simulated: Vec<&str> = rows.iter().filter_map(|r| r.regrasp.as_deref()).collect();
    if !simulated.is_empty() {
        let done = simulated.iter().filter(|d| **d == "done").count();
        let _ = writeln!(
            s,
            "{done} of {} scene(s) regrasped in the simulation (the object handed over and set \
             down; `regrasp eval regrasp` for the success rate over more scenes)",
            simulated.len()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_shows_the_planned_pair_and_marks_an_alternative() {
        let row = |pair| SceneRow {
            seq: 4,
            object: "can".into(),
            perception: "ok".into(),
            pixels: Some([[10, 20], [30, 40]]),
            pair,
            plan: "Feasible".into(),
            ..Default::default()
        };
        let paper = render(&[row(Some(0))]);
        assert!(paper.contains("(10,20) (30,40) "), "{paper}");
        assert!(!paper.contains("[0]"), "{paper}");
        let alt = render(&[row(Some(3))]);
        assert!(alt.contains("(10,20) (30,40) [3]"), "{alt}");
        // a simulated regrasp: its outcome, and why it failed where the plan was feasible
        let mut failed = row(Some(0));
        failed.regrasp = Some("failed: execution".into());
        failed.regrasp_reason = "collision at 9.80 s".into();
        let t = render(&[
            failed,
            SceneRow {
                regrasp: Some("done".into()),
                ..row(None)
            },
        ]);
        assert!(
            t.contains("failed: execution    collision at 9.80 s"),
            "{t}"
        );
        assert!(
            t.contains("1 of 2 scene(s) regrasped in the simulation"),
            "{t}"
        );
    }
}
