//! A proof that no arm angle puts both middle joints (J2 and J6) within their limits, so
//! no sweep of the arm angle, however dense, can find a solution, and [`IkSolver::solve`]
//! skips its dense fallback sweep.
//!
//! Of the solves that fail their first sweep, nearly all fail the fallback too (in one
//! problem's paper-grid brute force, 43 of 291,537), and the fallback costs some 14 times the
//! first sweep (360 arm angles, subdivided where joints jump): there it took 86% of the
//! search's time. This test costs a small fraction of a first sweep.
//!
//! cos t2 of the shoulder's Euler triple is `−g3[2,2] / (sin α1 sin α2)` and the wrist's
//! `−h[2,2] / (sin α5 sin α6)`. Frame 3 turns about the shoulder–wrist axis with the arm
//! angle ψ, its columns affine in (cos ψ, sin ψ), so both cosines are `C + α cos ψ + β sin ψ`.
//! Each middle joint is `±t2 − offset` with `t2 = acos(cos t2)`, so its limits (every
//! 2π-equivalent, either sign, as the sweep fits them) admit a union of cosine intervals.
//! Over each of [`ARCS`] arcs of ψ the range of each cosine is exact; an arc where either
//! range misses its admitted intervals holds no solution of any branch. The intervals are
//! widened by [`ANGLE_MARGIN`] and [`COSINE_MARGIN`] so that rounding can only make the
//! proof fail, never make it wrong.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Vector3};

use super::{Elbow, IkOptions, IkSolver, Target};
use crate::arm::JointVector;
use crate::math::Frame;

/// Arcs of ψ tested.
const ARCS: usize = 64;
/// Widening of the joint limits (rad) before they become cosine intervals.
const ANGLE_MARGIN: f64 = 1e-6;
/// Widening of the cosine intervals and ranges, beyond the rounding of their arithmetic.
const COSINE_MARGIN: f64 = 1e-9;

/// `C + α cos ψ + β sin ψ`.
#[derive(Debug, Clone, Copy)]
struct Sinusoid {
    c: f64,
    alpha: f64,
    beta: f64,
}

impl Sinusoid {
    #[cfg(test)]
    fn at(&self, psi: f64) -> f64 {
        self.c + self.alpha * psi.cos() + self.beta * psi.sin()
    }

    /// The range over the arc from `a` to `b` (`a < b ≤ a + 2π`): the ends, and the extrema
    /// `C ± R` where their angles fall inside.
    #[cfg(test)]
    fn range(&self, a: f64, b: f64) -> (f64, f64) {
        self.range_between((a, a.sin_cos()), (b, b.sin_cos()))
    }

    /// [`Sinusoid::range`] with the ends' sines and cosines given: `(angle, (sin, cos))`.
    fn range_between(
        &self,
        (a, (sa, ca)): (f64, (f64, f64)),
        (b, (sb, cb)): (f64, (f64, f64)),
    ) -> (f64, f64) {
        let va = self.c + self.alpha * ca + self.beta * sa;
        let vb = self.c + self.alpha * cb + self.beta * sb;
        let (mut lo, mut hi) = (va.min(vb), va.max(vb));
        let r = self.alpha.hypot(self.beta);
        let phi = self.beta.atan2(self.alpha);
        let inside = |x: f64| (x - a).rem_euclid(TAU) <= b - a;
        if inside(phi) {
            hi = self.c + r;
        }
        if inside(phi + PI) {
            lo = self.c - r;
        }
        (lo, hi)
    }
}

/// Cosine intervals a middle joint's limits admit: `cos t2` for every `t2 ∈ [0, π]` with
/// `±t2 − offset` within `[lower, upper]` up to 2π.
#[derive(Debug, Clone, Copy)]
pub(super) struct Admitted {
    /// At most 2 signs × 3 windings.
    intervals: [(f64, f64); 6],
    len: usize,
}

impl Admitted {
    pub(super) fn new(lower: f64, upper: f64, offset: f64) -> Self {
        let mut out = Admitted {
            intervals: [(0.0, 0.0); 6],
            len: 0,
        };
        for sign in [1.0, -1.0] {
            for k in [-1.0, 0.0, 1.0] {
                // sign · t2 ∈ [lower + offset + 2πk, upper + offset + 2πk] (widened)
                let lo = lower + offset + TAU * k - ANGLE_MARGIN;
                let hi = upper + offset + TAU * k + ANGLE_MARGIN;
                let (t_lo, t_hi) = if sign > 0.0 { (lo, hi) } else { (-hi, -lo) };
                let (a, b) = (t_lo.max(0.0), t_hi.min(PI));
                if a <= b {
                    // cos is decreasing on [0, π]
                    out.intervals[out.len] = (b.cos() - COSINE_MARGIN, a.cos() + COSINE_MARGIN);
                    out.len += 1;
                }
            }
        }
        out
    }

    fn meets(&self, (lo, hi): (f64, f64)) -> bool {
        self.intervals[..self.len]
            .iter()
            .any(|&(a, b)| lo - COSINE_MARGIN <= b && hi + COSINE_MARGIN >= a)
    }
}

/// The ends of the [`ARCS`] arcs, with their sines and cosines.
fn arc_ends() -> &'static [(f64, (f64, f64)); ARCS + 1] {
    static ENDS: std::sync::OnceLock<[(f64, (f64, f64)); ARCS + 1]> = std::sync::OnceLock::new();
    ENDS.get_or_init(|| {
        std::array::from_fn(|i| {
            let a = TAU * i as f64 / ARCS as f64;
            (a, a.sin_cos())
        })
    })
}

impl IkSolver {
    /// `cos t2` of the shoulder (`[0]`) and wrist (`[1]`) Euler triples of elbow `e` as
    /// functions of the arm angle (see the module docs; the arithmetic of
    /// [`IkSolver::triples`]).
    fn middle_cosines(&self, tg: &Target<'_>, e: &Elbow) -> [Sinusoid; 2] {
        let (u, n0, m0) = (tg.u, tg.n0, tg.m0);
        let (n0u, m0u) = (n0.cross(&u), m0.cross(&u));
        // g3 = F M, F = [u, n × u, n], n = n0 cos ψ + m0 sin ψ
        let m = e.b3t * self.rx3_t;
        let g3 = Sinusoid {
            c: u.z * m[(0, 2)],
            alpha: n0u.z * m[(1, 2)] + n0.z * m[(2, 2)],
            beta: m0u.z * m[(1, 2)] + m0.z * m[(2, 2)],
        };
        // h = Nᵀ Fᵀ g7, N = B3ᵀ R34: h[2,2] = N[:,2] · (Fᵀ g7[:,2])
        let nm = e.b3t * e.r34;
        let g: Vector3<f64> = tg.g7.column(2).into_owned();
        let h = Sinusoid {
            c: nm[(0, 2)] * u.dot(&g),
            alpha: nm[(1, 2)] * n0u.dot(&g) + nm[(2, 2)] * n0.dot(&g),
            beta: nm[(1, 2)] * m0u.dot(&g) + nm[(2, 2)] * m0.dot(&g),
        };
        let scale = |s: Sinusoid, k: f64| Sinusoid {
            c: s.c * k,
            alpha: s.alpha * k,
            beta: s.beta * k,
        };
        [
            scale(g3, -1.0 / (self.sa[0] * self.sa[1])),
            scale(h, -1.0 / (self.sa[4] * self.sa[5])),
        ]
    }

    /// Whether some arm angle may put J2 and J6 of some branch of an elbow within their
    /// limits; `false` proves that none does (see the module docs).
    pub(super) fn middle_joints_may_fit(&self, tg: &Target<'_>) -> bool {
        let boxes = [1, 5].map(|j| (self.lower[j], self.upper[j]));
        self.middle_joints_may_fit_in(tg, boxes, f64::INFINITY)
    }

    /// [`IkSolver::middle_joints_may_fit`] for J2 and J6 within `boxes` and elbows whose J4
    /// lies within `elbow_reach` of the reference's.
    fn middle_joints_may_fit_in(
        &self,
        tg: &Target<'_>,
        boxes: [(f64, f64); 2],
        elbow_reach: f64,
    ) -> bool {
        let admitted = [
            Admitted::new(boxes[0].0, boxes[0].1, self.offset[1]),
            Admitted::new(boxes[1].0, boxes[1].1, self.offset[5]),
        ];
        let ends = arc_ends();
        tg.elbows
            .iter()
            .flatten()
            .filter(|e| (e.q4 - tg.reference[3]).abs() <= elbow_reach + ANGLE_MARGIN)
            .any(|e| {
                let [sh, wr] = self.middle_cosines(tg, e);
                ends.windows(2).any(|w| {
                    admitted[0].meets(sh.range_between(w[0], w[1]))
                        && admitted[1].meets(wr.range_between(w[0], w[1]))
                })
            })
    }

    /// Whether `target` may have a solution with every joint within `displacement` (rad) of
    /// `reference`; `false` proves that none has, whatever the sweep (the wrist out of reach,
    /// no elbow within the limits and the displacement, or no arm angle putting J2 and J6
    /// there: see the module docs). A search that needs only solutions nearer than a
    /// threshold (the brute force, against its incumbent) skips the solve then.
    pub fn may_have_solution_within(
        &self,
        target: &Isometry3<f64>,
        reference: &JointVector,
        displacement: f64,
    ) -> bool {
        let opts = IkOptions::default();
        let Ok((tg, _)) = self.prepare(&Frame::from_isometry(target), reference, &opts) else {
            return false;
        };
        let boxes = [1, 5].map(|j| {
            (
                self.lower[j].max(reference[j] - displacement),
                self.upper[j].min(reference[j] + displacement),
            )
        });
        self.middle_joints_may_fit_in(&tg, boxes, displacement)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::{JointVector, Side};
    use crate::ik::IkOptions;
    use crate::math::Frame;
    use crate::model::RobotModel;
    use nalgebra::Matrix3;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    /// A hand pose of random joints: within the limits, or (`wide`) anywhere but J4, so the
    /// wrist is in reach and the other joints may not fit.
    fn random_target(m: &RobotModel, side: Side, wide: bool, rng: &mut StdRng) -> Frame {
        let arm = m.arm(side);
        let q: JointVector = std::array::from_fn(|i| {
            if wide && i != 3 {
                rng.random_range(-PI..PI)
            } else {
                rng.random_range(arm.lower[i]..=arm.upper[i])
            }
        });
        arm.hand_frame_unchecked(&q)
    }

    fn random_q(m: &RobotModel, side: Side, rng: &mut StdRng) -> JointVector {
        let arm = m.arm(side);
        std::array::from_fn(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
    }

    /// cos t2 of both triples as [`IkSolver::triples`] computes them, from the matrices.
    fn cosines_by_matrices(s: &IkSolver, tg: &Target<'_>, e: &Elbow, psi: f64) -> (f64, f64) {
        let (sp, cp) = psi.sin_cos();
        let n = tg.n0 * cp + tg.m0 * sp;
        let f = Matrix3::from_columns(&[tg.u, n.cross(&tg.u), n]);
        let r03 = f * e.b3t;
        let g3 = r03 * s.rx3_t;
        let h = (r03 * e.r34).transpose() * tg.g7;
        (
            -g3[(2, 2)] / (s.sa[0] * s.sa[1]),
            -h[(2, 2)] / (s.sa[4] * s.sa[5]),
        )
    }

    #[test]
    fn the_sinusoids_are_the_sweeps_cosines_and_their_ranges_hold_them() {
        let m = RobotModel::default_herb();
        let solver = IkSolver::new(m.arm(Side::Right)).unwrap();
        let opts = IkOptions::default();
        let mut rng = StdRng::seed_from_u64(3);
        let mut checked = 0;
        for _ in 0..200 {
            let target = random_target(&m, Side::Right, true, &mut rng);
            let reference = random_q(&m, Side::Right, &mut rng);
            let Ok((tg, _)) = solver.prepare(&target, &reference, &opts) else {
                continue;
            };
            for e in tg.elbows.iter().flatten() {
                let [sh, wr] = solver.middle_cosines(&tg, e);
                for _ in 0..8 {
                    let psi = rng.random_range(0.0..TAU);
                    let (c_sh, c_wr) = cosines_by_matrices(&solver, &tg, e, psi);
                    assert!(
                        (sh.at(psi) - c_sh).abs() < 1e-12,
                        "{} vs {c_sh}",
                        sh.at(psi)
                    );
                    assert!(
                        (wr.at(psi) - c_wr).abs() < 1e-12,
                        "{} vs {c_wr}",
                        wr.at(psi)
                    );
                    let a = psi - rng.random_range(0.0..1.0);
                    let b = psi + rng.random_range(0.0..1.0);
                    for (s, v) in [(sh, c_sh), (wr, c_wr)] {
                        let (lo, hi) = s.range(a, b);
                        assert!(
                            lo - 1e-12 <= v && v <= hi + 1e-12,
                            "{v} outside [{lo}, {hi}]"
                        );
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 500, "{checked}");
    }

    #[test]
    fn admitted_cosines_are_those_of_angles_within_the_limits() {
        let a = Admitted::new(-2.0, 2.0, 0.0);
        for i in 0..=1000 {
            let t = PI * i as f64 / 1000.0;
            if (t - 2.0).abs() > 1e-5 {
                assert_eq!(a.meets((t.cos(), t.cos())), t < 2.0, "t {t}");
            }
        }
        // one sign only: q = ±t2 − 1 ∈ [0.5, 1.5] holds for t2 ∈ [1.5, 2.5]
        let a = Admitted::new(0.5, 1.5, 1.0);
        assert!(a.meets((2.0f64.cos(), 2.0f64.cos())));
        assert!(!a.meets((0.5f64.cos(), 0.5f64.cos())));
        assert!(!a.meets((3.0f64.cos(), 3.0f64.cos())));
    }

    /// Wherever the proof says no arm angle fits, a sweep ten times the fallback's finds
    /// nothing either; and the proof holds for most targets whose first sweep fails.
    #[test]
    fn no_fit_means_a_dense_sweep_fails_too() {
        let m = RobotModel::default_herb();
        let opts = IkOptions::default();
        let mut rng = StdRng::seed_from_u64(5);
        let (mut first_failed, mut proven, mut fits) = (0, 0, 0);
        for side in [Side::Right, Side::Left] {
            let solver = IkSolver::new(m.arm(side)).unwrap();
            for _ in 0..1000 {
                let target = random_target(&m, side, true, &mut rng);
                let reference = random_q(&m, side, &mut rng);
                let Ok((tg, psi_ref)) = solver.prepare(&target, &reference, &opts) else {
                    continue;
                };
                if !solver.middle_joints_may_fit(&tg) {
                    assert!(
                        solver.sweep(&tg, psi_ref, 3600, &opts).is_err(),
                        "a 3600-angle sweep found a solution the proof excluded"
                    );
                    proven += 1;
                } else {
                    fits += 1;
                }
                if solver.sweep(&tg, psi_ref, opts.samples, &opts).is_err() {
                    first_failed += 1;
                }
            }
        }
        // the proof is not vacuous, and it never excludes a target the first sweep solves
        assert!(
            proven > 100 && fits > 100,
            "{proven} proven, {fits} may fit"
        );
        assert!(
            proven <= first_failed,
            "{proven} proven, {first_failed} failed"
        );
        // and it excludes nothing reachable within the limits
        for side in [Side::Right, Side::Left] {
            let solver = IkSolver::new(m.arm(side)).unwrap();
            for _ in 0..300 {
                let target = random_target(&m, side, false, &mut rng);
                let reference = random_q(&m, side, &mut rng);
                let (tg, _) = solver.prepare(&target, &reference, &opts).unwrap();
                assert!(solver.middle_joints_may_fit(&tg));
            }
        }
    }

    /// A "no" of `may_have_solution_within` is never contradicted by the solver, and it says
    /// "no" often enough to save solves.
    #[test]
    fn no_solution_within_means_the_nearest_solution_is_farther() {
        let m = RobotModel::default_herb();
        let opts = IkOptions::default();
        let mut rng = StdRng::seed_from_u64(9);
        let (mut proven, mut solved) = (0, 0);
        for side in [Side::Right, Side::Left] {
            let solver = IkSolver::new(m.arm(side)).unwrap();
            for _ in 0..1500 {
                let target = random_target(&m, side, false, &mut rng).to_isometry();
                let reference = random_q(&m, side, &mut rng);
                let d = rng.random_range(0.0..1.5);
                let sol = solver.solve(&target, &reference, &opts);
                if !solver.may_have_solution_within(&target, &reference, d) {
                    proven += 1;
                    if let Ok(sol) = &sol {
                        let far = crate::timing::max_displacement(&reference, &sol.q);
                        assert!(far > d, "a solution {far} rad away, the proof said > {d}");
                    }
                }
                solved += usize::from(sol.is_ok());
                // with no threshold it is the fallback's test
                assert!(solver.may_have_solution_within(&target, &reference, f64::INFINITY));
            }
        }
        assert!(
            solved > 2000 && proven > 300,
            "{proven} proven of {solved} solved"
        );
    }
}
