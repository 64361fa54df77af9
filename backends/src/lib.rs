//! Force backends of spherojam, chosen at run time: the serial reference (in
//! `spherojam-core`) and a rayon backend that is bit-identical to it for every thread count.
//!
//! Backends own loops and data movement only; every pair's physics is
//! [`spherojam_core::force::pair_force`], written once in core.

pub mod rayon_backend;

use core::str::FromStr;
use spherojam_core::force::{ForceBackend, SerialBackend};

pub use rayon_backend::RayonBackend;

/// The backends compiled into this build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// The serial reference backend.
    Serial,
    /// Pairs and per-particle gathers on a rayon thread pool; bit-identical to serial.
    Rayon,
}

impl BackendKind {
    /// Every compiled backend.
    pub fn all() -> [BackendKind; 2] {
        [BackendKind::Serial, BackendKind::Rayon]
    }

    /// Name used by `--backend`.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Serial => "serial",
            BackendKind::Rayon => "rayon",
        }
    }

    /// A backend of this kind; `threads == 0` means all cores.
    pub fn make(self, threads: usize) -> Box<dyn ForceBackend + Send> {
        match self {
            BackendKind::Serial => Box::new(SerialBackend::new()),
            BackendKind::Rayon => Box::new(RayonBackend::new(threads)),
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
