//! The built-in Cornell box against an independent path tracer: Mitsuba 3.9 (`llvm_ad_rgb`,
//! unbounded path depth) rendered the scene that `radiosity scene cornell-box` exports, with
//! `scripts/mitsuba_reference.py` (4096 spp at 64 x 64, 2^20 samples per probe). The committed
//! results are in `tests/reference/`.
//!
//! Stated tolerances at 2000 patches (ray-cast form factors, smooth display):
//! - image mean radiance per channel within 1 %;
//! - 8 x 8-pixel block luminance: median error below 3 %, 90th percentile below 12 %
//!   (radiosity's piecewise-linear shading smears shadow edges; a final gather fixes that);
//! - probe irradiance (final gather, `render::meter`) within 3 % at every probe, the tall
//!   block's penumbra and the box's open front edge included (measured: 0.2-3.0 %);
//! - the smooth solution at the probes (`solution_irradiance`, what the .glb shows) within 3 %
//!   where the light field is smooth; at the front edge and in the penumbra it depends on mesh
//!   resolution and is checked to converge (smaller error at 4000 patches than at 2000).

use glam::DVec3;
use radiosity::pipeline;
use radiosity::scene::image::read_exr;
use radiosity::scene::{builtin, Camera};
use radiosity::settings::{ProbeSpec, Settings};
use std::path::PathBuf;

fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/reference")
}

struct Reference {
    camera: Camera,
    probes: Vec<ProbeSpec>,
    irradiance: Vec<DVec3>,
}

fn load_reference() -> Reference {
    let dir = reference_dir();
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("probes.json")).unwrap()).unwrap();
    let camera: Camera = serde_json::from_value(spec["camera"].clone()).unwrap();
    let probes: Vec<ProbeSpec> = serde_json::from_value(spec["probes"].clone()).unwrap();
    let refp: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("cornell-box-mitsuba-probes.json")).unwrap(),
    )
    .unwrap();
    let irradiance = refp["probes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let v: Vec<f64> = serde_json::from_value(p["irradiance"].clone()).unwrap();
            DVec3::new(v[0], v[1], v[2])
        })
        .collect();
    Reference {
        camera,
        probes,
        irradiance,
    }
}

fn run(patches: usize, r: &Reference) -> pipeline::Outcome {
    let mut settings = Settings {
        solver: radiosity::solve::Solver::GAUSS_SEIDEL,
        probes: r.probes.clone(),
        ..Settings::default()
    };
    settings.mesh.patches = Some(patches);
    settings.render.camera = Some(r.camera.clone());
    settings.render.display = radiosity::render::Display::Smooth;
    settings.render.spp = 16;
    pipeline::run(builtin::cornell_box(), &settings, &|_| {}).unwrap()
}

fn probe_errors(o: &pipeline::Outcome, r: &Reference, smooth: bool) -> Vec<f64> {
    o.report
        .probes
        .iter()
        .zip(&r.irradiance)
        .map(|(p, want)| {
            let got = DVec3::from(if smooth {
                p.solution_irradiance.unwrap()
            } else {
                p.irradiance
            });
            ((got - *want).abs() / *want).max_element()
        })
        .collect()
}

#[test]
fn cornell_box_matches_mitsuba() {
    let r = load_reference();
    let reference = read_exr(&reference_dir().join("cornell-box-mitsuba.exr")).unwrap();
    let o = run(2000, &r);
    let img = o.image.as_ref().unwrap();
    assert_eq!((img.width, img.height), (reference.width, reference.height));

    // Mean radiance per channel.
    let mean = |im: &radiosity::render::Image| {
        im.pixels.iter().fold(DVec3::ZERO, |a, p| {
            a + DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
        }) / im.pixels.len() as f64
    };
    let (m_ours, m_ref) = (mean(img), mean(&reference));
    let mean_err = ((m_ours - m_ref).abs() / m_ref).max_element();
    eprintln!(
        "image mean: ours {m_ours:.5}, Mitsuba {m_ref:.5}, error {:.3} %",
        100.0 * mean_err
    );
    assert!(mean_err < 0.01, "mean radiance differs by {mean_err}");

    // Block luminance errors.
    let lum = |im: &radiosity::render::Image, bx: u32, by: u32| {
        let mut s = 0.0;
        for y in by * 8..by * 8 + 8 {
            for x in bx * 8..bx * 8 + 8 {
                let c = im.at(x, y);
                s += 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
            }
        }
        s / 64.0
    };
    let mut errs = Vec::new();
    for by in 0..img.height / 8 {
        for bx in 0..img.width / 8 {
            let (a, b) = (lum(img, bx, by), lum(&reference, bx, by));
            errs.push((a - b).abs() / b.max(1e-6));
        }
    }
    errs.sort_by(f64::total_cmp);
    let (median, p90) = (errs[errs.len() / 2], errs[errs.len() * 9 / 10]);
    eprintln!(
        "block luminance error: median {:.2} %, 90th percentile {:.2} %",
        100.0 * median,
        100.0 * p90
    );
    assert!(median < 0.03 && p90 < 0.12, "median {median}, p90 {p90}");

    for (p, err) in r.probes.iter().zip(probe_errors(&o, &r, false)) {
        eprintln!(
            "probe {} (final gather): error {:.2} %",
            p.name,
            100.0 * err
        );
        assert!(err < 0.03, "probe {}: {err}", p.name);
    }
    let e = probe_errors(&o, &r, true);
    for (p, err) in r.probes.iter().zip(&e) {
        eprintln!(
            "probe {} (smooth solution): error {:.2} %",
            p.name,
            100.0 * err
        );
        let hard = p.name.contains("penumbra") || p.name.contains("front");
        if !hard {
            assert!(*err < 0.03, "probe {}: {err}", p.name);
        }
    }
    // The hard probes converge under refinement.
    let finer = probe_errors(&run(4000, &r), &r, true);
    for ((p, a), b) in r.probes.iter().zip(&e).zip(&finer) {
        if p.name.contains("penumbra") || p.name.contains("front") {
            eprintln!(
                "probe {}: {:.2} % at 2000 patches, {:.2} % at 4000",
                p.name,
                100.0 * a,
                100.0 * b
            );
            assert!(
                b < a && *b < 0.2,
                "probe {} does not converge: {a} -> {b}",
                p.name
            );
        }
    }
}
