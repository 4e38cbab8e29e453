//! No NaN or infinite value reaches an image, a report or a .glb (issue 11, item 4): the
//! cause found on Sibenik reproduced on a small synthetic scene, and Sibenik itself.

mod common;

use common::rect;
use glam::DVec3;
use radiosity::mesh::{self, Subdivision};
use radiosity::scene::{Material, Polygon, Scene};
use radiosity::{Camera, HierarchySettings, Settings, Solver};
use std::path::Path;

/// A lit floor with a sliver triangle on it, 1e-7 wide (below the weld distance, 1e-6 of the
/// scene's diagonal, but above validation's zero-area threshold, so it is kept): two of its
/// corners weld into one node, so one of its edges has zero length. Sibenik's `kamen_zid.obj`
/// has such a sliver; its zero-length edge made a T-junction anchor with t = 0 / 0 = NaN for a
/// nearby floor node, whose interpolated value, and every gather ray and irradiance-cache
/// record that looked it up, became NaN.
fn sliver_scene() -> Scene {
    let poly = |vertices: Vec<DVec3>, material: usize| Polygon {
        vertices,
        uvs: None,
        material,
        group: material,
        origin: format!("polygon of material {material}"),
    };
    let light = Material {
        emission: DVec3::splat(10.0),
        ..Material::diffuse("light", [0.0; 3])
    };
    let (x, z) = (0.3, 0.3);
    Scene {
        luminaires: Vec::new(),
        name: "sliver".into(),
        polygons: vec![
            // Floor y = 0, front up, 1 x 1.
            poly(rect(DVec3::ZERO, DVec3::Z, DVec3::X), 0),
            // The sliver, on the floor's material and plane (front up), lifted 1 mm.
            poly(
                vec![
                    DVec3::new(x, 1e-3, z),
                    DVec3::new(x, 1e-3, z + 0.4),
                    DVec3::new(x + 1e-7, 1e-3, z),
                ],
                0,
            ),
            // A light above, facing down.
            poly(
                rect(DVec3::new(0.4, 1.0, 0.4), DVec3::X * 0.2, DVec3::Z * 0.2),
                1,
            ),
        ],
        materials: vec![Material::diffuse("white", [0.5; 3]), light],
        groups: vec!["white".into(), "light".into()],
        camera: Some(Camera {
            eye: [0.5, 0.8, -0.6],
            look_at: [0.4, 0.0, 0.4],
            up: [0.0, 1.0, 0.0],
            fov_y_deg: 60.0,
            width: 24,
            height: 24,
        }),
    }
}

/// Every anchor of a mesh sits strictly inside its edge and the node values are finite.
fn assert_mesh_finite(mesh: &mesh::PatchMesh, what: &str) {
    let bad: Vec<_> = mesh
        .anchors
        .iter()
        .filter(|a| !(a.t > 0.0 && a.t < 1.0))
        .collect();
    assert!(bad.is_empty(), "{what}: anchors outside (0, 1): {bad:?}");
    let b = vec![DVec3::ONE; mesh.patches.len()];
    let nodes = mesh.node_values(&b);
    let nan = nodes.iter().filter(|v| !v.is_finite()).count();
    assert_eq!(
        nan,
        0,
        "{what}: {nan} of {} node values not finite",
        nodes.len()
    );
}

#[test]
fn a_sliver_welded_to_a_zero_length_edge_makes_no_nan() {
    let (scene, _) = sliver_scene().validate().unwrap();
    assert_eq!(scene.polygons.len(), 3, "validation keeps the sliver");
    // The patch solvers' mesh.
    let mesh = mesh::discretize(&scene, Subdivision::Budget(200)).unwrap();
    assert!(
        mesh.patches
            .iter()
            .any(|p| (0..p.n as usize).any(|k| p.corners[k] == p.corners[(k + 1) % p.n as usize])),
        "the scene should have a patch with two corners welded into one node"
    );
    assert_mesh_finite(&mesh, "discretize");
    // The default run: the hierarchical solver's leaves, the gather display with the
    // irradiance cache; its guards turn any non-finite value into an error.
    let mut settings = Settings::default();
    settings.render.spp = 1;
    let outcome = radiosity::run(scene, &settings, &|_| {}).unwrap();
    assert_mesh_finite(&outcome.mesh, "hierarchical");
    let image = outcome.image.as_ref().unwrap();
    assert!(image.pixels.iter().flatten().all(|c| c.is_finite()));
    let glb = radiosity::export::gltf::glb_bytes(
        &outcome.mesh,
        &outcome.solution.radiosity,
        &outcome.report,
    )
    .unwrap();
    assert!(!glb.is_empty());
}

/// The Sibenik cathedral with the nave light, rendered with the default display (gather with
/// the irradiance cache) at a small size: every pixel finite (it was 6 % NaN). Skipped, with a
/// note, where the data set is not there.
#[test]
fn sibenik_default_render_is_finite() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes/sibenik");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    if !dir.is_dir() {
        eprintln!(
            "skipped: the Sibenik data set is not at {} (../shared/scenes/sibenik next to the repository)",
            dir.display()
        );
        return;
    }
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "obj"))
        .map(|p| p.display().to_string())
        .collect();
    files.sort();
    files.push(
        repo.join("scenes/sibenik-nave-light.obj")
            .display()
            .to_string(),
    );
    let (scene, _) = radiosity::load(&files).unwrap();
    let camera = std::fs::read_to_string(repo.join("scenes/sibenik.camera.json")).unwrap();
    let mut settings = Settings {
        solver: Solver::Hierarchical(HierarchySettings {
            tolerance: 1e-3,
            solve_tolerance: 1e-3,
            ..HierarchySettings::default()
        }),
        ..Settings::default()
    };
    settings.render.camera = Some(Camera::from_json(&camera, "sibenik.camera.json").unwrap());
    (settings.render.width, settings.render.height) = (Some(48), Some(32));
    settings.render.spp = 1;
    let outcome = radiosity::run(scene, &settings, &|_| {}).unwrap();
    assert_mesh_finite(&outcome.mesh, "sibenik");
    let image = outcome.image.as_ref().unwrap();
    let bad = image
        .pixels
        .iter()
        .filter(|p| !p.iter().all(|c| c.is_finite()))
        .count();
    assert_eq!(bad, 0, "{bad} of {} pixels not finite", image.pixels.len());
}
