//! Procedural scenes for benchmarks at scale (deterministic for a seed): a room full of boxes
//! and a terrain with buildings, both lit by emissive ceiling/sky panels.

use super::{Material, Polygon, Scene};
use glam::DVec3;
use rand::{Rng, SeedableRng};

fn quad(p: [DVec3; 4], material: usize, group: usize, origin: &str) -> Polygon {
    Polygon {
        vertices: p.to_vec(),
        uvs: None,
        material,
        group,
        origin: origin.to_string(),
    }
}

/// The five visible faces of an axis-aligned box on the floor (no bottom), facing out,
/// each split into `k x k` quads.
fn box_faces(
    lo: DVec3,
    hi: DVec3,
    k: usize,
    material: usize,
    group: usize,
    out: &mut Vec<Polygon>,
) {
    let (x0, y0, z0, x1, y1, z1) = (lo.x, lo.y, lo.z, hi.x, hi.y, hi.z);
    let v = DVec3::new;
    let faces = [
        [v(x0, y1, z0), v(x0, y1, z1), v(x1, y1, z1), v(x1, y1, z0)], // top, +y
        [v(x0, y0, z1), v(x1, y0, z1), v(x1, y1, z1), v(x0, y1, z1)], // +z
        [v(x1, y0, z0), v(x0, y0, z0), v(x0, y1, z0), v(x1, y1, z0)], // -z
        [v(x1, y0, z1), v(x1, y0, z0), v(x1, y1, z0), v(x1, y1, z1)], // +x
        [v(x0, y0, z0), v(x0, y0, z1), v(x0, y1, z1), v(x0, y1, z0)], // -x
    ];
    for f in faces {
        for q in crate::geom::split_quad(&f, k) {
            out.push(quad(q, material, group, "box"));
        }
    }
}

/// A 20 x 4 x 20 m room (inward faces, emissive ceiling panels) with `n` boxes of random size
/// on the floor, each face split 6 x 6 (about 360 triangles per box).
pub fn boxes_room(n: usize, seed: u64) -> Scene {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
    let mut polygons = Vec::new();
    let v = DVec3::new;
    let (w, h) = (20.0, 4.0);
    polygons.push(quad(
        [
            v(0.0, 0.0, 0.0),
            v(0.0, 0.0, w),
            v(w, 0.0, w),
            v(w, 0.0, 0.0),
        ],
        0,
        0,
        "floor",
    ));
    polygons.push(quad(
        [v(0.0, h, 0.0), v(w, h, 0.0), v(w, h, w), v(0.0, h, w)],
        0,
        1,
        "ceiling",
    ));
    polygons.push(quad(
        [
            v(0.0, 0.0, 0.0),
            v(w, 0.0, 0.0),
            v(w, h, 0.0),
            v(0.0, h, 0.0),
        ],
        0,
        2,
        "walls",
    ));
    polygons.push(quad(
        [v(0.0, 0.0, w), v(0.0, h, w), v(w, h, w), v(w, 0.0, w)],
        0,
        2,
        "walls",
    ));
    polygons.push(quad(
        [
            v(0.0, 0.0, 0.0),
            v(0.0, h, 0.0),
            v(0.0, h, w),
            v(0.0, 0.0, w),
        ],
        0,
        2,
        "walls",
    ));
    polygons.push(quad(
        [v(w, 0.0, 0.0), v(w, 0.0, w), v(w, h, w), v(w, h, 0.0)],
        0,
        2,
        "walls",
    ));
    for i in 0..4 {
        for j in 0..4 {
            let (x, z) = (2.0 + 5.0 * i as f64, 2.0 + 5.0 * j as f64);
            let y = h - 0.01;
            polygons.push(quad(
                [
                    v(x, y, z),
                    v(x + 1.0, y, z),
                    v(x + 1.0, y, z + 1.0),
                    v(x, y, z + 1.0),
                ],
                1,
                3,
                "lamps",
            ));
        }
    }
    for _ in 0..n {
        let c = v(
            rng.gen_range(0.5..w - 0.5),
            0.0,
            rng.gen_range(0.5..w - 0.5),
        );
        let half = v(rng.gen_range(0.1..0.5), 0.0, rng.gen_range(0.1..0.5));
        let height = rng.gen_range(0.2..2.5);
        box_faces(
            c - half,
            c + half + v(0.0, height, 0.0),
            6,
            2,
            4,
            &mut polygons,
        );
    }
    Scene {
        luminaires: Vec::new(),
        name: "boxes-540".into(),
        polygons,
        materials: vec![
            Material::diffuse("white", [0.7, 0.7, 0.7]),
            Material {
                name: "lamp".into(),
                rho: DVec3::splat(0.5),
                emission: DVec3::splat(20.0),
                texture: None,
            },
            Material::diffuse("box", [0.5, 0.45, 0.4]),
        ],
        groups: ["floor", "ceiling", "walls", "lamps", "boxes"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        camera: None,
    }
}

/// A 1 km square terrain (a `grid x grid` height field of quads, smooth hills) with `n`
/// buildings (boxes) and an emissive sky panel above.
pub fn terrain(n: usize, grid: usize, seed: u64) -> Scene {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
    let size = 1000.0;
    let height = |x: f64, z: f64| {
        20.0 * ((x / 97.0).sin() * (z / 131.0).cos() + 0.5 * (x / 41.0 + z / 53.0).sin())
    };
    let v = DVec3::new;
    let mut polygons = Vec::new();
    let cell = size / grid as f64;
    for j in 0..grid {
        for i in 0..grid {
            let (x0, z0) = (i as f64 * cell, j as f64 * cell);
            let (x1, z1) = (x0 + cell, z0 + cell);
            let p = |x: f64, z: f64| v(x, height(x, z), z);
            // Two triangles per cell: the height field's quads are not planar.
            polygons.push(Polygon {
                vertices: vec![p(x0, z0), p(x0, z1), p(x1, z1)],
                uvs: None,
                material: 0,
                group: 0,
                origin: "terrain".into(),
            });
            polygons.push(Polygon {
                vertices: vec![p(x0, z0), p(x1, z1), p(x1, z0)],
                uvs: None,
                material: 0,
                group: 0,
                origin: "terrain".into(),
            });
        }
    }
    for _ in 0..n {
        let (x, z) = (
            rng.gen_range(20.0..size - 20.0),
            rng.gen_range(20.0..size - 20.0),
        );
        let base = height(x, z) - 2.0;
        let half = v(rng.gen_range(4.0..12.0), 0.0, rng.gen_range(4.0..12.0));
        let c = v(x, base, z);
        box_faces(
            c - half,
            c + half + v(0.0, rng.gen_range(8.0..60.0), 0.0),
            1,
            1,
            1,
            &mut polygons,
        );
    }
    let y = 300.0;
    polygons.push(quad(
        [
            v(0.0, y, 0.0),
            v(size, y, 0.0),
            v(size, y, size),
            v(0.0, y, size),
        ],
        2,
        2,
        "sky",
    ));
    Scene {
        luminaires: Vec::new(),
        name: "terrain-1080".into(),
        polygons,
        materials: vec![
            Material::diffuse("ground", [0.3, 0.35, 0.2]),
            Material::diffuse("building", [0.6, 0.6, 0.6]),
            Material {
                name: "sky".into(),
                rho: DVec3::ZERO,
                emission: DVec3::new(0.8, 0.9, 1.2),
                texture: None,
            },
        ],
        groups: ["terrain", "buildings", "sky"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        camera: None,
    }
}
