//! `spherojam`: the command-line front end. All physics comes from `spherojam-core`; this crate
//! only parses arguments, reads and writes files and reports errors.

mod contact_cmd;
mod error;
mod shear_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Simulations of sheared soft frictionless spheroids near jamming.
#[derive(Debug, Parser)]
#[command(name = "spherojam", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Evaluate the contact kernel on a case file (format of shared/ref/README.md) and write
    /// `{"suite", "cases": [{"id", "computed": {...}}]}` for the reference checker.
    Contact(contact_cmd::ContactArgs),
    /// Steady shear of a bidisperse spheroid mixture from the built-in defaults (N = 1024,
    /// alpha = 1.3, phi = 0.65, CD, gamma_dot = 1e-4); writes a CSV time series.
    Shear(shear_cmd::ShearArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Contact(args) => contact_cmd::run(&args),
        Command::Shear(args) => shear_cmd::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("spherojam: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
