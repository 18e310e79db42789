//! The `regrasp-arm` process over iceoryx2: ready with the simulated arms, a sequence run to
//! its end, a bad command refused with its reason in JointState, the arms held when the
//! commanding node goes away, an e-stop and a reset from the command line, a clean exit on
//! SIGTERM with no shared memory left behind. Its
//! services live under a prefix of their own; the waits are generous timeouts, never timing
//! assertions.

mod common;

use common::{meta, timed};
use iceoryx2::prelude::*;
use regrasp_tests::{shm_files, unique_prefix};
use robot::{RobotModel, Side};
use runtime::{PipelineConfig, Receiver, Sender};
use shared_types::{
    ArmCommand, ArmFault, ArmJointState, ArmMode, JointState, JointStateMeta, Rejection,
    ServiceNames,
};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

fn write_config(dir: &Path, prefix: &str) -> std::path::PathBuf {
    let path = dir.join("pipeline.toml");
    std::fs::write(
        &path,
        format!(
            r#"
[pipeline]
prefix = "{prefix}"

[services.arm_command]
type = "ArmCommand"
queue = "fifo"
depth = 16
max_elements = 512

[services.joint_state]
type = "JointState"
queue = "latest"
max_elements = 2

[[process]]
name = "arm"
command = "regrasp-arm"
inputs = {{ commands = "arm_command" }}
outputs = {{ state = "joint_state" }}

[process.settings]
commander = "arm_test_commander"
# the command side runs at normal priority here, on a shared host: a longer watchdog keeps a
# busy machine from tripping it (the watchdog's timing is tested on the simulated clock)
watchdog_ms = 100.0

[process.settings.realtime]
enabled = false
"#
        ),
    )
    .unwrap();
    path
}

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

type State = (JointStateMeta, Vec<ArmJointState>);

/// The newest JointState for which `until` holds, within a generous timeout.
fn wait_for(rx: &Receiver<JointState>, what: &str, mut until: impl FnMut(&State) -> bool) -> State {
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut last = None;
    while Instant::now() < deadline {
        if let Some(s) = rx.next().unwrap() {
            let st = (*s.user_header(), s.payload().to_vec());
            if until(&st) {
                return st;
            }
            last = Some(st.0);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("no JointState with {what}; the last: {last:?}");
}

#[test]
fn the_process_runs_checks_and_holds_over_iceoryx2() {
    iceoryx2::prelude::set_log_level(LogLevel::Error);
    let before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("arm");
    let config = write_config(dir.path(), &prefix);
    let child = Command::new(env!("CARGO_BIN_EXE_regrasp-arm"))
        .args([
            "--config",
            config.to_str().unwrap(),
            "--name",
            "arm",
            "--prefix",
            &prefix,
        ])
        .spawn()
        .expect("starting regrasp-arm");
    let mut child = Proc(child);

    let cfg = PipelineConfig::load(&config).unwrap();
    let names = ServiceNames::new(&prefix).unwrap();
    let node = |name: &str| {
        NodeBuilder::new()
            .name(&NodeName::new(name).unwrap())
            .create::<runtime::Ipc>()
            .unwrap()
    };
    let observer = node("arm_test_observer");
    let rx = Receiver::<JointState>::open(&observer, &cfg, &names, "joint_state").unwrap();
    let commander = node("arm_test_commander");
    let tx = Sender::<ArmCommand>::open(&commander, &cfg, &names, "arm_command").unwrap();
    let send = |m: shared_types::ArmCommandMeta, w: &[shared_types::JointWaypoint]| {
        tx.publish(w.len(), |meta, data| -> Result<(), ()> {
            *meta = m;
            data.copy_from_slice(w);
            Ok(())
        })
        .unwrap()
        .unwrap();
    };

    let ready = wait_for(&rx, "mode ready", |s| s.0.mode() == Ok(ArmMode::Ready));
    let model = RobotModel::default_herb();
    let home = model.arm(Side::Right).home;
    assert!(
        common::max_diff(
            &[ready.1[0].q, ready.1[1].q],
            &[home, model.arm(Side::Left).home]
        ) < 1e-6
    );

    // a move runs to its end
    let mut to = home;
    to[0] += 0.2;
    send(
        meta(shared_types::ArmId::Right, 100, 0, 1, 1),
        &timed(&model, Side::Right, &[home, to], 0.0, 0.0),
    );
    let done = wait_for(&rx, "the move done", |s| s.0.sequences_done == 1);
    assert_eq!(done.0.sequence, 100);
    let st = wait_for(&rx, "the arm settled", |s| {
        (s.1[0].q[0] - to[0]).abs() < 1e-4
    });
    assert_eq!(st.0.mode(), Ok(ArmMode::Ready));

    // beyond the joint limits: refused, the reason in JointState
    let mut bad = to;
    bad[3] = 3.5;
    let mut w = timed(&model, Side::Right, &[to, to], 0.0, 0.0);
    w.push(shared_types::JointWaypoint {
        time_s: w.last().unwrap().time_s + 10.0,
        q: bad,
        ..Default::default()
    });
    send(meta(shared_types::ArmId::Right, 101, 0, 1, 1), &w);
    let r = wait_for(&rx, "the refusal", |s| s.0.rejected_sequence == 101);
    assert_eq!(r.0.rejection(), Ok(Rejection::JointLimit));
    assert_eq!(r.0.rejected_joint, 4);
    assert!((r.1[0].q[3] - to[3]).abs() < 1e-6, "unmoved");

    // a long move, then the commanding node goes away: the arms hold
    let mut far = to;
    far[3] -= 1.2;
    send(
        meta(shared_types::ArmId::Right, 102, 0, 1, 1),
        &timed(&model, Side::Right, &[to, far], 0.0, 0.0),
    );
    wait_for(&rx, "executing", |s| {
        s.0.mode() == Ok(ArmMode::Executing) && s.0.sequence == 102
    });
    drop(tx);
    drop(commander);
    let held = wait_for(&rx, "holding", |s| s.0.mode() == Ok(ArmMode::Holding));
    assert_eq!(held.0.fault(), Ok(ArmFault::StreamLost));
    assert!(
        (held.1[0].q[3] - far[3]).abs() > 0.1,
        "held before the goal"
    );

    // an e-stop from the command line: fault, then a reset: ready
    let cli = |verb: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_regrasp-arm"))
            .args([
                verb,
                "--config",
                config.to_str().unwrap(),
                "--prefix",
                &prefix,
            ])
            .output()
            .unwrap();
        assert!(out.status.success(), "{verb}: {out:?}");
    };
    cli("estop");
    let f = wait_for(&rx, "the e-stop", |s| s.0.mode() == Ok(ArmMode::Fault));
    assert_eq!(f.0.fault(), Ok(ArmFault::EStop));
    cli("reset");
    wait_for(&rx, "ready again", |s| s.0.mode() == Ok(ArmMode::Ready));

    // SIGTERM: a clean exit
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.0.id() as i32, libc::SIGTERM) }, 0);
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = child.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "regrasp-arm did not exit on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{status:?}");
    drop(rx);
    drop(observer);
    let leaked: Vec<_> = shm_files().difference(&before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}
