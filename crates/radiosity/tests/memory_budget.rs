//! The hierarchical solver's memory budget is an invariant (issue 15): a runaway refinement
//! (smallest element area 1e-300, tolerance 1e-12) at a small budget coarsens the tolerance
//! with a warning instead of growing until an allocation aborts, and the process's peak
//! resident memory stays under the budget plus a stated margin.
//!
//! The peak is the kernel's high-water mark (`VmHWM` in /proc/self/status, Linux only), so it
//! is measured in a child process that runs only the solve: this test binary re-executes
//! itself with a filter and `RADIOSITY_RSS_CHILD` set, and the child prints its high-water
//! mark before and after.

use radiosity::pipeline::{self, Event};
use radiosity::scene::builtin;
use radiosity::settings::Settings;
use radiosity::solve::hierarchical::HierarchySettings;
use radiosity::solve::Solver;
use std::time::Instant;

const MIB: u64 = 1 << 20;

/// What the process may hold beyond the solver's budget: the binary, the scene and its BVH,
/// the thread pool's stacks, the allocator's slack, and the patch mesh and report made from
/// the leaves after the solver's own data is freed.
const MARGIN: u64 = 24 * MIB;

/// A refinement that would never end: tolerance 1e-12 and no smallest element to speak of.
fn runaway(budget: u64) -> Settings {
    let mut settings = Settings {
        solver: Solver::Hierarchical(HierarchySettings {
            tolerance: 1e-12,
            min_area: 1e-300,
            ..Default::default()
        }),
        memory_budget_bytes: budget,
        ..Settings::default()
    };
    settings.render.enabled = false;
    settings
}

#[test]
fn a_runaway_refinement_coarsens_within_the_budget() {
    let budget = 32 * MIB;
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let t = Instant::now();
        let o = pool.install(|| pipeline::run(builtin::cornell_box(), &runaway(budget), &|_| {}));
        (o, t.elapsed().as_secs_f64())
    };
    let (o, secs) = run(3);
    let o = match o {
        Ok(o) => o,
        Err(e) => {
            // Giving up is allowed too, with a message that names the setting.
            let m = e.to_string();
            eprintln!("{m} ({secs:.1} s)");
            assert!(m.contains("memory_budget_bytes"), "{m}");
            return;
        }
    };
    let h = o.report.hierarchy.as_ref().unwrap();
    eprintln!(
        "tolerance {:e}, {} elements, {} links, structural peak {} bytes, {secs:.1} s",
        h.tolerance, h.elements, h.links, h.peak_bytes
    );
    assert!(h.tolerance > 1e-9, "tolerance {}", h.tolerance);
    assert!(h.peak_bytes <= budget);
    assert!(o.warnings.iter().any(|w| w.contains("memory budget")));
    // Where the budget stops an attempt depends on counts, not on timing: one thread gives
    // the same coarsening and the same solution.
    let (one, _) = run(1);
    let one = one.unwrap();
    assert_eq!(
        one.report.hierarchy.as_ref().unwrap().tolerance,
        h.tolerance
    );
    assert_eq!(one.solution.radiosity, o.solution.radiosity);
}

#[test]
fn a_budget_below_the_scene_itself_is_an_error_naming_the_setting() {
    let e = pipeline::run(builtin::cornell_box(), &runaway(4096), &|_| {})
        .err()
        .expect("a 4 KiB budget cannot hold the Cornell box");
    let m = e.to_string();
    assert!(m.contains("memory_budget_bytes"), "{m}");
}

/// The value of `field` (kB) in /proc/self/status, in bytes.
fn status_bytes(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    let kb: u64 = line[field.len()..]
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024)
}

const CHILD: &str = "RADIOSITY_RSS_CHILD";

/// In the child: the runaway solve at the budget in `CHILD`, then the high-water mark.
#[test]
fn rss_child() {
    let Some(budget) = std::env::var(CHILD).ok().and_then(|v| v.parse().ok()) else {
        return;
    };
    let before = status_bytes("VmHWM:").unwrap_or(0);
    let stage = |e: Event| {
        if let Event::Stage { name, .. } = e {
            eprintln!(
                "stage {name}: VmRSS {} MiB",
                status_bytes("VmRSS:").unwrap_or(0) / MIB
            );
        }
    };
    let o = pipeline::run(builtin::cornell_box(), &runaway(budget), &stage);
    let tolerance = o
        .as_ref()
        .ok()
        .and_then(|o| o.report.hierarchy.as_ref())
        .map_or(f64::NAN, |h| h.tolerance);
    let after = status_bytes("VmHWM:").unwrap_or(0);
    println!("RSS-RESULT before={before} peak={after} tolerance={tolerance:e}");
}

#[test]
fn peak_rss_stays_under_the_budget() {
    if status_bytes("VmHWM:").is_none() {
        eprintln!("no /proc/self/status VmHWM here: skipped");
        return;
    }
    for budget in [48 * MIB, 96 * MIB] {
        let exe = std::env::current_exe().unwrap();
        let out = std::process::Command::new(exe)
            .args(["--exact", "rss_child", "--nocapture", "--test-threads", "1"])
            .env(CHILD, budget.to_string())
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        eprint!("{}", String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "child failed: {stdout}");
        let line = stdout
            .lines()
            .find_map(|l| l.split_once("RSS-RESULT ").map(|x| x.1))
            .unwrap_or_else(|| panic!("no result from the child: {stdout}"));
        let field = |k: &str| -> f64 {
            line.split_whitespace()
                .find_map(|w| w.strip_prefix(k))
                .and_then(|v| v.parse().ok())
                .unwrap()
        };
        let (before, peak) = (field("before=") as u64, field("peak=") as u64);
        eprintln!(
            "budget {} MiB: peak RSS {:.1} MiB (at start {:.1} MiB), tolerance {:e}",
            budget / MIB,
            peak as f64 / MIB as f64,
            before as f64 / MIB as f64,
            field("tolerance=")
        );
        assert!(
            peak <= budget + MARGIN,
            "peak RSS {peak} over the budget {budget} + margin {MARGIN}"
        );
    }
}
