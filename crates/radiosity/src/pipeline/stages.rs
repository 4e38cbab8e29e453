//! The stages of a run as plain functions with named results, so that the pipeline, the
//! benchmarks and embedders chain the same code:
//!
//! - [`prepare`]: validated settings and scene ([`Prepared`]);
//! - [`solve()`]: patches and their solution ([`SolvedPatches`]), dispatching on [`Solver`] in one
//!   `match`; its parts [`discretize`], [`occluders`], [`form_factor_matrix`] and
//!   [`solve_on_mesh`] are public for callers that time or reuse them (the bench);
//! - [`render()`]: the images, probe values and exposure ([`Rendered`]);
//! - [`report()`]: the JSON report of a run.
//!
//! Nothing here reads or writes files; progress and warnings go through the `progress`
//! callback, and every warning is also returned so the report can list it.

use super::Event;
use crate::accel::Bvh;
use crate::error::{Error, Result};
use crate::export::report::{
    Energy, ExtraView, GroupReport, ProbeReport, Report, SolverReport, Timings,
};
use crate::formfactor::{Context, FormFactorMatrix, Method};
use crate::mesh::{self, PatchMesh, Subdivision};
use crate::render::{self, CacheStats, Image, SceneView};
use crate::scene::luminaire::Luminaire;
use crate::scene::{Camera, Scene};
use crate::settings::{MeshSettings, Settings};
use crate::solve::hierarchical::HierarchyStats;
use crate::solve::{self, Solution, Solver};
use glam::DVec3;
use std::time::Instant;

/// Progress callback of every stage.
pub type Progress<'a> = &'a (dyn Fn(Event) + Sync);

fn warn(progress: Progress, warnings: &mut Vec<String>, w: String) {
    progress(Event::Warning(w.clone()));
    warnings.push(w);
}

/// A validated scene, ready to solve.
pub struct Prepared {
    /// The scene after [`Scene::validate`].
    pub scene: Scene,
    /// What validation dropped or changed.
    pub warnings: Vec<String>,
    /// Seconds spent validating.
    pub validate_s: f64,
}

/// Validates the settings, then the scene (the one boundary: later stages see valid data).
pub fn prepare(scene: Scene, settings: &Settings, progress: Progress) -> Result<Prepared> {
    settings.validate()?;
    let t = Instant::now();
    let (scene, warnings) = scene.validate_with(settings.mesh.orient_faces)?;
    let warnings: Vec<String> = warnings.into_iter().map(|w| w.0).collect();
    for w in &warnings {
        progress(Event::Warning(w.clone()));
    }
    Ok(Prepared {
        scene,
        warnings,
        validate_s: t.elapsed().as_secs_f64(),
    })
}

/// The solved scene: patches and their radiosity.
pub struct SolvedPatches {
    /// The patches (for the hierarchical solver: its leaf elements).
    pub mesh: PatchMesh,
    /// B and E per patch, and the power bookkeeping.
    pub solution: Solution,
    /// Seconds: subdivision and BVH build.
    pub mesh_s: f64,
    /// Seconds: the form-factor matrix (the hierarchical solver: link refinement).
    pub form_factors_s: f64,
    /// Seconds: the solver (the hierarchical solver: its sweeps).
    pub solve_s: f64,
    /// The hierarchical solver's statistics.
    pub hierarchy: Option<HierarchyStats>,
    /// Warnings of this stage (also sent through `progress`).
    pub warnings: Vec<String>,
}

/// The scene's luminaires in the run's unit (W/sr, or cd with `measure.photometric`): what
/// the solvers, the displays and the meter evaluate.
pub fn luminaires(scene: &Scene, settings: &Settings) -> Vec<Luminaire> {
    crate::scene::luminaire::in_run_units(&scene.luminaires, settings.measure.photometric)
}

/// Adds the luminaires' flux that reaches no front side to the solution's bookkeeping:
/// escaped, or absorbed by black back sides (`solve::first_shot::escape`); warns about a
/// luminaire that lights (almost) nothing, enclosed in geometry or facing away from the scene.
fn luminaire_bookkeeping(
    solution: &mut Solution,
    lums: &[Luminaire],
    occluders: &Bvh,
    settings: &Settings,
    progress: Progress,
    warnings: &mut Vec<String>,
) {
    if lums.is_empty() {
        return;
    }
    let splits = solve::first_shot::escape(lums, occluders, settings.mesh.two_sided, settings.seed);
    for (l, s) in lums.iter().zip(&splits) {
        solution.escaped_w += s.escaped;
        solution.back_absorbed_w += s.back;
        let all = (s.front + s.back + s.escaped).element_sum();
        if all > 0.0 && s.front.element_sum() < 0.01 * all {
            warn(
                progress,
                warnings,
                format!(
                    "{}: less than 1 % of its flux reaches a front surface ({:.0} % a black back side, {:.0} % nothing): is it inside an object, or behind the surfaces it should light? Move it, or use `mesh.two_sided`",
                    l.origin,
                    100.0 * s.back.element_sum() / all,
                    100.0 * s.escaped.element_sum() / all
                ),
            );
        }
    }
}

/// The scene's diagonal: the length scale of ray offsets.
pub fn scale(scene: &Scene) -> f64 {
    let (lo, hi) = scene.bounds();
    (hi - lo).length()
}

/// Solves a prepared scene with `settings.solver`.
pub fn solve(scene: &Scene, settings: &Settings, progress: Progress) -> Result<SolvedPatches> {
    let mut solved = match &settings.solver {
        Solver::Hierarchical(h) => solve_hierarchical(scene, settings, h, progress)?,
        _ => solve_on_patches(scene, settings, progress)?,
    };
    check_solution(&solved.solution, &settings.solver)?;
    let solution = &solved.solution;
    let tolerance = settings.solver.stopping_tolerance();
    if solution.residual > tolerance {
        let w = format!(
            "the solver stopped after {} iterations at residual {:.3e}, above the tolerance {:.1e}",
            solution.iterations, solution.residual, tolerance
        );
        warn(progress, &mut solved.warnings, w);
    }
    Ok(solved)
}

/// The guard after the solve: every B and E, and the power bookkeeping, finite. A NaN here
/// would spread silently through the node interpolation into every image, the .glb and the
/// report, so it is an internal error naming how much is affected (one pass: cheap).
fn check_solution(solution: &Solution, solver: &Solver) -> Result<()> {
    let (what, one) = if matches!(solver, Solver::Hierarchical(_)) {
        ("leaf elements", "element")
    } else {
        ("patches", "patch")
    };
    let bad =
        |i: &usize| !(solution.radiosity[*i].is_finite() && solution.irradiance[*i].is_finite());
    let n = solution.radiosity.len().min(solution.irradiance.len());
    if let Some((i, count)) = first_bad(n, bad) {
        return Err(Error::internal(
            "solve",
            format!(
                "{count} of {n} {what} have a non-finite radiosity B or irradiance E (first: {one} {i}, B = {}, E = {})",
                solution.radiosity[i], solution.irradiance[i]
            ),
        ));
    }
    let power = [
        ("escaped power", solution.escaped_w),
        ("back-absorbed power", solution.back_absorbed_w),
        ("unshot power", solution.unshot_w),
        ("ambient radiosity", solution.ambient),
    ];
    if let Some((name, v)) = power.iter().find(|(_, v)| !v.is_finite()) {
        return Err(Error::internal(
            "solve",
            format!("the {name} of the solution is not finite ({v})"),
        ));
    }
    Ok(())
}

/// Subdivides the scene into patches as `settings` say (two-sided twins included); warns
/// when the budget is below one patch per polygon.
pub fn discretize(
    scene: &Scene,
    settings: &MeshSettings,
    progress: Progress,
    warnings: &mut Vec<String>,
) -> Result<PatchMesh> {
    let target = match (settings.patch_size, settings.patches) {
        (Some(h), _) => Subdivision::PatchSize(h),
        (None, Some(n)) => Subdivision::Budget(n),
        (None, None) => Subdivision::Budget(1000),
    };
    let mut mesh = mesh::discretize(scene, target)?;
    if let Subdivision::Budget(b) = target {
        if mesh.patches.len() > b + b / 2 {
            warn(
                progress,
                warnings,
                format!(
                    "the patch budget {b} is below what the input needs (at least one patch per polygon): {} patches; set `mesh.patches` to at least that",
                    mesh.patches.len()
                ),
            );
        }
    }
    if settings.two_sided {
        mesh.make_two_sided();
    }
    Ok(mesh)
}

/// The occluders every visibility test uses: a BVH over the scene's input triangles.
pub fn occluders(scene: &Scene) -> Bvh {
    Bvh::build(&mesh::triangulate(scene))
}

/// The full form-factor matrix, refused when it would exceed `memory_budget_bytes`.
pub fn form_factor_matrix(
    method: Method,
    ctx: &Context,
    memory_budget_bytes: u64,
    progress: Progress,
) -> Result<FormFactorMatrix> {
    let n = ctx.mesh.patches.len();
    let need = FormFactorMatrix::bytes_for(n);
    if need > memory_budget_bytes as u128 {
        return Err(Error::Budget(format!(
            "the form-factor matrix for {n} patches needs {:.2} GiB, more than the memory budget of {:.2} GiB; \
             use `solver` shooting (progressive refinement stores no matrix), fewer patches (`mesh.patches`), or a larger `memory_budget_bytes`",
            need as f64 / (1u64 << 30) as f64,
            memory_budget_bytes as f64 / (1u64 << 30) as f64
        )));
    }
    progress(Event::Stage {
        name: "form factors",
        total: n as u64,
    });
    Ok(FormFactorMatrix::compute(method, ctx, &|d| {
        progress(Event::Advance(d as u64))
    }))
}

/// Runs a patch solver on `ctx.mesh`: Jacobi or Gauss-Seidel over `matrix` (which they need),
/// or shooting with `method` (which needs none). `progress(iteration, residual)`.
///
/// # Panics
/// If a matrix solver gets no matrix, or `solver` is hierarchical (callers dispatch with
/// [`Solver::needs_matrix`]; [`solve()`] does).
pub fn solve_on_mesh(
    solver: &Solver,
    method: Method,
    ctx: &Context,
    matrix: Option<&FormFactorMatrix>,
    progress: &(dyn Fn(usize, f64) + Sync),
) -> Solution {
    match (solver, matrix) {
        (Solver::Jacobi(s), Some(m)) => solve::gathering::solve(ctx.mesh, m, s, false, progress),
        (Solver::GaussSeidel(s), Some(m)) => {
            solve::gathering::solve(ctx.mesh, m, s, true, progress)
        }
        (Solver::Shooting(s), _) => solve::shooting::solve(ctx.mesh, method, ctx, s, progress),
        (Solver::Jacobi(_) | Solver::GaussSeidel(_), None) => {
            panic!("the matrix solvers need the form-factor matrix")
        }
        (Solver::Hierarchical(_), _) => {
            panic!("the hierarchical solver makes its own elements: use pipeline::stages::solve")
        }
    }
}

/// The patch-based solvers: subdivide, then matrix gathering or shooting.
fn solve_on_patches(
    scene: &Scene,
    settings: &Settings,
    progress: Progress,
) -> Result<SolvedPatches> {
    let mut warnings = Vec::new();
    let t = Instant::now();
    progress(Event::Stage {
        name: "mesh",
        total: 0,
    });
    let mut mesh = discretize(scene, &settings.mesh, progress, &mut warnings)?;
    let occluders = occluders(scene);
    let lums = luminaires(scene, settings);
    mesh.direct = solve::first_shot::patches(&mesh, &lums, &occluders, scale(scene), settings.seed);
    let mesh_s = t.elapsed().as_secs_f64();

    let ctx = Context {
        mesh: &mesh,
        occluders: &occluders,
        scale: scale(scene),
        seed: settings.seed,
        two_sided: settings.mesh.two_sided,
    };
    let t = Instant::now();
    let matrix = if settings.solver.needs_matrix() {
        Some(form_factor_matrix(
            settings.form_factors,
            &ctx,
            settings.memory_budget_bytes,
            progress,
        )?)
    } else {
        None
    };
    let form_factors_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress(Event::Stage {
        name: "solve",
        total: 0,
    });
    let mut solution = solve_on_mesh(
        &settings.solver,
        settings.form_factors,
        &ctx,
        matrix.as_ref(),
        &|it, r| progress(Event::Residual(it, r)),
    );
    drop(matrix);
    luminaire_bookkeeping(
        &mut solution,
        &lums,
        &occluders,
        settings,
        progress,
        &mut warnings,
    );
    let solve_s = t.elapsed().as_secs_f64();
    Ok(SolvedPatches {
        mesh,
        solution,
        mesh_s,
        form_factors_s,
        solve_s,
        hierarchy: None,
        warnings,
    })
}

/// The hierarchical solver: it makes the patches (its leaf elements) while it solves.
fn solve_hierarchical(
    scene: &Scene,
    settings: &Settings,
    hierarchy: &crate::solve::hierarchical::HierarchySettings,
    progress: Progress,
) -> Result<SolvedPatches> {
    use crate::solve::hierarchical::{self, HierarchyError, HierarchyEvent};
    let mut warnings = Vec::new();
    let t = Instant::now();
    progress(Event::Stage {
        name: "mesh",
        total: 0,
    });
    let occluders = occluders(scene);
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
            let mut s = stage.lock().unwrap_or_else(|p| p.into_inner());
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
            let mut s = stage.lock().unwrap_or_else(|p| p.into_inner());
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
    let mut hs = *hierarchy;
    // The oracle decides the elements; a patch size still bounds how small they get.
    if let (Some(h), true) = (settings.mesh.patch_size, hs.min_area == 0.0) {
        hs.min_area = h * h;
    }
    if settings.mesh.patches.is_some() {
        warn(
            progress,
            &mut warnings,
            "the patch budget (`mesh.patches`) is ignored by the hierarchical solver: the tolerance decides the elements (`solver.tolerance`, `solver.min_area`, `mesh.patch_size` as the smallest edge)".to_string(),
        );
    }
    let lums = luminaires(scene, settings);
    let sol = hierarchical::solve(
        scene,
        &lums,
        &occluders,
        &hs,
        settings.mesh.two_sided,
        settings.seed,
        settings.memory_budget_bytes,
        &on_event,
    )
    .map_err(|e| match e {
        HierarchyError::Memory(m) => Error::Budget(m),
    })?;
    if sol.stats.tolerance > hierarchy.tolerance {
        warnings.push(format!(
            "the memory budget forced the hierarchical tolerance from {:.1e} to {:.1e}",
            hierarchy.tolerance, sol.stats.tolerance
        ));
    }
    let t = Instant::now();
    let (form_factors_s, solve_s) = (sol.stats.refine_s, sol.stats.sweep_s);
    let two_sided = settings.mesh.two_sided;
    let scene_scale = scale(scene);
    let sampling = render::regather::RegatherSettings::default();
    // The corrections' time is the solver's (`solve_s`), the rest of into_mesh the mesh's.
    let gather_s = std::sync::Mutex::new(0.0f64);
    let gather = |mesh: &PatchMesh, solution: &Solution, k: usize| {
        progress(Event::Stage {
            name: "gather corrections",
            total: 0,
        });
        progress(Event::Status(format!(
            "correction {} of {}",
            k + 1,
            hs.gather_corrections
        )));
        let t = Instant::now();
        let g = render::regather::gather(
            mesh,
            solution,
            &lums,
            two_sided,
            scene_scale,
            &sampling,
            settings.seed,
            k,
        );
        *gather_s.lock().unwrap_or_else(|p| p.into_inner()) += t.elapsed().as_secs_f64();
        g
    };
    if sol.stats.corrections_skipped {
        warn(
            progress,
            &mut warnings,
            "the ray-cast corrections (`solver.gather_corrections`) do not fit the memory budget beside the solver's links and were skipped: the solution is the links' alone, a few per cent too dark among occluders; raise `memory_budget_bytes` or the `solver.tolerance`".to_string(),
        );
    }
    let (mesh, mut solution, stats) = sol.into_mesh(scene, Some(&gather))?;
    luminaire_bookkeeping(
        &mut solution,
        &lums,
        &occluders,
        settings,
        progress,
        &mut warnings,
    );
    let gather_s = *gather_s.lock().unwrap_or_else(|p| p.into_inner());
    let mesh_s = mesh_s + t.elapsed().as_secs_f64() - gather_s;
    let solve_s = solve_s + gather_s;
    Ok(SolvedPatches {
        mesh,
        solution,
        mesh_s,
        form_factors_s,
        solve_s,
        hierarchy: Some(stats),
        warnings,
    })
}

/// What rendering produced.
pub struct Rendered {
    /// The image (None when `settings.render.enabled` is false).
    pub image: Option<Image>,
    /// Its camera.
    pub camera: Camera,
    /// Exposure scale of the PNG and the glTF vertex colours.
    pub exposure_scale: f64,
    /// The first image's irradiance cache, when it had one.
    pub cache_stats: Option<CacheStats>,
    /// Images of `settings.render.extra_cameras`, from the same solution.
    pub extra_images: Vec<Image>,
    /// Their cameras and times.
    pub extra_views: Vec<ExtraView>,
    /// Values at `settings.probes`.
    pub probes: Vec<ProbeReport>,
    /// The grids of `settings.measure.grids`.
    pub grids: Vec<crate::measure::GridResult>,
    /// Measured group means, per group (`settings.measure.group_points`).
    pub group_means: Vec<Option<crate::measure::GroupMean>>,
    /// Seconds for all of it.
    pub render_s: f64,
}

/// The view rendering samples: a BVH over the patches, the materials for per-pixel textures,
/// the node gather when the settings ask for it.
pub fn scene_view<'a>(
    scene: &'a Scene,
    mesh: &'a PatchMesh,
    solution: &Solution,
    settings: &Settings,
) -> SceneView<'a> {
    let r = &settings.render;
    let mut view = SceneView::new(mesh, solution, settings.mesh.two_sided, scale(scene))
        .with_materials(&scene.materials)
        .with_luminaires(luminaires(scene, settings));
    if r.display == render::Display::Gather && r.sampling.node_gather_rays > 0 {
        view.node_indirect = Some(render::gather::node_indirect(
            &view,
            r.sampling.node_gather_rays,
            settings.seed,
        ));
    }
    view
}

/// The camera of the image: the settings' (or the scene's, or a framing of its bounds), with
/// the width and height overrides.
pub fn camera(scene: &Scene, settings: &Settings) -> Result<Camera> {
    let (lo, hi) = scene.bounds();
    let r = &settings.render;
    let mut camera = r
        .camera
        .clone()
        .or_else(|| scene.camera.clone())
        .unwrap_or_else(|| Camera::framing(lo, hi, 512, 512));
    if let Some(w) = r.width {
        camera.width = w;
    }
    if let Some(h) = r.height {
        camera.height = h;
    }
    camera.validate("camera")?;
    Ok(camera)
}

/// Renders one image of `view` from `camera` with `settings.render` as the stage `stage`
/// (its progress bar), then checks every pixel (an internal error naming the image `which` if one is not finite):
/// the one way every image of a run, and of [`crate::Solved::render`], is made.
pub fn render_one(
    view: &SceneView,
    camera: &Camera,
    settings: &Settings,
    stage: &'static str,
    which: &str,
    progress: Progress,
) -> Result<(Image, Option<CacheStats>)> {
    let r = &settings.render;
    progress(Event::Stage {
        name: stage,
        total: camera.height as u64,
    });
    let (image, stats) = render::render_image_with_stats(
        view,
        camera,
        r.display,
        r.spp,
        &r.sampling,
        settings.seed,
        &|d| progress(Event::Advance(d as u64)),
    );
    check_image(&image, which)?;
    Ok((image, stats))
}

/// The exposure scale of the PNG and the glTF colours for `image`: the settings' fixed scale,
/// else the automatic exposure with `settings.output.exposure_ev`.
pub fn exposure_scale(image: &Image, settings: &Settings) -> f64 {
    let o = &settings.output;
    o.exposure_scale
        .unwrap_or_else(|| render::tonemap::auto_exposure(image, o.exposure_ev))
}

/// Renders the images and probes of a solved scene.
pub fn render(
    scene: &Scene,
    solved: &SolvedPatches,
    settings: &Settings,
    progress: Progress,
) -> Result<Rendered> {
    let t = Instant::now();
    let r = &settings.render;
    let view = scene_view(scene, &solved.mesh, &solved.solution, settings);
    check_nodes(&view)?;
    let camera = camera(scene, settings)?;
    let (image, cache_stats) = if r.enabled {
        let (image, stats) = render_one(&view, &camera, settings, "render", "the image", progress)?;
        (Some(image), stats)
    } else {
        (None, None)
    };
    let exposure_scale = image
        .as_ref()
        .map_or(settings.output.exposure_scale.unwrap_or(1.0), |img| {
            exposure_scale(img, settings)
        });
    let mut extra_images = Vec::new();
    let mut extra_views = Vec::new();
    for (k, cam) in r.extra_cameras.iter().enumerate() {
        cam.validate(&format!("extra camera {}", k + 1))?;
        let t = Instant::now();
        let which = format!("extra view {}", k + 2);
        let (image, _) = render_one(&view, cam, settings, "render view", &which, progress)?;
        extra_images.push(image);
        extra_views.push(ExtraView {
            camera: cam.clone(),
            render_s: t.elapsed().as_secs_f64(),
        });
    }
    // Probes, grids and group means: one progress bar over every point measured.
    let grid_points = crate::measure::all_grid_points(scene, settings)?;
    let mut has_front = vec![false; scene.groups.len()];
    let m = &solved.mesh;
    for p in m.patches.iter().take(m.front_patches) {
        if let Some(h) = has_front.get_mut(p.group as usize) {
            *h |= p.area > 0.0;
        }
    }
    let groups_with_area = has_front.iter().filter(|&&h| h).count() as u64;
    let total = settings.probes.len() as u64
        + grid_points.iter().map(|g| g.len() as u64).sum::<u64>()
        + groups_with_area * settings.measure.group_points as u64;
    if total > 0 {
        progress(Event::Stage {
            name: "measure",
            total,
        });
    }
    let advance = |n: u64| progress(Event::Advance(n));
    let probes = crate::measure::probes(&view, settings, &advance)?;
    let grids = crate::measure::grids(&view, settings, &grid_points, &advance)?;
    let group_means = crate::measure::group_means(scene, &view, settings, &advance);
    Ok(Rendered {
        image,
        camera,
        exposure_scale,
        cache_stats,
        extra_images,
        extra_views,
        probes,
        grids,
        group_means,
        render_s: t.elapsed().as_secs_f64(),
    })
}

/// The guard on the solution at the mesh nodes, which the smooth display, the gather's
/// lookups, the probes and the .glb interpolate: B, E, the reflected B and the node gather
/// finite at every node. The solution may be finite while a node is not (a NaN T-junction
/// anchor once did that, on Sibenik), so this is checked apart from the solve's guard; it runs
/// even when no image is rendered, since the probes and the .glb still read the nodes.
pub(crate) fn check_nodes(view: &SceneView) -> Result<()> {
    let fields = [
        view.radiosity_field(),
        view.irradiance_field(),
        view.reflected_field(),
    ];
    let bad = |k: &usize| {
        !(fields.iter().all(|f| f.nodes[*k].is_finite())
            && view
                .node_indirect
                .as_ref()
                .is_none_or(|v| v[*k].is_finite()))
    };
    let n = fields[0].nodes.len();
    match first_bad(n, bad) {
        Some((k, count)) => Err(Error::internal(
            "render",
            format!(
                "the solution interpolated to the mesh nodes is not finite at {count} of {n} nodes (first: node {k} at {})",
                view.mesh.nodes[k].position
            ),
        )),
        None => {
            for field in fields {
                if let Some((i, count)) = field.non_finite_patches() {
                    return Err(Error::internal(
                        "render",
                        format!(
                            "the smooth reconstruction is not finite on {count} of {} patches (first: patch {i} at {})",
                            view.mesh.patches.len(),
                            view.mesh.patches[i].centroid
                        ),
                    ));
                }
            }
            Ok(())
        }
    }
}

/// The first of `0..n` that is `bad` and how many are: one pass when none is (the guards'
/// usual case), the count only on the way to an error.
fn first_bad(n: usize, bad: impl Fn(&usize) -> bool) -> Option<(usize, usize)> {
    let first = (0..n).find(&bad)?;
    Some((first, (first..n).filter(&bad).count()))
}

/// The guard after rendering: a non-finite pixel is an internal error, never a black pixel in
/// the PNG (one pass over the pixels: cheap).
pub(crate) fn check_image(image: &Image, which: &str) -> Result<()> {
    let bad = |k: &usize| !image.pixels[*k].iter().all(|c| c.is_finite());
    let n = image.pixels.len();
    match first_bad(n, bad) {
        Some((k, count)) => Err(Error::internal(
            "render",
            format!(
                "{count} of {n} pixels of {which} are not finite (NaN or infinite; first at pixel ({}, {}))",
                k % image.width.max(1) as usize,
                k / image.width.max(1) as usize
            ),
        )),
        None => Ok(()),
    }
}

/// The report of a run.
pub fn report(
    scene: &Scene,
    solved: &SolvedPatches,
    rendered: &Rendered,
    settings: &Settings,
    load_s: f64,
    warnings: Vec<String>,
) -> Report {
    let (mesh, solution) = (&solved.mesh, &solved.solution);
    let emitted =
        solve::emitted_power(mesh) + solve::first_shot::flux(&luminaires(scene, settings));
    let absorbed = solve::absorbed_front(mesh, &solution.irradiance) + solution.back_absorbed_w;
    Report {
        format_version: crate::export::report::FORMAT_VERSION,
        scene: scene.name.clone(),
        patches: mesh.patches.len(),
        settings: settings.clone(),
        timings_s: Timings {
            load: load_s,
            mesh: solved.mesh_s,
            form_factors: solved.form_factors_s,
            solve: solved.solve_s,
            render: rendered.render_s,
        },
        energy: Energy {
            emitted_w: emitted.to_array(),
            absorbed_w: absorbed.to_array(),
            escaped_w: solution.escaped_w.to_array(),
            unshot_w: solution.unshot_w.to_array(),
        },
        solver: SolverReport {
            iterations: solution.iterations,
            residual: solution.residual,
            ambient: solution.ambient.to_array(),
        },
        display: settings.render.display,
        exposure_scale: rendered.exposure_scale,
        camera: rendered.camera.clone(),
        groups: group_report(scene, mesh, solution, &rendered.group_means),
        probes: rendered.probes.clone(),
        units: if settings.measure.photometric {
            "lux"
        } else {
            "W/m^2"
        }
        .into(),
        grids: rendered.grids.iter().map(|g| g.report.clone()).collect(),
        warnings,
        extra_views: rendered.extra_views.clone(),
        hierarchy: solved.hierarchy.clone(),
        irradiance_cache: rendered.cache_stats,
    }
}

/// Area-weighted means of B and E per group over the front patches.
/// With the measured means of [`crate::measure::group_means`] (per group; empty or None:
/// element averages only).
pub fn group_report(
    scene: &Scene,
    mesh: &PatchMesh,
    solution: &Solution,
    measured: &[Option<crate::measure::GroupMean>],
) -> Vec<GroupReport> {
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
                measured_irradiance: measured
                    .get(k)
                    .copied()
                    .flatten()
                    .map(|m| m.irradiance.to_array()),
                measured_irradiance_y: measured
                    .get(k)
                    .copied()
                    .flatten()
                    .map(|m| crate::render::meter::luminance(m.irradiance)),
                measured_error_y: measured.get(k).copied().flatten().map(|m| m.error_y),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solution(radiosity: Vec<DVec3>) -> Solution {
        Solution {
            irradiance: vec![DVec3::ONE; radiosity.len()],
            radiosity,
            iterations: 1,
            residual: 0.0,
            escaped_w: DVec3::ZERO,
            back_absorbed_w: DVec3::ZERO,
            unshot_w: DVec3::ZERO,
            ambient: DVec3::ZERO,
        }
    }

    /// A non-finite B is an internal error of the solve stage that counts the elements.
    #[test]
    fn a_non_finite_solution_is_an_internal_error() {
        let b = vec![DVec3::ONE, DVec3::new(1.0, f64::NAN, 0.0), DVec3::INFINITY];
        let e = check_solution(&solution(b), &Solver::default()).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, Error::Internal { stage: "solve", .. }), "{msg}");
        assert!(msg.contains("2 of 3 leaf elements"), "{msg}");
        let mut s = solution(vec![DVec3::ONE]);
        s.escaped_w.x = f64::NAN;
        let msg = check_solution(&s, &Solver::GAUSS_SEIDEL)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("escaped power"), "{msg}");
        assert!(check_solution(&solution(vec![DVec3::ONE; 4]), &Solver::default()).is_ok());
    }

    /// A non-finite pixel is an internal error of the render stage that counts the pixels.
    #[test]
    fn a_non_finite_pixel_is_an_internal_error() {
        let mut image = Image {
            width: 4,
            height: 2,
            pixels: vec![[0.5; 3]; 8],
        };
        assert!(check_image(&image, "the image").is_ok());
        image.pixels[6] = [0.0, f32::NAN, 0.0];
        image.pixels[7] = [f32::INFINITY, 0.0, 0.0];
        let e = check_image(&image, "the image").unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(
                e,
                Error::Internal {
                    stage: "render",
                    ..
                }
            ),
            "{msg}"
        );
        assert!(
            msg.contains("2 of 8 pixels of the image") && msg.contains("pixel (2, 1)"),
            "{msg}"
        );
    }
}
