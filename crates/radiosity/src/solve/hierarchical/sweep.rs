//! The hierarchical solver's sweeps: Jacobi iterations of gather and push-pull over the links.
//!
//! Role: one sweep gathers every node's irradiance from its links (H_r = sum over r's links of
//! F B_s, in parallel per receiver), pushes it down (clusters parents first, then elements in
//! index order, so a node adds what its ancestors received; a cluster's irradiance goes to
//! all its children alike, the isotropic cluster approximation), sets B = E + rho H at the
//! leaves and pulls B up as area-weighted means, with the range of B over each node's leaves
//! (what the next refinement pass's oracle reads as dB_s).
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
    let leaf_area: f64 = tree
        .elements
        .iter()
        .filter(|e| e.first_child == NONE)
        .map(|e| e.area)
        .sum();
    // Radiosities below this are too dim to matter for the relative test.
    let b_floor = 1e-6 * p_emit / leaf_area.max(1e-300);
    for sweep in 0..settings.max_sweeps.max(1) {
        // Gather.
        let gather = |ls: &Vec<(u32, f32)>| -> DVec3 {
            ls.iter().map(|&(s, f)| state.b(s) * f as f64).sum()
        };
        let g_e: Vec<DVec3> = state.links_e.par_iter().map(gather).collect();
        let g_c: Vec<DVec3> = state.links_c.par_iter().map(gather).collect();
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
        for (i, e) in tree.elements.iter().enumerate() {
            let above = if e.parent == NONE {
                DVec3::ZERO
            } else if e.parent & CLUSTER != 0 {
                h_c[(e.parent & !CLUSTER) as usize]
            } else {
                h_down[e.parent as usize]
            };
            h_down[i] = above + g_e[i];
        }
        // Leaves: B = E + rho H; pull up (children have higher indices).
        let mut change = 0.0;
        // Largest change of a leaf's B relative to its B: the power residual alone could stop
        // the sweeps while a dim region (a room lit through a door gap, with a few per cent of
        // the emitted power) is still far from converged.
        let mut max_rel = 0.0f64;
        let mut b_new = vec![DVec3::ZERO; ne];
        let (mut lo, mut hi) = (vec![0.0f64; ne], vec![0.0f64; ne]);
        for i in (0..ne).rev() {
            let e = &tree.elements[i];
            b_new[i] = if e.first_child == NONE {
                source.map_or_else(|| tree.source(i), |s| s[i]) + e.rho * h_down[i]
            } else {
                let f = e.first_child as usize;
                (f..f + 4)
                    .map(|k| b_new[k] * tree.elements[k].area)
                    .sum::<DVec3>()
                    / e.area
            };
            if e.first_child == NONE {
                lo[i] = b_new[i].max_element();
                hi[i] = lo[i];
            } else {
                let f = e.first_child as usize;
                lo[i] = (f..f + 4).map(|k| lo[k]).fold(f64::INFINITY, f64::min);
                hi[i] = (f..f + 4).map(|k| hi[k]).fold(f64::NEG_INFINITY, f64::max);
            }
            if e.first_child == NONE {
                let d = (b_new[i] - state.b_e[i]).abs().max_element();
                change += d * e.area;
                max_rel = max_rel.max(d / (b_new[i].max_element() + b_floor));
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
