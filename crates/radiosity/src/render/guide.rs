//! Light guide: learned light selection for the final gather. Per mesh node around the
//! patches the camera sees, a distribution over the emitter patches that actually light the
//! surface there, mixed into the image's light samples.
//!
//! Method:
//! - Emitter patches are grouped into clusters of [`CLUSTER_SIZE`] neighbours of one polygon
//!   (Morton order of their centroids): a few hundred learning samples cannot tell hundreds
//!   of sky patches apart one by one, but can tell which region of the sky a window shows.
//! - Before the image, every patch the camera sees often enough casts light samples of its
//!   own ([`learn`]: uniform points on it, emitters chosen as the image chooses them, shadow
//!   rays). Each sample credits its second moment (the squared estimate times its
//!   probability over the probability within its cluster) to (node, cluster) for its
//!   triangle's three corner nodes, weighted by its barycentric coordinates (the hat
//!   functions of the interpolation). A node's distribution over clusters is the square
//!   root of that sum, normalized: the choice that minimizes the variance of a choice by
//!   cluster, not the mean irradiance (which starves clusters whose light is a few rare
//!   rays: a sun seen past a roof edge).
//! - A shading point blends its triangle's corners: with barycentric weight w_c and node
//!   share a_c, the usual choice (`SceneView::light_choice`) gets sum w_c a_c and each
//!   corner's distribution w_c (1 - a_c) ([`Guide::pick`]); the estimate divides by the
//!   mixture's probability, so it is unbiased wherever the usual choice is (a defensive
//!   mixture, Hesterberg 1995). Corners without a distribution count as the usual choice.
//! - A pilot first: each patch casts [`PILOT_RAYS`] light samples of the usual choice, and
//!   where they were lit and vary little (squared coefficient of variation at most
//!   [`PILOT_CV2`]: a lamp that every point sees whole), the patch does not learn, and its
//!   nodes are not guided, as where the held-out test below turns a patch down. On the
//!   Cornell box this saves more than half the learning samples at the same error; a patch
//!   whose pilot saw no light still learns (through a window, one sample in ten may see
//!   the sky).
//! - The base share a is held out, not guessed: each patch learns a distribution from its
//!   even samples and measures, on its odd samples, the second moment of each mixture in
//!   [`SHARES`] against the usual choice ([`held_out`]); it keeps the least, or no
//!   guide where none wins (a ground patch that a sun shadow crosses: the learned sun is
//!   right for half of it and wrong for the other). A node takes the most cautious share of
//!   the patches around it.
//!
//! - The learning also sets how many light samples a camera sample takes on the patch
//!   ([`LightGuide::light_samples`]): the usual count times the nearest integer to
//!   sqrt(CV^2 / [`LIGHT_CV2`]), 1 to [`MAX_TIMES`], with CV^2 the squared coefficient of
//!   variation of one light sample of the estimator the held-out test chose (measured on
//!   the odd samples); steady patches keep the usual count. A share of the shadow rays
//!   that follows each patch's standard deviation brings the image's squared error down
//!   most for the rays spent. Default renders, per-pixel error, the same binary with and
//!   without: window office 10.9 -> 5.7 %, city block 8.4 -> 5.5 %, furnished room 3.1 ->
//!   2.7 %, bright cube and the Cornell box unchanged (1.5 %, 1.34 %); the render 0.43 ->
//!   0.72 s in the window office, the Cornell box at 512 x 512 3.8 -> 4.0 s.
//!
//! This is learned next-event estimation (Vorba et al. 2019, "Path guiding in production",
//! sect. 8; Vévoda, Kondapaneni & Křivánek 2018, "Bayesian online regression for adaptive
//! direct illumination sampling") at the granularity of the radiosity mesh, learned once
//! before the image rather than online.
//!
//! Why: the usual choice knows power, distance and orientation, not occlusion. A room lit
//! through two windows by a sky panel sends most light samples to the part of the sky the
//! wall hides. Measured on the generalization suite's default renders (per-pixel error
//! against the path tracer, docs/comparison.md, "Learned light selection"): window office
//! 17.8 -> 10.9 %, bright cube 2.5 -> 1.5 %, furnished room 3.4 -> 3.0 %; city block
//! 8.2 -> 8.4 % and hall-240 1.28 -> 1.27 % (no gain there, no loss beyond the noise;
//! without the held-out share the city block was 13 %).
//!
//! Inputs: the solved [`SceneView`], the camera, the samples per pixel and light samples per
//! camera sample, the run's seed. Output: [`LightGuide`] (the nodes' learned distributions);
//! [`LightGuide::at`] gives a shading point's [`Guide`].
//!
//! Invariants: deterministic for a seed and independent of the thread count (a patch's
//! learning draws from its own random stream; the patches and their sample counts come from
//! one ray per pixel centre; merged sums are taken in a sorted order); the learning costs at
//! most [`LEARN_SHARE`] of the light samples the patch's pixels will take, capped at
//! [`MAX_RAYS`], and patches that would get fewer than [`MIN_RAYS`] are not learned (small
//! patches in large scenes, where a handful of samples would hurt more than help).

use super::view::{LightChoice, SceneView};
use crate::sample::{self, stratum};
use crate::scene::Camera;
use glam::DVec3;
use rayon::prelude::*;

/// The shares of a guided light sample's choice left to the usual choice that a patch
/// chooses among (by held-out second moment, [`held_out`]).
pub(crate) const SHARES: [f64; 3] = [0.1, 0.25, 0.5];
/// Most learning samples per patch.
pub(crate) const MAX_RAYS: u32 = 1024;
/// Light samples of a patch's pilot ([`steady`]), which decides whether it learns at all.
pub(crate) const PILOT_RAYS: u32 = 32;
/// The pilot's squared coefficient of variation up to which a patch is not learned. On the
/// Cornell box at 128 x 128, 63 % of the learned patches (55 % of the learning samples) lie
/// at or below it; the held-out test had guided 44 % of them, and the render's error is the
/// same without (1.34 % per pixel); in the window office no patch lies at or below it.
pub(crate) const PILOT_CV2: f64 = 0.2;
/// The squared coefficient of variation of one light sample at which a patch keeps the
/// usual light-sample count; at 4 (and 9, 16) times it, twice (three, four times) as many.
pub(crate) const LIGHT_CV2: f64 = 0.1;
/// Most light samples a patch takes, as a multiple of the usual count.
pub(crate) const MAX_TIMES: u32 = 4;
/// Fewest learning samples worth a learned distribution.
pub(crate) const MIN_RAYS: u32 = 32;
/// Learning samples per light sample the patch's pixels take (estimated from one ray per
/// pixel centre).
pub(crate) const LEARN_SHARE: f64 = 0.25;

/// Emitter patches per cluster: the learned distributions are over clusters of
/// neighbouring emitter patches of one polygon (then by power within), since a few hundred
/// learning samples cannot tell hundreds of sky patches apart one by one, but can tell which
/// region of the sky a window shows.
pub(crate) const CLUSTER_SIZE: usize = 4;

/// Random stream of a patch's learning samples (pair (patch, 0)).
const STREAM: u64 = 0x61c8_8646_80b5_83eb;

/// Neighbouring emitter entries grouped: per polygon, its patches in Morton order of their
/// centroids (within the polygon's box), cut into runs of [`CLUSTER_SIZE`].
#[derive(Debug, Default)]
pub(crate) struct EmitterClusters {
    /// Per entry of `SceneView::emitters`: its cluster.
    of: Vec<u32>,
    /// Per entry: its probability within its cluster (by power).
    within: Vec<f64>,
    /// Per cluster: its entries and their cumulative power within it (to 1).
    members: Vec<Vec<u32>>,
    cdf: Vec<Vec<f64>>,
}

impl EmitterClusters {
    /// The clusters of `view`'s emitter entries.
    pub(crate) fn build(view: &SceneView) -> EmitterClusters {
        let mesh = view.mesh;
        let patch = |k: u32| &mesh.patches[view.emitters[k as usize] as usize];
        let mut by_polygon: Vec<u32> = (0..view.emitters.len() as u32).collect();
        by_polygon.sort_by_key(|&k| patch(k).polygon);
        let mut c = EmitterClusters {
            of: vec![0; view.emitters.len()],
            within: vec![0.0; view.emitters.len()],
            ..Default::default()
        };
        for run in by_polygon.chunk_by(|&a, &b| patch(a).polygon == patch(b).polygon) {
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            for &k in run {
                lo = lo.min(patch(k).centroid);
                hi = hi.max(patch(k).centroid);
            }
            let extent = (hi - lo).max(DVec3::splat(1e-300));
            let mut order: Vec<(u64, u32)> = run
                .iter()
                .map(|&k| {
                    let q = ((patch(k).centroid - lo) / extent * 1023.0).round();
                    (morton3(q.x as u32, q.y as u32, q.z as u32), k)
                })
                .collect();
            order.sort_unstable();
            for chunk in order.chunks(CLUSTER_SIZE) {
                let id = c.members.len() as u32;
                let power: Vec<f64> = chunk
                    .iter()
                    .map(|&(_, k)| patch(k).area * patch(k).emission.element_sum())
                    .collect();
                let total: f64 = power.iter().sum::<f64>().max(1e-300);
                let mut acc = 0.0;
                let mut cdf = Vec::with_capacity(chunk.len());
                for (&(_, k), p) in chunk.iter().zip(&power) {
                    c.of[k as usize] = id;
                    c.within[k as usize] = p / total;
                    acc += p / total;
                    cdf.push(acc);
                }
                c.members.push(chunk.iter().map(|&(_, k)| k).collect());
                c.cdf.push(cdf);
            }
        }
        c
    }

    /// A light sample's share of the second moment of a choice by cluster: its estimate's
    /// luminance `y` squared, times the probability `prob` it was drawn with, over entry
    /// `k`'s probability within its cluster.
    fn second_moment(&self, k: usize, y: f64, prob: f64) -> f64 {
        y * y * prob / self.within[k].max(1e-300)
    }
}

/// The 30-bit Morton code of three 10-bit coordinates.
fn morton3(x: u32, y: u32, z: u32) -> u64 {
    let spread = |v: u32| {
        let mut v = (v & 0x3ff) as u64;
        v = (v | (v << 16)) & 0x0300_00ff;
        v = (v | (v << 8)) & 0x0300_f00f;
        v = (v | (v << 4)) & 0x030c_30c3;
        (v | (v << 2)) & 0x0924_9249
    };
    spread(x) | (spread(y) << 1) | (spread(z) << 2)
}

/// One patch's learned distribution over emitter clusters.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Learned {
    /// Clusters with light, ascending.
    keys: Vec<u32>,
    /// Cumulative share of the learned irradiance over `keys` (ends at 1).
    cdf: Vec<f64>,
    /// Share of the samples left to the usual choice here (one of [`SHARES`]).
    share: f64,
}

impl Learned {
    /// From per-cluster learned irradiance (cluster, weight > 0), in any order; None when
    /// none.
    fn from_weights(mut w: Vec<(u32, f64)>) -> Option<Learned> {
        w.retain(|&(_, x)| x > 0.0 && x.is_finite());
        if w.is_empty() {
            return None;
        }
        w.sort_unstable_by_key(|&(k, _)| k);
        let total: f64 = w.iter().map(|&(_, x)| x).sum();
        let mut acc = 0.0;
        let cdf = w
            .iter()
            .map(|&(_, x)| {
                acc += x / total;
                acc
            })
            .collect();
        Some(Learned {
            keys: w.into_iter().map(|(k, _)| k).collect(),
            cdf,
            share: 1.0,
        })
    }

    /// From (cluster, second moment) pairs sorted by cluster: each cluster's pairs summed in
    /// their order, its weight the square root of the sum (the choice that minimizes the
    /// variance of a choice by cluster); None when none has any.
    fn from_sorted_moments(m: impl IntoIterator<Item = (u32, f64)>) -> Option<Learned> {
        let mut merged: Vec<(u32, f64)> = Vec::new();
        for (c, x) in m {
            match merged.last_mut() {
                Some(last) if last.0 == c => last.1 += x,
                _ => merged.push((c, x)),
            }
        }
        merged.iter_mut().for_each(|(_, x)| *x = x.sqrt());
        Learned::from_weights(merged)
    }

    /// The learned probability of cluster `c`.
    fn cluster_prob(&self, c: u32) -> f64 {
        match self.keys.binary_search(&c) {
            Ok(i) => sample::cdf_step(&self.cdf, i),
            Err(_) => 0.0,
        }
    }
}

/// A shading point's guide: the learned distributions of its triangle's corner nodes, each
/// with the point's barycentric weight times the node's learned share (1 - its base share),
/// the rest of the weight (`base`) left to the usual choice; and the clusters they are over.
#[derive(Clone, Copy)]
pub(crate) struct Guide<'a> {
    corners: [(&'a Learned, f64); 3],
    count: usize,
    base: f64,
    clusters: &'a EmitterClusters,
}

impl<'a> Guide<'a> {
    /// A guide of one learned distribution (a patch's, [`learn_patch`]), at its share.
    pub(crate) fn single(learned: &'a Learned, clusters: &'a EmitterClusters) -> Guide<'a> {
        Guide {
            corners: [(learned, 1.0 - learned.share), (&EMPTY, 0.0), (&EMPTY, 0.0)],
            count: 1,
            base: learned.share,
            clusters,
        }
    }

    /// The mixture's probability of emitter entry `k` (what [`Guide::pick`] returns with
    /// it), for multiple importance sampling.
    pub(crate) fn prob(&self, view: &SceneView, choice: &LightChoice, k: usize) -> f64 {
        self.base * view.emitter_prob(choice, k) + self.learned_prob(k)
    }

    /// The learned part's probability of emitter entry `k` (weighted by the corners' learned
    /// shares, so it sums to 1 - `base`).
    fn learned_prob(&self, k: usize) -> f64 {
        let c = self.clusters.of[k];
        let p: f64 = self.corners[..self.count]
            .iter()
            .map(|(l, w)| w * l.cluster_prob(c))
            .sum();
        p * self.clusters.within[k]
    }

    /// The emitter entry that `u` picks under the mixture of `choice` (share `base`, the low
    /// end of u) and the corners' learned distributions, and its probability under the
    /// mixture.
    pub(crate) fn pick(&self, view: &SceneView, choice: &LightChoice, u: f64) -> (usize, f64) {
        let a = self.base;
        if u < a {
            let (k, p) = view.pick_emitter(choice, (u / a).min(1.0));
            return (k, a * p + self.learned_prob(k));
        }
        if self.count == 0 {
            return view.pick_emitter(choice, u);
        }
        // A corner by its weight, a cluster by the corner's distribution, an entry by power.
        let mut t = (u - a).max(0.0);
        let mut corner = self.count - 1;
        for (i, (_, w)) in self.corners[..self.count].iter().enumerate() {
            if t < *w || i + 1 == self.count {
                t = (t / w.max(1e-300)).clamp(0.0, 1.0);
                corner = i;
                break;
            }
            t -= w;
        }
        let l = self.corners[corner].0;
        let i = sample::cdf_pick(&l.cdf, t);
        let lo = if i > 0 { l.cdf[i - 1] } else { 0.0 };
        let t = ((t - lo) / sample::cdf_step(&l.cdf, i).max(1e-300)).clamp(0.0, 1.0);
        let c = l.keys[i] as usize;
        let j = sample::cdf_pick(&self.clusters.cdf[c], t);
        let k = self.clusters.members[c][j] as usize;
        (k, self.prob(view, choice, k))
    }
}

/// The emitter entry that `u` picks under `choice`, or under `guide`'s mixture with it, and
/// its probability.
pub(crate) fn pick_emitter(
    view: &SceneView,
    choice: &LightChoice,
    guide: Option<Guide>,
    u: f64,
) -> (usize, f64) {
    match guide {
        Some(g) => g.pick(view, choice, u),
        None => view.pick_emitter(choice, u),
    }
}

/// The probability of emitter entry `k` under `choice`, or under `guide`'s mixture with it
/// (what [`pick_emitter`] returns with it).
pub(crate) fn emitter_prob(
    view: &SceneView,
    choice: &LightChoice,
    guide: Option<Guide>,
    k: usize,
) -> f64 {
    match guide {
        Some(g) => g.prob(view, choice, k),
        None => view.emitter_prob(choice, k),
    }
}

/// The learned distributions of the mesh nodes around the patches a camera sees.
#[derive(Debug, Default)]
pub struct LightGuide {
    clusters: EmitterClusters,
    learned: rustc_hash::FxHashMap<u32, Learned>,
    /// Per learned patch whose light spreads widely: its light-sample multiplier (> 1).
    times: rustc_hash::FxHashMap<u32, u32>,
}

impl LightGuide {
    /// The guide at the point of barycentrics (u, v) on the triangle of corner nodes
    /// `corners` (a `SurfaceHit`'s), if one of them has a learned distribution.
    pub(crate) fn at(&self, corners: [u32; 3], u: f64, v: f64) -> Option<Guide<'_>> {
        let weights = [1.0 - u - v, u, v].map(|w| w.clamp(0.0, 1.0));
        let total: f64 = weights.iter().sum();
        let mut g = Guide {
            corners: [(&EMPTY, 0.0); 3],
            count: 0,
            base: 1.0,
            clusters: &self.clusters,
        };
        for (c, w) in corners.iter().zip(weights) {
            if let Some(l) = self.learned.get(c) {
                let w = if total > 0.0 { w / total } else { 1.0 / 3.0 };
                let learned = w * (1.0 - l.share);
                if learned > 0.0 {
                    g.corners[g.count] = (l, learned);
                    g.count += 1;
                    g.base -= learned;
                }
            }
        }
        g.base = g.base.max(0.0);
        (g.count > 0).then_some(g)
    }

    /// How many nodes have a learned distribution.
    #[cfg(test)]
    fn len(&self) -> usize {
        self.learned.len()
    }

    /// The guide for `camera`'s image at `spp` camera samples per pixel and
    /// `light_samples` light samples per camera sample; None when there is nothing to
    /// choose (fewer than two emitter patches, no light samples).
    pub fn for_camera(
        view: &SceneView,
        camera: &Camera,
        spp: u32,
        light_samples: u32,
        seed: u64,
    ) -> Option<LightGuide> {
        if view.emitters.len() < 2 || light_samples == 0 {
            return None;
        }
        let eye = DVec3::from(camera.eye);
        let mut seen: Vec<u32> = (0..camera.height)
            .into_par_iter()
            .flat_map_iter(|y| {
                (0..camera.width).filter_map(move |x| {
                    let d = camera.ray_direction(x as f64 + 0.5, y as f64 + 0.5);
                    view.hit(eye, d, 0.0, f64::INFINITY)
                        .filter(|h| h.front)
                        .map(|h| h.patch)
                })
            })
            .collect();
        seen.par_sort_unstable();
        let per_pixel = spp.max(1) as f64 * light_samples as f64 * LEARN_SHARE;
        let mut budget: Vec<(u32, u32)> = Vec::new();
        for run in seen.chunk_by(|a, b| a == b) {
            let rays = (run.len() as f64 * per_pixel).min(MAX_RAYS as f64) as u32;
            if rays >= MIN_RAYS && view.mesh.patches[run[0] as usize].emission.max_element() <= 0.0
            {
                budget.push((run[0], rays));
            }
        }
        Some(Self::learn_patches(view, &budget, seed))
    }

    /// Learns `(patch, rays)` for each entry of `budget`: each learning sample adds its
    /// light, weighted by its barycentric weight, to its triangle's three corner nodes (the
    /// hat functions of the interpolation), so a node's distribution is what the surface
    /// around it sees, and a shading point blends its corners'.
    pub(crate) fn learn_patches(view: &SceneView, budget: &[(u32, u32)], seed: u64) -> LightGuide {
        let clusters = EmitterClusters::build(view);
        let per_patch: Vec<_> = budget
            .par_iter()
            .map(|&(p, rays)| (p, learn(view, &clusters, p, rays, seed)))
            .collect();
        let times = per_patch
            .iter()
            .filter(|(_, (_, _, t))| *t > 1)
            .map(|&(p, (_, _, t))| (p, t))
            .collect();
        let mut raw: Vec<(u32, u32, f64, f64)> = per_patch
            .into_iter()
            .flat_map(|(_, (w, share, _))| {
                w.into_iter().map(move |(node, c, x)| (node, c, x, share))
            })
            .collect();
        raw.par_sort_unstable_by(|a, b| {
            (a.0, a.1)
                .cmp(&(b.0, b.1))
                .then(a.3.total_cmp(&b.3))
                .then(a.2.total_cmp(&b.2))
        });
        let learned = raw
            .chunk_by(|a, b| a.0 == b.0)
            .filter_map(|run| {
                // A node guides as cautiously as the most cautious patch around it.
                let share = run.iter().map(|r| r.3).fold(0.0, f64::max);
                let mut l = Learned::from_sorted_moments(run.iter().map(|r| (r.1, r.2)))?;
                l.share = share;
                (share < 1.0).then_some((run[0].0, l))
            })
            .collect();
        LightGuide {
            clusters,
            learned,
            times,
        }
    }

    /// The light samples a camera sample takes on patch `patch`, `base` being the usual
    /// count: `base` times the patch's multiplier (1 to [`MAX_TIMES`]), which its learning
    /// set from the spread it measured (the guided estimator's where the guide won the
    /// held-out test): the nearest integer to sqrt(CV^2 / [`LIGHT_CV2`]), since to bring the
    /// image's squared error down at a given number of shadow rays, a patch's share of them
    /// should follow its standard deviation. Window office, default render: 10.9 % per
    /// pixel with 4 light samples everywhere, 5.2 % with 16 everywhere, at 1.1 and 1.6 s;
    /// on the Cornell box 16 everywhere changes nothing (1.34 / 1.33 %) at 1.2x the render
    /// time.
    pub(crate) fn light_samples(&self, patch: u32, base: u32) -> u32 {
        base * self.times.get(&patch).copied().unwrap_or(1)
    }
}

/// Stands in for a corner without a learned distribution (weight 0).
static EMPTY: Learned = Learned {
    keys: Vec::new(),
    cdf: Vec::new(),
    share: 1.0,
};

/// Patch `patch`'s learning: `rays` light samples at uniform points on it, each one's
/// second moment (luminance squared over its probability within its cluster, times its
/// probability: what the variance of a choice by cluster is made of) credited to (corner
/// node, emitter cluster) with the point's barycentric weight; one entry per (node, cluster),
/// sorted, clusters without light left out. Also the patch's base share: the one of
/// [`SHARES`] whose mixture with a distribution learned from the even samples has the least
/// second moment on the odd ones, or 1 (no guide) where none beats the usual choice there.
fn learn(
    view: &SceneView,
    clusters: &EmitterClusters,
    patch: u32,
    rays: u32,
    seed: u64,
) -> (Vec<(u32, u32, f64)>, f64, u32) {
    if let Some(nodes) = steady(view, patch, seed) {
        // Nothing to learn; its nodes guide no more than a patch the held-out test turned
        // down would let them (an entry without light, at share 1).
        return (nodes.into_iter().map(|n| (n, 0, 0.0)).collect(), 1.0, 1);
    }
    let mut rng = sample::rng(seed, patch as usize, 0, STREAM);
    let mut w: rustc_hash::FxHashMap<(u32, u32), f64> = Default::default();
    let lit = lit_samples(view, patch, rays, &mut rng, |(tri, s, t), k, y, prob| {
        let (c, m2) = (clusters.of[k], clusters.second_moment(k, y, prob));
        for (node, b) in tri.iter().zip([1.0 - s - t, s, t]) {
            *w.entry((*node, c)).or_insert(0.0) += m2 * b;
        }
    });
    let mut w: Vec<(u32, u32, f64)> = w.into_iter().map(|((n, c), x)| (n, c, x)).collect();
    w.sort_unstable_by_key(|&(n, c, _)| (n, c));
    let (share, squares) = held_out(clusters, &lit);
    // The chosen estimator's squared coefficient of variation per light sample, and the
    // light samples it earns (see `LightGuide::light_samples`).
    let mean = lit.iter().map(|s| s.1).sum::<f64>() / rays.max(1) as f64;
    let odd = (rays / 2).max(1) as f64;
    let cv2 = squared_cv(mean, squares / odd).unwrap_or(0.0);
    let times = (cv2.max(0.0) / LIGHT_CV2)
        .sqrt()
        .round()
        .clamp(1.0, MAX_TIMES as f64) as u32;
    (w, share, times)
}

/// The pilot of patch `patch`'s learning: [`PILOT_RAYS`] stratified light samples of the
/// usual choice (a stream of their own). Where some were lit and their squared coefficient
/// of variation is at most [`PILOT_CV2`], the usual choice already samples the light there
/// about as well as any mixture can: the corner nodes of the lit samples, sorted, so that
/// the patch is not learned. None where it is worth learning (also where the pilot saw no
/// light: through a window, one sample in ten may see the sky).
fn steady(view: &SceneView, patch: u32, seed: u64) -> Option<Vec<u32>> {
    let mut rng = sample::rng(seed, patch as usize, 1, STREAM);
    let mut nodes = Vec::new();
    let lit = lit_samples(view, patch, PILOT_RAYS, &mut rng, |(tri, _, _), _, _, _| {
        nodes.extend(tri)
    });
    let n = PILOT_RAYS as f64;
    let m1 = lit.iter().map(|s| s.1).sum::<f64>() / n;
    let m2 = lit.iter().map(|s| s.1 * s.1).sum::<f64>() / n;
    if !squared_cv(m1, m2).is_some_and(|cv2| cv2 <= PILOT_CV2) {
        return None;
    }
    nodes.sort_unstable();
    nodes.dedup();
    Some(nodes)
}

/// The squared coefficient of variation of an estimator with this `mean` and `second`
/// moment; None where the mean is not positive (nothing lit).
fn squared_cv(mean: f64, second: f64) -> Option<f64> {
    (mean > 0.0).then(|| second / (mean * mean) - 1.0)
}

/// `rays` stratified light samples at uniform points on patch `patch`, emitters chosen as
/// the images choose them: the lit ones as (entry, luminance, probability, index), each also
/// handed to `each` with its point (triangle's nodes and barycentrics s, t).
fn lit_samples(
    view: &SceneView,
    patch: u32,
    rays: u32,
    rng: &mut impl rand::Rng,
    mut each: impl FnMut(([u32; 3], f64, f64), usize, f64, f64),
) -> Vec<(usize, f64, f64, u32)> {
    let n = view.mesh.patches[patch as usize].normal;
    let mut lit = Vec::new();
    for i in 0..rays {
        let (tri, s, t) = super::gather::sample_patch(view, patch as usize, rng);
        let x = super::gather::node_point(view, tri, s, t);
        let choice = view.light_choice(x, n);
        let u = stratum(i as usize, rays as usize, rng);
        let (k, prob) = view.pick_emitter(&choice, u);
        let y = super::meter::luminance(super::gather::emitter_sample(view, x, n, k, prob, rng));
        if y > 0.0 {
            lit.push((k, y, prob, i));
            each((tri, s, t), k, y, prob);
        }
    }
    lit
}

/// Patch `patch`'s own learned distribution for the corrections' gather
/// (`render::regather`): `rays` light samples at uniform points on it drawn from `rng`, the
/// square root of their second moment per cluster, at the held-out share; None where
/// nothing lit them or the usual choice wins.
pub(crate) fn learn_patch(
    view: &SceneView,
    clusters: &EmitterClusters,
    patch: u32,
    rays: u32,
    rng: &mut impl rand::Rng,
) -> Option<Learned> {
    let lit = lit_samples(view, patch, rays, rng, |_, _, _, _| {});
    let (share, _) = held_out(clusters, &lit);
    if share >= 1.0 {
        return None;
    }
    let mut l = cluster_moments(clusters, lit.iter())?;
    l.share = share;
    Some(l)
}

/// The distribution over clusters of the square roots of the second moments of `samples`
/// (entry, luminance, probability, index).
fn cluster_moments<'a>(
    clusters: &EmitterClusters,
    samples: impl Iterator<Item = &'a (usize, f64, f64, u32)>,
) -> Option<Learned> {
    let mut m: Vec<(u32, f64)> = samples
        .map(|&(k, y, p, _)| (clusters.of[k], clusters.second_moment(k, y, p)))
        .collect();
    m.sort_unstable_by_key(|&(c, _)| c);
    Learned::from_sorted_moments(m)
}

/// The base share of [`SHARES`] (or 1) with the least second moment on the odd samples of
/// `lit` (entry, luminance, probability, index) under its mixture with the distribution the
/// even ones give, and the sum over the odd samples of that estimator's squares (its second
/// moment times the number of odd samples cast, the unlit ones adding zeros).
fn held_out(clusters: &EmitterClusters, lit: &[(usize, f64, f64, u32)]) -> (f64, f64) {
    let Some(l) = cluster_moments(clusters, lit.iter().filter(|s| s.3 % 2 == 0)) else {
        let plain: f64 = lit.iter().filter(|s| s.3 % 2 == 1).map(|s| s.1 * s.1).sum();
        return (1.0, plain);
    };
    let odd = || lit.iter().filter(|s| s.3 % 2 == 1);
    // Second moment of the usual choice, and of each mixture (importance-weighted).
    let plain: f64 = odd().map(|s| s.1 * s.1).sum();
    let mut best = (plain, 1.0);
    for &a in &SHARES {
        let m: f64 = odd()
            .map(|&(k, y, p, _)| {
                let q = a * p + (1.0 - a) * l.cluster_prob(clusters.of[k]) * clusters.within[k];
                y * y * p / q.max(1e-300)
            })
            .sum();
        if m < best.0 {
            best = (m, a);
        }
    }
    (best.1, best.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Material, Polygon, Scene};
    use rand::SeedableRng;

    /// A floor under a ceiling 1 m up with one 1.2 x 1.2 m hole, and a 12 x 12 m emitting
    /// panel 3 m up: a point on the floor sees a few per cent of the panel, through the hole.
    fn floor_under_a_hole(ceiling: f64, panel: f64) -> crate::Solved {
        floor_under_a_panel(ceiling, panel, 6.0, 1)
    }

    /// [`floor_under_a_hole`] with the panel `half` metres either side of the axis, made of
    /// `tiles` x `tiles` polygons.
    fn floor_under_a_panel(ceiling: f64, panel: f64, half: f64, tiles: usize) -> crate::Solved {
        let v = DVec3::new;
        let quad = |p: [DVec3; 4], material: usize| Polygon {
            vertices: p.to_vec(),
            uvs: None,
            material,
            group: 0,
            origin: "test".into(),
        };
        // Facing down: x0..x1, z0..z1 at height y.
        let down = |x0: f64, x1: f64, z0: f64, z1: f64, y: f64, m: usize| {
            quad([v(x0, y, z0), v(x1, y, z0), v(x1, y, z1), v(x0, y, z1)], m)
        };
        let (hx, hz) = ((-0.6, 0.6), (-0.6, 0.6));
        let side = 2.0 * half / tiles as f64;
        let tile = |i: usize| -half + side * i as f64;
        let panels = (0..tiles * tiles)
            .map(|k| {
                let (i, j) = (k % tiles, k / tiles);
                down(tile(i), tile(i + 1), tile(j), tile(j + 1), panel, 2)
            })
            .collect::<Vec<_>>();
        let mut scene = Scene {
            name: "hole".into(),
            polygons: vec![
                quad(
                    [
                        v(-2., 0., -2.),
                        v(-2., 0., 2.),
                        v(2., 0., 2.),
                        v(2., 0., -2.),
                    ],
                    0,
                ),
                down(-6.0, hx.0, -6.0, 6.0, ceiling, 1),
                down(hx.1, 6.0, -6.0, 6.0, ceiling, 1),
                down(hx.0, hx.1, -6.0, hz.0, ceiling, 1),
                down(hx.0, hx.1, hz.1, 6.0, ceiling, 1),
            ],
            materials: vec![
                Material::diffuse("floor", [0.5; 3]),
                Material::diffuse("ceiling", [0.0; 3]),
                Material {
                    emission: DVec3::splat(10.0),
                    ..Material::diffuse("sky", [0.0; 3])
                },
            ],
            groups: vec!["all".into()],
            camera: None,
            luminaires: Vec::new(),
        };
        scene.polygons.extend(panels);
        let mut settings = crate::Settings::default();
        settings.render.enabled = false;
        crate::Solved::solve(scene, &settings, &|_| {}).unwrap()
    }

    /// Every floor patch, `rays` learning samples each.
    fn floor_budget(view: &SceneView, rays: u32) -> Vec<(u32, u32)> {
        (0..view.mesh.patches.len() as u32)
            .filter(|&p| {
                let q = &view.mesh.patches[p as usize];
                q.normal.y > 0.9 && q.centroid.y.abs() < 1e-9
            })
            .map(|p| (p, rays))
            .collect()
    }

    /// Mean and standard deviation of `n` stratified light samples at x (up normal).
    fn light_samples(view: &SceneView, x: DVec3, guide: Option<Guide>, n: u32) -> (f64, f64) {
        let mut rng = rand_pcg::Pcg32::seed_from_u64(5);
        let choice = view.light_choice(x, DVec3::Y);
        let (mut sum, mut sum2) = (0.0, 0.0);
        for k in 0..n {
            let e = super::super::gather::light_sample(
                view,
                x,
                DVec3::Y,
                &choice,
                guide,
                (k % 4, 4),
                &mut rng,
            )
            .y;
            sum += e;
            sum2 += e * e;
        }
        let mean = sum / n as f64;
        (mean, (sum2 / n as f64 - mean * mean).max(0.0).sqrt())
    }

    /// Where the usual choice already samples the light evenly (a small panel of tiles,
    /// nothing in between), the pilot keeps patches from learning: no node is guided, no
    /// learning samples are spent, and the light-sample count stays the usual one; under
    /// the hole every floor patch still learns (the test below), and takes more light
    /// samples.
    #[test]
    fn the_pilot_skips_an_open_panel_and_light_through_a_hole_gets_more_samples() {
        // A 1 x 1 m panel of 4 x 4 tiles 3 m up, the black ceiling above it: nothing hides
        // it, and the usual choice picks the tiles by their unoccluded light.
        let solved = floor_under_a_panel(3.5, 3.0, 0.5, 4);
        let settings = crate::Settings::default();
        let view = solved.view(&settings);
        assert!(
            view.emitters.len() > 2 * CLUSTER_SIZE,
            "{}",
            view.emitters.len()
        );
        let budget = floor_budget(&view, MAX_RAYS);
        assert!(budget.len() >= 4, "{} floor patches", budget.len());
        for &(p, _) in &budget {
            assert!(steady(&view, p, 1).is_some(), "patch {p} would learn");
        }
        let guide = LightGuide::learn_patches(&view, &budget, 1);
        assert_eq!(
            guide.len(),
            0,
            "{} emitters {} budget",
            view.emitters.len(),
            budget.len()
        );
        // And they keep the usual light-sample count.
        for &(p, _) in &budget {
            assert_eq!(guide.light_samples(p, 4), 4, "patch {p}");
        }
        // Under the hole, no floor patch is steady, and each takes more light samples: one
        // sample in a few sees the panel through the hole, so even the guided estimator
        // spreads widely (its CV^2 far above LIGHT_CV2).
        let solved = floor_under_a_hole(1.0, 3.0);
        let view = solved.view(&settings);
        let budget = floor_budget(&view, MAX_RAYS);
        for &(p, _) in &budget {
            assert!(steady(&view, p, 1).is_none(), "patch {p} would not learn");
        }
        let guide = LightGuide::learn_patches(&view, &budget, 1);
        let more = budget
            .iter()
            .filter(|&&(p, _)| guide.light_samples(p, 4) > 4)
            .count();
        assert!(more * 4 >= budget.len() * 3, "{more} of {}", budget.len());
        assert!(budget
            .iter()
            .all(|&(p, _)| guide.light_samples(p, 4) <= 4 * MAX_TIMES));
    }

    /// Guided light samples on a floor lit through a hole are unbiased (against 16x as many
    /// unguided samples) and far less noisy per sample: the unguided choice sends most
    /// samples to the part of the panel the ceiling hides.
    #[test]
    fn guided_light_samples_through_a_hole_are_unbiased_and_less_noisy() {
        let solved = floor_under_a_hole(1.0, 3.0);
        let settings = crate::Settings::default();
        let view = solved.view(&settings);
        assert!(
            view.emitters.len() >= 16,
            "{} emitter patches",
            view.emitters.len()
        );
        let budget = floor_budget(&view, MAX_RAYS);
        let guide = LightGuide::learn_patches(&view, &budget, 1);
        assert!(
            guide.len() >= budget.len() / 2,
            "{} of {}",
            guide.len(),
            budget.len()
        );
        let v = DVec3::new;
        for x in [v(0.1, 0.0, 0.2), v(-0.9, 0.0, 0.4), v(1.5, 0.0, -1.1)] {
            let h = view
                .hit(x + DVec3::Y * 0.5, -DVec3::Y, 0.0, f64::INFINITY)
                .unwrap();
            let g = guide
                .at(h.corners, h.u, h.v)
                .expect("a lit floor point has a guide");
            let n = 20_000;
            let (exact, sd_exact) = light_samples(&view, x, None, 16 * n);
            let (mean, sd) = light_samples(&view, x, Some(g), n);
            let (_, sd_plain) = light_samples(&view, x, None, n);
            let sigma = (sd * sd / n as f64 + sd_exact * sd_exact / (16 * n) as f64).sqrt();
            assert!(exact > 0.0);
            assert!(
                (mean - exact).abs() <= 4.0 * sigma,
                "{x}: guided {mean} against {exact} +- {sigma}"
            );
            // Measured: 0.35-0.39 of the unguided noise (7-8x less variance).
            assert!(
                sd < 0.5 * sd_plain,
                "{x}: sd guided {sd}, unguided {sd_plain}"
            );
        }
    }

    /// The corrections' gather (`render::regather`) with its patches' own learned choice:
    /// each lit floor patch's H (the light through the hole only: the ceiling and the panel
    /// reflect nothing) against 32,768 unguided light samples per patch, over two seeds: no
    /// bias in the floor's total, and less error per patch than the usual choice.
    #[test]
    fn the_corrections_gather_through_a_hole_is_unbiased_and_less_noisy() {
        use super::super::regather::{pass, RegatherSettings};
        let solved = floor_under_a_hole(2.5, 6.0);
        let view = solved.view(&crate::Settings::default());
        let floor = floor_budget(&view, 0);
        let n_ref = 32_768;
        let reference: Vec<f64> = floor
            .par_iter()
            .map(|&(p, _)| {
                let mut rng = rand_pcg::Pcg32::seed_from_u64(p as u64);
                let n = view.mesh.patches[p as usize].normal;
                let mut sum = 0.0;
                for i in 0..n_ref {
                    let x = super::super::gather::point_on_patch(&view, p as usize, &mut rng);
                    let choice = view.light_choice(x, n);
                    let u = stratum(i, n_ref, &mut rng);
                    let (k, prob) = view.pick_emitter(&choice, u);
                    let e = super::super::gather::emitter_sample(&view, x, n, k, prob, &mut rng);
                    sum += e.y;
                }
                sum / n_ref as f64
            })
            .collect();
        let lit: Vec<usize> = (0..floor.len()).filter(|&i| reference[i] > 0.0).collect();
        assert!(lit.len() >= 16, "{} lit floor patches", lit.len());
        let total_ref: f64 = lit
            .iter()
            .map(|&i| reference[i] * view.mesh.patches[floor[i].0 as usize].area)
            .sum();
        let errors = |guided: bool| {
            let s = RegatherSettings {
                guided,
                ..Default::default()
            };
            let (mut sq, mut norm, mut total) = (0.0, 0.0, 0.0);
            for seed in [1, 2] {
                let h = pass(&view, &s, seed, 0);
                for &i in &lit {
                    let (p, r) = (floor[i].0 as usize, reference[i]);
                    let a = view.mesh.patches[p].area;
                    sq += (h[p].h.y - r).powi(2) * a;
                    norm += r * r * a;
                    total += h[p].h.y * a / 2.0;
                }
            }
            ((sq / norm).sqrt(), total / total_ref - 1.0)
        };
        let (plain, plain_bias) = errors(false);
        let (guided, guided_bias) = errors(true);
        assert!(plain_bias.abs() < 0.02, "unguided total {plain_bias:+}");
        assert!(guided_bias.abs() < 0.02, "guided total {guided_bias:+}");
        // Measured: 7.4 % against 7.7 % (the cosine rays, combined by MIS, find the hole
        // well here; the guide's gain is where they do not: a room lit through windows).
        assert!(
            guided < plain,
            "per patch: guided {guided}, unguided {plain}"
        );
    }

    /// The learning is the same on one thread and on three.
    #[test]
    fn the_guide_does_not_depend_on_the_thread_count() {
        let solved = floor_under_a_hole(1.0, 3.0);
        let settings = crate::Settings::default();
        let view = solved.view(&settings);
        let budget = floor_budget(&view, 64);
        let learn = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let g = LightGuide::learn_patches(&view, &budget, 3);
                    (g.learned, g.times)
                })
        };
        let one = learn(1);
        assert!(!one.0.is_empty() && !one.1.is_empty());
        assert_eq!(one, learn(3));
    }

    #[test]
    fn the_learned_probabilities_sum_to_one_and_skip_unlit_entries() {
        let l = Learned::from_weights(vec![(7, 1.0), (2, 3.0), (5, 0.0), (9, f64::NAN)]).unwrap();
        assert_eq!(l.keys, vec![2, 7]);
        assert!((l.cluster_prob(2) - 0.75).abs() < 1e-12);
        assert!((l.cluster_prob(7) - 0.25).abs() < 1e-12);
        assert_eq!(l.cluster_prob(5), 0.0);
        assert!(Learned::from_weights(vec![(1, 0.0)]).is_none());
    }
}
