//! Issue 15, the loaders' part: inputs that crashed, were silently misread or gave wrong
//! results. Each case runs the loader in-process; refusals must name the file and line.

use radiosity::scene::mitsuba::load_mitsuba;
use radiosity::scene::obj::load_obj;
use radiosity::scene::{Scene, Warning};
use std::path::{Path, PathBuf};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n";

/// A Mitsuba scene with one quad shape whose body (BSDFs, transform ...) is `shape` and
/// `top` at the top level. The shape starts on line 3.
fn mitsuba(top: &str, shape: &str) -> (tempfile::TempDir, PathBuf) {
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "quad.obj", QUAD);
    let xml = format!(
        "<scene version=\"3.0.0\">\n{top}\n<shape type=\"obj\"><string name=\"filename\" value=\"quad.obj\"/>\n{shape}\n</shape>\n</scene>\n"
    );
    let p = write(t.path(), "scene.xml", &xml);
    (t, p)
}

fn mitsuba_err(top: &str, shape: &str) -> String {
    let (_t, p) = mitsuba(top, shape);
    match load_mitsuba(&p) {
        Ok(_) => panic!("expected an error for {top} {shape}"),
        Err(e) => e.to_string(),
    }
}

fn mitsuba_ok(top: &str, shape: &str) -> (Scene, Vec<Warning>) {
    let (_t, p) = mitsuba(top, shape);
    load_mitsuba(&p).unwrap()
}

/// `e` names `scene.xml:line`.
fn names_line(e: &str, line: usize) {
    assert!(
        e.contains(&format!("scene.xml:{line}:")),
        "should name scene.xml:{line}: {e}"
    );
}

#[test]
fn a_two_sided_bsdf_referring_to_itself_is_a_cycle_naming_its_id() {
    let e = mitsuba_err(
        r#"<bsdf type="twosided" id="a"><ref id="a"/></bsdf>"#,
        r#"<ref id="a"/>"#,
    );
    names_line(&e, 2);
    assert!(e.contains("cycle") && e.contains("a -> a"), "{e}");
    let e = mitsuba_err(
        "<bsdf type=\"twosided\" id=\"a\"><ref id=\"b\"/></bsdf>\n<bsdf type=\"twosided\" id=\"b\"><ref id=\"a\"/></bsdf>",
        r#"<ref id="b"/>"#,
    );
    assert!(e.contains("b -> a -> b"), "{e}");
}

#[test]
fn deeply_nested_bsdfs_are_refused_without_overflowing_the_stack() {
    let n = 100_000;
    let inner = format!(
        "{}<bsdf type=\"diffuse\"/>{}",
        "<bsdf type=\"twosided\">".repeat(n),
        "</bsdf>".repeat(n)
    );
    let e = mitsuba_err("", &inner);
    assert!(e.contains("nests more than"), "{e}");
    assert!(e.contains("scene.xml:4:"), "{e}");
    // A few levels are fine.
    let (s, _) = mitsuba_ok(
        "",
        r#"<bsdf type="twosided"><bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="0.2"/></bsdf></bsdf></bsdf>"#,
    );
    assert_eq!(s.materials[0].rho.x, 0.2);
}

#[test]
fn every_malformed_transform_attribute_names_the_line() {
    for step in [
        r#"<translate value="1 2"/>"#,
        r#"<scale value=""/>"#,
        r#"<scale value="1 2"/>"#,
        r#"<scale value="a b c"/>"#,
        r#"<translate x="one"/>"#,
        r#"<rotate y="1" angle="ninety"/>"#,
        r#"<rotate angle="90"/>"#,
        r#"<matrix value="1 0 0"/>"#,
        r#"<matrix/>"#,
        r#"<lookat origin="0 0 0"/>"#,
        r#"<lookat origin="0 0 0" target="0 0 0"/>"#,
        r#"<lookat origin="0 0 0" target="0 1 0" up="0 1 0"/>"#,
    ] {
        let e = mitsuba_err(
            "",
            &format!("<transform name=\"to_world\">\n{step}\n</transform>"),
        );
        names_line(&e, 5);
    }
}

#[test]
fn non_finite_transforms_are_blamed_on_the_xml_element() {
    for step in [
        r#"<scale value="nan"/>"#,
        r#"<translate x="inf"/>"#,
        r#"<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 NaN"/>"#,
        // Finite steps whose product overflows.
        "<scale value=\"1e200\"/><scale value=\"1e200\"/>",
    ] {
        let e = mitsuba_err(
            "",
            &format!("<transform name=\"to_world\">\n{step}\n</transform>"),
        );
        names_line(&e, 5);
        assert!(!e.contains("quad.obj"), "not the OBJ's fault: {e}");
    }
}

#[test]
fn a_huge_scale_is_refused_clearly_instead_of_dropping_faces() {
    // Each vertex stays finite, but the face's area overflows f64: a clear refusal naming the
    // shape whose transform did it, not a "degenerate polygon dropped".
    let e = mitsuba_err(
        "",
        "<transform name=\"to_world\"><scale value=\"1e200\"/></transform>",
    );
    names_line(&e, 3);
    assert!(
        e.contains("overflows") && e.contains("smaller scale"),
        "{e}"
    );
    // A large but representable scene keeps its faces.
    let (scene, _) = mitsuba_ok(
        "",
        "<transform name=\"to_world\"><scale value=\"1e60\"/></transform>",
    );
    let (scene, w) = scene.validate().unwrap();
    assert_eq!(scene.polygons.len(), 1, "{w:?}");
}

#[test]
fn faces_at_extreme_scales_are_not_degenerate() {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("q.obj");
    for s in ["3e38", "1e15", "1e-7", "1e-30"] {
        std::fs::write(
            &p,
            format!("v 0 0 0\nv {s} 0 0\nv {s} 0 {s}\nv 0 0 {s}\nf 1 4 3 2\n"),
        )
        .unwrap();
        let (scene, _) = load_obj(&p).unwrap();
        let (scene, w) = scene.validate().unwrap();
        assert_eq!(scene.polygons.len(), 1, "scale {s}: {w:?}");
    }
    // Areas that overflow are refused with what to do, not dropped.
    let mut scene = load_obj(&p).unwrap().0;
    for v in &mut scene.polygons[0].vertices {
        *v *= 1e200;
    }
    let e = scene.validate().expect_err("refused").to_string();
    assert!(e.contains("too large") && e.contains("q.obj"), "{e}");
}

#[test]
fn an_invalid_sensor_is_an_error_naming_its_line() {
    let film = |w: &str, h: &str| {
        format!(
            "<sensor type=\"perspective\"><float name=\"fov\" value=\"45\"/>\n<film type=\"hdrfilm\"><integer name=\"width\" value=\"{w}\"/><integer name=\"height\" value=\"{h}\"/></film></sensor>"
        )
    };
    for (w, h) in [
        ("100000", "100000"),
        ("0", "100"),
        ("-5", "100"),
        ("12.5", "10"),
        ("x", "10"),
    ] {
        let e = mitsuba_err(&film(w, h), "");
        names_line(&e, 3);
    }
    for fov in ["180", "0", "-10", "400", "nan"] {
        let e = mitsuba_err(
            &format!(
                "<sensor type=\"perspective\">\n<float name=\"fov\" value=\"{fov}\"/></sensor>"
            ),
            "",
        );
        names_line(&e, 3);
        assert!(e.contains("fov"), "{e}");
    }
    // A valid one is kept.
    let (s, _) = mitsuba_ok(&film("64", "32"), "");
    let cam = s.camera.unwrap();
    assert_eq!((cam.width, cam.height), (64, 32));
}

#[test]
fn includes_and_unsupported_emitters_give_one_warning_each() {
    let (_, w) = mitsuba_ok(
        "<include filename=\"more.xml\"/>\n<emitter type=\"envmap\"/><emitter type=\"directional\"/>",
        "",
    );
    let w: Vec<&str> = w.iter().map(|w| w.0.as_str()).collect();
    // (point and spot emitters are luminaires now: tests/mitsuba.rs)
    for needle in [
        "<include filename=\"more.xml\">",
        "'envmap'",
        "'directional'",
    ] {
        assert_eq!(
            w.iter().filter(|w| w.contains(needle)).count(),
            1,
            "{needle}: {w:#?}"
        );
    }
}

#[test]
fn malformed_colours_name_the_line() {
    let e = mitsuba_err(
        "",
        "<bsdf type=\"diffuse\">\n<rgb name=\"reflectance\" value=\"0.5 0.5\"/></bsdf>",
    );
    names_line(&e, 5);
    let e = mitsuba_err(
        "",
        "<emitter type=\"area\">\n<rgb name=\"radiance\" value=\"1 x 1\"/></emitter>",
    );
    names_line(&e, 5);
}

const LIT_MTL: &str = "newmtl white\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0.5 0.5 0.5\nKe 1 1 1\n";
const LIT_OBJ: &str =
    "mtllib s.mtl\no floor\nusemtl white\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n\
     o lamp\nusemtl light\nv 0.3 1 0.3\nv 0.7 1 0.3\nv 0.7 1 0.7\nv 0.3 1 0.7\nf 5 6 7 8\n";

#[test]
fn a_byte_order_mark_does_not_hide_the_first_line() {
    for (obj_bom, mtl_bom) in [(true, false), (false, true), (true, true)] {
        let t = tempfile::tempdir().unwrap();
        let bom = |on: bool, s: &str| {
            if on {
                format!("\u{feff}{s}")
            } else {
                s.to_string()
            }
        };
        write(t.path(), "s.mtl", &bom(mtl_bom, LIT_MTL));
        let p = write(t.path(), "s.obj", &bom(obj_bom, LIT_OBJ));
        let (scene, w) = load_obj(&p).unwrap();
        assert!(w.is_empty(), "{w:?}");
        let (scene, _) = scene.validate().unwrap();
        let lamp = &scene.materials[scene.polygons[1].material];
        assert_eq!(
            lamp.emission.x, 1.0,
            "the lamp emits (BOM in obj {obj_bom}, mtl {mtl_bom})"
        );
        assert_eq!(scene.materials[scene.polygons[0].material].name, "white");
    }
}

#[test]
fn coincident_duplicate_faces_are_dropped_with_one_warning() {
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "s.mtl", LIT_MTL);
    // The floor twice more: once exactly, once from another corner (same winding); and once
    // reversed, which is a different face (its back-to-back twin) and stays.
    let obj = format!("{LIT_OBJ}o floor\nusemtl white\nf 1 4 3 2\nf 4 3 2 1\nf 1 2 3 4\n");
    let p = write(t.path(), "s.obj", &obj);
    let (scene, _) = load_obj(&p).unwrap();
    assert_eq!(scene.polygons.len(), 5);
    let (scene, w) = scene.validate().unwrap();
    assert_eq!(scene.polygons.len(), 3, "{w:?}");
    let dup: Vec<&Warning> = w.iter().filter(|w| w.0.contains("duplicate")).collect();
    assert_eq!(dup.len(), 1, "{w:?}");
    assert!(
        dup[0].0.contains("2 coincident") && dup[0].0.contains("floor"),
        "{dup:?}"
    );
    // A copy that emits keeps the light on.
    let obj = format!("{LIT_OBJ}o lamp2\nusemtl white\nf 5 6 7 8\n");
    let obj = obj.replacen("o lamp\nusemtl light", "o lamp\nusemtl white", 1);
    let obj = obj.replacen("o lamp2\nusemtl white", "o lamp2\nusemtl light", 1);
    let p = write(t.path(), "s.obj", &obj);
    let (scene, _) = load_obj(&p).unwrap();
    let (scene, _) = scene.validate().unwrap();
    assert_eq!(scene.polygons.len(), 2);
    assert!(scene
        .polygons
        .iter()
        .any(|p| scene.materials[p.material].emission.x > 0.0));
}

#[test]
fn a_doubled_face_no_longer_breaks_the_energy_balance() {
    use radiosity::settings::Settings;
    use radiosity::solve::{Iterative, Solver};
    // The Cornell box with its floor listed twice: with the matrix solver each copy received
    // the full light (4 % more power out than in before the fix).
    let scene = radiosity::scene::builtin::builtin("cornell-box").unwrap();
    let mut doubled = scene.clone();
    doubled.polygons.push(scene.polygons[0].clone());
    let mut settings = Settings::default();
    settings.render.enabled = false;
    settings.mesh.patches = Some(200);
    settings.solver = Solver::GaussSeidel(Iterative {
        tolerance: 1e-6,
        max_sweeps: 0,
    });
    let once = radiosity::pipeline::run(scene, &settings, &|_| {}).unwrap();
    let twice = radiosity::pipeline::run(doubled, &settings, &|_| {}).unwrap();
    let (a, b) = (&once.report.energy, &twice.report.energy);
    // The copy is dropped, so the solution is the one without it.
    assert_eq!(
        (a.emitted_w, a.absorbed_w, a.escaped_w),
        (b.emitted_w, b.absorbed_w, b.escaped_w)
    );
    assert!(twice
        .report
        .warnings
        .iter()
        .any(|w| w.contains("duplicate")));
}

#[test]
fn the_automatic_camera_frames_tiny_and_huge_scenes_alike() {
    use glam::DVec3;
    use radiosity::scene::Camera;
    let unit = Camera::framing(DVec3::ZERO, DVec3::ONE, 64, 64);
    for s in [1e-9, 1e-7, 1e15] {
        let c = Camera::framing(DVec3::ZERO, DVec3::ONE * s, 64, 64);
        c.validate("framing").unwrap();
        for k in 0..3 {
            // The same view, scaled: no absolute floor on the scene's size.
            assert!(
                (c.eye[k] - unit.eye[k] * s).abs() <= 1e-12 * s,
                "{s}: {c:?}"
            );
        }
    }
}

/// The built-in Cornell box rendered at 1, 1e18 and 1e-15 times its size: the same image
/// (radiance does not depend on the unit). Before the ray caster worked in a scaled frame, the
/// watertight test's length-cubed terms overflowed f32 from about 1e13 on: every ray missed
/// and the image was black, although the solution was right.
#[test]
fn the_image_does_not_depend_on_the_scene_scale() {
    use radiosity::settings::Settings;
    let scene = radiosity::scene::builtin::builtin("cornell-box").unwrap();
    let mut settings = Settings::default();
    settings.mesh.patches = Some(150);
    (settings.render.width, settings.render.height) = (Some(24), Some(24));
    let render = |s: f64| {
        let mut scene = scene.clone();
        for p in &mut scene.polygons {
            for v in &mut p.vertices {
                *v *= s;
            }
        }
        let camera = scene.camera.as_mut().unwrap();
        (camera.eye, camera.look_at) = (camera.eye.map(|x| x * s), camera.look_at.map(|x| x * s));
        let out = radiosity::pipeline::run(scene, &settings, &|_| {}).unwrap();
        let img = out.image.unwrap();
        let mean: f64 =
            img.pixels.iter().map(|p| p[1] as f64).sum::<f64>() / img.pixels.len() as f64;
        (
            mean,
            out.report.energy.absorbed_w[1] / out.report.energy.emitted_w[1],
        )
    };
    let (unit, unit_absorbed) = render(1.0);
    assert!(unit > 0.0);
    for s in [1e18, 1e-15] {
        let (mean, absorbed) = render(s);
        assert!(
            (mean / unit - 1.0).abs() < 0.01,
            "scale {s}: mean {mean} vs {unit}"
        );
        assert!((absorbed / unit_absorbed - 1.0).abs() < 0.01, "scale {s}");
    }
}

/// The OBJ loader (its checks beside tobj's parse, polygons built in parallel runs of faces)
/// gives exactly the polygons the file says, in file order, with the same groups, materials
/// and origins, whatever the thread count: a reference read of the same text (this test's
/// own, for the plain `v`/`vt`/`f` subset it writes) against the loader in pools of 1 and 3
/// threads. One object has more faces than a parallel run holds (16,384), so the runs'
/// seams are crossed; faces mix triangles, quads and pentagons, absolute and negative
/// indices; a group name comes back after another.
#[test]
fn obj_loader_gives_the_files_polygons_in_order_on_any_thread_count() {
    use std::fmt::Write;
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "m.mtl",
        "newmtl a\nKd 0.2 0.3 0.4\nnewmtl b\nKd 0.7 0.6 0.5\nKe 1 1 1\n",
    );
    let mut text = String::from("mtllib m.mtl\n");
    // Per face: group, material, vertices, texture coordinates.
    type Face = (String, usize, Vec<[f32; 3]>, Option<Vec<[f32; 2]>>);
    let mut expected: Vec<Face> = Vec::new();
    let (mut positions, mut uvs): (Vec<[f32; 3]>, Vec<[f32; 2]>) = (Vec::new(), Vec::new());
    let objects = [
        ("lamp", "b", 7usize),
        ("floor", "a", 40_000),
        ("floor", "b", 300),
    ];
    let mut state = 1u32;
    let mut next = || {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (state >> 8) as f32 / (1u32 << 24) as f32
    };
    for (o, &(name, mtl, faces)) in objects.iter().enumerate() {
        writeln!(text, "o {name}\nusemtl {mtl}").unwrap();
        for f in 0..faces {
            let n = 3 + (f + o) % 3;
            // Every face has texture coordinates: tobj gives a face without them some of the
            // file's when it has any.
            let textured = true;
            let mut line = String::from("f");
            let mut vs = Vec::new();
            let mut ts = Vec::new();
            for k in 0..n {
                let p = [next() * 10.0, next() * 3.0, next() - 0.5];
                writeln!(text, "v {} {} {}", p[0], p[1], p[2]).unwrap();
                positions.push(p);
                vs.push(p);
                let t = [next(), next()];
                if textured {
                    writeln!(text, "vt {} {}", t[0], t[1]).unwrap();
                    uvs.push(t);
                    ts.push(t);
                }
                // Alternate absolute and negative indices (relative to the face line, which
                // follows this face's n vertices).
                let (vi, ti) = if (f + k) % 2 == 0 {
                    (positions.len().to_string(), uvs.len().to_string())
                } else {
                    let back = format!("-{}", n - k);
                    (back.clone(), back)
                };
                if textured {
                    write!(line, " {vi}/{ti}").unwrap();
                } else {
                    write!(line, " {vi}").unwrap();
                }
            }
            writeln!(text, "{line}").unwrap();
            expected.push((
                name.to_string(),
                usize::from(mtl == "b"),
                vs,
                textured.then_some(ts),
            ));
        }
    }
    let obj = write(dir.path(), "mixed.obj", &text);
    let load = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| load_obj(&obj).unwrap().0)
    };
    let one = load(1);
    eprintln!(
        "{:?}",
        one.polygons
            .iter()
            .step_by(5000)
            .map(|p| &p.origin)
            .collect::<Vec<_>>()
    );
    assert_eq!(one.groups, ["lamp", "floor"]);
    assert_eq!(one.materials.len(), 3, "a, b and the default");
    assert_eq!(one.polygons.len(), expected.len());
    // Face numbers count within each of tobj's models (an object and its material).
    let mut face_in_model = 0;
    for (i, (p, (group, material, vs, ts))) in one.polygons.iter().zip(&expected).enumerate() {
        if i == 7 || i == 40_007 {
            face_in_model = 0;
        }
        face_in_model += 1;
        assert_eq!(one.groups[p.group], *group, "polygon {i}");
        assert_eq!(p.material, *material, "polygon {i}");
        let got: Vec<[f32; 3]> = p.vertices.iter().map(|v| v.as_vec3().to_array()).collect();
        assert_eq!(got, *vs, "polygon {i}");
        let got_uv: Option<Vec<[f32; 2]>> = p
            .uvs
            .as_ref()
            .map(|u| u.iter().map(|t| t.as_vec2().to_array()).collect());
        assert_eq!(got_uv, *ts, "polygon {i}");
        assert_eq!(
            p.origin,
            format!("{}: object '{group}' face {face_in_model}", obj.display()),
            "polygon {i}"
        );
    }
    let three = load(3);
    assert_eq!(
        serde_json::to_string(&three.polygons).unwrap(),
        serde_json::to_string(&one.polygons).unwrap()
    );
}

/// Finite but absurd emission (a radiance of 1e100, an MTL Ke of 1e35) is refused at input,
/// naming the emitter's line or the material and file, instead of overflowing in the solve
/// ("internal error"); 1e30 and below load.
#[test]
fn absurd_emission_is_refused_naming_the_emitter() {
    let e = mitsuba_err(
        "",
        r#"<emitter type="area"><rgb name="radiance" value="1e100"/></emitter>"#,
    );
    names_line(&e, 4);
    assert!(
        e.contains("radiance 1e100") && e.contains("above the 1e30"),
        "{e}"
    );
    let (scene, _) = mitsuba_ok(
        "",
        r#"<emitter type="area"><rgb name="radiance" value="1e30"/></emitter>"#,
    );
    assert!(scene.validate().is_ok());
    let t = tempfile::tempdir().unwrap();
    write(
        t.path(),
        "lamp.mtl",
        "newmtl lamp\nKd 0 0 0\nKe 1e35 1e35 1e35\n",
    );
    let obj = write(
        t.path(),
        "lamp.obj",
        &format!("mtllib lamp.mtl\nusemtl lamp\n{QUAD}"),
    );
    let e = load_obj(&obj).map(|_| ()).unwrap_err().to_string();
    assert!(
        e.contains("lamp.obj") && e.contains("material 'lamp'") && e.contains("Ke 1e35"),
        "{e}"
    );
    // The validator holds the same bound for scenes built in code.
    let (mut scene, _) = mitsuba_ok("", "");
    scene.materials[0].emission = glam::DVec3::splat(1e200);
    let e = scene.validate().map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("above the 1e30"), "{e}");
}

/// A scene whose every face is dropped says why: the file and face of the first, its reason,
/// and how many faces went (it said only "the scene has no usable polygons").
#[test]
fn no_usable_polygons_names_the_first_dropped_face() {
    let t = tempfile::tempdir().unwrap();
    let p = write(
        t.path(),
        "collinear.obj",
        "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 2 3 1\n",
    );
    let (scene, _) = load_obj(&p).unwrap();
    let e = scene.validate().map(|_| ()).unwrap_err().to_string();
    assert!(
        e.contains("no usable polygons")
            && e.contains("all 2 face(s) were dropped")
            && e.contains("collinear.obj")
            && e.contains("face 1")
            && e.contains("zero area"),
        "{e}"
    );
}

/// A missing MTL file's warning names the path it was looked for at (tobj's error does not),
/// and every face gets the grey default.
#[test]
fn a_missing_mtl_is_named_in_the_warning() {
    let t = tempfile::tempdir().unwrap();
    let p = write(
        t.path(),
        "m.obj",
        &format!("mtllib nowhere.mtl\nusemtl white\n{QUAD}"),
    );
    let (_, w) = load_obj(&p).unwrap();
    let expected = t.path().join("nowhere.mtl").display().to_string();
    assert!(
        w.iter().any(|w| w.0.contains(&expected)),
        "no warning names {expected}: {w:?}"
    );
}

/// Vertex lines the OBJ parser refuses without a line number (5 or 7 numbers; a colour on
/// some vertices only) are refused naming the line; x y z w and colours on every vertex load.
#[test]
fn vertex_lines_of_a_wrong_length_name_the_line() {
    let t = tempfile::tempdir().unwrap();
    let rest = "v 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n";
    for (first, line) in [
        ("v 0 0 0 1 1", 1),
        ("v 0 0 0 1 1 1 1", 1),
        ("v 0 0 0 1 1 1", 2),
    ] {
        let p = write(t.path(), "v.obj", &format!("{first}\n{rest}"));
        let e = load_obj(&p).unwrap_err().to_string();
        assert!(e.contains(&format!("v.obj:{line}:")), "{first}: {e}");
    }
    let p = write(t.path(), "w.obj", &format!("v 0 0 0 1\n{rest}"));
    assert!(load_obj(&p).is_ok(), "x y z w");
    let coloured = "v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 1 0 1 1 0 0\nv 0 0 1 1 0 0\nf 1 4 3 2\n";
    let p = write(t.path(), "c.obj", coloured);
    assert!(load_obj(&p).is_ok());
}
