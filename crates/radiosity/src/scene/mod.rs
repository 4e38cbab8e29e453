//! Scene description: plain data produced by the loaders (`obj`, `mitsuba`, `gltf`, `builtin`) and validated once
//! by [`Scene::validate`] before anything else sees it.
//!
//! Conventions: positions in scene units (metres for the built-in scenes); `rho` is the linear
//! RGB diffuse reflectance in [0, 1); `emission` is the emitted radiance Ke in W/(sr m^2), so the
//! emitted radiosity is `pi * Ke`. A polygon emits and reflects on its front side only
//! (counter-clockwise seen from the front) unless the scene is two-sided.

pub mod arrays;
pub mod builtin;
pub mod camera;
pub mod gltf;
pub mod ies;
pub mod image;
pub mod luminaire;
pub mod mitsuba;
pub mod obj;
pub mod procedural;
pub mod solved_file;
mod source;
pub mod surface;

/// The largest emission an input may give: emitted radiance (W/(sr m^2), per channel) or a
/// luminaire's peak intensity (cd, its scale times its table). Real sources are below 1e10
/// (the sun's disc is about 2e7 W/(sr m^2)); values near f32's 3.4e38 or beyond overflow the
/// images and the glTF output (f32), and the solve's sums of power over areas and bounces
/// overflow with less. 1e30 leaves that headroom, so a larger value is an input error (a
/// unit or exponent slip) refused where it is read, naming it, and not an internal error
/// at the end of the run.
pub const MAX_EMISSION: f64 = 1e30;

pub use camera::Camera;
pub use source::{load, Source};

use crate::error::{Error, Result};
use crate::geom::{self, barycentric, bilerp, polygon_area_vector};
use glam::{DVec2, DVec3};
use rustc_hash::FxHashMap;
use std::collections::hash_map::Entry;

/// A texture decoded to linear RGB.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Texture {
    /// File the texture came from (for messages).
    pub path: String,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Linear RGB texels, row-major, top row first.
    pub texels: Vec<[f32; 3]>,
}

impl Texture {
    /// Bilinear lookup (texel centres at half-integer positions, wrapping), `uv` in OBJ
    /// convention (v up), as renderers display textures; [`Texture::sample`] is the nearest
    /// texel.
    pub fn bilinear(&self, uv: DVec2) -> DVec3 {
        let (w, h) = (self.width as i64, self.height as i64);
        let x = (uv.x - uv.x.floor()) * w as f64 - 0.5;
        let y = (1.0 - (uv.y - uv.y.floor())) * h as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let at = |i: i64, j: i64| {
            let t = self.texels[(j.rem_euclid(h) * w + i.rem_euclid(w)) as usize];
            DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64)
        };
        let (i, j) = (x0 as i64, y0 as i64);
        (at(i, j) * (1.0 - fx) + at(i + 1, j) * fx) * (1.0 - fy)
            + (at(i, j + 1) * (1.0 - fx) + at(i + 1, j + 1) * fx) * fy
    }

    /// Mean over the patch (or element) with texture coordinates `uv` (3 or 4 corners): 4 x 4
    /// stratified nearest-texel samples.
    pub fn mean_over(&self, uv: &[DVec2]) -> DVec3 {
        let mut sum = DVec3::ZERO;
        for j in 0..4 {
            for i in 0..4 {
                let (s, t) = ((i as f64 + 0.5) / 4.0, (j as f64 + 0.5) / 4.0);
                let st = if uv.len() == 4 {
                    bilerp(uv, s, t)
                } else {
                    let (s, t) = if s + t > 1.0 {
                        (1.0 - s, 1.0 - t)
                    } else {
                        (s, t)
                    };
                    barycentric(uv, s, t)
                };
                sum += self.sample(st);
            }
        }
        sum / 16.0
    }

    /// Nearest-texel lookup with wrapping, `uv` in OBJ convention (v up).
    pub fn sample(&self, uv: DVec2) -> DVec3 {
        let u = uv.x - uv.x.floor();
        let v = uv.y - uv.y.floor();
        let x = ((u * self.width as f64) as u32).min(self.width - 1);
        let y = (((1.0 - v) * self.height as f64) as u32).min(self.height - 1);
        let t = self.texels[(y * self.width + x) as usize];
        DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64)
    }
}

/// A Lambertian material.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// Name from the MTL file or the built-in scene.
    pub name: String,
    /// Diffuse reflectance (linear RGB), each channel in [0, 1).
    pub rho: DVec3,
    /// Emitted radiance Ke in W/(sr m^2) (linear RGB).
    pub emission: DVec3,
    /// Optional `map_Kd` texture, multiplied with `rho` and averaged over each patch.
    pub texture: Option<Texture>,
}

impl Material {
    /// A non-emitting material.
    pub fn diffuse(name: &str, rho: [f64; 3]) -> Self {
        Material {
            name: name.to_string(),
            rho: DVec3::from(rho),
            emission: DVec3::ZERO,
            texture: None,
        }
    }
}

/// One planar polygon of the input (any vertex count >= 3).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Polygon {
    /// Vertices, counter-clockwise seen from the front.
    pub vertices: Vec<DVec3>,
    /// Texture coordinates per vertex, if the file had them.
    pub uvs: Option<Vec<DVec2>>,
    /// Index into [`Scene::materials`].
    pub material: usize,
    /// Index into [`Scene::groups`].
    pub group: usize,
    /// Where it came from, for messages (`file:line` or object name).
    pub origin: String,
}

/// A whole scene: polygons, materials, named groups and an optional camera.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Scene {
    /// Scene name (built-in name or file stem); names the output files.
    pub name: String,
    /// Input polygons.
    pub polygons: Vec<Polygon>,
    /// Materials referenced by the polygons.
    pub materials: Vec<Material>,
    /// Group (OBJ `o`/`g`) names referenced by the polygons.
    pub groups: Vec<String>,
    /// The scene's own camera, if it has one.
    pub camera: Option<Camera>,
    /// Point, spot and photometric (IES) luminaires.
    #[serde(default)]
    pub luminaires: Vec<luminaire::Luminaire>,
}

/// Problems that do not stop the run but that the user should hear about.
#[derive(Clone, Debug, PartialEq)]
pub struct Warning(pub String);

/// A polygon's corners as exact bit patterns, rotated to start at the smallest, so that the
/// same face listed from another corner (same winding) gets the same key. A reversed winding
/// is a different face (the back-to-back pair of a thin sheet), so it is not folded in.
fn face_key(vertices: &[DVec3]) -> impl Iterator<Item = [u64; 3]> + '_ {
    // +0.0 and -0.0 are the same coordinate.
    let bits = |x: f64| if x == 0.0 { 0 } else { x.to_bits() };
    let corner = move |v: &DVec3| [bits(v.x), bits(v.y), bits(v.z)];
    let start = (0..vertices.len())
        .min_by_key(|&i| corner(&vertices[i]))
        .unwrap_or(0);
    vertices[start..]
        .iter()
        .chain(&vertices[..start])
        .map(corner)
}

/// A hash of [`face_key`] (no allocation per face; equal hashes are confirmed with
/// [`same_face`]).
fn face_hash(vertices: &[DVec3]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = rustc_hash::FxHasher::default();
    vertices.len().hash(&mut h);
    face_key(vertices).for_each(|c| c.hash(&mut h));
    h.finish()
}

/// True when two polygons are the same face: the same corners in the same cyclic order.
fn same_face(a: &[DVec3], b: &[DVec3]) -> bool {
    a.len() == b.len() && face_key(a).eq(face_key(b))
}

/// Orientation classes of the faces (see `Scene::winding`).
struct Winding {
    /// Faces in the smaller class of their part: the ones to flip.
    flip: Vec<bool>,
    /// Such faces per object.
    against: Vec<usize>,
    /// Faces per object.
    faces: Vec<usize>,
}

impl Scene {
    /// This scene with `other`'s polygons, materials and groups added (indices shifted); the
    /// name and camera are this scene's (the other's camera if this has none).
    pub fn merge(mut self, other: Scene) -> Scene {
        let (m0, g0) = (self.materials.len(), self.groups.len());
        self.materials.extend(other.materials);
        self.groups.extend(other.groups);
        self.polygons
            .extend(other.polygons.into_iter().map(|mut p| {
                p.material += m0;
                p.group += g0;
                p
            }));
        if self.camera.is_none() {
            self.camera = other.camera;
        }
        self.luminaires.extend(other.luminaires);
        self
    }

    /// Checks every value once at the boundary and removes degenerate polygons.
    ///
    /// Errors: NaN/inf coordinates, coordinates so large that areas overflow, reflectance
    /// outside [0, 1), negative or non-finite emission, an empty scene. Warnings: zero-area or
    /// collinear polygons (dropped), coincident duplicate faces (dropped), objects with faces
    /// wound against their neighbours, no emitter.
    pub fn validate(self) -> Result<(Scene, Vec<Warning>)> {
        self.validate_with(false)
    }

    /// As [`Scene::validate`]; with `orient_faces` the faces wound against their neighbours
    /// are flipped ([`Scene::orient_faces`]) instead of warned about, and one warning per
    /// object says how many were.
    pub fn validate_with(mut self, orient_faces: bool) -> Result<(Scene, Vec<Warning>)> {
        let mut warnings = Vec::new();
        for m in &self.materials {
            for (c, &v) in ["red", "green", "blue"].iter().zip(m.rho.to_array().iter()) {
                if !v.is_finite() || v < 0.0 {
                    return Err(Error::input(
                        format!("material '{}'", m.name),
                        format!("reflectance Kd {c} channel is {v}; it must be a finite value in [0, 1)"),
                    ));
                }
                if v >= 1.0 {
                    return Err(Error::input(
                        format!("material '{}'", m.name),
                        format!(
                            "reflectance Kd {c} channel is {v}; a Lambertian surface reflects less than it receives, \
                             so each channel must be below 1 (the solution would not converge). Scale Kd down."
                        ),
                    ));
                }
            }
            for (c, &v) in ["red", "green", "blue"]
                .iter()
                .zip(m.emission.to_array().iter())
            {
                if !v.is_finite() || v < 0.0 {
                    return Err(Error::input(
                        format!("material '{}'", m.name),
                        format!("emission Ke {c} channel is {v}; it must be finite and non-negative (W/(sr m^2))"),
                    ));
                }
                if v > MAX_EMISSION {
                    return Err(Error::input(
                        format!("material '{}'", m.name),
                        format!("emission Ke {c} channel is {v:e} W/(sr m^2), above the {MAX_EMISSION:e} this program accepts; check its unit and exponent"),
                    ));
                }
            }
        }
        let mut kept: Vec<Polygon> = Vec::with_capacity(self.polygons.len());
        let mut degenerate = 0usize;
        // Faces dropped with fewer than three vertices, and the first dropped face with its
        // reason: when nothing is left, the error says why (the warnings are lost with it).
        let (mut too_few, mut first_dropped) = (0usize, None::<String>);
        let total = self.polygons.len();
        // Face hash -> index in `kept`; faces whose hash an earlier, different face already
        // has (a collision) are listed in `collided`.
        let mut seen: FxHashMap<u64, usize> = FxHashMap::default();
        seen.reserve(self.polygons.len());
        let mut collided: FxHashMap<u64, Vec<usize>> = FxHashMap::default();
        let (mut duplicates, mut first_duplicate) = (Vec::new(), String::new());
        let mut duplicate_count = 0usize;
        let polygons = std::mem::take(&mut self.polygons);
        for p in polygons {
            if p.material >= self.materials.len() || p.group >= self.groups.len() {
                return Err(Error::input(
                    &p.origin,
                    "polygon refers to a missing material or group",
                ));
            }
            if p.vertices.len() < 3 {
                too_few += 1;
                first_dropped
                    .get_or_insert_with(|| format!("{}: {} vertices", p.origin, p.vertices.len()));
                warnings.push(Warning(format!(
                    "{}: polygon with {} vertices dropped",
                    p.origin,
                    p.vertices.len()
                )));
                continue;
            }
            if let Some(bad) = p.vertices.iter().find(|v| !v.is_finite()) {
                return Err(Error::input(
                    &p.origin,
                    format!("vertex {bad} is not a finite number; fix the coordinates in the file"),
                ));
            }
            if let Some(uvs) = &p.uvs {
                if uvs.iter().any(|t| !t.is_finite()) {
                    return Err(Error::input(
                        &p.origin,
                        "texture coordinate is not a finite number",
                    ));
                }
            }
            let area = polygon_area_vector(&p.vertices).length();
            // (At least three vertices here, so the bounds are not empty.)
            let (lo, hi) = geom::bounds(p.vertices.iter().copied());
            let extent = (hi - lo).length();
            if !(area.is_finite() && (extent * extent).is_finite()) {
                // Finite coordinates whose products (areas, squared lengths) overflow f64:
                // nothing downstream could compute with them, so this is refused rather than
                // dropped as "degenerate", which it is not.
                return Err(Error::input(
                    &p.origin,
                    format!(
                        "coordinates up to {:e} are too large: the face's area (or its square, which lengths need) overflows f64; scale the scene down (coordinates below about 1e75)",
                        lo.abs().max(hi.abs()).max_element()
                    ),
                ));
            }
            // Relative to the face's own size, so that a face is degenerate at any scale or
            // none (1e-12: a sliver whose width is 1e-12 of its length).
            if !(area > 1e-12 * extent * extent) || area == 0.0 {
                degenerate += 1;
                first_dropped.get_or_insert_with(|| {
                    format!(
                        "{}: zero area (corners collinear or coincident, spanning {lo} to {hi})",
                        p.origin
                    )
                });
                if degenerate <= 5 {
                    warnings.push(Warning(format!(
                        "{}: zero-area (degenerate) polygon dropped",
                        p.origin
                    )));
                }
                continue;
            }
            // Coincident copies (same corners, same winding) would each receive the full
            // light again: energy would not balance. The first copy stays; an emitting copy
            // of a non-emitting face takes its place, so that no light is switched off.
            let hash = face_hash(&p.vertices);
            let earlier = seen.get(&hash).and_then(|&i| {
                if same_face(&kept[i].vertices, &p.vertices) {
                    Some(i)
                } else {
                    collided
                        .get(&hash)?
                        .iter()
                        .copied()
                        .find(|&j| same_face(&kept[j].vertices, &p.vertices))
                }
            });
            if let Some(i) = earlier {
                let first = &mut kept[i];
                if duplicates.is_empty() {
                    first_duplicate = format!("{} repeats {}", p.origin, first.origin);
                }
                duplicates.push(p.group);
                duplicate_count += 1;
                let emission = |q: &Polygon| self.materials[q.material].emission.max_element();
                if emission(&p) > emission(first) {
                    *first = p;
                }
                continue;
            }
            match seen.entry(hash) {
                Entry::Occupied(_) => collided.entry(hash).or_default().push(kept.len()),
                Entry::Vacant(e) => {
                    e.insert(kept.len());
                }
            }
            kept.push(p);
        }
        if !duplicates.is_empty() {
            duplicates.sort_unstable();
            duplicates.dedup();
            let groups: Vec<&str> = duplicates
                .iter()
                .take(5)
                .map(|&g| self.groups[g].as_str())
                .collect();
            warnings.push(Warning(format!(
                "{} coincident duplicate face(s) dropped (same corners and winding as an earlier face; each copy would receive the light again), in object(s) {}{}; first: {first_duplicate}",
                duplicate_count,
                groups.join(", "),
                if duplicates.len() > 5 { ", ..." } else { "" },
            )));
        }
        if degenerate > 5 {
            warnings.push(Warning(format!(
                "{} more zero-area polygons dropped ({degenerate} in all)",
                degenerate - 5
            )));
        }
        self.polygons = kept;
        if self.polygons.is_empty() {
            return Err(Error::input(
                &self.name,
                match first_dropped {
                    None => "the scene has no polygons (no faces in the file, or none the loader could read)".to_string(),
                    Some(first) => format!(
                        "the scene has no usable polygons: all {total} face(s) were dropped ({degenerate} of zero area, {too_few} with fewer than 3 vertices); the first: {first}. \
                         Faces collapse when their corners are collinear or coincide, also when coordinates far from the origin (1e9 and beyond) round together in a file's 32-bit floats: move the scene near the origin"
                    ),
                },
            ));
        }
        if orient_faces {
            for (g, n) in self.orient_faces() {
                warnings.push(Warning(format!(
                    "object '{}': {n} faces wound against their neighbours were flipped (`mesh.orient_faces`)",
                    self.groups[g]
                )));
            }
        } else {
            warnings.extend(self.winding_warnings());
        }
        let emits = self
            .polygons
            .iter()
            .any(|p| self.materials[p.material].emission.max_element() > 0.0);
        for l in &self.luminaires {
            l.validate()?;
        }
        let lit = self
            .luminaires
            .iter()
            .any(|l| l.scale > 0.0 && l.color.max_element() > 0.0);
        if !emits && !lit {
            warnings.push(Warning(format!(
                "scene '{}' has no emitter (no material with Ke > 0, no luminaire): the result is black",
                self.name
            )));
        }
        Ok((self, warnings))
    }

    /// One warning per object whose faces are wound inconsistently (see
    /// [`Scene::orient_faces`], which fixes it).
    fn winding_warnings(&self) -> Vec<Warning> {
        let w = self.winding();
        (0..self.groups.len())
            .filter(|&g| w.against[g] > 0)
            .map(|g| {
                Warning(format!(
                    "object '{}': {} of its {} faces are wound against their neighbours (each one's front, the only side that emits and reflects, points the opposite way to its neighbours', so it renders black where they are lit); orient the object's faces consistently in your modelling tool, or let `mesh.orient_faces` flip them",
                    self.groups[g], w.against[g], w.faces[g]
                ))
            })
            .collect()
    }

    /// Flips every face wound against its neighbours (the smaller orientation class of each
    /// edge-connected part of an object, as the validation warning counts them); returns the
    /// number flipped per object (group index, count), objects without any left out.
    pub fn orient_faces(&mut self) -> Vec<(usize, usize)> {
        let w = self.winding();
        for (p, &flip) in self.polygons.iter_mut().zip(&w.flip) {
            if flip {
                p.vertices.reverse();
                if let Some(uv) = &mut p.uvs {
                    uv.reverse();
                }
            }
        }
        (0..self.groups.len())
            .filter(|&g| w.against[g] > 0)
            .map(|g| (g, w.against[g]))
            .collect()
    }

    /// The orientation classes of the faces: two faces of an object that share an edge should
    /// traverse it in opposite directions; where they traverse it in the same direction one of
    /// them faces the other way, its front (the only side that emits and reflects) pointing
    /// into the object. The faces of each edge-connected part are split into the two classes
    /// and the smaller one is "against" (O(n) with hashing; non-manifold edges, shared by more
    /// than two faces, are not used).
    fn winding(&self) -> Winding {
        let bits = |x: f64| if x == 0.0 { 0 } else { x.to_bits() };
        let key = |v: DVec3| [bits(v.x), bits(v.y), bits(v.z)];
        // (object, lower corner, upper corner) of an undirected edge.
        type EdgeKey = (usize, [u64; 3], [u64; 3]);
        // Per undirected edge: its first two uses (face, forward) and how many there are;
        // only edges with exactly two uses link faces (no allocation per edge).
        type Uses = ([(u32, bool); 2], u32);
        let mut edges: FxHashMap<EdgeKey, Uses> = FxHashMap::default();
        edges.reserve(
            self.polygons
                .iter()
                .map(|p| p.vertices.len())
                .sum::<usize>()
                / 2
                + 1,
        );
        for (f, p) in self.polygons.iter().enumerate() {
            let n = p.vertices.len();
            for k in 0..n {
                let (a, b) = (key(p.vertices[k]), key(p.vertices[(k + 1) % n]));
                if a == b {
                    continue;
                }
                let (lo, hi, forward) = if a < b { (a, b, true) } else { (b, a, false) };
                let e = edges
                    .entry((p.group, lo, hi))
                    .or_insert(([(0, false); 2], 0));
                if e.1 < 2 {
                    e.0[e.1 as usize] = (f as u32, forward);
                }
                e.1 += 1;
            }
        }
        // Face graph (compressed rows): neighbours and whether the pair agrees (opposite
        // directions).
        let nf = self.polygons.len();
        let pairs: Vec<(u32, u32, bool)> = edges
            .values()
            .filter_map(|&([(f, df), (g, dg)], count)| {
                (count == 2 && f != g).then_some((f, g, df != dg))
            })
            .collect();
        drop(edges);
        let mut start_of = vec![0u32; nf + 1];
        for &(f, g, _) in &pairs {
            start_of[f as usize + 1] += 1;
            start_of[g as usize + 1] += 1;
        }
        for i in 0..nf {
            start_of[i + 1] += start_of[i];
        }
        let mut fill = start_of.clone();
        let mut adjacent = vec![(0u32, false); 2 * pairs.len()];
        for &(f, g, agree) in &pairs {
            adjacent[fill[f as usize] as usize] = (g, agree);
            fill[f as usize] += 1;
            adjacent[fill[g as usize] as usize] = (f, agree);
            fill[g as usize] += 1;
        }
        let neighbours = |f: usize| &adjacent[start_of[f] as usize..start_of[f + 1] as usize];
        let groups = self.groups.len();
        let mut w = Winding {
            flip: vec![false; nf],
            against: vec![0; groups],
            faces: vec![0; groups],
        };
        let mut parity: Vec<Option<bool>> = vec![None; nf];
        let (mut stack, mut part) = (Vec::new(), Vec::new());
        for start in 0..nf {
            w.faces[self.polygons[start].group] += 1;
            if parity[start].is_some() {
                continue;
            }
            parity[start] = Some(false);
            stack.push(start);
            part.clear();
            while let Some(f) = stack.pop() {
                part.push(f);
                let pf = parity[f].unwrap_or(false);
                for &(g, agree) in neighbours(f) {
                    let g = g as usize;
                    if parity[g].is_none() {
                        parity[g] = Some(if agree { pf } else { !pf });
                        stack.push(g);
                    }
                }
            }
            let flipped = part.iter().filter(|&&f| parity[f] == Some(true)).count();
            let same = part.len() - flipped;
            // The smaller class is the one against the rest (ties: the start face's side
            // stays).
            let minority = flipped <= same;
            for &f in &part {
                w.flip[f] = parity[f] == Some(minority);
            }
            w.against[self.polygons[start].group] += same.min(flipped);
        }
        w
    }

    /// Axis-aligned bounds of all polygons.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        geom::bounds(
            self.polygons
                .iter()
                .flat_map(|p| p.vertices.iter().copied()),
        )
    }

    /// Total input area.
    pub fn total_area(&self) -> f64 {
        self.polygons
            .iter()
            .map(|p| polygon_area_vector(&p.vertices).length())
            .sum()
    }
}
