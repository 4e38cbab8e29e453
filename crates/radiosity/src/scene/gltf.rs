//! glTF 2.0 scene loader (`.gltf` with external or data-URI buffers, and binary `.glb`),
//! through the `gltf` crate.
//!
//! Role: turns a glTF file into a radiosity [`Scene`] (not yet validated: the pipeline calls
//! [`Scene::validate`]), with [`Warning`]s for everything of the file that diffuse transport
//! cannot represent. Inputs: a path. Outputs: the scene and its warnings. Errors
//! ([`crate::error::Error::Input`]) name the file and, where there is one, the node, mesh,
//! buffer or image, and say what to do. The loader never panics: what the `gltf` crate would
//! panic on is checked first (accessor indices before its validation; each accessor's extent,
//! byte stride and, per attribute read, element type before its readers), and its reading
//! still runs under `catch_unwind` (silently: the panic hook is swapped meanwhile), a panic
//! there being reported as a malformed file.
//!
//! Mappings (units: metres, as glTF's):
//! - Geometry: the default scene (else the first; else every root node) is walked from its
//!   root nodes with `world_from_object = parent * local` (matrix or TRS, in f64) applied to
//!   the positions. Every primitive in TRIANGLES mode becomes triangles (indexed or not);
//!   primitives in other modes (points, lines, strips, fans) are skipped with one warning
//!   giving their count. A node whose world transform has a negative determinant (a mirror)
//!   has its triangles' winding reversed, so that the front side (counter-clockwise seen from
//!   the front, glTF's convention as ours) stays the front. Degenerate triangles are left to
//!   the validator, which drops them.
//! - Groups: one per node, named by the node's name, else its mesh's name, else `node N`;
//!   nodes with the same name share a group. Each polygon's origin reads
//!   `FILE: node 'Chair' mesh 'chair' primitive 0 triangle 12`.
//! - Reflectance: `rho = baseColorFactor.rgb` (linear) times the `baseColorTexture` (an sRGB
//!   PNG or JPEG, embedded or external, decoded to linear as the OBJ `map_Kd` path does), read
//!   through the texture's `texCoord` set (glTF's v points down; it is flipped to the OBJ
//!   convention of [`super::Texture`]). A factor channel above [`MAX_REFLECTANCE`] (0.95) is
//!   lowered to it with one warning naming the materials: radiosity needs `rho < 1` to
//!   converge, and glTF's default (and most common) base colour is a perfect white 1.0. The
//!   texture's texels are at most 1, so the product stays below 1.
//! - Emission: `Ke = emissiveFactor * KHR_materials_emissive_strength` (strength 1 when
//!   absent), taken as the emitted radiance in W/(sr m^2). glTF does not fix the unit of
//!   emission: files authored photometrically mean nits (cd/m^2, divide by 683 lm/W for the
//!   radiometric value at 555 nm); here the number is used as it is. The emissive texture is
//!   ignored (warned).
//! - Ignored, with ONE warning per material listing what was ignored and what was mapped:
//!   metallic/roughness and their texture, normal and occlusion textures, the emissive
//!   texture, alpha (mask or blend: surfaces stay opaque), transmission, IOR, volume,
//!   specular, unlit, and material extensions the crate does not read (clearcoat, sheen, ...,
//!   named from `extensionsUsed`). Double-sided materials get one warning naming them: a
//!   polygon reflects on its front side only unless the run is `--two-sided`.
//! - Camera: the first perspective camera met in the walk becomes [`Scene::camera`]: `yfov`
//!   (radians) to `fov_y_deg`, the aspect ratio from the camera (default 4:3 at 512 pixels
//!   high), and eye, look direction (-Z) and up (+Y) from its node's world transform.
//!   Orthographic cameras and further cameras are ignored with a warning.
//! - `KHR_lights_punctual`: point and spot lights become luminaires (`scene::luminaire`) at
//!   their node's world origin, spots aimed along its -Z, with RGB intensity `intensity` x
//!   `color` in candela (the spec's unit; the luminaire keeps `color` normalized to CIE Y = 1
//!   and the rest as its scale) and the spec's cone angles (the falloff between them is the
//!   luminaires' smoothstep). `range` is ignored (light falls off as 1/d^2 without a cut-off).
//!   Directional lights (`intensity` in lux) become suns: a hard-edged spot far away whose
//!   cone just covers the scene (`Loader::place_suns`).
//! - Ignored with one warning each: skins, morph targets, animations,
//!   `KHR_texture_transform`, and required
//!   extensions the reader does not know (they are removed before validation so that the rest
//!   of the file still loads). Sparse accessors are resolved by the crate.
//!
//! Invariants: every vertex is finite (NaN or infinite positions, after the transform, are an
//! error naming the node and mesh); every polygon's material and group index exist; a
//! primitive without positions, indices out of range, accessors of a type glTF does not allow
//! for their attribute (POSITION: FLOAT VEC3; TEXCOORD_n: FLOAT or normalized UNSIGNED_BYTE
//! or UNSIGNED_SHORT VEC2; indices: UNSIGNED_BYTE, SHORT or INT SCALAR), and missing buffer or
//! image files are errors.

use super::image::srgb_to_linear;
use super::{Camera, Material, Polygon, Scene, Texture, Warning};
use crate::error::{Error, Result};
use glam::{DMat4, DQuat, DVec2, DVec3};
use std::collections::HashMap;
use std::path::Path;

/// The largest reflectance channel a glTF base colour factor is mapped to (larger values,
/// such as the default 1.0, are lowered to it with a warning), as the Mitsuba loader does.
pub const MAX_REFLECTANCE: f64 = 0.95;

/// Image height given to a glTF camera (its aspect ratio sets the width).
const CAMERA_HEIGHT: u32 = 512;

/// Loads a `.gltf` or `.glb` file (buffers and images relative to its folder).
pub fn load_gltf(path: &Path) -> Result<(Scene, Vec<Warning>)> {
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "scene".into());
    read_guarded(path, |bytes, base, file| {
        load_bytes(bytes, base, file, name)
    })
}

/// Reads `path` and runs `f` on its bytes, folder and display name under `catch_unwind`: a
/// panic in the `gltf` crate's reading is reported as a malformed file.
fn read_guarded<T>(path: &Path, f: impl FnOnce(&[u8], &Path, &str) -> Result<T>) -> Result<T> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    match quietly(|| f(&bytes, &base, &file)) {
        Ok(r) => r,
        Err(_) => Err(Error::input(
            &file,
            "the glTF reader failed on this file (it is malformed: an accessor, buffer view or \
             image outside its buffer?); check it with the Khronos glTF validator",
        )),
    }
}

/// Serializes [`quietly`]'s swaps of the process-wide panic hook.
static HOOK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A panic hook as `std::panic::take_hook` returns it.
type Hook = Box<dyn Fn(&std::panic::PanicHookInfo<'_>) + Sync + Send + 'static>;

/// Runs `f` under `catch_unwind` with the panic hook swapped for one that stays silent on
/// this thread (and passes other threads' panics to the previous hook), then restores the
/// previous hook. A panic caught here is reported as an error of its own; without the swap
/// the default hook would also print "thread panicked at ..." (and a backtrace) to stderr,
/// which reads as a crash. The mutex keeps two threads loading at once from restoring each
/// other's swapped hook (the last restore would then leave a silent hook in place).
fn quietly<T>(f: impl FnOnce() -> T) -> std::thread::Result<T> {
    let _lock = HOOK.lock().unwrap_or_else(|e| e.into_inner());
    let previous: std::sync::Arc<Hook> = std::sync::Arc::new(std::panic::take_hook());
    let others = previous.clone();
    let here = std::thread::current().id();
    std::panic::set_hook(Box::new(move |info| {
        if std::thread::current().id() != here {
            others(info);
        }
    }));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    // Dropping the swapped hook drops its clone of `previous`, so the original comes back
    // whole (a hook is not Clone); failing that, a forwarding hook keeps its behaviour.
    drop(std::panic::take_hook());
    match std::sync::Arc::try_unwrap(previous) {
        Ok(hook) => std::panic::set_hook(hook),
        Err(shared) => std::panic::set_hook(Box::new(move |info| shared(info))),
    }
    r
}

/// A glTF material's index (None: the default material).
type MaterialKey = Option<usize>;

struct Loader<'a> {
    file: &'a str,
    base: &'a Path,
    doc: &'a gltf::Document,
    buffers: &'a [gltf::buffer::Data],
    warnings: Vec<Warning>,
    materials: Vec<Material>,
    material_of: HashMap<MaterialKey, usize>,
    images: HashMap<usize, Option<Texture>>,
    groups: Vec<String>,
    polygons: Vec<Polygon>,
    camera: Option<Camera>,
    luminaires: Vec<super::luminaire::Luminaire>,
    /// Directional lights: (name, origin, direction of travel, illuminance in lux, colour).
    suns: Vec<(String, String, DVec3, f64, DVec3)>,
    directional: usize,
    ranged: usize,
    other_cameras: usize,
    orthographic: usize,
    other_modes: usize,
    morph_targets: usize,
    skins: usize,
    missing_uv: Vec<String>,
    lowered: Vec<String>,
    double_sided: Vec<String>,
}

/// A parsed glTF: the document, its buffers' data, the warnings, and the JSON as it was.
type Opened = (
    gltf::Document,
    Vec<gltf::buffer::Data>,
    Vec<Warning>,
    Vec<u8>,
);

/// Parses a glTF file's bytes: the document (required extensions the reader does not know
/// are warned and removed, so the rest loads) and every buffer's data, checked for length.
fn open(bytes: &[u8], base: &Path, file: &str) -> Result<Opened> {
    let mut warnings = Vec::new();
    let malformed = |what: &str, e: &dyn std::fmt::Display| {
        Error::input(
            file,
            format!(
                "not a valid glTF 2.0 file ({what}: {e}); check it with the Khronos glTF validator"
            ),
        )
    };
    let (json, mut blob) = if bytes.starts_with(b"glTF") {
        let glb = gltf::binary::Glb::from_slice(bytes)
            .map_err(|e| malformed("binary .glb container, truncated or damaged", &e))?;
        (glb.json.into_owned(), glb.bin.map(|b| b.into_owned()))
    } else {
        (bytes.to_vec(), None)
    };
    let mut root: gltf::json::Root =
        gltf::json::deserialize::from_slice(&json).map_err(|e| malformed("JSON", &e))?;
    // Required extensions the reader does not know: the crate would refuse the whole file;
    // they are named and the rest is loaded.
    let known = gltf::json::extensions::ENABLED_EXTENSIONS;
    let unknown: Vec<String> = root
        .extensions_required
        .iter()
        .filter(|e| !known.contains(&e.as_str()))
        .cloned()
        .collect();
    if !unknown.is_empty() {
        warnings.push(Warning(format!(
            "{file}: required extension(s) {} not supported; ignored (the scene may load incompletely or wrongly)",
            unknown.join(", ")
        )));
        root.extensions_required
            .retain(|e| known.contains(&e.as_str()));
    }
    let original_json = json.clone();
    check_accessor_indices(&root, file)?;
    let doc = gltf::Document::from_json(root).map_err(|e| malformed("validation", &e))?;
    let mut buffers = Vec::new();
    for b in doc.buffers() {
        let what = match b.source() {
            gltf::buffer::Source::Bin => format!("buffer {} (the .glb's binary chunk)", b.index()),
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                format!("buffer {} (data URI)", b.index())
            }
            gltf::buffer::Source::Uri(uri) => {
                format!("buffer {} file '{}'", b.index(), base.join(uri).display())
            }
        };
        if let gltf::buffer::Source::Uri(uri) = b.source() {
            check_uri(uri, file, &what)?;
        }
        let data = gltf::buffer::Data::from_source_and_blob(b.source(), Some(base), &mut blob)
            .map_err(|e| {
                Error::input(
                    file,
                    format!("cannot read {what}: {e}; the buffer must be next to the .gltf (or embedded)"),
                )
            })?;
        if data.len() < b.length() {
            return Err(Error::input(
                file,
                format!(
                    "{what} holds {} bytes but the file says {}: it is truncated",
                    data.len(),
                    b.length()
                ),
            ));
        }
        buffers.push(data);
    }
    Ok((doc, buffers, warnings, original_json))
}

/// Refuses a primitive naming an accessor the file does not have (no `accessors` array, or
/// an index past its end): gltf-json's validation indexes the accessors with POSITION's index
/// unchecked and would panic.
fn check_accessor_indices(root: &gltf::json::Root, file: &str) -> Result<()> {
    let count = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let named = prim
                .attributes
                .iter()
                .map(|(sem, i)| (sem.to_string(), i.value()))
                .chain(
                    prim.indices
                        .iter()
                        .map(|i| ("indices".to_string(), i.value())),
                );
            for (what, i) in named {
                if i >= count {
                    return Err(Error::input(
                        format!(
                            "{file}: mesh '{}' primitive {p}",
                            mesh.name.clone().unwrap_or_else(|| m.to_string())
                        ),
                        format!(
                            "{what} names accessor {i}, but the file has {count} accessor(s); the file is malformed: re-export it or check it with the Khronos glTF validator"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

fn load_bytes(
    bytes: &[u8],
    base: &Path,
    file: &str,
    name: String,
) -> Result<(Scene, Vec<Warning>)> {
    let (doc, buffers, warnings, _) = open(bytes, base, file)?;
    let mut l = Loader {
        file,
        base,
        doc: &doc,
        buffers: &buffers,
        warnings,
        materials: Vec::new(),
        material_of: HashMap::new(),
        images: HashMap::new(),
        groups: Vec::new(),
        polygons: Vec::new(),
        camera: None,
        luminaires: Vec::new(),
        suns: Vec::new(),
        directional: 0,
        ranged: 0,
        other_cameras: 0,
        orthographic: 0,
        other_modes: 0,
        morph_targets: 0,
        skins: 0,
        missing_uv: Vec::new(),
        lowered: Vec::new(),
        double_sided: Vec::new(),
    };
    for n in scene_roots(&doc) {
        l.node(&n, DMat4::IDENTITY, 0)?;
    }
    l.place_suns()?;
    l.finish_warnings();
    let Loader {
        warnings,
        materials,
        groups,
        polygons,
        camera,
        luminaires,
        ..
    } = l;
    Ok((
        Scene {
            luminaires,
            name,
            polygons,
            materials,
            groups,
            camera,
        },
        warnings,
    ))
}

/// The root nodes walked: the default scene's, else the first scene's, else every node that
/// is no other node's child.
fn scene_roots(doc: &gltf::Document) -> Vec<gltf::Node<'_>> {
    match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => {
            let mut child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    child[c.index()] = true;
                }
            }
            doc.nodes().filter(|n| !child[n.index()]).collect()
        }
    }
}

/// A node's local transform in f64.
fn local_matrix(node: &gltf::Node) -> DMat4 {
    match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => {
            DMat4::from_cols_array_2d(&matrix.map(|c| c.map(|x| x as f64)))
        }
        gltf::scene::Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => {
            let [x, y, z, w] = rotation.map(|x| x as f64);
            let q = DQuat::from_xyzw(x, y, z, w);
            let q = if q.length() > 0.0 {
                q.normalize()
            } else {
                DQuat::IDENTITY
            };
            DMat4::from_scale_rotation_translation(
                DVec3::from(scale.map(|x| x as f64)),
                q,
                DVec3::from(translation.map(|x| x as f64)),
            )
        }
    }
}

impl Loader<'_> {
    fn node(&mut self, node: &gltf::Node, parent: DMat4, depth: usize) -> Result<()> {
        if depth > 256 {
            return Err(Error::input(
                self.file,
                format!(
                    "node {} is nested more than 256 deep (a cycle?)",
                    node.index()
                ),
            ));
        }
        let world = parent * local_matrix(node);
        if node.skin().is_some() {
            self.skins += 1;
        }
        if let Some(cam) = node.camera() {
            self.camera(&cam, node, world)?;
        }
        if let Some(light) = node.light() {
            self.light(&light, node, world)?;
        }
        if let Some(mesh) = node.mesh() {
            self.mesh(node, &mesh, world)?;
        }
        for c in node.children() {
            self.node(&c, world, depth + 1)?;
        }
        Ok(())
    }

    /// The directional lights as suns: a hard-edged spot 10^4 scene radii away, aimed at the
    /// centre of the scene's bounds, whose cone just covers them and whose intensity
    /// E D^2 gives the light's illuminance E (lux) across the scene: parallel to within
    /// 1e-4 rad, and within 0.02 % of E (the 1/d^2 over the scene's depth). Its flux is
    /// E times the cone's cross-section, about pi R^2 E.
    fn place_suns(&mut self) -> Result<()> {
        use super::luminaire::{frame, luminance, Distribution, Luminaire};
        if self.suns.is_empty() {
            return Ok(());
        }
        let (lo, hi) = crate::geom::bounds(
            self.polygons
                .iter()
                .flat_map(|p| p.vertices.iter().copied()),
        );
        let radius = 0.5 * (hi - lo).length();
        if !(radius.is_finite() && radius > 0.0) {
            self.directional += self.suns.len();
            return Ok(());
        }
        let centre = 0.5 * (lo + hi);
        let distance = 1e4 * radius;
        for (name, origin, dir, lux, color) in std::mem::take(&mut self.suns) {
            let y = luminance(color);
            let half_angle = (1.01 * radius / distance).atan().to_degrees();
            let l = Luminaire {
                name,
                origin: origin.clone(),
                position: centre - dir * distance,
                world_from_luminaire: frame(dir, 0.0).ok_or_else(|| {
                    Error::input(origin.clone(), "the light's direction is not finite")
                })?,
                distribution: Distribution::Spot {
                    inner_deg: half_angle,
                    outer_deg: half_angle,
                },
                scale: if y > 0.0 {
                    lux * y * distance * distance
                } else {
                    0.0
                },
                color: if y > 0.0 { color / y } else { DVec3::ONE },
            };
            l.validate()?;
            self.luminaires.push(l);
        }
        Ok(())
    }

    /// A `KHR_lights_punctual` light of `node` (see the module doc).
    fn light(
        &mut self,
        light: &gltf::khr_lights_punctual::Light,
        node: &gltf::Node,
        world: DMat4,
    ) -> Result<()> {
        use super::luminaire::{frame, Distribution, Luminaire};
        use gltf::khr_lights_punctual::Kind;
        let name = light
            .name()
            .or(node.name())
            .map_or_else(|| format!("light {}", light.index()), str::to_string);
        let origin = format!(
            "{}: light {} ('{name}') of node {}",
            self.file,
            light.index(),
            node.index()
        );
        let color = DVec3::from(light.color().map(f64::from));
        let intensity = light.intensity() as f64;
        if !(color.is_finite()
            && color.min_element() >= 0.0
            && intensity.is_finite()
            && intensity >= 0.0)
        {
            return Err(Error::input(
                origin,
                format!("color {color} and intensity {intensity} must be finite and non-negative"),
            ));
        }
        let distribution = match light.kind() {
            Kind::Directional => {
                // Placed once the scene's bounds are known (`place_suns`).
                let dir = world.transform_vector3(-DVec3::Z).normalize_or_zero();
                if dir == DVec3::ZERO {
                    return Err(Error::input(
                        origin,
                        "the node's transform collapses the light's direction",
                    ));
                }
                self.suns.push((name, origin, dir, intensity, color));
                return Ok(());
            }
            Kind::Point => Distribution::Isotropic,
            Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => Distribution::Spot {
                inner_deg: (inner_cone_angle as f64).to_degrees(),
                outer_deg: (outer_cone_angle as f64).to_degrees(),
            },
        };
        if light.range().is_some() {
            self.ranged += 1;
        }
        let y = super::luminaire::luminance(color);
        let bad = |m: String| Error::input(origin.clone(), m);
        let position = world.transform_point3(DVec3::ZERO);
        let axis = world.transform_vector3(-DVec3::Z);
        let world_from_luminaire = frame(axis, 0.0)
            .ok_or_else(|| bad("the node's transform collapses the light's direction".into()))?;
        let l = Luminaire {
            name,
            origin: origin.clone(),
            position,
            world_from_luminaire,
            distribution,
            scale: if y > 0.0 { intensity * y } else { 0.0 },
            color: if y > 0.0 { color / y } else { DVec3::ONE },
        };
        l.validate()?;
        self.luminaires.push(l);
        Ok(())
    }

    fn camera(&mut self, cam: &gltf::Camera, node: &gltf::Node, world: DMat4) -> Result<()> {
        let p = match cam.projection() {
            gltf::camera::Projection::Orthographic(_) => {
                self.orthographic += 1;
                return Ok(());
            }
            gltf::camera::Projection::Perspective(p) => p,
        };
        if self.camera.is_some() {
            self.other_cameras += 1;
            return Ok(());
        }
        let aspect = p
            .aspect_ratio()
            .map(|a| a as f64)
            .filter(|a| a.is_finite() && *a > 0.0)
            .unwrap_or(4.0 / 3.0);
        let width = ((CAMERA_HEIGHT as f64 * aspect).round() as u32).clamp(1, 16384);
        let eye = world.transform_point3(DVec3::ZERO);
        let forward = world.transform_vector3(-DVec3::Z).normalize_or_zero();
        let up = world.transform_vector3(DVec3::Y);
        let c = Camera {
            eye: eye.to_array(),
            look_at: (eye + forward).to_array(),
            up: up.to_array(),
            fov_y_deg: (p.yfov() as f64).to_degrees(),
            width,
            height: CAMERA_HEIGHT,
        };
        c.validate(&format!(
            "{}: camera {} of node '{}'",
            self.file,
            cam.index(),
            node.name().unwrap_or("")
        ))?;
        self.camera = Some(c);
        Ok(())
    }

    fn group(&mut self, node: &gltf::Node, mesh: &gltf::Mesh) -> usize {
        let name = node
            .name()
            .filter(|n| !n.is_empty())
            .or(mesh.name().filter(|n| !n.is_empty()))
            .map(str::to_string)
            .unwrap_or_else(|| format!("node {}", node.index()));
        match self.groups.iter().position(|g| *g == name) {
            Some(g) => g,
            None => {
                self.groups.push(name);
                self.groups.len() - 1
            }
        }
    }

    fn mesh(&mut self, node: &gltf::Node, mesh: &gltf::Mesh, world: DMat4) -> Result<()> {
        let group = self.group(node, mesh);
        let flip = world.determinant() < 0.0;
        let here = format!(
            "{}: node '{}' mesh '{}'",
            self.file,
            node.name().unwrap_or(&format!("{}", node.index())),
            mesh.name().unwrap_or(&format!("{}", mesh.index()))
        );
        for prim in mesh.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                self.other_modes += 1;
                continue;
            }
            if prim.morph_targets().len() > 0 {
                self.morph_targets += 1;
            }
            let at = format!("{here} primitive {}", prim.index());
            let material = self.material(&prim.material())?;
            let (positions, indices) = world_triangles(self.buffers, &prim, world, &at)?;
            let buffers = self.buffers;
            let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
            let tex_set = prim
                .material()
                .pbr_metallic_roughness()
                .base_color_texture()
                .map(|t| t.tex_coord());
            let uvs: Option<Vec<DVec2>> = match tex_set {
                Some(set) if self.materials[material].texture.is_some() => {
                    match reader.read_tex_coords(set) {
                        Some(t) => Some(
                            t.into_f32()
                                .map(|[u, v]| DVec2::new(u as f64, 1.0 - v as f64))
                                .collect(),
                        ),
                        None => {
                            self.missing_uv.push(format!("{at} (TEXCOORD_{set})"));
                            None
                        }
                    }
                }
                _ => None,
            };
            if let Some(uv) = &uvs {
                if uv.len() != positions.len() {
                    return Err(Error::input(
                        at,
                        format!(
                            "has {} texture coordinates for {} positions",
                            uv.len(),
                            positions.len()
                        ),
                    ));
                }
            }
            for (t, tri) in indices.chunks_exact(3).enumerate() {
                let mut idx = [tri[0] as usize, tri[1] as usize, tri[2] as usize];
                if flip {
                    idx.swap(1, 2);
                }
                self.polygons.push(Polygon {
                    vertices: idx.iter().map(|&i| positions[i]).collect(),
                    uvs: uvs.as_ref().map(|uv| idx.iter().map(|&i| uv[i]).collect()),
                    material,
                    group,
                    origin: format!("{at} triangle {t}"),
                });
            }
        }
        Ok(())
    }

    fn material(&mut self, m: &gltf::Material) -> Result<usize> {
        if let Some(&i) = self.material_of.get(&m.index()) {
            return Ok(i);
        }
        let name = m
            .name()
            .map(str::to_string)
            .unwrap_or_else(|| match m.index() {
                Some(i) => format!("material {i}"),
                None => "default".into(),
            });
        let pbr = m.pbr_metallic_roughness();
        let [r, g, b, _] = pbr.base_color_factor().map(|x| x as f64);
        let mut rho = DVec3::new(r, g, b);
        if !rho.is_finite() || rho.min_element() < 0.0 {
            return Err(Error::input(
                format!("{}: material '{name}'", self.file),
                format!(
                    "baseColorFactor {:?} must be finite and non-negative",
                    rho.to_array()
                ),
            ));
        }
        if rho.max_element() > MAX_REFLECTANCE {
            self.lowered.push(format!("'{name}' {:?}", rho.to_array()));
            rho = rho.min(DVec3::splat(MAX_REFLECTANCE));
        }
        let strength = m.emissive_strength().unwrap_or(1.0) as f64;
        let emission = DVec3::from(m.emissive_factor().map(|x| x as f64)) * strength;
        if emission.max_element() > super::MAX_EMISSION {
            return Err(Error::input(
                format!("{}: material '{name}'", self.file),
                format!(
                    "emissiveFactor x emissiveStrength is {:e} W/(sr m^2), above the {:e} this program accepts; check the strength's unit and exponent",
                    emission.max_element(),
                    super::MAX_EMISSION
                ),
            ));
        }
        let mut ignored = Vec::new();
        let texture = match pbr.base_color_texture() {
            Some(info) => {
                if info.texture_transform().is_some() {
                    ignored.push("KHR_texture_transform of the base colour texture".to_string());
                }
                self.image(&info.texture().source(), &name)?
            }
            None => None,
        };
        if pbr.metallic_factor() > 0.0 {
            ignored.push(format!("metallicFactor {}", pbr.metallic_factor()));
        }
        if pbr.metallic_roughness_texture().is_some() {
            ignored.push("metallicRoughnessTexture".into());
        }
        if m.normal_texture().is_some() {
            ignored.push("normalTexture".into());
        }
        if m.occlusion_texture().is_some() {
            ignored.push("occlusionTexture".into());
        }
        if m.emissive_texture().is_some() {
            ignored.push("emissiveTexture".into());
        }
        match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => {}
            a => ignored.push(format!("alphaMode {a:?} (surfaces are opaque)")),
        }
        if m.transmission().is_some() {
            ignored.push("KHR_materials_transmission".into());
        }
        if m.ior().is_some() {
            ignored.push("KHR_materials_ior".into());
        }
        if m.volume().is_some() {
            ignored.push("KHR_materials_volume".into());
        }
        if m.specular().is_some() {
            ignored.push("KHR_materials_specular".into());
        }
        if m.unlit() {
            ignored.push("KHR_materials_unlit".into());
        }
        if m.pbr_specular_glossiness().is_some() {
            ignored.push("KHR_materials_pbrSpecularGlossiness".into());
        }
        if m.index().is_some() {
            // Material extensions the crate does not parse, from the file's own list.
            for e in self.doc.extensions_used() {
                let read = [
                    "KHR_materials_emissive_strength",
                    "KHR_materials_transmission",
                    "KHR_materials_ior",
                    "KHR_materials_volume",
                    "KHR_materials_specular",
                    "KHR_materials_unlit",
                    "KHR_materials_pbrSpecularGlossiness",
                ];
                if e.starts_with("KHR_materials_") && !read.contains(&e) {
                    ignored.push(format!("{e} (if this material uses it)"));
                }
            }
        }
        if !ignored.is_empty() {
            self.warnings.push(Warning(format!(
                "{}: material '{name}': {} ignored; mapped: baseColor -> reflectance {:.3} {:.3} {:.3}{}, emissive -> Ke {} {} {} W/(sr m^2)",
                self.file,
                ignored.join(", "),
                rho.x,
                rho.y,
                rho.z,
                if texture.is_some() { " times the base colour texture" } else { "" },
                emission.x,
                emission.y,
                emission.z
            )));
        }
        if m.double_sided() {
            self.double_sided.push(name.clone());
        }
        self.materials.push(Material {
            name,
            rho,
            emission,
            texture,
        });
        let i = self.materials.len() - 1;
        self.material_of.insert(m.index(), i);
        Ok(i)
    }

    /// The base colour image `image`, decoded to linear RGB (cached per image).
    fn image(&mut self, image: &gltf::Image, material: &str) -> Result<Option<Texture>> {
        if let Some(t) = self.images.get(&image.index()) {
            return Ok(t.clone());
        }
        let t = decode_image(
            image,
            self.base,
            self.buffers,
            self.file,
            &format!("base colour of material '{material}'"),
        )?;
        self.images.insert(image.index(), Some(t.clone()));
        Ok(Some(t))
    }

    fn finish_warnings(&mut self) {
        let file = self.file;
        let mut w = |s: String| self.warnings.push(Warning(format!("{file}: {s}")));
        if !self.lowered.is_empty() {
            w(format!(
                "base colour of material(s) {} lowered to at most {MAX_REFLECTANCE} per channel (radiosity needs reflectance below 1)",
                self.lowered.join(", ")
            ));
        }
        if !self.double_sided.is_empty() {
            w(format!(
                "material(s) '{}' are double-sided; polygons reflect and emit on their front side only unless the run is --two-sided",
                self.double_sided.join("', '")
            ));
        }
        if !self.missing_uv.is_empty() {
            w(format!(
                "{} primitive(s) with a base colour texture have no texture coordinates ({}); the texture is not applied to them",
                self.missing_uv.len(),
                self.missing_uv.iter().take(3).cloned().collect::<Vec<_>>().join("; ")
            ));
        }
        if self.other_modes > 0 {
            w(format!(
                "{} primitive(s) not in TRIANGLES mode (points, lines, strips or fans) skipped",
                self.other_modes
            ));
        }
        if self.orthographic > 0 {
            w(format!(
                "{} orthographic camera(s) ignored (only perspective cameras are used)",
                self.orthographic
            ));
        }
        if self.other_cameras > 0 {
            w(format!(
                "{} further perspective camera(s) ignored (the first one is the scene camera)",
                self.other_cameras
            ));
        }
        if self.skins > 0 {
            w(format!(
                "{} skinned node(s): skins ignored (the mesh is used in its bind pose)",
                self.skins
            ));
        }
        if self.morph_targets > 0 {
            w(format!("{} primitive(s) with morph targets: morph targets ignored (the base shape is used)", self.morph_targets));
        }
        let animations = self.doc.animations().count();
        if animations > 0 {
            w(format!(
                "{animations} animation(s) ignored (the scene is taken at rest)"
            ));
        }
        let used: Vec<&str> = self.doc.extensions_used().collect();
        if self.directional > 0 {
            w(format!(
                "{} directional light(s) (KHR_lights_punctual) ignored: the scene has no geometry to light",
                self.directional
            ));
        }
        if self.ranged > 0 {
            w(format!(
                "the `range` of {} punctual light(s) ignored: their light falls off as 1/d^2 without a cut-off",
                self.ranged
            ));
        }
        if used.contains(&"KHR_texture_transform") {
            w("KHR_texture_transform ignored (textures are read untransformed)".into());
        }
    }
}

/// A triangle primitive's vertex positions in world space (`world` applied) and its indices
/// (whole triangles; sequential without an index accessor), with the checks both the scene
/// loader and the bake input need: accessors inside their buffers, positions present and
/// finite before and after the transform, indices in range. Errors are located at `at`
/// (a triangle's index error at `AT triangle T`).
fn world_triangles(
    buffers: &[gltf::buffer::Data],
    prim: &gltf::Primitive,
    world: DMat4,
    at: &str,
) -> Result<(Vec<DVec3>, Vec<u32>)> {
    for (semantic, acc) in prim.attributes() {
        check_accessor(buffers, &acc, at)?;
        check_semantic(&acc, &semantic, at)?;
    }
    if let Some(acc) = prim.indices() {
        check_accessor(buffers, &acc, at)?;
        use gltf::accessor::{DataType as D, Dimensions};
        if !matches!(acc.data_type(), D::U8 | D::U16 | D::U32)
            || acc.dimensions() != Dimensions::Scalar
        {
            return Err(wrong_type(
                &acc,
                "indices",
                "UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT SCALAR",
                at,
            ));
        }
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
    let positions: Vec<DVec3> = match reader.read_positions() {
        Some(p) => p.map(|v| DVec3::from(v.map(|x| x as f64))).collect(),
        None => {
            return Err(Error::input(
                at,
                "has no POSITION attribute (or its buffer is missing); every triangle primitive needs positions",
            ))
        }
    };
    if let Some((i, v)) = positions.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::input(
            at,
            format!("POSITION {i} is {v}, not a finite number; fix the positions in the file"),
        ));
    }
    let positions: Vec<DVec3> = positions
        .iter()
        .map(|&v| world.transform_point3(v))
        .collect();
    if let Some((i, v)) = positions.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::input(
            at,
            format!("vertex {i} is {v} after the node transforms, not a finite number; fix the positions or the transforms"),
        ));
    }
    let mut indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    indices.truncate(indices.len() - indices.len() % 3);
    if let Some(k) = indices.iter().position(|&i| i as usize >= positions.len()) {
        return Err(Error::input(
            format!("{at} triangle {}", k / 3),
            format!(
                "index {} is out of range ({} vertices)",
                indices[k],
                positions.len()
            ),
        ));
    }
    Ok((positions, indices))
}

/// Refuses an attribute accessor whose element type is not one glTF allows for the attributes
/// this loader reads (POSITION: FLOAT VEC3; TEXCOORD_n: FLOAT, or normalized UNSIGNED_BYTE
/// or UNSIGNED_SHORT, VEC2): the crate's readers assume them and panic (`unreachable!`, a
/// slice assertion) on others. Attributes the loader does not read are left alone.
fn check_semantic(acc: &gltf::Accessor, semantic: &gltf::Semantic, at: &str) -> Result<()> {
    use gltf::accessor::{DataType as D, Dimensions};
    let (ok, name, expected) = match semantic {
        gltf::Semantic::Positions => (
            acc.data_type() == D::F32 && acc.dimensions() == Dimensions::Vec3,
            semantic.to_string(),
            "FLOAT VEC3",
        ),
        gltf::Semantic::TexCoords(_) => (
            acc.dimensions() == Dimensions::Vec2
                && match acc.data_type() {
                    D::F32 => true,
                    D::U8 | D::U16 => acc.normalized(),
                    _ => false,
                },
            semantic.to_string(),
            "FLOAT, or normalized UNSIGNED_BYTE or UNSIGNED_SHORT, VEC2",
        ),
        _ => return Ok(()),
    };
    if ok {
        Ok(())
    } else {
        Err(wrong_type(acc, &name, expected, at))
    }
}

/// The error for accessor `acc` (used as `what`) whose element type is not `expected`.
fn wrong_type(acc: &gltf::Accessor, what: &str, expected: &str, at: &str) -> Error {
    use gltf::accessor::DataType as D;
    let component = match acc.data_type() {
        D::I8 => "BYTE",
        D::U8 => "UNSIGNED_BYTE",
        D::I16 => "SHORT",
        D::U16 => "UNSIGNED_SHORT",
        D::U32 => "UNSIGNED_INT",
        D::F32 => "FLOAT",
    };
    use gltf::accessor::Dimensions as T;
    let kind = match acc.dimensions() {
        T::Scalar => "SCALAR",
        T::Vec2 => "VEC2",
        T::Vec3 => "VEC3",
        T::Vec4 => "VEC4",
        T::Mat2 => "MAT2",
        T::Mat3 => "MAT3",
        T::Mat4 => "MAT4",
    };
    Error::input(
        at,
        format!(
            "accessor {} ({what}) holds {}{component} {kind} elements; {what} must be {expected} (glTF 2.0 spec, meshes); the file is malformed: re-export it or check it with the Khronos glTF validator",
            acc.index(),
            if acc.normalized() { "normalized " } else { "" },
        ),
    )
}

/// Refuses an accessor whose elements lie outside its buffer view, a view outside its
/// buffer, or a byte stride smaller than an element (the crate would panic on them).
fn check_accessor(buffers: &[gltf::buffer::Data], acc: &gltf::Accessor, at: &str) -> Result<()> {
    let bad = |what: String| {
        Err(Error::input(
            at,
            format!(
                "accessor {} {what}: the file is truncated or malformed; re-export it",
                acc.index()
            ),
        ))
    };
    if let Some(sparse) = acc.sparse() {
        // The crate bounds-checks the sparse slices, but steps through them by the views'
        // strides: one smaller than an element panics as the dense case does.
        let (indices, values) = (sparse.indices(), sparse.values());
        for (what, view, size) in [
            (
                "sparse indices",
                indices.view(),
                indices.index_type().size(),
            ),
            ("sparse values", values.view(), acc.size()),
        ] {
            if view.stride().is_some_and(|s| s < size) {
                return bad(format!(
                    "has {size}-byte {what} but their buffer view {} has byteStride {}; sparse views take no stride",
                    view.index(),
                    view.stride().unwrap_or(0)
                ));
            }
        }
    }
    let Some(view) = acc.view() else {
        return Ok(());
    };
    let buffer = buffers.get(view.buffer().index()).map_or(0, |b| b.len());
    let view_end = view.offset().checked_add(view.length());
    if view_end.is_none_or(|end| end > buffer) {
        return bad(format!(
            "uses buffer view {}, which lies outside buffer {}",
            view.index(),
            view.buffer().index()
        ));
    }
    let size = acc.size();
    let stride = view.stride().unwrap_or(size);
    if stride < size {
        return bad(format!(
            "has {size}-byte elements but its buffer view {} has byteStride {stride}; the stride must be at least the element size",
            view.index()
        ));
    }
    if acc.count() > 0 {
        let end = (acc.count() - 1)
            .checked_mul(stride)
            .and_then(|x| x.checked_add(size))
            .and_then(|x| x.checked_add(acc.offset()));
        if end.is_none_or(|end| end > view.length()) {
            return bad(format!(
                "holds {} elements, more than its buffer view {} has room for",
                acc.count(),
                view.index()
            ));
        }
    }
    Ok(())
}

/// Refuses a relative URI whose percent-encoding does not decode to UTF-8 (the crate would
/// panic on it).
fn check_uri(uri: &str, file: &str, what: &str) -> Result<()> {
    if uri.contains(':') {
        return Ok(());
    }
    if std::str::from_utf8(&percent_decode(uri)).is_err() {
        return Err(Error::input(
            file,
            format!(
                "{what}: the URI's percent-encoding is not UTF-8; fix the file name in the file"
            ),
        ));
    }
    Ok(())
}

/// The bytes a relative URI's percent-encoding stands for (`%20` -> a space; a `%` not
/// followed by two hex digits stays as it is).
pub(crate) fn percent_decode(uri: &str) -> Vec<u8> {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        match (
            b[i],
            b.get(i + 1).and_then(|&c| hex(c)),
            b.get(i + 2).and_then(|&c| hex(c)),
        ) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (c, _, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    out
}

/// Decodes glTF image `image` (embedded, data URI or a file next to the glTF) to a linear
/// texture; `role` says what it is for in messages (`base colour of material 'M'`).
pub(super) fn decode_image(
    image: &gltf::Image,
    base: &Path,
    buffers: &[gltf::buffer::Data],
    file: &str,
    role: &str,
) -> Result<Texture> {
    let what = match image.source() {
        gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => {
            format!(
                "image {} file '{}'",
                image.index(),
                base.join(uri).display()
            )
        }
        _ => format!("image {} (embedded)", image.index()),
    };
    if let gltf::image::Source::Uri { uri, .. } = image.source() {
        check_uri(uri, file, &what)?;
    }
    if let gltf::image::Source::View { view, .. } = image.source() {
        let len = buffers.get(view.buffer().index()).map_or(0, |b| b.len());
        if view
            .offset()
            .checked_add(view.length())
            .is_none_or(|end| end > len)
        {
            return Err(Error::input(
                file,
                format!("{what}: its buffer view lies outside the buffer; the file is truncated or malformed"),
            ));
        }
    }
    let data = gltf::image::Data::from_source(image.source(), Some(base), buffers)
        .map_err(|e| Error::input(file, format!("cannot read {what} ({role}): {e}")))?;
    to_texture(&data, &format!("{file}: {what}"))
        .map_err(|m| Error::input(file, format!("{what} ({role}): {m}")))
}

/// A decoded glTF image as a linear texture (8- or 16-bit channels taken as sRGB; grey and
/// grey-alpha images spread to RGB; alpha ignored).
fn to_texture(data: &gltf::image::Data, path: &str) -> std::result::Result<Texture, String> {
    use gltf::image::Format;
    let (channels, bytes) = match data.format {
        Format::R8 => (1, 1),
        Format::R8G8 => (2, 1),
        Format::R8G8B8 => (3, 1),
        Format::R8G8B8A8 => (4, 1),
        Format::R16 => (1, 2),
        Format::R16G16 => (2, 2),
        Format::R16G16B16 => (3, 2),
        Format::R16G16B16A16 => (4, 2),
        f => {
            return Err(format!(
                "pixel format {f:?} is not supported; use an 8-bit PNG or JPEG"
            ))
        }
    };
    let (width, height) = (data.width, data.height);
    let n = width as usize * height as usize;
    if n == 0 {
        return Err("the image is empty".into());
    }
    if data.pixels.len() < n * channels * bytes {
        return Err("the image's pixel data is shorter than its size".into());
    }
    let value = |k: usize| -> f32 {
        if bytes == 1 {
            data.pixels[k] as f32 / 255.0
        } else {
            u16::from_ne_bytes([data.pixels[2 * k], data.pixels[2 * k + 1]]) as f32 / 65535.0
        }
    };
    let texels = (0..n)
        .map(|p| {
            let at = |c: usize| srgb_to_linear(value(p * channels + c));
            match channels {
                1 | 2 => [at(0); 3],
                _ => [at(0), at(1), at(2)],
            }
        })
        .collect();
    Ok(Texture {
        path: path.to_string(),
        width,
        height,
        texels,
    })
}

/// A glTF file as a lightmap baker needs it: the document as it is (to be written back with
/// lightmaps added, unchanged otherwise), its buffers, every drawn triangle primitive in
/// world space, and the materials they use as viewers show them (for the unlit output; see
/// [`super::surface`] and [`load_bake_input`]).
#[derive(Clone, Debug)]
pub struct BakeInput {
    /// The file, for messages.
    pub file: String,
    /// Its folder (external buffers and images are relative to it).
    pub base: std::path::PathBuf,
    /// The document's JSON as in the file (every extension and extra kept).
    pub json: serde_json::Value,
    /// Each buffer's bytes, in the document's order.
    pub buffers: Vec<Vec<u8>>,
    /// Every TRIANGLES primitive of every mesh node of the scene walked, once per node that
    /// draws it.
    pub instances: Vec<PrimitiveInstance>,
    /// What was ignored (other primitive modes, ...), one warning each.
    pub warnings: Vec<Warning>,
    /// The materials the instances use, with their textures (for the unlit output).
    pub surfaces: super::surface::Surfaces,
}

/// One triangle primitive as drawn by one node.
#[derive(Clone, Debug)]
pub struct PrimitiveInstance {
    /// Node, mesh and primitive index in the document.
    pub node: usize,
    /// Mesh index.
    pub mesh: usize,
    /// Primitive index within the mesh.
    pub primitive: usize,
    /// `FILE: node 'N' mesh 'M' primitive P`, for messages.
    pub name: String,
    /// Vertex positions in world space (metres).
    pub positions: Vec<DVec3>,
    /// Triangle list into `positions`, in the file's order and winding.
    pub indices: Vec<u32>,
    /// The node's transform mirrors (negative determinant): the front side of a triangle is
    /// then clockwise in world space, as glTF specifies.
    pub mirrored: bool,
    /// TEXCOORD_1, when the primitive has it (glTF convention: v down).
    pub lightmap_uvs: Option<Vec<[f32; 2]>>,
    /// The primitive's glTF material (None: the default material).
    pub material: Option<usize>,
    /// The texture coordinate sets its material's base colour and emissive textures read,
    /// as `(n, TEXCOORD_n per vertex)` (a set the primitive lacks is left out: the texture
    /// is then not applied, as in the scene loader).
    pub tex_coords: Vec<(u32, Vec<[f32; 2]>)>,
}

impl PrimitiveInstance {
    /// World-space unit normal of triangle `t` (its front side), or zero for a degenerate one.
    pub fn face_normal(&self, t: usize) -> DVec3 {
        let [a, b, c] = self.triangle(t);
        let n = (b - a).cross(c - a);
        let n = if self.mirrored { -n } else { n };
        n.normalize_or_zero()
    }

    /// The corners of triangle `t` in world space.
    pub fn triangle(&self, t: usize) -> [DVec3; 3] {
        let i = &self.indices[3 * t..3 * t + 3];
        [0, 1, 2].map(|k| self.positions[i[k] as usize])
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// Reads `path` (`.gltf` or `.glb`) for baking: the same walk and checks as [`load_gltf`]
/// (default scene, node transforms in f64, accessors inside their buffers, indices in range,
/// finite positions), keeping the document and buffers so the file can be written back; the
/// base colour and emissive images of the materials the primitives use are decoded
/// ([`super::surface`]).
pub fn load_bake_input(path: &Path) -> Result<BakeInput> {
    read_guarded(path, bake_input_from_bytes)
}

fn bake_input_from_bytes(bytes: &[u8], base: &Path, file: &str) -> Result<BakeInput> {
    let (doc, buffers, mut warnings, json) = open(bytes, base, file)?;
    let json: serde_json::Value = serde_json::from_slice(&json)
        .map_err(|e| Error::input(file, format!("not a valid glTF 2.0 file (JSON: {e})")))?;
    let mut instances = Vec::new();
    let mut other_modes = 0usize;
    let mut used_materials = std::collections::BTreeSet::new();
    let mut stack: Vec<(gltf::Node, DMat4, usize)> = scene_roots(&doc)
        .into_iter()
        .rev()
        .map(|n| (n, DMat4::IDENTITY, 0))
        .collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > 256 {
            return Err(Error::input(
                file,
                format!(
                    "node {} is nested more than 256 deep (a cycle?)",
                    node.index()
                ),
            ));
        }
        let world = parent * local_matrix(&node);
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    other_modes += 1;
                    continue;
                }
                let name = format!(
                    "{file}: node '{}' mesh '{}' primitive {}",
                    node.name().map_or(node.index().to_string(), str::to_string),
                    mesh.name().map_or(mesh.index().to_string(), str::to_string),
                    prim.index()
                );
                let (positions, indices) = world_triangles(&buffers, &prim, world, &name)?;
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let lightmap_uvs: Option<Vec<[f32; 2]>> =
                    reader.read_tex_coords(1).map(|t| t.into_f32().collect());
                if let Some(uv) = &lightmap_uvs {
                    if uv.len() != positions.len() {
                        return Err(Error::input(
                            name,
                            format!(
                                "has {} TEXCOORD_1 values for {} positions",
                                uv.len(),
                                positions.len()
                            ),
                        ));
                    }
                }
                let material = prim.material();
                let mut sets: Vec<u32> = [
                    material
                        .pbr_metallic_roughness()
                        .base_color_texture()
                        .map(|t| t.tex_coord()),
                    material.emissive_texture().map(|t| t.tex_coord()),
                ]
                .into_iter()
                .flatten()
                .collect();
                sets.sort_unstable();
                sets.dedup();
                let mut tex_coords = Vec::new();
                for set in sets {
                    let Some(t) = reader.read_tex_coords(set) else {
                        continue;
                    };
                    let t: Vec<[f32; 2]> = t.into_f32().collect();
                    if t.len() != positions.len() {
                        return Err(Error::input(
                            name,
                            format!(
                                "has {} TEXCOORD_{set} values for {} positions",
                                t.len(),
                                positions.len()
                            ),
                        ));
                    }
                    tex_coords.push((set, t));
                }
                if let Some(m) = material.index() {
                    used_materials.insert(m);
                }
                instances.push(PrimitiveInstance {
                    node: node.index(),
                    mesh: mesh.index(),
                    primitive: prim.index(),
                    name,
                    positions,
                    indices,
                    mirrored: world.determinant() < 0.0,
                    lightmap_uvs,
                    material: material.index(),
                    tex_coords,
                });
            }
        }
        let children: Vec<gltf::Node> = node.children().collect();
        for c in children.into_iter().rev() {
            stack.push((c, world, depth + 1));
        }
    }
    if other_modes > 0 {
        warnings.push(Warning(format!(
            "{file}: {other_modes} primitive(s) are points, lines, strips or fans; they get no lightmap"
        )));
    }
    let surfaces = super::surface::read(&doc, &buffers, base, file, &used_materials)?;
    Ok(BakeInput {
        file: file.to_string(),
        base: base.to_path_buf(),
        json,
        buffers: buffers.into_iter().map(|d| d.0).collect(),
        instances,
        warnings,
        surfaces,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A panic caught by `read_guarded` reaches no panic hook (nothing is printed), becomes
    /// the malformed-file error, and the hook in place before is back afterwards.
    #[test]
    fn a_caught_panic_is_silent_and_the_hook_is_restored() {
        static CALLS: AtomicUsize = AtomicUsize::new(0);
        let me = std::thread::current().id();
        let default = std::sync::Arc::new(std::panic::take_hook());
        let forward = default.clone();
        std::panic::set_hook(Box::new(move |info| {
            if std::thread::current().id() == me {
                CALLS.fetch_add(1, Ordering::SeqCst);
            } else {
                forward(info);
            }
        }));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.gltf");
        std::fs::write(&path, b"{}").unwrap();
        let r: Result<()> = read_guarded(&path, |_, _, _| panic!("inside the reader"));
        let e = r.unwrap_err().to_string();
        assert!(e.contains("p.gltf") && e.contains("malformed"), "{e}");
        assert_eq!(
            CALLS.load(Ordering::SeqCst),
            0,
            "the hook saw the caught panic"
        );
        // The counting hook is in place again.
        let _ = std::panic::catch_unwind(|| panic!("after"));
        assert_eq!(CALLS.load(Ordering::SeqCst), 1);
        drop(std::panic::take_hook());
        std::panic::set_hook(Box::new(move |info| default(info)));
    }
}
