//! Per-particle output at snapshot times (`--per-particle`, TOML `per_particle = true`): each
//! particle's force, torque and elastic virial, and the contact list, in the snapshot frames
//! (extended XYZ columns `force`, `torque`, `virial`; GSD log chunks) and in `contacts.csv`.
//!
//! `force` and `torque` are those the step from the state uses (pair forces, and the reservoir
//! drag for inertial RD; the CD part of inertial runs at the predicted velocities). `virial`
//! is `W_i` of [`spherojam_core::particle_virials`] (energy units; `sum_i W_i / V` is
//! the elastic pressure tensor), row-major `xx xy xz yx ... zz`. `contacts.csv` has one row per
//! contact: `step, i, j`, the contact point (`point_*`, in `i`'s image), the unit normal from
//! `i` to `j` (`normal_*`), the elastic force on `j` (`force_*`; on `i` minus it), the CD force
//! on `j` at the state's velocities (`force_dis_*`) and the Perram-Wertheim `mu`.

use spherojam_core::Simulation;
use spherojam_core::{ContactRecord, contact_records, particle_virials};
use spherojam_core::{Mat3, Vec3};
use std::fmt::Write as _;

/// File name of the contact table in a run directory.
pub const CONTACTS: &str = "contacts.csv";

/// Header of [`CONTACTS`].
pub const CONTACTS_HEADER: &str = "step,i,j,point_x,point_y,point_z,normal_x,normal_y,normal_z,force_x,force_y,force_z,force_dis_x,force_dis_y,force_dis_z,mu";

/// The per-particle output of one state.
#[derive(Clone, Debug, Default)]
pub struct PerParticle {
    /// Force on each particle.
    pub force: Vec<Vec3>,
    /// Torque on each particle about its centre.
    pub torque: Vec<Vec3>,
    /// Elastic virial of each particle.
    pub virial: Vec<Mat3>,
    /// Contacts, in list order.
    pub contacts: Vec<ContactRecord>,
}

impl PerParticle {
    /// The output of the simulation's current state.
    pub fn of(sim: &mut Simulation) -> Self {
        let (out, _) = sim.forces();
        let (force, torque) = (out.force.clone(), out.torque.clone());
        let contacts = contact_records(&sim.sys, &sim.state, &sim.list);
        let virial = particle_virials(sim.state.len(), &contacts);
        PerParticle { force, torque, virial, contacts }
    }

    /// The rows of [`CONTACTS`] for step `step`.
    pub fn contact_rows(&self, step: u64) -> String {
        let mut s = String::with_capacity(200 * self.contacts.len());
        for c in &self.contacts {
            let _ = write!(s, "{step},{},{}", c.i, c.j);
            for v in [c.point, c.normal, c.force_el, c.force_dis] {
                let _ = write!(s, ",{:e},{:e},{:e}", v.x, v.y, v.z);
            }
            let _ = writeln!(s, ",{:e}", c.mu);
        }
        s
    }
}
