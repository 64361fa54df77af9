//! Contracts of the dynamics (integrator, dissipation models, Lees-Edwards boundaries), each
//! checked against a prediction made here, independently of the engine. Units: `k_e = 1`,
//! small radius 0.5, small mass 1; `w = sqrt(k / m_red)` with `k = k_e / d^2` is the contact
//! frequency of two spheres whose radii sum to `d`.
//!
//! 1. **Restitution (CD).** Two spheres colliding head-on leave with
//!    `e = exp(-pi zeta / sqrt(1 - zeta^2))`, `zeta = k_d / (2 sqrt(k m_red))`: equal spheres
//!    (`d = 1`, `m_red = 1/2`) and a small-big pair (`d = 1.2`, masses 1 and `1.4^3`). The
//!    dashpot switches on and off with the overlap, a jump that velocity Verlet integrates with a
//!    first-order error: the contact starts in the middle of a step (no error at leading order)
//!    and the exit step leaves at most `|de/e| <= k_d dt / (2 m_red)`. Asserted: that bound
//!    (plus `1e-5` for the smooth `O(dt^2)` part) at `dt = 1e-3` and `2.5e-4`, and `1e-3`
//!    relative at `dt = 1e-3`.
//! 2. **Energy without dissipation** (`k_d = 0`). *Spheres*: the contact is linear and starts
//!    exactly at a step boundary, so the velocity-Verlet map of the relative coordinate,
//!    `u += (dt/2) a(x); x += dt u; u += (dt/2) a(x)` with `a = -w^2 max(x, 0)`, iterated
//!    here on its own, predicts the energy after separation. The error is that of the exit
//!    step (the force is continuous, its derivative is not); asserted: the engine's relative
//!    energy error within `1e-5` relative of the map's at `dt = 0.005` and `0.0025`, below
//!    `(w dt)^2` and `< 1e-5` at `0.0025`.
//!    *Spheroids* (`alpha = 1.3`, oblique, spinning, with elastic torques): inside the contact
//!    (smooth, nonlinear) the error at a fixed time halves its `dt` with a ratio in `[3, 5]`
//!    (second order); after separation it is `< 1e-5`.
//! 3. **Torque-free symmetric top** (`alpha = 1.3, 0.7`, inertial). `L = I_w omega` stays
//!    constant (every component to `1e-8 |L|`), `u . L_hat` is constant (`1e-8`), and the
//!    symmetry axis precesses about `L` by the angle `|L| t / I_perp`,
//!    `I_perp = m (a^2 + b^2) / 5`, within `1e-6` relative (`dt = 1e-3`, 19 rad).
//! 4. **Unit quaternions.** One spinning spheroid, `10^6` steps: `| |q| - 1 | < 1e-14` at
//!    every step.
//! 5. **Jeffery orbits (RD, overdamped).** An isolated spheroid with its axis in the
//!    flow-gradient plane rotates with period `T = 2 pi (alpha + 1/alpha) / gamma_dot`
//!    (measured between crossings of `u_x = 0` with the same sign, two periods), and first
//!    reaches `u_x = 0` at `(psi_0 + pi/2)(alpha^2 + 1) / (gamma_dot alpha)`,
//!    `tan psi_0 = alpha tan phi_0` (Jeffery's solution): both within `1e-5` relative for
//!    `alpha = 1.3, 0.7` (`gamma_dot dt = 0.005`); `u_z` stays `0` (`1e-12`). A sphere spins
//!    at `omega = -gamma_dot/2 e_z` (to `1e-10 gamma_dot`).
//! 6. **Affine flow and the Lees-Edwards boundary** (`gamma_dot = 0.01`, box `10^3`).
//!    (a) Spheres on the affine state (`v = gamma_dot y e_x`, `omega = -gamma_dot/2 e_z`)
//!    stay on it for CD inertial, RD inertial and RD overdamped: velocities to `1e-12
//!    gamma_dot L`, `omega` to `1e-11 gamma_dot` (round-off of `omega -> L -> omega` each step
//!    over `2 10^4` steps), positions `x_0 + gamma_dot y_0 t` (mod `L_x`)
//!    to `1e-8`, through ten wraps in x. (b) Free particles (CD, no contact) with velocities
//!    across the flow cross the y boundary up to 11 times: wrapped positions equal the straight
//!    line mapped through the sheared images (`x - k gamma_dot t L_y`, `y - k L_y`) to `1e-8`
//!    and `v_x` jumps by exactly `-k gamma_dot L_y` (`1e-12 gamma_dot L`). (c) Inertial RD with
//!    small `k_d` (relaxation time 100) across the boundary follows the analytic solution
//!    `c_x = e^{-t/tau} (c_x0 - gamma_dot c_y0 t)` of the velocity relative to the local flow:
//!    velocities to `1e-6 gamma_dot L`, positions to `1e-5`, `omega` to `1e-9` (integration
//!    error, `(dt/tau)^2`). (d) A spinning spheroid pair in contact across the sheared boundary feels
//!    the same elastic and CD forces and torques as its copy in the bulk (`1e-12` relative).
//! 7. **Balance laws (CD).** Eight overlapping spheroids (`alpha = 1.3`, two sizes, random
//!    orientations, velocities and spins) far from every boundary: at every force evaluation
//!    `sum f = 0` and `sum (r x f + tau) = 0` to `1e-14` of the summed magnitudes; total
//!    momentum conserved to `1e-13` of `sum m |v|`; total angular momentum
//!    `sum (r x m v + I_w omega)` is conserved to round-off (velocity Verlet kicks `m v` and
//!    `L = I_w omega` with the forces and torques, whose moments cancel pair by pair, and
//!    drifts and rotates bodies at constant momentum): its drift relative to
//!    `sum m |r - R| |v - V| + |I_w omega|` is `< 1e-12` at `dt = 0.005` and `dt / 2`.
//! 8. **Default time step on a dense packing.** `Mixture::new(64, 0.70, alpha)` at
//!    `gamma_dot = 1e-3` up to strain 0.2 from the (highly overlapped) random state, with
//!    `DEFAULT_DT`: CD inertial (`alpha = 1.3`), RD inertial and RD overdamped (`alpha = 0.8`).
//!    Positions finite and in the box, the elastic energy never above its initial value and
//!    below `1%` of it at the end, kinetic energy per particle below the initial elastic
//!    energy, final `max_overlap < 0.2`, and the mean pressure over strain `[0.1, 0.2]` changes
//!    by less than `5%` when `dt` is halved.
//! 9. **Stopping the shear.** `Simulation::stop_shear` on a sheared packing (64 particles,
//!    `alpha = 1.3`, `phi = 0.60`, `gamma_dot = 1e-2`, 400 steps) to which a uniform drift
//!    `(0.3, -0.2, 0.1)` was added: afterwards the total momentum is `< 1e-14 sum m |v|`, the
//!    relative velocities of all pairs are those before minus the affine flow's
//!    (`1e-14`), `omega_z` rose by `gamma_dot / 2` exactly, and the shear rate is 0.

use spherojam_core::LeesEdwards;
use spherojam_core::Simulation;
use spherojam_core::State;
use spherojam_core::contact::{self, ContactOptions, contact};
use spherojam_core::rng::{Xoshiro256pp, uniform, unit_quaternion, unit_vector};
use spherojam_core::{DEFAULT_DT, Dynamics};
use spherojam_core::{DEFAULT_SKIN, NeighborList};
use spherojam_core::{Dissipation, Model, SerialBackend, System};
use spherojam_core::{Ellipsoid, Mat3, Quat, Vec3};
use spherojam_core::{Mixture, sheared_mixture};
use spherojam_core::{Species, SpeciesTable};
use std::f64::consts::PI;

/// One hand-placed particle.
#[derive(Clone, Copy, Debug)]
struct Body {
    species: u16,
    pos: Vec3,
    vel: Vec3,
    quat: Quat,
    omega: Vec3,
}

impl Body {
    fn new(species: u16, pos: Vec3, vel: Vec3) -> Self {
        Body { species, pos, vel, quat: Quat::IDENTITY, omega: Vec3::zeros() }
    }
}

fn cubic(l: f64, rate: f64) -> LeesEdwards {
    LeesEdwards::new(Vec3::new(l, l, l), rate).unwrap()
}

fn model(k_d: f64, dissipation: Dissipation) -> Model {
    Model { k_e: 1.0, k_d, dissipation }
}

fn build(
    species: Vec<Species>,
    bodies: &[Body],
    boxx: LeesEdwards,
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
    let sys = System { species: SpeciesTable { species }, boxx, model };
    let list = NeighborList::new(DEFAULT_SKIN);
    Simulation::new(sys, state, list, Box::new(SerialBackend::new()), dt, dynamics).unwrap()
}

fn sphere(r: f64, m: f64) -> Species {
    Species::new(Ellipsoid::sphere(r).unwrap(), m)
}

fn spheroid(r: f64, alpha: f64, m: f64) -> Species {
    Species::new(Ellipsoid::spheroid(r, alpha).unwrap(), m)
}

fn species_of(sim: &Simulation, i: usize) -> Species {
    sim.sys.species.species[sim.state.species[i] as usize]
}

/// World-frame inertia tensor of particle `i`, from its body moments.
fn world_inertia(sim: &Simulation, i: usize) -> Mat3 {
    let r = sim.state.quat[i].to_matrix();
    r * Mat3::from_diagonal(&species_of(sim, i).inertia) * r.transpose()
}

fn spin_momentum(sim: &Simulation, i: usize) -> Vec3 {
    world_inertia(sim, i) * sim.state.omega[i]
}

/// Translational kinetic, rotational kinetic and elastic energy (totals).
fn energies(sim: &mut Simulation) -> (f64, f64, f64) {
    let (mut kt, mut kr) = (0.0, 0.0);
    for i in 0..sim.state.len() {
        kt += 0.5 * species_of(sim, i).mass * sim.state.vel[i].norm_squared();
        kr += 0.5 * sim.state.omega[i].dot(&spin_momentum(sim, i));
    }
    (kt, kr, sim.forces().1.energy)
}

fn total_energy(sim: &mut Simulation) -> f64 {
    let (a, b, c) = energies(sim);
    a + b + c
}

/// Steps until the pair has touched and separated again.
fn collide(sim: &mut Simulation) {
    let mut touched = false;
    for _ in 0..10_000_000 {
        sim.step().unwrap();
        if sim.forces().1.n_contacts > 0 {
            touched = true;
        } else if touched {
            return;
        }
    }
    panic!("the pair never separated");
}

/// Two spheres in their centre-of-mass frame, approaching along x with relative speed
/// `v_rel`, surfaces `gap` apart.
fn head_on(
    (r1, r2): (f64, f64),
    (m1, m2): (f64, f64),
    v_rel: f64,
    gap: f64,
    k_d: f64,
    dt: f64,
) -> Simulation {
    let (d, mt, c) = (r1 + r2, m1 + m2, 10.0);
    let x1 = c - (d + gap) * m2 / mt;
    let bodies = [
        Body::new(0, Vec3::new(x1, c, c), Vec3::new(v_rel * m2 / mt, 0.0, 0.0)),
        Body::new(1, Vec3::new(x1 + d + gap, c, c), Vec3::new(-v_rel * m1 / mt, 0.0, 0.0)),
    ];
    let species = vec![sphere(r1, m1), sphere(r2, m2)];
    build(
        species,
        &bodies,
        cubic(20.0, 0.0),
        model(k_d, Dissipation::Contact),
        dt,
        Dynamics::Inertial,
    )
}

const PAIRS: [((f64, f64), (f64, f64)); 2] =
    [((0.5, 0.5), (1.0, 1.0)), ((0.5, 0.7), (1.0, 2.744 /* 1.4^3 */))];

fn reduced_mass((m1, m2): (f64, f64)) -> f64 {
    m1 * m2 / (m1 + m2)
}

#[test]
fn cd_head_on_collision_restitution() {
    let (k_d, v_rel) = (0.5, 0.01);
    for (radii, masses) in PAIRS {
        let d = radii.0 + radii.1;
        let m_red = reduced_mass(masses);
        let zeta = k_d / (2.0 * (m_red / (d * d)).sqrt());
        let expected = (-PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
        for dt in [1e-3, 2.5e-4] {
            // Surfaces v_rel dt / 2 apart: the dashpot switches on in the middle of a step.
            let mut sim = head_on(radii, masses, v_rel, 0.5 * v_rel * dt, k_d, dt);
            collide(&mut sim);
            let s = &sim.state;
            let e = (s.vel[1].x - s.vel[0].x) / v_rel;
            let err = e / expected - 1.0;
            let bound = k_d * dt / (2.0 * m_red) + 1e-5;
            println!(
                "restitution d = {d}, dt = {dt}: e = {e:.8}, expected {expected:.8}, relative error {err:.2e} (bound {bound:.2e})"
            );
            assert!(
                err.abs() <= bound,
                "d = {d}, dt = {dt}: e = {e:.10} vs exp(-pi zeta/sqrt(1-zeta^2)) = {expected:.10}: relative error {err:.3e} > first-order exit bound {bound:.3e}"
            );
            if dt == 1e-3 {
                assert!(err.abs() < 1e-3, "d = {d}: e = {e} vs {expected}: {err:.3e}");
            }
            // Head-on spheres: no transverse motion, no spin, momentum conserved.
            let p = s.vel[0] * masses.0 + s.vel[1] * masses.1;
            let side = s.vel.iter().chain(&s.omega).map(|v| v.yz().norm()).fold(0.0, f64::max);
            let spin = s.omega.iter().map(|w| w.norm()).fold(0.0, f64::max);
            assert!(
                p.norm() < 1e-16 && side < 1e-16 && spin < 1e-16,
                "d = {d}: momentum {p:?}, transverse velocity {side:e}, spin {spin:e}"
            );
        }
    }
}

/// The velocity-Verlet map of the relative coordinate of a linear contact
/// `m_red x'' = -k max(x, 0)` (`x` the overlap) entered at a step boundary with speed `v`:
/// the relative energy error after separation.
fn verlet_linear_contact(d: f64, m_red: f64, v: f64, dt: f64) -> f64 {
    let w2 = 1.0 / (d * d) / m_red;
    let a = |x: f64| -w2 * x.max(0.0);
    let (mut x, mut u) = (0.0f64, v);
    loop {
        u += 0.5 * dt * a(x);
        x += dt * u;
        u += 0.5 * dt * a(x);
        if x < 0.0 {
            return (u / v).powi(2) - 1.0;
        }
    }
}

/// Two spinning spheroids touching exactly (`mu = 1`) and approaching obliquely.
fn spheroid_pair(dt: f64) -> Simulation {
    let shape = Ellipsoid::spheroid(0.5, 1.3).unwrap();
    let qa = Quat::from_axis_angle(&Vec3::new(0.3, -0.2, 1.0).normalize(), 0.7);
    let qb = Quat::from_axis_angle(&Vec3::new(-0.5, 0.8, 0.1).normalize(), 2.1);
    let ra = Vec3::new(10.0, 10.0, 10.0);
    let dir = Vec3::new(1.0, 0.35, -0.2).normalize();
    let opts = ContactOptions { guess: None, reject_separated: false };
    // mu is homogeneous of degree 1 in the separation: scale it to touching.
    let mu = contact(
        &contact::Body { pos: ra, quat: qa, shape },
        &contact::Body { pos: ra + dir, quat: qb, shape },
        1.0,
        opts,
    )
    .unwrap()
    .mu;
    let rb = ra + dir / mu;
    let va = Vec3::new(0.01, -0.002, 0.001);
    let bodies = [
        Body { species: 0, pos: ra, vel: va, quat: qa, omega: Vec3::new(0.002, 0.004, -0.003) },
        Body { species: 0, pos: rb, vel: -va, quat: qb, omega: Vec3::new(-0.001, 0.003, 0.005) },
    ];
    let m = model(0.0, Dissipation::Contact);
    build(vec![Species::new(shape, 1.0)], &bodies, cubic(20.0, 0.0), m, dt, Dynamics::Inertial)
}

#[test]
fn energy_conservation_without_dissipation_is_second_order() {
    // Spheres: the velocity-Verlet map of the linear contact, iterated here.
    let v_rel = 0.01;
    for (radii, masses) in PAIRS {
        let d = radii.0 + radii.1;
        let m_red = reduced_mass(masses);
        let e0 = 0.5 * m_red * v_rel * v_rel;
        for dt in [0.005, 0.0025] {
            let mut sim = head_on(radii, masses, v_rel, 0.0, 0.0, dt);
            collide(&mut sim);
            let err = total_energy(&mut sim) / e0 - 1.0;
            let expected = verlet_linear_contact(d, m_red, v_rel, dt);
            let wdt2 = dt * dt / (d * d) / m_red;
            println!(
                "spheres d = {d}, dt = {dt}: dE/E = {err:.6e}, velocity-Verlet map {expected:.6e}, (w dt)^2 = {wdt2:.3e}"
            );
            assert!(
                (err / expected - 1.0).abs() < 1e-5,
                "spheres d = {d}, dt = {dt}: energy error {err:.6e} vs the velocity-Verlet map {expected:.6e}"
            );
            assert!(err.abs() < wdt2, "spheres d = {d}, dt = {dt}: dE/E = {err:.3e} > (w dt)^2");
            if dt == 0.0025 {
                assert!(err.abs() < 1e-5, "spheres d = {d}, dt = {dt}: dE/E = {err:.3e}");
            }
        }
    }
    // Spheroids at an angle, with rotation: order of the error inside the contact.
    let t_mid = 1.0; // the contact lasts about 2.17
    let mut mid_errors = Vec::new();
    for dt in [0.00125, 0.000625] {
        let mut sim = spheroid_pair(dt);
        let (_, rot0, _) = energies(&mut sim);
        let e0 = total_energy(&mut sim);
        for _ in 0..(t_mid / dt).round() as u64 {
            sim.step().unwrap();
        }
        assert!(sim.forces().1.n_contacts == 1, "the pair must still touch at t = {t_mid}");
        let (_, rot_mid, _) = energies(&mut sim);
        let mid = total_energy(&mut sim) / e0 - 1.0;
        collide(&mut sim);
        let (_, rot1, _) = energies(&mut sim);
        let end = total_energy(&mut sim) / e0 - 1.0;
        println!(
            "spheroids dt = {dt}: dE/E at t = {t_mid}: {mid:.4e}; after separation {end:.4e}; rotational energy {rot0:.3e} -> {rot_mid:.3e} -> {rot1:.3e} of {e0:.3e}"
        );
        assert!(
            (rot1 - rot0).abs() > 0.01 * e0,
            "the collision must exchange rotational energy: {rot0:e} -> {rot1:e}"
        );
        assert!(end.abs() < 1e-5, "spheroids dt = {dt}: dE/E after separation {end:.3e}");
        mid_errors.push(mid);
    }
    let ratio = mid_errors[0] / mid_errors[1];
    println!("spheroids: error ratio dt / (dt/2) inside the contact = {ratio:.3}");
    assert!(
        (3.0..=5.0).contains(&ratio),
        "spheroid energy error ratio for dt -> dt/2 is {ratio:.3} (errors {mid_errors:?}): not second order"
    );
}

/// One free spheroid spinning about no principal axis, in a big box without shear.
fn free_top(alpha: f64, dt: f64) -> Simulation {
    let body = Body {
        species: 0,
        pos: Vec3::new(10.0, 10.0, 10.0),
        vel: Vec3::zeros(),
        quat: Quat::from_axis_angle(&Vec3::new(0.2, 0.9, -0.4).normalize(), 1.1),
        omega: Vec3::new(0.7, -0.4, 0.5),
    };
    let sp = vec![spheroid(0.5, alpha, 1.0)];
    build(sp, &[body], cubic(20.0, 0.0), model(0.0, Dissipation::Contact), dt, Dynamics::Inertial)
}

#[test]
fn torque_free_spheroid_precesses_at_the_rigid_body_rate() {
    let dt = 1e-3;
    for alpha in [1.3, 0.7] {
        let mut sim = free_top(alpha, dt);
        let sp = species_of(&sim, 0);
        let shape = sp.shape;
        let i_perp = sp.mass * (shape.a * shape.a + shape.b * shape.b) / 5.0;
        let l0 = spin_momentum(&sim, 0);
        let lh = l0.normalize();
        let u0 = sim.state.quat[0].axis_x();
        assert!(lh.cross(&u0).norm() > 0.3, "omega must not be along a principal axis");
        let project = |u: Vec3| (u - lh * lh.dot(&u)).normalize();
        let mut p_prev = project(u0);
        let (mut angle, mut dl, mut dc) = (0.0, 0.0f64, 0.0f64);
        for _ in 0..20_000 {
            sim.step().unwrap();
            let u = sim.state.quat[0].axis_x();
            let p = project(u);
            angle += lh.dot(&p_prev.cross(&p)).atan2(p_prev.dot(&p));
            p_prev = p;
            dl = dl.max((spin_momentum(&sim, 0) - l0).norm() / l0.norm());
            dc = dc.max((lh.dot(&u) - lh.dot(&u0)).abs());
        }
        let expected = l0.norm() * sim.time / i_perp;
        let err = angle / expected - 1.0;
        println!(
            "alpha {alpha}: precession angle {angle:.9} expected |L| t / I_perp = {expected:.9} (relative {err:.2e}); max |L - L0|/|L0| = {dl:.2e}; max |d(u.L_hat)| = {dc:.2e}"
        );
        assert!(err.abs() < 1e-6, "alpha {alpha}: precession {angle} vs {expected}: {err:.3e}");
        assert!(dl < 1e-8, "alpha {alpha}: angular momentum drift {dl:.3e}");
        assert!(dc < 1e-8, "alpha {alpha}: u . L_hat drift {dc:.3e}");
    }
}

#[test]
fn quaternion_norm_stays_unit_over_a_million_steps() {
    let mut sim = free_top(1.3, 0.01);
    let mut worst = 0.0f64;
    for _ in 0..1_000_000 {
        sim.step().unwrap();
        worst = worst.max((sim.state.quat[0].norm_squared().sqrt() - 1.0).abs());
    }
    let end = (sim.state.quat[0].norm_squared().sqrt() - 1.0).abs();
    println!("quaternion: max | |q| - 1 | over 1e6 steps {worst:.2e}, at the end {end:.2e}");
    assert!(worst < 1e-14 && end < 1e-14, "| |q| - 1 | reached {worst:.3e} (end {end:.3e})");
}

/// Overdamped RD spheroid with its axis at angle `phi0` in the flow-gradient plane.
fn jeffery_sim(alpha: f64, rate: f64, phi0: f64, dt: f64) -> Simulation {
    let body = Body {
        species: 0,
        pos: Vec3::new(10.0, 10.0, 10.0),
        vel: Vec3::zeros(),
        quat: Quat::from_axis_angle(&Vec3::z(), phi0),
        omega: Vec3::zeros(),
    };
    let m = model(0.5, Dissipation::Reservoir);
    build(vec![spheroid(0.5, alpha, 1.0)], &[body], cubic(20.0, rate), m, dt, Dynamics::Overdamped)
}

#[test]
fn jeffery_orbit_period_in_overdamped_rd() {
    let (rate, phi0, dt): (f64, f64, f64) = (0.01, 0.3, 0.5);
    for alpha in [1.3f64, 0.7] {
        let period = 2.0 * PI * (alpha + 1.0 / alpha) / rate;
        let psi0 = (alpha * phi0.tan()).atan();
        let first = (psi0 + 0.5 * PI) * (alpha * alpha + 1.0) / (rate * alpha);
        let mut sim = jeffery_sim(alpha, rate, phi0, dt);
        let mut crossings = Vec::new();
        let mut prev = sim.state.quat[0].axis_x().x;
        let mut uz = 0.0f64;
        while crossings.len() < 3 {
            sim.step().unwrap();
            let u = sim.state.quat[0].axis_x();
            if prev > 0.0 && u.x <= 0.0 {
                crossings.push(sim.time - dt + dt * prev / (prev - u.x));
            }
            prev = u.x;
            uz = uz.max(u.z.abs());
            assert!(sim.time < 10.0 * period, "no Jeffery orbit");
        }
        let measured = (crossings[2] - crossings[0]) / 2.0;
        let err = measured / period - 1.0;
        let err_first = crossings[0] / first - 1.0;
        println!(
            "Jeffery alpha {alpha}: period {measured:.6} expected {period:.6} (relative {err:.2e}); first crossing {:.6} expected {first:.6} ({err_first:.2e}); max |u_z| {uz:.1e}",
            crossings[0]
        );
        assert!(err.abs() < 1e-5, "alpha {alpha}: period {measured} vs {period}: {err:.3e}");
        assert!(
            err_first.abs() < 1e-5,
            "alpha {alpha}: first crossing {} vs Jeffery {first}: {err_first:.3e}",
            crossings[0]
        );
        assert!(uz < 1e-12, "alpha {alpha}: axis left the flow-gradient plane: |u_z| = {uz:e}");
    }
    let mut sim = jeffery_sim(1.0, rate, phi0, dt);
    for _ in 0..100 {
        sim.step().unwrap();
    }
    let dev = (sim.state.omega[0] - Vec3::new(0.0, 0.0, -0.5 * rate)).norm();
    println!("sphere: omega = {:?}, |omega + gamma_dot/2 e_z| = {dev:.1e}", sim.state.omega[0]);
    assert!(dev < 1e-10 * rate, "sphere spins at {:?}, not -gamma_dot/2 e_z", sim.state.omega[0]);
}

/// Smallest distance between `a` and `b` modulo `l`.
fn periodic_diff(a: f64, b: f64, l: f64) -> f64 {
    let d = a - b;
    (d - l * (d / l).round()).abs()
}

#[test]
fn affine_flow_stays_affine_through_the_boundary() {
    let (rate, l) = (0.01, 10.0);
    let gl = rate * l;
    let w_aff = Vec3::new(0.0, 0.0, -0.5 * rate);
    let sp = sphere(0.5, 1.0);
    // Five spheres on separate z layers (2 apart): they never touch.
    let layer = |i: usize| 1.0 + 2.0 * i as f64;

    // (a) The affine state is stationary, through ten wraps along x.
    for (diss, dynamics) in [
        (Dissipation::Contact, Dynamics::Inertial),
        (Dissipation::Reservoir, Dynamics::Inertial),
        (Dissipation::Reservoir, Dynamics::Overdamped),
    ] {
        let bodies: Vec<Body> = [0.3, 2.7, 5.0, 7.9, 9.6]
            .iter()
            .enumerate()
            .map(|(i, &y)| Body {
                species: 0,
                pos: Vec3::new(1.0 + 2.0 * i as f64, y, layer(i)),
                vel: Vec3::new(rate * y, 0.0, 0.0),
                quat: Quat::from_axis_angle(&Vec3::new(1.0, 2.0, 3.0).normalize(), i as f64),
                omega: w_aff,
            })
            .collect();
        let (dt, steps) = (0.05, 20_000);
        let mut sim = build(vec![sp], &bodies, cubic(l, rate), model(0.5, diss), dt, dynamics);
        for _ in 0..steps {
            sim.step().unwrap();
        }
        let t = steps as f64 * dt;
        let s = &sim.state;
        let (mut dv, mut dw, mut dx) = (0.0f64, 0.0f64, 0.0f64);
        for (i, b) in bodies.iter().enumerate() {
            dv = dv.max((s.vel[i] - Vec3::new(rate * s.pos[i].y, 0.0, 0.0)).norm() / gl);
            dw = dw.max((s.omega[i] - w_aff).norm() / rate);
            let x = b.pos.x + rate * b.pos.y * t;
            dx = dx.max(periodic_diff(s.pos[i].x, x, l)).max((s.pos[i] - b.pos).yz().norm());
        }
        println!(
            "affine {diss:?} {dynamics:?}: |v - gamma_dot y e_x|/(gamma_dot L) {dv:.1e}, |omega - omega_aff|/gamma_dot {dw:.1e}, position {dx:.1e}"
        );
        assert!(dv < 1e-12, "{diss:?} {dynamics:?}: left the affine flow: {dv:.3e}");
        assert!(dw < 1e-11, "{diss:?} {dynamics:?}: spin left -gamma_dot/2: {dw:.3e}");
        assert!(dx < 1e-8, "{diss:?} {dynamics:?}: x(t) not affine: {dx:.3e}");
    }

    // (b) Free flight (CD, no contact) across the y boundary; (c) inertial RD with slow drag.
    let c_y = [0.05, -0.07, 0.11, -0.03, 0.08];
    for (diss, k_d, steps) in
        [(Dissipation::Contact, 0.5, 20_000u64), (Dissipation::Reservoir, 0.01, 12_000)]
    {
        let rd = diss == Dissipation::Reservoir;
        let dt = 0.05;
        let bodies: Vec<Body> = c_y
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                let y = 1.0 + 1.9 * i as f64;
                let vel = Vec3::new(
                    rate * y + 0.01 * (i as f64 - 2.0),
                    if rd { 2.0 * c } else { c },
                    0.0,
                );
                Body {
                    species: 0,
                    pos: Vec3::new(1.0 + 1.7 * i as f64, y, layer(i)),
                    vel,
                    quat: Quat::IDENTITY,
                    omega: Vec3::new(0.02, -0.01, 0.03),
                }
            })
            .collect();
        let m = model(k_d, diss);
        let mut sim = build(vec![sp], &bodies, cubic(l, rate), m, dt, Dynamics::Inertial);
        let mut wraps = vec![0i64; bodies.len()];
        let mut prev_y: Vec<f64> = bodies.iter().map(|b| b.pos.y).collect();
        for _ in 0..steps {
            sim.step().unwrap();
            for (i, y) in sim.state.pos.iter().map(|p| p.y).enumerate() {
                wraps[i] += ((prev_y[i] - y) / l).round() as i64;
                prev_y[i] = y;
            }
            assert_eq!(sim.forces().1.n_contacts, 0, "the particles must never touch");
        }
        let t = steps as f64 * dt;
        let tau = 1.0 / k_d; // m / k_d
        let (mut dv, mut dx, mut dw) = (0.0f64, 0.0f64, 0.0f64);
        for (i, b) in bodies.iter().enumerate() {
            // Unwrapped analytic motion: position, velocity, angular velocity.
            let (x, y, v, w) = if rd {
                let e = (-t / tau).exp();
                let (cx0, cy0) = (b.vel.x - rate * b.pos.y, b.vel.y);
                let y = b.pos.y + cy0 * tau * (1.0 - e);
                let cx = e * (cx0 - rate * cy0 * t);
                let int_cx =
                    cx0 * tau * (1.0 - e) - rate * cy0 * tau * tau * (1.0 - e * (1.0 + t / tau));
                let int_y = b.pos.y * t + cy0 * tau * (t - tau * (1.0 - e));
                let v = Vec3::new(cx + rate * y, cy0 * e, 0.0);
                (b.pos.x + int_cx + rate * int_y, y, v, w_aff + (b.omega - w_aff) * e)
            } else {
                (b.pos.x + b.vel.x * t, b.pos.y + b.vel.y * t, b.vel, b.omega)
            };
            let k = (y / l).floor();
            assert_eq!(wraps[i], k as i64, "particle {i}: wraps through y");
            let s = &sim.state;
            dv = dv.max((s.vel[i] - (v - Vec3::new(k * gl, 0.0, 0.0))).norm() / gl);
            dx = dx.max(periodic_diff(s.pos[i].x, x - k * rate * t * l, l));
            dx = dx.max((s.pos[i].y - (y - k * l)).abs()).max((s.pos[i].z - b.pos.z).abs());
            dw = dw.max((s.omega[i] - w).norm());
        }
        // Free flight keeps omega up to the round-off of omega -> L -> omega each step.
        let (tv, tx, tw) = if rd { (1e-6, 1e-5, 1e-9) } else { (1e-12, 1e-8, 1e-12) };
        println!(
            "crossing {diss:?}: wraps {wraps:?}; velocity {dv:.1e} (tol {tv:.0e}), position {dx:.1e} (tol {tx:.0e}), omega {dw:.1e} (tol {tw:.0e})"
        );
        assert!(wraps.iter().filter(|&&k| k != 0).count() >= 4, "too few crossings: {wraps:?}");
        assert!(
            dv < tv,
            "{diss:?}: velocity after crossing differs from the prediction by {dv:.3e} gamma_dot L"
        );
        assert!(
            dx < tx,
            "{diss:?}: position differs from the sheared-image prediction by {dx:.3e}"
        );
        assert!(dw < tw, "{diss:?}: angular velocity differs by {dw:.3e}");
    }

    // (d) A spheroid pair in contact across the sheared boundary, and its copy in the bulk.
    let mut boxx = cubic(l, rate);
    boxx.set_strain(0.37);
    let offset = boxx.offset();
    let qa = Quat::from_axis_angle(&Vec3::new(0.1, 0.7, -0.3).normalize(), 0.9);
    let qb = Quat::from_axis_angle(&Vec3::new(-0.6, 0.2, 0.5).normalize(), 1.7);
    let (ri, rj) = (Vec3::new(5.0, 9.8, 5.0), Vec3::new(5.3, 10.6, 5.1)); // rj above the box
    let (ci, cj) = (Vec3::new(0.003, -0.002, 0.001), Vec3::new(-0.001, 0.004, 0.002));
    let (wi, wj) = (Vec3::new(0.01, -0.02, 0.005), Vec3::new(-0.003, 0.006, 0.02));
    let pair = |ri: Vec3, rj: Vec3, vi: Vec3, vj: Vec3| {
        [
            Body { species: 0, pos: ri, vel: vi, quat: qa, omega: wi },
            Body { species: 0, pos: rj, vel: vj, quat: qb, omega: wj },
        ]
    };
    let flow = |y: f64| Vec3::new(rate * y, 0.0, 0.0);
    // Across: j is the image of a particle at (rj.x - offset, rj.y - L), moving gamma_dot L slower.
    let across = pair(
        ri,
        rj - Vec3::new(offset, l, 0.0),
        flow(ri.y) + ci,
        flow(rj.y) + cj - Vec3::new(gl, 0.0, 0.0),
    );
    let shift = Vec3::new(0.0, 5.0, 0.0);
    let bulk = pair(ri - shift, rj - shift, flow(ri.y - 5.0) + ci, flow(rj.y - 5.0) + cj);
    let mut forces = Vec::new();
    for bodies in [across, bulk] {
        let sp = vec![spheroid(0.5, 1.3, 1.0)];
        let mut sim =
            build(sp, &bodies, boxx, model(0.5, Dissipation::Contact), 0.01, Dynamics::Inertial);
        let (f, totals) = sim.forces();
        assert_eq!(totals.n_contacts, 1, "the pair must overlap");
        forces.push((f.force.clone(), f.torque.clone()));
    }
    let scale = forces[1].0[0].norm();
    let mut diff = 0.0f64;
    for k in 0..2 {
        diff = diff.max((forces[0].0[k] - forces[1].0[k]).norm() / scale);
        diff = diff.max((forces[0].1[k] - forces[1].1[k]).norm() / scale);
    }
    println!(
        "pair across the boundary vs bulk copy: relative difference of forces and torques {diff:.1e} (|f| = {scale:.3e})"
    );
    assert!(
        diff < 1e-12,
        "across the sheared boundary {:?} vs bulk {:?}: relative difference {diff:.3e}",
        forces[0],
        forces[1]
    );
}

/// Eight overlapping spheroids of two sizes around the centre of a big box.
fn cluster(dt: f64) -> Simulation {
    let mut rng = Xoshiro256pp::new(2024);
    let species = vec![spheroid(0.5, 1.3, 1.0), spheroid(0.7, 1.3, 1.4f64.powi(3))];
    let c = Vec3::new(10.0, 10.0, 10.0);
    let bodies: Vec<Body> = (0..8)
        .map(|i| Body {
            species: (i % 2) as u16,
            pos: c + unit_vector(&mut rng) * (1.2 * uniform(&mut rng).cbrt()),
            vel: unit_vector(&mut rng) * 0.05,
            quat: unit_quaternion(&mut rng),
            omega: unit_vector(&mut rng) * 0.1,
        })
        .collect();
    build(
        species,
        &bodies,
        cubic(20.0, 0.0),
        model(0.5, Dissipation::Contact),
        dt,
        Dynamics::Inertial,
    )
}

/// Total momentum, total angular momentum about the origin, and the scales
/// `sum m |v|` and `sum m |r - R| |v - V| + |I_w omega|`.
fn balance(sim: &Simulation) -> (Vec3, Vec3, f64, f64) {
    let n = sim.state.len();
    let s = &sim.state;
    let m: Vec<f64> = (0..n).map(|i| species_of(sim, i).mass).collect();
    let mt: f64 = m.iter().sum();
    let rc = (0..n).map(|i| s.pos[i] * m[i]).sum::<Vec3>() / mt;
    let p: Vec3 = (0..n).map(|i| s.vel[i] * m[i]).sum();
    let vc = p / mt;
    let l: Vec3 = (0..n).map(|i| s.pos[i].cross(&(s.vel[i] * m[i])) + spin_momentum(sim, i)).sum();
    let p_scale = (0..n).map(|i| m[i] * s.vel[i].norm()).sum();
    let l_scale = (0..n)
        .map(|i| {
            m[i] * (s.pos[i] - rc).norm() * (s.vel[i] - vc).norm() + spin_momentum(sim, i).norm()
        })
        .sum();
    (p, l, p_scale, l_scale)
}

#[test]
fn cd_conserves_momentum_and_angular_momentum() {
    let mut drifts = Vec::new();
    for dt in [0.005, 0.0025] {
        let mut sim = cluster(dt);
        let (p0, l0, _, _) = balance(&sim);
        let contacts0 = sim.forces().1.n_contacts;
        let (mut dp, mut dl, mut p_scale, mut l_scale) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let mut torque_balance = 0.0f64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..(20.0 / dt).round() as u64 {
            sim.step().unwrap();
            let (p, l, ps, ls) = balance(&sim);
            dp = dp.max((p - p0).norm());
            dl = dl.max((l - l0).norm());
            p_scale = p_scale.max(ps);
            l_scale = l_scale.max(ls);
            // Balance of the pair forces and torques at this evaluation.
            let pos = sim.state.pos.clone();
            let (f, _) = sim.forces();
            let (mut sum, mut sum_t, mut mag) = (Vec3::zeros(), Vec3::zeros(), 1e-300);
            for (k, r) in pos.iter().enumerate() {
                sum += f.force[k];
                sum_t += r.cross(&f.force[k]) + f.torque[k];
                mag += r.norm() * f.force[k].norm() + f.torque[k].norm();
            }
            torque_balance = torque_balance.max((sum.norm() + sum_t.norm()) / mag);
            for x in pos.iter().flat_map(|r| r.iter()) {
                lo = lo.min(*x);
                hi = hi.max(*x);
            }
        }
        let contacts1 = sim.forces().1.n_contacts;
        println!(
            "cluster dt = {dt}: contacts {contacts0} -> {contacts1}, coordinates in [{lo:.2}, {hi:.2}]; |dP|/sum m|v| = {:.1e}; |dL|/L_scale = {:.2e} (L_scale {l_scale:.3}); force-torque balance {torque_balance:.1e}",
            dp / p_scale,
            dl / l_scale
        );
        assert!(contacts0 >= 8, "the cluster must start overlapped ({contacts0} contacts)");
        assert!(lo > 2.0 && hi < 18.0, "the cluster reached the boundary: [{lo}, {hi}]");
        assert!(torque_balance < 1e-14, "pair forces/torques unbalanced: {torque_balance:.3e}");
        assert!(dp < 1e-13 * p_scale, "momentum drift {dp:.3e} (scale {p_scale:.3e})");
        drifts.push(dl / l_scale);
    }
    assert!(
        drifts.iter().all(|&d| d < 1e-12),
        "angular momentum drift {drifts:?} for dt and dt/2: not round-off"
    );
}

struct DenseRun {
    e0: f64,
    e_max: f64,
    e_end: f64,
    ke_max: f64,
    max_overlap: f64,
    p_mean: f64,
    in_box: bool,
}

/// The default 64-particle mixture at phi = 0.70 sheared to strain 0.2 at gamma_dot = 1e-3.
fn dense_run(diss: Dissipation, dynamics: Dynamics, alpha: f64, dt: f64) -> DenseRun {
    let (rate, strain) = (1e-3, 0.2);
    let m = Model { dissipation: diss, ..Model::default() };
    let (sys, state) = sheared_mixture(&Mixture::new(64, 0.70, alpha), m, rate, 1).unwrap();
    let list = NeighborList::new(DEFAULT_SKIN);
    let mut sim =
        Simulation::new(sys, state, list, Box::new(SerialBackend::new()), dt, dynamics).unwrap();
    let steps = (strain / (rate * dt)).round() as u64;
    let mut samples = Vec::new();
    sim.run(steps, steps / 40, |s| samples.push(*s)).unwrap();
    samples.push(sim.sample());
    let window: Vec<f64> =
        samples.iter().filter(|s| s.strain >= 0.1 - 1e-9).map(|s| s.p()).collect();
    let l = sim.sys.boxx.lengths();
    let in_box = sim
        .state
        .pos
        .iter()
        .all(|r| (0..3).all(|k| r[k].is_finite() && r[k] >= 0.0 && r[k] < l[k]));
    DenseRun {
        e0: samples[0].energy,
        e_max: samples.iter().map(|s| s.energy).fold(0.0, f64::max),
        e_end: samples.last().unwrap().energy,
        ke_max: samples.iter().map(|s| s.ke_trans + s.ke_rot).fold(0.0, f64::max),
        max_overlap: samples.last().unwrap().max_overlap,
        p_mean: window.iter().sum::<f64>() / window.len() as f64,
        in_box,
    }
}

#[test]
fn default_time_step_is_stable_for_a_dense_sheared_packing() {
    for (diss, dynamics, alpha) in [
        (Dissipation::Contact, Dynamics::Inertial, 1.3),
        (Dissipation::Reservoir, Dynamics::Inertial, 0.8),
        (Dissipation::Reservoir, Dynamics::Overdamped, 0.8),
    ] {
        let name = format!("{} {} alpha {alpha}", diss.name(), dynamics.name());
        let runs = [DEFAULT_DT, 0.5 * DEFAULT_DT].map(|dt| dense_run(diss, dynamics, alpha, dt));
        for (r, dt) in runs.iter().zip([DEFAULT_DT, 0.5 * DEFAULT_DT]) {
            println!(
                "dense {name} dt {dt}: E/N {:.3e} -> {:.3e} (max {:.3e}), max KE/N {:.2e}, final max overlap {:.3}, mean p over strain [0.1, 0.2] {:.5e}",
                r.e0, r.e_end, r.e_max, r.ke_max, r.max_overlap, r.p_mean
            );
            assert!(r.in_box, "{name} dt {dt}: positions left the box or are not finite");
            assert!(
                r.e_max <= r.e0,
                "{name} dt {dt}: energy rose above its initial {} to {}",
                r.e0,
                r.e_max
            );
            assert!(
                r.e_end < 0.01 * r.e0,
                "{name} dt {dt}: energy {} did not relax from {}",
                r.e_end,
                r.e0
            );
            assert!(r.ke_max < r.e0, "{name} dt {dt}: kinetic energy {} per particle", r.ke_max);
            assert!(r.max_overlap < 0.2, "{name} dt {dt}: final max overlap {}", r.max_overlap);
        }
        let change = runs[1].p_mean / runs[0].p_mean - 1.0;
        println!("dense {name}: halving dt changes the mean pressure by {:.2}%", 100.0 * change);
        assert!(
            change.abs() < 0.05,
            "{name}: mean pressure {:.5e} at dt = {DEFAULT_DT} vs {:.5e} at dt/2 ({:.2}%)",
            runs[0].p_mean,
            runs[1].p_mean,
            100.0 * change
        );
    }
}

#[test]
fn stop_shear_removes_the_flow_and_the_drift() {
    let rate = 1e-2;
    let (sys, state) =
        sheared_mixture(&Mixture::new(64, 0.60, 1.3), Model::default(), rate, 7).unwrap();
    let mut sim = spherojam_tests::serial_simulation(sys, state).unwrap();
    for _ in 0..400 {
        sim.step().unwrap();
    }
    let drift = Vec3::new(0.3, -0.2, 0.1);
    for v in &mut sim.state.vel {
        *v += drift;
    }
    let before = sim.state.clone();
    sim.stop_shear();
    let s = &sim.state;
    let mass = |i: usize| sim.sys.species.species[s.species[i] as usize].mass;
    let p: Vec3 = (0..s.len()).map(|i| s.vel[i] * mass(i)).sum();
    let scale: f64 = (0..s.len()).map(|i| before.vel[i].norm() * mass(i)).sum();
    assert!(p.norm() < 1e-14 * scale, "total momentum {p:?} after stop_shear (scale {scale})");
    for i in 0..s.len() {
        assert_eq!(s.omega[i].z, before.omega[i].z + 0.5 * rate);
        for j in 0..s.len() {
            let flow = Vec3::new(rate * (before.pos[i].y - before.pos[j].y), 0.0, 0.0);
            let expected = before.vel[i] - before.vel[j] - flow;
            let got = s.vel[i] - s.vel[j];
            assert!((got - expected).norm() < 1e-14, "relative velocity of {i}, {j}");
        }
    }
    assert_eq!(sim.sys.boxx.shear_rate, 0.0);
}
