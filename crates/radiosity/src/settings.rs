//! One settings struct for a whole run, validated once by [`Settings::validate`]; the CLI
//! builds it from its arguments, the report echoes it.

use crate::error::{Error, Result};
use crate::formfactor::Method;
use crate::render::{tonemap::Curve, Display};
use crate::scene::Camera;
use crate::solve::{SolveSettings, Solver};
use serde::{Deserialize, Serialize};

/// A probe request: a named surface point and its front normal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// Name reported back.
    pub name: String,
    /// Point on a surface.
    pub p: [f64; 3],
    /// Front normal of that surface.
    pub n: [f64; 3],
}

/// Everything that controls a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Patch budget (used when `patch_size` is None; default 1000).
    pub patches: Option<usize>,
    /// Largest patch edge in scene units (wins over `patches`).
    pub patch_size: Option<f64>,
    /// Form-factor technique.
    pub form_factors: Method,
    /// Solver.
    pub solver: Solver,
    /// Solver settings.
    pub solve: SolveSettings,
    /// Display mode of the image.
    pub display: Display,
    /// Samples per pixel.
    pub spp: u32,
    /// Light samples and gather rays per camera sample (gather display).
    pub sampling: crate::render::gather::Sampling,
    /// Image width override.
    pub width: Option<u32>,
    /// Image height override.
    pub height: Option<u32>,
    /// Camera override (None: the scene's camera, or a framing of its bounds).
    pub camera: Option<Camera>,
    /// Exposure adjustment in stops on top of the automatic exposure.
    pub exposure_ev: f64,
    /// Fixed exposure scale (replaces the automatic one).
    pub exposure_scale: Option<f64>,
    /// Tone curve of the PNG.
    pub curve: Curve,
    /// Seed of every random choice.
    pub seed: u64,
    /// Both sides of every polygon reflect.
    pub two_sided: bool,
    /// Memory the form-factor matrix may use, bytes.
    pub memory_budget_bytes: u64,
    /// Render an image (false: solve and report only).
    pub render: bool,
    /// Probe points.
    pub probes: Vec<ProbeSpec>,
    /// More cameras rendered from the same solution (view independence: no re-solve).
    #[serde(default)]
    pub extra_cameras: Vec<Camera>,
    /// Settings of the hierarchical solver.
    #[serde(default)]
    pub hierarchy: crate::solve::hierarchical::HierarchySettings,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            patches: None,
            patch_size: None,
            form_factors: Method::RAYCAST,
            solver: Solver::GaussSeidel,
            solve: SolveSettings::default(),
            display: Display::Gather,
            spp: 16,
            sampling: crate::render::gather::Sampling::default(),
            width: None,
            height: None,
            camera: None,
            exposure_ev: 0.0,
            exposure_scale: None,
            curve: Curve::Linear,
            seed: 1,
            two_sided: false,
            memory_budget_bytes: 4 << 30,
            render: true,
            probes: Vec::new(),
            extra_cameras: Vec::new(),
            hierarchy: Default::default(),
        }
    }
}

impl Settings {
    /// Checks ranges once, before any work.
    pub fn validate(&self) -> Result<()> {
        self.form_factors.validate()?;
        if let Some(h) = self.patch_size {
            if !(h > 0.0 && h.is_finite()) {
                return Err(Error::Setting(format!(
                    "--patch-size {h} must be a positive number"
                )));
            }
        }
        if self.patches == Some(0) {
            return Err(Error::Setting("--patches must be at least 1".into()));
        }
        if !(self.solve.tolerance > 0.0 && self.solve.tolerance < 1.0) {
            return Err(Error::Setting(format!(
                "tolerance {} must be in (0, 1)",
                self.solve.tolerance
            )));
        }
        let h = &self.hierarchy;
        if !(h.tolerance > 0.0 && h.tolerance < 1.0) {
            return Err(Error::Setting(format!(
                "hierarchical tolerance {} must be in (0, 1)",
                h.tolerance
            )));
        }
        if !(h.min_area >= 0.0 && h.min_area.is_finite()) {
            return Err(Error::Setting(
                "the smallest element area must be a non-negative number".into(),
            ));
        }
        if self.solver == crate::solve::Solver::Hierarchical && self.two_sided {
            return Err(Error::Setting(
                "--two-sided is not supported by --solver hierarchical yet; use --solver gauss-seidel or shooting".into(),
            ));
        }
        if self.sampling.light_samples > 4096 || self.sampling.gather_rays > 4096 {
            return Err(Error::Setting(
                "--light-samples and --gather-rays must be at most 4096".into(),
            ));
        }
        if self.sampling.cache_rays > 65536 {
            return Err(Error::Setting("--cache-rays must be at most 65536".into()));
        }
        let a = self.sampling.cache_accuracy;
        if !(a.is_finite() && a > 0.0 && a <= 1.0) {
            return Err(Error::Setting(format!(
                "--cache-accuracy must be in (0, 1] (got {a}); 0.2 is the default, smaller is denser"
            )));
        }
        if self.spp == 0 || self.spp > 65536 {
            return Err(Error::Setting("--spp must be between 1 and 65536".into()));
        }
        if !self.exposure_ev.is_finite() {
            return Err(Error::Setting(
                "--exposure must be a finite number of stops".into(),
            ));
        }
        if let Some(s) = self.exposure_scale {
            if !(s > 0.0 && s.is_finite()) {
                return Err(Error::Setting("exposure scale must be positive".into()));
            }
        }
        for (w, name) in [(self.width, "--width"), (self.height, "--height")] {
            if let Some(w) = w {
                if w == 0 || w > 16384 {
                    return Err(Error::Setting(format!(
                        "{name} must be between 1 and 16384"
                    )));
                }
            }
        }
        for p in &self.probes {
            if p.p.iter().chain(&p.n).any(|v| !v.is_finite())
                || glam::DVec3::from(p.n).length() == 0.0
            {
                return Err(Error::Setting(format!(
                    "probe '{}' needs a finite point and a non-zero normal",
                    p.name
                )));
            }
        }
        Ok(())
    }
}
