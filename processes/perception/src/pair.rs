//! Pair selection (paper IV-A): among the good grasp points (P > 0.9, at least 5 cm above the
//! table), the two maximising `(P_i + P_j) / 2 · ‖p_i − p_j‖` (pixel distance), exactly.
//!
//! Not an O(N²) scan: the farthest candidate from any pixel is a vertex of the candidates'
//! convex hull, so `(P_i + P_max) / 2 · max_hull ‖p_i − h‖` bounds every pair containing `i`.
//! The hull's own pairs give a first incumbent; candidates are then visited by falling bound,
//! each scanned against all, until a bound no longer beats the incumbent. With the thousands of
//! candidates of a frame, a few dozen are scanned.

use glam::Vec3;

/// A good grasp point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Left-image pixel (column, row).
    pub pixel: [u32; 2],
    /// P(good grasp point).
    pub probability: f32,
    /// Its point (torso frame).
    pub point: Vec3,
}

/// The selected pair: indices into the candidates and the score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    /// First candidate.
    pub a: usize,
    /// Second candidate.
    pub b: usize,
    /// `(P_a + P_b) / 2 · ‖p_a − p_b‖`.
    pub score: f32,
}

fn score(c: &[Candidate], i: usize, j: usize) -> f32 {
    let dx = c[i].pixel[0] as f32 - c[j].pixel[0] as f32;
    let dy = c[i].pixel[1] as f32 - c[j].pixel[1] as f32;
    0.5 * (c[i].probability + c[j].probability) * (dx * dx + dy * dy).sqrt()
}

fn better(s: f32, i: usize, j: usize, best: &Option<Pair>) -> bool {
    // Ties go to the lexicographically smaller pair, so the result does not depend on order.
    let (i, j) = (i.min(j), i.max(j));
    match best {
        None => true,
        Some(b) => s > b.score || (s == b.score && (i, j) < (b.a, b.b)),
    }
}

/// The best pair by plain O(N²) enumeration: the reference [`select_pair`] is checked against.
pub fn select_pair_exhaustive(c: &[Candidate]) -> Option<Pair> {
    let mut best = None;
    for i in 0..c.len() {
        for j in i + 1..c.len() {
            let s = score(c, i, j);
            if better(s, i, j, &best) {
                best = Some(Pair {
                    a: i,
                    b: j,
                    score: s,
                });
            }
        }
    }
    best
}

/// The best pair (the same as [`select_pair_exhaustive`]), `None` with fewer than two
/// candidates. `order` is scratch.
pub fn select_pair(c: &[Candidate], order: &mut Vec<(f32, u32)>) -> Option<Pair> {
    if c.len() < 2 {
        return None;
    }
    let hull = convex_hull(c);
    let p_max = c.iter().map(|x| x.probability).fold(f32::MIN, f32::max);
    let mut best: Option<Pair> = None;
    for (k, &i) in hull.iter().enumerate() {
        for &j in &hull[k + 1..] {
            let s = score(c, i, j);
            if better(s, i, j, &best) {
                best = Some(Pair {
                    a: i.min(j),
                    b: i.max(j),
                    score: s,
                });
            }
        }
    }
    order.clear();
    for (i, x) in c.iter().enumerate() {
        let far2 = hull
            .iter()
            .map(|&h| {
                let dx = x.pixel[0] as f32 - c[h].pixel[0] as f32;
                let dy = x.pixel[1] as f32 - c[h].pixel[1] as f32;
                dx * dx + dy * dy
            })
            .fold(0.0, f32::max);
        // A hair above the bound so rounding never prunes the optimum.
        order.push((
            0.5 * (x.probability + p_max) * far2.sqrt() * (1.0 + 1e-5),
            i as u32,
        ));
    }
    order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
    for &(bound, i) in order.iter() {
        let i = i as usize;
        if best.is_some_and(|b| bound < b.score) {
            break;
        }
        for j in 0..c.len() {
            if j == i {
                continue;
            }
            let s = score(c, i, j);
            if better(s, i, j, &best) {
                best = Some(Pair {
                    a: i.min(j),
                    b: i.max(j),
                    score: s,
                });
            }
        }
    }
    best
}

/// How [`alternatives`] picks pairs beyond the paper's.
/// The candidate to grasp at in place of `c[i]`, an end of a selected pair: `inset_px` in
/// from it, towards the mean of the candidates within `2 · inset_px + 2` px (the nearest
/// candidate to that spot). The pair score pulls both points onto the very rim of the good
/// region, and the classifier's rim is a few pixels uncertain (`regrasp eval regrasp` found
/// most points outside the graspable regions 1-3 px from one): a few pixels in keeps the
/// hand on the part for a few millimetres of the pair's separation. `i` itself when no
/// candidate is near or `inset_px` is 0.
pub fn inset(c: &[Candidate], i: usize, inset_px: f32) -> usize {
    if inset_px.is_nan() || inset_px <= 0.0 {
        return i;
    }
    let at = |k: usize| glam::Vec2::new(c[k].pixel[0] as f32, c[k].pixel[1] as f32);
    let p = at(i);
    let r2 = (2.0 * inset_px + 2.0).powi(2);
    let near: Vec<usize> = (0..c.len())
        .filter(|&k| at(k).distance_squared(p) <= r2)
        .collect();
    let mean = near.iter().map(|&k| at(k)).sum::<glam::Vec2>() / near.len().max(1) as f32;
    let d = mean - p;
    let len = d.length();
    if len < 1e-3 {
        return i;
    }
    let target = p + d * (inset_px.min(len) / len);
    near.into_iter()
        .min_by(|&a, &b| {
            at(a)
                .distance_squared(target)
                .total_cmp(&at(b).distance_squared(target))
                .then(a.cmp(&b))
        })
        .unwrap_or(i)
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlternativeParams {
    /// Pairs wanted besides the best one.
    pub count: usize,
    /// The two points at least this far apart (m): two hands need room between their grasps.
    pub min_separation_m: f32,
    /// An alternative moves at least one hand at least this far (px) from its grasp in every
    /// pair chosen before it (a plain second-best pair is the best one shifted by a pixel).
    pub min_shift_px: f32,
    /// At most this many candidates are paired (the best of each cell of a grid coarse enough).
    pub max_candidates: usize,
}

impl Default for AlternativeParams {
    fn default() -> Self {
        AlternativeParams {
            count: 7,
            min_separation_m: 0.08,
            min_shift_px: 12.0,
            max_candidates: 300,
        }
    }
}

/// Pairs for the planner to fall back on when `best` (the paper's pair) cannot be grasped by
/// both hands at once: by falling score, with the two points `min_separation_m` apart, each
/// moving a hand `min_shift_px` from every pair before it (`best` included).
///
/// Candidates are thinned to at most `max_candidates` (the most probable of each grid cell),
/// then every pair of those is scored: O(M²) for M ≤ `max_candidates`, under a millisecond.
pub fn alternatives(c: &[Candidate], best: Option<Pair>, p: &AlternativeParams) -> Vec<Pair> {
    if p.count == 0 || c.len() < 2 {
        return Vec::new();
    }
    let kept = thin(c, p.max_candidates);
    let sep2 = p.min_separation_m * p.min_separation_m;
    let mut scored: Vec<Pair> = Vec::new();
    for (x, &i) in kept.iter().enumerate() {
        for &j in &kept[x + 1..] {
            if c[i].point.distance_squared(c[j].point) >= sep2 {
                scored.push(Pair {
                    a: i.min(j),
                    b: i.max(j),
                    score: score(c, i, j),
                });
            }
        }
    }
    scored.sort_unstable_by(|x, y| {
        y.score
            .total_cmp(&x.score)
            .then((x.a, x.b).cmp(&(y.a, y.b)))
    });
    let px = |i: usize, j: usize| {
        let dx = c[i].pixel[0] as f32 - c[j].pixel[0] as f32;
        let dy = c[i].pixel[1] as f32 - c[j].pixel[1] as f32;
        (dx * dx + dy * dy).sqrt()
    };
    // how far the hands move from pair q to pair r, the hands matched the closer way round
    let shift = |q: &Pair, r: &Pair| {
        let straight = px(q.a, r.a).max(px(q.b, r.b));
        let crossed = px(q.a, r.b).max(px(q.b, r.a));
        straight.min(crossed)
    };
    let mut chosen: Vec<Pair> = best.into_iter().collect();
    let before = chosen.len();
    for r in scored {
        if chosen.len() - before >= p.count {
            break;
        }
        if chosen.iter().all(|q| shift(q, &r) >= p.min_shift_px) {
            chosen.push(r);
        }
    }
    chosen.split_off(before)
}

/// Indices of at most `max` candidates: all of them when few, else the most probable in each
/// cell of the coarsest-needed power-of-two pixel grid.
fn thin(c: &[Candidate], max: usize) -> Vec<usize> {
    if c.len() <= max.max(2) {
        return (0..c.len()).collect();
    }
    let mut cell = 2u32;
    loop {
        let mut best: std::collections::HashMap<(u32, u32), usize> = Default::default();
        for (i, x) in c.iter().enumerate() {
            let key = (x.pixel[0] / cell, x.pixel[1] / cell);
            let e = best.entry(key).or_insert(i);
            if x.probability > c[*e].probability {
                *e = i;
            }
        }
        if best.len() <= max || cell >= 1 << 12 {
            let mut v: Vec<usize> = best.into_values().collect();
            v.sort_unstable();
            return v;
        }
        cell *= 2;
    }
}

/// Indices of the convex hull's vertices (Andrew's monotone chain; collinear points dropped).
fn convex_hull(c: &[Candidate]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..c.len()).collect();
    idx.sort_unstable_by_key(|&i| (c[i].pixel[0], c[i].pixel[1]));
    idx.dedup_by_key(|i| c[*i].pixel);
    if idx.len() < 3 {
        return idx;
    }
    let cross = |o: usize, a: usize, b: usize| {
        let (o, a, b) = (c[o].pixel, c[a].pixel, c[b].pixel);
        (a[0] as i64 - o[0] as i64) * (b[1] as i64 - o[1] as i64)
            - (a[1] as i64 - o[1] as i64) * (b[0] as i64 - o[0] as i64)
    };
    let mut hull: Vec<usize> = Vec::with_capacity(2 * idx.len());
    for pass in 0..2 {
        let start = hull.len();
        let it: Box<dyn Iterator<Item = &usize>> = if pass == 0 {
            Box::new(idx.iter())
        } else {
            Box::new(idx.iter().rev())
        };
        for &p in it {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Which candidate goes to which hand: the point farther from the left arm's base is the right
/// hand's (paper IV-A). Returns `(right, left)`.
pub fn assign_hands(a: Candidate, b: Candidate, left_base: Vec3) -> (Candidate, Candidate) {
    if a.point.distance_squared(left_base) >= b.point.distance_squared(left_base) {
        (a, b)
    } else {
        (b, a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::SplitMix;

    #[test]
    fn an_inset_point_moves_into_the_good_region() {
        // a 21 x 11 px block of good points, and a lone one far off
        let mut c: Vec<Candidate> = (0..11u32)
            .flat_map(|y| (0..21u32).map(move |x| [x + 10, y + 10]))
            .map(|pixel| Candidate {
                pixel,
                probability: 0.95,
                point: Vec3::ZERO,
            })
            .collect();
        c.push(Candidate {
            pixel: [100, 100],
            probability: 0.95,
            point: Vec3::ZERO,
        });
        let at = |px: [u32; 2]| c.iter().position(|x| x.pixel == px).unwrap();
        // the middle of the left edge moves 3 px right, the corner 3 px along the diagonal
        assert_eq!(c[inset(&c, at([10, 15]), 3.0)].pixel, [13, 15]);
        let corner = c[inset(&c, at([10, 10]), 3.0)].pixel;
        assert!(corner[0] > 10 && corner[1] > 10, "{corner:?}");
        let moved = (corner[0] - 10) as f32 * (corner[0] - 10) as f32
            + (corner[1] - 10) as f32 * (corner[1] - 10) as f32;
        assert!((moved.sqrt() - 3.0).abs() < 1.0, "{corner:?}");
        // a point inside stays put (its neighbours all around), as does a lone one, and 0 is off
        assert_eq!(inset(&c, at([20, 15]), 3.0), at([20, 15]));
        assert_eq!(inset(&c, c.len() - 1, 3.0), c.len() - 1);
        assert_eq!(inset(&c, at([10, 15]), 0.0), at([10, 15]));
    }

    fn random(n: usize, seed: u64) -> Vec<Candidate> {
        let mut rng = SplitMix::new(seed);
        let mut seen = std::collections::HashSet::new();
        let mut out = vec![];
        while out.len() < n {
            let px = [rng.below(200) as u32, rng.below(150) as u32];
            if seen.insert(px) {
                out.push(Candidate {
                    pixel: px,
                    probability: 0.9 + rng.below(1000) as f32 / 10_000.0,
                    point: Vec3::ZERO,
                });
            }
        }
        out
    }

    #[test]
    fn matches_the_exhaustive_search() {
        let mut order = vec![];
        for seed in 0..40 {
            for n in [2, 3, 5, 17, 120, 600] {
                let c = random(n, seed * 31 + n as u64);
                let fast = select_pair(&c, &mut order).unwrap();
                let slow = select_pair_exhaustive(&c).unwrap();
                assert_eq!((fast.a, fast.b), (slow.a, slow.b), "seed {seed} n {n}");
                assert_eq!(fast.score, slow.score);
            }
        }
        // Collinear and duplicate-free degenerate sets.
        let line: Vec<Candidate> = (0..30)
            .map(|k| Candidate {
                pixel: [k * 3, 7],
                probability: 0.95,
                point: Vec3::ZERO,
            })
            .collect();
        let p = select_pair(&line, &mut order).unwrap();
        assert_eq!((p.a, p.b), (0, 29));
        assert!(select_pair(&line[..1], &mut order).is_none());
    }

    fn at(pixel: [u32; 2], x: f32) -> Candidate {
        Candidate {
            pixel,
            probability: 0.95,
            point: Vec3::new(x, 0.0, 0.0),
        }
    }

    #[test]
    fn alternatives_are_far_enough_apart_and_move_a_hand() {
        // a row of points 1 cm apart (1 px per cm)
        let c: Vec<Candidate> = (0..40).map(|k| at([k, 0], k as f32 * 0.01)).collect();
        let mut order = vec![];
        let best = select_pair(&c, &mut order);
        assert_eq!(best.map(|b| (b.a, b.b)), Some((0, 39)));
        let p = AlternativeParams {
            count: 2,
            min_separation_m: 0.30,
            min_shift_px: 5.0,
            max_candidates: 600,
        };
        let alt = alternatives(&c, best, &p);
        assert_eq!(alt.len(), 2);
        let mut all = vec![best.unwrap()];
        for r in &alt {
            assert!(c[r.a].point.distance(c[r.b].point) >= 0.30 - 1e-6);
            for q in &all {
                let moved =
                    |i: usize, j: usize| (c[i].pixel[0] as i64 - c[j].pixel[0] as i64).abs();
                let m = moved(q.a, r.a)
                    .max(moved(q.b, r.b))
                    .min(moved(q.a, r.b).max(moved(q.b, r.a)));
                assert!(m >= 5, "{q:?} {r:?}");
            }
            assert!(r.score <= all.last().unwrap().score);
            all.push(*r);
        }
        // none far enough apart: none
        let none = alternatives(&c[..10], select_pair(&c[..10], &mut order), &p);
        assert!(none.is_empty());
        assert!(alternatives(&c, best, &AlternativeParams { count: 0, ..p }).is_empty());
    }

    #[test]
    fn thinning_keeps_the_most_probable_of_each_cell() {
        let mut c: Vec<Candidate> = (0..1000).map(|k| at([k % 100, k / 100], 0.0)).collect();
        c[5].probability = 0.99;
        let kept = thin(&c, 300);
        assert!(kept.len() <= 300 && kept.len() > 50, "{}", kept.len());
        assert!(kept.contains(&5));
        assert_eq!(thin(&c[..10], 300), (0..10).collect::<Vec<_>>());
    }

    #[test]
    fn the_farther_point_from_the_left_arm_goes_right() {
        let left = Vec3::new(0.35, 0.22, 0.9);
        let near = Candidate {
            pixel: [0, 0],
            probability: 1.0,
            point: Vec3::new(0.6, 0.1, 0.8),
        };
        let far = Candidate {
            pixel: [1, 0],
            probability: 1.0,
            point: Vec3::new(0.6, -0.2, 0.8),
        };
        assert_eq!(assign_hands(near, far, left), (far, near));
        assert_eq!(assign_hands(far, near, left), (far, near));
    }
}
