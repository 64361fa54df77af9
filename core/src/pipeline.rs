//! The pair pipeline of the spheroid path, written once over a [`Lane`]: with `L = f64` it
//! handles one pair at a time, with a SIMD lane type `L::LANES` pairs at once. Every lane runs
//! the operations of [`crate::force::pair_force`] on its own pair, so each pair gets the bits of
//! the serial backend whatever its neighbours in a vector (the contract of
//! `tests/simd_agreement.rs`). The stages, over the listed pairs in list order:
//!
//! 1. **prefilter** in lanes: the minimum-image separation and the bounding-sphere test
//!    ([`kernel::bounding_spheres_apart`]); pairs whose bounding spheres are apart are settled
//!    (`mu = inf`, `lambda` kept), the others are appended to a block of candidates;
//! 2. per full block, **gather** the candidates' bodies and warm starts into columns, so that
//!    their cache misses overlap (and, for contact dissipation, after stage 3 the velocities of
//!    the contacts only);
//! 3. **solve** `lambda`, `G^-1 r` and `mu` on full vectors of candidates (the operations of
//!    [`kernel::solve_candidates`], one evaluation for a certified warm start) in passes over
//!    the block, so that the out-of-order core overlaps independent vectors: invariants and
//!    start, the first evaluation, then `G^-1 r` and `mu`, or a vector's whole solve again
//!    when a lane of it needs more evaluations; then update each entry's `lambda` and `mu`
//!    and **pack** the contacts (`mu < 1`, or NaN, as `pair_force`) to the front of the
//!    columns, without a branch;
//! 4. **assemble** levers, energy, elastic and dissipative forces and torques on full vectors
//!    of contacts only;
//! 5. **emit** each contact in list order.
//!
//! The scratch columns live in a [`Pipeline`] that the caller keeps, so a step allocates
//! nothing.

use crate::contact::SpheroidFrame;
use crate::contact::kernel::{self, Invariants, Maximum, MotionL, SpheroidL};
use crate::contact::lane::{Lane, LaneMask, MAX_LANES, Vec3L};
use crate::force::{Dissipation, PairForce, System};
use crate::math::{Real, Vec3};
use crate::neighbor::PairEntry;
use crate::state::State;
use alloc::boxed::Box;

/// Candidate pairs per block.
const BLOCK: usize = 64;
/// Column length, with room for the padding of a last short vector.
const SLOTS: usize = BLOCK + MAX_LANES;

// Candidate columns: separation, body A (axis, a^2, b^2), body B, warm start, the motion for
// contact dissipation (v_i, omega_i, image v_j, omega_j; gathered for the packed contacts only),
// then the solve: G^-1 r, lambda, mu (infinity when rejected), and whether the first
// evaluation rejected (1 or 0; read by the third pass).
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
const Y: usize = 26;
const LAMBDA: usize = 29;
const MU: usize = 30;
const REJECTED: usize = 31;
const COLUMNS: usize = 32;
// Scratch of the solve's passes, in columns that are free until later: the invariants (in the
// motion's columns), the start (in `mu`'s) and the evaluations of the first pass (in `y`'s).
const INV: usize = VI;
const X0: usize = MU;
const EVALUATIONS: usize = Y;
const _: () = assert!(INV + Invariants::<Real>::LEN <= Y && BLOCK <= 64);

// Contact columns (packed): f_i, tau_i, tau_j, the elastic force f_A, the dissipative force,
// energy, the separation (copied for the emission: read through the slots, LLVM gathered it).
const FI: usize = 0;
const TI: usize = 3;
const TJ: usize = 6;
const FA: usize = 9;
const FD: usize = 12;
const ENERGY: usize = 15;
const RC: usize = 16;
const OUTPUTS: usize = 19;

#[derive(Clone, Debug)]
struct Columns {
    stats: Option<PipelineStats>,
    /// The clock of the stage times (nanoseconds), when counting with one.
    clock: Option<fn() -> u64>,
    n: usize,
    idx: [usize; SLOTS],
    /// After the packing: the candidate slot of each contact.
    slot: [usize; SLOTS],
    /// The Lees-Edwards image `k` of each candidate's `j` (an integer as a float; converted
    /// for the contacts only).
    image: [Real; SLOTS],
    col: [[Real; SLOTS]; COLUMNS],
    out: [[Real; SLOTS]; OUTPUTS],
}

/// What the pipeline did, summed over the calls of [`Pipeline::run`] since counting was
/// switched on ([`Pipeline::count`]); the counters of `spherojam bench`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PipelineStats {
    /// Listed pairs that entered the prefilter.
    pub listed: u64,
    /// Prefilter survivors (bounding spheres not apart): the candidates of the solve.
    pub candidates: u64,
    /// Candidates in contact (`mu < 1`).
    pub contacts: u64,
    /// Evaluations of `g`, summed over candidates.
    pub evaluations: u64,
    /// Evaluations per vector of the solve (the most of its lanes), summed over vectors.
    pub vector_evaluations: u64,
    /// Vectors of candidates solved.
    pub solve_vectors: u64,
    /// Vectors of contacts assembled.
    pub assembly_vectors: u64,
    /// Lanes per vector.
    pub lanes: u64,
    /// Nanoseconds spent in each of [`STAGES`], when counting with a clock
    /// ([`Pipeline::count_with_clock`]; zero otherwise). The emission includes the caller's
    /// `emit` (a backend's scatter).
    pub nanos: [u64; 5],
}

/// The stages that [`PipelineStats::nanos`] times, in its order.
pub const STAGES: [&str; 5] = ["prefilter", "gather", "solve", "assembly", "emit"];

impl PipelineStats {
    /// Fraction of lane evaluations in the solve that did no work (lanes waiting for the
    /// slowest lane of their vector, and the padding of short vectors).
    pub fn idle_solve(&self) -> f64 {
        1.0 - self.evaluations as f64 / (self.lanes * self.vector_evaluations).max(1) as f64
    }
    /// Fraction of idle lanes in the assembly (the padding of the last vector of a block).
    pub fn idle_assembly(&self) -> f64 {
        1.0 - self.contacts as f64 / (self.lanes * self.assembly_vectors).max(1) as f64
    }
}

/// The scratch of the pair pipeline (about 31 KB), reused from call to call, and its counters.
#[derive(Clone, Debug)]
pub struct Pipeline(Box<Columns>);

impl Pipeline {
    /// Switches the counters on (they cost a few operations per vector) and resets them.
    pub fn count(&mut self) {
        self.0.stats = Some(PipelineStats::default());
        self.0.clock = None;
    }
    /// As [`Pipeline::count`], and times the stages with `clock` (a monotonic clock in
    /// nanoseconds; core has none of its own), read a few times per block of candidates.
    pub fn count_with_clock(&mut self, clock: fn() -> u64) {
        self.count();
        self.0.clock = Some(clock);
    }
    /// The counters (`None` unless switched on).
    pub fn stats(&self) -> Option<PipelineStats> {
        self.0.stats
    }
}

impl Default for Pipeline {
    fn default() -> Self {
        Pipeline(Box::new(Columns {
            stats: None,
            clock: None,
            n: 0,
            idx: [0; SLOTS],
            slot: [0; SLOTS],
            image: [0.0; SLOTS],
            col: [[0.0; SLOTS]; COLUMNS],
            out: [[0.0; SLOTS]; OUTPUTS],
        }))
    }
}

impl Columns {
    #[inline(always)]
    fn put3(&mut self, q: usize, p: usize, v: &Vec3) {
        (self.col[q][p], self.col[q + 1][p], self.col[q + 2][p]) = (v.x, v.y, v.z);
    }
    #[inline(always)]
    fn get3(c: &[[Real; SLOTS]], q: usize, p: usize) -> Vec3 {
        Vec3::new(c[q][p], c[q + 1][p], c[q + 2][p])
    }
    /// The clock's time, when timing.
    #[inline(always)]
    fn now(&self) -> u64 {
        self.clock.map_or(0, |c| c())
    }
    /// Adds the time since `*t` to stage `k` and restarts `*t`, when timing.
    #[inline(always)]
    fn lap(&mut self, k: usize, t: &mut u64) {
        if let (Some(c), Some(st)) = (self.clock, &mut self.stats) {
            let now = c();
            st.nanos[k] += now - *t;
            *t = now;
        }
    }
}

impl Pipeline {
    /// Runs every entry of `pairs` through the stages of the module doc with lane type `L`,
    /// updating its `lambda` and `mu` as [`crate::force::pair_force`] does, and calls
    /// `emit(index, i, j, force)` for each entry that overlaps, in list order. `frames` are the
    /// particles' spheroid frames.
    pub fn run<L: Lane>(
        &mut self,
        frames: &[SpheroidFrame],
        sys: &System,
        state: &State,
        pairs: &mut [PairEntry],
        mut emit: impl FnMut(usize, u32, u32, &PairForce),
    ) {
        assert!(L::LANES <= MAX_LANES, "{} has too many lanes", L::NAME);
        let c = &mut *self.0;
        c.n = 0;
        let (start, inner) = (c.now(), c.stats.map_or(0, |s| s.nanos[1..].iter().sum::<u64>()));
        if let Some(st) = &mut c.stats {
            (st.listed, st.lanes) = (st.listed + pairs.len() as u64, L::LANES as u64);
        }
        // One length for both, so that an index checked against one is checked for the other.
        let pos = &state.pos[..frames.len()];
        let len = pairs.len();
        // The block's candidates so far (a local: `c.n` in memory would chain every entry's
        // compaction through a store and a load).
        let mut n = 0;
        let mut base = 0;
        while base < len {
            let m = (len - base).min(L::LANES);
            let chunk = &pairs[base..base + m];
            // A full vector needs no clamping of its lane index (nor a bounds check).
            let (r, image, apart) = if m == L::LANES {
                prefilter::<L>(|k| chunk[k], pos, frames, sys)
            } else {
                prefilter::<L>(|k| chunk[k.min(m - 1)], pos, frames, sys)
            };
            // The lanes stored once (an `extract` per lane stored the whole vector each time).
            let mut lane = [[0.0; MAX_LANES]; 4];
            for (v, out) in [image, r.x, r.y, r.z].into_iter().zip(&mut lane) {
                v.write(out);
            }
            // Branch-free compaction: every entry is written to the next free slot, which
            // only a survivor keeps; every `mu` is set to "apart" (the solve overwrites the
            // candidates'). A full vector's loop has no call in it, so it unrolls.
            let mut compact = |k: usize| {
                pairs[base + k].mu = Real::INFINITY;
                (c.idx[n], c.image[n]) = (base + k, lane[0][k]);
                (c.col[R][n], c.col[R + 1][n], c.col[R + 2][n]) =
                    (lane[1][k], lane[2][k], lane[3][k]);
                n += usize::from(!apart.test(k));
            };
            if m == L::LANES {
                (0..L::LANES).for_each(&mut compact);
            } else {
                (0..m).for_each(&mut compact);
            }
            if n >= BLOCK {
                c.solve_full::<L>(n, frames, sys, state, pairs, &mut emit);
                n -= BLOCK;
            }
            base += L::LANES;
        }
        if n > 0 {
            c.n = n;
            c.solve::<L>(frames, sys, state, pairs, &mut emit);
        }
        // The prefilter's time: the call's, less the later stages' during it.
        if let (Some(clock), Some(st)) = (c.clock, &mut c.stats) {
            let later = st.nanos[1..].iter().sum::<u64>() - inner;
            st.nanos[0] += (clock() - start).saturating_sub(later);
        }
    }
}

/// Column `q` of `col` at the candidates' `slots`, in lanes.
#[inline(always)]
fn at_slots<L: Lane>(col: &[[Real; SLOTS]], q: usize, slots: &[usize; MAX_LANES]) -> L {
    let c = &col[q];
    L::from_fn(|k| c[slots[k]])
}

/// Columns `q..q + 3` of `col` at the candidates' `slots`, in lanes.
#[inline(always)]
fn at_slots3<L: Lane>(col: &[[Real; SLOTS]], q: usize, slots: &[usize; MAX_LANES]) -> Vec3L<L> {
    Vec3L::new(at_slots(col, q, slots), at_slots(col, q + 1, slots), at_slots(col, q + 2, slots))
}

/// Stage 1 for the vector of entries `at(0..L::LANES)`: the minimum-image separations, the
/// images of `j` and which pairs' bounding spheres are apart.
#[inline(always)]
fn prefilter<L: Lane>(
    at: impl Fn(usize) -> PairEntry,
    pos: &[Vec3],
    frames: &[SpheroidFrame],
    sys: &System,
) -> (Vec3L<L>, L, L::Mask) {
    let d = Vec3L::<L>::from_fn(|k| {
        let e = at(k);
        pos[e.j as usize] - pos[e.i as usize]
    });
    let (r, image) = sys.boxx.minimum_image_lanes(&d);
    // The squared bounding radii, `max(a^2, b^2)` in lanes (`Lane::max` is `f64::max`).
    let bound = |body: fn(&PairEntry) -> u32| {
        let frame = |k: usize| &frames[body(&at(k)) as usize];
        L::from_fn(|k| frame(k).a2).max(L::from_fn(|k| frame(k).b2))
    };
    let apart = kernel::bounding_spheres_apart(&r, bound(|e| e.i), bound(|e| e.j));
    (r, image, apart)
}

impl Columns {
    /// Stages 2 to 5 for the first [`BLOCK`] of `n` candidates (`BLOCK <= n < SLOTS`), then
    /// the rest (fewer than a vector) moved to the front: the blocks are those of a solve
    /// called at the [`BLOCK`]th candidate, so the bits are too.
    fn solve_full<L: Lane>(
        &mut self,
        n: usize,
        frames: &[SpheroidFrame],
        sys: &System,
        state: &State,
        pairs: &mut [PairEntry],
        emit: &mut impl FnMut(usize, u32, u32, &PairForce),
    ) {
        // The rest, kept through the solve (which pads the block's columns past its end).
        let rest = n - BLOCK;
        let mut kept = [(0, 0.0, [0.0; 3]); MAX_LANES];
        for (q, k) in kept[..rest].iter_mut().enumerate() {
            let p = BLOCK + q;
            *k = (
                self.idx[p],
                self.image[p],
                [self.col[R][p], self.col[R + 1][p], self.col[R + 2][p]],
            );
        }
        self.n = BLOCK;
        self.solve::<L>(frames, sys, state, pairs, emit);
        for (p, &(idx, image, r)) in kept[..rest].iter().enumerate() {
            (self.idx[p], self.image[p]) = (idx, image);
            (self.col[R][p], self.col[R + 1][p], self.col[R + 2][p]) = (r[0], r[1], r[2]);
        }
    }

    /// Stages 2 to 5 for the `n` candidates of the block.
    #[inline(never)]
    fn solve<L: Lane>(
        &mut self,
        frames: &[SpheroidFrame],
        sys: &System,
        state: &State,
        pairs: &mut [PairEntry],
        emit: &mut impl FnMut(usize, u32, u32, &PairForce),
    ) {
        let n = self.n;
        // (`p < n <= BLOCK` below then needs no bounds check against the columns.)
        assert!(0 < n && n <= BLOCK);
        let model = &sys.model;
        let cd = model.dissipation == Dissipation::Contact && model.k_d != 0.0;
        let mut t = self.now();
        // Stage 2: gather.
        for p in 0..n {
            let e = &pairs[self.idx[p]];
            let (i, j) = (e.i as usize, e.j as usize);
            let (fi, fj) = (&frames[i], &frames[j]);
            self.put3(UA, p, &fi.axis);
            self.put3(UB, p, &fj.axis);
            (self.col[A2A][p], self.col[B2A][p]) = (fi.a2, fi.b2);
            (self.col[A2B][p], self.col[B2B][p]) = (fj.a2, fj.b2);
            self.col[GUESS][p] = e.lambda;
        }
        for col in self.col[..VI].iter_mut() {
            let last = col[n - 1];
            col[n..n + L::LANES].fill(last);
        }
        self.lap(1, &mut t);
        // Stage 3: solve and pack. One vector's solve is a chain of a few hundred dependent
        // operations, so it runs in three passes over the block's vectors, whose independent
        // vectors overlap in the out-of-order core: (a) the invariants and the start, (b) the
        // first evaluation, which ends every lane of a vector with a certified warm start or a
        // rejection, (c) `G^-1 r` and `mu`, or for a vector with a lane that goes on, its whole
        // solve (`solve_candidates`, the operations of (a) and (b) again, so the same bits).
        let one = L::splat(1.0);
        let none = L::Mask::from_bool(false);
        for base in (0..n).step_by(L::LANES) {
            let col = &mut self.col;
            let ld = |q: usize| L::read(&col[q][base..]);
            let ld3 = |q: usize| Vec3L::new(ld(q), ld(q + 1), ld(q + 2));
            let a = SpheroidL { axis: ld3(UA), a2: ld(A2A), b2: ld(B2A) };
            let b = SpheroidL { axis: ld3(UB), a2: ld(A2B), b2: ld(B2B) };
            let inv = Invariants::new(&ld3(R), &a, &b);
            let x0 = inv.start(&a, &b, ld(GUESS));
            let lanes = inv.to_lanes();
            for q in 0..Invariants::<L>::LEN {
                lanes[q].write(&mut col[INV + q][base..]);
            }
            x0.write(&mut col[X0][base..]);
        }
        // (The lanes written out: `array::from_fn` here was a call and a copy through memory.)
        let invariants = |col: &[[Real; SLOTS]], base: usize| {
            let ld = |q: usize| L::read(&col[INV + q][base..]);
            Invariants::from_lanes([
                ld(0),
                ld(1),
                ld(2),
                ld(3),
                ld(4),
                ld(5),
                ld(6),
                ld(7),
                ld(8),
                ld(9),
                ld(10),
                ld(11),
            ])
        };
        // Bit `v`: vector `v` needs its whole solve.
        let mut unfinished = 0u64;
        for (v, base) in (0..n).step_by(L::LANES).enumerate() {
            let inv = invariants(&self.col, base);
            let col = &mut self.col;
            match kernel::maximise_first(&inv, L::read(&col[X0][base..]), true) {
                Some(m) => {
                    m.lambda.write(&mut col[LAMBDA][base..]);
                    m.evaluations.write(&mut col[EVALUATIONS][base..]);
                    L::select(m.rejected, one, L::splat(0.0)).write(&mut col[REJECTED][base..]);
                }
                None => unfinished |= 1 << v,
            }
        }
        for (v, base) in (0..n).step_by(L::LANES).enumerate() {
            let col = &mut self.col;
            let ld = |q: usize| L::read(&col[q][base..]);
            let ld3 = |q: usize| Vec3L::new(ld(q), ld(q + 1), ld(q + 2));
            let r = ld3(R);
            let solved = if unfinished & (1 << v) != 0 {
                let a = SpheroidL { axis: ld3(UA), a2: ld(A2A), b2: ld(B2A) };
                let b = SpheroidL { axis: ld3(UB), a2: ld(A2B), b2: ld(B2B) };
                kernel::solve_candidates(&r, &a, &b, ld(GUESS), none, true)
            } else {
                let rejected = ld(REJECTED).ne(L::splat(0.0));
                let m = Maximum { lambda: ld(LAMBDA), evaluations: ld(EVALUATIONS), rejected };
                let inv = invariants(col, base);
                kernel::conclude(&inv, &r, &ld3(UA), &ld3(UB), ld(GUESS), none, &m)
            };
            if let Some(st) = &mut self.stats {
                let e = solved.as_ref().map_or_else(|x| x.evaluations, |s| s.iterations);
                let lane = |k: usize| e.extract(k) as u64;
                st.evaluations += (0..L::LANES.min(n - base)).map(lane).sum::<u64>();
                st.vector_evaluations += (0..L::LANES).map(lane).max().unwrap_or(0);
                st.solve_vectors += 1;
            }
            match solved {
                // A rejected lane's `mu` is "apart" (infinity), as `pair_force` stores it.
                Err(rejected) => {
                    rejected.lambda.write(&mut col[LAMBDA][base..]);
                    L::splat(Real::INFINITY).write(&mut col[MU][base..]);
                }
                Ok(s) => {
                    let mu = kernel::rescaling_factor(&r, s.lambda, &s.y);
                    s.lambda.write(&mut col[LAMBDA][base..]);
                    L::select(s.rejected, L::splat(Real::INFINITY), mu).write(&mut col[MU][base..]);
                    s.y.x.write(&mut col[Y][base..]);
                    s.y.y.write(&mut col[Y + 1][base..]);
                    s.y.z.write(&mut col[Y + 2][base..]);
                }
            }
        }
        // Pack the contacts, in order and without a branch: every candidate's slot `p` (and
        // list index, image) is written to the next free place `nc <= p` (never over a later
        // candidate), which only a contact keeps. The assembly gathers the columns through
        // the slots.
        let mut nc = 0;
        for p in 0..n {
            let e = &mut pairs[self.idx[p]];
            (e.lambda, e.mu) = (self.col[LAMBDA][p], self.col[MU][p]);
            (self.idx[nc], self.image[nc], self.slot[nc]) = (self.idx[p], self.image[p], p);
            // As `pair_force`: `mu >= 1` (a rejected pair's infinity) is no contact; a NaN
            // `mu` is emitted.
            nc += usize::from(e.mu < 1.0 || e.mu.is_nan());
        }
        if let Some(st) = &mut self.stats {
            st.candidates += n as u64;
            st.contacts += nc as u64;
            st.assembly_vectors += nc.div_ceil(L::LANES) as u64;
        }
        self.lap(2, &mut t);
        if nc == 0 {
            self.n = 0;
            return;
        }
        if cd {
            // The motion of the contacts only (stage 2's time).
            let (v, w) = (&state.vel, &state.omega[..state.vel.len()]);
            for c in 0..nc {
                let e = &pairs[self.idx[c]];
                let (i, j) = (e.i as usize, e.j as usize);
                self.put3(VI, c, &v[i]);
                self.put3(WI, c, &w[i]);
                self.put3(VJ, c, &sys.boxx.image_velocity(&v[j], self.image[c] as i32));
                self.put3(WJ, c, &w[j]);
            }
            self.lap(1, &mut t);
        }
        let last = self.slot[nc - 1];
        self.slot[nc..nc + L::LANES].fill(last);
        for col in self.col[VI..WJ + 3].iter_mut() {
            let last = col[nc - 1];
            col[nc..nc + L::LANES].fill(last);
        }
        // Stage 4: assemble the contacts, `L::LANES` at a time (a short last vector repeats
        // the last contact).
        let k_e = L::splat(model.k_e);
        let k_d = L::splat(model.k_d);
        for base in (0..nc).step_by(L::LANES) {
            let col = &self.col;
            // The candidates' columns through their slots (`< n <= BLOCK`); the motion's.
            // (`base + MAX_LANES <= SLOTS`: one contiguous load, where clamping the index
            // made LLVM gather.)
            let slot = &self.slot[base..base + MAX_LANES];
            let slots: [usize; MAX_LANES] = core::array::from_fn(|k| slot[k].min(BLOCK - 1));
            // (The gathers themselves are `#[inline(always)]` functions: LLVM left a gathering
            // closure out of line.)
            let ld = |q: usize| at_slots::<L>(col, q, &slots);
            let ld3 = |q: usize| at_slots3::<L>(col, q, &slots);
            let (r, y, lambda) = (ld3(R), ld3(Y), ld(LAMBDA));
            let a = SpheroidL { axis: ld3(UA), a2: ld(A2A), b2: ld(B2A) };
            let lever_a = a.apply_inverse_belonging(&y).scale(L::splat(1.0) - lambda);
            let c = kernel::assemble_with_mu(&r, lambda, ld(MU), &y, lever_a, k_e);
            let mv = |q: usize| {
                let m = |q: usize| L::read(&col[q][base..]);
                Vec3L::new(m(q), m(q + 1), m(q + 2))
            };
            let motion;
            let dissipation = if cd {
                motion = MotionL { v_i: mv(VI), omega_i: mv(WI), v_j: mv(VJ), omega_j: mv(WJ) };
                Some((&motion, k_d))
            } else {
                None
            };
            let t = kernel::pair_terms(&c, dissipation);
            let f_dis = t.f_dis.unwrap_or_else(Vec3L::zeros);
            let out = &mut self.out;
            let outputs = [
                (FI, &t.f_i),
                (TI, &t.tau_i),
                (TJ, &t.tau_j),
                (FA, &c.f_a),
                (FD, &f_dis),
                (RC, &r),
            ];
            for (q, v) in outputs {
                v.x.write(&mut out[q][base..]);
                v.y.write(&mut out[q + 1][base..]);
                v.z.write(&mut out[q + 2][base..]);
            }
            c.energy.write(&mut out[ENERGY][base..]);
        }
        self.lap(3, &mut t);
        // Stage 5: emit in list order.
        let (col, out) = (&self.col, &self.out);
        let get = |c: &[[Real; SLOTS]], q: usize, at: usize| Columns::get3(c, q, at);
        for (c, (&idx, &p)) in self.idx[..nc].iter().zip(&self.slot[..nc]).enumerate() {
            let e = &pairs[idx];
            let force = PairForce {
                f_i: get(out, FI, c),
                tau_i: get(out, TI, c),
                tau_j: get(out, TJ, c),
                r: get(out, RC, c),
                f_el: get(out, FA, c),
                f_dis: if cd { get(out, FD, c) } else { Vec3::zeros() },
                energy: out[ENERGY][c],
                mu: col[MU][p],
            };
            emit(idx, e.i, e.j, &force);
        }
        self.lap(4, &mut t);
        self.n = 0;
    }
}
