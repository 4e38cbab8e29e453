//! IES LM-63 photometric files (`tests/corpus/ies/`, see its README): each corpus file parses
//! to the table it holds (counts, values with the multipliers applied, symmetry, the flux of
//! the distribution it samples), and broken variants of them are refused with an
//! `Error::Input` at the line at fault, never a panic.

use glam::DVec3;
use radiosity::scene::ies::{PhotometricType, Photometry};
use radiosity::scene::luminaire::{frame, Distribution, Luminaire};
use radiosity::Error;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

fn corpus(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/corpus/ies")
        .join(name)
}

fn text(name: &str) -> String {
    std::fs::read_to_string(corpus(name)).unwrap()
}

fn read(name: &str) -> Photometry {
    Photometry::read(&corpus(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn deg(d: f64) -> f64 {
    d.to_radians()
}

fn assert_close(got: f64, want: f64, rel: f64, what: &str) {
    assert!(
        (got - want).abs() <= rel * want.abs(),
        "{what}: {got} vs {want} ({:+.4} %)",
        100.0 * (got / want - 1.0)
    );
}

/// The refusal of `text` parsed as `broken.ies`: (location, message).
fn refusal(text: &str) -> (String, String) {
    match Photometry::parse(text, "broken.ies") {
        Ok(p) => panic!(
            "parsed ({} x {} table)",
            p.horizontal.len(),
            p.vertical.len()
        ),
        Err(Error::Input { location, message }) => (location, message),
        Err(e) => panic!("not an input error: {e}"),
    }
}

/// Asserts that `text` is refused at `line` with a message containing `piece`.
fn refused_at(text: &str, line: usize, piece: &str) {
    let (location, message) = refusal(text);
    assert!(
        location.ends_with(&format!(":{line}")),
        "refused at {location}, not line {line}: {message}"
    );
    assert!(
        message.contains(piece),
        "message at {location} lacks '{piece}': {message}"
    );
}

/// The 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    let at = text
        .find(needle)
        .unwrap_or_else(|| panic!("'{needle}' not in the text"));
    1 + text[..at].matches('\n').count()
}

/// `text` with the first `from` replaced by `to` (which must be there).
fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "'{from}' not in the text");
    text.replacen(from, to, 1)
}

/// Byte offsets where the tokens of `text` end (separators: whitespace and commas), and the
/// line of each.
fn token_ends(text: &str) -> Vec<(usize, usize)> {
    let sep = |c: char| c.is_whitespace() || c == ',';
    let mut ends = Vec::new();
    let mut line = 1;
    let mut in_token = false;
    for (i, c) in text.char_indices() {
        if sep(c) {
            if in_token {
                ends.push((i, line));
            }
            in_token = false;
        } else {
            in_token = true;
        }
        if c == '\n' {
            line += 1;
        }
    }
    if in_token {
        ends.push((text.len(), line));
    }
    ends
}

const FILES: [&str; 6] = [
    "downlight-2002.ies",
    "globe-1991.ies",
    "wallwasher-tilt-1995.ies",
    "uplight-commas-2019.ies",
    "panel-1986.ies",
    // A real one (SOURCE.md): CRLF, long keyword lines, a trailing tab.
    "ushio-b1-module-2002.ies",
];

#[test]
fn lm63_2002_downlight_with_quadrant_symmetry() {
    let p = read("downlight-2002.ies");
    assert_eq!(p.kind, PhotometricType::C);
    assert!(p.path.ends_with("downlight-2002.ies"));
    assert_eq!(p.vertical.len(), 19);
    assert_eq!(
        (p.vertical[0], p.vertical[1], p.vertical[18]),
        (0.0, 5.0, 90.0)
    );
    assert_eq!(p.horizontal, [0.0, 22.5, 45.0, 67.5, 90.0]);
    assert_eq!(p.candela.len(), 5);
    assert!(p.candela.iter().all(|row| row.len() == 19));
    // Candela multiplier 2 applied (the file's 500.0, 480.8, 469.8, 0.0); the future-use
    // field (1.0) is not a factor in LM-63-2002.
    assert_eq!(p.candela[0][0], 1000.0);
    assert_eq!(p.candela[0][4], 2.0 * 480.8);
    assert_eq!(p.candela[2][4], 2.0 * 469.8);
    assert_eq!(p.candela[4][18], 0.0);
    assert_eq!(p.max_candela(), 1000.0);
    assert_eq!((p.lamps, p.lumens_per_lamp), (1, -1.0));
    assert_eq!((p.width_m, p.length_m, p.height_m), (0.15, 0.15, 0.08));
    assert_eq!(p.keywords.len(), 8);
    assert_eq!(
        p.keywords[0],
        ("TEST".to_string(), "RAD-2002-017".to_string())
    );
    assert_eq!(
        p.keywords[5],
        (
            "LUMINAIRE".to_string(),
            "Recessed downlight, square aperture, clear lens,\nquadrant-symmetric distribution"
                .to_string()
        )
    );
    assert_eq!(p.keywords[7].0, "_ABSOLUTE");
    // At a listed vertical angle between two planes: the planes' values interpolated.
    let t = 20.0 / 22.5;
    let between = p.candela[0][4] * (1.0 - t) + p.candela[1][4] * t;
    assert_close(p.candela(deg(20.0), deg(20.0)), between, 1e-9, "20/20");
    // Quadrant symmetry: 160, 200 and 340 degrees mirror 20.
    for phi in [160.0, 200.0, 340.0] {
        assert_close(
            p.candela(deg(20.0), deg(phi)),
            between,
            1e-9,
            &format!("20/{phi}"),
        );
    }
    // Nothing above the horizontal.
    assert_eq!(p.candela(deg(95.0), 0.0), 0.0);
    // The file samples I = 1000 cos(t) (1 + 0.2 sin^2(t) cos(2 phi)), whose flux is
    // pi 1000 lm (the cos(2 phi) term integrates to 0 around the axis).
    assert_close(p.flux(), PI * 1000.0, 1e-3, "flux");
}

#[test]
fn lm63_1991_globe_is_rotationally_symmetric() {
    let p = read("globe-1991.ies");
    assert_eq!(p.vertical.len(), 19);
    assert_eq!((p.vertical[0], p.vertical[18]), (0.0, 180.0));
    assert_eq!(p.horizontal, [0.0]);
    // Ballast factor 0.9 and (before LM-63-2002) ballast-lamp factor 0.95: 0.855.
    let factor = 0.9 * 0.95;
    assert_close(p.candela[0][0], 400.0 * factor, 1e-12, "nadir");
    assert_close(p.candela[0][18], 200.0 * factor, 1e-12, "zenith");
    assert_close(p.max_candela(), 400.0 * factor, 1e-12, "max");
    for phi in [0.0, 1.0, 2.5, 4.0, -1.0] {
        assert_close(
            p.candela(deg(90.0), phi),
            300.0 * factor,
            1e-12,
            "horizontal",
        );
    }
    assert_close(p.candela(PI, 0.3), 200.0 * factor, 1e-12, "theta = pi");
    assert_eq!((p.lamps, p.lumens_per_lamp), (1, 1500.0));
    // Units type 1: 0.8 ft.
    assert_close(p.width_m, 0.8 * 0.3048, 1e-12, "width");
    assert_close(p.height_m, 0.8 * 0.3048, 1e-12, "height");
    assert_eq!(p.keywords.len(), 4);
    assert_eq!(p.keywords[3].1, "100 W incandescent, 1500 lm");
    // I = (300 + 100 cos t) 0.855: flux 4 pi 300 0.855 (the cosine term integrates to 0).
    assert_close(p.flux(), 4.0 * PI * 300.0 * factor, 1e-3, "flux");
}

#[test]
fn lm63_1995_with_tilt_include_and_bilateral_symmetry() {
    let p = read("wallwasher-tilt-1995.ies");
    assert_eq!(p.vertical.len(), 19);
    assert_eq!(p.horizontal, [0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0]);
    // The tilt data (4 lines) is read and skipped: the header after it is the lamp data.
    assert_eq!((p.lamps, p.lumens_per_lamp), (2, 2850.0));
    assert_eq!((p.width_m, p.length_m, p.height_m), (1.22, 0.3, 0.1));
    // Multiplier 0.5, ballast factor 0.9, ballast-lamp factor 1.05.
    let factor = 0.5 * 0.9 * 1.05;
    assert_close(p.candela[0][0], 400.0 * factor, 1e-12, "nadir");
    assert_close(
        p.candela[3][6],
        346.4 * factor,
        1e-12,
        "plane 90, 30 degrees",
    );
    // Bilateral symmetry about the 0-180 plane: 270 mirrors 90, 200 mirrors 160.
    for (phi, mirror) in [(270.0, 90.0), (200.0, 160.0), (315.0, 45.0)] {
        assert_close(
            p.candela(deg(42.0), deg(phi)),
            p.candela(deg(42.0), deg(mirror)),
            1e-12,
            &format!("{phi}"),
        );
    }
    assert!(p.candela(deg(42.0), 0.0) > p.candela(deg(42.0), PI));
    // I = 400 factor cos(t) (1 + 0.5 sin(t) cos(phi)): flux pi 400 factor.
    assert_close(p.flux(), PI * 400.0 * factor, 1e-3, "flux");
}

#[test]
fn lm63_2019_uplight_with_commas_and_wrapped_numbers() {
    let p = read("uplight-commas-2019.ies");
    assert_eq!(p.vertical.len(), 19);
    assert_eq!((p.vertical[0], p.vertical[18]), (90.0, 180.0));
    assert_eq!(p.horizontal.len(), 8);
    assert_eq!((p.horizontal[0], p.horizontal[7]), (0.0, 315.0));
    // The 2019 "file generation type" (1.00001) is not a factor.
    assert_eq!(p.candela[0][18], 200.0);
    assert_eq!(p.candela[7][18], 200.0);
    assert_eq!(p.max_candela(), 208.2);
    // Nothing below the horizontal.
    assert_eq!(p.candela(deg(60.0), 0.0), 0.0);
    // No symmetry: between the last plane (315) and 360 the values run back to plane 0's.
    let (v, mid) = (6, 0.5 * (p.candela[7][6] + p.candela[0][6]));
    assert_close(
        p.candela(deg(p.vertical[v]), deg(337.5)),
        mid,
        1e-9,
        "337.5",
    );
    assert!(p.candela(deg(120.0), 0.0) > p.candela(deg(120.0), PI));
    // Negative sizes (a round opening in LM-63-2002 and later) keep their sign.
    assert_eq!((p.width_m, p.length_m, p.height_m), (-0.6, -0.6, 0.05));
    assert_eq!(p.keywords.len(), 5);
    // I = 200 (-cos t) (1 + 0.3 sin(t) cos(phi)) above the horizontal: flux pi 200.
    assert_close(p.flux(), PI * 200.0, 1e-3, "flux");
}

#[test]
fn lm63_1986_label_lines_and_a_full_table() {
    let p = read("panel-1986.ies");
    assert!(p.keywords.is_empty());
    assert_eq!(p.vertical, [0.0, 30.0, 60.0, 90.0]);
    assert_eq!(p.horizontal, [0.0, 90.0, 180.0, 270.0, 360.0]);
    // 150 cd times the 1986 ballast-lamp factor 0.8.
    assert!(p.candela.iter().flatten().all(|&c| c == 120.0));
    assert_eq!(p.candela(deg(45.0), deg(123.0)), 120.0);
    assert_close(p.width_m, 2.0 * 0.3048, 1e-12, "width");
    assert_eq!(p.height_m, 0.0);
    // Constant over the lower hemisphere: 2 pi 120 lm, exactly.
    assert_close(p.flux(), 2.0 * PI * 120.0, 1e-12, "flux");
}

#[test]
fn tilt_file_references_and_one_trailing_token_are_accepted() {
    let good = text("downlight-2002.ies");
    let flux = Photometry::parse(&good, "good.ies").unwrap().flux();
    let other = edit(&good, "TILT=NONE", "TILT=lamp-tilt.dat");
    assert_eq!(Photometry::parse(&other, "t.ies").unwrap().flux(), flux);
    // One stray token after the table (an end marker) is tolerated.
    let marked = format!("{good}END\r\n");
    assert_eq!(Photometry::parse(&marked, "t.ies").unwrap().flux(), flux);
    // LF line ends, a byte-order mark, a DOS end-of-file byte.
    let lf = format!("\u{feff}{}\u{1a}", good.replace("\r\n", "\n"));
    assert_eq!(Photometry::parse(&lf, "t.ies").unwrap().flux(), flux);
}

#[test]
fn broken_variants_are_refused_at_the_line() {
    let good = text("downlight-2002.ies");
    let header = "1 -1 2.0 19 5 1 2 0.15 0.15 0.08";
    assert_eq!(line_of(&good, header), 12);
    // A finite but absurd candela value: refused here, not an internal error in the solve.
    let row = "500.0 498.6 494.5";
    refused_at(
        &edit(&good, row, "500.0 1e31 494.5"),
        line_of(&good, row),
        "above the 1e30",
    );
    // Header values.
    refused_at(
        &edit(&good, header, "1 -1 2.0 0 5 1 2 0.15 0.15 0.08"),
        12,
        "at least 2",
    );
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 -5 1 2 0.15 0.15 0.08"),
        12,
        "negative",
    );
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 50000000 1 2 0.15 0.15 0.08"),
        12,
        "more than 10000",
    );
    refused_at(
        &edit(&good, header, "1 -1 2.0 19.5 5 1 2 0.15 0.15 0.08"),
        12,
        "whole number",
    );
    refused_at(
        &edit(&good, header, "1 -1 0 19 5 1 2 0.15 0.15 0.08"),
        12,
        "candela multiplier is 0",
    );
    refused_at(
        &edit(&good, header, "1 -1 -2 19 5 1 2 0.15 0.15 0.08"),
        12,
        "candela multiplier is -2",
    );
    // Types B and A are read, but this table's angles (0..90 x 0..90) are type C's: refused
    // at its vertical angles (LM-63 leaves the half below 0 undefined for A and B).
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 5 2 2 0.15 0.15 0.08"),
        14,
        "type B vertical angles from 0 are refused",
    );
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 5 3 2 0.15 0.15 0.08"),
        14,
        "type A vertical angles from 0 are refused",
    );
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 5 0 2 0.15 0.15 0.08"),
        12,
        "photometric type is 0",
    );
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 5 1 3 0.15 0.15 0.08"),
        12,
        "units type is 3",
    );
    refused_at(&edit(&good, "1.0 1.0 32.5", "0 1.0 32.5"), 13, "ballast");
    // Counts within the limit but far beyond the data: refused where the data disagrees
    // (here the horizontal angles, read as more vertical ones), without allocating 10^8
    // values.
    refused_at(
        &edit(&good, header, "1 -1 2.0 10000 10000 1 2 0.15 0.15 0.08"),
        16,
        "ascending",
    );
    // A letter, NaN, a negative value in the table.
    refused_at(
        &edit(&good, "480.8", "48O.8"),
        17,
        "'48O.8' is not a number",
    );
    refused_at(&edit(&good, "498.9", "NaN"), 17, "not a finite number");
    refused_at(&edit(&good, "498.9", "inf"), 17, "not a finite number");
    refused_at(
        &edit(&good, "\n500.0 498.6", "\n-500.0 498.6"),
        19,
        "negative",
    );
    refused_at(&edit(&good, "176.6", "-176.6"), 26, "negative");
    // Angles out of order, out of range.
    refused_at(&edit(&good, "\n50 55 60", "\n55 50 60"), 15, "ascending");
    refused_at(&edit(&good, "\n50 55 60", "\n50 55 55"), 15, "ascending");
    refused_at(
        &edit(&good, "0 22.5 45 67.5 90", "0 45 22.5 67.5 90"),
        16,
        "ascending",
    );
    refused_at(
        &edit(&good, "\n0 5 10", "\n1 5 10"),
        14,
        "first vertical angle",
    );
    refused_at(
        &edit(&good, "80 85 90", "80 85 95"),
        15,
        "last vertical angle",
    );
    refused_at(
        &edit(&good, "0 22.5 45 67.5 90", "0 22.5 45 67.5 100"),
        16,
        "last horizontal angle",
    );
    refused_at(
        &edit(&good, "0 22.5 45 67.5 90", "10 22.5 45 67.5 90"),
        16,
        "first horizontal angle",
    );
    // The TILT line: missing (the lamp data then stands where it was), empty.
    refused_at(&edit(&good, "TILT=NONE\r\n", ""), 11, "TILT=NONE");
    refused_at(
        &edit(&good, "TILT=NONE", "TILT="),
        11,
        "TILT= needs a value",
    );
    // Too many values: counts too small, or data appended.
    refused_at(&format!("{good}1 2 3\r\n"), 27, "3 values");
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 4 1 2 0.15 0.15 0.08"),
        16,
        "last horizontal angle is 67.5",
    );
}

#[test]
fn truncated_files_name_the_last_line_and_the_missing_count() {
    let good = text("downlight-2002.ies");
    let ends = token_ends(&good);
    // Tokens of the numeric block: those after the TILT line.
    let tilt = ends.iter().position(|&(_, line)| line == 11).unwrap();
    let block = &ends[tilt + 1..];
    let total = 13 + 19 + 5 + 19 * 5;
    assert_eq!(block.len(), total);
    for keep in [0, 1, 3, 4, 5, 12, 13, 20, 32, 37, 38, 60, 131] {
        let (end, line) = if keep == 0 {
            ends[tilt]
        } else {
            block[keep - 1]
        };
        let (location, message) = refusal(&good[..end]);
        assert!(
            location.ends_with(&format!(":{line}")),
            "{keep} values kept: refused at {location}, not line {line}: {message}"
        );
        // Once the counts are read (5 values) the number missing is exact.
        let missing = if keep >= 5 {
            format!("with {} value(s) missing", total - keep)
        } else {
            format!("with {} or more value(s) missing", 13 - keep)
        };
        assert!(message.contains(&missing), "{keep}: {message}");
    }
    // Truncated in the keywords: no TILT line, named at the last line there is.
    let (location, message) = refusal(&good[..good.find("[LUMCAT]").unwrap()]);
    assert!(location.ends_with(":5"), "{location}: {message}");
    assert!(message.contains("no TILT= line"), "{message}");
    // Truncated in the TILT=INCLUDE data.
    let tilted = text("wallwasher-tilt-1995.ies");
    let cut = tilted.find("0 15 30").unwrap() + "0 15 30".len();
    let (location, message) = refusal(&tilted[..cut]);
    assert!(location.ends_with(":9"), "{location}: {message}");
    assert!(message.contains("tilt angle 4 of 7"), "{message}");
}

#[test]
fn every_prefix_of_every_corpus_file_is_refused_without_a_panic() {
    for name in FILES {
        let good = text(name);
        let ends = token_ends(&good);
        // Every character boundary: no panic, whatever the answer (a cut inside the last
        // number, "12." of "12.5", can still be a whole table).
        for cut in (0..=good.len()).filter(|&c| good.is_char_boundary(c)) {
            let _ = Photometry::parse(&good[..cut], name);
        }
        // Every token boundary short of the last token: refused as an input error.
        for &(end, line) in &ends[..ends.len() - 1] {
            match Photometry::parse(&good[..end], name) {
                Err(Error::Input { location, .. }) => assert!(
                    location.starts_with(name),
                    "{name} cut at line {line}: {location}"
                ),
                other => panic!("{name} cut at line {line} (byte {end}): {other:?}"),
            }
        }
        assert!(Photometry::parse(&good[..ends[ends.len() - 1].0], name).is_ok());
    }
}

#[test]
fn read_reports_io_errors_and_reads_latin_1() {
    let missing = corpus("no-such-file.ies");
    assert!(matches!(Photometry::read(&missing), Err(Error::Io { .. })));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("latin1.ies");
    let mut bytes = text("panel-1986.ies").into_bytes();
    // A Latin-1 degree sign (0xB0, not UTF-8) in a keyword line.
    let mut head = b"IESNA:LM-63-2002\n[LUMINAIRE] 30\xb0 beam\n".to_vec();
    head.append(&mut bytes);
    std::fs::write(&path, head).unwrap();
    let p = Photometry::read(&path).unwrap();
    assert_eq!(p.keywords[0].1, "30\u{b0} beam");
    // (From 2002 on the ballast-lamp field is no factor: 150 cd as in the file.)
    assert_eq!(p.max_candela(), 150.0);
}

// ---------------------------------------------------------------------------------------------
// Photometric types A and B against type C (the module doc of `scene::ies` gives the mapping).

/// A table entry's luminaire-frame direction from its (vertical, horizontal) angles, degrees.
type Dir = fn(f64, f64) -> [f64; 3];

/// The luminaire-frame direction of a type C entry (vertical t, horizontal p, degrees).
fn dir_c(t: f64, p: f64) -> [f64; 3] {
    let (t, p) = (deg(t), deg(p));
    [t.sin() * p.cos(), t.sin() * p.sin(), -t.cos()]
}

/// The luminaire-frame direction of a type B entry (vertical V, horizontal H, degrees): the
/// polar axis is +y, V turns right-handed about it from the aim -z, H is the latitude.
fn dir_b(v: f64, h: f64) -> [f64; 3] {
    let (v, h) = (deg(v), deg(h));
    [-v.sin() * h.cos(), h.sin(), -v.cos() * h.cos()]
}

/// The same for type A: polar axis +x.
fn dir_a(v: f64, h: f64) -> [f64; 3] {
    let (v, h) = (deg(v), deg(h));
    [h.sin(), v.sin() * h.cos(), -v.cos() * h.cos()]
}

/// The type C angles (radians) that `Photometry::candela` takes for the unit direction `l`.
fn angles_of(l: [f64; 3]) -> (f64, f64) {
    let theta = (-l[2]).clamp(-1.0, 1.0).acos();
    (theta, l[1].atan2(l[0]).rem_euclid(2.0 * PI))
}

fn steps(from: f64, to: f64, step: f64) -> Vec<f64> {
    let n = ((to - from) / step).round() as usize;
    (0..=n).map(|k| from + k as f64 * step).collect()
}

/// An LM-63-2002 file of photometric type `kind` (1 C, 2 B, 3 A) holding `f` sampled at the
/// directions `dir(v, h)` of its grid, absolute photometry, multiplier 1.
fn lm63(
    kind: u32,
    vertical: &[f64],
    horizontal: &[f64],
    dir: impl Fn(f64, f64) -> [f64; 3],
    f: impl Fn([f64; 3]) -> f64,
) -> String {
    let list = |xs: &[f64]| {
        xs.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut s = format!(
        "IESNA:LM-63-2002\r\n[TEST] synthetic type {kind}\r\nTILT=NONE\r\n1 -1 1 {} {} {kind} 2 0 0 0\r\n1 1 10\r\n{}\r\n{}\r\n",
        vertical.len(),
        horizontal.len(),
        list(vertical),
        list(horizontal)
    );
    for &h in horizontal {
        let row: Vec<f64> = vertical.iter().map(|&v| f(dir(v, h))).collect();
        s += &list(&row);
        s += "\r\n";
    }
    s
}

/// The lobe the A/B tests sample: I0 exp(k (l.a - 1)) in the hemisphere in front of the
/// luminaire (l.z <= 0), 0 behind; a = the aim tilted toward +x (C0) and -y (C270), so that a
/// mirrored or turned mapping shows. Its angular second derivatives are at most I0 (k + k^2).
const I0: f64 = 1000.0;
const K: f64 = 3.0;
fn lobe(l: [f64; 3]) -> f64 {
    let a = {
        let (x, y, z) = (0.45, -0.25, -1.0);
        let n = f64::sqrt(x * x + y * y + z * z);
        [x / n, y / n, z / n]
    };
    if l[2] > 0.0 {
        return 0.0;
    }
    I0 * (K * (l[0] * a[0] + l[1] * a[1] + l[2] * a[2] - 1.0)).exp()
}

/// The type C table of the lobe: 0..90 x 0..360, every `step` degrees.
fn lobe_c(step: f64) -> Photometry {
    let text = lm63(
        1,
        &steps(0.0, 90.0, step),
        &steps(0.0, 360.0, step),
        dir_c,
        lobe,
    );
    Photometry::parse(&text, "lobe-c.ies").unwrap()
}

/// The type A or B table of the lobe: -90..90 x -90..90, every `step` degrees.
fn lobe_ab(kind: PhotometricType, step: f64) -> Photometry {
    let (code, dir): (u32, Dir) = match kind {
        PhotometricType::B => (2, dir_b),
        PhotometricType::A => (3, dir_a),
        PhotometricType::C => unreachable!(),
    };
    let grid = steps(-90.0, 90.0, step);
    let text = lm63(code, &grid, &grid, dir, lobe);
    let p = Photometry::parse(&text, "lobe-ab.ies").unwrap();
    assert_eq!(p.kind, kind);
    p
}

/// Deterministic unit directions spread over the sphere (a Fibonacci lattice).
fn sphere_points(n: usize) -> Vec<[f64; 3]> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|k| {
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let p = golden * k as f64;
            [r * p.cos(), r * p.sin(), z]
        })
        .collect()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn type_b_and_type_a_tables_agree_with_type_c_at_shared_grid_directions() {
    let c = lobe_c(2.5);
    for (kind, dir) in [
        (PhotometricType::B, dir_b as Dir),
        (PhotometricType::A, dir_a),
    ] {
        let ab = lobe_ab(kind, 2.5);
        // The A/B great circles V = 0 and H = 0 lie in type C planes (C90/C270 and C0/C180
        // for B, the other way round for A), on both grids: the tables' own values there.
        let mut shared = 0;
        for s in steps(-90.0, 90.0, 2.5) {
            for (v, h) in [(0.0, s), (s, 0.0)] {
                let l = dir(v, h);
                let (theta, phi) = angles_of(l);
                let want = lobe(l);
                let (got_ab, got_c) = (ab.candela(theta, phi), c.candela(theta, phi));
                assert!(
                    (got_ab - want).abs() <= 1e-9 * I0,
                    "{kind:?} V {v} H {h}: {got_ab} vs the lobe's {want}"
                );
                assert!(
                    (got_c - want).abs() <= 1e-9 * I0,
                    "C at {kind:?} V {v} H {h}: {got_c} vs {want}"
                );
                shared += 1;
            }
        }
        assert_eq!(shared, 2 * 73);
        // Where each A/B pole and quarter points, in type C terms (a wrong sign or axis would
        // read the lobe on the other side, where it is several times weaker).
        let expect: [((f64, f64), [f64; 3]); 3] = match kind {
            PhotometricType::B => [
                ((30.0, 0.0), dir_c(30.0, 180.0)),
                ((0.0, 30.0), dir_c(30.0, 90.0)),
                ((-30.0, 0.0), dir_c(30.0, 0.0)),
            ],
            _ => [
                ((30.0, 0.0), dir_c(30.0, 90.0)),
                ((0.0, 30.0), dir_c(30.0, 0.0)),
                ((-30.0, 0.0), dir_c(30.0, 270.0)),
            ],
        };
        for ((v, h), l) in expect {
            assert!(dist(dir(v, h), l) < 1e-12, "{kind:?} ({v}, {h})");
            let (theta, phi) = angles_of(l);
            assert!((ab.candela(theta, phi) - lobe(l)).abs() <= 1e-9 * I0);
        }
        // Behind the luminaire nothing, in front of it something.
        assert_eq!(ab.candela(deg(120.0), deg(33.0)), 0.0);
        assert_eq!(ab.candela(PI, 0.0), 0.0);
        assert!(ab.candela(deg(89.0), deg(200.0)) > 0.0);
    }
}

#[test]
fn type_b_and_type_a_agree_with_type_c_in_every_direction_within_the_interpolation_bound() {
    // Both tables sample the lobe every 2.5 degrees. The tensor-product linear interpolant
    // is within (d^2 / 8) (max |f_uu| + max |f_ww|) of f; in either system's angles the
    // direction's first and second derivatives have norms <= 1, so |f_uu| <= I0 (K + K^2).
    let step = 2.5;
    let bound = deg(step).powi(2) / 8.0 * 2.0 * I0 * (K + K * K);
    let c = lobe_c(step);
    let place = |p: &Photometry| Luminaire {
        name: "lobe".into(),
        origin: "test".into(),
        position: DVec3::ZERO,
        world_from_luminaire: frame(DVec3::new(0.3, -1.0, 0.2), 27.0).unwrap(),
        distribution: Distribution::Ies(Box::new(p.clone())),
        scale: 1.0,
        color: DVec3::ONE,
    };
    let lc = place(&c);
    for kind in [PhotometricType::B, PhotometricType::A] {
        let ab = lobe_ab(kind, step);
        let lab = place(&ab);
        let (mut worst_ab, mut worst_c, mut lit) = (0.0f64, 0.0f64, 0);
        for w in sphere_points(20_000) {
            let world = DVec3::from(w);
            // The analytic lobe in the luminaire's frame.
            let l = lc.world_from_luminaire.transpose() * world;
            let want = lobe(l.to_array());
            let (got_ab, got_c) = (lab.candela(world), lc.candela(world));
            worst_ab = worst_ab.max((got_ab - want).abs());
            worst_c = worst_c.max((got_c - want).abs());
            assert!(
                (got_ab - got_c).abs() <= 2.0 * bound,
                "{kind:?} toward {world}: {got_ab} vs type C {got_c} (bound {})",
                2.0 * bound
            );
            lit += usize::from(want > 0.0);
        }
        println!(
            "{kind:?}: worst |I - lobe| {worst_ab:.4} cd (type C {worst_c:.4} cd), bound {bound:.4} cd"
        );
        assert!(worst_ab <= bound && worst_c <= bound);
        assert!(lit > 9_000, "{lit} directions lit");
        // The fluxes: each integrates its interpolant, within 2 pi bound of the lobe's.
        let (fab, fc) = (lab.flux_lm(), lc.flux_lm());
        println!("{kind:?}: flux {fab:.4} lm, type C {fc:.4} lm");
        assert!((fab - fc).abs() <= 2.0 * 2.0 * PI * bound, "{fab} vs {fc}");
    }
}

/// The integral of `p.candela` over the sphere by Gauss-Legendre (4 x 4 points) on each cell of
/// a (V, H) grid with `sub` cells per table cell, in the test's own parametrization of the
/// directions (`dir`, solid angle cos H dH dV); V runs the whole circle, so the half behind
/// the luminaire is integrated too.
fn brute_flux_ab(p: &Photometry, dir: Dir, step: f64, sub: usize) -> f64 {
    let x = [-0.861_136_311_594_052_6, -0.339_981_043_584_856_3];
    let w = [0.347_854_845_137_453_9, 0.652_145_154_862_546_1];
    let nodes: Vec<(f64, f64)> = (0..4)
        .map(|i| {
            if i < 2 {
                (x[i], w[i])
            } else {
                (-x[3 - i], w[3 - i])
            }
        })
        .collect();
    let d = step / sub as f64;
    let (nv, nh) = ((360.0 / d).round() as usize, (180.0 / d).round() as usize);
    let mut sum = 0.0;
    for i in 0..nv {
        let v0 = -180.0 + i as f64 * d;
        for j in 0..nh {
            let h0 = -90.0 + j as f64 * d;
            for &(xv, wv) in &nodes {
                for &(xh, wh) in &nodes {
                    let v = v0 + 0.5 * d * (1.0 + xv);
                    let h = h0 + 0.5 * d * (1.0 + xh);
                    let (theta, phi) = angles_of(dir(v, h));
                    sum += wv * wh * p.candela(theta, phi) * deg(h).cos();
                }
            }
        }
    }
    sum * (0.5 * deg(d)).powi(2)
}

#[test]
fn type_a_and_b_flux_is_the_integral_of_their_candela() {
    // Full tables (H -90..90) and laterally symmetric ones (H 0..90), uneven steps.
    let uneven = [
        -90.0, -70.0, -45.0, -30.0, -10.0, 0.0, 5.0, 20.0, 50.0, 75.0, 90.0,
    ];
    let half = [0.0, 10.0, 25.0, 45.0, 60.0, 90.0];
    for (code, kind, dir) in [
        (2, PhotometricType::B, dir_b as Dir),
        (3, PhotometricType::A, dir_a),
    ] {
        for horizontal in [&uneven[..], &half[..]] {
            // A table that is not the sampled lobe's symmetric half: any non-negative values.
            let text = lm63(code, &uneven, horizontal, dir, |l| {
                100.0 + 80.0 * l[0] + 40.0 * l[1] * l[1] - 30.0 * l[2]
            });
            let p = Photometry::parse(&text, "flux.ies").unwrap();
            assert_eq!(p.kind, kind);
            // Cells of 5 degrees split every table cell (all angles are multiples of 5).
            let brute = brute_flux_ab(&p, dir, 5.0, 1);
            let exact = p.flux();
            println!("{kind:?} H {horizontal:?}: flux {exact} vs quadrature {brute}");
            assert!(
                (exact - brute).abs() <= 1e-6 * brute,
                "{kind:?} H {horizontal:?}: flux {exact} vs quadrature {brute}"
            );
        }
        // Lateral symmetry: the 0..90 table is the -90..90 one's half, mirrored.
        let full = Photometry::parse(
            &lm63(code, &uneven, &[-90.0, -45.0, 0.0, 45.0, 90.0], dir, |l| {
                200.0 + 50.0 * l[0].abs().sqrt() + 20.0 * l[1].abs()
            }),
            "full.ies",
        )
        .unwrap();
        let mirrored = Photometry::parse(
            &lm63(code, &uneven, &[0.0, 45.0, 90.0], dir, |l| {
                200.0 + 50.0 * l[0].abs().sqrt() + 20.0 * l[1].abs()
            }),
            "half.ies",
        )
        .unwrap();
        assert!((full.flux() - mirrored.flux()).abs() <= 1e-9 * full.flux());
        for l in sphere_points(500) {
            let (theta, phi) = angles_of(l);
            assert!(
                (full.candela(theta, phi) - mirrored.candela(theta, phi)).abs() < 1e-9,
                "{kind:?} {l:?}"
            );
        }
    }
    // The lobe's tables: both types integrate to the same flux as type C's within the
    // interpolation bound (above), and to their own quadrature within 1e-6.
    for (kind, dir) in [
        (PhotometricType::B, dir_b as Dir),
        (PhotometricType::A, dir_a),
    ] {
        let p = lobe_ab(kind, 5.0);
        let brute = brute_flux_ab(&p, dir, 5.0, 1);
        assert!(
            (p.flux() - brute).abs() <= 1e-6 * brute,
            "{} {brute}",
            p.flux()
        );
    }
}

#[test]
fn broken_type_a_and_b_tables_are_refused_at_the_line() {
    let grid = steps(-90.0, 90.0, 30.0);
    let half = steps(0.0, 90.0, 30.0);
    for (code, name) in [(2, "type B"), (3, "type A")] {
        let good = lm63(code, &grid, &grid, dir_b, lobe);
        assert!(Photometry::parse(&good, "good.ies").is_ok());
        assert!(Photometry::parse(&lm63(code, &grid, &half, dir_b, lobe), "half.ies").is_ok());
        // Lines: 4 the header, 6 the vertical angles, 7 the horizontal ones.
        let header = format!("1 -1 1 7 7 {code} 2 0 0 0");
        assert_eq!(line_of(&good, &header), 4);
        // Vertical angles from 0 (LM-63 does not say what lies below), out of range, short.
        let from0 = lm63(code, &steps(0.0, 90.0, 15.0), &grid, dir_b, lobe);
        refused_at(
            &from0,
            6,
            &format!("{name} vertical angles from 0 are refused"),
        );
        let short = lm63(code, &steps(-90.0, 80.0, 10.0), &grid, dir_b, lobe);
        refused_at(&short, 6, "the last vertical angle is 80");
        let wide = lm63(code, &steps(-100.0, 90.0, 10.0), &grid, dir_b, lobe);
        refused_at(&wide, 6, "the first vertical angle is -100");
        let c_like = lm63(code, &steps(0.0, 180.0, 30.0), &grid, dir_b, lobe);
        refused_at(&c_like, 6, "vertical angles from 0");
        // Horizontal angles: type C's symmetries are not type A/B ones.
        let c_planes = lm63(code, &grid, &steps(0.0, 180.0, 30.0), dir_b, lobe);
        refused_at(&c_planes, 7, "the last horizontal angle is 180");
        let quarter = lm63(code, &grid, &steps(-45.0, 90.0, 15.0), dir_b, lobe);
        refused_at(&quarter, 7, "the first horizontal angle is -45");
        let one = lm63(code, &grid, &[0.0], dir_b, lobe);
        refused_at(&one, 7, "the last horizontal angle is 0");
        let descending = good.replacen("-90 -60 -30 0 30 60 90", "-90 -30 -60 0 30 60 90", 2);
        refused_at(&descending, 6, "strictly ascending");
        // The type field itself.
        refused_at(
            &edit(&good, &header, "1 -1 1 7 7 4 2 0 0 0"),
            4,
            "photometric type is 4",
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Real files (see tests/corpus/ies/SOURCE.md): measurements by Ushio America and by LightLab
// International, as shipped in the MIT-licensed photompy package.

/// The numbers after the TILT=NONE line of `text`, read independently of the parser: the 13
/// header values, the angles, then the candela values (`raw[h][v]`).
struct Raw {
    header: Vec<f64>,
    vertical: Vec<f64>,
    horizontal: Vec<f64>,
    raw: Vec<Vec<f64>>,
}

fn raw_table(text: &str) -> Raw {
    let after = &text[text.find("TILT=NONE").unwrap() + "TILT=NONE".len()..];
    let n: Vec<f64> = after
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    let (nv, nh) = (n[3] as usize, n[4] as usize);
    let vertical = n[13..13 + nv].to_vec();
    let horizontal = n[13 + nv..13 + nv + nh].to_vec();
    let values = &n[13 + nv + nh..];
    assert_eq!(values.len(), nv * nh);
    Raw {
        header: n[..13].to_vec(),
        vertical,
        horizontal,
        raw: values.chunks(nv).map(<[f64]>::to_vec).collect(),
    }
}

/// Midpoint rule over the sphere in (theta, phi), `n` x `2n` cells: independent of `flux`'s
/// weights (and of the table's grid).
fn brute_flux_c(p: &Photometry, n: usize) -> f64 {
    let d = PI / n as f64;
    let mut sum = 0.0;
    for i in 0..n {
        let t = (i as f64 + 0.5) * d;
        for j in 0..2 * n {
            sum += p.candela(t, (j as f64 + 0.5) * d) * t.sin();
        }
    }
    sum * d * d
}

#[test]
fn real_ushio_b1_module_reads_as_its_table_and_integrates_to_its_stated_total() {
    let name = "ushio-b1-module-2002.ies";
    let p = read(name);
    let r = raw_table(&text(name));
    assert_eq!(p.kind, PhotometricType::C);
    assert_eq!((p.vertical.len(), p.horizontal.len()), (37, 17));
    assert_eq!(p.vertical, r.vertical);
    assert_eq!(p.horizontal, r.horizontal);
    assert_eq!((p.vertical[36], p.horizontal[16]), (180.0, 360.0));
    assert_eq!((p.lamps, p.lumens_per_lamp), (1, -1.0));
    // Units type 1 (feet): a 0.05 ft square opening.
    assert_close(p.width_m, 0.05 * 0.3048, 1e-12, "width");
    let keyword = |k: &str| {
        p.keywords
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
            .unwrap_or_else(|| panic!("no [{k}]"))
    };
    assert_eq!(keyword("MANUFAC"), "Ushio");
    assert_eq!(keyword("_INTENSITYUNITS"), "mW/sr");
    // Every value at its table angles: the file's times the candela multiplier 1.32 (ballast
    // factor 1; the LM-63-2002 future-use field is no factor).
    let factor = r.header[2] * r.header[10];
    assert_eq!(factor, 1.32);
    for (j, &h) in r.horizontal.iter().enumerate() {
        for (i, &v) in r.vertical.iter().enumerate() {
            let want = r.raw[j][i] * factor;
            assert_eq!(p.candela[j][i], want);
            // (The 360 plane and the 0 plane are the same direction; the file's agree.)
            let got = p.candela(deg(v), deg(h));
            assert!(
                (got - want).abs() <= 1e-9 * want.max(1.0),
                "{h}/{v}: {got} vs {want}"
            );
        }
    }
    assert_eq!(r.raw[0], r.raw[16]);
    // Absolute photometry (lumens per lamp -1): no lamp flux bounds the output, but the file
    // states its total, [_TOTALLUMINAIRELUMENS] 91.6 (mW here: the data are radiometric).
    // The table integrates to 121.14, 1.32 times that: the total is the unscaled table's
    // (121.14 / 1.32 = 91.77, +0.2 %), the multiplier having been applied after it was
    // computed. (Its sibling in photompy, "B1.5 module.ies", states 116.4 for a table that
    // integrates to 47.4 whatever the rule: stated totals are not always the table's.)
    let stated: f64 = keyword("_TOTALLUMINAIRELUMENS").parse().unwrap();
    let flux = p.flux();
    let brute = brute_flux_c(&p, 720);
    println!(
        "{name}: flux {flux:.4}, quadrature {brute:.4}, stated {stated} (x 1.32 = {:.4})",
        stated * 1.32
    );
    assert_close(brute, flux, 2e-4, "quadrature");
    assert_close(
        flux / factor,
        stated,
        0.005,
        "stated total of the unscaled table",
    );
    // A downward module: nothing beyond 50 degrees from the nadir in any plane (the last
    // non-zero values are at 45 or 50), something at 45 in every plane.
    assert!(p
        .candela
        .iter()
        .all(|row| row[11..].iter().all(|&c| c == 0.0)));
    assert!(p.candela.iter().all(|row| row[9] > 0.0));
    assert_eq!(p.candela(deg(120.0), 0.0), 0.0);
}

#[test]
fn real_rzero_lumenizer_reads_as_its_table() {
    let name = "rzero-lumenizer-LLIA001477-002.ies";
    let p = read(name);
    let r = raw_table(&text(name));
    assert_eq!((p.vertical.len(), p.horizontal.len()), (361, 9));
    // 0..180 by 0.5 x 0..180 by 22.5: bilateral about the 0-180 plane.
    assert_eq!((p.vertical[1], p.vertical[360]), (0.5, 180.0));
    assert_eq!(p.horizontal, steps(0.0, 180.0, 22.5));
    assert_eq!(p.keywords[1].1, "LightLab International Allentown, LLC");
    assert_eq!(
        p.keywords.iter().filter(|(k, _)| k == "OTHER").count(),
        3,
        "{:?}",
        p.keywords
    );
    let factor = r.header[2] * r.header[10];
    assert_eq!(factor, 1.0);
    for (j, &h) in r.horizontal.iter().enumerate() {
        for (i, &v) in r.vertical.iter().enumerate().step_by(7) {
            let want = r.raw[j][i] * factor;
            let got = p.candela(deg(v), deg(h));
            assert!(
                (got - want).abs() <= 1e-9 * want.max(1.0),
                "{h}/{v}: {got} vs {want}"
            );
            // Mirrored about the 0-180 plane.
            let mirror = p.candela(deg(v), deg(360.0 - h));
            assert!(
                (mirror - want).abs() <= 1e-9 * want.max(1.0),
                "{h}/{v} mirrored"
            );
        }
    }
    // Absolute photometry: the flux is what the table integrates to (no lamp lumens bound it);
    // it agrees with an independent quadrature and is below 4 pi times the peak.
    let flux = p.flux();
    let brute = brute_flux_c(&p, 720);
    println!(
        "{name}: flux {flux:.4}, quadrature {brute:.4}, peak {}",
        p.max_candela()
    );
    assert_close(brute, flux, 2e-4, "quadrature");
    assert!(flux > 0.0 && flux < 4.0 * PI * p.max_candela());
}

/// Relative photometry on files that are not vendored (luxpy 1.12.5's, GPL-3.0; see
/// SOURCE.md), read when `RADIOSITY_LUXPY_DIR` names luxpy's `toolboxes/iolidfiles/data`
/// folder, skipped (saying so) otherwise. `luxpy_test_lid_file.ies` (LM-63-1995, 6000 lm
/// lamp): its flux over the lamp's lumens, the light-output ratio, must lie in (0, 1] and match
/// the LORL its EULUMDAT twin `luxpy_test_lid_file.ldt` states (line 23, percent). The
/// LM-63-1986 files `luxpy_test_lid_file2b.ies` and `2t.ies` (label lines, feet) must read
/// back as their tables; their tables integrate to more than their stated 3150 lamp lumens
/// (ratios 1.06 and 1.83: the data are not consistent), which is printed, not asserted.
#[test]
fn real_relative_photometry_files_not_vendored() {
    let Some(dir) = std::env::var_os("RADIOSITY_LUXPY_DIR") else {
        println!(
            "skipped: RADIOSITY_LUXPY_DIR is not set (luxpy 1.12.5's luxpy/toolboxes/iolidfiles/data; see tests/corpus/ies/SOURCE.md)"
        );
        return;
    };
    let dir = PathBuf::from(dir);
    let main = dir.join("luxpy_test_lid_file.ies");
    if !main.exists() {
        println!("skipped: {} is absent", main.display());
        return;
    }
    for name in [
        "luxpy_test_lid_file.ies",
        "luxpy_test_lid_file2b.ies",
        "luxpy_test_lid_file2t.ies",
    ] {
        let path = dir.join(name);
        let p = Photometry::read(&path).unwrap_or_else(|e| panic!("{e}"));
        let r = raw_table(&std::fs::read_to_string(&path).unwrap());
        assert!(p.lumens_per_lamp > 0.0, "{name}: relative photometry");
        // Multiplier, ballast factor and (before 2002) the ballast-lamp factor.
        let factor = r.header[2] * r.header[10] * r.header[11];
        for (j, &h) in r.horizontal.iter().enumerate() {
            for (i, &v) in r.vertical.iter().enumerate() {
                let want = r.raw[j][i] * factor;
                assert!((p.candela(deg(v), deg(h)) - want).abs() <= 1e-9 * want.max(1.0));
            }
        }
        let lamps = p.lamps as f64 * p.lumens_per_lamp * r.header[2];
        let lor = p.flux() / lamps;
        println!(
            "{name}: flux {:.1} lm of {lamps} lamp lm: light-output ratio {lor:.4}",
            p.flux()
        );
        assert_close(brute_flux_c(&p, 720), p.flux(), 2e-4, "quadrature");
        if name == "luxpy_test_lid_file.ies" {
            let ldt = std::fs::read_to_string(dir.join("luxpy_test_lid_file.ldt")).unwrap();
            let lorl: f64 = ldt.lines().nth(22).unwrap().trim().parse().unwrap();
            println!("  its .ldt states LORL {lorl} %");
            assert!(lor > 0.0 && lor <= 1.0, "{lor}");
            assert_close(100.0 * lor, lorl, 0.005, "LORL of the .ldt");
        }
    }
}
