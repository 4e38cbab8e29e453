//! Progressive refinement radiosity (Cohen, Chen, Wallace & Greenberg 1988, "A progressive
//! refinement approach to fast radiosity image generation"): Southwell iteration that, at each
//! step, shoots the unshot radiosity dB_i of the patch with the most unshot power A_i dB_i:
//! for every j, B_j and dB_j grow by rho_j dB_i F_ji (the column of the shooter, see
//! [`Method::column`]). Stores no matrix: one column per shot.
//!
//! Stops when the unshot power is below `tolerance` times the emitted power. The ambient term
//! (the unshot power spread uniformly, times the mean interreflection factor 1/(1 - rho_avg))
//! gives a plausible early display; it is reported and added only when `ambient` is set.
//! Ties in the shooter choice go to the lower index, so the result is deterministic.

use super::{source, source_power, Shooting, Solution};
use crate::formfactor::{Context, Method};
use crate::mesh::PatchMesh;
use glam::DVec3;

/// Solves by shooting; `progress(shots, residual)`.
pub fn solve(
    mesh: &PatchMesh,
    method: Method,
    ctx: &Context,
    settings: &Shooting,
    progress: &(dyn Fn(usize, f64) + Sync),
) -> Solution {
    let n = mesh.patches.len();
    // pi Ke, plus the reflected first shot of the luminaires (already arrived: irradiance).
    let e0 = source(mesh);
    let power = source_power(mesh).element_sum();
    let mut b = e0.clone();
    let mut unshot = e0;
    let mut irradiance = if mesh.direct.len() == n {
        mesh.direct.clone()
    } else {
        vec![DVec3::ZERO; n]
    };
    let mut escaped = DVec3::ZERO;
    let mut back = DVec3::ZERO;
    let mut row = vec![0f32; n];
    let mut column = vec![0f32; n];
    let mut back_cache: Vec<Option<f64>> = vec![None; n];
    let mut scratch = method.scratch();
    let max = if settings.max_shots == 0 {
        50 * n.max(1)
    } else {
        settings.max_shots
    };
    let mut shots = 0;
    let unshot_power = |u: &[DVec3]| -> f64 {
        u.iter()
            .zip(&mesh.patches)
            .map(|(d, p)| d.element_sum() * p.area)
            .sum()
    };
    let mut residual = if power > 0.0 {
        unshot_power(&unshot) / power
    } else {
        0.0
    };
    while residual > settings.tolerance && shots < max {
        let (mut best, mut best_p) = (0usize, -1.0f64);
        for (i, (d, p)) in unshot.iter().zip(&mesh.patches).enumerate() {
            let w = d.element_sum() * p.area;
            if w > best_p {
                best = i;
                best_p = w;
            }
        }
        let i = best;
        let db = unshot[i];
        unshot[i] = DVec3::ZERO;
        let ai = mesh.patches[i].area;
        let known_back = method.column(ctx, i, &mut column, &mut scratch);
        let back_share = match (known_back, back_cache[i]) {
            (Some(b), _) | (None, Some(b)) => b,
            (None, None) => method.row(ctx, i, &mut row, &mut scratch),
        };
        back_cache[i] = Some(back_share);
        // Share of i's power that reaches fronts: sum_j A_j F_ji / A_i.
        let mut row_sum = 0.0;
        for (j, f) in column.iter().enumerate() {
            if *f == 0.0 {
                continue;
            }
            let f = *f as f64;
            let pj = &mesh.patches[j];
            row_sum += f * pj.area / ai;
            let arriving = db * f;
            irradiance[j] += arriving;
            let reflected = pj.rho * arriving;
            b[j] += reflected;
            unshot[j] += reflected;
        }
        escaped += db * ai * (1.0 - row_sum - back_share).max(0.0);
        back += db * ai * back_share;
        shots += 1;
        residual = unshot_power(&unshot) / power;
        if shots % 16 == 0 || residual <= settings.tolerance {
            progress(shots, residual);
        }
    }
    let unshot_w: DVec3 = unshot
        .iter()
        .zip(&mesh.patches)
        .map(|(d, p)| *d * p.area)
        .sum();
    let mut ambient = DVec3::ZERO;
    if settings.ambient {
        let area: f64 = mesh.total_area();
        let rho_avg: DVec3 = mesh.patches.iter().map(|p| p.rho * p.area).sum::<DVec3>() / area;
        ambient = unshot_w / area / (DVec3::ONE - rho_avg);
        for (bj, p) in b.iter_mut().zip(&mesh.patches) {
            *bj += p.rho * ambient;
        }
    }
    Solution {
        radiosity: b,
        irradiance,
        iterations: shots,
        residual,
        escaped_w: escaped,
        back_absorbed_w: back,
        unshot_w,
        ambient,
    }
}
