//! The regrasp sequence: the joint trajectories that carry out a handover plan.
//!
//! 1. `Reach`: the giver moves from where it is to a pre-grasp pose `offset` behind its grasp
//!    (along the approach axis), then straight onto the grasp (`q_Rini`).
//! 2. `Grasp`: the giver closes its hand.
//! 3. `Handover`: both arms move at once: the giver to `q_Ropt`, the taker to a pre-grasp pose
//!    behind its grasp at the handover, then onto the grasp (`q_Lopt`).
//! 4. `Transfer`: the taker closes its hand, then the giver opens.
//! 5. `Retreat`: the giver backs off along its approach axis.
//!
//! Every arm stops at each waypoint (rest-to-rest trapezoidal moves under the velocity and
//! acceleration limits, `robot::timing`). Times count from the start of the sequence, so the
//! commands of both arms are synchronised by their time stamps alone.

use robot::math::Frame;
use robot::timing::{TimingError, Trajectory};
use robot::{IkOptions, JointVector, RobotModel, Side};

use crate::problem::Direction;

/// Steps of the sequence, as carried in `ArmCommandMeta::step`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Step {
    Reach = 1,
    Grasp = 2,
    Handover = 3,
    Transfer = 4,
    Retreat = 5,
}

/// How the sequence is timed and shaped.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SequenceOptions {
    /// Distance (m) of the pre-grasp and retreat poses behind a grasp, along the approach axis.
    pub approach_offset_m: f64,
    /// Time (s) the BarrettHand takes to close or open.
    pub hand_time_s: f64,
    /// Waypoint spacing (s) of the sampled trajectories.
    pub sample_period_s: f64,
}

impl Default for SequenceOptions {
    fn default() -> Self {
        SequenceOptions {
            approach_offset_m: 0.10,
            hand_time_s: 0.6,
            sample_period_s: 0.02,
        }
    }
}

impl SequenceOptions {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), SequenceError> {
        let check = |key: &'static str, v: f64, min: f64| {
            if v.is_finite() && v >= min {
                Ok(())
            } else {
                Err(SequenceError::Option { key, value: v })
            }
        };
        check("approach_offset_m", self.approach_offset_m, 0.0)?;
        check("hand_time_s", self.hand_time_s, 0.0)?;
        check("sample_period_s", self.sample_period_s, 1e-4)
    }
}

/// One sampled point of an arm command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// Time since the start of the sequence (s).
    pub time_s: f64,
    pub q: JointVector,
    pub qd: JointVector,
    /// Hand command: 0 open, 1 closed.
    pub hand_close: f64,
}

/// The part of one step one arm performs.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmStep {
    pub side: Side,
    pub step: Step,
    pub waypoints: Vec<Waypoint>,
}

/// Inputs of the sequence: where the arms are and what the plan chose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceInput {
    pub direction: Direction,
    /// The giver's configuration now.
    pub q_giver_now: JointVector,
    /// `q_Rini`: the giver at its grasp on the object.
    pub q_giver_grasp: JointVector,
    /// `q_Ropt`.
    pub q_giver_handover: JointVector,
    /// `q_Lstr`: the taker now.
    pub q_taker_now: JointVector,
    /// `q_Lopt`.
    pub q_taker_handover: JointVector,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SequenceError {
    #[error("sequence option `{key}` = {value} is out of range")]
    Option { key: &'static str, value: f64 },
    #[error("{step:?} step of the {side} arm: {source}")]
    Timing {
        step: Step,
        side: &'static str,
        source: TimingError,
    },
}

/// The configuration `offset` behind the hand pose of `q` along its approach (z) axis, nearest
/// `q`; `q` itself when that pose is out of reach (the arm then goes straight to the grasp).
fn backed_off(model: &RobotModel, side: Side, q: &JointVector, offset: f64) -> JointVector {
    if offset == 0.0 {
        return *q;
    }
    let hand = model.arm(side).hand_frame_unchecked(q);
    let target = Frame {
        r: hand.r,
        p: hand.p - offset * hand.r.column(2).into_owned(),
    };
    model
        .solve_ik(side, &target.to_isometry(), q, &IkOptions::default())
        .map_or(*q, |s| s.q)
}

/// Appends a timed rest-to-rest move through `qs` from `t0`; returns its end time.
fn push_move(
    out: &mut Vec<Waypoint>,
    model: &RobotModel,
    side: Side,
    qs: &[JointVector],
    t0: f64,
    hand_close: f64,
    period: f64,
) -> Result<f64, TimingError> {
    let traj = Trajectory::through(model.arm(side), qs)?;
    for p in traj.sample(period)? {
        out.push(Waypoint {
            time_s: t0 + p.t,
            q: p.q,
            qd: p.qd,
            hand_close,
        });
    }
    Ok(t0 + traj.duration())
}

/// Holds `q` from `t0` for `duration` while the hand goes from `from` to `to`.
fn hand_move(q: &JointVector, t0: f64, duration: f64, from: f64, to: f64) -> Vec<Waypoint> {
    let at = |time_s, hand_close| Waypoint {
        time_s,
        q: *q,
        qd: [0.0; 7],
        hand_close,
    };
    vec![at(t0, from), at(t0 + duration, to)]
}

/// The commands of the whole regrasp, in execution order.
pub fn regrasp_sequence(
    model: &RobotModel,
    input: &SequenceInput,
    opts: &SequenceOptions,
) -> Result<Vec<ArmStep>, SequenceError> {
    opts.validate()?;
    let (g, t) = (
        Side::from(input.direction.giver()),
        Side::from(input.direction.taker()),
    );
    let period = opts.sample_period_s;
    let off = opts.approach_offset_m;
    let err = |step, side: Side| {
        move |source| SequenceError::Timing {
            step,
            side: side.as_str(),
            source,
        }
    };
    let mut steps = Vec::with_capacity(6);

    // 1. Reach
    let pre = backed_off(model, g, &input.q_giver_grasp, off);
    let mut w = Vec::new();
    let t_reach = push_move(
        &mut w,
        model,
        g,
        &[input.q_giver_now, pre, input.q_giver_grasp],
        0.0,
        0.0,
        period,
    )
    .map_err(err(Step::Reach, g))?;
    steps.push(ArmStep {
        side: g,
        step: Step::Reach,
        waypoints: w,
    });

    // 2. Grasp
    let t_grasp = t_reach + opts.hand_time_s;
    steps.push(ArmStep {
        side: g,
        step: Step::Grasp,
        waypoints: hand_move(&input.q_giver_grasp, t_reach, opts.hand_time_s, 0.0, 1.0),
    });

    // 3. Handover: both arms from t_grasp
    let mut wg = Vec::new();
    let tg = push_move(
        &mut wg,
        model,
        g,
        &[input.q_giver_grasp, input.q_giver_handover],
        t_grasp,
        1.0,
        period,
    )
    .map_err(err(Step::Handover, g))?;
    let taker_pre = backed_off(model, t, &input.q_taker_handover, off);
    let mut wt = Vec::new();
    let tt = push_move(
        &mut wt,
        model,
        t,
        &[input.q_taker_now, taker_pre, input.q_taker_handover],
        t_grasp,
        0.0,
        period,
    )
    .map_err(err(Step::Handover, t))?;
    steps.push(ArmStep {
        side: g,
        step: Step::Handover,
        waypoints: wg,
    });
    steps.push(ArmStep {
        side: t,
        step: Step::Handover,
        waypoints: wt,
    });

    // 4. Transfer: the taker closes once both have arrived, then the giver lets go.
    let t_meet = tg.max(tt);
    let t_closed = t_meet + opts.hand_time_s;
    steps.push(ArmStep {
        side: t,
        step: Step::Transfer,
        waypoints: hand_move(&input.q_taker_handover, t_meet, opts.hand_time_s, 0.0, 1.0),
    });
    steps.push(ArmStep {
        side: g,
        step: Step::Transfer,
        waypoints: hand_move(
            &input.q_giver_handover,
            t_closed,
            opts.hand_time_s,
            1.0,
            0.0,
        ),
    });

    // 5. Retreat
    let t_open = t_closed + opts.hand_time_s;
    let away = backed_off(model, g, &input.q_giver_handover, off);
    let mut w = Vec::new();
    push_move(
        &mut w,
        model,
        g,
        &[input.q_giver_handover, away],
        t_open,
        0.0,
        period,
    )
    .map_err(err(Step::Retreat, g))?;
    steps.push(ArmStep {
        side: g,
        step: Step::Retreat,
        waypoints: w,
    });
    Ok(steps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::Problem;
    use crate::{PlanOptions, plan};

    fn example_sequence() -> (RobotModel, SequenceInput, Vec<ArmStep>) {
        let m = RobotModel::default_herb();
        let p = Problem::example(&m).unwrap();
        let guess = p.default_guess();
        let pl = plan(&p, &guess, &PlanOptions::default());
        assert!(pl.evaluation.feasible);
        let input = SequenceInput {
            direction: Direction::RightToLeft,
            q_giver_now: m.arm(Side::Right).home,
            q_giver_grasp: p.spec().q_giver,
            q_giver_handover: pl.evaluation.q_giver.unwrap(),
            q_taker_now: p.spec().q_taker,
            q_taker_handover: pl.evaluation.q_taker.unwrap(),
        };
        let steps = regrasp_sequence(&m, &input, &SequenceOptions::default()).unwrap();
        (m, input, steps)
    }

    #[test]
    fn the_sequence_reaches_every_planned_configuration_in_time_order() {
        let (m, input, steps) = example_sequence();
        let order: Vec<_> = steps.iter().map(|s| (s.side, s.step)).collect();
        assert_eq!(
            order,
            vec![
                (Side::Right, Step::Reach),
                (Side::Right, Step::Grasp),
                (Side::Right, Step::Handover),
                (Side::Left, Step::Handover),
                (Side::Left, Step::Transfer),
                (Side::Right, Step::Transfer),
                (Side::Right, Step::Retreat),
            ]
        );
        let end = |i: usize| steps[i].waypoints.last().unwrap();
        let start = |i: usize| steps[i].waypoints.first().unwrap();
        assert_eq!(start(0).q, input.q_giver_now);
        assert_eq!(end(0).q, input.q_giver_grasp);
        assert_eq!(end(2).q, input.q_giver_handover);
        assert_eq!(end(3).q, input.q_taker_handover);
        // both arms start the handover together; the taker closes when both have arrived
        assert_eq!(start(2).time_s, start(3).time_s);
        assert!(start(4).time_s >= end(2).time_s.max(end(3).time_s));
        assert_eq!((start(4).hand_close, end(4).hand_close), (0.0, 1.0));
        assert_eq!((start(5).hand_close, end(5).hand_close), (1.0, 0.0));
        // per arm, time never goes backwards and every sample is within the limits
        for side in [Side::Right, Side::Left] {
            let mut last = -1.0;
            for s in steps.iter().filter(|s| s.side == side) {
                for w in &s.waypoints {
                    assert!(w.time_s >= last - 1e-12, "{side:?} {:?}", s.step);
                    last = w.time_s;
                    assert!(m.arm(side).within_limits(&w.q));
                    for j in 0..7 {
                        assert!(w.qd[j].abs() <= m.arm(side).max_velocity[j] + 1e-9);
                    }
                }
            }
        }
        // the retreat backs the giver's hand off along its approach axis
        let arm = m.arm(Side::Right);
        let at = arm.hand_frame_unchecked(&input.q_giver_handover);
        let away = arm.hand_frame_unchecked(&end(6).q);
        let back = at.r.column(2).dot(&(at.p - away.p));
        assert!((back - 0.10).abs() < 1e-3, "backed off {back} m");
    }

    #[test]
    fn bad_options_name_the_key() {
        let m = RobotModel::default_herb();
        let q = m.arm(Side::Right).home;
        let input = SequenceInput {
            direction: Direction::RightToLeft,
            q_giver_now: q,
            q_giver_grasp: q,
            q_giver_handover: q,
            q_taker_now: m.arm(Side::Left).home,
            q_taker_handover: m.arm(Side::Left).home,
        };
        let opts = SequenceOptions {
            sample_period_s: 0.0,
            ..Default::default()
        };
        let e = regrasp_sequence(&m, &input, &opts).unwrap_err();
        assert!(e.to_string().contains("sample_period_s"), "{e}");
        // a configuration outside the limits is a timing error naming the step and the arm
        let mut bad = input;
        bad.q_taker_now[3] = 10.0;
        let e = regrasp_sequence(&m, &bad, &SequenceOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("Handover step of the left arm"),
            "{e}"
        );
    }
}
