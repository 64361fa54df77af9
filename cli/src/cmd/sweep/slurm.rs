//! The SLURM job-array script of a sweep: resources from the `[slurm]` table and every path
//! quoted for the shell and for `#SBATCH` lines.

use crate::error::CliError;
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::Path;

use super::Sweep;

/// The `[slurm]` table of a spec: resources of each task of the job array.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Slurm {
    /// CPUs per task (`--cpus-per-task`, and the `--threads` of its run); default 1.
    pub cpus_per_task: Option<u32>,
    /// Wall-clock limit (`--time`, e.g. "02:00:00").
    pub time: Option<String>,
    /// Memory (`--mem`, e.g. "2G").
    pub mem: Option<String>,
    /// Partition (`--partition`).
    pub partition: Option<String>,
    /// Account (`--account`).
    pub account: Option<String>,
    /// Further `#SBATCH` lines, verbatim (e.g. "--qos=normal").
    #[serde(default)]
    pub extra: Vec<String>,
}

/// `s` as one word for bash: single-quoted, each `'` written as `'\''`.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// `s` as one argument of an `#SBATCH` line, whose parser (not a shell) takes `"..."` as
/// quotes and `\` as an escape: in double quotes, `"` and `\` escaped.
fn sbatch_quote(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', r"\\").replace('"', r#"\""#))
}

/// A path for the text of the script: lossless, or a clear error.
fn utf8_path<'a>(p: &'a Path, what: &str) -> Result<&'a str, CliError> {
    let s = p.to_str().ok_or_else(|| {
        CliError::Input(format!(
            "the {what} path {} is not valid UTF-8: move the sweep to a plainly named directory",
            p.display()
        ))
    })?;
    if s.contains(['\n', '\r']) {
        return Err(CliError::Input(format!(
            "the {what} path {s:?} holds a line break, which no SLURM script can carry: rename it"
        )));
    }
    Ok(s)
}

/// The job-array script of the sweep, and the log directory it writes to (created here, since
/// SLURM opens each task's output file before the script runs).
pub(super) fn slurm_script(sweep: &Sweep, spec: &Path) -> Result<String, CliError> {
    let exe =
        std::env::current_exe().map_err(|source| CliError::read("spherojam executable", source))?;
    let spec =
        std::fs::canonicalize(spec).map_err(|source| CliError::read(spec.to_path_buf(), source))?;
    let dir = std::path::absolute(&sweep.dir).unwrap_or(sweep.dir.clone());
    let logs = dir.join("slurm-logs");
    let (exe_s, spec_s, logs_s) =
        (utf8_path(&exe, "executable")?, utf8_path(&spec, "spec")?, utf8_path(&logs, "log")?);
    std::fs::create_dir_all(&logs).map_err(|source| CliError::write(logs.clone(), source))?;
    let sl = &sweep.slurm;
    let cpus = sl.cpus_per_task.unwrap_or(1);
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# SLURM job array of a spherojam sweep: {} points, task k runs point k.",
        sweep.points.len()
    );
    let _ = writeln!(s, "#SBATCH --job-name=spherojam-sweep");
    let _ = writeln!(s, "#SBATCH --array=0-{}", sweep.points.len().saturating_sub(1));
    let _ = writeln!(s, "#SBATCH --cpus-per-task={cpus}");
    for (flag, v) in [
        ("time", &sl.time),
        ("mem", &sl.mem),
        ("partition", &sl.partition),
        ("account", &sl.account),
    ] {
        if let Some(v) = v {
            let _ = writeln!(s, "#SBATCH --{flag}={}", sbatch_quote(v.trim()));
        }
    }
    for line in &sl.extra {
        let _ = writeln!(s, "#SBATCH {}", line.trim());
    }
    // `%` starts a filename pattern of SLURM's; `%%` is a literal one.
    let out = format!("{}/slurm-%A_%a.out", logs_s.replace('%', "%%"));
    let _ = writeln!(s, "#SBATCH --output={}", sbatch_quote(&out));
    let _ = writeln!(s, "set -euo pipefail");
    let _ = writeln!(
        s,
        "exec {} sweep {} --task \"${{SLURM_ARRAY_TASK_ID}}\" --threads \"${{SLURM_CPUS_PER_TASK:-{cpus}}}\" --quiet",
        shell_quote(exe_s),
        shell_quote(spec_s)
    );
    Ok(s)
}
