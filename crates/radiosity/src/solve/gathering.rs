//! Gathering solvers over the stored form-factor matrix: Jacobi (every patch gathers from the
//! previous sweep; rows in parallel) and Gauss-Seidel (patches gather in order, using the values
//! already updated in this sweep; sequential, converges in about half the sweeps).
//! Both stop when sum_i A_i |B_i^new - B_i^old| (summed over channels) falls below `tolerance`
//! times the emitted power, or after `max_sweeps` sweeps (0 = 1000).

use super::{source, source_power, Iterative, Solution};
use crate::formfactor::FormFactorMatrix;
use crate::mesh::PatchMesh;
use glam::DVec3;
use rayon::prelude::*;

fn gather(row: &[f32], b: &[DVec3]) -> DVec3 {
    let mut acc = DVec3::ZERO;
    for (f, bj) in row.iter().zip(b) {
        if *f != 0.0 {
            acc += *bj * *f as f64;
        }
    }
    acc
}

/// Solves with Jacobi (`gauss_seidel = false`) or Gauss-Seidel sweeps.
pub fn solve(
    mesh: &PatchMesh,
    ff: &FormFactorMatrix,
    settings: &Iterative,
    gauss_seidel: bool,
    progress: &(dyn Fn(usize, f64) + Sync),
) -> Solution {
    let n = mesh.patches.len();
    // pi Ke, plus the reflected first shot of the luminaires.
    let e0 = source(mesh);
    let power = source_power(mesh).element_sum().max(1e-300);
    let mut b = e0.clone();
    let max = if settings.max_sweeps == 0 {
        1000
    } else {
        settings.max_sweeps
    };
    let mut residual = f64::INFINITY;
    let mut sweeps = 0;
    while sweeps < max && residual > settings.tolerance {
        let change;
        if gauss_seidel {
            let mut c = 0.0;
            for i in 0..n {
                let p = &mesh.patches[i];
                let new = e0[i] + p.rho * gather(ff.row(i), &b);
                c += (new - b[i]).abs().element_sum() * p.area;
                b[i] = new;
            }
            change = c;
        } else {
            let new: Vec<DVec3> = (0..n)
                .into_par_iter()
                .map(|i| e0[i] + mesh.patches[i].rho * gather(ff.row(i), &b))
                .collect();
            change = new
                .iter()
                .zip(&b)
                .zip(&mesh.patches)
                .map(|((x, y), p)| (*x - *y).abs().element_sum() * p.area)
                .sum();
            b = new;
        }
        sweeps += 1;
        residual = change / power;
        progress(sweeps, residual);
        if power <= 1e-300 {
            break;
        }
    }
    let irradiance: Vec<DVec3> = (0..n)
        .into_par_iter()
        .map(|i| gather(ff.row(i), &b) + mesh.direct.get(i).copied().unwrap_or(DVec3::ZERO))
        .collect();
    // Power bookkeeping from the columns, the way the solution moves power: of the A_i B_i
    // leaving patch i, sum_j A_j F_ji B_i arrives at the other fronts (F_ji is what j's row
    // gathers from i). The rows' own deficit, 1 - sum_j F_ij, measures what i *sees* of the
    // openings; with point-sampled, not exactly reciprocal F it differs from what i's light
    // actually delivers, and the report's balance was off by 2.4 % at 60 patches. From the
    // columns, emitted = absorbed + escaped holds to the solver's residual.
    let mut delivered = vec![0.0f64; n];
    for j in 0..n {
        let aj = mesh.patches[j].area;
        for (d, f) in delivered.iter_mut().zip(ff.row(j)) {
            *d += aj * *f as f64;
        }
    }
    let mut escaped = DVec3::ZERO;
    let mut back = DVec3::ZERO;
    for i in 0..n {
        let ai = mesh.patches[i].area;
        back += b[i] * (ai * ff.back[i]);
        escaped += b[i] * (ai - delivered[i] - ai * ff.back[i]);
    }
    Solution {
        radiosity: b,
        irradiance,
        iterations: sweeps,
        residual: if residual.is_finite() { residual } else { 0.0 },
        escaped_w: escaped,
        back_absorbed_w: back,
        unshot_w: DVec3::ZERO,
        ambient: DVec3::ZERO,
    }
}
