//! The unlit fallback glTF: the lightmapped document (same nodes, meshes, TEXCOORD_1) whose lit
//! materials become `KHR_materials_unlit` with one base colour texture on the lightmap UVs
//! holding the final picture, so that any glTF viewer shows the baked light.
//!
//! What it holds, against [`super::lightmap::lightmapped_glb`]'s output:
//! - The texture on `TEXCOORD_1` is the unlit picture (`bake::unlit`'s radiance tone-mapped
//!   by [`encode_srgb8`]: `tonemap(exposure x (albedo x E / pi + Le))`, 8-bit sRGB, the stills'
//!   tone mapping of [`crate::render::tonemap::map`]) instead of the irradiance.
//! - Every material of a lightmapped primitive that is not `KHR_materials_unlit` already is
//!   replaced by `{"name", "doubleSided", "pbrMetallicRoughness": {"baseColorTexture":
//!   {"index": T, "texCoord": 1}, "metallicFactor": 0, "roughnessFactor": 1}, "extensions":
//!   {"KHR_materials_unlit": {}}, "extras"}` (the extension's recommended fallback: a viewer
//!   without it shows a rough dielectric with that base colour). Its own textures, factors and
//!   extensions are no longer referenced by it (three.js shows the base colour as it is,
//!   `toneMapping` off); textures, images and samplers nothing reads any more are dropped
//!   (`lightmap::drop_unused_textures`). Its `extras` keep the input's, with
//!   `radiosity_unlit` = `{"index": T, "texCoord": 1, "exposure_scale", "tone_curve"}`.
//! - Materials already unlit, and those of primitives the bake did not light, stay as they
//!   are; a primitive without `TEXCOORD_1` (points, lines, a mesh no node draws) that shared
//!   a replaced material gets a copy of the original.
//! - A paged lightmap: one such texture per page (`radiosity unlit P`), each material's base
//!   colour its page's (the lightmapped document's per-page materials), its
//!   `radiosity_unlit` with `"page": P`, and the root's `extras.radiosity.pages` listing
//!   `{"index"}` per page.
//! - No `_IRRADIANCE` (a vertex bake is not part of the fallback) and no lightmap extras; the
//!   root's `extras.radiosity` holds `unlit` (as above) and the run's camera.
//!
//! Inputs: the [`BakeInput`], the [`Layout`] and an [`UnlitInfo`] (the encoded PNG, exposure,
//! curve). Output: GLB bytes, self-contained as the lightmapped one.

use super::lightmap::{drop_unused_textures, glb, lightmapped_document, LightmapInfo};
use crate::bake::Layout;
use crate::error::Result;
use crate::render::tonemap::{self, Curve};
use crate::scene::gltf::BakeInput;
use serde_json::{json, Value};

/// What the unlit glTF needs besides the bake.
#[derive(Clone, Debug)]
pub struct UnlitInfo {
    /// The picture as an sRGB PNG over each lightmap page, in order ([`encode_srgb8`]).
    pub pngs: Vec<Vec<u8>>,
    /// Exposure scale it was tone-mapped with (radiance times this).
    pub exposure_scale: f64,
    /// Tone curve it was tone-mapped with.
    pub curve: Curve,
    /// The run's camera JSON, for viewers.
    pub camera: Option<Value>,
}

/// Display colour per texel: [`tonemap::map`] of each channel of `radiance` with `exposure`
/// and `curve` (what the stills show), 8-bit sRGB, RGB interleaved.
pub fn encode_srgb8(radiance: &[glam::DVec3], exposure: f64, curve: Curve) -> Vec<u8> {
    radiance
        .iter()
        .flat_map(|v| v.to_array())
        .map(|c| (tonemap::map(c, exposure, curve) * 255.0 + 0.5) as u8)
        .collect()
}

/// The unlit fallback glTF of `input` over `layout` (see the module doc), as GLB bytes.
pub fn unlit_glb(input: &BakeInput, layout: &Layout, info: &UnlitInfo) -> Result<Vec<u8>> {
    let lm = LightmapInfo {
        pngs: info.pngs.clone(),
        vertex_irradiance: None,
        scale: 1.0,
        unit: String::new(),
        exr_names: vec![String::new(); info.pngs.len()],
        camera: info.camera.clone(),
    };
    let (mut doc, bin) = lightmapped_document(input, layout, &lm)?;
    // The page textures (one unless paged), renamed.
    let paged = info.pngs.len() > 1;
    let textures: Vec<usize> = match doc["extras"]["radiosity"].get("pages") {
        Some(pages) => pages
            .as_array()
            .into_iter()
            .flatten()
            .map(|p| p["index"].as_u64().unwrap_or(0) as usize)
            .collect(),
        None => vec![doc["extras"]["radiosity"]["lightmap"]["index"]
            .as_u64()
            .unwrap_or(0) as usize],
    };
    for (p, &texture) in textures.iter().enumerate() {
        let name = if paged {
            format!("radiosity unlit {p}")
        } else {
            "radiosity unlit".to_string()
        };
        if let Some(t) = doc["textures"].get_mut(texture) {
            t["name"] = json!(name);
        }
        if let Some(i) = doc["textures"][texture]["source"].as_u64() {
            if let Some(img) = doc["images"].get_mut(i as usize) {
                img["name"] = json!(name);
            }
        }
    }
    let curve = match info.curve {
        Curve::Linear => "linear",
        Curve::Filmic => "filmic",
    };
    let describe = |texture: usize, page: Option<u64>| {
        let mut d = json!({
            "index": texture, "texCoord": 1, "encoding": "srgb",
            "quantity": "tonemap(exposure_scale x (albedo x E / pi + Le))",
            "exposure_scale": info.exposure_scale, "tone_curve": curve,
        });
        if let Some(p) = page {
            d["page"] = json!(p);
        }
        d
    };
    let description = describe(textures.first().copied().unwrap_or(0), None);
    // The lit materials: those the lightmapped document marked.
    // (Per material: the texture and page of its lightmap.)
    let n = doc["materials"].as_array().map_or(0, Vec::len);
    let mut lit = vec![false; n];
    let mut read = vec![(0usize, None); n];
    for (m, lit) in lit.iter_mut().enumerate() {
        let mat = &mut doc["materials"][m];
        let d = mat
            .get_mut("extras")
            .and_then(Value::as_object_mut)
            .and_then(|e| e.remove("radiosity_lightmap"));
        if let Some(d) = &d {
            read[m] = (
                d["index"].as_u64().unwrap_or(0) as usize,
                d.get("page").and_then(Value::as_u64),
            );
        }
        *lit = d.is_some();
        if mat["extras"].as_object().is_some_and(|e| e.is_empty()) {
            mat.as_object_mut().unwrap().remove("extras");
        }
    }
    replace_materials(
        &mut doc,
        &lit,
        |m, _| {
            json!({
                "baseColorTexture": {"index": read[m].0, "texCoord": 1},
                "metallicFactor": 0.0, "roughnessFactor": 1.0,
            })
        },
        &["name", "doubleSided"],
        |m| describe(read[m].0, read[m].1),
        // Primitives that cannot read the new texture keep the original material.
        |p| p["attributes"].get("TEXCOORD_1").is_some(),
    );
    let mut root = json!({ "unlit": description });
    if paged {
        root["pages"] = json!(textures
            .iter()
            .map(|&t| json!({ "index": t }))
            .collect::<Vec<_>>());
    }
    if let Some(c) = &info.camera {
        root["camera"] = c.clone();
    }
    doc["extras"]["radiosity"] = root;
    let mut bin = bin;
    drop_unused_textures(&mut doc, &mut bin, &input.file);
    glb(doc, bin, &input.file)
}

/// Makes every material `lit[m]` that is not unlit already `KHR_materials_unlit` with the
/// base colour `pbr(m, original)` (the `pbrMetallicRoughness` object), keeping its fields
/// named in `keep` and its `extras` (plus `radiosity_unlit` = `description(m)`); primitives
/// that do not `read` the new material (`read(primitive)` false)
/// but used a replaced one get a copy of the original. Declares the extension where any was
/// replaced; returns which were.
fn replace_materials(
    doc: &mut Value,
    lit: &[bool],
    pbr: impl Fn(usize, &Value) -> Value,
    keep: &[&str],
    description: impl Fn(usize) -> Value,
    read: impl Fn(&Value) -> bool,
) -> Vec<bool> {
    let n = doc["materials"].as_array().map_or(0, Vec::len);
    let mut replaced = vec![false; n];
    let mut originals = vec![Value::Null; n];
    for m in 0..n.min(lit.len()) {
        let mat = &mut doc["materials"][m];
        if !lit[m] || mat.pointer("/extensions/KHR_materials_unlit").is_some() {
            continue;
        }
        originals[m] = mat.clone();
        let mut extras = mat.get("extras").cloned().unwrap_or_else(|| json!({}));
        extras["radiosity_unlit"] = description(m);
        let mut new = json!({
            "pbrMetallicRoughness": pbr(m, mat),
            "extensions": {"KHR_materials_unlit": {}},
            "extras": extras,
        });
        for &k in keep {
            if let Some(v) = mat.get(k) {
                new[k] = v.clone();
            }
        }
        *mat = new;
        replaced[m] = true;
    }
    let mut copy_of: Vec<Option<usize>> = vec![None; n];
    let meshes = doc["meshes"].as_array().map_or(0, Vec::len);
    for mi in 0..meshes {
        let prims = doc["meshes"][mi]["primitives"]
            .as_array()
            .map_or(0, Vec::len);
        for pi in 0..prims {
            let p = &doc["meshes"][mi]["primitives"][pi];
            let Some(m) = p["material"].as_u64().map(|m| m as usize) else {
                continue;
            };
            if m >= n || !replaced[m] || read(p) {
                continue;
            }
            let c = match copy_of[m] {
                Some(c) => c,
                None => {
                    let mats = doc["materials"].as_array_mut().unwrap();
                    mats.push(originals[m].clone());
                    copy_of[m] = Some(mats.len() - 1);
                    mats.len() - 1
                }
            };
            doc["meshes"][mi]["primitives"][pi]["material"] = json!(c);
        }
    }
    if replaced.iter().any(|&r| r) {
        if !doc.get("extensionsUsed").is_some_and(Value::is_array) {
            doc["extensionsUsed"] = json!([]);
        }
        let used = doc["extensionsUsed"].as_array_mut().unwrap();
        if !used.iter().any(|e| e == "KHR_materials_unlit") {
            used.push(json!("KHR_materials_unlit"));
        }
    }
    replaced
}

/// The unlit fallback of a vertex bake, as GLB bytes: the input with its own vertices, every
/// lit primitive's `COLOR_0` replaced by `colours` (per instance, per input vertex: the
/// linear colour of `bake::unlit::vertex_colours`, which the viewer multiplies by the base
/// colour texture), and every lit material `KHR_materials_unlit` with its base colour
/// texture kept and its factor 1 (alpha kept). Materials unlit already, and their
/// primitives, stay as they are (their primitives get no colours); a primitive the bake did
/// not light that shared a replaced material gets a copy of the original. `exposure` and
/// `curve` are recorded in the materials' and the root's `extras.radiosity_unlit` /
/// `extras.radiosity.unlit`.
pub fn vertex_unlit_glb(
    input: &BakeInput,
    colours: Vec<Vec<[f32; 3]>>,
    exposure: f64,
    curve: Curve,
    camera: Option<Value>,
) -> Result<Vec<u8>> {
    let layout = Layout::identity(&input.instances);
    let lm = LightmapInfo {
        pngs: Vec::new(),
        vertex_irradiance: Some(colours),
        scale: 1.0,
        unit: String::new(),
        exr_names: Vec::new(),
        camera: camera.clone(),
    };
    let (mut doc, bin) = lightmapped_document(input, &layout, &lm)?;
    let curve = match curve {
        Curve::Linear => "linear",
        Curve::Filmic => "filmic",
    };
    let description = json!({
        "attribute": "COLOR_0",
        "quantity": "tonemap(exposure_scale x (albedo x E / pi + Le)) / base colour texture at the vertex",
        "exposure_scale": exposure, "tone_curve": curve,
    });
    let n = doc["materials"].as_array().map_or(0, Vec::len);
    let unlit_already = |doc: &Value, m: Option<usize>| {
        m.is_some_and(|m| {
            doc["materials"][m]
                .pointer("/extensions/KHR_materials_unlit")
                .is_some()
        })
    };
    // The baked primitives: their colours become COLOR_0 (but not under a material that is
    // unlit already), their materials are the lit ones.
    let mut lit = vec![false; n];
    let mut default_material: Option<usize> = None;
    let meshes = doc["meshes"].as_array().map_or(0, Vec::len);
    for mi in 0..meshes {
        let prims = doc["meshes"][mi]["primitives"]
            .as_array()
            .map_or(0, Vec::len);
        for pi in 0..prims {
            let p = &mut doc["meshes"][mi]["primitives"][pi];
            let Some(acc) = p["attributes"]
                .as_object_mut()
                .and_then(|a| a.remove("_IRRADIANCE"))
            else {
                continue;
            };
            let m = p["material"].as_u64().map(|m| m as usize);
            if unlit_already(&doc, m) {
                continue;
            }
            let p = &mut doc["meshes"][mi]["primitives"][pi];
            p["attributes"]["COLOR_0"] = acc;
            match m {
                Some(m) if m < n => lit[m] = true,
                Some(_) => {}
                None => {
                    let d = *default_material.get_or_insert_with(|| {
                        // glTF's default material, made explicit to carry the unlit one.
                        if !doc["materials"].is_array() {
                            doc["materials"] = json!([]);
                        }
                        let mats = doc["materials"].as_array_mut().unwrap();
                        mats.push(json!({"name": "radiosity default material"}));
                        mats.len() - 1
                    });
                    doc["meshes"][mi]["primitives"][pi]["material"] = json!(d);
                }
            }
        }
    }
    if let Some(d) = default_material {
        lit.resize(d + 1, false);
        lit[d] = true;
    }
    replace_materials(
        &mut doc,
        &lit,
        |_, mat| {
            let alpha = mat
                .pointer("/pbrMetallicRoughness/baseColorFactor/3")
                .and_then(Value::as_f64)
                .unwrap_or(1.0);
            let mut pbr = json!({
                "baseColorFactor": [1.0, 1.0, 1.0, alpha],
                "metallicFactor": 0.0, "roughnessFactor": 1.0,
            });
            if let Some(t) = mat.pointer("/pbrMetallicRoughness/baseColorTexture") {
                pbr["baseColorTexture"] = t.clone();
            }
            pbr
        },
        // The base colour texture stays, and with it its alpha.
        &["name", "doubleSided", "alphaMode", "alphaCutoff"],
        |_| description.clone(),
        |p| p["attributes"].get("COLOR_0").is_some(),
    );
    let mut root = json!({ "unlit": description });
    if let Some(c) = &camera {
        root["camera"] = c.clone();
    }
    doc["extras"]["radiosity"] = root;
    let mut bin = bin;
    drop_unused_textures(&mut doc, &mut bin, &input.file);
    glb(doc, bin, &input.file)
}
