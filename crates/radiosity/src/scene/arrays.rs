//! Scenes from an engine's indexed triangle arrays: vertex positions, triangles as vertex
//! index triples, materials and a material per triangle. [`IndexedMesh::to_scene`] checks the
//! indices and lengths and makes one [`Polygon`] per triangle (in triangle order) and one
//! group per material; the values themselves are checked later by [`Scene::validate`], like a
//! loaded file's. The triangle index list is kept by the solved scene so that results can be
//! handed back per input vertex ([`crate::solved::Solved::vertex_irradiance`]).

use super::{Material, Polygon, Scene};
use crate::error::{Error, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// An indexed triangle mesh as a game engine or DCC tool holds it.
#[derive(Clone, Debug, Default)]
pub struct IndexedMesh {
    /// Scene name (names the output files).
    pub name: String,
    /// Vertex positions in scene units.
    pub vertices: Vec<DVec3>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from the front.
    pub triangles: Vec<[u32; 3]>,
    /// Materials (reflectance in [0, 1), emission in W/(sr m^2)).
    pub materials: Vec<Material>,
    /// Material index per triangle.
    pub material_ids: Vec<u32>,
}

/// What a solved scene keeps of an [`IndexedMesh`] to map per-polygon results back to its
/// vertices: the triangles, and which polygon of the validated scene each became (validation
/// drops degenerate triangles).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IndexedInput {
    /// Number of input vertices.
    pub vertex_count: usize,
    /// The input triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle, the index of its polygon in the validated scene, or `u32::MAX` when the
    /// triangle was dropped as degenerate.
    pub polygon: Vec<u32>,
}

impl IndexedMesh {
    /// The scene of one polygon per triangle. Errors name the triangle: a vertex index or
    /// material id out of range, or `material_ids` of another length than `triangles`.
    pub fn to_scene(&self) -> Result<Scene> {
        let name = if self.name.is_empty() {
            "mesh".to_string()
        } else {
            self.name.clone()
        };
        if self.material_ids.len() != self.triangles.len() {
            return Err(Error::input(
                &name,
                format!(
                    "{} triangles but {} material ids; give one material id per triangle",
                    self.triangles.len(),
                    self.material_ids.len()
                ),
            ));
        }
        if self.materials.is_empty() && !self.triangles.is_empty() {
            return Err(Error::input(&name, "no materials given"));
        }
        let mut polygons = Vec::with_capacity(self.triangles.len());
        for (m, (t, &mat)) in self.triangles.iter().zip(&self.material_ids).enumerate() {
            if let Some(&bad) = t.iter().find(|&&i| i as usize >= self.vertices.len()) {
                return Err(Error::input(
                    format!("{name}: triangle {m}"),
                    format!(
                        "vertex index {bad} is out of range (there are {} vertices)",
                        self.vertices.len()
                    ),
                ));
            }
            if mat as usize >= self.materials.len() {
                return Err(Error::input(
                    format!("{name}: triangle {m}"),
                    format!(
                        "material id {mat} is out of range (there are {} materials)",
                        self.materials.len()
                    ),
                ));
            }
            polygons.push(Polygon {
                vertices: t.iter().map(|&i| self.vertices[i as usize]).collect(),
                uvs: None,
                material: mat as usize,
                group: mat as usize,
                origin: format!("{name}: triangle {m}"),
            });
        }
        Ok(Scene {
            luminaires: Vec::new(),
            name,
            polygons,
            groups: self.materials.iter().map(|m| m.name.clone()).collect(),
            materials: self.materials.clone(),
            camera: None,
        })
    }

    /// Which polygon of `validated` (this mesh's scene after [`Scene::validate`]) each
    /// triangle became. Validation keeps the polygons in order and drops only degenerate ones,
    /// which never equal a kept one, so matching positions in order is exact.
    pub fn input_for(&self, validated: &Scene) -> IndexedInput {
        let mut polygon = Vec::with_capacity(self.triangles.len());
        let mut next = 0usize;
        for t in &self.triangles {
            let same = validated.polygons.get(next).is_some_and(|p| {
                p.vertices.len() == 3
                    && (0..3).all(|k| p.vertices[k] == self.vertices[t[k] as usize])
            });
            if same {
                polygon.push(next as u32);
                next += 1;
            } else {
                polygon.push(u32::MAX);
            }
        }
        IndexedInput {
            vertex_count: self.vertices.len(),
            triangles: self.triangles.clone(),
            polygon,
        }
    }
}
