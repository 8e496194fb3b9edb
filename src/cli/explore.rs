//! `feasible explore PROBLEM.toml --out DIR [--from PRUNE_DIR]`: Phase 2, the Pareto front of
//! compliance against volume inside the maximal element, with a design at chosen volume fractions.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use crate::dist::{Communicator, Serial};
use crate::explore::{
    self, Design, Event, FrontPoint, ParetoFront, Progress, Start, StopReason, build_filter,
    build_term,
};
use crate::fea::Model;
use crate::geom::{self, Occupancy};
use crate::problem::Problem;
use crate::report::{GridReport, write_json};

/// Arguments of `feasible explore`.
#[derive(Args, Debug)]
pub struct ExploreArgs {
    /// The problem file (TOML; see docs/problem-file.md, section `[explore]`).
    pub problem: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Start from the maximal element a previous `feasible prune` wrote to this folder
    /// (`maximal.grid`). Without it the problem's pointwise constraints are pruned first (the
    /// whole domain is the start when there are none).
    #[arg(long)]
    pub from: Option<PathBuf>,
    /// Print only warnings and errors (no progress bar, no summary).
    /// Set from the global `-q/--quiet`.
    #[arg(skip)]
    pub quiet: bool,
}

/// `front.json`: the traced front and why it stopped.
#[derive(Serialize)]
struct FrontReport<'a> {
    problem: String,
    grid: GridReport,
    start: &'static str,
    start_volume: f64,
    points: &'a [FrontPoint],
    /// Traced points above the mass limit or the displacement bound (not delivered).
    undelivered: &'a [explore::Undelivered],
    stop_reason: &'a StopReason,
    designs: Vec<DesignFiles>,
    seconds: f64,
}

/// The files written for one kept design (paths relative to the output folder).
#[derive(Clone, Serialize)]
pub(super) struct DesignFiles {
    pub(super) volume_fraction: f64,
    pub(super) grid: String,
    pub(super) stl: String,
    pub(super) glb: String,
    /// The same mesh as 3MF (millimetres, transforms baked in), for slicers.
    pub(super) threemf: String,
    pub(super) png: String,
    pub(super) mesh_volume: f64,
    pub(super) triangles: usize,
}

/// Run `feasible explore`.
pub fn run(args: &ExploreArgs) -> Result<()> {
    run_on(args, &Serial)
}

/// Run `feasible explore` as one of the ranks of `comm` (`mpirun`; every rank calls it): they
/// prune together, trace together ([`explore::trace_on`]: the solves distributed, the rest
/// replicated; rank 0 alone where the solve does not distribute, [`super::tracing_ranks`]),
/// and rank 0 writes the files.
pub fn run_on(args: &ExploreArgs, comm: &dyn Communicator) -> Result<()> {
    let t0 = Instant::now();
    let problem = Problem::read(&args.problem)?;
    problem.check_memory("explore", crate::memory::Work::Explore)?;
    let model = problem.model()?;
    let (start, start_kind) = start_set(&problem, &model, args.from.as_deref(), || {
        Ok(super::prune::maximal_with_progress(comm, &problem, args.quiet)?.0)
    })?;
    // Only the start set is in the system: exploration never adds material outside it.
    let model = problem.model_on(&start.occupancy)?;
    let settings = &settings_of(&problem)?;
    let Some(ranks) = super::tracing_ranks(comm, &model, "explore") else {
        comm.barrier();
        return Ok(());
    };
    let front = trace_problem(
        ranks,
        &problem,
        &model,
        &start,
        settings,
        args.quiet,
        &mut |_, _| std::ops::ControlFlow::Continue(()),
    )?;
    if !comm.is_root() {
        // Rank 0 writes; an error there ends every rank.
        comm.barrier();
        return Ok(());
    }

    std::fs::create_dir_all(args.out.join("designs"))
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    write_csv(
        &args.out.join("pareto.csv"),
        &front,
        Limits::of(settings, true),
        &[],
        true,
    )?;
    plot_front(
        &args.out.join("pareto.svg"),
        &args.out.join("pareto.png"),
        &front,
        &problem.name(),
    )?;
    let mut designs = Vec::new();
    for d in &front.designs {
        designs.push(write_design(&args.out.join("designs"), &model, d)?.0);
    }
    let report = FrontReport {
        problem: args.problem.display().to_string(),
        grid: GridReport::new(&model.grid, problem.dim()),
        start: start_kind,
        start_volume: start.occupancy.volume(),
        points: &front.points,
        undelivered: &front.undelivered,
        stop_reason: &front.stop_reason,
        designs,
        seconds: t0.elapsed().as_secs_f64(),
    };
    write_json(&args.out.join("front.json"), &report)?;
    if !args.quiet {
        let last = front.points.last();
        eprintln!(
            "{} front points from vf 1 to {:.3} (compliance {} → {}), stopped: {}; {} designs; {:.1} s; wrote {}",
            front.points.len(),
            last.map_or(1.0, |p| p.volume_fraction),
            crate::report::sci(front.points.first().map_or(0.0, |p| p.compliance), 5),
            crate::report::sci(last.map_or(0.0, |p| p.compliance), 5),
            stop_text(&front.stop_reason),
            front.designs.len(),
            report.seconds,
            args.out.display()
        );
    }
    comm.barrier();
    Ok(())
}

/// Validate `settings`, build its terms and filters, and trace the front of `model` from
/// `start` on the ranks of `comm` with a progress bar (hidden when `quiet`) and
/// `step("explore", fraction)` at every iteration, which may stop the trace; errors name the
/// problem's table.
pub(super) fn trace_problem(
    comm: &dyn Communicator,
    problem: &Problem,
    model: &Model,
    start: &Start,
    settings: &explore::Settings,
    quiet: bool,
    step: &mut super::Step<'_>,
) -> Result<ParetoFront> {
    let bar = super::progress(quiet, 100, "explore");
    let min_vf = settings.min_volume_fraction;
    let mut observer = |p: &Progress| {
        let done = done_fraction(p, min_vf);
        bar.set_position((100.0 * done) as u64);
        let what = match &p.event {
            Event::Retry(why) => format!("retry with a smaller step: {why}"),
            _ => format!("inner iteration {}", p.inner_iteration),
        };
        bar.set_message(format!(
            "vf {:.3}, compliance {}, {what}",
            p.volume_fraction,
            crate::report::sci(p.compliance, 5)
        ));
        step("explore", done)
    };
    let front = trace_observed_on(comm, problem, model, start, settings, &mut observer)?;
    bar.finish_and_clear();
    Ok(front)
}

/// How far a trace that stops at `min_vf` has come, in [0, 1], at progress `p`.
pub fn done_fraction(p: &Progress, min_vf: f64) -> f64 {
    ((1.0 - p.volume_fraction) / (1.0 - min_vf)).clamp(0.0, 1.0)
}

/// [`trace_problem`] with any observer instead of the progress bar: it sees every iteration
/// and may stop the trace ([`crate::cancel`]). Model warnings go to stderr.
pub fn trace_observed<R: crate::cancel::Flow>(
    problem: &Problem,
    model: &Model,
    start: &Start,
    settings: &explore::Settings,
    observer: &mut impl FnMut(&Progress) -> R,
) -> Result<ParetoFront> {
    trace_observed_on(&Serial, problem, model, start, settings, observer)
}

/// [`trace_observed`] on the ranks of `comm` (every rank calls it): model warnings from rank 0
/// only.
pub fn trace_observed_on<R: crate::cancel::Flow>(
    comm: &dyn Communicator,
    problem: &Problem,
    model: &Model,
    start: &Start,
    settings: &explore::Settings,
    observer: &mut impl FnMut(&Progress) -> R,
) -> Result<ParetoFront> {
    settings
        .validate(model)
        .map_err(|e| problem.err(format!("[explore]: {e}")))?;
    let mut terms = settings
        .term
        .iter()
        .map(|t| build_term(t, model, problem.base()))
        .collect::<crate::Result<Vec<_>>>()
        .map_err(|e| problem.err(format!("[[explore.term]]: {e}")))?;
    let filters = settings
        .filter
        .iter()
        .map(|f| build_filter(f, &model.grid))
        .collect::<crate::Result<Vec<_>>>()
        .map_err(|e| problem.err(format!("[[explore.filter]]: {e}")))?;
    if comm.is_root() {
        for w in &model.warnings {
            eprintln!("warning: {w}");
        }
    }
    // The error keeps its kind (infeasible, numerical) under the file's name.
    let traced = explore::trace_on(comm, model, start, settings, &mut terms, &filters, observer);
    traced.map_err(|e| match e {
        crate::Error::Cancelled => e.into(),
        e => anyhow::Error::new(e).context(problem.path.display().to_string()),
    })
}

/// The explore settings of `problem` with the terms its requirements imply
/// ([`crate::workflow::classify::explore_terms`]).
pub fn settings_of(problem: &Problem) -> Result<explore::Settings> {
    let mut settings = problem.file.explore.clone();
    settings.term = crate::workflow::classify::explore_terms(problem)?;
    Ok(settings)
}

/// The start set: a previous prune's maximal element (`from`, a folder with `maximal.grid`),
/// the problem pruned now (by `prune`, when it has pointwise constraints), or the domain; and
/// its kind in words.
pub fn start_set(
    problem: &Problem,
    model: &Model,
    from: Option<&Path>,
    prune: impl FnOnce() -> crate::Result<crate::prune::MaximalElement>,
) -> Result<(Start, &'static str)> {
    let spec = model.grid;
    if let Some(dir) = from {
        let path = dir.join("maximal.grid");
        let (occ, preserved) = Occupancy::read_grid(&path)?;
        let preserved = preserved
            .map(|p| {
                Occupancy {
                    spec: occ.spec,
                    cells: p,
                }
                .resample(spec)
                .cells
            })
            .unwrap_or_default();
        return Ok((
            Start {
                occupancy: occ.resample(spec),
                preserved,
            },
            "maximal element read with --from",
        ));
    }
    if problem.file.constraints.is_empty() {
        let occupancy = problem
            .domain_design()?
            .unwrap_or_else(|| Occupancy::filled(spec, true));
        let preserved = problem.preserved(&occupancy)?.unwrap_or_default();
        return Ok((
            Start {
                occupancy,
                preserved,
            },
            "domain",
        ));
    }
    let max = prune()?;
    Ok((
        Start::maximal(&max),
        "maximal element of the pointwise constraints",
    ))
}

/// Why the trace stopped, in words.
pub fn stop_text(r: &StopReason) -> String {
    match r {
        StopReason::MinVolumeFraction => "reached min_volume_fraction".into(),
        StopReason::MaxDisplacement { exceeded } => {
            format!("the next step exceeds max_displacement ({exceeded:.4e})")
        }
        StopReason::CannotRecover { why } => format!("cannot recover: {why}"),
        StopReason::OnlyFrozenLeft => "only frozen elements are left".into(),
    }
}

/// Extra `pareto.csv` columns: a name and one optional value per front point (empty when `None`).
pub type Column = (String, Vec<Option<bool>>);

/// The limits on delivered designs, for the CSV's columns.
#[derive(Clone, Copy)]
pub struct Limits {
    /// `[explore] mass_limit`: a `mass` column.
    pub mass: Option<f64>,
    /// `[explore] max_displacement`: a `design_max_displacement` column.
    pub displacement: Option<f64>,
    /// Also write `mass_limit_feasible` / `max_displacement_feasible` from the traced values
    /// (`run` leaves them to `check`'s columns).
    pub feasibility: bool,
}

impl Limits {
    /// The limits of `settings`.
    pub fn of(settings: &explore::Settings, feasibility: bool) -> Limits {
        Limits {
            mass: settings.mass_limit,
            displacement: settings.max_displacement,
            feasibility,
        }
    }
}

/// `pareto.csv`: one row per front point; one value and one `feasible` column per term, the
/// limits' columns, then the `extra` columns. Without `timings` the wall-time columns are left
/// out (a rerun then writes the same file).
pub(super) fn write_csv(
    path: &Path,
    front: &ParetoFront,
    limits: Limits,
    extra: &[Column],
    timings: bool,
) -> Result<()> {
    let s = csv_text(front, limits, extra, timings);
    std::fs::write(path, s).with_context(|| format!("cannot write {}", path.display()))
}

/// The text of `pareto.csv` ([`write_csv`]).
pub fn csv_text(front: &ParetoFront, limits: Limits, extra: &[Column], timings: bool) -> String {
    let mut s = String::from(
        "volume_fraction,volume,compliance,max_displacement,inner_iterations,converged,jump,solves,cg_iterations",
    );
    if timings {
        s.push_str(",seconds,solve_seconds,setup_seconds");
    }
    let names: Vec<String> = front
        .points
        .first()
        .map(|p| p.terms.iter().map(|t| column(&t.name)).collect())
        .unwrap_or_default();
    for n in &names {
        let _ = write!(s, ",{n}_value,{n}_feasible");
    }
    if limits.mass.is_some() {
        s.push_str(",mass");
        if limits.feasibility {
            s.push_str(",mass_limit_feasible");
        }
    }
    if limits.displacement.is_some() {
        s.push_str(",design_max_displacement");
        if limits.feasibility {
            s.push_str(",max_displacement_feasible");
        }
    }
    for (name, _) in extra {
        let _ = write!(s, ",{name}");
    }
    s.push('\n');
    for (i, p) in front.points.iter().enumerate() {
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            p.volume_fraction,
            p.volume,
            p.compliance,
            p.max_displacement,
            p.inner_iterations,
            p.converged,
            p.jump.map_or(String::new(), |r| r.to_string()),
            p.solves,
            p.cg_iterations,
        );
        if timings {
            let _ = write!(s, ",{},{},{}", p.seconds, p.solve_seconds, p.setup_seconds);
        }
        for t in &p.terms {
            let _ = write!(s, ",{},{}", t.value, t.feasible);
        }
        let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
        if let Some(m) = limits.mass {
            let _ = write!(s, ",{}", opt(p.mass));
            if limits.feasibility {
                let ok = p.mass.map_or(String::new(), |x| (x <= m).to_string());
                let _ = write!(s, ",{ok}");
            }
        }
        if let Some(b) = limits.displacement {
            let d = p.design_max_displacement.unwrap_or(p.max_displacement);
            let _ = write!(s, ",{d}");
            if limits.feasibility {
                let _ = write!(s, ",{}", d <= b);
            }
        }
        for (_, v) in extra {
            let _ = write!(s, ",{}", v[i].map_or(String::new(), |b| b.to_string()));
        }
        s.push('\n');
    }
    s
}

/// A CSV column name from a term name: lower case, non-alphanumerics as `_`.
pub(super) fn column(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect()
}

/// `pareto.svg` and `pareto.png`: compliance against volume fraction (plotters); points where a
/// term's constraint fails are red, accepted topology jumps hollow.
pub(super) fn plot_front(svg: &Path, png: &Path, front: &ParetoFront, title: &str) -> Result<()> {
    use plotters::prelude::*;
    const SIZE: (u32, u32) = (720, 480);
    let err =
        |p: &Path, e: &dyn std::fmt::Display| anyhow::anyhow!("cannot draw {}: {e}", p.display());
    // Text is laid out with the bundled font in both backends.
    crate::report::register_font();
    draw_front(SVGBackend::new(svg, SIZE).into_drawing_area(), front, title)
        .map_err(|e| err(svg, &e))?;
    let mut rgb = vec![0u8; 3 * (SIZE.0 * SIZE.1) as usize];
    draw_front(
        BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area(),
        front,
        title,
    )
    .map_err(|e| err(png, &e))?;
    crate::report::write_png(png, SIZE.0 as usize, SIZE.1 as usize, &rgb)?;
    Ok(())
}

/// Draw the front on any plotters backend.
fn draw_front<DB: plotters::prelude::DrawingBackend>(
    root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    front: &ParetoFront,
    title: &str,
) -> std::result::Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    use plotters::prelude::*;
    let pts: Vec<(f64, f64, bool, bool)> = front
        .points
        .iter()
        .map(|p| {
            (
                p.volume_fraction,
                p.compliance,
                p.terms.iter().all(|t| t.feasible),
                p.jump.is_some(),
            )
        })
        .collect();
    let (xmin, cmax) = pts
        .iter()
        .fold((1.0f64, 0.0f64), |(x, c), p| (x.min(p.0), c.max(p.1)));
    let cmin = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{title}: Pareto front"), ("sans-serif", 20))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (xmin - 0.02).max(0.0)..1.0,
            (0.95 * cmin.min(cmax))..(1.05 * cmax.max(1e-300)),
        )?;
    chart
        .configure_mesh()
        .x_desc("volume fraction")
        .y_desc("compliance")
        .draw()?;
    chart.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), &BLUE))?;
    chart.draw_series(pts.iter().map(|p| {
        let colour = if p.2 { BLUE } else { RED };
        let style = if p.3 {
            colour.stroke_width(1)
        } else {
            colour.filled()
        };
        Circle::new((p.0, p.1), 3, style)
    }))?;
    root.present()?;
    Ok(())
}

/// A kept design: its cells (`.grid`), its smoothed surface (`.stl`, `.glb`, `.3mf`, closed and
/// manifold: the isosurface of the nodal field at τ) and a picture (2D: the design; 3D: its
/// three middle sections). Returns the files and the delivered mesh.
pub(super) fn write_design(
    dir: &Path,
    model: &Model,
    d: &Design,
) -> Result<(DesignFiles, geom::TriMesh)> {
    let stem = format!("vf_{:.3}", d.volume_fraction);
    let occ = Occupancy {
        spec: model.grid,
        cells: d.density.iter().map(|&x| x >= 0.5).collect(),
    };
    let grid = format!("{stem}.grid");
    occ.write_grid(Some(&d.frozen), &dir.join(&grid))?;
    let mesh = d.mesh(model, 2)?;
    let report = geom::MeshReport::of(&mesh);
    if !report.is_watertight() {
        anyhow::bail!(
            "the surface of the design at vf {:.3} is not closed and manifold ({}); this is a bug",
            d.volume_fraction,
            report.summary()
        );
    }
    let (stl, glb, threemf, png) = (
        format!("{stem}.stl"),
        format!("{stem}.glb"),
        format!("{stem}.3mf"),
        format!("{stem}.png"),
    );
    geom::save_mesh(&mesh, dir.join(&stl))?;
    geom::save_mesh(&mesh, dir.join(&glb))?;
    geom::save_mesh(&mesh, dir.join(&threemf))?;
    let spec = model.grid;
    let paint: Vec<(&[bool], [u8; 3])> = vec![
        (&d.start, [225, 225, 225]),
        (&occ.cells, [40, 70, 160]),
        (&d.frozen, [20, 160, 60]),
    ];
    crate::report::sections_png(
        &dir.join(&png),
        &spec,
        &paint,
        crate::report::sections_scale(&spec),
    )?;
    Ok((
        DesignFiles {
            volume_fraction: d.volume_fraction,
            grid: format!("designs/{grid}"),
            stl: format!("designs/{stl}"),
            glb: format!("designs/{glb}"),
            threemf: format!("designs/{threemf}"),
            png: format!("designs/{png}"),
            mesh_volume: mesh.signed_volume(),
            triangles: mesh.triangles.len(),
        },
        mesh,
    ))
}
