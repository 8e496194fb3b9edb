//! PareTO tracing benchmark: a 2D cantilever front 180×60 from vf 1 to 0.3 (goal < 2 s on 2
//! cores) and a 3D cantilever 40×20×10 to vf 0.5 (goal < 1.5 s).
//!
//! `cargo bench --bench explore_bench -- [2d] [3d] [--points]`: solves, inner iterations,
//! seconds per point and the share of multigrid setup; `--points` prints every point.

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
        {
            let mut o = SolverOptions::default();
            if let Some(c) = std::env::var("FEAS_COARSE").ok().and_then(|v| v.parse().ok()) {
                o.multigrid.max_coarse_dofs = c;
            }
            if let Some(c) = std::env::var("FEAS_SWEEPS").ok().and_then(|v| v.parse().ok()) {
                o.multigrid.sweeps = c;
            }
            if let Some(c) = std::env::var("FEAS_OMEGA").ok().and_then(|v| v.parse().ok()) {
                o.multigrid.omega = c;
            }
            if let Some(c) = std::env::var("FEAS_DIRECT").ok().and_then(|v| v.parse().ok()) {
                o.direct_max_dofs = c;
            }
            o
        },
    )
    .expect("model")
}

fn run(name: &str, dims: [usize; 3], min_vf: f64, tol: Option<f64>, verbose: bool) {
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
    let tols = if std::env::var("FEAS_ONE").is_ok() { vec![None] } else { vec![None, Some(1e-6)] };
    for tol in tols {
        if want("2d") {
            run("2D cantilever", [180, 60, 1], 0.3, tol, verbose);
        }
        if want("3d") {
            run("3D cantilever", [40, 20, 10], 0.5, tol, verbose);
        }
    }
}
