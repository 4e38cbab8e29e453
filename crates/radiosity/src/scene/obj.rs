//! Wavefront OBJ + MTL loader (through `tobj`).
//!
//! Each OBJ object/group becomes a named group; faces keep their vertex count (polygons of any
//! size); `Kd` is the diffuse reflectance, `Ke` the emitted radiance in W/(sr m^2), `map_Kd` a
//! texture (sRGB-decoded to linear) that multiplies `Kd`. Faces without a material, or whose
//! material is missing from the MTL, get a neutral grey (0.5) with a warning.
//!
//! `tobj` does not report line numbers, so a cheap pre-scan checks every `v`/`vt`/`f` line first
//! and reports the first malformed one as `file:line`.

use super::image::load_texture;
use super::{Material, Polygon, Scene, Warning};
use crate::error::{Error, Result};
use glam::{DVec2, DVec3};
use std::path::Path;

/// Loads `path` (OBJ, with its MTL files next to it).
pub fn load_obj(path: &Path) -> Result<(Scene, Vec<Warning>)> {
    let text = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = String::from_utf8_lossy(&text);
    prescan(&text, &path.display().to_string())?;
    let options = tobj::LoadOptions {
        triangulate: false,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, materials) = tobj::load_obj(path, &options).map_err(|e| {
        Error::input(
            path.display().to_string(),
            format!("could not parse OBJ: {e}"),
        )
    })?;
    let mut warnings = Vec::new();
    let dir = path.parent().unwrap_or(Path::new("."));
    let tobj_materials = match materials {
        Ok(m) => m,
        Err(e) => {
            warnings.push(Warning(format!(
                "{}: could not load its MTL file ({e}); every face gets grey reflectance 0.5",
                path.display()
            )));
            Vec::new()
        }
    };
    let mut scene_materials = Vec::new();
    for m in &tobj_materials {
        let rho = m
            .diffuse
            .map(|d| DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64))
            .unwrap_or(DVec3::splat(0.5));
        let emission = m
            .emissive
            .map(|d| DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64))
            .unwrap_or(DVec3::ZERO);
        let texture = match &m.diffuse_texture {
            Some(t) if !t.trim().is_empty() => match load_texture(&dir.join(t.trim())) {
                Ok(tex) => Some(tex),
                Err(e) => {
                    warnings.push(Warning(format!(
                        "material '{}': {e}; using Kd without the texture",
                        m.name
                    )));
                    None
                }
            },
            _ => None,
        };
        scene_materials.push(Material {
            name: m.name.clone(),
            rho,
            emission,
            texture,
        });
    }
    let default_material = scene_materials.len();
    let mut used_default = false;
    scene_materials.push(Material::diffuse("default", [0.5, 0.5, 0.5]));

    let mut groups: Vec<String> = Vec::new();
    let mut polygons = Vec::new();
    for model in &models {
        let group = match groups.iter().position(|g| *g == model.name) {
            Some(g) => g,
            None => {
                groups.push(model.name.clone());
                groups.len() - 1
            }
        };
        let mesh = &model.mesh;
        let material = match mesh.material_id {
            Some(id) if id < tobj_materials.len() => id,
            _ => {
                used_default = true;
                default_material
            }
        };
        let arities: Vec<u32> = if mesh.face_arities.is_empty() {
            vec![3; mesh.indices.len() / 3]
        } else {
            mesh.face_arities.clone()
        };
        let has_uv =
            !mesh.texcoords.is_empty() && mesh.texcoord_indices.len() == mesh.indices.len();
        let mut start = 0usize;
        for (face, &n) in arities.iter().enumerate() {
            let end = start + n as usize;
            let idx = &mesh.indices[start..end];
            let mut vertices = Vec::with_capacity(idx.len());
            for &i in idx {
                let i = i as usize * 3;
                if i + 2 >= mesh.positions.len() {
                    return Err(Error::input(
                        path.display().to_string(),
                        format!(
                            "object '{}' face {face} refers to a vertex that does not exist",
                            model.name
                        ),
                    ));
                }
                vertices.push(DVec3::new(
                    mesh.positions[i] as f64,
                    mesh.positions[i + 1] as f64,
                    mesh.positions[i + 2] as f64,
                ));
            }
            let uvs = if has_uv {
                let mut uv = Vec::with_capacity(idx.len());
                for &t in &mesh.texcoord_indices[start..end] {
                    let t = t as usize * 2;
                    if t + 1 >= mesh.texcoords.len() {
                        return Err(Error::input(
                            path.display().to_string(),
                            format!("object '{}' face {face} refers to a texture coordinate that does not exist", model.name),
                        ));
                    }
                    uv.push(DVec2::new(
                        mesh.texcoords[t] as f64,
                        mesh.texcoords[t + 1] as f64,
                    ));
                }
                Some(uv)
            } else {
                None
            };
            polygons.push(Polygon {
                vertices,
                uvs,
                material,
                group,
                origin: format!(
                    "{}: object '{}' face {}",
                    path.display(),
                    model.name,
                    face + 1
                ),
            });
            start = end;
        }
    }
    if used_default {
        warnings.push(Warning(format!(
            "{}: some faces have no material (or one missing from the MTL); they get grey reflectance 0.5",
            path.display()
        )));
    }
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "scene".into());
    Ok((
        Scene {
            name,
            polygons,
            materials: scene_materials,
            groups,
            camera: None,
        },
        warnings,
    ))
}

/// Checks the numeric fields of `v`, `vt` and `f` lines and reports the first bad one.
fn prescan(text: &str, file: &str) -> Result<()> {
    let mut vertices = 0usize;
    for (n, line) in text.lines().enumerate() {
        let at = || format!("{file}:{}", n + 1);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let vals: Vec<&str> = words.collect();
                if vals.len() < 3 {
                    return Err(Error::input(
                        at(),
                        "vertex line needs three coordinates: 'v x y z'",
                    ));
                }
                for w in &vals[..3] {
                    match w.parse::<f64>() {
                        Ok(x) if x.is_finite() => {}
                        Ok(_) => {
                            return Err(Error::input(
                                at(),
                                format!(
                                "vertex coordinate '{w}' is not finite (NaN or inf); fix the file"
                            ),
                            ))
                        }
                        Err(_) => {
                            return Err(Error::input(
                                at(),
                                format!("vertex coordinate '{w}' is not a number"),
                            ))
                        }
                    }
                }
                vertices += 1;
            }
            Some("vt") => {
                for w in words.take(2) {
                    if !w.parse::<f64>().map(|x| x.is_finite()).unwrap_or(false) {
                        return Err(Error::input(
                            at(),
                            format!("texture coordinate '{w}' is not a finite number"),
                        ));
                    }
                }
            }
            Some("f") => {
                let vals: Vec<&str> = words.collect();
                if vals.len() < 3 {
                    return Err(Error::input(at(), "a face needs at least three vertices"));
                }
                for w in vals {
                    let first = w.split('/').next().unwrap_or("");
                    match first.parse::<i64>() {
                        Ok(i) if i > 0 && i as usize <= vertices => {}
                        Ok(i) if i < 0 && (-i) as usize <= vertices => {}
                        Ok(i) => {
                            return Err(Error::input(
                                at(),
                                format!("face refers to vertex {i}, but only {vertices} vertices are defined before this line"),
                            ))
                        }
                        Err(_) => return Err(Error::input(at(), format!("face vertex '{w}' is not an index"))),
                    }
                }
            }
            _ => {}
        }
    }
    if vertices == 0 {
        return Err(Error::input(
            file,
            "no vertices: this is not an OBJ file or it is empty/truncated",
        ));
    }
    Ok(())
}
