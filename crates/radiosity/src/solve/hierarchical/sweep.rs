//! The hierarchical solver's sweeps: Jacobi iterations of gather and push-pull over the links.
//!
//! Role: one sweep gathers every node's irradiance from its links (H_r = sum over r's links of
//! F B_s, in parallel per receiver), pushes it down (clusters parents first, then elements in
//! index order, so a node adds what its ancestors received; a cluster's irradiance goes to
//! all its children alike, the isotropic cluster approximation), sets B = E + rho H at the
//! leaves and pulls B up as area-weighted means, with the range of B over each node's leaves
//! (what the next refinement pass's oracle reads as dB_s).
//!
//! Cost: on big meshes the sweeps are bound by memory, not arithmetic. The gather hints each
//! receiver's link list and its sources' B a few receivers ahead (software prefetch); the
//! per-element passes read packed copies of the few fields they need (an element is some 260
//! bytes), and the leaves' B = E + rho H is computed in parallel, the inner elements' means
//! and the sums of the changes then taken children first in one sequential pass, in the same
//! order as before (hall-1m: push, leaves and cluster pull 3.6 -> 2.0 s over its 37 sweeps,
//! results byte-identical).
//!
//! Inputs: the tree, the state (B, links), the settings, the emitted power. Outputs: the new B
//! and dB in the state, the residual (changed power over emitted power), H per element.
//!
//! Invariants: the sweeps stop when the residual is below `solve_tolerance` and no leaf's B
//! changed by more than `RELATIVE_SWEEP_TOLERANCE` of itself, after `max_sweeps`, or when the
//! residual grows without bound (noisy cluster factors adding up to more than the hemisphere);
//! reductions run in a fixed order, so results do not depend on the thread count.
//!
//! References: Hanrahan, Salzman & Aupperle 1991 (gather and push-pull); Sillion 1995 (the
//! isotropic cluster approximation).

use super::tree::{Tree, CLUSTER, NONE};
use super::{HierarchyEvent, HierarchySettings, State};
use glam::DVec3;
use rayon::prelude::*;

/// The sweeps also go on until no leaf's B changes by more than this share of itself.
const RELATIVE_SWEEP_TOLERANCE: f64 = 1e-3;

/// How many clusters ahead [`pull_clusters`] hints its children's data.
const PULL_AHEAD: usize = 8;

/// B of every cluster: area-weighted mean of its children (clusters are created parents
/// first, so a reverse pass sees children before parents).
pub(super) fn pull_clusters(tree: &Tree, state: &mut State) {
    let (mut lo_c, mut hi_c) = (
        vec![f64::INFINITY; tree.clusters.len()],
        vec![f64::NEG_INFINITY; tree.clusters.len()],
    );
    let range_e = |i: usize, state: &State| {
        let b = state.b_e[i].max_element();
        let d = state.db_e.get(i).copied().unwrap_or(0.0);
        // Leaves: [b, b]; inner elements keep their children's range centred loosely on b.
        (b - d, b + d)
    };
    for c in (0..tree.clusters.len()).rev() {
        // The children of a cluster a few ahead lie anywhere in the element array: hint
        // their B, range and area so that the loads overlap (changes nothing).
        if let Some(ahead) = c.checked_sub(PULL_AHEAD).map(|a| &tree.clusters[a]) {
            for &ch in &ahead.children {
                if ch & CLUSTER == 0 {
                    let i = ch as usize;
                    state.prefetch_b(ch);
                    if let Some(d) = state.db_e.get(i) {
                        crate::prefetch::lines(d);
                    }
                    crate::prefetch::lines(&tree.elements[i].area);
                }
            }
        }
        let cl = &tree.clusters[c];
        let mut sum = DVec3::ZERO;
        for &ch in &cl.children {
            sum += state.b(ch) * tree.area(ch);
            let (lo, hi) = if ch & CLUSTER != 0 {
                (
                    lo_c[(ch & !CLUSTER) as usize],
                    hi_c[(ch & !CLUSTER) as usize],
                )
            } else {
                range_e(ch as usize, state)
            };
            lo_c[c] = lo_c[c].min(lo);
            hi_c[c] = hi_c[c].max(hi);
        }
        state.b_c[c] = sum / cl.area.max(1e-300);
        state.db_c[c] = (hi_c[c] - lo_c[c]).max(0.0);
    }
}

/// B of every inner element: the area-weighted mean of its children (children have higher
/// indices than their parents, so a reverse pass sees children first).
pub(super) fn pull_elements(tree: &Tree, b: &mut [DVec3]) {
    for i in (0..tree.elements.len()).rev() {
        let e = &tree.elements[i];
        if e.first_child != NONE {
            let f = e.first_child as usize;
            b[i] = (f..f + 4)
                .map(|k| b[k] * tree.elements[k].area)
                .sum::<DVec3>()
                / e.area;
        }
    }
}

/// Receivers per task of [`gather`].
const GATHER_CHUNK: usize = 4096;
/// How many receivers ahead [`gather`] hints a receiver's link list (`LIST_AHEAD`) and then
/// its sources' B (`SOURCES_AHEAD`, once the list has had time to arrive).
const LIST_AHEAD: usize = 16;
const SOURCES_AHEAD: usize = 4;

/// H_r = sum over r's links of F B_s for every receiver r of `links`, in parallel over runs
/// of receivers. The sources lie all over the tree, so on big meshes each B_s is a cache miss
/// (and each receiver's link list another): a few receivers ahead, their lists and then their
/// sources' B are hinted ([`crate::prefetch`]) so the loads overlap. The sums are the same,
/// in the same order, as one receiver at a time.
fn gather(state: &State, links: &[Vec<(u32, f32)>]) -> Vec<DVec3> {
    let mut out = vec![DVec3::ZERO; links.len()];
    out.par_chunks_mut(GATHER_CHUNK)
        .enumerate()
        .for_each(|(c, out)| {
            let ls = &links[c * GATHER_CHUNK..c * GATHER_CHUNK + out.len()];
            for (i, o) in out.iter_mut().enumerate() {
                if let Some(first) = ls.get(i + LIST_AHEAD).and_then(|l| l.first()) {
                    crate::prefetch::lines(first);
                }
                if let Some(l) = ls.get(i + SOURCES_AHEAD) {
                    for &(s, _) in l {
                        state.prefetch_b(s);
                    }
                }
                *o = ls[i].iter().map(|&(s, f)| state.b(s) * f as f64).sum();
            }
        });
    out
}

/// Jacobi sweeps until the changed power is below the solver tolerance. Returns (residual,
/// H per element (meaningful at leaves), sweeps).
pub(super) fn sweeps(
    tree: &Tree,
    state: &mut State,
    settings: &HierarchySettings,
    p_emit: f64,
    sweeps_before: usize,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> (f64, Vec<DVec3>, usize) {
    sweeps_with(tree, state, settings, p_emit, sweeps_before, None, progress)
}

/// As [`sweeps`], with the leaves' source term `source` (per element) in place of their
/// emission when given: B = source + rho H (the ray-cast correction solves for a defect).
pub(super) fn sweeps_with(
    tree: &Tree,
    state: &mut State,
    settings: &HierarchySettings,
    p_emit: f64,
    sweeps_before: usize,
    source: Option<&[DVec3]>,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> (f64, Vec<DVec3>, usize) {
    let ne = tree.elements.len();
    let mut h_down = vec![DVec3::ZERO; ne];
    let mut residual = f64::INFINITY;
    let mut done = 0;
    // What the sweeps read of each element, packed: an Element is some 260 bytes, and the
    // per-element passes below would stream all of them for these few fields every sweep.
    let parent: Vec<u32> = tree.elements.par_iter().map(|e| e.parent).collect();
    let first_child: Vec<u32> = tree.elements.par_iter().map(|e| e.first_child).collect();
    let area: Vec<f64> = tree.elements.par_iter().map(|e| e.area).collect();
    let rho: Vec<DVec3> = tree.elements.par_iter().map(|e| e.rho).collect();
    let leaf_source: Vec<DVec3> = (0..ne)
        .into_par_iter()
        .map(|i| {
            if first_child[i] == NONE {
                source.map_or_else(|| tree.source(i), |s| s[i])
            } else {
                DVec3::ZERO
            }
        })
        .collect();
    let leaf_area: f64 = (0..ne)
        .filter(|&i| first_child[i] == NONE)
        .map(|i| area[i])
        .sum();
    // Radiosities below this are too dim to matter for the relative test.
    let b_floor = 1e-6 * p_emit / leaf_area.max(1e-300);
    for sweep in 0..settings.max_sweeps.max(1) {
        // Gather.
        let g_e = gather(state, &state.links_e);
        let g_c = gather(state, &state.links_c);
        // Push: clusters parents-first (creation order), then elements (parents have lower
        // indices than their children).
        let mut h_c = vec![DVec3::ZERO; tree.clusters.len()];
        for (c, cl) in tree.clusters.iter().enumerate() {
            let h = h_c[c] + g_c[c];
            h_c[c] = h;
            for &ch in &cl.children {
                if ch & CLUSTER != 0 {
                    h_c[(ch & !CLUSTER) as usize] = h;
                }
            }
        }
        for i in 0..ne {
            let p = parent[i];
            let above = if p == NONE {
                DVec3::ZERO
            } else if p & CLUSTER != 0 {
                h_c[(p & !CLUSTER) as usize]
            } else {
                h_down[p as usize]
            };
            h_down[i] = above + g_e[i];
        }
        // Leaves: B = E + rho H, each on its own (in parallel), with its change; then the
        // inner elements' area-weighted means and ranges, children first (children have
        // higher indices), and the sums in the same reverse order as one pass would take.
        let mut b_new = vec![DVec3::ZERO; ne];
        let mut lo = vec![0.0f64; ne];
        // Per leaf: its change of B times its area, and relative to its B.
        let mut d_area = vec![0.0f64; ne];
        let mut d_rel = vec![0.0f64; ne];
        b_new
            .par_iter_mut()
            .zip(lo.par_iter_mut())
            .zip(d_area.par_iter_mut().zip(d_rel.par_iter_mut()))
            .enumerate()
            .for_each(|(i, ((b, l), (da, dr)))| {
                if first_child[i] == NONE {
                    *b = leaf_source[i] + rho[i] * h_down[i];
                    *l = b.max_element();
                    let d = (*b - state.b_e[i]).abs().max_element();
                    *da = d * area[i];
                    *dr = d / (b.max_element() + b_floor);
                }
            });
        let mut hi = lo.clone();
        let mut change = 0.0;
        // Largest change of a leaf's B relative to its B: the power residual alone could stop
        // the sweeps while a dim region (a room lit through a door gap, with a few per cent of
        // the emitted power) is still far from converged.
        let mut max_rel = 0.0f64;
        for i in (0..ne).rev() {
            let f = first_child[i];
            if f == NONE {
                change += d_area[i];
                max_rel = max_rel.max(d_rel[i]);
            } else {
                let f = f as usize;
                b_new[i] = (f..f + 4).map(|k| b_new[k] * area[k]).sum::<DVec3>() / area[i];
                lo[i] = (f..f + 4).map(|k| lo[k]).fold(f64::INFINITY, f64::min);
                hi[i] = (f..f + 4).map(|k| hi[k]).fold(f64::NEG_INFINITY, f64::max);
            }
        }
        state.b_e = b_new;
        state.db_e = lo.iter().zip(&hi).map(|(l, h)| h - l).collect();
        pull_clusters(tree, state);
        let previous = residual;
        residual = change / p_emit;
        done = sweep + 1;
        // Links whose factors add up to more than the hemisphere (noisy cluster estimates)
        // would make the sweeps grow without bound: stop rather than return garbage.
        if residual.is_finite()
            && previous.is_finite()
            && sweep > 20
            && residual > previous * 1.5
            && residual > 1.0
        {
            break;
        }
        progress(HierarchyEvent::Sweep(sweeps_before + done, residual));
        // A defect (source given) is small and of either sign: its power alone decides.
        if residual < settings.solve_tolerance
            && (source.is_some() || max_rel < RELATIVE_SWEEP_TOLERANCE)
        {
            break;
        }
    }
    (residual, h_down, done)
}
