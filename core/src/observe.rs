//! Observables of one sample, cheap enough to take every few steps.
//!
//! Pressure tensor (physics.md corrections 1-2): `P = P_kin + P_dis + P_el`,
//! `P_kin = (1/V) sum_i m_i dv_i dv_i^T` with `dv_i = v_i - gamma_dot y_i e_x`,
//! `P_el,ab = (1/V) sum_{i<j} r_ij,a f_ij,b` (and `P_dis` the same with the CD forces),
//! `r_ij = r_i - r_j`. Then `p = tr(P)/3 > 0` under compression and the shear stress
//! `sigma = -P_yx > 0` under positive shear. Normal-stress differences
//! `N1 = P_xx - P_yy`, `N2 = P_yy - P_zz`.
//!
//! Orientation (docs/physics.md): `O_k = <(u.e_k)^2>` over particles (k = flow x, gradient y,
//! vorticity z; they sum to 1); `Q = <(3/2) u u^T - (1/2) I>`, `S2` its largest eigenvalue with
//! the director; `<P2(u_i.u_j)>` over contacting pairs. Rotation rate `-<omega_z>/gamma_dot`
//! (1/2 for a free sphere; NaN without shear). Contact number `z = 2 N_c / N`, and without
//! rattlers (particles with fewer than [`RATTLER_MIN_CONTACTS`] contacts, removed iteratively).

use crate::force::{ForceTotals, System};
use crate::integrate::Dynamics;
use crate::math::{Mat3, Real, Vec3};
use crate::neighbor::NeighborList;
use crate::state::State;
use alloc::vec;
use alloc::vec::Vec;

/// A particle with fewer contacts than this (among non-rattlers) is a rattler: `d + 1 = 4`,
/// the fewest contacts that can hold a frictionless particle in 3D.
pub const RATTLER_MIN_CONTACTS: u32 = 4;

/// The observables of one state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Time.
    pub time: Real,
    /// Total strain.
    pub strain: Real,
    /// Shear rate in force at this sample.
    pub shear_rate: Real,
    /// Total pressure tensor.
    pub pressure: Mat3,
    /// Elastic part.
    pub pressure_el: Mat3,
    /// Dissipative part (CD; 0 for RD).
    pub pressure_dis: Mat3,
    /// Kinetic part.
    pub pressure_kin: Mat3,
    /// Elastic energy per particle.
    pub energy: Real,
    /// Contact number `2 N_c / N`.
    pub z: Real,
    /// Contact number without rattlers.
    pub z_nr: Real,
    /// Fraction of rattlers.
    pub rattler_fraction: Real,
    /// `O_k`, k = flow, gradient, vorticity.
    pub o: Vec3,
    /// Order tensor `Q`.
    pub q: Mat3,
    /// Largest eigenvalue of `Q`.
    pub s2: Real,
    /// Director (unit eigenvector of `S2`, sign fixed by a positive largest component).
    pub director: Vec3,
    /// `<P2(u_i.u_j)>` over contacts (NaN without contacts).
    pub p2_contacts: Real,
    /// `-<omega_z>/gamma_dot` (NaN at zero shear rate).
    pub rotation_rate: Real,
    /// Translational kinetic energy of the fluctuations `dv` per particle.
    pub ke_trans: Real,
    /// Rotational kinetic energy per particle.
    pub ke_rot: Real,
    /// Largest overlap `1 - mu`.
    pub max_overlap: Real,
}

impl Sample {
    /// Pressure `p = tr(P)/3`.
    pub fn p(&self) -> Real {
        self.pressure.trace() / 3.0
    }
    /// Elastic pressure.
    pub fn p_el(&self) -> Real {
        self.pressure_el.trace() / 3.0
    }
    /// Shear stress `sigma = -P_yx`.
    pub fn sigma(&self) -> Real {
        -self.pressure[(1, 0)]
    }

    /// Column names and units of [`Sample::values`] (units in the default system: lengths in
    /// small diameters, energies in `k_e`, time in `sqrt(m d^2 / k_e)`).
    pub const COLUMNS: [(&'static str, &'static str); 32] = [
        ("time", "t0"),
        ("strain", "1"),
        ("shear_rate", "1/t0"),
        ("p", "k_e/d^3"),
        ("sigma", "k_e/d^3"),
        ("n1", "k_e/d^3"),
        ("n2", "k_e/d^3"),
        ("p_el", "k_e/d^3"),
        ("p_dis", "k_e/d^3"),
        ("p_kin", "k_e/d^3"),
        ("sigma_el", "k_e/d^3"),
        ("p_el_over_p", "1"),
        ("energy", "k_e"),
        ("z", "1"),
        ("z_nr", "1"),
        ("rattlers", "1"),
        ("o_flow", "1"),
        ("o_gradient", "1"),
        ("o_vorticity", "1"),
        ("s2", "1"),
        ("p2_contacts", "1"),
        ("rotation_rate", "1"),
        ("ke_trans", "k_e"),
        ("ke_rot", "k_e"),
        ("max_overlap", "1"),
        ("pxy_minus_pyx_el", "k_e/d^3"),
        ("q_xx", "1"),
        ("q_yy", "1"),
        ("q_zz", "1"),
        ("q_xy", "1"),
        ("q_xz", "1"),
        ("q_yz", "1"),
    ];

    /// The values in the order of [`Sample::COLUMNS`].
    pub fn values(&self) -> [Real; 32] {
        let p = self.p();
        [
            self.time,
            self.strain,
            self.shear_rate,
            p,
            self.sigma(),
            self.pressure[(0, 0)] - self.pressure[(1, 1)],
            self.pressure[(1, 1)] - self.pressure[(2, 2)],
            self.p_el(),
            self.pressure_dis.trace() / 3.0,
            self.pressure_kin.trace() / 3.0,
            -self.pressure_el[(1, 0)],
            if p != 0.0 { self.p_el() / p } else { Real::NAN },
            self.energy,
            self.z,
            self.z_nr,
            self.rattler_fraction,
            self.o.x,
            self.o.y,
            self.o.z,
            self.s2,
            self.p2_contacts,
            self.rotation_rate,
            self.ke_trans,
            self.ke_rot,
            self.max_overlap,
            self.pressure_el[(0, 1)] - self.pressure_el[(1, 0)],
            self.q[(0, 0)],
            self.q[(1, 1)],
            self.q[(2, 2)],
            self.q[(0, 1)],
            self.q[(0, 2)],
            self.q[(1, 2)],
        ]
    }
}

/// Contact number without rattlers: iteratively drop particles with fewer than
/// [`RATTLER_MIN_CONTACTS`] contacts among the remaining ones. Returns `(z_nr, rattler fraction)`.
pub fn contacts_without_rattlers(n: usize, contacts: &[(u32, u32)]) -> (Real, Real) {
    // Adjacency in CSR form, then peel with a work stack: O(N + N_c).
    let mut start = vec![0u32; n + 1];
    for &(i, j) in contacts {
        start[i as usize + 1] += 1;
        start[j as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut adj = vec![0u32; 2 * contacts.len()];
    for &(i, j) in contacts {
        adj[fill[i as usize] as usize] = j;
        fill[i as usize] += 1;
        adj[fill[j as usize] as usize] = i;
        fill[j as usize] += 1;
    }
    let mut count: Vec<u32> = (0..n).map(|i| start[i + 1] - start[i]).collect();
    let mut alive = vec![true; n];
    let mut stack: Vec<usize> = (0..n).filter(|&i| count[i] < RATTLER_MIN_CONTACTS).collect();
    for &i in &stack {
        alive[i] = false;
    }
    while let Some(i) = stack.pop() {
        for &j in &adj[start[i] as usize..start[i + 1] as usize] {
            let j = j as usize;
            if alive[j] {
                count[j] -= 1;
                if count[j] < RATTLER_MIN_CONTACTS {
                    alive[j] = false;
                    stack.push(j);
                }
            }
        }
    }
    let kept = alive.iter().filter(|&&a| a).count();
    let kept_contacts =
        contacts.iter().filter(|&&(i, j)| alive[i as usize] && alive[j as usize]).count();
    let z = if kept > 0 { 2.0 * kept_contacts as Real / kept as Real } else { 0.0 };
    (z, 1.0 - kept as Real / n as Real)
}

/// Largest eigenvalue and its eigenvector of a symmetric 3x3 matrix.
pub fn largest_eigen(m: &Mat3) -> (Real, Vec3) {
    let e = nalgebra::SymmetricEigen::new(*m);
    let mut k = 0;
    for i in 1..3 {
        if e.eigenvalues[i] > e.eigenvalues[k] {
            k = i;
        }
    }
    let mut v: Vec3 = e.eigenvectors.column(k).into_owned();
    let big = if v.x.abs() >= v.y.abs() && v.x.abs() >= v.z.abs() {
        v.x
    } else if v.y.abs() >= v.z.abs() {
        v.y
    } else {
        v.z
    };
    if big < 0.0 {
        v = -v;
    }
    (e.eigenvalues[k], v)
}

/// Measures every observable of `state`; `totals` and the list's contact state must come from
/// a force evaluation of the same state.
pub fn measure(
    sys: &System,
    state: &State,
    totals: &ForceTotals,
    list: &NeighborList,
    time: Real,
    dynamics: Dynamics,
) -> Sample {
    let n = state.len();
    let nf = n as Real;
    let vol = sys.boxx.volume();
    let g = sys.boxx.shear_rate;
    let mut p_kin = Mat3::zeros();
    let mut ke_rot = 0.0;
    let mut o = Vec3::zeros();
    let mut uu = Mat3::zeros();
    let mut omega_z = 0.0;
    let mut axes = Vec::with_capacity(n);
    for i in 0..n {
        let sp = &sys.species.species[state.species[i] as usize];
        let dv = state.vel[i] - sys.boxx.flow_velocity(state.pos[i].y);
        if dynamics == Dynamics::Inertial {
            p_kin += dv * dv.transpose() * sp.mass;
            let rot = state.quat[i].to_matrix();
            let iw = rot * Mat3::from_diagonal(&sp.inertia) * rot.transpose();
            ke_rot += 0.5 * state.omega[i].dot(&(iw * state.omega[i]));
        }
        let u = state.quat[i].axis_x();
        o += u.component_mul(&u);
        uu += u * u.transpose();
        omega_z += state.omega[i].z;
        axes.push(u);
    }
    let q = uu * (1.5 / nf) - Mat3::identity() * 0.5;
    let (s2, director) = largest_eigen(&q);
    let mut contacts = Vec::with_capacity(totals.n_contacts);
    let mut p2 = 0.0;
    for e in list.pairs().iter().filter(|e| e.in_contact()) {
        contacts.push((e.i, e.j));
        let c = axes[e.i as usize].dot(&axes[e.j as usize]);
        p2 += 1.5 * c * c - 0.5;
    }
    debug_assert_eq!(contacts.len(), totals.n_contacts);
    let (z_nr, rattler_fraction) = contacts_without_rattlers(n, &contacts);
    let p_kin = p_kin / vol;
    let p_el = totals.virial_el / vol;
    let p_dis = totals.virial_dis / vol;
    Sample {
        time,
        strain: sys.boxx.strain(),
        shear_rate: g,
        pressure: p_kin + p_el + p_dis,
        pressure_el: p_el,
        pressure_dis: p_dis,
        pressure_kin: p_kin,
        energy: totals.energy / nf,
        z: 2.0 * totals.n_contacts as Real / nf,
        z_nr,
        rattler_fraction,
        o: o / nf,
        q,
        s2,
        director,
        p2_contacts: if contacts.is_empty() { Real::NAN } else { p2 / contacts.len() as Real },
        rotation_rate: if g != 0.0 { -omega_z / nf / g } else { Real::NAN },
        ke_trans: 0.5 * p_kin.trace() * vol / nf,
        ke_rot: ke_rot / nf,
        max_overlap: totals.max_overlap,
    }
}

/// One contact of the current state, for force-chain and contact-direction analysis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactRecord {
    /// First particle (`i < j`).
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Contact point (world frame, length units): `r_i` plus the lever to the contact point
    /// of the Perram-Wertheim-scaled bodies, in `i`'s image (not wrapped into the box).
    pub point: Vec3,
    /// Unit normal from `i` towards `j`: the direction of the elastic force on `j`.
    pub normal: Vec3,
    /// Elastic force on `j` from `i` (`k_e / d`; on `i`: minus this).
    pub force_el: Vec3,
    /// Contact-dissipation force on `j` at the state's velocities (zero without CD).
    pub force_dis: Vec3,
    /// Perram-Wertheim rescaling factor `mu < 1`.
    pub mu: Real,
    /// Minimum-image separation `r_j - r_i`.
    pub r: Vec3,
}

/// The contacts of the listed pairs of `state`, in list order: each pair solved again from
/// its warm start (so equal to the last force evaluation to the solve's accuracy, not
/// bitwise), the list itself unchanged. Serial, for snapshot times.
pub fn contact_records(sys: &System, state: &State, list: &NeighborList) -> Vec<ContactRecord> {
    use crate::force::{EllipsoidFrames, Frames, SpheroidFrames};
    fn records<F: Frames + Default>(
        sys: &System,
        state: &State,
        list: &NeighborList,
    ) -> Vec<ContactRecord> {
        let mut frames = F::default();
        frames.prepare(&sys.species, state);
        let mut out = Vec::new();
        for e in list.pairs() {
            let mut e = *e;
            if let Some((p, c)) = crate::force::pair_contact(&frames, sys, state, &mut e) {
                let f = -p.f_el;
                out.push(ContactRecord {
                    i: e.i,
                    j: e.j,
                    point: state.pos[e.i as usize] + c.lever_a,
                    normal: f / f.norm(),
                    force_el: f,
                    force_dis: -p.f_dis,
                    mu: p.mu,
                    r: p.r,
                });
            }
        }
        out
    }
    if sys.species.all_spheroids() {
        records::<SpheroidFrames>(sys, state, list)
    } else {
        records::<EllipsoidFrames>(sys, state, list)
    }
}

/// Per-particle elastic virials `W_i` (energy units): half of each of its contacts' pair
/// virials, `(1/2) r_ij f_ij^T` in the convention of the pressure tensor (module doc), so that
/// `sum_i W_i / V` is the elastic pressure tensor `P_el`.
pub fn particle_virials(n: usize, contacts: &[ContactRecord]) -> Vec<Mat3> {
    use crate::contact::kernel::virial;
    use crate::contact::lane::Vec3L;
    let mut w = vec![Mat3::zeros(); n];
    for c in contacts {
        let half =
            virial(&Vec3L::from_vec3(&c.r), &Vec3L::from_vec3(&-c.force_el)).extract(0) * 0.5;
        w[c.i as usize] += half;
        w[c.j as usize] += half;
    }
    w
}
