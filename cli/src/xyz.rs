//! Extended XYZ snapshots that OVITO opens as they are.
//!
//! Each frame: the particle count, a comment line with `Lattice` (the sheared periodic cell:
//! `a1 = (L_x, 0, 0)`, `a2 = (offset, L_y, 0)`, `a3 = (0, 0, L_z)`), `Properties` and the
//! keys `Time`, `Strain`, `LE_offset`, `Step`; then one line per particle:
//! `species pos(3) Orientation(4, OVITO order x y z w) Aspherical_Shape(3, semi-axes)
//! velo(3) Angular_Velocity(3)`. Numbers use Rust's shortest round-trip form, so a frame parses
//! back to exactly the same state.

use spherojam_core::force::System;
use spherojam_core::state::State;
use spherojam_core::{Quat, Vec3};
use std::fmt::Write;

/// The `Properties` value of every frame.
pub const PROPERTIES: &str =
    "species:S:1:pos:R:3:Orientation:R:4:Aspherical_Shape:R:3:velo:R:3:Angular_Velocity:R:3";

/// Species names in frames (index = species index).
pub fn species_name(s: u16) -> String {
    match s {
        0 => "S".into(),
        1 => "B".into(),
        k => format!("T{k}"),
    }
}

/// One frame of `state`.
pub fn frame(sys: &System, state: &State, time: f64, step: u64) -> String {
    let l = sys.boxx.lengths();
    let mut out = String::with_capacity(200 * state.len() + 400);
    let _ = writeln!(out, "{}", state.len());
    let _ = writeln!(
        out,
        "Lattice=\"{:e} 0 0 {:e} {:e} 0 0 0 {:e}\" Properties={PROPERTIES} Time={time:e} Strain={:e} LE_offset={:e} Step={step} pbc=\"T T T\"",
        l.x,
        sys.boxx.offset(),
        l.y,
        l.z,
        sys.boxx.strain(),
        sys.boxx.offset(),
    );
    for i in 0..state.len() {
        let sh = &sys.species.species[state.species[i] as usize].shape;
        let (p, v, w, q) = (state.pos[i], state.vel[i], state.omega[i], state.quat[i]);
        let _ = writeln!(
            out,
            "{} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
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
            w.z
        );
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
    /// State (species from the names `S`, `B`, `Tk`).
    pub state: State,
    /// Semi-axes per particle.
    pub shapes: Vec<Vec3>,
}

/// Parses every frame of an extended XYZ text written by [`frame`].
pub fn parse(text: &str) -> Result<Vec<Frame>, String> {
    let mut lines = text.lines().enumerate();
    let mut frames = Vec::new();
    while let Some((ln, count)) = lines.next() {
        let n: usize = count
            .trim()
            .parse()
            .map_err(|_| format!("line {}: expected a particle count", ln + 1))?;
        let (cl, comment) = lines.next().ok_or("missing comment line")?;
        let (lattice, keys) =
            parse_comment(comment).map_err(|e| format!("line {}: {e}", cl + 1))?;
        let mut state =
            State { pos: vec![], vel: vec![], quat: vec![], omega: vec![], species: vec![] };
        let mut shapes = Vec::with_capacity(n);
        for _ in 0..n {
            let (pl, line) = lines.next().ok_or("truncated frame")?;
            let mut it = line.split_whitespace();
            let name = it.next().ok_or(format!("line {}: empty", pl + 1))?;
            let s = match name {
                "S" => 0,
                "B" => 1,
                t => t
                    .strip_prefix('T')
                    .and_then(|k| k.parse().ok())
                    .ok_or(format!("line {}: bad species {t}", pl + 1))?,
            };
            let v: Vec<f64> = it
                .map(|x| x.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| format!("line {}: {e}", pl + 1))?;
            if v.len() != 16 {
                return Err(format!("line {}: expected 17 columns, got {}", pl + 1, v.len() + 1));
            }
            state.species.push(s);
            state.pos.push(Vec3::new(v[0], v[1], v[2]));
            state.quat.push(Quat { x: v[3], y: v[4], z: v[5], w: v[6] });
            shapes.push(Vec3::new(v[7], v[8], v[9]));
            state.vel.push(Vec3::new(v[10], v[11], v[12]));
            state.omega.push(Vec3::new(v[13], v[14], v[15]));
        }
        frames.push(Frame { keys, lattice, state, shapes });
    }
    Ok(frames)
}

type Comment = ([f64; 9], Vec<(String, String)>);

fn parse_comment(c: &str) -> Result<Comment, String> {
    let mut keys = Vec::new();
    let mut lattice = None;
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
            "Properties" if value != PROPERTIES => {
                return Err(format!("unexpected Properties {value}"));
            }
            "Properties" => {}
            _ => keys.push((key, value)),
        }
    }
    Ok((lattice.ok_or("missing Lattice")?, keys))
}
