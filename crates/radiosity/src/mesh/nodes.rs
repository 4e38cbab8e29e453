//! Welding patch corners into shared nodes, and anchoring T-junction nodes.
//!
//! Both take time linear in the number of patches, whatever the patch size `h` is (it was
//! the search-grid size once: at a budget below one patch per polygon `h` is twice the scene
//! diagonal, every node fell into one cell and anchoring took minutes).
//!
//! * Welding is sequential, because a corner joins the *first* earlier node within the weld
//!   distance `eps` in a fixed scan order, so the nodes depend on that order. It is hashed:
//!   nodes are kept in cells of `4 eps` (FxHash map to the first and last node of a cell,
//!   a linked list in node order, so no allocation per cell), and of the 3 x 3 x 3 cells
//!   around a corner only those a point within `eps` can lie in are looked at, in the order
//!   of the full scan, so the first match is the one the full scan finds.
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

fn cell(p: DVec3, size: f64) -> Cell {
    let q = (p / size).floor();
    (q.x as i64, q.y as i64, q.z as i64)
}

pub(super) fn weld(scene: &Scene, raw: Vec<RawPatch>, h: f64, diag: f64) -> PatchMesh {
    let eps = 1e-6 * diag.max(1e-30);
    // Everything but the corner nodes depends on the patch alone: in parallel, in order.
    let (kept, mut patches): (Vec<usize>, Vec<Patch>) = raw
        .par_iter()
        .enumerate()
        .filter_map(|(i, r)| Some((i, make_patch(scene, r)?)))
        .unzip();
    let mut nodes: Vec<Node> = Vec::new();
    let mut grid = WeldGrid {
        size: eps * 4.0,
        cells: FxHashMap::default(),
        next: Vec::new(),
    };
    for (p, &i) in patches.iter_mut().zip(&kept) {
        for (k, &x) in raw[i].p.iter().enumerate() {
            p.corners[k] = grid.find_or_add(&mut nodes, x, p.normal, p.material, eps);
        }
    }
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
        front_patches: patches.len(),
        patches,
        nodes,
        anchors,
        patch_size: h,
    }
}

/// The patch of `r` with its corners still unset; None when it has no area.
fn make_patch(scene: &Scene, r: &RawPatch) -> Option<Patch> {
    let av = polygon_area_vector(&r.p);
    let area = av.length();
    if !(area > 0.0) {
        return None;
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
    Some(Patch {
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
    })
}

/// Nodes by cell of `size` (4 eps): cell -> (first, last) node, `next[node]` the node after
/// it in its cell, in node order.
struct WeldGrid {
    size: f64,
    cells: FxHashMap<Cell, (u32, u32)>,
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
                    let Some(&(mut id, _)) = self.cells.get(&key) else {
                        continue;
                    };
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
        match self.cells.entry(c) {
            std::collections::hash_map::Entry::Occupied(mut e) => {
                let last = e.get().1;
                self.next[last as usize] = id;
                e.get_mut().1 = id;
            }
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert((id, id));
            }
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
        let lo = if ((x - m) / self.size).floor() as i64 >= c {
            0
        } else {
            -1
        };
        let hi = if ((x + m) / self.size).floor() as i64 <= c {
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
    cells: FxHashMap<Key, u32>,
    /// Cell i's edges: `items[start[i]..start[i + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
    /// Edges whose extent is not finite: checked against every node.
    wide: Vec<u32>,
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
            level: i32,
            lo: [i64; 3],
            hi: [i64; 3],
        }
        let boxes: Vec<Option<EdgeBox>> = patches
            .par_iter()
            .enumerate()
            .flat_map_iter(|(pi, p)| {
                let n = p.n as usize;
                (0..n).map(move |k| {
                    let (a, b) = (p.corners[k], p.corners[(k + 1) % n]);
                    let (pa, pb) = (nodes[a as usize].position, nodes[b as usize].position);
                    if !((pb - pa).length_squared() > 0.0) {
                        return None;
                    }
                    let big = pa.abs().max(pb.abs()).max_element();
                    let m = DVec3::splat(eps * (1.0 + 1e-6) + 8e-15 * big);
                    let (lo, hi) = (pa.min(pb) - m, pa.max(pb) + m);
                    let extent = (hi - lo).max_element();
                    let edge = (4 * pi + k) as u32;
                    if !extent.is_finite() {
                        return Some(EdgeBox {
                            edge,
                            level: i32::MAX,
                            lo: [0; 3],
                            hi: [0; 3],
                        });
                    }
                    let mut level = (extent.log2().ceil() as i32).clamp(-1000, 1000);
                    if pow2(level) < extent {
                        level += 1;
                    }
                    let s = pow2(-level);
                    let (l, u) = ((lo * s).floor(), (hi * s).floor());
                    Some(EdgeBox {
                        edge,
                        level,
                        lo: [l.x as i64, l.y as i64, l.z as i64],
                        hi: [u.x as i64, u.y as i64, u.z as i64],
                    })
                })
            })
            .collect();
        let mut cells: FxHashMap<Key, u32> = FxHashMap::default();
        let mut count: Vec<u32> = Vec::new();
        let mut slot: Vec<u32> = Vec::with_capacity(boxes.len() * 2);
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
                        let next = count.len() as u32;
                        let i = *cells.entry(Key(b.level, x, y, z)).or_insert(next);
                        if i == next {
                            count.push(0);
                        }
                        count[i as usize] += 1;
                        slot.push(i);
                    }
                }
            }
        }
        let mut start = Vec::with_capacity(count.len() + 1);
        let mut total = 0u32;
        start.push(0);
        for c in &count {
            total += c;
            start.push(total);
        }
        // Fill each cell's run in edge order (the runs' order does not matter: hits are
        // ordered at the end).
        let mut fill = start[..count.len()].to_vec();
        let mut items = vec![0u32; total as usize];
        let mut s = slot.iter();
        for b in boxes.iter().flatten() {
            if b.level == i32::MAX {
                continue;
            }
            let cells_of = (b.hi[0] - b.lo[0] + 1) * (b.hi[1] - b.lo[1] + 1) * (b.hi[2] - b.lo[2] + 1);
            for _ in 0..cells_of {
                let i = *s.next().expect("one slot per cell") as usize;
                items[fill[i] as usize] = b.edge;
                fill[i] += 1;
            }
        }
        levels.sort_unstable();
        EdgeGrid {
            nodes,
            patches,
            size: 2.0 * h,
            eps,
            any_material,
            levels: levels.into_iter().map(|l| (l, pow2(-l))).collect(),
            cells,
            start,
            items,
            wide,
        }
    }

    /// Pushes the edges node `c` lies strictly inside to `out`.
    fn hits_at(&self, c: u32, out: &mut Vec<Hit>) {
        let pos = self.nodes[c as usize].position;
        for &(level, s) in &self.levels {
            let q = (pos * s).floor();
            let Some(&i) = self
                .cells
                .get(&Key(level, q.x as i64, q.y as i64, q.z as i64))
            else {
                continue;
            };
            let run = &self.items[self.start[i as usize] as usize..self.start[i as usize + 1] as usize];
            for &e in run {
                self.test(e, c, out);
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
