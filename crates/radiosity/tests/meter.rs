//! The meter's final gather (`render::meter`, behind probes, grids, lightmap texels and vertex
//! bakes) against the independent path tracer (`render::gather::path_traced_irradiance`,
//! which never reads the solution), where the solution's elements are too coarse for the
//! light: at the bottom of a narrow slot between two boxes, whose walls are lit at the top
//! and dark at the foot. The gather's rays from the slot's floor land centimetres away on
//! elements far larger than that; their interpolated values hold the walls' mean light, not
//! the light at the foot, so reading them there overestimates the slot's floor several times.
//!
//! And in a 2 cm gap between a box and the wall, where every bounce meets a near wall; and
//! where the slot lets the floor see a strip of the panel that a few shadow rays can miss.
//!
//! The scenes: a closed grey room (4 x 3 x 4 m, reflectance 0.5) with a 1 m x 1 m ceiling
//! panel (`common::grey_room`), and two 1 m tall boxes 3 cm apart under it, or one box 2 cm
//! from a wall.

mod common;
use common::grey_room;
use glam::DVec3;
use radiosity::render::meter::luminance;
use radiosity::scene::Scene;
use radiosity::settings::{MeasureSettings, Settings};
use radiosity::Solved;

const SLOT: (f64, f64) = (1.97, 2.0);

fn slot_room() -> Scene {
    let v = DVec3::new;
    grey_room(
        "slot",
        &[
            (v(1.2, 0.0, 1.0), v(SLOT.0, 1.0, 3.0), true),
            (v(SLOT.1, 0.0, 1.0), v(2.8, 1.0, 3.0), true),
        ],
    )
}

#[test]
fn the_gather_at_the_foot_of_a_narrow_slot_agrees_with_the_path_tracer() {
    let x = 0.5 * (SLOT.0 + SLOT.1);
    let points: Vec<(DVec3, DVec3)> = [1.5, 1.99, 2.0, 2.01, 2.5]
        .iter()
        .map(|&z| (DVec3::new(x, 0.0, z), DVec3::Y))
        .collect();
    agrees_with_the_path_tracer(slot_room(), &points, 2);
}

#[test]
fn the_gather_in_a_gap_behind_a_box_agrees_with_the_path_tracer() {
    let v = DVec3::new;
    let scene = grey_room("gap", &[(v(0.02, 0.0, 1.0), v(1.02, 1.0, 2.0), true)]);
    let points: Vec<(DVec3, DVec3)> = [(0.05, 1.5), (0.3, 1.5), (0.05, 1.9), (0.6, 1.2)]
        .iter()
        .map(|&(y, z)| (v(0.02, y, z), v(-1.0, 0.0, 0.0)))
        .collect();
    agrees_with_the_path_tracer(scene, &points, 2);
}

/// One bounce (`--probe-bounces 1`) in the gap: the solution is read where a gather ray
/// lands, but every ray here lands on a near wall, within twice its patch's size, and is
/// shaded further (read there, the gap's wall got its elements' mean light: +283 % and
/// +758 % against 2^18 paths; shaded, -1.5 % and -0.1 %).
#[test]
fn one_bounce_in_a_gap_behind_a_box_agrees_with_the_path_tracer() {
    let v = DVec3::new;
    let scene = grey_room("gap", &[(v(0.02, 0.0, 1.0), v(1.02, 1.0, 2.0), true)]);
    let points: Vec<(DVec3, DVec3)> = [(0.3, 1.5), (0.05, 1.9)]
        .iter()
        .map(|&(y, z)| (v(0.02, y, z), v(-1.0, 0.0, 0.0)))
        .collect();
    agrees_with_the_path_tracer(scene, &points, 1);
}

/// The meter (every point on its own, 1 % at 2 sigma, `bounces` before the solution is read)
/// against the path tracer at `points`.
fn agrees_with_the_path_tracer(scene: Scene, points: &[(DVec3, DVec3)], bounces: u32) {
    let mut settings = Settings::default();
    settings.render.enabled = false;
    let mut solved = Solved::solve(scene, &settings, &|_| {}).unwrap();
    solved
        .set_measure(MeasureSettings {
            accuracy: 0.01,
            grid_filter: Some(0.0),
            bounces,
            ..MeasureSettings::default()
        })
        .unwrap();
    let measured = solved.measure_set(points, 0.0);
    let mut view_settings = settings.clone();
    view_settings.render.sampling.node_gather_rays = 0;
    let view = solved.view(&view_settings);
    let paths = 1 << 18;
    let mut failures = 0;
    for (k, m) in measured.iter().enumerate() {
        let (p, n) = points[k];
        let halves: Vec<f64> = [11, 12]
            .iter()
            .map(|&seed| {
                luminance(radiosity::render::gather::path_traced_irradiance(
                    &view,
                    p,
                    n,
                    paths / 2,
                    seed,
                    k,
                ))
            })
            .collect();
        let reference = 0.5 * (halves[0] + halves[1]);
        // The reference's own 1 sigma, from its two halves.
        let noise = 0.5 * (halves[0] - halves[1]).abs();
        let got = luminance(m.irradiance);
        let rel = (got - reference) / reference;
        eprintln!(
            "at {p:?}: meter {got:.4} +- {:.4} ({} rays, direct {:.4}), path tracer \
             {reference:.4} (halves {:.4} {:.4}), {:+.1} %",
            luminance(m.error),
            m.gather_rays,
            luminance(m.direct),
            halves[0],
            halves[1],
            100.0 * rel
        );
        // 3 sigma of the meter's own estimated error and the reference's noise together,
        // and 2 % for the solution's error that still enters (after two reflections).
        let sigma = (luminance(m.error).powi(2) + noise * noise).sqrt() / reference;
        let tolerance = 0.02 + 3.0 * sigma;
        if rel.abs() >= tolerance {
            failures += 1;
            eprintln!(
                "  off by more than the tolerance, {:.1} %",
                100.0 * tolerance
            );
        }
    }
    assert_eq!(failures, 0, "points off the path tracer (above)");
}
