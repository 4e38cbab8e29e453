//! Small command-line refusals from issue 15: each says what is wrong once, at once.

use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radiosity"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn a_missing_scene_file_names_the_os_error_once() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[
        "render",
        "no-such-scene.obj",
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = stderr(&o);
    assert!(!o.status.success(), "{e}");
    assert!(e.contains("no-such-scene.obj"), "{e}");
    assert_eq!(e.matches("os error 2").count(), 1, "said once: {e}");
}

#[test]
fn a_negative_tolerance_is_a_value_refused_with_its_range() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = run(&[
        "render",
        "--tolerance",
        "-1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = stderr(&o);
    assert!(!o.status.success(), "{e}");
    assert!(!e.contains("unexpected argument"), "read as a value: {e}");
    assert!(e.contains("--tolerance") && e.contains("(0, 1)"), "{e}");
}

#[test]
fn too_many_threads_are_refused_at_once() {
    let start = std::time::Instant::now();
    let o = run(&["render", "--threads", "100000", "--out", "/nonexistent/out"]);
    let e = stderr(&o);
    assert!(!o.status.success(), "{e}");
    assert!(
        e.contains("100000 threads") && e.contains("from 1 to"),
        "{e}"
    );
    assert!(
        start.elapsed().as_secs_f64() < 5.0,
        "refused before starting threads"
    );
    let o = run(&["bench", "--threads", "100000"]);
    assert!(!o.status.success() && stderr(&o).contains("from 1 to"));
}

/// `--exposure` beyond 100 stops either way made a scale of infinity or 0 and exited 0 (a
/// white or black PNG, a null `exposure_scale`): refused at once, naming the flag and range.
#[test]
fn an_exposure_whose_scale_overflows_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    for ev in ["1e30", "-1e30", "101"] {
        let o = run(&["render", "--exposure", ev, "--out", out.to_str().unwrap()]);
        let e = stderr(&o);
        assert!(!o.status.success(), "{ev}: {e}");
        assert!(
            e.contains("--exposure") && e.contains("from -100 to 100"),
            "{ev}: {e}"
        );
        assert!(!out.exists(), "{ev}: an output folder was made");
    }
}
