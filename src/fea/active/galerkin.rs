//! Galerkin coarse operators `Pᵀ A P` of a sparse hierarchy, element by element.
//!
//! With trilinear interpolation on nested grids, every fine node of a child element lies in
//! the closure of its parent and interpolates from the parent's corners only, so `P` restricted
//! to a child is a fixed local matrix `W_p ⊗ I` that depends only on the child's offset `p` in
//! its parent. The coarse operator is therefore assembled from coarse *element* matrices
//! `K_E = Σ_children (W_p ⊗ I)ᵀ K̃_c (W_p ⊗ I)`, where `K̃_c` is the child's matrix with the
//! rows and columns of fixed fine dofs removed (the dense path's masked `P`). On the first
//! coarse level `K̃_c = s_c K_e` for a child without fixed dofs, so `K_E = Σ s_c M_p` with the
//! eight products `M_p` computed once; children at a support take the explicit product. Deeper
//! levels take the products of the level below (computed in double precision, stored as
//! [`Entry`]: f32 by default, f64 for reference). Sources: the dense path (`multigrid::galerkin`), which computes the same operator
//! in stencil storage; Trottenberg, Oosterlee & Schüller, *Multigrid* (2001), §5.2.

use rayon::prelude::*;

use crate::fea::active::level::{NONE, corner};

/// Per child offset `p` and fine local node `l`, the coarse local corners `m` with nonzero
/// interpolation weight `W_p[l][m]`, and the weight.
pub struct Interpolation {
    dim: usize,
    nz: Vec<Vec<Vec<(usize, f64)>>>,
}

impl Interpolation {
    /// The weights for `dim` (2 or 3).
    pub fn new(dim: usize) -> Self {
        let nn = 1usize << dim;
        let omega = |diff: isize| match diff.abs() {
            0 => 1.0,
            1 => 0.5,
            _ => 0.0,
        };
        let nz = (0..nn)
            .map(|p| {
                let pb = corner(p);
                (0..nn)
                    .map(|l| {
                        let lb = corner(l);
                        (0..nn)
                            .filter_map(|m| {
                                let mb = corner(m);
                                let w: f64 = (0..dim)
                                    .map(|a| omega((pb[a] + lb[a]) as isize - 2 * mb[a] as isize))
                                    .product();
                                (w != 0.0).then_some((m, w))
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect();
        Self { dim, nz }
    }

    /// `out += (W_p ⊗ I)ᵀ k (W_p ⊗ I)` for a child at offset `p` with row-major matrix `k`
    /// (`nd × nd`); `t` is scratch of `nd × nd`.
    pub fn add_product(&self, p: usize, k: &[f64], t: &mut [f64], out: &mut [f64]) {
        let d = self.dim;
        let nd = d << d;
        let nz = &self.nz[p];
        // t = k (W ⊗ I)
        t.fill(0.0);
        for i in 0..nd {
            let krow = &k[i * nd..(i + 1) * nd];
            let trow = &mut t[i * nd..(i + 1) * nd];
            for (l, list) in nz.iter().enumerate() {
                for &(m, w) in list {
                    for b in 0..d {
                        trow[d * m + b] += w * krow[d * l + b];
                    }
                }
            }
        }
        // out += (W ⊗ I)ᵀ t
        for (l, list) in nz.iter().enumerate() {
            for &(m, w) in list {
                for a in 0..d {
                    let src = &t[(d * l + a) * nd..(d * l + a + 1) * nd];
                    let dst = &mut out[(d * m + a) * nd..(d * m + a + 1) * nd];
                    for (o, s) in dst.iter_mut().zip(src) {
                        *o += w * s;
                    }
                }
            }
        }
    }
}

/// The first coarse level's element matrices from the fine elements' scales.
pub struct FirstLevel {
    /// `M_p` per child offset, row-major `nd × nd`.
    products: Vec<Vec<f64>>,
}

impl FirstLevel {
    /// The products of the shared element matrix `ke`.
    pub fn new(interp: &Interpolation, ke: &[f64]) -> Self {
        let d = interp.dim;
        let nd = d << d;
        let mut t = vec![0.0; nd * nd];
        let products = (0..1usize << d)
            .map(|p| {
                let mut m = vec![0.0; nd * nd];
                interp.add_product(p, ke, &mut t, &mut m);
                m
            })
            .collect();
        Self { products }
    }

    /// Element matrices (stored as `T`, consecutive) of the coarse elements whose children
    /// are `children`, for fine scales `scale` and per-fine-element fixed-dof bit patterns.
    pub fn matrices<T: Entry>(
        &self,
        interp: &Interpolation,
        ke: &[f64],
        children: &[[u32; 8]],
        scale: &[f64],
        patterns: &[u32],
    ) -> Vec<T> {
        let nd = interp.dim << interp.dim;
        per_coarse_element(interp.dim, children, |p, c, t, masked, acc| {
            let s = scale[c];
            if patterns[c] == 0 {
                for (a, m) in acc.iter_mut().zip(&self.products[p]) {
                    *a += s * m;
                }
            } else {
                let pat = patterns[c];
                for i in 0..nd {
                    for j in 0..nd {
                        let fixed = (pat >> i | pat >> j) & 1 == 1;
                        masked[i * nd + j] = if fixed { 0.0 } else { s * ke[i * nd + j] };
                    }
                }
                interp.add_product(p, masked, t, acc);
            }
        })
    }
}

/// Per coarse element (its children listed in `children`), the sum (stored as `T`) over its
/// present children of `add(p, child, t, k, acc)`, which adds child `child` at offset `p` to
/// the f64 accumulator `acc` (`t` and `k` are `nd × nd` scratch).
fn per_coarse_element<T: Entry>(
    dim: usize,
    children: &[[u32; 8]],
    add: impl Fn(usize, usize, &mut [f64], &mut [f64], &mut [f64]) + Sync,
) -> Vec<T> {
    let nd = dim << dim;
    let nc = 1usize << dim;
    let mut out = vec![T::from_f64(0.0); children.len() * nd * nd];
    out.par_chunks_mut(nd * nd).zip(children).for_each_init(
        || (vec![0.0; nd * nd], vec![0.0; nd * nd], vec![0.0; nd * nd]),
        |(acc, t, k), (o, ch)| {
            acc.fill(0.0);
            for (p, &c) in ch[..nc].iter().enumerate() {
                if c != NONE {
                    add(p, c as usize, t, k, acc);
                }
            }
            for (o, a) in o.iter_mut().zip(acc.iter()) {
                *o = T::from_f64(*a);
            }
        },
    );
    out
}

/// Element matrices of the coarse elements whose children (on a coarse level themselves) are
/// `children` with matrices `fine` (stored as `S`, consecutive), stored as `T`.
pub fn matrices_from_level<S: Entry, T: Entry>(
    interp: &Interpolation,
    children: &[[u32; 8]],
    fine: &[S],
) -> Vec<T> {
    let nd = interp.dim << interp.dim;
    per_coarse_element(interp.dim, children, |p, c, t, k, acc| {
        for (kv, f) in k.iter_mut().zip(&fine[c * nd * nd..(c + 1) * nd * nd]) {
            *kv = f.to_f64();
        }
        interp.add_product(p, k, t, acc);
    })
}

/// A stored matrix entry: the coarse matrices are computed in f64 and stored as `Self`.
pub trait Entry: Copy + Send + Sync {
    /// The stored value of `v` (rounded to nearest).
    fn from_f64(v: f64) -> Self;
    /// The value, exactly.
    fn to_f64(self) -> f64;
}

impl Entry for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Entry for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each fine node's weights sum to 1 (P reproduces constants), in 2D and 3D.
    #[test]
    fn interpolation_weights_reproduce_constants() {
        for dim in [2, 3] {
            let it = Interpolation::new(dim);
            for p in 0..1 << dim {
                for l in 0..1 << dim {
                    let s: f64 = it.nz[p][l].iter().map(|(_, w)| w).sum();
                    assert!((s - 1.0).abs() < 1e-15);
                }
            }
        }
    }
}
