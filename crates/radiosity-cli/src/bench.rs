//! `radiosity bench`: prints a table of BVH rays/s, form factors/s per method and solve time per
//! solver on the Cornell box at several patch counts. Speed is reported, never asserted; compare
//! rows of the same run only (shared machines are noisy).

use anyhow::Result;
use glam::Vec3;
use radiosity::accel::Bvh;
use radiosity::formfactor::{Context, Method};
use radiosity::mesh::{self, Subdivision};
use radiosity::pipeline::stages;
use radiosity::scene::builtin;
use radiosity::solve::{Iterative, Shooting, Solver};
use rayon::prelude::*;
use std::time::Instant;

#[path = "bench_bake.rs"]
mod bench_bake;
#[path = "bench_scale.rs"]
mod bench_scale;

/// Arguments of `radiosity bench`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BenchArgs {
    /// A specific benchmark (default: the form-factor and solver tables).
    #[command(subcommand)]
    pub what: Option<What>,
    /// Patch counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1000,4000,16000")]
    pub sizes: Vec<usize>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = crate::args::parse_threads)]
    pub threads: Option<usize>,
    /// Hemicube matrices and shooting are timed only up to this many patches.
    #[arg(long, default_value_t = 5000)]
    pub full_below: usize,
    /// Solver tolerance for the solve timings.
    #[arg(long, default_value_t = 1e-3)]
    pub tolerance: f64,
}

/// Specific benchmarks.
#[derive(clap::Subcommand)]
pub enum What {
    /// Cast the rays of a ray file against a scene's triangles; rays/s per thread count.
    Rays(RaysArgs),
    /// Hierarchical radiosity at scale: elements, links, shadow rays, time and peak memory
    /// per run, and the fitted growth exponent of time against elements.
    Hierarchical(HierarchicalArgs),
    /// Load OBJ files: our loader (with its line-numbered checks and validation) against
    /// `tobj` alone on the same bytes, best of several runs each, alternated.
    Load(LoadArgs),
    /// Lightmap bakes of glTF scenes at several texel sizes: time, texels/s, gather rays, the
    /// error against a path-traced reference, and the path tracer's time for the same error.
    Bake(bench_bake::BakeArgs),
    /// The whole run stage by stage on the procedural hall family at several sizes (1M, 3M,
    /// 10M triangles): each stage's time, peak memory, elements, links, shadow rays, and the
    /// fitted exponents of time against triangles and elements.
    Scale(bench_scale::ScaleArgs),
}

/// Arguments of `radiosity bench load`.
#[derive(clap::Args)]
pub struct LoadArgs {
    /// OBJ files.
    #[arg(required = true)]
    pub files: Vec<std::path::PathBuf>,
    /// Runs of each loader per file (the best is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
}

fn run_load(a: &LoadArgs) -> Result<()> {
    println!(
        "| file | MB | polygons | tobj s | load s | load/tobj | validate s | MB/s (load) |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for f in &a.files {
        let bytes = std::fs::metadata(f)?.len() as f64 / 1e6;
        let (mut t_tobj, mut t_load, mut t_valid) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut polygons = 0;
        for _ in 0..a.repeat.max(1) {
            // tobj alone: reading the file and parsing it, as our loader does.
            let t = Instant::now();
            let text = std::fs::read(f)?;
            let options = tobj::LoadOptions {
                triangulate: false,
                single_index: false,
                ignore_points: true,
                ignore_lines: true,
            };
            let dir = f
                .parent()
                .unwrap_or(std::path::Path::new("."))
                .to_path_buf();
            let parsed = tobj::load_obj_buf(&mut text.as_slice(), &options, |m| {
                tobj::load_mtl(dir.join(m))
            });
            std::hint::black_box(&parsed);
            t_tobj = t_tobj.min(t.elapsed().as_secs_f64());
            drop(parsed);
            let t = Instant::now();
            let (scene, _) = radiosity::scene::obj::load_obj(f)?;
            t_load = t_load.min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            let (scene, _) = scene.validate()?;
            t_valid = t_valid.min(t.elapsed().as_secs_f64());
            polygons = scene.polygons.len();
        }
        println!(
            "| {} | {bytes:.1} | {polygons} | {t_tobj:.3} | {t_load:.3} | {:.2} | {t_valid:.3} | {:.0} |",
            f.display(),
            t_load / t_tobj,
            bytes / t_load
        );
    }
    Ok(())
}

/// Arguments of `radiosity bench hierarchical`.
#[derive(clap::Args)]
pub struct HierarchicalArgs {
    /// Runs as `SCENE[+SCENE...]@TOLERANCE` (files or built-ins joined by `+` are merged).
    #[arg(
        value_delimiter = ',',
        default_value = "cornell-box@1e-4,cornell-box@1e-5,cornell-box@3e-6,cornell-box@1e-6"
    )]
    pub runs: Vec<String>,
    /// Memory budget per run (e.g. 8G).
    #[arg(long, default_value = "8G")]
    pub memory_budget: String,
}

/// Peak resident memory of this process since the last reset, bytes (Linux; None elsewhere).
fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Resets the peak-RSS counter (Linux: writing 5 to clear_refs).
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

fn run_hierarchical(a: &HierarchicalArgs) -> Result<()> {
    use radiosity::pipeline::{self, Source};
    use radiosity::settings::Settings;
    let budget = crate::args::parse_size(&a.memory_budget)?;
    println!(
        "radiosity bench hierarchical: {} threads, memory budget {}\n",
        rayon::current_num_threads(),
        a.memory_budget
    );
    println!("| scene | input triangles | tolerance | elements | leaves | links | shadow rays | refine s | sweeps s | total s | peak RSS MiB |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut fit: Vec<(f64, f64)> = Vec::new();
    for run in &a.runs {
        let (scenes, tol) = run
            .rsplit_once('@')
            .ok_or_else(|| anyhow::anyhow!("run '{run}' is not SCENE@TOLERANCE"))?;
        let tolerance: f64 = tol.parse()?;
        let parts: Vec<&str> = scenes.split('+').collect();
        let source = Source::parse_all(&parts);
        let (scene, _) = source.load()?;
        let d = radiosity::solve::hierarchical::HierarchySettings::default();
        let mut settings = Settings {
            solver: Solver::Hierarchical(radiosity::solve::hierarchical::HierarchySettings {
                tolerance,
                solve_tolerance: tolerance.min(d.solve_tolerance),
                ..d
            }),
            memory_budget_bytes: budget,
            ..Settings::default()
        };
        settings.render.enabled = false;
        reset_peak_rss();
        let t = Instant::now();
        let o = pipeline::run(scene, &settings, &|_| {})?;
        let total = t.elapsed().as_secs_f64();
        let h = o.report.hierarchy.as_ref().expect("hierarchical stats");
        let rss = peak_rss().map_or("-".to_string(), |b| {
            format!("{:.0}", b as f64 / (1u64 << 20) as f64)
        });
        // Counted after the peak-RSS reading, so the count's allocation is not in it.
        let triangles = radiosity::mesh::triangulate(&o.scene).len();
        println!(
            "| {} | {triangles} | {tolerance:.0e} | {} | {} | {} | {} | {:.2} | {:.2} | {total:.2} | {rss} |",
            o.scene.name, h.elements, h.leaves, h.links, h.shadow_rays, h.refine_s, h.sweep_s
        );
        if o.scene.name == "cornell-box" {
            fit.push(((h.elements as f64).ln(), total.ln()));
        }
    }
    if fit.len() >= 2 {
        let n = fit.len() as f64;
        let (mx, my) = (
            fit.iter().map(|p| p.0).sum::<f64>() / n,
            fit.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxy: f64 = fit.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = fit.iter().map(|p| (p.0 - mx).powi(2)).sum();
        println!(
            "\ngrowth of time with elements on the Cornell box (least squares, log-log): time ~ elements^{:.2}",
            sxy / sxx
        );
    }
    Ok(())
}

/// Arguments of `radiosity bench rays`.
#[derive(clap::Args)]
pub struct RaysArgs {
    /// Built-in scene name or OBJ file.
    pub scene: String,
    /// Ray file: little-endian f32 records of 7 values (origin xyz, unit direction xyz, t_max).
    #[arg(long)]
    pub rays: std::path::PathBuf,
    /// Write N random patch-to-patch segments of the scene to --rays instead of casting.
    #[arg(long)]
    pub generate: Option<usize>,
    /// Seed of --generate.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Most threads to measure (1, 2, 4, ... up to this; default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Closest-hit queries instead of any-hit occlusion.
    #[arg(long)]
    pub closest: bool,
    /// Write one byte per ray (1 = hit) to this file, for ray-by-ray comparisons.
    #[arg(long)]
    pub hits_out: Option<std::path::PathBuf>,
    /// Occlusion queries through the batch traversal (`Bvh::occluded_batch`: several rays in
    /// flight at once, as the solver's refinement casts them) instead of one ray at a time.
    #[arg(long, conflicts_with = "closest")]
    pub batch: bool,
}

/// Any-hit occlusion queries for `rays` in parallel, in chunks: how many are occluded (what
/// `bench rays` times).
fn cast_occluded(bvh: &Bvh, rays: &[radiosity::accel::rays::Ray]) -> usize {
    rays.par_chunks(4096)
        .map(|c| {
            c.iter()
                .filter(|ray| bvh.occluded(ray.o, ray.d, 0.0, ray.t_max))
                .count()
        })
        .sum()
}

/// The segments of `rays` (from 0 to t_max), for [`cast_occluded_batch`]: converted before
/// any timing, so the batch rate is of the casts alone, as the one-ray rate is.
pub(crate) fn segments(rays: &[radiosity::accel::rays::Ray]) -> Vec<radiosity::accel::Segment> {
    rays.iter()
        .map(|r| radiosity::accel::Segment {
            o: r.o,
            d: r.d,
            t_min: 0.0,
            t_max: r.t_max,
        })
        .collect()
}

/// As [`cast_occluded`], through the batch traversal, one batch per chunk; also returns the
/// answers.
pub(crate) fn cast_occluded_batch(
    bvh: &Bvh,
    segments: &[radiosity::accel::Segment],
) -> (usize, Vec<bool>) {
    let mut out = vec![false; segments.len()];
    segments
        .par_chunks(4096)
        .zip(out.par_chunks_mut(4096))
        .for_each(|(c, o)| bvh.occluded_batch(c, o));
    (out.iter().filter(|&&h| h).count(), out)
}

fn run_rays(a: &RaysArgs) -> Result<()> {
    use radiosity::accel::rays;
    let (scene, _) = radiosity::pipeline::Source::parse(&a.scene).load()?;
    let (scene, _) = scene.validate()?;
    let tris = mesh::triangulate(&scene);
    if let Some(n) = a.generate {
        let r = rays::patch_to_patch(&tris, n, a.seed);
        radiosity::export::write_atomic(&a.rays, &rays::to_bytes(&r))?;
        println!(
            "wrote {} rays of scene {} ({} triangles) to {}",
            r.len(),
            scene.name,
            tris.len(),
            a.rays.display()
        );
        return Ok(());
    }
    let bytes = std::fs::read(&a.rays).map_err(|e| anyhow::anyhow!("{}: {e}", a.rays.display()))?;
    let r = rays::from_bytes(&bytes).ok_or_else(|| {
        anyhow::anyhow!(
            "{}: not a ray file (length is not a multiple of 28 bytes)",
            a.rays.display()
        )
    })?;
    let t = Instant::now();
    let bvh = Bvh::build(&tris);
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let max_threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let mut counts = vec![1usize];
    while counts.last().unwrap() * 2 <= max_threads {
        counts.push(counts.last().unwrap() * 2);
    }
    if *counts.last().unwrap() != max_threads {
        counts.push(max_threads);
    }
    println!(
        "scene {}: {} triangles, BVH build {build_ms:.1} ms",
        scene.name,
        tris.len()
    );
    let segs = if a.batch { segments(&r) } else { Vec::new() };
    if let Some(path) = &a.hits_out {
        let flags: Vec<u8> = if a.batch {
            cast_occluded_batch(&bvh, &segs)
                .1
                .iter()
                .map(|&h| h as u8)
                .collect()
        } else {
            r.par_iter()
                .map(|ray| {
                    let hit = if a.closest {
                        bvh.closest(ray.o, ray.d, 0.0, ray.t_max, false).is_some()
                    } else {
                        bvh.occluded(ray.o, ray.d, 0.0, ray.t_max)
                    };
                    hit as u8
                })
                .collect()
        };
        radiosity::export::write_atomic(path, &flags)?;
    }
    println!(
        "| threads | rays/s | {} |",
        if a.closest { "hits" } else { "occluded" }
    );
    println!("|---:|---:|---:|");
    for &n in &counts {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build()?;
        let (secs, hits) = pool.install(|| {
            let t = Instant::now();
            let hits = if a.closest {
                r.par_chunks(4096)
                    .map(|c| {
                        c.iter()
                            .filter(|ray| {
                                bvh.closest(ray.o, ray.d, 0.0, ray.t_max, false).is_some()
                            })
                            .count()
                    })
                    .sum::<usize>()
            } else if a.batch {
                cast_occluded_batch(&bvh, &segs).0
            } else {
                cast_occluded(&bvh, &r)
            };
            (t.elapsed().as_secs_f64(), hits)
        });
        println!(
            "| {n} | {:.3}M | {hits} of {} |",
            r.len() as f64 / secs / 1e6,
            r.len()
        );
    }
    Ok(())
}

fn rays_per_s(bvh: &Bvh, rays: &[radiosity::accel::rays::Ray], parallel: bool) -> (f64, usize) {
    let t = Instant::now();
    let hit = |r: &&radiosity::accel::rays::Ray| bvh.occluded(r.o, r.d, 0.0, r.t_max);
    let hits = if parallel {
        rays.par_iter().filter(hit).count()
    } else {
        rays.iter().filter(hit).count()
    };
    (rays.len() as f64 / t.elapsed().as_secs_f64(), hits)
}

/// Runs the benchmarks and prints the tables.
pub fn run(args: BenchArgs) -> Result<()> {
    match &args.what {
        Some(What::Rays(r)) => return run_rays(r),
        Some(What::Hierarchical(h)) => return run_hierarchical(h),
        Some(What::Load(l)) => return run_load(l),
        Some(What::Bake(b)) => return bench_bake::run(b),
        Some(What::Scale(s)) => return bench_scale::run(s),
        None => {}
    }
    let scene = builtin::cornell_box();
    let (scene, _) = scene.validate()?;
    let (lo, hi) = scene.bounds();
    let scale = (hi - lo).length();
    let threads = rayon::current_num_threads();
    println!(
        "radiosity bench: Cornell box, {threads} threads, solver tolerance {:.0e}\n",
        args.tolerance
    );

    println!(
        "| BVH | triangles | build ms | rays/s 1 thread | rays/s {threads} threads | occluded |"
    );
    println!("|---|---:|---:|---:|---:|---:|");
    let input = mesh::triangulate(&scene);
    let fine = mesh::discretize(&scene, Subdivision::Budget(16000))?;
    let fine_tris: Vec<[Vec3; 3]> = fine
        .patches
        .iter()
        .flat_map(|p| {
            p.triangles()
                .map(|t| t.map(|c| fine.nodes[c as usize].position.as_vec3()))
                .collect::<Vec<_>>()
        })
        .collect();
    for (name, tris) in [("input polygons", &input), ("16k-patch mesh", &fine_tris)] {
        let t = Instant::now();
        let bvh = Bvh::build(tris);
        let build = t.elapsed().as_secs_f64() * 1e3;
        let rays = radiosity::accel::rays::patch_to_patch(tris, 1_000_000, 7);
        let (r1, hits) = rays_per_s(&bvh, &rays, false);
        let (rn, _) = rays_per_s(&bvh, &rays, true);
        println!(
            "| {name} | {} | {build:.1} | {:.2}M | {:.2}M | {:.1} % |",
            tris.len(),
            r1 / 1e6,
            rn / 1e6,
            100.0 * hits as f64 / rays.len() as f64
        );
    }

    println!("\n| patches | method | form factors/s | matrix s | Jacobi s (sweeps) | Gauss-Seidel s (sweeps) | shooting s (shots) |");
    println!("|---:|---|---:|---:|---:|---:|---:|");
    let occluders = stages::occluders(&scene);
    let iterative = Iterative {
        tolerance: args.tolerance,
        max_sweeps: 0,
    };
    let shooting = Solver::Shooting(Shooting {
        tolerance: args.tolerance,
        max_shots: 0,
        ambient: false,
    });
    for &n in &args.sizes {
        let mesh = mesh::discretize(&scene, Subdivision::Budget(n))?;
        let np = mesh.patches.len();
        let ctx = Context {
            mesh: &mesh,
            occluders: &occluders,
            scale,
            seed: 1,
            two_sided: false,
        };
        for method in [Method::RAYCAST, Method::HEMICUBE] {
            // Both grow as n^2: above `--full-below` patches only the ray-cast matrix and the
            // gathering solvers are timed.
            let full = np <= args.full_below;
            if !full && matches!(method, Method::Hemicube { .. }) {
                continue;
            }
            let t = Instant::now();
            let m = stages::form_factor_matrix(method, &ctx, u64::MAX, &|_| {})?;
            let ff_s = t.elapsed().as_secs_f64();
            let pairs = (np * np) as f64 / ff_s;
            let t = Instant::now();
            let j = stages::solve_on_mesh(
                &Solver::Jacobi(iterative),
                method,
                &ctx,
                Some(&m),
                &|_, _| {},
            );
            let j_s = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let g = stages::solve_on_mesh(
                &Solver::GaussSeidel(iterative),
                method,
                &ctx,
                Some(&m),
                &|_, _| {},
            );
            let g_s = t.elapsed().as_secs_f64();
            drop(m);
            let shooting = if full {
                let t = Instant::now();
                let s = stages::solve_on_mesh(&shooting, method, &ctx, None, &|_, _| {});
                format!("{:.2} ({})", t.elapsed().as_secs_f64(), s.iterations)
            } else {
                "skipped".to_string()
            };
            let name = match method {
                Method::Raycast { samples } => format!("raycast {samples}x{samples}"),
                Method::Hemicube { resolution, points } => {
                    format!("hemicube {resolution} ({points}x{points})")
                }
            };
            println!(
                "| {np} | {name} | {:.2}M | {ff_s:.2} | {j_s:.3} ({}) | {g_s:.3} ({}) | {shooting} |",
                pairs / 1e6,
                j.iterations,
                g.iterations,
            );
        }
    }
    Ok(())
}
