//! The JSON report: a public contract, documented in the README. Fields are only ever added,
//! never renamed or removed; `format_version` changes if that promise is ever broken (version
//! 2: `settings` is grouped by role, `mesh`, `form_factors`, `solver` with its `method` tag and
//! own settings, `render`, `output`, as [`Settings`] is; version 3: probes are measured by
//! final gather, with their estimated error, and may be free-standing, when `radiosity` is
//! null; `units` and `grids` are new).

use super::write_atomic;
use crate::error::Result;
use crate::render::Display;
use crate::scene::Camera;
use crate::settings::Settings;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The version of the report format written by this library.
pub const FORMAT_VERSION: u32 = 3;

/// Wall-clock time per stage, seconds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Timings {
    /// Reading and validating the scene.
    pub load: f64,
    /// Subdivision and BVH build.
    pub mesh: f64,
    /// Form-factor matrix (0 for shooting, which computes rows while solving).
    pub form_factors: f64,
    /// Solver.
    pub solve: f64,
    /// Image and probes.
    pub render: f64,
}

/// Power balance, W per channel: emitted = absorbed + escaped + unshot.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Energy {
    /// sum A pi Ke.
    pub emitted_w: [f64; 3],
    /// Absorbed at front sides (sum A (1 - rho) E) and by black back sides.
    pub absorbed_w: [f64; 3],
    /// Left the scene through openings.
    pub escaped_w: [f64; 3],
    /// Not yet distributed when the solver stopped (shooting).
    pub unshot_w: [f64; 3],
}

/// Solver statistics.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SolverReport {
    /// Sweeps or shots.
    pub iterations: usize,
    /// Final residual relative to the emitted power.
    pub residual: f64,
    /// Ambient radiosity added for display (W/m^2).
    pub ambient: [f64; 3],
}

/// One named group.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GroupReport {
    /// OBJ object/group name.
    pub name: String,
    /// Its (main) material.
    pub material: String,
    /// Front area.
    pub area_m2: f64,
    /// Area-weighted mean radiosity B, W/m^2.
    pub radiosity: [f64; 3],
    /// Area-weighted mean irradiance E, W/m^2.
    pub irradiance: [f64; 3],
    /// Mean irradiance over the group's front surfaces measured by final gather at
    /// area-stratified points (`measure.group_points`; right for small receivers, which the
    /// element averages above are not), W/m^2 per channel.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_irradiance: Option<[f64; 3]>,
    /// Its CIE Y value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_irradiance_y: Option<f64>,
    /// Estimated standard error (1 sigma) of `measured_irradiance_y`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_error_y: Option<f64>,
}

/// One probe, measured by final gather (`render::meter`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProbeReport {
    /// Name.
    pub name: String,
    /// Point.
    pub p: [f64; 3],
    /// Normal.
    pub n: [f64; 3],
    /// Irradiance E, W/m^2 (lux with photometric emission), per channel.
    pub irradiance: [f64; 3],
    /// Its CIE Y value (0.2126 R + 0.7152 G + 0.0722 B): illuminance in lux with photometric
    /// emission.
    pub irradiance_y: f64,
    /// Estimated standard error (1 sigma) of `irradiance_y` (sampling only; the solution's
    /// discretization error in the indirect part is not included).
    pub error_y: f64,
    /// Direct part of `irradiance` (from the emitters).
    pub direct: [f64; 3],
    /// Indirect part (gathered from the solution).
    pub indirect: [f64; 3],
    /// True when the point lies on a front-facing surface (false: a free-standing meter).
    pub surface: bool,
    /// Radiosity B = pi Ke + rho E leaving the surface (surface probes only), W/m^2.
    pub radiosity: Option<[f64; 3]>,
    /// CIE Y of B / pi: luminance in cd/m^2 with photometric emission (surface probes only).
    pub luminance: Option<f64>,
    /// The smooth solution's irradiance at the point (what the smooth display and the .glb
    /// show; surface probes only), for comparison.
    pub solution_irradiance: Option<[f64; 3]>,
    /// Gather rays cast for it.
    pub gather_rays: u32,
    /// Shadow rays cast for it.
    pub shadow_rays: u64,
}

/// Statistics of a calculation grid (scalar values: CIE Y of the irradiance).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridReport {
    /// Name.
    pub name: String,
    /// Points measured.
    pub points: usize,
    /// Cell size.
    pub spacing: f64,
    /// Mean.
    pub e_avg: f64,
    /// Minimum.
    pub e_min: f64,
    /// Maximum.
    pub e_max: f64,
    /// Uniformity U0 = E_min / E_avg.
    pub u0: f64,
    /// Largest estimated relative standard error of a point.
    pub max_relative_error: f64,
}

/// A further view rendered from the same solution.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ExtraView {
    /// Its camera.
    pub camera: Camera,
    /// Time to render it from the solved scene, seconds (no re-solve).
    pub render_s: f64,
}

/// The report.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Version of this format.
    pub format_version: u32,
    /// Scene name.
    pub scene: String,
    /// Number of patches.
    pub patches: usize,
    /// The settings of the run.
    pub settings: Settings,
    /// Stage timings.
    pub timings_s: Timings,
    /// Power balance.
    pub energy: Energy,
    /// Solver statistics.
    pub solver: SolverReport,
    /// Display mode of the image.
    pub display: Display,
    /// Exposure scale of the PNG and the glTF COLOR_0.
    pub exposure_scale: f64,
    /// Camera of the image.
    pub camera: Camera,
    /// Per-group means.
    pub groups: Vec<GroupReport>,
    /// Units of the values: "W/m^2" (irradiance and radiosity; radiance W/(sr m^2)), or
    /// "lux" with photometric emission (luminance cd/m^2).
    pub units: String,
    /// Probe values.
    pub probes: Vec<ProbeReport>,
    /// Calculation grids' statistics (their values are in NAME-grid-GRID.csv and .json).
    #[serde(default)]
    pub grids: Vec<GridReport>,
    /// Warnings raised during the run.
    pub warnings: Vec<String>,
    /// Further views of the same solution (`--extra-camera`).
    #[serde(default)]
    pub extra_views: Vec<ExtraView>,
    /// Hierarchical solver statistics (elements, links, shadow rays, memory).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hierarchy: Option<crate::solve::hierarchical::HierarchyStats>,
    /// The first image's irradiance cache (records, gather rays, seconds), when it had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub irradiance_cache: Option<crate::render::CacheStats>,
}

/// Writes the report as pretty JSON.
pub fn write_report(path: &Path, report: &Report) -> Result<()> {
    let text = serde_json::to_string_pretty(report).expect("the report is plain data");
    write_atomic(path, text.as_bytes())
}
