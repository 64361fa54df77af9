//! The SIMD backends: the listed pairs go through the pair pipeline of the core
//! ([`spherojam_core::backend::Pipeline`]) on [`SimdLane`] vectors, the same code that is the scalar
//! kernel of the serial backend, then are scattered in pair order exactly as [`serial_pairs`]
//! does. Lane arithmetic is IEEE exact-rounded without fused multiply-add, in the same order as
//! the scalar kernel, so the results are bit-identical to the serial backend (the contract of
//! `tests/simd_agreement.rs`; the CLI's `auto` backend choice relies on it). Systems with
//! triaxial species fall back to the scalar general path.

use crate::rayon_backend::{Gather, PairResults, merge_blocks, ordered_gather, par_prepare};
use crate::segments::{SEGMENTS_PER_THREAD, Segments, SimdPass};
use rayon::prelude::*;
use spherojam_core::LeesEdwards;
use spherojam_core::SpeciesTable;
use spherojam_core::State;
use spherojam_core::Vec3;
use spherojam_core::backend::Executor;
use spherojam_core::backend::lane::Lane;
use spherojam_core::backend::{PairForce, Pipeline};
use spherojam_core::{
    ForceBackend, ForceOutput, ForceTotals, System, Totals,
    backend::{BlockedTotals, EllipsoidFrames, Frames, SpheroidFrames, TOTALS_BLOCK, serial_pairs},
};
use spherojam_core::{NeighborList, PairEntry};

/// The lane type of the `simd` and `rayon-simd` backends: `f64x8` where AVX-512F is compiled
/// in (one 512-bit vector), `f64x4` otherwise.
#[cfg(target_feature = "avx512f")]
pub type SimdLane = spherojam_core::backend::lane::f64x8;
/// The lane type of the `simd` and `rayon-simd` backends: `f64x8` where AVX-512F is compiled
/// in (one 512-bit vector), `f64x4` otherwise.
#[cfg(not(target_feature = "avx512f"))]
pub type SimdLane = spherojam_core::backend::lane::f64x4;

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

/// The SIMD pair loop: the [`Pipeline`] on lanes `L`, scattered in pair order with the
/// operations of [`serial_pairs`]. `out` must be reset by the caller.
pub fn simd_pairs<L: Lane>(
    pipeline: &mut Pipeline,
    frames: &SpheroidFrames,
    sys: &System,
    state: &State,
    pairs: &mut [PairEntry],
    out: &mut ForceOutput,
    which: Totals,
) -> ForceTotals {
    let mut totals = BlockedTotals::new(which);
    let t = &mut totals;
    // One length for the three, so that an index checked against one is checked for all.
    let n = out.force.len();
    let (force, torque, contacts) =
        (&mut out.force[..], &mut out.torque[..n], &mut out.contacts[..n]);
    // One pipeline per `which`, so that the guard's reads only what it sums.
    let (f, pl) = (&frames.0, pipeline);
    match which {
        Totals::All => pl.run::<L>(f, sys, state, pairs, |k, i, j, p| {
            scatter((force, torque, contacts), t, k, i, j, p, Totals::All);
        }),
        Totals::Guard => pl.run::<L>(f, sys, state, pairs, |k, i, j, p| {
            scatter((force, torque, contacts), t, k, i, j, p, Totals::Guard);
        }),
    }
    totals.finish()
}

/// The serial scatter of one pair (the operations of [`serial_pairs`]) and its totals.
#[inline(always)]
fn scatter(
    (force, torque, contacts): (&mut [Vec3], &mut [Vec3], &mut [u32]),
    totals: &mut BlockedTotals,
    k: usize,
    ei: u32,
    ej: u32,
    p: &PairForce,
    which: Totals,
) {
    let (i, j) = (ei as usize, ej as usize);
    force[i] += p.f_i;
    force[j] -= p.f_i;
    torque[i] += p.tau_i;
    torque[j] += p.tau_j;
    contacts[i] += 1;
    contacts[j] += 1;
    totals.add_summing(k, p, ei, ej, which);
}

/// The `simd` backend, generic over the lane type (`simd` is `SimdBackend<SimdLane>`).
#[derive(Clone, Debug, Default)]
pub struct SimdBackend<L = SimdLane> {
    spheroids: SpheroidFrames,
    ellipsoids: EllipsoidFrames,
    pipeline: Pipeline,
    lane: core::marker::PhantomData<L>,
}

impl<L: Lane> SimdBackend<L> {
    /// A new SIMD backend.
    pub fn new() -> Self {
        SimdBackend {
            spheroids: SpheroidFrames::default(),
            ellipsoids: EllipsoidFrames::default(),
            pipeline: Pipeline::default(),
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
        which: Totals,
    ) -> ForceTotals {
        out.reset(state.len());
        let pairs = list.pairs_mut();
        if sys.species.all_spheroids() {
            self.spheroids.prepare(&sys.species, state);
            simd_pairs::<L>(&mut self.pipeline, &self.spheroids, sys, state, pairs, out, which)
        } else {
            self.ellipsoids.prepare(&sys.species, state);
            serial_pairs(&self.ellipsoids, sys, state, pairs, out, which)
        }
    }
}

thread_local! {
    /// The pipeline scratch of each pool thread (allocated once per thread, not per job).
    static PIPELINE: core::cell::RefCell<Pipeline> = core::cell::RefCell::new(Pipeline::default());
}

/// The `rayon-simd` backend: blocks of [`TOTALS_BLOCK`] entries on a rayon pool, each run
/// through the [`Pipeline`] into a per-pair buffer and summed into its block's totals, then the
/// ordered per-particle gather of the rayon backend (each particle's contributions in
/// increasing pair index) and the block totals in block order; evaluations that sum only the
/// overlap guard take the segmented scatter (module `segments`) instead.
/// Bit-identical to `simd`, hence to `serial`, for every thread count. Below
/// [`crate::rayon_backend::PARALLEL_MIN_PAIRS`] pairs, or on a one-thread pool, it runs
/// [`simd_pairs`] inline.
#[derive(Debug)]
pub struct RayonSimdBackend {
    rayon: crate::RayonBackend,
    spheroids: SpheroidFrames,
    pipeline: Pipeline,
    gather: PairResults,
    segments: Segments,
}

impl RayonSimdBackend {
    /// A backend on its own pool of `threads` threads (0: one per core).
    pub fn new(threads: usize) -> Self {
        RayonSimdBackend {
            rayon: crate::RayonBackend::new(threads),
            spheroids: SpheroidFrames::default(),
            pipeline: Pipeline::default(),
            gather: PairResults::default(),
            segments: Segments::default(),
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
        which: Totals,
    ) -> ForceTotals {
        if !sys.species.all_spheroids() {
            // Triaxial species: the rayon backend's general path.
            return self.rayon.compute(sys, state, list, out, which);
        }
        if !self.rayon.parallel_pairs(list.pairs().len()) {
            out.reset(state.len());
            self.spheroids.prepare(&sys.species, state);
            let pairs = list.pairs_mut();
            let p = &mut self.pipeline;
            return simd_pairs::<SimdLane>(p, &self.spheroids, sys, state, pairs, out, which);
        }
        if which == Totals::Guard {
            // Steps off the sampling schedule: the segmented scatter.
            self.segments.update(list, state.len(), SEGMENTS_PER_THREAD * self.threads());
            if self.segments.usable() {
                let RayonSimdBackend { rayon, spheroids, segments, gather, .. } = self;
                return rayon.pool().install(|| {
                    par_prepare(spheroids, &sys.species, state);
                    let pass = SimdPass { pipeline: &PIPELINE, frames: &spheroids.0, sys, state };
                    segments.scatter(&pass, state.len(), list, &mut gather.results, out)
                });
            }
        }
        self.gather.incidence.update(list, state.len());
        let RayonSimdBackend { rayon, spheroids, gather, .. } = self;
        let PairResults { results, incidence, blocks } = gather;
        rayon.pool().install(|| {
            par_prepare(spheroids, &sys.species, state);
            let frames = &spheroids.0[..];
            results.resize(list.pairs().len(), None);
            list.pairs_mut()
                .par_chunks_mut(TOTALS_BLOCK)
                .zip(results.par_chunks_mut(TOTALS_BLOCK))
                .map(|(pairs, res)| {
                    // Every slot is written: the emitted pairs over the cleared block.
                    res.fill(None);
                    let mut t = ForceTotals::default();
                    PIPELINE.with_borrow_mut(|pipeline| {
                        pipeline.run::<SimdLane>(frames, sys, state, pairs, |idx, i, j, p| {
                            t.add(p, i, j, which);
                            res[idx] = Some(Gather::from(p));
                        })
                    });
                    t
                })
                .collect_into_vec(blocks);
            ordered_gather(results, incidence, out);
            merge_blocks(blocks)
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

    fn executor(&self) -> &dyn Executor {
        self.rayon.executor()
    }
}
