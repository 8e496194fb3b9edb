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

/// `y = K x` on `level` (no boundary conditions).
pub fn apply(level: &ActiveLevel, m: Matrices, x: &[f64], y: &mut [f64]) {
    if level.lat.dim == 2 {
        apply_dim::<2, 8>(level, m, x, y);
    } else {
        apply_dim::<3, 24>(level, m, x, y);
    }
}

fn apply_dim<const D: usize, const ND: usize>(
    level: &ActiveLevel,
    m: Matrices,
    x: &[f64],
    y: &mut [f64],
) {
    let nn = ND / D;
    y.par_chunks_mut(D * NODES_PER_TASK)
        .enumerate()
        .for_each(|(c, ys)| {
            let mut xe = [0.0f64; ND];
            for (i, yn) in ys.chunks_exact_mut(D).enumerate() {
                let n = c * NODES_PER_TASK + i;
                let mut acc = [0.0f64; D];
                for (l, &e) in level.incidence[n][..nn].iter().enumerate() {
                    if e == NONE {
                        continue;
                    }
                    let e = e as usize;
                    for (mi, &node) in level.conn[e][..nn].iter().enumerate() {
                        let base = D * node as usize;
                        xe[D * mi..D * mi + D].copy_from_slice(&x[base..base + D]);
                    }
                    match m {
                        Matrices::Shared { ke, scale } => {
                            let s = scale[e];
                            for (r, a) in acc.iter_mut().enumerate() {
                                let row = &ke[(D * l + r) * ND..(D * l + r + 1) * ND];
                                let v: f64 = row.iter().zip(&xe).map(|(k, x)| k * x).sum();
                                *a += s * v;
                            }
                        }
                        Matrices::PerElement(mats) => {
                            let me = &mats[e * ND * ND..(e + 1) * ND * ND];
                            for (r, a) in acc.iter_mut().enumerate() {
                                let row = &me[(D * l + r) * ND..(D * l + r + 1) * ND];
                                let v: f64 =
                                    row.iter().zip(&xe).map(|(k, x)| f64::from(*k) * x).sum();
                                *a += v;
                            }
                        }
                    }
                }
                yn.copy_from_slice(&acc);
            }
        });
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
