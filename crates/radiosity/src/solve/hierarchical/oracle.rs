//! The hierarchical solver's error oracle: form-factor estimates of a link and the decision
//! to keep, drop or refine it.
//!
//! Role: `Oracle::decide` is a pure function of a node pair (receiver r, source s), the
//! source's current radiosity and its range over the source's leaves, the power bound eps
//! at the receiver (`refine::Limits::eps_at`), and the seed; it runs in
//! parallel over a refinement level. The tests, in order: a node's link to itself (split a
//! cluster, drop an element), one end behind the other's plane (drop), the BF error bound
//! `A_r (B_s (F_max - F_min) + F_max dB_s) > eps` (split the end it blames, or drop an element
//! pair whose 4 + 16 shadow rays are all blocked), the visibility-variance term (shadow rays
//! that disagree: split the larger end; weighted up for an emitting source), the contact
//! term (one element straddles the other's plane), and finally a link with the estimated
//! factor.
//!
//! Estimates: element to element, the unoccluded point-to-polygon factor (Baum et al. 1989)
//! at the receiver's centroid and near its corners gives F_min and F_max, and the link factor
//! is that kernel at 2 x 2 receiver points times a visibility weighted by cos cos / r^2 over
//! four stratified points of the source's front part; with a cluster at either end, F_max is
//! the boxes' closest-distance bound and the factor a 4-sample Monte Carlo estimate with the
//! disk form per sample. The generators are `sample::rng` on the streams `LINK_FACTOR`,
//! `LINK_HIDDEN` and `CLUSTER_FACTOR` of `sample::stream`.
//!
//! Shadow rays: each estimate's segments (the factor's up to 16, a 4 x 4 grid's 16, a
//! cluster factor's 4) are generated first, in the order one ray after another drew its
//! points, and cast as one batch (`Bvh::occluded_batch`: on hierarchies bigger than the
//! cache, several rays in flight, their cache misses overlapping); the answers are the same as
//! one ray at a time, and the sums are taken in the same order, so every decision and factor
//! is too. The grids' early stops are applied to the batch's answers in order; the rays after
//! a stop are cast all the same (a stop is rare: 16 hidden or 16 seen rays is the usual end)
//! and counted.
//!
//! Inputs: the tree, the occluder BVH, the scene scale, the seed, eps and the smallest element
//! area. Outputs: a `Decision` and the shadow rays it cast.
//!
//! Invariants: a decision reads the tree and the source's B, never writes, and seeds its
//! generators from the pair alone, so the parallel level gives the same decisions for any
//! thread count; a kept link's factor is at most 1.
//!
//! References: Hanrahan, Salzman & Aupperle 1991 (BF refinement); Baum, Rushmeier & Winget
//! 1989 (the point-to-polygon kernel); Smits, Arvo & Greenberg 1994 (links with clusters).

use super::tree::{Element, Tree, CLUSTER};
use crate::accel::{Bvh, Segment};
use crate::formfactor::analytic::point_to_polygon;
use crate::geom::clip_to_plane;
use crate::sample::{self, point_in_polygon, stratum, stream};
use glam::DVec3;
use std::f64::consts::PI;

/// How much more a shadow boundary of direct light counts than the visibility bound says
/// (its receiver is refined down to a quarter of the error an indirect link may keep there).
/// An emitter's shadow is the sharpest edge of the solution, and a leaf that it crosses
/// shows its mean on both sides of it: wherever a view sees more of one side (a street seen
/// from the sun's side of the buildings, the shadowed part behind them hidden), the picture
/// is wrong by a share of the whole contrast, which no later bounce softens. Measured on the
/// suite's city block (sun and sky, `docs/comparison.md`): at weight 1, 4, 16 the flat
/// display's image mean -3.4, -0.6, -0.4 % against the path tracer, for 15,201, 17,178,
/// 20,022 leaves; applied to every link instead of direct light only, 4 gave -1.2 % for
/// 20,568.
const DIRECT_SHADOW_WEIGHT: f64 = 4.0;

/// A placeholder in the oracle's fixed-size segment arrays (never cast).
const EMPTY_SEGMENT: Segment = Segment {
    o: glam::Vec3::ZERO,
    d: glam::Vec3::ZERO,
    t_min: 0.0,
    t_max: 0.0,
};

/// What refinement decided for a pair.
#[derive(Clone, Copy)]
pub(super) enum Decision {
    /// Nothing flows (hidden, behind, or the element's link to itself).
    Drop,
    /// Link with this form factor.
    Link(f32),
    /// Split the receiver and decide its children with the source; the error that asked for
    /// it, as a multiple of eps (what the memory budget's coarsening reads).
    SplitRecv(f32),
    /// Split the source; the error as a multiple of eps.
    SplitSrc(f32),
    /// A cluster's link to itself: all pairs of its children.
    SplitSelf,
}

/// The oracle over one tree: form-factor estimates and refinement decisions.
pub(super) struct Oracle<'a> {
    pub(super) tree: &'a Tree,
    pub(super) bvh: &'a Bvh,
    pub(super) scale: f64,
    pub(super) seed: u64,
    pub(super) min_area: f64,
}

impl Oracle<'_> {
    fn splittable(&self, node: u32) -> bool {
        self.tree.splittable(node, self.min_area)
    }

    /// Size used to choose which end of a link to split.
    fn size(&self, node: u32) -> f64 {
        if node & CLUSTER != 0 {
            let (lo, hi) = self.tree.bounds(node);
            let r = 0.5 * (hi - lo).length();
            self.tree.area(node).min(4.0 * r * r)
        } else {
            self.tree.elements[node as usize].area
        }
    }

    /// The shadow segment from x to y, both lifted off their surfaces (normals nx, ny) by
    /// 1e-5 of the scene's size, its ends trimmed by 1e-4 of its length.
    fn segment(&self, x: DVec3, nx: DVec3, y: DVec3, ny: DVec3) -> Segment {
        let delta = 1e-5 * self.scale;
        let o = x + nx * delta;
        let t = y + ny * delta;
        Segment {
            o: o.as_vec3(),
            d: (t - o).as_vec3(),
            t_min: 1e-4,
            t_max: 1.0 - 1e-4,
        }
    }

    /// Whether each of `segments` is unblocked, into `seen`: one batch
    /// ([`Bvh::occluded_batch`]: the rays' cache misses overlap).
    fn visible_batch(&self, segments: &[Segment], seen: &mut [bool]) {
        self.bvh.occluded_batch(segments, seen);
        for v in seen.iter_mut() {
            *v = !*v;
        }
    }

    /// Range of the unoccluded point-to-polygon factor over r's centroid and four points
    /// near its corners: how much the factor varies across the receiver, which a link that
    /// pushes one value to all of r's descendants gets wrong (a factor from the centroid alone
    /// also misses a source next to one edge of a large receiver).
    fn ee_range(&self, r: &Element, s: &Element, clip: &mut Vec<DVec3>) -> (f64, f64) {
        clip_to_plane(&s.p[..s.n as usize], r.centroid, r.normal, clip);
        if clip.len() < 3 {
            return (0.0, 0.0);
        }
        let f = point_to_polygon(r.centroid, r.normal, clip);
        let (mut lo, mut hi) = (f, f);
        for k in 0..r.n as usize {
            let x = r.p[k] + (r.centroid - r.p[k]) * 0.1;
            let f = point_to_polygon(x, r.normal, clip);
            lo = lo.min(f);
            hi = hi.max(f);
        }
        (lo, hi)
    }

    /// Element-to-element link factor with visibility: 2 x 2 receiver points, one ray each.
    /// Returns (F, rays, all rays agreed).
    fn ee_factor(&self, ri: u32, si: u32, clip: &mut Vec<DVec3>) -> (f64, u32, bool) {
        let (r, s) = (
            &self.tree.elements[ri as usize],
            &self.tree.elements[si as usize],
        );
        clip_to_plane(&s.p[..s.n as usize], r.centroid, r.normal, clip);
        if clip.len() < 3 {
            return (0.0, 0, true);
        }
        let mut rng = sample::rng(self.seed, ri as usize, si as usize, stream::LINK_FACTOR);
        // All 16 segments first (the points in the generator's order), cast as one batch,
        // then the sums in the order one ray after another took them.
        let mut fxs = [0.0f64; 4];
        let mut segments = [EMPTY_SEGMENT; 16];
        let mut of = [(0usize, 0.0f64); 16];
        let mut n = 0;
        for (k, fk) in fxs.iter_mut().enumerate() {
            let (a, b) = (0.25 + 0.5 * (k % 2) as f64, 0.25 + 0.5 * (k / 2) as f64);
            let x = self.tree.element_point(r, a, b);
            let fx = point_to_polygon(x, r.normal, clip);
            *fk = fx;
            if fx <= 0.0 {
                continue;
            }
            // Visibility of s from x: four stratified points on the part of s in front of r
            // (points behind r's plane cannot be seen and would count as blocked), weighted
            // by the kernel cos cos / r^2, so that a near visible part and a far hidden part
            // of a large source count as much as they contribute to F.
            for j in 0..4 {
                let (u, v) = (stratum(j % 2, 2, &mut rng), stratum(j / 2, 2, &mut rng));
                let y = point_in_polygon(clip, u, v);
                let d = y - x;
                let r2 = d.length_squared().max(1e-30);
                let w = (r.normal.dot(d) * -s.normal.dot(d)).max(0.0) / (r2 * r2);
                if w <= 0.0 {
                    continue;
                }
                segments[n] = self.segment(x, r.normal, y, s.normal);
                of[n] = (k, w);
                n += 1;
            }
        }
        let mut vis = [false; 16];
        self.visible_batch(&segments[..n], &mut vis[..n]);
        let (mut f, mut seen, mut blocked) = (0.0, 0, 0);
        let mut i = 0;
        for (k, &fx) in fxs.iter().enumerate() {
            let (mut w_all, mut w_seen) = (0.0, 0.0);
            while i < n && of[i].0 == k {
                let w = of[i].1;
                w_all += w;
                if vis[i] {
                    w_seen += w;
                    seen += 1;
                } else {
                    blocked += 1;
                }
                i += 1;
            }
            if w_all > 0.0 {
                f += 0.25 * fx * (w_seen / w_all);
            }
        }
        (f, n as u32, seen == 0 || blocked == 0)
    }

    /// Shadow rays from a 4 x 4 grid of r's points to stratified points of s, in grid order,
    /// until `stop(seen, blocked)`: (rays, seen, blocked). `clip` is s clipped to r's plane,
    /// as `ee_factor` left it; `rng` draws the points on s; `front` also skips points not in
    /// front of r's plane.
    fn grid_16(
        &self,
        (ri, si): (u32, u32),
        clip: &[DVec3],
        rng: &mut rand_pcg::Pcg32,
        front: bool,
        stop: impl Fn(u32, u32) -> bool,
    ) -> (u32, u32, u32) {
        let (r, s) = (
            &self.tree.elements[ri as usize],
            &self.tree.elements[si as usize],
        );
        // All segments first (the generator's numbers in grid order, as one ray after
        // another drew them), cast as one batch: the stop usually comes late or not at all
        // (16 hidden rays, or 16 seen), so the rays it would have saved are few.
        let mut segments = [EMPTY_SEGMENT; 16];
        let mut n = 0;
        for k in 0..16 {
            let (a, b) = ((k % 4) as f64 * 0.25 + 0.125, (k / 4) as f64 * 0.25 + 0.125);
            let x = self.tree.element_point(r, a, b);
            let (u, v) = (stratum(k % 4, 4, rng), stratum(k / 4, 4, rng));
            let y = point_in_polygon(clip, u, v);
            if (x - y).dot(s.normal) <= 0.0 || (front && (y - x).dot(r.normal) <= 0.0) {
                continue;
            }
            segments[n] = self.segment(x, r.normal, y, s.normal);
            n += 1;
        }
        let mut vis = [false; 16];
        self.visible_batch(&segments[..n], &mut vis[..n]);
        let (mut seen, mut blocked) = (0, 0);
        for &v in &vis[..n] {
            if v {
                seen += 1;
            } else {
                blocked += 1;
            }
            if stop(seen, blocked) {
                break;
            }
        }
        (n as u32, seen, blocked)
    }

    /// Whether 16 rays from a 4 x 4 grid of r's points to stratified points of s are all
    /// blocked: (rays, all blocked).
    /// `clip` is s clipped to r's plane, as `ee_factor` left it.
    fn hidden_16(&self, ri: u32, si: u32, clip: &[DVec3]) -> (u32, bool) {
        if clip.len() < 3 {
            return (0, true);
        }
        let mut rng = sample::rng(self.seed, si as usize, ri as usize, stream::LINK_HIDDEN);
        let (rays, seen, _) = self.grid_16((ri, si), clip, &mut rng, false, |seen, _| seen > 0);
        (rays, seen == 0)
    }

    /// Whether 16 rays from a 4 x 4 grid of r's points to stratified points of s disagree
    /// (some blocked, some not): a shadow boundary that the factor's 2 x 2 rays missed.
    /// Returns (rays, mixed). `clip` is s clipped to r's plane, as `ee_factor` left it.
    fn mixed_16(&self, ri: u32, si: u32, clip: &[DVec3]) -> (u32, bool) {
        if clip.len() < 3 {
            return (0, false);
        }
        let mut rng = sample::rng(self.seed, ri as usize, si as usize, stream::LINK_EDGE);
        let (rays, seen, blocked) =
            self.grid_16((ri, si), clip, &mut rng, true, |seen, blocked| {
                seen > 0 && blocked > 0
            });
        (rays, seen > 0 && blocked > 0)
    }

    /// Monte Carlo link factor with a cluster at either end: (F, rays, all rays agreed).
    fn mc_factor(&self, r: u32, s: u32) -> (f64, u32, bool) {
        let mut rng = sample::rng(self.seed, r as usize, s as usize, stream::CLUSTER_FACTOR);
        let a_s = self.tree.area(s);
        const K: usize = 4;
        // All draws first, r's and s's alternating (the generator's numbers in the order one
        // draw after another takes them), so that their elements' cache misses overlap.
        let t = self.tree;
        let draws = t.draws::<{ 2 * K }>(
            std::array::from_fn(|j| if j % 2 == 0 { r } else { s }),
            &mut rng,
        );
        // The segments first, cast as one batch, then the sum in sample order.
        let mut segments = [EMPTY_SEGMENT; K];
        let mut term = [0.0f64; K];
        let mut n = 0;
        for k in 0..K {
            let (x, nx) = t.draw_point(draws[2 * k]);
            let (y, ny) = t.draw_point(draws[2 * k + 1]);
            let d = y - x;
            let r2 = d.length_squared();
            if r2 <= 0.0 {
                continue;
            }
            let dn = d / r2.sqrt();
            let (cx, cy) = (nx.dot(dn), -ny.dot(dn));
            if cx <= 0.0 || cy <= 0.0 {
                continue;
            }
            // Each sample stands for a_s / K of the source: the disk form of that share
            // keeps a close pair bounded (F <= 1) instead of 1 / r^2.
            let share = a_s / K as f64;
            term[n] = K as f64 * share * cx * cy / (PI * r2 + share);
            segments[n] = self.segment(x, nx, y, ny);
            n += 1;
        }
        let mut vis = [false; K];
        self.visible_batch(&segments[..n], &mut vis[..n]);
        let (mut f, mut seen, mut blocked) = (0.0, 0, 0);
        for (&v, &w) in vis[..n].iter().zip(&term[..n]) {
            if v {
                f += w;
                seen += 1;
            } else {
                blocked += 1;
            }
        }
        ((f / K as f64).min(1.0), n as u32, seen == 0 || blocked == 0)
    }

    /// Upper bound of F for a link with a cluster: source area over pi d^2 at the closest
    /// distance of the bounding boxes (1 when they touch).
    fn cluster_bound(&self, r: u32, s: u32) -> f64 {
        let (rl, rh) = self.tree.bounds(r);
        let (sl, sh) = self.tree.bounds(s);
        let gap = (sl - rh).max(rl - sh).max(DVec3::ZERO);
        let d2 = gap.length_squared();
        if d2 <= 0.0 {
            return 1.0;
        }
        (self.tree.area(s) / (PI * d2)).min(1.0)
    }

    /// Whether all of node `s`'s bounds lie behind the plane of element `e`.
    fn behind(&self, e: &Element, s: u32) -> bool {
        let eps = 1e-9 * self.scale;
        if s & CLUSTER == 0 {
            let o = &self.tree.elements[s as usize];
            return o.p[..o.n as usize]
                .iter()
                .all(|p| (*p - e.centroid).dot(e.normal) <= eps);
        }
        let (lo, hi) = self.tree.bounds(s);
        (0..8).all(|k| {
            let c = DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            (c - e.centroid).dot(e.normal) <= eps
        })
    }

    /// Decides a pair; `b_src` is the source's B (largest channel) and `db_src` how much it
    /// varies over the source's leaves. Returns the decision and the rays cast.
    ///
    /// Error of a link = A_r (B_s (F_max - F_min) + F_max dB_s): what pushing one irradiance
    /// to all of r, from one mean radiosity of s, can get wrong (receiver and source side).
    pub(super) fn decide(
        &self,
        r: u32,
        s: u32,
        b_src: f64,
        db_src: f64,
        eps: f64,
        clip: &mut Vec<DVec3>,
    ) -> (Decision, u32) {
        if r == s {
            return (
                if r & CLUSTER != 0 {
                    Decision::SplitSelf
                } else {
                    Decision::Drop
                },
                0,
            );
        }
        let t = self.tree;
        if r & CLUSTER == 0 && self.behind(&t.elements[r as usize], s) {
            return (Decision::Drop, 0);
        }
        if s & CLUSTER == 0 && self.behind(&t.elements[s as usize], r) {
            return (Decision::Drop, 0);
        }
        let both_elements = (r | s) & CLUSTER == 0;
        let (f_lo, f_hi) = if both_elements {
            self.ee_range(&t.elements[r as usize], &t.elements[s as usize], clip)
        } else {
            (0.0, self.cluster_bound(r, s))
        };
        let a_r = t.area(r);
        let err_recv = a_r * b_src * (f_hi - f_lo);
        let err_src = a_r * f_hi * db_src;
        let (can_r, can_s) = (self.splittable(r), self.splittable(s));
        let split = |prefer_recv: bool, err: f64| {
            let ratio = (err / eps) as f32;
            let recv = if both_elements {
                can_r && (prefer_recv || !can_s)
            } else {
                can_r && (!can_s || self.size(r) >= self.size(s))
            };
            if recv {
                Decision::SplitRecv(ratio)
            } else {
                Decision::SplitSrc(ratio)
            }
        };
        let err = err_recv + err_src;
        if err > eps && (can_r || can_s) {
            if both_elements {
                // Fully hidden pairs carry nothing: no need to refine them.
                let (f, rays, agreed) = self.ee_factor(r, s, clip);
                if f == 0.0 && agreed && rays > 0 {
                    // Four blocked rays may all start in a shadowed corner of a large
                    // receiver: drop only if a 4 x 4 grid of rays agrees.
                    let more = self.hidden_16(r, s, clip);
                    if more.1 {
                        return (Decision::Drop, rays + more.0);
                    }
                    return (split(err_recv >= err_src, err), rays + more.0);
                }
                return (split(err_recv >= err_src, err), rays);
            }
            return (split(true, err), 0);
        }
        let (f, rays, agreed) = if both_elements {
            self.ee_factor(r, s, clip)
        } else {
            self.mc_factor(r, s)
        };
        // Visibility-variance term: a shadow boundary crosses the link; weighted up where the
        // source is an emitter (see DIRECT_SHADOW_WEIGHT).
        let direct = s & CLUSTER == 0 && t.emission(s as usize).max_element() > 0.0;
        let err_vis = 8.0 * a_r * b_src * f_hi * if direct { DIRECT_SHADOW_WEIGHT } else { 1.0 };
        let (mut agreed, mut rays) = (agreed, rays);
        if agreed && both_elements && err_vis > eps && (can_r || can_s) {
            // The factor's 2 x 2 rays all agreed (all seen, or all blocked: a link about to be
            // dropped); a 4 x 4 grid looks again for a shadow boundary inside the receiver
            // (a sun's shadow across part of a large roof).
            let (more, mixed) = self.mixed_16(r, s, clip);
            rays += more;
            agreed = !mixed;
        }
        if !agreed && err_vis > eps && (can_r || can_s) {
            // The hidden part of a source is usually its dark part (under a box, behind an
            // edge): split the larger end, so that the source's mean B is of what is seen.
            return (split(self.size(r) >= self.size(s), err_vis), rays);
        }
        // Contact term: one element straddles the other's plane (a box on a floor, walls that
        // meet), so the part that sees the other end differs from the whole: the source's mean
        // B, or the irradiance pushed to all of the receiver, is that of another region.
        if both_elements {
            let (re, se) = (&t.elements[r as usize], &t.elements[s as usize]);
            let straddles = |a: &Element, b: &Element| {
                let eps = 1e-9 * self.scale;
                let d = |p: &DVec3| (*p - b.centroid).dot(b.normal);
                let pts = &a.p[..a.n as usize];
                pts.iter().any(|p| d(p) > eps) && pts.iter().any(|p| d(p) < -eps)
            };
            let (sr, ss) = (straddles(re, se), straddles(se, re));
            if (sr || ss) && err_vis > eps {
                let ratio = (err_vis / eps) as f32;
                if ss && can_s {
                    return (Decision::SplitSrc(ratio), rays);
                }
                if sr && can_r {
                    return (Decision::SplitRecv(ratio), rays);
                }
            }
        }
        if f <= 0.0 {
            return (Decision::Drop, rays);
        }
        (Decision::Link(f.min(1.0) as f32), rays)
    }
}
