//! Two probes of the machine's state, for reading benchmarks taken on a shared VM: the rate
//! of a chain of dependent divisions (set by the clock alone) and the rate of sixteen
//! independent multiply-add chains in SIMD lanes (set by the clock and by the share of the
//! core's vector units this thread gets: an SMT sibling's work takes from it).
//! `cargo run --release -p spherojam-benches --example vmprobe -- [ROUNDS]`; build natively
//! (benches/README.md) for the lanes of the engine's native build.
use spherojam_backends::simd_backend::SimdLane;
use spherojam_core::backend::lane::Lane;
use std::hint::black_box;
use std::time::Instant;

/// Seconds per probe.
const SECONDS: f64 = 0.4;

/// Dependent divisions per second.
fn latency() -> f64 {
    let (mut x, y) = (1.5, black_box(1.000_000_1));
    let (t, mut n) = (Instant::now(), 0u64);
    while t.elapsed().as_secs_f64() < SECONDS {
        for _ in 0..100_000 {
            x = y / x + 0.5;
        }
        n += 100_000;
    }
    black_box(x);
    n as f64 / t.elapsed().as_secs_f64()
}

/// Lane multiplies and adds per second (each lane of each vector counted), from 16
/// independent chains: more than the vector units can overlap, so their throughput, not
/// their latency, sets the rate.
fn throughput() -> f64 {
    let (m, c) = (L::splat(black_box(0.999_999_9)), L::splat(black_box(1e-7)));
    let mut a: [L; 16] = core::array::from_fn(|k| L::splat(1.0 + k as f64 * 1e-3));
    let (t, mut n) = (Instant::now(), 0u64);
    while t.elapsed().as_secs_f64() < SECONDS {
        for _ in 0..10_000 {
            for v in &mut a {
                *v = *v * m + c;
            }
        }
        n += 10_000;
    }
    black_box(a);
    (n * 16 * 2 * L::LANES as u64) as f64 / t.elapsed().as_secs_f64()
}

type L = SimdLane;

fn main() {
    let rounds: usize = std::env::args().nth(1).map_or(3, |x| x.parse().expect("rounds"));
    for _ in 0..rounds {
        println!("divisions {:.4e}/s  {} flops {:.4e}/s", latency(), L::NAME, throughput());
    }
}
