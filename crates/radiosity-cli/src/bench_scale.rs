//! `radiosity bench scale`: the whole run, stage by stage, on the procedural hall family
//! (`scene::procedural::hall`: the same kind of scene at every size, boxes and lamps at a
//! constant density) at several triangle counts. Each size is written as an OBJ file into a
//! temporary folder first (not timed), so that loading is the OBJ loader's, then run as
//! `radiosity render FILE` would run it (default settings, the image at `--width x --height`).
//!
//! Printed per size: each stage's seconds (load with validation, mesh, link refinement, sweeps,
//! the corrections' gathers, the image, the rest), the peak resident memory, elements, leaves,
//! links, shadow rays and refinement's ray rate, beside the caster's alone on the same scene
//! (what `bench rays --batch` measures: random patch-to-patch segments through the batch
//! traversal refinement uses, not timed in the row); then
//! the fitted exponents of total time against triangles and against elements (least squares
//! in log-log). Speed is reported, never asserted; compare rows of one run only (shared
//! machines are noisy).

use anyhow::{Context as _, Result};
use radiosity::pipeline::{self, Event, Source};
use radiosity::scene::procedural;
use radiosity::settings::Settings;
use std::sync::Mutex;
use std::time::Instant;

/// Arguments of `radiosity bench scale`.
#[derive(clap::Args)]
pub struct ScaleArgs {
    /// Sizes in input triangles (`1m`, `250k`, `5000`), one row each.
    #[arg(long, value_delimiter = ',', default_value = "1m,3m,10m")]
    pub sizes: Vec<String>,
    /// Image width.
    #[arg(long, default_value_t = 1920)]
    pub width: u32,
    /// Image height.
    #[arg(long, default_value_t = 1080)]
    pub height: u32,
    /// Memory budget per run (e.g. 16G).
    #[arg(long, default_value = "16G")]
    pub memory_budget: String,
    /// Folder for the generated OBJ files (default: the system's temporary folder); each is
    /// removed after its run.
    #[arg(long)]
    pub dir: Option<std::path::PathBuf>,
    /// Write the rows as JSON to this file as well.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
}

/// The stages a row reports, by their progress-event names (`pipeline::Event::Stage`); time
/// in any other stage is counted as "other".
const STAGES: [&str; 6] = [
    "load",
    "mesh",
    "refine links",
    "sweeps",
    "gather corrections",
    "render",
];

/// One measured size.
struct Row {
    scene: String,
    triangles: usize,
    obj_mb: f64,
    /// Seconds per entry of [`STAGES`], then "other".
    stage_s: Vec<f64>,
    total_s: f64,
    peak_rss_mib: Option<f64>,
    elements: usize,
    leaves: usize,
    links: usize,
    shadow_rays: u64,
    /// The caster alone on the same scene: `bench rays`' random patch-to-patch occlusion
    /// segments, all threads, rays per second.
    caster_rays_per_s: f64,
}

pub fn run(a: &ScaleArgs) -> Result<()> {
    let budget = crate::args::parse_size(&a.memory_budget)?;
    let sizes: Vec<usize> = a
        .sizes
        .iter()
        .map(|s| {
            procedural::parse_size_name(s)
                .with_context(|| format!("--sizes: '{s}' is not a triangle count like 1m or 250k"))
        })
        .collect::<Result<_>>()?;
    let dir = a
        .dir
        .clone()
        .unwrap_or_else(std::env::temp_dir)
        .join(format!("radiosity-scale-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    println!(
        "radiosity bench scale: {} threads, image {} x {}, memory budget {}\n",
        rayon::current_num_threads(),
        a.width,
        a.height,
        a.memory_budget
    );
    println!("| scene | triangles | OBJ MB | load s | mesh s | refine s | sweeps s | corrections s | render s | other s | total s | peak RSS MiB | elements | leaves | links | shadow rays | refine Mrays/s | caster Mrays/s | refine / caster |");
    println!(
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    let mut rows = Vec::new();
    for &n in &sizes {
        let row = run_size(n, a, budget, &dir);
        let row = match row {
            Ok(r) => r,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&dir);
                return Err(e);
            }
        };
        let s = &row.stage_s;
        println!(
            "| {} | {} | {:.0} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.0} % |",
            row.scene,
            row.triangles,
            row.obj_mb,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            s[5],
            s[6],
            row.total_s,
            row.peak_rss_mib.map_or("-".into(), |m| format!("{m:.0}")),
            row.elements,
            row.leaves,
            row.links,
            row.shadow_rays,
            row.shadow_rays as f64 / s[2].max(1e-9) / 1e6,
            row.caster_rays_per_s / 1e6,
            100.0 * row.shadow_rays as f64 / s[2].max(1e-9) / row.caster_rays_per_s.max(1e-9)
        );
        rows.push(row);
    }
    let _ = std::fs::remove_dir_all(&dir);
    if rows.len() >= 2 {
        let fit = |x: &dyn Fn(&Row) -> f64| {
            let pts: Vec<(f64, f64)> = rows.iter().map(|r| (x(r).ln(), r.total_s.ln())).collect();
            log_log_slope(&pts)
        };
        println!(
            "\ntotal time ~ triangles^{:.2}, ~ elements^{:.2} (least squares, log-log; 1.00 is linear)",
            fit(&|r| r.triangles as f64),
            fit(&|r| r.elements as f64)
        );
        for (k, name) in STAGES.iter().enumerate() {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.stage_s[k] > 0.0)
                .map(|r| ((r.triangles as f64).ln(), r.stage_s[k].ln()))
                .collect();
            if pts.len() == rows.len() {
                println!("  {name}: ~ triangles^{:.2}", log_log_slope(&pts));
            }
        }
    }
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "stages": STAGES.iter().chain(["other"].iter()).collect::<Vec<_>>(),
            "width": a.width,
            "height": a.height,
            "threads": rayon::current_num_threads(),
            "rows": rows.iter().map(|r| serde_json::json!({
                "scene": r.scene,
                "triangles": r.triangles,
                "obj_mb": r.obj_mb,
                "stage_s": r.stage_s,
                "total_s": r.total_s,
                "peak_rss_mib": r.peak_rss_mib,
                "elements": r.elements,
                "leaves": r.leaves,
                "links": r.links,
                "shadow_rays": r.shadow_rays,
                "caster_rays_per_s": r.caster_rays_per_s,
            })).collect::<Vec<_>>(),
        }))?;
        radiosity::export::write_atomic(path, text.as_bytes())?;
    }
    Ok(())
}

/// Least-squares slope of y against x.
fn log_log_slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

fn run_size(n: usize, a: &ScaleArgs, budget: u64, dir: &std::path::Path) -> Result<Row> {
    // The scene, written as OBJ and dropped before the timed run.
    let scene = procedural::hall(n, 5);
    let name = scene.name.clone();
    let triangles: usize = scene
        .polygons
        .iter()
        .map(|p| p.vertices.len().saturating_sub(2))
        .sum();
    let files = radiosity::export::scene_obj::write_scene(dir, &scene, None)?;
    // OBJ has no camera: the hall's view from its corner goes in through the settings.
    let camera = scene.camera.clone();
    drop(scene);
    let obj = files
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "obj"))
        .context("the OBJ writer wrote no .obj")?
        .clone();
    let obj_mb = std::fs::metadata(&obj)?.len() as f64 / 1e6;

    let mut settings = Settings {
        memory_budget_bytes: budget,
        ..Settings::default()
    };
    settings.render.camera = camera;
    settings.render.width = Some(a.width);
    settings.render.height = Some(a.height);

    // Stage times from the progress events: each stage runs until the next one starts.
    let marks: Mutex<Vec<(&'static str, Instant)>> = Mutex::new(Vec::new());
    super::reset_peak_rss();
    let t0 = Instant::now();
    marks.lock().unwrap().push(("load", t0));
    let progress = |e: Event| {
        if let Event::Stage { name, .. } = e {
            marks.lock().unwrap().push((name, Instant::now()));
        }
    };
    let out = pipeline::run_source(&Source::Obj(obj), &settings, &progress)?;
    let end = Instant::now();
    let peak_rss_mib = super::peak_rss().map(|b| b as f64 / (1u64 << 20) as f64);
    let total_s = (end - t0).as_secs_f64();
    let marks = marks.into_inner().unwrap();
    let mut stage_s = vec![0.0; STAGES.len() + 1];
    for (k, (stage, start)) in marks.iter().enumerate() {
        let stop = marks.get(k + 1).map_or(end, |m| m.1);
        let slot = STAGES
            .iter()
            .position(|s| s == stage)
            .unwrap_or(STAGES.len());
        stage_s[slot] += (stop - *start).as_secs_f64();
    }
    let h = out
        .report
        .hierarchy
        .as_ref()
        .context("the default solver reported no hierarchy")?;
    for f in &files {
        let _ = std::fs::remove_file(f);
    }
    let (elements, leaves, links, shadow_rays) = (h.elements, h.leaves, h.links, h.shadow_rays);
    drop(out);
    let caster_rays_per_s = caster_rate(&procedural::hall(n, 5));
    Ok(Row {
        scene: name,
        triangles,
        obj_mb,
        stage_s,
        total_s,
        peak_rss_mib,
        elements,
        leaves,
        links,
        shadow_rays,
        caster_rays_per_s,
    })
}

/// What `radiosity bench rays --batch` measures on `scene` (not timed in the row): a BVH over
/// its triangles and a million random patch-to-patch occlusion segments, cast on all threads
/// through the batch traversal (as refinement casts its rays, so the row's ratio compares
/// like with like); rays per second, the better of two runs.
fn caster_rate(scene: &radiosity::scene::Scene) -> f64 {
    let tris = radiosity::mesh::triangulate(scene);
    let bvh = radiosity::accel::Bvh::build(&tris);
    let rays = radiosity::accel::rays::patch_to_patch(&tris, 1_000_000, 1);
    let segments = super::segments(&rays);
    let mut best = f64::INFINITY;
    for _ in 0..2 {
        let t = Instant::now();
        std::hint::black_box(super::cast_occluded_batch(&bvh, &segments));
        best = best.min(t.elapsed().as_secs_f64());
    }
    rays.len() as f64 / best.max(1e-9)
}
