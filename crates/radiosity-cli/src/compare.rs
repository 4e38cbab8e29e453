//! `radiosity compare`: relative RMSE, max error and mean bias of an image against a
//! reference (or against a noisy reference given as two independent halves), and the
//! false-colour difference image.

use anyhow::{bail, Result};
use radiosity::export;

/// `println!` that ignores a closed stdout.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

pub fn compare(
    image: &std::path::Path,
    reference: &std::path::Path,
    noise: Option<&std::path::Path>,
    diff: Option<&std::path::Path>,
    range: f64,
) -> Result<()> {
    use radiosity::render::compare;
    let a = radiosity::scene::image::read_exr(image)?;
    let b = radiosity::scene::image::read_exr(reference)?;
    let size_error = |p: &std::path::Path, b: &radiosity::render::Image| {
        anyhow::anyhow!(
            "{} is {}x{} but {} is {}x{}",
            image.display(),
            a.width,
            a.height,
            p.display(),
            b.width,
            b.height
        )
    };
    if let Some(n) = noise {
        let b2 = radiosity::scene::image::read_exr(n)?;
        // Name the file whose size is off (compare_with_halves only says that one is).
        for (p, img) in [(reference, &b), (n, &b2)] {
            if (img.width, img.height) != (a.width, a.height) {
                return Err(size_error(p, img));
            }
        }
        let m = compare::compare_with_halves(&a, &b, &b2).ok_or_else(|| size_error(n, &b2))?;
        say!(
            "relative RMSE {:.4} ({:.2} %, resolution {:.2} %), the reference's noise ({:.2} %) subtracted; {:.2} % against the mean of the halves",
            m.relative_rmse,
            100.0 * m.relative_rmse,
            100.0 * m.resolution,
            100.0 * m.reference_noise,
            100.0 * m.relative_rmse_raw
        );
        say!("mean luminance bias {:+.3} %", 100.0 * m.mean_bias);
        say!("{}", serde_json::to_string(&m)?);
        // The difference image is against the mean of the halves (sizes checked above).
        return match (diff, compare::mean_image(&b, &b2)) {
            (Some(_), Some(mean)) => write_diff(&a, &mean, diff, range),
            _ => Ok(()),
        };
    }
    let m = compare::compare(&a, &b).ok_or_else(|| size_error(reference, &b))?;
    say!(
        "relative RMSE {:.4} ({:.2} %)",
        m.relative_rmse,
        100.0 * m.relative_rmse
    );
    say!("max abs error {:.4} W/(sr m^2)", m.max_abs_error);
    say!("mean luminance bias {:+.3} %", 100.0 * m.mean_bias);
    say!("{}", serde_json::to_string(&m)?);
    write_diff(&a, &b, diff, range)
}

fn write_diff(
    a: &radiosity::render::Image,
    b: &radiosity::render::Image,
    diff: Option<&std::path::Path>,
    range: f64,
) -> Result<()> {
    use radiosity::render::compare;
    if let Some(p) = diff {
        if range.is_nan() || range <= 0.0 {
            bail!("--range must be positive");
        }
        export::image::write_png_rgb8(
            p,
            &compare::difference_image(a, b, range),
            a.width,
            a.height,
        )?;
        say!("wrote {}", p.display());
    }
    Ok(())
}
