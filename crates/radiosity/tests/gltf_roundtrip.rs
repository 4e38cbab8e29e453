//! The glTF writer against an independent reader (the `gltf` crate), on random scenes: every
//! baked .glb must parse, its accessors must be in range, positions must be the mesh's
//! corners, and the display colours finite and in [0, 1] (issue 15: a round trip of the
//! writer through a reader). Deterministic (fixed seed) and bounded to a few seconds.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use radiosity::{Material, Polygon, Scene, Settings, Solver};
use std::time::{Duration, Instant};

/// A random scene: a floor, and one to four random quads above it, one of them emitting.
fn scene_strategy() -> impl Strategy<Value = Scene> {
    let corner = || (-1.0f64..1.0, 0.05f64..1.5, -1.0f64..1.0);
    let quad = (
        corner(),
        (0.05f64..1.0, 0.05f64..1.0),
        0.0f64..0.95,
        0usize..2,
    );
    prop::collection::vec(quad, 1..5).prop_map(|quads| {
        let mut polygons = vec![Polygon {
            vertices: vec![
                glam::DVec3::new(-2.0, 0.0, -2.0),
                glam::DVec3::new(-2.0, 0.0, 2.0),
                glam::DVec3::new(2.0, 0.0, 2.0),
                glam::DVec3::new(2.0, 0.0, -2.0),
            ],
            uvs: None,
            material: 0,
            group: 0,
            origin: "floor".into(),
        }];
        let mut materials = vec![Material::diffuse("floor", [0.5, 0.5, 0.5])];
        for (k, ((x, y, z), (w, d), rho, tilt)) in quads.into_iter().enumerate() {
            let o = glam::DVec3::new(x, y, z);
            // Facing down (towards the floor) or tilted to face sideways.
            let (u, v) = if tilt == 0 {
                (glam::DVec3::X * w, glam::DVec3::Z * d)
            } else {
                (glam::DVec3::Z * w, glam::DVec3::new(0.0, d, 0.3 * d))
            };
            polygons.push(Polygon {
                vertices: vec![o, o + u, o + u + v, o + v],
                uvs: None,
                material: materials.len(),
                group: 0,
                origin: format!("quad {k}"),
            });
            let mut m = Material::diffuse(&format!("m{k}"), [rho, rho * 0.5, 0.2]);
            if k == 0 {
                m.emission = glam::DVec3::splat(5.0);
            }
            materials.push(m);
        }
        Scene {
            luminaires: Vec::new(),
            name: "random".into(),
            polygons,
            materials,
            groups: vec!["all".into()],
            camera: None,
        }
    })
}

#[test]
fn baked_glb_parses_with_an_independent_reader() {
    let config = Config {
        cases: 200,
        failure_persistence: None,
        ..Config::default()
    };
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let start = Instant::now();
    let checked = std::cell::Cell::new(0usize);
    runner
        .run(&scene_strategy(), |scene| {
            if start.elapsed() > Duration::from_secs(8) {
                return Ok(());
            }
            for solver in [Solver::GAUSS_SEIDEL, Solver::default()] {
                let mut settings = Settings {
                    solver,
                    ..Settings::default()
                };
                if solver.needs_matrix() {
                    settings.mesh.patches = Some(40);
                } else if let Solver::Hierarchical(h) = &mut settings.solver {
                    h.tolerance = 1e-2;
                }
                settings.render.enabled = false;
                let o = match radiosity::run(scene.clone(), &settings, &|_| {}) {
                    Ok(o) => o,
                    // Random quads may intersect or be refused; the writer is what is tested.
                    Err(_) => return Ok(()),
                };
                let glb =
                    radiosity::export::gltf::glb_bytes(&o.mesh, &o.solution.radiosity, &o.report)
                        .map_err(|e| TestCaseError::fail(e.to_string()))?;
                let (doc, buffers, _) = gltf::import_slice(&glb)
                    .map_err(|e| TestCaseError::fail(format!("the reader refuses it: {e}")))?;
                let mut vertices = 0usize;
                for mesh in doc.meshes() {
                    for prim in mesh.primitives() {
                        let reader = prim.reader(|b| Some(&buffers[b.index()]));
                        let positions: Vec<[f32; 3]> = reader
                            .read_positions()
                            .ok_or_else(|| TestCaseError::fail("no POSITION"))?
                            .collect();
                        vertices += positions.len();
                        let (lo, hi) = o.scene.bounds();
                        for p in &positions {
                            for c in 0..3 {
                                let v = p[c] as f64;
                                prop_assert!(v.is_finite());
                                prop_assert!(v >= lo[c] - 1e-4 && v <= hi[c] + 1e-4, "{p:?}");
                            }
                        }
                        if let Some(indices) = reader.read_indices() {
                            for i in indices.into_u32() {
                                prop_assert!((i as usize) < positions.len());
                            }
                        }
                        if let Some(colors) = reader.read_colors(0) {
                            for c in colors.into_rgb_f32() {
                                prop_assert!(
                                    c.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)),
                                    "{c:?}"
                                );
                            }
                        }
                    }
                }
                prop_assert!(vertices >= 3 * o.mesh.patches.len(), "{vertices} vertices");
                checked.set(checked.get() + 1);
            }
            Ok(())
        })
        .unwrap();
    eprintln!("{} baked scenes read back", checked.get());
    // Most random scenes must get through the pipeline, or this tests nothing.
    assert!(
        checked.get() >= 200,
        "only {} scenes were baked",
        checked.get()
    );
}
