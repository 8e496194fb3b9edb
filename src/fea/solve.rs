//! The forward solve: `solve(model, element_scale, warm) -> Solution`, by multigrid-preconditioned CG or a direct factorisation.

use std::time::Instant;

use rayon::prelude::*;

use crate::dist::Communicator;
use crate::error::{Error, Result};
use crate::fea::active::{ActiveSystem, DistributedSystem};
use crate::fea::deflation::{Deflated, Deflation};
use crate::fea::field::NodalField;
use crate::fea::model::{Method, Model, SolverOptions, VOID_LEVEL};
use crate::fea::multigrid::{DirectSolver, Hierarchy, MultigridOptions, fine_stencil};
use crate::fea::operator::{FineOperator, dot};

/// The result of one load case.
#[derive(Clone, Debug)]
pub struct CaseSolution {
    /// Load case name.
    pub name: String,
    /// Nodal displacements, `dim` values per node: on the box's nodes (dense layout, direct
    /// and distributed solves) or on the active nodes only (a one-process sparse solve).
    pub displacement: NodalField,
    /// The applied nodal forces (gravity included), on the same nodes as the displacements.
    pub force: NodalField,
    /// Compliance `fᵀu` (twice the strain energy).
    pub compliance: f64,
    /// Largest nodal displacement magnitude over the nodes of solid elements (the part, not
    /// the ersatz void; [`crate::fea::post::max_solid_displacement`]).
    pub max_displacement: f64,
    /// CG iterations (0 for a direct solve).
    pub iterations: usize,
    /// Final `‖f − K u‖ / ‖f‖` over the free dofs.
    pub relative_residual: f64,
}

/// The result of a solve: one entry per load case, plus statistics and warnings.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Per load case, in the model's order.
    pub cases: Vec<CaseSolution>,
    /// The method actually used.
    pub method: Method,
    /// Multigrid levels (1 for direct).
    pub levels: usize,
    /// Wall time of the whole solve, seconds.
    pub seconds: f64,
    /// Wall time of building the multigrid hierarchy or the factorisation, seconds.
    pub setup_seconds: f64,
    /// Design-dependent warnings (islands, loads on void), each naming the region.
    pub warnings: Vec<String>,
    /// Error-level warnings: material islands that carry load (their share named), whose
    /// displacements describe the ersatz material, not the part.
    pub errors: Vec<String>,
}

impl Solution {
    /// Total CG iterations over all cases.
    pub fn iterations(&self) -> usize {
        self.cases.iter().map(|c| c.iterations).sum()
    }

    /// Sum of the compliances of all cases.
    pub fn compliance(&self) -> f64 {
        self.cases.iter().map(|c| c.compliance).sum()
    }
}

/// A design given to a solve: per-element stiffness scales (1 = solid; void is the ersatz
/// scale, e.g. 1e-6).
#[derive(Clone, Copy, Debug)]
pub enum Design<'a> {
    /// One scale per cell of the box, in the lattice's order ([`Model::element_scales`]).
    Box(&'a [f64]),
    /// One scale per cell of the model ([`Model::active`]; every cell when it has none), in
    /// ascending box order ([`Model::cells`]): for a part whose box is too big for a box
    /// design. A sparse solve then allocates nothing of the box's size; it still reads the
    /// load cases' box force vectors at the active nodes.
    Cells(&'a [f64]),
}

/// [`solve_with`] for a design on the model's cells only ([`Design::Cells`]).
pub fn solve_cells(
    model: &Model,
    cell_scale: &[f64],
    warm: Option<&Solution>,
    opts: &SolverOptions,
) -> Result<Solution> {
    Solver::new(model).solve_design(Design::Cells(cell_scale), warm, opts)
}

/// Solve every load case of `model` for the design given by per-element stiffness scales
/// (1 = solid; use [`Model::element_scales`] for an occupancy), warm-starting CG from `warm`
/// (a previous solution of the same model) when given. Uses `model.options`.
pub fn solve(model: &Model, element_scale: &[f64], warm: Option<&Solution>) -> Result<Solution> {
    solve_with(model, element_scale, warm, &model.options)
}

/// [`solve`] on the ranks of `comm` (every rank calls it with the same model): the sparse
/// layout's multigrid solve is distributed ([`DistributedSystem`]), and every rank returns the
/// same [`Solution`]; other methods and layouts run on every rank alike.
pub fn solve_on(
    comm: &dyn Communicator,
    model: &Model,
    element_scale: &[f64],
    warm: Option<&Solution>,
) -> Result<Solution> {
    Solver::on(model, comm).solve(element_scale, warm, &model.options)
}

/// Whether [`solve_on`] distributes the solve of `model` with `opts` over `comm`'s ranks: more
/// than one rank, the sparse layout and an iterative method (a system too small to coarsen is
/// still solved whole on every rank).
pub fn distributes(comm: &dyn Communicator, model: &Model, opts: &SolverOptions) -> bool {
    comm.size() > 1 && model.sparse(opts) && resolved_method(model, opts) != Method::Direct
}

/// The method `Auto` stands for on `model`.
fn resolved_method(model: &Model, opts: &SolverOptions) -> Method {
    match opts.method {
        Method::Auto if model.num_dofs() <= opts.direct_max_dofs => Method::Direct,
        Method::Auto => Method::Multigrid,
        m => m,
    }
}

/// [`solve`] with explicit solver options.
pub fn solve_with(
    model: &Model,
    element_scale: &[f64],
    warm: Option<&Solution>,
    opts: &SolverOptions,
) -> Result<Solution> {
    Solver::new(model).solve(element_scale, warm, opts)
}

/// A solver for the designs of one model, keeping between solves what does not depend on the
/// design: the multigrid hierarchy's lattices, element products, coarse matrix pattern and
/// symbolic factorisation and work vectors ([`Hierarchy::refresh`]), or the direct
/// factorisation's matrix pattern. Every solve rebuilds the numbers for its design, so a kept
/// solver gives the same iterates as a fresh one.
pub struct Solver<'m> {
    core: Core<'m>,
    /// The ranks a sparse solve is distributed over (`None`: this process alone).
    ranks: Option<Ranks<'m>>,
}

/// The ranks of a [`Solver::on`] and this rank's part of the distributed system.
struct Ranks<'m> {
    comm: &'m dyn Communicator,
    dist: Option<DistributedSystem<'m>>,
}

/// What a [`Solver`] keeps of one process's systems (sent to a pool thread for a solve that
/// does not communicate: MPI is called from the thread that started it).
struct Core<'m> {
    model: &'m Model,
    mg: Option<(MultigridOptions, Hierarchy)>,
    active: Option<ActiveSystem>,
    direct: Option<DirectSolver>,
    /// The element scales the hierarchy was last built for (a repeated solve of the same
    /// design, e.g. at a tighter tolerance, reuses it as it is).
    built_for: Vec<f64>,
    /// Hierarchies built from scratch so far.
    builds: usize,
}

impl<'m> Solver<'m> {
    /// A solver for `model`; nothing is built before the first solve.
    pub fn new(model: &'m Model) -> Self {
        Self {
            core: Core {
                model,
                mg: None,
                active: None,
                direct: None,
                built_for: Vec::new(),
                builds: 0,
            },
            ranks: None,
        }
    }

    /// A solver for `model` on the ranks of `comm` (see [`solve_on`]); every rank must make the
    /// same calls.
    pub fn on(model: &'m Model, comm: &'m dyn Communicator) -> Self {
        Self {
            ranks: Some(Ranks { comm, dist: None }),
            ..Self::new(model)
        }
    }

    /// How many times a multigrid hierarchy was built from scratch (once, unless the multigrid
    /// options changed between solves).
    pub fn builds(&self) -> usize {
        self.core.builds
    }

    /// [`solve_with`] for `element_scale`, reusing what this solver kept from earlier solves.
    pub fn solve(
        &mut self,
        element_scale: &[f64],
        warm: Option<&Solution>,
        opts: &SolverOptions,
    ) -> Result<Solution> {
        self.solve_design(Design::Box(element_scale), warm, opts)
    }

    /// [`Solver::solve`] for a design given on the box or on the model's cells.
    pub fn solve_design(
        &mut self,
        design: Design<'_>,
        warm: Option<&Solution>,
        opts: &SolverOptions,
    ) -> Result<Solution> {
        if let Some(ranks) = self.ranks.as_mut().filter(|r| r.comm.size() > 1) {
            // On this thread, which may call MPI.
            return self.core.solve_in_pool(design, warm, opts, Some(ranks));
        }
        // Run on a pool thread: the many short parallel loops of a solve then split work between
        // pool threads directly instead of each handing off from the caller's thread.
        let core = &mut self.core;
        rayon::scope(|_| core.solve_in_pool(design, warm, opts, None))
    }
}

impl<'m> Core<'m> {
    /// Make the hierarchy ready for `op`: refreshed in place, or built for new options.
    fn prepare_multigrid(&mut self, op: &FineOperator, opts: &SolverOptions) -> Result<()> {
        let model = self.model;
        match &mut self.mg {
            Some((o, _)) if *o == opts.multigrid && self.built_for == op.scale => {}
            Some((o, h)) if *o == opts.multigrid => {
                // Forget the design first: a failed refresh leaves the hierarchy half built.
                self.built_for.clear();
                if let Err(e) = h.refresh(op) {
                    // A coarsest level that no longer factors: build afresh (it may be dropped).
                    log::debug!("multigrid refresh failed ({e}); building afresh");
                    *h = Hierarchy::new(
                        op,
                        &model.fixed_mask(),
                        &opts.multigrid,
                        &model.mg_symbolic,
                    )?;
                    self.builds += 1;
                }
            }
            _ => {
                self.built_for.clear();
                let h =
                    Hierarchy::new(op, &model.fixed_mask(), &opts.multigrid, &model.mg_symbolic)?;
                self.mg = Some((opts.multigrid, h));
                self.builds += 1;
            }
        }
        if self.built_for != op.scale {
            self.built_for.clear();
            self.built_for.extend_from_slice(op.scale);
        }
        Ok(())
    }

    fn solve_in_pool(
        &mut self,
        design: Design<'_>,
        warm: Option<&Solution>,
        opts: &SolverOptions,
        mut ranks: Option<&mut Ranks<'m>>,
    ) -> Result<Solution> {
        let model = self.model;
        let t0 = Instant::now();
        match design {
            Design::Box(s) => check_scales(model, s)?,
            Design::Cells(s) => check_cell_scales(model, s)?,
        }
        let method = resolved_method(model, opts);
        let distributed = ranks
            .as_deref()
            .is_some_and(|r| distributes(r.comm, model, opts));
        if model.sparse(opts) && method != Method::Direct && !distributed {
            return self.solve_sparse(design, warm, opts, t0);
        }
        // The box's systems: a design on the model's cells goes onto the box (the cells
        // outside are in no system, whatever their scale).
        let boxed;
        let element_scale = match design {
            Design::Box(s) => s,
            Design::Cells(s) => {
                boxed = model.cells_to_box(s);
                &boxed[..]
            }
        };
        let mut warnings = Vec::new();
        let mut errors = Vec::new();
        if opts.check_islands {
            let (w, e) = crate::fea::islands::islands(model, element_scale);
            warnings.extend(w);
            errors.extend(e);
        }
        warnings.extend(crate::fea::post::void_load_warnings(model, element_scale));
        if log::log_enabled!(log::Level::Debug) {
            let solid: Vec<bool> = element_scale.iter().map(|&s| s >= 0.5).collect();
            let c = crate::fea::mechanisms::count(&model.lattice, &solid);
            log::debug!("solve: near-mechanisms of the cells of scale ≥ ½: {c:?}");
        }
        log::debug!("solve: design checks {:.4} s", t0.elapsed().as_secs_f64());
        let system_scale = model.system_scale(element_scale);
        let element_scale: &[f64] = &system_scale;
        // The distributed system has no dof outside the model either; the box's direct and
        // dense systems hold them by identity rows.
        let held = match distributed {
            true => std::borrow::Cow::Borrowed(model.fixed.as_slice()),
            false => model.held_dofs(),
        };
        let op = FineOperator {
            lat: model.lattice,
            ke: &model.element.stiffness,
            scale: element_scale,
            fixed: &held,
        };
        let n = model.num_dofs();
        let distributed = match ranks.as_deref_mut() {
            Some(r) if distributes(r.comm, model, opts) && opts.multigrid.deflate => {
                return Err(Error::Invalid(
                    "[solver] deflate_pieces = true is not available under mpirun yet (the \
                     distributed solver has no deflation space); set it to false, or run one \
                     process"
                        .into(),
                ));
            }
            Some(r) if distributes(r.comm, model, opts) => {
                let rebuild = r
                    .dist
                    .as_ref()
                    .is_none_or(|a| *a.options() != opts.multigrid);
                if rebuild {
                    r.dist = None;
                    r.dist = DistributedSystem::new(r.comm, model, &opts.multigrid)?;
                    self.builds += usize::from(r.dist.is_some());
                }
                r.dist.is_some()
            }
            _ => false,
        };
        let mut forces: Vec<Vec<f64>> = (0..model.cases.len())
            .map(|c| case_force(model, c, element_scale, &held))
            .collect();
        let mut cases = Vec::with_capacity(model.cases.len());
        let mut residuals: Vec<Option<f64>> = Vec::new();
        let setup_seconds;
        let levels;
        match method {
            Method::Direct => {
                let mask = model.fixed_mask();
                let st = fine_stencil(&op, &mask);
                let direct = match &mut self.direct {
                    Some(d) => {
                        d.refactor(&st, &mask)?;
                        d
                    }
                    None => {
                        let (d, sym) = DirectSolver::new(
                            &st,
                            &mask,
                            model.direct_symbolic.get(&model.lattice),
                        )?;
                        model.direct_symbolic.set(model.lattice, sym);
                        self.direct.insert(d)
                    }
                };
                setup_seconds = t0.elapsed().as_secs_f64();
                levels = 1;
                for f in &forces {
                    let mut u = f.clone();
                    direct.solve_in_place(&mut u);
                    for &d in held.iter() {
                        u[d] = 0.0;
                    }
                    cases.push((u, 0usize));
                }
            }
            _ if distributed => {
                let Some(sys) = ranks.and_then(|r| r.dist.as_mut()) else {
                    return Err(Error::Numerical(
                        "distributed system missing (internal)".into(),
                    ));
                };
                sys.set_design(&sys.gather_elems(element_scale))?;
                setup_seconds = t0.elapsed().as_secs_f64();
                levels = sys.num_levels();
                for (c, f) in forces.iter().enumerate() {
                    let x0 = warm
                        .and_then(|w| w.cases.get(c))
                        .map(|w| &w.displacement)
                        .filter(|w| w.num_box_dofs() == n)
                        .map(|w| w.to_box())
                        .map(|w| sys.gather_dofs(w));
                    let (before, cpu) = (sys.traffic(), crate::dist::cpu_seconds());
                    let (x, iterations, rel) = sys
                        .solve(&sys.gather_dofs(f), x0.as_deref(), opts)
                        .map_err(|e| {
                            Error::Invalid(format!("load case '{}': {e}", model.cases[c].name))
                        })?;
                    sys.log_traffic(before, cpu, iterations);
                    residuals.push(Some(rel));
                    cases.push((sys.to_box(&x), iterations));
                }
            }
            _ => {
                self.prepare_multigrid(&op, opts)?;
                setup_seconds = t0.elapsed().as_secs_f64();
                let Some((_, h)) = &mut self.mg else {
                    return Err(Error::Numerical(
                        "multigrid hierarchy missing (internal)".into(),
                    ));
                };
                h.coarse_seconds = 0.0;
                levels = h.num_levels();
                let mut deflation = match opts.multigrid.deflate {
                    true => Deflation::pieces(
                        &model.lattice,
                        element_scale,
                        &model.fixed_mask(),
                        &model.element.stiffness,
                    )?,
                    false => None,
                };
                if let Some(d) = &deflation {
                    log::debug!("deflation: {} free pieces", d.num_pieces());
                }
                for (c, f) in forces.iter_mut().enumerate() {
                    let x0 = warm
                        .and_then(|w| w.cases.get(c))
                        .map(|w| &w.displacement)
                        .filter(|w| w.num_box_dofs() == n)
                        .map(|w| w.to_box());
                    // The force vector becomes the residual during the iterations; built again
                    // after them.
                    let r = pcg_owned(&op, h, std::mem::take(f), x0, opts, deflation.as_mut())
                        .map_err(|e| {
                            Error::Invalid(format!("load case '{}': {e}", model.cases[c].name))
                        })?;
                    *f = case_force(model, c, element_scale, &held);
                    cases.push((r.x, r.iterations));
                }
                log::debug!(
                    "solve: {:.4} s, of which coarsest solves {:.4} s",
                    t0.elapsed().as_secs_f64(),
                    h.coarse_seconds
                );
            }
        }
        let mut out = Vec::with_capacity(cases.len());
        for (c, ((u, iterations), f)) in cases.into_iter().zip(forces).enumerate() {
            let relative_residual = match residuals.get(c).copied().flatten() {
                Some(r) => r,
                None => {
                    let mut ku = vec![0.0; n];
                    op.apply(&u, &mut ku);
                    let fnorm = dot(&f, &f).sqrt();
                    let rnorm = ku
                        .iter()
                        .zip(&f)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                        .sqrt();
                    if fnorm > 0.0 { rnorm / fnorm } else { 0.0 }
                }
            };
            let compliance = dot(&f, &u);
            let all_finite = u.iter().all(|v| v.is_finite());
            let max_displacement =
                crate::fea::post::max_solid_displacement(model, element_scale, &u);
            if !(compliance.is_finite() && all_finite) {
                return Err(Error::Invalid(
                    "the solve produced non-finite displacements; check the material and the loads"
                        .into(),
                ));
            }
            let idx = out.len();
            out.push(CaseSolution {
                name: model.cases[idx].name.clone(),
                displacement: NodalField::on_box(model.dim(), u),
                force: NodalField::on_box(model.dim(), f),
                compliance,
                max_displacement,
                iterations,
                relative_residual,
            });
        }
        Ok(Solution {
            cases: out,
            method,
            levels,
            seconds: t0.elapsed().as_secs_f64(),
            setup_seconds,
            warnings,
            errors,
        })
    }

    /// One process's solve on the sparse active grid: every pass (the design checks, forces,
    /// compliance, largest displacement) runs on the active elements and their nodes, and the
    /// [`Solution`]'s fields stay on the active nodes ([`NodalField`]), so the cost follows the
    /// part, not its box.
    fn solve_sparse(
        &mut self,
        design: Design<'_>,
        warm: Option<&Solution>,
        opts: &SolverOptions,
        t0: Instant,
    ) -> Result<Solution> {
        let model = self.model;
        let rebuild = self
            .active
            .as_ref()
            .is_none_or(|a| *a.options() != opts.multigrid);
        if rebuild {
            self.active = None;
            self.active = Some(ActiveSystem::new(model, &opts.multigrid)?);
            self.builds += 1;
        }
        let Some(sys) = &mut self.active else {
            return Err(Error::Numerical("sparse system missing (internal)".into()));
        };
        let scale = match design {
            Design::Box(s) => sys.gather_elems(s),
            Design::Cells(s) => sys.from_box_order(s),
        };
        // The design first: the fixed dofs below are the hierarchy's, known once it has one.
        sys.set_compact_design(&scale)?;
        let mut forces: Vec<Vec<f64>> = (0..model.cases.len())
            .map(|c| sys.case_load(model, c, &scale))
            .collect();
        let (mut warnings, mut errors) = (Vec::new(), Vec::new());
        if opts.check_islands {
            // The islands' shares of the loads count the supported nodes' loads too.
            let fine = sys.hierarchy().fine();
            let fixed = sys.hierarchy().fixed();
            let (w, e) = crate::fea::islands::islands_on_level(model, fine, &scale, fixed, &forces);
            warnings.extend(w);
            errors.extend(e);
        }
        forces.iter_mut().for_each(|f| sys.zero_fixed(f));
        warnings.extend(crate::fea::post::void_load_warnings_on_level(
            model,
            sys.hierarchy().fine(),
            &scale,
        ));
        if let (true, Design::Box(element_scale)) = (log::log_enabled!(log::Level::Debug), design) {
            let solid = model.system_scale(element_scale);
            let solid: Vec<bool> = solid.iter().map(|&s| s >= 0.5).collect();
            let c = crate::fea::mechanisms::count(&model.lattice, &solid);
            log::debug!("solve: near-mechanisms of the cells of scale ≥ ½: {c:?}");
        }
        log::debug!("solve: design checks {:.4} s", t0.elapsed().as_secs_f64());
        if let Some(d) = sys.deflation() {
            log::debug!("deflation: {} free pieces", d.num_pieces());
        }
        let setup_seconds = t0.elapsed().as_secs_f64();
        let mut cases = Vec::with_capacity(model.cases.len());
        for (c, f) in forces.iter().enumerate() {
            let x0 = warm
                .and_then(|w| w.cases.get(c))
                .map(|w| &w.displacement)
                .filter(|w| w.num_box_dofs() == model.num_dofs())
                .map(|w| w.gather_to(sys.nodes()));
            let cpu = crate::dist::cpu_seconds();
            let (u, iterations, relative_residual) = sys
                .solve_compact(f, x0.as_deref(), opts)
                .map_err(|e| Error::Invalid(format!("load case '{}': {e}", model.cases[c].name)))?;
            log::debug!(
                "sparse solve: {} elements, {iterations} CG iterations, process CPU {:.3} ms per \
                 iteration",
                sys.hierarchy().fine().num_elems(),
                1e3 * (crate::dist::cpu_seconds() - cpu) / iterations.max(1) as f64
            );
            let compliance = dot(f, &u);
            if !(compliance.is_finite() && u.iter().all(|v| v.is_finite())) {
                return Err(Error::Invalid(
                    "the solve produced non-finite displacements; check the material and the loads"
                        .into(),
                ));
            }
            let max_displacement = crate::fea::post::max_solid_displacement_on_level(
                sys.hierarchy().fine(),
                &scale,
                &u,
            );
            cases.push(CaseSolution {
                name: model.cases[c].name.clone(),
                displacement: sys.field(u),
                force: sys.field(f.clone()),
                compliance,
                max_displacement,
                iterations,
                relative_residual,
            });
        }
        Ok(Solution {
            cases,
            method: Method::Multigrid,
            levels: sys.num_levels(),
            seconds: t0.elapsed().as_secs_f64(),
            setup_seconds,
            warnings,
            errors,
        })
    }
}

/// The force vector of load case `c`, zero at the `held` dofs.
fn case_force(model: &Model, c: usize, element_scale: &[f64], held: &[usize]) -> Vec<f64> {
    let mut f = model.force(c, element_scale);
    for &d in held {
        f[d] = 0.0;
    }
    f
}

fn check_scales(model: &Model, s: &[f64]) -> Result<()> {
    let ne = model.lattice.num_elems();
    if s.len() != ne {
        return Err(Error::Invalid(format!(
            "element_scale has {} values but the grid has {ne} elements",
            s.len()
        )));
    }
    check_values(model, s, |e| (format!("element {e}"), String::new()), |e| e)
}

/// [`check_scales`] for a design on the model's cells ([`Design::Cells`]).
fn check_cell_scales(model: &Model, s: &[f64]) -> Result<()> {
    let nc = model.num_cells();
    if s.len() != nc {
        return Err(Error::Invalid(format!(
            "the design on the model's cells has {} values but the model has {nc} cells",
            s.len()
        )));
    }
    let element = |i: usize| model.cells().nth(i).unwrap_or(0);
    check_values(
        model,
        s,
        |i| {
            (
                format!("the model's cell {i}"),
                format!("element {}, ", element(i)),
            )
        },
        element,
    )
}

/// The scales of a design are positive and finite, and some are solid: `name` gives value
/// `i`'s label and what goes before its cell in the parentheses, `element` its box element.
fn check_values(
    model: &Model,
    s: &[f64],
    name: impl Fn(usize) -> (String, String),
    element: impl Fn(usize) -> usize,
) -> Result<()> {
    if let Some((i, v)) = s
        .par_iter()
        .enumerate()
        .find_first(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        let (e, (label, before)) = (element(i), name(i));
        return Err(Error::Invalid(format!(
            "{label} ({before}cell {:?}, centre {}) has stiffness scale {v}: scales must be \
             positive and finite (void is the ersatz scale, e.g. 1e-6, not 0)",
            model.lattice.elem_coords(e),
            model.grid.center_of(e)
        )));
    }
    if s.iter().all(|&v| v < VOID_LEVEL) {
        return Err(Error::Invalid(
            "the design has no solid element: every element scale is below 1e-3".into(),
        ));
    }
    Ok(())
}

/// The result of [`pcg`].
pub(crate) struct Pcg {
    /// The solution.
    pub x: Vec<f64>,
    /// Iterations taken.
    pub iterations: usize,
}

/// Preconditioned conjugate gradients on the free dofs (fixed dofs stay 0). Shared by the
/// forward solve and [`crate::fea::adjoint`].
pub(crate) fn pcg(
    op: &FineOperator,
    h: &mut Hierarchy,
    f: &[f64],
    x0: Option<&[f64]>,
    opts: &SolverOptions,
) -> Result<Pcg> {
    pcg_owned(op, h, f.to_vec(), x0, opts, None)
}

/// A symmetric positive definite system with a preconditioner, as [`pcg_system`] needs it.
pub(crate) trait Preconditioned {
    /// `y = A x` (identity rows at the fixed dofs).
    fn apply(&self, x: &[f64], y: &mut [f64]);
    /// The fixed dofs (held at zero).
    fn fixed(&self) -> &[usize];
    /// `z = M⁻¹ r`; `scratch` holds one value per dof (overwritten).
    fn precondition(&mut self, r: &[f64], z: &mut [f64], scratch: &mut [f64]);
    /// A dot product from this process's part of it: the part itself for one process, the
    /// sum over the ranks for a distributed system.
    fn sum(&self, local: f64) -> f64 {
        local
    }
}

/// The dense path's system: the matrix-free fine operator and its multigrid hierarchy.
struct Dense<'a, 'b> {
    op: &'a FineOperator<'b>,
    h: &'a mut Hierarchy,
}

impl Preconditioned for Dense<'_, '_> {
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.op.apply(x, y);
    }
    fn fixed(&self) -> &[usize] {
        self.op.fixed
    }
    fn precondition(&mut self, r: &[f64], z: &mut [f64], scratch: &mut [f64]) {
        self.h.precondition_with(self.op, r, z, scratch);
    }
}

/// [`pcg`] taking the right-hand side by value: its storage becomes the residual (one vector
/// fewer held during the iterations). The fine V-cycle's scratch is the `K p` vector, free
/// between its uses.
pub(crate) fn pcg_owned(
    op: &FineOperator,
    h: &mut Hierarchy,
    f: Vec<f64>,
    x0: Option<&[f64]>,
    opts: &SolverOptions,
    deflation: Option<&mut Deflation>,
) -> Result<Pcg> {
    let inner = &mut Dense { op, h };
    match deflation {
        Some(deflation) => pcg_system(&mut Deflated { inner, deflation }, f, x0, opts),
        None => pcg_system(inner, f, x0, opts),
    }
}

/// Preconditioned conjugate gradients for any [`Preconditioned`] system, the right-hand side
/// taken by value (it becomes the residual).
pub(crate) fn pcg_system<S: Preconditioned>(
    sys: &mut S,
    f: Vec<f64>,
    x0: Option<&[f64]>,
    opts: &SolverOptions,
) -> Result<Pcg> {
    let n = f.len();
    let fnorm = sys.sum(dot(&f, &f)).sqrt();
    let done = |x, iterations| Pcg { x, iterations };
    if fnorm == 0.0 {
        return Ok(done(vec![0.0; n], 0));
    }
    let mut x = match x0 {
        Some(w) if w.iter().all(|v| v.is_finite()) => w.to_vec(),
        _ => vec![0.0; n],
    };
    for &d in sys.fixed() {
        x[d] = 0.0;
    }
    let mut q = vec![0.0; n];
    sys.apply(&x, &mut q);
    let mut r = f;
    r.par_iter_mut().zip(&q).for_each(|(a, b)| *a -= b);
    let tol = opts.tolerance * fnorm;
    if sys.sum(dot(&r, &r)).sqrt() <= tol {
        return Ok(done(x, 0));
    }
    let mut z = vec![0.0; n];
    sys.precondition(&r, &mut z, &mut q);
    let mut p = z.clone();
    let mut rz = sys.sum(dot(&r, &z));
    let (mut t_apply, mut t_prec) = (0.0, 0.0);
    for it in 1..=opts.max_iterations {
        let t = Instant::now();
        sys.apply(&p, &mut q);
        t_apply += t.elapsed().as_secs_f64();
        let pq = sys.sum(dot(&p, &q));
        if !(pq > 0.0 && pq.is_finite() && rz.is_finite()) {
            return Err(Error::Numerical(format!(
                "conjugate gradients broke down at iteration {it} (pᵀKp = {pq}): the stiffness is \
                 singular or indefinite; check for a mechanism or non-finite parameters"
            )));
        }
        let alpha = rz / pq;
        let rn = sys.sum(cg_step(alpha, &p, &q, &mut x, &mut r)).sqrt();
        if rn <= tol {
            log::debug!(
                "pcg: {it} iterations, fine applies {t_apply:.4} s, V-cycles {t_prec:.4} s"
            );
            return Ok(done(x, it));
        }
        let t = Instant::now();
        sys.precondition(&r, &mut z, &mut q);
        t_prec += t.elapsed().as_secs_f64();
        let rz_new = sys.sum(dot(&r, &z));
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut()
            .zip(&z)
            .for_each(|(pi, zi)| *pi = zi + beta * *pi);
    }
    Err(Error::Numerical(format!(
        "conjugate gradients did not reach the tolerance {:e} in {} iterations (the relative \
         residual); raise [solver] max_iterations or check the design for near-mechanisms",
        crate::report::tidy(opts.tolerance),
        opts.max_iterations
    )))
}

/// `x += α p`, `r −= α q` in one pass; returns `rᵀ r`.
fn cg_step(alpha: f64, p: &[f64], q: &[f64], x: &mut [f64], r: &mut [f64]) -> f64 {
    const CHUNK: usize = 8192;
    x.par_chunks_mut(CHUNK)
        .zip(r.par_chunks_mut(CHUNK))
        .zip(p.par_chunks(CHUNK).zip(q.par_chunks(CHUNK)))
        .map(|((xc, rc), (pc, qc))| {
            for (xi, pi) in xc.iter_mut().zip(pc) {
                *xi += alpha * pi;
            }
            for (ri, qi) in rc.iter_mut().zip(qc) {
                *ri -= alpha * qi;
            }
            crate::fea::operator::dot_serial(rc, rc)
        })
        .sum()
}
