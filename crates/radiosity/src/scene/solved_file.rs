//! The reader of solved-scene files (written by [`crate::export::solved::write_solved`]; the
//! format is documented in [`crate::solved`]): the one place a solved scene is read from disk,
//! so that only `scene` reads files. It hands back the bytes; `Solved::load` decodes and checks
//! them, so this loader does not depend on the front door above it.

use crate::error::{Error, Result};
use std::path::Path;

/// Reads the bytes of the solved-scene file at `path`; errors name the path.
pub fn read_solved_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}
