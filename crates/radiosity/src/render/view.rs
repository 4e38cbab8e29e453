//! What rendering needs from a solved scene: a BVH over the patch triangles, per-triangle
//! patch and corner nodes, and the solution per patch and per node. Also answers probe queries.

use super::Display;
use crate::accel::Bvh;
use crate::geom::barycentric;
use crate::mesh::{PatchMesh, SmoothField};
use crate::solve::Solution;
use glam::DVec3;
use std::f64::consts::PI;

/// Luminaires up to which the images evaluate every one at every sample.
pub(crate) const EXACT_LUMINAIRES: usize = 8;
/// Shadow rays shared by the weaker luminaires beyond that (see
/// [`SceneView::luminaire_irradiance_sampled`]).
pub(crate) const SAMPLED_LUMINAIRES: usize = 4;

/// A solved scene prepared for camera rays and probes.
pub struct SceneView<'a> {
    /// The patches.
    pub mesh: &'a PatchMesh,
    bvh: Bvh,
    /// Per BVH triangle: (patch, corner nodes).
    tris: Vec<(u32, [u32; 3])>,
    /// Radiosity per patch.
    pub patch_b: Vec<DVec3>,
    /// Radiosity, irradiance and reflected radiosity B - pi Ke reconstructed over the mesh
    /// (`mesh::SmoothField`), each on first use: the ray-cast corrections build a view per
    /// pass and read only the patch values.
    smooth: [std::sync::OnceLock<SmoothField>; 3],
    /// Irradiance per patch.
    pub patch_e: Vec<DVec3>,
    two_sided: bool,
    scale: f64,
    /// Emitting front patches and the cumulative distribution of their power (for light
    /// sampling); empty when nothing emits.
    pub(crate) emitters: Vec<u32>,
    pub(crate) emitter_cdf: Vec<f64>,
    /// The emitting polygons, for the per-point light choice ([`SceneView::light_choice`]).
    lights: Vec<EmitterPolygon>,
    /// Per entry of `emitters`: its polygon (index into `lights`).
    light_of: Vec<u32>,
    /// With more than [`MAX_CHOSEN_LIGHTS`] emitting polygons: the tree that chooses among
    /// them per point.
    light_tree: Option<super::light_tree::LightTree>,
    /// Indirect irradiance gathered at the nodes, when the gather display uses it.
    pub node_indirect: Option<Vec<DVec3>>,
    /// Front patches that reflect light and the cumulative distribution of their reflected
    /// power A (B - pi Ke) (for sampling them as secondary lights in the final gather), and
    /// each patch's probability under it (0 for patches not in the list).
    pub(crate) reflectors: Vec<u32>,
    pub(crate) reflector_cdf: Vec<f64>,
    pub(crate) reflector_prob: Vec<f64>,
    /// The scene's materials, when the sampled displays should look textures up per pixel
    /// (see [`SceneView::with_materials`]).
    materials: Option<&'a [crate::scene::Material]>,
    /// Point, spot and IES luminaires in the run's unit (see [`SceneView::with_luminaires`]).
    luminaires: Vec<crate::scene::luminaire::Luminaire>,
}

/// Emitting polygons up to which light samples choose among them per shaded point by each
/// polygon's estimate ([`SceneView::light_choice`]); beyond, through a light tree
/// (`render::light_tree`).
const MAX_CHOSEN_LIGHTS: usize = 64;

/// Share of the per-point light choice kept by power (a defensive mixture, Hesterberg 1995):
/// every emitter that may contribute keeps a share (the importance estimate is a centroid's,
/// and may be 0 where a large polygon's edge still shows above the horizon), and points in
/// the shadow of the strongest emitter, which the unoccluded estimate cannot know about,
/// keep samples for the others. Measured on the suite's default renders, per-pixel error at
/// shares 0.1 / 0.25 / 0.5 / 1 (power alone): bright cube 1.5 / 2.0 / 2.8 / 6.3 %, furnished
/// room 2.9 / 3.1 / 3.4 / 6.0 %, hall-240 1.26 / 1.26 / 1.30 / 1.88 %, city block (a sun
/// and a sky, streets in the sun's shadow) 10.7 / 9.2 / 8.2 / 7.7 %.
const POWER_SHARE: f64 = 0.5;

/// One emitting polygon as the per-point light choice sees it.
struct EmitterPolygon {
    /// Its share of the emitted power (sum over its patches).
    power: f64,
    /// Area-weighted centroid and unit normal, area, and the CIE Y of its mean radiance.
    centroid: DVec3,
    normal: DVec3,
    area: f64,
    radiance: f64,
    /// Its entries of `SceneView::emitters` and their cumulative power within it (to 1).
    members: Vec<u32>,
    cdf: Vec<f64>,
}

/// The emitting polygons of `emitters` (front patches of `mesh`; `total` their power as
/// `emitter_cdf` sums it) and, per emitter, its polygon; in the order of first appearance.
fn emitter_polygons(
    mesh: &PatchMesh,
    emitters: &[u32],
    total: f64,
) -> (Vec<EmitterPolygon>, Vec<u32>) {
    let mut index: rustc_hash::FxHashMap<u32, u32> = Default::default();
    let mut lights: Vec<EmitterPolygon> = Vec::new();
    let mut light_of = Vec::with_capacity(emitters.len());
    for (k, &e) in emitters.iter().enumerate() {
        let p = &mesh.patches[e as usize];
        let g = *index.entry(p.polygon).or_insert_with(|| {
            lights.push(EmitterPolygon {
                power: 0.0,
                centroid: DVec3::ZERO,
                normal: DVec3::ZERO,
                area: 0.0,
                radiance: 0.0,
                members: Vec::new(),
                cdf: Vec::new(),
            });
            (lights.len() - 1) as u32
        });
        let l = &mut lights[g as usize];
        let power = p.area * p.emission.element_sum();
        l.power += power;
        l.centroid += p.centroid * p.area;
        l.normal += p.normal * p.area;
        l.area += p.area;
        l.radiance += super::meter::luminance(p.emission) * p.area;
        l.members.push(k as u32);
        l.cdf.push(l.cdf.last().copied().unwrap_or(0.0) + power);
        light_of.push(g);
    }
    for l in &mut lights {
        let a = l.area.max(1e-300);
        l.centroid /= a;
        l.normal = l.normal.normalize_or_zero();
        l.radiance /= a;
        let sum = l.power.max(1e-300);
        l.cdf.iter_mut().for_each(|c| *c /= sum);
        l.power /= total.max(1e-300);
    }
    (lights, light_of)
}

/// How a light sample chooses its emitting polygon: by power (the same for every point), or
/// by a per-point distribution over the polygons.
// The tree's memo (400 bytes) stays inline: a choice lives on the stack of one point's
// samples, and boxing it would allocate once per camera sample.
#[allow(clippy::large_enum_variant)]
pub(crate) enum LightChoice {
    /// By power: `SceneView::emitter_cdf`.
    Power,
    /// The cumulative distribution over `SceneView::lights` at one point, and each polygon's
    /// probability.
    Point(Vec<f64>, Vec<f64>),
    /// Through `SceneView::light_tree` at this point and normal, with the point's memo of
    /// descent probabilities.
    Tree(DVec3, DVec3, super::light_tree::Memo),
}

/// A ray's nearest surface.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SurfaceHit {
    pub patch: u32,
    pub t: f64,
    pub front: bool,
    /// Barycentrics and corner nodes of the hit triangle.
    pub u: f64,
    pub v: f64,
    pub corners: [u32; 3],
}

impl SurfaceHit {
    /// Per-node `values` interpolated at the hit (barycentric over its triangle's nodes).
    pub(crate) fn at_nodes(&self, values: &[DVec3]) -> DVec3 {
        barycentric(&self.corners.map(|k| values[k as usize]), self.u, self.v)
    }

    /// A reconstructed field at the hit.
    pub(crate) fn on(&self, field: &SmoothField) -> DVec3 {
        field.at(self.patch, self.corners, self.u, self.v)
    }
}

/// The solution at a surface point.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceValue {
    /// Patch index.
    pub patch: u32,
    /// Radiosity, W/m^2.
    pub radiosity: DVec3,
    /// Irradiance, W/m^2.
    pub irradiance: DVec3,
}

impl<'a> SceneView<'a> {
    /// Prepares `solution` on `mesh`. `two_sided`: back sides are separate (twin) patches.
    pub fn new(
        mesh: &'a PatchMesh,
        solution: &Solution,
        two_sided: bool,
        scale: f64,
    ) -> SceneView<'a> {
        let mut tris = Vec::new();
        let mut geo = Vec::new();
        for (i, p) in mesh.patches.iter().enumerate() {
            for t in p.triangles() {
                tris.push((i as u32, t));
                geo.push(t.map(|c| mesh.nodes[c as usize].position.as_vec3()));
            }
        }
        let emitters: Vec<u32> = (0..mesh.patches.len())
            .filter(|&i| mesh.patches[i].emission.max_element() > 0.0)
            .map(|i| i as u32)
            .collect();
        let mut acc = 0.0;
        let mut emitter_cdf: Vec<f64> = emitters
            .iter()
            .map(|&i| {
                let p = &mesh.patches[i as usize];
                acc += p.area * p.emission.element_sum();
                acc
            })
            .collect();
        emitter_cdf.iter_mut().for_each(|c| *c /= acc.max(1e-300));
        let (lights, light_of) = emitter_polygons(mesh, &emitters, acc);
        let light_tree = (lights.len() > MAX_CHOSEN_LIGHTS).then(|| {
            let bounds: Vec<super::light_tree::LightBounds> = lights
                .iter()
                .map(|l| {
                    let (mut lo, mut hi) =
                        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
                    for &k in &l.members {
                        for v in mesh.patches[emitters[k as usize] as usize].vertices(mesh) {
                            lo = lo.min(v);
                            hi = hi.max(v);
                        }
                    }
                    super::light_tree::LightBounds {
                        lo,
                        hi,
                        power: l.power,
                        normal: l.normal,
                    }
                })
                .collect();
            super::light_tree::LightTree::build(&bounds)
        });
        let front = mesh.front_patches.min(mesh.patches.len());
        let power: Vec<f64> = (0..mesh.patches.len())
            .map(|i| {
                let p = &mesh.patches[i];
                let refl = (solution.radiosity[i] - p.emission * PI).max(DVec3::ZERO);
                if i < front || two_sided {
                    p.area * refl.element_sum()
                } else {
                    0.0
                }
            })
            .collect();
        let reflectors: Vec<u32> = (0..mesh.patches.len())
            .filter(|&i| power[i] > 0.0)
            .map(|i| i as u32)
            .collect();
        let total: f64 = reflectors.iter().map(|&i| power[i as usize]).sum();
        let mut acc = 0.0;
        let reflector_cdf: Vec<f64> = reflectors
            .iter()
            .map(|&i| {
                acc += power[i as usize] / total.max(1e-300);
                acc
            })
            .collect();
        let reflector_prob: Vec<f64> = power.iter().map(|p| p / total.max(1e-300)).collect();
        SceneView {
            reflectors,
            reflector_cdf,
            reflector_prob,
            node_indirect: None,
            emitters,
            emitter_cdf,
            lights,
            light_of,
            light_tree,
            mesh,
            bvh: Bvh::build(&geo),
            tris,
            patch_b: solution.radiosity.clone(),
            smooth: Default::default(),
            patch_e: solution.irradiance.clone(),
            two_sided,
            scale,
            materials: None,
            luminaires: Vec::new(),
        }
    }

    /// Lets the sampled displays, the meter and the gather add the direct light of
    /// `luminaires` (in the run's unit, `scene::luminaire::in_run_units`), evaluated exactly
    /// at every shaded point with one shadow ray each. The solution already holds their
    /// reflected light (their first shot).
    pub fn with_luminaires(mut self, luminaires: Vec<crate::scene::luminaire::Luminaire>) -> Self {
        self.luminaires = luminaires;
        self
    }

    /// Whether the view has luminaires.
    /// The light choice at `x` (normal `n`): with several emitting polygons (at most
    /// [`MAX_CHOSEN_LIGHTS`]), each is chosen by its estimated unoccluded irradiance at x
    /// (L A cos_x cos_y / (pi r^2 + A) at its centroid, the disk form keeping near polygons
    /// bounded) for half the samples, and by power for the other half ([`POWER_SHARE`]); so
    /// a panel far away or behind the point (a lamp facing away, a sky that a wall turns
    /// from) no longer takes most samples because it is bright. With more, through the light
    /// tree (`render::light_tree`: O(log n) per sample, no list per point); with one, by
    /// power. Unbiased either way: [`SceneView::emitter_prob`] gives the probability the
    /// estimators divide by.
    pub(crate) fn light_choice(&self, x: DVec3, n: DVec3) -> LightChoice {
        if self.light_tree.is_some() {
            return LightChoice::Tree(x, n, super::light_tree::Memo::new());
        }
        if self.lights.len() < 2 {
            return LightChoice::Power;
        }
        let imp: Vec<f64> = self
            .lights
            .iter()
            .map(|l| {
                let d = l.centroid - x;
                let r2 = d.length_squared();
                if r2 <= 0.0 {
                    return 0.0;
                }
                let dir = d / r2.sqrt();
                let (cx, cy) = (n.dot(dir).max(0.0), (-l.normal.dot(dir)).max(0.0));
                l.radiance * l.area * cx * cy / (PI * r2 + l.area)
            })
            .collect();
        let total: f64 = imp.iter().sum();
        if !(total > 0.0) || !total.is_finite() {
            return LightChoice::Power;
        }
        let prob: Vec<f64> = self
            .lights
            .iter()
            .zip(&imp)
            .map(|(l, i)| (1.0 - POWER_SHARE) * i / total + POWER_SHARE * l.power)
            .collect();
        let mut acc = 0.0;
        let cdf = prob
            .iter()
            .map(|p| {
                acc += p;
                acc
            })
            .collect();
        LightChoice::Point(cdf, prob)
    }

    /// The entry of `emitters` that the uniform `u` picks under `choice`, and its
    /// probability.
    pub(crate) fn pick_emitter(&self, choice: &LightChoice, u: f64) -> (usize, f64) {
        match choice {
            LightChoice::Power => {
                let k = crate::sample::cdf_pick(&self.emitter_cdf, u);
                (k, crate::sample::cdf_step(&self.emitter_cdf, k))
            }
            LightChoice::Point(cdf, prob) => {
                let total = cdf.last().copied().unwrap_or(1.0);
                let u = u * total;
                let g = crate::sample::cdf_pick(cdf, u);
                let lo = if g > 0 { cdf[g - 1] } else { 0.0 };
                // Within the polygon by power, from the rest of u.
                let t = ((u - lo) / prob[g].max(1e-300)).clamp(0.0, 1.0);
                let l = &self.lights[g];
                let j = crate::sample::cdf_pick(&l.cdf, t);
                let k = l.members[j] as usize;
                (k, prob[g] / total * crate::sample::cdf_step(&l.cdf, j))
            }
            LightChoice::Tree(x, n, memo) => match &self.light_tree {
                Some(tree) => {
                    let (g, p, t) = tree.pick_memo(*x, *n, u, memo);
                    let l = &self.lights[g];
                    let j = crate::sample::cdf_pick(&l.cdf, t);
                    (
                        l.members[j] as usize,
                        p * crate::sample::cdf_step(&l.cdf, j),
                    )
                }
                None => self.pick_emitter(&LightChoice::Power, u),
            },
        }
    }

    /// The probability that `choice` picks entry `k` of `emitters`.
    pub(crate) fn emitter_prob(&self, choice: &LightChoice, k: usize) -> f64 {
        let p_power = crate::sample::cdf_step(&self.emitter_cdf, k);
        match choice {
            LightChoice::Power => p_power,
            LightChoice::Point(cdf, prob) => {
                let g = self.light_of[k] as usize;
                let total = cdf.last().copied().unwrap_or(1.0);
                prob[g] / total * p_power / self.lights[g].power.max(1e-300)
            }
            LightChoice::Tree(x, n, memo) => match &self.light_tree {
                Some(tree) => {
                    let g = self.light_of[k] as usize;
                    tree.prob_memo(*x, *n, g, memo) * p_power / self.lights[g].power.max(1e-300)
                }
                None => p_power,
            },
        }
    }

    pub(crate) fn has_luminaires(&self) -> bool {
        !self.luminaires.is_empty()
    }

    /// How many luminaires the view has.
    pub(crate) fn luminaire_count(&self) -> usize {
        self.luminaires.len()
    }

    /// Direct illuminance from the luminaires at `x` (unit normal `n`), with shadows.
    pub(crate) fn luminaire_irradiance(&self, x: DVec3, n: DVec3) -> DVec3 {
        let o = x + n * self.epsilon();
        let mut e = DVec3::ZERO;
        for l in &self.luminaires {
            if let Some(v) = l.unoccluded(x, n) {
                if self.sees_luminaire(o, l) {
                    e += v;
                }
            }
        }
        e
    }

    /// True when nothing blocks the segment from `o` to luminaire `l`: as
    /// [`SceneView::visible`], the start capped in length for a distant luminaire
    /// (`first_shot::shadow_t_min`).
    fn sees_luminaire(&self, o: DVec3, l: &crate::scene::luminaire::Luminaire) -> bool {
        let d = l.position - o;
        let t_min = crate::solve::first_shot::shadow_t_min(d.length(), self.epsilon());
        !self
            .bvh
            .occluded(o.as_vec3(), d.as_vec3(), t_min, 1.0 - 1e-4)
    }

    /// An unbiased estimate of [`SceneView::luminaire_irradiance`] for the images, where
    /// there are many luminaires: up to [`EXACT_LUMINAIRES`] the sum itself; beyond, the
    /// luminaires that give at least 1/16 of the unoccluded total each get their shadow ray,
    /// and the rest share [`SAMPLED_LUMINAIRES`] rays, each luminaire picked with probability
    /// proportional to its unoccluded share of the rest (weighted reservoir sampling, one
    /// pass, no allocation). The meter keeps the exact sum.
    pub(crate) fn luminaire_irradiance_sampled(
        &self,
        x: DVec3,
        n: DVec3,
        rng: &mut impl rand::Rng,
    ) -> DVec3 {
        if self.luminaires.len() <= EXACT_LUMINAIRES {
            return self.luminaire_irradiance(x, n);
        }
        let y = crate::scene::luminaire::luminance;
        let total: f64 = self
            .luminaires
            .iter()
            .filter_map(|l| l.unoccluded(x, n))
            .map(y)
            .sum();
        if total <= 0.0 {
            return DVec3::ZERO;
        }
        let o = x + n * self.epsilon();
        let strong = total / 16.0;
        let mut e = DVec3::ZERO;
        // One weighted reservoir per sampled ray: (chosen luminaire, its value, weight sum).
        let mut chosen: [Option<(usize, DVec3, f64)>; SAMPLED_LUMINAIRES] =
            [None; SAMPLED_LUMINAIRES];
        let mut rest = 0.0;
        for (k, l) in self.luminaires.iter().enumerate() {
            let Some(v) = l.unoccluded(x, n) else {
                continue;
            };
            let w = y(v);
            if w >= strong {
                if self.sees_luminaire(o, l) {
                    e += v;
                }
                continue;
            }
            if w <= 0.0 {
                continue;
            }
            rest += w;
            for slot in chosen.iter_mut() {
                if rng.gen::<f64>() * rest < w {
                    *slot = Some((k, v, w));
                }
            }
        }
        for (k, v, w) in chosen.iter().flatten() {
            if self.sees_luminaire(o, &self.luminaires[*k]) {
                // v / (w / rest), averaged over the rays.
                e += *v * (rest / (w * SAMPLED_LUMINAIRES as f64));
            }
        }
        e
    }

    /// Lets the final gather and the path tracer use the reflectance of `materials`' textures
    /// at each hit (bilinear) instead of the patch's mean: the solution's irradiance is smooth
    /// at the element scale, the texture's detail is not.
    pub fn with_materials(mut self, materials: &'a [crate::scene::Material]) -> Self {
        self.materials = Some(materials);
        self
    }

    /// Reflectance at a hit: the material's Kd times its texture at the hit's texture
    /// coordinates, when known (see [`SceneView::with_materials`]), else the patch's mean.
    pub(crate) fn albedo(&self, h: &SurfaceHit) -> DVec3 {
        let p = &self.mesh.patches[h.patch as usize];
        let (Some(mats), Some(uv)) = (self.materials, p.uv.as_ref()) else {
            return p.rho;
        };
        let Some(mat) = mats.get(p.material as usize) else {
            return p.rho;
        };
        let Some(tex) = &mat.texture else {
            return p.rho;
        };
        // The hit's triangle is corners (0, 1, 2) or (0, 2, 3) of the patch.
        let slots = if h.corners == [p.corners[0], p.corners[1], p.corners[2]] {
            [0, 1, 2]
        } else {
            [0, 2, 3]
        };
        let st = barycentric(&slots.map(|k| uv[k]), h.u, h.v);
        (mat.rho * tex.bilinear(st)).min(DVec3::splat(0.999))
    }

    /// The nearest surface along `o + t d` for t in (t_min, t_max).
    pub(crate) fn hit(&self, o: DVec3, d: DVec3, t_min: f64, t_max: f64) -> Option<SurfaceHit> {
        let h = self.bvh.closest(
            o.as_vec3(),
            d.as_vec3(),
            t_min as f32,
            t_max as f32,
            self.two_sided,
        )?;
        let (patch, corners) = self.tris[h.triangle as usize];
        Some(SurfaceHit {
            patch,
            t: h.t as f64,
            front: h.front,
            u: h.u as f64,
            v: h.v as f64,
            corners,
        })
    }

    /// True when the ray's nearest surface is the front of an emitter.
    pub(crate) fn sees_emitter(&self, o: DVec3, d: DVec3) -> bool {
        self.is_emitter(self.hit(o, d, 0.0, f64::INFINITY).as_ref())
    }

    /// True when `hit` is the front of an emitter.
    pub(crate) fn is_emitter(&self, hit: Option<&SurfaceHit>) -> bool {
        hit.is_some_and(|h| {
            h.front && self.mesh.patches[h.patch as usize].emission.max_element() > 0.0
        })
    }

    /// True when nothing blocks the segment from `a` to `b` (ends excluded).
    pub(crate) fn visible(&self, a: DVec3, b: DVec3) -> bool {
        !self
            .bvh
            .occluded(a.as_vec3(), (b - a).as_vec3(), 1e-4, 1.0 - 1e-4)
    }

    /// Offset for ray origins above surfaces.
    pub(crate) fn epsilon(&self) -> f64 {
        1e-5 * self.scale
    }

    /// The radiosity B reconstructed over the mesh (computed on first use).
    pub fn radiosity_field(&self) -> &SmoothField {
        self.smooth[0].get_or_init(|| SmoothField::new(self.mesh, &self.patch_b))
    }

    /// The irradiance reconstructed over the mesh (computed on first use).
    pub fn irradiance_field(&self) -> &SmoothField {
        self.smooth[1].get_or_init(|| SmoothField::new(self.mesh, &self.patch_e))
    }

    /// The reflected radiosity B - pi Ke reconstructed over the mesh, what gathering looks up
    /// (computed on first use).
    pub fn reflected_field(&self) -> &SmoothField {
        self.smooth[2].get_or_init(|| {
            let reflected: Vec<DVec3> = self
                .patch_b
                .iter()
                .zip(&self.mesh.patches)
                .map(|(b, p)| (*b - p.emission * PI).max(DVec3::ZERO))
                .collect();
            SmoothField::new(self.mesh, &reflected)
        })
    }

    /// Smooth reflected radiosity (B - pi Ke) at a hit.
    pub(crate) fn smooth_reflected(&self, h: &SurfaceHit) -> DVec3 {
        h.on(self.reflected_field())
    }

    /// Radiance seen along the ray `o + t d` in one of the direct display modes (flat,
    /// smooth); the sampled modes go through `render::gather`.
    pub fn radiance(&self, o: DVec3, d: DVec3, display: Display) -> DVec3 {
        self.shade(self.hit(o, d, 0.0, f64::INFINITY).as_ref(), display)
    }

    /// Radiance of a primary hit in the direct display modes: B / pi, per patch (flat) or
    /// interpolated (every other mode); black for a miss or a back side.
    pub(crate) fn shade(&self, hit: Option<&SurfaceHit>, display: Display) -> DVec3 {
        match hit {
            Some(h) if h.front => match display {
                Display::Flat => self.patch_b[h.patch as usize] / PI,
                _ => h.on(self.radiosity_field()) / PI,
            },
            _ => DVec3::ZERO,
        }
    }

    /// The smooth solution at surface point `p` whose front normal is `n`; None when no
    /// front-facing surface is there.
    pub fn probe(&self, p: DVec3, n: DVec3) -> Option<SurfaceValue> {
        let n = n.try_normalize()?;
        let lift = 1e-4 * self.scale;
        let cast = |o: DVec3| {
            self.bvh
                .closest(o.as_vec3(), (-n).as_vec3(), 0.0, (3.0 * lift) as f32, true)
        };
        // A point exactly on a surface's outer edge can round to just outside its triangles
        // (in f32, and on one side of a face but not the other): then the same ray from a few
        // origins nudged within the plane, by a millionth of the scene, finds the surface. A
        // point inside a face hits with the first ray, as before.
        let h = cast(p + n * lift).or_else(|| {
            let (t, b) = crate::sample::basis(n);
            let nudge = 1e-6 * self.scale;
            [t, -t, b, -b, t + b, t - b, b - t, -t - b]
                .iter()
                .find_map(|d| cast(p + n * lift + d.normalize() * nudge))
        })?;
        let (patch, c) = self.tris[h.triangle as usize];
        let (u, v) = (h.u as f64, h.v as f64);
        Some(SurfaceValue {
            patch,
            radiosity: self.radiosity_field().at(patch, c, u, v),
            irradiance: self.irradiance_field().at(patch, c, u, v),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::LightChoice;
    use crate::scene::luminaire::{frame, Distribution, Luminaire};
    use crate::scene::{Material, Polygon, Scene};
    use glam::DVec3;
    use rand::SeedableRng;

    /// A grey floor with a wall across it and 40 point lights of mixed strength: the sampled
    /// estimate averages to the exact sum (shadows of the wall included), with far fewer rays.
    #[test]
    fn sampled_luminaires_average_to_the_exact_sum() {
        let v = DVec3::new;
        let quad = |p: [DVec3; 4]| Polygon {
            vertices: p.to_vec(),
            uvs: None,
            material: 0,
            group: 0,
            origin: "test".into(),
        };
        let luminaires: Vec<Luminaire> = (0..40)
            .map(|k| Luminaire {
                name: format!("l{k}"),
                origin: "test".into(),
                position: v(
                    (k % 8) as f64 - 3.5,
                    1.0 + (k / 8) as f64 * 0.4,
                    (k / 8) as f64 - 2.0,
                ),
                world_from_luminaire: frame(DVec3::NEG_Y, 0.0).unwrap(),
                distribution: Distribution::Isotropic,
                scale: 1.0 + (k * 7 % 11) as f64 * 10.0,
                color: DVec3::ONE,
            })
            .collect();
        let scene = Scene {
            name: "floor".into(),
            polygons: vec![
                quad([
                    v(-5., 0., -5.),
                    v(-5., 0., 5.),
                    v(5., 0., 5.),
                    v(5., 0., -5.),
                ]),
                // A wall at x = 0.5, both ways (two quads back to back).
                quad([
                    v(0.5, 0., -5.),
                    v(0.5, 2., -5.),
                    v(0.5, 2., 5.),
                    v(0.5, 0., 5.),
                ]),
                quad([
                    v(0.5, 0., -5.),
                    v(0.5, 0., 5.),
                    v(0.5, 2., 5.),
                    v(0.5, 2., -5.),
                ]),
            ],
            materials: vec![Material::diffuse("grey", [0.5; 3])],
            groups: vec!["all".into()],
            camera: None,
            luminaires,
        };
        let mut settings = crate::Settings::default();
        settings.render.enabled = false;
        let solved = crate::Solved::solve(scene, &settings, &|_| {}).unwrap();
        let view = solved.view(&settings);
        let mut rng = rand_pcg::Pcg32::seed_from_u64(7);
        for x in [v(0.2, 0.0, 0.3), v(2.0, 0.0, -1.0), v(-3.0, 0.0, 2.5)] {
            let exact = view.luminaire_irradiance(x, DVec3::Y);
            let n = 40_000;
            let (mut sum, mut sum2) = (0.0, 0.0);
            for _ in 0..n {
                let e = view.luminaire_irradiance_sampled(x, DVec3::Y, &mut rng).y;
                sum += e;
                sum2 += e * e;
            }
            let mean = sum / n as f64;
            let sigma = ((sum2 / n as f64 - mean * mean).max(0.0) / n as f64).sqrt();
            assert!(exact.y > 0.0);
            assert!(
                (mean - exact.y).abs() <= 4.0 * sigma + 1e-12 * exact.y,
                "{x}: sampled mean {mean} +- {sigma}, exact {}",
                exact.y
            );
            // The noise is a modest share of the value: the strong lights are exact.
            assert!(sigma * (n as f64).sqrt() < 0.5 * exact.y, "{sigma}");
        }
    }

    /// Standard deviation of `n` stratified light samples of the direct irradiance at x (up
    /// normal) under `choice`, after checking that their mean is within 4 sigma of `exact`.
    fn unbiased_light_samples(
        view: &super::SceneView,
        x: DVec3,
        choice: &LightChoice,
        n: u32,
        exact: f64,
    ) -> f64 {
        let mut rng = rand_pcg::Pcg32::seed_from_u64(11);
        let (mut sum, mut sum2) = (0.0, 0.0);
        for k in 0..n {
            let e = super::super::gather::light_sample(
                view,
                x,
                DVec3::Y,
                choice,
                None,
                (k % 4, 4),
                &mut rng,
            )
            .y;
            sum += e;
            sum2 += e * e;
        }
        let mean = sum / n as f64;
        let sd = (sum2 / n as f64 - mean * mean).max(0.0).sqrt();
        let sigma = sd / (n as f64).sqrt();
        assert!(
            (mean - exact).abs() <= 4.0 * sigma + 1e-9,
            "{x}: mean {mean} +- {sigma}, exact {exact}"
        );
        sd
    }

    /// Light samples choose the emitting polygon by its unoccluded irradiance at the point:
    /// on a floor under a small panel, with a 100x stronger panel beside it facing away, the
    /// estimate is unbiased (against Lambert's closed form) and far less noisy than the choice
    /// by power, which sends 99 % of the samples to the panel that shows the floor nothing.
    #[test]
    fn the_light_choice_follows_what_a_point_can_see() {
        let v = DVec3::new;
        let quad = |p: [DVec3; 4], material: usize| Polygon {
            vertices: p.to_vec(),
            uvs: None,
            material,
            group: 0,
            origin: "test".into(),
        };
        let scene = Scene {
            name: "floor".into(),
            polygons: vec![
                quad(
                    [
                        v(-2., 0., -2.),
                        v(-2., 0., 2.),
                        v(2., 0., 2.),
                        v(2., 0., -2.),
                    ],
                    0,
                ),
                // Facing down onto the floor, 1 m up.
                quad(
                    [
                        v(-0.2, 1., -0.2),
                        v(0.2, 1., -0.2),
                        v(0.2, 1., 0.2),
                        v(-0.2, 1., 0.2),
                    ],
                    1,
                ),
                // Facing up, below the floor's plane: it lights nothing the floor sees.
                quad(
                    [
                        v(-2., -1., -2.),
                        v(-2., -1., 2.),
                        v(2., -1., 2.),
                        v(2., -1., -2.),
                    ],
                    2,
                ),
            ],
            materials: vec![
                Material::diffuse("grey", [0.5; 3]),
                Material {
                    emission: DVec3::splat(10.0),
                    ..Material::diffuse("lamp", [0.0; 3])
                },
                Material {
                    emission: DVec3::splat(10.0),
                    ..Material::diffuse("away", [0.0; 3])
                },
            ],
            groups: vec!["all".into()],
            camera: None,
            luminaires: Vec::new(),
        };
        let mut settings = crate::Settings::default();
        settings.render.enabled = false;
        let solved = crate::Solved::solve(scene, &settings, &|_| {}).unwrap();
        let view = solved.view(&settings);
        let lamp = [
            v(-0.2, 1., -0.2),
            v(0.2, 1., -0.2),
            v(0.2, 1., 0.2),
            v(-0.2, 1., 0.2),
        ];
        let mut scratch = Vec::new();
        for x in [v(0.0, 0.0, 0.0), v(0.7, 0.0, -0.4), v(-1.5, 0.0, 1.2)] {
            let exact =
                10.0 * super::super::meter::polygon_factor(x, DVec3::Y, &lamp, &mut scratch);
            let mut stats = Vec::new();
            for choice in [view.light_choice(x, DVec3::Y), LightChoice::Power] {
                stats.push(unbiased_light_samples(&view, x, &choice, 20_000, exact));
            }
            // Per sample: the choice by power puts 99 % of the samples on the far panel.
            assert!(stats[0] < 0.25 * stats[1], "{x}: sd {:?}", stats);
        }
    }

    /// With more emitting polygons than the per-point list takes (100 panels over a floor,
    /// every fourth facing up), light samples go through the light tree: unbiased against the
    /// closed form, and far less noisy than the choice by power.
    #[test]
    fn many_lights_are_chosen_through_the_light_tree() {
        let v = DVec3::new;
        let quad = |p: [DVec3; 4], material: usize| Polygon {
            vertices: p.to_vec(),
            uvs: None,
            material,
            group: 0,
            origin: "test".into(),
        };
        let mut polygons = vec![quad(
            [
                v(-1., 0., -1.),
                v(-1., 0., 31.),
                v(31., 0., 31.),
                v(31., 0., -1.),
            ],
            0,
        )];
        let mut lamps = Vec::new();
        for k in 0..100 {
            let (x, z) = ((k % 10) as f64 * 3.0, (k / 10) as f64 * 3.0);
            let s = 0.2;
            let down = [
                v(x - s, 1., z - s),
                v(x + s, 1., z - s),
                v(x + s, 1., z + s),
                v(x - s, 1., z + s),
            ];
            if k % 4 == 3 {
                let mut up = down;
                up.reverse();
                polygons.push(quad(up, 1));
            } else {
                polygons.push(quad(down, 1));
                lamps.push(down);
            }
        }
        let scene = Scene {
            name: "lamps".into(),
            polygons,
            materials: vec![
                Material::diffuse("grey", [0.5; 3]),
                Material {
                    emission: DVec3::splat(10.0),
                    ..Material::diffuse("lamp", [0.0; 3])
                },
            ],
            groups: vec!["all".into()],
            camera: None,
            luminaires: Vec::new(),
        };
        let mut settings = crate::Settings::default();
        settings.render.enabled = false;
        let solved = crate::Solved::solve(scene, &settings, &|_| {}).unwrap();
        let view = solved.view(&settings);
        assert!(view.light_tree.is_some());
        let mut scratch = Vec::new();
        for x in [v(4.4, 0.0, 7.9), v(13.0, 0.0, 22.0), v(29.0, 0.0, 1.0)] {
            let exact: f64 = lamps
                .iter()
                .map(|l| 10.0 * super::super::meter::polygon_factor(x, DVec3::Y, l, &mut scratch))
                .sum();
            let choice = view.light_choice(x, DVec3::Y);
            assert!(matches!(choice, LightChoice::Tree(..)));
            let mut stats = Vec::new();
            for choice in [choice, LightChoice::Power] {
                stats.push(unbiased_light_samples(&view, x, &choice, 40_000, exact));
            }
            assert!(stats[0] < 0.5 * stats[1], "{x}: sd {:?}", stats);
        }
    }
}
