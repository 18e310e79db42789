//! Collision-free joint paths for one arm: checks of straight segments, RRT-Connect where the
//! straight move is blocked, and shortcutting of what it finds.
//!
//! Everything here is generic over the validity test, a function of one configuration (the
//! caller decides what the other arm, the object and the margins are), so the same planner
//! serves every step of a regrasp. Segments are checked at a fixed joint resolution, midpoints
//! first (a blocked segment is usually found after a few tests), and every path returned
//! passes that check segment by segment.

use crate::arm::{ArmModel, DOF, JointVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// How finely segments are checked and how long the search may run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionOptions {
    /// Largest joint step (rad) between two checked configurations of a segment.
    pub resolution_rad: f64,
    /// Largest joint step (rad) by which a tree grows towards a sample.
    pub step_rad: f64,
    /// Samples drawn before the search gives up.
    pub max_samples: usize,
    /// Shortcut attempts on a path found.
    pub shortcut_attempts: usize,
    /// Seed of the sampler (the search is deterministic for a seed).
    pub seed: u64,
}

impl Default for MotionOptions {
    fn default() -> Self {
        MotionOptions {
            resolution_rad: 0.01,
            step_rad: 0.3,
            max_samples: 4000,
            shortcut_attempts: 100,
            seed: 1,
        }
    }
}

impl MotionOptions {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), MotionError> {
        let positive = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(MotionError::Option { key, value: v })
            }
        };
        positive("resolution_rad", self.resolution_rad)?;
        positive("step_rad", self.step_rad)?;
        if self.max_samples == 0 {
            return Err(MotionError::Option {
                key: "max_samples",
                value: 0.0,
            });
        }
        Ok(())
    }
}

/// Why no path was found.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MotionError {
    #[error("motion option `{key}` = {value} is out of range")]
    Option { key: &'static str, value: f64 },
    #[error("the start configuration is in collision or outside the limits")]
    StartInvalid,
    #[error("the goal configuration is in collision or outside the limits")]
    GoalInvalid,
    #[error("no collision-free path found in {samples} samples")]
    NotFound { samples: usize },
}

/// Counters of one search.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MotionStats {
    /// Validity tests run.
    pub checks: usize,
    /// Samples drawn.
    pub samples: usize,
    /// Waypoints of the path before shortcutting.
    pub raw_waypoints: usize,
}

fn max_step(a: &JointVector, b: &JointVector) -> f64 {
    (0..DOF).map(|j| (a[j] - b[j]).abs()).fold(0.0, f64::max)
}

fn lerp(a: &JointVector, b: &JointVector, s: f64) -> JointVector {
    std::array::from_fn(|j| a[j] + s * (b[j] - a[j]))
}

/// Whether the straight segment `a`–`b` is valid at every configuration `resolution` apart
/// (ends included), testing in bisection order (ends, middle, quarters, ...).
pub fn segment_is_free(
    a: &JointVector,
    b: &JointVector,
    resolution: f64,
    valid: &mut impl FnMut(&JointVector) -> bool,
) -> bool {
    if !valid(a) || !valid(b) {
        return false;
    }
    let n = (max_step(a, b) / resolution).ceil().max(1.0) as usize;
    // the interior points k = 1..n-1, coarse to fine (k ≈ odd·n/2^l), then any rounding missed
    let mut done = vec![false; n + 1];
    let mut level = 2usize;
    while level <= 2 * n {
        for odd in (1..level).step_by(2) {
            let k = (odd * n + level / 2) / level;
            if k > 0
                && k < n
                && !std::mem::replace(&mut done[k], true)
                && !valid(&lerp(a, b, k as f64 / n as f64))
            {
                return false;
            }
        }
        level *= 2;
    }
    (1..n).all(|k| done[k] || valid(&lerp(a, b, k as f64 / n as f64)))
}

/// Whether every segment of `path` is free.
pub fn path_is_free(
    path: &[JointVector],
    resolution: f64,
    valid: &mut impl FnMut(&JointVector) -> bool,
) -> bool {
    match path {
        [] => true,
        [q] => valid(q),
        _ => path
            .windows(2)
            .all(|w| segment_is_free(&w[0], &w[1], resolution, valid)),
    }
}

/// One RRT: nodes and their parents.
struct Tree {
    nodes: Vec<JointVector>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: JointVector) -> Self {
        Tree {
            nodes: vec![root],
            parent: vec![0],
        }
    }

    fn nearest(&self, q: &JointVector) -> usize {
        let d2 = |n: &JointVector| (0..DOF).map(|j| (n[j] - q[j]).powi(2)).sum::<f64>();
        let mut best = (0, f64::INFINITY);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = d2(n);
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }

    fn push(&mut self, q: JointVector, parent: usize) -> usize {
        self.nodes.push(q);
        self.parent.push(parent);
        self.nodes.len() - 1
    }

    /// Root → node `i`.
    fn path_to(&self, mut i: usize) -> Vec<JointVector> {
        let mut out = vec![self.nodes[i]];
        while i != 0 {
            i = self.parent[i];
            out.push(self.nodes[i]);
        }
        out.reverse();
        out
    }
}

enum Grow {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

/// One step from the tree's node nearest `target` towards it (at most `step`).
fn extend(
    tree: &mut Tree,
    target: &JointVector,
    opts: &MotionOptions,
    valid: &mut impl FnMut(&JointVector) -> bool,
) -> Grow {
    let near = tree.nearest(target);
    let from = tree.nodes[near];
    let d = max_step(&from, target);
    let (to, reached) = if d <= opts.step_rad {
        (*target, true)
    } else {
        (lerp(&from, target, opts.step_rad / d), false)
    };
    if !segment_is_free(&from, &to, opts.resolution_rad, valid) {
        return Grow::Trapped;
    }
    let i = tree.push(to, near);
    if reached {
        Grow::Reached(i)
    } else {
        Grow::Advanced(i)
    }
}

/// Grows the tree towards `target` until it reaches it or is blocked.
fn connect(
    tree: &mut Tree,
    target: &JointVector,
    opts: &MotionOptions,
    valid: &mut impl FnMut(&JointVector) -> bool,
) -> Grow {
    loop {
        match extend(tree, target, opts, valid) {
            Grow::Advanced(_) => continue,
            other => return other,
        }
    }
}

/// RRT-Connect (Kuffner and LaValle, 2000) from `start` to `goal` within `arm`'s joint limits,
/// then shortcut: a valid path whose first and last waypoints are `start` and `goal`.
pub fn plan_path(
    arm: &ArmModel,
    start: &JointVector,
    goal: &JointVector,
    opts: &MotionOptions,
    valid: &mut impl FnMut(&JointVector) -> bool,
) -> Result<(Vec<JointVector>, MotionStats), MotionError> {
    opts.validate()?;
    let mut stats = MotionStats::default();
    let mut counted = |q: &JointVector| {
        stats.checks += 1;
        arm.within_limits(q) && valid(q)
    };
    if !counted(start) {
        return Err(MotionError::StartInvalid);
    }
    if !counted(goal) {
        return Err(MotionError::GoalInvalid);
    }
    let path = if segment_is_free(start, goal, opts.resolution_rad, &mut counted) {
        vec![*start, *goal]
    } else {
        let mut rng = StdRng::seed_from_u64(opts.seed);
        let mut a = Tree::new(*start);
        let mut b = Tree::new(*goal);
        // whether `a` is the start's tree
        let mut a_is_start = true;
        let mut found = None;
        for _ in 0..opts.max_samples {
            stats.samples += 1;
            let sample: JointVector =
                std::array::from_fn(|j| rng.random_range(arm.lower[j]..=arm.upper[j]));
            if let Grow::Advanced(i) | Grow::Reached(i) =
                extend(&mut a, &sample, opts, &mut counted)
            {
                let q = a.nodes[i];
                if let Grow::Reached(k) = connect(&mut b, &q, opts, &mut counted) {
                    found = Some((i, k));
                    break;
                }
            }
            std::mem::swap(&mut a, &mut b);
            a_is_start = !a_is_start;
        }
        let Some((ia, ib)) = found else {
            return Err(MotionError::NotFound {
                samples: stats.samples,
            });
        };
        let (mut from_a, mut from_b) = (a.path_to(ia), b.path_to(ib));
        if !a_is_start {
            std::mem::swap(&mut from_a, &mut from_b);
        }
        // from_a: start → meeting node; from_b: goal → the same node
        from_b.reverse();
        from_a.extend(from_b.into_iter().skip(1));
        stats.raw_waypoints = from_a.len();
        shortcut(from_a, opts, &mut rng, &mut counted)
    };
    if stats.raw_waypoints == 0 {
        stats.raw_waypoints = path.len();
    }
    Ok((path, stats))
}

/// Random shortcuts: joins two points of the path (on any segments) by a straight segment when
/// it is free, then drops waypoints whose neighbours see each other.
fn shortcut(
    mut path: Vec<JointVector>,
    opts: &MotionOptions,
    rng: &mut StdRng,
    valid: &mut impl FnMut(&JointVector) -> bool,
) -> Vec<JointVector> {
    for _ in 0..opts.shortcut_attempts {
        if path.len() < 3 {
            break;
        }
        let n = path.len() - 1;
        let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
        let (i, j) = (i.min(j), i.max(j));
        if j <= i {
            continue;
        }
        let (si, sj) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
        let a = lerp(&path[i], &path[i + 1], si);
        let b = lerp(&path[j], &path[j + 1], sj);
        if segment_is_free(&a, &b, opts.resolution_rad, valid) {
            let mut next = Vec::with_capacity(path.len());
            next.extend_from_slice(&path[..=i]);
            next.push(a);
            next.push(b);
            next.extend_from_slice(&path[j + 1..]);
            next.dedup_by(|x, y| max_step(x, y) < 1e-12);
            path = next;
        }
    }
    // drop the waypoints that a straight segment can skip
    let mut k = 1;
    while k + 1 < path.len() {
        if segment_is_free(&path[k - 1], &path[k + 1], opts.resolution_rad, valid) {
            path.remove(k);
        } else {
            k += 1;
        }
    }
    path
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RobotModel;
    use crate::arm::Side;

    /// A wall in joint space: joints 0 and 1 may not both lie in a box around the middle.
    fn wall(q: &JointVector) -> bool {
        !(q[0].abs() < 0.5 && q[1].abs() < 1.5)
    }

    #[test]
    fn a_segment_check_tests_every_step_and_finds_a_thin_obstacle() {
        let a = [0.0; DOF];
        let mut b = [0.0; DOF];
        b[0] = 1.0;
        let mut seen = Vec::new();
        assert!(segment_is_free(&a, &b, 0.1, &mut |q| {
            seen.push(q[0]);
            true
        }));
        seen.sort_by(f64::total_cmp);
        seen.dedup();
        assert_eq!(seen.len(), 11, "{seen:?}");
        // an obstacle 0.01 wide between two check points of a coarser pass is still found at
        // the requested resolution
        let thin = |q: &JointVector| !(q[0] > 0.695 && q[0] < 0.705);
        assert!(!segment_is_free(&a, &b, 0.01, &mut |q| thin(q)));
    }

    #[test]
    fn rrt_connect_goes_around_a_wall_and_every_segment_is_free() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let mut start = [0.0; DOF];
        start[0] = -1.0;
        let mut goal = [0.0; DOF];
        goal[0] = 1.0;
        let opts = MotionOptions::default();
        let mut v = |q: &JointVector| wall(q);
        assert!(!segment_is_free(&start, &goal, 0.01, &mut v));
        let (path, stats) = plan_path(arm, &start, &goal, &opts, &mut v).unwrap();
        assert_eq!(path.first(), Some(&start));
        assert_eq!(path.last(), Some(&goal));
        assert!(path.len() >= 3, "{path:?}");
        assert!(path_is_free(&path, 0.01, &mut v));
        assert!(path.iter().all(|q| arm.within_limits(q)));
        assert!(stats.samples > 0 && stats.checks > 0);
        // deterministic for a seed
        let (again, _) = plan_path(arm, &start, &goal, &opts, &mut v).unwrap();
        assert_eq!(path, again);
    }

    #[test]
    fn a_free_straight_move_is_kept_straight_and_blocked_ends_are_named() {
        let m = RobotModel::default_herb();
        let arm = m.arm(Side::Right);
        let start = [0.0; DOF];
        let mut goal = start;
        goal[3] = 1.0;
        let opts = MotionOptions::default();
        let (path, _) = plan_path(arm, &start, &goal, &opts, &mut |_| true).unwrap();
        assert_eq!(path, vec![start, goal]);
        let mut v = |q: &JointVector| wall(q);
        let mut inside = [0.0; DOF];
        inside[0] = 0.1;
        assert_eq!(
            plan_path(arm, &inside, &goal, &opts, &mut v).unwrap_err(),
            MotionError::StartInvalid
        );
        assert_eq!(
            plan_path(arm, &[0.7; DOF], &inside, &opts, &mut v).unwrap_err(),
            MotionError::GoalInvalid
        );
        // a goal enclosed by obstacles: the search gives up after its samples
        let mut enclosed = |q: &JointVector| (q[0] - 2.0).abs() > 0.1 || (q[0] - 2.0).abs() < 0.05;
        let mut g = [0.0; DOF];
        g[0] = 2.0;
        let small = MotionOptions {
            max_samples: 200,
            ..opts
        };
        assert_eq!(
            plan_path(arm, &start, &g, &small, &mut enclosed).unwrap_err(),
            MotionError::NotFound { samples: 200 }
        );
        let bad = MotionOptions {
            step_rad: f64::NAN,
            ..opts
        };
        assert!(
            plan_path(arm, &start, &goal, &bad, &mut |_| true)
                .unwrap_err()
                .to_string()
                .contains("step_rad")
        );
    }
}
