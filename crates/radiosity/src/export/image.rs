//! PNG (tone-mapped 8-bit sRGB) and OpenEXR (linear float radiance) writers; the EXR reader
//! is on the loader side, `scene::image::read_exr`.

use super::write_atomic;
use crate::error::{Error, Result};
use crate::render::{tonemap, Image};
use std::path::Path;

/// Writes `img` tone-mapped with `scale` and `curve` as PNG.
pub fn write_png(path: &Path, img: &Image, scale: f64, curve: tonemap::Curve) -> Result<()> {
    write_png_rgb8(
        path,
        &tonemap::to_srgb8(img, scale, curve),
        img.width,
        img.height,
    )
}

/// Writes 8-bit RGB pixels as PNG.
pub fn write_png_rgb8(path: &Path, bytes: &[u8], width: u32, height: u32) -> Result<()> {
    write_atomic(
        path,
        &png_rgb8(bytes, width, height, &path.display().to_string())?,
    )
}

/// 8-bit RGB pixels as PNG bytes; `what` names the output in an error.
pub fn png_rgb8(bytes: &[u8], width: u32, height: u32, what: &str) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    ::image::ImageEncoder::write_image(
        ::image::codecs::png::PngEncoder::new(&mut out),
        bytes,
        width,
        height,
        ::image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| Error::Output {
        path: what.to_string(),
        message: format!("PNG encoding failed: {e}"),
    })?;
    Ok(out)
}

/// Writes `img` as a linear RGB float32 OpenEXR file (radiance, W/(sr m^2)).
pub fn write_exr(path: &Path, img: &Image) -> Result<()> {
    use exr::prelude::WritableImage;
    let (w, h) = (img.width as usize, img.height as usize);
    let channels = exr::prelude::SpecificChannels::rgb(|pos: exr::prelude::Vec2<usize>| {
        let p: [f32; 3] = img.pixels[pos.y() * w + pos.x()];
        (p[0], p[1], p[2])
    });
    let image = exr::prelude::Image::from_channels((w, h), channels);
    let mut buf = std::io::Cursor::new(Vec::new());
    // Compressing blocks in parallel writes them in completion order: the same pixels could
    // give different files from run to run. Sequential writing keeps outputs byte-identical.
    image
        .write()
        .non_parallel()
        .to_buffered(&mut buf)
        .map_err(|e| Error::Output {
            path: path.display().to_string(),
            message: format!("EXR encoding failed: {e}"),
        })?;
    write_atomic(path, buf.get_ref())
}
