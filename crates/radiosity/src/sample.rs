//! Ground floor: seeds, random streams, and the maps from uniforms to points and directions.
//!
//! Role: every random choice of the library starts here. A generator is made per item (a
//! patch pair, a pixel, a node, a cache record) from the run's seed and the item's two
//! indices by [`rng`], on a *stream* of its own use (the constants of [`stream`]), so
//! results are deterministic for a seed and independent of the thread count, and two uses
//! that see the same item still draw independent numbers. The rest of the module turns
//! uniforms into what the stages sample: strata, points on quads, triangles and convex
//! polygons, quadrature points, cosine-weighted directions in an orthonormal frame.
//! Deterministic geometry (areas, interpolation, clipping) is in [`crate::geom`].
//!
//! Inputs: a `u64` seed and indices, or a generator and unit-square points (a, b) in [0, 1)^2.
//! Outputs: `rand_pcg::Pcg32` generators, points, directions, weights.
//!
//! Invariants: the stream values, [`pair_seed`]'s mixing and the floating-point operations of
//! each map are part of the results (every matrix and image depends on them): they are the
//! values and operations the callers used before they were gathered here, and changing any of
//! them gives a new noise realization of every output.
//!
//! References: O'Neill 2014, "PCG: a family of simple fast space-efficient statistically good
//! algorithms for random number generation" (the generator and its streams); Steele, Lea &
//! Flood 2014, "Fast splittable pseudorandom number generators" (the SplitMix64 finalizer of
//! [`pair_seed`]); Shirley 1990, "Nonuniform random point sets via warping" (square to
//! triangle); Malley's method (cosine-weighted hemisphere directions from a disk).

use crate::geom::{bilerp, polygon_area_vector};
use glam::DVec3;
use rand::Rng;
use std::f64::consts::PI;

/// The streams (PCG32 sequence selectors) of the library's generators, one per use. The values
/// are those each use had before they were named here; keep them, or every output changes.
pub mod stream {
    /// Ray-cast form factors (`formfactor::raycast::entry`), pair (i, j): the jittered end
    /// points of the shadow rays on patch j. The row of i and the column of j draw the same
    /// numbers, so gathering and shooting solve the same system.
    pub const FORM_FACTOR: u64 = 0x0a02_bdbf_7bb3_c0a7;
    /// Hierarchical oracle, element-to-element link factor (`solve::hierarchical::oracle`,
    /// `ee_factor`), pair (receiver, source): the stratified points on the source.
    pub const LINK_FACTOR: u64 = 0x5851_f42d;
    /// Hierarchical oracle, hidden-pair test of 4 x 4 rays (`hidden_16`), pair (source,
    /// receiver): the stratified points on the source.
    pub const LINK_HIDDEN: u64 = 0x2545_f491;
    /// Hierarchical oracle, shadow-edge test of 4 x 4 rays (`mixed_16`), pair (receiver,
    /// source): the stratified points on the source.
    pub const LINK_EDGE: u64 = 0x7f4a_7c15_9e37;
    /// Hierarchical oracle, link with a cluster at either end (`mc_factor`), pair (receiver,
    /// source): the area-uniform point pairs.
    pub const CLUSTER_FACTOR: u64 = 0x1405_7b7e;
    /// Camera samples (`render::render_image`), pair (x, y) of the pixel: sub-pixel positions,
    /// the pixel's gather-cell permutation, light samples, gather rays, path-traced bounces.
    pub const PIXEL: u64 = 0x5851_f42d_4c95_7f2d;
    /// Irradiance-cache records (`render::cache`), pair (pixel index, level spacing) with the
    /// seed salted by [`CACHE_SALT`]: the record's gather rays.
    pub const CACHE_RECORD: u64 = 0x2545_f491_4f6c_dd1d;
    /// Seed salt of the irradiance-cache records: XORed into the run's seed before
    /// [`super::pair_seed`], so a record's pair (k, spacing) never meets a pixel's (x, y) seed.
    pub const CACHE_SALT: u64 = 0x1c4e_5a7f;
    /// Node gather (`render::gather::node_indirect`), pair (node, `usize::MAX`): the gather rays.
    pub const NODE_GATHER: u64 = 0x9e37_79b9_7f4a_7c15;
    /// Irradiance probes (`render::gather::probe_irradiance`): the run's seed itself (no pair),
    /// light samples and gather rays.
    pub const PROBE: u64 = 0xda3e_39cb_94b9_5bdb;
    /// Measured points (`render::meter::measure`), pair (point index, 0): the shadow rays to
    /// the emitters and the gather rays.
    pub const METER: u64 = 0x7c3f_0b1d_d5a1_6e93;
    /// Measured group means (`measure::group_means`), pair (group, 0): the area-stratified
    /// points on the group's surfaces.
    pub const GROUP_MEAN: u64 = 0x3b9a_ca07_e1f2_4d55;
    /// The solution's final gather (`render::regather`), per patch and pass.
    pub const REGATHER: u64 = 0x6a09_e667_f3bc_c909;
    /// The luminaires' first shot (`solve::first_shot`), per patch (patch, 0) or hierarchical
    /// element (element, 1): the jittered points.
    pub const FIRST_SHOT: u64 = 0x3c6e_f372_fe94_f82b;
    /// The luminaires' flux bookkeeping (`solve::first_shot::escape`), per luminaire.
    pub const LUMINAIRE_ESCAPE: u64 = 0xa54f_f53a_5f1d_36f1;
}

/// Seed of the generator for the item (i, j) of a run with `seed` (a patch pair, a pixel, a
/// node): the indices mixed into the seed, then the SplitMix64 finalizer.
pub fn pair_seed(seed: u64, i: usize, j: usize) -> u64 {
    let mut z = seed
        ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator of item (a, b) on `stream` (one of [`stream`]'s constants).
pub fn rng(seed: u64, a: usize, b: usize, stream: u64) -> rand_pcg::Pcg32 {
    rand_pcg::Pcg32::new(pair_seed(seed, a, b), stream)
}

/// The generator with state `seed` itself on `stream`, for a use with no item indices.
pub fn rng_unpaired(seed: u64, stream: u64) -> rand_pcg::Pcg32 {
    rand_pcg::Pcg32::new(seed, stream)
}

/// The probability of item `k` of a cumulative distribution `cdf` (its step at `k`).
#[inline]
pub fn cdf_step(cdf: &[f64], k: usize) -> f64 {
    cdf[k] - if k > 0 { cdf[k - 1] } else { 0.0 }
}

/// The item of the cumulative distribution `cdf` that the uniform `u` (scaled like `cdf`)
/// picks: the first whose cumulative value reaches `u` (the last one for rounding at the top).
#[inline]
pub fn cdf_pick(cdf: &[f64], u: f64) -> usize {
    cdf.partition_point(|c| *c < u).min(cdf.len() - 1)
}

/// A uniform in stratum `k` of `n` equal strata of [0, 1): `(k + xi) / n`, one draw.
#[inline]
pub fn stratum(k: usize, n: usize, rng: &mut impl Rng) -> f64 {
    (k as f64 + rng.gen::<f64>()) / n as f64
}

/// An orthonormal basis (t, s) of the plane perpendicular to the unit vector `n`; (t, s, n) is
/// right-handed.
pub fn basis(n: DVec3) -> (DVec3, DVec3) {
    let t = n.any_orthonormal_vector();
    (t, n.cross(t))
}

/// Cosine-distributed direction around `n` from the unit square point (a, b):
/// sin^2 theta = a, phi = 2 pi b, in the frame of [`basis`].
pub fn cosine_dir(n: DVec3, a: f64, b: f64) -> DVec3 {
    let (t, s) = basis(n);
    let r = a.sqrt();
    let phi = 2.0 * PI * b;
    (t * (r * phi.cos()) + s * (r * phi.sin()) + n * (1.0 - a).max(0.0).sqrt()).normalize()
}

/// The point of triangle (c0, c1, c2) for the unit square point (a, b) (Shirley's mapping:
/// area-uniform, and strata of the square stay compact on the triangle).
pub fn square_to_triangle<T>(c0: T, c1: T, c2: T, a: f64, b: f64) -> T
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let r = a.sqrt();
    c0 * (1.0 - r) + c1 * (r * (1.0 - b)) + c2 * (r * b)
}

/// The point of a quad or triangle with `corners` (4 or 3) for the unit square point (a, b):
/// bilinear on a quad (uniform in its parameters), [`square_to_triangle`] on a triangle.
pub fn square_to_patch<T>(corners: &[T], a: f64, b: f64) -> T
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    if corners.len() == 4 {
        bilerp(corners, a, b)
    } else {
        square_to_triangle(corners[0], corners[1], corners[2], a, b)
    }
}

/// A point of the convex polygon `poly` from two uniforms: a fan triangle chosen by area
/// with `u`, then a uniform point in it (`u` rescaled, `v`).
pub fn point_in_polygon(poly: &[DVec3], u: f64, v: f64) -> DVec3 {
    let m = poly.len();
    let area = |k: usize| (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]).length();
    let total: f64 = (1..m - 1).map(area).sum();
    let mut acc = 0.0;
    let mut k = 1;
    let mut uu = u;
    while k < m - 1 {
        let a = area(k) / total.max(1e-300);
        if uu <= acc + a || k == m - 2 {
            uu = ((uu - acc) / a.max(1e-300)).clamp(0.0, 1.0);
            break;
        }
        acc += a;
        k += 1;
    }
    square_to_triangle(poly[0], poly[k], poly[k + 1], uu, v)
}

/// Quadrature points with weights (summing to 1) on a quad or triangle with corners `v`: the
/// cell centres of an s x s grid in the quad's parameters, weighted by cell area, or the
/// centroids of the s^2 congruent sub-triangles of a triangle, weighted equally.
pub fn cell_centres(v: &[DVec3], s: u32, out: &mut Vec<(DVec3, f64)>) {
    out.clear();
    let s = s as usize;
    if v.len() == 4 {
        let at = |a: f64, b: f64| bilerp(v, a, b);
        let mut total = 0.0;
        for j in 0..s {
            for i in 0..s {
                let (a0, a1) = (i as f64 / s as f64, (i + 1) as f64 / s as f64);
                let (b0, b1) = (j as f64 / s as f64, (j + 1) as f64 / s as f64);
                let cell = [at(a0, b0), at(a1, b0), at(a1, b1), at(a0, b1)];
                let w = polygon_area_vector(&cell).length();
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_distinct() {
        use stream::*;
        let all = [
            FORM_FACTOR,
            LINK_FACTOR,
            LINK_HIDDEN,
            CLUSTER_FACTOR,
            PIXEL,
            CACHE_RECORD,
            NODE_GATHER,
            PROBE,
        ];
        for (k, a) in all.iter().enumerate() {
            for b in &all[k + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn cosine_directions_are_unit_and_in_the_hemisphere() {
        let n = DVec3::new(0.3, -0.5, 0.8).normalize();
        let mut g = rng(1, 2, 3, stream::PIXEL);
        for _ in 0..1000 {
            let d = cosine_dir(n, g.gen(), g.gen());
            assert!((d.length() - 1.0).abs() < 1e-12);
            assert!(d.dot(n) >= 0.0);
        }
        let (t, s) = basis(n);
        assert!(t.dot(n).abs() < 1e-12 && s.dot(n).abs() < 1e-12 && t.dot(s).abs() < 1e-12);
    }

    #[test]
    fn quadrature_weights_sum_to_one() {
        let quad = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(2.5, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ];
        let mut out = Vec::new();
        for s in 1..5 {
            for v in [&quad[..], &quad[..3]] {
                cell_centres(v, s, &mut out);
                assert_eq!(out.len(), (s * s) as usize);
                let w: f64 = out.iter().map(|p| p.1).sum();
                assert!((w - 1.0).abs() < 1e-12);
            }
        }
    }
}
