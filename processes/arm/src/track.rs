//! A checked regrasp sequence as the control loop runs it: per arm, the waypoints of all its
//! commands joined into one track, interpolated by cubic Hermite segments (positions and
//! velocities at both ends), the hand linearly. Built (and allocated) on the command side;
//! the control loop only reads it.

use robot::JointVector;

/// Joints per arm.
pub const DOF: usize = 7;

/// One waypoint of a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Seconds from the start of the sequence.
    pub t: f64,
    /// Positions (rad).
    pub q: JointVector,
    /// Velocities (rad/s).
    pub qd: JointVector,
    /// Hand command, 0 open .. 1 closed.
    pub hand: f64,
    /// The regrasp step of the command this point came from.
    pub step: u32,
}

/// The desired state of one arm at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Desired {
    /// Positions (rad).
    pub q: JointVector,
    /// Velocities (rad/s).
    pub qd: JointVector,
    /// Hand command.
    pub hand: f64,
    /// Step of the segment.
    pub step: u32,
}

/// The waypoints of one arm in a sequence, times strictly increasing, at least one point.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Track {
    /// The points.
    pub points: Vec<TrackPoint>,
}

impl Track {
    /// Time of the first point (s).
    pub fn start(&self) -> f64 {
        self.points.first().map_or(0.0, |p| p.t)
    }

    /// Time of the last point (s).
    pub fn end(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.t)
    }

    /// The desired state at `t`, searching from segment `cursor` on (the control loop keeps
    /// it between calls, so a run costs O(1) per call); before the first point the first,
    /// after the last the last, both at rest. Returns the segment index for the next call.
    /// No allocation.
    pub fn sample(&self, t: f64, cursor: usize) -> (Desired, usize) {
        let pts = &self.points;
        let Some(first) = pts.first() else {
            return (Desired::default(), 0);
        };
        if t <= first.t || pts.len() == 1 {
            return (at_rest(first), 0);
        }
        let last = pts[pts.len() - 1];
        if t >= last.t {
            return (at_rest(&last), pts.len() - 1);
        }
        let mut i = cursor.min(pts.len() - 2);
        if pts[i].t > t {
            i = 0;
        }
        while i + 1 < pts.len() - 1 && pts[i + 1].t <= t {
            i += 1;
        }
        (hermite(&pts[i], &pts[i + 1], t), i)
    }
}

fn at_rest(p: &TrackPoint) -> Desired {
    Desired {
        q: p.q,
        qd: [0.0; DOF],
        hand: p.hand,
        step: p.step,
    }
}

/// Cubic Hermite interpolation between `a` and `b` at `t` (a.t <= t <= b.t, a.t < b.t).
pub fn hermite(a: &TrackPoint, b: &TrackPoint, t: f64) -> Desired {
    let h = b.t - a.t;
    let s = ((t - a.t) / h).clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    let d00 = (6.0 * s2 - 6.0 * s) / h;
    let d10 = 3.0 * s2 - 4.0 * s + 1.0;
    let d01 = (-6.0 * s2 + 6.0 * s) / h;
    let d11 = 3.0 * s2 - 2.0 * s;
    let mut out = Desired {
        hand: a.hand + (b.hand - a.hand) * s,
        step: b.step,
        ..Default::default()
    };
    for j in 0..DOF {
        out.q[j] = h00 * a.q[j] + h10 * h * a.qd[j] + h01 * b.q[j] + h11 * h * b.qd[j];
        out.qd[j] = d00 * a.q[j] + d10 * a.qd[j] + d01 * b.q[j] + d11 * b.qd[j];
    }
    out
}

/// A whole checked sequence: one optional track per arm (right, left). An arm without a track
/// holds where it is.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sequence {
    /// The sequence id (from its commands).
    pub id: u64,
    /// Right, left.
    pub tracks: [Option<Track>; 2],
    /// Commands it was built from.
    pub commands: u32,
}

impl Sequence {
    /// The time (s) at which the last track ends.
    pub fn end(&self) -> f64 {
        self.tracks
            .iter()
            .flatten()
            .map(Track::end)
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, q: f64, qd: f64) -> TrackPoint {
        TrackPoint {
            t,
            q: [q; DOF],
            qd: [qd; DOF],
            hand: t,
            step: 1,
        }
    }

    #[test]
    fn hermite_meets_the_waypoints_and_their_velocities() {
        let (a, b) = (pt(0.0, 0.0, 0.5), pt(2.0, 1.0, 0.0));
        let d = hermite(&a, &b, 0.0);
        assert!((d.q[0] - 0.0).abs() < 1e-12 && (d.qd[0] - 0.5).abs() < 1e-12);
        let d = hermite(&a, &b, 2.0);
        assert!((d.q[0] - 1.0).abs() < 1e-12 && d.qd[0].abs() < 1e-12);
        // a straight line stays one
        let d = hermite(&pt(0.0, 0.0, 1.0), &pt(1.0, 1.0, 1.0), 0.25);
        assert!((d.q[3] - 0.25).abs() < 1e-12 && (d.qd[3] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn sampling_holds_before_and_after_and_the_cursor_only_speeds_it_up() {
        let tr = Track {
            points: vec![pt(1.0, 0.0, 0.0), pt(2.0, 1.0, 0.0), pt(3.0, 0.5, 0.0)],
        };
        assert_eq!(tr.sample(0.0, 0).0.q[0], 0.0);
        assert_eq!(tr.sample(9.0, 0).0.q[0], 0.5);
        assert_eq!(tr.sample(9.0, 0).0.qd[0], 0.0);
        for &t in &[1.2, 1.9, 2.0, 2.5, 2.99] {
            let (a, _) = tr.sample(t, 0);
            let (b, _) = tr.sample(t, 1);
            assert_eq!(a, b, "t = {t}");
        }
        let (d, i) = tr.sample(1.5, 0);
        assert_eq!(i, 0);
        assert!((d.q[0] - 0.5).abs() < 1e-12);
    }
}
