//! The luminaires' first shot in the hierarchical solver: every element's mean illuminance
//! from the point, spot and IES luminaires (`Tree::lum`), which enters the sweeps as the
//! source term pi Ke + rho H_lum (`Tree::source`), and the subdivision of the element trees
//! where that illuminance varies.
//!
//! Links carry light between elements; a point luminaire is no element, so its light would
//! reach a surface only at the resolution the links happen to give it. Before the first
//! refinement pass each root is therefore split (recursively, `split_element`) while the
//! power its constant value would get wrong, luminance(rho (H_max - H_min)) A over its 4 x 4
//! stratified points, exceeds the oracle's link threshold eps (or the light arriving there,
//! luminance(H_max - H_min) A, exceeds the same share of the luminaires' arriving power: the
//! reported illuminance of a black surface needs it too), down to the smallest element
//! area: spot-light pools and the shadow edges of point sources get elements of their own,
//! as the oracle gives them to area lights' shadows. Elements made later by link refinement
//! get their means after each pass ([`shoot_new`]).
//!
//! Inputs: the tree, the luminaires in the run's unit, the occluders' BVH. Outputs: `lum` for
//! every element. Deterministic: each element's points come from its own stream.

use super::tree::{Tree, NONE};
use crate::accel::Bvh;
use crate::sample::{self, stream};
use crate::scene::luminaire::{luminance, Luminaire};
use crate::solve::first_shot;
use glam::DVec3;
use rayon::prelude::*;

/// Stratified points per element side (16 points).
const SIDE: u32 = 4;

/// Element `i`'s mean illuminance from `lums` and the spread (max - min) of its point
/// values (`first_shot::mean_and_spread`, from the element's own stream).
fn evaluate(
    tree: &Tree,
    i: usize,
    lums: &[Luminaire],
    bvh: &Bvh,
    eps: f64,
    seed: u64,
) -> (DVec3, DVec3) {
    let e = &tree.elements[i];
    let mut rng = sample::rng(seed, i, 1, stream::FIRST_SHOT);
    first_shot::mean_and_spread(
        &e.p[..e.n as usize],
        e.normal,
        lums,
        bvh,
        eps,
        SIDE,
        &mut rng,
    )
}

/// Splits the element trees where the luminaires' light varies (see the module doc) and
/// sets `tree.lum` for every element. The thresholds are `tolerance` times the roots' source
/// power (the reflected power an element's constant value may get wrong, as the oracle's
/// link threshold) and times the luminaires' power arriving at the roots (so that a black
/// surface's reported illuminance is right too); `min_area`: no element below it;
/// `max_elements`: the most elements the tree may reach here (the memory budget's share).
/// `eps`: ray-origin offset.
#[allow(clippy::too_many_arguments)]
pub(super) fn pre_split(
    tree: &mut Tree,
    lums: &[Luminaire],
    bvh: &Bvh,
    eps: f64,
    tolerance: f64,
    min_area: f64,
    max_elements: usize,
    seed: u64,
) {
    let evaluate_level = |tree: &Tree, level: &[u32]| -> Vec<(DVec3, DVec3)> {
        level
            .par_iter()
            .map(|&i| evaluate(tree, i as usize, lums, bvh, eps, seed))
            .collect()
    };
    // The roots first: their first shot gives the powers the thresholds are shares of.
    let mut level: Vec<u32> = (0..tree.elements.len() as u32).collect();
    let mut values = evaluate_level(tree, &level);
    tree.lum = values.iter().map(|v| v.0).collect();
    let roots = 0..tree.elements.len();
    let source: DVec3 = roots
        .clone()
        .map(|i| tree.source(i) * tree.elements[i].area)
        .sum();
    let arriving: DVec3 = roots.map(|i| tree.lum[i] * tree.elements[i].area).sum();
    let power_eps = tolerance * source.max_element().max(1e-300);
    let arriving_eps = tolerance * luminance(arriving).max(1e-300);
    // Level by level: evaluate the level in parallel, then split sequentially (children are
    // appended in order, so the result does not depend on the thread count).
    loop {
        let mut next = Vec::new();
        for (&i, &(mean, spread)) in level.iter().zip(&values) {
            tree.lum[i as usize] = mean;
            let e = &tree.elements[i as usize];
            // The reflected power a constant value gets wrong (what the transport sees), and
            // the arriving power (what the irradiance reported for the surface sees, also
            // on black surfaces).
            let reflected = luminance(e.rho * spread) * e.area;
            let arriving = luminance(spread) * e.area;
            if (reflected > power_eps || arriving > arriving_eps)
                && e.area * 0.25 >= min_area
                && e.first_child == NONE
                && tree.elements.len() + 4 <= max_elements
            {
                tree.split_element(i);
                let f = tree.elements[i as usize].first_child;
                next.extend(f..f + 4);
            }
        }
        tree.lum.resize(tree.elements.len(), DVec3::ZERO);
        if next.is_empty() {
            break;
        }
        level = next;
        values = evaluate_level(tree, &level);
    }
}

/// Sets `tree.lum` for the elements made since the last call (by link refinement).
pub(super) fn shoot_new(tree: &mut Tree, lums: &[Luminaire], bvh: &Bvh, eps: f64, seed: u64) {
    let start = tree.lum.len();
    let new: Vec<DVec3> = (start..tree.elements.len())
        .into_par_iter()
        .map(|i| evaluate(tree, i, lums, bvh, eps, seed).0)
        .collect();
    tree.lum.extend(new);
}
