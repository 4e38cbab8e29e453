//! Placeholder for the IES LM-63 reader (replaced by the real module).
#![allow(missing_docs)]
use crate::error::{Error, Result};

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Photometry {
    pub path: String,
}

impl Photometry {
    pub fn read(path: &std::path::Path) -> Result<Photometry> {
        Err(Error::input(path.display().to_string(), "not yet"))
    }
    pub fn candela(&self, _theta: f64, _phi: f64) -> f64 {
        0.0
    }
    pub fn flux(&self) -> f64 {
        0.0
    }
}
