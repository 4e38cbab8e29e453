//! Lightmap baking: a solved scene's irradiance written into a texture over a second UV set of
//! the input's own meshes, as game engines and glTF viewers use it.
//!
//! Stages (each a plain function on plain data):
//! 1. [`layout`]: the lightmap UVs. A primitive's TEXCOORD_1 is kept when every primitive has
//!    one and together they are valid (finite, in [0, 1], no two triangles over one texel);
//!    otherwise every primitive instance is unwrapped and packed into one atlas page with
//!    `uvunwrap` (chart segmentation, LSCM, shape packing; pure Rust and deterministic), at a
//!    texel density (`texel_size`) or a page size, with padding.
//! 2. [`texels`]: conservative rasterization of every triangle into the page (a texel touched
//!    by a triangle gets a sample, so thin triangles are not lost), each texel's sample point
//!    the nearest point of its nearest triangle to the texel centre, with the triangle's
//!    front normal.
//! 3. [`bake_texels`]: each sample point is pushed out of nearby geometry (rays along the
//!    surface that hit a back face within the texel move the point past it: light cannot leak
//!    through a wall that crosses the texel, nor under an object standing on the surface),
//!    then measured by the final gather of [`crate::render::meter`]: exact direct light with
//!    soft shadows, indirect light gathered from the solution, to `accuracy`, with an absolute
//!    floor so texels in deep shadow stop early. Irradiance E without albedo, in the run's
//!    unit (W/m^2, or lux with photometric emission). With `supersample` N > 1 (the default
//!    4) the light (direct and gathered) is averaged over N x N points of the texel's footprint
//!    ([`texels::footprints`], the points the sample point reaches), so a texel across a
//!    shadow edge holds its lit share ([`crate::render::meter::measure_footprint`]).
//! 4. [`filter`]: dilation into the padding (so bilinear filtering and mip-maps at chart
//!    borders read valid values), then seam stitching: along every edge the meshes share in
//!    space but not in the lightmap (a UV seam) between faces within `stitch_angle_deg`, the
//!    texels on both sides are changed least (in the L2 sense) so that bilinear lookups agree
//!    along the edge, where the texels resolve the light there, no baked texel moving further
//!    than a factor 2 from its gathered value (conjugate gradients with an active set; Sloan,
//!    "Stupid spherical harmonics tricks", 2008, and Liu, Ferguson & Grunschloss' "Seamless"
//!    2017 for the idea).
//! 5. [`unlit`] (after the bake, for the unlit fallback glTF): the radiance
//!    `albedo x E / pi + Le` per texel, the albedo and emission averaged over each texel's
//!    footprint through the materials' own textures.
//!
//! Inputs: a [`crate::scene::gltf::BakeInput`] (the glTF's drawn primitives in world space), a
//! [`SceneView`] of the solved scene (with its materials and luminaires, as the meter's) and
//! [`LightmapSettings`]. Output: a [`Lightmap`]. Deterministic for a seed whatever the thread
//! count (texel k draws from stream k).

pub mod filter;
pub mod layout;
pub mod texels;
pub mod unlit;

use crate::render::meter::{self, MeterSettings};
use crate::render::point_filter;
use crate::render::SceneView;
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use layout::Layout;
pub use texels::Texel;

/// How lightmaps are laid out and baked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LightmapSettings {
    /// World size of a texel (metres): a fixed density, the page grows to fit. None: the
    /// highest density that fits `size`.
    pub texel_size: Option<f64>,
    /// Page size in texels when `texel_size` is None (the page is cropped to the rows used),
    /// or, with `texel_size` and `paged`, the side of every page.
    pub size: u32,
    /// With `texel_size`: as many pages of `size` x `size` texels as the density needs (as
    /// engines keep lightmaps: several textures of a size every device loads), instead of one
    /// page that grows to fit. Primitives whose charts lie on several pages are split by page
    /// in the glTF.
    pub paged: bool,
    /// Empty texels around each chart (dilated into after the bake).
    pub padding: u32,
    /// Keep valid TEXCOORD_1 sets of the input instead of unwrapping.
    pub keep_uvs: bool,
    /// Target accuracy per texel (2 sigma, relative), as the meter's.
    pub accuracy: f64,
    /// Most gather rays per texel.
    pub max_gather_rays: u32,
    /// Seams between faces whose normals differ by less than this are stitched (degrees);
    /// across sharper creases the irradiance really jumps.
    pub stitch_angle_deg: f64,
    /// Reach of the irradiance filter with which neighbouring texels share their indirect
    /// light ([`crate::render::point_filter`]); None: chosen from `accuracy`; 0: every texel
    /// on its own.
    pub filter: Option<f64>,
    /// Texel supersampling: the light of a texel (direct and gathered) is averaged over an N x N grid of
    /// points of its footprint on the surface (those its sample point reaches), so a texel
    /// straddling a shadow edge holds its lit share; 1: the sample point alone.
    pub supersample: u32,
}

impl Default for LightmapSettings {
    fn default() -> Self {
        LightmapSettings {
            texel_size: None,
            size: 1024,
            paged: false,
            padding: 2,
            keep_uvs: true,
            accuracy: 0.02,
            max_gather_rays: 4096,
            stitch_angle_deg: 30.0,
            filter: None,
            supersample: 4,
        }
    }
}

impl LightmapSettings {
    /// The meter settings a texel (or vertex) is measured with: this accuracy and ray limit,
    /// and the absolute error floor `floor` (see [`MeterSettings::floor`]).
    pub fn meter(&self, floor: f64) -> MeterSettings {
        MeterSettings {
            accuracy: self.accuracy,
            max_gather_rays: self.max_gather_rays,
            floor,
            filter: self
                .filter
                .unwrap_or_else(|| point_filter::default_reach(self.accuracy)),
            ..MeterSettings::default()
        }
    }

    /// Refuses values that cannot bake, naming the field.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |m: String| Err(crate::Error::Setting(m));
        if let Some(s) = self.texel_size {
            if !(s > 0.0 && s.is_finite()) {
                return bad(format!(
                    "`lightmap.texel_size` is {s}; it must be a positive size in metres"
                ));
            }
        }
        if !(8..=layout::MAX_SIDE).contains(&self.size) {
            return bad(format!(
                "`lightmap.size` is {}; it must be 8 to {} texels",
                self.size,
                layout::MAX_SIDE
            ));
        }
        if self.paged && self.texel_size.is_none() {
            return bad(
                "`lightmap.paged` needs `lightmap.texel_size` (pages hold a fixed density)".into(),
            );
        }
        if self.padding > 64 || 2 * self.padding >= self.size {
            return bad(format!(
                "`lightmap.padding` is {}; it must be 0 to 64 and under half the page",
                self.padding
            ));
        }
        if !(self.accuracy > 0.0 && self.accuracy < 1.0) {
            return bad(format!(
                "`lightmap.accuracy` is {}; it must lie in (0, 1)",
                self.accuracy
            ));
        }
        if let Some(f) = self.filter {
            if !(f.is_finite() && (0.0..=1.0).contains(&f)) {
                return bad(format!(
                    "`lightmap.filter` is {f}; it must be 0 to 1 (0: every texel on its own)"
                ));
            }
        }
        if !(1..=8).contains(&self.supersample) {
            return bad(format!(
                "`lightmap.supersample` is {}; it must be 1 (the texel's sample point) to 8",
                self.supersample
            ));
        }
        if self.max_gather_rays < 64 {
            return bad(format!(
                "`lightmap.max_gather_rays` is {}; it must be at least 64",
                self.max_gather_rays
            ));
        }
        if !(0.0..=180.0).contains(&self.stitch_angle_deg) {
            return bad(format!(
                "`lightmap.stitch_angle_deg` is {}; it must be 0 to 180",
                self.stitch_angle_deg
            ));
        }
        Ok(())
    }
}

/// A baked lightmap: one page, or the stack of all pages of a paged layout (see
/// [`layout`]'s module doc; [`Lightmap::page`] gives one).
#[derive(Clone, Debug)]
pub struct Lightmap {
    /// Width in texels.
    pub width: u32,
    /// Height in texels (of the stack: `pages` times a page's height).
    pub height: u32,
    /// Pages in the stack.
    pub pages: u32,
    /// Irradiance per texel, row 0 first (the glTF v = 0 edge), W/m^2 or lux; padding texels
    /// hold dilated values, texels beyond them 0.
    pub irradiance: Vec<DVec3>,
    /// Texels some triangle touches (the baked ones).
    pub covered: Vec<bool>,
    /// The baked texels' measured irradiance before dilation and seam stitching (0
    /// elsewhere): what the final gather gave at each texel's sample point.
    pub gathered: Vec<DVec3>,
    /// Statistics of the bake.
    pub stats: BakeStats,
}

impl Lightmap {
    /// Height of one page in texels.
    pub fn page_height(&self) -> u32 {
        self.height / self.pages.max(1)
    }

    /// The texels of page `p` (rows of the stack), row 0 first.
    pub fn page<'a, T>(&self, values: &'a [T], p: u32) -> &'a [T] {
        let n = self.width as usize * self.page_height() as usize;
        &values[p as usize * n..(p as usize + 1) * n]
    }

    /// The irradiance where an engine reads it at `uv` (TEXCOORD_1 of a one-page layout, or
    /// the stack's uv of a paged one; v down): bilinear between the four nearest texel
    /// centres, edges clamped.
    pub fn lookup(&self, uv: glam::DVec2) -> DVec3 {
        let p = uv * glam::DVec2::new(self.width as f64, self.height as f64);
        filter::bilinear(p, self.width, self.height)
            .iter()
            .map(|&(k, w)| self.irradiance[k] * w)
            .sum()
    }
}

/// What a bake did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BakeStats {
    /// Texels baked (touched by a triangle).
    pub texels: usize,
    /// Sample points moved out of geometry (a back face within the texel).
    pub pushed_out: usize,
    /// Gather rays, all texels.
    pub gather_rays: u64,
    /// Shadow rays, all texels.
    pub shadow_rays: u64,
    /// Seam edges stitched.
    pub seam_edges: usize,
    /// Largest relative irradiance jump across a stitched seam before and after stitching.
    pub seam_jump_before: f64,
    /// After stitching.
    pub seam_jump_after: f64,
}

/// Measures every texel's sample point (pushed out of nearby geometry first) with the meter;
/// `advance` is called with the number of texels done so far. Returns the irradiance per
/// texel in `texels`' order, and the statistics.
pub fn bake_texels(
    view: &SceneView,
    texels: &[Texel],
    footprints: &[Vec<(DVec3, DVec3)>],
    settings: &LightmapSettings,
    seed: u64,
    floor: f64,
    advance: &(dyn Fn(u64) + Sync),
) -> (Vec<DVec3>, BakeStats) {
    let points: Vec<(DVec3, bool, DVec3)> = texels
        .par_iter()
        .map(|t| {
            let (x, pushed) = push_out(view, t);
            (x, pushed, t.normal)
        })
        .collect();
    // Each footprint keeps the points its (pushed-out) sample point reaches.
    let footprints: Vec<Vec<(DVec3, DVec3)>> = footprints
        .par_iter()
        .zip(texels.par_iter().zip(&points))
        .map(|(f, (t, &(x, _, _)))| reachable(view, t, x, f))
        .collect();
    // Neighbouring texels share their indirect light (the filter's spacing: the median
    // texel size in the world).
    let mut sizes: Vec<f64> = texels.iter().map(|t| t.world_size).collect();
    sizes.sort_by(f64::total_cmp);
    let spacing = sizes.get(sizes.len() / 2).copied().unwrap_or(0.0);
    let measured = measure_points(
        view,
        &points.iter().map(|&(x, _, n)| (x, n)).collect::<Vec<_>>(),
        &footprints,
        spacing,
        &settings.meter(floor),
        seed,
        advance,
    );
    let results = points
        .iter()
        .zip(measured)
        .map(|(&(_, pushed, _), r)| (r.irradiance, pushed, r.gather_rays as u64, r.shadow_rays));
    let mut stats = BakeStats {
        texels: texels.len(),
        ..BakeStats::default()
    };
    let mut e = Vec::with_capacity(results.len());
    for (v, pushed, g, s) in results {
        e.push(v);
        stats.pushed_out += pushed as usize;
        stats.gather_rays += g;
        stats.shadow_rays += s;
    }
    (e, stats)
}

/// The meter's measurement at every (point, normal), point k from random stream k, sharing
/// indirect light between neighbours about `spacing` apart ([`point_filter::measure_set`];
/// 0: every point on its own); `advance` gets the count done every 256 points and at the end.
fn measure_points(
    view: &SceneView,
    points: &[(DVec3, DVec3)],
    footprints: &[Vec<(DVec3, DVec3)>],
    spacing: f64,
    m: &MeterSettings,
    seed: u64,
    advance: &(dyn Fn(u64) + Sync),
) -> Vec<meter::Measured> {
    let done = std::sync::atomic::AtomicU64::new(0);
    point_filter::measure_footprints(view, points, footprints, spacing, m, seed, &|k| k, &|d| {
        let d = done.fetch_add(d, std::sync::atomic::Ordering::Relaxed) + d;
        if d.is_multiple_of(256) || d as usize == points.len() {
            advance(d);
        }
    })
}

/// The points of a texel's `footprint` that its sample point `x` (after [`push_out`]) reaches:
/// within the texel's reach in the world (laid-out triangles that overlap in the page can be
/// far apart), facing within the stitch angle's 30 degrees of the texel's normal, and seen
/// from `x` along a segment lifted a twentieth of a texel off the surface (a wall crossing
/// the texel, or an object standing on it, hides the points beyond or under it: light there
/// is not the light of the texel's visible side). Fewer than two points: none (the sample
/// point alone).
pub fn reachable(
    view: &SceneView,
    t: &Texel,
    x: DVec3,
    footprint: &[(DVec3, DVec3)],
) -> Vec<(DVec3, DVec3)> {
    let lift = 0.05 * t.world_size + view.epsilon();
    let reach = 2.0 * t.world_size;
    let cos_max = 30f64.to_radians().cos();
    let kept: Vec<(DVec3, DVec3)> = footprint
        .iter()
        .copied()
        .filter(|&(y, m)| {
            y.distance(x) <= reach
                && m.dot(t.normal) >= cos_max
                && view.visible(x + t.normal * lift, y + m * lift)
        })
        .collect();
    if kept.len() < 2 {
        Vec::new()
    } else {
        kept
    }
}

/// Directions along the surface tested for back faces around a sample point.
const PUSH_DIRECTIONS: usize = 8;

/// Moves `t`'s sample point past the nearest back face that a ray along the surface meets
/// within the texel (a wall crossing the texel, the inside of an object standing on the
/// surface): the point then lies on the lit side, as the texel's visible part does. Returns
/// the point and whether it moved. Two-sided scenes have no back faces: nothing moves.
pub fn push_out(view: &SceneView, t: &Texel) -> (DVec3, bool) {
    let n = t.normal;
    let (u, v) = crate::sample::basis(n);
    let eps = view.epsilon();
    let o = t.position + n * eps;
    let reach = t.world_size * std::f64::consts::FRAC_1_SQRT_2;
    let mut best: Option<(f64, DVec3)> = None;
    for k in 0..PUSH_DIRECTIONS {
        let a = std::f64::consts::TAU * k as f64 / PUSH_DIRECTIONS as f64;
        let d = u * a.cos() + v * a.sin();
        if let Some(h) = view.hit(o, d, 0.0, reach) {
            if !h.front && best.is_none_or(|(bt, _)| h.t < bt) {
                best = Some((h.t, d));
            }
        }
    }
    match best {
        Some((tt, d)) => (
            t.position + d * (tt + 1e-3 * t.world_size + 2.0 * eps),
            true,
        ),
        None => (t.position, false),
    }
}

/// Progress of a bake: `(stage, done, total)` with stages "unwrap", "bake" (texels) and
/// "stitch".
pub type BakeProgress<'a> = &'a (dyn Fn(&'static str, u64, u64) + Sync);

/// Lays out, rasterizes, bakes, dilates and stitches the lightmap of `input` over the solved
/// `view` (see the module doc). `floor`: the irradiance (CIE Y) below which texel errors are
/// absolute (see [`MeterSettings::floor`]); [`default_floor`] gives a tenth of the scene's
/// mean.
pub fn bake(
    input: &crate::scene::gltf::BakeInput,
    view: &SceneView,
    settings: &LightmapSettings,
    seed: u64,
    floor: f64,
    progress: BakeProgress,
) -> crate::Result<(Layout, Lightmap, Vec<crate::scene::Warning>)> {
    settings.validate()?;
    progress("unwrap", 0, 0);
    let (layout, warnings) = layout::layout(&input.instances, settings, &input.file)?;
    let texels = texels::rasterize(&input.instances, &layout);
    let n = texels.len() as u64;
    progress("bake", 0, n);
    let footprints = if settings.supersample > 1 {
        texels::footprints(&input.instances, &layout, &texels, settings.supersample)
    } else {
        Vec::new()
    };
    let (values, mut stats) =
        bake_texels(view, &texels, &footprints, settings, seed, floor, &|d| {
            progress("bake", d, n)
        });
    progress("stitch", 0, 0);
    let (w, h, lm_pages) = (layout.width, layout.height, layout.pages);
    let mut irradiance = vec![DVec3::ZERO; w as usize * h as usize];
    let mut covered = vec![false; irradiance.len()];
    for (t, v) in texels.iter().zip(values) {
        irradiance[t.index as usize] = v;
        covered[t.index as usize] = true;
    }
    let baked = covered.clone();
    let gathered = irradiance.clone();
    filter::dilate_padding(w, h, &mut irradiance, &mut covered, settings.padding);
    let seams = filter::seams(&input.instances, &layout, settings.stitch_angle_deg);
    stats.seam_edges = seams.len();
    stats.seam_jump_before = filter::seam_jump(w, h, &irradiance, &seams, floor);
    filter::stitch(w, h, &mut irradiance, &baked, &seams, floor, 500);
    stats.seam_jump_after = filter::seam_jump(w, h, &irradiance, &seams, floor);
    for v in irradiance.iter_mut() {
        *v = v.max(DVec3::ZERO);
    }
    Ok((
        layout,
        Lightmap {
            width: w,
            height: h,
            pages: lm_pages,
            irradiance,
            covered: baked,
            gathered,
            stats,
        },
        warnings,
    ))
}

/// A tenth of the area-weighted mean irradiance (CIE Y) of the solution's front patches: the
/// default absolute error floor of a bake.
pub fn default_floor(view: &SceneView) -> f64 {
    let mesh = view.mesh;
    let (mut sum, mut area) = (0.0, 0.0);
    for (i, p) in mesh.patches.iter().enumerate().take(mesh.front_patches) {
        sum += meter::luminance(view.patch_e[i]) * p.area;
        area += p.area;
    }
    if area > 0.0 {
        0.1 * sum / area
    } else {
        0.0
    }
}

/// Irradiance at every input vertex of every instance (a vertex bake), measured as texels are:
/// the vertex normal is the area-weighted mean of its triangles' front normals, and the point
/// is moved a hundredth of the way towards the mean centroid of its triangles (so that a
/// vertex on a crease or a contact is measured on its own faces, not exactly on the edge).
/// Vertices no triangle uses get 0. Per instance, per vertex.
pub fn vertex_irradiance(
    instances: &[crate::scene::gltf::PrimitiveInstance],
    view: &SceneView,
    settings: &LightmapSettings,
    seed: u64,
    floor: f64,
    advance: &(dyn Fn(u64) + Sync),
) -> Vec<Vec<DVec3>> {
    let mut points: Vec<(usize, usize, DVec3, DVec3)> = Vec::new();
    for (ii, inst) in instances.iter().enumerate() {
        let n = inst.positions.len();
        let mut normal = vec![DVec3::ZERO; n];
        let mut centroid = vec![DVec3::ZERO; n];
        let mut weight = vec![0.0; n];
        for t in 0..inst.triangle_count() {
            let [a, b, c] = inst.triangle(t);
            let area = 0.5 * (b - a).cross(c - a).length();
            let nt = inst.face_normal(t);
            if nt == DVec3::ZERO {
                continue;
            }
            for k in 0..3 {
                let v = inst.indices[3 * t + k] as usize;
                normal[v] += nt * area;
                centroid[v] += (a + b + c) / 3.0 * area;
                weight[v] += area;
            }
        }
        for v in 0..n {
            if weight[v] > 0.0 {
                let nv = normal[v].normalize_or_zero();
                let x = inst.positions[v];
                let towards = centroid[v] / weight[v] - x;
                if nv != DVec3::ZERO {
                    points.push((ii, v, x + towards * 0.01, nv));
                }
            }
        }
    }
    // Vertices are irregularly spaced: each on its own.
    let values = measure_points(
        view,
        &points
            .iter()
            .map(|&(_, _, x, n)| (x, n))
            .collect::<Vec<_>>(),
        &[],
        0.0,
        &settings.meter(floor),
        seed,
        advance,
    );
    let mut out: Vec<Vec<DVec3>> = instances
        .iter()
        .map(|i| vec![DVec3::ZERO; i.positions.len()])
        .collect();
    for (&(ii, v, _, _), r) in points.iter().zip(values) {
        out[ii][v] = r.irradiance.max(DVec3::ZERO);
    }
    out
}
