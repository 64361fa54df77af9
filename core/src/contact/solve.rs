//! Safeguarded, bracketed Newton iteration for the maximiser of the concave PW function `F`.
//!
//! The root of `g` (a positive multiple of `F'`) is bracketed by `[0, 1]` from the start:
//! `F'(0) = r^T B_A r > 0 > -r^T B_B r = F'(1)`. Each step keeps the bracket, takes the Newton
//! step when it stays inside and shrinks the bracket fast enough, and bisects otherwise (the
//! rule of Numerical Recipes' `rtsafe`). So the iteration never leaves `[0, 1]`, never
//! produces NaN from finite input, and stops after at most [`kernel::MAX_ITERATIONS`] evaluations.
//!
//! The first evaluation of the spheroid path may end the iteration at once with a root
//! certified by a bound on the Taylor polynomial of `g` ([`kernel::certify`]).
//!
//! The iteration itself is written once, over lanes, in [`kernel::maximise`]; [`maximise`] is
//! its scalar instantiation for the general path.

use super::kernel::{self, EvalL};
use crate::math::Real;

/// What one evaluation returns.
#[derive(Clone, Copy, Debug)]
pub struct Eval {
    /// A positive multiple of `F'(l)` (same sign, same root).
    pub g: Real,
    /// Its derivative.
    pub dg: Real,
    /// `F(l) >= 1`: since `F(l)` is a lower bound of `mu^2`, the pair does not overlap.
    pub separated: bool,
}

/// Finds the maximiser in `[0, 1]` starting from `x0`. Returns `(lambda, evaluations)`, or
/// `None` when `reject_separated` and some iterate has `F >= 1`. This is
/// [`kernel::maximise`], the one implementation of the rules above, on `f64`.
#[inline]
pub fn maximise(
    eval: impl Fn(Real) -> Eval,
    x0: Real,
    reject_separated: bool,
) -> Option<(Real, u32)> {
    let m = kernel::maximise(&Scalar(eval), x0, false, reject_separated);
    if m.rejected { None } else { Some((m.lambda, m.evaluations as u32)) }
}

/// A scalar evaluation as a [`kernel::Objective`] (no certified root).
struct Scalar<E>(E);

impl<E: Fn(Real) -> Eval> kernel::Objective<Real> for Scalar<E> {
    #[inline(always)]
    fn eval(&self, l: Real) -> EvalL<Real> {
        let e = (self.0)(l);
        EvalL::plain(e.g, e.dg, e.separated)
    }
}
