//! Shared machinery of the fits: a model of `ln y`, the weighted Levenberg-Marquardt
//! problem, the resampling of the data from their error bars.

use super::{Estimate, FitError, FitStats, SINGULAR_RCOND};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use spherojam_core::math::{PI, Real, ln, sin_cos, sqrt};
use spherojam_core::rng::{Xoshiro256pp, uniform};

/// Residual given to a point where the model is undefined at trial parameters: the step is
/// rejected by the trust region, which then shrinks.
pub(super) const OUTSIDE: Real = 1e100;

/// A model of `ln y` at each of its points.
pub(super) trait LogModel {
    /// Number of points.
    fn len(&self) -> usize;
    /// `ln model` at point `k` for the full parameter vector `p`, with its gradient in `grad`;
    /// `None` where the model is undefined (or not finite).
    fn eval(&self, k: usize, p: &[Real], grad: &mut [Real]) -> Option<Real>;
}

/// The weighted least-squares problem over the free parameters.
pub(super) struct Problem<'a, M> {
    pub(super) model: &'a M,
    pub(super) free: &'a [usize],
    pub(super) p: Vec<Real>,
    pub(super) ln_y: &'a [Real],
    pub(super) inv_s: &'a [Real],
}

impl<M: LogModel> LeastSquaresProblem<Real, Dyn, Dyn> for Problem<'_, M> {
    type ResidualStorage = Owned<Real, Dyn>;
    type JacobianStorage = Owned<Real, Dyn, Dyn>;
    type ParameterStorage = Owned<Real, Dyn>;

    fn set_params(&mut self, x: &DVector<Real>) {
        for (j, &i) in self.free.iter().enumerate() {
            self.p[i] = x[j];
        }
    }

    fn params(&self) -> DVector<Real> {
        DVector::from_iterator(self.free.len(), self.free.iter().map(|&i| self.p[i]))
    }

    fn residuals(&self) -> Option<DVector<Real>> {
        let mut g = vec![0.0; self.p.len()];
        let m = self.model.len();
        Some(DVector::from_iterator(
            m,
            (0..m).map(|k| match self.model.eval(k, &self.p, &mut g) {
                Some(l) => (self.ln_y[k] - l) * self.inv_s[k],
                None => OUTSIDE,
            }),
        ))
    }

    fn jacobian(&self) -> Option<DMatrix<Real>> {
        let mut g = vec![0.0; self.p.len()];
        let m = self.model.len();
        let mut jac = DMatrix::zeros(m, self.free.len());
        for k in 0..m {
            self.model.eval(k, &self.p, &mut g)?;
            for (c, &i) in self.free.iter().enumerate() {
                jac[(k, c)] = -g[i] * self.inv_s[k];
            }
        }
        Some(jac)
    }
}

pub(super) fn termination_text(t: &TerminationReason) -> &'static str {
    match t {
        TerminationReason::User(s) | TerminationReason::Numerical(s) => s,
        TerminationReason::LostPatience => "too many function evaluations",
        TerminationReason::NoParameters => "no parameters",
        TerminationReason::NoResiduals => "no residuals",
        TerminationReason::WrongDimensions(s) => s,
        TerminationReason::NoImprovementPossible(s) => s,
        _ => "unknown",
    }
}

/// One weighted LM fit from `start`; the full parameter vector and `chi^2`.
pub(super) fn solve<M: LogModel>(
    model: &M,
    free: &[usize],
    start: &[Real],
    ln_y: &[Real],
    inv_s: &[Real],
) -> Result<(Vec<Real>, Real), FitError> {
    let problem = Problem { model, free, p: start.to_vec(), ln_y, inv_s };
    let lm = LevenbergMarquardt::new()
        .with_ftol(1e-12)
        .with_xtol(1e-12)
        .with_gtol(1e-12)
        .with_patience(400);
    let (problem, report) = lm.minimize(problem);
    // `NoImprovementPossible` means the tolerances were met at machine precision: converged.
    let ok = report.termination.was_successful()
        || matches!(report.termination, TerminationReason::NoImprovementPossible(_));
    if !ok {
        return Err(FitError::NotConverged { reason: termination_text(&report.termination) });
    }
    let r = problem.residuals().ok_or(FitError::NotConverged { reason: "residuals" })?;
    let chi2 = r.norm_squared();
    if !chi2.is_finite() || r.iter().any(|&x| x == OUTSIDE) {
        return Err(FitError::NotConverged { reason: "the optimum is outside the model's domain" });
    }
    Ok((problem.p, chi2))
}

/// Reciprocal condition number of the weighted Jacobian with unit-norm columns.
pub(super) fn rcond<M: LogModel>(model: &M, free: &[usize], p: &[Real], inv_s: &[Real]) -> Real {
    // The Jacobian does not look at `ln_y`: any slice of the right length will do.
    let problem = Problem { model, free, p: p.to_vec(), ln_y: inv_s, inv_s };
    let Some(mut jac) = problem.jacobian() else { return 0.0 };
    for mut col in jac.column_iter_mut() {
        let n = col.norm();
        if n == 0.0 || !n.is_finite() {
            return 0.0;
        }
        col /= n;
    }
    let sv = jac.singular_values();
    let (mut lo, mut hi) = (Real::INFINITY, 0.0 as Real);
    for &s in sv.iter() {
        lo = lo.min(s);
        hi = hi.max(s);
    }
    if hi > 0.0 && lo.is_finite() { lo / hi } else { 0.0 }
}

/// A normal sampler by the Box-Muller transform (one pair per two calls).
#[derive(Debug, Default)]
pub(super) struct Normal {
    pub(super) spare: Option<Real>,
}

impl Normal {
    pub(super) fn sample(&mut self, rng: &mut Xoshiro256pp) -> Real {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - uniform(rng); // (0, 1]
        let u2 = uniform(rng);
        let r = sqrt(-2.0 * ln(u1));
        let (s, c) = sin_cos(2.0 * PI * u2);
        self.spare = Some(r * s);
        r * c
    }
}

/// Settings of the resampling.
#[derive(Clone, Copy, Debug)]
pub(super) struct Resample {
    pub(super) refits: usize,
    pub(super) seed: u64,
}

/// Best fit, resampled errors of every parameter and of the derived quantities.
#[derive(Debug)]
pub(super) struct Analysis {
    pub(super) p: Vec<Real>,
    pub(super) p_err: Vec<Real>,
    pub(super) derived: Vec<Real>,
    pub(super) derived_err: Vec<Real>,
    chi2: Real,
    pub(super) dof: usize,
    pub(super) refits: usize,
    pub(super) failed_refits: usize,
}

pub(super) fn check_resample(refits: usize) -> Result<(), FitError> {
    if refits < 2 {
        return Err(FitError::BadOptions("refits must be at least 2 (100 or more recommended)"));
    }
    Ok(())
}

/// Mean and sample standard deviation of each column of `samples`.
pub(super) fn std_devs(samples: &[Vec<Real>], width: usize) -> Vec<Real> {
    let n = samples.len() as Real;
    (0..width)
        .map(|j| {
            let mean = samples.iter().map(|s| s[j]).sum::<Real>() / n;
            let var =
                samples.iter().map(|s| (s[j] - mean) * (s[j] - mean)).sum::<Real>() / (n - 1.0);
            sqrt(var)
        })
        .collect()
}

/// The weighted fit of `model` to `(y, y_err)` from `start` over the `free` parameters, its
/// singularity check and the resampled errors (also of `derived(p)`).
pub(super) fn analyse<M: LogModel>(
    model: &M,
    free: &[usize],
    start: &[Real],
    y: &[Real],
    y_err: &[Real],
    resample: Resample,
    derived: &dyn Fn(&[Real]) -> Vec<Real>,
) -> Result<Analysis, FitError> {
    let m = model.len();
    if m <= free.len() {
        return Err(FitError::TooFewPoints { points: m, params: free.len() });
    }
    let ln_y: Vec<Real> = y.iter().map(|&v| ln(v)).collect();
    let inv_s: Vec<Real> = y.iter().zip(y_err).map(|(&v, &e)| v / e).collect();
    let (p, chi2) = solve(model, free, start, &ln_y, &inv_s)?;
    let rc = rcond(model, free, &p, &inv_s);
    if rc.is_nan() || rc < SINGULAR_RCOND {
        return Err(FitError::Singular { rcond: rc });
    }
    let d0 = derived(&p);

    let mut rng = Xoshiro256pp::new(resample.seed);
    let mut normal = Normal::default();
    let mut samples: Vec<Vec<Real>> = Vec::with_capacity(resample.refits);
    let mut failed = 0;
    let mut ln_r = vec![0.0; m];
    for _ in 0..resample.refits {
        let mut drawn = true;
        for k in 0..m {
            let mut tries = 0;
            let v = loop {
                let v = y[k] + y_err[k] * normal.sample(&mut rng);
                tries += 1;
                if v > 0.0 || tries >= 1000 {
                    break v;
                }
            };
            drawn &= v > 0.0;
            ln_r[k] = ln(v);
        }
        match drawn.then(|| solve(model, free, &p, &ln_r, &inv_s)) {
            Some(Ok((pr, _))) => {
                let mut s = pr.clone();
                s.extend(derived(&pr));
                samples.push(s);
            }
            _ => failed += 1,
        }
    }
    if failed * 10 > resample.refits || samples.len() < 2 {
        return Err(FitError::RefitsFailed { failed, total: resample.refits });
    }
    let sd = std_devs(&samples, p.len() + d0.len());
    let mut p_err = sd[..p.len()].to_vec();
    for (i, e) in p_err.iter_mut().enumerate() {
        if !free.contains(&i) {
            *e = 0.0;
        }
    }
    Ok(Analysis {
        derived_err: sd[p.len()..].to_vec(),
        p,
        p_err,
        derived: d0,
        chi2,
        dof: m - free.len(),
        refits: samples.len(),
        failed_refits: failed,
    })
}

pub(super) fn stats(a: &Analysis, rows: Vec<usize>) -> FitStats {
    FitStats {
        chi2: a.chi2,
        dof: a.dof,
        chi2_per_dof: a.chi2 / a.dof as Real,
        points: rows.len(),
        rows,
        refits: a.refits,
        failed_refits: a.failed_refits,
    }
}

pub(super) fn est(a: &Analysis, i: usize) -> Estimate {
    Estimate { value: a.p[i], error: a.p_err[i] }
}

/// Weighted linear least squares `min |W (A x - b)|^2` with the rows already weighted;
/// minimum-norm solution and `chi^2`.
pub(super) fn linear_lstsq(a: DMatrix<Real>, b: &DVector<Real>) -> Option<(DVector<Real>, Real)> {
    let svd = a.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let x = svd.solve(b, smax * 1e-13).ok()?;
    let chi2 = (a * &x - b).norm_squared();
    (chi2.is_finite() && x.iter().all(|v| v.is_finite())).then_some((x, chi2))
}
