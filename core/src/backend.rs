//! What a [`crate::ForceBackend`] is built from: the lane abstraction and the lane kernel, the
//! staged pair pipeline, the per-pair force and its serial scatter, the frames a force pass
//! prepares, the executors that schedule a step, and the neighbour-list pieces a parallel
//! build needs. Users of the engine need none of it.

pub use crate::executor::{Entry, Executor, Sequential, Split, for_chunks};
pub use crate::force::{
    BlockedTotals, EllipsoidFrames, Frames, PairForce, SpheroidFrames, TOTALS_BLOCK,
    add_reservoir_drag, pair_contact, pair_force, reservoir_drag, serial_pairs,
};
pub use crate::neighbor::{CellGrid, merge_largest};
pub use crate::pipeline::{Pipeline, PipelineStats, STAGES};

/// The lane abstraction of the pair kernel (`Lane`: `f64` or a SIMD vector).
pub mod lane {
    pub use crate::contact::lane::*;
}

/// The pair kernel written once over a `Lane`: the solve, the certified warm step and
/// the assembly of forces and torques.
pub mod kernel {
    pub use crate::contact::kernel::*;
}
