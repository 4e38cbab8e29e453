//! Link refinement passes of the hierarchical solver: which pairs a pass decides, and the
//! level-by-level refinement that turns them into links.
//!
//! Role: a pass starts from candidate node pairs (receiver, source): in the first pass the
//! root cluster's link to itself (so linking never starts from n^2 pairs), in later passes the
//! links that, with the solved B, carry more than the oracle allows while their source's B
//! varies, or more than 8 eps alone (they are taken out of the state and decided again). Each
//! level decides all its pairs in parallel (`Oracle::decide`), then applies the decisions
//! sequentially in pair order: links go to the receiver's list, splits create children
//! (elements on demand) whose pairs form the next level.
//!
//! Inputs: the tree and state, the pass, the oracle's parameters and the memory budget
//! (`Limits`). Outputs: links and new elements in the state and the tree, shadow rays in the
//! statistics, the pass's peak memory, or None when the budget is exceeded (the solver then
//! doubles the tolerance and starts again).
//!
//! Invariants: deterministic and independent of the thread count (decisions are pure and
//! collected in pair order before any node is created; nodes are created in that order); a
//! new element inherits its parent's B, with no links, before the next level is decided.
//!
//! References: Hanrahan, Salzman & Aupperle 1991 (link refinement); Smits, Arvo & Greenberg
//! 1994 (starting from the root cluster's self-link).

use super::oracle::{Decision, Oracle};
use super::tree::{memory, Tree, CLUSTER, NONE};
use super::{HierarchyEvent, HierarchyStats, State};
use crate::accel::Bvh;
use rayon::prelude::*;

/// What the oracle needs besides the tree, and the memory budget.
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
    /// Memory budget, bytes.
    pub(super) memory_budget: u64,
}

/// The pairs pass `pass` (1-based) decides: the root cluster's self-link in the first pass;
/// later, the links whose power is now too large, removed from the state. An empty list in a
/// later pass means converged: no link needs refining with the solved B.
pub(super) fn candidates(
    tree: &Tree,
    state: &mut State,
    pass: usize,
    limits: &Limits,
) -> Vec<(u32, u32)> {
    let mut pending: Vec<(u32, u32)> = Vec::new();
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
            p > limits.eps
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
                    let split = needs_split(r, s, f, state);
                    if split {
                        pending.push((r, s));
                    }
                    !split
                });
            }
        }
        (state.links_e, state.links_c) = (links_e, links_c);
    }
    pending
}

/// Refines the pairs `pending` level by level until none is left. Returns the largest memory
/// estimate seen, or None when it exceeded the budget.
pub(super) fn refine(
    tree: &mut Tree,
    state: &mut State,
    mut pending: Vec<(u32, u32)>,
    pass: usize,
    limits: &Limits,
    stats: &mut HierarchyStats,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> Option<u64> {
    let mut peak = 0u64;
    let mut links = state.link_count();
    while !pending.is_empty() {
        progress(HierarchyEvent::Refine {
            pass,
            pending: pending.len(),
            links,
            elements: tree.elements.len(),
        });
        let decisions: Vec<(Decision, u32)> = {
            let oracle = Oracle {
                tree,
                bvh: limits.bvh,
                scale: limits.scale,
                seed: limits.seed,
                eps: limits.eps,
                min_area: limits.min_area,
            };
            let st: &State = state;
            pending
                .par_iter()
                .map_init(Vec::new, |clip, &(r, s)| {
                    oracle.decide(r, s, st.b(s).max_element(), st.db(s), clip)
                })
                .collect()
        };
        let mut next = Vec::new();
        for (&(r, s), (d, rays)) in pending.iter().zip(decisions) {
            stats.shadow_rays += rays as u64;
            let children = |tree: &mut Tree, n: u32| -> Vec<u32> {
                if n & CLUSTER != 0 {
                    tree.clusters[(n & !CLUSTER) as usize].children.to_vec()
                } else {
                    tree.split_element(n);
                    tree.element_children(n).unwrap().to_vec()
                }
            };
            match d {
                Decision::Drop => {}
                Decision::Link(f) => {
                    state.push_link(r, s, f);
                    links += 1;
                }
                Decision::SplitRecv => {
                    for c in children(tree, r) {
                        next.push((c, s));
                    }
                }
                Decision::SplitSrc => {
                    for c in children(tree, s) {
                        next.push((r, c));
                    }
                }
                Decision::SplitSelf => {
                    let cs = children(tree, r);
                    for &a in &cs {
                        for &b in &cs {
                            next.push((a, b));
                        }
                    }
                }
            }
        }
        // New elements inherit their parent's B and get link lists.
        while state.b_e.len() < tree.elements.len() {
            let e = &tree.elements[state.b_e.len()];
            state.b_e.push(state.b_e[e.parent as usize]);
            state.db_e.push(0.0);
            state.links_e.push(Vec::new());
        }
        let bytes = memory(tree, links) + (next.len() as u64) * 8;
        peak = peak.max(bytes);
        if bytes > limits.memory_budget {
            return None;
        }
        pending = next;
    }
    Some(peak)
}
