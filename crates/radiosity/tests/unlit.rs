//! The unlit fallback glTF (`bake::unlit`, `export::unlit`), read back from the written .glb as
//! a viewer would: the material, its base colour texture (decoded by the `gltf` crate) and
//! TEXCOORD_1.
//!
//! The scene is written by hand as a .gltf with an external .bin and external PNGs: a floor of
//! three parts under a 0.6 x 0.4 area light (radiance 5, facing down; black, so the floor's
//! irradiance is the closed form of a point under a parallel rectangle), each part its own
//! material:
//! - `checker`: baseColorFactor (0.9, 0.8, 0.7) times a 4 x 4 two-colour checker texture
//!   (NEAREST sampler, REPEAT, TEXCOORD_0 spanning it twice by four times);
//! - `plain`: a factor only, (0.2, 0.35, 0.5);
//! - `glow`: factor 0.3 and an emissive factor (0.04, 0.08, 0.12) times an emissive texture
//!   (a constant sRGB code 188, linear 0.5029) times KHR_materials_emissive_strength 2;
//! - `sign`: a small quad with a material that is KHR_materials_unlit already, which must stay
//!   as it is; and a LINES primitive that shares the checker material, which must keep the
//!   original (it has no TEXCOORD_1). Textures no material reads any more (the glow's
//!   emissive one) are dropped from the fallback.
//!
//! At every texel of the floor whose centre lies inside a triangle and whose footprint is at
//! least a texel away from the checker's edges, the decoded texel must equal
//! `exposure x (albedo x E_closed / pi + Le)` (exposure from the file's extras) within 1 %
//! (the lightmap's own error, under 1 % in `tests/lightmap.rs`) plus half an 8-bit step.

#[path = "support/khronos.rs"]
mod khronos;

use glam::{DMat4, DVec2, DVec3};
use radiosity::bake::LightmapSettings;
use radiosity::export::lightmap::{srgb_scale, viewer_exposure};
use radiosity::export::unlit::{encode_srgb8, unlit_glb, UnlitInfo};
use radiosity::render::tonemap::Curve;
use radiosity::scene::gltf::load_bake_input;
use radiosity::settings::Settings;
use radiosity::Solved;
use serde_json::json;
use std::path::{Path, PathBuf};

const LAMP_X: [f64; 2] = [-0.3, 0.3];
const LAMP_Z: [f64; 2] = [-0.2, 0.2];
const LAMP_H: f64 = 0.8;
const LAMP_L: f64 = 5.0;
const CHECKER_FACTOR: [f64; 3] = [0.9, 0.8, 0.7];
/// The checker's two sRGB colours.
const CHECKER: [[u8; 3]; 2] = [[200, 150, 90], [60, 120, 180]];
const PLAIN: [f64; 3] = [0.2, 0.35, 0.5];
const GLOW_FACTOR: f64 = 0.3;
const GLOW_EMISSION: [f64; 3] = [0.04, 0.08, 0.12];
const GLOW_STRENGTH: f64 = 2.0;
const GLOW_CODE: u8 = 188;

fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("radiosity-unlit-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A quad at height y over [x0, x1] x [z0, z1]: 4 corners (x0 z0, x0 z1, x1 z1, x1 z0) and two
/// triangles facing up (or down).
fn quad(x: [f64; 2], z: [f64; 2], y: f64, up: bool) -> (Vec<[f32; 3]>, Vec<u16>) {
    let p = [(x[0], z[0]), (x[0], z[1]), (x[1], z[1]), (x[1], z[0])]
        .map(|(a, b)| [a as f32, y as f32, b as f32])
        .to_vec();
    let i = if up {
        vec![0, 1, 2, 0, 2, 3]
    } else {
        vec![0, 2, 1, 0, 3, 2]
    };
    (p, i)
}

/// The checker floor's TEXCOORD_0 at world (x, z).
fn checker_uv(x: f64, z: f64) -> [f64; 2] {
    [2.0 * (x + 1.0), 2.0 * (z + 1.0)]
}

/// The checker's linear albedo at texture coordinates `uv` and how far (in world metres) the
/// point is from the nearest square edge.
fn checker_albedo(uv: [f64; 2]) -> (DVec3, f64) {
    let (i, j) = ((4.0 * uv[0]).floor() as i64, (4.0 * uv[1]).floor() as i64);
    let c = CHECKER[(i + j).rem_euclid(2) as usize].map(|c| srgb_to_linear(c as f64 / 255.0));
    let frac = |t: f64| {
        let f = 4.0 * t - (4.0 * t).floor();
        f.min(1.0 - f)
    };
    // One square is a quarter of a texture unit, 1 / 8 m.
    let edge = frac(uv[0]).min(frac(uv[1])) * 0.125;
    (DVec3::from(CHECKER_FACTOR) * DVec3::from(c), edge)
}

/// Writes the scene (see the module doc) as `dir/floor.gltf` with `floor.bin` and two PNGs.
fn write_scene(d: &Path) -> PathBuf {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut push = |bytes: Vec<u8>, acc: serde_json::Value, target: u32| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target}));
        bin.extend(bytes);
        let mut a = acc;
        a["bufferView"] = json!(views.len() - 1);
        accessors.push(a);
        accessors.len() - 1
    };
    let positions =
        |p: &[[f32; 3]], push: &mut dyn FnMut(Vec<u8>, serde_json::Value, u32) -> usize| {
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for v in p {
                for c in 0..3 {
                    lo[c] = lo[c].min(v[c]);
                    hi[c] = hi[c].max(v[c]);
                }
            }
            push(
                p.iter().flatten().flat_map(|x| x.to_le_bytes()).collect(),
                json!({"componentType": 5126, "count": p.len(), "type": "VEC3", "min": lo, "max": hi}),
                34962,
            )
        };
    let vec2 = |t: &[[f32; 2]], push: &mut dyn FnMut(Vec<u8>, serde_json::Value, u32) -> usize| {
        push(
            t.iter().flatten().flat_map(|x| x.to_le_bytes()).collect(),
            json!({"componentType": 5126, "count": t.len(), "type": "VEC2"}),
            34962,
        )
    };
    let index = |i: &[u16], push: &mut dyn FnMut(Vec<u8>, serde_json::Value, u32) -> usize| {
        push(
            i.iter().flat_map(|x| x.to_le_bytes()).collect(),
            json!({"componentType": 5123, "count": i.len(), "type": "SCALAR"}),
            34963,
        )
    };
    let mut prims = Vec::new();
    // Checker floor (material 0) with TEXCOORD_0.
    let (p, i) = quad([-1.0, 0.0], [-1.0, 1.0], 0.0, true);
    let uv: Vec<[f32; 2]> = p
        .iter()
        .map(|v| checker_uv(v[0] as f64, v[2] as f64).map(|x| x as f32))
        .collect();
    let (pa, ta, ia) = (
        positions(&p, &mut push),
        vec2(&uv, &mut push),
        index(&i, &mut push),
    );
    prims.push(
        json!({"attributes": {"POSITION": pa, "TEXCOORD_0": ta}, "indices": ia, "material": 0}),
    );
    // The LINES primitive sharing the checker material and the floor's accessors.
    let lines = json!({"attributes": {"POSITION": pa, "TEXCOORD_0": ta}, "mode": 1, "material": 0});
    // Plain floor (material 1), no texture coordinates.
    let (p, i) = quad([0.0, 1.0], [-1.0, 0.0], 0.0, true);
    let (pb, ib) = (positions(&p, &mut push), index(&i, &mut push));
    prims.push(json!({"attributes": {"POSITION": pb}, "indices": ib, "material": 1}));
    // Glowing floor (material 2), TEXCOORD_0 = (x, z).
    let (p, i) = quad([0.0, 1.0], [0.0, 1.0], 0.0, true);
    let uv: Vec<[f32; 2]> = p.iter().map(|v| [v[0], v[2]]).collect();
    let (pc, tc, ic) = (
        positions(&p, &mut push),
        vec2(&uv, &mut push),
        index(&i, &mut push),
    );
    prims.push(
        json!({"attributes": {"POSITION": pc, "TEXCOORD_0": tc}, "indices": ic, "material": 2}),
    );
    // Lamp (material 3), facing down.
    let (p, i) = quad(LAMP_X, LAMP_Z, LAMP_H, false);
    let (pl, il) = (positions(&p, &mut push), index(&i, &mut push));
    // Sign (material 4, unlit already), far off to the side, facing up.
    let (p, i) = quad([3.0, 3.2], [0.0, 0.2], 0.0, true);
    let (ps, is) = (positions(&p, &mut push), index(&i, &mut push));
    std::fs::write(d.join("floor.bin"), &bin).unwrap();
    let checker: Vec<u8> = (0..16)
        .flat_map(|k| CHECKER[((k % 4) + (k / 4)) % 2])
        .collect();
    std::fs::write(
        d.join("checker.png"),
        radiosity::export::image::png_rgb8(&checker, 4, 4, "checker").unwrap(),
    )
    .unwrap();
    std::fs::write(
        d.join("glow.png"),
        radiosity::export::image::png_rgb8(&[GLOW_CODE; 12], 2, 2, "glow").unwrap(),
    )
    .unwrap();
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_materials_emissive_strength", "KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2, 3, 4, 5]}],
        "nodes": [
            {"name": "checker", "mesh": 0}, {"name": "plain", "mesh": 1},
            {"name": "glow", "mesh": 2}, {"name": "lamp", "mesh": 3},
            {"name": "sign", "mesh": 4}, {"name": "lines", "mesh": 5},
        ],
        "meshes": [
            {"primitives": [prims[0]]}, {"primitives": [prims[1]]}, {"primitives": [prims[2]]},
            {"primitives": [{"attributes": {"POSITION": pl}, "indices": il, "material": 3}]},
            {"primitives": [{"attributes": {"POSITION": ps}, "indices": is, "material": 4}]},
            {"primitives": [lines]},
        ],
        "materials": [
            {"name": "checker", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.8, 0.7, 1.0],
                "baseColorTexture": {"index": 0}, "metallicFactor": 0.0}},
            {"name": "plain", "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.35, 0.5, 1.0],
                "metallicFactor": 0.0}},
            {"name": "glow", "pbrMetallicRoughness": {"baseColorFactor": [0.3, 0.3, 0.3, 1.0],
                "metallicFactor": 0.0},
                "emissiveFactor": GLOW_EMISSION, "emissiveTexture": {"index": 1, "texCoord": 0},
                "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": GLOW_STRENGTH}}},
            {"name": "lamp", "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0],
                "metallicFactor": 0.0}, "emissiveFactor": [1.0, 1.0, 1.0],
                "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": LAMP_L}}},
            {"name": "sign", "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.9, 0.1, 1.0],
                "metallicFactor": 0.0}, "extensions": {"KHR_materials_unlit": {}}},
        ],
        "samplers": [{"magFilter": 9728, "minFilter": 9728}],
        "textures": [{"sampler": 0, "source": 0}, {"source": 1}],
        "images": [{"uri": "checker.png"}, {"uri": "glow.png"}],
        "buffers": [{"uri": "floor.bin", "byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    let path = d.join("floor.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
    path
}

/// Solves and bakes `path`, writes the unlit glb next to it; returns its bytes and the page
/// size.
fn bake_unlit(path: &Path, lm: &LightmapSettings) -> (Vec<u8>, u32, u32) {
    let mut settings = Settings::default();
    settings.render.enabled = false;
    let (loaded, _) = radiosity::load(&[path.to_str().unwrap()]).unwrap();
    let solved = Solved::solve(loaded, &settings, &|_| {}).unwrap();
    let input = load_bake_input(path).unwrap();
    let (layout, lightmap, _) = solved.bake_lightmap(&input, lm, &|_, _, _| {}).unwrap();
    let page = radiosity::bake::unlit::radiance(&input, &layout, &lightmap, lm.padding);
    let exposure = viewer_exposure(srgb_scale(&lightmap.irradiance, &lightmap.covered));
    let rgb = encode_srgb8(&page.radiance, exposure, Curve::Linear);
    let info = UnlitInfo {
        pngs: vec![
            radiosity::export::image::png_rgb8(&rgb, page.width, page.height, "unlit").unwrap(),
        ],
        exposure_scale: exposure,
        curve: Curve::Linear,
        camera: None,
    };
    let glb = unlit_glb(&input, &layout, &info).unwrap();
    std::fs::write(path.with_file_name("unlit.glb"), &glb).unwrap();
    (glb, page.width, page.height)
}

/// A texel of the floor: node name, texel (x, y), world point at its centre, world size of a
/// texel there.
struct Sample {
    node: String,
    texel: (u32, u32),
    p: DVec3,
    size: f64,
}

/// Every texel whose centre lies inside a drawn triangle of `doc` (by 0.05 texel), located
/// through the file's own TEXCOORD_1 and world positions.
fn samples(doc: &gltf::Document, buffers: &[gltf::buffer::Data], w: u32, h: u32) -> Vec<Sample> {
    let size = DVec2::new(w as f64, h as f64);
    let mut out = Vec::new();
    for node in doc.default_scene().unwrap().nodes() {
        let Some(mesh) = node.mesh() else { continue };
        let world =
            DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(|x| x as f64)));
        for prim in mesh.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let r = prim.reader(|b| Some(&buffers[b.index()].0[..]));
            let pos: Vec<DVec3> = r
                .read_positions()
                .unwrap()
                .map(|p| world.transform_point3(DVec3::from(p.map(|x| x as f64))))
                .collect();
            let uv: Vec<DVec2> = r
                .read_tex_coords(1)
                .expect("TEXCOORD_1")
                .into_f32()
                .map(|t| DVec2::new(t[0] as f64, t[1] as f64) * size)
                .collect();
            let idx: Vec<u32> = r.read_indices().unwrap().into_u32().collect();
            for t in idx.chunks_exact(3) {
                let [a, b, c] = [0, 1, 2].map(|k| uv[t[k] as usize]);
                let pw = [0, 1, 2].map(|k| pos[t[k] as usize]);
                let area = (b - a).perp_dot(c - a);
                let world_area = (pw[1] - pw[0]).cross(pw[2] - pw[0]).length();
                let texel = (world_area / area.abs()).sqrt();
                let lo = a.min(b).min(c).floor().max(DVec2::ZERO);
                let hi = a.max(b).max(c).ceil();
                for y in lo.y as u32..(hi.y as u32).min(h) {
                    for x in lo.x as u32..(hi.x as u32).min(w) {
                        let q = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                        let wt = [
                            (c - b).perp_dot(q - b),
                            (a - c).perp_dot(q - c),
                            (b - a).perp_dot(q - a),
                        ]
                        .map(|v| v / area);
                        let inside = (0..3).all(|k| {
                            let (e0, e1) = ([b, c, a][k], [c, a, b][k]);
                            wt[k] * area.abs() / (e1 - e0).length() > 0.05
                        });
                        if inside {
                            out.push(Sample {
                                node: node.name().unwrap_or("").to_string(),
                                texel: (x, y),
                                p: pw[0] * wt[0] + pw[1] * wt[1] + pw[2] * wt[2],
                                size: texel,
                            });
                        }
                    }
                }
            }
        }
    }
    out
}

/// Irradiance at (x, 0, z) under the lamp (a downward-facing rectangle of radiance L):
/// L/2 times the signed sum over its four corner rectangles of
/// a/sqrt(a^2+h^2) atan(b/sqrt(a^2+h^2)) + b/sqrt(b^2+h^2) atan(a/sqrt(b^2+h^2)).
fn under_lamp(p: DVec3) -> f64 {
    let h = LAMP_H;
    let phi = |a: f64, b: f64| {
        let ra = (a * a + h * h).sqrt();
        let rb = (b * b + h * h).sqrt();
        a / ra * (b / ra).atan() + b / rb * (a / rb).atan()
    };
    let (a0, a1) = (LAMP_X[0] - p.x, LAMP_X[1] - p.x);
    let (b0, b1) = (LAMP_Z[0] - p.z, LAMP_Z[1] - p.z);
    0.5 * LAMP_L * (phi(a1, b1) - phi(a0, b1) - phi(a1, b0) + phi(a0, b0))
}

#[test]
fn the_unlit_texture_shows_albedo_times_irradiance_plus_emission() {
    let d = dir("floor");
    let path = write_scene(&d);
    let lm = LightmapSettings {
        size: 128,
        ..LightmapSettings::default()
    };
    let (glb, w, h) = bake_unlit(&path, &lm);
    khronos::validate(&path.with_file_name("unlit.glb"));
    let (doc, buffers, images) = gltf::import_slice(&glb).unwrap();
    let input: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let out_json: serde_json::Value = {
        let len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        serde_json::from_slice(&glb[20..20 + len]).unwrap()
    };
    let exposure = out_json["extras"]["radiosity"]["unlit"]["exposure_scale"]
        .as_f64()
        .unwrap();
    // Materials: the four lit ones unlit with the baked texture; the sign as in the input;
    // the lines primitive on a copy of the original checker material.
    let mut texture = None;
    for name in ["checker", "plain", "glow", "lamp"] {
        let m = doc.materials().find(|m| m.name() == Some(name)).unwrap();
        assert!(m.unlit(), "{name} is not unlit");
        let t = m.pbr_metallic_roughness().base_color_texture().unwrap();
        assert_eq!(t.tex_coord(), 1);
        assert_eq!(
            *texture.get_or_insert(t.texture().index()),
            t.texture().index()
        );
    }
    // The originals' textures no material reads any more are gone (the glow's emissive
    // texture); the checker stays for the lines' copy of its material.
    assert_eq!(
        doc.textures().count(),
        2,
        "the unlit texture and the checker"
    );
    assert_eq!(doc.images().count(), 2);
    let texture = doc.textures().nth(texture.unwrap()).unwrap();
    let img = &images[texture.source().index()];
    assert_eq!((img.width, img.height), (w, h));
    assert_eq!(img.format, gltf::image::Format::R8G8B8);
    let sign = out_json["materials"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "sign")
        .unwrap();
    assert_eq!(sign, &input["materials"][4]);
    let lines = &out_json["meshes"][5]["primitives"][0];
    assert_eq!(lines["mode"], 1);
    let kept = &out_json["materials"][lines["material"].as_u64().unwrap() as usize];
    assert_eq!(kept, &input["materials"][0], "the lines' material");

    let texel = |x: u32, y: u32| -> DVec3 {
        let k = 3 * (y * w + x) as usize;
        DVec3::from([0, 1, 2].map(|c| img.pixels[k + c] as f64))
    };
    let glow_le =
        DVec3::from(GLOW_EMISSION) * GLOW_STRENGTH * srgb_to_linear(GLOW_CODE as f64 / 255.0);
    let mut worst: std::collections::BTreeMap<&str, (f64, usize)> = Default::default();
    for s in samples(&doc, &buffers, w, h) {
        let (albedo, le) = match s.node.as_str() {
            "checker" => {
                let (a, edge) = checker_albedo(checker_uv(s.p.x, s.p.z));
                if edge < 1.0 * s.size {
                    continue;
                }
                (a, DVec3::ZERO)
            }
            "plain" => (DVec3::from(PLAIN), DVec3::ZERO),
            "glow" => (DVec3::splat(GLOW_FACTOR), glow_le),
            _ => continue,
        };
        let want = (albedo * under_lamp(s.p) / std::f64::consts::PI + le) * exposure;
        let code = texel(s.texel.0, s.texel.1);
        for c in 0..3 {
            if want[c] > 0.95 {
                continue; // clipped
            }
            let got = srgb_to_linear(code[c] / 255.0);
            // Half an 8-bit step at this code, in linear.
            let step = 0.5
                * (srgb_to_linear((code[c] + 1.0).min(255.0) / 255.0)
                    - srgb_to_linear(code[c] / 255.0));
            let err = ((got - want[c]).abs() - step).max(0.0) / want[c];
            let e = worst.entry(match s.node.as_str() {
                "checker" => "checker",
                "plain" => "plain",
                _ => "glow",
            });
            let slot = e.or_insert((0.0, 0));
            slot.0 = slot.0.max(err);
            slot.1 += 1;
        }
    }
    for part in ["checker", "plain", "glow"] {
        let (err, n) = worst.get(part).copied().unwrap_or((0.0, 0));
        assert!(n > 500, "{part}: {n} channel values tested");
        assert!(
            err < 0.01,
            "{part}: largest relative error {err:.4} beyond the 8-bit step ({n} values)"
        );
        eprintln!("{part}: {n} channel values, largest error {err:.4}");
    }
}

#[test]
fn the_cornell_box_fallback_is_valid_and_deterministic() {
    let d = dir("cornell");
    let path = d.join("cornell-box.glb");
    let s = radiosity::scene::builtin::builtin("cornell-box").unwrap();
    radiosity::export::scene_gltf::write_scene_glb(&path, &s).unwrap();
    let lm = LightmapSettings {
        size: 48,
        accuracy: 0.1,
        ..LightmapSettings::default()
    };
    let (a, _, _) = bake_unlit(&path, &lm);
    khronos::validate(&path.with_file_name("unlit.glb"));
    let (b, _, _) = bake_unlit(&path, &lm);
    assert_eq!(a, b, "two unlit outputs of one scene differ");
    let doc = gltf::Gltf::from_slice(&a).unwrap();
    assert!(doc.extensions_used().any(|e| e == "KHR_materials_unlit"));
    for m in doc.materials() {
        assert!(m.unlit(), "{:?}", m.name());
    }
}

#[test]
fn a_vertex_bake_fallback_shows_the_light_in_vertex_colours() {
    // The same floor scene baked per vertex: the fallback's lit materials are unlit with
    // their base colour texture kept and factor 1, the light in COLOR_0; at every vertex of
    // the untextured parts, COLOR_0 is what the still shows there,
    // tonemap(exposure x (albedo x E_closed / pi + Le)) in linear, within the vertex bake's
    // own error (1.5 % in tests/lightmap.rs) and the half-percent move of its measuring
    // point towards the centroid.
    let d = dir("vertex");
    let path = write_scene(&d);
    let mut settings = Settings::default();
    settings.render.enabled = false;
    let (loaded, _) = radiosity::load(&[path.to_str().unwrap()]).unwrap();
    let solved = Solved::solve(loaded, &settings, &|_| {}).unwrap();
    let input = load_bake_input(&path).unwrap();
    let lm = LightmapSettings::default();
    let e = solved.bake_vertices(&input, &lm, &|_| {}).unwrap();
    let all: Vec<DVec3> = e.iter().flatten().copied().collect();
    let exposure = viewer_exposure(srgb_scale(&all, &vec![true; all.len()]));
    let colours = radiosity::bake::unlit::vertex_colours(&input, &e, exposure, Curve::Linear);
    let glb =
        radiosity::export::unlit::vertex_unlit_glb(&input, colours, exposure, Curve::Linear, None)
            .unwrap();
    let out = d.join("vertex-unlit.glb");
    std::fs::write(&out, &glb).unwrap();
    khronos::validate(&out);
    let (doc, buffers, _) = gltf::import_slice(&glb).unwrap();
    let input_json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let out_json: serde_json::Value = {
        let len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        serde_json::from_slice(&glb[20..20 + len]).unwrap()
    };
    assert_eq!(
        out_json["extras"]["radiosity"]["unlit"]["exposure_scale"]
            .as_f64()
            .unwrap(),
        exposure
    );
    for name in ["checker", "plain", "glow", "lamp"] {
        let m = doc.materials().find(|m| m.name() == Some(name)).unwrap();
        assert!(m.unlit(), "{name} is not unlit");
        let pbr = m.pbr_metallic_roughness();
        assert_eq!(pbr.base_color_factor(), [1.0; 4], "{name}");
        assert_eq!(
            pbr.base_color_texture()
                .map(|t| (t.texture().index(), t.tex_coord())),
            (name == "checker").then_some((0, 0)),
            "{name}: the base colour texture kept as it was"
        );
    }
    // Only the checker texture is still read (the glow's emissive one is gone).
    assert_eq!(doc.textures().count(), 1);
    assert_eq!(doc.images().count(), 1);
    let sign = out_json["materials"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "sign")
        .unwrap();
    assert_eq!(sign, &input_json["materials"][4]);
    let lines = &out_json["meshes"][5]["primitives"][0];
    let kept = &out_json["materials"][lines["material"].as_u64().unwrap() as usize];
    assert_eq!(kept, &input_json["materials"][0], "the lines' material");
    let glow_le =
        DVec3::from(GLOW_EMISSION) * GLOW_STRENGTH * srgb_to_linear(GLOW_CODE as f64 / 255.0);
    let (mut tested, mut worst) = (0, 0.0f64);
    for node in doc.default_scene().unwrap().nodes() {
        let Some(mesh) = node.mesh() else { continue };
        for prim in mesh.primitives() {
            let r = prim.reader(|b| Some(&buffers[b.index()].0[..]));
            let colours: Option<Vec<[f32; 3]>> =
                r.read_colors(0).map(|c| c.into_rgb_f32().collect());
            let name = node.name().unwrap_or("");
            match name {
                "sign" | "lines" => {
                    assert!(colours.is_none(), "{name} has no baked colours");
                    continue;
                }
                _ => {}
            }
            let colours = colours.unwrap_or_else(|| panic!("{name}: COLOR_0"));
            let pos: Vec<DVec3> = r
                .read_positions()
                .unwrap()
                .map(|p| DVec3::from(p.map(|x| x as f64)))
                .collect();
            for (p, c) in pos.iter().zip(&colours) {
                assert!(c.iter().all(|&v| (0.0..=1.0).contains(&v)), "{name}: {c:?}");
                let (albedo, le) = match name {
                    "plain" => (DVec3::from(PLAIN), DVec3::ZERO),
                    "glow" => (DVec3::splat(GLOW_FACTOR), glow_le),
                    _ => continue,
                };
                let want = (albedo * under_lamp(*p) / std::f64::consts::PI + le) * exposure;
                for k in 0..3 {
                    if want[k] > 0.95 {
                        continue; // clipped
                    }
                    worst = worst.max((c[k] as f64 - want[k]).abs() / want[k]);
                    tested += 1;
                }
            }
        }
    }
    eprintln!("{tested} vertex channels, largest error {worst:.4}");
    assert!(tested >= 18, "{tested} vertex channels tested");
    assert!(
        worst < 0.03,
        "largest relative error {worst:.4} over {tested} values"
    );
}
