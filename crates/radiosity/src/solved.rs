//! The embedder's front door: a scene solved once, rendered, probed, baked and saved as often
//! as needed without solving again (the solution is view-independent).
//!
//! **Role.** [`Solved::solve`] validates a [`Scene`] and solves it (the pipeline without its
//! image); the [`Solved`] it returns holds what re-rendering needs: the validated scene (its
//! materials and textures), the [`PatchMesh`], the [`Solution`], the [`Settings`] of the solve
//! and the solve's [`Report`]. From it: [`Solved::render`] (images from any camera),
//! [`Solved::probe`] (irradiance and radiosity at any point and normal),
//! [`Solved::vertex_irradiance`] (irradiance per input vertex, so an engine tool needs no
//! knowledge of patches), [`Solved::save`] / [`Solved::load`] (a compact binary file, for
//! re-rendering later or elsewhere).
//!
//! **Inputs.** A scene (loaded by [`crate::scene`], built by hand, or from an engine's indexed
//! triangles by [`IndexedMesh`]), settings, and a progress callback receiving
//! [`Event`]s (it may be called from several threads).
//!
//! **Outputs.** Linear radiance images ([`Image`]), [`ProbeValue`]s in W/m^2, per-vertex
//! irradiance in W/m^2, the solve's report, and the solved-scene file.
//!
//! **Invariants.** The fields are private, so the mesh, the solution and the scene always
//! belong together (the file reader checks every index before it builds a `Solved`). A render
//! with the settings of the solve gives bit for bit the image that [`pipeline::run`] renders
//! with them; so does a render of a saved and reloaded `Solved` (the file stores every value
//! exactly). Mesh settings (two-sidedness) always come from the solve; a render's settings
//! choose only the display, sampling, seed and exposure.
//!
//! ```
//! use radiosity::{scene::builtin, settings::Settings, solve::Solver, solved::Solved};
//! use glam::DVec3;
//! let mut settings = Settings { solver: Solver::GAUSS_SEIDEL, ..Settings::default() };
//! settings.mesh.patches = Some(60);
//! let solved = Solved::solve(builtin::cornell_box(), &settings, &|_| {})?;
//! // Images from any camera, without solving again.
//! (settings.render.width, settings.render.height, settings.render.spp) = (Some(16), Some(12), 1);
//! let image = solved.render(&solved.camera(&settings)?, &settings, &|_| {})?;
//! assert_eq!(image.pixels.len(), 16 * 12);
//! // Irradiance at a floor point, and at every input vertex.
//! let floor = solved.probe(DVec3::new(0.278, 0.0, 0.28), DVec3::Y).expect("the floor");
//! assert!(floor.irradiance.x > 0.0);
//! assert_eq!(solved.vertex_irradiance().len(),
//!            solved.scene().polygons.iter().map(|p| p.vertices.len()).sum::<usize>());
//! // Saved exactly: the same bytes again after a round trip.
//! let back = Solved::from_bytes(&solved.to_bytes(), "in memory")?;
//! assert_eq!(back.to_bytes(), solved.to_bytes());
//! # Ok::<(), radiosity::Error>(())
//! ```
//!
//! **File format** (version [`FORMAT_VERSION`]): the 16 bytes [`MAGIC`], the version as a
//! little-endian `u32`, then MessagePack values back to back: the scene, the mesh, the solution
//! (structs as arrays: compact), the settings and the report (structs as maps: these carry the
//! JSON report's tagged enums and optional fields), and the indexed input (or nil). Floats are
//! stored as IEEE doubles (or singles where the library holds `f32`), exactly.

use crate::error::{Error, Result};
use crate::export::report::Report;
use crate::mesh::PatchMesh;
use crate::pipeline::{self, stages, Event};
use crate::render::{CacheStats, Image, SceneView};
use crate::scene::arrays::{IndexedInput, IndexedMesh};
use crate::scene::{Camera, Scene};
use crate::settings::Settings;
use crate::solve::Solution;
use glam::DVec3;
use serde::de::DeserializeOwned;
use std::path::Path;
use std::time::Instant;

/// The first bytes of a solved-scene file.
pub const MAGIC: [u8; 16] = *b"radiosity-solved";

/// Version of the solved-scene file format written by [`Solved::save`]; files of other
/// versions are refused with a message naming both. The scene, mesh and solution are stored
/// positionally (structs as arrays): adding, removing or reordering a field of `Scene`,
/// `Polygon`, `Material`, `Texture`, `PatchMesh`, `Patch`, `Node`, `Anchor`, `Solution` or
/// `IndexedInput` changes the format, so bump this with it.
pub const FORMAT_VERSION: u32 = 1;

/// A solved scene, ready to render, probe, bake and save.
#[derive(Clone, Debug)]
pub struct Solved {
    scene: Scene,
    mesh: PatchMesh,
    solution: Solution,
    settings: Settings,
    report: Report,
    input: Option<IndexedInput>,
}

/// The solution at a surface point, interpolated as in the smooth display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeValue {
    /// Irradiance E arriving at the front side, W/m^2 (linear RGB).
    pub irradiance: DVec3,
    /// Radiosity B leaving the surface, W/m^2 (emission included; radiance is B / pi).
    pub radiosity: DVec3,
}

/// An image rendered from a [`Solved`] with what the exporters need next to it.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// Linear radiance, W/(sr m^2).
    pub image: Image,
    /// The camera it was rendered from.
    pub camera: Camera,
    /// Exposure scale of the PNG and the glTF vertex colours (the settings' fixed scale, or
    /// the automatic one of this image).
    pub exposure_scale: f64,
    /// The solve's report with this image's settings, display, camera, exposure, render time
    /// and irradiance-cache statistics.
    pub report: Report,
}

impl Solved {
    /// Validates `scene` and `settings` and solves, without rendering an image: the
    /// pipeline's stages up to the solution, then the probes of `settings.probes` and the
    /// report. `settings.render.enabled` and `settings.render.extra_cameras` are not used here
    /// (render with [`Solved::render`]).
    pub fn solve(
        scene: Scene,
        settings: &Settings,
        progress: &(dyn Fn(Event) + Sync),
    ) -> Result<Solved> {
        let mut run = settings.clone();
        run.render.enabled = false;
        run.render.extra_cameras.clear();
        let out = pipeline::run(scene, &run, progress)?;
        Ok(Solved {
            scene: out.scene,
            mesh: out.mesh,
            solution: out.solution,
            settings: settings.clone(),
            report: out.report,
            input: None,
        })
    }

    /// As [`Solved::solve`] for an engine's indexed triangles; the solved scene remembers the
    /// triangles, so [`Solved::indexed_vertex_irradiance`] answers per input vertex.
    pub fn solve_indexed(
        mesh: &IndexedMesh,
        settings: &Settings,
        progress: &(dyn Fn(Event) + Sync),
    ) -> Result<Solved> {
        let mut solved = Solved::solve(mesh.to_scene()?, settings, progress)?;
        solved.input = Some(mesh.input_for(&solved.scene));
        Ok(solved)
    }

    /// The validated scene (degenerate polygons dropped).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The patches the solution lives on.
    pub fn mesh(&self) -> &PatchMesh {
        &self.mesh
    }

    /// Radiosity and irradiance per patch, and the power bookkeeping.
    pub fn solution(&self) -> &Solution {
        &self.solution
    }

    /// The settings of the solve.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Replaces how points are measured ([`Solved::measure_many`], [`Solved::measure_set`]):
    /// accuracy, bounces, the grid filter; the solution is unchanged. An error, and nothing
    /// changed, when a value is out of range.
    pub fn set_measure(&mut self, measure: crate::settings::MeasureSettings) -> Result<()> {
        let mut s = self.settings.clone();
        s.measure = measure;
        s.validate()?;
        self.settings = s;
        Ok(())
    }

    /// The solve's report (no image: `settings.render.enabled` is false in it).
    pub fn report(&self) -> &Report {
        &self.report
    }

    /// What is kept of an indexed input mesh, when the scene came from one.
    pub fn indexed_input(&self) -> Option<&IndexedInput> {
        self.input.as_ref()
    }

    /// The camera a run with `settings` renders from, as [`pipeline::run`] chooses it
    /// ([`stages::camera`]): `settings.render.camera`, else the scene's own, else a framing
    /// of the scene's bounds (512 x 512), with `settings.render.width` and `.height` replacing
    /// its size; checked.
    pub fn camera(&self, settings: &Settings) -> Result<Camera> {
        stages::camera(&self.scene, settings)
    }

    /// The solved scene prepared for rays as the pipeline prepares it for its image
    /// ([`stages::scene_view`]): per-pixel textures, and the node gather of
    /// `settings.render.sampling.node_gather_rays` when the display is the final gather;
    /// two-sidedness is the solve's whatever `settings` say. Build it once for many
    /// [`SceneView::probe`] queries or renders.
    pub fn view(&self, settings: &Settings) -> SceneView<'_> {
        stages::scene_view(
            &self.scene,
            &self.mesh,
            &self.solution,
            &self.with_solve_mesh(settings),
        )
    }

    /// `settings` with the solve's mesh settings (a render cannot change the patches).
    fn with_solve_mesh(&self, settings: &Settings) -> Settings {
        let mut s = settings.clone();
        s.mesh = self.settings.mesh;
        s
    }

    /// Renders `camera`'s view with the display, samples, seed and sampling of `settings`
    /// (validated first, as the camera): with the solve's settings and camera, the pixels
    /// [`pipeline::run`] renders, bit for bit.
    pub fn render(
        &self,
        camera: &Camera,
        settings: &Settings,
        progress: &(dyn Fn(Event) + Sync),
    ) -> Result<Image> {
        Ok(self.render_with_stats(camera, settings, progress)?.0)
    }

    /// As [`Solved::render`], also returning the irradiance cache's statistics when the
    /// image used one.
    pub fn render_with_stats(
        &self,
        camera: &Camera,
        settings: &Settings,
        progress: &(dyn Fn(Event) + Sync),
    ) -> Result<(Image, Option<CacheStats>)> {
        settings.validate()?;
        camera.validate("camera")?;
        let view = self.view(settings);
        stages::check_nodes(&view)?;
        stages::render_one(&view, camera, settings, "render", "the image", progress)
    }

    /// Renders as [`Solved::render`] and completes the report for the exporters
    /// ([`crate::export::solved::write_outputs`]): the exposure as the pipeline picks it
    /// (`settings.output.exposure_scale`, else automatic with `.exposure_ev`), the image's
    /// camera, display, settings (with the solve's mesh settings), render time and cache
    /// statistics.
    pub fn render_report(
        &self,
        camera: &Camera,
        settings: &Settings,
        progress: &(dyn Fn(Event) + Sync),
    ) -> Result<Rendered> {
        let t = Instant::now();
        let (image, cache) = self.render_with_stats(camera, settings, progress)?;
        let exposure_scale = stages::exposure_scale(&image, settings);
        let mut report = self.report.clone();
        report.settings = self.with_solve_mesh(settings);
        report.settings.render.enabled = true;
        report.display = settings.render.display;
        report.exposure_scale = exposure_scale;
        report.camera = camera.clone();
        report.timings_s.render = t.elapsed().as_secs_f64();
        report.irradiance_cache = cache;
        Ok(Rendered {
            image,
            camera: camera.clone(),
            exposure_scale,
            report,
        })
    }

    /// The smooth solution at surface point `p` with front normal `n` (as a probe of
    /// `settings.probes` reports it); None when no front-facing surface is within a small
    /// distance of `p` along `n`. Each call prepares the scene for rays: for many points use
    /// [`Solved::probe_many`].
    pub fn probe(&self, p: DVec3, n: DVec3) -> Option<ProbeValue> {
        self.probe_many(&[(p, n)]).pop().flatten()
    }

    /// [`Solved::probe`] for each (point, normal), preparing the scene once.
    pub fn probe_many(&self, queries: &[(DVec3, DVec3)]) -> Vec<Option<ProbeValue>> {
        use rayon::prelude::*;
        let view = SceneView::new(
            &self.mesh,
            &self.solution,
            self.settings.mesh.two_sided,
            stages::scale(&self.scene),
        );
        queries
            .par_iter()
            .map(|&(p, n)| probe_view(&view, p, n))
            .collect()
    }

    /// The irradiance at each (point, normal), measured by final gather as the report's
    /// probes are ([`crate::render::meter`]: direct light in closed form with shadow rays,
    /// indirect gathered from the solution, to `settings.measure.accuracy`, with the estimated
    /// error). Points may be anywhere (free-standing meters). Query k draws from the random
    /// stream of probe k, so the values equal the report's for the same list of probes.
    pub fn measure_many(&self, queries: &[(DVec3, DVec3)]) -> Vec<crate::render::meter::Measured> {
        use rayon::prelude::*;
        let view = self.meter_view();
        let m = crate::measure::meter(&self.settings);
        queries
            .par_iter()
            .enumerate()
            .map(|(k, &(p, n))| {
                let n = n.try_normalize().unwrap_or(DVec3::Z);
                crate::render::meter::measure(&view, p, n, &m, self.settings.seed, k)
            })
            .collect()
    }

    /// As [`Solved::measure_many`], for a dense set of points about `spacing` apart (a grid,
    /// texels): neighbours share their indirect light through the irradiance filter
    /// ([`crate::render::point_filter`], reach `settings.measure.grid_filter`, by default
    /// chosen from the accuracy), as the report's calculation grids do. Query k draws from
    /// random stream k.
    pub fn measure_set(
        &self,
        queries: &[(DVec3, DVec3)],
        spacing: f64,
    ) -> Vec<crate::render::meter::Measured> {
        let view = self.meter_view();
        let m = crate::measure::meter(&self.settings);
        let q: Vec<(DVec3, DVec3)> = queries
            .iter()
            .map(|&(p, n)| (p, n.try_normalize().unwrap_or(DVec3::Z)))
            .collect();
        crate::render::point_filter::measure_set(
            &view,
            &q,
            spacing,
            &m,
            self.settings.seed,
            &|k| k,
            &|_| {},
        )
    }

    /// The view the meter measures in: with the materials and luminaires, as the pipeline's
    /// view (the same albedo at gather hits, the same direct light).
    fn meter_view(&self) -> SceneView<'_> {
        SceneView::new(
            &self.mesh,
            &self.solution,
            self.settings.mesh.two_sided,
            stages::scale(&self.scene),
        )
        .with_materials(&self.scene.materials)
        .with_luminaires(stages::luminaires(&self.scene, &self.settings))
    }

    /// Bakes a lightmap of `input` (the glTF this scene was loaded from, read with
    /// [`crate::scene::gltf::load_bake_input`]) by final gather over the solution: see
    /// [`crate::bake`]. Texels draw from the solve's seed; the error floor is a tenth of the
    /// scene's mean irradiance.
    pub fn bake_lightmap(
        &self,
        input: &crate::scene::gltf::BakeInput,
        settings: &crate::bake::LightmapSettings,
        progress: crate::bake::BakeProgress,
    ) -> Result<(
        crate::bake::Layout,
        crate::bake::Lightmap,
        Vec<crate::scene::Warning>,
    )> {
        let view = self.meter_view();
        let floor = crate::bake::default_floor(&view);
        crate::bake::bake(input, &view, settings, self.settings.seed, floor, progress)
    }

    /// Irradiance at every vertex of `input`'s primitives (its own vertices, per instance), by
    /// final gather as the lightmap's texels ([`crate::bake::vertex_irradiance`]; accuracy
    /// and ray limit from `settings`).
    pub fn bake_vertices(
        &self,
        input: &crate::scene::gltf::BakeInput,
        settings: &crate::bake::LightmapSettings,
        advance: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<Vec<DVec3>>> {
        settings.validate()?;
        let view = self.meter_view();
        let floor = crate::bake::default_floor(&view);
        Ok(crate::bake::vertex_irradiance(
            &input.instances,
            &view,
            settings,
            self.settings.seed,
            floor,
            advance,
        ))
    }

    /// Irradiance E (W/m^2) at every vertex of the scene's polygons, in polygon order and
    /// each polygon's vertex order (the validated scene's: [`Solved::scene`]).
    ///
    /// Each value is the solution's node value at that corner: the area-weighted mean of the
    /// patches that share the node, T-junctions anchored (one value per vertex, as vertex
    /// lighting wants; the smooth display and the glTF shift each patch's interpolant of these
    /// so that the patch keeps its mean, `mesh::SmoothField`, which a shared vertex cannot). The node is found among the corners of the polygon's own
    /// front patches, so a vertex on the polygon's boundary, where a ray-cast probe could slip
    /// to a neighbouring face or miss, gets its own face's value. Only where no patch corner
    /// lies at the vertex (none is expected) is the vertex probed with the polygon's normal,
    /// and NaN given if that finds no surface either.
    ///
    /// Accuracy: a vertex inside a surface gets the mean over the patches around it (second
    /// order in the patch size); a vertex on a surface's boundary gets the mean of patches on
    /// one side of it, about the value a third of a patch inwards (first order: 9-13 % on the
    /// corners of a floor lit from 0.5 above at patches of 0.1, in this crate's tests). A
    /// smaller `patch_size` (or hierarchical tolerance) reduces it.
    pub fn vertex_irradiance(&self) -> Vec<DVec3> {
        let node_e = self.mesh.node_values(&self.solution.irradiance);
        self.corner_values(&node_e)
    }

    /// Irradiance per vertex of the indexed mesh the scene was solved from
    /// ([`Solved::solve_indexed`]); None for other scenes. A vertex shared by several
    /// triangles gets the mean of their corner values ([`Solved::vertex_irradiance`]); these
    /// agree where the triangles lie in one plane with one material, at a crease they are
    /// averaged (split the vertex to keep each face's value). A vertex that no kept triangle
    /// uses is NaN.
    pub fn indexed_vertex_irradiance(&self) -> Option<Vec<DVec3>> {
        let input = self.input.as_ref()?;
        let corners = self.vertex_irradiance();
        let mut offset = Vec::with_capacity(self.scene.polygons.len());
        let mut acc = 0usize;
        for p in &self.scene.polygons {
            offset.push(acc);
            acc += p.vertices.len();
        }
        let mut sum = vec![DVec3::ZERO; input.vertex_count];
        let mut count = vec![0u32; input.vertex_count];
        for (t, &poly) in input.triangles.iter().zip(&input.polygon) {
            let Some(&start) = offset.get(poly as usize) else {
                continue;
            };
            for k in 0..3 {
                sum[t[k] as usize] += corners[start + k];
                count[t[k] as usize] += 1;
            }
        }
        Some(
            sum.iter()
                .zip(&count)
                .map(|(s, &c)| {
                    if c > 0 {
                        *s / c as f64
                    } else {
                        DVec3::splat(f64::NAN)
                    }
                })
                .collect(),
        )
    }

    /// Writes the solved scene to `path` (through a temporary file and a rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::export::solved::write_solved(path, self)
    }

    /// Reads a solved scene written by [`Solved::save`]; a file that is not one, of another
    /// format version, truncated or inconsistent is an [`Error::Input`] naming `path`.
    pub fn load(path: &Path) -> Result<Solved> {
        let bytes = crate::scene::solved_file::read_solved_bytes(path)?;
        Solved::from_bytes(&bytes, &path.display().to_string())
    }

    /// The solved-scene file's bytes (see the module documentation for the format).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        use erased::Put;
        self.scene.put(&mut out, false);
        self.mesh.put(&mut out, false);
        self.solution.put(&mut out, false);
        self.settings.put(&mut out, true);
        self.report.put(&mut out, true);
        self.input.put(&mut out, false);
        out
    }

    /// Reads the bytes of [`Solved::to_bytes`]; `location` (a path) names the source in
    /// errors.
    pub fn from_bytes(bytes: &[u8], location: &str) -> Result<Solved> {
        let bad = |m: String| Error::input(location, m);
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(bad(
                "not a solved-scene file (it does not start with \"radiosity-solved\"); write one with Solved::save".into(),
            ));
        }
        let rest = &bytes[MAGIC.len()..];
        let version = rest
            .get(..4)
            .map(|v| u32::from_le_bytes([v[0], v[1], v[2], v[3]]))
            .ok_or_else(|| bad("truncated solved-scene file: no format version".into()))?;
        if version != FORMAT_VERSION {
            return Err(bad(format!(
                "solved-scene format version {version}, but this library reads version {FORMAT_VERSION}; solve the scene again"
            )));
        }
        let mut rd = &rest[4..];
        let total = rd.len();
        let s = Solved {
            scene: take(&mut rd, "the scene", total, location)?,
            mesh: take(&mut rd, "the mesh", total, location)?,
            solution: take(&mut rd, "the solution", total, location)?,
            settings: take(&mut rd, "the settings", total, location)?,
            report: take(&mut rd, "the report", total, location)?,
            input: take(&mut rd, "the indexed input", total, location)?,
        };
        if !rd.is_empty() {
            return Err(bad(format!(
                "{} unexpected bytes after the solved scene (a damaged file?)",
                rd.len()
            )));
        }
        s.check().map_err(bad)?;
        s.settings
            .validate()
            .map_err(|e| bad(format!("the stored settings are not valid: {e}")))?;
        Ok(s)
    }

    /// Every index of the mesh, solution and input in range, so that nothing read from a file
    /// can make a later step panic.
    fn check(&self) -> std::result::Result<(), String> {
        let sc = &self.scene;
        let m = &self.mesh;
        for (i, t) in sc
            .materials
            .iter()
            .filter_map(|m| m.texture.as_ref())
            .enumerate()
        {
            if t.width == 0
                || t.height == 0
                || t.texels.len() != t.width as usize * t.height as usize
            {
                return Err(format!("texture {i} has the wrong number of texels"));
            }
        }
        for (i, p) in sc.polygons.iter().enumerate() {
            if p.material >= sc.materials.len()
                || p.group >= sc.groups.len()
                || p.vertices.len() < 3
                || p.uvs.as_ref().is_some_and(|u| u.len() != p.vertices.len())
            {
                return Err(format!("polygon {i} is inconsistent"));
            }
        }
        let nodes = m.nodes.len() as u32;
        for (i, p) in m.patches.iter().enumerate() {
            if !(p.n == 3 || p.n == 4)
                || p.corners[..p.n as usize].iter().any(|&c| c >= nodes)
                || p.polygon as usize >= sc.polygons.len()
                || p.group as usize >= sc.groups.len()
                || p.material as usize >= sc.materials.len()
            {
                return Err(format!("patch {i} is inconsistent"));
            }
        }
        if m.anchors
            .iter()
            .any(|a| a.node >= nodes || a.a >= nodes || a.b >= nodes)
            || m.front_patches > m.patches.len()
        {
            return Err("the mesh's anchors are inconsistent".into());
        }
        if self.solution.radiosity.len() != m.patches.len()
            || self.solution.irradiance.len() != m.patches.len()
        {
            return Err("the solution does not match the mesh".into());
        }
        if let Some(input) = &self.input {
            if input.polygon.len() != input.triangles.len()
                || input
                    .polygon
                    .iter()
                    .any(|&p| p != u32::MAX && p as usize >= sc.polygons.len())
                || input
                    .triangles
                    .iter()
                    .flatten()
                    .any(|&v| v as usize >= input.vertex_count)
            {
                return Err("the indexed input is inconsistent".into());
            }
        }
        Ok(())
    }

    /// The value of `node_values` at every polygon corner (see
    /// [`Solved::vertex_irradiance`]).
    fn corner_values(&self, node_values: &[DVec3]) -> Vec<DVec3> {
        let polys = &self.scene.polygons;
        let patches = &self.mesh.patches;
        let front = self.mesh.front_patches.min(patches.len());
        // Front patches grouped by polygon (counting sort: patch order within a polygon).
        let mut start = vec![0usize; polys.len() + 1];
        for p in &patches[..front] {
            start[p.polygon as usize + 1] += 1;
        }
        for i in 0..polys.len() {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; front];
        for (k, p) in patches[..front].iter().enumerate() {
            order[fill[p.polygon as usize]] = k as u32;
            fill[p.polygon as usize] += 1;
        }
        // A polygon's corner is a corner of one of its patches, welded within 1e-6 of the
        // scene's size; far beyond that something else is going on, so probe instead.
        let tol = 1e-4 * stages::scale(&self.scene).max(1e-300);
        let mut fallback: Option<SceneView> = None;
        let mut out = Vec::new();
        for (i, poly) in polys.iter().enumerate() {
            let normal = crate::geom::polygon_area_vector(&poly.vertices).normalize_or_zero();
            for &v in &poly.vertices {
                let mut best = (f64::INFINITY, u32::MAX);
                for &k in &order[start[i]..start[i + 1]] {
                    let p = &patches[k as usize];
                    for &c in &p.corners[..p.n as usize] {
                        let d = (self.mesh.nodes[c as usize].position - v).length_squared();
                        if d < best.0 {
                            best = (d, c);
                        }
                    }
                }
                if best.1 != u32::MAX && best.0 <= tol * tol {
                    out.push(node_values[best.1 as usize]);
                    continue;
                }
                let view = fallback.get_or_insert_with(|| {
                    SceneView::new(
                        &self.mesh,
                        &self.solution,
                        self.settings.mesh.two_sided,
                        stages::scale(&self.scene),
                    )
                });
                out.push(
                    view.probe(v, normal)
                        .map_or(DVec3::splat(f64::NAN), |s| s.irradiance),
                );
            }
        }
        out
    }
}

/// A probe on a prepared view.
fn probe_view(view: &SceneView, p: DVec3, n: DVec3) -> Option<ProbeValue> {
    if !(p.is_finite() && n.is_finite()) {
        return None;
    }
    view.probe(p, n).map(|s| ProbeValue {
        irradiance: s.irradiance,
        radiosity: s.radiosity,
    })
}

/// One MessagePack value from the front of `rd`.
fn take<T: DeserializeOwned>(
    rd: &mut &[u8],
    what: &str,
    total: usize,
    location: &str,
) -> Result<T> {
    let at = total - rd.len();
    rmp_serde::from_read(&mut *rd).map_err(|e| {
        use rmp_serde::decode::Error as E;
        let truncated = matches!(&e, E::InvalidMarkerRead(io) | E::InvalidDataRead(io)
            if io.kind() == std::io::ErrorKind::UnexpectedEof);
        Error::input(
            location,
            if truncated {
                format!("truncated solved-scene file: it ends inside {what} (byte {at} of the payload); write it again with Solved::save")
            } else {
                format!("damaged solved-scene file: cannot read {what} (from byte {at} of the payload): {e}")
            },
        )
    })
}

/// MessagePack encoding, compact (structs as arrays) or named (structs as maps).
mod erased {
    use serde::Serialize;

    /// A value that can be appended to a buffer as MessagePack.
    pub(super) trait Put {
        /// Appends `self`; `named`: structs as maps with field names.
        fn put(&self, out: &mut Vec<u8>, named: bool);
    }

    impl<T: Serialize> Put for T {
        fn put(&self, out: &mut Vec<u8>, named: bool) {
            let r = if named {
                rmp_serde::encode::write_named(out, self)
            } else {
                rmp_serde::encode::write(out, self)
            };
            // Only a failing writer or an unencodable value can fail; a Vec never fails and
            // the library's types are plain data.
            r.expect("plain data encodes to MessagePack");
        }
    }
}
