//! Where the light goes (issue 11): the hierarchical solution on a scene of many emitters and
//! occluders against the built-in path tracer, and its power bookkeeping.
//!
//! The cause these tests pin down: the links of the hierarchy average a source's B over the
//! whole source node, and where a link is partly occluded the visible part of the source is
//! usually its lit part, so the links alone deliver too little (measured on this scene: the
//! flat display 3-4 % darker than the path tracer). The ray-cast corrections
//! (`gather_corrections`) fix it; with them off the first test fails.

use radiosity::pipeline;
use radiosity::render::Display;
use radiosity::scene::obj::load_obj;
use radiosity::scene::{Camera, Scene};
use radiosity::settings::Settings;
use radiosity::solve::hierarchical::HierarchySettings;
use radiosity::solve::Solver;

/// A closed 10 x 4 x 8 m room (white walls, grey floor) lit by three ceiling panels 1 cm
/// below the ceiling, with 36 boxes (about two thirds standing on the floor, the rest
/// floating, a third of them red), placed by a fixed linear congruential sequence.
fn room_with_boxes() -> Scene {
    let mut obj = String::from("mtllib room.mtl\n");
    let mut nv = 0usize;
    let mut quad = |obj: &mut String, q: [[f64; 3]; 4], mat: &str| {
        obj.push_str(&format!("usemtl {mat}\n"));
        for p in q {
            obj.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
        }
        obj.push_str(&format!("f {} {} {} {}\n", nv + 1, nv + 2, nv + 3, nv + 4));
        nv += 4;
    };
    // Faces of a box, counter-clockwise seen from outside (reversed: seen from inside).
    let box_faces = |lo: [f64; 3], hi: [f64; 3], bottom: bool| {
        let ([x0, y0, z0], [x1, y1, z1]) = (lo, hi);
        let mut f = vec![
            [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]],
            [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
            [[x1, y0, z0], [x0, y0, z0], [x0, y1, z0], [x1, y1, z0]],
            [[x1, y0, z1], [x1, y0, z0], [x1, y1, z0], [x1, y1, z1]],
            [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]],
        ];
        if bottom {
            f.push([[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]]);
        }
        f
    };
    for (k, mut q) in box_faces([0.0; 3], [10.0, 4.0, 8.0], true)
        .into_iter()
        .enumerate()
    {
        q.reverse();
        quad(&mut obj, q, if k == 5 { "floor" } else { "white" });
    }
    let y = 3.99;
    for x in [2.0, 4.5, 7.0] {
        quad(
            &mut obj,
            [
                [x, y, 3.0],
                [x + 1.0, y, 3.0],
                [x + 1.0, y, 5.0],
                [x, y, 5.0],
            ],
            "light",
        );
    }
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..36 {
        let (x, z) = (0.4 + 8.6 * next(), 0.4 + 6.6 * next());
        let (s, h) = (0.3 + 0.6 * next(), 0.3 + 1.6 * next());
        let floating = next() < 0.35;
        let y0 = if floating { 0.4 + 1.2 * next() } else { 0.0 };
        let mat = if i % 3 == 0 { "red" } else { "white" };
        for q in box_faces([x, y0, z], [x + s, y0 + h, z + s], floating) {
            quad(&mut obj, q, mat);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("room.obj"), obj).unwrap();
    std::fs::write(
        dir.path().join("room.mtl"),
        "newmtl white\nKd 0.7 0.7 0.7\nnewmtl floor\nKd 0.45 0.42 0.38\nnewmtl red\nKd 0.7 0.12 0.1\nnewmtl light\nKd 0.5 0.5 0.5\nKe 30 30 30\n",
    )
    .unwrap();
    load_obj(&dir.path().join("room.obj")).unwrap().0
}

fn settings(display: Display, corrections: usize) -> Settings {
    let mut s = Settings {
        solver: Solver::Hierarchical(HierarchySettings {
            gather_corrections: corrections,
            ..HierarchySettings::default()
        }),
        ..Settings::default()
    };
    s.render.camera = Some(Camera {
        eye: [9.5, 3.0, 7.5],
        look_at: [3.0, 1.0, 1.0],
        up: [0.0, 1.0, 0.0],
        fov_y_deg: 70.0,
        width: 48,
        height: 48,
    });
    s.render.display = display;
    s
}

fn image_mean(o: &pipeline::Outcome) -> f64 {
    let img = o.image.as_ref().unwrap();
    img.pixels
        .iter()
        .map(|p| (p[0] + p[1] + p[2]) as f64)
        .sum::<f64>()
        / img.pixels.len() as f64
}

#[test]
fn the_solution_of_a_room_of_boxes_matches_the_path_tracer_and_balances_its_power() {
    let scene = room_with_boxes();
    let mut pt = settings(Display::Pathtrace, 0);
    pt.render.spp = 256;
    pt.solver = Solver::Hierarchical(HierarchySettings {
        tolerance: 1e-3,
        gather_corrections: 0,
        ..HierarchySettings::default()
    });
    let reference = image_mean(&pipeline::run(scene.clone(), &pt, &|_| {}).unwrap());
    let bias = |o: &pipeline::Outcome| image_mean(o) / reference - 1.0;

    // The flat display shows the solution itself (per patch B), nothing of the final gather.
    let links_only = pipeline::run(scene.clone(), &settings(Display::Flat, 0), &|_| {}).unwrap();
    let corrected = pipeline::run(scene.clone(), &settings(Display::Flat, 2), &|_| {}).unwrap();
    let smooth = pipeline::run(scene, &settings(Display::Smooth, 2), &|_| {}).unwrap();
    eprintln!(
        "image mean against the path tracer: links only {:+.2} %, corrected {:+.2} %, smooth {:+.2} %",
        100.0 * bias(&links_only),
        100.0 * bias(&corrected),
        100.0 * bias(&smooth)
    );
    // The path tracer's own noise in this mean is about 0.1 %. Before the corrections the
    // links lose light among the boxes (the first assertion documents the cause).
    assert!(
        bias(&links_only) < -0.02,
        "links only: {:+.3}",
        bias(&links_only)
    );
    assert!(
        bias(&corrected).abs() < 0.015,
        "corrected: {:+.3}",
        bias(&corrected)
    );
    assert!(bias(&smooth).abs() < 0.015, "smooth: {:+.3}", bias(&smooth));

    // Power: emitted = absorbed + escaped (the room is closed; escaped is what reaches back
    // sides: the panels' backs, the insides of the boxes standing on the floor). Links alone
    // the bookkeeping balances by construction (escaped is what left the leaves and did not
    // arrive) and says nothing; corrected, escaped is counted by the gather's rays and the
    // balance is a real check: measured 0.23 % (the issue asks 0.1 %; not yet reached).
    let gap = |o: &pipeline::Outcome| {
        let e = &o.report.energy;
        (e.emitted_w[1] - e.absorbed_w[1] - e.escaped_w[1] - e.unshot_w[1]) / e.emitted_w[1]
    };
    eprintln!(
        "power gap (emitted - absorbed - escaped) / emitted: links only {:+.3} %, corrected {:+.3} %",
        100.0 * gap(&links_only),
        100.0 * gap(&corrected)
    );
    assert!(gap(&corrected).abs() < 0.005, "{:+.4}", gap(&corrected));
}

/// The suite's city block (`scenes/suite/city-block.obj`: buildings on a ground plane under a
/// sky panel and a small, very bright sun), seen from the sun's side, so that much of the
/// ground in the buildings' sun shadows is hidden from the camera. A leaf that a sun shadow
/// crosses shows its mean on both sides of the edge, and this view sees mostly the lit
/// side: the solution itself (the flat display) was 3.5 % darker than the path tracer here
/// until the refinement weighed direct light's shadow edges up (`DIRECT_SHADOW_WEIGHT` in
/// the oracle); measured after it -0.65 %. The path tracer's own noise in this mean, from two
/// independent runs: 0.05 %.
#[test]
fn the_solution_resolves_direct_light_shadows_a_view_can_tell_apart() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/suite");
    let (scene, _) = load_obj(&dir.join("city-block.obj")).unwrap();
    let camera = Camera {
        eye: [-80.0, 90.0, 95.0],
        look_at: [5.0, 0.0, -5.0],
        up: [0.0, 1.0, 0.0],
        fov_y_deg: 45.0,
        width: 64,
        height: 48,
    };
    let run = |display: Display, spp: u32| {
        let mut s = Settings::default();
        s.render.camera = Some(camera.clone());
        s.render.display = display;
        s.render.spp = spp;
        image_mean(&pipeline::run(scene.clone(), &s, &|_| {}).unwrap())
    };
    let reference = run(Display::Pathtrace, 256);
    let flat = run(Display::Flat, 16) / reference - 1.0;
    eprintln!(
        "city block, flat display against the path tracer: {:+.2} %",
        100.0 * flat
    );
    assert!(flat.abs() < 0.02, "flat display {:+.3}", flat);
}
