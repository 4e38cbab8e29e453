//! Lightmap baking (`bake`, `export::lightmap`), measured on the written glTF: every check
//! reads the output .glb back with the `gltf` crate (its TEXCOORD_1 and world positions) and
//! the baked irradiance, so what is tested is what an engine would see.
//!
//! - A plane under a rectangular area light: texel irradiance against the closed form of a
//!   point under a parallel rectangle (within 1 %).
//! - The Cornell box as glTF: texels against an independent path tracer's irradiance at the
//!   texel points (mean within 1.5 %, each within its noise).
//! - Seams: on a sphere, the bilinear lookups on both sides of every UV-seam edge agree (under
//!   1 %).
//! - Leaks: a closed box with thick walls standing on a lit floor is dark inside, and the
//!   floor under it is dark; the floor next to it is lit.
//! - The output passes the Khronos validator, keeps the input's nodes, materials and
//!   texture coordinates, and is deterministic.

#[path = "support/khronos.rs"]
mod khronos;

use glam::{DMat4, DVec2, DVec3};
use radiosity::bake::{Lightmap, LightmapSettings};
use radiosity::export::lightmap::{encode_srgb8, lightmapped_glb, srgb_scale, LightmapInfo};
use radiosity::export::scene_gltf::write_scene_glb;
use radiosity::scene::gltf::load_bake_input;
use radiosity::scene::{Material, Polygon, Scene};
use radiosity::settings::Settings;
use radiosity::Solved;
use std::path::PathBuf;

fn quad(c: [f64; 3], u: [f64; 3], v: [f64; 3], material: usize, group: usize) -> Polygon {
    let (c, u, v) = (DVec3::from(c), DVec3::from(u), DVec3::from(v));
    Polygon {
        vertices: vec![c, c + u, c + u + v, c + v],
        uvs: None,
        material,
        group,
        origin: "test".into(),
    }
}

/// An axis-aligned box's six faces, facing out (or in, for a cavity).
fn boxed(lo: [f64; 3], hi: [f64; 3], inward: bool, material: usize, group: usize) -> Vec<Polygon> {
    let (l, h) = (DVec3::from(lo), DVec3::from(hi));
    let d = h - l;
    let mut f = vec![
        quad(
            [l.x, l.y, h.z],
            [d.x, 0.0, 0.0],
            [0.0, d.y, 0.0],
            material,
            group,
        ), // +z
        quad(
            [h.x, l.y, l.z],
            [-d.x, 0.0, 0.0],
            [0.0, d.y, 0.0],
            material,
            group,
        ), // -z
        quad(
            [h.x, l.y, h.z],
            [0.0, 0.0, -d.z],
            [0.0, d.y, 0.0],
            material,
            group,
        ), // +x
        quad(
            [l.x, l.y, l.z],
            [0.0, 0.0, d.z],
            [0.0, d.y, 0.0],
            material,
            group,
        ), // -x
        quad(
            [l.x, h.y, h.z],
            [d.x, 0.0, 0.0],
            [0.0, 0.0, -d.z],
            material,
            group,
        ), // +y
        quad(
            [l.x, l.y, l.z],
            [d.x, 0.0, 0.0],
            [0.0, 0.0, d.z],
            material,
            group,
        ), // -y
    ];
    if inward {
        for p in &mut f {
            p.vertices.reverse();
        }
    }
    f
}

fn scene(name: &str, polygons: Vec<Polygon>, materials: Vec<Material>, groups: &[&str]) -> Scene {
    Scene {
        name: name.into(),
        polygons,
        materials,
        groups: groups.iter().map(|s| s.to_string()).collect(),
        camera: None,
        luminaires: vec![],
    }
}

fn lamp(ke: f64) -> Material {
    Material {
        name: "lamp".into(),
        rho: DVec3::ZERO,
        emission: DVec3::splat(ke),
        texture: None,
    }
}

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("radiosity-lightmap-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Solves `scene` (written as .glb first, then loaded from it as a user's file would be) and
/// bakes it; returns the output .glb's bytes and the lightmap.
fn bake(
    scene: &Scene,
    tag: &str,
    lm: &LightmapSettings,
    settings: &Settings,
) -> (Vec<u8>, Lightmap, PathBuf) {
    let d = dir(tag);
    let input_path = d.join(format!("{tag}.glb"));
    write_scene_glb(&input_path, scene).unwrap();
    let (loaded, _) = radiosity::load(&[input_path.to_str().unwrap()]).unwrap();
    let solved = Solved::solve(loaded, settings, &|_| {}).unwrap();
    let input = load_bake_input(&input_path).unwrap();
    let (layout, lightmap, _) = solved.bake_lightmap(&input, lm, &|_, _, _| {}).unwrap();
    let scale = srgb_scale(&lightmap.irradiance, &lightmap.covered);
    let rgb = encode_srgb8(&lightmap.irradiance, scale);
    let info = LightmapInfo {
        pngs: radiosity::export::lightmap::page_pngs(&lightmap, &rgb, "lightmap").unwrap(),
        vertex_irradiance: None,
        scale,
        unit: "W/m^2".into(),
        exr_names: (0..lightmap.pages).map(|p| format!("x-{p}.exr")).collect(),
        camera: None,
    };
    let glb = lightmapped_glb(&input, &layout, &info).unwrap();
    let out = d.join(format!("{tag}-out.glb"));
    std::fs::write(&out, &glb).unwrap();
    (glb, lightmap, out)
}

/// A drawn triangle of the output: world corners, lightmap UVs (texel units), node name.
struct Tri {
    p: [DVec3; 3],
    uv: [DVec2; 3],
    node: String,
}

/// Every triangle of the output .glb with its TEXCOORD_1 in texel units of `lm` (of its stack
/// of pages, when paged: a primitive's page is its material's `radiosity_lightmap.page`).
fn triangles(glb: &[u8], lm: &Lightmap) -> Vec<Tri> {
    let (doc, buffers, _) = gltf::import_slice(glb).unwrap();
    let json = split_glb(glb).0;
    let size = DVec2::new(lm.width as f64, lm.page_height() as f64);
    let page_of = |mesh: usize, prim: usize| -> f64 {
        let m = &json["meshes"][mesh]["primitives"][prim]["material"];
        let page = m.as_u64().and_then(|m| {
            json["materials"][m as usize]["extras"]["radiosity_lightmap"]["page"].as_u64()
        });
        assert_eq!(
            page.is_some(),
            lm.pages > 1,
            "a paged lightmap's materials name their page"
        );
        page.unwrap_or(0) as f64
    };
    let mut out = Vec::new();
    fn walk(n: gltf::Node, parent: DMat4, f: &mut dyn FnMut(&gltf::Node, DMat4)) {
        let m = parent
            * DMat4::from_cols_array_2d(&n.transform().matrix().map(|c| c.map(|x| x as f64)));
        f(&n, m);
        for c in n.children() {
            walk(c, m, f);
        }
    }
    let scene = doc.default_scene().unwrap();
    for root in scene.nodes() {
        walk(root, DMat4::IDENTITY, &mut |node, world| {
            let Some(mesh) = node.mesh() else { return };
            for prim in mesh.primitives() {
                let r = prim.reader(|b| Some(&buffers[b.index()].0[..]));
                let pos: Vec<DVec3> = r
                    .read_positions()
                    .unwrap()
                    .map(|p| world.transform_point3(DVec3::from(p.map(|x| x as f64))))
                    .collect();
                let page = page_of(mesh.index(), prim.index());
                let uv: Vec<DVec2> = r
                    .read_tex_coords(1)
                    .expect("every primitive has TEXCOORD_1")
                    .into_f32()
                    .map(|t| (DVec2::new(t[0] as f64, t[1] as f64 + page)) * size)
                    .collect();
                let idx: Vec<u32> = r.read_indices().unwrap().into_u32().collect();
                for t in idx.chunks_exact(3) {
                    out.push(Tri {
                        p: [0, 1, 2].map(|k| pos[t[k] as usize]),
                        uv: [0, 1, 2].map(|k| uv[t[k] as usize]),
                        node: node.name().unwrap_or("").to_string(),
                    });
                }
            }
        });
    }
    out
}

/// Texels whose centre lies inside a triangle (strictly, by a margin of 0.05 texel), with the
/// world point there: (texel index, world point, triangle).
fn texel_points<'a>(tris: &'a [Tri], lm: &Lightmap) -> Vec<(usize, DVec3, &'a Tri)> {
    let mut out = Vec::new();
    for t in tris {
        let [a, b, c] = t.uv;
        let area = (b - a).perp_dot(c - a);
        if area.abs() < 1e-9 {
            continue;
        }
        let lo = a.min(b).min(c).floor().max(DVec2::ZERO);
        let hi = a.max(b).max(c).ceil();
        for y in lo.y as u32..(hi.y as u32).min(lm.height) {
            for x in lo.x as u32..(hi.x as u32).min(lm.width) {
                let q = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let w = [
                    (c - b).perp_dot(q - b),
                    (a - c).perp_dot(q - c),
                    (b - a).perp_dot(q - a),
                ]
                .map(|w| w / area);
                // Margin in texels: distance to each edge = w * height over that edge.
                let ok = (0..3).all(|k| {
                    let (e0, e1) = ([b, c, a][k], [c, a, b][k]);
                    w[k] * area.abs() / (e1 - e0).length() > 0.05
                });
                if ok {
                    let p = t.p[0] * w[0] + t.p[1] * w[1] + t.p[2] * w[2];
                    out.push(((y * lm.width + x) as usize, p, t));
                }
            }
        }
    }
    out
}

fn luminance(c: DVec3) -> f64 {
    c.dot(DVec3::new(0.2126, 0.7152, 0.0722))
}

/// Irradiance at (x, 0, z) on the floor from a downward-facing rectangle [x0, x1] x [z0, z1]
/// at height h of radiance L: L/2 * sum over the four corner rectangles (signed) of
/// a/sqrt(a^2+h^2) atan(b/sqrt(a^2+h^2)) + b/sqrt(b^2+h^2) atan(a/sqrt(b^2+h^2)).
fn under_rectangle(p: DVec3, x: [f64; 2], z: [f64; 2], h: f64, l: f64) -> f64 {
    let phi = |a: f64, b: f64| {
        let ra = (a * a + h * h).sqrt();
        let rb = (b * b + h * h).sqrt();
        a / ra * (b / ra).atan() + b / rb * (a / rb).atan()
    };
    let (a0, a1) = (x[0] - p.x, x[1] - p.x);
    let (b0, b1) = (z[0] - p.z, z[1] - p.z);
    0.5 * l * (phi(a1, b1) - phi(a0, b1) - phi(a1, b0) + phi(a0, b0))
}

fn quick_settings() -> Settings {
    let mut s = Settings::default();
    s.render.enabled = false;
    s
}

/// A 2 x 2 floor at y = 0 (facing up, reflectance 0.5) under a 0.6 x 0.4 lamp of radiance `l`
/// at y = 0.8 (facing down, black), off centre.
fn floor_and_lamp(name: &str, l: f64) -> Scene {
    let polys = vec![
        quad([-1.0, 0.0, 1.0], [2.0, 0.0, 0.0], [0.0, 0.0, -2.0], 0, 0),
        quad([-0.2, 0.8, -0.3], [0.6, 0.0, 0.0], [0.0, 0.0, 0.4], 1, 1),
    ];
    scene(
        name,
        polys,
        vec![Material::diffuse("white", [0.5; 3]), lamp(l)],
        &["floor", "lamp"],
    )
}

#[test]
fn a_plane_under_an_area_light_matches_the_closed_form() {
    // Floor 2 x 2 at y = 0 (facing up), a 0.6 x 0.4 lamp at y = 0.8 facing down, off centre.
    let l = 5.0;
    let s = floor_and_lamp("plane", l);
    let lm = LightmapSettings {
        size: 96,
        ..LightmapSettings::default()
    };
    let (glb, map, _) = bake(&s, "plane", &lm, &quick_settings());
    let tris = triangles(&glb, &map);
    let pts = texel_points(&tris, &map);
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for (k, p, t) in &pts {
        if t.node != "floor" {
            continue;
        }
        let want = under_rectangle(*p, [-0.2, 0.4], [-0.3, 0.1], 0.8, l);
        let got = luminance(map.irradiance[*k]);
        worst = worst.max((got - want).abs() / want);
        n += 1;
    }
    assert!(n > 2000, "{n} floor texels");
    assert!(
        worst < 0.01,
        "largest relative error {worst:.4} over {n} texels"
    );
}

#[test]
fn a_paged_lightmap_matches_the_closed_form_on_every_page_and_validates() {
    // The floor as 4 x 4 separate tiles (2 mm gaps: each its own chart) under the off-centre
    // lamp; at 2.5 cm texels a tile is about 20 texels, and pages of 48 texels hold a few
    // tiles each, so the floor's one primitive lies on several pages and must be split.
    let l = 5.0;
    let mut s = floor_and_lamp("paged", l);
    let tiles = (0..16).map(|k| {
        let (i, j) = (k / 4, k % 4);
        let (x, z) = (-1.0 + 0.5 * i as f64 + 0.001, 1.0 - 0.5 * j as f64 - 0.001);
        quad([x, 0.0, z], [0.498, 0.0, 0.0], [0.0, 0.0, -0.498], 0, 0)
    });
    // The one floor quad (the first polygon) replaced by the tiles, in the same order.
    s.polygons.splice(0..1, tiles);
    let lm = LightmapSettings {
        texel_size: Some(0.025),
        size: 48,
        paged: true,
        ..LightmapSettings::default()
    };
    let (glb, map, out) = bake(&s, "paged", &lm, &quick_settings());
    assert!(map.pages >= 3, "{} pages", map.pages);
    assert_eq!(map.height, map.pages * 48);
    // Every texel the floor's triangles cover, read through each primitive's own page.
    let tris = triangles(&glb, &map);
    let pts = texel_points(&tris, &map);
    let mut worst: f64 = 0.0;
    let mut per_page = vec![0usize; map.pages as usize];
    for (k, p, t) in &pts {
        if t.node != "floor" {
            continue;
        }
        let want = under_rectangle(*p, [-0.2, 0.4], [-0.3, 0.1], 0.8, l);
        let got = luminance(map.irradiance[*k]);
        worst = worst.max((got - want).abs() / want);
        per_page[*k / (48 * 48)] += 1;
    }
    let n: usize = per_page.iter().sum();
    assert!(n > 4000, "{n} floor texels");
    assert!(
        per_page.iter().filter(|&&c| c > 0).count() as u32 >= map.pages - 1,
        "floor texels per page {per_page:?}"
    );
    assert!(
        worst < 0.01,
        "largest relative error {worst:.4} over {n} texels"
    );
    // One texture per page, each read by a material; the floor split into primitives.
    let (json, _) = split_glb(&glb);
    let pages = json["extras"]["radiosity"]["pages"].as_array().unwrap();
    assert_eq!(pages.len(), map.pages as usize);
    for (p, page) in pages.iter().enumerate() {
        let readers = json["materials"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|m| m["extras"]["radiosity_lightmap"]["index"] == page["index"])
            .count();
        assert!(readers >= 1, "page {p}'s texture is read by no material");
    }
    let floor_prims = json["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "floor")
        .map(|m| m["primitives"].as_array().unwrap().len())
        .unwrap();
    assert!(floor_prims >= 2, "{floor_prims} floor primitives");
    eprintln!(
        "{} pages, floor texels per page {per_page:?}, {floor_prims} floor primitives, worst {worst:.4}",
        map.pages
    );
    khronos::validate(&out);
    // The unlit fallback: one base colour texture per page, each material its page's.
    let input = load_bake_input(&out.with_file_name("paged.glb")).unwrap();
    let layout = radiosity::bake::layout::layout(&input.instances, &lm, &input.file)
        .unwrap()
        .0;
    let radiance = radiosity::bake::unlit::radiance(&input, &layout, &map, lm.padding);
    let rgb = radiosity::export::unlit::encode_srgb8(
        &radiance.radiance,
        1.0,
        radiosity::render::tonemap::Curve::Linear,
    );
    let info = radiosity::export::unlit::UnlitInfo {
        pngs: radiosity::export::lightmap::page_pngs(&map, &rgb, "unlit").unwrap(),
        exposure_scale: 1.0,
        curve: radiosity::render::tonemap::Curve::Linear,
        camera: None,
    };
    let unlit = radiosity::export::unlit::unlit_glb(&input, &layout, &info).unwrap();
    let unlit_path = out.with_file_name("paged-unlit.glb");
    std::fs::write(&unlit_path, &unlit).unwrap();
    let (uj, _) = split_glb(&unlit);
    let mut textures = std::collections::BTreeSet::new();
    for m in uj["materials"].as_array().unwrap() {
        if let Some(d) = m["extras"].get("radiosity_unlit") {
            let t = &m["pbrMetallicRoughness"]["baseColorTexture"]["index"];
            assert_eq!(t, &d["index"]);
            textures.insert(t.as_u64().unwrap());
        }
    }
    assert!(
        textures.len() as u32 >= map.pages - 1,
        "{} unlit textures for {} pages",
        textures.len(),
        map.pages
    );
    khronos::validate(&unlit_path);
}

#[test]
fn the_cornell_box_agrees_with_a_path_tracer_at_the_texels() {
    let s = radiosity::scene::builtin::builtin("cornell-box").unwrap();
    let lm = LightmapSettings {
        size: 128,
        accuracy: 0.01,
        ..LightmapSettings::default()
    };
    let settings = quick_settings();
    let (glb, map, out) = bake(&s, "cornell", &lm, &settings);
    let tris = triangles(&glb, &map);
    let pts = texel_points(&tris, &map);
    // A path tracer over the same scene (its own geometry, materials and emission; it does not
    // read the radiosity solution).
    let (loaded, _) =
        radiosity::load(&[out.with_file_name("cornell.glb").to_str().unwrap()]).unwrap();
    let solved = Solved::solve(loaded, &settings, &|_| {}).unwrap();
    let view = solved.view(&settings);
    let step = (pts.len() / 150).max(1);
    let (mut sum_got, mut sum_want) = (0.0, 0.0);
    let mut outliers = 0;
    let mut m = 0;
    for (i, (k, p, t)) in pts.iter().enumerate().step_by(step) {
        let n = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).normalize();
        let want = radiosity::render::gather::path_traced_irradiance(&view, *p, n, 4096, 7, i);
        let got = map.irradiance[*k];
        let (g, w) = (luminance(got), luminance(want));
        sum_got += g;
        sum_want += w;
        // Path-traced noise at 4096 paths: about 1 % with light sampling; 5 % flags a real disagreement.
        if (g - w).abs() > 0.05 * w.max(0.05 * sum_want / (m + 1) as f64) {
            outliers += 1;
        }
        m += 1;
    }
    let ratio = sum_got / sum_want;
    eprintln!(
        "lightmap / path tracer mean {ratio:.4} over {m} texels, {outliers} off by more than 5 %"
    );
    assert!(m > 100, "{m} texels compared");
    assert!(
        (ratio - 1.0).abs() < 0.01,
        "lightmap / path tracer mean = {ratio:.4} over {m} texels"
    );
    assert!(
        outliers <= m / 20,
        "{outliers} of {m} texels off by more than 5 %"
    );
}

/// A UV sphere of radius r at c, welded (one vertex per position), as polygons.
fn sphere(c: DVec3, r: f64, nu: usize, nv: usize, material: usize, group: usize) -> Vec<Polygon> {
    let p = |i: usize, j: usize| {
        let th = std::f64::consts::PI * j as f64 / nv as f64;
        let ph = std::f64::consts::TAU * (i % nu) as f64 / nu as f64;
        c + r * DVec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin())
    };
    let mut out = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let (a, b, cc, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            let mut tri = |mut v: Vec<DVec3>| {
                // Outward: counter-clockwise seen from outside.
                if (v[1] - v[0])
                    .cross(v[2] - v[0])
                    .dot(v[0] + v[1] + v[2] - 3.0 * c)
                    < 0.0
                {
                    v.reverse();
                }
                out.push(Polygon {
                    vertices: v,
                    uvs: None,
                    material,
                    group,
                    origin: "sphere".into(),
                })
            };
            if j > 0 {
                tri(vec![a, d, b]);
            }
            if j + 1 < nv {
                tri(vec![b, d, cc]);
            }
        }
    }
    out
}

#[test]
fn seams_on_a_sphere_agree_on_both_sides() {
    let mut polys = sphere(DVec3::new(0.0, 0.6, 0.0), 0.5, 32, 16, 0, 0);
    polys.push(quad(
        [-2.0, 0.0, 2.0],
        [4.0, 0.0, 0.0],
        [0.0, 0.0, -4.0],
        0,
        1,
    ));
    polys.push(quad(
        [-0.5, 2.0, -0.2],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 0.8],
        1,
        2,
    ));
    let s = scene(
        "sphere",
        polys,
        vec![Material::diffuse("white", [0.6; 3]), lamp(8.0)],
        &["ball", "floor", "lamp"],
    );
    let lm = LightmapSettings {
        size: 160,
        ..LightmapSettings::default()
    };
    let (glb, map, _) = bake(&s, "sphere", &lm, &quick_settings());
    let tris: Vec<Tri> = triangles(&glb, &map)
        .into_iter()
        .filter(|t| t.node == "ball")
        .collect();
    // Seam edges: the same world edge with different lightmap UVs on its two triangles.
    use std::collections::HashMap;
    let key = |p: DVec3| p.as_vec3().to_array().map(f32::to_bits);
    let mut edges: HashMap<_, Vec<(DVec2, DVec2)>> = HashMap::new();
    for t in &tris {
        for e in 0..3 {
            let (i, j) = (e, (e + 1) % 3);
            let (ki, kj) = (key(t.p[i]), key(t.p[j]));
            if ki == kj {
                continue;
            }
            let v = if ki < kj {
                (t.uv[i], t.uv[j])
            } else {
                (t.uv[j], t.uv[i])
            };
            edges
                .entry(if ki < kj { (ki, kj) } else { (kj, ki) })
                .or_default()
                .push(v);
        }
    }
    let look = |p: DVec2| -> f64 {
        let q = p - DVec2::splat(0.5);
        let (x0, y0) = (q.x.floor(), q.y.floor());
        let (fx, fy) = (q.x - x0, q.y - y0);
        let at = |x: f64, y: f64| {
            let xi = (x as i64).clamp(0, map.width as i64 - 1) as usize;
            let yi = (y as i64).clamp(0, map.height as i64 - 1) as usize;
            luminance(map.irradiance[yi * map.width as usize + xi])
        };
        at(x0, y0) * (1.0 - fx) * (1.0 - fy)
            + at(x0 + 1.0, y0) * fx * (1.0 - fy)
            + at(x0, y0 + 1.0) * (1.0 - fx) * fy
            + at(x0 + 1.0, y0 + 1.0) * fx * fy
    };
    let mean: f64 = map
        .irradiance
        .iter()
        .zip(&map.covered)
        .filter(|(_, &c)| c)
        .map(|(e, _)| luminance(*e))
        .sum::<f64>()
        / map.covered.iter().filter(|&&c| c).count() as f64;
    let (mut seams, mut worst) = (0, 0.0f64);
    for sides in edges.values() {
        if sides.len() != 2 {
            continue;
        }
        let ((a0, a1), (b0, b1)) = (sides[0], sides[1]);
        if (a0 - b0).length() < 1e-3 && (a1 - b1).length() < 1e-3 {
            continue; // not a seam
        }
        seams += 1;
        for s in 0..8 {
            let t = (s as f64 + 0.5) / 8.0;
            let (va, vb) = (look(a0.lerp(a1, t)), look(b0.lerp(b1, t)));
            let jump = (va - vb).abs() / (0.5 * (va + vb)).max(0.1 * mean);
            worst = worst.max(jump);
        }
    }
    let ball: f64 = texel_points(&tris, &map)
        .iter()
        .map(|(k, _, _)| luminance(map.irradiance[*k]))
        .fold(0.0, f64::max);
    assert!(ball > 1.0, "the ball is lit ({ball})");
    assert!(seams > 20, "{seams} seam edges on the sphere");
    assert!(
        worst < 0.01,
        "largest jump across a seam {worst:.4} over {seams} seam edges"
    );
}

#[test]
fn a_closed_box_on_a_lit_floor_is_dark_inside_and_under() {
    // Walls 0.05 thick: the outer shell faces out, the cavity's faces face in. Texels of 1/20
    // of a metre or so, comparable to the wall thickness.
    let mut polys = vec![
        quad([-1.5, 0.0, 1.5], [3.0, 0.0, 0.0], [0.0, 0.0, -3.0], 0, 0),
        quad([-0.5, 2.0, -0.5], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 1, 2),
    ];
    polys.extend(boxed([-0.3, 0.0, -0.3], [0.3, 0.6, 0.3], false, 0, 1));
    polys.extend(boxed([-0.25, 0.05, -0.25], [0.25, 0.55, 0.25], true, 0, 3));
    // A thin slab (1 cm, a fifth of a texel) standing on the floor elsewhere.
    polys.extend(boxed([0.8, 0.0, -0.6], [0.81, 0.3, 0.6], false, 0, 4));
    let s = scene(
        "leak",
        polys,
        vec![Material::diffuse("white", [0.7; 3]), lamp(10.0)],
        &["floor", "box", "lamp", "cavity", "slab"],
    );
    let lm = LightmapSettings {
        size: 128,
        ..LightmapSettings::default()
    };
    let (glb, map, _) = bake(&s, "leak", &lm, &quick_settings());
    let tris = triangles(&glb, &map);
    let pts = texel_points(&tris, &map);
    let floor: Vec<(f64, DVec3)> = pts
        .iter()
        .filter(|(_, _, t)| t.node == "floor")
        .map(|(k, p, _)| (luminance(map.irradiance[*k]), *p))
        .collect();
    let lit = floor.iter().map(|f| f.0).fold(0.0, f64::max);
    assert!(lit > 1.0, "the floor is lit ({lit})");
    let inside: Vec<f64> = pts
        .iter()
        .filter(|(_, _, t)| t.node == "cavity")
        .map(|(k, _, _)| luminance(map.irradiance[*k]))
        .collect();
    assert!(inside.len() > 500, "{} cavity texels", inside.len());
    let worst_inside = inside.iter().copied().fold(0.0, f64::max);
    assert!(
        worst_inside <= 1e-9 * lit,
        "light inside the closed box: {worst_inside}"
    );
    // Every texel of the cavity, centre inside a triangle or not (the conservative ones too).
    let under: Vec<f64> = floor
        .iter()
        .filter(|(_, p)| p.x.abs() < 0.3 && p.z.abs() < 0.3)
        .map(|f| f.0)
        .collect();
    assert!(
        under.len() > 50,
        "{} floor texels under the box",
        under.len()
    );
    let worst_under = under.iter().copied().fold(0.0, f64::max);
    assert!(
        worst_under <= 1e-9 * lit,
        "light under the box: {worst_under}"
    );
    // The floor right next to the box sees the lamp over the box's top.
    let next: Vec<f64> = floor
        .iter()
        .filter(|(_, p)| p.x.abs().max(p.z.abs()) > 0.3 && p.x.abs().max(p.z.abs()) < 0.36)
        .map(|f| f.0)
        .collect();
    assert!(!next.is_empty());
    let darkest_next = next.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        darkest_next > 0.2 * lit,
        "floor next to the box darkened: {darkest_next} vs {lit}"
    );
    // Along the foot of the thin slab no texel is black: a texel centre inside the slab is
    // moved out of it, to the side its texel mostly lies on.
    let foot: Vec<f64> = floor
        .iter()
        .filter(|(_, p)| (p.x - 0.805).abs() < 0.05 && p.z.abs() < 0.55)
        .map(|f| f.0)
        .collect();
    let darkest_foot = foot.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(foot.len() > 40, "{} texels at the slab's foot", foot.len());
    // The far side's foot is in the slab's shadow (indirect light only, about 2 % of the lit
    // floor); a centre left inside the slab would read 0.
    assert!(
        darkest_foot > 0.005 * lit,
        "a black texel at the foot of the slab: {darkest_foot} vs {lit}"
    );
}

#[test]
fn the_output_is_valid_complete_and_deterministic() {
    let s = radiosity::scene::builtin::builtin("cornell-box").unwrap();
    let lm = LightmapSettings {
        size: 48,
        accuracy: 0.1,
        ..LightmapSettings::default()
    };
    let (a, map, out) = bake(&s, "valid", &lm, &quick_settings());
    let (b, _, _) = bake(&s, "valid2", &lm, &quick_settings());
    assert_eq!(a, b, "two bakes of one scene differ");
    // Same nodes, names and materials as the input.
    let input = gltf::Gltf::open(out.with_file_name("valid.glb")).unwrap();
    let output = gltf::Gltf::from_slice(&a).unwrap();
    let names = |d: &gltf::Document| {
        d.nodes()
            .map(|n| n.name().map(str::to_string))
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&input.document), names(&output.document));
    let mats = |d: &gltf::Document| {
        d.materials()
            .map(|m| {
                (
                    m.name().map(str::to_string),
                    m.pbr_metallic_roughness().base_color_factor(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(mats(&input.document), mats(&output.document));
    for m in output.document.materials() {
        let extras = m.extras().as_ref().expect("lightmap extras").get();
        assert!(extras.contains("radiosity_lightmap"), "{extras}");
    }
    assert!(map.stats.texels > 500);
    // The Khronos validator: 0 errors.
    khronos::validate(&out);
}

#[test]
fn a_vertex_bake_matches_the_closed_form_at_the_input_vertices() {
    // A floor of 6 x 6 quads under the off-centre lamp.
    let l = 5.0;
    let mut polys = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            let (x, z) = (-1.0 + i as f64 / 3.0, 1.0 - j as f64 / 3.0);
            polys.push(quad(
                [x, 0.0, z],
                [1.0 / 3.0, 0.0, 0.0],
                [0.0, 0.0, -1.0 / 3.0],
                0,
                0,
            ));
        }
    }
    polys.push(quad(
        [-0.2, 0.8, -0.3],
        [0.6, 0.0, 0.0],
        [0.0, 0.0, 0.4],
        1,
        1,
    ));
    let s = scene(
        "vertex",
        polys,
        vec![Material::diffuse("white", [0.5; 3]), lamp(l)],
        &["floor", "lamp"],
    );
    let d = dir("vertex");
    let input_path = d.join("vertex.glb");
    write_scene_glb(&input_path, &s).unwrap();
    let (loaded, _) = radiosity::load(&[input_path.to_str().unwrap()]).unwrap();
    let solved = Solved::solve(loaded, &quick_settings(), &|_| {}).unwrap();
    let input = load_bake_input(&input_path).unwrap();
    let values = solved
        .bake_vertices(&input, &LightmapSettings::default(), &|_| {})
        .unwrap();
    let info = LightmapInfo {
        pngs: Vec::new(),
        vertex_irradiance: Some(
            values
                .iter()
                .map(|v| v.iter().map(|e| e.as_vec3().to_array()).collect())
                .collect(),
        ),
        scale: 1.0,
        unit: "W/m^2".into(),
        exr_names: Vec::new(),
        camera: None,
    };
    let layout = radiosity::bake::Layout::identity(&input.instances);
    let glb = lightmapped_glb(&input, &layout, &info).unwrap();
    // Read the written attribute back: same vertex count as the input, no other change.
    let (doc, buffers, _) = gltf::import_slice(&glb).unwrap();
    let mut n = 0;
    let mut worst: f64 = 0.0;
    for node in doc.nodes() {
        let (Some(mesh), Some("floor")) = (node.mesh(), node.name()) else {
            continue;
        };
        for prim in mesh.primitives() {
            let acc = prim
                .get(&gltf::Semantic::Extras("IRRADIANCE".into()))
                .or_else(|| prim.get(&gltf::Semantic::Extras("_IRRADIANCE".into())))
                .expect("_IRRADIANCE attribute");
            let e: Vec<[f32; 3]> =
                gltf::accessor::Iter::new(acc, |b: gltf::Buffer| Some(&buffers[b.index()].0[..]))
                    .unwrap()
                    .collect();
            let r = prim.reader(|b| Some(&buffers[b.index()].0[..]));
            let pos: Vec<[f32; 3]> = r.read_positions().unwrap().collect();
            let floor_in = input
                .instances
                .iter()
                .find(|i| i.name.contains("'floor'"))
                .unwrap();
            assert_eq!(
                pos.len(),
                floor_in.positions.len(),
                "the input's own vertices, unchanged"
            );
            assert_eq!(e.len(), pos.len());
            for (p, e) in pos.iter().zip(&e) {
                let p = DVec3::from(p.map(|x| x as f64));
                let want = under_rectangle(p, [-0.2, 0.4], [-0.3, 0.1], 0.8, l);
                let got = luminance(DVec3::from(e.map(|x| x as f64)));
                worst = worst.max((got - want).abs() / want);
                n += 1;
            }
        }
    }
    assert!(n >= 49, "{n} floor vertices");
    // The measured point sits 1 % of the way towards the vertex's face centroids.
    assert!(
        worst < 0.015,
        "largest relative error {worst:.4} at the vertices"
    );
}

/// A TEXCOORD_1 whose triangles have area in the scene but none in UV (all (0, 0) here) is
/// not kept: it baked no texel (an all-black map, exit 0), and with --texel-size sized the
/// page from a UV area of 0 to the 8192 clamp. The warning says why; the mesh is unwrapped.
#[test]
fn a_texcoord_1_of_zero_area_is_unwrapped_with_a_warning() {
    let quad = radiosity::scene::gltf::PrimitiveInstance {
        node: 0,
        mesh: 0,
        primitive: 0,
        name: "f.gltf: node 'floor' mesh 'floor' primitive 0".into(),
        positions: vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(1.0, 0.0, 0.0),
        ],
        indices: vec![0, 1, 2, 0, 2, 3],
        mirrored: false,
        lightmap_uvs: Some(vec![[0.0, 0.0]; 4]),
        material: None,
        tex_coords: Vec::new(),
    };
    for texel_size in [None, Some(0.1)] {
        let lm = LightmapSettings {
            size: 64,
            texel_size,
            ..LightmapSettings::default()
        };
        let (layout, w) =
            radiosity::bake::layout::layout(std::slice::from_ref(&quad), &lm, "f.gltf").unwrap();
        assert!(
            !layout.kept_input_uvs,
            "{texel_size:?}: the degenerate UVs were kept"
        );
        assert!(
            layout.width < 1024,
            "{texel_size:?}: a {} page",
            layout.width
        );
        assert!(
            w.iter()
                .any(|w| w.0.contains("cannot serve as lightmap UVs")
                    && w.0
                        .contains("triangle 0 has area in the scene but none in TEXCOORD_1")),
            "{texel_size:?}: {w:?}"
        );
    }
    // The same quad with a proper TEXCOORD_1 keeps it.
    let mut good = quad;
    good.lightmap_uvs = Some(vec![[0.1, 0.1], [0.1, 0.9], [0.9, 0.9], [0.9, 0.1]]);
    let lm = LightmapSettings {
        size: 64,
        ..LightmapSettings::default()
    };
    let (layout, w) = radiosity::bake::layout::layout(&[good], &lm, "f.gltf").unwrap();
    assert!(layout.kept_input_uvs, "{w:?}");
}

#[test]
fn bad_inputs_are_refused_with_their_reason() {
    let d = dir("bad");
    let s = radiosity::scene::builtin::builtin("cornell-box").unwrap();
    let good = d.join("good.glb");
    write_scene_glb(&good, &s).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    // Truncated anywhere: an error naming the file, never a panic.
    for cut in [10, 100, bytes.len() / 2, bytes.len() - 3] {
        let p = d.join(format!("cut{cut}.glb"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = load_bake_input(&p).expect_err("a truncated file loads");
        assert!(e.to_string().contains(&format!("cut{cut}.glb")), "{e}");
    }
    // No triangles to bake on.
    let empty = d.join("empty.gltf");
    std::fs::write(
        &empty,
        r#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[]}],"scene":0}"#,
    )
    .unwrap();
    let input = load_bake_input(&empty).unwrap();
    let e = radiosity::bake::layout::layout(
        &input.instances,
        &LightmapSettings::default(),
        &input.file,
    )
    .expect_err("nothing to bake");
    assert!(e.to_string().contains("no triangle primitive"), "{e}");
    // Settings out of range name their field.
    for bad in [
        LightmapSettings {
            texel_size: Some(-1.0),
            ..LightmapSettings::default()
        },
        LightmapSettings {
            size: 1 << 20,
            ..LightmapSettings::default()
        },
        LightmapSettings {
            accuracy: 0.0,
            ..LightmapSettings::default()
        },
        LightmapSettings {
            paged: true,
            ..LightmapSettings::default()
        },
    ] {
        let e = bad.validate().expect_err("accepted");
        assert!(e.to_string().contains("`lightmap."), "{e}");
    }
    // A density no page can hold is refused by the unwrap, not allocated.
    let input = load_bake_input(&good).unwrap();
    let tiny = LightmapSettings {
        texel_size: Some(1e-6),
        ..LightmapSettings::default()
    };
    let e = radiosity::bake::layout::layout(&input.instances, &tiny, &input.file)
        .expect_err("a page of 10^12 texels");
    assert!(e.to_string().contains("--texel-size"), "{e}");
    // Paged: a chart larger than a page, and pages beyond what a bake holds, are refused.
    for (texel, size, what) in [(0.01, 16, "--lightmap-size"), (1e-4, 8192, "in memory")] {
        let paged = LightmapSettings {
            texel_size: Some(texel),
            size,
            paged: true,
            ..LightmapSettings::default()
        };
        let e = radiosity::bake::layout::layout(&input.instances, &paged, &input.file)
            .expect_err("refused");
        assert!(
            e.to_string().contains(what) && e.to_string().contains("--texel-size"),
            "{e}"
        );
    }
}

#[test]
fn stitching_keeps_every_texel_near_its_own_measurement_at_coarse_texels() {
    // The sphere scene of the seam test (its charts span many texels), plus 24 beads of 1.5 cm
    // radius on the floor: UV spheres whose charts are smaller than one texel (about 3.4 cm),
    // lit on top and dark underneath within one texel. Their seam samples blend texels of very
    // different light; forcing them to agree moved texels far from their own measurement (the
    // Sponza lightmap error of docs/lightmaps.md).
    let mut polys = sphere(DVec3::new(0.0, 0.6, 0.0), 0.5, 32, 16, 0, 0);
    polys.push(quad(
        [-2.0, 0.0, 2.0],
        [4.0, 0.0, 0.0],
        [0.0, 0.0, -4.0],
        0,
        1,
    ));
    polys.push(quad(
        [-0.5, 2.0, -0.2],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 0.8],
        1,
        2,
    ));
    for i in 0..24 {
        let a = std::f64::consts::TAU * i as f64 / 24.0;
        let r = 0.8 + 0.1 * (i % 3) as f64;
        let c = DVec3::new(r * a.cos(), 0.015, r * a.sin());
        polys.extend(sphere(c, 0.015, 16, 8, 0, 3));
    }
    let s = scene(
        "beads",
        polys,
        vec![Material::diffuse("white", [0.6; 3]), lamp(8.0)],
        &["ball", "floor", "lamp", "beads"],
    );
    let lm = LightmapSettings {
        size: 160,
        ..LightmapSettings::default()
    };
    let d = dir("beads");
    let input_path = d.join("beads.glb");
    write_scene_glb(&input_path, &s).unwrap();
    let (loaded, _) = radiosity::load(&[input_path.to_str().unwrap()]).unwrap();
    let settings = quick_settings();
    let solved = Solved::solve(loaded, &settings, &|_| {}).unwrap();
    let input = load_bake_input(&input_path).unwrap();
    let (layout, map, _) = solved.bake_lightmap(&input, &lm, &|_, _, _| {}).unwrap();
    // Every texel's own measurement: what the bake's final gather gave at it, before
    // dilation and stitching.
    let texels = radiosity::bake::texels::rasterize(&input.instances, &layout);
    let (mut worst, mut beads): (f64, usize) = (1.0, 0);
    for t in &texels {
        let own = luminance(map.gathered[t.index as usize]);
        let got = luminance(map.irradiance[t.index as usize]);
        if own > 0.0 {
            worst = worst.max(got / own).max(own / got.max(1e-300));
        } else {
            assert_eq!(got, 0.0, "a black texel lit by stitching");
        }
        beads += input.instances[t.instance as usize]
            .name
            .contains("'beads'") as usize;
    }
    assert!(beads > 100, "{beads} bead texels");
    assert!(
        worst <= 2.0 + 1e-9,
        "a stitched texel {worst:.3}x its own measurement"
    );
    // The large sphere's seams still agree.
    let ball = input
        .instances
        .iter()
        .position(|i| i.name.contains("'ball'"))
        .expect("the ball's instance");
    let mut one = layout.clone();
    one.meshes = vec![layout.meshes[ball].clone()];
    let seams =
        radiosity::bake::filter::seams(&input.instances[ball..=ball], &one, lm.stitch_angle_deg);
    let mean = texels
        .iter()
        .map(|t| luminance(map.irradiance[t.index as usize]))
        .sum::<f64>()
        / texels.len() as f64;
    let jump = radiosity::bake::filter::seam_jump(
        map.width,
        map.height,
        &map.irradiance,
        &seams,
        0.1 * mean,
    );
    assert!(seams.len() > 20, "{} seam edges on the ball", seams.len());
    assert!(
        jump < 0.01,
        "largest jump across the ball's seams {jump:.4}"
    );
}

/// Whether the segment from `a` to `b` passes through the axis-aligned box [lo, hi] (slab
/// test).
fn segment_meets_box(a: DVec3, b: DVec3, lo: DVec3, hi: DVec3) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if a[k] < lo[k] || a[k] > hi[k] {
                return false;
            }
            continue;
        }
        let (u, v) = ((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]);
        t0 = t0.max(u.min(v));
        t1 = t1.min(u.max(v));
    }
    t0 <= t1
}

#[test]
fn texels_across_a_hard_shadow_hold_their_lit_share() {
    // A point light over a floor, a black slab between them: the slab's shadow has a hard
    // edge, and nothing reflects back onto the floor (the slab absorbs all), so the floor's
    // irradiance is I cos / r^2 where the light is seen and 0 where not. Each floor texel is
    // compared with that field averaged over its footprint (the part of the texel on the
    // floor, 16 x 16 points): a texel across the edge holds its lit share. Read at its centre
    // alone it is either lit or dark.
    use radiosity::scene::luminaire::{frame, Distribution, Luminaire};
    let candela = 100.0;
    let light = DVec3::new(0.25, 1.2, 0.15);
    let (lo, hi) = (DVec3::new(-0.45, 0.5, -0.4), DVec3::new(0.15, 0.53, 0.25));
    let mut polys = vec![quad(
        [-1.0, 0.0, 1.0],
        [2.0, 0.0, 0.0],
        [0.0, 0.0, -2.0],
        0,
        0,
    )];
    polys.extend(boxed(lo.to_array(), hi.to_array(), false, 1, 1));
    let mut s = scene(
        "shadow",
        polys,
        vec![
            Material::diffuse("white", [0.5; 3]),
            Material::diffuse("black", [0.0; 3]),
        ],
        &["floor", "slab"],
    );
    s.luminaires.push(Luminaire {
        name: "bulb".into(),
        origin: "test".into(),
        position: light,
        world_from_luminaire: frame(DVec3::NEG_Y, 0.0).unwrap(),
        distribution: Distribution::Isotropic,
        scale: candela,
        color: DVec3::ONE,
    });
    let mut settings = quick_settings();
    settings.measure.photometric = true;
    let field = |p: DVec3| -> f64 {
        if segment_meets_box(p, light, lo, hi) {
            return 0.0;
        }
        let d = light - p;
        candela * d.y / d.length().powi(3)
    };
    let mut results = Vec::new();
    for supersample in [4, 1] {
        let lm = LightmapSettings {
            size: 64,
            supersample,
            ..LightmapSettings::default()
        };
        let (glb, map, _) = bake(&s, &format!("shadow-{supersample}"), &lm, &settings);
        let tris = triangles(&glb, &map);
        let floor: Vec<&Tri> = tris.iter().filter(|t| t.node == "floor").collect();
        // Per floor texel whose centre lies on the floor: the field over its footprint.
        let (mut edge, mut inside) = (Vec::new(), Vec::new());
        for (k, _, t) in texel_points(&tris, &map) {
            if t.node != "floor" {
                continue;
            }
            let (x0, y0) = ((k as u32 % map.width) as f64, (k as u32 / map.width) as f64);
            let (mut sum, mut lit, mut m) = (0.0, 0, 0);
            for j in 0..16 {
                for i in 0..16 {
                    let q = DVec2::new(x0 + (i as f64 + 0.5) / 16.0, y0 + (j as f64 + 0.5) / 16.0);
                    for f in &floor {
                        let [a, b, c] = f.uv;
                        let area = (b - a).perp_dot(c - a);
                        let w = [
                            (c - b).perp_dot(q - b),
                            (a - c).perp_dot(q - c),
                            (b - a).perp_dot(q - a),
                        ]
                        .map(|w| w / area);
                        if w.iter().all(|&w| w >= 0.0) {
                            let v = field(f.p[0] * w[0] + f.p[1] * w[1] + f.p[2] * w[2]);
                            sum += v;
                            lit += usize::from(v > 0.0);
                            m += 1;
                            break;
                        }
                    }
                }
            }
            let want = sum / m as f64;
            let got = luminance(map.irradiance[k]);
            let share = lit as f64 / m as f64;
            if share > 0.05 && share < 0.95 {
                // Relative to the light the texel would get unshadowed.
                edge.push((got - want) / (want / share));
            } else if share == 1.0 {
                inside.push((got - want) / want);
            }
        }
        let rms = |e: &[f64]| (e.iter().map(|e| e * e).sum::<f64>() / e.len() as f64).sqrt();
        let worst = |e: &[f64]| e.iter().fold(0.0f64, |w, e| w.max(e.abs()));
        results.push((
            supersample,
            edge.len(),
            rms(&edge),
            worst(&edge),
            inside.len(),
            worst(&inside),
        ));
    }
    let [(_, n4, rms4, worst4, lit4, lit_worst4), (_, n1, rms1, worst1, _, _)] = results[..] else {
        unreachable!()
    };
    let msg = format!(
        "supersampled: {n4} edge texels, error RMS {rms4:.3}, worst {worst4:.3} (of the unshadowed light), {lit4} wholly lit texels, worst {lit_worst4:.4}; point-sampled: {n1} edge texels, RMS {rms1:.3}, worst {worst1:.3}"
    );
    eprintln!("{msg}");
    assert!(n4 > 30, "{msg}");
    assert!(rms4 < 0.02 && worst4 < 0.06, "{msg}");
    assert!(lit4 > 1000 && lit_worst4 < 0.01, "{msg}");
    // The same texels read at their centres miss their footprint's light by far more.
    assert!(rms1 > 3.0 * rms4, "{msg}");
}

/// A GLB's JSON and binary chunk.
fn split_glb(bytes: &[u8]) -> (serde_json::Value, Vec<u8>) {
    let glb = gltf::binary::Glb::from_slice(bytes).unwrap();
    (
        serde_json::from_slice(&glb.json).unwrap(),
        glb.bin.map(|b| b.into_owned()).unwrap_or_default(),
    )
}

/// A GLB from its JSON and binary chunk (each padded to 4 bytes).
fn join_glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut j = serde_json::to_vec(json).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(b.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&b);
    out
}

#[test]
fn sparse_accessors_bake_as_their_dense_equivalent() {
    // The floor-and-lamp scene, then the same file with its POSITION accessors made sparse:
    // the first without a base buffer view (zeros, every vertex substituted: glTF's form for
    // data stored only as substitutions), the other over a wrong base (a copy with its first
    // and last elements zeroed, those two substituted back). Both bake to the same lightmap,
    // the sparse one's output holds the dense data, and it validates.
    let s = floor_and_lamp("sparse", 5.0);
    let d = dir("sparse");
    let dense_path = d.join("dense.glb");
    write_scene_glb(&dense_path, &s).unwrap();
    let (mut json, mut bin) = split_glb(&std::fs::read(&dense_path).unwrap());
    let mut made_sparse = 0;
    let prims: Vec<(String, u64)> = json["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|m| m["primitives"].as_array().unwrap().iter())
        .flat_map(|p| {
            p["attributes"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
                .collect::<Vec<_>>()
        })
        .collect();
    for (attr, acc) in prims {
        let a = json["accessors"][acc as usize].clone();
        let count = a["count"].as_u64().unwrap() as usize;
        let elem = match a["type"].as_str().unwrap() {
            "VEC3" => 12,
            "VEC2" => 8,
            _ => continue,
        };
        assert_eq!(a["componentType"], 5126);
        let view = &json["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        let start = view["byteOffset"].as_u64().unwrap_or(0) as usize
            + a.get("byteOffset").and_then(|v| v.as_u64()).unwrap_or(0) as usize;
        let stride = view
            .get("byteStride")
            .and_then(|v| v.as_u64())
            .map_or(elem, |s| s as usize);
        let data: Vec<u8> = (0..count)
            .flat_map(|k| bin[start + k * stride..start + k * stride + elem].to_vec())
            .collect();
        if attr != "POSITION" {
            continue;
        }
        // The first accessor without a base, the others over a wrong one.
        let no_base = made_sparse == 0;
        let substituted: Vec<usize> = if no_base {
            (0..count).collect()
        } else {
            vec![0, count - 1]
        };
        let mut push_view = |bytes: &[u8], json: &mut serde_json::Value| -> usize {
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            let views = json["bufferViews"].as_array_mut().unwrap();
            views.push(serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
            bin.extend_from_slice(bytes);
            views.len() - 1
        };
        let indices: Vec<u8> = substituted
            .iter()
            .flat_map(|&k| (k as u16).to_le_bytes())
            .collect();
        let values: Vec<u8> = substituted
            .iter()
            .flat_map(|&k| data[k * elem..(k + 1) * elem].to_vec())
            .collect();
        let iv = push_view(&indices, &mut json);
        let vv = push_view(&values, &mut json);
        let mut na = a.clone();
        na["sparse"] = serde_json::json!({
            "count": substituted.len(),
            "indices": {"bufferView": iv, "componentType": 5123},
            "values": {"bufferView": vv},
        });
        if no_base {
            na.as_object_mut().unwrap().remove("bufferView");
            na.as_object_mut().unwrap().remove("byteOffset");
        } else {
            let mut wrong = data.clone();
            wrong[..elem].fill(0);
            wrong[(count - 1) * elem..].fill(0);
            let bv = push_view(&wrong, &mut json);
            na["bufferView"] = serde_json::json!(bv);
            na.as_object_mut().unwrap().remove("byteOffset");
        }
        json["accessors"][acc as usize] = na;
        made_sparse += 1;
    }
    assert!(made_sparse >= 2, "{made_sparse} accessors made sparse");
    json["buffers"][0]["byteLength"] = serde_json::json!(bin.len());
    let sparse_path = d.join("sparse.glb");
    std::fs::write(&sparse_path, join_glb(&json, &bin)).unwrap();
    let lm = LightmapSettings {
        size: 48,
        ..LightmapSettings::default()
    };
    let mut outputs = Vec::new();
    for path in [&dense_path, &sparse_path] {
        let (loaded, _) = radiosity::load(&[path.to_str().unwrap()]).unwrap();
        let solved = Solved::solve(loaded, &quick_settings(), &|_| {}).unwrap();
        let input = load_bake_input(path).unwrap();
        let (layout, map, _) = solved.bake_lightmap(&input, &lm, &|_, _, _| {}).unwrap();
        let rgb = encode_srgb8(&map.irradiance, 1.0);
        let info = LightmapInfo {
            pngs: vec![
                radiosity::export::image::png_rgb8(&rgb, map.width, map.height, "lightmap")
                    .unwrap(),
            ],
            vertex_irradiance: None,
            scale: 1.0,
            unit: "W/m^2".into(),
            exr_names: vec!["x.exr".into()],
            camera: None,
        };
        let glb = lightmapped_glb(&input, &layout, &info).unwrap();
        outputs.push((map, glb));
    }
    let (dense, sparse) = (&outputs[0], &outputs[1]);
    assert_eq!(dense.0.irradiance, sparse.0.irradiance, "the same lightmap");
    assert!(dense.0.stats.texels > 300);
    // The output's drawn triangles (world positions, lightmap UVs) are the dense file's.
    let key = |t: &Tri| (t.p.map(|p| p.to_array()), t.uv.map(|u| u.to_array()));
    let a: Vec<_> = triangles(&dense.1, &dense.0).iter().map(key).collect();
    let b: Vec<_> = triangles(&sparse.1, &sparse.0).iter().map(key).collect();
    assert_eq!(a, b);
    // No sparse accessor is left in a remapped primitive, and the file validates.
    let (out_json, _) = split_glb(&sparse.1);
    for m in out_json["meshes"].as_array().unwrap() {
        for p in m["primitives"].as_array().unwrap() {
            for (_, acc) in p["attributes"].as_object().unwrap() {
                let a = &out_json["accessors"][acc.as_u64().unwrap() as usize];
                assert!(a.get("sparse").is_none(), "{a}");
            }
        }
    }
    let out = d.join("sparse-out.glb");
    std::fs::write(&out, &sparse.1).unwrap();
    khronos::validate(&out);
}
