//! Seeded workloads shared by the criterion benches and `spherojam bench`: the contact kernel
//! on pairs of a dense packing, and sheared steady states of N = 64, 1024, 16384 particles.
//!
//! Bench states (cached under [`cache_dir`], regenerated when missing): a prolate
//! packing (`alpha = 1.3`, `phi = 0.66`) and an oblate one (`alpha = 0.8`, `phi = 0.70`), CD
//! with `k_d = 0.5`, from a seeded random start. Shearing to strain 1 at the production rate
//! `1e-4` would take 2e5 steps (hours at N = 16384), so the states are sheared to strain 1 at
//! `1e-2` and then for 400 steps at `1e-4` to adapt the velocities to the benchmark's rate.

pub mod probe;

use spherojam_backends::BackendKind;
use spherojam_core::ListState;
use spherojam_core::Simulation;
use spherojam_core::Snapshot;
use spherojam_core::State;
use spherojam_core::contact::{ContactOptions, EllipsoidFrame, SpheroidFrame, contact_spheroids};
use spherojam_core::rng::{Xoshiro256pp, uniform_in, unit_quaternion, unit_vector};
use spherojam_core::{DEFAULT_DT, Dynamics};
use spherojam_core::{DEFAULT_SKIN, NeighborList};
use spherojam_core::{Ellipsoid, Vec3};
use spherojam_core::{Mixture, sheared_mixture};
use spherojam_core::{Model, System};
use spherojam_io::checkpoint::{self, Checkpoint};
use std::path::{Path, PathBuf};

/// One pair of the kernel benchmark: separation `r = r_B - r_A` and both bodies in the form
/// of each path.
#[derive(Clone, Copy, Debug)]
pub struct BenchPair {
    /// `r_B - r_A`.
    pub r: Vec3,
    /// Spheroid-path bodies.
    pub sa: SpheroidFrame,
    /// Spheroid-path bodies.
    pub sb: SpheroidFrame,
    /// General-path bodies.
    pub ga: EllipsoidFrame,
    /// General-path bodies.
    pub gb: EllipsoidFrame,
}

/// `n` overlapping pairs typical of a dense packing: `mu` uniform in `[0.9, 1)`, random
/// orientations and directions, the 50:50 bidisperse radii 0.5 and 0.7, aspect ratio `alpha`.
pub fn dense_pairs(alpha: f64, n: usize, seed: u64) -> Vec<BenchPair> {
    let mut rng = Xoshiro256pp::new(seed);
    let small = Ellipsoid::spheroid(0.5, alpha).unwrap();
    let big = Ellipsoid::spheroid(0.7, alpha).unwrap();
    (0..n)
        .map(|i| {
            let (shape_a, shape_b) = match i % 4 {
                0 => (small, small),
                1 => (small, big),
                2 => (big, small),
                _ => (big, big),
            };
            let (qa, qb) = (unit_quaternion(&mut rng), unit_quaternion(&mut rng));
            let sa = SpheroidFrame::new(&shape_a, qa.axis_x());
            let sb = SpheroidFrame::new(&shape_b, qb.axis_x());
            let dir = unit_vector(&mut rng);
            let mu1 = contact_spheroids(&dir, &sa, &sb, 1.0, ContactOptions::default()).unwrap().mu;
            let r = dir * (uniform_in(&mut rng, 0.9, 1.0) / mu1);
            BenchPair {
                r,
                sa,
                sb,
                ga: EllipsoidFrame::new(&shape_a, &qa.to_matrix()),
                gb: EllipsoidFrame::new(&shape_b, &qb.to_matrix()),
            }
        })
        .collect()
}

/// Which packing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// `alpha = 1.3`, `phi = 0.66`.
    Prolate,
    /// `alpha = 0.8`, `phi = 0.70`.
    Oblate,
}

impl Packing {
    /// `(alpha, phi)`.
    pub fn params(self) -> (f64, f64) {
        match self {
            Packing::Prolate => (1.3, 0.66),
            Packing::Oblate => (0.8, 0.70),
        }
    }
    /// Name in ids and file names.
    pub fn name(self) -> &'static str {
        match self {
            Packing::Prolate => "prolate",
            Packing::Oblate => "oblate",
        }
    }
}

/// Steps between samples in the bench states' runs: the default `sample_every` of a run, so
/// the force evaluations of the other steps sum only the overlap guard (as a run's do).
pub const BENCH_SAMPLE_EVERY: u64 = 100;

/// The benchmark shear rate.
pub const BENCH_RATE: f64 = 1e-4;

static CACHE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

/// Caches bench states under `dir` from now on (`spherojam bench --cache DIR`); the first call
/// wins.
pub fn use_cache_dir(dir: PathBuf) {
    let _ = CACHE.set(dir);
}

/// Where bench states are cached: [`use_cache_dir`]'s directory, else `SPHEROJAM_CACHE` if set, else `$XDG_CACHE_HOME/spherojam`,
/// else `$HOME/.cache/spherojam`, else the temporary directory; never the build tree (an
/// installed binary must not write where it was built). Each under `bench-states/`.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = CACHE.get() {
        return d.join("bench-states");
    }
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    let base = var("SPHEROJAM_CACHE")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("spherojam")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("spherojam")))
        .unwrap_or_else(|| std::env::temp_dir().join("spherojam"));
    base.join("bench-states")
}

/// A bench state in the checkpoint codec of `spherojam-io` (the strain as `strain_base`).
fn encode(state: &State, strain: f64) -> Vec<u8> {
    checkpoint::encode(&Checkpoint::of_snapshot(Snapshot {
        state: state.clone(),
        list: ListState { pairs: vec![], ref_pos: vec![], ref_strain: 0.0 },
        step: 0,
        time: 0.0,
        shear_rate: BENCH_RATE,
        strain_base: strain,
        step_base: 0,
        forces: None,
    }))
}

fn decode(data: &[u8], path: &Path) -> Option<(State, f64)> {
    let c = checkpoint::decode(data, path).ok()?;
    Some((c.snap.state, c.snap.strain_base))
}

/// A sheared steady state of `n` particles (cached; generated with the rayon backend when
/// missing) as a ready [`Simulation`] at the benchmark rate with the given backend.
pub fn bench_simulation(
    packing: Packing,
    n: usize,
    backend: BackendKind,
    threads: usize,
) -> Simulation {
    let (alpha, phi) = packing.params();
    let (mut sys, fresh) =
        sheared_mixture(&Mixture::new(n, phi, alpha), Model::default(), BENCH_RATE, 2017)
            .expect("bench system");
    let path = cache_dir().join(format!("{}-{n}.bin", packing.name()));
    let (state, strain) = match std::fs::read(&path).ok().and_then(|d| decode(&d, &path)) {
        Some(s) if s.0.len() == n => s,
        _ => {
            let s = preshear(sys.clone(), fresh);
            let _ = std::fs::create_dir_all(cache_dir());
            let _ = std::fs::write(&path, encode(&s.0, s.1));
            s
        }
    };
    sys.boxx.set_strain(strain);
    let mut sim = Simulation::new(
        sys,
        state,
        NeighborList::new(DEFAULT_SKIN),
        backend.make(threads),
        DEFAULT_DT,
        Dynamics::Inertial,
    )
    .expect("bench simulation");
    // Observables read as often as a run with the default `sample_every` reads them.
    sim.set_sampling(BENCH_SAMPLE_EVERY, u64::MAX);
    let _ = sim.forces();
    sim
}

/// Shears the seeded start at `1e-2` to strain 1, then adapts it to the benchmark rate. The
/// start's velocities are put on the `1e-2` flow first: under Lees-Edwards the mean velocity
/// is set by the start, and a start on the slower flow would keep a uniform drift of about
/// `-1e-2 L_y / 2` through the whole benchmark (it did before this was fixed, and the fast
/// particles made the neighbour list rebuild every 20 steps).
fn preshear(mut sys: System, mut state: State) -> (State, f64) {
    sys.boxx.shear_rate = 1e-2;
    for i in 0..state.len() {
        state.vel[i] = sys.boxx.flow_velocity(state.pos[i].y);
        state.omega[i] = Vec3::new(0.0, 0.0, -0.5 * sys.boxx.shear_rate);
    }
    let mut sim = Simulation::new(
        sys,
        state,
        NeighborList::new(DEFAULT_SKIN),
        BackendKind::Rayon.make(0),
        DEFAULT_DT,
        Dynamics::Inertial,
    )
    .expect("preshear");
    let steps = (1.0 / (1e-2 * DEFAULT_DT)).round() as u64;
    sim.steps(steps).expect("preshear steps");
    sim.stop_shear();
    // Back on the affine flow of the benchmark rate, then let it adapt.
    for i in 0..sim.state.len() {
        sim.state.vel[i].x += BENCH_RATE * sim.state.pos[i].y;
        sim.state.omega[i].z -= 0.5 * BENCH_RATE;
    }
    sim.set_shear_rate(BENCH_RATE);
    sim.steps(400).expect("adapt steps");
    (sim.state.clone(), sim.sys.boxx.strain())
}

/// The overlapping pairs of a simulation's current state, as kernel-benchmark pairs.
pub fn contact_pairs(sim: &Simulation) -> Vec<BenchPair> {
    let st = &sim.state;
    let sp = &sim.sys.species.species;
    sim.list
        .pairs()
        .iter()
        .filter(|e| e.in_contact())
        .map(|e| {
            let (i, j) = (e.i as usize, e.j as usize);
            let (r, _) = sim.sys.boxx.minimum_image(&(st.pos[j] - st.pos[i]));
            let (si, sj) = (&sp[st.species[i] as usize].shape, &sp[st.species[j] as usize].shape);
            BenchPair {
                r,
                sa: SpheroidFrame::new(si, st.quat[i].axis_x()),
                sb: SpheroidFrame::new(sj, st.quat[j].axis_x()),
                ga: EllipsoidFrame::new(si, &st.quat[i].to_matrix()),
                gb: EllipsoidFrame::new(sj, &st.quat[j].to_matrix()),
            }
        })
        .collect()
}
