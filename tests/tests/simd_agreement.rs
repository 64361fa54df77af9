//! Contract: the SIMD backends reproduce the serial reference.
//!
//! * The lane kernel (`contact::kernel`, instantiated with `f64x4`, `f64x8` and `f64`) agrees
//!   with the scalar `contact_spheroids` lane by lane on every output (`mu`, `lambda`, levers,
//!   energy, forces, torques, rejection and the iteration count) on pairs from a dense
//!   packing, random geometries (alpha 0.1..10, mu 0.2..1.3, cold and warm starts, with and
//!   without rejection), and chunks that mix fast, slow, separated and bounding-apart lanes
//!   (so lanes converge at different iterations and must stay frozen once done).
//! * `simd` and `rayon-simd` (1, 2, 3 threads), and the `f64x8` and `f64` instantiations of
//!   the SIMD pair loop, agree with `serial` on every force, torque and contact count, the
//!   energy, both virials, contact count, deepest pair and largest overlap, and the list's
//!   per-pair `lambda` and `mu`, on sheared prolate states of N = 64, 1024 and 16384 (the
//!   cached bench states), warm-started and cold-started.
//! * The SIMD tail: pair lists of every length 0..=2L+1 (L the lane width), and lists in
//!   which a particle has 0, 1 and L-1 pairs; triaxial systems fall back to the general
//!   path; 100 steps of dynamics give the serial state hash.
//!
//! Tolerance: relative difference at most 1e-12, `|a - b| / max(|a|, |b|, 1e-3 Q)` with `Q`
//! the largest magnitude of that quantity in the evaluation (so a near-cancelled net force is
//! judged against the forces around it); counts and the deepest pair exactly. Lane arithmetic
//! is IEEE exact-rounded without FMA and in the scalar order, so the bits agree too: every
//! test also asserts bitwise equality (NaN equal to NaN), which is what the CLI's `auto`
//! backend choice relies on. Failures name the quantity, the particle (or pair or lane) and the
//! difference. Run with `--nocapture` to see the largest differences found.

use spherojam_backends::simd_backend::{simd_description, simd_pairs};
use spherojam_backends::{BackendKind, RayonSimdBackend, SimdBackend};
use spherojam_core::Simulation;
use spherojam_core::State;
use spherojam_core::backend::Pipeline;
use spherojam_core::backend::kernel::{self, SpheroidL};
use spherojam_core::backend::lane::{Lane, LaneMask, Vec3L, f64x4, f64x8};
use spherojam_core::contact::{Contact, ContactOptions, SpheroidFrame, contact_spheroids};
use spherojam_core::rng::{Xoshiro256pp, uniform_in, unit_quaternion, unit_vector};
use spherojam_core::{DEFAULT_DT, Dynamics};
use spherojam_core::{DEFAULT_SKIN, NeighborList, PairEntry};
use spherojam_core::{
    Dissipation, ForceBackend, ForceOutput, ForceTotals, Model, SerialBackend, System, Totals,
    backend::{Frames, SpheroidFrames, serial_pairs},
};
use spherojam_core::{Ellipsoid, Mat3, Vec3};
use spherojam_core::{Mixture, sheared_mixture};
use spherojam_workloads::{Packing, bench_simulation, dense_pairs};

/// The stated relative tolerance.
const TOL: f64 = 1e-12;

/// Largest differences found, per quantity (printed at the end of each test).
#[derive(Default)]
struct Report {
    worst: Vec<(String, f64)>,
}

impl Report {
    fn note(&mut self, what: &str, rel: f64) {
        match self.worst.iter_mut().find(|(w, _)| w == what) {
            Some((_, r)) => *r = r.max(rel),
            None => self.worst.push((what.to_string(), rel)),
        }
    }
    fn print(&self, title: &str) {
        let items: Vec<String> = self.worst.iter().map(|(w, r)| format!("{w} {r:.1e}")).collect();
        println!("{title}: max relative difference: {}", items.join(", "));
    }
}

fn same_bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// Compares two scalars of quantity `what` with scale `q`; panics with a message naming
/// `what` and `who` on a difference above the tolerance or on differing bits.
fn scalar(rep: &mut Report, what: &str, who: &str, a: f64, b: f64, q: f64) {
    let rel = if same_bits(a, b) {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs()).max(1e-3 * q).max(f64::MIN_POSITIVE)
    };
    rep.note(what, rel);
    assert!(rel <= TOL, "{what} of {who}: {a:e} vs serial {b:e}, relative difference {rel:.2e}");
    assert!(same_bits(a, b), "{what} of {who}: {a:e} vs serial {b:e}, not bitwise (rel {rel:.2e})");
}

fn vector(rep: &mut Report, what: &str, who: &str, a: &Vec3, b: &Vec3, q: f64) {
    let bitwise = a.iter().zip(b.iter()).all(|(x, y)| same_bits(*x, *y));
    let rel = if bitwise { 0.0 } else { (a - b).norm() / a.norm().max(b.norm()).max(1e-3 * q) };
    rep.note(what, rel);
    assert!(rel <= TOL, "{what} of {who}: {a:?} vs serial {b:?}, relative difference {rel:.2e}");
    assert!(bitwise, "{what} of {who}: {a:?} vs serial {b:?}, not bitwise (rel {rel:.2e})");
}

fn matrix(rep: &mut Report, what: &str, a: &Mat3, b: &Mat3) {
    let bitwise = a.iter().zip(b.iter()).all(|(x, y)| same_bits(*x, *y));
    let scale = a.amax().max(b.amax()).max(f64::MIN_POSITIVE);
    let rel = if bitwise { 0.0 } else { (a - b).amax() / scale };
    rep.note(what, rel);
    assert!(rel <= TOL, "{what}: {a:?} vs serial {b:?}, relative difference {rel:.2e}");
    assert!(bitwise, "{what}: {a:?} vs serial {b:?}, not bitwise (rel {rel:.2e})");
}

// ---------------------------------------------------------------------------------------
// The lane kernel against the scalar kernel, lane by lane.

/// One kernel input: `r = r_B - r_A`, both bodies, the start (`None`: cold).
#[derive(Clone, Copy, Debug)]
struct KernelCase {
    r: Vec3,
    a: SpheroidFrame,
    b: SpheroidFrame,
    guess: Option<f64>,
}

fn scalar_contact(c: &KernelCase, reject: bool) -> Option<Contact> {
    let opts = ContactOptions { guess: c.guess, reject_separated: reject };
    contact_spheroids(&c.r, &c.a, &c.b, 1.0, opts)
}

fn lanes_of<L: Lane>(cases: &[KernelCase], pick: fn(&KernelCase) -> SpheroidFrame) -> SpheroidL<L> {
    let at = |k: usize| pick(&cases[k.min(cases.len() - 1)]);
    SpheroidL {
        axis: Vec3L::from_fn(|k| at(k).axis),
        a2: L::from_fn(|k| at(k).a2),
        b2: L::from_fn(|k| at(k).b2),
    }
}

/// Runs `cases` through the lane kernel `L::LANES` at a time and compares every lane with the
/// scalar kernel.
fn check_kernel<L: Lane>(cases: &[KernelCase], reject: bool, rep: &mut Report) {
    for (c_idx, chunk) in cases.chunks(L::LANES).enumerate() {
        let at = |k: usize| chunk[k.min(chunk.len() - 1)];
        let r = Vec3L::<L>::from_fn(|k| at(k).r);
        let a = lanes_of::<L>(chunk, |c| c.a);
        let b = lanes_of::<L>(chunk, |c| c.b);
        let guess =
            L::from_fn(|k| at(k).guess.map_or(f64::NAN, |g| if g.is_nan() { 0.5 } else { g }));
        let got = kernel::contact_spheroids(&r, &a, &b, L::splat(1.0), guess, reject);
        for (k, case) in chunk.iter().enumerate() {
            let who = format!("{} lane {k} of chunk {c_idx} (reject {reject}, {case:?})", L::NAME);
            let want = scalar_contact(case, reject);
            let lane = got.as_ref().ok().filter(|g| !g.rejected.test(k));
            match (lane, want) {
                (None, None) => {
                    rep.note("rejection", 0.0);
                    // The warm start a rejected pair keeps, lane against scalar.
                    let one = |x: Vec3| Vec3L::<f64>::from_vec3(&x);
                    let keep = match kernel::contact_spheroids::<f64>(
                        &one(case.r),
                        &case.a.lanes(),
                        &case.b.lanes(),
                        1.0,
                        guess.extract(k),
                        reject,
                    ) {
                        Err(r) => r.lambda,
                        Ok(c) => panic!("scalar kernel of {who} not rejected: {c:?}"),
                    };
                    let kept = match &got {
                        Err(r) => r.lambda.extract(k),
                        Ok(g) => g.lambda.extract(k),
                    };
                    assert!(
                        kept.to_bits() == keep.to_bits() || (kept.is_nan() && keep.is_nan()),
                        "kept lambda of {who}: lanes {kept}, scalar {keep}"
                    );
                }
                (Some(_), None) | (None, Some(_)) => {
                    panic!(
                        "rejection of {who}: lanes {}, scalar {}",
                        lane.is_none(),
                        want.is_none()
                    )
                }
                (Some(g), Some(w)) => {
                    let q = w.f_a.norm();
                    scalar(rep, "mu", &who, g.mu.extract(k), w.mu, w.mu);
                    scalar(rep, "lambda", &who, g.lambda.extract(k), w.lambda, 1.0);
                    scalar(rep, "energy", &who, g.energy.extract(k), w.energy, w.energy);
                    scalar(
                        rep,
                        "iterations",
                        &who,
                        g.iterations.extract(k),
                        w.iterations as f64,
                        1.0,
                    );
                    vector(rep, "lever_a", &who, &g.lever_a.extract(k), &w.lever_a, 1.0);
                    vector(rep, "lever_b", &who, &g.lever_b.extract(k), &w.lever_b, 1.0);
                    vector(rep, "f_a", &who, &g.f_a.extract(k), &w.f_a, q);
                    vector(rep, "f_b", &who, &g.f_b.extract(k), &w.f_b, q);
                    vector(rep, "tau_a", &who, &g.tau_a.extract(k), &w.tau_a, q);
                    vector(rep, "tau_b", &who, &g.tau_b.extract(k), &w.tau_b, q);
                }
            }
        }
    }
}

fn random_frame(rng: &mut Xoshiro256pp) -> SpheroidFrame {
    let radius = uniform_in(rng, 0.3, 0.8);
    let alpha = uniform_in(rng, 0.1f64.ln(), 10f64.ln()).exp();
    SpheroidFrame::new(&Ellipsoid::spheroid(radius, alpha).unwrap(), unit_quaternion(rng).axis_x())
}

/// Random geometries with `mu` from 0.2 to 1.3, some warm-started (including out-of-range and
/// NaN guesses), plus the dense-packing bench pairs.
fn kernel_cases() -> Vec<KernelCase> {
    let mut rng = Xoshiro256pp::new(4242);
    let mut out = Vec::new();
    for p in dense_pairs(1.3, 400, 3).into_iter().chain(dense_pairs(0.8, 400, 5)) {
        out.push(KernelCase { r: p.r, a: p.sa, b: p.sb, guess: None });
    }
    for i in 0..1200 {
        let (a, b) = (random_frame(&mut rng), random_frame(&mut rng));
        let dir = unit_vector(&mut rng);
        let opts = ContactOptions { guess: None, reject_separated: false };
        let c1 = contact_spheroids(&dir, &a, &b, 1.0, opts).unwrap();
        let r = dir * (uniform_in(&mut rng, 0.2, 1.3) / c1.mu);
        let guess = match i % 6 {
            0..=2 => None,
            3 => Some(uniform_in(&mut rng, 0.0, 1.0)),
            4 => Some((c1.lambda + uniform_in(&mut rng, -1e-3, 1e-3)).clamp(0.0, 1.0)),
            _ => Some([f64::NAN, -0.5, 0.0, 1.0, 2.0][i / 6 % 5]),
        };
        out.push(KernelCase { r, a, b, guess });
    }
    out
}

/// A chunk whose lanes converge at very different iterations: a sphere pair (few), an
/// alpha = 10 pair at a skewed angle (many), a pair separated by `F >= 1`, a pair with
/// disjoint bounding spheres, an exactly aligned pair, and a nearly parallel one.
fn mixed_cases() -> Vec<KernelCase> {
    let sphere = |r: f64| SpheroidFrame::new(&Ellipsoid::sphere(r).unwrap(), Vec3::x());
    let needle = |axis: Vec3| SpheroidFrame::new(&Ellipsoid::spheroid(0.5, 10.0).unwrap(), axis);
    let disc = |axis: Vec3| SpheroidFrame::new(&Ellipsoid::spheroid(0.6, 0.1).unwrap(), axis);
    let skew = Vec3::new(1.0, 0.3, -0.2).normalize();
    let cases = [
        KernelCase { r: Vec3::new(0.9, 0.2, 0.1), a: sphere(0.5), b: sphere(0.7), guess: None },
        KernelCase {
            r: Vec3::new(0.3, 0.25, 0.05),
            a: needle(skew),
            b: disc(Vec3::y()),
            guess: None,
        },
        KernelCase {
            r: Vec3::new(1.1, 0.4, 0.0),
            a: needle(Vec3::z()),
            b: needle(Vec3::y()),
            guess: None,
        },
        KernelCase { r: Vec3::new(9.0, 0.0, 0.0), a: needle(skew), b: sphere(0.5), guess: None },
        KernelCase {
            r: Vec3::new(0.0, 0.0, 0.7),
            a: needle(Vec3::z()),
            b: needle(Vec3::z()),
            guess: None,
        },
        KernelCase {
            r: Vec3::new(0.2, 0.6, 0.1),
            a: needle(skew),
            b: needle((skew + Vec3::new(0.0, 1e-9, 0.0)).normalize()),
            guess: Some(0.999),
        },
        KernelCase {
            r: Vec3::new(0.5, 0.5, 0.5),
            a: disc(skew),
            b: needle(Vec3::x()),
            guess: Some(0.01),
        },
    ];
    // Every rotation of the list, so each kind sits in every lane position.
    (0..cases.len())
        .flat_map(|s| (0..cases.len()).map(move |k| cases[(s + k) % cases.len()]))
        .collect()
}

#[test]
fn lane_kernel_equals_scalar_kernel_lane_by_lane() {
    let cases = kernel_cases();
    let mixed = mixed_cases();
    let mut rep = Report::default();
    for reject in [true, false] {
        check_kernel::<f64x4>(&cases, reject, &mut rep);
        check_kernel::<f64x8>(&cases, reject, &mut rep);
        check_kernel::<f64>(&cases, reject, &mut rep);
        check_kernel::<f64x4>(&mixed, reject, &mut rep);
        check_kernel::<f64x8>(&mixed, reject, &mut rep);
    }
    rep.print(&format!("lane kernel, {} pairs", cases.len() + mixed.len()));
}

#[test]
fn lanes_in_one_chunk_stop_at_different_iterations() {
    // The contract behind freezing: within one chunk the scalar iteration counts differ, and
    // every lane still reports its own count (checked bitwise by `check_kernel`).
    let mixed = mixed_cases();
    let counts: Vec<u32> =
        mixed[..4].iter().map(|c| scalar_contact(c, false).unwrap().iterations).collect();
    assert!(
        counts.iter().max().unwrap() - counts.iter().min().unwrap() >= 3,
        "the mixed chunk should mix fast and slow lanes: {counts:?}"
    );
    check_kernel::<f64x4>(&mixed, false, &mut Report::default());
}

// ---------------------------------------------------------------------------------------
// Backends on sheared states.

struct Eval {
    out: ForceOutput,
    totals: ForceTotals,
    pairs: Vec<PairEntry>,
}

fn evaluate(
    backend: &mut dyn ForceBackend,
    sys: &System,
    state: &State,
    list: &NeighborList,
) -> Eval {
    let mut list = list.clone();
    let mut out = ForceOutput::default();
    let totals = backend.compute(sys, state, &mut list, &mut out, Totals::All);
    Eval { out, totals, pairs: list.pairs().to_vec() }
}

fn compare(rep: &mut Report, what: &str, got: &Eval, want: &Eval) {
    let q = |v: &[Vec3]| v.iter().map(|x| x.norm()).fold(0.0, f64::max);
    let (qf, qt) = (q(&want.out.force), q(&want.out.torque));
    assert_eq!(got.out.force.len(), want.out.force.len(), "{what}: particle count");
    for p in 0..want.out.force.len() {
        let who = format!("particle {p} ({what})");
        vector(rep, "force", &who, &got.out.force[p], &want.out.force[p], qf);
        vector(rep, "torque", &who, &got.out.torque[p], &want.out.torque[p], qt);
        assert_eq!(got.out.contacts[p], want.out.contacts[p], "contact count of {who}");
    }
    let (g, w) = (&got.totals, &want.totals);
    scalar(rep, "energy", what, g.energy, w.energy, w.energy);
    scalar(rep, "max overlap", what, g.max_overlap, w.max_overlap, w.max_overlap);
    matrix(rep, "elastic virial", &g.virial_el, &w.virial_el);
    matrix(rep, "dissipative virial", &g.virial_dis, &w.virial_dis);
    assert_eq!(g.n_contacts, w.n_contacts, "{what}: number of contacts");
    assert_eq!(g.deepest_pair, w.deepest_pair, "{what}: deepest pair");
    assert_eq!(got.pairs.len(), want.pairs.len(), "{what}: list length");
    for (k, (a, b)) in got.pairs.iter().zip(&want.pairs).enumerate() {
        let who = format!("pair {k} ({}, {}) ({what})", b.i, b.j);
        assert_eq!((a.i, a.j), (b.i, b.j), "{who}: list order");
        scalar(rep, "pair lambda", &who, a.lambda, b.lambda, 1.0);
        scalar(rep, "pair mu", &who, a.mu, b.mu, 1.0);
    }
}

/// Every SIMD variant against serial on one state and list.
fn check_backends(rep: &mut Report, label: &str, sys: &System, state: &State, list: &NeighborList) {
    let want = evaluate(&mut SerialBackend::new(), sys, state, list);
    let mut variants: Vec<(String, Box<dyn ForceBackend>)> = vec![
        ("simd".into(), BackendKind::Simd.make(1)),
        ("simd f64x8".into(), Box::new(SimdBackend::<f64x8>::new())),
        ("simd f64".into(), Box::new(SimdBackend::<f64>::new())),
    ];
    for threads in [1, 2, 3] {
        variants.push((
            format!("rayon-simd {threads} threads"),
            Box::new(RayonSimdBackend::new(threads)),
        ));
    }
    for (name, mut backend) in variants {
        let got = evaluate(backend.as_mut(), sys, state, list);
        compare(rep, &format!("{label}, {name}"), &got, &want);
    }
}

#[test]
fn simd_backends_equal_serial_on_sheared_states() {
    println!("SIMD: {}", simd_description());
    for n in [64, 1024, 16384] {
        let mut rep = Report::default();
        let mut sim = bench_simulation(Packing::Prolate, n, BackendKind::Serial, 0);
        let _ = sim.forces();
        let pairs = sim.list.pairs().len();
        let contacts = sim.list.pairs().iter().filter(|e| e.in_contact()).count();
        if n >= 1024 {
            assert!(
                pairs >= spherojam_backends::rayon_backend::PARALLEL_MIN_PAIRS,
                "N = {n}: rayon-simd not on its parallel path"
            );
        }
        let label = format!("N = {n} warm");
        check_backends(&mut rep, &label, &sim.sys, &sim.state, &sim.list);
        // Cold start: every entry's lambda forgotten.
        let mut cold = sim.list.clone();
        cold.pairs_mut().iter_mut().for_each(|e| e.lambda = f64::NAN);
        check_backends(&mut rep, &format!("N = {n} cold"), &sim.sys, &sim.state, &cold);
        rep.print(&format!(
            "N = {n} ({pairs} listed pairs, {} mod 4, {contacts} contacts)",
            pairs % 4
        ));
    }
}

#[test]
fn simd_backends_equal_serial_without_contact_dissipation() {
    let mut rep = Report::default();
    let sim = bench_simulation(Packing::Oblate, 1024, BackendKind::Serial, 0);
    for model in [
        Model { dissipation: Dissipation::Reservoir, ..sim.sys.model },
        Model { k_d: 0.0, ..sim.sys.model },
    ] {
        let sys = System { model, ..sim.sys.clone() };
        check_backends(
            &mut rep,
            &format!("oblate N = 1024, {model:?}"),
            &sys,
            &sim.state,
            &sim.list,
        );
    }
    rep.print("oblate N = 1024, RD and k_d = 0");
}

/// `simd_pairs::<L>` against `serial_pairs` on an explicit list of entries.
fn check_list<L: Lane>(
    rep: &mut Report,
    what: &str,
    sys: &System,
    state: &State,
    entries: &[PairEntry],
) {
    let mut frames = SpheroidFrames::default();
    frames.prepare(&sys.species, state);
    let run = |simd: bool| {
        let mut pairs = entries.to_vec();
        let mut out = ForceOutput::default();
        out.reset(state.len());
        let totals = if simd {
            simd_pairs::<L>(
                &mut Pipeline::default(),
                &frames,
                sys,
                state,
                &mut pairs,
                &mut out,
                Totals::All,
            )
        } else {
            serial_pairs(&frames, sys, state, &mut pairs, &mut out, Totals::All)
        };
        Eval { out, totals, pairs }
    };
    compare(rep, &format!("{what}, {}", L::NAME), &run(true), &run(false));
}

#[test]
fn simd_tail_and_short_lists() {
    let mut rep = Report::default();
    let sim = bench_simulation(Packing::Prolate, 64, BackendKind::Serial, 0);
    let (sys, state) = (&sim.sys, &sim.state);
    let all = sim.list.pairs();
    // Overlapping pairs first, so that short lists have contacts to scatter.
    let mut sorted: Vec<PairEntry> = all.iter().filter(|e| e.in_contact()).copied().collect();
    sorted.extend(all.iter().filter(|e| !e.in_contact()).copied());
    for len in 0..=17 {
        for start in [0, 3, sorted.len() - 17] {
            let list = &sorted[start..start + len];
            check_list::<f64>(&mut rep, &format!("{len} pairs from {start}"), sys, state, list);
            check_list::<f64x4>(&mut rep, &format!("{len} pairs from {start}"), sys, state, list);
            check_list::<f64x8>(&mut rep, &format!("{len} pairs from {start}"), sys, state, list);
        }
    }
    // A particle with 0, 1, 3 (= 4 - 1) and 7 (= 8 - 1) listed pairs, among others' pairs.
    let p = (0..state.len() as u32)
        .max_by_key(|&p| all.iter().filter(|e| (e.i == p || e.j == p) && e.in_contact()).count())
        .unwrap();
    let mine: Vec<PairEntry> = all.iter().filter(|e| e.i == p || e.j == p).copied().collect();
    let others: Vec<PairEntry> = all.iter().filter(|e| e.i != p && e.j != p).copied().collect();
    assert!(mine.len() >= 7, "particle {p} has only {} pairs", mine.len());
    for keep in [0, 1, 3, 7] {
        for base in [0, 5] {
            let mut list: Vec<PairEntry> = others[base..base + 6].to_vec();
            list.extend_from_slice(&mine[..keep]);
            list.sort_by_key(|e| (e.i, e.j));
            let what = format!("particle {p} with {keep} pairs among {} others", 6);
            check_list::<f64x4>(&mut rep, &what, sys, state, &list);
            check_list::<f64x8>(&mut rep, &what, sys, state, &list);
            check_list::<f64>(&mut rep, &what, sys, state, &list);
        }
    }
    rep.print("SIMD tail and short lists");
}

/// Contract of the pipeline's staged solve: a vector whose lanes all end at their first
/// evaluation (certified warm starts, rejections) is finished from the first pass, any other
/// solved whole again, with the bits of `serial` either way. Checked with no entry, every
/// entry, every 3rd, 5th or 7th entry, and all but every 4th or 8th entry cold-started
/// (`lambda` NaN, which takes several evaluations): blocks with finished and unfinished
/// vectors side by side, and vectors with one lane, all lanes or no lane converged at the
/// first evaluation, for each lane width, on a list whose length is not a multiple of the
/// lanes.
#[test]
fn staged_solve_mixes_finished_and_unfinished_vectors() {
    let mut rep = Report::default();
    let sim = bench_simulation(Packing::Prolate, 64, BackendKind::Serial, 0);
    let (sys, state) = (&sim.sys, &sim.state);
    let all = sim.list.pairs();
    let len = all.len() - all.len() % 8 - 3;
    assert!(len > 130, "only {len} pairs: fewer than two blocks");
    // `(period, cold)`: entry `k` is cold when `(k % period == 0) == cold`.
    for (period, cold) in
        [(1, false), (1, true), (3, true), (5, true), (7, true), (4, false), (8, false)]
    {
        let list: Vec<PairEntry> = all[..len]
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let nan = (k % period == 0) == cold;
                PairEntry { lambda: if nan { f64::NAN } else { e.lambda }, ..*e }
            })
            .collect();
        let what = format!("entries k % {period} == 0 cold: {cold}");
        check_list::<f64>(&mut rep, &what, sys, state, &list);
        check_list::<f64x4>(&mut rep, &what, sys, state, &list);
        check_list::<f64x8>(&mut rep, &what, sys, state, &list);
    }
    rep.print("staged solve");
}

#[test]
fn triaxial_systems_fall_back_to_the_general_path() {
    let mut rep = Report::default();
    let small = Ellipsoid::from_semi_axes(0.6, 0.5, 0.4).unwrap();
    let big = Ellipsoid::from_semi_axes(0.8, 0.7, 0.55).unwrap();
    let mix = Mixture { shapes: Some((small, big)), ..Mixture::new(64, 0.6, 1.0) };
    let (sys, state) = sheared_mixture(&mix, Model::default(), 1e-3, 3).unwrap();
    let mut list = NeighborList::new(DEFAULT_SKIN);
    list.build(&state, &sys.species, &sys.boxx);
    assert!(!sys.species.all_spheroids());
    check_backends(&mut rep, "triaxial N = 64", &sys, &state, &list);
    rep.print("triaxial fallback");
}

#[test]
fn state_hash_after_100_steps_is_the_serial_hash() {
    let (sys, state) =
        sheared_mixture(&Mixture::new(1024, 0.66, 1.3), Model::default(), 1e-3, 11).unwrap();
    let run = |backend: Box<dyn ForceBackend + Send>| {
        let mut sim = Simulation::new(
            sys.clone(),
            state.clone(),
            NeighborList::new(DEFAULT_SKIN),
            backend,
            DEFAULT_DT,
            Dynamics::Inertial,
        )
        .unwrap();
        for _ in 0..100 {
            sim.step().unwrap();
        }
        (sim.state.hash(), sim.list.builds())
    };
    let (reference, builds) = run(BackendKind::Serial.make(1));
    assert!(builds >= 2, "the list must be rebuilt during the run ({builds} builds)");
    assert_eq!(run(BackendKind::Simd.make(1)).0, reference, "simd");
    assert_eq!(run(BackendKind::RayonSimd.make(2)).0, reference, "rayon-simd, 2 threads");
}

/// Contract of the pipeline's counters (`spherojam bench`): on a sheared state, `listed` is the
/// list's length, `candidates` the pairs whose bounding spheres overlap (counted here
/// independently), `contacts` the pairs left with `mu < 1`, every candidate takes at least one
/// evaluation and no vector more than its slowest lane, for each lane width.
#[test]
fn pipeline_counters_count_what_happened() {
    fn check<L: Lane>(sim: &Simulation) {
        let mut frames = SpheroidFrames::default();
        frames.prepare(&sim.sys.species, &sim.state);
        let mut pipeline = Pipeline::default();
        assert!(pipeline.stats().is_none(), "counting is off by default");
        pipeline.count();
        let mut pairs = sim.list.pairs().to_vec();
        let mut emitted = 0u64;
        pipeline.run::<L>(&frames.0, &sim.sys, &sim.state, &mut pairs, |_, _, _, _| emitted += 1);
        let s = pipeline.stats().unwrap();
        let f = &frames.0;
        let candidates = pairs
            .iter()
            .filter(|e| {
                let (i, j) = (e.i as usize, e.j as usize);
                let (r, _) = sim.sys.boxx.minimum_image(&(sim.state.pos[j] - sim.state.pos[i]));
                let t = r.norm_squared() - f[i].a2.max(f[i].b2) - f[j].a2.max(f[j].b2);
                !(t >= 0.0 && t * t >= 4.0 * f[i].a2.max(f[i].b2) * f[j].a2.max(f[j].b2))
            })
            .count() as u64;
        let name = L::NAME;
        assert_eq!(s.listed, pairs.len() as u64, "{name}");
        assert_eq!(s.candidates, candidates, "{name}");
        assert_eq!(s.contacts, pairs.iter().filter(|e| e.in_contact()).count() as u64, "{name}");
        assert_eq!(s.contacts, emitted, "{name}");
        assert!(s.evaluations >= s.candidates, "{name}: {s:?}");
        assert!(s.vector_evaluations * s.lanes >= s.evaluations, "{name}: {s:?}");
        assert_eq!(s.lanes, L::LANES as u64);
        assert!((0.0..1.0).contains(&s.idle_solve()), "{name}: {s:?}");
        assert!((0.0..1.0).contains(&s.idle_assembly()), "{name}: {s:?}");
    }
    let sim = bench_simulation(Packing::Prolate, 1024, BackendKind::Serial, 0);
    check::<f64>(&sim);
    check::<f64x4>(&sim);
    check::<f64x8>(&sim);
}
