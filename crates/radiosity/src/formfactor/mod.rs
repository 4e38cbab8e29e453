//! Form factors F_ij: the share of the power leaving patch i that arrives at patch j, with
//! visibility. Two techniques, one file each:
//!
//! - [`hemicube`]: Cohen & Greenberg 1985, software-rasterized on the CPU.
//! - [`raycast`]: analytic point-to-polygon form factors (Baum et al. 1989) integrated over
//!   stratified points of patch i, times visibility from shadow rays through the BVH
//!   (Wallace, Elmquist & Haines 1989).
//!
//! Both compute one *row* at a time (all F_ij for one i) plus the share that reaches the black
//! back sides of patches; what is left (1 - sum_j F_ij - back) escapes the scene. The gathering
//! solvers store all rows ([`FormFactorMatrix`]); the shooting solver computes rows on demand.
//! Rows are independent and seeded per (i, j), so results do not depend on the thread count.

pub mod analytic;
pub mod hemicube;
pub mod raycast;

use crate::accel::Bvh;
use crate::error::{Error, Result};
use crate::mesh::PatchMesh;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Form-factor technique and its settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "lowercase")]
pub enum Method {
    /// Hemicube with `resolution` pixels across the top face.
    Hemicube {
        /// Pixels across the top face (the side faces are half as tall).
        resolution: u32,
        /// Hemicubes per side on each patch (points^2 hemicubes, averaged; 1 = at the centroid).
        points: u32,
    },
    /// Analytic point-to-polygon with ray-cast visibility.
    Raycast {
        /// Points per side on the receiving patch (samples^2 points, one shadow ray each per pair).
        samples: u32,
    },
}

impl Method {
    /// Default hemicube.
    pub const HEMICUBE: Method = Method::Hemicube {
        resolution: 256,
        points: 1,
    };
    /// Default ray casting.
    pub const RAYCAST: Method = Method::Raycast { samples: 2 };
}

/// Everything a row computation needs.
pub struct Context<'a> {
    /// The patches.
    pub mesh: &'a PatchMesh,
    /// Occluders: the scene's triangles.
    pub occluders: &'a Bvh,
    /// Scene bounding-box diagonal, for offsets.
    pub scale: f64,
    /// Seed for the stratified jitter.
    pub seed: u64,
    /// Both sides of every patch reflect.
    pub two_sided: bool,
}

/// Scratch memory of one worker thread (opaque: [`Method::scratch`] makes it).
pub struct Scratch(Kind);

/// The buffers of each technique.
enum Kind {
    /// Hemicube buffers.
    Hemicube(hemicube::Buffers),
    /// Ray-casting buffers: polygon clipping, and the receivers' sample points for columns.
    Raycast(Vec<glam::DVec3>, Vec<raycast::Receiver>),
}

impl Method {
    /// Allocates the scratch a row computation needs.
    pub fn scratch(&self) -> Scratch {
        match *self {
            Method::Hemicube { resolution, .. } => {
                Scratch(Kind::Hemicube(hemicube::Buffers::new(resolution)))
            }
            Method::Raycast { .. } => Scratch(Kind::Raycast(Vec::new(), Vec::new())),
        }
    }

    /// Computes row `i`: `out[j] = F_ij` (out must have one entry per patch); returns the
    /// share that reaches back sides of patches.
    pub fn row(&self, ctx: &Context, i: usize, out: &mut [f32], scratch: &mut Scratch) -> f64 {
        out.iter_mut().for_each(|f| *f = 0.0);
        match (*self, &mut scratch.0) {
            (Method::Hemicube { points, .. }, Kind::Hemicube(buf)) => {
                hemicube::row(ctx, i, points, out, buf)
            }
            (Method::Raycast { samples }, Kind::Raycast(buf, _)) => {
                raycast::row(ctx, i, samples, out, buf)
            }
            (m, _) => {
                *scratch = m.scratch();
                self.row(ctx, i, out, scratch)
            }
        }
    }

    /// What one shot of patch `i` delivers: `out[j]` is the irradiance arriving at j per unit
    /// radiosity of i, i.e. F_ji. Ray casting computes F_ji at each receiver j (Wallace et al.
    /// 1989), exactly the values the gathering rows hold; the hemicube computes the shooter's
    /// row and uses reciprocity, F_ji = F_ij A_i / A_j (Cohen et al. 1988). Returns the
    /// shooter's back-side share when it is known from this computation.
    pub fn column(
        &self,
        ctx: &Context,
        i: usize,
        out: &mut [f32],
        scratch: &mut Scratch,
    ) -> Option<f64> {
        match *self {
            Method::Hemicube { .. } => {
                let back = self.row(ctx, i, out, scratch);
                let ai = ctx.mesh.patches[i].area;
                for (o, p) in out.iter_mut().zip(&ctx.mesh.patches) {
                    *o = (*o as f64 * ai / p.area) as f32;
                }
                Some(back)
            }
            Method::Raycast { samples } => {
                let receivers = match &mut scratch.0 {
                    Kind::Raycast(_, r) => r,
                    _ => {
                        *scratch = self.scratch();
                        return self.column(ctx, i, out, scratch);
                    }
                };
                raycast::column(ctx, i, samples, out, receivers);
                None
            }
        }
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Method::Hemicube { points, .. } if !(1..=8).contains(&points) => Err(Error::Setting(
                format!("`form_factors.points` {points} (hemicubes per side) must be between 1 and 8"),
            )),
            Method::Hemicube { resolution, .. } if !(8..=4096).contains(&resolution) => {
                Err(Error::Setting(format!(
                    "`form_factors.resolution` {resolution} (hemicube pixels) must be between 8 and 4096"
                )))
            }
            Method::Raycast { samples } if !(1..=16).contains(&samples) => Err(Error::Setting(
                format!("`form_factors.samples` {samples} (ray-cast points per side) must be between 1 and 16"),
            )),
            _ => Ok(()),
        }
    }
}

/// All rows, dense, row-major (f32: the entries are averages of at most a few thousand terms).
pub struct FormFactorMatrix {
    /// Number of patches.
    pub n: usize,
    /// `f[i * n + j] = F_ij`.
    pub f: Vec<f32>,
    /// Per row, the share reaching black back sides.
    pub back: Vec<f64>,
}

impl FormFactorMatrix {
    /// Bytes a dense matrix for `n` patches needs.
    pub fn bytes_for(n: usize) -> u128 {
        (n as u128) * (n as u128) * 4 + (n as u128) * 8
    }

    /// Computes every row; `progress(rows_done)` is called now and then.
    pub fn compute(
        method: Method,
        ctx: &Context,
        progress: &(dyn Fn(usize) + Sync),
    ) -> FormFactorMatrix {
        let n = ctx.mesh.patches.len();
        let mut f = vec![0f32; n * n];
        let done = std::sync::atomic::AtomicUsize::new(0);
        let back: Vec<f64> = f
            .par_chunks_mut(n.max(1))
            .enumerate()
            .map_init(
                || method.scratch(),
                |scratch, (i, row)| {
                    let b = method.row(ctx, i, row, scratch);
                    let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    if d.is_multiple_of(64) || d == n {
                        progress(d);
                    }
                    b
                },
            )
            .collect();
        FormFactorMatrix { n, f, back }
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.f[i * self.n..(i + 1) * self.n]
    }
}
