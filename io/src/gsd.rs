//! GSD trajectories: HOOMD-blue's schema (version 1.4) in the GSD file format (version 2.1),
//! readable by HOOMD-blue, the `gsd` Python package, freud and OVITO.
//!
//! Each frame holds every chunk of [`NAMES`]: `configuration/step`, `dimensions` (3) and `box`
//! (`L_x, L_y, L_z, xy = offset / L_y, xz = yz = 0`: the sheared cell, `xy = strain mod
//! L_x/L_y`); `particles/N`, `types` (`small`, `big`, `typeK`), `typeid`, `type_shapes`
//! (`{"type": "Ellipsoid", "a", "b", "c"}`, the semi-axes), `mass`, `moment_inertia` (body
//! frame), `position` (in HOOMD's centred cell: `x` shifted by `xy y` into
//! `[-L_x/2, L_x/2)` at each height, an image of the same particle), `orientation` (scalar
//! first), `velocity` (lab frame); and spherojam's own `log/particles/angular_velocity`
//! (world frame, float64), `log/spherojam/time`, `log/spherojam/strain` (float64). The schema's
//! chunks are single precision, as HOOMD defines them; the exact state is in the checkpoints.
//! With per-particle output ([`crate::per_particle`]) also `log/particles/force`, `torque`,
//! `virial` (N x 9) and the contact list `log/contacts/N` (its length), `pair` (i, j),
//! `point`, `normal`, `force` (on j), `force_dis`, `mu`, all float64 (or uint).
//!
//! Layout: the header, the name list, the frames' chunks in order, and the index last. An
//! appended frame overwrites the old index and writes a new one after it, then the header. A
//! frame's chunks have sizes fixed by the run but for the contact list, whose length each frame
//! records in `log/contacts/N` before it; so the index of the frames up to a checkpoint is
//! rebuilt exactly from the file ([`Trajectory::resume`]), and a resumed run writes the same
//! bytes as an uninterrupted one.

use crate::error::IoError;
use crate::per_particle::PerParticle;
use crate::xyz::species_name;
use spherojam_core::ContactRecord;
use spherojam_core::State;
use spherojam_core::System;
use spherojam_core::Vec3;
use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// File name in a run directory.
pub const FILE: &str = "trajectory.gsd";

/// Chunk names, in the order of the name list (their ids) and of each frame.
pub const NAMES: [&str; 26] = [
    "configuration/step",
    "configuration/dimensions",
    "configuration/box",
    "particles/N",
    "particles/types",
    "particles/typeid",
    "particles/type_shapes",
    "particles/mass",
    "particles/moment_inertia",
    "particles/position",
    "particles/orientation",
    "particles/velocity",
    "log/particles/angular_velocity",
    "log/spherojam/time",
    "log/spherojam/strain",
    "log/spherojam/shear_rate",
    "log/particles/force",
    "log/particles/torque",
    "log/particles/virial",
    "log/contacts/N",
    "log/contacts/pair",
    "log/contacts/point",
    "log/contacts/normal",
    "log/contacts/force",
    "log/contacts/force_dis",
    "log/contacts/mu",
];

/// Chunks of every frame; the per-particle ones follow.
const BASE: usize = 16;
/// Id of the first contact-list chunk after `log/contacts/N` (their rows are the contacts).
const CONTACT_ROWS: usize = 20;
/// Id of `log/contacts/N`.
const CONTACT_COUNT: usize = 19;

const HEADER: u64 = 256;
/// Bytes of the name list block (GSD allocates names in units of 64 bytes).
const NAMELIST: u64 = 1024;
const MAGIC: u64 = 0x65DF_65DF_65DF_65DF;
const GSD_VERSION: u32 = (2 << 16) | 1;
const SCHEMA_VERSION: u32 = (1 << 16) | 4;

// GSD element types.
const U8: u8 = 1;
const U32: u8 = 3;
const U64: u8 = 4;
const I8: u8 = 5;
const F32: u8 = 9;
const F64: u8 = 10;

/// One chunk of a frame: element type, rows `n`, columns `m`, little-endian bytes.
struct Chunk {
    kind: u8,
    n: u64,
    m: u32,
    bytes: Vec<u8>,
}

fn f32s(x: impl IntoIterator<Item = f64>) -> Vec<u8> {
    x.into_iter().flat_map(|v| (v as f32).to_le_bytes()).collect()
}

fn f64s(x: impl IntoIterator<Item = f64>) -> Vec<u8> {
    x.into_iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// NUL-padded strings of one width (HOOMD's `types` and `type_shapes`).
fn strings(s: &[String]) -> Chunk {
    let wid = s.iter().map(|x| x.len()).max().unwrap_or(0) + 1;
    let mut bytes = Vec::with_capacity(s.len() * wid);
    for x in s {
        bytes.extend_from_slice(x.as_bytes());
        bytes.resize(bytes.len() + wid - x.len(), 0);
    }
    Chunk { kind: I8, n: s.len() as u64, m: wid as u32, bytes }
}

/// The chunks of one frame, in the order of [`NAMES`] (with `extra`, the per-particle ones).
fn frame(
    sys: &System,
    state: &State,
    step: u64,
    time: f64,
    extra: Option<&PerParticle>,
) -> Vec<Chunk> {
    let n = state.len() as u64;
    let l = sys.boxx.lengths();
    let xy = sys.boxx.offset() / l.y;
    let table = &sys.species.species;
    let names: Vec<String> = (0..table.len()).map(|k| species_name(k as u16)).collect();
    let shapes: Vec<String> = table
        .iter()
        .map(|s| {
            let (a, b, c) = (s.shape.a, s.shape.b, s.shape.c);
            format!(r#"{{"type": "Ellipsoid", "a": {a}, "b": {b}, "c": {c}}}"#)
        })
        .collect();
    let sp = |i: usize| &table[state.species[i] as usize];
    let position = state.pos.iter().flat_map(|p| {
        let (yc, zc) = (p.y - 0.5 * l.y, p.z - 0.5 * l.z);
        // The image at this height inside HOOMD's tilted cell.
        let mut xc = p.x - 0.5 * l.x;
        let s = xc - xy * yc;
        xc -= l.x * (s / l.x + 0.5).floor();
        [xc, yc, zc]
    });
    let mut chunks = vec![
        Chunk { kind: U64, n: 1, m: 1, bytes: step.to_le_bytes().to_vec() },
        Chunk { kind: U8, n: 1, m: 1, bytes: vec![3] },
        Chunk { kind: F32, n: 6, m: 1, bytes: f32s([l.x, l.y, l.z, xy, 0.0, 0.0]) },
        Chunk { kind: U32, n: 1, m: 1, bytes: (n as u32).to_le_bytes().to_vec() },
        strings(&names),
        Chunk {
            kind: U32,
            n,
            m: 1,
            bytes: state.species.iter().flat_map(|&s| (s as u32).to_le_bytes()).collect(),
        },
        strings(&shapes),
        Chunk { kind: F32, n, m: 1, bytes: f32s((0..state.len()).map(|i| sp(i).mass)) },
        Chunk {
            kind: F32,
            n,
            m: 3,
            bytes: f32s((0..state.len()).flat_map(|i| {
                let m = sp(i).inertia;
                [m.x, m.y, m.z]
            })),
        },
        Chunk { kind: F32, n, m: 3, bytes: f32s(position) },
        Chunk {
            kind: F32,
            n,
            m: 4,
            bytes: f32s(state.quat.iter().flat_map(|q| [q.w, q.x, q.y, q.z])),
        },
        Chunk { kind: F32, n, m: 3, bytes: f32s(state.vel.iter().flat_map(|v| [v.x, v.y, v.z])) },
        Chunk { kind: F64, n, m: 3, bytes: f64s(state.omega.iter().flat_map(|w| [w.x, w.y, w.z])) },
        Chunk { kind: F64, n: 1, m: 1, bytes: f64s([time]) },
        Chunk { kind: F64, n: 1, m: 1, bytes: f64s([sys.boxx.strain()]) },
        Chunk { kind: F64, n: 1, m: 1, bytes: f64s([sys.boxx.shear_rate]) },
    ];
    if let Some(e) = extra {
        let v3 = |v: &[Vec3]| f64s(v.iter().flat_map(|x| [x.x, x.y, x.z]));
        let c = &e.contacts;
        let nc = c.len() as u64;
        let rows = |f: &dyn Fn(&ContactRecord) -> Vec3| {
            f64s(c.iter().flat_map(|r| {
                let v = f(r);
                [v.x, v.y, v.z]
            }))
        };
        chunks.extend([
            Chunk { kind: F64, n, m: 3, bytes: v3(&e.force) },
            Chunk { kind: F64, n, m: 3, bytes: v3(&e.torque) },
            Chunk {
                kind: F64,
                n,
                m: 9,
                bytes: f64s(e.virial.iter().flat_map(|w| (0..9).map(move |k| w[(k / 3, k % 3)]))),
            },
            Chunk { kind: U64, n: 1, m: 1, bytes: nc.to_le_bytes().to_vec() },
            Chunk {
                kind: U32,
                n: nc,
                m: 2,
                bytes: c
                    .iter()
                    .flat_map(|r| [r.i.to_le_bytes(), r.j.to_le_bytes()])
                    .flatten()
                    .collect(),
            },
            Chunk { kind: F64, n: nc, m: 3, bytes: rows(&|r| r.point) },
            Chunk { kind: F64, n: nc, m: 3, bytes: rows(&|r| r.normal) },
            Chunk { kind: F64, n: nc, m: 3, bytes: rows(&|r| r.force_el) },
            Chunk { kind: F64, n: nc, m: 3, bytes: rows(&|r| r.force_dis) },
            Chunk { kind: F64, n: nc, m: 1, bytes: f64s(c.iter().map(|r| r.mu)) },
        ]);
    }
    chunks
}

/// Bytes of one element of a GSD type.
fn type_size(kind: u8) -> u64 {
    match kind {
        U8 | I8 => 1,
        U32 | F32 => 4,
        _ => 8,
    }
}

/// One index entry: frame, rows, location, columns, name id, type.
#[derive(Clone, Copy, Debug)]
struct Entry {
    frame: u64,
    n: u64,
    location: u64,
    m: u32,
    id: u16,
    kind: u8,
}

/// An open trajectory, appended frame by frame.
#[derive(Debug)]
pub struct Trajectory {
    path: PathBuf,
    file: File,
    entries: Vec<Entry>,
    /// End of the frames' chunks (where the index starts).
    data_end: u64,
    frames: u64,
}

impl Trajectory {
    /// Creates (or replaces) an empty trajectory; with `per_particle` its frames will carry
    /// the per-particle chunks (readers list the chunks of the name list, so it holds only the
    /// names a frame writes).
    pub fn create(path: &Path, per_particle: bool) -> Result<Self, IoError> {
        let file =
            File::create(path).map_err(|source| IoError::Write { path: path.into(), source })?;
        let mut t = Trajectory {
            path: path.into(),
            file,
            entries: Vec::new(),
            data_end: HEADER + NAMELIST,
            frames: 0,
        };
        let mut names = Vec::with_capacity(NAMELIST as usize);
        for n in &NAMES[..if per_particle { NAMES.len() } else { BASE }] {
            names.extend_from_slice(n.as_bytes());
            names.push(0);
        }
        names.resize(NAMELIST as usize, 0);
        t.write_at(HEADER, &names)?;
        t.finish()?;
        Ok(t)
    }

    /// Reopens the trajectory of a run at a checkpoint taken when its chunks ended at
    /// `data_end`: the frames after it are cut and the index of the others rebuilt from the
    /// file, with the chunk layout of a frame of `sys` and `state` (the run's particle count and
    /// species) and, with `per_particle`, each frame's contact count.
    pub fn resume(
        path: &Path,
        data_end: u64,
        sys: &System,
        state: &State,
        per_particle: bool,
    ) -> Result<Self, IoError> {
        let rerr = |source| IoError::Read { path: path.into(), source };
        let mut file = OpenOptions::new().read(true).write(true).open(path).map_err(rerr)?;
        let have = file.metadata().map_err(rerr)?.len();
        let extra = per_particle.then(|| PerParticle {
            force: vec![Vec3::zeros(); state.len()],
            torque: vec![Vec3::zeros(); state.len()],
            virial: vec![spherojam_core::Mat3::zeros(); state.len()],
            contacts: Vec::new(),
        });
        let proto = frame(sys, state, 0, 0.0, extra.as_ref());
        let bad = || {
            IoError::Format(format!(
                "{} does not fit its checkpoint ({have} bytes, frames to {data_end}): the output was changed; rerun with --force",
                path.display()
            ))
        };
        if have < data_end || data_end < HEADER + NAMELIST {
            return Err(bad());
        }
        let mut entries = Vec::new();
        let (mut at, mut frames) = (HEADER + NAMELIST, 0);
        while at < data_end {
            let mut contacts = 0;
            for (id, c) in proto.iter().enumerate() {
                let n = if id >= CONTACT_ROWS { contacts } else { c.n };
                entries.push(Entry {
                    frame: frames,
                    n,
                    location: at,
                    m: c.m,
                    id: id as u16,
                    kind: c.kind,
                });
                if id == CONTACT_COUNT {
                    let mut b = [0u8; 8];
                    file.seek(SeekFrom::Start(at)).map_err(rerr)?;
                    std::io::Read::read_exact(&mut file, &mut b).map_err(rerr)?;
                    contacts = u64::from_le_bytes(b);
                }
                at += n * u64::from(c.m) * type_size(c.kind);
            }
            frames += 1;
            if at > data_end {
                return Err(bad());
            }
        }
        let mut t = Trajectory { path: path.into(), file, entries, data_end, frames };
        t.finish()?;
        Ok(t)
    }

    /// Appends a frame of the state.
    pub fn append(
        &mut self,
        sys: &System,
        state: &State,
        step: u64,
        time: f64,
        extra: Option<&PerParticle>,
    ) -> Result<(), IoError> {
        let chunks = frame(sys, state, step, time, extra);
        let mut bytes = Vec::with_capacity(chunks.iter().map(|c| c.bytes.len()).sum());
        for (id, c) in chunks.iter().enumerate() {
            let location = self.data_end + bytes.len() as u64;
            self.entries.push(Entry {
                frame: self.frames,
                n: c.n,
                location,
                m: c.m,
                id: id as u16,
                kind: c.kind,
            });
            bytes.extend_from_slice(&c.bytes);
        }
        let at = self.data_end;
        self.write_at(at, &bytes)?;
        self.data_end += bytes.len() as u64;
        self.frames += 1;
        self.finish()
    }

    /// End of the frames' chunks (what a checkpoint records).
    pub fn data_end(&self) -> u64 {
        self.data_end
    }

    /// Flushes to the disk (before a checkpoint records [`Trajectory::data_end`]).
    pub fn sync(&self) -> Result<(), IoError> {
        self.file.sync_data().map_err(|source| IoError::Write { path: self.path.clone(), source })
    }

    fn write_at(&mut self, at: u64, bytes: &[u8]) -> Result<(), IoError> {
        let werr = |source| IoError::Write { path: self.path.clone(), source };
        self.file.seek(SeekFrom::Start(at)).map_err(werr)?;
        self.file
            .write_all(bytes)
            .map_err(|source| IoError::Write { path: self.path.clone(), source })
    }

    /// Writes the index after the chunks, cuts anything beyond it, then the header.
    fn finish(&mut self) -> Result<(), IoError> {
        let allocated = (self.entries.len() as u64 + 1).next_power_of_two().max(128);
        let mut index = Vec::with_capacity(32 * allocated as usize);
        for e in &self.entries {
            index.extend_from_slice(&e.frame.to_le_bytes());
            index.extend_from_slice(&e.n.to_le_bytes());
            index.extend_from_slice(&e.location.to_le_bytes());
            index.extend_from_slice(&e.m.to_le_bytes());
            index.extend_from_slice(&e.id.to_le_bytes());
            index.push(e.kind);
            index.push(0);
        }
        index.resize(32 * allocated as usize, 0);
        let at = self.data_end;
        self.write_at(at, &index)?;
        let end = self.data_end + index.len() as u64;
        self.file
            .set_len(end)
            .map_err(|source| IoError::Write { path: self.path.clone(), source })?;
        let mut h = Vec::with_capacity(HEADER as usize);
        for x in [MAGIC, self.data_end, allocated, HEADER, NAMELIST / 64] {
            h.extend_from_slice(&x.to_le_bytes());
        }
        h.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
        h.extend_from_slice(&GSD_VERSION.to_le_bytes());
        let mut text = |s: &str, width: usize| {
            let mut b = s.as_bytes().to_vec();
            b.resize(width, 0);
            h.extend_from_slice(&b);
        };
        text(concat!("spherojam ", env!("CARGO_PKG_VERSION")), 64);
        text("hoomd", 64);
        text("", 80);
        self.write_at(0, &h)
    }
}

/// The last frame of a GSD file in HOOMD's schema (written by spherojam or HOOMD-blue), in
/// spherojam's frame: positions shifted by `L/2` out of HOOMD's centred cell (to be wrapped into
/// the Lees-Edwards cell by the caller), quaternions `x y z w`.
#[derive(Clone, Debug, PartialEq)]
pub struct GsdFrame {
    /// Box lengths.
    pub lengths: Vec3,
    /// Lees-Edwards offset `xy L_y`.
    pub offset: f64,
    /// `log/spherojam/strain` when present.
    pub strain: Option<f64>,
    /// Type names.
    pub types: Vec<String>,
    /// Type per particle.
    pub typeid: Vec<u32>,
    /// Semi-axes per type (`type_shapes` of type Ellipsoid), when present.
    pub shapes: Vec<Option<Vec3>>,
    /// Positions.
    pub pos: Vec<Vec3>,
    /// Orientations.
    pub quat: Vec<spherojam_core::Quat>,
    /// Velocities, when present.
    pub vel: Option<Vec<Vec3>>,
    /// Angular velocities (`log/particles/angular_velocity`), when present.
    pub omega: Option<Vec<Vec3>>,
}

/// Reads the last frame of a GSD file (a chunk absent from it is taken from frame 0, as
/// HOOMD's schema says).
pub fn read_last_frame(bytes: &[u8]) -> Result<GsdFrame, String> {
    let u64_at = |o: usize| -> Result<u64, String> {
        bytes
            .get(o..o + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()))
            .ok_or_else(|| "truncated GSD file".to_string())
    };
    if bytes.len() < HEADER as usize || u64_at(0)? != MAGIC {
        return Err("not a GSD file (or a truncated one)".into());
    }
    let version = u32::from_le_bytes(bytes[44..48].try_into().unwrap());
    if version >> 16 != 2 {
        return Err(format!(
            "GSD file version {}.{}: only 2.x is read",
            version >> 16,
            version & 0xffff
        ));
    }
    let (index_at, allocated) = (u64_at(8)? as usize, u64_at(16)? as usize);
    let (names_at, names_n) = (u64_at(24)? as usize, u64_at(32)? as usize);
    let names_block =
        bytes.get(names_at..names_at + 64 * names_n).ok_or("truncated GSD name list")?;
    let names: Vec<&str> = names_block
        .split(|&b| b == 0)
        .take_while(|s| !s.is_empty())
        .map(|s| std::str::from_utf8(s).unwrap_or(""))
        .collect();
    let mut entries = Vec::new();
    for k in 0..allocated {
        let o = index_at + 32 * k;
        let e = bytes.get(o..o + 32).ok_or("truncated GSD index")?;
        let location = u64::from_le_bytes(e[16..24].try_into().unwrap());
        if location == 0 {
            break;
        }
        entries.push(Entry {
            frame: u64::from_le_bytes(e[0..8].try_into().unwrap()),
            n: u64::from_le_bytes(e[8..16].try_into().unwrap()),
            location,
            m: u32::from_le_bytes(e[24..28].try_into().unwrap()),
            id: u16::from_le_bytes(e[28..30].try_into().unwrap()),
            kind: e[30],
        });
    }
    let last = entries.last().map(|e| e.frame).ok_or("a GSD file without frames")?;
    let find = |name: &str| -> Option<(Entry, &[u8])> {
        let id = names.iter().position(|n| *n == name)? as u16;
        let e = entries
            .iter()
            .find(|e| e.frame == last && e.id == id)
            .or_else(|| entries.iter().find(|e| e.frame == 0 && e.id == id))?;
        let len = (e.n * u64::from(e.m) * type_size(e.kind)) as usize;
        Some((*e, bytes.get(e.location as usize..e.location as usize + len)?))
    };
    let reals = |name: &str| -> Option<Vec<f64>> {
        let (e, b) = find(name)?;
        match e.kind {
            F32 => Some(
                b.chunks(4).map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64).collect(),
            ),
            F64 => Some(b.chunks(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()),
            _ => None,
        }
    };
    let strings = |name: &str| -> Option<Vec<String>> {
        let (e, b) = find(name)?;
        Some(
            b.chunks(e.m as usize)
                .map(|r| {
                    String::from_utf8_lossy(r.split(|&c| c == 0).next().unwrap_or(&[])).into_owned()
                })
                .collect(),
        )
    };
    let need = |name: &str| format!("the GSD file has no {name}");
    let bx = reals("configuration/box").ok_or_else(|| need("configuration/box"))?;
    if bx.len() != 6 || bx[4] != 0.0 || bx[5] != 0.0 {
        return Err(format!("the box {bx:?} must have xz = yz = 0 (a Lees-Edwards cell)"));
    }
    let lengths = Vec3::new(bx[0], bx[1], bx[2]);
    let types = strings("particles/types").ok_or_else(|| need("particles/types"))?;
    let (e, b) = find("particles/typeid").ok_or_else(|| need("particles/typeid"))?;
    if e.kind != U32 {
        return Err("particles/typeid must be uint32".into());
    }
    let typeid: Vec<u32> = b.chunks(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect();
    let n = typeid.len();
    let triples = |v: Vec<f64>, what: &str| -> Result<Vec<Vec3>, String> {
        if v.len() != 3 * n {
            return Err(format!("{what} has {} values for {n} particles", v.len()));
        }
        Ok(v.chunks(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect())
    };
    let centred = triples(
        reals("particles/position").ok_or_else(|| need("particles/position"))?,
        "particles/position",
    )?;
    let pos = centred.iter().map(|p| p + lengths * 0.5).collect();
    let quat = match reals("particles/orientation") {
        Some(q) if q.len() == 4 * n => q
            .chunks(4)
            .map(|c| spherojam_core::Quat { w: c[0], x: c[1], y: c[2], z: c[3] })
            .collect(),
        Some(_) => return Err("particles/orientation has the wrong length".into()),
        None => vec![spherojam_core::Quat::IDENTITY; n],
    };
    let vel = reals("particles/velocity").map(|v| triples(v, "particles/velocity")).transpose()?;
    let omega = reals("log/particles/angular_velocity")
        .map(|v| triples(v, "log/particles/angular_velocity"))
        .transpose()?;
    let shapes = strings("particles/type_shapes")
        .map(|s| {
            s.iter()
                .map(|j| {
                    let v: serde_json::Value = serde_json::from_str(j).ok()?;
                    (v["type"] == "Ellipsoid").then(|| {
                        Some(Vec3::new(v["a"].as_f64()?, v["b"].as_f64()?, v["c"].as_f64()?))
                    })?
                })
                .collect()
        })
        .unwrap_or_else(|| vec![None; types.len()]);
    let strain = reals("log/spherojam/strain").and_then(|v| v.first().copied());
    Ok(GsdFrame {
        lengths,
        offset: bx[3] * lengths.y,
        strain,
        types,
        typeid,
        shapes,
        pos,
        quat,
        vel,
        omega,
    })
}
