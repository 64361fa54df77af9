//! The segmented scatter of `rayon` and `rayon-simd`, for the force evaluations that sum only
//! the overlap guard ([`Totals::Guard`], every step that is not sampled): the list, sorted by
//! its first particle `i`, is cut into segments at particle boundaries, one task each. A particle that
//! only pairs within its own segment (most of them) gets its contributions added as the
//! pipeline emits them, in list order, which is the serial scatter's order; a *boundary*
//! particle (one that is the `j` of a pair in an earlier segment) gets its contributions
//! recorded per pair and summed afterwards in increasing pair index, as the ordered gather of
//! the rayon backend does. Either way each particle's sum has the serial operations in the
//! serial order, so the result is bit-identical to `serial` whatever the cut; the guard's
//! totals (a count and a maximum with the earliest pair winning ties) do not depend on the
//! order at all.

use crate::rayon_backend::{Gather, SECOND, ordered_sum};
use crate::simd_backend::SimdLane;
use rayon::prelude::*;
use spherojam_core::State;
use spherojam_core::backend::{Frames, PairForce, Pipeline, pair_force};
use spherojam_core::contact::SpheroidFrame;
use spherojam_core::math::Vec3;
use spherojam_core::{ForceOutput, ForceTotals, System, Totals};
use spherojam_core::{NeighborList, PairEntry};
use std::cell::RefCell;
use std::thread::LocalKey;

/// Segments per pool thread: more balance the load better but make more boundary particles
/// (the README's benchmarks compare one, two and eight).
pub(crate) const SEGMENTS_PER_THREAD: usize = 1;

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
    /// Whether each particle is a boundary particle.
    boundary: Vec<bool>,
    /// The boundary particles in increasing order; segment `s` holds `firsts[s]..firsts[s + 1]`.
    which: Vec<u32>,
    firsts: Vec<usize>,
    /// Pair indices of boundary particle `b`: `items[start[b]..start[b + 1]]`, increasing, the
    /// top bit set where the particle is the pair's `j`.
    start: Vec<u32>,
    items: Vec<u32>,
    /// Per-pair results of the pairs with a boundary particle (stale elsewhere).
    results: Vec<Option<Gather>>,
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
        self.boundary.clear();
        self.boundary.resize(n, false);
        for s in 0..count {
            for e in &pairs[cuts[s]..cuts[s + 1]] {
                if e.j as usize >= particles[s + 1] {
                    self.boundary[e.j as usize] = true;
                }
            }
        }
        self.which.clear();
        self.which.extend((0..n as u32).filter(|&p| self.boundary[p as usize]));
        self.firsts.clear();
        self.firsts
            .extend(particles.iter().map(|&p| self.which.partition_point(|&b| (b as usize) < p)));
        // Slot of each boundary particle, then its pairs in list order.
        let mut slot = vec![u32::MAX; n];
        for (b, &p) in self.which.iter().enumerate() {
            slot[p as usize] = b as u32;
        }
        self.start.clear();
        self.start.resize(self.which.len() + 1, 0);
        for e in pairs {
            for p in [e.i, e.j] {
                if self.boundary[p as usize] {
                    self.start[slot[p as usize] as usize + 1] += 1;
                }
            }
        }
        for b in 0..self.which.len() {
            self.start[b + 1] += self.start[b];
        }
        let mut fill = self.start.clone();
        self.items.clear();
        self.items.resize(self.start[self.which.len()] as usize, 0);
        for (k, e) in pairs.iter().enumerate() {
            for (p, role) in [(e.i, 0), (e.j, SECOND)] {
                if self.boundary[p as usize] {
                    let b = slot[p as usize] as usize;
                    self.items[fill[b] as usize] = k as u32 | role;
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
    /// `pass` per segment with the direct scatter, then the boundary particles' ordered sums.
    /// Writes every entry of `out`; returns the guard's totals.
    pub(crate) fn scatter(
        &mut self,
        pass: &(impl SegmentPass + Sync),
        n: usize,
        list: &mut NeighborList,
        out: &mut ForceOutput,
    ) -> ForceTotals {
        out.resize(n);
        self.results.resize(list.pairs().len(), None);
        let Segments {
            particles, pairs: cuts, boundary, which, firsts, start, items, results, ..
        } = self;
        let count = particles.len() - 1;
        // Disjoint slices per segment: its particles' outputs, its entries and their results.
        let mut tasks = Vec::with_capacity(count);
        let (mut f, mut t, mut c) =
            (&mut out.force[..], &mut out.torque[..], &mut out.contacts[..]);
        let (mut es, mut rs) = (list.pairs_mut(), &mut results[..]);
        for s in 0..count {
            let (np, ne) = (particles[s + 1] - particles[s], cuts[s + 1] - cuts[s]);
            let (f0, f1) = core::mem::take(&mut f).split_at_mut(np);
            let (t0, t1) = core::mem::take(&mut t).split_at_mut(np);
            let (c0, c1) = core::mem::take(&mut c).split_at_mut(np);
            let (e0, e1) = core::mem::take(&mut es).split_at_mut(ne);
            let (r0, r1) = core::mem::take(&mut rs).split_at_mut(ne);
            (f, t, c, es, rs) = (f1, t1, c1, e1, r1);
            tasks.push((particles[s], f0, t0, c0, e0, r0));
        }
        let boundary = &boundary[..];
        let totals: Vec<ForceTotals> = tasks
            .into_par_iter()
            .map(|(a, f, t, c, entries, res)| {
                f.fill(Vec3::zeros());
                t.fill(Vec3::zeros());
                c.fill(0);
                let mut tot = ForceTotals::default();
                pass.run(entries, |idx, ei, ej, p| {
                    tot.add(p, ei, ej, Totals::Guard);
                    let (i, j) = (ei as usize, ej as usize);
                    let (bi, bj) = (boundary[i], boundary[j]);
                    if bi || bj {
                        res[idx] = Some(Gather::from(p));
                    }
                    // The serial scatter's operations; a `j` beyond this segment is a
                    // boundary particle.
                    if !bi {
                        (f[i - a], t[i - a], c[i - a]) =
                            (f[i - a] + p.f_i, t[i - a] + p.tau_i, c[i - a] + 1);
                    }
                    if !bj {
                        (f[j - a], t[j - a], c[j - a]) =
                            (f[j - a] - p.f_i, t[j - a] + p.tau_j, c[j - a] + 1);
                    }
                });
                tot
            })
            .collect();
        // The boundary particles: every contribution in increasing pair index (a pair was
        // emitted, and its result written this pass, exactly when `mu >= 1` is false).
        let (pairs, results) = (list.pairs(), &results[..]);
        let mut tasks = Vec::with_capacity(count);
        let (mut f, mut t, mut c) =
            (&mut out.force[..], &mut out.torque[..], &mut out.contacts[..]);
        for s in 0..count {
            let np = particles[s + 1] - particles[s];
            let (f0, f1) = core::mem::take(&mut f).split_at_mut(np);
            let (t0, t1) = core::mem::take(&mut t).split_at_mut(np);
            let (c0, c1) = core::mem::take(&mut c).split_at_mut(np);
            (f, t, c) = (f1, t1, c1);
            tasks.push((particles[s], &which[firsts[s]..firsts[s + 1]], firsts[s], f0, t0, c0));
        }
        tasks.into_par_iter().for_each(|(a, ps, b0, f, t, c)| {
            for (b, &p) in ps.iter().enumerate() {
                let b = b0 + b;
                let mine = &items[start[b] as usize..start[b + 1] as usize];
                // Emitted unless `mu >= 1` (a NaN `mu` is emitted, as in the pipeline).
                let emitted = |k: usize| match pairs[k].mu >= 1.0 {
                    true => None,
                    false => Some(results[k].as_ref().expect("an emitted pair has a result")),
                };
                let q = p as usize - a;
                (f[q], t[q], c[q]) = ordered_sum(mine, emitted);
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
