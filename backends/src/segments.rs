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

use rayon::prelude::*;
use spherojam_core::State;
use spherojam_core::backend::{Frames, PairForce, Pipeline, pair_force};
use spherojam_core::contact::SpheroidFrame;
use spherojam_core::math::Vec3;
use spherojam_core::{ForceOutput, ForceTotals, System, Totals};
use spherojam_core::{NeighborList, PairEntry};
use std::cell::RefCell;
use std::thread::LocalKey;

use crate::simd_backend::SimdLane;

/// Segments per pool thread: more balance the load better but make more boundary particles
/// (the README's benchmarks compare one, two and eight).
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
        let mut index = vec![NONE; n];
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
        let mut fill = self.start.clone();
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
    /// `pass` per segment with the direct scatter, then the boundary particles' sums continued
    /// in pair order, split evenly over as many tasks as there are segments. Writes every
    /// entry of `out`; returns the guard's totals.
    pub(crate) fn scatter(
        &mut self,
        pass: &(impl SegmentPass + Sync),
        n: usize,
        list: &mut NeighborList,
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
            ..
        } = self;
        let (count, now) = (particles.len() - 1, *passes);
        // Disjoint slices per segment: its particles' outputs, its entries, the accumulators
        // of the boundary particles it comes first for, and its record slots.
        let mut tasks = Vec::with_capacity(count);
        let (mut f, mut t, mut c) =
            (&mut out.force[..], &mut out.torque[..], &mut out.contacts[..]);
        let (mut es, mut ac, mut rs) = (list.pairs_mut(), &mut acc[..], &mut records[..]);
        for s in 0..count {
            let (np, ne) = (particles[s + 1] - particles[s], cuts[s + 1] - cuts[s]);
            let na = acc_start[s + 1] - acc_start[s];
            let nr = record_start[s + 1] - record_start[s];
            let (f0, f1) = core::mem::take(&mut f).split_at_mut(np);
            let (t0, t1) = core::mem::take(&mut t).split_at_mut(np);
            let (c0, c1) = core::mem::take(&mut c).split_at_mut(np);
            let (e0, e1) = core::mem::take(&mut es).split_at_mut(ne);
            let (a0, a1) = core::mem::take(&mut ac).split_at_mut(na);
            let (r0, r1) = core::mem::take(&mut rs).split_at_mut(nr);
            (f, t, c, es, ac, rs) = (f1, t1, c1, e1, a1, r1);
            tasks.push((s, f0, t0, c0, e0, a0, r0));
        }
        let (first, slot, dest) = (&first[..], &slot[..], &dest[..]);
        let totals: Vec<ForceTotals> = tasks
            .into_par_iter()
            .map(|(s, f, t, c, entries, acc, rec)| {
                f.fill(Vec3::zeros());
                t.fill(Vec3::zeros());
                c.fill(0);
                acc.fill((Vec3::zeros(), Vec3::zeros(), 0));
                let (a, a0, r0) = (particles[s], acc_start[s], record_start[s]);
                let dest = &dest[cuts[s]..cuts[s + 1]];
                let s = s as u32;
                let mut tot = ForceTotals::default();
                pass.run(entries, |idx, ei, ej, p| {
                    tot.add(p, ei, ej, Totals::Guard);
                    let (i, j) = (ei as usize, ej as usize);
                    // `i` is in this segment; a `j` beyond it is a boundary particle.
                    let (fi, fj) = (first[i], first[j]);
                    // The serial scatter's operations, or a record of them.
                    if fi == NONE {
                        (f[i - a], t[i - a], c[i - a]) =
                            (f[i - a] + p.f_i, t[i - a] + p.tau_i, c[i - a] + 1);
                    } else {
                        rec[dest[idx][0] as usize - r0] =
                            Record { f: p.f_i, t: p.tau_i, pass: now };
                    }
                    if fj == NONE {
                        (f[j - a], t[j - a], c[j - a]) =
                            (f[j - a] - p.f_i, t[j - a] + p.tau_j, c[j - a] + 1);
                    } else if fj == s {
                        let q = &mut acc[slot[j] as usize - a0];
                        *q = (q.0 - p.f_i, q.1 + p.tau_j, q.2 + 1);
                    } else {
                        rec[dest[idx][1] as usize - r0] =
                            Record { f: -p.f_i, t: p.tau_j, pass: now };
                    }
                });
                tot
            })
            .collect();
        // The boundary particles: each accumulator continued with the records of this pass in
        // increasing pair index, in even shares of the boundary particles.
        let (records, acc) = (&records[..], &acc[..]);
        let mut tasks = Vec::with_capacity(count);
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
            tasks.push((from, lo, &which[lo..hi], f0, t0, c0));
            from = to;
        }
        tasks.into_par_iter().for_each(|(a, b0, ps, f, t, c)| {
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
        let mut total = ForceTotals::default();
        totals.iter().for_each(|x| total.merge(x));
        total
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
