//! Form factors against closed forms from Howell's catalog ("A Catalog of Radiation Heat
//! Transfer Configuration Factors", cases B-3, C-11, C-14, C-41), for both methods at their
//! default settings (hemicube resolution 256, ray casting 2x2 points per patch), on meshes of
//! about 8 x 8 patches per surface. Stated tolerances: ray casting 1 %, hemicube 2 %.
//! Also reciprocity between the two surfaces of each configuration.

mod common;
use common::*;
use glam::DVec3;
use radiosity::formfactor::Method;
use radiosity::mesh::Subdivision;
use std::f64::consts::PI;

const RAY_TOL: f64 = 0.01;
const HEMI_TOL: f64 = 0.02;

/// C-14: from a w x l rectangle to an h x l rectangle perpendicular to it along the common
/// edge of length l.
fn perpendicular_rectangles(w: f64, h: f64, l: f64) -> f64 {
    let (w, h) = (w / l, h / l);
    let (w2, h2) = (w * w, h * h);
    let s = (h2 + w2).sqrt();
    let log = ((1.0 + w2) * (1.0 + h2) / (1.0 + w2 + h2)).ln()
        + w2 * (w2 * (1.0 + w2 + h2) / ((1.0 + w2) * (w2 + h2))).ln()
        + h2 * (h2 * (1.0 + h2 + w2) / ((1.0 + h2) * (h2 + w2))).ln();
    (w * (1.0 / w).atan() + h * (1.0 / h).atan() - s * (1.0 / s).atan() + 0.25 * log) / (PI * w)
}

/// C-41: coaxial parallel disks of radii r1 (from) and r2 (to) at distance d.
fn coaxial_disks(r1: f64, r2: f64, d: f64) -> f64 {
    let (a, b) = (r1 / d, r2 / d);
    let x = 1.0 + (1.0 + b * b) / (a * a);
    0.5 * (x - (x * x - 4.0 * (b / a).powi(2)).sqrt())
}

fn check(name: &str, got: f64, want: f64, tol: f64) {
    let err = (got - want).abs() / want;
    eprintln!(
        "{name}: got {got:.5}, closed form {want:.5}, error {:.3} %",
        100.0 * err
    );
    assert!(
        err <= tol,
        "{name}: {got} vs {want}: relative error {err} above {tol}"
    );
}

fn both(name: &str, scene: radiosity::scene::Scene, h: f64, want_ab: f64, want_ba: f64) {
    let p = prepare(scene, Subdivision::PatchSize(h));
    for (method, tol) in [(Method::RAYCAST, RAY_TOL), (Method::HEMICUBE, HEMI_TOL)] {
        let ab = p.surface_ff(method, 0, 1);
        let ba = p.surface_ff(method, 1, 0);
        check(&format!("{name} {method:?} F12"), ab, want_ab, tol);
        check(&format!("{name} {method:?} F21"), ba, want_ba, tol);
        let area: Vec<f64> = (0..2u32)
            .map(|g| {
                p.mesh
                    .patches
                    .iter()
                    .filter(|q| q.group == g)
                    .map(|q| q.area)
                    .sum()
            })
            .collect();
        let (l, r) = (area[0] * ab, area[1] * ba);
        eprintln!("{name} {method:?} reciprocity: A1 F12 = {l:.6}, A2 F21 = {r:.6}");
        assert!((l - r).abs() <= tol * l, "reciprocity {l} vs {r}");
    }
}

#[test]
fn parallel_directly_opposed_rectangles() {
    for &(a, b, c) in &[(1.0, 1.0, 1.0), (2.0, 1.0, 0.5)] {
        // Bottom faces up, top faces down.
        let bottom = rect(DVec3::ZERO, DVec3::X * a, DVec3::Y * b);
        let top = rect(DVec3::new(0.0, 0.0, c), DVec3::Y * b, DVec3::X * a);
        let want = parallel_rectangles(a, b, c);
        both(
            &format!("C-11 {a}x{b} at {c}"),
            scene_of(vec![bottom, top], 0.5, 0.0),
            a.max(b) / 8.0,
            want,
            want,
        );
    }
}

#[test]
fn perpendicular_rectangles_sharing_an_edge() {
    let (w, h, l) = (1.0, 0.5, 1.0);
    // Surface 1: the floor, w along x, l along y, normal +z. Surface 2: the wall at x = 0,
    // h along z, normal +x.
    let floor = rect(DVec3::ZERO, DVec3::X * w, DVec3::Y * l);
    let wall = rect(DVec3::ZERO, DVec3::Y * l, DVec3::Z * h);
    let f12 = perpendicular_rectangles(w, h, l);
    let f21 = f12 * w / h;
    both(
        "C-14 1x1 / 0.5x1",
        scene_of(vec![floor, wall], 0.5, 0.0),
        1.0 / 8.0,
        f12,
        f21,
    );
}

#[test]
fn coaxial_parallel_disks() {
    let (r1, r2, d) = (0.5, 0.3, 0.4);
    // 48-gons of the disks' areas: the polygon-vs-disk difference is far below the tolerance.
    let bottom = disk(DVec3::ZERO, DVec3::X, DVec3::Y, r1, 48);
    let top = disk(DVec3::new(0.0, 0.0, d), DVec3::Y, DVec3::X, r2, 48);
    let groups = [vec![0; bottom.len()], vec![1; top.len()]].concat();
    let f12 = coaxial_disks(r1, r2, d);
    let f21 = f12 * (r1 * r1) / (r2 * r2);
    both(
        "C-41 disks",
        scene_grouped([bottom, top].concat(), groups, 0.5, 0.0),
        0.2,
        f12,
        f21,
    );
}

#[test]
fn differential_element_to_parallel_rectangle() {
    // A tiny square patch (1e-3) under the corner of a 1 x 0.6 rectangle at height 0.5.
    let (a, b, c) = (1.0, 0.6, 0.5);
    let e = 1e-3;
    let element = rect(
        DVec3::new(-e / 2.0, -e / 2.0, 0.0),
        DVec3::X * e,
        DVec3::Y * e,
    );
    let target = rect(DVec3::new(0.0, 0.0, c), DVec3::Y * b, DVec3::X * a);
    let p = prepare(
        scene_of(vec![element, target], 0.5, 0.0),
        Subdivision::PatchSize(0.1),
    );
    let want = element_to_rectangle(a, b, c);
    check(
        "B-3 raycast",
        p.surface_ff(Method::RAYCAST, 0, 1),
        want,
        RAY_TOL,
    );
    check(
        "B-3 hemicube",
        p.surface_ff(Method::HEMICUBE, 0, 1),
        want,
        HEMI_TOL,
    );
}

#[test]
fn hemicube_error_shrinks_with_resolution() {
    let bottom = rect(DVec3::ZERO, DVec3::X, DVec3::Y);
    let top = rect(DVec3::new(0.0, 0.0, 1.0), DVec3::Y, DVec3::X);
    let p = prepare(
        scene_of(vec![bottom, top], 0.5, 0.0),
        Subdivision::PatchSize(0.25),
    );
    let want = parallel_rectangles(1.0, 1.0, 1.0);
    let errs: Vec<f64> = [16u32, 64, 256]
        .iter()
        .map(|&r| {
            (p.surface_ff(
                radiosity::formfactor::Method::Hemicube {
                    resolution: r,
                    points: 1,
                },
                0,
                1,
            ) - want)
                .abs()
                / want
        })
        .collect();
    eprintln!("hemicube errors at 16, 64, 256: {errs:?}");
    assert!(errs[2] < errs[0], "{errs:?}");
}

#[test]
fn two_sided_back_faces_receive_light() {
    // An emitter (1 x 1, facing +z) at z = 0 and a panel at z = 1 facing +z, so that its back
    // side faces the emitter. One-sided: the back is black and no probe finds a front there.
    // Two-sided: the back is a patch of its own and its irradiance at the centre is
    // pi Ke F, with F = 4 x B-3(0.5, 0.5, 1) for the centred parallel square.
    use radiosity::scene::{Material, Scene};
    use radiosity::settings::{ProbeSpec, Settings};
    let mk = polygon;
    let scene = Scene {
        luminaires: Vec::new(),
        name: "panel".into(),
        polygons: vec![
            mk(rect(DVec3::new(-0.5, -0.5, 0.0), DVec3::X, DVec3::Y), 0, 0),
            mk(rect(DVec3::new(-0.5, -0.5, 1.0), DVec3::X, DVec3::Y), 1, 1),
        ],
        materials: vec![
            Material {
                name: "lamp".into(),
                rho: DVec3::ZERO,
                emission: DVec3::ONE,
                texture: None,
            },
            Material {
                name: "panel".into(),
                rho: DVec3::splat(0.5),
                emission: DVec3::ZERO,
                texture: None,
            },
        ],
        groups: vec!["lamp".into(), "panel".into()],
        camera: None,
    };
    let probe = ProbeSpec {
        name: "panel back".into(),
        p: [0.0, 0.0, 1.0],
        n: [0.0, 0.0, -1.0],
        surface: Some(true),
    };
    let settings = |two_sided| {
        let mut s = Settings {
            solver: radiosity::solve::Solver::GAUSS_SEIDEL,
            probes: vec![probe.clone()],
            ..Settings::default()
        };
        s.mesh.patch_size = Some(0.1);
        s.mesh.two_sided = two_sided;
        s.render.enabled = false;
        s
    };
    assert!(
        radiosity::pipeline::run(scene.clone(), &settings(false), &|_| {}).is_err(),
        "one-sided: no front face there"
    );
    let o = radiosity::pipeline::run(scene, &settings(true), &|_| {}).unwrap();
    let e = o.report.probes[0].irradiance[0];
    let want = PI * 4.0 * element_to_rectangle(0.5, 0.5, 1.0);
    check("two-sided back irradiance", e, want, 0.01);
}

/// Probes exactly on a face's outer edges and corners are on the surface, on every side alike
/// (they used to be accepted on the x = +1 and z = +1 edges and refused on -1, by rounding).
#[test]
fn probes_on_every_edge_and_corner_of_a_face_are_accepted() {
    let floor = rect(
        DVec3::new(-1.0, 0.0, -1.0),
        DVec3::new(0.0, 0.0, 2.0),
        DVec3::new(2.0, 0.0, 0.0),
    );
    // A glowing floor alone: B = pi Ke everywhere on it.
    let scene = scene_of(vec![floor], 0.5, 1.0);
    let mut probes = Vec::new();
    for x in [-1.0, 0.0, 1.0] {
        for z in [-1.0, 0.0, 1.0] {
            probes.push(radiosity::ProbeSpec {
                name: format!("{x} {z}"),
                p: [x, 0.0, z],
                n: [0.0, 1.0, 0.0],
                surface: Some(true),
            });
        }
    }
    let mut settings = radiosity::Settings {
        solver: radiosity::Solver::GAUSS_SEIDEL,
        probes,
        ..Default::default()
    };
    settings.mesh.patch_size = Some(0.5);
    settings.render.enabled = false;
    let o = radiosity::run(scene, &settings, &|_| {}).unwrap();
    assert_eq!(o.report.probes.len(), 9);
    for p in &o.report.probes {
        assert!(
            (p.radiosity.unwrap()[0] - PI).abs() < 1e-6,
            "{}: {:?}",
            p.name,
            p.radiosity
        );
    }
}

/// A closed object with one face wound the other way gets one warning naming the object and
/// how many faces disagree; a consistently wound one gets none.
#[test]
fn inconsistently_wound_faces_are_named() {
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    let o = DVec3::ZERO;
    // Outward-facing unit cube (front normal u x v).
    let cube = vec![
        rect(o, y, x),
        rect(o + z, x, y),
        rect(o, x, z),
        rect(o + y, z, x),
        rect(o, z, y),
        rect(o + x, y, z),
    ];
    let warnings = |polys: Vec<Vec<DVec3>>| {
        // One object: winding is compared among the faces of an object.
        let n = polys.len();
        let (_, w) = scene_grouped(polys, vec![0; n], 0.5, 1.0)
            .validate()
            .unwrap();
        w.into_iter()
            .map(|w| w.0)
            .filter(|w| w.contains("wound"))
            .collect::<Vec<_>>()
    };
    assert!(
        warnings(cube.clone()).is_empty(),
        "{:?}",
        warnings(cube.clone())
    );
    let mut flipped = cube.clone();
    flipped[3].reverse();
    let w = warnings(flipped.clone());
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("1 of its 6 faces"), "{w:?}");
    // `mesh.orient_faces` flips it back: the same faces as the consistent cube, one warning
    // saying so instead.
    let mut settings = radiosity::Settings {
        solver: radiosity::Solver::GAUSS_SEIDEL,
        ..Default::default()
    };
    settings.mesh.orient_faces = true;
    settings.mesh.patches = Some(24);
    settings.render.enabled = false;
    let o = radiosity::run(
        scene_grouped(flipped, vec![0; 6], 0.5, 1.0),
        &settings,
        &|_| {},
    )
    .unwrap();
    let normal = |v: &[DVec3]| radiosity::geom::polygon_area_vector(v).normalize();
    for (p, want) in o.scene.polygons.iter().zip(&cube) {
        assert!(normal(&p.vertices).dot(normal(want)) > 0.999);
    }
    assert!(!o
        .warnings
        .iter()
        .any(|w| w.contains("wound against their neighbours (")));
    assert!(
        o.warnings
            .iter()
            .any(|w| w.contains("1 faces wound against their neighbours were flipped")),
        "{:?}",
        o.warnings
    );
}
