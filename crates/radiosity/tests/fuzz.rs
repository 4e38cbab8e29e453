//! Fuzzing in the normal test suite (issue 15): random and mutated OBJ + MTL text, mutations
//! of a small valid Mitsuba scene, camera JSON and probe JSON. Every input must give `Ok` or
//! `Err`, never a panic or a hang.
//!
//! Each harness is deterministic (a fixed proptest seed) and bounded: a fixed number of cases,
//! and a time budget after which the remaining cases pass without running, so that
//! `cargo test --release` spends a few seconds here. Longer runs: `FUZZ_CASES=100000
//! FUZZ_SECONDS=600 cargo test --release -p radiosity --test fuzz` (and `FUZZ_SEED=N` for other
//! inputs). What the fuzzers found is in `tests/corpus/` (run by `tests/corpus.rs`).

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use radiosity::scene::mitsuba::load_mitsuba;
use radiosity::scene::obj::load_obj;
use radiosity::scene::Camera;
use radiosity::settings::{ProbeSpec, Settings};
use std::path::Path;
use std::time::{Duration, Instant};

fn env_or(key: &str, default: u64) -> u64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Runs `test` on `cases` inputs from `strategy` (deterministic), skipping what is left once
/// `seconds` have passed.
fn fuzz<S: Strategy>(
    name: &str,
    cases: u32,
    seconds: f64,
    strategy: S,
    test: impl Fn(S::Value) -> Result<(), TestCaseError>,
) where
    S::Value: std::fmt::Debug,
{
    let cases = env_or("FUZZ_CASES", cases as u64) as u32;
    let budget = Duration::from_secs_f64(env_or("FUZZ_SECONDS", 0) as f64)
        .max(Duration::from_secs_f64(seconds));
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 2000,
        ..Config::default()
    };
    let mut seed = [0u8; 32];
    seed[..8].copy_from_slice(&env_or("FUZZ_SEED", 15).to_le_bytes());
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &seed);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let start = Instant::now();
    let ran = std::cell::Cell::new(0u32);
    let result = runner.run(&strategy, |v| {
        if start.elapsed() > budget {
            return Ok(());
        }
        ran.set(ran.get() + 1);
        test(v)
    });
    eprintln!(
        "{name}: {} of {cases} cases in {:.1} s",
        ran.get(),
        start.elapsed().as_secs_f64()
    );
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
}

/// Numbers as a careless or hostile file writes them.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (-3.0f64..3.0).prop_map(|x| format!("{x}")),
        1 => any::<f32>().prop_map(|x| format!("{x:e}")),
        2 => prop::sample::select(vec![
            "0", "1", "-1", "0.5", "-0", "1e38", "3e38", "-3e38", "1e-300", "1e400", "nan", "inf",
            "-inf", "", "x", "1,2", "0x10", "1e", ".", "99999999999999999999",
        ])
        .prop_map(str::to_string),
    ]
}

fn index() -> impl Strategy<Value = String> {
    let i = prop_oneof![4 => (-6i64..12).prop_map(|i| i.to_string()), 1 => Just("0".to_string()), 1 => Just("x".to_string()), 1 => Just("99999999999999999999".to_string())];
    (
        i.clone(),
        prop::option::of(i.clone()),
        prop::option::of(i),
        0..4u8,
    )
        .prop_map(|(v, t, n, form)| match form {
            0 => v,
            1 => format!("{v}/{}", t.unwrap_or_default()),
            2 => format!("{v}//{}", n.unwrap_or_default()),
            _ => format!("{v}/{}/{}", t.unwrap_or_default(), n.unwrap_or_default()),
        })
}

fn garbage() -> impl Strategy<Value = String> {
    "[ -~\u{feff}\u{e9}\t]{0,24}"
}

fn obj_line() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => prop::collection::vec(number(), 2..5).prop_map(|v| format!("v {}", v.join(" "))),
        1 => prop::collection::vec(number(), 1..4).prop_map(|v| format!("vt {}", v.join(" "))),
        1 => prop::collection::vec(number(), 3..4).prop_map(|v| format!("vn {}", v.join(" "))),
        5 => prop::collection::vec(index(), 0..7).prop_map(|v| format!("f {}", v.join(" "))),
        1 => prop::collection::vec(index(), 0..3).prop_map(|v| format!("l {}", v.join(" "))),
        1 => garbage().prop_map(|n| format!("o {n}")),
        1 => garbage().prop_map(|n| format!("g {n}")),
        2 => (0..4u8).prop_map(|m| format!("usemtl m{m}")),
        1 => Just("mtllib s.mtl".to_string()),
        1 => prop::sample::select(vec!["mtllib missing.mtl", "mtllib", "usemtl", "s 1", "#", "\\"]).prop_map(str::to_string),
        1 => garbage(),
    ]
}

fn mtl_line() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => (0..4u8).prop_map(|m| format!("newmtl m{m}")),
        3 => prop::collection::vec(number(), 0..4).prop_map(|v| format!("Kd {}", v.join(" "))),
        2 => prop::collection::vec(number(), 0..4).prop_map(|v| format!("Ke {}", v.join(" "))),
        1 => prop::sample::select(vec!["map_Kd missing.png", "map_Kd", "map_Kd tex.ppm", "Ns 10", "d 0.5", "newmtl"]).prop_map(str::to_string),
        1 => garbage(),
    ]
}

/// A file of `lines`, maybe with a byte-order mark and CRLF line ends.
fn file(lines: impl Strategy<Value = String>, max: usize) -> impl Strategy<Value = String> {
    (
        prop::collection::vec(lines, 0..max),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(l, bom, crlf)| {
            let sep = if crlf { "\r\n" } else { "\n" };
            format!("{}{}", if bom { "\u{feff}" } else { "" }, l.join(sep))
        })
}

/// A 2 x 2 texture (binary PPM) for `map_Kd tex.ppm`.
const PPM: &[u8] = b"P6\n2 2\n255\n\x80\x80\x80\xff\x00\x00\x00\xff\x00\x00\x00\xff";

#[test]
fn fuzz_obj_and_mtl() {
    let t = tempfile::tempdir().unwrap();
    std::fs::write(t.path().join("tex.ppm"), PPM).unwrap();
    let (obj, mtl) = (t.path().join("s.obj"), t.path().join("s.mtl"));
    fuzz(
        "obj+mtl",
        3000,
        4.0,
        (file(obj_line(), 40), file(mtl_line(), 12)),
        |(o, m)| {
            std::fs::write(&obj, &o).unwrap();
            std::fs::write(&mtl, &m).unwrap();
            if let Ok((scene, _)) = load_obj(&obj) {
                if let Ok((scene, _)) = scene.validate() {
                    prop_assert!(scene.polygons.iter().all(|p| p.vertices.len() >= 3));
                }
            }
            Ok(())
        },
    );
}

/// A small valid Mitsuba scene that uses most of what the reader knows.
const SCENE: &str = r#"<scene version="3.0.0">
<sensor type="perspective">
<float name="fov" value="45"/>
<string name="fov_axis" value="x"/>
<transform name="to_world">
<lookat origin="0.5, 0.5, 3" target="0.5, 0.5, 0" up="0, 1, 0"/>
</transform>
<film type="hdrfilm">
<integer name="width" value="64"/>
<integer name="height" value="48"/>
</film>
</sensor>
<bsdf type="twosided" id="white">
<bsdf type="diffuse">
<rgb name="reflectance" value="0.7, 0.7, 0.7"/>
</bsdf>
</bsdf>
<bsdf type="plastic" id="tex">
<texture type="bitmap" name="diffuse_reflectance">
<string name="filename" value="tex.ppm"/>
</texture>
</bsdf>
<bsdf type="dielectric" id="glass"/>
<emitter type="area" id="lamp">
<rgb name="radiance" value="10, 10, 10"/>
</emitter>
<shape type="obj">
<string name="filename" value="quad.obj"/>
<transform name="to_world">
<scale value="2"/>
<rotate x="1" angle="90"/>
<translate x="0" y="1" z="0"/>
<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>
</transform>
<ref id="white"/>
</shape>
<shape type="obj">
<string name="filename" value="quad.obj"/>
<ref id="tex"/>
<ref id="lamp"/>
</shape>
<shape type="obj">
<string name="filename" value="quad.obj"/>
<bsdf type="diffuse"><float name="reflectance" value="0.3"/></bsdf>
<emitter type="area"><spectrum name="radiance" value="1"/></emitter>
</shape>
</scene>
"#;

#[derive(Clone, Debug)]
enum Edit {
    /// Replace the value of the k-th attribute.
    Value(usize, String),
    /// Remove the k-th attribute.
    DropAttribute(usize),
    /// Remove, repeat or wrap in a two-sided BSDF the k-th line.
    DropLine(usize),
    RepeatLine(usize),
    Wrap(usize),
    /// Insert a fragment before the k-th line.
    Insert(usize, String),
}

/// `(name start, value start, value end)` of every attribute of `text`.
fn attributes(text: &str) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(i) = text[from..].find("=\"") {
        let v = from + i + 2;
        let Some(len) = text[v..].find('"') else {
            break;
        };
        let name = text[..from + i]
            .rfind(|c: char| c.is_whitespace())
            .map_or(from + i, |s| s + 1);
        out.push((name, v, v + len));
        from = v + len + 1;
    }
    out
}

fn apply(text: &str, edit: &Edit) -> String {
    let attrs = attributes(text);
    let lines: Vec<&str> = text.lines().collect();
    let line = |k: usize| k % lines.len().max(1);
    match edit {
        Edit::Value(k, v) if !attrs.is_empty() => {
            let (_, a, b) = attrs[k % attrs.len()];
            format!("{}{v}{}", &text[..a], &text[b..])
        }
        Edit::DropAttribute(k) if !attrs.is_empty() => {
            let (n, _, b) = attrs[k % attrs.len()];
            format!("{}{}", &text[..n], &text[b + 1..])
        }
        Edit::DropLine(k) if !lines.is_empty() => {
            let mut l = lines.clone();
            l.remove(line(*k));
            l.join("\n")
        }
        Edit::RepeatLine(k) if !lines.is_empty() => {
            let mut l = lines.clone();
            let i = line(*k);
            l.insert(i, lines[i]);
            l.join("\n")
        }
        Edit::Wrap(k) if !lines.is_empty() => {
            let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
            let i = line(*k);
            l[i] = format!("<bsdf type=\"twosided\">{}</bsdf>", l[i]);
            l.join("\n")
        }
        Edit::Insert(k, s) => {
            let mut l: Vec<&str> = lines.clone();
            l.insert(line(*k).min(l.len()), s);
            l.join("\n")
        }
        _ => text.to_string(),
    }
}

fn edit() -> impl Strategy<Value = Edit> {
    let fragment = prop::sample::select(vec![
        r#"<ref id="white"/>"#,
        r#"<ref id="nothing"/>"#,
        r#"<bsdf type="twosided" id="white"><ref id="white"/></bsdf>"#,
        r#"<bsdf type="twosided" id="a"><ref id="b"/></bsdf><bsdf type="twosided" id="b"><ref id="a"/></bsdf>"#,
        r#"<translate value="1 2"/>"#,
        r#"<scale value=""/>"#,
        r#"<scale value="1e200"/>"#,
        r#"<matrix value="nan 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"/>"#,
        r#"<lookat origin="0 0 0" target="0 0 0"/>"#,
        r#"<include filename="other.xml"/>"#,
        r#"<emitter type="point"/>"#,
        r#"<emitter type="envmap"><string name="filename" value="sky.exr"/></emitter>"#,
        r#"<shape type="obj"><string name="filename" value="quad.obj"/></shape>"#,
        r#"<shape type="obj"><string name="filename" value="missing.obj"/></shape>"#,
        r#"<shape type="sphere"/>"#,
        r#"<transform name="to_world"><scale value="0"/></transform>"#,
        r#"<film><integer name="width" value="100000"/></film>"#,
        r#"<sensor type="perspective"><float name="fov" value="180"/></sensor>"#,
        "</bsdf>",
        "<bsdf>",
        "<!-- comment -->",
        "&amp;",
        "<![CDATA[ x ]]>",
    ]);
    let value = prop_oneof![
        3 => number(),
        1 => prop::collection::vec(number(), 1..5).prop_map(|v| v.join(", ")),
        1 => garbage(),
        1 => prop::sample::select(vec!["white", "lamp", "tex", "glass", "twosided", "diffuse", "area", "quad.obj", "tex.ppm", "to_world", "y", "reflectance", "radiance", "width", "fov"]).prop_map(str::to_string),
    ];
    prop_oneof![
        4 => (any::<usize>(), value).prop_map(|(k, v)| Edit::Value(k, v)),
        2 => any::<usize>().prop_map(Edit::DropAttribute),
        2 => any::<usize>().prop_map(Edit::DropLine),
        1 => any::<usize>().prop_map(Edit::RepeatLine),
        1 => any::<usize>().prop_map(Edit::Wrap),
        2 => (any::<usize>(), fragment).prop_map(|(k, s)| Edit::Insert(k, s.to_string())),
    ]
}

fn setup_mitsuba(dir: &Path) {
    std::fs::write(
        dir.join("quad.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n",
    )
    .unwrap();
    std::fs::write(dir.join("tex.ppm"), PPM).unwrap();
}

#[test]
fn the_base_mitsuba_scene_is_valid() {
    let t = tempfile::tempdir().unwrap();
    setup_mitsuba(t.path());
    let p = t.path().join("scene.xml");
    std::fs::write(&p, SCENE).unwrap();
    let (scene, w) = load_mitsuba(&p).unwrap();
    assert_eq!(scene.polygons.len(), 3, "{w:?}");
    assert!(scene.camera.is_some());
    scene.validate().unwrap();
}

#[test]
fn fuzz_mitsuba_mutations() {
    let t = tempfile::tempdir().unwrap();
    setup_mitsuba(t.path());
    let p = t.path().join("scene.xml");
    fuzz(
        "mitsuba",
        3000,
        4.0,
        prop::collection::vec(edit(), 1..8),
        |edits| {
            let text = edits.iter().fold(SCENE.to_string(), |t, e| apply(&t, e));
            std::fs::write(&p, &text).unwrap();
            if let Ok((scene, _)) = load_mitsuba(&p) {
                if let Some(c) = &scene.camera {
                    prop_assert!(c.validate("camera").is_ok());
                }
                let _ = scene.validate();
            }
            Ok(())
        },
    );
}

/// Mutations of JSON text: numbers replaced, keys dropped, characters inserted or removed.
fn json_mutations(base: &'static str) -> impl Strategy<Value = String> {
    let token = prop_oneof![
        3 => number(),
        1 => prop::sample::select(vec!["null", "true", "[]", "{}", "\"x\"", "[1,2]", "[1,2,3,4]", "1e999", "-1", "4294967296", "0", ",", "]", "}", "\"eye\":[0,0,0]"]).prop_map(str::to_string),
        1 => garbage(),
    ];
    prop::collection::vec((any::<usize>(), 0..3u8, token), 1..6).prop_map(move |edits| {
        let mut s = base.to_string();
        for (k, op, tok) in edits {
            // Cut at char boundaries only.
            let cuts: Vec<usize> = s.char_indices().map(|(i, _)| i).chain([s.len()]).collect();
            let i = cuts[k % cuts.len()];
            match op {
                0 => {
                    // Replace the number (or word) that starts here.
                    let end = s[i..].find([',', ']', '}']).map_or(s.len(), |e| i + e);
                    s.replace_range(i..end, &tok);
                }
                1 => s.insert_str(i, &tok),
                _ => {
                    let j = cuts.iter().copied().find(|&c| c > i).unwrap_or(s.len());
                    s.replace_range(i..j, "");
                }
            }
        }
        s
    })
}

#[test]
fn fuzz_camera_json() {
    const CAMERA: &str = r#"{"eye":[0.5,0.5,3],"look_at":[0.5,0.5,0],"up":[0,1,0],"fov_y_deg":40,"width":64,"height":48}"#;
    assert!(Camera::from_json(CAMERA, "camera.json").is_ok());
    fuzz("camera", 20000, 3.0, json_mutations(CAMERA), |text| {
        if let Ok(cam) = Camera::from_json(&text, "camera.json") {
            // An accepted camera forms an image: finite rays through every corner.
            for (x, y) in [(0.0, 0.0), (cam.width as f64, cam.height as f64)] {
                let d = cam.ray_direction(x, y);
                prop_assert!(d.is_finite(), "{text}: ray {d}");
            }
        }
        Ok(())
    });
}

#[test]
fn fuzz_probe_json() {
    const PROBES: &str = r#"[{"name":"floor","p":[0.5,0,0.5],"n":[0,1,0]},{"name":"lamp","p":[0.5,1,0.5],"n":[0,-1,0]}]"#;
    let t = tempfile::tempdir().unwrap();
    std::fs::write(
        t.path().join("s.mtl"),
        "newmtl white\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0.5 0.5 0.5\nKe 1 1 1\n",
    )
    .unwrap();
    let obj = t.path().join("s.obj");
    std::fs::write(
        &obj,
        "mtllib s.mtl\no floor\nusemtl white\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n\
         o lamp\nusemtl light\nv 0.3 1 0.3\nv 0.7 1 0.3\nv 0.7 1 0.7\nv 0.3 1 0.7\nf 5 6 7 8\n",
    )
    .unwrap();
    let source = radiosity::pipeline::Source::Obj(obj);
    let run = |probes: Vec<ProbeSpec>| {
        let mut settings = Settings::default();
        settings.render.enabled = false;
        settings.probes = probes;
        radiosity::pipeline::run_source(&source, &settings, &|_| {})
    };
    let base: Vec<ProbeSpec> = serde_json::from_str(PROBES).unwrap();
    assert!(run(base).is_ok());
    fuzz("probes", 3000, 3.0, json_mutations(PROBES), |text| {
        if let Ok(probes) = serde_json::from_str::<Vec<ProbeSpec>>(&text) {
            if let Ok(o) = run(probes) {
                for p in &o.report.probes {
                    prop_assert!(p.irradiance.iter().all(|v| v.is_finite()), "{text}");
                }
            }
        }
        Ok(())
    });
}
