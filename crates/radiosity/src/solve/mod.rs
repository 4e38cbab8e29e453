//! Solvers for B_i = pi Ke_i + rho_i E_i with E_i = sum_j F_ij B_j (per RGB channel):
//!
//! - [`gathering`]: Jacobi and Gauss-Seidel sweeps over the stored form-factor matrix.
//! - [`shooting`]: progressive refinement (Cohen, Chen, Wallace & Greenberg 1988), Southwell
//!   iteration on unshot radiosity; stores no matrix, computes one row per shot.
//! - [`hierarchical`]: hierarchical radiosity with clustering (Hanrahan et al. 1991, Smits et
//!   al. 1994): element trees and links refined by an error oracle; it makes its own patches
//!   (the leaf elements) instead of solving on a given mesh.
//!
//! All return a [`Solution`]: radiosity B and irradiance E per patch (W/m^2), and the power
//! bookkeeping that the report's energy balance uses. Convergence is measured as the residual
//! power (unshot power, or for gathering the power changed by the last sweep) relative to the
//! emitted power.

pub mod gathering;
pub mod hierarchical;
pub mod shooting;

use crate::mesh::PatchMesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Which solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Solver {
    /// Jacobi iteration over the matrix.
    Jacobi,
    /// Gauss-Seidel iteration over the matrix.
    GaussSeidel,
    /// Progressive refinement (shooting), no matrix.
    Shooting,
    /// Hierarchical radiosity with clustering (adaptive elements, links, no matrix).
    Hierarchical,
}

impl Solver {
    /// Whether the solver needs the full form-factor matrix.
    pub fn needs_matrix(self) -> bool {
        matches!(self, Solver::Jacobi | Solver::GaussSeidel)
    }
}

/// A solved scene.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Solution {
    /// Radiosity B per patch, W/m^2 (light leaving, emission included).
    pub radiosity: Vec<DVec3>,
    /// Irradiance E per patch, W/m^2 (light arriving at the front side).
    pub irradiance: Vec<DVec3>,
    /// Sweeps (gathering) or shots (shooting).
    pub iterations: usize,
    /// Final residual relative to the emitted power.
    pub residual: f64,
    /// Power that left the scene, W.
    pub escaped_w: DVec3,
    /// Power absorbed by black back sides, W.
    pub back_absorbed_w: DVec3,
    /// Power not yet distributed (shooting's unshot power), W.
    pub unshot_w: DVec3,
    /// Ambient radiosity added for display (progressive refinement's ambient term), W/m^2.
    pub ambient: DVec3,
}

/// Emitted radiosity pi Ke per patch.
pub fn emitted(mesh: &PatchMesh) -> Vec<DVec3> {
    mesh.patches
        .iter()
        .map(|p| p.emission * std::f64::consts::PI)
        .collect()
}

/// Total emitted power, W.
pub fn emitted_power(mesh: &PatchMesh) -> DVec3 {
    mesh.patches
        .iter()
        .map(|p| p.emission * (std::f64::consts::PI * p.area))
        .sum()
}

/// Power absorbed at the front sides: sum A (1 - rho) E.
pub fn absorbed_front(mesh: &PatchMesh, irradiance: &[DVec3]) -> DVec3 {
    mesh.patches
        .iter()
        .zip(irradiance)
        .map(|(p, e)| (DVec3::ONE - p.rho) * *e * p.area)
        .sum()
}

/// Settings shared by the solvers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveSettings {
    /// Stop when the residual power is below this share of the emitted power.
    pub tolerance: f64,
    /// Upper bound on sweeps (gathering) or shots (shooting, 0 = 50 x patches).
    pub max_iterations: usize,
    /// Add the ambient term to the displayed radiosity (shooting only).
    pub ambient: bool,
}

impl Default for SolveSettings {
    fn default() -> Self {
        SolveSettings {
            tolerance: 1e-4,
            max_iterations: 0,
            ambient: true,
        }
    }
}
