//! Verlet neighbour lists with a skin, built in `O(N)` from a cell grid, correct under
//! Lees-Edwards shear.
//!
//! A pair `(i, j)`, `i < j`, is listed when its minimum-image distance is below
//! `r_c = bound_i + bound_j + skin` (bounding radii). The list stays valid while no listed-out
//! pair can have come within `bound_i + bound_j`. Displacements are measured in the co-moving
//! frame: with `e = strain - strain_build` and `A = 1 + e e_x e_y^T` the affine map of the
//! shear since the build, every position is `r_i = A r_i,build + u_i` modulo the current
//! Lees-Edwards lattice (which `A` maps the build's lattice onto), so a pair's separation is
//! `A s + u_i - u_j` for an image `s` of its build separation. With `d_1 >= d_2` the two largest
//! non-affine displacements `|u|` and `sigma(e) = sqrt(1 + e^2/4) - |e|/2` the smallest singular
//! value of `A`, a listed-out pair (`|s| >= r_c`) stays beyond contact while
//! `d_1 + d_2 + (1 - sigma(e)) r_c,max < skin`; the list is rebuilt otherwise. The affine flow
//! alone thus costs a rebuild only after a strain of about `2 skin / r_c,max`.
//!
//! Rows of cells that wrap across the y boundary are searched around the x-position shifted by
//! the offset, so sheared images are found. Entries keep per-pair state: the last `lambda`
//! (warm start of the contact solve, carried across rebuilds) and the last `mu`.

use crate::contact::lane::{Lane, Vec3L};
use crate::lees_edwards::{BoxError, LeesEdwards};
use crate::math::{Real, Vec3, floor};
use crate::species::SpeciesTable;
use crate::state::State;
use alloc::vec::Vec;

/// One listed pair and its state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairEntry {
    /// First particle (`i < j`).
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Last `lambda` of the contact solve (NaN before the first solve).
    pub lambda: Real,
    /// Last `mu` (infinite when the pair was rejected as separated).
    pub mu: Real,
}

impl PairEntry {
    /// Whether the pair overlapped at the last force evaluation.
    pub fn in_contact(&self) -> bool {
        self.mu < 1.0
    }
}

/// A Verlet list over a cell grid.
#[derive(Clone, Debug)]
pub struct NeighborList {
    /// Skin added to the sum of bounding radii, in length units. Default 0.3.
    pub skin: Real,
    pairs: Vec<PairEntry>,
    ref_pos: Vec<Vec3>,
    ref_strain: Real,
    // Largest cutoff `r_c,max` of the species table the list is used with (infinite until
    // the first build or import, so that an unset value rebuilds).
    cutoff: Real,
    builds: u64,
    // Scratch of the cell grid.
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    cell_of: Vec<u32>,
    cell_fill: Vec<u32>,
    bounds: Vec<Real>,
    scratch: Vec<u32>,
    old: Vec<PairEntry>,
}

/// The persistent part of a list (what a checkpoint must keep for a bit-identical restart:
/// the warm-start `lambda` of each pair changes the last bits of the contact solve).
#[derive(Clone, Debug, PartialEq)]
pub struct ListState {
    /// Listed pairs with their state.
    pub pairs: Vec<PairEntry>,
    /// Positions at the last build.
    pub ref_pos: Vec<Vec3>,
    /// Strain at the last build.
    pub ref_strain: Real,
}

/// Default skin (length units).
pub const DEFAULT_SKIN: Real = 0.3;

impl NeighborList {
    /// An empty list (built on first use) with the given skin.
    pub fn new(skin: Real) -> Self {
        NeighborList {
            skin,
            pairs: Vec::new(),
            ref_pos: Vec::new(),
            ref_strain: 0.0,
            cutoff: Real::INFINITY,
            builds: 0,
            cell_start: Vec::new(),
            cell_items: Vec::new(),
            cell_of: Vec::new(),
            cell_fill: Vec::new(),
            bounds: Vec::new(),
            scratch: Vec::new(),
            old: Vec::new(),
        }
    }

    /// The listed pairs, sorted by `(i, j)`.
    pub fn pairs(&self) -> &[PairEntry] {
        &self.pairs
    }

    /// Mutable access to the per-pair state.
    pub fn pairs_mut(&mut self) -> &mut [PairEntry] {
        &mut self.pairs
    }

    /// The persistent part of the list.
    pub fn export(&self) -> ListState {
        ListState {
            pairs: self.pairs.clone(),
            ref_pos: self.ref_pos.clone(),
            ref_strain: self.ref_strain,
        }
    }

    /// Restores the persistent part exported by [`NeighborList::export`], for the species
    /// `table` the list was built with.
    pub fn import(&mut self, s: ListState, table: &SpeciesTable) {
        self.cutoff = self.max_cutoff(table);
        self.pairs = s.pairs;
        self.ref_pos = s.ref_pos;
        self.ref_strain = s.ref_strain;
        // A new pair set: caches keyed on the build count (backends' incidence lists) expire.
        self.builds += 1;
    }

    /// Number of builds so far.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// Largest cutoff of any species pair.
    pub fn max_cutoff(&self, table: &SpeciesTable) -> Real {
        2.0 * table.max_bounding_radius() + self.skin
    }

    /// Checks that the box admits this list (unique minimum images within the cutoff).
    pub fn check_box(&self, table: &SpeciesTable, boxx: &LeesEdwards) -> Result<(), BoxError> {
        boxx.check_cutoff(self.max_cutoff(table), table.max_bounding_radius())
    }

    /// Whether the list must be rebuilt for `state` (see the module doc for the criterion).
    pub fn needs_rebuild(&self, state: &State, boxx: &LeesEdwards) -> bool {
        self.ref_pos.len() != state.len()
            || self.exceeds_skin(self.largest_displacements(&state.pos, 0, boxx), boxx)
    }

    /// The two largest squared non-affine displacements `|u|^2` (module doc) since the last
    /// build among the particles `first..first + pos.len()`, at positions `pos` (which must be
    /// within the list's particle count); merge those of several ranges with [`merge_largest`]
    /// (the result does not depend on the split).
    pub fn largest_displacements(
        &self,
        pos: &[Vec3],
        first: usize,
        boxx: &LeesEdwards,
    ) -> (Real, Real) {
        let e = boxx.strain() - self.ref_strain;
        // `merge_largest(top, (d, 0))` per particle, in the cheaper form of a scan (NaN
        // compares false and is skipped, as there).
        let (mut d1, mut d2) = (0.0, 0.0);
        let mut scan = |d: Real| {
            if d > d1 {
                d2 = d1;
                d1 = d;
            } else if d > d2 {
                d2 = d;
            }
        };
        let u = |p: &Vec3, r: &Vec3| {
            let mut u = p - r;
            u.x -= e * r.y;
            u
        };
        // The minimum images in lanes (the bits of the scalar one), the rest one at a time.
        type L = crate::integrate::IntegratorLane;
        let refs = &self.ref_pos[first..first + pos.len()];
        let (p4, r4) = (pos.chunks_exact(L::LANES), refs.chunks_exact(L::LANES));
        let (pt, rt) = (p4.remainder(), r4.remainder());
        for (p, r) in p4.zip(r4) {
            let d = Vec3L::<L>::from_fn(|m| u(&p[m], &r[m]));
            let d = boxx.minimum_image_lanes(&d).0.norm_squared();
            (0..L::LANES).for_each(|m| scan(d.extract(m)));
        }
        for (p, r) in pt.iter().zip(rt) {
            scan(boxx.minimum_image(&u(p, r)).0.norm_squared());
        }
        (d1, d2)
    }

    /// The rebuild criterion of the module doc from the two largest squared non-affine
    /// displacements of all particles.
    pub fn exceeds_skin(&self, (d1, d2): (Real, Real), boxx: &LeesEdwards) -> bool {
        let e = (boxx.strain() - self.ref_strain).abs();
        // `1 - sigma(e) = e/2 - (sqrt(1 + e^2/4) - 1)`, written without cancellation.
        let h = 0.25 * e * e;
        let shrink = 0.5 * e - h / (crate::math::sqrt(1.0 + h) + 1.0);
        crate::math::sqrt(d1) + crate::math::sqrt(d2) + shrink * self.cutoff >= self.skin
    }

    /// Particles the list was built for (0 before the first build).
    pub fn particles(&self) -> usize {
        self.ref_pos.len()
    }

    /// Rebuilds if needed; returns whether it did.
    pub fn update(&mut self, state: &State, table: &SpeciesTable, boxx: &LeesEdwards) -> bool {
        if self.needs_rebuild(state, boxx) {
            self.build(state, table, boxx);
            true
        } else {
            false
        }
    }

    /// Builds the list from scratch in `O(N)`, carrying the `lambda` of pairs already listed.
    pub fn build(&mut self, state: &State, table: &SpeciesTable, boxx: &LeesEdwards) {
        let grid = self.grid(state, table, boxx);
        let mut pairs = self.spare();
        let mut scratch = core::mem::take(&mut self.scratch);
        for i in 0..state.len() {
            grid.partners(i, state, boxx, &mut scratch, &mut pairs);
        }
        self.scratch = scratch;
        self.recycle(grid);
        self.finish(pairs, state, boxx);
    }

    /// First phase of a build: sorts the particles into a cell grid. The pairs of each
    /// particle can then be found independently ([`CellGrid::partners`], for parallel
    /// builds); [`NeighborList::finish`] installs them.
    pub fn grid(&mut self, state: &State, table: &SpeciesTable, boxx: &LeesEdwards) -> CellGrid {
        let n = state.len();
        let l = boxx.lengths();
        let rc_max = self.max_cutoff(table);
        self.cutoff = rc_max;
        let mut bounds = core::mem::take(&mut self.bounds);
        bounds.clear();
        bounds.extend(table.species.iter().map(|s| s.shape.bounding_radius()));
        // Cells at least rc_max wide; fewer than 3 along an axis means one cell along it.
        let mut dims: [usize; 3] = core::array::from_fn(|k| {
            let m = floor(l[k] / rc_max) as usize;
            if m >= 3 { m } else { 1 }
        });
        // With a single row along y the sheared images sit at any x: search all columns.
        if dims[1] == 1 {
            dims[0] = 1;
        }
        let width = Vec3::new(l.x / dims[0] as Real, l.y / dims[1] as Real, l.z / dims[2] as Real);
        let mut grid = CellGrid {
            dims,
            width,
            cell_start: core::mem::take(&mut self.cell_start),
            cell_items: core::mem::take(&mut self.cell_items),
            bounds,
            skin: self.skin,
            offset: boxx.offset(),
        };
        let n_cells = dims[0] * dims[1] * dims[2];
        // Counting sort of particles into cells (stable: increasing index within a cell).
        self.cell_of.clear();
        grid.cell_start.clear();
        grid.cell_start.resize(n_cells + 1, 0);
        for p in &state.pos {
            let c = grid.cell_index([grid.coord(p.x, 0), grid.coord(p.y, 1), grid.coord(p.z, 2)])
                as u32;
            self.cell_of.push(c);
            grid.cell_start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            grid.cell_start[c + 1] += grid.cell_start[c];
        }
        grid.cell_items.clear();
        grid.cell_items.resize(n, 0);
        let fill = &mut self.cell_fill;
        fill.clear();
        fill.extend_from_slice(&grid.cell_start);
        for (i, &c) in self.cell_of.iter().enumerate() {
            grid.cell_items[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        grid
    }

    /// Last phase of a build: installs `pairs` (sorted by `(i, j)`), carries per-pair state
    /// over from the previous list, and records the reference positions and strain.
    pub fn finish(&mut self, mut pairs: Vec<PairEntry>, state: &State, boxx: &LeesEdwards) {
        let mut k = 0;
        for e in pairs.iter_mut() {
            while k < self.pairs.len() && (self.pairs[k].i, self.pairs[k].j) < (e.i, e.j) {
                k += 1;
            }
            if k < self.pairs.len() && (self.pairs[k].i, self.pairs[k].j) == (e.i, e.j) {
                e.lambda = self.pairs[k].lambda;
                e.mu = self.pairs[k].mu;
            }
        }
        self.old = core::mem::replace(&mut self.pairs, pairs);
        self.ref_pos.clear();
        self.ref_pos.extend_from_slice(&state.pos);
        self.ref_strain = boxx.strain();
        self.builds += 1;
    }

    /// The buffer of the pairs that the last build replaced, emptied: a build collects its
    /// pairs into it for [`NeighborList::finish`], so that builds do not allocate.
    pub fn spare(&mut self) -> Vec<PairEntry> {
        let mut pairs = core::mem::take(&mut self.old);
        pairs.clear();
        pairs
    }

    /// Returns a grid's buffers for reuse by the next build.
    pub fn recycle(&mut self, grid: CellGrid) {
        self.cell_start = grid.cell_start;
        self.cell_items = grid.cell_items;
        self.bounds = grid.bounds;
    }
}

/// The two largest of two pairs `(largest, second)` of squared displacements (NaN never
/// counts as larger). Commutative and associative, so a parallel reduction gives the serial
/// scan's result for any split.
#[inline]
pub fn merge_largest((a1, a2): (Real, Real), (b1, b2): (Real, Real)) -> (Real, Real) {
    let ge = |x: Real, y: Real| x >= y || y.is_nan();
    let first = if ge(a1, b1) { a1 } else { b1 };
    let second = if ge(a1, b1) {
        if ge(a2, b1) { a2 } else { b1 }
    } else if ge(a1, b2) {
        a1
    } else {
        b2
    };
    (first, second)
}

/// Particles sorted into cells, for finding each particle's partners.
#[derive(Clone, Debug)]
pub struct CellGrid {
    dims: [usize; 3],
    width: Vec3,
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    bounds: Vec<Real>,
    skin: Real,
    offset: Real,
}

impl CellGrid {
    #[inline]
    fn cell_index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    #[inline]
    fn coord(&self, x: Real, k: usize) -> usize {
        let c = floor(x / self.width[k]) as isize;
        c.rem_euclid(self.dims[k] as isize) as usize
    }

    /// Appends to `out` the pairs `(i, j)`, `j > i`, within the cutoff, in increasing `j`.
    pub fn partners(
        &self,
        i: usize,
        state: &State,
        boxx: &LeesEdwards,
        scratch: &mut Vec<u32>,
        out: &mut Vec<PairEntry>,
    ) {
        let dims = self.dims;
        let span = |k: usize| -> &[isize] { if dims[k] >= 3 { &[-1, 0, 1] } else { &[0] } };
        let p = state.pos[i];
        let bi = self.bounds[state.species[i] as usize];
        let (cy, cz) = (self.coord(p.y, 1) as isize, self.coord(p.z, 2) as isize);
        scratch.clear();
        for &dy in span(1) {
            let row = cy + dy;
            // A row across the top (bottom) boundary holds images shifted by +offset
            // (-offset): search around x - offset (x + offset).
            let xs = if row >= dims[1] as isize {
                p.x - self.offset
            } else if row < 0 {
                p.x + self.offset
            } else {
                p.x
            };
            let cx = floor(xs / self.width.x) as isize;
            let row = row.rem_euclid(dims[1] as isize) as usize;
            for &dz in span(2) {
                let layer = (cz + dz).rem_euclid(dims[2] as isize) as usize;
                for &dx in span(0) {
                    let col = if dims[0] == 1 {
                        0
                    } else {
                        (cx + dx).rem_euclid(dims[0] as isize) as usize
                    };
                    let c = self.cell_index([col, row, layer]);
                    let items = &self.cell_items
                        [self.cell_start[c] as usize..self.cell_start[c + 1] as usize];
                    scratch.extend(items.iter().copied().filter(|&j| j as usize > i));
                }
            }
        }
        scratch.sort_unstable();
        scratch.dedup();
        for &j in scratch.iter() {
            let (d, _) = boxx.minimum_image(&(state.pos[j as usize] - p));
            let rc = bi + self.bounds[state.species[j as usize] as usize] + self.skin;
            if d.norm_squared() < rc * rc {
                out.push(PairEntry { i: i as u32, j, lambda: Real::NAN, mu: Real::INFINITY });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{NeighborList, merge_largest};
    use crate::lees_edwards::LeesEdwards;
    use crate::math::{Real, Vec3};
    use crate::state::State;

    /// Contract of [`merge_largest`] and [`NeighborList::largest_displacements`]: the two
    /// largest squared displacements of any split into two ranges, merged in either order,
    /// are those of the whole scan and of the fold of `merge_largest` over single values
    /// (NaN ignored, ties kept), so a parallel reduction answers as the serial check.
    #[test]
    fn largest_displacements_do_not_depend_on_the_split() {
        // Dyadic displacements along x (exact squares), with NaN and a tie.
        let x: [Real; 9] = [0.5, 1.25, Real::NAN, 1.25, 0.0, 1.5, 0.75, Real::NAN, 0.25];
        let n = x.len();
        let state = State {
            pos: x.iter().map(|&x| Vec3::new(x, 0.0, 0.0)).collect(),
            vel: alloc::vec![Vec3::zeros(); n],
            quat: alloc::vec![crate::Quat::IDENTITY; n],
            omega: alloc::vec![Vec3::zeros(); n],
            species: alloc::vec![0; n],
        };
        let mut list = NeighborList::new(0.3);
        list.ref_pos = alloc::vec![Vec3::zeros(); n];
        let boxx = LeesEdwards::new(Vec3::new(100.0, 100.0, 100.0), 0.0).unwrap();
        let expected = (2.25, 1.5625);
        let fold = x.iter().fold((0.0, 0.0), |t, &x| merge_largest(t, (x * x, 0.0)));
        assert_eq!(fold, expected);
        assert_eq!(list.largest_displacements(&state.pos, 0, &boxx), expected);
        for cut in 0..=n {
            let a = list.largest_displacements(&state.pos[..cut], 0, &boxx);
            let b = list.largest_displacements(&state.pos[cut..], cut, &boxx);
            assert_eq!(merge_largest(a, b), expected, "cut {cut}");
            assert_eq!(merge_largest(b, a), expected, "cut {cut}");
        }
        assert_eq!(merge_largest((0.5, 0.5), (Real::NAN, 0.0)), (0.5, 0.5));
    }

    /// The scan in lanes gives the bits of the scalar minimum image and norm: on a sheared box,
    /// displacements beyond half the box, a length that is not a multiple of the lanes.
    #[test]
    fn largest_displacements_in_lanes_are_the_scalar_bits() {
        use crate::rng::{Xoshiro256pp, uniform_in};
        let mut boxx = LeesEdwards::new(Vec3::new(7.3, 9.1, 8.7), 1e-3).unwrap();
        boxx.set_strain(0.37);
        let mut rng = Xoshiro256pp::new(3);
        let n = 4 * 5 + 3;
        let mut point = |lo: Real, hi: Real| Vec3::from_fn(|_, _| uniform_in(&mut rng, lo, hi));
        let mut list = NeighborList::new(0.3);
        list.ref_pos = (0..n).map(|_| point(0.0, 9.0)).collect();
        list.ref_strain = 0.11;
        let pos: alloc::vec::Vec<Vec3> = (0..n).map(|_| point(-3.0, 12.0)).collect();
        let e = boxx.strain() - list.ref_strain;
        let mut d: alloc::vec::Vec<Real> = (0..n)
            .map(|k| {
                let (p, r) = (pos[k], list.ref_pos[k]);
                let mut u = p - r;
                u.x -= e * r.y;
                boxx.minimum_image(&u).0.norm_squared()
            })
            .collect();
        d.sort_by(|a, b| b.total_cmp(a));
        let got = list.largest_displacements(&pos, 0, &boxx);
        assert_eq!((got.0.to_bits(), got.1.to_bits()), (d[0].to_bits(), d[1].to_bits()));
    }

    /// Contract of the co-moving rebuild criterion (module doc): whenever a sheared and
    /// jittered configuration does not call for a rebuild, every pair within `bound_i +
    /// bound_j` (minimum image, brute force) is listed; and the affine flow alone calls for a
    /// rebuild only past the strain where `(1 - sigma(e)) r_c,max` reaches the skin.
    #[test]
    fn co_moving_criterion_never_misses_a_pair() {
        use crate::rng::{Xoshiro256pp, uniform_in, unit_vector};
        use crate::shape::Ellipsoid;
        use crate::species::{Species, SpeciesTable};
        let small = Ellipsoid::spheroid(0.5, 1.3).unwrap();
        let big = Ellipsoid::spheroid(0.7, 1.3).unwrap();
        let table =
            SpeciesTable { species: alloc::vec![Species::new(small, 1.0), Species::new(big, 2.7)] };
        let bound = |s: u16| table.species[s as usize].shape.bounding_radius();
        let mut boxx = LeesEdwards::new(Vec3::new(9.0, 8.0, 7.0), 0.0).unwrap();
        let species: alloc::vec::Vec<u16> = (0..400).map(|i| (i % 2) as u16).collect();
        let state0 = crate::setup::random_state(species, &boxx, 11);
        let mut list = NeighborList::new(0.3);
        list.build(&state0, &table, &boxx);
        let rc = list.max_cutoff(&table);
        let mut rng = Xoshiro256pp::new(5);
        let (mut kept, mut checked) = (0, 0);
        for trial in 0..150 {
            let e = uniform_in(&mut rng, -0.5, 0.5);
            let jitter = uniform_in(&mut rng, 0.0, 0.15);
            boxx.set_strain(e);
            let mut state = state0.clone();
            for (p, v) in state.pos.iter_mut().zip(state.vel.iter_mut()) {
                *p += Vec3::new(e * p.y, 0.0, 0.0) + unit_vector(&mut rng) * jitter;
                boxx.wrap(p, v);
            }
            if list.needs_rebuild(&state, &boxx) {
                continue;
            }
            kept += 1;
            let listed: alloc::collections::BTreeSet<(u32, u32)> =
                list.pairs().iter().map(|e| (e.i, e.j)).collect();
            for i in 0..state.len() {
                for j in i + 1..state.len() {
                    let d = boxx.minimum_image(&(state.pos[j] - state.pos[i])).0.norm();
                    if d < bound(state.species[i]) + bound(state.species[j]) {
                        checked += 1;
                        assert!(
                            listed.contains(&(i as u32, j as u32)),
                            "trial {trial}: ({i}, {j})"
                        );
                    }
                }
            }
        }
        assert!(kept > 20 && checked > 1000, "vacuous: {kept} kept, {checked} checked");
        // Pure affine flow: (1 - sigma(e)) r_c = skin at e* with e*/2 a little above skin / r_c.
        let affine = |e: Real| {
            let mut b = boxx;
            b.set_strain(e);
            let mut state = state0.clone();
            for (p, v) in state.pos.iter_mut().zip(state.vel.iter_mut()) {
                p.x += e * p.y;
                b.wrap(p, v);
            }
            list.needs_rebuild(&state, &b)
        };
        let e_star = 2.0 * 0.3 / rc;
        assert!(!affine(0.99 * e_star) && !affine(-0.99 * e_star));
        assert!(affine(1.2 * e_star) && affine(-1.2 * e_star));
    }
}
