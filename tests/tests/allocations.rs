//! Contract: a step allocates nothing on the heap once a simulation has taken its first
//! steps (its buffers are sized then), for the backends that run on the calling thread
//! (`serial`, `simd`, and `rayon`, `rayon-simd` on one thread), inertial and overdamped, with
//! the steps whose totals are summed for a sample and the list rebuilds among them. The
//! parallel backends on more threads allocate their pair pass's schedule (a few vectors per
//! force evaluation); that bound is tested too.
//!
//! The counting allocator is this test binary's global allocator only.

use spherojam_backends::BackendKind;
use spherojam_core::{
    DEFAULT_DT, DEFAULT_SKIN, Dissipation, Dynamics, Mixture, Model, NeighborList, Simulation,
    sheared_mixture,
};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;
use std::sync::Mutex;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// The counts are global: the tests of this binary take turns.
static TURN: Mutex<()> = Mutex::new(());

/// A sheared mixture of `n` particles at a shear rate that rebuilds its list every few dozen
/// steps.
fn simulation(n: usize, kind: BackendKind, threads: usize, dynamics: Dynamics) -> Simulation {
    let model = match dynamics {
        Dynamics::Inertial => Model::default(),
        Dynamics::Overdamped => Model { dissipation: Dissipation::Reservoir, ..Model::default() },
    };
    let (sys, state) = sheared_mixture(&Mixture::new(n, 0.66, 1.3), model, 1e-2, 5).unwrap();
    let list = NeighborList::new(DEFAULT_SKIN);
    Simulation::new(sys, state, list, kind.make(threads), DEFAULT_DT, dynamics).unwrap()
}

/// Allocations (and reallocations) during `steps` steps, in batches of `batch` as a run takes
/// them between samples (the last step of a batch sums every total), and the list builds.
fn allocations(sim: &mut Simulation, steps: u64, batch: u64) -> (usize, u64) {
    let builds = sim.list.builds();
    let region = Region::new(GLOBAL);
    for _ in 0..steps / batch {
        sim.steps(batch).unwrap();
    }
    let change = region.change();
    (change.allocations + change.reallocations, sim.list.builds() - builds)
}

#[test]
fn steps_on_the_calling_thread_allocate_nothing() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let one_thread = [
        (BackendKind::Serial, 1),
        (BackendKind::Simd, 1),
        (BackendKind::Rayon, 1),
        (BackendKind::RayonSimd, 1),
    ];
    for dynamics in [Dynamics::Inertial, Dynamics::Overdamped] {
        for (n, (kind, threads)) in [64, 1024].into_iter().flat_map(|n| one_thread.map(|k| (n, k)))
        {
            let mut sim = simulation(n, kind, threads, dynamics);
            // Sizes the buffers: the first evaluation, a sample's totals, a rebuild.
            let _ = allocations(&mut sim, 200, 50);
            let (allocs, builds) = allocations(&mut sim, 300, 50);
            let what = format!("{} on {threads} thread, N = {n}, {dynamics:?}", kind.name());
            assert!(builds >= 1, "{what}: the window must hold a list rebuild");
            assert_eq!(allocs, 0, "{what}: {allocs} allocations in 300 steps");
        }
    }
}

/// On two threads the parallel pair passes allocate their schedule: a few small vectors per
/// force evaluation (six on the segmented pass), not per pair or particle.
#[test]
fn parallel_steps_allocate_a_bounded_schedule() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    for kind in [BackendKind::Rayon, BackendKind::RayonSimd] {
        let mut sim = simulation(1024, kind, 2, Dynamics::Inertial);
        let _ = allocations(&mut sim, 200, 50);
        let (allocs, _) = allocations(&mut sim, 300, 50);
        assert!(allocs <= 8 * 300, "{}: {allocs} allocations in 300 steps", kind.name());
    }
}
