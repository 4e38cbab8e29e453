//! Image readers: textures (8-bit sRGB through the `image` crate, decoded to linear RGB) and
//! linear OpenEXR images (references and renders, for comparisons).
//!
//! Role: the loader side of raster files; `export::image` writes, this module reads, so only
//! `scene` reads input files. Inputs: a path. Outputs: a [`Texture`] (the scene's reflectance
//! maps) or an [`Image`] (radiance W/(sr m^2), as `render` makes them). Errors name the file.
//!
//! Invariant: textures are converted to linear RGB once, here (the sRGB transfer function of
//! IEC 61966-2-1); EXR values are taken as linear and kept as f32.

use super::Texture;
use crate::error::{Error, Result};
use crate::image::Image;
use std::path::Path;

/// Reads a linear RGB OpenEXR file (for comparisons and tests).
pub fn read_exr(path: &Path) -> Result<Image> {
    type Px = (usize, usize, Vec<[f32; 3]>);
    let img = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |res, _| -> Px {
            (
                res.width(),
                res.height(),
                vec![[0f32; 3]; res.width() * res.height()],
            )
        },
        |px: &mut Px, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            px.2[pos.y() * px.0 + pos.x()] = [r, g, b];
        },
    )
    .map_err(|e| Error::input(path.display().to_string(), format!("cannot read EXR: {e}")))?;
    let (w, h, pixels) = img.layer_data.channel_data.pixels;
    Ok(Image {
        width: w as u32,
        height: h as u32,
        pixels,
    })
}

/// Loads an 8-bit sRGB texture and converts it to linear RGB.
pub fn load_texture(path: &Path) -> Result<Texture> {
    let img = ::image::open(path)
        .map_err(|e| {
            Error::input(
                path.display().to_string(),
                format!("cannot read texture: {e}"),
            )
        })?
        .to_rgb8();
    let (width, height) = img.dimensions();
    if width == 0 || height == 0 {
        return Err(Error::input(path.display().to_string(), "texture is empty"));
    }
    let lut: Vec<f32> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0)).collect();
    let texels = img
        .pixels()
        .map(|p| [lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]])
        .collect();
    Ok(Texture {
        path: path.display().to_string(),
        width,
        height,
        texels,
    })
}

/// The sRGB transfer function's inverse (IEC 61966-2-1): an encoded value in [0, 1] to linear.
pub(crate) fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}
