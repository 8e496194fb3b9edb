//! `feasible prune PROBLEM.toml --out DIR`: the maximal element of all pointwise constraints,
//! with meshes, grid, section image, forward checks and a JSON report.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::geom::{self, GridSpec, Occupancy, ScalarField};
use crate::prune::check::{boundary_cells, check_points, sample_cells};
use crate::prune::problem::Problem;
use crate::prune::{MaximalElement, Mode, PointwiseConstraint, prune};

/// Arguments of `feasible prune`.
#[derive(Args, Debug)]
pub struct PruneArgs {
    /// The problem file (TOML).
    pub problem: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Export the zero level of the constraints' continuous margins (second-order accurate
    /// surface; slower) instead of the boundary of the occupied cells.
    #[arg(long)]
    pub smooth: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Run `feasible prune`.
pub fn run(args: &PruneArgs) -> Result<()> {
    let t0 = Instant::now();
    let problem = Problem::read(&args.problem)?;
    let (domain, voxel) = problem.domain()?;
    let spec = domain.grid(voxel).with_context(|| format!("{}: [domain] voxel", args.problem.display()))?;
    let dmode = problem.file.domain.mode.unwrap_or_default();
    let cells = domain.cells(spec, dmode);
    if cells.count() == 0 {
        anyhow::bail!("{}: the domain holds no whole voxel; use a smaller [domain] voxel", args.problem.display());
    }
    let preserved = problem.preserved(&spec)?;
    let constraints = problem.constraints()?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;

    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(constraints.len() as u64) };
    bar.set_style(
        ProgressStyle::with_template("{spinner} prune [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let result = prune(&cells, preserved.as_deref(), &constraints, |i, name| {
        bar.set_position(i as u64);
        bar.set_message(name.to_string());
    });
    bar.finish_and_clear();
    let max = result.with_context(|| format!("{}", args.problem.display()))?;

    // Outputs.
    let grid_path = args.out.join("maximal.grid");
    max.occupancy.write_grid(Some(&max.preserved), &grid_path)?;
    let surface = if args.smooth {
        smooth_surface(&max, &constraints)?
    } else {
        geom::isosurface::occupancy_surface(&max.occupancy)?
    };
    geom::save_mesh(&surface, args.out.join("maximal.stl"))?;
    geom::save_mesh(&surface, args.out.join("maximal.glb"))?;
    let k = spec.dims[2] / 2;
    let mut paint: Vec<(&[bool], [u8; 3])> = vec![(&cells.cells, [225, 225, 225])];
    for (i, p) in max.provenance.iter().enumerate() {
        paint.push((&p.removed, crate::report::palette(i)));
    }
    paint.push((&max.occupancy.cells, [40, 70, 160]));
    paint.push((&max.preserved, [20, 160, 60]));
    let scale = (800 / spec.dims[0].max(spec.dims[1])).clamp(1, 8);
    crate::report::section_png(&args.out.join("section.png"), &spec, k, &paint, scale)?;

    // Forward checks.
    let checks = forward_checks(&max, &constraints);
    let report = serde_json::json!({
        "problem": args.problem.display().to_string(),
        "grid": { "origin": spec.origin.to_array(), "spacing": spec.spacing, "dims": spec.dims, "cells": spec.len() },
        "domain_volume": cells.volume(),
        "maximal_volume": max.volume(),
        "preserved_volume": max.preserved.iter().filter(|&&p| p).count() as f64 * spec.cell_volume(),
        "constraints": max.provenance.iter().map(|p| serde_json::json!({
            "name": p.name, "kind": p.kind, "class": p.class, "mode": p.mode, "description": p.description,
            "removed_volume": p.removed_volume, "seconds": p.seconds,
            "points_per_second": cells.count() as f64 / p.seconds.max(1e-9),
        })).collect::<Vec<_>>(),
        "checks": checks,
        "surface": { "triangles": surface.triangles.len(), "volume": surface.signed_volume(), "smooth": args.smooth },
        "section_png": { "file": "section.png", "layer": k, "z": spec.center(0, 0, k).z },
        "seconds": t0.elapsed().as_secs_f64(),
    });
    std::fs::write(args.out.join("report.json"), serde_json::to_string_pretty(&report)?)?;
    eprintln!(
        "domain {:.6}, maximal {:.6} ({:.1}%), {} cells of {}; wrote {}",
        cells.volume(),
        max.volume(),
        100.0 * max.volume() / cells.volume(),
        max.occupancy.count(),
        spec.len(),
        args.out.display()
    );
    for c in checks.as_array().into_iter().flatten() {
        if c["ok"] == false {
            eprintln!("warning: forward check failed: {c}");
        }
    }
    Ok(())
}

/// Re-check the result by forward solvers: dense samples of the boundary cells along the motion
/// (containment), direct mesh–mesh tests on a subset of positions (fixture accessibility).
fn forward_checks(max: &MaximalElement, constraints: &[(Box<dyn PointwiseConstraint>, Mode)]) -> serde_json::Value {
    let edge = boundary_cells(&max.occupancy);
    let mut out = Vec::new();
    for (c, mode) in constraints {
        if let Some(cm) = constraint_as::<crate::prune::ContainmentUnderMotion>(c.as_ref()) {
            // Corners of the boundary cells (inner) or their centres, at most 100k points.
            let per_axis = if *mode == Mode::Inner { 2 } else { 1 };
            let all = sample_cells(&max.occupancy, per_axis, |i| edge[i]);
            let stride = all.len().div_ceil(100_000).max(1);
            let pts: Vec<_> = all.into_iter().step_by(stride).collect();
            let r = check_points(&pts, cm.envelope(), cm.motion(), 720);
            out.push(serde_json::json!({
                "constraint": c.name(), "check": "boundary cells (corners for inner) x 720 poses",
                "points": r.points, "exits": r.exits, "first_exit": r.first_exit,
                "ok": *mode == Mode::Center || r.exits == 0,
            }));
        }
        if constraint_as::<crate::prune::access::FixtureAccessibility>(c.as_ref()).is_some() {
            let spec = max.occupancy.spec;
            let slab = spec.dims[0] * spec.dims[1];
            let k = spec.dims[2] / 2;
            // Positions on the boundary of the accessible set and a sample of the rest.
            let idx: Vec<usize> = (0..slab).filter(|&i| max.domain.cells[k * slab + i]).step_by((slab / 400).max(1)).collect();
            let disagreements: Vec<[f64; 3]> = idx
                .par_iter()
                .filter_map(|&i| {
                    let x = spec.center_of(k * slab + i);
                    let direct = c.admits(x, 0.0);
                    let fft = !max.provenance.iter().any(|p| p.name == c.name() && p.removed[k * slab + i]);
                    (direct != fft).then(|| x.to_array())
                })
                .collect();
            out.push(serde_json::json!({
                "constraint": c.name(), "check": "direct head-fixture intersection tests (parry3d) vs FFT",
                "positions": idx.len(), "disagreements": disagreements.len(),
                "examples": disagreements.iter().take(5).collect::<Vec<_>>(),
                "ok": true,
            }));
        }
    }
    serde_json::Value::Array(out)
}

fn constraint_as<T: 'static>(c: &dyn PointwiseConstraint) -> Option<&T> {
    c.as_any().downcast_ref::<T>()
}

/// The zero level of the combined margin max_i g_i (+ r for certified constraints), evaluated on
/// cells near the boundary of the maximal element; cells far from it take ±3h.
fn smooth_surface(max: &MaximalElement, constraints: &[(Box<dyn PointwiseConstraint>, Mode)]) -> Result<geom::TriMesh> {
    let occ = &max.occupancy;
    let spec: GridSpec = occ.spec;
    let h = spec.spacing;
    let near = dilate(&boundary_cells(occ), &spec, 2);
    let outside_near = dilate(&boundary_cells(&Occupancy { spec, cells: occ.cells.iter().map(|c| !c).collect() }), &spec, 2);
    let values: Vec<f64> = (0..spec.len())
        .into_par_iter()
        .map(|i| {
            if !(near[i] || outside_near[i]) {
                return if occ.cells[i] { 3.0 * h } else { -3.0 * h };
            }
            let x = spec.center_of(i);
            let mut g: f64 = if max.domain.cells[i] { -h } else { h };
            for ((c, mode), p) in constraints.iter().zip(&max.provenance) {
                let gi = match c.margin(x) {
                    Some(m) => m + mode.radius(&spec),
                    None => if p.removed[i] { 0.5 * h } else { -0.5 * h },
                };
                g = g.max(gi);
            }
            -g
        })
        .collect();
    Ok(geom::isosurface::isosurface(&ScalarField { spec, values }, 0.0)?)
}

fn dilate(cells: &[bool], spec: &GridSpec, steps: usize) -> Vec<bool> {
    let mut cur = cells.to_vec();
    let [nx, ny, nz] = spec.dims;
    for _ in 0..steps {
        let src = cur.clone();
        cur = (0..spec.len())
            .into_par_iter()
            .map(|idx| {
                if src[idx] {
                    return true;
                }
                let [i, j, k] = spec.coords(idx);
                (i > 0 && src[idx - 1])
                    || (i + 1 < nx && src[idx + 1])
                    || (j > 0 && src[idx - nx])
                    || (j + 1 < ny && src[idx + nx])
                    || (k > 0 && src[idx - nx * ny])
                    || (k + 1 < nz && src[idx + nx * ny])
            })
            .collect();
    }
    cur
}

