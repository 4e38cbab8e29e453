//! Everything that controls a run, grouped by the stage it controls: [`MeshSettings`] (the
//! patches), the form-factor [`Method`], the [`Solver`] (an enum carrying its own settings),
//! [`RenderSettings`] (the images), [`OutputSettings`] (tone mapping of the PNG and the glTF
//! colours), probes, the seed and the memory budget.
//!
//! Invariants: [`Settings::default`] is exactly what the CLI runs with no flags (a CLI test
//! compares the two reports); [`Settings::validate`] checks every range once, before any work,
//! and its messages name settings fields in backticks (`` `mesh.patch_size` ``), never
//! command-line flags: front ends map the fields to their own spelling (the CLI to its flags
//! with [`FIELDS`]).

use crate::error::{Error, Result};
use crate::formfactor::Method;
use crate::render::gather::Sampling;
use crate::render::{tonemap::Curve, Display};
use crate::scene::Camera;
use crate::solve::Solver;
use serde::{Deserialize, Serialize};

/// A probe request: a named point and the normal of the plane whose irradiance is measured
/// there (on a surface: its front normal).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// Name reported back.
    pub name: String,
    /// The point: on a surface, or anywhere (a free-standing meter).
    pub p: [f64; 3],
    /// Normal of the measured plane (on a surface: its front normal).
    pub n: [f64; 3],
    /// Some(true): the point must lie on a front-facing surface (an error otherwise); Some(false):
    /// free-standing even where a surface is (no radiosity reported); None (the default): on a
    /// surface where one is there, free-standing elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<bool>,
}

/// A rectangle of a calculation grid: a corner and two edge vectors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridRectangle {
    /// A corner.
    pub corner: [f64; 3],
    /// First edge (the plot's horizontal axis).
    pub u: [f64; 3],
    /// Second edge (the plot's vertical axis).
    pub v: [f64; 3],
}

/// A calculation grid (as lighting software has them): points at the centres of cells about
/// `spacing` wide, on a rectangle (a work plane, free-standing) or on the surfaces of a named
/// group, each measured by final gather; reported with E_avg, E_min, E_max and U0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Name (used in the output file names).
    pub name: String,
    /// The rectangle (exactly one of `rectangle` and `group`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectangle: Option<GridRectangle>,
    /// A group (OBJ object or group, Mitsuba shape id) whose front surfaces are sampled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// Cell size, scene units.
    pub spacing: f64,
    /// Normal of the measured plane (rectangle only; default: u x v, normalised).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<[f64; 3]>,
}

/// How probes and grids are measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasureSettings {
    /// Target relative accuracy of each probe and grid value: sampling stops when twice its
    /// estimated standard error is within this share of the value.
    pub accuracy: f64,
    /// Photometric units: emission `Ke` is luminance in cd/m^2 (per channel, its CIE Y
    /// weighting the luminance), so irradiance is illuminance in lux and B / pi luminance in
    /// cd/m^2. The solver is linear, so only the units of the results change.
    pub photometric: bool,
    /// Calculation grids.
    pub grids: Vec<GridSpec>,
    /// Bounces the measurement gathers before it reads the solution (1 or 2; see
    /// `render::meter`): 2 shades each gather ray's hit with its own light sample.
    pub bounces: u32,
    /// Points per group for the measured group means (area-stratified over its front
    /// surfaces, each measured by final gather); 0 (the default): element averages only.
    /// Each point is measured to `accuracy`, so on a scene of hundreds of groups this costs
    /// several times the image (hall-240: 264 groups, 44 s against 5 s).
    pub group_points: u32,
    /// The reach a of the irradiance filter that grid points share their indirect light with
    /// (`render::point_filter`): None (the default) chooses it from `accuracy`; 0 measures
    /// every grid point on its own.
    pub grid_filter: Option<f64>,
}

impl Default for MeasureSettings {
    fn default() -> Self {
        MeasureSettings {
            accuracy: 0.01,
            photometric: false,
            grids: Vec::new(),
            group_points: 0,
            bounces: 2,
            grid_filter: None,
        }
    }
}

/// Most points of one calculation grid.
pub const MAX_GRID_POINTS: usize = 1 << 20;

/// How the scene is split into patches (for the matrix and shooting solvers; the hierarchical
/// solver makes its own elements and takes only `patch_size`, as their smallest edge, and
/// `two_sided`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshSettings {
    /// Patch budget (used when `patch_size` is None; None means 1000).
    pub patches: Option<usize>,
    /// Largest patch edge in scene units (wins over `patches`).
    pub patch_size: Option<f64>,
    /// Both sides of every polygon reflect: every patch (every primitive, for the
    /// hierarchical solver) gets a back twin with the same material and emission.
    pub two_sided: bool,
    /// Flip the faces wound against their neighbours (per object, the smaller orientation
    /// class of each edge-connected part), so that every front faces the way its neighbours'
    /// do; validation warns about such faces either way.
    pub orient_faces: bool,
}

/// How images are rendered from the solution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderSettings {
    /// Render an image (false: solve and report only).
    pub enabled: bool,
    /// Display mode of the image.
    pub display: Display,
    /// Samples per pixel.
    pub spp: u32,
    /// Light samples and gather rays per camera sample (gather display).
    pub sampling: Sampling,
    /// Image width override.
    pub width: Option<u32>,
    /// Image height override.
    pub height: Option<u32>,
    /// Camera override (None: the scene's camera, or a framing of its bounds).
    pub camera: Option<Camera>,
    /// More cameras rendered from the same solution (view independence: no re-solve).
    pub extra_cameras: Vec<Camera>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            enabled: true,
            display: Display::Gather,
            spp: 16,
            sampling: Sampling::default(),
            width: None,
            height: None,
            camera: None,
            extra_cameras: Vec::new(),
        }
    }
}

/// How linear radiance becomes display values (the PNG and the glTF vertex colours).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSettings {
    /// Exposure adjustment in stops on top of the automatic exposure.
    pub exposure_ev: f64,
    /// Fixed exposure scale (replaces the automatic one).
    pub exposure_scale: Option<f64>,
    /// Tone curve of the PNG.
    pub curve: Curve,
}

impl Default for OutputSettings {
    fn default() -> Self {
        OutputSettings {
            exposure_ev: 0.0,
            exposure_scale: None,
            curve: Curve::Linear,
        }
    }
}

/// Everything that controls a run. `Settings::default()` is what `radiosity render` runs with
/// no flags: hierarchical radiosity at tolerance 1e-4, the final gather with an irradiance
/// cache, 16 samples per pixel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// The patches.
    pub mesh: MeshSettings,
    /// Form-factor technique (matrix and shooting solvers).
    pub form_factors: Method,
    /// Solver and its settings.
    pub solver: Solver,
    /// The images.
    pub render: RenderSettings,
    /// Tone mapping of the PNG and the glTF colours.
    pub output: OutputSettings,
    /// Probe points.
    pub probes: Vec<ProbeSpec>,
    /// How probes and grids are measured, and the grids.
    pub measure: MeasureSettings,
    /// Seed of every random choice.
    pub seed: u64,
    /// Memory the form-factor matrix, or the hierarchical solver's elements and links, may
    /// use, bytes.
    pub memory_budget_bytes: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            mesh: MeshSettings::default(),
            form_factors: Method::RAYCAST,
            solver: Solver::default(),
            render: RenderSettings::default(),
            output: OutputSettings::default(),
            probes: Vec::new(),
            measure: MeasureSettings::default(),
            seed: 1,
            memory_budget_bytes: 4 << 30,
        }
    }
}

/// Every settings field that library messages name, as it is written in them (in backticks).
/// Front ends map each to their own spelling; the CLI has a flag for every one (tested).
pub const FIELDS: &[&str] = &[
    "mesh.patches",
    "mesh.patch_size",
    "mesh.two_sided",
    "mesh.orient_faces",
    "form_factors.points",
    "form_factors.resolution",
    "form_factors.samples",
    "solver",
    "solver.tolerance",
    "solver.solve_tolerance",
    "solver.min_area",
    "solver.max_sweeps",
    "solver.passes",
    "solver.gather_corrections",
    "solver.dark_floor",
    "render.display",
    "render.spp",
    "render.sampling.light_samples",
    "render.sampling.gather_rays",
    "render.sampling.cache_rays",
    "render.sampling.cache_accuracy",
    "render.width",
    "render.height",
    "output.exposure_ev",
    "output.exposure_scale",
    "memory_budget_bytes",
    "measure.accuracy",
    "measure.grids",
    "measure.group_points",
    "measure.bounces",
    "measure.grid_filter",
];

/// A memory size as people write it: a number of bytes, or a number with the suffix `K`, `M`
/// or `G` (binary: 2^10, 2^20, 2^30; either case), e.g. `4G`, `512M`, `1.5g`. None unless it is
/// a positive finite size. The front ends (CLI flags, Python keywords) read
/// `memory_budget_bytes` with it and word their own errors.
pub fn parse_size(text: &str) -> Option<u64> {
    let t = text.trim();
    let (num, mult) = match t.chars().last().map(|c| c.to_ascii_uppercase()) {
        Some('G') => (&t[..t.len() - 1], 1u64 << 30),
        Some('M') => (&t[..t.len() - 1], 1u64 << 20),
        Some('K') => (&t[..t.len() - 1], 1u64 << 10),
        _ => (t, 1),
    };
    let v: f64 = num.parse().ok()?;
    (v > 0.0 && v.is_finite()).then_some((v * mult as f64) as u64)
}

fn setting(message: String) -> Error {
    Error::Setting(message)
}

impl Settings {
    /// Checks ranges once, before any work. Messages name the fields (see [`FIELDS`]).
    pub fn validate(&self) -> Result<()> {
        self.form_factors.validate()?;
        let m = &self.mesh;
        if let Some(h) = m.patch_size {
            if !(h > 0.0 && h.is_finite()) {
                return Err(setting(format!(
                    "`mesh.patch_size` {h} must be a positive number"
                )));
            }
        }
        if m.patches == Some(0) {
            return Err(setting("`mesh.patches` must be at least 1".into()));
        }
        let tolerance_ok = |t: f64| t > 0.0 && t < 1.0;
        // Every solver has a `tolerance` (the hierarchical one: its oracle's).
        let tolerance = match &self.solver {
            Solver::Jacobi(s) | Solver::GaussSeidel(s) => s.tolerance,
            Solver::Shooting(s) => s.tolerance,
            Solver::Hierarchical(h) => h.tolerance,
        };
        if !tolerance_ok(tolerance) {
            return Err(setting(format!(
                "`solver.tolerance` {tolerance} must be in (0, 1)"
            )));
        }
        if let Solver::Hierarchical(h) = &self.solver {
            if !tolerance_ok(h.solve_tolerance) {
                return Err(setting(format!(
                    "`solver.solve_tolerance` {} must be in (0, 1)",
                    h.solve_tolerance
                )));
            }
            if !(h.min_area >= 0.0 && h.min_area.is_finite()) {
                return Err(setting(format!(
                    "`solver.min_area` {} must be a non-negative number",
                    h.min_area
                )));
            }
            if h.max_sweeps == 0 {
                return Err(setting("`solver.max_sweeps` must be at least 1".into()));
            }
            if h.passes == 0 {
                return Err(setting("`solver.passes` must be at least 1".into()));
            }
            if h.gather_corrections > MAX_GATHER_CORRECTIONS {
                return Err(setting(format!(
                    "`solver.gather_corrections` {} is above {MAX_GATHER_CORRECTIONS}: each correction gathers at every patch again (the default 2 is enough; more bring their own noise)",
                    h.gather_corrections
                )));
            }
            if !(h.dark_floor > 0.0 && h.dark_floor <= 1.0) {
                return Err(setting(format!(
                    "`solver.dark_floor` {} must be in (0, 1] (1: the same bound everywhere)",
                    h.dark_floor
                )));
            }
        }
        let r = &self.render;
        let s = &r.sampling;
        if s.light_samples > 4096 || s.gather_rays > 4096 {
            return Err(setting(
                "`render.sampling.light_samples` and `render.sampling.gather_rays` must be at most 4096".into(),
            ));
        }
        if s.cache_rays > 65536 {
            return Err(setting(
                "`render.sampling.cache_rays` must be at most 65536".into(),
            ));
        }
        let a = s.cache_accuracy;
        if !(a.is_finite() && a > 0.0 && a <= 1.0) {
            return Err(setting(format!(
                "`render.sampling.cache_accuracy` must be in (0, 1] (got {a}); 0.2 is the default, smaller is denser"
            )));
        }
        if r.spp == 0 || r.spp > 65536 {
            return Err(setting("`render.spp` must be between 1 and 65536".into()));
        }
        for (w, name) in [(r.width, "render.width"), (r.height, "render.height")] {
            if let Some(w) = w {
                if w == 0 || w > 16384 {
                    return Err(setting(format!("`{name}` must be between 1 and 16384")));
                }
            }
        }
        let o = &self.output;
        // 2^100 is 1e30: any real adjustment is a few stops; beyond 100 the scale overflows
        // to infinity (a white image) or to 0 (black) long before it means anything.
        if !(o.exposure_ev.is_finite() && o.exposure_ev.abs() <= MAX_EXPOSURE_EV) {
            return Err(setting(format!(
                "`output.exposure_ev` is {} stops; it must be a number from -{MAX_EXPOSURE_EV} to {MAX_EXPOSURE_EV} (0 keeps the automatic exposure)",
                o.exposure_ev
            )));
        }
        if let Some(s) = o.exposure_scale {
            if !(s > 0.0 && s.is_finite()) {
                return Err(setting("`output.exposure_scale` must be positive".into()));
            }
        }
        if self.memory_budget_bytes == 0 {
            return Err(setting("`memory_budget_bytes` must be positive".into()));
        }
        for p in &self.probes {
            if p.p.iter().any(|v| !v.is_finite()) || unit(p.n).is_none() {
                return Err(setting(format!(
                    "probe '{}' needs a finite point and a non-zero normal whose length is a finite number (got {:?}; give it as a unit vector)",
                    p.name, p.n
                )));
            }
        }
        let a = self.measure.accuracy;
        if !(a.is_finite() && (1e-4..=0.5).contains(&a)) {
            return Err(setting(format!(
                "`measure.accuracy` must be between 1e-4 and 0.5 (got {a}); 0.01 (1 %) is the default"
            )));
        }
        if let Some(f) = self.measure.grid_filter {
            if !(f.is_finite() && (0.0..=1.0).contains(&f)) {
                return Err(setting(format!(
                    "`measure.grid_filter` must be between 0 and 1 (got {f}); 0 measures every grid point on its own"
                )));
            }
        }
        if !(1..=2).contains(&self.measure.bounces) {
            return Err(setting("`measure.bounces` must be 1 or 2".into()));
        }
        if self.measure.group_points > 4096 {
            return Err(setting(
                "`measure.group_points` must be at most 4096".into(),
            ));
        }
        let mut names = std::collections::HashSet::new();
        for g in &self.measure.grids {
            let bad = |what: &str| setting(format!("`measure.grids`: grid '{}': {what}", g.name));
            if g.name.is_empty()
                || !g
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
                || g.name.starts_with('.')
            {
                return Err(bad(
                    "the name must be letters, digits, '-', '_' or '.' (it names the output files)",
                ));
            }
            if !names.insert(g.name.clone()) {
                return Err(bad("two grids have this name"));
            }
            if !(g.spacing > 0.0 && g.spacing.is_finite()) {
                return Err(bad("`spacing` must be a positive number"));
            }
            match (&g.rectangle, &g.group) {
                (Some(r), None) => {
                    let (u, v) = (glam::DVec3::from(r.u), glam::DVec3::from(r.v));
                    let finite = r
                        .corner
                        .iter()
                        .chain(&r.u)
                        .chain(&r.v)
                        .all(|x| x.is_finite());
                    // The cross product must normalize: finite edges can still give one
                    // that overflows (edges of 1e200) or vanishes (parallel edges).
                    if !finite || u.cross(v).normalize_or_zero() == glam::DVec3::ZERO {
                        return Err(bad(
                            "the rectangle needs a finite corner and two non-parallel edges `u` and `v`",
                        ));
                    }
                    let cells = (u.length() / g.spacing).ceil() * (v.length() / g.spacing).ceil();
                    if cells > MAX_GRID_POINTS as f64 {
                        return Err(bad(&format!(
                            "{cells:.0} points at spacing {}; at most {MAX_GRID_POINTS}: make the spacing larger",
                            g.spacing
                        )));
                    }
                    if let Some(n) = g.normal {
                        if unit(n).is_none() {
                            return Err(bad(&format!(
                                "`normal` {n:?} must be non-zero with a finite length (give it as a unit vector)"
                            )));
                        }
                    }
                }
                (None, Some(_)) => {
                    if g.normal.is_some() {
                        return Err(bad("`normal` is for rectangles; a group's points take its surfaces' normals"));
                    }
                }
                _ => return Err(bad("give exactly one of `rectangle` and `group`")),
            }
        }
        Ok(())
    }
}

/// The most ray-cast corrections (`solver.gather_corrections`) a run may ask for.
pub const MAX_GATHER_CORRECTIONS: usize = 64;

/// The largest exposure adjustment, in stops, either way (2^100 = 1.3e30).
pub const MAX_EXPOSURE_EV: f64 = 100.0;

/// `n` normalized, or None when that is not a finite unit vector: a zero or non-finite
/// component, or components whose length under- or overflows f64 (1e308, 1e308, 0 would
/// otherwise normalize to (0, 0, 0) and be measured with no normal at all).
fn unit(n: [f64; 3]) -> Option<glam::DVec3> {
    let n = glam::DVec3::from(n);
    if !n.is_finite() {
        return None;
    }
    let u = n.normalize_or_zero();
    (u != glam::DVec3::ZERO && u.is_finite()).then_some(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::Iterative;

    /// More ray-cast corrections than [`MAX_GATHER_CORRECTIONS`] are refused (4294967295
    /// ran until killed), naming the field; the bound itself passes.
    #[test]
    fn gather_corrections_are_bounded() {
        let with = |n: usize| {
            let mut s = Settings::default();
            if let Solver::Hierarchical(h) = &mut s.solver {
                h.gather_corrections = n;
            }
            s.validate()
        };
        assert!(with(MAX_GATHER_CORRECTIONS).is_ok());
        let e = with(u32::MAX as usize).unwrap_err().to_string();
        assert!(e.contains("solver.gather_corrections"), "{e}");
    }

    #[test]
    fn the_default_is_the_hierarchical_solver() {
        assert_eq!(Settings::default().solver.name(), "hierarchical");
        assert!(Settings::default().validate().is_ok());
        // Two-sided included.
        let mut s = Settings::default();
        s.mesh.two_sided = true;
        assert!(s.validate().is_ok());
    }

    #[test]
    fn messages_name_fields_not_flags() {
        let bad = [
            Settings {
                mesh: MeshSettings {
                    patches: Some(0),
                    ..Default::default()
                },
                ..Default::default()
            },
            Settings {
                solver: Solver::GaussSeidel(Iterative {
                    tolerance: 2.0,
                    ..Default::default()
                }),
                ..Default::default()
            },
            Settings {
                mesh: MeshSettings {
                    patch_size: Some(-1.0),
                    ..Default::default()
                },
                ..Default::default()
            },
            Settings {
                render: RenderSettings {
                    spp: 0,
                    ..Default::default()
                },
                ..Default::default()
            },
        ];
        for s in bad {
            let m = s.validate().unwrap_err().to_string();
            assert!(!m.contains("--"), "{m}");
            let field = m.split('`').nth(1).unwrap_or_default();
            assert!(FIELDS.contains(&field), "{m}: `{field}` is not in FIELDS");
        }
    }

    /// Normals whose components are finite but whose length overflows (they normalized to
    /// (0, 0, 0) and were measured with no normal), a grid whose edges' cross product
    /// overflows, and exposures whose scale 2^EV overflows or vanishes are refused, naming
    /// the probe, grid or field; their unit-length or moderate equivalents pass.
    #[test]
    fn normals_and_exposures_that_overflow_are_refused() {
        let probe = |n: [f64; 3]| Settings {
            probes: vec![ProbeSpec {
                name: "desk".into(),
                p: [0.0, 1.0, 0.0],
                n,
                surface: None,
            }],
            ..Default::default()
        };
        let grid = |u: f64, normal: Option<[f64; 3]>| Settings {
            measure: MeasureSettings {
                grids: vec![GridSpec {
                    name: "plane".into(),
                    rectangle: Some(GridRectangle {
                        corner: [0.0; 3],
                        u: [u, 0.0, 0.0],
                        v: [0.0, 0.0, u],
                    }),
                    group: None,
                    spacing: 1e300,
                    normal,
                }],
                ..Default::default()
            },
            ..Default::default()
        };
        let exposure = |ev: f64| Settings {
            output: OutputSettings {
                exposure_ev: ev,
                ..Default::default()
            },
            ..Default::default()
        };
        let huge = [1e308, 1e308, 0.0];
        for (s, needle) in [
            (probe(huge), "probe 'desk'"),
            (grid(1.0, Some(huge)), "grid 'plane': `normal`"),
            (grid(1e200, None), "grid 'plane': the rectangle"),
            (
                exposure(1e30),
                "`output.exposure_ev` is 1000000000000000000000000000000",
            ),
            (exposure(-101.0), "from -100 to 100"),
        ] {
            let e = s.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{needle}: {e}");
        }
        for s in [
            probe([0.0, 1e150, 0.0]),
            grid(1.0, Some([0.0, 1.0, 0.0])),
            grid(1e70, None),
            exposure(-100.0),
            exposure(100.0),
        ] {
            s.validate().unwrap();
        }
    }

    #[test]
    fn sizes_parse_as_written() {
        assert_eq!(parse_size("4G"), Some(4 << 30));
        assert_eq!(parse_size(" 512m "), Some(512 << 20));
        assert_eq!(parse_size("1.5K"), Some(1536));
        assert_eq!(parse_size("1000"), Some(1000));
        for bad in ["", "G", "-1G", "0", "NaNM", "infG", "4 G", "4T"] {
            assert_eq!(parse_size(bad), None, "{bad}");
        }
    }

    #[test]
    fn settings_round_trip_through_json() {
        let s = Settings {
            solver: Solver::SHOOTING,
            ..Default::default()
        };
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"method\":\"shooting\""), "{text}");
        let back: Settings = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
        // A partial document takes the defaults for the rest.
        let partial: Settings = serde_json::from_str(r#"{"seed": 7}"#).unwrap();
        assert_eq!(partial.seed, 7);
        assert_eq!(partial.solver, Solver::default());
    }
}
