//! # spherojam-core
//!
//! The physics of spherojam, written once: ellipsoid geometry, the Perram-Wertheim contact
//! kernel, and (in later modules) state, Lees-Edwards boundaries, neighbour lists, integrators
//! and observables. The crate is `#![no_std]` with `alloc`; feature `std` (default) takes math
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

pub mod contact;
pub mod executor;
pub mod force;
pub mod integrate;
pub mod lees_edwards;
pub mod math;
pub mod neighbor;
pub mod observe;
pub mod orientation;
pub mod pipeline;
pub mod rng;
pub mod setup;
pub mod shape;
pub mod simulation;
pub mod species;
pub mod state;

pub use contact::{Contact, ContactOptions};
pub use math::{Mat3, Real, Vec3};
pub use orientation::Quat;
pub use shape::{Ellipsoid, ShapeError};
