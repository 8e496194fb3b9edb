//! Geometric multigrid for voxel elasticity: Galerkin coarse levels `Pᵀ A P` in structured stencil
//! storage, damped Jacobi smoothing, a symmetric V-cycle and a sparse Cholesky (faer) at the bottom.
//!
//! Prolongation is (bi/tri)linear interpolation in index space: fine node `i` sits at coarse
//! position `i / 2` along each axis, and coarse lattices have `ceil(n / 2)` elements per axis (a
//! coarse element may reach past the domain; its missing children contribute nothing). Fixed fine
//! dofs are masked out of `P`, so the coarse operators see supports and voids exactly; a coarse
//! dof whose interpolation touches only fixed dofs is *dead* (identity, no coupling).
//!
//! The first coarse level is assembled from the fine elements directly (each coarse element is a
//! scaled sum of 2^dim child matrices `R_cᵀ K_e R_c`); deeper levels by the stencil product.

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
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fea::lattice::{Lattice, corner_bit};
use crate::fea::operator::FineOperator;

/// Number of stencil neighbours (self included) of a node: 3^dim.
#[inline]
pub fn stencil_len(dim: usize) -> usize {
    if dim == 2 { 9 } else { 27 }
}

/// An assembled operator on a lattice in stencil form: for each node, a `dim × dim` block for each
/// of its 3^dim neighbour offsets `o ∈ {-1,0,1}^dim` (index `(ox+1) + 3(oy+1) + 9(oz+1)`),
/// row-major; blocks of absent neighbours are zero.
#[derive(Clone, Debug)]
pub struct Stencil {
    /// The lattice.
    pub lat: Lattice,
    /// Blocks, `num_nodes × 3^dim × dim²`.
    pub blocks: Vec<f64>,
}

impl Stencil {
    /// A zero operator on `lat`.
    pub fn zeros(lat: Lattice) -> Self {
        let d = lat.dim;
        Self {
            lat,
            blocks: vec![0.0; lat.num_nodes() * stencil_len(d) * d * d],
        }
    }

    /// `y = A x`, in parallel over rows of nodes.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        if self.lat.dim == 2 {
            self.apply_2d(x, y);
        } else {
            self.apply_generic(x, y);
        }
    }

    /// [`Stencil::apply`] for 2D lattices: per node row, the three neighbouring rows of `x` against
    /// the node's blocks (the three blocks of one row offset are contiguous).
    fn apply_2d(&self, x: &[f64], y: &mut [f64]) {
        let nodes = self.lat.nodes_per_axis();
        let (nx, ny) = (nodes[0], nodes[1]);
        let row = 2 * nx;
        let rpt = crate::fea::operator::rows_per_task(ny, 18 * row);
        let fast = crate::fea::operator::has_avx2_fma();
        y.par_chunks_mut(row * rpt)
            .zip(self.blocks.par_chunks(36 * nx * rpt))
            .enumerate()
            .for_each(|(c, (ys, bs))| {
                #[cfg(target_arch = "x86_64")]
                if fast {
                    // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2_fma`).
                    unsafe { stencil_rows_2d_avx2(nx, ny, c * rpt, x, bs, ys) };
                    return;
                }
                let _ = fast;
                stencil_rows_2d(nx, ny, c * rpt, x, bs, ys);
            });
    }

    /// The dimension-generic [`Stencil::apply`] (the reference for the 2D path).
    fn apply_generic(&self, x: &[f64], y: &mut [f64]) {
        let lat = self.lat;
        let d = lat.dim;
        let ns = stencil_len(d);
        let bs = ns * d * d;
        let nodes = lat.nodes_per_axis();
        let offs = neighbour_offsets(d);
        let lin: Vec<isize> = offs
            .iter()
            .map(|o| o[0] + nodes[0] as isize * (o[1] + nodes[1] as isize * o[2]))
            .collect();
        let row = nodes[0];
        y.par_chunks_mut(row * d)
            .zip(self.blocks.par_chunks(row * bs))
            .enumerate()
            .for_each(|(r, (yrow, brow))| {
                let (j, k) = ((r % nodes[1]) as isize, (r / nodes[1]) as isize);
                let base = r * row;
                for i in 0..row {
                    let yn = &mut yrow[i * d..(i + 1) * d];
                    let blk = &brow[i * bs..(i + 1) * bs];
                    yn.fill(0.0);
                    for (oi, o) in offs.iter().enumerate() {
                        let (a, b, c) = (i as isize + o[0], j + o[1], k + o[2]);
                        if a < 0
                            || b < 0
                            || c < 0
                            || a >= nodes[0] as isize
                            || b >= nodes[1] as isize
                            || c >= nodes[2] as isize
                        {
                            continue;
                        }
                        let m = (base as isize + i as isize + lin[oi]) as usize;
                        let bb = &blk[oi * d * d..(oi + 1) * d * d];
                        let xm = &x[d * m..d * m + d];
                        for (rr, yv) in yn.iter_mut().enumerate() {
                            let mut acc = 0.0;
                            for q in 0..d {
                                acc += bb[rr * d + q] * xm[q];
                            }
                            *yv += acc;
                        }
                    }
                }
            });
    }

    /// The diagonal entries.
    pub fn diagonal(&self) -> Vec<f64> {
        let d = self.lat.dim;
        let ns = stencil_len(d);
        let center = ns / 2;
        (0..self.lat.num_dofs())
            .map(|g| {
                let (n, r) = (g / d, g % d);
                self.blocks[((n * ns + center) * d + r) * d + r]
            })
            .collect()
    }

    /// Lower-triangle triplets of the whole pattern (structural zeros included, so the pattern
    /// depends only on the lattice), with `dead` dofs replaced by identity rows.
    fn lower_triplets(&self, dead: &[bool]) -> Vec<Triplet<usize, usize, f64>> {
        let lat = self.lat;
        let d = lat.dim;
        let ns = stencil_len(d);
        let nodes = lat.nodes_per_axis();
        let offs = neighbour_offsets(d);
        let mut t = Vec::new();
        for n in 0..lat.num_nodes() {
            let c = lat.node_coords(n);
            for (oi, o) in offs.iter().enumerate() {
                let Some(m) = shift(c, *o, nodes, &lat) else {
                    continue;
                };
                if m < n {
                    continue;
                }
                for r in 0..d {
                    for q in 0..d {
                        let (row, col) = (d * m + q, d * n + r);
                        if row < col {
                            continue;
                        }
                        // Entry A[row][col] = A[d n + r][d m + q] (symmetric).
                        let mut v = self.blocks[((n * ns + oi) * d + r) * d + q];
                        if dead[row] || dead[col] {
                            v = if row == col { 1.0 } else { 0.0 };
                        }
                        t.push(Triplet::new(row, col, v));
                    }
                }
            }
        }
        t
    }
}

/// The rows of `x` at row offsets -1, 0, +1 from node row `j` (absent ones have zero blocks).
#[inline]
fn neighbour_rows(x: &[f64], row: usize, ny: usize, j: usize) -> [Option<&[f64]>; 3] {
    [
        j.checked_sub(1).map(|q| &x[q * row..(q + 1) * row]),
        Some(&x[j * row..(j + 1) * row]),
        (j + 1 < ny).then(|| &x[(j + 1) * row..(j + 2) * row]),
    ]
}

/// One node of a 2D stencil product, bounds-checked: `blk` its 36 block values, `i` its index in
/// the row, `xr` the neighbouring rows of `x`.
#[inline]
fn stencil_node_2d(blk: &[f64], xr: &[Option<&[f64]>; 3], i: usize, nx: usize) -> [f64; 2] {
    let mut acc = [0.0; 2];
    for (oy, xrow) in xr.iter().enumerate() {
        let Some(xrow) = xrow else { continue };
        let b = &blk[12 * oy..12 * (oy + 1)];
        for ox in 0..3 {
            let Some(m) = (i + ox).checked_sub(1).filter(|&m| m < nx) else {
                continue;
            };
            for q in 0..2 {
                acc[0] += b[4 * ox + q] * xrow[2 * m + q];
                acc[1] += b[4 * ox + 2 + q] * xrow[2 * m + q];
            }
        }
    }
    acc
}

/// Node rows `j0..` of a 2D stencil product: `ys` and `bs` hold whole rows of `y` and of blocks.
fn stencil_rows_2d(nx: usize, ny: usize, j0: usize, x: &[f64], bs: &[f64], ys: &mut [f64]) {
    let row = 2 * nx;
    for (r, (yrow, brow)) in ys
        .chunks_exact_mut(row)
        .zip(bs.chunks_exact(36 * nx))
        .enumerate()
    {
        let xr = neighbour_rows(x, row, ny, j0 + r);
        for i in 0..nx {
            let v = stencil_node_2d(&brow[36 * i..36 * (i + 1)], &xr, i, nx);
            yrow[2 * i..2 * i + 2].copy_from_slice(&v);
        }
    }
}

/// [`stencil_rows_2d`] with AVX2 + FMA for the nodes inside the row: one register accumulates
/// `[b00 x0, b01 x1, b10 x0, b11 x1]` over the nine blocks, then adds its lane pairs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn stencil_rows_2d_avx2(
    nx: usize,
    ny: usize,
    j0: usize,
    x: &[f64],
    bs: &[f64],
    ys: &mut [f64],
) {
    use std::arch::x86_64::*;
    let row = 2 * nx;
    for (r, (yrow, brow)) in ys
        .chunks_exact_mut(row)
        .zip(bs.chunks_exact(36 * nx))
        .enumerate()
    {
        let xr = neighbour_rows(x, row, ny, j0 + r);
        for i in [0, nx - 1] {
            let v = stencil_node_2d(&brow[36 * i..36 * (i + 1)], &xr, i, nx);
            yrow[2 * i..2 * i + 2].copy_from_slice(&v);
        }
        for i in 1..nx.saturating_sub(1) {
            let mut acc = _mm256_setzero_pd();
            for (oy, xrow) in xr.iter().enumerate() {
                let Some(xrow) = xrow else { continue };
                // SAFETY: 1 <= i < nx - 1, so x[2i - 2 .. 2i + 4] lies in the row (length 2 nx),
                // and the node's 36 block values lie in `brow` (length 36 nx).
                unsafe {
                    let xp = xrow.as_ptr().add(2 * i - 2);
                    let bp = brow.as_ptr().add(36 * i + 12 * oy);
                    for ox in 0..3 {
                        let xv = _mm_loadu_pd(xp.add(2 * ox));
                        let xx = _mm256_set_m128d(xv, xv);
                        acc = _mm256_fmadd_pd(_mm256_loadu_pd(bp.add(4 * ox)), xx, acc);
                    }
                }
            }
            let h = _mm256_hadd_pd(acc, acc);
            let v = _mm_unpacklo_pd(_mm256_castpd256_pd128(h), _mm256_extractf128_pd::<1>(h));
            // SAFETY: 2i + 2 <= 2 nx.
            unsafe { _mm_storeu_pd(yrow.as_mut_ptr().add(2 * i), v) };
        }
    }
}

/// The offsets `{-1,0,1}^dim` in stencil index order.
pub fn neighbour_offsets(dim: usize) -> Vec<[isize; 3]> {
    let zr: &[isize] = if dim == 2 { &[0] } else { &[-1, 0, 1] };
    let mut v = Vec::new();
    for &z in zr {
        for y in -1..=1 {
            for x in -1..=1 {
                v.push([x, y, z]);
            }
        }
    }
    v
}

#[inline]
fn stencil_index(o: [isize; 3], dim: usize) -> usize {
    let i = (o[0] + 1) + 3 * (o[1] + 1);
    (if dim == 3 { i + 9 * (o[2] + 1) } else { i }) as usize
}

#[inline]
fn shift(c: [usize; 3], o: [isize; 3], nodes: [usize; 3], lat: &Lattice) -> Option<usize> {
    let mut q = [0usize; 3];
    for a in 0..3 {
        let v = c[a] as isize + o[a];
        if v < 0 || v >= nodes[a] as isize {
            return None;
        }
        q[a] = v as usize;
    }
    Some(lat.node(q[0], q[1], q[2]))
}

/// Interpolation weights of fine node index `i` along one axis: `(coarse index, weight)` pairs.
#[inline]
fn prolong_1d(i: usize) -> ([(usize, f64); 2], usize) {
    if i.is_multiple_of(2) {
        ([(i / 2, 1.0), (0, 0.0)], 1)
    } else {
        ([((i - 1) / 2, 0.5), (i.div_ceil(2), 0.5)], 2)
    }
}

/// Interpolation weights from the coarse nodes of a lattice to fine node `c`: up to 2^dim
/// `(coarse node, weight)` pairs and their count.
#[inline]
fn prolong_weights(c: [usize; 3], dim: usize, coarse: &Lattice) -> ([(usize, f64); 8], usize) {
    let (px, nx) = prolong_1d(c[0]);
    let (py, ny) = prolong_1d(c[1]);
    let (pz, nz) = if dim == 3 {
        prolong_1d(c[2])
    } else {
        ([(0, 1.0), (0, 0.0)], 1)
    };
    let mut v = [(0usize, 0.0); 8];
    let mut n = 0;
    for &(kz, wz) in &pz[..nz] {
        for &(ky, wy) in &py[..ny] {
            for &(kx, wx) in &px[..nx] {
                v[n] = (coarse.node(kx, ky, kz), wx * wy * wz);
                n += 1;
            }
        }
    }
    (v, n)
}

/// `x_fine += P x_coarse`, then zero the fine dofs in `mask`.
pub fn prolong_add(fine: &Lattice, coarse: &Lattice, xc: &[f64], xf: &mut [f64], mask: &[bool]) {
    if fine.dim == 2 {
        prolong_add_2d(fine, coarse, xc, xf, mask);
    } else {
        prolong_add_generic(fine, coarse, xc, xf, mask);
    }
}

/// `out = a` or `out = (a + b) / 2` over whole rows.
#[inline]
fn row_mean(out: &mut [f64], a: &[f64], b: Option<&[f64]>) {
    match b {
        Some(b) => {
            for ((o, p), q) in out.iter_mut().zip(a).zip(b) {
                *o = 0.5 * (p + q);
            }
        }
        None => out.copy_from_slice(a),
    }
}

/// [`prolong_add`] in 2D: interpolate between coarse rows first, then along the row.
fn prolong_add_2d(fine: &Lattice, coarse: &Lattice, xc: &[f64], xf: &mut [f64], mask: &[bool]) {
    let (fx, fy) = (fine.nodes_per_axis()[0], fine.nodes_per_axis()[1]);
    let crow_len = 2 * coarse.nodes_per_axis()[0];
    let crow_at = |q: usize| &xc[q * crow_len..(q + 1) * crow_len];
    let rpt = crate::fea::operator::rows_per_task(fy, 2 * fx);
    xf.par_chunks_mut(2 * fx * rpt)
        .zip(mask.par_chunks(2 * fx * rpt))
        .enumerate()
        .for_each(|(c, (xs, ms))| {
            let mut crow = vec![0.0; crow_len];
            for (r, (xrow, mrow)) in xs
                .chunks_exact_mut(2 * fx)
                .zip(ms.chunks_exact(2 * fx))
                .enumerate()
            {
                let j = c * rpt + r;
                let other = (j % 2 == 1).then(|| crow_at(j.div_ceil(2)));
                row_mean(&mut crow, crow_at(j / 2), other);
                for i in 0..fx {
                    for a in 0..2 {
                        let v = if i % 2 == 0 {
                            crow[i + a]
                        } else {
                            0.5 * (crow[i - 1 + a] + crow[i + 1 + a])
                        };
                        let g = 2 * i + a;
                        xrow[g] = if mrow[g] { 0.0 } else { xrow[g] + v };
                    }
                }
            }
        });
}

/// The dimension-generic [`prolong_add`] (the reference for the 2D path).
fn prolong_add_generic(
    fine: &Lattice,
    coarse: &Lattice,
    xc: &[f64],
    xf: &mut [f64],
    mask: &[bool],
) {
    let d = fine.dim;
    let fnodes = fine.nodes_per_axis();
    let row = fnodes[0];
    xf.par_chunks_mut(row * d)
        .zip(mask.par_chunks(row * d))
        .enumerate()
        .for_each(|(r, (xrow, mrow))| {
            let (j, k) = (r % fnodes[1], r / fnodes[1]);
            for i in 0..row {
                let (pw, np) = prolong_weights([i, j, k], d, coarse);
                let xn = &mut xrow[i * d..(i + 1) * d];
                for &(m, w) in &pw[..np] {
                    for a in 0..d {
                        xn[a] += w * xc[d * m + a];
                    }
                }
                for a in 0..d {
                    if mrow[i * d + a] {
                        xn[a] = 0.0;
                    }
                }
            }
        });
}

/// The fine nodes along one axis that coarse node `c` interpolates to, with weights.
#[inline]
fn restrict_1d(c: usize, n_fine: usize, planar_axis: bool) -> ([(usize, f64); 3], usize) {
    if planar_axis {
        return ([(0, 1.0), (0, 0.0), (0, 0.0)], 1);
    }
    let mut v = [(0usize, 0.0); 3];
    let mut n = 0;
    let ci = 2 * c;
    if ci >= 1 && ci - 1 < n_fine {
        v[n] = (ci - 1, 0.5);
        n += 1;
    }
    if ci < n_fine {
        v[n] = (ci, 1.0);
        n += 1;
    }
    if ci + 1 < n_fine {
        v[n] = (ci + 1, 0.5);
        n += 1;
    }
    (v, n)
}

/// `r_coarse = Pᵀ r_fine`, with the coarse dofs in `mask` zeroed.
pub fn restrict(fine: &Lattice, coarse: &Lattice, rf: &[f64], rc: &mut [f64], mask: &[bool]) {
    restrict_impl(fine, coarse, rf, None, rc, mask);
}

/// `r_coarse = Pᵀ (b − ax)` (the restricted residual, without forming it), coarse dofs in `mask`
/// zeroed.
pub fn restrict_residual(
    fine: &Lattice,
    coarse: &Lattice,
    b: &[f64],
    ax: &[f64],
    rc: &mut [f64],
    mask: &[bool],
) {
    restrict_impl(fine, coarse, b, Some(ax), rc, mask);
}

fn restrict_impl(
    fine: &Lattice,
    coarse: &Lattice,
    rf: &[f64],
    sub: Option<&[f64]>,
    rc: &mut [f64],
    mask: &[bool],
) {
    if fine.dim == 2 {
        restrict_2d(fine, coarse, rf, sub, rc, mask);
    } else {
        restrict_generic(fine, coarse, rf, sub, rc, mask);
    }
}

/// [`restrict`] in 2D (of `rf − sub`): combine the three fine rows first, then along the row.
fn restrict_2d(
    fine: &Lattice,
    coarse: &Lattice,
    rf: &[f64],
    sub: Option<&[f64]>,
    rc: &mut [f64],
    mask: &[bool],
) {
    let (fx, fy) = (fine.nodes_per_axis()[0], fine.nodes_per_axis()[1]);
    let (cx, cy) = (coarse.nodes_per_axis()[0], coarse.nodes_per_axis()[1]);
    let frow = 2 * fx;
    let rpt = crate::fea::operator::rows_per_task(cy, 6 * frow);
    rc.par_chunks_mut(2 * cx * rpt)
        .zip(mask.par_chunks(2 * cx * rpt))
        .enumerate()
        .for_each(|(c, (rs, ms))| {
            let mut comb = vec![0.0; frow];
            for (r, (rrow, mrow)) in rs
                .chunks_exact_mut(2 * cx)
                .zip(ms.chunks_exact(2 * cx))
                .enumerate()
            {
                let fj = 2 * (c * rpt + r);
                // A coarse node may sit past the fine domain (odd element counts).
                comb.fill(0.0);
                for (q, w) in [(fj.wrapping_sub(1), 0.5), (fj, 1.0), (fj + 1, 0.5)] {
                    if q >= fy {
                        continue;
                    }
                    let rows = q * frow..(q + 1) * frow;
                    match sub {
                        Some(ax) => {
                            for ((o, v), a) in comb.iter_mut().zip(&rf[rows.clone()]).zip(&ax[rows])
                            {
                                *o += w * (v - a);
                            }
                        }
                        None => {
                            for (o, v) in comb.iter_mut().zip(&rf[rows]) {
                                *o += w * v;
                            }
                        }
                    }
                }
                for ci in 0..cx {
                    let fi = 2 * ci;
                    for a in 0..2 {
                        let mut v = if fi < fx { comb[2 * fi + a] } else { 0.0 };
                        if fi >= 1 && fi - 1 < fx {
                            v += 0.5 * comb[2 * (fi - 1) + a];
                        }
                        if fi + 1 < fx {
                            v += 0.5 * comb[2 * (fi + 1) + a];
                        }
                        let g = 2 * ci + a;
                        rrow[g] = if mrow[g] { 0.0 } else { v };
                    }
                }
            }
        });
}

/// The dimension-generic [`restrict`] of `rf − sub` (the reference for the 2D path).
fn restrict_generic(
    fine: &Lattice,
    coarse: &Lattice,
    rf: &[f64],
    sub: Option<&[f64]>,
    rc: &mut [f64],
    mask: &[bool],
) {
    let d = fine.dim;
    let fnodes = fine.nodes_per_axis();
    let cnodes = coarse.nodes_per_axis();
    let row = cnodes[0];
    rc.par_chunks_mut(row * d)
        .zip(mask.par_chunks(row * d))
        .enumerate()
        .for_each(|(r, (rrow, mrow))| {
            let (cj, ck) = (r % cnodes[1], r / cnodes[1]);
            let (ry, ny) = restrict_1d(cj, fnodes[1], false);
            let (rz, nz) = restrict_1d(ck, fnodes[2], d == 2);
            for ci in 0..row {
                let (rx, nx) = restrict_1d(ci, fnodes[0], false);
                let rn = &mut rrow[ci * d..(ci + 1) * d];
                rn.fill(0.0);
                for &(k, wz) in &rz[..nz] {
                    for &(j, wy) in &ry[..ny] {
                        for &(i, wx) in &rx[..nx] {
                            let f = fine.node(i, j, k);
                            let w = wx * wy * wz;
                            for (a, v) in rn.iter_mut().enumerate() {
                                let g = d * f + a;
                                *v += w * (rf[g] - sub.map_or(0.0, |s| s[g]));
                            }
                        }
                    }
                }
                for a in 0..d {
                    if mrow[ci * d + a] {
                        rn[a] = 0.0;
                    }
                }
            }
        });
}

/// Scatter per-element matrices into a stencil, in parallel over slabs of one parity at a time.
/// `f(elem_coords, out)` writes the element's `ndof × ndof` matrix (local binary order) into `out`.
pub fn assemble_elements<F>(lat: Lattice, f: F) -> Stencil
where
    F: Fn([usize; 3], &mut [f64]) + Sync,
{
    if lat.dim == 2 {
        assemble_elements_dim::<2, 4, 8, F>(lat, f)
    } else {
        assemble_elements_dim::<3, 8, 24, F>(lat, f)
    }
}

/// [`assemble_elements`] for dimension `D` with `NN` nodes and `NE` dofs per element.
fn assemble_elements_dim<const D: usize, const NN: usize, const NE: usize, F>(
    lat: Lattice,
    f: F,
) -> Stencil
where
    F: Fn([usize; 3], &mut [f64]) + Sync,
{
    let bs = stencil_len(D) * D * D;
    let mut st = Stencil::zeros(lat);
    let ax = lat.slab_axis();
    let nodes = lat.nodes_per_axis();
    let layer_nodes: usize = nodes[..ax].iter().product();
    let nslabs = lat.elems[ax];
    let per_slab: usize = lat.elems[..ax].iter().product();
    // Offset of the block of local node pair (a, b) inside node a's stencil row.
    let mut pair_block = [[0usize; NN]; NN];
    for (a, row) in pair_block.iter_mut().enumerate() {
        for (b, p) in row.iter_mut().enumerate() {
            let o = [0, 1, 2].map(|x| corner_bit(b, x) as isize - corner_bit(a, x) as isize);
            *p = stencil_index(o, D) * D * D;
        }
    }
    let ex = lat.elems[0];
    for parity in 0..2 {
        let start = (parity * layer_nodes * bs).min(st.blocks.len());
        st.blocks[start..]
            .par_chunks_mut(2 * layer_nodes * bs)
            .enumerate()
            .for_each(|(m, chunk)| {
                let s = 2 * m + parity;
                if s >= nslabs {
                    return;
                }
                let base = s * layer_nodes;
                let mut ke = [[0.0; NE]; NE];
                for q in 0..per_slab {
                    // Element coordinates within the slab, without a division per element in 2D.
                    let (i, j, k) = if D == 2 {
                        (q, s, 0)
                    } else {
                        (q % ex, q / ex, s)
                    };
                    let flat = ke.as_flattened_mut();
                    flat.fill(0.0);
                    f([i, j, k], flat);
                    let en = lat.elem_nodes(i, j, k);
                    for a in 0..NN {
                        let row = &mut chunk[(en[a] - base) * bs..][..bs];
                        for b in 0..NN {
                            let blk = &mut row[pair_block[a][b]..][..D * D];
                            for r in 0..D {
                                for c in 0..D {
                                    blk[r * D + c] += ke[D * a + r][D * b + c];
                                }
                            }
                        }
                    }
                }
            });
    }
    st
}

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
const MAX_DESCENDANTS: usize = 4096;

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
fn galerkin_from_elements(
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
fn galerkin_from_stencil(a: &Stencil, coarse: Lattice) -> Stencil {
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

/// Multigrid settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultigridOptions {
    /// Damping factor of the Jacobi smoother.
    pub omega: f64,
    /// Smoothing sweeps before and after the coarse correction (the same, for symmetry).
    pub sweeps: usize,
    /// Stop coarsening once a level has at most this many dofs.
    pub max_coarse_dofs: usize,
}

impl Default for MultigridOptions {
    fn default() -> Self {
        Self {
            omega: 0.6,
            sweeps: 1,
            max_coarse_dofs: 8000,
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
/// supernodal `LLᵀ` (sequential), with its solve workspace kept for repeated solves.
pub struct DirectSolver {
    symbolic: Symbolic,
    values: Vec<f64>,
    work: MemBuffer,
}

impl DirectSolver {
    /// Factor `a`, reusing `symbolic` when given (it must come from the same lattice); returns the
    /// solver and the symbolic analysis for reuse.
    pub fn new(
        a: &Stencil,
        dead: &[bool],
        symbolic: Option<&Symbolic>,
    ) -> Result<(Self, Symbolic)> {
        let n = a.lat.num_dofs();
        let t = a.lower_triplets(dead);
        let mat = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t)
            .map_err(|e| Error::Invalid(format!("cannot assemble the coarse matrix: {e:?}")))?;
        let oom = |_| Error::Invalid("out of memory in the sparse Cholesky factorisation".into());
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
        let mut values = vec![0.0; symbolic.len_val()];
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let mut work = MemBuffer::try_new(req).map_err(oom)?;
        symbolic
            .factorize_numeric_llt(
                &mut values,
                mat.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut work),
                Default::default(),
            )
            .map_err(|_| {
                Error::Invalid(
                    "the stiffness matrix is not positive definite: the supports do not hold the \
                     structure (a mechanism), or a parameter is not finite"
                        .into(),
                )
            })?;
        let sym = symbolic.clone();
        Ok((
            Self {
                symbolic,
                values,
                work,
            },
            sym,
        ))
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

struct Level {
    lat: Lattice,
    /// `None` on the fine (matrix-free) level.
    stencil: Option<Stencil>,
    /// `omega / diag`, zero at fixed or dead dofs.
    inv_diag: Vec<f64>,
    /// Fixed (fine) or dead (coarse) dofs.
    mask: Vec<bool>,
}

/// Work vectors of one level: right-hand side, iterate, scratch (the fine level uses only the
/// scratch: its right-hand side and iterate are the caller's).
#[derive(Default)]
struct Work {
    b: Vec<f64>,
    x: Vec<f64>,
    t: Vec<f64>,
}

impl Work {
    fn new(n: usize, fine: bool) -> Self {
        let m = if fine { 0 } else { n };
        Self {
            b: vec![0.0; m],
            x: vec![0.0; m],
            t: vec![0.0; n],
        }
    }
}

/// Elementwise loops over shorter vectors run serially: a parallel split costs more than it saves.
const PAR_MIN_LEN: usize = 16 * 1024;

/// `x = d ∘ b` (the first Jacobi sweep from zero).
fn jacobi_first(x: &mut [f64], b: &[f64], d: &[f64]) {
    let f = |((x, b), d): ((&mut f64, &f64), &f64)| *x = d * b;
    if x.len() < PAR_MIN_LEN {
        x.iter_mut().zip(b).zip(d).for_each(f);
    } else {
        x.par_iter_mut().zip(b).zip(d).for_each(f);
    }
}

/// `x += d ∘ (b − t)` with `t = A x` (a Jacobi sweep).
fn jacobi_update(x: &mut [f64], b: &[f64], t: &[f64], d: &[f64]) {
    let f = |(((x, b), t), d): (((&mut f64, &f64), &f64), &f64)| *x += d * (b - t);
    if x.len() < PAR_MIN_LEN {
        x.iter_mut().zip(b).zip(t).zip(d).for_each(f);
    } else {
        x.par_iter_mut().zip(b).zip(t).zip(d).for_each(f);
    }
}

fn apply_level(op: &FineOperator, lv: &Level, x: &[f64], y: &mut [f64]) {
    match &lv.stencil {
        None => op.apply(x, y),
        Some(s) => s.apply(x, y),
    }
}

/// A multigrid V-cycle preconditioner for one design (element scales).
pub struct Hierarchy<'a> {
    op: FineOperator<'a>,
    levels: Vec<Level>,
    work: Vec<Work>,
    coarse: DirectSolver,
    sweeps: usize,
    /// Time spent in coarsest-level solves so far.
    pub coarse_seconds: f64,
}

impl<'a> Hierarchy<'a> {
    /// Build the hierarchy for `op`; `fixed_mask` flags the fine fixed dofs. `symbolic` caches the
    /// coarsest-level Cholesky analysis across designs (it depends only on the lattice).
    pub fn new(
        op: FineOperator<'a>,
        fixed_mask: &[bool],
        opts: &MultigridOptions,
        symbolic: &SymbolicCache,
    ) -> Result<Self> {
        let trace = std::env::var_os("FEASIBLE_FEA_TRACE").is_some();
        let t0 = std::time::Instant::now();
        let lats = level_lattices(op.lat, opts.max_coarse_dofs);
        let mut levels: Vec<Level> = Vec::with_capacity(lats.len());
        let inv = |diag: &[f64], mask: &[bool]| -> Vec<f64> {
            diag.iter()
                .zip(mask)
                .map(|(&g, &m)| if m || g <= 0.0 { 0.0 } else { opts.omega / g })
                .collect()
        };
        let fine_diag = op.diagonal();
        if trace {
            eprintln!("fine diag: {:.4} s", t0.elapsed().as_secs_f64());
        }
        let elem_fixed = elements_touching(&op.lat, op.fixed);
        if trace {
            eprintln!("elem fixed: {:.4} s", t0.elapsed().as_secs_f64());
        }
        levels.push(Level {
            lat: op.lat,
            stencil: None,
            inv_diag: inv(&fine_diag, fixed_mask),
            mask: fixed_mask.to_vec(),
        });
        for (li, &lat) in lats.iter().enumerate().skip(1) {
            let descendants = 1usize << (li * op.lat.dim);
            let st = if descendants <= MAX_DESCENDANTS {
                galerkin_from_elements(&op, fixed_mask, &elem_fixed, lat, li as u32)
            } else {
                let prev = levels[li - 1]
                    .stencil
                    .as_ref()
                    .ok_or_else(|| Error::Invalid("multigrid level without operator".into()))?;
                galerkin_from_stencil(prev, lat)
            };
            let diag = st.diagonal();
            let mask: Vec<bool> = diag.iter().map(|&g| g == 0.0).collect();
            if trace {
                eprintln!(
                    "level {li} {:?}: {:.4} s",
                    lat.elems,
                    t0.elapsed().as_secs_f64()
                );
            }
            levels.push(Level {
                lat,
                inv_diag: inv(&diag, &mask),
                stencil: Some(st),
                mask,
            });
        }
        let last = &levels[levels.len() - 1];
        let cached = symbolic.get(&last.lat);
        let (coarse, sym) = match &last.stencil {
            // A single level: factor the fine operator itself.
            None => DirectSolver::new(&fine_stencil(&op, fixed_mask), fixed_mask, cached)?,
            Some(st) => DirectSolver::new(st, &last.mask, cached)?,
        };
        symbolic.set(last.lat, sym);
        if trace {
            eprintln!("coarse factor: {:.4} s", t0.elapsed().as_secs_f64());
        }
        let work = levels
            .iter()
            .enumerate()
            .map(|(i, l)| Work::new(l.lat.num_dofs(), i == 0))
            .collect();
        Ok(Self {
            op,
            levels,
            work,
            coarse,
            sweeps: opts.sweeps.max(1),
            coarse_seconds: 0.0,
        })
    }

    /// Number of levels, fine included.
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// Dofs of the coarsest level.
    pub fn coarse_dofs(&self) -> usize {
        self.levels.last().map_or(0, |l| l.lat.num_dofs())
    }

    /// `z = M⁻¹ r`: one symmetric V-cycle.
    pub fn precondition(&mut self, r: &[f64], z: &mut [f64]) {
        let mut t = std::mem::take(&mut self.work[0].t);
        self.vcycle(0, r, z, &mut t);
        self.work[0].t = t;
    }

    /// `x += ω D⁻¹ (b − A x)` on level `l`, `t` scratch.
    fn smooth(&self, l: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        let lv = &self.levels[l];
        apply_level(&self.op, lv, x, t);
        jacobi_update(x, b, t, &lv.inv_diag);
    }

    /// One V-cycle for `A_l x = b` on level `l`, from `x = 0`; `t` is scratch.
    fn vcycle(&mut self, l: usize, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        let last = self.levels.len() - 1;
        if l == last {
            let mask = &self.levels[l].mask;
            x.copy_from_slice(b);
            mask_zero(x, mask);
            let t0 = std::time::Instant::now();
            self.coarse.solve_in_place(x);
            self.coarse_seconds += t0.elapsed().as_secs_f64();
            mask_zero(x, mask);
            return;
        }
        let sweeps = self.sweeps;
        jacobi_first(x, b, &self.levels[l].inv_diag);
        for _ in 1..sweeps {
            self.smooth(l, b, x, t);
        }
        // Coarse correction: b_c = Pᵀ (b − A x), solved recursively, then x += P x_c.
        let mut wc = std::mem::take(&mut self.work[l + 1]);
        {
            let (lf, lc) = (&self.levels[l], &self.levels[l + 1]);
            apply_level(&self.op, lf, x, t);
            restrict_residual(&lf.lat, &lc.lat, b, t, &mut wc.b, &lc.mask);
        }
        self.vcycle(l + 1, &wc.b, &mut wc.x, &mut wc.t);
        {
            let (lf, lc) = (&self.levels[l], &self.levels[l + 1]);
            prolong_add(&lf.lat, &lc.lat, &wc.x, x, &lf.mask);
        }
        self.work[l + 1] = wc;
        for _ in 0..sweeps {
            self.smooth(l, b, x, t);
        }
    }
}

/// Per element: whether any of its dofs is one of the `fixed` dofs.
fn elements_touching(lat: &Lattice, fixed: &[usize]) -> Vec<bool> {
    let mut touched = vec![false; lat.num_elems()];
    for &g in fixed {
        let c = lat.node_coords(g / lat.dim);
        // The (up to) 2^dim elements around the node.
        'corner: for l in 0..lat.nodes_per_elem() {
            let mut ec = [0usize; 3];
            for a in 0..lat.dim {
                match (c[a] + corner_bit(l, a)).checked_sub(1) {
                    Some(v) if v < lat.elems[a] => ec[a] = v,
                    _ => continue 'corner,
                }
            }
            touched[lat.elem(ec[0], ec[1], ec[2])] = true;
        }
    }
    touched
}

fn mask_zero(x: &mut [f64], mask: &[bool]) {
    for (v, &m) in x.iter_mut().zip(mask) {
        if m {
            *v = 0.0;
        }
    }
}

/// The fine operator assembled as a stencil, fixed dofs' rows and columns zeroed (for direct solves).
pub fn fine_stencil(op: &FineOperator, fixed_mask: &[bool]) -> Stencil {
    let d = op.lat.dim;
    let ne = d * op.lat.nodes_per_elem();
    assemble_elements(op.lat, |[i, j, k], out| {
        let s = op.scale[op.lat.elem(i, j, k)];
        let en = op.lat.elem_nodes(i, j, k);
        for r in 0..ne {
            let fr = fixed_mask[d * en[r / d] + r % d];
            for q in 0..ne {
                let fq = fixed_mask[d * en[q / d] + q % d];
                out[r * ne + q] = if fr || fq { 0.0 } else { s * op.ke[r * ne + q] };
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Restriction is the exact transpose of prolongation, also for odd element counts.
    #[test]
    fn restriction_is_the_transpose_of_prolongation() {
        for (dim, elems) in [(2, [5, 4, 1]), (3, [3, 4, 5])] {
            let fine = Lattice::new(dim, elems);
            let coarse = fine.coarsened();
            let nf = fine.num_dofs();
            let nc = coarse.num_dofs();
            let x: Vec<f64> = (0..nc).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
            let y: Vec<f64> = (0..nf).map(|i| ((i * 104729) % 11) as f64 - 5.0).collect();
            let mut px = vec![0.0; nf];
            prolong_add(&fine, &coarse, &x, &mut px, &vec![false; nf]);
            let mut rty = vec![0.0; nc];
            restrict(&fine, &coarse, &y, &mut rty, &vec![false; nc]);
            let a: f64 = px.iter().zip(&y).map(|(p, q)| p * q).sum();
            let b: f64 = x.iter().zip(&rty).map(|(p, q)| p * q).sum();
            assert!(
                (a - b).abs() < 1e-9 * a.abs().max(1.0),
                "{dim}D {elems:?}: {a} vs {b}"
            );
            // Prolongation reproduces constants.
            let mut p1 = vec![0.0; nf];
            prolong_add(&fine, &coarse, &vec![1.0; nc], &mut p1, &vec![false; nf]);
            assert!(p1.iter().all(|v| (v - 1.0).abs() < 1e-14));
        }
    }

    /// The 2D stencil product and transfers agree with the dimension-generic ones.
    #[test]
    fn planar_paths_match_the_generic_ones() {
        for elems in [[7, 5, 1], [1, 1, 1], [6, 1, 1], [1, 4, 1], [12, 9, 1]] {
            let fine = Lattice::new(2, elems);
            let coarse = fine.coarsened();
            let (nf, nc) = (fine.num_dofs(), coarse.num_dofs());
            let x: Vec<f64> = (0..nf).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
            let xc: Vec<f64> = (0..nc).map(|i| ((i * 104729) % 11) as f64 - 5.0).collect();
            let xs: Vec<f64> = (0..nf).map(|i| ((i * 31) % 7) as f64 - 2.0).collect();
            let mask: Vec<bool> = (0..nf).map(|i| i % 7 == 3).collect();
            let cmask: Vec<bool> = (0..nc).map(|i| i % 5 == 1).collect();
            let close = |a: &[f64], b: &[f64]| {
                let n = a.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
                a.iter().zip(b).all(|(p, q)| (p - q).abs() <= 1e-12 * n)
            };
            let mut st = Stencil::zeros(fine);
            for (i, b) in st.blocks.iter_mut().enumerate() {
                *b = ((i * 31) % 19) as f64 - 9.0;
            }
            // Blocks of absent neighbours are zero in an assembled stencil.
            let offs = neighbour_offsets(2);
            for n in 0..fine.num_nodes() {
                for (oi, o) in offs.iter().enumerate() {
                    if shift(fine.node_coords(n), *o, fine.nodes_per_axis(), &fine).is_none() {
                        st.blocks[(n * 9 + oi) * 4..(n * 9 + oi + 1) * 4].fill(0.0);
                    }
                }
            }
            let (mut y0, mut y1) = (vec![0.0; nf], vec![1.0; nf]);
            st.apply_generic(&x, &mut y0);
            st.apply_2d(&x, &mut y1);
            assert!(close(&y0, &y1), "{elems:?}: stencil");
            let nodes = fine.nodes_per_axis();
            stencil_rows_2d(nodes[0], nodes[1], 0, &x, &st.blocks, &mut y1);
            assert!(close(&y0, &y1), "{elems:?}: stencil, plain");
            let (mut p0, mut p1) = (x.clone(), x.clone());
            prolong_add_generic(&fine, &coarse, &xc, &mut p0, &mask);
            prolong_add_2d(&fine, &coarse, &xc, &mut p1, &mask);
            assert!(close(&p0, &p1), "{elems:?}: prolongation");
            let (mut r0, mut r1) = (vec![0.0; nc], vec![1.0; nc]);
            restrict_generic(&fine, &coarse, &x, Some(&xs), &mut r0, &cmask);
            restrict_2d(&fine, &coarse, &x, Some(&xs), &mut r1, &cmask);
            assert!(close(&r0, &r1), "{elems:?}: restriction");
        }
    }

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
