//! Writes a scene as Wavefront OBJ + MTL + camera JSON, so that other renderers (for example
//! `scripts/mitsuba_reference.py`) can render exactly the same scene: one `o` per group, one
//! `usemtl` per material, polygons as they are (counter-clockwise from the front), `Kd` and `Ke`,
//! texture coordinates and `map_Kd` (the texture file's path) where the scene has them.
//! Material names are made unique (a suffix `_N`), since MTL files key materials by name.

use super::write_atomic;
use crate::error::Result;
use crate::scene::{Camera, Scene};
use std::fmt::Write;
use std::path::Path;

/// Writes `dir/NAME.obj`, `dir/NAME.mtl`, (when there is a camera) `dir/NAME.camera.json` and
/// (when there are luminaires) `dir/NAME.luminaires.json`: [`scene_files`], each file
/// written atomically.
pub fn write_scene(
    dir: &Path,
    scene: &Scene,
    camera: Option<&Camera>,
) -> Result<Vec<std::path::PathBuf>> {
    let mut written = Vec::new();
    for (file, bytes) in scene_files(scene, camera) {
        let path = dir.join(file);
        write_atomic(&path, &bytes)?;
        written.push(path);
    }
    Ok(written)
}

/// The files [`write_scene`] writes, as (file name, bytes), built in memory so that a caller
/// can publish them together with other outputs (all or none).
pub fn scene_files(scene: &Scene, camera: Option<&Camera>) -> Vec<(String, Vec<u8>)> {
    let name = &scene.name;
    let mut mtl = String::from("# written by radiosity: Kd = diffuse reflectance (linear RGB), Ke = emitted radiance W/(sr m^2)\n");
    let mut names: Vec<String> = Vec::new();
    for (i, m) in scene.materials.iter().enumerate() {
        let base: String = m.name.split_whitespace().collect::<Vec<_>>().join("_");
        let name = if names.contains(&base) || base.is_empty() {
            format!("{base}_{i}")
        } else {
            base
        };
        let _ = writeln!(
            mtl,
            "newmtl {}\nKd {} {} {}\nKe {} {} {}",
            name, m.rho.x, m.rho.y, m.rho.z, m.emission.x, m.emission.y, m.emission.z
        );
        if let Some(t) = &m.texture {
            let path = std::path::Path::new(&t.path);
            let abs = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
            let _ = writeln!(mtl, "map_Kd {}", abs.display());
        }
        mtl.push('\n');
        names.push(name);
    }
    let mut obj = format!("# written by radiosity: scene '{name}', units as in the scene (metres for built-in scenes)\nmtllib {name}.mtl\n");
    // Polygons in their original order (so a reload numbers patches the same way); a new `o`
    // line whenever the group changes, a new `usemtl` whenever the material does.
    let mut next = 1usize;
    let (mut group, mut material) = (usize::MAX, usize::MAX);
    for p in &scene.polygons {
        if p.group != group {
            let _ = writeln!(obj, "o {}", scene.groups[p.group]);
            group = p.group;
            material = usize::MAX;
        }
        if p.material != material {
            let _ = writeln!(obj, "usemtl {}", names[p.material]);
            material = p.material;
        }
        for v in &p.vertices {
            let _ = writeln!(obj, "v {} {} {}", v.x, v.y, v.z);
        }
        // One vt per v keeps the indices equal (f i/i).
        let uvs = p.uvs.as_ref().filter(|u| u.len() == p.vertices.len());
        for k in 0..p.vertices.len() {
            let t = uvs.map(|u| u[k]).unwrap_or_default();
            let _ = writeln!(obj, "vt {} {}", t.x, t.y);
        }
        let idx: Vec<String> = (0..p.vertices.len())
            .map(|k| format!("{0}/{0}", next + k))
            .collect();
        let _ = writeln!(obj, "f {}", idx.join(" "));
        next += p.vertices.len();
    }
    let mut files = vec![
        (format!("{name}.obj"), obj.into_bytes()),
        (format!("{name}.mtl"), mtl.into_bytes()),
    ];
    if let Some(c) = camera {
        files.push((
            format!("{name}.camera.json"),
            serde_json::to_string_pretty(c)
                .expect("plain data")
                .into_bytes(),
        ));
    }
    if !scene.luminaires.is_empty() {
        files.push((
            format!("{name}.luminaires.json"),
            crate::scene::luminaire::to_json(&scene.luminaires).into_bytes(),
        ));
    }
    files
}
