//! Statistics over plain data: block-averaged standard errors of correlated time series and
//! least-squares line fits. No files, no allocation beyond a scratch vector.

use spherojam_core::math::{Real, sqrt};

/// Mean and standard error of a correlated series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockEstimate {
    /// Sample mean.
    pub mean: Real,
    /// Standard error of the mean, from blocks long enough to be uncorrelated.
    pub error: Real,
    /// Number of consecutive samples per block that was chosen.
    pub block_size: usize,
    /// Number of blocks at that size.
    pub blocks: usize,
}

/// Mean and block-averaged standard error (seed eq. 1.15) with the block size chosen from the
/// data: the series is halved repeatedly by averaging neighbours (Flyvbjerg and Petersen), and
/// the level kept is the first whose block size `B` satisfies
/// `B^3 > 2 n (s_B / s_1)^4` (Lee, Needs and Towler, the rule of `pyblock`), where `s_B` is
/// the naive error at block size `B`. With fewer than 4 samples the error is NaN.
pub fn block_average(data: &[Real]) -> BlockEstimate {
    let n = data.len();
    let mean = if n > 0 { data.iter().sum::<Real>() / n as Real } else { Real::NAN };
    if n < 4 {
        return BlockEstimate { mean, error: Real::NAN, block_size: 1, blocks: n };
    }
    let mut level: Vec<Real> = data.to_vec();
    let mut levels = Vec::new();
    let mut b = 1usize;
    while level.len() >= 4 {
        let m = level.iter().sum::<Real>() / level.len() as Real;
        let var = level.iter().map(|x| (x - m) * (x - m)).sum::<Real>() / (level.len() - 1) as Real;
        levels.push((b, level.len(), sqrt(var / level.len() as Real)));
        level = level.chunks_exact(2).map(|c| 0.5 * (c[0] + c[1])).collect();
        b *= 2;
    }
    let s1 = levels[0].2;
    let chosen = levels
        .iter()
        .find(|&&(b, _, s)| {
            let r = if s1 > 0.0 { s / s1 } else { 1.0 };
            let (bf, r2) = (b as Real, r * r);
            bf * bf * bf > 2.0 * n as Real * r2 * r2
        })
        .copied()
        .unwrap_or(*levels.last().unwrap_or(&(1, n, Real::NAN)));
    BlockEstimate { mean, error: chosen.2, block_size: chosen.0, blocks: chosen.1 }
}

/// A least-squares straight line `y = intercept + slope x` with standard errors from the
/// residuals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineFit {
    /// Slope.
    pub slope: Real,
    /// Its standard error.
    pub slope_error: Real,
    /// Intercept.
    pub intercept: Real,
    /// Its standard error.
    pub intercept_error: Real,
    /// Number of points.
    pub points: usize,
    /// Coefficient of determination `1 - RSS / sum (y - <y>)^2` (1 for points on the line;
    /// NaN when every `y` is equal).
    pub r_squared: Real,
}

/// Ordinary least squares; `None` with fewer than 3 points or all `x` equal.
pub fn line_fit(x: &[Real], y: &[Real]) -> Option<LineFit> {
    let n = x.len().min(y.len());
    if n < 3 {
        return None;
    }
    let nf = n as Real;
    let mx = x[..n].iter().sum::<Real>() / nf;
    let my = y[..n].iter().sum::<Real>() / nf;
    let sxx: Real = x[..n].iter().map(|a| (a - mx) * (a - mx)).sum();
    if sxx.is_nan() || sxx <= 0.0 {
        return None;
    }
    let sxy: Real = x[..n].iter().zip(&y[..n]).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let rss: Real = x[..n]
        .iter()
        .zip(&y[..n])
        .map(|(a, b)| {
            let r = b - intercept - slope * a;
            r * r
        })
        .sum();
    let s2 = rss / (nf - 2.0);
    let syy: Real = y[..n].iter().map(|b| (b - my) * (b - my)).sum();
    Some(LineFit {
        slope,
        slope_error: sqrt(s2 / sxx),
        intercept,
        intercept_error: sqrt(s2 * (1.0 / nf + mx * mx / sxx)),
        points: n,
        r_squared: 1.0 - rss / syy,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use spherojam_core::rng::{Xoshiro256pp, uniform};

    fn gaussian(rng: &mut Xoshiro256pp) -> Real {
        // Sum of 12 uniforms: mean 6, variance 1.
        (0..12).map(|_| uniform(rng)).sum::<Real>() - 6.0
    }

    #[test]
    fn line_fit_recovers_a_line() {
        let x: Vec<Real> = (0..10).map(|i| i as Real).collect();
        let y: Vec<Real> = x.iter().map(|x| 2.0 - 0.5 * x).collect();
        let f = line_fit(&x, &y).unwrap();
        assert!((f.slope + 0.5).abs() < 1e-14 && (f.intercept - 2.0).abs() < 1e-13);
        assert!(f.slope_error < 1e-14);
        assert!((f.r_squared - 1.0).abs() < 1e-14);
        // Scatter of +-0.1 about y = x: RSS = 0.04, S_yy = 6 (1/2)^2 + 0.04.
        let g =
            line_fit(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0], &[-0.1, 0.0, 0.1, 0.9, 1.0, 1.1]).unwrap();
        let expected = 1.0 - 0.04 / (6.0 * 0.25 + 0.04);
        assert!((g.r_squared - expected).abs() < 1e-12, "{} vs {expected}", g.r_squared);
        assert!(line_fit(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).is_none());
    }

    /// AR(1) series `x_t = rho x_{t-1} + e_t`: the standard error of the mean is
    /// `sqrt(var/n (1 + rho)/(1 - rho))` with `var = 1/(1 - rho^2)`; the block estimate must
    /// match within 20 %, where the naive estimate is off by a factor 4.4 at `rho = 0.9`.
    #[test]
    fn block_error_matches_the_known_error_of_correlated_data() {
        for (rho, seed) in [(0.9, 1u64), (0.5, 2), (0.0, 3)] {
            let n = 1 << 16;
            let mut rng = Xoshiro256pp::new(seed);
            let mut x = 0.0;
            let data: Vec<Real> = (0..n)
                .map(|_| {
                    x = rho * x + gaussian(&mut rng);
                    x
                })
                .collect();
            let var = 1.0 / (1.0 - rho * rho);
            let exact = sqrt(var / n as Real * (1.0 + rho) / (1.0 - rho));
            let est = block_average(&data);
            let ratio = est.error / exact;
            assert!(
                (ratio - 1.0).abs() < 0.2,
                "rho {rho}: block error {} vs exact {exact} (ratio {ratio}, block {})",
                est.error,
                est.block_size
            );
        }
    }
}
