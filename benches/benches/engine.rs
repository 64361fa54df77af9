//! Engine workloads on sheared steady states (see the crate doc): one criterion group per
//! workload, one id per (backend, packing, N). Throughput in particle-steps (elements).
//! * `force`: one force evaluation (list valid);
//! * `step`: a full integration step, including neighbour-list upkeep;
//! * `rebuild`: a neighbour-list rebuild alone;
//! * `kernel_dense`: the contact solve, cold start, over the overlapping pairs of the state.
//!
//! `SPHEROJAM_BENCH_N=64,1024` restricts the sizes (default 64, 1024, 16384).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use spherojam_backends::BackendKind;
use spherojam_core::contact::{ContactOptions, contact_spheroids};
use spherojam_workloads::{Packing, bench_simulation, contact_pairs};
use std::hint::black_box;

fn sizes() -> Vec<usize> {
    std::env::var("SPHEROJAM_BENCH_N")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![64, 1024, 16384])
}

fn engine(c: &mut Criterion) {
    for packing in [Packing::Prolate, Packing::Oblate] {
        for n in sizes() {
            for kind in BackendKind::all() {
                let mut sim = bench_simulation(packing, n, kind, 0);
                let id = format!("{}/{}/{n}", kind.name(), packing.name());
                let mut g = c.benchmark_group("force");
                g.throughput(Throughput::Elements(n as u64));
                g.bench_function(&id, |b| {
                    b.iter(|| {
                        sim.invalidate_forces();
                        black_box(sim.forces().1.energy)
                    })
                });
                g.finish();
                // Ten steps per iteration, in one batch as a run takes them.
                let mut g = c.benchmark_group("step");
                g.throughput(Throughput::Elements(10 * n as u64));
                g.bench_function(&id, |b| b.iter(|| sim.steps(10).unwrap()));
                g.finish();
                let mut g = c.benchmark_group("rebuild");
                g.throughput(Throughput::Elements(n as u64));
                g.bench_function(&id, |b| b.iter(|| black_box(rebuild(&mut sim))));
                g.finish();
                if kind == BackendKind::Serial {
                    let pairs = contact_pairs(&sim);
                    let mut g = c.benchmark_group("kernel_dense");
                    g.throughput(Throughput::Elements(pairs.len() as u64));
                    let opts = ContactOptions { guess: None, reject_separated: true };
                    g.bench_function(format!("spheroid/{}/{n}", packing.name()), |b| {
                        b.iter(|| {
                            pairs
                                .iter()
                                .map(|p| {
                                    contact_spheroids(&p.r, &p.sa, &p.sb, 1.0, opts)
                                        .map_or(0.0, |c| c.energy)
                                })
                                .sum::<f64>()
                        })
                    });
                    g.finish();
                }
            }
        }
    }
}

use spherojam_core::Simulation;

fn rebuild(sim: &mut Simulation) -> usize {
    sim.rebuild_list();
    sim.list.pairs().len()
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(std::time::Duration::from_secs(1)).measurement_time(std::time::Duration::from_secs(3));
    targets = engine
}
criterion_main!(benches);
