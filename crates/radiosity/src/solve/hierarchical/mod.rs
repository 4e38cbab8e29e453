//! Hierarchical radiosity with clustering.
//!
//! Method: Hanrahan, Salzman & Aupperle 1991 ("A rapid hierarchical radiosity algorithm"):
//! every input primitive (the quads and triangles of the scene's polygons) is the root of an
//! element tree (quadtree in the quad's parameter square, 4-way midpoint split of triangles);
//! energy moves along *links* between nodes of these trees, and a link is refined (its larger
//! end split) until an error oracle accepts it. Clustering (Smits, Arvo & Greenberg 1994;
//! Sillion 1995): the roots are leaves of a binary volume hierarchy of *clusters*, and linking
//! starts from the root cluster's link to itself, so a scene of many small primitives never
//! starts from n^2 links.
//!
//! - Oracle (BF refinement with a variation bound): a link from source s to receiver r is
//!   refined while `A_r (B_s (F_max - F_min) + F_max dB_s) > eps`, `eps = tolerance x
//!   P_emitted`: what pushing one irradiance to all of r, from one mean radiosity of s, can
//!   get wrong. F_max and F_min are the unoccluded point-to-polygon factors at r's centroid and
//!   near its corners (element pairs) or a bound from the boxes' closest distance (links with
//!   a cluster); dB_s is the range of B over s's leaves (0 in the first pass). Visibility
//!   variance: a link whose shadow rays disagree (a shadow boundary crosses it) is refined
//!   while it carries more than `eps / 8`, splitting its larger end (the hidden part of a
//!   source is usually its dark part); from an emitting element, more than `eps / 32`
//!   (`DIRECT_SHADOW_WEIGHT`: direct light's shadows are the sharpest edges, and a leaf
//!   across one shows its mean on both sides). Contact: element pairs where one straddles the other's
//!   plane (a box on a floor) likewise. Element pairs whose 4 + 16 shadow rays are all blocked
//!   are dropped.
//! - Link form factors: element to element, the analytic point-to-polygon factor (Baum et al.
//!   1989) at 2 x 2 points of the receiver, each times its visibility from four shadow rays to
//!   stratified points of the part of the source in front of the receiver, weighted by the
//!   kernel cos cos / r^2 (a large source's near and far parts count as they contribute); with
//!   a cluster at either end, a 4-sample Monte
//!   Carlo estimate over area-uniform point pairs, each sample the disk form factor of its
//!   share of the source, `(A_s / 4) cos cos / (pi r^2 + A_s / 4)`, with one shadow ray per
//!   pair (the oracle keeps these links far-field, where the disk form is exact).
//! - Solution: Jacobi sweeps of gather (H_r = sum over r's links of F B_s) and push-pull
//!   (irradiance pushed down to the leaves, where B = E + rho H; B pulled up as area-weighted
//!   means). A cluster receiver's irradiance goes to all its elements alike (the isotropic
//!   cluster approximation; the oracle bounds the power such links carry).
//! - Passes: the first refinement uses estimates (emission plus an ambient term
//!   `rho P_emitted / (A_total (1 - rho_mean))`), the second re-checks every link with the
//!   solved B; each is followed by sweeps to the solver tolerance.
//!
//! - Two-sided (`mesh.two_sided`): every primitive also gets a back twin (`tree.rs`), a root
//!   of its own with the front's corners reversed, its normal flipped, and the same material
//!   and emission (what `PatchMesh::make_two_sided` gives a back patch, so this and the patch
//!   solvers' two-sided runs solve the same problem), linked and refined like any other node.
//!   The fronts and the twins have a cluster hierarchy each, under one root cluster: a cluster
//!   holding an element and its twin would give the twin, facing away, half of what reaches
//!   the element (the isotropic cluster approximation; measured: a tiled floor 23 % dark).
//!   Visibility uses the one BVH of the scene's faces: a shadow ray starts off the surface
//!   along the element's own normal, so a twin's rays leave from its side of the plane and its
//!   coincident front face does not block them; a front and its twin lie in each other's
//!   plane, so the oracle drops their pair as one behind the other.
//!
//! Settings: `tolerance` (oracle, share of the emitted power per link), `min_area` (elements
//! are not split below it), the memory budget, the seed of the stratified jitter.
//! Deterministic and thread-count independent: decisions are pure functions of the node pair
//! and the seed, and nodes are created sequentially in a fixed order.
//!
//! Memory budget: an invariant, not a check between passes. Every allocation that grows with
//! the refinement is checked against it before it is made (`budget.rs`), with the sweeps' and
//! the output's working set charged per element in advance; an attempt that would pass it
//! stops at once and the solver restarts at a coarser tolerance (`HierarchyEvent::Coarsen`,
//! which front ends show as a warning), or gives up with `HierarchyError::Memory` (naming
//! `memory_budget_bytes`) when even tolerance 0.5, or the scene's primitives alone, do not
//! fit. The counting only decides when to stop: below the budget the result is the same as
//! without it.
//!
//! Output: the leaves (as patches for `mesh::from_patches`) with B and H, and statistics.
//! Two-sided, the leaves of each front tree and its twin's are merged (the finer side's
//! split wins; the coarser side's B and H are copied to the pieces), so that the output is the
//! fronts, then their back sides in the same order: `into_mesh` makes the mesh two-sided with
//! `PatchMesh::make_two_sided`, and everything downstream sees the same two-sided mesh as with
//! the patch solvers.
//!
//! Files, one role each: `tree.rs` (primitives, element trees, the cluster hierarchy, points
//! on nodes), `oracle.rs` (form-factor estimates and refinement decisions), `refine.rs` (the
//! candidates of a pass and the level-by-level link refinement), `budget.rs` (the memory
//! budget's counting, checked growth and the coarsening step), `sweep.rs` (gather and
//! push-pull sweeps); this file holds the settings, statistics, events and errors, the
//! per-node state, and `solve`, which runs the passes and collects the leaves.

mod budget;
mod lights;
mod oracle;
mod refine;
mod sweep;
mod tree;

use crate::accel::Bvh;
use crate::mesh::{PatchMesh, RawPatch};
use crate::scene::luminaire::Luminaire;
use crate::scene::Scene;
use crate::solve::Solution;
use budget::{
    Budget, OverBudget, Splits, ALLOC_OVERHEAD, CORRECTION_PER_ELEMENT, CORRECTION_PER_LEAF,
    LINK_BYTES,
};
use glam::{DVec2, DVec3};
use refine::Limits;
use serde::{Deserialize, Serialize};
use tree::{memory, Tree, CLUSTER, NONE};

/// Default of [`HierarchySettings::dark_floor`]: 0.001 (1 turns it off). Measured
/// (`docs/comparison.md`, "The Veach door's links and dark receivers" and "A mean-preserving
/// smooth reconstruction"): on the Veach door (seed 2, the links alone, no corrections: the
/// image mean against the path tracer) 1 +28.6 %, 0.01 +9.4 %, 0.001 +4.5 %, for 32,202,
/// 32,964 and 34,023 leaves; the default render with its two corrections, seeds 1-8, -2.63 %
/// (sd 1.0 %) at 1 and -0.81 % (sd 1.6 %) at 0.001, at 1.1x the time. On the slot rooms of
/// `tests/hierarchical.rs` it once made the smooth display +4.8 -> +9.6 % and the default
/// render +1.0 -> +3.6 %, while the leaves' own values stayed within 0.5 %: the node
/// averages were not mean-preserving; with `mesh::SmoothField` the smooth display reads
/// -0.33 % and the default render +0.09 % there at 0.001.
pub const DARK_FLOOR: f64 = 0.001;

/// Settings of the hierarchical solver.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HierarchySettings {
    /// Oracle tolerance: largest power a link may carry, as a share of the emitted power.
    pub tolerance: f64,
    /// Smallest element area (scene units^2); 0 means total area x 1e-6.
    pub min_area: f64,
    /// Stop the sweeps when the changed power is below this share of the emitted power.
    pub solve_tolerance: f64,
    /// Most sweeps per pass.
    pub max_sweeps: usize,
    /// Refinement passes (the first uses estimated B, later ones the solved B).
    pub passes: usize,
    /// Ray-cast corrections after the passes (`HierarchySolution::into_mesh`): each gathers
    /// the leaves' irradiance by ray casting and solves the defect on the links (0: off).
    pub gather_corrections: usize,
    /// Dark receivers' share of the tolerance: from the second pass on, a link into a node
    /// whose reflected radiosity B - E is below the scene's mean (B - E)_mean may carry at
    /// most `tolerance` x emitted power x (B_r - E_r) / (B - E)_mean, but not less than this
    /// share of it (1: the same absolute bound everywhere). The bound on a link's power is a
    /// bound on its receiver's absolute error; a room lit only indirectly (through a door
    /// ajar) receives a small share of the power, so there the absolute bound allows relative
    /// errors many times those of the lit rooms, and they add up in one direction. See
    /// `refine::Limits::eps_at`.
    pub dark_floor: f64,
}

impl Default for HierarchySettings {
    fn default() -> Self {
        HierarchySettings {
            tolerance: 1e-4,
            min_area: 0.0,
            solve_tolerance: 1e-4,
            max_sweeps: 200,
            passes: 6,
            gather_corrections: 2,
            dark_floor: DARK_FLOOR,
        }
    }
}

/// What the solver did.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct HierarchyStats {
    /// Element tree nodes (roots included).
    pub elements: usize,
    /// Leaf elements (what the image and the glTF show).
    pub leaves: usize,
    /// Clusters.
    pub clusters: usize,
    /// Links in the final solution.
    pub links: usize,
    /// Shadow rays cast (refinement and link form factors).
    pub shadow_rays: u64,
    /// Peak memory of elements, clusters and links, bytes (estimated from their sizes; the
    /// budget itself counts more: capacities, transient lists and the sweeps' buffers).
    pub peak_bytes: u64,
    /// Oracle tolerance actually used (raised if the memory budget required it).
    pub tolerance: f64,
    /// Sweeps over all passes.
    pub sweeps: usize,
    /// Seconds spent linking and refining.
    pub refine_s: f64,
    /// Seconds spent in sweeps.
    pub sweep_s: f64,
    /// The ray-cast corrections were asked for but did not fit the memory budget beside the
    /// solver's state (the solution is the links' alone).
    #[serde(default)]
    pub corrections_skipped: bool,
}

/// The solution on the leaves.
pub struct HierarchySolution {
    /// Leaf elements as patches, in output order; two-sided, the front sides only: the leaves
    /// of each front tree and its twin's together (where one side is split finer, the other
    /// side's leaf is split with it, its value copied), whose back sides `into_mesh` adds
    /// with `PatchMesh::make_two_sided`.
    pub(crate) leaves: Vec<RawPatch>,
    /// Radiosity B per output patch, W/m^2 (two-sided: the fronts, then their back sides in
    /// the same order).
    pub radiosity: Vec<DVec3>,
    /// Irradiance H per output patch, W/m^2 (as `radiosity`).
    pub irradiance: Vec<DVec3>,
    /// Whether the leaves have back sides (the solve was two-sided).
    pub two_sided: bool,
    /// Residual of the last sweep, share of the emitted power.
    pub residual: f64,
    /// Power leaving all leaves minus power arriving at their fronts: what escaped or reached
    /// back sides, W.
    pub lost_w: DVec3,
    /// Statistics.
    pub stats: HierarchyStats,
    /// Typical leaf edge (for the node anchoring grid).
    pub typical_edge: f64,
    /// The element tree and links, kept for the ray-cast corrections (None when they do not
    /// fit the memory budget).
    kept: Option<Kept>,
}

/// What the corrections need of the solve: the tree, its links and B, the leaves' element
/// indices (in output order), the settings and the emitted power.
struct Kept {
    tree: Tree,
    state: State,
    /// The tree leaf behind each output patch (one-sided: one to one, in element order).
    patch_leaf: Vec<u32>,
    settings: HierarchySettings,
    p_emit: f64,
}

/// One ray-cast gather over a solution on the leaves' mesh: per patch (leaf), the irradiance
/// H (direct and reflected light) and the share of its gather rays that hit nothing or a
/// back side.
pub type Gather<'a> =
    &'a dyn Fn(&PatchMesh, &Solution, usize) -> Vec<crate::render::regather::Gathered>;

impl Kept {
    /// One defect correction. With the ray-cast irradiance `h_ray` of the current B, the
    /// residual r = E + rho H_ray - B is what the links' transport got wrong; the correction
    /// d solves (I - rho T) d = r on the links (T: gather and push-pull, as the sweeps), so
    /// that one gather corrects every bounce, not only the last: B <- B + d, H <- H + H_d.
    /// A fixed point is a solution of B = E + rho T_ray B; each correction shrinks the error
    /// by about rho |T_ray - T|, the links' own error (a few per cent), where a plain ray-cast
    /// Jacobi step would shrink it only by rho. Reflected radiosity stays >= 0 (noise).
    /// Returns (B, H) per leaf, with B = E + rho H (H = H_ray + H_d).
    fn correct(&mut self, h_ray: &[DVec3], area: &[f64]) -> (Vec<DVec3>, Vec<DVec3>) {
        let (tree, state) = (&self.tree, &mut self.state);
        let ne = tree.elements.len();
        // Per tree leaf, the area-weighted mean of the gathered H over the patches it stands
        // behind (one patch one-sided; two-sided, a leaf may cover several).
        let (mut h_sum, mut a_sum) = (vec![DVec3::ZERO; ne], vec![0.0f64; ne]);
        for ((&i, h), a) in self.patch_leaf.iter().zip(h_ray).zip(area) {
            h_sum[i as usize] += *h * *a;
            a_sum[i as usize] += *a;
        }
        let h_leaf: Vec<DVec3> = h_sum
            .iter()
            .zip(&a_sum)
            .map(|(h, a)| if *a > 0.0 { *h / *a } else { DVec3::ZERO })
            .collect();
        let mut source = vec![DVec3::ZERO; ne];
        for (i, e) in tree.elements.iter().enumerate() {
            if a_sum[i] > 0.0 {
                source[i] = tree.emission(i) + e.rho * h_leaf[i] - state.b_e[i];
            }
        }
        let b_saved = std::mem::take(&mut state.b_e);
        // The correction's own solve starts from d = r (the first Jacobi term).
        state.b_e = source.clone();
        sweep::pull_elements(tree, &mut state.b_e);
        sweep::pull_clusters(tree, state);
        let settings = HierarchySettings {
            max_sweeps: self.settings.max_sweeps.min(60),
            ..self.settings
        };
        let (_, h_d, _) = sweep::sweeps_with(
            tree,
            state,
            &settings,
            self.p_emit,
            0,
            Some(&source),
            &|_| {},
        );
        let d = std::mem::replace(&mut state.b_e, b_saved);
        let (mut b, mut h) = (
            Vec::with_capacity(h_ray.len()),
            Vec::with_capacity(h_ray.len()),
        );
        for i in 0..tree.elements.len() {
            if a_sum[i] > 0.0 {
                state.b_e[i] = (state.b_e[i] + d[i]).max(tree.emission(i));
            }
        }
        for &i in &self.patch_leaf {
            let i = i as usize;
            b.push(state.b_e[i]);
            // B + d = E + rho (H_ray + H_d): the irradiance that goes with the new B.
            h.push((h_leaf[i] + h_d[i]).max(DVec3::ZERO));
        }
        sweep::pull_elements(tree, &mut state.b_e);
        sweep::pull_clusters(tree, state);
        (b, h)
    }
}

impl HierarchySolution {
    /// The leaves as an ordinary patch mesh (welded, T-junctions anchored, as
    /// `mesh::discretize` makes them) and the solution on it, so everything downstream
    /// (rendering, probes, export) works on the hierarchical solution as on any other.
    /// `scene` is the scene that was solved. Two-sided, the mesh is the front leaves' made
    /// two-sided by `PatchMesh::make_two_sided`, as the patch solvers' two-sided mesh is.
    ///
    /// `gather`, when given, runs the `gather_corrections` ray-cast corrections on that mesh
    /// (see `Kept::correct`); the power bookkeeping then
    /// comes from the last gather (escaped: each leaf's B A times the share of its gather
    /// rays that found no front side).
    pub fn into_mesh(
        self,
        scene: &Scene,
        gather: Option<Gather>,
    ) -> crate::Result<(PatchMesh, Solution, HierarchyStats)> {
        let leaves = self.leaves.len();
        let kept = self.kept;
        let mut mesh = crate::mesh::from_patches(scene, self.leaves, self.typical_edge);
        if mesh.patches.len() != leaves {
            return Err(crate::Error::Setting(format!(
                "internal: {} of {leaves} leaf elements were degenerate",
                leaves - mesh.patches.len()
            )));
        }
        if self.two_sided {
            mesh.make_two_sided();
        }
        let solution = Solution {
            radiosity: self.radiosity,
            irradiance: self.irradiance,
            iterations: self.stats.sweeps,
            residual: self.residual,
            escaped_w: self.lost_w,
            back_absorbed_w: DVec3::ZERO,
            unshot_w: DVec3::ZERO,
            ambient: DVec3::ZERO,
        };
        let mut solution = solution;
        if let (Some(gather), Some(mut kept)) = (gather, kept) {
            for k in 0..kept.settings.gather_corrections {
                let g = gather(&mesh, &solution, k);
                let h_ray: Vec<DVec3> = g.iter().map(|x| x.h).collect();
                let area: Vec<f64> = mesh.patches.iter().map(|p| p.area).collect();
                let (b, h) = kept.correct(&h_ray, &area);
                solution.escaped_w = b
                    .iter()
                    .zip(&g)
                    .zip(&mesh.patches)
                    .map(|((b, g), p)| *b * p.area * g.missed)
                    .sum();
                solution.radiosity = b;
                solution.irradiance = h;
                // Where a leaf lies partly inside a closed object (a floor under a box), its
                // value is the mean over its exposed part and the hidden part: the smooth
                // reconstruction weighs it by its exposed area (`PatchMesh::exposure`).
                mesh.exposure = if g.iter().all(|x| x.exposed >= 1.0) {
                    Vec::new()
                } else {
                    g.iter().map(|x| x.exposed as f32).collect()
                };
            }
        }
        Ok((mesh, solution, self.stats))
    }
}

/// Progress of the hierarchical solver.
pub enum HierarchyEvent {
    /// Refinement pass `pass` processed a level: candidates left, links so far.
    Refine {
        /// Pass (1-based).
        pass: usize,
        /// Candidate pairs still to decide.
        pending: usize,
        /// Links accepted so far.
        links: usize,
        /// Elements so far.
        elements: usize,
    },
    /// A sweep and its residual.
    Sweep(usize, f64),
    /// Not enough memory at the tolerance tried: restarting at this one (at least twice as
    /// coarse).
    Coarsen(f64),
}

/// Per-node state of the solution.
struct State {
    /// B per element and per cluster.
    b_e: Vec<DVec3>,
    b_c: Vec<DVec3>,
    /// Range (max - min, largest channel) of B over the leaves below each element / cluster.
    db_e: Vec<f64>,
    db_c: Vec<f64>,
    /// Links per receiving element / cluster: (source, F).
    links_e: Vec<Vec<(u32, f32)>>,
    links_c: Vec<Vec<(u32, f32)>>,
    /// Bytes of the link lists' heap blocks (capacities and block overhead), for the budget.
    link_bytes: u64,
}

impl State {
    /// Hints the CPU to load `node`'s B ([`crate::prefetch`]; changes nothing).
    fn prefetch_b(&self, node: u32) {
        let b = if node & CLUSTER != 0 {
            self.b_c.get((node & !CLUSTER) as usize)
        } else {
            self.b_e.get(node as usize)
        };
        if let Some(b) = b {
            crate::prefetch::lines(b);
        }
    }
    fn b(&self, node: u32) -> DVec3 {
        if node & CLUSTER != 0 {
            self.b_c[(node & !CLUSTER) as usize]
        } else {
            self.b_e[node as usize]
        }
    }
    fn db(&self, node: u32) -> f64 {
        if node & CLUSTER != 0 {
            self.db_c[(node & !CLUSTER) as usize]
        } else {
            self.db_e.get(node as usize).copied().unwrap_or(0.0)
        }
    }
    fn link_count(&self) -> usize {
        self.links_e.iter().map(Vec::len).sum::<usize>()
            + self.links_c.iter().map(Vec::len).sum::<usize>()
    }
    /// Adds a link to r's list; a list that must grow does so only if `used` bytes (what the
    /// attempt holds) plus the growth fit `limit`.
    fn push_link(
        &mut self,
        r: u32,
        s: u32,
        f: f32,
        used: u64,
        limit: u64,
    ) -> Result<(), OverBudget> {
        let list = if r & CLUSTER != 0 {
            &mut self.links_c[(r & !CLUSTER) as usize]
        } else {
            &mut self.links_e[r as usize]
        };
        let cap = list.capacity();
        if list.len() == cap {
            // Doubling, as `Vec::push` would, but counted and asked for fallibly.
            let new_cap = (2 * cap).max(4);
            let block = if cap == 0 { ALLOC_OVERHEAD } else { 0 };
            let bytes = (new_cap - cap) as u64 * LINK_BYTES + block;
            if used.saturating_add(bytes) > limit {
                return Err(OverBudget);
            }
            list.try_reserve_exact(new_cap - list.len())
                .map_err(|_| OverBudget)?;
            self.link_bytes += (list.capacity() - cap) as u64 * LINK_BYTES + block;
        }
        list.push((s, f));
        Ok(())
    }
}

/// Why the solver gave up.
pub enum HierarchyError {
    /// Even the coarsest tolerance (0.5), or the scene before any refinement, does not fit the
    /// budget; the message names `memory_budget_bytes`.
    Memory(String),
}

/// Solves `scene` (validated) hierarchically; `two_sided`: both sides of every primitive
/// reflect (and emit, where it emits), each side an element tree of its own. `luminaires`:
/// the scene's point, spot and IES luminaires in the run's unit
/// (`scene::luminaire::in_run_units`), shot to the elements first (`lights`).
#[allow(clippy::too_many_arguments)]
pub fn solve(
    scene: &Scene,
    luminaires: &[Luminaire],
    bvh: &Bvh,
    settings: &HierarchySettings,
    two_sided: bool,
    seed: u64,
    memory_budget: u64,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> Result<HierarchySolution, HierarchyError> {
    let mut tolerance = settings.tolerance;
    loop {
        match attempt(
            scene,
            luminaires,
            bvh,
            settings,
            two_sided,
            tolerance,
            seed,
            memory_budget,
            progress,
        ) {
            Ok(s) => return Ok(s),
            Err(Failed::Fixed(bytes)) => {
                return Err(HierarchyError::Memory(format!(
                    "the scene's primitives, textures and clusters alone need {:.2} GiB, over the memory budget of {:.2} GiB; raise `memory_budget_bytes`",
                    bytes as f64 / (1u64 << 30) as f64,
                    memory_budget as f64 / (1u64 << 30) as f64
                )))
            }
            Err(Failed::Coarsen(factor)) => {
                // The coarsest tolerance tried is 0.5 (a link may carry half the emitted
                // power): a jump past it tries 0.5 itself once.
                if tolerance >= 0.5 {
                    return Err(HierarchyError::Memory(format!(
                        "the scene does not fit the memory budget of {:.2} GiB even at tolerance 0.5; raise `memory_budget_bytes`",
                        memory_budget as f64 / (1u64 << 30) as f64
                    )));
                }
                tolerance = (tolerance * factor).min(0.5);
                progress(HierarchyEvent::Coarsen(tolerance));
            }
        }
    }
}

/// Why an attempt stopped.
enum Failed {
    /// Over the budget while refining: retry with the tolerance times this factor.
    Coarsen(f64),
    /// Over the budget before any refinement (these bytes): no tolerance helps.
    Fixed(u64),
}

/// One solve at oracle `tolerance`: the passes of refinement and sweeps, then the leaves.
/// `Failed` before an allocation would pass the memory budget.
#[allow(clippy::too_many_arguments)]
fn attempt(
    scene: &Scene,
    luminaires: &[Luminaire],
    bvh: &Bvh,
    settings: &HierarchySettings,
    two_sided: bool,
    tolerance: f64,
    seed: u64,
    memory_budget: u64,
    progress: &(dyn Fn(HierarchyEvent) + Sync),
) -> Result<HierarchySolution, Failed> {
    let mut tree = Tree::build(scene, two_sided);
    let (lo, hi) = scene.bounds();
    let scale = (hi - lo).length();
    let total_area: f64 = tree.elements.iter().map(|e| e.area).sum();
    // The scene's area (the front roots'): what the default smallest element is a share of,
    // so that two-sidedness does not coarsen it.
    let front_area: f64 = tree
        .elements
        .iter()
        .filter(|e| !tree.prims.is_back(e.prim))
        .map(|e| e.area)
        .sum();
    let min_area = if settings.min_area > 0.0 {
        settings.min_area
    } else {
        front_area * 1e-6
    };
    let rho_mean: DVec3 =
        tree.elements.iter().map(|e| e.rho * e.area).sum::<DVec3>() / total_area.max(1e-300);
    let ray_eps = 1e-5 * scale;
    if !luminaires.is_empty() {
        // The trees split where the luminaires' light varies (`lights`).
        let max_elements =
            ((memory_budget / 2 / CORRECTION_PER_LEAF.max(1)) as usize).max(tree.elements.len());
        lights::pre_split(
            &mut tree,
            luminaires,
            bvh,
            ray_eps,
            tolerance,
            min_area,
            max_elements,
            seed,
        );
    }
    // Over the leaves (without luminaires every element is a root and a leaf here).
    let emitted: DVec3 = (0..tree.elements.len())
        .filter(|&i| tree.elements[i].first_child == NONE)
        .map(|i| tree.source(i) * tree.elements[i].area)
        .sum();
    let p_emit = emitted.max_element().max(1e-300);
    let eps = tolerance * p_emit;
    // Ambient estimate of the irradiance for the first pass's oracle.
    let ambient_h =
        emitted / total_area.max(1e-300) / (DVec3::ONE - rho_mean).max(DVec3::splat(1e-3));

    let mut state = State {
        b_e: (0..tree.elements.len())
            .map(|i| tree.source(i) + tree.elements[i].rho * ambient_h)
            .collect(),
        b_c: Vec::new(),
        db_e: vec![0.0; tree.elements.len()],
        db_c: Vec::new(),
        links_e: vec![Vec::new(); tree.elements.len()],
        links_c: Vec::new(),
        link_bytes: 0,
    };
    state.b_c = vec![DVec3::ZERO; tree.clusters.len()];
    state.db_c = vec![0.0; tree.clusters.len()];
    state.links_c = vec![Vec::new(); tree.clusters.len()];
    sweep::pull_clusters(&tree, &mut state);
    let budget = Budget::new(memory_budget, &tree);
    let base = budget.used(&tree, &state);
    if budget.check(base).is_err() {
        return Err(Failed::Fixed(base));
    }
    let mut splits = Splits::new();

    let mut stats = HierarchyStats {
        tolerance,
        ..HierarchyStats::default()
    };
    let mut limits = Limits {
        bvh,
        scale,
        seed,
        eps,
        min_area,
        b_mean: 0.0,
        dark_floor: settings.dark_floor,
    };
    let mut peak = 0u64;
    let mut residual = 0.0;
    let mut h_leaf = Vec::new();
    // The area-weighted mean emission over the roots (what the dark receivers' bound takes
    // off the root cluster's mean B; the same every pass).
    let e_mean = if settings.dark_floor < 1.0 && tree.root_cluster != NONE {
        let (mut ea, mut a) = (DVec3::ZERO, 0.0);
        for &i in &tree.order {
            let area = tree.elements[i as usize].area;
            ea += tree.emission(i as usize) * area;
            a += area;
        }
        Some(ea / a.max(1e-300))
    } else {
        None
    };
    for pass in 1..=settings.passes.max(1) {
        let t = std::time::Instant::now();
        // The scene's mean reflected radiosity B - E (area-weighted over everything), once
        // there is a solved B to read it from.
        limits.b_mean = match e_mean {
            Some(e) if pass > 1 => (state.b(tree.root_cluster) - e).max_element().max(0.0),
            _ => 0.0,
        };
        let pending = match refine::candidates(&tree, &mut state, pass, &limits, &budget) {
            Ok(p) => p,
            Err(_) => return Err(Failed::Coarsen(splits.coarsen_factor())),
        };
        // Converged: no link needs refining with the solved B.
        if pass > 1 && pending.is_empty() {
            break;
        }
        let pass_peak = match refine::refine(
            &mut tree,
            &mut state,
            pending,
            pass,
            &limits,
            &budget,
            &mut stats,
            &mut splits,
            progress,
        ) {
            Ok(p) => p,
            Err(_) => return Err(Failed::Coarsen(splits.coarsen_factor())),
        };
        peak = peak.max(pass_peak);
        if !luminaires.is_empty() {
            lights::shoot_new(&mut tree, luminaires, bvh, ray_eps, seed);
        }
        stats.refine_s += t.elapsed().as_secs_f64();

        // Sweeps.
        let t = std::time::Instant::now();
        let (res, h, sweeps) =
            sweep::sweeps(&tree, &mut state, settings, p_emit, stats.sweeps, progress);
        residual = res;
        h_leaf = h;
        stats.sweeps += sweeps;
        stats.sweep_s += t.elapsed().as_secs_f64();
    }

    let (mut out, patch_leaf) = if two_sided {
        two_sided_output(&tree, &state, &h_leaf, stats, peak, residual, scale)
    } else {
        one_sided_output(&tree, &state, &h_leaf, stats, peak, residual, scale)
    };
    // The corrections keep the tree and links alive beside the leaves' mesh and the gather's
    // view: only when that fits the budget too.
    let correction_bytes = (patch_leaf.len() as u64)
        .saturating_mul(CORRECTION_PER_LEAF)
        .saturating_add((tree.elements.len() as u64).saturating_mul(CORRECTION_PER_ELEMENT));
    let fits = budget
        .check(budget.used(&tree, &state).saturating_add(correction_bytes))
        .is_ok();
    out.stats.corrections_skipped = settings.gather_corrections > 0 && !fits;
    out.kept = fits.then_some(Kept {
        tree,
        state,
        patch_leaf,
        settings: *settings,
        p_emit,
    });
    Ok(out)
}

/// The output of a one-sided solve: the leaves in element order, each its own patch; and the
/// tree leaf behind each patch (itself).
fn one_sided_output(
    tree: &Tree,
    state: &State,
    h_leaf: &[DVec3],
    mut stats: HierarchyStats,
    peak: u64,
    residual: f64,
    scale: f64,
) -> (HierarchySolution, Vec<u32>) {
    // Leaves in element order, in vectors of their exact size (the budget counted them so).
    let n_leaves = tree
        .elements
        .iter()
        .filter(|e| e.first_child == NONE)
        .count();
    let mut leaves = Vec::with_capacity(n_leaves);
    let mut radiosity = Vec::with_capacity(n_leaves);
    let mut irradiance = Vec::with_capacity(n_leaves);
    let mut leaf_elements = Vec::with_capacity(n_leaves);
    let mut edges = Vec::with_capacity(n_leaves);
    let (mut out_power, mut in_power) = (DVec3::ZERO, DVec3::ZERO);
    for (i, e) in tree.elements.iter().enumerate() {
        if e.first_child != NONE {
            continue;
        }
        let n = e.n as usize;
        let uv: Option<Vec<DVec2>> = (0..n).map(|k| tree.prims.uv_at(e.prim, e.dom[k])).collect();
        leaves.push(RawPatch {
            p: e.p[..n].to_vec(),
            uv,
            polygon: tree.prims.polygon[e.prim as usize],
        });
        radiosity.push(state.b_e[i]);
        // The links' irradiance and the luminaires' first shot.
        irradiance.push(h_leaf[i] + tree.lum_at(i));
        leaf_elements.push(i as u32);
        out_power += state.b_e[i] * e.area;
        // The bookkeeping is of the links' light.
        in_power += h_leaf[i] * e.area;
        edges.push(e.area.sqrt());
    }
    edges.sort_by(f64::total_cmp);
    let typical_edge = edges.get(edges.len() / 2).copied().unwrap_or(scale * 0.01);
    stats.elements = tree.elements.len();
    stats.leaves = leaves.len();
    stats.clusters = tree.clusters.len();
    stats.links = state.link_count();
    stats.peak_bytes = peak.max(memory(tree, stats.links));
    (
        HierarchySolution {
            leaves,
            radiosity,
            irradiance,
            residual,
            lost_w: (out_power - in_power).max(DVec3::ZERO),
            stats,
            typical_edge,
            two_sided: false,
            kept: None,
        },
        leaf_elements,
    )
}

/// The output of a two-sided solve: per front root, the leaves of its tree and of its twin's
/// together (`common_leaves`), each with the B and H of the front leaf and of the twin leaf
/// that cover it; the fronts first, then the back sides in the same order (what
/// `into_mesh`'s `make_two_sided` expects), and the tree leaf behind each patch (a leaf may
/// stand behind several where the other side is split finer). The power bookkeeping is over
/// the tree's leaves, both sides, as one-sided.
fn two_sided_output(
    tree: &Tree,
    state: &State,
    h_leaf: &[DVec3],
    mut stats: HierarchyStats,
    peak: u64,
    residual: f64,
    scale: f64,
) -> (HierarchySolution, Vec<u32>) {
    let (mut out_power, mut in_power) = (DVec3::ZERO, DVec3::ZERO);
    for (i, e) in tree.elements.iter().enumerate() {
        if e.first_child == NONE {
            out_power += state.b_e[i] * e.area;
            in_power += h_leaf[i] * e.area;
        }
    }
    // Roots are the first elements, the twins' after all the fronts'.
    let half = tree.order.len() / 2;
    let mut common = Vec::new();
    for k in 0..half as u32 {
        common_leaves(tree, k, true, k + half as u32, true, &mut common);
    }
    let n = common.len();
    let mut leaves = Vec::with_capacity(n);
    let mut radiosity = Vec::with_capacity(2 * n);
    let mut irradiance = Vec::with_capacity(2 * n);
    let mut edges = Vec::with_capacity(n);
    for &(f, t, exact) in &common {
        let g = &tree.elements[exact as usize];
        let m = g.n as usize;
        // The corners in the front's order: a twin's reversed back.
        let mut p = g.p[..m].to_vec();
        if exact == t {
            p.reverse();
        }
        let prim = tree.elements[f as usize].prim;
        let uv: Option<Vec<DVec2>> = (0..m).map(|k| tree.prims.uv_at(prim, g.dom[k])).collect();
        leaves.push(RawPatch {
            p,
            uv,
            polygon: tree.prims.polygon[prim as usize],
        });
        radiosity.push(state.b_e[f as usize]);
        irradiance.push(h_leaf[f as usize] + tree.lum_at(f as usize));
        edges.push(g.area.sqrt());
    }
    for &(_, t, _) in &common {
        radiosity.push(state.b_e[t as usize]);
        irradiance.push(h_leaf[t as usize] + tree.lum_at(t as usize));
    }
    // The tree leaf behind each output patch: fronts, then back sides.
    let patch_leaf: Vec<u32> = common
        .iter()
        .map(|c| c.0)
        .chain(common.iter().map(|c| c.1))
        .collect();
    edges.sort_by(f64::total_cmp);
    let typical_edge = edges.get(edges.len() / 2).copied().unwrap_or(scale * 0.01);
    stats.elements = tree.elements.len();
    stats.leaves = radiosity.len();
    stats.clusters = tree.clusters.len();
    stats.links = state.link_count();
    stats.peak_bytes = peak.max(memory(tree, stats.links));
    (
        HierarchySolution {
            leaves,
            radiosity,
            irradiance,
            residual,
            lost_w: (out_power - in_power).max(DVec3::ZERO),
            stats,
            typical_edge,
            two_sided: true,
            kept: None,
        },
        patch_leaf,
    )
}

/// The leaves of front element `f`'s tree and twin element `t`'s together, depth first, as
/// (front leaf, twin leaf, the element whose domain the leaf is): `f` and `t` cover the same
/// domain, and `f_exact` / `t_exact` say whether each is that domain itself (else it is the
/// leaf above it). A twin's children cover its front's children's domains in the same order
/// (`Element::dom`), so the walk descends both trees at once; where only one side is split,
/// the other side's leaf covers all its children.
fn common_leaves(
    tree: &Tree,
    f: u32,
    f_exact: bool,
    t: u32,
    t_exact: bool,
    out: &mut Vec<(u32, u32, u32)>,
) {
    let fc = tree.element_children(f).filter(|_| f_exact);
    let tc = tree.element_children(t).filter(|_| t_exact);
    if fc.is_none() && tc.is_none() {
        out.push((f, t, if f_exact { f } else { t }));
        return;
    }
    for k in 0..4 {
        let (f2, fe) = fc.map_or((f, false), |c| (c[k], true));
        let (t2, te) = tc.map_or((t, false), |c| (c[k], true));
        common_leaves(tree, f2, fe, t2, te, out);
    }
}
