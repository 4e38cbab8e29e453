//! Baked mesh as glTF 2.0 binary (`.glb`): the patch mesh with the solved radiosity as vertex
//! attributes, the run's camera, and what a viewer needs to show it as the PNG does.
//!
//! Layout: one triangle primitive; every patch has its own vertices (so that a viewer can show
//! one flat value per patch and find patch outlines: an edge used by one triangle of its patch
//! is on the patch boundary). Each vertex carries its patch's smooth reconstruction there
//! (`mesh::SmoothField`: the node value, shifted so that the patch keeps its mean; neighbours
//! agree where the light is smooth and step where it changes sharply), and a triangle with
//! T-junction nodes on its edges is a fan around its centroid through them, so the mesh has
//! no cracks.
//!
//! - `COLOR_0` (float RGB, linear): the displayed radiance `exposure_scale * B / pi` (the same
//!   exposure as the PNG), clipped to [0, 1] as glTF requires, so that any unlit viewer shows
//!   the solution as the PNG does.
//! - `_RADIOSITY` (float RGB, application-specific): the smooth radiosity B at the vertex (its
//!   patch's reconstruction there) in W/m^2, unscaled.
//! - `_RADIOSITY_FLAT` (float RGB): the radiosity B of the patch the vertex belongs to.
//! - The material uses `KHR_materials_unlit`: what a viewer shows is the baked light.
//! - A perspective camera node: the camera of the run's image.
//! - `extras.radiosity`: units, exposure scale and tone curve of the PNG, the camera JSON,
//!   counts and timings (documented in the README).

use super::write_atomic;
use crate::error::{Error, Result};
use crate::export::report::Report;
use crate::mesh::PatchMesh;
use glam::{DMat3, DQuat, DVec3};
use serde_json::json;
use std::path::Path;

/// Builds the `.glb` bytes for `mesh` with per-patch radiosity `patch_b`; `report` is the run's
/// report (exposure, tone curve, camera, timings). Err says why the mesh cannot be encoded
/// (a binary glTF's lengths are 32-bit, so a file holds at most 4 GiB).
pub fn glb_bytes(
    mesh: &PatchMesh,
    patch_b: &[DVec3],
    report: &Report,
) -> std::result::Result<Vec<u8>, String> {
    let smooth = crate::mesh::SmoothField::new(mesh, patch_b);
    let exposure_scale = report.exposure_scale;
    // Vertices: (position, normal, smooth B, patch). Every patch gets its own.
    let mut verts: Vec<(DVec3, DVec3, DVec3, u32)> = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    // T-junctions: a node inside a patch's edge would leave a crack in a rasterized mesh, so
    // the triangles with such nodes on their edges are re-triangulated as a fan around their
    // centroid through those nodes. Node values on an edge are the linear interpolation of its
    // ends (the anchors), so the fan shows exactly the field of the original triangle.
    let tv = crate::mesh::t_vertices(mesh);
    let mut tv_at = 0usize;
    for (pi, p) in mesh.patches.iter().enumerate() {
        let first = verts.len() as u32;
        let cs = &p.corners[..p.n as usize];
        let vert_of = |node: u32| {
            let nd = &mesh.nodes[node as usize];
            (
                nd.position,
                nd.normal.try_normalize().unwrap_or(DVec3::Y),
                smooth.corner(pi as u32, node),
                pi as u32,
            )
        };
        for &c in cs {
            verts.push(vert_of(c));
        }
        // This patch's T-nodes per edge, in order along it.
        let mut on_edge: [Vec<u32>; 4] = Default::default();
        while tv_at < tv.len() && tv[tv_at].0 < pi as u32 {
            tv_at += 1;
        }
        while tv_at < tv.len() && tv[tv_at].0 == pi as u32 {
            let (_, k, t, node) = tv[tv_at];
            on_edge[k as usize].push(verts.len() as u32);
            // This patch's own field along its edge (the node may be another material's).
            let (a, b) = (cs[k as usize], cs[(k as usize + 1) % cs.len()]);
            let mut v = vert_of(node);
            v.2 = smooth.apply(
                pi as u32,
                smooth.nodes[a as usize] * (1.0 - t) + smooth.nodes[b as usize] * t,
            );
            verts.push(v);
            tv_at += 1;
        }
        let n = cs.len();
        // Triangles as (corner indices, which patch edge each triangle edge is, if any).
        let tris: Vec<([usize; 3], [Option<usize>; 3])> = if n == 4 {
            vec![
                ([0, 1, 2], [Some(0), Some(1), None]),
                ([0, 2, 3], [None, Some(2), Some(3)]),
            ]
        } else {
            vec![([0, 1, 2], [Some(0), Some(1), Some(2)])]
        };
        for (t, edges) in tris {
            let has_t = edges.iter().flatten().any(|&k| !on_edge[k].is_empty());
            if !has_t {
                indices.extend(t.iter().map(|&k| first + k as u32));
                continue;
            }
            let mut ring: Vec<u32> = Vec::new();
            for e in 0..3 {
                ring.push(first + t[e] as u32);
                if let Some(k) = edges[e] {
                    ring.extend(&on_edge[k]);
                }
            }
            let g = verts.len() as u32;
            let c3 = t.map(|k| verts[(first as usize) + k]);
            verts.push((
                (c3[0].0 + c3[1].0 + c3[2].0) / 3.0,
                p.normal,
                (c3[0].2 + c3[1].2 + c3[2].2) / 3.0,
                pi as u32,
            ));
            for k in 0..ring.len() {
                indices.extend([g, ring[k], ring[(k + 1) % ring.len()]]);
            }
        }
    }
    let nv = verts.len();
    let mut bin: Vec<u8> = Vec::new();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let push3 = |bin: &mut Vec<u8>, v: [f32; 3]| {
        for c in v {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    };
    for v in &verts {
        let p = v.0.as_vec3().to_array();
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
        push3(&mut bin, p);
    }
    let mut views = vec![0usize];
    views.push(bin.len());
    for v in &verts {
        push3(&mut bin, v.1.as_vec3().to_array());
    }
    views.push(bin.len());
    for v in &verts {
        let c = (v.2 * (exposure_scale / std::f64::consts::PI)).clamp(DVec3::ZERO, DVec3::ONE);
        push3(&mut bin, c.as_vec3().to_array());
    }
    views.push(bin.len());
    for v in &verts {
        push3(&mut bin, v.2.max(DVec3::ZERO).as_vec3().to_array());
    }
    views.push(bin.len());
    for v in &verts {
        push3(
            &mut bin,
            patch_b[v.3 as usize].max(DVec3::ZERO).as_vec3().to_array(),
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
            "tone_curve": report.settings.output.curve,
            "camera": cam,
            "patches": mesh.patches.len(),
            "elements": mesh.patches.len(),
            "nodes": mesh.nodes.len(),
            "solver": report.settings.solver.name(),
            "image_display": report.display,
            "timings_s": t,
            "solve_s": t.form_factors + t.solve
        }}
    });
    let json_bytes = serde_json::to_vec(&doc).map_err(|e| format!("GLB encoding failed: {e}"))?;
    glb_container(json_bytes, bin).map_err(|total| {
        format!(
            "GLB encoding failed: {total} bytes are more than the 4 GiB a binary glTF can hold; \
             use fewer patches"
        )
    })
}

/// The binary glTF container of a document's JSON and its binary chunk: the 12-byte header,
/// the JSON chunk padded with spaces and the BIN chunk padded with zeros to 4 bytes (left
/// out when `bin` is empty). Err: the total size, when it is more than the 4 GiB a GLB's
/// 32-bit lengths can hold. Every GLB writer of the crate goes through it.
pub fn glb_container(mut json: Vec<u8>, mut bin: Vec<u8>) -> std::result::Result<Vec<u8>, usize> {
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    if u32::try_from(total).is_err() {
        return Err(total);
    }
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    Ok(out)
}

/// Writes the baked mesh.
pub fn write_glb(path: &Path, mesh: &PatchMesh, patch_b: &[DVec3], report: &Report) -> Result<()> {
    let bytes = glb_bytes(mesh, patch_b, report).map_err(|message| Error::Output {
        path: path.display().to_string(),
        message,
    })?;
    write_atomic(path, &bytes)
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
        // The hierarchical solver's adaptive elements meet at T-junctions.
        // The default solver is the hierarchical one.
        let mut settings = Settings::default();
        settings.render.enabled = false;
        let o = run_source(&Source::Builtin("cornell-box".into()), &settings, &|_| {}).unwrap();
        let glb = glb_bytes(&o.mesh, &o.solution.radiosity, &o.report).unwrap();
        let (doc, bin) = chunks(&glb);
        let attrs = &doc["meshes"][0]["primitives"][0]["attributes"];
        let at_attr = |name: &str| attrs[name].as_u64().unwrap() as usize;
        let pos = vec3s(&doc, bin, at_attr("POSITION"));
        let smooth = vec3s(&doc, bin, at_attr("_RADIOSITY"));
        let flat = vec3s(&doc, bin, at_attr("_RADIOSITY_FLAT"));
        let color = vec3s(&doc, bin, at_attr("COLOR_0"));
        let field = crate::mesh::SmoothField::new(&o.mesh, &o.solution.radiosity);
        let scale = o.report.exposure_scale / std::f64::consts::PI;
        let close = |a: DVec3, b: DVec3| {
            (a - b).abs().max_element() <= 1e-5 * b.abs().max_element().max(1.0)
        };
        // Flat values are patch values; smooth values at nodes are the patch's reconstruction
        // there (`SmoothField::corner`). Patches by their flat value as the file stores it.
        let mut by_flat: std::collections::HashMap<[u32; 3], Vec<u32>> = Default::default();
        for (i, b) in o.solution.radiosity.iter().enumerate() {
            by_flat
                .entry(b.as_vec3().to_array().map(f32::to_bits))
                .or_default()
                .push(i as u32);
        }
        let mut by_pos: std::collections::HashMap<[i32; 3], Vec<usize>> = Default::default();
        for (i, n) in o.mesh.nodes.iter().enumerate() {
            by_pos
                .entry((n.position * 1e6).round().as_ivec3().to_array())
                .or_default()
                .push(i);
        }
        let (mut at_nodes, mut elsewhere) = (0, 0);
        for v in 0..pos.len() {
            assert!(o.solution.radiosity.iter().any(|b| close(flat[v], *b)));
            let want = (smooth[v] * scale).clamp(DVec3::ZERO, DVec3::ONE);
            assert!(close(color[v], want));
            match by_pos.get(&(pos[v] * 1e6).round().as_ivec3().to_array()) {
                Some(ids) => {
                    // At a node: its value, unless it closes a T-junction of another
                    // material's edge (then it carries that edge's interpolation).
                    let patches = &by_flat[&flat[v].as_vec3().to_array().map(f32::to_bits)];
                    if patches.iter().any(|&p| {
                        ids.iter()
                            .any(|&i| close(smooth[v], field.corner(p, i as u32)))
                    }) {
                        at_nodes += 1;
                    }
                }
                None => elsewhere += 1, // centroids of the fans that close T-junctions
            }
        }
        eprintln!("{at_nodes} vertices at nodes, {elsewhere} fan centroids");
        assert!(at_nodes as f64 > 0.95 * (pos.len() - elsewhere) as f64);
        assert!(elsewhere > 0 && elsewhere < at_nodes / 4);
        // No T-junctions: no vertex lies inside an edge of a triangle in its plane.
        let idx_acc = doc["meshes"][0]["primitives"][0]["indices"]
            .as_u64()
            .unwrap() as usize;
        let view =
            &doc["bufferViews"][doc["accessors"][idx_acc]["bufferView"].as_u64().unwrap() as usize];
        let at = view["byteOffset"].as_u64().unwrap() as usize;
        let count = doc["accessors"][idx_acc]["count"].as_u64().unwrap() as usize;
        let idx: Vec<usize> = (0..count)
            .map(|i| {
                u32::from_le_bytes(bin[at + 4 * i..at + 4 * i + 4].try_into().unwrap()) as usize
            })
            .collect();
        let normals = vec3s(&doc, bin, at_attr("NORMAL"));
        let cell = |p: DVec3| (p * 20.0).floor().as_ivec3().to_array();
        let mut grid: std::collections::HashMap<[i32; 3], Vec<usize>> = Default::default();
        for (v, p) in pos.iter().enumerate() {
            grid.entry(cell(*p)).or_default().push(v);
        }
        let mut t_junctions = 0;
        for t in idx.chunks(3) {
            let n = (pos[t[1]] - pos[t[0]])
                .cross(pos[t[2]] - pos[t[0]])
                .normalize();
            for e in 0..3 {
                let (a, b) = (pos[t[e]], pos[t[(e + 1) % 3]]);
                let (lo, hi) = (cell(a.min(b)), cell(a.max(b)));
                for x in lo[0]..=hi[0] {
                    for y in lo[1]..=hi[1] {
                        for z in lo[2]..=hi[2] {
                            for &v in grid.get(&[x, y, z]).map(Vec::as_slice).unwrap_or(&[]) {
                                if normals[v].dot(n) < 0.94 {
                                    continue;
                                }
                                let d = b - a;
                                let s = (pos[v] - a).dot(d) / d.length_squared();
                                if s > 1e-6
                                    && s < 1.0 - 1e-6
                                    && (a + d * s - pos[v]).length() < 1e-7
                                {
                                    t_junctions += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(
            !o.mesh.anchors.is_empty(),
            "the mesh has T-junction nodes to close"
        );
        assert_eq!(t_junctions, 0, "vertices inside triangle edges: cracks");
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
