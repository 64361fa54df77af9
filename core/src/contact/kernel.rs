//! The pair kernel, written once over a [`Lane`]: with `L = f64` it is the scalar kernel of
//! every backend (through [`super::contact_spheroids`], [`super::solve::maximise`] and
//! [`crate::force::pair_force`]); with a SIMD lane type it solves `L::LANES` pairs at once.
//! The two cannot drift apart because they are the same code.
//!
//! * [`maximise`]: the safeguarded, bracketed Newton iteration of [`super::solve`], per lane.
//!   Lanes converge at different iterations, so nothing branches on a lane's data: every rule
//!   is a mask, and a lane that has stopped (converged, rejected, or bracket at round-off) is
//!   *frozen*: its `x`, bracket and step history are no longer written, since the bracket
//!   logic would otherwise move a converged lane off its root. The loop runs while any lane
//!   is active and at most [`MAX_ITERATIONS`] times, so every lane does a bounded number of
//!   evaluations, and each lane's count is that of the scalar iteration on its own.
//! * [`solve_spheroids`]: the spheroid fast path (invariants, `g`/`dg`, `G^-1 r`; see
//!   [`super::spheroid`] for the equations).
//! * [`assemble`]: `mu`, energy, `f_A`, torques and levers from a converged solve.
//! * [`pair_terms`], [`virial`]: what a listed pair adds to the forces, torques and virials,
//!   elastic plus contact dissipation (seed eqs. 1.27-1.28).
//!
//! Every expression is in the order of the scalar code it replaced, and lane arithmetic is
//! exact-rounded without fused multiply-add (see [`super::lane`]), so lane `i` of a SIMD
//! evaluation has the bits of the `f64` evaluation of pair `i`.

use super::lane::{Lane, LaneMask, Mat3L, Vec3L};
use crate::math::Real;

/// Hard bound on evaluations of `g`. Bisection alone reaches `2^-64` in 64 steps, so this is
/// never the binding stop in practice.
pub const MAX_ITERATIONS: u32 = 96;

/// A Newton step below this size is taken and ends the iteration, without an evaluation to
/// confirm it: near the root Newton's error squares each step (`e' ~ C e^2`), so the iterate
/// after such a step is within about `C 1e-18` of the root. `mu` is stationary in `lambda`
/// and is off by less still; the contact point and forces move with `lambda` itself, so for
/// needles (large `C`) the spheroid and general paths can differ by ~1e-12 relative, the
/// conditioning-scaled bound of `tests/contact_properties.rs`. (A warm start near the root
/// usually stops earlier, at the certified first step of [`certify`].)
pub(crate) const STEP_TOLERANCE: Real = 1e-9;

/// One evaluation of `g` (a positive multiple of `F'`) per lane.
#[derive(Clone, Copy, Debug)]
pub struct EvalL<L: Lane> {
    /// `g(l)`.
    pub g: L,
    /// `g'(l)`.
    pub dg: L,
    /// `F(l) >= 1`: the pair does not overlap.
    pub separated: L::Mask,
    /// Lanes where `root` is certified (see [`certify`]); never set unless asked for.
    pub certified: L::Mask,
    /// A root of `g` within [`CERTIFIED_TOLERANCE`] of the true one, in certified lanes.
    pub root: L,
}

impl<L: Lane> EvalL<L> {
    /// An evaluation without a certified root.
    #[inline(always)]
    pub fn plain(g: L, dg: L, separated: L::Mask) -> Self {
        EvalL { g, dg, separated, certified: L::Mask::from_bool(false), root: g }
    }
}

/// Largest error in `lambda` of a certified step ([`certify`]). The bound is exact in real
/// arithmetic; in floating point the root of `g` is known only to the rounding of `g` itself
/// (about `1e-16` of its terms over `|g'|`), as for any stop of the iteration.
pub const CERTIFIED_TOLERANCE: Real = 1e-13;

/// A certified root of the polynomial `h(t) = g(x0 + t) = sum_{k=0}^{6} c_k t^k` near `t = 0`
/// (its Taylor coefficients at `x0`): the step `t1 = -c0 c1 / (c1^2 - c0 c2)` of the quadratic
/// model (Halley's form) is accepted when, on `J = [t1 - eps, t1 + eps]` with
/// `eps` = [`CERTIFIED_TOLERANCE`] and `tau = |t1| + eps`, the bound of `|h(t1)|`
/// `res = |c0 + c1 t1 + c2 t1^2| + sum_{k>=3} |c_k| |t1|^k` and the lower bound of `|h'|` on `J`
/// `m = |c1| - 2 |c2| tau - sum_{k>=3} k |c_k| tau^(k-1)` satisfy `m > 0` and `res <= m eps`:
/// then `h` is monotonic on `J` and has its one root there, within `res / m <= eps` of `t1`.
/// The result must also lie in `(eps, 1 - eps)`, where `g` has its only root (concave `F`).
/// Returns `(x0 + t1, accepted)`.
#[inline(always)]
pub fn certify<L: Lane>(x0: L, c: [L; 7]) -> (L, L::Mask) {
    let [c0, c1, c2, c3, c4, c5, c6] = c;
    let t1 = -(c0 * c1) / (c1 * c1 - c0 * c2);
    let a = t1.abs();
    let eps = L::splat(CERTIFIED_TOLERANCE);
    let (a3, a4, a5, a6) = (c3.abs(), c4.abs(), c5.abs(), c6.abs());
    let res = (c0 + t1 * (c1 + t1 * c2)).abs() + a * a * a * (a3 + a * (a4 + a * (a5 + a * a6)));
    let tau = a + eps;
    let k = |x: Real| L::splat(x);
    let slope = tau
        * (k(2.0) * c2.abs()
            + tau * (k(3.0) * a3 + tau * (k(4.0) * a4 + tau * (k(5.0) * a5 + tau * k(6.0) * a6))));
    let m = c1.abs() - slope;
    let root = x0 + t1;
    let ok = m.gt(k(0.0)) & res.le(m * eps) & root.gt(eps) & root.lt(k(1.0) - eps);
    (root, ok)
}

/// Result of [`maximise`] per lane.
#[derive(Clone, Copy, Debug)]
pub struct Maximum<L: Lane> {
    /// The maximiser (in rejected lanes: the iterate at which the lane was rejected).
    pub lambda: L,
    /// Evaluations of `g` this lane took (an integer), at most [`MAX_ITERATIONS`].
    pub evaluations: L,
    /// Lanes rejected as separated (given on entry, or `F >= 1` at an iterate).
    pub rejected: L::Mask,
}

/// What [`maximise`] evaluates: `g` at a point, and on the first evaluation optionally a
/// certified root as well.
pub trait Objective<L: Lane> {
    /// `g`, `g'` and the separation test at `l` (no certified root).
    fn eval(&self, l: L) -> EvalL<L>;
    /// The first evaluation: as [`Objective::eval`], and may offer a certified root
    /// ([`certify`]), which ends the lane's iteration there.
    #[inline(always)]
    fn eval_first(&self, l: L) -> EvalL<L> {
        self.eval(l)
    }
}

/// The state of the iteration of [`maximise`] per lane.
#[derive(Clone, Copy, Debug)]
struct Iteration<L: Lane> {
    x: L,
    lo: L,
    hi: L,
    dx: L,
    dx_old: L,
    n: L,
    rejected: L::Mask,
    active: L::Mask,
}

impl<L: Lane> Iteration<L> {
    /// The rules of [`super::solve`] for one evaluation `e` at `self.x`.
    #[inline(always)]
    fn update(&mut self, e: &EvalL<L>, reject_separated: bool) {
        let zero = L::splat(0.0);
        let tol = L::splat(STEP_TOLERANCE);
        let Iteration { x, lo, hi, dx, dx_old, n, rejected, active } = self;
        *n = L::select(*active, *n + L::splat(1.0), *n);
        if reject_separated {
            let r = *active & e.separated;
            *rejected = *rejected | r;
            *active = *active & !r;
        }
        // An exact root: stop with `x` as it is.
        *active = *active & !e.g.eq(zero);
        // A certified root: take it and stop.
        let done = *active & e.certified;
        *x = L::select(done, e.root, *x);
        *active = *active & !done;
        if !active.any() {
            return;
        }
        let up = e.g.gt(zero);
        *lo = L::select(*active & up, *x, *lo);
        *hi = L::select(*active & !up, *x, *hi);
        let step = e.g / e.dg;
        // Converged: the Newton step is below the tolerance (and may not even move `x`,
        // which the bracket test below would misread as leaving the bracket).
        let small = *active & step.abs().lt(tol);
        *x = L::select(small, *x - step, *x);
        *active = *active & !small;
        let newton = *x - step;
        let accept = e.dg.ne(zero)
            & newton.gt(*lo)
            & newton.lt(*hi)
            & (L::splat(2.0) * e.g).abs().le((*dx_old * e.dg).abs());
        *dx_old = L::select(*active, *dx, *dx_old);
        let next = L::select(accept, newton, L::splat(0.5) * (*lo + *hi));
        *dx = L::select(*active, next - *x, *dx);
        *x = L::select(*active, next, *x);
        // A small bisection step says only that the bracket is small, not that `x` is
        // accurate: stop on it only once the bracket is at round-off.
        let stop = (accept & dx.abs().lt(tol)) | (*hi - *lo).lt(L::splat(4.0 * Real::EPSILON));
        *active = *active & !stop;
    }
}

/// Finds the maximiser in `[0, 1]` per lane, starting from `x0`, by the rules of
/// `contact::solve`. Lanes set in `rejected` are frozen from the start; with
/// `reject_separated`, a lane whose iterate has `F >= 1` is rejected and frozen. The first
/// evaluation may certify a root ([`Objective::eval_first`]): one evaluation for a warm start
/// near the root.
#[inline(always)]
pub fn maximise<L: Lane>(
    objective: &impl Objective<L>,
    x0: L,
    rejected: L::Mask,
    reject_separated: bool,
) -> Maximum<L> {
    let mut it = Iteration::first(objective, x0, rejected, reject_separated);
    let mut iteration = 1;
    while iteration < MAX_ITERATIONS && it.active.any() {
        iteration += 1;
        it.update(&objective.eval(it.x), reject_separated);
    }
    it.result()
}

/// The first evaluation of [`maximise`] alone: its result when that evaluation ended every
/// lane (a certified warm start, or a rejection), `None` when some lane goes on. The same
/// operations as [`maximise`] up to there, so the same bits.
#[inline(always)]
pub fn maximise_first<L: Lane>(
    objective: &impl Objective<L>,
    x0: L,
    reject_separated: bool,
) -> Option<Maximum<L>> {
    let it = Iteration::first(objective, x0, L::Mask::from_bool(false), reject_separated);
    (!it.active.any()).then(|| it.result())
}

impl<L: Lane> Iteration<L> {
    /// The iteration after its first evaluation (none when every lane is `rejected`).
    #[inline(always)]
    fn first(
        objective: &impl Objective<L>,
        x0: L,
        rejected: L::Mask,
        reject_separated: bool,
    ) -> Self {
        let one = L::splat(1.0);
        // Keep the start strictly inside; NaN guesses fall back to the middle.
        let inside = x0.gt(L::splat(1e-12)) & x0.lt(L::splat(1.0 - 1e-12));
        let mut it = Iteration {
            x: L::select(inside, x0, L::splat(0.5)),
            lo: L::splat(0.0),
            hi: one,
            dx: one,
            dx_old: one,
            n: L::splat(0.0),
            rejected,
            active: !rejected,
        };
        if it.active.any() {
            it.update(&objective.eval_first(it.x), reject_separated);
        }
        it
    }

    #[inline(always)]
    fn result(&self) -> Maximum<L> {
        Maximum { lambda: self.x, evaluations: self.n, rejected: self.rejected }
    }
}

/// A spheroid per lane in the world frame: unit symmetry axis `u`, `a^2` along it, `b^2`
/// across it (the lane form of [`super::SpheroidFrame`]).
#[derive(Clone, Copy, Debug)]
pub struct SpheroidL<L> {
    /// Unit symmetry axis.
    pub axis: Vec3L<L>,
    /// `a^2`.
    pub a2: L,
    /// `b^2`.
    pub b2: L,
}

impl<L: Lane> SpheroidL<L> {
    /// The square of the largest semi-axis (the bounding sphere's radius).
    #[inline(always)]
    pub fn bounding_radius_squared(&self) -> L {
        self.a2.max(self.b2)
    }

    /// `B^-1 v = b^2 v + (a^2 - b^2)(u.v) u`.
    #[inline(always)]
    pub fn apply_inverse_belonging(&self, v: &Vec3L<L>) -> Vec3L<L> {
        v.scale(self.b2) + self.axis.scale((self.a2 - self.b2) * self.axis.dot(v))
    }
}

/// The invariants of a pair and the coefficients of `s, p, q` in `l` (see the module doc of
/// `contact/spheroid.rs`); [`Invariants::LEN`] lanes, which the pair pipeline keeps in
/// columns between the stages of its solve ([`Invariants::to_lanes`]).
#[derive(Clone, Copy, Debug)]
pub struct Invariants<L> {
    rr: L,
    /// `|u_A x r|^2`, `|u_B x r|^2`.
    ta: L,
    tb: L,
    /// `(r.(u_A x u_B))^2`, `|u_A x u_B|^2`.
    k: L,
    e: L,
    xa: L,
    xb: L,
    c: L,
    ba2: L,
    ds: L,
    da: L,
    db: L,
}

impl<L: Lane> Invariants<L> {
    /// Lanes of [`Invariants::to_lanes`].
    pub const LEN: usize = 12;

    /// The fields in a fixed order.
    #[inline(always)]
    pub fn to_lanes(&self) -> [L; 12] {
        let Invariants { rr, ta, tb, k, e, xa, xb, c, ba2, ds, da, db } = *self;
        [rr, ta, tb, k, e, xa, xb, c, ba2, ds, da, db]
    }

    /// The inverse of [`Invariants::to_lanes`].
    #[inline(always)]
    pub fn from_lanes(v: [L; 12]) -> Self {
        let [rr, ta, tb, k, e, xa, xb, c, ba2, ds, da, db] = v;
        Invariants { rr, ta, tb, k, e, xa, xb, c, ba2, ds, da, db }
    }

    /// The invariants of the pair `r = r_B - r_A`.
    #[inline(always)]
    pub fn new(r: &Vec3L<L>, a: &SpheroidL<L>, b: &SpheroidL<L>) -> Self {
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

    /// The iteration's start: `guess`, or where it is NaN the sphere-equivalent start.
    #[inline(always)]
    pub fn start(&self, a: &SpheroidL<L>, b: &SpheroidL<L>, guess: L) -> L {
        let cold = guess.is_nan();
        if cold.any() {
            // Sphere-equivalent start `rho_A / (rho_A + rho_B)`, `rho^2 = rhat^T B^-1 rhat`.
            let inv_rr = L::splat(1.0) / self.rr.max(L::splat(Real::MIN_POSITIVE));
            let ra = (a.b2 + self.da * self.xa * self.xa * inv_rr).sqrt();
            let rb = (b.b2 + self.db * self.xb * self.xb * inv_rr).sqrt();
            L::select(cold, ra / (ra + rb), guess)
        } else {
            guess
        }
    }

    /// `g = P'Q - PQ'`, its derivative, and whether `F = P/Q >= 1` at `l`; with `certify`
    /// also a certified root from the Taylor coefficients of `g` at `l` ([`certify`]).
    #[inline(always)]
    fn evaluate(&self, l: L, certify: bool) -> EvalL<L> {
        let Invariants { rr, ta, tb, k, e, ba2, ds, da, db, .. } = *self;
        let one = L::splat(1.0);
        let two = L::splat(2.0);
        let s = ba2 + l * ds;
        let p = (one - l) * da;
        let q = l * db;
        let ptq = p * ta + q * tb;
        let ptq1 = db * tb - da * ta;
        let pq = p * q;
        let pq1 = p * db - q * da;
        let pq2 = L::splat(-2.0) * da * db;
        let n0 = s * s * rr + s * ptq + pq * k;
        let n1 = two * s * ds * rr + ds * ptq + s * ptq1 + pq1 * k;
        let n2 = two * ds * ds * rr + two * ds * ptq1 + pq2 * k;
        let sum1 = db - da;
        let d0 = s * s + s * (p + q) + pq * e;
        let d1 = two * s * ds + ds * (p + q) + s * sum1 + pq1 * e;
        let d2 = two * ds * ds + two * ds * sum1 + pq2 * e;
        let q0 = s * d0;
        let q1 = ds * d0 + s * d1;
        let q2 = two * ds * d1 + s * d2;
        let l0 = l * (one - l);
        let l1 = one - two * l;
        let p0 = l0 * n0;
        let p1 = l1 * n0 + l0 * n1;
        let p2 = L::splat(-2.0) * n0 + two * l1 * n1 + l0 * n2;
        // `Q > 0`, so `F = P/Q >= 1` is `P >= Q`: no division.
        let (g, dg, separated) = (p1 * q0 - p0 * q1, p2 * q0 - p0 * q2, p0.ge(q0));
        if !certify {
            return EvalL::plain(g, dg, separated);
        }
        // Taylor coefficients at `l`: `a_k` of `P = l(1-l) N` (quartic; `P''' = -6 N' + 3 l1 N''`,
        // `P'''' = -12 N''`), `b_k` of `Q = s D` (cubic; `Q''' = 3 s' D''`), and `c_m` of
        // `g = P'Q - PQ'`, `c_m = sum_{i+j=m+1} (i - j) a_i b_j` (`c_0 = g`, `c_1 = g'`).
        let k = |x: Real| L::splat(x);
        let (a0, a1, a2) = (p0, p1, k(0.5) * p2);
        let a3 = (k(-6.0) * n1 + k(3.0) * l1 * n2) * k(1.0 / 6.0);
        let a4 = k(-0.5) * n2;
        let (b0, b1, b2) = (q0, q1, k(0.5) * q2);
        let b3 = k(0.5) * ds * d2;
        let c2 = k(3.0) * a3 * b0 + a2 * b1 - a1 * b2 - k(3.0) * a0 * b3;
        let c3 = k(4.0) * a4 * b0 + two * a3 * b1 - two * a1 * b3;
        let c4 = k(3.0) * a4 * b1 + a3 * b2 - a2 * b3;
        let c5 = two * a4 * b2;
        let c6 = a4 * b3;
        let (root, certified) = self::certify(l, [g, dg, c2, c3, c4, c5, c6]);
        EvalL { g, dg, separated, certified, root }
    }

    /// `G(l)^-1 r` by the Woodbury identity.
    #[inline(always)]
    fn g_inverse_r(&self, l: L, r: &Vec3L<L>, ua: &Vec3L<L>, ub: &Vec3L<L>) -> Vec3L<L> {
        let s = self.ba2 + l * self.ds;
        let p = (L::splat(1.0) - l) * self.da;
        let q = l * self.db;
        let det = s * s + s * (p + q) + p * q * self.e;
        // Two reciprocals instead of five divisions (a division is the slowest lane op).
        let inv_det = L::splat(1.0) / det;
        let alpha_a = p * ((s + q) * self.xa - q * self.c * self.xb) * inv_det;
        let alpha_b = q * ((s + p) * self.xb - p * self.c * self.xa) * inv_det;
        (*r - ua.scale(alpha_a) - ub.scale(alpha_b)).scale(L::splat(1.0) / s)
    }
}

impl<L: Lane> Objective<L> for Invariants<L> {
    #[inline(always)]
    fn eval(&self, l: L) -> EvalL<L> {
        self.evaluate(l, false)
    }
    #[inline(always)]
    fn eval_first(&self, l: L) -> EvalL<L> {
        self.evaluate(l, true)
    }
}

/// Lanes whose bounding spheres, of squared radii `a2` and `b2` (each body's
/// [`SpheroidL::bounding_radius_squared`]), are disjoint, so the pair cannot overlap:
/// `|r| >= a + b`, tested without a square root as `t = |r|^2 - a^2 - b^2 >= 0` and
/// `t^2 >= 4 a^2 b^2`.
#[inline(always)]
pub fn bounding_spheres_apart<L: Lane>(r: &Vec3L<L>, a2: L, b2: L) -> L::Mask {
    let t = r.norm_squared() - a2 - b2;
    t.ge(L::splat(0.0)) & (t * t).ge(L::splat(4.0) * a2 * b2)
}

/// Every lane rejected: the `lambda` each keeps ([`solve_spheroids`]) and the evaluations it
/// took.
#[derive(Clone, Copy, Debug)]
pub struct Rejected<L> {
    /// The warm start to keep.
    pub lambda: L,
    /// Evaluations of `g` (an integer).
    pub evaluations: L,
}

/// A converged solve per lane.
#[derive(Clone, Copy, Debug)]
pub struct SolutionL<L: Lane> {
    /// `lambda = argmax F`.
    pub lambda: L,
    /// `G(lambda)^-1 r`.
    pub y: Vec3L<L>,
    /// Evaluations of `g` (an integer).
    pub iterations: L,
    /// Lanes rejected as separated (their other fields are meaningless).
    pub rejected: L::Mask,
}

/// Solves for `lambda` between two spheroids per lane; `r = r_B - r_A`. `guess` is the
/// starting `lambda` per lane, NaN for the sphere-equivalent cold start. With
/// `reject_separated`, lanes whose bounding spheres are apart or whose `F` reaches 1 are
/// rejected. A rejected lane's `lambda` is the warm start to keep for the pair: the guess
/// where the bounding spheres are apart, else the iterate at which `F` reached 1 (so a pair
/// that stays separated does not pay the cold start again). `Err` when every lane is
/// rejected.
#[inline(always)]
pub fn solve_spheroids<L: Lane>(
    r: &Vec3L<L>,
    a: &SpheroidL<L>,
    b: &SpheroidL<L>,
    guess: L,
    reject_separated: bool,
) -> Result<SolutionL<L>, Rejected<L>> {
    let apart = if reject_separated {
        bounding_spheres_apart(r, a.bounding_radius_squared(), b.bounding_radius_squared())
    } else {
        L::Mask::from_bool(false)
    };
    if apart.all() {
        return Err(Rejected { lambda: guess, evaluations: L::splat(0.0) });
    }
    solve_candidates(r, a, b, guess, apart, reject_separated)
}

/// [`solve_spheroids`] after its bounding-sphere test, for lanes whose result `apart` is
/// known (the pair pipeline passes its prefilter's survivors, none apart): the same
/// operations, so the same bits.
#[inline(always)]
pub fn solve_candidates<L: Lane>(
    r: &Vec3L<L>,
    a: &SpheroidL<L>,
    b: &SpheroidL<L>,
    guess: L,
    apart: L::Mask,
    reject_separated: bool,
) -> Result<SolutionL<L>, Rejected<L>> {
    let inv = Invariants::new(r, a, b);
    let x0 = inv.start(a, b, guess);
    let m = maximise(&inv, x0, apart, reject_separated);
    conclude(&inv, r, &a.axis, &b.axis, guess, apart, &m)
}

/// The end of [`solve_candidates`] from the maximum `m` of its iteration: `G^-1 r`, or `Err`
/// when every lane is rejected. `ua`, `ub` are the bodies' axes.
#[inline(always)]
pub fn conclude<L: Lane>(
    inv: &Invariants<L>,
    r: &Vec3L<L>,
    ua: &Vec3L<L>,
    ub: &Vec3L<L>,
    guess: L,
    apart: L::Mask,
    m: &Maximum<L>,
) -> Result<SolutionL<L>, Rejected<L>> {
    let lambda = L::select(apart, guess, m.lambda);
    if m.rejected.all() {
        return Err(Rejected { lambda, evaluations: m.evaluations });
    }
    Ok(SolutionL {
        lambda,
        y: inv.g_inverse_r(m.lambda, r, ua, ub),
        iterations: m.evaluations,
        rejected: m.rejected,
    })
}

/// Geometry, energy, forces and torques of a pair per lane (the lane form of
/// [`super::Contact`]).
#[derive(Clone, Copy, Debug)]
pub struct ContactL<L: Lane> {
    /// Perram-Wertheim rescaling factor (`< 1`: overlap).
    pub mu: L,
    /// Maximiser of `F`.
    pub lambda: L,
    /// `r_C - r_A`.
    pub lever_a: Vec3L<L>,
    /// `r_C - r_B`.
    pub lever_b: Vec3L<L>,
    /// Overlap energy (0 where `mu >= 1`).
    pub energy: L,
    /// Elastic force on A (0 where `mu >= 1`).
    pub f_a: Vec3L<L>,
    /// Elastic torque on A about its centre.
    pub tau_a: Vec3L<L>,
    /// Elastic force on B.
    pub f_b: Vec3L<L>,
    /// Elastic torque on B about its centre.
    pub tau_b: Vec3L<L>,
    /// Evaluations of the `lambda` solve.
    pub iterations: L,
    /// Lanes rejected as separated (their other fields are meaningless).
    pub rejected: L::Mask,
}

/// The rescaling factor `mu = sqrt(lambda (1 - lambda) r.y)` of a converged solve
/// (`y = G^-1 r`).
#[inline(always)]
pub fn rescaling_factor<L: Lane>(r: &Vec3L<L>, lambda: L, y: &Vec3L<L>) -> L {
    (lambda * (L::splat(1.0) - lambda) * r.dot(y)).sqrt()
}

/// The contact from a converged solve (`lambda`, `y = G^-1 r`) and the lever
/// `lever_a = (1-lambda) B_A^-1 y`; see [`super`] for the equations.
#[inline(always)]
pub fn assemble<L: Lane>(
    r: &Vec3L<L>,
    lambda: L,
    y: &Vec3L<L>,
    lever_a: Vec3L<L>,
    k_e: L,
    iterations: L,
    rejected: L::Mask,
) -> ContactL<L> {
    let mu = rescaling_factor(r, lambda, y);
    let mut c = assemble_with_mu(r, lambda, mu, y, lever_a, k_e);
    (c.iterations, c.rejected) = (iterations, rejected);
    c
}

/// [`assemble`] with `mu` already computed by [`rescaling_factor`] (no iterations counted,
/// no lane rejected).
#[inline(always)]
pub fn assemble_with_mu<L: Lane>(
    r: &Vec3L<L>,
    lambda: L,
    mu: L,
    y: &Vec3L<L>,
    lever_a: Vec3L<L>,
    k_e: L,
) -> ContactL<L> {
    let one = L::splat(1.0);
    let l = lambda;
    let ll = l * (one - l);
    let lever_b = lever_a - *r;
    let overlap = mu.lt(one);
    let om = one - mu;
    let energy = L::select(overlap, L::splat(0.5) * k_e * om * om, L::splat(0.0));
    let f_a = Vec3L::select(overlap, &y.scale(-k_e * om * ll / mu), &Vec3L::zeros());
    let f_b = -f_a;
    ContactL {
        mu,
        lambda: l,
        lever_a,
        lever_b,
        energy,
        f_a,
        tau_a: lever_a.cross(&f_a),
        f_b,
        tau_b: lever_b.cross(&f_b),
        iterations: L::splat(0.0),
        rejected: L::Mask::from_bool(false),
    }
}

/// Contact of two spheroids per lane; `r = r_B - r_A`, `guess` NaN for a cold start. Rejected
/// lanes carry the `lambda` to keep ([`solve_spheroids`]); `Err` only with `reject_separated`
/// when every lane is rejected.
#[inline(always)]
pub fn contact_spheroids<L: Lane>(
    r: &Vec3L<L>,
    a: &SpheroidL<L>,
    b: &SpheroidL<L>,
    k_e: L,
    guess: L,
    reject_separated: bool,
) -> Result<ContactL<L>, Rejected<L>> {
    let sol = solve_spheroids(r, a, b, guess, reject_separated)?;
    let lever_a = a.apply_inverse_belonging(&sol.y).scale(L::splat(1.0) - sol.lambda);
    Ok(assemble(r, sol.lambda, &sol.y, lever_a, k_e, sol.iterations, sol.rejected))
}

/// Velocities of a pair per lane, for contact dissipation.
#[derive(Clone, Copy, Debug)]
pub struct MotionL<L> {
    /// Velocity of `i`.
    pub v_i: Vec3L<L>,
    /// Angular velocity of `i`.
    pub omega_i: Vec3L<L>,
    /// Velocity of the minimum image of `j` (Lees-Edwards shifted).
    pub v_j: Vec3L<L>,
    /// Angular velocity of `j`.
    pub omega_j: Vec3L<L>,
}

/// What an overlapping pair `(i, j)` contributes, per lane (the lane form of
/// [`crate::force::PairForce`] without energy and `mu`; the virials are [`virial`] of the two
/// forces).
#[derive(Clone, Copy, Debug)]
pub struct PairTermsL<L> {
    /// Total force on `i` (on `j`: minus this).
    pub f_i: Vec3L<L>,
    /// Torque on `i` about its centre.
    pub tau_i: Vec3L<L>,
    /// Torque on `j` about its centre.
    pub tau_j: Vec3L<L>,
    /// The contact-dissipation force on `i` (`None` without dissipation).
    pub f_dis: Option<Vec3L<L>>,
}

/// Forces and torques of a pair from its contact (A = `i`, B = `j`, `r = r_j - r_i`), with
/// contact dissipation `f = -k_d (v_i^C - v_j^C)` at the contact point when `dissipation` is
/// given as `(motion, k_d)`.
#[inline(always)]
pub fn pair_terms<L: Lane>(
    c: &ContactL<L>,
    dissipation: Option<(&MotionL<L>, L)>,
) -> PairTermsL<L> {
    let mut f_i = c.f_a;
    let mut tau_i = c.tau_a;
    let mut tau_j = c.tau_b;
    let mut f_dis = None;
    if let Some((m, k_d)) = dissipation {
        let v_i = m.v_i + m.omega_i.cross(&c.lever_a);
        let v_j = m.v_j + m.omega_j.cross(&c.lever_b);
        let f = (v_i - v_j).scale(-k_d);
        f_i = f_i + f;
        tau_i = tau_i + c.lever_a.cross(&f);
        tau_j = tau_j - c.lever_b.cross(&f);
        f_dis = Some(f);
    }
    PairTermsL { f_i, tau_i, tau_j, f_dis }
}

/// The pair's virial `r_ij f^T` (`r_ij = -r = r_i - r_j`) of a force `f` on `i`.
#[inline(always)]
pub fn virial<L: Lane>(r: &Vec3L<L>, f: &Vec3L<L>) -> Mat3L<L> {
    (-*r).outer(f)
}
