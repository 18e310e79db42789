//! The checks every command passes before the arms move, whatever sent it.
//!
//! * Each trajectory command on arrival ([`check_command`]): a known arm, at least one waypoint,
//!   finite values, strictly increasing times, hand commands in 0..1, positions within the
//!   joint limits, velocities (given, and implied by successive waypoints) within the velocity
//!   limits.
//! * The sequence as a whole ([`Assembler`]): all of its `count` commands, in order, each
//!   within `sequence_timeout_ms` of the last; a sequence that does not arrive whole is refused
//!   and nothing of it runs.
//! * The assembled sequence ([`Checker::build`]): the commands of one arm join (each starts where
//!   and no earlier than the last ended), each arm's track starts where the arm is, and the
//!   path of both arms together is free of collisions with the torso, the table, the other arm
//!   and the arm itself (robot model), checked at every waypoint and at least every
//!   `collision_step_s`.
//!
//! A refusal is a [`Refusal`]: a [`Rejection`] code with the arm, the joint and two values,
//! published in JointState and logged.

use crate::settings::ArmSettings;
use crate::track::{DOF, Sequence, Track, TrackPoint};
use robot::collision::SceneState;
use robot::{JointVector, RobotModel, Side};
use shared_types::{ArmCommandMeta, ArmId, JointWaypoint, Rejection};

/// Why a command or a sequence was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "sequence {sequence}: {} ({}{}values {:?})",
    reason.name(),
    arm.map_or(String::new(), |a| format!("{} arm, ", Side::from(a).as_str())),
    if *joint > 0 { format!("joint {joint}, ") } else { String::new() },
    values
)]
pub struct Refusal {
    /// The code.
    pub reason: Rejection,
    /// The sequence it concerns (0: unknown).
    pub sequence: u64,
    /// The arm, when about one.
    pub arm: Option<ArmId>,
    /// The joint (1-based), 0 when not about one.
    pub joint: u32,
    /// What the code documents.
    pub values: [f64; 2],
}

impl Refusal {
    /// A refusal of `sequence` for `reason`, no arm, no joint, no values.
    pub fn new(reason: Rejection, sequence: u64) -> Self {
        Refusal {
            reason,
            sequence,
            arm: None,
            joint: 0,
            values: [0.0; 2],
        }
    }
    /// With the arm.
    pub fn with_arm(mut self, arm: ArmId) -> Self {
        self.arm = Some(arm);
        self
    }
    /// With the joint (0-based here, 1-based in the refusal).
    pub fn with_joint(mut self, j: usize) -> Self {
        self.joint = j as u32 + 1;
        self
    }
    /// With the values.
    pub fn with_values(mut self, a: f64, b: f64) -> Self {
        self.values = [a, b];
        self
    }
}

/// The limits of one arm the checks use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLimits {
    /// Lower joint limits (rad).
    pub lower: JointVector,
    /// Upper joint limits (rad).
    pub upper: JointVector,
    /// Velocity limits (rad/s).
    pub max_velocity: JointVector,
    /// Acceleration limits (rad/s²).
    pub max_acceleration: JointVector,
}

impl ArmLimits {
    /// The limits of `side` in `model`.
    pub fn of(model: &RobotModel, side: Side) -> Self {
        let a = model.arm(side);
        ArmLimits {
            lower: a.lower,
            upper: a.upper,
            max_velocity: a.max_velocity,
            max_acceleration: a.max_acceleration,
        }
    }
}

/// One received trajectory command, copied out of shared memory.
#[derive(Debug, Clone)]
pub struct Command {
    /// Its meta block.
    pub meta: ArmCommandMeta,
    /// The arm.
    pub arm: ArmId,
    /// Its waypoints.
    pub waypoints: Vec<JointWaypoint>,
}

/// The per-command checks (see the module docs). `meta` and `waypoints` straight from the
/// message; the arm comes back parsed.
pub fn check_command(
    meta: &ArmCommandMeta,
    waypoints: &[JointWaypoint],
    limits: &[ArmLimits; 2],
    settings: &ArmSettings,
) -> Result<ArmId, Refusal> {
    let seq = meta.sequence;
    let arm = ArmId::try_from(meta.arm)
        .map_err(|_| Refusal::new(Rejection::UnknownArm, seq).with_values(meta.arm as f64, 0.0))?;
    let r = |reason| Refusal::new(reason, seq).with_arm(arm);
    if waypoints.is_empty() {
        return Err(r(Rejection::Empty));
    }
    if waypoints.len() > settings.max_waypoints {
        return Err(r(Rejection::TooLong)
            .with_values(waypoints.len() as f64, settings.max_waypoints as f64));
    }
    let lim = &limits[arm.index()];
    let vtol = 1.0 + settings.velocity_tolerance;
    for (i, w) in waypoints.iter().enumerate() {
        let k = i as f64;
        if !w.time_s.is_finite() {
            return Err(r(Rejection::NotFinite).with_values(k, w.time_s));
        }
        if !w.hand_close.is_finite() {
            return Err(r(Rejection::NotFinite).with_values(k, w.hand_close));
        }
        for j in 0..DOF {
            if !w.q[j].is_finite() || !w.qd[j].is_finite() {
                return Err(r(Rejection::NotFinite)
                    .with_joint(j)
                    .with_values(k, w.q[j] + w.qd[j]));
            }
        }
        if i > 0 && w.time_s <= waypoints[i - 1].time_s {
            return Err(r(Rejection::TimeNotIncreasing).with_values(k, w.time_s));
        }
        if i == 0 && w.time_s < 0.0 {
            return Err(r(Rejection::TimeNotIncreasing).with_values(k, w.time_s));
        }
        if !(0.0..=1.0).contains(&w.hand_close) {
            return Err(r(Rejection::HandRange).with_values(k, w.hand_close));
        }
        for j in 0..DOF {
            if w.q[j] < lim.lower[j] {
                return Err(r(Rejection::JointLimit)
                    .with_joint(j)
                    .with_values(w.q[j], lim.lower[j]));
            }
            if w.q[j] > lim.upper[j] {
                return Err(r(Rejection::JointLimit)
                    .with_joint(j)
                    .with_values(w.q[j], lim.upper[j]));
            }
            let vmax = lim.max_velocity[j] * vtol;
            if w.qd[j].abs() > vmax {
                return Err(r(Rejection::VelocityLimit)
                    .with_joint(j)
                    .with_values(w.qd[j].abs(), lim.max_velocity[j]));
            }
            if i > 0 {
                let p = &waypoints[i - 1];
                let v = (w.q[j] - p.q[j]).abs() / (w.time_s - p.time_s);
                if v > vmax {
                    return Err(r(Rejection::VelocityLimit)
                        .with_joint(j)
                        .with_values(v, lim.max_velocity[j]));
                }
            }
        }
    }
    Ok(arm)
}

/// What the assembler made of one command.
#[derive(Debug, Clone)]
pub enum Assembled {
    /// The command was taken; the sequence is not complete yet.
    Pending,
    /// The sequence is complete: its commands in order.
    Complete(Vec<Command>),
    /// The command (and its sequence) was refused.
    Refused(Refusal),
    /// A command of a sequence already refused: dropped without a new refusal.
    Ignored,
}

/// Collects the commands of one sequence: whole and in order, or not at all.
#[derive(Debug, Default)]
pub struct Assembler {
    current: Option<Partial>,
    /// The last refused sequence: its remaining commands are dropped.
    refused: u64,
    superseded: Option<Refusal>,
}

#[derive(Debug)]
struct Partial {
    sequence: u64,
    count: u32,
    commands: Vec<Command>,
    last_ns: u64,
}

impl Assembler {
    /// Takes one trajectory command received at `now_ns`.
    pub fn push(
        &mut self,
        now_ns: u64,
        meta: &ArmCommandMeta,
        waypoints: &[JointWaypoint],
        limits: &[ArmLimits; 2],
        settings: &ArmSettings,
    ) -> Assembled {
        let seq = meta.sequence;
        if seq != 0 && seq == self.refused {
            return Assembled::Ignored;
        }
        if seq == 0 || meta.count == 0 || meta.index >= meta.count || meta.count > 1024 {
            return self.refuse(
                Refusal::new(Rejection::Malformed, seq)
                    .with_values(meta.index as f64, meta.count as f64),
            );
        }
        // A different sequence while one is incomplete: the incomplete one is refused (see
        // [`Assembler::take_superseded`]), the new command is judged on its own.
        if let Some(p) = self.current.take_if(|p| p.sequence != seq) {
            self.superseded = Some(
                Refusal::new(Rejection::Incomplete, p.sequence)
                    .with_values(p.commands.len() as f64, p.count as f64),
            );
        }
        let expected = self.current.as_ref().map_or(0, |p| p.commands.len() as u32);
        if meta.index != expected {
            return self.refuse(
                Refusal::new(Rejection::OutOfOrder, seq)
                    .with_values(meta.index as f64, expected as f64),
            );
        }
        if let Some(p) = &self.current
            && p.count != meta.count
        {
            return self.refuse(
                Refusal::new(Rejection::Malformed, seq)
                    .with_values(meta.count as f64, p.count as f64),
            );
        }
        let arm = match check_command(meta, waypoints, limits, settings) {
            Ok(a) => a,
            Err(r) => return self.refuse(r),
        };
        let p = self.current.get_or_insert_with(|| Partial {
            sequence: seq,
            count: meta.count,
            commands: Vec::with_capacity(meta.count as usize),
            last_ns: now_ns,
        });
        p.commands.push(Command {
            meta: *meta,
            arm,
            waypoints: waypoints.to_vec(),
        });
        p.last_ns = now_ns;
        if p.commands.len() as u32 == p.count {
            let p = self.current.take().expect("present");
            Assembled::Complete(p.commands)
        } else {
            Assembled::Pending
        }
    }

    /// Refuses the incomplete sequence if its next command is late at `now_ns`.
    pub fn expire(&mut self, now_ns: u64, settings: &ArmSettings) -> Option<Refusal> {
        let p = self.current.as_ref()?;
        let timeout = (settings.sequence_timeout_ms * 1e6) as u64;
        if now_ns.saturating_sub(p.last_ns) <= timeout {
            return None;
        }
        let p = self.current.take()?;
        self.refused = p.sequence;
        Some(
            Refusal::new(Rejection::Incomplete, p.sequence)
                .with_values(p.commands.len() as f64, p.count as f64),
        )
    }

    /// The incomplete sequence a command of another sequence displaced, refused.
    pub fn take_superseded(&mut self) -> Option<Refusal> {
        self.superseded.take()
    }

    /// Whether a sequence is being collected.
    pub fn pending(&self) -> bool {
        self.current.is_some()
    }

    fn refuse(&mut self, r: Refusal) -> Assembled {
        self.current = None;
        self.refused = r.sequence;
        Assembled::Refused(r)
    }
}

/// The whole-sequence checks, with the robot model.
pub struct Checker {
    model: RobotModel,
    limits: [ArmLimits; 2],
    settings: ArmSettings,
}

impl Checker {
    /// A checker of `model` with `settings`.
    pub fn new(model: RobotModel, settings: ArmSettings) -> Self {
        let limits = [
            ArmLimits::of(&model, Side::Right),
            ArmLimits::of(&model, Side::Left),
        ];
        Checker {
            model,
            limits,
            settings,
        }
    }

    /// The joint limits.
    pub fn limits(&self) -> &[ArmLimits; 2] {
        &self.limits
    }

    /// The settings.
    pub fn settings(&self) -> &ArmSettings {
        &self.settings
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Joins the commands of each arm into its track, checks the joins, the start against the
    /// measured joints `measured` (right, left), and the path for collisions.
    pub fn build(
        &self,
        commands: &[Command],
        measured: &[JointVector; 2],
    ) -> Result<Sequence, Refusal> {
        let Some(first) = commands.first() else {
            return Err(Refusal::new(Rejection::Empty, 0));
        };
        let seq = first.meta.sequence;
        let mut tracks: [Option<Track>; 2] = [None, None];
        let tol = self.settings.join_tolerance_rad;
        for c in commands {
            let track = tracks[c.arm.index()].get_or_insert_with(|| Track {
                points: Vec::with_capacity(c.waypoints.len() * commands.len()),
            });
            let mut pts = c.waypoints.iter().map(|w| TrackPoint {
                t: w.time_s,
                q: w.q,
                qd: w.qd,
                hand: w.hand_close,
                step: c.meta.step,
            });
            if let Some(last) = track.points.last().copied() {
                let next = pts.next().expect("commands are not empty");
                let (j, jump) = max_jump(&last.q, &next.q);
                if next.t < last.t || jump > tol {
                    return Err(Refusal::new(Rejection::Discontinuous, seq)
                        .with_arm(c.arm)
                        .with_joint(j)
                        .with_values(next.t, jump));
                }
                if next.t == last.t {
                    // the same instant: the new command's point replaces the old one
                    *track.points.last_mut().expect("present") = next;
                } else {
                    track.points.push(next);
                }
            }
            track.points.extend(pts);
            if track.points.len() > self.settings.max_waypoints {
                return Err(Refusal::new(Rejection::TooLong, seq)
                    .with_arm(c.arm)
                    .with_values(
                        track.points.len() as f64,
                        self.settings.max_waypoints as f64,
                    ));
            }
        }
        for (i, t) in tracks.iter().enumerate() {
            let Some(t) = t else { continue };
            let (j, jump) = max_jump(&t.points[0].q, &measured[i]);
            if jump > self.settings.start_tolerance_rad {
                return Err(Refusal::new(Rejection::StartMismatch, seq)
                    .with_arm(ArmId::ALL[i])
                    .with_joint(j)
                    .with_values(t.points[0].q[j], measured[i][j]));
            }
        }
        let sequence = Sequence {
            id: seq,
            tracks,
            commands: commands.len() as u32,
        };
        self.check_collisions(&sequence, measured)?;
        Ok(sequence)
    }

    /// The path of both arms, at every waypoint time of either and at least every
    /// `collision_step_s`.
    pub fn check_collisions(
        &self,
        s: &Sequence,
        measured: &[JointVector; 2],
    ) -> Result<(), Refusal> {
        let mut times: Vec<f64> = s
            .tracks
            .iter()
            .flatten()
            .flat_map(|t| t.points.iter().map(|p| p.t))
            .collect();
        times.sort_by(f64::total_cmp);
        times.dedup();
        let step = self.settings.collision_step_s;
        let mut cursors = [0usize; 2];
        let mut check = |t: f64| -> Result<(), Refusal> {
            let mut q = *measured;
            for (i, tr) in s.tracks.iter().enumerate() {
                if let Some(tr) = tr {
                    let (d, c) = tr.sample(t, cursors[i]);
                    cursors[i] = c;
                    q[i] = d.q;
                }
            }
            let scene = SceneState {
                right: Some(&q[0]),
                left: Some(&q[1]),
                object: None,
            };
            let report = self
                .model
                .collision()
                .distances(&self.model, &scene)
                .map_err(|_| Refusal::new(Rejection::JointLimit, s.id).with_values(t, 0.0))?;
            if let Some(p) = report.min()
                && p.distance < self.settings.collision_margin_m
            {
                tracing::debug!(
                    "sequence {}: {} and {} at {:.3} m, t = {t:.3} s",
                    s.id,
                    p.a,
                    p.b,
                    p.distance
                );
                return Err(Refusal::new(Rejection::Collision, s.id).with_values(t, p.distance));
            }
            Ok(())
        };
        let mut prev: Option<f64> = None;
        for &t in &times {
            if let Some(p) = prev {
                let n = ((t - p) / step).ceil() as usize;
                for k in 1..n {
                    check(p + (t - p) * k as f64 / n as f64)?;
                }
            }
            check(t)?;
            prev = Some(t);
        }
        Ok(())
    }
}

/// The joint (0-based) with the largest |a - b|, and that difference.
pub fn max_jump(a: &JointVector, b: &JointVector) -> (usize, f64) {
    (0..DOF)
        .map(|j| (j, (a[j] - b[j]).abs()))
        .fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m })
}
