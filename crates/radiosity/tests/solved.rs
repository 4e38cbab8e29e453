//! The solved scene (`radiosity::solved::Solved`): re-rendering gives the pipeline's pixels bit
//! for bit, before and after a save and load; probes agree with the pipeline's; irradiance per
//! input vertex against the closed-form form factor of a square emitter over a black floor;
//! damaged files are errors naming the file.

mod common;
use common::element_to_rectangle;
use glam::DVec3;
use radiosity::pipeline;
use radiosity::render::Display;
use radiosity::scene::arrays::IndexedMesh;
use radiosity::scene::{builtin, Material};
use radiosity::settings::{MeshSettings, ProbeSpec, RenderSettings, Settings};
use radiosity::solve::Solver;
use radiosity::solved::Solved;
use std::f64::consts::PI;

/// A small Cornell box run: hierarchical, final gather with the irradiance cache.
fn small(display: Display) -> Settings {
    Settings {
        render: RenderSettings {
            width: Some(24),
            height: Some(20),
            spp: 4,
            display,
            ..RenderSettings::default()
        },
        probes: vec![ProbeSpec {
            name: "floor".into(),
            p: [0.278, 0.0, 0.28],
            n: [0.0, 1.0, 0.0],
            surface: Some(true),
        }],
        ..Settings::default()
    }
}

fn pixels_bits(img: &radiosity::render::Image) -> Vec<[u32; 3]> {
    img.pixels.iter().map(|p| p.map(f32::to_bits)).collect()
}

#[test]
fn rerender_equals_the_pipeline_bit_for_bit_also_after_save_and_load() {
    let dir = tempfile::tempdir().unwrap();
    let mut node_gather = small(Display::Gather);
    node_gather.render.sampling.node_gather_rays = 16;
    node_gather.solver = Solver::GAUSS_SEIDEL;
    node_gather.mesh.patches = Some(150);
    for settings in [small(Display::Gather), small(Display::Smooth), node_gather] {
        let run = pipeline::run(builtin::cornell_box(), &settings, &|_| {}).unwrap();
        let want = run.image.as_ref().unwrap();
        let solved = Solved::solve(builtin::cornell_box(), &settings, &|_| {}).unwrap();
        let camera = solved.camera(&settings).unwrap();
        assert_eq!(camera, run.camera);
        let got = solved.render(&camera, &settings, &|_| {}).unwrap();
        assert_eq!(
            pixels_bits(&got),
            pixels_bits(want),
            "{:?}",
            settings.render.display
        );
        // The probe of the settings, and the same point asked directly.
        let p = &run.report.probes[0];
        let v = solved
            .probe(DVec3::from(p.p), DVec3::from(p.n))
            .expect("the floor is there");
        assert_eq!(Some(v.irradiance.to_array()), p.solution_irradiance);
        // The measured value (final gather) is the report's, bit for bit.
        let m = solved.measure_many(&[(DVec3::from(p.p), DVec3::from(p.n))]);
        assert_eq!(m[0].irradiance.to_array(), p.irradiance);
        assert_eq!(
            m[0].error
                .dot(DVec3::from(radiosity::render::meter::LUMINANCE_WEIGHTS)),
            p.error_y
        );

        let path = dir.path().join("cornell.solved");
        solved.save(&path).unwrap();
        let back = Solved::load(&path).unwrap();
        assert_eq!(back.to_bytes(), solved.to_bytes(), "every value exact");
        assert_eq!(back.settings(), &settings);
        let again = back.render(&camera, &settings, &|_| {}).unwrap();
        assert_eq!(pixels_bits(&again), pixels_bits(want));
        // A render with the outputs' report: same pixels, the image's camera and exposure.
        let r = back.render_report(&camera, &settings, &|_| {}).unwrap();
        assert_eq!(pixels_bits(&r.image), pixels_bits(want));
        assert_eq!(r.exposure_scale, run.exposure_scale);
        assert_eq!(r.report.camera, run.camera);
        let files =
            radiosity::export::solved::write_outputs(&dir.path().join("out"), &back, &r).unwrap();
        assert_eq!(files.len(), 4);
        assert!(files.iter().all(|f| f.metadata().unwrap().len() > 0));
    }
}

/// Howell B-3 summed over the four corners: a differential element at (x, y, 0) facing +z
/// and the rectangle [x0, x1] x [y0, y1] at height h, parallel to it.
fn element_to_offset_rectangle(x: f64, y: f64, x0: f64, x1: f64, y0: f64, y1: f64, h: f64) -> f64 {
    let g = |a: f64, b: f64| {
        if a == 0.0 || b == 0.0 {
            0.0
        } else {
            a.signum() * b.signum() * element_to_rectangle(a.abs(), b.abs(), h)
        }
    };
    let (a0, a1, b0, b1) = (x0 - x, x1 - x, y0 - y, y1 - y);
    g(a1, b1) - g(a0, b1) - g(a1, b0) + g(a0, b0)
}

/// Mean of `f` over a triangle: 16 x 16 sub-triangles, each at its centroid.
fn triangle_mean(c: &[DVec3], f: &dyn Fn(DVec3) -> f64) -> f64 {
    assert_eq!(c.len(), 3);
    let n = 16;
    let at =
        |a: f64, b: f64| c[0] + (c[1] - c[0]) * (a / n as f64) + (c[2] - c[0]) * (b / n as f64);
    let (mut sum, mut count) = (0.0, 0);
    for j in 0..n {
        for i in 0..n - j {
            let (i, j) = (i as f64, j as f64);
            sum += f((at(i, j) + at(i + 1.0, j) + at(i, j + 1.0)) / 3.0);
            count += 1;
            if i + j + 1.0 < n as f64 {
                sum += f((at(i + 1.0, j) + at(i + 1.0, j + 1.0) + at(i, j + 1.0)) / 3.0);
                count += 1;
            }
        }
    }
    sum / count as f64
}

const MEAN_TOL: f64 = 0.005;
const CENTRE_TOL: f64 = 0.015;
const EDGE_TOL: f64 = 0.15;

/// A black 2 x 2 floor of 8 triangles (9 shared vertices) under a 0.6 x 0.6 emitter at
/// height 0.5 facing down, Ke = 1: the floor's irradiance is pi Ke F(x) with the unoccluded
/// point-to-rectangle form factor F (Howell B-3; nothing reflects). A vertex's value is the
/// smooth solution's node value: the area-weighted mean of the irradiance of the patches
/// around it. Stated tolerances: within 0.5 % of that mean of the exact irradiance (measured
/// 0.05 %); against the point value, 1.5 % under the emitter (measured 0.9 %: the patch mean
/// of a peak), 15 % on the floor's edge and corners (measured 9-13 %: there the patches lie on
/// one side of the vertex, so their mean is the value a third of a patch inwards, a bias of
/// first order in the gradient at patches of 0.1).
#[test]
fn vertex_irradiance_matches_the_point_to_rectangle_form_factor() {
    let (s, h, ke) = (0.3, 0.5, 1.0);
    let mut vertices = Vec::new();
    for j in 0..3 {
        for i in 0..3 {
            vertices.push(DVec3::new(i as f64 - 1.0, j as f64 - 1.0, 0.0));
        }
    }
    let mut triangles = Vec::new();
    for j in 0..2u32 {
        for i in 0..2u32 {
            let v = j * 3 + i;
            triangles.push([v, v + 1, v + 4]);
            triangles.push([v, v + 4, v + 3]);
        }
    }
    // A degenerate triangle (dropped by validation) and the emitter, facing -z.
    triangles.push([0, 1, 2]);
    let e = vertices.len() as u32;
    for (x, y) in [(-s, -s), (-s, s), (s, s), (s, -s)] {
        vertices.push(DVec3::new(x, y, h));
    }
    triangles.push([e, e + 1, e + 2]);
    triangles.push([e, e + 2, e + 3]);
    let mut emitter = Material::diffuse("light", [0.0; 3]);
    emitter.emission = DVec3::splat(ke);
    let mesh = IndexedMesh {
        name: "floor".into(),
        vertices: vertices.clone(),
        material_ids: vec![0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1],
        triangles,
        materials: vec![Material::diffuse("floor", [0.0; 3]), emitter],
    };
    let settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        mesh: MeshSettings {
            patch_size: Some(0.1),
            ..MeshSettings::default()
        },
        ..Settings::default()
    };
    let solved = Solved::solve_indexed(&mesh, &settings, &|_| {}).unwrap();
    assert_eq!(
        solved.scene().polygons.len(),
        10,
        "the degenerate triangle is dropped"
    );
    let corners = solved.vertex_irradiance();
    assert_eq!(corners.len(), 30);
    let per_vertex = solved.indexed_vertex_irradiance().unwrap();
    assert_eq!(per_vertex.len(), vertices.len());
    let exact = |x: DVec3| PI * ke * element_to_offset_rectangle(x.x, x.y, -s, s, -s, s, h);
    let m = solved.mesh();
    for (k, v) in vertices.iter().enumerate().take(9) {
        let got = per_vertex[k];
        assert_eq!(got.x, got.y);
        // The mean of the exact irradiance over the patches at the vertex, area-weighted.
        let (mut sum, mut area) = (0.0, 0.0);
        for p in &m.patches {
            let c: Vec<DVec3> = p.vertices(m).collect();
            if c.iter().any(|c| (*c - *v).length() < 1e-9) {
                sum += p.area * triangle_mean(&c, &exact);
                area += p.area;
            }
        }
        let mean = sum / area;
        let point = exact(*v);
        eprintln!(
            "vertex {k} {v}: {:.5}, patch mean {mean:.5} ({:+.2} %), point {point:.5} ({:+.2} %)",
            got.x,
            100.0 * (got.x / mean - 1.0),
            100.0 * (got.x / point - 1.0)
        );
        assert!(
            (got.x / mean - 1.0).abs() < MEAN_TOL,
            "vertex {k} at {v}: {got} vs {mean}"
        );
        let tol = if k == 4 { CENTRE_TOL } else { EDGE_TOL };
        assert!(
            (got.x / point - 1.0).abs() < tol,
            "vertex {k} at {v}: {got} vs {point}"
        );
        // The probe at the vertex with the floor's normal reads the smooth display's field
        // there (its patch's interpolant, shifted to keep the patch's mean: measured 0.97538
        // against the node value 0.96937 and the point's 0.97791), within the centre's
        // tolerance of the point and no further from it than the node value.
        if k == 4 {
            let p = solved.probe(*v, DVec3::Z).unwrap();
            let off = (p.irradiance.x / point - 1.0).abs();
            eprintln!(
                "probe at vertex 4: {:.5} ({:+.2} %)",
                p.irradiance.x,
                100.0 * (p.irradiance.x / point - 1.0)
            );
            assert!(off < CENTRE_TOL, "{p:?} vs {point}");
            assert!(off <= (got.x / point - 1.0).abs() + 1e-9, "{p:?} vs {got}");
        }
    }
    // The emitter's own vertices receive nothing (the floor is black).
    assert!(per_vertex[9..].iter().all(|e| e.max_element() == 0.0));
    // Saved and loaded, the indexed input comes back.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("floor.solved");
    solved.save(&path).unwrap();
    let back = Solved::load(&path).unwrap();
    assert_eq!(
        back.indexed_vertex_irradiance().unwrap().len(),
        vertices.len()
    );
}

#[test]
fn indexed_mesh_errors_name_the_triangle() {
    let mesh = IndexedMesh {
        name: "m".into(),
        vertices: vec![DVec3::ZERO, DVec3::X, DVec3::Y],
        triangles: vec![[0, 1, 2], [0, 1, 3]],
        materials: vec![Material::diffuse("grey", [0.5; 3])],
        material_ids: vec![0, 0],
    };
    let e = mesh.to_scene().unwrap_err().to_string();
    assert!(
        e.contains("triangle 1") && e.contains("vertex index 3"),
        "{e}"
    );
    let mesh = IndexedMesh {
        material_ids: vec![0],
        ..mesh
    };
    let e = mesh.to_scene().unwrap_err().to_string();
    assert!(e.contains("2 triangles but 1 material ids"), "{e}");
}

#[test]
fn damaged_files_are_errors_naming_the_file() {
    let settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        mesh: MeshSettings {
            patches: Some(40),
            ..MeshSettings::default()
        },
        ..Settings::default()
    };
    let solved = Solved::solve(builtin::cornell_box(), &settings, &|_| {}).unwrap();
    let bytes = solved.to_bytes();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.solved");
    let name = path.display().to_string();
    // Cut anywhere: always an error, never a panic.
    let step = (bytes.len() / 97).max(1);
    for cut in (0..bytes.len()).step_by(step).chain([bytes.len() - 1]) {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let e = Solved::load(&path).unwrap_err().to_string();
        assert!(e.starts_with(&name), "{e}");
        if cut > 20 {
            assert!(
                e.contains("truncated solved-scene file"),
                "cut at {cut}: {e}"
            );
        }
    }
    std::fs::write(&path, b"solid cube\nfacet normal 0 0 1\n").unwrap();
    let e = Solved::load(&path).unwrap_err().to_string();
    assert!(e.contains("not a solved-scene file"), "{e}");
    let mut v2 = bytes.clone();
    v2[16] = 2;
    std::fs::write(&path, &v2).unwrap();
    let e = Solved::load(&path).unwrap_err().to_string();
    assert!(
        e.contains("format version 2") && e.contains("reads version 1"),
        "{e}"
    );
    let mut longer = bytes.clone();
    longer.push(0);
    std::fs::write(&path, &longer).unwrap();
    let e = Solved::load(&path).unwrap_err().to_string();
    assert!(e.contains("unexpected bytes"), "{e}");
    let e = Solved::load(&dir.path().join("missing.solved"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.solved"), "{e}");
}
