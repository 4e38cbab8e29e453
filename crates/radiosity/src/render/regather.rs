//! Gather of every patch's irradiance over a solution: what the hierarchical solver's
//! ray-cast corrections read (`solve::hierarchical`, `HierarchySolution::into_mesh`).
//!
//! Method: for each patch, at `points` stratified points, the direct irradiance from
//! `light_samples` light samples and the emission the cosine rays hit, combined by the
//! balance heuristic with their counts (Veach & Guibas 1995), and the indirect irradiance
//! from `rays` stratified cosine rays that read the patches' reflected radiosity B - pi Ke
//! where they hit (the piecewise-constant operator, whose reciprocity makes the power
//! bookkeeping balance); the patch's H is the mean over its points. This is the element-level
//! final gather of Lischinski, Tampieri and Greenberg 1993 ("Combining hierarchical radiosity
//! and discontinuity meshing").
//!
//! Why: the hierarchical solver's links average the source's B over the whole source node,
//! and where a link is partly occluded, the visible part of a source is usually its lit part
//! (a floor seen past a box from the ceiling is the part the lamps also see), so averaged
//! links deliver too little: 3-6 % of the reflected power on scenes with many occluders
//! (measured: `docs/comparison.md`, "Where the light went"). A ray cast from the receiver
//! sees the B of the point it hits, so the transport it estimates has no such covariance;
//! its error is Monte Carlo noise, which is zero in the mean.
//!
//! Two further choices, each measured on the generalization suite (`docs/comparison.md`):
//! the light samples pick the emitting polygon by its unoccluded irradiance at the point
//! (`SceneView::light_choice`), and a pass casts at least `pass_rays` rays (more per point on
//! small meshes), because on a room of a few thousand patches lit through windows the
//! per-patch noise did not average out in the picture (its mean wandered by +-2 % with the
//! seed), and at most `pass_rays_max` (fewer per point on meshes of hundreds of thousands of
//! patches, where the picture's own gather averages the noise and the full count would be
//! most of the run's time; past a sixteenth of the rays per point, one point per patch). Each
//! point also reports whether it is enclosed (most of its rays meet back faces:
//! inside a closed object), and the patch its exposed share.
//!
//! The light samples are guided (`render::guide`, [`RegatherSettings::guided`]): each patch
//! first casts as many light samples as its points will take, learns from them which
//! clusters of emitter patches light it, and mixes that into its points' choice of emitter at
//! the share that wins on held-out samples (or not at all); the cosine rays' MIS weights use
//! the same mixture. On the window office the smooth display's image mean over six seeds
//! went from -1.4 to -2.7 % (mean -1.9 %) to +0.1 to -1.9 % (mean -0.5 %; four times the
//! light samples instead, seeds 1-4: -0.3 to -1.9 %). The learning adds as many shadow rays as the light samples (an eighth of a
//! pass's rays on small meshes); below `guide::MIN_RAYS` per patch it is skipped.
//!
//! Inputs: the patch mesh and a solution on it, the settings, the seed and the pass (each
//! pass draws its own rays). Outputs: per patch, H and the share of its gather rays that hit
//! nothing or a back side (what the solver reports as escaped: B A times that share).
//!
//! Invariants: deterministic for a seed and independent of the thread count (every patch
//! seeds its own generator from the seed, its index and the pass).

use super::guide::{learn_patch, EmitterClusters, Guide};
use super::meter::{light_pdf, mis_light_sample};
use super::view::SceneView;
use crate::mesh::PatchMesh;
use crate::sample::{self, cosine_dir, stratum, stream};
use crate::solve::Solution;
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Settings of the solution's final gather.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegatherSettings {
    /// Points per patch.
    pub points: u32,
    /// Gather rays per point (rounded up to a square).
    pub rays: u32,
    /// Light samples per point (combined with the cosine rays' hits on emitters by MIS).
    pub light_samples: u32,
    /// Gather rays a pass casts at least: on a mesh of few patches, each point gets more rays
    /// and light samples (in proportion, up to 4 times `rays`), because there every patch
    /// covers much of the picture and its noise does not average out (a room of 2,500
    /// patches lit through windows: the image mean wandered by +-2 % from seed to seed).
    pub pass_rays: u64,
    /// Gather rays and light samples a pass casts at most: on a mesh of very many patches,
    /// each point gets fewer (in proportion, down to a sixteenth of `rays` and at least one
    /// light sample; below that, each patch gets one point instead of `points`), because
    /// there a patch covers a few pixels, and the picture's final gather averages many
    /// patches' noise (ten million triangles: 3.5 billion rays at the full count, 15 minutes
    /// of a laptop's two cores).
    pub pass_rays_max: u64,
    /// Learned light selection (`render::guide`): each patch first casts as many light
    /// samples as its points take and mixes what it learned into their choice of emitter,
    /// where that wins on held-out samples. Window office, smooth display, image mean over
    /// seeds 1-6: -1.6 / -2.7 / -2.1 / -1.6 / -1.9 / -1.4 % without, +0.1 / -0.3 / -0.3 /
    /// +0.1 / -0.6 / -1.9 % with.
    pub guided: bool,
}

impl Default for RegatherSettings {
    fn default() -> Self {
        RegatherSettings {
            points: 4,
            rays: 64,
            light_samples: 8,
            pass_rays: 4_000_000,
            pass_rays_max: PASS_RAYS_MAX,
            guided: true,
        }
    }
}

/// Default of [`RegatherSettings::pass_rays_max`].
/// Measured on hall-200k (155k leaves, 320 x 180, against Mitsuba 3): per-pixel RMSE 2.67,
/// 2.66, 2.67, 2.66 % at 45, 22, 11 and 5.5 million rays per pass (the corrections' time
/// 19 -> 2 s): the picture's final gather averages the patches' noise.
const PASS_RAYS_MAX: u64 = 32_000_000;

impl RegatherSettings {
    /// (points per patch, gather rays side, light samples per point) on a mesh of `patches`
    /// patches.
    fn per_point(&self, patches: usize) -> (usize, usize, u32) {
        let points = self.points.max(1) as u64;
        let base = self.rays.max(1) as u64;
        let patch_count = patches.max(1) as u64;
        let want = self.pass_rays / (patch_count * points).max(1);
        let mut scale = (want as f64 / base as f64).clamp(1.0, 4.0);
        let full = base + self.light_samples as u64;
        let cap = self.pass_rays_max.max(self.pass_rays);
        let allowed = cap / (patch_count * points).max(1);
        let mut points = points;
        let capped = allowed < full;
        if capped {
            scale = allowed as f64 / full as f64;
            if scale < 1.0 / 16.0 && points > 1 {
                // Below a sixteenth of the rays per point, the points go first: one point
                // per patch (still uniform over it, so H stays unbiased), with the rays the
                // cap leaves it. Ten million triangles: 5 million patches, 4 points at the
                // floor were 105 million rays a pass, 3 times the cap.
                points = 1;
                scale = (cap / patch_count) as f64 / full as f64;
            }
            scale = scale.clamp(1.0 / 16.0, 1.0);
        }
        // Rounded down under the cap, so that the pass stays within it.
        let side = (base as f64 * scale).sqrt();
        let side = (if capped { side.floor() } else { side.ceil() } as usize).max(1);
        let light = ((self.light_samples as f64 * scale).round() as u32).max(1);
        (points as usize, side, light)
    }
}

/// What one gather found at a patch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gathered {
    /// Irradiance H, the mean over the patch's points.
    pub h: DVec3,
    /// Share of the gather rays that hit nothing or a back side (what the solver reports as
    /// escaped: B A times this share).
    pub missed: f64,
    /// Share of the patch's points that are not enclosed (inside a closed object, where
    /// most of their rays meet back faces: a floor under a box standing on it).
    pub exposed: f64,
}

/// One pass: what the gather found at each patch.
pub(crate) fn pass(view: &SceneView, s: &RegatherSettings, seed: u64, pass: u32) -> Vec<Gathered> {
    let mesh = view.mesh;
    let (points, side, light_samples) = s.per_point(mesh.patches.len());
    let pside = (points as f64).sqrt().ceil() as usize;

    // Learning from fewer samples than the guide's least would hurt more than help (meshes
    // of hundreds of thousands of patches, one or two light samples per point).
    let learn_rays = points as u32 * light_samples;
    let clusters = (s.guided && view.emitters.len() >= 2 && learn_rays >= super::guide::MIN_RAYS)
        .then(|| EmitterClusters::build(view));
    (0..mesh.patches.len())
        .into_par_iter()
        .map(|i| {
            let p = &mesh.patches[i];
            let mut rng = sample::rng(seed, i, pass as usize, stream::REGATHER);
            let n = p.normal;
            // The patch's own learned light choice (`render::guide`), from as many light
            // samples as its points take.
            let learned = clusters
                .as_ref()
                .and_then(|c| learn_patch(view, c, i as u32, learn_rays, &mut rng));
            let guide = learned
                .as_ref()
                .zip(clusters.as_ref())
                .map(|(l, c)| Guide::single(l, c));
            let (mut h, mut missed, mut enclosed) = (DVec3::ZERO, 0usize, 0usize);
            for k in 0..points {
                let (a, b) = (
                    stratum(k % pside, pside, &mut rng),
                    stratum((k / pside) % pside, pside, &mut rng),
                );
                let x = super::gather::patch_point(view, i, a, b);
                let o = x + n * view.epsilon();
                // Direct light from both strategies, combined by the balance heuristic with
                // their sample counts (Veach & Guibas 1995): light samples alone have
                // unbounded variance where an emitter meets the patch (1/r^2 at a shared
                // edge: a furnace's corners), cosine rays alone miss a small bright emitter.
                let nl = light_samples as f64;
                let nc = (side * side) as f64;
                let mut direct = DVec3::ZERO;
                // The emitting polygon by its unoccluded irradiance here (`light_choice`).
                let choice = view.light_choice(x, n);
                for _ in 0..nl as u32 {
                    direct += mis_light_sample(view, x, n, &choice, guide, (nl, nc), &mut rng);
                }
                let mut indirect = DVec3::ZERO;
                let mut back = 0u32;
                for ci in 0..side {
                    for cj in 0..side {
                        let d =
                            cosine_dir(n, stratum(ci, side, &mut rng), stratum(cj, side, &mut rng));
                        match view.hit(o, d, 0.0, f64::INFINITY) {
                            Some(hit) if hit.front => {
                                // The patch's own reflected B (not the node interpolation):
                                // the piecewise-constant operator, whose reciprocity makes the
                                // power bookkeeping balance.
                                let q = hit.patch as usize;
                                let pq = &mesh.patches[q];
                                indirect += (view.patch_b[q] - pq.emission * PI).max(DVec3::ZERO);
                                if pq.emission.max_element() > 0.0 {
                                    // The emission this ray hits, weighted against the
                                    // light samples that could have chosen the same point.
                                    let p_cos = n.dot(d) / PI;
                                    let p_light = light_pdf(
                                        view,
                                        &choice,
                                        guide,
                                        hit.patch,
                                        hit.t * hit.t,
                                        -pq.normal.dot(d),
                                    );
                                    let w = nc * p_cos / (nc * p_cos + nl * p_light).max(1e-300);
                                    indirect += pq.emission * PI * w;
                                }
                            }
                            Some(_) => {
                                missed += 1;
                                back += 1;
                            }
                            None => missed += 1,
                        }
                    }
                }
                let mut direct = direct / nl.max(1.0);
                if view.has_luminaires() {
                    // Point sources: exact at the point.
                    direct += view.luminaire_irradiance(x, n);
                }
                h += direct + indirect / (side * side) as f64;
                enclosed += usize::from(super::meter::enclosed(back, (side * side) as u32));
            }
            Gathered {
                h: h / points as f64,
                missed: missed as f64 / (points * side * side) as f64,
                exposed: (points - enclosed) as f64 / points as f64,
            }
        })
        .collect()
}

/// One gather over `solution` on `mesh`: what it found at each patch.
#[allow(clippy::too_many_arguments)]
pub fn gather(
    mesh: &PatchMesh,
    solution: &Solution,
    luminaires: &[crate::scene::luminaire::Luminaire],
    two_sided: bool,
    scale: f64,
    s: &RegatherSettings,
    seed: u64,
    pass_index: usize,
) -> Vec<Gathered> {
    let view =
        SceneView::new(mesh, solution, two_sided, scale).with_luminaires(luminaires.to_vec());
    pass(&view, s, seed, pass_index as u32)
}

#[cfg(test)]
mod tests {
    use super::RegatherSettings;

    #[test]
    fn the_rays_per_point_follow_the_pass_budget() {
        let s = RegatherSettings::default();
        // Few patches: up to 4 x the rays; between the two budgets: as set.
        assert_eq!(s.per_point(1000), (4, 16, 32));
        assert_eq!(s.per_point(50_000), (4, 8, 8));
        // Many: in proportion to the cap (32M / (600k x 4) = 13 of 72 per point), down to a
        // sixteenth and one light sample.
        assert_eq!(s.per_point(600_000), (4, 3, 1));
        assert_eq!(s.per_point(1_500_000), (4, 2, 1));
        // Beyond that, one point per patch with what the cap leaves (32M / 1.9M = 16 of 72).
        assert_eq!(s.per_point(1_900_000), (1, 3, 2));
        assert_eq!(s.per_point(2_500_000), (1, 3, 1));
        assert_eq!(s.per_point(6_000_000), (1, 2, 1));
        let rays = |patches: usize| {
            let (points, side, light) = s.per_point(patches);
            (patches * points) as u64 * ((side * side) as u64 + light as u64)
        };
        for patches in [
            200_000, 600_000, 1_500_000, 1_900_000, 2_100_000, 2_500_000, 6_000_000,
        ] {
            assert!(
                rays(patches) <= s.pass_rays_max,
                "{patches}: {}",
                rays(patches)
            );
        }
        // Past the floor of one point and five rays, the cap cannot hold (64M patches).
        assert_eq!(s.per_point(64_000_000), (1, 2, 1));
    }
}
