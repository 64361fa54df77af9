//! Contract: every backend reproduces the serial reference.
//! * `rayon` and `rayon-simd` are bit-identical to `serial` for every thread count from 1 to
//!   16: every force, torque, contact count, total and the list's per-pair state after a force
//!   evaluation summing every total and one summing only the overlap guard (the parallel pair
//!   pass and its scatter; the segmented scatter for the latter), and the hash of the whole state after 200 steps (N = 1024) and after 40
//!   steps of a system large enough for the parallel integrator loops (N = 1024, also
//!   `rayon-simd`, inertial and overdamped), with the same list builds.
//! * `rayon` builds the same neighbour list as the serial build.

use spherojam_backends::{BackendKind, RayonBackend};
use spherojam_core::Simulation;
use spherojam_core::State;
use spherojam_core::{DEFAULT_DT, Dynamics};
use spherojam_core::{DEFAULT_SKIN, NeighborList};
use spherojam_core::{
    Dissipation, ForceBackend, ForceOutput, Model, SerialBackend, System, Totals,
};
use spherojam_core::{Mixture, sheared_mixture};

fn system(n: usize, alpha: f64, seed: u64) -> (System, State) {
    sheared_mixture(&Mixture::new(n, 0.66, alpha), Model::default(), 1e-3, seed).unwrap()
}

/// A state sheared for `steps` steps with the serial backend.
fn sheared(n: usize, alpha: f64, steps: usize) -> Simulation {
    let (sys, state) = system(n, alpha, 7);
    let mut sim = spherojam_tests::serial_simulation(sys, state).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    sim
}

fn bits(v: &[spherojam_core::Vec3]) -> Vec<u64> {
    v.iter().flat_map(|x| x.iter().map(|c| c.to_bits()).collect::<Vec<_>>()).collect()
}

#[test]
fn rayon_forces_are_bit_identical_for_every_thread_count() {
    for (n, alpha) in [(64, 1.3), (1024, 1.3), (1024, 0.8), (4096, 1.3)] {
        let mut sim = sheared(n, alpha, 20);
        let _ = sim.forces();
        let sys = sim.sys.clone();
        let state = sim.state.clone();
        for (threads, simd, which) in (1..=16)
            .flat_map(|t| [(t, false), (t, true)])
            .flat_map(|(t, s)| [(t, s, Totals::All), (t, s, Totals::Guard)])
        {
            let mut list_ref = sim.list.clone();
            let mut out_ref = ForceOutput::default();
            let t_ref =
                SerialBackend::new().compute(&sys, &state, &mut list_ref, &mut out_ref, which);
            let mut list = sim.list.clone();
            let mut out = ForceOutput::default();
            let mut backend: Box<dyn ForceBackend> = if simd {
                Box::new(spherojam_backends::RayonSimdBackend::new(threads))
            } else {
                Box::new(RayonBackend::new(threads))
            };
            let t = backend.compute(&sys, &state, &mut list, &mut out, which);
            let what = format!(
                "N = {n}, alpha = {alpha}, {}, {threads} threads, {which:?}",
                backend.name()
            );
            assert_eq!(bits(&out.force), bits(&out_ref.force), "{what}: forces differ");
            assert_eq!(bits(&out.torque), bits(&out_ref.torque), "{what}: torques differ");
            assert_eq!(out.contacts, out_ref.contacts, "{what}: contact counts differ");
            assert_eq!(t.energy.to_bits(), t_ref.energy.to_bits(), "{what}: energy");
            assert_eq!(t.virial_el, t_ref.virial_el, "{what}: elastic virial");
            assert_eq!(t.virial_dis, t_ref.virial_dis, "{what}: dissipative virial");
            assert_eq!(
                (t.n_contacts, t.deepest_pair, t.max_overlap.to_bits()),
                (t_ref.n_contacts, t_ref.deepest_pair, t_ref.max_overlap.to_bits()),
                "{what}"
            );
            let l: Vec<(u32, u32, u64, u64)> = list
                .pairs()
                .iter()
                .map(|e| (e.i, e.j, e.lambda.to_bits(), e.mu.to_bits()))
                .collect();
            let r: Vec<(u32, u32, u64, u64)> = list_ref
                .pairs()
                .iter()
                .map(|e| (e.i, e.j, e.lambda.to_bits(), e.mu.to_bits()))
                .collect();
            assert!(l == r, "{what}: per-pair state differs");
            if n >= 1024 {
                assert!(
                    list.pairs().len() >= spherojam_backends::rayon_backend::PARALLEL_MIN_PAIRS,
                    "{what}: not on the parallel path"
                );
            }
        }
    }
}

/// A random alpha = 1.3 mixture at phi = 0.66 sheared at `rate`, on `kind` with `threads`.
fn mixture_simulation(
    n: usize,
    model: Model,
    rate: f64,
    seed: u64,
    kind: BackendKind,
    threads: usize,
    dynamics: Dynamics,
) -> Simulation {
    let (sys, state) = sheared_mixture(&Mixture::new(n, 0.66, 1.3), model, rate, seed).unwrap();
    let list = NeighborList::new(DEFAULT_SKIN);
    Simulation::new(sys, state, list, kind.make(threads), DEFAULT_DT, dynamics).unwrap()
}

/// The state hash after `steps` steps of `n` particles, and the list builds it took
/// (overdamped dynamics with reservoir dissipation, inertial with the default CD).
fn hash_after(
    n: usize,
    steps: usize,
    kind: BackendKind,
    threads: usize,
    dynamics: Dynamics,
) -> (u64, u64) {
    let model = match dynamics {
        Dynamics::Inertial => Model::default(),
        Dynamics::Overdamped => Model { dissipation: Dissipation::Reservoir, ..Model::default() },
    };
    let mut sim = mixture_simulation(n, model, 1e-3, 11, kind, threads, dynamics);
    for _ in 0..steps {
        sim.step().unwrap();
    }
    (sim.state.hash(), sim.list.builds())
}

/// Above `PARALLEL_MIN_PARTICLES` the integrator's loops (velocity Verlet and Heun) and the
/// list-staleness check run as parallel chunks as well, and each step runs on the pool.
#[test]
fn state_hash_with_parallel_integrator_loops_is_the_same_for_every_thread_count() {
    let n = 2 * spherojam_backends::rayon_backend::PARALLEL_MIN_PARTICLES;
    for dynamics in [Dynamics::Inertial, Dynamics::Overdamped] {
        let (reference, builds) = hash_after(n, 40, BackendKind::Serial, 1, dynamics);
        assert!(builds >= 2, "the list must be rebuilt during the run ({builds} builds)");
        for threads in [1, 2, 3, 4] {
            for kind in [BackendKind::Rayon, BackendKind::RayonSimd] {
                let (h, b) = hash_after(n, 40, kind, threads, dynamics);
                let what = format!("{} with {threads} threads, {dynamics:?}", kind.name());
                assert_eq!((h, b), (reference, builds), "{what}");
            }
        }
    }
}

#[test]
fn state_hash_after_200_steps_is_the_same_for_serial_and_rayon() {
    let (sys, state) = system(1024, 1.3, 11);
    let run = |kind: BackendKind, threads: usize| {
        let mut sim = Simulation::new(
            sys.clone(),
            state.clone(),
            NeighborList::new(DEFAULT_SKIN),
            kind.make(threads),
            DEFAULT_DT,
            Dynamics::Inertial,
        )
        .unwrap();
        for _ in 0..200 {
            sim.step().unwrap();
        }
        (sim.state.hash(), sim.list.builds())
    };
    let (reference, builds) = run(BackendKind::Serial, 1);
    assert!(builds >= 2, "the list must be rebuilt during the run ({builds} builds)");
    for threads in [1, 2, 3, 4] {
        assert_eq!(run(BackendKind::Rayon, threads).0, reference, "rayon with {threads} threads");
    }
}

#[test]
fn parallel_list_build_equals_serial_build() {
    let sim = sheared(4096, 0.8, 5);
    let mut a = NeighborList::new(DEFAULT_SKIN);
    a.build(&sim.state, &sim.sys.species, &sim.sys.boxx);
    for threads in [1, 3] {
        let mut b = NeighborList::new(DEFAULT_SKIN);
        RayonBackend::new(threads).rebuild_list(
            &mut b,
            &sim.state,
            &sim.sys.species,
            &sim.sys.boxx,
        );
        let pa: Vec<(u32, u32)> = a.pairs().iter().map(|e| (e.i, e.j)).collect();
        let pb: Vec<(u32, u32)> = b.pairs().iter().map(|e| (e.i, e.j)).collect();
        assert_eq!(pa, pb, "{threads} threads");
    }
}

#[test]
fn backend_names_round_trip() {
    for k in BackendKind::all() {
        assert_eq!(k.name().parse::<BackendKind>().unwrap(), k);
        assert_eq!(k.make(2).name(), k.name());
    }
    assert!(
        "gpu"
            .parse::<BackendKind>()
            .unwrap_err()
            .contains("compiled: serial, rayon, simd, rayon-simd, or auto")
    );
}

/// Contract of `Simulation::set_sampling`: a schedule changes what the force evaluations sum,
/// never the trajectory or a scheduled sample. Over 45 steps (multiples of 10 and the last, 45,
/// scheduled) the state has the same bits with and without it, for both dynamics and for the
/// serial and rayon-simd backends; so do the samples at the scheduled steps (energy, elastic
/// and dissipative pressure tensors); a sample off the schedule re-evaluates its totals: the
/// same energy, and a dissipative stress within 1e-2 relative (inertial: the current instead of
/// the predicted velocities, which differ by half a kick of the force change; this fresh,
/// strongly overlapping start is the worst case).
#[test]
fn a_sampling_schedule_changes_no_trajectory_and_no_scheduled_sample() {
    let bits = |m: &spherojam_core::Mat3| m.map(f64::to_bits);
    for dynamics in [Dynamics::Inertial, Dynamics::Overdamped] {
        for kind in [BackendKind::Serial, BackendKind::RayonSimd] {
            let model = match dynamics {
                Dynamics::Inertial => Model::default(),
                Dynamics::Overdamped => {
                    Model { dissipation: Dissipation::Reservoir, ..Model::default() }
                }
            };
            let run = |schedule: bool| {
                let (sys, state) =
                    sheared_mixture(&Mixture::new(1024, 0.66, 1.3), model, 1e-3, 5).unwrap();
                let list = NeighborList::new(DEFAULT_SKIN);
                let backend = kind.make(2);
                let mut sim =
                    Simulation::new(sys, state, list, backend, DEFAULT_DT, dynamics).unwrap();
                if schedule {
                    sim.set_sampling(10, 45);
                }
                let mut samples = Vec::new();
                for step in 0..=45u64 {
                    if step % 10 == 0 || step == 45 || step == 23 {
                        samples.push(sim.sample());
                    }
                    if step < 45 {
                        sim.step().unwrap();
                    }
                }
                (sim.state.hash(), samples)
            };
            let (h0, s0) = run(false);
            let (h1, s1) = run(true);
            let what = format!("{} {dynamics:?}", kind.name());
            assert_eq!(h0, h1, "{what}: the schedule changed the trajectory");
            for (k, (a, b)) in s0.iter().zip(&s1).enumerate() {
                let off = k == 3; // step 23
                let w = format!("{what}, sample {k}");
                if off {
                    assert!((a.energy - b.energy).abs() <= 1e-12 * a.energy.abs(), "{w}");
                    let d = (a.pressure_dis - b.pressure_dis).norm();
                    assert!(
                        d <= 1e-2 * a.pressure_dis.norm().max(1e-300),
                        "{w}: {d:e} of {:e}, el {:e}",
                        a.pressure_dis.norm(),
                        a.pressure_el.norm()
                    );
                } else {
                    assert_eq!(a.energy.to_bits(), b.energy.to_bits(), "{w}");
                    assert_eq!(bits(&a.pressure_el), bits(&b.pressure_el), "{w}");
                    assert_eq!(bits(&a.pressure_dis), bits(&b.pressure_dis), "{w}");
                }
            }
        }
    }
}

/// Contract of `Simulation::steps`: a batch of `k` steps (on one visit of the pool, each
/// velocity-Verlet step's second half kick sharing its loop with the next step's first half)
/// gives the bits of `k` calls of `step`: the whole state, the list (its builds and every
/// pair's warm start) and the forces, for serial, rayon and rayon-simd (N = 1024: parallel
/// loops from 2 threads), inertial CD and RD and overdamped RD, across list rebuilds inside a
/// batch and a sampling schedule that switches the totals.
#[test]
fn batched_steps_are_bit_identical_to_single_steps() {
    let n = 2 * spherojam_backends::rayon_backend::PARALLEL_MIN_PARTICLES;
    let cases = [
        (Dynamics::Inertial, Dissipation::Contact),
        (Dynamics::Inertial, Dissipation::Reservoir),
        (Dynamics::Overdamped, Dissipation::Reservoir),
    ];
    for (dynamics, dissipation) in cases {
        for (kind, threads) in
            [(BackendKind::Serial, 1), (BackendKind::Rayon, 3), (BackendKind::RayonSimd, 2)]
        {
            let run = |batches: &[u64]| {
                let model = Model { dissipation, ..Model::default() };
                let mut sim = mixture_simulation(n, model, 1e-2, 5, kind, threads, dynamics);
                sim.set_sampling(7, 60);
                for &k in batches {
                    sim.steps(k).unwrap();
                }
                let (f, t) = sim.forces();
                let forces = (bits(&f.force), bits(&f.torque), t.energy.to_bits());
                let pairs: Vec<(u32, u32, u64, u64)> = sim
                    .list
                    .pairs()
                    .iter()
                    .map(|e| (e.i, e.j, e.lambda.to_bits(), e.mu.to_bits()))
                    .collect();
                (sim.step, sim.state.hash(), sim.list.builds(), pairs, forces)
            };
            let single = run(&[1; 60]);
            let what = format!("{} x{threads}, {dynamics:?} {dissipation:?}", kind.name());
            assert!(single.2 >= 3, "{what}: only {} list builds", single.2);
            for batches in [&[60][..], &[7, 25, 1, 27]] {
                let batched = run(batches);
                assert_eq!(batched.0, single.0, "{what}: steps");
                assert_eq!(batched.1, single.1, "{what}, {batches:?}: state differs");
                assert_eq!(batched.2, single.2, "{what}, {batches:?}: list builds differ");
                assert!(batched.3 == single.3, "{what}, {batches:?}: list state differs");
                assert!(batched.4 == single.4, "{what}, {batches:?}: forces differ");
            }
        }
    }
}
