//! Measured light against closed forms, with default settings: probes (on surfaces and
//! free-standing) and calculation grids, each value within 1 %.
//!
//! - A 2 m x 1 m Lambertian panel (exitance 1000 W/m^2) 3 m above a black floor: the point
//!   irradiance is Howell's B-3 (a point under the corner of a parallel rectangle), summed
//!   over the four rectangles that a point splits the panel into.
//! - A closed cube whose walls all emit M and reflect rho: B = M / (1 - rho) everywhere, so the
//!   irradiance is M / (1 - rho) at every surface point and at every point inside, in any
//!   direction; its direct part is M (the whole enclosure emits), the rest is interreflection.

use glam::DVec3;
use radiosity::scene::{Material, Polygon, Scene};
use radiosity::settings::{GridRectangle, GridSpec, ProbeSpec, Settings};
use std::f64::consts::PI;

/// Howell B-3: point form factor to a parallel a x b rectangle at height c over one corner.
fn b3(a: f64, b: f64, c: f64) -> f64 {
    if a <= 0.0 || b <= 0.0 {
        return 0.0;
    }
    let (a, b) = (a / c, b / c);
    let (sa, sb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
    (a / sa * (b / sa).atan() + b / sb * (a / sb).atan()) / (2.0 * PI)
}

/// Form factor from a point (x, z) at height 0 to the rectangle [x0, x1] x [z0, z1] at height
/// c (signed corner superposition, valid inside and outside the rectangle's shadow).
fn rect_factor(x: f64, z: f64, (x0, x1, z0, z1): (f64, f64, f64, f64), c: f64) -> f64 {
    let f = |dx: f64, dz: f64| b3(dx.abs(), dz.abs(), c) * dx.signum() * dz.signum();
    f(x1 - x, z1 - z) - f(x0 - x, z1 - z) - f(x1 - x, z0 - z) + f(x0 - x, z0 - z)
}

fn quad(v: [[f64; 3]; 4], material: usize, group: usize, origin: &str) -> Polygon {
    Polygon {
        vertices: v.iter().map(|p| DVec3::from(*p)).collect(),
        uvs: None,
        material,
        group,
        origin: origin.into(),
    }
}

const PANEL: (f64, f64, f64, f64) = (1.0, 3.0, 1.5, 2.5);
const EXITANCE: f64 = 1000.0;

/// A black 4 m x 4 m floor and the panel 3 m above it, facing down.
fn panel_scene() -> Scene {
    let (x0, x1, z0, z1) = PANEL;
    Scene {
        luminaires: Vec::new(),
        name: "panel".into(),
        materials: vec![
            Material::diffuse("black", [0.0; 3]),
            Material {
                emission: DVec3::splat(EXITANCE / PI),
                ..Material::diffuse("panel", [0.0; 3])
            },
        ],
        groups: vec!["floor".into(), "panel".into()],
        polygons: vec![
            quad(
                [
                    [0.0, 0.0, 0.0],
                    [0.0, 0.0, 4.0],
                    [4.0, 0.0, 4.0],
                    [4.0, 0.0, 0.0],
                ],
                0,
                0,
                "floor",
            ),
            quad(
                [[x0, 3.0, z0], [x1, 3.0, z0], [x1, 3.0, z1], [x0, 3.0, z1]],
                1,
                1,
                "panel",
            ),
        ],
        camera: None,
    }
}

fn quiet(mut s: Settings) -> Settings {
    s.render.enabled = false;
    s
}

#[test]
fn probes_under_a_panel_match_howell_b3() {
    let points = [
        (1.0, 1.5),  // under a corner
        (2.0, 2.0),  // under the centre
        (0.3, 0.2),  // near the floor's corner, far outside the panel's shadow
        (3.9, 3.95), // the opposite corner
        (2.0, 0.05), // near an edge
    ];
    let mut settings = quiet(Settings::default());
    settings.probes = points
        .iter()
        .enumerate()
        .map(|(k, &(x, z))| ProbeSpec {
            name: format!("p{k}"),
            p: [x, 0.0, z],
            n: [0.0, 1.0, 0.0],
            surface: Some(true),
        })
        .collect();
    let out = radiosity::run(panel_scene(), &settings, &|_| {}).unwrap();
    for (p, &(x, z)) in out.report.probes.iter().zip(&points) {
        let want = EXITANCE * rect_factor(x, z, PANEL, 3.0);
        let got = p.irradiance[1];
        assert!(
            (got / want - 1.0).abs() < 0.01,
            "({x}, {z}): {got} vs Howell B-3 {want}"
        );
        assert!(p.surface && p.radiosity == Some([0.0; 3]), "{p:?}");
        // The estimated error is stated and within the 1 % target (2 sigma).
        assert!(2.0 * p.error_y <= 0.01 * p.irradiance_y + 1e-12, "{p:?}");
    }
}

#[test]
fn a_free_standing_probe_in_the_air_is_measured() {
    // 0.8 m above the floor (a work plane), under the panel's centre and off to the side:
    // the panel is then 2.2 m away. Nothing is there to stand on.
    let mut settings = quiet(Settings::default());
    for (k, (x, z)) in [(2.0, 2.0), (0.5, 3.5)].into_iter().enumerate() {
        settings.probes.push(ProbeSpec {
            name: format!("air{k}"),
            p: [x, 0.8, z],
            n: [0.0, 1.0, 0.0],
            surface: None,
        });
    }
    let out = radiosity::run(panel_scene(), &settings, &|_| {}).unwrap();
    for p in &out.report.probes {
        let want = EXITANCE * rect_factor(p.p[0], p.p[2], PANEL, 2.2);
        assert!(!p.surface && p.radiosity.is_none(), "{p:?}");
        assert!(
            (p.irradiance[1] / want - 1.0).abs() < 0.01,
            "{}: {} vs {want}",
            p.name,
            p.irradiance[1]
        );
    }
    // Insisting on a surface refuses the same point, naming the probe.
    settings.probes[0].surface = Some(true);
    let e = radiosity::run(panel_scene(), &settings, &|_| {})
        .err()
        .expect("refused")
        .to_string();
    assert!(
        e.contains("air0") && e.contains("not on a front-facing surface"),
        "{e}"
    );
}

#[test]
fn a_work_plane_grid_matches_the_closed_form_point_by_point() {
    let mut settings = quiet(Settings::default());
    settings.measure.grids = vec![GridSpec {
        name: "work-plane".into(),
        rectangle: Some(GridRectangle {
            corner: [0.0, 0.8, 0.0],
            u: [4.0, 0.0, 0.0],
            v: [0.0, 0.0, 4.0],
        }),
        group: None,
        spacing: 0.5,
        // u x v points down: measure the upward-facing plane.
        normal: Some([0.0, 1.0, 0.0]),
    }];
    let out = radiosity::run(panel_scene(), &settings, &|_| {}).unwrap();
    let g = &out.grids[0];
    assert_eq!(g.values.len(), 64);
    let want: Vec<f64> = g
        .values
        .iter()
        .map(|v| EXITANCE * rect_factor(v.p[0], v.p[2], PANEL, 2.2))
        .collect();
    for (v, w) in g.values.iter().zip(&want) {
        assert!((v.irradiance_y / w - 1.0).abs() < 0.01, "{v:?} vs {w}");
    }
    let avg = want.iter().sum::<f64>() / want.len() as f64;
    let min = want.iter().copied().fold(f64::INFINITY, f64::min);
    let r = &out.report.grids[0];
    assert!((r.e_avg / avg - 1.0).abs() < 0.01, "{r:?} vs {avg}");
    assert!((r.e_min / min - 1.0).abs() < 0.01, "{r:?} vs {min}");
    assert!((r.u0 / (min / avg) - 1.0).abs() < 0.02, "{r:?}");
    // A group grid on the floor gives the same field there.
    settings.measure.grids = vec![GridSpec {
        name: "floor".into(),
        rectangle: None,
        group: Some("floor".into()),
        spacing: 0.5,
        normal: None,
    }];
    let out = radiosity::run(panel_scene(), &settings, &|_| {}).unwrap();
    let g = &out.grids[0];
    assert_eq!(g.values.len(), 64);
    for v in &g.values {
        let w = EXITANCE * rect_factor(v.p[0], v.p[2], PANEL, 3.0);
        assert!(
            v.p[1].abs() < 1e-12 && (v.irradiance_y / w - 1.0).abs() < 0.01,
            "{v:?} vs {w}"
        );
    }
    // A group that does not exist is an error naming it.
    settings.measure.grids[0].group = Some("flor".into());
    let e = radiosity::run(panel_scene(), &settings, &|_| {})
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("'flor'") && e.contains("floor"), "{e}");
}

/// A closed unit cube, every face emitting M = pi Ke and reflecting rho, fronts inward.
fn glowing_cube(rho: f64, ke: f64) -> Scene {
    let c = |x: f64, y: f64, z: f64| [x, y, z];
    let faces = [
        [c(0., 0., 0.), c(1., 0., 0.), c(1., 0., 1.), c(0., 0., 1.)],
        [c(0., 1., 0.), c(0., 1., 1.), c(1., 1., 1.), c(1., 1., 0.)],
        [c(0., 0., 0.), c(0., 0., 1.), c(0., 1., 1.), c(0., 1., 0.)],
        [c(1., 0., 0.), c(1., 1., 0.), c(1., 1., 1.), c(1., 0., 1.)],
        [c(0., 0., 0.), c(0., 1., 0.), c(1., 1., 0.), c(1., 0., 0.)],
        [c(0., 0., 1.), c(1., 0., 1.), c(1., 1., 1.), c(0., 1., 1.)],
    ];
    Scene {
        luminaires: Vec::new(),
        name: "cube".into(),
        materials: vec![Material {
            emission: DVec3::splat(ke),
            ..Material::diffuse("glow", [rho; 3])
        }],
        groups: vec!["cube".into()],
        polygons: faces
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let mut q = quad(*f, 0, 0, &format!("face {k}"));
                // Fronts inward: toward the centre.
                let v = &q.vertices;
                let n = (v[1] - v[0]).cross(v[2] - v[0]);
                if n.dot(DVec3::splat(0.5) - v[0]) < 0.0 {
                    q.vertices.reverse();
                }
                q
            })
            .collect(),
        camera: None,
    }
}

#[test]
fn interreflection_in_a_glowing_cube_is_exact() {
    let (rho, ke) = (0.5, 100.0 / PI);
    let m = PI * ke;
    let want = m / (1.0 - rho);
    let mut settings = quiet(Settings::default());
    let probe = |name: &str, p: [f64; 3], n: [f64; 3]| ProbeSpec {
        name: name.into(),
        p,
        n,
        surface: None,
    };
    settings.probes = vec![
        probe("floor centre", [0.5, 0.0, 0.5], [0.0, 1.0, 0.0]),
        probe("floor corner", [0.02, 0.0, 0.03], [0.0, 1.0, 0.0]),
        probe("wall", [0.0, 0.7, 0.2], [1.0, 0.0, 0.0]),
        probe("inside, tilted", [0.4, 0.6, 0.5], [0.3, -0.8, 0.5]),
    ];
    let out = radiosity::run(glowing_cube(rho, ke), &settings, &|_| {}).unwrap();
    for p in &out.report.probes {
        let (e, direct) = (p.irradiance[1], p.direct[1]);
        assert!((e / want - 1.0).abs() < 0.01, "{}: E {e} vs {want}", p.name);
        // The direct part is the enclosure's own emission, M, in any direction.
        assert!(
            (direct / m - 1.0).abs() < 0.005,
            "{}: direct {direct} vs {m}",
            p.name
        );
        if p.surface {
            let b = p.radiosity.unwrap()[1];
            assert!((b / want - 1.0).abs() < 0.01, "{}: B {b} vs {want}", p.name);
        }
    }
}

#[test]
fn photometric_units_are_reported() {
    let mut settings = quiet(Settings::default());
    settings.measure.photometric = true;
    settings.probes = vec![ProbeSpec {
        name: "centre".into(),
        p: [2.0, 0.0, 2.0],
        n: [0.0, 1.0, 0.0],
        surface: None,
    }];
    let out = radiosity::run(panel_scene(), &settings, &|_| {}).unwrap();
    assert_eq!(out.report.units, "lux");
    // Grey emission: the CIE Y of the RGB irradiance is its value (the weights sum to 1).
    let p = &out.report.probes[0];
    assert!((p.irradiance_y - p.irradiance[1]).abs() < 1e-9 * p.irradiance_y);
    let w = radiosity::render::meter::LUMINANCE_WEIGHTS;
    assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

#[test]
fn a_small_receivers_group_mean_is_measured_right() {
    // A 2 cm square receiver (its own group) 1 mm above the black floor under the panel's
    // corner: the hierarchical solver links such a receiver at cluster level, so its element
    // average can be several times off; the measured mean is the gather's.
    let mut scene = panel_scene();
    scene.groups.push("receiver".into());
    scene.materials.push(Material::diffuse("grey", [0.5; 3]));
    let (x, z, h) = (1.2, 1.7, 0.001);
    scene.polygons.push(quad(
        [
            [x - 0.01, h, z - 0.01],
            [x - 0.01, h, z + 0.01],
            [x + 0.01, h, z + 0.01],
            [x + 0.01, h, z - 0.01],
        ],
        2,
        2,
        "receiver",
    ));
    let mut settings = quiet(Settings::default());
    settings.measure.group_points = 16;
    let out = radiosity::run(scene, &settings, &|_| {}).unwrap();
    let g = out
        .report
        .groups
        .iter()
        .find(|g| g.name == "receiver")
        .unwrap();
    let want = EXITANCE * rect_factor(x, z, PANEL, 3.0 - h);
    let got = g.measured_irradiance.unwrap()[1];
    eprintln!(
        "receiver: measured {got}, element average {}, closed form {want}",
        g.irradiance[1]
    );
    assert!((got / want - 1.0).abs() < 0.01, "{got} vs {want}");
    assert!(g.measured_error_y.unwrap() < 0.005 * want, "{g:?}");
}
