//! Hierarchical radiosity with clustering.
//!
//! Method: Hanrahan, Salzman & Aupperle 1991 ("A rapid hierarchical radiosity algorithm"):
//! every input primitive (the quads and triangles of the scene's polygons) is the root of an
//! element tree (quadtree in the quad's parameter square, 4-way midpoint split of triangles);
//! energy moves along *links* between nodes of these trees, and a link is refined (its larger
//! end split) until an error oracle accepts it. Clustering (Smits, Arvo & Greenberg 1994;
//! Sillion 1995): the roots are leaves of a binary volume hierarchy of *clusters*, and linking
//! starts from the root cluster's link to itself, so a scene of many small primitives never
//! starts from n^2 links.
//!
//! - Oracle (BF refinement with a variation bound): a link from source s to receiver r is
//!   refined while `A_r (B_s (F_max - F_min) + F_max dB_s) > eps`, `eps = tolerance x
//!   P_emitted`: what pushing one irradiance to all of r, from one mean radiosity of s, can
//!   get wrong. F_max and F_min are the unoccluded point-to-polygon factors at r's centroid and
//!   near its corners (element pairs) or a bound from the boxes' closest distance (links with
//!   a cluster); dB_s is the range of B over s's leaves (0 in the first pass). Visibility
//!   variance: a link whose shadow rays disagree (a shadow boundary crosses it) is refined
//!   while it carries more than `eps / 8`, splitting its larger end (the hidden part of a
//!   source is usually its dark part). Contact: element pairs where one straddles the other's
//!   plane (a box on a floor) likewise. Element pairs whose 4 + 16 shadow rays are all blocked
//!   are dropped.
//! - Link form factors: element to element, the analytic point-to-polygon factor (Baum et al.
//!   1989) at 2 x 2 points of the receiver, each times its visibility from four shadow rays to
//!   stratified points of the part of the source in front of the receiver, weighted by the
//!   kernel cos cos / r^2 (a large source's near and far parts count as they contribute); with
//!   a cluster at either end, a 4-sample Monte
//!   Carlo estimate over area-uniform point pairs, each sample the disk form factor of its
//!   share of the source, `(A_s / 4) cos cos / (pi r^2 + A_s / 4)`, with one shadow ray per
//!   pair (the oracle keeps these links far-field, where the disk form is exact).
//! - Solution: Jacobi sweeps of gather (H_r = sum over r's links of F B_s) and push-pull
//!   (irradiance pushed down to the leaves, where B = E + rho H; B pulled up as area-weighted
//!   means). A cluster receiver's irradiance goes to all its elements alike (the isotropic
//!   cluster approximation; the oracle bounds the power such links carry).
//! - Passes: the first refinement uses estimates (emission plus an ambient term
//!   `rho P_emitted / (A_total (1 - rho_mean))`), the second re-checks every link with the
//!   solved B; each is followed by sweeps to the solver tolerance.
//!
//! Settings: `tolerance` (oracle, share of the emitted power per link), `min_area` (elements
//! are not split below it), the memory budget (exceeding it doubles the tolerance and
//! restarts, with a warning), the seed of the stratified jitter. Deterministic and
//! thread-count independent: decisions are pure functions of the node pair and the seed, and
//! nodes are created sequentially in a fixed order.
//!
//! Output: the leaves (as patches for `mesh::from_patches`) with B and H, and statistics.

use crate::accel::Bvh;
use crate::formfactor::analytic::point_to_polygon;
use crate::geom::{self, bilerp, clip_to_plane, lerp_triangle, polygon_area_vector};
use crate::mesh::{primitives, RawPatch};
use crate::sample::{self, point_in_polygon, stratum, stream};
use crate::scene::Scene;
use glam::{DVec2, DVec3};
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Settings of the hierarchical solver.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HierarchySettings {
    /// Oracle tolerance: largest power a link may carry, as a share of the emitted power.
    pub tolerance: f64,
    /// Smallest element area (scene units^2); 0 means total area x 1e-6.
    pub min_area: f64,
    /// Stop the sweeps when the changed power is below this share of the emitted power.
    pub solve_tolerance: f64,
    /// Most sweeps per pass.
    pub max_sweeps: usize,
    /// Refinement passes (the first uses estimated B, later ones the solved B).
    pub passes: usize,
}

impl Default for HierarchySettings {
    fn default() -> Self {
        HierarchySettings {
            tolerance: 1e-4,
            min_area: 0.0,
            solve_tolerance: 1e-4,
            max_sweeps: 200,
            passes: 6,
        }
    }
}

/// What the solver did.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct HierarchyStats {
    /// Element tree nodes (roots included).
    pub elements: usize,
    /// Leaf elements (what the image and the glTF show).
    pub leaves: usize,
    /// Clusters.
    pub clusters: usize,
    /// Links in the final solution.
    pub links: usize,
    /// Shadow rays cast (refinement and link form factors).
    pub shadow_rays: u64,
    /// Peak memory of elements, clusters and links, bytes (estimated from their sizes).
    pub peak_bytes: u64,
    /// Oracle tolerance actually used (raised if the memory budget required it).
    pub tolerance: f64,
    /// Sweeps over all passes.
    pub sweeps: usize,
    /// Seconds spent linking and refining.
    pub refine_s: f64,
    /// Seconds spent in sweeps.
    pub sweep_s: f64,
}

/// The solution on the leaves.
pub struct HierarchySolution {
    /// Leaf elements as patches, in output order.
    pub(crate) leaves: Vec<RawPatch>,
    /// Radiosity B per leaf, W/m^2.
    pub radiosity: Vec<DVec3>,
    /// Irradiance H per leaf, W/m^2.
    pub irradiance: Vec<DVec3>,
    /// Residual of the last sweep, share of the emitted power.
    pub residual: f64,
    /// Power leaving all leaves minus power arriving at their fronts: what escaped or reached
    /// back sides, W.
    pub lost_w: DVec3,
    /// Statistics.
    pub stats: HierarchyStats,
    /// Typical leaf edge (for the node anchoring grid).
    pub typical_edge: f64,
}

/// Progress of the hierarchical solver.
pub enum HierarchyEvent {
    /// Refinement pass `pass` processed a level: candidates left, links so far.
    Refine {
        /// Pass (1-based).
        pass: usize,
        /// Candidate pairs still to decide.
        pending: usize,
        /// Links accepted so far.
        links: usize,
        /// Elements so far.
        elements: usize,
    },
    /// A sweep and its residual.
    Sweep(usize, f64),
    /// Not enough memory at this tolerance: restarting with the next.
    Coarsen(f64),
}

const CLUSTER: u32 = 1 << 31;
const NONE: u32 = u32::MAX;

#[derive(Clone)]
struct Element {
    prim: u32,
    n: u8,
    /// Domain corners: (s, t) in the quad's parameter square or barycentric (u, v).
    dom: [DVec2; 4],
    p: [DVec3; 4],
    area: f64,
    centroid: DVec3,
    normal: DVec3,
    first_child: u32,
    /// Parent element, or the cluster that holds a root (tagged with CLUSTER).
    parent: u32,
    /// Reflectance: the material's times the texture's mean over the element.
    rho: DVec3,
}

struct Cluster {
    lo: DVec3,
    hi: DVec3,
    area: f64,
    children: [u32; 2],
    /// Range of `order` (root elements) below it.
    start: u32,
    end: u32,
}

struct Prims {
    p: Vec<Vec<DVec3>>,
    uv: Vec<Option<Vec<DVec2>>>,
    polygon: Vec<usize>,
    rho: Vec<DVec3>,
    emit: Vec<DVec3>,
    /// Texture index per primitive (into `textures`).
    tex: Vec<Option<u32>>,
    textures: Vec<crate::scene::Texture>,
}

impl Prims {
    /// Texture coordinates at domain point `d` of primitive `prim`, if it has them.
    fn uv_at(&self, prim: u32, d: DVec2) -> Option<DVec2> {
        self.uv[prim as usize].as_ref().map(|t| {
            if t.len() == 4 {
                bilerp(t, d.x, d.y)
            } else {
                lerp_triangle(t, d.x, d.y)
            }
        })
    }

    fn at(&self, prim: u32, d: DVec2) -> DVec3 {
        let v = &self.p[prim as usize];
        if v.len() == 4 {
            bilerp(v, d.x, d.y)
        } else {
            lerp_triangle(v, d.x, d.y)
        }
    }
}

struct Tree {
    prims: Prims,
    elements: Vec<Element>,
    clusters: Vec<Cluster>,
    /// Root elements in cluster order, and prefix sums of their areas.
    order: Vec<u32>,
    prefix: Vec<f64>,
    root_cluster: u32,
}

fn make_element(prims: &Prims, prim: u32, n: u8, dom: [DVec2; 4], parent: u32) -> Element {
    let mut p = [DVec3::ZERO; 4];
    for k in 0..n as usize {
        p[k] = prims.at(prim, dom[k]);
    }
    let av = polygon_area_vector(&p[..n as usize]);
    let area = av.length();
    let centroid = p[..n as usize].iter().copied().sum::<DVec3>() / n as f64;
    let mut rho = prims.rho[prim as usize];
    if let Some(t) = prims.tex[prim as usize] {
        let uv: Option<Vec<DVec2>> = (0..n as usize).map(|k| prims.uv_at(prim, dom[k])).collect();
        if let Some(uv) = uv {
            rho *= crate::mesh::texture_mean(&prims.textures[t as usize], &uv);
        }
    }
    Element {
        rho,
        prim,
        n,
        dom,
        p,
        area,
        centroid,
        normal: av / area.max(1e-300),
        first_child: NONE,
        parent,
    }
}

impl Tree {
    fn build(scene: &Scene) -> Tree {
        let mut prims = Prims {
            p: Vec::new(),
            uv: Vec::new(),
            polygon: Vec::new(),
            rho: Vec::new(),
            emit: Vec::new(),
            tex: Vec::new(),
            textures: Vec::new(),
        };
        let mut tex_of_material: Vec<Option<u32>> = Vec::new();
        for m in &scene.materials {
            tex_of_material.push(m.texture.as_ref().map(|t| {
                prims.textures.push(t.clone());
                prims.textures.len() as u32 - 1
            }));
        }
        for (i, poly) in scene.polygons.iter().enumerate() {
            let m = &scene.materials[poly.material];
            for pr in primitives(poly) {
                prims.tex.push(tex_of_material[poly.material]);
                prims.p.push(pr.p);
                prims.uv.push(pr.uv);
                prims.polygon.push(i);
                prims.rho.push(m.rho);
                prims.emit.push(m.emission * PI);
            }
        }
        let unit = [
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        let tri = [
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(0.0, 1.0),
            DVec2::ZERO,
        ];
        let mut elements: Vec<Element> = (0..prims.p.len())
            .map(|i| {
                let n = prims.p[i].len() as u8;
                make_element(&prims, i as u32, n, if n == 4 { unit } else { tri }, NONE)
            })
            .filter(|e| e.area > 0.0)
            .collect();
        // Binary cluster hierarchy over the roots: median split on the longest axis of the
        // centroids' bounds (deterministic: ties broken by index).
        let mut order: Vec<u32> = (0..elements.len() as u32).collect();
        let mut clusters: Vec<Cluster> = Vec::new();
        fn split(
            elements: &mut [Element],
            order: &mut [u32],
            offset: u32,
            clusters: &mut Vec<Cluster>,
        ) -> u32 {
            if order.len() == 1 {
                return order[0];
            }
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            let (mut clo, mut chi) = (lo, hi);
            let mut area = 0.0;
            for &e in order.iter() {
                let el = &elements[e as usize];
                for p in &el.p[..el.n as usize] {
                    lo = lo.min(*p);
                    hi = hi.max(*p);
                }
                clo = clo.min(el.centroid);
                chi = chi.max(el.centroid);
                area += el.area;
            }
            let ext = chi - clo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            order.sort_by(|a, b| {
                let (ca, cb) = (
                    elements[*a as usize].centroid[axis],
                    elements[*b as usize].centroid[axis],
                );
                ca.total_cmp(&cb).then(a.cmp(b))
            });
            let id = clusters.len() as u32;
            clusters.push(Cluster {
                lo,
                hi,
                area,
                children: [NONE; 2],
                start: offset,
                end: offset + order.len() as u32,
            });
            let mid = order.len() / 2;
            let (a, b) = order.split_at_mut(mid);
            let ca = split(elements, a, offset, clusters);
            let cb = split(elements, b, offset + mid as u32, clusters);
            for (c, node) in [ca, cb].into_iter().enumerate() {
                if node & CLUSTER == 0 && node != NONE {
                    elements[node as usize].parent = id | CLUSTER;
                }
                clusters[id as usize].children[c] = node;
            }
            id | CLUSTER
        }
        let root_cluster = if order.is_empty() {
            NONE
        } else {
            split(&mut elements, &mut order, 0, &mut clusters)
        };
        let mut prefix = Vec::with_capacity(order.len() + 1);
        let mut acc = 0.0;
        prefix.push(0.0);
        for &e in &order {
            acc += elements[e as usize].area;
            prefix.push(acc);
        }
        Tree {
            prims,
            elements,
            clusters,
            order,
            prefix,
            root_cluster,
        }
    }

    /// Whether `node` may be split: clusters always, elements down to 4 x `min_area`.
    fn splittable(&self, node: u32, min_area: f64) -> bool {
        node & CLUSTER != 0 || self.elements[node as usize].area >= 4.0 * min_area
    }

    fn area(&self, node: u32) -> f64 {
        if node & CLUSTER != 0 {
            self.clusters[(node & !CLUSTER) as usize].area
        } else {
            self.elements[node as usize].area
        }
    }

    /// Bounding box.
    fn bounds(&self, node: u32) -> (DVec3, DVec3) {
        if node & CLUSTER != 0 {
            let c = &self.clusters[(node & !CLUSTER) as usize];
            (c.lo, c.hi)
        } else {
            let e = &self.elements[node as usize];
            geom::bounds(e.p[..e.n as usize].iter().copied())
        }
    }

    /// Children of an element (4, created on demand by `split_element`).
    fn element_children(&self, e: u32) -> Option<[u32; 4]> {
        let f = self.elements[e as usize].first_child;
        (f != NONE).then(|| [f, f + 1, f + 2, f + 3])
    }

    fn split_element(&mut self, e: u32) {
        if self.elements[e as usize].first_child != NONE {
            return;
        }
        let el = self.elements[e as usize].clone();
        let d = el.dom;
        let kids: [[DVec2; 4]; 4] = if el.n == 4 {
            let (s0, t0, s1, t1) = (d[0].x, d[0].y, d[2].x, d[2].y);
            let (sm, tm) = (0.5 * (s0 + s1), 0.5 * (t0 + t1));
            let q = |a: f64, b: f64, c: f64, e: f64| {
                [
                    DVec2::new(a, b),
                    DVec2::new(c, b),
                    DVec2::new(c, e),
                    DVec2::new(a, e),
                ]
            };
            [
                q(s0, t0, sm, tm),
                q(sm, t0, s1, tm),
                q(sm, tm, s1, t1),
                q(s0, tm, sm, t1),
            ]
        } else {
            let (a, b, c) = (d[0], d[1], d[2]);
            let (ab, bc, ca) = ((a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5);
            let z = DVec2::ZERO;
            [
                [a, ab, ca, z],
                [ab, b, bc, z],
                [ca, bc, c, z],
                [ab, bc, ca, z],
            ]
        };
        let first = self.elements.len() as u32;
        for k in kids {
            let child = make_element(&self.prims, el.prim, el.n, k, e);
            self.elements.push(child);
        }
        self.elements[e as usize].first_child = first;
    }

    /// A point uniformly distributed (in the domain) on element `e`, from two uniforms.
    fn element_point(&self, e: &Element, a: f64, b: f64) -> DVec3 {
        let dp = sample::square_to_patch(&e.dom[..e.n as usize], a, b);
        self.prims.at(e.prim, dp)
    }

    /// An area-uniform point on node `node` and the normal there.
    fn sample(&self, node: u32, rng: &mut impl Rng) -> (DVec3, DVec3) {
        if node & CLUSTER != 0 {
            let c = &self.clusters[(node & !CLUSTER) as usize];
            let (a0, a1) = (self.prefix[c.start as usize], self.prefix[c.end as usize]);
            let u = a0 + rng.gen::<f64>() * (a1 - a0);
            let k = self.prefix[c.start as usize..=c.end as usize]
                .partition_point(|&x| x <= u)
                .clamp(1, (c.end - c.start) as usize)
                - 1;
            let e = &self.elements[self.order[c.start as usize + k] as usize];
            (self.element_point(e, rng.gen(), rng.gen()), e.normal)
        } else {
            let e = &self.elements[node as usize];
            (self.element_point(e, rng.gen(), rng.gen()), e.normal)
        }
    }
}

/// What refinement decided for a pair.
enum Decision {
    Drop,
    Link(f32),
    SplitRecv,
    SplitSrc,
    SplitSelf,
}

struct Ctx<'a> {
    tree: &'a Tree,
    bvh: &'a Bvh,
    scale: f64,
    seed: u64,
    eps: f64,
    min_area: f64,
}

impl Ctx<'_> {
    fn splittable(&self, node: u32) -> bool {
        self.tree.splittable(node, self.min_area)
    }

    /// Size used to choose which end of a link to split.
    fn size(&self, node: u32) -> f64 {
        if node & CLUSTER != 0 {
            let (lo, hi) = self.tree.bounds(node);
            let r = 0.5 * (hi - lo).length();
            self.tree.area(node).min(4.0 * r * r)
        } else {
            self.tree.elements[node as usize].area
        }
    }

    fn visible(&self, x: DVec3, nx: DVec3, y: DVec3, ny: DVec3) -> bool {
        let delta = 1e-5 * self.scale;
        let o = x + nx * delta;
        let t = y + ny * delta;
        !self
            .bvh
            .occluded(o.as_vec3(), (t - o).as_vec3(), 1e-4, 1.0 - 1e-4)
    }

    /// Range of the unoccluded point-to-polygon factor over r's centroid and four points
    /// near its corners: how much the factor varies across the receiver, which a link that
    /// pushes one value to all of r's descendants gets wrong (a factor from the centroid alone
    /// also misses a source next to one edge of a large receiver).
    fn ee_range(&self, r: &Element, s: &Element, clip: &mut Vec<DVec3>) -> (f64, f64) {
        clip_to_plane(&s.p[..s.n as usize], r.centroid, r.normal, clip);
        if clip.len() < 3 {
            return (0.0, 0.0);
        }
        let f = point_to_polygon(r.centroid, r.normal, clip);
        let (mut lo, mut hi) = (f, f);
        for k in 0..r.n as usize {
            let x = r.p[k] + (r.centroid - r.p[k]) * 0.1;
            let f = point_to_polygon(x, r.normal, clip);
            lo = lo.min(f);
            hi = hi.max(f);
        }
        (lo, hi)
    }

    /// Element-to-element link factor with visibility: 2 x 2 receiver points, one ray each.
    /// Returns (F, rays, all rays agreed).
    fn ee_factor(&self, ri: u32, si: u32, clip: &mut Vec<DVec3>) -> (f64, u32, bool) {
        let (r, s) = (
            &self.tree.elements[ri as usize],
            &self.tree.elements[si as usize],
        );
        clip_to_plane(&s.p[..s.n as usize], r.centroid, r.normal, clip);
        if clip.len() < 3 {
            return (0.0, 0, true);
        }
        let mut rng = sample::rng(self.seed, ri as usize, si as usize, stream::LINK_FACTOR);
        let (mut f, mut rays, mut seen, mut blocked) = (0.0, 0, 0, 0);
        for k in 0..4 {
            let (a, b) = (0.25 + 0.5 * (k % 2) as f64, 0.25 + 0.5 * (k / 2) as f64);
            let x = self.tree.element_point(r, a, b);
            let fx = point_to_polygon(x, r.normal, clip);
            if fx <= 0.0 {
                continue;
            }
            // Visibility of s from x: four stratified points on the part of s in front of r
            // (points behind r's plane cannot be seen and would count as blocked), weighted
            // by the kernel cos cos / r^2, so that a near visible part and a far hidden part
            // of a large source count as much as they contribute to F.
            let (mut w_all, mut w_seen) = (0.0, 0.0);
            for j in 0..4 {
                let (u, v) = (stratum(j % 2, 2, &mut rng), stratum(j / 2, 2, &mut rng));
                let y = point_in_polygon(clip, u, v);
                let d = y - x;
                let r2 = d.length_squared().max(1e-30);
                let w = (r.normal.dot(d) * -s.normal.dot(d)).max(0.0) / (r2 * r2);
                if w <= 0.0 {
                    continue;
                }
                rays += 1;
                w_all += w;
                if self.visible(x, r.normal, y, s.normal) {
                    w_seen += w;
                    seen += 1;
                } else {
                    blocked += 1;
                }
            }
            if w_all > 0.0 {
                f += 0.25 * fx * (w_seen / w_all);
            }
        }
        (f, rays, seen == 0 || blocked == 0)
    }

    /// Whether 16 rays from a 4 x 4 grid of r's points to stratified points of s are all
    /// blocked: (rays, all blocked).
    /// `clip` is s clipped to r's plane, as `ee_factor` left it.
    fn hidden_16(&self, ri: u32, si: u32, clip: &[DVec3]) -> (u32, bool) {
        let (r, s) = (
            &self.tree.elements[ri as usize],
            &self.tree.elements[si as usize],
        );
        if clip.len() < 3 {
            return (0, true);
        }
        let mut rng = sample::rng(self.seed, si as usize, ri as usize, stream::LINK_HIDDEN);
        let mut rays = 0;
        for k in 0..16 {
            let (a, b) = ((k % 4) as f64 * 0.25 + 0.125, (k / 4) as f64 * 0.25 + 0.125);
            let x = self.tree.element_point(r, a, b);
            let (u, v) = (stratum(k % 4, 4, &mut rng), stratum(k / 4, 4, &mut rng));
            let y = point_in_polygon(clip, u, v);
            if (x - y).dot(s.normal) <= 0.0 {
                continue;
            }
            rays += 1;
            if self.visible(x, r.normal, y, s.normal) {
                return (rays, false);
            }
        }
        (rays, true)
    }

    /// Monte Carlo link factor with a cluster at either end: (F, rays, all rays agreed).
    fn mc_factor(&self, r: u32, s: u32) -> (f64, u32, bool) {
        let mut rng = sample::rng(self.seed, r as usize, s as usize, stream::CLUSTER_FACTOR);
        let a_s = self.tree.area(s);
        const K: usize = 4;
        let (mut f, mut rays, mut seen, mut blocked) = (0.0, 0, 0, 0);
        for _ in 0..K {
            let (x, nx) = self.tree.sample(r, &mut rng);
            let (y, ny) = self.tree.sample(s, &mut rng);
            let d = y - x;
            let r2 = d.length_squared();
            if r2 <= 0.0 {
                continue;
            }
            let dn = d / r2.sqrt();
            let (cx, cy) = (nx.dot(dn), -ny.dot(dn));
            if cx <= 0.0 || cy <= 0.0 {
                continue;
            }
            rays += 1;
            if self.visible(x, nx, y, ny) {
                // Each sample stands for a_s / K of the source: the disk form of that share
                // keeps a close pair bounded (F <= 1) instead of 1 / r^2.
                let share = a_s / K as f64;
                f += K as f64 * share * cx * cy / (PI * r2 + share);
                seen += 1;
            } else {
                blocked += 1;
            }
        }
        ((f / K as f64).min(1.0), rays, seen == 0 || blocked == 0)
    }

    /// Upper bound of F for a link with a cluster: source area over pi d^2 at the closest
    /// distance of the bounding boxes (1 when they touch).
    fn cluster_bound(&self, r: u32, s: u32) -> f64 {
        let (rl, rh) = self.tree.bounds(r);
        let (sl, sh) = self.tree.bounds(s);
        let gap = (sl - rh).max(rl - sh).max(DVec3::ZERO);
        let d2 = gap.length_squared();
        if d2 <= 0.0 {
            return 1.0;
        }
        (self.tree.area(s) / (PI * d2)).min(1.0)
    }

    /// Whether all of node `s`'s bounds lie behind the plane of element `e`.
    fn behind(&self, e: &Element, s: u32) -> bool {
        let eps = 1e-9 * self.scale;
        if s & CLUSTER == 0 {
            let o = &self.tree.elements[s as usize];
            return o.p[..o.n as usize]
                .iter()
                .all(|p| (*p - e.centroid).dot(e.normal) <= eps);
        }
        let (lo, hi) = self.tree.bounds(s);
        (0..8).all(|k| {
            let c = DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            (c - e.centroid).dot(e.normal) <= eps
        })
    }

    /// Decides a pair; `b_src` is the source's B (largest channel) and `db_src` how much it
    /// varies over the source's leaves. Returns the decision and the rays cast.
    ///
    /// Error of a link = A_r (B_s (F_max - F_min) + F_max dB_s): what pushing one irradiance
    /// to all of r, from one mean radiosity of s, can get wrong (receiver and source side).
    fn decide(
        &self,
        r: u32,
        s: u32,
        b_src: f64,
        db_src: f64,
        clip: &mut Vec<DVec3>,
    ) -> (Decision, u32) {
        if r == s {
            return (
                if r & CLUSTER != 0 {
                    Decision::SplitSelf
                } else {
                    Decision::Drop
                },
                0,
            );
        }
        let t = self.tree;
        if r & CLUSTER == 0 && self.behind(&t.elements[r as usize], s) {
            return (Decision::Drop, 0);
        }
        if s & CLUSTER == 0 && self.behind(&t.elements[s as usize], r) {
            return (Decision::Drop, 0);
        }
        let both_elements = (r | s) & CLUSTER == 0;
        let (f_lo, f_hi) = if both_elements {
            self.ee_range(&t.elements[r as usize], &t.elements[s as usize], clip)
        } else {
            (0.0, self.cluster_bound(r, s))
        };
        let a_r = t.area(r);
        let err_recv = a_r * b_src * (f_hi - f_lo);
        let err_src = a_r * f_hi * db_src;
        let (can_r, can_s) = (self.splittable(r), self.splittable(s));
        let split = |prefer_recv: bool| {
            let recv = if both_elements {
                can_r && (prefer_recv || !can_s)
            } else {
                can_r && (!can_s || self.size(r) >= self.size(s))
            };
            if recv {
                Decision::SplitRecv
            } else {
                Decision::SplitSrc
            }
        };
        if err_recv + err_src > self.eps && (can_r || can_s) {
            if both_elements {
                // Fully hidden pairs carry nothing: no need to refine them.
                let (f, rays, agreed) = self.ee_factor(r, s, clip);
                if f == 0.0 && agreed && rays > 0 {
                    // Four blocked rays may all start in a shadowed corner of a large
                    // receiver: drop only if a 4 x 4 grid of rays agrees.
                    let more = self.hidden_16(r, s, clip);
                    if more.1 {
                        return (Decision::Drop, rays + more.0);
                    }
                    return (split(err_recv >= err_src), rays + more.0);
                }
                return (split(err_recv >= err_src), rays);
            }
            return (split(true), 0);
        }
        let (f, rays, agreed) = if both_elements {
            self.ee_factor(r, s, clip)
        } else {
            self.mc_factor(r, s)
        };
        // Visibility-variance term: a shadow boundary crosses the link.
        if !agreed && 8.0 * a_r * b_src * f_hi > self.eps && (can_r || can_s) {
            // The hidden part of a source is usually its dark part (under a box, behind an
            // edge): split the larger end, so that the source's mean B is of what is seen.
            return (split(self.size(r) >= self.size(s)), rays);
        }
        // Contact term: one element straddles the other's plane (a box on a floor, walls that
        // meet), so the part that sees the other end differs from the whole: the source's mean
        // B, or the irradiance pushed to all of the receiver, is that of another region.
        if both_elements {
            let (re, se) = (&t.elements[r as usize], &t.elements[s as usize]);
            let straddles = |a: &Element, b: &Element| {
                let eps = 1e-9 * self.scale;
                let d = |p: &DVec3| (*p - b.centroid).dot(b.normal);
                let pts = &a.p[..a.n as usize];
                pts.iter().any(|p| d(p) > eps) && pts.iter().any(|p| d(p) < -eps)
            };
            let (sr, ss) = (straddles(re, se), straddles(se, re));
            if (sr || ss) && 8.0 * a_r * b_src * f_hi > self.eps {
                if ss && can_s {
                    return (Decision::SplitSrc, rays);
                }
                if sr && can_r {
                    return (Decision::SplitRecv, rays);
                }
            }
        }
        if f <= 0.0 {
            return (Decision::Drop, rays);
        }
        (Decision::Link(f.min(1.0) as f32), rays)
    }
}

/// The sweeps also go on until no leaf's B changes by more than this share of itself.
const RELATIVE_SWEEP_TOLERANCE: f64 = 1e-3;

/// Per-node state of the solution.
struct State {
    /// B per element and per cluster.
    b_e: Vec<DVec3>,
    b_c: Vec<DVec3>,
    /// Range (max - min, largest channel) of B over the leaves below each element / cluster.
    db_e: Vec<f64>,
    db_c: Vec<f64>,
    /// Links per receiving element / cluster: (source, F).
    links_e: Vec<Vec<(u32, f32)>>,
    links_c: Vec<Vec<(u32, f32)>>,
}

impl State {
    fn b(&self, node: u32) -> DVec3 {
        if node & CLUSTER != 0 {
            self.b_c[(node & !CLUSTER) as usize]
        } else {
            self.b_e[node as usize]
        }
    }
    fn db(&self, node: u32) -> f64 {
        if node & CLUSTER != 0 {
            self.db_c[(node & !CLUSTER) as usize]
        } else {
            self.db_e.get(node as usize).copied().unwrap_or(0.0)
        }
    }
    fn link_count(&self) -> usize {
        self.links_e.iter().map(Vec::len).sum::<usize>()
            + self.links_c.iter().map(Vec::len).sum::<usize>()
    }
    fn push_link(&mut self, r: u32, s: u32, f: f32) {
        if r & CLUSTER != 0 {
            self.links_c[(r & !CLUSTER) as usize].push((s, f));
        } else {
            self.links_e[r as usize].push((s, f));
        }
    }
}

const ELEMENT_BYTES: u64 = std::mem::size_of::<Element>() as u64 + 48 + 24;
const LINK_BYTES: u64 = 8;

fn memory(tree: &Tree, links: usize) -> u64 {
    tree.elements.len() as u64 * ELEMENT_BYTES
        + tree.clusters.len() as u64 * (std::mem::size_of::<Cluster>() as u64 + 48)
        + links as u64 * LINK_BYTES
}

/// Why the solver gave up.
pub enum HierarchyError {
    /// Even the coarsest tolerance tried does not fit the budget.
    Memory(String),
}

/// Solves `scene` (validated) hierarchically.
pub fn solve(
    scene: &Scene,
    bvh: &Bvh,
    settings: &HierarchySettings,
    seed: u64,
    memory_budget: u64,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> Result<HierarchySolution, HierarchyError> {
    let mut tolerance = settings.tolerance;
    loop {
        match attempt(
            scene,
            bvh,
            settings,
            tolerance,
            seed,
            memory_budget,
            progress,
        ) {
            Some(s) => return Ok(s),
            None => {
                tolerance *= 2.0;
                if tolerance > 0.5 {
                    return Err(HierarchyError::Memory(format!(
                        "the scene does not fit the memory budget of {:.2} GiB even at tolerance 0.5; raise --memory-budget",
                        memory_budget as f64 / (1u64 << 30) as f64
                    )));
                }
                progress(HierarchyEvent::Coarsen(tolerance));
            }
        }
    }
}

fn attempt(
    scene: &Scene,
    bvh: &Bvh,
    settings: &HierarchySettings,
    tolerance: f64,
    seed: u64,
    memory_budget: u64,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> Option<HierarchySolution> {
    let mut tree = Tree::build(scene);
    let (lo, hi) = scene.bounds();
    let scale = (hi - lo).length();
    let total_area: f64 = tree.elements.iter().map(|e| e.area).sum();
    let emitted: DVec3 = tree
        .elements
        .iter()
        .map(|e| tree.prims.emit[e.prim as usize] * e.area)
        .sum();
    let p_emit = emitted.max_element().max(1e-300);
    let min_area = if settings.min_area > 0.0 {
        settings.min_area
    } else {
        total_area * 1e-6
    };
    let eps = tolerance * p_emit;
    // Ambient estimate of the irradiance for the first pass's oracle.
    let rho_mean: DVec3 =
        tree.elements.iter().map(|e| e.rho * e.area).sum::<DVec3>() / total_area.max(1e-300);
    let ambient_h =
        emitted / total_area.max(1e-300) / (DVec3::ONE - rho_mean).max(DVec3::splat(1e-3));

    let mut state = State {
        b_e: tree
            .elements
            .iter()
            .map(|e| tree.prims.emit[e.prim as usize] + e.rho * ambient_h)
            .collect(),
        b_c: Vec::new(),
        db_e: vec![0.0; tree.elements.len()],
        db_c: Vec::new(),
        links_e: vec![Vec::new(); tree.elements.len()],
        links_c: Vec::new(),
    };
    state.b_c = vec![DVec3::ZERO; tree.clusters.len()];
    state.db_c = vec![0.0; tree.clusters.len()];
    state.links_c = vec![Vec::new(); tree.clusters.len()];
    pull_clusters(&tree, &mut state);

    let mut stats = HierarchyStats {
        tolerance,
        ..HierarchyStats::default()
    };
    let mut peak = 0u64;
    let mut residual = 0.0;
    let mut h_leaf = Vec::new();
    for pass in 1..=settings.passes.max(1) {
        let t = std::time::Instant::now();
        // Candidates: the root self-link first, then links whose power is now too large.
        let mut pending: Vec<(u32, u32)> = Vec::new();
        if pass == 1 {
            if tree.root_cluster != NONE {
                pending.push((tree.root_cluster, tree.root_cluster));
            }
        } else {
            // A link is re-decided when, with the solved B, it carries more than eps (its
            // factor's variation across r is not stored, so its power is the bound) while s's
            // radiosity varies, or when its power alone is above 8 eps.
            let needs_split = |r: u32, s: u32, f: f32, st: &State| {
                let a_r = tree.area(r);
                let p =
                    (f as f64 * a_r * st.db(s)).max(st.b(s).max_element() * f as f64 * a_r / 8.0);
                p > eps && (tree.splittable(r, min_area) || tree.splittable(s, min_area))
            };
            let (mut links_e, mut links_c) = (
                std::mem::take(&mut state.links_e),
                std::mem::take(&mut state.links_c),
            );
            for (lists, tag) in [(&mut links_e, 0), (&mut links_c, CLUSTER)] {
                for (r, ls) in lists.iter_mut().enumerate() {
                    let r = r as u32 | tag;
                    ls.retain(|&(s, f)| {
                        let split = needs_split(r, s, f, &state);
                        if split {
                            pending.push((r, s));
                        }
                        !split
                    });
                }
            }
            (state.links_e, state.links_c) = (links_e, links_c);
            // Converged: no link needs refining with the solved B.
            if pending.is_empty() {
                break;
            }
        }
        let mut links = state.link_count();
        while !pending.is_empty() {
            progress(HierarchyEvent::Refine {
                pass,
                pending: pending.len(),
                links,
                elements: tree.elements.len(),
            });
            let decisions: Vec<(Decision, u32)> = {
                let ctx = Ctx {
                    tree: &tree,
                    bvh,
                    scale,
                    seed,
                    eps,
                    min_area,
                };
                let st = &state;
                pending
                    .par_iter()
                    .map_init(Vec::new, |clip, &(r, s)| {
                        ctx.decide(r, s, st.b(s).max_element(), st.db(s), clip)
                    })
                    .collect()
            };
            let mut next = Vec::new();
            for (&(r, s), (d, rays)) in pending.iter().zip(decisions) {
                stats.shadow_rays += rays as u64;
                let children = |tree: &mut Tree, n: u32| -> Vec<u32> {
                    if n & CLUSTER != 0 {
                        tree.clusters[(n & !CLUSTER) as usize].children.to_vec()
                    } else {
                        tree.split_element(n);
                        tree.element_children(n).unwrap().to_vec()
                    }
                };
                match d {
                    Decision::Drop => {}
                    Decision::Link(f) => {
                        state.push_link(r, s, f);
                        links += 1;
                    }
                    Decision::SplitRecv => {
                        for c in children(&mut tree, r) {
                            next.push((c, s));
                        }
                    }
                    Decision::SplitSrc => {
                        for c in children(&mut tree, s) {
                            next.push((r, c));
                        }
                    }
                    Decision::SplitSelf => {
                        let cs = children(&mut tree, r);
                        for &a in &cs {
                            for &b in &cs {
                                next.push((a, b));
                            }
                        }
                    }
                }
            }
            // New elements inherit their parent's B and get link lists.
            while state.b_e.len() < tree.elements.len() {
                let e = &tree.elements[state.b_e.len()];
                state.b_e.push(state.b_e[e.parent as usize]);
                state.db_e.push(0.0);
                state.links_e.push(Vec::new());
            }
            let bytes = memory(&tree, links) + (next.len() as u64) * 8;
            peak = peak.max(bytes);
            if bytes > memory_budget {
                return None;
            }
            pending = next;
        }
        stats.refine_s += t.elapsed().as_secs_f64();

        // Sweeps.
        let t = std::time::Instant::now();
        let (res, h, sweeps) = sweeps(&tree, &mut state, settings, p_emit, stats.sweeps, progress);
        residual = res;
        h_leaf = h;
        stats.sweeps += sweeps;
        stats.sweep_s += t.elapsed().as_secs_f64();
    }

    // Leaves in element order.
    let mut leaves = Vec::new();
    let mut radiosity = Vec::new();
    let mut irradiance = Vec::new();
    let mut edges = Vec::new();
    let (mut out_power, mut in_power) = (DVec3::ZERO, DVec3::ZERO);
    for (i, e) in tree.elements.iter().enumerate() {
        if e.first_child != NONE {
            continue;
        }
        let n = e.n as usize;
        let uv: Option<Vec<DVec2>> = (0..n).map(|k| tree.prims.uv_at(e.prim, e.dom[k])).collect();
        leaves.push(RawPatch {
            p: e.p[..n].to_vec(),
            uv,
            polygon: tree.prims.polygon[e.prim as usize],
        });
        radiosity.push(state.b_e[i]);
        irradiance.push(h_leaf[i]);
        out_power += state.b_e[i] * e.area;
        in_power += h_leaf[i] * e.area;
        edges.push(e.area.sqrt());
    }
    edges.sort_by(f64::total_cmp);
    let typical_edge = edges.get(edges.len() / 2).copied().unwrap_or(scale * 0.01);
    stats.elements = tree.elements.len();
    stats.leaves = leaves.len();
    stats.clusters = tree.clusters.len();
    stats.links = state.link_count();
    stats.peak_bytes = peak.max(memory(&tree, stats.links));
    Some(HierarchySolution {
        leaves,
        radiosity,
        irradiance,
        residual,
        lost_w: (out_power - in_power).max(DVec3::ZERO),
        stats,
        typical_edge,
    })
}

/// B of every cluster: area-weighted mean of its children (clusters are created parents
/// first, so a reverse pass sees children before parents).
fn pull_clusters(tree: &Tree, state: &mut State) {
    let (mut lo_c, mut hi_c) = (
        vec![f64::INFINITY; tree.clusters.len()],
        vec![f64::NEG_INFINITY; tree.clusters.len()],
    );
    let range_e = |i: usize, state: &State| {
        let b = state.b_e[i].max_element();
        let d = state.db_e.get(i).copied().unwrap_or(0.0);
        // Leaves: [b, b]; inner elements keep their children's range centred loosely on b.
        (b - d, b + d)
    };
    for c in (0..tree.clusters.len()).rev() {
        let cl = &tree.clusters[c];
        let mut sum = DVec3::ZERO;
        for &ch in &cl.children {
            sum += state.b(ch) * tree.area(ch);
            let (lo, hi) = if ch & CLUSTER != 0 {
                (
                    lo_c[(ch & !CLUSTER) as usize],
                    hi_c[(ch & !CLUSTER) as usize],
                )
            } else {
                range_e(ch as usize, state)
            };
            lo_c[c] = lo_c[c].min(lo);
            hi_c[c] = hi_c[c].max(hi);
        }
        state.b_c[c] = sum / cl.area.max(1e-300);
        state.db_c[c] = (hi_c[c] - lo_c[c]).max(0.0);
    }
}

/// Jacobi sweeps until the changed power is below the solver tolerance. Returns (residual,
/// H per element (meaningful at leaves), sweeps).
fn sweeps(
    tree: &Tree,
    state: &mut State,
    settings: &HierarchySettings,
    p_emit: f64,
    sweeps_before: usize,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> (f64, Vec<DVec3>, usize) {
    let ne = tree.elements.len();
    let mut h_down = vec![DVec3::ZERO; ne];
    let mut residual = f64::INFINITY;
    let mut done = 0;
    let leaf_area: f64 = tree
        .elements
        .iter()
        .filter(|e| e.first_child == NONE)
        .map(|e| e.area)
        .sum();
    // Radiosities below this are too dim to matter for the relative test.
    let b_floor = 1e-6 * p_emit / leaf_area.max(1e-300);
    for sweep in 0..settings.max_sweeps.max(1) {
        // Gather.
        let gather = |ls: &Vec<(u32, f32)>| -> DVec3 {
            ls.iter().map(|&(s, f)| state.b(s) * f as f64).sum()
        };
        let g_e: Vec<DVec3> = state.links_e.par_iter().map(gather).collect();
        let g_c: Vec<DVec3> = state.links_c.par_iter().map(gather).collect();
        // Push: clusters parents-first (creation order), then elements (parents have lower
        // indices than their children).
        let mut h_c = vec![DVec3::ZERO; tree.clusters.len()];
        for (c, cl) in tree.clusters.iter().enumerate() {
            let h = h_c[c] + g_c[c];
            h_c[c] = h;
            for &ch in &cl.children {
                if ch & CLUSTER != 0 {
                    h_c[(ch & !CLUSTER) as usize] = h;
                }
            }
        }
        for (i, e) in tree.elements.iter().enumerate() {
            let above = if e.parent == NONE {
                DVec3::ZERO
            } else if e.parent & CLUSTER != 0 {
                h_c[(e.parent & !CLUSTER) as usize]
            } else {
                h_down[e.parent as usize]
            };
            h_down[i] = above + g_e[i];
        }
        // Leaves: B = E + rho H; pull up (children have higher indices).
        let mut change = 0.0;
        // Largest change of a leaf's B relative to its B: the power residual alone could stop
        // the sweeps while a dim region (a room lit through a door gap, with a few per cent of
        // the emitted power) is still far from converged.
        let mut max_rel = 0.0f64;
        let mut b_new = vec![DVec3::ZERO; ne];
        let (mut lo, mut hi) = (vec![0.0f64; ne], vec![0.0f64; ne]);
        for i in (0..ne).rev() {
            let e = &tree.elements[i];
            b_new[i] = if e.first_child == NONE {
                tree.prims.emit[e.prim as usize] + e.rho * h_down[i]
            } else {
                let f = e.first_child as usize;
                (f..f + 4)
                    .map(|k| b_new[k] * tree.elements[k].area)
                    .sum::<DVec3>()
                    / e.area
            };
            if e.first_child == NONE {
                lo[i] = b_new[i].max_element();
                hi[i] = lo[i];
            } else {
                let f = e.first_child as usize;
                lo[i] = (f..f + 4).map(|k| lo[k]).fold(f64::INFINITY, f64::min);
                hi[i] = (f..f + 4).map(|k| hi[k]).fold(f64::NEG_INFINITY, f64::max);
            }
            if e.first_child == NONE {
                let d = (b_new[i] - state.b_e[i]).abs().max_element();
                change += d * e.area;
                max_rel = max_rel.max(d / (b_new[i].max_element() + b_floor));
            }
        }
        state.b_e = b_new;
        state.db_e = lo.iter().zip(&hi).map(|(l, h)| h - l).collect();
        pull_clusters(tree, state);
        let previous = residual;
        residual = change / p_emit;
        done = sweep + 1;
        // Links whose factors add up to more than the hemisphere (noisy cluster estimates)
        // would make the sweeps grow without bound: stop rather than return garbage.
        if residual.is_finite()
            && previous.is_finite()
            && sweep > 20
            && residual > previous * 1.5
            && residual > 1.0
        {
            break;
        }
        progress(HierarchyEvent::Sweep(sweeps_before + done, residual));
        if residual < settings.solve_tolerance && max_rel < RELATIVE_SWEEP_TOLERANCE {
            break;
        }
    }
    (residual, h_down, done)
}
