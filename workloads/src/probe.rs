//! Probes of the machine's state, to read benchmarks taken on a shared VM beside: the rate of
//! a chain of dependent divisions (set by the clock alone) and of sixteen independent
//! multiply-add chains in the engine's SIMD lanes (set by the clock and by the share of the
//! core's vector units that the thread gets: an SMT sibling's work takes from it). Each runs
//! for `seconds` on the calling thread.

use spherojam_backends::simd_backend::SimdLane;
use spherojam_core::backend::lane::Lane;
use std::hint::black_box;
use std::time::Instant;

/// What one probe measured.
#[derive(Clone, Copy, Debug)]
pub struct Probe {
    /// Dependent divisions per second.
    pub divisions: f64,
    /// Lane multiplies and adds per second (every lane of every vector counted).
    pub flops: f64,
}

impl Probe {
    /// Both probes, `seconds` each.
    pub fn run(seconds: f64) -> Self {
        Probe { divisions: divisions(seconds), flops: flops(seconds) }
    }

    /// One line: `divisions 2.05e8/s, f64x8 flops 1.06e11/s`.
    pub fn line(&self) -> String {
        format!("divisions {:.3e}/s, {} flops {:.3e}/s", self.divisions, L::NAME, self.flops)
    }
}

type L = SimdLane;

fn divisions(seconds: f64) -> f64 {
    let (mut x, y) = (1.5, black_box(1.000_000_1));
    let (t, mut n) = (Instant::now(), 0u64);
    while t.elapsed().as_secs_f64() < seconds {
        for _ in 0..100_000 {
            x = y / x + 0.5;
        }
        n += 100_000;
    }
    black_box(x);
    n as f64 / t.elapsed().as_secs_f64()
}

/// Sixteen chains: more than the vector units overlap, so their throughput sets the rate.
fn flops(seconds: f64) -> f64 {
    let (m, c) = (L::splat(black_box(0.999_999_9)), L::splat(black_box(1e-7)));
    let mut a: [L; 16] = core::array::from_fn(|k| L::splat(1.0 + k as f64 * 1e-3));
    let (t, mut n) = (Instant::now(), 0u64);
    while t.elapsed().as_secs_f64() < seconds {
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
