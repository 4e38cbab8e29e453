//! # radiosity
//!
//! Global illumination for perfectly diffuse scenes: surfaces are split into patches, the form
//! factors F_ij between patches are computed (hemicube or ray casting), and the radiosity
//! system B_i = E_i + rho_i sum_j F_ij B_j is solved (Jacobi, Gauss-Seidel or progressive
//! shooting). The solution is view-independent: it is rendered to images, baked into glTF
//! vertex colours and summarized in a JSON report.
//!
//! Stages are plain functions on plain data:
//! [`scene`] (load, validate) -> [`mesh`] (patches) -> [`accel`] (BVH) -> [`formfactor`] ->
//! [`solve`] -> [`render`] -> [`export`]. [`pipeline`] runs them in order.
//!
//! ```
//! use radiosity::{pipeline, settings::Settings, scene::builtin, solve::Solver};
//! let scene = builtin::cornell_box();
//! let mut settings = Settings { solver: Solver::GAUSS_SEIDEL, ..Settings::default() };
//! settings.mesh.patches = Some(60);
//! (settings.render.width, settings.render.height) = (Some(16), Some(16));
//! let result = pipeline::run(scene, &settings, &|_| {}).unwrap();
//! assert!(result.solution.radiosity.iter().all(|b| b.min_element() >= 0.0));
//! ```

// `!(x > 0.0)` is deliberate: it is also true for NaN. Index loops over parallel arrays read
// better than zipped iterators in the numeric kernels.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod accel;
pub mod error;
pub mod export;
pub mod formfactor;
pub mod geom;
pub mod mesh;
pub mod pipeline;
pub mod render;
pub mod sample;
pub mod scene;
pub mod settings;
pub mod solve;
pub mod solved;

pub use error::{Error, Result};
pub use solved::{ProbeValue, Solved};
