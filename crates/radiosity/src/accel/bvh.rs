//! The 8-wide BVH used for all ray casting: the binary SAH hierarchy of `binary.rs` collapsed so
//! that every node holds the boxes of up to eight children in structure-of-arrays form, tested
//! against a ray as two halves of 4-lane SIMD (glam's `Vec4`, SSE on x86-64; 8 lanes measured
//! 0-12 % faster than 4 on the benchmark scenes). Leaves are packs of four triangles, also
//! intersected with SIMD. Each ray precomputes
//! its reciprocal direction and which box plane is near per axis, so an empty child lane (box
//! +inf..-inf) misses without a separate validity mask and no NaN can appear.

use super::binary::{Aabb, BinaryBvh, WIDEN};
use super::triangle::{Hit, Shear};
use glam::{Vec3, Vec3A, Vec4};

/// Eight child boxes and their references.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node8 {
    /// Box minima per axis (x, y, z), one lane per child.
    lo: [[Vec4; 2]; 3],
    /// Box maxima per axis.
    hi: [[Vec4; 2]; 3],
    /// Inner child: node index; leaf child: first triangle.
    child: [u32; W],
    /// Leaf child: triangle count; inner child: 0; empty lane: 0 with an empty box.
    count: [u32; W],
}

/// Children per node: two 4-lane halves.
const W: usize = 8;

const EMPTY: Node8 = Node8 {
    lo: [[Vec4::INFINITY; 2]; 3],
    hi: [[Vec4::NEG_INFINITY; 2]; 3],
    child: [0; W],
    count: [0; W],
};

/// Up to four triangles of one leaf in structure-of-arrays form, intersected at once (the
/// watertight test of `triangle.rs` in 4 lanes, the same operations in the same order, so both
/// traversals give bit-identical answers). Unused lanes hold a degenerate triangle (all
/// vertices at the origin: det = 0, no hit).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct TriPack {
    /// Vertex i of each lane, per axis.
    v: [[Vec4; 3]; 3],
    /// Original triangle index per lane.
    id: [u32; 4],
}

/// One query of [`Bvh::occluded_batch`]: is anything hit along `o + t d` for t in
/// (`t_min`, `t_max`)?
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Origin.
    pub o: Vec3,
    /// Direction (any length: t is in its units).
    pub d: Vec3,
    /// Near end of the segment.
    pub t_min: f32,
    /// Far end of the segment.
    pub t_max: f32,
}

/// Rays [`Bvh::occluded_batch`] traverses at once: enough steps of the others to cover a
/// cache miss (about 8 node steps), few enough that their stacks stay in the L1 cache.
pub const IN_FLIGHT: usize = 8;

/// Hierarchies smaller than this are traversed one ray at a time by [`Bvh::occluded_batch`]:
/// they stay in a last-level cache (32 MiB on the machine measured, shared by the cores), where
/// the interleaved steps cost more than they hide (`radiosity bench rays --batch` against
/// one ray at a time, one thread: 0.82-0.93x at 30k triangles, 1.4 MiB, best of 7 under
/// load; best of 3 on a quieter machine 1.00x at 194k, 11 MiB; 1.13x at terrain-1080's 1M
/// triangles and 1.24x at hall-1m's, about 57 MiB).
const INTERLEAVE_BYTES: usize = 16 << 20;

/// Stack entries of a batch traversal: 0 .. 2^32 an inner node; with this bit the leaves of
/// the node in the low 32 bits that the ray's segment crosses (their lanes' mask in bits 32..).
const LEAF_ENTRY: u64 = 1 << 63;

/// Depth of a batch traversal's stack: the single-ray stack's, plus a node's leaf entry.
const BATCH_STACK: usize = 96 + 1;

/// One ray of a batch traversal in flight: the ray (its segment scaled in), the segment's
/// index (`usize::MAX`: the slot is idle), the entry it visits next and its stack.
struct Flight {
    ray: Ray4,
    span: (f32, f32),
    index: usize,
    cur: u64,
    sp: usize,
    stack: [u64; BATCH_STACK],
}

impl Flight {
    fn idle() -> Flight {
        Flight {
            ray: Ray4::new(Vec3A::ZERO, Vec3A::X),
            span: (0.0, 0.0),
            index: usize::MAX,
            cur: 0,
            sp: 0,
            stack: [0; BATCH_STACK],
        }
    }

    /// Starts segment `s`, number `index`, at the root, in a hierarchy scaled by `scale`.
    #[inline(always)]
    fn begin(&mut self, s: &Segment, index: usize, scale: f32) {
        self.ray = Ray4::new(Vec3A::from(s.o * scale), Vec3A::from(s.d));
        self.span = (s.t_min * scale, s.t_max * scale);
        self.index = index;
        self.cur = 0;
        self.sp = 0;
    }
}

/// Hints the CPU to fetch a triangle pack (160 bytes over at most four cache lines).
#[inline(always)]
fn prefetch_pack(p: &TriPack) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching is a hint; it never faults, and the pointer is valid anyway.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let p = p as *const TriPack as *const i8;
        for off in [0, 64, 128, std::mem::size_of::<TriPack>() - 1] {
            _mm_prefetch(p.add(off), _MM_HINT_T0);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// A bounding volume hierarchy over triangles with 8-wide nodes.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node8>,
    packs: Vec<TriPack>,
    /// Number of triangles (the packs hold them; unused lanes are padding).
    triangles: usize,
    /// The power of two the stored vertices were multiplied by (`binary::frame_scale`; 1 for
    /// ordinary scenes): ray origins and distances are scaled in, hit distances back out.
    scale: f32,
}

/// True when the CPU runs the AVX2 builds of the traversals (detected once, then cached by std).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn avx2() -> bool {
    std::is_x86_feature_detected!("avx2")
        && std::is_x86_feature_detected!("fma")
        && std::is_x86_feature_detected!("bmi1")
        && std::is_x86_feature_detected!("bmi2")
        && std::is_x86_feature_detected!("lzcnt")
        && std::is_x86_feature_detected!("popcnt")
}

/// Hints the CPU to fetch both cache lines of a node.
#[inline(always)]
fn prefetch(n: &Node8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching is a hint; it never faults, and the pointer is valid anyway.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let p = n as *const Node8 as *const i8;
        for off in [0, 64, 128, 192] {
            _mm_prefetch(p.add(off), _MM_HINT_T0);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = n;
}

impl TriPack {
    /// The mask of lanes hit at a distance in (t_min, t_max), their distances and barycentrics
    /// (vertices 1 and 2), and the mask of lanes seen from the front.
    #[inline(always)]
    fn intersect(&self, r: &Ray4, t_min: f32, t_max: f32) -> (u32, Vec4, Vec4, Vec4, u32) {
        // One instance per dominant axis, so every index below is a constant.
        match r.kz {
            0 => self.intersect_k::<1, 2, 0>(r, t_min, t_max),
            1 => self.intersect_k::<2, 0, 1>(r, t_min, t_max),
            _ => self.intersect_k::<0, 1, 2>(r, t_min, t_max),
        }
    }

    #[inline(always)]
    fn intersect_k<const KX: usize, const KY: usize, const KZ: usize>(
        &self,
        r: &Ray4,
        t_min: f32,
        t_max: f32,
    ) -> (u32, Vec4, Vec4, Vec4, u32) {
        let [sx, sy, sz] = r.s;
        // Vertex minus origin along one axis, as `p - o` of the scalar test.
        let rel = |i: usize, k: usize| self.v[i][k] - r.o[k];
        let (az, bz, cz) = (rel(0, KZ), rel(1, KZ), rel(2, KZ));
        let (ax, ay) = (rel(0, KX) - sx * az, rel(0, KY) - sy * az);
        let (bx, by) = (rel(1, KX) - sx * bz, rel(1, KY) - sy * bz);
        let (cx, cy) = (rel(2, KX) - sx * cz, rel(2, KY) - sy * cz);
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let z = Vec4::ZERO;
        let mixed = (u.cmplt(z) | v.cmplt(z) | w.cmplt(z)) & (u.cmpgt(z) | v.cmpgt(z) | w.cmpgt(z));
        if mixed.all() {
            // Most packs miss: skip the distances.
            return (0, z, z, z, 0);
        }
        let det = u + v + w;
        let t = (u * (sz * az) + v * (sz * bz) + w * (sz * cz)) / det;
        // det != 0; NaN lanes (t) compare false.
        let ok = !mixed & det.cmpne(z) & t.cmpgt(Vec4::splat(t_min)) & t.cmplt(Vec4::splat(t_max));
        let front = if r.flip { det.cmplt(z) } else { det.cmpgt(z) };
        (ok.bitmask(), t, v / det, w / det, front.bitmask())
    }
}

/// Per-ray constants of the box and triangle tests, splatted to 4 lanes.
struct Ray4 {
    /// Origin per axis (both tests).
    o: [Vec4; 3],
    inv: [Vec4; 3],
    /// Per axis: direction is non-negative (near plane = lo).
    pos: [bool; 3],
    /// The triangle test's dominant axis, shear and mirroring (see [`Shear`]).
    kz: usize,
    s: [Vec4; 3],
    flip: bool,
}

impl Ray4 {
    fn new(o: Vec3A, d: Vec3A) -> Ray4 {
        let safe = |x: f32| {
            if x.abs() < 1e-20 {
                1e-20f32.copysign(x)
            } else {
                x
            }
        };
        let inv = [1.0 / safe(d.x), 1.0 / safe(d.y), 1.0 / safe(d.z)];
        let sh = Shear::new(d);
        Ray4 {
            o: [o.x, o.y, o.z].map(Vec4::splat),
            inv: inv.map(Vec4::splat),
            pos: inv.map(|v| v >= 0.0),
            kz: sh.k[2],
            s: sh.s.map(Vec4::splat),
            flip: sh.flip,
        }
    }

    /// Entry distances and a bitmask of the children whose box the segment (t_min, t_max) crosses.
    ///
    /// Conservative (Ize 2013, "Robust BVH ray traversal"): the plane distances are computed as
    /// (plane - o) * inv and the far distance is widened by their rounding bound ([`WIDEN`]), so rounding never culls a box that the
    /// segment touches (a ray aimed exactly at a vertex on a box's corner must reach the
    /// triangles there). The faster o * inv precomputed form has an absolute error of the size
    /// of o * inv, which let rays slip past leaf boxes at shared vertices.
    #[inline(always)]
    fn test(&self, n: &Node8, t_min: f32, t_max: f32) -> ([f32; W], u32) {
        let mut out = [0f32; W];
        let mut mask = 0u32;
        for h in 0..2 {
            let mut near = Vec4::splat(t_min);
            let mut far = Vec4::splat(t_max);
            for k in 0..3 {
                let (a, b) = if self.pos[k] {
                    (n.lo[k][h], n.hi[k][h])
                } else {
                    (n.hi[k][h], n.lo[k][h])
                };
                near = near.max((a - self.o[k]) * self.inv[k]);
                far = far.min((b - self.o[k]) * self.inv[k]);
            }
            mask |= near.cmple(far * WIDEN).bitmask() << (4 * h);
            out[4 * h..4 * h + 4].copy_from_slice(&near.to_array());
        }
        (out, mask)
    }
}

impl Bvh {
    /// Builds the hierarchy over `triangles` (any number, including zero).
    pub fn build(triangles: &[[Vec3; 3]]) -> Bvh {
        let bin = BinaryBvh::build(triangles);
        let mut nodes = vec![EMPTY];
        let mut packs = Vec::new();
        if !bin.tris.is_empty() {
            collapse(&bin, 0, 0, &mut nodes, &mut packs);
        }
        Bvh {
            nodes,
            packs,
            triangles: bin.tris.len(),
            scale: bin.scale,
        }
    }

    /// Bytes of the nodes and triangle packs (what traversal reads).
    pub fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node8>()
            + self.packs.len() * std::mem::size_of::<TriPack>()
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles == 0
    }

    /// True if any triangle is hit at a distance in (`t_min`, `t_max`) along `o + t d`.
    pub fn occluded(&self, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> bool {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { self.occluded_avx2(o, d, t_min, t_max) };
        }
        self.occluded_any_cpu(o, d, t_min, t_max)
    }

    /// [`Bvh::occluded`] compiled for AVX2/FMA/BMI (VEX encoding, tzcnt; the same IEEE
    /// operations, so the same answers, measured 10-30 % faster).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn occluded_avx2(&self, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> bool {
        self.occluded_any_cpu(o, d, t_min, t_max)
    }

    #[inline(always)]
    fn occluded_any_cpu(&self, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> bool {
        if self.is_empty() {
            return false;
        }
        let (o, t_min, t_max) = (o * self.scale, t_min * self.scale, t_max * self.scale);
        let (o, d) = (Vec3A::from(o), Vec3A::from(d));
        let ray = Ray4::new(o, d);
        let mut stack = [0u32; 96];
        let mut sp = 0usize;
        let mut node = 0u32;
        loop {
            let n = &self.nodes[node as usize];
            let (_, mask) = ray.test(n, t_min, t_max);
            // Inner children first: push them and prefetch their nodes, so the memory loads
            // overlap with the leaf tests below (traversal is bound by memory latency).
            let mut inner = mask;
            while inner != 0 {
                let k = inner.trailing_zeros() as usize;
                inner &= inner - 1;
                if n.count[k] == 0 {
                    // Lane order is deliberate: collapsing sorts lanes by growing box area, so
                    // the last pushed, popped first, is the largest box: the likeliest to
                    // hold an occluder.
                    stack[sp] = n.child[k];
                    sp += 1;
                    prefetch(&self.nodes[n.child[k] as usize]);
                }
            }
            let mut leaves = mask;
            while leaves != 0 {
                let k = leaves.trailing_zeros() as usize;
                leaves &= leaves - 1;
                if n.count[k] > 0 {
                    let first = n.child[k] as usize;
                    for pack in &self.packs[first..first + n.count[k] as usize] {
                        if pack.intersect(&ray, t_min, t_max).0 != 0 {
                            return true;
                        }
                    }
                }
            }
            if sp == 0 {
                return false;
            }
            sp -= 1;
            node = stack[sp];
        }
    }

    /// Answers [`Bvh::occluded`] for every segment of `segments` into `out` (same length):
    /// the same answers, faster on big scenes. Traversal is bound by memory latency (a node
    /// or a triangle pack missed in the cache costs as much as dozens of box tests), so
    /// [`IN_FLIGHT`] rays are traversed at once, one node or leaf step each in turn: the
    /// children a step pushes are hinted (prefetch) and reached only after the other rays'
    /// steps, by when their loads have arrived. A node's leaves that the ray crosses are pushed
    /// too, as one entry (tested on the ray's next step, before its inner children, as the
    /// single-ray traversal tests them first), their packs hinted. A ray that
    /// finishes hands its slot to the next segment. An any-hit answer does not depend on the
    /// order in which a ray's nodes are visited, so it is bit-identical to
    /// [`Bvh::occluded`]'s.
    ///
    /// # Panics
    /// If `out` and `segments` differ in length.
    pub fn occluded_batch(&self, segments: &[Segment], out: &mut [bool]) {
        assert_eq!(segments.len(), out.len(), "one answer per segment");
        let interleave = self.bytes() >= INTERLEAVE_BYTES;
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { self.occluded_batch_avx2(segments, out, interleave) };
        }
        self.occluded_batch_any_cpu(segments, out, interleave)
    }

    /// [`Bvh::occluded_batch`] compiled for AVX2/FMA/BMI, as [`Bvh::occluded_avx2`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn occluded_batch_avx2(&self, segments: &[Segment], out: &mut [bool], interleave: bool) {
        self.occluded_batch_any_cpu(segments, out, interleave)
    }

    /// [`Bvh::occluded_batch`], interleaved or one ray at a time.
    #[inline(always)]
    fn occluded_batch_any_cpu(&self, segments: &[Segment], out: &mut [bool], interleave: bool) {
        if self.is_empty() {
            out.fill(false);
            return;
        }
        if !interleave {
            // A hierarchy that stays in the cache gains nothing from overlapping misses, and
            // the interleaved steps cost more than the single ray's loop.
            for (s, o) in segments.iter().zip(out.iter_mut()) {
                *o = self.occluded_any_cpu(s.o, s.d, s.t_min, s.t_max);
            }
            return;
        }
        let k = IN_FLIGHT.min(segments.len());
        let mut flights: [Flight; IN_FLIGHT] = std::array::from_fn(|_| Flight::idle());
        for (slot, f) in flights.iter_mut().take(k).enumerate() {
            f.begin(&segments[slot], slot, self.scale);
        }
        let mut next = k;
        let mut live = k;
        while live > 0 {
            for f in flights.iter_mut().take(k) {
                if f.index == usize::MAX {
                    continue;
                }
                let (ray, (t_min, t_max)) = (&f.ray, f.span);
                let e = f.cur;
                let mut hit = false;
                if e & LEAF_ENTRY != 0 {
                    // The leaves of node `e` whose boxes the ray crosses (lane mask above bit
                    // 32), their packs hinted when the node was tested.
                    let n = &self.nodes[(e & 0xffff_ffff) as usize];
                    let mut leaves = ((e & !LEAF_ENTRY) >> 32) as u32;
                    while leaves != 0 && !hit {
                        let c = leaves.trailing_zeros() as usize;
                        leaves &= leaves - 1;
                        let first = n.child[c] as usize;
                        hit = self.packs[first..first + n.count[c] as usize]
                            .iter()
                            .any(|pack| pack.intersect(ray, t_min, t_max).0 != 0);
                    }
                } else {
                    let n = &self.nodes[e as usize];
                    let (_, mask) = ray.test(n, t_min, t_max);
                    // Inner children first, then the leaves on top (visited first).
                    let mut inner = mask;
                    while inner != 0 {
                        let c = inner.trailing_zeros() as usize;
                        inner &= inner - 1;
                        if n.count[c] == 0 {
                            f.stack[f.sp] = n.child[c] as u64;
                            f.sp += 1;
                            prefetch(&self.nodes[n.child[c] as usize]);
                        }
                    }
                    let mut leaves = 0u32;
                    let mut m = mask;
                    while m != 0 {
                        let c = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if n.count[c] > 0 {
                            leaves |= 1 << c;
                            let first = n.child[c] as usize;
                            for pack in &self.packs[first..first + n.count[c] as usize] {
                                prefetch_pack(pack);
                            }
                        }
                    }
                    if leaves != 0 {
                        f.stack[f.sp] = LEAF_ENTRY | (leaves as u64) << 32 | e;
                        f.sp += 1;
                    }
                }
                if !hit && f.sp > 0 {
                    f.sp -= 1;
                    f.cur = f.stack[f.sp];
                    continue;
                }
                // Done: the answer, and the slot to the next segment.
                out[f.index] = hit;
                if next < segments.len() {
                    f.begin(&segments[next], next, self.scale);
                    next += 1;
                } else {
                    f.index = usize::MAX;
                    live -= 1;
                }
            }
        }
    }

    /// The nearest triangle hit at a distance in (`t_min`, `t_max`); with `cull_back`, triangles
    /// seen from behind are ignored.
    pub fn closest(
        &self,
        o: Vec3,
        d: Vec3,
        t_min: f32,
        t_max: f32,
        cull_back: bool,
    ) -> Option<Hit> {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { self.closest_avx2(o, d, t_min, t_max, cull_back) };
        }
        self.closest_any_cpu(o, d, t_min, t_max, cull_back)
    }

    /// [`Bvh::closest`] compiled for AVX2/FMA/BMI, as [`Bvh::occluded_avx2`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn closest_avx2(
        &self,
        o: Vec3,
        d: Vec3,
        t_min: f32,
        t_max: f32,
        cull_back: bool,
    ) -> Option<Hit> {
        self.closest_any_cpu(o, d, t_min, t_max, cull_back)
    }

    #[inline(always)]
    fn closest_any_cpu(
        &self,
        o: Vec3,
        d: Vec3,
        t_min: f32,
        t_max: f32,
        cull_back: bool,
    ) -> Option<Hit> {
        if self.is_empty() {
            return None;
        }
        let scale = self.scale;
        let (o, t_min, t_max) = (o * scale, t_min * scale, t_max * scale);
        let (o, d) = (Vec3A::from(o), Vec3A::from(d));
        let ray = Ray4::new(o, d);
        let mut best: Option<Hit> = None;
        let mut t_best = t_max;
        let mut stack = [(0u32, 0f32); 96];
        let mut sp = 1usize;
        stack[0] = (0, t_min);
        while sp > 0 {
            sp -= 1;
            let (node, entry) = stack[sp];
            if entry > t_best {
                continue;
            }
            let n = &self.nodes[node as usize];
            let (near, mut mask) = ray.test(n, t_min, t_best);
            let mut inner = [(0u32, 0f32); W];
            let mut m = 0;
            while mask != 0 {
                let k = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if n.count[k] > 0 {
                    let first = n.child[k] as usize;
                    for pack in &self.packs[first..first + n.count[k] as usize] {
                        let (mut hits, t, u, v, front) = pack.intersect(&ray, t_min, t_best);
                        if cull_back {
                            hits &= front;
                        }
                        let (t, u, v) = (t.to_array(), u.to_array(), v.to_array());
                        while hits != 0 {
                            let l = hits.trailing_zeros() as usize;
                            hits &= hits - 1;
                            if t[l] < t_best {
                                t_best = t[l];
                                best = Some(Hit {
                                    t: t[l],
                                    triangle: pack.id[l],
                                    u: u[l],
                                    v: v[l],
                                    front: front & (1 << l) != 0,
                                });
                            }
                        }
                    }
                } else {
                    inner[m] = (n.child[k], near[k]);
                    m += 1;
                }
            }
            // Push far to near, so the nearest child is visited first.
            inner[..m].sort_unstable_by(|a, b| b.1.total_cmp(&a.1));
            for &c in &inner[..m] {
                if c.1 <= t_best {
                    stack[sp] = c;
                    sp += 1;
                    prefetch(&self.nodes[c.0 as usize]);
                }
            }
        }
        // Back to the caller's units (exact: a power of two).
        best.map(|h| Hit {
            t: h.t / scale,
            ..h
        })
    }

    /// Checks the invariants: every child box contains the boxes and triangles below it, every
    /// triangle is reachable exactly once, the depth fits the traversal stacks.
    pub fn validate(&self) -> Result<(), String> {
        if self.is_empty() {
            return Ok(());
        }
        let mut seen = vec![0u32; self.triangles];
        // (node, box the node must fit in, depth)
        let mut stack = vec![(0u32, None::<Aabb>, 0usize)];
        while let Some((i, outer, depth)) = stack.pop() {
            if depth > 60 {
                return Err(format!(
                    "node {i} is deeper than the traversal stacks allow"
                ));
            }
            let n = &self.nodes[i as usize];
            for k in 0..W {
                let b = Aabb {
                    lo: Vec3A::new(
                        n.lo[0][k / 4][k % 4],
                        n.lo[1][k / 4][k % 4],
                        n.lo[2][k / 4][k % 4],
                    ),
                    hi: Vec3A::new(
                        n.hi[0][k / 4][k % 4],
                        n.hi[1][k / 4][k % 4],
                        n.hi[2][k / 4][k % 4],
                    ),
                };
                let empty = b.lo.x > b.hi.x;
                if empty {
                    if n.count[k] != 0 {
                        return Err(format!("node {i} lane {k}: empty box with triangles"));
                    }
                    continue;
                }
                if let Some(o) = outer {
                    if !(o.lo.cmple(b.lo).all() && o.hi.cmpge(b.hi).all()) {
                        return Err(format!("node {i} lane {k}: box not inside its parent's"));
                    }
                }
                if n.count[k] > 0 {
                    let first = n.child[k] as usize;
                    for pack in &self.packs[first..first + n.count[k] as usize] {
                        for l in 0..4 {
                            if pack.id[l] == u32::MAX {
                                continue;
                            }
                            let at = |a: &[Vec4; 3]| Vec3A::new(a[0][l], a[1][l], a[2][l]);
                            let slack = 1e-5 * (1.0 + b.hi.abs().max(b.lo.abs()).max_element());
                            for p in pack.v.iter().map(at) {
                                if p.cmplt(b.lo - Vec3A::splat(slack)).any()
                                    || p.cmpgt(b.hi + Vec3A::splat(slack)).any()
                                {
                                    return Err(format!(
                                        "node {i} lane {k}: triangle {} outside the leaf box",
                                        pack.id[l]
                                    ));
                                }
                            }
                            match seen.get_mut(pack.id[l] as usize) {
                                Some(s) => *s += 1,
                                None => {
                                    return Err(format!(
                                        "node {i} lane {k}: triangle id {} out of range",
                                        pack.id[l]
                                    ))
                                }
                            }
                        }
                    }
                } else {
                    let c = n.child[k];
                    if c as usize >= self.nodes.len() || c <= i {
                        return Err(format!("node {i} lane {k}: invalid child {c}"));
                    }
                    stack.push((c, Some(b), depth + 1));
                }
            }
        }
        if let Some(k) = seen.iter().position(|&s| s != 1) {
            return Err(format!("triangle {k} is reachable {} times", seen[k]));
        }
        Ok(())
    }
}

/// Fills 8-wide node `slot` from binary node `b`: its children, expanded (largest box first)
/// until there are eight or only leaves are left.
fn collapse(
    bin: &BinaryBvh,
    b: usize,
    slot: usize,
    nodes: &mut Vec<Node8>,
    packs: &mut Vec<TriPack>,
) {
    let mut kids: Vec<usize> = if bin.nodes[b].count > 0 {
        vec![b]
    } else {
        vec![bin.nodes[b].first as usize, bin.nodes[b].first as usize + 1]
    };
    while kids.len() < W {
        let pick = kids
            .iter()
            .enumerate()
            .filter(|(_, &k)| bin.nodes[k].count == 0)
            .max_by(|x, y| area(&bin.nodes[*x.1].bounds).total_cmp(&area(&bin.nodes[*y.1].bounds)))
            .map(|(i, _)| i);
        let Some(i) = pick else { break };
        let k = kids.remove(i);
        kids.push(bin.nodes[k].first as usize);
        kids.push(bin.nodes[k].first as usize + 1);
    }
    // Smallest box first: occlusion traversal pops the last lane first, so the largest child
    // (the likeliest to hold an occluder) is visited first.
    kids.sort_by(|x, y| area(&bin.nodes[*x].bounds).total_cmp(&area(&bin.nodes[*y].bounds)));
    let mut node = EMPTY;
    let mut inner = Vec::new();
    for (lane, &k) in kids.iter().enumerate() {
        let bn = &bin.nodes[k];
        for axis in 0..3 {
            node.lo[axis][lane / 4][lane % 4] = bn.bounds.lo[axis];
            node.hi[axis][lane / 4][lane % 4] = bn.bounds.hi[axis];
        }
        if bn.count > 0 {
            node.child[lane] = packs.len() as u32;
            let range = bn.first as usize..(bn.first + bn.count) as usize;
            for chunk in range.collect::<Vec<_>>().chunks(4) {
                packs.push(pack(bin, chunk));
            }
            node.count[lane] = (packs.len() as u32) - node.child[lane];
        } else {
            let s = nodes.len();
            nodes.push(EMPTY);
            node.child[lane] = s as u32;
            inner.push((k, s));
        }
    }
    nodes[slot] = node;
    for (k, s) in inner {
        collapse(bin, k, s, nodes, packs);
    }
}

/// Packs up to four triangles (indices into `bin.tris`) into SoA lanes.
fn pack(bin: &BinaryBvh, tris: &[usize]) -> TriPack {
    let mut p = TriPack {
        v: [[Vec4::ZERO; 3]; 3],
        id: [u32::MAX; 4],
    };
    for (l, &t) in tris.iter().enumerate() {
        let tri = &bin.tris[t];
        for (i, vi) in tri.v.iter().enumerate() {
            for a in 0..3 {
                p.v[i][a][l] = vi[a];
            }
        }
        p.id[l] = bin.ids[t];
    }
    p
}

fn area(b: &Aabb) -> f32 {
    let d = (b.hi - b.lo).max(Vec3A::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The AVX2 builds of the traversals give the same answers, bit for bit, as the builds for
    /// any CPU (the same IEEE operations; Rust never fuses a multiply and an add by itself).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_builds_answer_the_same() {
        if !avx2() {
            return;
        }
        let mut rng = rand_pcg::Pcg32::seed_from_u64(5);
        let tris: Vec<[Vec3; 3]> = (0..2000)
            .map(|_| {
                let c = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 10.0;
                [0, 1, 2].map(|_| {
                    c + Vec3::new(rng.gen::<f32>(), rng.gen::<f32>(), rng.gen::<f32>()) - 0.5
                })
            })
            .collect();
        let bvh = Bvh::build(&tris);
        let mut hits = 0;
        for _ in 0..20_000 {
            let o = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 12.0 - Vec3::splat(1.0);
            let d = (Vec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5).normalize();
            let t_max = rng.gen::<f32>() * 15.0;
            // SAFETY: avx2() said the CPU has the features.
            let (occ, hit) = unsafe {
                (
                    bvh.occluded_avx2(o, d, 0.0, t_max),
                    bvh.closest_avx2(o, d, 0.0, t_max, false),
                )
            };
            assert_eq!(occ, bvh.occluded_any_cpu(o, d, 0.0, t_max));
            assert_eq!(hit, bvh.closest_any_cpu(o, d, 0.0, t_max, false));
            hits += hit.is_some() as u32;
        }
        assert!(hits > 1000, "the test must exercise hits: {hits}");
    }

    /// A batch gives every segment the single-ray answer, for batches shorter and longer
    /// than the rays in flight, with t_min > 0, on a scene with hits and misses (and on an
    /// empty one); interleaved or not (the scene is small: `occluded_batch` alone would not
    /// interleave), the AVX2 build and the build for any CPU alike.
    #[test]
    fn batches_answer_as_single_rays() {
        let mut rng = rand_pcg::Pcg32::seed_from_u64(9);
        let tris: Vec<[Vec3; 3]> = (0..3000)
            .map(|_| {
                let c = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 10.0;
                [0, 1, 2].map(|_| {
                    c + Vec3::new(rng.gen::<f32>(), rng.gen::<f32>(), rng.gen::<f32>()) - 0.5
                })
            })
            .collect();
        for bvh in [Bvh::build(&tris), Bvh::build(&[])] {
            let segments: Vec<Segment> = (0..5000)
                .map(|_| Segment {
                    o: Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 12.0 - Vec3::splat(1.0),
                    d: (Vec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5) * 4.0,
                    t_min: rng.gen::<f32>() * 0.2,
                    t_max: rng.gen::<f32>() * 4.0,
                })
                .collect();
            let single: Vec<bool> = segments
                .iter()
                .map(|s| bvh.occluded(s.o, s.d, s.t_min, s.t_max))
                .collect();
            let hits = single.iter().filter(|&&h| h).count();
            assert!(bvh.is_empty() || (hits > 500 && hits < 4500), "{hits} hits");
            let mut start = 0;
            for len in [0usize, 1, 3, 8, 9, 17, 1000].iter().cycle() {
                if start >= segments.len() {
                    break;
                }
                let end = (start + len).min(segments.len());
                let mut out = vec![!single[start]; end - start];
                bvh.occluded_batch(&segments[start..end], &mut out);
                assert_eq!(out, single[start..end], "batch {start}..{end}");
                for interleave in [false, true] {
                    let mut any = vec![!single[start]; end - start];
                    bvh.occluded_batch_any_cpu(&segments[start..end], &mut any, interleave);
                    assert_eq!(
                        any,
                        single[start..end],
                        "{start}..{end}, any CPU, {interleave}"
                    );
                    #[cfg(target_arch = "x86_64")]
                    if avx2() {
                        let mut avx = vec![!single[start]; end - start];
                        // SAFETY: avx2() said the CPU has the features.
                        unsafe {
                            bvh.occluded_batch_avx2(&segments[start..end], &mut avx, interleave)
                        };
                        assert_eq!(
                            avx,
                            single[start..end],
                            "{start}..{end}, AVX2, {interleave}"
                        );
                    }
                }
                start = end;
            }
        }
    }

    #[test]
    fn wide_matches_binary_and_validates() {
        let mut rng = rand_pcg::Pcg32::seed_from_u64(3);
        for n in [0usize, 1, 3, 5, 17, 3000] {
            let tris: Vec<[Vec3; 3]> = (0..n)
                .map(|_| {
                    let c = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 10.0;
                    [0, 1, 2].map(|_| {
                        c + Vec3::new(
                            rng.gen::<f32>() - 0.5,
                            rng.gen::<f32>() - 0.5,
                            rng.gen::<f32>() - 0.5,
                        )
                    })
                })
                .collect();
            let wide = Bvh::build(&tris);
            wide.validate().unwrap();
            let bin = BinaryBvh::build(&tris);
            for _ in 0..2000 {
                let o = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 12.0 - Vec3::splat(1.0);
                let d = Vec3::new(
                    rng.gen::<f32>() - 0.5,
                    rng.gen::<f32>() - 0.5,
                    rng.gen::<f32>() - 0.5,
                )
                .normalize();
                let t_max = rng.gen::<f32>() * 15.0;
                assert_eq!(
                    wide.occluded(o, d, 0.0, t_max),
                    bin.occluded(o, d, 0.0, t_max)
                );
                let (a, b) = (
                    wide.closest(o, d, 0.0, t_max, false),
                    bin.closest(o, d, 0.0, t_max, false),
                );
                assert_eq!(a.map(|h| h.triangle), b.map(|h| h.triangle));
            }
        }
    }
}
