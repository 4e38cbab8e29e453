//! The lightmapped glTF: the input document with a second UV set and the lightmap added,
//! everything else as it was, in one self-contained binary glTF (.glb); and the lightmap's
//! 8-bit encoding.
//!
//! What changes in the document (nothing else does: node hierarchy, transforms, materials,
//! textures, animations, extensions and extras are copied as they are):
//! - Buffers: every buffer becomes part of the one GLB binary chunk (each buffer view's
//!   offset moved accordingly); external images are embedded as buffer views (with their MIME
//!   type), so the file is self-contained. Data-URI images stay as they are.
//! - Primitives with new lightmap UVs: each attribute (and morph target attribute) is copied
//!   per new vertex from its input vertex (`xref`: byte for byte, so quantized and normalized
//!   attributes keep their encoding), `TEXCOORD_1` is added (float, [0, 1], v down), and the
//!   indices are rewritten (16 or 32 bit). Accessors that had min/max get them recomputed.
//!   When the input's TEXCOORD_1 was kept, primitives are untouched.
//! - A vertex bake (`LightmapInfo::vertex_irradiance`) adds the float VEC3 attribute
//!   `_IRRADIANCE` (E per vertex, without albedo; custom attributes start with `_`) to every
//!   primitive, described by the root's `extras.radiosity.vertex_irradiance`.
//! - A mesh drawn by several nodes gets one copy per further node (each needs its own
//!   texels); the further nodes point to their copies.
//! - A paged lightmap (`Layout::pages` > 1): one PNG image and texture per page; a primitive
//!   whose triangles lie on several pages becomes one primitive per page (the first in its
//!   place, the others appended to its mesh, each with the vertices its triangles use and
//!   page-local TEXCOORD_1), and a material lit on several pages gets a copy per further
//!   page, named "NAME (lightmap page P)", whose `radiosity_lightmap` names that page's
//!   texture and `"page": P`. The root's `extras.radiosity.pages` lists `{"index", "hdr"}`
//!   per page.
//! - The lightmap: an sRGB PNG image, a sampler (linear, clamp to edge) and a texture. Every
//!   material of a lightmapped primitive gets `extras.radiosity_lightmap` = `{ "index":
//!   TEXTURE, "texCoord": 1, "encoding": "srgb", "scale": S, "quantity": "irradiance",
//!   "unit": U }`: the irradiance in unit U at a texel is `S * srgb_to_linear(texel)` per
//!   channel, without albedo (three.js: `material.lightMap = texture` with
//!   `lightMap.channel = 1` and `lightMapIntensity = S` gives the diffuse radiance
//!   `albedo * E / pi`). A primitive without a material gets a default one that carries it.
//!   The document's root `extras.radiosity` says the same, with the atlas size, the HDR
//!   (OpenEXR) file written next to the .glb, and the exposure `radiosity view` starts with.
//!
//! The unlit fallback (`export::unlit`) starts from the same document
//! (`lightmapped_document`) with its own texture in the lightmap's place.
//!
//! Inputs: the [`BakeInput`], the [`Layout`], the lightmap PNG's bytes and its description.
//! Output: the GLB's bytes. Errors name the input file and what is in the way (a broken
//! accessor, a missing external image). Sparse accessors of remapped primitives are written
//! dense (their substitutions applied).

use crate::bake::layout::LaidOut;
use crate::bake::Layout;
use crate::error::{Error, Result};
use crate::scene::gltf::BakeInput;
use serde_json::{json, Value};

/// The lightmap's 8-bit encoding: sRGB of E / `scale`, clipped at 1.
pub fn encode_srgb8(irradiance: &[glam::DVec3], scale: f64) -> Vec<u8> {
    let mut out = Vec::with_capacity(irradiance.len() * 3);
    for v in irradiance {
        for c in v.to_array() {
            let x = if scale > 0.0 {
                (c / scale).clamp(0.0, 1.0)
            } else {
                0.0
            };
            out.push((crate::render::tonemap::linear_to_srgb(x) * 255.0 + 0.5) as u8);
        }
    }
    out
}

/// The scale of the 8-bit lightmap: the 99.5th percentile of the baked texels' largest channel
/// (so a few hot texels next to a lamp do not darken the rest into the bottom codes), at
/// least 1e-12.
pub fn srgb_scale(irradiance: &[glam::DVec3], covered: &[bool]) -> f64 {
    let mut v: Vec<f64> = irradiance
        .iter()
        .zip(covered)
        .filter(|(_, &c)| c)
        .map(|(e, _)| e.max_element())
        .collect();
    if v.is_empty() {
        return 1.0;
    }
    v.sort_by(f64::total_cmp);
    let k = ((v.len() - 1) as f64 * 0.995).round() as usize;
    v[k].max(1e-12)
}

/// `rgb` (8-bit RGB over the whole stack of `map`'s pages, as [`encode_srgb8`] gives) as one
/// PNG per page, in order; `what` names the image in errors.
pub fn page_pngs(map: &crate::bake::Lightmap, rgb: &[u8], what: &str) -> Result<Vec<Vec<u8>>> {
    let page = 3 * map.width as usize * map.page_height() as usize;
    rgb.chunks(page.max(1))
        .map(|p| super::image::png_rgb8(p, map.width, map.page_height(), what))
        .collect()
}

/// What the glTF says about the lightmap.
#[derive(Clone, Debug)]
pub struct LightmapInfo {
    /// The 8-bit PNG of every page, in order; none: no lightmap (a vertex bake only; the
    /// layout must then be [`Layout::identity`]).
    pub pngs: Vec<Vec<u8>>,
    /// Irradiance per input vertex of every instance (`--bake vertex`), written as the
    /// float VEC3 attribute `_IRRADIANCE`.
    pub vertex_irradiance: Option<Vec<Vec<[f32; 3]>>>,
    /// Irradiance per unit of decoded texel value.
    pub scale: f64,
    /// "W/m^2" or "lx".
    pub unit: String,
    /// The HDR file of every page, by name next to the .glb.
    pub exr_names: Vec<String>,
    /// The run's camera JSON (what `radiosity render` would render from), for viewers.
    pub camera: Option<Value>,
}

/// Byte sizes of glTF component types.
fn component_size(ct: u64) -> Option<usize> {
    match ct {
        5120 | 5121 => Some(1),
        5122 | 5123 => Some(2),
        5125 | 5126 => Some(4),
        _ => None,
    }
}

/// Components of glTF accessor types.
fn components(t: &str) -> Option<usize> {
    match t {
        "SCALAR" => Some(1),
        "VEC2" => Some(2),
        "VEC3" => Some(3),
        "VEC4" => Some(4),
        "MAT2" => Some(4),
        "MAT3" => Some(9),
        "MAT4" => Some(16),
        _ => None,
    }
}

/// One component at `b` as f64.
fn read_component(ct: u64, b: &[u8]) -> f64 {
    match ct {
        5120 => b[0] as i8 as f64,
        5121 => b[0] as f64,
        5122 => i16::from_le_bytes([b[0], b[1]]) as f64,
        5123 => u16::from_le_bytes([b[0], b[1]]) as f64,
        5125 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        _ => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
    }
}

/// The document being rewritten and its one binary chunk.
struct Writer<'a> {
    doc: Value,
    bin: Vec<u8>,
    file: &'a str,
}

impl Writer<'_> {
    fn array(&mut self, key: &str) -> &mut Vec<Value> {
        if !self.doc.get(key).is_some_and(Value::is_array) {
            self.doc[key] = json!([]);
        }
        self.doc[key].as_array_mut().unwrap()
    }

    /// Appends `bytes` as a buffer view (4-byte aligned); returns its index.
    fn view(&mut self, bytes: &[u8], stride: Option<usize>, target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(s) = stride {
            v["byteStride"] = json!(s);
        }
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        let views = self.array("bufferViews");
        views.push(v);
        views.len() - 1
    }

    fn push(&mut self, key: &str, v: Value) -> usize {
        let a = self.array(key);
        a.push(v);
        a.len() - 1
    }

    fn bad(&self, what: String) -> Error {
        Error::input(self.file, what)
    }

    /// The substituted elements of a sparse accessor (`sparse`: its `sparse` object; `count`
    /// its elements of `elem` bytes): input element index -> its bytes. A later substitution
    /// of the same index wins (the glTF spec requires strictly increasing indices, which the
    /// validator checks).
    fn sparse_values(
        &self,
        sparse: &Value,
        count: usize,
        elem: usize,
        acc: usize,
        at: &str,
    ) -> Result<rustc_hash::FxHashMap<u32, Vec<u8>>> {
        let n = sparse["count"].as_u64().unwrap_or(0) as usize;
        let bad = |what: &str| self.bad(format!("{at}: sparse accessor {acc}: {what}"));
        let view_start = |v: &Value| -> Result<usize> {
            let vi = v["bufferView"]
                .as_u64()
                .ok_or_else(|| bad("no bufferView for its indices or values"))?;
            let view = self.doc["bufferViews"]
                .get(vi as usize)
                .ok_or_else(|| bad("its buffer view does not exist"))?;
            Ok(view["byteOffset"].as_u64().unwrap_or(0) as usize
                + v.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) as usize)
        };
        let (ix, vals) = (&sparse["indices"], &sparse["values"]);
        let ict = ix["componentType"].as_u64().unwrap_or(0);
        let isz = match ict {
            5121 => 1,
            5123 => 2,
            5125 => 4,
            _ => return Err(bad("its indices' component type is not 5121, 5123 or 5125")),
        };
        let (i0, v0) = (view_start(ix)?, view_start(vals)?);
        let mut out = rustc_hash::FxHashMap::default();
        for k in 0..n {
            let b = self
                .bin
                .get(i0 + k * isz..i0 + (k + 1) * isz)
                .ok_or_else(|| bad("its indices lie outside their buffer"))?;
            let idx = read_component(ict, b) as usize;
            if idx >= count {
                return Err(bad(&format!(
                    "substitution {k} is for element {idx}, beyond its {count} elements"
                )));
            }
            let v = self
                .bin
                .get(v0 + k * elem..v0 + (k + 1) * elem)
                .ok_or_else(|| bad("its values lie outside their buffer"))?;
            out.insert(idx as u32, v.to_vec());
        }
        Ok(out)
    }

    /// A new accessor holding accessor `acc`'s elements at `xref` (byte for byte; a sparse
    /// accessor's substitutions applied, so the new one is dense).
    fn gather(&mut self, acc: usize, xref: &[u32], at: &str) -> Result<usize> {
        let a = self.doc["accessors"]
            .get(acc)
            .cloned()
            .ok_or_else(|| self.bad(format!("{at}: accessor {acc} does not exist")))?;
        let ct = a["componentType"].as_u64().unwrap_or(0);
        let nc = a["type"].as_str().and_then(components);
        let (Some(cs), Some(nc)) = (component_size(ct), nc) else {
            return Err(self.bad(format!(
                "{at}: accessor {acc} has an unknown component type or type"
            )));
        };
        let elem = cs * nc;
        let count = a["count"].as_u64().unwrap_or(0) as usize;
        let stride_out = elem.div_ceil(4) * 4;
        let mut out = vec![0u8; stride_out * xref.len()];
        if let Some(vi) = a.get("bufferView").and_then(Value::as_u64) {
            let v = &self.doc["bufferViews"][vi as usize];
            let start = v["byteOffset"].as_u64().unwrap_or(0) as usize
                + a.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) as usize;
            let stride = v
                .get("byteStride")
                .and_then(Value::as_u64)
                .map_or(elem, |s| s as usize);
            for (k, &x) in xref.iter().enumerate() {
                let x = x as usize;
                if x >= count {
                    return Err(self.bad(format!(
                        "{at}: accessor {acc} has {count} elements, vertex {x} is beyond them"
                    )));
                }
                let o = start + x * stride;
                let src = self.bin.get(o..o + elem).ok_or_else(|| {
                    self.bad(format!("{at}: accessor {acc} lies outside its buffer"))
                })?;
                out[k * stride_out..k * stride_out + elem].copy_from_slice(src);
            }
        } else if let Some(&x) = xref.iter().find(|&&x| x as usize >= count) {
            return Err(self.bad(format!(
                "{at}: accessor {acc} has {count} elements, vertex {x} is beyond them"
            )));
        }
        if let Some(sparse) = a.get("sparse") {
            // The substitutions over the base (or over zeros without a buffer view): each new
            // vertex whose input vertex is substituted takes the substitute's bytes.
            let subs = self.sparse_values(sparse, count, elem, acc, at)?;
            for (k, &x) in xref.iter().enumerate() {
                if let Some(src) = subs.get(&x) {
                    out[k * stride_out..k * stride_out + elem].copy_from_slice(src);
                }
            }
        }
        let mut na = a.clone();
        if let Some(o) = na.as_object_mut() {
            o.remove("byteOffset");
            o.remove("sparse");
        }
        na["count"] = json!(xref.len());
        if a.get("min").is_some() || a.get("max").is_some() {
            let mut lo = vec![f64::INFINITY; nc];
            let mut hi = vec![f64::NEG_INFINITY; nc];
            for k in 0..xref.len() {
                for c in 0..nc {
                    let o = k * stride_out + c * cs;
                    let x = read_component(ct, &out[o..o + cs]);
                    lo[c] = lo[c].min(x);
                    hi[c] = hi[c].max(x);
                }
            }
            if xref.is_empty() {
                lo.fill(0.0);
                hi.fill(0.0);
            }
            na["min"] = json!(lo);
            na["max"] = json!(hi);
        }
        let view = self.view(&out, Some(stride_out), Some(34962));
        na["bufferView"] = json!(view);
        Ok(self.push("accessors", na))
    }
}

/// The exposure scale `radiosity view` starts a lightmapped glTF with (the root's
/// `extras.radiosity.exposure_scale`), for a lightmap PNG of `scale`: a surface of albedo 0.5
/// at irradiance `scale` shows at 0.8 of white (radiance `rho E / pi` times this). The unlit
/// output is tone-mapped with it too.
pub fn viewer_exposure(scale: f64) -> f64 {
    1.6 * std::f64::consts::PI / scale.max(1e-300)
}

/// The input document with `layout`'s lightmap UVs and the lightmap (see the module doc), as
/// GLB bytes.
pub fn lightmapped_glb(input: &BakeInput, layout: &Layout, lm: &LightmapInfo) -> Result<Vec<u8>> {
    let (doc, bin) = lightmapped_document(input, layout, lm)?;
    glb(doc, bin, &input.file)
}

/// [`lightmapped_glb`]'s document and binary chunk before they are packed (the unlit output
/// edits them further).
pub(crate) fn lightmapped_document(
    input: &BakeInput,
    layout: &Layout,
    lm: &LightmapInfo,
) -> Result<(Value, Vec<u8>)> {
    let mut w = Writer {
        doc: input.json.clone(),
        bin: Vec::new(),
        file: &input.file,
    };
    // Buffers -> one binary chunk.
    let mut base = Vec::new();
    for (k, b) in input.buffers.iter().enumerate() {
        while !w.bin.len().is_multiple_of(8) {
            w.bin.push(0);
        }
        base.push(w.bin.len());
        let declared = w.doc["buffers"][k]["byteLength"]
            .as_u64()
            .unwrap_or(b.len() as u64) as usize;
        w.bin.extend_from_slice(&b[..declared.min(b.len())]);
    }
    if let Some(views) = w.doc.get_mut("bufferViews").and_then(Value::as_array_mut) {
        for v in views {
            let b = v["buffer"].as_u64().unwrap_or(0) as usize;
            let off = v.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) as usize;
            v["buffer"] = json!(0);
            v["byteOffset"] = json!(base.get(b).copied().unwrap_or(0) + off);
        }
    }
    // External images -> embedded.
    let n_images = w
        .doc
        .get("images")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    for i in 0..n_images {
        let Some(uri) = w.doc["images"][i]
            .get("uri")
            .and_then(Value::as_str)
            .map(str::to_string)
        else {
            continue;
        };
        if uri.starts_with("data:") {
            continue;
        }
        let path = input
            .base
            .join(String::from_utf8_lossy(&crate::scene::gltf::percent_decode(&uri)).as_ref());
        let bytes = std::fs::read(&path).map_err(|e| {
            Error::input(
                &input.file,
                format!(
                    "image {i} '{}' cannot be read ({e}); it must be next to the .gltf",
                    path.display()
                ),
            )
        })?;
        let mime = if bytes.starts_with(b"\x89PNG") {
            "image/png"
        } else if bytes.starts_with(&[0xFF, 0xD8]) {
            "image/jpeg"
        } else if bytes.len() > 12 && &bytes[8..12] == b"WEBP" {
            "image/webp"
        } else if bytes.starts_with(b"\xABKTX 20") {
            "image/ktx2"
        } else {
            return Err(Error::input(
                &input.file,
                format!(
                    "image {i} '{}' is neither PNG, JPEG, WebP nor KTX2",
                    path.display()
                ),
            ));
        };
        let view = w.view(&bytes, None, None);
        let img = w.doc["images"][i].as_object_mut().unwrap();
        img.remove("uri");
        img.insert("bufferView".into(), json!(view));
        img.insert("mimeType".into(), json!(mime));
    }
    // A mesh per node: the first node drawing a mesh keeps it, further ones get copies.
    let mut mesh_of_node: std::collections::BTreeMap<usize, usize> = Default::default();
    let mut first_node_of_mesh: std::collections::HashMap<usize, usize> = Default::default();
    for inst in &input.instances {
        if mesh_of_node.contains_key(&inst.node) {
            continue;
        }
        let m = match first_node_of_mesh.get(&inst.mesh) {
            None => {
                first_node_of_mesh.insert(inst.mesh, inst.node);
                inst.mesh
            }
            Some(_) => {
                let copy = w.doc["meshes"][inst.mesh].clone();
                let m = w.push("meshes", copy);
                w.doc["nodes"][inst.node]["mesh"] = json!(m);
                m
            }
        };
        mesh_of_node.insert(inst.node, m);
    }
    // The lightmap textures, one per page.
    let pages = layout.pages.max(1) as usize;
    let mut descriptions: Vec<Value> = Vec::new();
    for (p, png) in lm.pngs.iter().enumerate() {
        let name = if lm.pngs.len() > 1 {
            format!("radiosity lightmap {p}")
        } else {
            "radiosity lightmap".to_string()
        };
        let png_view = w.view(png, None, None);
        let image = w.push(
            "images",
            json!({"bufferView": png_view, "mimeType": "image/png", "name": name}),
        );
        let sampler = w.push(
            "samplers",
            json!({"magFilter": 9729, "minFilter": 9729, "wrapS": 33071, "wrapT": 33071}),
        );
        let texture = w.push(
            "textures",
            json!({"sampler": sampler, "source": image, "name": name}),
        );
        let mut d = json!({
            "index": texture, "texCoord": 1, "encoding": "srgb", "scale": lm.scale,
            "quantity": "irradiance", "unit": lm.unit,
        });
        if lm.pngs.len() > 1 {
            d["page"] = json!(p);
        }
        descriptions.push(d);
    }
    let lit = !descriptions.is_empty();
    if lit && descriptions.len() != pages {
        return Err(w.bad(format!(
            "internal error: {} lightmap images for {pages} pages",
            descriptions.len()
        )));
    }
    let remap = lit && !layout.kept_input_uvs;
    // Primitives; a material lit on several pages gets a copy per further page (a material
    // reads one lightmap), as does the default material. (material or default, page) -> the
    // material that carries that page.
    let mut material_on_page: std::collections::HashMap<(Option<usize>, usize), usize> =
        Default::default();
    for (ii, (inst, lo)) in input.instances.iter().zip(&layout.meshes).enumerate() {
        let m = mesh_of_node[&inst.node];
        let original = w.doc["meshes"][m]["primitives"][inst.primitive].clone();
        // The instance's triangles by page (one part unless paged), page-local UVs.
        let parts: Vec<(usize, std::borrow::Cow<LaidOut>)> = if remap && pages > 1 {
            split_by_page(layout, lo)
                .into_iter()
                .map(|(p, l)| (p, std::borrow::Cow::Owned(l)))
                .collect()
        } else {
            vec![(0, std::borrow::Cow::Borrowed(lo))]
        };
        for (k, (page, lo)) in parts.iter().enumerate() {
            let mut prim = original.clone();
            if remap {
                remap_primitive(&mut w, &mut prim, lo, &inst.name)?;
            }
            if let Some(values) = lm.vertex_irradiance.as_ref().and_then(|v| v.get(ii)) {
                // Per new vertex: its input vertex's value.
                let bytes: Vec<u8> = lo
                    .xref
                    .iter()
                    .flat_map(|&x| values.get(x as usize).copied().unwrap_or([0.0; 3]))
                    .flat_map(|x| x.to_le_bytes())
                    .collect();
                let view = w.view(&bytes, Some(12), Some(34962));
                let acc = json!({"bufferView": view, "componentType": 5126, "count": lo.xref.len(), "type": "VEC3"});
                let a = w.push("accessors", acc);
                if !prim["attributes"].is_object() {
                    prim["attributes"] = json!({});
                }
                prim["attributes"]["_IRRADIANCE"] = json!(a);
            }
            if lit {
                let own = prim
                    .get("material")
                    .and_then(Value::as_u64)
                    .map(|m| m as usize);
                let mat = match material_on_page.get(&(own, *page)) {
                    Some(&mat) => mat,
                    None => {
                        // The material itself on the first page it is lit on, a copy on
                        // further pages; glTF's default material made explicit to carry
                        // the lightmap.
                        let taken = material_on_page.keys().any(|&(o, _)| o == own);
                        let mat = match own {
                            Some(o) if !taken => o,
                            Some(o) => {
                                let mut copy = w.doc["materials"][o].clone();
                                let name = copy
                                    .get("name")
                                    .and_then(Value::as_str)
                                    .unwrap_or("material")
                                    .to_string();
                                copy["name"] = json!(format!("{name} (lightmap page {page})"));
                                w.push("materials", copy)
                            }
                            None => w.push(
                                "materials",
                                json!({"name": if pages > 1 {
                                    format!("radiosity default material (lightmap page {page})")
                                } else {
                                    "radiosity default material".to_string()
                                }}),
                            ),
                        };
                        material_on_page.insert((own, *page), mat);
                        mat
                    }
                };
                prim["material"] = json!(mat);
            }
            if k == 0 {
                w.doc["meshes"][m]["primitives"][inst.primitive] = prim;
            } else {
                let bad = w.bad(format!("{}: mesh {m} has no primitives", inst.name));
                w.doc["meshes"][m]["primitives"]
                    .as_array_mut()
                    .ok_or(bad)?
                    .push(prim);
            }
        }
    }
    for (&(_, page), &m) in &material_on_page {
        let mat = &mut w.doc["materials"][m];
        if !mat.get("extras").is_some_and(Value::is_object) {
            mat["extras"] = json!({});
        }
        mat["extras"]["radiosity_lightmap"] = descriptions[page].clone();
    }
    if !w.doc.get("extras").is_some_and(Value::is_object) {
        w.doc["extras"] = json!({});
    }
    w.doc["extras"]["radiosity"] = json!({
        "exposure_scale": viewer_exposure(lm.scale),
    });
    if let Some(d) = descriptions.first() {
        let r = &mut w.doc["extras"]["radiosity"];
        r["lightmap"] = d.clone();
        r["width"] = json!(layout.width);
        r["height"] = json!(layout.page_height());
        r["hdr"] = json!(lm.exr_names.first().cloned().unwrap_or_default());
        r["kept_input_uvs"] = json!(layout.kept_input_uvs);
        if pages > 1 {
            r["pages"] = json!(descriptions
                .iter()
                .zip(&lm.exr_names)
                .map(|(d, hdr)| json!({"index": d["index"], "hdr": hdr}))
                .collect::<Vec<_>>());
        }
    }
    if lm.vertex_irradiance.is_some() {
        w.doc["extras"]["radiosity"]["vertex_irradiance"] = json!({
            "attribute": "_IRRADIANCE", "quantity": "irradiance", "unit": lm.unit,
        });
    }
    if let Some(c) = &lm.camera {
        w.doc["extras"]["radiosity"]["camera"] = c.clone();
    }
    collect_garbage(&mut w);
    Ok((w.doc, w.bin))
}

/// `lo`'s triangles grouped by the page they lie on (pages in order, those with triangles
/// only), each group with its own vertices (input vertex `xref`s) and page-local UVs.
fn split_by_page(layout: &Layout, lo: &LaidOut) -> Vec<(usize, LaidOut)> {
    let pages = layout.pages.max(1) as usize;
    let mut parts: Vec<Option<(LaidOut, Vec<u32>)>> = (0..pages).map(|_| None).collect();
    for t in 0..lo.indices.len() / 3 {
        let p = layout.page_of(lo, t) as usize;
        let (part, new_of) = parts[p].get_or_insert_with(|| {
            (
                LaidOut {
                    xref: Vec::new(),
                    uv: Vec::new(),
                    indices: Vec::new(),
                },
                vec![u32::MAX; lo.xref.len()],
            )
        });
        for k in 0..3 {
            let v = lo.indices[3 * t + k] as usize;
            if new_of[v] == u32::MAX {
                new_of[v] = part.xref.len() as u32;
                part.xref.push(lo.xref[v]);
                part.uv.push(crate::bake::layout::page_uv(
                    lo.uv[v],
                    p as u32,
                    pages as u32,
                ));
            }
            part.indices.push(new_of[v]);
        }
    }
    parts
        .into_iter()
        .enumerate()
        .filter_map(|(p, part)| part.map(|(l, _)| (p, l)))
        .collect()
}

/// Rewrites `prim` over `lo`'s vertices: every attribute (and morph target attribute) gathered
/// per new vertex from its input vertex, TEXCOORD_1 from `lo.uv`, the indices `lo`'s.
fn remap_primitive(w: &mut Writer, prim: &mut Value, lo: &LaidOut, at: &str) -> Result<()> {
    let mut attrs = serde_json::Map::new();
    if let Some(a) = prim["attributes"].as_object() {
        for (name, acc) in a.clone() {
            if name == "TEXCOORD_1" {
                continue;
            }
            let acc = acc
                .as_u64()
                .ok_or_else(|| w.bad(format!("{at}: attribute {name} is not an accessor index")))?;
            attrs.insert(name, json!(w.gather(acc as usize, &lo.xref, at)?));
        }
    }
    let uv: Vec<u8> = lo
        .uv
        .iter()
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let (mut ulo, mut uhi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for p in &lo.uv {
        for c in 0..2 {
            ulo[c] = ulo[c].min(p[c]);
            uhi[c] = uhi[c].max(p[c]);
        }
    }
    let view = w.view(&uv, Some(8), Some(34962));
    let mut acc =
        json!({"bufferView": view, "componentType": 5126, "count": lo.uv.len(), "type": "VEC2"});
    if !lo.uv.is_empty() {
        acc["min"] = json!(ulo);
        acc["max"] = json!(uhi);
    }
    let uv1 = w.push("accessors", acc);
    attrs.insert("TEXCOORD_1".into(), json!(uv1));
    // TEXCOORD sets must be numbered from 0 without gaps: a primitive without TEXCOORD_0
    // gets the lightmap UVs there too (its material reads no texture).
    attrs.entry("TEXCOORD_0").or_insert(json!(uv1));
    prim["attributes"] = Value::Object(attrs);
    if let Some(targets) = prim.get("targets").and_then(Value::as_array).cloned() {
        let mut new_targets = Vec::new();
        for t in targets {
            let mut nt = serde_json::Map::new();
            if let Some(t) = t.as_object() {
                for (name, acc) in t {
                    let acc = acc.as_u64().unwrap_or(u64::MAX) as usize;
                    nt.insert(name.clone(), json!(w.gather(acc, &lo.xref, at)?));
                }
            }
            new_targets.push(Value::Object(nt));
        }
        prim["targets"] = json!(new_targets);
    }
    let wide = lo.xref.len() >= 65535;
    let bytes: Vec<u8> = if wide {
        lo.indices.iter().flat_map(|i| i.to_le_bytes()).collect()
    } else {
        lo.indices
            .iter()
            .flat_map(|&i| (i as u16).to_le_bytes())
            .collect()
    };
    let view = w.view(&bytes, None, Some(34963));
    let acc = json!({"bufferView": view, "componentType": if wide { 5125 } else { 5123 }, "count": lo.indices.len(), "type": "SCALAR"});
    prim["indices"] = json!(w.push("accessors", acc));
    Ok(())
}

/// A document and its one binary chunk as GLB bytes (`file` names the input in errors).
pub(crate) fn glb(mut doc: Value, mut bin: Vec<u8>, file: &str) -> Result<Vec<u8>> {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    doc["buffers"] = json!([{"byteLength": bin.len()}]);
    let json = serde_json::to_vec(&doc).map_err(|e| Error::Output {
        path: file.to_string(),
        message: format!("glTF JSON encoding failed: {e}"),
    })?;
    super::gltf::glb_container(json, bin).map_err(|total| Error::Output {
        path: file.to_string(),
        message: format!(
            "the lightmapped glTF would be {total} bytes, more than the 4 GiB a binary glTF can hold; give a larger --texel-size"
        ),
    })
}

/// Extensions whose references to accessors and buffer views [`collect_garbage`] knows (or
/// which hold none): with any other in `extensionsUsed` nothing is removed.
const KNOWN_EXTENSIONS: &[&str] = &[
    "KHR_materials_emissive_strength",
    "KHR_materials_unlit",
    "KHR_materials_transmission",
    "KHR_materials_ior",
    "KHR_materials_volume",
    "KHR_materials_specular",
    "KHR_materials_clearcoat",
    "KHR_materials_sheen",
    "KHR_materials_iridescence",
    "KHR_materials_anisotropy",
    "KHR_materials_dispersion",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_materials_variants",
    "KHR_texture_transform",
    "KHR_texture_basisu",
    "EXT_texture_webp",
    "KHR_lights_punctual",
    "KHR_mesh_quantization",
    "EXT_mesh_gpu_instancing",
];

/// Every accessor reference the document makes, as mutable slots: primitives' attributes,
/// indices and morph targets, skins' inverse bind matrices, animation samplers, and
/// EXT_mesh_gpu_instancing attributes.
fn accessor_slots(doc: &mut Value) -> Vec<&mut Value> {
    let mut slots = Vec::new();
    let Some(root) = doc.as_object_mut() else {
        return slots;
    };
    for (key, v) in root.iter_mut() {
        let Some(items) = v.as_array_mut() else {
            continue;
        };
        for item in items {
            match key.as_str() {
                "meshes" => {
                    if let Some(prims) = item.get_mut("primitives").and_then(Value::as_array_mut) {
                        for p in prims {
                            let Some(p) = p.as_object_mut() else { continue };
                            for (k, v) in p.iter_mut() {
                                match k.as_str() {
                                    "attributes" => slots.extend(
                                        v.as_object_mut().into_iter().flat_map(|o| o.values_mut()),
                                    ),
                                    "indices" => slots.push(v),
                                    "targets" => {
                                        for t in v.as_array_mut().into_iter().flatten() {
                                            slots.extend(
                                                t.as_object_mut()
                                                    .into_iter()
                                                    .flat_map(|o| o.values_mut()),
                                            );
                                        }
                                    }
                                    _ => {}
                                }
                            }
                        }
                    }
                }
                "skins" => slots.extend(item.get_mut("inverseBindMatrices")),
                "animations" => {
                    for s in item
                        .get_mut("samplers")
                        .and_then(Value::as_array_mut)
                        .into_iter()
                        .flatten()
                    {
                        if let Some(s) = s.as_object_mut() {
                            for (k, v) in s.iter_mut() {
                                if k == "input" || k == "output" {
                                    slots.push(v);
                                }
                            }
                        }
                    }
                }
                "nodes" => {
                    if let Some(a) = item
                        .pointer_mut("/extensions/EXT_mesh_gpu_instancing/attributes")
                        .and_then(Value::as_object_mut)
                    {
                        slots.extend(a.values_mut());
                    }
                }
                _ => {}
            }
        }
    }
    slots
}

/// Every `"bufferView": N` anywhere in the document (accessors, sparse accessors, images,
/// and extensions such as Draco's).
fn view_slots(v: &mut Value, out: &mut Vec<*mut Value>) {
    match v {
        Value::Object(o) => {
            for (k, x) in o.iter_mut() {
                if k == "bufferView" && x.is_u64() {
                    out.push(x as *mut Value);
                } else {
                    view_slots(x, out);
                }
            }
        }
        Value::Array(a) => a.iter_mut().for_each(|x| view_slots(x, out)),
        _ => {}
    }
}

/// Drops the accessors no longer referenced (the rewritten primitives' old attributes) and
/// the buffer views and bytes no longer referenced, renumbering the references. Skipped
/// when the document uses an extension outside [`KNOWN_EXTENSIONS`] (it might reference
/// accessors in a way not known here).
fn collect_garbage(w: &mut Writer) {
    if !only_known_extensions(&w.doc) {
        return;
    }
    // Accessors.
    drop_unreferenced(&mut w.doc, "accessors", accessor_slots);
    // Buffer views and their bytes.
    let views: Vec<Value> = w.doc["bufferViews"].as_array().cloned().unwrap_or_default();
    let mut slots = Vec::new();
    view_slots(&mut w.doc, &mut slots);
    let mut keep = vec![false; views.len()];
    for &s in &slots {
        // SAFETY: the pointers come from `view_slots` on `w.doc`, which is not touched
        // between collecting and using them.
        let i = unsafe { (*s).as_u64().unwrap() } as usize;
        if i < keep.len() {
            keep[i] = true;
        }
    }
    let mut new_index = vec![u64::MAX; views.len()];
    let mut bin = Vec::with_capacity(w.bin.len());
    let mut new_views = Vec::new();
    for (i, v) in views.iter().enumerate() {
        if !keep[i] {
            continue;
        }
        while bin.len() % 8 != 0 {
            bin.push(0);
        }
        let off = v["byteOffset"].as_u64().unwrap_or(0) as usize;
        let len = v["byteLength"].as_u64().unwrap_or(0) as usize;
        let mut nv = v.clone();
        nv["byteOffset"] = json!(bin.len());
        bin.extend_from_slice(w.bin.get(off..off + len).unwrap_or(&[]));
        new_index[i] = new_views.len() as u64;
        new_views.push(nv);
    }
    for &s in &slots {
        // SAFETY: as above.
        unsafe {
            let i = (*s).as_u64().unwrap() as usize;
            if i < new_index.len() {
                *s = json!(new_index[i]);
            }
        }
    }
    w.doc["bufferViews"] = json!(new_views);
    w.bin = bin;
}

/// The texture references of `doc` that [`drop_unused_textures`] renumbers: every
/// `{"index": T, ...}` under a material key ending in `Texture` (the core's and the material
/// extensions' texture infos), the materials' `extras.radiosity_lightmap` and
/// `extras.radiosity_unlit`, and the root's `extras.radiosity.lightmap` and `.unlit`.
fn texture_slots(doc: &mut Value) -> Vec<&mut Value> {
    fn walk<'a>(v: &'a mut Value, out: &mut Vec<&'a mut Value>) {
        match v {
            Value::Object(o) => {
                for (k, x) in o.iter_mut() {
                    let info = k.ends_with("Texture")
                        || k == "radiosity_lightmap"
                        || k == "radiosity_unlit";
                    if info && x.get("index").is_some_and(Value::is_u64) {
                        out.push(x.get_mut("index").unwrap());
                    } else {
                        walk(x, out);
                    }
                }
            }
            Value::Array(a) => a.iter_mut().for_each(|x| walk(x, out)),
            _ => {}
        }
    }
    let mut out = Vec::new();
    let Some(o) = doc.as_object_mut() else {
        return out;
    };
    for (k, v) in o.iter_mut() {
        match k.as_str() {
            "materials" => walk(v, &mut out),
            "extras" => {
                if let Some(r) = v.get_mut("radiosity").and_then(Value::as_object_mut) {
                    for (k, x) in r.iter_mut() {
                        if (k == "lightmap" || k == "unlit")
                            && x.get("index").is_some_and(Value::is_u64)
                        {
                            out.push(x.get_mut("index").unwrap());
                        }
                    }
                }
            }
            _ => {}
        }
    }
    out
}

/// Whether every extension the document uses is in [`KNOWN_EXTENSIONS`] (where one is not, it
/// might reference accessors, views or textures in a way not known here, and nothing is
/// collected).
fn only_known_extensions(doc: &Value) -> bool {
    doc["extensionsUsed"].as_array().is_none_or(|a| {
        a.iter()
            .all(|e| e.as_str().is_none_or(|e| KNOWN_EXTENSIONS.contains(&e)))
    })
}

/// Drops the elements of the array `doc[key]` that no reference `slots(doc)` gives points to,
/// and renumbers the references.
fn drop_unreferenced(doc: &mut Value, key: &str, slots: fn(&mut Value) -> Vec<&mut Value>) {
    let n = doc[key].as_array().map_or(0, Vec::len);
    if n == 0 {
        return;
    }
    let mut keep = vec![false; n];
    for s in slots(doc) {
        if let Some(i) = s.as_u64().filter(|&i| (i as usize) < n) {
            keep[i as usize] = true;
        }
    }
    let mut new_index = vec![u64::MAX; n];
    let mut k = 0;
    for (i, &kept) in keep.iter().enumerate() {
        if kept {
            new_index[i] = k;
            k += 1;
        }
    }
    for s in slots(doc) {
        if let Some(i) = s.as_u64().filter(|&i| (i as usize) < n) {
            *s = json!(new_index[i as usize]);
        }
    }
    if let Some(a) = doc.get_mut(key).and_then(Value::as_array_mut) {
        let mut i = 0;
        a.retain(|_| {
            i += 1;
            keep[i - 1]
        });
    }
}

/// The image references of the textures: each `source`, and the `source` of a texture's
/// extensions (KHR_texture_basisu, EXT_texture_webp).
fn image_slots(doc: &mut Value) -> Vec<&mut Value> {
    let mut out = Vec::new();
    for t in doc["textures"].as_array_mut().into_iter().flatten() {
        let Some(t) = t.as_object_mut() else { continue };
        for (k, v) in t.iter_mut() {
            match k.as_str() {
                "source" => out.push(v),
                "extensions" => {
                    for (_, e) in v.as_object_mut().into_iter().flatten() {
                        if let Some(s) = e.get_mut("source") {
                            out.push(s);
                        }
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// Drops the textures no material (nor the radiosity extras) references any more, then the
/// images and samplers no texture references, then their buffer views and bytes
/// (renumbering every reference): the unlit fallback replaces the lit materials, and the
/// originals' textures would otherwise stay in the file unused. Skipped, as the accessor and
/// buffer view collection is, when the document uses an extension outside
/// [`KNOWN_EXTENSIONS`].
pub(crate) fn drop_unused_textures(doc: &mut Value, bin: &mut Vec<u8>, file: &str) {
    if !only_known_extensions(doc) {
        return;
    }
    drop_unreferenced(doc, "textures", texture_slots);
    drop_unreferenced(doc, "images", image_slots);
    drop_unreferenced(doc, "samplers", |doc| {
        doc["textures"]
            .as_array_mut()
            .into_iter()
            .flatten()
            .filter_map(|t| t.get_mut("sampler"))
            .collect()
    });
    let mut w = Writer {
        doc: std::mem::take(doc),
        bin: std::mem::take(bin),
        file,
    };
    collect_garbage(&mut w);
    *doc = w.doc;
    *bin = w.bin;
}
