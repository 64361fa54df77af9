//! What the contact paths share: the options of an evaluation, the solution of the PW
//! maximisation, and the scalar helpers of the general path (cold start, bounding-sphere
//! test, symmetric inverse).

use crate::math::{Mat3, Real, Vec3, sqrt};

/// Options of one contact evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactOptions {
    /// Starting value for `lambda` (for instance the previous step's value of this pair).
    /// `None` starts from the sphere-equivalent estimate. Values outside `(0, 1)` are clamped.
    pub guess: Option<Real>,
    /// Return `None` as soon as the pair is known not to overlap: when `|r|` exceeds the sum of
    /// bounding radii, or when `F` at any iterate reaches 1 (`F(lambda) >= F(l)` for every
    /// `l`, so then `mu >= 1`). With `false` the solve always runs to convergence, so `mu`,
    /// `lambda` and `r_C` are exact for separated pairs too.
    pub reject_separated: bool,
}

/// The maximiser of `F` and what the forces need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PwSolution {
    /// `lambda = argmax F` in `[0, 1]`.
    pub lambda: Real,
    /// `G(lambda)^-1 r`.
    pub y: Vec3,
    /// Iterations the solve took (evaluations of `F'`).
    pub iterations: u32,
}

/// Sphere-equivalent starting value `rho_A / (rho_A + rho_B)` with `rho^2 = rhat^T B^-1 rhat`,
/// the extent of each body along the line of centres (exact for spheres).
pub(crate) fn cold_guess(rho2_a: Real, rho2_b: Real) -> Real {
    let (ra, rb) = (sqrt(rho2_a), sqrt(rho2_b));
    ra / (ra + rb)
}

/// `true` when the bounding spheres are disjoint (the pair cannot overlap).
#[inline]
pub(crate) fn bounding_spheres_apart(r: &Vec3, bound_a: Real, bound_b: Real) -> bool {
    let s = bound_a + bound_b;
    r.norm_squared() >= s * s
}

/// Inverse of a symmetric positive-definite 3x3 matrix by cofactors.
pub(crate) fn sym_inverse(m: &Mat3) -> Mat3 {
    // Cofactor inverse: symmetric positive-definite input, no pivoting needed.
    let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(0, 2)]);
    let (d, e) = (m[(1, 1)], m[(1, 2)]);
    let f = m[(2, 2)];
    let c00 = d * f - e * e;
    let c01 = c * e - b * f;
    let c02 = b * e - c * d;
    let c11 = a * f - c * c;
    let c12 = b * c - a * e;
    let c22 = a * d - b * b;
    let det = a * c00 + b * c01 + c * c02;
    let inv = 1.0 / det;
    Mat3::new(c00, c01, c02, c01, c11, c12, c02, c12, c22) * inv
}
