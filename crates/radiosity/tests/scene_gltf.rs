//! The scene glTF writer (`export::scene_gltf`) against the glTF loader (`scene::gltf`): a
//! scene written and loaded back is the same scene (areas per material, reflectances,
//! emission, camera, luminaires, groups), solves to the same group means, and passes the
//! Khronos validator; non-convex polygons keep their area; textures and their coordinates
//! come back.

#[path = "support/khronos.rs"]
mod khronos;

use glam::{DVec2, DVec3};
use radiosity::export::scene_gltf::{scene_glb, triangulation, write_scene_glb};
use radiosity::geom::polygon_area_vector;
use radiosity::scene::gltf::load_gltf;
use radiosity::scene::luminaire::{frame, luminance, Distribution, Luminaire};
use radiosity::scene::{builtin::builtin, Material, Polygon, Scene, Texture};
use radiosity::settings::Settings;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

/// The point as glTF stores it (f32), back in f64.
fn f32_round(v: DVec3) -> DVec3 {
    v.as_vec3().as_dvec3()
}

/// `colour` scaled to CIE Y = 1 (the luminaires' convention).
fn unit_y(c: DVec3) -> DVec3 {
    c / luminance(c)
}

/// The Cornell box with an isotropic and a spot luminaire.
fn cornell_with_luminaires() -> Scene {
    let mut s = builtin("cornell-box").unwrap();
    s.luminaires = vec![
        Luminaire {
            name: "bulb".into(),
            origin: "test".into(),
            position: DVec3::new(0.278, 0.45, 0.28),
            world_from_luminaire: frame(DVec3::NEG_Y, 0.0).unwrap(),
            distribution: Distribution::Isotropic,
            scale: 0.5,
            color: unit_y(DVec3::new(1.0, 0.9, 0.8)),
        },
        Luminaire {
            name: "spot".into(),
            origin: "test".into(),
            position: DVec3::new(0.1, 0.5, 0.1),
            // A turn about the axis, which a spot does not depend on.
            world_from_luminaire: frame(
                DVec3::new(0.3, 0.0, 0.35) - DVec3::new(0.1, 0.5, 0.1),
                30.0,
            )
            .unwrap(),
            distribution: Distribution::Spot {
                inner_deg: 15.0,
                outer_deg: 25.0,
            },
            scale: 3.0,
            color: unit_y(DVec3::new(0.7, 0.9, 1.3)),
        },
    ];
    s
}

/// Writes `scene` as `dir/NAME.glb`, loads it back and validates both.
fn round_trip(scene: &Scene, dir: &Path, name: &str) -> (PathBuf, Scene) {
    let path = dir.join(format!("{name}.glb"));
    let warnings = write_scene_glb(&path, scene).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    let (loaded, load_warnings) = load_gltf(&path).unwrap();
    assert!(load_warnings.is_empty(), "{load_warnings:?}");
    let (loaded, _) = loaded.validate().unwrap();
    (path, loaded)
}

/// Each polygon as the writer's triangles (`triangulation`), positions rounded to
/// f32 when `rounded`, in the writer's order: by group, then material, then polygon.
fn triangulated(scene: &Scene, rounded: bool) -> Scene {
    let mut polygons = Vec::new();
    for g in 0..scene.groups.len() {
        for m in 0..scene.materials.len() {
            for p in scene
                .polygons
                .iter()
                .filter(|p| p.group == g && p.material == m)
            {
                let (tris, _) = triangulation(&p.vertices).unwrap();
                for t in tris {
                    polygons.push(Polygon {
                        vertices: t
                            .iter()
                            .map(|&k| {
                                if rounded {
                                    f32_round(p.vertices[k])
                                } else {
                                    p.vertices[k]
                                }
                            })
                            .collect(),
                        uvs: None,
                        material: m,
                        group: g,
                        origin: p.origin.clone(),
                    });
                }
            }
        }
    }
    Scene {
        polygons,
        ..scene.clone()
    }
}

/// Total triangle area per material name.
fn area_per_material(scene: &Scene) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    for p in &scene.polygons {
        *out.entry(scene.materials[p.material].name.clone())
            .or_insert(0.0) += polygon_area_vector(&p.vertices).length();
    }
    out
}

#[test]
fn the_cornell_box_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let scene = cornell_with_luminaires();
    let (path, loaded) = round_trip(&scene, dir.path(), "cornell-box");
    khronos::validate_clean(&path);
    let (scene, _) = scene.validate().unwrap();

    // Geometry: the same triangles, area-wise per material (exactly those of the f32 corners;
    // to f32 rounding those of the input).
    let reference = triangulated(&scene, true);
    assert_eq!(loaded.polygons.len(), reference.polygons.len());
    assert!(loaded.polygons.iter().all(|p| p.vertices.len() == 3));
    let (a, b) = (area_per_material(&loaded), area_per_material(&reference));
    let exact = area_per_material(&triangulated(&scene, false));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (m, &area) in &a {
        assert!(rel(area, b[m]) < 1e-9, "{m}: {area} vs {}", b[m]);
        assert!(rel(area, exact[m]) < 1e-6, "{m}: {area} vs {}", exact[m]);
    }
    // The triangles, corner for corner and in order (front sides kept).
    for (p, q) in loaded.polygons.iter().zip(&reference.polygons) {
        assert_eq!(p.vertices, q.vertices);
        assert_eq!(loaded.groups[p.group], reference.groups[q.group]);
        assert_eq!(
            loaded.materials[p.material].name,
            reference.materials[q.material].name
        );
    }
    assert_eq!(loaded.groups, scene.groups);

    // Materials: reflectance and emission.
    assert_eq!(loaded.materials.len(), scene.materials.len());
    for m in &scene.materials {
        let l = loaded.materials.iter().find(|l| l.name == m.name).unwrap();
        for c in 0..3 {
            assert!(
                rel(l.rho[c], m.rho[c]) < 1e-6,
                "{}: {} vs {}",
                m.name,
                l.rho,
                m.rho
            );
            assert!(
                (l.emission[c] - m.emission[c]).abs() <= 1e-6 * m.emission.max_element(),
                "{}: {} vs {}",
                m.name,
                l.emission,
                m.emission
            );
        }
        assert!(l.texture.is_none());
    }
    assert!(scene
        .materials
        .iter()
        .any(|m| m.emission.max_element() > 1.0));

    // Camera: eye, view direction, field of view, aspect ratio.
    let (c, lc) = (
        scene.camera.clone().unwrap(),
        loaded.camera.clone().unwrap(),
    );
    let scale = DVec3::from(c.eye).abs().max_element();
    assert!(
        (DVec3::from(lc.eye) - DVec3::from(c.eye))
            .abs()
            .max_element()
            < 1e-6 * scale
    );
    let (_, up, forward) = c.frame();
    let (_, lup, lforward) = lc.frame();
    assert!(
        (lforward - forward).length() < 1e-6,
        "{lforward} vs {forward}"
    );
    assert!((lup - up).length() < 1e-6);
    assert!(rel(lc.fov_y_deg, c.fov_y_deg) < 1e-6);
    assert!(
        rel(
            lc.width as f64 / lc.height as f64,
            c.width as f64 / c.height as f64
        ) < 1e-2
    );

    // Luminaires: position, axis, distribution, intensity and colour.
    assert_eq!(loaded.luminaires.len(), 2);
    for (l, o) in loaded.luminaires.iter().zip(&scene.luminaires) {
        assert_eq!(l.name, o.name);
        assert!((l.position - o.position).length() < 1e-6);
        assert!(rel(l.scale, o.scale) < 1e-6, "{} vs {}", l.scale, o.scale);
        assert!((l.color - o.color).abs().max_element() < 1e-6);
        match (&l.distribution, &o.distribution) {
            (Distribution::Isotropic, Distribution::Isotropic) => {}
            (
                Distribution::Spot {
                    inner_deg: li,
                    outer_deg: lo,
                },
                Distribution::Spot {
                    inner_deg: oi,
                    outer_deg: oo,
                },
            ) => {
                assert!(rel(*li, *oi) < 1e-6 && rel(*lo, *oo) < 1e-6);
                let (la, oa) = (
                    -l.world_from_luminaire.z_axis,
                    -o.world_from_luminaire.z_axis,
                );
                assert!((la - oa).length() < 1e-6, "{la} vs {oa}");
            }
            (a, b) => panic!("{a:?} came back as {b:?}"),
        }
        // The same intensity toward any direction.
        for d in [
            DVec3::NEG_Y,
            DVec3::new(0.3, -1.0, 0.2).normalize(),
            DVec3::X,
        ] {
            assert!((l.candela(d) - o.candela(d)).abs() <= 1e-5 * o.scale);
        }
    }

    // Welded: each primitive of a planar group is connected (the floor: one quad, four
    // vertices and two triangles).
    let bytes = std::fs::read(&path).unwrap();
    let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&glb.json).unwrap();
    let floor = doc["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "floor")
        .unwrap();
    let prim = &floor["primitives"][0];
    let count =
        |a: &serde_json::Value| doc["accessors"][a.as_u64().unwrap() as usize]["count"].clone();
    assert_eq!(count(&prim["attributes"]["POSITION"]), 4);
    assert_eq!(count(&prim["indices"]), 6);
}

#[test]
fn the_solution_is_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let scene = cornell_with_luminaires();
    let (_, loaded) = round_trip(&scene, dir.path(), "cornell-box");
    // The same triangles in the same order from the input (its f64 materials and
    // luminaires): the geometry is the same, so the solutions are.
    let (scene, _) = scene.validate().unwrap();
    let reference = triangulated(&scene, true);
    let mut settings = Settings::default();
    settings.render.enabled = false;
    settings.mesh.patch_size = Some(0.1);
    let a = radiosity::run(reference, &settings, &|_| {}).unwrap();
    let b = radiosity::run(loaded, &settings, &|_| {}).unwrap();
    assert_eq!(a.mesh.patches.len(), b.mesh.patches.len());
    assert_eq!(a.report.groups.len(), scene.groups.len());
    assert_eq!(a.report.groups.len(), b.report.groups.len());
    let mut worst = 0.0f64;
    for (ga, gb) in a.report.groups.iter().zip(&b.report.groups) {
        assert_eq!(ga.name, gb.name);
        for c in 0..3 {
            worst = worst.max(rel(ga.irradiance[c], gb.irradiance[c]));
            assert!(
                rel(ga.irradiance[c], gb.irradiance[c]) < 1e-6,
                "{}: {:?} vs {:?}",
                ga.name,
                ga.irradiance,
                gb.irradiance
            );
        }
    }
    eprintln!("largest relative difference of a group's mean irradiance: {worst:e}");
}

/// An L-shaped hexagon (non-convex) in the plane `origin + s u + t v`, counter-clockwise
/// about `u x v`.
fn l_shape(origin: DVec3, u: DVec3, v: DVec3) -> Vec<DVec3> {
    [
        (0.0, 0.0),
        (2.0, 0.0),
        (2.0, 1.0),
        (1.0, 1.0),
        (1.0, 2.0),
        (0.0, 2.0),
    ]
    .iter()
    .map(|&(s, t)| origin + u * s + v * t)
    .collect()
}

fn one_group_scene(polygons: Vec<Vec<DVec3>>) -> Scene {
    let mut light = Material::diffuse("light", [0.5; 3]);
    light.emission = DVec3::splat(2.5);
    Scene {
        name: "l".into(),
        polygons: polygons
            .into_iter()
            .enumerate()
            .map(|(i, vertices)| Polygon {
                vertices,
                uvs: None,
                material: usize::from(i > 0),
                group: 0,
                origin: format!("polygon {i}"),
            })
            .collect(),
        materials: vec![Material::diffuse("grey", [0.5; 3]), light],
        groups: vec!["shapes".into()],
        camera: None,
        luminaires: Vec::new(),
    }
}

#[test]
fn a_non_convex_polygon_keeps_its_area() {
    let dir = tempfile::tempdir().unwrap();
    // Exact in f32: the area is exactly 3.
    let flat = l_shape(DVec3::ZERO, DVec3::X, DVec3::Y);
    // Tilted, with coordinates f32 rounds.
    let (u, v) = (
        DVec3::new(0.3, 0.1, 0.7).normalize(),
        DVec3::new(-0.2, 0.9, 0.1),
    );
    let v = (v - u * v.dot(u)).normalize();
    let tilted = l_shape(DVec3::new(0.1, 0.2, 3.0), u * 0.7, v * 0.7);
    let scene = one_group_scene(vec![flat.clone(), tilted.clone()]);
    let (path, loaded) = round_trip(&scene, dir.path(), "l-shapes");
    khronos::validate_clean(&path);
    let area = |m: usize| -> f64 {
        loaded
            .polygons
            .iter()
            .filter(|p| p.material == m)
            .map(|p| polygon_area_vector(&p.vertices).length())
            .sum()
    };
    let grey = loaded
        .materials
        .iter()
        .position(|m| m.name == "grey")
        .unwrap();
    let light = loaded
        .materials
        .iter()
        .position(|m| m.name == "light")
        .unwrap();
    assert_eq!(area(grey), 3.0);
    assert!(rel(area(light), 3.0 * 0.49) < 1e-6, "{}", area(light));
    let rounded: Vec<DVec3> = tilted.iter().map(|&p| f32_round(p)).collect();
    assert!(rel(area(light), polygon_area_vector(&rounded).length()) < 1e-9);
    // Every triangle faces the polygon's front: the triangles tile it without overlap.
    for p in &loaded.polygons {
        let n = polygon_area_vector(&p.vertices).normalize();
        let want = if p.material == grey {
            DVec3::Z
        } else {
            u.cross(v)
        };
        assert!(n.dot(want) > 1.0 - 1e-6, "{:?} {n} {want}", p.vertices);
    }
    assert_eq!(loaded.polygons.len(), 8);
}

#[test]
fn textures_and_their_coordinates_come_back() {
    let dir = tempfile::tempdir().unwrap();
    // Texels from 8-bit sRGB values (as every loader makes them) come back exactly.
    let lin = |k: u8| -> f32 {
        let c = k as f32 / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    let texels: Vec<[f32; 3]> = (0..8u8)
        .map(|i| [lin(i * 30), lin(255 - i * 20), lin(i * 7 + 1)])
        .collect();
    let texture = Texture {
        path: "checker.png".into(),
        width: 4,
        height: 2,
        texels: texels.clone(),
    };
    let mut scene = one_group_scene(vec![
        vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y],
        vec![
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(0.0, 1.0, 1.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(1.0, 0.0, 1.0),
        ],
        // The textured material without texture coordinates.
        vec![
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(3.0, 0.0, 0.0),
            DVec3::new(3.0, 1.0, 0.0),
        ],
    ]);
    scene.polygons[2].material = 0;
    scene.materials[0].texture = Some(texture);
    scene.polygons[0].uvs = Some(vec![
        DVec2::new(0.0, 0.0),
        DVec2::new(0.75, 0.0),
        DVec2::new(0.75, 0.5),
        DVec2::new(0.0, 0.5),
    ]);
    let (path, loaded) = round_trip(&scene, dir.path(), "textured");
    khronos::validate_clean(&path);
    let textured: Vec<&Polygon> = loaded.polygons.iter().filter(|p| p.uvs.is_some()).collect();
    assert_eq!(textured.len(), 2);
    let m = &loaded.materials[textured[0].material];
    let t = m.texture.as_ref().unwrap();
    assert_eq!((t.width, t.height), (4, 2));
    assert_eq!(t.texels, texels);
    assert_eq!(m.rho, DVec3::splat(0.5));
    // Each corner's texture coordinates (v in the OBJ convention again).
    let uv_of = scene.polygons[0].uvs.clone().unwrap();
    for p in &textured {
        for (x, uv) in p.vertices.iter().zip(p.uvs.as_ref().unwrap()) {
            let k = scene.polygons[0]
                .vertices
                .iter()
                .position(|v| v == x)
                .unwrap();
            assert!((*uv - uv_of[k]).length() < 1e-7, "{uv} vs {}", uv_of[k]);
        }
    }
    // The polygon without coordinates keeps the material's values, without the texture.
    let plain: Vec<&Polygon> = loaded
        .polygons
        .iter()
        .filter(|p| p.uvs.is_none() && loaded.materials[p.material].name == "grey")
        .collect();
    assert_eq!(plain.len(), 1);
    let pm = &loaded.materials[plain[0].material];
    assert!(pm.texture.is_none());
    assert_eq!(pm.rho, DVec3::splat(0.5));
}

#[test]
fn what_gltf_cannot_hold_is_warned_and_an_empty_scene_is_a_valid_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = cornell_with_luminaires();
    scene.luminaires[0].distribution = Distribution::LinearSpot {
        inner_deg: 10.0,
        outer_deg: 20.0,
    };
    scene.materials[0].rho = DVec3::splat(0.97);
    let (_, warnings) = scene_glb(&scene).unwrap();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(warnings
        .iter()
        .any(|w| w.0.contains("bulb") && w.0.contains("linear")));
    assert!(warnings.iter().any(|w| w.0.contains("0.95")));

    // A hard-edged spot (inner = outer) is still a valid glTF spot.
    let mut hard = cornell_with_luminaires();
    hard.luminaires[1].distribution = Distribution::Spot {
        inner_deg: 25.0,
        outer_deg: 25.0,
    };
    let (path, loaded) = round_trip(&hard, dir.path(), "hard");
    khronos::validate_clean(&path);
    assert!(matches!(
        loaded.luminaires[1].distribution,
        Distribution::Spot { inner_deg, outer_deg } if (inner_deg - 25.0).abs() < 1e-5 && (outer_deg - 25.0).abs() < 1e-5
    ));

    let empty = Scene {
        name: "empty".into(),
        ..Scene::default()
    };
    let path = dir.path().join("empty.glb");
    assert!(write_scene_glb(&path, &empty).unwrap().is_empty());
    khronos::validate_clean(&path);
    let (loaded, _) = load_gltf(&path).unwrap();
    assert!(loaded.polygons.is_empty());
    assert!(loaded.validate().is_err());

    // Values no valid scene has are refused, naming the polygon.
    let mut bad = builtin("cornell-box").unwrap();
    bad.polygons[3].material = 99;
    let e = scene_glb(&bad).unwrap_err().to_string();
    assert!(e.contains("missing material"), "{e}");
}
