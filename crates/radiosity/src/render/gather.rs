//! The sampled display modes.
//!
//! - **Final gather** (`Display::Gather`): at each visible point x of patch p,
//!   L = Ke_p + rho_p / pi * (E_direct(x) + E_indirect(x)). Direct irradiance is sampled
//!   explicitly on the emitters (an emitting polygon chosen by its unoccluded irradiance at x,
//!   `SceneView::light_choice`, a patch of it by power, a uniform point on it, a shadow ray),
//!   so shadows are exact rather than at patch resolution. Indirect irradiance gathers the
//!   radiosity solution: cosine-distributed, stratified rays look up the smooth reflected
//!   radiosity B - pi Ke at the surfaces they hit (one bounce, then the solution). See Reichert
//!   1992 and Lischinski et al. 1993 for final gathering over radiosity solutions. Optionally
//!   (`secondary_samples`), bright patches chosen by reflected power are sampled as secondary
//!   lights with shadow rays and combined with the gather rays by the balance heuristic (Veach
//!   & Guibas 1995), for scenes whose light arrives mostly indirectly.
//! - **Path tracing** (`Display::Pathtrace`): an unbiased diffuse path tracer over the same
//!   scene and ray caster, with next-event estimation on the emitters (emission is counted on
//!   camera hits and through light samples only, never twice) and Russian roulette after three
//!   bounces. It makes none of radiosity's approximations: the reference inside the tool.

use super::cache::{IrradianceCache, PixelCandidates};
use super::guide::{Guide, LightGuide};
use super::view::{LightChoice, SceneView, SurfaceHit};
use crate::geom::lerp_triangle;
use crate::sample::{self, cosine_dir, stratum, stream};
use glam::DVec3;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Sample counts of the sampled modes (per camera sample).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sampling {
    /// Light samples for direct irradiance.
    pub light_samples: u32,
    /// Gather rays for indirect irradiance, per camera sample (used when `node_gather_rays`
    /// is 0).
    pub gather_rays: u32,
    /// Gather rays per mesh node: when non-zero, indirect irradiance is gathered once at every
    /// node of the patch mesh and interpolated across the patches (noise-free indirect light,
    /// the per-pixel work is then only the light samples; about 1.8x faster at the same RMSE
    /// on the Cornell box, but biased low where the indirect light varies within a patch:
    /// 1.5 % in the image mean at 2000 patches, against 0.3 % per pixel).
    #[serde(default)]
    pub node_gather_rays: u32,
    /// Samples of bright patches as secondary lights per camera sample (0: off), combined
    /// with the gather rays by multiple importance sampling. Halves the variance of the
    /// indirect light on the Cornell box and the Veach door at about twice the render time.
    /// Per-sample gathering only: the irradiance cache's records do not use it.
    #[serde(default)]
    pub secondary_samples: u32,
    /// Gather rays per irradiance-cache record (0: no cache). With a cache, the indirect
    /// irradiance is gathered at sparse records with this many rays and interpolated
    /// ([`super::cache`]); the per-sample gather rays then serve only where no record reaches.
    #[serde(default)]
    pub cache_rays: u32,
    /// Accuracy `a` of the irradiance cache (Ward's; smaller places records more densely).
    #[serde(default = "default_cache_accuracy")]
    pub cache_accuracy: f64,
}

fn default_cache_accuracy() -> f64 {
    0.2
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling {
            light_samples: 4,
            gather_rays: 4,
            node_gather_rays: 0,
            secondary_samples: 0,
            cache_rays: 512,
            cache_accuracy: default_cache_accuracy(),
        }
    }
}

/// A uniform point on patch `i`: a triangle of it chosen by area (its corner nodes), then
/// barycentric coordinates (s, t) uniform in it.
pub(crate) fn sample_patch(view: &SceneView, i: usize, rng: &mut impl Rng) -> ([u32; 3], f64, f64) {
    let p = &view.mesh.patches[i];
    let c = p.corners;
    let pos = |k: u32| view.mesh.nodes[k as usize].position;
    let tri = if p.n == 4 {
        let a1 = (pos(c[1]) - pos(c[0]))
            .cross(pos(c[2]) - pos(c[0]))
            .length();
        let a2 = (pos(c[2]) - pos(c[0]))
            .cross(pos(c[3]) - pos(c[0]))
            .length();
        if rng.gen::<f64>() * (a1 + a2) < a1 {
            [c[0], c[1], c[2]]
        } else {
            [c[0], c[2], c[3]]
        }
    } else {
        [c[0], c[1], c[2]]
    };
    let (mut s, mut t): (f64, f64) = (rng.gen(), rng.gen());
    if s + t > 1.0 {
        s = 1.0 - s;
        t = 1.0 - t;
    }
    (tri, s, t)
}

/// The point at barycentric (s, t) of the triangle of nodes `tri`.
pub(crate) fn node_point(view: &SceneView, tri: [u32; 3], s: f64, t: f64) -> DVec3 {
    let pos = |k: u32| view.mesh.nodes[k as usize].position;
    lerp_triangle(&[pos(tri[0]), pos(tri[1]), pos(tri[2])], s, t)
}

/// The point of patch `i` at (a, b) in the unit square (area-preserving: uniform a, b give a
/// uniform point): a picks the triangle of a quad by area, then the rest of a and b place the
/// point in it.
pub(crate) fn patch_point(view: &SceneView, i: usize, a: f64, b: f64) -> DVec3 {
    let p = &view.mesh.patches[i];
    let c = p.corners;
    let pos = |k: u32| view.mesh.nodes[k as usize].position;
    if p.n == 4 {
        let a1 = (pos(c[1]) - pos(c[0]))
            .cross(pos(c[2]) - pos(c[0]))
            .length();
        let a2 = (pos(c[2]) - pos(c[0]))
            .cross(pos(c[3]) - pos(c[0]))
            .length();
        let w = a1 / (a1 + a2).max(1e-300);
        if a < w {
            let a = a / w.max(1e-300);
            return sample::square_to_triangle(pos(c[0]), pos(c[1]), pos(c[2]), a, b);
        }
        let a = (a - w) / (1.0 - w).max(1e-300);
        return sample::square_to_triangle(pos(c[0]), pos(c[2]), pos(c[3]), a, b);
    }
    sample::square_to_triangle(pos(c[0]), pos(c[1]), pos(c[2]), a, b)
}

/// A uniform point on patch `i`.
pub(crate) fn point_on_patch(view: &SceneView, i: usize, rng: &mut impl Rng) -> DVec3 {
    let (tri, s, t) = sample_patch(view, i, rng);
    node_point(view, tri, s, t)
}

/// A uniform point on patch `i` and the smooth reflected radiosity (B - pi Ke) there, as a
/// gather ray that hits the point would look it up.
fn point_on_patch_reflected(view: &SceneView, i: usize, rng: &mut impl Rng) -> (DVec3, DVec3) {
    let (tri, s, t) = sample_patch(view, i, rng);
    (
        node_point(view, tri, s, t),
        view.reflected_field().at(i as u32, tri, s, t),
    )
}

/// One light sample: an estimate of the direct irradiance at x (normal n) from all emitters,
/// the emitter picked under `choice` (see [`SceneView::light_choice`]), or, with a
/// `guide`, under its mixture with the patch's learned distribution (`render::guide`).
/// `stratum` k of `strata` n restricts the pick to the k-th n-th of that distribution, so
/// that n samples together cover the emitters evenly.
pub(crate) fn light_sample(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    choice: &LightChoice,
    guide: Option<Guide>,
    (stratum, strata): (u32, u32),
    rng: &mut impl Rng,
) -> DVec3 {
    if view.emitters.is_empty() {
        return DVec3::ZERO;
    }
    let u = sample::stratum(stratum as usize, strata.max(1) as usize, rng);
    let (k, prob) = super::guide::pick_emitter(view, choice, guide, u);
    emitter_sample(view, x, n, k, prob, rng)
}

/// The direct irradiance estimate at x (normal n) of a uniform point on emitter entry `k`,
/// picked with probability `prob`: its radiance times the geometric term over the
/// probability, or zero when hidden or turned away.
pub(crate) fn emitter_sample(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    k: usize,
    prob: f64,
    rng: &mut impl Rng,
) -> DVec3 {
    let e = view.emitters[k] as usize;
    let pe = &view.mesh.patches[e];
    let y = point_on_patch(view, e, rng);
    let w = y - x;
    let r2 = w.length_squared();
    let dir = w / r2.sqrt();
    let (cos_x, cos_y) = (n.dot(dir), -pe.normal.dot(dir));
    if cos_x <= 0.0 || cos_y <= 0.0 || prob <= 0.0 {
        return DVec3::ZERO;
    }
    let eps = view.epsilon();
    if !view.visible(x + n * eps, y + pe.normal * eps) {
        return DVec3::ZERO;
    }
    pe.emission * (cos_x * cos_y / r2 * pe.area / prob)
}

/// Direct irradiance at x (front normal n): the mean of `l` stratified light samples, guided
/// by the shaded patch's learned distribution when it has one.
fn direct_irradiance(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    l: u32,
    guide: Option<Guide>,
    rng: &mut impl Rng,
) -> DVec3 {
    let mut direct = DVec3::ZERO;
    let choice = if l > 0 && !view.emitters.is_empty() {
        view.light_choice(x, n)
    } else {
        LightChoice::Power
    };
    for k in 0..l {
        direct += light_sample(view, x, n, &choice, guide, (k, l), rng);
    }
    let direct = direct / l.max(1) as f64;
    if view.has_luminaires() {
        // Point sources: one shadow ray each (the weaker ones sampled when there are many).
        direct + view.luminaire_irradiance_sampled(x, n, rng)
    } else {
        direct
    }
}

/// Direct and indirect irradiance at x (front normal n) by light sampling and by gathering the
/// radiosity solution.
pub fn irradiance(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    s: &Sampling,
    rng: &mut impl Rng,
) -> (DVec3, DVec3) {
    let direct = direct_irradiance(view, x, n, s.light_samples, None, rng);
    (direct, indirect_in_pixel(view, x, n, s, (0, 1, &[]), rng))
}

/// A camera sample's place in its pixel: (index, samples in the pixel, the pixel's permutation
/// of the gather cells, or empty).
pub type PixelSample<'a> = (u32, u32, &'a [u32]);

/// The indirect part of [`irradiance`], for camera sample `j` of the `nj` samples of one
/// pixel (drawn after the direct part, from the same generator): the gather
/// directions of all the pixel's samples are stratified jointly on a square grid over the
/// cosine-weighted hemisphere, the cells dealt to the samples by the pixel's random
/// permutation `perm` (so that no sample position is tied to a direction band), which gives a
/// pixel's estimate far less noise than independent samples. An empty `perm` stratifies each
/// sample on its own.
fn indirect_in_pixel(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    s: &Sampling,
    (j, nj, perm): PixelSample,
    rng: &mut impl Rng,
) -> DVec3 {
    // Indirect light by two strategies combined with the balance heuristic (Veach & Guibas
    // 1995): m cosine-distributed gather rays, and q samples of patches chosen by reflected
    // power (the bright patches of the solution act as secondary lights; without them a
    // scene lit only indirectly, light through a door gap, is grainy).
    let mut indirect = DVec3::ZERO;
    let m = s.gather_rays;
    let q = if view.reflectors.is_empty() {
        0
    } else {
        s.secondary_samples
    };
    let (mf, qf) = (m as f64, q as f64);
    let joint = perm.len() as u32 == nj * m && nj > 1;
    let total = if joint { nj * m } else { m };
    let side = (total as f64).sqrt().round() as u32;
    let eps = view.epsilon();
    let mut cosine_part = DVec3::ZERO;
    for k in 0..m {
        let g = if joint { perm[(j * m + k) as usize] } else { k };
        let (a, b) = if side * side == total && side > 0 {
            let side = side as usize;
            (
                stratum(g as usize % side, side, rng),
                stratum(g as usize / side, side, rng),
            )
        } else {
            (stratum(g as usize, total as usize, rng), rng.gen())
        };
        let d = cosine_dir(n, a, b);
        if let Some(h) = view.hit(x + n * eps, d, 0.0, f64::INFINITY) {
            if h.front {
                // Estimate pi L = B_reflected for cosine sampling, weighted against the
                // patch strategy's density for the same direction.
                let pj = &view.mesh.patches[h.patch as usize];
                let (cos_x, cos_y) = (n.dot(d), -pj.normal.dot(d));
                let p_cos = cos_x / PI;
                let p_patch = if cos_y > 0.0 && q > 0 {
                    view.reflector_prob[h.patch as usize] / pj.area * h.t * h.t / cos_y
                } else {
                    0.0
                };
                let w = if p_cos > 0.0 {
                    mf * p_cos / (mf * p_cos + qf * p_patch)
                } else {
                    0.0
                };
                cosine_part += view.smooth_reflected(&h) * w;
            }
        }
    }
    indirect += cosine_part / mf.max(1.0);
    let mut patch_part = DVec3::ZERO;
    for k in 0..q {
        let u = stratum(k as usize, q as usize, rng);
        let idx = sample::cdf_pick(&view.reflector_cdf, u);
        let i = view.reflectors[idx] as usize;
        let prob = view.reflector_prob[i];
        let pi_ = &view.mesh.patches[i];
        let (y, refl) = point_on_patch_reflected(view, i, rng);
        let w = y - x;
        let r2 = w.length_squared();
        if r2 <= 0.0 || prob <= 0.0 {
            continue;
        }
        let dir = w / r2.sqrt();
        let (cos_x, cos_y) = (n.dot(dir), -pi_.normal.dot(dir));
        if cos_x <= 0.0 || cos_y <= 0.0 {
            continue;
        }
        if !view.visible(x + n * eps, y + pi_.normal * eps) {
            continue;
        }
        let p_cos = cos_x / PI;
        let p_patch = prob / pi_.area * r2 / cos_y;
        let mis = qf * p_patch / (mf * p_cos + qf * p_patch);
        // E estimate: L cos_x cos_y / r^2 / pdf_area, L = B_reflected / pi.
        patch_part += refl / PI * (cos_x * cos_y / r2 * pi_.area / prob) * mis;
    }
    indirect += patch_part / qf.max(1.0);
    indirect
}

/// Final-gather radiance along a camera ray.
/// `hit` is the camera ray's nearest surface; `pixel_sample` places this camera sample in
/// its pixel (see [`PixelSample`]).
/// `cache` is the image's irradiance cache and the candidates of the pixel the camera sample
/// belongs to (`IrradianceCache::pixel_candidates`). `guide` holds the learned light
/// choices of the patches the camera sees (`render::guide`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gather_radiance(
    view: &SceneView,
    o: DVec3,
    d: DVec3,
    hit: Option<&SurfaceHit>,
    s: &Sampling,
    pixel_sample: PixelSample,
    cache: Option<(&IrradianceCache, &PixelCandidates)>,
    guide: Option<&LightGuide>,
    rng: &mut impl Rng,
) -> DVec3 {
    let Some(&h) = hit else {
        return DVec3::ZERO;
    };
    if !h.front {
        return DVec3::ZERO;
    }
    let learned = guide.and_then(|g| g.at(h.corners, h.u, h.v));
    let p = &view.mesh.patches[h.patch as usize];
    let x = o + d * h.t;
    let cached = match (&view.node_indirect, cache) {
        (Some(node_e), _) => Some(h.at_nodes(node_e)),
        (None, Some((cache, ids))) => cache.lookup_in(ids, x, p.normal),
        (None, None) => None,
    };
    let l = guide.map_or(s.light_samples, |g| {
        g.light_samples(h.patch, s.light_samples)
    });
    let direct = direct_irradiance(view, x, p.normal, l, learned, rng);
    let indirect = match cached {
        Some(indirect) => indirect,
        None => indirect_in_pixel(view, x, p.normal, s, pixel_sample, rng),
    };
    p.emission + view.albedo(&h) / PI * (direct + indirect)
}

/// Path-traced radiance along a camera ray whose nearest surface is `first` (one light sample
/// per bounce).
pub(crate) fn path_radiance(
    view: &SceneView,
    o: DVec3,
    d: DVec3,
    first: Option<SurfaceHit>,
    rng: &mut impl Rng,
) -> DVec3 {
    let (mut o, mut d) = (o, d);
    let mut l = DVec3::ZERO;
    let mut throughput = DVec3::ONE;
    let eps = view.epsilon();
    let mut next = first;
    for depth in 0..256 {
        let hit = if depth == 0 {
            next.take()
        } else {
            view.hit(o, d, 0.0, f64::INFINITY)
        };
        let Some(h) = hit else {
            break;
        };
        if !h.front {
            break;
        }
        let p = &view.mesh.patches[h.patch as usize];
        let x = o + d * h.t;
        if depth == 0 {
            l += throughput * p.emission;
        }
        let rho = view.albedo(&h);
        let mut direct = light_sample(view, x, p.normal, &LightChoice::Power, None, (0, 1), rng);
        if view.has_luminaires() {
            direct += view.luminaire_irradiance_sampled(x, p.normal, rng);
        }
        l += throughput * rho / PI * direct;
        throughput *= rho;
        if depth >= 3 {
            let q = throughput.max_element().clamp(0.05, 0.95);
            if rng.gen::<f64>() >= q {
                break;
            }
            throughput /= q;
        }
        if throughput.max_element() <= 0.0 {
            break;
        }
        o = x + p.normal * eps;
        d = cosine_dir(p.normal, rng.gen(), rng.gen());
    }
    l
}

/// Direct and indirect irradiance at the surface point `p` with front normal `n`, estimated
/// with `s.light_samples` light samples and `s.gather_rays` gather rays from `seed`; None when
/// no front-facing surface is there.
pub fn probe_irradiance(
    view: &SceneView,
    p: DVec3,
    n: DVec3,
    s: &Sampling,
    seed: u64,
) -> Option<(DVec3, DVec3)> {
    let n = n.try_normalize()?;
    view.probe(p, n)?;
    let mut rng = sample::rng_unpaired(seed, stream::PROBE);
    Some(irradiance(view, p, n, s, &mut rng))
}

/// Indirect irradiance gathered at every node of the mesh with `rays` stratified
/// cosine-distributed rays (seeded per node, so independent of the thread count).
pub fn node_indirect(view: &SceneView, rays: u32, seed: u64) -> Vec<DVec3> {
    use rayon::prelude::*;
    let side = ((rays.max(1) as f64).sqrt().ceil() as u32).max(1);
    (0..view.mesh.nodes.len())
        .into_par_iter()
        .map(|k| {
            let node = &view.mesh.nodes[k];
            let mut rng = sample::rng(seed, k, usize::MAX, stream::NODE_GATHER);
            super::cache::gather_record(view, node.position, node.normal, side, &mut rng).e
        })
        .collect()
}

/// Irradiance at the surface point `x` (front normal `n`) by path tracing alone, independent
/// of the radiosity solution (only the geometry, albedo, emission and luminaires): the direct
/// part from `paths` stratified light samples on the emitters (plus the luminaires, exact),
/// the indirect part from `paths` cosine-distributed paths (pi times their mean radiance, the
/// emission their first hit sees left out since the light samples count it). Unbiased; the
/// reference the lightmap tests compare texels with. Point `index` draws from its own
/// stream.
pub fn path_traced_irradiance(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    paths: u32,
    seed: u64,
    index: usize,
) -> DVec3 {
    let mut rng = sample::rng(seed, index, 0, stream::PROBE);
    let o = x + n * view.epsilon();
    let side = (paths.max(1) as f64).sqrt().ceil() as u32;
    let mut sum = DVec3::ZERO;
    for k in 0..side * side {
        let a = sample::stratum((k / side) as usize, side as usize, &mut rng);
        let b = sample::stratum((k % side) as usize, side as usize, &mut rng);
        let d = cosine_dir(n, a, b);
        let first = view.hit(o, d, 0.0, f64::INFINITY);
        let seen = match &first {
            Some(h) if h.front => view.mesh.patches[h.patch as usize].emission,
            _ => DVec3::ZERO,
        };
        sum += path_radiance(view, o, d, first, &mut rng) - seen;
    }
    let mut e = sum * (PI / (side * side) as f64);
    let m = side * side;
    for k in 0..m {
        e += light_sample(view, x, n, &LightChoice::Power, None, (k, m), &mut rng) / m as f64;
    }
    if view.has_luminaires() {
        e += view.luminaire_irradiance(x, n);
    }
    e
}
