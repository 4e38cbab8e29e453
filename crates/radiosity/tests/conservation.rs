//! Conservation laws and agreement: row sums of a closed scene, the furnace, energy balance,
//! solvers agreeing with one another, and results independent of the thread count.

mod common;
use common::*;
use glam::DVec3;
use radiosity::formfactor::{FormFactorMatrix, Method};
use radiosity::mesh::Subdivision;
use radiosity::pipeline;
use radiosity::scene::builtin;
use radiosity::settings::Settings;
use radiosity::solve::Solver;

/// Six inward-facing faces of the box [0, sx] x [0, sy] x [0, sz].
fn closed_box(sx: f64, sy: f64, sz: f64) -> Vec<Vec<DVec3>> {
    let (x, y, z) = (DVec3::X * sx, DVec3::Y * sy, DVec3::Z * sz);
    let o = DVec3::ZERO;
    vec![
        rect(o, x, y), // floor z = 0, normal +z
        rect(z, y, x), // top z = sz, normal -z
        rect(o, z, x), // y = 0, normal +y
        rect(y, x, z), // y = sy, normal -y
        rect(o, y, z), // x = 0, normal +x
        rect(x, z, y), // x = sx, normal -x
    ]
}

#[test]
fn closed_box_rows_sum_to_one() {
    let p = prepare(
        scene_of(closed_box(1.0, 0.7, 0.5), 0.5, 1.0),
        Subdivision::PatchSize(0.2),
    );
    let ctx = p.ctx();
    let hemi2 = Method::Hemicube {
        resolution: 256,
        points: 2,
    };
    for method in [Method::RAYCAST, Method::HEMICUBE, hemi2] {
        let m = FormFactorMatrix::compute(method, &ctx, &|_| {});
        let mut worst: f64 = 0.0;
        for i in 0..m.n {
            let s: f64 = m.row(i).iter().map(|f| *f as f64).sum::<f64>() + m.back[i];
            worst = worst.max((s - 1.0).abs());
            assert!(
                m.back[i] < 1e-9,
                "nothing sees a back side inside a closed box"
            );
        }
        eprintln!("{method:?}: max |row sum - 1| = {worst:.2e}");
        assert!(worst < 1e-3, "{method:?}: {worst}");
        // Reciprocity per patch pair, averaged: A_i F_ij vs A_j F_ji.
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..m.n {
            for j in 0..m.n {
                let a = p.mesh.patches[i].area * m.row(i)[j] as f64;
                let b = p.mesh.patches[j].area * m.row(j)[i] as f64;
                num += (a - b).abs();
                den += a;
            }
        }
        // Patch-pair reciprocity holds only up to the discretization: ray casting integrates
        // the analytic kernel over 2x2 points of i only (measured 1.5 %); the hemicube treats i
        // as a point and aliases small, close patches (measured 6 %). Surface-level
        // reciprocity is tested against closed forms in analytic.rs (1 % and 2 %).
        let tol = if matches!(method, Method::Raycast { .. }) {
            0.02
        } else {
            0.08
        };
        eprintln!(
            "{method:?}: mean relative reciprocity error {:.3e}",
            num / den
        );
        assert!(
            num / den < tol,
            "{method:?}: reciprocity error {}",
            num / den
        );
    }
}

/// `solver` with the stopping tolerance `t` (and no ambient term for shooting).
fn to_tolerance(solver: Solver, t: f64) -> Solver {
    use radiosity::solve::{Iterative, Shooting};
    let it = Iterative {
        tolerance: t,
        max_sweeps: 0,
    };
    match solver {
        Solver::Jacobi(_) => Solver::Jacobi(it),
        Solver::GaussSeidel(_) => Solver::GaussSeidel(it),
        Solver::Shooting(_) => Solver::Shooting(Shooting {
            tolerance: t,
            max_shots: 0,
            ambient: false,
        }),
        Solver::Hierarchical(h) => {
            Solver::Hierarchical(radiosity::solve::hierarchical::HierarchySettings {
                solve_tolerance: t,
                ..h
            })
        }
    }
}

fn furnace(rho: f64, method: Method, solver: Solver) {
    furnace_within(rho, method, solver, 0.005)
}

fn furnace_within(rho: f64, method: Method, solver: Solver, tol: f64) {
    let ke = 1.0;
    let scene = scene_of(closed_box(1.0, 0.7, 0.5), rho, ke);
    let mut settings = Settings {
        form_factors: method,
        solver: to_tolerance(solver, 1e-7),
        ..Settings::default()
    };
    settings.mesh.patch_size = Some(0.2);
    settings.render.enabled = false;
    let o = pipeline::run(scene, &settings, &|_| {}).unwrap();
    let want = std::f64::consts::PI * ke / (1.0 - rho);
    let worst = o
        .solution
        .radiosity
        .iter()
        .map(|b| ((b.x - want) / want).abs())
        .fold(0.0, f64::max);
    eprintln!("furnace rho {rho} {method:?} {solver:?}: worst relative error {worst:.2e}");
    assert!(worst < tol, "furnace rho {rho}: {worst}");
}

#[test]
fn furnace_rho_half() {
    furnace(0.5, Method::RAYCAST, Solver::GAUSS_SEIDEL);
    furnace(0.5, Method::HEMICUBE, Solver::JACOBI);
    furnace(0.5, Method::RAYCAST, Solver::SHOOTING);
}

#[test]
fn furnace_rho_point_nine() {
    furnace(0.9, Method::RAYCAST, Solver::GAUSS_SEIDEL);
    furnace(0.9, Method::HEMICUBE, Solver::GAUSS_SEIDEL);
    furnace(0.9, Method::HEMICUBE, Solver::JACOBI);
    furnace(0.9, Method::RAYCAST, Solver::SHOOTING);
}

/// Hemicube shooting (Cohen et al. 1988) uses the shooter's row and reciprocity, so a
/// receiver's incoming factors sum to 1 only up to the hemicube's patch-level reciprocity error
/// (about 6 % here, see `closed_box_rows_sum_to_one`); the error grows as 1/(1 - rho).
/// Measured 3.5 % at rho = 0.5; stated tolerance 4 %. This is a known limitation of hemicube
/// shooting; ray-cast shooting computes the receivers' own factors and passes the 0.5 %
/// furnace at rho = 0.9 above.
#[test]
fn furnace_hemicube_shooting() {
    furnace_within(0.5, Method::HEMICUBE, Solver::SHOOTING, 0.04);
    // Hemicubes at 2 x 2 points per patch integrate over the shooter: measured 0.70 %.
    furnace_within(
        0.5,
        Method::Hemicube {
            resolution: 256,
            points: 2,
        },
        Solver::SHOOTING,
        0.01,
    );
}

fn cornell(solver: Solver, method: Method, patches: usize) -> pipeline::Outcome {
    let mut settings = Settings {
        form_factors: method,
        solver: to_tolerance(solver, 1e-6),
        ..Settings::default()
    };
    settings.mesh.patches = Some(patches);
    settings.render.enabled = false;
    pipeline::run(builtin::cornell_box(), &settings, &|_| {}).unwrap()
}

#[test]
fn energy_balance_and_solvers_agree() {
    for method in [Method::RAYCAST, Method::HEMICUBE] {
        let runs: Vec<_> = [Solver::GAUSS_SEIDEL, Solver::JACOBI, Solver::SHOOTING]
            .iter()
            .map(|&s| (s, cornell(s, method, 400)))
            .collect();
        for (s, o) in &runs {
            let e = &o.report.energy;
            for c in 0..3 {
                let out = e.absorbed_w[c] + e.escaped_w[c] + e.unshot_w[c];
                let err = (out - e.emitted_w[c]).abs() / e.emitted_w[c];
                assert!(
                    err < 0.005,
                    "{method:?} {s:?} channel {c}: emitted {} vs absorbed + escaped {out}",
                    e.emitted_w[c]
                );
            }
            // The Cornell box is open at the front: some light must escape.
            assert!(e.escaped_w[0] > 0.1 * e.emitted_w[0]);
        }
        let reference = &runs[0].1.solution.radiosity;
        for (s, o) in &runs[1..] {
            if matches!((method, s), (Method::Hemicube { .. }, Solver::Shooting(_))) {
                // Shooter-row factors (see furnace_hemicube_shooting): compare group means.
                for (ga, gb) in runs[0].1.report.groups.iter().zip(&o.report.groups) {
                    for c in 0..3 {
                        let err = (ga.radiosity[c] - gb.radiosity[c]).abs() / ga.radiosity[c];
                        eprintln!(
                            "hemicube shooting vs gathering, {} channel {c}: {err:.2e}",
                            ga.name
                        );
                        assert!(
                            err < 0.04,
                            "{}: {} vs {}",
                            ga.name,
                            ga.radiosity[c],
                            gb.radiosity[c]
                        );
                    }
                }
                continue;
            }
            let mut worst: f64 = 0.0;
            for (a, b) in reference.iter().zip(&o.solution.radiosity) {
                for c in 0..3 {
                    worst =
                        worst.max((a[c] - b[c]).abs() / a[c].max(1e-3 * a.max_element().max(1e-9)));
                }
            }
            eprintln!(
                "{method:?}: {s:?} vs Gauss-Seidel worst per-patch relative difference {worst:.2e}"
            );
            assert!(worst < 0.01, "{method:?} {s:?}: {worst}");
        }
    }
}

#[test]
fn raycast_and_hemicube_agree_on_the_cornell_box() {
    let a = cornell(Solver::GAUSS_SEIDEL, Method::RAYCAST, 600);
    let b = cornell(Solver::GAUSS_SEIDEL, Method::HEMICUBE, 600);
    for (ga, gb) in a.report.groups.iter().zip(&b.report.groups) {
        for c in 0..3 {
            let err = (ga.radiosity[c] - gb.radiosity[c]).abs() / ga.radiosity[c];
            eprintln!(
                "{} channel {c}: raycast {:.4} hemicube {:.4}",
                ga.name, ga.radiosity[c], gb.radiosity[c]
            );
            assert!(
                err < 0.03,
                "{}: {} vs {}",
                ga.name,
                ga.radiosity[c],
                gb.radiosity[c]
            );
        }
    }
}

#[test]
fn thread_count_does_not_change_the_result() {
    let run = |threads: usize, solver: Solver, method: Method| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut settings = Settings {
                form_factors: method,
                solver,
                ..Settings::default()
            };
            settings.mesh.patches = Some(300);
            settings.render.width = Some(48);
            settings.render.height = Some(48);
            pipeline::run(builtin::cornell_box(), &settings, &|_| {}).unwrap()
        })
    };
    for (solver, method) in [
        (Solver::JACOBI, Method::RAYCAST),
        (Solver::GAUSS_SEIDEL, Method::HEMICUBE),
        (Solver::SHOOTING, Method::RAYCAST),
        (Solver::default(), Method::RAYCAST),
    ] {
        let a = run(1, solver, method);
        let b = run(3, solver, method);
        assert_eq!(
            a.solution.radiosity, b.solution.radiosity,
            "{solver:?} {method:?}"
        );
        assert_eq!(a.image.unwrap().pixels, b.image.unwrap().pixels);
    }
}

#[test]
fn same_seed_same_result_other_seed_other_noise() {
    let run = |seed| cornell_seeded(seed);
    let (a, b, c) = (run(1), run(1), run(2));
    assert_eq!(a, b);
    assert_ne!(a, c, "the seed drives the shadow-ray jitter");
}

fn cornell_seeded(seed: u64) -> Vec<DVec3> {
    let mut settings = Settings {
        solver: Solver::GAUSS_SEIDEL,
        seed,
        ..Settings::default()
    };
    settings.mesh.patches = Some(200);
    settings.render.enabled = false;
    pipeline::run(builtin::cornell_box(), &settings, &|_| {})
        .unwrap()
        .solution
        .radiosity
}

/// Hierarchical radiosity with clustering: the furnace on the closed box, where every link
/// level (cluster-cluster, cluster-element, element-element) must add up to the full
/// hemisphere for every leaf. `corrections`: the ray-cast corrections after the links (0:
/// the links' own answer, which must converge with the tolerance).
fn hierarchical_furnace(rho: f64, tolerance: f64, corrections: usize) -> f64 {
    let ke = 1.0;
    let scene = scene_of(closed_box(1.0, 0.7, 0.5), rho, ke);
    let mut settings = Settings {
        solver: Solver::Hierarchical(radiosity::solve::hierarchical::HierarchySettings {
            tolerance,
            solve_tolerance: 1e-7,
            max_sweeps: 1000,
            gather_corrections: corrections,
            ..Default::default()
        }),
        ..Settings::default()
    };
    settings.render.enabled = false;
    let o = pipeline::run(scene, &settings, &|_| {}).unwrap();
    let want = std::f64::consts::PI * ke / (1.0 - rho);
    let area: f64 = o.mesh.patches.iter().map(|p| p.area).sum();
    let (mut worst, mut mean) = (0.0f64, 0.0);
    for (p, b) in o.mesh.patches.iter().zip(&o.solution.radiosity) {
        let e = ((b.x - want) / want).abs();
        worst = worst.max(e);
        mean += e * p.area / area;
    }
    let h = o.report.hierarchy.as_ref().unwrap();
    // Closed box: nothing may escape; what the links miss of the hemisphere shows up here.
    let escaped = o.report.energy.escaped_w[0] / o.report.energy.emitted_w[0];
    eprintln!(
        "hierarchical furnace rho {rho} tolerance {tolerance:e}, {corrections} corrections: {} leaves, {} links, area-mean error {mean:.2e}, worst {worst:.2e}, escaped {escaped:.2e}",
        h.leaves, h.links
    );
    assert!(escaped.abs() < 0.005, "closed box leaks {escaped}");
    mean
}

#[test]
fn hierarchical_furnace_holds_and_converges() {
    // Measured: 6.2e-3, 3.1e-3, 1.4e-3 at rho 0.5; 3.0e-3 at rho 0.9 (tolerance 1e-4).
    let errors: Vec<f64> = [1e-3, 1e-4, 1e-5]
        .iter()
        .map(|&t| hierarchical_furnace(0.5, t, 0))
        .collect();
    assert!(errors[1] < 0.005 && errors[2] < 0.005, "furnace {errors:?}");
    assert!(
        errors[0] > errors[1] && errors[1] > errors[2],
        "a tighter tolerance must give a more accurate answer: {errors:?}"
    );
    let mean = hierarchical_furnace(0.9, 1e-4, 0);
    assert!(mean < 0.005, "furnace rho 0.9: {mean}");
    // With the defaults' ray-cast corrections the answer rests on the gathers, whose noise
    // (4 points x 64 rays per leaf) does not shrink with the tolerance: measured 1.6e-3 at
    // rho 0.5 for every tolerance. It must hold the furnace all the same, also at rho 0.9,
    // where a bias in the gathers would be multiplied by 1 / (1 - rho) = 10.
    for rho in [0.5, 0.9] {
        let mean = hierarchical_furnace(rho, 1e-4, 2);
        assert!(mean < 0.005, "corrected furnace rho {rho}: {mean}");
    }
}

/// The report's power balance holds to the solver's residual on a coarse mesh, where the
/// point-sampled form factors are far from reciprocal: escaped power is what the solution's
/// columns do not deliver, not the rows' view of the openings (which was off by 2.4 % at 60
/// patches), and a closed box lets (almost) nothing escape.
#[test]
fn energy_balances_to_the_residual_on_a_coarse_mesh() {
    for (solver, method) in [
        (Solver::GAUSS_SEIDEL, Method::RAYCAST),
        (Solver::JACOBI, Method::RAYCAST),
        (Solver::GAUSS_SEIDEL, Method::HEMICUBE),
    ] {
        let o = cornell(solver, method, 60);
        let e = &o.report.energy;
        for c in 0..3 {
            let out = e.absorbed_w[c] + e.escaped_w[c] + e.unshot_w[c];
            let err = (out / e.emitted_w[c] - 1.0).abs();
            eprintln!("{solver:?} {method:?} channel {c}: balance {err:.2e}");
            assert!(err < 1e-3, "{solver:?} {method:?} channel {c}: {err}");
        }
    }
    let scene = scene_of(closed_box(1.0, 0.7, 0.5), 0.5, 1.0);
    let mut settings = Settings {
        solver: to_tolerance(Solver::GAUSS_SEIDEL, 1e-7),
        ..Settings::default()
    };
    settings.mesh.patch_size = Some(0.25);
    settings.render.enabled = false;
    let o = pipeline::run(scene, &settings, &|_| {}).unwrap();
    let e = &o.report.energy;
    let escaped = e.escaped_w[0] / e.emitted_w[0];
    eprintln!("closed box: escaped share {escaped:.2e}");
    assert!(escaped.abs() < 5e-3, "a closed box leaks {escaped}");
}
