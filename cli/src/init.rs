//! Starting a run from a state on disk (`--init FILE`, TOML key `init`): the last frame of an
//! extended XYZ file (written by spherojam, OVITO or ASE; see [`spherojam_io::xyz::parse`]), of a GSD
//! file in HOOMD's schema ([`spherojam_io::gsd::read_last_frame`]; single precision, so not the
//! parent's state bit for bit), a checkpoint file (`checkpoint.bin`: its state bit for bit,
//! with the box and strain of its run), or the final state of a finished run directory (the last frame of its `snapshots.xyz`, which is
//! that state bit for bit). The particle count, the box, the strain and the packing fraction
//! come from the file; the species must be the run's (`small`, `big`, `typeK`) with the run's
//! semi-axes. Particles without velocities start on the affine flow.

use crate::error::CliError;
use spherojam_core::LeesEdwards;
use spherojam_core::SpeciesTable;
use spherojam_core::State;
use spherojam_core::Vec3;
use spherojam_io::xyz;
use std::path::{Path, PathBuf};

/// A starting state read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct InitState {
    /// Where it was read from (a file or a run directory).
    pub source: PathBuf,
    /// Box lengths `(L_x, L_y, L_z)`.
    pub lengths: Vec3,
    /// Strain of the frame (its `Strain` key, else `LE_offset / L_y` from the cell).
    pub strain: f64,
    /// Particles.
    pub state: State,
    /// Semi-axes per particle (zero where the file has none).
    pub shapes: Vec<Vec3>,
    /// Whether the file had velocities (else the run puts them on the affine flow).
    pub has_velocities: bool,
}

/// The text of the last frame of an extended XYZ text (frames are skipped by their counts,
/// so a long trajectory is not parsed whole).
fn last_frame(text: &str) -> Result<&str, String> {
    let mut rest = text;
    let mut last = None;
    let mut line_no = 1;
    while !rest.trim().is_empty() {
        let start = rest;
        let (count, _) = rest.split_once('\n').unwrap_or((rest, ""));
        let n: usize = count.trim().parse().map_err(|_| {
            let shown: String = count.chars().take(40).collect();
            format!("line {line_no}: expected a particle count, got {shown:?}")
        })?;
        for _ in 0..n + 2 {
            rest = rest.split_once('\n').map(|(_, r)| r).ok_or("truncated frame")?;
        }
        if n == 0 {
            return Err(format!("line {line_no}: a frame without particles"));
        }
        line_no += n + 2;
        last = Some(&start[..start.len() - rest.len()]);
    }
    last.ok_or_else(|| "no frame in the file".into())
}

/// Reads the starting state of `path` (module doc).
pub fn read(path: &Path) -> Result<InitState, CliError> {
    let file = if path.is_dir() {
        if !path.join(spherojam_io::summary::SUMMARY).exists() {
            return Err(CliError::Input(format!(
                "init: {} is not a finished run (no summary.json): finish it first with --resume, or give a snapshot file",
                path.display()
            )));
        }
        path.join(crate::cmd::run::SNAPSHOTS)
    } else {
        path.to_path_buf()
    };
    let bytes = std::fs::read(&file).map_err(|source| CliError::read(file.clone(), source))?;
    if bytes.starts_with(&0x65DF_65DF_65DF_65DFu64.to_le_bytes()) {
        return from_gsd(path, &file, &bytes);
    }
    if bytes.starts_with(spherojam_io::checkpoint::MAGIC) {
        return from_checkpoint(path, &file, &bytes);
    }
    let text = String::from_utf8(bytes).map_err(|_| {
        CliError::Input(format!(
            "init: {}: neither UTF-8 text (extended XYZ) nor a GSD file",
            file.display()
        ))
    })?;
    let bad = |why: String| {
        CliError::Input(format!("init: {}: {why} (expected an extended XYZ frame)", file.display()))
    };
    let frame = xyz::parse(last_frame(&text).map_err(bad)?).map_err(bad)?.pop().expect("a frame");
    let l = frame.lattice;
    if l[1] != 0.0 || l[2] != 0.0 || l[5] != 0.0 || l[6] != 0.0 || l[7] != 0.0 {
        return Err(bad(format!(
            "the cell must be a1 = (L_x, 0, 0), a2 = (offset, L_y, 0), a3 = (0, 0, L_z), got Lattice {l:?}"
        )));
    }
    let lengths = Vec3::new(l[0], l[4], l[8]);
    let key = |k: &str| frame.keys.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
    let strain = match key("Strain") {
        Some(s) => s.parse().map_err(|_| bad(format!("Strain={s} is not a number")))?,
        None => l[3] / l[4],
    };
    let has_velocities = {
        let props = text.lines().nth(1).unwrap_or_default();
        props.contains("velo:R:3") || props.contains("momenta:R:3")
    };
    Ok(InitState {
        source: path.to_path_buf(),
        lengths,
        strain,
        state: frame.state,
        shapes: frame.shapes,
        has_velocities,
    })
}

/// The state of a checkpoint (bit for bit), with the box and strain of its run: the box of
/// the run's configuration (or of its own `init`), the strain where its step had taken it.
fn from_checkpoint(source: &Path, file: &Path, bytes: &[u8]) -> Result<InitState, CliError> {
    let ck = spherojam_io::checkpoint::decode(bytes, file)?;
    let origin = format!("init: the configuration in {}", file.display());
    let cfg = crate::config::parse_config(&ck.config_toml, &origin)?;
    // Only the state and the system are taken: a relax run's state starts a shear run too.
    let cfg = crate::config::RunConfig { protocol: None, ..cfg };
    let res = cfg.validate(crate::config::Protocol::Shear)?;
    let lengths = match &res.init {
        Some(parent) => parent.lengths,
        None => {
            let (_, boxx, _) =
                res.mixture.build(0.0).map_err(|e| CliError::Input(format!("{origin}: {e}")))?;
            boxx.lengths()
        }
    };
    let s = &ck.snap;
    // As `Simulation::strain_at`.
    let strain = s.strain_base + (s.step - s.step_base) as f64 * s.shear_rate * cfg.dt;
    let (table, _, _) =
        res.mixture.build(0.0).map_err(|e| CliError::Input(format!("{origin}: {e}")))?;
    let shapes = s
        .state
        .species
        .iter()
        .map(|&k| {
            table
                .species
                .get(k as usize)
                .map_or(Vec3::zeros(), |sp| Vec3::new(sp.shape.a, sp.shape.b, sp.shape.c))
        })
        .collect();
    Ok(InitState {
        source: source.to_path_buf(),
        lengths,
        strain,
        state: s.state.clone(),
        shapes,
        has_velocities: true,
    })
}

/// The last frame of a GSD file as a starting state.
fn from_gsd(source: &Path, file: &Path, bytes: &[u8]) -> Result<InitState, CliError> {
    let bad = |why: String| CliError::Input(format!("init: {}: {why}", file.display()));
    let f = spherojam_io::gsd::read_last_frame(bytes).map_err(bad)?;
    let mut species = Vec::with_capacity(f.typeid.len());
    for &t in &f.typeid {
        let name =
            f.types.get(t as usize).ok_or_else(|| bad(format!("typeid {t} beyond the types")))?;
        species.push(
            xyz::species_index(name)
                .ok_or_else(|| bad(format!("type {name} is not small, big or typeK")))?,
        );
    }
    let shapes = f
        .typeid
        .iter()
        .map(|&t| f.shapes.get(t as usize).copied().flatten().unwrap_or(Vec3::zeros()))
        .collect();
    // Into the Lees-Edwards cell (single precision can leave a particle just outside).
    let mut boxx = LeesEdwards::new(f.lengths, 0.0).map_err(|e| bad(e.to_string()))?;
    boxx.set_strain(f.offset / f.lengths.y);
    let n = f.pos.len();
    let mut pos = f.pos.clone();
    for p in &mut pos {
        boxx.wrap(p, &mut Vec3::zeros());
    }
    let has_velocities = f.vel.is_some();
    Ok(InitState {
        source: source.to_path_buf(),
        lengths: f.lengths,
        strain: f.strain.unwrap_or(f.offset / f.lengths.y),
        state: State {
            pos,
            vel: f.vel.unwrap_or_else(|| vec![Vec3::zeros(); n]),
            quat: f.quat,
            omega: f.omega.unwrap_or_else(|| vec![Vec3::zeros(); n]),
            species,
        },
        shapes,
        has_velocities,
    })
}

impl InitState {
    /// Checks the state against the run's species table and returns its packing fraction.
    pub fn check(&self, table: &SpeciesTable) -> Result<f64, CliError> {
        let src = self.source.display();
        let l = self.lengths;
        if !(l.min() > 0.0 && l.iter().all(|x| x.is_finite())) {
            return Err(CliError::Input(format!("init: {src}: box lengths {l:?} must be > 0")));
        }
        if self.state.len() < 2 {
            return Err(CliError::Input(format!("init: {src}: fewer than 2 particles")));
        }
        let mut volume = 0.0;
        for (i, (&s, p)) in self.state.species.iter().zip(&self.state.pos).enumerate() {
            let sp = table.species.get(s as usize).ok_or_else(|| {
                CliError::Input(format!(
                    "init: {src}: particle {i} is of species {}, but this run has {} species",
                    xyz::species_name(s),
                    table.species.len()
                ))
            })?;
            let sh = &sp.shape;
            let want = Vec3::new(sh.a, sh.b, sh.c);
            let got = self.shapes[i];
            if got != Vec3::zeros() && (got - want).norm() > 1e-9 * want.norm() {
                return Err(CliError::Input(format!(
                    "init: {src}: particle {i} ({}) has semi-axes {:?}, this run's {} species {:?}: give the file's alpha and size_ratio (or small_axes and big_axes)",
                    xyz::species_name(s),
                    [got.x, got.y, got.z],
                    xyz::species_name(s),
                    [want.x, want.y, want.z]
                )));
            }
            let inside = (0..3).all(|k| p[k] >= 0.0 && p[k] < l[k]);
            if !inside {
                return Err(CliError::Input(format!(
                    "init: {src}: particle {i} at {:?} is outside the cell [0, L) = [0, {:?}): wrap the positions into the cell first",
                    [p.x, p.y, p.z],
                    [l.x, l.y, l.z]
                )));
            }
            volume += sh.volume();
        }
        let q = &self.state.quat;
        if let Some(i) = q.iter().position(|q| (norm2(q) - 1.0).abs() > 1e-6) {
            return Err(CliError::Input(format!(
                "init: {src}: the orientation of particle {i} is not a unit quaternion"
            )));
        }
        Ok(volume / (l.x * l.y * l.z))
    }

    /// Compresses or expands the state affinely from packing fraction `from` to `to`: box
    /// lengths and positions scaled by `(from / to)^(1/3)` (the strain kept, so the image offset
    /// scales with `L_y`), velocities keeping their part relative to the affine flow of `rate`.
    pub fn rescale(&mut self, from: f64, to: f64, rate: f64) {
        let s = (from / to).cbrt();
        self.lengths *= s;
        for (p, v) in self.state.pos.iter_mut().zip(&mut self.state.vel) {
            v.x += rate * (s - 1.0) * p.y;
            *p *= s;
        }
    }

    /// The box at the frame's strain, for shear rate `rate`.
    pub fn boxx(&self, rate: f64) -> Result<LeesEdwards, CliError> {
        let mut b = LeesEdwards::new(self.lengths, rate)
            .map_err(|e| CliError::Input(format!("init: {}: {e}", self.source.display())))?;
        b.set_strain(self.strain);
        Ok(b)
    }

    /// The starting state: the file's, normalised quaternions, and velocities on the affine
    /// flow of `boxx` where the file had none.
    pub fn start(&self, boxx: &LeesEdwards) -> State {
        let mut s = self.state.clone();
        // Unit quaternions as written (spherojam's own frames) are kept bit for bit.
        for q in &mut s.quat {
            if (norm2(q) - 1.0).abs() > 1e-14 {
                *q = q.normalized();
            }
        }
        if !self.has_velocities {
            for (v, p) in s.vel.iter_mut().zip(&s.pos) {
                *v = boxx.flow_velocity(p.y);
            }
            for w in &mut s.omega {
                *w = Vec3::new(0.0, 0.0, -0.5 * boxx.shear_rate);
            }
        }
        s
    }
}

fn norm2(q: &spherojam_core::Quat) -> f64 {
    q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z
}
