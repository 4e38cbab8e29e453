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

pub mod first_shot;
pub mod gathering;
pub mod hierarchical;
pub mod shooting;

use crate::mesh::PatchMesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Which solver, with its own settings: one `match` in the pipeline dispatches on it.
///
/// Serialized with a `method` tag, e.g. `{"method": "gauss-seidel", "tolerance": 1e-4,
/// "max_sweeps": 0}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "kebab-case")]
pub enum Solver {
    /// Jacobi iteration over the matrix.
    Jacobi(Iterative),
    /// Gauss-Seidel iteration over the matrix.
    GaussSeidel(Iterative),
    /// Progressive refinement (shooting), no matrix.
    Shooting(Shooting),
    /// Hierarchical radiosity with clustering (adaptive elements, links, no matrix).
    Hierarchical(hierarchical::HierarchySettings),
}

impl Default for Solver {
    /// Hierarchical radiosity with its default settings (what the CLI runs with no flags).
    fn default() -> Self {
        Solver::Hierarchical(hierarchical::HierarchySettings::default())
    }
}

impl Solver {
    /// Gauss-Seidel with the default [`Iterative`] settings.
    pub const GAUSS_SEIDEL: Solver = Solver::GaussSeidel(Iterative::DEFAULT);
    /// Jacobi with the default [`Iterative`] settings.
    pub const JACOBI: Solver = Solver::Jacobi(Iterative::DEFAULT);
    /// Shooting with the default [`Shooting`] settings.
    pub const SHOOTING: Solver = Solver::Shooting(Shooting::DEFAULT);

    /// Whether the solver needs the full form-factor matrix.
    pub fn needs_matrix(&self) -> bool {
        matches!(self, Solver::Jacobi(_) | Solver::GaussSeidel(_))
    }

    /// The solver's name as the report and the CLI spell it.
    pub fn name(&self) -> &'static str {
        match self {
            Solver::Jacobi(_) => "jacobi",
            Solver::GaussSeidel(_) => "gauss-seidel",
            Solver::Shooting(_) => "shooting",
            Solver::Hierarchical(_) => "hierarchical",
        }
    }

    /// The residual below which the solver stops (the share of the emitted power changed by
    /// the last sweep, or still unshot): a solution above it did not converge.
    pub fn stopping_tolerance(&self) -> f64 {
        match self {
            Solver::Jacobi(s) | Solver::GaussSeidel(s) => s.tolerance,
            Solver::Shooting(s) => s.tolerance,
            Solver::Hierarchical(h) => h.solve_tolerance,
        }
    }
}

/// Settings of the matrix solvers (Jacobi, Gauss-Seidel).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Iterative {
    /// Stop when the power changed by a sweep is below this share of the emitted power.
    pub tolerance: f64,
    /// Upper bound on sweeps (0 = 1000).
    pub max_sweeps: usize,
}

impl Iterative {
    /// Tolerance 1e-4, at most 1000 sweeps.
    pub const DEFAULT: Iterative = Iterative {
        tolerance: 1e-4,
        max_sweeps: 0,
    };
}

impl Default for Iterative {
    fn default() -> Self {
        Iterative::DEFAULT
    }
}

/// Settings of progressive refinement.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Shooting {
    /// Stop when the unshot power is below this share of the emitted power.
    pub tolerance: f64,
    /// Upper bound on shots (0 = 50 x patches).
    pub max_shots: usize,
    /// Add the ambient term to the displayed radiosity.
    pub ambient: bool,
}

impl Shooting {
    /// Tolerance 1e-4, at most 50 shots per patch, ambient term on.
    pub const DEFAULT: Shooting = Shooting {
        tolerance: 1e-4,
        max_shots: 0,
        ambient: true,
    };
}

impl Default for Shooting {
    fn default() -> Self {
        Shooting::DEFAULT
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

/// The source term per patch: pi Ke, plus rho times the luminaires' first shot
/// (`PatchMesh::direct`) where there is one.
pub fn source(mesh: &PatchMesh) -> Vec<DVec3> {
    let mut s = emitted(mesh);
    for ((s, p), d) in s.iter_mut().zip(&mesh.patches).zip(&mesh.direct) {
        *s += p.rho * *d;
    }
    s
}

/// Power of the source term, W: what the solvers' residuals are relative to (the emitted
/// power, plus the reflected part of the luminaires' first shot).
pub fn source_power(mesh: &PatchMesh) -> DVec3 {
    if mesh.direct.is_empty() {
        return emitted_power(mesh);
    }
    source(mesh)
        .iter()
        .zip(&mesh.patches)
        .map(|(s, p)| *s * p.area)
        .sum()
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
