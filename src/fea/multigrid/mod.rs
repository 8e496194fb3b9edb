//! Geometric multigrid for voxel elasticity: Galerkin coarse levels `Pᵀ A P` in structured stencil
//! storage, Chebyshev–Jacobi (or damped Jacobi) smoothing, a symmetric V- or W-cycle
//! ([`cycle`]) and a sparse Cholesky ([`DirectSolver`]) at the bottom.
//!
//! Levels halve the lattice (`ceil(n / 2)` elements per axis) until one has at most
//! [`MultigridOptions::max_coarse_dofs`] dofs. The fine level is matrix-free ([`FineOperator`]);
//! coarse ones are [`Stencil`]s built by `galerkin` from the transfers in `transfer` (in 3D,
//! the levels between the fine and the coarsest are kept as single-precision symmetric
//! [`HalfStencil`]s, a quarter of the memory, unless a coarser level is computed from them). Fixed
//! fine dofs are masked out of `P`, so the coarse operators see supports and voids exactly; a
//! coarse dof whose interpolation touches only fixed dofs is *dead* (identity, no coupling).

pub mod chebyshev;
pub mod cycle;
mod galerkin;
mod stencil;
mod transfer;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fea::lattice::Lattice;
use crate::fea::operator::FineOperator;
use galerkin::{
    ElementProducts, MAX_DESCENDANTS, fixed_patterns, galerkin_from_elements,
    galerkin_from_elements_half, galerkin_from_stencil,
};

pub use crate::fea::active::material::CoarseSpace;
pub use crate::fea::direct::{DirectSolver, Symbolic, SymbolicCache};
pub use cycle::Cycle;
use cycle::{Levels, Residual, solve_coarse};
pub use stencil::{
    HalfStencil, Stencil, assemble_elements, assemble_elements_half, fine_stencil,
    neighbour_offsets, stencil_len,
};
pub use transfer::{prolong_add, restrict, restrict_residual};

/// The smoother of every level but the coarsest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Smoother {
    /// Chebyshev–Jacobi of degree `sweeps` over the level's estimated spectrum of `D⁻¹A`
    /// ([`chebyshev`]): converges on any geometry.
    Chebyshev,
    /// Damped Jacobi, `sweeps` times with factor `omega`: diverges on modes with
    /// `omega · λ(D⁻¹A) > 2`, which real parts have.
    Jacobi,
}

/// Storage precision of the sparse grid's coarse element matrices (computed in f64 either
/// way; CG and the fine level are always f64).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f32: half the memory traffic of the coarse levels (the default; README, "Precision").
    Single,
    /// f64: the reference.
    Double,
}

/// Multigrid settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultigridOptions {
    /// The smoother.
    pub smoother: Smoother,
    /// Damping factor of the Jacobi smoother (unused by Chebyshev).
    pub omega: f64,
    /// Smoothing sweeps (Jacobi) or the polynomial degree (Chebyshev) before and after the
    /// coarse correction (the same, for symmetry).
    pub sweeps: usize,
    /// Stop coarsening once a level has at most this many dofs.
    pub max_coarse_dofs: usize,
    /// Storage of the sparse layout's coarse element matrices.
    pub coarse_precision: Precision,
    /// Add the rigid motions of the design's pieces that no support holds as a coarse space
    /// ([`crate::fea::deflation`]; off by default: the distributed solver has no deflation
    /// yet, and one process must give what N give).
    pub deflate: bool,
    /// The cycle shape ([`cycle`]): how each coarse level is solved.
    pub cycle: Cycle,
    /// The sparse layout's coarse space ([`crate::fea::active::material`]); the dense layout
    /// always uses the geometric one.
    pub coarse_space: CoarseSpace,
}

impl Default for MultigridOptions {
    fn default() -> Self {
        Self {
            smoother: Smoother::Chebyshev,
            omega: 0.6,
            sweeps: 2,
            max_coarse_dofs: 3000,
            coarse_precision: Precision::Single,
            deflate: false,
            cycle: Cycle::V,
            coarse_space: CoarseSpace::Geometric,
        }
    }
}

/// The lattices of the hierarchy, finest first.
pub fn level_lattices(fine: Lattice, max_coarse_dofs: usize) -> Vec<Lattice> {
    let mut v = vec![fine];
    loop {
        let last = *v.last().unwrap_or(&fine);
        let c = last.coarsened();
        if last.num_dofs() <= max_coarse_dofs || c == last {
            break;
        }
        v.push(c);
    }
    v
}

/// The operator of a level.
enum LevelOp {
    /// The fine level: matrix-free ([`FineOperator`]).
    Fine,
    /// An assembled stencil (the coarsest level, and levels a coarser one is computed from).
    Full(Stencil),
    /// A compact single-precision stencil (the other 3D levels, assembled from fine elements).
    Half(HalfStencil),
}

impl LevelOp {
    fn full(&self) -> Option<&Stencil> {
        match self {
            LevelOp::Full(s) => Some(s),
            _ => None,
        }
    }
}

struct Level {
    lat: Lattice,
    op: LevelOp,
    /// `omega / diag` (Jacobi) or `1 / diag` (Chebyshev), single precision, zero at fixed or
    /// dead dofs.
    inv_diag: Vec<f32>,
    /// The Chebyshev interval (Chebyshev only).
    bounds: chebyshev::Bounds,
    /// Fixed (fine) or dead (coarse) dofs.
    mask: Vec<bool>,
}

/// Work vectors of one level: right-hand side, iterate, scratch (the fine level uses only the
/// scratch: its right-hand side and iterate are the caller's).
/// Shared by the dense and the sparse hierarchies and the material coarse space.
#[derive(Default)]
pub(crate) struct Work {
    /// The level's right-hand side.
    pub(crate) b: Vec<f64>,
    /// The level's iterate.
    pub(crate) x: Vec<f64>,
    /// Scratch (a residual or an operator product).
    pub(crate) t: Vec<f64>,
    /// The Chebyshev direction (allocated on first use).
    pub(crate) d: Vec<f64>,
}

impl Work {
    /// Zeroed vectors of `n` dofs; a `fine` level's are left empty (the solver lends its own).
    pub(crate) fn new(n: usize, fine: bool) -> Self {
        // The fine level's scratch is allocated on first use (the solver lends its own).
        let m = if fine { 0 } else { n };
        Self {
            b: vec![0.0; m],
            x: vec![0.0; m],
            t: vec![0.0; m],
            d: Vec::new(),
        }
    }
}

/// Elementwise loops over shorter vectors run serially: a parallel split costs more than it saves.
const PAR_MIN_LEN: usize = 16 * 1024;

/// `x = d ∘ b` (the first Jacobi sweep from zero).
fn jacobi_first(x: &mut [f64], b: &[f64], d: &[f32]) {
    let f = |((x, b), d): ((&mut f64, &f64), &f32)| *x = f64::from(*d) * b;
    if x.len() < PAR_MIN_LEN {
        x.iter_mut().zip(b).zip(d).for_each(f);
    } else {
        x.par_iter_mut().zip(b).zip(d).for_each(f);
    }
}

/// One Chebyshev step: `d = c_old d + c_res D⁻¹ (b − t)` (`t = A x`, or 0 when `None`),
/// then `x += d`.
fn chebyshev_step(
    x: &mut [f64],
    d: &mut [f64],
    b: &[f64],
    t: Option<&[f64]>,
    inv_diag: &[f32],
    c_old: f64,
    c_res: f64,
) {
    let step = |x: &mut [f64], d: &mut [f64], b: &[f64], t: Option<&[f64]>, g: &[f32]| {
        for i in 0..x.len() {
            let r = b[i] - t.map_or(0.0, |t| t[i]);
            d[i] = c_old * d[i] + c_res * f64::from(g[i]) * r;
            x[i] += d[i];
        }
    };
    if x.len() < PAR_MIN_LEN {
        step(x, d, b, t, inv_diag);
    } else {
        const CHUNK: usize = 8192;
        x.par_chunks_mut(CHUNK)
            .zip(d.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (xc, dc))| {
                let r = c * CHUNK..c * CHUNK + xc.len();
                step(
                    xc,
                    dc,
                    &b[r.clone()],
                    t.map(|t| &t[r.clone()]),
                    &inv_diag[r],
                );
            });
    }
}

/// `x += d ∘ (b − t)` with `t = A x` (a Jacobi sweep).
fn jacobi_update(x: &mut [f64], b: &[f64], t: &[f64], d: &[f32]) {
    let f = |(((x, b), t), d): (((&mut f64, &f64), &f64), &f32)| *x += f64::from(*d) * (b - t);
    if x.len() < PAR_MIN_LEN {
        x.iter_mut().zip(b).zip(t).zip(d).for_each(f);
    } else {
        x.par_iter_mut().zip(b).zip(t).zip(d).for_each(f);
    }
}

fn apply_level(op: &FineOperator, lv: &Level, x: &[f64], y: &mut [f64]) {
    match &lv.op {
        LevelOp::Fine => op.apply(x, y),
        LevelOp::Full(s) => s.apply(x, y),
        LevelOp::Half(s) => s.apply(x, y),
    }
}

/// `omega / diag` into `out`, zero at masked dofs or non-positive diagonals.
pub(crate) fn inverse_diagonal(omega: f64, diag: &[f64], mask: &[bool], out: &mut Vec<f32>) {
    out.clear();
    out.extend(diag.iter().zip(mask).map(|(&g, &m)| {
        if m || g <= 0.0 {
            0.0
        } else {
            (omega / g) as f32
        }
    }));
}

/// A multigrid V-cycle preconditioner. Built for one design (element scales) and one set of
/// fixed dofs; [`Hierarchy::refresh`] rebuilds its numbers for another design of the same model
/// in place, keeping everything that does not depend on the design (level lattices, the
/// element products of the Galerkin levels, the coarse matrix pattern and its symbolic
/// Cholesky analysis, work vectors).
pub struct Hierarchy {
    smoother: Smoother,
    cycle: Cycle,
    omega: f64,
    sweeps: usize,
    levels: Vec<Level>,
    work: Vec<Work>,
    /// Per level, the W step's work vectors.
    residual: Vec<Residual>,
    coarse: DirectSolver,
    /// Per fine element, its fixed local dofs as bits.
    patterns: Vec<u32>,
    /// Per level, the element products when it is assembled from the fine elements.
    products: Vec<Option<ElementProducts>>,
    /// Time spent in coarsest-level solves so far.
    pub coarse_seconds: f64,
}

impl Hierarchy {
    /// Build the hierarchy for `op`; `fixed_mask` flags the fine fixed dofs. `symbolic` caches the
    /// coarsest-level Cholesky analysis across designs (it depends only on the lattice).
    pub fn new(
        op: &FineOperator,
        fixed_mask: &[bool],
        opts: &MultigridOptions,
        symbolic: &SymbolicCache,
    ) -> Result<Self> {
        let t0 = std::time::Instant::now();
        let lats = level_lattices(op.lat, opts.max_coarse_dofs);
        let patterns = fixed_patterns(&op.lat, fixed_mask);
        let products: Vec<Option<ElementProducts>> = lats
            .iter()
            .enumerate()
            .map(|(li, &lat)| {
                let descendants = 1usize << (li * op.lat.dim);
                (li > 0 && descendants <= MAX_DESCENDANTS)
                    .then(|| ElementProducts::new(&op.lat, op.ke, &patterns, lat, li as u32))
            })
            .collect();
        log::debug!(
            "multigrid set-up: element products {:.4} s",
            t0.elapsed().as_secs_f64()
        );
        let levels: Vec<Level> = lats
            .iter()
            .enumerate()
            .map(|(li, &lat)| Level {
                lat,
                op: if li == 0 {
                    LevelOp::Fine
                } else if half_level(&lats, &products, li) {
                    LevelOp::Half(HalfStencil::zeros(lat))
                } else {
                    LevelOp::Full(Stencil::zeros(lat))
                },
                inv_diag: Vec::new(),
                bounds: chebyshev::Bounds::from_estimate(1.0),
                mask: if li == 0 {
                    fixed_mask.to_vec()
                } else {
                    vec![false; lat.num_dofs()]
                },
            })
            .collect();
        let mut levels = levels;
        let mut products = products;
        fill_levels(
            &mut levels,
            &products,
            &patterns,
            opts.smoother,
            opts.omega,
            op,
        )?;
        // The coarsest Galerkin operator can be singular (semidefinite) where an odd lattice was
        // coarsened past its last node beside a support: two coarse nodes then reach the same
        // free fine nodes only, so v = e_a − e_b has P v = 0 on the free dofs. A restricted
        // residual Pᵀ r is orthogonal to such v, so factoring A_c + ε diag(A_c) (ε = 1e-8) gives
        // the same prolongated correction up to O(ε): the preconditioner stays symmetric
        // positive definite. Should even that fail, the level is dropped and the level above
        // factored; the fine operator failing is a real mechanism.
        let (coarse, sym) = loop {
            let last = &levels[levels.len() - 1];
            let cached = symbolic.get(&last.lat);
            match &last.op {
                // A single level: factor the fine operator itself.
                LevelOp::Fine => {
                    break DirectSolver::new(&fine_stencil(op, fixed_mask), fixed_mask, cached)?;
                }
                LevelOp::Half(_) => {
                    return Err(Error::Numerical(
                        "multigrid coarsest level in compact storage (internal)".into(),
                    ));
                }
                LevelOp::Full(st) => {
                    let f = DirectSolver::new(st, &last.mask, cached).or_else(|_| {
                        log::debug!(
                            "multigrid: coarse level {:?} is semidefinite; shifted",
                            last.lat.elems
                        );
                        DirectSolver::new(&st.with_diagonal_shift(1e-8), &last.mask, cached)
                    });
                    match f {
                        Ok(f) => break f,
                        Err(e) => {
                            log::info!(
                                "multigrid: the coarse level {:?} is singular ({e}); using the level above as the coarsest",
                                last.lat.elems
                            );
                            levels.pop();
                            products.pop();
                            // The new coarsest level is factored: it needs the full stencil.
                            let li = levels.len() - 1;
                            if matches!(levels[li].op, LevelOp::Half(_)) {
                                levels[li].op = LevelOp::Full(Stencil::zeros(levels[li].lat));
                                fill_levels(
                                    &mut levels[..],
                                    &products,
                                    &patterns,
                                    opts.smoother,
                                    opts.omega,
                                    op,
                                )?;
                            }
                        }
                    }
                }
            }
        };
        let last = &levels[levels.len() - 1];
        symbolic.set(last.lat, sym);
        let work = levels
            .iter()
            .enumerate()
            .map(|(i, l)| Work::new(l.lat.num_dofs(), i == 0))
            .collect();
        log::debug!(
            "multigrid set-up: coarse factor {:.4} s",
            t0.elapsed().as_secs_f64()
        );
        let residual = levels.iter().map(|_| Residual::default()).collect();
        Ok(Self {
            smoother: opts.smoother,
            cycle: opts.cycle,
            residual,
            omega: opts.omega,
            sweeps: opts.sweeps.max(1),
            levels,
            work,
            coarse,
            patterns,
            products,
            coarse_seconds: 0.0,
        })
    }

    /// Rebuild the numbers for the design of `op` (a design of the model this hierarchy was
    /// built for: the same lattice, element matrix and fixed dofs), in place. The result
    /// preconditions exactly as a hierarchy built afresh by [`Hierarchy::new`] with the same
    /// levels (a semidefinite coarsest operator is shifted as there; an error when even that
    /// fails: build afresh then, which may drop the level).
    pub fn refresh(&mut self, op: &FineOperator) -> Result<()> {
        if op.lat != self.levels[0].lat {
            return Err(Error::Numerical(
                "multigrid hierarchy refreshed for another lattice (internal)".into(),
            ));
        }
        let t0 = std::time::Instant::now();
        fill_levels(
            &mut self.levels,
            &self.products,
            &self.patterns,
            self.smoother,
            self.omega,
            op,
        )?;
        let last = &self.levels[self.levels.len() - 1];
        match &last.op {
            LevelOp::Fine => self
                .coarse
                .refactor(&fine_stencil(op, &last.mask), &last.mask)?,
            LevelOp::Half(_) => {
                return Err(Error::Numerical(
                    "multigrid coarsest level in compact storage (internal)".into(),
                ));
            }
            LevelOp::Full(st) => {
                if self.coarse.refactor(st, &last.mask).is_err() {
                    self.coarse
                        .refactor(&st.with_diagonal_shift(1e-8), &last.mask)?;
                }
            }
        }
        log::debug!(
            "multigrid refresh: coarse factor {:.4} s",
            t0.elapsed().as_secs_f64()
        );
        Ok(())
    }

    /// Number of levels, fine included.
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// Dofs of the coarsest level.
    pub fn coarse_dofs(&self) -> usize {
        self.levels.last().map_or(0, |l| l.lat.num_dofs())
    }

    /// `z = M⁻¹ r`: one symmetric V-cycle, with `op` the fine operator (the design's; see
    /// [`Hierarchy::refresh`]).
    pub fn precondition(&mut self, op: &FineOperator, r: &[f64], z: &mut [f64]) {
        let mut t = std::mem::take(&mut self.work[0].t);
        t.resize(r.len(), 0.0);
        self.vcycle(op, 0, r, z, &mut t);
        self.work[0].t = t;
    }

    /// [`Hierarchy::precondition`] with `scratch` (one value per fine dof, overwritten) as the
    /// fine level's work vector, so that the hierarchy keeps none of its own.
    pub fn precondition_with(
        &mut self,
        op: &FineOperator,
        r: &[f64],
        z: &mut [f64],
        scratch: &mut [f64],
    ) {
        self.vcycle(op, 0, r, z, scratch);
    }

    /// One V-cycle for `A_l x = b` on level `l`, from `x = 0`; `t` is scratch.
    fn vcycle(&mut self, op: &FineOperator, l: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        let last = self.levels.len() - 1;
        if l == last {
            let t0 = std::time::Instant::now();
            solve_coarsest(Some(&mut self.coarse), &self.levels[l].mask, b, x);
            self.coarse_seconds += t0.elapsed().as_secs_f64();
            return;
        }
        let mut d = std::mem::take(&mut self.work[l].d);
        self.smooth_level(op, l, b, x, t, &mut d, true);
        // Coarse correction: b_c = Pᵀ (b − A x), solved recursively, then x += P x_c.
        let mut wc = std::mem::take(&mut self.work[l + 1]);
        {
            let (lf, lc) = (&self.levels[l], &self.levels[l + 1]);
            apply_level(op, lf, x, t);
            restrict_residual(&lf.lat, &lc.lat, b, t, &mut wc.b, &lc.mask);
        }
        let shape = self.cycle;
        solve_coarse(
            &mut DenseLevels { h: self, op },
            shape,
            l + 1,
            &wc.b,
            &mut wc.x,
            &mut wc.t,
        );
        {
            let (lf, lc) = (&self.levels[l], &self.levels[l + 1]);
            prolong_add(&lf.lat, &lc.lat, &wc.x, x, &lf.mask);
        }
        self.work[l + 1] = wc;
        self.smooth_level(op, l, b, x, t, &mut d, false);
        self.work[l].d = d;
    }

    /// Smoothing on level `l`: from `x = 0` before the coarse correction (`from_zero`), or
    /// from the corrected `x` after it (the same polynomial, so the V-cycle stays symmetric);
    /// `t`, `d` scratch.
    #[allow(clippy::too_many_arguments)]
    fn smooth_level(
        &self,
        op: &FineOperator,
        l: usize,
        b: &[f64],
        x: &mut [f64],
        t: &mut [f64],
        d: &mut Vec<f64>,
        from_zero: bool,
    ) {
        let lv = &self.levels[l];
        let level = SmoothLevel {
            smoother: self.smoother,
            sweeps: self.sweeps,
            bounds: lv.bounds,
            inv_diag: &lv.inv_diag,
        };
        level.smooth(|x, y| apply_level(op, lv, x, y), b, x, t, d, from_zero);
    }
}

/// The dense hierarchy with its fine operator, as [`cycle::solve_coarse`] sees it.
struct DenseLevels<'a, 'b> {
    h: &'a mut Hierarchy,
    op: &'a FineOperator<'b>,
}

impl Levels for DenseLevels<'_, '_> {
    fn num_levels(&self) -> usize {
        self.h.levels.len()
    }
    fn apply(&self, m: usize, x: &[f64], y: &mut [f64]) {
        apply_level(self.op, &self.h.levels[m], x, y);
    }
    fn cycle(&mut self, m: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        self.h.vcycle(self.op, m, b, x, t);
    }
    fn residual(&mut self, m: usize) -> &mut Residual {
        &mut self.h.residual[m]
    }
}

/// One level's smoother as both hierarchies (dense and [`crate::fea::active`]) run it.
pub(crate) struct SmoothLevel<'a> {
    /// Chebyshev or Jacobi.
    pub smoother: Smoother,
    /// Jacobi sweeps or the Chebyshev degree.
    pub sweeps: usize,
    /// The Chebyshev interval (unused by Jacobi).
    pub bounds: chebyshev::Bounds,
    /// `ω / diag` (Jacobi) or `1 / diag` (Chebyshev), zero at masked dofs.
    pub inv_diag: &'a [f32],
}

impl SmoothLevel<'_> {
    /// Smooth `A x = b` (`apply` is `y = A x`): from `x = 0` when `from_zero`, else from `x`;
    /// `t` and `d` are scratch. Jacobi: `sweeps` damped sweeps. Chebyshev: `sweeps` steps of
    /// the recurrence ([`chebyshev`]).
    #[allow(clippy::too_many_arguments)]
    pub fn smooth(
        &self,
        apply: impl Fn(&[f64], &mut [f64]),
        b: &[f64],
        x: &mut [f64],
        t: &mut [f64],
        d: &mut Vec<f64>,
        from_zero: bool,
    ) {
        let inv = self.inv_diag;
        match self.smoother {
            Smoother::Jacobi => {
                let mut sweeps = self.sweeps;
                if from_zero {
                    jacobi_first(x, b, inv);
                    sweeps -= 1;
                }
                for _ in 0..sweeps {
                    apply(x, t);
                    jacobi_update(x, b, t, inv);
                }
            }
            Smoother::Chebyshev => {
                let mut rec = chebyshev::Recurrence::new(self.bounds);
                d.resize(x.len(), 0.0);
                if from_zero {
                    x.fill(0.0);
                    chebyshev_step(x, d, b, None, inv, 0.0, rec.first());
                } else {
                    apply(x, t);
                    chebyshev_step(x, d, b, Some(t), inv, 0.0, rec.first());
                }
                for _ in 1..self.sweeps {
                    apply(x, t);
                    let (c_old, c_res) = rec.step();
                    chebyshev_step(x, d, b, Some(t), inv, c_old, c_res);
                }
            }
        }
    }
}

/// Whether level `li` of the hierarchy over `lats` is kept as a [`HalfStencil`]: a 3D level
/// assembled from the fine elements that is neither the coarsest nor the source of the next
/// level's triple product.
fn half_level(lats: &[Lattice], products: &[Option<ElementProducts>], li: usize) -> bool {
    li > 0
        && lats[li].dim == 3
        && li + 1 < lats.len()
        && products[li].is_some()
        && products[li + 1].is_some()
}

/// The factor of the inverse diagonal: ω for Jacobi, 1 for Chebyshev (its weights come from
/// the recurrence).
fn diagonal_factor(smoother: Smoother, omega: f64) -> f64 {
    match smoother {
        Smoother::Jacobi => omega,
        Smoother::Chebyshev => 1.0,
    }
}

/// The Chebyshev interval of level `l` from its estimated spectrum (not for the coarsest
/// level, which is solved directly, nor for Jacobi).
fn estimate_bounds(levels: &mut [Level], l: usize, smoother: Smoother, op: &FineOperator) {
    if smoother != Smoother::Chebyshev || l + 1 == levels.len() {
        return;
    }
    let lv = &levels[l];
    let est =
        chebyshev::estimate_lambda_max(|x, y| apply_level(op, lv, x, y), &lv.inv_diag, &lv.mask);
    log::debug!("multigrid set-up: level {l} λ_max(D⁻¹A) ≈ {est:.4}");
    levels[l].bounds = chebyshev::Bounds::from_estimate(est);
}

/// Stencils, diagonals, masks and smoother intervals of every level for the design of `op`.
fn fill_levels(
    levels: &mut [Level],
    products: &[Option<ElementProducts>],
    patterns: &[u32],
    smoother: Smoother,
    omega: f64,
    op: &FineOperator,
) -> Result<()> {
    let t0 = std::time::Instant::now();
    let factor = diagonal_factor(smoother, omega);
    inverse_diagonal(
        factor,
        &op.diagonal(),
        &levels[0].mask,
        &mut levels[0].inv_diag,
    );
    estimate_bounds(levels, 0, smoother, op);
    for li in 1..levels.len() {
        let (done, rest) = levels.split_at_mut(li);
        let lv = &mut rest[0];
        let diag = match (&mut lv.op, &products[li]) {
            (LevelOp::Half(st), Some(prod)) => {
                galerkin_from_elements_half(op, patterns, prod, st);
                st.diagonal()
            }
            (LevelOp::Full(st), Some(prod)) => {
                galerkin_from_elements(op, patterns, prod, st);
                st.diagonal()
            }
            (LevelOp::Full(st), None) => {
                let prev = done[li - 1].op.full().ok_or_else(|| {
                    Error::Numerical("multigrid level without operator (internal)".into())
                })?;
                galerkin_from_stencil(prev, st);
                st.diagonal()
            }
            _ => {
                return Err(Error::Numerical(
                    "multigrid level without operator (internal)".into(),
                ));
            }
        };
        lv.mask.clear();
        lv.mask.extend(diag.iter().map(|&g| g == 0.0));
        inverse_diagonal(factor, &diag, &lv.mask, &mut lv.inv_diag);
        let elems = lv.lat.elems;
        estimate_bounds(levels, li, smoother, op);
        log::debug!(
            "multigrid set-up: level {li} {elems:?} {:.4} s",
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The coarsest level's answer to `A x = b`: `b` with its masked dofs zeroed, solved in place by
/// `coarse` (when the level has its factor), and masked again, so the answer is zero there.
pub(crate) fn solve_coarsest(
    coarse: Option<&mut DirectSolver>,
    mask: &[bool],
    b: &[f64],
    x: &mut [f64],
) {
    x.copy_from_slice(b);
    mask_zero(x, mask);
    if let Some(c) = coarse {
        c.solve_in_place(x);
    }
    mask_zero(x, mask);
}

/// Zero the entries of `x` where `mask` is set.
pub(crate) fn mask_zero(x: &mut [f64], mask: &[bool]) {
    for (v, &m) in x.iter_mut().zip(mask) {
        if m {
            *v = 0.0;
        }
    }
}
