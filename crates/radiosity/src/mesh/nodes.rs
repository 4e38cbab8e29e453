//! Welding patch corners into shared nodes, and anchoring T-junction nodes.

use super::{Node, Patch, PatchMesh, RawPatch};
use crate::geom::{self, polygon_area_vector};
use crate::scene::Scene;
use glam::DVec3;
use std::collections::HashMap;

/// Cosine of the crease angle: patches whose planes differ by less than this share nodes
/// (smooth shading across a tessellated curved surface), sharper edges keep separate nodes.
const CREASE_COS: f64 = 0.94;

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
    let mut nodes: Vec<Node> = Vec::new();
    let mut grid: HashMap<Cell, Vec<u32>> = HashMap::new();
    let mut patches = Vec::with_capacity(raw.len());
    for r in raw {
        let av = polygon_area_vector(&r.p);
        let area = av.length();
        if !(area > 0.0) {
            continue;
        }
        let normal = av / area;
        let poly = &scene.polygons[r.polygon];
        let mat = &scene.materials[poly.material];
        let mut rho = mat.rho;
        if let (Some(tex), Some(uv)) = (&mat.texture, &r.uv) {
            // The product stays below 1 because both factors are.
            rho *= tex.mean_over(uv);
        }
        let mut corners = [0u32; 4];
        for (k, p) in r.p.iter().enumerate() {
            corners[k] = find_or_add(&mut nodes, &mut grid, *p, normal, poly.material as u32, eps);
        }
        let centroid = r.p.iter().copied().sum::<DVec3>() / r.p.len() as f64;
        patches.push(Patch {
            corners,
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
        });
    }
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

fn find_or_add(
    nodes: &mut Vec<Node>,
    grid: &mut HashMap<Cell, Vec<u32>>,
    p: DVec3,
    normal: DVec3,
    material: u32,
    eps: f64,
) -> u32 {
    let c = cell(p, eps * 4.0);
    for dx in -1..=1 {
        for dy in -1..=1 {
            for dz in -1..=1 {
                if let Some(list) = grid.get(&(c.0 + dx, c.1 + dy, c.2 + dz)) {
                    for &id in list {
                        let n = &nodes[id as usize];
                        if n.material == material
                            && n.normal.dot(normal) > CREASE_COS
                            && (n.position - p).length() <= eps
                        {
                            return id;
                        }
                    }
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
    grid.entry(c).or_default().push(id);
    id
}

/// Calls `hit(patch, edge k, a, b, node, t, |b - a|^2)` for every node that lies strictly
/// inside edge k (corners a -> b) of a patch it is not a corner of, on the same material and
/// plane: the T-junctions.
fn edge_hits(
    nodes: &[Node],
    patches: &[Patch],
    h: f64,
    eps: f64,
    any_material: bool,
    mut hit: impl FnMut(usize, usize, u32, u32, u32, f64, f64),
) {
    let size = 2.0 * h;
    let mut grid: HashMap<Cell, Vec<u32>> = HashMap::new();
    for (i, n) in nodes.iter().enumerate() {
        grid.entry(cell(n.position, size))
            .or_default()
            .push(i as u32);
    }
    for (pi, p) in patches.iter().enumerate() {
        let n = p.n as usize;
        for k in 0..n {
            let (a, b) = (p.corners[k], p.corners[(k + 1) % n]);
            let (pa, pb) = (nodes[a as usize].position, nodes[b as usize].position);
            let d = pb - pa;
            let len2 = d.length_squared();
            // A zero-length edge has no inside. It occurs where a sliver thinner than the weld
            // distance has two corners welded into one node (Sibenik has one); t below would be
            // 0 / 0 = NaN, which passes every test after it, and the NaN anchor made that
            // node's interpolated value NaN: black blotches in the gather's image.
            if !(len2 > 0.0) {
                continue;
            }
            let (lo, hi) = (
                cell(pa.min(pb) - DVec3::splat(eps), size),
                cell(pa.max(pb) + DVec3::splat(eps), size),
            );
            for x in lo.0..=hi.0 {
                for y in lo.1..=hi.1 {
                    for z in lo.2..=hi.2 {
                        let Some(list) = grid.get(&(x, y, z)) else {
                            continue;
                        };
                        for &c in list {
                            if c == a || c == b {
                                continue;
                            }
                            let node = &nodes[c as usize];
                            if (!any_material && node.material != p.material)
                                || node.normal.dot(p.normal).abs() <= CREASE_COS
                                || (any_material && node.position == pa)
                                || (any_material && node.position == pb)
                            {
                                continue;
                            }
                            let t = (node.position - pa).dot(d) / len2;
                            // Written so that a NaN t is refused too.
                            if !(t > 1e-9 && t < 1.0 - 1e-9) {
                                continue;
                            }
                            if (pa + d * t - node.position).length() > eps {
                                continue;
                            }
                            hit(pi, k, a, b, c, t, len2);
                        }
                    }
                }
            }
        }
    }
}

/// Nodes inside patch edges, of any material (a light's edge against the ceiling too), for
/// exporters that must close the cracks a T-junction leaves in a rasterized mesh:
/// `(patch, edge k, t along the edge, node)`, sorted, one per position.
pub(crate) fn t_vertices(mesh: &super::PatchMesh) -> Vec<(u32, u8, f64, u32)> {
    let (lo, hi) = geom::bounds(mesh.nodes.iter().map(|n| n.position));
    let eps = 1e-6 * (hi - lo).length().max(1e-30);
    let mut out = Vec::new();
    edge_hits(
        &mesh.nodes,
        &mesh.patches,
        mesh.patch_size,
        eps,
        true,
        |p, k, _, _, node, t, _| {
            out.push((p as u32, k as u8, t, node));
        },
    );
    out.sort_by(|x, y| (x.0, x.1).cmp(&(y.0, y.1)).then(x.2.total_cmp(&y.2)));
    // Nodes of several materials at one point of an edge: one vertex.
    out.dedup_by(|x, y| x.0 == y.0 && x.1 == y.1 && (x.2 - y.2).abs() < 1e-9);
    out
}

/// Finds nodes that lie inside an edge of a patch they are not a corner of.
fn find_anchors(nodes: &[Node], patches: &[Patch], h: f64, eps: f64) -> Vec<Anchor> {
    // node -> (edge length, anchor); the longest edge wins.
    let mut best: HashMap<u32, (f64, Anchor)> = HashMap::new();
    edge_hits(nodes, patches, h, eps, false, |_, _, a, b, c, t, len2| {
        let e = best.entry(c).or_insert((0.0, Anchor { node: c, a, b, t }));
        if len2 > e.0 {
            *e = (len2, Anchor { node: c, a, b, t });
        }
    });
    let mut anchors: Vec<(f64, Anchor)> = best.into_values().collect();
    // Coarsest edges first, so an anchored edge end is final before it is used; ties by node
    // index keep the order deterministic.
    anchors.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.node.cmp(&y.1.node)));
    anchors.into_iter().map(|(_, a)| a).collect()
}
