//! The unlit fallback's picture per lightmap texel: the radiance a viewer should show,
//! `L = albedo x E / pi + Le`, over the same page and UVs as the lightmap.
//!
//! A viewer without lightmap support can still show the baked light when every lit material
//! becomes `KHR_materials_unlit` with one base colour texture on the lightmap UVs holding the
//! final colour (`export::unlit` tone-maps `L` and writes that glTF). Since the material has one
//! texture, albedo and emission are folded into it here:
//!
//! - **Albedo** per texel: the material's `baseColorFactor` (lowered to
//!   [`MAX_REFLECTANCE`] per channel, as the solve's reflectance is) times its
//!   `baseColorTexture` read through the texture's own `TEXCOORD_n`, sampler and image
//!   ([`crate::scene::surface`]), averaged over the texel's footprint: the texel is
//!   supersampled on a 4 x 4 grid, each sub-sample centre that lies inside a triangle
//!   (the lightmap rasterizer's centre-inside test, [`super::texels`], on a grid four times
//!   finer) maps through that triangle's barycentrics to its texture coordinates. A baked
//!   texel that no sub-sample centre of any triangle falls into (a chart's border texel, a
//!   sliver) is read at its own sample point ([`super::texels::rasterize`]: the nearest point
//!   of its nearest triangle, where its irradiance was measured).
//! - **Emission** `Le` likewise: `emissiveFactor` x strength x `emissiveTexture`.
//! - **Irradiance** `E`: the lightmap's texel (after dilation and seam stitching, HDR).
//! - Padding: `L` is dilated into the empty texels around the charts as the lightmap is
//!   (2 x padding + 1 rings), so bilinear filtering at chart borders reads chart colours.
//!
//! Inputs: the [`BakeInput`] (instances with their materials and texture coordinates), the
//! [`Layout`] and the [`Lightmap`] of the bake. Output: an [`UnlitPage`] of linear radiance in
//! the lightmap's unit over pi per steradian (W/(sr m^2) for a radiometric bake). The texel
//! loop is sequential over the triangles in input order, so sums (and the page) do not depend
//! on the thread count.

use super::texels::barycentrics_3d;
use super::{Layout, Lightmap};
use crate::scene::gltf::{BakeInput, PrimitiveInstance, MAX_REFLECTANCE};
use crate::scene::surface::{SurfaceMaterial, Surfaces, TextureRef};
use glam::{DVec2, DVec3};

/// Sub-samples per texel along each axis.
pub const SUPERSAMPLE: u32 = 4;

/// The unlit picture over the lightmap page.
#[derive(Clone, Debug)]
pub struct UnlitPage {
    /// Width in texels (the lightmap's).
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Radiance `albedo x E / pi + Le` per texel, row 0 first; padding texels dilated, texels
    /// beyond them 0.
    pub radiance: Vec<DVec3>,
    /// Texels some triangle touches (the lightmap's baked ones).
    pub covered: Vec<bool>,
}

/// One instance's material as sampled: factor, and the textures with their coordinates.
struct Shading<'a> {
    surfaces: &'a Surfaces,
    factor: DVec3,
    base: Option<(&'a TextureRef, &'a [[f32; 2]])>,
    emission: DVec3,
    emissive: Option<(&'a TextureRef, &'a [[f32; 2]])>,
}

impl<'a> Shading<'a> {
    fn new(inst: &'a PrimitiveInstance, surfaces: &'a Surfaces) -> Shading<'a> {
        let m: &SurfaceMaterial = surfaces.material(inst.material);
        // A texture whose coordinate set the primitive lacks is not applied (as in the scene
        // loader).
        let with_uv = |t: &'a Option<TextureRef>| {
            t.as_ref().and_then(|t| {
                inst.tex_coords
                    .iter()
                    .find(|(s, _)| *s == t.tex_coord)
                    .map(|(_, uv)| (t, uv.as_slice()))
            })
        };
        Shading {
            surfaces,
            factor: m.base_color.min(DVec3::splat(MAX_REFLECTANCE)),
            base: with_uv(&m.base_texture),
            emission: m.emission,
            emissive: with_uv(&m.emissive_texture),
        }
    }

    /// Albedo and emitted radiance at barycentrics `w` of the input vertices `v`.
    fn at(&self, v: [usize; 3], w: [f64; 3]) -> (DVec3, DVec3) {
        let look = |t: Option<(&TextureRef, &[[f32; 2]])>| {
            t.map_or(DVec3::ONE, |(t, uv)| {
                let mut q = [0.0; 2];
                for k in 0..3 {
                    for (c, qc) in q.iter_mut().enumerate() {
                        *qc += w[k] * uv[v[k]][c] as f64;
                    }
                }
                self.surfaces.sample(t, q)
            })
        };
        let albedo = if self.factor == DVec3::ZERO {
            DVec3::ZERO
        } else {
            self.factor * look(self.base)
        };
        let le = if self.emission == DVec3::ZERO {
            DVec3::ZERO
        } else {
            self.emission * look(self.emissive)
        };
        (albedo, le)
    }
}

/// Barycentrics of `q` in the triangle `p` (any winding; `p` not degenerate).
fn barycentrics(p: [DVec2; 3], q: DVec2) -> [f64; 3] {
    let area = (p[1] - p[0]).perp_dot(p[2] - p[0]);
    [
        (p[2] - p[1]).perp_dot(q - p[1]) / area,
        (p[0] - p[2]).perp_dot(q - p[2]) / area,
        (p[1] - p[0]).perp_dot(q - p[0]) / area,
    ]
}

/// The unlit radiance of every texel of `lightmap` (see the module doc); `padding` is the
/// bake's (`LightmapSettings::padding`).
pub fn radiance(
    input: &BakeInput,
    layout: &Layout,
    lightmap: &Lightmap,
    padding: u32,
) -> UnlitPage {
    let (w, h) = (layout.width, layout.height);
    let n = w as usize * h as usize;
    let mut albedo = vec![DVec3::ZERO; n];
    let mut emission = vec![DVec3::ZERO; n];
    let mut count = vec![0u32; n];
    let ss = SUPERSAMPLE;
    let fine = DVec2::new((w * ss) as f64, (h * ss) as f64);
    for (inst, lo) in input.instances.iter().zip(&layout.meshes) {
        let shading = Shading::new(inst, &input.surfaces);
        for t in 0..lo.indices.len() / 3 {
            if inst.face_normal(t) == DVec3::ZERO {
                continue;
            }
            let p = lo.triangle_uv(t, fine);
            let v = [0, 1, 2].map(|k| lo.xref[lo.indices[3 * t + k] as usize] as usize);
            super::texels::for_centres_inside(p.map(|a| a.to_array()), w * ss, h * ss, |x, y| {
                let q = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let (a, e) = shading.at(v, barycentrics(p, q));
                let k = (y / ss) as usize * w as usize + (x / ss) as usize;
                albedo[k] += a;
                emission[k] += e;
                count[k] += 1;
            });
        }
    }
    // Baked texels without a sub-sample inside a triangle: their own sample point.
    let mut need = false;
    for k in 0..n {
        need |= lightmap.covered[k] && count[k] == 0;
    }
    if need {
        for texel in super::texels::rasterize(&input.instances, layout) {
            let k = texel.index as usize;
            if count[k] > 0 {
                continue;
            }
            let inst = &input.instances[texel.instance as usize];
            let t = texel.triangle as usize;
            let v = [0, 1, 2].map(|c| inst.indices[3 * t + c] as usize);
            let bary = barycentrics_3d(inst.triangle(t), texel.position);
            let (a, e) = Shading::new(inst, &input.surfaces).at(v, bary);
            albedo[k] = a;
            emission[k] = e;
            count[k] = 1;
        }
    }
    let mut radiance = vec![DVec3::ZERO; n];
    let mut covered = vec![false; n];
    for k in 0..n {
        if lightmap.covered[k] && count[k] > 0 {
            let c = count[k] as f64;
            radiance[k] =
                albedo[k] / c * lightmap.irradiance[k] / std::f64::consts::PI + emission[k] / c;
            covered[k] = true;
        }
    }
    let baked = covered.clone();
    super::filter::dilate_padding(w, h, &mut radiance, &mut covered, padding);
    UnlitPage {
        width: w,
        height: h,
        radiance,
        covered: baked,
    }
}

/// The unlit fallback's vertex colours of a vertex bake: per instance, per input vertex, the
/// linear `COLOR_0` that an unlit material of base colour `t` (the material's base colour
/// texture, 1 without one; its factor set to 1) shows as the stills would: with `t0` the
/// texture at the vertex, `a` the base colour factor (lowered to [`MAX_REFLECTANCE`] as the
/// solve's reflectance is), `Le` the emission there (factor x strength x emissive texture)
/// and `T` the stills' tone mapping (`render::tonemap::map`, decoded from sRGB to linear),
/// `COLOR_0 = min(1, T(exposure x (a t0 E / pi + Le)) / t0)` per channel (`t0` = 1 without a
/// texture). A viewer then shows `t x COLOR_0`: exactly the still's colour at untextured
/// vertices and at the vertex itself, and between vertices the texture's detail over the
/// interpolated light. Vertices no triangle uses get 0.
pub fn vertex_colours(
    input: &BakeInput,
    vertex_irradiance: &[Vec<DVec3>],
    exposure: f64,
    curve: crate::render::tonemap::Curve,
) -> Vec<Vec<[f32; 3]>> {
    use crate::render::tonemap;
    input
        .instances
        .iter()
        .zip(vertex_irradiance)
        .map(|(inst, e)| {
            let shading = Shading::new(inst, &input.surfaces);
            (0..inst.positions.len())
                .map(|v| {
                    let (albedo, le) = shading.at([v; 3], [1.0, 0.0, 0.0]);
                    let ev = e.get(v).copied().unwrap_or(DVec3::ZERO);
                    let l = albedo * ev / std::f64::consts::PI + le;
                    [0, 1, 2].map(|c| {
                        // The texture's share of the albedo at the vertex.
                        let t0 = if shading.base.is_some() && shading.factor[c] > 0.0 {
                            albedo[c] / shading.factor[c]
                        } else {
                            1.0
                        };
                        let shown = tonemap::srgb_to_linear(tonemap::map(l[c], exposure, curve));
                        let colour = if t0 > 1e-6 { shown / t0 } else { shown };
                        colour.clamp(0.0, 1.0) as f32
                    })
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barycentrics_reproduce_the_point() {
        let p = [
            DVec2::new(0.0, 0.0),
            DVec2::new(4.0, 1.0),
            DVec2::new(1.0, 3.0),
        ];
        let q = DVec2::new(1.5, 1.2);
        let w = barycentrics(p, q);
        let back = p[0] * w[0] + p[1] * w[1] + p[2] * w[2];
        assert!((back - q).length() < 1e-12);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let p3 = p.map(|a| DVec3::new(a.x, 2.0, a.y));
        let w3 = barycentrics_3d(p3, DVec3::new(q.x, 2.0, q.y));
        for k in 0..3 {
            assert!((w3[k] - w[k]).abs() < 1e-12, "{w3:?} {w:?}");
        }
    }
}
