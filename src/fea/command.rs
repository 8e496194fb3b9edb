//! `feasible analyze PROBLEM.toml [--design MESH_OR_GRID] --out DIR`: one linear elastic analysis, written as JSON and VTK.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::json;

use crate::fea::post::{element_fields, reactions, total};
use crate::fea::problem::{ProblemFile, load_solid};
use crate::fea::solve::solve;
use crate::fea::vtk::{Field, read_design_vti, write_vti};
use crate::geom::grid::voxelize;

/// Arguments of `feasible analyze`.
#[derive(clap::Args, Debug, Clone)]
pub struct AnalyzeArgs {
    /// The problem file (TOML; every key is documented in the README).
    pub problem: PathBuf,
    /// A design inside the domain: a `.grid` file from `feasible prune`, a `.vti`, or a closed mesh (.obj, .stl, .gltf, .glb; cells whose centre is
    /// inside are solid) or a .vti grid with a cell array (value >= 0.5 is solid). Default: the
    /// whole domain is solid.
    #[arg(long)]
    pub design: Option<PathBuf>,
    /// Output directory (created): analysis.json and analysis.vti.
    #[arg(long)]
    pub out: PathBuf,
    /// Print nothing but warnings and errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Run the analysis.
pub fn run(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let problem = ProblemFile::read(&args.problem)?;
    let base = args.problem.parent().unwrap_or(Path::new("."));
    let model = problem
        .model(base)
        .with_context(|| format!("{}", args.problem.display()))?;
    let design = match &args.design {
        None => None,
        Some(p) => {
            let ext = p
                .extension()
                .and_then(|e| e.to_str())
                .unwrap_or("")
                .to_ascii_lowercase();
            let occ = if ext == "vti" {
                read_design_vti(p, &model.grid)?
            } else if ext == "grid" {
                // A maximal element from `feasible prune` (or any feasible-grid file), sampled at
                // the analysis grid's cell centres.
                let (g, _) = crate::geom::Occupancy::read_grid(p)?;
                if g.spec == model.grid {
                    g
                } else {
                    let grid = model.grid;
                    crate::geom::Occupancy {
                        spec: grid,
                        cells: (0..grid.len())
                            .map(|i| {
                                g.spec
                                    .cell_of(grid.center_of(i))
                                    .is_some_and(|[a, b, c]| g.get(a, b, c))
                            })
                            .collect(),
                    }
                }
            } else {
                let solid = load_solid(p)?;
                voxelize(&*solid, model.grid)
            };
            if occ.count() == 0 {
                anyhow::bail!(
                    "{}: the design has no solid cell inside the domain {} .. {}",
                    p.display(),
                    model.grid.origin,
                    model.grid.max()
                );
            }
            Some(occ)
        }
    };
    let scale = model.element_scales(design.as_ref())?;
    for w in &model.warnings {
        eprintln!("warning: {w}");
    }
    let sol = solve(&model, &scale, None)?;
    for w in &sol.warnings {
        eprintln!("warning: {w}");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    let d = model.dim();
    let mut cases_json = Vec::new();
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
        let per_support: Vec<_> = model
            .supports
            .iter()
            .map(|s| {
                let t = total(&model, &r, Some(&s.dofs));
                json!({ "support": s.name, "force": &t.to_array()[..d] })
            })
            .collect();
        let imbalance = (applied + reacted).length();
        let fields = element_fields(&model, &scale, &cs.displacement);
        cases_json.push(json!({
            "name": cs.name,
            "compliance": cs.compliance,
            "max_displacement": cs.max_displacement,
            "iterations": cs.iterations,
            "relative_residual": cs.relative_residual,
            "applied_force": &applied.to_array()[..d],
            "reaction_force": &reacted.to_array()[..d],
            "force_imbalance": imbalance,
            "reactions": per_support,
            "max_von_mises": fields.von_mises.iter().copied().fold(0.0, f64::max),
        }));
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
    let max_disp = sol
        .cases
        .iter()
        .map(|c| c.max_displacement)
        .fold(0.0, f64::max);
    let mut warnings = model.warnings.clone();
    warnings.extend(sol.warnings.iter().cloned());
    let report = json!({
        "problem": args.problem.display().to_string(),
        "design": args.design.as_ref().map(|p| p.display().to_string()),
        "dim": d,
        "grid": { "origin": &model.grid.origin.to_array()[..d], "voxel": model.grid.spacing,
                  "cells": &model.grid.dims[..d] },
        "elements": model.lattice.num_elems(),
        "solid_elements": design.as_ref().map_or(model.lattice.num_elems(), |o| o.count()),
        "dofs": model.num_dofs(),
        "fixed_dofs": model.fixed.len(),
        "method": format!("{:?}", sol.method).to_lowercase(),
        "levels": sol.levels,
        "iterations": sol.iterations(),
        "seconds": sol.seconds,
        "setup_seconds": sol.setup_seconds,
        "compliance": sol.compliance(),
        "max_displacement": max_disp,
        "cases": cases_json,
        "warnings": warnings,
    });
    let json_path = args.out.join("analysis.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    let vti_path = args.out.join("analysis.vti");
    let points: Vec<Field> = point_data
        .iter()
        .map(|(n, v)| Field {
            name: n,
            components: 3,
            values: v,
        })
        .collect();
    let cells: Vec<Field> = cell_data
        .iter()
        .map(|(n, v)| Field {
            name: n,
            components: 1,
            values: v,
        })
        .collect();
    write_vti(&vti_path, &model.grid, &points, &cells)?;
    if !args.quiet {
        eprintln!(
            "{} dofs, {} load case(s), {} in {:.3} s ({} iterations, {} levels): compliance {:.6e}, \
             max displacement {:.6e}\nwrote {} and {}",
            model.num_dofs(),
            sol.cases.len(),
            format!("{:?}", sol.method).to_lowercase(),
            sol.seconds,
            sol.iterations(),
            sol.levels,
            sol.compliance(),
            max_disp,
            json_path.display(),
            vti_path.display()
        );
    }
    Ok(())
}
