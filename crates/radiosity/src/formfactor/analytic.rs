//! Closed-form point-to-polygon form factor (Lambert's contour formula, as used for radiosity by
//! Baum, Rushmeier & Winget 1989, "Improving radiosity solutions through the use of
//! analytically determined form-factors"). Polygon clipping against a plane, which its callers
//! apply first, is [`crate::geom::clip_to_plane`].
//!
//! F(dA_x -> A) = 1/(2 pi) * sum_e theta_e * n_x . (R_e x R_{e+1}) / |R_e x R_{e+1}|,
//! with R_e = v_e - x. The polygon must lie in the half-space in front of x (clip it first).

use glam::DVec3;

/// Unoccluded form factor from a differential area at `x` with unit normal `n` to the polygon
/// `poly` (any orientation; the absolute value is returned). `poly` must lie on or above the
/// tangent plane of `x`.
pub fn point_to_polygon(x: DVec3, n: DVec3, poly: &[DVec3]) -> f64 {
    let mut sum = 0.0;
    let m = poly.len();
    for e in 0..m {
        let r0 = poly[e] - x;
        let r1 = poly[(e + 1) % m] - x;
        let c = r0.cross(r1);
        let len = c.length();
        if len <= 0.0 {
            continue;
        }
        let theta = len.atan2(r0.dot(r1));
        sum += theta * n.dot(c) / len;
    }
    (sum / (2.0 * std::f64::consts::PI)).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Differential element to a parallel rectangle, corner above the element (Howell B-3):
    /// F = 1/(2 pi) [A/sqrt(1+A^2) atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))],
    /// A = a/c, B = b/c.
    fn howell_b3(a: f64, b: f64, c: f64) -> f64 {
        let (x, y) = (a / c, b / c);
        let sx = (1.0 + x * x).sqrt();
        let sy = (1.0 + y * y).sqrt();
        (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * std::f64::consts::PI)
    }

    #[test]
    fn differential_element_to_parallel_rectangle() {
        for &(a, b, c) in &[(1.0, 1.0, 1.0), (2.0, 0.5, 1.0), (0.3, 4.0, 0.7)] {
            let rect = [
                DVec3::new(0.0, 0.0, c),
                DVec3::new(a, 0.0, c),
                DVec3::new(a, b, c),
                DVec3::new(0.0, b, c),
            ];
            let f = point_to_polygon(DVec3::ZERO, DVec3::Z, &rect);
            let want = howell_b3(a, b, c);
            assert!((f - want).abs() < 1e-12, "{f} vs {want}");
        }
    }
}
