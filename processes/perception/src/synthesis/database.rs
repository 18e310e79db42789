//! The nearest-neighbour grasp database (paper IV-B, third stage): per class, training grasp
//! points in the *estimated* object frame ([`super::orientation`], the same estimate run on
//! the training clouds, so training and test frames agree), each with the annotated hand
//! rotations (`object <- hand`) at that point, in a k-d tree.
//!
//! # Choosing and correcting with the approach direction
//!
//! A query gives the grasp point and, when the cloud has enough points around it, the
//! approach the surface suggests: minus the normal of the best-fit plane of C^G within a few
//! centimetres of the point (the paper's "orthogonal vector to the best-fit plane near the
//! grasping point"). Among the rotations of the `neighbours` nearest samples the one with the
//! highest score wins:
//!
//! `score = cos(angle(hand z, suggested approach)) − distance / distance_scale_m`
//!
//! (only the distance term without a suggested approach; ties go to the nearer sample). If the
//! winner's approach is within `correct_below_deg` of the suggested one, the winner is turned
//! by the smallest rotation that puts its approach on the suggested one (removing the
//! database's discretisation on curved surfaces); a larger disagreement means the annotation
//! approaches this part at an angle to the surface (e.g. across a box's narrow face) and the
//! annotated rotation is kept as it is.
//!
//! # Equally good rolls
//!
//! An annotation that lists one approach at several rolls says the hand may turn about its
//! approach (a can's lid takes the hand at any roll). The match reports that as
//! [`DatabaseMatch::roll_symmetry`] `n`: the winning sample lists the winner turned by every
//! multiple of 2π/n about its approach, so the planner may choose among those rolls (to keep two
//! hands on one object clear of each other) without leaving the annotation.

use glam::{Quat, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::num::NonZeroUsize;

/// One training grasp point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspSample {
    /// The point in the estimated object frame (m).
    pub point: [f32; 3],
    /// Annotated hand rotations at the point, `object <- hand`, quaternions `[x, y, z, w]`.
    pub rotations: Vec<[f32; 4]>,
}

/// How queries choose among the neighbours.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QueryParams {
    /// Nearest samples whose rotations compete.
    pub neighbours: usize,
    /// Distance (m) that costs as much score as a full turn of the approach costs 1.
    pub distance_scale_m: f32,
    /// Below this angle (deg) between the chosen and the suggested approach the rotation is
    /// turned onto the suggested approach.
    pub correct_below_deg: f32,
}

impl Default for QueryParams {
    fn default() -> Self {
        QueryParams {
            neighbours: 16,
            distance_scale_m: 0.02,
            correct_below_deg: 30.0,
        }
    }
}

/// The answer to a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DatabaseMatch {
    /// `object <- hand`.
    pub rotation: Quat,
    /// Distance from the query to the sample the rotation came from (m).
    pub distance: f32,
    /// Index of that sample.
    pub sample: usize,
    /// Angle between the chosen annotation's approach and the suggested one (rad), if any.
    pub approach_angle: Option<f32>,
    /// Whether the rotation was turned onto the suggested approach.
    pub corrected: bool,
    /// `n` ≥ 1: the sample lists the rotation turned about its approach by every multiple of
    /// 2π/n (1: only as it is). See the module documentation.
    pub roll_symmetry: u32,
}

/// How far (rad) a listed rotation may be from a roll of the winner to count as that roll.
pub const ROLL_MATCH_TOLERANCE: f32 = 0.035;

/// Largest `n` such that `rotations` holds `winner` turned about its own z by every multiple
/// of 2π/n (within [`ROLL_MATCH_TOLERANCE`]); 1 when it holds no such set.
pub fn roll_symmetry(winner: Quat, rotations: &[Quat]) -> u32 {
    let listed = |q: Quat| {
        rotations
            .iter()
            .any(|r| super::metric::rotation_angle(*r, q) < ROLL_MATCH_TOLERANCE)
    };
    // candidates: the count of listed rotations sharing the winner's approach, downwards
    let z = winner * Vec3::Z;
    let same_approach = rotations
        .iter()
        .filter(|r| (**r * Vec3::Z).dot(z) > ROLL_MATCH_TOLERANCE.cos())
        .count() as u32;
    (2..=same_approach)
        .rev()
        .find(|&n| {
            (1..n).all(|k| {
                let roll = Quat::from_rotation_z(std::f32::consts::TAU * k as f32 / n as f32);
                listed(winner * roll)
            })
        })
        .unwrap_or(1)
}

/// Why a database could not be built.
#[derive(Debug, thiserror::Error)]
pub enum DatabaseError {
    /// A sample has a non-finite point or no/invalid rotations.
    #[error("grasp sample {index}: {what}")]
    BadSample {
        /// Index of the sample.
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// The k-d tree could not be built.
    #[error("building the k-d tree: {0}")]
    Tree(String),
}

/// The grasp samples of one class and their k-d tree.
pub struct GraspDatabase {
    samples: Vec<GraspSample>,
    tree: Option<ImmutableKdTree<f32, 3>>,
}

impl std::fmt::Debug for GraspDatabase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraspDatabase")
            .field("samples", &self.samples.len())
            .finish()
    }
}

impl Clone for GraspDatabase {
    fn clone(&self) -> Self {
        // The samples were valid when this database was built.
        GraspDatabase::new(self.samples.clone()).unwrap_or(GraspDatabase {
            samples: Vec::new(),
            tree: None,
        })
    }
}

impl PartialEq for GraspDatabase {
    fn eq(&self, other: &Self) -> bool {
        self.samples == other.samples
    }
}

impl GraspDatabase {
    /// A database of `samples` (unit quaternions; each sample needs at least one).
    pub fn new(samples: Vec<GraspSample>) -> Result<GraspDatabase, DatabaseError> {
        for (index, s) in samples.iter().enumerate() {
            if !s.point.iter().all(|v| v.is_finite()) {
                return Err(DatabaseError::BadSample {
                    index,
                    what: format!("point {:?} is not finite", s.point),
                });
            }
            if s.rotations.is_empty() {
                return Err(DatabaseError::BadSample {
                    index,
                    what: "no hand rotation".into(),
                });
            }
            if let Some(q) = s.rotations.iter().find(|q| {
                let n = Quat::from_array(**q).length();
                !(n.is_finite() && (n - 1.0).abs() < 1e-2)
            }) {
                return Err(DatabaseError::BadSample {
                    index,
                    what: format!("rotation {q:?} is not a unit quaternion"),
                });
            }
        }
        let tree = if samples.is_empty() {
            None
        } else {
            let coords: Vec<[f32; 3]> = samples.iter().map(|s| s.point).collect();
            Some(
                ImmutableKdTree::new_from_slice(&coords)
                    .map_err(|e| DatabaseError::Tree(format!("{e:?}")))?,
            )
        };
        Ok(GraspDatabase { samples, tree })
    }

    /// The samples.
    pub fn samples(&self) -> &[GraspSample] {
        &self.samples
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The hand rotation (`object <- hand`) for a grasp at `point` (object frame), chosen and
    /// corrected with the suggested approach `approach` (object frame, unit; see the module
    /// documentation). `None` for an empty database.
    pub fn query(
        &self,
        point: Vec3,
        approach: Option<Vec3>,
        params: &QueryParams,
    ) -> Option<DatabaseMatch> {
        let tree = self.tree.as_ref()?;
        let k = NonZeroUsize::new(params.neighbours.max(1))?;
        let found = tree
            .query(&point.to_array())
            .nearest_n::<SquaredEuclidean<f32>>(k)
            .execute();
        let mut best: Option<(f32, Quat, f32, usize)> = None;
        for r in found {
            let d = r.distance.max(0.0).sqrt();
            let idx = r.item as usize;
            for q in &self.samples[idx].rotations {
                let q = Quat::from_array(*q).normalize();
                let mut score = -d / params.distance_scale_m.max(1e-6);
                if let Some(a) = approach {
                    score += (q * Vec3::Z).dot(a);
                }
                if best.is_none_or(|b| score > b.0) {
                    best = Some((score, q, d, idx));
                }
            }
        }
        let (_, mut rotation, distance, sample) = best?;
        let listed: Vec<Quat> = self.samples[sample]
            .rotations
            .iter()
            .map(|q| Quat::from_array(*q).normalize())
            .collect();
        let roll_symmetry = roll_symmetry(rotation, &listed);
        let mut approach_angle = None;
        let mut corrected = false;
        if let Some(a) = approach {
            let z = rotation * Vec3::Z;
            let angle = z.dot(a).clamp(-1.0, 1.0).acos();
            approach_angle = Some(angle);
            if angle < params.correct_below_deg.to_radians() {
                rotation = (Quat::from_rotation_arc(z, a) * rotation).normalize();
                corrected = true;
            }
        }
        Some(DatabaseMatch {
            rotation,
            distance,
            sample,
            approach_angle,
            corrected,
            roll_symmetry,
        })
    }
}

impl Serialize for GraspDatabase {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.samples.serialize(s)
    }
}

impl<'de> Deserialize<'de> for GraspDatabase {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let samples = Vec::<GraspSample>::deserialize(d)?;
        GraspDatabase::new(samples).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{FRAC_PI_2, PI, TAU};

    fn rolls(base: Quat, n: u32) -> Vec<Quat> {
        (0..n)
            .map(|k| base * Quat::from_rotation_z(TAU * k as f32 / n as f32))
            .collect()
    }

    #[test]
    fn roll_symmetry_counts_the_evenly_spaced_rolls_listed() {
        let base = Quat::from_rotation_x(PI); // approach straight down
        assert_eq!(roll_symmetry(base, &rolls(base, 12)), 12);
        // any of the listed rolls wins: the symmetry is the same from each
        assert_eq!(
            roll_symmetry(base * Quat::from_rotation_z(PI / 6.0), &rolls(base, 12)),
            12
        );
        assert_eq!(roll_symmetry(base, &rolls(base, 2)), 2);
        assert_eq!(roll_symmetry(base, &[base]), 1);
        // rolls 0, π/2, π but not 3π/2: only the half turn is a symmetry
        let three = [0.0, FRAC_PI_2, PI].map(|a| base * Quat::from_rotation_z(a));
        assert_eq!(roll_symmetry(base, &three), 2);
        // other approaches do not count
        let sides = [
            base,
            Quat::from_rotation_y(FRAC_PI_2),
            Quat::from_rotation_y(-FRAC_PI_2),
        ];
        assert_eq!(roll_symmetry(base, &sides), 1);
    }

    #[test]
    fn a_query_reports_the_roll_symmetry_of_its_sample() {
        let down = Quat::from_rotation_x(PI);
        let side = Quat::from_rotation_y(FRAC_PI_2);
        let q = |v: &[Quat]| v.iter().map(|q| q.to_array()).collect::<Vec<_>>();
        let db = GraspDatabase::new(vec![
            GraspSample {
                point: [0.0, 0.0, 0.1],
                rotations: q(&rolls(down, 12)),
            },
            GraspSample {
                point: [0.05, 0.0, 0.05],
                rotations: q(&[side]),
            },
        ])
        .unwrap();
        let params = QueryParams {
            neighbours: 1,
            ..QueryParams::default()
        };
        let lid = db
            .query(Vec3::new(0.0, 0.0, 0.1), Some(-Vec3::Z), &params)
            .unwrap();
        assert_eq!((lid.sample, lid.roll_symmetry), (0, 12));
        let body = db
            .query(Vec3::new(0.05, 0.0, 0.05), Some(-Vec3::X), &params)
            .unwrap();
        assert_eq!((body.sample, body.roll_symmetry), (1, 1));
    }
}
