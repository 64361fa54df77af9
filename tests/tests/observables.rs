//! The finite-N floor of the nematic order `S2` (seed-figures.md section 4, physics.md):
//! `Simulation::sample` on one snapshot of `N` uniformly random axes (of a dilute mixture) gives the seed's floor, mean and spread over snapshots: `0.102 +- 0.035` at
//! `N = 64` and `0.026 +- 0.010` at `N = 1024`. The mean and the standard deviation over the
//! draws must each lie within 2 combined errors of the seed's: the mean's standard error and,
//! for the spread, `sd / sqrt(2 draws)`, combined with the seed's rounding (half its last
//! digit). A definition of `Q` without the `3/2`, or one divided by the wrong count, misses by
//! many errors.

use spherojam_core::Model;
use spherojam_core::rng::{Xoshiro256pp, unit_quaternion};
use spherojam_core::{Mixture, sheared_mixture};

fn floor(n: usize, draws: usize) -> (f64, f64) {
    let (sys, state) = sheared_mixture(&Mixture::new(n, 0.05, 1.3), Model::default(), 1e-4, 11)
        .expect("dilute mixture");
    let mut sim = spherojam_tests::serial_simulation(sys, state).expect("simulation");
    let mut rng = Xoshiro256pp::new(n as u64);
    let s2: Vec<f64> = (0..draws)
        .map(|_| {
            for q in sim.state.quat.iter_mut() {
                *q = unit_quaternion(&mut rng);
            }
            sim.invalidate_forces();
            sim.sample().s2
        })
        .collect();
    let mean = s2.iter().sum::<f64>() / draws as f64;
    let var = s2.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (draws - 1) as f64;
    (mean, var.sqrt())
}

#[test]
fn one_snapshot_of_random_axes_has_the_seeds_s2_floor() {
    for (n, draws, seed_mean, seed_sd, rounding) in
        [(64, 2000, 0.102, 0.035, 0.0005), (1024, 400, 0.026, 0.010, 0.0005)]
    {
        let (mean, sd) = floor(n, draws);
        let d_mean = (mean - seed_mean).abs() / (sd / (draws as f64).sqrt()).hypot(rounding);
        let d_sd = (sd - seed_sd).abs() / (sd / (2.0 * draws as f64).sqrt()).hypot(rounding);
        eprintln!("N = {n}: S2 floor {mean:.4} +- {sd:.4} ({d_mean:.1}, {d_sd:.1} errors)");
        assert!(d_mean <= 2.0, "N = {n}: mean {mean:.4} vs {seed_mean} ({d_mean:.1} errors)");
        assert!(d_sd <= 2.0, "N = {n}: spread {sd:.4} vs {seed_sd} ({d_sd:.1} errors)");
    }
}
