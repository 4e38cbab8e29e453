//! The BVH against a brute-force f64 reference on random scenes: random rays, rays that start
//! or end on surfaces, and grazing rays. Answers must be identical except where the reference
//! itself is within float tolerance of an edge or of the segment's ends (those rays are
//! counted and skipped); closest-hit distances agree within 1e-5 (relative, or absolute below 1).

use glam::{DVec3, Vec3};
use radiosity::accel::Bvh;
use rand::{Rng, SeedableRng};

/// Moller-Trumbore in f64: (t, margin), margin = smallest barycentric distance to an edge.
fn hit64(t: &[Vec3; 3], o: DVec3, d: DVec3) -> Option<(f64, f64)> {
    let (v0, v1, v2) = (t[0].as_dvec3(), t[1].as_dvec3(), t[2].as_dvec3());
    let (e1, e2) = (v1 - v0, v2 - v0);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = o - v0;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let w = 1.0 - u - v;
    if u < 0.0 || v < 0.0 || w < 0.0 {
        return None;
    }
    Some((e2.dot(q) / det, u.min(v).min(w)))
}

/// Reference: (occluded, closest t) from the triangles whose answer is robust, or None when a
/// triangle whose answer depends on float rounding (the ray passes within 1e-4 barycentric of
/// its edges, within 1e-5 relative of t_min / t_max, or nearly parallel to its plane) could
/// change the result.
fn reference(
    tris: &[[Vec3; 3]],
    o: Vec3,
    d: Vec3,
    t_min: f32,
    t_max: f32,
) -> Option<(bool, Option<f64>)> {
    let (o, d) = (o.as_dvec3(), d.as_dvec3());
    let (t_min, t_max) = (t_min as f64, t_max as f64);
    let tol = 1e-5 * t_max.max(1e-3);
    let mut best: Option<f64> = None;
    // Smallest distance at which an ambiguous triangle might be hit.
    let mut ambiguous_at = f64::INFINITY;
    for t in tris {
        let n = (t[1] - t[0])
            .cross(t[2] - t[0])
            .as_dvec3()
            .normalize_or_zero();
        let grazing = n.dot(d).abs() < 1e-5;
        // Grow the triangle a little: a near miss is as ambiguous as a near hit.
        let c = (t[0] + t[1] + t[2]) / 3.0;
        let big = [0, 1, 2].map(|k| c + (t[k] - c) * 1.0004);
        let near_hit = hit64(&big, o, d);
        match hit64(t, o, d) {
            Some((th, margin))
                if !grazing
                    && margin >= 1e-4
                    && (th - t_min).abs() >= tol
                    && (th - t_max).abs() >= tol =>
            {
                if th > t_min && th < t_max && best.is_none_or(|b| th < b) {
                    best = Some(th);
                }
            }
            Some((th, _)) => ambiguous_at = ambiguous_at.min(if grazing { t_min } else { th }),
            None => {
                if grazing {
                    // Parallel: its plane may or may not be crossed within the segment.
                    if (o - t[0].as_dvec3()).dot(n).abs() < 1e-5 {
                        ambiguous_at = ambiguous_at.min(t_min);
                    }
                } else if let Some((th, _)) = near_hit {
                    if th > t_min - tol && th < t_max + tol {
                        ambiguous_at = ambiguous_at.min(th);
                    }
                }
            }
        }
    }
    match best {
        Some(b) if b < ambiguous_at - tol => Some((true, Some(b))),
        // Occluded for sure, but the nearest hit is uncertain.
        Some(_) => Some((true, None)),
        None if ambiguous_at.is_infinite() => Some((false, None)),
        None => None,
    }
}

fn random_scene(rng: &mut rand_pcg::Pcg32) -> Vec<[Vec3; 3]> {
    let mut tris = Vec::new();
    // A tiled floor (shared edges) and walls, plus a soup of small triangles.
    let k = 20;
    for j in 0..k {
        for i in 0..k {
            let (x0, z0, s) = (i as f32 / k as f32, j as f32 / k as f32, 1.0 / k as f32);
            tris.push([
                Vec3::new(x0, 0.0, z0),
                Vec3::new(x0, 0.0, z0 + s),
                Vec3::new(x0 + s, 0.0, z0 + s),
            ]);
            tris.push([
                Vec3::new(x0, 0.0, z0),
                Vec3::new(x0 + s, 0.0, z0 + s),
                Vec3::new(x0 + s, 0.0, z0),
            ]);
            tris.push([
                Vec3::new(0.0, x0, z0),
                Vec3::new(0.0, x0 + s, z0 + s),
                Vec3::new(0.0, x0, z0 + s),
            ]);
            tris.push([
                Vec3::new(0.0, x0, z0),
                Vec3::new(0.0, x0 + s, z0),
                Vec3::new(0.0, x0 + s, z0 + s),
            ]);
        }
    }
    for _ in 0..1500 {
        let c = Vec3::new(rng.gen(), rng.gen::<f32>() * 0.8 + 0.1, rng.gen());
        tris.push([0, 1, 2].map(|_| c + (Vec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5) * 0.1));
    }
    tris
}

fn point_on(t: &[Vec3; 3], rng: &mut rand_pcg::Pcg32) -> Vec3 {
    let (mut a, mut b): (f32, f32) = (rng.gen(), rng.gen());
    if a + b > 1.0 {
        a = 1.0 - a;
        b = 1.0 - b;
    }
    t[0] + (t[1] - t[0]) * a + (t[2] - t[0]) * b
}

#[test]
fn bvh_matches_brute_force() {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(11);
    let (mut checked, mut skipped, mut hits) = (0, 0, 0);
    let mut by_kind = [0usize; 3];
    for _scene in 0..3 {
        let tris = random_scene(&mut rng);
        let bvh = Bvh::build(&tris);
        bvh.validate().unwrap();
        for r in 0..6000 {
            let kind = r % 3;
            let (o, d, t_min, t_max) = match kind {
                // Random rays.
                0 => {
                    let o = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 1.2 - 0.1;
                    let d = (Vec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5).normalize();
                    (o, d, 0.0, rng.gen::<f32>() * 2.0)
                }
                // From a point on one triangle to a point on another: both ends on surfaces.
                1 => {
                    let a = point_on(&tris[rng.gen_range(0..tris.len())], &mut rng);
                    let b = point_on(&tris[rng.gen_range(0..tris.len())], &mut rng);
                    let len = (b - a).length();
                    if len < 1e-3 {
                        continue;
                    }
                    (a, (b - a) / len, 1e-4, len * (1.0 - 1e-4))
                }
                // Grazing: parallel to the tiled floor, 1e-3 to 1e-2 above it (through its
                // nodes' flat boxes), ending at the walls or in the air.
                _ => {
                    let o = Vec3::new(rng.gen(), 1e-3 + rng.gen::<f32>() * 9e-3, rng.gen());
                    let a: f32 = rng.gen::<f32>() * std::f32::consts::TAU;
                    (o, Vec3::new(a.cos(), 0.0, a.sin()), 0.0, 2.0)
                }
            };
            let Some((occ, best)) = reference(&tris, o, d, t_min, t_max) else {
                skipped += 1;
                continue;
            };
            checked += 1;
            by_kind[kind] += 1;
            assert_eq!(
                bvh.occluded(o, d, t_min, t_max),
                occ,
                "occlusion differs for ray {o} {d} ({t_min}, {t_max})"
            );
            let h = bvh.closest(o, d, t_min, t_max, false);
            assert_eq!(
                h.is_some(),
                occ,
                "closest-hit presence differs for ray {o} {d}"
            );
            if let (Some(h), Some(b)) = (h, best) {
                assert!(
                    (h.t as f64 - b).abs() <= 1e-5 * b.max(1.0),
                    "closest t {} vs {b}",
                    h.t
                );
                hits += 1;
            }
        }
    }
    eprintln!("checked {checked} rays ({hits} hits; random, surface-to-surface, grazing: {by_kind:?}), skipped {skipped} within float tolerance");
    assert!(
        checked > 12_000 && hits > 2000,
        "the test must exercise both outcomes"
    );
    assert!(
        by_kind.iter().all(|&k| k > 2000),
        "every kind of ray must be checked: {by_kind:?}"
    );
}

/// A closed, bumpy surface of shared edges and vertices: a cube whose faces are n x n grids
/// split into triangles, vertices pushed randomly along the face normal.
fn closed_bumpy_cube(n: usize, rng: &mut rand_pcg::Pcg32) -> (Vec<[Vec3; 3]>, Vec<Vec3>) {
    let mut tris = Vec::new();
    let mut verts = Vec::new();
    // Shared vertex positions, keyed on integer grid coordinates, so edges and corners
    // between faces use bit-identical floats.
    let mut at = std::collections::HashMap::new();
    let mut vertex = |g: [i32; 3], rng: &mut rand_pcg::Pcg32| -> Vec3 {
        *at.entry(g).or_insert_with(|| {
            let p = Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32) / n as f32 - 0.5;
            let on_edge = g.iter().filter(|&&c| c == 0 || c == n as i32).count() > 1;
            // Interior face vertices move in and out; cube edges stay put (so the cube
            // stays closed where three faces meet).
            let bump = if on_edge {
                0.0
            } else {
                (rng.gen::<f32>() - 0.5) * 0.3 / n as f32
            };
            let p = p * (1.0 + bump);
            verts.push(p);
            p
        })
    };
    for axis in 0..3 {
        for side in [0, n as i32] {
            for j in 0..n as i32 {
                for i in 0..n as i32 {
                    let g = |a: i32, b: i32| {
                        let mut c = [0; 3];
                        c[axis] = side;
                        c[(axis + 1) % 3] = a;
                        c[(axis + 2) % 3] = b;
                        c
                    };
                    let q = [g(i, j), g(i + 1, j), g(i + 1, j + 1), g(i, j + 1)];
                    let p = q.map(|c| vertex(c, rng));
                    // Alternate the diagonal so that vertices have 4 and 8 triangles.
                    if (i + j) % 2 == 0 {
                        tris.push([p[0], p[1], p[2]]);
                        tris.push([p[0], p[2], p[3]]);
                    } else {
                        tris.push([p[0], p[1], p[3]]);
                        tris.push([p[1], p[2], p[3]]);
                    }
                }
            }
        }
    }
    (tris, verts)
}

/// Watertightness: rays from inside a closed mesh aimed exactly at its vertices and at points
/// on its shared edges can never escape, whatever the rounding, because the intersection test
/// evaluates each shared edge's function identically (with opposite signs) for the two
/// triangles that share it (Woop, Benthin and Wald 2013, "Watertight ray/triangle
/// intersection"), and box tests widen the far distance by their rounding bound (Ize 2013).
/// Measured when this test was written: Moller-Trumbore let 27,590 of 262,664 rays through,
/// the watertight test with the old box test 18 (culled at leaf boxes), both together none.
#[test]
fn rays_through_shared_edges_and_vertices_never_leak() {
    let mut rng = rand_pcg::Pcg32::seed_from_u64(5);
    let (tris, verts) = closed_bumpy_cube(24, &mut rng);
    let bvh = Bvh::build(&tris);
    bvh.validate().unwrap();
    let mut targets: Vec<Vec3> = verts.clone();
    for t in &tris {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            for s in [0.5f32, 0.25, 0.1] {
                targets.push(a + (b - a) * s);
            }
        }
    }
    let (mut leaks, mut rays) = (0usize, 0usize);
    for (k, &p) in targets.iter().enumerate() {
        // Origins spread inside the cube, some far off-centre (steep angles at the walls).
        for _ in 0..4 {
            let o = (Vec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5) * 0.8;
            let d = (p - o).normalize();
            rays += 1;
            let hit = bvh.closest(o, d, 0.0, f32::INFINITY, false);
            let occ = bvh.occluded(o, d, 0.0, 10.0);
            if hit.is_none() || !occ {
                leaks += 1;
                if leaks < 5 {
                    eprintln!("leak {k}: {o} -> {p} (closest {hit:?}, occluded {occ})");
                }
            }
        }
    }
    eprintln!("{rays} rays at shared edges and vertices, {leaks} escaped");
    assert!(rays > 80_000);
    assert_eq!(
        leaks, 0,
        "rays escaped the closed mesh through shared edges or vertices"
    );
}
