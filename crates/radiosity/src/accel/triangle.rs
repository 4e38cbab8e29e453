//! The watertight ray/triangle test shared by both BVH traversals, and the hit it reports.
//!
//! Role: Woop, Benthin and Wald 2013 ("Watertight ray/triangle intersection", JCGT 2(1)):
//! per ray, the axis of the direction's largest component becomes z and a shear maps the ray
//! onto the +z axis (`Shear`); per triangle, three 2D edge functions of the sheared vertices
//! decide the hit (`intersect`). The 8-wide traversal's 4-lane leaf test in `bvh.rs` performs
//! the same operations in the same order, so both traversals give bit-identical answers.
//!
//! Inputs: a triangle's three vertices (`Tri`), the ray origin, the ray's `Shear`. Outputs:
//! (t, u, v, front), u and v the barycentric coordinates of vertices 1 and 2; [`Hit`] for a
//! closest-hit query.
//!
//! Invariant: edges are inclusive (an edge function that is exactly zero counts as inside
//! for both triangles), so a ray through a shared edge or vertex hits at least one of them.

use glam::Vec3A;

/// A triangle's vertices, in the order given (the watertight test needs the vertices
/// themselves, not edge vectors: a shared edge must be computed from the same two floats).
#[derive(Clone, Copy, Debug)]
pub(super) struct Tri {
    pub(super) v: [Vec3A; 3],
}

/// Per-ray constants of the watertight ray/triangle test (Woop, Benthin and Wald 2013,
/// "Watertight ray/triangle intersection", JCGT 2(1)): the axis of the direction's largest
/// component becomes z, and a shear maps the ray onto the +z axis through the origin. The
/// three edge functions of a triangle are then 2D cross products of its sheared vertices, and
/// an edge shared by two triangles gets the same value with opposite signs in both: a ray can
/// pass through one of them or both, never between.
#[derive(Clone, Copy, Debug)]
pub(super) struct Shear {
    /// kx, ky, kz: the axes, a cyclic rotation of x, y, z (kx = kz + 1, ky = kz + 2 mod 3).
    pub(super) k: [usize; 3],
    /// Sx = d[kx]/d[kz], Sy = d[ky]/d[kz], Sz = 1/d[kz].
    pub(super) s: [f32; 3],
    /// d[kz] < 0: the projection is mirrored, so a positive determinant means the back side.
    /// (The paper swaps kx and ky instead; that negates every edge function exactly, so the
    /// answers are the same, and a fixed rotation lets the SIMD test use constant indices.)
    pub(super) flip: bool,
}

impl Shear {
    pub(super) fn new(d: Vec3A) -> Shear {
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
        let sz = 1.0 / d[kz];
        Shear {
            k: [kx, ky, kz],
            s: [d[kx] * sz, d[ky] * sz, sz],
            flip: d[kz] < 0.0,
        }
    }
}

/// Result of a closest-hit query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit or not) direction.
    pub t: f32,
    /// Index of the triangle, as given to [`super::Bvh::build`].
    pub triangle: u32,
    /// Barycentric coordinate of vertex 1.
    pub u: f32,
    /// Barycentric coordinate of vertex 2.
    pub v: f32,
    /// True when the ray hit the triangle's front side (counter-clockwise seen from the origin).
    pub front: bool,
}

/// The watertight test (see [`Shear`]); returns (t, u, v, front) with u and v the
/// barycentric coordinates of vertices 1 and 2. Edge functions that are exactly zero count as
/// inside for both triangles (inclusive edges: a ray through a shared edge or vertex hits at
/// least one of the triangles, never none).
#[inline(always)]
pub(super) fn intersect(tri: &Tri, o: Vec3A, sh: &Shear) -> Option<(f32, f32, f32, bool)> {
    let [kx, ky, kz] = sh.k;
    let [sx, sy, sz] = sh.s;
    let [a, b, c] = tri.v.map(|p| p - o);
    let (ax, ay) = (a[kx] - sx * a[kz], a[ky] - sy * a[kz]);
    let (bx, by) = (b[kx] - sx * b[kz], b[ky] - sy * b[kz]);
    let (cx, cy) = (c[kx] - sx * c[kz], c[ky] - sy * c[kz]);
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let t = (u * (sz * a[kz]) + v * (sz * b[kz]) + w * (sz * c[kz])) / det;
    // det > 0 (unmirrored): the vertices run counter-clockwise as seen from the origin.
    Some((t, v / det, w / det, (det > 0.0) != sh.flip))
}
