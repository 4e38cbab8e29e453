//! The luminaires' first shot: the direct illuminance that point, spot and IES luminaires
//! (`scene::luminaire`) deliver to each patch or element, with shadows, before any bounce.
//!
//! A point source is not a patch of the radiosity system: its light enters the solution as a
//! source term. A patch i that receives H_i^lum from the luminaires reflects rho_i H_i^lum,
//! so the system becomes B = E + rho (H^lum + F B), i.e. the emission E is replaced by
//! E + rho H^lum ([`super::source`]) and the irradiance reported is F B + H^lum. This is the
//! usual "first shot" of progressive radiosity with point lights (Wallace, Elmquist & Haines
//! 1989 shoot point sources to the patch vertices).
//!
//! H^lum per patch is the area mean over `side` x `side` stratified jittered points, one
//! shadow ray per point and luminaire toward the luminaire's position (exact for a point
//! source up to the area quadrature; shadow edges inside a patch are resolved to the
//! points). Quads weight their points by the bilinear map's Jacobian, so that the mean is an
//! area mean on any convex quad. The displays and the meter do not use these means for the
//! direct light: they evaluate the luminaires exactly at every shaded point.
//!
//! [`escape`] splits each luminaire's flux into what reaches a front side, a black back
//! side, or nothing, by stratified rays over the sphere weighted by the intensity, for the
//! power bookkeeping (the solvers see only what reaches fronts).
//!
//! Deterministic: every patch and luminaire has its own random stream.

use crate::accel::Bvh;
use crate::mesh::PatchMesh;
use crate::sample::{self, stream};
use crate::scene::luminaire::Luminaire;
use glam::DVec3;
use rand::Rng;
use rayon::prelude::*;

/// Stratified points per patch side for the patch solvers' first shot (16 points).
pub const PATCH_SIDE: u32 = 4;

/// Mean illuminance from `lums` over the convex quad or triangle `corners` (normal `normal`):
/// `side` x `side` stratified points, each with a shadow ray per luminaire through `bvh`.
/// The luminaires are in the run's unit ([`crate::scene::luminaire::in_run_units`]); `eps`
/// lifts the ray origins off the surface; `rng` jitters the points.
#[allow(clippy::too_many_arguments)]
pub fn mean_over(
    corners: &[DVec3],
    normal: DVec3,
    lums: &[Luminaire],
    bvh: &Bvh,
    eps: f64,
    side: u32,
    rng: &mut impl Rng,
) -> DVec3 {
    mean_and_spread(corners, normal, lums, bvh, eps, side, rng).0
}

/// As [`mean_over`], with the spread (max - min per channel) of the point values, which the
/// hierarchical solver splits elements by.
pub(crate) fn mean_and_spread(
    corners: &[DVec3],
    normal: DVec3,
    lums: &[Luminaire],
    bvh: &Bvh,
    eps: f64,
    side: u32,
    rng: &mut impl Rng,
) -> (DVec3, DVec3) {
    let side = side.max(1);
    let (mut sum, mut weight) = (DVec3::ZERO, 0.0);
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for j in 0..side {
        for i in 0..side {
            let a = (i as f64 + rng.gen::<f64>()) / side as f64;
            let b = (j as f64 + rng.gen::<f64>()) / side as f64;
            let x = sample::square_to_patch(corners, a, b);
            // Area per unit of the parameter square (the bilinear map's Jacobian on a quad;
            // a triangle's map is area-uniform).
            let w = if corners.len() == 4 {
                let da = (corners[1] - corners[0]) * (1.0 - b) + (corners[2] - corners[3]) * b;
                let db = (corners[3] - corners[0]) * (1.0 - a) + (corners[2] - corners[1]) * a;
                da.cross(db).length()
            } else {
                1.0
            };
            let h = at_point(x, normal, lums, bvh, eps);
            sum += h * w;
            weight += w;
            lo = lo.min(h);
            hi = hi.max(h);
        }
    }
    let mean = if weight > 0.0 {
        sum / weight
    } else {
        DVec3::ZERO
    };
    (mean, (hi - lo).max(DVec3::ZERO))
}

/// Illuminance from `lums` at `x` (unit normal `n`), shadow rays through `bvh` from `x`
/// lifted by `eps`.
pub fn at_point(x: DVec3, n: DVec3, lums: &[Luminaire], bvh: &Bvh, eps: f64) -> DVec3 {
    let o = x + n * eps;
    let mut e = DVec3::ZERO;
    for l in lums {
        if let Some(v) = l.unoccluded(x, n) {
            let d = l.position - o;
            let t_min = shadow_t_min(d.length(), eps);
            if !bvh.occluded(o.as_vec3(), d.as_vec3(), t_min, 1.0 - 1e-4) {
                e += v;
            }
        }
    }
    e
}

/// Where the shadow ray from a shaded point (lifted by `eps`, 1e-5 of the scene's size)
/// toward a luminaire `distance` away starts, as a share of the way: 1e-4, as every shadow
/// ray here, but no more than 10 `eps` (1e-4 of the scene's size) in length. Without the cap
/// a luminaire far outside the scene (a sun-like one 10 km away) would skip the first metre
/// of every shadow ray, so that an occluder near the point cast no shadow. Luminaires within
/// the scene's size get exactly 1e-4.
pub(crate) fn shadow_t_min(distance: f64, eps: f64) -> f32 {
    let gap = 10.0 * eps;
    if 1e-4 * distance > gap {
        (gap / distance) as f32
    } else {
        1e-4
    }
}

/// Per patch of `mesh`, the mean illuminance from `lums` ([`mean_over`] with
/// [`PATCH_SIDE`]); empty when there are no luminaires.
pub fn patches(
    mesh: &PatchMesh,
    lums: &[Luminaire],
    bvh: &Bvh,
    scale: f64,
    seed: u64,
) -> Vec<DVec3> {
    if lums.is_empty() {
        return Vec::new();
    }
    let eps = 1e-5 * scale;
    (0..mesh.patches.len())
        .into_par_iter()
        .map(|i| {
            let p = &mesh.patches[i];
            let c = p.corner_positions(mesh);
            let mut rng = sample::rng(seed, i, 0, stream::FIRST_SHOT);
            mean_over(
                &c[..p.n as usize],
                p.normal,
                lums,
                bvh,
                eps,
                PATCH_SIDE,
                &mut rng,
            )
        })
        .collect()
}

/// Where one luminaire's flux goes, W (or lm) per channel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FluxSplit {
    /// Reaching front sides (what the solution receives).
    pub front: DVec3,
    /// Reaching black back sides (one-sided scenes).
    pub back: DVec3,
    /// Reaching nothing.
    pub escaped: DVec3,
}

/// Where each luminaire's flux goes ([`FluxSplit`]), estimated with 64 x 128 stratified
/// directions per luminaire through `bvh` (the input triangles); `two_sided`: every side is a
/// front.
pub fn escape(lums: &[Luminaire], bvh: &Bvh, two_sided: bool, seed: u64) -> Vec<FluxSplit> {
    let (nt, np) = (64usize, 128usize);
    lums.par_iter()
        .enumerate()
        .map(|(k, l)| {
            let mut rng = sample::rng(seed, k, 0, stream::LUMINAIRE_ESCAPE);
            // Stratified in (cos theta, phi): equal solid angle 4 pi / (nt np) per cell.
            let cell = 4.0 * std::f64::consts::PI / (nt * np) as f64;
            let (mut front, mut back, mut out) = (0.0, 0.0, 0.0);
            for i in 0..nt {
                for j in 0..np {
                    let z = 1.0 - 2.0 * (i as f64 + rng.gen::<f64>()) / nt as f64;
                    let phi =
                        2.0 * std::f64::consts::PI * (j as f64 + rng.gen::<f64>()) / np as f64;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let d = DVec3::new(r * phi.cos(), r * phi.sin(), z);
                    let flux = l.candela(d) * cell;
                    if flux <= 0.0 {
                        continue;
                    }
                    match bvh.closest(l.position.as_vec3(), d.as_vec3(), 0.0, f32::INFINITY, false)
                    {
                        None => out += flux,
                        Some(h) if h.front || two_sided => front += flux,
                        Some(_) => back += flux,
                    }
                }
            }
            // Scaled to the exact flux (the quadrature's own error is not bookkeeping's).
            let total = front + back + out;
            let s = if total > 0.0 {
                l.flux_lm() / total
            } else {
                0.0
            };
            let c = l.color * s;
            FluxSplit {
                front: c * front,
                back: c * back,
                escaped: c * out,
            }
        })
        .collect()
}

/// Total flux of `lums`, W (or lm) per channel.
pub fn flux(lums: &[Luminaire]) -> DVec3 {
    lums.iter().map(|l| l.color * l.flux_lm()).sum()
}
