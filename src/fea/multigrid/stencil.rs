//! Assembled operators on a lattice in stencil form: a `dim × dim` block per node and neighbour
//! offset in `{-1,0,1}^dim`, the parallel product `y = A x` (row-blocked in 2D, with an AVX2 + FMA
//! kernel, against a dimension-generic reference), and element-by-element assembly in slabs of
//! alternating parity, so that no two parallel tasks write the same node.

use faer::sparse::Triplet;
use rayon::prelude::*;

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
            self.apply_3d(x, y);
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

    /// [`Stencil::apply`] for 3D lattices: per node line (fixed y and z), the nine neighbouring
    /// lines of `x` against the node's blocks (the three blocks of one line offset are
    /// contiguous).
    fn apply_3d(&self, x: &[f64], y: &mut [f64]) {
        let nodes = self.lat.nodes_per_axis();
        let (nx, ny, nz) = (nodes[0], nodes[1], nodes[2]);
        let (line, lines) = (3 * nx, ny * nz);
        let lpt = crate::fea::operator::rows_per_task(lines, 243 * nx);
        let fast = crate::fea::operator::has_avx2_fma();
        y.par_chunks_mut(line * lpt)
            .zip(self.blocks.par_chunks(243 * nx * lpt))
            .enumerate()
            .for_each(|(c, (ys, bs))| {
                for (r, (yline, bline)) in ys
                    .chunks_exact_mut(line)
                    .zip(bs.chunks_exact(243 * nx))
                    .enumerate()
                {
                    let l = c * lpt + r;
                    let (j, k) = (l % ny, l / ny);
                    let mut xl: [Option<&[f64]>; 9] = [None; 9];
                    for (t, xr) in xl.iter_mut().enumerate() {
                        let (jj, kk) = ((j + t % 3).checked_sub(1), (k + t / 3).checked_sub(1));
                        if let (Some(jj), Some(kk)) = (jj, kk)
                            && jj < ny
                            && kk < nz
                        {
                            let m = jj + ny * kk;
                            *xr = Some(&x[m * line..(m + 1) * line]);
                        }
                    }
                    #[cfg(target_arch = "x86_64")]
                    if fast {
                        // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2_fma`).
                        unsafe { stencil_line_3d_avx2(&xl, bline, yline) };
                        continue;
                    }
                    let _ = fast;
                    stencil_line_3d(&xl, bline, yline);
                }
            });
    }

    /// The dimension-generic [`Stencil::apply`] (the reference for the 2D and 3D paths).
    #[cfg(test)]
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

    /// `A + ε diag(A)`: every diagonal entry scaled by `1 + eps`.
    pub fn with_diagonal_shift(&self, eps: f64) -> Stencil {
        let d = self.lat.dim;
        let ns = stencil_len(d);
        let center = ns / 2;
        let mut out = self.clone();
        for g in 0..self.lat.num_dofs() {
            let (n, r) = (g / d, g % d);
            out.blocks[((n * ns + center) * d + r) * d + r] *= 1.0 + eps;
        }
        out
    }

    /// Lower-triangle triplets of the whole pattern (structural zeros included, so the pattern
    /// depends only on the lattice), with `dead` dofs replaced by identity rows.
    /// (Used by [`crate::fea::direct::DirectSolver`] to build the sparse matrix.)
    pub(crate) fn lower_triplets(&self, dead: &[bool]) -> Vec<Triplet<usize, usize, f64>> {
        let mut t = Vec::new();
        self.for_each_lower(dead, |row, col, v| t.push(Triplet::new(row, col, v)));
        t
    }

    /// Call `f(row, col, value)` for every entry of [`Stencil::lower_triplets`], in its order;
    /// `false` when `dead` does not have one flag per dof (nothing is visited then).
    pub(crate) fn for_each_lower(
        &self,
        dead: &[bool],
        mut f: impl FnMut(usize, usize, f64),
    ) -> bool {
        let lat = self.lat;
        let d = lat.dim;
        if dead.len() != lat.num_dofs() {
            return false;
        }
        let ns = stencil_len(d);
        let nodes = lat.nodes_per_axis();
        let offs = neighbour_offsets(d);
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
                        f(row, col, v);
                    }
                }
            }
        }
        true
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

/// One node line of a 3D stencil product: `xl[oy + 3 oz]` the neighbouring lines of `x` (absent
/// outside the lattice), `bline` the line's blocks, `y` its values.
#[inline(always)]
fn stencil_line_3d(xl: &[Option<&[f64]>; 9], bline: &[f64], y: &mut [f64]) {
    let nx = y.len() / 3;
    for i in 0..nx {
        let blk = &bline[243 * i..243 * (i + 1)];
        let lo = usize::from(i == 0);
        let hi = if i + 1 == nx { 2 } else { 3 };
        let mut acc = [0.0; 3];
        for (t, xr) in xl.iter().enumerate() {
            let Some(xr) = xr else { continue };
            for ox in lo..hi {
                let m = i + ox - 1;
                let b = &blk[9 * (ox + 3 * t)..9 * (ox + 3 * t) + 9];
                let xm = &xr[3 * m..3 * m + 3];
                for (rr, a) in acc.iter_mut().enumerate() {
                    *a += b[3 * rr] * xm[0] + b[3 * rr + 1] * xm[1] + b[3 * rr + 2] * xm[2];
                }
            }
        }
        y[3 * i..3 * i + 3].copy_from_slice(&acc);
    }
}

/// [`stencil_line_3d`] compiled for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn stencil_line_3d_avx2(xl: &[Option<&[f64]>; 9], bline: &[f64], y: &mut [f64]) {
    stencil_line_3d(xl, bline, y);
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

/// The stencil index of neighbour offset `o`.
#[inline]
pub(super) fn stencil_index(o: [isize; 3], dim: usize) -> usize {
    let i = (o[0] + 1) + 3 * (o[1] + 1);
    (if dim == 3 { i + 9 * (o[2] + 1) } else { i }) as usize
}

/// The node at offset `o` from node coordinates `c`, if it lies in the lattice.
#[inline]
pub(super) fn shift(
    c: [usize; 3],
    o: [isize; 3],
    nodes: [usize; 3],
    lat: &Lattice,
) -> Option<usize> {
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

/// Scatter per-element matrices into a stencil, in parallel over slabs of one parity at a time.
/// `f(elem_coords, out)` writes the element's `ndof × ndof` matrix (local binary order) into `out`.
pub fn assemble_elements<F>(lat: Lattice, f: F) -> Stencil
where
    F: Fn([usize; 3], &mut [f64]) + Sync,
{
    let mut st = Stencil::zeros(lat);
    assemble_elements_into(&mut st, f);
    st
}

/// [`assemble_elements`] into an existing stencil (its blocks are overwritten).
pub fn assemble_elements_into<F>(st: &mut Stencil, f: F)
where
    F: Fn([usize; 3], &mut [f64]) + Sync,
{
    st.blocks.par_iter_mut().for_each(|v| *v = 0.0);
    if st.lat.dim == 2 {
        assemble_elements_dim::<2, 4, 8, F>(st, f)
    } else {
        assemble_elements_dim::<3, 8, 24, F>(st, f)
    }
}

/// [`assemble_elements`] for dimension `D` with `NN` nodes and `NE` dofs per element.
fn assemble_elements_dim<const D: usize, const NN: usize, const NE: usize, F>(
    st: &mut Stencil,
    f: F,
) where
    F: Fn([usize; 3], &mut [f64]) + Sync,
{
    let lat = st.lat;
    let bs = stencil_len(D) * D * D;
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
}

/// Blocks per node of a [`HalfStencil`]: the node itself and its 13 neighbours later in node
/// order (stencil indices 13 to 26).
pub const HALF_BLOCKS: usize = 14;

/// Zeros after the last block of a [`HalfStencil`], so that a block's last row can be read as
/// four values.
const HALF_PAD: usize = 4;

/// A symmetric 3D stencil operator in compact storage: per node, in single precision, the
/// `3 × 3` blocks of its own offset and of the 13 offsets `o` with stencil index above 13
/// (later nodes); the block of `-o` at node `n + o` is the transpose of the block of `o` at `n`.
/// A quarter of a [`Stencil`]'s memory, for the large coarse levels of the multigrid hierarchy
/// (a preconditioner: the single-precision rounding of its entries, exactly symmetric, changes
/// the V-cycle by about 1e-7 relative).
#[derive(Clone, Debug)]
pub struct HalfStencil {
    /// The lattice (3D).
    pub lat: Lattice,
    /// Blocks, `num_nodes × 14 × 9` (then a few zeros).
    pub blocks: Vec<f32>,
}

impl HalfStencil {
    /// A zero operator on `lat` (3D).
    pub fn zeros(lat: Lattice) -> Self {
        debug_assert_eq!(lat.dim, 3);
        Self {
            lat,
            blocks: vec![0.0; lat.num_nodes() * HALF_BLOCKS * 9 + HALF_PAD],
        }
    }

    /// The diagonal.
    pub fn diagonal(&self) -> Vec<f64> {
        let mut d = vec![0.0; self.lat.num_dofs()];
        d.par_chunks_mut(3)
            .zip(self.blocks.par_chunks(HALF_BLOCKS * 9))
            .for_each(|(dn, b)| {
                for r in 0..3 {
                    dn[r] = f64::from(b[4 * r]);
                }
            });
        d
    }

    /// `y = A x`, in parallel over node lines: per node line, its own blocks against the node
    /// lines at the 14 forward offsets, and the transposed blocks of the node lines at the 13
    /// backward offsets.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.apply_with(crate::fea::operator::has_avx2_fma(), x, y);
    }

    /// [`HalfStencil::apply`] with the AVX2 + FMA kernel when `fast` (which must come from
    /// `has_avx2_fma`).
    fn apply_with(&self, fast: bool, x: &[f64], y: &mut [f64]) {
        let nodes = self.lat.nodes_per_axis();
        let (nx, ny, nz) = (nodes[0], nodes[1], nodes[2]);
        let (line, lines) = (3 * nx, ny * nz);
        let bline = HALF_BLOCKS * 9 * nx;
        let lpt = crate::fea::operator::rows_per_task(lines, 243 * nx);
        let offs = neighbour_offsets(3);
        y.par_chunks_mut(line * lpt)
            .enumerate()
            .for_each(|(c, ys)| {
                for (r, yline) in ys.chunks_exact_mut(line).enumerate() {
                    let l = c * lpt + r;
                    let (j, k) = (l % ny, l / ny);
                    // Per forward offset f (stencil index 13 + f): the x line and the block line
                    // of the forward neighbour line, and those of the backward one.
                    let mut fwd: [Option<&[f64]>; HALF_BLOCKS] = [None; HALF_BLOCKS];
                    let mut bwd: [Option<(&[f64], &[f32])>; HALF_BLOCKS] = [None; HALF_BLOCKS];
                    for f in 0..HALF_BLOCKS {
                        let o = offs[13 + f];
                        let at = |sy: isize, sz: isize| {
                            let (jj, kk) = (j as isize + sy * o[1], k as isize + sz * o[2]);
                            (jj >= 0 && kk >= 0 && (jj as usize) < ny && (kk as usize) < nz)
                                .then(|| jj as usize + ny * kk as usize)
                        };
                        if let Some(m) = at(1, 1) {
                            fwd[f] = Some(&x[m * line..(m + 1) * line]);
                        }
                        if f > 0
                            && let Some(m) = at(-1, -1)
                        {
                            bwd[f] = Some((
                                &x[m * line..(m + 1) * line],
                                &self.blocks[m * bline..(m + 1) * bline + HALF_PAD],
                            ));
                        }
                    }
                    let own = &self.blocks[l * bline..(l + 1) * bline + HALF_PAD];
                    #[cfg(target_arch = "x86_64")]
                    if fast {
                        // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2_fma`).
                        unsafe { half_line_avx2(&offs, own, &fwd, &bwd, yline) };
                        continue;
                    }
                    let _ = fast;
                    half_line(&offs, own, &fwd, &bwd, yline);
                }
            });
    }

    /// The full stencil with the same entries (for tests and the coarsest level's factor).
    pub fn to_full(&self) -> Stencil {
        let lat = self.lat;
        let mut st = Stencil::zeros(lat);
        let offs = neighbour_offsets(3);
        let nodes = lat.nodes_per_axis();
        for n in 0..lat.num_nodes() {
            let c = lat.node_coords(n);
            for f in 0..HALF_BLOCKS {
                let Some(m) = shift(c, offs[13 + f], nodes, &lat) else {
                    continue;
                };
                let b = &self.blocks[(n * HALF_BLOCKS + f) * 9..][..9];
                for r in 0..3 {
                    for q in 0..3 {
                        let v = f64::from(b[3 * r + q]);
                        st.blocks[(n * 27 + 13 + f) * 9 + 3 * r + q] = v;
                        st.blocks[(m * 27 + 13 - f) * 9 + 3 * q + r] = v;
                    }
                }
            }
        }
        st
    }
}

/// One node line of [`HalfStencil::apply`]: `own` the line's blocks, `fwd[f]` the x line at
/// forward offset `f`, `bwd[f]` the x line and blocks at backward offset `f` (absent outside
/// the lattice; blocks towards absent nodes are zero).
#[inline(always)]
fn half_line(
    offs: &[[isize; 3]],
    own: &[f32],
    fwd: &[Option<&[f64]>; HALF_BLOCKS],
    bwd: &[Option<(&[f64], &[f32])>; HALF_BLOCKS],
    y: &mut [f64],
) {
    let nx = y.len() / 3;
    for i in 0..nx {
        let mut acc = [0.0f64; 3];
        for f in 0..HALF_BLOCKS {
            let ox = offs[13 + f][0];
            if let Some(xr) = fwd[f] {
                let m = i as isize + ox;
                if m >= 0 && (m as usize) < nx {
                    let m = m as usize;
                    let b = &own[(i * HALF_BLOCKS + f) * 9..][..9];
                    let xm = &xr[3 * m..3 * m + 3];
                    for (rr, a) in acc.iter_mut().enumerate() {
                        *a += f64::from(b[3 * rr]) * xm[0]
                            + f64::from(b[3 * rr + 1]) * xm[1]
                            + f64::from(b[3 * rr + 2]) * xm[2];
                    }
                }
            }
            if let Some((xr, br)) = bwd[f] {
                let m = i as isize - ox;
                if m >= 0 && (m as usize) < nx {
                    let m = m as usize;
                    let b = &br[(m * HALF_BLOCKS + f) * 9..][..9];
                    let xm = &xr[3 * m..3 * m + 3];
                    for (rr, a) in acc.iter_mut().enumerate() {
                        *a += f64::from(b[rr]) * xm[0]
                            + f64::from(b[3 + rr]) * xm[1]
                            + f64::from(b[6 + rr]) * xm[2];
                    }
                }
            }
        }
        y[3 * i..3 * i + 3].copy_from_slice(&acc);
    }
}

/// [`half_line`] with AVX2 + FMA: a block's rows are read as four single-precision values
/// (the fourth belongs to the next row or block, or the padding) and widened. Forward blocks
/// multiply `x` row by row into three accumulators (one per output row, summed across lanes
/// once per node); backward blocks, transposed, take each row times one broadcast value of `x`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn half_line_avx2(
    offs: &[[isize; 3]],
    own: &[f32],
    fwd: &[Option<&[f64]>; HALF_BLOCKS],
    bwd: &[Option<(&[f64], &[f32])>; HALF_BLOCKS],
    y: &mut [f64],
) {
    use std::arch::x86_64::*;
    let nx = y.len() / 3;
    let bl = HALF_BLOCKS * 9;
    // Rows are read as [b0, b1, b2, next]: every block line carries HALF_PAD values more.
    assert!(own.len() >= bl * nx + HALF_PAD);
    assert!(fwd.iter().flatten().all(|x| x.len() >= 3 * nx));
    assert!(
        bwd.iter()
            .flatten()
            .all(|(x, b)| x.len() >= 3 * nx && b.len() >= bl * nx + HALF_PAD)
    );
    // SAFETY (all intrinsics): AVX2 and FMA are enabled; every read lies in the slices by the
    // assertions above (node indices are checked against nx before each access).
    unsafe {
        let row = |p: *const f32| _mm256_cvtps_pd(_mm_loadu_ps(p));
        // [x0, x1, x2, 0]: the zero lane keeps the accumulators' fourth lanes zero.
        let xv = |p: *const f64| {
            _mm256_insertf128_pd::<1>(
                _mm256_castpd128_pd256(_mm_loadu_pd(p)),
                _mm_load_sd(p.add(2)),
            )
        };
        for i in 0..nx {
            let zero = _mm256_setzero_pd();
            let (mut p0, mut p1, mut p2, mut acc) = (zero, zero, zero, zero);
            for f in 0..HALF_BLOCKS {
                let ox = offs[13 + f][0];
                if let Some(xr) = fwd[f] {
                    let m = i as isize + ox;
                    if m >= 0 && (m as usize) < nx {
                        let b = own.as_ptr().add((i * HALF_BLOCKS + f) * 9);
                        let x = xv(xr.as_ptr().add(3 * m as usize));
                        p0 = _mm256_fmadd_pd(row(b), x, p0);
                        p1 = _mm256_fmadd_pd(row(b.add(3)), x, p1);
                        p2 = _mm256_fmadd_pd(row(b.add(6)), x, p2);
                    }
                }
                if let Some((xr, br)) = bwd[f] {
                    let m = i as isize - ox;
                    if m >= 0 && (m as usize) < nx {
                        let m = m as usize;
                        let b = br.as_ptr().add((m * HALF_BLOCKS + f) * 9);
                        let x = xr.as_ptr().add(3 * m);
                        acc = _mm256_fmadd_pd(row(b), _mm256_broadcast_sd(&*x), acc);
                        acc = _mm256_fmadd_pd(row(b.add(3)), _mm256_broadcast_sd(&*x.add(1)), acc);
                        acc = _mm256_fmadd_pd(row(b.add(6)), _mm256_broadcast_sd(&*x.add(2)), acc);
                    }
                }
            }
            // [p0·x, p1·x, p2·x, _] from the row accumulators.
            let h01 = _mm256_hadd_pd(p0, p1);
            let h2 = _mm256_hadd_pd(p2, p2);
            let lo = _mm256_permute2f128_pd::<0x20>(h01, h2);
            let hi = _mm256_permute2f128_pd::<0x31>(h01, h2);
            let v = _mm256_add_pd(_mm256_add_pd(lo, hi), acc);
            let yp = y.as_mut_ptr().add(3 * i);
            _mm_storeu_pd(yp, _mm256_castpd256_pd128(v));
            _mm_store_sd(yp.add(2), _mm256_extractf128_pd::<1>(v));
        }
    }
}

/// Scatter per-element matrices into a [`HalfStencil`] (its blocks are overwritten): as
/// [`assemble_elements_into`], keeping the blocks of the forward offsets only.
pub fn assemble_elements_half<F>(st: &mut HalfStencil, f: F)
where
    F: Fn([usize; 3], &mut [f64]) + Sync,
{
    const NN: usize = 8;
    const NE: usize = 24;
    st.blocks.par_iter_mut().for_each(|v| *v = 0.0);
    let lat = st.lat;
    let bs = HALF_BLOCKS * 9;
    let nodes = lat.nodes_per_axis();
    let layer_nodes = nodes[0] * nodes[1];
    let nslabs = lat.elems[2];
    let per_slab = lat.elems[0] * lat.elems[1];
    // Offset of the block of local node pair (a, b) in node a's row, for forward pairs.
    let mut pair_block = [[None; NN]; NN];
    for (a, row) in pair_block.iter_mut().enumerate() {
        for (b, p) in row.iter_mut().enumerate() {
            let o = [0, 1, 2].map(|x| corner_bit(b, x) as isize - corner_bit(a, x) as isize);
            let idx = stencil_index(o, 3);
            *p = (idx >= 13).then(|| (idx - 13) * 9);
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
                    let (i, j, k) = (q % ex, q / ex, s);
                    let flat = ke.as_flattened_mut();
                    flat.fill(0.0);
                    f([i, j, k], flat);
                    let en = lat.elem_nodes(i, j, k);
                    for a in 0..NN {
                        let row = &mut chunk[(en[a] - base) * bs..][..bs];
                        for b in 0..NN {
                            let Some(pb) = pair_block[a][b] else {
                                continue;
                            };
                            let blk = &mut row[pb..][..9];
                            for r in 0..3 {
                                for c in 0..3 {
                                    // Summed in double precision per element, rounded once
                                    // per element into the block.
                                    blk[r * 3 + c] = (f64::from(blk[r * 3 + c])
                                        + ke[3 * a + r][3 * b + c])
                                        as f32;
                                }
                            }
                        }
                    }
                }
            });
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

    /// The 2D stencil product agrees with the dimension-generic one.
    #[test]
    fn planar_stencil_product_matches_the_generic_one() {
        for elems in [[7, 5, 1], [1, 1, 1], [6, 1, 1], [1, 4, 1], [12, 9, 1]] {
            let fine = Lattice::new(2, elems);
            let nf = fine.num_dofs();
            let x: Vec<f64> = (0..nf).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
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
        }
    }

    /// The compact single-precision stencil assembles the same operator as the full one (to
    /// single-precision rounding) and its product agrees with the full stencil of its own entries.
    #[test]
    fn half_stencil_matches_the_full_one() {
        for elems in [
            [4, 3, 2],
            [1, 1, 1],
            [5, 1, 1],
            [1, 4, 1],
            [1, 1, 3],
            [9, 6, 7],
        ] {
            let lat = Lattice::new(3, elems);
            let n = lat.num_dofs();
            // A symmetric element matrix per element.
            let elem = |[i, j, k]: [usize; 3], out: &mut [f64]| {
                let e = (i + 3 * j + 7 * k) as f64;
                for r in 0..24 {
                    for c in 0..24 {
                        let (a, b) = (r.min(c), r.max(c));
                        out[r * 24 + c] = ((a * 31 + b * 17) % 23) as f64 / 7.0 - 1.0 + 0.01 * e;
                    }
                }
            };
            let full = assemble_elements(lat, elem);
            let mut half = HalfStencil::zeros(lat);
            assemble_elements_half(&mut half, elem);
            let scale = full.blocks.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let back = half.to_full();
            for (a, b) in full.blocks.iter().zip(&back.blocks) {
                assert!((a - b).abs() <= 1e-6 * scale, "{elems:?}: {a} vs {b}");
            }
            let x: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
            let (mut y0, mut y1) = (vec![0.0; n], vec![1.0; n]);
            back.apply(&x, &mut y0);
            half.apply(&x, &mut y1);
            let mut y2 = vec![1.0; n];
            half.apply_with(false, &x, &mut y2);
            for (a, b) in y1.iter().zip(&y2) {
                assert!(
                    (a - b).abs() <= 1e-12 * a.abs().max(1.0),
                    "{elems:?} (plain): {a} vs {b}"
                );
            }
            let norm = y0.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
            for (a, b) in y0.iter().zip(&y1) {
                assert!((a - b).abs() <= 1e-12 * norm, "{elems:?}: {a} vs {b}");
            }
            assert_eq!(half.diagonal(), back.diagonal(), "{elems:?}: diagonal");
        }
    }

    /// The 3D node-line stencil product agrees with the dimension-generic one, on lattices one
    /// node line wide along each axis too.
    #[test]
    fn spatial_stencil_product_matches_the_generic_one() {
        for elems in [
            [4, 3, 2],
            [1, 1, 1],
            [5, 1, 1],
            [1, 4, 1],
            [1, 1, 3],
            [9, 6, 7],
        ] {
            let lat = Lattice::new(3, elems);
            let n = lat.num_dofs();
            let x: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
            let mut st = Stencil::zeros(lat);
            for (i, b) in st.blocks.iter_mut().enumerate() {
                *b = ((i * 31) % 19) as f64 - 9.0;
            }
            let offs = neighbour_offsets(3);
            for m in 0..lat.num_nodes() {
                for (oi, o) in offs.iter().enumerate() {
                    if shift(lat.node_coords(m), *o, lat.nodes_per_axis(), &lat).is_none() {
                        st.blocks[(m * 27 + oi) * 9..(m * 27 + oi + 1) * 9].fill(0.0);
                    }
                }
            }
            let (mut y0, mut y1) = (vec![0.0; n], vec![1.0; n]);
            st.apply_generic(&x, &mut y0);
            st.apply_3d(&x, &mut y1);
            let norm = y0.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
            for (a, b) in y0.iter().zip(&y1) {
                assert!((a - b).abs() <= 1e-12 * norm, "{elems:?}: {a} vs {b}");
            }
        }
    }
}
