//! Ground floor: the linear RGB float image that the renderer makes, the loaders read (EXR
//! references) and the exporters write. Plain data, no I/O; below `scene` and `render` so that
//! neither imports the other for it.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// A linear RGB float image, row-major, top row first; values are radiance W/(sr m^2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels.
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    /// Pixel at (x, y).
    pub fn at(&self, x: u32, y: u32) -> DVec3 {
        let p = self.pixels[(y * self.width + x) as usize];
        DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    }
}
