//! Irradiance cache for the final gather: the indirect irradiance is gathered with many rays at
//! sparse records and interpolated between them, instead of a few noisy rays per pixel.
//!
//! Method: Ward, Rubinstein and Clear 1988, "A ray tracing solution for diffuse
//! interreflection". A record at x_i (normal n_i) holds the indirect irradiance E_i gathered
//! from the radiosity solution with `rays` stratified cosine-distributed rays, and R_i, the
//! harmonic mean distance of the surfaces those rays hit (small near corners and contacts,
//! where the irradiance changes fast), and the irradiance's translational and rotational
//! gradients estimated from the same rays (Ward and Heckbert 1992), with which a record is
//! extrapolated to the points it serves (the change bounded to half its value: noisy gradients
//! at edges made bright blobs); R_i is also limited to E_i / |grad E_i|. Its error
//! estimate at x (normal n) is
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

use super::view::SceneView;
use crate::sample::{self, basis, cosine_dir, stratum, stream};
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

/// One cached irradiance sample: what a lookup tests, and what it reads when the test passes
/// (stored apart, so that the tests walk 56 bytes a record, not 224: the lookup was a third
/// of a 1920 x 1080 render's time).
#[derive(Clone, Copy, Debug)]
struct Record {
    key: Key,
    value: Value,
}

/// Where a record is and how far it reaches.
#[derive(Clone, Copy, Debug)]
struct Key {
    x: DVec3,
    n: DVec3,
    /// Harmonic mean distance, clamped.
    r: f64,
}

/// What a record holds.
#[derive(Clone, Copy, Debug)]
struct Value {
    /// Indirect irradiance, W/m^2 per channel.
    e: DVec3,
    /// Translational gradient per channel (dE_c/dx, world space, in the tangent plane).
    gt: [DVec3; 3],
    /// Rotational gradient per channel: E_c(n') ~ E_c + (n_i x n') . gr[c].
    gr: [DVec3; 3],
}

/// The records that may reach the points seen through one pixel, with their depth along the
/// pixel's axis, their reach at the cache's accuracy and a rounding margin
/// ([`IrradianceCache::pixel_candidates`]).
#[derive(Clone, Debug, Default)]
pub(crate) struct PixelCandidates {
    ids: Vec<u32>,
    depth: Vec<f64>,
    reach: Vec<f64>,
    margin: Vec<f64>,
    eye: DVec3,
    axis: DVec3,
}

/// The records of one image and a screen-space grid to find them.
#[derive(Clone, Debug)]
pub(crate) struct IrradianceCache {
    /// Per record, its key and its value.
    keys: Vec<Key>,
    values: Vec<Value>,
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
            keys: Vec::new(),
            values: Vec::new(),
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
                    gbuffer[k as usize].is_some_and(|(x, n)| {
                        cache
                            .interpolate(
                                cache.bins[cache.tile(k % w, k / w)].iter().copied(),
                                x,
                                n,
                                a,
                            )
                            .is_none()
                    })
                })
                .collect();
            let new: Vec<(u32, Record)> = candidates
                .par_iter()
                .map(|&k| {
                    let (x, n) = gbuffer[k as usize].expect("candidates have a visible point");
                    let mut rng = sample::rng(
                        seed ^ stream::CACHE_SALT,
                        k as usize,
                        spacing as usize,
                        stream::CACHE_RECORD,
                    );
                    let g = gather_record(view, x, n, side, &mut rng);
                    let footprint = (x - eye).length() * pixel_angle;
                    // A steep gradient limits the reach too (Krivanek et al. 2006, "Making
                    // radiance and irradiance caching practical"): R <= E / |grad E|, so that
                    // no record is extrapolated past where its value would change by more
                    // than itself.
                    let steep = (0..3)
                        .map(|c| g.e[c] / g.gt[c].length().max(1e-300))
                        .fold(f64::INFINITY, f64::min);
                    let r = g
                        .harmonic
                        .min(steep)
                        .clamp(MIN_REACH_PX * footprint / a, MAX_REACH_PX * footprint / a);
                    (
                        k,
                        Record {
                            key: Key { x, n, r },
                            value: Value {
                                e: g.e,
                                gt: g.gt,
                                gr: g.gr,
                            },
                        },
                    )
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
        self.keys.len()
    }

    /// Adds a record made at pixel (px, py) to the bins of every tile it may reach.
    fn insert(&mut self, px: u32, py: u32, rec: Record, eye: DVec3, pixel_angle: f64) {
        let id = self.keys.len() as u32;
        let Record { key, value } = rec;
        // World reach a R, seen from the eye no nearer than its distance minus that reach,
        // with 50 % margin for the wider pixels off the image centre.
        let reach = RELAXED * self.accuracy * key.r;
        let dist = ((key.x - eye).length() - reach).max(1e-9);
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
        self.keys.push(key);
        self.values.push(value);
    }

    /// Interpolated indirect irradiance at x (normal n), a point seen through the pixel of
    /// `c` ([`IrradianceCache::pixel_candidates`]), or None when no record reaches it, not
    /// even at the relaxed accuracy.
    pub fn lookup_in(&self, c: &PixelCandidates, x: DVec3, n: DVec3) -> Option<DVec3> {
        // A record reaches x only if its depth along the pixel's axis is within its reach
        // of x's (|s - s_i| <= |x - x_i|): a cheap first test over the pixel's candidates,
        // with margins far above rounding, so the records left are a superset of those the
        // exact test accepts, in the same order.
        let s = (x - c.eye).dot(c.axis);
        let near = |k: f64| {
            (0..c.ids.len()).filter_map(move |j| {
                ((s - c.depth[j]).abs() <= k * c.reach[j] * (1.0 + 1e-6) + c.margin[j])
                    .then_some(c.ids[j])
            })
        };
        self.interpolate(near(1.0), x, n, self.accuracy)
            .or_else(|| self.interpolate(near(RELAXED), x, n, RELAXED * self.accuracy))
    }

    /// The bin of the tile of pixel (px, py).
    fn tile(&self, px: u32, py: u32) -> usize {
        ((py / TILE).min(self.tiles_y - 1) * self.tiles_x + (px / TILE).min(self.tiles_x - 1))
            as usize
    }

    /// Into `out`, in the tile's order, the records of pixel (px, py)'s tile that can reach a
    /// point seen through the pixel: those whose relaxed reach meets the cone from `eye`
    /// around the pixel's rays (`axis`, the cosine and sine of its half-angle, which must
    /// hold every ray through the pixel), with their depth along the axis and their reach.
    /// The rest would fail the distance test at every such point, so a lookup among the
    /// candidates gives exactly what one in the tile's bin gives; the pixel's camera samples
    /// then test a few records instead of the tile's hundreds (hall-250k at 1920 x 1080:
    /// 390 records a bin, 150 candidates a pixel, a handful within a sample's depth).
    pub fn pixel_candidates(
        &self,
        (px, py): (u32, u32),
        eye: DVec3,
        (axis, cos_a, sin_a): (DVec3, f64, f64),
        out: &mut PixelCandidates,
    ) {
        out.ids.clear();
        out.depth.clear();
        out.reach.clear();
        out.margin.clear();
        (out.eye, out.axis) = (eye, axis);
        let relaxed = RELAXED * self.accuracy;
        for &i in &self.bins[self.tile(px, py)] {
            let r = &self.keys[i as usize];
            let v = r.x - eye;
            let l = v.length();
            let cos_t = if l > 0.0 { v.dot(axis) / l } else { 1.0 };
            // Distance from the record to the cone: 0 inside, to the apex where the angle
            // past the cone's side exceeds 90 degrees, else l sin(theta - alpha).
            let dist = if cos_t >= cos_a {
                0.0
            } else {
                let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
                // cos(theta - alpha) <= 0: the apex is the nearest point.
                if cos_t * cos_a + sin_t * sin_a <= 0.0 {
                    l
                } else {
                    l * (sin_t * cos_a - cos_t * sin_a)
                }
            };
            // Margins far above rounding: the candidates are a superset.
            if dist <= relaxed * r.r * (1.0 + 1e-6) + 1e-9 * l {
                out.ids.push(i);
                out.depth.push(v.dot(axis));
                out.reach.push(self.accuracy * r.r);
                out.margin.push(1e-9 * l);
            }
        }
    }

    /// The records' blend at accuracy `a`, or None when none reaches x.
    fn interpolate(
        &self,
        ids: impl Iterator<Item = u32>,
        x: DVec3,
        n: DVec3,
        a: f64,
    ) -> Option<DVec3> {
        let (mut sum, mut weight) = (DVec3::ZERO, 0.0);
        for i in ids {
            let r = &self.keys[i as usize];
            let cos = n.dot(r.n);
            if cos <= 0.0 {
                continue;
            }
            let dx = x - r.x;
            // Out of reach by distance alone, with a margin far above rounding, so that only
            // records that the exact test below would also refuse are skipped (eps >=
            // |dx| / R): it saves two square roots and a division for most of a tile's records.
            let reach = a * r.r;
            if dx.length_squared() > reach * reach * (1.0 + 1e-6) {
                continue;
            }
            // A record in front of x sees surroundings that x does not (Ward's test).
            if dx.dot(n + r.n) * 0.5 < -1e-3 * r.r {
                continue;
            }
            let eps = dx.length() / r.r + (1.0 - cos).max(0.0).sqrt();
            if eps < a {
                let wgt = 1.0 - eps / a;
                // Extrapolate the record to x with its gradients (Ward and Heckbert 1992).
                // The change is bounded to half the record's value either way: a noisy
                // gradient at an edge must not extrapolate into a blob.
                let turn = r.n.cross(n);
                let rec = &self.values[i as usize];
                let change = DVec3::new(
                    dx.dot(rec.gt[0]) + turn.dot(rec.gr[0]),
                    dx.dot(rec.gt[1]) + turn.dot(rec.gr[1]),
                    dx.dot(rec.gt[2]) + turn.dot(rec.gr[2]),
                );
                let e = rec.e + change.clamp(-0.5 * rec.e, 0.5 * rec.e);
                sum += e * wgt;
                weight += wgt;
            }
        }
        (weight > 0.0).then(|| sum / weight)
    }
}

/// A record's gather: irradiance, harmonic mean distance and gradients (also the node gather
/// of `gather::node_indirect`, which uses the irradiance only).
pub(crate) struct Gathered {
    pub(crate) e: DVec3,
    pub(crate) harmonic: f64,
    pub(crate) gt: [DVec3; 3],
    pub(crate) gr: [DVec3; 3],
}

/// Gathers the solution at x (front normal n) with side x side stratified cosine-distributed
/// rays (cell (i, j): sin^2 theta in [i, i+1)/M, phi in [j, j+1) 2 pi / N, M = N = side), and
/// estimates the irradiance's gradients from the same rays (Ward and Heckbert 1992,
/// "Irradiance gradients", in the form of Krivanek et al. 2005 for cosine-weighted cells):
///
/// rotational: sum over phi cells k of v_k (pi / MN) sum_j tan theta_j L_jk (the sign for
/// E(n') ~ E + (n_i x n') . grad, with v_k = n x u_k; Ward and Heckbert write it for n x n_i);
/// translational: sum over k of u_k (2 pi / N) sum_{j>=1} sin theta_j- cos^2 theta_j- /
/// min(r_jk, r_j-1,k) (L_jk - L_j-1,k) + v_k- sum_j (sin theta_j+ - sin theta_j-) /
/// min(r_jk, r_j,k-1) (L_jk - L_j,k-1), with u_k the cell's direction in the tangent plane,
/// v_k- perpendicular to the boundary between cells k-1 and k, and r the hit distances.
pub(crate) fn gather_record(
    view: &SceneView,
    x: DVec3,
    n: DVec3,
    side: u32,
    rng: &mut impl rand::Rng,
) -> Gathered {
    use std::f64::consts::PI;
    let m = side as usize;
    let (t, s) = basis(n);
    let o = x + n * view.epsilon();
    // Radiance L (= reflected B / pi) and hit distance per cell, [theta][phi].
    let mut l = vec![DVec3::ZERO; m * m];
    let mut r = vec![f64::INFINITY; m * m];
    let mut tan = vec![0.0; m * m];
    let mut inv_t = 0.0;
    for i in 0..m {
        for j in 0..m {
            let a = stratum(i, m, rng);
            let b = stratum(j, m, rng);
            let d = cosine_dir(n, a, b);
            tan[i * m + j] = a.sqrt() / (1.0 - a).max(0.0).sqrt().max(1e-6);
            if let Some(h) = view.hit(o, d, 0.0, f64::INFINITY) {
                inv_t += 1.0 / h.t.max(1e-300);
                r[i * m + j] = h.t.max(1e-300);
                if h.front {
                    l[i * m + j] = view.smooth_reflected(&h) / PI;
                }
            }
        }
    }
    let count = (m * m) as f64;
    let e = l.iter().copied().sum::<DVec3>() * (PI / count);
    let (mut gt, mut gr) = ([DVec3::ZERO; 3], [DVec3::ZERO; 3]);
    let add = |g: &mut [DVec3; 3], dir: DVec3, v: DVec3| {
        g[0] += dir * v.x;
        g[1] += dir * v.y;
        g[2] += dir * v.z;
    };
    for k in 0..m {
        let phi = 2.0 * PI * (k as f64 + 0.5) / m as f64;
        let u_k = t * phi.cos() + s * phi.sin();
        let v_k = -t * phi.sin() + s * phi.cos();
        let phi_minus = 2.0 * PI * k as f64 / m as f64;
        let v_minus = -t * phi_minus.sin() + s * phi_minus.cos();
        let km = (k + m - 1) % m;
        let (mut rot, mut along_theta, mut along_phi) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
        for j in 0..m {
            rot += l[j * m + k] * tan[j * m + k];
            let sin_minus = (j as f64 / m as f64).sqrt();
            let sin_plus = ((j + 1) as f64 / m as f64).sqrt();
            if j > 0 {
                let cos2 = 1.0 - sin_minus * sin_minus;
                let rmin = r[j * m + k].min(r[(j - 1) * m + k]);
                along_theta += (l[j * m + k] - l[(j - 1) * m + k]) * (sin_minus * cos2 / rmin);
            }
            let rmin = r[j * m + k].min(r[j * m + km]);
            along_phi += (l[j * m + k] - l[j * m + km]) * ((sin_plus - sin_minus) / rmin);
        }
        add(&mut gr, v_k, rot * (PI / count));
        add(&mut gt, u_k, along_theta * (2.0 * PI / m as f64));
        add(&mut gt, v_minus, along_phi);
    }
    Gathered {
        e,
        harmonic: count / inv_t,
        gt,
        gr,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A lookup among a pixel's candidates gives bit for bit what the tile's whole bin gives,
    /// at every camera sample of every pixel (the candidates' cone and depth tests only skip
    /// records that the exact test refuses).
    #[test]
    fn pixel_candidates_change_no_lookup() {
        let mut settings = crate::settings::Settings::default();
        settings.render.enabled = false;
        let o =
            crate::pipeline::run(crate::scene::builtin::cornell_box(), &settings, &|_| {}).unwrap();
        let view = SceneView::new(&o.mesh, &o.solution, false, 0.8);
        let mut camera = crate::scene::builtin::cornell_box().camera.unwrap();
        (camera.width, camera.height) = (48, 40);
        let cache = IrradianceCache::build(&view, &camera, 64, 0.2, 7);
        assert!(cache.len() > 20, "{}", cache.len());
        let eye = DVec3::from(camera.eye);
        let mut rng = rand_pcg::Pcg32::seed_from_u64(3);
        let mut c = PixelCandidates::default();
        let (mut found, mut fewer) = (0, 0);
        for py in 0..camera.height {
            for px in 0..camera.width {
                let cone = super::super::pixel_cone(&camera, px, py);
                cache.pixel_candidates((px, py), eye, cone, &mut c);
                let bin = &cache.bins[cache.tile(px, py)];
                fewer += usize::from(c.ids.len() < bin.len());
                for _ in 0..6 {
                    let (sx, sy): (f64, f64) = (rng.gen(), rng.gen());
                    let d = camera.ray_direction(px as f64 + sx, py as f64 + sy);
                    let Some(h) = view.hit(eye, d, 0.0, f64::INFINITY).filter(|h| h.front) else {
                        continue;
                    };
                    let (x, n) = (eye + d * h.t, view.mesh.patches[h.patch as usize].normal);
                    let whole = cache
                        .interpolate(bin.iter().copied(), x, n, cache.accuracy)
                        .or_else(|| {
                            cache.interpolate(bin.iter().copied(), x, n, RELAXED * cache.accuracy)
                        });
                    let got = cache.lookup_in(&c, x, n);
                    assert_eq!(
                        whole.map(|e| e.to_array().map(f64::to_bits)),
                        got.map(|e| e.to_array().map(f64::to_bits)),
                        "pixel ({px}, {py})"
                    );
                    found += usize::from(got.is_some());
                }
            }
        }
        // The test means something: lookups find records, and candidates are fewer than bins.
        assert!(found > 5000, "{found}");
        assert!(fewer > 500, "{fewer}");
    }

    /// The gradients agree with finite differences of the irradiance (gathered with many rays)
    /// at a floor point near a wall of the Cornell box, where the indirect light changes fast.
    #[test]
    fn gradients_match_finite_differences() {
        let mut settings = crate::settings::Settings {
            solver: crate::solve::Solver::GAUSS_SEIDEL,
            ..crate::settings::Settings::default()
        };
        settings.mesh.patches = Some(1500);
        settings.render.enabled = false;
        let o =
            crate::pipeline::run(crate::scene::builtin::cornell_box(), &settings, &|_| {}).unwrap();
        let view = SceneView::new(&o.mesh, &o.solution, false, 0.8);
        let x = DVec3::new(0.04, 0.0, 0.28);
        let n = DVec3::Y;
        let gather = |x: DVec3, n: DVec3, side: u32, seed: u64| {
            let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
            gather_record(&view, x, n, side, &mut rng)
        };
        let g = gather(x, n, 64, 1);
        let (t, s) = basis(n);
        let lum = |e: DVec3| 0.2126 * e.x + 0.7152 * e.y + 0.0722 * e.z;
        let lum_grad = |v: &[DVec3; 3], d: DVec3| {
            0.2126 * v[0].dot(d) + 0.7152 * v[1].dot(d) + 0.0722 * v[2].dot(d)
        };
        let h = 0.01;
        for dir in [DVec3::X, DVec3::Z] {
            let fd = (lum(gather(x + dir * h, n, 160, 2).e)
                - lum(gather(x - dir * h, n, 160, 3).e))
                / (2.0 * h);
            let est = lum_grad(&g.gt, dir);
            eprintln!("translational along {dir}: gradient {est:.4}, finite difference {fd:.4}");
            assert!(
                (est - fd).abs() < 0.25 * fd.abs().max(0.05 * lum(g.e)),
                "translational gradient {est} vs {fd}"
            );
        }
        let eps = 0.05;
        for w in [t, s] {
            let n2 = (n + w * eps).normalize();
            let fd = (lum(gather(x, n2, 160, 4).e)
                - lum(gather(x, (n - w * eps).normalize(), 160, 5).e))
                / (2.0 * eps);
            let est = lum_grad(&g.gr, n.cross(w));
            eprintln!("rotational about {w}: gradient {est:.4}, finite difference {fd:.4}");
            assert!(
                (est - fd).abs() < 0.25 * fd.abs().max(0.05 * lum(g.e)),
                "rotational {est} vs {fd}"
            );
        }
    }
}
