//! The reader of solved-scene files (written by [`crate::export::solved::write_solved`]; the
//! format is documented in [`crate::solved`]): the one place a solved scene is read from disk,
//! so that only `scene` reads files.

use crate::error::{Error, Result};
use crate::solved::Solved;
use std::path::Path;

/// Reads and checks the solved scene at `path`; errors name the path.
pub fn read_solved(path: &Path) -> Result<Solved> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Solved::from_bytes(&bytes, &path.display().to_string())
}
