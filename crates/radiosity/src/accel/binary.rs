//! The binary BVH: binned-SAH build, the reference traversal and validation.
//!
//! Role: the build stage of the 8-wide [`super::Bvh`] (which collapses it), kept with a simple
//! scalar traversal as the reference the tests compare the wide one against. Build: binned
//! surface area heuristic (32 bins per axis of the centroids' bounds, Wald 2007, "On fast
//! construction of SAH-based bounding volume hierarchies"), leaves of up to four triangles.
//! Traversal: an explicit stack, conservative slab tests (the far distance widened by
//! [`WIDEN`], Ize 2013) and the watertight triangle test of `triangle.rs`.
//!
//! Inputs: triangles as `[Vec3; 3]` (any number, including zero). Outputs: a flat node array
//! (an inner node's two children adjacent), the triangles reordered so that each leaf holds a
//! contiguous range, and each triangle's original index.
//!
//! Invariants (checked by `validate`): every node's box contains its children's boxes and
//! triangles, and every triangle is in exactly one leaf.

use super::triangle::{intersect, Hit, Shear, Tri};
use glam::Vec3A;

#[derive(Clone, Copy, Debug)]
pub(super) struct Aabb {
    pub(super) lo: Vec3A,
    pub(super) hi: Vec3A,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        lo: Vec3A::splat(f32::INFINITY),
        hi: Vec3A::splat(f32::NEG_INFINITY),
    };
    fn grow(&mut self, p: Vec3A) {
        self.lo = self.lo.min(p);
        self.hi = self.hi.max(p);
    }
    fn merge(&mut self, b: &Aabb) {
        self.lo = self.lo.min(b.lo);
        self.hi = self.hi.max(b.hi);
    }
    fn area(&self) -> f32 {
        let d = (self.hi - self.lo).max(Vec3A::ZERO);
        2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
    }
    fn contains(&self, b: &Aabb) -> bool {
        self.lo.cmple(b.lo).all() && self.hi.cmpge(b.hi).all()
    }
}

#[derive(Clone, Copy, Debug)]
pub(super) struct Node {
    pub(super) bounds: Aabb,
    /// First child (inner node) or first triangle (leaf).
    pub(super) first: u32,
    /// Number of triangles; 0 for an inner node.
    pub(super) count: u32,
}

/// A binary bounding volume hierarchy over triangles (the build stage of the 8-wide [`super::Bvh`],
/// kept as a simple reference traversal for tests).
#[derive(Clone, Debug)]
pub struct BinaryBvh {
    pub(super) nodes: Vec<Node>,
    pub(super) tris: Vec<Tri>,
    /// Original index of each triangle in `tris` order.
    pub(super) ids: Vec<u32>,
    /// The power of two the stored vertices were multiplied by (see [`frame_scale`]): 1 for
    /// every scene whose coordinates lie within 2^-40..2^40 of the origin.
    pub(super) scale: f32,
}

/// The power of two that brings the largest coordinate of `triangles` near 1 when it lies
/// outside 2^-40..2^40, and 1 otherwise.
///
/// Why: the watertight test multiplies an edge function (a length squared) by a length, so in
/// f32 a scene of extent 1e13 overflows (every ray misses: black images) and one below 1e-12
/// sinks into subnormals. A power of two scales every float exactly, so a scene at 1e18 is
/// traced exactly as the same scene at 1 would be, and nothing changes for ordinary scenes.
pub(super) fn frame_scale(triangles: &[[glam::Vec3; 3]]) -> f32 {
    let m = triangles
        .iter()
        .flatten()
        .map(|p| p.abs().max_element())
        .filter(|m| m.is_finite())
        .fold(0.0f32, f32::max);
    if m == 0.0 || (m >= 2f32.powi(-40) && m <= 2f32.powi(40)) {
        return 1.0;
    }
    // m = f * 2^e with f in [0.5, 1): multiply by 2^-e.
    let e = m.log2().floor() as i32 + 1;
    2f32.powi(-e)
}

const BINS: usize = 32;
const MAX_LEAF: usize = 4;

impl BinaryBvh {
    /// Builds the hierarchy over `triangles` (any number, including zero).
    pub fn build(triangles: &[[glam::Vec3; 3]]) -> BinaryBvh {
        let scale = frame_scale(triangles);
        let scaled: Vec<[glam::Vec3; 3]>;
        let triangles = if scale == 1.0 {
            triangles
        } else {
            scaled = triangles.iter().map(|t| t.map(|p| p * scale)).collect();
            &scaled
        };
        let n = triangles.len();
        let mut boxes = Vec::with_capacity(n);
        let mut centroids = Vec::with_capacity(n);
        for t in triangles {
            let mut b = Aabb::EMPTY;
            for p in t {
                b.grow(Vec3A::from(*p));
            }
            boxes.push(b);
            centroids.push((b.lo + b.hi) * 0.5);
        }
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::with_capacity(2 * n.max(1));
        nodes.push(Node {
            bounds: Aabb::EMPTY,
            first: 0,
            count: n as u32,
        });
        if n > 0 {
            let mut stack = vec![(0usize, 0usize, n)];
            while let Some((node, start, end)) = stack.pop() {
                let mut bounds = Aabb::EMPTY;
                let mut cb = Aabb::EMPTY;
                for &i in &order[start..end] {
                    bounds.merge(&boxes[i as usize]);
                    cb.grow(centroids[i as usize]);
                }
                nodes[node].bounds = bounds;
                nodes[node].first = start as u32;
                nodes[node].count = (end - start) as u32;
                let count = end - start;
                if count <= 1 {
                    continue;
                }
                let Some(mid) = split(
                    &mut order[start..end],
                    &boxes,
                    &centroids,
                    &cb,
                    bounds.area(),
                    count,
                ) else {
                    continue;
                };
                let left = nodes.len();
                nodes.push(Node {
                    bounds: Aabb::EMPTY,
                    first: 0,
                    count: 0,
                });
                nodes.push(Node {
                    bounds: Aabb::EMPTY,
                    first: 0,
                    count: 0,
                });
                nodes[node].first = left as u32;
                nodes[node].count = 0;
                stack.push((left + 1, start + mid, end));
                stack.push((left, start, start + mid));
            }
        }
        let tris = order
            .iter()
            .map(|&i| {
                let t = &triangles[i as usize];
                Tri {
                    v: t.map(Vec3A::from),
                }
            })
            .collect();
        BinaryBvh {
            nodes,
            tris,
            ids: order,
            scale,
        }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// True if any triangle is hit at a distance in (`t_min`, `t_max`) along `o + t d`.
    pub fn occluded(&self, o: glam::Vec3, d: glam::Vec3, t_min: f32, t_max: f32) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        let (o, t_min, t_max) = (o * self.scale, t_min * self.scale, t_max * self.scale);
        let o = Vec3A::from(o);
        let d = Vec3A::from(d);
        let inv = d.recip();
        let sh = Shear::new(d);
        let mut stack = [0u32; 64];
        let mut sp = 0usize;
        let mut node = 0u32;
        loop {
            let nd = &self.nodes[node as usize];
            if nd.count > 0 {
                for k in nd.first..nd.first + nd.count {
                    if let Some((t, _, _, _)) = intersect(&self.tris[k as usize], o, &sh) {
                        if t > t_min && t < t_max {
                            return true;
                        }
                    }
                }
            } else {
                let (a, b) = (nd.first, nd.first + 1);
                let ta = slab(&self.nodes[a as usize].bounds, o, inv, t_min, t_max);
                let tb = slab(&self.nodes[b as usize].bounds, o, inv, t_min, t_max);
                match (ta, tb) {
                    (Some(_), Some(_)) => {
                        stack[sp] = b;
                        sp += 1;
                        node = a;
                        continue;
                    }
                    (Some(_), None) => {
                        node = a;
                        continue;
                    }
                    (None, Some(_)) => {
                        node = b;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            if sp == 0 {
                return false;
            }
            sp -= 1;
            node = stack[sp];
        }
    }

    /// The nearest triangle hit at a distance in (`t_min`, `t_max`); with `cull_back`, triangles
    /// seen from behind are ignored.
    pub fn closest(
        &self,
        o: glam::Vec3,
        d: glam::Vec3,
        t_min: f32,
        t_max: f32,
        cull_back: bool,
    ) -> Option<Hit> {
        if self.tris.is_empty() {
            return None;
        }
        let scale = self.scale;
        let (o, t_min, t_max) = (o * scale, t_min * scale, t_max * scale);
        let o = Vec3A::from(o);
        let d = Vec3A::from(d);
        let inv = d.recip();
        let sh = Shear::new(d);
        let mut best: Option<Hit> = None;
        let mut t_best = t_max;
        let mut stack = [0u32; 64];
        let mut sp = 0usize;
        let mut node = 0u32;
        slab(&self.nodes[0].bounds, o, inv, t_min, t_best)?;
        loop {
            let nd = &self.nodes[node as usize];
            if nd.count > 0 {
                for k in nd.first..nd.first + nd.count {
                    if let Some((t, u, v, front)) = intersect(&self.tris[k as usize], o, &sh) {
                        if t > t_min && t < t_best && (front || !cull_back) {
                            t_best = t;
                            best = Some(Hit {
                                t,
                                triangle: self.ids[k as usize],
                                u,
                                v,
                                front,
                            });
                        }
                    }
                }
            } else {
                let (a, b) = (nd.first, nd.first + 1);
                let ta = slab(&self.nodes[a as usize].bounds, o, inv, t_min, t_best);
                let tb = slab(&self.nodes[b as usize].bounds, o, inv, t_min, t_best);
                match (ta, tb) {
                    (Some(x), Some(y)) => {
                        let (near, far) = if x <= y { (a, b) } else { (b, a) };
                        stack[sp] = far;
                        sp += 1;
                        node = near;
                        continue;
                    }
                    (Some(_), None) => {
                        node = a;
                        continue;
                    }
                    (None, Some(_)) => {
                        node = b;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop, skipping nodes that are now farther than the best hit.
            loop {
                if sp == 0 {
                    // Back to the caller's units (exact: a power of two).
                    return best.map(|h| Hit {
                        t: h.t / scale,
                        ..h
                    });
                }
                sp -= 1;
                let cand = stack[sp];
                if slab(&self.nodes[cand as usize].bounds, o, inv, t_min, t_best).is_some() {
                    node = cand;
                    break;
                }
            }
        }
    }

    /// Checks the invariants: child boxes inside parent boxes, triangles inside leaf boxes, each
    /// triangle reachable exactly once, depth within the traversal stack.
    pub fn validate(&self) -> Result<(), String> {
        let mut seen = vec![0u32; self.tris.len()];
        if self.tris.is_empty() {
            return Ok(());
        }
        let mut stack = vec![(0u32, 0usize)];
        while let Some((i, depth)) = stack.pop() {
            if depth > 60 {
                return Err(format!(
                    "node {i} is deeper than the traversal stack allows"
                ));
            }
            let n = &self.nodes[i as usize];
            if n.count > 0 {
                for k in n.first..n.first + n.count {
                    let t = &self.tris[k as usize];
                    let mut b = Aabb::EMPTY;
                    for p in t.v {
                        b.grow(p);
                    }
                    // The vertices are stored as given, so they lie in the box exactly; the
                    // slack only keeps the check from depending on that.
                    let slack = 1e-5 * (1.0 + b.hi.abs().max(b.lo.abs()).max_element());
                    let grown = Aabb {
                        lo: n.bounds.lo - Vec3A::splat(slack),
                        hi: n.bounds.hi + Vec3A::splat(slack),
                    };
                    if !grown.contains(&b) {
                        return Err(format!("leaf {i} does not contain its triangle {k}"));
                    }
                    seen[k as usize] += 1;
                }
            } else {
                for c in [n.first, n.first + 1] {
                    if c as usize >= self.nodes.len() || c <= i {
                        return Err(format!("node {i} has an invalid child {c}"));
                    }
                    if !n.bounds.contains(&self.nodes[c as usize].bounds) {
                        return Err(format!("node {i} does not contain child {c}"));
                    }
                    stack.push((c, depth + 1));
                }
            }
        }
        if let Some(k) = seen.iter().position(|&s| s != 1) {
            return Err(format!("triangle {k} is reachable {} times", seen[k]));
        }
        let mut ids = self.ids.clone();
        ids.sort_unstable();
        if ids.iter().enumerate().any(|(i, &id)| i as u32 != id) {
            return Err("triangle ids are not a permutation".into());
        }
        Ok(())
    }
}

/// Binned SAH split of `order`; returns the split position or None for a leaf.
fn split(
    order: &mut [u32],
    boxes: &[Aabb],
    centroids: &[Vec3A],
    cb: &Aabb,
    _parent_area: f32,
    count: usize,
) -> Option<usize> {
    // Up to four triangles are one SIMD pack in the wide hierarchy: testing them costs about
    // one box test, so such a node is always a leaf.
    if count <= MAX_LEAF {
        return None;
    }
    let extent = cb.hi - cb.lo;
    let mut best = (f32::INFINITY, 0usize, 0usize);
    for axis in 0..3 {
        if !(extent[axis] > 0.0) {
            continue;
        }
        let scale = BINS as f32 / extent[axis];
        let mut bins = [(Aabb::EMPTY, 0usize); BINS];
        for &i in order.iter() {
            let b = (((centroids[i as usize][axis] - cb.lo[axis]) * scale) as usize).min(BINS - 1);
            bins[b].0.merge(&boxes[i as usize]);
            bins[b].1 += 1;
        }
        let mut right_area = [0.0f32; BINS];
        let mut right_count = [0usize; BINS];
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for b in (1..BINS).rev() {
            acc.merge(&bins[b].0);
            cnt += bins[b].1;
            right_area[b] = acc.area();
            right_count[b] = cnt;
        }
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for b in 1..BINS {
            acc.merge(&bins[b - 1].0);
            cnt += bins[b - 1].1;
            if cnt == 0 || right_count[b] == 0 {
                continue;
            }
            let cost = acc.area() * cnt as f32 + right_area[b] * right_count[b] as f32;
            if cost < best.0 {
                best = (cost, axis, b);
            }
        }
    }
    if best.0.is_infinite() {
        // All centroids coincide: split in the middle so leaves stay small.
        return if count <= MAX_LEAF {
            None
        } else {
            Some(count / 2)
        };
    }
    let (_, axis, b) = best;
    let scale = BINS as f32 / extent[axis];
    let mut mid = 0;
    for k in 0..order.len() {
        let i = order[k] as usize;
        let bin = (((centroids[i][axis] - cb.lo[axis]) * scale) as usize).min(BINS - 1);
        if bin < b {
            order.swap(k, mid);
            mid += 1;
        }
    }
    if mid == 0 || mid == order.len() {
        return Some(order.len() / 2);
    }
    Some(mid)
}

/// Widening of a box's far distance that covers the rounding of (plane - o) * inv: 1 + 2 gamma_3
/// (Ize 2013, "Robust BVH ray traversal"; gamma_n = n u / (1 - n u), u = 2^-24).
pub(super) const WIDEN: f32 = 1.0 + 6.0 * (f32::EPSILON / 2.0) / (1.0 - 3.0 * (f32::EPSILON / 2.0));

#[inline(always)]
fn slab(b: &Aabb, o: Vec3A, inv: Vec3A, t_min: f32, t_max: f32) -> Option<f32> {
    let t0 = (b.lo - o) * inv;
    let t1 = (b.hi - o) * inv;
    let near = t0.min(t1).max_element().max(t_min);
    let far = t0.max(t1).min_element().min(t_max);
    // NaN (0 * inf on a box face) compares false; treat those as hits to stay conservative.
    if near <= far * WIDEN || near.is_nan() || far.is_nan() {
        Some(near)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use rand::{Rng, SeedableRng};

    fn brute_closest(tris: &[[Vec3; 3]], o: Vec3, d: Vec3, t_max: f32) -> Option<(f32, u32)> {
        let mut best = None;
        for (i, t) in tris.iter().enumerate() {
            let tri = Tri {
                v: t.map(Vec3A::from),
            };
            let sh = Shear::new(Vec3A::from(d));
            if let Some((th, _, _, _)) = intersect(&tri, Vec3A::from(o), &sh) {
                if th > 0.0 && th < t_max && best.is_none_or(|(b, _)| th < b) {
                    best = Some((th, i as u32));
                }
            }
        }
        best
    }

    #[test]
    fn matches_brute_force_on_random_soup() {
        let mut rng = rand_pcg::Pcg32::seed_from_u64(7);
        let mut tris = Vec::new();
        for _ in 0..2000 {
            let c = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 10.0;
            let t = [0, 1, 2].map(|_| {
                c + Vec3::new(
                    rng.gen::<f32>() - 0.5,
                    rng.gen::<f32>() - 0.5,
                    rng.gen::<f32>() - 0.5,
                )
            });
            tris.push(t);
        }
        let bvh = BinaryBvh::build(&tris);
        bvh.validate().unwrap();
        let mut hits = 0;
        for _ in 0..3000 {
            let o = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 12.0 - Vec3::splat(1.0);
            let d = Vec3::new(
                rng.gen::<f32>() - 0.5,
                rng.gen::<f32>() - 0.5,
                rng.gen::<f32>() - 0.5,
            )
            .normalize();
            let t_max = rng.gen::<f32>() * 15.0;
            let bf = brute_closest(&tris, o, d, t_max);
            let h = bvh.closest(o, d, 0.0, t_max, false);
            assert_eq!(bf.map(|b| b.1), h.map(|h| h.triangle));
            if let (Some(b), Some(h)) = (bf, h) {
                assert!((b.0 - h.t).abs() <= 1e-5 * b.0.max(1.0));
                hits += 1;
            }
            assert_eq!(bf.is_some(), bvh.occluded(o, d, 0.0, t_max));
        }
        assert!(hits > 300, "the test should exercise hits, got {hits}");
    }

    #[test]
    fn degenerate_inputs() {
        let bvh = BinaryBvh::build(&[]);
        assert!(!bvh.occluded(Vec3::ZERO, Vec3::X, 0.0, 1.0));
        // Many identical triangles: centroids coincide, the build must still terminate.
        let t = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let bvh = BinaryBvh::build(&vec![t; 100]);
        bvh.validate().unwrap();
        assert!(bvh.occluded(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z, 0.0, 2.0));
        let h = bvh
            .closest(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z, 0.0, 2.0, false)
            .unwrap();
        assert!(bvh
            .closest(Vec3::new(0.2, 0.2, -1.0), Vec3::Z, 0.0, 2.0, true)
            .is_none());
        assert!(h.front && (h.t - 1.0).abs() < 1e-6);
    }
}
