//! Element trees and the cluster hierarchy of the hierarchical solver.
//!
//! Role: the nodes that links connect. Every input primitive (a quad or triangle of a scene
//! polygon, from `mesh::primitives`) is the root of an element tree: a quadtree in the quad's
//! parameter square, or the 4-way midpoint split of a triangle in barycentric coordinates.
//! Children are created on demand (`Tree::split_element`), four at a time, appended to one
//! flat `Vec`. The roots are the leaves of a binary cluster hierarchy built once by a median
//! split on the longest axis of the centroids' bounds (Smits, Arvo & Greenberg 1994; Sillion
//! 1995). A node id is an element index, or a cluster index tagged with `CLUSTER`.
//!
//! Two-sided (`mesh.two_sided`): every primitive also has a back twin, a primitive of its own
//! with the same corners, material and emission whose elements face the other way (corners
//! reversed, normal flipped; the same domains, so its tree can be matched with its front's
//! node for node). Twins are roots like any other and linked with everything; the fronts and
//! the twins are clustered apart (a hierarchy each, the two under one root cluster).
//!
//! Inputs: a validated `Scene`. Outputs: geometry per node (corners, area, centroid, normal,
//! bounds), reflectance (the material's times the texture's mean over the element), emission
//! per primitive, area-uniform points on nodes for the oracle's Monte Carlo estimates.
//!
//! Invariants: parents have lower indices than their children (elements) and clusters are
//! created parents first, which the sweeps' push and pull rely on; zero-area roots are
//! dropped; the build is deterministic (ties broken by index).

use crate::geom::{self, bilerp, lerp_triangle, polygon_area_vector};
use crate::mesh::primitives;
use crate::sample;
use crate::scene::{Scene, Texture};
use glam::{DVec2, DVec3};
use rand::Rng;
use std::f64::consts::PI;

/// Tag of a cluster id in a node id (a node is an element index or a tagged cluster index).
pub(super) const CLUSTER: u32 = 1 << 31;
/// No node (no parent, no child, no root cluster).
pub(super) const NONE: u32 = u32::MAX;

#[derive(Clone)]
pub(super) struct Element {
    pub(super) prim: u32,
    pub(super) n: u8,
    /// Domain corners: (s, t) in the quad's parameter square or barycentric (u, v), in the
    /// front's order also for a back twin (so a twin's children cover the same domains as its
    /// front's, child for child).
    pub(super) dom: [DVec2; 4],
    /// Corners, counter-clockwise seen from the side the element faces: a back twin's are
    /// the points of `dom` in reverse order.
    pub(super) p: [DVec3; 4],
    pub(super) area: f64,
    pub(super) centroid: DVec3,
    pub(super) normal: DVec3,
    pub(super) first_child: u32,
    /// Parent element, or the cluster that holds a root (tagged with CLUSTER).
    pub(super) parent: u32,
    /// Reflectance: the material's times the texture's mean over the element.
    pub(super) rho: DVec3,
}

pub(super) struct Cluster {
    pub(super) lo: DVec3,
    pub(super) hi: DVec3,
    pub(super) area: f64,
    pub(super) children: [u32; 2],
    /// Range of `order` (root elements) below it.
    pub(super) start: u32,
    pub(super) end: u32,
}

pub(super) struct Prims {
    /// Corners (the first `n` of 4), inline: every sample point on an element reads them,
    /// and a list per primitive cost a cache miss each time (a fifth of the refinement's
    /// time at a million triangles).
    pub(super) p: Vec<[DVec3; 4]>,
    /// Corner count, 3 or 4.
    pub(super) n: Vec<u8>,
    pub(super) uv: Vec<Option<Vec<DVec2>>>,
    pub(super) polygon: Vec<usize>,
    pub(super) rho: Vec<DVec3>,
    pub(super) emit: Vec<DVec3>,
    /// Texture index per primitive (into `textures`).
    pub(super) tex: Vec<Option<u32>>,
    pub(super) textures: Vec<Texture>,
    /// Primitives `0..front` are the scene's; in a two-sided tree, primitive `front + k` is
    /// the back twin of primitive `k` (same corners, material and emission, facing the other
    /// way).
    pub(super) front: usize,
}

impl Prims {
    /// Whether `prim` is a back twin.
    pub(super) fn is_back(&self, prim: u32) -> bool {
        prim as usize >= self.front
    }
}

impl Prims {
    /// Texture coordinates at domain point `d` of primitive `prim`, if it has them.
    pub(super) fn uv_at(&self, prim: u32, d: DVec2) -> Option<DVec2> {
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
        if self.n[prim as usize] == 4 {
            bilerp(v, d.x, d.y)
        } else {
            lerp_triangle(&v[..3], d.x, d.y)
        }
    }
}

pub(super) struct Tree {
    pub(super) prims: Prims,
    pub(super) elements: Vec<Element>,
    pub(super) clusters: Vec<Cluster>,
    /// Root elements in cluster order, and prefix sums of their areas.
    pub(super) order: Vec<u32>,
    pub(super) prefix: Vec<f64>,
    pub(super) root_cluster: u32,
    /// The luminaires' first shot per element (`solve::first_shot`, the mean illuminance
    /// over it), for the elements made so far; empty when the scene has no luminaires.
    pub(super) lum: Vec<DVec3>,
}

fn make_element(prims: &Prims, prim: u32, n: u8, dom: [DVec2; 4], parent: u32) -> Element {
    let mut p = [DVec3::ZERO; 4];
    for k in 0..n as usize {
        p[k] = prims.at(prim, dom[k]);
    }
    let av = polygon_area_vector(&p[..n as usize]);
    let area = av.length();
    let centroid = p[..n as usize].iter().copied().sum::<DVec3>() / n as f64;
    // A back twin: the same domain, points, area and centroid as its front (computed in the
    // front's order, so they are the same numbers), the corners reversed and the normal
    // flipped.
    let back = prims.is_back(prim);
    if back {
        p[..n as usize].reverse();
    }
    let normal = av / area.max(1e-300);
    let mut rho = prims.rho[prim as usize];
    if let Some(t) = prims.tex[prim as usize] {
        let uv: Option<Vec<DVec2>> = (0..n as usize).map(|k| prims.uv_at(prim, dom[k])).collect();
        if let Some(uv) = uv {
            rho *= prims.textures[t as usize].mean_over(&uv);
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
        normal: if back { -normal } else { normal },
        first_child: NONE,
        parent,
    }
}

impl Tree {
    /// The element roots and cluster hierarchy of `scene`; `two_sided`: every primitive also
    /// gets a back twin (see [`Prims::front`]), whose roots follow all the front roots in the
    /// same order, so that root `k + roots / 2` is the twin of root `k`.
    pub(super) fn build(scene: &Scene, two_sided: bool) -> Tree {
        let mut prims = Prims {
            p: Vec::new(),
            n: Vec::new(),
            uv: Vec::new(),
            polygon: Vec::new(),
            rho: Vec::new(),
            emit: Vec::new(),
            tex: Vec::new(),
            textures: Vec::new(),
            front: 0,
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
                let mut corners = [DVec3::ZERO; 4];
                corners[..pr.p.len()].copy_from_slice(&pr.p);
                prims.p.push(corners);
                prims.n.push(pr.p.len() as u8);
                prims.uv.push(pr.uv);
                prims.polygon.push(i);
                prims.rho.push(m.rho);
                prims.emit.push(m.emission * PI);
            }
        }
        prims.front = prims.p.len();
        if two_sided {
            // The twins: the same corners (the element reverses them), texture coordinates,
            // polygon, reflectance, emission and texture as make_two_sided gives a back patch.
            for k in 0..prims.front {
                prims.p.push(prims.p[k]);
                prims.n.push(prims.n[k]);
                prims.uv.push(prims.uv[k].clone());
                prims.polygon.push(prims.polygon[k]);
                prims.rho.push(prims.rho[k]);
                prims.emit.push(prims.emit[k]);
                prims.tex.push(prims.tex[k]);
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
        let root = |i: usize| {
            let n = prims.n[i];
            make_element(&prims, i as u32, n, if n == 4 { unit } else { tri }, NONE)
        };
        let mut elements: Vec<Element> = (0..prims.front)
            .map(root)
            .filter(|e| e.area > 0.0)
            .collect();
        if two_sided {
            // The twins of the roots kept (a twin's area is its front's, so the same are kept).
            let twins: Vec<Element> = elements
                .iter()
                .map(|e| root(e.prim as usize + prims.front))
                .collect();
            elements.extend(twins);
        }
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
        } else if two_sided {
            // The fronts and the twins in a hierarchy each, under one root: a twin's centroid
            // is its front's, so one hierarchy would pair them in every small cluster, and a
            // cluster's irradiance goes to all its elements alike (the isotropic cluster
            // approximation): half of what reaches a front would go to the twin facing away.
            // Apart, a cluster of twins faces as its fronts' cluster does, the other way.
            let half = order.len() / 2;
            let (lo, hi) = geom::bounds(
                elements
                    .iter()
                    .flat_map(|e| e.p[..e.n as usize].iter().copied()),
            );
            let area = elements.iter().map(|e| e.area).sum();
            let id = clusters.len() as u32;
            clusters.push(Cluster {
                lo,
                hi,
                area,
                children: [NONE; 2],
                start: 0,
                end: order.len() as u32,
            });
            let (a, b) = order.split_at_mut(half);
            let ca = split(&mut elements, a, 0, &mut clusters);
            let cb = split(&mut elements, b, half as u32, &mut clusters);
            for (c, node) in [ca, cb].into_iter().enumerate() {
                if node & CLUSTER == 0 {
                    elements[node as usize].parent = id | CLUSTER;
                }
                clusters[id as usize].children[c] = node;
            }
            id | CLUSTER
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
            lum: Vec::new(),
        }
    }

    /// Whether `node` may be split: clusters always, elements down to 4 x `min_area`.
    pub(super) fn splittable(&self, node: u32, min_area: f64) -> bool {
        node & CLUSTER != 0 || self.elements[node as usize].area >= 4.0 * min_area
    }

    pub(super) fn area(&self, node: u32) -> f64 {
        if node & CLUSTER != 0 {
            self.clusters[(node & !CLUSTER) as usize].area
        } else {
            self.elements[node as usize].area
        }
    }

    /// Bounding box.
    pub(super) fn bounds(&self, node: u32) -> (DVec3, DVec3) {
        if node & CLUSTER != 0 {
            let c = &self.clusters[(node & !CLUSTER) as usize];
            (c.lo, c.hi)
        } else {
            let e = &self.elements[node as usize];
            geom::bounds(e.p[..e.n as usize].iter().copied())
        }
    }

    /// The emitted radiosity pi Ke of element `i` (its primitive's).
    pub(super) fn emission(&self, i: usize) -> DVec3 {
        self.prims.emit[self.elements[i].prim as usize]
    }

    /// The source term of element `i`: its emitted radiosity pi Ke, plus the reflected first
    /// shot of the luminaires (rho H_lum) where there is one.
    pub(super) fn source(&self, i: usize) -> DVec3 {
        self.emission(i) + self.elements[i].rho * self.lum_at(i)
    }

    /// The luminaires' first shot at element `i` (zero without luminaires).
    pub(super) fn lum_at(&self, i: usize) -> DVec3 {
        self.lum.get(i).copied().unwrap_or(DVec3::ZERO)
    }

    pub(super) fn element_children(&self, e: u32) -> Option<[u32; 4]> {
        let f = self.elements[e as usize].first_child;
        (f != NONE).then(|| [f, f + 1, f + 2, f + 3])
    }

    pub(super) fn split_element(&mut self, e: u32) {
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
    pub(super) fn element_point(&self, e: &Element, a: f64, b: f64) -> DVec3 {
        let dp = sample::square_to_patch(&e.dom[..e.n as usize], a, b);
        self.prims.at(e.prim, dp)
    }

    /// Draws area-uniform points on `nodes`, one each: the uniforms each draw takes from
    /// `rng` (for a cluster one to pick the element by area, then two for the point on it),
    /// in the order one draw after another consumes them, and the element each picks, its
    /// loads hinted (see [`crate::prefetch`]). [`Tree::draw_point`] turns a draw into its
    /// point. All elements are picked and hinted before any is read: they lie all over the
    /// tree, and one draw after another waited for each of their cache misses in turn
    /// (searching the area prefix sums of all draws in lockstep as well gained nothing
    /// measurable).
    pub(super) fn draws<const N: usize>(
        &self,
        nodes: [u32; N],
        rng: &mut impl Rng,
    ) -> [(&Element, [f64; 2]); N] {
        // The uniforms, and for a cluster its range of `prefix` and the area to find in it.
        let mut uv = [[0.0f64; 2]; N];
        let mut key = [0.0f64; N];
        let mut lo = [0usize; N];
        let mut size = [0usize; N];
        for j in 0..N {
            if nodes[j] & CLUSTER != 0 {
                let c = &self.clusters[(nodes[j] & !CLUSTER) as usize];
                let (a0, a1) = (self.prefix[c.start as usize], self.prefix[c.end as usize]);
                key[j] = a0 + rng.gen::<f64>() * (a1 - a0);
                lo[j] = c.start as usize;
                size[j] = (c.end - c.start) as usize + 1;
            }
            uv[j] = [rng.gen(), rng.gen()];
        }
        let picks: [&Element; N] = std::array::from_fn(|j| {
            let e = if nodes[j] & CLUSTER != 0 {
                let count = self.prefix[lo[j]..lo[j] + size[j]].partition_point(|&x| x <= key[j]);
                let k = count.clamp(1, size[j] - 1) - 1;
                &self.elements[self.order[lo[j] + k] as usize]
            } else {
                &self.elements[nodes[j] as usize]
            };
            crate::prefetch::lines(e);
            e
        });
        for e in &picks {
            self.prefetch_prim(e);
        }
        std::array::from_fn(|j| (picks[j], uv[j]))
    }

    /// The point of one of [`Tree::draws`] and the normal there.
    pub(super) fn draw_point(&self, (e, [a, b]): (&Element, [f64; 2])) -> (DVec3, DVec3) {
        (self.element_point(e, a, b), e.normal)
    }

    /// Hints the loads of element `e`'s primitive (see [`crate::prefetch`]).
    pub(super) fn prefetch_prim(&self, e: &Element) {
        if let (Some(p), Some(n)) = (
            self.prims.p.get(e.prim as usize),
            self.prims.n.get(e.prim as usize),
        ) {
            crate::prefetch::lines(p);
            crate::prefetch::lines(n);
        }
    }
}

/// Bytes per element: the struct, its B, dB and link list in the solver state.
const ELEMENT_BYTES: u64 = std::mem::size_of::<Element>() as u64 + 48 + 24;
/// Bytes per link: source and factor.
const LINK_BYTES: u64 = 8;

/// Estimated bytes of the tree and `links` links (the memory budget's measure).
pub(super) fn memory(tree: &Tree, links: usize) -> u64 {
    tree.elements.len() as u64 * ELEMENT_BYTES
        + tree.clusters.len() as u64 * (std::mem::size_of::<Cluster>() as u64 + 48)
        + links as u64 * LINK_BYTES
}
