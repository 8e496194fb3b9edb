//! `feasible analyze PROBLEM.toml [--design GRID_OR_MESH] --out DIR`: one linear elastic analysis, written as JSON and VTK.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::fea::Model;
use crate::fea::post::{element_fields, max_solid_displacement, reactions, total};
use crate::fea::solve::solve;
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

/// Run the analysis.
pub fn run(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let problem = Problem::read(&args.problem)?;
    problem.check_memory("analyze", crate::memory::Work::Analyze)?;
    let bar = super::progress(args.quiet, 3, "analyze");
    bar.set_message("building the model (supports, loads, element stiffness)");
    let model = problem.model()?;
    bar.set_position(1);
    bar.set_message("reading the design");
    let design = match &args.design {
        None => problem.domain_design()?,
        Some(p) => Some(read_design(p, &model)?),
    };
    let scale = model
        .element_scales(design.as_ref())
        .map_err(|e| problem.err(e))?;
    for w in &model.warnings {
        bar.suspend(|| eprintln!("warning: {w}"));
    }
    bar.set_position(2);
    bar.set_message(format!(
        "solving {} dofs, {} load case(s)",
        model.num_dofs(),
        model.cases.len()
    ));
    let sol = solve(&model, &scale, None).map_err(|e| problem.err(e))?;
    bar.finish_and_clear();
    for w in &sol.warnings {
        eprintln!("warning: {w}");
    }
    for e in &sol.errors {
        eprintln!("error: {}: {e}", args.problem.display());
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    let d = model.dim();
    let mut cases = Vec::new();
    let mut point_data: Vec<(String, Vec<f64>)> = Vec::new();
    let mut cell_data: Vec<(String, Vec<f64>)> = vec![("design".into(), scale.clone())];
    let single = sol.cases.len() == 1;
    for (c, cs) in sol.cases.iter().enumerate() {
        let suffix = if single {
            String::new()
        } else {
            format!("_{}", cs.name)
        };
        let r = reactions(&model, &scale, c, &cs.displacement);
        let applied = total(&model, &model.force(c, &scale), None);
        let reacted = total(&model, &r, None);
        let fields = element_fields(&model, &scale, &cs.displacement);
        cases.push(CaseReport {
            name: cs.name.clone(),
            compliance: cs.compliance,
            max_displacement: max_solid_displacement(&model, &scale, &cs.displacement),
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
                    force: total(&model, &r, Some(&s.dofs)).to_array()[..d].to_vec(),
                })
                .collect(),
            max_von_mises: fields.von_mises.iter().copied().fold(0.0, f64::max),
        });
        let mut u3 = vec![0.0; 3 * model.lattice.num_nodes()];
        for (n, chunk) in cs.displacement.chunks(d).enumerate() {
            u3[3 * n..3 * n + d].copy_from_slice(chunk);
        }
        point_data.push((format!("displacement{suffix}"), u3));
        cell_data.push((
            format!("strain_energy_density{suffix}"),
            fields.strain_energy_density,
        ));
        cell_data.push((format!("von_mises{suffix}"), fields.von_mises));
    }
    let mut warnings = model.warnings.clone();
    warnings.extend(sol.warnings.iter().cloned());
    let errors = sol.errors.clone();
    let report = AnalysisReport {
        problem: args.problem.display().to_string(),
        design: args.design.as_ref().map(|p| p.display().to_string()),
        grid: GridReport::new(&model.grid, d),
        elements: model.lattice.num_elems(),
        solid_elements: design
            .as_ref()
            .map_or(model.lattice.num_elems(), |o| o.count()),
        dofs: model.num_dofs(),
        fixed_dofs: model.fixed.len(),
        method: format!("{:?}", sol.method).to_lowercase(),
        levels: sol.levels,
        iterations: sol.iterations(),
        seconds: sol.seconds,
        setup_seconds: sol.setup_seconds,
        compliance: sol.compliance(),
        max_displacement: cases.iter().map(|c| c.max_displacement).fold(0.0, f64::max),
        cases,
        warnings,
        errors,
    };
    let json_path = args.out.join("analysis.json");
    write_json(&json_path, &report)?;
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
    if !sol.errors.is_empty() {
        anyhow::bail!(
            "{}: the analysis has {} error-level warning(s) (above, and `errors` in {}): its displacements and compliance do not describe the part",
            args.problem.display(),
            sol.errors.len(),
            json_path.display()
        );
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
