//! # spherojam-io
//!
//! Every on-disk format of a run, readable and writable without the command line (no clap,
//! rayon or plotters): checkpoints ([`checkpoint`], also the codec of cached bench states),
//! extended XYZ snapshots ([`xyz`]), GSD trajectories in HOOMD-blue's schema ([`gsd`]) and the
//! per-particle forces, stresses and contact table ([`per_particle`]), and CSV tables: the time
//! series and the collected tables ([`table`]), and the typed `summary.json` ([`summary`]).
#![warn(missing_docs)]

pub mod checkpoint;
pub mod error;
pub mod gsd;
pub mod per_particle;
pub mod summary;
pub mod table;
pub mod xyz;

pub use error::IoError;
