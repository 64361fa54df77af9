//! What a run directory records about its run: `run.toml` with its header, the protocol read
//! back from it, and the build's instruction set.

use crate::config::{Protocol, Resolved, RunConfig};

/// The instruction set the binary was compiled for.
pub fn instruction_set() -> &'static str {
    if cfg!(target_feature = "avx512f") {
        "avx512f"
    } else if cfg!(target_feature = "avx2") {
        "avx2"
    } else if cfg!(target_feature = "sse4.2") {
        "sse4.2"
    } else if cfg!(target_arch = "x86_64") {
        "x86-64 baseline (sse2)"
    } else if cfg!(target_arch = "aarch64") {
        "aarch64 neon"
    } else {
        "portable"
    }
}

fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86400, secs % 86400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem / 60 % 60, rem % 60)
}

/// The protocol of a run.toml that spherojam wrote: its `protocol` key, or for files written
/// before the key existed the first line (`# spherojam shear run: ...`, written by `run_toml`);
/// `None` for any other file.
pub fn run_protocol(text: &str, cfg: &RunConfig) -> Option<Protocol> {
    let named =
        |name: &str| [Protocol::Shear, Protocol::Relax].into_iter().find(|p| p.name() == name);
    if !text.starts_with("# spherojam ") {
        return None;
    }
    match &cfg.protocol {
        Some(p) => named(p),
        None => [Protocol::Shear, Protocol::Relax]
            .into_iter()
            .find(|p| text.starts_with(&format!("# spherojam {} run", p.name()))),
    }
}

pub(super) fn run_toml(res: &Resolved, backend: &str) -> String {
    let body = toml::to_string(&res.config).expect("config serialises");
    format!(
        "# spherojam {} run: rerun with `spherojam {} --config run.toml --out NEW_DIR`\n# program = \"spherojam {}\"\n# backend = \"{backend}\"\n# instruction_set = \"{}\"\n# started = \"{}\"\n{body}",
        res.protocol.name(),
        res.protocol.name(),
        env!("CARGO_PKG_VERSION"),
        instruction_set(),
        utc_now()
    )
}
