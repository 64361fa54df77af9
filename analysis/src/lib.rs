//! # spherojam-analysis
//!
//! What turns runs into physics, over plain data (no files, no printing): block-averaged
//! standard errors and line fits ([`stats`]), and the weighted nonlinear fits of the scaling
//! analysis ([`fit`]: collapse, soft-to-hard mapping, relaxation time). Kept out of the
//! `no_std` engine crate: only programs that analyse runs need it.
#![warn(missing_docs)]

pub mod fit;
pub mod stats;

pub use stats::{BlockEstimate, block_average, line_fit};
