//! Sparse Cholesky of an assembled stencil operator: faer's supernodal `LLᵀ` with an AMD
//! fill-reducing ordering, run sequentially, dead dofs replaced by identity rows. It solves the
//! coarsest multigrid level and small problems outright.
//!
//! The symbolic analysis (ordering and factor pattern) depends only on the lattice, so a
//! [`SymbolicCache`] keeps it across designs.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Par, Side};

use crate::error::{Error, Result};
use crate::fea::lattice::Lattice;
use crate::fea::multigrid::Stencil;

/// A symbolic sparse Cholesky analysis (fill-reducing ordering and factor pattern), shareable.
pub type Symbolic = Arc<SymbolicCholesky<usize>>;

/// The symbolic Cholesky analysis of the first lattice factored, kept across designs (the
/// pattern depends only on the lattice); another lattice is analysed afresh, uncached.
#[derive(Default)]
pub struct SymbolicCache(std::sync::OnceLock<(Lattice, Symbolic)>);

impl SymbolicCache {
    /// The cached analysis, if it was made for `lat`.
    pub fn get(&self, lat: &Lattice) -> Option<&Symbolic> {
        self.0.get().filter(|(l, _)| l == lat).map(|(_, s)| s)
    }

    /// Cache `sym` for `lat` unless something is cached already.
    pub fn set(&self, lat: Lattice, sym: Symbolic) {
        let _ = self.0.set((lat, sym));
    }
}

/// A sparse Cholesky factor of an assembled stencil operator, dead dofs as identity: faer's
/// supernodal `LLᵀ` (sequential), with its solve workspace kept for repeated solves. The
/// assembled matrix and the map from stencil entries to its values are kept too, so that
/// [`DirectSolver::refactor`] factors another operator on the same lattice without assembling
/// or sorting anything.
pub struct DirectSolver {
    symbolic: Symbolic,
    values: Vec<f64>,
    work: MemBuffer,
    /// The lower triangle in compressed columns (pattern fixed by the lattice).
    mat: SparseColMat<usize, f64>,
    /// Position in `mat`'s values of each entry of [`Stencil::lower_triplets`], in its order.
    map: Vec<usize>,
}

impl DirectSolver {
    /// Factor `a`, reusing `symbolic` when given (it must come from the same lattice); returns the
    /// solver and the symbolic analysis for reuse.
    pub fn new(
        a: &Stencil,
        dead: &[bool],
        symbolic: Option<&Symbolic>,
    ) -> Result<(Self, Symbolic)> {
        Self::from_lower_triplets(a.lat.num_dofs(), &a.lower_triplets(dead), symbolic)
    }

    /// Factor the `n × n` symmetric matrix whose lower triangle `t` lists (unique entries),
    /// reusing `symbolic` when given (it must come from the same pattern).
    pub fn from_lower_triplets(
        n: usize,
        t: &[Triplet<usize, usize, f64>],
        symbolic: Option<&Symbolic>,
    ) -> Result<(Self, Symbolic)> {
        let mat = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, t)
            .map_err(|e| Error::Invalid(format!("cannot assemble the coarse matrix: {e:?}")))?;
        let map = value_map(&mat, t)?;
        let symbolic = match symbolic {
            Some(s) => s.clone(),
            None => {
                let params = CholeskySymbolicParams {
                    supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                    ..Default::default()
                };
                let sym = factorize_symbolic_cholesky(
                    mat.symbolic(),
                    Side::Lower,
                    SymmetricOrdering::Amd,
                    params,
                )
                .map_err(|e| Error::Invalid(format!("sparse Cholesky analysis failed: {e:?}")))?;
                Arc::new(sym)
            }
        };
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let work = MemBuffer::try_new(req).map_err(oom)?;
        let mut solver = Self {
            values: vec![0.0; symbolic.len_val()],
            symbolic: symbolic.clone(),
            work,
            mat,
            map,
        };
        solver.factor()?;
        Ok((solver, symbolic))
    }

    /// Factor `a`, an operator on the lattice this solver was built for, in place (the same
    /// result as [`DirectSolver::new`], without assembling the sparse matrix afresh).
    pub fn refactor(&mut self, a: &Stencil, dead: &[bool]) -> Result<()> {
        let vals = self.mat.val_mut();
        let mut k = 0;
        let ok = a.for_each_lower(dead, |_, _, v| {
            if let Some(&p) = self.map.get(k) {
                vals[p] = v;
            }
            k += 1;
        });
        if !ok || k != self.map.len() {
            return Err(Error::Numerical(
                "the operator does not match the factorisation's lattice (internal)".into(),
            ));
        }
        self.factor()
    }

    /// Factor again with new `values` for the triplets [`DirectSolver::from_lower_triplets`]
    /// was built from, in their order (same pattern).
    pub fn refactor_lower(&mut self, values: &[f64]) -> Result<()> {
        if values.len() != self.map.len() {
            return Err(Error::Numerical(
                "the operator does not match the factorisation's pattern (internal)".into(),
            ));
        }
        let vals = self.mat.val_mut();
        for (v, &p) in values.iter().zip(&self.map) {
            vals[p] = *v;
        }
        self.factor()
    }

    /// The numeric factorisation of `mat` into `values`.
    fn factor(&mut self) -> Result<()> {
        self.symbolic
            .factorize_numeric_llt(
                &mut self.values,
                self.mat.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.work),
                Default::default(),
            )
            .map_err(|_| {
                Error::Invalid(
                    "the stiffness matrix is not positive definite: the supports do not hold the \
                     structure (a mechanism), or a parameter is not finite"
                        .into(),
                )
            })?;
        Ok(())
    }

    /// Solve in place.
    pub fn solve_in_place(&mut self, b: &mut [f64]) {
        let n = b.len();
        let rhs = faer::MatMut::from_column_major_slice_mut(b, n, 1);
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            faer::Conj::No,
            rhs,
            Par::Seq,
            MemStack::new(&mut self.work),
        );
    }
}

fn oom<E>(_: E) -> Error {
    Error::Invalid("out of memory in the sparse Cholesky factorisation".into())
}

/// For each triplet, the position of its entry among `mat`'s values (the triplets are unique).
fn value_map(
    mat: &SparseColMat<usize, f64>,
    t: &[Triplet<usize, usize, f64>],
) -> Result<Vec<usize>> {
    let sym = mat.symbolic();
    let rows = sym.row_idx();
    t.iter()
        .map(|e| {
            let r = sym.col_range(e.col);
            let a = r.start;
            rows[r]
                .binary_search(&e.row)
                .map(|i| a + i)
                .map_err(|_| Error::Numerical("sparse matrix pattern mismatch (internal)".into()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fea::multigrid::stencil_len;

    /// The cache only hands out an analysis made for the same lattice.
    #[test]
    fn symbolic_cache_checks_the_lattice() {
        let cache = SymbolicCache::default();
        let lat = Lattice::new(2, [2, 2, 1]);
        let st = Stencil::zeros(lat);
        let mut dead = vec![true; lat.num_dofs()];
        dead[0] = false;
        let mut st2 = st.clone();
        let center = stencil_len(2) / 2;
        st2.blocks[center * 4] = 1.0;
        let (_, sym) = DirectSolver::new(&st2, &dead, None).unwrap();
        cache.set(lat, sym);
        assert!(cache.get(&lat).is_some());
        assert!(cache.get(&Lattice::new(2, [3, 2, 1])).is_none());
    }
}
