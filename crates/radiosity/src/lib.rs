//! # radiosity
//!
//! Global illumination for perfectly diffuse scenes: surfaces are split into patches, the form
//! factors F_ij between patches are computed (hemicube or ray casting), and the radiosity
//! system B_i = E_i + rho_i sum_j F_ij B_j is solved (Jacobi, Gauss-Seidel or progressive
//! shooting). The solution is view-independent: it is rendered to images, baked into glTF
//! vertex colours and summarized in a JSON report.
//!
//! ## The front door
//!
//! What an embedder needs is re-exported here: [`load`] a scene (or build a [`Scene`] by
//! hand), choose [`Settings`] (grouped by role; `Settings::default()` is what the CLI runs with
//! no flags), [`run`] the whole chain, and get an [`Outcome`]: the image, the patches and their
//! solution, and the [`Report`]. Every fallible call returns [`Error`], whose messages name the
//! file, line, object or settings field at fault.
//!
//! ```
//! use radiosity::Settings;
//! let (scene, _warnings) = radiosity::load(&["cornell-box"])?;
//! // Hierarchical radiosity and the final gather, as `radiosity render`; a small image.
//! let mut settings = Settings::default();
//! (settings.render.width, settings.render.height, settings.render.spp) = (Some(16), Some(16), 1);
//! let outcome = radiosity::run(scene, &settings, &|_event| {})?;
//! let image = outcome.image.as_ref().unwrap();
//! assert_eq!((image.width, image.height), (16, 16));
//! // Energy balance: what the lights emit is absorbed or leaves through the open front (the
//! // share that leaves is estimated by the ray-cast gathers: within about 0.15 % from seed
//! // to seed).
//! let e = &outcome.report.energy;
//! let out = e.absorbed_w[0] + e.escaped_w[0] + e.unshot_w[0];
//! assert!((out / e.emitted_w[0] - 1.0).abs() < 2e-3);
//! # Ok::<(), radiosity::Error>(())
//! ```
//!
//! ## The stages
//!
//! Stages are plain functions on plain data, each module one stage, public for research and
//! teaching use: [`scene`] (load, validate) -> [`mesh`] (patches) -> [`accel`] (BVH) ->
//! [`formfactor`] -> [`solve`] -> [`render`] (and [`measure`]: probes and grids) -> [`export`]; [`pipeline::stages`] holds them as
//! named steps and [`pipeline`] runs them in order. [`geom`] is the shared geometry below them
//! all.

// `!(x > 0.0)` is deliberate: it is also true for NaN. Index loops over parallel arrays read
// better than zipped iterators in the numeric kernels.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
#![warn(missing_docs)]

pub mod accel;
pub mod bake;
pub mod error;
pub mod export;
pub mod formfactor;
pub mod geom;
pub mod image;
pub mod measure;
pub mod mesh;
pub mod pipeline;
mod prefetch;
pub mod render;
pub(crate) mod sample;
pub mod scene;
pub mod settings;
pub mod solve;
pub mod solved;

pub use error::{Error, Result};
pub use export::report::Report;
pub use formfactor::Method;
pub use pipeline::{run, run_source, Event, Outcome};
pub use render::{gather::Sampling, tonemap::Curve, Display, Image};
pub use scene::{load, Camera, Material, Polygon, Scene, Source};
pub use settings::{
    GridRectangle, GridSpec, MeasureSettings, MeshSettings, OutputSettings, ProbeSpec,
    RenderSettings, Settings,
};
pub use solve::hierarchical::HierarchySettings;
pub use solve::{Iterative, Shooting, Solution, Solver};
pub use solved::{ProbeValue, Solved};
