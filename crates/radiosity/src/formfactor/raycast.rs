//! Ray-cast form factors: the analytic point-to-polygon form factor (Baum et al. 1989) is
//! integrated over `s x s` stratified points x_k of patch i (cell centres, weighted by cell
//! area); each point's contribution is multiplied by the visibility of one shadow ray to a
//! jittered stratified point of patch j (Wallace, Elmquist & Haines 1989, "A ray tracing
//! algorithm for progressive radiosity"). Patch j is first clipped to the front half-space of
//! patch i, so partly hidden patches are exact.
//!
//! F_ij = sum_k w_k F(x_k -> P_j) V(x_k, y_k),   sum_k w_k = 1.
//!
//! Settings: `samples` = s (default 2: 4 points and 4 shadow rays per pair). Unoccluded pairs
//! are exact up to the quadrature over patch i; occluded ones carry the noise of s^2 rays.

use super::analytic::point_to_polygon;
use super::Context;
use crate::geom::clip_to_plane;
use crate::mesh::PatchMesh;
use crate::sample::{self, stream};
use glam::DVec3;
use rand::Rng;

/// A uniformly distributed point in stratum `k` of `s x s` on the patch with corners `v`.
fn stratified_point(v: &[DVec3], s: usize, k: usize, rng: &mut impl Rng) -> DVec3 {
    let (i, j) = (k % s, k / s);
    let a = sample::stratum(i, s, rng);
    let b = sample::stratum(j, s, rng);
    // A triangle through Shirley's mapping, which keeps strata compact.
    sample::square_to_patch(v, a, b)
}

/// Per-receiver state of a row computation: its sample points.
pub(crate) struct Receiver {
    pts: Vec<(DVec3, f64)>,
}

impl Receiver {
    /// Sample points of patch `i`.
    pub fn new(mesh: &PatchMesh, i: usize, samples: u32) -> Receiver {
        let mut pts = Vec::new();
        let v: Vec<DVec3> = mesh.patches[i].vertices(mesh).collect();
        sample::cell_centres(&v, samples, &mut pts);
        Receiver { pts }
    }
}

/// F_ij (to j's front) and the share of i's power reaching j's back side, from i's points.
/// Deterministic per (seed, i, j): the row of i and the column of j give the same value.
pub(crate) fn entry(
    ctx: &Context,
    i: usize,
    j: usize,
    recv: &Receiver,
    samples: u32,
    clip: &mut Vec<DVec3>,
) -> (f64, f64) {
    let mesh = ctx.mesh;
    if i == j {
        return (0.0, 0.0);
    }
    let pi = &mesh.patches[i];
    let pj = &mesh.patches[j];
    let ni = pi.normal;
    let origin0 = pi.centroid;
    let eps = 1e-9 * ctx.scale;
    let mut vj = [DVec3::ZERO; 4];
    let m = pj.n as usize;
    for (k, v) in pj.vertices(mesh).enumerate() {
        vj[k] = v;
    }
    let vj = &vj[..m];
    // Entirely behind (or in) the plane of i: invisible.
    if vj.iter().all(|v| (*v - origin0).dot(ni) <= eps) {
        return (0.0, 0.0);
    }
    clip_to_plane(vj, origin0, ni, clip);
    if clip.len() < 3 {
        return (0.0, 0.0);
    }
    let s = samples as usize;
    let delta = 1e-5 * ctx.scale;
    let mut rng = sample::rng(ctx.seed, i, j, stream::FORM_FACTOR);
    let (mut front_sum, mut back_sum) = (0.0, 0.0);
    for (k, &(x, w)) in recv.pts.iter().enumerate() {
        let side = (x - pj.centroid).dot(pj.normal);
        if side <= 0.0 && ctx.two_sided {
            continue;
        }
        let f = point_to_polygon(x, ni, clip);
        if f <= 0.0 {
            continue;
        }
        let y = stratified_point(vj, s, k % (s * s), &mut rng);
        let o = x + ni * delta;
        let t = y + pj.normal * (delta * side.signum());
        let d = t - o;
        let visible = !ctx
            .occluders
            .occluded(o.as_vec3(), d.as_vec3(), 1e-4, 1.0 - 1e-4);
        if visible {
            if side > 0.0 {
                front_sum += w * f;
            } else {
                back_sum += w * f;
            }
        }
    }
    (front_sum, back_sum)
}

/// Computes row `i` into `out`; returns the share reaching back sides.
pub(crate) fn row(
    ctx: &Context,
    i: usize,
    samples: u32,
    out: &mut [f32],
    clip: &mut Vec<DVec3>,
) -> f64 {
    let recv = Receiver::new(ctx.mesh, i, samples);
    let mut back = 0.0;
    for (j, o) in out.iter_mut().enumerate() {
        let (f, b) = entry(ctx, i, j, &recv, samples, clip);
        *o = f as f32;
        back += b;
    }
    back
}

/// Computes column `i` into `out`: `out[j] = F_ji`, each entry exactly as row `j` has it.
/// `receivers` caches every patch's sample points (filled on first use). Entries are
/// independent, so they are computed in parallel without changing the result.
pub(crate) fn column(
    ctx: &Context,
    i: usize,
    samples: u32,
    out: &mut [f32],
    receivers: &mut Vec<Receiver>,
) {
    use rayon::prelude::*;
    if receivers.len() != ctx.mesh.patches.len() {
        *receivers = (0..ctx.mesh.patches.len())
            .map(|j| Receiver::new(ctx.mesh, j, samples))
            .collect();
    }
    let receivers = &*receivers;
    out.par_chunks_mut(256)
        .enumerate()
        .for_each_init(Vec::new, |clip, (c, chunk)| {
            for (k, o) in chunk.iter_mut().enumerate() {
                let j = c * 256 + k;
                *o = entry(ctx, j, i, &receivers[j], samples, clip).0 as f32;
            }
        });
}
