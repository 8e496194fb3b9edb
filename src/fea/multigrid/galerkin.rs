//! Galerkin coarse operators `Pᵀ A P` in stencil storage.
//!
//! The first coarse levels are assembled from the fine elements directly: each coarse element is
//! a scaled sum of `R_cᵀ K_e R_c` over its `2^(level · dim)` fine descendants (the products
//! precomputed per descendant offset; descendants touching a fixed dof are masked first, so the
//! coarse operators see supports and voids exactly). Deeper levels, whose elements have too many
//! descendants, are the stencil triple product of the level above.

use rayon::prelude::*;

use super::stencil::{
    HalfStencil, Stencil, assemble_elements_half, assemble_elements_into, neighbour_offsets, shift,
    stencil_index, stencil_len,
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

/// Per fine element, the set of its local dofs that are fixed, as bits (0: none fixed).
pub(super) fn fixed_patterns(fine: &Lattice, fixed_mask: &[bool]) -> Vec<u32> {
    let d = fine.dim;
    let ne = d * fine.nodes_per_elem();
    (0..fine.num_elems())
        .into_par_iter()
        .map(|e| {
            let [i, j, k] = fine.elem_coords(e);
            let en = fine.elem_nodes(i, j, k);
            (0..ne)
                .filter(|&l| fixed_mask[d * en[l / d] + l % d])
                .fold(0u32, |p, l| p | (1 << l))
        })
        .collect()
}

/// The design-independent part of [`galerkin_from_elements`] for one level: `Rᵀ K R` per
/// descendant offset, and per (offset, fixed-dof pattern) occurring in the model the product of
/// the masked element matrix. Only the element scales change between designs.
pub(super) struct ElementProducts {
    coarse: Lattice,
    /// `2^level`.
    m: usize,
    offsets: Vec<[usize; 3]>,
    mats: Vec<Vec<f64>>,
    /// `Σ mats`: the product of a coarse element whose descendants all have one scale and no
    /// fixed dof (most of a solid or void region).
    sum: Vec<f64>,
    masked: rustc_hash::FxHashMap<(usize, u32), Vec<f64>>,
}

impl ElementProducts {
    /// The products for the lattice `level` times coarser than `fine`, element matrix `ke`;
    /// `patterns` from [`fixed_patterns`].
    pub(super) fn new(
        fine: &Lattice,
        ke: &[f64],
        patterns: &[u32],
        coarse: Lattice,
        level: u32,
    ) -> Self {
        let d = fine.dim;
        let ne = d * fine.nodes_per_elem();
        let m = 1usize << level;
        let mz = if d == 3 { m } else { 1 };
        let offsets: Vec<[usize; 3]> = (0..m * m * mz)
            .map(|q| [q % m, (q / m) % m, q / (m * m)])
            .collect();
        let interps: Vec<Vec<f64>> = offsets
            .iter()
            .map(|&o| descendant_interp(d, level, o))
            .collect();
        let mats: Vec<Vec<f64>> = interps.par_iter().map(|t| rtkr(d, t, ke)).collect();
        // The distinct (offset, pattern) pairs of the fixed elements.
        let mut keys: Vec<(usize, u32)> = patterns
            .par_iter()
            .enumerate()
            .filter(|(_, p)| **p != 0)
            .map(|(e, &p)| {
                let [i, j, k] = fine.elem_coords(e);
                ((i % m) + m * ((j % m) + m * (k % m)), p)
            })
            .collect();
        keys.sort_unstable();
        keys.dedup();
        let masked = keys
            .par_iter()
            .map(|&(q, pat)| {
                let mut km = ke.to_vec();
                for r in 0..ne {
                    for c in 0..ne {
                        if pat & (1 << r) != 0 || pat & (1 << c) != 0 {
                            km[r * ne + c] = 0.0;
                        }
                    }
                }
                ((q, pat), rtkr(d, &interps[q], &km))
            })
            .collect();
        let mut sum = vec![0.0; ne * ne];
        for mat in &mats {
            for (a, b) in sum.iter_mut().zip(mat) {
                *a += b;
            }
        }
        Self {
            coarse,
            m,
            offsets,
            mats,
            sum,
            masked,
        }
    }
}

/// The Galerkin operator `Pᵀ K P` on the lattice `level` times coarser, assembled from the fine
/// elements directly into `out` (overwritten): each coarse element sums `s_d R_dᵀ K R_d` over
/// its fine descendants `d` (precomputed per offset in `prod`), except descendants with fixed
/// dofs, whose rows and columns are masked first (`patterns` from [`fixed_patterns`]). A coarse
/// element whose descendants all lie in the grid, share one scale `s` and have no fixed dof
/// takes `s Σ_d R_dᵀ K R_d` at once (the same sum, added in another order).
pub(super) fn galerkin_from_elements(
    op: &FineOperator,
    patterns: &[u32],
    prod: &ElementProducts,
    out: &mut Stencil,
) {
    debug_assert_eq!(out.lat, prod.coarse);
    assemble_elements_into(out, coarse_element(op, patterns, prod));
}

/// [`galerkin_from_elements`] into the compact single-precision storage (3D).
pub(super) fn galerkin_from_elements_half(
    op: &FineOperator,
    patterns: &[u32],
    prod: &ElementProducts,
    out: &mut HalfStencil,
) {
    debug_assert_eq!(out.lat, prod.coarse);
    assemble_elements_half(out, coarse_element(op, patterns, prod));
}

/// The element matrices of [`galerkin_from_elements`]: `f(coarse element, out)` adds its matrix.
fn coarse_element<'a>(
    op: &'a FineOperator,
    patterns: &'a [u32],
    prod: &'a ElementProducts,
) -> impl Fn([usize; 3], &mut [f64]) + Sync + 'a {
    let fine = op.lat;
    let m = prod.m;
    let fast = crate::fea::operator::has_avx2_fma();
    let mz = if fine.dim == 3 { m } else { 1 };
    move |[ci, cj, ck], out: &mut [f64]| {
        let (fi, fj, fk) = (m * ci, m * cj, m * ck);
        if fi + m <= fine.elems[0] && fj + m <= fine.elems[1] && fk + mz <= fine.elems[2] {
            let s0 = op.scale[fine.elem(fi, fj, fk)];
            let uniform = (0..mz).all(|dk| {
                (0..m).all(|dj| {
                    let e = fine.elem(fi, fj + dj, fk + dk);
                    op.scale[e..e + m].iter().all(|&s| s == s0)
                        && patterns[e..e + m].iter().all(|&p| p == 0)
                })
            });
            if uniform {
                crate::fea::operator::scaled_add(fast, out, s0, &prod.sum);
                return;
            }
        }
        for (q, o) in prod.offsets.iter().enumerate() {
            let (fi, fj, fk) = (m * ci + o[0], m * cj + o[1], m * ck + o[2]);
            if fi >= fine.elems[0] || fj >= fine.elems[1] || fk >= fine.elems[2] {
                continue;
            }
            let e = fine.elem(fi, fj, fk);
            let s = op.scale[e];
            let pat = patterns[e];
            let mat = if pat == 0 {
                &prod.mats[q]
            } else {
                match prod.masked.get(&(q, pat)) {
                    Some(v) => v,
                    None => continue,
                }
            };
            crate::fea::operator::scaled_add(fast, out, s, mat);
        }
    }
}

/// `Pᵀ A P` of a stencil operator onto the next coarser lattice.
pub(super) fn galerkin_from_stencil(a: &Stencil, st: &mut Stencil) {
    let coarse = st.lat;
    let fine = a.lat;
    let d = fine.dim;
    let ns = stencil_len(d);
    let bs = ns * d * d;
    let fnodes = fine.nodes_per_axis();
    let offs = neighbour_offsets(d);
    st.blocks
        .par_chunks_mut(bs)
        .enumerate()
        .for_each(|(ni, row)| {
            row.fill(0.0);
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
}
