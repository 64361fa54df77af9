//! Helpers of the cross-crate test suites: the reference contact cases of `tests/data/`, a few
//! geometry generators and the default serial simulation.

use serde_json::Value;
use spherojam_core::State;
use spherojam_core::{DEFAULT_DT, Dynamics};
use spherojam_core::{DEFAULT_SKIN, NeighborList};
use spherojam_core::{Ellipsoid, Quat, Vec3};
use spherojam_core::{SerialBackend, System};
use spherojam_core::{SimError, Simulation};
use std::path::PathBuf;

/// The simulation most suites start from: `sys` and `state` on the serial backend, with a list
/// of the default skin, `DEFAULT_DT` and inertial dynamics.
pub fn serial_simulation(sys: System, state: State) -> Result<Simulation, SimError> {
    Simulation::new(
        sys,
        state,
        NeighborList::new(DEFAULT_SKIN),
        Box::new(SerialBackend::new()),
        DEFAULT_DT,
        Dynamics::Inertial,
    )
}

/// The reference data of the test suites, `tests/data/` of this repository.
pub fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data")
}

/// One body of a reference case.
#[derive(Clone, Copy, Debug)]
pub struct RefBody {
    /// Centre.
    pub r: Vec3,
    /// Orientation.
    pub q: Quat,
    /// Listed symmetry axis `u` (must equal `R(q) e_x`).
    pub u: Vec3,
    /// Shape.
    pub shape: Ellipsoid,
}

/// Expected values of a reference case (float64 rounding of the 50-digit values).
#[derive(Clone, Debug)]
pub struct RefExpected {
    /// Whether `mu < 1`.
    pub overlap: bool,
    /// Rescaling factor.
    pub mu: f64,
    /// Maximiser.
    pub lambda: f64,
    /// Contact point.
    pub r_c: Vec3,
    /// Energy.
    pub v: f64,
    /// Force on A.
    pub f_a: Vec3,
    /// Torque on A.
    pub tau_a: Vec3,
    /// Force on B.
    pub f_b: Vec3,
    /// Torque on B.
    pub tau_b: Vec3,
}

/// A reference case.
#[derive(Clone, Debug)]
pub struct RefCase {
    /// Case id.
    pub id: String,
    /// Tags.
    pub tags: Vec<String>,
    /// Stiffness.
    pub k_e: f64,
    /// Body A.
    pub a: RefBody,
    /// Body B.
    pub b: RefBody,
    /// Expected values.
    pub expected: RefExpected,
}

fn v3(v: &Value) -> Vec3 {
    let a = v.as_array().expect("3-vector");
    Vec3::new(a[0].as_f64().unwrap(), a[1].as_f64().unwrap(), a[2].as_f64().unwrap())
}

fn body(v: &Value) -> RefBody {
    let q = v["q"].as_array().unwrap();
    let q = Quat::from_array([0, 1, 2, 3].map(|i| q[i].as_f64().unwrap()));
    let (a, b) = (v["a"].as_f64().unwrap(), v["b"].as_f64().unwrap());
    RefBody {
        r: v3(&v["r"]),
        q,
        u: v3(&v["u"]),
        shape: Ellipsoid::from_semi_axes(a, b, b).unwrap(),
    }
}

/// Loads `tests/data/public_cases.json`.
pub fn public_cases() -> Vec<RefCase> {
    let path = data_dir().join("public_cases.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let doc: Value = serde_json::from_str(&text).unwrap();
    doc["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let e = &c["expected"];
            RefCase {
                id: c["id"].as_str().unwrap().to_string(),
                tags: c["tags"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|t| t.as_str().unwrap().into())
                    .collect(),
                k_e: c["k_e"].as_f64().unwrap(),
                a: body(&c["A"]),
                b: body(&c["B"]),
                expected: RefExpected {
                    overlap: e["overlap"].as_bool().unwrap(),
                    mu: e["mu"].as_f64().unwrap(),
                    lambda: e["lambda"].as_f64().unwrap(),
                    r_c: v3(&e["r_C"]),
                    v: e["V"].as_f64().unwrap(),
                    f_a: v3(&e["f_A"]),
                    tau_a: v3(&e["tau_A"]),
                    f_b: v3(&e["f_B"]),
                    tau_b: v3(&e["tau_B"]),
                },
            }
        })
        .collect()
}
