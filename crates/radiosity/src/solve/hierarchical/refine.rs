//! Link refinement passes of the hierarchical solver: which pairs a pass decides, and the
//! level-by-level refinement that turns them into links.
//!
//! The power a link may carry is `eps` (tolerance x emitted power); with
//! `HierarchySettings::dark_floor` below 1, from the second pass on, scaled down at receivers
//! darker than the scene's mean ([`Limits::eps_at`]): the absolute bound lets a room lit only
//! through a door ajar take its light through links each carrying errors of a per cent of the
//! room's own power (the Veach door's links alone are +28.6 %, +4.5 % at a floor of 0.001).
//!
//! Role: a pass starts from candidate node pairs (receiver, source): in the first pass the
//! root cluster's link to itself (so linking never starts from n^2 pairs), in later passes the
//! links that, with the solved B, carry more than the oracle allows while their source's B
//! varies, or more than 8 eps alone (they are taken out of the state and decided again). Each
//! level is decided in chunks of `CHUNK` pairs: a chunk's pairs in parallel
//! (`Oracle::decide`), then its decisions applied sequentially in pair order: links go to the
//! receiver's list, splits create children (elements on demand) whose pairs form the next
//! level. Every list, element and link this adds is allocated through the budget
//! (`budget.rs`): a level's pending pairs can be huge, so the check happens before each
//! growth, not after a level or a pass, and a level never needs all its decisions at once.
//!
//! Inputs: the tree and state, the pass, the oracle's parameters (`Limits`) and the memory
//! budget. Outputs: links and new elements in the state and the tree, shadow rays in the
//! statistics, the splits' errors (for coarsening), the pass's peak of the structural memory
//! estimate, or `OverBudget` before an allocation would pass the budget (the solver then
//! raises the tolerance and starts again).
//!
//! Invariants: deterministic and independent of the thread count (decisions are pure and a
//! chunk's are collected in pair order before any of its nodes is created; nodes are created
//! in that order; budget checks read lengths and capacities, never timing); a new element
//! inherits its parent's B, with no links, when it is created.
//!
//! References: Hanrahan, Salzman & Aupperle 1991 (link refinement); Smits, Arvo & Greenberg
//! 1994 (starting from the root cluster's self-link).

use super::budget::{
    grow, Budget, OverBudget, Splits, DECISION_BYTES, LATER_PER_ELEMENT, PAIR_BYTES,
};
use super::oracle::{Decision, Oracle};
use super::tree::{memory, Tree, CLUSTER, NONE};
use super::{HierarchyEvent, HierarchyStats, State};
use crate::accel::Bvh;
use rayon::prelude::*;

/// What the oracle needs besides the tree.
pub(super) struct Limits<'a> {
    /// Occluders for the shadow rays.
    pub(super) bvh: &'a Bvh,
    /// Scene diagonal (ray offsets and plane tests scale with it).
    pub(super) scale: f64,
    /// Seed of the stratified jitter.
    pub(super) seed: u64,
    /// Largest power a link may carry: tolerance x emitted power, W.
    pub(super) eps: f64,
    /// Smallest element area; elements below 4 x this are not split.
    pub(super) min_area: f64,
    /// The scene's area-weighted mean reflected radiosity B - E (largest channel) from the
    /// last sweeps; 0 before the first (then `eps` holds everywhere).
    pub(super) b_mean: f64,
    /// `HierarchySettings::dark_floor`.
    pub(super) dark_floor: f64,
}

impl Limits<'_> {
    /// The largest power a link into receiver `r` of radiosity `b_r` may carry: `eps` where
    /// the receiver reflects at least the scene's mean reflected radiosity, `eps` x
    /// `(b_r - E_r) / b_mean` where it reflects less (an element's emission E_r taken off; a
    /// cluster's B as it is), down to `eps` x `dark_floor`. A link's error changes its
    /// receiver's B by about rho x error / A_r, so the bound relative to the receiver's own
    /// light is then the same in a dark room as in a room of mean brightness. A black element
    /// (rho = 0) reflects nothing: `eps`. Direct light (an emitting source element `s`) keeps
    /// `eps` (the ray-cast corrections' light samples measure it where the links' errors in
    /// it matter).
    pub(super) fn eps_at(&self, tree: &Tree, r: u32, s: u32, b_r: glam::DVec3) -> f64 {
        let direct = s & CLUSTER == 0 && tree.emission(s as usize).max_element() > 0.0;
        if self.b_mean <= 0.0 || self.dark_floor >= 1.0 || direct {
            return self.eps;
        }
        let reflected = if r & CLUSTER == 0 {
            let e = &tree.elements[r as usize];
            if e.rho.max_element() <= 0.0 {
                return self.eps;
            }
            b_r - tree.emission(r as usize)
        } else {
            b_r
        };
        self.eps * (reflected.max_element() / self.b_mean).clamp(self.dark_floor, 1.0)
    }
}

/// The pairs pass `pass` (1-based) decides: the root cluster's self-link in the first pass;
/// later, the links whose power is now too large, removed from the state. An empty list in a
/// later pass means converged: no link needs refining with the solved B. The list's growth
/// is checked against `budget` (a later pass may take out most links).
pub(super) fn candidates(
    tree: &Tree,
    state: &mut State,
    pass: usize,
    limits: &Limits,
    budget: &Budget,
) -> Result<Vec<(u32, u32)>, OverBudget> {
    let mut pending: Vec<(u32, u32)> = Vec::new();
    // Taking the link lists out below leaves the state's count of them as it is.
    let used = budget.used(tree, state);
    let mut over = false;
    if pass == 1 {
        if tree.root_cluster != NONE {
            pending.push((tree.root_cluster, tree.root_cluster));
        }
    } else {
        // A link is re-decided when, with the solved B, it carries more than eps (its
        // factor's variation across r is not stored, so its power is the bound) while s's
        // radiosity varies, or when its power alone is above 8 eps.
        let needs_split = |r: u32, s: u32, f: f32, st: &State| {
            let a_r = tree.area(r);
            let p = (f as f64 * a_r * st.db(s)).max(st.b(s).max_element() * f as f64 * a_r / 8.0);
            p > limits.eps_at(tree, r, s, st.b(r))
                && (tree.splittable(r, limits.min_area) || tree.splittable(s, limits.min_area))
        };
        let (mut links_e, mut links_c) = (
            std::mem::take(&mut state.links_e),
            std::mem::take(&mut state.links_c),
        );
        for (lists, tag) in [(&mut links_e, 0), (&mut links_c, CLUSTER)] {
            for (r, ls) in lists.iter_mut().enumerate() {
                let r = r as u32 | tag;
                ls.retain(|&(s, f)| {
                    // Once over the budget, keep the rest (the attempt is given up).
                    if over {
                        return true;
                    }
                    let split = needs_split(r, s, f, state);
                    if split {
                        let used = used + pending.capacity() as u64 * PAIR_BYTES;
                        if grow(&mut pending, 1, used, 0, budget.limit).is_err() {
                            over = true;
                            return true;
                        }
                        pending.push((r, s));
                    }
                    !split
                });
            }
        }
        (state.links_e, state.links_c) = (links_e, links_c);
    }
    if over {
        return Err(OverBudget);
    }
    Ok(pending)
}

/// Pairs decided per chunk of a level: the decisions of a chunk are the only per-pair buffer
/// besides the level's lists, so a level of 10^8 pairs never needs 10^8 decisions at once.
/// Chunking does not change the result: a level's pairs name only nodes that existed before
/// it, whose geometry and B the chunks before do not change (they only add children).
const CHUNK: usize = 1 << 16;

/// Refines the pairs `pending` level by level until none is left, in chunks of `CHUNK` pairs.
/// Every allocation is checked against `budget` before it is made. Returns the largest
/// structural memory estimate seen (`tree::memory` plus the next level's pairs, what
/// `HierarchyStats::peak_bytes` reports), or `OverBudget`; records the splits in `splits`.
#[allow(clippy::too_many_arguments)]
pub(super) fn refine(
    tree: &mut Tree,
    state: &mut State,
    mut pending: Vec<(u32, u32)>,
    pass: usize,
    limits: &Limits,
    budget: &Budget,
    stats: &mut HierarchyStats,
    splits: &mut Splits,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> Result<u64, OverBudget> {
    let mut peak = 0u64;
    let mut links = state.link_count();
    let mut decisions: Vec<(Decision, u32)> = Vec::new();
    let limit = budget.limit;
    // The transient lists' bytes (the level's pairs, the next level's, the decisions).
    let lists = |p: &Vec<(u32, u32)>, n: &Vec<(u32, u32)>, d: &Vec<(Decision, u32)>| {
        (p.capacity() as u64 + n.capacity() as u64) * PAIR_BYTES
            + d.capacity() as u64 * DECISION_BYTES
    };
    while !pending.is_empty() {
        progress(HierarchyEvent::Refine {
            pass,
            pending: pending.len(),
            links,
            elements: tree.elements.len(),
        });
        let mut next: Vec<(u32, u32)> = Vec::new();
        // Cleared first, so that the buffer only grows to the largest chunk.
        decisions.clear();
        let used = budget.used(tree, state) + lists(&pending, &next, &decisions);
        grow(&mut decisions, pending.len().min(CHUNK), used, 0, limit)?;
        for chunk in pending.chunks(CHUNK) {
            {
                let oracle = Oracle {
                    tree,
                    bvh: limits.bvh,
                    scale: limits.scale,
                    seed: limits.seed,
                    min_area: limits.min_area,
                };
                let st: &State = state;
                // Fills the reserved buffer: `collect_into_vec` allocates nothing when the
                // capacity suffices.
                chunk
                    .par_iter()
                    .map_init(Vec::new, |clip, &(r, s)| {
                        let eps = limits.eps_at(oracle.tree, r, s, st.b(r));
                        oracle.decide(r, s, st.b(s).max_element(), st.db(s), eps, clip)
                    })
                    .collect_into_vec(&mut decisions);
            }
            for (&(r, s), &(d, rays)) in chunk.iter().zip(&decisions) {
                stats.shadow_rays += rays as u64;
                match d {
                    Decision::Drop => {}
                    Decision::Link(f) => {
                        let used = budget.used(tree, state) + lists(&pending, &next, &decisions);
                        state.push_link(r, s, f, used, limit)?;
                        links += 1;
                    }
                    Decision::SplitRecv(ratio) => {
                        splits.add(ratio);
                        let (cs, n) =
                            children(tree, state, r, budget, lists(&pending, &next, &decisions))?;
                        let used = budget.used(tree, state) + lists(&pending, &next, &decisions);
                        grow(&mut next, n, used, 0, limit)?;
                        next.extend(cs[..n].iter().map(|&c| (c, s)));
                    }
                    Decision::SplitSrc(ratio) => {
                        splits.add(ratio);
                        let (cs, n) =
                            children(tree, state, s, budget, lists(&pending, &next, &decisions))?;
                        let used = budget.used(tree, state) + lists(&pending, &next, &decisions);
                        grow(&mut next, n, used, 0, limit)?;
                        next.extend(cs[..n].iter().map(|&c| (r, c)));
                    }
                    Decision::SplitSelf => {
                        splits.add(f32::INFINITY);
                        let (cs, n) =
                            children(tree, state, r, budget, lists(&pending, &next, &decisions))?;
                        let used = budget.used(tree, state) + lists(&pending, &next, &decisions);
                        grow(&mut next, n * n, used, 0, limit)?;
                        for &a in &cs[..n] {
                            for &b in &cs[..n] {
                                next.push((a, b));
                            }
                        }
                    }
                }
            }
        }
        // The structural estimate the statistics have always reported (at the end of a level,
        // as before chunking), kept apart from the budget's fuller count.
        peak = peak.max(memory(tree, links) + (next.len() as u64) * 8);
        pending = next;
    }
    Ok(peak)
}

/// The children of `node` (a cluster's two, or an element's four, created on demand with
/// their state: B inherited from the parent, no links), the growth checked against `budget`
/// with `lists` bytes of transient lists besides.
fn children(
    tree: &mut Tree,
    state: &mut State,
    node: u32,
    budget: &Budget,
    lists: u64,
) -> Result<([u32; 4], usize), OverBudget> {
    if node & CLUSTER != 0 {
        let c = tree.clusters[(node & !CLUSTER) as usize].children;
        return Ok(([c[0], c[1], NONE, NONE], 2));
    }
    if tree.element_children(node).is_none() {
        let limit = budget.limit;
        // The four elements cost their slots and what the sweeps and the output will need.
        let used = budget.used(tree, state) + lists;
        grow(&mut tree.elements, 4, used, 4 * LATER_PER_ELEMENT, limit)?;
        let used = budget.used(tree, state) + lists;
        grow(&mut state.b_e, 4, used, 4 * LATER_PER_ELEMENT, limit)?;
        let used = budget.used(tree, state) + lists;
        grow(&mut state.db_e, 4, used, 4 * LATER_PER_ELEMENT, limit)?;
        let used = budget.used(tree, state) + lists;
        grow(&mut state.links_e, 4, used, 4 * LATER_PER_ELEMENT, limit)?;
        tree.split_element(node);
        // A new element inherits its parent's B until the sweeps solve it (the parent's B
        // does not change during refinement, so this is what it was when the level began).
        let b = state.b_e[node as usize];
        for _ in 0..4 {
            state.b_e.push(b);
            state.db_e.push(0.0);
            state.links_e.push(Vec::new());
        }
    }
    tree.element_children(node)
        .map(|c| (c, 4))
        .ok_or(OverBudget)
}
