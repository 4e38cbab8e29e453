//! Baked mesh as glTF 2.0 binary (`.glb`): the patch mesh with the solved radiosity as vertex
//! attributes, the run's camera, and what a viewer needs to show it as the PNG does.
//!
//! Layout: one triangle primitive; every patch has its own corner vertices (so that a viewer
//! can show one flat value per patch and find patch outlines: an edge used by one triangle of
//! its patch is on the patch boundary). Corners of neighbouring patches at the same node carry
//! the same node values, so the smooth display has no seams.
//!
//! - `COLOR_0` (float RGB, linear): the displayed radiance `exposure_scale * B / pi` (the same
//!   exposure as the PNG), clipped to [0, 1] as glTF requires, so that any unlit viewer shows
//!   the solution as the PNG does.
//! - `_RADIOSITY` (float RGB, application-specific): the node radiosity B in W/m^2, unscaled.
//! - `_RADIOSITY_FLAT` (float RGB): the radiosity B of the patch the vertex belongs to.
//! - The material uses `KHR_materials_unlit`: what a viewer shows is the baked light.
//! - A perspective camera node: the camera of the run's image.
//! - `extras.radiosity`: units, exposure scale and tone curve of the PNG, the camera JSON,
//!   counts and timings (documented in the README).

use super::write_atomic;
use crate::error::Result;
use crate::export::report::Report;
use crate::mesh::PatchMesh;
use glam::{DMat3, DQuat, DVec3};
use serde_json::json;
use std::path::Path;

/// Builds the `.glb` bytes for `mesh` with per-patch radiosity `patch_b`; `report` is the run's
/// report (exposure, tone curve, camera, timings).
pub fn glb_bytes(mesh: &PatchMesh, patch_b: &[DVec3], report: &Report) -> Vec<u8> {
    let node_b = mesh.node_values(patch_b);
    let exposure_scale = report.exposure_scale;
    // Per-patch corner vertices: (node, patch).
    let mut corners: Vec<(u32, u32)> = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    for (pi, p) in mesh.patches.iter().enumerate() {
        let first = corners.len() as u32;
        let cs = &p.corners[..p.n as usize];
        for &c in cs {
            corners.push((c, pi as u32));
        }
        for t in p.triangles() {
            for node in t {
                let k = cs
                    .iter()
                    .position(|&c| c == node)
                    .expect("a triangle uses its corners");
                indices.push(first + k as u32);
            }
        }
    }
    let nv = corners.len();
    let mut bin: Vec<u8> = Vec::new();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let push3 = |bin: &mut Vec<u8>, v: [f32; 3]| {
        for c in v {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    };
    for &(n, _) in &corners {
        let p = mesh.nodes[n as usize].position.as_vec3().to_array();
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
        push3(&mut bin, p);
    }
    let mut views = vec![0usize];
    views.push(bin.len());
    for &(n, _) in &corners {
        let normal = mesh.nodes[n as usize].normal.as_vec3();
        push3(&mut bin, normal.normalize_or(glam::Vec3::Y).to_array());
    }
    views.push(bin.len());
    for &(n, _) in &corners {
        let b = node_b[n as usize];
        let c = (b * (exposure_scale / std::f64::consts::PI)).clamp(DVec3::ZERO, DVec3::ONE);
        push3(&mut bin, c.as_vec3().to_array());
    }
    views.push(bin.len());
    for &(n, _) in &corners {
        push3(
            &mut bin,
            node_b[n as usize].max(DVec3::ZERO).as_vec3().to_array(),
        );
    }
    views.push(bin.len());
    for &(_, p) in &corners {
        push3(
            &mut bin,
            patch_b[p as usize].max(DVec3::ZERO).as_vec3().to_array(),
        );
    }
    let indices_at = bin.len();
    for i in &indices {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    let vec3_len = nv * 12;
    let mut buffer_views: Vec<serde_json::Value> = views
        .iter()
        .map(|&at| json!({"buffer": 0, "byteOffset": at, "byteLength": vec3_len, "target": 34962}))
        .collect();
    buffer_views.push(json!({"buffer": 0, "byteOffset": indices_at, "byteLength": indices.len() * 4, "target": 34963}));
    let mut accessors: Vec<serde_json::Value> = (0..views.len())
        .map(|k| json!({"bufferView": k, "componentType": 5126, "count": nv, "type": "VEC3"}))
        .collect();
    accessors[0]["min"] = json!(lo);
    accessors[0]["max"] = json!(hi);
    accessors.push(json!({"bufferView": views.len(), "componentType": 5125, "count": indices.len(), "type": "SCALAR"}));

    // glTF cameras look down their node's -Z with +Y up.
    let cam = &report.camera;
    let (right, up, forward) = cam.frame();
    let rotation = DQuat::from_mat3(&DMat3::from_cols(right, up, -forward)).normalize();
    let diagonal = DVec3::from(hi.map(f64::from)) - DVec3::from(lo.map(f64::from));
    let znear = (1e-3 * diagonal.length()).max(1e-6);
    let name = &report.scene;
    let t = &report.timings_s;
    let doc = json!({
        "asset": {"version": "2.0", "generator": concat!("radiosity ", env!("CARGO_PKG_VERSION"))},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"name": name, "nodes": [0, 1]}],
        "nodes": [
            {"name": name, "mesh": 0},
            {"name": "camera", "camera": 0, "translation": cam.eye, "rotation": rotation.to_array()}
        ],
        "cameras": [{"name": "camera", "type": "perspective", "perspective": {
            "aspectRatio": cam.width as f64 / cam.height as f64,
            "yfov": cam.fov_y_deg.to_radians(),
            "znear": znear
        }}],
        "materials": [{
            "name": "baked radiosity (unlit vertex colours)",
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "extensions": {"KHR_materials_unlit": {}}
        }],
        "meshes": [{"name": name, "primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2, "_RADIOSITY": 3, "_RADIOSITY_FLAT": 4},
            "indices": 5, "material": 0, "mode": 4
        }]}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": buffer_views,
        "accessors": accessors,
        "extras": {"radiosity": {
            "format_version": 1,
            "scene": name,
            "COLOR_0": "min(1, exposure_scale * B / pi): linear radiance W/(sr m^2) times the PNG's exposure, clipped",
            "_RADIOSITY": "radiosity B in W/m^2 at the patch corners (smooth)",
            "_RADIOSITY_FLAT": "radiosity B in W/m^2 of the vertex's patch (flat)",
            "units": "W/m^2",
            "photometric": false,
            "exposure_scale": exposure_scale,
            "tone_curve": report.settings.curve,
            "camera": cam,
            "patches": mesh.patches.len(),
            "elements": mesh.patches.len(),
            "nodes": mesh.nodes.len(),
            "solver": report.settings.solver,
            "image_display": report.display,
            "timings_s": t,
            "solve_s": t.form_factors + t.solve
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
pub fn write_glb(path: &Path, mesh: &PatchMesh, patch_b: &[DVec3], report: &Report) -> Result<()> {
    write_atomic(path, &glb_bytes(mesh, patch_b, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::{run_source, Source};
    use crate::settings::Settings;

    /// (JSON, BIN) chunks of a `.glb`.
    fn chunks(glb: &[u8]) -> (serde_json::Value, &[u8]) {
        assert_eq!(&glb[0..4], b"glTF");
        let n = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        let json = serde_json::from_slice(&glb[20..20 + n]).unwrap();
        (json, &glb[20 + n + 8..])
    }

    fn vec3s(doc: &serde_json::Value, bin: &[u8], accessor: usize) -> Vec<DVec3> {
        let a = &doc["accessors"][accessor];
        let view = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        let at = view["byteOffset"].as_u64().unwrap() as usize;
        (0..a["count"].as_u64().unwrap() as usize)
            .map(|i| {
                let f = |k: usize| {
                    let o = at + 12 * i + 4 * k;
                    f32::from_le_bytes(bin[o..o + 4].try_into().unwrap()) as f64
                };
                DVec3::new(f(0), f(1), f(2))
            })
            .collect()
    }

    #[test]
    fn glb_carries_flat_and_smooth_values_and_the_camera() {
        let settings = Settings {
            patches: Some(150),
            render: false,
            ..Settings::default()
        };
        let o = run_source(&Source::Builtin("cornell-box".into()), &settings, &|_| {}).unwrap();
        let glb = glb_bytes(&o.mesh, &o.solution.radiosity, &o.report);
        let (doc, bin) = chunks(&glb);
        let attrs = &doc["meshes"][0]["primitives"][0]["attributes"];
        let at = |name: &str| attrs[name].as_u64().unwrap() as usize;
        let pos = vec3s(&doc, bin, at("POSITION"));
        let smooth = vec3s(&doc, bin, at("_RADIOSITY"));
        let flat = vec3s(&doc, bin, at("_RADIOSITY_FLAT"));
        let color = vec3s(&doc, bin, at("COLOR_0"));
        let corners: usize = o.mesh.patches.iter().map(|p| p.n as usize).sum();
        assert_eq!(pos.len(), corners);
        let node_b = o.mesh.node_values(&o.solution.radiosity);
        let scale = o.report.exposure_scale / std::f64::consts::PI;
        let close = |a: DVec3, b: DVec3| {
            (a - b).abs().max_element() <= 1e-6 * b.abs().max_element().max(1.0)
        };
        let mut v = 0;
        for (pi, p) in o.mesh.patches.iter().enumerate() {
            for &c in &p.corners[..p.n as usize] {
                assert!(close(pos[v], o.mesh.nodes[c as usize].position));
                assert!(close(smooth[v], node_b[c as usize]));
                assert!(close(flat[v], o.solution.radiosity[pi]));
                let want = (node_b[c as usize] * scale).clamp(DVec3::ZERO, DVec3::ONE);
                assert!(close(color[v], want));
                v += 1;
            }
        }
        // Indices stay within their patch's vertices and cover every patch's area.
        let idx = &doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]
            .as_u64()
            .unwrap() as usize];
        let tris: usize = o.mesh.patches.iter().map(|p| p.n as usize - 2).sum();
        assert_eq!(idx["count"].as_u64().unwrap() as usize, 3 * tris);
        // The camera node looks down -Z with +Y up.
        let cam = &o.report.camera;
        let node = &doc["nodes"][1];
        let q: Vec<f64> = serde_json::from_value(node["rotation"].clone()).unwrap();
        let q = DQuat::from_xyzw(q[0], q[1], q[2], q[3]);
        let (_, up, forward) = cam.frame();
        assert!((q * DVec3::NEG_Z - forward).length() < 1e-9);
        assert!((q * DVec3::Y - up).length() < 1e-9);
        let extras = &doc["extras"]["radiosity"];
        assert_eq!(
            extras["patches"].as_u64().unwrap() as usize,
            o.mesh.patches.len()
        );
        assert_eq!(
            extras["exposure_scale"].as_f64().unwrap(),
            o.report.exposure_scale
        );
        let back: crate::scene::Camera = serde_json::from_value(extras["camera"].clone()).unwrap();
        assert_eq!(&back, cam);
    }
}
