//! `feasible analyze PROBLEM.toml [--design GRID_OR_MESH] --out DIR`: one linear elastic analysis, written as JSON and VTK.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::dist::{Communicator, Serial};
use crate::fea::field::DofValues as _;
use crate::fea::post::{
    OnCells, cell_fields, max_solid_displacement_cells, reaction_rows, reaction_total,
};
use crate::fea::solve::{Design, Solver, distributes};
use crate::fea::vtk::{Field, write_vti, write_vtu};
use crate::fea::{CellList, Model};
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
    /// Output directory (created): analysis.json, and analysis.vti or analysis.vtu (`--vtk`).
    #[arg(long)]
    pub out: PathBuf,
    /// The VTK file: `vti` (an image of the domain's whole box), `vtu` (the model's cells
    /// only, as hexahedra or quads on their corner nodes) or `auto` (vti while the box has at
    /// most 2^24 cells, else vtu).
    #[arg(long, value_enum, default_value_t = VtkFormat::Auto)]
    pub vtk: VtkFormat,
    /// Print only warnings and errors (no summary).
    /// Set from the global `-q/--quiet`.
    #[arg(skip)]
    pub quiet: bool,
}

/// Which VTK file `feasible analyze` writes.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VtkFormat {
    /// `vti` up to 2^24 box cells ([`VTI_MAX_CELLS`]), `vtu` beyond.
    Auto,
    /// `analysis.vti`: VTK ImageData on the whole box.
    Vti,
    /// `analysis.vtu`: VTK UnstructuredGrid of the model's cells.
    Vtu,
}

/// The most box cells for which `--vtk auto` writes an image of the box (2^24, about 1.7e7:
/// a `.vti` of about 0.6 GB with one displacement and three cell fields).
pub const VTI_MAX_CELLS: usize = 1 << 24;

/// Read a design file onto the model's grid: `.grid` (resampled at cell centres), `.vti`, or a
/// mesh (a 2D part's as a plate of the material's thickness,
/// [`crate::workflow::read_design_plate`]).
pub fn read_design(path: &Path, model: &Model) -> anyhow::Result<Occupancy> {
    let thickness = (model.lattice.dim == 2).then_some(model.material.thickness);
    Ok(crate::workflow::read_design_plate(path, model.grid, thickness)?.occupancy)
}

/// [`read_design`] onto the grid of `problem`, before its model is built (the model of a
/// design holds the design's cells only, [`Problem::model_of_design`]).
pub fn read_design_of(path: &Path, problem: &Problem) -> anyhow::Result<Occupancy> {
    let grid = problem.grid()?;
    let thickness = match grid.is_planar() {
        true => Some(problem.material()?.thickness),
        false => None,
    };
    Ok(crate::workflow::read_design_plate(path, grid, thickness)?.occupancy)
}

/// The model that `analyze` solves: the domain's cells without a design, the design's cells
/// within them with one ([`Problem::model_of_design`]).
pub fn model_for(problem: &Problem, design: Option<&Occupancy>) -> crate::Result<Model> {
    match design {
        None => problem.model(),
        Some(d) => problem.model_of_design(d),
    }
}

/// One analysis, computed: the report of `analysis.json` and the fields of the VTK file, on the
/// model's cells.
pub struct Analysed {
    /// `analysis.json`.
    pub report: AnalysisReport,
    /// The model's cells, the order of `scale` and of the cell fields.
    pub cells: std::sync::Arc<CellList>,
    /// The element scales the design gave on the model's cells (1 solid, the void scale
    /// elsewhere).
    pub scale: Vec<f64>,
    /// Per load case, in the problem's order.
    pub cases: Vec<CaseFields>,
}

/// The fields of one load case.
pub struct CaseFields {
    /// The load case's name.
    pub name: String,
    /// Nodal displacements, `dim` values per lattice node ([`crate::fea::lattice::Lattice::node`]):
    /// on the box, or on the model's nodes only after a sparse solve (zero elsewhere).
    pub displacement: crate::fea::NodalField,
    /// The model's cells ([`Analysed::cells`]), the order of the cell fields.
    pub cells: std::sync::Arc<CellList>,
    /// Von Mises stress per cell of the model.
    pub von_mises: Vec<f64>,
    /// Strain energy density per cell of the model.
    pub strain_energy_density: Vec<f64>,
}

impl CaseFields {
    /// The von Mises stress per element of the box (0 at the cells outside the model).
    pub fn von_mises_on_box(&self) -> Vec<f64> {
        self.cells.to_box(&self.von_mises, 0.0)
    }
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
    // The design, its solve and every field on the model's cells: nothing of the box's size
    // beyond the model's own (for a part in a large box, see `Design::Cells`).
    let cells = std::sync::Arc::new(CellList::of(model));
    let scale = model.cell_scales(design).map_err(|e| problem.err(e))?;
    let sol = Solver::on(model, comm)
        .solve_design(Design::Cells(&scale), None, &model.options)
        .map_err(|e| problem.err(e))?;
    let on_cells = OnCells {
        cells: &cells,
        scale: &scale,
    };
    let d = model.dim();
    let mut reports = Vec::new();
    let mut cases = Vec::new();
    for (c, cs) in sol.cases.iter().enumerate() {
        let u = &cs.displacement;
        let r = reaction_rows(model, &on_cells, c, u);
        let applied = model.total_load_cells(c, &scale);
        let reacted = reaction_total(model, &r, None);
        let fields = cell_fields(model, &cells, &scale, u);
        reports.push(CaseReport {
            name: cs.name.clone(),
            compliance: cs.compliance,
            max_displacement: max_solid_displacement_cells(model, &cells, &scale, u),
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
                    force: reaction_total(model, &r, Some(&s.dofs)).to_array()[..d].to_vec(),
                })
                .collect(),
            max_von_mises: fields.von_mises.iter().copied().fold(0.0, f64::max),
        });
        cases.push(CaseFields {
            name: cs.name.clone(),
            displacement: u.clone(),
            cells: cells.clone(),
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
        solid_elements: design.map_or(model.num_cells(), |o| o.count()),
        // The model's: its cells' nodes (every node of the box when it has no active set).
        dofs: match cells.is_whole_box() {
            true => model.num_dofs(),
            false => d * cells.nodes().len(),
        },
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
        errors: model.errors.iter().chain(&sol.errors).cloned().collect(),
    };
    Ok(Analysed {
        report,
        cells,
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
    // The box's arrays first, then the solve on the cells it holds (the part's alone on the
    // sparse layout).
    problem.check_memory("analyze", crate::memory::Work::Model)?;
    let bar = super::progress(args.quiet, 3, "analyze");
    bar.set_message("reading the design");
    let design = match &args.design {
        None => None,
        Some(p) => Some(read_design_of(p, &problem)?),
    };
    bar.set_position(1);
    bar.set_message("building the model (supports, loads, element stiffness)");
    // Without a design, every cell of the model (the domain's) is solid; with one, the model
    // holds its cells only.
    let model = model_for(&problem, design.as_ref())?;
    problem.check_model_memory("analyze", &model, crate::memory::Work::Analyze)?;
    if comm.size() > 1 && !distributes(comm, &model, &model.options) {
        return Ok(false);
    }
    bar.set_position(2);
    bar.set_message(format!(
        "solving {} cells, {} load case(s)",
        model.num_cells(),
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

    let json_path = args.out.join("analysis.json");
    write_json(&json_path, report)?;
    let vtu = match args.vtk {
        VtkFormat::Auto => model.lattice.num_elems() > VTI_MAX_CELLS,
        VtkFormat::Vti => false,
        VtkFormat::Vtu => true,
    };
    let vtk_path = args
        .out
        .join(if vtu { "analysis.vtu" } else { "analysis.vti" });
    write_vtk(&vtk_path, &model, &analysed, vtu)?;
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
            vtk_path.display()
        );
    }
    if !report.errors.is_empty() {
        anyhow::bail!(errors_message(&problem, report.errors.len(), &json_path));
    }
    comm.barrier();
    Ok(true)
}

/// Write the analysis's VTK file: an image of the box (`.vti`; the cells outside the model at
/// 0) or the model's cells alone (`.vtu`). Arrays: `design` and per load case
/// `displacement`, `strain_energy_density` and `von_mises` (suffixed `_CASE` when there are
/// several cases).
pub fn write_vtk(path: &Path, model: &Model, analysed: &Analysed, vtu: bool) -> anyhow::Result<()> {
    let d = model.dim();
    let cells = &analysed.cells;
    let nodes = vtu.then(|| cells.nodes());
    // On the box: every node; on the cells: their corner nodes, ascending.
    let num_points = nodes
        .as_ref()
        .map_or(model.lattice.num_nodes(), |n| n.len());
    let on_cells = |v: &[f64]| match vtu {
        true => v.to_vec(),
        false => cells.to_box(v, 0.0),
    };
    let mut point_data: Vec<(String, Vec<f64>)> = Vec::new();
    let mut cell_data: Vec<(String, Vec<f64>)> = vec![("design".into(), on_cells(&analysed.scale))];
    let single = analysed.cases.len() == 1;
    for cs in &analysed.cases {
        let suffix = if single {
            String::new()
        } else {
            format!("_{}", cs.name)
        };
        let mut u3 = vec![0.0; 3 * num_points];
        match &nodes {
            Some(nodes) => {
                for (p, n) in nodes.iter().enumerate() {
                    cs.displacement.node_into(n, &mut u3[3 * p..3 * p + d]);
                }
            }
            None => {
                for (n, chunk) in cs.displacement.nodes() {
                    u3[3 * n..3 * n + d].copy_from_slice(chunk);
                }
            }
        }
        point_data.push((format!("displacement{suffix}"), u3));
        cell_data.push((
            format!("strain_energy_density{suffix}"),
            on_cells(&cs.strain_energy_density),
        ));
        cell_data.push((format!("von_mises{suffix}"), on_cells(&cs.von_mises)));
    }
    let points: Vec<Field> = point_data.iter().map(|f| as_field(f, 3)).collect();
    let cell_fields: Vec<Field> = cell_data.iter().map(|f| as_field(f, 1)).collect();
    match &nodes {
        Some(nodes) => write_vtu(path, &model.grid, cells, nodes, &points, &cell_fields)?,
        None => write_vti(path, &model.grid, &points, &cell_fields)?,
    }
    Ok(())
}

fn as_field((name, values): &(String, Vec<f64>), components: usize) -> Field<'_> {
    Field {
        name,
        components,
        values,
    }
}
