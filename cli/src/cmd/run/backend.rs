//! The backend of a run: the configured one, or for `auto` the fastest on the run's own state.

use spherojam_backends::BackendKind;
use spherojam_core::Simulation;
use std::time::Instant;

/// Installs the configured backend; `auto` times force evaluations of the run's own state
/// with each compiled backend (the median of three to seven, after three to warm up) and
/// keeps the fastest. Backends are bit-identical, so the
/// choice changes speed only, never results.
pub fn choose_backend(
    sim: &mut Simulation,
    name: &str,
    threads: usize,
    quiet: bool,
) -> &'static str {
    let kind = if name == "auto" {
        let mut best: Option<(BackendKind, f64)> = None;
        let mut report = Vec::new();
        for kind in BackendKind::all() {
            sim.set_backend(kind.make(threads));
            // Three evaluations wake the pool's threads and fill the buffers; then the median
            // of three to seven, timed one by one (seven unless that takes over 30 ms), so that
            // one preempted or cold evaluation does not decide.
            // Timed where the steps run (on the pool's thread for the rayon backends).
            let mut times = sim.on_entry(|sim| {
                let mut times = Vec::new();
                let start = Instant::now();
                for k in 0.. {
                    let timed = times.len();
                    if timed >= 7 || (timed >= 3 && start.elapsed().as_secs_f64() > 0.03) {
                        break;
                    }
                    let t = Instant::now();
                    sim.invalidate_forces();
                    let _ = sim.forces();
                    if k >= 3 {
                        times.push(t.elapsed().as_secs_f64());
                    }
                }
                times
            });
            times.sort_by(f64::total_cmp);
            let per = times[times.len() / 2];
            report.push(format!("{} {:.3} ms", kind.name(), 1e3 * per));
            if best.is_none_or(|(_, b)| per < b) {
                best = Some((kind, per));
            }
        }
        let kind = best.map(|b| b.0).unwrap_or(BackendKind::Serial);
        if !quiet {
            eprintln!(
                "spherojam: backend auto chose {} (per force evaluation: {})",
                kind.name(),
                report.join(", ")
            );
        }
        kind
    } else {
        name.parse().unwrap_or(BackendKind::Serial)
    };
    sim.set_backend(kind.make(threads));
    kind.name()
}
