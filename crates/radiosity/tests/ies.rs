//! IES LM-63 photometric files (`tests/corpus/ies/`, see its README): each corpus file parses
//! to the table it holds (counts, values with the multipliers applied, symmetry, the flux of
//! the distribution it samples), and broken variants of them are refused with an
//! `Error::Input` at the line at fault, never a panic.

use radiosity::scene::ies::{PhotometricType, Photometry};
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

const FILES: [&str; 5] = [
    "downlight-2002.ies",
    "globe-1991.ies",
    "wallwasher-tilt-1995.ies",
    "uplight-commas-2019.ies",
    "panel-1986.ies",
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
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 5 2 2 0.15 0.15 0.08"),
        12,
        "type B",
    );
    refused_at(
        &edit(&good, header, "1 -1 2.0 19 5 3 2 0.15 0.15 0.08"),
        12,
        "type A",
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
