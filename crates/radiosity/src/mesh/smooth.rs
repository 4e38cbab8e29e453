//! The smooth reconstruction of a per-patch field (radiosity B, irradiance, reflected B) over
//! the patch mesh: what the smooth display shows, what gather rays read where they hit, what
//! probes and the `.glb` carry.
//!
//! Method: a limited linear reconstruction, as finite-volume schemes reconstruct cell means
//! (van Leer 1979, MUSCL; Barth and Jespersen 1989, "The design and application of upwind
//! schemes on unstructured meshes", for the limiter, here relaxed by the threshold). The node
//! values start as the area-weighted means of the patches around each node
//! ([`PatchMesh::node_values`]); then
//!
//! 1. a few Jacobi sweeps of the least-squares fit of the nodes to the patch means move each
//!    node by the weighted mean of its patches' residuals (patch value less the mean of its
//!    interpolant), kept at or above 0, T-junctions re-anchored: continuous, and it
//!    extrapolates to a surface's boundary (where one-sided node averages are first order);
//! 2. each patch's interpolant is shifted by what is left of its residual and, where the
//!    shift would take a corner outside the range of the values around it (a dark patch next
//!    to a small bright one, as at the edge of the light through a slot, would otherwise
//!    fall below its neighbours or below 0), its slope is scaled down toward the flat value,
//!    per colour channel: the patch keeps its mean, and no value is negative;
//! 3. each polygon's reconstruction (each side's) is scaled so that its total is its
//!    patches' total.
//!
//! Steps 1 and 2 see only the part of a residual beyond [`NOISE`] (10 %) of the patch's value: within
//! it, a residual is the gathers' per-leaf noise, which the node averages are there to
//! filter; beyond it, a sharp change that the averages would smear into a bias.
//!
//! Value at a point of patch i: `s_i * interp(x) + o_i` per channel, with `interp` the
//! barycentric interpolation of the node values over the patch's triangle (quads as two
//! triangles, `Patch::triangles`), `m_i` its mean over the patch, `t_i` the patch's value (its
//! mean over its exposed part, see [`PatchMesh::exposure`]), `o_i = t'_i - s_i m_i` with
//! `t'_i` within 10 % of `t_i`, and `s_i` in [0, 1] the largest that keeps every corner within
//! the range of the patch's neighbours' values and its own corner nodes, widened by 10 % of
//! `t_i` and never below 0; then both scaled by the polygon's factor.
//!
//! Why: plain node averages are not mean-preserving where the field changes sharply between
//! patches of different sizes (and T-junction nodes take their coarse edge's values). A patch
//! of slot light refined into small leaves in a dark field spreads its light over the large
//! dark leaves around it: on the slot rooms of `tests/hierarchical.rs` the smooth display read
//! +5.5 % (+10.2 % with a bound relative to dark receivers) while the leaves' own values read
//! within 0.3 % of the path tracer; with this reconstruction -0.09 % (-0.33 %).
//!
//! Where the field is smooth the shift is zero or second order in the patch size, so
//! neighbouring patches meet without a visible step; at a sharp change they meet with one, as
//! the light does.

use super::PatchMesh;
use crate::geom::barycentric;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Sweeps of the continuous fit (see [`SmoothField::new`]).
const SWEEPS: usize = 8;
/// Step of each sweep, as a share of the nodes' weighted mean residual.
const RELAX: f64 = 1.0;
/// Share of a patch's value up to which its interpolant's mean may differ from it (the
/// threshold of [`excess`]). The patch values carry the noise of the gathers that made them
/// (a few per cent per leaf); the node averages filter it, and a reconstruction that kept
/// every leaf's mean exactly shows it as blotches (the Cornell box's back wall and ceiling
/// mottled). Residuals from sharp changes are far larger (a dark leaf next to slot light
/// read at twice its value). Slot rooms of `tests/hierarchical.rs`, smooth display, image
/// mean against the path tracer: +5.5 % with node averages alone; at a threshold of 0, 0.05,
/// 0.1, 0.2: -0.14, -0.19, -0.51, -1.17 %.
const NOISE: f64 = 0.1;

/// What of the residual `target - mean` is corrected, per channel: nothing up to [`NOISE`] x
/// `target` (a residual within the patch values' own noise is left to the node averages),
/// beyond it the residual shrunk by the non-negative garrote (Breiman 1995), `r (1 - (t /
/// r)^2)` with `t` the threshold, so that a large residual (a sharp change) is corrected
/// almost whole and the correction grows from 0 without a step.
fn excess(target: DVec3, mean: DVec3) -> DVec3 {
    let r = target - mean;
    let t = target * NOISE;
    let shrink = |r: f64, t: f64| {
        if r.abs() > t {
            r * (1.0 - (t / r) * (t / r))
        } else {
            0.0
        }
    };
    DVec3::new(shrink(r.x, t.x), shrink(r.y, t.y), shrink(r.z, t.z))
}

/// A per-patch field reconstructed over the mesh (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct SmoothField {
    /// Node values: area-weighted means of the patches around each node, T-junctions anchored.
    pub nodes: Vec<DVec3>,
    /// Per patch, (slope factor s, offset o) per channel.
    limit: Vec<(Vec3, Vec3)>,
}

impl SmoothField {
    /// Reconstructs `per_patch` (one value per patch of `mesh`, non-negative).
    pub fn new(mesh: &PatchMesh, per_patch: &[DVec3]) -> SmoothField {
        let mut nodes = mesh.node_values(per_patch);
        // Per patch: its value over its exposed part, and the weight of each corner in the
        // interpolant's mean (each triangle's corners a third of its area).
        let prep: Vec<(DVec3, [f64; 4], f64)> = (0..mesh.patches.len())
            .into_par_iter()
            .map(|i| {
                let p = &mesh.patches[i];
                let exposed = mesh.exposure.get(i).map_or(1.0, |&f| f as f64);
                let target = if exposed > 0.0 {
                    per_patch[i] / exposed
                } else {
                    per_patch[i]
                }
                .max(DVec3::ZERO);
                let pos = |c: u32| mesh.nodes[c as usize].position;
                let mut w = [0.0; 4];
                let mut area = 0.0;
                for t in &[[0, 1, 2], [0, 2, 3]][..p.n as usize - 2] {
                    let c = t.map(|j| p.corners[j]);
                    let a = (pos(c[1]) - pos(c[0]))
                        .cross(pos(c[2]) - pos(c[0]))
                        .length();
                    for j in t {
                        w[*j] += a / 3.0;
                    }
                    area += a;
                }
                if area > 0.0 && area.is_finite() {
                    w.iter_mut().for_each(|x| *x /= area);
                } else {
                    w = [1.0 / p.n as f64; 4];
                    w[p.n as usize..].iter_mut().for_each(|x| *x = 0.0);
                }
                (target, w, p.area * exposed)
            })
            .collect();
        let mean_of = |nodes: &[DVec3], i: usize| {
            let p = &mesh.patches[i];
            let w = &prep[i].1;
            (0..p.n as usize)
                .map(|k| nodes[p.corners[k] as usize] * w[k])
                .sum::<DVec3>()
        };
        // Continuous part: move the nodes toward values whose patch means are the patches'
        // values (Jacobi sweeps of the least-squares fit, each node by the weighted mean of
        // its patches' residuals), kept at or above 0 and T-junctions re-anchored.
        let mut weight = vec![0.0f64; nodes.len()];
        for (p, x) in mesh.patches.iter().zip(&prep) {
            for &c in &p.corners[..p.n as usize] {
                weight[c as usize] += x.2;
            }
        }
        let mut delta = vec![DVec3::ZERO; nodes.len()];
        for _ in 0..SWEEPS {
            delta.iter_mut().for_each(|d| *d = DVec3::ZERO);
            for (i, p) in mesh.patches.iter().enumerate() {
                let r = excess(prep[i].0, mean_of(&nodes, i)) * prep[i].2;
                for &c in &p.corners[..p.n as usize] {
                    delta[c as usize] += r;
                }
            }
            for ((n, d), w) in nodes.iter_mut().zip(&delta).zip(&weight) {
                if *w > 0.0 {
                    *n = (*n + *d * (RELAX / *w)).max(DVec3::ZERO);
                }
            }
            mesh.apply_anchors(&mut nodes);
        }
        // Exact part, per patch: the remaining residual's excess as an offset, the slope
        // scaled down where the offset would take a corner out of its range. The range: the values of the patches around it
        // (sharing a node) and its own corner nodes (which the sweeps may have extrapolated
        // past them at a boundary), widened by the threshold (so that a smooth peak is not
        // clipped), never below 0 (Barth and Jespersen's limiter, relaxed). A positivity
        // limit alone let a dark patch next to a bright one fall to 0 at its far corners: a
        // lightmap texel at the foot of a thin slab gathered 0.04 % of the lit floor's light
        // there instead of about 2 % (`tests/lightmap.rs`).
        let mut node_lo = vec![DVec3::splat(f64::INFINITY); nodes.len()];
        let mut node_hi = vec![DVec3::ZERO; nodes.len()];
        for (p, x) in mesh.patches.iter().zip(&prep) {
            for &c in &p.corners[..p.n as usize] {
                node_lo[c as usize] = node_lo[c as usize].min(x.0);
                node_hi[c as usize] = node_hi[c as usize].max(x.0);
            }
        }
        let shaped: Vec<(DVec3, DVec3, DVec3)> = (0..mesh.patches.len())
            .into_par_iter()
            .map(|i| {
                let p = &mesh.patches[i];
                let mean = mean_of(&nodes, i);
                if !mean.is_finite() {
                    return (DVec3::ZERO, prep[i].0, prep[i].0);
                }
                let target = mean + excess(prep[i].0, mean);
                let corners = &p.corners[..p.n as usize];
                let margin = prep[i].0 * NOISE;
                let lo = corners.iter().fold(prep[i].0, |m, &c| {
                    m.min(node_lo[c as usize]).min(nodes[c as usize])
                }) - margin;
                let hi = corners.iter().fold(prep[i].0, |m, &c| {
                    m.max(node_hi[c as usize]).max(nodes[c as usize])
                }) + margin;
                let lo = lo.max(DVec3::ZERO);
                let mut s = DVec3::ONE;
                for &c in corners {
                    let d = nodes[c as usize] - mean;
                    for k in 0..3 {
                        let v = target[k] + s[k] * d[k];
                        if v < lo[k] && d[k] < 0.0 {
                            s[k] = ((lo[k] - target[k]) / d[k]).clamp(0.0, 1.0);
                        } else if v > hi[k] && d[k] > 0.0 {
                            s[k] = ((hi[k] - target[k]) / d[k]).clamp(0.0, 1.0);
                        }
                    }
                }
                (s, target - s * mean, target)
            })
            .collect();
        // What the threshold leaves is small per patch but one-signed where the light curves
        // (a peak's patches read low, its flanks high, and only the flanks' residuals are
        // large against their own values): each polygon's (each side's) reconstruction is
        // scaled so that its total is the patches' total.
        let front = mesh.front_patches.min(mesh.patches.len());
        let group = |i: usize| 2 * mesh.patches[i].polygon as usize + usize::from(i >= front);
        let groups = (0..mesh.patches.len())
            .map(|i| group(i) + 1)
            .max()
            .unwrap_or(0);
        let (mut want, mut shown) = (vec![DVec3::ZERO; groups], vec![DVec3::ZERO; groups]);
        for (i, x) in shaped.iter().enumerate() {
            want[group(i)] += prep[i].0 * prep[i].2;
            shown[group(i)] += x.2 * prep[i].2;
        }
        let scale: Vec<DVec3> = want
            .iter()
            .zip(&shown)
            .map(|(w, d)| {
                let k = |w: f64, d: f64| if d > 0.0 && w.is_finite() { w / d } else { 1.0 };
                DVec3::new(k(w.x, d.x), k(w.y, d.y), k(w.z, d.z))
            })
            .collect();
        let limit = shaped
            .iter()
            .enumerate()
            .map(|(i, (s, o, _))| {
                let k = scale[group(i)];
                ((*s * k).as_vec3(), (*o * k).as_vec3())
            })
            .collect();
        SmoothField { nodes, limit }
    }

    /// The field at barycentrics (u, v) of triangle `corners` (node indices) of `patch`.
    #[inline]
    pub fn at(&self, patch: u32, corners: [u32; 3], u: f64, v: f64) -> DVec3 {
        let c = corners.map(|k| self.nodes[k as usize]);
        self.apply(patch, barycentric(&c, u, v))
    }

    /// The field on `patch` where the node interpolation is `node_value` (at a corner, or a
    /// point on an edge interpolated from its corners).
    #[inline]
    pub fn apply(&self, patch: u32, node_value: DVec3) -> DVec3 {
        let (s, o) = self.limit[patch as usize];
        (s.as_dvec3() * node_value + o.as_dvec3()).max(DVec3::ZERO)
    }

    /// The field at node `node` as patch `patch` sees it.
    #[inline]
    pub fn corner(&self, patch: u32, node: u32) -> DVec3 {
        self.apply(patch, self.nodes[node as usize])
    }

    /// The first patch whose limiter is not finite, and how many are not; None when all are.
    pub fn non_finite_patches(&self) -> Option<(usize, usize)> {
        let bad = |(s, o): &(Vec3, Vec3)| !(s.is_finite() && o.is_finite());
        let first = self.limit.iter().position(bad)?;
        Some((first, self.limit.iter().filter(|x| bad(x)).count()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{discretize, Subdivision};
    use crate::scene::{Material, Polygon, Scene};

    /// A 1 x 1 floor in `n` x `n` patches.
    fn floor(n: usize) -> PatchMesh {
        let scene = Scene {
            polygons: vec![Polygon {
                vertices: vec![
                    DVec3::new(0.0, 0.0, 0.0),
                    DVec3::new(0.0, 0.0, 1.0),
                    DVec3::new(1.0, 0.0, 1.0),
                    DVec3::new(1.0, 0.0, 0.0),
                ],
                uvs: None,
                material: 0,
                group: 0,
                origin: "floor".into(),
            }],
            materials: vec![Material::diffuse("white", [0.5; 3])],
            ..Scene::default()
        };
        discretize(&scene, Subdivision::PatchSize(1.0 / n as f64)).unwrap()
    }

    /// The field's mean over patch i (exact: it is linear on each triangle).
    fn patch_mean(mesh: &PatchMesh, f: &SmoothField, i: usize) -> DVec3 {
        let p = &mesh.patches[i];
        let pos = |c: u32| mesh.nodes[c as usize].position;
        let (mut sum, mut area) = (DVec3::ZERO, 0.0);
        for t in p.triangles() {
            let a = (pos(t[1]) - pos(t[0]))
                .cross(pos(t[2]) - pos(t[0]))
                .length();
            sum += t.iter().map(|&c| f.corner(i as u32, c)).sum::<DVec3>() * (a / 3.0);
            area += a;
        }
        sum / area
    }

    #[test]
    fn every_patch_keeps_its_mean_and_no_value_is_negative() {
        // A sharp spot: one bright patch in a dark field, and a black patch next to it.
        let mesh = floor(8);
        let values: Vec<DVec3> = (0..mesh.patches.len())
            .map(|i| match i {
                27 => DVec3::new(100.0, 50.0, 0.0),
                28 => DVec3::ZERO,
                _ => DVec3::splat(0.01 * (1 + i % 5) as f64),
            })
            .collect();
        let f = SmoothField::new(&mesh, &values);
        let (mut total, mut want) = (DVec3::ZERO, DVec3::ZERO);
        for (i, v) in values.iter().enumerate() {
            let m = patch_mean(&mesh, &f, i);
            assert!(
                // Within the threshold, and the polygon's rescaling of what it leaves.
                ((m - *v).abs() - *v * (NOISE + 0.03)).max_element() <= 1e-6,
                "patch {i}: mean {m} against {v}"
            );
            for &c in &mesh.patches[i].corners[..4] {
                assert!(f.corner(i as u32, c).min_element() >= 0.0);
            }
            total += m * mesh.patches[i].area;
            want += *v * mesh.patches[i].area;
        }
        // The black patch stays black; the bright one keeps its light.
        assert!(patch_mean(&mesh, &f, 28).max_element() < 1e-9);
        // The polygon's total is kept (to the f32 the limiter is stored in).
        assert!(
            ((total - want).abs() - want * 1e-6).max_element() < 0.0,
            "{total} vs {want}"
        );
        // The plain node averages are not mean-preserving there: the bright patch's light
        // goes to its neighbours, the black one is lit.
        let node = mesh.node_values(&values);
        let plain = |i: usize| {
            mesh.patches[i].corners[..4]
                .iter()
                .map(|&c| node[c as usize].x)
                .sum::<f64>()
                / 4.0
        };
        assert!(plain(27) < 0.5 * values[27].x, "{}", plain(27));
        assert!(plain(28) > 10.0, "{}", plain(28));
    }

    #[test]
    fn a_smooth_field_stays_continuous_and_its_boundary_is_extrapolated() {
        // A linear field sampled at the patch centroids. Node averages reproduce it at
        // interior nodes; at the boundary they are one-sided (the value half a patch
        // inwards). The sweeps extrapolate there, and patches still meet without steps.
        let n = 8;
        let mesh = floor(n);
        let g = |x: DVec3| DVec3::new(0.1 + 2.0 * x.x + x.z, 3.0 - x.z, 0.5 + x.x);
        let values: Vec<DVec3> = mesh.patches.iter().map(|p| g(p.centroid)).collect();
        let f = SmoothField::new(&mesh, &values);
        let plain = mesh.node_values(&values);
        let (mut step, mut corner_err, mut plain_err) = (0.0f64, 0.0f64, 0.0f64);
        let mut seen: std::collections::HashMap<u32, DVec3> = Default::default();
        for (i, p) in mesh.patches.iter().enumerate() {
            for &c in &p.corners[..4] {
                let v = f.corner(i as u32, c);
                if let Some(w) = seen.insert(c, v) {
                    step = step.max(
                        ((v - w) / g(mesh.nodes[c as usize].position))
                            .abs()
                            .max_element(),
                    );
                }
                let x = mesh.nodes[c as usize].position;
                let rel = |v: DVec3| ((v - g(x)) / g(x)).abs().max_element();
                if (x.x < 1e-9 || x.x > 1.0 - 1e-9) && (x.z < 1e-9 || x.z > 1.0 - 1e-9) {
                    corner_err = corner_err.max(rel(v));
                    plain_err = plain_err.max(rel(plain[c as usize]));
                }
            }
        }
        eprintln!("steps between patches {step:.4}, surface corners {corner_err:.4} (node averages {plain_err:.4})");
        assert!(step < 0.01, "{step}");
        assert!(corner_err < 0.5 * plain_err, "{corner_err} vs {plain_err}");
    }
}
