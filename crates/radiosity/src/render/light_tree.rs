//! Light tree: the choice of an emitting polygon for a light sample at a point among many
//! (more than `view::MAX_CHOSEN_LIGHTS`), in O(log n) per sample and without allocation.
//!
//! Method: a binary tree over the emitting polygons (median splits of their centroids along
//! the longest axis of the node's box). Each node bounds its polygons by a box, their power,
//! and a cone of normals (axis and half-angle). A sample descends from the root, choosing a
//! child by its estimated importance at the shading point x with normal n: power times the
//! largest cosine at x and at the emitters that the bounds allow, over the squared distance
//! to the box's centre (at least a quarter of its half diagonal squared, so a node around x
//! is not infinitely near; no direction bounds where x is within the box's sphere),
//! mixed at every level with the children's power share ([`POWER_SHARE`], a defensive
//! mixture: the importance ignores occlusion, and every polygon that emits keeps a
//! probability). This is the light BVH of Conty Estevez & Kulla 2018 ("Importance sampling
//! of many lights with adaptive tree splitting"), without the adaptive splitting, and with
//! the orientation bound of Shirley, Wang & Zimmerman 1996 as they use it.
//!
//! Why: with hundreds of lamps in a hall, choosing by power sends nearly every sample to
//! lamps far away or behind walls: at 800 lamps a point's ten nearest get about 1 % of the
//! samples, and the direct light of the corrections' gathers and the final image is noise
//! that grows with the scene.
//!
//! Inputs: per polygon its box, power and normal. Outputs: [`LightTree::pick`] (polygon, its
//! probability, the rest of the uniform number) and [`LightTree::prob`] (the same
//! probability for a given polygon, for multiple importance sampling).
//!
//! Invariants: the probabilities over all polygons sum to 1 at every point; every polygon
//! with power has a positive probability; deterministic (no randomness in the build).

use glam::DVec3;
use std::cell::Cell;

/// Share of each descent step chosen by the children's power rather than their importance.
const POWER_SHARE: f64 = 0.1;
/// No child: a leaf.
const NONE: u32 = u32::MAX;

/// One emitting polygon as the tree sees it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LightBounds {
    pub lo: DVec3,
    pub hi: DVec3,
    /// Power (any unit common to all polygons), > 0.
    pub power: f64,
    /// Unit normal of the emitting side.
    pub normal: DVec3,
}

#[derive(Clone, Copy, Debug)]
struct Node {
    /// Centre of the box and a quarter of its squared diagonal (its bounding sphere's squared
    /// radius), as `importance` reads them.
    centre: DVec3,
    r2: f64,
    power: f64,
    /// Normal cone: axis and the cosine and sine of its half-angle (-1 and 0: any
    /// direction).
    axis: DVec3,
    cos_spread: f64,
    sin_spread: f64,
    /// Children (both NONE at a leaf) and, at a leaf, its polygon.
    child: [u32; 2],
    light: u32,
}

/// A binary tree over emitting polygons for per-point light selection.
pub(crate) struct LightTree {
    nodes: Vec<Node>,
    /// Per polygon: its leaf.
    leaf_of: Vec<u32>,
    /// Per node: its parent (NONE at the root).
    parent: Vec<u32>,
}

impl LightTree {
    /// Builds the tree over `lights` (at least one).
    pub(crate) fn build(lights: &[LightBounds]) -> LightTree {
        let mut t = LightTree {
            nodes: Vec::with_capacity(2 * lights.len()),
            leaf_of: vec![NONE; lights.len()],
            parent: Vec::with_capacity(2 * lights.len()),
        };
        let mut order: Vec<u32> = (0..lights.len() as u32).collect();
        t.build_node(lights, &mut order, NONE);
        t
    }

    fn build_node(&mut self, lights: &[LightBounds], items: &mut [u32], parent: u32) -> u32 {
        let id = self.nodes.len() as u32;
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        let (mut power, mut axis) = (0.0, DVec3::ZERO);
        for &i in items.iter() {
            let l = &lights[i as usize];
            lo = lo.min(l.lo);
            hi = hi.max(l.hi);
            power += l.power;
            axis += l.normal * l.power;
        }
        let axis = axis.normalize_or_zero();
        let spread = if axis == DVec3::ZERO {
            std::f64::consts::PI
        } else {
            items
                .iter()
                .map(|&i| lights[i as usize].normal.dot(axis).clamp(-1.0, 1.0).acos())
                .fold(0.0, f64::max)
        };
        self.nodes.push(Node {
            centre: (lo + hi) * 0.5,
            r2: (hi - lo).length_squared() * 0.25,
            power,
            axis,
            cos_spread: spread.cos(),
            sin_spread: spread.sin().max(0.0),
            child: [NONE; 2],
            light: NONE,
        });
        self.parent.push(parent);
        if items.len() == 1 {
            self.nodes[id as usize].light = items[0];
            self.leaf_of[items[0] as usize] = id;
            return id;
        }
        // Median split of the centroids along the box's longest axis (ties by index: the
        // build is deterministic).
        let ext = hi - lo;
        let k = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let c = |i: u32| (lights[i as usize].lo + lights[i as usize].hi)[k];
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |&a, &b| c(a).total_cmp(&c(b)).then(a.cmp(&b)));
        let (left, right) = items.split_at_mut(mid);
        let a = self.build_node(lights, left, id);
        let b = self.build_node(lights, right, id);
        self.nodes[id as usize].child = [a, b];
        id
    }

    /// Estimated importance of node `k` at x with normal n (0 where the bounds show it
    /// cannot light x's front). The angle bounds are worked in cosines and sines (no
    /// inverse trigonometry: this runs a few dozen times per light sample).
    fn importance(&self, k: u32, x: DVec3, n: DVec3) -> f64 {
        let node = &self.nodes[k as usize];
        let (c, r2) = (node.centre, node.r2);
        let d = c - x;
        let d2 = d.length_squared();
        if d2 <= r2 {
            // x inside the box's sphere: no direction bounds, and the distance to the centre
            // at least half the radius (a node around x is near, not infinitely so).
            return node.power / d2.max(0.25 * r2).max(1e-300);
        }
        let dir = d / d2.sqrt();
        // The box's angular radius theta_u seen from x.
        let sin_u = (r2 / d2).sqrt();
        let cos_u = (1.0 - sin_u * sin_u).max(0.0).sqrt();
        // At the receiver: cos of max(0, theta_i - theta_u), theta_i between n and dir.
        let at_x = cos_reduced(n.dot(dir), cos_u, sin_u);
        if at_x <= 0.0 {
            return 0.0;
        }
        // At the emitters: cos of max(0, theta_e - spread - theta_u), theta_e between the
        // cone's axis and -dir; spread + theta_u at pi or more bounds nothing.
        let (cos_a, sin_a) = (
            node.cos_spread * cos_u - node.sin_spread * sin_u,
            node.sin_spread * cos_u + node.cos_spread * sin_u,
        );
        let at_e = if sin_a < 0.0 || (sin_a == 0.0 && cos_a < 0.0) {
            1.0
        } else {
            cos_reduced((-dir).dot(node.axis), cos_a, sin_a)
        };
        if at_e <= 0.0 {
            return 0.0;
        }
        node.power * at_x * at_e / d2
    }

    /// Probability of descending from internal node `k` into its first child at x.
    fn first_child_prob(&self, k: u32, x: DVec3, n: DVec3) -> f64 {
        let [a, b] = self.nodes[k as usize].child;
        let (pa, pb) = (self.nodes[a as usize].power, self.nodes[b as usize].power);
        let by_power = pa / (pa + pb).max(1e-300);
        let (ia, ib) = (self.importance(a, x, n), self.importance(b, x, n));
        let total = ia + ib;
        if !(total > 0.0) || !total.is_finite() {
            return by_power;
        }
        (1.0 - POWER_SHARE) * ia / total + POWER_SHARE * by_power
    }

    /// [`LightTree::first_child_prob`] through `memo` (the same value: the memo only saves
    /// recomputing it).
    fn first_child_prob_memo(&self, k: u32, x: DVec3, n: DVec3, memo: &Memo) -> f64 {
        let slot = k as usize % MEMO_SLOTS;
        if memo.node[slot].get() == k {
            return memo.prob[slot].get();
        }
        let p = self.first_child_prob(k, x, n);
        memo.node[slot].set(k);
        memo.prob[slot].set(p);
        p
    }

    /// The polygon the uniform `u` in [0, 1) picks at x (normal n), its probability, and a
    /// uniform number left over from `u` (for the choice within the polygon).
    #[cfg(test)]
    pub(crate) fn pick(&self, x: DVec3, n: DVec3, u: f64) -> (usize, f64, f64) {
        self.pick_memo(x, n, u, &Memo::new())
    }

    /// [`LightTree::pick`] with the descent probabilities kept in `memo`, which must be one
    /// point's (x and n the same on every call with it): the light samples of one point share
    /// the top of their descents.
    pub(crate) fn pick_memo(&self, x: DVec3, n: DVec3, u: f64, memo: &Memo) -> (usize, f64, f64) {
        let (mut k, mut prob, mut u) = (0u32, 1.0, u.clamp(0.0, 1.0));
        while self.nodes[k as usize].light == NONE {
            let p = self.first_child_prob_memo(k, x, n, memo);
            let [a, b] = self.nodes[k as usize].child;
            if u < p {
                u /= p.max(1e-300);
                prob *= p;
                k = a;
            } else {
                u = (u - p) / (1.0 - p).max(1e-300);
                prob *= 1.0 - p;
                k = b;
            }
            u = u.clamp(0.0, 1.0 - f64::EPSILON);
        }
        (self.nodes[k as usize].light as usize, prob, u)
    }

    /// The probability that [`LightTree::pick`] picks polygon `g` at x (normal n).
    #[cfg(test)]
    pub(crate) fn prob(&self, x: DVec3, n: DVec3, g: usize) -> f64 {
        self.prob_memo(x, n, g, &Memo::new())
    }

    /// [`LightTree::prob`] through one point's `memo` (see [`LightTree::pick_memo`]).
    pub(crate) fn prob_memo(&self, x: DVec3, n: DVec3, g: usize, memo: &Memo) -> f64 {
        let mut k = self.leaf_of[g];
        let mut prob = 1.0;
        loop {
            let up = self.parent[k as usize];
            if up == NONE {
                return prob;
            }
            let p = self.first_child_prob_memo(up, x, n, memo);
            prob *= if self.nodes[up as usize].child[0] == k {
                p
            } else {
                1.0 - p
            };
            k = up;
        }
    }
}

/// Slots of a [`Memo`].
const MEMO_SLOTS: usize = 32;

/// One point's descent probabilities, by node (direct-mapped: a node whose slot another
/// took is recomputed). A camera sample's four light samples descend the same top levels,
/// which was a quarter of a 1920 x 1080 render of a hall of 6,000 lamps.
pub(crate) struct Memo {
    node: [Cell<u32>; MEMO_SLOTS],
    prob: [Cell<f64>; MEMO_SLOTS],
}

impl Memo {
    pub(crate) fn new() -> Memo {
        Memo {
            node: std::array::from_fn(|_| Cell::new(NONE)),
            prob: std::array::from_fn(|_| Cell::new(0.0)),
        }
    }
}

/// cos(max(0, theta - alpha)) from cos theta and alpha's cosine and sine (theta, alpha in
/// [0, pi]); at most 0 where theta - alpha reaches pi / 2.
fn cos_reduced(cos_t: f64, cos_a: f64, sin_a: f64) -> f64 {
    let cos_t = cos_t.clamp(-1.0, 1.0);
    if cos_t >= cos_a {
        return 1.0;
    }
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    cos_t * cos_a + sin_t * sin_a
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use std::f64::consts::PI;

    /// A grid of 20 x 20 downward panels under a 4 m ceiling, some turned up.
    fn lamps() -> Vec<LightBounds> {
        let mut rng = rand_pcg::Pcg32::seed_from_u64(3);
        (0..400)
            .map(|k| {
                let c = DVec3::new((k % 20) as f64 * 8.0, 4.0, (k / 20) as f64 * 8.0);
                LightBounds {
                    lo: c - DVec3::new(0.6, 0.0, 0.6),
                    hi: c + DVec3::new(0.6, 0.0, 0.6),
                    power: rng.gen_range(0.5..2.0),
                    normal: if k % 7 == 0 { DVec3::Y } else { DVec3::NEG_Y },
                }
            })
            .collect()
    }

    #[test]
    fn cos_reduced_is_the_cosine_of_the_reduced_angle() {
        for i in 0..=40 {
            for j in 0..=40 {
                let (t, a) = (i as f64 * PI / 40.0, j as f64 * PI / 40.0);
                let want = (t - a).max(0.0).cos();
                let got = cos_reduced(t.cos(), a.cos(), a.sin());
                assert!(
                    (got - want).abs() < 1e-9 || (want <= 0.0 && got <= 1e-9),
                    "{t} {a}: {got} {want}"
                );
            }
        }
    }

    #[test]
    fn a_shared_memo_changes_no_pick_and_no_probability() {
        // One point's memo across many picks and probabilities (slots collide and are
        // overwritten) gives bit for bit what a fresh memo per call gives.
        let lights = lamps();
        let tree = LightTree::build(&lights);
        let mut rng = rand_pcg::Pcg32::seed_from_u64(9);
        for _ in 0..20 {
            let x = DVec3::new(rng.gen_range(-5.0..160.0), rng.gen_range(0.0..4.5), 30.0);
            let n = DVec3::new(rng.gen_range(-1.0..1.0), 1.0, 0.2).normalize();
            let memo = Memo::new();
            for _ in 0..40 {
                let u: f64 = rng.gen();
                let fresh = tree.pick(x, n, u);
                let shared = tree.pick_memo(x, n, u, &memo);
                assert_eq!(fresh.0, shared.0);
                assert_eq!(fresh.1.to_bits(), shared.1.to_bits());
                assert_eq!(fresh.2.to_bits(), shared.2.to_bits());
                let g = rng.gen_range(0..lights.len());
                assert_eq!(
                    tree.prob(x, n, g).to_bits(),
                    tree.prob_memo(x, n, g, &memo).to_bits()
                );
            }
        }
    }

    #[test]
    fn probabilities_sum_to_one_and_pick_agrees_with_prob() {
        let lights = lamps();
        let tree = LightTree::build(&lights);
        let mut rng = rand_pcg::Pcg32::seed_from_u64(5);
        for _ in 0..20 {
            let x = DVec3::new(rng.gen_range(-5.0..160.0), rng.gen_range(0.0..4.5), 30.0);
            let n = DVec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), 0.3).normalize();
            let sum: f64 = (0..lights.len()).map(|g| tree.prob(x, n, g)).sum();
            assert!((sum - 1.0).abs() < 1e-12, "{sum}");
            assert!((0..lights.len()).all(|g| tree.prob(x, n, g) > 0.0));
            for _ in 0..50 {
                let (g, p, rest) = tree.pick(x, n, rng.gen());
                assert!((p - tree.prob(x, n, g)).abs() <= 1e-12 * p, "{p}");
                assert!((0.0..1.0).contains(&rest));
            }
        }
    }

    #[test]
    fn picks_follow_their_probabilities_and_favour_the_lamps_a_point_sees() {
        let lights = lamps();
        let tree = LightTree::build(&lights);
        let (x, n) = (DVec3::new(41.0, 0.0, 47.0), DVec3::Y);
        let mut rng = rand_pcg::Pcg32::seed_from_u64(9);
        let mut count = vec![0usize; lights.len()];
        let m = 200_000;
        for _ in 0..m {
            count[tree.pick(x, n, rng.gen()).0] += 1;
        }
        for (g, &c) in count.iter().enumerate() {
            let p = tree.prob(x, n, g);
            let sd = (m as f64 * p * (1.0 - p)).sqrt();
            assert!(
                (c as f64 - m as f64 * p).abs() <= 5.0 * sd + 3.0,
                "{g}: {c} vs {}",
                m as f64 * p
            );
        }
        // The downward lamps within 9 m (about 60 % of x's unoccluded irradiance) take over
        // 20 times the share that choosing by power gives them; an upward lamp there shows x
        // nothing: only the power share.
        let near = |g: usize| {
            let c = (lights[g].lo + lights[g].hi) * 0.5;
            (c.x - x.x).hypot(c.z - x.z) < 9.0
        };
        let down: f64 = (0..lights.len())
            .filter(|&g| near(g) && lights[g].normal.y < 0.0)
            .map(|g| tree.prob(x, n, g))
            .sum();
        let total: f64 = lights.iter().map(|l| l.power).sum();
        let by_power: f64 = (0..lights.len())
            .filter(|&g| near(g) && lights[g].normal.y < 0.0)
            .map(|g| lights[g].power / total)
            .sum();
        assert!(down > 20.0 * by_power, "{down} against {by_power} by power");
        let up: Vec<usize> = (0..lights.len())
            .filter(|&g| near(g) && lights[g].normal.y > 0.0)
            .collect();
        assert!(!up.is_empty());
        for g in up {
            assert!(tree.prob(x, n, g) < 0.01, "{g}: {}", tree.prob(x, n, g));
        }
    }
}
