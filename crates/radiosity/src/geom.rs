//! Ground floor: deterministic geometry shared by the stages (no randomness, no scene types).
//!
//! Role: the small formulas that several stages need, kept in one place so that no stage
//! imports another only for a helper (`scene` and `mesh` both split quads, `mesh`,
//! `formfactor` and `solve::hierarchical` all interpolate over quads and clip to planes), and
//! the polygon triangulations (`triangulate` for the mesh stage: `ear_clip`, or
//! `balanced_convex` for large convex polygons; `ear_clip_robust` for the written glTF
//! scene, also with `balanced_convex` for large convex polygons).
//! Random points and directions are in `sample` (crate-private); this module does not know them.
//!
//! Inputs and outputs are plain `glam` values and slices: polygon corners counter-clockwise
//! seen from the front (the scene's convention), quad corners in the order 0 -> 1 -> 2 -> 3
//! with the parameter `s` along 0 -> 1 and `t` along 0 -> 3, triangle corners 0, 1, 2 with the
//! parameters of corners 1 and 2.
//!
//! Invariant: every function keeps the exact floating-point operations (and their order) of
//! the code it replaced, so results are bit-identical wherever it is used; the two triangle
//! interpolations below differ only in that order and are kept apart for that reason.
//!
//! References: Newell's method for the area vector of a polygon; Sutherland & Hodgman 1974,
//! "Reentrant polygon clipping".

use glam::DVec3;

/// Newell's area vector: direction is the front normal, length is the area.
pub fn polygon_area_vector(v: &[DVec3]) -> DVec3 {
    let mut n = DVec3::ZERO;
    for i in 0..v.len() {
        let a = v[i];
        let b = v[(i + 1) % v.len()];
        n += a.cross(b);
    }
    0.5 * n
}

/// Axis-aligned bounds `(lo, hi)` of `points`, taken in the order given; no points give the
/// empty box (+inf, -inf).
pub fn bounds(points: impl IntoIterator<Item = DVec3>) -> (DVec3, DVec3) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for p in points {
        lo = lo.min(p);
        hi = hi.max(p);
    }
    (lo, hi)
}

/// Bilinear interpolation of a quad's corners (s along 0->1, t along 0->3).
pub fn bilerp<T>(c: &[T], s: f64, t: f64) -> T
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    c[0] * ((1.0 - s) * (1.0 - t))
        + c[1] * (s * (1.0 - t))
        + c[2] * (s * t)
        + c[3] * ((1.0 - s) * t)
}

/// Linear interpolation over a triangle along its edges: `c0 + (c1 - c0) s + (c2 - c0) t`
/// (the element domains of the hierarchical solver, points on the render mesh's triangles).
pub fn lerp_triangle<T>(c: &[T], s: f64, t: f64) -> T
where
    T: Copy
        + std::ops::Mul<f64, Output = T>
        + std::ops::Add<Output = T>
        + std::ops::Sub<Output = T>,
{
    c[0] + (c[1] - c[0]) * s + (c[2] - c[0]) * t
}

/// Linear interpolation over a triangle by barycentric weights: `c0 (1 - s - t) + c1 s + c2 t`
/// (values at the corners of a patch or a hit triangle).
pub fn barycentric<T>(c: &[T], s: f64, t: f64) -> T
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    c[0] * (1.0 - s - t) + c[1] * s + c[2] * t
}

/// The `k x k` quads of a bilinear split of quad `q` (row by row, same winding).
pub fn split_quad(q: &[DVec3], k: usize) -> impl Iterator<Item = [DVec3; 4]> + '_ {
    let k = k.max(1);
    let at = move |i: usize, j: usize| bilerp(q, i as f64 / k as f64, j as f64 / k as f64);
    (0..k * k).map(move |c| {
        let (i, j) = (c % k, c / k);
        [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]
    })
}

/// Clips `poly` to the half-space `(p - origin) . n >= 0` (Sutherland-Hodgman), into `out`.
pub fn clip_to_plane(poly: &[DVec3], origin: DVec3, n: DVec3, out: &mut Vec<DVec3>) {
    out.clear();
    let m = poly.len();
    for k in 0..m {
        let a = poly[k];
        let b = poly[(k + 1) % m];
        let da = (a - origin).dot(n);
        let db = (b - origin).dot(n);
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            out.push(a + (b - a) * t);
        }
    }
}

/// Ear clipping of the polygon `v` (corners counter-clockwise about `normal`, its unit front
/// normal) in its plane: triangles as corner indices, each counter-clockwise about `normal`,
/// which tile the polygon for any simple planar polygon, convex or not. Where no ear is found
/// (a self-intersecting or badly non-planar polygon) the rest is a fan from its first
/// remaining corner.
pub fn ear_clip(v: &[DVec3], normal: DVec3) -> Vec<[usize; 3]> {
    let inside = |p: DVec3, a: DVec3, b: DVec3, c: DVec3| {
        (b - a).cross(p - a).dot(normal) >= 0.0
            && (c - b).cross(p - b).dot(normal) >= 0.0
            && (a - c).cross(p - c).dot(normal) >= 0.0
    };
    let convex = |a: DVec3, b: DVec3, c: DVec3| (b - a).cross(c - b).dot(normal) > 0.0;
    ear_clip_with(v, convex, inside)
}

/// Polygons with more corners than this are triangulated by [`balanced_convex`] when they are
/// convex (ear clipping costs O(n^2) there and leaves a fan of slivers from one corner).
pub const LARGE_POLYGON: usize = 32;

/// Triangulation of the polygon `v` (as [`ear_clip`]): a polygon of more than
/// [`LARGE_POLYGON`] corners that is convex up to rounding by [`large_convex`], in O(n), any
/// other by [`ear_clip`] (so
/// that small polygons keep their triangles). A disc or a cylinder's cap of thousands of
/// corners, one OBJ face, took minutes as a fan: clipping each ear scanned all corners, and
/// the fan's thousands of edges through one corner, each as long as the polygon, fell into the
/// same cells of the mesh's edge grid, which then tested every node against all of them.
pub fn triangulate(v: &[DVec3], normal: DVec3) -> Vec<[usize; 3]> {
    large_convex(v, normal).unwrap_or_else(|| ear_clip(v, normal))
}

/// The [`balanced_convex`] triangles of `v` when it has more than [`LARGE_POLYGON`] corners
/// and is convex up to rounding ([`convex_within`] within 1e-6 of its size); None otherwise.
/// Corners within the tolerance of their neighbours' line (a circle's, read from a file in
/// single precision) can leave a leaf triangle of no or negative area: left out (its area
/// is within rounding of 0).
pub fn large_convex(v: &[DVec3], normal: DVec3) -> Option<Vec<[usize; 3]>> {
    (v.len() > LARGE_POLYGON && convex_within(v, normal, CONVEX_TOLERANCE)).then(|| {
        balanced_convex(v.len())
            .into_iter()
            .filter(|t| (v[t[1]] - v[t[0]]).cross(v[t[2]] - v[t[1]]).dot(normal) > 0.0)
            .collect()
    })
}

/// A corner may lie this share of the polygon's size inside its neighbours' line and the
/// polygon still count as convex for [`triangulate`] (single-precision coordinates are off
/// by about 6e-8 of their magnitude).
const CONVEX_TOLERANCE: f64 = 1e-6;

/// Whether no corner of `v` lies more than `tolerance` x the polygon's size inside the line
/// through its two neighbours (seen from `normal`'s side): convex up to rounding.
pub fn convex_within(v: &[DVec3], normal: DVec3, tolerance: f64) -> bool {
    let (lo, hi) = bounds(v.iter().copied());
    let eps = tolerance * (hi - lo).length();
    let n = v.len();
    (0..n).all(|k| {
        let (a, b, c) = (v[k], v[(k + 1) % n], v[(k + 2) % n]);
        let ac = c - a;
        let len = ac.length();
        // b's distance to the left of a -> c: inside the polygon, a reflex corner.
        len <= 0.0 || ac.cross(b - a).dot(normal) / len <= eps
    })
}

/// Triangles of a convex polygon of `n` corners (counter-clockwise), by halving: the triangle
/// (0, n/2, n-1) and the same split of the two chains it leaves, recursively. The edges at
/// depth d of the recursion are about 2^-d of the polygon's size and 2^d in number, so no
/// corner meets more than about 2 log2(n) of them and every triangle but the smallest spans
/// about as much along the boundary as across (a fan's triangles all reach across the whole
/// polygon). Each triangle is counter-clockwise (its corners in the polygon's order).
pub fn balanced_convex(n: usize) -> Vec<[usize; 3]> {
    let mut tris = Vec::with_capacity(n.saturating_sub(2));
    if n < 3 {
        return tris;
    }
    // Chains (lo, hi) whose chord lo -> hi closes them; explicit stack (depth ~ log2 n).
    let mut stack = vec![(0usize, n - 1)];
    while let Some((lo, hi)) = stack.pop() {
        if hi - lo < 2 {
            continue;
        }
        let mid = lo + (hi - lo) / 2;
        tris.push([lo, mid, hi]);
        stack.push((mid, hi));
        stack.push((lo, mid));
    }
    tris
}

/// The ear-clipping loop of [`ear_clip`] and [`ear_clip_robust`]: `convex(a, b, c)` says
/// whether b is a convex corner (an ear tip candidate), `inside(p, a, b, c)` whether corner p
/// blocks the ear (a, b, c).
fn ear_clip_with(
    v: &[DVec3],
    convex: impl Fn(DVec3, DVec3, DVec3) -> bool,
    inside: impl Fn(DVec3, DVec3, DVec3, DVec3) -> bool,
) -> Vec<[usize; 3]> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    let mut tris = Vec::new();
    while idx.len() > 3 {
        let m = idx.len();
        let mut clipped = false;
        for k in 0..m {
            let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let (a, b, c) = (v[ia], v[ib], v[ic]);
            if !convex(a, b, c) {
                continue;
            }
            if idx
                .iter()
                .any(|&j| j != ia && j != ib && j != ic && inside(v[j], a, b, c))
            {
                continue;
            }
            tris.push([ia, ib, ic]);
            idx.remove(k);
            clipped = true;
            break;
        }
        if !clipped {
            for k in 1..idx.len() - 1 {
                tris.push([idx[0], idx[k], idx[k + 1]]);
            }
            return tris;
        }
    }
    tris.push([idx[0], idx[1], idx[2]]);
    tris
}

/// Ear clipping as [`ear_clip`], with a tolerance of `1e-9` of the polygon's size: a corner
/// within it of a candidate ear (on its diagonal, say) blocks the ear, and a corner within it
/// of the line through its neighbours is no ear tip. [`ear_clip`] takes exact signs, so that
/// where rounding puts a corner just outside the diagonal of an ear it clips that ear and
/// leaves a sliver triangle through the corner (an L-shaped hexagon whose inner corner lies on
/// the line between two outer ones, once rotated); this one leaves none. It is what a
/// written mesh uses (`export::scene_gltf`); the mesh stage keeps [`ear_clip`], so that its
/// patches stay as they were.
pub fn ear_clip_robust(v: &[DVec3], normal: DVec3) -> Vec<[usize; 3]> {
    let (lo, hi) = bounds(v.iter().copied());
    let eps = 1e-9 * (hi - lo).length();
    // Signed distance of `p` to the left of the line a -> b (seen from the front).
    let left = |a: DVec3, b: DVec3, p: DVec3| {
        (b - a).cross(p - a).dot(normal) / (b - a).length().max(f64::MIN_POSITIVE)
    };
    let inside = |p: DVec3, a: DVec3, b: DVec3, c: DVec3| {
        left(a, b, p) >= -eps && left(b, c, p) >= -eps && left(c, a, p) >= -eps
    };
    ear_clip_with(v, |a, b, c| left(c, a, b) > eps, inside)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A large convex polygon is tiled by its balanced triangulation: n - 2 triangles, all
    /// counter-clockwise, areas adding up to the polygon's, and no corner in more than
    /// 2 log2(n) + 2 of them (a fan puts one corner in all n - 2); small and non-convex
    /// polygons are ear-clipped as before.
    #[test]
    fn large_convex_polygons_are_triangulated_in_balance() {
        for n in [33usize, 34, 100, 1000, 4097] {
            let v: Vec<DVec3> = (0..n)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / n as f64;
                    DVec3::new(2.0 * a.cos(), 0.5 * a.sin(), 0.0)
                })
                .collect();
            let tris = triangulate(&v, DVec3::Z);
            assert_eq!(tris.len(), n - 2);
            let mut uses = vec![0usize; n];
            let mut area = 0.0;
            for t in &tris {
                let a = polygon_area_vector(&[v[t[0]], v[t[1]], v[t[2]]]);
                assert!(a.z > 0.0, "clockwise triangle {t:?}");
                area += a.z;
                for &i in t {
                    uses[i] += 1;
                }
            }
            let total = polygon_area_vector(&v).z;
            assert!((area - total).abs() < 1e-9 * total, "{area} vs {total}");
            let most = *uses.iter().max().unwrap();
            let bound = 2 * (n as f64).log2().ceil() as usize + 2;
            assert!(
                most <= bound,
                "n = {n}: a corner in {most} triangles (bound {bound})"
            );
        }
        // Up to LARGE_POLYGON corners, and a non-convex polygon of any size: ear clipping.
        let small: Vec<DVec3> = (0..LARGE_POLYGON)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / LARGE_POLYGON as f64;
                DVec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        assert_eq!(triangulate(&small, DVec3::Z), ear_clip(&small, DVec3::Z));
        let mut star = Vec::new();
        for k in 0..40 {
            let a = std::f64::consts::TAU * k as f64 / 40.0;
            let r = if k % 2 == 0 { 1.0 } else { 0.5 };
            star.push(DVec3::new(r * a.cos(), r * a.sin(), 0.0));
        }
        assert_eq!(triangulate(&star, DVec3::Z), ear_clip(&star, DVec3::Z));
    }

    #[test]
    fn clipping_keeps_the_front_part() {
        let sq = [
            DVec3::new(-1.0, -1.0, 0.0),
            DVec3::new(1.0, -1.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(-1.0, 1.0, 0.0),
        ];
        let mut out = Vec::new();
        clip_to_plane(&sq, DVec3::ZERO, DVec3::X, &mut out);
        let area = polygon_area_vector(&out).length();
        assert!((area - 2.0).abs() < 1e-12);
    }

    #[test]
    fn split_quads_tile_the_quad() {
        let q = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(2.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ];
        let parts: Vec<[DVec3; 4]> = split_quad(&q, 3).collect();
        assert_eq!(parts.len(), 9);
        let area: f64 = parts.iter().map(|p| polygon_area_vector(p).z).sum();
        assert!((area - 2.0).abs() < 1e-12);
        let (lo, hi) = bounds(parts.iter().flatten().copied());
        assert_eq!((lo, hi), (q[0], q[2]));
    }
}
