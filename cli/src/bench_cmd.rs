//! `spherojam bench`: the engine workloads of the criterion benches without criterion, as a
//! table of backend x N with particle-steps per second, listed pairs and contacts per
//! particle and resident memory, for choosing a backend on an HPC node.
//!
//! States are the cached sheared steady states of `spherojam-benches` (prolate, alpha = 1.3,
//! phi = 0.66, CD, gamma_dot = 1e-4), generated on first use under `target/bench-states/`.

use crate::error::CliError;
use serde_json::json;
use spherojam_backends::BackendKind;
use spherojam_benches::{Packing, bench_simulation};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `spherojam bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Particle numbers, comma separated.
    #[arg(long, default_value = "64,1024,16384")]
    pub n: String,
    /// Backends, comma separated, or `all`.
    #[arg(long, default_value = "all")]
    pub backend: String,
    /// Threads for parallel backends (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Packing: prolate or oblate.
    #[arg(long, default_value = "prolate")]
    pub packing: String,
    /// Minimum seconds of stepping per measurement.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Use the seeded random start instead of the cached sheared state (no pre-shearing;
    /// for memory checks at large N, e.g. --n 1000000 --fresh).
    #[arg(long)]
    pub fresh: bool,
    /// Also write the table as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn memory_kib(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn fresh_simulation(
    packing: Packing,
    n: usize,
    kind: BackendKind,
    threads: usize,
) -> Result<spherojam_core::simulation::Simulation, CliError> {
    use spherojam_core::force::Model;
    use spherojam_core::integrate::{DEFAULT_DT, Dynamics};
    use spherojam_core::neighbor::{DEFAULT_SKIN, NeighborList};
    use spherojam_core::setup::{Mixture, sheared_mixture};
    let (alpha, phi) = packing.params();
    let (sys, state) = sheared_mixture(
        &Mixture::new(n, phi, alpha),
        Model::default(),
        spherojam_benches::BENCH_RATE,
        2017,
    )
    .map_err(|e| CliError::Input(e.to_string()))?;
    spherojam_core::simulation::Simulation::new(
        sys,
        state,
        NeighborList::new(DEFAULT_SKIN),
        kind.make(threads),
        DEFAULT_DT,
        Dynamics::Inertial,
    )
    .map_err(|e| CliError::Input(e.to_string()))
}

/// Runs the command.
pub fn run(a: &BenchArgs) -> Result<(), CliError> {
    let ns: Vec<usize> =
        a.n.split(',')
            .map(|x| {
                x.trim().parse::<usize>().map_err(|_| {
                    CliError::Input(format!(
                        "--n must be a comma-separated list of particle numbers, got {}",
                        a.n
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
    if ns.iter().any(|&n| !(64..=crate::config::MAX_PARTICLES).contains(&n)) {
        return Err(CliError::Input(format!(
            "--n values must be in [64, {}] (smaller boxes cannot hold the list cutoff)",
            crate::config::MAX_PARTICLES
        )));
    }
    let kinds: Vec<BackendKind> = if a.backend == "all" {
        BackendKind::all().to_vec()
    } else {
        a.backend
            .split(',')
            .map(|b| b.trim().parse::<BackendKind>().map_err(CliError::Input))
            .collect::<Result<_, _>>()?
    };
    let packing = match a.packing.as_str() {
        "prolate" => Packing::Prolate,
        "oblate" => Packing::Oblate,
        p => return Err(CliError::Input(format!("--packing must be prolate or oblate, got {p}"))),
    };
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        return Err(CliError::Input(format!("--seconds must be > 0, got {}", a.seconds)));
    }
    println!(
        "spherojam bench: {} packing, instruction set {}, threads {}",
        packing.name(),
        crate::run::instruction_set(),
        if a.threads == 0 { "all".to_string() } else { a.threads.to_string() }
    );
    println!(
        "{:<12} {:>7} {:>16} {:>12} {:>10} {:>10} {:>12}",
        "backend", "N", "particle-steps/s", "steps", "pairs/N", "contacts/N", "RSS [MiB]"
    );
    let mut rows = Vec::new();
    for &n in &ns {
        for &kind in &kinds {
            let mut sim = if a.fresh {
                fresh_simulation(packing, n, kind, a.threads)?
            } else {
                bench_simulation(packing, n, kind, a.threads)
            };
            for _ in 0..3 {
                sim.step().map_err(|e| CliError::Input(e.to_string()))?;
            }
            let start = Instant::now();
            let mut steps = 0u64;
            while start.elapsed().as_secs_f64() < a.seconds || steps < 5 {
                sim.step().map_err(|e| CliError::Input(e.to_string()))?;
                steps += 1;
            }
            let rate = (steps as f64 * n as f64) / start.elapsed().as_secs_f64();
            let pairs = sim.list.pairs().len() as f64 / n as f64;
            let contacts =
                sim.list.pairs().iter().filter(|e| e.in_contact()).count() as f64 / n as f64;
            let rss = memory_kib("VmRSS:").map(|k| k as f64 / 1024.0).unwrap_or(f64::NAN);
            println!(
                "{:<12} {:>7} {:>16.3e} {:>12} {:>10.2} {:>10.2} {:>12.1}",
                kind.name(),
                n,
                rate,
                steps,
                pairs,
                contacts,
                rss
            );
            rows.push(json!({"backend": kind.name(), "n": n, "particle_steps_per_s": rate, "steps": steps, "pairs_per_particle": pairs, "contacts_per_particle": contacts, "rss_mib": rss}));
        }
    }
    let peak = memory_kib("VmHWM:").map(|k| k as f64 / 1024.0).unwrap_or(f64::NAN);
    println!("peak resident memory of the whole run: {peak:.1} MiB");
    if let Some(p) = &a.json {
        let v = json!({"instruction_set": crate::run::instruction_set(), "packing": packing.name(), "threads": a.threads, "rows": rows, "peak_rss_mib": peak});
        std::fs::write(p, serde_json::to_string_pretty(&v).expect("json") + "\n")
            .map_err(|source| CliError::Write { path: p.clone(), source })?;
    }
    Ok(())
}
