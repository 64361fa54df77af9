//! Force backends of spherojam. The serial reference backend lives in `spherojam-core`; this
//! crate will hold the rayon and SIMD backends.
pub use spherojam_core as core_crate;
