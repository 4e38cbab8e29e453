//! Helpers shared by the integration tests: scenes built from polygons, and surface-to-surface
//! form factors summed from patch rows.
#![allow(dead_code)]

use glam::DVec3;
use radiosity::accel::Bvh;
use radiosity::formfactor::{Context, Method};
use radiosity::mesh::{self, PatchMesh, Subdivision};
use radiosity::scene::{Material, Polygon, Scene};

/// Howell B-3: differential element below the corner of a parallel a x b rectangle at height c:
/// F = 1/(2 pi) [A/sqrt(1+A^2) atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))],
/// A = a/c, B = b/c.
pub fn element_to_rectangle(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * std::f64::consts::PI)
}

/// C-11: directly opposed parallel rectangles a x b at distance c.
pub fn parallel_rectangles(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (x2, y2) = (x * x, y * y);
    2.0 / (std::f64::consts::PI * x * y)
        * (((1.0 + x2) * (1.0 + y2) / (1.0 + x2 + y2)).sqrt().ln()
            + x * (1.0 + y2).sqrt() * (x / (1.0 + y2).sqrt()).atan()
            + y * (1.0 + x2).sqrt() * (y / (1.0 + x2).sqrt()).atan()
            - x * x.atan()
            - y * y.atan())
}

/// One polygon with its material and group (origin "g<group>").
pub fn polygon(vertices: Vec<DVec3>, material: usize, group: usize) -> Polygon {
    Polygon {
        vertices,
        uvs: None,
        material,
        group,
        origin: format!("g{group}"),
    }
}

/// A scene whose polygons are in groups 0, 1, ... in the order given; one material each.
pub fn scene_of(polys: Vec<Vec<DVec3>>, rho: f64, emission: f64) -> Scene {
    let groups = (0..polys.len()).collect();
    scene_grouped(polys, groups, rho, emission)
}

/// A scene with an explicit group per polygon.
pub fn scene_grouped(
    polys: Vec<Vec<DVec3>>,
    group_of: Vec<usize>,
    rho: f64,
    emission: f64,
) -> Scene {
    let n = group_of.iter().max().map_or(0, |g| g + 1);
    Scene {
        luminaires: Vec::new(),
        name: "test".into(),
        polygons: polys
            .into_iter()
            .enumerate()
            .map(|(k, vertices)| Polygon {
                vertices,
                uvs: None,
                material: 0,
                group: group_of[k],
                origin: format!("polygon {k}"),
            })
            .collect(),
        materials: vec![Material {
            name: "m".into(),
            rho: DVec3::splat(rho),
            emission: DVec3::splat(emission),
            texture: None,
        }],
        groups: (0..n).map(|g| format!("g{g}")).collect(),
        camera: None,
    }
}

/// Rectangle with corner `o` and edges `u`, `v`; front normal u x v.
pub fn rect(o: DVec3, u: DVec3, v: DVec3) -> Vec<DVec3> {
    vec![o, o + u, o + u + v, o + v]
}

/// A regular n-gon of the same area as the disk of radius `r`, centre `c`, in the plane
/// spanned by x and y (front normal x cross y), as n triangles around the centre.
pub fn disk(c: DVec3, x: DVec3, y: DVec3, r: f64, n: usize) -> Vec<Vec<DVec3>> {
    let a = 2.0 * std::f64::consts::PI / n as f64;
    let r_eq = r * (2.0 * std::f64::consts::PI / (n as f64 * a.sin())).sqrt();
    let at = |k: usize| c + (x * (k as f64 * a).cos() + y * (k as f64 * a).sin()) * r_eq;
    (0..n).map(|k| vec![c, at(k), at(k + 1)]).collect()
}

pub struct Prepared {
    pub scene: Scene,
    pub mesh: PatchMesh,
    pub bvh: Bvh,
    pub scale: f64,
}

pub fn prepare(scene: Scene, target: Subdivision) -> Prepared {
    let (scene, _) = scene.validate().unwrap();
    let mesh = mesh::discretize(&scene, target).unwrap();
    let bvh = Bvh::build(&mesh::triangulate(&scene));
    let (lo, hi) = scene.bounds();
    Prepared {
        scale: (hi - lo).length(),
        scene,
        mesh,
        bvh,
    }
}

impl Prepared {
    pub fn ctx(&self) -> Context<'_> {
        Context {
            mesh: &self.mesh,
            occluders: &self.bvh,
            scale: self.scale,
            seed: 1,
            two_sided: false,
        }
    }

    /// Surface form factor F(group a -> group b) = (1/A_a) sum_{i in a} A_i sum_{j in b} F_ij.
    pub fn surface_ff(&self, method: Method, a: u32, b: u32) -> f64 {
        let ctx = self.ctx();
        let n = self.mesh.patches.len();
        let mut row = vec![0f32; n];
        let mut scratch = method.scratch();
        let (mut sum, mut area) = (0.0, 0.0);
        for (i, p) in self.mesh.patches.iter().enumerate() {
            if p.group != a {
                continue;
            }
            method.row(&ctx, i, &mut row, &mut scratch);
            let to_b: f64 = row
                .iter()
                .zip(&self.mesh.patches)
                .filter(|(_, q)| q.group == b)
                .map(|(f, _)| *f as f64)
                .sum();
            sum += p.area * to_b;
            area += p.area;
        }
        sum / area
    }
}
