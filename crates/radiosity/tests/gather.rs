//! The sampled display modes: final gather against closed-form direct illuminance, the path
//! tracer against the furnace and against Mitsuba 3, and final gather against Mitsuba 3
//! (better than the smooth display in the shadow regions).

mod common;
use common::*;
use glam::DVec3;
use radiosity::pipeline;
use radiosity::render::gather::{probe_irradiance, Sampling};
use radiosity::render::{Display, Image, SceneView};
use radiosity::scene::image::read_exr;
use radiosity::scene::{builtin, Camera, Material, Scene};
use radiosity::settings::{RenderSettings, Settings};
use radiosity::solve::Solver;
use std::f64::consts::PI;

#[test]
fn gather_direct_illuminance_matches_the_closed_form() {
    // A 1 x 1 emitter (Ke = 1, facing down) at height 1 over a black 3 x 3 floor: the floor's
    // irradiance is pi Ke F(dA -> rectangle), all of it direct.
    let mk = polygon;
    let scene = Scene {
        luminaires: Vec::new(),
        name: "lamp".into(),
        polygons: vec![
            mk(
                rect(DVec3::new(-1.5, -1.5, 0.0), DVec3::X * 3.0, DVec3::Y * 3.0),
                1,
                0,
            ),
            mk(rect(DVec3::new(-0.5, -0.5, 1.0), DVec3::Y, DVec3::X), 0, 1),
        ],
        materials: vec![
            Material {
                name: "lamp".into(),
                rho: DVec3::ZERO,
                emission: DVec3::ONE,
                texture: None,
            },
            Material {
                name: "black".into(),
                rho: DVec3::ZERO,
                emission: DVec3::ZERO,
                texture: None,
            },
        ],
        groups: vec!["floor".into(), "lamp".into()],
        camera: None,
    };
    let o = pipeline::run(
        scene,
        &{
            let mut s = Settings {
                solver: Solver::GAUSS_SEIDEL,
                ..Settings::default()
            };
            s.mesh.patch_size = Some(0.25);
            s.render.enabled = false;
            s
        },
        &|_| {},
    )
    .unwrap();
    let view = SceneView::new(&o.mesh, &o.solution, false, 3.0f64.hypot(3.0));
    let s = Sampling {
        light_samples: 65536,
        gather_rays: 16,
        ..PER_SAMPLE
    };
    let cases = [
        (
            "centre",
            DVec3::new(0.0, 0.0, 0.0),
            4.0 * element_to_rectangle(0.5, 0.5, 1.0),
        ),
        (
            "under a corner",
            DVec3::new(0.5, 0.5, 0.0),
            element_to_rectangle(1.0, 1.0, 1.0),
        ),
        // Outside the footprint: F(A+B) - F(B) for the two rectangles of width 1 and 0.3 beyond it.
        (
            "outside",
            DVec3::new(0.8, 0.0, 0.0),
            2.0 * (element_to_rectangle(1.3, 0.5, 1.0) - element_to_rectangle(0.3, 0.5, 1.0)),
        ),
    ];
    for (name, p, f) in cases {
        let (direct, indirect) = probe_irradiance(&view, p, DVec3::Z, &s, 7).unwrap();
        let want = PI * f;
        let err = (direct.x - want).abs() / want;
        eprintln!(
            "{name}: gather direct E = {:.5}, closed form {want:.5}, error {:.3} %",
            direct.x,
            100.0 * err
        );
        assert!(err < 0.005, "{name}: {} vs {want}", direct.x);
        assert_eq!(indirect, DVec3::ZERO, "nothing reflects in this scene");
    }
}

fn closed_box() -> Vec<Vec<DVec3>> {
    let (x, y, z) = (DVec3::X, DVec3::Y * 0.7, DVec3::Z * 0.5);
    let o = DVec3::ZERO;
    vec![
        rect(o, x, y),
        rect(z, y, x),
        rect(o, z, x),
        rect(y, x, z),
        rect(o, y, z),
        rect(x, z, y),
    ]
}

#[test]
fn path_tracer_passes_the_furnace() {
    // Uniform rho = 0.5 and Ke = 1 in a closed box: every pixel sees L = Ke / (1 - rho) = 2.
    let scene = scene_of(closed_box(), 0.5, 1.0);
    let camera = Camera {
        eye: [0.5, 0.35, 0.25],
        look_at: [0.0, 0.0, 0.0],
        up: [0.0, 0.0, 1.0],
        fov_y_deg: 90.0,
        width: 16,
        height: 16,
    };
    let mut settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        ..Settings::default()
    };
    settings.mesh.patch_size = Some(0.25);
    settings.render.display = Display::Pathtrace;
    settings.render.spp = 64;
    settings.render.camera = Some(camera);
    let o = pipeline::run(scene, &settings, &|_| {}).unwrap();
    let img = o.image.unwrap();
    let mean = img.pixels.iter().map(|p| p[0] as f64).sum::<f64>() / img.pixels.len() as f64;
    eprintln!("path-traced furnace: mean radiance {mean:.4} (exact 2)");
    assert!((mean - 2.0).abs() < 0.02, "furnace mean {mean}");
}

fn reference() -> (Camera, Image) {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/reference");
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("probes.json")).unwrap()).unwrap();
    (
        serde_json::from_value(spec["camera"].clone()).unwrap(),
        read_exr(&dir.join("cornell-box-mitsuba.exr")).unwrap(),
    )
}

/// Mean-radiance error and the median and 90th percentile of the 8 x 8 block luminance errors.
fn errors(img: &Image, reference: &Image) -> (f64, f64, f64) {
    let lum = |im: &Image, bx: u32, by: u32| {
        let mut s = 0.0;
        for y in by * 8..by * 8 + 8 {
            for x in bx * 8..bx * 8 + 8 {
                let c = im.at(x, y);
                s += 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
            }
        }
        s
    };
    let mut errs = Vec::new();
    let (mut a, mut b) = (0.0, 0.0);
    for by in 0..img.height / 8 {
        for bx in 0..img.width / 8 {
            let (x, y) = (lum(img, bx, by), lum(reference, bx, by));
            a += x;
            b += y;
            errs.push((x - y).abs() / y.max(1e-9));
        }
    }
    errs.sort_by(f64::total_cmp);
    (
        (a - b).abs() / b,
        errs[errs.len() / 2],
        errs[errs.len() * 9 / 10],
    )
}

/// Gathering per camera sample, without the irradiance cache.
const PER_SAMPLE: Sampling = Sampling {
    light_samples: 4,
    gather_rays: 4,
    node_gather_rays: 0,
    secondary_samples: 0,
    cache_rays: 0,
    cache_accuracy: 0.2,
};

fn cornell(display: Display, spp: u32) -> Image {
    cornell_with(display, spp, Sampling::default())
}

fn cornell_with(display: Display, spp: u32, sampling: Sampling) -> Image {
    cornell_seeded(display, spp, sampling, Settings::default().seed)
}

fn cornell_seeded(display: Display, spp: u32, sampling: Sampling, seed: u64) -> Image {
    let (camera, _) = reference();
    let mut settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        seed,
        ..Settings::default()
    };
    settings.mesh.patches = Some(2000);
    settings.render = RenderSettings {
        display,
        spp,
        sampling,
        camera: Some(camera),
        ..RenderSettings::default()
    };
    pipeline::run(builtin::cornell_box(), &settings, &|_| {})
        .unwrap()
        .image
        .unwrap()
}

#[test]
fn path_tracer_matches_mitsuba() {
    let (_, reference) = reference();
    let (mean, median, p90) = errors(&cornell(Display::Pathtrace, 256), &reference);
    eprintln!(
        "pathtrace vs Mitsuba: mean {:.2} %, block median {:.2} %, p90 {:.2} %",
        100.0 * mean,
        100.0 * median,
        100.0 * p90
    );
    // Stated tolerances: both are Monte Carlo estimates of the same integral (256 vs 4096 spp).
    assert!(
        mean < 0.01 && median < 0.03 && p90 < 0.06,
        "{mean} {median} {p90}"
    );
}

#[test]
fn final_gather_matches_mitsuba_better_than_smooth() {
    let (_, reference) = reference();
    let (mean, median, p90) = errors(&cornell(Display::Gather, 64), &reference);
    let (_, _, smooth_p90) = errors(&cornell(Display::Smooth, 16), &reference);
    eprintln!(
        "gather vs Mitsuba: mean {:.2} %, block median {:.2} %, p90 {:.2} % (smooth display p90 {:.2} %)",
        100.0 * mean,
        100.0 * median,
        100.0 * p90,
        100.0 * smooth_p90
    );
    assert!(mean < 0.01 && median < 0.03, "{mean} {median}");
    assert!(
        p90 < smooth_p90,
        "final gather must beat the smooth display in the shadow regions"
    );
}

#[test]
fn node_gather_is_close_to_per_pixel_gather() {
    // Indirect light gathered at the mesh nodes and interpolated (`node_gather_rays`) against
    // gathering per camera sample. Node gathering interpolates linearly across
    // patches and so is biased low where indirect light varies within a patch (corners):
    // measured 1.5 % in the image mean and 8 % at the block p90 against Mitsuba at 2000
    // patches; stated tolerances 2 % and 10 %. The default stays per pixel (0.3 % / 4.1 %).
    let (_, reference) = reference();
    let per_pixel = cornell_with(Display::Gather, 64, PER_SAMPLE);
    let nodes = cornell_with(
        Display::Gather,
        64,
        Sampling {
            node_gather_rays: 256,
            ..PER_SAMPLE
        },
    );
    let (m1, _, p1) = errors(&per_pixel, &reference);
    let (m2, _, p2) = errors(&nodes, &reference);
    eprintln!(
        "per-pixel gather: mean {:.2} %, p90 {:.2} %; node gather: mean {:.2} %, p90 {:.2} %",
        100.0 * m1,
        100.0 * p1,
        100.0 * m2,
        100.0 * p2
    );
    assert!(m2 < 0.02 && p2 < 0.10, "{m2} {p2}");
    assert!(m1 <= m2, "per-pixel gathering is the more accurate one");
}

#[test]
fn secondary_light_sampling_is_unbiased_and_less_noisy() {
    // Sampling bright patches as secondary lights (MIS with the gather rays) must converge to
    // the same image (Mitsuba) and, at equal camera samples, have less noise than gather rays
    // alone. The noise it removes is the rare gather ray that finds the bright ceiling round
    // the lamp: it moves the whole image's mean from seed to seed. (An earlier form of this
    // test compared the block median error against Mitsuba at one seed; seed to seed the block
    // medians of the two agree within 0.05 %, 1.43 % both at seeds 11 and 12, and which one won
    // at a given seed was chance: 1.67 / 1.22 % at the default seed, 1.10 / 1.50 % at seed 11.)
    let (_, reference) = reference();
    let plain = cornell_with(Display::Gather, 4, PER_SAMPLE);
    let mis_sampling = Sampling {
        secondary_samples: 4,
        ..PER_SAMPLE
    };
    let mis = cornell_with(Display::Gather, 4, mis_sampling);
    let (m1, med1, _) = errors(&plain, &reference);
    let (m2, med2, _) = errors(&mis, &reference);
    eprintln!(
        "gather at 4 spp: mean {:.2} %, block median {:.2} %; with secondary lights: mean {:.2} %, block median {:.2} %",
        100.0 * m1,
        100.0 * med1,
        100.0 * m2,
        100.0 * med2
    );
    // Same camera samples (same emitter-edge coverage): the image means must agree.
    let (bias, _, _) = errors(&mis, &plain);
    eprintln!("image mean difference {:.3} %", 100.0 * bias);
    assert!(bias < 0.005, "secondary light sampling is biased: {bias}");
    assert!((m2 - m1).abs() < 0.005, "{m1} {m2}");
    // The image mean over three seeds: its spread from seed to seed.
    let spread = |sampling: Sampling| {
        let means: Vec<f64> = [11, 12, 13]
            .iter()
            .map(|&seed| {
                let im = cornell_seeded(Display::Gather, 4, sampling, seed);
                im.pixels
                    .iter()
                    .map(|p| p.iter().map(|&c| c as f64).sum::<f64>())
                    .sum::<f64>()
            })
            .collect();
        let avg = means.iter().sum::<f64>() / 3.0;
        (means.iter().map(|m| (m - avg).powi(2)).sum::<f64>() / 2.0).sqrt() / avg
    };
    let (s1, s2) = (spread(PER_SAMPLE), spread(mis_sampling));
    eprintln!(
        "image mean from seed to seed (sd over 3): gather rays alone {:.2} %, with secondary lights {:.2} %",
        100.0 * s1,
        100.0 * s2
    );
    assert!(s2 < 0.5 * s1, "no noise reduction: {s2} vs {s1}");
}

#[test]
fn irradiance_cache_is_accurate_and_thread_independent() {
    // The irradiance cache (the default) against per-sample gathering and Mitsuba, at the same
    // camera samples; and the same image, bit for bit, with 1 and 3 threads (records are
    // placed level by level and seeded per pixel).
    let (_, reference) = reference();
    let per_sample = cornell_with(Display::Gather, 16, PER_SAMPLE);
    let cached = cornell_with(Display::Gather, 16, Sampling::default());
    let (m1, med1, p1) = errors(&per_sample, &reference);
    let (m2, med2, p2) = errors(&cached, &reference);
    eprintln!(
        "per-sample gather: mean {:.2} %, block median {:.2} %, p90 {:.2} %; irradiance cache: mean {:.2} %, block median {:.2} %, p90 {:.2} %",
        100.0 * m1, 100.0 * med1, 100.0 * p1, 100.0 * m2, 100.0 * med2, 100.0 * p2
    );
    // Grain of the indirect light: the median per-pixel relative difference between renders
    // with two seeds, with enough light samples that the direct light's noise is small (the
    // median, because pixels on the emitter's edge differ most and say nothing about grain).
    let grain = |sampling: Sampling| {
        let sampling = Sampling {
            light_samples: 64,
            ..sampling
        };
        let a = cornell_seeded(Display::Gather, 4, sampling, 1);
        let b = cornell_seeded(Display::Gather, 4, sampling, 2);
        let lum = |c: DVec3| 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
        let mut d: Vec<f64> = (0..a.height)
            .flat_map(|y| (0..a.width).map(move |x| (x, y)))
            .map(|(x, y)| {
                let (p, q) = (lum(a.at(x, y)), lum(b.at(x, y)));
                (p - q).abs() / q.max(1e-9)
            })
            .collect();
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    };
    let (g1, g2) = (grain(PER_SAMPLE), grain(Sampling::default()));
    eprintln!(
        "grain (median per-pixel difference between seeds): per-sample gather {:.2} %, irradiance cache {:.2} %",
        100.0 * g1,
        100.0 * g2
    );
    assert!((m2 - m1).abs() < 0.005, "cache biased: {m2} vs {m1}");
    assert!(
        g2 < 0.7 * g1,
        "the cache must take the grain out: {g2} vs {g1}"
    );
    assert!(
        p2 < 1.2 * p1,
        "the cache must not blur the shadows: {p2} vs {p1}"
    );
    let with = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| cornell_with(Display::Gather, 4, Sampling::default()))
    };
    assert!(
        with(1).pixels == with(3).pixels,
        "the cached image depends on the thread count"
    );
}

#[test]
fn textures_are_looked_up_per_pixel() {
    // A floor with a 2 x 2 checker texture (sRGB 64 and 230: linear 0.051 and 0.791), lit from
    // above, seen from above. The solution uses each patch's mean reflectance; the gather
    // display must show the checker: the image over a dark and a bright square differs by the
    // texels' ratio (15.5), not by nothing (the floor is one patch).
    let dir = tempfile::tempdir().unwrap();
    // 16 x 16 texels in four uniform 8 x 8 quadrants, so that bilinear filtering near the
    // quadrants' centres sees one value.
    let tex = image::RgbImage::from_fn(16, 16, |x, y| {
        let v = if (x / 8 + y / 8) % 2 == 0 { 64 } else { 230 };
        image::Rgb([v, v, v])
    });
    tex.save(dir.path().join("checker.png")).unwrap();
    std::fs::write(
        dir.path().join("floor.mtl"),
        "newmtl checker\nKd 0.9 0.9 0.9\nmap_Kd checker.png\nnewmtl light\nKd 0 0 0\nKe 10 10 10\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("floor.obj"),
        "mtllib floor.mtl\nv -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\nvt 0 1\nvt 0 0\nvt 1 0\nvt 1 1\n\
         usemtl checker\nf 1/1 2/2 3/3 4/4\n\
         v -0.5 2 -0.5\nv 0.5 2 -0.5\nv 0.5 2 0.5\nv -0.5 2 0.5\nusemtl light\nf 5 6 7 8\n",
    )
    .unwrap();
    let (scene, _) = radiosity::scene::obj::load_obj(&dir.path().join("floor.obj")).unwrap();
    let camera = Camera {
        eye: [0.0, 1.5, 0.001],
        look_at: [0.0, 0.0, 0.0],
        up: [0.0, 0.0, -1.0],
        fov_y_deg: 60.0,
        width: 64,
        height: 64,
    };
    let mut settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        ..Settings::default()
    };
    settings.mesh.patches = Some(1);
    settings.render.camera = Some(camera);
    settings.render.spp = 4;
    let o = pipeline::run(scene, &settings, &|_| {}).unwrap();
    assert_eq!(
        o.mesh
            .patches
            .iter()
            .filter(|p| p.emission == DVec3::ZERO)
            .count(),
        1,
        "the floor is one patch"
    );
    let img = o.image.unwrap();
    // Texel centres: (u, v) = (0.25, 0.75) etc. are x, z = +-0.5, pixels 13 and 50; compare the
    // two diagonals.
    let q = |x: u32, y: u32| img.at(x, y).y;
    let (a, b) = (q(13, 13) + q(50, 50), q(50, 13) + q(13, 50));
    let ratio = a.max(b) / a.min(b);
    let expected = 0.791 / 0.051;
    eprintln!("checker contrast in the image {ratio:.2}, texels {expected:.2}");
    assert!(
        (ratio / expected - 1.0).abs() < 0.1,
        "texture not shown per pixel: contrast {ratio} vs {expected}"
    );
}
