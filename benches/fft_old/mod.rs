//! The previous FFT convolution (`feasible::geom::fft` before the fused z stage), kept in the
//! bench as the reference that `cargo bench --bench fft_conv -- full-old` times beside the
//! current code: three full padded half-spectra (kernel, input, and the inverse working on the
//! input's), the output allocated apart. Bench-only; not part of the library.

#![allow(dead_code)]

use std::sync::Arc;

use rayon::prelude::*;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::{Fft, FftPlanner};

use feasible::{Error, Result};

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
