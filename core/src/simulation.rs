//! The [`Simulation`]: state, system, neighbour list and backend, stepped by velocity Verlet
//! (inertial) or Heun's method (overdamped); see [`crate::integrate`].
//! It knows nothing about files; an observer receives a [`Sample`] every `k` steps.

use crate::Quat;
use crate::contact::lane::{Lane, Vec3L};
use crate::executor::for_chunks;
use crate::force::{ForceBackend, ForceOutput, ForceTotals, System, Totals, add_reservoir_drag};
use crate::integrate::{
    Dynamics, IntegratorLane, QuatL, Rigid, RigidL, advance_quat, overdamped_velocities,
    trapezoid_quat,
};
use crate::lees_edwards::BoxError;
use crate::limits::{self, OutOfRange, Range};
use crate::math::{Real, Vec3};
use crate::neighbor::{ListState, NeighborList, merge_largest};
use crate::observe::{Sample, measure};
use crate::state::{State, StateParts};
use alloc::boxed::Box;
use alloc::vec::Vec;

/// Why a simulation cannot be built or continued.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    /// Box too small for the list cutoff.
    #[error(transparent)]
    Box(#[from] BoxError),
    /// A parameter is out of range.
    #[error(transparent)]
    OutOfRange(#[from] OutOfRange),
    /// Overdamped dynamics needs reservoir dissipation.
    #[error(
        "overdamped dynamics needs reservoir dissipation (rd): contact dissipation (cd) runs inertial"
    )]
    OverdampedNeedsRd,
    /// Two particles overlap so deeply that the contact model is meaningless (their centres
    /// nearly coincide).
    #[error(
        "overlap too deep at step {step}: particles {i} and {j} have mu = {mu:.3e} < {MIN_MU:e}; lower dt or the shear rate"
    )]
    DeepOverlap {
        /// Step.
        step: u64,
        /// First particle.
        i: u32,
        /// Second particle.
        j: u32,
        /// Their rescaling factor.
        mu: Real,
    },
    /// The state blew up.
    #[error(
        "non-finite {what} of particle {particle} at step {step}: the time step is too large for k_e, k_d and the masses"
    )]
    NonFinite {
        /// What went non-finite.
        what: &'static str,
        /// Which particle.
        particle: usize,
        /// At which step.
        step: u64,
    },
}

/// Smallest `mu` the run accepts: below it the centres nearly coincide and the forces lose
/// meaning (the kernel itself is exact down to any `mu > 0`).
pub const MIN_MU: Real = 1e-3;

fn check_overlap(t: &ForceTotals, step: u64) -> Result<(), SimError> {
    if t.max_overlap > 1.0 - MIN_MU {
        let (i, j) = t.deepest_pair;
        return Err(SimError::DeepOverlap { step, i, j, mu: 1.0 - t.max_overlap });
    }
    Ok(())
}

/// Everything that determines the future of a run besides its configuration: restoring it
/// continues the run bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Particle state.
    pub state: State,
    /// Neighbour-list state (pairs with warm starts, reference positions).
    pub list: ListState,
    /// Steps taken.
    pub step: u64,
    /// Time.
    pub time: Real,
    /// Shear rate in force.
    pub shear_rate: Real,
    /// Strain at `step_base`.
    pub strain_base: Real,
    /// Step at which the shear rate was last set.
    pub step_base: u64,
    /// The forces the next step starts from, when the integrator already computed them
    /// (inertial dynamics evaluates them with predicted velocities, so they cannot be
    /// recomputed from `state` alone).
    pub forces: Option<(ForceOutput, ForceTotals)>,
}

/// List upkeep before a force evaluation at `state`: a rebuild through the backend when the
/// co-moving criterion of [`crate::neighbor`] asks for one. `top` holds the two largest squared
/// displacements of `state`'s particles where the integrator measured them on its way
/// ([`NeighborList::largest_displacements`] of its chunks, merged); otherwise they are measured
/// here, in chunks on the backend's executor. Either way the decision is that of
/// [`NeighborList::needs_rebuild`].
fn upkeep(
    backend: &mut dyn ForceBackend,
    sys: &System,
    state: &State,
    list: &mut NeighborList,
    top: Option<(Real, Real)>,
) {
    let n = state.len();
    let stale = list.particles() != n || {
        let top = top.unwrap_or_else(|| {
            let exec = backend.executor();
            let chunk = n.div_ceil(exec.split(n).max(1)).max(1);
            let list = &*list;
            let scan = |first, pos: &[Vec3]| list.largest_displacements(pos, first, &sys.boxx);
            for_chunks(exec, &state.pos[..], (0, n, chunk), &scan, &merge_largest)
        });
        list.exceeds_skin(top, &sys.boxx)
    };
    if stale {
        backend.rebuild_list(list, state, &sys.species, &sys.boxx);
    }
}

/// One force evaluation after [`upkeep`]: the backend's pair forces, and the reservoir drag
/// for inertial RD (overdamped RD balances the elastic forces against the drag instead).
fn evaluate(
    backend: &mut dyn ForceBackend,
    sys: &System,
    state: &State,
    list: &mut NeighborList,
    out: &mut ForceOutput,
    dynamics: Dynamics,
    which: Totals,
) -> ForceTotals {
    let totals = backend.compute(sys, state, list, out, which);
    if dynamics == Dynamics::Inertial {
        add_reservoir_drag(sys, state, out);
    }
    totals
}

/// What a chunk of the velocity-Verlet loop changes: the state's arrays, then the body-frame
/// angular momenta and the predicted state's arrays.
type Parts<'a> = (StateParts<'a>, (&'a mut [Vec3], StateParts<'a>));

/// What a chunk of the velocity-Verlet loop finds: its first particle that is not finite, and
/// its two largest squared displacements ([`NeighborList::largest_displacements`]).
type Outcome = (Option<usize>, (Real, Real));

/// What a chunk of Heun's predictor changes: velocities and angular velocities, the wraps
/// of the predicted positions and the predicted state's arrays.
type Predictor<'a> = ((&'a mut [Vec3], &'a mut [Vec3]), (&'a mut [i32], StateParts<'a>));

/// The rotational half kicks of the chunk of particles `first..` in lanes of `L` (see
/// [`RigidL`]), from chunk index `from`; each returns the index where a call with narrower
/// lanes goes on (the particles left over).
struct Kick<'a> {
    rigid: &'a [Rigid],
    species: &'a [u16],
    torque: &'a [Vec3],
    first: usize,
    h: Real,
}

impl Kick<'_> {
    /// The constants and the torques of the particles `i..i + L::LANES`.
    #[inline(always)]
    fn inputs<L: Lane>(&self, i: usize) -> (RigidL<L>, Vec3L<L>) {
        let c = RigidL::from_fn(|m| self.rigid[self.species[i + m] as usize]);
        (c, Vec3L::from_fn(|m| self.torque[i + m]))
    }

    /// The first half step's rotation ([`RigidL::kick_rotate`]) of the chunk's particles from
    /// their angular velocities `omega`; `fused`, after the second half kick of the step before
    /// ([`RigidL::spin_kick_rotate`]: `omega` from the momenta `spin`, and written), the bits of
    /// [`Kick::spin`] and then the rotation.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn rotate<L: Lane>(
        &self,
        from: usize,
        dt: Real,
        fused: bool,
        omega: &mut [Vec3],
        quat: &mut [Quat],
        spin: &mut [Vec3],
        pquat: &mut [Quat],
        pomega: &mut [Vec3],
    ) -> usize {
        let mut k = from;
        while k + L::LANES <= quat.len() {
            let i = self.first + k;
            let (c, torque) = self.inputs::<L>(i);
            let q = QuatL::from_fn(|m| quat[k + m]);
            let (q, l, w) = if fused {
                let spin = Vec3L::from_fn(|m| spin[k + m]);
                let (w, rotated) = c.spin_kick_rotate(q, &spin, &torque, self.h, dt);
                for m in 0..L::LANES {
                    omega[k + m] = w.extract(m);
                }
                rotated
            } else {
                c.kick_rotate(q, &Vec3L::from_fn(|m| omega[k + m]), &torque, self.h, dt)
            };
            for m in 0..L::LANES {
                (quat[k + m], pquat[k + m]) = (q.extract(m), q.extract(m));
                (spin[k + m], pomega[k + m]) = (l.extract(m), w.extract(m));
            }
            k += L::LANES;
        }
        k
    }

    /// The second half kick's angular velocities ([`RigidL::kicked_angular_velocity`]) of the
    /// chunk's particles.
    #[inline(always)]
    fn spin<L: Lane>(
        &self,
        from: usize,
        quat: &[Quat],
        spin: &[Vec3],
        omega: &mut [Vec3],
    ) -> usize {
        let mut k = from;
        while k + L::LANES <= omega.len() {
            let i = self.first + k;
            let (c, torque) = self.inputs::<L>(i);
            let rot = QuatL::from_fn(|m| quat[k + m]).to_matrix();
            let w =
                c.kicked_angular_velocity(&rot, &Vec3L::from_fn(|m| spin[k + m]), &torque, self.h);
            for m in 0..L::LANES {
                omega[k + m] = w.extract(m);
            }
            k += L::LANES;
        }
        k
    }
}

/// Which halves of velocity Verlet a loop over the particles does (`verlet_loop`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Halves {
    /// The first half kick, drift and rotation of a step.
    First,
    /// The second half kick of a step.
    Second,
    /// The second half kick of a step, then the first half of the next.
    Both,
}

/// Whether a particle's position and velocities are all finite.
#[inline]
fn finite(pos: &Vec3, vel: &Vec3, omega: &Vec3) -> bool {
    // `x * 0` is 0 for a finite `x` and NaN otherwise: one comparison, no branch per component.
    let zero = |v: &Vec3| v.x * 0.0 + v.y * 0.0 + v.z * 0.0;
    zero(pos) + zero(vel) + zero(omega) == 0.0
}

/// Overdamped velocities of particle `i` (of species `species`, orientation `q`, height `y`)
/// under the elastic forces `f`.
fn balance_velocities(
    sys: &System,
    species: u16,
    q: Quat,
    y: Real,
    f: &ForceOutput,
    i: usize,
) -> (Vec3, Vec3) {
    let sp = &sys.species.species[species as usize];
    let (g, k_d) = (sys.boxx.shear_rate, sys.model.k_d);
    overdamped_velocities(sp, q, y, g, k_d, &f.force[i], &f.torque[i])
}

/// A running simulation.
#[derive(Debug)]
pub struct Simulation {
    /// Species, box and model.
    pub sys: System,
    /// Current state. After editing it by hand, call [`Simulation::invalidate_forces`]: a
    /// step leaves the forces of the new state computed for the next one.
    pub state: State,
    /// Neighbour list.
    pub list: NeighborList,
    /// Time step.
    pub dt: Real,
    /// Equations of motion.
    pub dynamics: Dynamics,
    backend: Box<dyn ForceBackend>,
    /// Forces of the current state (valid when `forces_valid`).
    forces: ForceOutput,
    totals: ForceTotals,
    forces_valid: bool,
    /// Whether `totals` holds every total ([`Totals::All`]) or only the guard's.
    totals_complete: bool,
    /// The sampling schedule of [`Simulation::set_sampling`]: `(every, last)`.
    sampling: Option<(u64, u64)>,
    pred: State,
    pred_forces: ForceOutput,
    wraps: Vec<i32>,
    /// Body-frame angular momenta after the drift (velocity Verlet).
    spin: Vec<Vec3>,
    /// Per-species constants of the velocity-Verlet step.
    rigid: Vec<Rigid>,
    /// Steps taken.
    pub step: u64,
    /// Simulation time.
    pub time: Real,
    strain_base: Real,
    step_base: u64,
}

impl Simulation {
    /// Assembles a simulation; checks the box against the list cutoff and the parameters.
    pub fn new(
        sys: System,
        state: State,
        list: NeighborList,
        backend: Box<dyn ForceBackend>,
        dt: Real,
        dynamics: Dynamics,
    ) -> Result<Self, SimError> {
        limits::DT.check("dt", dt)?;
        limits::K_E.check("k_e", sys.model.k_e)?;
        limits::K_D.check("k_d", sys.model.k_d)?;
        if !dynamics.supports(sys.model.dissipation) {
            return Err(SimError::OverdampedNeedsRd);
        }
        if dynamics == Dynamics::Overdamped && sys.model.k_d <= 0.0 {
            let range = Range::Form("> 0 for overdamped dynamics");
            return Err(OutOfRange { what: "k_d", range, value: sys.model.k_d }.into());
        }
        list.check_box(&sys.species, &sys.boxx)?;
        let strain = sys.boxx.strain();
        let pred = state.clone();
        Ok(Simulation {
            sys,
            state,
            list,
            dt,
            dynamics,
            backend,
            forces: ForceOutput::default(),
            totals: ForceTotals::default(),
            forces_valid: false,
            totals_complete: false,
            sampling: None,
            pred,
            pred_forces: ForceOutput::default(),
            wraps: Vec::new(),
            spin: Vec::new(),
            rigid: Vec::new(),
            step: 0,
            time: 0.0,
            strain_base: strain,
            step_base: 0,
        })
    }

    /// The state needed to continue this run exactly.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state.clone(),
            list: self.list.export(),
            step: self.step,
            time: self.time,
            shear_rate: self.sys.boxx.shear_rate,
            strain_base: self.strain_base,
            step_base: self.step_base,
            forces: self.forces_valid.then(|| (self.forces.clone(), self.totals)),
        }
    }

    /// Continues from a [`Snapshot`] of a run with the same configuration.
    pub fn restore(&mut self, s: Snapshot) {
        self.state = s.state;
        self.pred = self.state.clone();
        self.list.import(s.list, &self.sys.species);
        self.step = s.step;
        self.time = s.time;
        self.sys.boxx.shear_rate = s.shear_rate;
        self.strain_base = s.strain_base;
        self.step_base = s.step_base;
        let strain = self.strain_at(self.step);
        self.sys.boxx.set_strain(strain);
        self.forces_valid = s.forces.is_some();
        // A snapshot of a run with the same sampling schedule holds what that step needs.
        self.totals_complete = self.forces_valid;
        if let Some((f, t)) = s.forces {
            self.forces = f;
            self.totals = t;
        }
    }

    /// The backend's name.
    pub fn backend_name(&self) -> &'static str {
        self.backend.name()
    }

    /// Replaces the backend (takes effect at the next force evaluation). Backends are
    /// bit-identical, so forces already computed stay valid.
    pub fn set_backend(&mut self, backend: Box<dyn ForceBackend>) {
        self.backend = backend;
    }

    /// Rebuilds the neighbour list now, through the backend (for benchmarks; runs rebuild
    /// only when needed). Forgets the forces, as [`Simulation::invalidate_forces`].
    pub fn rebuild_list(&mut self) {
        self.backend.rebuild_list(&mut self.list, &self.state, &self.sys.species, &self.sys.boxx);
        self.forces_valid = false;
    }

    /// Forgets the forces of the current state, so the next use re-evaluates them (for timing
    /// backends). In inertial dynamics the re-evaluation uses the current velocities, not the
    /// predicted ones the step computed them with, so the run continues slightly differently
    /// (by `O(dt^2)` in the dissipative forces).
    pub fn invalidate_forces(&mut self) {
        self.forces_valid = false;
    }

    /// Changes the shear rate from now on (0 stops the drive); strain accumulates from here.
    pub fn set_shear_rate(&mut self, rate: Real) {
        self.strain_base = self.sys.boxx.strain();
        self.step_base = self.step;
        self.sys.boxx.shear_rate = rate;
        self.forces_valid = false;
    }

    /// Stops the drive for a relaxation: the affine flow `gamma_dot y e_x` and its vorticity
    /// spin `-gamma_dot/2 e_z` are removed from every particle's velocities (the non-affine
    /// fluctuations are kept), then the centre-of-mass velocity that remains is removed, and
    /// the shear rate is set to 0. Without the first, an inertial run would carry the whole
    /// flow profile into the "relaxation" and its kinetic pressure would decay only by
    /// momentum diffusion. Without the second, a uniform drift would never decay (contact
    /// forces conserve momentum) and would hold the kinetic pressure at a floor: the mean
    /// velocity under Lees-Edwards shear is set by the start and random-walks with every
    /// crossing of the y boundary (each changes a particle's `v_x` by `gamma_dot L_y`), so it
    /// is not the `gamma_dot L_y / 2` that subtracting `gamma_dot y` assumes.
    pub fn stop_shear(&mut self) {
        let g = self.sys.boxx.shear_rate;
        let (mut momentum, mut mass) = (Vec3::zeros(), 0.0);
        for i in 0..self.state.len() {
            let flow = self.sys.boxx.flow_velocity(self.state.pos[i].y);
            self.state.vel[i] -= flow;
            self.state.omega[i].z += 0.5 * g;
            let m = self.sys.species.species[self.state.species[i] as usize].mass;
            momentum += self.state.vel[i] * m;
            mass += m;
        }
        let drift = momentum / mass;
        for v in &mut self.state.vel {
            *v -= drift;
        }
        self.set_shear_rate(0.0);
    }

    fn strain_at(&self, step: u64) -> Real {
        self.strain_base + (step - self.step_base) as Real * self.sys.boxx.shear_rate * self.dt
    }

    /// Forces and totals of the current state (evaluated if needed). Under a sampling
    /// schedule ([`Simulation::set_sampling`]) the energy and virials of the totals are zero
    /// at the steps off it.
    pub fn forces(&mut self) -> (&ForceOutput, &ForceTotals) {
        self.ensure_forces();
        (&self.forces, &self.totals)
    }

    /// Declares the steps whose observables will be read: the multiples of `every` and `last`.
    /// Force evaluations for other steps then sum only what the overlap guard needs
    /// ([`Totals::Guard`]), not the energy and virials. Without a schedule (the default), every
    /// evaluation sums all. The trajectory is the same either way.
    pub fn set_sampling(&mut self, every: u64, last: u64) {
        self.sampling = (every > 0).then_some((every, last));
    }

    /// The totals the evaluation of the forces of step `step` must sum.
    fn totals_for(&self, step: u64) -> Totals {
        match self.sampling {
            Some((every, last)) if !step.is_multiple_of(every) && step != last => Totals::Guard,
            _ => Totals::All,
        }
    }

    fn ensure_forces(&mut self) {
        if !self.forces_valid {
            let which = self.totals_for(self.step);
            upkeep(&mut *self.backend, &self.sys, &self.state, &mut self.list, None);
            self.totals = evaluate(
                &mut *self.backend,
                &self.sys,
                &self.state,
                &mut self.list,
                &mut self.forces,
                self.dynamics,
                which,
            );
            self.forces_valid = true;
            self.totals_complete = which == Totals::All;
        }
    }

    /// Observables of the current state. At a step off the sampling schedule the totals are
    /// summed again from an evaluation at the current velocities (on a copy of the list, so
    /// the run goes on unchanged); for inertial dynamics its dissipative stress then differs
    /// by `O(dt^2)` from the scheduled one, which uses the predicted velocities.
    pub fn sample(&mut self) -> Sample {
        self.ensure_forces();
        if !self.totals_complete {
            let mut list = self.list.clone();
            let mut out = ForceOutput::default();
            let (sys, state, dynamics) = (&self.sys, &self.state, self.dynamics);
            upkeep(&mut *self.backend, sys, state, &mut list, None);
            let totals = evaluate(
                &mut *self.backend,
                sys,
                state,
                &mut list,
                &mut out,
                dynamics,
                Totals::All,
            );
            return measure(sys, state, &totals, &self.list, self.time, dynamics);
        }
        measure(&self.sys, &self.state, &self.totals, &self.list, self.time, self.dynamics)
    }

    /// One step: velocity Verlet for inertial dynamics, Heun for overdamped; on the backend's
    /// [`crate::executor::Executor::entry`], if it has one.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.on_entry(|s| s.step_here(None, false).map(drop))
    }

    /// `k` steps, as `k` calls of [`Simulation::step`] and with the same bits, on one visit
    /// of the backend's [`crate::executor::Executor::entry`] (a caller outside the pool sleeps
    /// and wakes once, not once per step), each step's second half kick fused with the next
    /// one's first (see `verlet_step`). Stops at the first error. After a non-finite error
    /// inside a batch, the other particles may also have had the next step's first half
    /// kick and drift (the state holds a non-finite particle and is not a step's either way).
    pub fn steps(&mut self, k: u64) -> Result<(), SimError> {
        self.on_entry(|s| {
            let mut primed = None;
            for i in 0..k {
                primed = s.step_here(primed, i + 1 < k)?;
            }
            Ok(())
        })
    }

    /// Runs `f` on this simulation where its steps run: on the backend's
    /// [`crate::executor::Executor::entry`] if it has one (a thread of its pool), else here. For timing
    /// force evaluations as the steps see them.
    pub fn on_entry<R: Send>(&mut self, f: impl FnOnce(&mut Simulation) -> R + Send) -> R {
        match self.backend.executor().entry(self.state.len()) {
            Some(entry) => {
                let (mut f, mut result) = (Some(f), None);
                entry.run(&mut || result = f.take().map(|f| f(self)));
                result.expect("the entry ran the closure")
            }
            None => f(self),
        }
    }

    /// [`Simulation::step`] on the calling thread. `primed` is what the last call returned:
    /// `Some` when its loop already did this step's first half (the list's displacement
    /// measure of it), which this call then skips. With `fuse`, a velocity-Verlet step may do
    /// the next step's first half and returns `Some`.
    fn step_here(
        &mut self,
        primed: Option<(Real, Real)>,
        fuse: bool,
    ) -> Result<Option<(Real, Real)>, SimError> {
        if primed.is_none() {
            self.ensure_forces();
            check_overlap(&self.totals, self.step)?;
            self.sys.boxx.set_strain(self.strain_at(self.step + 1));
        }
        let (bad, primed) = match self.dynamics {
            Dynamics::Inertial => self.verlet_step(primed, fuse),
            Dynamics::Overdamped => (self.heun_step(), None),
        };
        self.step += 1;
        self.time = self.step as Real * self.dt;
        match bad {
            Some(particle) => {
                Err(SimError::NonFinite { what: "position or velocity", particle, step: self.step })
            }
            None => Ok(primed),
        }
    }

    /// Velocity Verlet with one force evaluation (see [`crate::integrate`]); leaves the
    /// forces of the new state valid. Its per-particle loops are [`Simulation::verlet_loop`];
    /// with `fuse` (inside a batch of steps, when the next step will start) the second half
    /// kick shares its loop with the next step's first half kick, drift and rotation, after
    /// the next step's overlap guard and box strain are set as that step would set them. The
    /// arithmetic of every particle is the same either way, so fusing changes no bits. Returns
    /// the first particle whose position or velocities are not finite after the step, and
    /// with the fusion the displacement measure of the next step's first half (`primed`: that
    /// of this step's, done by the last step's loop).
    fn verlet_step(
        &mut self,
        primed: Option<(Real, Real)>,
        fuse: bool,
    ) -> (Option<usize>, Option<(Real, Real)>) {
        let top = match primed {
            Some(top) => top,
            None => self.verlet_loop(Halves::First).1,
        };
        upkeep(&mut *self.backend, &self.sys, &self.pred, &mut self.list, Some(top));
        let which = self.totals_for(self.step + 1);
        self.totals = evaluate(
            &mut *self.backend,
            &self.sys,
            &self.pred,
            &mut self.list,
            &mut self.pred_forces,
            self.dynamics,
            which,
        );
        self.totals_complete = which == Totals::All;
        core::mem::swap(&mut self.forces, &mut self.pred_forces);
        self.forces_valid = true;
        // The next step would stop at its overlap guard before moving anything: then it is
        // left to start on its own.
        let fuse = fuse && check_overlap(&self.totals, self.step + 1).is_ok();
        if fuse {
            self.sys.boxx.set_strain(self.strain_at(self.step + 2));
        }
        let (bad, top) = self.verlet_loop(if fuse { Halves::Both } else { Halves::Second });
        (bad, fuse.then_some(top))
    }

    /// The per-particle loops of velocity Verlet, as [`crate::executor::Executor::split`]
    /// chunks through [`crate::executor::for_chunks`] (every particle's arithmetic is
    /// the same for any split): the second half kick with the forces of the new state, checking
    /// that each particle is finite after it, then the first half kick, drift and free
    /// rotation of a step, which write the predicted state the forces are evaluated at.
    /// Returns the first particle found not finite, and the two largest squared displacements
    /// of the predicted positions for the list (`(0, 0)` without the first half, or for a
    /// list of another particle count, which is rebuilt anyway).
    fn verlet_loop(&mut self, halves: Halves) -> (Option<usize>, (Real, Real)) {
        let n = self.state.len();
        let (dt, h) = (self.dt, 0.5 * self.dt);
        let chunk = n.div_ceil(self.backend.executor().split(n).max(1)).max(1);
        let (second, first_half) = (halves != Halves::First, halves != Halves::Second);
        // The loop writes every position, orientation and velocity of the predicted state;
        // only its species (and lengths) must be those of the state.
        if self.pred.len() != n || self.pred.species != self.state.species {
            self.pred.clone_from(&self.state);
        }
        self.spin.resize(n, Vec3::zeros());
        self.rigid.clear();
        self.rigid.extend(self.sys.species.species.iter().map(|sp| Rigid::new(sp, h)));
        let measure = self.list.particles() == n;
        let (sys, f, rigid, list) = (&self.sys, &self.forces, &self.rigid, &self.list);
        let (s, p) = (&mut self.state, &mut self.pred);
        let (state, species) = s.parts_mut();
        let data = (state, (&mut self.spin[..], p.parts_mut().0));
        // Per chunk: the first particle that is not finite, and the two largest displacements.
        let body = |first: usize, (((pos, quat), (vel, omega)), (spin, pred)): Parts<'_>| {
            let (((ppos, pquat), (pvel, pomega)), mut bad, mut top) = (pred, None, (0.0, 0.0));
            let kick = Kick { rigid, species, torque: &f.torque, first, h };
            if second {
                // Second half kick with the new forces (and with both halves, the next
                // step's rotation, which reads only the orientation and torque).
                for k in 0..vel.len() {
                    vel[k] += f.force[first + k] * rigid[species[first + k] as usize].h_over_m;
                }
                if first_half {
                    let (q, p) = (&mut *pquat, &mut *pomega);
                    let k = kick.rotate::<IntegratorLane>(0, dt, true, omega, quat, spin, q, p);
                    kick.rotate::<Real>(k, dt, true, omega, quat, spin, q, p);
                } else {
                    let k = kick.spin::<IntegratorLane>(0, quat, spin, omega);
                    kick.spin::<Real>(k, quat, spin, omega);
                }
                // One pass without a branch per particle; the first bad one only if any.
                let ok = |k: usize| finite(&pos[k], &vel[k], &omega[k]);
                if !(0..vel.len()).fold(true, |all, k| all & ok(k)) {
                    bad = (0..vel.len()).find(|&k| !ok(k)).map(|k| first + k);
                }
            }
            if first_half {
                // Half kick, drift, free rotation; the state the forces are evaluated at
                // has the velocities predicted with the old forces. Translation one
                // particle at a time (the boundary's wrap branches).
                for k in 0..pos.len() {
                    let dv = f.force[first + k] * rigid[species[first + k] as usize].h_over_m;
                    let mut v = vel[k] + dv;
                    pos[k] += v * dt;
                    let _ = sys.boxx.wrap(&mut pos[k], &mut v);
                    (vel[k], ppos[k], pvel[k]) = (v, pos[k], v + dv);
                }
                if measure {
                    top = list.largest_displacements(ppos, first, &sys.boxx);
                }
                // Rotation in lanes of particles, the rest one at a time.
                if !second {
                    let (q, p) = (&mut *pquat, &mut *pomega);
                    let k = kick.rotate::<IntegratorLane>(0, dt, false, omega, quat, spin, q, p);
                    kick.rotate::<Real>(k, dt, false, omega, quat, spin, q, p);
                }
            }
            (bad, top)
        };
        let merge = |(bad_a, top_a): Outcome, (bad_b, top_b): Outcome| {
            (bad_a.or(bad_b), merge_largest(top_a, top_b))
        };
        for_chunks(self.backend.executor(), data, (0, n, chunk), &body, &merge)
    }

    /// Heun's method for overdamped dynamics (two force evaluations). The per-particle loops
    /// run as chunks through [`crate::executor::for_chunks`], as in [`Simulation::verlet_step`].
    /// Returns the first particle whose position or velocities are not finite after the step.
    fn heun_step(&mut self) -> Option<usize> {
        let n = self.state.len();
        let dt = self.dt;
        let lift = self.sys.boxx.shear_rate * self.sys.boxx.lengths().y;
        let chunk = n.div_ceil(self.backend.executor().split(n).max(1)).max(1);
        if self.pred.len() != n || self.pred.species != self.state.species {
            self.pred.clone_from(&self.state);
        }
        self.wraps.resize(n, 0);
        let measure = self.list.particles() == n;
        let top = {
            // The stored velocities are those of force balance at the current state (from its
            // forces); then the predictor at t + dt, and the list's displacement check of the
            // predicted positions, as in `verlet_step`.
            let (sys, f, list) = (&self.sys, &self.forces, &self.list);
            let (s, p) = (&mut self.state, &mut self.pred);
            let (species, pos, quat) = (&s.species, &s.pos, &s.quat);
            let data = ((&mut s.vel[..], &mut s.omega[..]), (&mut self.wraps[..], p.parts_mut().0));
            let body = |first: usize, ((vel, omega), (wraps, pred)): Predictor<'_>| {
                let ((ppos, pquat), (pvel, pomega)) = pred;
                for k in 0..vel.len() {
                    let i = first + k;
                    let (v, w) = balance_velocities(sys, species[i], quat[i], pos[i].y, f, i);
                    (vel[k], omega[k]) = (v, w);
                    ppos[k] = pos[i] + v * dt;
                    pquat[k] = advance_quat(quat[i], &w, dt);
                    (pvel[k], pomega[k]) = (v, w);
                    wraps[k] = sys.boxx.wrap(&mut ppos[k], &mut pvel[k]);
                }
                if measure {
                    list.largest_displacements(ppos, first, &sys.boxx)
                } else {
                    (0.0, 0.0)
                }
            };
            for_chunks(self.backend.executor(), data, (0, n, chunk), &body, &merge_largest)
        };
        upkeep(&mut *self.backend, &self.sys, &self.pred, &mut self.list, Some(top));
        // The predictor's totals are not used.
        evaluate(
            &mut *self.backend,
            &self.sys,
            &self.pred,
            &mut self.list,
            &mut self.pred_forces,
            self.dynamics,
            Totals::Guard,
        );
        // Corrector; the first particle that is not finite.
        let (sys, p, pf, wraps) = (&self.sys, &self.pred, &self.pred_forces, &self.wraps);
        let body = |first: usize, ((pos, quat), (vel, omega)): StateParts<'_>| {
            let mut bad = None;
            for k in 0..vel.len() {
                let i = first + k;
                let unwrap = Vec3::new(wraps[i] as Real * lift, 0.0, 0.0);
                let (v1, w1) = balance_velocities(sys, p.species[i], p.quat[i], p.pos[i].y, pf, i);
                let v1 = v1 + unwrap;
                pos[k] += (vel[k] + v1) * (0.5 * dt);
                quat[k] = trapezoid_quat(quat[k], &omega[k], p.quat[i], &w1, dt);
                (vel[k], omega[k]) = (v1, w1);
                let _ = sys.boxx.wrap(&mut pos[k], &mut vel[k]);
                if bad.is_none() && !finite(&pos[k], &vel[k], &omega[k]) {
                    bad = Some(i);
                }
            }
            bad
        };
        let data = self.state.parts_mut().0;
        let bad = for_chunks(self.backend.executor(), data, (0, n, chunk), &body, &Option::or);
        self.forces_valid = false;
        bad
    }

    /// Runs `steps` steps, calling `observer` with a sample before every step whose index is a
    /// multiple of `every` (and never when `every == 0`).
    pub fn run(
        &mut self,
        steps: u64,
        every: u64,
        mut observer: impl FnMut(&Sample),
    ) -> Result<(), SimError> {
        let mut left = steps;
        while left > 0 {
            let k = match every {
                0 => left,
                _ => {
                    if self.step.is_multiple_of(every) {
                        let s = self.sample();
                        observer(&s);
                    }
                    (every - self.step % every).min(left)
                }
            };
            self.steps(k)?;
            left -= k;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `finite` is false when any of the nine components is NaN or infinite, and true for
    /// finite values up to the largest `f64`.
    #[test]
    fn finite_flags_each_non_finite_component() {
        let big = Vec3::new(Real::MAX, -Real::MAX, 1e-300);
        assert!(finite(&big, &big, &big));
        for bad in [Real::NAN, Real::INFINITY, Real::NEG_INFINITY] {
            for k in 0..9 {
                let mut v = [big; 3];
                v[k / 3][k % 3] = bad;
                assert!(!finite(&v[0], &v[1], &v[2]), "component {k} = {bad}");
            }
        }
    }
}
