//! Extended XYZ snapshots that OVITO, ASE and other extended-XYZ readers take as they are.
//!
//! Each frame: the particle count, a comment line with `Lattice` (the sheared periodic cell:
//! `a1 = (L_x, 0, 0)`, `a2 = (offset, L_y, 0)`, `a3 = (0, 0, L_z)`), `Properties` and the
//! keys `Time`, `Strain`, `LE_offset`, `Step`; then one line per particle with the columns of
//! [`PROPERTIES`]: `species` (`small`, `big`, `typeK`: names no reader takes for a chemical
//! element), `pos`, `Z` (0: ASE reads every particle as the dummy element `X` instead of
//! guessing one from the name), `Orientation` (OVITO order x y z w), `Aspherical_Shape`
//! (semi-axes), `velo` (OVITO's velocity), `omega` (OVITO's angular velocity), `masses` and
//! `momenta` (ASE's mass and momentum, from which it takes the velocities). Numbers use Rust's
//! shortest round-trip form, so a frame parses back to exactly the same state.

use spherojam_core::State;
use spherojam_core::System;
use spherojam_core::{Quat, Vec3};
use std::fmt::Write;

/// The `Properties` value of every frame written.
pub const PROPERTIES: &str = "species:S:1:pos:R:3:Z:I:1:Orientation:R:4:Aspherical_Shape:R:3:velo:R:3:omega:R:3:masses:R:1:momenta:R:3";

/// The columns added with per-particle output ([`crate::per_particle`]; OVITO reads `force`
/// and `torque` as its Force and Torque).
pub const PER_PARTICLE: &str = ":force:R:3:torque:R:3:virial:R:9";

/// Species names in frames (index = species index).
pub fn species_name(s: u16) -> String {
    match s {
        0 => "small".into(),
        1 => "big".into(),
        k => format!("type{k}"),
    }
}

/// The species index of a name written by [`species_name`] (or by spherojam before it: `S`,
/// `B`, `Tk`).
pub fn species_index(name: &str) -> Option<u16> {
    match name {
        "small" | "S" => Some(0),
        "big" | "B" => Some(1),
        t => t.strip_prefix("type").or_else(|| t.strip_prefix('T')).and_then(|k| k.parse().ok()),
    }
}

/// One frame of `state`, with the per-particle columns of `extra` if given.
pub fn frame(
    sys: &System,
    state: &State,
    time: f64,
    step: u64,
    extra: Option<&crate::per_particle::PerParticle>,
) -> String {
    let l = sys.boxx.lengths();
    let mut out = String::with_capacity(260 * state.len() + 400);
    let _ = writeln!(out, "{}", state.len());
    let _ = writeln!(
        out,
        "Lattice=\"{:e} 0 0 {:e} {:e} 0 0 0 {:e}\" Properties={PROPERTIES}{} Time={time:e} Strain={:e} LE_offset={:e} Step={step} pbc=\"T T T\"",
        l.x,
        sys.boxx.offset(),
        l.y,
        l.z,
        if extra.is_some() { PER_PARTICLE } else { "" },
        sys.boxx.strain(),
        sys.boxx.offset(),
    );
    for i in 0..state.len() {
        let sp = &sys.species.species[state.species[i] as usize];
        let sh = &sp.shape;
        let (p, v, w, q) = (state.pos[i], state.vel[i], state.omega[i], state.quat[i]);
        let m = v * sp.mass;
        let _ = writeln!(
            out,
            "{} {:e} {:e} {:e} 0 {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
            species_name(state.species[i]),
            p.x,
            p.y,
            p.z,
            q.x,
            q.y,
            q.z,
            q.w,
            sh.a,
            sh.b,
            sh.c,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z,
            sp.mass,
            m.x,
            m.y,
            m.z
        );
        if let Some(e) = extra {
            out.pop();
            let (f, t, w) = (e.force[i], e.torque[i], e.virial[i]);
            for x in f.iter().chain(t.iter()) {
                let _ = write!(out, " {x:e}");
            }
            for r in 0..3 {
                for c in 0..3 {
                    let _ = write!(out, " {:e}", w[(r, c)]);
                }
            }
            out.push('\n');
        }
    }
    out
}

/// A frame read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Comment-line keys other than `Lattice` and `Properties`, in order.
    pub keys: Vec<(String, String)>,
    /// Lattice vectors.
    pub lattice: [f64; 9],
    /// State (species from the names of [`species_index`]).
    pub state: State,
    /// Semi-axes per particle.
    pub shapes: Vec<Vec3>,
}

/// One column group of a `Properties` value: name, type letter, width, first column.
#[derive(Clone, Debug)]
struct Column {
    name: String,
    kind: char,
    width: usize,
    first: usize,
}

/// The column groups of a `Properties` value (`name:type:width` triples).
fn columns(props: &str) -> Result<Vec<Column>, String> {
    let f: Vec<&str> = props.split(':').collect();
    if !f.len().is_multiple_of(3) || f.is_empty() {
        return Err(format!("Properties={props} is not a list of name:type:width triples"));
    }
    let mut out = Vec::new();
    let mut first = 0;
    for t in f.chunks(3) {
        let width: usize =
            t[2].parse().map_err(|_| format!("Properties: bad width {} of {}", t[2], t[0]))?;
        let kind = t[1].chars().next().unwrap_or('?');
        out.push(Column { name: t[0].to_string(), kind, width, first });
        first += width;
    }
    Ok(out)
}

/// Parses every frame of an extended XYZ text: spherojam's own, or one written by OVITO or
/// ASE with at least `species` and `pos`. Columns are found by name: `Orientation` (x y z w;
/// identity when absent), `Aspherical_Shape` (zero when absent), `velo` (or `momenta` over
/// `masses`; zero when absent), `omega` (or `Angular_Velocity`; zero when absent). Species
/// are `small`, `big`, `typeK` (or `S`, `B`, `Tk`).
pub fn parse(text: &str) -> Result<Vec<Frame>, String> {
    let mut lines = text.lines().enumerate();
    let mut frames = Vec::new();
    while let Some((ln, count)) = lines.next() {
        if count.trim().is_empty() && !frames.is_empty() {
            continue;
        }
        let n: usize = count
            .trim()
            .parse()
            .map_err(|_| format!("line {}: expected a particle count", ln + 1))?;
        let (cl, comment) = lines.next().ok_or("missing comment line")?;
        let (lattice, props, keys) =
            parse_comment(comment).map_err(|e| format!("line {}: {e}", cl + 1))?;
        let cols = columns(&props).map_err(|e| format!("line {}: {e}", cl + 1))?;
        let find = |names: &[&str], kind: char, width: usize| {
            cols.iter()
                .find(|c| names.contains(&c.name.as_str()) && c.kind == kind && c.width == width)
        };
        let need = |names: &[&str], kind: char, width: usize| {
            find(names, kind, width).ok_or_else(|| {
                format!(
                    "line {}: no column {}:{kind}:{width} in Properties={props}",
                    cl + 1,
                    names[0]
                )
            })
        };
        let species = need(&["species"], 'S', 1)?.first;
        let pos = need(&["pos"], 'R', 3)?.first;
        let orient = find(&["Orientation"], 'R', 4).map(|c| c.first);
        let shape = find(&["Aspherical_Shape"], 'R', 3).map(|c| c.first);
        let velo = find(&["velo"], 'R', 3).map(|c| c.first);
        let momenta = find(&["momenta"], 'R', 3).map(|c| c.first);
        let masses = find(&["masses"], 'R', 1).map(|c| c.first);
        let omega = find(&["omega", "Angular_Velocity"], 'R', 3).map(|c| c.first);
        let total: usize = cols.iter().map(|c| c.width).sum();
        let mut state =
            State { pos: vec![], vel: vec![], quat: vec![], omega: vec![], species: vec![] };
        let mut shapes = Vec::with_capacity(n);
        for _ in 0..n {
            let (pl, line) = lines.next().ok_or("truncated frame")?;
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() != total {
                return Err(format!(
                    "line {}: expected {total} columns (Properties), got {}",
                    pl + 1,
                    f.len()
                ));
            }
            let num = |k: usize| {
                f[k].parse::<f64>().map_err(|e| format!("line {}, column {}: {e}", pl + 1, k + 1))
            };
            let v3 = |k: usize| -> Result<Vec3, String> {
                Ok(Vec3::new(num(k)?, num(k + 1)?, num(k + 2)?))
            };
            let s = species_index(f[species]).ok_or(format!(
                "line {}: species {} is not small, big or typeK",
                pl + 1,
                f[species]
            ))?;
            state.species.push(s);
            state.pos.push(v3(pos)?);
            state.quat.push(match orient {
                Some(k) => Quat { x: num(k)?, y: num(k + 1)?, z: num(k + 2)?, w: num(k + 3)? },
                None => Quat::IDENTITY,
            });
            shapes.push(match shape {
                Some(k) => v3(k)?,
                None => Vec3::zeros(),
            });
            state.vel.push(match (velo, momenta, masses) {
                (Some(k), _, _) => v3(k)?,
                (None, Some(k), Some(m)) => v3(k)? / num(m)?,
                _ => Vec3::zeros(),
            });
            state.omega.push(match omega {
                Some(k) => v3(k)?,
                None => Vec3::zeros(),
            });
        }
        frames.push(Frame { keys, lattice, state, shapes });
    }
    Ok(frames)
}

type Comment = ([f64; 9], String, Vec<(String, String)>);

fn parse_comment(c: &str) -> Result<Comment, String> {
    let mut keys = Vec::new();
    let mut lattice = None;
    let mut props = None;
    let mut rest = c.trim();
    while !rest.is_empty() {
        let eq = rest.find('=').ok_or("key without value")?;
        let key = rest[..eq].trim().to_string();
        rest = &rest[eq + 1..];
        let value;
        if let Some(r) = rest.strip_prefix('"') {
            let end = r.find('"').ok_or("unterminated quote")?;
            value = r[..end].to_string();
            rest = r[end + 1..].trim_start();
        } else {
            let end = rest.find(char::is_whitespace).unwrap_or(rest.len());
            value = rest[..end].to_string();
            rest = rest[end..].trim_start();
        }
        match key.as_str() {
            "Lattice" => {
                let v: Vec<f64> = value
                    .split_whitespace()
                    .map(|x| x.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|e| e.to_string())?;
                lattice = Some(v.try_into().map_err(|_| "Lattice needs 9 numbers")?);
            }
            "Properties" => props = Some(value),
            _ => keys.push((key, value)),
        }
    }
    Ok((lattice.ok_or("missing Lattice")?, props.ok_or("missing Properties")?, keys))
}
