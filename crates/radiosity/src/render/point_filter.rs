//! Irradiance filtering over a set of points: the indirect light of neighbouring points of a
//! calculation grid or a lightmap is gathered once per point with few rays and shared between
//! neighbours, so a dense set costs a fraction of measuring every point on its own.
//!
//! Method (irradiance filtering, Kontkanen, Räsänen & Keller 2004, with the weights of Ward's
//! irradiance cache, Ward, Rubinstein & Clear 1988):
//! 1. Every point is started as by [`super::meter::measure`]: its direct light from the
//!    emitters (closed-form unoccluded values, sampled visibility; exact luminaires) is refined
//!    on its own to half the point's error budget; no direct light is shared, so shadows and
//!    penumbrae keep their full resolution. Its indirect light gets a first batch of 8 x 8
//!    stratified gather rays, which also give the harmonic mean distance R of the surfaces
//!    around it (small near walls, contacts and furniture, where the indirect light changes
//!    fast).
//! 2. The indirect irradiance at point i is the weighted mean of its neighbours' gathers,
//!    w_ij = 1 - eps_ij / a with Ward's error estimate
//!    eps_ij = |x_i - x_j| / min(R_i, R_j) + sqrt(1 - n_i . n_j), for eps_ij < a (`reach`),
//!    neighbours no farther than [`MAX_SPACINGS`] point spacings, not in front of i (a
//!    neighbour above i's tangent plane, as at an inside corner, sees other light), and not
//!    inside an object (a point whose gather rays mostly meet back faces, as where a work
//!    plane passes through a cabinet: it keeps its own value and lends none). Its
//!    variance is sum w_ij^2 V_j / (sum w_ij)^2 with V_j the variance of j's mean: the
//!    neighbours' gathers are independent, so the noise falls with the effective number of
//!    neighbours, (sum w)^2 / sum w^2.
//! 3. Points whose estimated error (the direct's and the filtered indirect's variance) is still
//!    above the target get more gather rays, sized by the predicted need, and everything is
//!    filtered again; a few rounds.
//!
//! The estimated error covers the sampling noise only. The filter also has a bias, the
//! curvature of the indirect irradiance over the kernel (the symmetric kernel cancels the
//! linear part; Ward's eps keeps the kernel small where R says the light changes fast). It is
//! measured, not estimated: in `tests/point_filter.rs` (a grey room with a box, a grid around
//! it) the mean bias against points measured alone at 0.25 % is within +-0.11 % for reaches
//! 0.1 to 0.4 at 1 % and 3 % targets, and against Radiance's brute-force reference on a
//! furnished room's work plane it is unchanged from the points measured alone
//! (docs/measured-light.md). The default reach, sqrt(10 x accuracy) within [0.1, 0.5] (0.32 at
//! 1 %), is where the sweep's errors stopped falling.
//!
//! Inputs: a [`SceneView`], the points (position, unit normal), their typical spacing, the
//! [`MeterSettings`] (`filter` is the reach a), a seed and each point's stream index. Output:
//! one [`Measured`] per point. Deterministic for a seed and the stream indices whatever the
//! thread count: every point draws from its own stream, and the filter is a fixed function of
//! the gathers, summed in point order.

use super::meter::{batch_side, luminance, Measured, MeterSettings, PointMeter};
use super::view::SceneView;
use glam::DVec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;

/// Side of the first gather batch of every point (64 rays: enough strata for a variance and
/// a harmonic mean distance).
const FIRST_SIDE: u32 = 4;
/// Neighbours lie within this many point spacings (bounds the cost where R is large, as in an
/// open scene).
pub const MAX_SPACINGS: f64 = 8.0;
/// A point's own gather replaces the filtered value (when its variance is smaller) only from
/// this many rays on: the 8 x 8 strata the meter's variance estimate needs on its own.
const OWN_MIN_RAYS: u32 = 64;
/// Rounds of added gather rays after the first filter.
const ROUNDS: usize = 10;

/// The default reach for a target `accuracy` (see the module doc): sqrt(10 x accuracy) within
/// [0.1, 0.5].
pub fn default_reach(accuracy: f64) -> f64 {
    (accuracy * 10.0).sqrt().clamp(0.1, 0.5)
}

/// Measures every point of `points`, sharing indirect light between neighbours (see the
/// module doc); `spacing` is the points' typical distance to their nearest neighbours (a
/// grid's spacing, a lightmap's texel size) and `index_of(k)` point k's stream index.
/// `advance` is called with the number of points whose first pass just finished.
pub fn measure_set(
    view: &SceneView,
    points: &[(DVec3, DVec3)],
    spacing: f64,
    settings: &MeterSettings,
    seed: u64,
    index_of: &(dyn Fn(usize) -> usize + Sync),
    advance: &(dyn Fn(u64) + Sync),
) -> Vec<Measured> {
    measure_footprints(
        view,
        points,
        &[],
        spacing,
        settings,
        seed,
        index_of,
        advance,
    )
}

/// [`measure_set`] with each point's light (direct and gathered) averaged over its footprint
/// (`footprints[k]`, see [`super::meter::measure_footprint`]; an empty list, or an empty
/// `footprints`, measures the point alone): a lightmap's texels.
#[allow(clippy::too_many_arguments)]
pub fn measure_footprints(
    view: &SceneView,
    points: &[(DVec3, DVec3)],
    footprints: &[Vec<(DVec3, DVec3)>],
    spacing: f64,
    settings: &MeterSettings,
    seed: u64,
    index_of: &(dyn Fn(usize) -> usize + Sync),
    advance: &(dyn Fn(u64) + Sync),
) -> Vec<Measured> {
    let footprint = |k: usize| -> &[(DVec3, DVec3)] { footprints.get(k).map_or(&[], |f| f) };
    let reach = settings.filter;
    if view.reflectors.is_empty() || reach <= 0.0 || spacing <= 0.0 || !spacing.is_finite() {
        // Nothing to share: each point on its own.
        return points
            .par_iter()
            .enumerate()
            .map(|(k, &(x, n))| {
                let r = super::meter::measure_footprint(
                    view,
                    x,
                    n,
                    footprint(k),
                    settings,
                    seed,
                    index_of(k),
                );
                advance(1);
                r
            })
            .collect();
    }
    // 1. Direct light per point, a first gather batch.
    let mut meters: Vec<PointMeter> = points
        .par_iter()
        .enumerate()
        .map(|(k, &(x, n))| {
            let mut p =
                PointMeter::start_direct(view, x, n, footprint(k), seed, index_of(k), FIRST_SIDE);
            p.add_gather(view, FIRST_SIDE, settings);
            // The direct part to half the budget (the filtered gather gets the rest).
            while p.direct_variance() > 0.5 * p.target(settings).powi(2)
                && p.double_shadow_rays(view, settings)
            {}
            advance(1);
            p
        })
        .collect();
    let max_reach = MAX_SPACINGS * spacing;
    let grid = Neighbours::new(points, max_reach);
    // Points that see mostly back faces lie inside objects (a work plane through a cabinet):
    // they neither share nor take light (and get no more rays, so this stays fixed).
    let enclosed: Vec<bool> = meters.iter().map(PointMeter::enclosed).collect();
    let scales = (reach, spacing, max_reach);
    let r = distances(points, &meters, &enclosed, &grid, scales);
    let mut filtered = vec![(DVec3::ZERO, DVec3::ZERO); points.len()];
    filter(
        points,
        &meters,
        &enclosed,
        &r,
        &grid,
        scales,
        None,
        &mut filtered,
    );
    // 3. More rays where the estimate is still above the target.
    for _ in 0..ROUNDS {
        // Per point: the shadow rays to double (the direct part over half the budget) and
        // the side of the gather batch to add (0: none).
        let todo: Vec<(bool, u32)> = meters
            .par_iter()
            .enumerate()
            .map(|(k, p)| {
                if enclosed[k] {
                    // Inside an object: light reaches it only through back faces; more rays
                    // would only refine that.
                    return (false, 0);
                }
                let (mean, var) = filtered[k];
                let t = p.target_for(settings, mean);
                let dv = p.direct_variance();
                let iv = luminance(var);
                if iv == 0.0 && p.gathers() && p.gather.n < OWN_MIN_RAYS {
                    // A variance of 0 from a few rays that happen to agree (and no neighbour
                    // to say otherwise): too few to trust, gather the meter's first batch.
                    return (false, 8);
                }
                if dv + iv <= t * t {
                    return (false, 0);
                }
                let direct = dv > 0.5 * t * t;
                // The indirect part's share of the budget; where the direct part alone is over
                // it (a penumbra at the shadow-ray limit), a quarter of the direct's variance,
                // as the meter on its own would do.
                let room = (t * t - dv).max(0.25 * dv);
                let mut side = 0;
                if room > 0.0 && iv > room && p.gather.n * 2 <= settings.max_gather_rays {
                    // The filtered variance falls at best as 1 / n of this point's rays (where
                    // the neighbours dominate it, they get their own rays, or this point's
                    // own value wins once it is better): add what would meet the target, 15 %
                    // spare, at least a quarter and at most three times the rays so far.
                    side = batch_side(p.gather.n, iv, room, 3.0, settings.max_gather_rays);
                }
                (direct, side)
            })
            .collect();
        let changed = meters
            .par_iter_mut()
            .enumerate()
            .map(|(k, p)| {
                let (direct, side) = todo[k];
                let shot = direct && p.double_shadow_rays(view, settings);
                if side > 0 {
                    p.add_gather(view, side, settings);
                }
                shot || side > 0
            })
            .filter(|&c| c)
            .count();
        if changed == 0 {
            break;
        }
        // Re-filter the points within reach of a point whose gather grew (a point's direct
        // light enters only its own value, in `finish`).
        let mut dirty = vec![false; points.len()];
        for k in (0..points.len()).filter(|&k| todo[k].1 > 0) {
            let xk = points[k].0;
            grid.each_near(xk, |i| {
                if points[i].0.distance(xk) <= max_reach {
                    dirty[i] = true;
                }
            });
        }
        filter(
            points,
            &meters,
            &enclosed,
            &r,
            &grid,
            scales,
            Some(&dirty),
            &mut filtered,
        );
    }
    meters
        .iter()
        .zip(&filtered)
        .map(|(p, &(mean, var))| p.finish(mean, var))
        .collect()
}

/// Every point's R (see [`measure_set`]): the harmonic mean distance of its first gather,
/// bounded by its neighbours' R plus their distance, clamped. Computed once, after the first
/// batch: R is a property of the geometry around the point, and fixed R lets each round
/// re-filter only the neighbourhoods of the points that got more rays.
fn distances(
    points: &[(DVec3, DVec3)],
    meters: &[PointMeter],
    enclosed: &[bool],
    grid: &Neighbours,
    (reach, spacing, max_reach): (f64, f64, f64),
) -> Vec<f64> {
    // The distance to the surroundings changes no faster than the position: R_i is at most
    // R_j + |x_i - x_j| for every neighbour j (Lipschitz). A few rays' harmonic mean can
    // miss a near wall by chance; its neighbours nearer the wall then bound it. R is then
    // clamped above by the farthest neighbour considered, and below only to stay positive:
    // a lightmap's texels lie far closer than their spacing in 3D where many small charts
    // cover detailed geometry (Sibenik's columns at 1 m texels), and R raised to the
    // spacing there made texels a fraction of a metre apart share across contacts and
    // creases whose R is centimetres (gather error 15.5 % against 9.2 % unfiltered); on a
    // regular grid no neighbour is nearer than the spacing, so the bound changed nothing.
    let raw: Vec<f64> = meters
        .iter()
        .map(|p| p.gather.harmonic_distance())
        .collect();
    (0..points.len())
        .into_par_iter()
        .map(|i| {
            let xi = points[i].0;
            let mut ri = raw[i];
            grid.each_near(xi, |j| {
                if !enclosed[j] {
                    ri = ri.min(raw[j] + xi.distance(points[j].0));
                }
            });
            ri.clamp(1e-6 * spacing, max_reach / reach)
        })
        .collect()
}

/// The filtered indirect irradiance and its variance of the mean at every point marked in
/// `dirty` (all where None), written into `out`.
#[allow(clippy::too_many_arguments)]
fn filter(
    points: &[(DVec3, DVec3)],
    meters: &[PointMeter],
    enclosed: &[bool],
    r: &[f64],
    grid: &Neighbours,
    (reach, spacing, max_reach): (f64, f64, f64),
    dirty: Option<&[bool]>,
    out: &mut [(DVec3, DVec3)],
) {
    out.par_iter_mut()
        .enumerate()
        .filter(|(i, _)| dirty.is_none_or(|d| d[*i]))
        .for_each(|(i, slot)| {
            let (xi, ni) = points[i];
            if enclosed[i] {
                *slot = (meters[i].gather.mean(), meters[i].gather.variance());
                return;
            }
            let (mut sw, mut sw2v, mut swe) = (0.0, DVec3::ZERO, DVec3::ZERO);
            grid.each_near(xi, |j| {
                if enclosed[j] {
                    return;
                }
                let (xj, nj) = points[j];
                let d = xi - xj;
                let dist = d.length();
                if dist > max_reach {
                    return;
                }
                // j in front of i's tangent plane (an inside corner): other light.
                if j != i && d.dot(ni + nj) < -0.01 * spacing {
                    return;
                }
                let eps = dist / r[i].min(r[j]) + (1.0 - ni.dot(nj)).max(0.0).sqrt();
                if eps >= reach {
                    return;
                }
                let w = 1.0 - eps / reach;
                let g = &meters[j].gather;
                sw += w;
                swe += g.mean() * w;
                sw2v += g.variance() * (w * w);
            });
            let own = &meters[i].gather;
            let (mean, var) = (swe / sw, sw2v / (sw * sw));
            // Where the neighbours are noisier than this point's own gather (a point
            // gathered to its target among rougher ones), its own value is the better one;
            // but only once its own variance rests on enough rays (a few rays that happen
            // to agree, all dark say, estimate a variance of 0).
            if sw > 0.0 && (own.n < OWN_MIN_RAYS || luminance(var) < luminance(own.variance())) {
                *slot = (mean, var);
            } else {
                *slot = (own.mean(), own.variance());
            }
        });
}

/// A uniform hash grid over the points, cells `cell` wide: the points within `cell` of a
/// position lie in its cell's 3 x 3 x 3 block.
struct Neighbours {
    cell: f64,
    cells: FxHashMap<[i64; 3], Vec<u32>>,
}

impl Neighbours {
    fn new(points: &[(DVec3, DVec3)], cell: f64) -> Neighbours {
        let mut cells: FxHashMap<[i64; 3], Vec<u32>> = FxHashMap::default();
        for (k, &(x, _)) in points.iter().enumerate() {
            cells.entry(Self::key(x, cell)).or_default().push(k as u32);
        }
        Neighbours { cell, cells }
    }

    fn key(x: DVec3, cell: f64) -> [i64; 3] {
        let q = (x / cell).floor();
        [q.x as i64, q.y as i64, q.z as i64]
    }

    /// Calls `f` with every point in the 3 x 3 x 3 cells around `x`, in a fixed order.
    fn each_near(&self, x: DVec3, mut f: impl FnMut(usize)) {
        let [a, b, c] = Self::key(x, self.cell);
        for i in a - 1..=a + 1 {
            for j in b - 1..=b + 1 {
                for k in c - 1..=c + 1 {
                    if let Some(v) = self.cells.get(&[i, j, k]) {
                        for &p in v {
                            f(p as usize);
                        }
                    }
                }
            }
        }
    }
}
