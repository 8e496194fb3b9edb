//! Matrix-free fine-level stiffness operator: `y = K(s) x` element by element over the grid, in parallel.
//!
//! Every element shares one stiffness matrix scaled by its element scale `s_e`. The product
//! gathers: in 2D each node row takes the element rows below and above it, in 3D each node
//! line (fixed y and z) takes the four element rows around it, each contributing the rows of the
//! element matrix that belong to the line's two nodes, so every value of `y` is written once,
//! by one task, with neither scatter conflicts nor a zero fill, and the work per node line is
//! the same everywhere (good balance on any grid). Where the CPU has AVX-512 the 3D line kernel
//! runs across elements instead of matrix rows (eight consecutive elements per register, the
//! element matrix entries as broadcast operands, the node lines de-interleaved per task). The
//! generic element-by-element scatter ([`for_each_element_scatter`], slabs of alternating
//! parity) is their tested reference.
//! Fixed dofs act as identity rows and columns.

use rayon::prelude::*;

use crate::fea::lattice::Lattice;

/// The fine-level operator: lattice, shared element matrix, element scales and fixed dofs.
#[derive(Clone, Copy)]
pub struct FineOperator<'a> {
    /// The element lattice.
    pub lat: Lattice,
    /// Solid element stiffness, row-major `ndof × ndof`.
    pub ke: &'a [f64],
    /// Per-element stiffness scale.
    pub scale: &'a [f64],
    /// Fixed dof indices (identity rows).
    pub fixed: &'a [usize],
}

impl FineOperator<'_> {
    /// `y = K x` with identity rows at fixed dofs. `x` must be zero at fixed dofs except where an
    /// identity action is intended.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.apply_free(x, y);
        for &d in self.fixed {
            y[d] = x[d];
        }
    }

    /// `y = K x` with no boundary conditions applied (used for reaction forces).
    pub fn apply_free(&self, x: &[f64], y: &mut [f64]) {
        if self.lat.dim == 2 {
            apply_q4(self.lat, self.ke, self.scale, x, y);
        } else {
            apply_h8(self.lat, self.ke, self.scale, x, y);
        }
    }

    /// The diagonal of `K` with fixed dofs set to 1.
    pub fn diagonal(&self) -> Vec<f64> {
        let mut d = vec![0.0; self.lat.num_dofs()];
        let ndof = self.lat.dim << self.lat.dim;
        let diag: Vec<f64> = (0..ndof).map(|r| self.ke[r * ndof + r]).collect();
        if self.lat.dim == 2 {
            diagonal_q4(self.lat, &diag, self.scale, &mut d);
        } else {
            for_each_element_scatter(self.lat, self.lat.dim, &mut d, |e, _nodes, out| {
                for (o, k) in out.iter_mut().zip(&diag) {
                    *o = self.scale[e] * k;
                }
            });
        }
        for &f in self.fixed {
            d[f] = 1.0;
        }
        d
    }
}

/// Node rows per parallel task for 2D kernels over `rows` node rows costing about `row_cost`
/// value operations each: a few tasks per thread, but none so small that the split costs more
/// than it saves.
pub(crate) fn rows_per_task(rows: usize, row_cost: usize) -> usize {
    const MIN_TASK: usize = 16 * 1024;
    rows.div_ceil(4 * rayon::current_num_threads())
        .max(MIN_TASK.div_ceil(row_cost.max(1)))
        .max(1)
}

/// The Q4 element matrix split by node row: `bottom[c][r] = K[r][c]` and `top[c][r] = K[4 + r][c]`
/// (rows of the element's lower and upper node pairs, by column).
struct Q4Halves {
    bottom: [[f64; 4]; 8],
    top: [[f64; 4]; 8],
}

impl Q4Halves {
    fn new(ke: &[f64]) -> Self {
        let mut h = Self {
            bottom: [[0.0; 4]; 8],
            top: [[0.0; 4]; 8],
        };
        for c in 0..8 {
            for r in 0..4 {
                h.bottom[c][r] = ke[r * 8 + c];
                h.top[c][r] = ke[(4 + r) * 8 + c];
            }
        }
        h
    }
}

/// `y = K x` for Q4 elements, node row by node row: node row `j` adds the upper halves of the
/// element row below it and the lower halves of the element row above it, so every value of `y`
/// is written once, with neither scatter conflicts nor a zero fill.
fn apply_q4(lat: Lattice, ke: &[f64], scale: &[f64], x: &[f64], y: &mut [f64]) {
    apply_q4_with(has_avx2_fma(), lat, ke, scale, x, y);
}

/// [`apply_q4`] with the AVX2 + FMA kernel when `fast` (which must come from [`has_avx2_fma`]).
fn apply_q4_with(fast: bool, lat: Lattice, ke: &[f64], scale: &[f64], x: &[f64], y: &mut [f64]) {
    let k = Q4Halves::new(ke);
    let [nex, ney, _] = lat.elems;
    let row = 2 * (nex + 1);
    // Per node row: two element rows of 4 × 8 products per element.
    let rpt = rows_per_task(ney + 1, 64 * nex);
    y.par_chunks_mut(row * rpt).enumerate().for_each(|(c, ys)| {
        for (r, yrow) in ys.chunks_exact_mut(row).enumerate() {
            let j = c * rpt + r;
            // Element row j - 1 (this node row is its top) and element row j (its bottom):
            // two node rows of x and one row of scales each.
            let below = (j >= 1).then(|| {
                (
                    &x[(j - 1) * row..(j + 1) * row],
                    &scale[(j - 1) * nex..j * nex],
                )
            });
            let above =
                (j < ney).then(|| (&x[j * row..(j + 2) * row], &scale[j * nex..(j + 1) * nex]));
            #[cfg(target_arch = "x86_64")]
            if fast {
                // SAFETY: the CPU supports AVX2 and FMA (checked at run time by `has_avx2_fma`).
                unsafe { q4_row_avx2_dispatch(&k, below, above, yrow) };
                continue;
            }
            let _ = fast;
            q4_row_plain(&k, below, above, yrow);
        }
    });
}

/// The H8 element matrix by node line: `quarter[q][c]` holds, for column `c`, the rows of the
/// element's two nodes on line `q = by + 2 bz` (local nodes `2q`, `2q + 1`: six dofs, padded to
/// eight lanes).
struct H8Quarters {
    quarter: [[[f64; 8]; 24]; 4],
}

impl H8Quarters {
    fn new(ke: &[f64]) -> Self {
        let mut h = Self {
            quarter: [[[0.0; 8]; 24]; 4],
        };
        for (q, quarter) in h.quarter.iter_mut().enumerate() {
            for (c, col) in quarter.iter_mut().enumerate() {
                for (r, v) in col.iter_mut().take(6).enumerate() {
                    *v = ke[(6 * q + r) * 24 + c];
                }
            }
        }
        h
    }
}

/// `y = K x` for H8 elements, node line by node line (see the module doc): line `(j, k)` adds,
/// for each of the (up to) four element rows `(j − by, k − bz)` around it, the quarter `by + 2 bz`
/// of every element's product. The element's 24 dofs are four runs of six contiguous values of
/// `x`, one per node line of the element row.
fn apply_h8(lat: Lattice, ke: &[f64], scale: &[f64], x: &[f64], y: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        apply_h8_wide(lat, ke, scale, x, y);
        return;
    }
    apply_h8_with(has_avx2_fma(), lat, ke, scale, x, y);
}

/// Lanes of the element-parallel H8 kernel: eight consecutive elements of a row.
const WIDE: usize = 8;

/// The H8 element matrix for the element-parallel kernel: `k[q][c][r] = K[6q + r][c]`, the rows
/// of the element's two nodes on node line `q` (see [`H8Quarters`]), by column.
struct H8Rows {
    k: [[[f64; 6]; 24]; 4],
}

impl H8Rows {
    fn new(ke: &[f64]) -> Self {
        let mut h = Self {
            k: [[[0.0; 6]; 24]; 4],
        };
        for (q, kq) in h.k.iter_mut().enumerate() {
            for (c, col) in kq.iter_mut().enumerate() {
                for (r, v) in col.iter_mut().enumerate() {
                    *v = ke[(6 * q + r) * 24 + c];
                }
            }
        }
        h
    }
}

/// Per-task scratch of the element-parallel H8 kernel: the node lines of `x` around the current
/// output line, de-interleaved (`3` component runs of `plen` values each, zero-padded), in nine
/// slots chosen by the line's `(j mod 3, k mod 3)` so that the next output line along y reuses
/// six of them; and the zero-padded scales of the (up to four) element rows of the line.
struct WideScratch {
    plen: usize,
    lines: Vec<f64>,
    tags: [usize; 9],
    scales: Vec<f64>,
}

impl WideScratch {
    fn new(nnx: usize) -> Self {
        let plen = nnx.div_ceil(WIDE) * WIDE + WIDE;
        Self {
            plen,
            lines: vec![0.0; 9 * 3 * plen],
            tags: [usize::MAX; 9],
            scales: vec![0.0; 4 * plen],
        }
    }

    /// The slot holding node line `(j, k)` (index `id`) of `x`, de-interleaving it on a miss.
    fn line(&mut self, x: &[f64], line: usize, j: usize, k: usize, id: usize) -> usize {
        let slot = j % 3 + 3 * (k % 3);
        if self.tags[slot] != id {
            let xl = &x[id * line..(id + 1) * line];
            let dst = &mut self.lines[slot * 3 * self.plen..(slot + 1) * 3 * self.plen];
            let (d0, rest) = dst.split_at_mut(self.plen);
            let (d1, d2) = rest.split_at_mut(self.plen);
            for (i, v) in xl.chunks_exact(3).enumerate() {
                d0[i] = v[0];
                d1[i] = v[1];
                d2[i] = v[2];
            }
            self.tags[slot] = id;
        }
        slot
    }
}

/// `y = K x` for H8 elements, node line by node line as [`apply_h8_with`], but vectorised across
/// elements instead of matrix rows: eight consecutive elements of a row share every operation
/// (AVX-512 lanes), the element's 24 values coming from de-interleaved copies of the node lines
/// (contiguous loads), so no lane is padding and the matrix entries are broadcast operands.
#[cfg(target_arch = "x86_64")]
fn apply_h8_wide(lat: Lattice, ke: &[f64], scale: &[f64], x: &[f64], y: &mut [f64]) {
    let k = H8Rows::new(ke);
    let [nex, ney, nez] = lat.elems;
    let (nnx, nny) = (nex + 1, ney + 1);
    let line = 3 * nnx;
    let lines = nny * (nez + 1);
    let lpt = rows_per_task(lines, 4 * 192 * nex);
    y.par_chunks_mut(line * lpt)
        .enumerate()
        .for_each(|(c, ys)| {
            let mut sc = WideScratch::new(nnx);
            for (r, yline) in ys.chunks_exact_mut(line).enumerate() {
                let l = c * lpt + r;
                let (jn, kn) = (l % nny, l / nny);
                let mut quarters = [(0usize, [0usize; 4]); 4];
                let mut nq = 0;
                for q in 0..4 {
                    let (by, bz) = (q & 1, q >> 1);
                    let (Some(je), Some(ke)) = (jn.checked_sub(by), kn.checked_sub(bz)) else {
                        continue;
                    };
                    if je >= ney || ke >= nez {
                        continue;
                    }
                    let mut slots = [0usize; 4];
                    for (t, slot) in slots.iter_mut().enumerate() {
                        let (j, kk) = (je + (t & 1), ke + (t >> 1));
                        *slot = sc.line(x, line, j, kk, j + nny * kk);
                    }
                    let s = &scale[(je + ney * ke) * nex..(je + 1 + ney * ke) * nex];
                    sc.scales[q * sc.plen..q * sc.plen + nex].copy_from_slice(s);
                    quarters[nq] = (q, slots);
                    nq += 1;
                }
                // SAFETY: the CPU supports AVX-512F (checked by the caller via `has_avx512`).
                unsafe { h8_line_avx512(&k, &quarters[..nq], &sc, yline) };
            }
        });
}

/// One output node line of [`apply_h8_wide`]: for each run of eight elements, the six rows of
/// each quarter (the line's two nodes per element) accumulate over the 24 columns, are scaled by
/// the element scales, and the right node's values move one lane up (carried across runs) to
/// join the left node's.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn h8_line_avx512(
    k: &H8Rows,
    quarters: &[(usize, [usize; 4])],
    sc: &WideScratch,
    yline: &mut [f64],
) {
    use std::arch::x86_64::*;
    let nnx = yline.len() / 3;
    let plen = sc.plen;
    let chunks = nnx.div_ceil(WIDE);
    // Loads reach index (chunks - 1) * 8 + 1 + 7 = 8 chunks < plen of each component run.
    assert!(sc.lines.len() == 27 * plen && sc.scales.len() == 4 * plen && chunks * WIDE < plen);
    assert!(
        quarters
            .iter()
            .all(|(q, s)| *q < 4 && s.iter().all(|&t| t < 9))
    );
    let lp = sc.lines.as_ptr();
    let sp = sc.scales.as_ptr();
    // SAFETY (all intrinsics): AVX-512F is enabled; every load lies in the buffers by the
    // assertions above, and every store goes to a local array.
    unsafe {
        let zero = _mm512_setzero_pd();
        let mut prev = [zero; 3];
        let mut out = [[0.0f64; WIDE]; 3];
        for ch in 0..chunks {
            let i0 = ch * WIDE;
            let mut w0 = [zero; 3];
            let mut w1 = [zero; 3];
            for &(q, slots) in quarters {
                let kq = &k.k[q];
                // Two accumulator sets (even and odd node lines of the element) halve the FMA
                // dependency chains; the macro keeps every index constant (registers, no spill).
                let mut a0 = [zero; 6];
                let mut a1 = [zero; 6];
                macro_rules! node_line {
                    ($acc:ident, $t:expr) => {
                        let base = lp.add(slots[$t] * 3 * plen + i0);
                        for bx in 0..2 {
                            for comp in 0..3 {
                                let u = _mm512_loadu_pd(base.add(comp * plen + bx));
                                let col = &kq[6 * $t + 3 * bx + comp];
                                for r in 0..6 {
                                    $acc[r] = _mm512_fmadd_pd(_mm512_set1_pd(col[r]), u, $acc[r]);
                                }
                            }
                        }
                    };
                }
                node_line!(a0, 0);
                node_line!(a1, 1);
                node_line!(a0, 2);
                node_line!(a1, 3);
                let a = [a0, a1];
                let s = _mm512_loadu_pd(sp.add(q * plen + i0));
                for comp in 0..3 {
                    let lo = _mm512_add_pd(a[0][comp], a[1][comp]);
                    let hi = _mm512_add_pd(a[0][3 + comp], a[1][3 + comp]);
                    w0[comp] = _mm512_fmadd_pd(s, lo, w0[comp]);
                    w1[comp] = _mm512_fmadd_pd(s, hi, w1[comp]);
                }
            }
            for comp in 0..3 {
                // Lane 0 takes the previous run's last right-node value, lane j the right-node
                // value of element j - 1.
                let sh = _mm512_castsi512_pd(_mm512_alignr_epi64::<7>(
                    _mm512_castpd_si512(w1[comp]),
                    _mm512_castpd_si512(prev[comp]),
                ));
                prev[comp] = w1[comp];
                _mm512_storeu_pd(out[comp].as_mut_ptr(), _mm512_add_pd(w0[comp], sh));
            }
            let n = (nnx - i0).min(WIDE);
            for (i, yv) in yline[3 * i0..3 * (i0 + n)].chunks_exact_mut(3).enumerate() {
                yv[0] = out[0][i];
                yv[1] = out[1][i];
                yv[2] = out[2][i];
            }
        }
    }
}

/// Whether the AVX-512F element-parallel kernels can run on this CPU.
pub(crate) fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`apply_h8`] with the AVX2 + FMA build of the kernel when `fast` (which must come from
/// [`has_avx2_fma`]).
fn apply_h8_with(fast: bool, lat: Lattice, ke: &[f64], scale: &[f64], x: &[f64], y: &mut [f64]) {
    let k = H8Quarters::new(ke);
    let [nex, ney, nez] = lat.elems;
    let (line, nny) = (3 * (nex + 1), ney + 1);
    let lines = nny * (nez + 1);
    // Per node line: up to four element rows of 8 × 24 products per element.
    let lpt = rows_per_task(lines, 4 * 192 * nex);
    y.par_chunks_mut(line * lpt)
        .enumerate()
        .for_each(|(c, ys)| {
            for (r, yline) in ys.chunks_exact_mut(line).enumerate() {
                let l = c * lpt + r;
                let (jn, kn) = (l % nny, l / nny);
                yline.fill(0.0);
                for (q, quarter) in k.quarter.iter().enumerate() {
                    let (by, bz) = (q & 1, q >> 1);
                    let (Some(je), Some(ke)) = (jn.checked_sub(by), kn.checked_sub(bz)) else {
                        continue;
                    };
                    if je >= ney || ke >= nez {
                        continue;
                    }
                    let xl = |dy: usize, dz: usize| {
                        let n = je + dy + nny * (ke + dz);
                        &x[n * line..(n + 1) * line]
                    };
                    let xs = [xl(0, 0), xl(1, 0), xl(0, 1), xl(1, 1)];
                    let s = &scale[(je + ney * ke) * nex..(je + 1 + ney * ke) * nex];
                    #[cfg(target_arch = "x86_64")]
                    if fast {
                        // SAFETY: the CPU supports AVX2 and FMA (checked at run time by `has_avx2_fma`).
                        unsafe { h8_pass_avx2(quarter, &xs, s, yline) };
                        continue;
                    }
                    let _ = fast;
                    h8_pass(quarter, &xs, s, yline);
                }
            }
        });
}

/// One element row's contribution to a node line: `y[3i .. 3i + 6] += s_i K_q u_i` for every
/// element `i` of the row, `u_i` its 24 dofs from the four node lines `xs`.
#[inline(always)]
fn h8_pass(kq: &[[f64; 8]; 24], xs: &[&[f64]; 4], s: &[f64], y: &mut [f64]) {
    for (i, &se) in s.iter().enumerate() {
        let mut acc = [0.0; 8];
        for (l, xl) in xs.iter().enumerate() {
            let u = &xl[3 * i..3 * i + 6];
            for (c, &uc) in u.iter().enumerate() {
                let col = &kq[6 * l + c];
                for r in 0..8 {
                    acc[r] += col[r] * uc;
                }
            }
        }
        for (yv, a) in y[3 * i..3 * i + 6].iter_mut().zip(&acc) {
            *yv += se * a;
        }
    }
}

/// [`h8_pass`] with AVX2 + FMA: per element, four independent accumulator pairs (one per node
/// line of the element, lanes 0–3 and 4–5 of the quarter's six rows), so that the FMA chains
/// are six deep instead of twenty-four.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn h8_pass_avx2(kq: &[[f64; 8]; 24], xs: &[&[f64]; 4], s: &[f64], y: &mut [f64]) {
    use std::arch::x86_64::*;
    let n = s.len();
    // The unchecked accesses below stay inside these bounds: element i reads x[3i .. 3i + 6] of
    // each line and writes y[3i .. 3i + 6].
    assert!(xs.iter().all(|x| x.len() >= 3 * n + 3) && y.len() >= 3 * n + 3);
    let (yp, xp) = (y.as_mut_ptr(), xs.map(|x| x.as_ptr()));
    for (i, &se) in s.iter().enumerate() {
        // SAFETY: in bounds by the assertion above; every column holds eight values.
        unsafe {
            let mut lo = [_mm256_setzero_pd(); 4];
            let mut hi = [_mm_setzero_pd(); 4];
            for l in 0..4 {
                let u = xp[l].add(3 * i);
                for c in 0..6 {
                    let b = _mm256_broadcast_sd(&*u.add(c));
                    let col = kq[6 * l + c].as_ptr();
                    lo[l] = _mm256_fmadd_pd(_mm256_loadu_pd(col), b, lo[l]);
                    hi[l] =
                        _mm_fmadd_pd(_mm_loadu_pd(col.add(4)), _mm256_castpd256_pd128(b), hi[l]);
                }
            }
            let l4 = _mm256_add_pd(_mm256_add_pd(lo[0], lo[1]), _mm256_add_pd(lo[2], lo[3]));
            let h2 = _mm_add_pd(_mm_add_pd(hi[0], hi[1]), _mm_add_pd(hi[2], hi[3]));
            let yq = yp.add(3 * i);
            _mm256_storeu_pd(
                yq,
                _mm256_fmadd_pd(_mm256_set1_pd(se), l4, _mm256_loadu_pd(yq)),
            );
            let yh = yq.add(4);
            _mm_storeu_pd(yh, _mm_fmadd_pd(_mm_set1_pd(se), h2, _mm_loadu_pd(yh)));
        }
    }
}

/// Two node rows of `x` and the scales of the element row between them.
type ElementRow<'a> = Option<(&'a [f64], &'a [f64])>;

/// One node row of `y = K x` in plain code (see [`apply_q4`]).
fn q4_row_plain(k: &Q4Halves, below: ElementRow, above: ElementRow, yrow: &mut [f64]) {
    let nex = yrow.len() / 2 - 1;
    let half = |kh: &[[f64; 4]; 8], xs: &[f64], s: f64, i: usize, w: &mut [f64; 4]| {
        let row = xs.len() / 2;
        let mut a = [0.0; 4];
        for c in 0..4 {
            for r in 0..4 {
                a[r] += kh[c][r] * xs[2 * i + c] + kh[4 + c][r] * xs[row + 2 * i + c];
            }
        }
        for r in 0..4 {
            w[r] += s * a[r];
        }
    };
    let mut carry = [0.0; 2];
    for i in 0..nex {
        let mut w = [0.0; 4];
        if let Some((xs, s)) = below {
            half(&k.top, xs, s[i], i, &mut w);
        }
        if let Some((xs, s)) = above {
            half(&k.bottom, xs, s[i], i, &mut w);
        }
        yrow[2 * i] = carry[0] + w[0];
        yrow[2 * i + 1] = carry[1] + w[1];
        carry = [w[2], w[3]];
    }
    yrow[2 * nex] = carry[0];
    yrow[2 * nex + 1] = carry[1];
}

/// One node row of `y = K x` with AVX2 + FMA: one pass over the element row below (upper
/// halves), then one over the element row above (lower halves), so that each pass keeps its eight
/// matrix columns in registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn q4_row_avx2_dispatch(
    k: &Q4Halves,
    below: ElementRow,
    above: ElementRow,
    yrow: &mut [f64],
) {
    // SAFETY (all calls): the caller guarantees AVX2 + FMA.
    match (below, above) {
        (Some((xb, sb)), Some((xa, sa))) => unsafe {
            q4_pass_avx2::<false>(&k.top, xb, sb, yrow);
            q4_pass_avx2::<true>(&k.bottom, xa, sa, yrow);
        },
        (Some((xb, sb)), None) => unsafe { q4_pass_avx2::<false>(&k.top, xb, sb, yrow) },
        (None, Some((xa, sa))) => unsafe { q4_pass_avx2::<false>(&k.bottom, xa, sa, yrow) },
        (None, None) => yrow.fill(0.0),
    }
}

/// One element row's contribution to a node row (`y =` or, with `ACC`, `y +=`), AVX2 + FMA: a
/// 4-lane register holds one element's half-result (two nodes × two dofs); the right node's pair
/// carries over to the next element. `kh` is the 4 × 8 half by column, `xs` the element row's two
/// node rows of `x`, `s` its scales.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn q4_pass_avx2<const ACC: bool>(
    kh: &[[f64; 4]; 8],
    xs: &[f64],
    s: &[f64],
    yrow: &mut [f64],
) {
    use std::arch::x86_64::*;
    let row = yrow.len();
    let nex = row / 2 - 1;
    // The unchecked accesses below stay inside these bounds: element i reads x[2i .. 2i + 4] and
    // x[row + 2i .. row + 2i + 4] with 2i + 4 <= row, and writes y[2i .. 2i + 2].
    assert!(xs.len() == 2 * row && s.len() >= nex);
    let mut kc = [_mm256_setzero_pd(); 8];
    for c in 0..8 {
        // SAFETY: each column is 4 contiguous f64.
        kc[c] = unsafe { _mm256_loadu_pd(kh[c].as_ptr()) };
    }
    let mut carry = _mm_setzero_pd();
    let (xp, yp) = (xs.as_ptr(), yrow.as_mut_ptr());
    for (i, &se) in s[..nex].iter().enumerate() {
        // SAFETY: in bounds by the assertion above.
        unsafe {
            let p = xp.add(2 * i);
            let q = p.add(row);
            let mut a0 = _mm256_mul_pd(kc[0], _mm256_broadcast_sd(&*p));
            let mut a1 = _mm256_mul_pd(kc[4], _mm256_broadcast_sd(&*q));
            for c in 1..4 {
                a0 = _mm256_fmadd_pd(kc[c], _mm256_broadcast_sd(&*p.add(c)), a0);
                a1 = _mm256_fmadd_pd(kc[4 + c], _mm256_broadcast_sd(&*q.add(c)), a1);
            }
            let w = _mm256_mul_pd(_mm256_set1_pd(se), _mm256_add_pd(a0, a1));
            let mut v = _mm_add_pd(carry, _mm256_castpd256_pd128(w));
            if ACC {
                v = _mm_add_pd(v, _mm_loadu_pd(yp.add(2 * i)));
            }
            _mm_storeu_pd(yp.add(2 * i), v);
            carry = _mm256_extractf128_pd::<1>(w);
        }
    }
    // SAFETY: 2 nex + 2 == row.
    unsafe {
        let mut v = carry;
        if ACC {
            v = _mm_add_pd(v, _mm_loadu_pd(yp.add(2 * nex)));
        }
        _mm_storeu_pd(yp.add(2 * nex), v);
    }
}

/// The diagonal of the Q4 operator: node `(i, j)` sums `s_e K_ll` over the elements around it.
fn diagonal_q4(lat: Lattice, kdiag: &[f64], scale: &[f64], d: &mut [f64]) {
    let [nex, ney, _] = lat.elems;
    let row = 2 * (nex + 1);
    d.par_chunks_mut(row).enumerate().for_each(|(j, drow)| {
        for (i, dn) in drow.chunks_exact_mut(2).enumerate() {
            dn.fill(0.0);
            // Element (i - 1 + bx, j - 1 + by) sees this node as its local node (1 - bx) + 2 (1 - by).
            for by in 0..2 {
                for bx in 0..2 {
                    let (Some(ei), Some(ej)) = ((i + bx).checked_sub(1), (j + by).checked_sub(1))
                    else {
                        continue;
                    };
                    if ei >= nex || ej >= ney {
                        continue;
                    }
                    let l = (1 - bx) + 2 * (1 - by);
                    let s = scale[ei + nex * ej];
                    dn[0] += s * kdiag[2 * l];
                    dn[1] += s * kdiag[2 * l + 1];
                }
            }
        }
    });
}

/// Visit every element of `lat` in parallel and scatter-add the per-element vector that `f`
/// writes (length `dim * nodes_per_elem`, local dof order) into the global dof vector `y`.
/// `f(e, nodes, out)` gets the element's linear index and its global node indices.
pub fn for_each_element_scatter<F>(lat: Lattice, dim: usize, y: &mut [f64], f: F)
where
    F: Fn(usize, &[usize; 8], &mut [f64]) + Sync,
{
    let nn = lat.nodes_per_elem();
    let ax = lat.slab_axis();
    let nodes = lat.nodes_per_axis();
    let layer_nodes: usize = nodes[..ax].iter().product();
    let layer = layer_nodes * dim;
    let nslabs = lat.elems[ax];
    let per_slab: usize = lat.elems[..ax].iter().product();
    y.fill(0.0);
    for parity in 0..2 {
        let start = (parity * layer).min(y.len());
        y[start..]
            .par_chunks_mut(2 * layer)
            .enumerate()
            .for_each(|(m, chunk)| {
                let s = 2 * m + parity;
                if s >= nslabs {
                    return;
                }
                let base_node = s * layer_nodes;
                let mut out = [0.0; 24];
                for q in 0..per_slab {
                    let e = q + s * per_slab;
                    let [i, j, k] = lat.elem_coords(e);
                    let en = lat.elem_nodes(i, j, k);
                    f(e, &en, &mut out[..dim * nn]);
                    for (l, &n) in en.iter().enumerate().take(nn) {
                        let off = (n - base_node) * dim;
                        for a in 0..dim {
                            chunk[off + a] += out[dim * l + a];
                        }
                    }
                }
            });
    }
}

/// The generic element-by-element product, the reference of the node-row and node-line kernels.
#[cfg(test)]
fn apply_elements<const D: usize, const NE: usize>(
    lat: Lattice,
    ke: &[f64],
    scale: &[f64],
    x: &[f64],
    y: &mut [f64],
) {
    let mut k = [[0.0; NE]; NE];
    for (r, row) in k.iter_mut().enumerate() {
        row.copy_from_slice(&ke[r * NE..(r + 1) * NE]);
    }
    let nn = NE / D;
    let fast = has_avx2_fma();
    for_each_element_scatter(lat, D, y, |e, en, out| {
        let mut ue = [0.0; NE];
        for l in 0..nn {
            for a in 0..D {
                ue[D * l + a] = x[D * en[l] + a];
            }
        }
        let out: &mut [f64; NE] = match out.try_into() {
            Ok(o) => o,
            Err(_) => return,
        };
        #[cfg(target_arch = "x86_64")]
        if fast {
            // SAFETY: the CPU supports AVX2 and FMA (checked at run time by `has_avx2_fma`).
            unsafe { element_kernel_avx2(&k, &ue, scale[e], out) };
            return;
        }
        let _ = fast;
        element_kernel(&k, &ue, scale[e], out);
    });
}

/// `out += s * v`, with the AVX2 + FMA build when `fast` (which must come from [`has_avx2_fma`]).
pub(crate) fn scaled_add(fast: bool, out: &mut [f64], s: f64, v: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    if fast {
        // SAFETY: `fast` is only true when the CPU supports AVX2 and FMA.
        unsafe { scaled_add_avx2(out, s, v) };
        return;
    }
    let _ = fast;
    scaled_add_plain(out, s, v);
}

#[inline(always)]
fn scaled_add_plain(out: &mut [f64], s: f64, v: &[f64]) {
    for (o, x) in out.iter_mut().zip(v) {
        *o += s * x;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn scaled_add_avx2(out: &mut [f64], s: f64, v: &[f64]) {
    scaled_add_plain(out, s, v);
}

/// Whether the AVX2 + FMA kernels can run on this CPU.
pub(crate) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `out = s K ue` for a symmetric `K`: accumulate columns (an axpy per dof, which vectorises)
/// instead of row dot products (strict floating-point reductions do not).
#[cfg(test)]
#[inline(always)]
fn element_kernel<const NE: usize>(
    k: &[[f64; NE]; NE],
    ue: &[f64; NE],
    s: f64,
    out: &mut [f64; NE],
) {
    let mut acc = [0.0; NE];
    for c in 0..NE {
        let u = ue[c];
        let col = &k[c];
        for r in 0..NE {
            acc[r] += col[r] * u;
        }
    }
    for r in 0..NE {
        out[r] = s * acc[r];
    }
}

/// [`element_kernel`] compiled for AVX2 + FMA.
#[cfg(all(test, target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
unsafe fn element_kernel_avx2<const NE: usize>(
    k: &[[f64; NE]; NE],
    ue: &[f64; NE],
    s: f64,
    out: &mut [f64; NE],
) {
    element_kernel(k, ue, s, out);
}

/// Parallel dot product, with the same bits on every run and thread count.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    // The chunks' partial sums are added in chunk order: a parallel `sum` would associate
    // them as the threads happened to split the work, so the last bits (and a CG's iteration
    // count) could change from run to run.
    let parts: Vec<f64> = a
        .par_chunks(8192)
        .zip(b.par_chunks(8192))
        .map(|(x, y)| dot_serial(x, y))
        .collect();
    parts.iter().sum()
}

/// Serial dot product with eight partial sums (independent additions, which vectorise; a
/// single running sum is one long dependency chain).
pub(crate) fn dot_serial(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(p, q)| p * q)
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// Parallel `y += alpha * x`.
pub fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(8192)
        .zip(x.par_chunks(8192))
        .for_each(|(yc, xc)| {
            for (p, q) in yc.iter_mut().zip(xc) {
                *p += alpha * q;
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fea::element::{Element, Material};

    /// The 3D node-line kernels (the element-parallel AVX-512 one where the CPU has it, the AVX2
    /// and the plain one) agree with the generic element-by-element scatter, on grids that are
    /// one element thick along each axis too and on rows that are not a multiple of eight long.
    #[test]
    fn h8_kernel_matches_the_generic_scatter() {
        let el = Element::new(&Material::default(), 3, 0.5);
        for elems in [
            [4, 3, 2],
            [1, 1, 1],
            [3, 1, 1],
            [1, 4, 1],
            [1, 1, 5],
            [9, 6, 7],
            [7, 2, 3],
            [8, 3, 2],
            [15, 2, 2],
            [16, 1, 2],
            [23, 4, 3],
        ] {
            let lat = Lattice::new(3, elems);
            let scale: Vec<f64> = (0..lat.num_elems())
                .map(|e| 1e-3 + ((e * 7919) % 17) as f64 / 17.0)
                .collect();
            let x: Vec<f64> = (0..lat.num_dofs())
                .map(|i| ((i * 104729) % 23) as f64 / 7.0 - 1.5)
                .collect();
            let mut y0 = vec![0.0; x.len()];
            let mut y1 = vec![1.0; x.len()];
            let mut y2 = vec![1.0; x.len()];
            apply_elements::<3, 24>(lat, &el.stiffness, &scale, &x, &mut y0);
            apply_h8(lat, &el.stiffness, &scale, &x, &mut y1);
            apply_h8_with(false, lat, &el.stiffness, &scale, &x, &mut y2);
            let mut y3 = vec![1.0; x.len()];
            apply_h8_with(has_avx2_fma(), lat, &el.stiffness, &scale, &x, &mut y3);
            let norm = y0.iter().map(|v| v * v).sum::<f64>().sqrt();
            for (((a, b), c), d) in y0.iter().zip(&y1).zip(&y2).zip(&y3) {
                assert!((a - b).abs() <= 1e-12 * norm, "{elems:?}: {a} vs {b}");
                assert!(
                    (a - c).abs() <= 1e-12 * norm,
                    "{elems:?} (plain): {a} vs {c}"
                );
                assert!(
                    (a - d).abs() <= 1e-12 * norm,
                    "{elems:?} (avx2): {a} vs {d}"
                );
            }
        }
    }

    /// The 2D node-row kernel and diagonal agree with the generic element-by-element scatter.
    #[test]
    fn q4_kernel_matches_the_generic_scatter() {
        let el = Element::new(&Material::default(), 2, 0.5);
        for elems in [[7, 5, 1], [1, 1, 1], [4, 1, 1], [1, 6, 1], [30, 11, 1]] {
            let lat = Lattice::new(2, elems);
            let scale: Vec<f64> = (0..lat.num_elems())
                .map(|e| 1e-3 + ((e * 7919) % 17) as f64 / 17.0)
                .collect();
            let x: Vec<f64> = (0..lat.num_dofs())
                .map(|i| ((i * 104729) % 23) as f64 / 7.0 - 1.5)
                .collect();
            let mut y0 = vec![0.0; x.len()];
            let mut y1 = vec![1.0; x.len()];
            let mut y2 = vec![1.0; x.len()];
            apply_elements::<2, 8>(lat, &el.stiffness, &scale, &x, &mut y0);
            apply_q4(lat, &el.stiffness, &scale, &x, &mut y1);
            apply_q4_with(false, lat, &el.stiffness, &scale, &x, &mut y2);
            let norm = y0.iter().map(|v| v * v).sum::<f64>().sqrt();
            for ((a, b), c) in y0.iter().zip(&y1).zip(&y2) {
                assert!((a - b).abs() <= 1e-12 * norm, "{elems:?}: {a} vs {b}");
                assert!(
                    (a - c).abs() <= 1e-12 * norm,
                    "{elems:?} (plain): {a} vs {c}"
                );
            }
            let kd: Vec<f64> = (0..8).map(|r| el.stiffness[r * 8 + r]).collect();
            let mut d0 = vec![0.0; x.len()];
            for_each_element_scatter(lat, 2, &mut d0, |e, _, out| {
                for (o, k) in out.iter_mut().zip(&kd) {
                    *o = scale[e] * k;
                }
            });
            let mut d1 = vec![0.0; x.len()];
            diagonal_q4(lat, &kd, &scale, &mut d1);
            for (a, b) in d0.iter().zip(&d1) {
                assert!(
                    (a - b).abs() <= 1e-14 * a.abs().max(1.0),
                    "{elems:?}: {a} vs {b}"
                );
            }
        }
    }
}
