//! Where a simulation's work runs: an [`Executor`] says into how many chunks the integrator
//! splits its per-particle loops, runs two closures possibly at once ([`Executor::join`],
//! from which [`for_chunks`] runs a loop's chunks without allocating), and names the place a
//! whole step runs ([`Entry`]: a thread pool's thread). [`Sequential`] runs everything on the
//! calling thread; the parallel backends bring a rayon pool. A
//! [`crate::force::ForceBackend`] computes forces and hands out its executor, which the
//! integrator shares.

use alloc::sync::Arc;

/// A place to run a closure: a thread pool's thread.
pub trait Entry: Send + Sync {
    /// Runs `f` there and returns when it has returned.
    fn run(&self, f: &mut (dyn FnMut() + Send));
}

/// Scheduling of the per-particle loops and of whole steps. Every particle's arithmetic is the
/// same for any split, so an executor changes speed only, never results.
pub trait Executor: core::fmt::Debug + Send + Sync {
    /// Into how many chunks a per-particle loop over `n` particles is split (1: one task on the
    /// calling thread).
    fn split(&self, n: usize) -> usize {
        let _ = n;
        1
    }

    /// Runs `a` and `b` once each, possibly at once, and returns when both have returned. The
    /// default runs `a`, then `b`, here.
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        a();
        b();
    }

    /// Where a step of `n` particles runs: a pool's thread, so that each parallel region of
    /// the step is a join inside the pool rather than a job injected from outside it (which
    /// puts the caller to sleep and wakes it again, three times a step); `None` (the default):
    /// the calling thread.
    fn entry(&self, n: usize) -> Option<Arc<dyn Entry>> {
        let _ = n;
        None
    }
}

/// Everything on the calling thread.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sequential;

impl Executor for Sequential {}

/// Per-particle data that [`for_chunks`] cuts at a particle index: slices, and tuples of them.
pub trait Split: Sized + Send {
    /// The particles before `mid`, and those from it.
    fn split_at(self, mid: usize) -> (Self, Self);
}

impl<T: Send> Split for &mut [T] {
    #[inline]
    fn split_at(self, mid: usize) -> (Self, Self) {
        self.split_at_mut(mid)
    }
}

impl<T: Sync> Split for &[T] {
    #[inline]
    fn split_at(self, mid: usize) -> (Self, Self) {
        <[T]>::split_at(self, mid)
    }
}

impl<A: Split, B: Split> Split for (A, B) {
    #[inline]
    fn split_at(self, mid: usize) -> (Self, Self) {
        let ((a0, a1), (b0, b1)) = (self.0.split_at(mid), self.1.split_at(mid));
        ((a0, b0), (a1, b1))
    }
}

/// Runs `body(first, part)` for each chunk of `chunk` particles (the last may be shorter; a
/// `chunk` of 0 counts as 1) of `data`, which holds `len` particles from particle `start`:
/// `first` is the chunk's first particle and `part` its share of `data`; with `len == 0`,
/// once on the empty data. The chunks run on `exec`, halved by
/// [`Executor::join`] (no allocation), and their results are merged in a fixed binary tree,
/// left before right, so with an associative `merge` the result is that of a fold in chunk
/// order, whatever the threads.
pub fn for_chunks<D: Split, R: Send>(
    exec: &dyn Executor,
    data: D,
    (start, len, chunk): (usize, usize, usize),
    body: &(impl Fn(usize, D) -> R + Sync),
    merge: &(impl Fn(R, R) -> R + Sync),
) -> R {
    let chunk = chunk.max(1);
    let chunks = len.div_ceil(chunk);
    if chunks <= 1 {
        return body(start, data);
    }
    let mid = chunks.div_ceil(2) * chunk;
    let (left, right) = data.split_at(mid);
    let (mut left, mut right) = (Some(left), Some(right));
    let (mut a, mut b) = (None, None);
    exec.join(
        &mut || {
            let part = left.take().expect("join runs each closure once");
            a = Some(for_chunks(exec, part, (start, mid, chunk), body, merge));
        },
        &mut || {
            let part = right.take().expect("join runs each closure once");
            b = Some(for_chunks(exec, part, (start + mid, len - mid, chunk), body, merge));
        },
    );
    merge(a.expect("join ran the first closure"), b.expect("join ran the second closure"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;

    /// Contract of [`for_chunks`]: every particle is visited once, in chunks of `chunk` (0
    /// taken as 1) that start at `start + k chunk` and carry their own share of the data, and
    /// the merged result is the fold in chunk order (here a concatenation, which is
    /// associative but not commutative, so a wrong order shows).
    #[test]
    fn chunks_cover_every_particle_once_and_merge_in_order() {
        for (len, chunk) in [(0, 4), (1, 4), (7, 1), (8, 4), (9, 4), (33, 8), (5, 100), (3, 0)] {
            let (mut marks, size) = (alloc::vec![0u32; len], chunk.max(1));
            let ids: Vec<usize> = (0..len).collect();
            let got = for_chunks(
                &Sequential,
                (&mut marks[..], &ids[..]),
                (10, len, chunk),
                &|first, (m, id): (&mut [u32], &[usize])| {
                    assert!(m.len() <= size && (first - 10) % size == 0);
                    assert!(id.first().is_none_or(|&i| i + 10 == first));
                    m.iter_mut().for_each(|x| *x += 1);
                    alloc::vec![first]
                },
                &|mut a: Vec<usize>, b: Vec<usize>| {
                    a.extend(b);
                    a
                },
            );
            assert!(marks.iter().all(|&x| x == 1), "len {len}, chunk {chunk}");
            let want: Vec<usize> = (0..len.div_ceil(size).max(1)).map(|k| 10 + k * size).collect();
            assert_eq!(got, want, "len {len}, chunk {chunk}");
        }
    }
}
