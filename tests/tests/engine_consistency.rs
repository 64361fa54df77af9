//! Consistency contracts of the engine's force pipeline (neighbour list, Lees-Edwards images,
//! serial backend, virials), each checked against something computed independently here.
//!
//! Sign convention (physics.md corrections 1-2): `W_ab = sum_{i<j} r_ij,a f_ij,b` with `r_ij = r_i - r_j`
//! the minimum image and `f_ij` the elastic force on `i` (`ForceTotals::virial_el`, not divided
//! by `V`); `p_el = tr(W)/(3V)`, `sigma_el = -W_yx / V`.
//!
//! 1. `neighbour_list_never_misses_a_contact`: a prolate (alpha 1.3) and an oblate (alpha 0.8)
//!    mixture of 256 particles at phi 0.65 in a cubic box (3 and 4 cells per axis), and the
//!    oblate one in a box of aspect (1.8, 1, 1) (5 columns along x, so the x-shifted search of
//!    the rows across the y boundary matters), CD defaults, are sheared at `gamma_dot = 1e-2`,
//!    `dt = DEFAULT_DT`, to strain 2 (4000 steps; the image offset wraps once). After every step
//!    the set of list entries with `mu < 1` from the force evaluation of the current state
//!    (`Simulation::forces`) must equal the set of overlapping pairs found by brute force over
//!    all `N(N-1)/2` pairs (minimum image; contact kernel solved to convergence without early
//!    rejection for pairs inside each other's bounding spheres). Exact equality; the only
//!    tolerated difference is a pair with `|mu - 1| < 1e-10` on both sides (round-off of the
//!    warm start; counted and reported). The `mu` of every common contact must agree within
//!    `1e-10`. The list must have been rebuilt at least 10 times, and listed contacts must cross
//!    the y boundary (minimum image `k != 0`). The same comparison runs on frozen particles
//!    while only the strain grows (steps of 2.5e-3 to strain 2): then every rebuild comes from
//!    the strain term of the rebuild criterion.
//! 2. `list_forces_equal_all_pairs_forces`: on sheared states of both mixtures,
//!    `SerialBackend::compute` on the neighbour list equals an all-pairs reference written here
//!    (minimum image, contact kernel, CD force `-k_d (v_i^C - v_j^C)` with the image velocity
//!    `v_j + k gamma_dot L_y e_x`): per-particle force and torque within `1e-12` of the sum of
//!    the magnitudes of the pair terms acting on that particle, contact counts and `n_contacts`
//!    exactly, energy within `1e-12` relative, `virial_el` / `virial_dis` element-wise within
//!    `1e-12` of `sum |r_ij| |f_ij|`, `max_overlap` within `1e-12`; the forces of
//!    `Simulation::forces` on the same state agree too.
//! 3. `elastic_pressure_is_minus_du_dv`: dense packings (64 particles, phi 0.70, alpha 1.3 and
//!    0.8, sheared 400 steps). At fixed orientations an affine dilation by `1 +- h`,
//!    `h = 1e-6` (positions, box lengths; same strain) gives `p_el = -dU/dV` (central
//!    difference) within `1e-5` relative. Per axis too: stretching axis `a` alone by `1 +- h`
//!    (with the strain rescaled so the image offset stretches with the box) gives
//!    `W_aa = -dU/d eps_a` within `1e-5` of `tr(W)/3`.
//! 4. `elastic_shear_stress_is_du_dgamma`: same packings; the affine shear
//!    `x_i -> x_i + d gamma y_i` (y in `[0, L_y)`, x rewrapped) with the strain raised by
//!    `d gamma = +-1e-6` gives `sigma_el = (1/V) dU/dgamma` within `1e-5` relative.
//! 5. `antisymmetric_virial_equals_total_elastic_torque`: same packings, elastic only
//!    (`k_d = 0`): the total torque `T = sum_i tau_i` equals the antisymmetric part of `W`,
//!    `T_x = W_zy - W_yz`, `T_y = W_xz - W_zx`, `T_z = W_yx - W_xy` (from `tau_A + tau_B =
//!    r x f_A`, `r = r_B - r_A = -r_ij`), within `1e-12` of `sum |r_ij| |f_ij|`; with CD on
//!    (`k_d = 0.5`) the same holds for the total torque and `W_el + W_dis`. The total force is
//!    zero within `1e-12` of `sum_i |f_i|` (Newton's third law in the periodic box).
//! 6. `contact_records_sum_to_the_forces_and_the_virial`: on sheared states of both mixtures,
//!    `observe::contact_records` lists exactly the pairs with `mu < 1` of the force evaluation
//!    (`n_contacts`, the same pairs and `mu` within `1e-12`); its elastic forces, summed on each
//!    particle with `F_i = -sum f_on_j`, give the backend's per-particle elastic forces without
//!    CD within `1e-12` of `sum |f|`; its normals are unit vectors along the forces; and the
//!    per-particle virials of `observe::particle_virials` sum to `virial_el` within `1e-12` of
//!    `sum |r_ij| |f_ij|`.
//!
//! The whole file takes about 20 s in release mode on one core.

use spherojam_core::LeesEdwards;
use spherojam_core::Simulation;
use spherojam_core::State;
use spherojam_core::contact::{Body, Contact, ContactOptions, contact};
use spherojam_core::{DEFAULT_DT, Dynamics};
use spherojam_core::{DEFAULT_SKIN, NeighborList};
use spherojam_core::{
    Dissipation, ForceBackend, ForceOutput, ForceTotals, Model, SerialBackend, System, Totals,
};
use spherojam_core::{Mat3, Vec3};
use spherojam_core::{Mixture, sheared_mixture};
use std::cmp::Ordering;

/// Contact solve to convergence (no early rejection, cold start).
const EXACT: ContactOptions = ContactOptions { guess: None, reject_separated: false };

/// `|mu - 1|` below which a disagreement about `mu < 1` is round-off, not a missed contact.
const MU_BORDER: f64 = 1e-10;

fn simulation(n: usize, phi: f64, alpha: f64, rate: f64, seed: u64) -> Simulation {
    let mix = Mixture::new(n, phi, alpha);
    let (sys, state) = sheared_mixture(&mix, Model::default(), rate, seed)
        .unwrap_or_else(|e| panic!("mixture n={n} phi={phi} alpha={alpha}: {e}"));
    spherojam_tests::serial_simulation(sys, state)
        .unwrap_or_else(|e| panic!("simulation n={n} phi={phi} alpha={alpha}: {e}"))
}

/// A simulation sheared for `steps` steps, with the forces of its final state evaluated.
fn sheared(n: usize, phi: f64, alpha: f64, rate: f64, steps: u64, seed: u64) -> Simulation {
    let mut sim = simulation(n, phi, alpha, rate, seed);
    for _ in 0..steps {
        sim.step().unwrap_or_else(|e| panic!("alpha={alpha}: {e}"));
    }
    sim.forces();
    sim
}

/// The dense packing of tests 3-5.
fn dense_packing(alpha: f64) -> (System, State) {
    let sim = sheared(64, 0.70, alpha, 1e-2, 400, 11);
    (sim.sys, sim.state)
}

fn bounding_radii(sys: &System, state: &State) -> Vec<f64> {
    state.species.iter().map(|&s| sys.species.species[s as usize].shape.bounding_radius()).collect()
}

/// Minimum image `r = r_j - r_i`, its `k`, and the contact solved to convergence.
fn pair_contact(sys: &System, state: &State, i: usize, j: usize) -> (Vec3, i32, Contact) {
    let (r, k) = sys.boxx.minimum_image(&(state.pos[j] - state.pos[i]));
    let shape = |p: usize| sys.species.species[state.species[p] as usize].shape;
    let c = contact(
        &Body { pos: state.pos[i], quat: state.quat[i], shape: shape(i) },
        &Body { pos: state.pos[i] + r, quat: state.quat[j], shape: shape(j) },
        sys.model.k_e,
        EXACT,
    )
    .expect("a solve without early rejection always returns a contact");
    (r, k, c)
}

/// Serial backend on a freshly built neighbour list.
fn backend_forces(sys: &System, state: &State) -> (ForceOutput, ForceTotals) {
    let mut list = NeighborList::new(DEFAULT_SKIN);
    list.check_box(&sys.species, &sys.boxx).expect("box admits the list");
    list.build(state, &sys.species, &sys.boxx);
    let mut out = ForceOutput::default();
    let totals = SerialBackend::new().compute(sys, state, &mut list, &mut out, Totals::All);
    (out, totals)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

// ---------------------------------------------------------------------------------------------
// 1. Neighbour list against brute force.

#[derive(Debug, Default)]
struct ListReport {
    checks: u64,
    strain: f64,
    builds: u64,
    cells: [usize; 3],
    contacts_checked: u64,
    max_contacts: usize,
    crossing_y: u64,
    checks_with_crossing_y: u64,
    borderline: u64,
    max_mu_diff: f64,
}

/// Compares the list entries with `mu < 1` (from the last force evaluation, which must be of
/// `state`) with the overlapping pairs found by brute force over all pairs. Returns the
/// disagreements.
fn compare_contacts(
    sys: &System,
    state: &State,
    list: &NeighborList,
    bounds: &[f64],
    report: &mut ListReport,
) -> Vec<String> {
    let n = state.len();
    let listed: Vec<(u32, u32, f64)> =
        list.pairs().iter().filter(|e| e.in_contact()).map(|e| (e.i, e.j, e.mu)).collect();
    let crossing = listed
        .iter()
        .filter(|&&(i, j, _)| {
            sys.boxx.minimum_image(&(state.pos[j as usize] - state.pos[i as usize])).1 != 0
        })
        .count() as u64;
    report.crossing_y += crossing;
    report.checks_with_crossing_y += u64::from(crossing > 0);
    let mut brute: Vec<(u32, u32, f64)> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let (d, _) = sys.boxx.minimum_image(&(state.pos[j] - state.pos[i]));
            let s = bounds[i] + bounds[j];
            if d.norm_squared() >= s * s {
                continue; // bounding spheres apart: cannot overlap
            }
            let (_, _, c) = pair_contact(sys, state, i, j);
            if c.mu < 1.0 {
                brute.push((i as u32, j as u32, c.mu));
            }
        }
    }
    report.checks += 1;
    report.contacts_checked += brute.len() as u64;
    report.max_contacts = report.max_contacts.max(brute.len());
    // Merge the two (i, j)-sorted sets.
    let mut bad = Vec::new();
    let (mut a, mut b) = (0, 0);
    while a < listed.len() || b < brute.len() {
        let ka = listed.get(a).map(|x| (x.0, x.1));
        let kb = brute.get(b).map(|x| (x.0, x.1));
        let order = match (ka, kb) {
            (Some(x), Some(y)) => x.cmp(&y),
            (Some(_), None) => Ordering::Less,
            _ => Ordering::Greater,
        };
        match order {
            Ordering::Equal => {
                let (i, j) = ka.unwrap_or_default();
                let diff = (listed[a].2 - brute[b].2).abs();
                report.max_mu_diff = report.max_mu_diff.max(diff);
                if diff > MU_BORDER {
                    bad.push(format!(
                        "pair ({i}, {j}): list mu {:.17} != brute-force mu {:.17} (diff {diff:.3e})",
                        listed[a].2, brute[b].2
                    ));
                }
                a += 1;
                b += 1;
            }
            Ordering::Less => {
                // Listed as a contact, brute force says separated.
                let (i, j) = ka.unwrap_or_default();
                let (r, k, c) = pair_contact(sys, state, i as usize, j as usize);
                if (c.mu - 1.0).abs() < MU_BORDER && (listed[a].2 - 1.0).abs() < MU_BORDER {
                    report.borderline += 1;
                } else {
                    bad.push(format!(
                        "pair ({i}, {j}): list entry mu {:.17} < 1 but brute-force mu {:.17} \
                         (|r| {:.6}, k {k})",
                        listed[a].2,
                        c.mu,
                        r.norm()
                    ));
                }
                a += 1;
            }
            Ordering::Greater => {
                // Brute force finds a contact the list does not report.
                let (i, j) = kb.unwrap_or_default();
                let (r, k, _) = pair_contact(sys, state, i as usize, j as usize);
                match list.pairs().iter().find(|e| (e.i, e.j) == (i, j)) {
                    Some(e)
                        if (e.mu - 1.0).abs() < MU_BORDER
                            && (brute[b].2 - 1.0).abs() < MU_BORDER =>
                    {
                        report.borderline += 1
                    }
                    Some(e) => bad.push(format!(
                        "pair ({i}, {j}): brute-force mu {:.17} < 1 but the list entry has mu \
                         {:.17} (|r| {:.6}, k {k})",
                        brute[b].2,
                        e.mu,
                        r.norm()
                    )),
                    None => bad.push(format!(
                        "pair ({i}, {j}): MISSED contact, brute-force mu {:.17}, not in the list \
                         (|r| {:.6}, k {k}, cutoff {:.6}, offset {:.6})",
                        brute[b].2,
                        r.norm(),
                        bounds[i as usize] + bounds[j as usize] + list.skin,
                        sys.boxx.offset()
                    )),
                }
                b += 1;
            }
        }
    }
    if !bad.is_empty() {
        bad.insert(
            0,
            format!(
                "{} disagreement(s) between the list's contacts ({}) and brute force ({}):",
                bad.len(),
                listed.len(),
                brute.len()
            ),
        );
    }
    bad
}

/// Cells per axis of the list's grid (at least 3 on every axis, or the grid is not used).
fn cells(sys: &System, list: &NeighborList) -> [usize; 3] {
    let rc = list.max_cutoff(&sys.species);
    let l = sys.boxx.lengths();
    let cells: [usize; 3] = core::array::from_fn(|k| (l[k] / rc).floor() as usize);
    assert!(
        cells.iter().all(|&m| m >= 3),
        "box {l:?} with cutoff {rc} gives {cells:?} cells: the cell search (and its sheared rows) \
         would not be used"
    );
    cells
}

/// Shears `mix` (CD, `gamma_dot = 1e-2`, `DEFAULT_DT`) to strain 2, checking the list after
/// every step.
fn check_list_under_shear(mix: &Mixture) -> ListReport {
    let (sys, state) = sheared_mixture(mix, Model::default(), 1e-2, 3)
        .unwrap_or_else(|e| panic!("mixture {mix:?}: {e}"));
    let list = NeighborList::new(DEFAULT_SKIN);
    let backend = Box::new(SerialBackend::new());
    let mut sim = Simulation::new(sys, state, list, backend, DEFAULT_DT, Dynamics::Inertial)
        .unwrap_or_else(|e| panic!("simulation {mix:?}: {e}"));
    let bounds = bounding_radii(&sim.sys, &sim.state);
    let mut report = ListReport { cells: cells(&sim.sys, &sim.list), ..ListReport::default() };
    let builds0 = sim.list.builds();
    while sim.sys.boxx.strain() < 2.0 {
        sim.step().unwrap_or_else(|e| panic!("alpha={}: {e}", mix.alpha));
        sim.forces(); // the list entries now hold the mu of the current state
        let bad = compare_contacts(&sim.sys, &sim.state, &sim.list, &bounds, &mut report);
        assert!(
            bad.is_empty(),
            "alpha={}, box aspect {:?}, step {}, strain {:.6}, list builds {}: {}",
            mix.alpha,
            mix.box_aspect.as_slice(),
            sim.step,
            sim.sys.boxx.strain(),
            sim.list.builds() - builds0,
            bad.iter().take(9).cloned().collect::<Vec<_>>().join("\n")
        );
    }
    report.strain = sim.sys.boxx.strain();
    report.builds = sim.list.builds() - builds0;
    report
}

/// Frozen particles, strain raised in steps of `d_strain` to `strain_end`: only the image
/// offset moves, so every rebuild comes from the strain term of the criterion, and the contacts
/// across the y boundary change only through the sheared images.
fn check_list_under_frozen_strain(mix: &Mixture, d_strain: f64, strain_end: f64) -> ListReport {
    let (mut sys, state) = sheared_mixture(mix, Model::default(), 1e-2, 7)
        .unwrap_or_else(|e| panic!("mixture {mix:?}: {e}"));
    let mut list = NeighborList::new(DEFAULT_SKIN);
    let mut backend = SerialBackend::new();
    let mut out = ForceOutput::default();
    let bounds = bounding_radii(&sys, &state);
    let mut report = ListReport { cells: cells(&sys, &list), ..ListReport::default() };
    let mut step = 0u32;
    while sys.boxx.strain() < strain_end {
        step += 1;
        sys.boxx.set_strain(f64::from(step) * d_strain);
        list.update(&state, &sys.species, &sys.boxx);
        backend.compute(&sys, &state, &mut list, &mut out, Totals::All);
        let bad = compare_contacts(&sys, &state, &list, &bounds, &mut report);
        assert!(
            bad.is_empty(),
            "frozen particles, alpha={}, strain {:.6}, list builds {}: {}",
            mix.alpha,
            sys.boxx.strain(),
            list.builds(),
            bad.iter().take(9).cloned().collect::<Vec<_>>().join("\n")
        );
    }
    report.strain = sys.boxx.strain();
    report.builds = list.builds();
    report
}

#[test]
fn neighbour_list_never_misses_a_contact() {
    // The cubic boxes have 3 (prolate) and 4 (oblate) cells per axis; the elongated box has 5
    // columns along x, so the x-shifted search of the rows across the y boundary matters.
    let cubic = |alpha| Mixture::new(256, 0.65, alpha);
    let elongated = Mixture { box_aspect: Vec3::new(1.8, 1.0, 1.0), ..cubic(0.8) };
    for mix in [cubic(1.3), cubic(0.8), elongated] {
        let alpha = mix.alpha;
        let r = check_list_under_shear(&mix);
        println!("sheared, alpha={alpha}, box aspect {:?}: {r:?}", mix.box_aspect.as_slice());
        assert!(r.strain >= 2.0, "alpha={alpha}: reached strain {} < 2", r.strain);
        assert!(
            r.builds >= 10,
            "alpha={alpha}: only {} list rebuilds over strain 2 ({:?} cells)",
            r.builds,
            r.cells
        );
        assert!(
            r.crossing_y > 0,
            "alpha={alpha}: no listed contact crossed the y boundary in {} steps: the \
             Lees-Edwards image path was not exercised",
            r.checks
        );
        assert!(r.max_contacts > 0, "alpha={alpha}: no contacts at all");
    }
    let r = check_list_under_frozen_strain(&elongated, 2.5e-3, 2.0);
    println!("frozen, alpha=0.8, box aspect [1.8, 1, 1]: {r:?}");
    assert!(r.builds >= 10, "frozen particles: only {} list rebuilds over strain 2", r.builds);
    assert!(r.crossing_y > 0, "frozen particles: no listed contact crossed the y boundary");
}

// ---------------------------------------------------------------------------------------------
// 2. Neighbour-list forces against an all-pairs reference.

struct Reference {
    out: ForceOutput,
    totals: ForceTotals,
    /// Per particle: sum of `|f|` (`|tau|`) of the pair terms acting on it.
    force_scale: Vec<f64>,
    torque_scale: Vec<f64>,
    /// `sum |r_ij| |f_ij|`, elastic and dissipative.
    virial_el_scale: f64,
    virial_dis_scale: f64,
    crossing_y: usize,
}

fn all_pairs_reference(sys: &System, state: &State) -> Reference {
    let n = state.len();
    let mut out = ForceOutput::default();
    out.reset(n);
    let mut totals = ForceTotals::default();
    let (mut force_scale, mut torque_scale) = (vec![0.0; n], vec![0.0; n]);
    let (mut virial_el_scale, mut virial_dis_scale, mut crossing_y) = (0.0, 0.0, 0);
    let lift = sys.boxx.shear_rate * sys.boxx.lengths().y;
    for i in 0..n {
        for j in i + 1..n {
            let (r, k, c) = pair_contact(sys, state, i, j);
            if c.mu >= 1.0 {
                continue;
            }
            let r_ij = -r;
            let mut f_dis = Vec3::zeros();
            if sys.model.dissipation == Dissipation::Contact {
                let v_j_image = state.vel[j] + Vec3::new(f64::from(k) * lift, 0.0, 0.0);
                let v_ci = state.vel[i] + state.omega[i].cross(&c.lever_a);
                let v_cj = v_j_image + state.omega[j].cross(&c.lever_b);
                f_dis = (v_ci - v_cj) * (-sys.model.k_d);
            }
            let f_i = c.f_a + f_dis;
            let tau_i = c.tau_a + c.lever_a.cross(&f_dis);
            let tau_j = c.tau_b - c.lever_b.cross(&f_dis);
            out.force[i] += f_i;
            out.force[j] -= f_i;
            out.torque[i] += tau_i;
            out.torque[j] += tau_j;
            out.contacts[i] += 1;
            out.contacts[j] += 1;
            force_scale[i] += c.f_a.norm() + f_dis.norm();
            force_scale[j] += c.f_a.norm() + f_dis.norm();
            torque_scale[i] += c.tau_a.norm() + c.lever_a.norm() * f_dis.norm();
            torque_scale[j] += c.tau_b.norm() + c.lever_b.norm() * f_dis.norm();
            totals.energy += c.energy;
            totals.virial_el += r_ij * c.f_a.transpose();
            totals.virial_dis += r_ij * f_dis.transpose();
            totals.n_contacts += 1;
            totals.max_overlap = totals.max_overlap.max(1.0 - c.mu);
            virial_el_scale += r.norm() * c.f_a.norm();
            virial_dis_scale += r.norm() * f_dis.norm();
            crossing_y += usize::from(k != 0);
        }
    }
    Reference {
        out,
        totals,
        force_scale,
        torque_scale,
        virial_el_scale,
        virial_dis_scale,
        crossing_y,
    }
}

fn max_element(m: &Mat3) -> f64 {
    m.iter().fold(0.0, |a: f64, x| a.max(x.abs()))
}

#[test]
fn list_forces_equal_all_pairs_forces() {
    const TOL: f64 = 1e-12;
    for alpha in [1.3, 0.8] {
        let mut sim = sheared(256, 0.65, alpha, 1e-2, 600, 5);
        let (sys, state) = (&sim.sys, &sim.state);
        let mut list = sim.list.clone();
        list.update(state, &sys.species, &sys.boxx);
        let mut out = ForceOutput::default();
        let totals = SerialBackend::new().compute(sys, state, &mut list, &mut out, Totals::All);
        let reference = all_pairs_reference(sys, state);
        let Reference { out: ro, totals: rt, .. } = &reference;
        assert!(rt.n_contacts > 0, "alpha={alpha}: no contacts");
        assert!(
            max_element(&rt.virial_dis) > 0.0,
            "alpha={alpha}: no dissipative virial: CD not exercised"
        );
        let (mut worst_f, mut worst_t) = ((0.0, 0), (0.0, 0));
        for i in 0..state.len() {
            assert_eq!(
                out.contacts[i], ro.contacts[i],
                "alpha={alpha}: particle {i}: contact count list {} != all pairs {}",
                out.contacts[i], ro.contacts[i]
            );
            let ef = (out.force[i] - ro.force[i]).norm() / reference.force_scale[i].max(1e-300);
            let et = (out.torque[i] - ro.torque[i]).norm() / reference.torque_scale[i].max(1e-300);
            assert!(
                ef <= TOL,
                "alpha={alpha}: particle {i}: force list {:?} != all pairs {:?} (diff {:.3e}, \
                 {ef:.3e} of the pair-force scale {:.3e})",
                out.force[i],
                ro.force[i],
                (out.force[i] - ro.force[i]).norm(),
                reference.force_scale[i]
            );
            assert!(
                et <= TOL,
                "alpha={alpha}: particle {i}: torque list {:?} != all pairs {:?} (diff {:.3e}, \
                 {et:.3e} of the pair-torque scale {:.3e})",
                out.torque[i],
                ro.torque[i],
                (out.torque[i] - ro.torque[i]).norm(),
                reference.torque_scale[i]
            );
            if ef > worst_f.0 {
                worst_f = (ef, i);
            }
            if et > worst_t.0 {
                worst_t = (et, i);
            }
        }
        assert_eq!(
            totals.n_contacts, rt.n_contacts,
            "alpha={alpha}: n_contacts list {} != all pairs {}",
            totals.n_contacts, rt.n_contacts
        );
        let e_energy = rel(totals.energy, rt.energy);
        assert!(
            e_energy <= TOL,
            "alpha={alpha}: energy list {:.17e} != all pairs {:.17e} (relative {e_energy:.3e})",
            totals.energy,
            rt.energy
        );
        let e_el = max_element(&(totals.virial_el - rt.virial_el)) / reference.virial_el_scale;
        assert!(
            e_el <= TOL,
            "alpha={alpha}: virial_el list {} != all pairs {} ({e_el:.3e} of sum |r||f| = {:.3e})",
            totals.virial_el,
            rt.virial_el,
            reference.virial_el_scale
        );
        let e_dis = max_element(&(totals.virial_dis - rt.virial_dis)) / reference.virial_dis_scale;
        assert!(
            e_dis <= TOL,
            "alpha={alpha}: virial_dis list {} != all pairs {} ({e_dis:.3e} of sum |r||f| = {:.3e})",
            totals.virial_dis,
            rt.virial_dis,
            reference.virial_dis_scale
        );
        let e_ov = (totals.max_overlap - rt.max_overlap).abs();
        assert!(
            e_ov <= TOL,
            "alpha={alpha}: max_overlap list {} != all pairs {} (diff {e_ov:.3e})",
            totals.max_overlap,
            rt.max_overlap
        );
        // The simulation's own evaluation of the same state agrees too (CD: no drag added).
        // After a step its forces are those of the predicted velocities (velocity Verlet), so
        // re-evaluate them at the state's own velocities.
        let (n, n_listed) = (state.len(), list.pairs().len());
        sim.invalidate_forces();
        let (so, st) = sim.forces();
        assert_eq!(st.n_contacts, rt.n_contacts, "alpha={alpha}: Simulation::forces n_contacts");
        let e_sim = (0..so.force.len())
            .map(|i| (so.force[i] - ro.force[i]).norm() / reference.force_scale[i].max(1e-300))
            .fold(0.0, f64::max);
        assert!(e_sim <= TOL, "alpha={alpha}: Simulation::forces force error {e_sim:.3e}");
        println!(
            "alpha={alpha}: {} contacts ({} across y), {} listed pairs of {}; worst force {:.2e} \
             (particle {}), torque {:.2e} (particle {}), energy {e_energy:.2e}, virial_el \
             {e_el:.2e}, virial_dis {e_dis:.2e}",
            rt.n_contacts,
            reference.crossing_y,
            n_listed,
            n * (n - 1) / 2,
            worst_f.0,
            worst_f.1,
            worst_t.0,
            worst_t.1
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 3-4. Virial against finite differences of the energy.

/// Elastic energy of `state` with positions mapped by `map` in box `boxx` (orientations fixed).
fn energy_in(sys: &System, state: &State, boxx: LeesEdwards, map: impl Fn(Vec3) -> Vec3) -> f64 {
    let sys = System { boxx, ..sys.clone() };
    let mut st = state.clone();
    for (p, v) in st.pos.iter_mut().zip(st.vel.iter_mut()) {
        *p = map(*p);
        let _ = sys.boxx.wrap(p, v);
    }
    backend_forces(&sys, &st).1.energy
}

/// The box with lengths scaled by `s` per axis, the image offset scaled with `L_x`.
fn scaled_box(boxx: &LeesEdwards, s: Vec3) -> LeesEdwards {
    let mut b = LeesEdwards::new(boxx.lengths().component_mul(&s), boxx.shear_rate).expect("box");
    // offset = strain L_y (mod L_x): it must scale like x.
    b.set_strain(boxx.strain() * s.x / s.y);
    b
}

#[test]
fn elastic_pressure_is_minus_du_dv() {
    const H: f64 = 1e-6;
    const TOL: f64 = 1e-5;
    for alpha in [1.3, 0.8] {
        let (sys, state) = dense_packing(alpha);
        let (_, totals) = backend_forces(&sys, &state);
        let v = sys.boxx.volume();
        let w = totals.virial_el;
        let p_el = w.trace() / (3.0 * v);
        assert!(totals.n_contacts > 0 && p_el > 0.0, "alpha={alpha}: p_el {p_el} not positive");
        let dilated = |eps: f64| {
            let s = Vec3::repeat(1.0 + eps);
            energy_in(&sys, &state, scaled_box(&sys.boxx, s), |p| p * (1.0 + eps))
        };
        let (up, um) = (dilated(H), dilated(-H));
        let fd = -(up - um) / (v * ((1.0 + H).powi(3) - (1.0 - H).powi(3)));
        let e = rel(fd, p_el);
        assert!(
            e <= TOL,
            "alpha={alpha}: p_el = tr(W)/3V = {p_el:.12e} but -dU/dV = {fd:.12e} (relative \
             difference {e:.3e}, {} contacts, U(+h) {up:.15e}, U(-h) {um:.15e})",
            totals.n_contacts
        );
        let mut axis_err = [0.0; 3];
        for (a, err) in axis_err.iter_mut().enumerate() {
            let stretched = |eps: f64| {
                let mut s = Vec3::repeat(1.0);
                s[a] += eps;
                energy_in(&sys, &state, scaled_box(&sys.boxx, s), |p| p.component_mul(&s))
            };
            let fd_a = -(stretched(H) - stretched(-H)) / (2.0 * H);
            *err = (fd_a - w[(a, a)]).abs() / (w.trace() / 3.0);
            assert!(
                *err <= TOL,
                "alpha={alpha}: W_{a}{a} = {:.12e} but -dU/d eps_{a} = {fd_a:.12e} (difference \
                 {err:.3e} of tr(W)/3)",
                w[(a, a)]
            );
        }
        println!(
            "alpha={alpha}: {} contacts, p_el {p_el:.6e}, -dU/dV {fd:.6e}, relative error \
             {e:.2e}; per-axis errors {:.2e} {:.2e} {:.2e}",
            totals.n_contacts, axis_err[0], axis_err[1], axis_err[2]
        );
    }
}

#[test]
fn elastic_shear_stress_is_du_dgamma() {
    const DG: f64 = 1e-6;
    const TOL: f64 = 1e-5;
    for alpha in [1.3, 0.8] {
        let (sys, state) = dense_packing(alpha);
        let (_, totals) = backend_forces(&sys, &state);
        let v = sys.boxx.volume();
        let sigma = -totals.virial_el[(1, 0)] / v;
        let sheared = |dg: f64| {
            let mut b = sys.boxx;
            b.set_strain(sys.boxx.strain() + dg);
            // y stays in [0, L_y); x is rewrapped by `energy_in`.
            energy_in(&sys, &state, b, |p| Vec3::new(p.x + dg * p.y, p.y, p.z))
        };
        let (up, um) = (sheared(DG), sheared(-DG));
        let fd = (up - um) / (2.0 * DG * v);
        let e = rel(fd, sigma);
        assert!(
            e <= TOL,
            "alpha={alpha}: sigma_el = -W_yx/V = {sigma:.12e} but (1/V) dU/dgamma = {fd:.12e} \
             (relative difference {e:.3e}; W_xy/V = {:.6e}, strain {:.6})",
            totals.virial_el[(0, 1)] / v,
            sys.boxx.strain()
        );
        println!(
            "alpha={alpha}: sigma_el {sigma:.6e}, (1/V) dU/dgamma {fd:.6e}, relative error {e:.2e} \
             (-W_xy/V = {:.6e})",
            -totals.virial_el[(0, 1)] / v
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 5. Antisymmetric virial and total torque.

fn antisymmetric(w: &Mat3) -> Vec3 {
    Vec3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)])
}

#[test]
fn antisymmetric_virial_equals_total_elastic_torque() {
    const TOL: f64 = 1e-12;
    for alpha in [1.3, 0.8] {
        let (sys, state) = dense_packing(alpha);
        for k_d in [0.0, sys.model.k_d] {
            let sys = System { model: Model { k_d, ..sys.model }, ..sys.clone() };
            let (out, totals) = backend_forces(&sys, &state);
            let reference = all_pairs_reference(&sys, &state);
            let scale = reference.virial_el_scale + reference.virial_dis_scale;
            let torque: Vec3 = out.torque.iter().sum();
            let w = totals.virial_el + totals.virial_dis;
            let anti = antisymmetric(&w);
            let e = (torque - anti).norm() / scale;
            assert!(
                e <= TOL,
                "alpha={alpha}, k_d={k_d}: total torque {torque:?} != (W_zy - W_yz, W_xz - W_zx, \
                 W_yx - W_xy) = {anti:?} (difference {:.3e}, {e:.3e} of sum |r||f| = {scale:.3e})",
                (torque - anti).norm()
            );
            assert!(
                torque.norm() > 1e-8 * scale,
                "alpha={alpha}, k_d={k_d}: total torque {torque:?} vanishes: the check is vacuous"
            );
            let force: Vec3 = out.force.iter().sum();
            let f_scale: f64 = out.force.iter().map(|f| f.norm()).sum();
            let ef = force.norm() / f_scale;
            assert!(
                ef <= TOL,
                "alpha={alpha}, k_d={k_d}: total force {force:?} != 0 ({ef:.3e} of sum |f_i| = \
                 {f_scale:.3e})"
            );
            println!(
                "alpha={alpha}, k_d={k_d}: |T| {:.3e}, |T - anti(W)| {:.2e} of sum |r||f| \
                 {scale:.3e}, |sum f| {ef:.2e} of sum |f_i|",
                torque.norm(),
                e
            );
        }
    }
}

#[test]
fn contact_records_sum_to_the_forces_and_the_virial() {
    use spherojam_core::{contact_records, particle_virials};
    for alpha in [1.3, 0.8] {
        let mut sim = sheared(256, 0.66, alpha, 1e-3, 200, 3);
        sim.sys.model.k_d = 0.0;
        sim.invalidate_forces();
        let (out, totals) = {
            let (o, t) = sim.forces();
            (o.clone(), *t)
        };
        let rec = contact_records(&sim.sys, &sim.state, &sim.list);
        assert_eq!(rec.len(), totals.n_contacts, "alpha {alpha}");
        let listed: Vec<(u32, u32, f64)> =
            sim.list.pairs().iter().filter(|e| e.in_contact()).map(|e| (e.i, e.j, e.mu)).collect();
        for (r, l) in rec.iter().zip(&listed) {
            assert_eq!((r.i, r.j), (l.0, l.1));
            assert!((r.mu - l.2).abs() < 1e-12);
            assert!((r.normal.norm() - 1.0).abs() < 1e-12);
            assert!(r.normal.dot(&r.force_el) > 0.0);
        }
        let mut f = vec![Vec3::zeros(); sim.state.len()];
        let mut scale = 0.0;
        for r in &rec {
            f[r.i as usize] -= r.force_el;
            f[r.j as usize] += r.force_el;
            scale += 2.0 * r.force_el.norm();
        }
        for (a, b) in f.iter().zip(&out.force) {
            assert!((a - b).norm() < 1e-12 * scale, "alpha {alpha}: {a:?} vs {b:?}");
        }
        let w: Mat3 = particle_virials(sim.state.len(), &rec).iter().sum();
        let wscale: f64 = rec.iter().map(|r| r.r.norm() * r.force_el.norm()).sum();
        assert!((w - totals.virial_el).abs().max() < 1e-12 * wscale, "alpha {alpha}");
    }
}
