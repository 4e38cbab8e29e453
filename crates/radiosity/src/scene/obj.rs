//! Wavefront OBJ + MTL loader (through `tobj`).
//!
//! Each OBJ object/group becomes a named group; faces keep their vertex count (polygons of any
//! size); `Kd` is the diffuse reflectance, `Ke` the emitted radiance in W/(sr m^2), `map_Kd` a
//! texture (sRGB-decoded to linear) that multiplies `Kd`. Faces without a material, or whose
//! material is missing from the MTL, get a neutral grey (0.5) with a warning.
//!
//! `tobj` does not report line numbers, so a cheap pre-scan checks every `v`/`vt`/`f` line first
//! and reports the first malformed one as `file:line`.

use super::image::load_texture;
use super::{Material, Polygon, Scene, Warning};
use crate::error::{Error, Result};
use glam::{DVec2, DVec3};
use std::path::Path;

/// Loads `path` (OBJ, with its MTL files next to it).
pub fn load_obj(path: &Path) -> Result<(Scene, Vec<Warning>)> {
    let text = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = decode(&text);
    let file = path.display().to_string();
    let dir = path.parent().unwrap_or(Path::new("."));
    // The line-numbered checks and tobj's parse read the same text side by side: tobj is
    // sequential, so the checks take the core it leaves idle and cost little wall time. The
    // checks' verdict comes first, so a malformed file gets the same line-numbered error as
    // when they ran before the parse.
    let (checked, parsed) = rayon::join(|| prescan(&text, &file), || parse(&text, dir, &file));
    checked?;
    let (models, materials) = parsed?;
    let mut warnings = Vec::new();
    let tobj_materials = match materials {
        Ok(m) => m,
        Err(e) => {
            // tobj's error does not say which file it tried: the `mtllib` lines do.
            let tried: Vec<String> = text
                .lines()
                .filter_map(|l| l.trim_start().strip_prefix("mtllib "))
                .map(|name| dir.join(name.trim()).display().to_string())
                .collect();
            let tried = if tried.is_empty() {
                String::new()
            } else {
                format!(" {}", tried.join(", "))
            };
            warnings.push(Warning(format!(
                "{}: could not load its MTL file{tried} ({e}); every face gets grey reflectance 0.5",
                path.display()
            )));
            Vec::new()
        }
    };
    let mut scene_materials = Vec::new();
    for m in &tobj_materials {
        let rho = m
            .diffuse
            .map(|d| DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64))
            .unwrap_or(DVec3::splat(0.5));
        let emission = m
            .emissive
            .map(|d| DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64))
            .unwrap_or(DVec3::ZERO);
        if emission.max_element() > super::MAX_EMISSION {
            return Err(Error::input(
                format!("{}: material '{}'", path.display(), m.name),
                format!(
                    "Ke {:e} W/(sr m^2) is above the {:e} this program accepts; check its unit and exponent",
                    // As the file has it (tobj reads f32).
                    emission.max_element() as f32,
                    super::MAX_EMISSION
                ),
            ));
        }
        let texture = match &m.diffuse_texture {
            Some(t) if !t.trim().is_empty() => match load_texture(&dir.join(t.trim())) {
                Ok(tex) => Some(tex),
                Err(e) => {
                    warnings.push(Warning(format!(
                        "material '{}': {e}; using Kd without the texture",
                        m.name
                    )));
                    None
                }
            },
            _ => None,
        };
        if let Some(w) = unrepresentable(m, rho) {
            warnings.push(Warning(format!("{}: {w}", path.display())));
        }
        scene_materials.push(Material {
            name: m.name.clone(),
            rho,
            emission,
            texture,
        });
    }
    let default_material = scene_materials.len();
    let mut used_default = false;
    scene_materials.push(Material::diffuse("default", [0.5, 0.5, 0.5]));

    // Each model's faces: its group and material, where each face starts in its index list,
    // then the polygons built in parallel over runs of faces (in file order).
    let mut groups: Vec<String> = Vec::new();
    // Group index by name: a file of many objects would make a search of the list quadratic.
    let mut group_of: rustc_hash::FxHashMap<&str, usize> = rustc_hash::FxHashMap::default();
    let mut parts = Vec::with_capacity(models.len());
    let mut runs: Vec<Run> = Vec::new();
    // Faces in the last run.
    let mut run_faces = 0;
    use rayon::prelude::*;
    // Where each model's faces start, in parallel (a file of many small objects spends more
    // here than in the loop below).
    let all_starts: Vec<Vec<usize>> = models.par_iter().map(|m| face_starts(&m.mesh)).collect();
    for ((m, model), starts) in models.iter().enumerate().zip(all_starts) {
        let group = *group_of.entry(model.name.as_str()).or_insert_with(|| {
            groups.push(model.name.clone());
            groups.len() - 1
        });
        let mesh = &model.mesh;
        let material = match mesh.material_id {
            Some(id) if id < tobj_materials.len() => id,
            _ => {
                used_default = true;
                default_material
            }
        };
        // Runs of RUN faces in file order, across models: a run may end one model's faces
        // and begin the next's (a file of many small objects is not one task per object).
        let faces = starts.len() - 1;
        let mut lo = 0;
        while lo < faces {
            if run_faces == RUN || runs.is_empty() {
                runs.push(Vec::new());
                run_faces = 0;
            }
            let hi = (lo + RUN - run_faces).min(faces);
            if let Some(run) = runs.last_mut() {
                run.push((m, lo..hi));
            }
            run_faces += hi - lo;
            lo = hi;
        }
        parts.push(ModelFaces {
            model,
            group,
            material,
            starts,
        });
    }
    let built: Vec<Result<Vec<Polygon>>> = runs
        .par_iter()
        .map(|run| {
            let mut out = Vec::with_capacity(run_len(run));
            for (m, faces) in run {
                out.extend(parts[*m].polygons(faces.clone(), &file)?);
            }
            Ok(out)
        })
        .collect();
    drop(parts);
    let mut polygons =
        Vec::with_capacity(built.iter().map(|b| b.as_ref().map_or(0, Vec::len)).sum());
    // The first error in file order, as a sequential pass would report it.
    for b in built {
        polygons.extend(b?);
    }
    if used_default {
        warnings.push(Warning(format!(
            "{}: some faces have no material (or one missing from the MTL); they get grey reflectance 0.5",
            path.display()
        )));
    }
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "scene".into());
    Ok((
        Scene {
            luminaires: Vec::new(),
            name,
            polygons,
            materials: scene_materials,
            groups,
            camera: None,
        },
        warnings,
    ))
}

/// Faces per parallel run of polygon building.
const RUN: usize = 16384;

/// One run: ranges of faces of consecutive models.
type Run = Vec<(usize, std::ops::Range<usize>)>;

/// Faces in a run.
fn run_len(run: &Run) -> usize {
    run.iter().map(|(_, f)| f.len()).sum()
}

/// tobj's models and materials, or the OBJ's (or its MTL's) error naming the file.
type Parsed = (
    Vec<tobj::Model>,
    std::result::Result<Vec<tobj::Material>, tobj::LoadError>,
);

/// Parses the decoded `text` with tobj, its MTL files looked up in `dir` and checked by
/// [`prescan_mtl`] first.
fn parse(text: &str, dir: &Path, file: &str) -> Result<Parsed> {
    let options = tobj::LoadOptions {
        triangulate: false,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // tobj is handed the decoded text (not the file), so that a byte-order mark is gone
    // before it reads the first line, which is often the `mtllib`.
    let mut reader = text.as_bytes();
    // tobj's callback can only say "failed"; a malformed MTL line is kept here to be reported
    // with its file and line.
    let mtl_error = std::cell::RefCell::new(None);
    // The parse now runs beside the checks instead of after them, so it also sees files the
    // checks refuse; should tobj panic on one of those, the checks' error is what is
    // reported, and this one is never seen.
    let parsed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        tobj::load_obj_buf(&mut reader, &options, |mtl| {
            let file = dir.join(mtl);
            let bytes = std::fs::read(&file).map_err(|_| tobj::LoadError::OpenFileFailed)?;
            match prescan_mtl(&decode(&bytes), &file.display().to_string()) {
                Ok(text) => tobj::load_mtl_buf(&mut text.as_bytes()),
                Err(e) => {
                    mtl_error.borrow_mut().get_or_insert(e);
                    Err(tobj::LoadError::MaterialParseError)
                }
            }
        })
    }))
    .map_err(|_| Error::input(file, "could not parse OBJ: the parser failed on this file"))?;
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    parsed.map_err(|e| Error::input(file, format!("could not parse OBJ: {e}")))
}

/// Where each face of `mesh` starts in its index lists, and one past the last face's end.
fn face_starts(mesh: &tobj::Mesh) -> Vec<usize> {
    let mut starts = Vec::with_capacity(mesh.face_arities.len().max(mesh.indices.len() / 3) + 1);
    starts.push(0usize);
    if mesh.face_arities.is_empty() {
        starts.extend((1..=mesh.indices.len() / 3).map(|f| 3 * f));
    } else {
        for &n in &mesh.face_arities {
            starts.push(starts[starts.len() - 1] + n as usize);
        }
    }
    starts
}

/// One tobj model's faces, to be turned into polygons.
struct ModelFaces<'a> {
    model: &'a tobj::Model,
    group: usize,
    material: usize,
    /// Where each face starts in the model's index lists, and one past the last face's end.
    starts: Vec<usize>,
}

impl ModelFaces<'_> {
    /// The polygons of `faces`, or the first face that refers to a vertex or texture
    /// coordinate that does not exist.
    fn polygons(&self, faces: std::ops::Range<usize>, file: &str) -> Result<Vec<Polygon>> {
        use std::fmt::Write;
        let mesh = &self.model.mesh;
        let has_uv =
            !mesh.texcoords.is_empty() && mesh.texcoord_indices.len() == mesh.indices.len();
        let mut out = Vec::with_capacity(faces.len());
        for face in faces {
            let (start, end) = (self.starts[face], self.starts[face + 1]);
            let idx = &mesh.indices[start..end];
            let mut vertices = Vec::with_capacity(idx.len());
            for &i in idx {
                let i = i as usize * 3;
                if i + 2 >= mesh.positions.len() {
                    return Err(Error::input(
                        file,
                        format!(
                            "object '{}' face {face} refers to a vertex that does not exist",
                            self.model.name
                        ),
                    ));
                }
                vertices.push(DVec3::new(
                    mesh.positions[i] as f64,
                    mesh.positions[i + 1] as f64,
                    mesh.positions[i + 2] as f64,
                ));
            }
            let uvs = if has_uv {
                let mut uv = Vec::with_capacity(idx.len());
                for &t in &mesh.texcoord_indices[start..end] {
                    let t = t as usize * 2;
                    if t + 1 >= mesh.texcoords.len() {
                        return Err(Error::input(
                            file,
                            format!("object '{}' face {face} refers to a texture coordinate that does not exist", self.model.name),
                        ));
                    }
                    uv.push(DVec2::new(
                        mesh.texcoords[t] as f64,
                        mesh.texcoords[t + 1] as f64,
                    ));
                }
                Some(uv)
            } else {
                None
            };
            // `file: object 'name' face N` (built here, in the parallel runs, rather than
            // once per model before them).
            let name = &self.model.name;
            let mut origin = String::with_capacity(file.len() + name.len() + 24);
            origin.push_str(file);
            origin.push_str(": object '");
            origin.push_str(name);
            origin.push_str("' face ");
            let _ = write!(origin, "{}", face + 1);
            out.push(Polygon {
                vertices,
                uvs,
                material: self.material,
                group: self.group,
                origin,
            });
        }
        Ok(out)
    }
}

/// The text of an OBJ or MTL file: UTF-8 (invalid bytes replaced) without a leading byte-order
/// mark, which editors on Windows add and which would otherwise hide the first keyword.
fn decode(bytes: &[u8]) -> std::borrow::Cow<'_, str> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    String::from_utf8_lossy(bytes)
}

/// Checks the colour lines of an MTL file (`Ka`, `Kd`, `Ks`, `Ke`): tobj panics on fewer than
/// three numbers, so two are refused here with the line, and one (which the MTL format allows:
/// grey) is written out as three.
fn prescan_mtl(text: &str, file: &str) -> Result<String> {
    let mut out = String::with_capacity(text.len() + 16);
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let key = words.next();
        let rest: Vec<&str> = words.collect();
        match key {
            Some(k @ ("Ka" | "Kd" | "Ks" | "Ke")) if rest.len() < 3 => {
                if let [one] = rest[..] {
                    out.push_str(&format!("{k} {one} {one} {one}\n"));
                    continue;
                }
                return Err(Error::input(
                    format!("{file}:{}", n + 1),
                    format!(
                        "'{k}' needs three numbers (r g b) or one (grey), not {}",
                        rest.len()
                    ),
                ));
            }
            _ => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    Ok(out)
}

/// Checks the numeric fields of `v`, `vt` and `f` lines and reports the first bad one.
///
/// In parallel over chunks of whole lines (about 1 MiB each): a first pass counts each
/// chunk's lines and vertices, so that the second, which checks them, knows every line's
/// number and how many vertices come before it (a face may only refer to those). Errors are
/// the first in file order, as a sequential scan would report them.
fn prescan(text: &str, file: &str) -> Result<()> {
    prescan_in(text, file, 1 << 20)
}

/// [`prescan`] with chunks of about `chunk` bytes.
fn prescan_in(text: &str, file: &str, chunk: usize) -> Result<()> {
    use rayon::prelude::*;
    let chunks = line_chunks(text, chunk.max(1));
    let counts: Vec<(usize, usize)> = chunks
        .par_iter()
        .map(|c| {
            c.lines().fold((0, 0), |(l, v), line| {
                (l + 1, v + usize::from(is_vertex_line(line)))
            })
        })
        .collect();
    let mut starts = Vec::with_capacity(chunks.len());
    let (mut lines, mut vertices) = (0usize, 0usize);
    for &(l, v) in &counts {
        starts.push((lines, vertices));
        lines += l;
        vertices += v;
    }
    chunks
        .par_iter()
        .zip(&starts)
        .map(|(c, &(line0, v0))| prescan_lines(c, file, line0, v0))
        // Every chunk's result, then the first error in file order (rayon's own collect
        // into a Result returns whichever error a thread found first).
        .collect::<Vec<Result<()>>>()
        .into_iter()
        .collect::<Result<Vec<()>>>()?;
    if vertices == 0 {
        return Err(Error::input(
            file,
            "no vertices: this is not an OBJ file or it is empty/truncated",
        ));
    }
    Ok(())
}

/// Whether the line's first word is `v` (as `split_whitespace().next() == Some("v")`, without
/// splitting the rest: this runs on every line of the file).
fn is_vertex_line(line: &str) -> bool {
    line.trim_start()
        .strip_prefix('v')
        .is_some_and(|rest| !rest.starts_with(|c: char| !c.is_whitespace()))
}

/// `text` split after newlines into pieces of about `size` bytes (the last may be shorter).
fn line_chunks(text: &str, size: usize) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = text;
    while !rest.is_empty() {
        let cut = if rest.len() <= size {
            rest.len()
        } else {
            rest.as_bytes()[size..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(rest.len(), |k| size + k + 1)
        };
        let (head, tail) = rest.split_at(cut);
        out.push(head);
        rest = tail;
    }
    out
}

/// The checks of [`prescan`] on whole lines, the first numbered `line0 + 1`, with
/// `vertices_before` vertices defined before them.
fn prescan_lines(text: &str, file: &str, line0: usize, vertices_before: usize) -> Result<()> {
    let mut vertices = vertices_before;
    // Whether the first vertex line (of this piece) has a colour, and its line.
    let mut colours: Option<(bool, usize)> = None;
    for (n, line) in text.lines().enumerate() {
        let at = || format!("{file}:{}", line0 + n + 1);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                // No list per line: this runs for every vertex of the file.
                let vals = [words.next(), words.next(), words.next()];
                let [Some(x), Some(y), Some(z)] = vals else {
                    return Err(Error::input(
                        at(),
                        "vertex line needs three coordinates: 'v x y z'",
                    ));
                };
                for w in [x, y, z] {
                    match w.parse::<f64>() {
                        Ok(x) if x.is_finite() => {}
                        Ok(_) => {
                            return Err(Error::input(
                                at(),
                                format!(
                                "vertex coordinate '{w}' is not finite (NaN or inf); fix the file"
                            ),
                            ))
                        }
                        Err(_) => {
                            return Err(Error::input(
                                at(),
                                format!("vertex coordinate '{w}' is not a number"),
                            ))
                        }
                    }
                }
                // What the OBJ parser takes after x y z: nothing, a weight w, or a colour
                // r g b on every vertex line or on none (it refuses the rest without a line).
                let extra = words.count();
                if !matches!(extra, 0 | 1 | 3) {
                    return Err(Error::input(
                        at(),
                        format!(
                            "vertex line has {} numbers: write 'v x y z', 'v x y z w' or 'v x y z r g b'",
                            3 + extra
                        ),
                    ));
                }
                let coloured = extra == 3;
                match colours {
                    None => colours = Some((coloured, line0 + n + 1)),
                    Some((first, first_line)) if first != coloured => {
                        return Err(Error::input(
                            at(),
                            format!(
                                "this vertex line {} a colour (r g b) but line {first_line} {}: give every 'v' line a colour or none",
                                if coloured { "has" } else { "has no" },
                                if first { "has" } else { "has none" }
                            ),
                        ));
                    }
                    Some(_) => {}
                }
                vertices += 1;
            }
            Some("vt") => {
                for w in words.take(2) {
                    if !w.parse::<f64>().map(|x| x.is_finite()).unwrap_or(false) {
                        return Err(Error::input(
                            at(),
                            format!("texture coordinate '{w}' is not a finite number"),
                        ));
                    }
                }
            }
            Some("f") => {
                if words.clone().count() < 3 {
                    return Err(Error::input(at(), "a face needs at least three vertices"));
                }
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    match first.parse::<i64>() {
                        Ok(i) if i > 0 && i as usize <= vertices => {}
                        Ok(i) if i < 0 && (-i) as usize <= vertices => {}
                        Ok(i) => {
                            return Err(Error::input(
                                at(),
                                format!("face refers to vertex {i}, but only {vertices} vertices are defined before this line"),
                            ))
                        }
                        Err(_) => return Err(Error::input(at(), format!("face vertex '{w}' is not an index"))),
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// What of an MTL material diffuse transport cannot represent (specular `Ks`, mirror or glass
/// illumination models, transparency), as one warning naming the material and what it became;
/// None for a purely diffuse material. Without it a mirror (`Kd` near 0, `Ks` 0.95) silently
/// renders black.
fn unrepresentable(m: &tobj::Material, rho: DVec3) -> Option<String> {
    let mut parts = Vec::new();
    if let Some(ks) = m.specular.filter(|k| k.iter().any(|&c| c > 0.0)) {
        parts.push(format!(
            "specular reflectance Ks {} {} {}",
            ks[0], ks[1], ks[2]
        ));
    }
    let illum = m.illumination_model;
    match illum {
        Some(3) | Some(5) | Some(8) => {
            parts.push(format!("illum {} (mirror reflection)", illum.unwrap_or(0)))
        }
        Some(4) | Some(6) | Some(7) | Some(9) => parts.push(format!(
            "illum {} (glass: reflection and refraction)",
            illum.unwrap_or(0)
        )),
        _ => {}
    }
    let tr = m
        .unknown_param
        .get("Tr")
        .and_then(|t| t.split_whitespace().next()?.parse::<f64>().ok())
        .unwrap_or(0.0);
    let d = m.dissolve.map_or(1.0, |d| d as f64);
    if d < 1.0 || tr > 0.0 {
        parts.push(format!(
            "transparency ({})",
            if d < 1.0 {
                format!("d {d}")
            } else {
                format!("Tr {tr}")
            }
        ));
    }
    if parts.is_empty() {
        return None;
    }
    Some(format!(
        "material '{}' has {}, which diffuse transport cannot represent; it is treated as opaque and diffuse with Kd {:.3} {:.3} {:.3} only (the specular or transmitted light is lost, so it looks darker than in a path tracer)",
        m.name,
        parts.join(", "),
        rho.x,
        rho.y,
        rho.z
    ))
}

#[cfg(test)]
mod prescan_tests {
    use super::{is_vertex_line, line_chunks, prescan_in};

    /// The counting pass's cheap test agrees with the first word of the line.
    #[test]
    fn vertex_lines_are_those_whose_first_word_is_v() {
        for line in [
            "v 1 2 3",
            "v",
            "  v\t1",
            "\u{a0}v 1",
            "vt 0 0",
            "vn 0 0 1",
            "f 1 2 3",
            "",
            " ",
            "x v",
            "v\r",
            "vv 1",
            "\tv",
        ] {
            assert_eq!(
                is_vertex_line(line),
                line.split_whitespace().next() == Some("v"),
                "{line:?}"
            );
        }
    }

    /// The parallel scan reports what one sequential pass would: the same first error, with
    /// the same line number and vertex count, whatever the chunks.
    #[test]
    fn chunked_prescan_reports_what_a_whole_scan_does() {
        let good = "# a file\r\nv 0 0 0\nv 1 0 0\n  v 0 1 0\nvt 0.5 0.5\nf 1 2 3\nf -1 -2 -3\nv 1 1 0\nf 1/1 2/1 4/1\n";
        let cases = [
            good.to_string(),
            format!("{good}f 1 2 9\n"),
            format!("{good}v 1 x 0\nv 1\n"),
            format!("{good}v 1 2\n"),
            format!("{good}vt 0 nan\n"),
            format!("{good}f 1 2\nv inf 0 0\n"),
            format!("{good}f 1 2 0\n"),
            format!("f 1 2 3\n{good}"),
            "# nothing\n".to_string(),
            String::new(),
        ];
        for text in &cases {
            let whole = prescan_in(text, "t.obj", usize::MAX).map_err(|e| e.to_string());
            for chunk in [1, 7, 16, 40] {
                let parts = line_chunks(text, chunk);
                assert_eq!(parts.concat(), *text);
                assert!(parts[..parts.len().saturating_sub(1)]
                    .iter()
                    .all(|p| p.ends_with('\n')));
                let got = prescan_in(text, "t.obj", chunk).map_err(|e| e.to_string());
                assert_eq!(got, whole, "chunk {chunk}: {text:?}");
            }
        }
        assert!(prescan_in(&cases[0], "t.obj", 8).is_ok());
        let e = prescan_in(&cases[1], "t.obj", 8).unwrap_err().to_string();
        assert!(
            e.contains("t.obj:10") && e.contains("only 4 vertices"),
            "{e}"
        );
    }
}
