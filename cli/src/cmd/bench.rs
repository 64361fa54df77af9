//! `spherojam bench`: the engine workloads of the criterion benches without criterion, as a
//! table of backend x N with particle-steps per second, listed pairs and contacts per
//! particle and resident memory, for choosing a backend on an HPC node; and a second table of
//! what a step does: the pair pipeline's counters on the state (prefilter survivors, contacts,
//! evaluations per candidate and per vector, idle lanes), list rebuilds per 1000 steps, and
//! the time of a step split into force evaluation, list upkeep and the integrator. Before
//! and after the tables it probes the machine's state on the calling thread
//! ([`spherojam_workloads::probe`]: the clock, and the share of the vector units), since a
//! shared VM's speed changes within minutes.
//!
//! States are the cached sheared steady states of `spherojam-workloads` (prolate, alpha = 1.3,
//! phi = 0.66, CD, gamma_dot = 1e-4), generated on first use under the cache directory (`SPHEROJAM_CACHE`, else
//! `$XDG_CACHE_HOME/spherojam` or `~/.cache/spherojam`).

use crate::error::CliError;
use serde_json::json;
use spherojam_backends::BackendKind;
use spherojam_backends::simd_backend::SimdLane;
use spherojam_core::Simulation;
use spherojam_core::backend::lane::Lane;
use spherojam_core::backend::{Frames, SpheroidFrames};
use spherojam_core::backend::{Pipeline, PipelineStats, STAGES};
use spherojam_core::math::Vec3;
use spherojam_workloads::probe::Probe;
use spherojam_workloads::{Packing, bench_simulation};
use std::path::PathBuf;
use std::time::Instant;

/// Seconds of each machine-state probe (two probes before the tables, two after).
const PROBE_SECONDS: f64 = 0.25;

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
    /// Cache the bench states under DIR/bench-states [SPHEROJAM_CACHE, else
    /// $XDG_CACHE_HOME/spherojam or ~/.cache/spherojam].
    #[arg(long, value_name = "DIR")]
    pub cache: Option<PathBuf>,
}

/// Nanoseconds since the first call (the pipeline's stage clock).
fn clock_ns() -> u64 {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_nanos() as u64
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
) -> Result<spherojam_core::Simulation, CliError> {
    use spherojam_core::Model;
    use spherojam_core::{DEFAULT_DT, Dynamics};
    use spherojam_core::{DEFAULT_SKIN, NeighborList};
    use spherojam_core::{Mixture, sheared_mixture};
    let (alpha, phi) = packing.params();
    let (sys, state) = sheared_mixture(
        &Mixture::new(n, phi, alpha),
        Model::default(),
        spherojam_workloads::BENCH_RATE,
        2017,
    )?;
    let mut sim = spherojam_core::Simulation::new(
        sys,
        state,
        NeighborList::new(DEFAULT_SKIN),
        kind.make(threads),
        DEFAULT_DT,
        Dynamics::Inertial,
    )?;
    sim.set_sampling(spherojam_workloads::BENCH_SAMPLE_EVERY, u64::MAX);
    Ok(sim)
}

/// Runs the command.
pub fn run(a: &BenchArgs) -> Result<(), CliError> {
    if let Some(d) = &a.cache {
        spherojam_workloads::use_cache_dir(d.clone());
    }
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
    if ns.iter().any(|&n| !(64..=crate::params::MAX_PARTICLES).contains(&n)) {
        return Err(CliError::Input(format!(
            "--n values must be in [64, {}] (smaller boxes cannot hold the list cutoff)",
            crate::params::MAX_PARTICLES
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
        crate::cmd::run::instruction_set(),
        if a.threads == 0 { "all".to_string() } else { a.threads.to_string() }
    );
    // The machine's state beside the table: a shared VM's speed changes within minutes.
    let before = Probe::run(PROBE_SECONDS);
    println!("machine before: {}", before.line());
    println!(
        "{:<12} {:>7} {:>16} {:>12} {:>10} {:>10} {:>12}",
        "backend", "N", "particle-steps/s", "steps", "pairs/N", "contacts/N", "RSS [MiB]"
    );
    let mut rows = Vec::new();
    let mut stages = Vec::new();
    for &n in &ns {
        for &kind in &kinds {
            let mut sim = if a.fresh {
                fresh_simulation(packing, n, kind, a.threads)?
            } else {
                bench_simulation(packing, n, kind, a.threads)
            };
            // Steps in batches, as a run takes them between samples.
            let batch = (1_000_000 / n as u64).clamp(1, 100);
            sim.steps(3)?;
            let (start, builds) = (Instant::now(), sim.list.builds());
            let mut steps = 0u64;
            while start.elapsed().as_secs_f64() < a.seconds || steps < 5 {
                sim.steps(batch)?;
                steps += batch;
            }
            let rate = (steps as f64 * n as f64) / start.elapsed().as_secs_f64();
            let rebuilds = 1000.0 * (sim.list.builds() - builds) as f64 / steps as f64;
            stages.push(Stages::measure(&mut sim, kind.name(), n as f64 / rate, rebuilds));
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
    let after = Probe::run(PROBE_SECONDS);
    println!("machine after:  {}", after.line());
    let peak = memory_kib("VmHWM:").map(|k| k as f64 / 1024.0).unwrap_or(f64::NAN);
    println!("peak resident memory of the whole run: {peak:.1} MiB");
    println!(
        "\nper step ({} lanes): pipeline counters on the bench state, rebuilds, times [us]",
        SimdLane::LANES
    );
    println!(
        "{:<12} {:>7} {:>7} {:>7} {:>8} {:>8} {:>7} {:>7} {:>9} {:>9} {:>8} {:>8}",
        "backend",
        "N",
        "cand/N",
        "cont/N",
        "ev/cand",
        "ev/vec",
        "idle-s",
        "idle-a",
        "reb/1000",
        "force",
        "list",
        "integr."
    );
    for s in &stages {
        s.print();
    }
    println!(
        "\nthe pair pipeline ({} lanes, one thread, the mean of five passes) by stage [us per pass]",
        SimdLane::LANES
    );
    print!("{:<12} {:>7}", "backend", "N");
    STAGES.iter().for_each(|name| print!(" {name:>10}"));
    println!();
    for s in stages.iter().filter(|s| s.stats.is_some()) {
        print!("{:<12} {:>7}", s.backend, s.n);
        s.stats.unwrap_or_default().nanos.iter().for_each(|&x| print!(" {:>10.1}", x as f64 / 1e3));
        println!();
    }
    if let Some(p) = &a.json {
        let stages: Vec<_> = stages.iter().map(Stages::json).collect();
        let probe =
            |p: &Probe| json!({"divisions_per_s": p.divisions, "lane_flops_per_s": p.flops});
        let machine = json!({"before": probe(&before), "after": probe(&after)});
        let v = json!({"instruction_set": crate::cmd::run::instruction_set(), "packing": packing.name(), "threads": a.threads, "machine": machine, "rows": rows, "stages": stages, "peak_rss_mib": peak});
        std::fs::write(p, serde_json::to_string_pretty(&v).expect("json") + "\n")
            .map_err(|source| CliError::write(p.clone(), source))?;
    }
    Ok(())
}

/// The second table of `spherojam bench`: what one step of a bench state does.
struct Stages {
    backend: &'static str,
    n: usize,
    stats: Option<PipelineStats>,
    rebuilds_per_1000: f64,
    /// Seconds per step: force evaluation, list upkeep (a build times the builds per step),
    /// and the rest (the integrator's loops), from the measured step time.
    force: f64,
    list: f64,
    integrator: f64,
}

impl Stages {
    /// Measures `sim` after its timed steps, whose time per step was `step` seconds.
    fn measure(sim: &mut Simulation, backend: &'static str, step: f64, rebuilds: f64) -> Self {
        let n = sim.state.len();
        // The pipeline's counters on this state, with the SIMD lanes of this build.
        // The counters of one pass, and the stage times of the mean of five passes on one
        // thread, each from the list's warm starts, scattering into per-particle sums as the
        // simd backend does.
        const PASSES: u64 = 5;
        let stats = sim.sys.species.all_spheroids().then(|| {
            let mut frames = SpheroidFrames::default();
            frames.prepare(&sim.sys.species, &sim.state);
            let (mut f, mut t) = (vec![Vec3::zeros(); n], vec![Vec3::zeros(); n]);
            let mut pass = |pipeline: &mut Pipeline| {
                let mut pairs = sim.list.pairs().to_vec();
                let (st, sp) = (&sim.state, &sim.sys);
                pipeline.run::<SimdLane>(&frames.0, sp, st, &mut pairs, |_, i, j, p| {
                    let (i, j) = (i as usize, j as usize);
                    (f[i], t[i]) = (f[i] + p.f_i, t[i] + p.tau_i);
                    (f[j], t[j]) = (f[j] - p.f_i, t[j] + p.tau_j);
                });
            };
            let (mut counted, mut timed) = (Pipeline::default(), Pipeline::default());
            counted.count();
            pass(&mut counted);
            timed.count_with_clock(clock_ns);
            (0..PASSES).for_each(|_| pass(&mut timed));
            let mut s = counted.stats().expect("counting");
            s.nanos = timed.stats().expect("counting").nanos.map(|x| x / PASSES);
            s
        });
        // Force evaluations and list builds where the steps run (their median of five).
        let median = |sim: &mut Simulation, f: fn(&mut Simulation)| {
            let mut t: Vec<f64> = (0..5)
                .map(|_| {
                    sim.on_entry(|s| {
                        let start = Instant::now();
                        f(s);
                        start.elapsed().as_secs_f64()
                    })
                })
                .collect();
            t.sort_by(f64::total_cmp);
            t[2]
        };
        let force = median(sim, |s| {
            s.invalidate_forces();
            let _ = s.forces();
        });
        let list = median(sim, |s| s.rebuild_list()) * rebuilds / 1000.0;
        let integrator = (step - force - list).max(0.0);
        Stages { backend, n, stats, rebuilds_per_1000: rebuilds, force, list, integrator }
    }

    fn per_particle(&self, x: u64) -> f64 {
        x as f64 / self.n as f64
    }

    fn print(&self) {
        let us = |t: f64| t * 1e6;
        let (cand, cont, ev, evv, idle_s, idle_a) = match &self.stats {
            Some(s) => (
                self.per_particle(s.candidates),
                self.per_particle(s.contacts),
                s.evaluations as f64 / s.candidates.max(1) as f64,
                s.vector_evaluations as f64 / s.solve_vectors.max(1) as f64,
                s.idle_solve(),
                s.idle_assembly(),
            ),
            None => (f64::NAN, f64::NAN, f64::NAN, f64::NAN, f64::NAN, f64::NAN),
        };
        println!(
            "{:<12} {:>7} {:>7.2} {:>7.2} {:>8.2} {:>8.2} {:>7.3} {:>7.3} {:>9.2} {:>9.1} {:>8.1} {:>8.1}",
            self.backend,
            self.n,
            cand,
            cont,
            ev,
            evv,
            idle_s,
            idle_a,
            self.rebuilds_per_1000,
            us(self.force),
            us(self.list),
            us(self.integrator)
        );
    }

    fn json(&self) -> serde_json::Value {
        let s = self.stats.unwrap_or_default();
        json!({
            "backend": self.backend, "n": self.n,
            "listed_per_particle": self.per_particle(s.listed),
            "candidates_per_particle": self.per_particle(s.candidates),
            "contacts_per_particle": self.per_particle(s.contacts),
            "evaluations_per_candidate": s.evaluations as f64 / s.candidates.max(1) as f64,
            "evaluations_per_vector": s.vector_evaluations as f64 / s.solve_vectors.max(1) as f64,
            "idle_lanes_solve": s.idle_solve(), "idle_lanes_assembly": s.idle_assembly(),
            "lanes": s.lanes, "rebuilds_per_1000_steps": self.rebuilds_per_1000,
            "force_s_per_step": self.force, "list_s_per_step": self.list,
            "integrator_s_per_step": self.integrator,
            "pipeline_s_per_pass": STAGES.iter().zip(s.nanos).map(|(k, x)| (k.to_string(), json!(x as f64 * 1e-9))).collect::<serde_json::Map<_, _>>(),
        })
    }
}
