//! Tone mapping: linear radiance -> 8-bit sRGB. Exposure is a scale factor (automatic: the
//! log-average luminance of the image maps to middle grey 0.18, Reinhard et al. 2002), then an
//! optional filmic curve (Narkowicz's fit of the ACES reference rendering transform), then the
//! sRGB transfer function (IEC 61966-2-1).

use super::Image;
use serde::{Deserialize, Serialize};

/// Tone curve applied after exposure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Curve {
    /// Clip at 1.
    Linear,
    /// ACES filmic approximation.
    Filmic,
}

/// Rec. 709 luminance of linear RGB.
pub fn luminance(c: [f32; 3]) -> f64 {
    0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64
}

/// Exposure scale that maps the log-average luminance of `img` to 0.18, times 2^`ev`.
pub fn auto_exposure(img: &Image, ev: f64) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for p in &img.pixels {
        let l = luminance(*p);
        if l > 0.0 {
            sum += (l + 1e-6).ln();
            n += 1;
        }
    }
    let avg = if n > 0 { (sum / n as f64).exp() } else { 1.0 };
    0.18 / avg * 2f64.powf(ev)
}

/// sRGB transfer function of a linear value in [0, 1].
pub fn linear_to_srgb(c: f64) -> f64 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The inverse of [`linear_to_srgb`]: an sRGB-encoded value in [0, 1] to linear (f64; the
/// texture decoder keeps its own f32 one, `scene::image::srgb_to_linear`).
pub fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn aces(x: f64) -> f64 {
    (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)
}

/// Maps one linear radiance value to display [0, 1].
pub fn map(c: f64, scale: f64, curve: Curve) -> f64 {
    let x = (c * scale).max(0.0);
    let y = match curve {
        Curve::Linear => x,
        Curve::Filmic => aces(x),
    };
    linear_to_srgb(y.clamp(0.0, 1.0))
}

/// Tone-maps to 8-bit sRGB, RGB interleaved.
pub fn to_srgb8(img: &Image, scale: f64, curve: Curve) -> Vec<u8> {
    img.pixels
        .iter()
        .flat_map(|p| p.map(|c| (map(c as f64, scale, curve) * 255.0 + 0.5) as u8))
        .collect()
}
