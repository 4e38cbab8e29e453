//! Lightmap UVs: the input's own TEXCOORD_1 when it is valid, else an unwrap and packing of
//! every primitive instance into an atlas with the `uvunwrap` crate: one page, or, with
//! `LightmapSettings::paged`, as many pages of `size` x `size` texels as the fixed texel
//! density needs (how engines lay out lightmaps: Unity's "max lightmap size", Godot's slices).
//!
//! Input: the glTF's primitive instances in world space (a mesh drawn by two nodes is two
//! instances: each needs its own texels) and [`LightmapSettings`]. Output: a [`Layout`]: the
//! atlas size and, per instance, its vertices (each an input vertex `xref` with a lightmap
//! `uv`, v down as in glTF: (0, 0) is the top-left corner of texel row 0) and triangles (the
//! input's, in order, indexing the new vertices).
//!
//! Pages are stacked: the bake sees one image of `width` x `height` texels holding the
//! `pages` pages one below the other (page p's rows are `p * height / pages` onwards), and
//! every `uv` is in [0, 1] over that stack, so rasterizing, dilation and seam stitching need
//! no notion of pages (a chart lies on one page; charts keep `padding` texels from the page
//! edges, so dilation never crosses into the next page). The exporters split the stack back
//! into pages ([`Layout::page_of`], [`page_uv`]). A triangle lies on one page.
//!
//! Validity of an input TEXCOORD_1 (every instance must have one, and each mesh may be drawn
//! once only, since instances need distinct texels): finite, within [0, 1], no triangle with
//! area in the scene but none in UV, some texel centre inside a triangle and none inside two
//! at the chosen page size. Otherwise the warning says why and the meshes are unwrapped.
//!
//! Unwrapping runs on world positions, so the texel density is the same everywhere (a scaled
//! node gets texels by its world size); `uvunwrap` is built without its `faer` solver, so the
//! atlas is bit-identical on every machine and thread count.

use super::LightmapSettings;
use crate::error::{Error, Result};
use crate::scene::gltf::PrimitiveInstance;
use crate::scene::Warning;

/// The largest lightmap side in texels: a page of 8192 x 8192 texels takes about 8 GB while
/// it bakes (about 120 bytes per texel: candidates, sample points, values).
pub const MAX_SIDE: u32 = 8192;

/// The lightmap UVs of every instance.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Width in texels (of every page).
    pub width: u32,
    /// Height in texels of the stack of all pages (`pages` times a page's height).
    pub height: u32,
    /// Pages in the stack (1 unless the layout is paged).
    pub pages: u32,
    /// Per instance, in the input's order.
    pub meshes: Vec<LaidOut>,
    /// Share of the atlas' texels covered by charts (0..1).
    pub utilization: f64,
    /// Texels per metre.
    pub texels_per_unit: f64,
    /// Charts in the atlas (0 when the input's UVs were kept).
    pub charts: u32,
    /// The input's TEXCOORD_1 was kept (vertices and triangles unchanged).
    pub kept_input_uvs: bool,
}

impl Layout {
    /// The instances' own vertices and triangles, without lightmap UVs (a vertex bake's
    /// layout: nothing is remapped).
    pub fn identity(instances: &[PrimitiveInstance]) -> Layout {
        Layout {
            width: 0,
            height: 0,
            pages: 1,
            meshes: instances
                .iter()
                .map(|i| LaidOut {
                    xref: (0..i.positions.len() as u32).collect(),
                    uv: vec![[0.0; 2]; i.positions.len()],
                    indices: i.indices.clone(),
                })
                .collect(),
            utilization: 0.0,
            texels_per_unit: 0.0,
            charts: 0,
            kept_input_uvs: true,
        }
    }

    /// Height of one page in texels.
    pub fn page_height(&self) -> u32 {
        self.height / self.pages.max(1)
    }

    /// The page of triangle `t` of `mesh` (the page its UV centroid lies on).
    pub fn page_of(&self, mesh: &LaidOut, t: usize) -> u32 {
        let v: f64 = (0..3)
            .map(|k| mesh.uv[mesh.indices[3 * t + k] as usize][1] as f64)
            .sum::<f64>()
            / 3.0;
        ((v * self.pages as f64).floor().max(0.0) as u32).min(self.pages.saturating_sub(1))
    }
}

/// A stacked `uv` (see the module doc) in [0, 1] coordinates of its `page` of `pages`.
pub fn page_uv(uv: [f32; 2], page: u32, pages: u32) -> [f32; 2] {
    let v = uv[1] as f64 * pages as f64 - page as f64;
    [uv[0], v.clamp(0.0, 1.0) as f32]
}

/// One instance's vertices and triangles with lightmap UVs.
#[derive(Clone, Debug, PartialEq)]
pub struct LaidOut {
    /// Per new vertex: the input vertex it copies.
    pub xref: Vec<u32>,
    /// Per new vertex: the lightmap UV in [0, 1] page coordinates (v down).
    pub uv: Vec<[f32; 2]>,
    /// Triangles into the new vertices (the input's triangles, in order).
    pub indices: Vec<u32>,
}

impl LaidOut {
    /// Triangle `t`'s lightmap UVs times `scale` (the page size: texel units).
    pub fn triangle_uv(&self, t: usize, scale: glam::DVec2) -> [glam::DVec2; 3] {
        let idx = &self.indices[3 * t..3 * t + 3];
        [0, 1, 2].map(|k| glam::DVec2::from(self.uv[idx[k] as usize].map(f64::from)) * scale)
    }

    /// The lightmap UV ([0, 1] over the page) at barycentrics `bary` of triangle `t`.
    pub fn uv_at(&self, t: usize, bary: [f64; 3]) -> glam::DVec2 {
        (0..3)
            .map(|k| {
                glam::DVec2::from(self.uv[self.indices[3 * t + k] as usize].map(f64::from))
                    * bary[k]
            })
            .sum()
    }
}

/// The layout for `instances`: their TEXCOORD_1 if `settings.keep_uvs` and it is valid, else
/// an unwrap; warnings say which and why.
pub fn layout(
    instances: &[PrimitiveInstance],
    settings: &LightmapSettings,
    file: &str,
) -> Result<(Layout, Vec<Warning>)> {
    let mut warnings = Vec::new();
    if instances.is_empty() {
        return Err(Error::input(
            file,
            "has no triangle primitive to bake a lightmap on (no mesh node in its scene)",
        ));
    }
    if settings.keep_uvs {
        match kept(instances, settings) {
            Ok(l) => return Ok((l, warnings)),
            Err(Some(why)) => warnings.push(Warning(format!(
                "{file}: its TEXCOORD_1 cannot serve as lightmap UVs ({why}); the meshes are unwrapped"
            ))),
            Err(None) => {}
        }
    }
    Ok((unwrap(instances, settings, file)?, warnings))
}

/// The input's TEXCOORD_1 as the layout; Err(None) when some instance has none, Err(Some)
/// with the reason when they are there but invalid.
fn kept(
    instances: &[PrimitiveInstance],
    settings: &LightmapSettings,
) -> std::result::Result<Layout, Option<String>> {
    if instances.iter().any(|i| i.lightmap_uvs.is_none()) {
        return Err(None);
    }
    let mut seen = std::collections::HashMap::new();
    for i in instances {
        if let Some(other) = seen.insert((i.mesh, i.primitive), &i.name) {
            return Err(Some(format!(
                "mesh {} is drawn by two nodes ({other} and {}), which need texels of their own",
                i.mesh, i.name
            )));
        }
    }
    for i in instances {
        let uv = i.lightmap_uvs.as_ref().unwrap();
        for &k in &i.indices {
            let [u, v] = uv[k as usize];
            if !(u.is_finite()
                && v.is_finite()
                && (0.0..=1.0).contains(&u)
                && (0.0..=1.0).contains(&v))
            {
                return Err(Some(format!(
                    "{}: vertex {k} has ({u}, {v}), outside [0, 1]",
                    i.name
                )));
            }
        }
    }
    // A triangle with area in the scene but none in TEXCOORD_1 (its UVs collinear or
    // coincident) would get no texel: it would bake black, and an all-degenerate set sizes a
    // --texel-size page from a UV area of 0. Relative tests, as the scene validator's.
    for i in instances {
        let uv = i.lightmap_uvs.as_ref().unwrap();
        for t in 0..i.triangle_count() {
            let [p, q, r] = i.triangle(t);
            let area = 0.5 * (q - p).cross(r - p).length();
            let extent = (q - p).length().max((r - p).length());
            if !(area > 1e-12 * extent * extent) {
                continue; // Degenerate in the scene too: no texels needed.
            }
            let c = [0, 1, 2].map(|k| uv[i.indices[3 * t + k] as usize].map(f64::from));
            let (e1, e2) = (
                [c[1][0] - c[0][0], c[1][1] - c[0][1]],
                [c[2][0] - c[0][0], c[2][1] - c[0][1]],
            );
            let uv_area = 0.5 * (e1[0] * e2[1] - e2[0] * e1[1]).abs();
            let uv_extent = (e1[0].hypot(e1[1])).max(e2[0].hypot(e2[1]));
            if !(uv_area > 1e-12 * uv_extent * uv_extent) || uv_area == 0.0 {
                return Err(Some(format!(
                    "{}: triangle {t} has area in the scene but none in TEXCOORD_1 (its UVs are collinear or coincide)",
                    i.name
                )));
            }
        }
    }
    // The page: the set size, or the texel size's density over the UV area used.
    let (width, height, texels_per_unit) = match settings.texel_size {
        None => {
            let s = settings.size;
            let (area, uv_area) = areas(instances);
            (
                s,
                s,
                (uv_area * (s as f64).powi(2) / area.max(1e-300)).sqrt(),
            )
        }
        Some(ts) => {
            let (area, uv_area) = areas(instances);
            let s = ((area / uv_area.max(1e-300)).sqrt() / ts)
                .ceil()
                .clamp(8.0, MAX_SIDE as f64) as u32;
            (s, s, 1.0 / ts)
        }
    };
    // Overlaps: a texel centre inside triangles of two different instances, or of two
    // triangles of one instance that share no vertex position.
    let mut owner: Vec<u32> = vec![u32::MAX; width as usize * height as usize];
    let mut covered = 0usize;
    for (ii, inst) in instances.iter().enumerate() {
        let uv = inst.lightmap_uvs.as_ref().unwrap();
        for t in 0..inst.triangle_count() {
            let p = [0, 1, 2].map(|c| {
                let [u, v] = uv[inst.indices[3 * t + c] as usize];
                [u as f64 * width as f64, v as f64 * height as f64]
            });
            let mut overlap = false;
            super::texels::for_centres_inside(p, width, height, |x, y| {
                let k = y as usize * width as usize + x as usize;
                if owner[k] != u32::MAX {
                    overlap = true;
                }
                owner[k] = ii as u32;
                covered += 1;
            });
            if overlap {
                return Err(Some(format!(
                    "{}: triangle {t} overlaps another triangle in TEXCOORD_1",
                    inst.name
                )));
            }
        }
    }
    if covered == 0 {
        return Err(Some(format!(
            "no texel centre of the {width} x {height} page falls inside any of its triangles"
        )));
    }
    Ok(Layout {
        width,
        height,
        pages: 1,
        meshes: instances
            .iter()
            .map(|i| LaidOut {
                xref: (0..i.positions.len() as u32).collect(),
                uv: i.lightmap_uvs.clone().unwrap(),
                indices: i.indices.clone(),
            })
            .collect(),
        utilization: covered as f64 / (width as f64 * height as f64),
        texels_per_unit,
        charts: 0,
        kept_input_uvs: true,
    })
}

/// World area and TEXCOORD_1 area of all instances' triangles.
fn areas(instances: &[PrimitiveInstance]) -> (f64, f64) {
    let (mut a, mut b) = (0.0, 0.0);
    for i in instances {
        let uv = i.lightmap_uvs.as_ref();
        for t in 0..i.triangle_count() {
            let [p, q, r] = i.triangle(t);
            a += 0.5 * (q - p).cross(r - p).length();
            if let Some(uv) = uv {
                let c = [0, 1, 2].map(|k| uv[i.indices[3 * t + k] as usize].map(|x| x as f64));
                b += 0.5
                    * ((c[1][0] - c[0][0]) * (c[2][1] - c[0][1])
                        - (c[2][0] - c[0][0]) * (c[1][1] - c[0][1]))
                        .abs();
            }
        }
    }
    (a, b)
}

/// Unwraps and packs every instance into one page, or into pages of `settings.size` when
/// `settings.paged` (stacked: see the module doc).
fn unwrap(
    instances: &[PrimitiveInstance],
    settings: &LightmapSettings,
    file: &str,
) -> Result<Layout> {
    let positions: Vec<Vec<[f32; 3]>> = instances
        .iter()
        .map(|i| i.positions.iter().map(|p| p.as_vec3().to_array()).collect())
        .collect();
    let inputs: Vec<uvunwrap::MeshInput> = instances
        .iter()
        .zip(&positions)
        .map(|(i, p)| uvunwrap::MeshInput::new(p, &i.indices))
        .collect();
    let paged = settings.paged && settings.texel_size.is_some();
    let density = match settings.texel_size {
        Some(ts) => uvunwrap::Density::Fixed {
            texels_per_unit: (1.0 / ts) as f32,
            page_size: paged.then_some(settings.size),
        },
        None => uvunwrap::Density::Auto {
            page_size: settings.size,
        },
    };
    let options = uvunwrap::Options {
        density,
        padding: settings.padding,
        ..uvunwrap::Options::default()
    };
    let atlas = uvunwrap::generate(&inputs, &options).map_err(|e| {
        let hint = if paged {
            "a chart does not fit one page: give a larger --lightmap-size or --texel-size"
        } else {
            "try another --texel-size or --lightmap-size"
        };
        Error::input(
            file,
            format!("the lightmap UVs could not be made: {e}; {hint}"),
        )
    })?;
    if atlas.page_count > 1 && !paged {
        return Err(Error::input(
            file,
            format!(
                "the lightmap charts need {} pages of {} x {} texels; give a larger --lightmap-size, or --texel-size with --lightmap-size for pages",
                atlas.page_count, atlas.width, atlas.height
            ),
        ));
    }
    if atlas.width > MAX_SIDE || atlas.height > MAX_SIDE {
        return Err(Error::input(
            file,
            format!(
                "the lightmap would be {} x {} texels; give a larger --texel-size, or --lightmap-size with it for pages",
                atlas.width, atlas.height
            ),
        ));
    }
    let pages = atlas.page_count.max(1);
    let texels = atlas.width as u64 * atlas.height as u64 * pages as u64;
    if texels > MAX_SIDE as u64 * MAX_SIDE as u64 {
        return Err(Error::input(
            file,
            format!(
                "the lightmap would be {pages} pages of {} x {} texels ({texels} texels, more than the {} a bake can hold in memory); give a larger --texel-size",
                atlas.width,
                atlas.height,
                MAX_SIDE as u64 * MAX_SIDE as u64
            ),
        ));
    }
    // Page-local v -> the stack's v (exact for one page).
    let stacked = |uv: [f32; 2], page: Option<u32>| -> [f32; 2] {
        if pages == 1 {
            uv
        } else {
            let p = page.unwrap_or(0).min(pages - 1) as f64;
            [uv[0], ((p + uv[1] as f64) / pages as f64) as f32]
        }
    };
    Ok(Layout {
        width: atlas.width,
        height: atlas.height * pages,
        pages,
        meshes: atlas
            .meshes
            .iter()
            .map(|m| LaidOut {
                xref: m.vertices.iter().map(|v| v.xref).collect(),
                uv: m.vertices.iter().map(|v| stacked(v.uv, v.page)).collect(),
                indices: m.indices.clone(),
            })
            .collect(),
        utilization: atlas.utilization as f64,
        texels_per_unit: atlas.texels_per_unit as f64,
        charts: atlas.chart_count,
        kept_input_uvs: false,
    })
}
