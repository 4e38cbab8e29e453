//! The input scene as a self-contained binary glTF 2.0 file (`.glb`): the inverse of the
//! glTF loader (`scene::gltf`), so that any scene (the built-in ones, procedural scenes, OBJ
//! and Mitsuba files) can be handed to glTF tools (a lightmap baker, a viewer) and loaded back
//! by [`crate::scene::gltf::load_gltf`] as the same scene.
//!
//! Role: [`scene_glb`] encodes a [`Scene`] (validated or not) into `.glb` bytes, with
//! [`Warning`]s for what glTF or the loader cannot carry; [`write_scene_glb`] writes them
//! through [`super::write_atomic`]. Inputs: the scene. Outputs: the bytes and the warnings.
//! Errors: [`Error::Input`] for values no valid scene has (a material or group index out of
//! range, a non-finite vertex, texture coordinate or material value, texture coordinates not
//! one per vertex, a texture whose texels do not match its size), naming the polygon or
//! material; [`Error::Output`] when the scene cannot be encoded (coordinates beyond the f32
//! range, more than the 4 GiB a binary glTF holds). It never panics.
//!
//! Layout and mappings (each one the loader's inverse):
//! - Geometry: one node and one mesh per group that has polygons, both named by the group
//!   (the loader names groups by node name), in group order, without transforms. One
//!   TRIANGLES primitive per material used in the group (in material order), indexed with
//!   u32 indices. Polygons with more than three corners are ear-clipped in their plane
//!   ([`triangulation`], [`crate::geom::ear_clip_robust`]: right for non-convex planar
//!   polygons, and without the sliver triangles that exact signs leave where a corner lies on
//!   a diagonal); every triangle keeps the polygon's winding (counter-clockwise seen from the
//!   front, glTF's convention as ours). Vertices are welded within a primitive where
//!   their written position, normal and (textured) texture coordinates are bit-identical,
//!   so each planar part of a group is one connected surface (what a UV unwrapper needs).
//! - Attributes: `POSITION` (f32, with the `min` and `max` the specification requires),
//!   `NORMAL` (the polygon's unit normal, from Newell's area vector), and `TEXCOORD_0` where
//!   the material has a texture and the polygon texture coordinates (v flipped: glTF's v
//!   points down, `v_gltf = 1 - v`).
//! - Materials: `baseColorFactor` = `rho` (linear, alpha 1), `metallicFactor` 0,
//!   `roughnessFactor` 1, the name kept; a texture as an embedded 8-bit sRGB PNG
//!   (`baseColorTexture`, texels sRGB-encoded and clipped to [0, 1]; identical textures are
//!   stored once); emission `Ke` as `emissiveFactor = Ke / max(Ke)` with
//!   `KHR_materials_emissive_strength` = `max(Ke)` where it exceeds 1 (else the factor is
//!   `Ke` itself). Polygons of a textured material without texture coordinates get an
//!   untextured copy of the material (same name and values): glTF cannot bind a texture to
//!   a primitive without coordinates, and the mesh stage ignores the texture there too.
//! - Camera: [`Scene::camera`] as a perspective camera on its own node (translation = eye,
//!   rotation taking -Z to the view direction and +Y to the camera's up), `yfov` from
//!   `fov_y_deg`, `aspectRatio` = width / height.
//! - Luminaires: isotropic and spot luminaires as `KHR_lights_punctual` point and spot
//!   lights on their own nodes (spots aimed along the node's -Z): `color` = the luminaire's
//!   colour scaled to a largest channel of 1 and `intensity` (cd) = scale times that channel,
//!   so the loader's `intensity * Y(color)` and `color / Y(color)` give back the scale and
//!   the Y = 1 colour; the spot's cone half-angles in radians (a hard-edged spot, inner =
//!   outer, with the inner angle one f32 step below the outer one, as glTF wants inner <
//!   outer).
//!
//! What does not round-trip (each one warned where a scene has it, or inherent):
//! - Precision: positions, normals, texture coordinates, factors and angles are f32 in glTF,
//!   so they come back rounded to f32 (about 6e-8 relative); texels to 8-bit sRGB (exact for
//!   textures that came from 8-bit files, as every loader's do).
//! - Polygons come back as triangles (the same areas, up to that rounding); polygons with
//!   fewer than three corners or no area are skipped (the validator drops them anyway).
//! - Reflectance channels above [`crate::scene::gltf::MAX_REFLECTANCE`] (0.95) are written
//!   but lowered to it by the loader (warned).
//! - The camera comes back with the look-at point one unit along the view direction, `up`
//!   orthogonalized, and a 512-pixel height (the loader's), width from the aspect ratio.
//! - Linear-falloff spots ([`Distribution::LinearSpot`], Mitsuba's) and IES luminaires have no
//!   `KHR_lights_punctual` form, nor do spots wider than 90 degrees (glTF's limit) or with a
//!   zero cone: they are skipped with a warning. A luminaire's rotation about its axis, which
//!   point and spot lights do not depend on, comes back as the loader's default frame.
//! - Names: groups without a name and materials come back named as the loader names them;
//!   groups with the same name come back as one group; groups and materials no polygon uses
//!   are not written; the scene's name is the file's stem when loaded; polygon origins are
//!   the loader's.
//! - An empty scene (no polygons) is a valid `.glb` without meshes (the camera and lights
//!   only), which loads back as a scene that validation refuses as empty.
//!
//! Invariants: every accessor's elements are finite and in its buffer view; every buffer view
//! is 4-byte aligned in the one buffer (the `.glb`'s binary chunk); `POSITION` carries exact
//! `min`/`max`; `NORMAL`s are unit length; the output passes the Khronos glTF validator.

use super::write_atomic;
use crate::error::{Error, Result};
use crate::geom::{ear_clip_robust, large_convex, polygon_area_vector};
use crate::scene::gltf::MAX_REFLECTANCE;
use crate::scene::luminaire::Distribution;
use crate::scene::{Polygon, Scene, Texture, Warning};
use glam::{DMat3, DQuat, DVec2, DVec3};
use rustc_hash::FxHashMap;
use serde_json::{json, Value};
use std::path::Path;

/// glTF component type FLOAT.
const FLOAT: u32 = 5126;
/// glTF component type UNSIGNED_INT.
const UNSIGNED_INT: u32 = 5125;
/// Buffer view target ARRAY_BUFFER (vertex attributes).
const ARRAY_BUFFER: u32 = 34962;
/// Buffer view target ELEMENT_ARRAY_BUFFER (indices).
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// The triangles the writer makes of a polygon (corner indices, counter-clockwise about its
/// front normal) and that normal; None for a polygon with fewer than three corners or no
/// area. Triangles are themselves; larger polygons are ear-clipped in their plane
/// ([`crate::geom::ear_clip_robust`]: no sliver triangles where a corner lies on a diagonal),
/// convex ones of more than [`crate::geom::LARGE_POLYGON`] corners split in balance
/// ([`crate::geom::large_convex`]).
pub fn triangulation(vertices: &[DVec3]) -> Option<(Vec<[usize; 3]>, DVec3)> {
    if vertices.len() < 3 {
        return None;
    }
    let normal = polygon_area_vector(vertices).try_normalize()?;
    let tris = if vertices.len() == 3 {
        vec![[0, 1, 2]]
    } else {
        // Large convex polygons in O(n), where ear clipping is O(n^2) (`geom::triangulate`).
        large_convex(vertices, normal).unwrap_or_else(|| ear_clip_robust(vertices, normal))
    };
    Some((tris, normal))
}

/// The binary chunk under construction, and the buffer views and accessors into it.
#[derive(Default)]
struct Bin {
    bytes: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    /// Appends `data` as a buffer view (4-byte aligned), returning its index.
    fn view(&mut self, data: &[u8], target: Option<u32>) -> usize {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bytes.len(), "byteLength": data.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bytes.extend_from_slice(data);
        self.views.push(v);
        self.views.len() - 1
    }

    /// A float accessor of `kind` ("VEC2", "VEC3") over `values` (`n` components each), with
    /// `min`/`max` when `bounds`.
    fn floats(&mut self, values: &[f32], n: usize, kind: &str, bounds: bool) -> usize {
        let data: Vec<u8> = values.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&data, Some(ARRAY_BUFFER));
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": values.len() / n, "type": kind});
        if bounds {
            let mut lo = vec![f32::INFINITY; n];
            let mut hi = vec![f32::NEG_INFINITY; n];
            for c in values.chunks_exact(n) {
                for k in 0..n {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// A u32 index accessor.
    fn indices(&mut self, indices: &[u32]) -> usize {
        let data: Vec<u8> = indices.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&data, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({"bufferView": view, "componentType": UNSIGNED_INT, "count": indices.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }
}

/// One primitive being welded: f32 attributes, indices, and the weld table.
#[derive(Default)]
struct Prim {
    positions: Vec<f32>,
    normals: Vec<f32>,
    uvs: Vec<f32>,
    indices: Vec<u32>,
    weld: FxHashMap<[u32; 8], u32>,
}

/// `x` as f32 with -0 made +0 (so that equal coordinates weld).
fn f32_of(x: f64) -> f32 {
    let y = x as f32;
    if y == 0.0 {
        0.0
    } else {
        y
    }
}

impl Prim {
    /// The index of the vertex (position, normal, uv), added if new.
    fn vertex(&mut self, p: [f32; 3], n: [f32; 3], uv: Option<[f32; 2]>) -> u32 {
        let t = uv.unwrap_or([0.0; 2]);
        let key = [p[0], p[1], p[2], n[0], n[1], n[2], t[0], t[1]].map(f32::to_bits);
        let next = (self.positions.len() / 3) as u32;
        *self.weld.entry(key).or_insert_with(|| {
            self.positions.extend_from_slice(&p);
            self.normals.extend_from_slice(&n);
            if let Some(t) = uv {
                self.uvs.extend_from_slice(&t);
            }
            next
        })
    }
}

/// The largest finite f32, as f64: coordinates beyond it cannot be written.
const F32_MAX: f64 = f32::MAX as f64;

/// The texture as an 8-bit sRGB PNG.
fn png_of(t: &Texture, material: &str) -> Result<Vec<u8>> {
    use ::image::ImageEncoder;
    let n = t.width as usize * t.height as usize;
    if n == 0 || t.texels.len() != n {
        return Err(Error::input(
            format!("material '{material}'"),
            format!(
                "texture '{}' has {} texels for {} x {}; it cannot be written",
                t.path,
                t.texels.len(),
                t.width,
                t.height
            ),
        ));
    }
    let encode = |c: f32| -> u8 {
        let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
        (crate::render::tonemap::linear_to_srgb(c as f64) * 255.0 + 0.5) as u8
    };
    let rgb: Vec<u8> = t.texels.iter().flat_map(|p| p.map(encode)).collect();
    let mut out = Vec::new();
    ::image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&rgb, t.width, t.height, ::image::ExtendedColorType::Rgb8)
        .map_err(|e| Error::Output {
            path: format!("texture '{}'", t.path),
            message: format!("PNG encoding failed: {e}"),
        })?;
    Ok(out)
}

/// Checks one polygon's values (see the module doc's errors).
fn check_polygon(scene: &Scene, p: &Polygon) -> Result<()> {
    if p.material >= scene.materials.len() || p.group >= scene.groups.len() {
        return Err(Error::input(
            &p.origin,
            "polygon refers to a missing material or group",
        ));
    }
    if let Some(bad) = p.vertices.iter().find(|v| !v.is_finite()) {
        return Err(Error::input(
            &p.origin,
            format!("vertex {bad} is not a finite number"),
        ));
    }
    if let Some(big) = p.vertices.iter().find(|v| v.abs().max_element() > F32_MAX) {
        return Err(Error::Output {
            path: format!("{}.glb", scene.name),
            message: format!(
                "{}: vertex {big} is beyond the f32 range of glTF positions; scale the scene down",
                p.origin
            ),
        });
    }
    if let Some(uv) = &p.uvs {
        if uv.len() != p.vertices.len() {
            return Err(Error::input(
                &p.origin,
                format!(
                    "{} texture coordinates for {} vertices",
                    uv.len(),
                    p.vertices.len()
                ),
            ));
        }
        if uv.iter().any(|t| !t.is_finite()) {
            return Err(Error::input(
                &p.origin,
                "texture coordinate is not a finite number",
            ));
        }
    }
    Ok(())
}

/// The rotation taking -Z to `forward` and +Y to `up` (both unit and orthogonal).
fn look_rotation(forward: DVec3, up: DVec3) -> [f32; 4] {
    let right = forward.cross(up);
    DQuat::from_mat3(&DMat3::from_cols(right, up, -forward))
        .normalize()
        .as_quat()
        .normalize()
        .to_array()
}

/// The scene as `.glb` bytes, and warnings for what does not round-trip (see the module doc).
pub fn scene_glb(scene: &Scene) -> Result<(Vec<u8>, Vec<Warning>)> {
    let mut warnings = Vec::new();
    let name = &scene.name;
    for m in &scene.materials {
        if !(m.rho.is_finite()
            && m.emission.is_finite()
            && m.rho.min_element() >= 0.0
            && m.emission.min_element() >= 0.0)
        {
            return Err(Error::input(
                format!("material '{}'", m.name),
                "reflectance and emission must be finite and non-negative",
            ));
        }
    }
    let mut bin = Bin::default();
    // Primitives per (group, material, textured), in that order.
    let mut prims: std::collections::BTreeMap<(usize, usize, bool), Prim> = Default::default();
    let mut skipped = 0usize;
    for p in &scene.polygons {
        check_polygon(scene, p)?;
        let Some((tris, normal)) = triangulation(&p.vertices) else {
            skipped += 1;
            continue;
        };
        let textured = scene.materials[p.material].texture.is_some() && p.uvs.is_some();
        let prim = prims.entry((p.group, p.material, textured)).or_default();
        let n = normal.to_array().map(f32_of);
        for t in tris {
            for k in t {
                let v = p.vertices[k].to_array().map(f32_of);
                let uv = match (&p.uvs, textured) {
                    (Some(uv), true) => {
                        let t: DVec2 = uv[k];
                        Some([f32_of(t.x), f32_of(1.0 - t.y)])
                    }
                    _ => None,
                };
                let i = prim.vertex(v, n, uv);
                prim.indices.push(i);
            }
        }
    }
    if skipped > 0 {
        warnings.push(Warning(format!(
            "scene '{name}': {skipped} polygon(s) with fewer than three corners or no area not written"
        )));
    }
    // Materials, images and textures, in order of first use.
    let mut materials: Vec<Value> = Vec::new();
    let mut material_of: FxHashMap<(usize, bool), usize> = FxHashMap::default();
    let mut images: Vec<Value> = Vec::new();
    let mut image_of: Vec<(usize, usize)> = Vec::new(); // (scene material with the texture, image)
    let mut emissive_strength = false;
    let mut lowered = Vec::new();
    for &(_, m, textured) in prims.keys() {
        if material_of.contains_key(&(m, textured)) {
            continue;
        }
        let mat = &scene.materials[m];
        let rho = mat.rho.to_array().map(f32_of);
        if mat.rho.max_element() > MAX_REFLECTANCE {
            lowered.push(format!("'{}'", mat.name));
        }
        let mut g = json!({
            "name": mat.name,
            "pbrMetallicRoughness": {
                "baseColorFactor": [rho[0], rho[1], rho[2], 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0
            }
        });
        let peak = mat.emission.max_element();
        if peak > 0.0 {
            let (factor, strength) = if peak > 1.0 {
                (mat.emission / peak, Some(peak))
            } else {
                (mat.emission, None)
            };
            let f = factor.to_array().map(|x| f32_of(x.clamp(0.0, 1.0)));
            g["emissiveFactor"] = json!(f);
            if let Some(s) = strength {
                if s > F32_MAX {
                    return Err(Error::Output {
                        path: format!("{name}.glb"),
                        message: format!(
                            "material '{}': emission {s} is beyond the f32 range of glTF",
                            mat.name
                        ),
                    });
                }
                g["extensions"] =
                    json!({"KHR_materials_emissive_strength": {"emissiveStrength": s as f32}});
                emissive_strength = true;
            }
        }
        if let (true, Some(t)) = (textured, &mat.texture) {
            // Identical textures (the same texels) are stored once.
            let same = image_of.iter().find(|&&(other, _)| {
                scene.materials[other].texture.as_ref().is_some_and(|o| {
                    o.width == t.width && o.height == t.height && o.texels == t.texels
                })
            });
            let image = match same {
                Some(&(_, image)) => image,
                None => {
                    let png = png_of(t, &mat.name)?;
                    let view = bin.view(&png, None);
                    images
                        .push(json!({"name": t.path, "bufferView": view, "mimeType": "image/png"}));
                    image_of.push((m, images.len() - 1));
                    images.len() - 1
                }
            };
            g["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": image});
        }
        materials.push(g);
        material_of.insert((m, textured), materials.len() - 1);
    }
    if !lowered.is_empty() {
        warnings.push(Warning(format!(
            "material(s) {} have a reflectance channel above {MAX_REFLECTANCE}: written as it is, but the glTF loader lowers it to {MAX_REFLECTANCE}",
            lowered.join(", ")
        )));
    }
    // One mesh and node per group.
    let mut meshes: Vec<Value> = Vec::new();
    let mut nodes: Vec<Value> = Vec::new();
    let mut current: Option<usize> = None;
    for (&(group, m, textured), prim) in &prims {
        if current != Some(group) {
            let g = &scene.groups[group];
            meshes.push(json!({"name": g, "primitives": []}));
            nodes.push(json!({"name": g, "mesh": meshes.len() - 1}));
            current = Some(group);
        }
        let position = bin.floats(&prim.positions, 3, "VEC3", true);
        let normal = bin.floats(&prim.normals, 3, "VEC3", false);
        let mut attributes = json!({"POSITION": position, "NORMAL": normal});
        if textured {
            attributes["TEXCOORD_0"] = json!(bin.floats(&prim.uvs, 2, "VEC2", false));
        }
        let indices = bin.indices(&prim.indices);
        if let Some(Value::Array(ps)) = meshes.last_mut().map(|m| &mut m["primitives"]) {
            ps.push(json!({"attributes": attributes, "indices": indices, "material": material_of[&(m, textured)], "mode": 4}));
        }
    }
    // The camera.
    let mut cameras: Vec<Value> = Vec::new();
    if let Some(cam) = &scene.camera {
        match cam.validate(&format!("scene '{name}': camera")) {
            Ok(()) => {
                let (_, up, forward) = cam.frame();
                let (lo, hi) = scene.bounds();
                let diagonal = (hi - lo).length();
                let znear = if diagonal.is_finite() {
                    (1e-3 * diagonal).clamp(1e-6, 1e30)
                } else {
                    1e-3
                };
                let eye = DVec3::from(cam.eye);
                if eye.abs().max_element() > F32_MAX {
                    warnings.push(Warning(format!(
                        "scene '{name}': the camera's eye is beyond the f32 range of glTF; camera not written"
                    )));
                } else {
                    cameras.push(
                        json!({"name": "camera", "type": "perspective", "perspective": {
                            "aspectRatio": (cam.width as f64 / cam.height as f64) as f32,
                            "yfov": cam.fov_y_deg.to_radians() as f32,
                            "znear": znear as f32
                        }}),
                    );
                    nodes.push(json!({"name": "camera", "camera": 0,
                        "translation": eye.to_array().map(f32_of),
                        "rotation": look_rotation(forward, up)}));
                }
            }
            Err(e) => warnings.push(Warning(format!("{e}; camera not written"))),
        }
    }
    // Point and spot luminaires.
    let mut lights: Vec<Value> = Vec::new();
    for l in &scene.luminaires {
        let why_not = match &l.distribution {
            Distribution::LinearSpot { .. } => Some(
                "a spot with a linear falloff (Mitsuba's) has no KHR_lights_punctual form (glTF spots fall off smoothly)"
                    .to_string(),
            ),
            Distribution::Ies(_) => {
                Some("an IES luminaire has no KHR_lights_punctual form".to_string())
            }
            Distribution::Spot {
                inner_deg,
                outer_deg,
            } if !(*outer_deg <= 90.0
                && outer_deg.to_radians() as f32 > 0.0
                && inner_deg.is_finite()) =>
            {
                Some(format!(
                    "its cone half-angle {outer_deg} degrees is outside glTF's (0, 90]"
                ))
            }
            _ => None,
        };
        let axis = (-l.world_from_luminaire.z_axis).try_normalize();
        let finite = l.position.is_finite()
            && l.position.abs().max_element() <= F32_MAX
            && l.scale.is_finite()
            && l.color.is_finite();
        let why_not = why_not.or_else(|| {
            (!finite || axis.is_none())
                .then(|| "its position, axis, scale or colour is not finite".to_string())
        });
        if let Some(why) = why_not {
            warnings.push(Warning(format!(
                "luminaire '{}' ({}) not written: {why}",
                l.name, l.origin
            )));
            continue;
        }
        let peak = l.color.max_element();
        let (color, intensity) = if peak > 0.0 && l.scale > 0.0 {
            (l.color / peak, l.scale * peak)
        } else {
            (DVec3::ONE, 0.0)
        };
        let mut light = json!({
            "name": l.name,
            "color": color.to_array().map(|c| f32_of(c.clamp(0.0, 1.0))),
            "intensity": intensity.min(F32_MAX) as f32,
        });
        match &l.distribution {
            Distribution::Spot {
                inner_deg,
                outer_deg,
            } => {
                light["type"] = json!("spot");
                // glTF wants inner < outer: a hard edge (inner = outer) is written with the
                // inner angle one f32 step below the outer one.
                let outer = outer_deg.to_radians() as f32;
                let mut inner = inner_deg.clamp(0.0, *outer_deg).to_radians() as f32;
                if inner >= outer {
                    inner = f32::from_bits(outer.to_bits() - 1);
                }
                light["spot"] = json!({"innerConeAngle": inner, "outerConeAngle": outer});
            }
            _ => light["type"] = json!("point"),
        }
        lights.push(light);
        let rotation = DQuat::from_rotation_arc(DVec3::NEG_Z, axis.unwrap_or(DVec3::NEG_Z))
            .as_quat()
            .normalize()
            .to_array();
        nodes.push(json!({
            "name": l.name,
            "translation": l.position.to_array().map(f32_of),
            "rotation": rotation,
            "extensions": {"KHR_lights_punctual": {"light": lights.len() - 1}}
        }));
    }
    let mut used = Vec::new();
    if emissive_strength {
        used.push("KHR_materials_emissive_strength");
    }
    if !lights.is_empty() {
        used.push("KHR_lights_punctual");
    }
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": concat!("radiosity ", env!("CARGO_PKG_VERSION"), " (scene)")},
    });
    // A glTF scene lists at least one node: a file with none has no scene.
    if !nodes.is_empty() {
        doc["scene"] = json!(0);
        doc["scenes"] = json!([{"name": name, "nodes": (0..nodes.len()).collect::<Vec<_>>()}]);
    }
    // glTF arrays, where present, must not be empty.
    let mut set = |key: &str, v: Value| {
        if v.as_array().is_some_and(|a| !a.is_empty()) {
            doc[key] = v;
        }
    };
    set("extensionsUsed", json!(used));
    set("nodes", json!(nodes));
    set("meshes", json!(meshes));
    set("materials", json!(materials));
    set("cameras", json!(cameras));
    let textures: Vec<Value> = (0..images.len()).map(|i| json!({"source": i})).collect();
    set("textures", json!(textures));
    set("images", json!(images));
    set("accessors", json!(bin.accessors));
    set("bufferViews", json!(bin.views));
    if !lights.is_empty() {
        doc["extensions"] = json!({"KHR_lights_punctual": {"lights": lights}});
    }
    let mut bytes = bin.bytes;
    while !bytes.len().is_multiple_of(4) {
        bytes.push(0);
    }
    if !bytes.is_empty() {
        doc["buffers"] = json!([{"byteLength": bytes.len()}]);
    }
    let encoding = |message: String| Error::Output {
        path: format!("{name}.glb"),
        message,
    };
    let json_bytes =
        serde_json::to_vec(&doc).map_err(|e| encoding(format!("GLB encoding failed: {e}")))?;
    let out = super::gltf::glb_container(json_bytes, bytes).map_err(|total| {
        encoding(format!(
            "GLB encoding failed: {total} bytes are more than the 4 GiB a binary glTF can hold"
        ))
    })?;
    Ok((out, warnings))
}

/// Writes [`scene_glb`]'s bytes to `path` (atomically); returns its warnings.
pub fn write_scene_glb(path: &Path, scene: &Scene) -> Result<Vec<Warning>> {
    let (bytes, warnings) = scene_glb_for(path, scene)?;
    write_atomic(path, &bytes)?;
    Ok(warnings)
}

/// [`scene_glb`] for a file to be written at `path`: an output error names that path.
pub fn scene_glb_for(path: &Path, scene: &Scene) -> Result<(Vec<u8>, Vec<Warning>)> {
    scene_glb(scene).map_err(|e| match e {
        Error::Output { message, .. } => Error::Output {
            path: path.display().to_string(),
            message,
        },
        e => e,
    })
}
