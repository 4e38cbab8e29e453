//! Irradiance cache for the final gather: the indirect irradiance is gathered with many rays at
//! sparse records and interpolated between them, instead of a few noisy rays per pixel.
//!
//! Method: Ward, Rubinstein and Clear 1988, "A ray tracing solution for diffuse
//! interreflection". A record at x_i (normal n_i) holds the indirect irradiance E_i gathered
//! from the radiosity solution with `rays` stratified cosine-distributed rays, and R_i, the
//! harmonic mean distance of the surfaces those rays hit (small near corners and contacts,
//! where the irradiance changes fast). Its error estimate at x (normal n) is
//! eps_i(x) = |x - x_i| / R_i + sqrt(1 - n . n_i); records with eps_i < a (`accuracy`), not in
//! front of x, are blended with weights 1 - eps_i / a, which fall to zero at the edge of a
//! record's reach, so the interpolated irradiance has no seams (Tabellion and Lamorlette 2004
//! use such a kernel). R_i is clamped so that a record reaches between 1 and 24 pixels
//! (`MIN_REACH_PX`, `MAX_REACH_PX`), as in Tabellion and Lamorlette's screen-space limits:
//! records are neither denser than pixels nor so sparse that a gradual change is missed.
//!
//! Placement is in screen space and deterministic: the pixel centres' visible points on a grid
//! of spacing 16, 8, 4, 2 and 1 pixels are visited level by level; a point that the records of
//! the coarser levels do not cover gets a record. Records of one level are gathered in
//! parallel with a per-pixel seed and added in pixel order, so the cache is the same for any
//! thread count. Every pixel centre ends up covered; a camera sample elsewhere in its pixel
//! that no record reaches tries twice the accuracy, then (at a silhouette) falls back to
//! per-sample gathering.
//!
//! Direct light is not cached: it is still sampled per camera sample (exact soft shadows).

use super::gather::gather_hemisphere;
use super::view::SceneView;
use crate::scene::Camera;
use glam::DVec3;
use rayon::prelude::*;

/// Smallest reach of a record, in pixels at its distance.
const MIN_REACH_PX: f64 = 1.0;
/// Largest reach of a record, in pixels at its distance.
const MAX_REACH_PX: f64 = 24.0;
/// Grid spacing of the first placement level, pixels.
const FIRST_SPACING: u32 = 16;
/// Bin size of the screen-space lookup grid, pixels.
const TILE: u32 = 8;
/// A camera sample away from its pixel's centre that no record reaches at accuracy a tries
/// this multiple of a before falling back to gathering (placement only guarantees the centres).
const RELAXED: f64 = 2.0;

/// One cached irradiance sample.
#[derive(Clone, Copy, Debug)]
struct Record {
    x: DVec3,
    n: DVec3,
    /// Harmonic mean distance, clamped.
    r: f64,
    /// Indirect irradiance, W/m^2 per channel.
    e: DVec3,
}

/// The records of one image and a screen-space grid to find them.
#[derive(Clone, Debug)]
pub struct IrradianceCache {
    records: Vec<Record>,
    accuracy: f64,
    tiles_x: u32,
    tiles_y: u32,
    /// Records that may reach each tile.
    bins: Vec<Vec<u32>>,
    /// Gather rays cast for the records.
    pub rays: u64,
}

impl IrradianceCache {
    /// Places and gathers the records for `camera`'s image: `rays` gather rays per record
    /// (rounded up to a square), accuracy `a` (Ward's; smaller is denser), `seed` for the rays.
    /// An accuracy outside (0, 1] (refused by `Settings::validate`) is taken as 1.
    pub fn build(view: &SceneView, camera: &Camera, rays: u32, a: f64, seed: u64) -> Self {
        let a = if a > 0.0 && a <= 1.0 { a } else { 1.0 };
        let (w, h) = (camera.width, camera.height);
        let eye = DVec3::from(camera.eye);
        // World size of a pixel at unit distance.
        let pixel_angle = 2.0 * (0.5 * camera.fov_y_deg.to_radians()).tan() / h as f64;
        let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let mut cache = IrradianceCache {
            records: Vec::new(),
            accuracy: a,
            tiles_x,
            tiles_y,
            bins: vec![Vec::new(); (tiles_x * tiles_y) as usize],
            rays: 0,
        };
        // The front-facing visible point at each pixel centre.
        let gbuffer: Vec<Option<(DVec3, DVec3)>> = (0..w * h)
            .into_par_iter()
            .map(|k| {
                let (px, py) = (k % w, k / w);
                let d = camera.ray_direction(px as f64 + 0.5, py as f64 + 0.5);
                let hit = view.hit(eye, d, 0.0, f64::INFINITY)?;
                hit.front.then(|| {
                    (
                        eye + d * hit.t,
                        view.mesh.patches[hit.patch as usize].normal,
                    )
                })
            })
            .collect();
        let side = ((rays.max(1) as f64).sqrt().ceil() as u32).max(1);
        let mut spacing = FIRST_SPACING;
        loop {
            let candidates: Vec<u32> = (0..w * h)
                .filter(|&k| {
                    let (px, py) = (k % w, k / w);
                    let on = px % spacing == 0 && py % spacing == 0;
                    let earlier = spacing < FIRST_SPACING
                        && px % (2 * spacing) == 0
                        && py % (2 * spacing) == 0;
                    on && !earlier
                })
                .filter(|&k| {
                    gbuffer[k as usize]
                        .is_some_and(|(x, n)| cache.interpolate(k % w, k / w, x, n, a).is_none())
                })
                .collect();
            let new: Vec<(u32, Record)> = candidates
                .par_iter()
                .map(|&k| {
                    let (x, n) = gbuffer[k as usize].expect("candidates have a visible point");
                    let mut rng = rand_pcg::Pcg32::new(
                        crate::formfactor::raycast::pair_seed(
                            seed ^ 0x1c4e_5a7f,
                            k as usize,
                            spacing as usize,
                        ),
                        0x2545_f491_4f6c_dd1d,
                    );
                    let (e, harmonic) = gather_hemisphere(view, x, n, side, &mut rng);
                    let footprint = (x - eye).length() * pixel_angle;
                    let r =
                        harmonic.clamp(MIN_REACH_PX * footprint / a, MAX_REACH_PX * footprint / a);
                    (k, Record { x, n, r, e })
                })
                .collect();
            cache.rays += new.len() as u64 * (side * side) as u64;
            for (k, rec) in new {
                cache.insert(k % w, k / w, rec, eye, pixel_angle);
            }
            if spacing == 1 {
                break;
            }
            spacing /= 2;
        }
        cache
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// True when there are no records.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Adds a record made at pixel (px, py) to the bins of every tile it may reach.
    fn insert(&mut self, px: u32, py: u32, rec: Record, eye: DVec3, pixel_angle: f64) {
        let id = self.records.len() as u32;
        // World reach a R, seen from the eye no nearer than its distance minus that reach,
        // with 50 % margin for the wider pixels off the image centre.
        let reach = RELAXED * self.accuracy * rec.r;
        let dist = ((rec.x - eye).length() - reach).max(1e-9);
        let px_reach = (1.5 * reach / (dist * pixel_angle)).ceil().min(1e6) as i64 + 1;
        let (x0, x1) = (px as i64 - px_reach, px as i64 + px_reach);
        let (y0, y1) = (py as i64 - px_reach, py as i64 + px_reach);
        let t = TILE as i64;
        let tx = (x0.max(0) / t)..=(x1.min(self.tiles_x as i64 * t - 1) / t);
        for ty in (y0.max(0) / t)..=(y1.min(self.tiles_y as i64 * t - 1) / t) {
            for tx in tx.clone() {
                self.bins[(ty * self.tiles_x as i64 + tx) as usize].push(id);
            }
        }
        self.records.push(rec);
    }

    /// Interpolated indirect irradiance at x (normal n) seen through pixel (px, py), or None
    /// when no record reaches it, not even at the relaxed accuracy.
    pub fn lookup(&self, px: u32, py: u32, x: DVec3, n: DVec3) -> Option<DVec3> {
        self.interpolate(px, py, x, n, self.accuracy)
            .or_else(|| self.interpolate(px, py, x, n, RELAXED * self.accuracy))
    }

    /// The records' blend at accuracy `a`, or None when none reaches x.
    fn interpolate(&self, px: u32, py: u32, x: DVec3, n: DVec3, a: f64) -> Option<DVec3> {
        let tile =
            (py / TILE).min(self.tiles_y - 1) * self.tiles_x + (px / TILE).min(self.tiles_x - 1);
        let (mut sum, mut weight) = (DVec3::ZERO, 0.0);
        for &i in &self.bins[tile as usize] {
            let r = &self.records[i as usize];
            let cos = n.dot(r.n);
            if cos <= 0.0 {
                continue;
            }
            let dx = x - r.x;
            // A record in front of x sees surroundings that x does not (Ward's test).
            if dx.dot(n + r.n) * 0.5 < -1e-3 * r.r {
                continue;
            }
            let eps = dx.length() / r.r + (1.0 - cos).max(0.0).sqrt();
            if eps < a {
                let wgt = 1.0 - eps / a;
                sum += r.e * wgt;
                weight += wgt;
            }
        }
        (weight > 0.0).then(|| sum / weight)
    }
}
