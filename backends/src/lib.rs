//! Force backends of spherojam, chosen at run time: the serial reference (in
//! `spherojam-core`), a rayon backend, a SIMD backend and both combined, all bit-identical
//! to the serial reference (the rayon ones for every thread count).
//!
//! Backends own loops and data movement only; every pair's physics is the pair kernel of
//! [`spherojam_core::backend::kernel`], written once in core over a lane type: the serial and
//! rayon backends run it on `f64` (through [`spherojam_core::backend::pair_force`]), the SIMD
//! backends on [`simd_backend::SimdLane`] (`f64x4`, or `f64x8` where AVX-512F is compiled in).

pub mod rayon_backend;
mod segments;
pub mod simd_backend;

use core::str::FromStr;
use spherojam_core::{ForceBackend, SerialBackend};

pub use rayon_backend::{RayonBackend, RayonExecutor};
pub use simd_backend::{RayonSimdBackend, SimdBackend, simd_description};

/// The backends compiled into this build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// The serial reference backend.
    Serial,
    /// Pairs and per-particle gathers on a rayon thread pool; bit-identical to serial.
    Rayon,
    /// Pairs four (eight with AVX-512F) at a time in SIMD lanes (see [`simd_description`]); bit-identical
    /// to serial.
    Simd,
    /// SIMD lanes on a rayon thread pool; bit-identical to serial.
    RayonSimd,
}

impl BackendKind {
    /// Every compiled backend.
    pub fn all() -> [BackendKind; 4] {
        [BackendKind::Serial, BackendKind::Rayon, BackendKind::Simd, BackendKind::RayonSimd]
    }

    /// Name used by `--backend`.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Serial => "serial",
            BackendKind::Rayon => "rayon",
            BackendKind::Simd => "simd",
            BackendKind::RayonSimd => "rayon-simd",
        }
    }

    /// A backend of this kind; `threads == 0` means all cores.
    pub fn make(self, threads: usize) -> Box<dyn ForceBackend + Send> {
        match self {
            BackendKind::Serial => Box::new(SerialBackend::new()),
            BackendKind::Rayon => Box::new(RayonBackend::new(threads)),
            BackendKind::Simd => Box::new(SimdBackend::<simd_backend::SimdLane>::new()),
            BackendKind::RayonSimd => Box::new(RayonSimdBackend::new(threads)),
        }
    }
}

impl FromStr for BackendKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BackendKind::all().into_iter().find(|k| k.name() == s).ok_or_else(|| {
            let names: Vec<&str> = BackendKind::all().iter().map(|k| k.name()).collect();
            format!("unknown backend `{s}` (compiled: {}, or auto)", names.join(", "))
        })
    }
}
