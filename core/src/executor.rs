//! Where a simulation's work runs: an [`Executor`] says into how many chunks the integrator
//! splits its per-particle loops, runs those chunks, and names the place a whole step runs
//! ([`Entry`]: a thread pool's thread). [`Sequential`] runs everything on the calling thread;
//! the parallel backends bring a rayon pool. A [`crate::force::ForceBackend`] computes forces
//! and hands out its executor, which the integrator shares.

use alloc::sync::Arc;

/// A place to run a closure: a thread pool's thread.
pub trait Entry: Send + Sync {
    /// Runs `f` there and returns when it has returned.
    fn run(&self, f: &mut (dyn FnMut() + Send));
}

/// One chunk of an integrator loop, for [`Executor::run_tasks`].
pub type Task<'a> = alloc::boxed::Box<dyn FnMut() + Send + 'a>;

/// Scheduling of the per-particle loops and of whole steps. Every particle's arithmetic is the
/// same for any split, so an executor changes speed only, never results.
pub trait Executor: core::fmt::Debug + Send + Sync {
    /// Into how many chunks a per-particle loop over `n` particles is split (1: one task on the
    /// calling thread).
    fn split(&self, n: usize) -> usize {
        let _ = n;
        1
    }

    /// Runs every task once, possibly in parallel. The default runs them in order here.
    fn run_tasks(&self, tasks: &mut [Task<'_>]) {
        for t in tasks {
            t();
        }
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
