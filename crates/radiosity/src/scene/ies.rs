//! IES LM-63 photometric files: a luminaire's luminous intensity distribution, read into a
//! table and evaluated in any direction.
//!
//! Input: the text of an LM-63 file in any of its variants: LM-63-1986 (label lines, no first
//! line of its own), LM-63-1991 (`IESNA91`), LM-63-1995 (`IESNA:LM-63-1995`), LM-63-2002
//! (`IESNA:LM-63-2002`) and LM-63-2019 (`IES:LM-63-2019`). Before the `TILT=` line, lines
//! `[KEYWORD] value` are kept as keywords (`[MORE]` continues the previous one); other lines
//! (the 1986 label lines) are skipped. After it comes the numeric block: numbers separated by
//! spaces, tabs or commas and wrapped across lines anywhere (CRLF line ends, a byte-order mark
//! and a DOS end-of-file byte are tolerated).
//!
//! Output: a [`Photometry`]: the vertical and horizontal angles as listed and the candela
//! table `candela[h][v]`, already multiplied by the candela multiplier, the ballast factor and,
//! for the variants before LM-63-2002 (1986, 1991, 1995), the ballast-lamp photometric factor
//! (LM-63-2002 made that field "future use" and LM-63-2019 the "file generation type", so it is
//! not applied for those). The luminous opening is converted to metres; its sign is kept
//! (LM-63-2002 and -2019 code round and other shapes as negative sizes).
//!
//! Invariants of a parsed table: at least 2 vertical and 1 horizontal angle, at most
//! [`MAX_ANGLES`] of each; both lists strictly ascending; every candela value finite and
//! non-negative; `candela.len() == horizontal.len()` and every row's length equals
//! `vertical.len()`. Type C: vertical angles run 0..90, 0..180 or 90..180; horizontal angles
//! are one of LM-63's symmetries: `0` alone (rotationally symmetric), 0..90 (quadrant
//! symmetry, mirrored about the 0-180 and 90-270 planes), 0..180 (bilateral about the 0-180
//! plane), 90..270 (bilateral about the 90-270 plane, which LM-63-1991 allows), or 0..last
//! with 180 < last <= 360 (no symmetry; beyond the last angle the intensity is interpolated
//! towards the 0 plane's at 360). Types A and B: vertical angles -90..90; horizontal angles
//! -90..90 (no symmetry) or 0..90 (laterally symmetric: H and -H alike).
//!
//! Refusals: each is an [`Error::Input`] at `path:line`, the line at fault: no TILT line (named
//! where the numbers start, or at the last line), a token that is not a finite number,
//! negative or fractional counts, fewer than 2 vertical or 0 horizontal angles, more than
//! [`MAX_ANGLES`], angles not ascending or outside the legal ranges above, a candela
//! multiplier, ballast factor or (before 2002) ballast-lamp factor <= 0, a photometric type
//! other than 1, 2 or 3, a units type other than 1 or 2, a negative candela value, a truncated
//! file (at its last line, with the number of values missing) and more than one token after
//! the table (a single one is tolerated: some writers end the file with a marker). Memory is
//! bounded by the file's size, not by its header's counts.
//!
//! Photometric types and the luminaire's frame. The frame is that of
//! [`crate::scene::luminaire`]: local -z is the photometric axis (where the luminaire is
//! aimed), +x the C0 plane (the luminaire's length, its major axis), +y the C90 plane (its
//! width, minor axis). A direction `l` in that frame has the type C angles `(t, p)` that
//! [`Photometry::candela`] takes: `l = (sin t cos p, sin t sin p, -cos t)`.
//!
//! - Type C (`1`, architectural and roadway luminaires): the polar axis is the luminaire's
//!   vertical axis z; the vertical angle is `t`, from the nadir -z (0) to the zenith (180),
//!   the horizontal angle `p`, counter-clockwise seen from above from C0 (+x) toward C90 (+y).
//! - Type B (`2`, floodlights): the polar axis is the luminaire's width axis y (horizontal
//!   when the luminaire hangs level: a floodlight's trunnion). A vertical angle V selects the
//!   plane through y turned by V about +y (right-handed) from the plane through the aim, and
//!   the horizontal angle H is the latitude in that plane, toward +y:
//!   `l = (-sin V cos H, sin H, -cos V cos H)`, so `V = atan2(-l.x, -l.z)`, `H = asin(l.y)`.
//!   V = H = 0 is the aim (-z); V = +90 points along -x (C180), H = +90 along +y (C90). The
//!   table covers the hemisphere in front of the luminaire (`l.z <= 0`, |V| <= 90); behind it
//!   the intensity is 0. This is the construction of Radiance's `source.cal`
//!   (`srcB_vert = atan(-Dx/Dz)`, `srcB_horiz = asin(Dy)`: V planes through the C90 axis, H the
//!   latitude toward it).
//! - Type A (`3`, automotive headlamps and signals): the polar axis is the luminaire's length
//!   axis x, with the same rule (V right-handed about +x from the aim, H the latitude toward
//!   +x): `l = (sin H, sin V cos H, -cos V cos H)`, `V = atan2(l.y, -l.z)`, `H = asin(l.x)`;
//!   V = +90 points along +y (C90), H = +90 along +x (C0). (Type A is type B turned a quarter
//!   turn about the aim, as CIE 121 and IFC describe it.)
//!
//! Which axis is the polar one follows the IES definitions as I. Ashdown summarizes them
//! (type A: the length; type B: the width; type C: the vertical axis; for A and B the 0-180
//! plane contains the luminaire's vertical axis). LM-63 itself defers the geometry to the IES
//! Lighting Handbook and does not state the sense of V and H for types A and B: the signs
//! above are the right-handed convention about the positive pole, Radiance's for type B. With
//! lateral symmetry (H from 0) the sign of H does not matter; the sign of V does. For a
//! horizontal aim in a y-up scene, `frame` puts C0 (local x) level at `rotation` 0, so a type
//! B floodlight's trunnion (local y) is level at `rotation` 90. Type A and B tables whose vertical
//! angles start at 0 (which LM-63-2002 lists) are refused at that line: the standard does not
//! say whether the half below V = 0 is dark or the mirror image of the half above, and either
//! guess could be wrong.
//!
//! Tilt: `TILT=INCLUDE` data (lamp-to-luminaire geometry, the number of angles, the angles and
//! the multiplying factors) is read and checked, then ignored; `TILT=<file>` is accepted and
//! the file is not read. The factors describe how the lamp's output changes when the
//! luminaire is tilted away from the position it was photometered in; the table already holds
//! the output in that position, which is the one this crate assumes (tilted mountings are not
//! modelled).
//!
//! Evaluation ([`Photometry::candela`]) is bilinear in (vertical, horizontal) angle with the
//! symmetries expanded, and 0 outside the measured vertical range; [`Photometry::flux`]
//! integrates exactly that interpolant over the sphere, so the two agree. The solid-angle
//! element is `sin t dt dp` in type C's angles and `cos H dH dV` in those of types A and B
//! (H is a latitude), so per cell the integral has a closed form in either.
//!
//! References: ANSI/IESNA LM-63-2002, "Standard File Format for the Electronic Transfer of
//! Photometric Data"; ANSI/IES LM-63-19 (the 2019 revision); I. Ashdown's description of
//! the LM-63-1986, -1991 and -1995 variants ("IES-NA data interchange format") and his
//! "Parsing the IESNA LM-63 Photometric Data File" (1998; the goniometer types); CIE 121-1996
//! (the (A, alpha), (B, beta) and (C, gamma) systems); G. Ward, Radiance `ies2rad` and
//! `source.cal` (type B coordinates).

use crate::error::{Error, Result};
use std::f64::consts::PI;
use std::path::Path;

/// Most vertical (or horizontal, or tilt) angles a file may list: real files have a few
/// hundred at most, and a larger count is more likely a damaged header than data.
pub const MAX_ANGLES: usize = 10_000;

/// One foot in metres (units type 1).
const FOOT_M: f64 = 0.3048;

/// Photometric type of an LM-63 file (line after TILT: the `photometric type` field).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PhotometricType {
    /// Type C (`1`): vertical polar axis, horizontal angles counter-clockwise.
    C,
    /// Type B (`2`, floodlights): polar axis along the luminaire's width (local y); see the
    /// module doc for the angles.
    B,
    /// Type A (`3`, automotive): polar axis along the luminaire's length (local x); see the
    /// module doc for the angles.
    A,
}

/// A luminous intensity distribution read from an IES LM-63 file (1986, 1991, 1995, 2002,
/// 2019 variants).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Photometry {
    /// The file, for messages.
    pub path: String,
    /// The photometric type: how the angles map to directions (see the module doc).
    pub kind: PhotometricType,
    /// Vertical angles in degrees, ascending, as in the file (type C: 0 = nadir; A and B:
    /// -90..90, 0 = the aim).
    pub vertical: Vec<f64>,
    /// Horizontal angles in degrees, ascending, as in the file.
    pub horizontal: Vec<f64>,
    /// `candela[h][v]` in cd, already multiplied by the candela multiplier, the ballast factor
    /// and (before LM-63-2002) the ballast-lamp photometric factor.
    pub candela: Vec<Vec<f64>>,
    /// Lumens per lamp as in the file; -1 for absolute photometry.
    pub lumens_per_lamp: f64,
    /// Number of lamps.
    pub lamps: u32,
    /// Width of the luminous opening in metres (sign as in the file).
    pub width_m: f64,
    /// Length of the luminous opening in metres (sign as in the file).
    pub length_m: f64,
    /// Height of the luminous opening in metres (sign as in the file).
    pub height_m: f64,
    /// Keywords (`[MANUFAC]` and the like) in file order, without the brackets; a `[MORE]`
    /// line is appended to the previous value after a newline.
    pub keywords: Vec<(String, String)>,
}

/// The horizontal symmetry of a type C table, from its first and last horizontal angle.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Symmetry {
    /// One plane, angle 0: the same in every direction around the axis.
    Rotational,
    /// 0..90: mirrored about the 0-180 and the 90-270 planes.
    Quadrant,
    /// 0..180: mirrored about the 0-180 plane.
    Bilateral0,
    /// 90..270: mirrored about the 90-270 plane.
    Bilateral90,
    /// 0..last, 180 < last <= 360: no symmetry, closed through 360 = 0.
    Full,
}

fn symmetry(horizontal: &[f64]) -> Option<Symmetry> {
    let (&first, &last) = (horizontal.first()?, horizontal.last()?);
    if horizontal.len() == 1 {
        (first == 0.0).then_some(Symmetry::Rotational)
    } else if first == 90.0 {
        (last == 270.0).then_some(Symmetry::Bilateral90)
    } else if first != 0.0 {
        None
    } else if last == 90.0 {
        Some(Symmetry::Quadrant)
    } else if last == 180.0 {
        Some(Symmetry::Bilateral0)
    } else {
        (last > 180.0 && last <= 360.0).then_some(Symmetry::Full)
    }
}

/// The interval of the ascending `xs` that holds `x`: indices of its ends and the fraction
/// of the way from the first to the second (clamped to the ends; `(0, 0, 0)` for one entry).
fn segment(xs: &[f64], x: f64) -> (usize, usize, f64) {
    if xs.len() < 2 {
        return (0, 0, 0.0);
    }
    let i = xs
        .partition_point(|&a| a <= x)
        .saturating_sub(1)
        .min(xs.len() - 2);
    let t = (x - xs[i]) / (xs[i + 1] - xs[i]);
    // (A hand-built table with repeated angles gives 0/0: its first end is used.)
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    (i, i + 1, t)
}

/// Weights `w[i]` with `sum_i w[i] f(v_i)` the exact integral of `f(theta) sin(theta)` over
/// the vertical range when `f` is the linear interpolant of the values at the angles
/// `vertical` (degrees): per interval `[a, a + d]` (radians) the hat functions integrate to
/// `(sin a (d sin d - 2 sin^2(d/2)) + cos a (sin d - d cos d)) / d` (rising end) and
/// `cos a - cos(a + d)` in all, written in forms that do not cancel for small `d`.
fn vertical_weights(vertical: &[f64]) -> Vec<f64> {
    let mut w = vec![0.0; vertical.len()];
    for i in 1..vertical.len() {
        let a = vertical[i - 1].to_radians();
        let d = vertical[i].to_radians() - a;
        if d.is_nan() || d <= 0.0 {
            continue;
        }
        let half = (0.5 * d).sin();
        let total = 2.0 * (a + 0.5 * d).sin() * half;
        let rising =
            (a.sin() * (d * d.sin() - 2.0 * half * half) + a.cos() * (d.sin() - d * d.cos())) / d;
        w[i] += rising;
        w[i - 1] += total - rising;
    }
    w
}

/// Weights `w[j]` (radians) with `sum_j w[j] g(h_j)` the exact integral over the whole circle
/// of the linear interpolant of `g` at the horizontal angles, the symmetry expanded.
fn horizontal_weights(horizontal: &[f64]) -> Vec<f64> {
    let n = horizontal.len();
    let mut w = vec![0.0; n];
    let sym = symmetry(horizontal);
    if n == 1 {
        w[0] = 2.0 * PI;
        return w;
    }
    for j in 1..n {
        let d = (horizontal[j] - horizontal[j - 1]).to_radians();
        w[j - 1] += 0.5 * d;
        w[j] += 0.5 * d;
    }
    if sym == Some(Symmetry::Full) {
        // The closing interval from the last angle to 360, whose far end is the 0 plane.
        let d = (360.0 - horizontal[n - 1]).to_radians();
        w[n - 1] += 0.5 * d;
        w[0] += 0.5 * d;
    }
    let copies = match sym {
        Some(Symmetry::Quadrant) => 4.0,
        Some(Symmetry::Bilateral0 | Symmetry::Bilateral90) => 2.0,
        _ => 1.0,
    };
    w.iter_mut().for_each(|x| *x *= copies);
    w
}

/// Trapezoid weights (radians) of the ascending angles `xs` (degrees): `sum_j w[j] g(x_j)` is
/// the exact integral over [first, last] of the linear interpolant of `g`.
fn trapezoid_weights(xs: &[f64]) -> Vec<f64> {
    let mut w = vec![0.0; xs.len()];
    for j in 1..xs.len() {
        let d = (xs[j] - xs[j - 1]).to_radians();
        if d.is_nan() || d <= 0.0 {
            continue;
        }
        w[j - 1] += 0.5 * d;
        w[j] += 0.5 * d;
    }
    w
}

/// The (vertical, horizontal) angles in degrees of a type A or B table toward the
/// luminaire-frame unit direction `l` (see the module doc): V in (-180, 180] (|V| > 90 behind
/// the luminaire), H in [-90, 90].
fn ab_angles(kind: PhotometricType, l: [f64; 3]) -> (f64, f64) {
    let [x, y, z] = l;
    let (v, h) = match kind {
        // Polar axis x (the length): V right-handed about +x from the aim -z.
        PhotometricType::A => (y.atan2(-z), x.clamp(-1.0, 1.0).asin()),
        // Polar axis y (the width): V right-handed about +y from the aim -z.
        _ => ((-x).atan2(-z), y.clamp(-1.0, 1.0).asin()),
    };
    (v.to_degrees(), h.to_degrees())
}

impl Photometry {
    /// Parses LM-63 text; `path` names the file in errors. Every refusal is
    /// `Error::input("{path}:{line}", message)` naming the 1-based line at fault and what is
    /// wrong.
    pub fn parse(text: &str, path: &str) -> Result<Photometry> {
        Parser::new(text, path).parse()
    }

    /// Reads and parses a file (I/O errors via [`Error::io`]). Text that is not UTF-8 is read
    /// as Latin-1 (Windows code pages are common in keyword text; the numbers are ASCII).
    pub fn read(path: &Path) -> Result<Photometry> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let text = match String::from_utf8(bytes) {
            Ok(s) => s,
            Err(e) => e.into_bytes().iter().map(|&b| b as char).collect(),
        };
        Photometry::parse(&text, &path.display().to_string())
    }

    /// Luminous intensity in candela toward the direction with polar angle `theta` (radians,
    /// 0 = nadir, the photometric axis pointing down; pi = zenith) and azimuth `phi` (radians,
    /// counter-clockwise from the luminaire's 0-degree horizontal plane, its local +x, toward
    /// +y): the luminaire-frame direction `(sin theta cos phi, sin theta sin phi, -cos theta)`,
    /// whatever the photometric type (these are type C's angles; a type A or B table is read
    /// at that direction's own angles, see the module doc). Bilinear in the table's
    /// (vertical, horizontal) angles, the horizontal symmetry expanded as LM-63 says; 0
    /// outside the measured vertical range (type C: `theta` outside it, including below 0 or
    /// above pi; A and B: behind the luminaire), for `theta` outside [0, pi] and for
    /// non-finite angles.
    pub fn candela(&self, theta: f64, phi: f64) -> f64 {
        if !(theta.is_finite() && phi.is_finite()) {
            return 0.0;
        }
        match self.kind {
            PhotometricType::C => self.candela_c(theta, phi),
            PhotometricType::A | PhotometricType::B => {
                // (The same hair of tolerance at the poles as type C's.)
                if !(-1e-9..=PI + 1e-9).contains(&theta) {
                    return 0.0;
                }
                let (st, ct) = theta.sin_cos();
                let (sp, cp) = phi.sin_cos();
                self.candela_ab([st * cp, st * sp, -ct])
            }
        }
    }

    /// [`Photometry::candela`] of a type C table.
    fn candela_c(&self, theta: f64, phi: f64) -> f64 {
        let vs = &self.vertical;
        let v = theta.to_degrees();
        let (Some(&v_first), Some(&v_last)) = (vs.first(), vs.last()) else {
            return 0.0;
        };
        // (A hair of tolerance so that theta = pi, whose conversion to degrees may round past
        // 180, still finds the zenith value.)
        if v < v_first - 1e-9 || v > v_last + 1e-9 {
            return 0.0;
        }
        let vertical = segment(vs, v);
        let horizontal = self.horizontal_segment(phi.to_degrees().rem_euclid(360.0));
        self.bilinear(vertical, horizontal)
    }

    /// The table interpolated between the vertical angles `(v0, v1, tv)` and the horizontal
    /// angles `(h0, h1, th)` (indices and fractions, as [`segment`] gives them); a hand-built
    /// table's missing entries count as 0.
    fn bilinear(
        &self,
        (v0, v1, tv): (usize, usize, f64),
        (h0, h1, th): (usize, usize, f64),
    ) -> f64 {
        let at = |h: usize, v: usize| {
            self.candela
                .get(h)
                .and_then(|row| row.get(v))
                .copied()
                .unwrap_or(0.0)
        };
        let plane = |h: usize| at(h, v0) * (1.0 - tv) + at(h, v1) * tv;
        plane(h0) * (1.0 - th) + plane(h1) * th
    }

    /// The two horizontal angles (indices) whose planes are interpolated for the azimuth `h`
    /// (degrees in [0, 360]) and the fraction of the way between them, the symmetry applied.
    fn horizontal_segment(&self, h: f64) -> (usize, usize, f64) {
        let hs = &self.horizontal;
        let h = match symmetry(hs) {
            _ if hs.len() < 2 => return (0, 0, 0.0),
            Some(Symmetry::Quadrant) => {
                let h = if h > 180.0 { 360.0 - h } else { h };
                if h > 90.0 {
                    180.0 - h
                } else {
                    h
                }
            }
            Some(Symmetry::Bilateral0) if h > 180.0 => 360.0 - h,
            // The mirror image about the 90-270 plane of the azimuth h is 180 - h.
            Some(Symmetry::Bilateral90) if h < 90.0 => 180.0 - h,
            Some(Symmetry::Bilateral90) if h > 270.0 => 540.0 - h,
            Some(Symmetry::Full) => {
                let last = hs[hs.len() - 1];
                if h > last {
                    return (
                        hs.len() - 1,
                        0,
                        ((h - last) / (360.0 - last)).clamp(0.0, 1.0),
                    );
                }
                h
            }
            _ => h,
        };
        segment(hs, h)
    }

    /// The intensity of a type A or B table toward the luminaire-frame unit direction `l`:
    /// its (V, H) angles (module doc), H folded to |H| with lateral symmetry (horizontal
    /// angles from 0), bilinear in (V, H); 0 outside the listed ranges.
    fn candela_ab(&self, l: [f64; 3]) -> f64 {
        let (v, h) = ab_angles(self.kind, l);
        let (vs, hs) = (&self.vertical, &self.horizontal);
        let (Some(&v_first), Some(&v_last), Some(&h_first), Some(&h_last)) =
            (vs.first(), vs.last(), hs.first(), hs.last())
        else {
            return 0.0;
        };
        let h = if h_first == 0.0 { h.abs() } else { h };
        if v < v_first - 1e-9 || v > v_last + 1e-9 || h < h_first - 1e-9 || h > h_last + 1e-9 {
            return 0.0;
        }
        self.bilinear(segment(vs, v), segment(hs, h))
    }

    /// Total luminous flux in lumens: the integral of [`Photometry::candela`] over the
    /// sphere. The interpolant is linear in each angle within a cell, so the integral is a
    /// weighted sum of the table. Type C (solid angle `sin t dt dp`): per vertical interval the
    /// hat functions times `sin(t)` integrate in closed form, per horizontal interval the
    /// trapezoid rule is exact, and the symmetric copies multiply the horizontal weights.
    /// Types A and B (solid angle `cos H dH dV`, H the latitude about the polar axis): the
    /// same closed form with `cos(H) = sin(H + 90)` weights the horizontal angles, the
    /// trapezoid rule the vertical ones (no wrap: nothing is emitted beyond |V| = 90), and
    /// lateral symmetry doubles the horizontal weights. It is thus exact (to rounding) for the
    /// interpolant; against the smooth distribution the table samples, the error is the
    /// interpolation's (a cosine sampled every 5 degrees: -0.06 %).
    pub fn flux(&self) -> f64 {
        let (wv, wh) = match self.kind {
            PhotometricType::C => (
                vertical_weights(&self.vertical),
                horizontal_weights(&self.horizontal),
            ),
            PhotometricType::A | PhotometricType::B => {
                let colatitudes: Vec<f64> = self.horizontal.iter().map(|h| h + 90.0).collect();
                let mut wh = vertical_weights(&colatitudes);
                if self.horizontal.first() == Some(&0.0) {
                    wh.iter_mut().for_each(|w| *w *= 2.0);
                }
                (trapezoid_weights(&self.vertical), wh)
            }
        };
        self.candela
            .iter()
            .zip(&wh)
            .map(|(row, &w)| w * row.iter().zip(&wv).map(|(i, w)| i * w).sum::<f64>())
            .sum()
    }

    /// Largest candela value in the table (0 for an empty one).
    pub fn max_candela(&self) -> f64 {
        self.candela.iter().flatten().fold(0.0, |m, &x| m.max(x))
    }
}

/// The numbers after the TILT line, each with its 1-based line, read in order.
struct Tokens<'a> {
    path: &'a str,
    tokens: Vec<(&'a str, usize)>,
    pos: usize,
    /// How many tokens the file needs: exact once the header's counts are read, a lower bound
    /// before (for the "values missing" message).
    need: usize,
    exact: bool,
    /// The line where the data ends: the last token's, or the TILT line's if there is none.
    last_line: usize,
}

impl<'a> Tokens<'a> {
    fn at(&self, line: usize) -> String {
        format!("{}:{line}", self.path)
    }

    /// The next number; `what` names it for messages.
    fn number(&mut self, what: impl Fn() -> String) -> Result<(f64, usize)> {
        let Some(&(token, line)) = self.tokens.get(self.pos) else {
            let missing = self.need.saturating_sub(self.tokens.len()).max(1);
            return Err(Error::input(
                self.at(self.last_line),
                format!(
                    "the file ends after this line with {missing}{} value(s) missing, the first being {}; \
                     the file is truncated, or a count in the header is larger than the data",
                    if self.exact { "" } else { " or more" },
                    what()
                ),
            ));
        };
        self.pos += 1;
        match token.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok((x, line)),
            Ok(_) => Err(Error::input(
                self.at(line),
                format!("'{token}' is not a finite number ({} expected)", what()),
            )),
            Err(_) => Err(Error::input(
                self.at(line),
                format!(
                    "'{token}' is not a number ({} expected); numbers are separated by spaces, tabs or commas",
                    what()
                ),
            )),
        }
    }

    /// The next number, which must be a whole number in `min..=max`.
    fn count(&mut self, what: &str, min: usize, max: usize) -> Result<(usize, usize)> {
        let (x, line) = self.number(|| what.to_string())?;
        let fail = |why: String| Err(Error::input(self.at(line), format!("{what} is {x}; {why}")));
        if x < 0.0 {
            return fail("a count cannot be negative".into());
        }
        if x.fract() != 0.0 {
            return fail("it must be a whole number".into());
        }
        if x < min as f64 {
            return fail(format!("at least {min} needed"));
        }
        if x > max as f64 {
            return fail(format!("more than {max} is refused (a damaged header?)"));
        }
        Ok((x as usize, line))
    }

    /// `n` ascending angles (degrees).
    fn angles(&mut self, n: usize, what: &str) -> Result<(Vec<f64>, Vec<usize>)> {
        let (mut angles, mut lines) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            let (a, line) = self.number(|| format!("{what} angle {} of {n}", k + 1))?;
            if let Some(&prev) = angles.last() {
                if a <= prev {
                    return Err(Error::input(
                        self.at(line),
                        format!(
                            "{what} angle {a} follows {prev}: the {what} angles must be listed in strictly ascending order"
                        ),
                    ));
                }
            }
            angles.push(a);
            lines.push(line);
        }
        Ok((angles, lines))
    }
}

/// Which LM-63 variant the first line names: its year, 1991 for `IESNA91`, 1986 (no
/// first line of its own) otherwise.
fn variant(first_line: &str) -> u32 {
    let compact: String = first_line
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect::<String>()
        .to_ascii_uppercase();
    if compact.starts_with("IESNA91") {
        return 1991;
    }
    let Some(rest) = compact
        .strip_prefix("IESNA:LM-63-")
        .or_else(|| compact.strip_prefix("IES:LM-63-"))
    else {
        return 1986;
    };
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    match digits.parse::<u32>() {
        Ok(y) if y >= 1986 => y,
        // Two-digit years ("LM-63-02").
        Ok(y) if y < 86 => 2000 + y,
        Ok(y) if y < 100 => 1900 + y,
        // A later revision that names itself oddly: read as the newest layout.
        _ => 2019,
    }
}

/// The value of a `TILT=` line, or `None` if the line is not one.
fn tilt_value(line: &str) -> Option<&str> {
    let t = line.trim_start();
    if !t.get(..4)?.eq_ignore_ascii_case("TILT") {
        return None;
    }
    t[4..].trim_start().strip_prefix('=').map(str::trim)
}

/// Splits a line of the numeric block into its numbers. The DOS end-of-file byte (^Z) some
/// old writers leave at the end counts as a separator.
fn split(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c.is_whitespace() || c == ',' || c == '\u{1a}')
        .filter(|s| !s.is_empty())
}

struct Parser<'a> {
    path: &'a str,
    lines: Vec<&'a str>,
}

impl<'a> Parser<'a> {
    fn new(text: &'a str, path: &'a str) -> Self {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        Parser {
            path,
            lines: text.split('\n').collect(),
        }
    }

    fn at(&self, line: usize) -> String {
        format!("{}:{line}", self.path)
    }

    fn parse(self) -> Result<Photometry> {
        let path = self.path;
        let version = variant(self.lines[0]);
        let first_keyword_line = usize::from(version != 1986);
        // Keywords up to the TILT line.
        let mut keywords: Vec<(String, String)> = Vec::new();
        let mut tilt = None;
        for (i, line) in self.lines.iter().enumerate().skip(first_keyword_line) {
            if let Some(value) = tilt_value(line) {
                tilt = Some((i, value));
                break;
            }
            let t = line.trim();
            let Some((key, value)) = t.strip_prefix('[').and_then(|r| r.split_once(']')) else {
                // A 1986 label line, a blank line: description only.
                continue;
            };
            let (key, value) = (key.trim(), value.trim());
            match keywords.last_mut() {
                Some((_, previous)) if key.eq_ignore_ascii_case("MORE") => {
                    previous.push('\n');
                    previous.push_str(value);
                }
                _ => keywords.push((key.to_string(), value.to_string())),
            }
        }
        let Some((tilt_index, tilt)) = tilt else {
            return Err(self.missing_tilt());
        };
        let tilt_line = tilt_index + 1;
        let tokens: Vec<(&str, usize)> = self.lines[tilt_index + 1..]
            .iter()
            .enumerate()
            .flat_map(|(k, line)| split(line).map(move |s| (s, tilt_line + 1 + k)))
            .collect();
        let last_line = tokens.last().map_or(tilt_line, |&(_, l)| l);
        // The 13 numbers of the lamp and luminaire header at least.
        const HEADER: usize = 13;
        let mut tok = Tokens {
            path,
            need: HEADER,
            exact: false,
            tokens,
            pos: 0,
            last_line,
        };
        match tilt.to_ascii_uppercase().as_str() {
            "NONE" => {}
            "INCLUDE" => read_tilt(&mut tok, HEADER)?,
            "" => {
                return Err(Error::input(
                    self.at(tilt_line),
                    "TILT= needs a value: NONE, INCLUDE (the tilt data follows) or a file name",
                ))
            }
            // TILT=<file>: the table is used as measured; see the module doc.
            _ => {}
        }

        let (lamps, _) = tok.count("the number of lamps", 0, u32::MAX as usize)?;
        let (lumens_per_lamp, line) = tok.number(|| "lumens per lamp".into())?;
        if lumens_per_lamp < 0.0 && lumens_per_lamp != -1.0 {
            return Err(Error::input(
                tok.at(line),
                format!("lumens per lamp is {lumens_per_lamp}; it must be positive, or -1 for absolute photometry"),
            ));
        }
        let (multiplier, multiplier_line) = tok.number(|| "the candela multiplier".into())?;
        if multiplier <= 0.0 {
            return Err(Error::input(
                tok.at(multiplier_line),
                format!("the candela multiplier is {multiplier}; it must be positive (every candela value is multiplied by it)"),
            ));
        }
        let (nv, _) = tok.count("the number of vertical angles", 2, MAX_ANGLES)?;
        let (nh, nh_line) = tok.count("the number of horizontal angles", 1, MAX_ANGLES)?;
        // From here the file's length is known exactly: 8 more header values, the angles and
        // the table (at most 10^8 + 2 10^4, no overflow).
        tok.need = tok.pos + 8 + nv + nh + nv * nh;
        tok.exact = true;
        let (kind, line) = tok.number(|| "the photometric type".into())?;
        let kind = if kind == 1.0 {
            PhotometricType::C
        } else if kind == 2.0 {
            PhotometricType::B
        } else if kind == 3.0 {
            PhotometricType::A
        } else {
            return Err(Error::input(
                tok.at(line),
                format!("the photometric type is {kind}; it must be 1 (type C), 2 (type B) or 3 (type A)"),
            ));
        };
        let (units, line) = tok.number(|| "the units type".into())?;
        let scale = if units == 1.0 {
            FOOT_M
        } else if units == 2.0 {
            1.0
        } else {
            return Err(Error::input(
                tok.at(line),
                format!("the units type is {units}; it must be 1 (feet) or 2 (metres)"),
            ));
        };
        let (width, _) = tok.number(|| "the luminous opening's width".into())?;
        let (length, _) = tok.number(|| "the luminous opening's length".into())?;
        let (height, _) = tok.number(|| "the luminous opening's height".into())?;
        let (ballast, line) = tok.number(|| "the ballast factor".into())?;
        if ballast <= 0.0 {
            return Err(Error::input(
                tok.at(line),
                format!("the ballast factor is {ballast}; it must be positive (every candela value is multiplied by it)"),
            ));
        }
        let (lamp_factor, line) = tok.number(|| {
            if version < 2002 {
                "the ballast-lamp photometric factor".into()
            } else {
                "the future-use field (1)".into()
            }
        })?;
        // Before LM-63-2002 this field is the ballast-lamp photometric factor, which scales
        // the table; from 2002 it is unused (2019: the file generation type).
        let lamp_factor = if version < 2002 {
            if lamp_factor <= 0.0 {
                return Err(Error::input(
                    tok.at(line),
                    format!("the ballast-lamp photometric factor is {lamp_factor}; it must be positive (every candela value is multiplied by it)"),
                ));
            }
            lamp_factor
        } else {
            1.0
        };
        tok.number(|| "the input watts".into())?;
        let factor = multiplier * ballast * lamp_factor;
        if !factor.is_finite() {
            return Err(Error::input(
                tok.at(multiplier_line),
                format!(
                    "the candela multiplier ({multiplier}) times the ballast factor(s) overflows"
                ),
            ));
        }

        let (vertical, vlines) = tok.angles(nv, "vertical")?;
        let (horizontal, _) = if kind == PhotometricType::C {
            check_type_c(&mut tok, &vertical, &vlines, nh)?
        } else {
            check_type_ab(&mut tok, kind, &vertical, &vlines, nh)?
        };
        // (The remaining tokens bound what is allocated, not the header's counts.)
        let mut candela = Vec::with_capacity(nh.min(tok.tokens.len() - tok.pos));
        for (j, &h) in horizontal.iter().enumerate() {
            let mut row = Vec::with_capacity(nv.min(tok.tokens.len() - tok.pos));
            for &v in &vertical {
                let (x, line) =
                    tok.number(|| format!("the candela value at horizontal angle {h} (plane {} of {nh}), vertical angle {v}", j + 1))?;
                if x < 0.0 {
                    return Err(Error::input(
                        tok.at(line),
                        format!("candela value {x} (horizontal angle {h}, vertical angle {v}) is negative; intensities are >= 0"),
                    ));
                }
                let scaled = x * factor;
                if !scaled.is_finite() {
                    return Err(Error::input(
                        tok.at(line),
                        format!("candela value {x} times the multipliers ({factor}) overflows"),
                    ));
                }
                if scaled > crate::scene::MAX_EMISSION {
                    return Err(Error::input(
                        tok.at(line),
                        format!(
                            "candela value {x:e} times the multipliers ({factor}) is {scaled:e} cd, above the {:e} this program accepts; check the value and the multiplier",
                            crate::scene::MAX_EMISSION
                        ),
                    ));
                }
                row.push(scaled);
            }
            candela.push(row);
        }
        // One stray token after the table (an end marker some writers add) is tolerated;
        // more means the counts and the data disagree.
        let extra = tok.tokens.len() - tok.pos;
        if extra > 1 {
            let (token, line) = tok.tokens[tok.pos];
            return Err(Error::input(
                tok.at(line),
                format!(
                    "{extra} values ('{token}' first) follow the end of the candela table, which the header \
                     (line {nh_line}) sizes as {nh} horizontal x {nv} vertical angles; a count is too small or the file holds extra data"
                ),
            ));
        }
        Ok(Photometry {
            path: path.to_string(),
            kind,
            vertical,
            horizontal,
            candela,
            lumens_per_lamp,
            lamps: lamps as u32,
            width_m: width * scale,
            length_m: length * scale,
            height_m: height * scale,
            keywords,
        })
    }

    /// The error for a file without a TILT line: at the first line that looks like the
    /// numeric block (where the TILT line should have been before), else at the last line.
    fn missing_tilt(&self) -> Error {
        let numeric = self.lines.iter().position(|l| {
            let t = l.trim_start();
            !t.starts_with('[')
                && split(l).next().is_some()
                && split(l).all(|s| s.parse::<f64>().is_ok())
        });
        let line = numeric.map_or_else(
            || {
                self.lines
                    .iter()
                    .rposition(|l| !l.trim().is_empty())
                    .map_or(1, |i| i + 1)
            },
            |i| i + 1,
        );
        Error::input(
            self.at(line),
            if numeric.is_some() {
                "numbers before any TILT= line: LM-63 needs TILT=NONE (or TILT=INCLUDE, or TILT=<file>) on the line before the lamp data; add it above this line"
            } else {
                "no TILT= line: an LM-63 file has TILT=NONE (or TILT=INCLUDE, or TILT=<file>) followed by the lamp data and the candela table"
            },
        )
    }
}

/// Checks a type C table's vertical angles (0..90, 0..180, 90..180), then reads and checks its
/// `nh` horizontal angles (one of LM-63's symmetries); returns them with their lines.
fn check_type_c(
    tok: &mut Tokens,
    vertical: &[f64],
    vlines: &[usize],
    nh: usize,
) -> Result<(Vec<f64>, Vec<usize>)> {
    let nv = vertical.len();
    let (v_first, v_last) = (vertical[0], vertical[nv - 1]);
    if v_first != 0.0 && v_first != 90.0 {
        return Err(Error::input(
                tok.at(vlines[0]),
                format!("the first vertical angle is {v_first}; type C tables start at 0 (nadir) or 90 (horizontal)"),
            ));
    }
    if v_last != 90.0 && v_last != 180.0 {
        return Err(Error::input(
                tok.at(vlines[nv - 1]),
                format!(
                    "the last vertical angle is {v_last}; type C tables end at 90 (horizontal) or 180 (zenith), \
                     covering 0..90, 0..180 or 90..180"
                ),
            ));
    }
    let (horizontal, hlines) = tok.angles(nh, "horizontal")?;
    if symmetry(&horizontal).is_none() {
        let (h_first, h_last) = (horizontal[0], horizontal[nh - 1]);
        let (line, message) = if h_first != 0.0 && h_first != 90.0 {
            (hlines[0], format!("the first horizontal angle is {h_first}; it must be 0 (or 90 for bilateral symmetry about the 90-270 plane)"))
        } else if nh == 1 {
            (
                hlines[0],
                format!("a single horizontal angle must be 0 (rotational symmetry), not {h_first}"),
            )
        } else if h_first == 90.0 {
            (hlines[nh - 1], format!("horizontal angles from 90 must end at 270 (bilateral symmetry about the 90-270 plane), not {h_last}"))
        } else {
            (hlines[nh - 1], format!(
                    "the last horizontal angle is {h_last}; LM-63 allows 0 (rotational symmetry), 90 (quadrant symmetry), \
                     180 (bilateral symmetry) or above 180 up to 360 (none)"
                ))
        };
        return Err(Error::input(tok.at(line), message));
    }
    Ok((horizontal, hlines))
}

/// Checks a type A or B table's vertical angles (-90..90), then reads and checks its `nh`
/// horizontal angles (-90..90, or 0..90 for lateral symmetry); returns them with their lines.
fn check_type_ab(
    tok: &mut Tokens,
    kind: PhotometricType,
    vertical: &[f64],
    vlines: &[usize],
    nh: usize,
) -> Result<(Vec<f64>, Vec<usize>)> {
    let name = if kind == PhotometricType::A { "A" } else { "B" };
    let nv = vertical.len();
    let (v_first, v_last) = (vertical[0], vertical[nv - 1]);
    if v_first != -90.0 {
        let message = if v_first == 0.0 {
            format!(
                "type {name} vertical angles from 0 are refused: LM-63 does not say whether the half \
                 below 0 is dark or a mirror image of the half above; list them from -90 to 90"
            )
        } else {
            format!("the first vertical angle is {v_first}; type {name} tables run from -90 to 90")
        };
        return Err(Error::input(tok.at(vlines[0]), message));
    }
    if v_last != 90.0 {
        return Err(Error::input(
            tok.at(vlines[nv - 1]),
            format!("the last vertical angle is {v_last}; type {name} tables run from -90 to 90"),
        ));
    }
    let (horizontal, hlines) = tok.angles(nh, "horizontal")?;
    let (h_first, h_last) = (horizontal[0], horizontal[nh - 1]);
    if h_first != -90.0 && h_first != 0.0 {
        return Err(Error::input(
            tok.at(hlines[0]),
            format!(
                "the first horizontal angle is {h_first}; type {name} tables start at -90, or at 0 \
                 when laterally symmetric (H and -H alike)"
            ),
        ));
    }
    if h_last != 90.0 {
        return Err(Error::input(
            tok.at(hlines[nh - 1]),
            format!(
                "the last horizontal angle is {h_last}; type {name} tables end at 90 (-90..90, or 0..90 \
                 when laterally symmetric)"
            ),
        ));
    }
    Ok((horizontal, hlines))
}

/// Reads and checks the `TILT=INCLUDE` data (then ignored: see the module doc).
fn read_tilt(tok: &mut Tokens, header: usize) -> Result<()> {
    // The geometry and the count, then the header, at least.
    tok.need = tok.pos + 2 + header;
    let (geometry, line) = tok.number(|| "the lamp-to-luminaire geometry (TILT=INCLUDE)".into())?;
    if ![1.0, 2.0, 3.0].contains(&geometry) {
        return Err(Error::input(
            tok.at(line),
            format!("the lamp-to-luminaire geometry is {geometry}; it must be 1, 2 or 3"),
        ));
    }
    let (n, _) = tok.count("the number of tilt angles", 0, MAX_ANGLES)?;
    tok.need = tok.pos + 2 * n + header;
    tok.angles(n, "tilt")?;
    for k in 0..n {
        let (f, line) = tok.number(|| format!("tilt multiplying factor {} of {n}", k + 1))?;
        if f < 0.0 {
            return Err(Error::input(
                tok.at(line),
                format!("tilt multiplying factor {f} is negative"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A type C table built by hand: vertical and horizontal angles, `f(v, h)` in degrees.
    fn table(vertical: &[f64], horizontal: &[f64], f: impl Fn(f64, f64) -> f64) -> Photometry {
        Photometry {
            path: "test".into(),
            kind: PhotometricType::C,
            vertical: vertical.to_vec(),
            horizontal: horizontal.to_vec(),
            candela: horizontal
                .iter()
                .map(|&h| vertical.iter().map(|&v| f(v, h)).collect())
                .collect(),
            lumens_per_lamp: -1.0,
            lamps: 1,
            width_m: 0.0,
            length_m: 0.0,
            height_m: 0.0,
            keywords: Vec::new(),
        }
    }

    fn steps(from: f64, to: f64, step: f64) -> Vec<f64> {
        let n = ((to - from) / step).round() as usize;
        (0..=n).map(|k| from + k as f64 * step).collect()
    }

    /// Midpoint-rule integral of `candela` over the sphere (n x 2n cells), independent of
    /// `flux`'s weights.
    fn brute_flux(p: &Photometry, n: usize) -> f64 {
        let (dt, dp) = (PI / n as f64, PI / n as f64);
        let mut sum = 0.0;
        for i in 0..n {
            let t = (i as f64 + 0.5) * dt;
            for j in 0..2 * n {
                sum += p.candela(t, (j as f64 + 0.5) * dp) * t.sin();
            }
        }
        sum * dt * dp
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn isotropic_flux_is_4_pi_i() {
        let p = table(&steps(0.0, 180.0, 10.0), &[0.0], |_, _| 250.0);
        let want = 4.0 * PI * 250.0;
        assert!(close(p.flux(), want, 1e-3), "{} vs {want}", p.flux());
        // (Exact for a constant: the weights integrate sin over 0..pi.)
        assert!(close(p.flux(), want, 1e-12));
        assert_eq!(p.candela(1.0, 2.0), 250.0);
    }

    #[test]
    fn lambertian_downlight_flux_is_pi_i0() {
        let p = table(&steps(0.0, 90.0, 5.0), &[0.0], |v, _| {
            1000.0 * v.to_radians().cos()
        });
        let want = PI * 1000.0;
        let got = p.flux();
        assert!(close(got, want, 2e-3), "{got} vs {want}");
        // The chords of the concave cosine lie below it: a little less.
        assert!(got < want);
        // Nothing above the horizontal.
        assert_eq!(p.candela(100f64.to_radians(), 0.0), 0.0);
        assert_eq!(p.candela(PI, 0.0), 0.0);
    }

    #[test]
    fn quadrant_symmetry_mirrors_about_both_planes() {
        // Varies with the azimuth everywhere in 0..90, so a wrong fold shows.
        let p = table(&steps(0.0, 90.0, 10.0), &steps(0.0, 90.0, 15.0), |v, h| {
            100.0 + v + 3.0 * h
        });
        let t = 40f64.to_radians();
        let at = |deg: f64| p.candela(t, deg.to_radians());
        // 100 -> 80 (mirror about 90-270), 200 -> 20 (about 0-180, then 90-270), 300 -> 60.
        for (phi, mirror) in [(100.0, 80.0), (200.0, 20.0), (300.0, 60.0), (-30.0, 30.0)] {
            assert!(
                (at(phi) - at(mirror)).abs() < 1e-9,
                "{phi}: {} vs {mirror}: {}",
                at(phi),
                at(mirror)
            );
        }
        assert!((at(80.0) - (100.0 + 40.0 + 240.0)).abs() < 1e-9);
    }

    #[test]
    fn bilateral_symmetry_mirrors_about_the_0_180_plane() {
        let p = table(
            &steps(0.0, 180.0, 30.0),
            &steps(0.0, 180.0, 45.0),
            |v, h| 10.0 + v + h,
        );
        let t = 60f64.to_radians();
        let at = |deg: f64| p.candela(t, deg.to_radians());
        assert!((at(270.0) - at(90.0)).abs() < 1e-9);
        assert!((at(90.0) - 160.0).abs() < 1e-9);
        assert!((at(200.0) - at(160.0)).abs() < 1e-9);
        assert!(at(200.0) != at(20.0));
    }

    #[test]
    fn bilateral_symmetry_about_the_90_270_plane() {
        let p = table(&[0.0, 90.0], &steps(90.0, 270.0, 45.0), |_, h| h);
        let at = |deg: f64| p.candela(0.5, deg.to_radians());
        // Mirror about the 90-270 plane: phi -> 180 - phi.
        assert!((at(0.0) - 180.0).abs() < 1e-9);
        assert!((at(30.0) - 150.0).abs() < 1e-9);
        assert!((at(300.0) - 240.0).abs() < 1e-9);
        assert!((at(200.0) - 200.0).abs() < 1e-9);
    }

    #[test]
    fn full_table_closes_through_360() {
        // 0..315 by 45: between 315 and 360 the values run back to the 0 plane's.
        let p = table(&[0.0, 90.0], &steps(0.0, 315.0, 45.0), |_, h| h);
        let at = |deg: f64| p.candela(0.3, deg.to_radians());
        assert!((at(337.5) - 157.5).abs() < 1e-9);
        assert!((at(100.0) - 100.0).abs() < 1e-9);
        assert!((at(-22.5) - at(337.5)).abs() < 1e-9);
    }

    #[test]
    fn halfway_between_two_angles_is_the_mean() {
        let p = table(&[0.0, 20.0, 90.0], &[0.0, 30.0, 90.0], |v, h| {
            (v * 7.0 + 1.0) * (h + 2.0)
        });
        // Vertical: halfway between 0 and 20 in the 30 plane.
        let mean_v = 0.5 * (p.candela[1][0] + p.candela[1][1]);
        assert!((p.candela(10f64.to_radians(), 30f64.to_radians()) - mean_v).abs() < 1e-9);
        // Horizontal: halfway between 30 and 90 at vertical 20.
        let mean_h = 0.5 * (p.candela[1][1] + p.candela[2][1]);
        assert!((p.candela(20f64.to_radians(), 60f64.to_radians()) - mean_h).abs() < 1e-9);
        // Both: the mean of the four corners.
        let corners = (p.candela[1][1] + p.candela[1][2] + p.candela[2][1] + p.candela[2][2]) / 4.0;
        assert!((p.candela(55f64.to_radians(), 60f64.to_radians()) - corners).abs() < 1e-9);
        // At a listed angle: the table's value (to the rounding of degrees to radians and back).
        assert!((p.candela(20f64.to_radians(), 30f64.to_radians()) - p.candela[1][1]).abs() < 1e-9);
    }

    #[test]
    fn flux_is_the_integral_of_candela_for_every_symmetry() {
        let shape =
            |v: f64, h: f64| 50.0 + 40.0 * (v / 30.0).sin() + 0.2 * h + (h / 40.0).cos() * 10.0;
        let cases = [
            table(&steps(0.0, 180.0, 15.0), &[0.0], shape),
            table(&steps(0.0, 90.0, 7.5), &steps(0.0, 90.0, 22.5), shape),
            table(&steps(90.0, 180.0, 10.0), &steps(0.0, 180.0, 30.0), shape),
            table(&steps(0.0, 180.0, 20.0), &steps(90.0, 270.0, 45.0), shape),
            table(&steps(0.0, 90.0, 10.0), &steps(0.0, 300.0, 60.0), shape),
            table(&steps(0.0, 180.0, 10.0), &steps(0.0, 360.0, 40.0), shape),
        ];
        for p in &cases {
            let (exact, brute) = (p.flux(), brute_flux(p, 720));
            assert!(
                close(exact, brute, 2e-4),
                "horizontal {:?}: flux {exact} vs quadrature {brute}",
                p.horizontal
            );
        }
    }

    #[test]
    fn max_candela_is_the_tables_largest() {
        let p = table(&[0.0, 45.0, 90.0], &[0.0, 90.0], |v, h| v + h);
        assert_eq!(p.max_candela(), 180.0);
    }

    #[test]
    fn hand_built_tables_do_not_panic() {
        let mut p = table(&[0.0, 90.0], &[0.0, 90.0], |_, _| 1.0);
        p.candela.pop();
        p.candela[0].clear();
        assert_eq!(p.candela(0.5, 0.5), 0.0);
        assert!(p.flux().is_finite());
        let empty = table(&[], &[], |_, _| 1.0);
        assert_eq!(empty.candela(0.1, 0.1), 0.0);
        assert_eq!(empty.flux(), 0.0);
        assert_eq!(p.candela(f64::NAN, 0.0), 0.0);
    }

    #[test]
    fn variants() {
        assert_eq!(variant("IESNA:LM-63-2002"), 2002);
        assert_eq!(variant("IESNA: LM-63-1995 "), 1995);
        assert_eq!(variant("IES:LM-63-2019"), 2019);
        assert_eq!(variant("IESNA91"), 1991);
        assert_eq!(variant("EXAMPLE LIGHTING"), 1986);
    }
}
