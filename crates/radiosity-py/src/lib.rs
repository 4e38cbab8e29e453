//! The `radiosity` Python module (PyO3; maturin builds it into a wheel, see pyproject.toml).
//!
//! **Role.** A thin layer over the library's front door [`radiosity::solved::Solved`]: load
//! a scene (files, built-ins, or NumPy vertex/index/material arrays), solve it with settings
//! given as keyword arguments, render images into NumPy arrays, probe points, get irradiance
//! per input vertex, save and load solved scenes, write the usual outputs.
//!
//! **Inputs and outputs.** Python values and NumPy arrays in; NumPy arrays (float32 images of
//! linear radiance, float64 irradiance in W/m^2), dicts (the report) and files out.
//!
//! **Invariants.** Every keyword goes through [`options`] (one mapping from keywords to
//! `Settings`, so that a restructured `Settings` is re-pointed in one place); an unknown one
//! is a `TypeError` naming it. Library errors become `radiosity.RadiosityError` (a
//! `ValueError`) with the library's message, library warnings Python warnings of class
//! `radiosity.RadiosityWarning`. The GIL is released while solving and rendering; progress
//! callbacks take it back for each call, and an exception raised by one is re-raised when the
//! work returns (the work itself is not interrupted). Nothing here panics on user input.

use glam::DVec3;
use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use radiosity::formfactor::Method;
use radiosity::pipeline::{Event, Source};
use radiosity::render::tonemap::Curve;
use radiosity::render::Display;
use radiosity::scene::arrays::IndexedMesh;
use radiosity::scene::{Camera, Material};
use radiosity::settings::Settings;
use radiosity::solve::hierarchical::HierarchySettings;
use radiosity::solve::{Iterative, Shooting, Solver};
use std::path::PathBuf;
use std::sync::Mutex;

create_exception!(
    radiosity,
    RadiosityError,
    PyValueError,
    "An error of the radiosity library: bad input, a bad setting, a budget exceeded, or a file that could not be read or written. The message is the library's."
);
create_exception!(
    radiosity,
    RadiosityWarning,
    pyo3::exceptions::PyUserWarning,
    "A warning of the radiosity library (dropped degenerate faces, no emitter, a solver that stopped above its tolerance, ...)."
);

/// The library's error as a Python exception; the settings fields its messages name (in
/// backticks, `settings::FIELDS`) become the keywords that set them.
fn lib_err(e: radiosity::Error) -> PyErr {
    RadiosityError::new_err(keyword_message(&e.to_string()))
}

/// Settings fields as library messages name them, and the keyword that sets each here.
const FIELD_KEYWORDS: &[(&str, &str)] = &[
    ("mesh.patches", "patches"),
    ("mesh.patch_size", "patch_size"),
    ("mesh.two_sided", "two_sided"),
    ("form_factors.points", "hemicube_points"),
    ("form_factors.resolution", "hemicube_resolution"),
    ("form_factors.samples", "raycast_samples"),
    ("solver.tolerance", "tolerance"),
    ("solver.solve_tolerance", "tolerance"),
    ("solver.min_area", "min_element_area"),
    ("solver.max_sweeps", "max_iterations"),
    ("solver", "solver"),
    ("render.display", "display"),
    ("render.spp", "spp"),
    ("render.sampling.light_samples", "light_samples"),
    ("render.sampling.gather_rays", "gather_rays"),
    ("render.sampling.cache_rays", "cache_rays"),
    ("render.sampling.cache_accuracy", "cache_accuracy"),
    ("render.width", "width"),
    ("render.height", "height"),
    ("output.exposure_ev", "exposure"),
    ("output.exposure_scale", "exposure_scale"),
    ("memory_budget_bytes", "memory_budget"),
    ("measure.accuracy", "probe_accuracy"),
    ("measure.photometric", "photometric"),
];

/// `message` with each backticked settings field replaced by its keyword (fields without
/// one, such as `solver.passes`, stay as they are).
fn keyword_message(message: &str) -> String {
    let mut out = message.to_string();
    for (field, keyword) in FIELD_KEYWORDS {
        out = out.replace(&format!("`{field}`"), &format!("`{keyword}`"));
    }
    out
}

/// Issues each message as a `RadiosityWarning`.
fn warn_all(py: Python<'_>, warnings: &[String]) -> PyResult<()> {
    if warnings.is_empty() {
        return Ok(());
    }
    let warn = py.import("warnings")?.getattr("warn")?;
    let category = py.get_type::<RadiosityWarning>();
    for w in warnings {
        warn.call1((w.as_str(), &category, 2))?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Keyword arguments -> Settings: the one mapping.

/// Where a keyword may be given.
#[derive(Clone, Copy, PartialEq)]
enum Scope {
    /// `solve()`: every setting.
    Solve,
    /// `render()` and `write()`: what an image of an existing solution may change.
    Render,
}

/// Keywords of the solve (mesh, form factors, solver): not accepted by `render()`.
const SOLVE_KEYS: &[&str] = &[
    "solver",
    "tolerance",
    "patches",
    "patch_size",
    "form_factors",
    "hemicube_resolution",
    "hemicube_points",
    "raycast_samples",
    "max_iterations",
    "min_element_area",
    "ambient",
    "two_sided",
    "memory_budget",
    "probe_accuracy",
    "photometric",
];

/// Keywords of an image (also accepted by `solve()`, as the defaults of later renders).
const RENDER_KEYS: &[&str] = &[
    "seed",
    "display",
    "spp",
    "width",
    "height",
    "camera",
    "light_samples",
    "gather_rays",
    "node_gather_rays",
    "secondary_samples",
    "cache_rays",
    "cache_accuracy",
    "exposure",
    "exposure_scale",
    "filmic",
    "threads",
];

/// Settings and the worker-thread count chosen by keywords.
struct Options {
    settings: Settings,
    threads: Option<usize>,
}

/// Applies `kwargs` to `base`: the one place where keyword arguments become `Settings`
/// (with the CLI's meaning of each: `tolerance` is the solver's, for the hierarchical solver
/// its oracle's and, at most 1e-4, its sweeps'). `func` names the Python function in
/// messages; `scope` limits the keywords.
fn options(
    base: &Settings,
    kwargs: Option<&Bound<'_, PyDict>>,
    scope: Scope,
    func: &str,
) -> PyResult<Options> {
    let mut s = base.clone();
    let mut threads = None;
    let Some(kwargs) = kwargs else {
        return Ok(Options {
            settings: s,
            threads,
        });
    };
    // Check every name first, so that a typo is named even next to a bad value.
    for (k, _) in kwargs.iter() {
        let key: String = k.extract()?;
        let known = RENDER_KEYS.contains(&key.as_str()) || SOLVE_KEYS.contains(&key.as_str());
        if !known {
            return Err(PyTypeError::new_err(format!(
                "{func}() got an unexpected keyword argument '{key}' (settings: {})",
                match scope {
                    Scope::Solve => [SOLVE_KEYS, RENDER_KEYS].concat().join(", "),
                    Scope::Render => RENDER_KEYS.join(", "),
                }
            )));
        }
        if scope == Scope::Render && SOLVE_KEYS.contains(&key.as_str()) {
            return Err(PyTypeError::new_err(format!(
                "{func}() got the solve setting '{key}': it changes the solution, so give it to radiosity.solve()"
            )));
        }
    }
    let mut method_kind: Option<String> = None;
    let (mut hemi_res, mut hemi_points, mut ray_samples) = match s.form_factors {
        Method::Hemicube { resolution, points } => (resolution, points, 2),
        Method::Raycast { samples } => (256, 1, samples),
    };
    // The solver's own settings, from the base solver where not given.
    let (mut tolerance, mut max_iterations, mut min_area, mut ambient) = match &s.solver {
        Solver::Jacobi(i) | Solver::GaussSeidel(i) => (i.tolerance, i.max_sweeps, 0.0, true),
        Solver::Shooting(sh) => (sh.tolerance, sh.max_shots, 0.0, sh.ambient),
        Solver::Hierarchical(h) => (h.tolerance, 0, h.min_area, true),
    };
    let mut solver_name: Option<String> = None;
    let mut camera: Option<Bound<'_, PyAny>> = None;
    for (k, v) in kwargs.iter() {
        let key: String = k.extract()?;
        let nullable = [
            "patches",
            "patch_size",
            "width",
            "height",
            "camera",
            "exposure_scale",
            "threads",
        ];
        if v.is_none() && !nullable.contains(&key.as_str()) {
            continue;
        }
        let key = key.as_str();
        let r = &mut s.render;
        match key {
            "solver" => solver_name = Some(get(&v, key, func)?),
            "tolerance" => tolerance = get(&v, key, func)?,
            "patches" => s.mesh.patches = get(&v, key, func)?,
            "patch_size" => s.mesh.patch_size = get(&v, key, func)?,
            "two_sided" => s.mesh.two_sided = get(&v, key, func)?,
            "form_factors" => method_kind = Some(get(&v, key, func)?),
            "hemicube_resolution" => hemi_res = get(&v, key, func)?,
            "hemicube_points" => hemi_points = get(&v, key, func)?,
            "raycast_samples" => ray_samples = get(&v, key, func)?,
            "max_iterations" => max_iterations = get(&v, key, func)?,
            "min_element_area" => min_area = get(&v, key, func)?,
            "ambient" => ambient = get(&v, key, func)?,
            "memory_budget" => s.memory_budget_bytes = memory_budget(&v, func)?,
            "probe_accuracy" => s.measure.accuracy = get(&v, key, func)?,
            "photometric" => s.measure.photometric = get(&v, key, func)?,
            "seed" => s.seed = get(&v, key, func)?,
            "display" => {
                let d: String = get(&v, key, func)?;
                r.display = match d.as_str() {
                    "gather" => Display::Gather,
                    "smooth" => Display::Smooth,
                    "flat" => Display::Flat,
                    "pathtrace" => Display::Pathtrace,
                    other => {
                        return Err(RadiosityError::new_err(format!(
                            "display '{other}' is not one of gather, smooth, flat, pathtrace"
                        )))
                    }
                };
            }
            "spp" => r.spp = get(&v, key, func)?,
            "width" => r.width = get(&v, key, func)?,
            "height" => r.height = get(&v, key, func)?,
            "camera" if v.is_none() => r.camera = None,
            "camera" => camera = Some(v.clone()),
            "light_samples" => r.sampling.light_samples = get(&v, key, func)?,
            "gather_rays" => r.sampling.gather_rays = get(&v, key, func)?,
            "node_gather_rays" => r.sampling.node_gather_rays = get(&v, key, func)?,
            "secondary_samples" => r.sampling.secondary_samples = get(&v, key, func)?,
            "cache_rays" => r.sampling.cache_rays = get(&v, key, func)?,
            "cache_accuracy" => r.sampling.cache_accuracy = get(&v, key, func)?,
            "exposure" => s.output.exposure_ev = get(&v, key, func)?,
            "exposure_scale" => s.output.exposure_scale = get(&v, key, func)?,
            "filmic" => {
                let f: bool = get(&v, key, func)?;
                s.output.curve = if f { Curve::Filmic } else { Curve::Linear };
            }
            "threads" => threads = get(&v, key, func)?,
            _ => unreachable!("every known keyword is matched"),
        }
    }
    // A camera given here brings its own size, unless width or height come with it; a size
    // it leaves out is the one in force (512 without one).
    if let Some(c) = camera {
        let r = &mut s.render;
        r.camera = camera_from(&c, func, r.width.unwrap_or(512), r.height.unwrap_or(512))?;
        if !kwargs.contains("width")? {
            r.width = None;
        }
        if !kwargs.contains("height")? {
            r.height = None;
        }
    }
    let method_kind = method_kind.unwrap_or_else(|| match s.form_factors {
        Method::Hemicube { .. } => "hemicube".into(),
        Method::Raycast { .. } => "raycast".into(),
    });
    s.form_factors = match method_kind.as_str() {
        "hemicube" => Method::Hemicube {
            resolution: hemi_res,
            points: hemi_points,
        },
        "raycast" => Method::Raycast {
            samples: ray_samples,
        },
        other => {
            return Err(RadiosityError::new_err(format!(
                "form_factors '{other}' is not one of raycast, hemicube"
            )))
        }
    };
    if scope == Scope::Solve {
        let name = solver_name.unwrap_or_else(|| s.solver.name().to_string());
        let iterative = Iterative {
            tolerance,
            max_sweeps: max_iterations,
        };
        s.solver = match name.as_str() {
            "auto" | "hierarchical" => {
                let d = HierarchySettings::default();
                Solver::Hierarchical(HierarchySettings {
                    tolerance,
                    solve_tolerance: tolerance.min(d.solve_tolerance),
                    min_area,
                    max_sweeps: if max_iterations > 0 {
                        max_iterations
                    } else {
                        d.max_sweeps
                    },
                    ..d
                })
            }
            "gauss-seidel" | "gauss_seidel" => Solver::GaussSeidel(iterative),
            "jacobi" => Solver::Jacobi(iterative),
            "shooting" => Solver::Shooting(Shooting {
                tolerance,
                max_shots: max_iterations,
                ambient,
            }),
            other => {
                let known = "auto, hierarchical, gauss-seidel, jacobi, shooting";
                return Err(RadiosityError::new_err(format!(
                    "solver '{other}' is not one of {known}"
                )));
            }
        };
    }
    if threads == Some(0) {
        return Err(RadiosityError::new_err("threads must be at least 1"));
    }
    s.validate().map_err(lib_err)?;
    Ok(Options {
        settings: s,
        threads,
    })
}

/// One keyword's value as `T`, or a TypeError naming the keyword and what it needs.
fn get<'py, T: for<'a> FromPyObject<'a, 'py>>(
    v: &Bound<'py, PyAny>,
    key: &str,
    func: &str,
) -> PyResult<T> {
    v.extract::<T>().map_err(|_| {
        let ty = v
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        let want = std::any::type_name::<T>()
            .replace("core::option::Option<", "None or ")
            .replace("alloc::string::String", "str")
            .replace('>', "");
        let want = match want.as_str() {
            w if w.ends_with("f64") => w.replace("f64", "a number"),
            w if w.ends_with("bool") => w.replace("bool", "True or False"),
            w if w.ends_with("usize") || w.ends_with("u32") || w.ends_with("u64") => w
                .replace("usize", "a non-negative integer")
                .replace("u32", "a non-negative integer")
                .replace("u64", "a non-negative integer"),
            w => w.to_string(),
        };
        PyTypeError::new_err(format!("{func}(): '{key}' must be {want}, not {ty}"))
    })
}

/// `memory_budget`: bytes as an int, or a size like "4G", "512M".
fn memory_budget(v: &Bound<'_, PyAny>, func: &str) -> PyResult<u64> {
    if let Ok(n) = v.extract::<u64>() {
        return if n > 0 {
            Ok(n)
        } else {
            Err(RadiosityError::new_err("memory_budget must be positive"))
        };
    }
    let s: String = get(v, "memory_budget", func)?;
    radiosity::settings::parse_size(&s).ok_or_else(|| {
        RadiosityError::new_err(format!(
            "memory_budget '{s}' is not a positive size like 4G or 512M (or a number of bytes)"
        ))
    })
}

/// `camera`: None, or a dict in the camera JSON's form (`eye`, `look_at`, `up`, `fov_y_deg`,
/// and optionally `width`, `height`: `width` and `height` when left out), checked by the
/// library.
fn camera_from(
    v: &Bound<'_, PyAny>,
    func: &str,
    width: u32,
    height: u32,
) -> PyResult<Option<Camera>> {
    if v.is_none() {
        return Ok(None);
    }
    let d = v.cast::<PyDict>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{func}(): 'camera' must be a dict like {{'eye': [x, y, z], 'look_at': [x, y, z], 'up': [0, 1, 0], 'fov_y_deg': 40}}"
        ))
    })?;
    let d = d.copy()?;
    for (k, size) in [("width", width), ("height", height)] {
        if !d.contains(k)? {
            d.set_item(k, size)?;
        }
    }
    let py = v.py();
    let text: String = py.import("json")?.call_method1("dumps", (d,))?.extract()?;
    Camera::from_json(&text, "camera")
        .map(Some)
        .map_err(lib_err)
}

/// Runs `f` in a pool of `threads` workers (None: rayon's global pool, all cores).
fn in_pool<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    match threads {
        None => Ok(f()),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|pool| pool.install(f))
            .map_err(|e| RadiosityError::new_err(format!("cannot start {n} threads: {e}"))),
    }
}

// ---------------------------------------------------------------------------------------
// Progress.

/// Turns library events into `callback(stage, done, total)` calls (taking the GIL for each)
/// and collects warnings; the first exception a callback raises is kept for later.
struct Progress {
    callback: Option<Py<PyAny>>,
    state: Mutex<ProgressState>,
}

#[derive(Default)]
struct ProgressState {
    stage: &'static str,
    total: u64,
    warnings: Vec<String>,
    error: Option<PyErr>,
}

impl Progress {
    fn new(callback: Option<Py<PyAny>>) -> Self {
        Progress {
            callback,
            state: Mutex::new(ProgressState::default()),
        }
    }

    fn event(&self, e: Event) {
        let Ok(mut st) = self.state.lock() else {
            return;
        };
        let call = match e {
            Event::Stage { name, total } => {
                st.stage = name;
                st.total = total;
                Some((name, 0, total))
            }
            Event::Advance(d) => Some((st.stage, d, st.total)),
            Event::Residual(it, _) => Some((st.stage, it as u64, 0)),
            Event::Warning(w) => {
                st.warnings.push(w);
                None
            }
            Event::Status(_) => None,
        };
        if let (Some(args), Some(cb), None) = (call, &self.callback, &st.error) {
            // The lock is held through the call: calls arrive one at a time, in order.
            if let Err(err) = Python::attach(|py| cb.call1(py, args).map(drop)) {
                st.error = Some(err);
            }
        }
    }

    /// Warnings to Python, then the callback's exception if it raised one.
    fn finish(self, py: Python<'_>) -> PyResult<()> {
        let st = self.state.into_inner().unwrap_or_default();
        warn_all(py, &st.warnings)?;
        match st.error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Scene.

/// A scene to solve: loaded files or built-ins, or indexed arrays.
#[pyclass(module = "radiosity", name = "Scene", frozen)]
struct PyScene {
    scene: radiosity::scene::Scene,
    /// Set for scenes from `from_arrays`, whose results go back per input vertex.
    indexed: Option<IndexedMesh>,
}

#[pymethods]
impl PyScene {
    /// Builds a scene from an indexed triangle mesh; see the stubs for the arguments.
    #[staticmethod]
    #[pyo3(signature = (vertices, triangles, reflectance, material_ids=None, emission=None, *, name="mesh"))]
    fn from_arrays(
        py: Python<'_>,
        vertices: &Bound<'_, PyAny>,
        triangles: &Bound<'_, PyAny>,
        reflectance: &Bound<'_, PyAny>,
        material_ids: Option<&Bound<'_, PyAny>>,
        emission: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<PyScene> {
        let v = rows::<f64>(vertices, 3, "vertices")?;
        let t = rows::<i64>(triangles, 3, "triangles")?;
        let materials = materials_from(reflectance, emission)?;
        let ids: Vec<i64> = match material_ids {
            None => vec![0; t.len() / 3],
            Some(m) => flat::<i64>(m, "material_ids")?,
        };
        let index = |x: i64, what: &str, k: usize| {
            u32::try_from(x).map_err(|_| {
                RadiosityError::new_err(format!("{name}: triangle {k}: {what} {x} is out of range"))
            })
        };
        let mut tris = Vec::with_capacity(t.len() / 3);
        for (k, c) in t.chunks_exact(3).enumerate() {
            tris.push([
                index(c[0], "vertex index", k)?,
                index(c[1], "vertex index", k)?,
                index(c[2], "vertex index", k)?,
            ]);
        }
        let material_ids = ids
            .iter()
            .enumerate()
            .map(|(k, &m)| index(m, "material id", k))
            .collect::<PyResult<Vec<u32>>>()?;
        let mesh = IndexedMesh {
            name: name.to_string(),
            vertices: v
                .chunks_exact(3)
                .map(|c| DVec3::new(c[0], c[1], c[2]))
                .collect(),
            triangles: tris,
            materials,
            material_ids,
        };
        let scene = mesh.to_scene().map_err(lib_err)?;
        // Values are checked now, so that bad input fails here with the library's message.
        let (_, warnings) = scene.clone().validate().map_err(lib_err)?;
        warn_all(py, &warnings.into_iter().map(|w| w.0).collect::<Vec<_>>())?;
        Ok(PyScene {
            scene,
            indexed: Some(mesh),
        })
    }

    /// The scene's name (names the output files).
    #[getter]
    fn name(&self) -> String {
        self.scene.name.clone()
    }

    /// Number of input polygons.
    #[getter]
    fn polygon_count(&self) -> usize {
        self.scene.polygons.len()
    }

    /// Material names.
    #[getter]
    fn materials(&self) -> Vec<String> {
        self.scene
            .materials
            .iter()
            .map(|m| m.name.clone())
            .collect()
    }

    fn __repr__(&self) -> String {
        format!(
            "<radiosity.Scene '{}': {} polygons, {} materials>",
            self.scene.name,
            self.scene.polygons.len(),
            self.scene.materials.len()
        )
    }
}

/// `(n, width)` numbers as a flat row-major Vec (lists and other dtypes are converted by
/// NumPy); any other shape is a `RadiosityError` naming the argument and the shape.
fn rows<'py, T: numpy::Element + Copy + 'py + for<'a> FromPyObject<'a, 'py>>(
    v: &Bound<'py, PyAny>,
    width: usize,
    what: &str,
) -> PyResult<Vec<T>> {
    let a = array_of::<T>(v, what)?;
    let shape = a.as_array().shape().to_vec();
    let table = shape.len() == 2 && shape[1] == width;
    let empty = shape == [0];
    if !(table || empty) {
        return Err(RadiosityError::new_err(format!(
            "{what} must be an (N, {width}) array, got shape {shape:?}"
        )));
    }
    Ok(a.as_array().iter().copied().collect())
}

/// Numbers of any shape as a flat row-major Vec.
fn flat<'py, T: numpy::Element + Copy + 'py + for<'a> FromPyObject<'a, 'py>>(
    v: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<Vec<T>> {
    Ok(array_of::<T>(v, what)?.as_array().iter().copied().collect())
}

fn array_of<'py, T: numpy::Element + 'py + for<'a> FromPyObject<'a, 'py>>(
    v: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<PyArrayLikeDyn<'py, T, AllowTypeChange>> {
    v.extract::<PyArrayLikeDyn<'py, T, AllowTypeChange>>()
        .map_err(|e| {
            RadiosityError::new_err(format!(
                "{what} must be an array of {}: {e}",
                std::any::type_name::<T>()
                    .replace("f64", "numbers")
                    .replace("i64", "integers")
            ))
        })
}

/// Materials from a (K, 3) reflectance array (with an optional (K, 3) emission array), or
/// from a list of dicts `{"name", "reflectance", "emission"}`.
fn materials_from(
    reflectance: &Bound<'_, PyAny>,
    emission: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<Material>> {
    if let Ok(list) = reflectance.cast::<PyList>() {
        if list.iter().all(|m| m.cast::<PyDict>().is_ok()) && !list.is_empty() {
            if emission.is_some() {
                return Err(RadiosityError::new_err(
                    "give emission inside each material dict, not as an array next to them",
                ));
            }
            return list
                .iter()
                .enumerate()
                .map(|(k, m)| material_dict(&m, k))
                .collect();
        }
    }
    let rho = rows::<f64>(reflectance, 3, "reflectance")?;
    let ke = match emission {
        Some(e) if !e.is_none() => rows::<f64>(e, 3, "emission")?,
        _ => vec![0.0; rho.len()],
    };
    if ke.len() != rho.len() {
        return Err(RadiosityError::new_err(format!(
            "emission has {} rows but reflectance has {}: give one per material",
            ke.len() / 3,
            rho.len() / 3
        )));
    }
    Ok(rho
        .chunks_exact(3)
        .zip(ke.chunks_exact(3))
        .enumerate()
        .map(|(k, (r, e))| Material {
            name: format!("material {k}"),
            rho: DVec3::new(r[0], r[1], r[2]),
            emission: DVec3::new(e[0], e[1], e[2]),
            texture: None,
        })
        .collect())
}

fn material_dict(m: &Bound<'_, PyAny>, k: usize) -> PyResult<Material> {
    let d = m.cast::<PyDict>()?;
    for (key, _) in d.iter() {
        let key: String = key.extract()?;
        if !["name", "reflectance", "emission"].contains(&key.as_str()) {
            return Err(PyTypeError::new_err(format!(
                "material {k}: unexpected key '{key}' (keys: name, reflectance, emission)"
            )));
        }
    }
    let name = match d.get_item("name")? {
        Some(n) => n.extract::<String>()?,
        None => format!("material {k}"),
    };
    let rgb = |key: &str| -> PyResult<DVec3> {
        match d.get_item(key)? {
            None => Ok(DVec3::ZERO),
            Some(v) => {
                let f = flat::<f64>(&v, &format!("material '{name}': {key}"))?;
                match f.as_slice() {
                    [r, g, b] => Ok(DVec3::new(*r, *g, *b)),
                    [x] => Ok(DVec3::splat(*x)),
                    _ => Err(RadiosityError::new_err(format!(
                        "material '{name}': {key} must be three numbers (linear RGB) or one"
                    ))),
                }
            }
        }
    };
    if d.get_item("reflectance")?.is_none() {
        return Err(RadiosityError::new_err(format!(
            "material '{name}' needs a reflectance"
        )));
    }
    Ok(Material {
        name: name.clone(),
        rho: rgb("reflectance")?,
        emission: rgb("emission")?,
        texture: None,
    })
}

/// Loads and merges scene files (.obj, Mitsuba .xml) or built-in scenes.
#[pyfunction]
#[pyo3(signature = (*sources))]
fn load(py: Python<'_>, sources: Vec<PathBuf>) -> PyResult<PyScene> {
    if sources.is_empty() {
        return Err(RadiosityError::new_err(format!(
            "load() needs a scene: a file (.obj, .xml) or a built-in name ({})",
            radiosity::scene::builtin::NAMES.join(", ")
        )));
    }
    let names: Vec<String> = sources
        .iter()
        .map(|p| p.to_string_lossy().to_string())
        .collect();
    let source = Source::parse_all(&names);
    let (scene, warnings) = py.detach(|| source.load()).map_err(lib_err)?;
    warn_all(py, &warnings.into_iter().map(|w| w.0).collect::<Vec<_>>())?;
    Ok(PyScene {
        scene,
        indexed: None,
    })
}

// ---------------------------------------------------------------------------------------
// Solved.

/// A solved scene.
#[pyclass(module = "radiosity", name = "Solved", frozen)]
struct PySolved {
    solved: radiosity::solved::Solved,
}

/// Solves a scene; settings as keywords (see the stubs).
#[pyfunction]
#[pyo3(signature = (scene, *, solver="hierarchical", tolerance=1e-4, patches=None, seed=1, progress=None, **more))]
#[allow(clippy::too_many_arguments)]
fn solve(
    py: Python<'_>,
    scene: &PyScene,
    solver: &str,
    tolerance: f64,
    patches: Option<usize>,
    seed: u64,
    progress: Option<Py<PyAny>>,
    more: Option<&Bound<'_, PyDict>>,
) -> PyResult<PySolved> {
    let kwargs = PyDict::new(py);
    kwargs.set_item("solver", solver)?;
    kwargs.set_item("tolerance", tolerance)?;
    kwargs.set_item("patches", patches)?;
    kwargs.set_item("seed", seed)?;
    if let Some(m) = more {
        kwargs.update(m.as_mapping())?;
    }
    let o = options(&Settings::default(), Some(&kwargs), Scope::Solve, "solve")?;
    let p = Progress::new(progress);
    let result = py.detach(|| {
        in_pool(o.threads, || match &scene.indexed {
            Some(mesh) => {
                radiosity::solved::Solved::solve_indexed(mesh, &o.settings, &|e| p.event(e))
            }
            None => {
                radiosity::solved::Solved::solve(scene.scene.clone(), &o.settings, &|e| p.event(e))
            }
        })
    });
    p.finish(py)?;
    let solved = result?.map_err(lib_err)?;
    Ok(PySolved { solved })
}

impl PySolved {
    /// The settings and camera of an image: the solve's, with `kwargs` on top.
    fn image_options(
        &self,
        kwargs: Option<&Bound<'_, PyDict>>,
        func: &str,
    ) -> PyResult<(Options, Camera)> {
        let o = options(self.solved.settings(), kwargs, Scope::Render, func)?;
        let camera = self.solved.camera(&o.settings).map_err(lib_err)?;
        Ok((o, camera))
    }

    /// Points and normals as (K, 3) rows, with the leading shape of the points.
    fn queries(
        points: &Bound<'_, PyAny>,
        normals: &Bound<'_, PyAny>,
    ) -> PyResult<(Vec<Query>, Vec<usize>)> {
        let pa = array_of::<f64>(points, "points")?;
        let shape = pa.as_array().shape().to_vec();
        if shape.last() != Some(&3) {
            return Err(RadiosityError::new_err(format!(
                "points must be an array of shape (..., 3), got {shape:?}"
            )));
        }
        let p: Vec<f64> = pa.as_array().iter().copied().collect();
        let na = array_of::<f64>(normals, "normals")?;
        let n: Vec<f64> = if na.as_array().shape() == [3] {
            // One normal for every point.
            na.as_array()
                .iter()
                .copied()
                .cycle()
                .take(p.len())
                .collect()
        } else if na.as_array().shape() == shape.as_slice() {
            na.as_array().iter().copied().collect()
        } else {
            return Err(RadiosityError::new_err(format!(
                "normals must have the points' shape {shape:?} (or be one normal of shape (3,)), got {:?}",
                na.as_array().shape()
            )));
        };
        let q = p
            .chunks_exact(3)
            .zip(n.chunks_exact(3))
            .map(|(p, n)| (DVec3::new(p[0], p[1], p[2]), DVec3::new(n[0], n[1], n[2])))
            .collect();
        Ok((q, shape))
    }
}

/// A probe query: a point and its front normal.
type Query = (DVec3, DVec3);

/// Rows of 3 values as a float64 array of `shape`.
fn array_f64<'py>(
    py: Python<'py>,
    values: &[DVec3],
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = values.iter().flat_map(|v| v.to_array()).collect();
    Ok(PyArray1::from_vec(py, flat)
        .reshape(shape.to_vec())?
        .into_any())
}

#[pymethods]
impl PySolved {
    /// Renders an image: float32 (height, width, 3) of linear radiance.
    #[pyo3(signature = (*, progress=None, **more))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        progress: Option<Py<PyAny>>,
        more: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (o, camera) = self.image_options(more, "render")?;
        let p = Progress::new(progress);
        let image = py.detach(|| {
            in_pool(o.threads, || {
                self.solved.render(&camera, &o.settings, &|e| p.event(e))
            })
        });
        p.finish(py)?;
        let image = image?.map_err(lib_err)?;
        let flat: Vec<f32> = image.pixels.iter().flatten().copied().collect();
        Ok(PyArray1::from_vec(py, flat)
            .reshape([image.height as usize, image.width as usize, 3])?
            .into_any())
    }

    /// The camera `render()` uses with these keywords (a dict in the camera JSON's form).
    #[pyo3(signature = (**more))]
    fn camera<'py>(
        &self,
        py: Python<'py>,
        more: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (_, camera) = self.image_options(more, "camera")?;
        to_python(py, &camera)
    }

    /// Irradiance (or radiosity) at points with front normals; NaN where no surface is.
    #[pyo3(signature = (points, normals, *, quantity="irradiance"))]
    fn probe<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        normals: &Bound<'py, PyAny>,
        quantity: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let radiosity = match quantity {
            "irradiance" => false,
            "radiosity" => true,
            other => {
                return Err(RadiosityError::new_err(format!(
                    "quantity '{other}' is not one of irradiance, radiosity"
                )))
            }
        };
        let (q, shape) = Self::queries(points, normals)?;
        let values = py.detach(|| self.solved.probe_many(&q));
        let out: Vec<DVec3> = values
            .iter()
            .map(|v| match v {
                Some(v) if radiosity => v.radiosity,
                Some(v) => v.irradiance,
                None => DVec3::splat(f64::NAN),
            })
            .collect();
        array_f64(py, &out, &shape)
    }

    /// Irradiance measured by final gather at points (anywhere) and its estimated error.
    fn measure<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        normals: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let (q, shape) = Self::queries(points, normals)?;
        let values = py.detach(|| self.solved.measure_many(&q));
        let e: Vec<DVec3> = values.iter().map(|v| v.irradiance).collect();
        let err: Vec<DVec3> = values.iter().map(|v| v.error).collect();
        Ok((array_f64(py, &e, &shape)?, array_f64(py, &err, &shape)?))
    }

    /// Irradiance per input vertex (see the stubs).
    fn vertex_irradiance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = py.detach(|| {
            self.solved
                .indexed_vertex_irradiance()
                .unwrap_or_else(|| self.solved.vertex_irradiance())
        });
        array_f64(py, &v, &[v.len(), 3])
    }

    /// Irradiance at every polygon corner of the validated scene, in polygon order.
    fn corner_irradiance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = py.detach(|| self.solved.vertex_irradiance());
        array_f64(py, &v, &[v.len(), 3])
    }

    /// The solve's report as a dict (the JSON report's structure).
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.solved.report())
    }

    /// The settings of the solve as a dict (the report's `settings`).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.solved.settings())
    }

    /// Number of patches (leaf elements) of the solution.
    #[getter]
    fn patch_count(&self) -> usize {
        self.solved.mesh().patches.len()
    }

    /// Writes the solved scene to `path`.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.solved.save(&path)).map_err(lib_err)
    }

    /// Reads a solved scene written by `save`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<PySolved> {
        let solved = py
            .detach(|| radiosity::solved::Solved::load(&path))
            .map_err(lib_err)?;
        Ok(PySolved { solved })
    }

    /// Renders and writes NAME.exr, .png, .glb, .json into `out_dir`; returns their paths.
    #[pyo3(signature = (out_dir, *, progress=None, **more))]
    fn write(
        &self,
        py: Python<'_>,
        out_dir: PathBuf,
        progress: Option<Py<PyAny>>,
        more: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Vec<String>> {
        let (o, camera) = self.image_options(more, "write")?;
        let p = Progress::new(progress);
        let result = py.detach(|| {
            in_pool(o.threads, || {
                let r = self
                    .solved
                    .render_report(&camera, &o.settings, &|e| p.event(e))?;
                radiosity::export::solved::write_outputs(&out_dir, &self.solved, &r)
            })
        });
        p.finish(py)?;
        let files = result?.map_err(lib_err)?;
        Ok(files
            .iter()
            .map(|f| f.to_string_lossy().to_string())
            .collect())
    }

    fn __repr__(&self) -> String {
        let r = self.solved.report();
        format!(
            "<radiosity.Solved '{}': {} patches, solver {}, residual {:.2e}>",
            r.scene,
            r.patches,
            r.settings.solver.name(),
            r.solver.residual
        )
    }
}

/// A serde value as Python data, through JSON (exact for floats: shortest round-trip digits
/// on the Rust side, correctly rounded parsing in Python).
fn to_python<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v)
        .map_err(|e| RadiosityError::new_err(format!("cannot convert to Python: {e}")))?;
    py.import("json")?
        .call_method1("loads", (PyString::new(py, &text),))
}

/// The module.
#[pymodule(name = "radiosity")]
fn radiosity_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("RadiosityError", py.get_type::<RadiosityError>())?;
    m.add("RadiosityWarning", py.get_type::<RadiosityWarning>())?;
    m.add_class::<PyScene>()?;
    m.add_class::<PySolved>()?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add("BUILTIN_SCENES", radiosity::scene::builtin::NAMES.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
