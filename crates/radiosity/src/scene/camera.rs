//! Pinhole camera: the JSON form users write (`{"eye", "look_at", "up", "fov_y_deg", "width",
//! "height"}`) and the automatic framing used when a scene has no camera.

use crate::error::{Error, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// A pinhole camera, as read from and written to camera JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Eye position.
    pub eye: [f64; 3],
    /// Point the camera looks at.
    pub look_at: [f64; 3],
    /// Up direction (need not be orthogonal to the view direction).
    pub up: [f64; 3],
    /// Vertical field of view in degrees.
    pub fov_y_deg: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// Parses camera JSON; `location` names the file in errors.
    pub fn from_json(text: &str, location: &str) -> Result<Camera> {
        let cam: Camera = serde_json::from_str(text).map_err(|e| {
            Error::input(
                format!("{location}:{}", e.line()),
                format!(
                    "{e}; expected {{\"eye\":[x,y,z], \"look_at\":[x,y,z], \"up\":[x,y,z], \"fov_y_deg\":f, \"width\":w, \"height\":h}}"
                ),
            )
        })?;
        cam.validate(location)?;
        Ok(cam)
    }

    /// Checks that the camera can form an image.
    pub fn validate(&self, location: &str) -> Result<()> {
        let all = self
            .eye
            .iter()
            .chain(&self.look_at)
            .chain(&self.up)
            .chain(std::iter::once(&self.fov_y_deg));
        if all.clone().any(|v| !v.is_finite()) {
            return Err(Error::input(
                location,
                "camera values must be finite numbers",
            ));
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(Error::input(
                location,
                format!("fov_y_deg is {}; it must be in (0, 180)", self.fov_y_deg),
            ));
        }
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(Error::input(
                location,
                "width and height must be between 1 and 16384 pixels",
            ));
        }
        let dir = DVec3::from(self.look_at) - DVec3::from(self.eye);
        if !dir.length().is_finite() {
            return Err(Error::input(
                location,
                "the view direction overflows (eye and look_at are too far apart); move them closer",
            ));
        }
        if dir.length() == 0.0 {
            return Err(Error::input(location, "eye and look_at are the same point"));
        }
        // Relative to both lengths, so that a camera in a scene of any scale passes; `!(>)`
        // also refuses a zero `up` (and lengths that overflow).
        let up = DVec3::from(self.up);
        if !(dir.cross(up).length() > 1e-9 * dir.length() * up.length()) {
            return Err(Error::input(
                location,
                "up is parallel to the view direction",
            ));
        }
        Ok(())
    }

    /// A camera that frames the bounds `lo..hi`: looks at the centre along -z from far enough
    /// away that the bounding sphere fits the vertical field of view.
    pub fn framing(lo: DVec3, hi: DVec3, width: u32, height: u32) -> Camera {
        let c = 0.5 * (lo + hi);
        // A scene that is a single point still gets a camera; any other keeps its own size
        // (an absolute floor would leave a scene smaller than it as a dot).
        let r = 0.5 * (hi - lo).length();
        let r = if r > 0.0 { r } else { 1.0 };
        let fov_y_deg: f64 = 40.0;
        let dist = r / (0.5 * fov_y_deg.to_radians()).sin();
        let eye = c + DVec3::new(0.0, 0.0, dist) + DVec3::new(0.0, 0.15 * r, 0.0);
        Camera {
            eye: eye.to_array(),
            look_at: c.to_array(),
            up: [0.0, 1.0, 0.0],
            fov_y_deg,
            width,
            height,
        }
    }

    /// Orthonormal camera frame (right, up, forward).
    pub fn frame(&self) -> (DVec3, DVec3, DVec3) {
        let forward = (DVec3::from(self.look_at) - DVec3::from(self.eye)).normalize();
        let right = forward.cross(DVec3::from(self.up)).normalize();
        let up = right.cross(forward);
        (right, up, forward)
    }

    /// World-space direction through film position (`sx`, `sy`) in pixels (y down).
    pub fn ray_direction(&self, sx: f64, sy: f64) -> DVec3 {
        let (right, up, forward) = self.frame();
        let t = (0.5 * self.fov_y_deg.to_radians()).tan();
        let aspect = self.width as f64 / self.height as f64;
        let x = (2.0 * sx / self.width as f64 - 1.0) * t * aspect;
        let y = (1.0 - 2.0 * sy / self.height as f64) * t;
        (forward + x * right + y * up).normalize()
    }
}
