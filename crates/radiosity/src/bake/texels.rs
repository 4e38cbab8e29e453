//! Texel sample points: every triangle rasterized conservatively into the lightmap page.
//!
//! A texel gets a sample when a triangle comes within half a texel diagonal of its centre (a
//! superset of the texels the triangle overlaps, so a sliver thinner than a texel still gets
//! the texels it crosses). Where several triangles touch a texel, the one nearest to the
//! centre wins (one containing the centre is at distance 0; ties go to the earlier triangle,
//! so the result does not depend on the order of work). The sample point is that triangle's
//! point nearest to the texel centre, moved a hair inside it (so that a ray from it does not
//! start on a shared edge), with the triangle's front normal.
//!
//! For supersampling, [`footprints`] gives each texel the world points of sub-texel positions
//! (a rank-1 lattice) that lie on laid-out triangles.
//!
//! Inputs: the instances (world positions) and the [`Layout`]. Output: [`Texel`]s in page
//! order (row by row), each with its world position, normal and world texel size.

use super::Layout;
use crate::scene::gltf::PrimitiveInstance;
use glam::{DVec2, DVec3};

/// One baked texel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Texel {
    /// Index in the page: `y * width + x`.
    pub index: u32,
    /// Instance and triangle it samples.
    pub instance: u32,
    /// Triangle within the instance.
    pub triangle: u32,
    /// Sample point, world space.
    pub position: DVec3,
    /// Front normal of the triangle, world space.
    pub normal: DVec3,
    /// World size of one texel on this triangle (metres).
    pub world_size: f64,
    /// The texel centre lies inside the triangle (not only within reach of it).
    pub centre_inside: bool,
}

impl Texel {
    /// The lightmap UV (TEXCOORD_1, [0, 1] over the page) of the texel's sample point: its
    /// barycentrics on its triangle carried to the triangle's laid-out UVs. Where the centre
    /// lies on the triangle this is (a hair from) the texel's centre.
    pub fn lightmap_uv(&self, instances: &[PrimitiveInstance], layout: &Layout) -> DVec2 {
        let t = self.triangle as usize;
        let bary = barycentrics_3d(instances[self.instance as usize].triangle(t), self.position);
        layout.meshes[self.instance as usize].uv_at(t, bary)
    }
}

/// Barycentrics of the world point `x` (in the triangle's plane) in the triangle `p`.
pub(crate) fn barycentrics_3d(p: [DVec3; 3], x: DVec3) -> [f64; 3] {
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    let nn = n.length_squared();
    if !(nn > 0.0) {
        return [1.0 / 3.0; 3];
    }
    let w0 = (p[2] - p[1]).cross(x - p[1]).dot(n) / nn;
    let w1 = (p[0] - p[2]).cross(x - p[2]).dot(n) / nn;
    [w0, w1, 1.0 - w0 - w1]
}

/// Calls `f(x, y)` for every texel whose centre lies inside the triangle `p` (texel units),
/// with a top-left style tie rule (a centre on an edge counts for one side only where it is
/// shared): the overlap test of input UVs.
pub(crate) fn for_centres_inside(
    p: [[f64; 2]; 3],
    width: u32,
    height: u32,
    mut f: impl FnMut(u32, u32),
) {
    let a = DVec2::from(p[0]);
    let b = DVec2::from(p[1]);
    let c = DVec2::from(p[2]);
    let area = (b - a).perp_dot(c - a);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    let lo = a.min(b).min(c).floor().max(DVec2::ZERO);
    let hi = a
        .max(b)
        .max(c)
        .ceil()
        .min(DVec2::new(width as f64, height as f64));
    for y in lo.y as u32..hi.y as u32 {
        for x in lo.x as u32..hi.x as u32 {
            let q = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            let w = edge_weights(a, b, c, q).map(|w| w * area.signum());
            if w.iter().all(|&w| w > 0.0) {
                f(x, y);
            }
        }
    }
}

/// Twice the signed areas of the triangles q makes with each edge (b c, c a, a b): the
/// barycentrics of q times twice the triangle's signed area.
fn edge_weights(a: DVec2, b: DVec2, c: DVec2, q: DVec2) -> [f64; 3] {
    [
        (c - b).perp_dot(q - b),
        (a - c).perp_dot(q - c),
        (b - a).perp_dot(q - a),
    ]
}

/// Closest point of triangle (a, b, c) to q, as barycentrics (of a, b, c), and its distance.
fn closest(a: DVec2, b: DVec2, c: DVec2, q: DVec2) -> ([f64; 3], f64) {
    let area = (b - a).perp_dot(c - a);
    let w = edge_weights(a, b, c, q).map(|w| w / area);
    if w.iter().all(|&w| w >= 0.0) {
        return (w, 0.0);
    }
    let mut best = ([0.0; 3], f64::INFINITY);
    for (i, (p0, p1)) in [(a, b), (b, c), (c, a)].into_iter().enumerate() {
        let e = p1 - p0;
        let s = ((q - p0).dot(e) / e.length_squared()).clamp(0.0, 1.0);
        let d = (p0 + e * s - q).length();
        if d < best.1 {
            let mut bary = [0.0; 3];
            bary[i] = 1.0 - s;
            bary[(i + 1) % 3] = s;
            best = (bary, d);
        }
    }
    best
}

/// A texel's nearest triangle so far: (distance, instance, triangle, barycentrics).
type Candidate = (f64, u32, u32, [f64; 3]);

/// Reach of a triangle from a texel centre for the texel to count as touched.
const REACH: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// The texels of `layout` touched by the triangles of `instances`, in page order.
pub fn rasterize(instances: &[PrimitiveInstance], layout: &Layout) -> Vec<Texel> {
    let (w, h) = (layout.width as usize, layout.height as usize);
    // Per texel: (distance, instance, triangle, barycentrics).
    let mut best: Vec<Option<Candidate>> = vec![None; w * h];
    let size = DVec2::new(w as f64, h as f64);
    for (ii, (inst, lo)) in instances.iter().zip(&layout.meshes).enumerate() {
        for t in 0..lo.indices.len() / 3 {
            let [a, b, c] = lo.triangle_uv(t, size);
            let area = (b - a).perp_dot(c - a);
            if !(area.abs() > 1e-12) || inst.face_normal(t) == DVec3::ZERO {
                continue;
            }
            let lo_t = (a.min(b).min(c) - REACH).floor().max(DVec2::ZERO);
            let hi_t = (a.max(b).max(c) + REACH).ceil().min(size);
            for y in lo_t.y as usize..hi_t.y as usize {
                for x in lo_t.x as usize..hi_t.x as usize {
                    let q = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                    let (bary, d) = closest(a, b, c, q);
                    if d > REACH {
                        continue;
                    }
                    let slot = &mut best[y * w + x];
                    if slot.is_none_or(|(bd, ..)| d < bd) {
                        *slot = Some((d, ii as u32, t as u32, bary));
                    }
                }
            }
        }
    }
    let mut texels = Vec::new();
    for (k, slot) in best.iter().enumerate() {
        let Some((d, ii, t, bary)) = *slot else {
            continue;
        };
        let inst = &instances[ii as usize];
        let lo = &layout.meshes[ii as usize];
        let [p0, p1, p2] = inst.triangle(t as usize);
        // A hair inside the triangle: rays from a shared edge could start on the neighbour.
        let s = 1e-4;
        let bary = bary.map(|b| b * (1.0 - s) + s / 3.0);
        let position = p0 * bary[0] + p1 * bary[1] + p2 * bary[2];
        let [a, b, c] = lo.triangle_uv(t as usize, size);
        let uv_area = 0.5 * (b - a).perp_dot(c - a).abs();
        let world_area = 0.5 * (p1 - p0).cross(p2 - p0).length();
        texels.push(Texel {
            index: k as u32,
            instance: ii,
            triangle: t,
            position,
            normal: inst.face_normal(t as usize),
            world_size: (world_area / uv_area).sqrt(),
            centre_inside: d == 0.0,
        });
    }
    texels
}

/// `n` random visible points of the laid-out surfaces, for measuring what an engine shows
/// anywhere on them: uniform by area over the instances' triangles (seeded), a point left out
/// when most of 16 stratified cosine rays from it meet back faces (inside an object or a
/// wall, where no camera sees it; at most 100 n tries). Per point: its world position, the
/// triangle's front normal and its lightmap UV (TEXCOORD_1, [0, 1] over the page).
pub fn visible_surface_points(
    instances: &[PrimitiveInstance],
    layout: &Layout,
    view: &crate::render::SceneView,
    n: usize,
    seed: u64,
) -> Vec<(DVec3, DVec3, DVec2)> {
    use rand::Rng;
    let mut cdf = Vec::new();
    let mut tri = Vec::new();
    let mut total = 0.0;
    for (ii, inst) in instances.iter().enumerate() {
        for t in 0..inst.triangle_count() {
            if inst.face_normal(t) == DVec3::ZERO {
                continue;
            }
            let [p0, p1, p2] = inst.triangle(t);
            total += 0.5 * (p1 - p0).cross(p2 - p0).length();
            cdf.push(total);
            tri.push((ii, t));
        }
    }
    let mut points = Vec::new();
    if !(total > 0.0) {
        return points;
    }
    let mut rng = crate::sample::rng(seed, 0, 0, crate::sample::stream::PROBE);
    let mut tries = 0;
    while points.len() < n && tries < 100 * n {
        tries += 1;
        let u = rng.gen::<f64>() * total;
        let k = crate::sample::cdf_pick(&cdf, u);
        let (ii, t) = tri[k];
        let inst = &instances[ii];
        let [p0, p1, p2] = inst.triangle(t);
        let (mut r1, mut r2): (f64, f64) = (rng.gen(), rng.gen());
        if r1 + r2 > 1.0 {
            (r1, r2) = (1.0 - r1, 1.0 - r2);
        }
        let bary = [1.0 - r1 - r2, r1, r2];
        let x = p0 * bary[0] + p1 * bary[1] + p2 * bary[2];
        let normal = inst.face_normal(t);
        let o = x + normal * view.epsilon();
        let mut back = 0;
        for j in 0..16 {
            let a = crate::sample::stratum(j % 4, 4, &mut rng);
            let b = crate::sample::stratum(j / 4, 4, &mut rng);
            let d = crate::sample::cosine_dir(normal, a, b);
            back += u32::from(view.hit(o, d, 0.0, f64::INFINITY).is_some_and(|h| !h.front));
        }
        if crate::render::meter::enclosed(back, 16) {
            continue;
        }
        points.push((x, normal, layout.meshes[ii].uv_at(t, bary)));
    }
    points
}

/// The `i`-th of `n` sub-texel positions ([0, 1)^2): a rank-1 lattice, x = (i + 1/2) / n and
/// y = ((g i mod n) + 1/2) / n with g near the golden section of n and prime to it, so that
/// every row and every column holds one point (an edge along either texel axis, common in
/// architecture, is resolved to 1/n of the texel, where an s x s grid resolves 1/s) and the
/// points are spread evenly.
fn sub_position(i: usize, n: usize) -> DVec2 {
    let gcd = |mut a: usize, mut b: usize| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let mut g = ((n as f64 * 0.618_033_988_75).round() as usize).max(1);
    while n > 1 && gcd(g, n) != 1 {
        g += 1;
    }
    DVec2::new(
        (i as f64 + 0.5) / n as f64,
        ((g * i) % n) as f64 / n as f64 + 0.5 / n as f64,
    )
}

/// The footprints of `texels` for supersampling: per texel, in its order, the points of
/// `side` x `side` sub-texel positions (a rank-1 lattice, see `sub_position`) that lie inside a triangle laid
/// out in the page (the first in instance and triangle order where laid-out triangles
/// overlap), each carried to the world through that triangle's barycentrics, with its front
/// normal. A texel's footprint can hold points of several triangles of its chart, and none
/// where only its reach touched a triangle (a sliver). Unfiltered: the bake keeps the points
/// its sample point can reach (see [`crate::bake`]).
pub fn footprints(
    instances: &[PrimitiveInstance],
    layout: &Layout,
    texels: &[Texel],
    side: u32,
) -> Vec<Vec<(DVec3, DVec3)>> {
    let (w, h) = (layout.width as usize, layout.height as usize);
    let subs = (side * side) as usize;
    // Page texel -> its index in `texels`.
    let mut of_texel = vec![u32::MAX; w * h];
    for (k, t) in texels.iter().enumerate() {
        of_texel[t.index as usize] = k as u32;
    }
    // Per texel and sub-position: (instance, triangle) + 1, 0 where none.
    let mut slots: Vec<(u32, u32)> = vec![(0, 0); texels.len() * subs];
    let size = DVec2::new(w as f64, h as f64);
    let offsets: Vec<DVec2> = (0..subs).map(|i| sub_position(i, subs)).collect();
    for (ii, (inst, lo)) in instances.iter().zip(&layout.meshes).enumerate() {
        for t in 0..lo.indices.len() / 3 {
            let [a, b, c] = lo.triangle_uv(t, size);
            let area = (b - a).perp_dot(c - a);
            if !(area.abs() > 1e-12) || inst.face_normal(t) == DVec3::ZERO {
                continue;
            }
            let lo_t = a.min(b).min(c).floor().max(DVec2::ZERO);
            let hi_t = a.max(b).max(c).ceil().min(size);
            for y in lo_t.y as usize..hi_t.y as usize {
                for x in lo_t.x as usize..hi_t.x as usize {
                    let k = of_texel[y * w + x];
                    if k == u32::MAX {
                        continue;
                    }
                    for (s, &d) in offsets.iter().enumerate() {
                        let q = DVec2::new(x as f64, y as f64) + d;
                        let e = edge_weights(a, b, c, q).map(|e| e * area.signum());
                        let slot = &mut slots[k as usize * subs + s];
                        if slot.0 == 0 && e.iter().all(|&e| e >= 0.0) {
                            *slot = (ii as u32 + 1, t as u32);
                        }
                    }
                }
            }
        }
    }
    texels
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let (x0, y0) = (t.index as usize % w, t.index as usize / w);
            (0..subs)
                .filter_map(|s| {
                    let (ii, tri) = slots[k * subs + s];
                    let ii = ii.checked_sub(1)? as usize;
                    let tri = tri as usize;
                    let q = DVec2::new(x0 as f64, y0 as f64) + offsets[s];
                    let [a, b, c] = layout.meshes[ii].triangle_uv(tri, size);
                    let area = (b - a).perp_dot(c - a);
                    let bary = edge_weights(a, b, c, q).map(|e| e / area);
                    let [p0, p1, p2] = instances[ii].triangle(tri);
                    Some((
                        p0 * bary[0] + p1 * bary[1] + p2 * bary[2],
                        instances[ii].face_normal(tri),
                    ))
                })
                .collect()
        })
        .collect()
}
