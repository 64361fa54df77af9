//! The machine-state probes of `spherojam_workloads::probe`, `ROUNDS` times (default 3):
//! `cargo run --release -p spherojam-benches --example vmprobe -- [ROUNDS]`; build natively
//! (benches/README.md) for the lanes of the engine's native build.
use spherojam_workloads::probe::Probe;

fn main() {
    let rounds: usize = std::env::args().nth(1).map_or(3, |x| x.parse().expect("rounds"));
    for _ in 0..rounds {
        println!("{}", Probe::run(0.4).line());
    }
}
