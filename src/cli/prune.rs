//! `feasible prune PROBLEM.toml --out DIR`: the maximal element of all pointwise constraints,
//! with meshes, grid, section image, forward checks and a JSON report.

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use crate::geom;
use crate::problem::Problem;
use crate::prune::smooth_surface;
use crate::report::{
    ConstraintReport, GridReport, PruneReport, SectionReport, SurfaceReport, write_json,
};

/// Arguments of `feasible prune`.
#[derive(Args, Debug)]
pub struct PruneArgs {
    /// The problem file (TOML; see docs/problem-file.md).
    pub problem: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Export the zero level of the constraints' continuous margins (second-order accurate
    /// surface; slower) instead of the boundary of the occupied cells.
    #[arg(long)]
    pub smooth: bool,
    /// A failed forward check is a warning instead of an error (exit status 0).
    #[arg(long)]
    pub allow_failed_checks: bool,
    /// Print only warnings and errors (no progress bar, no summary).
    /// Set from the global `-q/--quiet`.
    #[arg(skip)]
    pub quiet: bool,
}

/// The mesh of a maximal element's cells for export: a 2D part extruded to its one thickness
/// ([`Problem::thickness`]), like every other mesh of the problem.
pub fn export_mesh(
    problem: &Problem,
    mut mesh: geom::TriMesh,
    spec: &geom::GridSpec,
) -> geom::TriMesh {
    if let (true, Some(t)) = (spec.is_planar(), problem.thickness()) {
        let layer = [spec.origin.z, spec.origin.z + spec.spacing];
        geom::isosurface::map_z(&mut mesh, layer, geom::isosurface::plate_z(spec, t));
    }
    mesh
}

/// The colours of a maximal element's picture: the domain grey, each constraint's removed cells
/// in its palette colour, the maximal element blue, preserved cells green (later on top).
pub(super) fn maximal_paint(max: &crate::prune::MaximalElement) -> Vec<(&[bool], [u8; 3])> {
    let mut paint: Vec<(&[bool], [u8; 3])> = vec![(&max.domain.cells, [225, 225, 225])];
    for (i, p) in max.provenance.iter().enumerate() {
        paint.push((&p.removed, crate::report::palette(i)));
    }
    paint.push((&max.occupancy.cells, [40, 70, 160]));
    paint.push((&max.preserved, [20, 160, 60]));
    paint
}

/// The problem's maximal element by the ranks of `comm` together (every rank calls it), with a
/// progress bar per constraint (hidden when `quiet`).
pub(super) fn maximal_with_progress(
    comm: &dyn crate::dist::Communicator,
    problem: &Problem,
    quiet: bool,
) -> crate::Result<(
    crate::prune::MaximalElement,
    crate::problem::prune::Constraints,
)> {
    maximal_observed_on(comm, problem, quiet, &mut |_, _| ControlFlow::Continue(()))
}

/// [`maximal_with_progress`], also calling `step("prune", fraction)` before each constraint,
/// which may stop the call ([`crate::cancel`]).
pub(super) fn maximal_observed_on(
    comm: &dyn crate::dist::Communicator,
    problem: &Problem,
    quiet: bool,
    step: &mut super::Step<'_>,
) -> crate::Result<(
    crate::prune::MaximalElement,
    crate::problem::prune::Constraints,
)> {
    let bar = super::progress(quiet, 0, "prune");
    let out = problem.maximal_element_on(comm, |i, n, name| {
        bar.set_length(n as u64);
        bar.set_position(i as u64);
        bar.set_message(name.to_string());
        step("prune", i as f64 / n.max(1) as f64)
    });
    bar.finish_and_clear();
    out
}

/// Run `feasible prune`.
pub fn run(args: &PruneArgs) -> Result<()> {
    run_on(args, &crate::dist::Serial)
}

/// Run `feasible prune` as one of the ranks of `comm`: they classify the cells together
/// ([`crate::prune::distributed`]); rank 0 then writes the files and runs the forward checks
/// alone while the others wait, so the files are those of one process.
pub fn run_on(args: &PruneArgs, comm: &dyn crate::dist::Communicator) -> Result<()> {
    let t0 = Instant::now();
    let problem = Problem::read(&args.problem)?;
    problem.check_memory("prune", crate::memory::Work::Prune)?;
    let (max, constraints) = maximal_with_progress(comm, &problem, args.quiet)?;
    if !comm.is_root() {
        comm.barrier();
        return Ok(());
    }
    write_outputs(args, &problem, &max, &constraints, t0)?;
    comm.barrier();
    Ok(())
}

/// The files and summary of `feasible prune` for the maximal element `max` of `problem`.
fn write_outputs(
    args: &PruneArgs,
    problem: &Problem,
    max: &crate::prune::MaximalElement,
    constraints: &crate::problem::prune::Constraints,
    t0: Instant,
) -> Result<()> {
    let spec = max.occupancy.spec;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    // Outputs, then the checks: each phase shows on the progress bar.
    let bar = super::progress(args.quiet, 3, "prune");
    bar.set_message("writing the grid and extracting the surface");
    max.occupancy
        .write_grid(Some(&max.preserved), &args.out.join("maximal.grid"))?;
    let surface = if args.smooth {
        smooth_surface(max, constraints)?
    } else {
        geom::isosurface::occupancy_surface(&max.occupancy)?
    };
    let surface = export_mesh(problem, surface, &spec);
    geom::save_mesh(&surface, args.out.join("maximal.stl"))?;
    geom::save_mesh(&surface, args.out.join("maximal.glb"))?;
    let k = section_layer(&spec);
    let paint = maximal_paint(max);
    let scale = (800 / spec.dims[0].max(spec.dims[1])).clamp(1, 8);
    crate::report::section_png(&args.out.join("section.png"), &spec, k, &paint, scale)?;

    bar.set_position(1);
    let report = prune_report(
        problem,
        max,
        constraints,
        &surface,
        args.smooth,
        t0,
        |name| bar.set_message(format!("forward check of `{name}`")),
    );
    bar.set_position(3);
    bar.finish_and_clear();
    let checks_ok = report.checks_ok;
    write_json(&args.out.join("report.json"), &report)?;
    for c in report.checks.iter().filter(|c| !c.ok) {
        eprintln!(
            "warning: forward check of `{}` failed: {} of {} points violate it ({}), e.g. {:?}",
            c.constraint, c.failures, c.points, c.method, c.first_failure
        );
    }
    if !args.quiet {
        eprintln!(
            "domain {:.6}, maximal {:.6} ({:.1}%), {} cells of {}; checks {}; wrote {}",
            report.domain_volume,
            report.maximal_volume,
            100.0 * report.maximal_volume / report.domain_volume,
            max.occupancy.count(),
            spec.len(),
            if checks_ok { "passed" } else { "FAILED" },
            args.out.display()
        );
    }
    if !checks_ok && !args.allow_failed_checks {
        anyhow::bail!(
            "{}: a forward check failed (see {}); rerun with --allow-failed-checks to keep the result anyway",
            args.problem.display(),
            args.out.join("report.json").display()
        );
    }
    Ok(())
}

/// The layer of the section picture: the middle one.
fn section_layer(spec: &geom::GridSpec) -> usize {
    spec.dims[2] / 2
}

/// `report.json` of `feasible prune`: the maximal element `max` of `problem`, its forward
/// checks (each by a method independent of the one that pruned; `on_check(name)` is called
/// before each) and its exported `surface`; `seconds` counts from `t0`.
pub fn prune_report(
    problem: &Problem,
    max: &crate::prune::MaximalElement,
    constraints: &crate::problem::prune::Constraints,
    surface: &geom::TriMesh,
    smooth: bool,
    t0: Instant,
    mut on_check: impl FnMut(&str),
) -> PruneReport {
    let spec = max.occupancy.spec;
    let cells = &max.domain;
    let checks: Vec<_> = constraints
        .iter()
        .filter_map(|(c, mode)| {
            on_check(c.name());
            c.check(&max.occupancy, *mode)
        })
        .collect();
    let checks_ok = checks.iter().all(|c| c.ok);
    let k = section_layer(&spec);
    PruneReport {
        problem: problem.path.display().to_string(),
        grid: GridReport::new(&spec, problem.dim()),
        domain_volume: cells.volume(),
        maximal_volume: max.volume(),
        preserved_volume: max.preserved.iter().filter(|&&p| p).count() as f64 * spec.cell_volume(),
        constraints: max
            .provenance
            .iter()
            .map(|p| ConstraintReport {
                name: p.name.clone(),
                kind: p.kind.clone(),
                class: p.class.to_string(),
                mode: p.mode,
                description: p.description.clone(),
                removed_volume: p.removed_volume,
                seconds: p.seconds,
                points_per_second: cells.count() as f64 / p.seconds.max(1e-9),
                test: p.test.clone(),
                poses: p.poses,
                certified_volume: p.certified_volume,
                undecided_volume: p.undecided_volume,
                refinement: p.refinement,
            })
            .collect(),
        checks,
        checks_ok,
        surface: SurfaceReport {
            triangles: surface.triangles.len(),
            volume: surface.signed_volume(),
            smooth,
        },
        section_png: SectionReport {
            file: "section.png".into(),
            layer: k,
            z: spec.center(0, 0, k).z,
        },
        seconds: t0.elapsed().as_secs_f64(),
    }
}
