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
//! - `point` and `spot` emitters become luminaires (`scene::luminaire`): `intensity` in W/sr,
//!   `position` or `to_world`, a spot's `cutoff_angle` and `beam_width` (outer and inner half-angles, with
//!   Mitsuba's falloff between them, linear in the angle).
//! - The `perspective` sensor: `to_world`, `fov` and `fov_axis`, the film size.
//! - Shape groups, instances and other shape types are skipped with a warning; a missing OBJ
//!   file is a warning (the rest of the scene loads), a malformed XML file is an error naming
//!   the line.

use super::image::load_texture;
use super::obj::load_obj;
use super::{Camera, Material, Scene, Warning};
use crate::error::{Error, Result};
use crate::geom::polygon_area_vector;
use glam::{DMat4, DVec3};
use std::collections::HashMap;
use std::path::Path;

fn loc(path: &Path, doc: &roxmltree::Document, node: roxmltree::Node) -> String {
    let pos = doc.text_pos_at(node.range().start);
    format!("{}:{}", path.display(), pos.row)
}

/// How deep BSDFs may nest (`twosided` around `twosided` ...). Real scenes nest two or three
/// levels; the bound keeps a hostile file from overflowing the stack.
const MAX_BSDF_DEPTH: usize = 32;

/// The file being read, for messages that name `file:line`.
struct Doc<'a, 'input> {
    path: &'a Path,
    doc: &'a roxmltree::Document<'input>,
}

impl Doc<'_, '_> {
    fn at(&self, node: roxmltree::Node) -> String {
        loc(self.path, self.doc, node)
    }

    /// The numbers of attribute `key` of `node` (separated by commas or white space); a token
    /// that is not a number is an error naming the element's line, never silently dropped.
    fn floats(&self, node: roxmltree::Node, key: &str) -> Result<Option<Vec<f64>>> {
        let Some(text) = node.attribute(key) else {
            return Ok(None);
        };
        let mut out = Vec::new();
        for t in text
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|t| !t.is_empty())
        {
            match t.parse::<f64>() {
                Ok(v) => out.push(v),
                Err(_) => {
                    return Err(Error::input(
                        self.at(node),
                        format!(
                            "<{} {key}=\"{text}\">: '{t}' is not a number",
                            node.tag_name().name()
                        ),
                    ))
                }
            }
        }
        Ok(Some(out))
    }

    /// Attribute `key` as `n` numbers (or one number repeated, where `splat` allows it).
    fn numbers(
        &self,
        node: roxmltree::Node,
        key: &str,
        n: usize,
        splat: bool,
    ) -> Result<Option<Vec<f64>>> {
        let Some(v) = self.floats(node, key)? else {
            return Ok(None);
        };
        match v.len() {
            len if len == n => Ok(Some(v)),
            1 if splat => Ok(Some(vec![v[0]; n])),
            len => Err(Error::input(
                self.at(node),
                format!(
                    "<{} {key}=\"{}\"> has {len} number(s); it needs {n}{}",
                    node.tag_name().name(),
                    node.attribute(key).unwrap_or(""),
                    if splat { " (or one for all)" } else { "" }
                ),
            )),
        }
    }

    /// Attribute `key` as a 3-vector (exactly three numbers).
    fn vec3(&self, node: roxmltree::Node, key: &str) -> Result<Option<DVec3>> {
        Ok(self
            .numbers(node, key, 3, false)?
            .map(|v| DVec3::new(v[0], v[1], v[2])))
    }

    /// Attribute `key` as one number, `default` if absent.
    fn number(&self, node: roxmltree::Node, key: &str, default: f64) -> Result<f64> {
        Ok(self
            .numbers(node, key, 1, false)?
            .map(|v| v[0])
            .unwrap_or(default))
    }

    /// The `value` of a property element (`<integer name="width" value="..."/>`) as a number.
    fn value(&self, node: roxmltree::Node) -> Result<Option<f64>> {
        Ok(self.numbers(node, "value", 1, false)?.map(|v| v[0]))
    }

    /// An RGB colour from an `rgb`, `spectrum` (a single value) or `float` property.
    fn colour(&self, node: roxmltree::Node) -> Result<Option<DVec3>> {
        Ok(self
            .numbers(node, "value", 3, true)?
            .map(|v| DVec3::new(v[0], v[1], v[2])))
    }

    /// The `to_world` (Mitsuba 2/3) or `toWorld` (0.x) transform of `node`, identity if none.
    fn to_world(&self, node: roxmltree::Node, warnings: &mut Vec<Warning>) -> Result<DMat4> {
        match elements(node, "transform")
            .find(|c| matches!(c.attribute("name"), Some("to_world" | "toWorld")))
        {
            Some(t) => self.transform(t, warnings),
            None => Ok(DMat4::IDENTITY),
        }
    }

    /// The transform of a `<transform>` element, applied in document order. Every step and
    /// their product must be finite: a NaN or an overflow is blamed on the element that made
    /// it, not on the geometry it moves.
    fn transform(&self, node: roxmltree::Node, warnings: &mut Vec<Warning>) -> Result<DMat4> {
        let mut m = DMat4::IDENTITY;
        for c in node.children().filter(|c| c.is_element()) {
            let tag = c.tag_name().name();
            let step = match tag {
                "matrix" => {
                    let Some(v) = self.floats(c, "value")? else {
                        return Err(Error::input(
                            self.at(c),
                            "<matrix> needs a value with 16 numbers (row by row)",
                        ));
                    };
                    match v.len() {
                        16 => DMat4::from_cols_array(&[
                            v[0], v[4], v[8], v[12], v[1], v[5], v[9], v[13], v[2], v[6], v[10],
                            v[14], v[3], v[7], v[11], v[15],
                        ]),
                        // Mitsuba also accepts a 3 x 3 linear part.
                        9 => DMat4::from_cols_array(&[
                            v[0], v[3], v[6], 0.0, v[1], v[4], v[7], 0.0, v[2], v[5], v[8], 0.0,
                            0.0, 0.0, 0.0, 1.0,
                        ]),
                        n => {
                            return Err(Error::input(
                                self.at(c),
                                format!("<matrix> has {n} numbers; it needs 16 (or 9)"),
                            ))
                        }
                    }
                }
                "translate" => {
                    let d = match self.vec3(c, "value")? {
                        Some(v) => v,
                        None => DVec3::new(
                            self.number(c, "x", 0.0)?,
                            self.number(c, "y", 0.0)?,
                            self.number(c, "z", 0.0)?,
                        ),
                    };
                    DMat4::from_translation(d)
                }
                "scale" => {
                    let s = match self.numbers(c, "value", 3, true)? {
                        Some(v) => DVec3::new(v[0], v[1], v[2]),
                        None => DVec3::new(
                            self.number(c, "x", 1.0)?,
                            self.number(c, "y", 1.0)?,
                            self.number(c, "z", 1.0)?,
                        ),
                    };
                    DMat4::from_scale(s)
                }
                "lookat" => {
                    let need = |k: &str| -> Result<DVec3> {
                        self.vec3(c, k)?.ok_or_else(|| {
                            Error::input(self.at(c), format!("<lookat> needs {k}=\"x, y, z\""))
                        })
                    };
                    let (o, t) = (need("origin")?, need("target")?);
                    let up = self.vec3(c, "up")?.unwrap_or(DVec3::Y);
                    // Mitsuba's look-at frame: z to the target, x = up x z, y = z x x.
                    let z = (t - o).normalize_or_zero();
                    let x = up.cross(z).normalize_or_zero();
                    if x == DVec3::ZERO {
                        return Err(Error::input(
                            self.at(c),
                            "<lookat>: origin and target are the same point, or up is parallel to the view direction",
                        ));
                    }
                    let y = z.cross(x);
                    DMat4::from_cols(x.extend(0.0), y.extend(0.0), z.extend(0.0), o.extend(1.0))
                }
                "rotate" => {
                    let axis = match self.vec3(c, "value")? {
                        Some(a) => a,
                        None => DVec3::new(
                            self.number(c, "x", 0.0)?,
                            self.number(c, "y", 0.0)?,
                            self.number(c, "z", 0.0)?,
                        ),
                    };
                    let angle = self.number(c, "angle", 0.0)?;
                    match axis.try_normalize() {
                        Some(a) => DMat4::from_axis_angle(a, angle.to_radians()),
                        None if angle == 0.0 => DMat4::IDENTITY,
                        None => {
                            return Err(Error::input(
                                self.at(c),
                                "<rotate> needs a non-zero axis (x, y, z)",
                            ))
                        }
                    }
                }
                other => {
                    warn_once(
                        warnings,
                        format!(
                            "{}: transform step <{other}> is not supported; ignored",
                            self.at(c)
                        ),
                    );
                    DMat4::IDENTITY
                }
            };
            if !step.is_finite() {
                return Err(Error::input(
                    self.at(c),
                    format!("<{tag}> gives a transform that is not finite (NaN or infinite values); fix its numbers"),
                ));
            }
            m = step * m;
            if !m.is_finite() {
                return Err(Error::input(
                    self.at(c),
                    format!("<{tag}> makes the transform overflow (its values exceed the range of f64); use smaller factors"),
                ));
            }
        }
        Ok(m)
    }
}

/// Child elements of `node` with tag `tag`.
fn elements<'a>(
    node: roxmltree::Node<'a, 'a>,
    tag: &'static str,
) -> impl Iterator<Item = roxmltree::Node<'a, 'a>> {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == tag)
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
/// A `point` or `spot` emitter as a luminaire: `intensity` (W/sr, linear RGB) becomes candela
/// at 683 lm/W so that a radiometric run gets the file's W/sr back; the position from
/// `position` or `to_world`, a spot aimed along its `to_world`'s +z (Mitsuba's convention)
/// with `cutoff_angle` (default 20 degrees) and `beam_width` (default 3/4 of it) as the outer
/// and inner half-angles, with Mitsuba's falloff between them, linear in the angle
/// (`Distribution::LinearSpot`).
fn luminaire(
    d: &Doc,
    node: roxmltree::Node,
    warnings: &mut Vec<Warning>,
) -> Result<super::luminaire::Luminaire> {
    use super::luminaire::{frame, Distribution, Luminaire, LUMENS_PER_WATT, LUMINANCE_WEIGHTS};
    let kind = node.attribute("type").unwrap_or("point");
    let to_world = d.to_world(node, warnings)?;
    let mut position = to_world.transform_point3(DVec3::ZERO);
    if let Some(p) = prop(node, "position") {
        position = match d.vec3(p, "value")? {
            Some(v) => v,
            None => DVec3::new(
                d.number(p, "x", 0.0)?,
                d.number(p, "y", 0.0)?,
                d.number(p, "z", 0.0)?,
            ),
        };
    }
    let intensity = match prop(node, "intensity") {
        Some(p) => d.colour(p)?.ok_or_else(|| {
            Error::input(
                d.at(p),
                "emitter intensity needs value=\"r, g, b\" (or one number)",
            )
        })?,
        None => DVec3::ONE,
    };
    if !(intensity.is_finite() && intensity.min_element() >= 0.0 && position.is_finite()) {
        return Err(Error::input(
            d.at(node),
            "emitter intensity and position must be finite, the intensity non-negative",
        ));
    }
    let distribution = if kind == "spot" {
        let outer = match prop(node, "cutoff_angle") {
            Some(p) => d.value(p)?.unwrap_or(20.0),
            None => 20.0,
        };
        let inner = match prop(node, "beam_width") {
            Some(p) => d.value(p)?.unwrap_or(outer * 0.75),
            None => outer * 0.75,
        };
        // Mitsuba's falloff: linear in the angle between beam_width and cutoff_angle.
        Distribution::LinearSpot {
            inner_deg: inner.min(outer),
            outer_deg: outer,
        }
    } else {
        Distribution::Isotropic
    };
    let axis = to_world.transform_vector3(DVec3::Z);
    let world_from_luminaire = frame(if kind == "spot" { axis } else { DVec3::NEG_Y }, 0.0)
        .ok_or_else(|| {
            Error::input(
                d.at(node),
                "the to_world transform collapses the spot's direction",
            )
        })?;
    let y = DVec3::from(LUMINANCE_WEIGHTS).dot(intensity);
    let l = Luminaire {
        name: node.attribute("id").unwrap_or(kind).to_string(),
        origin: d.at(node),
        position,
        world_from_luminaire,
        distribution,
        scale: y * LUMENS_PER_WATT,
        color: if y > 0.0 { intensity / y } else { DVec3::ONE },
    };
    l.validate()?;
    Ok(l)
}

fn prop<'a>(node: roxmltree::Node<'a, 'a>, name: &str) -> Option<roxmltree::Node<'a, 'a>> {
    node.children()
        .find(|c| c.is_element() && c.attribute("name") == Some(name))
}

/// A diffuse material from a BSDF element (following `twosided` and refs). `chain` holds the
/// ids (or `<bsdf>` lines) of the BSDFs this one is nested in, so that a reference cycle is
/// reported with its ids and nesting stays within [`MAX_BSDF_DEPTH`] instead of recursing
/// until the stack overflows.
fn material(
    d: &Doc,
    node: roxmltree::Node,
    bsdfs: &HashMap<String, roxmltree::Node>,
    warnings: &mut Vec<Warning>,
    name: &str,
    chain: &mut Vec<String>,
) -> Result<Option<Material>> {
    let path = d.path;
    let base = path.parent().unwrap_or(Path::new("."));
    let kind = node.attribute("type").unwrap_or("");
    let here = d.at(node);
    if chain.len() >= MAX_BSDF_DEPTH {
        return Err(Error::input(
            here,
            format!("BSDF '{name}' nests more than {MAX_BSDF_DEPTH} BSDFs inside each other; flatten it"),
        ));
    }
    match kind {
        "twosided" => {
            warn_once(
                warnings,
                format!("{here}: two-sided BSDF '{name}': faces stay one-sided (back sides black)"),
            );
            let inner = node
                .children()
                .find(|c| c.is_element() && matches!(c.tag_name().name(), "bsdf" | "ref"));
            let me = node
                .attribute("id")
                .map(str::to_string)
                .unwrap_or_else(|| here.clone());
            chain.push(me);
            let m = match inner {
                Some(i) if i.tag_name().name() == "ref" => {
                    let id = i.attribute("id").unwrap_or("");
                    if chain.iter().any(|c| c == id) {
                        let start = chain.iter().position(|c| c == id).unwrap_or(0);
                        let cycle: Vec<&str> = chain[start..]
                            .iter()
                            .map(String::as_str)
                            .chain([id])
                            .collect();
                        return Err(Error::input(
                            d.at(i),
                            format!(
                                "BSDF reference cycle: {}; a BSDF cannot contain itself",
                                cycle.join(" -> ")
                            ),
                        ));
                    }
                    match bsdfs.get(id) {
                        Some(b) => material(d, *b, bsdfs, warnings, name, chain),
                        None => {
                            warn_once(
                                warnings,
                                format!(
                                    "{}: unknown BSDF reference '{id}' in '{name}'; grey 0.5 instead",
                                    d.at(i)
                                ),
                            );
                            Ok(Some(Material::diffuse(name, [0.5; 3])))
                        }
                    }
                }
                Some(i) => material(d, i, bsdfs, warnings, name, chain),
                None => {
                    warn_once(
                        warnings,
                        format!(
                            "{here}: two-sided BSDF '{name}' has no inner BSDF; grey 0.5 instead"
                        ),
                    );
                    Ok(Some(Material::diffuse(name, [0.5; 3])))
                }
            };
            chain.pop();
            m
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
                } else if let Some(c) = d.colour(p)? {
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
    let d = Doc { path, doc: &doc };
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
    // What this reader does not follow is named once each, never dropped silently.
    let mut scene_luminaires = Vec::new();
    for c in root.children().filter(|c| c.is_element()) {
        match c.tag_name().name() {
            "include" => warnings.push(Warning(format!(
                "{}: <include filename=\"{}\"> is not followed; what it holds is not loaded (paste it into this file)",
                d.at(c),
                c.attribute("filename").unwrap_or("")
            ))),
            "emitter" if matches!(c.attribute("type"), Some("point" | "spot")) => {
                scene_luminaires.push(luminaire(&d, c, &mut warnings)?);
            }
            "emitter" if c.attribute("type") != Some("area") => {
                warnings.push(Warning(format!(
                    "{}: emitter of type '{}' is not supported (only area emitters on obj shapes light the scene); ignored",
                    d.at(c),
                    c.attribute("type").unwrap_or("")
                )))
            }
            _ => {}
        }
    }
    let stem = path
        .parent()
        .and_then(|d| d.file_name())
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "scene".into());
    let mut scene = Scene {
        name: stem,
        luminaires: scene_luminaires,
        ..Scene::default()
    };
    for shape in elements(root, "shape") {
        let here = d.at(shape);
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
        let to_world = d.to_world(shape, &mut warnings)?;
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
            Some((b, name)) => {
                match material(&d, b, &bsdfs, &mut warnings, &name, &mut Vec::new())? {
                    Some(m) => m,
                    None => continue,
                }
            }
            None => Material::diffuse(&file_name, [0.5; 3]),
        };
        if let Some(e) = emitter {
            if e.attribute("type") != Some("area") {
                warn_once(
                    &mut warnings,
                    format!(
                        "{}: emitter of type '{}' on a shape is not supported (only area); the shape does not emit",
                        d.at(e),
                        e.attribute("type").unwrap_or("")
                    ),
                );
            } else if let Some(p) = prop(e, "radiance") {
                let Some(c) = d.colour(p)? else {
                    return Err(Error::input(
                        d.at(p),
                        "emitter radiance needs value=\"r, g, b\" (or one number)",
                    ));
                };
                if !(c.is_finite() && c.min_element() >= 0.0) {
                    return Err(Error::input(
                        d.at(e),
                        "emitter radiance must be finite and non-negative",
                    ));
                }
                if c.max_element() > super::MAX_EMISSION {
                    return Err(Error::input(
                        d.at(e),
                        format!(
                            "emitter radiance {:e} W/(sr m^2) is above the {:e} this program accepts; check its unit and exponent",
                            c.max_element(),
                            super::MAX_EMISSION
                        ),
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
                if !v.is_finite() {
                    // A finite transform can still carry a finite vertex past f64's range.
                    return Err(Error::input(
                        here,
                        format!(
                            "the to_world transform takes {} out of the range of f64 (a vertex becomes infinite); use a smaller scale",
                            p.origin
                        ),
                    ));
                }
            }
            if !polygon_area_vector(&p.vertices).length().is_finite() {
                // Scene::validate would refuse it too, but only this reader knows that the
                // transform, not the OBJ, is to blame.
                return Err(Error::input(
                    here,
                    format!(
                        "the to_world transform makes {} so large that its area overflows f64; use a smaller scale",
                        p.origin
                    ),
                ));
            }
            p.material = m;
            p.group = g;
            scene.polygons.push(p);
        }
    }
    // The camera: Mitsuba's looks down +z of its to_world with +y up. A sensor that is there
    // but cannot form an image is an error naming its line: quietly framing the scene with the
    // automatic camera instead would render a different view than the file asks for.
    if let Some(sensor) = elements(root, "sensor").next() {
        scene.camera = Some(sensor_camera(&d, sensor, &mut warnings)?);
    }
    if scene.polygons.is_empty() {
        return Err(Error::input(
            path.display().to_string(),
            "no loadable shapes (obj shapes whose files exist)",
        ));
    }
    Ok((scene, warnings))
}

/// The camera of a `<sensor>` element (perspective), every value checked.
fn sensor_camera(d: &Doc, sensor: roxmltree::Node, warnings: &mut Vec<Warning>) -> Result<Camera> {
    let here = d.at(sensor);
    if let Some(kind) = sensor.attribute("type").filter(|k| *k != "perspective") {
        warnings.push(Warning(format!(
            "{here}: sensor type '{kind}' is read as a perspective camera"
        )));
    }
    let m = d.to_world(sensor, warnings)?;
    let film = elements(sensor, "film").next();
    let size = |n: &str, default: u32| -> Result<u32> {
        let Some(p) = film.and_then(|f| prop(f, n)) else {
            return Ok(default);
        };
        match d.value(p)? {
            None => Ok(default),
            Some(v) if v.fract() == 0.0 && (1.0..=16384.0).contains(&v) => Ok(v as u32),
            Some(v) => Err(Error::input(
                d.at(p),
                format!("film {n} is {v}; it must be a whole number of pixels from 1 to 16384"),
            )),
        }
    };
    let (w, h) = (size("width", 512)?, size("height", 512)?);
    let fov = match prop(sensor, "fov") {
        Some(p) => d.value(p)?.unwrap_or(40.0),
        None => 40.0,
    };
    if !(fov > 0.0 && fov < 180.0) {
        let at = prop(sensor, "fov").map(|p| d.at(p)).unwrap_or(here);
        return Err(Error::input(
            at,
            format!("sensor fov is {fov} degrees; it must be in (0, 180)"),
        ));
    }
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
    cam.validate(&format!("{here}: sensor"))?;
    Ok(cam)
}
