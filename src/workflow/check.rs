//! Checking a design against every requirement of a problem, by forward solvers independent of the ones that pruned.
//!
//! [`check`] (or a [`Checker`] built once and used for many designs) evaluates each requirement
//! that [`crate::workflow::classify`] lists, on any design on the problem's grid, whoever made
//! it:
//!
//! * the domain: the design (a mesh's bounding box, within half a voxel) lies in Ω0;
//! * each pointwise constraint through its forward check
//!   ([`crate::prune::PointwiseConstraint::check`]: dense sampled poses, winding numbers,
//!   parry3d intersection tests), with the signed margin (the continuous margin g*, negated,
//!   at up to [`MARGIN_POINTS`] of the checked points) and the worst point;
//! * preserved regions: every preserved cell is solid;
//! * compliance, max displacement (FEA of the design), the stress p-norm, the support volume,
//!   the tool's inaccessible removed volume (the explore terms' own evaluations, on the
//!   thresholded design), mass (density × volume);
//! * filters and the minimum volume fraction, as values.
//!
//! Every row's `ok` is computed: `Some(value <= limit)` where the requirement has a bound,
//! `None` (a value, not a pass/fail) where it has none (compliance, a term without `limit`);
//! compliance fails when the analysis finds material off the supports that carries load (an
//! error-level island: the design cannot carry that load).
//! Margins are signed, positive when satisfied, in the requirement's units.

use std::fmt;
use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::explore::{DesignState, FilterSettings, Term, TermSettings, build_term};
use crate::fea::solve::solve_on;
use crate::fea::{Model, element_stresses};
use crate::geom::{GridSpec, Occupancy};
use crate::problem::Problem;
use crate::problem::prune::Constraints;
use crate::report::GridReport;
use crate::workflow::classify::{Class, Requirement, Source, classify};
use crate::workflow::design::DesignInput;
use crate::workflow::mesh_check::{MeshSamples, mesh_row};

/// At most this many of a containment-under-motion constraint's checked points get the
/// continuous margin (evenly strided, plus the first failing point): that margin follows the
/// whole motion, so it costs more than the pass/fail test. Other kinds get it at every point.
pub const MARGIN_POINTS: usize = 2048;

/// One requirement evaluated on one design.
#[derive(Clone, Debug, Serialize)]
pub struct CheckRow {
    /// The requirement's name.
    pub name: String,
    /// Its kind (see [`Requirement::kind`]).
    pub kind: String,
    /// Its class.
    pub class: Class,
    /// Pass (`Some(true)`), fail (`Some(false)`), or a value without a bound (`None`).
    pub ok: Option<bool>,
    /// Signed margin, positive when satisfied (`limit − value` for bounds; the least clearance
    /// for pointwise constraints), in `unit`.
    pub margin: Option<f64>,
    /// The measured value, in `unit`.
    pub value: Option<f64>,
    /// The bound, in `unit`.
    pub limit: Option<f64>,
    /// Unit of value, limit and margin.
    pub unit: String,
    /// How it was evaluated.
    pub method: String,
    /// What was found (counts, tested points).
    pub detail: String,
    /// For a failing requirement with a location: the worst point found.
    pub worst_point: Option<[f64; 3]>,
}

impl CheckRow {
    /// A row of requirement `r`, evaluated by `method`, with no value yet.
    pub(crate) fn new(r: &Requirement, method: impl Into<String>) -> CheckRow {
        CheckRow {
            name: r.name.clone(),
            kind: r.kind.clone(),
            class: r.class,
            ok: None,
            margin: None,
            value: None,
            limit: r.limit,
            unit: r.unit.clone(),
            method: method.into(),
            detail: String::new(),
            worst_point: None,
        }
    }

    /// Set value and compute ok and margin from the limit (feasible when value <= limit).
    fn bound(mut self, value: f64) -> CheckRow {
        self.value = Some(value);
        if let Some(l) = self.limit {
            self.ok = Some(value <= l);
            self.margin = Some(l - value);
        }
        self
    }
}

/// Every requirement of a problem on one design.
#[derive(Clone, Debug, Serialize)]
pub struct CheckReport {
    /// The problem file.
    pub problem: String,
    /// The design file.
    pub design: String,
    /// The grid the design was evaluated on.
    pub grid: GridReport,
    /// Volume of the design's cells.
    pub design_volume: f64,
    /// One row per requirement, in the plan's order.
    pub rows: Vec<CheckRow>,
    /// The delivered mesh, when the design has one (a mesh file, or the mesh a run wrote).
    pub mesh: Option<String>,
    /// One row per pointwise constraint on the delivered mesh itself
    /// ([`crate::workflow::mesh_check`]); empty without a mesh.
    pub mesh_rows: Vec<CheckRow>,
    /// Rows that pass.
    pub passed: usize,
    /// Rows that fail.
    pub failed: usize,
    /// Rows that are values without a bound.
    pub values: usize,
    /// No row fails.
    pub all_ok: bool,
    /// Warnings of the analysis (islands, loads on void).
    pub warnings: Vec<String>,
    /// Wall time, seconds.
    pub seconds: f64,
}

impl CheckReport {
    /// The row of the requirement named `name`.
    pub fn row(&self, name: &str) -> Option<&CheckRow> {
        self.rows.iter().find(|r| r.name == name)
    }
}

/// Everything a check needs that does not depend on the design, built once per problem.
pub struct Checker<'p> {
    problem: &'p Problem,
    requirements: Vec<Requirement>,
    grid: GridSpec,
    /// The domain's cells (in the default mode, as pruning starts from them).
    domain: Occupancy,
    constraints: Constraints,
    /// Per `[[preserve]]`, its cells.
    preserved: Vec<Vec<bool>>,
    model: Option<Model>,
    /// Per `[[explore.term]]`, the term (with a model).
    terms: Vec<Box<dyn Term>>,
    /// The settings of `terms`: the file's and the routed ones
    /// ([`crate::workflow::classify::explore_terms`]).
    term_settings: Vec<TermSettings>,
    /// The start set of exploration (the maximal element, or the domain), when known.
    start: Option<Occupancy>,
    /// The analysis model on the start set's cells (as exploration's), built on first use.
    start_model: Option<Model>,
    /// The ranks that analyse together ([`Checker::on`]); one process by default.
    comm: &'p dyn crate::dist::Communicator,
}

impl<'p> Checker<'p> {
    /// Build the constraints, preserved cells, analysis model and terms of `problem`. Errors
    /// name the problem file and key.
    pub fn new(problem: &'p Problem) -> Result<Checker<'p>> {
        let requirements = classify(problem)?;
        let grid = problem.grid()?;
        let (dom, _) = problem.domain()?;
        let domain = dom.cells(grid, problem.default_mode());
        let constraints = problem.constraints()?;
        let mut preserved = Vec::new();
        for p in &problem.file.preserve {
            let mut one = problem.clone();
            one.file.preserve = vec![p.clone()];
            preserved.push(one.preserved(&domain)?.unwrap_or_default());
        }
        let f = &problem.file;
        let model = if !f.supports.is_empty() && !f.loads.is_empty() {
            Some(problem.model()?)
        } else {
            None
        };
        let mut terms = Vec::new();
        let term_settings = crate::workflow::classify::explore_terms(problem)?;
        if let Some(m) = &model {
            f.explore
                .validate(m)
                .map_err(|e| problem.err(format!("[explore]: {e}")))?;
            for t in &term_settings {
                terms.push(
                    build_term(t, m, problem.base())
                        .map_err(|e| problem.err(format!("[[explore.term]]: {e}")))?,
                );
            }
        }
        let start = if f.constraints.is_empty() {
            Some(domain.clone())
        } else {
            None
        };
        Ok(Checker {
            problem,
            requirements,
            grid,
            domain,
            constraints,
            preserved,
            model,
            terms,
            term_settings,
            start,
            start_model: None,
            comm: &crate::dist::Serial,
        })
    }

    /// Analyse on the ranks of `comm` (every rank then checks the same designs in the same
    /// order): the solve (and a term's adjoint) is distributed where
    /// [`crate::fea::solve::distributes`] says so. Rank 0 gets the report; the other ranks
    /// only take part in the analysis, and their reports have no rows.
    pub fn on(mut self, comm: &'p dyn crate::dist::Communicator) -> Self {
        self.comm = comm;
        self
    }

    /// Use `start` as the start set of exploration (e.g. the maximal element a run already
    /// pruned) for the tool term's removed cells and the volume fraction. Without it the
    /// checker prunes the problem itself on the first check of a problem with loads (the start
    /// set is the domain when there are no pointwise constraints).
    pub fn with_start(mut self, start: Occupancy) -> Result<Self> {
        if start.spec.dims != self.grid.dims {
            return Err(Error::Invalid(format!(
                "the start set's grid {:?} does not match the problem's grid {:?}",
                start.spec.dims, self.grid.dims
            )));
        }
        self.start = Some(start);
        Ok(self)
    }

    /// The problem's grid (designs must be read onto it, [`crate::workflow::read_design`]).
    pub fn grid(&self) -> GridSpec {
        self.grid
    }

    /// Read a design file onto this problem's grid, a 2D part's mesh at its thickness
    /// ([`crate::workflow::read_design_plate`]).
    pub fn read_design(&self, path: &std::path::Path) -> Result<DesignInput> {
        crate::workflow::read_design_plate(path, self.grid, self.problem.thickness())
    }

    /// The requirements, classified, in the order of the rows.
    pub fn requirements(&self) -> &[Requirement] {
        &self.requirements
    }

    fn ensure_start(&mut self) -> Result<()> {
        if self.start.is_none() {
            let (max, _) = self.problem.maximal_element(|_, _, _| {})?;
            self.start = Some(max.occupancy);
        }
        Ok(())
    }

    /// Evaluate every requirement on `design` (on this problem's grid).
    pub fn check(&mut self, design: &DesignInput) -> Result<CheckReport> {
        let t0 = Instant::now();
        let occ = &design.occupancy;
        if occ.spec.dims != self.grid.dims {
            return Err(Error::format(
                &design.path,
                format!(
                    "the design's grid {:?} is not the problem's grid {:?}; read it with read_design onto the problem's grid",
                    occ.spec.dims, self.grid.dims
                ),
            ));
        }
        if self.model.is_some() {
            // The start set of exploration: volume fractions and the tool's removed cells are of it.
            self.ensure_start()?;
        }
        let spec = self.grid;
        let mut rows = Vec::new();
        let mut warnings = Vec::new();

        // The analysis, once, when there are loads: on the start set's cells, as exploration
        // analyses its designs (a design with solid outside the start set: on both).
        let fresh;
        let on_start = match (&self.model, &self.start) {
            (Some(_), Some(start)) => {
                let inside = occ.cells.iter().zip(&start.cells).all(|(&d, &s)| s || !d);
                if inside {
                    if self.start_model.is_none() {
                        self.start_model = Some(self.problem.model_on(start)?);
                    }
                    self.start_model.as_ref()
                } else {
                    let mut both = start.clone();
                    for (b, &d) in both.cells.iter_mut().zip(&occ.cells) {
                        *b |= d;
                    }
                    fresh = self.problem.model_on(&both)?;
                    Some(&fresh)
                }
            }
            (m, _) => m.as_ref(),
        };
        let analysis = match on_start {
            Some(model) => {
                let scale = model.element_scales(Some(occ))?;
                let sol = solve_on(self.comm, model, &scale, None).map_err(|e| {
                    Error::format(
                        &design.path,
                        format!("the analysis of the design failed: {e}"),
                    )
                })?;
                warnings.extend(model.warnings.iter().cloned());
                warnings.extend(sol.warnings.iter().cloned());
                warnings.extend(sol.errors.iter().map(|e| format!("error: {e}")));
                Some((scale, sol))
            }
            None => None,
        };
        let density: Vec<f64> = occ.cells.iter().map(|&c| c as u8 as f64).collect();
        let start_cells = self.start.as_ref().unwrap_or(&self.domain);
        let start_volume = start_cells.volume();
        let start_label = if self.start.is_some() {
            "start set"
        } else {
            "domain (the start set was not computed)"
        };
        let volume_fraction = occ.volume() / start_volume.max(f64::MIN_POSITIVE);
        let mut term_evals: Vec<Option<crate::explore::TermEval>> = Vec::new();
        if let (Some(model), Some((scale, sol))) = (&self.model, &analysis) {
            let stress: Vec<Vec<f64>> = sol
                .cases
                .iter()
                .map(|c| element_stresses(model, scale, c.displacement.to_box()))
                .collect();
            let state = DesignState {
                model,
                density: &density,
                solution: sol,
                stress: &stress,
                active: &start_cells.cells,
                volume_fraction,
                comm: self.comm,
            };
            for t in self.terms.iter_mut() {
                term_evals.push(Some(t.evaluate(&state)?));
            }
        }

        // The other ranks of [`Checker::on`] only take part in the analysis and the terms.
        let req = match self.comm.is_root() {
            true => self.requirements.clone(),
            false => Vec::new(),
        };
        for r in &req {
            let row = match (&r.source, r.kind.as_str()) {
                (Source::Domain, _) => self.domain_row(r, design),
                (Source::Constraint { index }, _) => self.constraint_row(r, *index, occ),
                (Source::Preserve { index }, _) => {
                    let cells = &self.preserved[*index];
                    let missing: Vec<usize> = (0..spec.len())
                        .filter(|&i| cells[i] && !occ.cells[i])
                        .collect();
                    let total = cells.iter().filter(|&&c| c).count();
                    let mut row = CheckRow::new(r, "every preserved cell is solid in the design")
                        .bound(missing.len() as f64 * spec.cell_volume());
                    row.detail = format!("{} of {} preserved cells missing", missing.len(), total);
                    row.worst_point = missing.first().map(|&i| spec.center_of(i).to_array());
                    row
                }
                (Source::Loads, "compliance") => {
                    let mut row = CheckRow::new(
                        r,
                        "FEA of the design: weighted sum of fᵀu over the load cases",
                    );
                    if let (Some(model), Some((_, sol))) = (&self.model, &analysis) {
                        let w = self.problem.file.explore.weights(model);
                        let c: f64 = sol
                            .cases
                            .iter()
                            .zip(&w)
                            .map(|(c, w)| w * c.compliance)
                            .sum();
                        row = row.bound(c);
                        row.detail = format!(
                            "{} load case(s), {} CG iterations",
                            sol.cases.len(),
                            sol.iterations()
                        );
                        // A load carried by material off the supports acts on the ersatz void
                        // stiffness only: the design cannot carry it, whatever its compliance.
                        if !sol.errors.is_empty() {
                            row.ok = Some(false);
                            row.detail =
                                format!("the load path is broken: {}", sol.errors.join("; "));
                        }
                    }
                    row
                }
                (Source::Loads, _) => {
                    let mut row = CheckRow::new(r, "volume of the design's cells");
                    row.value = Some(occ.volume());
                    row.detail = format!("{} cells", occ.count());
                    row
                }
                (Source::Term { index }, _) => {
                    let mut row = CheckRow::new(r, crate::workflow::plan::check_method(r));
                    if let Some(Some(ev)) = term_evals.get(*index) {
                        row.limit = ev.limit;
                        row = row.bound(ev.value);
                        if matches!(self.term_settings[*index], TermSettings::Tool(_)) {
                            // The worst inaccessible removed cell: void, in the start set, largest μ.
                            let worst = (0..spec.len())
                                .filter(|&i| !occ.cells[i] && start_cells.cells[i])
                                .max_by(|&a, &b| ev.field[a].total_cmp(&ev.field[b]));
                            if let Some(i) = worst.filter(|&i| ev.field[i] > 0.0) {
                                row.detail = format!(
                                    "largest μ of a removed cell {:.3}; removed cells counted inside the {start_label}",
                                    ev.field[i]
                                );
                                if row.ok == Some(false) {
                                    row.worst_point = Some(spec.center_of(i).to_array());
                                }
                            } else {
                                row.detail = "every removed cell is accessible (μ = 0)".into();
                            }
                        }
                    }
                    row
                }
                (Source::Filter { index }, _) => self.filter_row(r, *index, occ, start_cells),
                (Source::Explore { .. }, "mass_limit") => {
                    let material = self.problem.material()?;
                    if material.density <= 0.0 {
                        return Err(self.problem.err(
                            "[explore] mass_limit needs the material density: set material.density (mass per volume)",
                        ));
                    }
                    let cell = match &self.model {
                        Some(m) => m.element.volume,
                        None if spec.is_planar() => spec.cell_volume() * material.thickness,
                        None => spec.cell_volume(),
                    };
                    let volume = occ.count() as f64 * cell;
                    let mut row = CheckRow::new(r, "material density × design volume")
                        .bound(material.density * volume);
                    row.detail = format!("density {} × volume {volume}", material.density);
                    row
                }
                (Source::Explore { .. }, "max_displacement") => {
                    let mut row = CheckRow::new(
                        r,
                        "FEA of the design: largest nodal displacement over the nodes of solid elements, all load cases",
                    );
                    if let Some((_, sol)) = &analysis {
                        let d = sol
                            .cases
                            .iter()
                            .map(|c| c.max_displacement)
                            .fold(0.0, f64::max);
                        row = row.bound(d);
                        row.detail = format!("over {} load case(s)", sol.cases.len());
                    }
                    row
                }
                (Source::Explore { .. }, _) => {
                    let mut row = CheckRow::new(r, format!("design volume / {start_label} volume"));
                    row.value = Some(volume_fraction);
                    row.detail = format!(
                        "the trace stops at {}",
                        self.problem.file.explore.min_volume_fraction
                    );
                    row
                }
            };
            rows.push(row);
        }
        let mesh_rows = match &design.mesh {
            Some(m) => self.mesh_rows(&m.mesh),
            None => Vec::new(),
        };
        let all = || rows.iter().chain(&mesh_rows);
        let failed = all().filter(|r| r.ok == Some(false)).count();
        let passed = all().filter(|r| r.ok == Some(true)).count();
        let values = rows.len() + mesh_rows.len() - failed - passed;
        Ok(CheckReport {
            problem: self.problem.path.display().to_string(),
            design: design.path.display().to_string(),
            grid: GridReport::new(&spec, self.problem.dim()),
            design_volume: occ.volume(),
            rows,
            mesh: design.mesh.as_ref().map(|m| m.path.display().to_string()),
            mesh_rows,
            passed,
            failed,
            values,
            all_ok: failed == 0,
            warnings,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }

    /// One row per pointwise constraint on `mesh` itself: its vertices and dense surface
    /// samples ([`crate::workflow::mesh_check`]).
    fn mesh_rows(&self, mesh: &crate::geom::TriMesh) -> Vec<CheckRow> {
        let samples = MeshSamples::new(mesh, &self.grid);
        self.requirements
            .iter()
            .filter_map(|r| match r.source {
                Source::Constraint { index } => {
                    let (c, mode) = &self.constraints[index];
                    Some(mesh_row(r, c.as_ref(), *mode, &samples))
                }
                _ => None,
            })
            .collect()
    }

    /// Ω ⊆ Ω0: a mesh's bounding box inside the domain's (to half a voxel, the resolution of
    /// the grid) and no design cell outside the domain's cells.
    fn domain_row(&self, r: &Requirement, design: &DesignInput) -> CheckRow {
        let spec = self.grid;
        let occ = &design.occupancy;
        let outside: Vec<usize> = (0..spec.len())
            .filter(|&i| occ.cells[i] && !self.domain.cells[i])
            .collect();
        let bounds = self
            .problem
            .domain()
            .map(|(d, _)| d.bounds())
            .unwrap_or(crate::geom::Aabb {
                min: spec.origin,
                max: spec.max(),
            });
        let axes = if spec.is_planar() { 2 } else { 3 };
        let tol = 0.5 * spec.spacing;
        let mut row = CheckRow::new(
            r,
            "design cells inside the domain's cells; a mesh's bounding box inside the domain box to half a voxel",
        );
        row.limit = Some(0.0);
        let mut ok = outside.is_empty();
        let mut detail = format!("{} design cells outside the domain", outside.len());
        row.worst_point = outside.first().map(|&i| spec.center_of(i).to_array());
        // How far the mesh's box reaches out of the domain's box (negative: clearance inside).
        let excess = design.mesh_bounds.map(|b| {
            let mut worst = (f64::NEG_INFINITY, DVec3::ZERO);
            for a in 0..axes {
                for (e, p) in [
                    (bounds.min[a] - b.min[a], b.min),
                    (b.max[a] - bounds.max[a], b.max),
                ] {
                    if e > worst.0 {
                        worst = (e, p);
                    }
                }
            }
            worst
        });
        match excess {
            Some((e, corner)) => {
                row.value = Some(e);
                row.margin = Some(tol - e);
                row.limit = Some(tol);
                if e > tol {
                    ok = false;
                    row.worst_point.get_or_insert(corner.to_array());
                }
                detail = format!(
                    "{detail}; the mesh's bounding box reaches {e:.4} beyond the domain box (allowed {tol}; the worst point is a corner of that box)"
                );
            }
            None => {
                let v = outside.len() as f64 * spec.cell_volume();
                row.value = Some(v);
                row.margin = Some(-v);
                row.unit = "length^3".into();
            }
        }
        row.ok = Some(ok);
        if ok {
            row.worst_point = None;
        }
        row.detail = detail;
        row
    }

    /// A pointwise constraint by its forward check, with the continuous margin where it has one.
    fn constraint_row(&self, r: &Requirement, index: usize, occ: &Occupancy) -> CheckRow {
        let (c, mode) = &self.constraints[index];
        let mut row = CheckRow::new(r, "");
        let Some(chk) = c.check(occ, *mode) else {
            row.method = "no forward test independent of pruning for this kind".into();
            return row;
        };
        row.method = chk.method.clone();
        row.ok = Some(chk.ok);
        row.detail = format!(
            "{} of {} tested points fail ({} mode)",
            chk.failures,
            chk.points,
            serde_json::to_value(mode)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        );
        let mut pts = crate::prune::check::check_points_of(occ, *mode);
        // The margin along a motion follows the whole trajectory: a strided subset. Static
        // margins (a region, a ball body) are one distance query: every point.
        let budget = if c.kind() == "containment_under_motion" {
            MARGIN_POINTS
        } else {
            usize::MAX
        };
        let stride = pts.len().div_ceil(budget).max(1);
        pts = pts.into_iter().step_by(stride).collect();
        if let Some(p) = chk.first_failure {
            pts.push(DVec3::from_array(p));
        }
        let margins: Vec<(f64, DVec3)> = pts
            .par_iter()
            .filter_map(|&x| c.margin(x).map(|g| (g, x)))
            .collect();
        let worst = margins.iter().copied().max_by(|a, b| a.0.total_cmp(&b.0));
        match worst {
            Some((g, x)) => {
                row.value = Some(g);
                row.limit = Some(0.0);
                row.margin = Some(-g);
                row.unit = "length".into();
                if !chk.ok {
                    row.worst_point = Some(if g > 0.0 {
                        x.to_array()
                    } else {
                        chk.first_failure.unwrap_or(x.to_array())
                    });
                }
                row.detail = format!(
                    "{}; margin over {} of the points",
                    row.detail,
                    margins.len()
                );
            }
            None => {
                row.value = Some(chk.failures as f64);
                row.limit = Some(0.0);
                row.margin = Some(-(chk.failures as f64));
                row.unit = "points".into();
                row.worst_point = chk.first_failure;
            }
        }
        row
    }

    /// A filter's shape on the design, as a value: the volume that breaks it.
    fn filter_row(
        &self,
        r: &Requirement,
        index: usize,
        occ: &Occupancy,
        region: &Occupancy,
    ) -> CheckRow {
        let spec = self.grid;
        let mut row = CheckRow::new(r, "");
        let axis_of = |s: &str| crate::explore::terms::parse_axis("filter.axis", s).map(|a| a.axis);
        let count = match &self.problem.file.explore.filter[index] {
            FilterSettings::Extrusion { axis } => {
                row.method = format!(
                    "per column along {axis} inside the {}: cells that differ from the column's majority",
                    if self.start.is_some() {
                        "start set"
                    } else {
                        "domain"
                    }
                );
                let Ok(a) = axis_of(axis) else {
                    return row;
                };
                let n = spec.dims[a];
                let (u, v) = match a {
                    0 => (1, 2),
                    1 => (0, 2),
                    _ => (0, 1),
                };
                let mut bad = 0usize;
                for q in 0..spec.dims[v] {
                    for p in 0..spec.dims[u] {
                        let (mut s, mut t) = (0usize, 0usize);
                        for k in 0..n {
                            let mut c = [0usize; 3];
                            c[a] = k;
                            c[u] = p;
                            c[v] = q;
                            let i = spec.index(c[0], c[1], c[2]);
                            if region.cells[i] {
                                t += 1;
                                s += occ.cells[i] as usize;
                            }
                        }
                        bad += s.min(t - s);
                    }
                }
                bad
            }
            FilterSettings::Mirror { axis, .. } => {
                row.method = format!(
                    "cells whose mirror image through the grid's mid-plane normal to {axis} differs"
                );
                let Ok(a) = axis_of(axis) else {
                    return row;
                };
                (0..spec.len())
                    .filter(|&i| {
                        let mut c = spec.coords(i);
                        c[a] = spec.dims[a] - 1 - c[a];
                        let j = spec.index(c[0], c[1], c[2]);
                        region.cells[i] && region.cells[j] && occ.cells[i] != occ.cells[j]
                    })
                    .count()
            }
            FilterSettings::FeatureSize { radius } => {
                let k = (radius / spec.spacing).floor() as usize;
                row.method = format!(
                    "cells removed by a morphological opening of {k} cell(s) (features thinner than about {radius})"
                );
                if k == 0 {
                    0
                } else {
                    let opened = occ.open(k);
                    (0..spec.len())
                        .filter(|&i| occ.cells[i] && !opened.cells[i])
                        .count()
                }
            }
        };
        row.value = Some(count as f64 * spec.cell_volume());
        row.detail = format!("{count} cells");
        row
    }
}

/// Check `design` against every requirement of `problem` (a [`Checker`] used once).
pub fn check(problem: &Problem, design: &DesignInput) -> Result<CheckReport> {
    Checker::new(problem)?.check(design)
}

/// A number for tables: 4 decimals in [1e-3, 1e5), scientific outside, `-` for none.
pub(crate) fn num(v: Option<f64>) -> String {
    match v {
        Some(0.0) => "0".into(),
        Some(x) if (1e-3..1e5).contains(&x.abs()) => format!("{x:.4}"),
        Some(x) => format!("{x:.4e}"),
        None => "-".into(),
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let w = self
            .rows
            .iter()
            .map(|r| r.name.chars().count())
            .chain(self.mesh_rows.iter().map(|r| r.name.chars().count() + 7))
            .max()
            .unwrap_or(4)
            .max(11);
        writeln!(
            f,
            "{:<w$}  {:<9}  {:<6}  {:>11}  {:>11}  {:>11}  unit",
            "requirement", "class", "result", "value", "limit", "margin"
        )?;
        for r in &self.rows {
            let result = match r.ok {
                Some(true) => "pass",
                Some(false) => "FAIL",
                None => "value",
            };
            writeln!(
                f,
                "{:<w$}  {:<9}  {:<6}  {:>11}  {:>11}  {:>11}  {}",
                r.name,
                r.class.as_str(),
                result,
                num(r.value),
                num(r.limit),
                num(r.margin),
                r.unit
            )?;
            if r.ok == Some(false) && (r.worst_point.is_some() || !r.detail.is_empty()) {
                let at = r
                    .worst_point
                    .map(|p| format!(" worst point ({:.4}, {:.4}, {:.4});", p[0], p[1], p[2]))
                    .unwrap_or_default();
                writeln!(f, "{:<w$}    ↳{at} {}", "", r.detail)?;
            }
        }
        if let Some(mesh) = &self.mesh {
            writeln!(
                f,
                "the delivered mesh {mesh}, itself against every pointwise constraint:"
            )?;
            for r in &self.mesh_rows {
                let result = match r.ok {
                    Some(true) => "pass",
                    Some(false) => "FAIL",
                    None => "value",
                };
                writeln!(
                    f,
                    "{:<w$}  {:<9}  {:<6}  {:>11}  {:>11}  {:>11}  {}",
                    format!("{} (mesh)", r.name),
                    r.class.as_str(),
                    result,
                    num(r.value),
                    num(r.limit),
                    num(r.margin),
                    r.unit
                )?;
                let at = r
                    .worst_point
                    .map(|p| format!(" worst point ({:.4}, {:.4}, {:.4});", p[0], p[1], p[2]))
                    .unwrap_or_default();
                writeln!(f, "{:<w$}    ↳{at} {}", "", r.detail)?;
            }
        }
        for m in &self.warnings {
            writeln!(f, "warning: {m}")?;
        }
        if self.all_ok {
            write!(
                f,
                "all {} requirements with a bound pass ({} values reported) for {}",
                self.passed, self.values, self.design
            )
        } else {
            let names: Vec<String> = self
                .rows
                .iter()
                .filter(|r| r.ok == Some(false))
                .map(|r| r.name.clone())
                .chain(
                    self.mesh_rows
                        .iter()
                        .filter(|r| r.ok == Some(false))
                        .map(|r| format!("{} (mesh)", r.name)),
                )
                .collect();
            write!(
                f,
                "{} of {} requirements with a bound FAIL for {}: {}",
                self.failed,
                self.failed + self.passed,
                self.design,
                names.join(", ")
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn problem(text: &str) -> Problem {
        Problem::parse(text, Path::new("test.toml")).unwrap()
    }

    fn design(occupancy: Occupancy) -> DesignInput {
        DesignInput::new("design.grid", occupancy)
    }

    fn ok(r: &CheckReport, kind: &str) -> Option<bool> {
        r.rows
            .iter()
            .find(|q| q.kind == kind)
            .unwrap_or_else(|| panic!("no row {kind}: {r:#?}"))
            .ok
    }

    /// A 2D cantilever 20 × 10 with every bounded requirement that needs the analysis.
    const CANTILEVER: &str = r#"
material = "unit"
[domain]
box = { min = [0, 0], max = [20, 10] }
voxel = 1
[[preserve]]
name = "tip"
region = { box = { min = [18, 4], max = [20, 6] } }
[[support]]
region = { face = "x-" }
[[load]]
region = { point = [20, 5] }
force = [0, -1]
[explore]
mass_limit = LIMIT_MASS
max_displacement = LIMIT_DISP
[[explore.term]]
kind = "support"
limit = LIMIT_SUPPORT
[[explore.term]]
kind = "stress"
limit = LIMIT_STRESS
[[explore.term]]
kind = "tool"
polygon = [[-0.4, -0.4], [0.4, -0.4], [0.4, 30], [-0.4, 30]]
limit = 0
"#;

    fn cantilever(mass: f64, disp: f64, support: f64, stress: f64) -> Problem {
        problem(
            &CANTILEVER
                .replace("LIMIT_MASS", &mass.to_string())
                .replace("LIMIT_DISP", &disp.to_string())
                .replace("LIMIT_SUPPORT", &support.to_string())
                .replace("LIMIT_STRESS", &stress.to_string()),
        )
    }

    /// The domain with a closed hole in the middle (unreachable by a tool from above) and, when
    /// `cut_tip`, without the preserved tip.
    fn holed(spec: GridSpec, cut_tip: bool) -> Occupancy {
        let mut o = Occupancy::filled(spec, true);
        for i in 0..spec.len() {
            let c = spec.center_of(i);
            let hole = (8.0..12.0).contains(&c.x) && (3.0..7.0).contains(&c.y);
            let tip = c.x > 18.0 && (4.0..6.0).contains(&c.y);
            if hole || (cut_tip && tip) {
                o.cells[i] = false;
            }
        }
        o
    }

    #[test]
    fn a_design_whose_loaded_tip_floats_off_the_supports_fails_compliance() {
        let loose = cantilever(1e6, 1e9, 1e9, 1e9);
        let mut checker = Checker::new(&loose).unwrap();
        let spec = checker.grid();
        // A void column at x in [10, 11] cuts the loaded half off the clamped one.
        let mut cut = Occupancy::filled(spec, true);
        for i in 0..spec.len() {
            if (10.0..11.0).contains(&spec.center_of(i).x) {
                cut.cells[i] = false;
            }
        }
        let r = checker.check(&design(cut)).unwrap();
        let row = r.row("compliance").unwrap();
        assert_eq!(row.ok, Some(false), "{r}");
        assert!(row.detail.contains("load path is broken"), "{}", row.detail);
        assert!(!r.all_ok);
        let whole = checker
            .check(&design(Occupancy::filled(spec, true)))
            .unwrap();
        assert_eq!(whole.row("compliance").unwrap().ok, None, "{whole}");
    }

    #[test]
    fn every_bound_that_can_fail_is_shown_to_fail_and_to_pass() {
        let strict = cantilever(1e-6, 1e-9, 0.0, 1e-9);
        let mut checker = Checker::new(&strict).unwrap();
        let spec = checker.grid();
        let bad = checker.check(&design(holed(spec, true))).unwrap();
        for kind in [
            "preserve",
            "mass_limit",
            "max_displacement",
            "support",
            "stress",
            "tool",
        ] {
            assert_eq!(ok(&bad, kind), Some(false), "{kind} should fail: {bad}");
        }
        assert_eq!(ok(&bad, "compliance"), None, "compliance is a value");
        assert!(!bad.all_ok);
        let tool = bad.rows.iter().find(|r| r.kind == "tool").unwrap();
        let p = tool.worst_point.unwrap();
        let in_hole = (8.0..12.0).contains(&p[0]) && (3.0..7.0).contains(&p[1]);
        let in_tip = p[0] > 18.0 && (4.0..6.0).contains(&p[1]);
        assert!(
            in_hole || in_tip,
            "the worst point is a removed, unreachable cell: {p:?}"
        );
        let c = bad.row("compliance").unwrap().value.unwrap();
        assert!(c.is_finite() && c > 0.0);

        let loose = cantilever(1e6, 1e9, 1e9, 1e9);
        let mut checker = Checker::new(&loose).unwrap();
        let good = checker
            .check(&design(Occupancy::filled(spec, true)))
            .unwrap();
        for kind in [
            "preserve",
            "mass_limit",
            "max_displacement",
            "support",
            "stress",
            "tool",
        ] {
            assert_eq!(ok(&good, kind), Some(true), "{kind} should pass: {good}");
        }
        assert!(good.all_ok, "{good}");
        // Margins are limit − value for bounds.
        for r in good
            .rows
            .iter()
            .filter(|r| r.ok.is_some() && r.kind != "preserve")
        {
            let (v, l, m) = (r.value.unwrap(), r.limit.unwrap(), r.margin.unwrap());
            assert!((l - v - m).abs() <= 1e-9 * l.abs().max(1.0), "{r:?}");
        }
    }

    #[test]
    fn a_mass_limit_below_the_designs_mass_fails_and_above_it_passes() {
        let text = |m: f64| {
            format!(
                "material = \"SS304\"\n[domain]\nbox = {{ min = [0, 0, 0], max = [10, 10, 2] }}\nvoxel = 1\n[explore]\nmass_limit = {m}\n"
            )
        };
        // 200 mm³ of SS304 (8e-9 t/mm³): 1.6e-6 t.
        let p = problem(&text(1.5e-6));
        let mut c = Checker::new(&p).unwrap();
        let full = design(Occupancy::filled(c.grid(), true));
        let r = c.check(&full).unwrap();
        let row = r.row("mass limit").unwrap();
        assert!((row.value.unwrap() - 1.6e-6).abs() < 1e-15, "{row:?}");
        assert_eq!(row.ok, Some(false));
        assert!(row.margin.unwrap() < 0.0);
        let p = problem(&text(1.7e-6));
        let r = Checker::new(&p).unwrap().check(&full).unwrap();
        assert_eq!(r.row("mass limit").unwrap().ok, Some(true));
        assert!(r.all_ok);
    }

    #[test]
    fn a_keep_out_and_the_domain_fail_for_a_mesh_that_reaches_outside() {
        let dir = tempfile::tempdir().unwrap();
        let p = problem(
            "[domain]\nbox = { min = [0, 0, 0], max = [10, 10, 4] }\nvoxel = 1\n[[constraint]]\nname = \"hole\"\nkind = \"keep_out\"\nregion = { box = { min = [4, 4, 0], max = [6, 6, 4] } }\n",
        );
        let mut checker = Checker::new(&p).unwrap();
        let grid = checker.grid();
        let write = |name: &str, min: [f64; 3], max: [f64; 3]| {
            let m = crate::geom::Cuboid::new(DVec3::from_array(min), DVec3::from_array(max))
                .unwrap()
                .mesh();
            let path = dir.path().join(name);
            crate::geom::save_mesh(&m, &path).unwrap();
            crate::workflow::read_design(&path, grid).unwrap()
        };
        let big = write("big.stl", [-2.0, -2.0, 0.0], [12.0, 12.0, 4.0]);
        let r = checker.check(&big).unwrap();
        assert_eq!(r.row("domain").unwrap().ok, Some(false), "{r}");
        let hole = r.row("hole").unwrap();
        assert_eq!(hole.ok, Some(false), "{r}");
        assert!(hole.margin.unwrap() < 0.0);
        let w = hole.worst_point.unwrap();
        assert!(
            (4.0..=6.0).contains(&w[0]) && (4.0..=6.0).contains(&w[1]),
            "{w:?}"
        );
        let small = write("small.stl", [0.0, 0.0, 0.0], [3.0, 10.0, 4.0]);
        let r = checker.check(&small).unwrap();
        assert!(r.all_ok, "{r}");
        assert!(r.row("hole").unwrap().margin.unwrap() > 0.0);
    }
}
