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

/// Triangles of one box of [`hall`]: five faces, each split 3 x 3 quads of two triangles.
const HALL_BOX_TRIANGLES: usize = 5 * 3 * 3 * 2;
/// Side of one ceiling-panel cell of [`hall`], metres.
const HALL_CELL: f64 = 8.0;

/// The scale family of `radiosity bench scale`: a hall whose floor area grows with the size
/// asked for, at a constant density of boxes and lights, so that every size is the same kind
/// of scene (doubling the triangles doubles the floor, the boxes, the lamps and the walls).
///
/// The hall is a near-square rectangle of `c x r` cells of 8 x 8 m under a 4 m ceiling, with one 1.2 x 1.2 m
/// emissive panel 1 cm below the ceiling at each cell's centre (Ke 40 W/(sr m^2)), and coloured
/// walls. Each cell holds a 4 x 4 grid of 2 x 2 m slots, 14 of 16 on average holding one box
/// (0.3-1.7 m wide, 0.2-2.5 m tall, three colours) inside its slot, so that boxes never
/// overlap. Floor, ceiling and walls are one quad per cell. The cells are the fewest whose
/// expected triangle count reaches `triangles` (at least 1), `c` = ceil(sqrt(cells)). Faces are counter-clockwise seen from
/// their front (the room inward, the boxes outward); the boxes' bottoms are left out.
pub fn hall(triangles: usize, seed: u64) -> Scene {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
    // Expected triangles per cell: 14 boxes, floor, ceiling, panel (two each).
    let per_cell = 14 * HALL_BOX_TRIANGLES + 6;
    let cells = triangles.div_ceil(per_cell).max(1);
    let c = (cells as f64).sqrt().ceil() as usize;
    let r = cells.div_ceil(c);
    let (w, d, h) = (c as f64 * HALL_CELL, r as f64 * HALL_CELL, 4.0);
    let v = DVec3::new;
    let mut polygons = Vec::new();
    let (white, lamp, walls) = (0, 1, 2);
    for j in 0..r {
        for i in 0..c {
            let (x0, z0) = (i as f64 * HALL_CELL, j as f64 * HALL_CELL);
            let (x1, z1) = (x0 + HALL_CELL, z0 + HALL_CELL);
            polygons.push(quad(
                [
                    v(x0, 0.0, z0),
                    v(x0, 0.0, z1),
                    v(x1, 0.0, z1),
                    v(x1, 0.0, z0),
                ],
                white,
                0,
                "floor",
            ));
            polygons.push(quad(
                [v(x0, h, z0), v(x1, h, z0), v(x1, h, z1), v(x0, h, z1)],
                white,
                1,
                "ceiling",
            ));
            let (cx, cz, y, s) = (x0 + 4.0, z0 + 4.0, h - 0.01, 0.6);
            polygons.push(quad(
                [
                    v(cx - s, y, cz - s),
                    v(cx + s, y, cz - s),
                    v(cx + s, y, cz + s),
                    v(cx - s, y, cz + s),
                ],
                lamp,
                3,
                "lamps",
            ));
            for slot in 0..16 {
                if rng.gen_range(0..8) == 0 {
                    continue;
                }
                let (sx, sz) = (x0 + 2.0 * (slot % 4) as f64, z0 + 2.0 * (slot / 4) as f64);
                let (hx, hz) = (rng.gen_range(0.15..0.85), rng.gen_range(0.15..0.85));
                let (mx, mz) = (
                    sx + rng.gen_range(hx + 0.05..2.0 - hx - 0.05),
                    sz + rng.gen_range(hz + 0.05..2.0 - hz - 0.05),
                );
                let height = rng.gen_range(0.2..2.5);
                let material = 3 + rng.gen_range(0..3);
                box_faces(
                    v(mx - hx, 0.0, mz - hz),
                    v(mx + hx, height, mz + hz),
                    3,
                    material,
                    4,
                    &mut polygons,
                );
            }
        }
    }
    // Walls, one quad per cell along each side, facing inward.
    for k in 0..c {
        let (a, b) = (k as f64 * HALL_CELL, (k + 1) as f64 * HALL_CELL);
        polygons.push(quad(
            [v(a, 0.0, 0.0), v(b, 0.0, 0.0), v(b, h, 0.0), v(a, h, 0.0)],
            walls,
            2,
            "walls",
        ));
        polygons.push(quad(
            [v(a, 0.0, d), v(a, h, d), v(b, h, d), v(b, 0.0, d)],
            walls,
            2,
            "walls",
        ));
    }
    for k in 0..r {
        let (a, b) = (k as f64 * HALL_CELL, (k + 1) as f64 * HALL_CELL);
        polygons.push(quad(
            [v(0.0, 0.0, a), v(0.0, h, a), v(0.0, h, b), v(0.0, 0.0, b)],
            walls,
            2,
            "walls",
        ));
        polygons.push(quad(
            [v(w, 0.0, a), v(w, 0.0, b), v(w, h, b), v(w, h, a)],
            walls,
            2,
            "walls",
        ));
    }
    Scene {
        luminaires: Vec::new(),
        name: format!("hall-{}", size_name(triangles)),
        polygons,
        materials: vec![
            Material::diffuse("white", [0.75, 0.75, 0.75]),
            Material {
                name: "lamp".into(),
                rho: DVec3::splat(0.5),
                emission: DVec3::splat(40.0),
                texture: None,
            },
            Material::diffuse("wall", [0.6, 0.5, 0.4]),
            Material::diffuse("box-red", [0.6, 0.2, 0.15]),
            Material::diffuse("box-green", [0.2, 0.5, 0.25]),
            Material::diffuse("box-grey", [0.5, 0.5, 0.5]),
        ],
        groups: ["floor", "ceiling", "walls", "lamps", "boxes"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        // From a corner at 2.2 m, across the hall towards a floor point at most 21 m in along
        // each side.
        camera: Some(super::Camera {
            eye: [1.0, 2.2, 1.0],
            look_at: [w.min(42.0) / 2.0, 0.8, d.min(42.0) / 2.0],
            up: [0.0, 1.0, 0.0],
            fov_y_deg: 60.0,
            width: 640,
            height: 360,
        }),
    }
}

/// `1000000` -> `1m`, `250000` -> `250k`, `1500` -> `1500`: the size part of a [`hall`] name.
pub fn size_name(n: usize) -> String {
    if n >= 1_000_000 && n.is_multiple_of(1_000_000) {
        format!("{}m", n / 1_000_000)
    } else if n >= 1000 && n.is_multiple_of(1000) {
        format!("{}k", n / 1000)
    } else {
        n.to_string()
    }
}

/// The inverse of [`size_name`]: `1m`, `250k`, `1500` (None for anything else, or 0).
pub fn parse_size_name(s: &str) -> Option<usize> {
    let (digits, unit) = match s.as_bytes().last()? {
        b'm' | b'M' => (&s[..s.len() - 1], 1_000_000),
        b'k' | b'K' => (&s[..s.len() - 1], 1000),
        _ => (s, 1),
    };
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: usize = digits.parse().ok()?;
    n.checked_mul(unit).filter(|&n| n > 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangles(s: &Scene) -> usize {
        s.polygons.iter().map(|p| p.vertices.len() - 2).sum()
    }

    #[test]
    fn the_hall_has_about_the_triangles_asked_for_and_validates() {
        for n in [3000, 50_000, 200_000] {
            let s = hall(n, 5);
            let t = triangles(&s);
            // The cells are rounded up to a rectangle and the boxes are random: within 12 %.
            assert!(
                t as f64 >= 0.9 * n as f64 && t as f64 <= 1.12 * n as f64 + 3000.0,
                "{n}: {t}"
            );
            let (v, warnings) = s.validate().unwrap();
            assert!(warnings.is_empty(), "{warnings:?}");
            assert_eq!(v.polygons.len(), hall(n, 5).polygons.len());
        }
        // Twice the triangles: about twice the lamps (the density stays).
        let lamps = |s: &Scene| s.polygons.iter().filter(|p| p.material == 1).count();
        let (a, b) = (hall(100_000, 5), hall(200_000, 5));
        let ratio = lamps(&b) as f64 / lamps(&a) as f64;
        assert!((1.8..2.2).contains(&ratio), "{ratio}");
    }

    #[test]
    fn size_names_round_trip() {
        for n in [1, 1500, 250_000, 1_000_000, 10_000_000] {
            assert_eq!(parse_size_name(&size_name(n)), Some(n));
        }
        assert_eq!(parse_size_name("3M"), Some(3_000_000));
        for bad in ["", "m", "0", "1.5m", "-3k", "k1", "99999999999999999999m"] {
            assert_eq!(parse_size_name(bad), None, "{bad}");
        }
    }
}
