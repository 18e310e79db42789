//! JSON views of the small messages, for recordings and `--json` output.

use serde_json::{Value, json};
use shared_types::*;

pub fn header(h: &Header) -> Value {
    let stamps: serde_json::Map<String, Value> = Component::ALL
        .iter()
        .filter(|c| h.stamp(**c).is_set())
        .map(|c| {
            let s = h.stamp(*c);
            (
                c.name().to_string(),
                json!({"start_ns": s.start_ns, "end_ns": s.end_ns}),
            )
        })
        .collect();
    let links: Vec<Value> = h
        .link_stamps()
        .map(|s| json!({"start_ns": s.start_ns, "end_ns": s.end_ns}))
        .collect();
    json!({"seq": h.seq, "capture_ns": h.capture_ns, "recorded_ns": h.recorded_unix_ns, "publish_ns": h.publish_ns, "stamps": stamps, "links": links})
}

fn pose(p: &Pose) -> Value {
    json!({"rotation": p.rotation, "translation": p.translation})
}

fn hand(g: &HandGrasp) -> Value {
    json!({"pose": pose(&g.pose), "probability": g.probability, "pixel": g.pixel, "roll_symmetry": g.roll_symmetry})
}

pub fn grasps(m: &GraspHypothesisMeta, pairs: &[GraspPair]) -> Value {
    json!({
        "header": header(&m.header),
        "object_class": m.object_class,
        "direction": m.direction,
        "object_half_extents": m.object_half_extents,
        "object_pose": pose(&m.object_pose),
        "status": m.status().map(|s| s.name()).unwrap_or("unknown"),
        "object_points": m.object_points,
        "search_space": m.search_space,
        "pairs": pairs.iter().map(|p| json!({"right": hand(&p.right), "left": hand(&p.left), "score": p.score})).collect::<Vec<_>>(),
    })
}

/// Why a plan is infeasible; `null` when it is feasible.
pub fn failure(f: &PlanFailureReason) -> Value {
    let kind = f.kind();
    if kind == Ok(FailureKind::None) {
        return Value::Null;
    }
    let reach = |r: &ReachFailure| json!({"code": r.code().map(|c| c.name()).unwrap_or("unknown"), "joint": r.joint, "values": r.values});
    let body = |b: &CollisionBody| json!({"kind": b.kind().map(|k| k.name()).unwrap_or("unknown"), "arm": b.arm, "index": b.index, "name": b.name()});
    json!({
        "kind": kind.map(|k| k.name()).unwrap_or("unknown"),
        "role": f.role().map(|r| r.name()).unwrap_or("unknown"),
        "pair": f.pair(),
        "values": f.values,
        "reach": {"giver": reach(&f.reach[0]), "taker": reach(&f.reach[1])},
        "bodies": [body(&f.bodies[0]), body(&f.bodies[1])],
    })
}

pub fn plan(m: &HandoverPlanMeta, bodies: &[HandoverPlanBody]) -> Value {
    json!({
        "header": header(&m.header),
        "status": m.status,
        "direction": m.direction,
        "evaluations": m.evaluations,
        "pair": m.pair(),
        "failure": failure(&m.failure),
        "plans": bodies.iter().map(|b| json!({
            "q_giver_initial": b.q_giver_initial, "q_giver_optimal": b.q_giver_optimal,
            "q_taker_start": b.q_taker_start, "q_taker_optimal": b.q_taker_optimal,
            "giver_hand_pose": pose(&b.giver_hand_pose), "cost": b.cost, "move_time_s": b.move_time_s,
        })).collect::<Vec<_>>(),
    })
}

pub fn command(m: &ArmCommandMeta, wps: &[JointWaypoint]) -> Value {
    json!({
        "header": header(&m.header),
        "arm": m.arm,
        "step": m.step,
        "waypoints": wps.iter().map(|w| json!({"time_s": w.time_s, "q": w.q, "qd": w.qd, "hand_close": w.hand_close})).collect::<Vec<_>>(),
    })
}

pub fn joint_state(m: &JointStateMeta, arms: &[ArmJointState]) -> Value {
    json!({
        "header": header(&m.header),
        "arms": arms.iter().map(|a| json!({"arm": a.arm, "q": a.q, "qd": a.qd, "effort": a.effort, "hand": a.hand})).collect::<Vec<_>>(),
    })
}

pub fn camera_status(m: &CameraStatusMeta, error: &[u8]) -> Value {
    json!({
        "header": header(&m.header),
        "state": m.state().map(|s| s.name()).unwrap_or("unknown"),
        "published": m.published, "captured": m.captured, "overwritten": m.overwritten,
        "stale": m.stale, "corrupt": m.corrupt, "unpaired": m.unpaired,
        "driver_dropped": m.driver_dropped, "failures": m.failures, "reopens": m.reopens,
        "latency_p50_ns": m.latency_p50_ns, "latency_p99_ns": m.latency_p99_ns, "fps": m.fps,
        "last_error": String::from_utf8_lossy(error),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plan_shows_why_it_is_infeasible() {
        let feasible = HandoverPlanMeta::default();
        let v = plan(&feasible, &[HandoverPlanBody::ZERO]);
        assert!(v["failure"].is_null());
        let mut f = PlanFailureReason::new(FailureKind::Collision, FailureRole::Both, Some(1));
        f.values = [-0.05, 0.01];
        f.bodies[0] = CollisionBody::new(BodyKind::Arm, ArmId::Right, 8, "fingers");
        f.bodies[1] = CollisionBody::new(BodyKind::Arm, ArmId::Left, 8, "fingers");
        let m = HandoverPlanMeta {
            status: PlanStatus::Collision.into(),
            failure: f,
            ..Default::default()
        };
        let v = plan(&m, &[HandoverPlanBody::ZERO]);
        let f = &v["failure"];
        assert_eq!(f["kind"], "collision");
        assert_eq!(f["role"], "both");
        assert_eq!(f["pair"], 1);
        assert_eq!(f["bodies"][1]["name"], "fingers");
        assert_eq!(f["bodies"][1]["arm"], 1);
        assert_eq!(f["reach"]["giver"]["code"], "none");
    }
}
