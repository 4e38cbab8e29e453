//! The whole run as one function: load -> validate -> discretize -> accelerate -> form factors
//! -> solve -> render -> probes -> report. The stages are plain functions in [`stages`], with
//! named results; [`run`] chains them. Progress goes through a callback; nothing is written
//! here (the caller hands the result to `export`).

pub mod stages;

use crate::error::{Error, Result};
use crate::export::report::Report;
use crate::mesh::PatchMesh;
use crate::render::Image;
use crate::scene::{builtin, obj, Camera, Scene, Warning};
use crate::settings::Settings;
use crate::solve::Solution;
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
    /// Images of `settings.render.extra_cameras`, rendered from the same solution.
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
    })
}
