//! The matrix-free operator of a sparse level: `y = K x`, element by element, scattered in
//! conflict-free colours.
//!
//! Each element gathers its `2^dim` nodes' displacements once, multiplies them by its
//! (symmetric) element matrix column by column — one broadcast and `ND / 8` fused multiply-adds
//! per column in AVX-512 lanes, `ND / 4` in AVX2 — and adds the result to its nodes. The
//! elements are numbered brick by brick, and bricks are processed in `2^dim` colours by the
//! parity of their coordinates ([`crate::fea::active::bricks::BrickSet::colour_ranges`]): two
//! bricks of one colour share no node, so the bricks of a colour are added concurrently with
//! no conflict, and every value of `y` receives its elements' contributions in the same order
//! (colour, then brick, then element) whatever the number of threads, so results are
//! reproducible bit for bit. The fine level shares one element matrix scaled per element
//! ([`Matrices::Shared`]); coarse levels hold one Galerkin matrix per element, in single
//! ([`Matrices::PerElement`], the default) or double precision ([`Matrices::PerElement64`]). Boundary conditions are the caller's (identity rows at fixed
//! dofs).
//!
//! Element matrices must be symmetric (stiffness matrices and their Galerkin products are):
//! the kernel reads row `c` as column `c`.

use rayon::prelude::*;

use crate::fea::active::level::{ActiveLevel, NONE};

/// The element matrices of a level (each symmetric).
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
    /// One row-major `nd × nd` double-precision matrix per element, consecutive.
    PerElement64(&'a [f64]),
}

/// The instruction set a kernel is compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// No target features (the reference in the tests, and CPUs without AVX2).
    Portable,
    /// AVX2 + FMA.
    Avx2,
    /// AVX-512F.
    Avx512,
}

impl Isa {
    /// The widest instruction set this CPU runs.
    pub fn best() -> Isa {
        if crate::fea::operator::has_avx512() {
            Isa::Avx512
        } else if crate::fea::operator::has_avx2_fma() {
            Isa::Avx2
        } else {
            Isa::Portable
        }
    }
}

/// Elements per parallel task (about).
const ELEMS_PER_TASK: usize = 2048;

/// `y = K x` on `level` (no boundary conditions), with the widest kernel this CPU runs.
pub fn apply(level: &ActiveLevel, m: Matrices, x: &[f64], y: &mut [f64]) {
    apply_with(Isa::best(), level, m, x, y);
}

/// A raw output pointer shared by the tasks of one colour, which write disjoint nodes.
#[derive(Clone, Copy)]
struct Out(*mut f64);
// SAFETY: the tasks sharing an `Out` write disjoint entries (bricks of one colour share no
// node) and nothing reads them concurrently.
unsafe impl Send for Out {}
// SAFETY: as above.
unsafe impl Sync for Out {}

/// [`apply`] with the kernel compiled for `isa`, which this CPU must run ([`Isa::best`] or
/// below).
pub fn apply_with(isa: Isa, level: &ActiveLevel, m: Matrices, x: &[f64], y: &mut [f64]) {
    let n = level.num_dofs();
    assert!(x.len() == n && y.len() == n, "sparse kernel: vector length");
    let nd = level.lat.dim * level.lat.nodes_per_elem();
    match m {
        Matrices::Shared { ke, scale } => {
            assert!(ke.len() == nd * nd && scale.len() == level.num_elems())
        }
        Matrices::PerElement(mats) => assert!(mats.len() == level.num_elems() * nd * nd),
        Matrices::PerElement64(mats) => assert!(mats.len() == level.num_elems() * nd * nd),
    }
    y.par_chunks_mut(1 << 16).for_each(|c| c.fill(0.0));
    let out = Out(y.as_mut_ptr());
    let parallel = level.num_elems() >= 2 * ELEMS_PER_TASK;
    for ranges in &level.colours {
        let run = |chunk: &[(u32, u32)]| {
            for &(a, b) in chunk {
                // SAFETY: `isa` runs on this CPU (the caller's contract); `y` has as many values
                // as `x`, whose bounds the gather checks; the bricks of one colour write
                // disjoint nodes.
                unsafe { elements(isa, level, m, x, out, a as usize..b as usize) };
            }
        };
        if parallel {
            let per = (ELEMS_PER_TASK / 64).max(1);
            ranges.par_chunks(per).for_each(run);
        } else {
            run(ranges);
        }
    }
}

/// Add `K_e x_e` of the elements `range` to `y`.
///
/// # Safety
/// `isa` must run on this CPU; `y` (behind `out`) must hold `x.len()` values, and no other
/// thread may touch the nodes of the elements of `range` meanwhile.
unsafe fn elements(
    isa: Isa,
    level: &ActiveLevel,
    m: Matrices,
    x: &[f64],
    out: Out,
    range: std::ops::Range<usize>,
) {
    // SAFETY: forwarded from the caller.
    unsafe {
        match (isa, level.lat.dim) {
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, 2) => elements_avx512::<2, 8>(level, m, x, out, range),
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, _) => elements_avx512::<3, 24>(level, m, x, out, range),
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, 2) => elements_avx2::<2, 8>(level, m, x, out, range),
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, _) => elements_avx2::<3, 24>(level, m, x, out, range),
            (_, 2) => elements_dim::<2, 8, PORTABLE>(level, m, x, out, range),
            _ => elements_dim::<3, 24, PORTABLE>(level, m, x, out, range),
        }
    }
}

/// [`elements_dim`] compiled for AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn elements_avx512<const D: usize, const ND: usize>(
    level: &ActiveLevel,
    m: Matrices,
    x: &[f64],
    out: Out,
    range: std::ops::Range<usize>,
) {
    // SAFETY: forwarded from the caller.
    unsafe { elements_dim::<D, ND, AVX512>(level, m, x, out, range) }
}

/// [`elements_dim`] compiled for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn elements_avx2<const D: usize, const ND: usize>(
    level: &ActiveLevel,
    m: Matrices,
    x: &[f64],
    out: Out,
    range: std::ops::Range<usize>,
) {
    // SAFETY: forwarded from the caller.
    unsafe { elements_dim::<D, ND, AVX2>(level, m, x, out, range) }
}

/// Values of the `I` parameter of [`elements_dim`].
const PORTABLE: u8 = 0;
const AVX2: u8 = 1;
const AVX512: u8 = 2;

/// Per element: gather, `ye = Σ_c x_c K[c]` (rows read as columns: fused multiply-adds across
/// the `ND` outputs, in registers), scatter-add. `I` picks the column product's instruction
/// set; every choice performs the same fused operations in the same order, so the same bits.
///
/// # Safety
/// As [`elements`]; `I` must be an instruction set this CPU runs and the caller is compiled
/// for.
#[inline(always)]
unsafe fn elements_dim<const D: usize, const ND: usize, const I: u8>(
    level: &ActiveLevel,
    m: Matrices,
    x: &[f64],
    out: Out,
    range: std::ops::Range<usize>,
) {
    let nn = ND / D;
    for e in range {
        let conn = &level.conn[e];
        let mut xe = [0.0f64; ND];
        for (mi, &node) in conn[..nn].iter().enumerate() {
            // Bounds-checked: the scatter below relies on it.
            let xs = &x[D * node as usize..D * node as usize + D];
            xe[D * mi..D * mi + D].copy_from_slice(xs);
        }
        let mut ye = [0.0f64; ND];
        match m {
            Matrices::Shared { ke, scale } => {
                let s = scale[e];
                let ke = &ke[..ND * ND];
                // SAFETY: `ke` holds `ND` columns of `ND`; the instruction set is the caller's.
                unsafe {
                    match I {
                        #[cfg(target_arch = "x86_64")]
                        AVX512 => simd::columns_f64_avx512::<ND>(ke.as_ptr(), &xe, s, &mut ye),
                        #[cfg(target_arch = "x86_64")]
                        AVX2 => simd::columns_f64_avx2::<ND>(ke.as_ptr(), &xe, s, &mut ye),
                        _ => columns(ke, &xe, s, &mut ye, |k: &f64| *k),
                    }
                }
            }
            Matrices::PerElement(mats) => {
                let me = &mats[e * ND * ND..(e + 1) * ND * ND];
                // SAFETY: as above.
                unsafe {
                    match I {
                        #[cfg(target_arch = "x86_64")]
                        AVX512 => simd::columns_f32_avx512::<ND>(me.as_ptr(), &xe, 1.0, &mut ye),
                        #[cfg(target_arch = "x86_64")]
                        AVX2 => simd::columns_f32_avx2::<ND>(me.as_ptr(), &xe, 1.0, &mut ye),
                        _ => columns(me, &xe, 1.0, &mut ye, |k: &f32| f64::from(*k)),
                    }
                }
            }
            Matrices::PerElement64(mats) => {
                let me = &mats[e * ND * ND..(e + 1) * ND * ND];
                // SAFETY: as above.
                unsafe {
                    match I {
                        #[cfg(target_arch = "x86_64")]
                        AVX512 => simd::columns_f64_avx512::<ND>(me.as_ptr(), &xe, 1.0, &mut ye),
                        #[cfg(target_arch = "x86_64")]
                        AVX2 => simd::columns_f64_avx2::<ND>(me.as_ptr(), &xe, 1.0, &mut ye),
                        _ => columns(me, &xe, 1.0, &mut ye, |k: &f64| *k),
                    }
                }
            }
        }
        for (mi, &node) in conn[..nn].iter().enumerate() {
            let base = D * node as usize;
            // SAFETY: in bounds of `x` (checked by the gather), hence of `y`, and no other
            // thread writes this node (the caller's contract).
            unsafe {
                for a in 0..D {
                    *out.0.add(base + a) += ye[D * mi + a];
                }
            }
        }
    }
}

/// The portable column product `ye = s Σ_c xe[c] K[c]` (row `c` of `k` read as column `c`).
#[inline(always)]
fn columns<T, const ND: usize>(
    k: &[T],
    xe: &[f64; ND],
    s: f64,
    ye: &mut [f64; ND],
    f: impl Fn(&T) -> f64,
) {
    for (col, &xc) in k.chunks_exact(ND).zip(xe) {
        for (y, kv) in ye.iter_mut().zip(col) {
            *y = f(kv).mul_add(xc, *y);
        }
    }
    for y in ye.iter_mut() {
        *y *= s;
    }
}

/// The column products in explicit vector registers (`ND` a multiple of 8): one broadcast of
/// `xe[c]` and `ND / 8` (AVX-512) or `ND / 4` (AVX2) fused multiply-adds per column, the
/// accumulators held in registers throughout and scaled once at the end (scaling `xe` instead
/// would reload the gathered scalars as vectors, a store-forwarding stall).
#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

    /// Accumulators of `ND` f64 in 512-bit registers (at most 3).
    macro_rules! product {
        ($name:ident, $t:ty, $width:expr, $reg:ty, $zero:ident, $set1:ident, $fma:ident,
         $mul:ident, $store:ident, $load:expr, $feat:literal) => {
            /// `ye = s Σ_c xe[c] K[c]` with `K` read from `k` (`ND × ND`, row `c` as column `c`).
            ///
            /// # Safety
            /// `k` must point at `ND * ND` values; the CPU must run the instruction set.
            #[target_feature(enable = $feat)]
            #[inline]
            pub(super) unsafe fn $name<const ND: usize>(
                k: *const $t,
                xe: &[f64; ND],
                s: f64,
                ye: &mut [f64; ND],
            ) {
                const MAX: usize = 6;
                let regs = ND / $width;
                assert!(ND % $width == 0 && regs <= MAX);
                // SAFETY: every load reads `k[c * ND + $width * r ..][..$width]` with
                // `c < ND`, `r < regs`, so inside `ND * ND` values; stores go to `ye`.
                unsafe {
                    let mut acc: [$reg; MAX] = [$zero(); MAX];
                    for (c, &xc) in xe.iter().enumerate() {
                        let b = $set1(xc);
                        for (r, a) in acc.iter_mut().enumerate().take(regs) {
                            let kv = $load(k.add(c * ND + $width * r));
                            *a = $fma(kv, b, *a);
                        }
                    }
                    let sv = $set1(s);
                    for (r, a) in acc.iter().enumerate().take(regs) {
                        $store(ye.as_mut_ptr().add($width * r), $mul(*a, sv));
                    }
                }
            }
        };
    }

    product!(
        columns_f64_avx512,
        f64,
        8,
        __m512d,
        _mm512_setzero_pd,
        _mm512_set1_pd,
        _mm512_fmadd_pd,
        _mm512_mul_pd,
        _mm512_storeu_pd,
        |p: *const f64| _mm512_loadu_pd(p),
        "avx512f"
    );
    product!(
        columns_f32_avx512,
        f32,
        8,
        __m512d,
        _mm512_setzero_pd,
        _mm512_set1_pd,
        _mm512_fmadd_pd,
        _mm512_mul_pd,
        _mm512_storeu_pd,
        |p: *const f32| _mm512_cvtps_pd(_mm256_loadu_ps(p)),
        "avx512f"
    );
    product!(
        columns_f64_avx2,
        f64,
        4,
        __m256d,
        _mm256_setzero_pd,
        _mm256_set1_pd,
        _mm256_fmadd_pd,
        _mm256_mul_pd,
        _mm256_storeu_pd,
        |p: *const f64| _mm256_loadu_pd(p),
        "avx2,fma"
    );
    product!(
        columns_f32_avx2,
        f32,
        4,
        __m256d,
        _mm256_setzero_pd,
        _mm256_set1_pd,
        _mm256_fmadd_pd,
        _mm256_mul_pd,
        _mm256_storeu_pd,
        |p: *const f32| _mm256_cvtps_pd(_mm_loadu_ps(p)),
        "avx2,fma"
    );
}

/// Nodes per task of [`apply_list`].
const NODES_PER_TASK: usize = 2048;

/// The rows of `K x` of the nodes `list` (no boundary conditions), gathered node by node:
/// `out[d k .. d k + d]` is node `list[k]`'s. A distributed operator computes its interior and
/// interface rows apart with it. Each node sums, over its (at most `2^dim`) incident
/// elements, its rows of the element matrix times the element's values, in 4-lane partial
/// sums; the rows equal [`apply`]'s to rounding (a different order of the same terms).
pub fn apply_list(level: &ActiveLevel, m: Matrices, x: &[f64], list: &[u32], out: &mut [f64]) {
    let d = level.lat.dim;
    assert!(
        out.len() == d * list.len(),
        "sparse kernel: row list length"
    );
    let fast = crate::fea::operator::has_avx2_fma();
    out.par_chunks_mut(d * NODES_PER_TASK)
        .zip(list.par_chunks(NODES_PER_TASK))
        .for_each(|(ys, ns)| {
            #[cfg(target_arch = "x86_64")]
            if fast {
                // SAFETY: the CPU supports AVX2 and FMA (checked at run time above).
                unsafe { rows_avx2(level, m, x, ys, ns) };
                return;
            }
            let _ = fast;
            rows(level, m, x, ys, ns);
        });
}

/// [`rows`] compiled for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn rows_avx2(level: &ActiveLevel, m: Matrices, x: &[f64], ys: &mut [f64], list: &[u32]) {
    rows(level, m, x, ys, list);
}

/// The rows of the nodes `list` into `ys`.
#[inline(always)]
fn rows(level: &ActiveLevel, m: Matrices, x: &[f64], ys: &mut [f64], list: &[u32]) {
    if level.lat.dim == 2 {
        rows_dim::<2, 8>(level, m, x, ys, list);
    } else {
        rows_dim::<3, 24>(level, m, x, ys, list);
    }
}

/// Per node, per incident element: the element's values gathered, then the node's `D` rows of
/// the element matrix times them (scaled at the end), in 4-lane partial sums.
#[inline(always)]
fn rows_dim<const D: usize, const ND: usize>(
    level: &ActiveLevel,
    m: Matrices,
    x: &[f64],
    ys: &mut [f64],
    list: &[u32],
) {
    let nn = ND / D;
    let mut xe = [0.0f64; ND];
    for (yn, &n) in ys.chunks_exact_mut(D).zip(list) {
        let mut acc = [[0.0f64; 4]; D];
        for (l, &e) in level.incidence[n as usize][..nn].iter().enumerate() {
            if e == NONE {
                continue;
            }
            let e = e as usize;
            for (mi, &node) in level.conn[e][..nn].iter().enumerate() {
                xe[D * mi..D * mi + D]
                    .copy_from_slice(&x[D * node as usize..D * node as usize + D]);
            }
            let s = match m {
                Matrices::Shared { scale, .. } => scale[e],
                _ => 1.0,
            };
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let k = D * l + r;
                let mut part = [0.0f64; 4];
                let mut add = |kc: &[f64; 4], xc: &[f64]| {
                    for q in 0..4 {
                        part[q] += kc[q] * xc[q];
                    }
                };
                match m {
                    Matrices::Shared { ke, .. } => {
                        for (kc, xc) in ke[k * ND..(k + 1) * ND]
                            .chunks_exact(4)
                            .zip(xe.chunks_exact(4))
                        {
                            add(&[kc[0], kc[1], kc[2], kc[3]], xc);
                        }
                    }
                    Matrices::PerElement(mats) => {
                        let src = &mats[(e * ND + k) * ND..(e * ND + k + 1) * ND];
                        for (kc, xc) in src.chunks_exact(4).zip(xe.chunks_exact(4)) {
                            add(&kc.map_f64(), xc);
                        }
                    }
                    Matrices::PerElement64(mats) => {
                        let src = &mats[(e * ND + k) * ND..(e * ND + k + 1) * ND];
                        for (kc, xc) in src.chunks_exact(4).zip(xe.chunks_exact(4)) {
                            add(&[kc[0], kc[1], kc[2], kc[3]], xc);
                        }
                    }
                }
                for q in 0..4 {
                    acc_r[q] += s * part[q];
                }
            }
        }
        for (y, a) in yn.iter_mut().zip(&acc) {
            *y = (a[0] + a[1]) + (a[2] + a[3]);
        }
    }
}

/// Four single-precision entries as f64.
trait MapF64 {
    fn map_f64(&self) -> [f64; 4];
}

impl MapF64 for [f32] {
    #[inline(always)]
    fn map_f64(&self) -> [f64; 4] {
        [
            f64::from(self[0]),
            f64::from(self[1]),
            f64::from(self[2]),
            f64::from(self[3]),
        ]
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
                    Matrices::PerElement64(mats) => mats[e * nd * nd + i * nd + i],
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

    /// Every build of the kernel (portable, AVX2, AVX-512 where the CPU has them) equals the
    /// plain element-by-element scatter `y += K_e x_e`, with shared and per-element symmetric
    /// matrices, in 2D and 3D, on an irregular active set large enough to run in parallel; and
    /// so do the node-gathered rows of a list of nodes.
    #[test]
    fn coloured_element_kernel_equals_the_plain_scatter_in_every_build() {
        for dim in [2usize, 3] {
            let dims = [61, 47, if dim == 2 { 1 } else { 13 }];
            let lat = Lattice::new(dim, dims);
            let mask: Vec<bool> = (0..lat.num_elems()).map(|e| hash(e) > -0.2).collect();
            let level = ActiveLevel::new(lat, BrickSet::from_mask(dim, dims, &mask)).unwrap();
            let nd = dim << dim;
            // Symmetric matrices, entry (i, j) from the hash of (min, max).
            let sym = |i: usize, j: usize| i.min(j) * nd + i.max(j);
            let ke: Vec<f64> = (0..nd * nd)
                .map(|k| hash(1000 + sym(k / nd, k % nd)))
                .collect();
            let scale: Vec<f64> = (0..level.num_elems()).map(|e| 1.0 + hash(e + 7)).collect();
            let mats: Vec<f32> = (0..level.num_elems() * nd * nd)
                .map(|k| {
                    let (e, i) = (k / (nd * nd), k % (nd * nd));
                    hash(99 + e * nd * nd + sym(i / nd, i % nd)) as f32
                })
                .collect();
            let mats64: Vec<f64> = mats.iter().map(|&v| f64::from(v) * 1.25).collect();
            let x: Vec<f64> = (0..level.num_dofs()).map(|i| hash(i + 5000)).collect();
            for m in [
                Matrices::Shared {
                    ke: &ke,
                    scale: &scale,
                },
                Matrices::PerElement(&mats),
                Matrices::PerElement64(&mats64),
            ] {
                let mut reference = vec![0.0; x.len()];
                for (e, conn) in level.conn.iter().enumerate() {
                    for i in 0..nd {
                        for j in 0..nd {
                            let k = match m {
                                Matrices::Shared { ke, scale } => scale[e] * ke[i * nd + j],
                                Matrices::PerElement(mt) => f64::from(mt[(e * nd + i) * nd + j]),
                                Matrices::PerElement64(mt) => mt[(e * nd + i) * nd + j],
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
                let mut isas = vec![Isa::Portable];
                if crate::fea::operator::has_avx2_fma() {
                    isas.push(Isa::Avx2);
                }
                if crate::fea::operator::has_avx512() {
                    isas.push(Isa::Avx512);
                }
                let mut first: Option<Vec<f64>> = None;
                for isa in isas {
                    let mut y = vec![f64::NAN; x.len()];
                    apply_with(isa, &level, m, &x, &mut y);
                    let err = y
                        .iter()
                        .zip(&reference)
                        .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
                    assert!(err <= 1e-13 * top, "dim {dim} {isa:?}: {err}");
                    // Every build gives the same bits (same order, fused multiply-adds).
                    match &first {
                        None => first = Some(y),
                        Some(f) => assert!(f == &y, "dim {dim} {isa:?} differs in bits"),
                    }
                }
                // Rows of a list of nodes (every third, backwards) are those rows of the
                // reference.
                let list: Vec<u32> = (0..level.num_nodes() as u32).rev().step_by(3).collect();
                let mut out = vec![f64::NAN; dim * list.len()];
                apply_list(&level, m, &x, &list, &mut out);
                for (k, &n) in list.iter().enumerate() {
                    for a in 0..dim {
                        let (p, q) = (out[dim * k + a], reference[dim * n as usize + a]);
                        assert!(
                            (p - q).abs() <= 1e-13 * top,
                            "dim {dim}: row list {p} vs {q}"
                        );
                    }
                }
            }
        }
    }
}
