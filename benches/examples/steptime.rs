//! Step timing for A/B comparisons on a noisy machine: the best of several repetitions of
//! stepping a cached bench state (prolate), so that two builds alternated in the same minutes
//! can be compared. The steps of a repetition run as one batch
//! (`spherojam_core::Simulation::steps`, as a run takes them between samples). `cargo run --release -p spherojam-benches --example steptime -- N BACKEND
//! THREADS [REPS]`; `STEPS` sets the steps per repetition (default 2e6 / N).
use spherojam_backends::BackendKind;
use spherojam_workloads::{Packing, bench_simulation};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        eprintln!("usage: steptime N BACKEND THREADS [REPS]");
        std::process::exit(2);
    }
    let n: usize = a[1].parse().expect("N");
    let kind: BackendKind = a[2].parse().expect("backend");
    let threads: usize = a[3].parse().expect("threads");
    let reps: usize = a.get(4).map_or(15, |x| x.parse().expect("reps"));
    let steps =
        std::env::var("STEPS").map(|s| s.parse().expect("STEPS")).unwrap_or((2_000_000 / n).max(5));
    let mut sim = bench_simulation(Packing::Prolate, n, kind, threads);
    sim.steps(steps as u64).expect("steps");
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        sim.steps(steps as u64).expect("steps");
        best = best.min(t.elapsed().as_secs_f64() / (steps * n) as f64);
    }
    println!("{} N={n} threads={threads} best {:.4e} particle-steps/s", a[2], 1.0 / best);
}
