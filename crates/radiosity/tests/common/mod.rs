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

/// A quad of `material`, in the group of the same index (origin "m<material>").
pub fn quad(v: [DVec3; 4], material: usize) -> Polygon {
    Polygon {
        vertices: v.to_vec(),
        uvs: None,
        material,
        group: material,
        origin: format!("m{material}"),
    }
}

/// The faces of the box [lo, hi] facing out (or in), with or without the bottom one.
pub fn box_faces(lo: DVec3, hi: DVec3, inward: bool, bottom: bool) -> Vec<[DVec3; 4]> {
    let (x0, y0, z0, x1, y1, z1) = (lo.x, lo.y, lo.z, hi.x, hi.y, hi.z);
    let v = DVec3::new;
    let mut f = vec![
        [v(x0, y1, z0), v(x0, y1, z1), v(x1, y1, z1), v(x1, y1, z0)], // top, normal +y
        [v(x0, y0, z0), v(x0, y1, z0), v(x1, y1, z0), v(x1, y0, z0)], // -z
        [v(x0, y0, z1), v(x1, y0, z1), v(x1, y1, z1), v(x0, y1, z1)], // +z
        [v(x0, y0, z0), v(x0, y0, z1), v(x0, y1, z1), v(x0, y1, z0)], // -x
        [v(x1, y0, z0), v(x1, y1, z0), v(x1, y1, z1), v(x1, y0, z1)], // +x
    ];
    if bottom {
        f.push([v(x0, y0, z0), v(x1, y0, z0), v(x1, y0, z1), v(x0, y0, z1)]);
    }
    if inward {
        for q in &mut f {
            q.reverse();
        }
    }
    f
}

/// A closed grey room (4 x 3 x 4 m, reflectance 0.5, fronts inward; material and group 0),
/// the boxes `(lo, hi, bottom)` standing in it (outward, with or without their bottom face),
/// and a 1 m x 1 m panel just below the ceiling's centre, facing down, exitance 1000 W/m^2
/// (material and group 1).
pub fn grey_room(name: &str, boxes: &[(DVec3, DVec3, bool)]) -> Scene {
    let v = DVec3::new;
    let mut polygons: Vec<Polygon> = box_faces(DVec3::ZERO, v(4.0, 3.0, 4.0), true, true)
        .into_iter()
        .map(|q| quad(q, 0))
        .collect();
    for &(lo, hi, bottom) in boxes {
        polygons.extend(
            box_faces(lo, hi, false, bottom)
                .into_iter()
                .map(|q| quad(q, 0)),
        );
    }
    polygons.push(quad(
        [
            v(1.5, 2.999, 1.5),
            v(2.5, 2.999, 1.5),
            v(2.5, 2.999, 2.5),
            v(1.5, 2.999, 2.5),
        ],
        1,
    ));
    Scene {
        name: name.into(),
        polygons,
        materials: vec![
            Material::diffuse("grey", [0.5; 3]),
            Material {
                emission: DVec3::splat(1000.0 / std::f64::consts::PI),
                ..Material::diffuse("panel", [0.0; 3])
            },
        ],
        groups: vec!["grey".into(), "panel".into()],
        camera: None,
        luminaires: Vec::new(),
    }
}

/// The node interpolation of `nodes` (one value per mesh node) at point `x` of the surface
/// whose front normal is `normal`: the patch whose triangle holds x (searched among the
/// patches facing `normal` in x's plane) and the barycentric mix of its corners' values.
/// This is the field T-junction anchors keep continuous (the smooth display then shifts each
/// patch to keep its mean, `radiosity::mesh::SmoothField`).
#[allow(dead_code)]
pub fn node_interpolation_at(
    mesh: &radiosity::mesh::PatchMesh,
    nodes: &[glam::DVec3],
    x: glam::DVec3,
    normal: glam::DVec3,
) -> Option<(u32, glam::DVec3)> {
    let pos = |c: u32| mesh.nodes[c as usize].position;
    mesh.patches.iter().enumerate().find_map(|(i, p)| {
        if p.normal.dot(normal) < 0.999 || (p.centroid - x).dot(normal).abs() > 1e-6 {
            return None;
        }
        p.triangles().find_map(|t| {
            let (a, b, c) = (pos(t[0]), pos(t[1]), pos(t[2]));
            let area = (b - a).cross(c - a).dot(normal);
            let u = (c - b).cross(x - b).dot(normal) / area;
            let v = (a - c).cross(x - c).dot(normal) / area;
            let w = 1.0 - u - v;
            (u >= -1e-9 && v >= -1e-9 && w >= -1e-9).then(|| {
                (
                    i as u32,
                    nodes[t[0] as usize] * u + nodes[t[1] as usize] * v + nodes[t[2] as usize] * w,
                )
            })
        })
    })
}
