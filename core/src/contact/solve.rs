//! Safeguarded, bracketed Newton iteration for the maximiser of the concave PW function `F`.
//!
//! The root of `g` (a positive multiple of `F'`) is bracketed by `[0, 1]` from the start:
//! `F'(0) = r^T B_A r > 0 > -r^T B_B r = F'(1)`. Each step keeps the bracket, takes the Newton
//! step when it stays inside and shrinks the bracket fast enough, and bisects otherwise (the
//! rule of Numerical Recipes' `rtsafe`). So the iteration never leaves `[0, 1]`, never
//! produces NaN from finite input, and stops after at most [`MAX_ITERATIONS`] evaluations.

use crate::math::Real;

/// Hard bound on evaluations of `g`. Bisection alone reaches `2^-64` in 64 steps, so this is
/// never the binding stop in practice.
pub const MAX_ITERATIONS: u32 = 96;

/// Newton steps below this size end the iteration: the next step would be below `1e-24`.
const STEP_TOLERANCE: Real = 1e-13;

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
/// `None` when `reject_separated` and some iterate has `F >= 1`.
pub fn maximise(
    mut eval: impl FnMut(Real) -> Eval,
    x0: Real,
    reject_separated: bool,
) -> Option<(Real, u32)> {
    let (mut lo, mut hi) = (0.0, 1.0);
    // Keep the start strictly inside; NaN guesses fall back to the middle.
    let mut x = if x0 > 1e-12 && x0 < 1.0 - 1e-12 { x0 } else { 0.5 };
    let mut dx_old = 1.0;
    let mut dx = 1.0;
    let mut n = 0;
    while n < MAX_ITERATIONS {
        let e = eval(x);
        n += 1;
        if reject_separated && e.separated {
            return None;
        }
        if e.g == 0.0 {
            break;
        }
        if e.g > 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let step = e.g / e.dg;
        if step.abs() < STEP_TOLERANCE {
            // Converged: the Newton step is below the tolerance (and may not even move `x`,
            // which the bracket test below would misread as leaving the bracket).
            x -= step;
            break;
        }
        let newton = x - step;
        let accept =
            e.dg != 0.0 && newton > lo && newton < hi && (2.0 * e.g).abs() <= (dx_old * e.dg).abs();
        dx_old = dx;
        let next = if accept { newton } else { 0.5 * (lo + hi) };
        dx = next - x;
        x = next;
        // A small bisection step says only that the bracket is small, not that `x` is
        // accurate: stop on it only once the bracket is at round-off.
        if (accept && dx.abs() < STEP_TOLERANCE) || hi - lo < 4.0 * Real::EPSILON {
            break;
        }
    }
    Some((x, n))
}
