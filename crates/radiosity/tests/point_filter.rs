//! The irradiance filter for dense point sets (`render::point_filter`): a work-plane grid whose
//! points share their indirect light gives the values that every point measured on its own,
//! far more precisely, gives; at a fraction of the gather rays; with honest error estimates;
//! the same for any thread count; points inside an object neither lend nor borrow light; and
//! points far closer than their stated spacing (a lightmap's texels on small charts) keep
//! their own light.
//!
//! The scene: a closed grey room (4 x 3 x 4 m, reflectance 0.5, fronts inward), a 1 m x 1 m
//! panel in the ceiling and a 1 m box standing on the floor (no bottom face, so its inside
//! shows back faces), off the room's centre. The work plane at 0.8 m passes through the box:
//! its points there lie inside an object.

mod common;
use common::{box_faces, grey_room, quad};
use glam::DVec3;
use radiosity::render::meter::{luminance, Measured};
use radiosity::scene::Scene;
use radiosity::settings::{MeasureSettings, Settings};
use radiosity::Solved;

const SPACING: f64 = 0.1;
const BOX: (DVec3, DVec3) = (DVec3::new(2.2, 0.0, 1.2), DVec3::new(3.2, 1.0, 2.2));

fn room() -> Scene {
    grey_room("room", &[(BOX.0, BOX.1, false)])
}

fn solved() -> Solved {
    let mut s = Settings::default();
    s.render.enabled = false;
    Solved::solve(room(), &s, &|_| {}).unwrap()
}

/// The work plane's cell centres over a 2 m x 2 m part of the room around the box (20 x 20),
/// and whether each lies inside the box.
fn plane() -> Vec<((DVec3, DVec3), bool)> {
    let mut out = Vec::new();
    for j in 0..20 {
        for i in 0..20 {
            let p = DVec3::new(
                1.6 + (i as f64 + 0.5) * SPACING,
                0.8,
                0.6 + (j as f64 + 0.5) * SPACING,
            );
            let inside = p.x > BOX.0.x && p.x < BOX.1.x && p.z > BOX.0.z && p.z < BOX.1.z;
            out.push(((p, DVec3::Y), inside));
        }
    }
    out
}

fn measure(accuracy: f64, filter: Option<f64>) -> Vec<Measured> {
    let mut s = solved();
    s.set_measure(MeasureSettings {
        accuracy,
        grid_filter: filter,
        ..MeasureSettings::default()
    })
    .unwrap();
    let q: Vec<(DVec3, DVec3)> = plane().iter().map(|&(q, _)| q).collect();
    s.measure_set(&q, SPACING)
}

#[test]
fn a_filtered_grid_matches_points_measured_alone_at_a_fraction_of_the_rays() {
    // Reference: every point on its own, at 0.25 % (2 sigma).
    let reference = measure(0.0025, Some(0.0));
    let filtered = measure(0.01, None);
    let alone = measure(0.01, Some(0.0));
    let plane = plane();
    let (mut e2, mut bias, mut within, mut n) = (0.0, 0.0, 0, 0);
    let (mut rays_filtered, mut rays_alone) = (0u64, 0u64);
    for (k, &(_, inside)) in plane.iter().enumerate() {
        rays_filtered += filtered[k].gather_rays as u64;
        rays_alone += alone[k].gather_rays as u64;
        if inside {
            continue;
        }
        let (f, r) = (
            luminance(filtered[k].irradiance),
            luminance(reference[k].irradiance),
        );
        let e = f / r - 1.0;
        e2 += e * e;
        bias += e;
        n += 1;
        // The stated error (1 sigma each) covers the difference at 3 sigma for nearly every
        // point: the estimate is honest, and the filter's bias is below it.
        let s = luminance(filtered[k].error).hypot(luminance(reference[k].error));
        if (f - r).abs() <= 3.0 * s {
            within += 1;
        }
        // Each point meets its 1 % target by its own estimate, or (in a penumbra where the
        // direct light's shadow rays reach their limit) is no worse than measured alone
        // (within a tenth: the point alone adds gather rays past its indirect share).
        let ef = luminance(filtered[k].error);
        assert!(
            2.0 * ef <= (0.01 * f).max(2.0 * luminance(alone[k].error)) * 1.1,
            "point {k}: {:?} vs alone {:?}",
            filtered[k],
            alone[k]
        );
    }
    let rms = (e2 / n as f64).sqrt();
    let bias = bias / n as f64;
    eprintln!(
        "filtered vs alone-at-0.25 %: RMS {:.3} %, bias {:+.3} %, {within} of {n} within 3 sigma; \
         gather rays {rays_filtered} filtered, {rays_alone} alone ({:.1}x fewer)",
        100.0 * rms,
        100.0 * bias,
        rays_alone as f64 / rays_filtered as f64
    );
    // At a 1 % (2 sigma) target the RMS is about half a per cent; the filter's bias is a
    // small part of that.
    assert!(rms < 0.005, "RMS {rms}");
    assert!(bias.abs() < 0.002, "bias {bias}");
    assert!(within as f64 >= 0.97 * n as f64, "{within} of {n}");
    // Half the plane lies within a box's height of the box, where R is small and the
    // kernels hold few neighbours; even so the filter needs well under the rays.
    assert!(
        rays_filtered * 8 < rays_alone * 5,
        "{rays_filtered} vs {rays_alone}"
    );
}

#[test]
fn points_inside_an_object_neither_lend_nor_borrow_light() {
    let filtered = measure(0.01, None);
    let alone = measure(0.01, Some(0.0));
    for (k, &((p, _), inside)) in plane().iter().enumerate() {
        let (f, a) = (
            luminance(filtered[k].irradiance),
            luminance(alone[k].irradiance),
        );
        if inside {
            // Inside the box only back faces are seen: nothing arrives, filtered or not.
            assert!(f < 1e-9 && a < 1e-9, "inside point {p}: {f} / {a}");
        } else {
            // Outside, the points next to the box take none of its inside's darkness: they
            // agree with the points measured alone within the stated errors.
            let s = luminance(filtered[k].error).hypot(luminance(alone[k].error));
            assert!(
                (f - a).abs() <= 4.0 * s + 1e-9,
                "point {p}: filtered {f} vs alone {a} (sigma {s})"
            );
        }
    }
}

#[test]
fn the_filtered_grid_does_not_depend_on_the_thread_count() {
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| measure(0.02, None))
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn points_far_closer_than_their_spacing_keep_their_own_light() {
    // A lightmap's texels lie far closer than the texel size in 3D where many small charts
    // cover detailed geometry: the set's spacing then says nothing about how far apart its
    // points are and must not widen the filter's kernels. A thin shelf floats 10 cm above the
    // floor; points on its top and on the floor under it, 20 cm apart, are told that their
    // spacing is 1 m. Each must read what it reads measured on its own. (With every R raised
    // to the spacing, the shelf's top borrowed the dark floor's indirect light beneath it.)
    let v = DVec3::new;
    let (lo, hi) = (v(0.8, 0.1, 0.8), v(1.8, 0.12, 1.8));
    let mut scene = room();
    scene.polygons.extend(
        box_faces(lo, hi, false, true)
            .into_iter()
            .map(|q| quad(q, 0)),
    );
    let mut s = Settings::default();
    s.render.enabled = false;
    let solved = Solved::solve(scene, &s, &|_| {}).unwrap();
    let mut points = Vec::new();
    for j in 0..5 {
        for i in 0..5 {
            let (x, z) = (0.9 + 0.2 * i as f64, 0.9 + 0.2 * j as f64);
            points.push((v(x, hi.y, z), DVec3::Y));
            points.push((v(x, 0.0, z), DVec3::Y));
        }
    }
    let run = |accuracy: f64, filter: Option<f64>| {
        let mut s = solved.clone();
        s.set_measure(MeasureSettings {
            accuracy,
            grid_filter: filter,
            ..MeasureSettings::default()
        })
        .unwrap();
        s.measure_set(&points, 1.0)
    };
    let reference = run(0.0025, Some(0.0));
    let filtered = run(0.01, None);
    let mut worst: f64 = 0.0;
    for (k, (f, r)) in filtered.iter().zip(&reference).enumerate() {
        let (f, r) = (luminance(f.irradiance), luminance(r.irradiance));
        let rel = (f - r) / r;
        eprintln!(
            "{:?}: filtered {f:.3}, alone {r:.3}, {:+.2} %",
            points[k].0,
            100.0 * rel
        );
        worst = worst.max(rel.abs());
    }
    assert!(
        worst < 0.03,
        "worst {:.2} % from the points measured alone",
        100.0 * worst
    );
}
