//! PareTO tracing benchmark: a 2D cantilever front 180×60 from vf 1 to 0.3 (goal < 2 s on 2
//! cores) and a 3D cantilever 40×20×10 to vf 0.5 (goal < 1.5 s).
//!
//! `cargo bench --bench explore_bench -- [2d] [3d] [top88] [3d-large] [1m] [--points] [-v]
//! [--no-top88] [--default-tolerance]`:
//! solves, inner iterations, seconds per point, solves per point and the share of multigrid
//! setup; `--points` prints every point, `-v` the solver's debug timings. With `2d` (or
//! `top88`), GNU Octave's top88 (benches/top88.m: SIMP, the same 180×60 cantilever, to vf 0.5)
//! runs in the same process when `octave-cli` is on PATH, and our time is reported as a ratio
//! to its. Opt-in: `3d-large` (96×48×48 to vf 0.3, goal < 5 min) and `1m` (200×100×50 = 10^6
//! elements to vf 0.3, goal < 20 min), with peak memory. The 2D and 3D fronts run at the
//! model's CG tolerance and at 1e-6; `--default-tolerance` skips the 1e-6 runs.

mod common;

use feasible::explore::{self, Settings, Start};
use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support};
use feasible::geom::GridSpec;
use glam::DVec3;

fn cantilever(dims: [usize; 3]) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).expect("grid");
    let planar = dims[2] == 1;
    let (at, f) = if planar {
        (
            DVec3::new(dims[0] as f64, dims[1] as f64 / 2.0, 0.0),
            DVec3::new(0.0, -1.0, 0.0),
        )
    } else {
        (
            DVec3::new(dims[0] as f64, dims[1] as f64 / 2.0, dims[2] as f64 / 2.0),
            DVec3::new(0.0, 0.0, -1.0),
        )
    };
    let wall = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").expect("face")),
        fix: [true; 3],
    };
    let tip = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Point(at),
        kind: LoadKind::Force(f),
    };
    Model::new(
        grid,
        Material::default(),
        &[wall],
        &[tip],
        SolverOptions::default(),
    )
    .expect("model")
}

/// Trace one front and print its statistics; returns the wall time in seconds.
fn run(name: &str, dims: [usize; 3], min_vf: f64, tol: Option<f64>, verbose: bool) -> f64 {
    let model = cantilever(dims);
    let settings = Settings {
        min_volume_fraction: min_vf,
        solver_tolerance: tol,
        ..Settings::default()
    };
    let cpu0 = common::cpu_seconds();
    let (front, secs) = common::timed(|| {
        explore::trace(
            &model,
            &Start::domain(&model),
            &settings,
            &mut [],
            &[],
            &mut |_| {},
        )
        .expect("trace")
    });
    let cpu = common::cpu_seconds() - cpu0;
    let pts = &front.points;
    let solves: usize = pts.iter().map(|p| p.solves).sum();
    let inner: usize = pts.iter().map(|p| p.inner_iterations).sum();
    let cg: usize = pts.iter().map(|p| p.cg_iterations).sum();
    let setup: f64 = pts.iter().map(|p| p.setup_seconds).sum();
    let solve: f64 = pts.iter().map(|p| p.solve_seconds).sum();
    let last = pts.last().expect("a point");
    println!(
        "{name} {:?}, CG tolerance {:.0e}: {} points to vf {:.3} (C/C0 {:.3}), {solves} solves, {inner} inner iterations, \
         {cg} CG iterations; {secs:.3} s total ({cpu:.2} s CPU), {:.3} s per point, {:.4} s per solve, solves {:.1}% of the time, setup {:.1}%; \
         stop: {:?}",
        dims,
        tol.unwrap_or(model.options.tolerance),
        pts.len(),
        last.volume_fraction,
        last.compliance / pts[0].compliance,
        secs / pts.len() as f64,
        secs / solves as f64,
        100.0 * solve / secs,
        100.0 * setup / secs,
        front.stop_reason
    );
    println!(
        "  solves per point {:.2} (the start excluded: {:.2}); setup {:.1}% of solve time; peak RSS {:.0} MiB",
        solves as f64 / pts.len() as f64,
        (solves - 1) as f64 / (pts.len() - 1).max(1) as f64,
        100.0 * setup / solve,
        common::peak_rss_mib()
    );
    if verbose {
        for p in pts {
            println!(
                "  vf {:.4} C {:.4} inner {:2} solves {:2} cg {:4} {:.3} s (setup {:.3} s)",
                p.volume_fraction,
                p.compliance,
                p.inner_iterations,
                p.solves,
                p.cg_iterations,
                p.seconds,
                p.setup_seconds
            );
        }
    }
    secs
}

/// GNU Octave's top88 (benches/top88.m) on the 2D cantilever grid to `vf`: the wall time of the
/// whole Octave process and the line top88 prints, or why it did not run.
fn top88(nelx: usize, nely: usize, vf: f64) -> Result<(f64, String), String> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/benches");
    let script = format!("top88({nelx},{nely},{vf},3,1.5,1,'cantilever');");
    let (out, secs) = common::timed(|| {
        std::process::Command::new("octave-cli")
            .args(["-q", "--no-init-file", "--path", dir, "--eval", &script])
            .output()
    });
    let out = out.map_err(|e| format!("octave not found ({e})"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    match text.lines().find(|l| l.starts_with("top88")) {
        Some(l) => Ok((secs, l.to_string())),
        None => Err(format!(
            "octave failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )),
    }
}

/// `-v`: the library's `log::debug!` timings on stderr.
struct StderrLog;

impl log::Log for StderrLog {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }
    fn log(&self, r: &log::Record) {
        eprintln!("[{}] {}", r.level(), r.args());
    }
    fn flush(&self) {}
}

static LOGGER: StderrLog = StderrLog;

fn main() {
    if std::env::args().any(|a| a == "-v") {
        let _ = log::set_logger(&LOGGER);
        log::set_max_level(log::LevelFilter::Debug);
    }
    let args: Vec<String> = common::args().into_iter().filter(|a| a != "-v").collect();
    let verbose = std::env::args().any(|a| a == "--points");
    let want = |s: &str| args.is_empty() || args.iter().any(|a| a == s);
    if let Ok(l) = std::fs::read_to_string("/proc/loadavg") {
        println!("load average: {}", l.trim());
    }
    println!("rayon threads: {}", rayon::current_num_threads());
    let tols = if std::env::args().any(|a| a == "--default-tolerance") {
        vec![None]
    } else {
        vec![None, Some(1e-6)]
    };
    let mut ours_2d = None;
    for tol in tols {
        if want("2d") {
            let t = run("2D cantilever", [180, 60, 1], 0.3, tol, verbose);
            ours_2d.get_or_insert(t);
        }
        if want("3d") {
            run("3D cantilever", [40, 20, 10], 0.5, tol, verbose);
        }
    }
    // Opt-in: the large fronts (minutes).
    if args.iter().any(|a| a == "3d-large") {
        run("3D cantilever (large)", [96, 48, 48], 0.3, None, verbose);
    }
    if args.iter().any(|a| a == "1m") {
        run(
            "3D cantilever (10^6 elements)",
            [200, 100, 50],
            0.3,
            None,
            verbose,
        );
    }
    let no_top88 = std::env::args().any(|a| a == "--no-top88");
    if (want("top88") || want("2d")) && !no_top88 {
        let octave = std::process::Command::new("octave-cli")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        if !octave {
            println!("top88 skipped: octave not found");
            return;
        }
        match top88(180, 60, 0.5) {
            Ok((secs, line)) => {
                println!("{line} (Octave process {secs:.2} s wall)");
                if let Some(ours) = ours_2d {
                    println!(
                        "2D 180x60: our front to vf 0.3 {ours:.3} s vs top88 to vf 0.5 {secs:.2} s: \
                         ratio {:.4} (top88 / ours {:.0}x)",
                        ours / secs,
                        secs / ours
                    );
                }
            }
            Err(why) => println!("top88 skipped: {why}"),
        }
    }
}
