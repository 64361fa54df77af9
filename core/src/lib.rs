//! # spherojam-core
//!
//! The physics of spherojam, written once: ellipsoid geometry, the Perram-Wertheim contact
//! kernel, state, Lees-Edwards boundaries, neighbour lists, integrators and observables. The
//! engine's types are re-exported here at the root; [`contact`](mod@contact) is the pair kernel's API,
//! [`backend`] what a [`ForceBackend`] is built from (lanes, the pair pipeline, executors),
//! [`math`] and [`rng`] the numeric helpers. The crate is `#![no_std]` with `alloc`; feature `std` (default) takes math
//! from the standard library, feature `libm` from the pure-Rust `libm` crate for targets
//! without `std`.
//!
//! Nothing in this crate prints, reads files or spawns threads.
//!
//! ## Conventions (used everywhere)
//! * World frame for every vector; torques are about each particle's own centre.
//! * Orientation quaternion `q = [w, x, y, z]`, scalar first, unit, body to world.
//! * A spheroid has semi-axes `(a, b, b)` along body `(x, y, z)`: its symmetry axis is the body
//!   x-axis, `u = R(q) e_x`. Aspect ratio `alpha = a / b` (`> 1` prolate, `< 1` oblate).
//! * Units: lengths in small-particle diameters (small `R = 0.5`), energies in `k_e`.
#![no_std]
#![warn(missing_docs)]
#![warn(clippy::std_instead_of_core, clippy::std_instead_of_alloc, clippy::alloc_instead_of_core)]

extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

#[cfg(not(any(feature = "std", feature = "libm")))]
compile_error!("spherojam-core needs feature `std` or feature `libm` for its math");

pub mod backend;
pub mod contact;
pub mod limits;
pub mod math;
pub mod rng;

mod executor;
mod force;
mod integrate;
mod lees_edwards;
mod neighbor;
mod observe;
mod orientation;
mod pipeline;
mod setup;
mod shape;
mod simulation;
mod species;
mod state;

// The engine: a system, its state and list, the simulation that steps them, and its samples.
pub use contact::{Body, Contact, ContactOptions, contact};
pub use force::{
    Dissipation, ForceBackend, ForceOutput, ForceTotals, Model, SerialBackend, System, Totals,
};
pub use integrate::{DEFAULT_DT, Dynamics, max_stable_dt};
pub use lees_edwards::{BoxError, LeesEdwards};
pub use math::{Mat3, Real, Vec3};
pub use neighbor::{DEFAULT_SKIN, ListState, NeighborList, PairEntry};
pub use observe::{
    ContactRecord, RATTLER_MIN_CONTACTS, Sample, contact_records, contacts_without_rattlers,
    largest_eigen, particle_virials,
};
pub use orientation::Quat;
pub use setup::{Mixture, SetupError, random_state, sheared_mixture};
pub use shape::{Ellipsoid, ShapeError};
pub use simulation::{MIN_MU, SimError, Simulation, Snapshot};
pub use species::{Species, SpeciesTable};
pub use state::State;
