//! `feasible analyze PROBLEM.toml [--design GRID_OR_MESH] --out DIR`: one linear elastic analysis, written as JSON and VTK.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::dist::{Communicator, Serial};
use crate::fea::Model;
use crate::fea::post::{element_fields, max_solid_displacement, reactions, total};
use crate::fea::solve::{distributes, solve_on};
use crate::fea::vtk::{Field, write_vti};
use crate::geom::Occupancy;
use crate::problem::Problem;
use crate::report::{AnalysisReport, CaseReport, GridReport, ReactionReport, write_json};

/// Arguments of `feasible analyze`.
#[derive(clap::Args, Debug, Clone)]
pub struct AnalyzeArgs {
    /// The problem file (TOML; see docs/problem-file.md).
    pub problem: PathBuf,
    /// A design inside the domain: a `.grid` file (e.g. `maximal.grid` from `feasible prune`,
    /// sampled at the analysis cell centres), a `.vti` with a cell array (value >= 0.5 is solid),
    /// or a closed mesh (.obj, .stl, .gltf, .glb; cells whose centre is inside are solid).
    /// Default: the domain (every cell of a box domain, the cells inside a mesh domain).
    #[arg(long)]
    pub design: Option<PathBuf>,
    /// Output directory (created): analysis.json and analysis.vti.
    #[arg(long)]
    pub out: PathBuf,
    /// Print only warnings and errors (no summary).
    /// Set from the global `-q/--quiet`.
    #[arg(skip)]
    pub quiet: bool,
}

/// Read a design file onto the model's grid: `.grid` (resampled at cell centres), `.vti`, or a
/// mesh (a 2D part's as a plate of the material's thickness,
/// [`crate::workflow::read_design_plate`]).
pub fn read_design(path: &Path, model: &Model) -> anyhow::Result<Occupancy> {
    let thickness = (model.lattice.dim == 2).then_some(model.material.thickness);
    Ok(crate::workflow::read_design_plate(path, model.grid, thickness)?.occupancy)
}

/// One analysis, computed: the report of `analysis.json` and the fields of `analysis.vti`.
pub struct Analysed {
    /// `analysis.json`.
    pub report: AnalysisReport,
    /// The element scales the design gave (1 solid, the void scale elsewhere).
    pub scale: Vec<f64>,
    /// Per load case, in the problem's order.
    pub cases: Vec<CaseFields>,
}

/// The fields of one load case.
pub struct CaseFields {
    /// The load case's name.
    pub name: String,
    /// Nodal displacements, `dim` values per lattice node ([`crate::fea::lattice::Lattice::node`]).
    pub displacement: Vec<f64>,
    /// Von Mises stress per element.
    pub von_mises: Vec<f64>,
    /// Strain energy density per element.
    pub strain_energy_density: Vec<f64>,
}

/// Analyse `design` (default: the problem's domain) on `model`, the model of `problem`;
/// `design_name` names it in the report. Warnings are in the report, not printed.
pub fn analyze(
    problem: &Problem,
    model: &Model,
    design: Option<&Occupancy>,
    design_name: Option<String>,
) -> anyhow::Result<Analysed> {
    analyze_on(&Serial, problem, model, design, design_name)
}

/// [`analyze`] on the ranks of `comm` (every rank calls it with the same problem, model and
/// design): the solve is distributed where [`distributes`] says so, and every rank returns the
/// same analysis.
pub fn analyze_on(
    comm: &dyn Communicator,
    problem: &Problem,
    model: &Model,
    design: Option<&Occupancy>,
    design_name: Option<String>,
) -> anyhow::Result<Analysed> {
    let scale = model.element_scales(design).map_err(|e| problem.err(e))?;
    let sol = solve_on(comm, model, &scale, None).map_err(|e| problem.err(e))?;
    let d = model.dim();
    let mut reports = Vec::new();
    let mut cases = Vec::new();
    for (c, cs) in sol.cases.iter().enumerate() {
        let r = reactions(model, &scale, c, &cs.displacement);
        let applied = total(model, &model.force(c, &scale), None);
        let reacted = total(model, &r, None);
        let fields = element_fields(model, &scale, &cs.displacement);
        reports.push(CaseReport {
            name: cs.name.clone(),
            compliance: cs.compliance,
            max_displacement: max_solid_displacement(model, &scale, &cs.displacement),
            iterations: cs.iterations,
            relative_residual: cs.relative_residual,
            applied_force: applied.to_array()[..d].to_vec(),
            reaction_force: reacted.to_array()[..d].to_vec(),
            force_imbalance: (applied + reacted).length(),
            reactions: model
                .supports
                .iter()
                .map(|s| ReactionReport {
                    support: s.name.clone(),
                    force: total(model, &r, Some(&s.dofs)).to_array()[..d].to_vec(),
                })
                .collect(),
            max_von_mises: fields.von_mises.iter().copied().fold(0.0, f64::max),
        });
        cases.push(CaseFields {
            name: cs.name.clone(),
            displacement: cs.displacement.clone(),
            von_mises: fields.von_mises,
            strain_energy_density: fields.strain_energy_density,
        });
    }
    let mut warnings = model.warnings.clone();
    warnings.extend(sol.warnings.iter().cloned());
    let report = AnalysisReport {
        problem: problem.path.display().to_string(),
        design: design_name,
        grid: GridReport::new(&model.grid, d),
        elements: model.lattice.num_elems(),
        solid_elements: design.map_or(model.lattice.num_elems(), |o| o.count()),
        dofs: model.num_dofs(),
        fixed_dofs: model.support_dofs(),
        method: format!("{:?}", sol.method).to_lowercase(),
        levels: sol.levels,
        iterations: sol.iterations(),
        seconds: sol.seconds,
        setup_seconds: sol.setup_seconds,
        compliance: sol.compliance(),
        max_displacement: reports
            .iter()
            .map(|c| c.max_displacement)
            .fold(0.0, f64::max),
        cases: reports,
        warnings,
        errors: sol.errors.clone(),
    };
    Ok(Analysed {
        report,
        scale,
        cases,
    })
}

/// The error of an analysis with error-level warnings (`errors` in `json_path`): its
/// displacements and compliance do not describe the part.
pub fn errors_message(problem: &Problem, errors: usize, json_path: &Path) -> String {
    format!(
        "{}: the analysis has {errors} error-level warning(s) (above, and `errors` in {}): its displacements and compliance do not describe the part",
        problem.path.display(),
        json_path.display()
    )
}

/// Run the analysis.
pub fn run(args: &AnalyzeArgs) -> anyhow::Result<()> {
    run_on(args, &Serial).map(|_| ())
}

/// Run the analysis on the ranks of `comm` (`mpirun`; every rank calls it): the model is built
/// on every rank, the solve distributed over them, and rank 0 writes the files. `Ok(false)`,
/// with nothing written, where `comm` has several ranks and the problem's solve is not
/// distributed (not the sparse layout, or a direct solve): the caller then runs it on rank 0.
pub fn run_on(args: &AnalyzeArgs, comm: &dyn Communicator) -> anyhow::Result<bool> {
    let problem = Problem::read(&args.problem)?;
    problem.check_memory("analyze", crate::memory::Work::Analyze)?;
    let bar = super::progress(args.quiet, 3, "analyze");
    bar.set_message("building the model (supports, loads, element stiffness)");
    let model = problem.model()?;
    if comm.size() > 1 && !distributes(comm, &model, &model.options) {
        return Ok(false);
    }
    bar.set_position(1);
    bar.set_message("reading the design");
    let design = match &args.design {
        None => problem.domain_design()?,
        Some(p) => Some(read_design(p, &model)?),
    };
    bar.set_position(2);
    bar.set_message(format!(
        "solving {} dofs, {} load case(s)",
        model.num_dofs(),
        model.cases.len()
    ));
    let name = args.design.as_ref().map(|p| p.display().to_string());
    let analysed = analyze_on(comm, &problem, &model, design.as_ref(), name)?;
    bar.finish_and_clear();
    if !comm.is_root() {
        // Rank 0 writes; an error there ends every rank.
        comm.barrier();
        return Ok(true);
    }
    let report = &analysed.report;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    for e in &report.errors {
        eprintln!("error: {}: {e}", args.problem.display());
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    let mut point_data: Vec<(String, Vec<f64>)> = Vec::new();
    let mut cell_data: Vec<(String, Vec<f64>)> = vec![("design".into(), analysed.scale.clone())];
    let single = analysed.cases.len() == 1;
    let d = model.dim();
    for cs in &analysed.cases {
        let suffix = if single {
            String::new()
        } else {
            format!("_{}", cs.name)
        };
        let mut u3 = vec![0.0; 3 * model.lattice.num_nodes()];
        for (n, chunk) in cs.displacement.chunks(d).enumerate() {
            u3[3 * n..3 * n + d].copy_from_slice(chunk);
        }
        point_data.push((format!("displacement{suffix}"), u3));
        cell_data.push((
            format!("strain_energy_density{suffix}"),
            cs.strain_energy_density.clone(),
        ));
        cell_data.push((format!("von_mises{suffix}"), cs.von_mises.clone()));
    }
    let json_path = args.out.join("analysis.json");
    write_json(&json_path, report)?;
    let vti_path = args.out.join("analysis.vti");
    let points: Vec<Field> = point_data.iter().map(|f| as_field(f, 3)).collect();
    let cells: Vec<Field> = cell_data.iter().map(|f| as_field(f, 1)).collect();
    write_vti(&vti_path, &model.grid, &points, &cells)?;
    if !args.quiet {
        eprintln!(
            "{} dofs, {} load case(s), {} in {:.3} s ({} iterations, {} levels): compliance {}, \
             max displacement {} (over the nodes of solid elements)\nwrote {} and {}",
            report.dofs,
            report.cases.len(),
            report.method,
            report.seconds,
            report.iterations,
            report.levels,
            crate::report::sci(report.compliance, 6),
            crate::report::sci(report.max_displacement, 6),
            json_path.display(),
            vti_path.display()
        );
    }
    if !report.errors.is_empty() {
        anyhow::bail!(errors_message(&problem, report.errors.len(), &json_path));
    }
    comm.barrier();
    Ok(true)
}

fn as_field((name, values): &(String, Vec<f64>), components: usize) -> Field<'_> {
    Field {
        name,
        components,
        values,
    }
}
