//! The library behind the `spherojam` binary: configuration, run directories, checkpoints,
//! output formats and commands. All physics comes from `spherojam-core`.

pub mod bench_cmd;
pub mod collect;
pub mod config;
pub mod contact_cmd;
pub mod error;
pub mod fit_cmd;
pub mod init;
pub mod params;
pub mod plot;
pub mod run;
pub mod summary;
pub mod sweep;
pub mod validate;
