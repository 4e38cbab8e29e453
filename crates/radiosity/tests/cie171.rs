//! The analytical test cases of CIE 171:2006 that apply to a diffuse (Lambertian) radiosity
//! program, as tests: each scene is built by hand, measured by the report's probes (final
//! gather, `render::meter`) at default settings in photometric units (lux), and every point
//! is held to 1 % of its closed form. `cargo test --release -p radiosity --test cie171 --
//! --nocapture` prints a table per case (point, expected, got, error %).
//!
//! Sources. CIE 171:2006 itself is not public; what could be found of its definitions:
//! - the CIE's abstract (cie.co.at, "Test cases to assess the accuracy of lighting computer
//!   programs"): analytical test cases, each isolating one aspect of light propagation;
//! - I. Ashdown, "CIE 171:2006 Errata" (lightinganalysts.com/cie-1712006-errata): test case
//!   5.7 is "Diffuse reflections with internal obstructions" (its reference values are E / E_v
//!   from the configuration factors between each measurement point, on a horizontal and a
//!   vertical surface, and the unobstructed part of a diffusely reflecting surface S2; the
//!   errata find the report's Table 19 wrong), and test case 5.8 is a square room 4 m x 4 m x
//!   4 m (S_T = 96 m^2) whose surfaces are all uniform, spectrally neutral diffusers, lit by a
//!   source inside (diffuse inter-reflections);
//! - the numbers 5.2 (a point source over a plane, E = I cos(theta) / d^2, as the luminaire
//!   module `scene::luminaire` cites it) and 5.3 (an area source) are this crate's own and
//!   its issue's; they could not be checked against the report.
//!
//! The exact geometries, intensities and measurement points of cases 5.2 to 5.7 were not
//! found, so those tests are "in the spirit of" the case named and use geometry of their own;
//! no CIE table value is reproduced here. Only 5.8 uses the CIE room (4 m cube), and there
//! only what holds exactly in any closed enclosure is asserted.
//!
//! Cases (all other surfaces black unless stated, so that each closed form is the whole
//! answer):
//! - (a) in the spirit of 5.2: an isotropic point source I = 1000 cd 0.5 m above a floor and
//!   before a plane tilted 40 degrees, E = I cos(theta) / d^2 at points from the nadir out to
//!   84 degrees incidence (the floor) and 86 degrees (the tilted plane).
//! - (b) in the spirit of 5.3: a 2 m x 1 m Lambertian rectangle of exitance M = 1000 lm/m^2,
//!   tilted 30 degrees, over a floor and before vertical and tilted meters: E = M F with F the
//!   point-to-polygon configuration factor by Lambert's contour formula,
//!   F = 1/(2 pi) |sum_k gamma_k n . (r_k x r_k+1) / |r_k x r_k+1||, on the part of the
//!   rectangle above the meter's tangent plane (0 behind the source's plane: it emits from
//!   its front only). `tests/measure.rs` already covers the parallel rectangle (Howell B-3),
//!   which here checks the formula itself.
//! - (c) an obstruction of a direct source (the obstruction of 5.7 applied to an emitter; the
//!   numbers of CIE 171's other obstruction cases were not found): the parallel rectangle
//!   with an opaque black plate half-way between it and the floor: E = M (F(source) -
//!   F(hidden part)), the hidden part being the plate projected from the point onto the
//!   source's plane, clipped to the source: fully visible, partly hidden (strip, corner,
//!   most) and fully hidden (E = 0) points.
//! - (c') parallel light and a near obstruction (a directional source as a point source
//!   10 km away): under a plate 0.5 m over the floor E = 0, beside it E_s, and the floor's
//!   mean from the solution E_s (1 - A_shadow / A_floor). This one found a bug, fixed with it
//!   (`solve::first_shot::shadow_t_min`): shadow rays toward a luminaire skipped the first
//!   1e-4 of the way, 1 m at 10 km, so that nothing within 1 m of a point shadowed it.
//! - (d) in the spirit of 5.7: a 4 m x 4 m diffusely reflecting ceiling (rho = 0.6) lit
//!   uniformly (E_s = 1000 lux at 45 degrees, a narrow spot 10 km away, so that the light is
//!   parallel to 3e-4) and seen by meters below, horizontal, vertical and tilted, some behind
//!   a black plate that hides part of it: E = rho E_s F(visible part). The light reaches the
//!   meters only by reflection (their direct part is asserted to be 0).
//! - (e) 5.8's room: the 4 m cube, all six faces rho = 0.5, an isotropic I = 1000 cd in the
//!   centre (Phi = 4 pi I). In any closed enclosure of uniform reflectance all flux is
//!   finally absorbed, Phi = (1 - rho) integral E dA, so the area-mean illuminance is
//!   E_mean = Phi / (S_T (1 - rho)), its direct part Phi / S_T and its indirect part
//!   rho Phi / (S_T (1 - rho)) (the integrating sphere's value; in a sphere it is the
//!   indirect illuminance at every point, in a cube only its mean, so the point values are
//!   printed but not held to it). Asserted: the energy balance (absorbed = emitted within
//!   0.5 %, nothing escapes), each face's mean from the solution, the mean of the probes by
//!   Gauss-Legendre quadrature over the faces (total, direct and indirect), and each probe's
//!   direct part I cos / d^2.
//!
//! References: CIE 171:2006 (above); Howell, "A catalog of radiation heat transfer
//! configuration factors", B-3; Baum, Rushmeier & Winget 1989 (Lambert's polygon formula in
//! radiosity); the integrating-sphere (Sumpner) relation for the closed enclosure.

use glam::DVec3;
use radiosity::export::report::{ProbeReport, Report};
use radiosity::scene::luminaire::{frame, Distribution, Luminaire};
use radiosity::scene::{Material, Polygon, Scene};
use radiosity::settings::{ProbeSpec, Settings};
use std::f64::consts::PI;
use std::time::Instant;

// ---------------------------------------------------------------------------------------
// Closed forms

/// Configuration factor from the point `x` (unit normal `n`) to the convex polygon `poly`:
/// Lambert's contour formula over the part of the polygon above x's tangent plane (clipped
/// first: the formula integrates over the whole polygon, and light from below the tangent
/// plane does not arrive).
fn lambert(x: DVec3, n: DVec3, poly: &[DVec3]) -> f64 {
    let height = |p: DVec3| n.dot(p - x);
    let mut above = Vec::with_capacity(poly.len() + 2);
    for (k, &a) in poly.iter().enumerate() {
        let b = poly[(k + 1) % poly.len()];
        let (ha, hb) = (height(a), height(b));
        if ha >= 0.0 {
            above.push(a);
        }
        if (ha >= 0.0) != (hb >= 0.0) {
            above.push(a + (b - a) * (ha / (ha - hb)));
        }
    }
    if above.len() < 3 {
        return 0.0;
    }
    let sum: f64 = (0..above.len())
        .map(|k| {
            let a = (above[k] - x).normalize();
            let b = (above[(k + 1) % above.len()] - x).normalize();
            let c = a.cross(b);
            if c.length() == 0.0 {
                return 0.0;
            }
            a.dot(b).clamp(-1.0, 1.0).acos() * n.dot(c.normalize())
        })
        .sum();
    sum.abs() / (2.0 * PI)
}

/// Howell B-3: a point under the corner of a parallel a x b rectangle at height c.
fn howell_b3(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * PI)
}

/// The isotropic or spot luminaire's direct illuminance at `p` (normal `n`), inverse-square
/// cosine law: I cos(theta) / d^2, 0 from behind.
fn inverse_square_cosine(i: f64, source: DVec3, p: DVec3, n: DVec3) -> f64 {
    let w = source - p;
    let d = w.length();
    (i * n.dot(w) / d / (d * d)).max(0.0)
}

/// An axis-aligned rectangle in a plane y = const: (x0, x1, z0, z1).
type Rect = (f64, f64, f64, f64);

/// The corners of `r` at height `y`, counter-clockwise seen from below (front facing -y).
fn rect_down(r: Rect, y: f64) -> [DVec3; 4] {
    let (x0, x1, z0, z1) = r;
    [
        DVec3::new(x0, y, z0),
        DVec3::new(x1, y, z0),
        DVec3::new(x1, y, z1),
        DVec3::new(x0, y, z1),
    ]
}

/// The part of `target` (a rectangle at height `y_target`) that the rectangle `plate` at
/// height `y_plate` hides from the point `p` below both: the plate projected from p onto the
/// target's plane, clipped to the target; None when they do not overlap.
fn hidden_part(p: DVec3, plate: Rect, y_plate: f64, target: Rect, y_target: f64) -> Option<Rect> {
    let s = (y_target - p.y) / (y_plate - p.y);
    let (x0, x1) = (p.x + s * (plate.0 - p.x), p.x + s * (plate.1 - p.x));
    let (z0, z1) = (p.z + s * (plate.2 - p.z), p.z + s * (plate.3 - p.z));
    let r = (
        x0.max(target.0),
        x1.min(target.1),
        z0.max(target.2),
        z1.min(target.3),
    );
    (r.0 < r.1 && r.2 < r.3).then_some(r)
}

/// Configuration factor from `p` (normal `n`) to the part of the downward rectangle `target`
/// at `y_target` that the plate at `y_plate` leaves visible: the whole minus the hidden part
/// (both convex, so each is clipped to the tangent plane on its own).
fn visible_factor(
    p: DVec3,
    n: DVec3,
    target: Rect,
    y_target: f64,
    plate: Rect,
    y_plate: f64,
) -> f64 {
    let whole = lambert(p, n, &rect_down(target, y_target));
    let hidden = hidden_part(p, plate, y_plate, target, y_target)
        .map_or(0.0, |h| lambert(p, n, &rect_down(h, y_target)));
    whole - hidden
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on P_n from Chebyshev guesses).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                // P_n(x) and P_n'(x) by the three-term recurrence.
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-15 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Scenes, settings, the table

fn polygon(vertices: &[DVec3], material: usize, group: usize, origin: &str) -> Polygon {
    Polygon {
        vertices: vertices.to_vec(),
        uvs: None,
        material,
        group,
        origin: origin.into(),
    }
}

/// The front normal of a planar polygon listed counter-clockwise seen from its front.
fn front_normal(v: &[DVec3]) -> DVec3 {
    (v[1] - v[0]).cross(v[2] - v[0]).normalize()
}

fn black() -> Material {
    Material::diffuse("black", [0.0; 3])
}

/// A Lambertian emitter of exitance `m` lux: photometric Ke is luminance, M = pi Ke.
fn glowing(m: f64) -> Material {
    Material {
        emission: DVec3::splat(m / PI),
        ..Material::diffuse("emitter", [0.0; 3])
    }
}

fn point_light(name: &str, position: DVec3, candela: f64) -> Luminaire {
    Luminaire {
        name: name.into(),
        origin: format!("cie171: luminaire '{name}'"),
        position,
        world_from_luminaire: frame(DVec3::NEG_Y, 0.0).unwrap(),
        distribution: Distribution::Isotropic,
        scale: candela,
        color: DVec3::ONE,
    }
}

fn scene(name: &str, polygons: Vec<Polygon>, materials: Vec<Material>, groups: &[&str]) -> Scene {
    Scene {
        name: name.into(),
        polygons,
        materials,
        groups: groups.iter().map(|g| g.to_string()).collect(),
        camera: None,
        luminaires: Vec::new(),
    }
}

/// Default settings, photometric (candela and cd/m^2 in, lux out), no image.
fn settings(probes: Vec<ProbeSpec>) -> Settings {
    let mut s = Settings::default();
    s.render.enabled = false;
    s.measure.photometric = true;
    s.probes = probes;
    s
}

fn probe(name: &str, p: DVec3, n: DVec3, surface: Option<bool>) -> ProbeSpec {
    ProbeSpec {
        name: name.into(),
        p: p.to_array(),
        n: n.normalize().to_array(),
        surface,
    }
}

/// Runs `scene` with `probes` (photometric default settings) and returns the report.
fn run(scene: Scene, probes: Vec<ProbeSpec>) -> Report {
    let out = radiosity::run(scene, &settings(probes), &|_| {}).expect("run");
    assert_eq!(out.report.units, "lux");
    out.report
}

/// One line of a case's table.
struct Row {
    point: String,
    want: f64,
    got: f64,
}

/// Prints the table of `rows` and asserts each within `tol` (relative; a zero expectation
/// must be zero to 1e-9 lux), naming every point that is not.
fn check(title: &str, rows: &[Row], tol: f64) {
    eprintln!("\n{title}");
    eprintln!(
        "  {:<44} {:>13} {:>13} {:>9}",
        "point", "expected", "got", "error %"
    );
    let mut bad = Vec::new();
    for r in rows {
        let (err, ok) = if r.want == 0.0 {
            (None, r.got.abs() <= 1e-9)
        } else {
            let e = r.got / r.want - 1.0;
            (Some(e), e.abs() <= tol)
        };
        let err_s = err.map_or("-".to_string(), |e| format!("{:+.3}", 100.0 * e));
        eprintln!(
            "  {:<44} {:>13.6} {:>13.6} {:>9}{}",
            r.point,
            r.want,
            r.got,
            err_s,
            if ok { "" } else { "  <-- FAILS" }
        );
        if !ok {
            bad.push(format!("{}: {} vs {}", r.point, r.got, r.want));
        }
    }
    assert!(bad.is_empty(), "{title}: beyond {tol}: {bad:#?}");
}

fn label(p: &ProbeReport) -> String {
    format!("{} ({:.2}, {:.2}, {:.2})", p.name, p.p[0], p.p[1], p.p[2])
}

// ---------------------------------------------------------------------------------------
// The closed forms checked on their own

#[test]
fn lamberts_formula_matches_howell_b3_and_the_half_space() {
    // A parallel rectangle at height 3 over corners, centre and outside points: Lambert's
    // formula against Howell B-3 summed over the (signed) corner rectangles.
    let (x0, x1, z0, z1, c) = (1.0, 3.0, 1.5, 2.5, 3.0);
    let corners = rect_down((x0, x1, z0, z1), c);
    for (x, z) in [(1.0, 1.5), (2.0, 2.0), (0.3, 0.2), (3.9, 3.95), (2.0, 0.05)] {
        let f = |dx: f64, dz: f64| howell_b3(dx.abs(), dz.abs(), c) * dx.signum() * dz.signum();
        let b3 = f(x1 - x, z1 - z) - f(x0 - x, z1 - z) - f(x1 - x, z0 - z) + f(x0 - x, z0 - z);
        let l = lambert(DVec3::new(x, 0.0, z), DVec3::Y, &corners);
        assert!(
            (l - b3).abs() < 1e-12,
            "({x}, {z}): Lambert {l} vs B-3 {b3}"
        );
    }
    // The clipping: a huge wall x = 1 straddling a horizontal point's tangent plane covers
    // the half of its hemisphere with x > 0, F -> 1/2; without clipping it would be ~0 (the
    // parts above and below cancel).
    let l = 1e5;
    let wall = [
        DVec3::new(1.0, -l, -l),
        DVec3::new(1.0, l, -l),
        DVec3::new(1.0, l, l),
        DVec3::new(1.0, -l, l),
    ];
    let f = lambert(DVec3::ZERO, DVec3::Y, &wall);
    assert!((f - 0.5).abs() < 1e-4, "half space: {f}");
    // A huge parallel ceiling: the whole hemisphere, F -> 1.
    let f = lambert(DVec3::ZERO, DVec3::Y, &rect_down((-l, l, -l, l), 1.0));
    assert!((f - 1.0).abs() < 1e-4, "hemisphere: {f}");
    // Gauss-Legendre integrates x^10 exactly with 6 nodes.
    let gl = gauss_legendre(6);
    let int: f64 = gl.iter().map(|(x, w)| w * x.powi(10)).sum();
    assert!((int - 2.0 / 11.0).abs() < 1e-13, "{int}");
}

// ---------------------------------------------------------------------------------------
// (a) In the spirit of 5.2: a point source over a plane and before a tilted plane

#[test]
fn point_source_follows_the_inverse_square_cosine_law() {
    let t = Instant::now();
    let (i, source) = (1000.0, DVec3::new(0.0, 0.5, 0.0));
    let floor = [
        DVec3::new(-5.0, 0.0, -5.0),
        DVec3::new(-5.0, 0.0, 5.0),
        DVec3::new(5.0, 0.0, 5.0),
        DVec3::new(5.0, 0.0, -5.0),
    ];
    // A plane tilted 40 degrees from horizontal, facing the source from 0.3 m, on the -x
    // side (its shadow falls away from the floor's probes, which are at x >= 0): points far
    // up it see the source at grazing incidence.
    let (s, c) = 40f64.to_radians().sin_cos();
    let n_tilt = DVec3::new(s, c, 0.0);
    let up_slope = DVec3::new(-c, s, 0.0);
    let foot = source - 0.3 * n_tilt;
    let tilted = [
        foot + 0.5 * up_slope - DVec3::Z,
        foot + 4.0 * up_slope - DVec3::Z,
        foot + 4.0 * up_slope + DVec3::Z,
        foot + 0.5 * up_slope + DVec3::Z,
    ];
    assert!(front_normal(&floor).abs_diff_eq(DVec3::Y, 1e-12));
    assert!(front_normal(&tilted).abs_diff_eq(n_tilt, 1e-12));
    let mut sc = scene(
        "cie171-a",
        vec![
            polygon(&floor, 0, 0, "floor"),
            polygon(&tilted, 0, 1, "tilted"),
        ],
        vec![black()],
        &["floor", "tilted"],
    );
    sc.luminaires = vec![point_light("isotropic", source, i)];
    let mut probes = Vec::new();
    // Floor: the nadir out to 84 degrees incidence (r = 4.9 m at h = 0.5 m), and off-axis.
    for (k, (x, z)) in [
        (0.0, 0.0),
        (0.25, 0.0),
        (0.5, 0.0),
        (1.0, 0.0),
        (2.0, 0.0),
        (3.5, 0.0),
        (4.9, 0.0),
        (2.0, 3.0),
        (3.5, -3.5),
    ]
    .into_iter()
    .enumerate()
    {
        probes.push(probe(
            &format!("floor{k}"),
            DVec3::new(x, 0.0, z),
            DVec3::Y,
            Some(true),
        ));
    }
    // The tilted plane: 0.6 m to 3.9 m up the slope (incidence 60 to 86 degrees), and across.
    for (k, (u, v)) in [(0.6, 0.0), (1.0, 0.5), (2.0, -0.8), (3.0, 0.0), (3.9, 0.9)]
        .into_iter()
        .enumerate()
    {
        probes.push(probe(
            &format!("tilted{k}"),
            foot + u * up_slope + v * DVec3::Z,
            n_tilt,
            Some(true),
        ));
    }
    let report = run(sc, probes);
    let mut rows = Vec::new();
    for p in &report.probes {
        let (x, n) = (DVec3::from(p.p), DVec3::from(p.n));
        let want = inverse_square_cosine(i, source, x, n);
        let cos = n.dot((source - x).normalize());
        rows.push(Row {
            point: format!("{} [{:.1} deg]", label(p), cos.acos().to_degrees()),
            want,
            got: p.irradiance_y,
        });
        // All of it is direct: nothing reflects.
        assert!(p.surface && p.indirect == [0.0; 3], "{p:?}");
    }
    check(
        "(a) point source (CIE 171 5.2 in spirit): E = I cos / d^2, lux",
        &rows,
        0.01,
    );
    // The direct light of a point source is exact (one shadow ray), not only within 1 %.
    for r in &rows {
        assert!((r.got / r.want - 1.0).abs() < 1e-9, "{}", r.point);
    }
    eprintln!("  ({:.2} s)", t.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------
// (b) In the spirit of 5.3: a tilted rectangular Lambertian source

#[test]
fn a_tilted_area_source_matches_lamberts_formula() {
    let t = Instant::now();
    let m = 1000.0;
    // 2 m x 1 m, centre 2.5 m up, its long axis tilted 30 degrees (rising toward +x), facing
    // down and toward +x.
    let (s, c) = 30f64.to_radians().sin_cos();
    let (centre, e1, e2) = (DVec3::new(0.0, 2.5, 0.0), DVec3::new(c, s, 0.0), DVec3::Z);
    let source = [
        centre - e1 - 0.5 * e2,
        centre + e1 - 0.5 * e2,
        centre + e1 + 0.5 * e2,
        centre - e1 + 0.5 * e2,
    ];
    let n_source = front_normal(&source);
    assert!(n_source.abs_diff_eq(DVec3::new(s, -c, 0.0), 1e-12));
    let floor = [
        DVec3::new(-4.0, 0.0, -4.0),
        DVec3::new(-4.0, 0.0, 4.0),
        DVec3::new(4.0, 0.0, 4.0),
        DVec3::new(4.0, 0.0, -4.0),
    ];
    let sc = scene(
        "cie171-b",
        vec![
            polygon(&floor, 0, 0, "floor"),
            polygon(&source, 1, 1, "source"),
        ],
        vec![black(), glowing(m)],
        &["floor", "source"],
    );
    let floor_points = [
        (0.0, 0.0),
        (1.5, 0.8),
        (3.0, 2.0),
        (-2.0, -1.0),
        // Nearly in the source's plane: seen almost edge-on.
        (-3.8, 0.3),
    ];
    let mut probes: Vec<ProbeSpec> = floor_points
        .iter()
        .enumerate()
        .map(|(k, &(x, z))| {
            probe(
                &format!("floor{k}"),
                DVec3::new(x, 0.0, z),
                DVec3::Y,
                Some(true),
            )
        })
        .collect();
    // Free-standing meters: vertical ones facing the source (one with the source straddling
    // its tangent plane, so that only part of it counts), a tilted one, and one behind the
    // source's plane (a one-sided emitter gives it nothing).
    for (name, p, n) in [
        ("vertical", DVec3::new(2.0, 1.0, 0.0), DVec3::NEG_X),
        (
            "vertical, straddled",
            DVec3::new(0.3, 1.2, 0.0),
            DVec3::NEG_X,
        ),
        ("vertical, across", DVec3::new(0.5, 1.0, -1.5), DVec3::Z),
        (
            "tilted",
            DVec3::new(1.0, 0.7, 0.6),
            DVec3::new(-0.4, 1.0, 0.3),
        ),
        ("behind", DVec3::new(-2.0, 3.5, 0.0), DVec3::X),
    ] {
        probes.push(probe(name, p, n, Some(false)));
    }
    let report = run(sc, probes);
    let rows: Vec<Row> = report
        .probes
        .iter()
        .map(|p| {
            let (x, n) = (DVec3::from(p.p), DVec3::from(p.n));
            let in_front = n_source.dot(x - centre) > 0.0;
            Row {
                point: label(p),
                want: if in_front {
                    m * lambert(x, n, &source)
                } else {
                    0.0
                },
                got: p.irradiance_y,
            }
        })
        .collect();
    // The behind point's zero is the one-sided source's, not the tangent-plane clipping's.
    assert!(lambert(DVec3::new(-2.0, 3.5, 0.0), DVec3::X, &source) > 0.05);
    check(
        "(b) tilted area source (CIE 171 5.3 in spirit): E = M F (Lambert), lux",
        &rows,
        0.01,
    );
    eprintln!("  ({:.2} s)", t.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------
// (c) An obstruction between an area source and the receiver

#[test]
fn an_obstructed_area_source_gives_its_visible_part() {
    let t = Instant::now();
    let m = 1000.0;
    // The parallel 2 m x 1 m source 3 m up, and a black plate 1.5 m up: from a floor point
    // it hides the plate's shadow scaled by 3 / 1.5 = 2 about the point.
    let (src, y_src) = ((1.0, 3.0, 1.5, 2.5), 3.0);
    let (plate, y_plate) = ((1.8, 3.5, 2.2, 4.0), 1.5);
    let floor = [
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.0, 0.0, 4.0),
        DVec3::new(4.0, 0.0, 4.0),
        DVec3::new(4.0, 0.0, 0.0),
    ];
    let sc = scene(
        "cie171-c",
        vec![
            polygon(&floor, 0, 0, "floor"),
            polygon(&rect_down(src, y_src), 1, 1, "source"),
            polygon(&rect_down(plate, y_plate), 0, 2, "plate"),
        ],
        vec![black(), glowing(m)],
        &["floor", "source", "plate"],
    );
    let points = [
        ("visible", 0.5, 2.0),
        ("visible beside", 2.5, 1.0),
        ("corner hidden", 1.2, 2.3),
        ("strip hidden", 3.5, 2.0),
        ("corner hidden, large", 2.0, 2.5),
        ("most hidden", 2.0, 3.5),
        ("all hidden", 3.0, 3.0),
    ];
    let probes = points
        .iter()
        .map(|&(name, x, z)| probe(name, DVec3::new(x, 0.0, z), DVec3::Y, Some(true)))
        .collect();
    let report = run(sc, probes);
    let rows: Vec<Row> = report
        .probes
        .iter()
        .map(|p| {
            let x = DVec3::from(p.p);
            Row {
                point: label(p),
                want: m * visible_factor(x, DVec3::Y, src, y_src, plate, y_plate),
                got: p.irradiance_y,
            }
        })
        .collect();
    // The cases are what their names say (the closed form's premises).
    let full =
        |x: f64, z: f64| m * lambert(DVec3::new(x, 0.0, z), DVec3::Y, &rect_down(src, y_src));
    for (r, &(name, x, z)) in rows.iter().zip(&points) {
        let share = r.want / full(x, z);
        match name {
            "visible" | "visible beside" => assert_eq!(share, 1.0, "{name}"),
            "all hidden" => assert_eq!(r.want, 0.0, "{name}"),
            // Partly hidden: by more than the tolerance, so that ignoring the plate fails.
            _ => assert!(share > 0.05 && share < 0.95, "{name}: {share}"),
        }
    }
    check(
        "(c) obstructed area source: E = M (F(source) - F(hidden part)), lux",
        &rows,
        0.01,
    );
    eprintln!("  ({:.2} s)", t.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------
// (c') Parallel light and a near obstruction

#[test]
fn parallel_light_casts_the_shadow_of_a_near_occluder() {
    let t = Instant::now();
    // A point source 10 km straight above (parallel light to 2e-8 over the floor) giving
    // E_s = 1000 lux, and a black 1 m x 1 m plate 0.5 m over a grey 4 m x 4 m floor (grey so
    // that the solver resolves its light: it splits elements where the reflected power
    // varies; nothing but the black plate sees the floor, so its light is all direct): under
    // the plate E = 0, beside it E_s. The floor's mean from the solution (the first shot) is
    // E_s (1 - A_shadow / A_floor), the shadow being the plate scaled by D / (D - 0.5) from
    // the source. (Shadow rays toward a luminaire used to start 1e-4 of the way out, here
    // 1 m: the plate cast no shadow, measured E_s under it and the floor's mean +6.67 %.)
    let (e_s, d, h) = (1000.0, 1e4, 0.5);
    let plate = (-0.5, 0.5, -0.5, 0.5);
    let floor = [
        DVec3::new(-2.0, 0.0, -2.0),
        DVec3::new(-2.0, 0.0, 2.0),
        DVec3::new(2.0, 0.0, 2.0),
        DVec3::new(2.0, 0.0, -2.0),
    ];
    let mut sc = scene(
        "cie171-parallel",
        vec![
            polygon(&floor, 1, 0, "floor"),
            polygon(&rect_down(plate, h), 0, 1, "plate"),
        ],
        vec![black(), Material::diffuse("grey", [0.5; 3])],
        &["floor", "plate"],
    );
    let source = DVec3::new(0.0, d, 0.0);
    sc.luminaires = vec![point_light("far above", source, e_s * d * d)];
    let points = [
        ("under the plate", 0.0, 0.0),
        ("under its edge", 0.45, -0.3),
        ("beside it", 0.7, 0.0),
        ("far off", 1.8, 1.8),
    ];
    let probes = points
        .iter()
        .map(|&(name, x, z)| probe(name, DVec3::new(x, 0.0, z), DVec3::Y, Some(true)))
        .collect();
    let report = run(sc, probes);
    let mut rows: Vec<Row> = report
        .probes
        .iter()
        .zip(&points)
        .map(|(p, &(name, ..))| Row {
            point: label(p),
            want: if name.starts_with("under") {
                0.0
            } else {
                inverse_square_cosine(e_s * d * d, source, DVec3::from(p.p), DVec3::Y)
            },
            got: p.irradiance_y,
        })
        .collect();
    let s = d / (d - h);
    let shadow = (s * (plate.1 - plate.0)) * (s * (plate.3 - plate.2));
    let floor_mean = report.groups.iter().find(|g| g.name == "floor").unwrap();
    rows.push(Row {
        point: "floor mean (solution)".into(),
        // Over the floor the light varies by 2e-8: E_s everywhere outside the shadow.
        want: e_s * (1.0 - shadow / 16.0),
        got: floor_mean.irradiance[1],
    });
    check(
        "(c') parallel light (10 km away) and a plate 0.5 m over the floor, lux",
        &rows,
        0.01,
    );
    eprintln!("  ({:.2} s)", t.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------
// (d) In the spirit of 5.7: light reflected by a uniformly lit diffuse surface, obstructed

#[test]
fn a_uniformly_lit_diffuse_reflector_gives_its_exitance_times_f() {
    let t = Instant::now();
    let (rho, e_s) = (0.6, 1000.0);
    let (ceiling, y_ceiling) = ((0.0, 4.0, 0.0, 4.0), 3.0);
    // A black plate under part of it; the light comes at 45 degrees from -x, so the plate's
    // shadow (shifted by 1.5 m toward +x) falls beyond the ceiling's edge: the ceiling is
    // lit uniformly, and the plate only hides part of it from some meters.
    let (plate, y_plate) = ((2.6, 3.6, 1.0, 3.0), 1.5);
    assert!(plate.0 + (y_ceiling - y_plate) >= ceiling.1);
    // A narrow spot 10 km away: across the ceiling its distance varies by +-1.4 m, so the
    // illuminance by +-3e-4 (linearly, mostly averaging out): parallel light.
    let to_light = DVec3::new(-1.0, -1.0, 0.0).normalize();
    let (centre, distance) = (DVec3::new(2.0, y_ceiling, 2.0), 1e4);
    let position = centre + distance * to_light;
    let cos_i = to_light.dot(DVec3::NEG_Y);
    let candela = e_s * distance * distance / cos_i;
    let mut sc = scene(
        "cie171-d",
        vec![
            polygon(&rect_down(ceiling, y_ceiling), 1, 0, "ceiling"),
            polygon(&rect_down(plate, y_plate), 0, 1, "plate"),
        ],
        vec![black(), Material::diffuse("grey", [rho; 3])],
        &["ceiling", "plate"],
    );
    sc.luminaires = vec![Luminaire {
        name: "distant spot".into(),
        origin: "cie171: luminaire 'distant spot'".into(),
        position,
        world_from_luminaire: frame(-to_light, 0.0).unwrap(),
        distribution: Distribution::Spot {
            inner_deg: 0.5,
            outer_deg: 1.0,
        },
        scale: candela,
        color: DVec3::ONE,
    }];
    // Free-standing meters (there is no floor: nothing but the ceiling reflects).
    let meters = [
        ("up, clear", DVec3::new(1.0, 0.0, 2.0), DVec3::Y),
        ("up, clear, corner", DVec3::new(0.5, 0.0, 0.5), DVec3::Y),
        ("up, strip hidden", DVec3::new(2.0, 0.0, 2.0), DVec3::Y),
        ("up, half hidden", DVec3::new(3.1, 0.0, 2.0), DVec3::Y),
        ("up, corner hidden", DVec3::new(3.1, 0.0, 0.5), DVec3::Y),
        ("vertical", DVec3::new(0.5, 1.0, 2.0), DVec3::X),
        (
            "tilted, clear",
            DVec3::new(1.0, 0.5, 1.0),
            DVec3::new(0.3, 1.0, -0.4),
        ),
        (
            "tilted, hidden",
            DVec3::new(3.3, 0.3, 2.0),
            DVec3::new(-0.5, 1.0, 0.2),
        ),
    ];
    let probes = meters
        .iter()
        .map(|&(name, p, n)| probe(name, p, n, Some(false)))
        .collect();
    let report = run(sc, probes);
    let rows: Vec<Row> = report
        .probes
        .iter()
        .map(|p| {
            let (x, n) = (DVec3::from(p.p), DVec3::from(p.n));
            // The light is behind every meter: all they get is reflected.
            assert!(n.dot(position - x) < 0.0 && p.direct == [0.0; 3], "{p:?}");
            Row {
                point: label(p),
                want: rho * e_s * visible_factor(x, n, ceiling, y_ceiling, plate, y_plate),
                got: p.irradiance_y,
            }
        })
        .collect();
    // Hidden means hidden: the plate takes more than 5 % from those meters.
    for (r, &(name, x, n)) in rows.iter().zip(&meters) {
        let whole = rho * e_s * lambert(x, n.normalize(), &rect_down(ceiling, y_ceiling));
        assert_eq!(name.contains("hidden"), r.want < 0.95 * whole, "{name}");
    }
    check(
        "(d) diffuse reflector, E_s = 1000 lux, rho = 0.6 (CIE 171 5.7 in spirit): E = rho E_s F(visible), lux",
        &rows,
        0.01,
    );
    eprintln!("  ({:.2} s)", t.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------
// (e) 5.8's room: interreflection in a closed cube lit by a point source

#[test]
fn interreflection_in_the_cie_cube_conserves_flux() {
    let t = Instant::now();
    let (side, rho, i) = (4.0, 0.5, 1000.0);
    let centre = DVec3::splat(side / 2.0);
    let phi = 4.0 * PI * i;
    let area = 6.0 * side * side; // S_T = 96 m^2
    let e_direct = phi / area;
    let e_mean = phi / (area * (1.0 - rho));
    // Were the luminaire's light not reflected (its first shot lost from the solver's source
    // term E + rho H_lum), the faces' means from the solution would be e_direct = 130.9 lux
    // instead of 261.8, off by the factor 1 - rho (-50 %), the energy balance would miss
    // rho Phi, and the probes (whose gather shades its hits with the luminaire's light
    // itself, so that they see one reflection) about 130.9 + 65.4 = 196.3 (-25 %).

    // Faces: (origin corner, edge u, edge v), u x v pointing into the cube.
    let s = side;
    let faces: [(&str, DVec3, DVec3, DVec3); 6] = [
        (
            "floor",
            DVec3::ZERO,
            DVec3::new(0.0, 0.0, s),
            DVec3::new(s, 0.0, 0.0),
        ),
        (
            "ceiling",
            DVec3::new(0.0, s, 0.0),
            DVec3::new(s, 0.0, 0.0),
            DVec3::new(0.0, 0.0, s),
        ),
        (
            "wall x0",
            DVec3::ZERO,
            DVec3::new(0.0, s, 0.0),
            DVec3::new(0.0, 0.0, s),
        ),
        (
            "wall x1",
            DVec3::new(s, 0.0, 0.0),
            DVec3::new(0.0, 0.0, s),
            DVec3::new(0.0, s, 0.0),
        ),
        (
            "wall z0",
            DVec3::ZERO,
            DVec3::new(s, 0.0, 0.0),
            DVec3::new(0.0, s, 0.0),
        ),
        (
            "wall z1",
            DVec3::new(0.0, 0.0, s),
            DVec3::new(0.0, s, 0.0),
            DVec3::new(s, 0.0, 0.0),
        ),
    ];
    let mut polygons = Vec::new();
    for (k, &(name, o, u, v)) in faces.iter().enumerate() {
        let quad = [o, o + u, o + u + v, o + v];
        assert!(
            front_normal(&quad).dot(centre - o) > 0.0,
            "{name} faces inward"
        );
        polygons.push(polygon(&quad, 0, k, name));
    }
    let names: Vec<&str> = faces.iter().map(|f| f.0).collect();
    let mut sc = scene(
        "cie171-e",
        polygons,
        vec![Material::diffuse("white", [rho; 3])],
        &names,
    );
    sc.luminaires = vec![point_light("centre", centre, i)];
    // Probes at 6 x 6 Gauss-Legendre nodes on every face: their weighted mean is the
    // area mean (the direct part, smooth on each face, to ~1e-6).
    let gl = gauss_legendre(6);
    let (mut probes, mut weights) = (Vec::new(), Vec::new());
    for &(name, o, u, v) in &faces {
        let n = u.cross(v).normalize();
        for (a, wa) in &gl {
            for (b, wb) in &gl {
                let p = o + u * (0.5 + 0.5 * a) + v * (0.5 + 0.5 * b);
                probes.push(probe(
                    &format!("{name} {:.2} {:.2}", a, b),
                    p,
                    n,
                    Some(true),
                ));
                weights.push(wa * wb / 4.0 / 6.0);
            }
        }
    }
    let report = run(sc, probes);

    // Energy: closed, so all emitted flux is absorbed and none escapes.
    let en = &report.energy;
    eprintln!(
        "\n(e) CIE 171 5.8 room, 4 m cube, rho = {rho}, I = {i} cd: emitted {:.3} lm, absorbed {:.3} lm ({:+.4} %), escaped {:.3e} lm",
        en.emitted_w[1],
        en.absorbed_w[1],
        100.0 * (en.absorbed_w[1] / en.emitted_w[1] - 1.0),
        en.escaped_w[1]
    );
    assert!((en.emitted_w[1] / phi - 1.0).abs() < 1e-12, "{en:?}");
    assert!(
        (en.absorbed_w[1] / en.emitted_w[1] - 1.0).abs() < 0.005,
        "{en:?}"
    );
    assert!(en.escaped_w[1] < 1e-4 * phi, "{en:?}");

    // Each face's area mean from the solution (by symmetry each is the room's).
    let mut rows: Vec<Row> = report
        .groups
        .iter()
        .map(|g| Row {
            point: format!("{} mean (solution)", g.name),
            want: e_mean,
            got: g.irradiance[1],
        })
        .collect();
    // The probes: each one's direct part is the inverse-square cosine law, exactly.
    let mut direct_bad = Vec::new();
    let (mut total, mut direct, mut indirect) = (0.0, 0.0, 0.0);
    for (p, w) in report.probes.iter().zip(&weights) {
        let want = inverse_square_cosine(i, centre, DVec3::from(p.p), DVec3::from(p.n));
        if (p.direct[1] / want - 1.0).abs() > 1e-9 {
            direct_bad.push(format!("{}: {} vs {want}", p.name, p.direct[1]));
        }
        total += w * p.irradiance_y;
        direct += w * p.direct[1];
        indirect += w * p.indirect[1];
    }
    assert!(direct_bad.is_empty(), "direct parts: {direct_bad:#?}");
    rows.push(Row {
        point: "mean of the probes (Gauss), total".into(),
        want: e_mean,
        got: total,
    });
    rows.push(Row {
        point: "mean of the probes, direct".into(),
        want: e_direct,
        got: direct,
    });
    rows.push(Row {
        point: "mean of the probes, indirect".into(),
        want: e_mean - e_direct,
        got: indirect,
    });
    check(
        "(e) CIE 171 5.8 room: E_mean = Phi / (S_T (1 - rho)), lux",
        &rows,
        0.01,
    );
    // The point values of the indirect part, against the integrating sphere's (for
    // information: in a cube the indirect light is not uniform).
    eprintln!(
        "  indirect at points vs the sphere's rho Phi / (S_T (1 - rho)) = {:.3} lux:",
        e_mean - e_direct
    );
    for p in report
        .probes
        .iter()
        .filter(|p| p.name.starts_with("floor"))
        .step_by(7)
    {
        eprintln!(
            "    {:<40} {:>9.3} ({:+.2} %)",
            label(p),
            p.indirect[1],
            100.0 * (p.indirect[1] / (e_mean - e_direct) - 1.0)
        );
    }
    eprintln!("  ({:.2} s)", t.elapsed().as_secs_f64());
}
