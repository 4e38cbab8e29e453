//! After the bake: dilation into the padding and seam stitching.
//!
//! - [`dilate`]: rings of empty texels next to baked ones take the mean of their baked (or
//!   already dilated) 8-neighbours, ring by ring, so bilinear filtering and mip-maps at a
//!   chart's border read the chart's own values, not black.
//! - [`seams`]: the edges the instances share in space (same world positions, to f32) whose two
//!   sides lie apart in the lightmap, between faces whose normals differ by less than the
//!   stitch angle (across a sharper crease the irradiance really jumps).
//! - [`stitch`]: along each seam, sample points four per texel of the longer side; at each the
//!   bilinear lookups of the two sides should agree. The nearest texel values (least squares
//!   change from the baked ones) that satisfy these linear constraints, by conjugate gradients
//!   on the constraints' normal equations (a fixed number of iterations in a fixed order:
//!   deterministic, one thread), with two limits that keep every baked texel close to its own
//!   measurement:
//!   - a **trust region**: stitching never moves a baked texel further than a factor
//!     [`STITCH_TRUST`] (2) from its gathered value (T0 / 2 <= T <= 2 T0; a black texel stays
//!     black), enforced exactly by an active set (solve, fix the texels past their bounds at
//!     the bound, solve the rest again). Scale-free, so dark and bright texels are treated
//!     alike. Across a facet edge of a smooth, well-resolved surface the two sides differ by
//!     well under that (a 32 x 16 UV sphere: up to 2.4x between neighbouring facets, texels
//!     moved by at most 1.83x);
//!   - a **resolution test** per seam sample: it is stitched only when all the texels its two
//!     lookups blend lie within a factor of 2^2 = 4 of each other (luminance, each at least the
//!     bake's floor). A larger spread cannot be reconciled within the trust region, and it
//!     means the texels do not resolve the light at the seam: at coarse texels (4 m in
//!     Sponza) one lookup blends a sunlit texel (9.2) and a shadowed one (0.002) whose sample
//!     points lie metres apart, so the two sides' lookups interpolate across a shadow edge at
//!     different sub-texel offsets and disagree by 1000x. Forcing them to agree is what drove
//!     texels gathered at 0.002 to 5.7 (the bench's lightmap error of 416 %).
//!
//!   Padding texels (no measurement of their own) stay within four range widths of the baked
//!   values they are tied to.
//! - [`seam_jump`]: the largest relative difference of the two sides' lookups over the seam
//!   samples (the quantity stitching drives to zero; tests and the report read it).

use super::layout::Layout;
use crate::scene::gltf::PrimitiveInstance;
use glam::{DVec2, DVec3};

/// Dilates a page into its charts' padding: twice the padding and one more ring, so the gap
/// between two charts fills from both sides (the lightmap and the unlit page alike).
pub fn dilate_padding(
    width: u32,
    height: u32,
    values: &mut [DVec3],
    covered: &mut [bool],
    padding: u32,
) {
    dilate(width, height, values, covered, 2 * padding + 1);
}

/// Fills up to `rings` rings of empty texels around the baked ones (`covered` is updated to
/// include them).
pub fn dilate(width: u32, height: u32, values: &mut [DVec3], covered: &mut [bool], rings: u32) {
    let (w, h) = (width as i64, height as i64);
    for _ in 0..rings {
        let mut fill: Vec<(usize, DVec3)> = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let k = (y * w + x) as usize;
                if covered[k] {
                    continue;
                }
                let (mut sum, mut n) = (DVec3::ZERO, 0);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (xx, yy) = (x + dx, y + dy);
                        if (dx, dy) != (0, 0) && xx >= 0 && yy >= 0 && xx < w && yy < h {
                            let j = (yy * w + xx) as usize;
                            if covered[j] {
                                sum += values[j];
                                n += 1;
                            }
                        }
                    }
                }
                if n > 0 {
                    fill.push((k, sum / n as f64));
                }
            }
        }
        if fill.is_empty() {
            break;
        }
        for (k, v) in fill {
            values[k] = v;
            covered[k] = true;
        }
    }
}

/// A seam edge: the same world edge on two sides of the lightmap, as UV endpoints in texel
/// units (`a[0]` and `b[0]` at the same world point).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seam {
    /// One side's endpoints.
    pub a: [DVec2; 2],
    /// The other side's.
    pub b: [DVec2; 2],
}

/// A world position's exact f32 bits (a seam's endpoints are the same vertices on both sides).
type Key = [u32; 3];

/// One side of a world edge: UV at the lower key's end, at the higher's, face normal.
type Side = (DVec2, DVec2, DVec3);

impl Seam {
    /// The seam's sample points: the same fractions along both sides, [`SAMPLES_PER_TEXEL`]
    /// per texel of the longer side (at least one), as (side a, side b).
    fn samples(&self) -> impl Iterator<Item = (DVec2, DVec2)> + '_ {
        let len = (self.a[1] - self.a[0])
            .length()
            .max((self.b[1] - self.b[0]).length());
        let n = ((SAMPLES_PER_TEXEL * len).ceil() as usize).clamp(1, 1 << 16);
        (0..n).map(move |i| {
            let t = (i as f64 + 0.5) / n as f64;
            (self.a[0].lerp(self.a[1], t), self.b[0].lerp(self.b[1], t))
        })
    }
}

/// The seams of `layout` between faces within `angle_deg` of each other.
pub fn seams(instances: &[PrimitiveInstance], layout: &Layout, angle_deg: f64) -> Vec<Seam> {
    use std::collections::BTreeMap;
    let size = DVec2::new(layout.width as f64, layout.height as f64);
    let key = |p: DVec3| p.as_vec3().to_array().map(f32::to_bits);
    // World edge (ordered endpoint keys) -> sides: (uv at the lower key, uv at the higher, normal).
    let mut edges: BTreeMap<(Key, Key), Vec<Side>> = BTreeMap::new();
    for (inst, lo) in instances.iter().zip(&layout.meshes) {
        for t in 0..lo.indices.len() / 3 {
            let n = inst.face_normal(t);
            if n == DVec3::ZERO {
                continue;
            }
            let idx = &lo.indices[3 * t..3 * t + 3];
            for e in 0..3 {
                let (i, j) = (idx[e] as usize, idx[(e + 1) % 3] as usize);
                let (pi, pj) = (
                    inst.positions[lo.xref[i] as usize],
                    inst.positions[lo.xref[j] as usize],
                );
                let (ki, kj) = (key(pi), key(pj));
                if ki == kj {
                    continue;
                }
                let (ui, uj) = (
                    DVec2::from(lo.uv[i].map(|x| x as f64)) * size,
                    DVec2::from(lo.uv[j].map(|x| x as f64)) * size,
                );
                let side = if ki < kj { (ui, uj, n) } else { (uj, ui, n) };
                edges
                    .entry(if ki < kj { (ki, kj) } else { (kj, ki) })
                    .or_default()
                    .push(side);
            }
        }
    }
    let cos_max = angle_deg.to_radians().cos();
    let mut out = Vec::new();
    for sides in edges.values() {
        if sides.len() != 2 {
            continue; // a boundary, or a non-manifold edge
        }
        let (s, t) = (sides[0], sides[1]);
        let apart = (s.0 - t.0).length() > 1e-3 || (s.1 - t.1).length() > 1e-3;
        if apart && s.2.dot(t.2) >= cos_max {
            out.push(Seam {
                a: [s.0, s.1],
                b: [t.0, t.1],
            });
        }
    }
    out
}

/// Seam samples per texel of a seam's longer side: bilinear lookups are piecewise bilinear
/// between texel centres, so agreement at a few points per texel is agreement along the edge
/// to within the filter's own curvature.
const SAMPLES_PER_TEXEL: f64 = 4.0;

/// The bilinear lookup's texels and weights at `p` (texel units; texel centres at +0.5),
/// clamped to the page.
pub(crate) fn bilinear(p: DVec2, width: u32, height: u32) -> [(usize, f64); 4] {
    let q = p - DVec2::splat(0.5);
    let x0 = q.x.floor();
    let y0 = q.y.floor();
    let (fx, fy) = (q.x - x0, q.y - y0);
    let c = |x: f64, y: f64| {
        let xi = (x as i64).clamp(0, width as i64 - 1) as usize;
        let yi = (y as i64).clamp(0, height as i64 - 1) as usize;
        yi * width as usize + xi
    };
    [
        (c(x0, y0), (1.0 - fx) * (1.0 - fy)),
        (c(x0 + 1.0, y0), fx * (1.0 - fy)),
        (c(x0, y0 + 1.0), (1.0 - fx) * fy),
        (c(x0 + 1.0, y0 + 1.0), fx * fy),
    ]
}

/// The seam samples that are stitched: per sample the (texel, coefficient) pairs of
/// lookup(a) - lookup(b). A sample is left out when the texels its two lookups blend differ by
/// more than [`STITCH_TRUST`] squared in luminance (each taken as at least `floor`): no change
/// within the trust region of every texel can reconcile them, and such a spread means the
/// texels do not resolve the light there (a shadow edge or an unrelated surface inside one
/// texel), so the lookups are not two estimates of the same irradiance.
fn constraints(
    seams: &[Seam],
    width: u32,
    height: u32,
    values: &[DVec3],
    floor: f64,
) -> Vec<Vec<(usize, f64)>> {
    let lum = |k: usize| crate::render::meter::luminance(values[k]).max(floor);
    let mut out = Vec::new();
    for s in seams {
        for (pa, pb) in s.samples() {
            let (fa, fb) = (bilinear(pa, width, height), bilinear(pb, width, height));
            let (lo, hi) = fa
                .iter()
                .chain(&fb)
                .filter(|e| e.1 > 0.0)
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), &(k, _)| {
                    (lo.min(lum(k)), hi.max(lum(k)))
                });
            if !(hi <= STITCH_TRUST * STITCH_TRUST * lo) {
                continue;
            }
            let mut row: Vec<(usize, f64)> = Vec::with_capacity(8);
            for (k, w) in fa {
                row.push((k, w));
            }
            for (k, w) in fb {
                row.push((k, -w));
            }
            row.sort_by_key(|e| e.0);
            row.dedup_by(|later, first| {
                if later.0 == first.0 {
                    first.1 += later.1;
                    true
                } else {
                    false
                }
            });
            if row.iter().any(|e| e.1.abs() > 1e-12) {
                out.push(row);
            }
        }
    }
    out
}

/// Weight of keeping the baked values against meeting the seam constraints (see [`stitch`]).
const STITCH_LAMBDA: f64 = 1e-4;

/// The trust region of a baked texel: stitching keeps it within this factor of its gathered
/// value (see [`stitch`]).
pub const STITCH_TRUST: f64 = 2.0;

/// Rounds of the active-set solve (see [`stitch`]).
const STITCH_ROUNDS: u32 = 4;

/// Makes the two sides of every seam agree where the texels resolve it (see the module doc):
/// per channel, the texel values T minimizing |C T|^2 + lambda |T - T0|^2 (C: the stitched seam
/// samples' lookup differences, T0: the values after dilation, lambda small) subject to every
/// baked texel (`baked`) staying within a factor [`STITCH_TRUST`] of its gathered value, i.e.
/// T0 / 2 <= T <= 2 T0. Solved by an active set: conjugate gradients on the normal equations
/// (C^T C + lambda I) T = lambda T0 over the free texels (at most `iterations`, or until the
/// residual is 1e-10 of the right-hand side's), then every texel past its bounds is fixed at
/// the bound and the rest solved again, four rounds at most. Padding texels
/// (no measurement of their own) stay within four range widths of the baked values they are
/// tied to. `floor`: luminance below which values count as `floor` in the resolution test (a
/// seam sample is stitched only when the texels it blends lie within [`STITCH_TRUST`]^2 of
/// each other).
pub fn stitch(
    width: u32,
    height: u32,
    values: &mut [DVec3],
    baked: &[bool],
    seams: &[Seam],
    floor: f64,
    iterations: u32,
) {
    let mut rows = constraints(seams, width, height, values, floor);
    if rows.is_empty() {
        return;
    }
    // Compact the texels the constraints touch.
    let mut texels: Vec<usize> = rows.iter().flatten().map(|e| e.0).collect();
    texels.sort_unstable();
    texels.dedup();
    for r in rows.iter_mut() {
        for e in r.iter_mut() {
            e.0 = texels.binary_search(&e.0).unwrap();
        }
    }
    let n = texels.len();
    let apply = |x: &[f64], out: &mut [f64]| {
        for (o, xi) in out.iter_mut().zip(x) {
            *o = STITCH_LAMBDA * xi;
        }
        for r in &rows {
            let cx: f64 = r.iter().map(|&(k, c)| c * x[k]).sum();
            for &(k, c) in r {
                out[k] += c * cx;
            }
        }
    };
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut ap = vec![0.0; n];
    for ch in 0..3 {
        let t0: Vec<f64> = texels.iter().map(|&k| values[k][ch]).collect();
        if t0.iter().all(|&x| x == 0.0) {
            continue;
        }
        // Bounds: a baked texel within the trust factor of its own value; a padding texel
        // within four range widths of the range of T0 over the texels of the samples it takes
        // part in (it may need to go past its neighbours for a lookup that mixes it with an
        // interior texel to meet the other side).
        let mut lo = vec![f64::INFINITY; n];
        let mut hi = vec![f64::NEG_INFINITY; n];
        for r in &rows {
            let (rlo, rhi) = r
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &(k, _)| {
                    (a.min(t0[k]), b.max(t0[k]))
                });
            for &(k, _) in r {
                lo[k] = lo[k].min(rlo);
                hi[k] = hi[k].max(rhi);
            }
        }
        for (i, &k) in texels.iter().enumerate() {
            if baked[k] {
                let v = t0[i].max(0.0);
                (lo[i], hi[i]) = (v / STITCH_TRUST, v * STITCH_TRUST);
            } else {
                let w = hi[i] - lo[i];
                (lo[i], hi[i]) = (lo[i] - 4.0 * w, hi[i] + 4.0 * w);
            }
        }
        let mut t = t0.clone();
        let mut free = vec![true; n];
        for _ in 0..STITCH_ROUNDS {
            // Conjugate gradients over the free texels, the fixed ones held at their bounds.
            apply(&t, &mut ap);
            let mut r: Vec<f64> = (0..n)
                .map(|i| {
                    if free[i] {
                        STITCH_LAMBDA * t0[i] - ap[i]
                    } else {
                        0.0
                    }
                })
                .collect();
            let b2: f64 = (0..n)
                .filter(|&i| free[i])
                .map(|i| (STITCH_LAMBDA * t0[i]).powi(2))
                .sum();
            let mut p = r.clone();
            let mut rs = dot(&r, &r);
            for _ in 0..iterations {
                if rs <= 1e-20 * b2 {
                    break;
                }
                apply(&p, &mut ap);
                for (a, &f) in ap.iter_mut().zip(&free) {
                    if !f {
                        *a = 0.0;
                    }
                }
                let pap = dot(&p, &ap);
                if !(pap > 0.0) {
                    break;
                }
                let alpha = rs / pap;
                for i in 0..n {
                    t[i] += alpha * p[i];
                    r[i] -= alpha * ap[i];
                }
                let rs_new = dot(&r, &r);
                let beta = rs_new / rs;
                for i in 0..n {
                    p[i] = r[i] + beta * p[i];
                }
                rs = rs_new;
            }
            let mut fixed = 0;
            for i in 0..n {
                if free[i] && !(lo[i]..=hi[i]).contains(&t[i]) {
                    t[i] = t[i].clamp(lo[i], hi[i]);
                    free[i] = false;
                    fixed += 1;
                }
            }
            if fixed == 0 {
                break;
            }
        }
        for (i, &k) in texels.iter().enumerate() {
            values[k][ch] = t[i].clamp(lo[i], hi[i]);
        }
    }
}

/// The largest difference between the two sides' bilinear lookups over all seam samples,
/// relative to their mean luminance (samples darker than `floor` count against `floor`).
pub fn seam_jump(width: u32, height: u32, values: &[DVec3], seams: &[Seam], floor: f64) -> f64 {
    let mut worst: f64 = 0.0;
    let look = |p: DVec2| -> DVec3 {
        bilinear(p, width, height)
            .iter()
            .map(|&(k, w)| values[k] * w)
            .sum()
    };
    for s in seams {
        for (pa, pb) in s.samples() {
            let va = crate::render::meter::luminance(look(pa));
            let vb = crate::render::meter::luminance(look(pb));
            let mean = (0.5 * (va + vb)).max(floor);
            if mean > 0.0 {
                worst = worst.max((va - vb).abs() / mean);
            }
        }
    }
    worst
}
