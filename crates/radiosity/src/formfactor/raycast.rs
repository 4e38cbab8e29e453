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

use super::analytic::{clip_to_plane, point_to_polygon};
use super::Context;
use crate::mesh::{bilerp, Patch, PatchMesh};

use glam::DVec3;
use rand::Rng;

/// Sample points with weights (summing to 1) on a patch: cell centres of an s x s grid.
pub fn sample_points(mesh: &PatchMesh, p: &Patch, s: u32, out: &mut Vec<(DVec3, f64)>) {
    out.clear();
    let v: Vec<DVec3> = p.vertices(mesh).collect();
    let s = s as usize;
    if p.n == 4 {
        let at = |a: f64, b: f64| bilerp(&v, a, b);
        let mut total = 0.0;
        for j in 0..s {
            for i in 0..s {
                let (a0, a1) = (i as f64 / s as f64, (i + 1) as f64 / s as f64);
                let (b0, b1) = (j as f64 / s as f64, (j + 1) as f64 / s as f64);
                let cell = [at(a0, b0), at(a1, b0), at(a1, b1), at(a0, b1)];
                let w = crate::scene::polygon_area_vector(&cell).length();
                total += w;
                out.push((at(0.5 * (a0 + a1), 0.5 * (b0 + b1)), w));
            }
        }
        out.iter_mut().for_each(|(_, w)| *w /= total);
    } else {
        // s^2 congruent sub-triangles; their centroids.
        let w = 1.0 / (s * s) as f64;
        let pt = |a: f64, b: f64| v[0] * (1.0 - a - b) + v[1] * a + v[2] * b;
        for j in 0..s {
            for i in 0..s - j {
                let (a, b, sf) = (i as f64, j as f64, s as f64);
                out.push((pt((a + 1.0 / 3.0) / sf, (b + 1.0 / 3.0) / sf), w));
                if i + j + 1 < s {
                    out.push((pt((a + 2.0 / 3.0) / sf, (b + 2.0 / 3.0) / sf), w));
                }
            }
        }
    }
}

/// A uniformly distributed point in stratum `k` of `s x s` on patch `p`.
fn stratified_point(v: &[DVec3], s: usize, k: usize, rng: &mut impl Rng) -> DVec3 {
    let (i, j) = (k % s, k / s);
    let a = (i as f64 + rng.gen::<f64>()) / s as f64;
    let b = (j as f64 + rng.gen::<f64>()) / s as f64;
    if v.len() == 4 {
        bilerp(v, a, b)
    } else {
        // Square -> triangle (Shirley's mapping), which keeps strata compact.
        let r = a.sqrt();
        v[0] * (1.0 - r) + v[1] * (r * (1.0 - b)) + v[2] * (r * b)
    }
}

/// Seed of the shadow-ray jitter for the pair (i, j).
pub fn pair_seed(seed: u64, i: usize, j: usize) -> u64 {
    let mut z = seed
        ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Per-receiver state of a row computation: its sample points.
pub struct Receiver {
    pts: Vec<(DVec3, f64)>,
}

impl Receiver {
    /// Sample points of patch `i`.
    pub fn new(mesh: &PatchMesh, i: usize, samples: u32) -> Receiver {
        let mut pts = Vec::new();
        sample_points(mesh, &mesh.patches[i], samples, &mut pts);
        Receiver { pts }
    }
}

/// F_ij (to j's front) and the share of i's power reaching j's back side, from i's points.
/// Deterministic per (seed, i, j): the row of i and the column of j give the same value.
pub fn entry(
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
    let mut rng = rand_pcg::Pcg32::new(pair_seed(ctx.seed, i, j), 0x0a02_bdbf_7bb3_c0a7);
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
pub fn row(ctx: &Context, i: usize, samples: u32, out: &mut [f32], clip: &mut Vec<DVec3>) -> f64 {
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
pub fn column(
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
