//! The real `planner` stage over shared memory: a grasp hypothesis and the arms' joint state in,
//! a feasible handover plan and the regrasp sequence's arm commands out.

use iceoryx2::prelude::*;
use regrasp_tests::{regrasp_bin, shm_files, stop_launch_cleanly, unique_prefix};
use robot::{RobotModel, Side};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sender};
use shared_types::topic::Meta as _;
use shared_types::{
    ArmCommand, ArmId, ArmJointState, Component, GraspHypothesis, HandoverPlan, Header, JointState,
    PlanStatus, ServiceNames,
};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
[pipeline]
prefix = "unused"
ready_timeout_s = 60.0
[services.grasp_hypothesis]
type = "GraspHypothesis"
queue = "fifo"
depth = 4
max_elements = 16
[services.joint_state]
type = "JointState"
queue = "latest"
max_elements = 2
[services.handover_plan]
type = "HandoverPlan"
queue = "fifo"
depth = 4
max_elements = 1
[services.arm_command]
type = "ArmCommand"
queue = "fifo"
depth = 16
max_elements = 1024
[[process]]
name = "planner"
command = "regrasp-planner"
inputs = { hypothesis = "grasp_hypothesis", joint_state = "joint_state" }
outputs = { plan = "handover_plan", commands = "arm_command" }
components = ["optimization"]
[process.settings]
execute = true
# the state is published just before the hypothesis; a loaded host may stall the planner
joint_state_max_age_ms = 60000.0
"#;

fn wait_for<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + Duration::from_secs(120);
    while Instant::now() < end {
        if let Some(v) = f() {
            return v;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("timed out waiting for {what}");
}

#[test]
fn planner_stage_plans_a_hypothesis_from_the_current_joint_state() {
    let before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("pipeline.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let prefix = unique_prefix("planner");
    let cfg = PipelineConfig::load(&config).unwrap();
    let names = ServiceNames::new(&prefix).unwrap();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let hyp: Sender<GraspHypothesis> =
        Sender::open(&node, &cfg, &names, "grasp_hypothesis").unwrap();
    let joints: Sender<JointState> = Sender::open(&node, &cfg, &names, "joint_state").unwrap();
    let plans: Receiver<HandoverPlan> =
        Receiver::open(&node, &cfg, &names, "handover_plan").unwrap();
    let commands: Receiver<ArmCommand> =
        Receiver::open(&node, &cfg, &names, "arm_command").unwrap();
    let mut launch = Command::new(regrasp_bin())
        .args(["launch", &config.display().to_string(), "--prefix", &prefix])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    wait_for("the planner to subscribe", || {
        (hyp.subscriber_count() > 0 && joints.subscriber_count() > 0).then_some(())
    });

    let model = RobotModel::default_herb();
    let mut q_left = model.arm(Side::Left).home;
    q_left[0] += 0.15;
    let state = [
        ArmJointState {
            arm: ArmId::Right.into(),
            q: model.arm(Side::Right).home,
            ..Default::default()
        },
        ArmJointState {
            arm: ArmId::Left.into(),
            q: q_left,
            ..Default::default()
        },
    ];
    joints
        .publish(2, |m, d| {
            *m.header_mut() = Header::new(1, shared_types::clock::monotonic_ns());
            // the adapter is ready for a sequence
            m.mode = shared_types::ArmMode::Ready.into();
            d.copy_from_slice(&state);
            Ok::<(), ()>(())
        })
        .unwrap()
        .unwrap();
    let (meta, pair) = planner::stage::example_hypothesis(&model).unwrap();
    let capture = shared_types::clock::monotonic_ns();
    hyp.publish(1, |m, d| {
        *m = meta;
        *m.header_mut() = Header::new(7, capture);
        d[0] = pair;
        Ok::<(), ()>(())
    })
    .unwrap()
    .unwrap();

    let plan = wait_for("the plan", || plans.receive().unwrap());
    let m = plan.user_header();
    assert_eq!(m.header().seq, 7);
    assert_eq!(m.status(), Ok(PlanStatus::Feasible));
    assert!(m.evaluations > 7);
    let body = plan.payload()[0];
    assert_eq!(
        body.q_taker_start, q_left,
        "q_Lstr is the left arm's current configuration"
    );
    assert!(body.cost > 0.0 && body.move_time_s > 0.0);
    let opt = m.header().stamp(Component::Optimization);
    assert!(opt.is_set() && opt.end_ns > opt.start_ns);

    // The regrasp sequence: 12 commands, both arms, steps in order, ending where the plan says.
    let mut got = vec![];
    while got.len() < 12 {
        let c = wait_for("the arm commands", || commands.receive().unwrap());
        let cm = c.user_header();
        assert_eq!(cm.header().seq, 7);
        // one sequence, whole: every command carries its id, its place and the count
        assert_eq!((cm.index, cm.count), (got.len() as u32, 12));
        assert!(
            cm.sequence != 0
                && got
                    .first()
                    .is_none_or(|g: &(u32, u32, _, _, u64)| g.4 == cm.sequence)
        );
        got.push((
            cm.arm,
            cm.step,
            *c.payload().last().unwrap(),
            c.payload()[0],
            cm.sequence,
        ));
    }
    let steps: Vec<_> = got.iter().map(|g| (g.0, g.1)).collect();
    // reach, grasp, handover (both), transfer (both), the giver's retreat, place, release,
    // the taker's retreat, both home
    assert_eq!(
        steps,
        vec![
            (0, 1),
            (0, 2),
            (0, 3),
            (1, 3),
            (1, 4),
            (0, 4),
            (0, 5),
            (1, 6),
            (1, 7),
            (1, 5),
            (0, 5),
            (1, 5)
        ]
    );
    assert_eq!(
        got[0].3.q,
        model.arm(Side::Right).home,
        "starts from the joint state"
    );
    assert_eq!(got[2].2.q, body.q_giver_optimal);
    assert_eq!(got[3].3.q, q_left);
    assert_eq!(got[3].2.q, body.q_taker_optimal);
    assert_eq!(
        got[10].2.q,
        model.arm(Side::Right).home,
        "the giver ends home"
    );
    assert_eq!(
        got[11].2.q,
        model.arm(Side::Left).home,
        "the taker ends home"
    );

    drop((hyp, joints, plans, commands, plan));
    drop(node);
    stop_launch_cleanly(&mut launch, &before);
}
