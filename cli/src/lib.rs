//! The library behind the `spherojam` binary: the commands ([`cmd`], one module each), the run
//! configuration and its parameter table, start states, summaries and plotting. Physics comes
//! from `spherojam-core`, file formats from `spherojam-io`, fits from `spherojam-analysis`.

pub mod cmd;
pub mod config;
pub mod error;
pub mod init;
pub mod params;
pub mod plot;
pub mod summary;
