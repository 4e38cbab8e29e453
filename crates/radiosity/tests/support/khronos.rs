//! The Khronos glTF validator for the integration tests of both crates (included with
//! `#[path]`): `tools/validate-gltf.mjs`, installed by `npm ci --prefix tools` (`scripts/test`
//! does this), run with node on a written file.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The validator's report on `path` (its `issues` and `info` as JSON), asserted to have run
/// and to have found no errors.
pub fn validate(path: &Path) -> serde_json::Value {
    let tools = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tools");
    assert!(
        tools.join("node_modules/gltf-validator").exists(),
        "the glTF validator is not installed: run `npm ci --prefix tools` (scripts/test does this)"
    );
    let v = Command::new("node")
        .arg(tools.join("validate-gltf.mjs"))
        .arg(path)
        .output()
        .expect("node runs");
    let report = String::from_utf8_lossy(&v.stdout);
    assert!(
        v.status.success(),
        "validator on {}: {report}",
        path.display()
    );
    let parsed: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(
        parsed["issues"]["numErrors"],
        0,
        "{}: {report}",
        path.display()
    );
    parsed
}

/// [`validate`], asserting no warnings either (the files whose every part we write
/// ourselves).
#[allow(dead_code)] // not every test crate that includes this file needs it
pub fn validate_clean(path: &Path) -> serde_json::Value {
    let report = validate(path);
    assert_eq!(
        report["issues"]["numWarnings"],
        0,
        "{}: {report}",
        path.display()
    );
    report
}
