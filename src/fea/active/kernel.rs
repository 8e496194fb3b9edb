//! The matrix-free operator of a sparse level: `y = K x` gathered node by node.
//!
//! Each node sums, over the (at most `2^dim`) active elements that have it as a corner, the
//! element matrix rows of its own dofs times the element's gathered displacements. Every value
//! of `y` is written once by one task (no scatter conflicts, no zero fill), and the work per
//! node is bounded, so nodes split evenly between threads. The fine level shares one element
//! matrix scaled per element ([`Matrices::Shared`]); coarse levels hold one single-precision
//! Galerkin matrix per element ([`Matrices::PerElement`]). Boundary conditions are the caller's
//! (identity rows at fixed dofs).

use rayon::prelude::*;

use crate::fea::active::level::{ActiveLevel, NONE};

/// The element matrices of a level.
#[derive(Clone, Copy)]
pub enum Matrices<'a> {
    /// One matrix (row-major `nd × nd`, f64) scaled by a per-element factor.
    Shared {
        /// The element matrix.
        ke: &'a [f64],
        /// Per-element scale, in the level's element order.
        scale: &'a [f64],
    },
    /// One row-major `nd × nd` single-precision matrix per element, consecutive.
    PerElement(&'a [f32]),
}

/// Nodes per parallel task.
const NODES_PER_TASK: usize = 2048;

/// `y = K x` on `level` (no boundary conditions): with AVX2 + FMA where the CPU has them.
pub fn apply(level: &ActiveLevel, m: Matrices, x: &[f64], y: &mut [f64]) {
    apply_with(crate::fea::operator::has_avx2_fma(), level, m, x, y);
}

/// [`apply`] with the AVX2 + FMA build of the kernel when `fast` (which must come from
/// `has_avx2_fma`), the portable one otherwise (the reference in the tests).
pub fn apply_with(fast: bool, level: &ActiveLevel, m: Matrices, x: &[f64], y: &mut [f64]) {
    let d = level.lat.dim;
    y.par_chunks_mut(d * NODES_PER_TASK)
        .enumerate()
        .for_each(|(c, ys)| rows(fast, level, m, x, ys, Rows::From(c * NODES_PER_TASK)));
}

/// The rows of `K x` of the nodes `list` (no boundary conditions): `out[d k .. d k + d]` is
/// node `list[k]`'s (a distributed operator computes its interior and interface nodes apart).
pub fn apply_list(level: &ActiveLevel, m: Matrices, x: &[f64], list: &[u32], out: &mut [f64]) {
    let d = level.lat.dim;
    let fast = crate::fea::operator::has_avx2_fma();
    out.par_chunks_mut(d * NODES_PER_TASK)
        .zip(list.par_chunks(NODES_PER_TASK))
        .for_each(|(ys, ns)| rows(fast, level, m, x, ys, Rows::List(ns)));
}

/// Which nodes a task computes: consecutive ones from a first, or a list.
#[derive(Clone, Copy)]
enum Rows<'a> {
    From(usize),
    List(&'a [u32]),
}

/// One task's rows, with the AVX2 + FMA build when `fast`.
#[inline]
fn rows(fast: bool, level: &ActiveLevel, m: Matrices, x: &[f64], ys: &mut [f64], which: Rows) {
    #[cfg(target_arch = "x86_64")]
    if fast {
        // SAFETY: the CPU supports AVX2 and FMA (checked at run time by the caller).
        unsafe { nodes_avx2(level, m, x, ys, which) };
        return;
    }
    let _ = fast;
    nodes(level, m, x, ys, which);
}

/// [`nodes`] compiled for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn nodes_avx2(level: &ActiveLevel, m: Matrices, x: &[f64], ys: &mut [f64], which: Rows) {
    nodes(level, m, x, ys, which);
}

/// The rows of `y` of the nodes `which` (as many as `ys` holds).
#[inline(always)]
fn nodes(level: &ActiveLevel, m: Matrices, x: &[f64], ys: &mut [f64], which: Rows) {
    match (level.lat.dim == 2, which) {
        (true, Rows::From(f)) => nodes_dim::<2, 8>(level, m, x, ys, f..),
        (true, Rows::List(l)) => nodes_dim::<2, 8>(level, m, x, ys, l.iter().map(|&n| n as usize)),
        (false, Rows::From(f)) => nodes_dim::<3, 24>(level, m, x, ys, f..),
        (false, Rows::List(l)) => {
            nodes_dim::<3, 24>(level, m, x, ys, l.iter().map(|&n| n as usize))
        }
    }
}

/// Per node, per incident element: the element's displacements gathered (and scaled), then the
/// node's `D` rows of the element matrix times them, in 4-lane partial sums that vectorise
/// (one horizontal sum per node, not per element).
#[inline(always)]
fn nodes_dim<const D: usize, const ND: usize>(
    level: &ActiveLevel,
    m: Matrices,
    x: &[f64],
    ys: &mut [f64],
    ids: impl Iterator<Item = usize>,
) {
    let nn = ND / D;
    let mut xe = [0.0f64; ND];
    let mut row = [0.0f64; ND];
    for (yn, n) in ys.chunks_exact_mut(D).zip(ids) {
        let mut acc = [[0.0f64; 4]; D];
        for (l, &e) in level.incidence[n][..nn].iter().enumerate() {
            if e == NONE {
                continue;
            }
            let e = e as usize;
            let s = match m {
                Matrices::Shared { scale, .. } => scale[e],
                Matrices::PerElement(_) => 1.0,
            };
            for (mi, &node) in level.conn[e][..nn].iter().enumerate() {
                let base = D * node as usize;
                for a in 0..D {
                    xe[D * mi + a] = s * x[base + a];
                }
            }
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let k = D * l + r;
                let rk: &[f64] = match m {
                    Matrices::Shared { ke, .. } => &ke[k * ND..(k + 1) * ND],
                    Matrices::PerElement(mats) => {
                        let src = &mats[(e * ND + k) * ND..(e * ND + k + 1) * ND];
                        for (o, v) in row.iter_mut().zip(src) {
                            *o = f64::from(*v);
                        }
                        &row
                    }
                };
                for (kc, xc) in rk.chunks_exact(4).zip(xe.chunks_exact(4)) {
                    for q in 0..4 {
                        acc_r[q] += kc[q] * xc[q];
                    }
                }
            }
        }
        for (y, a) in yn.iter_mut().zip(&acc) {
            *y = (a[0] + a[1]) + (a[2] + a[3]);
        }
    }
}

/// The diagonal of `K` on `level` (no boundary conditions).
pub fn diagonal(level: &ActiveLevel, m: Matrices) -> Vec<f64> {
    let d = level.lat.dim;
    let nn = level.lat.nodes_per_elem();
    let nd = d * nn;
    let mut out = vec![0.0; level.num_dofs()];
    out.par_chunks_mut(d).enumerate().for_each(|(n, yn)| {
        for (l, &e) in level.incidence[n][..nn].iter().enumerate() {
            if e == NONE {
                continue;
            }
            let e = e as usize;
            for (r, y) in yn.iter_mut().enumerate() {
                let i = d * l + r;
                *y += match m {
                    Matrices::Shared { ke, scale } => scale[e] * ke[i * nd + i],
                    Matrices::PerElement(mats) => f64::from(mats[e * nd * nd + i * nd + i]),
                };
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fea::active::bricks::BrickSet;
    use crate::fea::lattice::Lattice;

    fn hash(i: usize) -> f64 {
        let mut z = (i as u64).wrapping_add(0x9e3779b97f4a7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }

    /// Both kernels (AVX2 where the CPU has it, and the portable one) equal the plain
    /// element-by-element scatter `y += K_e x_e`, with shared and per-element matrices, in 2D
    /// and 3D, on an irregular active set.
    #[test]
    fn node_gather_equals_the_element_scatter() {
        for dim in [2usize, 3] {
            let dims = [13, 9, if dim == 2 { 1 } else { 7 }];
            let lat = Lattice::new(dim, dims);
            let mask: Vec<bool> = (0..lat.num_elems()).map(|e| hash(e) > -0.2).collect();
            let level = ActiveLevel::new(lat, BrickSet::from_mask(dim, dims, &mask)).unwrap();
            let nd = dim << dim;
            let ke: Vec<f64> = (0..nd * nd).map(|i| hash(1000 + i)).collect();
            let scale: Vec<f64> = (0..level.num_elems()).map(|e| 1.0 + hash(e + 7)).collect();
            let mats: Vec<f32> = (0..level.num_elems() * nd * nd)
                .map(|i| hash(i + 99) as f32)
                .collect();
            let x: Vec<f64> = (0..level.num_dofs()).map(|i| hash(i + 5000)).collect();
            for m in [
                Matrices::Shared {
                    ke: &ke,
                    scale: &scale,
                },
                Matrices::PerElement(&mats),
            ] {
                let mut reference = vec![0.0; x.len()];
                for (e, conn) in level.conn.iter().enumerate() {
                    for i in 0..nd {
                        for j in 0..nd {
                            let k = match m {
                                Matrices::Shared { ke, scale } => scale[e] * ke[i * nd + j],
                                Matrices::PerElement(mt) => f64::from(mt[(e * nd + i) * nd + j]),
                            };
                            let (ri, cj) = (
                                dim * conn[i / dim] as usize + i % dim,
                                dim * conn[j / dim] as usize + j % dim,
                            );
                            reference[ri] += k * x[cj];
                        }
                    }
                }
                let top = reference.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                for fast in [false, crate::fea::operator::has_avx2_fma()] {
                    let mut y = vec![f64::NAN; x.len()];
                    apply_with(fast, &level, m, &x, &mut y);
                    let err = y
                        .iter()
                        .zip(&reference)
                        .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
                    assert!(err <= 1e-13 * top, "dim {dim} fast {fast}: {err}");
                }
                // Rows of a list of nodes (every third, backwards) are those rows of `apply`.
                let mut y = vec![0.0; x.len()];
                apply(&level, m, &x, &mut y);
                let list: Vec<u32> = (0..level.num_nodes() as u32).rev().step_by(3).collect();
                let mut out = vec![f64::NAN; dim * list.len()];
                apply_list(&level, m, &x, &list, &mut out);
                for (k, &n) in list.iter().enumerate() {
                    let n = n as usize;
                    assert_eq!(out[dim * k..dim * k + dim], y[dim * n..dim * n + dim]);
                }
            }
        }
    }
}
