//! Ray sets for benchmarks: the distribution of random patch-to-patch occlusion
//! segments (random triangles i and j, uniform points on each, only pairs that face each other,
//! end points lifted off their surfaces by 1e-4 of the scene diagonal), and the binary record
//! layout of ray files: little-endian f32 x 7 per ray (origin xyz, unit direction xyz, t_max).

use glam::Vec3;
use rand::{Rng, SeedableRng};

/// One ray: origin, unit direction, and the far end of the segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub o: Vec3,
    /// Unit direction.
    pub d: Vec3,
    /// Segment length.
    pub t_max: f32,
}

/// `n` random patch-to-patch segments over `tris`, deterministic for `seed`.
pub fn patch_to_patch(tris: &[[Vec3; 3]], n: usize, seed: u64) -> Vec<Ray> {
    let mut out = Vec::with_capacity(n);
    if tris.len() < 2 {
        return out;
    }
    let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for t in tris {
        for p in t {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    let lift = 1e-4 * (hi - lo).length();
    let point = |t: &[Vec3; 3], rng: &mut rand_pcg::Pcg32| {
        let (mut a, mut b): (f32, f32) = (rng.gen(), rng.gen());
        if a + b > 1.0 {
            a = 1.0 - a;
            b = 1.0 - b;
        }
        t[0] + (t[1] - t[0]) * a + (t[2] - t[0]) * b
    };
    let normal = |t: &[Vec3; 3]| (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
    let mut tries = 0usize;
    while out.len() < n && tries < 1000 * n.max(1) {
        tries += 1;
        let (i, j) = (rng.gen_range(0..tris.len()), rng.gen_range(0..tris.len()));
        let (pi, pj) = (point(&tris[i], &mut rng), point(&tris[j], &mut rng));
        let (ni, nj) = (normal(&tris[i]), normal(&tris[j]));
        let d = pj - pi;
        if i == j || d.dot(ni) <= 0.0 || d.dot(nj) >= 0.0 {
            continue;
        }
        let (o, e) = (pi + ni * lift, pj + nj * lift);
        let len = (e - o).length();
        if len > 0.0 && len.is_finite() {
            out.push(Ray {
                o,
                d: (e - o) / len,
                t_max: len,
            });
        }
    }
    out
}

/// Serializes rays as little-endian f32 records of 7 values.
pub fn to_bytes(rays: &[Ray]) -> Vec<u8> {
    let mut b = Vec::with_capacity(rays.len() * 28);
    for r in rays {
        for v in [r.o.x, r.o.y, r.o.z, r.d.x, r.d.y, r.d.z, r.t_max] {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b
}

/// Parses ray records; None when the length is not a multiple of 28 bytes.
pub fn from_bytes(b: &[u8]) -> Option<Vec<Ray>> {
    if !b.len().is_multiple_of(28) {
        return None;
    }
    let f = |k: usize| f32::from_le_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]);
    Some(
        (0..b.len() / 28)
            .map(|r| {
                let k = r * 28;
                Ray {
                    o: Vec3::new(f(k), f(k + 4), f(k + 8)),
                    d: Vec3::new(f(k + 12), f(k + 16), f(k + 20)),
                    t_max: f(k + 24),
                }
            })
            .collect(),
    )
}
