//! Writers for a solved scene ([`crate::solved::Solved`]): the solved-scene file (its bytes
//! come from [`Solved::to_bytes`], which documents the format), and the run's usual outputs
//! (EXR, PNG, GLB, JSON report) for an image rendered from it, named as the CLI names them.

use super::write_atomic;
use crate::error::Result;
use crate::solved::{Rendered, Solved};
use std::path::{Path, PathBuf};

/// Writes `solved` to `path` through a temporary file and a rename.
pub fn write_solved(path: &Path, solved: &Solved) -> Result<()> {
    write_atomic(path, &solved.to_bytes())
}

/// Writes `dir/NAME.exr`, `NAME.png`, `NAME.glb` and `NAME.json` (NAME: the scene's name) for
/// `rendered` (from [`Solved::render_report`]), creating `dir`; returns the paths in that
/// order. The PNG and the glTF vertex colours use the rendered exposure and the tone curve of
/// its settings.
pub fn write_outputs(dir: &Path, solved: &Solved, rendered: &Rendered) -> Result<Vec<PathBuf>> {
    let mut set = super::OutputSet::begin(dir)?;
    set.stage_image(
        &solved.scene().name,
        &rendered.image,
        rendered.exposure_scale,
        rendered.report.settings.output.curve,
    )?;
    set.stage_solution(
        solved.mesh(),
        &solved.solution().radiosity,
        &rendered.report,
    )?;
    set.commit()
}
