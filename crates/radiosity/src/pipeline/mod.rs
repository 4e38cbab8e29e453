//! The whole run as one function: load -> validate -> discretize -> accelerate -> form factors
//! -> solve -> render -> probes -> report. The stages are plain functions in [`stages`], with
//! named results; [`run`] chains them. Progress goes through a callback; nothing is written
//! here (the caller hands the result to `export`).

pub mod stages;

use crate::error::Result;
use crate::export::report::Report;
use crate::mesh::PatchMesh;
use crate::render::Image;
pub use crate::scene::Source;
use crate::scene::{Camera, Scene};
use crate::settings::Settings;
use crate::solve::Solution;
use std::time::Instant;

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
    /// Images of `settings.render.extra_cameras`, rendered from the same solution.
    pub extra_images: Vec<Image>,
    /// The measured calculation grids (`settings.measure.grids`), for their files and plots.
    pub grids: Vec<crate::measure::GridResult>,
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
    let prepared = stages::prepare(scene, settings, progress)?;
    let load_s = load_s + prepared.validate_s;
    let scene = prepared.scene;
    let mut warnings = prepared.warnings;
    let solved = stages::solve(&scene, settings, progress)?;
    warnings.extend(solved.warnings.iter().cloned());
    let rendered = stages::render(&scene, &solved, settings, progress)?;
    let report = stages::report(
        &scene,
        &solved,
        &rendered,
        settings,
        load_s,
        warnings.clone(),
    );
    Ok(Outcome {
        scene,
        mesh: solved.mesh,
        solution: solved.solution,
        image: rendered.image,
        camera: rendered.camera,
        exposure_scale: rendered.exposure_scale,
        report,
        warnings,
        extra_images: rendered.extra_images,
        grids: rendered.grids,
    })
}
