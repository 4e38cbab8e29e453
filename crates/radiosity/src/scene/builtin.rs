//! Built-in scenes. `cornell-box` is the published Cornell box (Cornell University Program of
//! Computer Graphics, "Cornell Box Data", measured geometry, converted from mm to metres), with
//! the light flush in the ceiling and the ceiling cut around it (eight rectangles), and the
//! classic camera (eye (278, 273, -800) mm looking along +z, 35 mm lens on 25 mm film).
//!
//! Reflectances are linear sRGB, computed from the measured spectra by
//! `scripts/cornell_spectra_to_rgb.py` (CIE 1931 2-degree observer, equal-energy illuminant,
//! white-balanced so that a perfect reflector is (1,1,1)). The light's relative spectrum goes
//! through the same conversion, scaled to a luminance of 12 W/(sr m^2) (the published spectrum
//! has no absolute scale). The light's own reflectance (0.78) is the usual value of the
//! measured-box renderings; Cornell did not publish it.

use super::{Camera, Material, Polygon, Scene};
use crate::error::{Error, Result};
use glam::DVec3;

/// Names of the built-in scenes.
pub const NAMES: &[&str] = &[
    "cornell-box",
    "cornell-quads",
    "cornell-quads-split",
    "boxes-540",
    "terrain-1080",
    "hall-1m",
    "hall-3m",
    "hall-10m",
];

/// Most triangles a `hall-N` built-in may ask for (about 4 GB of polygons).
pub const HALL_MAX_TRIANGLES: usize = 50_000_000;

/// Linear sRGB reflectance of the measured white paint.
pub const WHITE: [f64; 3] = [0.7380, 0.7362, 0.7372];
/// Linear sRGB reflectance of the measured green paint.
pub const GREEN: [f64; 3] = [0.0873, 0.3986, 0.0842];
/// Linear sRGB reflectance of the measured red paint.
pub const RED: [f64; 3] = [0.4749, 0.0451, 0.0491];
/// Emitted radiance of the light, W/(sr m^2).
pub const LIGHT_KE: [f64; 3] = [20.0996, 10.5311, 2.6882];

/// Whether `s` names a built-in scene: one of [`NAMES`], or `hall-N` with N triangles (`1m`,
/// `250k`, `5000`; see [`super::procedural::hall`]) where no file of that name exists.
pub fn is_name(s: &str) -> bool {
    NAMES.contains(&s)
        || s.strip_prefix("hall-")
            .and_then(super::procedural::parse_size_name)
            .is_some()
            && !std::path::Path::new(s).exists()
}

/// Returns the built-in scene `name`.
pub fn builtin(name: &str) -> Result<Scene> {
    match name {
        "cornell-box" => Ok(cornell_box()),
        "cornell-quads" => Ok(split_quads(cornell_quads(), 1, "cornell-quads")),
        "cornell-quads-split" => Ok(split_quads(cornell_quads(), 31, "cornell-quads-split")),
        "boxes-540" => Ok(super::procedural::boxes_room(540, 7)),
        "terrain-1080" => Ok(super::procedural::terrain(1080, 708, 11)),
        _ if name.starts_with("hall-") => {
            let n = super::procedural::parse_size_name(&name[5..]).ok_or_else(|| {
                Error::input(
                    name,
                    "a hall is named by its triangles, as hall-1m, hall-250k or hall-5000",
                )
            })?;
            if n > HALL_MAX_TRIANGLES {
                return Err(Error::input(
                    name,
                    format!("at most {HALL_MAX_TRIANGLES} triangles (hall-50m)"),
                ));
            }
            // Named as asked (the output files are named after the scene).
            Ok(Scene {
                name: name.to_string(),
                ..super::procedural::hall(n, 5)
            })
        }
        _ => Err(Error::input(
            name,
            format!(
                "no such built-in scene; built-in scenes are: {}",
                NAMES.join(", ")
            ),
        )),
    }
}

fn mm(p: [f64; 3]) -> DVec3 {
    DVec3::from(p) * 1e-3
}

/// The Cornell box in metres.
pub fn cornell_box() -> Scene {
    let materials = vec![
        Material::diffuse("white", WHITE),
        Material::diffuse("green", GREEN),
        Material::diffuse("red", RED),
        Material {
            name: "light".into(),
            rho: DVec3::splat(0.78),
            emission: DVec3::from(LIGHT_KE),
            texture: None,
        },
    ];
    let (white, green, red, light) = (0, 1, 2, 3);
    let groups: Vec<String> = [
        "floor",
        "ceiling",
        "light",
        "back_wall",
        "right_wall",
        "left_wall",
        "short_block",
        "tall_block",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut polygons = Vec::new();
    let box_centre = mm([278.0, 274.4, 279.6]);
    // Walls face the inside of the box; block faces face away from their block.
    let mut add = |quad: [[f64; 3]; 4],
                   material: usize,
                   group: usize,
                   toward: Option<DVec3>,
                   away: Option<DVec3>| {
        let mut v: Vec<DVec3> = quad.iter().map(|p| mm(*p)).collect();
        let n = crate::geom::polygon_area_vector(&v);
        let c = v.iter().copied().sum::<DVec3>() / 4.0;
        let flip = match (toward, away) {
            (Some(t), _) => n.dot(t - c) < 0.0,
            (_, Some(a)) => n.dot(c - a) < 0.0,
            _ => false,
        };
        if flip {
            v.reverse();
        }
        polygons.push(Polygon {
            vertices: v,
            uvs: None,
            material,
            group,
            origin: format!("cornell-box {}", groups_name(group)),
        });
    };
    let inside = Some(box_centre);
    add(
        [
            [552.8, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 559.2],
            [549.6, 0.0, 559.2],
        ],
        white,
        0,
        inside,
        None,
    );
    // Ceiling, cut around the light (x 213..343, z 227..332) as a 3x3 grid without its centre.
    let xs = [0.0, 213.0, 343.0, 556.0];
    let zs = [0.0, 227.0, 332.0, 559.2];
    for i in 0..3 {
        for k in 0..3 {
            let q = [
                [xs[i], 548.8, zs[k]],
                [xs[i + 1], 548.8, zs[k]],
                [xs[i + 1], 548.8, zs[k + 1]],
                [xs[i], 548.8, zs[k + 1]],
            ];
            if i == 1 && k == 1 {
                add(q, light, 2, inside, None);
            } else {
                add(q, white, 1, inside, None);
            }
        }
    }
    add(
        [
            [549.6, 0.0, 559.2],
            [0.0, 0.0, 559.2],
            [0.0, 548.8, 559.2],
            [556.0, 548.8, 559.2],
        ],
        white,
        3,
        inside,
        None,
    );
    add(
        [
            [0.0, 0.0, 559.2],
            [0.0, 0.0, 0.0],
            [0.0, 548.8, 0.0],
            [0.0, 548.8, 559.2],
        ],
        green,
        4,
        inside,
        None,
    );
    add(
        [
            [552.8, 0.0, 0.0],
            [549.6, 0.0, 559.2],
            [556.0, 548.8, 559.2],
            [556.0, 548.8, 0.0],
        ],
        red,
        5,
        inside,
        None,
    );
    let short = [
        [
            [130.0, 165.0, 65.0],
            [82.0, 165.0, 225.0],
            [240.0, 165.0, 272.0],
            [290.0, 165.0, 114.0],
        ],
        [
            [290.0, 0.0, 114.0],
            [290.0, 165.0, 114.0],
            [240.0, 165.0, 272.0],
            [240.0, 0.0, 272.0],
        ],
        [
            [130.0, 0.0, 65.0],
            [130.0, 165.0, 65.0],
            [290.0, 165.0, 114.0],
            [290.0, 0.0, 114.0],
        ],
        [
            [82.0, 0.0, 225.0],
            [82.0, 165.0, 225.0],
            [130.0, 165.0, 65.0],
            [130.0, 0.0, 65.0],
        ],
        [
            [240.0, 0.0, 272.0],
            [240.0, 165.0, 272.0],
            [82.0, 165.0, 225.0],
            [82.0, 0.0, 225.0],
        ],
    ];
    let short_c = mm([186.0, 82.5, 168.5]);
    for q in short {
        add(q, white, 6, None, Some(short_c));
    }
    let tall = [
        [
            [423.0, 330.0, 247.0],
            [265.0, 330.0, 296.0],
            [314.0, 330.0, 456.0],
            [472.0, 330.0, 406.0],
        ],
        [
            [423.0, 0.0, 247.0],
            [423.0, 330.0, 247.0],
            [472.0, 330.0, 406.0],
            [472.0, 0.0, 406.0],
        ],
        [
            [472.0, 0.0, 406.0],
            [472.0, 330.0, 406.0],
            [314.0, 330.0, 456.0],
            [314.0, 0.0, 456.0],
        ],
        [
            [314.0, 0.0, 456.0],
            [314.0, 330.0, 456.0],
            [265.0, 330.0, 296.0],
            [265.0, 0.0, 296.0],
        ],
        [
            [265.0, 0.0, 296.0],
            [265.0, 330.0, 296.0],
            [423.0, 330.0, 247.0],
            [423.0, 0.0, 247.0],
        ],
    ];
    let tall_c = mm([368.5, 165.0, 351.5]);
    for q in tall {
        add(q, white, 7, None, Some(tall_c));
    }
    Scene {
        luminaires: Vec::new(),
        name: "cornell-box".into(),
        polygons,
        materials,
        groups,
        camera: Some(cornell_camera(512, 512)),
    }
}

/// The 16 published quads as they are (light coplanar with the uncut ceiling): the ray-casting
/// benchmark's "Cornell-like room".
pub fn cornell_quads() -> Scene {
    let mut s = cornell_box();
    // Merge the eight ceiling pieces and the light back into the published ceiling + light.
    let ceiling: Vec<DVec3> = [
        [556.0, 548.8, 0.0],
        [556.0, 548.8, 559.2],
        [0.0, 548.8, 559.2],
        [0.0, 548.8, 0.0],
    ]
    .iter()
    .map(|p| mm(*p))
    .collect();
    s.polygons.retain(|p| p.group != 1);
    s.polygons.insert(
        1,
        Polygon {
            vertices: ceiling,
            uvs: None,
            material: 0,
            group: 1,
            origin: "cornell-quads ceiling".into(),
        },
    );
    s.name = "cornell-quads".into();
    s
}

/// Splits every quad of `scene` into `k x k` quads (bilinearly), keeping groups and materials.
pub fn split_quads(mut scene: Scene, k: usize, name: &str) -> Scene {
    if k > 1 {
        let mut out = Vec::new();
        for p in &scene.polygons {
            let v = &p.vertices;
            if v.len() != 4 {
                out.push(p.clone());
                continue;
            }
            for q in crate::geom::split_quad(v, k) {
                out.push(Polygon {
                    vertices: q.to_vec(),
                    uvs: None,
                    ..p.clone()
                });
            }
        }
        scene.polygons = out;
    }
    scene.name = name.into();
    scene
}

fn groups_name(g: usize) -> &'static str {
    [
        "floor",
        "ceiling",
        "light",
        "back_wall",
        "right_wall",
        "left_wall",
        "short_block",
        "tall_block",
    ][g]
}

/// The classic Cornell camera: 35 mm lens on 25 mm film gives fov_y = 2 atan(12.5/35).
pub fn cornell_camera(width: u32, height: u32) -> Camera {
    Camera {
        eye: [0.278, 0.273, -0.8],
        look_at: [0.278, 0.273, 0.0],
        up: [0.0, 1.0, 0.0],
        fov_y_deg: 39.3077,
        width,
        height,
    }
}

#[cfg(test)]
mod hall_name_tests {
    use super::*;

    #[test]
    fn hall_names_are_built_ins_with_clear_errors() {
        assert!(is_name("hall-5000") && is_name("hall-1m") && !is_name("hall-x"));
        assert_eq!(builtin("hall-5000").unwrap().name, "hall-5000");
        let e = builtin("hall-60m").unwrap_err().to_string();
        assert!(e.contains("hall-60m") && e.contains("at most"), "{e}");
        let e = builtin("hall-big").unwrap_err().to_string();
        assert!(e.contains("hall-1m"), "{e}");
    }
}
