//! Welding patch corners into shared nodes, and anchoring T-junction nodes.
//!
//! Both take time linear in the number of patches, whatever the patch size `h` is (it was
//! the search-grid size once: at a budget below one patch per polygon `h` is twice the scene
//! diagonal, every node fell into one cell and anchoring took minutes).
//!
//! * Welding is sequential, because a corner joins the *first* earlier node within the weld
//!   distance `eps` in a fixed scan order, so the nodes depend on that order. It is hashed:
//!   nodes are kept in cells of `4 eps` (cell -> first and last node, a linked list in node
//!   order, so no allocation per cell), and of the 3 x 3 x 3 cells around a corner only those
//!   a point within `eps` can lie in are looked at, in the order of the full scan, so the
//!   first match is the one the full scan finds. The cell table (FxHash) sits behind an
//!   occupancy bitset and a small cache of recent cells, because the time goes into memory
//!   misses on a large table. What does not depend on other patches (area, normal, texture
//!   mean) is computed in parallel first.
//! * T-junctions: every patch edge goes into a grid whose cells are the power of two at or
//!   above its extent (so it lies in at most 2 x 2 x 2 of them), one grid level per power;
//!   each node, in parallel, looks in its own cell of every level for edges passing within
//!   `eps`. The hits are then ordered as the former search (patch by patch, edge by edge)
//!   found them, so the anchors and T-vertices do not depend on the grid or thread count.

use super::{Node, Patch, PatchMesh, RawPatch};
use crate::geom::{self, polygon_area_vector};
use crate::scene::Scene;
use glam::DVec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;

/// Cosine of the crease angle: patches whose planes differ by less than this share nodes
/// (smooth shading across a tessellated curved surface), sharper edges keep separate nodes.
const CREASE_COS: f64 = 0.94;

/// End of a linked list of nodes.
const NONE: u32 = u32::MAX;

/// A T-junction node whose value is interpolated along the coarse edge `a`-`b` at `t`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Anchor {
    /// The T-node.
    pub node: u32,
    /// Edge start node.
    pub a: u32,
    /// Edge end node.
    pub b: u32,
    /// Position of the node along the edge, in (0, 1).
    pub t: f64,
}

type Cell = (i64, i64, i64);

/// Cell key -> dense cell index, with a small direct-mapped cache in front: consecutive
/// patches lie side by side, so most lookups hit a cell that was just looked at, and the cache
/// (negative answers too) saves the miss into a large table that costs most of the time.
struct CellMap<K> {
    map: FxHashMap<K, u32>,
    /// (key, index or NONE for absent); None: slot unused.
    cache: Vec<Option<(K, u32)>>,
    /// A bit per hash value of the cells present (a one-hash Bloom filter, 1 MiB): most
    /// looked-at cells are empty neighbours, answered here without touching the table.
    occupied: Vec<u64>,
}

const CACHE_BITS: u32 = 14;
const OCCUPIED_BITS: u32 = 23;

impl<K: Copy + Eq + std::hash::Hash> CellMap<K> {
    fn new() -> Self {
        CellMap {
            map: FxHashMap::default(),
            cache: vec![None; 1 << CACHE_BITS],
            occupied: vec![0; 1 << (OCCUPIED_BITS - 6)],
        }
    }

    /// The cache slot and the occupancy bit of `k`.
    fn slot(k: &K) -> (usize, usize) {
        use std::hash::{BuildHasher, BuildHasherDefault};
        let h = BuildHasherDefault::<rustc_hash::FxHasher>::default().hash_one(k);
        (
            (h >> (64 - CACHE_BITS)) as usize,
            (h & ((1 << OCCUPIED_BITS) - 1)) as usize,
        )
    }

    /// The index of `k`'s cell, if it has one.
    fn get(&mut self, k: K) -> Option<u32> {
        let (s, bit) = Self::slot(&k);
        if self.occupied[bit >> 6] & (1 << (bit & 63)) == 0 {
            return None;
        }
        if let Some((c, i)) = self.cache[s] {
            if c == k {
                return (i != NONE).then_some(i);
            }
        }
        let i = self.map.get(&k).copied();
        self.cache[s] = Some((k, i.unwrap_or(NONE)));
        i
    }

    /// The index of `k`'s cell, given the next index (`len`) when it is new.
    fn get_or_insert(&mut self, k: K, len: u32) -> u32 {
        let (s, bit) = Self::slot(&k);
        if let Some((c, i)) = self.cache[s] {
            if c == k && i != NONE {
                return i;
            }
        }
        self.occupied[bit >> 6] |= 1 << (bit & 63);
        let i = *self.map.entry(k).or_insert(len);
        self.cache[s] = Some((k, i));
        i
    }
}

fn cell(p: DVec3, size: f64) -> Cell {
    (
        floor_i64(p.x / size),
        floor_i64(p.y / size),
        floor_i64(p.z / size),
    )
}

/// `v.floor() as i64` (saturating, NaN to 0) without the call into libm that `floor` is on
/// the baseline x86-64 target (no SSE4.1): it was a tenth of the welding time.
#[inline]
fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v && t != i64::MIN {
        t - 1
    } else {
        t
    }
}

pub(super) fn weld(scene: &Scene, raw: Vec<RawPatch>, h: f64, diag: f64) -> PatchMesh {
    let eps = 1e-6 * diag.max(1e-30);
    // Everything but the corner nodes depends on the patch alone: in parallel, in order;
    // a patch without area comes back with no corners (n = 0) and is dropped after welding.
    let mut patches: Vec<Patch> = raw.par_iter().map(|r| make_patch(scene, r)).collect();
    let mut nodes: Vec<Node> = Vec::new();
    let mut grid = WeldGrid {
        size: eps * 4.0,
        cells: CellMap::new(),
        ends: Vec::new(),
        next: Vec::new(),
    };
    for (p, r) in patches.iter_mut().zip(&raw) {
        if p.n == 0 {
            continue;
        }
        for (k, &x) in r.p.iter().enumerate() {
            p.corners[k] = grid.find_or_add(&mut nodes, x, p.normal, p.material, eps);
        }
    }
    patches.retain(|p| p.n != 0);
    drop(grid);
    drop(raw);
    // Node normals: area-weighted mean of the sharing patches.
    let mut nsum = vec![DVec3::ZERO; nodes.len()];
    for p in &patches {
        for &c in &p.corners[..p.n as usize] {
            nsum[c as usize] += p.normal * p.area;
        }
    }
    for (n, s) in nodes.iter_mut().zip(nsum) {
        n.normal = s.try_normalize().unwrap_or(n.normal);
    }
    let anchors = find_anchors(&nodes, &patches, h, eps);
    PatchMesh {
        direct: Vec::new(),
        exposure: Vec::new(),
        front_patches: patches.len(),
        patches,
        nodes,
        anchors,
        patch_size: h,
    }
}

/// The patch of `r` with its corners still unset; no corners (n = 0) when it has no area.
fn make_patch(scene: &Scene, r: &RawPatch) -> Patch {
    let av = polygon_area_vector(&r.p);
    let area = av.length();
    if !(area > 0.0) {
        return Patch {
            corners: [0; 4],
            n: 0,
            polygon: 0,
            group: 0,
            material: 0,
            area: 0.0,
            normal: DVec3::ZERO,
            centroid: DVec3::ZERO,
            rho: DVec3::ZERO,
            emission: DVec3::ZERO,
            uv: None,
        };
    }
    let normal = av / area;
    let poly = &scene.polygons[r.polygon];
    let mat = &scene.materials[poly.material];
    let mut rho = mat.rho;
    if let (Some(tex), Some(uv)) = (&mat.texture, &r.uv) {
        // The product stays below 1 because both factors are.
        rho *= tex.mean_over(uv);
    }
    let centroid = r.p.iter().copied().sum::<DVec3>() / r.p.len() as f64;
    Patch {
        corners: [0u32; 4],
        n: r.p.len() as u8,
        polygon: r.polygon as u32,
        group: poly.group as u32,
        material: poly.material as u32,
        area,
        normal,
        centroid,
        rho,
        emission: mat.emission,
        uv: r.uv.as_ref().filter(|t| t.len() == r.p.len()).map(|t| {
            let mut c = [glam::DVec2::ZERO; 4];
            c[..t.len()].copy_from_slice(t);
            c
        }),
    }
}

/// Nodes by cell of `size` (4 eps): cell -> index -> (first, last) node, `next[node]` the node
/// after it in its cell, in node order.
struct WeldGrid {
    size: f64,
    cells: CellMap<Cell>,
    ends: Vec<(u32, u32)>,
    next: Vec<u32>,
}

impl WeldGrid {
    /// The first node in the 3 x 3 x 3 cells around `p` (x, y, z from -1 to 1, nodes in
    /// order) on `material` within `eps` with a normal within the crease angle; else a new one.
    fn find_or_add(
        &mut self,
        nodes: &mut Vec<Node>,
        p: DVec3,
        normal: DVec3,
        material: u32,
        eps: f64,
    ) -> u32 {
        let c = cell(p, self.size);
        let (rx, ry, rz) = (
            self.reach(p.x, c.0, eps),
            self.reach(p.y, c.1, eps),
            self.reach(p.z, c.2, eps),
        );
        for dx in rx.0..=rx.1 {
            for dy in ry.0..=ry.1 {
                for dz in rz.0..=rz.1 {
                    let key = (
                        c.0.wrapping_add(dx),
                        c.1.wrapping_add(dy),
                        c.2.wrapping_add(dz),
                    );
                    let Some(ci) = self.cells.get(key) else {
                        continue;
                    };
                    let mut id = self.ends[ci as usize].0;
                    while id != NONE {
                        let n = &nodes[id as usize];
                        if n.material == material
                            && n.normal.dot(normal) > CREASE_COS
                            && (n.position - p).length() <= eps
                        {
                            return id;
                        }
                        id = self.next[id as usize];
                    }
                }
            }
        }
        let id = nodes.len() as u32;
        nodes.push(Node {
            position: p,
            normal,
            material,
        });
        self.next.push(NONE);
        let len = self.ends.len() as u32;
        let ci = self.cells.get_or_insert(c, len);
        if ci == len {
            self.ends.push((id, id));
        } else {
            let last = self.ends[ci as usize].1;
            self.next[last as usize] = id;
            self.ends[ci as usize].1 = id;
        }
        id
    }

    /// Of the cells `c - 1, c, c + 1` along one axis (`c` the cell of `x`), the range that a
    /// node within `eps` of `x` can lie in. A node in cell `c - 1` has `n / size < c <=
    /// (x - m) / size`, so `n < x - m` (division and floor are monotone): with the margin `m`
    /// above `eps` by more than the rounding of the subtraction and of the distance, it is
    /// farther than `eps` and the full scan would not have taken it either.
    fn reach(&self, x: f64, c: i64, eps: f64) -> (i64, i64) {
        let m = eps * (1.0 + 1e-6) + 8e-15 * x.abs();
        let lo = if floor_i64((x - m) / self.size) >= c {
            0
        } else {
            -1
        };
        let hi = if floor_i64((x + m) / self.size) <= c {
            0
        } else {
            1
        };
        (lo, hi)
    }
}

/// A node strictly inside a patch edge.
#[derive(Clone, Copy)]
struct Hit {
    patch: u32,
    /// Edge k: corners k -> k + 1.
    k: u8,
    node: u32,
    /// Position along the edge, in (0, 1).
    t: f64,
    /// Squared edge length.
    len2: f64,
}

/// Grid level: cells of 2^level (a power of two, so cell indices are exact).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
struct Key(i32, i64, i64, i64);

/// Patch edges (`4 patch + k`) by cell, several levels; see the module doc.
struct EdgeGrid<'a> {
    nodes: &'a [Node],
    patches: &'a [Patch],
    /// The former search grid's cell size (2 h): it limited which nodes an edge saw.
    size: f64,
    eps: f64,
    any_material: bool,
    /// Levels in use and 2^-level.
    levels: Vec<(i32, f64)>,
    cells: CellMap<Key>,
    /// Cell i's first entry; an entry is (edge, its corners a and b, next entry of the same
    /// cell or NONE): the corners inline, so that a node's own edges (most of what it meets)
    /// are passed over without loading their patch.
    head: Vec<u32>,
    entries: Vec<[u32; 4]>,
    /// Edges whose extent is not finite: checked against every node.
    wide: Vec<u32>,
}

/// The smallest `e` with `2^e >= x` (x positive and finite), within -1000..=1000: from the
/// exponent bits (no libm `log2` and `ceil`).
fn level_of(x: f64) -> i32 {
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    let e = if exp == 0 {
        -1022 // subnormal: below 2^-1022
    } else if bits & ((1u64 << 52) - 1) == 0 {
        exp - 1023
    } else {
        exp - 1022
    };
    e.clamp(-1000, 1000)
}

/// 2^e for e in the normal range of f64.
fn pow2(e: i32) -> f64 {
    f64::from_bits(((e + 1023) as u64) << 52)
}

impl<'a> EdgeGrid<'a> {
    fn new(nodes: &'a [Node], patches: &'a [Patch], h: f64, eps: f64, any_material: bool) -> Self {
        // Edge boxes: `eps` plus rounding slack around the edge (a node that passes the test
        // of `hit` lies inside), the level whose cells are at least as large, the cell range.
        struct EdgeBox {
            edge: u32,
            a: u32,
            b: u32,
            level: i32,
            lo: [i64; 3],
            hi: [i64; 3],
        }
        // In chunks of patches (an indexed collect: no merging of unindexed pieces).
        const CHUNK: usize = 4096;
        let boxes: Vec<Vec<EdgeBox>> = patches
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(ci, chunk)| {
                let mut out = Vec::with_capacity(chunk.len() * 4);
                for (j, p) in chunk.iter().enumerate() {
                    let pi = ci * CHUNK + j;
                    let n = p.n as usize;
                    for k in 0..n {
                        let (a, b) = (p.corners[k], p.corners[(k + 1) % n]);
                        let (pa, pb) = (nodes[a as usize].position, nodes[b as usize].position);
                        if !((pb - pa).length_squared() > 0.0) {
                            continue;
                        }
                        let big = pa.abs().max(pb.abs()).max_element();
                        let m = DVec3::splat(eps * (1.0 + 1e-6) + 8e-15 * big);
                        let (lo, hi) = (pa.min(pb) - m, pa.max(pb) + m);
                        let extent = (hi - lo).max_element();
                        let edge = (4 * pi + k) as u32;
                        if !extent.is_finite() {
                            out.push(EdgeBox {
                                edge,
                                a,
                                b,
                                level: i32::MAX,
                                lo: [0; 3],
                                hi: [0; 3],
                            });
                            continue;
                        }
                        let level = level_of(extent);
                        let s = pow2(-level);
                        let (l, u) = (lo * s, hi * s);
                        out.push(EdgeBox {
                            edge,
                            a,
                            b,
                            level,
                            lo: [floor_i64(l.x), floor_i64(l.y), floor_i64(l.z)],
                            hi: [floor_i64(u.x), floor_i64(u.y), floor_i64(u.z)],
                        });
                    }
                }
                out
            })
            .collect();
        // One pass in edge order; a cell's entries are a linked list (their order does not
        // matter: hits are ordered at the end).
        let mut cells = CellMap::new();
        let mut head: Vec<u32> = Vec::new();
        let mut entries: Vec<[u32; 4]> = Vec::with_capacity(patches.len() * 8);
        let mut wide = Vec::new();
        let mut levels: Vec<i32> = Vec::new();
        for b in boxes.iter().flatten() {
            if b.level == i32::MAX {
                wide.push(b.edge);
                continue;
            }
            if !levels.contains(&b.level) {
                levels.push(b.level);
            }
            for x in b.lo[0]..=b.hi[0] {
                for y in b.lo[1]..=b.hi[1] {
                    for z in b.lo[2]..=b.hi[2] {
                        let len = head.len() as u32;
                        let i = cells.get_or_insert(Key(b.level, x, y, z), len);
                        if i == len {
                            head.push(NONE);
                        }
                        entries.push([b.edge, b.a, b.b, head[i as usize]]);
                        head[i as usize] = (entries.len() - 1) as u32;
                    }
                }
            }
        }
        drop(boxes);
        levels.sort_unstable();
        EdgeGrid {
            nodes,
            patches,
            size: 2.0 * h,
            eps,
            any_material,
            levels: levels.into_iter().map(|l| (l, pow2(-l))).collect(),
            cells,
            head,
            entries,
            wide,
        }
    }

    /// Pushes the edges node `c` lies strictly inside to `out`.
    fn hits_at(&self, c: u32, out: &mut Vec<Hit>) {
        let pos = self.nodes[c as usize].position;
        for &(level, s) in &self.levels {
            let q = pos * s;
            let Some(&i) =
                self.cells
                    .map
                    .get(&Key(level, floor_i64(q.x), floor_i64(q.y), floor_i64(q.z)))
            else {
                continue;
            };
            let mut j = self.head[i as usize];
            while j != NONE {
                let [e, a, b, next] = self.entries[j as usize];
                if c != a && c != b {
                    self.test(e, c, out);
                }
                j = next;
            }
        }
        for &e in &self.wide {
            self.test(e, c, out);
        }
    }

    /// The test of the former search, which looked at the nodes in the cells of `2 h`
    /// overlapping the edge's box grown by `eps`, so that limit is kept too.
    fn test(&self, e: u32, c: u32, out: &mut Vec<Hit>) {
        let (pi, k) = ((e / 4) as usize, (e % 4) as usize);
        let p = &self.patches[pi];
        let n = p.n as usize;
        let (a, b) = (p.corners[k], p.corners[(k + 1) % n]);
        if c == a || c == b {
            return;
        }
        let (pa, pb) = (
            self.nodes[a as usize].position,
            self.nodes[b as usize].position,
        );
        let node = &self.nodes[c as usize];
        let any = self.any_material;
        if (!any && node.material != p.material)
            || node.normal.dot(p.normal).abs() <= CREASE_COS
            || (any && node.position == pa)
            || (any && node.position == pb)
        {
            return;
        }
        let d = pb - pa;
        let len2 = d.length_squared();
        let t = (node.position - pa).dot(d) / len2;
        // Written so that a NaN t is refused too.
        if !(t > 1e-9 && t < 1.0 - 1e-9) {
            return;
        }
        if (pa + d * t - node.position).length() > self.eps {
            return;
        }
        let eps = DVec3::splat(self.eps);
        let (lo, hi) = (
            cell(pa.min(pb) - eps, self.size),
            cell(pa.max(pb) + eps, self.size),
        );
        let q = cell(node.position, self.size);
        if q.0 < lo.0 || q.0 > hi.0 || q.1 < lo.1 || q.1 > hi.1 || q.2 < lo.2 || q.2 > hi.2 {
            return;
        }
        out.push(Hit {
            patch: pi as u32,
            k: k as u8,
            node: c,
            t,
            len2,
        });
    }
}

/// Nodes inside patch edges, of any material (a light's edge against the ceiling too), for
/// exporters that must close the cracks a T-junction leaves in a rasterized mesh:
/// `(patch, edge k, t along the edge, node)`, sorted, one per position.
pub(crate) fn t_vertices(mesh: &super::PatchMesh) -> Vec<(u32, u8, f64, u32)> {
    let (lo, hi) = geom::bounds(mesh.nodes.iter().map(|n| n.position));
    let eps = 1e-6 * (hi - lo).length().max(1e-30);
    let grid = EdgeGrid::new(&mesh.nodes, &mesh.patches, mesh.patch_size, eps, true);
    let hits: Vec<Hit> = (0..mesh.nodes.len() as u32)
        .into_par_iter()
        .flat_map_iter(|c| {
            let mut v = Vec::new();
            grid.hits_at(c, &mut v);
            v
        })
        .collect();
    // The former search's order: patch, edge, t; at equal t (nodes of several materials at
    // one point) its cell of 2 h, x, y, z, then node order.
    let size = grid.size;
    let mut keyed: Vec<(Hit, Cell)> = hits
        .into_iter()
        .map(|h| (h, cell(mesh.nodes[h.node as usize].position, size)))
        .collect();
    keyed.par_sort_unstable_by(|(x, cx), (y, cy)| {
        (x.patch, x.k)
            .cmp(&(y.patch, y.k))
            .then(x.t.total_cmp(&y.t))
            .then(cx.cmp(cy))
            .then(x.node.cmp(&y.node))
    });
    let mut out: Vec<(u32, u8, f64, u32)> = keyed
        .into_iter()
        .map(|(h, _)| (h.patch, h.k, h.t, h.node))
        .collect();
    // Nodes of several materials at one point of an edge: one vertex.
    out.dedup_by(|x, y| x.0 == y.0 && x.1 == y.1 && (x.2 - y.2).abs() < 1e-9);
    out
}

/// Finds nodes that lie inside an edge of a patch they are not a corner of.
fn find_anchors(nodes: &[Node], patches: &[Patch], h: f64, eps: f64) -> Vec<Anchor> {
    let grid = EdgeGrid::new(nodes, patches, h, eps, false);
    // Per node the longest edge wins; of equally long ones the first by patch and edge (the
    // former search's order).
    let mut anchors: Vec<(f64, Anchor)> = (0..nodes.len() as u32)
        .into_par_iter()
        .filter_map(|c| {
            let mut v = Vec::new();
            grid.hits_at(c, &mut v);
            let best = v.iter().copied().reduce(|x, y| {
                if y.len2 > x.len2 || (y.len2 == x.len2 && (y.patch, y.k) < (x.patch, x.k)) {
                    y
                } else {
                    x
                }
            })?;
            let p = &patches[best.patch as usize];
            let n = p.n as usize;
            let k = best.k as usize;
            Some((
                best.len2,
                Anchor {
                    node: c,
                    a: p.corners[k],
                    b: p.corners[(k + 1) % n],
                    t: best.t,
                },
            ))
        })
        .collect();
    // Coarsest edges first, so an anchored edge end is final before it is used; ties by node
    // index keep the order deterministic.
    anchors.par_sort_unstable_by(|x, y| y.0.total_cmp(&x.0).then(x.1.node.cmp(&y.1.node)));
    anchors.into_iter().map(|(_, a)| a).collect()
}
