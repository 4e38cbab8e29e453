//! Two-sided surfaces (`mesh.two_sided`) with the hierarchical solver: the same answer as
//! two-sided Gauss-Seidel where the back sides matter, the output mesh shaped as
//! `PatchMesh::make_two_sided` shapes it, the energy balance of a closed two-sided scene, a
//! wall lit only from behind, and many small two-sided primitives lit through clusters.

mod common;
use common::{element_to_rectangle, parallel_rectangles, polygon, rect};
use glam::DVec3;
use radiosity::pipeline::{self, Outcome};
use radiosity::scene::{Camera, Material, Scene};
use radiosity::settings::{ProbeSpec, Settings};
use radiosity::solve::hierarchical::HierarchySettings;
use radiosity::solve::Solver;
use std::f64::consts::PI;

fn material(name: &str, rho: f64, emission: [f64; 3]) -> Material {
    Material {
        name: name.into(),
        rho: DVec3::splat(rho),
        emission: DVec3::from_array(emission),
        texture: None,
    }
}

/// A free-standing panel (x = 0, front facing +x) over a floor, a warm lamp on the front
/// side and a cool one on the back side, both facing down: each side of the panel is lit by
/// its own lamp (one-sided, the back would be black).
fn panel_between_lamps() -> Scene {
    Scene {
        luminaires: Vec::new(),
        name: "panel".into(),
        polygons: vec![
            // Floor, facing up, in two halves: x > 0 and x < 0.
            polygon(
                rect(
                    DVec3::new(0.0, 0.0, -2.0),
                    DVec3::new(0.0, 0.0, 4.0),
                    DVec3::new(2.0, 0.0, 0.0),
                ),
                0,
                0,
            ),
            polygon(
                rect(
                    DVec3::new(-2.0, 0.0, -2.0),
                    DVec3::new(0.0, 0.0, 4.0),
                    DVec3::new(2.0, 0.0, 0.0),
                ),
                0,
                1,
            ),
            // The panel, off the floor.
            polygon(
                rect(
                    DVec3::new(0.0, 0.2, -1.0),
                    DVec3::new(0.0, 1.4, 0.0),
                    DVec3::new(0.0, 0.0, 2.0),
                ),
                1,
                2,
            ),
            // Lamps facing down.
            polygon(
                rect(
                    DVec3::new(0.7, 1.8, -0.3),
                    DVec3::new(0.6, 0.0, 0.0),
                    DVec3::new(0.0, 0.0, 0.6),
                ),
                2,
                3,
            ),
            polygon(
                rect(
                    DVec3::new(-1.3, 1.8, -0.3),
                    DVec3::new(0.6, 0.0, 0.0),
                    DVec3::new(0.0, 0.0, 0.6),
                ),
                3,
                4,
            ),
        ],
        materials: vec![
            material("floor", 0.5, [0.0; 3]),
            material("panel", 0.7, [0.0; 3]),
            material("warm", 0.0, [4.0, 3.0, 2.0]),
            material("cool", 0.0, [1.0, 2.0, 4.0]),
        ],
        groups: ["floor +x", "floor -x", "panel", "warm lamp", "cool lamp"]
            .map(String::from)
            .to_vec(),
        camera: None,
    }
}

/// `scene` with every quad split into `n` x `n` polygons of its own: many primitives, so that
/// links between clusters of them carry much of the light.
fn tiled(mut scene: Scene, n: usize) -> Scene {
    let mut out = Vec::new();
    for p in &scene.polygons {
        let v = &p.vertices;
        let (o, u, w) = (v[0], (v[1] - v[0]) / n as f64, (v[3] - v[0]) / n as f64);
        for i in 0..n {
            for j in 0..n {
                let mut q = p.clone();
                q.vertices = rect(o + u * i as f64 + w * j as f64, u, w);
                out.push(q);
            }
        }
    }
    scene.polygons = out;
    scene
}

fn camera(eye: [f64; 3], look_at: [f64; 3]) -> Camera {
    Camera {
        eye,
        look_at,
        up: [0.0, 1.0, 0.0],
        fov_y_deg: 45.0,
        width: 48,
        height: 36,
    }
}

/// Area-weighted mean B per (group, side): side 0 the fronts, 1 the back twins.
fn side_means(o: &Outcome, groups: usize) -> Vec<[DVec3; 2]> {
    let m = &o.mesh;
    let mut sum = vec![[DVec3::ZERO; 2]; groups];
    let mut area = vec![[0.0f64; 2]; groups];
    for (i, p) in m.patches.iter().enumerate() {
        let side = usize::from(i >= m.front_patches);
        sum[p.group as usize][side] += o.solution.radiosity[i] * p.area;
        area[p.group as usize][side] += p.area;
    }
    sum.iter()
        .zip(&area)
        .map(|(s, a)| [s[0] / a[0].max(1e-300), s[1] / a[1].max(1e-300)])
        .collect()
}

fn image_mean(img: &radiosity::image::Image) -> DVec3 {
    img.pixels
        .iter()
        .map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .sum::<DVec3>()
        / img.pixels.len() as f64
}

/// The mesh is what `make_two_sided` makes of its front half: twins after the fronts, corners
/// reversed onto nodes of their own with flipped normals, the same material and emission.
fn assert_shaped_like_make_two_sided(o: &Outcome) {
    let m = &o.mesh;
    let front = m.front_patches;
    assert!(
        front > 0 && m.patches.len() == 2 * front,
        "{front} of {}",
        m.patches.len()
    );
    assert_eq!(m.nodes.len() % 2, 0);
    assert_eq!(m.anchors.len() % 2, 0);
    let mut half = m.clone();
    half.patches.truncate(front);
    half.nodes.truncate(m.nodes.len() / 2);
    half.anchors.truncate(m.anchors.len() / 2);
    half.front_patches = front;
    half.make_two_sided();
    assert_eq!(
        serde_json::to_string(&half).unwrap(),
        serde_json::to_string(m).unwrap()
    );
    for i in 0..front {
        let (a, b) = (&m.patches[i], &m.patches[i + front]);
        assert_eq!(a.normal, -b.normal);
        assert_eq!(
            (a.material, a.emission, a.rho),
            (b.material, b.emission, b.rho)
        );
    }
    assert_eq!(o.solution.radiosity.len(), m.patches.len());
    let h = o.report.hierarchy.as_ref().unwrap();
    assert_eq!(h.leaves, m.patches.len());
}

#[test]
fn hierarchical_two_sided_agrees_with_gauss_seidel_two_sided() {
    let scene = panel_between_lamps();
    let mut base = Settings::default();
    base.mesh.two_sided = true;
    base.render.camera = Some(camera([-3.0, 1.0, 1.2], [0.0, 0.7, 0.0]));
    base.render.extra_cameras = vec![camera([3.0, 1.0, -1.2], [0.0, 0.7, 0.0])];
    base.render.spp = 4;
    let mut gs_settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        ..base.clone()
    };
    gs_settings.mesh.patch_size = Some(0.1);
    let t = std::time::Instant::now();
    let gs = pipeline::run(scene.clone(), &gs_settings, &|_| {}).unwrap();
    let gs_s = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let hr = pipeline::run(
        scene.clone(),
        &Settings {
            solver: Solver::Hierarchical(HierarchySettings::default()),
            ..base
        },
        &|_| {},
    )
    .unwrap();
    let hr_s = t.elapsed().as_secs_f64();
    assert_shaped_like_make_two_sided(&hr);
    eprintln!(
        "Gauss-Seidel: {} patches, {gs_s:.2} s; hierarchical: {} patches, {hr_s:.2} s",
        gs.mesh.patches.len(),
        hr.mesh.patches.len()
    );
    let (a, b) = (
        side_means(&gs, scene.groups.len()),
        side_means(&hr, scene.groups.len()),
    );
    let mut worst: f64 = 0.0;
    for (g, name) in scene.groups.iter().enumerate() {
        for side in 0..2 {
            let (x, y) = (a[g][side], b[g][side]);
            eprintln!("  {name} side {side}: GS {x:.4} hierarchical {y:.4}");
            for c in 0..3 {
                if x[c] > 0.0 {
                    worst = worst.max(((y[c] - x[c]) / x[c]).abs());
                }
            }
        }
    }
    // Both sides of the panel are lit, each by its own lamp (the back by the cool one).
    let panel = b[2];
    assert!(panel[0].x > 1.5 * panel[0].z && panel[1].z > 1.5 * panel[1].x);
    // Measured at tolerance 1e-4: within 0.2 % except the panel, -2.2 % (front) and -2.1 %
    // (back); one-sided, the same panel front is -2.5 % against one-sided Gauss-Seidel, so
    // this is the solver's error on a panel lit at grazing angles, not the twins'; Gauss-Seidel
    // itself moves by less than 0.05 % from patch size 0.1 to 0.07. The tolerance of the
    // Cornell box agreement test.
    eprintln!("worst group/side mean difference {worst:.4}");
    assert!(worst < 0.035, "group means differ by {worst}");
    let images = [
        (gs.image.as_ref().unwrap(), hr.image.as_ref().unwrap()),
        (&gs.extra_images[0], &hr.extra_images[0]),
    ];
    for (k, (x, y)) in images.iter().enumerate() {
        let (x, y) = (image_mean(x), image_mean(y));
        let e = ((y - x) / x).abs().max_element();
        eprintln!("  image {k}: GS {x:.4} hierarchical {y:.4} ({e:.4})");
        // Measured: 0.5 % for both views.
        assert!(e < 0.015, "image {k} means differ by {e}");
    }
}

/// A closed box (inward faces) with two free-standing panels inside: a lamp (emitting, and
/// reflecting, on both sides when two-sided) and a grey panel. Two-sided, everything emitted
/// is absorbed inside, on both sides of both panels; the box's outer sides see nothing.
fn closed_box_with_panels() -> Scene {
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    let o = DVec3::ZERO;
    let walls = [
        rect(o, z, x), // floor, +y
        rect(y, x, z), // ceiling, -y
        rect(o, y, z), // x = 0, +x
        rect(x, z, y), // x = 1, -x
        rect(o, x, y), // z = 0, +z
        rect(z, y, x), // z = 1, -z
    ];
    let mut polygons: Vec<_> = walls.into_iter().map(|w| polygon(w, 0, 0)).collect();
    // The lamp at x = 0.3 facing +x, the panel at x = 0.65 facing -x.
    polygons.push(polygon(
        rect(DVec3::new(0.3, 0.2, 0.3), y * 0.6, z * 0.4),
        2,
        1,
    ));
    polygons.push(polygon(
        rect(DVec3::new(0.65, 0.1, 0.2), z * 0.6, y * 0.7),
        1,
        2,
    ));
    Scene {
        luminaires: Vec::new(),
        name: "closed box".into(),
        polygons,
        materials: vec![
            material("walls", 0.6, [0.0; 3]),
            material("panel", 0.8, [0.0; 3]),
            material("lamp", 0.5, [1.0, 1.0, 1.0]),
        ],
        groups: ["walls", "lamp", "panel"].map(String::from).to_vec(),
        camera: None,
    }
}

#[test]
fn a_closed_two_sided_scene_absorbs_what_it_emits() {
    // The links alone: the bookkeeping is exact (escaped is what left and did not arrive),
    // and what escapes is the links' leak.
    let mut settings = Settings::default();
    settings.mesh.two_sided = true;
    settings.render.enabled = false;
    settings.solver =
        radiosity::solve::Solver::Hierarchical(radiosity::solve::hierarchical::HierarchySettings {
            gather_corrections: 0,
            ..Default::default()
        });
    closed_box_balance(&settings, 1e-6);
    // With the ray-cast corrections (the default) the balance is the gathers', within their
    // noise (measured 0.085 %), and nothing escapes: the box is closed on both sides.
    let mut settings = Settings::default();
    settings.mesh.two_sided = true;
    settings.render.enabled = false;
    let escaped = closed_box_balance(&settings, 5e-3);
    assert!(escaped < 1e-3, "corrected: escaped {escaped}");
}

/// Runs the closed two-sided box: the power balance within `tolerance` of the emitted power,
/// the panel's two sides' absorption; returns the escaped share.
fn closed_box_balance(settings: &Settings, tolerance: f64) -> f64 {
    let o = pipeline::run(closed_box_with_panels(), settings, &|_| {}).unwrap();
    assert_shaped_like_make_two_sided(&o);
    let e = &o.report.energy;
    let (emitted, absorbed, escaped) = (e.emitted_w[0], e.absorbed_w[0], e.escaped_w[0]);
    eprintln!("emitted {emitted:.6} absorbed {absorbed:.6} escaped {escaped:.6}");
    // Both sides of the lamp emit (the patch solvers' two-sided lamp does too): 2 x pi Ke A.
    let want = 2.0 * PI * 0.24;
    assert!((emitted - want).abs() < 1e-9 * want, "{emitted} vs {want}");
    assert!(
        (emitted - absorbed - escaped).abs() < tolerance * emitted,
        "emitted {emitted} != absorbed {absorbed} + escaped {escaped}"
    );
    // Closed: only what the links leak escapes. Measured 1.8 %; the one-sided twin of this
    // scene, both panels as closed 2 mm slabs, leaks 1.6 % (1.5 % at tolerance 1e-5), so that
    // is the solver's leak, not the back sides'. One-sided, the back sides' share
    // counts as escaped: 9.9 %.
    assert!(escaped < 0.03 * emitted, "escaped {escaped} of {emitted}");
    // Both sides of the grey panel absorb: the front facing the lamp, the back lit only by
    // the walls (measured 6.3 % and 0.85 % of the emitted power).
    let front = o.mesh.front_patches;
    let mut absorbed_side = [0.0f64; 2];
    for (i, p) in o.mesh.patches.iter().enumerate() {
        if p.group == 2 {
            absorbed_side[usize::from(i >= front)] +=
                (1.0 - p.rho.x) * o.solution.irradiance[i].x * p.area;
        }
    }
    eprintln!("panel absorbs {absorbed_side:?}");
    assert!(absorbed_side[0] > 0.03 * emitted && absorbed_side[1] > 0.004 * emitted);
    escaped / emitted
}

/// A lamp (1 x 1, facing +z) at z = 0 and a wall at z = 1 facing +z: only its back side sees
/// the lamp.
fn wall_lit_from_behind() -> Scene {
    Scene {
        luminaires: Vec::new(),
        name: "wall".into(),
        polygons: vec![
            polygon(rect(DVec3::new(-0.5, -0.5, 0.0), DVec3::X, DVec3::Y), 0, 0),
            polygon(rect(DVec3::new(-0.5, -0.5, 1.0), DVec3::X, DVec3::Y), 1, 1),
        ],
        materials: vec![
            material("lamp", 0.0, [1.0, 1.0, 1.0]),
            material("wall", 0.5, [0.0; 3]),
        ],
        groups: vec!["lamp".into(), "wall".into()],
        camera: None,
    }
}

#[test]
fn the_back_of_a_wall_lit_from_behind_is_lit_only_when_two_sided() {
    let settings = |two_sided: bool| {
        let mut s = Settings::default();
        s.mesh.two_sided = two_sided;
        // Between the lamp and the wall, looking at the wall's back (the lamp is behind).
        s.render.camera = Some(Camera {
            eye: [0.0, 0.0, 0.4],
            look_at: [0.0, 0.0, 1.0],
            up: [0.0, 1.0, 0.0],
            fov_y_deg: 60.0,
            width: 24,
            height: 24,
        });
        s.render.spp = 2;
        s
    };
    let one = pipeline::run(wall_lit_from_behind(), &settings(false), &|_| {}).unwrap();
    let two = pipeline::run(wall_lit_from_behind(), &settings(true), &|_| {}).unwrap();
    assert_shaped_like_make_two_sided(&two);
    // One-sided: the wall's front sees nothing and its back is black.
    let wall_b = |o: &Outcome, side: usize| side_means(o, 2)[1][side];
    assert_eq!(wall_b(&one, 0), DVec3::ZERO);
    let one_img = image_mean(one.image.as_ref().unwrap());
    assert_eq!(one_img, DVec3::ZERO);
    // Two-sided: the back's mean irradiance is pi Ke F, F = Howell C-11 for 1 x 1 squares at
    // distance 1 (measured: -0.5 %), its B half that; the front is still dark.
    let (m, sol) = (&two.mesh, &two.solution);
    let (mut e, mut a) = (0.0, 0.0);
    for (i, p) in m.patches.iter().enumerate().skip(m.front_patches) {
        if p.group == 1 {
            e += sol.irradiance[i].x * p.area;
            a += p.area;
        }
    }
    let want = PI * parallel_rectangles(1.0, 1.0, 1.0);
    let err = (e / a - want) / want;
    eprintln!(
        "back mean irradiance {:.5} want {want:.5} ({err:+.4})",
        e / a
    );
    assert!(err.abs() < 0.01, "back mean irradiance off by {err}");
    assert!((wall_b(&two, 1).x - 0.5 * e / a).abs() < 1e-9);
    assert_eq!(wall_b(&two, 0), DVec3::ZERO);
    // The image of the back is lit: about rho E / pi, E from Howell B-3 at the centre and
    // falling towards the frame's edges (measured: the image mean is 0.91 of the centre's).
    let l = 0.5 * 4.0 * element_to_rectangle(0.5, 0.5, 1.0);
    let ratio = image_mean(two.image.as_ref().unwrap()).x / l;
    eprintln!("image mean / centre radiance {ratio:.4}");
    assert!(ratio > 0.8 && ratio < 1.0, "{ratio}");
    // A probe on the back side finds the twin (one-sided: no front face there).
    let probe = ProbeSpec {
        name: "wall back".into(),
        p: [0.0, 0.0, 1.0],
        n: [0.0, 0.0, -1.0],
        surface: Some(true),
    };
    let mut s = settings(true);
    s.probes = vec![probe.clone()];
    s.render.enabled = false;
    let o = pipeline::run(wall_lit_from_behind(), &s, &|_| {}).unwrap();
    let want = PI * 4.0 * element_to_rectangle(0.5, 0.5, 1.0);
    let got = o.report.probes[0].irradiance[0];
    assert!((got - want).abs() < 0.01 * want, "probe {got} vs {want}");
    let mut s = settings(false);
    s.probes = vec![probe];
    s.render.enabled = false;
    assert!(pipeline::run(wall_lit_from_behind(), &s, &|_| {}).is_err());
}

/// A 20 x 20 floor of 1,600 tiles under a 4 x 4 lamp at height 10: many small primitives far
/// from the light, so that much of it arrives through links with clusters (as on Sibenik).
fn tiled_floor() -> Scene {
    let floor = rect(
        DVec3::new(-10.0, 0.0, -10.0),
        DVec3::new(0.0, 0.0, 20.0),
        DVec3::new(20.0, 0.0, 0.0),
    );
    let lamp = rect(
        DVec3::new(-2.0, 10.0, -2.0),
        DVec3::new(4.0, 0.0, 0.0),
        DVec3::new(0.0, 0.0, 4.0),
    );
    let mut scene = tiled(
        Scene {
            luminaires: Vec::new(),
            name: "tiles".into(),
            polygons: vec![polygon(floor, 0, 0)],
            materials: vec![
                material("floor", 0.5, [0.0; 3]),
                material("lamp", 0.0, [1.0; 3]),
            ],
            groups: vec!["floor".into(), "lamp".into()],
            camera: None,
        },
        40,
    );
    scene.polygons.push(polygon(lamp, 1, 1));
    scene
}

#[test]
fn clusters_of_many_two_sided_primitives_light_the_side_that_faces_the_light() {
    let run = |solver: Solver| {
        let mut s = Settings {
            solver,
            ..Settings::default()
        };
        s.mesh.two_sided = true;
        s.mesh.patch_size = Some(0.5);
        s.render.enabled = false;
        let o = pipeline::run(tiled_floor(), &s, &|_| {}).unwrap();
        side_means(&o, 2)[0]
    };
    let (gs, hr) = (run(Solver::GAUSS_SEIDEL), run(Solver::default()));
    let err = (hr[0].x - gs[0].x) / gs[0].x;
    eprintln!(
        "floor front: Gauss-Seidel {:.5} hierarchical {:.5} ({err:+.4}); back {:.2e}",
        gs[0].x, hr[0].x, hr[1].x
    );
    // Measured +0.06 % (one-sided hierarchical: -0.06 %). With fronts and twins in one
    // cluster hierarchy, every small cluster held a tile and its twin, and the isotropic
    // cluster approximation gave the twin facing away half of what reached the tile: front
    // -23 %, back 23 % of the front.
    assert!(err.abs() < 0.01, "floor front off by {err}");
    assert_eq!(gs[1], DVec3::ZERO);
    assert!(
        hr[1].x < 1e-3 * hr[0].x,
        "the floor's underside got {}",
        hr[1].x
    );
}
