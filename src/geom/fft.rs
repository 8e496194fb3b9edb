//! Real FFT convolution of 2D and 3D grids: linear (zero-padded) convolution via real-to-complex transforms.
//!
//! Arrays are plain `f64` slices in grid order (`i + nx * (j + ny * k)`, x fastest) with their
//! dims `[nx, ny, nz]`; a planar (2D) grid has `nz == 1`, a 1D one `ny == nz == 1`.
//!
//! The full linear convolution of `a` (dims `n_a`) and `b` (dims `n_b`) has dims
//! `n_a + n_b - 1` per axis and is
//!
//! ```text
//! full[m] = sum over i + j = m of a[i] * b[j]        (i, j, m multi-indices)
//! ```
//!
//! Every axis is zero-padded to at least `n_a + n_b - 1`, rounded up to a fast FFT size (a
//! product of 2, 3, 5 and 7; even along x), so the result is linear, never circular. The x axis
//! (contiguous) goes through real-to-complex transforms (`realfft`), y and z through complex
//! transforms (`rustfft`); plans are made once per [`Convolver`] and lines are transformed in
//! parallel with rayon.
//!
//! **Counting voxels.** When both operands are 0/1 indicator grids, every value of the result
//! is an integer count (of overlapping cells), up to round-off of order `1e-12 * sum|a| * sum|b|`.
//! Threshold such results at 0.5 (`value > 0.5` means "at least one overlap"), never at 0:
//! an exact zero comes back as a tiny positive or negative number.
//!
//! **Correlation.** Accessibility needs `(1_Ω * 1_{-T})(x)`: convolution with a reflected kernel.
//! [`flip`] reflects a grid through its centre; see [`Convolver::convolve_centered`] for how a
//! kernel's reference cell maps result cells back onto the input grid.

use std::sync::Arc;

use rayon::prelude::*;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::{Fft, FftPlanner};

use crate::error::{Error, Result};

type C64 = Complex<f64>;

/// Columns gathered per block in the strided (y and z) passes: 16 complex values = 256 bytes per row.
const BLOCK: usize = 16;

/// Largest padded spectrum accepted, in complex values (2^31 values = 32 GiB): beyond it the
/// caller should coarsen the grid or crop the kernel.
const MAX_SPECTRUM: usize = 1 << 31;

/// The smallest product of 2, 3, 5 and 7 that is at least `n` (1 for `n <= 1`).
pub fn fast_len(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for p in [2, 3, 5, 7] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return m;
        }
        m += 1;
    }
}

/// The smallest even product of 2, 3, 5 and 7 that is at least `n` (and at least 2).
fn fast_even_len(n: usize) -> usize {
    let mut m = fast_len(n.max(2));
    while !m.is_multiple_of(2) {
        m = fast_len(m + 1);
    }
    m
}

/// Check that `values` has `dims[0] * dims[1] * dims[2]` entries and that no dim is zero.
fn check_dims(what: &str, values: &[f64], dims: [usize; 3]) -> Result<usize> {
    if dims.contains(&0) {
        return Err(Error::Invalid(format!(
            "{what} dims {dims:?} must all be at least 1"
        )));
    }
    let n = dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| Error::Invalid(format!("{what} dims {dims:?} overflow")))?;
    if values.len() != n {
        return Err(Error::Invalid(format!(
            "{what} has {} values but dims {dims:?} need {n}",
            values.len()
        )));
    }
    Ok(n)
}

/// The grid reflected through its centre along every axis: `out[i] = values[dims - 1 - i]`.
///
/// Convolving with `flip(b)` is correlating with `b`: the kernel of `1_{-T}` is `flip(1_T)`.
pub fn flip(values: &[f64], dims: [usize; 3]) -> Result<Vec<f64>> {
    check_dims("grid", values, dims)?;
    let [nx, ny, nz] = dims;
    let mut out = vec![0.0; values.len()];
    out.par_chunks_mut(nx).enumerate().for_each(|(line, row)| {
        let (j, k) = (line % ny, line / ny);
        let src = &values[nx * ((ny - 1 - j) + ny * (nz - 1 - k))..][..nx];
        for (o, s) in row.iter_mut().zip(src.iter().rev()) {
            *o = *s;
        }
    });
    Ok(out)
}

/// Full linear convolution of `a` (dims `a_dims`) and `b` (dims `b_dims`) by FFT.
///
/// Returns the values and their dims `a_dims + b_dims - 1`. For one operand reused against
/// many grids, build a [`Convolver`] once instead.
pub fn convolve(
    a: &[f64],
    a_dims: [usize; 3],
    b: &[f64],
    b_dims: [usize; 3],
) -> Result<(Vec<f64>, [usize; 3])> {
    let conv = Convolver::new(b, b_dims, a_dims)?;
    let out = conv.convolve(a)?;
    Ok((out, conv.full_dims()))
}

/// Full linear convolution by direct summation, `O(|a| * |b|)`: the reference for tests and
/// for tiny kernels.
pub fn convolve_direct(
    a: &[f64],
    a_dims: [usize; 3],
    b: &[f64],
    b_dims: [usize; 3],
) -> Result<(Vec<f64>, [usize; 3])> {
    check_dims("input", a, a_dims)?;
    check_dims("kernel", b, b_dims)?;
    let f = [0, 1, 2].map(|d| a_dims[d] + b_dims[d] - 1);
    let mut out = vec![0.0; f[0] * f[1] * f[2]];
    for bk in 0..b_dims[2] {
        for bj in 0..b_dims[1] {
            for bi in 0..b_dims[0] {
                let w = b[bi + b_dims[0] * (bj + b_dims[1] * bk)];
                if w == 0.0 {
                    continue;
                }
                for ak in 0..a_dims[2] {
                    for aj in 0..a_dims[1] {
                        let arow = &a[a_dims[0] * (aj + a_dims[1] * ak)..][..a_dims[0]];
                        let o = (bi) + f[0] * ((aj + bj) + f[1] * (ak + bk));
                        for (x, &v) in out[o..o + a_dims[0]].iter_mut().zip(arow) {
                            *x += w * v;
                        }
                    }
                }
            }
        }
    }
    Ok((out, f))
}

/// FFT convolution with one fixed operand (the kernel), pre-transformed, against any number of
/// inputs of one fixed size.
///
/// Plans for every axis and the kernel's spectrum are made once in [`Convolver::new`]; each
/// call then costs one forward and one inverse transform of the padded input. Memory per call
/// is one padded half-spectrum (`(px/2+1) * py * pz` complex values, see
/// [`Convolver::spectrum_bytes`]) plus the output; the convolver itself holds one more.
pub struct Convolver {
    kernel_dims: [usize; 3],
    input_dims: [usize; 3],
    full: [usize; 3],
    pad: [usize; 3],
    cx: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    /// Forward and inverse complex plans along y and z (`None` where the padded length is 1).
    fwd: [Option<Arc<dyn Fft<f64>>>; 2],
    inv: [Option<Arc<dyn Fft<f64>>>; 2],
    /// Spectrum of the zero-padded kernel, already divided by `px * py * pz`.
    kernel_hat: Vec<C64>,
}

impl std::fmt::Debug for Convolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Convolver")
            .field("kernel_dims", &self.kernel_dims)
            .field("input_dims", &self.input_dims)
            .field("full", &self.full)
            .field("pad", &self.pad)
            .finish_non_exhaustive()
    }
}

impl Convolver {
    /// Plan the convolution of `kernel` (dims `kernel_dims`) with inputs of dims `input_dims`,
    /// and transform the kernel.
    pub fn new(kernel: &[f64], kernel_dims: [usize; 3], input_dims: [usize; 3]) -> Result<Self> {
        check_dims("kernel", kernel, kernel_dims)?;
        if input_dims.contains(&0) {
            return Err(Error::Invalid(format!(
                "input dims {input_dims:?} must all be at least 1"
            )));
        }
        let full = [0, 1, 2].map(|d| input_dims[d] + kernel_dims[d] - 1);
        let pad = [fast_even_len(full[0]), fast_len(full[1]), fast_len(full[2])];
        let cx = pad[0] / 2 + 1;
        [cx, pad[1], pad[2]]
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .filter(|&n| n <= MAX_SPECTRUM)
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "convolving {input_dims:?} with {kernel_dims:?} needs a padded grid of {pad:?}, \
                     too large; coarsen the grid or crop the kernel"
                ))
            })?;
        let mut rplanner = RealFftPlanner::<f64>::new();
        let mut planner = FftPlanner::<f64>::new();
        let plan = |planner: &mut FftPlanner<f64>, n: usize, forward: bool| {
            (n > 1).then(|| {
                if forward {
                    planner.plan_fft_forward(n)
                } else {
                    planner.plan_fft_inverse(n)
                }
            })
        };
        let fwd = [
            plan(&mut planner, pad[1], true),
            plan(&mut planner, pad[2], true),
        ];
        let inv = [
            plan(&mut planner, pad[1], false),
            plan(&mut planner, pad[2], false),
        ];
        let mut conv = Convolver {
            kernel_dims,
            input_dims,
            full,
            pad,
            cx,
            r2c: rplanner.plan_fft_forward(pad[0]),
            c2r: rplanner.plan_fft_inverse(pad[0]),
            fwd,
            inv,
            kernel_hat: Vec::new(),
        };
        let mut hat = conv.forward(kernel, kernel_dims);
        let scale = 1.0 / (pad[0] * pad[1] * pad[2]) as f64;
        hat.par_iter_mut().for_each(|c| *c *= scale);
        conv.kernel_hat = hat;
        Ok(conv)
    }

    /// Dims of the full linear convolution, `input_dims + kernel_dims - 1`.
    pub fn full_dims(&self) -> [usize; 3] {
        self.full
    }

    /// Dims of the zero-padded real grid the transforms work on.
    pub fn padded_dims(&self) -> [usize; 3] {
        self.pad
    }

    /// Dims of the inputs this convolver accepts.
    pub fn input_dims(&self) -> [usize; 3] {
        self.input_dims
    }

    /// Dims of the kernel.
    pub fn kernel_dims(&self) -> [usize; 3] {
        self.kernel_dims
    }

    /// Bytes of one padded half-spectrum (held once by the convolver, allocated once per call).
    pub fn spectrum_bytes(&self) -> usize {
        self.kernel_hat.len() * std::mem::size_of::<C64>()
    }

    /// The full linear convolution of `input` with the kernel, dims [`Convolver::full_dims`].
    pub fn convolve(&self, input: &[f64]) -> Result<Vec<f64>> {
        self.convolve_window(input, [0; 3], self.full)
    }

    /// The part of the full convolution that lands back on the input grid when the kernel's
    /// reference cell is `center`: `out[x] = sum_j input[x - (j - center)] * kernel[j]`
    /// for every input cell `x`, i.e. `full[x + center]`; dims [`Convolver::input_dims`].
    ///
    /// For accessibility, `μ = 1_Ω * 1_{-T}`: pass the flipped tool ([`flip`]) as kernel and, as
    /// `center`, the flipped index of the tool's reference cell, `tool_dims - 1 - ref`.
    pub fn convolve_centered(&self, input: &[f64], center: [usize; 3]) -> Result<Vec<f64>> {
        if (0..3).any(|d| center[d] >= self.kernel_dims[d]) {
            return Err(Error::Invalid(format!(
                "kernel centre {center:?} lies outside the kernel dims {:?}",
                self.kernel_dims
            )));
        }
        self.convolve_window(input, center, self.input_dims)
    }

    /// The box of the full convolution starting at `offset` with dims `dims` (must lie inside
    /// [`Convolver::full_dims`]). Only that box is inverse-transformed along x and y.
    pub fn convolve_window(
        &self,
        input: &[f64],
        offset: [usize; 3],
        dims: [usize; 3],
    ) -> Result<Vec<f64>> {
        check_dims("input", input, self.input_dims)?;
        if input.len() != self.input_dims.iter().product::<usize>() {
            return Err(Error::Invalid(format!(
                "input has {} values but the convolver was planned for dims {:?}",
                input.len(),
                self.input_dims
            )));
        }
        if dims.contains(&0) || (0..3).any(|d| offset[d] + dims[d] > self.full[d]) {
            return Err(Error::Invalid(format!(
                "window at {offset:?} of dims {dims:?} is not inside the full convolution {:?}",
                self.full
            )));
        }
        let mut spec = self.forward(input, self.input_dims);
        spec.par_chunks_mut(4096)
            .zip(self.kernel_hat.par_chunks(4096))
            .for_each(|(s, k)| {
                for (a, b) in s.iter_mut().zip(k) {
                    *a *= *b;
                }
            });
        Ok(self.inverse(spec, offset, dims))
    }

    /// Zero-padded half-spectrum of `values` (dims `dims`, each at most the padded dims).
    fn forward(&self, values: &[f64], dims: [usize; 3]) -> Vec<C64> {
        let [px, py, pz] = self.pad;
        let cx = self.cx;
        let [nx, ny, nz] = dims;
        let mut spec = vec![C64::new(0.0, 0.0); cx * py * pz];
        // x: real-to-complex on the lines that hold data; the others stay zero.
        let r2c = &self.r2c;
        spec.par_chunks_mut(cx)
            .enumerate()
            .filter(|(line, _)| line % py < ny && line / py < nz)
            .for_each_init(
                || (vec![0.0; px], r2c.make_scratch_vec()),
                |(buf, scratch), (line, out)| {
                    let (j, k) = (line % py, line / py);
                    buf[..nx].copy_from_slice(&values[nx * (j + ny * k)..][..nx]);
                    buf[nx..].fill(0.0);
                    r2c.process_with_scratch(buf, out, scratch)
                        .expect("buffer sizes come from the plan");
                },
            );
        // y: only the planes that hold data.
        if let Some(fft) = &self.fwd[0] {
            y_pass(&mut spec, cx, py, nz, fft.as_ref());
        }
        // z: every (x, y) column.
        if let Some(fft) = &self.fwd[1] {
            z_pass(&mut spec, cx, py, fft.as_ref());
        }
        spec
    }

    /// Inverse transform of a full half-spectrum, returning the window `offset .. offset + dims`.
    fn inverse(&self, mut spec: Vec<C64>, offset: [usize; 3], dims: [usize; 3]) -> Vec<f64> {
        let [px, py, _] = self.pad;
        let cx = self.cx;
        if let Some(fft) = &self.inv[1] {
            z_pass(&mut spec, cx, py, fft.as_ref());
        }
        if let Some(fft) = &self.inv[0] {
            // Planes before offset[2] are not needed either, but y_pass works on a prefix;
            // the saving would be small.
            y_pass(&mut spec, cx, py, offset[2] + dims[2], fft.as_ref());
        }
        let [wx, wy, _] = dims;
        let c2r = &self.c2r;
        let spec = &spec;
        let mut out = vec![0.0; dims[0] * dims[1] * dims[2]];
        out.par_chunks_mut(wx).enumerate().for_each_init(
            || {
                (
                    vec![C64::new(0.0, 0.0); cx],
                    vec![0.0; px],
                    c2r.make_scratch_vec(),
                )
            },
            |(line_buf, real, scratch), (line, row)| {
                let (j, k) = (offset[1] + line % wy, offset[2] + line / wy);
                line_buf.copy_from_slice(&spec[cx * (j + py * k)..][..cx]);
                // The true DC and Nyquist terms of a real signal are real; drop round-off.
                line_buf[0].im = 0.0;
                line_buf[cx - 1].im = 0.0;
                c2r.process_with_scratch(line_buf, real, scratch)
                    .expect("buffer sizes come from the plan");
                row.copy_from_slice(&real[offset[0]..offset[0] + wx]);
            },
        );
        out
    }
}

/// Transform along y every column of the first `planes` z-planes.
fn y_pass(spec: &mut [C64], cx: usize, py: usize, planes: usize, fft: &dyn Fft<f64>) {
    spec.par_chunks_mut(cx * py).take(planes).for_each_init(
        || scratch_for(fft),
        |(buf, scratch), plane| {
            let mut rows: Vec<&mut [C64]> = plane.chunks_mut(cx).collect();
            columns(&mut rows, fft, buf, scratch);
        },
    );
}

/// Transform along z every (x, y) column.
fn z_pass(spec: &mut [C64], cx: usize, py: usize, fft: &dyn Fft<f64>) {
    let pz = spec.len() / (cx * py);
    let mut groups: Vec<Vec<&mut [C64]>> = (0..py).map(|_| Vec::with_capacity(pz)).collect();
    for plane in spec.chunks_mut(cx * py) {
        for (y, row) in plane.chunks_mut(cx).enumerate() {
            groups[y].push(row);
        }
    }
    groups.par_iter_mut().for_each_init(
        || scratch_for(fft),
        |(buf, scratch), rows| columns(rows, fft, buf, scratch),
    );
}

fn scratch_for(fft: &dyn Fft<f64>) -> (Vec<C64>, Vec<C64>) {
    (
        vec![C64::new(0.0, 0.0); BLOCK * fft.len()],
        vec![C64::new(0.0, 0.0); fft.get_inplace_scratch_len()],
    )
}

/// Transform the columns of `rows` (row `r` is element `r` of each column), `BLOCK` columns at
/// a time: gather, transform contiguously, scatter.
fn columns(rows: &mut [&mut [C64]], fft: &dyn Fft<f64>, buf: &mut [C64], scratch: &mut [C64]) {
    let n = rows.len();
    debug_assert_eq!(n, fft.len());
    let width = rows[0].len();
    let mut x0 = 0;
    while x0 < width {
        let w = BLOCK.min(width - x0);
        for (r, row) in rows.iter().enumerate() {
            for (b, &v) in row[x0..x0 + w].iter().enumerate() {
                buf[b * n + r] = v;
            }
        }
        fft.process_with_scratch(&mut buf[..w * n], scratch);
        for (r, row) in rows.iter_mut().enumerate() {
            for (b, v) in row[x0..x0 + w].iter_mut().enumerate() {
                *v = buf[b * n + r];
            }
        }
        x0 += w;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random numbers in [-1, 1) (xorshift).
    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
            })
            .collect()
    }

    fn check_against_direct(a_dims: [usize; 3], b_dims: [usize; 3], seed: u64) {
        let a = noise(a_dims.iter().product(), seed);
        let b = noise(b_dims.iter().product(), seed + 1);
        let (fast, fd) = convolve(&a, a_dims, &b, b_dims).unwrap();
        let (slow, sd) = convolve_direct(&a, a_dims, &b, b_dims).unwrap();
        assert_eq!(fd, sd);
        let scale: f64 =
            a.iter().map(|v| v.abs()).sum::<f64>() * b.iter().map(|v| v.abs()).sum::<f64>();
        let err = fast
            .iter()
            .zip(&slow)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            err < 1e-9 * scale,
            "{a_dims:?} * {b_dims:?}: max error {err:e} vs scale {scale:e}"
        );
    }

    #[test]
    fn fast_lengths_are_7_smooth() {
        assert_eq!(fast_len(1), 1);
        assert_eq!(fast_len(11), 12);
        assert_eq!(fast_len(287), 288);
        assert_eq!(fast_len(511), 512);
        assert_eq!(fast_even_len(1), 2);
        assert_eq!(fast_even_len(7), 8);
        assert_eq!(fast_even_len(9), 10);
    }

    #[test]
    fn matches_direct_sum_1d() {
        check_against_direct([17, 1, 1], [5, 1, 1], 1);
        check_against_direct([8, 1, 1], [8, 1, 1], 2);
        check_against_direct([1, 13, 1], [1, 4, 1], 3);
        check_against_direct([1, 1, 9], [1, 1, 6], 4);
        check_against_direct([1, 1, 1], [1, 1, 1], 5);
    }

    #[test]
    fn matches_direct_sum_2d() {
        check_against_direct([12, 7, 1], [3, 5, 1], 6);
        check_against_direct([9, 16, 1], [9, 16, 1], 7);
        check_against_direct([1, 11, 1], [6, 1, 1], 8);
    }

    #[test]
    fn matches_direct_sum_3d() {
        check_against_direct([7, 6, 5], [3, 4, 2], 9);
        check_against_direct([10, 9, 8], [10, 9, 8], 10);
        check_against_direct([4, 1, 7], [2, 3, 1], 11);
        check_against_direct([13, 5, 3], [1, 1, 1], 12);
    }

    #[test]
    fn identity_kernel_returns_input() {
        let dims = [9, 8, 7];
        let a = noise(dims.iter().product(), 13);
        let (out, od) = convolve(&a, dims, &[1.0], [1, 1, 1]).unwrap();
        assert_eq!(od, dims);
        for (x, y) in out.iter().zip(&a) {
            assert!((x - y).abs() < 1e-12);
        }
        // A centred 3x3x3 delta, read back on the input grid.
        let mut delta = vec![0.0; 27];
        delta[13] = 1.0;
        let conv = Convolver::new(&delta, [3, 3, 3], dims).unwrap();
        let out = conv.convolve_centered(&a, [1, 1, 1]).unwrap();
        for (x, y) in out.iter().zip(&a) {
            assert!((x - y).abs() < 1e-12);
        }
    }

    #[test]
    fn occupancy_overlaps_count_exactly() {
        // Two random 0/1 grids: after rounding, every value is the exact overlap count.
        let (ad, bd) = ([11, 10, 9], [5, 4, 6]);
        let a: Vec<f64> = noise(ad.iter().product(), 21)
            .iter()
            .map(|&v| (v > 0.2) as u8 as f64)
            .collect();
        let b: Vec<f64> = noise(bd.iter().product(), 22)
            .iter()
            .map(|&v| (v > -0.3) as u8 as f64)
            .collect();
        let (fast, _) = convolve(&a, ad, &b, bd).unwrap();
        let (exact, _) = convolve_direct(&a, ad, &b, bd).unwrap();
        for (x, y) in fast.iter().zip(&exact) {
            assert_eq!(x.round(), *y);
            assert!((x - y).abs() < 1e-6);
            assert_eq!(*x > 0.5, *y > 0.0);
        }
        // A box with a box: the centre value of the full result is the kernel's size.
        let ones = |d: [usize; 3]| vec![1.0; d.iter().product()];
        let (out, fd) = convolve(&ones([6, 6, 6]), [6, 6, 6], &ones([3, 3, 3]), [3, 3, 3]).unwrap();
        assert_eq!(fd, [8, 8, 8]);
        assert_eq!(out[4 + 8 * (4 + 8 * 4)].round(), 27.0);
        assert_eq!(out[0].round(), 1.0);
        let total: f64 = out.iter().sum();
        assert!((total - 216.0 * 27.0).abs() < 1e-6);
    }

    #[test]
    fn flip_and_correlation() {
        let dims = [4, 3, 2];
        let v: Vec<f64> = (0..24).map(|i| i as f64).collect();
        let f = flip(&v, dims).unwrap();
        assert_eq!(f[0], 23.0);
        assert_eq!(f[23], 0.0);
        assert_eq!(flip(&f, dims).unwrap(), v);
        // Correlation with a one-cell offset kernel shifts the other way.
        let a = noise(5 * 5 * 5, 30);
        let mut t = vec![0.0; 8];
        t[1] = 1.0; // tool: a single cell at (1, 0, 0), reference cell (0, 0, 0)
        let conv = Convolver::new(&flip(&t, [2, 2, 2]).unwrap(), [2, 2, 2], [5, 5, 5]).unwrap();
        let out = conv.convolve_centered(&a, [1, 1, 1]).unwrap();
        // (a * 1_{-T})(x) = sum_y a(y) T(y - x) = a(x + (1,0,0)).
        for k in 0..5 {
            for j in 0..5 {
                for i in 0..4 {
                    let x = out[i + 5 * (j + 5 * k)];
                    assert!((x - a[i + 1 + 5 * (j + 5 * k)]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(convolve(&[1.0; 3], [2, 2, 1], &[1.0], [1, 1, 1]).is_err());
        assert!(convolve(&[], [0, 1, 1], &[1.0], [1, 1, 1]).is_err());
        let conv = Convolver::new(&[1.0; 4], [2, 2, 1], [3, 3, 1]).unwrap();
        assert!(conv.convolve(&[1.0; 8]).is_err());
        assert!(
            conv.convolve_window(&[1.0; 9], [3, 0, 0], [2, 4, 1])
                .is_err()
        );
        assert!(conv.convolve_centered(&[1.0; 9], [2, 0, 0]).is_err());
        assert!(flip(&[1.0; 5], [2, 2, 1]).is_err());
    }
}
