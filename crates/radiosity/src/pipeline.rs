//! The whole run as one function: load -> validate -> discretize -> accelerate -> form factors
//! -> solve -> render -> probes -> report. Progress goes through a callback; nothing is written
//! here (the caller hands the result to `export`).

use crate::accel::Bvh;
use crate::error::{Error, Result};
use crate::export::report::{Energy, GroupReport, ProbeReport, Report, Timings};
use crate::formfactor::{Context, FormFactorMatrix};
use crate::mesh::{self, PatchMesh, Subdivision};
use crate::render::{self, Image, SceneView};
use crate::scene::{builtin, obj, Camera, Scene, Warning};
use crate::settings::Settings;
use crate::solve::hierarchical::HierarchyStats;
use crate::solve::{self, Solution, Solver};
use glam::DVec3;
use std::path::PathBuf;
use std::time::Instant;

/// Where the scene comes from.
#[derive(Clone, Debug)]
pub enum Source {
    /// A built-in scene by name.
    Builtin(String),
    /// An OBJ file.
    Obj(PathBuf),
    /// Several OBJ files (or built-ins) merged into one scene: a data set plus the lights
    /// a user adds in a file of their own, without editing the data.
    Many(Vec<Source>),
}

impl Source {
    /// A built-in name if it is one, else a file path.
    pub fn parse(s: &str) -> Source {
        if builtin::NAMES.contains(&s) {
            Source::Builtin(s.to_string())
        } else {
            Source::Obj(PathBuf::from(s))
        }
    }

    /// One source per argument; several are merged.
    pub fn parse_all<S: AsRef<str>>(args: &[S]) -> Source {
        match args {
            [one] => Source::parse(one.as_ref()),
            many => Source::Many(many.iter().map(|s| Source::parse(s.as_ref())).collect()),
        }
    }

    /// Loads the scene (not yet validated).
    pub fn load(&self) -> Result<(Scene, Vec<Warning>)> {
        match self {
            Source::Many(list) => {
                let mut scene: Option<Scene> = None;
                let mut warnings = Vec::new();
                for s in list {
                    let (next, w) = s.load()?;
                    warnings.extend(w);
                    scene = Some(match scene {
                        None => next,
                        Some(acc) => acc.merge(next),
                    });
                }
                let mut scene = scene.ok_or_else(|| Error::Setting("no scene given".into()))?;
                // Several files of one data set: name the run after their folder.
                if let Some(Source::Obj(first)) = list.first() {
                    if let Some(dir) = first.canonicalize().ok().and_then(|p| {
                        p.parent()
                            .and_then(|d| d.file_name())
                            .map(|n| n.to_string_lossy().to_string())
                    }) {
                        scene.name = dir;
                    }
                }
                Ok((scene, warnings))
            }
            Source::Builtin(name) => Ok((builtin::builtin(name)?, Vec::new())),
            Source::Obj(p) => {
                let ext = p.extension().map(|e| e.to_string_lossy().to_lowercase());
                match ext.as_deref() {
                    Some("obj") => obj::load_obj(p),
                    Some("xml") => crate::scene::mitsuba::load_mitsuba(p),
                    _ if !p.exists() => Err(Error::input(
                        p.display().to_string(),
                        format!(
                            "no such file, and not a built-in scene (built-in: {})",
                            builtin::NAMES.join(", ")
                        ),
                    )),
                    _ => Err(Error::input(
                        p.display().to_string(),
                        "unsupported scene format; use a Wavefront .obj file (with its .mtl) or a Mitsuba scene .xml",
                    )),
                }
            }
        }
    }
}

/// Progress events.
#[derive(Clone, Debug)]
pub enum Event {
    /// A stage starts; `total` work units (0 when unknown).
    Stage {
        /// Stage name.
        name: &'static str,
        /// Work units.
        total: u64,
    },
    /// Work units done in the current stage.
    Advance(u64),
    /// Solver iteration and residual.
    Residual(usize, f64),
    /// A warning for the user.
    Warning(String),
    /// What the current stage is doing (shown next to its bar).
    Status(String),
}

/// Everything a run produced.
pub struct Outcome {
    /// The validated scene.
    pub scene: Scene,
    /// The patches.
    pub mesh: PatchMesh,
    /// The solution.
    pub solution: Solution,
    /// The image, if rendered.
    pub image: Option<Image>,
    /// Camera used for the image.
    pub camera: Camera,
    /// Exposure scale used for the PNG and the glTF vertex colours.
    pub exposure_scale: f64,
    /// The report.
    pub report: Report,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Images of `settings.extra_cameras`, rendered from the same solution.
    pub extra_images: Vec<Image>,
}

/// Loads and runs.
pub fn run_source(
    source: &Source,
    settings: &Settings,
    progress: &(dyn Fn(Event) + Sync),
) -> Result<Outcome> {
    let t = Instant::now();
    let (scene, warnings) = source.load()?;
    for w in &warnings {
        progress(Event::Warning(w.0.clone()));
    }
    let load = t.elapsed().as_secs_f64();
    let mut out = run_timed(scene, settings, progress, load)?;
    out.warnings.splice(0..0, warnings.into_iter().map(|w| w.0));
    out.report.warnings = out.warnings.clone();
    Ok(out)
}

/// Runs on an already loaded scene.
pub fn run(
    scene: Scene,
    settings: &Settings,
    progress: &(dyn Fn(Event) + Sync),
) -> Result<Outcome> {
    run_timed(scene, settings, progress, 0.0)
}

fn run_timed(
    scene: Scene,
    settings: &Settings,
    progress: &(dyn Fn(Event) + Sync),
    load_s: f64,
) -> Result<Outcome> {
    settings.validate()?;
    let t = Instant::now();
    let (scene, warnings) = scene.validate()?;
    let mut warnings: Vec<String> = warnings.into_iter().map(|w| w.0).collect();
    for w in &warnings {
        progress(Event::Warning(w.clone()));
    }
    let load_s = load_s + t.elapsed().as_secs_f64();

    let (lo, hi) = scene.bounds();
    let scale = (hi - lo).length();
    let (mesh, solution, mesh_s, ff_s, solve_s, hierarchy) =
        if settings.solver == Solver::Hierarchical {
            solve_hierarchical(&scene, settings, progress, &mut warnings)?
        } else {
            let (mesh, solution, mesh_s, ff_s, solve_s) =
                solve_on_patches(&scene, settings, progress, &mut warnings, scale)?;
            (mesh, solution, mesh_s, ff_s, solve_s, None)
        };
    let n = mesh.patches.len();
    if solution.residual
        > settings
            .solve
            .tolerance
            .min(settings.hierarchy.solve_tolerance)
    {
        let w = format!(
            "the solver stopped after {} iterations at residual {:.3e}, above the tolerance {:.1e}",
            solution.iterations, solution.residual, settings.solve.tolerance
        );
        progress(Event::Warning(w.clone()));
        warnings.push(w);
    }

    let t = Instant::now();
    let mut view = SceneView::new(&mesh, &solution, settings.two_sided, scale)
        .with_materials(&scene.materials);
    if settings.display == render::Display::Gather && settings.sampling.node_gather_rays > 0 {
        view.node_indirect = Some(render::gather::node_indirect(
            &view,
            settings.sampling.node_gather_rays,
            settings.seed,
        ));
    }
    let mut camera = settings
        .camera
        .clone()
        .or_else(|| scene.camera.clone())
        .unwrap_or_else(|| Camera::framing(lo, hi, 512, 512));
    if let Some(w) = settings.width {
        camera.width = w;
    }
    if let Some(h) = settings.height {
        camera.height = h;
    }
    camera.validate("camera")?;
    let (image, cache_stats) = if settings.render {
        progress(Event::Stage {
            name: "render",
            total: camera.height as u64,
        });
        let (image, stats) = render::render_image_with_stats(
            &view,
            &camera,
            settings.display,
            settings.spp,
            &settings.sampling,
            settings.seed,
            &|d| progress(Event::Advance(d as u64)),
        );
        (Some(image), stats)
    } else {
        (None, None)
    };
    let exposure_scale = match (settings.exposure_scale, &image) {
        (Some(s), _) => s,
        (None, Some(img)) => render::tonemap::auto_exposure(img, settings.exposure_ev),
        (None, None) => 1.0,
    };
    let mut extra_images = Vec::new();
    let mut extra_views = Vec::new();
    for (k, cam) in settings.extra_cameras.iter().enumerate() {
        cam.validate(&format!("extra camera {}", k + 1))?;
        let t = Instant::now();
        progress(Event::Stage {
            name: "render view",
            total: cam.height as u64,
        });
        extra_images.push(render::render_image(
            &view,
            cam,
            settings.display,
            settings.spp,
            &settings.sampling,
            settings.seed,
            &|d| progress(Event::Advance(d as u64)),
        ));
        extra_views.push(crate::export::report::ExtraView {
            camera: cam.clone(),
            render_s: t.elapsed().as_secs_f64(),
        });
    }
    let mut probes = Vec::new();
    for p in &settings.probes {
        let v = view
            .probe(DVec3::from(p.p), DVec3::from(p.n))
            .ok_or_else(|| {
                Error::Setting(format!(
                "probe '{}' at {:?} with normal {:?} is not on a front-facing surface of the scene",
                p.name, p.p, p.n
            ))
            })?;
        probes.push(ProbeReport {
            name: p.name.clone(),
            p: p.p,
            n: p.n,
            irradiance: v.irradiance.to_array(),
            radiosity: v.radiosity.to_array(),
        });
    }
    let render_s = t.elapsed().as_secs_f64();

    let emitted = solve::emitted_power(&mesh);
    let absorbed = solve::absorbed_front(&mesh, &solution.irradiance) + solution.back_absorbed_w;
    let groups = group_report(&scene, &mesh, &solution);
    let report = Report {
        format_version: 1,
        scene: scene.name.clone(),
        patches: n,
        settings: settings.clone(),
        timings_s: Timings {
            load: load_s,
            mesh: mesh_s,
            form_factors: ff_s,
            solve: solve_s,
            render: render_s,
        },
        energy: Energy {
            emitted_w: emitted.to_array(),
            absorbed_w: absorbed.to_array(),
            escaped_w: solution.escaped_w.to_array(),
            unshot_w: solution.unshot_w.to_array(),
        },
        solver: crate::export::report::SolverReport {
            iterations: solution.iterations,
            residual: solution.residual,
            ambient: solution.ambient.to_array(),
        },
        display: settings.display,
        exposure_scale,
        camera: camera.clone(),
        groups,
        probes,
        warnings: warnings.clone(),
        extra_views,
        hierarchy,
        irradiance_cache: cache_stats,
    };
    Ok(Outcome {
        scene,
        mesh,
        solution,
        image,
        camera,
        exposure_scale,
        report,
        warnings,
        extra_images,
    })
}

/// Mesh, solution and stage times.
type Solved = (PatchMesh, Solution, f64, f64, f64);

/// The patch-based solvers: subdivide, then matrix gathering or shooting.
fn solve_on_patches(
    scene: &Scene,
    settings: &Settings,
    progress: &(dyn Fn(Event) + Sync),
    warnings: &mut Vec<String>,
    scale: f64,
) -> Result<Solved> {
    let t = Instant::now();
    progress(Event::Stage {
        name: "mesh",
        total: 0,
    });
    let target = match (settings.patch_size, settings.patches) {
        (Some(h), _) => Subdivision::PatchSize(h),
        (None, Some(n)) => Subdivision::Budget(n),
        (None, None) => Subdivision::Budget(1000),
    };
    let mut mesh = mesh::discretize(scene, target)?;
    if let Subdivision::Budget(b) = target {
        if mesh.patches.len() > b + b / 2 {
            let w = format!(
                "the patch budget {b} is below what the input needs (at least one patch per polygon): {} patches",
                mesh.patches.len()
            );
            progress(Event::Warning(w.clone()));
            warnings.push(w);
        }
    }
    if settings.two_sided {
        mesh.make_two_sided();
    }
    let occluders = Bvh::build(&mesh::triangulate(scene));
    let mesh_s = t.elapsed().as_secs_f64();
    let n = mesh.patches.len();

    let ctx = Context {
        mesh: &mesh,
        occluders: &occluders,
        scale,
        seed: settings.seed,
        two_sided: settings.two_sided,
    };
    let t = Instant::now();
    let matrix = if settings.solver.needs_matrix() {
        let need = FormFactorMatrix::bytes_for(n);
        if need > settings.memory_budget_bytes as u128 {
            return Err(Error::Budget(format!(
                "the form-factor matrix for {n} patches needs {:.2} GiB, more than the memory budget of {:.2} GiB; \
                 use --solver shooting (progressive refinement stores no matrix), fewer patches (--patches), or a larger --memory-budget",
                need as f64 / (1u64 << 30) as f64,
                settings.memory_budget_bytes as f64 / (1u64 << 30) as f64
            )));
        }
        progress(Event::Stage {
            name: "form factors",
            total: n as u64,
        });
        Some(FormFactorMatrix::compute(
            settings.form_factors,
            &ctx,
            &|d| progress(Event::Advance(d as u64)),
        ))
    } else {
        None
    };
    let ff_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress(Event::Stage {
        name: "solve",
        total: 0,
    });
    let report_residual = |it: usize, r: f64| progress(Event::Residual(it, r));
    let solution = match (settings.solver, &matrix) {
        (Solver::Jacobi, Some(m)) => {
            solve::gathering::solve(&mesh, m, &settings.solve, false, &report_residual)
        }
        (Solver::GaussSeidel, Some(m)) => {
            solve::gathering::solve(&mesh, m, &settings.solve, true, &report_residual)
        }
        _ => solve::shooting::solve(
            &mesh,
            settings.form_factors,
            &ctx,
            &settings.solve,
            &report_residual,
        ),
    };
    drop(matrix);
    let solve_s = t.elapsed().as_secs_f64();
    Ok((mesh, solution, mesh_s, ff_s, solve_s))
}

/// The hierarchical solver: it makes the patches (its leaf elements) while it solves.
#[allow(clippy::type_complexity)]
fn solve_hierarchical(
    scene: &Scene,
    settings: &Settings,
    progress: &(dyn Fn(Event) + Sync),
    warnings: &mut Vec<String>,
) -> Result<(PatchMesh, Solution, f64, f64, f64, Option<HierarchyStats>)> {
    use crate::solve::hierarchical::{self, HierarchyError, HierarchyEvent};
    let t = Instant::now();
    progress(Event::Stage {
        name: "mesh",
        total: 0,
    });
    let occluders = Bvh::build(&mesh::triangulate(scene));
    let mesh_s = t.elapsed().as_secs_f64();
    progress(Event::Stage {
        name: "refine links",
        total: 0,
    });
    let stage = std::sync::Mutex::new(0u8);
    let on_event = |e: HierarchyEvent| match e {
        HierarchyEvent::Refine {
            pass,
            pending,
            links,
            elements,
        } => {
            let mut s = stage.lock().unwrap();
            if *s != 1 {
                *s = 1;
                progress(Event::Stage {
                    name: "refine links",
                    total: 0,
                });
            }
            progress(Event::Status(format!(
                "pass {pass}: {pending} pairs to decide, {links} links, {elements} elements"
            )));
        }
        HierarchyEvent::Sweep(it, r) => {
            let mut s = stage.lock().unwrap();
            if *s != 2 {
                *s = 2;
                progress(Event::Stage {
                    name: "sweeps",
                    total: 0,
                });
            }
            progress(Event::Residual(it, r));
        }
        HierarchyEvent::Coarsen(tol) => progress(Event::Warning(format!(
            "the element tree and links exceed the memory budget: restarting at tolerance {tol:.1e}"
        ))),
    };
    let mut hs = settings.hierarchy;
    hs.solve_tolerance = hs.solve_tolerance.min(settings.solve.tolerance);
    // The oracle decides the elements; a patch size still bounds how small they get.
    if let (Some(h), true) = (settings.patch_size, hs.min_area == 0.0) {
        hs.min_area = h * h;
    }
    if settings.patches.is_some() {
        let w = "the patch budget (--patches) is ignored by the hierarchical solver: the tolerance decides the elements (--tolerance, --min-element-area, --patch-size as the smallest edge)".to_string();
        progress(Event::Warning(w.clone()));
        warnings.push(w);
    }
    let sol = hierarchical::solve(
        scene,
        &occluders,
        &hs,
        settings.seed,
        settings.memory_budget_bytes,
        &on_event,
    )
    .map_err(|e| match e {
        HierarchyError::Memory(m) => Error::Budget(m),
    })?;
    if sol.stats.tolerance > settings.hierarchy.tolerance {
        warnings.push(format!(
            "the memory budget forced the hierarchical tolerance from {:.1e} to {:.1e}",
            settings.hierarchy.tolerance, sol.stats.tolerance
        ));
    }
    let t = Instant::now();
    let leaves = sol.leaves.len();
    let mesh = mesh::from_patches(scene, sol.leaves, sol.typical_edge);
    if mesh.patches.len() != leaves {
        return Err(Error::Setting(format!(
            "internal: {} of {leaves} leaf elements were degenerate",
            leaves - mesh.patches.len()
        )));
    }
    let mesh_s = mesh_s + t.elapsed().as_secs_f64();
    let solution = Solution {
        radiosity: sol.radiosity,
        irradiance: sol.irradiance,
        iterations: sol.stats.sweeps,
        residual: sol.residual,
        escaped_w: sol.lost_w,
        back_absorbed_w: DVec3::ZERO,
        unshot_w: DVec3::ZERO,
        ambient: DVec3::ZERO,
    };
    let (ff_s, solve_s) = (sol.stats.refine_s, sol.stats.sweep_s);
    Ok((mesh, solution, mesh_s, ff_s, solve_s, Some(sol.stats)))
}

/// Area-weighted means of B and E per group over the front patches.
pub fn group_report(scene: &Scene, mesh: &PatchMesh, solution: &Solution) -> Vec<GroupReport> {
    let g = scene.groups.len();
    let mut area = vec![0.0; g];
    let mut b = vec![DVec3::ZERO; g];
    let mut e = vec![DVec3::ZERO; g];
    let mut mat_area: Vec<Vec<f64>> = vec![vec![0.0; scene.materials.len()]; g];
    for (i, p) in mesh.patches.iter().enumerate().take(mesh.front_patches) {
        let k = p.group as usize;
        area[k] += p.area;
        b[k] += solution.radiosity[i] * p.area;
        e[k] += solution.irradiance[i] * p.area;
        mat_area[k][p.material as usize] += p.area;
    }
    (0..g)
        .filter(|&k| area[k] > 0.0)
        .map(|k| {
            let m = (0..scene.materials.len())
                .max_by(|&x, &y| mat_area[k][x].total_cmp(&mat_area[k][y]))
                .unwrap_or(0);
            GroupReport {
                name: scene.groups[k].clone(),
                material: scene.materials[m].name.clone(),
                area_m2: area[k],
                radiosity: (b[k] / area[k]).to_array(),
                irradiance: (e[k] / area[k]).to_array(),
            }
        })
        .collect()
}
