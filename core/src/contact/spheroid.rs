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

use super::solve::{Eval, maximise};
use super::{ContactOptions, PwSolution, bounding_spheres_apart, cold_guess};
use crate::math::{Real, Vec3, sqrt};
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

    /// Largest semi-axis.
    pub fn bounding_radius(&self) -> Real {
        sqrt(self.a2.max(self.b2))
    }

    /// `B^-1 v = b^2 v + (a^2 - b^2)(u.v) u`.
    #[inline]
    pub fn apply_inverse_belonging(&self, v: &Vec3) -> Vec3 {
        v * self.b2 + self.axis * ((self.a2 - self.b2) * self.axis.dot(v))
    }
}

/// The invariants of a pair and the coefficients of `s, p, q` in `l`.
#[derive(Clone, Copy, Debug)]
struct Invariants {
    rr: Real,
    /// `|u_A x r|^2`, `|u_B x r|^2`.
    ta: Real,
    tb: Real,
    /// `(r.(u_A x u_B))^2`, `|u_A x u_B|^2`.
    k: Real,
    e: Real,
    xa: Real,
    xb: Real,
    c: Real,
    ba2: Real,
    ds: Real,
    da: Real,
    db: Real,
}

impl Invariants {
    fn new(r: &Vec3, a: &SpheroidFrame, b: &SpheroidFrame) -> Self {
        let w = a.axis.cross(&b.axis);
        let rw = r.dot(&w);
        Invariants {
            rr: r.norm_squared(),
            ta: a.axis.cross(r).norm_squared(),
            tb: b.axis.cross(r).norm_squared(),
            k: rw * rw,
            e: w.norm_squared(),
            xa: r.dot(&a.axis),
            xb: r.dot(&b.axis),
            c: a.axis.dot(&b.axis),
            ba2: a.b2,
            ds: b.b2 - a.b2,
            da: a.a2 - a.b2,
            db: b.a2 - b.b2,
        }
    }

    /// `g = P'Q - PQ'`, its derivative, and whether `F = P/Q >= 1` at `l`.
    #[inline]
    fn eval(&self, l: Real) -> Eval {
        let Invariants { rr, ta, tb, k, e, ba2, ds, da, db, .. } = *self;
        let s = ba2 + l * ds;
        let p = (1.0 - l) * da;
        let q = l * db;
        let ptq = p * ta + q * tb;
        let ptq1 = db * tb - da * ta;
        let pq = p * q;
        let pq1 = p * db - q * da;
        let pq2 = -2.0 * da * db;
        let n0 = s * s * rr + s * ptq + pq * k;
        let n1 = 2.0 * s * ds * rr + ds * ptq + s * ptq1 + pq1 * k;
        let n2 = 2.0 * ds * ds * rr + 2.0 * ds * ptq1 + pq2 * k;
        let sum1 = db - da;
        let d0 = s * s + s * (p + q) + pq * e;
        let d1 = 2.0 * s * ds + ds * (p + q) + s * sum1 + pq1 * e;
        let d2 = 2.0 * ds * ds + 2.0 * ds * sum1 + pq2 * e;
        let q0 = s * d0;
        let q1 = ds * d0 + s * d1;
        let q2 = 2.0 * ds * d1 + s * d2;
        let l0 = l * (1.0 - l);
        let l1 = 1.0 - 2.0 * l;
        let p0 = l0 * n0;
        let p1 = l1 * n0 + l0 * n1;
        let p2 = -2.0 * n0 + 2.0 * l1 * n1 + l0 * n2;
        // `Q > 0`, so `F = P/Q >= 1` is `P >= Q`: no division.
        Eval { g: p1 * q0 - p0 * q1, dg: p2 * q0 - p0 * q2, separated: p0 >= q0 }
    }

    /// `G(l)^-1 r` by the Woodbury identity.
    fn g_inverse_r(&self, l: Real, r: &Vec3, ua: &Vec3, ub: &Vec3) -> Vec3 {
        let s = self.ba2 + l * self.ds;
        let p = (1.0 - l) * self.da;
        let q = l * self.db;
        let det = s * s + s * (p + q) + p * q * self.e;
        let alpha_a = p * ((s + q) * self.xa - q * self.c * self.xb) / det;
        let alpha_b = q * ((s + p) * self.xb - p * self.c * self.xa) / det;
        (r - ua * alpha_a - ub * alpha_b) / s
    }
}

/// Solves for `lambda` between two spheroids; `r = r_B - r_A`.
pub fn solve(
    r: &Vec3,
    a: &SpheroidFrame,
    b: &SpheroidFrame,
    opts: ContactOptions,
) -> Option<PwSolution> {
    if opts.reject_separated && bounding_spheres_apart(r, a.bounding_radius(), b.bounding_radius())
    {
        return None;
    }
    let inv = Invariants::new(r, a, b);
    let x0 = opts.guess.unwrap_or_else(|| {
        let rr = inv.rr.max(Real::MIN_POSITIVE);
        cold_guess(a.b2 + inv.da * inv.xa * inv.xa / rr, b.b2 + inv.db * inv.xb * inv.xb / rr)
    });
    let (lambda, iterations) = maximise(|l| inv.eval(l), x0, opts.reject_separated)?;
    Some(PwSolution { lambda, y: inv.g_inverse_r(lambda, r, &a.axis, &b.axis), iterations })
}
