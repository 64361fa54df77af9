//! Refactors change no output: a short shear (GSD, per-particle output), a short relax, a
//! two-point sweep, their collected table and the collapse and mapping fits
//! (`golden/make.sh`) give files whose FNV-1a 64 hashes are those of `golden/expected.txt`,
//! written from the engine at commit 1eee5ab (before the analysis and io crates); `run.toml`
//! and the checkpoints (which hold its text) were re-recorded when `protocol` became a key of
//! it, every other file unchanged since. Lines of
//! `run.toml` that record when and on which instruction set a run started are left out. The
//! contract holds on one platform (the math library's `sin`, `cos`, `exp` enter the bits).
//!
//! To rewrite `expected.txt` after an intended change of output, run this test with
//! `SPHEROJAM_GOLDEN_BLESS=1` (and `SPHEROJAM_GOLDEN_BIN=PATH` for another binary), and say
//! why in the commit.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fnv(data: &[u8]) -> u64 {
    data.iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// The bytes compared: `run.toml` without its start time and instruction set.
fn content(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    if path.file_name().is_some_and(|n| n == "run.toml") {
        let text = String::from_utf8(bytes).unwrap();
        let kept: Vec<&str> = text
            .lines()
            .filter(|l| !l.starts_with("# started") && !l.starts_with("# instruction_set"))
            .collect();
        return kept.join("\n").into_bytes();
    }
    bytes
}

fn files(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(root, &p, out);
        } else {
            out.push(p.strip_prefix(root).unwrap().to_path_buf());
        }
    }
}

#[test]
fn outputs_are_byte_identical_to_the_recorded_ones() {
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let bin = std::env::var("SPHEROJAM_GOLDEN_BIN")
        .unwrap_or_else(|_| env!("CARGO_BIN_EXE_spherojam").to_string());
    let dir = std::env::temp_dir().join(format!("spherojam-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let status = Command::new("bash").arg(here.join("make.sh")).arg(&bin).arg(&dir).status();
    assert!(status.unwrap().success(), "golden/make.sh failed");
    let mut names = Vec::new();
    files(&dir, &dir, &mut names);
    names.sort();
    let got: Vec<String> = names
        .iter()
        .map(|n| format!("{:016x} {}", fnv(&content(&dir.join(n))), n.display()))
        .collect();
    std::fs::remove_dir_all(&dir).unwrap();
    let expected_path = here.join("expected.txt");
    if std::env::var_os("SPHEROJAM_GOLDEN_BLESS").is_some() {
        std::fs::write(&expected_path, got.join("\n") + "\n").unwrap();
        return;
    }
    let expected = std::fs::read_to_string(&expected_path).unwrap();
    let expected: Vec<&str> = expected.lines().collect();
    let differ: Vec<String> = expected
        .iter()
        .filter(|e| !got.iter().any(|g| g == *e))
        .map(|e| format!("expected {e}"))
        .chain(got.iter().filter(|g| !expected.contains(&g.as_str())).map(|g| format!("got {g}")))
        .collect();
    assert!(differ.is_empty(), "outputs changed:\n{}", differ.join("\n"));
    assert!(expected.len() >= 30, "the recorded set is too small: {}", expected.len());
}
