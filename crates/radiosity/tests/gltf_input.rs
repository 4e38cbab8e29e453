//! glTF 2.0 input (scene/gltf.rs): small files written by the tests themselves (JSON with
//! base64 data-URI buffers, or a .bin next to it, and .glb), loaded through the same `Source`
//! dispatch as the CLI. Transforms, groups, materials, textures, the camera, the solution
//! against the equivalent OBJ, and errors (missing buffer, truncated .glb) without panics.

use glam::{DMat4, DQuat, DVec3};
use radiosity::settings::Settings;
use radiosity::{pipeline, Source};
use serde_json::{json, Value};
use std::path::Path;

/// One triangle primitive: positions, optional indices and texture coordinates, material.
struct Prim {
    positions: Vec<[f32; 3]>,
    indices: Option<Vec<u32>>,
    uvs: Option<Vec<[f32; 2]>>,
    material: Option<usize>,
}

/// Builds the glTF JSON of `meshes` (name, primitives) with `nodes`, `materials` and the rest
/// of `extra` merged in, and the bytes of its single buffer.
fn build(meshes: &[(&str, Vec<Prim>)], mut doc: Value) -> (Value, Vec<u8>) {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut push = |bytes: Vec<u8>, acc: Value, target: u32| -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target}));
        bin.extend(bytes);
        let mut acc = acc;
        acc["bufferView"] = json!(views.len() - 1);
        accessors.push(acc);
        accessors.len() - 1
    };
    let mut json_meshes = Vec::new();
    for (name, prims) in meshes {
        let mut jp = Vec::new();
        for p in prims {
            let bytes: Vec<u8> = p
                .positions
                .iter()
                .flatten()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            let mut lo = [f32::MAX; 3];
            let mut hi = [f32::MIN; 3];
            for v in &p.positions {
                for c in 0..3 {
                    lo[c] = lo[c].min(v[c]);
                    hi[c] = hi[c].max(v[c]);
                }
            }
            let pos = push(
                bytes,
                json!({"componentType": 5126, "count": p.positions.len(), "type": "VEC3", "min": lo, "max": hi}),
                34962,
            );
            let mut attributes = json!({"POSITION": pos});
            if let Some(uv) = &p.uvs {
                let bytes = uv.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
                let t = push(
                    bytes,
                    json!({"componentType": 5126, "count": uv.len(), "type": "VEC2"}),
                    34962,
                );
                attributes["TEXCOORD_0"] = json!(t);
            }
            let mut prim = json!({"attributes": attributes, "mode": 4});
            if let Some(ix) = &p.indices {
                let bytes = ix.iter().flat_map(|x| x.to_le_bytes()).collect();
                let i = push(
                    bytes,
                    json!({"componentType": 5125, "count": ix.len(), "type": "SCALAR"}),
                    34963,
                );
                prim["indices"] = json!(i);
            }
            if let Some(m) = p.material {
                prim["material"] = json!(m);
            }
            jp.push(prim);
        }
        json_meshes.push(json!({"name": name, "primitives": jp}));
    }
    doc["asset"] = json!({"version": "2.0"});
    doc["meshes"] = json!(json_meshes);
    doc["accessors"] = json!(accessors);
    doc["bufferViews"] = json!(views);
    (doc, bin)
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Writes `doc` as a .gltf with the buffer embedded as a data URI.
fn write_embedded(dir: &Path, name: &str, (mut doc, bin): (Value, Vec<u8>)) -> std::path::PathBuf {
    doc["buffers"] = json!([{"byteLength": bin.len(),
        "uri": format!("data:application/octet-stream;base64,{}", base64(&bin))}]);
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    path
}

/// Writes `doc` as a .glb (JSON chunk and BIN chunk).
fn write_glb(dir: &Path, name: &str, (mut doc, mut bin): (Value, Vec<u8>)) -> std::path::PathBuf {
    doc["buffers"] = json!([{"byteLength": bin.len()}]);
    let mut j = serde_json::to_vec(&doc).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(j);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    let path = dir.join(name);
    std::fs::write(&path, out).unwrap();
    path
}

fn load(path: &Path) -> radiosity::Result<(radiosity::Scene, Vec<radiosity::scene::Warning>)> {
    Source::parse(path.to_str().unwrap()).load()
}

/// A quad [0, s]^2 in the xz plane at height y: facing up (+y) or down.
fn quad(s: f32, y: f32, up: bool) -> Vec<[f32; 3]> {
    if up {
        vec![[0.0, y, 0.0], [0.0, y, s], [s, y, s], [s, y, 0.0]]
    } else {
        vec![[0.0, y, 0.0], [s, y, 0.0], [s, y, s], [0.0, y, s]]
    }
}

fn quad_prim(positions: Vec<[f32; 3]>, material: usize) -> Prim {
    Prim {
        positions,
        indices: Some(vec![0, 1, 2, 0, 2, 3]),
        uvs: None,
        material: Some(material),
    }
}

/// A floor and an emissive panel above it, both under a node with translation, rotation and
/// scale: vertices are the transformed positions, groups the node names, materials as given;
/// the solution's energy balances.
#[test]
fn transformed_floor_and_panel() {
    let dir = tempfile::tempdir().unwrap();
    let (t, r, s) = (
        [1.0f32, 2.0, 3.0],
        [0.0f32, 0.38268343, 0.0, 0.9238795],
        [2.0f32, 1.0, 0.5],
    );
    let doc = json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "Room", "translation": t, "rotation": r, "scale": s, "children": [1, 2]},
            {"name": "Floor", "mesh": 0},
            {"name": "Lamp", "mesh": 1, "translation": [0.0, 0.0, 0.0]}
        ],
        "materials": [
            {"name": "floor", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 0.75, 1.0], "metallicFactor": 0.0}},
            {"name": "lamp", "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0},
             "emissiveFactor": [1.0, 0.5, 0.25],
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}}}
        ],
        "extensionsUsed": ["KHR_materials_emissive_strength"]
    });
    let floor = quad(2.0, 0.0, true);
    let lamp: Vec<[f32; 3]> = quad(0.5, 1.0, false)
        .iter()
        .map(|v| [v[0] + 0.75, v[1], v[2] + 0.75])
        .collect();
    let file = build(
        &[
            ("floor", vec![quad_prim(floor.clone(), 0)]),
            ("lamp", vec![quad_prim(lamp.clone(), 1)]),
        ],
        doc,
    );
    let path = write_embedded(dir.path(), "room.gltf", file);
    let (scene, warnings) = load(&path).unwrap();
    eprintln!("{warnings:?}");
    let world = DMat4::from_scale_rotation_translation(
        DVec3::from(s.map(|x| x as f64)),
        DQuat::from_array(r.map(|x| x as f64)).normalize(),
        DVec3::from(t.map(|x| x as f64)),
    );
    assert_eq!(scene.groups, vec!["Floor", "Lamp"]);
    assert_eq!(scene.polygons.len(), 4);
    for (k, p) in scene.polygons.iter().enumerate() {
        let src = if k < 2 { &floor } else { &lamp };
        let idx: [usize; 3] = if k % 2 == 0 { [0, 1, 2] } else { [0, 2, 3] };
        for (v, &i) in p.vertices.iter().zip(&idx) {
            let want = world.transform_point3(DVec3::from(src[i].map(|x| x as f64)));
            assert!((*v - want).length() < 1e-6, "{v} vs {want}");
        }
        assert_eq!(p.group, k / 2);
    }
    assert!(
        scene.polygons[3]
            .origin
            .contains("node 'Lamp' mesh 'lamp' primitive 0 triangle 1"),
        "{}",
        scene.polygons[3].origin
    );
    let floor_m = &scene.materials[scene.polygons[0].material];
    let lamp_m = &scene.materials[scene.polygons[2].material];
    assert_eq!(floor_m.rho, DVec3::new(0.5, 0.25, 0.75));
    assert_eq!(lamp_m.emission, DVec3::new(4.0, 2.0, 1.0));
    assert_eq!(lamp_m.rho, DVec3::ZERO);

    let mut settings = Settings::default();
    settings.render.enabled = false;
    let o =
        pipeline::run_source(&Source::parse(path.to_str().unwrap()), &settings, &|_| {}).unwrap();
    let names: Vec<&str> = o.report.groups.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, vec!["Floor", "Lamp"]);
    let e = &o.report.energy;
    // The panel is 0.5 x 0.5 scaled by 2 x 0.5: area 0.25, emitting pi * Ke each.
    let area = 0.25;
    for c in 0..3 {
        let want = std::f64::consts::PI * [4.0, 2.0, 1.0][c] * area;
        assert!(
            (e.emitted_w[c] / want - 1.0).abs() < 1e-9,
            "emitted {} vs {want}",
            e.emitted_w[c]
        );
        let out = e.absorbed_w[c] + e.escaped_w[c];
        let err = (out / e.emitted_w[c] - 1.0).abs();
        assert!(
            err < 0.005,
            "channel {c}: emitted {} vs absorbed + escaped {out}",
            e.emitted_w[c]
        );
    }
}

/// The same three-group scene as OBJ and as glTF (.glb) gives the same solution.
#[test]
fn same_solution_as_the_equivalent_obj() {
    let dir = tempfile::tempdir().unwrap();
    let floor = quad(2.0, 0.0, true);
    let lamp: Vec<[f32; 3]> = quad(0.5, 1.5, false)
        .iter()
        .map(|v| [v[0] + 0.75, v[1], v[2] + 0.75])
        .collect();
    // A wall at x = 0 facing +x.
    let wall = vec![
        [0.0f32, 0.0, 0.0],
        [0.0, 1.5, 0.0],
        [0.0, 1.5, 2.0],
        [0.0, 0.0, 2.0],
    ];
    let parts = [
        ("floor", &floor, 0usize),
        ("wall", &wall, 1),
        ("lamp", &lamp, 2),
    ];
    let mats = [
        ("white", [0.75f32, 0.75, 0.75], [0.0f32; 3]),
        ("red", [0.5, 0.125, 0.125], [0.0; 3]),
        ("light", [0.0, 0.0, 0.0], [8.0, 8.0, 4.0]),
    ];
    // OBJ: the same triangles in the same order.
    let mut obj = String::from("mtllib s.mtl\n");
    let mut mtl = String::new();
    for (name, kd, ke) in &mats {
        mtl += &format!(
            "newmtl {name}\nKd {} {} {}\nKe {} {} {}\n",
            kd[0], kd[1], kd[2], ke[0], ke[1], ke[2]
        );
    }
    let mut base = 1;
    for (name, v, m) in &parts {
        obj += &format!("o {name}\nusemtl {}\n", mats[*m].0);
        for p in v.iter() {
            obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
        }
        obj += &format!(
            "f {} {} {}\nf {} {} {}\n",
            base,
            base + 1,
            base + 2,
            base,
            base + 2,
            base + 3
        );
        base += 4;
    }
    std::fs::write(dir.path().join("s.obj"), obj).unwrap();
    std::fs::write(dir.path().join("s.mtl"), mtl).unwrap();
    let doc = json!({
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [{"name": "floor", "mesh": 0}, {"name": "wall", "mesh": 1}, {"name": "lamp", "mesh": 2}],
        "materials": mats.iter().map(|(n, kd, ke)| json!({"name": n, "emissiveFactor": ke,
            "pbrMetallicRoughness": {"baseColorFactor": [kd[0], kd[1], kd[2], 1.0], "metallicFactor": 0.0}})).collect::<Vec<_>>()
    });
    let meshes: Vec<(&str, Vec<Prim>)> = parts
        .iter()
        .map(|(n, v, m)| (*n, vec![quad_prim(v.to_vec(), *m)]))
        .collect();
    let glb = write_glb(dir.path(), "s.glb", build(&meshes, doc));
    let mut settings = Settings::default();
    settings.render.enabled = false;
    let run = |p: &Path| {
        pipeline::run_source(&Source::parse(p.to_str().unwrap()), &settings, &|_| {}).unwrap()
    };
    let a = run(&dir.path().join("s.obj"));
    let b = run(&glb);
    assert_eq!(a.mesh.patches.len(), b.mesh.patches.len());
    let rel = |x: f64, y: f64| (x - y).abs() / x.abs().max(y.abs()).max(1e-300);
    for (ga, gb) in a.report.groups.iter().zip(&b.report.groups) {
        assert_eq!(ga.name, gb.name);
        assert_eq!(ga.material, gb.material);
        for c in 0..3 {
            assert!(
                rel(ga.radiosity[c], gb.radiosity[c]) < 1e-9,
                "{}: {:?} vs {:?}",
                ga.name,
                ga.radiosity,
                gb.radiosity
            );
            assert!(
                rel(ga.irradiance[c], gb.irradiance[c]) < 1e-9,
                "{}: {:?} vs {:?}",
                ga.name,
                ga.irradiance,
                gb.irradiance
            );
        }
    }
    for (x, y) in a.solution.radiosity.iter().zip(&b.solution.radiosity) {
        for c in 0..3 {
            assert!(
                rel(x[c], y[c]) < 1e-9 || (x[c] - y[c]).abs() < 1e-12,
                "{x} vs {y}"
            );
        }
    }
}

/// A .gltf whose buffer file is missing: an error naming that file.
#[test]
fn missing_buffer_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let (mut doc, bin) = build(
        &[("floor", vec![quad_prim(quad(1.0, 0.0, true), 0)])],
        json!({"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}], "materials": [{}]}),
    );
    let path = dir.path().join("m.gltf");
    // A percent-encoding that is not UTF-8 (the crate's decoder would panic): an error.
    doc["buffers"] = json!([{"byteLength": bin.len(), "uri": "bad%FF.bin"}]);
    std::fs::write(&path, serde_json::to_string(&doc).unwrap()).unwrap();
    let e = load(&path).unwrap_err().to_string();
    assert!(
        e.contains("bad%FF.bin") && e.contains("percent-encoding"),
        "{e}"
    );
    doc["buffers"] = json!([{"byteLength": bin.len(), "uri": "gone.bin"}]);
    std::fs::write(&path, serde_json::to_string(&doc).unwrap()).unwrap();
    let e = load(&path).unwrap_err().to_string();
    eprintln!("{e}");
    assert!(e.contains("gone.bin") && e.contains("m.gltf"), "{e}");
    // With the file next to it, it loads.
    std::fs::write(dir.path().join("gone.bin"), &bin).unwrap();
    let (scene, _) = load(&path).unwrap();
    assert_eq!(scene.polygons.len(), 2);
    assert_eq!(scene.groups, vec!["floor"], "unnamed node: the mesh's name");
}

/// A .glb cut short at every length: an error (never a panic, never a scene).
#[test]
fn truncated_glb_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = build(
        &[("floor", vec![quad_prim(quad(1.0, 0.0, true), 0)])],
        json!({"scenes": [{"nodes": [0]}], "nodes": [{"name": "n", "mesh": 0}], "materials": [{}]}),
    );
    let full = write_glb(dir.path(), "full.glb", file);
    let bytes = std::fs::read(&full).unwrap();
    assert!(load(&full).is_ok());
    let cut = dir.path().join("cut.glb");
    for len in (0..bytes.len()).step_by(7).chain([bytes.len() - 1]) {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        let r = std::panic::catch_unwind(|| load(&cut));
        let r = r.unwrap_or_else(|_| panic!("panicked at length {len}"));
        let e = r
            .err()
            .unwrap_or_else(|| panic!("length {len} of {} loaded", bytes.len()));
        if len % 70 == 0 || len == bytes.len() - 1 {
            eprintln!("{len}: {e}");
        }
        assert!(e.to_string().contains("cut.glb"), "{e}");
    }
}

/// A 2 x 2 PNG (embedded as a data URI) multiplies the base colour factor, decoded from sRGB
/// to linear; the factor 1.0 is lowered to 0.95 with a warning.
#[test]
fn embedded_texture_multiplies_base_colour() {
    let dir = tempfile::tempdir().unwrap();
    let mut img = image::RgbImage::new(2, 2);
    for (x, y, p) in img.enumerate_pixels_mut() {
        *p = image::Rgb([
            if x == 0 { 255 } else { 0 },
            if y == 0 { 255 } else { 128 },
            64,
        ]);
    }
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let uri = format!("data:image/png;base64,{}", base64(&png));
    let doc = json!({
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "Tex", "mesh": 0}],
        "materials": [
            {"name": "tex", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 1.0, 1.0, 1.0], "baseColorTexture": {"index": 0}}}
        ],
        "textures": [{"source": 0}],
        "images": [{"uri": uri}]
    });
    let mut p = quad_prim(quad(1.0, 0.0, true), 0);
    p.uvs = Some(vec![[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]);
    let path = write_embedded(dir.path(), "t.gltf", build(&[("m", vec![p])], doc));
    let (scene, warnings) = load(&path).unwrap();
    let m = &scene.materials[0];
    assert_eq!(m.rho, DVec3::new(0.5, 0.95, 0.95));
    assert!(
        warnings
            .iter()
            .any(|w| w.0.contains("'tex'") && w.0.contains("lowered")),
        "{warnings:?}"
    );
    // The default metallicFactor 1 is named in one warning for the material.
    assert_eq!(
        warnings
            .iter()
            .filter(|w| w.0.contains("material 'tex'") && w.0.contains("metallicFactor"))
            .count(),
        1
    );
    let t = m.texture.as_ref().expect("texture");
    assert_eq!((t.width, t.height), (2, 2));
    let lin = |c: f64| {
        let c = c / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    // Texel (1, 1): red 0, green 128, blue 64.
    let texel = t.texels[3];
    assert!((texel[0] as f64).abs() < 1e-6);
    assert!(
        (texel[1] as f64 - lin(128.0)).abs() < 1e-5 && (texel[2] as f64 - lin(64.0)).abs() < 1e-5
    );
    // glTF uv (0, 0) is the image's top-left texel: full red, full green.
    let uv = scene.polygons[0].uvs.as_ref().expect("uvs");
    // glTF's v points down; the loader flips it to the texture's v-up convention.
    assert_eq!(uv[0], glam::DVec2::new(0.0, 1.0));
    assert_eq!(uv[1], glam::DVec2::new(0.0, 0.0));
    // A point inside the top-left texel (glTF uv 0.25, 0.25; corners sit on texel edges).
    let top_left = t.sample(0.75 * uv[0] + 0.25 * uv[2]);
    assert!(
        (top_left - DVec3::new(1.0, 1.0, lin(64.0))).length() < 1e-5,
        "{top_left}"
    );
    let rho = m.rho * top_left;
    assert!((rho - DVec3::new(0.5, 0.95, 0.95 * lin(64.0))).length() < 1e-5);
    // The scene validates (reflectance below 1 everywhere).
    scene.validate().unwrap();
}

/// A camera node becomes the scene camera: eye at the node, looking down its -Z.
#[test]
fn camera_node_is_the_scene_camera() {
    let dir = tempfile::tempdir().unwrap();
    // Rotated 90 degrees about +Y: -Z turns into -X.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let doc = json!({
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [
            {"name": "floor", "mesh": 0},
            {"name": "Cam", "camera": 0, "translation": [3.0, 1.0, 0.5], "rotation": [0.0, h, 0.0, h]},
            {"name": "Ortho", "camera": 1}
        ],
        "materials": [{}],
        "cameras": [
            {"type": "perspective", "perspective": {"yfov": 0.8, "aspectRatio": 1.5, "znear": 0.1}},
            {"type": "orthographic", "orthographic": {"xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}}
        ]
    });
    let path = write_embedded(
        dir.path(),
        "c.gltf",
        build(&[("floor", vec![quad_prim(quad(1.0, 0.0, true), 0)])], doc),
    );
    let (scene, warnings) = load(&path).unwrap();
    let cam = scene.camera.expect("camera");
    let eye = DVec3::from(cam.eye);
    assert!((eye - DVec3::new(3.0, 1.0, 0.5)).length() < 1e-6, "{eye}");
    let dir_ = (DVec3::from(cam.look_at) - eye).normalize();
    assert!(
        (dir_ - DVec3::new(-1.0, 0.0, 0.0)).length() < 1e-6,
        "{dir_}"
    );
    assert!((DVec3::from(cam.up) - DVec3::Y).length() < 1e-6);
    assert!((cam.fov_y_deg - 0.8f32 as f64 * 180.0 / std::f64::consts::PI).abs() < 1e-9);
    assert_eq!((cam.width, cam.height), (768, 512));
    assert!(
        warnings.iter().any(|w| w.0.contains("orthographic")),
        "{warnings:?}"
    );
}

/// A mirrored node (negative scale) keeps the front side: the floor still faces up.
#[test]
fn mirrored_node_keeps_the_front_side() {
    let dir = tempfile::tempdir().unwrap();
    let doc = json!({
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "m", "mesh": 0, "scale": [-1.0, 1.0, 1.0]}],
        "materials": [{}]
    });
    let path = write_embedded(
        dir.path(),
        "mirror.gltf",
        build(&[("floor", vec![quad_prim(quad(1.0, 0.0, true), 0)])], doc),
    );
    let (scene, _) = load(&path).unwrap();
    for p in &scene.polygons {
        let n = (p.vertices[1] - p.vertices[0]).cross(p.vertices[2] - p.vertices[0]);
        assert!(n.y > 0.0, "{n}");
    }
}

/// An accessor reaching past its buffer view: an error naming the node and mesh, no panic.
#[test]
fn accessor_outside_its_buffer_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let (mut doc, bin) = build(
        &[("floor", vec![quad_prim(quad(1.0, 0.0, true), 0)])],
        json!({"scenes": [{"nodes": [0]}], "nodes": [{"name": "N", "mesh": 0}], "materials": [{}]}),
    );
    doc["accessors"][0]["count"] = json!(400);
    let path = write_embedded(dir.path(), "a.gltf", (doc, bin));
    let e = load(&path).unwrap_err().to_string();
    eprintln!("{e}");
    assert!(
        e.contains("a.gltf") && e.contains("node 'N' mesh 'floor'"),
        "{e}"
    );
}

/// A base colour texture whose image file is missing: an error naming the image file and the
/// material.
#[test]
fn missing_image_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let doc = json!({
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "Tex", "mesh": 0}],
        "materials": [{"name": "wood", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [{"uri": "wood.png"}]
    });
    let mut p = quad_prim(quad(1.0, 0.0, true), 0);
    p.uvs = Some(vec![[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]);
    let path = write_embedded(dir.path(), "w.gltf", build(&[("m", vec![p])], doc));
    let e = load(&path).unwrap_err().to_string();
    eprintln!("{e}");
    assert!(
        e.contains("wood.png") && e.contains("'wood'") && e.contains("w.gltf"),
        "{e}"
    );
}

/// The built-in Cornell box written as glTF (one node per group, one primitive per material
/// in a group, polygons fanned into triangles) solves as the same box given directly (with
/// the f32 values a glTF file holds) to 1e-9.
#[test]
fn cornell_box_as_gltf_gives_the_same_solution() {
    let dir = tempfile::tempdir().unwrap();
    let original = radiosity::scene::builtin::cornell_box();
    let f = |x: f64| x as f32;
    // The reference: triangles in the order the file lists them, values rounded to f32.
    let mut reference = radiosity::Scene {
        name: "cornell".into(),
        groups: original.groups.clone(),
        materials: original
            .materials
            .iter()
            .map(|m| radiosity::Material {
                name: m.name.clone(),
                rho: m.rho.as_vec3().as_dvec3(),
                emission: m.emission.as_vec3().as_dvec3(),
                texture: None,
            })
            .collect(),
        ..Default::default()
    };
    let mut meshes = Vec::new();
    for (g, name) in original.groups.iter().enumerate() {
        let mut order: Vec<usize> = Vec::new();
        for p in original.polygons.iter().filter(|p| p.group == g) {
            if !order.contains(&p.material) {
                order.push(p.material);
            }
        }
        let mut prims = Vec::new();
        for &m in &order {
            let mut positions = Vec::new();
            for p in original
                .polygons
                .iter()
                .filter(|p| p.group == g && p.material == m)
            {
                let v: Vec<[f32; 3]> = p
                    .vertices
                    .iter()
                    .map(|v| [f(v.x), f(v.y), f(v.z)])
                    .collect();
                for k in 1..v.len() - 1 {
                    for c in [v[0], v[k], v[k + 1]] {
                        positions.push(c);
                    }
                    reference.polygons.push(radiosity::Polygon {
                        vertices: [v[0], v[k], v[k + 1]]
                            .iter()
                            .map(|c| DVec3::from(c.map(|x| x as f64)))
                            .collect(),
                        uvs: None,
                        material: m,
                        group: g,
                        origin: name.clone(),
                    });
                }
            }
            prims.push(Prim {
                positions,
                indices: None,
                uvs: None,
                material: Some(m),
            });
        }
        meshes.push((name.as_str(), prims));
    }
    let doc = json!({
        "scenes": [{"nodes": (0..original.groups.len()).collect::<Vec<_>>()}],
        "nodes": original.groups.iter().enumerate().map(|(g, n)| json!({"name": n, "mesh": g})).collect::<Vec<_>>(),
        "materials": reference.materials.iter().map(|m| json!({"name": m.name,
            "emissiveFactor": m.emission.as_vec3().to_array(),
            "pbrMetallicRoughness": {"baseColorFactor": [m.rho.x as f32, m.rho.y as f32, m.rho.z as f32, 1.0], "metallicFactor": 0.0}})).collect::<Vec<_>>()
    });
    let path = write_embedded(dir.path(), "cornell.gltf", build(&meshes, doc));
    let mut settings = Settings::default();
    settings.render.enabled = false;
    let a = pipeline::run(reference, &settings, &|_| {}).unwrap();
    let b =
        pipeline::run_source(&Source::parse(path.to_str().unwrap()), &settings, &|_| {}).unwrap();
    assert_eq!(a.mesh.patches.len(), b.mesh.patches.len());
    let rel = |x: f64, y: f64| (x - y).abs() / x.abs().max(y.abs()).max(1e-300);
    assert_eq!(a.report.groups.len(), b.report.groups.len());
    for (ga, gb) in a.report.groups.iter().zip(&b.report.groups) {
        assert_eq!(ga.name, gb.name);
        for c in 0..3 {
            assert!(
                rel(ga.radiosity[c], gb.radiosity[c]) < 1e-9,
                "{}: {:?} vs {:?}",
                ga.name,
                ga.radiosity,
                gb.radiosity
            );
        }
    }
    for c in 0..3 {
        assert!(rel(a.report.energy.absorbed_w[c], b.report.energy.absorbed_w[c]) < 1e-9);
    }
}

/// `KHR_lights_punctual`: a point light and a spot light become luminaires at their nodes'
/// world positions (the spot aimed along its node's -Z, here turned to point down), with RGB
/// intensity = intensity x color in candela; a directional light (3 lux, turned 60 degrees
/// down) becomes a sun. The probes then read the inverse-square cosine law exactly, plus the
/// sun's E cos(theta).
#[test]
fn punctual_lights_become_luminaires() {
    let dir = tempfile::tempdir().unwrap();
    // A quarter turn about +x takes -Z to -Y: the spot looks straight down.
    let down = DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2);
    // -Z turned 60 degrees down: the sun travels along (0, -sin 60, -cos 60).
    let sun = DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_3);
    let doc = json!({
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2, 3]}],
        "nodes": [
            {"name": "Floor", "mesh": 0},
            {"name": "Bulb", "translation": [1.0, 2.0, 1.0],
             "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"name": "Spot", "translation": [3.0, 2.0, 3.0],
             "rotation": [down.x as f32, down.y as f32, down.z as f32, down.w as f32],
             "extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"name": "Sun", "rotation": [sun.x as f32, sun.y as f32, sun.z as f32, sun.w as f32],
             "extensions": {"KHR_lights_punctual": {"light": 2}}}
        ],
        "materials": [{"name": "floor", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1.0], "metallicFactor": 0.0}}],
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"name": "bulb", "type": "point", "intensity": 100.0, "color": [1.0, 0.5, 0.25]},
            {"name": "spot", "type": "spot", "intensity": 400.0, "range": 10.0,
             "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.4}},
            {"name": "sun", "type": "directional", "intensity": 3.0}
        ]}}
    });
    let path = write_embedded(
        dir.path(),
        "lights.gltf",
        build(&[("floor", vec![quad_prim(quad(4.0, 0.0, true), 0)])], doc),
    );
    let (scene, warnings) = load(&path).unwrap();
    let text: Vec<&str> = warnings.iter().map(|w| w.0.as_str()).collect();
    assert!(!text.iter().any(|w| w.contains("directional")), "{text:?}");
    assert!(text.iter().any(|w| w.contains("`range`")), "{text:?}");
    assert_eq!(scene.luminaires.len(), 3);
    let (bulb, spot) = (&scene.luminaires[0], &scene.luminaires[1]);
    assert!((bulb.position - DVec3::new(1.0, 2.0, 1.0)).length() < 1e-6);
    // RGB intensity toward any direction = 100 x color.
    let rgb = bulb.color * bulb.candela(DVec3::NEG_Y);
    assert!(
        (rgb - DVec3::new(100.0, 50.0, 25.0)).length() < 1e-4,
        "{rgb}"
    );
    assert!((spot.position - DVec3::new(3.0, 2.0, 3.0)).length() < 1e-6);
    assert!((spot.candela(DVec3::NEG_Y) - 400.0).abs() < 1e-3);
    // 0.3 rad off the axis is between the cones, 0.5 rad outside.
    let off = |a: f64| DVec3::new(a.sin(), -a.cos(), 0.0);
    let mid = spot.candela(off(0.3));
    assert!(mid > 0.0 && mid < 400.0, "{mid}");
    assert_eq!(spot.candela(off(0.5)), 0.0);

    // Probes on the floor: the direct light is I cos / d^2 from both (photometric: lux).
    let mut settings = Settings::default();
    settings.measure.photometric = true;
    settings.render.enabled = false;
    settings.probes = vec![
        radiosity::settings::ProbeSpec {
            name: "under the bulb".into(),
            p: [1.0, 0.0, 1.0],
            n: [0.0, 1.0, 0.0],
            surface: None,
        },
        radiosity::settings::ProbeSpec {
            name: "under the spot".into(),
            p: [3.0, 0.0, 3.0],
            n: [0.0, 1.0, 0.0],
            surface: None,
        },
    ];
    let o = pipeline::run(scene, &settings, &|_| {}).unwrap();
    let y = |c: [f64; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let bulb_y = 0.2126 * 100.0 + 0.7152 * 50.0 + 0.0722 * 25.0;
    // Under the bulb: the bulb at d = 2 (cos 1), the spot at d = sqrt(8 + 4) far outside
    // its cone.
    // The sun adds 3 cos(30 degrees) lux everywhere on the open floor (to 0.02 %: it is a
    // far spot whose 1/d^2 varies over the scene's depth).
    let sun_e = 3.0 * std::f64::consts::FRAC_PI_6.cos();
    let want = [
        bulb_y / 4.0 + sun_e,
        400.0 / 4.0 + bulb_y * (2.0 / 12f64.sqrt()) / 12.0 + sun_e,
    ];
    for (p, w) in o.report.probes.iter().zip(want) {
        let got = y(p.direct);
        assert!(
            (got - w).abs() < 2e-4 * sun_e,
            "{}: {got} against {w}",
            p.name
        );
    }
}

/// Accessors whose type or stride the `gltf` crate's readers do not expect (they would panic
/// on them): each is an error naming the file, node, mesh and accessor and what the type
/// must be, for render loading and bake loading alike.
#[test]
fn accessors_of_a_wrong_type_or_stride_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = quad_prim(quad(1.0, 0.0, true), 0);
    p.uvs = Some(vec![[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]);
    // Accessors: 0 POSITION, 1 TEXCOORD_0, 2 indices; views likewise.
    let (doc, bin) = build(
        &[("floor", vec![p])],
        json!({"scenes": [{"nodes": [0]}], "nodes": [{"name": "N", "mesh": 0}], "materials": [{}]}),
    );
    type Edit = fn(&mut Value);
    let cases: [(&str, Edit, &[&str]); 6] = [
        (
            "stride",
            |d| d["bufferViews"][0]["byteStride"] = json!(4),
            &["accessor 0", "byteStride 4", "12-byte"],
        ),
        (
            "float-indices",
            |d| d["accessors"][2]["componentType"] = json!(5126),
            &["accessor 2 (indices)", "FLOAT", "UNSIGNED_INT SCALAR"],
        ),
        (
            "u32-texcoord",
            |d| d["accessors"][1]["componentType"] = json!(5125),
            &["accessor 1 (TEXCOORD_0)", "UNSIGNED_INT", "VEC2"],
        ),
        (
            "u32-texcoord1",
            |d| {
                d["accessors"][1]["componentType"] = json!(5125);
                let a = d["meshes"][0]["primitives"][0]["attributes"]
                    .as_object_mut()
                    .unwrap();
                a.remove("TEXCOORD_0");
                a.insert("TEXCOORD_1".into(), json!(1));
            },
            &["accessor 1 (TEXCOORD_1)", "UNSIGNED_INT"],
        ),
        (
            "vec2-position",
            |d| d["accessors"][0]["type"] = json!("VEC2"),
            &["accessor 0 (POSITION)", "FLOAT VEC3"],
        ),
        (
            "no-accessors",
            |d| {
                d.as_object_mut().unwrap().remove("accessors");
            },
            &[
                "mesh 'floor' primitive 0",
                "names accessor",
                "0 accessor(s)",
            ],
        ),
    ];
    for (name, edit, expected) in cases {
        let mut d = doc.clone();
        edit(&mut d);
        let path = write_embedded(dir.path(), &format!("{name}.gltf"), (d, bin.clone()));
        let render = load(&path).map(|_| ()).unwrap_err().to_string();
        let bake = radiosity::scene::gltf::load_bake_input(&path)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        for e in [render, bake] {
            assert!(e.contains(&format!("{name}.gltf")), "{name}: {e}");
            assert!(!e.contains("reader failed"), "{name}: a caught panic: {e}");
            for x in expected {
                assert!(e.contains(x), "{name}: no '{x}' in: {e}");
            }
            if name != "no-accessors" {
                assert!(
                    e.contains("node 'N' mesh 'floor' primitive 0"),
                    "{name}: {e}"
                );
            }
        }
    }
}
