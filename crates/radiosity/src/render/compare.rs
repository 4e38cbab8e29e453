//! Image comparison: relative RMSE, maximum error and a false-colour difference image, for
//! checking a render against a reference (`radiosity compare A.exr B.exr`).
//!
//! A path-traced reference of a hard scene (the Veach door: all light through a door gap) is
//! never converged on a laptop, and its own noise adds to any error measured against it:
//! E[(a - r)^2] = (a - truth)^2 + var(r). [`compare_with_halves`] takes the reference as two
//! independent halves (renders with different seeds, equal sample counts), uses their mean r,
//! estimates var(r) per pixel and channel as (h1 - h2)^2 / 4, and subtracts it from the squared
//! error and from the reference's squared norm (unbiased; its own spread is small when there are
//! many pixels).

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

/// Error of an image against a noisy reference given as two independent halves.
#[derive(Clone, Debug, Serialize)]
pub struct NoisyMetrics {
    /// Relative RMSE against the truth, estimated: the reference's noise subtracted (0 when the
    /// image is closer to the truth than the noise can resolve).
    pub relative_rmse: f64,
    /// Relative RMSE against the mean of the halves, noise included.
    pub relative_rmse_raw: f64,
    /// The reference's own relative RMSE against the truth (its noise), estimated.
    pub reference_noise: f64,
    /// Errors below this cannot be told apart from zero: sqrt of two standard deviations of
    /// the noise-subtracted squared error, relative (it shrinks with the pixel count as
    /// N^-1/4, times the reference's noise).
    pub resolution: f64,
    /// Largest absolute difference from the mean of the halves (noise included), W/(sr m^2).
    pub max_abs_error: f64,
    /// Mean of `a` over the mean of the reference minus 1 (luminance).
    pub mean_bias: f64,
}

/// The pixel-wise mean of two images of the same size (the reference made of two halves);
/// None when the sizes differ.
pub fn mean_image(h1: &Image, h2: &Image) -> Option<Image> {
    if (h1.width, h1.height) != (h2.width, h2.height) {
        return None;
    }
    Some(Image {
        width: h1.width,
        height: h1.height,
        pixels: h1
            .pixels
            .iter()
            .zip(&h2.pixels)
            .map(|(p, q)| [0, 1, 2].map(|c| 0.5 * (p[c] + q[c])))
            .collect(),
    })
}

/// Compares `a` with the reference given as two independent halves `h1` and `h2` (see the
/// module docs); None when the sizes differ.
pub fn compare_with_halves(a: &Image, h1: &Image, h2: &Image) -> Option<NoisyMetrics> {
    let mean = mean_image(h1, h2)?;
    let raw = compare(a, &mean)?;
    let (mut se, mut sr, mut noise) = (0.0f64, 0.0f64, 0.0f64);
    // Sums of the per-sample difference d^2 - n^2 and of its square, for its spread.
    let (mut s1, mut s2, mut n) = (0.0f64, 0.0f64, 0.0f64);
    for ((p, r), (x, y)) in a
        .pixels
        .iter()
        .zip(&mean.pixels)
        .zip(h1.pixels.iter().zip(&h2.pixels))
    {
        for c in 0..3 {
            let d2 = (p[c] as f64 - r[c] as f64).powi(2);
            let n2 = (x[c] as f64 - y[c] as f64).powi(2) / 4.0;
            se += d2;
            sr += (r[c] as f64).powi(2);
            noise += n2;
            s1 += d2 - n2;
            s2 += (d2 - n2).powi(2);
            n += 1.0;
        }
    }
    let truth_norm = (sr - noise).max(1e-300);
    let sd_sum = (s2 - s1 * s1 / n.max(1.0)).max(0.0).sqrt();
    Some(NoisyMetrics {
        relative_rmse: ((se - noise).max(0.0) / truth_norm).sqrt(),
        relative_rmse_raw: raw.relative_rmse,
        reference_noise: (noise / truth_norm).sqrt(),
        resolution: (2.0 * sd_sum / truth_norm).sqrt(),
        max_abs_error: raw.max_abs_error,
        mean_bias: raw.mean_bias,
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A 4 % error is recovered from under a reference whose own noise is five times larger.
    #[test]
    fn noise_of_the_reference_is_subtracted() {
        let mut rng = rand_pcg::Pcg32::seed_from_u64(9);
        let (w, h) = (200u32, 150u32);
        let truth: Vec<[f32; 3]> = (0..w * h)
            .map(|i| {
                let x = (i % w) as f32 / w as f32;
                [1.0 + x, 0.5 + 0.2 * x, 2.0 - x]
            })
            .collect();
        let img = |px: Vec<[f32; 3]>| Image {
            width: w,
            height: h,
            pixels: px,
        };
        // Ours: a smooth +-4 % error pattern, no noise.
        let ours = img(truth
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let e = if (i / 7) % 2 == 0 { 1.04 } else { 0.96 };
                t.map(|v| v * e)
            })
            .collect());
        // Halves: the truth plus independent noise of 28 % each (20 % for their mean).
        let mut noisy = || {
            img(truth
                .iter()
                .map(|t| {
                    t.map(|v| {
                        let g: f32 = (0..12).map(|_| rng.gen::<f32>()).sum::<f32>() - 6.0;
                        v * (1.0 + 0.2 * std::f32::consts::SQRT_2 * g)
                    })
                })
                .collect())
        };
        let (h1, h2) = (noisy(), noisy());
        let m = compare_with_halves(&ours, &h1, &h2).unwrap();
        assert!(m.relative_rmse_raw > 0.15, "raw {}", m.relative_rmse_raw);
        assert!(
            (m.reference_noise - 0.2).abs() < 0.01,
            "noise {}",
            m.reference_noise
        );
        assert!(
            (m.relative_rmse - 0.04).abs() < 0.004,
            "corrected {}",
            m.relative_rmse
        );
        // The truth itself comes out at (almost) zero error.
        // The truth itself comes out below the stated resolution (about 2 % here: 90,000
        // samples under 20 % noise), and 4 % is above it.
        let exact = compare_with_halves(&img(truth.clone()), &h1, &h2).unwrap();
        assert!(exact.relative_rmse < exact.resolution, "{exact:?}");
        assert!(m.resolution < 0.03 && m.resolution > 0.01, "{m:?}");
    }
}
