//! The segmented scatter of `rayon` and `rayon-simd`, for the force evaluations that sum only
//! the overlap guard ([`Totals::Guard`], every step that is not sampled): the list, sorted by
//! its first particle `i`, is cut into segments at particle boundaries, one task each. A
//! particle that only pairs within its own segment (most of them) gets its contributions
//! added as the pipeline emits them, in list order, which is the serial scatter's order. A
//! *boundary* particle (one that is the `j` of a pair in an earlier segment) gets the
//! contributions of its *first* segment (that of its lowest pair index) added there as they
//! are emitted, from zero, into an accumulator of that segment; those of later segments are
//! recorded into slots assigned at the list's update, and afterwards the accumulator is
//! continued with them in increasing pair index, as the ordered gather of the rayon backend
//! does. Either way each particle's sum has the serial operations in the serial order, so the
//! result is bit-identical to `serial` whatever the cut; the guard's totals (a count and a
//! maximum with the earliest pair winning ties) do not depend on the order at all.
//!
//! The load is balanced by stealing: each segment is cut into chunks of [`CHUNK`] entries,
//! which its owner solves and scatters from the front. A task done with its own segment takes
//! chunks of the others from their back and only solves them, keeping each overlapping pair's
//! forces and the chunk's guard totals; the owner, once it meets the stolen chunks, applies
//! them in list order with the same operations. (A core slowed by the host or a denser segment
//! no longer holds the other thread idle at the join.)

use crate::rayon_backend::Gather;
use rayon::prelude::*;
use spherojam_core::State;
use spherojam_core::backend::{Frames, PairForce, Pipeline, pair_force};
use spherojam_core::contact::SpheroidFrame;
use spherojam_core::math::Vec3;
use spherojam_core::{ForceOutput, ForceTotals, System, Totals};
use spherojam_core::{NeighborList, PairEntry};
use std::cell::RefCell;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::LocalKey;

use crate::simd_backend::SimdLane;

/// Segments per pool thread: more balance the load better but make more boundary particles
/// (benches/README.md records one, two, four and eight).
pub(crate) const SEGMENTS_PER_THREAD: usize = 1;

/// Not a boundary particle (in [`Segments::first`]); no slot (in [`Segments::dest`]).
const NONE: u32 = u32::MAX;

/// A particle's force, torque and contact count as the serial scatter sums them.
type Sum = (Vec3, Vec3, u32);

/// A recorded contribution to a boundary particle: the force as it is added (`-f_i` where the
/// particle is the pair's `j`: `a + (-b)` is `a - b`, bit for bit), the torque, and the pass
/// that wrote it (a slot of a pair that did not overlap keeps an older pass).
#[derive(Clone, Copy, Debug, Default)]
struct Record {
    f: Vec3,
    t: Vec3,
    pass: u64,
}

/// The cut of a list into segments and the incidence of its boundary particles.
#[derive(Debug, Default)]
pub(crate) struct Segments {
    key: (u64, usize, usize, usize),
    /// Whether the list is sorted by `i` (every built list is); otherwise no segments.
    sorted: bool,
    /// Segment `s` holds particles `particles[s]..particles[s + 1]` and the list entries
    /// `pairs[s]..pairs[s + 1]` (those whose `i` it holds).
    particles: Vec<usize>,
    pairs: Vec<usize>,
    /// Per particle: the first segment of a boundary particle, [`NONE`] for the others.
    first: Vec<u32>,
    /// Per particle: a boundary particle's slot in `acc`.
    slot: Vec<u32>,
    /// The accumulators of the boundary particles, those of segment `s` (the particles whose
    /// first segment it is) at `acc_start[s]..acc_start[s + 1]`.
    acc: Vec<Sum>,
    acc_start: Vec<usize>,
    /// The boundary particles in increasing order.
    which: Vec<u32>,
    /// Per pair, the slots in `records` of its contributions to `i` and `j` where they are
    /// recorded ([`NONE`] elsewhere); the slots of segment `s` are
    /// `record_start[s]..record_start[s + 1]`, in pair order.
    dest: Vec<[u32; 2]>,
    records: Vec<Record>,
    record_start: Vec<usize>,
    /// The slots of boundary particle `b` (in `which`), in increasing pair index:
    /// `items[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
    /// Passes run (the stamp of this pass's records).
    passes: u64,
    /// Scratch of [`Segments::update`]: each boundary particle's index in `which`, and the
    /// fill pointers of `items`.
    index: Vec<u32>,
    fill: Vec<u32>,
    /// The schedule of a pass, kept for its allocations: the chunk table, the claims, the
    /// chunks, the tasks and shares (these three borrow the pass's data, so they are kept
    /// empty, through [`reuse`]) and the tasks' totals.
    chunk_at: Vec<usize>,
    claims: Vec<AtomicU64>,
    chunks: Vec<(usize, Mutex<Chunk<'static>>)>,
    tasks: Vec<Task<'static>>,
    shares: Vec<Share<'static>>,
    totals: Vec<ForceTotals>,
    /// Chunks each task first takes from the next segment (0; tests set it to make the
    /// owners replay stolen chunks).
    presteal: usize,
}

impl Segments {
    /// Cuts `list` into `count` segments of about equal numbers of entries, unless it is the
    /// list of the last call.
    pub(crate) fn update(&mut self, list: &NeighborList, n: usize, count: usize) {
        let pairs = list.pairs();
        let key = (list.builds(), pairs.len(), n, count);
        if key == self.key {
            return;
        }
        self.key = key;
        self.sorted = pairs.windows(2).all(|w| w[0].i <= w[1].i);
        if !self.sorted {
            return;
        }
        let (particles, cuts) = (&mut self.particles, &mut self.pairs);
        particles.clear();
        cuts.clear();
        particles.push(0);
        cuts.push(0);
        for s in 1..count {
            let at = pairs.get(s * pairs.len() / count).map_or(n, |e| e.i as usize);
            let p = at.max(particles[s - 1]);
            particles.push(p);
            cuts.push(pairs.partition_point(|e| (e.i as usize) < p));
        }
        particles.push(n);
        cuts.push(pairs.len());
        // First segments and accumulator slots, in pair order (the lowest pair index first).
        self.first.clear();
        self.first.resize(n, NONE);
        self.slot.clear();
        self.slot.resize(n, 0);
        self.acc_start.clear();
        let mut slots = 0;
        for s in 0..count {
            self.acc_start.push(slots);
            for e in &pairs[cuts[s]..cuts[s + 1]] {
                let j = e.j as usize;
                if j >= particles[s + 1] && self.first[j] == NONE {
                    (self.first[j], self.slot[j]) = (s as u32, slots as u32);
                    slots += 1;
                }
            }
        }
        self.acc_start.push(slots);
        self.acc.resize(slots, (Vec3::zeros(), Vec3::zeros(), 0));
        self.which.clear();
        self.which.extend((0..n as u32).filter(|&p| self.first[p as usize] != NONE));
        // Index of each boundary particle in `which`; then a record slot for each of its
        // contributions beyond its first segment, in pair order.
        let index = &mut self.index;
        index.clear();
        index.resize(n, NONE);
        for (b, &p) in self.which.iter().enumerate() {
            index[p as usize] = b as u32;
        }
        let (first, cuts) = (&self.first, &self.pairs);
        let later = |k: usize, p: u32| {
            let f = first[p as usize];
            f != NONE && k >= cuts[f as usize + 1]
        };
        self.start.clear();
        self.start.resize(self.which.len() + 1, 0);
        self.dest.clear();
        self.dest.resize(pairs.len(), [NONE; 2]);
        self.record_start.clear();
        let mut records = 0;
        for s in 0..count {
            self.record_start.push(records);
            for (k, e) in pairs.iter().enumerate().take(cuts[s + 1]).skip(cuts[s]) {
                for (r, p) in [e.i, e.j].into_iter().enumerate() {
                    if later(k, p) {
                        self.start[index[p as usize] as usize + 1] += 1;
                        self.dest[k][r] = records as u32;
                        records += 1;
                    }
                }
            }
        }
        self.record_start.push(records);
        self.records.clear();
        self.records.resize(records, Record::default());
        self.passes = 0;
        for b in 0..self.which.len() {
            self.start[b + 1] += self.start[b];
        }
        let fill = &mut self.fill;
        fill.clone_from(&self.start);
        self.items.clear();
        self.items.resize(records, 0);
        for (k, e) in pairs.iter().enumerate() {
            for (r, p) in [e.i, e.j].into_iter().enumerate() {
                if self.dest[k][r] != NONE {
                    let b = index[p as usize] as usize;
                    self.items[fill[b] as usize] = self.dest[k][r];
                    fill[b] += 1;
                }
            }
        }
    }

    /// Whether [`Segments::scatter`] applies to the last updated list.
    pub(crate) fn usable(&self) -> bool {
        self.sorted
    }

    /// The pair pass of the guard-only evaluation of `n` particles on the current rayon pool:
    /// `pass` per segment with the direct scatter (chunks stolen from its back applied by its
    /// owner in order), then the boundary particles' sums continued in pair order, split
    /// evenly over as many tasks as there are segments. A stolen chunk's pair results go to
    /// its entries' slots of `results` (the per-pair buffer of the sampled steps' gather,
    /// resized to the list). Writes every entry of `out`; returns the guard's totals.
    pub(crate) fn scatter(
        &mut self,
        pass: &(impl SegmentPass + Sync),
        n: usize,
        list: &mut NeighborList,
        results: &mut Vec<Option<Gather>>,
        out: &mut ForceOutput,
    ) -> ForceTotals {
        out.resize(n);
        self.passes += 1;
        let Segments {
            particles,
            pairs: cuts,
            first,
            slot,
            acc,
            acc_start,
            which,
            dest,
            records,
            record_start,
            start,
            items,
            passes,
            presteal,
            chunk_at,
            claims,
            chunks: chunk_buf,
            tasks: task_buf,
            shares: share_buf,
            totals,
            ..
        } = self;
        let (count, now) = (particles.len() - 1, *passes);
        // The chunks of every segment, in list order, each with its entries' slots of
        // `results` for a thief; `chunk_at[s]..chunk_at[s + 1]` are segment `s`'s.
        results.resize(list.pairs().len(), None);
        let mut chunks: Vec<(usize, Mutex<Chunk<'_>>)> = reuse(core::mem::take(chunk_buf));
        chunk_at.clear();
        let (mut es, mut rs) = (list.pairs_mut(), &mut results[..]);
        for s in 0..count {
            chunk_at.push(chunks.len());
            let len = cuts[s + 1] - cuts[s];
            let (e0, e1) = core::mem::take(&mut es).split_at_mut(len);
            let (r0, r1) = core::mem::take(&mut rs).split_at_mut(len);
            (es, rs) = (e1, r1);
            for (k, (entries, results)) in
                e0.chunks_mut(CHUNK).zip(r0.chunks_mut(CHUNK)).enumerate()
            {
                let chunk = Chunk { entries, results, totals: ForceTotals::default(), done: false };
                chunks.push((k * CHUNK, Mutex::new(chunk)));
            }
        }
        chunk_at.push(chunks.len());
        // Per segment, its chunks not yet claimed: `front..back`, packed as `front | back << 32`.
        claims.clear();
        claims.extend(
            (0..count).map(|s| AtomicU64::new(((chunk_at[s + 1] - chunk_at[s]) as u64) << 32)),
        );
        // Disjoint slices per segment: its particles' outputs, the accumulators of the
        // boundary particles it comes first for, and its record slots.
        let mut tasks: Vec<Task<'_>> = reuse(core::mem::take(task_buf));
        let (mut f, mut t, mut c) =
            (&mut out.force[..], &mut out.torque[..], &mut out.contacts[..]);
        let (mut ac, mut rs) = (&mut acc[..], &mut records[..]);
        for s in 0..count {
            let np = particles[s + 1] - particles[s];
            let na = acc_start[s + 1] - acc_start[s];
            let nr = record_start[s + 1] - record_start[s];
            let (f0, f1) = core::mem::take(&mut f).split_at_mut(np);
            let (t0, t1) = core::mem::take(&mut t).split_at_mut(np);
            let (c0, c1) = core::mem::take(&mut c).split_at_mut(np);
            let (a0, a1) = core::mem::take(&mut ac).split_at_mut(na);
            let (r0, r1) = core::mem::take(&mut rs).split_at_mut(nr);
            (f, t, c, ac, rs) = (f1, t1, c1, a1, r1);
            tasks.push((s, f0, t0, c0, a0, r0));
        }
        let (first, slot, dest, presteal) = (&first[..], &slot[..], &dest[..], *presteal);
        let (table, claims, chunk_at) = (&chunks[..], &claims[..], &chunk_at[..]);
        // Solves a chunk of segment `victim` claimed from the back into its results.
        let steal = |victim: usize| -> bool {
            let Some(k) = claim(&claims[victim], Claim::Back) else { return false };
            let mut w = table[chunk_at[victim] + k].1.lock().expect("chunk");
            let Chunk { entries, results, totals, done } = &mut *w;
            results.fill(None);
            pass.run(entries, |idx, i, j, p| {
                totals.add(p, i, j, Totals::Guard);
                results[idx] = Some(Gather::from(p));
            });
            *done = true;
            true
        };
        tasks
            .par_drain(..)
            .map(|(s, f, t, c, acc, rec)| {
                // (Tests: take chunks of the next segment first, so that its owner replays.)
                for _ in 0..presteal {
                    steal((s + 1) % count);
                }
                f.fill(Vec3::zeros());
                t.fill(Vec3::zeros());
                c.fill(0);
                acc.fill((Vec3::zeros(), Vec3::zeros(), 0));
                // The serial scatter's operations on the entries of the segment, or records.
                let np = f.len();
                let mut out = Scatter {
                    f,
                    t: &mut t[..np],
                    c: &mut c[..np],
                    acc,
                    rec,
                    first,
                    slot,
                    dest: &dest[cuts[s]..cuts[s + 1]],
                    at: (particles[s], acc_start[s], record_start[s]),
                    own: s as u32,
                    now,
                };
                let mut tot = ForceTotals::default();
                // Own chunks from the front, in list order, as long as no thief took them.
                let mine = &table[chunk_at[s]..chunk_at[s + 1]];
                let mut k = 0;
                while claim(&claims[s], Claim::Front).is_some() {
                    let (at, work) = &mine[k];
                    let mut w = work.lock().expect("chunk");
                    pass.run(w.entries, |idx, i, j, p| {
                        tot.add(p, i, j, Totals::Guard);
                        out.apply(at + idx, i, j, (&p.f_i, &p.tau_i, &p.tau_j));
                    });
                    k += 1;
                }
                // Then help the others, and last replay the chunks thieves took, in order.
                for victim in (s + 1..count).chain(0..s) {
                    while steal(victim) {}
                }
                for (at, work) in &mine[k..] {
                    let w = loop {
                        let w = work.lock().expect("chunk");
                        if w.done {
                            break w;
                        }
                        drop(w);
                        std::thread::yield_now();
                    };
                    for (idx, (e, r)) in w.entries.iter().zip(w.results.iter()).enumerate() {
                        if let Some(p) = r {
                            out.apply(at + idx, e.i, e.j, (&p.f_i, &p.tau_i, &p.tau_j));
                        }
                    }
                    tot.merge(&w.totals);
                }
                tot
            })
            .collect_into_vec(totals);
        *task_buf = reuse(tasks);
        *chunk_buf = reuse(chunks);
        // The boundary particles: each accumulator continued with the records of this pass in
        // increasing pair index, in even shares of the boundary particles.
        let (records, acc) = (&records[..], &acc[..]);
        let mut shares: Vec<Share<'_>> = reuse(core::mem::take(share_buf));
        let (mut f, mut t, mut c) =
            (&mut out.force[..], &mut out.torque[..], &mut out.contacts[..]);
        let mut from = 0;
        for s in 0..count {
            let (lo, hi) = (s * which.len() / count, (s + 1) * which.len() / count);
            let to = if s + 1 == count { n } else { which.get(hi).map_or(n, |&p| p as usize) };
            let (f0, f1) = core::mem::take(&mut f).split_at_mut(to - from);
            let (t0, t1) = core::mem::take(&mut t).split_at_mut(to - from);
            let (c0, c1) = core::mem::take(&mut c).split_at_mut(to - from);
            (f, t, c) = (f1, t1, c1);
            shares.push((from, lo, &which[lo..hi], f0, t0, c0));
            from = to;
        }
        shares.par_drain(..).for_each(|(a, b0, ps, f, t, c)| {
            for (b, &p) in ps.iter().enumerate() {
                let b = b0 + b;
                let (mut fs, mut ts, mut cs) = acc[slot[p as usize] as usize];
                for &r in &items[start[b] as usize..start[b + 1] as usize] {
                    let r = &records[r as usize];
                    if r.pass == now {
                        (fs, ts, cs) = (fs + r.f, ts + r.t, cs + 1);
                    }
                }
                let q = p as usize - a;
                (f[q], t[q], c[q]) = (fs, ts, cs);
            }
        });
        *share_buf = reuse(shares);
        let mut total = ForceTotals::default();
        totals.iter().for_each(|x| total.merge(x));
        total
    }
}

/// A segment's task in [`Segments::scatter`]: the segment, its particles' forces, torques and
/// contact counts, the accumulators and the record slots of its boundary particles.
type Task<'a> =
    (usize, &'a mut [Vec3], &'a mut [Vec3], &'a mut [u32], &'a mut [Sum], &'a mut [Record]);

/// A share of the boundary pass: its first particle, its first boundary particle (an index in
/// `which`), those boundary particles, and the outputs of its particles.
type Share<'a> = (usize, usize, &'a [u32], &'a mut [Vec3], &'a mut [Vec3], &'a mut [u32]);

/// `v` emptied, as a vector of another item type of the same layout (here: the same type with
/// other lifetimes), keeping its allocation: the standard library collects a mapped
/// `vec::IntoIter` in place. The pass's borrowed schedule is kept this way between passes
/// without `unsafe` (`tests/allocations.rs` checks that nothing is allocated).
fn reuse<T, U>(mut v: Vec<T>) -> Vec<U> {
    v.clear();
    v.into_iter().map(|_| unreachable!("an empty vector")).collect()
}

/// Where a segment's task scatters: its particles' outputs (`f`, `t`, `c` of one length), the
/// accumulators and record slots of its boundary particles, and the cut's tables.
struct Scatter<'a> {
    f: &'a mut [Vec3],
    t: &'a mut [Vec3],
    c: &'a mut [u32],
    acc: &'a mut [Sum],
    rec: &'a mut [Record],
    first: &'a [u32],
    slot: &'a [u32],
    /// The record slots of the segment's entries.
    dest: &'a [[u32; 2]],
    /// The first particle, accumulator and record slot of the segment.
    at: (usize, usize, usize),
    own: u32,
    now: u64,
}

impl Scatter<'_> {
    /// The serial scatter's operations for entry `idx` of the segment, pair `(ei, ej)`, with
    /// force on `ei` and the two torques `(f_i, tau_i, tau_j)`, or their records.
    #[inline(always)]
    fn apply(&mut self, idx: usize, ei: u32, ej: u32, (f_i, tau_i, tau_j): (&Vec3, &Vec3, &Vec3)) {
        let (a, a0, r0) = self.at;
        // Locals, and one length for the three outputs: one bounds check for the three, and
        // no reload of the slices after each store.
        let n = self.f.len();
        let (f, t, c) = (&mut *self.f, &mut self.t[..n], &mut self.c[..n]);
        let (i, j) = (ei as usize, ej as usize);
        // `i` is in this segment; a `j` beyond it is a boundary particle.
        let (fi, fj) = (self.first[i], self.first[j]);
        if fi == NONE {
            let k = i - a;
            f[k] += f_i;
            t[k] += tau_i;
            c[k] += 1;
        } else {
            let r = self.dest[idx][0] as usize - r0;
            self.rec[r] = Record { f: *f_i, t: *tau_i, pass: self.now };
        }
        if fj == NONE {
            let k = j - a;
            f[k] -= f_i;
            t[k] += tau_j;
            c[k] += 1;
        } else if fj == self.own {
            let q = &mut self.acc[self.slot[j] as usize - a0];
            *q = (q.0 - f_i, q.1 + tau_j, q.2 + 1);
        } else {
            let r = self.dest[idx][1] as usize - r0;
            self.rec[r] = Record { f: -f_i, t: *tau_j, pass: self.now };
        }
    }
}

/// List entries per chunk, the unit of the load balance: a pool thread that is done with its
/// own segment solves chunks of another from its back (about 15 us each at N = 16384).
const CHUNK: usize = 256;

/// A chunk of a segment: its entries and, when a thief solved it, their results (the
/// overlapping pairs' forces) and the guard totals, which the owner then applies.
#[derive(Debug)]
struct Chunk<'a> {
    entries: &'a mut [PairEntry],
    results: &'a mut [Option<Gather>],
    totals: ForceTotals,
    done: bool,
}

/// Which end of a segment's unclaimed chunks a claim takes.
#[derive(Clone, Copy, PartialEq)]
enum Claim {
    /// The owner's next chunk.
    Front,
    /// A thief's.
    Back,
}

/// Claims a chunk of `front..back` (packed as `front | back << 32`): its index, or `None`
/// when none is left.
fn claim(range: &AtomicU64, end: Claim) -> Option<usize> {
    let mut v = range.load(Ordering::Acquire);
    loop {
        let (front, back) = (v & u64::from(u32::MAX), v >> 32);
        if front >= back {
            return None;
        }
        let (next, k) =
            if end == Claim::Front { (v + 1, front) } else { (v - (1 << 32), back - 1) };
        match range.compare_exchange_weak(v, next, Ordering::AcqRel, Ordering::Acquire) {
            Ok(_) => return Some(k as usize),
            Err(now) => v = now,
        }
    }
}

/// The pair pass of one segment: every entry's contact, calling `emit(index, i, j, force)` for
/// each pair that overlaps, in list order, and updating the entries as `pair_force` does.
pub(crate) trait SegmentPass {
    /// Runs the pass over `pairs`.
    fn run(&self, pairs: &mut [PairEntry], emit: impl FnMut(usize, u32, u32, &PairForce));
}

/// The spheroid pipeline on [`SimdLane`] vectors, with each pool thread's scratch.
pub(crate) struct SimdPass<'a> {
    pub(crate) pipeline: &'static LocalKey<RefCell<Pipeline>>,
    pub(crate) frames: &'a [SpheroidFrame],
    pub(crate) sys: &'a System,
    pub(crate) state: &'a State,
}

impl SegmentPass for SimdPass<'_> {
    fn run(&self, pairs: &mut [PairEntry], emit: impl FnMut(usize, u32, u32, &PairForce)) {
        let SimdPass { pipeline, frames, sys, state } = *self;
        pipeline.with_borrow_mut(|pl| pl.run::<SimdLane>(frames, sys, state, pairs, emit));
    }
}

/// The scalar pair force of any [`Frames`], pair by pair.
pub(crate) struct ScalarPass<'a, F> {
    pub(crate) frames: &'a F,
    pub(crate) sys: &'a System,
    pub(crate) state: &'a State,
}

impl<F: Frames> SegmentPass for ScalarPass<'_, F> {
    fn run(&self, pairs: &mut [PairEntry], mut emit: impl FnMut(usize, u32, u32, &PairForce)) {
        for (k, e) in pairs.iter_mut().enumerate() {
            if let Some(p) = pair_force(self.frames, self.sys, self.state, e) {
                emit(k, e.i, e.j, &p);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spherojam_core::backend::SpheroidFrames;
    use spherojam_core::{
        DEFAULT_SKIN, ForceBackend, Mixture, Model, SerialBackend, sheared_mixture,
    };

    fn bits(v: &[Vec3]) -> Vec<u64> {
        v.iter().flat_map(|x| x.iter().map(|c| c.to_bits())).collect()
    }

    /// Contract: the segmented scatter gives the serial forces, torques, contact counts, guard
    /// totals and list state whichever chunks thieves take. Every task first takes `presteal`
    /// chunks from the back of the next segment (none, one, three, all), so owners replay
    /// stolen chunks, some while the thief is still at them; 2, 3 and 5 segments on three
    /// threads, several passes on one cut (the records' stamps).
    #[test]
    fn stolen_chunks_give_the_serial_bits() {
        let mix = Mixture::new(1024, 0.66, 1.3);
        let (sys, state) = sheared_mixture(&mix, Model::default(), 1e-3, 7).unwrap();
        let n = state.len();
        let mut list = NeighborList::new(DEFAULT_SKIN);
        let mut serial = SerialBackend::new();
        serial.rebuild_list(&mut list, &state, &sys.species, &sys.boxx);
        let (mut ref_list, mut ref_out) = (list.clone(), ForceOutput::default());
        let t_ref = serial.compute(&sys, &state, &mut ref_list, &mut ref_out, Totals::Guard);
        let mut frames = SpheroidFrames::default();
        frames.prepare(&sys.species, &state);
        let pass = ScalarPass { frames: &frames, sys: &sys, state: &state };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        for count in [2, 3, 5] {
            let mut segments = Segments::default();
            segments.update(&list, n, count);
            assert!(list.pairs().len() / count > 4 * CHUNK, "too few chunks to steal");
            for presteal in [0, 1, 3, 1000, 1] {
                segments.presteal = presteal;
                let (mut l, mut out) = (list.clone(), ForceOutput::default());
                let mut results = Vec::new();
                let t = pool.install(|| segments.scatter(&pass, n, &mut l, &mut results, &mut out));
                let what = format!("{count} segments, {presteal} stolen first");
                assert!(bits(&out.force) == bits(&ref_out.force), "{what}: forces");
                assert!(bits(&out.torque) == bits(&ref_out.torque), "{what}: torques");
                assert!(out.contacts == ref_out.contacts, "{what}: contacts");
                assert_eq!(
                    (t.n_contacts, t.deepest_pair, t.max_overlap.to_bits()),
                    (t_ref.n_contacts, t_ref.deepest_pair, t_ref.max_overlap.to_bits()),
                    "{what}: totals"
                );
                let state = |l: &NeighborList| -> Vec<_> {
                    l.pairs()
                        .iter()
                        .map(|e| (e.i, e.j, e.lambda.to_bits(), e.mu.to_bits()))
                        .collect()
                };
                assert!(state(&l) == state(&ref_list), "{what}: list state");
            }
        }
    }
}
