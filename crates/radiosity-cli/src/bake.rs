//! `radiosity bake`: solve a glTF scene, bake a lightmap over its own meshes by final gather,
//! and write the same glTF with TEXCOORD_1 and the lightmap (NAME.glb), the lightmap as HDR
//! (NAME-lightmap.exr, irradiance) and 8-bit sRGB with a stated scale (NAME-lightmap.png;
//! a paged lightmap, `--texel-size` with `--lightmap-size`, one of each per page:
//! NAME-lightmap-0.exr, ...),
//! the solve's report (NAME.json) and the bake's (NAME-bake.json); and the unlit fallback
//! (NAME-unlit.glb: the light baked into `KHR_materials_unlit` base colours, tone-mapped with
//! the viewer's starting exposure (and `--filmic`), for viewers without lightmap support; a
//! vertex-only bake writes it with the light in COLOR_0). A scene given without a glTF file
//! (the built-in `cornell-box`, the default; OBJ; Mitsuba) is written as one first, as
//! `radiosity scene --glb` writes it, and that glTF is baked.

use crate::args::{settings_from, RenderArgs};
use anyhow::{Context as _, Result};
use radiosity::bake::LightmapSettings;
use radiosity::export;
use radiosity::pipeline::{Event, Source};
use std::time::Instant;

/// Arguments of `radiosity bake`.
#[derive(clap::Args)]
pub struct BakeArgs {
    /// Scene and solver options, as for `radiosity render` (the image options are not used);
    /// the first .gltf/.glb among the scene files is the one lightmapped; a scene without
    /// one (a built-in scene, OBJ, Mitsuba) is written as a glTF and that is lightmapped.
    #[command(flatten)]
    pub render: RenderArgs,
    /// World size of a lightmap texel in metres (a fixed density; the page grows to fit,
    /// or with --lightmap-size as many pages of that size as needed). Without it, the highest
    /// density that fits --lightmap-size.
    #[arg(long, allow_negative_numbers = true)]
    pub texel_size: Option<f64>,
    /// Lightmap page size in texels [default: 1024]. With --texel-size: the size of every
    /// page, as many pages as the density needs (NAME-lightmap-P.png/.exr, P = 0, 1, ...).
    #[arg(long)]
    pub lightmap_size: Option<u32>,
    /// Empty texels around each chart (filled by dilation after the bake).
    #[arg(long, default_value_t = 2)]
    pub padding: u32,
    /// Target accuracy per texel (2 sigma, relative).
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    pub bake_accuracy: f64,
    /// Most gather rays per texel.
    #[arg(long, default_value_t = 4096)]
    pub bake_max_rays: u32,
    /// Reach of the irradiance filter with which neighbouring texels share their indirect
    /// light (smaller is more local and slower); 0: every texel on its own. Default: chosen
    /// from --bake-accuracy (0.45 at 2 %)
    #[arg(long)]
    pub bake_filter: Option<f64>,
    /// Texel supersampling: each texel's light (direct and gathered) averaged over an N x N grid of points
    /// of its footprint (so a texel across a shadow edge holds its lit share); 1: the
    /// texel's sample point alone
    #[arg(long, default_value_t = 4)]
    pub bake_supersample: u32,
    /// Unwrap even where the input has a valid TEXCOORD_1.
    #[arg(long)]
    pub unwrap: bool,
    /// What to bake: a lightmap, per-vertex irradiance on the input's own vertices (the
    /// attribute _IRRADIANCE), or both.
    #[arg(long, value_enum, default_value = "lightmap")]
    pub bake: BakeKind,
}

/// What `radiosity bake` writes into the glTF.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BakeKind {
    /// A lightmap on TEXCOORD_1.
    Lightmap,
    /// Irradiance per input vertex (_IRRADIANCE).
    Vertex,
    /// Both.
    Both,
}

/// Runs `radiosity bake`.
pub fn run(a: BakeArgs) -> Result<()> {
    let start = Instant::now();
    let settings = settings_from(&a.render)?;
    let lm = LightmapSettings {
        texel_size: a.texel_size,
        size: a.lightmap_size.unwrap_or(1024),
        paged: a.texel_size.is_some() && a.lightmap_size.is_some(),
        padding: a.padding,
        keep_uvs: !a.unwrap,
        accuracy: a.bake_accuracy,
        max_gather_rays: a.bake_max_rays,
        filter: a.bake_filter,
        supersample: a.bake_supersample,
        ..LightmapSettings::default()
    };
    lm.validate()
        .map_err(|e| anyhow::anyhow!(bake_flags(&e.to_string())))?;
    crate::refuse_inputs_in_the_way(&a.render.scene, &a.render.out)?;
    let progress = crate::progress::Progress::new();
    // A scene that is not glTF (a built-in one, OBJ, Mitsuba) is written as a glTF first
    // (`radiosity scene --glb`'s file) and that file is baked: NAME.glb is then the scene's
    // glTF with TEXCOORD_1 and the lightmap.
    let converted;
    let (gltf_path, scene_files) = match a.render.scene.iter().find(|s| {
        let l = s.to_ascii_lowercase();
        l.ends_with(".gltf") || l.ends_with(".glb")
    }) {
        Some(p) => (std::path::PathBuf::from(p), a.render.scene.clone()),
        None => {
            let (scene, warnings) = Source::parse_all(&a.render.scene).load()?;
            for w in warnings {
                progress.event(Event::Warning(w.0));
            }
            let (scene, warnings) = scene.validate()?;
            for w in warnings {
                progress.event(Event::Warning(w.0));
            }
            converted = crate::TempDir::new("radiosity-bake")?;
            let glb = converted.0.join(format!("{}.glb", scene.name));
            for w in export::scene_gltf::write_scene_glb(&glb, &scene)? {
                progress.event(Event::Warning(w.0));
            }
            let arg = glb.display().to_string();
            (glb, vec![arg])
        }
    };
    let mut source = Source::parse_all(&scene_files);
    if !a.render.luminaires.is_empty() {
        source = Source::WithLuminaires(Box::new(source), a.render.luminaires.clone());
    }
    let mut set = export::OutputSet::begin(&a.render.out)?;
    let (scene, warnings) = source.load()?;
    for w in warnings {
        progress.event(Event::Warning(w.0));
    }
    let input = radiosity::scene::gltf::load_bake_input(&gltf_path)?;
    for w in &input.warnings {
        progress.event(Event::Warning(w.0.clone()));
    }
    let solved = radiosity::Solved::solve(scene, &settings, &|e| progress.event(e))?;
    let t_bake = Instant::now();
    let lightmapped = a.bake != BakeKind::Vertex;
    let stage_progress = |stage: &'static str, done: u64, total: u64| {
        if done == 0 {
            progress.event(Event::Stage { name: stage, total });
        } else {
            progress.event(Event::Advance(done));
        }
    };
    let baked = if lightmapped {
        let (layout, lightmap, warnings) = solved.bake_lightmap(&input, &lm, &stage_progress)?;
        for w in warnings {
            progress.event(Event::Warning(w.0));
        }
        Some((layout, lightmap))
    } else {
        None
    };
    let vertex = if a.bake != BakeKind::Lightmap {
        let n: u64 = input
            .instances
            .iter()
            .map(|i| i.positions.len() as u64)
            .sum();
        stage_progress("vertices", 0, n);
        let v = solved.bake_vertices(&input, &lm, &|d| stage_progress("vertices", d, n))?;
        Some(v)
    } else {
        None
    };
    progress.finish();
    let bake_s = t_bake.elapsed().as_secs_f64();
    let name = solved.scene().name.clone();
    let unit = if settings.measure.photometric {
        "lx"
    } else {
        "W/m^2"
    };
    let scale = match &baked {
        Some((_, l)) => export::lightmap::srgb_scale(&l.irradiance, &l.covered),
        None => {
            let all: Vec<glam::DVec3> = vertex.iter().flatten().flatten().copied().collect();
            export::lightmap::srgb_scale(&all, &vec![true; all.len()])
        }
    };
    // One PNG and EXR per page: NAME-lightmap.png, or NAME-lightmap-P.png when paged.
    let pages = baked.as_ref().map_or(0, |(_, l)| l.pages);
    let page_name = |p: u32, ext: &str| {
        if pages > 1 {
            format!("{name}-lightmap-{p}.{ext}")
        } else {
            format!("{name}-lightmap.{ext}")
        }
    };
    let pngs = match &baked {
        Some((_, l)) => export::lightmap::page_pngs(
            l,
            &export::lightmap::encode_srgb8(&l.irradiance, scale),
            "lightmap",
        )?,
        None => Vec::new(),
    };
    let exr_names: Vec<String> = (0..pages).map(|p| page_name(p, "exr")).collect();
    let info = export::lightmap::LightmapInfo {
        pngs: pngs.clone(),
        vertex_irradiance: vertex.as_ref().map(|v| {
            v.iter()
                .map(|i| i.iter().map(|e| e.as_vec3().to_array()).collect())
                .collect()
        }),
        scale,
        unit: unit.into(),
        exr_names: exr_names.clone(),
        camera: solved
            .camera(&settings)
            .ok()
            .and_then(|c| serde_json::to_value(c).ok()),
    };
    let identity;
    let layout = match &baked {
        Some((l, _)) => l,
        None => {
            identity = radiosity::bake::Layout::identity(&input.instances);
            &identity
        }
    };
    let glb = export::lightmap::lightmapped_glb(&input, layout, &info)?;
    export::write_atomic(&set.stage(&format!("{name}.glb")), &glb)?;
    // The unlit fallback: the still's tone mapping at the viewer's starting exposure.
    let unlit_exposure = export::lightmap::viewer_exposure(scale);
    if let Some((layout, lightmap)) = &baked {
        let page = radiosity::bake::unlit::radiance(&input, layout, lightmap, lm.padding);
        let rgb =
            export::unlit::encode_srgb8(&page.radiance, unlit_exposure, settings.output.curve);
        let unlit = export::unlit::UnlitInfo {
            pngs: export::lightmap::page_pngs(lightmap, &rgb, "unlit texture")?,
            exposure_scale: unlit_exposure,
            curve: settings.output.curve,
            camera: info.camera.clone(),
        };
        let glb = export::unlit::unlit_glb(&input, layout, &unlit)?;
        export::write_atomic(&set.stage(&format!("{name}-unlit.glb")), &glb)?;
    } else if let Some(v) = &vertex {
        // A vertex bake's fallback: the light in COLOR_0 under unlit materials.
        let colours = radiosity::bake::unlit::vertex_colours(
            &input,
            v,
            unlit_exposure,
            settings.output.curve,
        );
        let glb = export::unlit::vertex_unlit_glb(
            &input,
            colours,
            unlit_exposure,
            settings.output.curve,
            info.camera.clone(),
        )?;
        export::write_atomic(&set.stage(&format!("{name}-unlit.glb")), &glb)?;
    }
    if let Some((_, lightmap)) = &baked {
        for (p, png) in pngs.iter().enumerate() {
            let p = p as u32;
            export::write_atomic(&set.stage(&page_name(p, "png")), png)?;
            let image = radiosity::Image {
                width: lightmap.width,
                height: lightmap.page_height(),
                pixels: lightmap
                    .page(&lightmap.irradiance, p)
                    .iter()
                    .map(|v| v.as_vec3().to_array())
                    .collect(),
            };
            export::image::write_exr(&set.stage(&page_name(p, "exr")), &image)?;
        }
    }
    export::report::write_report(&set.stage(&format!("{name}.json")), solved.report())?;
    let mut bake_report = serde_json::json!({
        "scene": name,
        "input": gltf_path.display().to_string(),
        "unit": unit,
        "settings": lm,
        "timings_s": {"solve": solved.report().timings_s.solve, "bake": bake_s, "total": start.elapsed().as_secs_f64()},
    });
    if let Some((layout, lightmap)) = &baked {
        let covered_share =
            lightmap.stats.texels as f64 / (lightmap.width as f64 * lightmap.height as f64);
        let r = &mut bake_report;
        r["width"] = serde_json::json!(lightmap.width);
        r["height"] = serde_json::json!(lightmap.page_height());
        r["pages"] = serde_json::json!(lightmap.pages);
        r["texels_per_metre"] = serde_json::json!(layout.texels_per_unit);
        r["charts"] = serde_json::json!(layout.charts);
        r["kept_input_uvs"] = serde_json::json!(layout.kept_input_uvs);
        r["utilization"] = serde_json::json!(layout.utilization);
        r["texels_baked_share"] = serde_json::json!(covered_share);
        r["png_scale"] = serde_json::json!(scale);
        r["unlit"] = serde_json::json!({
            "file": format!("{name}-unlit.glb"),
            "exposure_scale": unlit_exposure,
            "tone_curve": settings.output.curve,
        });
        r["stats"] = serde_json::json!(lightmap.stats);
    }
    if let Some(v) = &vertex {
        bake_report["vertices"] = serde_json::json!(v.iter().map(Vec::len).sum::<usize>());
        if baked.is_none() {
            bake_report["unlit"] = serde_json::json!({
                "file": format!("{name}-unlit.glb"),
                "attribute": "COLOR_0",
                "exposure_scale": unlit_exposure,
                "tone_curve": settings.output.curve,
            });
        }
    }
    let text = serde_json::to_vec_pretty(&bake_report).context("bake report")?;
    export::write_atomic(&set.stage(&format!("{name}-bake.json")), &text)?;
    let written = set.commit()?;
    if let Some((layout, lightmap)) = &baked {
        let s = &lightmap.stats;
        let paged = if lightmap.pages > 1 {
            format!("{} pages of ", lightmap.pages)
        } else {
            String::new()
        };
        eprintln!(
            "lightmap {paged}{} x {} ({:.0} % used by charts, {} texels baked, {} pushed out of geometry), {:.0} gather rays per texel; {} seam edges stitched (largest jump {:.2} % -> {:.2} %)",
            lightmap.width,
            lightmap.page_height(),
            100.0 * layout.utilization,
            s.texels,
            s.pushed_out,
            s.gather_rays as f64 / s.texels.max(1) as f64,
            s.seam_edges,
            100.0 * s.seam_jump_before,
            100.0 * s.seam_jump_after,
        );
    }
    if let Some(v) = &vertex {
        eprintln!(
            "{} vertices baked (attribute _IRRADIANCE)",
            v.iter().map(Vec::len).sum::<usize>()
        );
    }
    eprintln!(
        "bake {bake_s:.2}s, total {:.2}s",
        start.elapsed().as_secs_f64()
    );
    eprintln!("wrote:");
    for p in &written {
        say!("  {}", p.display());
    }
    Ok(())
}

/// Settings fields of the lightmap named as the flags that set them.
fn bake_flags(m: &str) -> String {
    m.replace("`lightmap.texel_size`", "--texel-size")
        .replace("`lightmap.size`", "--lightmap-size")
        .replace("`lightmap.padding`", "--padding")
        .replace("`lightmap.accuracy`", "--bake-accuracy")
        .replace("`lightmap.max_gather_rays`", "--bake-max-rays")
        .replace("`lightmap.filter`", "--bake-filter")
        .replace("`lightmap.supersample`", "--bake-supersample")
}
