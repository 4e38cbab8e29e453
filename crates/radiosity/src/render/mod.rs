//! Images of the solved scene from a camera, and tone mapping.
//!
//! [`view::SceneView`] holds what rendering needs (a BVH over the patch triangles, the solution
//! per patch and interpolated at the nodes); [`render_image`] traces `spp` stratified camera
//! rays per pixel (box filter: the pixel value is the mean radiance over the pixel) and shades
//! each visible point with L = B / pi, flat (per patch) or smooth (interpolated between nodes),
//! or with the sampled modes of [`gather`] (final gather over the solution, or a reference path
//! tracer). Back sides are black unless the scene is two-sided.

pub mod cache;
pub mod compare;
pub mod gather;
pub(crate) mod guide;
pub(crate) mod light_tree;
pub mod meter;
pub mod point_filter;
pub mod regather;
pub mod tonemap;
pub mod view;

use crate::sample::{self, stratum, stream};
use crate::scene::Camera;
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use crate::image::Image;
pub use view::SceneView;

/// Coverage rays per side for pixels on an emitter's edge (32 x 32 = 1024 primary rays).
const EDGE_SAMPLES_PER_SIDE: u32 = 32;

/// How the solution is displayed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Display {
    /// Radiosity interpolated between the patch corners (Gouraud).
    Smooth,
    /// One value per patch.
    Flat,
    /// Final gather: exact direct light, indirect light gathered from the solution.
    Gather,
    /// Reference path tracing (ignores the solution).
    Pathtrace,
}

/// What an image's irradiance cache held (see [`cache`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CacheStats {
    /// Records placed.
    pub records: usize,
    /// Gather rays cast for them.
    pub rays: u64,
    /// Seconds spent placing and gathering them.
    pub seconds: f64,
}

/// Renders `camera`'s view with `spp` samples per pixel (rounded down to a square for
/// stratification, at least 1).
pub fn render_image(
    view: &SceneView,
    camera: &Camera,
    display: Display,
    spp: u32,
    sampling: &gather::Sampling,
    seed: u64,
    progress: &(dyn Fn(usize) + Sync),
) -> Image {
    render_image_with_stats(view, camera, display, spp, sampling, seed, progress).0
}

/// A cone from the eye that holds every ray through pixel (x, y) of `camera`: the centre
/// ray's direction and the cosine and sine of a half-angle a little wider than its corners'
/// (the rays of a pixel are convex, and so is a cone under 90 degrees).
pub(crate) fn pixel_cone(camera: &Camera, x: u32, y: u32) -> (DVec3, f64, f64) {
    let axis = camera.ray_direction(x as f64 + 0.5, y as f64 + 0.5);
    let cos_corner = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
        .iter()
        .map(|&(i, j)| axis.dot(camera.ray_direction(x as f64 + i, y as f64 + j)))
        .fold(1.0f64, f64::min)
        .clamp(-1.0, 1.0);
    // 1 % wider, and never under 1e-6 rad: rounding in the corners' directions cannot leave
    // a ray outside.
    let angle = (cos_corner.acos() * 1.01).max(1e-6);
    (axis, angle.cos(), angle.sin())
}

/// As [`render_image`], also returning the irradiance cache's statistics when one was used.
pub fn render_image_with_stats(
    view: &SceneView,
    camera: &Camera,
    display: Display,
    spp: u32,
    sampling: &gather::Sampling,
    seed: u64,
    progress: &(dyn Fn(usize) + Sync),
) -> (Image, Option<CacheStats>) {
    let (w, h) = (camera.width, camera.height);
    let s = ((spp.max(1) as f64).sqrt().floor() as u32).max(1);
    let eye = DVec3::from(camera.eye);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let t = std::time::Instant::now();
    let cache =
        (display == Display::Gather && sampling.cache_rays > 0 && view.node_indirect.is_none())
            .then(|| {
                cache::IrradianceCache::build(
                    view,
                    camera,
                    sampling.cache_rays,
                    sampling.cache_accuracy,
                    seed,
                )
            });
    let guide = if display == Display::Gather {
        guide::LightGuide::for_camera(view, camera, s * s, sampling.light_samples, seed)
    } else {
        None
    };
    let stats = cache.as_ref().map(|c| CacheStats {
        records: c.len(),
        rays: c.rays,
        seconds: t.elapsed().as_secs_f64(),
    });
    let rows: Vec<Vec<[f32; 3]>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut row = Vec::with_capacity(w as usize);
            let mut candidates = cache::PixelCandidates::default();
            for x in 0..w {
                let mut rng = sample::rng(seed, x as usize, y as usize, stream::PIXEL);
                if let Some(c) = &cache {
                    c.pixel_candidates((x, y), eye, pixel_cone(camera, x, y), &mut candidates);
                }
                // The pixel's permutation of its gather cells (see gather::indirect_in_pixel).
                let cells = s * s * sampling.gather_rays;
                let perm: Vec<u32> = if display == Display::Gather && (2..=4096).contains(&cells) {
                    let mut p: Vec<u32> = (0..cells).collect();
                    rand::seq::SliceRandom::shuffle(p.as_mut_slice(), &mut rng);
                    p
                } else {
                    Vec::new()
                };
                // Samples split by what they see: an emitter, or anything else.
                let (mut on, mut off) = ((DVec3::ZERO, 0u32), (DVec3::ZERO, 0u32));
                for j in 0..s {
                    for i in 0..s {
                        let sx = x as f64 + stratum(i as usize, s as usize, &mut rng);
                        let sy = y as f64 + stratum(j as usize, s as usize, &mut rng);
                        let d = camera.ray_direction(sx, sy);
                        // One primary ray serves the shading and the emitter test.
                        let hit = view.hit(eye, d, 0.0, f64::INFINITY);
                        let l = match display {
                            Display::Flat | Display::Smooth => view.shade(hit.as_ref(), display),
                            Display::Gather => gather::gather_radiance(
                                view,
                                eye,
                                d,
                                hit.as_ref(),
                                sampling,
                                (j * s + i, s * s, &perm),
                                cache.as_ref().map(|c| (c, &candidates)),
                                guide.as_ref(),
                                &mut rng,
                            ),
                            Display::Pathtrace => {
                                gather::path_radiance(view, eye, d, hit, &mut rng)
                            }
                        };
                        let bin = if view.is_emitter(hit.as_ref()) {
                            &mut on
                        } else {
                            &mut off
                        };
                        bin.0 += l;
                        bin.1 += 1;
                    }
                }
                let l = if on.1 > 0 && off.1 > 0 {
                    // The pixel straddles an emitter's edge, where a few samples cannot tell
                    // its coverage (emitters are tens of times brighter than what surrounds
                    // them, so these pixels dominate the image error). Estimate the coverage
                    // with many primary rays, which cost one ray each, and weight the two
                    // groups' mean radiance by it.
                    let k = EDGE_SAMPLES_PER_SIDE;
                    let mut covered = 0u32;
                    for j in 0..k {
                        for i in 0..k {
                            let sx = x as f64 + stratum(i as usize, k as usize, &mut rng);
                            let sy = y as f64 + stratum(j as usize, k as usize, &mut rng);
                            covered += view.sees_emitter(eye, camera.ray_direction(sx, sy)) as u32;
                        }
                    }
                    let f = covered as f64 / (k * k) as f64;
                    on.0 / on.1 as f64 * f + off.0 / off.1 as f64 * (1.0 - f)
                } else {
                    (on.0 + off.0) / (s * s) as f64
                };
                row.push([l.x as f32, l.y as f32, l.z as f32]);
            }
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(d);
            row
        })
        .collect();
    let image = Image {
        width: w,
        height: h,
        pixels: rows.into_iter().flatten().collect(),
    };
    (image, stats)
}
