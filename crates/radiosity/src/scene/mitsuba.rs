//! Mitsuba scene files (`scene.xml`, Mitsuba 0.6 / 2 / 3 formats): the subset a diffuse scene
//! needs, read with roxmltree.
//!
//! - `<shape type="obj">` with `filename` (looked up next to the scene file too, when a data
//!   set was copied without its sub-folders), a `to_world` (or `toWorld`) transform (`matrix`,
//!   `translate`, `scale`, `rotate`, `lookat` in document order), and a BSDF and area emitter, inline or
//!   by `<ref id>`. The OBJ's own materials are replaced by the shape's BSDF.
//! - BSDFs (reflectances in [0, 1]; above 0.95 lowered to 0.95 with a warning, since Mitsuba
//!   scenes often use a perfect white that radiosity cannot converge with): `diffuse` (`reflectance` as `rgb`/`spectrum`/`float` or a `bitmap` texture), the
//!   diffuse part of `plastic`/`roughplastic` (`diffuse_reflectance`), `twosided` unwrapped
//!   (with a warning: faces stay one-sided). Conductors get reflectance 0.5 and dielectrics are
//!   left out (a diffuse renderer cannot pass light through glass), each with a warning.
//! - Area emitters: `radiance` (W/(sr m^2), linear RGB).
//! - The `perspective` sensor: `to_world`, `fov` and `fov_axis`, the film size.
//! - Shape groups, instances and other shape types are skipped with a warning; a missing OBJ
//!   file is a warning (the rest of the scene loads), a malformed XML file is an error naming
//!   the line.

use super::image::load_texture;
use super::obj::load_obj;
use super::{Camera, Material, Scene, Warning};
use crate::error::{Error, Result};
use glam::{DMat4, DVec3};
use std::collections::HashMap;
use std::path::Path;

fn loc(path: &Path, doc: &roxmltree::Document, node: roxmltree::Node) -> String {
    let pos = doc.text_pos_at(node.range().start);
    format!("{}:{}", path.display(), pos.row)
}

fn floats(s: &str) -> Vec<f64> {
    s.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .filter_map(|t| t.parse().ok())
        .collect()
}

/// Child elements of `node` with tag `tag`.
fn elements<'a>(
    node: roxmltree::Node<'a, 'a>,
    tag: &'static str,
) -> impl Iterator<Item = roxmltree::Node<'a, 'a>> {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == tag)
}

/// The `to_world` (Mitsuba 2/3) or `toWorld` (0.x) transform of `node`, identity if none.
fn to_world(node: roxmltree::Node) -> DMat4 {
    elements(node, "transform")
        .find(|c| matches!(c.attribute("name"), Some("to_world" | "toWorld")))
        .map(transform)
        .unwrap_or(DMat4::IDENTITY)
}

/// `file` relative to the scene folder `base`; data sets are often copied without the scene's
/// sub-folders (data/x.obj -> x.obj), so a missing path falls back to the bare name.
fn resolve(base: &Path, file: &str) -> std::path::PathBuf {
    let path = base.join(file);
    if path.exists() {
        return path;
    }
    path.file_name()
        .map(|n| base.join(n))
        .filter(|f| f.exists())
        .unwrap_or(path)
}

/// Adds `w` unless it was said already (a BSDF shared by many shapes warns once).
fn warn_once(warnings: &mut Vec<Warning>, w: String) {
    if !warnings.iter().any(|x| x.0 == w) {
        warnings.push(Warning(w));
    }
}

/// Value of a child property `<TAG name="name" value="..."/>`.
fn prop<'a>(node: roxmltree::Node<'a, 'a>, name: &str) -> Option<roxmltree::Node<'a, 'a>> {
    node.children()
        .find(|c| c.is_element() && c.attribute("name") == Some(name))
}

/// An RGB colour from an `rgb`, `spectrum` (a single value) or `float` property.
fn colour(node: roxmltree::Node) -> Option<DVec3> {
    let v = floats(node.attribute("value")?);
    match v.len() {
        1 => Some(DVec3::splat(v[0])),
        3 => Some(DVec3::new(v[0], v[1], v[2])),
        _ => None,
    }
}

/// The transform of a `<transform>` element, applied in document order.
fn transform(node: roxmltree::Node) -> DMat4 {
    let mut m = DMat4::IDENTITY;
    for c in node.children().filter(|c| c.is_element()) {
        let get = |k: &str, d: f64| c.attribute(k).and_then(|v| v.parse().ok()).unwrap_or(d);
        let step = match c.tag_name().name() {
            "matrix" => {
                let v = floats(c.attribute("value").unwrap_or(""));
                if v.len() == 16 {
                    DMat4::from_cols_array(&[
                        v[0], v[4], v[8], v[12], v[1], v[5], v[9], v[13], v[2], v[6], v[10], v[14],
                        v[3], v[7], v[11], v[15],
                    ])
                } else {
                    DMat4::IDENTITY
                }
            }
            "translate" => {
                if let Some(v) = c.attribute("value") {
                    let v = floats(v);
                    DMat4::from_translation(DVec3::new(v[0], v[1], v[2]))
                } else {
                    DMat4::from_translation(DVec3::new(get("x", 0.0), get("y", 0.0), get("z", 0.0)))
                }
            }
            "scale" => {
                if let Some(v) = c.attribute("value") {
                    let v = floats(v);
                    if v.len() == 1 {
                        DMat4::from_scale(DVec3::splat(v[0]))
                    } else {
                        DMat4::from_scale(DVec3::new(v[0], v[1], v[2]))
                    }
                } else {
                    DMat4::from_scale(DVec3::new(get("x", 1.0), get("y", 1.0), get("z", 1.0)))
                }
            }
            "lookat" => {
                let v = |k: &str| {
                    let f = floats(c.attribute(k).unwrap_or(""));
                    (f.len() == 3).then(|| DVec3::new(f[0], f[1], f[2]))
                };
                match (v("origin"), v("target"), v("up").or(Some(DVec3::Y))) {
                    (Some(o), Some(t), Some(up)) => {
                        // Mitsuba's look-at frame: z to the target, x = up x z, y = z x x.
                        let z = (t - o).normalize_or_zero();
                        let x = up.cross(z).normalize_or_zero();
                        let y = z.cross(x);
                        DMat4::from_cols(x.extend(0.0), y.extend(0.0), z.extend(0.0), o.extend(1.0))
                    }
                    _ => DMat4::IDENTITY,
                }
            }
            "rotate" => {
                let axis = DVec3::new(get("x", 0.0), get("y", 0.0), get("z", 0.0));
                match axis.try_normalize() {
                    Some(a) => DMat4::from_axis_angle(a, get("angle", 0.0).to_radians()),
                    None => DMat4::IDENTITY,
                }
            }
            _ => DMat4::IDENTITY,
        };
        m = step * m;
    }
    m
}

/// A diffuse material from a BSDF element (following `twosided` and refs).
fn material(
    path: &Path,
    doc: &roxmltree::Document,
    node: roxmltree::Node,
    bsdfs: &HashMap<String, roxmltree::Node>,
    warnings: &mut Vec<Warning>,
    name: &str,
) -> Result<Option<Material>> {
    let base = path.parent().unwrap_or(Path::new("."));
    let kind = node.attribute("type").unwrap_or("");
    let here = loc(path, doc, node);
    match kind {
        "twosided" => {
            warn_once(
                warnings,
                format!("{here}: two-sided BSDF '{name}': faces stay one-sided (back sides black)"),
            );
            let inner = node
                .children()
                .find(|c| c.is_element() && matches!(c.tag_name().name(), "bsdf" | "ref"));
            match inner {
                Some(i) if i.tag_name().name() == "ref" => {
                    let id = i.attribute("id").unwrap_or("");
                    match bsdfs.get(id) {
                        Some(b) => material(path, doc, *b, bsdfs, warnings, name),
                        None => Ok(None),
                    }
                }
                Some(i) => material(path, doc, i, bsdfs, warnings, name),
                None => Ok(None),
            }
        }
        "diffuse" | "plastic" | "roughplastic" => {
            let key = if kind == "diffuse" {
                "reflectance"
            } else {
                "diffuse_reflectance"
            };
            let mut m = Material::diffuse(name, [0.5; 3]);
            if let Some(p) = prop(node, key) {
                if p.tag_name().name() == "texture" {
                    if let Some(f) = prop(p, "filename").and_then(|f| f.attribute("value")) {
                        let file = resolve(base, f);
                        match load_texture(&file) {
                            Ok(t) => {
                                m.rho = DVec3::ONE * 0.999;
                                m.texture = Some(t);
                            }
                            Err(e) => warn_once(
                                warnings,
                                format!(
                                "{here}: texture of '{name}' not loaded ({e}); grey 0.5 instead"
                            ),
                            ),
                        }
                    }
                } else if let Some(c) = colour(p) {
                    m.rho = c;
                }
            }
            if !m.rho.is_finite() || m.rho.min_element() < 0.0 || m.rho.max_element() > 1.0 {
                return Err(Error::input(
                    here,
                    format!(
                        "reflectance {:?} of '{name}' must be in [0, 1]",
                        m.rho.to_array()
                    ),
                ));
            }
            if m.rho.max_element() > 0.95 && m.texture.is_none() {
                // Path tracers accept a perfect white; radiosity needs rho < 1 to converge.
                warn_once(warnings, format!(
                    "{here}: reflectance {:?} of '{name}' lowered to 0.95 (radiosity needs rho < 1)",
                    m.rho.to_array()
                ));
                m.rho = m.rho.min(DVec3::splat(0.95));
            }
            Ok(Some(m))
        }
        "dielectric" | "roughdielectric" | "thindielectric" => {
            warn_once(
                warnings,
                format!(
                    "{here}: '{name}' is glass ({kind}); left out, since diffuse transport cannot pass light through it"
                ),
            );
            Ok(None)
        }
        other => {
            warn_once(
                warnings,
                format!(
                "{here}: BSDF '{name}' of type '{other}' is not diffuse; reflectance 0.5 instead"
            ),
            );
            Ok(Some(Material::diffuse(name, [0.5; 3])))
        }
    }
}

/// Loads a Mitsuba scene file.
pub fn load_mitsuba(path: &Path) -> Result<(Scene, Vec<Warning>)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::input(path.display().to_string(), format!("cannot read: {e}")))?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| {
        Error::input(
            format!("{}:{}", path.display(), e.pos().row),
            format!("malformed XML: {e}"),
        )
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "scene" {
        return Err(Error::input(
            path.display().to_string(),
            "not a Mitsuba scene (the root element is not <scene>)",
        ));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut warnings = Vec::new();
    let bsdfs: HashMap<String, roxmltree::Node> = elements(root, "bsdf")
        .filter_map(|c| c.attribute("id").map(|id| (id.to_string(), c)))
        .collect();
    let emitters: HashMap<String, roxmltree::Node> = elements(root, "emitter")
        .filter_map(|c| c.attribute("id").map(|id| (id.to_string(), c)))
        .collect();
    let stem = path
        .parent()
        .and_then(|d| d.file_name())
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "scene".into());
    let mut scene = Scene {
        name: stem,
        ..Scene::default()
    };
    for shape in elements(root, "shape") {
        let here = loc(path, &doc, shape);
        let kind = shape.attribute("type").unwrap_or("");
        if kind != "obj" {
            warnings.push(Warning(format!(
                "{here}: shape type '{kind}' is not supported (only obj); skipped"
            )));
            continue;
        }
        let Some(file) = prop(shape, "filename").and_then(|f| f.attribute("value")) else {
            warnings.push(Warning(format!(
                "{here}: obj shape without a filename; skipped"
            )));
            continue;
        };
        let file = resolve(base, file);
        if !file.exists() {
            warnings.push(Warning(format!(
                "{here}: {} is missing; shape skipped",
                file.display()
            )));
            continue;
        }
        let to_world = to_world(shape);
        // The shape's BSDF and emitter, inline or by reference.
        let (mut bsdf, mut emitter) = (None, None);
        for c in shape.children().filter(|c| c.is_element()) {
            match c.tag_name().name() {
                "bsdf" => bsdf = Some((c, c.attribute("id").unwrap_or("bsdf").to_string())),
                "emitter" => emitter = Some(c),
                "ref" => {
                    let id = c.attribute("id").unwrap_or("");
                    if let Some(b) = bsdfs.get(id) {
                        bsdf = Some((*b, id.to_string()));
                    } else if let Some(e) = emitters.get(id) {
                        emitter = Some(*e);
                    } else {
                        warnings.push(Warning(format!("{here}: unknown reference '{id}'")));
                    }
                }
                _ => {}
            }
        }
        let file_name = file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let mut mat = match bsdf {
            Some((b, name)) => match material(path, &doc, b, &bsdfs, &mut warnings, &name)? {
                Some(m) => m,
                None => continue,
            },
            None => Material::diffuse(&file_name, [0.5; 3]),
        };
        if let Some(e) = emitter {
            if let Some(c) = prop(e, "radiance").and_then(colour) {
                if !(c.is_finite() && c.min_element() >= 0.0) {
                    return Err(Error::input(
                        loc(path, &doc, e),
                        "emitter radiance must be finite and non-negative",
                    ));
                }
                mat.emission = c;
            }
        }
        let (part, w) = load_obj(&file)?;
        // The OBJ's materials (usually none in Mitsuba exports) give way to the shape's BSDF.
        warnings.extend(w.into_iter().filter(|w| !w.0.contains("no material")));
        let m = scene.materials.len();
        scene.materials.push(mat);
        let g = scene.groups.len();
        scene.groups.push(file_name.clone());
        for mut p in part.polygons {
            for v in &mut p.vertices {
                *v = to_world.transform_point3(*v);
            }
            p.material = m;
            p.group = g;
            scene.polygons.push(p);
        }
    }
    // The camera: Mitsuba's looks down +z of its to_world with +y up.
    if let Some(sensor) = elements(root, "sensor").next() {
        let m = to_world(sensor);
        let film = elements(sensor, "film").next();
        let int = |n: &str, d: u32| {
            film.and_then(|f| prop(f, n))
                .and_then(|p| p.attribute("value"))
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let (w, h) = (int("width", 512), int("height", 512));
        let fov = prop(sensor, "fov")
            .and_then(|p| p.attribute("value"))
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(40.0);
        let axis = prop(sensor, "fov_axis")
            .and_then(|p| p.attribute("value"))
            .unwrap_or("x");
        let aspect = w as f64 / h as f64;
        let fov_y = match axis {
            "y" => fov,
            _ => {
                2.0 * ((0.5 * fov.to_radians()).tan() / aspect)
                    .atan()
                    .to_degrees()
            }
        };
        let eye = m.transform_point3(DVec3::ZERO);
        let cam = Camera {
            eye: eye.to_array(),
            look_at: m.transform_point3(DVec3::Z).to_array(),
            up: m.transform_vector3(DVec3::Y).to_array(),
            fov_y_deg: fov_y,
            width: w,
            height: h,
        };
        if cam.validate("camera").is_ok() {
            scene.camera = Some(cam);
        }
    }
    if scene.polygons.is_empty() {
        return Err(Error::input(
            path.display().to_string(),
            "no loadable shapes (obj shapes whose files exist)",
        ));
    }
    Ok((scene, warnings))
}
