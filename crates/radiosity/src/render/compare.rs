//! Image comparison: relative RMSE, maximum error and a false-colour difference image, for
//! checking a render against a reference (`radiosity compare A.exr B.exr`).

use super::{tonemap, Image};
use serde::Serialize;

/// Error of `a` against the reference `b`.
#[derive(Clone, Debug, Serialize)]
pub struct Metrics {
    /// sqrt(mean((a - b)^2)) / sqrt(mean(b^2)) over all pixels and channels.
    pub relative_rmse: f64,
    /// Largest absolute difference of any channel, W/(sr m^2).
    pub max_abs_error: f64,
    /// Mean of `a` over mean of `b` minus 1 (luminance).
    pub mean_bias: f64,
}

/// Compares `a` with the reference `b` (same size); None when the sizes differ.
pub fn compare(a: &Image, b: &Image) -> Option<Metrics> {
    if (a.width, a.height) != (b.width, b.height) {
        return None;
    }
    let (mut se, mut sb, mut max, mut la, mut lb) = (0.0, 0.0, 0.0f64, 0.0, 0.0);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let d = p[c] as f64 - q[c] as f64;
            se += d * d;
            sb += (q[c] as f64).powi(2);
            max = max.max(d.abs());
        }
        la += tonemap::luminance(*p);
        lb += tonemap::luminance(*q);
    }
    Some(Metrics {
        relative_rmse: (se / sb.max(1e-300)).sqrt(),
        max_abs_error: max,
        mean_bias: la / lb.max(1e-300) - 1.0,
    })
}

/// False-colour image of the relative luminance difference (a - b) / mean(b): blue where `a`
/// is darker, red where it is brighter, white where they agree; saturates at +-`range`.
pub fn difference_image(a: &Image, b: &Image, range: f64) -> Vec<u8> {
    let mean: f64 =
        b.pixels.iter().map(|p| tonemap::luminance(*p)).sum::<f64>() / b.pixels.len().max(1) as f64;
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| {
            let r = ((tonemap::luminance(*p) - tonemap::luminance(*q)) / mean.max(1e-300) / range)
                .clamp(-1.0, 1.0);
            let (lo, hi) = ((1.0 - r.max(0.0)) * 255.0, (1.0 + r.min(0.0)) * 255.0);
            // r > 0: fade green and blue (red); r < 0: fade red and green (blue).
            [hi as u8, (lo.min(hi)) as u8, lo as u8]
        })
        .collect()
}
