//! Hierarchical radiosity with clustering: agreement with the full-matrix solution on the
//! Cornell box, a crack-free element mesh, the memory budget, and clustering keeping the
//! initial linking far below n^2. (Furnace, energy balance, convergence with the tolerance and
//! thread independence are in conservation.rs.)

mod common;
use glam::DVec3;
use radiosity::pipeline;
use radiosity::scene::builtin;
use radiosity::settings::{ProbeSpec, Settings};
use radiosity::solve::hierarchical::HierarchySettings;
use radiosity::solve::{Solution, Solver};

fn probes() -> Vec<ProbeSpec> {
    let p = |name: &str, p: [f64; 3], n: [f64; 3]| ProbeSpec {
        name: name.into(),
        p,
        n,
        surface: Some(true),
    };
    vec![
        p("floor right", [0.45, 0.0, 0.12], [0.0, 1.0, 0.0]),
        p("floor front", [0.4, 0.0, 0.05], [0.0, 1.0, 0.0]),
        p("back wall", [0.28, 0.3, 0.5592], [0.0, 0.0, -1.0]),
        p("ceiling corner", [0.1, 0.5488, 0.45], [0.0, -1.0, 0.0]),
        p("tall block top", [0.37, 0.33, 0.35], [0.0, 1.0, 0.0]),
    ]
}

#[test]
fn agrees_with_fine_gauss_seidel_on_the_cornell_box() {
    let mut base = Settings {
        probes: probes(),
        ..Settings::default()
    };
    base.render.enabled = false;
    let mut gs_settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        ..base.clone()
    };
    gs_settings.mesh.patches = Some(4000);
    let gs = pipeline::run(builtin::cornell_box(), &gs_settings, &|_| {}).unwrap();
    let hr = pipeline::run(
        builtin::cornell_box(),
        &Settings {
            solver: Solver::Hierarchical(HierarchySettings::default()),
            ..base
        },
        &|_| {},
    )
    .unwrap();
    let h = hr.report.hierarchy.as_ref().unwrap();
    eprintln!(
        "hierarchical: {} leaves, {} links, {} shadow rays; Gauss-Seidel: {} patches",
        h.leaves,
        h.links,
        h.shadow_rays,
        gs.mesh.patches.len()
    );
    // Measured: within 1.5 % except the ceiling (-2.5 %, the darkest group, lit only
    // indirectly), and GS itself moves by up to 0.6 % from 4,000 to 12,000 patches.
    let mut worst: f64 = 0.0;
    for (a, b) in gs.report.groups.iter().zip(&hr.report.groups) {
        assert_eq!(a.name, b.name);
        for c in 0..3 {
            let e = (b.radiosity[c] - a.radiosity[c]) / a.radiosity[c];
            eprintln!("  {} channel {c}: {:+.4}", a.name, e);
            worst = worst.max(e.abs());
        }
    }
    assert!(worst < 0.035, "group means differ by {worst}");
    let mut worst: f64 = 0.0;
    for (a, b) in gs.report.probes.iter().zip(&hr.report.probes) {
        let e = (b.irradiance[0] - a.irradiance[0]) / a.irradiance[0];
        eprintln!("  probe {}: {:+.4}", a.name, e);
        worst = worst.max(e.abs());
    }
    // Probes in smooth regions; the ceiling corner carries the ceiling's bias (measured -5 %).
    assert!(worst < 0.06, "probes differ by {worst}");
}

#[test]
fn element_mesh_has_no_cracks() {
    let mut settings = Settings::default();
    settings.render.enabled = false;
    let o = pipeline::run(builtin::cornell_box(), &settings, &|_| {}).unwrap();
    let n = o.mesh.patches.len();
    assert!(
        !o.mesh.anchors.is_empty(),
        "adaptive elements meet at T-junctions"
    );
    // A deliberately rough per-element field: interpolation must still be continuous.
    let rough: Vec<DVec3> = (0..n)
        .map(|i| DVec3::splat(((i * 7919) % 97) as f64 + 1.0))
        .collect();
    let sol = Solution {
        irradiance: rough.clone(),
        radiosity: rough,
        ..o.solution.clone()
    };
    // The leaves' exposure (the floor under the blocks is hidden and reads 0 in the smooth
    // field) is left out: this walk is about the T-junctions, and relative jumps need the
    // field away from 0.
    let mut mesh = o.mesh.clone();
    assert!(
        !mesh.exposure.is_empty(),
        "the floor under the blocks is found hidden"
    );
    mesh.exposure.clear();
    // The node interpolation (node averages, T-junction nodes anchored on their coarse edge)
    // is what must be continuous; the smooth display fits it to the elements' means and
    // shifts each element to keep its mean, which steps by design where the field jumps as
    // this one does (`mesh::SmoothField`).
    let node = mesh.node_values(&sol.radiosity);
    // Walk across the floor and the back wall in tiny steps: a crack is a jump.
    let mut worst: f64 = 0.0;
    let mut crossings = 0;
    for (origin, dir, normal) in [
        (
            DVec3::new(0.01, 0.0, 0.013),
            DVec3::new(0.9, 0.0, 0.43),
            DVec3::Y,
        ),
        (
            DVec3::new(0.3, 0.0, 0.02),
            DVec3::new(0.2, 0.0, 0.98),
            DVec3::Y,
        ),
        (
            DVec3::new(0.01, 0.02, 0.559),
            DVec3::new(0.8, 0.6, 0.0),
            DVec3::NEG_Z,
        ),
    ] {
        let dir = dir.normalize();
        let mut last: Option<(u32, f64)> = None;
        for k in 0..20_000 {
            let p = origin + dir * (k as f64 * 2.5e-5);
            let Some((patch, value)) = common::node_interpolation_at(&mesh, &node, p, normal)
            else {
                continue;
            };
            let value = value.x;
            if let Some((prev, b)) = last {
                if patch != prev {
                    crossings += 1;
                    worst = worst.max((value - b).abs() / b);
                }
            }
            last = Some((patch, value));
        }
    }
    eprintln!("{crossings} element edges crossed, largest jump {worst:.2e} (steps of 25 um)");
    assert!(crossings > 50);
    // The rough field changes by up to ~100 % over an element (~1 cm): a 25 um step may move it
    // by ~0.5 %; a crack would jump by tens of percent.
    assert!(worst < 0.02, "crack between elements: jump {worst}");
}

#[test]
fn memory_budget_coarsens_the_tolerance() {
    let mut settings = Settings {
        solver: Solver::Hierarchical(HierarchySettings {
            tolerance: 1e-6,
            ..Default::default()
        }),
        memory_budget_bytes: 8 << 20,
        ..Settings::default()
    };
    settings.render.enabled = false;
    let o = pipeline::run(builtin::cornell_box(), &settings, &|_| {}).unwrap();
    let h = o.report.hierarchy.as_ref().unwrap();
    eprintln!("tolerance {:e}, peak {} bytes", h.tolerance, h.peak_bytes);
    assert!(h.tolerance > 1e-6, "the budget did not coarsen");
    assert!(h.peak_bytes <= 8 << 20);
    assert!(o.warnings.iter().any(|w| w.contains("memory budget")));
}

#[test]
fn clustering_avoids_all_pairs_linking() {
    // 30,752 small triangles: all pairs would be 4.7e8 links.
    let mut settings = Settings {
        solver: Solver::Hierarchical(HierarchySettings {
            tolerance: 1e-3,
            ..Default::default()
        }),
        ..Settings::default()
    };
    settings.render.enabled = false;
    let o = pipeline::run(
        builtin::builtin("cornell-quads-split").unwrap(),
        &settings,
        &|_| {},
    )
    .unwrap();
    let h = o.report.hierarchy.as_ref().unwrap();
    let n = 30_752f64;
    eprintln!(
        "{} elements, {} clusters, {} links ({:.1} per element; n^2 = {:.1e})",
        h.elements,
        h.clusters,
        h.links,
        h.links as f64 / h.elements as f64,
        n * n
    );
    assert!(h.clusters > 0);
    assert!((h.links as f64) < 0.01 * n * n, "{} links", h.links);
}

/// Two rooms side by side sharing the wall x = 1, with a vertical slot in it (z in
/// [0.45, 0.5]); a light under room A's ceiling, room B lit only through the slot. OBJ text;
/// faces counter-clockwise seen from inside.
fn two_rooms_with_a_slot() -> String {
    let mut v: Vec<[f64; 3]> = Vec::new();
    let mut f: Vec<(&str, [usize; 4])> = Vec::new();
    let mut quad = |q: [[f64; 3]; 4], mat: &'static str| {
        let b = v.len() + 1;
        v.extend(q);
        f.push((mat, [b, b + 1, b + 2, b + 3]));
    };
    for (x0, x1) in [(0.0, 1.0), (1.0, 2.0)] {
        quad(
            [[x0, 0., 0.], [x0, 0., 1.], [x1, 0., 1.], [x1, 0., 0.]],
            "white",
        );
        quad(
            [[x0, 1., 0.], [x1, 1., 0.], [x1, 1., 1.], [x0, 1., 1.]],
            "white",
        );
        quad(
            [[x0, 0., 0.], [x1, 0., 0.], [x1, 1., 0.], [x0, 1., 0.]],
            "white",
        );
        quad(
            [[x0, 0., 1.], [x0, 1., 1.], [x1, 1., 1.], [x1, 0., 1.]],
            "white",
        );
    }
    // Outer walls, full; the shared wall x = 1 from both sides, with the slot.
    quad(
        [[0., 0., 0.], [0., 1., 0.], [0., 1., 1.], [0., 0., 1.]],
        "white",
    );
    quad(
        [[2., 0., 0.], [2., 0., 1.], [2., 1., 1.], [2., 1., 0.]],
        "white",
    );
    for (z0, z1) in [(0.0, 0.45), (0.5, 1.0)] {
        quad(
            [[1., 0., z0], [1., 0., z1], [1., 1., z1], [1., 1., z0]],
            "white",
        );
        quad(
            [[1., 0., z0], [1., 1., z0], [1., 1., z1], [1., 0., z1]],
            "white",
        );
    }
    quad(
        [
            [0.4, 0.999, 0.4],
            [0.6, 0.999, 0.4],
            [0.6, 0.999, 0.6],
            [0.4, 0.999, 0.6],
        ],
        "light",
    );
    let mut obj = String::from("mtllib rooms.mtl\n");
    for p in &v {
        obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for (mat, q) in &f {
        obj += &format!("usemtl {mat}\nf {} {} {} {}\n", q[0], q[1], q[2], q[3]);
    }
    obj
}

/// The two rooms joined by a slot (`two_rooms_with_a_slot` with its materials) and default
/// settings whose camera looks into the room lit only through the slot.
fn slot_rooms(width: u32, height: u32) -> (radiosity::scene::Scene, Settings) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("rooms.obj"), two_rooms_with_a_slot()).unwrap();
    std::fs::write(
        dir.path().join("rooms.mtl"),
        "newmtl white\nKd 0.7 0.7 0.7\nnewmtl light\nKd 0 0 0\nKe 50 50 50\n",
    )
    .unwrap();
    let (scene, _) = radiosity::scene::obj::load_obj(&dir.path().join("rooms.obj")).unwrap();
    let mut settings = Settings::default();
    settings.render.camera = Some(radiosity::scene::Camera {
        eye: [1.9, 0.5, 0.95],
        look_at: [1.0, 0.4, 0.2],
        up: [0.0, 1.0, 0.0],
        fov_y_deg: 70.0,
        width,
        height,
    });
    (scene, settings)
}

/// The green channel's mean over the image of a run.
fn green_mean(scene: &radiosity::scene::Scene, settings: &Settings) -> f64 {
    let o = pipeline::run(scene.clone(), settings, &|_| {}).unwrap();
    let img = o.image.unwrap();
    img.pixels.iter().map(|p| p[1] as f64).sum::<f64>() / img.pixels.len() as f64
}

#[test]
fn light_through_a_slot_matches_the_path_tracer() {
    // The Veach door's case in miniature: the room we look at gets its light only through a
    // slot from the next room. The hierarchical solution (final gather over it) must agree
    // with the built-in path tracer in the image mean; uniform patches do not (they spread
    // the slot's light over whole patches; measured +27 % at 5,833 patches, +35 % at 1,461).
    // Stated tolerance 8 %: the slot's transport rests on a few visibility rays per link, and
    // the hierarchical mean moves with them: -0.9 % to +2.0 % over seeds 1-4 at 160 x 120 and
    // 80 x 60 from the command line, -5.8 % here (39,249 leaves) before the ray-cast
    // corrections, -0.85 % with them.
    let (scene, base) = slot_rooms(80, 60);
    let mean = |settings: Settings| green_mean(&scene, &settings);
    let mut pt = base.clone();
    pt.render.display = radiosity::render::Display::Pathtrace;
    pt.render.spp = 256;
    pt.solver = Solver::Hierarchical(HierarchySettings {
        tolerance: 1e-3,
        ..HierarchySettings::default()
    });
    let pt = mean(pt);
    let hr = mean(Settings {
        solver: Solver::Hierarchical(HierarchySettings {
            tolerance: 1e-5,
            solve_tolerance: 1e-5,
            ..HierarchySettings::default()
        }),
        ..base.clone()
    });
    let mut gs = Settings {
        solver: Solver::GAUSS_SEIDEL,
        ..base
    };
    gs.mesh.patches = Some(1500);
    let gs = mean(gs);
    eprintln!(
        "room behind the slot, image mean: path tracer {pt:.4}, hierarchical 1e-5 {hr:.4} ({:+.2} %), uniform 1500 patches {gs:.4} ({:+.2} %)",
        100.0 * (hr / pt - 1.0),
        100.0 * (gs / pt - 1.0)
    );
    assert!(
        (hr / pt - 1.0).abs() < 0.08,
        "hierarchical {hr} vs path tracer {pt}"
    );
    assert!(
        (gs / pt - 1.0).abs() > 0.06,
        "the test must tell a coarse solution apart"
    );
}

#[test]
fn the_solution_converges_with_the_tolerance_through_a_slot() {
    // Issue 11: the mean of the view-independent solution (the smooth display, what the .glb
    // carries) must approach the path tracer as the tolerance shrinks, in a room lit only
    // through a slot from the next one (the Veach door's kind, which went +20 %, +2.6 %,
    // -4.4 %, -10 % at 1e-4 ... 1e-6 before the ray-cast corrections).
    let (scene, base) = slot_rooms(64, 48);
    let mean = |settings: Settings| green_mean(&scene, &settings);
    let mut pt = base.clone();
    pt.render.display = radiosity::render::Display::Pathtrace;
    pt.render.spp = 256;
    let pt = mean(pt);
    let bias: Vec<f64> = [1e-3, 1e-4, 1e-5]
        .iter()
        .map(|&tolerance| {
            let mut s = Settings {
                solver: Solver::Hierarchical(HierarchySettings {
                    tolerance,
                    solve_tolerance: tolerance.min(1e-4),
                    ..HierarchySettings::default()
                }),
                ..base.clone()
            };
            s.render.display = radiosity::render::Display::Smooth;
            mean(s) / pt - 1.0
        })
        .collect();
    eprintln!("slot rooms, smooth display against the path tracer at tolerance 1e-3, 1e-4, 1e-5: {bias:?}");
    // Measured with the node averages as the reconstruction: +11.4 %, +5.6 %, +0.25 % (and
    // +20.3 / +9.6 / +2.0 % with the dark floor): converging only as the elements grew small
    // enough for the averages' spread of the slot light not to matter. With the
    // mean-preserving reconstruction (`mesh::SmoothField`, dark floor 0.001): -1.54 %,
    // -0.94 %, -1.46 %, each within about 0.2 % of the flat display (the leaves' own B) at
    // the same tolerance; the solution itself moves by about 0.6 % from seed to seed at each
    // (CLI, seeds 1 / 2, flat: -1.20 / -0.12, -0.27 / -1.51, -0.75 / -1.40 %), so the order
    // among the three is the gathers' noise. Every tolerance must be right, and the finest
    // no further off than the coarsest beyond that noise.
    assert!(bias.iter().all(|b| b.abs() < 0.02), "{bias:?}");
    assert!(
        bias[2].abs() <= bias[0].abs() + 0.01,
        "not converging: {bias:?}"
    );
}

/// The Veach door (`../shared/scenes/veach-door`, Mitsuba XML) seen from the suite's camera:
/// a room lit only by the light that comes round a door ajar from the next room. None (with
/// a note) where the data set is not there.
fn veach_door() -> Option<(radiosity::scene::Scene, Settings)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let xml = root.join("../shared/scenes/veach-door/scene.xml");
    if !xml.is_file() {
        eprintln!("skipped: the Veach door is not at {}", xml.display());
        return None;
    }
    let (scene, _) = radiosity::load(&[xml.to_str().unwrap()]).unwrap();
    let camera = std::fs::read_to_string(root.join("scenes/suite/veach-door.camera.json")).unwrap();
    let mut settings = Settings::default();
    settings.render.camera =
        Some(radiosity::scene::Camera::from_json(&camera, "veach-door.camera.json").unwrap());
    (settings.render.width, settings.render.height) = (Some(64), Some(36));
    settings.render.display = radiosity::render::Display::Smooth;
    Some((scene, settings))
}

#[test]
fn a_bound_relative_to_dark_receivers_lights_a_room_behind_a_door_ajar_about_right() {
    // The links' bound on the power each carries is absolute (a share of the emitted power),
    // so in a room that receives a small share of it, lit only round a door, the links' errors
    // are large against the room's own light and add up in one direction: the links alone
    // show it 46 % brighter than the ray-cast corrections do. With the bound scaled by the
    // receiver's reflected light (`HierarchySettings::dark_floor` 0.001, the default; see
    // its doc) they come within 13 % (smooth display, green mean, 64 x 36); the reference is
    // four corrections (each contracts the links' error, measured about 0.35x a pass; seed to
    // seed they move the mean by about 2 %).
    let Some((scene, base)) = veach_door() else {
        return;
    };
    let mean = |dark_floor: f64, gather_corrections: usize| {
        let s = Settings {
            solver: Solver::Hierarchical(HierarchySettings {
                dark_floor,
                gather_corrections,
                ..HierarchySettings::default()
            }),
            ..base.clone()
        };
        green_mean(&scene, &s)
    };
    let floor = 0.001;
    let reference = mean(floor, 4);
    let links = mean(floor, 0) / reference - 1.0;
    let absolute = mean(1.0, 0) / reference - 1.0;
    eprintln!(
        "Veach door, links alone against four corrections: {:+.1} % (dark floor {floor}), {:+.1} % (absolute bound)",
        100.0 * links,
        100.0 * absolute
    );
    assert!(links.abs() < 0.2, "links alone {:+.1} %", 100.0 * links);
    assert!(
        absolute > 0.35,
        "the test must tell the absolute bound apart: {:+.1} %",
        100.0 * absolute
    );
}
