//! The hierarchical solver's memory budget, kept as an invariant while it refines.
//!
//! Role: every allocation that grows with the refinement (elements and their state, link
//! lists, the candidate lists of a level, the decisions of a chunk) is made through `grow`
//! (or `State::push_link`), which checks, before the allocation, that what the attempt holds
//! plus the growth stays within the budget; the answer is `OverBudget`, never an allocation
//! abort. Growth doubles a `Vec` (amortised) only while the doubling fits; near the budget it
//! grows by what is left, so a `Vec` never doubles past it.
//!
//! What is counted (bytes, from lengths and capacities, so the count is deterministic and
//! independent of the thread count): the fixed part of an attempt (primitives, textures,
//! clusters and their state, the root order), per element slot the `Element` and its B, dB
//! and link-list header, per element the working set the sweeps and the output will need
//! later (`LATER_PER_ELEMENT`, charged as soon as the element exists, so that refinement stops
//! while there is still room to solve and to collect the leaves), the link lists' heap blocks,
//! and the refinement's transient lists. Not counted: the scene, the occluder BVH and the
//! rest of the process (they exist before the solver starts and do not grow with it).
//!
//! Coarsening: `Splits` keeps, per refinement split, how far above eps its error was (a
//! log2 histogram); when an attempt runs out of budget, the next tolerance is the smallest
//! power-of-two multiple (at least 2) at which at most half of those splits would have been
//! made. A near fit thus doubles the tolerance, as before; a runaway refinement (a tolerance
//! many orders too fine) jumps close to what fits in one step instead of twenty restarts.

use super::oracle::Decision;
use super::tree::{Cluster, Tree};
use super::State;
use glam::{DVec2, DVec3};
use std::mem::size_of;

/// The budget would be exceeded (or the allocator refused): the attempt stops.
#[derive(Debug)]
pub(super) struct OverBudget;

/// What a small heap block costs beyond its bytes (glibc's header and rounding).
pub(super) const ALLOC_OVERHEAD: u64 = 16;

/// Bytes of one link in a receiver's list.
pub(super) const LINK_BYTES: u64 = size_of::<(u32, f32)>() as u64;

/// Bytes of one pending pair and of one decision of a chunk.
pub(super) const PAIR_BYTES: u64 = size_of::<(u32, u32)>() as u64;
pub(super) const DECISION_BYTES: u64 = size_of::<(Decision, u32)>() as u64;

const V3: u64 = size_of::<DVec3>() as u64;

/// Per element, what one sweep allocates besides the state (H pushed down, gathered H, new B,
/// the low and high of B's range, the new dB) plus the previous pass's H that `solve` keeps.
const SWEEP_PER_ELEMENT: u64 = 3 * V3 + 3 * 8 + V3;

/// Per element, the output: the leaf patch (corners and texture coordinates on the heap),
/// its B, H and edge, and the last H, which is alive while the leaves are collected.
const OUTPUT_PER_ELEMENT: u64 = size_of::<crate::mesh::RawPatch>() as u64
    + 4 * V3
    + 4 * size_of::<DVec2>() as u64
    + 2 * ALLOC_OVERHEAD
    + 2 * V3
    + 8
    + V3;

/// Per element, the larger of the two (the sweeps' buffers are freed before the output).
pub(super) const LATER_PER_ELEMENT: u64 = if SWEEP_PER_ELEMENT > OUTPUT_PER_ELEMENT {
    SWEEP_PER_ELEMENT
} else {
    OUTPUT_PER_ELEMENT
};

/// Per leaf, what the ray-cast corrections hold besides the solver's own state: the leaves'
/// patch mesh (patch, nodes, anchors), the gather's scene view (two triangles with their
/// indices, positions and BVH share, the patch and node values), the gather's results; and
/// per element the correction's three vectors (source, saved B, the defect). Generous: the
/// corrections are skipped when they do not fit, never cut short.
pub(super) const CORRECTION_PER_LEAF: u64 = 1024;
/// Per element (see `CORRECTION_PER_LEAF`).
pub(super) const CORRECTION_PER_ELEMENT: u64 = 3 * V3;

/// The memory budget of one attempt.
pub(super) struct Budget {
    /// Bytes the attempt may hold.
    pub(super) limit: u64,
    /// Bytes that do not change while refining (see the module docs).
    fixed: u64,
}

fn cap_bytes<T>(v: &Vec<T>) -> u64 {
    (v.capacity() as u64).saturating_mul(size_of::<T>() as u64)
}

impl Budget {
    /// The budget of an attempt over `tree` as built (the state of its clusters included).
    pub(super) fn new(limit: u64, tree: &Tree) -> Budget {
        let p = &tree.prims;
        let heap = |bytes: u64| bytes + ALLOC_OVERHEAD;
        let prims: u64 =
            p.uv.iter()
                .flatten()
                .map(|v| heap(cap_bytes(v)))
                .chain(p.textures.iter().map(|t| heap(cap_bytes(&t.texels))))
                .sum::<u64>()
                + cap_bytes(&p.p)
                + cap_bytes(&p.n)
                + cap_bytes(&p.uv)
                + cap_bytes(&p.polygon)
                + cap_bytes(&p.rho)
                + cap_bytes(&p.emit)
                + cap_bytes(&p.tex)
                + cap_bytes(&p.textures);
        // Per cluster, the state's B, dB and link list, and the sweeps' gathered and pushed
        // H and the range of B of `pull_clusters`.
        let per_cluster = size_of::<Cluster>() as u64 + V3 + 8 + 24 + 2 * V3 + 16;
        let fixed = prims
            + tree.clusters.capacity() as u64 * per_cluster
            + cap_bytes(&tree.order)
            + cap_bytes(&tree.prefix);
        Budget { limit, fixed }
    }

    /// Bytes the attempt holds now, the refinement's transient lists aside.
    pub(super) fn used(&self, tree: &Tree, state: &State) -> u64 {
        self.fixed
            .saturating_add(cap_bytes(&tree.elements))
            .saturating_add(cap_bytes(&tree.lum))
            .saturating_add(cap_bytes(&state.b_e))
            .saturating_add(cap_bytes(&state.db_e))
            .saturating_add(cap_bytes(&state.links_e))
            .saturating_add((tree.elements.len() as u64).saturating_mul(LATER_PER_ELEMENT))
            .saturating_add(state.link_bytes)
    }

    /// Whether `used` bytes fit.
    pub(super) fn check(&self, used: u64) -> Result<(), OverBudget> {
        if used <= self.limit {
            Ok(())
        } else {
            Err(OverBudget)
        }
    }
}

/// Makes room in `v` for `extra` more items, if `used` bytes (v's allocation included) plus
/// `also` (what the new items will cost elsewhere) plus the growth fit `limit`. Doubles while
/// the doubling fits, else grows by what is left (at least to the length needed), and asks
/// the allocator fallibly: a refusal is `OverBudget` too.
pub(super) fn grow<T>(
    v: &mut Vec<T>,
    extra: usize,
    used: u64,
    also: u64,
    limit: u64,
) -> Result<(), OverBudget> {
    let need = v.len().checked_add(extra).ok_or(OverBudget)?;
    let used = used as u128 + also as u128;
    let limit = limit as u128;
    if used > limit {
        return Err(OverBudget);
    }
    let cap = v.capacity();
    if need <= cap {
        return Ok(());
    }
    let size = size_of::<T>().max(1) as u128;
    let fit = cap as u128 + (limit - used) / size;
    if need as u128 > fit {
        return Err(OverBudget);
    }
    let want = (cap as u128 * 2).max(need as u128).max(4).min(fit) as usize;
    v.try_reserve_exact(want - v.len()).map_err(|_| OverBudget)
}

/// Log2 histogram of how far above eps the errors of an attempt's splits were.
pub(super) struct Splits {
    counts: [u64; 64],
}

impl Splits {
    pub(super) fn new() -> Splits {
        Splits { counts: [0; 64] }
    }

    /// Records a split whose error was `ratio` times eps (infinite: split at any tolerance).
    pub(super) fn add(&mut self, ratio: f32) {
        let b = if ratio >= 1.0 {
            (ratio.log2().floor() as usize).min(63)
        } else {
            0
        };
        self.counts[b] += 1;
    }

    /// Smallest power of two (at least 2) by which eps must grow so that at most half of the
    /// recorded splits would still be made.
    pub(super) fn coarsen_factor(&self) -> f64 {
        let total: u64 = self.counts.iter().sum();
        let mut above = total;
        for j in 1..64 {
            above -= self.counts[j - 1];
            if above * 2 <= total {
                return (1u64 << j) as f64;
            }
        }
        2f64.powi(64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grow_stops_before_the_limit_and_never_doubles_past_it() {
        let mut v: Vec<u64> = Vec::new();
        let limit = 1000;
        let mut pushed = 0;
        loop {
            let used = cap_bytes(&v);
            if grow(&mut v, 1, used, 0, limit).is_err() {
                break;
            }
            v.push(0);
            pushed += 1;
            assert!(cap_bytes(&v) <= limit);
        }
        assert_eq!(pushed, 125);
    }

    #[test]
    fn coarsen_factor_drops_the_deepest_splits() {
        let mut s = Splits::new();
        // Four splits near eps, one far above: doubling keeps one of five.
        for _ in 0..4 {
            s.add(1.5);
        }
        s.add(1e6);
        assert_eq!(s.coarsen_factor(), 2.0);
        // A runaway: every split is 2^20 eps or more, most at the finest level.
        let mut s = Splits::new();
        for k in 0..5 {
            for _ in 0..(1u64 << (2 * k)) {
                s.add(2f32.powi(20 + 2 * (4 - k)));
            }
        }
        assert_eq!(s.coarsen_factor(), 2f64.powi(21));
    }
}
