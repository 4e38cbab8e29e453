//! Point values by final gather: the irradiance at a point, with its estimated error, for
//! probes and calculation grids (the numbers a lighting designer reads, where the image only
//! needs to look right).
//!
//! Method, at a point x with unit normal n (on a surface, or free-standing anywhere):
//! - **Direct light**, per emitting patch j: the unoccluded irradiance in closed form,
//!   E0_j = L_j * 1/2 * |sum_k theta_k n . u_k| over the edges of the patch polygon clipped to
//!   the half-space above x's tangent plane (Lambert's polygon formula; Baum, Rushmeier &
//!   Winget 1989, eq. 7), times the visible fraction V of its emitting polygon (all of a
//!   panel's patches share one), estimated from shadow rays dealt to the polygon's patches by
//!   their unoccluded share (stratified) and weighted by cos cos / r^2 over the sampling
//!   density (a ratio estimator: exact where the polygon is wholly visible or wholly hidden,
//!   consistent in penumbrae). Shadow rays are doubled per polygon where the visibility
//!   varies, until the error target is met, and where they all agree (wholly visible or
//!   hidden) until 256 of them do or the light one stratum could hide is within the target
//!   (a slot's floor sees a panel through a gap 16 rays can miss); the cost per point grows
//!   with the number of emitting polygons, not with how finely they are meshed.
//! - **Indirect light**: stratified cosine-distributed gather rays, in batches (16 x 16 first
//!   at 1 % accuracy, fewer at looser targets, then each sized by the predicted need). With
//!   `bounces` 2 (the default) each hit point is shaded: rho (E_direct + E_indirect) there, its
//!   direct light from one light sample on the emitters and the emission that one more cosine
//!   ray hits, combined by the balance heuristic (Veach & Guibas 1995; light sampling alone has
//!   unbounded variance where an emitter meets the hit's surface), its indirect light from that
//!   ray's lookup of the solution's smooth reflected radiosity B - pi Ke (pi L for cosine
//!   sampling), unless that ray lands within twice its patch's size (2 sqrt(area)): then
//!   the hit is shaded the same way one bounce further (at most 16), because an
//!   interpolation over the patch cannot hold the light of a crevice or contact seen from
//!   that close (at the foot of Sibenik's columns the lookup read 5x a path tracer's light;
//!   `tests/meter.rs`). The solution's discretization error (contacts, shadow edges at
//!   element resolution) then enters only after two reflections, and not from near
//!   surfaces: against Radiance, 0.84 -> 0.44 % RMS
//!   on an empty room's floor and 0.55 -> 0.29 % on a furnished room's work plane, at about 3x
//!   the time. With `bounces` 1 each hit contributes the solution's reflected radiosity
//!   directly, except a hit within twice its patch's size, which is shaded as with 2 (read
//!   there, Sibenik's lightmap texels at 2 m were 88 % RMS off the path tracer, shaded 4 %).
//!   The emission seen by the first rays is the direct part's.
//! - **Error**: the estimated standard error (1 sigma) of the sampled parts: the ratio
//!   estimators' variances plus the gather's sample variance over its ray count (conservative
//!   for stratified rays). Sampling stops when 2 sigma is within `accuracy` of the CIE Y
//!   (luminance-weighted) total, or at the ray limits. The error does not include the
//!   radiosity solution's own discretization error, which the indirect part inherits.
//!
//! Inputs: a [`SceneView`], a point, a normal, [`MeterSettings`], a seed and the point's index
//! (its random stream). Output: [`Measured`]. Deterministic for a seed and index, whatever the
//! thread count (each point draws from its own generator).
//!
//! References: Baum, Rushmeier & Winget 1989, "Improving radiosity solutions through the use
//! of analytically determined form-factors" (the polygon formula); Reichert 1992 and
//! Lischinski, Tampieri & Greenberg 1993 (final gathering over a radiosity solution).

use super::view::{LightChoice, SceneView, SurfaceHit};
use crate::geom::clip_to_plane;
use crate::sample::{self, cosine_dir, square_to_patch, stratum, stream};
use glam::DVec3;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// CIE Y weights of linear sRGB / Rec. 709 primaries (luminance from RGB).
pub const LUMINANCE_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// The CIE Y (luminance-weighted) value of a linear RGB triple.
pub fn luminance(c: DVec3) -> f64 {
    c.dot(DVec3::from(LUMINANCE_WEIGHTS))
}

/// How precisely points are measured.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeterSettings {
    /// Target relative accuracy: sampling stops when twice the estimated standard error is
    /// within this share of the value (0.01: 1 %).
    pub accuracy: f64,
    /// Most gather rays per point.
    pub max_gather_rays: u32,
    /// Most shadow rays per emitting polygon and point.
    pub max_shadow_rays: u32,
    /// Bounces gathered before the solution is looked up: 1 reads the solution's reflected
    /// radiosity where each gather ray lands (but shades a hit within twice its patch's size
    /// as 2 does, where the solution's interpolation cannot hold the light of a crevice or a
    /// contact); 2 shades that point itself, its direct light
    /// sampled on the emitters with a shadow ray and its indirect light from one more gather
    /// ray into the solution (the solution's discretization error then enters only after
    /// two reflections).
    pub bounces: u32,
    /// An absolute error floor, in the irradiance's unit (CIE Y): sampling also stops when
    /// twice the estimated standard error is within `accuracy` times this, so that points in
    /// deep shadow, whose relative error converges slowly and matters little, do not run to
    /// the ray limits (a lightmap's texels under furniture). 0 (the default): relative only.
    pub floor: f64,
    /// The reach a of the irradiance filter for point sets (calculation grids, lightmap
    /// texels; [`super::point_filter`]): neighbours within Ward's error estimate a share
    /// their gathers. 0 (the default): every point on its own, as probes always are.
    pub filter: f64,
}

impl Default for MeterSettings {
    fn default() -> Self {
        MeterSettings {
            accuracy: 0.01,
            max_gather_rays: 1 << 16,
            max_shadow_rays: 1 << 14,
            bounces: 2,
            floor: 0.0,
            filter: 0.0,
        }
    }
}

/// A measured point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measured {
    /// Irradiance E = direct + indirect, W/m^2 (or lux with photometric emission), per channel.
    pub irradiance: DVec3,
    /// Direct part (from the emitters).
    pub direct: DVec3,
    /// Indirect part (gathered from the solution).
    pub indirect: DVec3,
    /// Estimated standard error (1 sigma) of `irradiance`, per channel.
    pub error: DVec3,
    /// Gather rays cast.
    pub gather_rays: u32,
    /// Shadow rays cast.
    pub shadow_rays: u64,
}

/// Unoccluded irradiance factor of the convex polygon `poly` at `x` with unit normal `n`:
/// the integral of cos_x cos_y / r^2 over the part of the polygon above x's tangent plane
/// (multiply by the polygon's radiance for the irradiance). Lambert's formula on the clipped
/// polygon; `scratch` holds the clipped polygon.
pub fn polygon_factor(x: DVec3, n: DVec3, poly: &[DVec3], scratch: &mut Vec<DVec3>) -> f64 {
    clip_to_plane(poly, x, n, scratch);
    let m = scratch.len();
    if m < 3 {
        return 0.0;
    }
    let mut sum = 0.0;
    for k in 0..m {
        let a = scratch[k] - x;
        let b = scratch[(k + 1) % m] - x;
        let c = a.cross(b);
        let len = c.length();
        if len <= 0.0 {
            continue;
        }
        let theta = len.atan2(a.dot(b));
        sum += theta * n.dot(c) / len;
    }
    0.5 * sum.abs()
}

/// Running sums of one emitter's ratio estimator of its visible fraction.
#[derive(Clone, Copy, Default)]
struct Visibility {
    /// Samples drawn.
    n: u32,
    /// Sum of weights w, of w V, of w^2, of w^2 V (V is 0 or 1, so V^2 = V).
    w: f64,
    wv: f64,
    w2: f64,
    w2v: f64,
}

impl Visibility {
    fn fraction(&self) -> f64 {
        if self.w > 0.0 {
            self.wv / self.w
        } else {
            0.0
        }
    }

    /// Variance of the ratio estimate: sum (w_k (V_k - R))^2 / (sum w)^2, with the small
    /// sample correction n / (n - 1).
    fn variance(&self) -> f64 {
        if self.n < 2 || self.w <= 0.0 {
            return 0.0;
        }
        let r = self.fraction();
        // sum w^2 (V - r)^2 = sum w^2 V (1 - 2r) + r^2 sum w^2.
        let s = (self.w2v * (1.0 - 2.0 * r) + r * r * self.w2).max(0.0);
        s / (self.w * self.w) * self.n as f64 / (self.n - 1) as f64
    }
}

/// Measures the irradiance at `x` with unit normal `n` (see the module doc); `index` picks
/// the point's random stream.
pub fn measure(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    settings: &MeterSettings,
    seed: u64,
    index: usize,
) -> Measured {
    measure_footprint(view, x, n, &[], settings, seed, index)
}

/// [`measure`] with the light averaged over a `footprint` of surface points (point,
/// unit normal) instead of read at `x` alone: the shadow rays start from the footprint's
/// points (one drawn at random per ray, each weighted by its own cos / r^2, so the ratio
/// estimator's visible fraction is the footprint's, weighted by each point's unoccluded
/// light), the closed-form
/// unoccluded part stays `x`'s (the same to second order over a footprint of a texel's size),
/// and point, spot and IES luminaires are averaged over the footprint exactly (one shadow ray
/// per luminaire and point). The gather rays start from the footprint's points too (one drawn
/// at random per ray, cosine-distributed about its normal in the ray's stratum), so the
/// indirect part is the footprint's mean as well (at a contact or a crease within the texel
/// it differs from the value at `x`). A lightmap texel that straddles a shadow edge then
/// holds the share of its footprint that is lit, as a texture filter expects, not whichever
/// side its centre falls on. Empty: `x` alone, as [`measure`].
pub fn measure_footprint(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    footprint: &[(DVec3, DVec3)],
    settings: &MeterSettings,
    seed: u64,
    index: usize,
) -> Measured {
    let mut p = PointMeter::start(view, x, n, footprint, settings, seed, index);
    loop {
        let dv = p.direct_variance();
        let iv = luminance(p.gather.variance());
        let t = p.target(settings);
        if (dv + iv).sqrt() <= t {
            break;
        }
        let mut refined = false;
        // Refine the larger variance first (both when comparable).
        if dv >= 0.25 * iv {
            refined |= p.double_shadow_rays(view, settings);
        }
        if iv >= 0.25 * dv && p.gathers() && p.gather.n * 2 <= settings.max_gather_rays {
            // The next batch: as many rays as the gather's share of the target (t^2 - dv)
            // needs, predicted from its variance so far (variance of the mean ~ 1/n), 15 %
            // spare; at least a quarter and at most twice the rays so far (a side x sqrt 2
            // schedule added 2.1-3x the rays so far, overshooting the target by up to that).
            let next = batch_side(p.gather.n, iv, t * t - dv, 2.0, settings.max_gather_rays);
            p.add_gather(view, next, settings);
            refined = true;
        }
        if !refined {
            break;
        }
    }
    p.finish(p.gather.mean(), p.gather.variance())
}

/// The side of the next gather batch for a point with `have` rays whose gather variance `iv`
/// must fall within `room`: the rays that would meet it (variance of the mean ~ 1 / n), 15 %
/// spare, at least a quarter and at most `most` times the rays so far (`most` times where
/// there is no room), within the `limit`.
pub(crate) fn batch_side(have: u32, iv: f64, room: f64, most: f64, limit: u32) -> u32 {
    let n = have as f64;
    let want = if room > 0.0 {
        n * iv / room * 1.15 - n
    } else {
        most * n
    };
    let add = want
        .clamp(0.25 * n, most * n)
        .min(limit.saturating_sub(have) as f64);
    (add.sqrt().ceil() as u32).max(2)
}

/// A point being measured: its emitting polygons' visibility estimators, its gather's running
/// sums and its random stream. [`measure`] drives one to its target on its own; the point-set
/// filter ([`super::point_filter`]) measures the direct part of each point this way and
/// shares the gathers between neighbours.
pub(crate) struct PointMeter {
    /// The points (and normals) shadow rays start from in turn: x alone, or a footprint.
    footprint: Vec<(DVec3, DVec3)>,
    n: DVec3,
    /// The ray origin: x lifted off its surface.
    o: DVec3,
    rng: rand_pcg::Pcg32,
    sources: Vec<Source>,
    /// Shadow rays drawn so far per source.
    count: Vec<u32>,
    /// Exact irradiance from point, spot and IES luminaires.
    luminaires: DVec3,
    pub(crate) shadow_rays: u64,
    pub(crate) gather: Gather,
    /// Side of the first gather batch; 0 where nothing reflects.
    g_side: u32,
}

impl PointMeter {
    /// Sets up the emitters seen from `x`, casts the first shadow rays and the first gather
    /// batch (16 x 16 at 1 % accuracy, see the module doc).
    pub(crate) fn start(
        view: &SceneView,
        x: DVec3,
        n: DVec3,
        footprint: &[(DVec3, DVec3)],
        settings: &MeterSettings,
        seed: u64,
        index: usize,
    ) -> PointMeter {
        let has_reflectors = !view.reflectors.is_empty();
        // The first batch: 16 x 16 rays at the default 1 % accuracy; a looser target needs
        // fewer (rays ~ 1 / accuracy^2), down to 8 x 8, so that the variance estimate still
        // rests on 64 strata.
        let g_side = if has_reflectors {
            (16.0 * (0.01 / settings.accuracy).min(1.0))
                .ceil()
                .clamp(8.0, 16.0) as u32
        } else {
            0
        };
        let mut p = PointMeter::start_direct(view, x, n, footprint, seed, index, g_side);
        if g_side > 0 {
            p.add_gather(view, g_side, settings);
        }
        p
    }

    /// Sets up the emitters seen from `x` and casts the first shadow rays (from the points of
    /// `footprint` in turn where it is not empty, see [`measure_footprint`]); `g_side` is the
    /// side of the first gather batch the caller will cast (0: none).
    pub(crate) fn start_direct(
        view: &SceneView,
        x: DVec3,
        n: DVec3,
        footprint: &[(DVec3, DVec3)],
        seed: u64,
        index: usize,
        g_side: u32,
    ) -> PointMeter {
        let mut rng = sample::rng(seed, index, 0, stream::METER);
        let o = x + n * view.epsilon();
        let mesh = view.mesh;
        // Direct: closed-form unoccluded values per emitting patch, visibility per emitting
        // polygon (a panel split into many patches shares one ratio estimator, its shadow rays
        // dealt to the patches by their unoccluded share).
        let mut scratch = Vec::with_capacity(8);
        let mut sources: Vec<Source> = Vec::new();
        let mut source_of: rustc_hash::FxHashMap<u32, usize> = Default::default();
        for &e in &view.emitters {
            let p = &mesh.patches[e as usize];
            // One-sided emitters: nothing reaches a point behind the patch's plane.
            if (x - p.centroid).dot(p.normal) <= 0.0 {
                continue;
            }
            let corners = p.corner_positions(mesh);
            let f = polygon_factor(x, n, &corners[..p.n as usize], &mut scratch);
            let e0 = p.emission * f;
            if f > 0.0 && luminance(e0) > 0.0 {
                let k = *source_of.entry(p.polygon).or_insert_with(|| {
                    sources.push(Source::default());
                    sources.len() - 1
                });
                let src = &mut sources[k];
                src.e0 += e0;
                src.patches.push(e);
                src.cdf
                    .push(src.cdf.last().copied().unwrap_or(0.0) + luminance(e0));
            }
        }
        let total_unoccluded: f64 = sources.iter().map(|s| luminance(s.e0)).sum();
        let mut shadow_rays = 0u64;
        // Start: 16 rays for sources that matter (more than 1 % of the unoccluded total), 4
        // for the rest.
        let count: Vec<u32> = sources
            .iter()
            .map(|s| {
                if luminance(s.e0) > 0.01 * total_unoccluded {
                    16
                } else {
                    4
                }
            })
            .collect();
        let own = [(x, n)];
        let from: &[(DVec3, DVec3)] = if footprint.is_empty() {
            &own
        } else {
            footprint
        };
        for (k, src) in sources.iter_mut().enumerate() {
            shadow_rays += src.shoot(view, from, count[k], &mut rng);
        }
        // Point, spot and IES luminaires: exact (one shadow ray each and footprint point, no
        // variance).
        let luminaires = if view.has_luminaires() {
            shadow_rays += (view.luminaire_count() * from.len()) as u64;
            from.iter()
                .map(|&(y, m)| view.luminaire_irradiance(y, m))
                .sum::<DVec3>()
                / from.len() as f64
        } else {
            DVec3::ZERO
        };
        PointMeter {
            footprint: from.to_vec(),
            n,
            o,
            rng,
            sources,
            count,
            luminaires,
            shadow_rays,
            gather: Gather::default(),
            g_side,
        }
    }

    /// Whether most of the point's gather rays met back faces: it lies inside an object.
    pub(crate) fn enclosed(&self) -> bool {
        enclosed(self.gather.back, self.gather.n)
    }

    /// Whether this point gathers indirect light at all.
    pub(crate) fn gathers(&self) -> bool {
        self.g_side > 0
    }

    /// The direct irradiance estimated so far.
    pub(crate) fn direct(&self) -> DVec3 {
        self.luminaires
            + self
                .sources
                .iter()
                .map(|s| s.e0 * s.vis.fraction())
                .sum::<DVec3>()
    }

    fn direct_variance_rgb(&self) -> DVec3 {
        self.sources
            .iter()
            .map(|s| s.e0 * s.e0 * s.vis_variance())
            .sum::<DVec3>()
    }

    /// The CIE Y variance of the direct estimate.
    pub(crate) fn direct_variance(&self) -> f64 {
        luminance(self.direct_variance_rgb())
    }

    /// The standard error the stopping test allows for the point's current total (half the
    /// accuracy, of the value or of the floor: 2 sigma within the accuracy).
    pub(crate) fn target(&self, settings: &MeterSettings) -> f64 {
        self.target_for(settings, self.gather.mean())
    }

    /// [`PointMeter::target`] with `indirect` standing in for the point's own gather.
    pub(crate) fn target_for(&self, settings: &MeterSettings, indirect: DVec3) -> f64 {
        0.5 * settings.accuracy * luminance(self.direct() + indirect).max(settings.floor)
    }

    /// Doubles the shadow rays of every source whose visibility still varies (within the
    /// ray limit); returns whether any were cast.
    pub(crate) fn double_shadow_rays(
        &mut self,
        view: &SceneView,
        settings: &MeterSettings,
    ) -> bool {
        let mut refined = false;
        for (k, src) in self.sources.iter_mut().enumerate() {
            if src.vis_variance() > 0.0 && self.count[k] * 2 <= settings.max_shadow_rays {
                self.shadow_rays += src.shoot(view, &self.footprint, self.count[k], &mut self.rng);
                self.count[k] *= 2;
                refined = true;
            }
        }
        refined
    }

    /// Casts a `side` x `side` batch of gather rays.
    pub(crate) fn add_gather(&mut self, view: &SceneView, side: u32, settings: &MeterSettings) {
        if self.footprint.len() > 1 {
            self.gather
                .add_over(view, &self.footprint, side, settings.bounces, &mut self.rng);
        } else {
            self.gather.add(
                view,
                (self.o, self.n),
                side,
                settings.bounces,
                &mut self.rng,
            );
        }
    }

    /// The measured value, with `indirect` (and its variance of the mean, per channel) as the
    /// indirect part.
    pub(crate) fn finish(&self, indirect: DVec3, indirect_var: DVec3) -> Measured {
        let direct = self.direct();
        let var = self.direct_variance_rgb() + indirect_var;
        Measured {
            irradiance: direct + indirect,
            direct,
            indirect,
            error: DVec3::new(var.x.sqrt(), var.y.sqrt(), var.z.sqrt()),
            gather_rays: self.gather.n,
            shadow_rays: self.shadow_rays,
        }
    }
}

/// One emitting polygon as seen from the measured point: its patches' unoccluded
/// irradiance and the ratio estimator of its visible fraction.
#[derive(Default)]
struct Source {
    /// Unoccluded irradiance (sum over its patches).
    e0: DVec3,
    /// Its patches above the horizon, and the cumulative CIE Y of their unoccluded share.
    patches: Vec<u32>,
    cdf: Vec<f64>,
    vis: Visibility,
}

/// Shadow rays to one emitting polygon after which rays that all agree (the polygon wholly
/// visible, or wholly hidden) are believed.
const TRUSTED_UNANIMITY: u32 = 256;

impl Source {
    /// The variance of the visible fraction for the error estimate and the stopping test:
    /// the ratio estimator's; but where every ray so far agreed and fewer than
    /// [`TRUSTED_UNANIMITY`] were cast, (1/n)^2, because n stratified rays that all agree
    /// still leave unseen any part of the polygon smaller than a stratum: the floor of a 3 cm
    /// slot under a ceiling panel sees 9 % of it through the slot, which 16 rays that all
    /// met the slot's walls called hidden (direct light 0, a path tracer's 3.5 W/m^2 read as
    /// 0.4). So agreement is tested with more rays while the light a stratum could hide,
    /// e0 / n, is above the point's error budget.
    fn vis_variance(&self) -> f64 {
        let v = self.vis.variance();
        if v > 0.0 || self.vis.n == 0 || self.vis.n >= TRUSTED_UNANIMITY {
            v
        } else {
            (1.0 / self.vis.n as f64).powi(2)
        }
    }

    /// Casts `m` shadow rays from the points `from` (point, normal) in turn: patches chosen
    /// by their unoccluded share (stratified), a uniform point in each; returns the rays cast.
    fn shoot(
        &mut self,
        view: &SceneView,
        from: &[(DVec3, DVec3)],
        m: u32,
        rng: &mut impl Rng,
    ) -> u64 {
        let mesh = view.mesh;
        let eps = view.epsilon();
        let total = self.cdf.last().copied().unwrap_or(0.0);
        if total <= 0.0 {
            return 0;
        }
        let mut rays = 0;
        for s in 0..m {
            let u = stratum(s as usize, m as usize, rng) * total;
            let k = sample::cdf_pick(&self.cdf, u);
            let prob = sample::cdf_step(&self.cdf, k) / total;
            let p = &mesh.patches[self.patches[k] as usize];
            let all = p.corner_positions(mesh);
            let corners = &all[..p.n as usize];
            let (a, b): (f64, f64) = (rng.gen(), rng.gen());
            let y = square_to_patch(corners, a, b);
            // Area per unit of the parameter square at (a, b): the bilinear map's Jacobian on
            // a quad; a triangle's map is area-uniform.
            let jac = if corners.len() == 4 {
                let da = (corners[1] - corners[0]) * (1.0 - b) + (corners[2] - corners[3]) * b;
                let db = (corners[3] - corners[0]) * (1.0 - a) + (corners[2] - corners[1]) * a;
                da.cross(db).length()
            } else {
                p.area
            };
            // A footprint point drawn at random for every ray (dealt in turn, they would line
            // up with the patch strata: each point would only ever see its share of them).
            let (x, n) = if from.len() > 1 {
                from[rng.gen_range(0..from.len())]
            } else {
                from[0]
            };
            let o = x + n * eps;
            self.vis.n += 1;
            let d = y - x;
            let r2 = d.length_squared();
            if r2 <= 0.0 || prob <= 0.0 {
                continue;
            }
            let dir = d / r2.sqrt();
            let (cx, cy) = (n.dot(dir), -p.normal.dot(dir));
            if cx <= 0.0 || cy <= 0.0 {
                continue;
            }
            // cos cos / r^2 over the sample's density (prob / jac per unit area).
            let w = cx * cy / r2 * jac / prob;
            rays += 1;
            let v = &mut self.vis;
            v.w += w;
            v.w2 += w * w;
            if view.visible(o, y + p.normal * eps) {
                v.wv += w;
                v.w2v += w * w;
            }
        }
        rays
    }
}

/// Whether a ray's hit `h` lies within twice its patch's size (2 sqrt(area)) of the ray's
/// origin: too close for the solution's interpolation over that patch to hold the light
/// there (a crevice, a contact), so the meter shades the hit instead of reading it.
fn too_close_to_read(view: &SceneView, h: &SurfaceHit) -> bool {
    h.t * h.t < 4.0 * view.mesh.patches[h.patch as usize].area
}

/// Further bounces [`reflected`] traces, at most, where the solution is read too close.
const MAX_NEAR_BOUNCES: u32 = 16;

/// The reflected radiosity B_reflected = rho (E_direct + E_indirect) at the front hit `h` of
/// the ray `o + t d`: the direct part from one light sample and
/// the emission the next cosine ray may hit, combined by the balance heuristic (Veach &
/// Guibas 1995: light sampling alone has unbounded variance where an emitter meets the hit's
/// surface, 1/r^2 at a shared edge); the indirect part from that ray's lookup of the
/// solution (pi L = B_reflected there), except where that ray lands within twice its
/// patch's size (2 sqrt(area)): the solution's value there is an interpolation over the
/// patch, which cannot hold the light of a crevice or a contact seen from that close (at the
/// foot of Sibenik's columns it read 5x the light a path tracer finds; in a 2 cm gap behind
/// a box, 1.4-2.2x, and 1.04-1.07x with the bound at one patch size), so the hit is shaded
/// the same way one bounce further, up to [`MAX_NEAR_BOUNCES`] (a path that stays in a gap
/// meets a near wall at every bounce; reflectance decides how little the last lookup adds).
fn reflected(
    view: &SceneView,
    o: DVec3,
    d: DVec3,
    h: &SurfaceHit,
    depth: u32,
    rng: &mut impl Rng,
) -> DVec3 {
    let (y, ny) = (o + d * h.t, view.mesh.patches[h.patch as usize].normal);
    let mut direct = mis_light_sample(view, y, ny, &LightChoice::Power, None, (1.0, 1.0), rng);
    if view.has_luminaires() {
        direct += view.luminaire_irradiance(y, ny);
    }
    let d2 = cosine_dir(ny, rng.gen(), rng.gen());
    let o2 = y + ny * view.epsilon();
    let second = match view.hit(o2, d2, 0.0, f64::INFINITY) {
        Some(h2) if h2.front => {
            let pe = &view.mesh.patches[h2.patch as usize];
            let mut e = if depth < MAX_NEAR_BOUNCES && too_close_to_read(view, &h2) {
                reflected(view, o2, d2, &h2, depth + 1, rng)
            } else {
                view.smooth_reflected(&h2)
            };
            if pe.emission.max_element() > 0.0 {
                let p_cos = ny.dot(d2) / std::f64::consts::PI;
                let cos_e = -pe.normal.dot(d2);
                let p_light = light_pdf(
                    view,
                    &LightChoice::Power,
                    None,
                    h2.patch,
                    h2.t * h2.t,
                    cos_e,
                );
                e += pe.emission * std::f64::consts::PI * (p_cos / (p_cos + p_light));
            }
            e
        }
        _ => DVec3::ZERO,
    };
    view.albedo(h) * (direct + second)
}

/// Solid-angle density of [`mis_light_sample`] choosing emitting patch `patch` at a point
/// `r2` away seen at `cos_e` from its normal, under `choice` or `guide`'s mixture with it
/// (0 for a patch that is not an emitter).
pub(crate) fn light_pdf(
    view: &SceneView,
    choice: &LightChoice,
    guide: Option<super::guide::Guide>,
    patch: u32,
    r2: f64,
    cos_e: f64,
) -> f64 {
    let Ok(k) = view.emitters.binary_search(&patch) else {
        return 0.0;
    };
    if cos_e <= 0.0 {
        return 0.0;
    }
    let prob = super::guide::emitter_prob(view, choice, guide, k);
    prob / view.mesh.patches[patch as usize].area * r2 / cos_e
}

/// One light sample of the direct irradiance at `x` (normal `n`), an emitting patch picked
/// under `choice` (the meter's bounces: by power; with a `guide`, under its mixture with
/// the guide's learned distribution) and a uniform point on it, weighted by the balance heuristic against cosine
/// sampling of the same direction; `(nl, nc)` are the two strategies' sample counts (the
/// meter's second bounce takes one of each, the solver's gathers several).
pub(crate) fn mis_light_sample(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    choice: &LightChoice,
    guide: Option<super::guide::Guide>,
    (nl, nc): (f64, f64),
    rng: &mut impl Rng,
) -> DVec3 {
    if view.emitters.is_empty() {
        return DVec3::ZERO;
    }
    let (k, prob) = super::guide::pick_emitter(view, choice, guide, rng.gen());
    let e = view.emitters[k];
    let pe = &view.mesh.patches[e as usize];
    let corners = pe.corner_positions(view.mesh);
    let y = crate::sample::point_in_polygon(&corners[..pe.n as usize], rng.gen(), rng.gen());
    let w = y - x;
    let r2 = w.length_squared();
    if r2 <= 0.0 || prob <= 0.0 {
        return DVec3::ZERO;
    }
    let dir = w / r2.sqrt();
    let (cos_x, cos_y) = (n.dot(dir), -pe.normal.dot(dir));
    if cos_x <= 0.0 || cos_y <= 0.0 {
        return DVec3::ZERO;
    }
    let eps = view.epsilon();
    if !view.visible(x + n * eps, y + pe.normal * eps) {
        return DVec3::ZERO;
    }
    let p_light = prob / pe.area * r2 / cos_y;
    let p_cos = cos_x / std::f64::consts::PI;
    pe.emission
        * (cos_x * cos_y / r2 * pe.area / prob)
        * (nl * p_light / (nl * p_light + nc * p_cos))
}

/// Whether a point whose `rays` gather rays met `back` back faces lies inside an object
/// (most of them did): the rule the meter, the point filter and the corrections' gather share.
pub(crate) fn enclosed(back: u32, rays: u32) -> bool {
    2 * back > rays
}

/// Running sums of the cosine gather.
#[derive(Default)]
pub(crate) struct Gather {
    pub(crate) n: u32,
    sum: DVec3,
    sum2: DVec3,
    /// Sum of 1 / t over the rays' first hits (misses add nothing): the harmonic mean
    /// distance is n over it (Ward, Rubinstein & Clear 1988).
    inv_t: f64,
    /// Rays whose first hit is a back face (a point inside an object sees only those).
    pub(crate) back: u32,
}

impl Gather {
    /// [`Gather::add`] over a footprint: each of the `side` x `side` rays starts from a point
    /// of `from` (point, normal) drawn at random, cosine-distributed about that point's
    /// normal in its own stratum, so the mean is the footprint's mean indirect irradiance.
    fn add_over(
        &mut self,
        view: &SceneView,
        from: &[(DVec3, DVec3)],
        side: u32,
        bounces: u32,
        rng: &mut impl Rng,
    ) {
        let eps = view.epsilon();
        for j in 0..side {
            for i in 0..side {
                let (x, n) = from[rng.gen_range(0..from.len())];
                self.add_ray(view, (x + n * eps, n), (i, j, side), bounces, rng);
            }
        }
    }

    /// Adds a jittered `side` x `side` grid of cosine-distributed rays from `o` around `n`.
    fn add(
        &mut self,
        view: &SceneView,
        (o, n): (DVec3, DVec3),
        side: u32,
        bounces: u32,
        rng: &mut impl Rng,
    ) {
        for j in 0..side {
            for i in 0..side {
                self.add_ray(view, (o, n), (i, j, side), bounces, rng);
            }
        }
    }

    /// One gather ray from `o` about `n` in stratum (i, j) of a `side` x `side` grid.
    fn add_ray(
        &mut self,
        view: &SceneView,
        (o, n): (DVec3, DVec3),
        (i, j, side): (u32, u32, u32),
        bounces: u32,
        rng: &mut impl Rng,
    ) {
        let a = stratum(i as usize, side as usize, rng);
        let b = stratum(j as usize, side as usize, rng);
        let d = cosine_dir(n, a, b);
        let hit = view.hit(o, d, 0.0, f64::INFINITY);
        if let Some(h) = &hit {
            self.inv_t += 1.0 / h.t.max(1e-12);
            self.back += u32::from(!h.front);
        }
        let v = match hit {
            Some(h) if h.front && bounces >= 2 => reflected(view, o, d, &h, 0, rng),
            // One bounce reads the solution where the ray lands, except where that
            // lies within twice its patch's size: there, as in [`reflected`], the
            // interpolation cannot hold a crevice's or a contact's light (in Sibenik's
            // lightmap, 88 % RMS from the path tracer when read; 4 % shaded).
            Some(h) if h.front && too_close_to_read(view, &h) => reflected(view, o, d, &h, 0, rng),
            Some(h) if h.front => view.smooth_reflected(&h),
            _ => DVec3::ZERO,
        };
        self.sum += v;
        self.sum2 += v * v;
        self.n += 1;
    }

    pub(crate) fn mean(&self) -> DVec3 {
        if self.n > 0 {
            self.sum / self.n as f64
        } else {
            DVec3::ZERO
        }
    }

    /// The harmonic mean distance of the surfaces the rays hit (infinite where none did).
    pub(crate) fn harmonic_distance(&self) -> f64 {
        if self.inv_t > 0.0 {
            self.n as f64 / self.inv_t
        } else {
            f64::INFINITY
        }
    }

    /// Variance of the mean (the sample variance over n; conservative for strata).
    pub(crate) fn variance(&self) -> DVec3 {
        if self.n < 2 {
            return DVec3::ZERO;
        }
        let n = self.n as f64;
        let m = self.sum / n;
        (self.sum2 / n - m * m).max(DVec3::ZERO) / (n - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The point form factor of a rectangle a x b parallel to the receiver at height c, the
    /// point under one corner (Howell's catalogue, B-3): F = 1/(2 pi) [A/sqrt(1+A^2)
    /// atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))], A = a/c, B = b/c.
    fn howell_b3(a: f64, b: f64, c: f64) -> f64 {
        let (a, b) = (a / c, b / c);
        let (sa, sb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        (a / sa * (b / sa).atan() + b / sb * (a / sb).atan()) / (2.0 * PI)
    }

    #[test]
    fn the_polygon_formula_is_howells_b3() {
        let mut s = Vec::new();
        for (a, b, c) in [(2.0, 1.0, 3.0), (0.5, 4.0, 0.2), (1.0, 1.0, 1.0)] {
            // Rectangle at height c over the corner at the origin, facing down (either
            // winding gives the same value).
            let rect = [
                DVec3::new(0.0, 0.0, c),
                DVec3::new(a, 0.0, c),
                DVec3::new(a, b, c),
                DVec3::new(0.0, b, c),
            ];
            let f = polygon_factor(DVec3::ZERO, DVec3::Z, &rect, &mut s) / PI;
            let want = howell_b3(a, b, c);
            assert!((f / want - 1.0).abs() < 1e-12, "{a} {b} {c}: {f} vs {want}");
        }
    }

    #[test]
    fn a_polygon_below_the_horizon_is_clipped() {
        let mut s = Vec::new();
        // A vertical unit square standing on the receiver's plane, half of it pushed below:
        // only the upper half counts, as the upper half alone would.
        let half = [
            DVec3::new(-0.5, 1.0, 0.0),
            DVec3::new(0.5, 1.0, 0.0),
            DVec3::new(0.5, 1.0, 0.5),
            DVec3::new(-0.5, 1.0, 0.5),
        ];
        let whole = [
            DVec3::new(-0.5, 1.0, -0.5),
            DVec3::new(0.5, 1.0, -0.5),
            DVec3::new(0.5, 1.0, 0.5),
            DVec3::new(-0.5, 1.0, 0.5),
        ];
        let a = polygon_factor(DVec3::ZERO, DVec3::Z, &half, &mut s);
        let b = polygon_factor(DVec3::ZERO, DVec3::Z, &whole, &mut s);
        assert!(a > 0.0 && (a - b).abs() < 1e-15, "{a} {b}");
    }

    #[test]
    fn the_ratio_estimators_variance_vanishes_when_all_agree() {
        let mut v = Visibility::default();
        for w in [1.0, 2.0, 0.5] {
            v.n += 1;
            v.w += w;
            v.w2 += w * w;
            v.wv += w;
            v.w2v += w * w;
        }
        assert_eq!(v.fraction(), 1.0);
        assert!(v.variance().abs() < 1e-15);
        // Half hidden by weight: R = 1/2, variance sum w^2 (V - R)^2 / W^2 * n/(n-1).
        let mut h = Visibility::default();
        for (w, vis) in [(1.0, true), (1.0, false)] {
            h.n += 1;
            h.w += w;
            h.w2 += w * w;
            if vis {
                h.wv += w;
                h.w2v += w * w;
            }
        }
        assert!((h.fraction() - 0.5).abs() < 1e-15);
        assert!((h.variance() - 0.5 / 4.0 * 2.0).abs() < 1e-15);
    }
}
