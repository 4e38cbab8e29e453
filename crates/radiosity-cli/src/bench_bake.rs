//! `radiosity bench bake`: lightmap bakes of glTF scenes (made on the fly from OBJ data sets)
//! at several texel sizes, timed, and their error at a deterministic sample of baked texels
//! against a high-count path-traced reference (`path_traced_irradiance`, independent of the
//! radiosity solution; traced over each texel's footprint points where the bake supersamples,
//! at the sample point for the lookups there), and at random visible surface points; then the time the path tracer alone would need per texel for the same
//! lightmap at the same error (error ~ 1/sqrt(paths), measured at `--paths`). Speed is
//! reported, never asserted.

use anyhow::{bail, Context as _, Result};
use glam::DVec3;
use radiosity::bake::{self, LightmapSettings};
use radiosity::render::gather::path_traced_irradiance;
use radiosity::render::meter::luminance;
use radiosity::settings::Settings;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `radiosity bench bake`.
#[derive(clap::Args)]
pub struct BakeArgs {
    /// Scenes: `sponza` and `sibenik` (the data sets in ../shared/scenes with the README's
    /// light setups in scenes/), or `FILE[+FILE...]` (merged); each is written as a glTF into
    /// a temporary folder, loaded back, solved and baked.
    #[arg(long, value_delimiter = ',', default_value = "sponza,sibenik")]
    pub scenes: Vec<String>,
    /// Texel sizes in metres, one row each.
    #[arg(long, value_delimiter = ',', default_value = "4,2")]
    pub texel_sizes: Vec<f64>,
    /// Paths per texel of the reference (two independent halves of half as many each).
    #[arg(long, default_value_t = 16384)]
    pub reference_paths: u32,
    /// Paths per texel of the timed path-tracer run whose error is projected.
    #[arg(long, default_value_t = 256)]
    pub paths: u32,
    /// Baked texels compared per row (evenly spread over the page order).
    #[arg(long, default_value_t = 200)]
    pub samples: usize,
    /// Random visible surface points compared per row (uniform by area over the lightmapped
    /// triangles, points inside objects left out): the page's bilinear lookup there against
    /// the reference, what an engine shows anywhere, not only at texel sample points (0: none).
    #[arg(long, default_value_t = 200)]
    pub surface_samples: usize,
    /// Folder of the data sets.
    #[arg(long, default_value = "../shared/scenes")]
    pub data: PathBuf,
    /// The bake's irradiance filter reach (`radiosity bake --bake-filter`; 0: every texel on
    /// its own); default: the bake's default.
    #[arg(long)]
    pub bake_filter: Option<f64>,
    /// The bake's texel supersampling (`radiosity bake --bake-supersample`); default: the
    /// bake's default.
    #[arg(long)]
    pub bake_supersample: Option<u32>,
    /// Also write the rows as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write, per row, the lightmapped glTF (`NAME-SIZEm.glb`, the bake's TEXCOORD_1
    /// and page) and the sampled texels with their reference values (`NAME-SIZEm.json`), so
    /// another baker can bake the same page and be measured on the same texels
    /// (`scripts/cycles_bake.py` does it with Blender's Cycles).
    #[arg(long)]
    pub dump: Option<PathBuf>,
}

/// The files of a scene argument and its name.
fn scene_files(a: &BakeArgs, spec: &str) -> Result<(String, Vec<String>)> {
    let repo = |p: &str| -> String {
        // scenes/ of the repository: from the working directory, else from the build's.
        if Path::new(p).exists() {
            return p.to_string();
        }
        let alt = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p);
        alt.display().to_string()
    };
    let files = match spec {
        "sponza" => vec![
            a.data
                .join("dabrovic-sponza/sponza.obj")
                .display()
                .to_string(),
            repo("scenes/sponza-sky.obj"),
        ],
        "sibenik" => {
            let dir = a.data.join("sibenik");
            let mut objs: Vec<String> = std::fs::read_dir(&dir)
                .with_context(|| format!("{}", dir.display()))?
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "obj"))
                .map(|p| p.display().to_string())
                .collect();
            objs.sort();
            objs.push(repo("scenes/sibenik-nave-light.obj"));
            objs
        }
        s => s.split('+').map(str::to_string).collect(),
    };
    for f in &files {
        let builtin = radiosity::scene::builtin::builtin(f).is_ok();
        if !builtin && !Path::new(f).exists() {
            bail!("bench bake: scene file {f} not found (see --data)");
        }
    }
    let name = match spec {
        "sponza" | "sibenik" => spec.to_string(),
        _ => Path::new(&files[0])
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned()),
    };
    Ok((name, files))
}

/// RMS of the relative luminance errors of `got` against `want`, each divided by the larger of
/// the reference and `floor`.
fn rms_rel(got: &[f64], want: &[f64], floor: f64) -> f64 {
    let s: f64 = got
        .iter()
        .zip(want)
        .map(|(g, w)| ((g - w) / w.max(floor)).powi(2))
        .sum();
    (s / got.len().max(1) as f64).sqrt()
}

/// An error with the reference's own noise taken out (in quadrature), where it is smaller.
fn net(e: f64, reference: f64) -> f64 {
    if e > reference {
        (e * e - reference * reference).sqrt()
    } else {
        e
    }
}

/// The noise of a reference that is the mean of the halves `r1` and `r2`: RMS of their
/// relative difference (each over max(reference, `floor`)) over two.
fn halves_noise(r1: &[f64], r2: &[f64], reference: &[f64], floor: f64) -> f64 {
    0.5 * (r1
        .iter()
        .zip(r2)
        .zip(reference)
        .map(|((a, b), w)| ((a - b) / w.max(floor)).powi(2))
        .sum::<f64>()
        / reference.len().max(1) as f64)
        .sqrt()
}

/// The median of the relative errors |got - want| / max(want, `floor`).
fn median_rel(got: impl Iterator<Item = f64>, want: impl Iterator<Item = f64>, floor: f64) -> f64 {
    let mut e: Vec<f64> = got
        .zip(want)
        .map(|(g, w)| ((g - w) / w.max(floor)).abs())
        .collect();
    e.sort_by(f64::total_cmp);
    e.get(e.len() / 2).copied().unwrap_or(0.0)
}

/// The lookup error at `a.surface_samples` random visible surface points: uniform by area over
/// the lightmapped triangles (seeded, so every row and bake sees the same points for the same
/// layout's triangles), a point left out when most of 16 cosine rays from it meet back faces
/// (inside an object, where no engine shows it). Returns the RMS relative error of the page's
/// bilinear lookup against a reference of `half` + `half` paths, the reference's own noise
/// (RMS) and the median relative error.
fn surface_lookup_error(
    view: &radiosity::render::SceneView,
    input: &radiosity::scene::gltf::BakeInput,
    layout: &bake::Layout,
    map: &bake::Lightmap,
    a: &BakeArgs,
    half: u32,
) -> (f64, f64, f64) {
    let n = a.surface_samples;
    if n == 0 {
        return (0.0, 0.0, 0.0);
    }
    let points: Vec<(DVec3, DVec3, f64)> =
        bake::texels::visible_surface_points(&input.instances, layout, view, n, 0x5eed_0007)
            .into_iter()
            .map(|(x, nrm, uv)| (x, nrm, luminance(map.lookup(uv))))
            .collect();
    let trace = |seed: u64| -> Vec<f64> {
        points
            .par_iter()
            .enumerate()
            .map(|(i, &(x, nrm, _))| luminance(path_traced_irradiance(view, x, nrm, half, seed, i)))
            .collect()
    };
    let (r1, r2) = (trace(3001), trace(3002));
    let reference: Vec<f64> = r1.iter().zip(&r2).map(|(a, b)| 0.5 * (a + b)).collect();
    let floor = 0.1 * reference.iter().sum::<f64>() / points.len().max(1) as f64;
    let got: Vec<f64> = points.iter().map(|p| p.2).collect();
    (
        rms_rel(&got, &reference, floor),
        halves_noise(&r1, &r2, &reference, floor),
        median_rel(got.iter().copied(), reference.iter().copied(), floor),
    )
}

/// The sampled texels of a row and their reference, for `--dump`.
struct DumpTexels<'a> {
    /// The sampled texels' indices in the page.
    index: &'a [usize],
    /// The sample points (after push-out) and normals the reference was traced at.
    points: &'a [(DVec3, DVec3)],
    reference: (&'a [f64], &'a [f64]),
    floor: f64,
    bake_s: f64,
}

/// Writes a row's lightmapped glTF and its sampled texels (`--dump`).
fn dump_row(
    dir: &Path,
    stem: &str,
    input: &radiosity::scene::gltf::BakeInput,
    layout: &bake::Layout,
    map: &bake::Lightmap,
    d: &DumpTexels,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    let info = radiosity::export::lightmap::LightmapInfo {
        // (The bench's layouts are one page: no --lightmap-size with its texel sizes.)
        pngs: vec![radiosity::export::image::png_rgb8(
            &radiosity::export::lightmap::encode_srgb8(&map.irradiance, 1.0),
            map.width,
            map.height,
            "lightmap",
        )?],
        vertex_irradiance: None,
        scale: 1.0,
        unit: "W/m^2".into(),
        exr_names: vec![format!("{stem}-lightmap.exr")],
        camera: None,
    };
    let glb = radiosity::export::lightmap::lightmapped_glb(input, layout, &info)?;
    radiosity::export::write_atomic(&dir.join(format!("{stem}.glb")), &glb)?;
    let samples: Vec<serde_json::Value> = d
        .index
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            serde_json::json!({
                "x": i % map.width as usize,
                "y": i / map.width as usize,
                "point": d.points[k].0.to_array(),
                "normal": d.points[k].1.to_array(),
                "reference": [d.reference.0[k], d.reference.1[k]],
                "lightmap": luminance(map.irradiance[i]),
                "gathered": luminance(map.gathered[i]),
            })
        })
        .collect();
    let json = serde_json::json!({
        "width": map.width,
        "height": map.height,
        "texels": map.stats.texels,
        "bake_s": d.bake_s,
        "threads": rayon::current_num_threads(),
        "floor": d.floor,
        "note": "x, y: texel column and row from the top (glTF v down); values: luminance of E in W/m^2; reference: the two path-traced halves",
        "samples": samples,
    });
    radiosity::export::write_atomic(
        &dir.join(format!("{stem}.json")),
        &serde_json::to_vec_pretty(&json)?,
    )?;
    Ok(())
}

/// One row of the table.
struct Row {
    scene: String,
    triangles: usize,
    solve_s: f64,
    texel_size: f64,
    width: u32,
    height: u32,
    texels: usize,
    utilization: f64,
    bake_s: f64,
    gather_s: f64,
    texels_per_s: f64,
    gather_rays_per_texel: f64,
    shadow_rays_per_texel: f64,
    samples: usize,
    reference_paths: u32,
    reference_rms: f64,
    bake_rms: f64,
    bake_rms_net: f64,
    gather_rms: f64,
    gather_rms_net: f64,
    lookup_rms: f64,
    surface_lookup_rms: f64,
    surface_reference_rms: f64,
    surface_median: f64,
    centred: usize,
    centred_rms: (f64, f64, f64),
    off_centre_rms: (f64, f64, f64),
    paths: u32,
    path_rms: f64,
    path_rms_net: f64,
    path_s_per_texel: f64,
    matching_paths: f64,
    path_tracer_s: f64,
    ratio: f64,
    matching_paths_gather: f64,
    path_tracer_gather_s: f64,
    ratio_gather: f64,
}

impl Row {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "scene": self.scene,
            "triangles": self.triangles,
            "solve_s": self.solve_s,
            "texel_size": self.texel_size,
            "width": self.width,
            "height": self.height,
            "texels": self.texels,
            "utilization": self.utilization,
            "bake_s": self.bake_s,
            "gather_s": self.gather_s,
            "texels_per_s": self.texels_per_s,
            "gather_rays_per_texel": self.gather_rays_per_texel,
            "shadow_rays_per_texel": self.shadow_rays_per_texel,
            "samples": self.samples,
            "reference_paths": self.reference_paths,
            "reference_rms": self.reference_rms,
            "bake_rms": self.bake_rms,
            "bake_rms_net": self.bake_rms_net,
            "gather_rms": self.gather_rms,
            "lookup_rms": self.lookup_rms,
            "surface_lookup_rms": self.surface_lookup_rms,
            "surface_reference_rms": self.surface_reference_rms,
            "surface_lookup_median": self.surface_median,
            "centred_texels": self.centred,
            "centred_lightmap_lookup_gather_rms": [self.centred_rms.0, self.centred_rms.1, self.centred_rms.2],
            "off_centre_lightmap_lookup_gather_rms": [self.off_centre_rms.0, self.off_centre_rms.1, self.off_centre_rms.2],
            "paths": self.paths,
            "path_rms": self.path_rms,
            "path_rms_net": self.path_rms_net,
            "path_s_per_texel": self.path_s_per_texel,
            "matching_paths": self.matching_paths,
            "path_tracer_s": self.path_tracer_s,
            "ratio": self.ratio,
            "gather_rms_net": self.gather_rms_net,
            "matching_paths_gather": self.matching_paths_gather,
            "path_tracer_gather_s": self.path_tracer_gather_s,
            "ratio_gather": self.ratio_gather,
        })
    }
}

/// Runs `radiosity bench bake`.
pub fn run(a: &BakeArgs) -> Result<()> {
    if a.samples == 0 || a.reference_paths < 4 || a.paths == 0 {
        bail!("bench bake: --samples, --paths and --reference-paths must be positive");
    }
    let tmp = crate::TempDir::new("radiosity-bench-bake")?;
    run_in(a, &tmp.0)
}

fn run_in(a: &BakeArgs, tmp: &Path) -> Result<()> {
    let settings = Settings::default();
    // The path tracer's view: no node gather (it reads only geometry, materials, emission).
    let mut view_settings = settings.clone();
    view_settings.render.sampling.node_gather_rays = 0;
    let half = a.reference_paths / 2;
    println!(
        "radiosity bench bake: {} threads; solve: default settings (hierarchical); bake: default lightmap settings but the texel size (accuracy {}, at most {} gather rays); {} texels per row against a path-traced reference of {} paths ({} + {}, two seeds); path tracer timed at {} paths\n",
        rayon::current_num_threads(),
        LightmapSettings::default().accuracy,
        LightmapSettings::default().max_gather_rays,
        a.samples,
        2 * half,
        half,
        half,
        a.paths
    );
    let mut rows = Vec::new();
    for spec in &a.scenes {
        let (name, files) = scene_files(a, spec)?;
        let (scene, _) = radiosity::load(&files)?;
        let glb = tmp.join(format!("{name}.glb"));
        radiosity::export::scene_gltf::write_scene_glb(&glb, &scene)?;
        drop(scene);
        let (scene, _) = radiosity::load(&[glb.display().to_string()])?;
        let input = radiosity::scene::gltf::load_bake_input(&glb)?;
        let triangles: usize = input.instances.iter().map(|i| i.triangle_count()).sum();
        let t = Instant::now();
        let solved = radiosity::Solved::solve(scene, &settings, &|_| {})?;
        let solve_s = t.elapsed().as_secs_f64();
        eprintln!("{name}: {triangles} triangles, solved in {solve_s:.1}s");
        let view = solved.view(&view_settings);
        for &size in &a.texel_sizes {
            let lm = LightmapSettings {
                texel_size: Some(size),
                filter: a.bake_filter,
                supersample: a
                    .bake_supersample
                    .unwrap_or(LightmapSettings::default().supersample),
                ..LightmapSettings::default()
            };
            let gather_start = std::sync::Mutex::new((None::<Instant>, 0.0f64));
            let t = Instant::now();
            let (layout, map, _) = solved.bake_lightmap(&input, &lm, &|stage, done, _| {
                if done == 0 {
                    let mut g = gather_start.lock().unwrap();
                    match stage {
                        "bake" => g.0 = Some(Instant::now()),
                        "stitch" => g.1 = g.0.map_or(0.0, |s| s.elapsed().as_secs_f64()),
                        _ => {}
                    }
                }
            })?;
            let bake_s = t.elapsed().as_secs_f64();
            let gather_s = gather_start.lock().unwrap().1;
            let s = &map.stats;
            eprintln!(
                "{name} @ {size} m: {} x {}, {} texels baked in {bake_s:.1}s; references...",
                map.width, map.height, s.texels
            );
            // The compared texels: evenly spread over the page order, at the points the bake
            // measured (pushed out of nearby geometry as the bake pushes them).
            let texels = bake::texels::rasterize(&input.instances, &layout);
            let n = a.samples.min(texels.len());
            let pick = |k: usize| (2 * k + 1) * texels.len() / (2 * n);
            let picks: Vec<(DVec3, DVec3, f64)> = (0..n)
                .map(|k| {
                    let t = &texels[pick(k)];
                    let (x, _) = bake::push_out(&view, t);
                    (x, t.normal, luminance(map.irradiance[t.index as usize]))
                })
                .collect();
            // The same texels' gathered values before dilation and stitching (with the
            // neighbours' shared indirect light: the bake's own measurement).
            let gathered: Vec<f64> = (0..n)
                .map(|k| luminance(map.gathered[texels[pick(k)].index as usize]))
                .collect();
            // What an engine shows at each sample's surface point: the page's bilinear
            // lookup at its TEXCOORD_1 (the texel itself where the point is the texel's
            // centre; a blend of its neighbours where the centre lies off the triangle).
            let looked_up: Vec<f64> = (0..n)
                .map(|k| {
                    luminance(map.lookup(texels[pick(k)].lightmap_uv(&input.instances, &layout)))
                })
                .collect();
            let inside: Vec<bool> = (0..n).map(|k| texels[pick(k)].centre_inside).collect();
            // A supersampled texel holds its footprint's mean: the reference is traced from
            // the same footprint points the bake used (the paths shared out among them).
            let picked: Vec<bake::Texel> = (0..n).map(|k| texels[pick(k)]).collect();
            let footprints: Vec<Vec<(DVec3, DVec3)>> = if lm.supersample > 1 {
                bake::texels::footprints(&input.instances, &layout, &picked, lm.supersample)
                    .iter()
                    .zip(picked.iter().zip(&picks))
                    .map(|(f, (t, p))| bake::reachable(&view, t, p.0, f))
                    .collect()
            } else {
                vec![Vec::new(); n]
            };
            // `over_footprint` false: at the sample point alone (what a lookup there shows).
            let trace_at = |paths: u32, seed: u64, over_footprint: bool| -> Vec<f64> {
                picks
                    .par_iter()
                    .zip(&footprints)
                    .enumerate()
                    .map(|(i, (&(x, nrm, _), f))| {
                        if f.is_empty() || !over_footprint {
                            return luminance(path_traced_irradiance(
                                &view, x, nrm, paths, seed, i,
                            ));
                        }
                        let per = (paths / f.len() as u32).max(1);
                        let sum: DVec3 = f
                            .iter()
                            .enumerate()
                            .map(|(k, &(y, m))| {
                                path_traced_irradiance(&view, y, m, per, seed, 64 * i + k)
                            })
                            .sum();
                        luminance(sum / f.len() as f64)
                    })
                    .collect()
            };
            let trace = |paths: u32, seed: u64| trace_at(paths, seed, true);
            let r1 = trace(half, 1001);
            let r2 = trace(half, 1002);
            let reference: Vec<f64> = r1.iter().zip(&r2).map(|(a, b)| 0.5 * (a + b)).collect();
            // The lookups at the sample points against the light there (the same reference
            // where no texel was supersampled).
            let point_reference: Vec<f64> = if footprints.iter().any(|f| !f.is_empty()) {
                trace_at(half, 1003, false)
                    .iter()
                    .zip(trace_at(half, 1004, false))
                    .map(|(a, b)| 0.5 * (a + b))
                    .collect()
            } else {
                reference.clone()
            };
            let mean = reference.iter().sum::<f64>() / n.max(1) as f64;
            let floor = 0.1 * mean;
            // The reference's noise: the halves differ by twice the mean's error (in RMS).
            let reference_rms = halves_noise(&r1, &r2, &reference, floor);
            let baked: Vec<f64> = picks.iter().map(|p| p.2).collect();
            let bake_rms = rms_rel(&baked, &reference, floor);
            let gather_rms = rms_rel(&gathered, &reference, floor);
            let lookup_rms = rms_rel(&looked_up, &point_reference, floor);
            let part = |v: &[f64], want: bool, reference: &[f64]| {
                let pick: Vec<usize> = (0..n).filter(|&k| inside[k] == want).collect();
                let a: Vec<f64> = pick.iter().map(|&k| v[k]).collect();
                let b: Vec<f64> = pick.iter().map(|&k| reference[k]).collect();
                (pick.len(), rms_rel(&a, &b, floor))
            };
            // The same three errors over the texels whose centre lies on their triangle
            // and over the rest (conservatively rasterized: their centre off the triangle,
            // their sample point its nearest point, their lookup a blend with neighbours).
            let split = [true, false].map(|want| {
                let (m, texel) = part(&baked, want, &reference);
                (
                    m,
                    texel,
                    part(&looked_up, want, &point_reference).1,
                    part(&gathered, want, &reference).1,
                )
            });
            // The median relative error of the lookups (RMS is led by the few worst).
            let median = |want: bool| {
                let of = |v: &[f64]| {
                    let v: Vec<f64> = (0..n)
                        .filter(|&k| inside[k] == want)
                        .map(|k| v[k])
                        .collect();
                    v.into_iter()
                };
                median_rel(of(&looked_up), of(&point_reference), floor)
            };
            eprintln!(
                "{name} @ {size} m: lightmap / lookup / gather error, {} texels centred on their triangle {:.2} / {:.2} / {:.2} % (lookup median {:.2} %), {} off it {:.2} / {:.2} / {:.2} % (lookup median {:.2} %)",
                split[0].0,
                100.0 * split[0].1,
                100.0 * split[0].2,
                100.0 * split[0].3,
                100.0 * median(true),
                split[1].0,
                100.0 * split[1].1,
                100.0 * split[1].2,
                100.0 * split[1].3,
                100.0 * median(false),
            );
            let surface = surface_lookup_error(&view, &input, &layout, &map, a, half);
            eprintln!(
                "{name} @ {size} m: lookup error at {} random visible surface points {:.2} % RMS (median {:.2} %; reference noise {:.2} %)",
                a.surface_samples,
                100.0 * surface.0,
                100.0 * surface.2,
                100.0 * surface.1
            );
            let t = Instant::now();
            let pt = trace(a.paths, 2001);
            let pt_s = t.elapsed().as_secs_f64();
            let path_rms = rms_rel(&pt, &reference, floor);
            let (bake_net, path_net) = (net(bake_rms, reference_rms), net(path_rms, reference_rms));
            let gather_net = net(gather_rms, reference_rms);
            // Paths are squared up to a stratified grid (side^2).
            let side = (a.paths as f64).sqrt().ceil();
            let used = side * side;
            let matching = used * (path_net / bake_net).powi(2);
            let per_texel = pt_s / n as f64;
            let path_tracer_s = per_texel * (matching / used) * s.texels as f64;
            let matching_gather = used * (path_net / gather_net).powi(2);
            let path_tracer_gather_s = per_texel * (matching_gather / used) * s.texels as f64;
            if let Some(dir) = &a.dump {
                dump_row(
                    dir,
                    &format!("{name}-{size}m"),
                    &input,
                    &layout,
                    &map,
                    &DumpTexels {
                        index: &(0..n)
                            .map(|k| texels[pick(k)].index as usize)
                            .collect::<Vec<_>>(),
                        points: &picks.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>(),
                        reference: (&r1, &r2),
                        floor,
                        bake_s,
                    },
                )?;
            }
            rows.push(Row {
                scene: name.clone(),
                triangles,
                solve_s,
                texel_size: size,
                width: map.width,
                height: map.height,
                texels: s.texels,
                utilization: layout.utilization,
                bake_s,
                gather_s,
                texels_per_s: s.texels as f64 / bake_s,
                gather_rays_per_texel: s.gather_rays as f64 / s.texels.max(1) as f64,
                shadow_rays_per_texel: s.shadow_rays as f64 / s.texels.max(1) as f64,
                samples: n,
                reference_paths: 2 * half,
                reference_rms,
                bake_rms,
                bake_rms_net: bake_net,
                gather_rms,
                gather_rms_net: gather_net,
                lookup_rms,
                surface_lookup_rms: surface.0,
                surface_reference_rms: surface.1,
                surface_median: surface.2,
                centred: split[0].0,
                centred_rms: (split[0].1, split[0].2, split[0].3),
                off_centre_rms: (split[1].1, split[1].2, split[1].3),
                paths: used as u32,
                path_rms,
                path_rms_net: path_net,
                path_s_per_texel: per_texel,
                matching_paths: matching,
                path_tracer_s,
                ratio: path_tracer_s / bake_s,
                matching_paths_gather: matching_gather,
                path_tracer_gather_s,
                ratio_gather: path_tracer_gather_s / bake_s,
            });
        }
    }
    println!("| scene | texel m | lightmap | texels baked | utilization | bake s (gather s) | texels/s | gather rays/texel | ref. noise | lightmap error | lookup error | surface lookup error | gather error | path tracer error at N | paths to match lightmap / gather | path tracer s lightmap / gather | ratio lightmap / gather |");
    println!(
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for r in &rows {
        println!(
            "| {} | {} | {} x {} | {} | {:.1} % | {:.1} ({:.1}) | {:.0} | {:.0} | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.2} % at {} | {:.0} / {:.0} | {:.1} / {:.1} | {:.3} / {:.2} |",
            r.scene,
            r.texel_size,
            r.width,
            r.height,
            r.texels,
            100.0 * r.utilization,
            r.bake_s,
            r.gather_s,
            r.texels_per_s,
            r.gather_rays_per_texel,
            100.0 * r.reference_rms,
            100.0 * r.bake_rms,
            100.0 * r.lookup_rms,
            100.0 * r.surface_lookup_rms,
            100.0 * r.gather_rms,
            100.0 * r.path_rms,
            r.paths,
            r.matching_paths,
            r.matching_paths_gather,
            r.path_tracer_s,
            r.path_tracer_gather_s,
            r.ratio,
            r.ratio_gather
        );
    }
    println!(
        "\nErrors: RMS over the sampled texels of (value - reference) / max(reference, 10 % of the sampled mean), luminance, against a reference traced over each texel's footprint where the bake supersamples (the same points), else at its sample point. Lightmap error: the page's texel (after dilation and seam stitching); lookup error: the page's bilinear lookup at the sample's surface point against a reference there, what an engine shows there (the texel itself where the texel's centre lies on its triangle, a blend with its neighbours where a conservatively rasterized texel's centre lies off it); surface lookup error: the same lookup at random visible surface points (uniform by area; `--surface-samples`), against their own reference; gather error: the bake's own measurement at the texel's sample point (before stitching). Both include the reference's noise; \"paths to match\" takes it out (in quadrature) of the errors and scales N by (path tracer error / bake error)^2; \"path tracer s\" is that many paths at every baked texel at the measured time per path (layout and stitching not counted for it); ratio = path tracer s / bake s."
    );
    if let Some(path) = &a.json {
        let json: Vec<serde_json::Value> = rows.iter().map(Row::json).collect();
        let text = serde_json::to_vec_pretty(&json)?;
        radiosity::export::write_atomic(path, &text)?;
    }
    Ok(())
}
