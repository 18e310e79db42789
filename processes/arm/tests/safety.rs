//! Whatever it is sent, the adapter moves the arms only on whole, checked sequences, and holds
//! when its feedback or its commander goes quiet. All on the simulated clock.

mod common;

use common::*;
use robot::Side;
use shared_types::{ArmFault, ArmId, ArmMode, CommandKind, JointWaypoint, Rejection};

/// `cmds` are refused with `reason`, and after two seconds the arms have not moved.
fn refused(rig: &mut Rig, cmds: &[Cmd], reason: Rejection) {
    let before = rig.q();
    let n = rig.adapter.rejections();
    rig.send(cmds);
    rig.run_for(2.0);
    let r = rig.adapter.last_refusal().copied();
    assert_eq!(r.map(|r| r.reason), Some(reason), "{r:?}");
    assert!(rig.adapter.rejections() > n);
    assert_ne!(rig.mode(), ArmMode::Executing);
    // (the simulated joints settle on their set-points by less than 1e-6 rad)
    assert!(
        max_diff(&rig.q(), &before) < 1e-6,
        "the arms moved on bad data ({reason:?})"
    );
    // and JointState says why
    let s = rig.status();
    let mut meta = Default::default();
    let mut arms = [Default::default(); 2];
    rig.adapter.fill_state(&s, 1, &mut meta, &mut arms);
    assert_eq!(meta.rejection(), Ok(reason));
}

fn good(rig: &Rig, seq: u64) -> Cmd {
    let home = rig.home(Side::Right);
    let mut to = home;
    to[0] += 0.3;
    to[3] -= 0.3;
    single_move(&rig.model, Side::Right, home, to, seq)
}

#[test]
fn bad_commands_are_refused_with_their_reason_and_the_arms_never_move() {
    let mut rig = Rig::new(settings());
    let home = rig.home(Side::Right);

    let mut c = good(&rig, 10);
    c.waypoints[3].q[2] = f64::NAN;
    refused(&mut rig, &[c], Rejection::NotFinite);

    let mut c = good(&rig, 11);
    c.waypoints[4].time_s = c.waypoints[2].time_s;
    refused(&mut rig, &[c], Rejection::TimeNotIncreasing);

    let mut c = good(&rig, 12);
    c.meta.arm = 7;
    refused(&mut rig, &[c], Rejection::UnknownArm);

    let mut c = good(&rig, 13);
    c.waypoints.clear();
    refused(&mut rig, &[c], Rejection::Empty);

    // starts 0.1 rad away from where the arm is
    let mut from = home;
    from[1] += 0.1;
    let mut to = from;
    to[1] += 0.2;
    let c = single_move(&rig.model, Side::Right, from, to, 14);
    refused(&mut rig, &[c], Rejection::StartMismatch);

    // beyond joint 4's upper limit (3.1)
    let mut c = good(&rig, 15);
    let last = c.waypoints.len() - 1;
    c.waypoints[last].q[3] = 3.3;
    refused(&mut rig, &[c], Rejection::JointLimit);

    // twice as fast as the trajectory timing allows
    let mut c = good(&rig, 16);
    for w in &mut c.waypoints {
        w.time_s *= 0.25;
        for v in &mut w.qd {
            *v /= 0.25;
        }
    }
    refused(&mut rig, &[c], Rejection::VelocityLimit);

    let mut c = good(&rig, 17);
    c.waypoints[2].hand_close = 2.0;
    refused(&mut rig, &[c], Rejection::HandRange);

    let mut c = good(&rig, 0);
    c.meta.sequence = 0;
    refused(&mut rig, &[c], Rejection::Malformed);

    let mut c = good(&rig, 18);
    c.meta.kind = 99;
    refused(&mut rig, &[c], Rejection::Malformed);

    // the right arm swung down through the table (joint 2 forward, elbow straight)
    let mut down = home;
    down[1] = 0.6;
    down[3] = 0.3;
    let c = single_move(&rig.model, Side::Right, home, down, 19);
    refused(&mut rig, &[c], Rejection::Collision);

    // after all that, a good command still runs
    let c = good(&rig, 20);
    rig.send(&[c]);
    assert!(rig.run_until(20.0, |r| r.status().sequences_done == 1));
    assert!(max_diff(&rig.q(), &[rig.home(Side::Right), rig.home(Side::Left)]) > 0.1);
}

#[test]
fn a_sequence_runs_whole_or_not_at_all() {
    let mut rig = Rig::new(settings());
    let m = rig.model.clone();
    let (hr, hl) = (rig.home(Side::Right), rig.home(Side::Left));
    let mut r1 = hr;
    r1[0] += 0.15;
    let mut l1 = hl;
    l1[0] -= 0.15;
    let seq = |id: u64| {
        let a = timed(&m, Side::Right, &[hr, r1], 0.0, 0.0);
        let t = a.last().unwrap().time_s;
        let b = timed(&m, Side::Left, &[hl, l1], t, 0.0);
        vec![
            Cmd {
                meta: meta(ArmId::Right, id, 0, 2, 1),
                waypoints: a,
            },
            Cmd {
                meta: meta(ArmId::Left, id, 1, 2, 2),
                waypoints: b,
            },
        ]
    };

    // the second command is bad: the first does not run either
    let mut s = seq(30);
    s[1].waypoints[5].q[0] = f64::INFINITY;
    refused(&mut rig, &s, Rejection::NotFinite);

    // out of order
    let s = seq(31);
    refused(
        &mut rig,
        &[s[1].clone(), s[0].clone()],
        Rejection::OutOfOrder,
    );

    // one missing: refused once the next one is late, nothing moved
    let s = seq(32);
    refused(&mut rig, &s[..1], Rejection::Incomplete);

    // one missing, and the next sequence comes: the incomplete one is refused, the new runs
    let s = seq(33);
    rig.send(&s[..1]);
    let s = seq(34);
    rig.send(&s);
    assert!(rig.run_until(30.0, |r| r.status().sequences_done == 1));
    assert_eq!(
        rig.adapter.last_refusal().map(|r| (r.reason, r.sequence)),
        Some((Rejection::Incomplete, 33))
    );
    assert!(
        max_diff(&rig.q(), &[r1, l1]) < 1e-3,
        "both arms ran: {:?}",
        rig.q()
    );
    assert_eq!(rig.status().sequence, 34);
}

#[test]
fn the_arms_hold_within_the_watchdog_time_when_the_commander_dies() {
    let mut rig = Rig::new(settings());
    let c = good(&rig, 40);
    rig.send(&[c]);
    rig.run_for(0.4);
    assert_eq!(rig.mode(), ArmMode::Executing);
    // the planner is killed
    rig.alive.store(false, std::sync::atomic::Ordering::SeqCst);
    let killed = rig.now;
    assert!(rig.run_until(1.0, |r| r.mode() == ArmMode::Holding));
    let reaction = (rig.now - killed) as f64 * 1e-6;
    assert!(
        reaction <= rig.settings.watchdog_ms + 2.0,
        "held after {reaction} ms"
    );
    assert_eq!(rig.lp.core.fault(), ArmFault::StreamLost);
    // the arms come to rest under their acceleration limits and stay there
    rig.run_for(3.0);
    let rest = rig.q();
    rig.run_for(1.0);
    assert!(max_diff(&rest, &rig.q()) < 1e-6);
    let target = c_end(&rig, 40);
    assert!(
        max_diff(&rest, &target) > 0.01,
        "it stopped short of the goal"
    );
}

fn c_end(rig: &Rig, id: u64) -> [robot::JointVector; 2] {
    let c = good(rig, id);
    [c.waypoints.last().unwrap().q, rig.home(Side::Left)]
}

#[test]
fn stale_feedback_holds_within_the_watchdog_time() {
    let mut rig = Rig::new(settings());
    let c = good(&rig, 50);
    rig.send(&[c]);
    rig.run_for(1.0);
    assert_eq!(rig.mode(), ArmMode::Executing);
    rig.lp.backend.feedback_paused = true;
    let stalled = rig.now;
    assert!(rig.run_until(1.0, |r| r.mode() == ArmMode::Holding));
    let reaction = (rig.now - stalled) as f64 * 1e-6;
    assert!(
        reaction <= rig.settings.watchdog_ms + 2.0,
        "held after {reaction} ms"
    );
    assert_eq!(rig.lp.core.fault(), ArmFault::FeedbackTimeout);
    // while the feedback stays stale, nothing starts, even from where the arm was last measured
    rig.run_for(3.0);
    let q = rig.status().measured[0].q;
    let mut to = q;
    to[0] += 0.1;
    let c = single_move(&rig.model, Side::Right, q, to, 52);
    refused(&mut rig, &[c], Rejection::NotReady);
    // a stalled host is not a stale feedback: a 100 ms gap between two periods does not trip it
    let mut rig = Rig::new(settings());
    let c = good(&rig, 51);
    rig.send(&[c]);
    rig.run_for(0.5);
    rig.now += 100_000_000;
    rig.run_for(0.1);
    assert_eq!(rig.mode(), ArmMode::Executing);
}

#[test]
fn an_estop_stops_the_arms_and_refuses_everything_until_a_reset() {
    let mut rig = Rig::new(settings());
    let c = good(&rig, 60);
    rig.send(&[c]);
    rig.run_for(1.0);
    rig.send(&[request(CommandKind::EStop)]);
    rig.tick();
    assert_eq!(rig.mode(), ArmMode::Fault);
    let sp = rig.lp.core.setpoints();
    rig.run_for(1.0);
    assert_eq!(
        rig.lp.core.setpoints().arms,
        sp.arms,
        "the set-points stopped at once"
    );
    let c = good(&rig, 61);
    refused(&mut rig, &[c], Rejection::DuringFault);
    rig.send(&[request(CommandKind::Reset)]);
    rig.run_for(0.1);
    assert_eq!(rig.mode(), ArmMode::Ready);
}

#[test]
fn set_point_accelerations_are_clamped_whatever_the_trajectory() {
    let mut rig = Rig::new(settings());
    let home = rig.home(Side::Right);
    // velocities within the limits, but a jump from 0 to 0.7 rad/s in 20 ms (35 rad/s²)
    let waypoints: Vec<JointWaypoint> = (0..=50)
        .map(|k| {
            let t = k as f64 * 0.02;
            let mut q = home;
            q[0] += 0.7 * t;
            let mut qd = [0.0; 7];
            qd[0] = 0.7;
            JointWaypoint {
                time_s: t,
                q,
                qd,
                hand_close: 0.0,
            }
        })
        .collect();
    let c = Cmd {
        meta: meta(ArmId::Right, 70, 0, 1, 1),
        waypoints,
    };
    rig.send(&[c]);
    let dt = rig.period as f64 * 1e-9;
    let amax = rig.model.arm(Side::Right).max_acceleration[0] * rig.settings.acceleration_margin;
    let vmax = rig.model.arm(Side::Right).max_velocity[0] * (1.0 + rig.settings.velocity_tolerance);
    let (mut q_prev, mut v_prev) = (home[0], 0.0);
    let mut peak = 0.0f64;
    for _ in 0..3000 {
        rig.tick();
        let q = rig.lp.core.setpoints().arms[0].q[0];
        let v = (q - q_prev) / dt;
        assert!(
            ((v - v_prev) / dt).abs() <= amax * (1.0 + 1e-6),
            "a = {}",
            (v - v_prev) / dt
        );
        assert!(v.abs() <= vmax * (1.0 + 1e-9));
        peak = peak.max(v.abs());
        q_prev = q;
        v_prev = v;
    }
    assert!(peak > 0.5, "it moved: {peak}");
    // and it ends where the trajectory ends, without overshooting past it
    assert!((rig.lp.core.setpoints().arms[0].q[0] - (home[0] + 0.7)).abs() < 1e-6);
}
