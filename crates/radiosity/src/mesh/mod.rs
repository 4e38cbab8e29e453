//! Discretization: input polygons -> patches (quads and triangles) -> interpolation nodes.
//!
//! Inputs: a validated [`Scene`] and a [`Subdivision`] target (patch size in scene units or a
//! patch budget). Outputs: a [`PatchMesh`]: patches with their area, normal, reflectance
//! (texture-averaged) and emission, and the shared *nodes* at their corners.
//!
//! Planar convex quads become a regular grid of quads; triangles a regular grid of `m^2`
//! triangles; other polygons are ear-clipped into triangles first. Nodes are shared by all
//! patches that meet at a position with the same material and plane, so values can be
//! interpolated smoothly; where a finer grid meets a coarser one (a T-junction), the T-node is
//! *anchored* to the coarse edge (its value is interpolated along that edge), so interpolation
//! has no cracks (Baum et al. 1991, "Improving radiosity solutions through the use of
//! analytically determined form factors", section on T-vertices).

mod nodes;
mod smooth;

use crate::error::{Error, Result};
use crate::geom::{bilerp, polygon_area_vector};
use crate::scene::Scene;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

pub(crate) use nodes::t_vertices;
pub use nodes::Anchor;
pub use smooth::SmoothField;

/// How finely to subdivide.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Subdivision {
    /// Largest patch edge, in scene units.
    PatchSize(f64),
    /// Approximate total number of patches.
    Budget(usize),
}

/// One patch: a planar quad or triangle on one input polygon.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Patch {
    /// Corner node indices (counter-clockwise from the front); only the first `n` are used.
    pub corners: [u32; 4],
    /// Number of corners (3 or 4).
    pub n: u8,
    /// Input polygon it came from.
    pub polygon: u32,
    /// Group of that polygon.
    pub group: u32,
    /// Material of that polygon.
    pub material: u32,
    /// Area (scene units squared).
    pub area: f64,
    /// Unit front normal.
    pub normal: DVec3,
    /// Centroid.
    pub centroid: DVec3,
    /// Reflectance (material `Kd`, times the texture averaged over the patch).
    pub rho: DVec3,
    /// Emitted radiance Ke, W/(sr m^2).
    pub emission: DVec3,
    /// Texture coordinates of the corners (first `n`), when the polygon has them: the
    /// displays look the texture up per pixel, while the solution uses the mean `rho`.
    pub uv: Option<[glam::DVec2; 4]>,
}

impl Patch {
    /// Corner positions.
    pub fn vertices<'a>(&self, mesh: &'a PatchMesh) -> impl Iterator<Item = DVec3> + 'a {
        let c = self.corners;
        let n = self.n as usize;
        (0..n).map(move |k| mesh.nodes[c[k] as usize].position)
    }

    /// Corner positions in a fixed array (the first `n` are used): for per-sample loops, where
    /// collecting [`Patch::vertices`] would allocate each time.
    pub fn corner_positions(&self, mesh: &PatchMesh) -> [DVec3; 4] {
        let mut out = [DVec3::ZERO; 4];
        for (slot, v) in out.iter_mut().zip(self.vertices(mesh)) {
            *slot = v;
        }
        out
    }

    /// Triangles of the patch as corner-node triples (a quad gives two).
    pub fn triangles(&self) -> impl Iterator<Item = [u32; 3]> {
        let c = self.corners;
        let quad = self.n == 4;
        std::iter::once([c[0], c[1], c[2]]).chain(quad.then_some([c[0], c[2], c[3]]))
    }
}

/// A shared corner of patches, where interpolated values live.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Node {
    /// Position.
    pub position: DVec3,
    /// Unit normal of the plane of the patches that share it.
    pub normal: DVec3,
    /// Material of the patches that share it.
    pub material: u32,
}

/// The discretized scene.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct PatchMesh {
    /// Patches.
    pub patches: Vec<Patch>,
    /// Nodes (patch corners).
    pub nodes: Vec<Node>,
    /// T-junction nodes whose value is interpolated along a coarser edge.
    pub anchors: Vec<Anchor>,
    /// Patch size that was used.
    pub patch_size: f64,
    /// Number of front patches; in a two-sided mesh, patch `i + front_patches` is the back
    /// side (twin) of patch `i`.
    pub front_patches: usize,
    /// The luminaires' first shot per patch (`solve::first_shot`): the direct illuminance from
    /// point, spot and IES luminaires, W/m^2, which the patch solvers add to the source term
    /// (B = pi Ke + rho (direct + F B)). Empty when the scene has no luminaires, or for the
    /// hierarchical solver's leaves (it keeps its own per element).
    #[serde(default)]
    pub direct: Vec<DVec3>,
    /// Per patch, the share of it that is exposed (not inside a closed object, as a floor
    /// under a box standing on it is), as the hierarchical solver's gathers found it; empty:
    /// every patch wholly exposed. [`PatchMesh::node_values`] weighs patches by their exposed
    /// area.
    #[serde(default)]
    pub exposure: Vec<f32>,
}

/// A primitive ready to be gridded: a planar convex quad or a triangle, with texture coordinates.
pub(crate) struct Prim {
    pub(crate) p: Vec<DVec3>,
    pub(crate) uv: Option<Vec<DVec2>>,
}

/// Splits an input polygon into quads/triangles.
pub(crate) fn primitives(poly: &crate::scene::Polygon) -> Vec<Prim> {
    let v = &poly.vertices;
    let n = polygon_area_vector(v);
    let normal = n.normalize();
    let uv = poly.uvs.as_ref();
    let sub = |idx: &[usize]| Prim {
        p: idx.iter().map(|&i| v[i]).collect(),
        uv: uv.map(|t| idx.iter().map(|&i| t[i]).collect()),
    };
    if v.len() == 3 {
        return vec![sub(&[0, 1, 2])];
    }
    if v.len() == 4 {
        let size = (v[2] - v[0]).length().max((v[3] - v[1]).length());
        let planar = v
            .iter()
            .all(|p| (*p - v[0]).dot(normal).abs() <= 1e-6 * size);
        let convex = (0..4).all(|k| {
            let a = v[k];
            let b = v[(k + 1) % 4];
            let c = v[(k + 2) % 4];
            (b - a).cross(c - b).dot(normal) > 0.0
        });
        if planar && convex {
            return vec![sub(&[0, 1, 2, 3])];
        }
    }
    crate::geom::triangulate(v, normal)
        .into_iter()
        .map(|t| sub(&t))
        .collect()
}

/// Grid resolution of a primitive for patch size `h`: (nu, nv) for quads, (m, 0) for triangles.
fn grid(prim: &Prim, h: f64) -> (usize, usize) {
    let p = &prim.p;
    let cells = |len: f64| ((len / h).ceil() as usize).max(1);
    if p.len() == 4 {
        let nu = cells((p[1] - p[0]).length().max((p[2] - p[3]).length()));
        let nv = cells((p[3] - p[0]).length().max((p[2] - p[1]).length()));
        (nu, nv)
    } else {
        let e = (p[1] - p[0])
            .length()
            .max((p[2] - p[1]).length())
            .max((p[0] - p[2]).length());
        (cells(e), 0)
    }
}

/// Patches at size `h` (in parallel: the budget's bisection calls this 60 times).
fn count(prims: &[(usize, Prim)], h: f64) -> usize {
    prims
        .par_iter()
        .map(|(_, p)| match grid(p, h) {
            (m, 0) => m * m,
            (nu, nv) => nu * nv,
        })
        .sum()
}

/// A patch before its corners are welded into nodes.
pub(crate) struct RawPatch {
    pub(crate) p: Vec<DVec3>,
    pub(crate) uv: Option<Vec<DVec2>>,
    pub(crate) polygon: usize,
}

/// A patch mesh from given patches (the leaves of the hierarchical solver's element trees):
/// corners welded into nodes and T-junctions anchored exactly as [`discretize`] does; `h` is
/// a typical patch edge (the search-grid size of the anchoring). Patches keep their order.
pub(crate) fn from_patches(scene: &Scene, raw: Vec<RawPatch>, h: f64) -> PatchMesh {
    let (lo, hi) = scene.bounds();
    nodes::weld(scene, raw, h, (hi - lo).length())
}

/// Subdivides `scene` into patches.
pub fn discretize(scene: &Scene, target: Subdivision) -> Result<PatchMesh> {
    let prims: Vec<(usize, Prim)> = scene
        .polygons
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, poly)| primitives(poly).into_iter().map(move |p| (i, p)))
        .collect();
    let (lo, hi) = scene.bounds();
    let diag = (hi - lo).length();
    let h = match target {
        Subdivision::PatchSize(h) => {
            if !(h > 0.0 && h.is_finite()) {
                return Err(Error::Setting(format!(
                    "patch size {h} must be a positive number"
                )));
            }
            h
        }
        Subdivision::Budget(n) => {
            if n == 0 {
                return Err(Error::Setting("the patch budget must be at least 1".into()));
            }
            // count(h) falls as h grows: bisect in log space for the smallest count >= n... or
            // the closest from above when n is below the number of primitives.
            let (mut a, mut b) = (diag * 1e-5, diag * 2.0);
            for _ in 0..60 {
                let m = (a * b).sqrt();
                if count(&prims, m) > n {
                    a = m;
                } else {
                    b = m;
                }
            }
            b
        }
    };
    let total = count(&prims, h);
    const MAX_PATCHES: usize = 20_000_000;
    if total > MAX_PATCHES {
        return Err(Error::Budget(format!(
            "patch size {h} would make {total} patches (more than {MAX_PATCHES}); use a larger `mesh.patch_size` or a `mesh.patches` budget"
        )));
    }
    // In parallel, in primitive order.
    let raw: Vec<RawPatch> = prims
        .par_iter()
        .flat_map_iter(|(poly, prim)| {
            let (a, b) = grid(prim, h);
            let mut out = Vec::with_capacity(if prim.p.len() == 4 { a * b } else { a * a });
            if prim.p.len() == 4 {
                grid_quad(prim, a, b, *poly, &mut out);
            } else {
                grid_triangle(prim, a, *poly, &mut out);
            }
            out
        })
        .collect();
    Ok(nodes::weld(scene, raw, h, diag))
}

/// The scene's polygons as triangles (for the occluder BVH), in polygon order.
pub fn triangulate(scene: &Scene) -> Vec<[glam::Vec3; 3]> {
    let mut out = Vec::new();
    for poly in &scene.polygons {
        for prim in primitives(poly) {
            let p: Vec<glam::Vec3> = prim.p.iter().map(|v| v.as_vec3()).collect();
            out.push([p[0], p[1], p[2]]);
            if p.len() == 4 {
                out.push([p[0], p[2], p[3]]);
            }
        }
    }
    out
}

fn grid_quad(prim: &Prim, nu: usize, nv: usize, polygon: usize, out: &mut Vec<RawPatch>) {
    for j in 0..nv {
        for i in 0..nu {
            let st = [
                (i as f64 / nu as f64, j as f64 / nv as f64),
                ((i + 1) as f64 / nu as f64, j as f64 / nv as f64),
                ((i + 1) as f64 / nu as f64, (j + 1) as f64 / nv as f64),
                (i as f64 / nu as f64, (j + 1) as f64 / nv as f64),
            ];
            out.push(RawPatch {
                p: st.iter().map(|&(s, t)| bilerp(&prim.p, s, t)).collect(),
                uv: prim
                    .uv
                    .as_ref()
                    .map(|uv| st.iter().map(|&(s, t)| bilerp(uv, s, t)).collect()),
                polygon,
            });
        }
    }
}

fn grid_triangle(prim: &Prim, m: usize, polygon: usize, out: &mut Vec<RawPatch>) {
    let at = |i: usize, j: usize| {
        let (b1, b2) = (i as f64 / m as f64, j as f64 / m as f64);
        (1.0 - b1 - b2, b1, b2)
    };
    let pos = |(a, b, c): (f64, f64, f64)| prim.p[0] * a + prim.p[1] * b + prim.p[2] * c;
    let uvp = |(a, b, c): (f64, f64, f64)| prim.uv.as_ref().map(|t| t[0] * a + t[1] * b + t[2] * c);
    for j in 0..m {
        for i in 0..m - j {
            let tri = [at(i, j), at(i + 1, j), at(i, j + 1)];
            out.push(RawPatch {
                p: tri.iter().map(|&w| pos(w)).collect(),
                uv: tri.iter().map(|&w| uvp(w)).collect(),
                polygon,
            });
            if i + j + 1 < m {
                let tri = [at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                out.push(RawPatch {
                    p: tri.iter().map(|&w| pos(w)).collect(),
                    uv: tri.iter().map(|&w| uvp(w)).collect(),
                    polygon,
                });
            }
        }
    }
}

impl PatchMesh {
    /// Adds a back-side twin for every patch (reversed corners, own nodes with flipped
    /// normals), so that both sides reflect as separate patches.
    pub fn make_two_sided(&mut self) {
        let (np, nn) = (self.patches.len(), self.nodes.len());
        self.front_patches = np;
        let twins: Vec<Node> = self
            .nodes
            .iter()
            .map(|n| Node {
                normal: -n.normal,
                ..n.clone()
            })
            .collect();
        self.nodes.extend(twins);
        let off = nn as u32;
        let tw: Vec<Patch> = self
            .patches
            .iter()
            .map(|p| {
                let mut c = [0u32; 4];
                let n = p.n as usize;
                for k in 0..n {
                    c[k] = p.corners[n - 1 - k] + off;
                }
                // The same corners reversed: their texture coordinates follow.
                let uv = p.uv.map(|mut t| {
                    t[..n].reverse();
                    t
                });
                Patch {
                    corners: c,
                    normal: -p.normal,
                    uv,
                    ..p.clone()
                }
            })
            .collect();
        self.patches.extend(tw);
        let anchors: Vec<Anchor> = self
            .anchors
            .iter()
            .map(|a| Anchor {
                node: a.node + off,
                a: a.a + off,
                b: a.b + off,
                t: a.t,
            })
            .collect();
        self.anchors.extend(anchors);
    }

    /// Sum of patch areas.
    pub fn total_area(&self) -> f64 {
        self.patches.iter().map(|p| p.area).sum()
    }

    /// Interpolates per-patch values to the nodes: the area-weighted mean of the patches that
    /// share each node, then T-nodes anchored to the edges they lie on.
    ///
    /// With an [`exposure`](PatchMesh::exposure), a patch's value is taken as its mean over
    /// its exposed part (the hidden part holds no light): it adds `value x area` over
    /// `exposed area`, so that a floor patch half under a box shows the light of its visible
    /// half, and one wholly under it does not darken its neighbours.
    pub fn node_values(&self, per_patch: &[DVec3]) -> Vec<DVec3> {
        let mut sum = vec![DVec3::ZERO; self.nodes.len()];
        let mut w = vec![0.0f64; self.nodes.len()];
        for (i, (p, v)) in self.patches.iter().zip(per_patch).enumerate() {
            let exposed = self.exposure.get(i).map_or(1.0, |&f| f as f64);
            for &c in &p.corners[..p.n as usize] {
                sum[c as usize] += *v * p.area;
                w[c as usize] += p.area * exposed;
            }
        }
        let mut out: Vec<DVec3> = sum
            .iter()
            .zip(&w)
            .map(|(s, w)| if *w > 0.0 { *s / *w } else { DVec3::ZERO })
            .collect();
        self.apply_anchors(&mut out);
        out
    }

    /// Sets every T-junction node of `out` (one value per node) to the interpolation of its
    /// coarse edge's ends.
    pub(crate) fn apply_anchors(&self, out: &mut [DVec3]) {
        // Where two grids meet, each side's nodes may lie inside the other side's edges, so
        // the anchor constraints depend on one another; sweep them in place until they hold
        // (the shared edge then interpolates linearly between its free nodes on both sides).
        let scale = out
            .iter()
            .map(|v| v.max_element())
            .fold(0.0, f64::max)
            .max(1e-300);
        for _ in 0..10_000 {
            let mut change: f64 = 0.0;
            for a in &self.anchors {
                let v = out[a.a as usize] * (1.0 - a.t) + out[a.b as usize] * a.t;
                change = change.max((v - out[a.node as usize]).abs().max_element());
                out[a.node as usize] = v;
            }
            if change <= 1e-12 * scale {
                break;
            }
        }
    }
}
