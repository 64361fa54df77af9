//! `spherojam validate exact`: the exact-solution checks of the validation suite, each
//! against a closed-form prediction, as JSON rows `{check, quantity, expected, measured,
//! tolerance, pass}` for `validation/run.sh`:
//! * Jeffery orbits of an isolated spheroid in overdamped RD (alpha = 1.3, 0.7): the axis
//!   turns by 2 pi in the flow-gradient plane in `2 pi (alpha + 1/alpha) / gamma_dot`, within
//!   1e-3 relative; a sphere spins at
//!   `-gamma_dot / 2` (rotation rate 1/2);
//! * two CD spheres colliding head-on: restitution `exp(-pi zeta / sqrt(1 - zeta^2))`,
//!   `zeta = k_d / (2 sqrt(k m_red))`, `k = k_e / d^2`, within 1e-3 relative;
//! * energy conservation without dissipation: the energy error of an oblique spheroid pair at
//!   a fixed time inside the contact falls by 4 (3 to 5) when `dt` halves.

use crate::error::CliError;
use serde_json::{Value, json};
use spherojam_core::Dynamics;
use spherojam_core::LeesEdwards;
use spherojam_core::Simulation;
use spherojam_core::State;
use spherojam_core::{DEFAULT_SKIN, NeighborList};
use spherojam_core::{Dissipation, Model, SerialBackend, System};
use spherojam_core::{Ellipsoid, Mat3, Quat, Vec3};
use spherojam_core::{Species, SpeciesTable};
use std::path::PathBuf;

/// Arguments of `spherojam validate`.
#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// Which checks: `exact`.
    pub which: String,
    /// Write the rows as JSON here (default: standard output).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

struct Body {
    species: u16,
    pos: Vec3,
    vel: Vec3,
    quat: Quat,
    omega: Vec3,
}

fn sim(
    species: Vec<Species>,
    bodies: &[Body],
    rate: f64,
    model: Model,
    dt: f64,
    dynamics: Dynamics,
) -> Simulation {
    let state = State {
        pos: bodies.iter().map(|b| b.pos).collect(),
        vel: bodies.iter().map(|b| b.vel).collect(),
        quat: bodies.iter().map(|b| b.quat).collect(),
        omega: bodies.iter().map(|b| b.omega).collect(),
        species: bodies.iter().map(|b| b.species).collect(),
    };
    let boxx = LeesEdwards::new(Vec3::new(20.0, 20.0, 20.0), rate).expect("box");
    let sys = System { species: SpeciesTable { species }, boxx, model };
    Simulation::new(
        sys,
        state,
        NeighborList::new(DEFAULT_SKIN),
        Box::new(SerialBackend::new()),
        dt,
        dynamics,
    )
    .expect("simulation")
}

fn row(check: &str, quantity: &str, expected: f64, measured: f64, rel_tol: f64) -> Value {
    let pass = (measured - expected).abs() <= rel_tol * expected.abs();
    json!({"check": check, "quantity": quantity, "expected": expected, "measured": measured, "tolerance": format!("{rel_tol:e} relative"), "pass": pass})
}

/// Jeffery period of an isolated spheroid, measured between two upward crossings of `u_x = 0`.
fn jeffery(alpha: f64) -> (f64, f64) {
    let rate = 0.01;
    let dt = 0.5;
    let shape = Ellipsoid::spheroid(0.5, alpha).expect("shape");
    let c = 10.0;
    let q = Quat::from_axis_angle(&Vec3::z(), 0.3);
    let body = Body {
        species: 0,
        pos: Vec3::new(c, c, c),
        vel: Vec3::new(rate * c, 0.0, 0.0),
        quat: q,
        omega: Vec3::zeros(),
    };
    let model = Model { k_e: 1.0, k_d: 0.5, dissipation: Dissipation::Reservoir };
    let mut s = sim(vec![Species::new(shape, 1.0)], &[body], rate, model, dt, Dynamics::Overdamped);
    let expected = 2.0 * std::f64::consts::PI * (alpha + 1.0 / alpha) / rate;
    // Unwrapped angle of the axis in the flow-gradient plane; it decreases (clockwise
    // rotation) by 2 pi per Jeffery period.
    let angle = |s: &Simulation| {
        let u = s.state.quat[0].axis_x();
        u.y.atan2(u.x)
    };
    let (mut theta, mut prev) = (angle(&s), angle(&s));
    let target = theta - 2.0 * std::f64::consts::PI;
    let mut measured = f64::NAN;
    let steps = (1.5 * expected / dt) as usize;
    for k in 0..steps {
        s.step().expect("step");
        let a = angle(&s);
        let mut d = a - prev;
        if d > std::f64::consts::PI {
            d -= 2.0 * std::f64::consts::PI;
        } else if d < -std::f64::consts::PI {
            d += 2.0 * std::f64::consts::PI;
        }
        prev = a;
        let next = theta + d;
        if next <= target {
            measured = (k as f64 + (theta - target) / (theta - next)) * dt;
            break;
        }
        theta = next;
    }
    (expected, measured)
}

fn sphere_spin() -> f64 {
    let rate = 0.01;
    let body = Body {
        species: 0,
        pos: Vec3::new(10.0, 7.0, 10.0),
        vel: Vec3::new(0.07, 0.0, 0.0),
        quat: Quat::IDENTITY,
        omega: Vec3::zeros(),
    };
    let model = Model { k_e: 1.0, k_d: 0.5, dissipation: Dissipation::Reservoir };
    let mut s = sim(
        vec![Species::new(Ellipsoid::sphere(0.5).expect("shape"), 1.0)],
        &[body],
        rate,
        model,
        0.5,
        Dynamics::Overdamped,
    );
    for _ in 0..10 {
        s.step().expect("step");
    }
    s.sample().rotation_rate
}

fn restitution() -> (f64, f64) {
    let (k_d, dt, v) = (0.5, 2.5e-4, 0.01);
    let sp = Species::new(Ellipsoid::sphere(0.5).expect("shape"), 1.0);
    // Surfaces 0.3 v dt apart: the contact starts in the middle of a step.
    let gap = 0.5 * v * dt;
    let c = 10.0;
    let bodies = [
        Body {
            species: 0,
            pos: Vec3::new(c - 0.5 - gap / 2.0, c, c),
            vel: Vec3::new(v / 2.0, 0.0, 0.0),
            quat: Quat::IDENTITY,
            omega: Vec3::zeros(),
        },
        Body {
            species: 0,
            pos: Vec3::new(c + 0.5 + gap / 2.0, c, c),
            vel: Vec3::new(-v / 2.0, 0.0, 0.0),
            quat: Quat::IDENTITY,
            omega: Vec3::zeros(),
        },
    ];
    let model = Model { k_e: 1.0, k_d, dissipation: Dissipation::Contact };
    let mut s = sim(vec![sp], &bodies, 0.0, model, dt, Dynamics::Inertial);
    let mut touched = false;
    for _ in 0..10_000_000 {
        s.step().expect("step");
        if s.forces().1.n_contacts > 0 {
            touched = true;
        } else if touched {
            break;
        }
    }
    let out = (s.state.vel[1].x - s.state.vel[0].x).abs();
    let (k, m_red) = (1.0, 0.5);
    let zeta = k_d / (2.0 * f64::sqrt(k * m_red));
    (f64::exp(-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()), out / v)
}

fn energy_error(dt: f64) -> f64 {
    let shape = Ellipsoid::spheroid(0.5, 1.3).expect("shape");
    let sp = Species::new(shape, 1.0);
    let c = 10.0;
    let bodies = [
        Body {
            species: 0,
            pos: Vec3::new(c, c, c),
            vel: Vec3::new(0.02, 0.01, 0.0),
            quat: Quat::from_axis_angle(&Vec3::z(), 0.4),
            omega: Vec3::new(0.0, 0.0, 0.05),
        },
        Body {
            species: 0,
            pos: Vec3::new(c + 0.8, c + 0.2, c + 0.1),
            vel: Vec3::new(-0.02, -0.01, 0.0),
            quat: Quat::from_axis_angle(&Vec3::new(0.0, 0.6, 0.8), 1.1),
            omega: Vec3::new(0.03, 0.0, 0.0),
        },
    ];
    let model = Model { k_e: 1.0, k_d: 0.0, dissipation: Dissipation::Contact };
    let mut s = sim(vec![sp], &bodies, 0.0, model, dt, Dynamics::Inertial);
    let total = |s: &mut Simulation| {
        let mut e = s.forces().1.energy;
        for i in 0..2 {
            let r: Mat3 = s.state.quat[i].to_matrix();
            let iw = r * Mat3::from_diagonal(&sp.inertia) * r.transpose();
            e += 0.5 * sp.mass * s.state.vel[i].norm_squared()
                + 0.5 * s.state.omega[i].dot(&(iw * s.state.omega[i]));
        }
        e
    };
    let e0 = total(&mut s);
    let steps = (0.8 / dt).round() as usize;
    for _ in 0..steps {
        s.step().expect("step");
    }
    assert!(s.forces().1.n_contacts > 0, "the pair must still touch at the measurement time");
    (total(&mut s) - e0).abs() / e0
}

/// The exact-solution rows.
pub fn exact_rows() -> Vec<Value> {
    let mut rows = Vec::new();
    for alpha in [1.3, 0.7] {
        let (e, m) = jeffery(alpha);
        rows.push(row("exact", &format!("Jeffery period, alpha = {alpha} [t0]"), e, m, 1e-3));
    }
    rows.push(row("exact", "rotation rate of a free sphere (RD)", 0.5, sphere_spin(), 1e-9));
    let (e, m) = restitution();
    rows.push(row("exact", "restitution of two CD spheres", e, m, 1e-3));
    let (e1, e2) = (energy_error(0.002), energy_error(0.001));
    let ratio = e1 / e2;
    rows.push(json!({"check": "exact", "quantity": "energy error ratio err(dt)/err(dt/2), k_d = 0", "expected": 4.0, "measured": ratio, "tolerance": "in [3, 5]", "pass": (3.0..=5.0).contains(&ratio)}));
    rows.push(json!({"check": "exact", "quantity": "relative energy error at dt = 0.001, k_d = 0", "expected": 0.0, "measured": e2, "tolerance": "< 1e-5", "pass": e2 < 1e-5}));
    rows
}

/// Runs the command.
pub fn run(a: &ValidateArgs) -> Result<(), CliError> {
    let rows = match a.which.as_str() {
        "exact" => exact_rows(),
        w => {
            return Err(CliError::Input(format!(
                "spherojam validate: unknown check set `{w}` (available: exact)"
            )));
        }
    };
    let text = serde_json::to_string_pretty(&json!({"rows": rows})).expect("json") + "\n";
    match &a.json {
        Some(p) => std::fs::write(p, text).map_err(|source| CliError::write(p.clone(), source)),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}
