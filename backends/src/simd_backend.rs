//! The SIMD backends: the listed pairs are solved [`Lane::LANES`] at a time by the lane
//! instantiation of the pair kernel ([`spherojam_core::contact::kernel`], the same code that is
//! the scalar kernel of the serial backend), then scattered in pair order exactly as
//! [`serial_pairs`] does.
//!
//! [`lane_pairs`] walks the list once:
//! 1. prefilter (scalar, per pair, branch-free): the minimum-image separation and the
//!    bounding-sphere test of the kernel ([`kernel::bounding_spheres_apart`], no square
//!    root); a pair whose bounding spheres are apart is
//!    settled there (`mu = inf`, as `pair_force`), the others are written to the next slot of
//!    a 64-pair block in columns (separation, both bodies, the entry's `lambda`
//!    as warm start, NaN for a cold start);
//! 2. per full block: the candidates' velocities for contact dissipation (the image of `j`
//!    Lees-Edwards shifted), gathered in one pass so that their cache misses overlap; then
//!    the vector kernel on contiguous columns, `LANES` pairs at a time (masked Newton solve,
//!    `G^-1 r`, `mu`, energy, elastic and CD forces and torques), writing output columns;
//! 3. scatter (scalar, per pair, in list order): the entry's `lambda` and `mu`, then forces,
//!    torques, contact counts and the blocked totals (whose virials [`kernel::virial`] takes
//!    per pair, cheaper than in lanes), as [`serial_pairs`].
//!
//! A short last chunk of a block is padded with copies of its last pair, which converge with
//! it and cost no extra iterations; padding lanes are never scattered. Lane arithmetic is IEEE
//! exact-rounded without fused multiply-add, in the same order as the scalar kernel, so the
//! results are bit-identical to the serial backend (the contract of `tests/simd_agreement.rs`
//! asks for 1e-12 relative and checks the bits too; the CLI's `auto` backend choice relies
//! on it). Systems with triaxial species fall back to the scalar general path.

use crate::rayon_backend::{Gather, Incidence, merge_blocks, ordered_gather};
use rayon::prelude::*;
use spherojam_core::Vec3;
use spherojam_core::contact::SpheroidFrame;
use spherojam_core::contact::kernel::{self, MotionL, SpheroidL};
use spherojam_core::contact::lane::{Lane, LaneMask, MAX_LANES, Vec3L};
use spherojam_core::force::{
    BlockedTotals, Dissipation, EllipsoidFrames, Entry, ForceBackend, ForceOutput, ForceTotals,
    Frames, PairForce, SpheroidFrames, System, TOTALS_BLOCK, Task, serial_pairs,
};
use spherojam_core::lees_edwards::LeesEdwards;
use spherojam_core::math::Real;
use spherojam_core::neighbor::{NeighborList, PairEntry};
use spherojam_core::species::SpeciesTable;
use spherojam_core::state::State;
use std::sync::Arc;

/// The lane type of the `simd` and `rayon-simd` backends: `f64x8` where AVX-512F is compiled
/// in (one 512-bit vector), `f64x4` otherwise.
#[cfg(target_feature = "avx512f")]
pub type SimdLane = spherojam_core::contact::lane::f64x8;
/// The lane type of the `simd` and `rayon-simd` backends: `f64x8` where AVX-512F is compiled
/// in (one 512-bit vector), `f64x4` otherwise.
#[cfg(not(target_feature = "avx512f"))]
pub type SimdLane = spherojam_core::contact::lane::f64x4;

/// Lane type, width and instruction set of the SIMD backends in this build, for instance
/// `f64x4 (4 lanes of f64), SSE2: 2 x 128-bit vectors per f64x4`. The instruction set is
/// fixed at compile time (`-C target-cpu` / `-C target-feature`).
pub fn simd_description() -> String {
    let isa = if cfg!(target_feature = "avx512f") {
        "AVX-512F: one 512-bit vector per f64x8"
    } else if cfg!(target_feature = "avx") {
        "AVX: one 256-bit vector per f64x4"
    } else if cfg!(target_feature = "sse2") {
        "SSE2: 2 x 128-bit vectors per f64x4"
    } else if cfg!(all(target_feature = "neon", target_arch = "aarch64")) {
        "NEON: 2 x 128-bit vectors per f64x4"
    } else if cfg!(target_feature = "simd128") {
        "wasm simd128: 2 x 128-bit vectors per f64x4"
    } else {
        "no vector unit: scalar emulation"
    };
    let fma = if cfg!(target_feature = "fma") { ", FMA available (unused)" } else { "" };
    format!("{} ({} lanes of f64), {isa}{fma}", SimdLane::NAME, SimdLane::LANES)
}

/// Per-particle spheroid frames (computed once per force evaluation), serial or on the
/// current rayon pool.
#[derive(Clone, Debug, Default)]
pub struct LaneFrames {
    /// The frames of the spheroid path.
    pub frames: SpheroidFrames,
}

impl LaneFrames {
    /// Fills the frames for `state`.
    pub fn prepare(&mut self, table: &SpeciesTable, state: &State) {
        self.frames.prepare(table, state);
    }

    /// The same on the current rayon pool.
    fn par_prepare(&mut self, table: &SpeciesTable, state: &State) {
        self.frames.0.clear();
        self.frames.0.par_extend(
            state
                .quat
                .par_iter()
                .zip(&state.species)
                .map(|(q, &s)| SpheroidFrame::new(&table.species[s as usize].shape, q.axis_x())),
        );
    }
}

/// Candidate pairs per block: gathered first (independent random loads, so their cache
/// misses overlap), then solved from contiguous columns, then scattered.
const BLOCK_PAIRS: usize = 64;
/// Block columns, with room for the padding of a last short chunk.
const SLOTS: usize = BLOCK_PAIRS + MAX_LANES;

// Input columns of a block: `r`, body A (`u`, `a^2`, `b^2`), body B, start, and the motion
// for contact dissipation (`v_i, omega_i`, image `v_j`, `omega_j`).
const R: usize = 0;
const UA: usize = 3;
const A2A: usize = 6;
const B2A: usize = 7;
const UB: usize = 8;
const A2B: usize = 11;
const B2B: usize = 12;
const GUESS: usize = 13;
const VI: usize = 14;
const WI: usize = 17;
const VJ: usize = 20;
const WJ: usize = 23;
const INPUTS: usize = 26;

// Output columns: `mu, lambda, energy`, rejected (1 or 0), `f_i, tau_i, tau_j`, the elastic
// force `f_A` and the dissipative force (for the virials).
const MU: usize = 0;
const LAMBDA: usize = 1;
const ENERGY: usize = 2;
const REJECTED: usize = 3;
const FI: usize = 4;
const TI: usize = 7;
const TJ: usize = 10;
const FA: usize = 13;
const FD: usize = 16;
const OUTPUTS: usize = 19;

/// A block of candidate pairs in columns.
#[derive(Debug)]
struct Block {
    n: usize,
    idx: [usize; SLOTS],
    image: [i32; SLOTS],
    input: [[Real; SLOTS]; INPUTS],
    output: [[Real; SLOTS]; OUTPUTS],
}

impl Block {
    #[inline(always)]
    fn put3(&mut self, q: usize, v: &Vec3) {
        let p = self.n;
        (self.input[q][p], self.input[q + 1][p], self.input[q + 2][p]) = (v.x, v.y, v.z);
    }
}

/// Runs every entry of `pairs` through the lane kernel and updates its `lambda` and `mu` like
/// [`spherojam_core::force::pair_force`]; calls `emit(index, i, j, force)` for each entry
/// that overlaps, in pair order (the others contribute nothing). Entries whose bounding
/// spheres are apart are settled at once and take no lane; the others are gathered in blocks
/// of 64 and solved `L::LANES` at a time.
pub fn lane_pairs<L: Lane>(
    frames: &LaneFrames,
    sys: &System,
    state: &State,
    pairs: &mut [PairEntry],
    mut emit: impl FnMut(usize, u32, u32, PairForce),
) {
    assert!(L::LANES <= MAX_LANES, "{} has too many lanes", L::NAME);
    let f = &frames.frames.0;
    let model = &sys.model;
    let cd = model.dissipation == Dissipation::Contact && model.k_d != 0.0;
    let mut block = Box::new(Block {
        n: 0,
        idx: [0; SLOTS],
        image: [0; SLOTS],
        input: [[0.0; SLOTS]; INPUTS],
        output: [[0.0; SLOTS]; OUTPUTS],
    });
    for idx in 0..pairs.len() {
        let e = &mut pairs[idx];
        let (i, j) = (e.i as usize, e.j as usize);
        let (r, image) = sys.boxx.minimum_image(&(state.pos[j] - state.pos[i]));
        let (fi, fj) = (&f[i], &f[j]);
        let apart = kernel::bounding_spheres_apart(
            &Vec3L::from_vec3(&r),
            fi.a2.max(fi.b2),
            fj.a2.max(fj.b2),
        );
        // Branch-free: every pair is written to the next slot, which only a candidate keeps
        // (the test is unpredictable, and a mispredicted branch would serialise the minimum
        // images of consecutive pairs).
        e.mu = if apart { Real::INFINITY } else { e.mu };
        let b = &mut *block;
        let p = b.n;
        (b.idx[p], b.image[p]) = (idx, image);
        b.put3(R, &r);
        b.put3(UA, &fi.axis);
        b.put3(UB, &fj.axis);
        (b.input[A2A][p], b.input[B2A][p]) = (fi.a2, fi.b2);
        (b.input[A2B][p], b.input[B2B][p]) = (fj.a2, fj.b2);
        b.input[GUESS][p] = e.lambda;
        b.n += usize::from(!apart);
        if b.n == BLOCK_PAIRS {
            solve_block::<L>(sys, state, cd, pairs, b, &mut emit);
        }
    }
    if block.n > 0 {
        solve_block::<L>(sys, state, cd, pairs, &mut block, &mut emit);
    }
}

/// Solves the `b.n` pairs of a block `L::LANES` at a time (a short last chunk padded with
/// copies of the block's last pair, never emitted), then updates and emits them in order.
#[inline(never)]
fn solve_block<L: Lane>(
    sys: &System,
    state: &State,
    cd: bool,
    pairs: &mut [PairEntry],
    b: &mut Block,
    emit: &mut impl FnMut(usize, u32, u32, PairForce),
) {
    let n = b.n;
    if cd {
        // The motion of the candidates (independent loads, so their misses overlap).
        for p in 0..n {
            let e = &pairs[b.idx[p]];
            let (i, j) = (e.i as usize, e.j as usize);
            let (v, w) = (&state.vel, &state.omega);
            let vj = sys.boxx.image_velocity(&v[j], b.image[p]);
            for (q, x) in [(VI, &v[i]), (WI, &w[i]), (VJ, &vj), (WJ, &w[j])] {
                (b.input[q][p], b.input[q + 1][p], b.input[q + 2][p]) = (x.x, x.y, x.z);
            }
        }
    }
    for col in b.input.iter_mut() {
        let last = col[n - 1];
        col[n..n + L::LANES].fill(last);
    }
    let one = L::splat(1.0);
    let k_e = L::splat(sys.model.k_e);
    let k_d = L::splat(sys.model.k_d);
    for base in (0..n).step_by(L::LANES) {
        let input = &b.input;
        let ld = |q: usize| L::read(&input[q][base..]);
        let ld3 = |q: usize| Vec3L::new(ld(q), ld(q + 1), ld(q + 2));
        let r = ld3(R);
        let a = SpheroidL { axis: ld3(UA), a2: ld(A2A), b2: ld(B2A) };
        let bb = SpheroidL { axis: ld3(UB), a2: ld(A2B), b2: ld(B2B) };
        let out = &mut b.output;
        let c = match kernel::contact_spheroids(&r, &a, &bb, k_e, ld(GUESS), true) {
            Ok(c) => c,
            Err(keep) => {
                keep.write(&mut out[LAMBDA][base..]);
                one.write(&mut out[REJECTED][base..]);
                continue;
            }
        };
        c.mu.write(&mut out[MU][base..]);
        c.lambda.write(&mut out[LAMBDA][base..]);
        c.energy.write(&mut out[ENERGY][base..]);
        L::select(c.rejected, one, L::splat(0.0)).write(&mut out[REJECTED][base..]);
        // As `pair_force`: every lane without `mu >= 1` is scattered (a NaN `mu` too).
        let scattered = !c.mu.ge(one) & !c.rejected;
        if !scattered.any() {
            continue;
        }
        let motion;
        let dissipation = if cd {
            motion = MotionL { v_i: ld3(VI), omega_i: ld3(WI), v_j: ld3(VJ), omega_j: ld3(WJ) };
            Some((&motion, k_d))
        } else {
            None
        };
        let t = kernel::pair_terms(&c, dissipation);
        let f_dis = t.f_dis.unwrap_or_else(Vec3L::zeros);
        for (q, v) in [(FI, &t.f_i), (TI, &t.tau_i), (TJ, &t.tau_j), (FA, &c.f_a), (FD, &f_dis)] {
            v.x.write(&mut out[q][base..]);
            v.y.write(&mut out[q + 1][base..]);
            v.z.write(&mut out[q + 2][base..]);
        }
    }
    let (input, out) = (&b.input, &b.output);
    let v3 =
        |c: &[[Real; SLOTS]], q: usize, p: usize| Vec3L::new(c[q][p], c[q + 1][p], c[q + 2][p]);
    for (p, &idx) in b.idx[..n].iter().enumerate() {
        let e = &mut pairs[idx];
        e.lambda = out[LAMBDA][p];
        if out[REJECTED][p] != 0.0 {
            e.mu = Real::INFINITY;
            continue;
        }
        let mu = out[MU][p];
        e.mu = mu;
        // As `pair_force`: `mu >= 1` is no contact (a NaN `mu` is scattered).
        if mu >= 1.0 {
            continue;
        }
        emit(
            idx,
            e.i,
            e.j,
            PairForce {
                f_i: v3(out, FI, p).to_vec3(),
                tau_i: v3(out, TI, p).to_vec3(),
                tau_j: v3(out, TJ, p).to_vec3(),
                r: v3(input, R, p).to_vec3(),
                f_el: v3(out, FA, p).to_vec3(),
                f_dis: if cd { v3(out, FD, p).to_vec3() } else { Vec3::zeros() },
                energy: out[ENERGY][p],
                mu,
            },
        );
    }
    b.n = 0;
}

/// The SIMD pair loop: [`lane_pairs`], scattered in pair order with the operations of
/// [`serial_pairs`]. `out` must be reset by the caller.
pub fn simd_pairs<L: Lane>(
    frames: &LaneFrames,
    sys: &System,
    state: &State,
    pairs: &mut [PairEntry],
    out: &mut ForceOutput,
) -> ForceTotals {
    let mut totals = BlockedTotals::default();
    lane_pairs::<L>(frames, sys, state, pairs, |k, ei, ej, p| {
        let (i, j) = (ei as usize, ej as usize);
        out.force[i] += p.f_i;
        out.force[j] -= p.f_i;
        out.torque[i] += p.tau_i;
        out.torque[j] += p.tau_j;
        out.contacts[i] += 1;
        out.contacts[j] += 1;
        totals.add(k, &p, ei, ej);
    });
    totals.finish()
}

/// The `simd` backend, generic over the lane type (`simd` is `SimdBackend<SimdLane>`).
#[derive(Clone, Debug, Default)]
pub struct SimdBackend<L = SimdLane> {
    spheroids: LaneFrames,
    ellipsoids: EllipsoidFrames,
    lane: core::marker::PhantomData<L>,
}

impl<L: Lane> SimdBackend<L> {
    /// A new SIMD backend.
    pub fn new() -> Self {
        SimdBackend {
            spheroids: LaneFrames::default(),
            ellipsoids: EllipsoidFrames::default(),
            lane: core::marker::PhantomData,
        }
    }
}

impl<L: Lane + Send> ForceBackend for SimdBackend<L> {
    fn name(&self) -> &'static str {
        "simd"
    }

    fn compute(
        &mut self,
        sys: &System,
        state: &State,
        list: &mut NeighborList,
        out: &mut ForceOutput,
    ) -> ForceTotals {
        out.reset(state.len());
        if sys.species.all_spheroids() {
            self.spheroids.prepare(&sys.species, state);
            simd_pairs::<L>(&self.spheroids, sys, state, list.pairs_mut(), out)
        } else {
            self.ellipsoids.prepare(&sys.species, state);
            serial_pairs(&self.ellipsoids, sys, state, list.pairs_mut(), out)
        }
    }
}

/// The `rayon-simd` backend: blocks of [`TOTALS_BLOCK`] entries on a rayon pool, each solved
/// by [`lane_pairs`] into a per-pair buffer and summed into its block's totals, then the
/// ordered per-particle gather of the rayon backend (each particle's contributions in
/// increasing pair index) and the block totals in block order.
/// Bit-identical to `simd`, hence to `serial`, for every thread count. Below
/// [`crate::rayon_backend::PARALLEL_MIN_PAIRS`] pairs it runs [`simd_pairs`] inline.
#[derive(Debug)]
pub struct RayonSimdBackend {
    rayon: crate::RayonBackend,
    spheroids: LaneFrames,
    results: Vec<Option<Gather>>,
    incidence: Incidence,
}

impl RayonSimdBackend {
    /// A backend on its own pool of `threads` threads (0: one per core).
    pub fn new(threads: usize) -> Self {
        RayonSimdBackend {
            rayon: crate::RayonBackend::new(threads),
            spheroids: LaneFrames::default(),
            results: Vec::new(),
            incidence: Incidence::default(),
        }
    }

    /// Threads in the pool.
    pub fn threads(&self) -> usize {
        self.rayon.threads()
    }
}

impl ForceBackend for RayonSimdBackend {
    fn name(&self) -> &'static str {
        "rayon-simd"
    }

    fn compute(
        &mut self,
        sys: &System,
        state: &State,
        list: &mut NeighborList,
        out: &mut ForceOutput,
    ) -> ForceTotals {
        if !sys.species.all_spheroids() {
            // Triaxial species: the rayon backend's general path.
            return self.rayon.compute(sys, state, list, out);
        }
        if list.pairs().len() < crate::rayon_backend::PARALLEL_MIN_PAIRS {
            out.reset(state.len());
            self.spheroids.prepare(&sys.species, state);
            return simd_pairs::<SimdLane>(&self.spheroids, sys, state, list.pairs_mut(), out);
        }
        self.incidence.update(list, state.len());
        let RayonSimdBackend { rayon, spheroids, results, incidence } = self;
        rayon.pool().install(|| {
            spheroids.par_prepare(&sys.species, state);
            let frames = &*spheroids;
            results.resize(list.pairs().len(), None);
            let blocks: Vec<ForceTotals> = list
                .pairs_mut()
                .par_chunks_mut(TOTALS_BLOCK)
                .zip(results.par_chunks_mut(TOTALS_BLOCK))
                .map(|(pairs, res)| {
                    // Every slot is written: the emitted pairs over the cleared block.
                    res.fill(None);
                    let mut t = ForceTotals::default();
                    lane_pairs::<SimdLane>(frames, sys, state, pairs, |idx, i, j, p| {
                        t.add(&p, i, j);
                        res[idx] = Some(Gather::from(&p));
                    });
                    t
                })
                .collect();
            ordered_gather(results, incidence, out);
            merge_blocks(&blocks)
        })
    }

    fn rebuild_list(
        &mut self,
        list: &mut NeighborList,
        state: &State,
        table: &SpeciesTable,
        boxx: &LeesEdwards,
    ) {
        self.rayon.rebuild_list(list, state, table, boxx);
    }

    fn split(&self, n: usize) -> usize {
        self.rayon.split(n)
    }

    fn run_tasks(&self, tasks: &mut [Task<'_>]) {
        self.rayon.run_tasks(tasks);
    }

    fn needs_rebuild(&self, list: &NeighborList, state: &State, boxx: &LeesEdwards) -> bool {
        self.rayon.needs_rebuild(list, state, boxx)
    }

    fn entry(&self, n: usize) -> Option<Arc<dyn Entry>> {
        self.rayon.entry(n)
    }
}
