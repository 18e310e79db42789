//! The search grid of experiment V-A: roll, pitch, yaw every 10°, X, Y, Z every 5 cm over a box
//! both arms reach.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use robot::{RobotModel, Side};

use crate::pose::PoseVector;
use crate::problem::ReachShell;

/// A grid that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// A step is not a positive finite number.
    #[error("axis {axis}: step {step} is not a positive finite number")]
    BadStep {
        /// Axis 0..6 (roll, pitch, yaw, X, Y, Z).
        axis: usize,
        /// Step.
        step: f64,
    },
    /// A range is empty or not finite.
    #[error("axis {axis}: range [{lower}, {upper}] is empty or not finite")]
    BadRange {
        /// Axis.
        axis: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// The robot model does not support the reach computation.
    #[error("robot: {0}")]
    Robot(String),
}

/// Values `start + k step`, `k = 0..count`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// First value.
    pub start: f64,
    /// Spacing.
    pub step: f64,
    /// Number of values (at least 1).
    pub count: usize,
}

fn check_step(axis: usize, step: f64) -> Result<(), GridError> {
    if step.is_finite() && step > 0.0 {
        Ok(())
    } else {
        Err(GridError::BadStep { axis, step })
    }
}

impl Axis {
    /// `lower, lower + step, …` up to `upper` (inclusive, 1e-9 relative slack).
    pub fn closed(axis: usize, lower: f64, upper: f64, step: f64) -> Result<Self, GridError> {
        check_step(axis, step)?;
        if !(lower.is_finite() && upper.is_finite() && lower <= upper) {
            return Err(GridError::BadRange { axis, lower, upper });
        }
        let count = ((upper - lower) / step + 1e-9).floor() as usize + 1;
        Ok(Self {
            start: lower,
            step,
            count,
        })
    }

    /// A full turn from −π, `round(2π / step)` values (the step adjusted to divide the turn).
    pub fn periodic(axis: usize, step: f64) -> Result<Self, GridError> {
        check_step(axis, step)?;
        let count = ((TAU / step).round() as usize).max(1);
        Ok(Self {
            start: -PI,
            step: TAU / count as f64,
            count,
        })
    }

    /// The values `centre + k step` within `centre ± half_width` and within `bounds`
    /// (`centre` itself always included).
    pub fn around(
        axis: usize,
        centre: f64,
        half_width: f64,
        step: f64,
        bounds: Option<(f64, f64)>,
    ) -> Result<Self, GridError> {
        check_step(axis, step)?;
        let (mut lo, mut hi) = (centre - half_width, centre + half_width);
        if let Some((a, b)) = bounds {
            lo = lo.max(a);
            hi = hi.min(b);
        }
        if !(lo.is_finite() && hi.is_finite() && centre.is_finite()) {
            return Err(GridError::BadRange {
                axis,
                lower: lo,
                upper: hi,
            });
        }
        let k_lo = ((lo - centre) / step - 1e-9).ceil().min(0.0);
        let k_hi = ((hi - centre) / step + 1e-9).floor().max(0.0);
        Ok(Self {
            start: centre + k_lo * step,
            step,
            count: (k_hi - k_lo) as usize + 1,
        })
    }

    /// Value `k`.
    pub fn value(&self, k: usize) -> f64 {
        self.start + k as f64 * self.step
    }
}

/// The box of hand positions (m, torso frame) searched for a handover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// Lower corner.
    pub lower: [f64; 3],
    /// Upper corner.
    pub upper: [f64; 3],
}

impl Workspace {
    /// The default box derived from the robot: the intersection of the bounding boxes of both
    /// hands' reach spheres (centre: the shoulder; radius: the largest shoulder–wrist distance
    /// plus the wrist–hand offset), cut to the front of the shoulders (handovers happen in
    /// front of the torso) and above the table top (the object is lifted). A superset of the
    /// poses both hands reach.
    pub fn handover(model: &RobotModel) -> Result<Self, GridError> {
        let mut lower = [f64::NEG_INFINITY; 3];
        let mut upper = [f64::INFINITY; 3];
        let mut front = f64::NEG_INFINITY;
        for side in Side::BOTH {
            let s = ReachShell::of(model, side).map_err(|e| GridError::Robot(e.to_string()))?;
            let r = s.hand_reach();
            for i in 0..3 {
                lower[i] = lower[i].max(s.shoulder[i] - r);
                upper[i] = upper[i].min(s.shoulder[i] + r);
            }
            front = front.max(s.shoulder.x);
        }
        lower[0] = lower[0].max(front);
        if let Some(t) = model.collision().table() {
            let top = t.center.z
                + (0..3)
                    .map(|k| t.rotation[(2, k)].abs() * t.half_extents[k])
                    .sum::<f64>();
            lower[2] = lower[2].max(top);
        }
        for i in 0..3 {
            if lower[i].partial_cmp(&upper[i]).is_none_or(|o| o.is_gt()) {
                return Err(GridError::BadRange {
                    axis: 3 + i,
                    lower: lower[i],
                    upper: upper[i],
                });
            }
        }
        Ok(Self { lower, upper })
    }

    /// Whether a position lies in the box.
    pub fn contains(&self, p: &[f64; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.lower[i] && p[i] <= self.upper[i])
    }
}

/// The paper's angular resolution (rad).
pub const PAPER_ANGLE_STEP: f64 = 10.0 * PI / 180.0;
/// The paper's positional resolution (m).
pub const PAPER_POSITION_STEP: f64 = 0.05;

/// A 6-D grid of giver hand poses; cell `i` is a mixed-radix number, Z varying fastest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Roll, pitch, yaw, X, Y, Z.
    pub axes: [Axis; 6],
}

impl Grid {
    /// Roll and yaw over the full turn, pitch over [−π/2, π/2] (these cover every
    /// orientation once), positions over `ws`.
    pub fn over(ws: &Workspace, angle_step: f64, position_step: f64) -> Result<Self, GridError> {
        let p = |i: usize| Axis::closed(3 + i, ws.lower[i], ws.upper[i], position_step);
        Ok(Self {
            axes: [
                Axis::periodic(0, angle_step)?,
                Axis::closed(1, -FRAC_PI_2, FRAC_PI_2, angle_step)?,
                Axis::periodic(2, angle_step)?,
                p(0)?,
                p(1)?,
                p(2)?,
            ],
        })
    }

    /// The paper's grid (10°, 5 cm) over [`Workspace::handover`].
    pub fn paper(model: &RobotModel) -> Result<Self, GridError> {
        Self::over(
            &Workspace::handover(model)?,
            PAPER_ANGLE_STEP,
            PAPER_POSITION_STEP,
        )
    }

    /// Number of cells.
    pub fn len(&self) -> u64 {
        self.axes.iter().map(|a| a.count as u64).product()
    }

    /// Whether the grid has no cell (never: every axis has a value).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The pose of cell `index` (taken modulo [`Grid::len`]).
    pub fn point(&self, index: u64) -> PoseVector {
        let mut rest = index % self.len();
        let mut x = [0.0; 6];
        for d in (0..6).rev() {
            let n = self.axes[d].count as u64;
            x[d] = self.axes[d].value((rest % n) as usize);
            rest /= n;
        }
        x
    }
}

impl Grid {
    /// The cell whose point is nearest `x`, if `x` lies within half a step of the grid (roll
    /// and yaw axes that cover a full turn wrap around).
    pub fn cell_of(&self, x: &PoseVector) -> Option<u64> {
        let mut index = 0u64;
        for d in 0..6 {
            let a = &self.axes[d];
            let mut k = ((x[d] - a.start) / a.step).round();
            let full_turn = (a.count as f64 * a.step - TAU).abs() < 1e-9;
            if (d == 0 || d == 2) && full_turn {
                k = k.rem_euclid(a.count as f64);
            }
            if !(k >= 0.0 && k < a.count as f64) {
                return None;
            }
            index = index * a.count as u64 + k as u64;
        }
        Some(index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_hold_the_expected_values() {
        let a = Axis::closed(3, 0.0, 1.0, 0.25).unwrap();
        assert_eq!(a.count, 5);
        assert!((a.value(4) - 1.0).abs() < 1e-15);
        let p = Axis::periodic(0, PAPER_ANGLE_STEP).unwrap();
        assert_eq!(p.count, 36);
        assert!((p.value(35) - (PI - PAPER_ANGLE_STEP)).abs() < 1e-12);
        let c = Axis::around(4, 0.3, 0.2, 0.1, Some((0.0, 0.42))).unwrap();
        let v: Vec<f64> = (0..c.count).map(|k| c.value(k)).collect();
        assert_eq!(v.len(), 4, "{v:?}"); // 0.1, 0.2, 0.3, 0.4 (0.5 is outside the bounds)
        assert!((v[2] - 0.3).abs() < 1e-15 && (v[0] - 0.1).abs() < 1e-12);
        assert!(Axis::closed(0, 1.0, 0.0, 0.1).is_err());
        assert!(Axis::periodic(0, 0.0).is_err());
        assert!(Axis::closed(0, 0.0, 1.0, f64::NAN).is_err());
    }

    #[test]
    fn cells_enumerate_every_combination_once() {
        let ws = Workspace {
            lower: [0.0, 0.0, 0.0],
            upper: [0.1, 0.2, 0.0],
        };
        let g = Grid::over(&ws, PI / 2.0, 0.1).unwrap();
        assert_eq!(g.len(), 4 * 3 * 4 * 2 * 3);
        let mut seen = std::collections::HashSet::new();
        for i in 0..g.len() {
            let x = g.point(i);
            assert!(ws.contains(&[x[3], x[4], x[5]]));
            assert!(x[1].abs() <= FRAC_PI_2 + 1e-12);
            seen.insert(x.map(|v| (v * 1e6).round() as i64));
        }
        assert_eq!(seen.len() as u64, g.len());
        for i in 0..g.len() {
            let mut x = g.point(i);
            assert_eq!(g.cell_of(&x), Some(i));
            x[0] += TAU; // a full turn of roll is the same cell
            x[3] += 0.04; // within half a step
            assert_eq!(g.cell_of(&x), Some(i));
        }
        assert_eq!(g.cell_of(&[0.0, 0.0, 0.0, 0.3, 0.0, 0.0]), None);
        assert_eq!(g.point(g.len()), g.point(0));
    }

    #[test]
    fn handover_box_lies_in_front_of_the_robot_above_the_table() {
        let m = RobotModel::default_herb();
        let ws = Workspace::handover(&m).unwrap();
        let shoulder_x = m.arm(Side::Right).mount.translation.x;
        assert!((ws.lower[0] - shoulder_x).abs() < 1e-12);
        assert!((ws.lower[2] - 0.55).abs() < 1e-12, "{ws:?}"); // table top
        // both shoulders' fronts at shoulder height are inside; 2 m away is not
        let mid_y =
            0.5 * (m.arm(Side::Right).mount.translation.y + m.arm(Side::Left).mount.translation.y);
        assert!(ws.contains(&[shoulder_x + 0.5, mid_y, 0.9]));
        assert!(!ws.contains(&[shoulder_x + 2.0, mid_y, 0.9]));
        let g = Grid::paper(&m).unwrap();
        assert_eq!(g.axes[0].count, 36);
        assert_eq!(g.axes[1].count, 19);
        assert!(g.len() > 100_000_000, "{}", g.len()); // why the paper's brute force took 72 h
    }
}
