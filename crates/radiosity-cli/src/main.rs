//! The `radiosity` command-line tool: arguments -> validated `Settings` ([`args`]), progress
//! bars ([`progress`]), errors and the output files. All the work is in the `radiosity`
//! library.

/// `println!` that ignores a closed stdout (output piped into `head`, say) instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

mod args;
mod bake;
mod bench;
mod compare;
mod progress;
mod view;

use anyhow::Result;
use args::{cli_message, settings_from, Cli, Command, RenderArgs};
use clap::Parser;
use radiosity::export;
use radiosity::pipeline::{self, Source};
use std::process::ExitCode;

/// A folder of this process's own under the system's temporary folder (`PREFIX-PID`),
/// removed when dropped.
pub(crate) struct TempDir(pub(crate) std::path::PathBuf);

impl TempDir {
    pub(crate) fn new(prefix: &str) -> Result<TempDir> {
        use anyhow::Context as _;
        let dir = std::env::temp_dir().join(format!("{prefix}-{}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create the temporary folder {}", dir.display()))?;
        Ok(TempDir(dir))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// An input scene file in the output folder with an extension this run writes (a baked
/// `NAME.glb` rendered again into its own folder) could be replaced by the run's outputs:
/// refused before any work, naming the file.
pub(crate) fn refuse_inputs_in_the_way(scenes: &[String], out: &std::path::Path) -> Result<()> {
    let Ok(out) = std::fs::canonicalize(out) else {
        return Ok(()); // The folder does not exist yet: nothing in it can be in the way.
    };
    for s in scenes {
        let p = std::path::Path::new(s);
        let written = ["glb", "json", "png", "exr", "csv"];
        let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !written.contains(&ext.to_ascii_lowercase().as_str()) {
            continue;
        }
        if let Ok(c) = std::fs::canonicalize(p) {
            if c.parent() == Some(out.as_path()) {
                anyhow::bail!(
                    "{s}: this input is in the output folder {} and this run writes .{ext} files there, which could replace it; choose another --out",
                    out.display()
                );
            }
        }
    }
    Ok(())
}

fn render(a: RenderArgs) -> Result<()> {
    let settings = settings_from(&a)?;
    let mut source = Source::parse_all(&a.scene);
    if !a.luminaires.is_empty() {
        source = Source::WithLuminaires(Box::new(source), a.luminaires.clone());
    }
    let progress = progress::Progress::new();
    refuse_inputs_in_the_way(&a.scene, &a.out)?;
    // The folder is checked (and locked against a concurrent run) before any work starts.
    let mut set = export::OutputSet::begin(&a.out)?;
    let outcome = pipeline::run_source(&source, &settings, &|e| progress.event(e));
    progress.finish();
    let o = outcome?;
    // Every file is staged first and renamed only when all were written: a failure (disk
    // full, a target blocked by a folder) leaves the previous run's files as they were.
    let name = &o.scene.name;
    let curve = settings.output.curve;
    if let Some(img) = &o.image {
        set.stage_image(name, img, o.exposure_scale, curve)?;
    }
    for (k, img) in o.extra_images.iter().enumerate() {
        set.stage_image(
            &format!("{name}-view{}", k + 2),
            img,
            o.exposure_scale,
            curve,
        )?;
    }
    set.stage_grids(name, &o.grids, &o.report.units)?;
    set.stage_solution(&o.mesh, &o.solution.radiosity, &o.report)?;
    let written = set.commit()?;
    let t = &o.report.timings_s;
    eprintln!(
        "{} patches, {} {} in {:.2}s (load {:.2}, mesh {:.2}, form factors {:.2}, solve {:.2}, render {:.2})",
        o.mesh.patches.len(),
        o.solution.iterations,
        if matches!(settings.solver, radiosity::solve::Solver::Shooting(_)) { "shots" } else { "sweeps" },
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

fn scene_cmd(scene: &str, out: &std::path::Path, glb: bool) -> Result<()> {
    let (scene, warnings) = Source::parse(scene).load()?;
    for w in warnings {
        eprintln!("warning: {}", w.0);
    }
    let (scene, warnings) = scene.validate()?;
    for w in warnings {
        eprintln!("warning: {}", w.0);
    }
    // Every file's bytes first (the glb can fail on a scene the OBJ writer took), then all
    // staged and renamed together, as render and bake publish: a failure leaves no partial
    // set (nor a previous run's files replaced by some of this one's).
    let mut files = export::scene_obj::scene_files(&scene, scene.camera.as_ref());
    if glb {
        let (bytes, warnings) =
            export::scene_gltf::scene_glb_for(&out.join(format!("{}.glb", scene.name)), &scene)?;
        for w in warnings {
            eprintln!("warning: {}", w.0);
        }
        files.push((format!("{}.glb", scene.name), bytes));
    }
    let mut set = export::OutputSet::begin(out)?;
    for (name, bytes) in &files {
        export::write_atomic(&set.stage(name), bytes)?;
    }
    let written = set.commit()?;
    eprintln!("wrote:");
    for p in written {
        say!("  {}", p.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let threads = match &cli.command {
        Command::Render(a) => a.threads,
        Command::Bake(a) => a.render.threads,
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
        Command::Render(a) => {
            // SIGINT/SIGTERM while writing: remove this run's staged files and lock (the
            // OutputSet's Drop does not run when the process is killed by a signal).
            let out = a.out.clone();
            let _ = ctrlc::set_handler(move || {
                export::remove_partial_outputs(&out);
                std::process::exit(130);
            });
            render(*a)
        }
        Command::Bake(a) => {
            let out = a.render.out.clone();
            let _ = ctrlc::set_handler(move || {
                export::remove_partial_outputs(&out);
                std::process::exit(130);
            });
            bake::run(*a)
        }
        Command::Scene { scene, out, glb } => {
            let o = out.clone();
            let _ = ctrlc::set_handler(move || {
                export::remove_partial_outputs(&o);
                std::process::exit(130);
            });
            scene_cmd(&scene, &out, glb)
        }
        Command::Bench(b) => bench::run(b),
        Command::View { glb, port } => view::serve(&glb, port),
        Command::Compare {
            image,
            reference,
            noise,
            diff,
            range,
        } => compare::compare(&image, &reference, noise.as_deref(), diff.as_deref(), range),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", cli_message(&format!("{e:#}")));
            ExitCode::FAILURE
        }
    }
}
