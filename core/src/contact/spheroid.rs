//! Spheroid fast path of the PW solve.
//!
//! With `B^-1 = b^2 I + (a^2 - b^2) u u^T`, `G(l) = s I + p u_A u_A^T + q u_B u_B^T` with
//! `s = (1-l) b_A^2 + l b_B^2`, `p = (1-l)(a_A^2 - b_A^2)`, `q = l (a_B^2 - b_B^2)`, all linear
//! in `l`. The Woodbury identity gives, with `x_A = r.u_A`, `x_B = r.u_B`, `c = u_A.u_B`,
//!
//! ```text
//! r^T G^-1 r = N(l) / (s D(l)),
//! N = s^2 r.r + s (p |u_A x r|^2 + q |u_B x r|^2) + p q (r.(u_A x u_B))^2,
//! D = s^2 + s (p + q) + p q |u_A x u_B|^2,
//! ```
//!
//! so `F = P/Q` with `P = l(1-l) N` (degree 4) and `Q = s D` (degree 3), and
//! `g = P'Q - PQ'` has the sign of `F'`. Every term is a polynomial in `l` whose
//! coefficients depend only on the invariants `r.r, r.u_A, r.u_B, u_A.u_B`: no 3x3 inverse per
//! iteration. The cross-product forms of `|u x r|^2` avoid cancellation for `r` nearly along
//! `u`.
//!
//! The code is written once over lanes in [`super::kernel`] (`solve_spheroids`); the scalar
//! path runs it on `f64` lanes, so the SIMD backends and the scalar kernel cannot drift apart.

use super::common::ContactOptions;
use super::kernel::SpheroidL;
use super::lane::Vec3L;
use crate::math::{Real, Vec3};
use crate::shape::Ellipsoid;

/// A spheroid in the world frame, as the fast path needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpheroidFrame {
    /// Unit symmetry axis `u` (world frame).
    pub axis: Vec3,
    /// `a^2` (along `u`).
    pub a2: Real,
    /// `b^2` (across `u`).
    pub b2: Real,
}

impl SpheroidFrame {
    /// From a spheroid shape (`b == c`; `c` is ignored) and its world-frame symmetry axis.
    pub fn new(shape: &Ellipsoid, axis: Vec3) -> Self {
        SpheroidFrame { axis, a2: shape.a * shape.a, b2: shape.b * shape.b }
    }

    /// `B^-1 v = b^2 v + (a^2 - b^2)(u.v) u`.
    #[inline]
    pub fn apply_inverse_belonging(&self, v: &Vec3) -> Vec3 {
        v * self.b2 + self.axis * ((self.a2 - self.b2) * self.axis.dot(v))
    }
}

/// The starting value of the lane kernel for `opts.guess`: NaN for the cold start; a NaN guess
/// starts from the middle, as any guess outside `(0, 1)`.
#[inline(always)]
pub(crate) fn lane_guess(opts: &ContactOptions) -> Real {
    match opts.guess {
        None => Real::NAN,
        Some(g) if g.is_nan() => 0.5,
        Some(g) => g,
    }
}

impl SpheroidFrame {
    /// The `f64` lane form.
    #[inline(always)]
    pub fn lanes(&self) -> SpheroidL<Real> {
        SpheroidL { axis: Vec3L::from_vec3(&self.axis), a2: self.a2, b2: self.b2 }
    }
}
