//! Tests of the fits on synthetic data with known parameters.
use super::*;
use levenberg_marquardt::LeastSquaresProblem;
use spherojam_core::math::sqrt;
use spherojam_core::rng::Xoshiro256pp;

// Truth of the synthetic tables, in the seed's conventions (h < 0).
const PHI_J: Real = 0.645;
const Q: Real = 0.28;
const H: Real = -0.17;
const A: [Real; 6] = [0.8, 5.0, -3.0, 2.0, 1.0, -0.5];
const REL: Real = 0.01;

fn noisy(rng: &mut Xoshiro256pp, normal: &mut Normal, y: Real) -> (Real, Real) {
    let v = y * (1.0 + REL * normal.sample(rng));
    (v, REL * v)
}

/// 17 packing fractions in 0.60..0.68 times 7 shear rates in 1e-6..1e-3.
fn collapse_table(seed: u64) -> Vec<Point> {
    let mut rng = Xoshiro256pp::new(seed);
    let mut normal = Normal::default();
    let mut out = Vec::new();
    for i in 0..17 {
        let phi = 0.60 + 0.005 * i as Real;
        for j in 0..7 {
            let gd = exp(ln(10.0) * (-6.0 + 0.5 * j as Real));
            let x = (phi - PHI_J) * exp(H * ln(gd));
            let poly: Real = A.iter().rev().fold(0.0, |acc, &a| acc * x + a);
            let (y, y_err) = noisy(&mut rng, &mut normal, exp(Q * ln(gd) + poly));
            out.push(Point { phi, gamma_dot: gd, y, y_err });
        }
    }
    out
}

fn truth_beta() -> Real {
    (Q - 1.0) / H
}

fn within(what: &str, e: Estimate, truth: Real, k: Real) {
    assert!(
        (e.value - truth).abs() <= k * e.error,
        "{what}: fit {} +- {} vs truth {truth} ({:.2} errors)",
        e.value,
        e.error,
        (e.value - truth) / e.error
    );
}

fn spread(values: &[Real]) -> Real {
    let n = values.len() as Real;
    let m = values.iter().sum::<Real>() / n;
    sqrt(values.iter().map(|v| (v - m) * (v - m)).sum::<Real>() / (n - 1.0))
}

fn mean(values: &[Real]) -> Real {
    values.iter().sum::<Real>() / values.len() as Real
}

fn check_ratio(what: &str, errors: &[Real], values: &[Real]) {
    let ratio = mean(errors) / spread(values);
    assert!((0.7..=1.3).contains(&ratio), "{what}: error/spread = {ratio}");
}

#[test]
fn normal_sampler_has_unit_moments() {
    let mut rng = Xoshiro256pp::new(3);
    let mut normal = Normal::default();
    let n = 200_000;
    let (mut s1, mut s2, mut s4) = (0.0, 0.0, 0.0);
    for _ in 0..n {
        let z = normal.sample(&mut rng);
        s1 += z;
        s2 += z * z;
        s4 += z * z * z * z;
    }
    let n = n as Real;
    assert!((s1 / n).abs() < 0.01);
    assert!((s2 / n - 1.0).abs() < 0.01);
    assert!((s4 / n - 3.0).abs() < 0.05);
}

#[test]
fn analytic_jacobians_match_numerical_ones() {
    let cm = CollapseModel {
        phi: vec![0.61, 0.64, 0.66],
        lng: vec![ln(1e-6), ln(1e-4), ln(1e-3)],
        order: 5,
    };
    let mm = MappingModel { phi: vec![0.6, 0.63, 0.65], lne: vec![ln(1e-5), ln(1e-4), ln(3e-3)] };
    let pm = PowerLawModel { phi: vec![0.6, 0.62, 0.64] };
    let ln_y = [0.1, -0.3, 0.7];
    let inv_s = [50.0, 80.0, 100.0];
    let mut cp: Vec<Real> = vec![PHI_J, Q, H];
    cp.extend(A);
    fn check<M: LogModel>(what: &str, model: &M, p: Vec<Real>, ln_y: &[Real], inv_s: &[Real]) {
        let free: Vec<usize> = (0..p.len()).collect();
        let mut pr = Problem { model, free: &free, p, ln_y, inv_s };
        let num = levenberg_marquardt::differentiate_numerically(&mut pr).unwrap();
        let ana = pr.jacobian().unwrap();
        let scale = ana.amax().max(1.0);
        assert!((&ana - &num).amax() < 1e-5 * scale, "{what}: {ana} vs {num}");
    }
    check("collapse", &cm, cp, &ln_y, &inv_s);
    check("mapping", &mm, vec![0.645, 0.4, 1.9, 0.48, 2.6], &ln_y, &inv_s);
    check("relaxation", &pm, vec![0.645, 0.1, 2.6], &ln_y, &inv_s);
}

#[test]
fn collapse_recovers_the_synthetic_truth() {
    let pts = collapse_table(11);
    let fit = collapse(&pts, &CollapseOptions::default()).unwrap();
    assert_eq!(fit.stats.points, pts.len());
    assert_eq!(fit.stats.dof, pts.len() - 9);
    assert_eq!(fit.stats.refits + fit.stats.failed_refits, 100);
    within("phi_J", fit.phi_j, PHI_J, 2.0);
    within("q", fit.q, Q, 2.0);
    within("h", fit.h, H, 2.0);
    within("beta", fit.beta, truth_beta(), 2.0);
    for (i, (&e, &t)) in fit.a.iter().zip(&A).enumerate() {
        // Six strongly correlated nuisance coefficients: 3 errors, not 2, for all of
        // them at once to hold with good probability.
        within(["a0", "a1", "a2", "a3", "a4", "a5"][i], e, t, 3.0);
    }
    assert!((0.6..=1.6).contains(&fit.stats.chi2_per_dof));
    assert!((fit.mapping_exponent() - (-H / (2.0 * Q))).abs() < 0.05);
    let mo = MappingOptions::from_collapse(&fit);
    assert_eq!(mo.w, Param::Fixed(fit.mapping_exponent()));
    assert_eq!(mo.beta, Param::Free(fit.beta.value));
}

#[test]
fn collapse_errors_match_the_spread_over_noise_draws() {
    let opts = CollapseOptions::default();
    let (mut vals, mut errs) = ([(); 4].map(|_| Vec::new()), [(); 4].map(|_| Vec::new()));
    let mut chi = Vec::new();
    for draw in 0..40 {
        let pts = collapse_table(1000 + draw);
        let fit = collapse(&pts, &CollapseOptions { seed: draw, ..opts }).unwrap();
        for (k, e) in [fit.phi_j, fit.q, fit.h, fit.beta].into_iter().enumerate() {
            vals[k].push(e.value);
            errs[k].push(e.error);
        }
        chi.push(fit.stats.chi2_per_dof);
    }
    for (k, what) in ["phi_J", "q", "h", "beta"].iter().enumerate() {
        check_ratio(what, &errs[k], &vals[k]);
    }
}

#[test]
fn collapse_x_window_is_iterated_to_a_fixed_set() {
    let pts = collapse_table(12);
    let opts = CollapseOptions { x_max: Some(0.3), order: 3, refits: 20, ..Default::default() };
    let fit = collapse(&pts, &opts).unwrap();
    assert!(fit.stats.points < pts.len());
    for &r in &fit.stats.rows {
        let x = (pts[r].phi - fit.phi_j.value) * exp(fit.h.value * ln(pts[r].gamma_dot));
        assert!(x.abs() <= 0.3);
    }
    assert!(fit.window_passes >= 1);
    within("phi_J", fit.phi_j, PHI_J, 3.0);
}

/// E = gamma_dot^0.6 exp(40 (phi - phi_J)), eta_p from eq. 1.18.
const MA: Real = 1.5;
const MC: Real = 1.9;
const MW: Real = 0.48;
const MBETA: Real = 2.6;

fn mapping_table(seed: u64) -> Vec<MappingPoint> {
    let mut rng = Xoshiro256pp::new(seed);
    let mut normal = Normal::default();
    let mut out = Vec::new();
    for i in 0..13 {
        let phi = 0.60 + 0.005 * i as Real;
        for j in 0..7 {
            let gd = exp(ln(10.0) * (-6.0 + 0.5 * j as Real));
            let e = exp(0.6 * ln(gd) + 40.0 * (phi - PHI_J));
            let d = PHI_J - phi + MC * exp(MW * ln(e));
            assert!(d > 0.0);
            let (y, y_err) = noisy(&mut rng, &mut normal, MA * exp(-MBETA * ln(d)));
            out.push(MappingPoint { phi, gamma_dot: gd, e, y, y_err });
        }
    }
    out
}

fn mapping_guess() -> MappingOptions {
    MappingOptions {
        phi_j: Param::Free(0.64),
        c: Param::Free(1.5),
        w: Param::Free(0.45),
        beta: Param::Free(2.4),
        ..Default::default()
    }
}

#[test]
fn mapping_recovers_the_synthetic_truth() {
    let pts = mapping_table(21);
    let fit = mapping(&pts, &mapping_guess()).unwrap();
    within("A", fit.a, MA, 2.0);
    within("c", fit.c, MC, 2.0);
    within("w", fit.w, MW, 2.0);
    within("beta", fit.beta, MBETA, 2.0);
    within("phi_J", fit.phi_j, PHI_J, 2.0);
    assert!((0.6..=1.6).contains(&fit.stats.chi2_per_dof));
    assert_eq!(fit.stats.dof, pts.len() - 5);

    // w held fixed: one parameter fewer, reported with zero error.
    let fixed = MappingOptions { w: Param::Fixed(MW), ..mapping_guess() };
    let fit = mapping(&pts, &fixed).unwrap();
    assert_eq!((fit.w.value, fit.w.error), (MW, 0.0));
    assert_eq!(fit.stats.dof, pts.len() - 4);
    within("c (w fixed)", fit.c, MC, 2.0);
    within("beta (w fixed)", fit.beta, MBETA, 2.0);
}

#[test]
fn mapping_errors_match_the_spread_over_noise_draws() {
    let (mut vals, mut errs) = ([(); 5].map(|_| Vec::new()), [(); 5].map(|_| Vec::new()));
    let mut chi = Vec::new();
    for draw in 0..40 {
        let pts = mapping_table(2000 + draw);
        let opts = MappingOptions { seed: draw, ..mapping_guess() };
        let fit = mapping(&pts, &opts).unwrap();
        for (k, e) in [fit.a, fit.c, fit.w, fit.beta, fit.phi_j].into_iter().enumerate() {
            vals[k].push(e.value);
            errs[k].push(e.error);
        }
        chi.push(fit.stats.chi2_per_dof);
    }
    for (k, what) in ["A", "c", "w", "beta", "phi_J"].iter().enumerate() {
        check_ratio(what, &errs[k], &vals[k]);
    }
}

const TA: Real = 0.8;
const TBETA: Real = 2.6;

fn relaxation_table(seed: u64) -> Vec<Point> {
    let mut rng = Xoshiro256pp::new(seed);
    let mut normal = Normal::default();
    (0..25)
        .map(|i| {
            let phi = 0.58 + 0.0025 * i as Real;
            let (y, y_err) = noisy(&mut rng, &mut normal, TA * exp(-TBETA * ln(PHI_J - phi)));
            Point { phi, gamma_dot: 1e-6, y, y_err }
        })
        .collect()
}

#[test]
fn relaxation_recovers_the_synthetic_truth() {
    let pts = relaxation_table(31);
    let fit = relaxation(&pts, &RelaxationOptions::default()).unwrap();
    within("A", fit.a, TA, 2.0);
    within("beta", fit.beta, TBETA, 2.0);
    within("phi_J", fit.phi_j, PHI_J, 2.0);
    assert!((0.6..=1.6).contains(&fit.stats.chi2_per_dof));
    // A given initial phi_J converges to the same fit.
    let g = relaxation(
        &pts,
        &RelaxationOptions { phi_j: Some(Param::Free(0.66)), ..Default::default() },
    )
    .unwrap();
    assert!((g.phi_j.value - fit.phi_j.value).abs() < 1e-7);
}

/// A held phi_J stays where it is put, with no error, and the other parameters are fitted
/// at it: at the truth they recover the truth; at a wrong phi_J, beta moves and chi2 grows.
#[test]
fn relaxation_holds_a_fixed_phi_j() {
    let pts = relaxation_table(31);
    let at = |phi_j| {
        relaxation(
            &pts,
            &RelaxationOptions { phi_j: Some(Param::Fixed(phi_j)), ..Default::default() },
        )
        .unwrap()
    };
    let fit = at(PHI_J);
    assert_eq!((fit.phi_j.value, fit.phi_j.error), (PHI_J, 0.0));
    within("A", fit.a, TA, 2.0);
    within("beta", fit.beta, TBETA, 2.0);
    assert_eq!(fit.stats.dof, pts.len() - 2);
    let off = at(PHI_J + 0.02);
    assert!(off.beta.value > TBETA + 5.0 * off.beta.error);
    assert!(off.stats.chi2 > 4.0 * fit.stats.chi2);
}

/// The tau_min rule drops exactly the points with tau <= tau_min.
#[test]
fn relaxation_fits_only_taus_above_tau_min() {
    let pts = relaxation_table(31);
    let cut = pts[10].y;
    let fit = relaxation(&pts, &RelaxationOptions { tau_min: cut, ..Default::default() }).unwrap();
    assert_eq!(fit.stats.points, pts.iter().filter(|p| p.y > cut).count());
    assert_eq!(fit.stats.points, 14);
    within("beta", fit.beta, TBETA, 3.0);
    let bad = RelaxationOptions { tau_min: -1.0, ..Default::default() };
    assert!(matches!(relaxation(&pts, &bad), Err(FitError::BadOptions(_))));
}

/// Pooling: states group by equal phi and shear rate in order of first appearance; a
/// state's mean and its error from the scatter (s / sqrt(n)); a lone run keeps its point.
#[test]
fn pooled_realisations_have_the_mean_and_the_error_of_the_mean() {
    let pt = |phi, gamma_dot, y| Point { phi, gamma_dot, y, y_err: 1e-3 };
    let pooled = pool_realisations(&[
        pt(0.66, 2e-5, 1.0e3),
        pt(0.67, 2e-5, 3.0e3),
        pt(0.66, 2e-5, 1.6e3),
        pt(0.66, 1e-5, 9.0e2),
        pt(0.66, 2e-5, 1.3e3),
    ]);
    assert_eq!(pooled.len(), 3);
    let (p, n) = pooled[0];
    assert_eq!((p.phi, p.gamma_dot, n), (0.66, 2e-5, 3));
    assert!((p.y - 1.3e3).abs() < 1e-9);
    // s = 300 (deviations -300, 300, 0), so s / sqrt(3).
    assert!((p.y_err - 300.0 / 3f64.sqrt()).abs() < 1e-9);
    assert_eq!(pooled[1], (pt(0.67, 2e-5, 3.0e3), 1));
    assert_eq!(pooled[2], (pt(0.66, 1e-5, 9.0e2), 1));
}

#[test]
fn relaxation_errors_match_the_spread_over_noise_draws() {
    let (mut vals, mut errs) = ([(); 3].map(|_| Vec::new()), [(); 3].map(|_| Vec::new()));
    let mut chi = Vec::new();
    for draw in 0..40 {
        let pts = relaxation_table(3000 + draw);
        let opts = RelaxationOptions { seed: draw, ..RelaxationOptions::default() };
        let fit = relaxation(&pts, &opts).unwrap();
        for (k, e) in [fit.a, fit.beta, fit.phi_j].into_iter().enumerate() {
            vals[k].push(e.value);
            errs[k].push(e.error);
        }
        chi.push(fit.stats.chi2_per_dof);
    }
    for (k, what) in ["A", "beta", "phi_J"].iter().enumerate() {
        check_ratio(what, &errs[k], &vals[k]);
    }
}

#[test]
fn too_few_points_is_an_error() {
    let pts = collapse_table(1);
    assert_eq!(
        collapse(&pts[..9], &CollapseOptions::default()),
        Err(FitError::TooFewPoints { points: 9, params: 9 })
    );
    let win = Window { phi: Some((0.60, 0.60)), gamma_dot: None };
    assert_eq!(
        collapse(&pts, &CollapseOptions { window: win, order: 4, ..Default::default() }),
        Err(FitError::TooFewPoints { points: 7, params: 8 })
    );
    let r = relaxation_table(1);
    assert_eq!(
        relaxation(&r[..3], &RelaxationOptions::default()),
        Err(FitError::TooFewPoints { points: 3, params: 3 })
    );
    let m = mapping_table(1);
    let fixed = MappingOptions { w: Param::Fixed(MW), ..mapping_guess() };
    assert_eq!(mapping(&m[..4], &fixed), Err(FitError::TooFewPoints { points: 4, params: 4 }));
}

#[test]
fn non_positive_values_name_their_row() {
    let mut pts = collapse_table(1);
    pts[5].y = 0.0;
    assert_eq!(
        collapse(&pts, &CollapseOptions::default()),
        Err(FitError::NonPositive { row: 5, field: "y", value: 0.0 })
    );
    pts[5].y = 1.0;
    pts[7].gamma_dot = -1e-5;
    assert!(matches!(
        collapse(&pts, &CollapseOptions::default()),
        Err(FitError::NonPositive { row: 7, field: "gamma_dot", .. })
    ));
    pts[7].gamma_dot = 1e-5;
    pts[3].y_err = 0.0;
    assert!(matches!(
        collapse(&pts, &CollapseOptions::default()),
        Err(FitError::NonPositive { row: 3, field: "y_err", .. })
    ));
    pts[3].y_err = 0.01;
    pts[2].phi = Real::NAN;
    assert!(matches!(
        collapse(&pts, &CollapseOptions::default()),
        Err(FitError::NonFinite { row: 2, field: "phi", .. })
    ));
    // Outside the window a bad row is not looked at.
    pts[2].phi = 0.5;
    pts[2].y = -1.0;
    let win = Window { phi: Some((0.55, 0.7)), gamma_dot: None };
    assert!(
        collapse(&pts, &CollapseOptions { window: win, refits: 2, ..Default::default() }).is_ok()
    );

    let mut m = mapping_table(1);
    m[4].e = 0.0;
    assert!(matches!(
        mapping(&m, &mapping_guess()),
        Err(FitError::NonPositive { row: 4, field: "e", .. })
    ));
    let mut r = relaxation_table(1);
    r[6].y = -2.0;
    assert!(matches!(
        relaxation(&r, &RelaxationOptions::default()),
        Err(FitError::NonPositive { row: 6, field: "y", .. })
    ));
}

#[test]
fn bad_windows_and_options_are_errors() {
    let pts = collapse_table(1);
    let bad = |window| CollapseOptions { window, ..Default::default() };
    let reversed = Window { phi: Some((0.66, 0.62)), gamma_dot: None };
    assert!(matches!(collapse(&pts, &bad(reversed)), Err(FitError::BadWindow(_))));
    let nan = Window { phi: None, gamma_dot: Some((Real::NAN, 1.0)) };
    assert!(matches!(collapse(&pts, &bad(nan)), Err(FitError::BadWindow(_))));
    // A one-sided window (what `--phi-min` alone gives) is accepted.
    let open = Window { phi: Some((0.0, Real::INFINITY)), gamma_dot: None };
    assert!(collapse(&pts, &bad(open)).is_ok(), "one-sided window refused");
    let neg_x = CollapseOptions { x_max: Some(-1.0), ..Default::default() };
    assert!(matches!(collapse(&pts, &neg_x), Err(FitError::BadWindow(_))));
    let one = CollapseOptions { refits: 1, ..Default::default() };
    assert!(matches!(collapse(&pts, &one), Err(FitError::BadOptions(_))));
    let inf = CollapseOptions { q: Real::INFINITY, ..Default::default() };
    assert!(matches!(collapse(&pts, &inf), Err(FitError::BadOptions(_))));
    let r = relaxation_table(1);
    assert!(matches!(
        relaxation(&r, &RelaxationOptions { window: reversed, ..RelaxationOptions::default() }),
        Err(FitError::BadWindow(_))
    ));
    let m = mapping_table(1);
    assert!(matches!(
        mapping(&m, &MappingOptions { window: reversed, ..mapping_guess() }),
        Err(FitError::BadWindow(_))
    ));
}

#[test]
fn bad_initial_guesses_are_errors() {
    let r = relaxation_table(1);
    assert_eq!(
        relaxation(
            &r,
            &RelaxationOptions { phi_j: Some(Param::Free(0.62)), ..RelaxationOptions::default() }
        ),
        Err(FitError::BadInitialGuess { row: 24 })
    );
    let m = mapping_table(1);
    let far = MappingOptions { phi_j: Param::Free(0.5), ..mapping_guess() };
    assert!(matches!(mapping(&m, &far), Err(FitError::BadInitialGuess { .. })));
}

#[test]
fn a_single_shear_rate_is_singular() {
    // At one shear rate q ln(gamma_dot) and a_0 are the same column.
    let pts: Vec<Point> =
        collapse_table(1).into_iter().filter(|p| (p.gamma_dot - 1e-4).abs() < 1e-9).collect();
    assert_eq!(pts.len(), 17);
    let r = collapse(&pts, &CollapseOptions { order: 3, refits: 2, ..Default::default() });
    assert!(matches!(r, Err(FitError::Singular { .. })), "{r:?}");
}
