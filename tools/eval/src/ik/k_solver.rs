//! The `k` crate's `JacobianIkSolver` on a chain built from our DH model, with random restarts
//! under a time cap (the TRAC-IK paper's "KDL with restarts" baseline).
//!
//! `k` 0.32 uses nalgebra 0.30 (re-exported as `k::nalgebra`); poses are converted at the
//! boundary.

use std::time::{Duration, Instant};

use k::nalgebra as kna;
use k::prelude::*;
use nalgebra::Isometry3;
use rand::{Rng, RngExt};

use robot::math::Frame;
use robot::{ArmModel, DOF, JointVector};

/// A `k` serial chain of one arm (mount, 7 DH joints with limits, tool) and its solver.
pub struct KSolver {
    chain: k::SerialChain<f64>,
    solver: k::JacobianIkSolver<f64>,
    lower: JointVector,
    upper: JointVector,
}

fn to_k(f: &Frame) -> kna::Isometry3<f64> {
    let iso = f.to_isometry();
    let q = iso.rotation.quaternion();
    let t = iso.translation.vector;
    kna::Isometry3::from_parts(
        kna::Translation3::new(t.x, t.y, t.z),
        kna::UnitQuaternion::from_quaternion(kna::Quaternion::new(q.w, q.i, q.j, q.k)),
    )
}

/// Convert a pose to `k`'s nalgebra.
pub fn iso_to_k(iso: &Isometry3<f64>) -> kna::Isometry3<f64> {
    to_k(&Frame::from_isometry(iso))
}

impl KSolver {
    /// Build the chain: joint i's origin is the constant part of DH row i−1 (the mount for
    /// joint 1), rotation about z; the end is a fixed joint carrying DH row 7's constant part
    /// and the tool. Tolerances are those of the solver's convergence test; `jacobian_multiplier`
    /// scales each step and `iterations` bounds the steps of one attempt.
    pub fn new(
        arm: &ArmModel,
        position_tolerance: f64,
        rotation_tolerance: f64,
        jacobian_multiplier: f64,
        iterations: usize,
    ) -> Self {
        let mut nodes: Vec<k::Node<f64>> = Vec::with_capacity(DOF + 1);
        let mut origin = Frame::from_isometry(&arm.mount);
        for i in 0..DOF {
            let node = k::NodeBuilder::new()
                .name(&format!("j{}", i + 1))
                .joint_type(k::JointType::Rotational {
                    axis: kna::Vector3::z_axis(),
                })
                .origin(to_k(&origin))
                .limits(Some(k::joint::Range::new(arm.lower[i], arm.upper[i])))
                .into_node();
            nodes.push(node);
            // θ offset and constant part of row i come after joint i's rotation
            origin =
                arm.dh[i].transform_cs(arm.dh[i].theta_offset.cos(), arm.dh[i].theta_offset.sin());
        }
        let end = k::NodeBuilder::new()
            .name("hand")
            .joint_type(k::JointType::Fixed)
            .origin(to_k(&origin.mul(&Frame::from_isometry(&arm.tool))))
            .into_node();
        nodes.push(end);
        for i in 1..nodes.len() {
            nodes[i].set_parent(&nodes[i - 1]);
        }
        let chain = k::SerialChain::new_unchecked(k::Chain::from_nodes(nodes));
        let solver = k::JacobianIkSolver::new(
            position_tolerance,
            rotation_tolerance,
            jacobian_multiplier,
            iterations,
        );
        Self {
            chain,
            solver,
            lower: arm.lower,
            upper: arm.upper,
        }
    }

    /// Forward kinematics through `k` (for cross-checks).
    pub fn fk(&self, q: &JointVector) -> Isometry3<f64> {
        self.chain.set_joint_positions_clamped(q);
        let t = self.chain.end_transform();
        let r = t.rotation.quaternion();
        Isometry3::from_parts(
            nalgebra::Translation3::new(t.translation.x, t.translation.y, t.translation.z),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                r.w, r.i, r.j, r.k,
            )),
        )
    }

    /// Solve from `seed`, then from random seeds until `cap` has elapsed. Returns the
    /// configuration and the number of attempts, or `None` on time-out.
    pub fn solve(
        &self,
        target: &Isometry3<f64>,
        seed: &JointVector,
        cap: Duration,
        rng: &mut impl Rng,
    ) -> (Option<JointVector>, usize) {
        let t = iso_to_k(target);
        let start = Instant::now();
        let mut attempts = 0;
        let mut q0 = *seed;
        loop {
            attempts += 1;
            self.chain.set_joint_positions_clamped(&q0);
            if self.solver.solve(&self.chain, &t).is_ok() {
                let q = self.chain.joint_positions();
                let mut out = [0.0; DOF];
                out.copy_from_slice(&q);
                return (Some(out), attempts);
            }
            if start.elapsed() >= cap {
                return (None, attempts);
            }
            q0 = std::array::from_fn(|i| rng.random_range(self.lower[i]..=self.upper[i]));
        }
    }
}
