//! Contract: a step allocates nothing on the heap once a simulation has taken its first
//! steps (its buffers are sized then), for every backend (`serial`, `simd`, and `rayon`,
//! `rayon-simd` on one thread and on two), inertial and overdamped, with a run's sampling
//! schedule (steps that sum only the overlap guard, and sampled steps that sum every total)
//! and list rebuilds among them. The integrator's chunked loops on a thread pool allocate
//! nothing either.
//!
//! The counting allocator is this binary's global allocator, and the checks run one after
//! another from `main` (no test harness, whose own thread would allocate as it reports).

use spherojam_backends::{BackendKind, RayonExecutor};
use spherojam_core::backend::{Executor, for_chunks};
use spherojam_core::{
    DEFAULT_DT, DEFAULT_SKIN, Dissipation, Dynamics, Mixture, Model, NeighborList, Simulation,
    sheared_mixture,
};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Steps between samples (a run's `sample_every`).
const EVERY: u64 = 50;

/// A sheared mixture of `n` particles at a shear rate that rebuilds its list every few dozen
/// steps, sampled every [`EVERY`] steps.
fn simulation(n: usize, kind: BackendKind, threads: usize, dynamics: Dynamics) -> Simulation {
    let model = match dynamics {
        Dynamics::Inertial => Model::default(),
        Dynamics::Overdamped => Model { dissipation: Dissipation::Reservoir, ..Model::default() },
    };
    let (sys, state) = sheared_mixture(&Mixture::new(n, 0.66, 1.3), model, 1e-2, 5).unwrap();
    let list = NeighborList::new(DEFAULT_SKIN);
    let mut sim =
        Simulation::new(sys, state, list, kind.make(threads), DEFAULT_DT, dynamics).unwrap();
    sim.set_sampling(EVERY, u64::MAX);
    sim
}

/// Allocations (and reallocations) during `steps` steps, in batches of [`EVERY`] as a run
/// takes them between samples, and the list builds among them.
fn allocations(sim: &mut Simulation, steps: u64) -> (usize, u64) {
    let builds = sim.list.builds();
    let region = Region::new(GLOBAL);
    for _ in 0..steps / EVERY {
        sim.steps(EVERY).unwrap();
    }
    let change = region.change();
    (change.allocations + change.reallocations, sim.list.builds() - builds)
}

/// Every backend on one thread at N = 64 and 1024, and the parallel ones on two threads at
/// N = 1024, where their pair passes (the segmented scatter of the guard-only steps with its
/// stealing, the ordered gather of the sampled ones), the integrator's loops and the list
/// builds run on the pool. (On two threads this failed before the pair passes kept their
/// schedules: about 2000 allocations in 300 steps with 6 builds.)
fn steps_allocate_nothing() {
    use BackendKind::{Rayon, RayonSimd, Serial, Simd};
    let one_thread =
        [64, 1024].into_iter().flat_map(|n| [Serial, Simd, Rayon, RayonSimd].map(|k| (1, n, k)));
    let cases: Vec<_> = one_thread.chain([(2, 1024, Rayon), (2, 1024, RayonSimd)]).collect();
    for dynamics in [Dynamics::Inertial, Dynamics::Overdamped] {
        for &(threads, n, kind) in &cases {
            let mut sim = simulation(n, kind, threads, dynamics);
            // Sizes the buffers: the first evaluation, a sample's totals, a rebuild.
            let _ = allocations(&mut sim, 200);
            let (allocs, builds) = allocations(&mut sim, 300);
            let what = format!("{} on {threads} thread(s), N = {n}, {dynamics:?}", kind.name());
            assert!(builds >= 1, "{what}: the window must hold a list rebuild");
            assert_eq!(allocs, 0, "{what}: {allocs} allocations in 300 steps");
        }
    }
}

/// The integrator's loops on a two-thread pool, from one of its threads as a step runs
/// ([`Executor::entry`]): eight chunks halved through `join`. (A call from outside the pool
/// hands its job over through rayon's injector queue, which allocates a block every 63 jobs:
/// once per batch of steps, not per step.)
fn chunked_loops_on_a_pool_allocate_nothing() {
    let exec = RayonExecutor::new(2);
    let mut data = vec![1.0f64; 4096];
    let pass = |data: &mut [f64]| {
        let body = |first: usize, part: &mut [f64]| {
            part.iter_mut().for_each(|x| *x *= 1.0 + 1e-9);
            first + part.len()
        };
        for_chunks(&exec, data, (0, 4096, 512), &body, &usize::max)
    };
    let entry = exec.entry(data.len()).expect("a pool thread for 4096 particles");
    let mut allocs = None;
    entry.run(&mut || {
        // (Warm-up: the pool's threads allocate as they start.)
        for _ in 0..1000 {
            assert_eq!(pass(&mut data), 4096);
        }
        let region = Region::new(GLOBAL);
        for _ in 0..100 {
            pass(&mut data);
        }
        let change = region.change();
        allocs = Some(change.allocations + change.reallocations);
    });
    let allocs = allocs.expect("the entry ran");
    assert_eq!(allocs, 0, "for_chunks on a pool: {allocs} allocations in 100 passes");
}

fn main() {
    steps_allocate_nothing();
    chunked_loops_on_a_pool_allocate_nothing();
    println!("allocations: 2 checks passed");
}
