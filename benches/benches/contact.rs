//! The contact kernel alone: time per overlapping pair, solved from a cold start, on seeded
//! pairs typical of a dense packing (mu in 0.9..1, random orientations), alpha = 1.3 and 0.8.
//! One id per (path, alpha); throughput in pairs.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use spherojam_benches::dense_pairs;
use spherojam_core::contact::{ContactOptions, contact_ellipsoids, contact_spheroids};
use std::hint::black_box;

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
