//! Command-line arguments (clap) and their mapping to the library's validated [`Settings`];
//! also the other way: library messages name settings fields in backticks, and
//! [`cli_message`] rewrites them as the flags that set them, so users read their own words.

use anyhow::{Context as _, Result};
use clap::{Parser, Subcommand, ValueEnum};
use radiosity::formfactor::Method;
use radiosity::render::{gather::Sampling, tonemap::Curve, Display};
use radiosity::scene::Camera;
use radiosity::settings::{MeshSettings, OutputSettings, ProbeSpec, RenderSettings, Settings};
use radiosity::solve::hierarchical::HierarchySettings;
use radiosity::solve::{Iterative, Shooting, Solver};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "radiosity",
    version,
    about = "Radiosity global illumination: solve a diffuse scene, render it, bake it"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Solve a scene and write NAME.png, NAME.exr, NAME.glb and NAME.json into the output folder.
    Render(Box<RenderArgs>),
    /// Bake a glTF scene's light into lightmaps on its own meshes: NAME.glb (the input with
    /// TEXCOORD_1 and the lightmap), NAME-lightmap.exr/.png, NAME.json and NAME-bake.json.
    Bake(Box<crate::bake::BakeArgs>),
    /// Write a built-in scene (or a loaded file) as OBJ + MTL + camera JSON (and its luminaires as a luminaire JSON file), and with --glb as glTF.
    Scene {
        /// Built-in scene name or scene file (.obj, Mitsuba .xml, glTF .gltf/.glb).
        #[arg(default_value = "cornell-box")]
        scene: String,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Also write NAME.glb (glTF 2.0: one node per group, materials, camera, point and
        /// spot luminaires), the input `radiosity bake` lightmaps.
        #[arg(long)]
        glb: bool,
    },
    /// Walk through a baked scene in the browser: serves a viewer for NAME.glb on 127.0.0.1.
    View {
        /// The baked scene (`radiosity render` writes NAME.glb).
        glb: PathBuf,
        /// Port on 127.0.0.1 (0: any free port).
        #[arg(long, default_value_t = 0)]
        port: u16,
    },
    /// Benchmarks: BVH rays/s, form factors/s per method, solve time per solver.
    Bench(crate::bench::BenchArgs),
    /// Compare an image with a reference: relative RMSE, max error, false-colour difference.
    Compare {
        /// The image to check (OpenEXR, linear radiance).
        image: PathBuf,
        /// The reference (OpenEXR).
        reference: PathBuf,
        /// A second, independent half of a noisy reference (same spp, another seed): the
        /// reference becomes the mean of the two, and its own noise, measured from their
        /// difference, is subtracted from the error (for path-traced references that cannot
        /// converge, such as the Veach door's).
        #[arg(long)]
        noise: Option<PathBuf>,
        /// Write a false-colour difference PNG here (red: brighter, blue: darker).
        #[arg(long)]
        diff: Option<PathBuf>,
        /// Relative difference at which the false colour saturates.
        #[arg(long, default_value_t = 0.2)]
        range: f64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
pub enum FormFactorArg {
    Hemicube,
    Raycast,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum SolverArg {
    /// Hierarchical (with --two-sided too).
    Auto,
    Jacobi,
    GaussSeidel,
    Shooting,
    Hierarchical,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum DisplayArg {
    Smooth,
    Flat,
    Gather,
    Pathtrace,
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Built-in scene name (cornell-box) or scene files (Wavefront .obj, Mitsuba .xml, glTF 2.0
    /// .gltf/.glb); several are merged into one scene (a data set plus a file with the lights you add, say).
    #[arg(default_value = "cornell-box", num_args = 1..)]
    pub scene: Vec<String>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Approximate number of patches (default 1000 when --patch-size is not given).
    #[arg(long)]
    pub patches: Option<usize>,
    /// Largest patch edge in scene units.
    #[arg(long, allow_negative_numbers = true)]
    pub patch_size: Option<f64>,
    /// Form-factor method.
    #[arg(long, value_enum, default_value = "raycast")]
    pub form_factors: FormFactorArg,
    /// Hemicube resolution (pixels across the top face).
    #[arg(long, default_value_t = 256)]
    pub hemicube_resolution: u32,
    /// Hemicubes per side on each patch (points^2 hemicubes averaged; 1 = one at the centroid).
    #[arg(long, default_value_t = 1)]
    pub hemicube_points: u32,
    /// Ray-cast points per side on each receiving patch (s*s points and shadow rays per pair).
    #[arg(long, default_value_t = 2)]
    pub raycast_samples: u32,
    /// Solver: hierarchical radiosity with clustering, full-matrix gathering, or progressive
    /// refinement; auto (the default) is hierarchical.
    #[arg(long, value_enum, default_value = "auto")]
    pub solver: SolverArg,
    /// Stop when the residual power is below this share of the emitted power; for
    /// `--solver hierarchical` also the refinement oracle's: the most power one link may carry,
    /// as a share of the emitted power (smaller: more elements, a more accurate answer).
    #[arg(long, default_value_t = 1e-4, allow_negative_numbers = true)]
    pub tolerance: f64,
    /// Hierarchical solver: elements are not split below this area (scene units^2; default
    /// the total area x 1e-6).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub min_element_area: f64,
    /// Most sweeps (gathering) or shots (shooting); 0 = automatic.
    #[arg(long, default_value_t = 0)]
    pub max_iterations: usize,
    /// Hierarchical solver: ray-cast corrections of the solution (each gathers every leaf's
    /// irradiance by ray casting and solves the links' error on the links; 0: the links alone,
    /// a few per cent too dark among occluders)
    #[arg(long, default_value_t = 2)]
    pub gather_corrections: usize,
    /// Hierarchical solver: the least share of the tolerance at receivers darker than the
    /// scene's mean (the bound scales with their reflected B down to this; 1: the same bound
    /// everywhere; the default 0.001 keeps rooms lit only through a door ajar from reading
    /// several per cent bright, see docs/comparison.md)
    #[arg(long, default_value_t = radiosity::solve::hierarchical::DARK_FLOOR)]
    pub dark_floor: f64,
    /// Do not add progressive refinement's ambient term to the displayed result.
    #[arg(long)]
    pub no_ambient: bool,
    /// Display mode of the image: interpolated radiosity (smooth), per patch (flat), final
    /// gather over the solution (gather), or the reference path tracer (pathtrace).
    #[arg(long, value_enum, default_value = "gather")]
    pub display: DisplayArg,
    /// Gather display: light samples per camera sample.
    #[arg(long, default_value_t = 4)]
    pub light_samples: u32,
    /// Gather display: rays gathering the solution per camera sample (with --node-gather-rays 0).
    #[arg(long, default_value_t = 4)]
    pub gather_rays: u32,
    /// Gather display: gather the indirect light at the mesh nodes with this many rays and
    /// interpolate it (faster, slightly biased in corners); 0: gather per camera sample.
    #[arg(long, default_value_t = 0)]
    pub node_gather_rays: u32,
    /// Gather display: per camera sample, also sample this many bright patches as secondary
    /// lights (multiple importance sampling with the gather rays): about half the variance of
    /// the indirect light at about twice the render time; for scenes lit mostly indirectly.
    /// Applies to per-sample gathering only (with --cache-rays 0, or where no cache record
    /// reaches).
    #[arg(long, default_value_t = 0)]
    pub secondary_samples: u32,
    /// Gather display: irradiance cache with this many gather rays per record (the indirect
    /// light is gathered at sparse records and interpolated: no grain on indirectly lit
    /// surfaces); 0: gather per camera sample.
    #[arg(long, default_value_t = 512)]
    pub cache_rays: u32,
    /// Gather display: accuracy of the irradiance cache (Ward's a; smaller places records more
    /// densely and blurs less).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    pub cache_accuracy: f64,
    /// Samples per pixel (stratified).
    #[arg(long, default_value_t = 16)]
    pub spp: u32,
    /// Camera JSON file.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Another camera JSON rendered from the same solution (repeatable): NAME-view2.png, ...
    #[arg(long)]
    pub extra_camera: Vec<PathBuf>,
    /// Image width (overrides the camera's).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height (overrides the camera's).
    #[arg(long)]
    pub height: Option<u32>,
    /// Exposure adjustment in stops (on top of the automatic exposure).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub exposure: f64,
    /// Fixed exposure scale instead of the automatic one (displayed = scale x radiance): the
    /// `exposure_scale` of an earlier report, so that stills of other cameras match it.
    #[arg(long, allow_negative_numbers = true)]
    pub exposure_scale: Option<f64>,
    /// Filmic tone curve (ACES fit) instead of clipping.
    #[arg(long)]
    pub filmic: bool,
    /// Both sides of every polygon reflect (and emit, where it emits): every patch, or for
    /// the hierarchical solver every element tree, gets a back twin.
    #[arg(long)]
    pub two_sided: bool,
    /// Flip the faces wound against their neighbours in each object (validation warns about
    /// them either way), so every front faces the way its neighbours' do.
    #[arg(long)]
    pub orient_faces: bool,
    /// Probe points JSON: `[{"name": "...", "p": [x,y,z], "n": [x,y,z]}]`, each measured by
    /// final gather; a point on no surface is a free-standing meter (add `"surface": true` to
    /// insist on a surface)
    #[arg(long)]
    pub probes: Option<PathBuf>,
    /// Luminaire file JSON (repeatable): point, spot and IES LM-63 luminaires, a list of
    /// `{"name": "...", "type": "point"|"spot"|"ies", "position": [x,y,z], "direction": [x,y,z]
    /// or "aim": [x,y,z], "rotation": deg, "intensity": cd or "lumens": lm, "dimming": f,
    /// "color": [r,g,b], "inner_angle"/"outer_angle": deg and "falloff": "smooth"|"linear" (spot),
    /// "file": "x.ies" (ies)}`;
    /// candela are converted at 683 lm/W unless `--photometric`
    #[arg(long)]
    pub luminaires: Vec<PathBuf>,
    /// Calculation grids JSON: a list of `{"name": "desk", "rectangle": {"corner": [x,y,z],
    /// "u": [..], "v": [..]}, "spacing": 0.25}` (a work plane; "normal" defaults to u x v) or
    /// `{"name": "floor", "group": "floor", "spacing": 0.25}` (a group's surfaces). Writes
    /// NAME-grid-GRID.csv, .json and a false-colour .png; E_avg, E_min, E_max, U0 go in the
    /// report
    #[arg(long)]
    pub grid: Option<PathBuf>,
    /// Accuracy of each probe and grid value: sampling stops when twice its estimated standard
    /// error is within this share of the value
    #[arg(long, default_value_t = 0.01)]
    pub probe_accuracy: f64,
    /// Bounces gathered before probes and grids read the solution: 2 shades the point where
    /// each gather ray lands with its own light sample (more accurate where the solution is
    /// coarse); 1 reads the solution there (faster), except within twice the patch size,
    /// where it shades as 2 does
    #[arg(long, default_value_t = 2)]
    pub probe_bounces: u32,
    /// Reach of the irradiance filter with which neighbouring grid points share their
    /// indirect light (Ward's error estimate; smaller is more local and slower); 0 measures
    /// every point on its own. Default: chosen from --probe-accuracy (0.32 at 1 %)
    #[arg(long)]
    pub grid_filter: Option<f64>,
    /// Points per group for the report's measured group means (final gather at
    /// area-stratified points; right for small receivers, 16 is a good choice; costly on scenes
    /// of many groups); 0: element averages only
    #[arg(long, default_value_t = 0)]
    pub group_points: u32,
    /// Photometric units: Ke is luminance in cd/m^2 (its CIE Y weighting), results are in lux
    /// and cd/m^2
    #[arg(long)]
    pub photometric: bool,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (default: all cores; at most 64 per core). Results do not depend on it.
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// After writing, serve the browser viewer for NAME.glb (as `radiosity view` does).
    #[arg(long)]
    pub view: bool,
    /// Port of the viewer on 127.0.0.1 with --view (0: any free port).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Memory the form-factor matrix may use, e.g. 4G or 512M.
    #[arg(long, default_value = "4G")]
    pub memory_budget: String,
}

/// Most worker threads `--threads` may ask for: 64 per core (at least 64). More only adds
/// scheduling overhead, and asking the OS for 100,000 threads takes a minute before it fails.
pub fn max_threads() -> usize {
    64 * std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `--threads N`: refused at once outside 1 ..= [`max_threads`].
pub fn parse_threads(s: &str) -> std::result::Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a whole number of threads"))?;
    let max = max_threads();
    if n == 0 || n > max {
        return Err(format!(
            "{n} threads: it must be from 1 to {max} (64 per core on this machine)"
        ));
    }
    Ok(n)
}

/// `--memory-budget`: a size like 4G or 512M ([`radiosity::settings::parse_size`]).
pub fn parse_size(s: &str) -> Result<u64> {
    radiosity::settings::parse_size(s)
        .with_context(|| format!("--memory-budget '{s}' is not a positive size like 4G or 512M"))
}

fn read_text(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

pub fn settings_from(a: &RenderArgs) -> Result<Settings> {
    let camera = match &a.camera {
        Some(p) => Some(Camera::from_json(&read_text(p)?, &p.display().to_string())?),
        None => None,
    };
    let probes: Vec<ProbeSpec> = match &a.probes {
        Some(p) => serde_json::from_str(&read_text(p)?).with_context(|| {
            format!(
                "{}: expected a JSON list [{{\"name\": \"...\", \"p\": [x,y,z], \"n\": [x,y,z]}}]",
                p.display()
            )
        })?,
        None => Vec::new(),
    };
    let grids: Vec<radiosity::GridSpec> = match &a.grid {
        Some(p) => {
            let text = read_text(p)?;
            let value: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("{}: not valid JSON", p.display()))?;
            let list = if value.is_array() {
                value
            } else {
                serde_json::Value::Array(vec![value])
            };
            serde_json::from_value(list).with_context(|| {
                format!(
                    "{}: expected a grid or a list of grids, each {{\"name\": \"...\", \"rectangle\": {{\"corner\": [x,y,z], \"u\": [x,y,z], \"v\": [x,y,z]}}, \"spacing\": s}} or {{\"name\": \"...\", \"group\": \"...\", \"spacing\": s}}",
                    p.display()
                )
            })?
        }
        None => Vec::new(),
    };
    let mut extra_cameras = Vec::new();
    for p in &a.extra_camera {
        let mut cam = Camera::from_json(&read_text(p)?, &p.display().to_string())?;
        if let Some(w) = a.width {
            cam.width = w;
        }
        if let Some(h) = a.height {
            cam.height = h;
        }
        extra_cameras.push(cam);
    }
    let t = a.tolerance;
    let solver = match a.solver {
        SolverArg::Auto => SolverArg::Hierarchical,
        s => s,
    };
    let iterative = Iterative {
        tolerance: t,
        max_sweeps: a.max_iterations,
    };
    let solver = match solver {
        SolverArg::Jacobi => Solver::Jacobi(iterative),
        SolverArg::GaussSeidel | SolverArg::Auto => Solver::GaussSeidel(iterative),
        SolverArg::Shooting => Solver::Shooting(Shooting {
            tolerance: t,
            max_shots: a.max_iterations,
            ambient: !a.no_ambient,
        }),
        SolverArg::Hierarchical => {
            let d = HierarchySettings::default();
            Solver::Hierarchical(HierarchySettings {
                // --tolerance is the oracle's; the sweeps stop at it too, but never later
                // than at the default sweep tolerance.
                tolerance: t,
                solve_tolerance: t.min(d.solve_tolerance),
                min_area: a.min_element_area,
                max_sweeps: if a.max_iterations > 0 {
                    a.max_iterations
                } else {
                    d.max_sweeps
                },
                gather_corrections: a.gather_corrections,
                dark_floor: a.dark_floor,
                ..d
            })
        }
    };
    Ok(Settings {
        mesh: MeshSettings {
            patches: a.patches,
            patch_size: a.patch_size,
            two_sided: a.two_sided,
            orient_faces: a.orient_faces,
        },
        form_factors: match a.form_factors {
            FormFactorArg::Hemicube => Method::Hemicube {
                resolution: a.hemicube_resolution,
                points: a.hemicube_points,
            },
            FormFactorArg::Raycast => Method::Raycast {
                samples: a.raycast_samples,
            },
        },
        solver,
        render: RenderSettings {
            enabled: true,
            display: match a.display {
                DisplayArg::Smooth => Display::Smooth,
                DisplayArg::Flat => Display::Flat,
                DisplayArg::Gather => Display::Gather,
                DisplayArg::Pathtrace => Display::Pathtrace,
            },
            spp: a.spp,
            sampling: Sampling {
                light_samples: a.light_samples,
                gather_rays: a.gather_rays,
                node_gather_rays: a.node_gather_rays,
                secondary_samples: a.secondary_samples,
                cache_rays: a.cache_rays,
                cache_accuracy: a.cache_accuracy,
            },
            width: a.width,
            height: a.height,
            camera,
            extra_cameras,
        },
        output: OutputSettings {
            exposure_ev: a.exposure,
            exposure_scale: a.exposure_scale,
            curve: if a.filmic {
                Curve::Filmic
            } else {
                Curve::Linear
            },
        },
        probes,
        measure: radiosity::MeasureSettings {
            accuracy: a.probe_accuracy,
            photometric: a.photometric,
            grids,
            group_points: a.group_points,
            bounces: a.probe_bounces,
            grid_filter: a.grid_filter,
        },
        seed: a.seed,
        memory_budget_bytes: parse_size(&a.memory_budget)?,
    })
}

/// The flag that sets a settings field (as library messages name it), or None for fields the
/// CLI does not expose.
pub fn flag_for(field: &str) -> Option<&'static str> {
    Some(match field {
        "mesh.patches" => "--patches",
        "mesh.patch_size" => "--patch-size",
        "mesh.two_sided" => "--two-sided",
        "mesh.orient_faces" => "--orient-faces",
        "form_factors.points" => "--hemicube-points",
        "form_factors.resolution" => "--hemicube-resolution",
        "form_factors.samples" => "--raycast-samples",
        "solver" => "--solver",
        "solver.tolerance" | "solver.solve_tolerance" => "--tolerance",
        "solver.min_area" => "--min-element-area",
        "solver.max_sweeps" => "--max-iterations",
        "solver.gather_corrections" => "--gather-corrections",
        "solver.dark_floor" => "--dark-floor",
        "render.display" => "--display",
        "render.spp" => "--spp",
        "render.sampling.light_samples" => "--light-samples",
        "render.sampling.gather_rays" => "--gather-rays",
        "render.sampling.cache_rays" => "--cache-rays",
        "render.sampling.cache_accuracy" => "--cache-accuracy",
        "render.width" => "--width",
        "render.height" => "--height",
        "output.exposure_ev" => "--exposure",
        "output.exposure_scale" => "--exposure-scale",
        "memory_budget_bytes" => "--memory-budget",
        "measure.accuracy" => "--probe-accuracy",
        "measure.grids" => "--grid",
        "measure.group_points" => "--group-points",
        "measure.bounces" => "--probe-bounces",
        "measure.grid_filter" => "--grid-filter",
        _ => return None,
    })
}

/// Fields the library may name that no flag sets (they keep their library name).
#[cfg(test)]
pub const LIBRARY_ONLY: &[&str] = &["solver.passes"];

/// A library message in the CLI's words: every `` `field` `` it names becomes the flag that
/// sets it (fields without a flag keep their name, in backticks).
pub fn cli_message(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(i) = rest.find('`') {
        let Some(j) = rest[i + 1..].find('`') else {
            break;
        };
        let field = &rest[i + 1..i + 1 + j];
        out.push_str(&rest[..i]);
        match flag_for(field) {
            Some(flag) => out.push_str(flag),
            None => out.push_str(&rest[i..i + j + 2]),
        }
        rest = &rest[i + j + 2..];
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(args: &[&str]) -> Settings {
        let cli = Cli::try_parse_from(args).unwrap();
        match cli.command {
            Command::Render(a) => settings_from(&a).unwrap(),
            _ => unreachable!(),
        }
    }

    #[test]
    fn the_cli_defaults_are_the_library_defaults() {
        assert_eq!(settings(&["radiosity", "render"]), Settings::default());
    }

    #[test]
    fn every_field_the_library_names_has_a_flag() {
        for f in radiosity::settings::FIELDS {
            assert!(
                flag_for(f).is_some() || LIBRARY_ONLY.contains(f),
                "no flag for `{f}`"
            );
        }
    }

    #[test]
    fn messages_are_rewritten_with_flags() {
        assert_eq!(
            cli_message("use `solver` shooting or fewer patches (`mesh.patches`)"),
            "use --solver shooting or fewer patches (--patches)"
        );
        assert_eq!(
            cli_message("`solver.passes` must be at least 1"),
            "`solver.passes` must be at least 1"
        );
        assert_eq!(
            cli_message("no fields, one ` tick"),
            "no fields, one ` tick"
        );
    }

    #[test]
    fn tolerance_goes_to_the_chosen_solver_only() {
        let s = settings(&[
            "radiosity",
            "render",
            "--solver",
            "gauss-seidel",
            "--tolerance",
            "1e-3",
        ]);
        assert_eq!(
            s.solver,
            Solver::GaussSeidel(Iterative {
                tolerance: 1e-3,
                max_sweeps: 0
            })
        );
        let s = settings(&["radiosity", "render", "--two-sided"]);
        assert_eq!(s.solver.name(), "hierarchical");
        assert!(s.mesh.two_sided);
    }
}
