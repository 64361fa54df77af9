//! General (triaxial) path of the PW solve: 3x3 matrices, one symmetric inverse per
//! iteration.
//!
//! With `y = G^-1 r`, `h = r.y`, `Delta = B_B^-1 - B_A^-1`:
//! `h' = -y^T Delta y`, `h'' = 2 (Delta y)^T G^-1 (Delta y)`, and for `F = l(1-l) h`,
//! `F' = (1-2l) h + l(1-l) h'`, `F'' = -2h + 2(1-2l) h' + l(1-l) h''`.

use super::common::{ContactOptions, PwSolution, bounding_spheres_apart, cold_guess, sym_inverse};
use super::solve::{Eval, maximise};
use crate::math::{Mat3, Real, Vec3};
use crate::shape::Ellipsoid;

/// An ellipsoid in the world frame: its inverse belonging matrix and bounding radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EllipsoidFrame {
    /// `B^-1 = R diag(a^2, b^2, c^2) R^T`.
    pub binv: Mat3,
    /// Largest semi-axis.
    pub bound: Real,
}

impl EllipsoidFrame {
    /// From a shape and its body-to-world rotation matrix.
    pub fn new(shape: &Ellipsoid, rot: &Mat3) -> Self {
        EllipsoidFrame { binv: shape.belonging_inverse(rot), bound: shape.bounding_radius() }
    }
}

/// Solves for `lambda` between two ellipsoids; `r = r_B - r_A`.
pub fn solve(
    r: &Vec3,
    a: &EllipsoidFrame,
    b: &EllipsoidFrame,
    opts: ContactOptions,
) -> Option<PwSolution> {
    if opts.reject_separated && bounding_spheres_apart(r, a.bound, b.bound) {
        return None;
    }
    let delta = b.binv - a.binv;
    let eval = |l: Real| {
        let ginv = sym_inverse(&(a.binv * (1.0 - l) + b.binv * l));
        let y = ginv * r;
        let h = r.dot(&y);
        let dy = delta * y;
        let h1 = -y.dot(&dy);
        let h2 = 2.0 * dy.dot(&(ginv * dy));
        let l0 = l * (1.0 - l);
        let l1 = 1.0 - 2.0 * l;
        Eval {
            g: l1 * h + l0 * h1,
            dg: -2.0 * h + 2.0 * l1 * h1 + l0 * h2,
            separated: l0 * h >= 1.0,
        }
    };
    let x0 = opts.guess.unwrap_or_else(|| {
        let rr = r.norm_squared().max(Real::MIN_POSITIVE);
        cold_guess(r.dot(&(a.binv * r)) / rr, r.dot(&(b.binv * r)) / rr)
    });
    let (lambda, iterations) = maximise(eval, x0, opts.reject_separated)?;
    let y = sym_inverse(&(a.binv * (1.0 - lambda) + b.binv * lambda)) * r;
    Some(PwSolution { lambda, y, iterations })
}
