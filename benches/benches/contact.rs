//! The contact kernel alone: time per overlapping pair, solved from a cold start, on seeded
//! pairs typical of a dense packing (mu in 0.9..1, random orientations), alpha = 1.3 and 0.8.
//! One id per (path, alpha); throughput in pairs. `spheroid-simd` (`f64x4`) and
//! `spheroid-simd-x8` (`f64x8`) run the lane instantiation of the same spheroid kernel on the
//! same pairs, `LANES` at a time, gather from the pair array included; `spheroid-solve` is the
//! scalar `lambda` solve alone (no contact point, forces or torques).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use spherojam_core::backend::kernel::{self, SpheroidL};
use spherojam_core::backend::lane::{Lane, LaneMask, Vec3L, f64x4, f64x8};
use spherojam_core::contact::{ContactOptions, contact_ellipsoids, contact_spheroids};
use spherojam_workloads::{BenchPair, dense_pairs};
use std::hint::black_box;

/// Sum of the energies of `pairs` by the lane kernel, `L::LANES` pairs at a time, cold start.
fn simd_energy<L: Lane>(pairs: &[BenchPair]) -> f64 {
    let mut e = 0.0;
    for chunk in pairs.chunks(L::LANES) {
        let at = |k: usize| &chunk[k.min(chunk.len() - 1)];
        let body = |pick: fn(&BenchPair) -> &spherojam_core::contact::SpheroidFrame| SpheroidL {
            axis: Vec3L::from_fn(|k| pick(at(k)).axis),
            a2: L::from_fn(|k| pick(at(k)).a2),
            b2: L::from_fn(|k| pick(at(k)).b2),
        };
        let r = Vec3L::<L>::from_fn(|k| at(k).r);
        let (a, b) = (body(|p| &p.sa), body(|p| &p.sb));
        if let Ok(c) =
            kernel::contact_spheroids(&r, &a, &b, L::splat(1.0), L::splat(f64::NAN), true)
        {
            for k in 0..chunk.len() {
                if !c.rejected.test(k) {
                    e += c.energy.extract(k);
                }
            }
        }
    }
    e
}

const PAIRS: usize = 4096;

fn kernel(c: &mut Criterion) {
    let mut group = c.benchmark_group("contact_kernel");
    group.throughput(Throughput::Elements(PAIRS as u64));
    for alpha in [1.3, 0.8] {
        let pairs = dense_pairs(alpha, PAIRS, 2017);
        let opts = ContactOptions { guess: None, reject_separated: true };
        group.bench_function(format!("spheroid/alpha={alpha}"), |b| {
            b.iter(|| {
                let mut e = 0.0;
                for p in &pairs {
                    e += contact_spheroids(&p.r, &p.sa, &p.sb, 1.0, opts).map_or(0.0, |c| c.energy);
                }
                black_box(e)
            })
        });
        // The lambda solve alone (the seed's C code: 231 ns per solve plus 54 ns for the forces).
        group.bench_function(format!("spheroid-solve/alpha={alpha}"), |b| {
            b.iter(|| {
                let mut l = 0.0;
                for p in &pairs {
                    let (r, sa, sb) = (Vec3L::from_vec3(&p.r), p.sa.lanes(), p.sb.lanes());
                    if let Ok(s) = kernel::solve_spheroids::<f64>(&r, &sa, &sb, f64::NAN, true) {
                        l += s.lambda;
                    }
                }
                black_box(l)
            })
        });
        group.bench_function(format!("spheroid-simd/alpha={alpha}"), |b| {
            b.iter(|| black_box(simd_energy::<f64x4>(&pairs)))
        });
        group.bench_function(format!("spheroid-simd-x8/alpha={alpha}"), |b| {
            b.iter(|| black_box(simd_energy::<f64x8>(&pairs)))
        });
        group.bench_function(format!("general/alpha={alpha}"), |b| {
            b.iter(|| {
                let mut e = 0.0;
                for p in &pairs {
                    e +=
                        contact_ellipsoids(&p.r, &p.ga, &p.gb, 1.0, opts).map_or(0.0, |c| c.energy);
                }
                black_box(e)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, kernel);
criterion_main!(benches);
