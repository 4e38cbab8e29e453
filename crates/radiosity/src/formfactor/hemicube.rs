//! Hemicube form factors (Cohen & Greenberg 1985, "The hemi-cube: a radiosity solution for
//! complex environments").
//!
//! A half cube of side 2 is placed at the centroid of patch i: a top face of `res x res`
//! pixels at height 1 and four side faces of `res x res/2` pixels. Every other patch is
//! transformed into the hemicube frame, clipped to the front of each face, projected and
//! scan-converted with a z-buffer; each pixel then holds the nearest patch. A pixel's delta form
//! factor is dA / (pi (x^2 + y^2 + 1)^2) on the top face and z dA / (pi (y^2 + z^2 + 1)^2) on a
//! side face; they sum to 1 over the hemicube, so the row sums to 1 minus the share of
//! uncovered pixels (escaped) and back-facing patches.
//!
//! Settings: `resolution` (default 256). Errors: aliasing when a patch covers few pixels
//! (about 1/res^2 of the hemisphere per pixel) and the point-at-centroid assumption for patches
//! that are large or close compared to their distance.

use super::Context;
use crate::geom::{clip_to_plane, polygon_area_vector};
use crate::sample;
use glam::DVec3;
use std::f64::consts::PI;

/// Per-thread buffers: depth and patch id per pixel, and the delta form factors.
pub(crate) struct Buffers {
    res: usize,
    depth: Vec<f64>,
    id: Vec<u32>,
    /// Delta form factors of the top face, then of one side face (all sides are the same).
    delta_top: Vec<f64>,
    delta_side: Vec<f64>,
    local: Vec<[DVec3; 4]>,
    clip_a: Vec<DVec3>,
    clip_b: Vec<DVec3>,
}

const NONE: u32 = u32::MAX;

impl Buffers {
    /// Buffers for a hemicube of `res` pixels across the top face.
    pub fn new(res: u32) -> Buffers {
        let res = (res as usize).max(2) & !1;
        let half = res / 2;
        let da = (2.0 / res as f64) * (2.0 / res as f64);
        let c = |k: usize| -1.0 + (k as f64 + 0.5) * 2.0 / res as f64;
        let mut delta_top = Vec::with_capacity(res * res);
        for y in 0..res {
            for x in 0..res {
                let (u, v) = (c(x), c(y));
                delta_top.push(da / (PI * (u * u + v * v + 1.0).powi(2)));
            }
        }
        let mut delta_side = Vec::with_capacity(res * half);
        for z in 0..half {
            for x in 0..res {
                let (u, w) = (c(x), (z as f64 + 0.5) * 2.0 / res as f64);
                delta_side.push(w * da / (PI * (u * u + w * w + 1.0).powi(2)));
            }
        }
        // The midpoint rule leaves the sum a little off 1; normalize so that a closed scene's
        // rows sum to exactly 1 (the furnace test depends on it).
        let total: f64 = delta_top.iter().sum::<f64>() + 4.0 * delta_side.iter().sum::<f64>();
        delta_top
            .iter_mut()
            .chain(delta_side.iter_mut())
            .for_each(|d| *d /= total);
        Buffers {
            res,
            depth: vec![0.0; res * res],
            id: vec![NONE; res * res],
            delta_top,
            delta_side,
            local: Vec::new(),
            clip_a: Vec::new(),
            clip_b: Vec::new(),
        }
    }
}

/// Face frames: the map from hemicube coordinates (u, v, w) to face coordinates (a, b, depth).
/// Top: looks along w. Sides: look along +u, -u, +v, -v, with b = w (up the side face).
const FACES: [fn(DVec3) -> DVec3; 5] = [
    |p| DVec3::new(p.x, p.y, p.z),
    |p| DVec3::new(p.y, p.z, p.x),
    |p| DVec3::new(-p.y, p.z, -p.x),
    |p| DVec3::new(-p.x, p.z, p.y),
    |p| DVec3::new(p.x, p.z, -p.y),
];

/// Computes row `i` into `out`; returns the share reaching back sides.
///
/// With `points > 1`, one hemicube is placed at each of `points x points` stratified points of
/// the patch (cell centres, weighted by cell area) and the rows are averaged: this integrates
/// over patch i instead of treating it as a point, which matters for close neighbours.
pub(crate) fn row(ctx: &Context, i: usize, points: u32, out: &mut [f32], buf: &mut Buffers) -> f64 {
    if points <= 1 {
        return row_at(ctx, i, ctx.mesh.patches[i].centroid, 1.0, out, buf);
    }
    let mut pts = Vec::new();
    let v: Vec<DVec3> = ctx.mesh.patches[i].vertices(ctx.mesh).collect();
    sample::cell_centres(&v, points, &mut pts);
    pts.iter()
        .map(|&(x, w)| row_at(ctx, i, x, w, out, buf))
        .sum()
}

/// Adds `w` times the hemicube row at point `x` of patch `i` to `out`; returns `w` times the
/// back-side share.
fn row_at(ctx: &Context, i: usize, x: DVec3, w: f64, out: &mut [f32], buf: &mut Buffers) -> f64 {
    let mesh = ctx.mesh;
    let pi = &mesh.patches[i];
    let n = pi.normal;
    // Tangent frame from the first edge, so the cube's orientation is fixed per patch.
    let first_edge =
        mesh.nodes[pi.corners[1] as usize].position - mesh.nodes[pi.corners[0] as usize].position;
    let t1 = (first_edge - n * first_edge.dot(n)).normalize_or(n.any_orthonormal_vector());
    let t2 = n.cross(t1);
    buf.local.clear();
    for p in &mesh.patches {
        let mut q = [DVec3::ZERO; 4];
        for (k, v) in p.vertices(mesh).enumerate() {
            let d = v - x;
            q[k] = DVec3::new(d.dot(t1), d.dot(t2), d.dot(n));
        }
        buf.local.push(q);
    }
    let res = buf.res;
    let half = res / 2;
    let near = 1e-9 * ctx.scale;
    let mut back = 0.0;
    for (f, face) in FACES.iter().enumerate() {
        let rows = if f == 0 { res } else { half };
        let npix = res * rows;
        buf.depth[..npix]
            .iter_mut()
            .for_each(|d| *d = f64::INFINITY);
        buf.id[..npix].iter_mut().for_each(|d| *d = NONE);
        for (j, pj) in mesh.patches.iter().enumerate() {
            if j == i {
                continue;
            }
            let q = &buf.local[j];
            let m = pj.n as usize;
            let mut any_front = false;
            buf.clip_a.clear();
            for qk in &q[..m] {
                let p = face(*qk);
                any_front |= p.z > near;
                buf.clip_a.push(p);
            }
            if !any_front {
                continue;
            }
            // Is the hemicube centre in front of patch j? (j's normal in hemicube frame.)
            let facing = (x - pj.centroid).dot(pj.normal) > 0.0;
            if !facing && ctx.two_sided {
                continue;
            }
            clip_to_plane(
                &buf.clip_a,
                DVec3::new(0.0, 0.0, near),
                DVec3::Z,
                &mut buf.clip_b,
            );
            if buf.clip_b.len() < 3 {
                continue;
            }
            raster(
                &buf.clip_b,
                j as u32,
                res,
                rows,
                &mut buf.depth,
                &mut buf.id,
            );
        }
        let delta = if f == 0 {
            &buf.delta_top
        } else {
            &buf.delta_side
        };
        for k in 0..npix {
            let id = buf.id[k];
            if id != NONE {
                let pj = &mesh.patches[id as usize];
                if (x - pj.centroid).dot(pj.normal) > 0.0 {
                    out[id as usize] += (w * delta[k]) as f32;
                } else {
                    back += w * delta[k];
                }
            }
        }
    }
    back
}

/// Scan-converts a convex polygon given in face coordinates (depth > 0) into `rows` rows of
/// `res` pixels covering a in [-1, 1], b in [-1, 1] (top) or [0, 1] (sides, `rows = res/2`).
fn raster(poly: &[DVec3], id: u32, res: usize, rows: usize, depth: &mut [f64], ids: &mut [u32]) {
    let scale = res as f64 / 2.0;
    let b0 = if rows == res { -1.0 } else { 0.0 };
    // Screen positions in pixel units.
    let mut s = [(0.0f64, 0.0f64); 8];
    let m = poly.len().min(8);
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for k in 0..m {
        let p = poly[k];
        let sx = (p.x / p.z + 1.0) * scale;
        let sy = (p.y / p.z - b0) * scale;
        s[k] = (sx, sy);
        xmin = xmin.min(sx);
        xmax = xmax.max(sx);
        ymin = ymin.min(sy);
        ymax = ymax.max(sy);
    }
    let x0 = (xmin - 0.5).ceil().max(0.0) as usize;
    let x1 = ((xmax - 0.5).floor()).min(res as f64 - 1.0);
    let y0 = (ymin - 0.5).ceil().max(0.0) as usize;
    let y1 = ((ymax - 0.5).floor()).min(rows as f64 - 1.0);
    if x1 < 0.0 || y1 < 0.0 || x1 < x0 as f64 || y1 < y0 as f64 {
        return;
    }
    let (x1, y1) = (x1 as usize, y1 as usize);
    // Orientation of the projected polygon, so the edge tests work for both windings.
    let mut area2 = 0.0;
    for k in 0..m {
        let (a, b) = (s[k], s[(k + 1) % m]);
        area2 += a.0 * b.1 - b.0 * a.1;
    }
    if area2 == 0.0 {
        return;
    }
    let sign = area2.signum();
    // Plane of the polygon in face coordinates: depth along the pixel ray (a, b, 1) is
    // c / (nf . (a, b, 1)).
    let nf = polygon_area_vector(&poly[..m]);
    let c = nf.dot(poly[0]);
    for y in y0..=y1 {
        let py = y as f64 + 0.5;
        let bq = py / scale + b0;
        for x in x0..=x1 {
            let px = x as f64 + 0.5;
            let mut inside = true;
            for k in 0..m {
                let (a, b) = (s[k], s[(k + 1) % m]);
                let e = (b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0);
                if e * sign < 0.0 {
                    inside = false;
                    break;
                }
            }
            if !inside {
                continue;
            }
            let aq = px / scale - 1.0;
            let denom = nf.x * aq + nf.y * bq + nf.z;
            let d = if denom != 0.0 {
                c / denom
            } else {
                f64::INFINITY
            };
            let k = y * res + x;
            if d < depth[k] {
                depth[k] = d;
                ids[k] = id;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delta_form_factors_sum_to_one() {
        let b = Buffers::new(128);
        let s: f64 = b.delta_top.iter().sum::<f64>() + 4.0 * b.delta_side.iter().sum::<f64>();
        assert!((s - 1.0).abs() < 1e-12, "{s}");
    }
}
