//! Galerkin coarse operators `Pᵀ A P` in stencil storage.
//!
//! The first coarse levels are assembled from the fine elements directly: each coarse element is
//! a scaled sum of `R_cᵀ K_e R_c` over its `2^(level · dim)` fine descendants (the products
//! precomputed per descendant offset; descendants touching a fixed dof are masked first, so the
//! coarse operators see supports and voids exactly). Deeper levels, whose elements have too many
//! descendants, are the stencil triple product of the level above.

use rayon::prelude::*;

use super::stencil::{
    Stencil, assemble_elements, neighbour_offsets, shift, stencil_index, stencil_len,
};
use super::transfer::prolong_weights;
use crate::fea::lattice::{Lattice, corner_bit};
use crate::fea::operator::FineOperator;

/// The interpolation from a coarse element `2^level` times larger to its descendant at offset
/// `o` (in fine elements), as the scalar `nn × nn` matrix `T[l_fine][l_coarse]`: trilinear
/// interpolation of the descendant's corners, which is the product of the per-level prolongations.
fn descendant_interp(dim: usize, level: u32, o: [usize; 3]) -> Vec<f64> {
    let nn = 1usize << dim;
    let m = (1usize << level) as f64;
    let mut t = vec![0.0; nn * nn];
    for lf in 0..nn {
        for lc in 0..nn {
            let mut w = 1.0;
            for (a, &oa) in o.iter().enumerate().take(dim) {
                let p = (oa + corner_bit(lf, a)) as f64 / m;
                w *= if corner_bit(lc, a) == 1 { p } else { 1.0 - p };
            }
            t[lf * nn + lc] = w;
        }
    }
    t
}

/// Largest number of fine descendants per coarse element for which a level is assembled
/// directly from the fine elements (the precomputed `Rᵀ K R` take `count × ndof²` values).
pub(super) const MAX_DESCENDANTS: usize = 4096;

/// `Rᵀ K R` for `R = T ⊗ I_dim`, all row-major (R is sparse: at most 2^dim nonzeros per row).
fn rtkr(dim: usize, t: &[f64], k: &[f64]) -> Vec<f64> {
    let nn = 1usize << dim;
    let ne = dim * nn;
    // Sparse rows of R: fine local dof -> (coarse local dof, weight).
    let rows: Vec<Vec<(usize, f64)>> = (0..ne)
        .map(|l| {
            (0..nn)
                .filter_map(|lc| {
                    let w = t[(l / dim) * nn + lc];
                    (w != 0.0).then_some((dim * lc + l % dim, w))
                })
                .collect()
        })
        .collect();
    let mut kr = vec![0.0; ne * ne];
    for i in 0..ne {
        for (l, row) in rows.iter().enumerate() {
            let kil = k[i * ne + l];
            if kil != 0.0 {
                for &(j, w) in row {
                    kr[i * ne + j] += kil * w;
                }
            }
        }
    }
    let mut out = vec![0.0; ne * ne];
    for (l, row) in rows.iter().enumerate() {
        for &(i, w) in row {
            for j in 0..ne {
                out[i * ne + j] += w * kr[l * ne + j];
            }
        }
    }
    out
}

/// The Galerkin operator `Pᵀ K P` on the lattice `level` times coarser, assembled from the fine
/// elements directly: each coarse element sums `s_d R_dᵀ K R_d` over its fine descendants `d`
/// (precomputed per offset), except descendants with fixed dofs, whose rows and columns are
/// masked first. `elem_fixed` flags fine elements that touch a fixed dof.
pub(super) fn galerkin_from_elements(
    op: &FineOperator,
    fixed_mask: &[bool],
    elem_fixed: &[bool],
    coarse: Lattice,
    level: u32,
) -> Stencil {
    let fine = op.lat;
    let d = fine.dim;
    let nn = fine.nodes_per_elem();
    let ne = d * nn;
    let m = 1usize << level;
    let mz = if d == 3 { m } else { 1 };
    let offsets: Vec<[usize; 3]> = (0..m * m * mz)
        .map(|q| [q % m, (q / m) % m, q / (m * m)])
        .collect();
    let interps: Vec<Vec<f64>> = offsets
        .iter()
        .map(|&o| descendant_interp(d, level, o))
        .collect();
    let mats: Vec<Vec<f64>> = interps.par_iter().map(|t| rtkr(d, t, op.ke)).collect();
    let fast = crate::fea::operator::has_avx2_fma();
    assemble_elements(coarse, |[ci, cj, ck], out| {
        for (q, o) in offsets.iter().enumerate() {
            let (fi, fj, fk) = (m * ci + o[0], m * cj + o[1], m * ck + o[2]);
            if fi >= fine.elems[0] || fj >= fine.elems[1] || fk >= fine.elems[2] {
                continue;
            }
            let e = fine.elem(fi, fj, fk);
            let s = op.scale[e];
            if elem_fixed[e] {
                let en = fine.elem_nodes(fi, fj, fk);
                let mut local_fixed = [false; 24];
                for (l, f) in local_fixed.iter_mut().enumerate().take(ne) {
                    *f = fixed_mask[d * en[l / d] + l % d];
                }
                let mut km = op.ke.to_vec();
                for r in 0..ne {
                    for c in 0..ne {
                        if local_fixed[r] || local_fixed[c] {
                            km[r * ne + c] = 0.0;
                        }
                    }
                }
                let rk = rtkr(d, &interps[q], &km);
                crate::fea::operator::scaled_add(fast, out, s, &rk);
            } else {
                crate::fea::operator::scaled_add(fast, out, s, &mats[q]);
            }
        }
    })
}

/// `Pᵀ A P` of a stencil operator onto the next coarser lattice.
pub(super) fn galerkin_from_stencil(a: &Stencil, coarse: Lattice) -> Stencil {
    let fine = a.lat;
    let d = fine.dim;
    let ns = stencil_len(d);
    let bs = ns * d * d;
    let fnodes = fine.nodes_per_axis();
    let offs = neighbour_offsets(d);
    let mut st = Stencil::zeros(coarse);
    st.blocks
        .par_chunks_mut(bs)
        .enumerate()
        .for_each(|(ni, row)| {
            let c = coarse.node_coords(ni);
            let range = |a: usize| -> Vec<(usize, f64)> {
                if a == 2 && d == 2 {
                    return vec![(0, 1.0)];
                }
                let ci = 2 * c[a] as isize;
                [(ci - 1, 0.5), (ci, 1.0), (ci + 1, 0.5)]
                    .into_iter()
                    .filter(|&(i, _)| i >= 0 && (i as usize) < fnodes[a])
                    .map(|(i, w)| (i as usize, w))
                    .collect()
            };
            let (rx, ry, rz) = (range(0), range(1), range(2));
            for &(k, wz) in &rz {
                for &(j, wy) in &ry {
                    for &(i, wx) in &rx {
                        let wi = wx * wy * wz;
                        let fnode = fine.node(i, j, k);
                        for (oi, o) in offs.iter().enumerate() {
                            let Some(m) = shift([i, j, k], *o, fnodes, &fine) else {
                                continue;
                            };
                            let blk =
                                &a.blocks[(fnode * ns + oi) * d * d..(fnode * ns + oi + 1) * d * d];
                            if blk.iter().all(|&v| v == 0.0) {
                                continue;
                            }
                            let mc = fine.node_coords(m);
                            let (pw, np) = prolong_weights(mc, d, &coarse);
                            for &(cm, wj) in &pw[..np] {
                                let cc = coarse.node_coords(cm);
                                let oc = [
                                    cc[0] as isize - c[0] as isize,
                                    cc[1] as isize - c[1] as isize,
                                    cc[2] as isize - c[2] as isize,
                                ];
                                let w = wi * wj;
                                let dst = &mut row[stencil_index(oc, d) * d * d..][..d * d];
                                for (x, y) in dst.iter_mut().zip(blk) {
                                    *x += w * y;
                                }
                            }
                        }
                    }
                }
            }
        });
    st
}
