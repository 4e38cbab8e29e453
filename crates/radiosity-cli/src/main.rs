//! The `radiosity` command-line tool: arguments -> validated `Settings`, progress bars, errors
//! and the output files. All the work is in the `radiosity` library.

mod bench;

/// `println!` that ignores a closed stdout (output piped into `head`, say) instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

mod view;

use anyhow::{bail, Context as _, Result};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use radiosity::export;
use radiosity::formfactor::Method;
use radiosity::pipeline::{self, Event, Source};
use radiosity::render::{tonemap::Curve, Display};
use radiosity::scene::Camera;
use radiosity::settings::{ProbeSpec, Settings};
use radiosity::solve::Solver;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Mutex;

#[derive(Parser)]
#[command(
    name = "radiosity",
    version,
    about = "Radiosity global illumination: solve a diffuse scene, render it, bake it"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a scene and write NAME.png, NAME.exr, NAME.glb and NAME.json into the output folder.
    Render(RenderArgs),
    /// Write a built-in scene (or a loaded file) as OBJ + MTL + camera JSON.
    Scene {
        /// Built-in scene name or OBJ file.
        #[arg(default_value = "cornell-box")]
        scene: String,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Walk through a baked scene in the browser: serves a viewer for NAME.glb on 127.0.0.1.
    View {
        /// The baked scene (`radiosity render` writes NAME.glb).
        glb: PathBuf,
        /// Port on 127.0.0.1 (0: any free port).
        #[arg(long, default_value_t = 0)]
        port: u16,
    },
    /// Benchmarks: BVH rays/s, form factors/s per method, solve time per solver.
    Bench(bench::BenchArgs),
    /// Compare an image with a reference: relative RMSE, max error, false-colour difference.
    Compare {
        /// The image to check (OpenEXR, linear radiance).
        image: PathBuf,
        /// The reference (OpenEXR).
        reference: PathBuf,
        /// A second, independent half of a noisy reference (same spp, another seed): the
        /// reference becomes the mean of the two, and its own noise, measured from their
        /// difference, is subtracted from the error (for path-traced references that cannot
        /// converge, such as the Veach door's).
        #[arg(long)]
        noise: Option<PathBuf>,
        /// Write a false-colour difference PNG here (red: brighter, blue: darker).
        #[arg(long)]
        diff: Option<PathBuf>,
        /// Relative difference at which the false colour saturates.
        #[arg(long, default_value_t = 0.2)]
        range: f64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum FormFactorArg {
    Hemicube,
    Raycast,
}

#[derive(Clone, Copy, ValueEnum)]
enum SolverArg {
    /// Hierarchical, or Gauss-Seidel with --two-sided (which hierarchical does not support yet).
    Auto,
    Jacobi,
    GaussSeidel,
    Shooting,
    Hierarchical,
}

#[derive(Clone, Copy, ValueEnum)]
enum DisplayArg {
    Smooth,
    Flat,
    Gather,
    Pathtrace,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// Built-in scene name (cornell-box) or Wavefront .obj files; several are merged into one
    /// scene (a data set plus a file with the lights you add, say).
    #[arg(default_value = "cornell-box", num_args = 1..)]
    scene: Vec<String>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Approximate number of patches (default 1000 when --patch-size is not given).
    #[arg(long)]
    patches: Option<usize>,
    /// Largest patch edge in scene units.
    #[arg(long)]
    patch_size: Option<f64>,
    /// Form-factor method.
    #[arg(long, value_enum, default_value = "raycast")]
    form_factors: FormFactorArg,
    /// Hemicube resolution (pixels across the top face).
    #[arg(long, default_value_t = 256)]
    hemicube_resolution: u32,
    /// Hemicubes per side on each patch (points^2 hemicubes averaged; 1 = one at the centroid).
    #[arg(long, default_value_t = 1)]
    hemicube_points: u32,
    /// Ray-cast points per side on each receiving patch (s*s points and shadow rays per pair).
    #[arg(long, default_value_t = 2)]
    raycast_samples: u32,
    /// Solver: hierarchical radiosity with clustering, full-matrix gathering, or progressive
    /// refinement; auto (the default) is hierarchical, or gauss-seidel with --two-sided.
    #[arg(long, value_enum, default_value = "auto")]
    solver: SolverArg,
    /// Stop when the residual power is below this share of the emitted power; for
    /// `--solver hierarchical` also the refinement oracle's: the most power one link may carry,
    /// as a share of the emitted power (smaller: more elements, a more accurate answer).
    #[arg(long, default_value_t = 1e-4)]
    tolerance: f64,
    /// Hierarchical solver: elements are not split below this area (scene units^2; default
    /// the total area x 1e-6).
    #[arg(long, default_value_t = 0.0)]
    min_element_area: f64,
    /// Most sweeps (gathering) or shots (shooting); 0 = automatic.
    #[arg(long, default_value_t = 0)]
    max_iterations: usize,
    /// Do not add progressive refinement's ambient term to the displayed result.
    #[arg(long)]
    no_ambient: bool,
    /// Display mode of the image: interpolated radiosity (smooth), per patch (flat), final
    /// gather over the solution (gather), or the reference path tracer (pathtrace).
    #[arg(long, value_enum, default_value = "gather")]
    display: DisplayArg,
    /// Gather display: light samples per camera sample.
    #[arg(long, default_value_t = 4)]
    light_samples: u32,
    /// Gather display: rays gathering the solution per camera sample (with --node-gather-rays 0).
    #[arg(long, default_value_t = 4)]
    gather_rays: u32,
    /// Gather display: gather the indirect light at the mesh nodes with this many rays and
    /// interpolate it (faster, slightly biased in corners); 0: gather per camera sample.
    #[arg(long, default_value_t = 0)]
    node_gather_rays: u32,
    /// Gather display: per camera sample, also sample this many bright patches as secondary
    /// lights (multiple importance sampling with the gather rays): about half the variance of
    /// the indirect light at about twice the render time; for scenes lit mostly indirectly.
    /// Applies to per-sample gathering only (with --cache-rays 0, or where no cache record
    /// reaches).
    #[arg(long, default_value_t = 0)]
    secondary_samples: u32,
    /// Gather display: irradiance cache with this many gather rays per record (the indirect
    /// light is gathered at sparse records and interpolated: no grain on indirectly lit
    /// surfaces); 0: gather per camera sample.
    #[arg(long, default_value_t = 512)]
    cache_rays: u32,
    /// Gather display: accuracy of the irradiance cache (Ward's a; smaller places records more
    /// densely and blurs less).
    #[arg(long, default_value_t = 0.2)]
    cache_accuracy: f64,
    /// Samples per pixel (stratified).
    #[arg(long, default_value_t = 16)]
    spp: u32,
    /// Camera JSON file.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Another camera JSON rendered from the same solution (repeatable): NAME-view2.png, ...
    #[arg(long)]
    extra_camera: Vec<PathBuf>,
    /// Image width (overrides the camera's).
    #[arg(long)]
    width: Option<u32>,
    /// Image height (overrides the camera's).
    #[arg(long)]
    height: Option<u32>,
    /// Exposure adjustment in stops (on top of the automatic exposure).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    exposure: f64,
    /// Fixed exposure scale instead of the automatic one (displayed = scale x radiance): the
    /// `exposure_scale` of an earlier report, so that stills of other cameras match it.
    #[arg(long)]
    exposure_scale: Option<f64>,
    /// Filmic tone curve (ACES fit) instead of clipping.
    #[arg(long)]
    filmic: bool,
    /// Both sides of every polygon reflect.
    #[arg(long)]
    two_sided: bool,
    /// Probe points JSON: `[{"name": "...", "p": [x,y,z], "n": [x,y,z]}]`.
    #[arg(long)]
    probes: Option<PathBuf>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// After writing, serve the browser viewer for NAME.glb (as `radiosity view` does).
    #[arg(long)]
    view: bool,
    /// Port of the viewer on 127.0.0.1 with --view (0: any free port).
    #[arg(long, default_value_t = 0)]
    port: u16,
    /// Memory the form-factor matrix may use, e.g. 4G or 512M.
    #[arg(long, default_value = "4G")]
    memory_budget: String,
}

fn parse_size(s: &str) -> Result<u64> {
    let t = s.trim();
    let (num, mult) = match t.chars().last().map(|c| c.to_ascii_uppercase()) {
        Some('G') => (&t[..t.len() - 1], 1u64 << 30),
        Some('M') => (&t[..t.len() - 1], 1u64 << 20),
        Some('K') => (&t[..t.len() - 1], 1u64 << 10),
        _ => (t, 1),
    };
    let v: f64 = num
        .parse()
        .with_context(|| format!("--memory-budget '{s}' is not a size like 4G or 512M"))?;
    if !(v > 0.0 && v.is_finite()) {
        bail!("--memory-budget '{s}' must be positive");
    }
    Ok((v * mult as f64) as u64)
}

fn read_text(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

fn settings_from(a: &RenderArgs) -> Result<Settings> {
    let camera = match &a.camera {
        Some(p) => Some(Camera::from_json(&read_text(p)?, &p.display().to_string())?),
        None => None,
    };
    let probes: Vec<ProbeSpec> = match &a.probes {
        Some(p) => serde_json::from_str(&read_text(p)?).with_context(|| {
            format!(
                "{}: expected a JSON list [{{\"name\": \"...\", \"p\": [x,y,z], \"n\": [x,y,z]}}]",
                p.display()
            )
        })?,
        None => Vec::new(),
    };
    let mut extra_cameras = Vec::new();
    for p in &a.extra_camera {
        let mut cam = Camera::from_json(&read_text(p)?, &p.display().to_string())?;
        if let Some(w) = a.width {
            cam.width = w;
        }
        if let Some(h) = a.height {
            cam.height = h;
        }
        extra_cameras.push(cam);
    }
    Ok(Settings {
        extra_cameras,
        patches: a.patches,
        patch_size: a.patch_size,
        form_factors: match a.form_factors {
            FormFactorArg::Hemicube => Method::Hemicube {
                resolution: a.hemicube_resolution,
                points: a.hemicube_points,
            },
            FormFactorArg::Raycast => Method::Raycast {
                samples: a.raycast_samples,
            },
        },
        solver: match a.solver {
            SolverArg::Auto if a.two_sided => Solver::GaussSeidel,
            SolverArg::Auto => Solver::Hierarchical,
            SolverArg::Jacobi => Solver::Jacobi,
            SolverArg::GaussSeidel => Solver::GaussSeidel,
            SolverArg::Shooting => Solver::Shooting,
            SolverArg::Hierarchical => Solver::Hierarchical,
        },
        hierarchy: radiosity::solve::hierarchical::HierarchySettings {
            tolerance: a.tolerance,
            min_area: a.min_element_area,
            max_sweeps: if a.max_iterations > 0 {
                a.max_iterations
            } else {
                200
            },
            ..Default::default()
        },
        solve: radiosity::solve::SolveSettings {
            tolerance: a.tolerance,
            max_iterations: a.max_iterations,
            ambient: !a.no_ambient,
        },
        display: match a.display {
            DisplayArg::Smooth => Display::Smooth,
            DisplayArg::Flat => Display::Flat,
            DisplayArg::Gather => Display::Gather,
            DisplayArg::Pathtrace => Display::Pathtrace,
        },
        spp: a.spp,
        sampling: radiosity::render::gather::Sampling {
            light_samples: a.light_samples,
            gather_rays: a.gather_rays,
            node_gather_rays: a.node_gather_rays,
            secondary_samples: a.secondary_samples,
            cache_rays: a.cache_rays,
            cache_accuracy: a.cache_accuracy,
        },
        width: a.width,
        height: a.height,
        camera,
        exposure_ev: a.exposure,
        exposure_scale: a.exposure_scale,
        curve: if a.filmic {
            Curve::Filmic
        } else {
            Curve::Linear
        },
        seed: a.seed,
        two_sided: a.two_sided,
        memory_budget_bytes: parse_size(&a.memory_budget)?,
        render: true,
        probes,
    })
}

/// A progress bar driven by pipeline events.
struct Progress {
    bar: Mutex<Option<ProgressBar>>,
}

impl Progress {
    fn event(&self, e: Event) {
        let mut bar = self.bar.lock().unwrap();
        match e {
            Event::Stage { name, total } => {
                if let Some(b) = bar.take() {
                    b.finish();
                }
                let b = if total > 0 {
                    ProgressBar::new(total).with_style(
                        ProgressStyle::with_template(
                            "{prefix:>13} [{bar:40}] {pos}/{len} {msg} ({elapsed})",
                        )
                        .unwrap()
                        .progress_chars("=> "),
                    )
                } else {
                    ProgressBar::new_spinner().with_style(
                        ProgressStyle::with_template("{prefix:>13} {spinner} {msg} ({elapsed})")
                            .unwrap(),
                    )
                };
                b.set_prefix(name);
                b.enable_steady_tick(std::time::Duration::from_millis(120));
                *bar = Some(b);
            }
            Event::Advance(d) => {
                if let Some(b) = bar.as_ref() {
                    b.set_position(d);
                }
            }
            Event::Residual(it, r) => {
                if let Some(b) = bar.as_ref() {
                    b.set_message(format!("iteration {it}, residual {r:.2e}"));
                }
            }
            Event::Status(m) => {
                if let Some(b) = bar.as_ref() {
                    b.set_message(m);
                }
            }
            Event::Warning(w) => {
                let line = format!("warning: {w}");
                // suspend() also prints when the bar is hidden (stderr not a terminal).
                match bar.as_ref() {
                    Some(b) => b.suspend(|| eprintln!("{line}")),
                    None => eprintln!("{line}"),
                }
            }
        }
    }
    fn finish(&self) {
        if let Some(b) = self.bar.lock().unwrap().take() {
            b.finish();
        }
    }
}

fn render(a: RenderArgs) -> Result<()> {
    let settings = settings_from(&a)?;
    let source = Source::parse_all(&a.scene);
    let progress = Progress {
        bar: Mutex::new(None),
    };
    let outcome = pipeline::run_source(&source, &settings, &|e| progress.event(e));
    progress.finish();
    let o = outcome?;
    export::create_dir(&a.out)?;
    let name = &o.scene.name;
    let mut written = Vec::new();
    if let Some(img) = &o.image {
        let p = a.out.join(format!("{name}.exr"));
        export::image::write_exr(&p, img)?;
        written.push(p);
        let p = a.out.join(format!("{name}.png"));
        export::image::write_png(&p, img, o.exposure_scale, settings.curve)?;
        written.push(p);
    }
    for (k, img) in o.extra_images.iter().enumerate() {
        let p = a.out.join(format!("{name}-view{}.exr", k + 2));
        export::image::write_exr(&p, img)?;
        written.push(p);
        let p = a.out.join(format!("{name}-view{}.png", k + 2));
        export::image::write_png(&p, img, o.exposure_scale, settings.curve)?;
        written.push(p);
    }
    let p = a.out.join(format!("{name}.glb"));
    export::gltf::write_glb(&p, &o.mesh, &o.solution.radiosity, &o.report)?;
    written.push(p);
    let p = a.out.join(format!("{name}.json"));
    export::report::write_report(&p, &o.report)?;
    written.push(p);
    let t = &o.report.timings_s;
    eprintln!(
        "{} patches, {} {} in {:.2}s (load {:.2}, mesh {:.2}, form factors {:.2}, solve {:.2}, render {:.2})",
        o.mesh.patches.len(),
        o.solution.iterations,
        if matches!(settings.solver, Solver::Shooting) { "shots" } else { "sweeps" },
        t.load + t.mesh + t.form_factors + t.solve + t.render,
        t.load,
        t.mesh,
        t.form_factors,
        t.solve,
        t.render
    );
    eprintln!("wrote:");
    for p in &written {
        say!("  {}", p.display());
    }
    if a.view {
        view::serve(&a.out.join(format!("{name}.glb")), a.port)?;
    }
    Ok(())
}

fn scene_cmd(scene: &str, out: &std::path::Path) -> Result<()> {
    let (scene, warnings) = Source::parse(scene).load()?;
    for w in warnings {
        eprintln!("warning: {}", w.0);
    }
    let (scene, warnings) = scene.validate()?;
    for w in warnings {
        eprintln!("warning: {}", w.0);
    }
    export::create_dir(out)?;
    let written = export::scene_obj::write_scene(out, &scene, scene.camera.as_ref())?;
    eprintln!("wrote:");
    for p in written {
        say!("  {}", p.display());
    }
    Ok(())
}

fn compare(
    image: &std::path::Path,
    reference: &std::path::Path,
    noise: Option<&std::path::Path>,
    diff: Option<&std::path::Path>,
    range: f64,
) -> Result<()> {
    use radiosity::render::compare;
    let a = radiosity::scene::image::read_exr(image)?;
    let b = radiosity::scene::image::read_exr(reference)?;
    let size_error = |p: &std::path::Path, b: &radiosity::render::Image| {
        anyhow::anyhow!(
            "{} is {}x{} but {} is {}x{}",
            image.display(),
            a.width,
            a.height,
            p.display(),
            b.width,
            b.height
        )
    };
    if let Some(n) = noise {
        let b2 = radiosity::scene::image::read_exr(n)?;
        // Name the file whose size is off (compare_with_halves only says that one is).
        for (p, img) in [(reference, &b), (n, &b2)] {
            if (img.width, img.height) != (a.width, a.height) {
                return Err(size_error(p, img));
            }
        }
        let m = compare::compare_with_halves(&a, &b, &b2).ok_or_else(|| size_error(n, &b2))?;
        say!(
            "relative RMSE {:.4} ({:.2} %, resolution {:.2} %), the reference's noise ({:.2} %) subtracted; {:.2} % against the mean of the halves",
            m.relative_rmse,
            100.0 * m.relative_rmse,
            100.0 * m.resolution,
            100.0 * m.reference_noise,
            100.0 * m.relative_rmse_raw
        );
        say!("mean luminance bias {:+.3} %", 100.0 * m.mean_bias);
        say!("{}", serde_json::to_string(&m)?);
        // The difference image is against the mean of the halves (sizes checked above).
        return match (diff, compare::mean_image(&b, &b2)) {
            (Some(_), Some(mean)) => write_diff(&a, &mean, diff, range),
            _ => Ok(()),
        };
    }
    let m = compare::compare(&a, &b).ok_or_else(|| size_error(reference, &b))?;
    say!(
        "relative RMSE {:.4} ({:.2} %)",
        m.relative_rmse,
        100.0 * m.relative_rmse
    );
    say!("max abs error {:.4} W/(sr m^2)", m.max_abs_error);
    say!("mean luminance bias {:+.3} %", 100.0 * m.mean_bias);
    say!("{}", serde_json::to_string(&m)?);
    write_diff(&a, &b, diff, range)
}

fn write_diff(
    a: &radiosity::render::Image,
    b: &radiosity::render::Image,
    diff: Option<&std::path::Path>,
    range: f64,
) -> Result<()> {
    use radiosity::render::compare;
    if let Some(p) = diff {
        if range.is_nan() || range <= 0.0 {
            bail!("--range must be positive");
        }
        export::image::write_png_rgb8(
            p,
            &compare::difference_image(a, b, range),
            a.width,
            a.height,
        )?;
        say!("wrote {}", p.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let threads = match &cli.command {
        Command::Render(a) => a.threads,
        Command::Bench(b) => b.threads,
        _ => None,
    };
    if let Some(t) = threads {
        if t == 0 {
            eprintln!("error: --threads must be at least 1");
            return ExitCode::from(2);
        }
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
        {
            eprintln!("error: cannot start {t} threads: {e}");
            return ExitCode::FAILURE;
        }
    }
    let result = match cli.command {
        Command::Render(a) => render(a),
        Command::Scene { scene, out } => scene_cmd(&scene, &out),
        Command::Bench(b) => bench::run(b),
        Command::View { glb, port } => view::serve(&glb, port),
        Command::Compare {
            image,
            reference,
            noise,
            diff,
            range,
        } => compare(&image, &reference, noise.as_deref(), diff.as_deref(), range),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
