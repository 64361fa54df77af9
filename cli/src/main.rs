//! `spherojam`: the command-line front end. All physics comes from `spherojam-core`; this crate
//! only parses arguments, reads and writes files and reports errors.

use spherojam_cli::cmd::{bench, collect, contact, fit, plot, plot_table, run, sweep, validate};
use spherojam_cli::{config, error, params};

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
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
    /// Evaluate the contact kernel on a case file (format of tests/data/README.md) and write
    /// `{"suite", "cases": [{"id", "computed": {...}}]}` for the reference checker.
    Contact(contact::ContactArgs),
    /// Steady shear. With no arguments: N = 1024, alpha = 1.3, phi = 0.65, CD,
    /// gamma_dot = 1e-4, to strain 0.2, results in ./spherojam-run.
    Shear(config::RunArgs),
    /// Shear to a strain, then stop the drive and follow the decay of the pressure.
    Relax(config::RunArgs),
    /// Configuration files.
    Config(ConfigArgs),
    /// The force backends compiled in, the instruction set and the thread count.
    Backends,
    /// Exact-solution checks of the validation suite (JSON rows).
    Validate(validate::ValidateArgs),
    /// Engine throughput per backend and N on sheared steady states (no criterion).
    Bench(bench::BenchArgs),
    /// A grid of runs, locally or as a SLURM job array.
    Sweep(sweep::SweepArgs),
    /// One table row per finished run: parameters, summary means and errors.
    Collect(collect::CollectArgs),
    /// Plot columns of a run's timeseries.csv against strain or time (PNG or SVG).
    Plot(plot::PlotArgs),
    /// Scaling collapse of p (or sigma) from a collected table (weighted Levenberg-Marquardt).
    Collapse(fit::CollapseArgs),
    /// Soft-to-hard mapping eta_p = A (phi_J - phi + c E^w)^(-beta) from a collected table.
    Mapping(fit::MappingArgs),
    /// Relaxation times tau = A (phi_J - phi)^(-beta) from a table of relax runs.
    Relaxation(fit::RelaxationArgs),
    /// Plots of a collected table against phi: rheology, contacts or orientation.
    PlotTable(plot_table::PlotTableArgs),
}

#[derive(Debug, clap::Args)]
struct ConfigArgs {
    /// Print a fully commented default configuration.
    #[arg(long = "print-default")]
    print_default: bool,
}

fn main() -> ExitCode {
    let matches = params::document(Cli::command()).try_get_matches();
    let cli = match matches.and_then(|m| Cli::from_arg_matches(&m)) {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                e.exit();
            }
            // One line: clap's message up to its usage block, its lines joined (a missing
            // argument is named on the line after the first).
            let text = e.to_string();
            let msg: Vec<&str> =
                text.lines().take_while(|l| !l.trim().is_empty()).map(str::trim).collect();
            let msg = msg.join(" ");
            let msg = msg.trim_start_matches("error: ");
            let msg = if msg.is_empty() { "invalid arguments" } else { msg };
            eprintln!("spherojam: error: {msg} (see spherojam --help)");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Contact(args) => contact::run(&args),
        Command::Shear(args) => run::run(config::Protocol::Shear, &args),
        Command::Relax(args) => run::run(config::Protocol::Relax, &args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Validate(args) => validate::run(&args),
        Command::Collapse(args) => fit::run_collapse(&args),
        Command::Mapping(args) => fit::run_mapping(&args),
        Command::Relaxation(args) => fit::run_relaxation(&args),
        Command::PlotTable(args) => plot_table::run(&args),
        Command::Backends => {
            println!(
                "backends compiled in: {}",
                spherojam_backends::BackendKind::all().map(|k| k.name()).join(", ")
            );
            println!("instruction set: {}", run::instruction_set());
            println!("simd lanes: {}", spherojam_backends::simd_description());
            println!(
                "threads available: {}",
                std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
            );
            Ok(())
        }
        Command::Collect(args) => collect::run(&args),
        Command::Plot(args) => plot::run(&args),
        Command::Config(args) => {
            if args.print_default {
                print!("{}", params::default_toml());
                Ok(())
            } else {
                Err(error::CliError::Input("spherojam config: use --print-default".into()))
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("spherojam: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
