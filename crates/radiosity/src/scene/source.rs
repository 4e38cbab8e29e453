//! Where a scene comes from: a built-in name, a scene file (Wavefront OBJ + MTL, Mitsuba XML, glTF 2.0),
//! or several of them merged (a data set plus a file with the lights a user adds). [`load`]
//! reads them into one [`Scene`], not yet validated (the pipeline validates it once).

use super::{builtin, obj, Scene, Warning};
use crate::error::{Error, Result};
use std::path::PathBuf;

/// Loads the scenes named by `names` (built-in names or files; several are merged), as the
/// CLI's `render SCENE...` does. The scene is not yet validated: the pipeline does that.
pub fn load<S: AsRef<str>>(names: &[S]) -> Result<(Scene, Vec<Warning>)> {
    Source::parse_all(names).load()
}

/// Where the scene comes from.
#[derive(Clone, Debug)]
pub enum Source {
    /// A built-in scene by name.
    Builtin(String),
    /// A scene file (OBJ, Mitsuba XML or glTF, by extension).
    Obj(PathBuf),
    /// Several OBJ files (or built-ins) merged into one scene: a data set plus the lights
    /// a user adds in a file of their own, without editing the data.
    Many(Vec<Source>),
    /// A scene with the luminaires of these luminaire files (JSON, `scene::luminaire`)
    /// added; the scene keeps its name.
    WithLuminaires(Box<Source>, Vec<PathBuf>),
}

impl Source {
    /// A built-in name if it is one, else a file path.
    pub fn parse(s: &str) -> Source {
        if builtin::is_name(s) {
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
            Source::WithLuminaires(inner, files) => {
                let (mut scene, warnings) = inner.load()?;
                for f in files {
                    scene
                        .luminaires
                        .extend(crate::scene::luminaire::read_json(f)?);
                }
                Ok((scene, warnings))
            }
            Source::Builtin(name) => Ok((builtin::builtin(name)?, Vec::new())),
            Source::Obj(p) => {
                let ext = p.extension().map(|e| e.to_string_lossy().to_lowercase());
                match ext.as_deref() {
                    Some("obj") => obj::load_obj(p),
                    Some("xml") => crate::scene::mitsuba::load_mitsuba(p),
                    Some("gltf" | "glb") => crate::scene::gltf::load_gltf(p),
                    // A luminaire file: a scene of luminaires only, to merge with the rest.
                    Some("json") => Ok((
                        Scene {
                            name: p
                                .file_stem()
                                .map(|s| s.to_string_lossy().to_string())
                                .unwrap_or_default(),
                            luminaires: crate::scene::luminaire::read_json(p)?,
                            ..Scene::default()
                        },
                        Vec::new(),
                    )),
                    _ if !p.exists() => Err(Error::input(
                        p.display().to_string(),
                        format!(
                            "no such file, and not a built-in scene (built-in: {})",
                            builtin::NAMES.join(", ")
                        ),
                    )),
                    _ => Err(Error::input(
                        p.display().to_string(),
                        "unsupported scene format; use a Wavefront .obj file (with its .mtl), a Mitsuba scene .xml or a glTF 2.0 .gltf/.glb (and luminaire files .json beside one)",
                    )),
                }
            }
        }
    }
}
