//! `feasible run [PROBLEM.toml] [--out DIR]`: the whole workflow — plan, prune, explore, check
//! every design, report (report.json and a self-contained index.html) — written atomically.
//!
//! With no problem it runs the built-in 2D hood latch (`data/latch2d.toml`). The resolved
//! problem and its meshes are copied into `DIR/problem.toml` (+ files), so that
//! `feasible check DIR/problem.toml DIR/designs/vf_X.grid` works on its own. Everything is
//! written into `DIR.partial` first and renamed to `DIR` at the end: an interrupted run never
//! leaves a folder that looks complete. `pareto.csv` holds no timings (they are in
//! `report.json`), so a rerun of the same problem writes the same CSV and grids.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;

use super::explore::{
    Column, DesignFiles, Limits, column, plot_front, stop_text, trace_problem, write_csv,
    write_design,
};
use crate::dist::{Communicator, Serial};
use crate::explore::{FrontPoint, Start, StopReason, Undelivered};
use crate::geom::{self, Occupancy};
use crate::problem::Problem;
use crate::report::{GridReport, write_json};
use crate::workflow::{CheckReport, Checker, DesignInput, Plan};

const BUILTIN_PROBLEM: &str = include_str!("../../data/latch2d.toml");
const BUILTIN_ENVELOPE: &[u8] = include_bytes!("../../data/latch2d.obj");

/// Arguments of `feasible run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// The problem file (TOML; see docs/problem-file.md). Without it, the built-in 2D hood latch.
    pub problem: Option<PathBuf>,
    /// Output folder; default `./feasible-out/<problem name>/`. Replaced as a whole at the end.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print only warnings and errors (no plan, progress or summary).
    /// Set from the global `-q/--quiet`.
    #[arg(skip)]
    pub quiet: bool,
}

/// The pruning phase in `report.json`.
#[derive(Serialize)]
struct PruneSummary {
    domain_volume: f64,
    maximal_volume: f64,
    preserved_volume: f64,
    /// Per constraint: name, kind, removed volume, seconds.
    constraints: Vec<ConstraintSummary>,
    section_png: String,
    maximal_stl: String,
    seconds: f64,
}

#[derive(Serialize)]
struct ConstraintSummary {
    name: String,
    kind: String,
    removed_volume: f64,
    seconds: f64,
}

/// One kept design with its files and its check.
#[derive(Serialize)]
pub(crate) struct CheckedDesign {
    files: DesignFiles,
    check: CheckReport,
}

/// `report.json`: every figure of the run.
#[derive(Serialize)]
pub(crate) struct RunReport {
    problem: String,
    name: String,
    grid: GridReport,
    plan: Plan,
    prune: PruneSummary,
    /// The delivered front (within the mass limit and the displacement bound).
    points: Vec<FrontPoint>,
    /// Traced points above the mass limit or the displacement bound: intermediate iterates,
    /// not delivered (no design written or checked).
    undelivered: Vec<Undelivered>,
    stop_reason: StopReason,
    stop_text: String,
    designs: Vec<CheckedDesign>,
    /// Every kept design's mesh, side by side on one plate (one object and build item each).
    front_3mf: Option<String>,
    /// Every kept design passes every requirement with a bound.
    all_ok: bool,
    seconds: Timings,
}

#[derive(Serialize)]
struct Timings {
    prune: f64,
    explore: f64,
    check: f64,
    total: f64,
}

/// Run `feasible run`: `Ok(true)` when every kept design passes every check.
pub fn run(args: &RunArgs) -> Result<bool> {
    run_on(args, &Serial)
}

/// Run `feasible run` as one of the ranks of `comm` (`mpirun`; every rank calls it): they prune
/// together, trace the front together ([`crate::explore::trace_on`]) and check every design
/// together (each check's analysis distributed, [`Checker::on`]) when the solve distributes
/// ([`super::tracing_ranks`]; rank 0 alone otherwise). Only rank 0 writes: the other ranks
/// read the user's problem and its meshes where they are (so the built-in problem, whose
/// envelope only rank 0 writes, runs on rank 0 alone, [`super::run_on`]). Every rank returns
/// rank 0's verdict.
pub fn run_on(args: &RunArgs, comm: &dyn Communicator) -> Result<bool> {
    let t0 = Instant::now();
    let (text, source, base) = match &args.problem {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
            p.clone(),
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (
            BUILTIN_PROBLEM.to_string(),
            PathBuf::from("data/latch2d.toml (built in)"),
            PathBuf::new(),
        ),
    };
    let given = args.problem.is_some();
    run_source_on(
        comm,
        &text,
        &source,
        &base,
        given,
        args.out.clone(),
        args.quiet,
        t0,
        &mut |_, _| ControlFlow::Continue(()),
    )
}

/// [`run`] on problem `text` read from `source` (relative paths start from `base`): a problem
/// `given` by the user (its meshes are copied beside the run's `problem.toml`) or the built-in
/// one; `out` as `--out`, `quiet` as `--quiet`, timings from `t0`. `step(phase, fraction)` is
/// called between the steps of pruning, tracing and checking and may stop the run
/// ([`crate::cancel`]: the error is then [`crate::Error::Cancelled`] and nothing is left).
#[allow(clippy::too_many_arguments)]
pub fn run_source(
    text: &str,
    source: &Path,
    base: &Path,
    given: bool,
    out: Option<PathBuf>,
    quiet: bool,
    t0: Instant,
    step: &mut super::Step<'_>,
) -> Result<bool> {
    run_source_on(&Serial, text, source, base, given, out, quiet, t0, step)
}

/// [`run_source`] as one of the ranks of `comm` ([`run_on`]).
#[allow(clippy::too_many_arguments)]
fn run_source_on(
    comm: &dyn Communicator,
    text: &str,
    source: &Path,
    base: &Path,
    given: bool,
    out: Option<PathBuf>,
    quiet: bool,
    t0: Instant,
    step: &mut super::Step<'_>,
) -> Result<bool> {
    let first = Problem::parse(text, source)?;
    first.check_memory("run", crate::memory::Work::Explore)?;
    let out = out.unwrap_or_else(|| Path::new("feasible-out").join(first.name()));
    if given {
        check_out(&out, source)?;
    }
    let staging = partial_dir(&out)?;
    let mut args = Staged {
        given,
        quiet,
        step,
        comm,
    };
    let result = run_staged(&mut args, t0, text, source, base, &out, &staging);
    if let Err(e) = result {
        // A failed run leaves no staging folder, and its messages name the user's problem
        // file, not the copy the run reads.
        if comm.is_root() {
            let _ = std::fs::remove_dir_all(&staging);
        }
        let copy = staging.join("problem.toml").display().to_string();
        return Err(renamed(&e, &copy, &source.display().to_string()));
    }
    result
}

/// `e` with every `from` in its messages replaced by `to`, keeping what a front end tells
/// errors apart by: the library error inside keeps its kind ([`crate::Error::renamed`]; an
/// infeasible run stays [`crate::Error::Infeasible`]), an I/O error its
/// [`std::io::ErrorKind`], and the contexts above them stay contexts. An error with neither
/// inside becomes one message.
fn renamed(e: &anyhow::Error, from: &str, to: &str) -> anyhow::Error {
    let r = |s: &str| s.replace(from, to);
    let mut contexts = Vec::new();
    let mut inner: Option<anyhow::Error> = None;
    for cause in e.chain() {
        if let Some(lib) = cause.downcast_ref::<crate::Error>() {
            inner = Some(lib.renamed(from, to).into());
            break;
        }
        if let Some(io) = cause.downcast_ref::<std::io::Error>() {
            inner = Some(std::io::Error::new(io.kind(), r(&io.to_string())).into());
            break;
        }
        contexts.push(r(&cause.to_string()));
    }
    let Some(mut out) = inner else {
        return anyhow::anyhow!(r(&format!("{e:#}")));
    };
    for c in contexts.into_iter().rev() {
        out = out.context(c);
    }
    out
}

/// What [`run_staged`] needs of the command line.
struct Staged<'a, 'b> {
    /// A problem given by the user (not the built-in one).
    given: bool,
    /// `--quiet`.
    quiet: bool,
    /// The front end's step callback.
    step: &'a mut super::Step<'b>,
    /// The ranks running together; only rank 0 writes (the others read the user's problem).
    comm: &'a dyn Communicator,
}

/// The run proper, written into `staging` and published to `out` at the end (by rank 0; the
/// other ranks compute with it and write nothing).
fn run_staged(
    args: &mut Staged<'_, '_>,
    t0: Instant,
    text: &str,
    source: &Path,
    base: &Path,
    out: &Path,
    staging: &Path,
) -> Result<bool> {
    let comm = args.comm;
    let problem = if comm.is_root() {
        stage(args, text, source, base, staging)?
    } else {
        Problem::parse(text, source)?
    };
    let quiet = args.quiet;
    let say = move |s: String| {
        if !quiet {
            eprintln!("{s}");
        }
    };
    let root = comm.is_root();

    // Plan.
    let plan = Plan::new(&problem)?;
    say(format!("{plan}"));

    // Prune.
    let tp = Instant::now();
    let (max, _) = super::prune::maximal_observed_on(comm, &problem, args.quiet, args.step)?;
    let spec = max.occupancy.spec;
    if root {
        write_maximal(&problem, &max, staging)?;
    }

    let prune = PruneSummary {
        domain_volume: max.domain.volume(),
        maximal_volume: max.volume(),
        preserved_volume: max.preserved.iter().filter(|&&p| p).count() as f64 * spec.cell_volume(),
        constraints: max
            .provenance
            .iter()
            .map(|p| ConstraintSummary {
                name: p.name.clone(),
                kind: p.kind.clone(),
                removed_volume: p.removed_volume,
                seconds: p.seconds,
            })
            .collect(),
        section_png: "section.png".into(),
        maximal_stl: "maximal.stl".into(),
        seconds: tp.elapsed().as_secs_f64(),
    };
    let prune_seconds = prune.seconds;
    say(format!(
        "pruned: maximal volume {:.4} of the domain's {:.4} in {:.1} s",
        prune.maximal_volume, prune.domain_volume, prune.seconds
    ));

    // Explore.
    let te = Instant::now();
    // Only the maximal element is in the system: exploration never adds material outside it.
    let model = problem.model_on(&max.occupancy)?;
    let mut settings = problem.file.explore.clone();
    settings.term = crate::workflow::classify::explore_terms(&problem)?;
    if settings.designs_at.is_empty() {
        // Keep a design every 0.1 of volume fraction, so that the front can be checked.
        let mut v = 0.9;
        while v > settings.min_volume_fraction + 1e-9 {
            settings.designs_at.push((v * 10.0f64).round() / 10.0);
            v -= 0.1;
        }
    }
    let start = Start::maximal(&max);
    let Some(ranks) = super::tracing_ranks(comm, &model, "run") else {
        return Ok(verdict(comm, false));
    };
    let front = trace_problem(ranks, &problem, &model, &start, &settings, quiet, args.step)?;
    let explore_seconds = te.elapsed().as_secs_f64();
    say(format!(
        "explored: {} front points to vf {:.3} in {:.1} s; {}",
        front.points.len() + front.undelivered.len(),
        front.points.last().map_or(1.0, |p| p.volume_fraction),
        explore_seconds,
        stop_text(&front.stop_reason)
    ));
    if !front.undelivered.is_empty() {
        let count = |f: fn(&Undelivered) -> bool| front.undelivered.iter().filter(|u| f(u)).count();
        say(format!(
            "delivered: {} front points; {} traced designs above the mass limit and {} above the displacement bound are intermediate iterates, not delivered",
            front.points.len(),
            count(|u| u.above_mass_limit),
            count(|u| u.above_max_displacement)
        ));
    }

    // Check every kept design against every requirement.
    let tc = Instant::now();
    let mut checker = Checker::new(&problem)?
        .with_start(max.occupancy.clone())?
        .on(ranks);
    let mut designs = Vec::new();
    let mut meshes = Vec::new();
    let n = front.designs.len();
    for (i, d) in front.designs.iter().enumerate() {
        crate::cancel::check((args.step)("check", i as f64 / n as f64))?;
        let occ = Occupancy {
            spec: model.grid,
            cells: d.density.iter().map(|&x| x >= 0.5).collect(),
        };
        if !root {
            // The check's analysis together; rank 0 evaluates the rows on the delivered files.
            checker.check(&DesignInput::new(
                format!("vf_{:.3}", d.volume_fraction),
                occ,
            ))?;
            continue;
        }
        let (files, mesh) = write_design(&staging.join("designs"), &model, d)?;
        // The grid and, beside it, the mesh that is delivered (the same surface in every
        // mesh file of the design).
        let input = DesignInput::new(&files.grid, occ).with_mesh(&files.stl, mesh.clone());
        let check = checker.check(&input)?;
        meshes.push((format!("vf_{:.3}", d.volume_fraction), mesh));
        designs.push(CheckedDesign { files, check });
    }
    if !root {
        return Ok(verdict(comm, false));
    }
    let report_meshes_empty = meshes.is_empty();
    if !meshes.is_empty() {
        let laid = plate_layout(&meshes);
        let objects: Vec<(&str, &geom::TriMesh)> =
            laid.iter().map(|(n, m)| (n.as_str(), m)).collect();
        let bytes = geom::io::write_3mf_objects(&objects)
            .map_err(|m| crate::Error::format(staging.join("front.3mf"), m))?;
        std::fs::write(staging.join("front.3mf"), bytes)
            .with_context(|| format!("cannot write {}", staging.join("front.3mf").display()))?;
    }
    let check_seconds = tc.elapsed().as_secs_f64();
    let all_ok = designs.iter().all(|d| d.check.all_ok);
    for d in designs.iter().filter(|d| !d.check.all_ok) {
        let failed: Vec<&str> = d
            .check
            .rows
            .iter()
            .filter(|r| r.ok == Some(false))
            .map(|r| r.name.as_str())
            .collect();
        eprintln!(
            "warning: the design at vf {:.3} fails {}",
            d.files.volume_fraction,
            failed.join(", ")
        );
    }

    // Outputs: the front with one feasibility column per checked requirement.
    let columns = feasibility_columns(&front.points, &designs);
    write_csv(
        &staging.join("pareto.csv"),
        &front,
        Limits::of(&settings, false),
        &columns,
        false,
    )?;
    plot_front(
        &staging.join("pareto.svg"),
        &staging.join("pareto.png"),
        &front,
        &problem.name(),
    )?;
    let report = RunReport {
        problem: source.display().to_string(),
        name: problem.name(),
        grid: GridReport::new(&spec, problem.dim()),
        plan,
        prune,
        points: front.points.clone(),
        undelivered: front.undelivered.clone(),
        stop_text: stop_text(&front.stop_reason),
        stop_reason: front.stop_reason.clone(),
        front_3mf: (!report_meshes_empty).then(|| "front.3mf".to_string()),
        designs,
        all_ok,
        seconds: Timings {
            prune: prune_seconds,
            explore: explore_seconds,
            check: check_seconds,
            total: t0.elapsed().as_secs_f64(),
        },
    };
    write_json(&staging.join("report.json"), &report)?;
    crate::report::html::write_index(staging, &report_json(&report)?)?;
    publish(staging, out)?;
    say(format!(
        "{}: {} designs checked, {}; {:.1} s; open {}",
        problem.name(),
        report.designs.len(),
        if all_ok {
            "all pass every requirement".to_string()
        } else {
            "SOME FAIL (see the check table)".to_string()
        },
        t0.elapsed().as_secs_f64(),
        out.join("index.html").display()
    ));
    Ok(verdict(comm, all_ok))
}

/// Rank 0's verdict `ok` on every rank (a broadcast: the other ranks call it when their share
/// is done and wait there for rank 0's files).
fn verdict(comm: &dyn Communicator, ok: bool) -> bool {
    let mut v = [f64::from(u8::from(ok))];
    comm.broadcast_f64(&mut v);
    v[0] == 1.0
}

/// Rank 0's staging folder, made afresh with the problem copied into it (its meshes beside
/// it, or the built-in envelope), and the problem read from there.
fn stage(
    args: &Staged<'_, '_>,
    text: &str,
    source: &Path,
    base: &Path,
    staging: &Path,
) -> Result<Problem> {
    if staging.exists() {
        std::fs::remove_dir_all(staging)
            .with_context(|| format!("cannot remove the stale {}", staging.display()))?;
    }
    std::fs::create_dir_all(staging.join("designs"))
        .with_context(|| format!("cannot create {}", staging.display()))?;
    let resolved = if args.given {
        copy_problem(text, source, base, staging)?
    } else {
        std::fs::write(staging.join("latch2d.obj"), BUILTIN_ENVELOPE)
            .with_context(|| format!("cannot write into {}", staging.display()))?;
        text.to_string()
    };
    let problem_path = staging.join("problem.toml");
    std::fs::write(&problem_path, &resolved)
        .with_context(|| format!("cannot write {}", problem_path.display()))?;
    Ok(Problem::read(&problem_path)?)
}

/// The maximal element's files in `staging`: its grid, surface and section picture.
fn write_maximal(
    problem: &Problem,
    max: &crate::prune::MaximalElement,
    staging: &Path,
) -> Result<()> {
    let spec = max.occupancy.spec;
    max.occupancy
        .write_grid(Some(&max.preserved), &staging.join("maximal.grid"))?;
    geom::save_mesh(
        &super::prune::export_mesh(
            problem,
            geom::isosurface::occupancy_surface(&max.occupancy)?,
            &spec,
        ),
        staging.join("maximal.stl"),
    )?;
    crate::report::sections_png(
        &staging.join("section.png"),
        &spec,
        &super::prune::maximal_paint(max),
        crate::report::sections_scale(&spec),
    )?;
    Ok(())
}

/// The kept designs side by side on a print plate, for `front.3mf`: each moved (a translation
/// only, baked into its vertices) so that its box starts at `z = 0`, `y = 0` and a gap of a
/// tenth of the largest box side (at least 2 mm) after the previous one along `x`.
fn plate_layout(meshes: &[(String, geom::TriMesh)]) -> Vec<(String, geom::TriMesh)> {
    let boxes: Vec<geom::Aabb> = meshes.iter().map(|(_, m)| m.bounds()).collect();
    let largest = boxes
        .iter()
        .map(|b| b.size().max_element())
        .fold(0.0, f64::max);
    let gap = (0.1 * largest).max(2.0);
    let mut x = 0.0;
    meshes
        .iter()
        .zip(&boxes)
        .map(|((name, m), b)| {
            let shift = glam::DVec3::new(x - b.min.x, -b.min.y, -b.min.z);
            x += b.size().x + gap;
            let mut moved = m.clone();
            for p in &mut moved.vertices {
                *p += shift;
            }
            (name.clone(), moved)
        })
        .collect()
}

/// The report as a JSON value (what the HTML page reads).
fn report_json(r: &RunReport) -> Result<serde_json::Value> {
    Ok(serde_json::to_value(r)?)
}

/// `DIR.partial` beside `DIR`.
fn partial_dir(out: &Path) -> Result<PathBuf> {
    let name = out
        .file_name()
        .and_then(|n| n.to_str())
        .filter(|n| !n.is_empty() && *n != "." && *n != "..")
        .with_context(|| {
            format!(
                "--out {}: give a folder name (e.g. out/latch), not a root or `..`",
                out.display()
            )
        })?;
    Ok(out.with_file_name(format!(".{name}.partial")))
}

/// Replace `out` by the finished `staging` folder.
fn publish(staging: &Path, out: &Path) -> Result<()> {
    if out.exists() {
        std::fs::remove_dir_all(out)
            .with_context(|| format!("cannot replace {} (remove it by hand)", out.display()))?;
    }
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    std::fs::rename(staging, out)
        .with_context(|| format!("cannot move {} to {}", staging.display(), out.display()))
}

/// Mesh-file extensions whose string values are copied beside `problem.toml`.
const MESH_EXTENSIONS: [&str; 6] = ["obj", "stl", "gltf", "glb", "3mf", "grid"];

/// The problem text with every referenced mesh file copied into `dir` (flat, by file name) and
/// its path rewritten to that name.
fn copy_problem(text: &str, source: &Path, base: &Path, dir: &Path) -> Result<String> {
    let mut table: toml::Table = text
        .parse()
        .with_context(|| format!("{}: not a TOML file", source.display()))?;
    let mut copied: Vec<(PathBuf, String)> = Vec::new();
    for (_, v) in table.iter_mut() {
        rewrite(v, base, dir, &mut copied)?;
    }
    Ok(toml::to_string_pretty(&table)?)
}

fn rewrite(
    v: &mut toml::Value,
    base: &Path,
    dir: &Path,
    copied: &mut Vec<(PathBuf, String)>,
) -> Result<()> {
    match v {
        toml::Value::String(s) => {
            let p = Path::new(s.as_str());
            let is_mesh = p
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| MESH_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
            let full = if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            };
            if !is_mesh || !full.is_file() {
                return Ok(());
            }
            if let Some((_, name)) = copied.iter().find(|(f, _)| *f == full) {
                *s = name.clone();
                return Ok(());
            }
            let stem = p.file_name().and_then(|n| n.to_str()).unwrap_or("mesh");
            let mut name = stem.to_string();
            let mut k = 1;
            while copied.iter().any(|(_, n)| *n == name) {
                name = format!("{k}_{stem}");
                k += 1;
            }
            std::fs::copy(&full, dir.join(&name)).with_context(|| {
                format!("cannot copy {} into {}", full.display(), dir.display())
            })?;
            copied.push((full, name.clone()));
            *s = name;
        }
        toml::Value::Array(a) => {
            for x in a {
                rewrite(x, base, dir, copied)?;
            }
        }
        toml::Value::Table(t) => {
            for (_, x) in t.iter_mut() {
                rewrite(x, base, dir, copied)?;
            }
        }
        _ => {}
    }
    Ok(())
}

/// One `NAME_feasible` column per requirement with a bound, filled at the points whose design
/// was kept and checked (empty elsewhere), and `all_feasible`.
fn feasibility_columns(points: &[FrontPoint], designs: &[CheckedDesign]) -> Vec<Column> {
    let at = |d: &CheckedDesign| {
        points
            .iter()
            .position(|p| (p.volume_fraction - d.files.volume_fraction).abs() < 1e-12)
    };
    let mut names: Vec<String> = Vec::new();
    for d in designs {
        for r in d.check.rows.iter().filter(|r| r.ok.is_some()) {
            if !names.contains(&r.name) {
                names.push(r.name.clone());
            }
        }
    }
    let mut cols: Vec<Column> = names
        .iter()
        .map(|n| (format!("{}_feasible", column(n)), vec![None; points.len()]))
        .collect();
    let mut all = vec![None; points.len()];
    for d in designs {
        let Some(i) = at(d) else { continue };
        for (c, n) in cols.iter_mut().zip(&names) {
            c.1[i] = d.check.row(n).and_then(|r| r.ok);
        }
        all[i] = Some(d.check.all_ok);
    }
    cols.push(("all_feasible".into(), all));
    cols
}

/// Refuse an output folder that is the problem's own folder (it is replaced as a whole).
pub(crate) fn check_out(out: &Path, problem: &Path) -> Result<()> {
    if let (Ok(a), Some(Ok(b))) = (
        out.canonicalize(),
        problem.parent().map(|p| p.canonicalize()),
    ) && a == b
    {
        bail!(
            "--out {} is the problem's folder, which `run` would replace: choose another folder",
            out.display()
        );
    }
    Ok(())
}
