//! Weighted nonlinear fits of the scaling analysis (seed sections 1.2.3 and 1.3): the
//! scaling collapse of pressure or shear stress (eq. 1.14), the soft- to hard-core mapping
//! (eq. 1.18) and the divergence of the relaxation time (eqs. 1.4-1.5).
//!
//! Plain data in, plain data out: no files, no printing.
//!
//! ## How every fit works
//! All three models are fitted in log space with the Levenberg-Marquardt algorithm of the
//! `levenberg-marquardt` crate: the residual of point `i` is
//! `r_i = (ln y_i - ln model_i) / (y_err_i / y_i)`, so that `chi^2 = sum_i r_i^2` is the
//! seed's eq. 1.16 to first order in the relative error. `chi^2 / dof` with
//! `dof = points - free parameters` is reported; more points than free parameters are needed.
//!
//! Errors are the seed's "noise in the input" errors (section 1.3.2.2): the fit is repeated
//! `refits` times on data redrawn from their error bars, `y_i -> y_i + y_err_i N(0, 1)`
//! (xoshiro256++ from `seed`, Box-Muller normals; a redrawn value `<= 0`, which only happens
//! for relative errors of tens of per cent, is drawn again). Each refit starts from the best
//! fit and keeps the weights `y_i / y_err_i` of the original data. The reported error of a
//! parameter is the standard deviation of its refitted values; derived quantities (`beta`
//! of the collapse, the prefactors `A`) get theirs from the same refits. A refit that fails
//! to converge is dropped and counted; more than a tenth of failures is an error.
//!
//! A fit that is not trusted is an error, never a result: too few points, a value that
//! needs a logarithm and is `<= 0` (with its row index in the input slice), a model that
//! does not converge, or a singular one (a reciprocal condition number below
//! [`SINGULAR_RCOND`] of the column-normalised weighted Jacobian at the optimum, e.g. data at
//! a single shear rate, where `q` and `a_0` cannot be told apart).
//!
//! ## Conventions (those of the seed, section 1.3.1.2)
//! * `X = (phi - phi_J) gamma_dot^h` and `Y = y gamma_dot^(-q)`, with `q = q_p = y_p / (nu z)`
//!   (`> 0`) and `h = h_p = -1 / (nu z)`, so **`h < 0`**: `gamma_dot^h` grows as the shear
//!   rate goes to zero, as it must for `X` to be the scaling variable `dphi / gamma_dot^(1/nu z)`.
//! * `beta = (q - 1) / h` (`> 0` for `0 < q < 1`, `h < 0`), the exponent of
//!   `eta_p ~ (phi_J - phi)^(-beta)` (eqs. 1.1, 1.13).
//! * The mapping exponent on the energy is `w = 1 / y_E = -h / (2 q)` (eqs. 1.17, 1.18),
//!   [`CollapseFit::mapping_exponent`]; the mapping's `A`, `c` and `w` are reported separately
//!   (physics.md correction 4).

use nalgebra::{DMatrix, DVector};
use spherojam_core::math::{Real, exp, ln, sqrt};

/// Below this reciprocal condition number (smallest over largest singular value of the
/// weighted Jacobian with unit-norm columns) a fit is [`FitError::Singular`].
pub const SINGULAR_RCOND: Real = 1e-10;

/// At most this many passes of the `|X|` window of the collapse.
pub const MAX_WINDOW_PASSES: usize = 20;

/// A measured point: packing fraction, shear rate, a positive observable and its standard
/// error. For [`collapse`] `y` is the pressure or the shear stress; for [`relaxation`] the
/// relaxation time `tau` (where `gamma_dot` is only looked at by a shear-rate window).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Packing fraction.
    pub phi: Real,
    /// Shear rate.
    pub gamma_dot: Real,
    /// The observable, `> 0`.
    pub y: Real,
    /// Its standard error, `> 0`.
    pub y_err: Real,
}

/// A point of the soft- to hard-core mapping: [`Point`] with the energy per particle `e`.
/// `y` is `eta_p = p / gamma_dot`. The error of `e` is not used (it is taken as exact).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MappingPoint {
    /// Packing fraction.
    pub phi: Real,
    /// Shear rate (only looked at by a shear-rate window).
    pub gamma_dot: Real,
    /// Energy per particle `E`, `> 0`.
    pub e: Real,
    /// `eta_p`, `> 0`.
    pub y: Real,
    /// Its standard error, `> 0`.
    pub y_err: Real,
}

/// Why a fit was not done or is not to be trusted.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    /// No more points (in the window) than free parameters.
    #[error("{points} points for {params} free parameters: need more points than parameters")]
    TooFewPoints {
        /// Points in the window.
        points: usize,
        /// Free parameters.
        params: usize,
    },
    /// A value that the fit takes the logarithm of (or divides by) is zero or negative.
    #[error("row {row}: {field} must be > 0 (the fit takes its logarithm), got {value}")]
    NonPositive {
        /// Index of the row in the input slice.
        row: usize,
        /// Which field.
        field: &'static str,
        /// Its value.
        value: Real,
    },
    /// A value the fit needs is NaN or infinite.
    #[error("row {row}: {field} must be finite, got {value}")]
    NonFinite {
        /// Index of the row in the input slice.
        row: usize,
        /// Which field.
        field: &'static str,
        /// Its value.
        value: Real,
    },
    /// The parameters are not determined by the data (see [`SINGULAR_RCOND`]).
    #[error(
        "singular fit: the data do not determine the parameters (reciprocal condition number {rcond:e})"
    )]
    Singular {
        /// Reciprocal condition number of the column-normalised weighted Jacobian.
        rcond: Real,
    },
    /// Levenberg-Marquardt stopped without converging.
    #[error("the fit did not converge: {reason}")]
    NotConverged {
        /// Why it stopped.
        reason: &'static str,
    },
    /// Too many of the resampling refits did not converge.
    #[error("{failed} of {total} resampling refits did not converge")]
    RefitsFailed {
        /// Failed refits.
        failed: usize,
        /// Refits tried.
        total: usize,
    },
    /// A window is empty, reversed or not finite.
    #[error("bad window: {0}")]
    BadWindow(&'static str),
    /// An option is out of range.
    #[error("bad option: {0}")]
    BadOptions(&'static str),
    /// The initial guess puts this row outside the model's domain (a non-positive base of a
    /// power, `phi_J - phi + c E^w <= 0` or `phi_J - phi <= 0`).
    #[error("row {row}: the initial guess puts it outside the model's domain")]
    BadInitialGuess {
        /// Index of the row in the input slice.
        row: usize,
    },
    /// The set of points with `|X| <= x_max` kept changing between passes.
    #[error("the |X| window did not settle after {passes} passes")]
    WindowUnstable {
        /// Passes done.
        passes: usize,
    },
}

/// A fitted value with its resampled error (standard deviation over the refits; `0` for a
/// parameter held fixed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Best-fit value.
    pub value: Real,
    /// Standard deviation over the resampling refits.
    pub error: Real,
}

/// Goodness of fit and bookkeeping, common to all fits.
#[derive(Clone, Debug, PartialEq)]
pub struct FitStats {
    /// `chi^2` of the best fit (log-space residuals, see the module doc).
    pub chi2: Real,
    /// Degrees of freedom, points minus free parameters.
    pub dof: usize,
    /// `chi^2 / dof`, near 1 for a good model with honest error bars.
    pub chi2_per_dof: Real,
    /// Number of points used.
    pub points: usize,
    /// Their indices in the input slice.
    pub rows: Vec<usize>,
    /// Resampling refits that converged (the errors come from these).
    pub refits: usize,
    /// Resampling refits that did not converge (dropped).
    pub failed_refits: usize,
}

/// A closed range `[lo, hi]` of packing fraction and of shear rate; `None` keeps all.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Window {
    /// Kept packing fractions `[lo, hi]` (an infinite bound makes it one-sided).
    pub phi: Option<(Real, Real)>,
    /// Kept shear rates.
    pub gamma_dot: Option<(Real, Real)>,
}

/// A parameter of [`mapping`]: free (with its initial value) or held fixed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Param {
    /// Fitted, starting here.
    Free(Real),
    /// Held at this value.
    Fixed(Real),
}

impl Param {
    /// The (initial or fixed) value.
    pub fn value(self) -> Real {
        match self {
            Param::Free(v) | Param::Fixed(v) => v,
        }
    }
    /// Whether it is fitted.
    pub fn is_free(self) -> bool {
        matches!(self, Param::Free(_))
    }
}

mod lm;
use lm::*;

// ---------------------------------------------------------------------------------------------
// Input checks and windows.
// ---------------------------------------------------------------------------------------------

fn check_range(r: Option<(Real, Real)>, what: &'static str) -> Result<(), FitError> {
    // Infinite bounds are one-sided windows; NaN or reversed bounds are errors.
    if let Some((lo, hi)) = r
        && (lo.is_nan() || hi.is_nan() || lo > hi)
    {
        return Err(FitError::BadWindow(what));
    }
    Ok(())
}

fn in_range(r: Option<(Real, Real)>, v: Real) -> bool {
    r.is_none_or(|(lo, hi)| v >= lo && v <= hi)
}

fn finite(row: usize, field: &'static str, value: Real) -> Result<Real, FitError> {
    if value.is_finite() { Ok(value) } else { Err(FitError::NonFinite { row, field, value }) }
}

fn positive(row: usize, field: &'static str, value: Real) -> Result<Real, FitError> {
    let v = finite(row, field, value)?;
    if v > 0.0 { Ok(v) } else { Err(FitError::NonPositive { row, field, value }) }
}

impl Window {
    fn check(&self) -> Result<(), FitError> {
        check_range(self.phi, "the phi range must have lo <= hi (infinite bounds: one-sided)")?;
        check_range(
            self.gamma_dot,
            "the gamma_dot range must have lo <= hi (infinite bounds: one-sided)",
        )
    }

    /// Whether row `row` with `(phi, gamma_dot)` is inside; `gamma_dot` is looked at (and must
    /// be finite) only where `use_gamma_dot` or a shear-rate range is set.
    fn keeps(
        &self,
        row: usize,
        phi: Real,
        gamma_dot: Real,
        use_gamma_dot: bool,
    ) -> Result<bool, FitError> {
        finite(row, "phi", phi)?;
        if use_gamma_dot || self.gamma_dot.is_some() {
            finite(row, "gamma_dot", gamma_dot)?;
        }
        Ok(in_range(self.phi, phi) && in_range(self.gamma_dot, gamma_dot))
    }
}

fn guess(value: Real, what: &'static str) -> Result<Real, FitError> {
    if value.is_finite() { Ok(value) } else { Err(FitError::BadOptions(what)) }
}

// ---------------------------------------------------------------------------------------------
// 1. Scaling collapse.
// ---------------------------------------------------------------------------------------------

/// Options of [`collapse`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollapseOptions {
    /// Order `n` of the polynomial in `ln g(X) = sum_{i=0}^{n} a_i X^i` (default 5, the seed's).
    pub order: usize,
    /// Points kept by packing fraction and shear rate.
    pub window: Window,
    /// Keep only points with `|X| <= x_max`. Applied iteratively: first with `X` of the
    /// initial guess, then with `X` of each fit, refitting until the kept set no longer
    /// changes (at most [`MAX_WINDOW_PASSES`] passes, else [`FitError::WindowUnstable`]). The
    /// resampling refits use the final set. `None` (default) keeps all.
    pub x_max: Option<Real>,
    /// Initial `phi_J` (default 0.64).
    pub phi_j: Real,
    /// Initial `q = q_p > 0` (default 0.3).
    pub q: Real,
    /// Initial `h = h_p = -1/(nu z) < 0` in the seed's convention (default -0.2).
    pub h: Real,
    /// Resampling refits for the errors (default 100; at least 2).
    pub refits: usize,
    /// Seed of the resampling.
    pub seed: u64,
}

impl Default for CollapseOptions {
    fn default() -> Self {
        CollapseOptions {
            order: 5,
            window: Window::default(),
            x_max: None,
            phi_j: 0.64,
            q: 0.3,
            h: -0.2,
            refits: 100,
            seed: 0,
        }
    }
}

/// Result of [`collapse`].
#[derive(Clone, Debug, PartialEq)]
pub struct CollapseFit {
    /// Jamming packing fraction.
    pub phi_j: Estimate,
    /// `q = q_p = y_p / (nu z)`.
    pub q: Estimate,
    /// `h = h_p = -1 / (nu z)` (negative).
    pub h: Estimate,
    /// `beta = (q - 1) / h`, seed's eq. 1.14.
    pub beta: Estimate,
    /// Coefficients `a_0 .. a_n` of `ln g(X)`.
    pub a: Vec<Estimate>,
    /// Passes of the `|X|` window (1 without it).
    pub window_passes: usize,
    /// Goodness of fit and the points used.
    pub stats: FitStats,
}

impl CollapseFit {
    /// The exponent `w = 1/y_E = -h / (2 q)` on the energy in the mapping (seed eqs.
    /// 1.17-1.18), from the best-fit `q` and `h`.
    pub fn mapping_exponent(&self) -> Real {
        -self.h.value / (2.0 * self.q.value)
    }
}

/// `ln y = q ln gamma_dot + sum_i a_i X^i`, `X = (phi - phi_J) gamma_dot^h`;
/// parameters `[phi_J, q, h, a_0 .. a_n]`.
struct CollapseModel {
    phi: Vec<Real>,
    lng: Vec<Real>,
    order: usize,
}

impl LogModel for CollapseModel {
    fn len(&self) -> usize {
        self.phi.len()
    }

    fn eval(&self, k: usize, p: &[Real], grad: &mut [Real]) -> Option<Real> {
        let (q, h, a) = (p[1], p[2], &p[3..]);
        let lng = self.lng[k];
        let gh = exp(h * lng);
        let x = (self.phi[k] - p[0]) * gh;
        // P(X), P'(X) by Horner.
        let (mut poly, mut dpoly) = (0.0, 0.0);
        for &ai in a.iter().rev() {
            dpoly = dpoly * x + poly;
            poly = poly * x + ai;
        }
        let value = q * lng + poly;
        grad[0] = -dpoly * gh;
        grad[1] = lng;
        grad[2] = dpoly * x * lng;
        let mut xi = 1.0;
        for g in grad[3..3 + self.order + 1].iter_mut() {
            *g = xi;
            xi *= x;
        }
        (value.is_finite() && grad.iter().all(|g| g.is_finite())).then_some(value)
    }
}

/// Fits the scaling collapse of seed eq. 1.14,
/// `y = gamma_dot^q exp(sum_{i=0}^{n} a_i X^i)`, `X = (phi - phi_J) gamma_dot^h`, with free
/// `phi_J`, `q`, `h`, `a_0 .. a_n`, weighted in log space (see the module doc for the
/// conventions: `h < 0`, `beta = (q - 1)/h`). The initial `a_i` are the weighted linear
/// least-squares solution at the initial `phi_J`, `q`, `h`.
///
/// Every row in the window needs finite `phi`, and `gamma_dot`, `y`, `y_err` all `> 0`.
pub fn collapse(points: &[Point], opts: &CollapseOptions) -> Result<CollapseFit, FitError> {
    opts.window.check()?;
    check_resample(opts.refits)?;
    if opts.x_max.is_some_and(|xm| !(xm.is_finite() && xm > 0.0)) {
        return Err(FitError::BadWindow("x_max must be finite and > 0"));
    }
    let init = [
        guess(opts.phi_j, "initial phi_J must be finite")?,
        guess(opts.q, "initial q must be finite")?,
        guess(opts.h, "initial h must be finite")?,
    ];
    let mut cand = Vec::new();
    for (row, pt) in points.iter().enumerate() {
        if opts.window.keeps(row, pt.phi, pt.gamma_dot, true)? {
            positive(row, "gamma_dot", pt.gamma_dot)?;
            positive(row, "y", pt.y)?;
            positive(row, "y_err", pt.y_err)?;
            cand.push(row);
        }
    }
    let n_par = 3 + opts.order + 1;
    let free: Vec<usize> = (0..n_par).collect();
    let x_of =
        |row: usize, p: &[Real]| (points[row].phi - p[0]) * exp(p[2] * ln(points[row].gamma_dot));
    let select = |p: &[Real]| -> Vec<usize> {
        cand.iter()
            .copied()
            .filter(|&r| opts.x_max.is_none_or(|xm| x_of(r, p).abs() <= xm))
            .collect()
    };

    let mut p = vec![0.0; n_par];
    p[..3].copy_from_slice(&init);
    let mut used = select(&p);
    if used.len() <= n_par {
        return Err(FitError::TooFewPoints { points: used.len(), params: n_par });
    }
    // Initial a_i: linear in them at fixed phi_J, q, h.
    {
        let w: Vec<Real> = used.iter().map(|&r| points[r].y / points[r].y_err).collect();
        let design = DMatrix::from_fn(used.len(), opts.order + 1, |k, i| {
            let x = x_of(used[k], &p);
            let mut xi = 1.0;
            for _ in 0..i {
                xi *= x;
            }
            xi * w[k]
        });
        let rhs = DVector::from_fn(used.len(), |k, _| {
            let pt = &points[used[k]];
            (ln(pt.y) - p[1] * ln(pt.gamma_dot)) * w[k]
        });
        let (a, _) = linear_lstsq(design, &rhs).ok_or(FitError::Singular { rcond: 0.0 })?;
        p[3..].copy_from_slice(a.as_slice());
    }

    let resample = Resample { refits: opts.refits, seed: opts.seed };
    let beta = |p: &[Real]| vec![(p[1] - 1.0) / p[2]];
    let mut passes = 0;
    loop {
        passes += 1;
        let model = CollapseModel {
            phi: used.iter().map(|&r| points[r].phi).collect(),
            lng: used.iter().map(|&r| ln(points[r].gamma_dot)).collect(),
            order: opts.order,
        };
        let y: Vec<Real> = used.iter().map(|&r| points[r].y).collect();
        let y_err: Vec<Real> = used.iter().map(|&r| points[r].y_err).collect();
        if model.len() <= n_par {
            return Err(FitError::TooFewPoints { points: model.len(), params: n_par });
        }
        if opts.x_max.is_some() {
            // Settle the window on cheap fits first; resample only on the final set.
            let ln_y: Vec<Real> = y.iter().map(|&v| ln(v)).collect();
            let inv_s: Vec<Real> = y.iter().zip(&y_err).map(|(&v, &e)| v / e).collect();
            let (pf, _) = solve(&model, &free, &p, &ln_y, &inv_s)?;
            let next = select(&pf);
            if next != used {
                if passes >= MAX_WINDOW_PASSES {
                    return Err(FitError::WindowUnstable { passes });
                }
                used = next;
                p = pf;
                continue;
            }
            p = pf;
        }
        let a = analyse(&model, &free, &p, &y, &y_err, resample, &beta)?;
        return Ok(CollapseFit {
            phi_j: est(&a, 0),
            q: est(&a, 1),
            h: est(&a, 2),
            beta: Estimate { value: a.derived[0], error: a.derived_err[0] },
            a: (3..n_par).map(|i| est(&a, i)).collect(),
            window_passes: passes,
            stats: stats(&a, used),
        });
    }
}

// ---------------------------------------------------------------------------------------------
// 2. Soft- to hard-core mapping.
// ---------------------------------------------------------------------------------------------

/// Options of [`mapping`]. `A` is always free (its initial value is the weighted
/// least-squares one at the other initial values).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MappingOptions {
    /// `phi_J` (default free from 0.64).
    pub phi_j: Param,
    /// Coefficient `c` of `E^w` (default free from 1).
    pub c: Param,
    /// Exponent `w = 1/y_E` on `E` (default free from 0.5); the seed fixes it at `-h/(2q)`
    /// of the collapse, see [`MappingOptions::from_collapse`].
    pub w: Param,
    /// `beta` (default free from 2.5).
    pub beta: Param,
    /// Points kept by packing fraction and shear rate.
    pub window: Window,
    /// Resampling refits for the errors (default 100; at least 2).
    pub refits: usize,
    /// Seed of the resampling.
    pub seed: u64,
}

impl Default for MappingOptions {
    fn default() -> Self {
        MappingOptions {
            phi_j: Param::Free(0.64),
            c: Param::Free(1.0),
            w: Param::Free(0.5),
            beta: Param::Free(2.5),
            window: Window::default(),
            refits: 100,
            seed: 0,
        }
    }
}

impl MappingOptions {
    /// The seed's use (section 1.3.3): `w = -h/(2q)` fixed from a collapse, `phi_J` and `beta`
    /// free from the collapse's values, `c` free from 1.
    pub fn from_collapse(fit: &CollapseFit) -> Self {
        MappingOptions {
            phi_j: Param::Free(fit.phi_j.value),
            w: Param::Fixed(fit.mapping_exponent()),
            beta: Param::Free(fit.beta.value),
            ..Default::default()
        }
    }
}

/// Result of [`mapping`].
#[derive(Clone, Debug, PartialEq)]
pub struct MappingFit {
    /// Prefactor `A`.
    pub a: Estimate,
    /// Coefficient `c` of `E^w`.
    pub c: Estimate,
    /// Exponent `w = 1/y_E` on `E`.
    pub w: Estimate,
    /// `beta`.
    pub beta: Estimate,
    /// `phi_J`.
    pub phi_j: Estimate,
    /// Goodness of fit and the points used.
    pub stats: FitStats,
}

/// `ln eta_p = ln A - beta ln(phi_J - phi + c E^w)`; parameters `[phi_J, ln A, c, w, beta]`.
struct MappingModel {
    phi: Vec<Real>,
    lne: Vec<Real>,
}

impl MappingModel {
    fn base(&self, k: usize, p: &[Real]) -> Real {
        p[0] - self.phi[k] + p[2] * exp(p[3] * self.lne[k])
    }
}

impl LogModel for MappingModel {
    fn len(&self) -> usize {
        self.phi.len()
    }

    fn eval(&self, k: usize, p: &[Real], grad: &mut [Real]) -> Option<Real> {
        let (ln_a, c, w, beta) = (p[1], p[2], p[3], p[4]);
        let ew = exp(w * self.lne[k]);
        let d = p[0] - self.phi[k] + c * ew;
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let lnd = ln(d);
        grad[0] = -beta / d;
        grad[1] = 1.0;
        grad[2] = -beta * ew / d;
        grad[3] = -beta * c * ew * self.lne[k] / d;
        grad[4] = -lnd;
        let value = ln_a - beta * lnd;
        (value.is_finite() && grad.iter().all(|g| g.is_finite())).then_some(value)
    }
}

/// Fits the soft- to hard-core mapping of seed eq. 1.18,
/// `eta_p = A (phi_J - phi + c E^w)^(-beta)`, weighted in log space, with `A` free and each
/// of `phi_J`, `c`, `w`, `beta` free or fixed ([`Param`]). Every row in the window needs
/// finite `phi` and `e`, `y`, `y_err` all `> 0`; the initial values must keep
/// `phi_J - phi + c E^w > 0` on every row ([`FitError::BadInitialGuess`]).
pub fn mapping(points: &[MappingPoint], opts: &MappingOptions) -> Result<MappingFit, FitError> {
    opts.window.check()?;
    check_resample(opts.refits)?;
    let mut rows = Vec::new();
    for (row, pt) in points.iter().enumerate() {
        if opts.window.keeps(row, pt.phi, pt.gamma_dot, false)? {
            positive(row, "e", pt.e)?;
            positive(row, "y", pt.y)?;
            positive(row, "y_err", pt.y_err)?;
            rows.push(row);
        }
    }
    let model = MappingModel {
        phi: rows.iter().map(|&r| points[r].phi).collect(),
        lne: rows.iter().map(|&r| ln(points[r].e)).collect(),
    };
    let params = [opts.phi_j, Param::Free(0.0), opts.c, opts.w, opts.beta];
    let free: Vec<usize> = (0..5).filter(|&i| params[i].is_free()).collect();
    if rows.len() <= free.len() {
        return Err(FitError::TooFewPoints { points: rows.len(), params: free.len() });
    }
    let mut p: Vec<Real> = params.iter().map(|q| q.value()).collect();
    for v in &p {
        guess(*v, "initial and fixed values must be finite")?;
    }
    // ln A: weighted mean of ln y + beta ln D at the initial values.
    let (mut sw, mut swl) = (0.0, 0.0);
    for (k, &r) in rows.iter().enumerate() {
        let d = model.base(k, &p);
        if !(d > 0.0 && d.is_finite()) {
            return Err(FitError::BadInitialGuess { row: r });
        }
        let w = (points[r].y / points[r].y_err).powi(2);
        sw += w;
        swl += w * (ln(points[r].y) + p[4] * ln(d));
    }
    p[1] = swl / sw;
    let y: Vec<Real> = rows.iter().map(|&r| points[r].y).collect();
    let y_err: Vec<Real> = rows.iter().map(|&r| points[r].y_err).collect();
    let resample = Resample { refits: opts.refits, seed: opts.seed };
    let a = analyse(&model, &free, &p, &y, &y_err, resample, &|p: &[Real]| vec![exp(p[1])])?;
    Ok(MappingFit {
        a: Estimate { value: a.derived[0], error: a.derived_err[0] },
        c: est(&a, 2),
        w: est(&a, 3),
        beta: est(&a, 4),
        phi_j: est(&a, 0),
        stats: stats(&a, rows),
    })
}

// ---------------------------------------------------------------------------------------------
// 3. Relaxation time.
// ---------------------------------------------------------------------------------------------

/// Options of [`relaxation`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelaxationOptions {
    /// `phi_J`, above every kept `phi`: fitted from a given start, or held (the seed reads
    /// it off a plot and fits only `beta`). `None` (default): fitted, from the best of a scan
    /// of candidates above the largest `phi`, each with `ln A` and `beta` by linear least
    /// squares.
    pub phi_j: Option<Param>,
    /// Points kept by packing fraction and shear rate.
    pub window: Window,
    /// Only points with `tau > tau_min` are fitted (the seed's rule: `1e3`); default 0.
    pub tau_min: Real,
    /// Resampling refits for the errors (default 100; at least 2).
    pub refits: usize,
    /// Seed of the resampling.
    pub seed: u64,
}

impl Default for RelaxationOptions {
    /// Scanned `phi_J`, no window, every `tau`, 100 refits, seed 0.
    fn default() -> Self {
        RelaxationOptions {
            phi_j: None,
            window: Window::default(),
            tau_min: 0.0,
            refits: 100,
            seed: 0,
        }
    }
}

/// Result of [`relaxation`].
#[derive(Clone, Debug, PartialEq)]
pub struct PowerLawFit {
    /// Prefactor `A`.
    pub a: Estimate,
    /// Exponent `beta`.
    pub beta: Estimate,
    /// `phi_J`.
    pub phi_j: Estimate,
    /// Goodness of fit and the points used.
    pub stats: FitStats,
}

/// `ln tau = ln A - beta ln(phi_J - phi)`; parameters `[phi_J, ln A, beta]`.
struct PowerLawModel {
    phi: Vec<Real>,
}

impl LogModel for PowerLawModel {
    fn len(&self) -> usize {
        self.phi.len()
    }

    fn eval(&self, k: usize, p: &[Real], grad: &mut [Real]) -> Option<Real> {
        let d = p[0] - self.phi[k];
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let lnd = ln(d);
        grad[0] = -p[2] / d;
        grad[1] = 1.0;
        grad[2] = -lnd;
        let value = p[1] - p[2] * lnd;
        (value.is_finite() && grad.iter().all(|g| g.is_finite())).then_some(value)
    }
}

/// Fits the divergence of the relaxation time (seed eqs. 1.4-1.5),
/// `tau = A (phi_J - phi)^(-beta)`, with `A`, `beta` and `phi_J` free (or `phi_J` held, see
/// [`RelaxationOptions::phi_j`]), weighted in log space; `y` of each [`Point`] is `tau`. Every
/// row in the window needs finite `phi` and `y`, `y_err` `> 0`; the fitted `phi_J` is above
/// every kept `phi`. Pool several realisations of one state beforehand with
/// [`pool_realisations`].
pub fn relaxation(points: &[Point], opts: &RelaxationOptions) -> Result<PowerLawFit, FitError> {
    opts.window.check()?;
    check_resample(opts.refits)?;
    if opts.tau_min.is_nan() || opts.tau_min < 0.0 {
        return Err(FitError::BadOptions("tau_min must be >= 0"));
    }
    let mut rows = Vec::new();
    for (row, pt) in points.iter().enumerate() {
        if opts.window.keeps(row, pt.phi, pt.gamma_dot, false)? {
            positive(row, "y", pt.y)?;
            positive(row, "y_err", pt.y_err)?;
            if pt.y > opts.tau_min {
                rows.push(row);
            }
        }
    }
    let free: &[usize] = match opts.phi_j {
        Some(Param::Fixed(_)) => &[1, 2],
        _ => &[0, 1, 2],
    };
    if rows.len() <= free.len() {
        return Err(FitError::TooFewPoints { points: rows.len(), params: free.len() });
    }
    let model = PowerLawModel { phi: rows.iter().map(|&r| points[r].phi).collect() };
    let y: Vec<Real> = rows.iter().map(|&r| points[r].y).collect();
    let y_err: Vec<Real> = rows.iter().map(|&r| points[r].y_err).collect();
    let (mut kmax, mut phi_min) = (0, Real::INFINITY);
    for (k, &phi) in model.phi.iter().enumerate() {
        if phi > model.phi[kmax] {
            kmax = k;
        }
        phi_min = phi_min.min(phi);
    }
    let phi_max = model.phi[kmax];
    // ln A and beta by weighted linear least squares at a given phi_J.
    let linear = |phi_j: Real| {
        let w: Vec<Real> = y.iter().zip(&y_err).map(|(v, e)| v / e).collect();
        let design = DMatrix::from_fn(model.len(), 2, |k, c| {
            w[k] * if c == 0 { 1.0 } else { -ln(phi_j - model.phi[k]) }
        });
        let rhs = DVector::from_fn(model.len(), |k, _| w[k] * ln(y[k]));
        linear_lstsq(design, &rhs)
    };
    let phi_j0 = match opts.phi_j.map(Param::value) {
        Some(g) => {
            guess(g, "initial phi_J must be finite")?;
            if g <= phi_max {
                return Err(FitError::BadInitialGuess { row: rows[kmax] });
            }
            g
        }
        None => {
            let span = (phi_max - phi_min).max(1e-3);
            let mut best = (Real::INFINITY, phi_max + span);
            for i in 0..61 {
                let cand = phi_max + span * exp(ln(10.0) * (-4.0 + 5.0 * i as Real / 60.0));
                if let Some((_, chi2)) = linear(cand)
                    && chi2 < best.0
                {
                    best = (chi2, cand);
                }
            }
            best.1
        }
    };
    let (ab, _) = linear(phi_j0).ok_or(FitError::Singular { rcond: 0.0 })?;
    let p = [phi_j0, ab[0], ab[1]];
    let resample = Resample { refits: opts.refits, seed: opts.seed };
    let a = analyse(&model, free, &p, &y, &y_err, resample, &|p: &[Real]| vec![exp(p[1])])?;
    Ok(PowerLawFit {
        a: Estimate { value: a.derived[0], error: a.derived_err[0] },
        beta: est(&a, 2),
        phi_j: est(&a, 0),
        stats: stats(&a, rows),
    })
}

/// Pools the realisations of each state (equal `phi` and `gamma_dot`): a state with `n >= 2`
/// of them becomes one point at their mean `y`, with the standard error of that mean from
/// their scatter (`s / sqrt(n)`, `s` the sample standard deviation; each run's own `y_err`
/// is not used, since it misses the scatter between realisations); a state with one keeps
/// its point. Returns the states in order of first appearance, each with its number of
/// realisations.
pub fn pool_realisations(points: &[Point]) -> Vec<(Point, usize)> {
    let mut states: Vec<(Point, Vec<Real>)> = Vec::new();
    for pt in points {
        match states.iter_mut().find(|(q, _)| q.phi == pt.phi && q.gamma_dot == pt.gamma_dot) {
            Some((_, ys)) => ys.push(pt.y),
            None => states.push((*pt, vec![pt.y])),
        }
    }
    states
        .into_iter()
        .map(|(pt, ys)| {
            let n = ys.len();
            if n == 1 {
                return (pt, 1);
            }
            let mean = ys.iter().sum::<Real>() / n as Real;
            let var = ys.iter().map(|y| (y - mean) * (y - mean)).sum::<Real>() / (n - 1) as Real;
            (Point { y: mean, y_err: sqrt(var / n as Real), ..pt }, n)
        })
        .collect()
}

#[cfg(test)]
mod tests;
