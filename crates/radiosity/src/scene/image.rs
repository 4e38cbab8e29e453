//! Image readers: textures (8-bit sRGB through the `image` crate, decoded to linear RGB) and
//! linear OpenEXR images (references and renders, for comparisons).
//!
//! Role: the loader side of raster files; `export::image` writes, this module reads, so only
//! `scene` reads input files. Inputs: a path. Outputs: a [`Texture`] (the scene's reflectance
//! maps) or an [`Image`] (radiance W/(sr m^2), as `render` makes them). Errors name the file
//! (and, for a non-finite EXR pixel, the pixel).
//!
//! Invariant: textures are converted to linear RGB once, here (the sRGB transfer function of
//! IEC 61966-2-1); EXR values are taken as linear and kept as f32.

use super::Texture;
use crate::error::{Error, Result};
use crate::image::Image;
use std::path::Path;

/// The largest width or height [`read_exr`] accepts: the renders' own limit
/// (`render.width`, `render.height`), so every image this program writes reads back; a
/// larger header is taken as damaged rather than allocated (16384^2 pixels are 3 GiB).
pub const MAX_EXR_SIDE: usize = 16384;

/// Reads a linear RGB OpenEXR file (for comparisons and tests).
///
/// The header is read and checked before any pixel is allocated: a side above
/// [`MAX_EXR_SIDE`], or an uncompressed layer larger than the file, is an error (a damaged
/// header would otherwise ask for gigabytes and abort the process). NaN or infinite pixels
/// are an error naming the first one: no metric means anything with them.
pub fn read_exr(path: &Path) -> Result<Image> {
    let file = path.display().to_string();
    let cannot = |e: exr::error::Error| Error::input(&file, format!("cannot read EXR: {e}"));
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(cannot)?;
    let file_len = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    for h in meta.headers.iter() {
        let (w, hgt) = (h.layer_size.width(), h.layer_size.height());
        if w > MAX_EXR_SIDE || hgt > MAX_EXR_SIDE {
            return Err(Error::input(
                &file,
                format!(
                    "the EXR header declares a {w} x {hgt} pixel data window, larger than {MAX_EXR_SIDE} x {MAX_EXR_SIDE}: the file is damaged or not an image this program reads; re-export it"
                ),
            ));
        }
        if h.compression == exr::compression::Compression::Uncompressed {
            // Each channel's samples, stored raw: a lower bound of the file's size.
            let bytes: u128 = h
                .channels
                .list
                .iter()
                .map(|c| {
                    let (sx, sy) = (c.sampling.x().max(1), c.sampling.y().max(1));
                    (w / sx) as u128 * (hgt / sy) as u128 * c.sample_type.bytes_per_sample() as u128
                })
                .sum();
            if bytes > file_len as u128 {
                return Err(Error::input(
                    &file,
                    format!(
                        "the EXR header declares {w} x {hgt} uncompressed pixels ({bytes} bytes), more than the file's {file_len} bytes hold: it is truncated or damaged; re-export it"
                    ),
                ));
            }
        }
    }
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
    .map_err(cannot)?;
    let (w, h, pixels) = img.layer_data.channel_data.pixels;
    if let Some(k) = pixels.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(Error::input(
            &file,
            format!(
                "pixel (x {}, y {}) (from the top-left) is {:?}, not a finite number; every pixel must be finite for a comparison (fix the image or the renderer that wrote it)",
                k % w,
                k / w,
                pixels[k]
            ),
        ));
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal uncompressed scan-line EXR (float B, G, R) whose header declares the data
    /// window `(0, 0)-(w-1, h-1)` but which holds `lines` scan lines of 32 pixels of 0.5.
    fn exr_bytes(w: i32, h: i32, lines: usize) -> Vec<u8> {
        fn attr(out: &mut Vec<u8>, name: &str, kind: &str, value: &[u8]) {
            out.extend(name.as_bytes());
            out.push(0);
            out.extend(kind.as_bytes());
            out.push(0);
            out.extend((value.len() as i32).to_le_bytes());
            out.extend(value);
        }
        let mut channels = Vec::new();
        for c in ["B", "G", "R"] {
            channels.extend(c.as_bytes());
            channels.push(0);
            channels.extend(2i32.to_le_bytes()); // FLOAT
            channels.extend([0, 0, 0, 0]);
            channels.extend(1i32.to_le_bytes());
            channels.extend(1i32.to_le_bytes());
        }
        channels.push(0);
        let window: Vec<u8> = [0, 0, w - 1, h - 1]
            .iter()
            .flat_map(|v: &i32| v.to_le_bytes())
            .collect();
        let mut out = vec![0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0];
        attr(&mut out, "channels", "chlist", &channels);
        attr(&mut out, "compression", "compression", &[0]);
        attr(&mut out, "dataWindow", "box2i", &window);
        attr(&mut out, "displayWindow", "box2i", &window);
        attr(&mut out, "lineOrder", "lineOrder", &[0]);
        attr(&mut out, "pixelAspectRatio", "float", &1f32.to_le_bytes());
        attr(&mut out, "screenWindowCenter", "v2f", &[0; 8]);
        attr(&mut out, "screenWindowWidth", "float", &1f32.to_le_bytes());
        out.push(0);
        let line: Vec<u8> = (0..3 * 32).flat_map(|_| 0.5f32.to_le_bytes()).collect();
        let start = out.len() + 8 * lines;
        for y in 0..lines {
            out.extend(((start + y * (8 + line.len())) as u64).to_le_bytes());
        }
        for y in 0..lines {
            out.extend((y as i32).to_le_bytes());
            out.extend((line.len() as i32).to_le_bytes());
            out.extend(&line);
        }
        out
    }

    /// A header declaring 100001 x 100001 pixels (120 GB) in a 1 KB file is refused from
    /// the header, naming the file and the size, without allocating (it aborted before).
    #[test]
    fn an_exr_declaring_more_pixels_than_it_holds_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        for (name, w, h) in [("huge.exr", 100_001, 100_001), ("long.exr", 32, 16384)] {
            let path = dir.path().join(name);
            std::fs::write(&path, exr_bytes(w, h, 1)).unwrap();
            let e = read_exr(&path).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(&format!("{w} x {h}")), "{e}");
        }
        // The same writer's complete file reads.
        let ok = dir.path().join("ok.exr");
        std::fs::write(&ok, exr_bytes(32, 2, 2)).unwrap();
        let img = read_exr(&ok).unwrap();
        assert_eq!((img.width, img.height), (32, 2));
        assert!(img.pixels.iter().all(|p| *p == [0.5; 3]));
    }

    /// NaN and infinite pixels are refused naming the file and the first such pixel.
    #[test]
    fn an_exr_with_a_non_finite_pixel_names_it() {
        let dir = tempfile::tempdir().unwrap();
        for (name, bad) in [("nan.exr", f32::NAN), ("inf.exr", f32::INFINITY)] {
            let mut img = Image {
                width: 8,
                height: 6,
                pixels: vec![[0.5; 3]; 48],
            };
            img.pixels[4 * 8 + 3][1] = bad;
            img.pixels[5 * 8 + 7][0] = bad;
            let path = dir.path().join(name);
            crate::export::image::write_exr(&path, &img).unwrap();
            let e = read_exr(&path).unwrap_err().to_string();
            assert!(
                e.contains(name) && e.contains("(x 3, y 4)") && e.contains("not a finite"),
                "{e}"
            );
        }
    }
}
