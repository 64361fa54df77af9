//! `summary.json`: a run's steady-state means with block-averaged errors and, for `relax`, the
//! relaxation time, as typed structs. The fields are declared in the order of their names so
//! that the file's keys are sorted (as they were when it was written as a JSON map). A number
//! that is not finite is written as `null` and read back as NaN.

use crate::error::IoError;
use serde::{Deserialize, Deserializer, Serialize};
use std::path::Path;

/// File name of a run's summary.
pub const SUMMARY: &str = "summary.json";

fn nan_for_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A mean with its block-averaged standard error (seed eq. 1.15).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Samples per block.
    pub block_size: usize,
    /// Blocks at that size.
    pub blocks: usize,
    /// Standard error of the mean.
    #[serde(deserialize_with = "nan_for_null")]
    pub error: f64,
    /// Mean.
    #[serde(deserialize_with = "nan_for_null")]
    pub mean: f64,
}

/// The nematic order `S2` of the time-averaged order tensor, with its director.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Nematic {
    /// Samples per block of the error.
    pub block_size: usize,
    /// Blocks at that size.
    pub blocks: usize,
    /// Unit eigenvector of the largest eigenvalue.
    pub director: [f64; 3],
    /// Standard error, from the projection of each sample's tensor on the director.
    #[serde(deserialize_with = "nan_for_null")]
    pub error: f64,
    /// Largest eigenvalue.
    #[serde(deserialize_with = "nan_for_null")]
    pub mean: f64,
}

/// A value with an error (no blocks: from a fit or propagated).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantity {
    /// Standard error.
    #[serde(deserialize_with = "nan_for_null")]
    pub error: f64,
    /// The value.
    #[serde(deserialize_with = "nan_for_null")]
    pub mean: f64,
}

/// Steady-state means (all absent with fewer than four steady samples). Units: pressures and
/// stresses `k_e/d^3`, `eta_p` `k_e t0/d^3`, `B_p` `k_e t0^2/d^3`, energy `k_e` per particle.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct SteadyState {
    /// Bagnold coefficient `p / gamma_dot^2`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub B_p: Option<Estimate>,
    /// Nematic order.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub S2: Option<Nematic>,
    /// Elastic energy per particle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy: Option<Estimate>,
    /// Pressure viscosity `p / gamma_dot`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta_p: Option<Estimate>,
    /// Macroscopic friction coefficient `sigma / p` (named `mu` in summaries before it was
    /// renamed, not to be confused with the Perram-Wertheim `mu` of a pair).
    #[serde(skip_serializing_if = "Option::is_none", alias = "mu")]
    pub friction: Option<Estimate>,
    /// Mean `(u . e_x)^2`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub o_flow: Option<Estimate>,
    /// Mean `(u . e_y)^2`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub o_gradient: Option<Estimate>,
    /// Mean `(u . e_z)^2`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub o_vorticity: Option<Estimate>,
    /// Pressure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p: Option<Estimate>,
    /// `<P2(u_i . u_j)>` over contacting pairs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p2_contacts: Option<Estimate>,
    /// Elastic share of the pressure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p_el_over_p: Option<Estimate>,
    /// `-<omega_z> / gamma_dot`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotation_rate: Option<Estimate>,
    /// Shear stress.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<Estimate>,
    /// Contact number `2 N_c / N`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z: Option<Estimate>,
    /// Contact number without rattlers.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z_nr: Option<Estimate>,
}

impl SteadyState {
    /// The estimate named `name` (a key of the file; `S2` without its director).
    pub fn get(&self, name: &str) -> Option<Estimate> {
        match name {
            "B_p" => self.B_p,
            "S2" => self.S2.map(|s| Estimate {
                block_size: s.block_size,
                blocks: s.blocks,
                error: s.error,
                mean: s.mean,
            }),
            "energy" => self.energy,
            "eta_p" => self.eta_p,
            "friction" => self.friction,
            "o_flow" => self.o_flow,
            "o_gradient" => self.o_gradient,
            "o_vorticity" => self.o_vorticity,
            "p" => self.p,
            "p2_contacts" => self.p2_contacts,
            "p_el_over_p" => self.p_el_over_p,
            "rotation_rate" => self.rotation_rate,
            "sigma" => self.sigma,
            "z" => self.z,
            "z_nr" => self.z_nr,
            _ => None,
        }
    }

    /// Sets the estimate named `name` (not `S2`); false for an unknown name.
    pub fn set(&mut self, name: &str, e: Estimate) -> bool {
        let slot = match name {
            "B_p" => &mut self.B_p,
            "energy" => &mut self.energy,
            "eta_p" => &mut self.eta_p,
            "friction" => &mut self.friction,
            "o_flow" => &mut self.o_flow,
            "o_gradient" => &mut self.o_gradient,
            "o_vorticity" => &mut self.o_vorticity,
            "p" => &mut self.p,
            "p2_contacts" => &mut self.p2_contacts,
            "p_el_over_p" => &mut self.p_el_over_p,
            "rotation_rate" => &mut self.rotation_rate,
            "sigma" => &mut self.sigma,
            "z" => &mut self.z,
            "z_nr" => &mut self.z_nr,
            _ => return false,
        };
        *slot = Some(e);
        true
    }
}

/// The relaxation of a `relax` run: a fit of `ln p` against time in a window of `p`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Relaxation {
    /// Decades of `p` the fitted points span.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decades: Option<f64>,
    /// `[p_min, p_max]` of the fit (`k_e/d^3`).
    pub fit_window: [f64; 2],
    /// Why there is no `tau`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Samples in the window.
    pub points: usize,
    /// `R^2` of the line.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_squared: Option<f64>,
    /// Relaxation time `-1 / slope` (`t0`), `null` without a fit.
    pub tau: Option<Quantity>,
    /// `tau_diss = 2 E / (sigma gamma_dot)` of the sheared part (`t0`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau_diss: Option<Quantity>,
}

/// The whole of `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `shear` or `relax`.
    pub protocol: String,
    /// The relaxation (`relax` runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relaxation: Option<Relaxation>,
    /// Steady-state samples averaged.
    pub samples: usize,
    /// Shear rate of the steady state (`1/t0`).
    pub shear_rate: f64,
    /// The means.
    pub steady_state: SteadyState,
    /// Strain skipped before the steady state.
    pub transient_strain: f64,
}

impl Summary {
    /// The file's text: pretty JSON and a newline.
    pub fn to_text(&self) -> String {
        serde_json::to_string_pretty(self).expect("a summary serialises") + "\n"
    }

    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Summary, IoError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| IoError::Read { path: path.to_path_buf(), source })?;
        serde_json::from_str(&text).map_err(|e| {
            IoError::Format(format!(
                "{}: corrupt summary ({e}); delete it and resume the run to rewrite it",
                path.display()
            ))
        })
    }
}
