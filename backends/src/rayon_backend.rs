//! The rayon backend: pair solves in parallel, in blocks of [`TOTALS_BLOCK`] list entries,
//! into a buffer and each block's partial totals; then a parallel per-particle gather that
//! adds each particle's contributions in increasing pair index, and the block totals in block
//! order (on the steps that sum only the overlap guard, the segmented scatter of
//! `segments.rs` instead). Every floating-point sum is taken in the same order as the serial
//! backend, so the results are bit-identical to it for every thread count. Neighbour-list
//! builds split the per-particle searches over threads and concatenate them in particle order
//! (the same list).
//! Below [`PARALLEL_MIN_PAIRS`] pairs everything runs inline on the calling thread.

use crate::segments::{SEGMENTS_PER_THREAD, ScalarPass, Segments};
use rayon::prelude::*;
use spherojam_core::LeesEdwards;
use spherojam_core::SpeciesTable;
use spherojam_core::State;
use spherojam_core::backend::{Entry, Executor};
use spherojam_core::math::Vec3;
use spherojam_core::{
    ForceBackend, ForceOutput, ForceTotals, SerialBackend, System, Totals,
    backend::{EllipsoidFrames, Frames, PairForce, SpheroidFrames, TOTALS_BLOCK, pair_force},
};
use spherojam_core::{NeighborList, PairEntry};
use std::sync::Arc;

/// Below this many listed pairs, threads cost more than they save (N = 64 has about 400).
pub const PARALLEL_MIN_PAIRS: usize = 4096;

/// Below this many particles the integrator's loops and the list builds run on the calling
/// thread (chosen by timing N = 1024 on 2 threads).
pub const PARALLEL_MIN_PARTICLES: usize = 512;

/// What the per-particle gather needs of an overlapping pair (the totals are summed in the
/// pair pass), 72 bytes instead of the 160 of a [`PairForce`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Gather {
    pub(crate) f_i: Vec3,
    pub(crate) tau_i: Vec3,
    pub(crate) tau_j: Vec3,
}

impl From<&PairForce> for Gather {
    #[inline]
    fn from(p: &PairForce) -> Self {
        Gather { f_i: p.f_i, tau_i: p.tau_i, tau_j: p.tau_j }
    }
}

/// Pair indices per particle, in increasing order; the top bit marks "particle is `j`".
#[derive(Clone, Debug, Default)]
pub(crate) struct Incidence {
    start: Vec<u32>,
    items: Vec<u32>,
    /// Scratch of [`Incidence::update`]: the fill pointers of `items`.
    fill: Vec<u32>,
    key: (u64, usize),
}

pub(crate) const SECOND: u32 = 1 << 31;

impl Incidence {
    pub(crate) fn update(&mut self, list: &NeighborList, n: usize) {
        let key = (list.builds(), list.pairs().len());
        if key == self.key && self.start.len() == n + 1 {
            return;
        }
        self.key = key;
        self.start.clear();
        self.start.resize(n + 1, 0);
        for e in list.pairs() {
            self.start[e.i as usize + 1] += 1;
            self.start[e.j as usize + 1] += 1;
        }
        for i in 0..n {
            self.start[i + 1] += self.start[i];
        }
        let fill = &mut self.fill;
        fill.clone_from(&self.start);
        self.items.clear();
        self.items.resize(2 * list.pairs().len(), 0);
        for (k, e) in list.pairs().iter().enumerate() {
            self.items[fill[e.i as usize] as usize] = k as u32;
            fill[e.i as usize] += 1;
            self.items[fill[e.j as usize] as usize] = k as u32 | SECOND;
            fill[e.j as usize] += 1;
        }
    }
}

/// A rayon pool as the [`Entry`] of the steps.
#[derive(Debug)]
pub(crate) struct Pool(rayon::ThreadPool);

impl Entry for Pool {
    fn run(&self, f: &mut (dyn FnMut() + Send)) {
        self.0.install(f)
    }
}

/// The [`Executor`] of a rayon pool: per-particle loops over at least
/// [`PARALLEL_MIN_PARTICLES`] particles split into four chunks per thread, and their steps run
/// on the pool; smaller systems, and a one-thread pool, on the calling thread.
#[derive(Debug)]
pub struct RayonExecutor {
    pool: Arc<Pool>,
}

impl RayonExecutor {
    /// An executor on a pool of `threads` threads (0: one per core).
    pub fn new(threads: usize) -> Self {
        let pool =
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
        RayonExecutor { pool: Arc::new(Pool(pool)) }
    }

    /// Threads in the pool.
    pub fn threads(&self) -> usize {
        self.pool.0.current_num_threads()
    }

    /// Whether loops over `n` particles go parallel: from [`PARALLEL_MIN_PARTICLES`], and only
    /// with more than one thread (a one-thread pool runs the serial code on the calling thread,
    /// with no hop to the pool and no per-pair buffer).
    pub(crate) fn parallel(&self, n: usize) -> bool {
        n >= PARALLEL_MIN_PARTICLES && self.threads() > 1
    }

    /// The pool.
    pub(crate) fn pool(&self) -> &rayon::ThreadPool {
        &self.pool.0
    }
}

impl Executor for RayonExecutor {
    fn split(&self, n: usize) -> usize {
        if self.parallel(n) { 4 * self.threads() } else { 1 }
    }

    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        // (`install` runs inline on a thread of this pool, where a step runs.)
        self.pool().install(|| rayon::join(a, b));
    }

    fn entry(&self, n: usize) -> Option<Arc<dyn Entry>> {
        self.parallel(n).then(|| self.pool.clone() as Arc<dyn Entry>)
    }
}

/// The rayon backend.
#[derive(Debug)]
pub struct RayonBackend {
    exec: RayonExecutor,
    /// The small-system path (and the reference this backend reproduces).
    serial: SerialBackend,
    spheroids: SpheroidFrames,
    ellipsoids: EllipsoidFrames,
    gather: PairResults,
    segments: Segments,
    /// Per chunk of a parallel list build: the search's scratch and the chunk's pairs, kept
    /// between builds (about one more copy of the list).
    parts: Vec<(Vec<u32>, Vec<PairEntry>)>,
}

impl RayonBackend {
    /// A backend on its own pool of `threads` threads (0: one per core).
    pub fn new(threads: usize) -> Self {
        RayonBackend {
            exec: RayonExecutor::new(threads),
            serial: SerialBackend::new(),
            spheroids: SpheroidFrames::default(),
            ellipsoids: EllipsoidFrames::default(),
            gather: PairResults::default(),
            segments: Segments::default(),
            parts: Vec::new(),
        }
    }

    /// Threads in the pool.
    pub fn threads(&self) -> usize {
        self.exec.threads()
    }

    /// Whether loops over `n` particles go parallel ([`RayonExecutor::parallel`]).
    pub(crate) fn parallel(&self, n: usize) -> bool {
        self.exec.parallel(n)
    }

    /// Whether a pass over `pairs` listed pairs goes parallel (see [`RayonBackend::parallel`]).
    pub(crate) fn parallel_pairs(&self, pairs: usize) -> bool {
        pairs >= PARALLEL_MIN_PAIRS && self.threads() > 1
    }

    /// The pool (shared with the `rayon-simd` backend).
    pub(crate) fn pool(&self) -> &rayon::ThreadPool {
        self.exec.pool()
    }
}

/// The per-pair results of a parallel pass, the incidence that gathers them per particle and
/// the blocks' totals.
#[derive(Debug, Default)]
pub(crate) struct PairResults {
    pub(crate) results: Vec<Option<Gather>>,
    pub(crate) incidence: Incidence,
    pub(crate) blocks: Vec<ForceTotals>,
}

fn parallel_pairs<F: Frames + Sync>(
    frames: &F,
    sys: &System,
    state: &State,
    pairs: &mut [PairEntry],
    gather: &mut PairResults,
    out: &mut ForceOutput,
    which: Totals,
) -> ForceTotals {
    let PairResults { results, incidence: inc, blocks } = gather;
    // Every slot is overwritten below, so the buffer is not cleared.
    results.resize(pairs.len(), None);
    pairs
        .par_chunks_mut(TOTALS_BLOCK)
        .zip(results.par_chunks_mut(TOTALS_BLOCK))
        .map(|(es, rs)| {
            let mut t = ForceTotals::default();
            for (e, r) in es.iter_mut().zip(rs) {
                *r = pair_force(frames, sys, state, e).map(|p| {
                    t.add(&p, e.i, e.j, which);
                    Gather::from(&p)
                });
            }
            t
        })
        .collect_into_vec(blocks);
    ordered_gather(results, inc, out);
    merge_blocks(blocks)
}

/// [`Frames::prepare`] on the current rayon pool.
pub(crate) fn par_prepare<F: Frames>(frames: &mut F, table: &SpeciesTable, state: &State) {
    let out = frames.frames_mut();
    out.clear();
    out.par_extend(state.quat.par_iter().zip(&state.species).map(|(q, &s)| F::frame(table, q, s)));
}

/// The totals of consecutive blocks of [`TOTALS_BLOCK`] pairs, in block order (the serial
/// backends' [`spherojam_core::backend::BlockedTotals`]).
pub(crate) fn merge_blocks(blocks: &[ForceTotals]) -> ForceTotals {
    let mut totals = ForceTotals::default();
    for b in blocks {
        totals.merge(b);
    }
    totals
}

/// The parallel per-particle gather of per-pair results (each particle's contributions in
/// increasing pair index, the serial scatter's operations and order, from zero). Writes every
/// entry of `out`, so `out` need not be zeroed first. Runs on the current rayon pool.
pub(crate) fn ordered_gather(results: &[Option<Gather>], inc: &Incidence, out: &mut ForceOutput) {
    out.resize(inc.start.len() - 1);
    out.force
        .par_iter_mut()
        .zip(out.torque.par_iter_mut())
        .zip(out.contacts.par_iter_mut())
        .enumerate()
        .with_min_len(64)
        .for_each(|(p, ((f_out, t_out), c_out))| {
            let items = &inc.items[inc.start[p] as usize..inc.start[p + 1] as usize];
            (*f_out, *t_out, *c_out) = ordered_sum(items, |k| results[k].as_ref());
        });
}

/// One particle's force, torque and contact count from its `items` (pair indices in increasing
/// order, [`SECOND`] set where it is the pair's `j`) and `result(k)`, pair `k`'s result if it
/// was emitted: the serial scatter's operations in its order, from zero.
#[inline]
pub(crate) fn ordered_sum<'a>(
    items: &[u32],
    result: impl Fn(usize) -> Option<&'a Gather>,
) -> (Vec3, Vec3, u32) {
    let (mut f, mut t, mut c) = (Vec3::zeros(), Vec3::zeros(), 0);
    for &item in items {
        if let Some(pf) = result((item & !SECOND) as usize) {
            if item & SECOND == 0 {
                f += pf.f_i;
                t += pf.tau_i;
            } else {
                f -= pf.f_i;
                t += pf.tau_j;
            }
            c += 1;
        }
    }
    (f, t, c)
}

impl ForceBackend for RayonBackend {
    fn name(&self) -> &'static str {
        "rayon"
    }

    fn compute(
        &mut self,
        sys: &System,
        state: &State,
        list: &mut NeighborList,
        out: &mut ForceOutput,
        which: Totals,
    ) -> ForceTotals {
        if !self.parallel_pairs(list.pairs().len()) {
            return self.serial.compute(sys, state, list, out, which);
        }
        let spheroids = sys.species.all_spheroids();
        if which == Totals::Guard {
            // Steps off the sampling schedule: the segmented scatter.
            self.segments.update(list, state.len(), SEGMENTS_PER_THREAD * self.threads());
            if self.segments.usable() {
                let RayonBackend { exec, spheroids: sf, ellipsoids: ef, segments, gather, .. } =
                    self;
                let (n, res) = (state.len(), &mut gather.results);
                return exec.pool().install(|| {
                    if spheroids {
                        par_prepare(sf, &sys.species, state);
                        let pass = ScalarPass { frames: &*sf, sys, state };
                        segments.scatter(&pass, n, list, res, out)
                    } else {
                        par_prepare(ef, &sys.species, state);
                        let pass = ScalarPass { frames: &*ef, sys, state };
                        segments.scatter(&pass, n, list, res, out)
                    }
                });
            }
        }
        self.gather.incidence.update(list, state.len());
        let RayonBackend { exec, spheroids: sf, ellipsoids: ef, gather, .. } = self;
        exec.pool().install(|| {
            if spheroids {
                par_prepare(sf, &sys.species, state);
                parallel_pairs(&*sf, sys, state, list.pairs_mut(), gather, out, which)
            } else {
                par_prepare(ef, &sys.species, state);
                parallel_pairs(&*ef, sys, state, list.pairs_mut(), gather, out, which)
            }
        })
    }

    fn executor(&self) -> &dyn Executor {
        &self.exec
    }

    fn rebuild_list(
        &mut self,
        list: &mut NeighborList,
        state: &State,
        table: &SpeciesTable,
        boxx: &LeesEdwards,
    ) {
        let n = state.len();
        if !self.parallel(n) {
            list.build(state, table, boxx);
            return;
        }
        let grid = list.grid(state, table, boxx);
        const CHUNK: usize = 256;
        let chunks = n.div_ceil(CHUNK);
        if self.parts.len() < chunks {
            self.parts.resize_with(chunks, || (Vec::new(), Vec::with_capacity(CHUNK * 8)));
        }
        let parts = &mut self.parts[..chunks];
        self.exec.pool().install(|| {
            parts.par_iter_mut().enumerate().for_each(|(c, (scratch, out))| {
                out.clear();
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    grid.partners(i, state, boxx, scratch, out);
                }
            })
        });
        let mut pairs = list.spare();
        parts.iter().for_each(|(_, out)| pairs.extend_from_slice(out));
        list.recycle(grid);
        list.finish(pairs, state, boxx);
    }
}
