//! Geometric multigrid on a sparse active grid: the brick set coarsened level by level,
//! element-wise Galerkin coarse operators, Chebyshev–Jacobi (or damped Jacobi) smoothing, a
//! symmetric V- or W-cycle ([`crate::fea::multigrid::cycle`], the same code as the dense
//! hierarchy's) and a sparse Cholesky at the bottom.
//!
//! The same cycle as the dense [`crate::fea::multigrid::Hierarchy`] (the same smoother, the
//! same masked `P`, the same Galerkin operators, so the same iteration counts up to rounding),
//! on storage that follows the active set: level `l + 1`'s elements are the parents of level
//! `l`'s, its nodes their corners. Coarsening stops at [`MultigridOptions::max_coarse_dofs`]
//! dofs, or when a level no longer shrinks. Everything that does not depend on the design
//! (levels, transfers, children, the fixed patterns, the coarsest pattern and its symbolic
//! analysis) is built once; [`ActiveHierarchy::set_design`] recomputes the numbers.

use faer::sparse::Triplet;

use crate::error::{Error, Result};
use crate::fea::active::galerkin::{Entry, FirstLevel, Interpolation, matrices_from_level};
use crate::fea::active::kernel::{self, Matrices};
use crate::fea::active::level::ActiveLevel;
use crate::fea::active::transfer::Transfer;
use crate::fea::direct::{DirectSolver, Symbolic};
use crate::fea::multigrid::chebyshev::{self, Bounds};
use crate::fea::multigrid::cycle::{Levels, Residual, solve_coarse};
use crate::fea::multigrid::{
    MultigridOptions, Precision, SmoothLevel, Smoother, Work, inverse_diagonal, solve_coarsest,
};

/// The box index (the lattice's dof numbering) of dof `i` of `level`: the seed of its
/// smoother's eigenvalue estimate.
pub(crate) fn box_dof(level: &ActiveLevel, i: usize) -> u64 {
    let d = level.lat.dim;
    (d * level.node_box(i / d) + i % d) as u64
}

/// The coarsest level's assembled lower triangle: unique (row, col) pairs and, per element
/// matrix entry, its pair (or `u32::MAX` above the diagonal).
struct CoarsePattern {
    pairs: Vec<(usize, usize)>,
    slot: Vec<u32>,
}

/// Every coarse level's element matrices into `mats` (entry `l` for level `l ≥ 1`): level 1
/// from the fine scales when `first` is given, otherwise (and for every further level) from the
/// level below, whose entry 0 then holds the given root matrices.
fn coarse_levels<T: Entry>(
    first: Option<&FirstLevel>,
    interp: &Interpolation,
    ke: &[f64],
    children: &[Vec<[u32; 8]>],
    scale: &[f64],
    patterns: &[u32],
    mats: &mut [Vec<T>],
) {
    for l in 1..mats.len() {
        mats[l] = match (first, l) {
            (Some(f), 1) => f.matrices(interp, ke, &children[0], scale, patterns),
            _ => matrices_from_level(interp, &children[l - 1], &mats[l - 1]),
        };
    }
}

/// The element matrices of the coarse levels, in their storage precision.
enum CoarseMats {
    Single(Vec<Vec<f32>>),
    Double(Vec<Vec<f64>>),
}

/// A multigrid V-cycle preconditioner on a sparse active grid.
pub struct ActiveHierarchy {
    opts: MultigridOptions,
    interp: Interpolation,
    /// The products of the fine element matrix; `None` when level 0's element matrices are
    /// given ([`ActiveHierarchy::with_root_matrices`]).
    first: Option<FirstLevel>,
    ke: Vec<f64>,
    levels: Vec<ActiveLevel>,
    /// `children[l]`: per element of level `l + 1`, its children on level `l`.
    children: Vec<Vec<[u32; 8]>>,
    /// `transfers[l]`: between levels `l` and `l + 1`.
    transfers: Vec<Transfer>,
    /// Per fine element, its fixed local dofs as bits.
    patterns: Vec<u32>,
    /// Per level, fixed (fine) or dead (coarse) dofs.
    masks: Vec<Vec<bool>>,
    /// Per level, the fixed or dead dof indices.
    masked: Vec<Vec<usize>>,
    /// Per level ≥ 1, its element matrices (level 0's entry is empty).
    mats: CoarseMats,
    /// The fine element scales of the current design.
    scale: Vec<f64>,
    inv_diag: Vec<Vec<f32>>,
    bounds: Vec<Bounds>,
    pattern: Option<CoarsePattern>,
    symbolic: Option<Symbolic>,
    coarse: Option<DirectSolver>,
    work: Vec<Work>,
    /// Per level, the W step's work vectors ([`crate::fea::multigrid::cycle`]).
    residual: Vec<Residual>,
}

impl ActiveHierarchy {
    /// The hierarchy above `fine` with shared element matrix `ke` and fixed fine dofs
    /// `fixed_mask` (one flag per dof of `fine`); no design yet.
    pub fn new(
        fine: ActiveLevel,
        ke: &[f64],
        fixed_mask: Vec<bool>,
        opts: &MultigridOptions,
    ) -> Result<Self> {
        Self::build(fine, Some(ke), fixed_mask, opts)
    }

    /// The hierarchy above `root` whose element matrices are given per element
    /// ([`ActiveHierarchy::set_root_matrices`]) instead of a shared matrix and a design: a
    /// distributed solve agglomerates its first coarse level onto rank 0 as such a hierarchy.
    /// Level 0's dead dofs (diagonal 0) are masked like a coarse level's; none is fixed.
    pub fn with_root_matrices(root: ActiveLevel, opts: &MultigridOptions) -> Result<Self> {
        let n = root.num_dofs();
        Self::build(root, None, vec![false; n], opts)
    }

    fn build(
        fine: ActiveLevel,
        ke: Option<&[f64]>,
        fixed_mask: Vec<bool>,
        opts: &MultigridOptions,
    ) -> Result<Self> {
        let d = fine.lat.dim;
        let nn = fine.lat.nodes_per_elem();
        let patterns: Vec<u32> = fine
            .conn
            .iter()
            .map(|c| {
                (0..d * nn)
                    .filter(|&l| fixed_mask[d * c[l / d] as usize + l % d])
                    .fold(0u32, |p, l| p | (1 << l))
            })
            .collect();
        let mut levels = vec![fine];
        let mut children = Vec::new();
        let mut transfers = Vec::new();
        loop {
            let last = &levels[levels.len() - 1];
            if last.num_dofs() <= opts.max_coarse_dofs || last.lat.coarsened() == last.lat {
                break;
            }
            let c = last.coarsened()?;
            if c.num_nodes() >= last.num_nodes() {
                break;
            }
            children.push(last.children_of(&c));
            transfers.push(Transfer::new(last, &c)?);
            levels.push(c);
        }
        let interp = Interpolation::new(d);
        let first = ke.map(|ke| FirstLevel::new(&interp, ke));
        let nl = levels.len();
        let mut masks = vec![fixed_mask];
        masks.extend(levels[1..].iter().map(|l| vec![false; l.num_dofs()]));
        Ok(Self {
            opts: *opts,
            interp,
            first,
            ke: ke.map(<[f64]>::to_vec).unwrap_or_default(),
            children,
            transfers,
            patterns,
            masked: vec![Vec::new(); nl],
            mats: match opts.coarse_precision {
                Precision::Single => CoarseMats::Single(vec![Vec::new(); nl]),
                Precision::Double => CoarseMats::Double(vec![Vec::new(); nl]),
            },
            scale: Vec::new(),
            inv_diag: vec![Vec::new(); nl],
            bounds: vec![Bounds::from_estimate(1.0); nl],
            pattern: None,
            symbolic: None,
            coarse: None,
            work: levels
                .iter()
                .map(|l| {
                    let n = l.num_dofs();
                    Work::new(n, false)
                })
                .collect(),
            residual: levels.iter().map(|_| Residual::default()).collect(),
            masks,
            levels,
        })
    }

    /// The fine level.
    pub fn fine(&self) -> &ActiveLevel {
        &self.levels[0]
    }

    /// Number of levels.
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// Dofs of each level, finest first.
    pub fn level_dofs(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.num_dofs()).collect()
    }

    /// The fixed fine dofs.
    pub fn fixed(&self) -> &[usize] {
        &self.masked[0]
    }

    /// Bytes held by the hierarchy's index, transfers, matrices and work vectors.
    pub fn bytes(&self) -> usize {
        let lv: usize = self.levels.iter().map(|l| l.bytes()).sum();
        let tr: usize = self.transfers.iter().map(|t| t.bytes()).sum();
        let ch: usize = self.children.iter().map(|c| c.len() * 32).sum();
        let mats: usize = match &self.mats {
            CoarseMats::Single(m) => m.iter().map(|m| m.len() * 4).sum(),
            CoarseMats::Double(m) => m.iter().map(|m| m.len() * 8).sum(),
        };
        let work: usize = self
            .work
            .iter()
            .map(|w| 8 * (w.b.len() + w.x.len() + w.t.len() + w.d.len()))
            .sum();
        let diag: usize = self.inv_diag.iter().map(|d| d.len() * 4).sum();
        lv + tr + ch + mats + work + diag + 12 * self.scale.len()
    }

    /// Build every level's numbers for fine element scales `scale` (the fine level's order).
    pub fn set_design(&mut self, scale: &[f64]) -> Result<()> {
        self.scale.clear();
        self.scale.extend_from_slice(scale);
        self.set_numbers()
    }

    /// Set the fine element scales `scale` only (level 0's operator and fixed dofs), leaving the
    /// coarse levels without numbers: for a solve preconditioned by another coarse space
    /// ([`crate::fea::active::material`]), which must not call [`ActiveHierarchy::precondition`].
    pub fn set_fine_scale(&mut self, scale: &[f64]) {
        self.scale.clear();
        self.scale.extend_from_slice(scale);
        self.masked[0] = (0..self.masks[0].len())
            .filter(|&i| self.masks[0][i])
            .collect();
    }

    /// The fine element scales of the current design.
    pub fn scale(&self) -> &[f64] {
        &self.scale
    }

    /// The shared fine element matrix (empty for a [`ActiveHierarchy::with_root_matrices`]
    /// hierarchy).
    pub fn ke(&self) -> &[f64] {
        &self.ke
    }

    /// Build every level's numbers for level 0's element matrices `mats` (single precision,
    /// `nd × nd` per element of level 0, consecutive) of a [`ActiveHierarchy::with_root_matrices`]
    /// hierarchy.
    pub fn set_root_matrices(&mut self, mats: Vec<f32>) -> Result<()> {
        let nd = self.levels[0].lat.dim * self.levels[0].lat.nodes_per_elem();
        if self.first.is_some() || mats.len() != nd * nd * self.levels[0].num_elems() {
            return Err(Error::Numerical(format!(
                "root matrices: {} values for {} elements of {nd} × {nd} (internal)",
                mats.len(),
                self.levels[0].num_elems()
            )));
        }
        match &mut self.mats {
            CoarseMats::Single(m) => m[0] = mats,
            CoarseMats::Double(m) => m[0] = mats.iter().map(|&v| f64::from(v)).collect(),
        }
        self.set_numbers()
    }

    /// The Galerkin matrices, diagonals, masks, smoother intervals and the coarsest
    /// factorisation for the current level-0 numbers.
    fn set_numbers(&mut self) -> Result<()> {
        let t0 = std::time::Instant::now();
        let nl = self.levels.len();
        match &mut self.mats {
            CoarseMats::Single(m) => coarse_levels(
                self.first.as_ref(),
                &self.interp,
                &self.ke,
                &self.children,
                &self.scale,
                &self.patterns,
                m,
            ),
            CoarseMats::Double(m) => coarse_levels(
                self.first.as_ref(),
                &self.interp,
                &self.ke,
                &self.children,
                &self.scale,
                &self.patterns,
                m,
            ),
        }
        let factor = match self.opts.smoother {
            Smoother::Jacobi => self.opts.omega,
            Smoother::Chebyshev => 1.0,
        };
        for l in 0..nl {
            let diag = kernel::diagonal(&self.levels[l], self.matrices(l));
            if l > 0 || self.first.is_none() {
                // Dead coarse dofs: no fine dof interpolates into them through a free dof.
                self.masks[l] = diag.iter().map(|&g| g == 0.0).collect();
            }
            self.masked[l] = (0..diag.len()).filter(|&i| self.masks[l][i]).collect();
            let mut inv = Vec::new();
            inverse_diagonal(factor, &diag, &self.masks[l], &mut inv);
            self.inv_diag[l] = inv;
            if self.opts.smoother == Smoother::Chebyshev && l + 1 < nl {
                let this = &*self;
                let lv = &this.levels[l];
                // Started from the values of the box dof indices (as the dense path), so a
                // distributed level's pieces start from the same vector.
                let est = chebyshev::estimate_lambda_max_with(
                    |x, y| this.apply_level(l, x, y),
                    &this.inv_diag[l],
                    &this.masks[l],
                    |i| box_dof(lv, i),
                    |v| v,
                );
                log::debug!("sparse multigrid: level {l} λ_max(D⁻¹A) ≈ {est:.4}");
                self.bounds[l] = Bounds::from_estimate(est);
            }
        }
        self.factor_coarsest()?;
        log::debug!(
            "sparse multigrid set-up: {nl} levels {:?} dofs, {:.4} s",
            self.level_dofs(),
            t0.elapsed().as_secs_f64()
        );
        Ok(())
    }

    fn matrices(&self, l: usize) -> Matrices<'_> {
        if l == 0 && self.first.is_some() {
            Matrices::Shared {
                ke: &self.ke,
                scale: &self.scale,
            }
        } else {
            match &self.mats {
                CoarseMats::Single(m) => Matrices::PerElement(&m[l]),
                CoarseMats::Double(m) => Matrices::PerElement64(&m[l]),
            }
        }
    }

    /// `y = A_l x` with identity rows at the level's masked dofs.
    pub fn apply_level(&self, l: usize, x: &[f64], y: &mut [f64]) {
        kernel::apply(&self.levels[l], self.matrices(l), x, y);
        for &i in &self.masked[l] {
            y[i] = x[i];
        }
    }

    /// Assemble and factor the coarsest level (the pattern and its analysis once).
    fn factor_coarsest(&mut self) -> Result<()> {
        let l = self.levels.len() - 1;
        let lv = &self.levels[l];
        let d = lv.lat.dim;
        let nd = d * lv.lat.nodes_per_elem();
        let n = lv.num_dofs();
        let dof = |e: usize, i: usize| d * lv.conn[e][i / d] as usize + i % d;
        if self.pattern.is_none() {
            let mut index = std::collections::HashMap::new();
            let mut pairs = Vec::new();
            let mut slot = vec![u32::MAX; lv.num_elems() * nd * nd];
            for i in 0..n {
                index.insert((i, i), pairs.len());
                pairs.push((i, i));
            }
            for e in 0..lv.num_elems() {
                for i in 0..nd {
                    for j in 0..nd {
                        let (r, c) = (dof(e, i), dof(e, j));
                        if r < c {
                            continue;
                        }
                        let k = *index.entry((r, c)).or_insert_with(|| {
                            pairs.push((r, c));
                            pairs.len() - 1
                        });
                        slot[(e * nd + i) * nd + j] = k as u32;
                    }
                }
            }
            self.pattern = Some(CoarsePattern { pairs, slot });
        }
        let Some(p) = &self.pattern else {
            return Err(Error::Numerical(
                "coarsest pattern missing (internal)".into(),
            ));
        };
        let mut values = vec![0.0; p.pairs.len()];
        let mats = self.matrices(l);
        for (k, &s) in p.slot.iter().enumerate() {
            if s == u32::MAX {
                continue;
            }
            let v = match mats {
                Matrices::Shared { ke, scale } => scale[k / (nd * nd)] * ke[k % (nd * nd)],
                Matrices::PerElement(m) => f64::from(m[k]),
                Matrices::PerElement64(m) => m[k],
            };
            values[s as usize] += v;
        }
        let mask = &self.masks[l];
        for (k, &(r, c)) in p.pairs.iter().enumerate() {
            if mask[r] || mask[c] {
                values[k] = if r == c { 1.0 } else { 0.0 };
            }
        }
        // The Galerkin operator of a part whose thin pieces coarsen to fewer live fine nodes
        // than coarse corners is only semidefinite (a coarse vector whose interpolation
        // vanishes on every free fine dof: the cow's edge-joined legs at 4 voxels). Those
        // vectors do not act on the fine level, so any positive value on them gives the same
        // correction: on a failed factorisation, the diagonal is raised by `ε · diag` with
        // growing `ε`. This changes the preconditioner only; CG solves the true system to its
        // tolerance either way.
        let diagonal: Vec<usize> = (0..p.pairs.len())
            .filter(|&k| p.pairs[k].0 == p.pairs[k].1)
            .collect();
        let mut shifted = values.clone();
        let mut last = None;
        for eps in [0.0, 1e-12, 1e-10, 1e-8, 1e-6] {
            for &k in &diagonal {
                shifted[k] = values[k] * (1.0 + eps);
            }
            let r = match &mut self.coarse {
                Some(solver) => solver.refactor_lower(&shifted),
                None => {
                    let t: Vec<Triplet<usize, usize, f64>> = p
                        .pairs
                        .iter()
                        .zip(&shifted)
                        .map(|(&(r, c), &v)| Triplet::new(r, c, v))
                        .collect();
                    DirectSolver::from_lower_triplets(n, &t, self.symbolic.as_ref()).map(
                        |(solver, sym)| {
                            self.symbolic = Some(sym);
                            self.coarse = Some(solver);
                        },
                    )
                }
            };
            match r {
                Ok(()) => {
                    if eps > 0.0 {
                        log::debug!(
                            "sparse multigrid: the coarsest operator is semidefinite; factored \
                             with its diagonal raised by {eps:e}"
                        );
                    }
                    return Ok(());
                }
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| Error::Numerical("coarsest factorisation (internal)".into())))
    }

    /// `z = M⁻¹ r`: one symmetric V-cycle; `scratch` holds one value per fine dof.
    pub fn precondition(&mut self, r: &[f64], z: &mut [f64], scratch: &mut [f64]) {
        self.vcycle(0, r, z, scratch);
    }

    fn vcycle(&mut self, l: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        let last = self.levels.len() - 1;
        if l == last {
            solve_coarsest(self.coarse.as_mut(), &self.masks[l], b, x);
            return;
        }
        let d = self.levels[l].lat.dim;
        let mut dir = std::mem::take(&mut self.work[l].d);
        self.smooth(l, b, x, t, &mut dir, true);
        let mut wc = std::mem::take(&mut self.work[l + 1]);
        self.apply_level(l, x, t);
        for (ti, bi) in t.iter_mut().zip(b) {
            *ti = bi - *ti;
        }
        self.transfers[l].restrict(d, t, &mut wc.b, &self.masks[l], &self.masks[l + 1]);
        let shape = self.opts.cycle;
        solve_coarse(self, shape, l + 1, &wc.b, &mut wc.x, &mut wc.t);
        self.transfers[l].prolong_add(d, &wc.x, x, &self.masks[l]);
        self.work[l + 1] = wc;
        self.smooth(l, b, x, t, &mut dir, false);
        self.work[l].d = dir;
    }

    /// Smoothing on level `l`, from `x = 0` (`from_zero`) or from the corrected `x`.
    fn smooth(
        &self,
        l: usize,
        b: &[f64],
        x: &mut [f64],
        t: &mut [f64],
        dir: &mut Vec<f64>,
        from_zero: bool,
    ) {
        let level = SmoothLevel {
            smoother: self.opts.smoother,
            sweeps: self.opts.sweeps,
            bounds: self.bounds[l],
            inv_diag: &self.inv_diag[l],
        };
        level.smooth(|x, y| self.apply_level(l, x, y), b, x, t, dir, from_zero);
    }
}

impl Levels for ActiveHierarchy {
    fn num_levels(&self) -> usize {
        self.levels.len()
    }
    fn apply(&self, m: usize, x: &[f64], y: &mut [f64]) {
        self.apply_level(m, x, y);
    }
    fn cycle(&mut self, m: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        self.vcycle(m, b, x, t);
    }
    fn residual(&mut self, m: usize) -> &mut Residual {
        &mut self.residual[m]
    }
}
