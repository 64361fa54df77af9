//! Checkpoints: the exact state of a run, written atomically (temporary file, flush, fsync,
//! rename), with a format version and a checksum, the newest two kept.
//!
//! Layout (little endian): magic `SPHJCKPT`, format version `u32`, payload length `u64`,
//! payload, FNV-1a 64 checksum of the payload `u64`. The payload holds the resolved
//! configuration (TOML text), the byte lengths of the output files at the checkpoint, the run
//! counters, every bit of the state and the neighbour list, and the forces the next step
//! starts from (version 2; inertial runs evaluate them with predicted velocities, so they are
//! part of the state), and the lengths of the GSD trajectory's frames and of `contacts.csv`
//! (version 3; version 2 files are read with none).

use crate::error::IoError;
use spherojam_core::Snapshot;
use spherojam_core::State;
use spherojam_core::{ForceOutput, ForceTotals};
use spherojam_core::{ListState, PairEntry};
use spherojam_core::{Mat3, Quat, Vec3};
use std::io::Write;
use std::path::{Path, PathBuf};

/// First bytes of every checkpoint file.
pub const MAGIC: &[u8; 8] = b"SPHJCKPT";
/// Format version of the checkpoint files.
pub const VERSION: u32 = 3;
/// File name of the newest checkpoint.
pub const LATEST: &str = "checkpoint.bin";
/// File name of the one before.
pub const PREVIOUS: &str = "checkpoint.prev.bin";

/// What a checkpoint holds besides the simulation snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The resolved configuration, as in `run.toml`.
    pub config_toml: String,
    /// Byte length of `timeseries.csv` at the checkpoint.
    pub timeseries_len: u64,
    /// Byte length of `snapshots.xyz`.
    pub snapshots_len: u64,
    /// End of the frames of `trajectory.gsd` ([`crate::gsd::Trajectory::data_end`]; 0: none).
    pub trajectory_len: u64,
    /// Byte length of `contacts.csv` (0: none).
    pub contacts_len: u64,
    /// Whether the run had finished.
    pub finished: bool,
    /// Simulation snapshot.
    pub snap: Snapshot,
}

impl Checkpoint {
    /// A checkpoint of `snap` alone: no configuration, no output files, not finished (the
    /// bench-state cache stores states this way).
    pub fn of_snapshot(snap: Snapshot) -> Checkpoint {
        Checkpoint {
            config_toml: String::new(),
            timeseries_len: 0,
            snapshots_len: 0,
            trajectory_len: 0,
            contacts_len: 0,
            finished: false,
            snap,
        }
    }

    /// Checks that the snapshot fits a system of `n` particles of `species` species (a
    /// checkpoint with a valid checksum may still be another run's, or crafted): every index
    /// in range, every per-particle array of length `n`. `dir` names the run in the error.
    pub fn check_fits(&self, n: usize, species: usize, dir: &Path) -> Result<(), IoError> {
        let s = &self.snap;
        let st = &s.state;
        let why = if st.pos.len() != n {
            Some(format!("{} particles, run.toml has n = {n}", st.pos.len()))
        } else if st.species.iter().any(|&k| k as usize >= species) {
            Some(format!("a species index beyond the {species} species"))
        } else if s.list.pairs.iter().any(|e| e.i as usize >= n || e.j as usize >= n || e.i == e.j)
        {
            Some("a listed pair with a particle index out of range".into())
        } else if !(s.list.ref_pos.is_empty() || s.list.ref_pos.len() == n) {
            Some(format!("{} list reference positions for {n} particles", s.list.ref_pos.len()))
        } else if let Some((f, t)) = &s.forces {
            let (a, b) = t.deepest_pair;
            (f.force.len() != n
                || f.torque.len() != n
                || f.contacts.len() != n
                || a as usize >= n.max(1)
                || b as usize >= n.max(1))
            .then(|| "force arrays that do not match the particles".into())
        } else {
            None
        };
        match why {
            None => Ok(()),
            Some(w) => Err(IoError::Format(format!(
                "the checkpoint in {} does not fit its run.toml ({w}): rerun with --force",
                dir.display()
            ))),
        }
    }
}

fn fnv(data: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in data {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

struct Writer(Vec<u8>);

impl Writer {
    fn u64(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    fn v3(&mut self, v: &Vec3) {
        v.iter().for_each(|&x| self.f64(x));
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.0.extend_from_slice(b);
    }
}

struct Reader<'a> {
    data: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.data.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn f64(&mut self) -> Option<f64> {
        Some(f64::from_bits(self.u64()?))
    }
    fn v3(&mut self) -> Option<Vec3> {
        Some(Vec3::new(self.f64()?, self.f64()?, self.f64()?))
    }
    fn len(&mut self, max: usize) -> Option<usize> {
        let n = self.u64()? as usize;
        (n <= max).then_some(n)
    }
}

/// Encodes a checkpoint.
pub fn encode(c: &Checkpoint) -> Vec<u8> {
    let mut w = Writer(Vec::new());
    w.bytes(c.config_toml.as_bytes());
    w.u64(c.timeseries_len);
    w.u64(c.snapshots_len);
    w.u64(c.trajectory_len);
    w.u64(c.contacts_len);
    w.u64(c.finished as u64);
    let s = &c.snap;
    w.u64(s.step);
    w.f64(s.time);
    w.f64(s.shear_rate);
    w.f64(s.strain_base);
    w.u64(s.step_base);
    let st = &s.state;
    w.u64(st.len() as u64);
    for i in 0..st.len() {
        w.v3(&st.pos[i]);
        w.v3(&st.vel[i]);
        st.quat[i].to_array().iter().for_each(|&x| w.f64(x));
        w.v3(&st.omega[i]);
        w.u64(st.species[i] as u64);
    }
    w.u64(s.list.pairs.len() as u64);
    for e in &s.list.pairs {
        w.u64(((e.i as u64) << 32) | e.j as u64);
        w.f64(e.lambda);
        w.f64(e.mu);
    }
    w.u64(s.list.ref_pos.len() as u64);
    s.list.ref_pos.iter().for_each(|p| w.v3(p));
    w.f64(s.list.ref_strain);
    w.u64(s.forces.is_some() as u64);
    if let Some((f, t)) = &s.forces {
        w.u64(f.force.len() as u64);
        for i in 0..f.force.len() {
            w.v3(&f.force[i]);
            w.v3(&f.torque[i]);
            w.u64(f.contacts[i] as u64);
        }
        w.f64(t.energy);
        t.virial_el.iter().chain(t.virial_dis.iter()).for_each(|&x| w.f64(x));
        w.u64(t.n_contacts as u64);
        w.f64(t.max_overlap);
        w.u64(((t.deepest_pair.0 as u64) << 32) | t.deepest_pair.1 as u64);
    }
    let payload = w.0;
    let mut out = Vec::with_capacity(payload.len() + 28);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    out.extend_from_slice(&fnv(&payload).to_le_bytes());
    out
}

/// Decodes a checkpoint; `what` names the file in errors.
pub fn decode(data: &[u8], what: &Path) -> Result<Checkpoint, IoError> {
    let bad = |why: &str| {
        IoError::Format(format!(
            "checkpoint {} is corrupt or truncated ({why}); resume from a copy of {PREVIOUS} or rerun with --force",
            what.display()
        ))
    };
    if data.len() < 28 || &data[..8] != MAGIC {
        return Err(bad("not a spherojam checkpoint"));
    }
    let version = u32::from_le_bytes(data[8..12].try_into().unwrap());
    if !(2..=VERSION).contains(&version) {
        return Err(IoError::Format(format!(
            "checkpoint {} has format version {version}; this spherojam reads version {VERSION}",
            what.display()
        )));
    }
    let len = u64::from_le_bytes(data[12..20].try_into().unwrap()) as usize;
    if data.len() != 28 + len {
        return Err(bad("length mismatch"));
    }
    let payload = &data[20..20 + len];
    let sum = u64::from_le_bytes(data[20 + len..].try_into().unwrap());
    if fnv(payload) != sum {
        return Err(bad("checksum mismatch"));
    }
    let mut r = Reader { data: payload, at: 0 };
    let mut parse = || -> Option<Checkpoint> {
        let r = &mut r;
        let n = r.len(len)?;
        let config_toml = String::from_utf8(r.take(n)?.to_vec()).ok()?;
        let timeseries_len = r.u64()?;
        let snapshots_len = r.u64()?;
        let trajectory_len = if version >= 3 { r.u64()? } else { 0 };
        let contacts_len = if version >= 3 { r.u64()? } else { 0 };
        let finished = r.u64()? != 0;
        let step = r.u64()?;
        let time = r.f64()?;
        let shear_rate = r.f64()?;
        let strain_base = r.f64()?;
        let step_base = r.u64()?;
        let n = r.len(len / 8)?;
        let mut st = State {
            pos: Vec::with_capacity(n),
            vel: Vec::with_capacity(n),
            quat: Vec::with_capacity(n),
            omega: Vec::with_capacity(n),
            species: Vec::with_capacity(n),
        };
        for _ in 0..n {
            st.pos.push(r.v3()?);
            st.vel.push(r.v3()?);
            st.quat.push(Quat::from_array([r.f64()?, r.f64()?, r.f64()?, r.f64()?]));
            st.omega.push(r.v3()?);
            st.species.push(u16::try_from(r.u64()?).ok()?);
        }
        let m = r.len(len / 8)?;
        let mut pairs = Vec::with_capacity(m);
        for _ in 0..m {
            let ij = r.u64()?;
            pairs.push(PairEntry {
                i: (ij >> 32) as u32,
                j: ij as u32,
                lambda: r.f64()?,
                mu: r.f64()?,
            });
        }
        let k = r.len(len / 8)?;
        let ref_pos = (0..k).map(|_| r.v3()).collect::<Option<Vec<_>>>()?;
        let ref_strain = r.f64()?;
        let forces = match r.u64()? {
            0 => None,
            1 => {
                let n = r.len(len / 8)?;
                let mut f = ForceOutput::default();
                for _ in 0..n {
                    f.force.push(r.v3()?);
                    f.torque.push(r.v3()?);
                    f.contacts.push(u32::try_from(r.u64()?).ok()?);
                }
                let energy = r.f64()?;
                let mut m = [0.0; 18];
                for x in &mut m {
                    *x = r.f64()?;
                }
                let n_contacts = r.u64()? as usize;
                let max_overlap = r.f64()?;
                let ij = r.u64()?;
                let t = ForceTotals {
                    energy,
                    virial_el: Mat3::from_column_slice(&m[..9]),
                    virial_dis: Mat3::from_column_slice(&m[9..]),
                    n_contacts,
                    max_overlap,
                    deepest_pair: ((ij >> 32) as u32, ij as u32),
                };
                Some((f, t))
            }
            _ => return None,
        };
        Some(Checkpoint {
            config_toml,
            timeseries_len,
            snapshots_len,
            trajectory_len,
            contacts_len,
            finished,
            snap: Snapshot {
                state: st,
                list: ListState { pairs, ref_pos, ref_strain },
                step,
                time,
                shear_rate,
                strain_base,
                step_base,
                forces,
            },
        })
    };
    let c = parse().ok_or_else(|| bad("malformed payload"))?;
    if r.at != len {
        return Err(bad("trailing bytes"));
    }
    Ok(c)
}

/// Writes `bytes` to `dir/name` atomically: a temporary file, flushed and synced, then renamed.
pub fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), IoError> {
    // A name of this process and call, so that writers of one file in several processes
    // (the manifest of concurrent sweeps) never share a temporary file.
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.{}.{call}.tmp", std::process::id()));
    let dest = dir.join(name);
    let werr = |source| IoError::Write { path: dest.clone(), source };
    let mut f = std::fs::File::create(&tmp).map_err(werr)?;
    f.write_all(bytes).map_err(werr)?;
    f.sync_all().map_err(werr)?;
    drop(f);
    std::fs::rename(&tmp, &dest).map_err(werr)
}

/// Saves a checkpoint, keeping the previous one as [`PREVIOUS`].
pub fn save(dir: &Path, c: &Checkpoint) -> Result<(), IoError> {
    let latest = dir.join(LATEST);
    if latest.exists() {
        std::fs::rename(&latest, dir.join(PREVIOUS))
            .map_err(|source| IoError::Write { path: latest.clone(), source })?;
    }
    write_atomic(dir, LATEST, &encode(c))
}

/// Loads the newest checkpoint of a run directory.
pub fn load(dir: &Path) -> Result<Checkpoint, IoError> {
    let path: PathBuf = dir.join(LATEST);
    let prev = dir.join(PREVIOUS);
    // A kill between the two renames of `save` leaves only the previous one.
    let path = if !path.exists() && prev.exists() { prev } else { path };
    let data =
        std::fs::read(&path).map_err(|source| IoError::Read { path: path.clone(), source })?;
    decode(&data, &path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checkpoint(n: usize) -> Checkpoint {
        let v = Vec3::zeros();
        Checkpoint::of_snapshot(Snapshot {
            state: State {
                pos: vec![v; n],
                vel: vec![v; n],
                quat: vec![Quat::IDENTITY; n],
                omega: vec![v; n],
                species: vec![0; n],
            },
            list: ListState {
                pairs: vec![PairEntry { i: 0, j: 1, lambda: 0.5, mu: 0.9 }],
                ref_pos: vec![v; n],
                ref_strain: 0.0,
            },
            step: 0,
            time: 0.0,
            shear_rate: 0.0,
            strain_base: 0.0,
            step_base: 0,
            forces: None,
        })
    }

    /// A checkpoint whose checksum is valid but whose contents do not fit the run (another
    /// run's file, or a crafted one) is an input error naming what does not fit, not a panic
    /// later in the engine.
    #[test]
    fn checkpoints_that_do_not_fit_the_run_are_refused() {
        let dir = Path::new("RUN");
        assert!(checkpoint(4).check_fits(4, 2, dir).is_ok());
        let msg = |c: &Checkpoint| c.check_fits(4, 2, dir).unwrap_err().to_string();
        assert!(msg(&checkpoint(3)).contains("3 particles, run.toml has n = 4"));
        let mut c = checkpoint(4);
        c.snap.state.species[2] = 2;
        assert!(msg(&c).contains("species index"));
        let mut c = checkpoint(4);
        c.snap.list.pairs[0].j = 4;
        assert!(msg(&c).contains("listed pair"));
        let mut c = checkpoint(4);
        c.snap.list.ref_pos.pop();
        assert!(msg(&c).contains("reference positions"));
        let mut c = checkpoint(4);
        c.snap.forces = Some((ForceOutput::default(), ForceTotals::default()));
        assert!(msg(&c).contains("force arrays"));
    }
}
