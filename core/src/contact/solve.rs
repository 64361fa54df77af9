//! Safeguarded, bracketed Newton iteration for the maximiser of the concave PW function `F`.
//!
//! The root of `g` (a positive multiple of `F'`) is bracketed by `[0, 1]` from the start:
//! `F'(0) = r^T B_A r > 0 > -r^T B_B r = F'(1)`. Each step keeps the bracket, takes the Newton
//! step when it stays inside and shrinks the bracket fast enough, and bisects otherwise (the
//! rule of Numerical Recipes' `rtsafe`). So the iteration never leaves `[0, 1]`, never
//! produces NaN from finite input, and stops after at most [`MAX_ITERATIONS`] evaluations.
//!
//! The iteration itself is written once, over lanes, in [`kernel::maximise`]; [`maximise`] is
//! its scalar instantiation for the general path.

use super::kernel::{self, EvalL};
use crate::math::Real;

/// Hard bound on evaluations of `g`. Bisection alone reaches `2^-64` in 64 steps, so this is
/// never the binding stop in practice.
pub const MAX_ITERATIONS: u32 = 96;

/// Newton steps below this size end the iteration: the next step would be below `1e-24`.
/// (A looser `1e-9`, taken without a confirming evaluation, saves one evaluation per pair,
/// about 8 % of a step. It was tried and reverted after a proptest of
/// `tests/contact_properties.rs` found the spheroid and general paths 1.3e-12 apart in `f_A`;
/// the same test then failed at `1e-13` too, on needles, from the conditioning of `G`, so
/// that failure may not have been the tolerance's. Re-enabling it needs that checked.)
pub(crate) const STEP_TOLERANCE: Real = 1e-13;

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
    mut eval: impl FnMut(Real) -> Eval,
    x0: Real,
    reject_separated: bool,
) -> Option<(Real, u32)> {
    let m = kernel::maximise(
        |l: Real| {
            let e = eval(l);
            EvalL { g: e.g, dg: e.dg, separated: e.separated }
        },
        x0,
        false,
        reject_separated,
    );
    if m.rejected { None } else { Some((m.lambda, m.evaluations as u32)) }
}
