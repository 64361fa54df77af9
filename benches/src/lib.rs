//! Seeded workloads shared by the criterion benches (and `spherojam bench` later).

use spherojam_core::contact::{ContactOptions, EllipsoidFrame, SpheroidFrame, contact_spheroids};
use spherojam_core::rng::{Xoshiro256pp, uniform_in, unit_quaternion, unit_vector};
use spherojam_core::{Ellipsoid, Vec3};

/// One pair of the kernel benchmark: separation `r = r_B - r_A` and both bodies in the form
/// of each path.
#[derive(Clone, Copy, Debug)]
pub struct BenchPair {
    /// `r_B - r_A`.
    pub r: Vec3,
    /// Spheroid-path bodies.
    pub sa: SpheroidFrame,
    /// Spheroid-path bodies.
    pub sb: SpheroidFrame,
    /// General-path bodies.
    pub ga: EllipsoidFrame,
    /// General-path bodies.
    pub gb: EllipsoidFrame,
}

/// `n` overlapping pairs typical of a dense packing: `mu` uniform in `[0.9, 1)`, random
/// orientations and directions, the 50:50 bidisperse radii 0.5 and 0.7, aspect ratio `alpha`.
/// Fixed `seed`: the same pairs on every run and machine.
pub fn dense_pairs(alpha: f64, n: usize, seed: u64) -> Vec<BenchPair> {
    let mut rng = Xoshiro256pp::new(seed);
    let small = Ellipsoid::spheroid(0.5, alpha).unwrap();
    let big = Ellipsoid::spheroid(0.7, alpha).unwrap();
    (0..n)
        .map(|i| {
            let (shape_a, shape_b) = match i % 4 {
                0 => (small, small),
                1 => (small, big),
                2 => (big, small),
                _ => (big, big),
            };
            let (qa, qb) = (unit_quaternion(&mut rng), unit_quaternion(&mut rng));
            let sa = SpheroidFrame::new(&shape_a, qa.axis_x());
            let sb = SpheroidFrame::new(&shape_b, qb.axis_x());
            let dir = unit_vector(&mut rng);
            let mu1 = contact_spheroids(&dir, &sa, &sb, 1.0, ContactOptions::default()).unwrap().mu;
            let r = dir * (uniform_in(&mut rng, 0.9, 1.0) / mu1);
            BenchPair {
                r,
                sa,
                sb,
                ga: EllipsoidFrame::new(&shape_a, &qa.to_matrix()),
                gb: EllipsoidFrame::new(&shape_b, &qb.to_matrix()),
            }
        })
        .collect()
}
