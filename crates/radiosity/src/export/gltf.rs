//! Baked mesh as glTF 2.0 binary (`.glb`): the patch mesh with one vertex per node, and the
//! solved radiosity as vertex colours.
//!
//! - `COLOR_0` (float RGB, linear): the displayed radiance `exposure_scale * B / pi` (the same
//!   exposure as the PNG), clipped to [0, 1] as glTF requires, so that an unlit viewer shows
//!   the solution as the PNG does.
//! - `_RADIOSITY` (float RGB, an application-specific attribute): B in W/m^2, unscaled.
//! - The material uses `KHR_materials_unlit`: what a viewer shows is the baked light.
//! - `extras.radiosity`: units and the exposure scale, for tools that want the raw numbers.

use super::write_atomic;
use crate::error::Result;
use crate::mesh::PatchMesh;
use glam::DVec3;
use serde_json::json;
use std::path::Path;

/// Builds the `.glb` bytes for `mesh` with per-node radiosity `node_b`.
pub fn glb_bytes(
    mesh: &PatchMesh,
    node_b: &[DVec3],
    exposure_scale: f64,
    scene_name: &str,
) -> Vec<u8> {
    let nv = mesh.nodes.len();
    let mut indices: Vec<u32> = Vec::new();
    for p in &mesh.patches {
        for t in p.triangles() {
            indices.extend_from_slice(&t);
        }
    }
    let mut bin: Vec<u8> = Vec::new();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let push3 = |bin: &mut Vec<u8>, v: [f32; 3]| {
        for c in v {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    };
    for n in &mesh.nodes {
        let p = n.position.as_vec3().to_array();
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
        push3(&mut bin, p);
    }
    let normals_at = bin.len();
    for n in &mesh.nodes {
        push3(
            &mut bin,
            n.normal.as_vec3().normalize_or(glam::Vec3::Y).to_array(),
        );
    }
    let colors_at = bin.len();
    for b in node_b {
        let c = (*b * (exposure_scale / std::f64::consts::PI)).clamp(DVec3::ZERO, DVec3::ONE);
        push3(&mut bin, c.as_vec3().to_array());
    }
    let raw_at = bin.len();
    for b in node_b {
        push3(&mut bin, b.max(DVec3::ZERO).as_vec3().to_array());
    }
    let indices_at = bin.len();
    for i in &indices {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    let vec3_len = nv * 12;
    let doc = json!({
        "asset": {"version": "2.0", "generator": concat!("radiosity ", env!("CARGO_PKG_VERSION"))},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"name": scene_name, "nodes": [0]}],
        "nodes": [{"name": scene_name, "mesh": 0}],
        "materials": [{
            "name": "baked radiosity (unlit vertex colours)",
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "extensions": {"KHR_materials_unlit": {}}
        }],
        "meshes": [{"name": scene_name, "primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2, "_RADIOSITY": 3},
            "indices": 4, "material": 0, "mode": 4
        }]}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": vec3_len, "target": 34962},
            {"buffer": 0, "byteOffset": normals_at, "byteLength": vec3_len, "target": 34962},
            {"buffer": 0, "byteOffset": colors_at, "byteLength": vec3_len, "target": 34962},
            {"buffer": 0, "byteOffset": raw_at, "byteLength": vec3_len, "target": 34962},
            {"buffer": 0, "byteOffset": indices_at, "byteLength": indices.len() * 4, "target": 34963}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": nv, "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": 1, "componentType": 5126, "count": nv, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": nv, "type": "VEC3"},
            {"bufferView": 3, "componentType": 5126, "count": nv, "type": "VEC3"},
            {"bufferView": 4, "componentType": 5125, "count": indices.len(), "type": "SCALAR"}
        ],
        "extras": {"radiosity": {
            "COLOR_0": "min(1, exposure_scale * B / pi): linear radiance W/(sr m^2) times the PNG's exposure, clipped",
            "_RADIOSITY": "radiosity B in W/m^2",
            "exposure_scale": exposure_scale,
            "patches": mesh.patches.len()
        }}
    });
    let mut json_bytes = serde_json::to_vec(&doc).expect("plain data");
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// Writes the baked mesh.
pub fn write_glb(
    path: &Path,
    mesh: &PatchMesh,
    node_b: &[DVec3],
    exposure_scale: f64,
    scene_name: &str,
) -> Result<()> {
    write_atomic(path, &glb_bytes(mesh, node_b, exposure_scale, scene_name))
}
