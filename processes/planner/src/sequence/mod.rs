//! The regrasp sequence: the joint trajectories that carry out a handover plan, from where the
//! arms are to the object set down on the taker's side of the table.
//!
//! 1. `Reach`: the giver moves from where it is to a pre-grasp pose `offset` behind its grasp
//!    (along the approach axis), then straight onto the grasp (`q_Rini`).
//! 2. `Grasp`: the giver closes its hand.
//! 3. `Handover`: the giver lifts the object straight up off the table (`place.lift_m`), then
//!    both arms move at once (the giver to `q_Ropt`, the taker to a pre-grasp pose behind its
//!    grasp at the handover, then onto it, `q_Lopt`); when moving at once would collide, the
//!    giver first and then the taker, or, where the giver's pose is in the taker's way, the
//!    taker to its pre-grasp pose, the giver, then the taker onto the grasp.
//! 4. `Transfer`: the taker closes its hand, then the giver opens.
//! 5. `Retreat`: the giver backs off along its approach axis.
//! 6. `Place`: the taker carries the object above a goal region of its side of the table
//!    ([`place`]) and lowers it straight down.
//! 7. `Release`: the taker opens; then (`Retreat`) it backs off, the giver goes home, and
//!    the taker goes home.
//!
//! Every leg is checked against the robot model with the object where it is at that step
//! ([`scene`]): straight in joint space when free, otherwise a path found by RRT-Connect
//! (`robot::motion`). Every arm stops at each waypoint (rest-to-rest trapezoidal moves under the
//! velocity and acceleration limits, `robot::timing`). Times count from the start of the
//! sequence, so the commands of both arms are synchronised by their time stamps alone. A step
//! longer than `max_command_waypoints` is sent as several commands that join end to start.

pub mod place;
pub mod scene;

use nalgebra::{Isometry3, Vector3};
use robot::math::Frame;
use robot::motion::{MotionError, MotionOptions};
use robot::timing::{TimingError, Trajectory};
use robot::{IkOptions, JointVector, RobotModel, Side};

use crate::problem::Direction;
use place::{PlaceInput, PlaceOptions, Placement, find_placement};
use scene::{ObjectAt, Scene};

/// Steps of the sequence, as carried in `ArmCommandMeta::step`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Step {
    Reach = 1,
    Grasp = 2,
    Handover = 3,
    Transfer = 4,
    Retreat = 5,
    Place = 6,
    Release = 7,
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
    /// Signed distance (m) every configuration of the sequence keeps from every obstacle (at
    /// least the arm adapter's `collision_margin_m`, so that it never refuses the sequence).
    pub margin_m: f64,
    /// Waypoints per arm command (at most the `arm_command` service's `max_elements`).
    pub max_command_waypoints: usize,
    /// Segment checks and the RRT-Connect search of blocked legs.
    pub motion: MotionOptions,
    /// Where the object is set down.
    pub place: PlaceOptions,
}

impl Default for SequenceOptions {
    fn default() -> Self {
        SequenceOptions {
            approach_offset_m: 0.10,
            hand_time_s: 0.6,
            sample_period_s: 0.02,
            margin_m: 0.01,
            max_command_waypoints: 500,
            motion: MotionOptions::default(),
            place: PlaceOptions::default(),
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
        check("sample_period_s", self.sample_period_s, 1e-4)?;
        check("margin_m", self.margin_m, f64::MIN)?;
        check(
            "max_command_waypoints",
            self.max_command_waypoints as f64,
            2.0,
        )?;
        self.motion.validate().map_err(|e| match e {
            MotionError::Option { key, value } => SequenceError::Option { key, value },
            _ => unreachable!("validate reports options only"),
        })?;
        self.place
            .validate()
            .map_err(|(key, value)| SequenceError::Option { key, value })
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

/// Inputs of the sequence: where the arms are, what the plan chose, and the object.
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
    /// The object's box: half extents (m).
    pub object_half_extents: Vector3<f64>,
    /// The box in the giver's hand frame once grasped (`hand <- box`).
    pub object_in_giver_hand: Isometry3<f64>,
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
    #[error("{step:?} step of the {side} arm: no collision-free path: {source}")]
    NoPath {
        step: Step,
        side: &'static str,
        source: Box<scene::PathError>,
    },
    #[error("the {side} arm can set the object down nowhere in its goal region ({search})")]
    NoPlacement {
        side: &'static str,
        search: place::PlaceSearch,
    },
    #[error("the object's box is invalid: {0}")]
    Object(String),
    #[error("the robot model has no table to set the object down on")]
    NoTable,
    #[error("`{field}`: {source}")]
    Joint {
        field: &'static str,
        source: robot::JointError,
    },
}

/// The configuration nearest `q` whose hand is moved by `offset` (torso frame) from that of
/// `q`, its rotation kept; where that is out of reach, the farthest of 3/4, 1/2 and 1/4 of the
/// way that is not; `q` itself when none is.
fn shifted(model: &RobotModel, side: Side, q: &JointVector, offset: Vector3<f64>) -> JointVector {
    let hand = model.arm(side).hand_frame_unchecked(q);
    [1.0, 0.75, 0.5, 0.25]
        .into_iter()
        .filter(|_| offset.norm() > 0.0)
        .find_map(|f| {
            let target = Frame {
                r: hand.r,
                p: hand.p + f * offset,
            };
            model
                .solve_ik(side, &target.to_isometry(), q, &IkOptions::default())
                .ok()
                .map(|s| s.q)
        })
        .unwrap_or(*q)
}

/// How much farther than `offset` [`clear_of`] may move a hand, in turn, when it is not clear
/// at `offset` (measured: backing off up and away by 1.5 or 2 times the offset frees hands
/// whose fingers were still around a tall object, or whose wrist came too near the table).
const CLEAR_OF_FACTORS: [f64; 3] = [1.0, 1.5, 2.0];

/// A configuration near `q` whose hand is `offset` away from that of `q` and clear of
/// everything in `far` (the hand off the object): backed off along the approach axis, else up
/// and back at once, else straight up, by `offset`, then by the longer [`CLEAR_OF_FACTORS`]
/// (each move at the farthest of 1, 3/4, 1/2 and 1/4 of its length that is reached); `q`
/// itself when none is.
fn clear_of(
    model: &RobotModel,
    side: Side,
    q: &JointVector,
    offset: f64,
    far: &Scene<'_>,
    other: &JointVector,
) -> JointVector {
    let approach = model
        .arm(side)
        .hand_frame_unchecked(q)
        .r
        .column(2)
        .into_owned();
    CLEAR_OF_FACTORS
        .into_iter()
        .flat_map(|f| back_off_directions(&approach).map(|d| f * offset * d))
        .map(|d| shifted(model, side, q, d))
        .find(|c| c != q && far.valid_one(side, c, other))
        .unwrap_or(*q)
}

/// The directions [`clear_of`] backs a hand off in, in turn: along its approach, up and back
/// at once, straight up.
fn back_off_directions(approach: &Vector3<f64>) -> [Vector3<f64>; 3] {
    let up = Vector3::z();
    [-approach, (up - approach).normalize(), up]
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

/// Whether both arms moving at once along their trajectories (from the same instant) stay
/// valid: checked at time steps in which no joint moves more than `resolution`; `valid` gets
/// the time since the start too.
fn concurrent_is_free(
    model: &RobotModel,
    moves: [(&Trajectory, Side); 2],
    resolution: f64,
    mut valid: impl FnMut(f64, &[JointVector; 2]) -> bool,
) -> bool {
    let vmax = model
        .arms()
        .iter()
        .flat_map(|a| a.max_velocity)
        .fold(0.0, f64::max);
    let total = moves[0].0.duration().max(moves[1].0.duration());
    let n = (total * vmax / resolution).ceil().max(1.0) as usize;
    (0..=n).all(|k| {
        let t = total * k as f64 / n as f64;
        let mut q = [[0.0; 7]; 2];
        for (traj, side) in moves {
            q[side.index()] = traj.sample_at(t.min(traj.duration())).q;
        }
        valid(t, &q)
    })
}

/// Builds the sequence step by step: the clock, the arms' last configurations, the steps.
struct Builder<'a> {
    model: &'a RobotModel,
    opts: &'a SequenceOptions,
    steps: Vec<ArmStep>,
}

impl Builder<'_> {
    fn timed(
        &mut self,
        side: Side,
        step: Step,
        path: &[JointVector],
        t0: f64,
        hand: f64,
    ) -> Result<f64, SequenceError> {
        let mut w = Vec::new();
        let end = push_move(
            &mut w,
            self.model,
            side,
            path,
            t0,
            hand,
            self.opts.sample_period_s,
        )
        .map_err(|source| SequenceError::Timing {
            step,
            side: side.as_str(),
            source,
        })?;
        self.push(side, step, w);
        Ok(end)
    }

    fn hand(
        &mut self,
        side: Side,
        step: Step,
        q: &JointVector,
        t0: f64,
        from: f64,
        to: f64,
    ) -> f64 {
        let d = self.opts.hand_time_s;
        self.push(side, step, hand_move(q, t0, d, from, to));
        t0 + d
    }

    /// Appends the step, split into commands of at most `max_command_waypoints` that share
    /// their joining waypoint.
    fn push(&mut self, side: Side, step: Step, waypoints: Vec<Waypoint>) {
        let n = self.opts.max_command_waypoints.max(2);
        if waypoints.len() <= n {
            self.steps.push(ArmStep {
                side,
                step,
                waypoints,
            });
            return;
        }
        let mut start = 0;
        while start + 1 < waypoints.len() {
            let end = (start + n).min(waypoints.len());
            self.steps.push(ArmStep {
                side,
                step,
                waypoints: waypoints[start..end].to_vec(),
            });
            start = end - 1;
        }
    }

    /// `from` → `pre` in the `far` scene (the hand clear of the object), then `pre` → `to`
    /// in the `near` one (the hand touching it); all of it `near` when there is no `pre`.
    fn approach(
        &self,
        (far, near): (&Scene<'_>, &Scene<'_>),
        step: Step,
        side: Side,
        [from, pre, to]: [JointVector; 3],
        other: &JointVector,
    ) -> Result<Vec<JointVector>, SequenceError> {
        // no pre-pose, or one whose open fingers still overlap the object
        if pre == to || pre == from || far.clearance_one(side, &pre, other).is_none_or(|d| d < 0.0)
        {
            return self.path(near, step, side, &[from, to], other);
        }
        let mut out = self.path(far, step, side, &[from, pre], other)?;
        out.extend(
            self.path(near, step, side, &[pre, to], other)?
                .into_iter()
                .skip(1),
        );
        Ok(out)
    }

    fn path(
        &self,
        scene: &Scene<'_>,
        step: Step,
        side: Side,
        via: &[JointVector],
        other: &JointVector,
    ) -> Result<Vec<JointVector>, SequenceError> {
        scene
            .path(side, via, other, &self.opts.motion)
            .map_err(|source| SequenceError::NoPath {
                step,
                side: side.as_str(),
                source: Box::new(source),
            })
    }
}

/// The commands of the whole regrasp, in execution order.
/// The closest contact of the giver's arm at its grasp on the object standing on the table
/// (the scene the reach ends in), when it touches or enters something there (distance < 0):
/// such a grasp has no reach step, at any handover pose, so a planner can skip it before
/// optimising. `None` when clear (or outside the limits: the sequence says so itself).
pub fn blocked_grasp(
    model: &RobotModel,
    giver: Side,
    q_giver_grasp: &JointVector,
    q_taker_now: &JointVector,
    object_half_extents: &Vector3<f64>,
    object_in_giver_hand: &Isometry3<f64>,
) -> Option<robot::collision::Proximity> {
    let on_table = model
        .arm(giver)
        .hand_frame_unchecked(q_giver_grasp)
        .to_isometry()
        * object_in_giver_hand;
    let scene = Scene::new(
        model,
        object_half_extents,
        ObjectAt::Table(on_table),
        &[giver],
        0.0,
    )
    .ok()?;
    scene
        .closest(&scene::both(giver, q_giver_grasp, q_taker_now))
        .filter(|p| p.distance < 0.0)
}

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
    for (field, side, q) in [
        ("q_giver_now", g, &input.q_giver_now),
        ("q_giver_grasp", g, &input.q_giver_grasp),
        ("q_giver_handover", g, &input.q_giver_handover),
        ("q_taker_now", t, &input.q_taker_now),
        ("q_taker_handover", t, &input.q_taker_handover),
    ] {
        model
            .arm(side)
            .check_configuration(q)
            .map_err(|source| SequenceError::Joint { field, source })?;
    }
    let off = opts.approach_offset_m;
    let margin = opts.margin_m;
    let extents = &input.object_half_extents;
    let scene = |at, touching: &[Side]| {
        Scene::new(model, extents, at, touching, margin)
            .map_err(|e| SequenceError::Object(e.to_string()))
    };
    let hand_pose =
        |side: Side, q: &JointVector| model.arm(side).hand_frame_unchecked(q).to_isometry();
    let in_giver = input.object_in_giver_hand;
    let on_table = hand_pose(g, &input.q_giver_grasp) * in_giver;
    let mut b = Builder {
        model,
        opts,
        steps: Vec::with_capacity(16),
    };

    // 1. Reach: to the pre-grasp pose clear of the object, then onto it
    let standing = ObjectAt::Table(on_table);
    let pre = clear_of(
        model,
        g,
        &input.q_giver_grasp,
        off,
        &scene(standing, &[])?,
        &input.q_taker_now,
    );
    let reach = b.approach(
        (&scene(standing, &[])?, &scene(standing, &[g])?),
        Step::Reach,
        g,
        [input.q_giver_now, pre, input.q_giver_grasp],
        &input.q_taker_now,
    )?;
    let t_reach = b.timed(g, Step::Reach, &reach, 0.0, 0.0)?;

    // 2. Grasp
    let t_grasp = b.hand(g, Step::Grasp, &input.q_giver_grasp, t_reach, 0.0, 1.0);

    // 3. Handover: the giver lifts the object straight off the table, then both arms move at
    //    once when that is free, else the giver first
    let held = ObjectAt::InHand(g, in_giver);
    let carrying = scene(held, &[])?;
    let meeting = scene(held, &[t])?;
    let lifted = shifted(
        model,
        g,
        &input.q_giver_grasp,
        Vector3::new(0.0, 0.0, opts.place.lift_m),
    );
    let at_grasp = scene::both(g, &input.q_giver_grasp, &input.q_taker_now);
    let rest = carrying.object_table_distance(&at_grasp).unwrap_or(0.0);
    let lift = b.path(
        &scene(held, &[])?.setting_down(rest),
        Step::Handover,
        g,
        &[input.q_giver_grasp, lifted],
        &input.q_taker_now,
    )?;
    let taker_pre = clear_of(
        model,
        t,
        &input.q_taker_handover,
        off,
        &carrying,
        &input.q_giver_handover,
    );
    let giver_path = [lifted, input.q_giver_handover];
    let taker_path = [input.q_taker_now, taker_pre, input.q_taker_handover];
    let timing = |side: Side, step, qs: &[JointVector]| {
        Trajectory::through(model.arm(side), qs).map_err(|source| SequenceError::Timing {
            step,
            side: side.as_str(),
            source,
        })
    };
    let t_lifted = t_grasp + timing(g, Step::Handover, &lift)?.duration();
    let gt = timing(g, Step::Handover, &giver_path)?;
    let tt = timing(t, Step::Handover, &taker_path)?;
    // the taker's hand reaches for the object on its last leg only
    let t_final_leg = tt.segments[0].duration();
    let keep = carrying.threshold(
        carrying.clearance(&scene::both(g, &lifted, &input.q_taker_now)),
        meeting.clearance(&scene::both(
            g,
            &input.q_giver_handover,
            &input.q_taker_handover,
        )),
    );
    let at_once = taker_pre != input.q_taker_handover
        && keep.is_some_and(|keep| {
            concurrent_is_free(
                model,
                [(&gt, g), (&tt, t)],
                opts.motion.resolution_rad,
                |time, q| {
                    let s = if time >= t_final_leg {
                        &meeting
                    } else {
                        &carrying
                    };
                    s.clearance(q).is_some_and(|d| d >= keep)
                },
            )
        });
    // the giver's lift and move are one command
    let then = |rest: &[JointVector]| -> Vec<JointVector> {
        lift.iter().chain(&rest[1..]).copied().collect()
    };
    let t_met = if at_once {
        let tg = b.timed(g, Step::Handover, &then(&giver_path), t_grasp, 1.0)?;
        let tt = b.timed(t, Step::Handover, &taker_path, t_lifted, 0.0)?;
        tg.max(tt)
    } else {
        // the giver first (the taker where it is), then the taker
        let giver_first = b
            .path(
                &carrying,
                Step::Handover,
                g,
                &giver_path,
                &input.q_taker_now,
            )
            .and_then(|gp| {
                let tp = b.approach(
                    (&carrying, &meeting),
                    Step::Handover,
                    t,
                    taker_path,
                    &input.q_giver_handover,
                )?;
                Ok((gp, tp))
            });
        match giver_first {
            Ok((gp, tp)) => {
                let tg = b.timed(g, Step::Handover, &then(&gp), t_grasp, 1.0)?;
                b.timed(t, Step::Handover, &tp, tg, 0.0)?
            }
            // where the giver's handover pose is in the taker's way: the taker to its
            // pre-grasp pose first, then the giver, then the taker onto the grasp
            Err(first) => {
                let to_pre = b.path(&carrying, Step::Handover, t, &taker_path[..2], &lifted);
                let gp = b.path(&carrying, Step::Handover, g, &giver_path, &taker_pre);
                let onto = b.path(
                    &meeting,
                    Step::Handover,
                    t,
                    &taker_path[1..],
                    &input.q_giver_handover,
                );
                let (Ok(to_pre), Ok(gp), Ok(onto)) = (to_pre, gp, onto) else {
                    return Err(first);
                };
                b.timed(g, Step::Handover, &lift, t_grasp, 1.0)?;
                let t_pre = b.timed(t, Step::Handover, &to_pre, t_lifted, 0.0)?;
                let tg = b.timed(g, Step::Handover, &gp, t_pre, 1.0)?;
                b.timed(t, Step::Handover, &onto, tg, 0.0)?
            }
        }
    };

    // 4. Transfer: the taker closes once both have arrived, then the giver lets go.
    let t_closed = b.hand(t, Step::Transfer, &input.q_taker_handover, t_met, 0.0, 1.0);
    let t_open = b.hand(
        g,
        Step::Transfer,
        &input.q_giver_handover,
        t_closed,
        1.0,
        0.0,
    );

    // 5. Retreat of the giver: back off the object, its hand still around it
    let in_taker = hand_pose(t, &input.q_taker_handover).inverse()
        * hand_pose(g, &input.q_giver_handover)
        * in_giver;
    let taken = ObjectAt::InHand(t, in_taker);
    let away = clear_of(
        model,
        g,
        &input.q_giver_handover,
        off,
        &scene(taken, &[])?,
        &input.q_taker_handover,
    );
    let back = b.path(
        &scene(taken, &[g])?,
        Step::Retreat,
        g,
        &[input.q_giver_handover, away],
        &input.q_taker_handover,
    )?;
    let t_away = b.timed(g, Step::Retreat, &back, t_open, 0.0)?;

    // 6. Place: above a goal region of the taker's side, then straight down
    let table = model.collision().table().ok_or(SequenceError::NoTable)?;
    let place_input = PlaceInput {
        side: t,
        q_from: input.q_taker_handover,
        object_in_hand: in_taker,
        upright: *on_table.rotation.to_rotation_matrix().matrix(),
        half_extents: *extents,
        table_top_z: table.center.z + table.half_extents.z,
    };
    let carried = scene(taken, &[])?;
    // set down standing on the table: its box ends touching the top
    let setting_down = scene(taken, &[])?.setting_down(0.0);
    let placement: Placement = find_placement(
        model,
        &place_input,
        &opts.place,
        |q| setting_down.valid_one(t, q, &away),
        |q| carried.valid_one(t, q, &away),
    )
    .map_err(|search| SequenceError::NoPlacement {
        side: t.as_str(),
        search,
    })?;
    // a giver that could not back off has its open hand still around the object: the taker
    // draws the object out of it on its first leg
    let drawing = if away == input.q_giver_handover {
        scene(taken, &[g])?
    } else {
        carried.clone()
    };
    let to_above = b.path(
        &drawing,
        Step::Place,
        t,
        &[input.q_taker_handover, placement.q_above],
        &away,
    )?;
    let down = b.path(
        &setting_down,
        Step::Place,
        t,
        &[placement.q_above, placement.q_release],
        &away,
    )?;
    let place: Vec<JointVector> = to_above
        .into_iter()
        .chain(down.into_iter().skip(1))
        .collect();
    let t_placed = b.timed(t, Step::Place, &place, t_away, 1.0)?;

    // 7. Release; the taker backs off the object, the giver goes home, then the taker
    let t_released = b.hand(t, Step::Release, &placement.q_release, t_placed, 1.0, 0.0);
    let set_down = ObjectAt::Table(placement.object);
    let free = scene(set_down, &[])?;
    let clear = clear_of(model, t, &placement.q_release, off, &free, &away);
    let back = b.path(
        &scene(set_down, &[t])?,
        Step::Retreat,
        t,
        &[placement.q_release, clear],
        &away,
    )?;
    let t_clear = b.timed(t, Step::Retreat, &back, t_released, 0.0)?;
    let home_g = b.path(&free, Step::Retreat, g, &[away, model.arm(g).home], &clear)?;
    let t_giver_home = b.timed(g, Step::Retreat, &home_g, t_clear, 0.0)?;
    let home_t = b.path(
        &free,
        Step::Retreat,
        t,
        &[clear, model.arm(t).home],
        &model.arm(g).home,
    )?;
    b.timed(t, Step::Retreat, &home_t, t_giver_home, 0.0)?;
    Ok(b.steps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::Problem;
    use crate::{PlanOptions, plan};
    use robot::collision::SceneState;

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
            object_half_extents: p.spec().object.half_extents,
            object_in_giver_hand: p.spec().object.pose_in_giver_hand,
        };
        let steps = regrasp_sequence(&m, &input, &SequenceOptions::default()).unwrap();
        (m, input, steps)
    }

    #[test]
    fn a_giving_grasp_down_in_the_table_is_blocked_and_the_example_is_not() {
        let (m, input, _) = example_sequence();
        let blocked = |q: &JointVector| {
            blocked_grasp(
                &m,
                Side::Right,
                q,
                &input.q_taker_now,
                &input.object_half_extents,
                &input.object_in_giver_hand,
            )
        };
        assert_eq!(blocked(&input.q_giver_grasp), None);
        // the hand lowered to the table top: its fingers go into the table
        let table = m.collision().table().unwrap();
        let top = table.center.z + table.half_extents.z;
        let hand = m
            .arm(Side::Right)
            .hand_frame_unchecked(&input.q_giver_grasp);
        let low = shifted(
            &m,
            Side::Right,
            &input.q_giver_grasp,
            Vector3::new(0.0, 0.0, top - hand.p.z),
        );
        let lowered = m.arm(Side::Right).hand_frame_unchecked(&low).p.z;
        assert!(
            lowered < hand.p.z - 0.05,
            "IK did not lower the hand: {lowered} from {} (table top {top})",
            hand.p.z
        );
        let contact = blocked(&low).expect("a blocked grasp");
        assert!(contact.distance < 0.0, "{contact:?}");
        assert!(
            [&contact.a, &contact.b].contains(&&robot::collision::Body::Table),
            "{contact:?}"
        );
    }

    /// The joined waypoints of one arm.
    fn track(steps: &[ArmStep], side: Side) -> Vec<Waypoint> {
        let mut out: Vec<Waypoint> = Vec::new();
        for s in steps.iter().filter(|s| s.side == side) {
            out.extend(s.waypoints.iter().copied());
        }
        out
    }

    /// The configuration of a track at `t` (linear between waypoints; held before and after).
    fn at(track: &[Waypoint], t: f64, rest: &JointVector) -> JointVector {
        let Some(first) = track.first() else {
            return *rest;
        };
        if t <= first.time_s {
            return first.q;
        }
        for w in track.windows(2) {
            if t <= w[1].time_s {
                let s =
                    ((t - w[0].time_s) / (w[1].time_s - w[0].time_s).max(1e-12)).clamp(0.0, 1.0);
                return std::array::from_fn(|j| w[0].q[j] + s * (w[1].q[j] - w[0].q[j]));
            }
        }
        track.last().unwrap().q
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
                (Side::Left, Step::Place),
                (Side::Left, Step::Release),
                (Side::Left, Step::Retreat),
                (Side::Right, Step::Retreat),
                (Side::Left, Step::Retreat),
            ]
        );
        let end = |i: usize| steps[i].waypoints.last().unwrap();
        let start = |i: usize| steps[i].waypoints.first().unwrap();
        assert_eq!(start(0).q, input.q_giver_now);
        assert_eq!(end(0).q, input.q_giver_grasp);
        assert_eq!(end(2).q, input.q_giver_handover);
        assert_eq!(end(3).q, input.q_taker_handover);
        // the taker closes when both have arrived, then the giver opens
        assert!(start(4).time_s >= end(2).time_s.max(end(3).time_s));
        assert_eq!((start(4).hand_close, end(4).hand_close), (0.0, 1.0));
        assert_eq!((start(5).hand_close, end(5).hand_close), (1.0, 0.0));
        // both arms end at home with open hands
        assert_eq!(end(10).q, m.arm(Side::Right).home);
        assert_eq!(end(11).q, m.arm(Side::Left).home);
        assert_eq!((end(10).hand_close, end(11).hand_close), (0.0, 0.0));
        // the taker backs off the object, then the giver goes home, then the taker
        assert!(start(10).time_s >= end(9).time_s);
        assert!(start(11).time_s >= end(10).time_s);
        // the taker carries the object closed-handed and opens at the release pose
        assert!(steps[7].waypoints.iter().all(|w| w.hand_close == 1.0));
        assert_eq!((start(8).hand_close, end(8).hand_close), (1.0, 0.0));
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
        // the object, let go at the release pose, stands in the left arm's goal region just
        // above the table, upright as it stood
        let hand = |side: Side, q: &JointVector| m.arm(side).fk(q).unwrap();
        let in_taker = hand(Side::Left, &input.q_taker_handover).inverse()
            * hand(Side::Right, &input.q_giver_handover)
            * input.object_in_giver_hand;
        let released = hand(Side::Left, &end(8).q) * in_taker;
        let p = released.translation.vector;
        let opts = SequenceOptions::default();
        assert!(opts.place.left.contains(p.x, p.y, 1e-9), "{p}");
        let half_h = input.object_half_extents.z;
        assert!(
            (p.z - half_h - 0.55 - opts.place.release_gap_m).abs() < 1e-6,
            "{p}"
        );
        let on_table = hand(Side::Right, &input.q_giver_grasp) * input.object_in_giver_hand;
        let tilt = (released.rotation * Vector3::z()).dot(&(on_table.rotation * Vector3::z()));
        assert!((tilt - 1.0).abs() < 1e-9);
        // both arms keep clear of each other, the torso, the table and themselves throughout,
        // checked every 5 ms
        let (right, left) = (track(&steps, Side::Right), track(&steps, Side::Left));
        let t_end = right
            .last()
            .unwrap()
            .time_s
            .max(left.last().unwrap().time_s);
        let mut t = 0.0;
        while t <= t_end {
            let q = [
                at(&right, t, &input.q_giver_now),
                at(&left, t, &input.q_taker_now),
            ];
            let rep = m
                .collision()
                .distances(
                    &m,
                    &SceneState {
                        right: Some(&q[0]),
                        left: Some(&q[1]),
                        object: None,
                    },
                )
                .unwrap();
            let d = rep.min().unwrap().distance;
            assert!(d >= 0.0, "t = {t}: {:?}", rep.min());
            t += 0.005;
        }
        // the retreat backs the giver's hand off along its approach axis before going home
        let arm = m.arm(Side::Right);
        let at_handover = arm.hand_frame_unchecked(&input.q_giver_handover);
        let retreat = &steps[6].waypoints;
        let moved: Vec<f64> = retreat
            .iter()
            .map(|w| {
                let h = arm.hand_frame_unchecked(&w.q);
                at_handover.r.column(2).dot(&(at_handover.p - h.p))
            })
            .collect();
        assert!(moved.iter().any(|b| *b > 0.02), "backed off");
    }

    #[test]
    fn a_long_step_is_sent_as_commands_that_join() {
        let (m, input, whole) = example_sequence();
        let opts = SequenceOptions {
            max_command_waypoints: 20,
            ..Default::default()
        };
        let split = regrasp_sequence(&m, &input, &opts).unwrap();
        assert!(split.len() > whole.len());
        assert!(split.iter().all(|s| s.waypoints.len() <= 20));
        for side in [Side::Right, Side::Left] {
            let mut joined: Vec<Waypoint> = Vec::new();
            let mut last_step = None;
            for s in split.iter().filter(|s| s.side == side) {
                // a chunk of the same step starts at the instant the last one ended
                if last_step == Some(s.step)
                    && joined.last().unwrap().time_s == s.waypoints[0].time_s
                {
                    let last = joined.pop().unwrap();
                    assert_eq!(
                        last, s.waypoints[0],
                        "a command starts where the last ended"
                    );
                }
                last_step = Some(s.step);
                joined.extend(s.waypoints.iter().copied());
            }
            assert_eq!(joined, track(&whole, side));
        }
    }

    #[test]
    fn a_blocked_straight_move_goes_around() {
        // The taker's straight move from a configuration on the far side of the giver's
        // handover pose passes through the giver: the sequence still comes out free.
        let (m, input, _) = example_sequence();
        let scene = Scene::new(
            &m,
            &input.object_half_extents,
            ObjectAt::InHand(Side::Right, input.object_in_giver_hand),
            &[],
            0.01,
        )
        .unwrap();
        let other = input.q_giver_handover;
        let home = m.arm(Side::Left).home;
        // a configuration behind the giver's hand, found by sampling
        use rand::{RngExt, SeedableRng, rngs::StdRng};
        let mut rng = StdRng::seed_from_u64(5);
        let arm = m.arm(Side::Left);
        let mut tried = 0;
        let blocked = loop {
            tried += 1;
            assert!(tried < 20_000, "no blocked configuration found");
            let q: JointVector =
                std::array::from_fn(|j| rng.random_range(arm.lower[j]..=arm.upper[j]));
            if !scene.valid_one(Side::Left, &q, &other) {
                continue;
            }
            let mut v = |x: &JointVector| scene.valid_one(Side::Left, x, &other);
            if !robot::motion::segment_is_free(&home, &q, 0.01, &mut v) {
                break q;
            }
        };
        let path = scene
            .path(
                Side::Left,
                &[home, blocked],
                &other,
                &MotionOptions::default(),
            )
            .unwrap();
        assert!(path.len() > 2);
        let mut v = |x: &JointVector| scene.valid_one(Side::Left, x, &other);
        assert!(robot::motion::path_is_free(&path, 0.01, &mut v));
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
            object_half_extents: Vector3::new(0.03, 0.03, 0.06),
            object_in_giver_hand: Isometry3::identity(),
        };
        let opts = SequenceOptions {
            sample_period_s: 0.0,
            ..Default::default()
        };
        let e = regrasp_sequence(&m, &input, &opts).unwrap_err();
        assert!(e.to_string().contains("sample_period_s"), "{e}");
        for (key, opts) in [
            (
                "resolution_rad",
                SequenceOptions {
                    motion: MotionOptions {
                        resolution_rad: 0.0,
                        ..Default::default()
                    },
                    ..Default::default()
                },
            ),
            (
                "place.lift_m",
                SequenceOptions {
                    place: PlaceOptions {
                        lift_m: f64::NAN,
                        ..Default::default()
                    },
                    ..Default::default()
                },
            ),
        ] {
            let e = regrasp_sequence(&m, &input, &opts).unwrap_err();
            assert!(e.to_string().contains(key), "{e}");
        }
        // a configuration outside the limits is named
        let mut bad = input;
        bad.q_taker_now[3] = 10.0;
        let e = regrasp_sequence(&m, &bad, &SequenceOptions::default()).unwrap_err();
        assert!(e.to_string().contains("q_taker_now"), "{e}");
        // an object whose box is not a box
        let mut bad = input;
        bad.object_half_extents.y = -1.0;
        let e = regrasp_sequence(&m, &bad, &SequenceOptions::default()).unwrap_err();
        assert!(matches!(e, SequenceError::Object(_)), "{e}");
    }

    #[test]
    fn a_hand_backs_off_clear_of_the_object_it_let_go() {
        // the giver letting go at the handover, the taker holding the object
        let (m, input, _) = example_sequence();
        let (g, t) = (Side::Right, Side::Left);
        let (q, other) = (input.q_giver_handover, input.q_taker_handover);
        let pose = |s: Side, q: &JointVector| m.arm(s).hand_frame_unchecked(q).to_isometry();
        let in_taker = pose(t, &other).inverse() * pose(g, &q) * input.object_in_giver_hand;
        let at = ObjectAt::InHand(t, in_taker);
        let scene = |margin| Scene::new(&m, &input.object_half_extents, at, &[], margin).unwrap();
        let off = SequenceOptions::default().approach_offset_m;
        let moved = |c: &JointVector| {
            (pose(g, c).translation.vector - pose(g, &q).translation.vector).norm()
        };
        // the fingers around the box at the start; backed off, clear of everything
        let far = scene(0.01);
        assert!(far.clearance_one(g, &q, &other).unwrap() < 0.0);
        let c = clear_of(&m, g, &q, off, &far, &other);
        assert!(far.valid_one(g, &c, &other));
        assert!(moved(&c) > 0.2 * off, "{}", moved(&c));
        // a margin just above what every move by the offset alone keeps: farther
        let approach = pose(g, &q).rotation * Vector3::z();
        let by_offset = back_off_directions(&approach)
            .map(|d| shifted(&m, g, &q, off * d))
            .map(|c| {
                far.clearance_one(g, &c, &other)
                    .unwrap_or(f64::NEG_INFINITY)
            })
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(by_offset > 0.01, "{by_offset}");
        let far = scene(by_offset + 5e-4);
        let c = clear_of(&m, g, &q, off, &far, &other);
        assert!(far.valid_one(g, &c, &other));
        assert!(moved(&c) > off, "{}", moved(&c));
    }

    #[test]
    fn an_object_the_hand_cannot_clear_has_no_path_and_the_step_is_named() {
        let (m, mut input, _) = example_sequence();
        // an object 4 m wide: the giver's arm cannot come near its grasp without entering it
        input.object_half_extents = Vector3::new(2.0, 2.0, 2.0);
        let e = regrasp_sequence(&m, &input, &SequenceOptions::default()).unwrap_err();
        assert!(
            matches!(
                e,
                SequenceError::NoPath {
                    step: Step::Reach,
                    ..
                }
            ),
            "{e}"
        );
    }
}
