//! Where the taker sets the object down: a goal region on its side of the table.
//!
//! The object goes back on the table standing as it stood before the regrasp (its initial
//! rotation, turned about the vertical), a small gap above the top so that it is let go rather
//! than pressed in. Candidates are a grid over the region times turns about the vertical; the
//! one kept is reachable at the release pose and `lift_m` above it, with both clear of
//! everything, and nearest the taker's configuration at the handover (the paper's
//! largest-joint-displacement metric).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use robot::{IkOptions, JointVector, RobotModel, Side};

/// A rectangle of the table top (torso x, y; m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlaceRegion {
    pub center: [f64; 2],
    pub half_size: [f64; 2],
}

impl PlaceRegion {
    /// Whether the point (x, y) lies in the region (within `tolerance` of it).
    pub fn contains(&self, x: f64, y: f64, tolerance: f64) -> bool {
        (x - self.center[0]).abs() <= self.half_size[0] + tolerance
            && (y - self.center[1]).abs() <= self.half_size[1] + tolerance
    }
}

/// Where and how the object is set down.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaceOptions {
    /// The right arm's goal region (it sets the object down there when it takes it).
    pub right: PlaceRegion,
    /// The left arm's goal region.
    pub left: PlaceRegion,
    /// Height (m) above the release pose from which the object is lowered straight down.
    pub lift_m: f64,
    /// Gap (m) between the object and the table top when the hand lets go; raised in 5 mm
    /// steps up to `max_release_gap_m` where the fingers would come too near the table.
    pub release_gap_m: f64,
    pub max_release_gap_m: f64,
    /// Candidate points per axis of the region.
    pub grid: usize,
    /// Candidate turns of the object about the vertical (evenly over a full turn).
    pub turns: usize,
}

impl Default for PlaceOptions {
    fn default() -> Self {
        PlaceOptions {
            right: PlaceRegion {
                center: [0.85, -0.40],
                half_size: [0.12, 0.15],
            },
            left: PlaceRegion {
                center: [0.85, 0.40],
                half_size: [0.12, 0.15],
            },
            lift_m: 0.08,
            release_gap_m: 0.005,
            max_release_gap_m: 0.015,
            grid: 3,
            turns: 8,
        }
    }
}

impl PlaceOptions {
    /// The goal region of `side`.
    pub fn region(&self, side: Side) -> &PlaceRegion {
        match side {
            Side::Right => &self.right,
            Side::Left => &self.left,
        }
    }

    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), (&'static str, f64)> {
        for (key, r) in [("place.right", &self.right), ("place.left", &self.left)] {
            let ok = r.center.iter().all(|v| v.is_finite())
                && r.half_size.iter().all(|v| v.is_finite() && *v >= 0.0);
            if !ok {
                return Err((key, r.half_size[0]));
            }
        }
        let nonneg = |key, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((key, v))
            }
        };
        nonneg("place.lift_m", self.lift_m)?;
        nonneg("place.release_gap_m", self.release_gap_m)?;
        if self.max_release_gap_m.is_nan() || self.max_release_gap_m < self.release_gap_m {
            return Err(("place.max_release_gap_m", self.max_release_gap_m));
        }
        if self.grid == 0 {
            return Err(("place.grid", 0.0));
        }
        if self.turns == 0 {
            return Err(("place.turns", 0.0));
        }
        Ok(())
    }
}

/// The chosen placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// The taker `lift_m` above the release pose.
    pub q_above: JointVector,
    /// The taker at the release pose.
    pub q_release: JointVector,
    /// `torso <- box` of the object when let go.
    pub object: Isometry3<f64>,
}

/// What the candidate search needs to know of the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaceInput {
    /// The taker.
    pub side: Side,
    /// Its configuration holding the object (at the handover).
    pub q_from: JointVector,
    /// `hand <- box` of the held object.
    pub object_in_hand: Isometry3<f64>,
    /// The rotation it stood with on the table (`torso <- box`).
    pub upright: Matrix3<f64>,
    pub half_extents: Vector3<f64>,
    /// Height of the table top (m).
    pub table_top_z: f64,
}

fn max_displacement(a: &JointVector, b: &JointVector) -> f64 {
    (0..7).map(|j| (a[j] - b[j]).abs()).fold(0.0, f64::max)
}

/// The object poses to try, nearest the region's centre first.
pub fn candidate_poses(
    input: &PlaceInput,
    region: &PlaceRegion,
    opts: &PlaceOptions,
) -> Vec<Isometry3<f64>> {
    let axis = |c: f64, h: f64| -> Vec<f64> {
        let n = opts.grid;
        if n == 1 {
            return vec![c];
        }
        (0..n)
            .map(|i| c - h + 2.0 * h * i as f64 / (n - 1) as f64)
            .collect()
    };
    let mut points: Vec<(f64, f64)> = axis(region.center[0], region.half_size[0])
        .into_iter()
        .flat_map(|x| {
            axis(region.center[1], region.half_size[1])
                .into_iter()
                .map(move |y| (x, y))
        })
        .collect();
    let from_centre = |p: &(f64, f64)| (p.0 - region.center[0]).hypot(p.1 - region.center[1]);
    points.sort_by(|a, b| from_centre(a).total_cmp(&from_centre(b)));
    let mut out = Vec::with_capacity(points.len() * opts.turns);
    for (x, y) in points {
        for k in 0..opts.turns {
            let yaw = std::f64::consts::TAU * k as f64 / opts.turns as f64;
            let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix() * input.upright;
            // the half height of the turned box along the vertical is that of the upright one
            let half_h: f64 = (0..3)
                .map(|k| input.half_extents[k] * r[(2, k)].abs())
                .sum();
            let z = input.table_top_z + half_h + opts.release_gap_m;
            out.push(Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_matrix(&r),
            ));
        }
    }
    out
}

/// What a placement search tried, when it found none.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlaceSearch {
    /// Candidate poses.
    pub candidates: usize,
    /// Out of reach (above or at the release pose).
    pub unreachable: usize,
    /// Reached but not clear of everything.
    pub blocked: usize,
}

impl std::fmt::Display for PlaceSearch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} candidates: {} out of reach, {} blocked",
            self.candidates, self.unreachable, self.blocked
        )
    }
}

/// The best placement (see the module docs), given the validity tests of the release pose
/// (`valid_release`: the object being set down) and of the pose above it (`valid_above`).
pub fn find_placement(
    model: &RobotModel,
    input: &PlaceInput,
    opts: &PlaceOptions,
    valid_release: impl Fn(&JointVector) -> bool,
    valid_above: impl Fn(&JointVector) -> bool,
) -> Result<Placement, PlaceSearch> {
    let region = opts.region(input.side);
    let hand_of_object = input.object_in_hand.inverse();
    let ik = IkOptions::default();
    let mut best: Option<(f64, Placement)> = None;
    let mut search = PlaceSearch::default();
    for object in candidate_poses(input, region, opts) {
        search.candidates += 1;
        let hand = object * hand_of_object;
        let mut above = hand;
        above.translation.vector.z += opts.lift_m;
        let Ok(a) = model.solve_ik(input.side, &above, &input.q_from, &ik) else {
            search.unreachable += 1;
            continue;
        };
        let cost = max_displacement(&a.q, &input.q_from);
        if best.as_ref().is_some_and(|(c, _)| *c <= cost) {
            continue;
        }
        if !valid_above(&a.q) {
            search.blocked += 1;
            continue;
        }
        // the lowest release height whose pose is reached and clear
        let mut reached = false;
        let mut found = None;
        let mut gap = 0.0;
        while gap <= opts.max_release_gap_m - opts.release_gap_m + 1e-12 {
            let lift = Translation3::new(0.0, 0.0, gap);
            if let Ok(r) = model.solve_ik(input.side, &(lift * hand), &a.q, &ik) {
                reached = true;
                if valid_release(&r.q) {
                    found = Some((r.q, lift * object));
                    break;
                }
            }
            gap += 0.005;
        }
        let Some((q_release, object)) = found else {
            if reached {
                search.blocked += 1;
            } else {
                search.unreachable += 1;
            }
            continue;
        };
        best = Some((
            cost,
            Placement {
                q_above: a.q,
                q_release,
                object,
            },
        ));
    }
    best.map(|(_, p)| p).ok_or(search)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input() -> PlaceInput {
        let m = RobotModel::default_herb();
        PlaceInput {
            side: Side::Left,
            q_from: m.arm(Side::Left).home,
            // a can 12 cm tall held 2 cm in front of the palm, its axis along the hand's x
            object_in_hand: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.02),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
            ),
            upright: Matrix3::identity(),
            half_extents: Vector3::new(0.03, 0.03, 0.06),
            table_top_z: 0.55,
        }
    }

    #[test]
    fn candidates_stand_upright_in_the_region_just_above_the_table() {
        let opts = PlaceOptions::default();
        let inp = input();
        let c = candidate_poses(&inp, &opts.left, &opts);
        assert_eq!(c.len(), 9 * 8);
        let first = c[0].translation.vector;
        assert_eq!((first.x, first.y), (0.85, 0.40), "the centre first");
        for p in &c {
            let t = p.translation.vector;
            assert!(opts.left.contains(t.x, t.y, 1e-12));
            assert!((t.z - (0.55 + 0.06 + 0.005)).abs() < 1e-12, "{t}");
            // upright: the box's z stays vertical
            let z = p.rotation * Vector3::z();
            assert!((z.z - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn the_placement_reaches_the_region_and_is_the_nearest_valid_one() {
        let m = RobotModel::default_herb();
        let opts = PlaceOptions::default();
        let inp = input();
        let p = find_placement(&m, &inp, &opts, |_| true, |_| true).expect("a placement");
        let arm = m.arm(Side::Left);
        let hand = arm.fk(&p.q_release).unwrap();
        let obj = hand * inp.object_in_hand;
        assert!((obj.translation.vector - p.object.translation.vector).norm() < 1e-6);
        let t = p.object.translation.vector;
        assert!(opts.left.contains(t.x, t.y, 1e-9), "{t}");
        let above = arm.fk(&p.q_above).unwrap().translation.vector;
        assert!((above - hand.translation.vector - Vector3::new(0.0, 0.0, 0.08)).norm() < 1e-6);
        // nothing valid: no placement
        let none = find_placement(&m, &inp, &opts, |_| false, |_| true).unwrap_err();
        assert_eq!(none.candidates, 72);
        assert!(none.blocked > 0, "{none}");
        // a region out of reach: none either
        let far = PlaceOptions {
            left: PlaceRegion {
                center: [3.0, 3.0],
                half_size: [0.1, 0.1],
            },
            ..opts
        };
        let none = find_placement(&m, &inp, &far, |_| true, |_| true).unwrap_err();
        assert_eq!((none.unreachable, none.blocked), (72, 0), "{none}");
    }
}
