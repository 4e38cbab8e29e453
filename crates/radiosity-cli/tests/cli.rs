//! End-to-end tests of the `radiosity` binary: outputs, the glTF validator, the scene export
//! round trip, and one test per class of bad input (message, non-zero exit, no output).

#[path = "../../radiosity/tests/support/khronos.rs"]
mod khronos;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_radiosity"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const QUICK: &[&str] = &[
    "--patches",
    "120",
    "--width",
    "24",
    "--height",
    "24",
    "--spp",
    "1",
];

/// A small closed-ish scene: a floor, a light quad above it facing down.
fn good_obj(dir: &Path, kd: &str, ke: &str) -> PathBuf {
    write(
        dir,
        "s.mtl",
        &format!("newmtl white\nKd {kd}\nnewmtl light\nKd 0.5 0.5 0.5\nKe {ke}\n"),
    );
    write(
        dir,
        "s.obj",
        "mtllib s.mtl\no floor\nusemtl white\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n\
         o lamp\nusemtl light\nv 0.3 1 0.3\nv 0.7 1 0.3\nv 0.7 1 0.7\nv 0.3 1 0.7\nf 5 6 7 8\n",
    )
}

/// `radiosity render SCENE --out OUT` must fail with `needle` and write nothing.
fn render_fails(scene: &str, needle: &str, out: &Path) {
    assert_fails(
        &run(&["render", scene, "--out", out.to_str().unwrap()]),
        needle,
        out,
    );
}

fn assert_fails(o: &Output, needle: &str, out: &Path) {
    let e = stderr(o);
    assert!(
        !o.status.success(),
        "expected failure, got success; stderr: {e}"
    );
    assert!(e.contains(needle), "stderr should mention '{needle}': {e}");
    assert!(
        !out.exists() || std::fs::read_dir(out).unwrap().next().is_none(),
        "no output may be written on error"
    );
}

#[test]
fn renders_the_builtin_scene_with_all_outputs() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[&["render", "--out", out.to_str().unwrap()], QUICK].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    for ext in ["png", "exr", "glb", "json"] {
        let p = out.join(format!("cornell-box.{ext}"));
        assert!(
            p.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "missing {}",
            p.display()
        );
    }
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("cornell-box.png"),
        "the run ends with where the outputs are: {stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cornell-box.json")).unwrap())
            .unwrap();
    for key in [
        "scene",
        "patches",
        "settings",
        "timings_s",
        "energy",
        "groups",
        "probes",
    ] {
        assert!(report.get(key).is_some(), "report lacks {key}");
    }
    let groups: Vec<&str> = report["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["name"].as_str().unwrap())
        .collect();
    assert!(groups.contains(&"left_wall") && groups.contains(&"light"));
    // Colour bleeding: the red wall is red, the floor near it is lit.
    let red = report["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == "left_wall")
        .unwrap();
    let b: Vec<f64> = serde_json::from_value(red["radiosity"].clone()).unwrap();
    assert!(b[0] > 5.0 * b[1], "red wall radiosity {b:?}");
    // The default final gather interpolates an irradiance cache, and the report says so.
    let cache = &report["irradiance_cache"];
    assert!(
        cache["records"].as_u64().unwrap_or(0) > 0 && cache["rays"].as_u64().unwrap_or(0) > 0,
        "report lacks the irradiance cache: {cache}"
    );
}

#[test]
fn glb_passes_the_khronos_validator() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[
        &["render", "--out", out.to_str().unwrap(), "--two-sided"],
        QUICK,
    ]
    .concat());
    assert!(o.status.success(), "{}", stderr(&o));
    khronos::validate_clean(&out.join("cornell-box.glb"));
}

/// `scene --glb` publishes its files together: when the .glb cannot be written (a folder is
/// in its way) nothing is, where the OBJ, MTL and camera were left behind before; without
/// the obstacle all four appear.
#[test]
fn scene_export_writes_all_its_files_or_none() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("scene");
    std::fs::create_dir_all(dir.join("cornell-box.glb")).unwrap();
    let args = [
        "scene",
        "cornell-box",
        "--glb",
        "--out",
        dir.to_str().unwrap(),
    ];
    let o = run(&args);
    let e = stderr(&o);
    assert!(!o.status.success(), "{e}");
    assert!(e.contains("cornell-box.glb") && e.contains("folder"), "{e}");
    let left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|f| f.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(
        left,
        ["cornell-box.glb"],
        "a partial set was left: {left:?}"
    );
    std::fs::remove_dir(dir.join("cornell-box.glb")).unwrap();
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    for ext in ["obj", "mtl", "camera.json", "glb"] {
        assert!(dir.join(format!("cornell-box.{ext}")).is_file(), "{ext}");
    }
}

#[test]
fn scene_export_round_trips() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("scene");
    let o = run(&["scene", "cornell-box", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cam = dir.join("cornell-box.camera.json");
    assert!(cam.exists());
    let a = t.path().join("a");
    let b = t.path().join("b");
    // The ray-cast corrections are off: their rays respond to the last digit of the OBJ's
    // rounded coordinates (2e-4 on a group mean), and this test is about the geometry.
    let oa = run(&[
        "render",
        "cornell-box",
        "--gather-corrections",
        "0",
        "--out",
        a.to_str().unwrap(),
        "--patch-size",
        "0.08",
        "--width",
        "16",
        "--height",
        "16",
    ]);
    let ob = run(&[
        "render",
        dir.join("cornell-box.obj").to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--gather-corrections",
        "0",
        "--out",
        b.to_str().unwrap(),
        "--patch-size",
        "0.08",
        "--width",
        "16",
        "--height",
        "16",
    ]);
    assert!(
        oa.status.success() && ob.status.success(),
        "{} {}",
        stderr(&oa),
        stderr(&ob)
    );
    let ra: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("cornell-box.json")).unwrap())
            .unwrap();
    let rb: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("cornell-box.json")).unwrap())
            .unwrap();
    assert_eq!(ra["patches"], rb["patches"]);
    for (ga, gb) in ra["groups"]
        .as_array()
        .unwrap()
        .iter()
        .zip(rb["groups"].as_array().unwrap())
    {
        assert_eq!(ga["name"], gb["name"]);
        for c in 0..3 {
            let (x, y) = (
                ga["radiosity"][c].as_f64().unwrap(),
                gb["radiosity"][c].as_f64().unwrap(),
            );
            assert!(
                (x - y).abs() <= 1e-4 * x.abs().max(1e-9),
                "{}: {x} vs {y}",
                ga["name"]
            );
        }
    }
}

#[test]
fn missing_file() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&["render", "nope.obj", "--out", out.to_str().unwrap()]);
    assert_fails(&o, "nope.obj", &out);
}

#[test]
fn unsupported_format() {
    let t = tempfile::tempdir().unwrap();
    let p = write(t.path(), "scene.fbx", "binary junk");
    let out = t.path().join("out");
    render_fails(p.to_str().unwrap(), "unsupported scene format", &out);
}

#[test]
fn nan_vertex_names_the_line() {
    let t = tempfile::tempdir().unwrap();
    let p = write(
        t.path(),
        "bad.obj",
        "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n",
    );
    let out = t.path().join("out");
    render_fails(p.to_str().unwrap(), "bad.obj:3", &out);
}

#[test]
fn face_with_missing_vertex_names_the_line() {
    let t = tempfile::tempdir().unwrap();
    let p = write(t.path(), "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
    let out = t.path().join("out");
    render_fails(p.to_str().unwrap(), "bad.obj:4", &out);
}

#[test]
fn truncated_or_empty_file() {
    let t = tempfile::tempdir().unwrap();
    let p = write(t.path(), "empty.obj", "# nothing\nv 0 0");
    let out = t.path().join("out");
    render_fails(p.to_str().unwrap(), "empty.obj:2", &out);
}

#[test]
fn reflectance_of_one_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let p = good_obj(t.path(), "1.0 0.5 0.5", "10 10 10");
    let out = t.path().join("out");
    render_fails(p.to_str().unwrap(), "must be below 1", &out);
}

#[test]
fn negative_emission_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let p = good_obj(t.path(), "0.5 0.5 0.5", "-1 2 2");
    let out = t.path().join("out");
    render_fails(p.to_str().unwrap(), "non-negative", &out);
}

#[test]
fn no_emitter_warns_and_gives_black() {
    let t = tempfile::tempdir().unwrap();
    let p = good_obj(t.path(), "0.5 0.5 0.5", "0 0 0");
    let out = t.path().join("out");
    let o = run(&[
        &[
            "render",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        QUICK,
    ]
    .concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("no emitter"), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("s.json")).unwrap()).unwrap();
    for g in r["groups"].as_array().unwrap() {
        assert_eq!(g["radiosity"][0].as_f64().unwrap(), 0.0);
    }
}

#[test]
fn degenerate_faces_and_missing_mtl_warn() {
    let t = tempfile::tempdir().unwrap();
    let p = write(
        t.path(),
        "d.obj",
        "mtllib missing.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 2 0 0\nf 1 4 3 2\nf 1 2 5\n",
    );
    let out = t.path().join("out");
    let o = run(&[
        &[
            "render",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        QUICK,
    ]
    .concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("zero-area"), "{e}");
    assert!(e.contains("MTL") || e.contains("no material"), "{e}");
}

#[test]
fn bad_camera_json_names_the_file() {
    let t = tempfile::tempdir().unwrap();
    let cam = write(t.path(), "cam.json", "{\"eye\": [0, 0, 0],\n \"look_at\": [0, 0, 1], \"up\": [0, 1, 0], \"fov_y_deg\": 400, \"width\": 8, \"height\": 8}");
    let out = t.path().join("out");
    assert_fails(
        &run(&[
            "render",
            "--camera",
            cam.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        "fov_y_deg",
        &out,
    );
    let cam = write(
        t.path(),
        "cam2.json",
        "{\"eye\": [0, 0, 0],\n \"look_at\": [0, 0",
    );
    assert_fails(
        &run(&[
            "render",
            "--camera",
            cam.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        "cam2.json:2",
        &out,
    );
}

#[test]
fn probe_off_the_surfaces_is_refused_when_it_must_be_on_one() {
    let t = tempfile::tempdir().unwrap();
    let probes = write(
        t.path(),
        "p.json",
        "[{\"name\": \"air\", \"p\": [0.2, 0.2, 0.2], \"n\": [0, 1, 0], \"surface\": true}]",
    );
    let out = t.path().join("out");
    assert_fails(
        &run(&[
            &[
                "render",
                "--probes",
                probes.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            QUICK,
        ]
        .concat()),
        "not on a front-facing surface",
        &out,
    );
}

#[test]
fn free_standing_probes_and_grids_are_measured_and_written() {
    let t = tempfile::tempdir().unwrap();
    let probes = write(
        t.path(),
        "p.json",
        "[{\"name\": \"air\", \"p\": [0.2, 0.2, 0.2], \"n\": [0, 1, 0]}]",
    );
    let grid = write(
        t.path(),
        "g.json",
        "[{\"name\": \"desk\", \"rectangle\": {\"corner\": [0.05, 0.45, 0.5], \"u\": [0.45, 0, 0], \"v\": [0, 0, -0.45]}, \"spacing\": 0.05}, {\"name\": \"floor\", \"group\": \"floor\", \"spacing\": 0.1}]",
    );
    let out = t.path().join("out");
    let o = run(&[
        &[
            "render",
            "--probes",
            probes.to_str().unwrap(),
            "--grid",
            grid.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        QUICK,
    ]
    .concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cornell-box.json")).unwrap())
            .unwrap();
    let p = &r["probes"][0];
    assert_eq!(p["surface"], false);
    assert!(p["radiosity"].is_null());
    assert!(p["irradiance_y"].as_f64().unwrap() > 0.0);
    for (k, name) in ["desk", "floor"].iter().enumerate() {
        let g = &r["grids"][k];
        assert_eq!(g["name"], *name);
        let (avg, min, max) = (
            g["e_avg"].as_f64().unwrap(),
            g["e_min"].as_f64().unwrap(),
            g["e_max"].as_f64().unwrap(),
        );
        // (Floor points under the blocks see only the blocks' insides: 0.)
        assert!(
            0.0 <= min && min <= avg && avg <= max && (min > 0.0) == (k == 0),
            "{g}"
        );
        for ext in ["csv", "json", "png"] {
            let f = out.join(format!("cornell-box-grid-{name}.{ext}"));
            assert!(f.is_file(), "{} missing", f.display());
        }
    }
    // 9 x 9 desk points: a header and 81 rows.
    let csv = std::fs::read_to_string(out.join("cornell-box-grid-desk.csv")).unwrap();
    assert_eq!(csv.lines().count(), 82);
    assert_eq!(r["grids"][0]["points"], 81);
    let png = image::open(out.join("cornell-box-grid-desk.png")).unwrap();
    assert!(png.width() > 300 && png.height() > 150);
    // A grid naming no group of the scene is refused before anything is written.
    let bad = write(
        t.path(),
        "bad.json",
        "{\"name\": \"x\", \"group\": \"nowhere\", \"spacing\": 0.1}",
    );
    let out2 = t.path().join("out2");
    assert_fails(
        &run(&[
            &[
                "render",
                "--grid",
                bad.to_str().unwrap(),
                "--out",
                out2.to_str().unwrap(),
            ],
            QUICK,
        ]
        .concat()),
        "no group 'nowhere'",
        &out2,
    );
}

#[test]
fn the_library_defaults_are_the_cli_defaults_in_the_report() {
    // The report echoes the settings: a run with no flags but the image size must report
    // `Settings::default()` with only those two fields changed.
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[
        "render",
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cornell-box.json")).unwrap())
            .unwrap();
    let mut want = radiosity::settings::Settings::default();
    want.render.width = Some(8);
    want.render.height = Some(8);
    want.render.spp = 1;
    assert_eq!(report["settings"], serde_json::to_value(&want).unwrap());
    assert_eq!(report["settings"]["solver"]["method"], "hierarchical");
}

#[test]
fn a_converged_solver_does_not_warn_about_its_tolerance() {
    // Gauss-Seidel at --tolerance 1e-3 stops below 1e-3; it used to be compared with the
    // hierarchical solver's sweep tolerance (1e-4) and warned that it had not converged.
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[
        "render",
        "--solver",
        "gauss-seidel",
        "--tolerance",
        "1e-3",
        "--patches",
        "200",
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("above the tolerance"),
        "{}",
        stderr(&o)
    );
    // It still warns when a solver really stops early.
    let o = run(&[
        "render",
        "--solver",
        "gauss-seidel",
        "--tolerance",
        "1e-6",
        "--max-iterations",
        "2",
        "--patches",
        "200",
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("above the tolerance 1.0e-6"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn library_messages_name_the_flags() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[
        "render",
        "--solver",
        "hierarchical",
        "--tolerance",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_fails(&o, "--tolerance 0 must be in (0, 1)", &out);
    assert!(!stderr(&o).contains('`'), "{}", stderr(&o));
}

#[test]
fn matrix_over_budget_names_the_solver_to_use() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    assert_fails(
        &run(&[
            "render",
            "--solver",
            "gauss-seidel",
            "--patches",
            "2000",
            "--memory-budget",
            "1M",
            "--out",
            out.to_str().unwrap(),
        ]),
        "--solver shooting",
        &out,
    );
}

#[test]
fn bad_settings_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    assert_fails(
        &run(&["render", "--patch-size=-1", "--out", out.to_str().unwrap()]),
        "--patch-size -1",
        &out,
    );
    assert_fails(
        &run(&["render", "--tolerance", "2", "--out", out.to_str().unwrap()]),
        "tolerance",
        &out,
    );
    assert_fails(
        &run(&["render", "--threads", "0", "--out", out.to_str().unwrap()]),
        "--threads",
        &out,
    );
    assert_fails(
        &run(&[
            "render",
            "--cache-accuracy",
            "NaN",
            "--out",
            out.to_str().unwrap(),
        ]),
        "--cache-accuracy",
        &out,
    );
}

#[test]
fn warnings_during_a_stage_reach_stderr_without_a_terminal() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[
        "render",
        "--solver",
        "gauss-seidel",
        "--patches",
        "5",
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("patch budget 5 is below"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn texture_is_averaged_over_each_patch() {
    // A 2 x 1 texture (white | black) on a unit quad split into two patches: the left patch
    // reflects Kd, the right one nothing; a missing texture only warns.
    let t = tempfile::tempdir().unwrap();
    let dir = t.path();
    std::fs::write(
        dir.join("tex.ppm"),
        [b"P6\n2 1\n255\n".as_slice(), &[255, 255, 255, 0, 0, 0]].concat(),
    )
    .unwrap();
    write(dir, "t.mtl", "newmtl tex\nKd 0.8 0.8 0.8\nmap_Kd tex.ppm\nnewmtl lamp\nKd 0 0 0\nKe 5 5 5\nnewmtl gone\nKd 0.5 0.5 0.5\nmap_Kd nowhere.png\n");
    write(
        dir,
        "t.obj",
        "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         o left_right\nusemtl tex\nf 1/1 4/4 3/3 2/2\n\
         o lamp\nusemtl lamp\nv 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\nf 5 6 7 8\n\
         o other\nusemtl gone\nv 0 0 2\nv 1 0 2\nv 1 0 3\nf 9 11 10\n",
    );
    let out = dir.join("out");
    let probes = write(dir, "p.json", "[{\"name\": \"white half\", \"p\": [0.25, 0, 0.5], \"n\": [0, 1, 0]}, {\"name\": \"black half\", \"p\": [0.75, 0, 0.5], \"n\": [0, 1, 0]}]");
    // The ray-cast corrections are off: their sampling noise makes the two halves'
    // irradiance differ by a few per cent, and this test is about the texture's mean.
    let o = run(&[
        "render",
        dir.join("t.obj").to_str().unwrap(),
        "--gather-corrections",
        "0",
        "--patch-size",
        "0.5",
        "--display",
        "flat",
        "--probes",
        probes.to_str().unwrap(),
        "--width",
        "8",
        "--height",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("nowhere.png"),
        "missing texture warns: {}",
        stderr(&o)
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("t.json")).unwrap()).unwrap();
    let g = r["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == "left_right")
        .unwrap();
    let (b, e) = (
        g["radiosity"][0].as_f64().unwrap(),
        g["irradiance"][0].as_f64().unwrap(),
    );
    // Mean reflectance over the group is 0.8 * (1 + 0) / 2 = 0.4 (the two halves get the same
    // irradiance by symmetry).
    assert!((b / e - 0.4).abs() < 0.01, "B/E = {}", b / e);
}

#[test]
fn extra_cameras_render_from_the_same_solution() {
    // The same camera as the main view must give the same pixels (the solution is
    // view-independent and reused), and a second camera gets its own image and timing.
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let same = write(
        t.path(),
        "same.json",
        r#"{"eye": [0.278, 0.273, -0.8], "look_at": [0.278, 0.273, 0.0], "up": [0, 1, 0], "fov_y_deg": 39.3077, "width": 24, "height": 24}"#,
    );
    let other = write(
        t.path(),
        "other.json",
        r#"{"eye": [0.1, 0.4, 0.2], "look_at": [0.4, 0.1, 0.5], "up": [0, 1, 0], "fov_y_deg": 60, "width": 24, "height": 24}"#,
    );
    let o = run(&[
        &[
            "render",
            "--out",
            out.to_str().unwrap(),
            "--extra-camera",
            same.to_str().unwrap(),
            "--extra-camera",
            other.to_str().unwrap(),
        ],
        QUICK,
    ]
    .concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let main = std::fs::read(out.join("cornell-box.exr")).unwrap();
    assert_eq!(
        main,
        std::fs::read(out.join("cornell-box-view2.exr")).unwrap()
    );
    assert_ne!(
        main,
        std::fs::read(out.join("cornell-box-view3.exr")).unwrap()
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cornell-box.json")).unwrap())
            .unwrap();
    let views = r["extra_views"].as_array().unwrap();
    assert_eq!(views.len(), 2);
    assert!(views.iter().all(|v| v["render_s"].as_f64().unwrap() > 0.0));
}

#[test]
fn compare_measures_against_a_reference_and_its_noisy_halves() {
    let t = tempfile::tempdir().unwrap();
    let render = |name: &str, seed: &str, size: &str| {
        let out = t.path().join(name);
        let o = run(&[
            "render",
            "--patches",
            "120",
            "--width",
            size,
            "--height",
            size,
            "--spp",
            "1",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        out.join("cornell-box.exr").to_str().unwrap().to_string()
    };
    let (a, b, c) = (
        render("a", "1", "24"),
        render("b", "2", "24"),
        render("c", "3", "24"),
    );
    let small = render("small", "1", "16");
    let o = run(&["compare", &a, &b]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(text.contains("relative RMSE"), "{text}");
    // Against two halves: the noise-subtracted error is below the raw one.
    let o = run(&["compare", &a, &b, "--noise", &c]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let json: serde_json::Value =
        serde_json::from_str(text.lines().find(|l| l.starts_with('{')).unwrap()).unwrap();
    let (corrected, raw) = (
        json["relative_rmse"].as_f64().unwrap(),
        json["relative_rmse_raw"].as_f64().unwrap(),
    );
    assert!(
        corrected < raw && json["reference_noise"].as_f64().unwrap() > 0.0,
        "{json}"
    );
    // Bad input: sizes that differ, a missing file; each named, non-zero exit.
    for args in [
        vec!["compare", a.as_str(), small.as_str()],
        vec!["compare", a.as_str(), b.as_str(), "--noise", small.as_str()],
        vec!["compare", a.as_str(), small.as_str(), "--noise", c.as_str()],
    ] {
        let o = run(&args);
        assert!(!o.status.success());
        assert!(
            stderr(&o).contains("24x24") && stderr(&o).contains("16x16"),
            "{}",
            stderr(&o)
        );
        assert!(
            stderr(&o).contains(small.as_str()),
            "names the odd file: {}",
            stderr(&o)
        );
    }
    let o = run(&["compare", "/nonexistent/x.exr", &a]);
    assert!(
        !o.status.success() && stderr(&o).contains("/nonexistent/x.exr"),
        "{}",
        stderr(&o)
    );
}

/// The outputs of a run are a set: when one cannot be written (NAME.glb blocked by a folder),
/// none is replaced, and no staging file or lock is left behind.
#[test]
fn a_failed_write_replaces_no_output() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let args = |out: &Path| {
        let mut v: Vec<String> = ["render", "--solver", "gauss-seidel", "--out"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.push(out.to_str().unwrap().to_string());
        v.extend(QUICK.iter().map(|s| s.to_string()));
        v
    };
    let first = bin().args(args(&out)).output().unwrap();
    assert!(first.status.success(), "{}", stderr(&first));
    let png = std::fs::read(out.join("cornell-box.png")).unwrap();
    std::fs::remove_file(out.join("cornell-box.glb")).unwrap();
    std::fs::create_dir(out.join("cornell-box.glb")).unwrap();
    // Another seed: different pixels, so a replaced PNG would show.
    let mut a = args(&out);
    a.extend(["--seed".to_string(), "7".to_string()]);
    let second = bin().args(&a).output().unwrap();
    assert!(
        !second.status.success(),
        "the blocked .glb must fail the run"
    );
    assert!(
        stderr(&second).contains("cornell-box.glb"),
        "{}",
        stderr(&second)
    );
    assert_eq!(
        std::fs::read(out.join("cornell-box.png")).unwrap(),
        png,
        "PNG was replaced"
    );
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "cornell-box.exr",
            "cornell-box.glb",
            "cornell-box.json",
            "cornell-box.png"
        ],
        "staging files or the lock were left behind"
    );
}

/// A folder another run is writing into, and one that cannot be written, are refused before
/// any work starts.
#[test]
fn the_output_folder_is_checked_before_any_work() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    std::fs::create_dir(&out).unwrap();
    // This test process is alive: its id in the lock means a run in progress.
    std::fs::write(out.join(".radiosity.lock"), std::process::id().to_string()).unwrap();
    let o = run(&[&["render", "--out", out.to_str().unwrap()], QUICK].concat());
    assert!(!o.status.success());
    assert!(stderr(&o).contains("another run"), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("patches,"),
        "it solved first: {}",
        stderr(&o)
    );
    std::fs::remove_file(out.join(".radiosity.lock")).unwrap();
    let file = t.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let o = run(&[&["render", "--out", file.to_str().unwrap()], QUICK].concat());
    assert!(!o.status.success());
    assert!(stderr(&o).contains("a-file"), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("patches,"),
        "it solved first: {}",
        stderr(&o)
    );
}

/// SIGTERM while the run is busy: no staging file or lock stays in the folder.
#[cfg(unix)]
#[test]
fn an_interrupted_run_leaves_no_partial_files() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let mut child = bin()
        .args([
            "render",
            "--out",
            out.to_str().unwrap(),
            "--width",
            "400",
            "--height",
            "400",
            "--spp",
            "64",
        ])
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the run holds its lock (it takes it before solving), then interrupt it.
    let lock = out.join(".radiosity.lock");
    let start = std::time::Instant::now();
    while !lock.exists() && start.elapsed().as_secs() < 30 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(lock.exists(), "the run never took its lock");
    std::thread::sleep(std::time::Duration::from_millis(300));
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    assert!(!status.success());
    let left: Vec<String> = std::fs::read_dir(&out)
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().to_string())
                .collect()
        })
        .unwrap_or_default();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn an_input_in_the_output_folder_is_not_overwritten() {
    // A glTF input in the output folder, with an extension the run writes: refused before it
    // could be replaced (a baked scene.glb rendered again into its own folder).
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let input = write(&out, "scene.glb", "not really a glb");
    let o = run(&[
        "render",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--width",
        "8",
        "--height",
        "8",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("choose another --out"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read_to_string(&input).unwrap(), "not really a glb");
}

/// A scene lit only by a luminaire file: `--luminaires` and a `.json` among the scene files
/// give the same run (the scene keeps its name with the flag); the report's emitted power is
/// the luminaire's flux; bad luminaire files are refused naming the file and the entry or line.
#[test]
fn luminaire_files_light_the_scene_and_bad_ones_are_named() {
    let t = tempfile::tempdir().unwrap();
    // The floor only (Ke 0 on the lamp quad): light comes from the bulb.
    let scene = good_obj(t.path(), "0.5 0.5 0.5", "0 0 0");
    let lights = write(
        t.path(),
        "lights.json",
        r#"[{"name": "bulb", "position": [0.5, 0.5, 0.5], "lumens": 683}]"#,
    );
    let out = t.path().join("out");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--luminaires",
        lights.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(QUICK);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("no emitter"), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("s.json")).unwrap()).unwrap();
    // 683 lm at 683 lm/W: 1 W per channel.
    let emitted = report["energy"]["emitted_w"][1].as_f64().unwrap();
    assert!((emitted - 1.0).abs() < 1e-9, "{emitted}");
    // As a scene file, merged with the OBJ.
    let out2 = t.path().join("out2");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        lights.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ];
    args.extend(QUICK);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));

    for (name, text, needle) in [
        (
            "syntax.json",
            "[{\"position\": [0, 1, 0],\n \"lumens\": }]",
            "syntax.json:2",
        ),
        (
            "entry.json",
            r#"[{"position": [0, 1, 0], "lumens": 1}, {"name": "spot", "type": "spot", "position": [0, 1, 0], "intensity": 1}]"#,
            "luminaire 'spot' (entry 2)",
        ),
        (
            "ies.json",
            r#"[{"type": "ies", "position": [0, 1, 0], "file": "nowhere.ies"}]"#,
            "nowhere.ies",
        ),
    ] {
        let bad = write(t.path(), name, text);
        let out = t.path().join(format!("out-{name}"));
        assert_fails(
            &run(&[
                "render",
                scene.to_str().unwrap(),
                "--luminaires",
                bad.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ]),
            needle,
            &out,
        );
    }
}

#[test]
fn bake_writes_a_lightmapped_gltf_and_refuses_what_it_cannot_bake() {
    let t = tempfile::tempdir().unwrap();
    let scene_dir = t.path().join("scene");
    let o = run(&[
        "scene",
        "cornell-box",
        "--glb",
        "--out",
        scene_dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let glb = scene_dir.join("cornell-box.glb");
    assert!(glb.is_file());
    let out = t.path().join("baked");
    let o = run(&[
        "bake",
        glb.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--lightmap-size",
        "48",
        "--bake-accuracy",
        "0.1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "cornell-box.glb",
        "cornell-box-unlit.glb",
        "cornell-box-lightmap.exr",
        "cornell-box-lightmap.png",
        "cornell-box.json",
        "cornell-box-bake.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("cornell-box-bake.json")).unwrap()).unwrap();
    assert!(
        report["stats"]["texels"].as_u64().unwrap() > 500,
        "{report}"
    );
    assert!(report["png_scale"].as_f64().unwrap() > 0.0);
    khronos::validate(&out.join("cornell-box.glb"));
    // The unlit fallback: valid, every material unlit with the baked texture on TEXCOORD_1.
    let unlit = out.join("cornell-box-unlit.glb");
    khronos::validate(&unlit);
    // The GLB's JSON chunk: 12-byte header, then the chunk's length, type and bytes.
    let bytes = std::fs::read(&unlit).unwrap();
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + len]).unwrap();
    let materials = doc["materials"].as_array().unwrap();
    assert!(materials.len() >= 4, "{doc}");
    for m in materials {
        assert!(m["extensions"]["KHR_materials_unlit"].is_object(), "{m}");
        let t = &m["pbrMetallicRoughness"]["baseColorTexture"];
        assert_eq!(t["texCoord"], 1, "{m}");
    }
    assert_eq!(
        report["unlit"]["file"].as_str(),
        Some("cornell-box-unlit.glb")
    );
    // A vertex bake: the input's own vertices get _IRRADIANCE; no lightmap files.
    let vout = t.path().join("vertex");
    let o = run(&[
        "bake",
        glb.to_str().unwrap(),
        "--out",
        vout.to_str().unwrap(),
        "--bake",
        "vertex",
        "--bake-accuracy",
        "0.1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(vout.join("cornell-box.glb").is_file());
    assert!(!vout.join("cornell-box-lightmap.png").exists());
    // Its unlit fallback carries the light in COLOR_0.
    assert!(vout.join("cornell-box-unlit.glb").is_file());
    for f in ["cornell-box.glb", "cornell-box-unlit.glb"] {
        khronos::validate(&vout.join(f));
    }
    let bytes = std::fs::read(vout.join("cornell-box-unlit.glb")).unwrap();
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + len]).unwrap();
    for mesh in doc["meshes"].as_array().unwrap() {
        for p in mesh["primitives"].as_array().unwrap() {
            assert!(p["attributes"].get("COLOR_0").is_some(), "COLOR_0: {p}");
            let m = &doc["materials"][p["material"].as_u64().unwrap() as usize];
            assert!(
                m.pointer("/extensions/KHR_materials_unlit").is_some(),
                "{m}"
            );
        }
    }
    // An OBJ (here a small room) is written as a glTF and that is lightmapped: a valid
    // NAME.glb with the lightmap, named after the OBJ.
    let obj_dir = t.path().join("obj");
    std::fs::create_dir_all(&obj_dir).unwrap();
    let obj = good_obj(&obj_dir, "0.5 0.5 0.5", "5 5 5");
    let oout = t.path().join("from-obj");
    let o = run(&[
        "bake",
        obj.to_str().unwrap(),
        "--out",
        oout.to_str().unwrap(),
        "--lightmap-size",
        "32",
        "--bake-accuracy",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stem = obj.file_stem().unwrap().to_str().unwrap();
    let baked = oout.join(format!("{stem}.glb"));
    assert!(oout.join(format!("{stem}-lightmap.exr")).is_file());
    khronos::validate(&baked);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(oout.join(format!("{stem}-bake.json"))).unwrap())
            .unwrap();
    assert!(
        report["stats"]["texels"].as_u64().unwrap() > 100,
        "{report}"
    );
    // Without a scene, the built-in Cornell box is baked, as `radiosity render` renders it.
    let dout = t.path().join("default");
    let o = run(&[
        "bake",
        "--out",
        dout.to_str().unwrap(),
        "--lightmap-size",
        "32",
        "--bake-accuracy",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dout.join("cornell-box.glb").is_file());
    assert!(dout.join("cornell-box-lightmap.png").is_file());
    // A fixed density with a page size: as many pages as needed, a PNG and an EXR each.
    let pout = t.path().join("paged");
    let o = run(&[
        "bake",
        glb.to_str().unwrap(),
        "--out",
        pout.to_str().unwrap(),
        "--texel-size",
        "0.04",
        "--lightmap-size",
        "32",
        "--bake-accuracy",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(pout.join("cornell-box-bake.json")).unwrap())
            .unwrap();
    let pages = report["pages"].as_u64().unwrap();
    assert!(pages >= 2, "{report}");
    assert_eq!(report["height"], 32, "{report}");
    assert!(stderr(&o).contains(&format!("lightmap {pages} pages of 32 x 32")));
    for p in 0..pages {
        for ext in ["png", "exr"] {
            let f = pout.join(format!("cornell-box-lightmap-{p}.{ext}"));
            assert!(f.is_file(), "{} missing", f.display());
        }
        let png = image::open(pout.join(format!("cornell-box-lightmap-{p}.png"))).unwrap();
        assert_eq!((png.width(), png.height()), (32, 32));
    }
    assert!(!pout.join("cornell-box-lightmap.png").exists());
    assert!(!pout
        .join(format!("cornell-box-lightmap-{pages}.png"))
        .exists());
    for f in ["cornell-box.glb", "cornell-box-unlit.glb"] {
        khronos::validate(&pout.join(f));
    }
    let none = t.path().join("none");
    // A bad setting names its flag.
    assert_fails(
        &run(&[
            "bake",
            glb.to_str().unwrap(),
            "--out",
            none.to_str().unwrap(),
            "--texel-size",
            "-1",
        ]),
        "--texel-size",
        &none,
    );
}
