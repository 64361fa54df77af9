//! Forces: the model parameters, the pair interaction (elastic PW contact plus contact
//! dissipation, written once for every backend), reservoir drag, the object-safe
//! [`ForceBackend`] trait and the serial reference backend.
//!
//! Sign conventions (physics.md corrections 1-2): for a pair `(i, j)` with minimum-image separation
//! `r_ij = r_i - r_j` and force `f_ij` on `i` from `j`, the pressure-tensor sums are
//! `V P_ab = sum_{i<j} r_ij,a f_ij,b`, so `p = tr(P)/3 > 0` under compression.

use crate::contact::kernel::{self, MotionL, pair_terms, virial};
use crate::contact::lane::Vec3L;
use crate::contact::{Contact, ContactOptions, EllipsoidFrame, SpheroidFrame, contact_ellipsoids};
use crate::executor::{Executor, Sequential};
use crate::lees_edwards::LeesEdwards;
use crate::math::{Mat3, Real, Vec3};
use crate::neighbor::{NeighborList, PairEntry};
use crate::orientation::Quat;
use crate::species::SpeciesTable;
use crate::state::State;
use alloc::vec::Vec;

/// How energy is dissipated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dissipation {
    /// Contact dissipation with rotation (seed eqs. 1.27-1.28): `f = -k_d (v_i^C - v_j^C)` at
    /// the contact point.
    Contact,
    /// Reservoir dissipation (seed eq. 1.22 with rotation, docs/physics.md): drag against the affine
    /// flow integrated over each particle's volume.
    Reservoir,
}

impl Dissipation {
    /// Short name (`cd`, `rd`).
    pub fn name(self) -> &'static str {
        match self {
            Dissipation::Contact => "cd",
            Dissipation::Reservoir => "rd",
        }
    }
}

impl core::str::FromStr for Dissipation {
    type Err = &'static str;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cd" | "contact" => Ok(Dissipation::Contact),
            "rd" | "reservoir" => Ok(Dissipation::Reservoir),
            _ => Err("dissipation must be `cd` or `rd`"),
        }
    }
}

/// Interaction parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    /// Elastic constant `k_e` (energy unit). Default 1; `> 0`.
    pub k_e: Real,
    /// Dissipation constant `k_d` (mass/time). Default 0.5; `>= 0`.
    pub k_d: Real,
    /// Dissipation model. Default CD.
    pub dissipation: Dissipation,
}

impl Default for Model {
    fn default() -> Self {
        Model { k_e: 1.0, k_d: 0.5, dissipation: Dissipation::Contact }
    }
}

/// The fixed parts of a simulation: species, box and model.
#[derive(Clone, Debug, PartialEq)]
pub struct System {
    /// Species table.
    pub species: SpeciesTable,
    /// Lees-Edwards box (its strain changes as the run goes).
    pub boxx: LeesEdwards,
    /// Interaction parameters.
    pub model: Model,
}

/// Per-particle output of a force evaluation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ForceOutput {
    /// Total force on each particle (elastic + dissipative).
    pub force: Vec<Vec3>,
    /// Total torque about each centre (world frame).
    pub torque: Vec<Vec3>,
    /// Number of contacts (`mu < 1`) of each particle.
    pub contacts: Vec<u32>,
}

impl ForceOutput {
    /// Zeroed buffers for `n` particles.
    pub fn reset(&mut self, n: usize) {
        self.force.clear();
        self.force.resize(n, Vec3::zeros());
        self.torque.clear();
        self.torque.resize(n, Vec3::zeros());
        self.contacts.clear();
        self.contacts.resize(n, 0);
    }

    /// Buffers for `n` particles with unspecified contents, for a pass that writes every
    /// entry (the parallel gathers); no zeroing when the length is already `n`.
    pub fn resize(&mut self, n: usize) {
        self.force.resize(n, Vec3::zeros());
        self.torque.resize(n, Vec3::zeros());
        self.contacts.resize(n, 0);
    }
}

/// Which totals a force evaluation sums.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Totals {
    /// Every field of [`ForceTotals`], for a sample.
    All,
    /// Only what the overlap guard of every step needs (`n_contacts`, `max_overlap`,
    /// `deepest_pair`); energy and virials stay zero (about 5 % of a step saved).
    Guard,
}

/// Totals of a force evaluation that a measurement needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceTotals {
    /// Total elastic energy `sum V_ij` (units of `k_e`).
    pub energy: Real,
    /// `sum_{i<j} r_ij f_ij^T` of the elastic forces (multiply by `1/V` for `P_el`).
    pub virial_el: Mat3,
    /// The same for the contact-dissipation forces (`P_dis`).
    pub virial_dis: Mat3,
    /// Number of overlapping pairs.
    pub n_contacts: usize,
    /// Largest overlap `1 - mu` (0 without contacts).
    pub max_overlap: Real,
    /// The pair `(i, j)` with the largest overlap (`(0, 0)` without contacts).
    pub deepest_pair: (u32, u32),
}

impl Default for ForceTotals {
    fn default() -> Self {
        ForceTotals {
            energy: 0.0,
            virial_el: Mat3::zeros(),
            virial_dis: Mat3::zeros(),
            n_contacts: 0,
            max_overlap: 0.0,
            deepest_pair: (0, 0),
        }
    }
}

impl ForceTotals {
    /// Adds one pair's contribution (the fixed summation order is the caller's); the virials
    /// are [`virial`] of its separation and forces. With [`Totals::Guard`] only the guard's
    /// fields.
    #[inline(always)]
    pub fn add(&mut self, p: &PairForce, i: u32, j: u32, which: Totals) {
        if which == Totals::All {
            let r = Vec3L::from_vec3(&p.r);
            self.energy += p.energy;
            self.virial_el += virial(&r, &Vec3L::from_vec3(&p.f_el)).extract(0);
            self.virial_dis += virial(&r, &Vec3L::from_vec3(&p.f_dis)).extract(0);
        }
        self.n_contacts += 1;
        if 1.0 - p.mu > self.max_overlap {
            self.max_overlap = 1.0 - p.mu;
            self.deepest_pair = (i, j);
        }
    }

    /// Adds the totals of a later block of pairs (ties of the largest overlap keep the
    /// earlier pair, as [`ForceTotals::add`] does).
    #[inline]
    pub fn merge(&mut self, o: &ForceTotals) {
        self.energy += o.energy;
        self.virial_el += o.virial_el;
        self.virial_dis += o.virial_dis;
        self.n_contacts += o.n_contacts;
        if o.max_overlap > self.max_overlap {
            self.max_overlap = o.max_overlap;
            self.deepest_pair = o.deepest_pair;
        }
    }
}

/// Listed pairs per block of the totals. Every backend sums the totals the same way: the
/// pairs of each block of `TOTALS_BLOCK` consecutive list entries in list order into a
/// partial [`ForceTotals`], then the partials in block order ([`BlockedTotals`]), so a
/// parallel backend can sum its blocks independently and still match the serial bits.
pub const TOTALS_BLOCK: usize = 256;

/// Totals summed in blocks of [`TOTALS_BLOCK`] list entries; pairs must come in list order.
#[derive(Clone, Copy, Debug)]
pub struct BlockedTotals {
    total: ForceTotals,
    block: ForceTotals,
    current: usize,
    which: Totals,
}

impl BlockedTotals {
    /// Empty totals that will sum `which`.
    pub fn new(which: Totals) -> Self {
        let zero = ForceTotals::default();
        BlockedTotals { total: zero, block: zero, current: 0, which }
    }

    /// Adds the pair at list index `index` (increasing from call to call).
    #[inline(always)]
    pub fn add(&mut self, index: usize, p: &PairForce, i: u32, j: u32) {
        self.add_summing(index, p, i, j, self.which);
    }

    /// [`BlockedTotals::add`] with `which` (the one given to [`BlockedTotals::new`]) from the
    /// caller: a caller that fixes it at compile time lets the fields of `p` that the guard
    /// does not read go unloaded.
    #[inline(always)]
    pub fn add_summing(&mut self, index: usize, p: &PairForce, i: u32, j: u32, which: Totals) {
        debug_assert_eq!(which, self.which);
        // The guard's count and maximum (ties keep the earlier pair) come out the same
        // whatever the blocks, so it needs none.
        let b = if which == Totals::Guard { self.current } else { index / TOTALS_BLOCK };
        if b != self.current {
            self.total.merge(&self.block);
            self.block = ForceTotals::default();
            self.current = b;
        }
        self.block.add(p, i, j, which);
    }

    /// The totals. (A block without contacts adds exact zeros, so skipping it is the same.)
    pub fn finish(mut self) -> ForceTotals {
        self.total.merge(&self.block);
        self.total
    }
}

/// What one overlapping pair contributes (the virials follow from `r` and the forces, in
/// [`ForceTotals::add`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairForce {
    /// Total force on `i` (on `j`: minus this).
    pub f_i: Vec3,
    /// Torque on `i` about its centre.
    pub tau_i: Vec3,
    /// Torque on `j` about its centre.
    pub tau_j: Vec3,
    /// Minimum-image separation `r_j - r_i`.
    pub r: Vec3,
    /// Elastic force on `i`.
    pub f_el: Vec3,
    /// Contact-dissipation force on `i` (zero without CD).
    pub f_dis: Vec3,
    /// Elastic energy.
    pub energy: Real,
    /// Rescaling factor.
    pub mu: Real,
}

/// Per-particle world-frame shapes for one force evaluation; the contact kernel is chosen by
/// the type, once per evaluation (static dispatch in the pair loop).
pub trait Frames {
    /// The frame of one particle.
    type Frame: Send + Sync;
    /// The frame of a particle of species `species` at orientation `q`.
    fn frame(table: &SpeciesTable, q: &Quat, species: u16) -> Self::Frame;
    /// The frames, one per particle.
    fn frames_mut(&mut self) -> &mut Vec<Self::Frame>;
    /// Fills the frames for `state` (a parallel backend may fill them with [`Frames::frame`]
    /// on its threads instead).
    fn prepare(&mut self, table: &SpeciesTable, state: &State) {
        let frames = self.frames_mut();
        frames.clear();
        frames
            .extend(state.quat.iter().zip(&state.species).map(|(q, &s)| Self::frame(table, q, s)));
    }
    /// Contact of `i` and `j` with separation `r = r_j - r_i`, warm-started from `guess` (NaN:
    /// cold start), rejecting separated pairs: `Err` with the `lambda` the pair keeps.
    fn contact(
        &self,
        i: usize,
        j: usize,
        r: &Vec3,
        k_e: Real,
        guess: Real,
    ) -> Result<Contact, Real>;
}

/// Spheroid frames (symmetry axis per particle): the fast path.
#[derive(Clone, Debug, Default)]
pub struct SpheroidFrames(pub Vec<SpheroidFrame>);

impl Frames for SpheroidFrames {
    type Frame = SpheroidFrame;
    #[inline]
    fn frame(table: &SpeciesTable, q: &Quat, species: u16) -> SpheroidFrame {
        SpheroidFrame::new(&table.species[species as usize].shape, q.axis_x())
    }
    fn frames_mut(&mut self) -> &mut Vec<SpheroidFrame> {
        &mut self.0
    }
    #[inline]
    fn contact(
        &self,
        i: usize,
        j: usize,
        r: &Vec3,
        k_e: Real,
        guess: Real,
    ) -> Result<Contact, Real> {
        let (a, b) = (self.0[i].lanes(), self.0[j].lanes());
        // One lane: `Ok` is never rejected.
        kernel::contact_spheroids(&Vec3L::from_vec3(r), &a, &b, k_e, guess, true)
            .map(|c| Contact::from_lanes(&c))
            .map_err(|r| r.lambda)
    }
}

/// General ellipsoid frames (`B^-1` per particle).
#[derive(Clone, Debug, Default)]
pub struct EllipsoidFrames(pub Vec<EllipsoidFrame>);

impl Frames for EllipsoidFrames {
    type Frame = EllipsoidFrame;
    #[inline]
    fn frame(table: &SpeciesTable, q: &Quat, species: u16) -> EllipsoidFrame {
        EllipsoidFrame::new(&table.species[species as usize].shape, &q.to_matrix())
    }
    fn frames_mut(&mut self) -> &mut Vec<EllipsoidFrame> {
        &mut self.0
    }
    #[inline]
    fn contact(
        &self,
        i: usize,
        j: usize,
        r: &Vec3,
        k_e: Real,
        guess: Real,
    ) -> Result<Contact, Real> {
        let opts =
            ContactOptions { guess: (!guess.is_nan()).then_some(guess), reject_separated: true };
        contact_ellipsoids(r, &self.0[i], &self.0[j], k_e, opts).ok_or(guess)
    }
}

/// The interaction of one listed pair: solves the contact once (warm-started from the entry),
/// updates the entry's `lambda` and `mu`, and returns the forces if the pair overlaps. The
/// forces, torques and virials (elastic and CD) are [`pair_terms`] and [`virial`] on `f64`,
/// the code the SIMD backends run on lanes.
#[inline]
pub fn pair_force<F: Frames>(
    frames: &F,
    sys: &System,
    state: &State,
    entry: &mut PairEntry,
) -> Option<PairForce> {
    pair_contact(frames, sys, state, entry).map(|(p, _)| p)
}

/// [`pair_force`] with the contact it solved (its levers give the contact point).
#[inline]
pub fn pair_contact<F: Frames>(
    frames: &F,
    sys: &System,
    state: &State,
    entry: &mut PairEntry,
) -> Option<(PairForce, Contact)> {
    let (i, j) = (entry.i as usize, entry.j as usize);
    let (r, k) = sys.boxx.minimum_image(&(state.pos[j] - state.pos[i]));
    let c = match frames.contact(i, j, &r, sys.model.k_e, entry.lambda) {
        Ok(c) => c,
        Err(keep) => {
            (entry.lambda, entry.mu) = (keep, Real::INFINITY);
            return None;
        }
    };
    entry.lambda = c.lambda;
    entry.mu = c.mu;
    if c.mu >= 1.0 {
        return None;
    }
    let motion;
    let dissipation = if sys.model.dissipation == Dissipation::Contact && sys.model.k_d != 0.0 {
        motion = MotionL {
            v_i: Vec3L::from_vec3(&state.vel[i]),
            omega_i: Vec3L::from_vec3(&state.omega[i]),
            v_j: Vec3L::from_vec3(&sys.boxx.image_velocity(&state.vel[j], k)),
            omega_j: Vec3L::from_vec3(&state.omega[j]),
        };
        Some((&motion, sys.model.k_d))
    } else {
        None
    };
    let t = pair_terms(&c.lanes(), dissipation);
    let p = PairForce {
        f_i: t.f_i.to_vec3(),
        tau_i: t.tau_i.to_vec3(),
        tau_j: t.tau_j.to_vec3(),
        r,
        f_el: c.f_a,
        f_dis: t.f_dis.map_or_else(Vec3::zeros, |f| f.to_vec3()),
        energy: c.energy,
        mu: c.mu,
    };
    Some((p, c))
}

/// Reservoir drag on particle `i` (RD with rotation, docs/physics.md): with uniform drag density over
/// the volume, force `-k_d (v - gamma_dot y e_x)` and torque
/// `-k_d K omega + k_d gamma_dot (0, S_yz, -S_yy)`, where `K = I/m` and `S = (1/V) int rho rho^T`
/// are world-frame shape tensors (for a sphere: zero torque at `omega = -gamma_dot/2 e_z`).
#[inline]
pub fn reservoir_drag(sys: &System, state: &State, i: usize) -> (Vec3, Vec3) {
    let k_d = sys.model.k_d;
    let g = sys.boxx.shear_rate;
    let sp = &sys.species.species[state.species[i] as usize];
    let rot = state.quat[i].to_matrix();
    let f = (state.vel[i] - sys.boxx.flow_velocity(state.pos[i].y)) * (-k_d);
    let s = rot * Mat3::from_diagonal(&sp.second_moment_body()) * rot.transpose();
    let k = sp.gyration_world(&rot);
    let tau = -(k * state.omega[i]) * k_d + Vec3::new(0.0, s[(1, 2)], -s[(1, 1)]) * (k_d * g);
    (f, tau)
}

/// Computes all forces of a state and keeps its neighbour list. Called once per force
/// evaluation (dynamic dispatch per step, never per pair). Object safe; `Send`, so a
/// simulation can step on a pool's thread (see [`Executor::entry`]).
pub trait ForceBackend: core::fmt::Debug + Send {
    /// Name, as listed by `spherojam backends`.
    fn name(&self) -> &'static str;
    /// Writes every particle's force, torque and contact count into `out` (resized to `N`),
    /// updates the list's per-pair state, and returns the totals (`which` of them). Pair forces
    /// only (elastic and CD); the per-particle reservoir drag of RD is added by the integrator.
    /// Summation order is fixed: pairs in list order.
    fn compute(
        &mut self,
        sys: &System,
        state: &State,
        list: &mut NeighborList,
        out: &mut ForceOutput,
        which: Totals,
    ) -> ForceTotals;

    /// Rebuilds the neighbour list (the serial build by default; a parallel backend may
    /// split the per-particle searches, but must produce the same list).
    fn rebuild_list(
        &mut self,
        list: &mut NeighborList,
        state: &State,
        table: &SpeciesTable,
        boxx: &LeesEdwards,
    ) {
        list.build(state, table, boxx);
    }

    /// The executor the backend's work runs on, shared with the integrator's loops
    /// ([`Sequential`] by default).
    fn executor(&self) -> &dyn Executor {
        &Sequential
    }
}

/// The serial reference backend: every other backend must reproduce it.
#[derive(Clone, Debug, Default)]
pub struct SerialBackend {
    spheroids: SpheroidFrames,
    ellipsoids: EllipsoidFrames,
}

impl SerialBackend {
    /// A new serial backend.
    pub fn new() -> Self {
        Self::default()
    }
}

/// The serial pair loop, shared by the serial backend and by tests.
pub fn serial_pairs<F: Frames>(
    frames: &F,
    sys: &System,
    state: &State,
    pairs: &mut [PairEntry],
    out: &mut ForceOutput,
    which: Totals,
) -> ForceTotals {
    let mut totals = BlockedTotals::new(which);
    for (k, e) in pairs.iter_mut().enumerate() {
        if let Some(p) = pair_force(frames, sys, state, e) {
            let (i, j) = (e.i as usize, e.j as usize);
            out.force[i] += p.f_i;
            out.force[j] -= p.f_i;
            out.torque[i] += p.tau_i;
            out.torque[j] += p.tau_j;
            out.contacts[i] += 1;
            out.contacts[j] += 1;
            totals.add(k, &p, e.i, e.j);
        }
    }
    totals.finish()
}

/// Adds the reservoir drag of every particle (RD only), in particle order.
pub fn add_reservoir_drag(sys: &System, state: &State, out: &mut ForceOutput) {
    if sys.model.dissipation == Dissipation::Reservoir {
        for i in 0..state.len() {
            let (f, t) = reservoir_drag(sys, state, i);
            out.force[i] += f;
            out.torque[i] += t;
        }
    }
}

impl ForceBackend for SerialBackend {
    fn name(&self) -> &'static str {
        "serial"
    }
    fn compute(
        &mut self,
        sys: &System,
        state: &State,
        list: &mut NeighborList,
        out: &mut ForceOutput,
        which: Totals,
    ) -> ForceTotals {
        out.reset(state.len());
        if sys.species.all_spheroids() {
            self.spheroids.prepare(&sys.species, state);
            serial_pairs(&self.spheroids, sys, state, list.pairs_mut(), out, which)
        } else {
            self.ellipsoids.prepare(&sys.species, state);
            serial_pairs(&self.ellipsoids, sys, state, list.pairs_mut(), out, which)
        }
    }
}
