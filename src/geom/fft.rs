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

/// Columns gathered per block in the strided (y and z) passes: 64 complex values = 1 KiB per row.
const BLOCK: usize = 64;

/// Stride, in complex values, between the gathered columns of length `n` in a block buffer:
/// `n` rounded up to a multiple of 4 (one 64-byte line) plus one line, so the columns of a
/// block start on different cache sets (a power-of-two stride would make every column of the
/// block compete for the same few sets of the L1 cache).
fn skewed(n: usize) -> usize {
    n.div_ceil(4) * 4 + 4
}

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
/// Plans for every axis and the kernel's partial transform are made once in
/// [`Convolver::new`]. The kernel is kept transformed along x (real-to-complex, half size) and
/// y only, `cx * py * kz` complex values (`cx = px/2 + 1`, see [`Convolver::spectrum_bytes`]):
/// its z transform is redone column by column inside each call, fused with the input's z
/// transform, the product and the inverse z transform, so no full padded 3D spectrum is ever
/// stored. Each call allocates one buffer of `cx * py * max(nz, wz)` complex values (`nz` the
/// input's planes, `wz` the window's) that the result is written into in place: the call's
/// memory is about the padded output, nothing more.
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
    /// The zero-padded kernel transformed along x and y (`kz` planes of `cx * py`), already
    /// divided by `px * py * pz`.
    kernel_xy: Vec<C64>,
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
            kernel_xy: Vec::new(),
        };
        let mut hat = conv.forward_xy(kernel, kernel_dims, kernel_dims[2]);
        let scale = 1.0 / (pad[0] * pad[1] * pad[2]) as f64;
        hat.par_chunks_mut(4096).for_each(|c| {
            for v in c {
                *v *= scale;
            }
        });
        conv.kernel_xy = hat;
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

    /// Bytes the convolver holds for the kernel: its transform along x and y,
    /// `(px/2 + 1) * py * kz` complex values.
    pub fn spectrum_bytes(&self) -> usize {
        self.kernel_xy.len() * std::mem::size_of::<C64>()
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
    /// [`Convolver::full_dims`]). Only that box is inverse-transformed along z, y and x.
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
        let nz = self.input_dims[2];
        let mut spec = self.forward_xy(input, self.input_dims, nz.max(dims[2]));
        self.z_product(&mut spec, offset[2], dims[2]);
        Ok(self.inverse_xy(spec, offset, dims))
    }

    /// `values` (dims `dims`, each at most the padded dims) zero-padded and transformed along x
    /// and y, in a buffer of `planes >= dims[2]` planes of `cx * py` (the planes past
    /// `dims[2]` are zero).
    fn forward_xy(&self, values: &[f64], dims: [usize; 3], planes: usize) -> Vec<C64> {
        let [px, py, _] = self.pad;
        let cx = self.cx;
        let [nx, ny, nz] = dims;
        let mut spec = zeroed_complex(cx * py * planes);
        let r2c = &self.r2c;
        if let (Some(fft), true) = (&self.fwd[0], by_planes(nz)) {
            // Plane by plane, x then y while the plane is still in cache.
            spec[..cx * py * nz]
                .par_chunks_mut(cx * py)
                .enumerate()
                .for_each_init(
                    || {
                        let (buf, scratch) = scratch_for(fft.as_ref());
                        (vec![0.0; px], r2c.make_scratch_vec(), buf, scratch)
                    },
                    |(real, rscratch, buf, scratch), (k, plane)| {
                        for (j, out) in plane.chunks_mut(cx).take(ny).enumerate() {
                            real[..nx].copy_from_slice(&values[nx * (j + ny * k)..][..nx]);
                            real[nx..].fill(0.0);
                            r2c.process_with_scratch(real, out, rscratch)
                                .expect("buffer sizes come from the plan");
                        }
                        let mut rows: Vec<&mut [C64]> = plane.chunks_mut(cx).collect();
                        columns(&mut rows, fft.as_ref(), buf, scratch);
                    },
                );
            return spec;
        }
        // x: real-to-complex on the lines that hold data; the others stay zero.
        spec[..cx * py * nz]
            .par_chunks_mut(cx)
            .enumerate()
            .filter(|(line, _)| line % py < ny)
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
        spec
    }

    /// The fused z stage, column by column: the input's x-y transform (the first `nz` planes
    /// of `spec`) and the kernel's, both zero-padded to `pz` and transformed along z,
    /// multiplied, transformed back, and the planes `z0 .. z0 + wz` of the result written to
    /// the planes `0 .. wz` of `spec`.
    fn z_product(&self, spec: &mut [C64], z0: usize, wz: usize) {
        let [_, py, pz] = self.pad;
        let cx = self.cx;
        let nz = self.input_dims[2];
        let kz = self.kernel_dims[2];
        let kernel = &self.kernel_xy;
        let planes = spec.len() / (cx * py);
        let mut groups: Vec<Vec<&mut [C64]>> =
            (0..py).map(|_| Vec::with_capacity(planes)).collect();
        for plane in spec.chunks_mut(cx * py) {
            for (y, row) in plane.chunks_mut(cx).enumerate() {
                groups[y].push(row);
            }
        }
        let (fwd, inv) = (self.fwd[1].as_deref(), self.inv[1].as_deref());
        let scratch_len = fwd
            .map_or(0, |f| f.get_inplace_scratch_len())
            .max(inv.map_or(0, |f| f.get_inplace_scratch_len()));
        let zero = C64::new(0.0, 0.0);
        let st = skewed(pz);
        groups.par_iter_mut().enumerate().for_each_init(
            || {
                (
                    vec![zero; BLOCK * st],
                    vec![zero; BLOCK * st],
                    vec![zero; scratch_len],
                )
            },
            |(a, k, scratch), (y, rows)| {
                let mut x0 = 0;
                while x0 < cx {
                    let w = BLOCK.min(cx - x0);
                    for b in 0..w {
                        a[b * st + nz..b * st + pz].fill(zero);
                        k[b * st + kz..b * st + pz].fill(zero);
                    }
                    for (z, row) in rows[..nz].iter().enumerate() {
                        for (b, &v) in row[x0..x0 + w].iter().enumerate() {
                            a[b * st + z] = v;
                        }
                    }
                    for z in 0..kz {
                        let row = &kernel[cx * (y + py * z) + x0..][..w];
                        for (b, &v) in row.iter().enumerate() {
                            k[b * st + z] = v;
                        }
                    }
                    for b in 0..w {
                        let col = &mut a[b * st..b * st + pz];
                        let kc = &mut k[b * st..b * st + pz];
                        if let Some(f) = fwd {
                            f.process_with_scratch(col, scratch);
                            f.process_with_scratch(kc, scratch);
                        }
                        for (u, v) in col.iter_mut().zip(kc.iter()) {
                            *u *= *v;
                        }
                        if let Some(f) = inv {
                            f.process_with_scratch(col, scratch);
                        }
                    }
                    for (p, row) in rows[..wz].iter_mut().enumerate() {
                        for (b, v) in row[x0..x0 + w].iter_mut().enumerate() {
                            *v = a[b * st + z0 + p];
                        }
                    }
                    x0 += w;
                }
            },
        );
    }

    /// Inverse transform along y and x of the first `dims[2]` planes of `spec` (already
    /// inverse-transformed along z), returning the window `offset .. offset + dims` (its z
    /// offset already applied), written in place into `spec`'s memory.
    fn inverse_xy(&self, mut spec: Vec<C64>, offset: [usize; 3], dims: [usize; 3]) -> Vec<f64> {
        let [px, py, _] = self.pad;
        let cx = self.cx;
        let [wx, wy, wz] = dims;
        let c2r = &self.c2r;
        // Each needed x line back to real, its window packed at the start of its own slot (a
        // slot of cx complex values holds px + 2 >= wx reals).
        let line_back =
            |line_buf: &mut [C64], real: &mut [f64], scratch: &mut [C64], slot: &mut [C64]| {
                line_buf.copy_from_slice(slot);
                // The true DC and Nyquist terms of a real signal are real; drop round-off.
                line_buf[0].im = 0.0;
                line_buf[cx - 1].im = 0.0;
                c2r.process_with_scratch(line_buf, real, scratch)
                    .expect("buffer sizes come from the plan");
                let win = &real[offset[0]..offset[0] + wx];
                for (c, pair) in slot.iter_mut().zip(win.chunks(2)) {
                    *c = C64::new(pair[0], pair.get(1).copied().unwrap_or(0.0));
                }
            };
        match (&self.inv[0], by_planes(wz)) {
            (Some(fft), true) => {
                // Plane by plane, y then x while the plane is still in cache.
                spec[..cx * py * wz].par_chunks_mut(cx * py).for_each_init(
                    || {
                        let (buf, scratch) = scratch_for(fft.as_ref());
                        let lines = (
                            vec![C64::new(0.0, 0.0); cx],
                            vec![0.0; px],
                            c2r.make_scratch_vec(),
                        );
                        (buf, scratch, lines)
                    },
                    |(buf, scratch, (line_buf, real, rscratch)), plane| {
                        let mut rows: Vec<&mut [C64]> = plane.chunks_mut(cx).collect();
                        columns(&mut rows, fft.as_ref(), buf, scratch);
                        for slot in rows.into_iter().skip(offset[1]).take(wy) {
                            line_back(line_buf, real, rscratch, slot);
                        }
                    },
                );
            }
            _ => {
                if let Some(fft) = &self.inv[0] {
                    y_pass(&mut spec, cx, py, wz, fft.as_ref());
                }
                spec[..cx * py * wz]
                    .par_chunks_mut(cx)
                    .enumerate()
                    .filter(|(line, _)| (offset[1]..offset[1] + wy).contains(&(line % py)))
                    .for_each_init(
                        || {
                            (
                                vec![C64::new(0.0, 0.0); cx],
                                vec![0.0; px],
                                c2r.make_scratch_vec(),
                            )
                        },
                        |(line_buf, real, scratch), (_, slot)| {
                            line_back(line_buf, real, scratch, slot)
                        },
                    );
            }
        }
        // Compact the windows, in order: line L = j + wy p goes to L * wx, which is never past
        // its own slot, src(L) = 2 cx (offset_y + j + py p) >= wx L, so no unread line is
        // overwritten. In waves: the lines L0 .. L1 with L1 wx <= src(L0) all land before every
        // source from L0 on, so a wave is copied in parallel.
        let mut out = complex_into_reals(spec);
        let src = |l: usize| 2 * cx * (offset[1] + l % wy + py * (l / wy));
        let lines = wy * wz;
        let mut l0 = 0;
        while l0 < lines {
            let s0 = src(l0);
            let l1 = (s0 / wx).min(lines);
            if l1 <= l0 + 1 {
                out.copy_within(s0..s0 + wx, wx * l0);
                l0 += 1;
                continue;
            }
            let (head, tail) = out.split_at_mut(s0);
            head[wx * l0..wx * l1]
                .par_chunks_mut(wx)
                .with_min_len(64)
                .enumerate()
                .for_each(|(t, d)| {
                    let s = src(l0 + t) - s0;
                    d.copy_from_slice(&tail[s..s + wx]);
                });
            l0 = l1;
        }
        out.truncate(wx * wy * wz);
        out.shrink_to_fit();
        out
    }
}

/// Whether `planes` planes are enough to process plane by plane in parallel (a few per thread).
fn by_planes(planes: usize) -> bool {
    planes >= 4 * rayon::current_num_threads()
}

/// `n` zero complex values, allocated zeroed (the pages are mapped on first write, not
/// written twice).
fn zeroed_complex(n: usize) -> Vec<C64> {
    let v = vec![0.0f64; 2 * n];
    if v.capacity() != 2 * n {
        // Not expected from `vec!`; keep the safe path.
        return vec![C64::new(0.0, 0.0); n];
    }
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: `Complex<f64>` is `#[repr(C)] { re: f64, im: f64 }`: size 16 and alignment 8,
    // the layout of `[f64; 2]`. The allocation of `2 n` f64 (capacity `2 n`, checked above) is
    // therefore exactly an allocation of `n` complex values, all zero (0.0 + 0.0i).
    unsafe { Vec::from_raw_parts(v.as_mut_ptr().cast::<C64>(), n, n) }
}

/// The same memory as `2 * len` reals (`re, im, re, im, …`), without a copy.
fn complex_into_reals(v: Vec<C64>) -> Vec<f64> {
    let mut v = std::mem::ManuallyDrop::new(v);
    let (ptr, len, cap) = (v.as_mut_ptr(), v.len(), v.capacity());
    // SAFETY: `Complex<f64>` is `#[repr(C)] { re: f64, im: f64 }` (size 16, alignment 8), so
    // an allocation of `cap` complex values is one of `2 cap` f64 with the same size and
    // alignment, and its first `len` complex values are `2 len` initialised f64.
    unsafe { Vec::from_raw_parts(ptr.cast::<f64>(), 2 * len, 2 * cap) }
}

/// Valid 2D correlations summed over layers, by real FFTs of the layers: for `f` of dims
/// `[fx, fy, nz]` and `h` of dims `[hx, hy, nz]` (the same number of layers, `hx <= fx`,
/// `hy <= fy`),
///
/// ```text
/// out[i + ox * j] = sum over k, m < hx, n < hy of h[m, n, k] * f[i + m, j + n, k]
/// ```
///
/// for `i < ox = fx - hx + 1`, `j < oy = fy - hy + 1`; returns the values and `[ox, oy]`.
/// This is the slice at zero offset along z of the 3D correlation of `f` with `h` (the 3D
/// convolution of `f` with [`flip`]`(h)` read at `z = nz - 1`), computed as forward 2D
/// transforms of each layer, a sum of the products in frequency space and one inverse 2D
/// transform: no padding along z and no 3D transform. Only the valid part (where `h` lies
/// wholly inside `f`) is returned, so each axis is padded to `fx` (`fy`) only, not
/// `fx + hx - 1`. Layers where either grid is all zero are skipped.
pub fn correlate_layers(
    f: &[f64],
    f_dims: [usize; 3],
    h: &[f64],
    h_dims: [usize; 3],
) -> Result<(Vec<f64>, [usize; 2])> {
    check_dims("grid", f, f_dims)?;
    check_dims("kernel", h, h_dims)?;
    let [fx, fy, nz] = f_dims;
    let [hx, hy, hz] = h_dims;
    if hz != nz || hx > fx || hy > fy {
        return Err(Error::Invalid(format!(
            "layered correlation needs a kernel {h_dims:?} with as many layers as the grid \
             {f_dims:?} and no larger in x and y"
        )));
    }
    let (ox, oy) = (fx - hx + 1, fy - hy + 1);
    let (px, py) = (fast_even_len(fx), fast_len(fy));
    let cx = px / 2 + 1;
    cx.checked_mul(py)
        .filter(|&n| n <= MAX_SPECTRUM)
        .ok_or_else(|| {
            Error::Invalid(format!(
                "correlating layers of {f_dims:?} needs planes of {px} x {py}, too large"
            ))
        })?;
    let (fl, hl) = (fx * fy, hx * hy);
    let layers: Vec<usize> = (0..nz)
        .filter(|&k| {
            h[hl * k..hl * (k + 1)].iter().any(|&v| v != 0.0)
                && f[fl * k..fl * (k + 1)].iter().any(|&v| v != 0.0)
        })
        .collect();
    if layers.is_empty() {
        return Ok((vec![0.0; ox * oy], [ox, oy]));
    }
    let mut rplanner = RealFftPlanner::<f64>::new();
    let (r2c, c2r) = (rplanner.plan_fft_forward(px), rplanner.plan_fft_inverse(px));
    let mut planner = FftPlanner::<f64>::new();
    let (yf, yi) = if py > 1 {
        (
            Some(planner.plan_fft_forward(py)),
            Some(planner.plan_fft_inverse(py)),
        )
    } else {
        (None, None)
    };
    let zero = C64::new(0.0, 0.0);
    // Zero-padded 2D half-spectrum of one layer (dims `[nx, ny]`) into `spec`.
    let transform = |layer: &[f64], nx: usize, ny: usize, spec: &mut [C64], w: &mut Work| {
        for (j, out) in spec.chunks_mut(cx).enumerate() {
            if j < ny {
                w.real[..nx].copy_from_slice(&layer[nx * j..][..nx]);
                w.real[nx..].fill(0.0);
                r2c.process_with_scratch(&mut w.real, out, &mut w.rscratch)
                    .expect("buffer sizes come from the plan");
            } else {
                out.fill(zero);
            }
        }
        if let Some(fft) = &yf {
            let mut rows: Vec<&mut [C64]> = spec.chunks_mut(cx).collect();
            columns(&mut rows, fft.as_ref(), &mut w.buf, &mut w.scratch);
        }
    };
    let new_work = || Work {
        real: vec![0.0; px],
        rscratch: r2c.make_scratch_vec(),
        buf: vec![zero; BLOCK * skewed(py)],
        scratch: vec![zero; yf.as_ref().map_or(0, |f| f.get_inplace_scratch_len())],
        fs: vec![zero; cx * py],
        hs: vec![zero; cx * py],
        acc: vec![zero; cx * py],
    };
    let mut acc = layers
        .par_iter()
        .fold(new_work, |mut w, &k| {
            let (mut fs, mut hs) = (std::mem::take(&mut w.fs), std::mem::take(&mut w.hs));
            transform(&f[fl * k..fl * (k + 1)], fx, fy, &mut fs, &mut w);
            transform(&h[hl * k..hl * (k + 1)], hx, hy, &mut hs, &mut w);
            // Correlation: F times the conjugate of H.
            for ((a, u), v) in w.acc.iter_mut().zip(&fs).zip(&hs) {
                *a += u * v.conj();
            }
            (w.fs, w.hs) = (fs, hs);
            w
        })
        .map(|w| w.acc)
        .reduce_with(|mut a, b| {
            for (u, v) in a.iter_mut().zip(&b) {
                *u += v;
            }
            a
        })
        .unwrap_or_else(|| vec![zero; cx * py]);
    // One inverse 2D transform.
    if let Some(fft) = &yi {
        let mut rows: Vec<&mut [C64]> = acc.chunks_mut(cx).collect();
        let mut buf = vec![zero; BLOCK * skewed(py)];
        let mut scratch = vec![zero; fft.get_inplace_scratch_len()];
        columns(&mut rows, fft.as_ref(), &mut buf, &mut scratch);
    }
    let scale = 1.0 / (px * py) as f64;
    let mut out = vec![0.0; ox * oy];
    out.par_chunks_mut(ox)
        .zip(acc.par_chunks(cx))
        .for_each_init(
            || (vec![zero; cx], vec![0.0; px], c2r.make_scratch_vec()),
            |(line, real, scratch), (row, spec)| {
                line.copy_from_slice(spec);
                line[0].im = 0.0;
                line[cx - 1].im = 0.0;
                c2r.process_with_scratch(line, real, scratch)
                    .expect("buffer sizes come from the plan");
                for (o, &v) in row.iter_mut().zip(real.iter()) {
                    *o = v * scale;
                }
            },
        );
    Ok((out, [ox, oy]))
}

/// Per-thread buffers of [`correlate_layers`].
struct Work {
    real: Vec<f64>,
    rscratch: Vec<C64>,
    buf: Vec<C64>,
    scratch: Vec<C64>,
    fs: Vec<C64>,
    hs: Vec<C64>,
    acc: Vec<C64>,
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

fn scratch_for(fft: &dyn Fft<f64>) -> (Vec<C64>, Vec<C64>) {
    (
        vec![C64::new(0.0, 0.0); BLOCK * skewed(fft.len())],
        vec![C64::new(0.0, 0.0); fft.get_inplace_scratch_len()],
    )
}

/// Transform the columns of `rows` (row `r` is element `r` of each column), `BLOCK` columns at
/// a time: gather (into columns [`skewed`] apart in `buf`), transform, scatter.
fn columns(rows: &mut [&mut [C64]], fft: &dyn Fft<f64>, buf: &mut [C64], scratch: &mut [C64]) {
    let n = rows.len();
    debug_assert_eq!(n, fft.len());
    let st = skewed(n);
    let width = rows[0].len();
    let mut x0 = 0;
    while x0 < width {
        let w = BLOCK.min(width - x0);
        for (r, row) in rows.iter().enumerate() {
            for (b, &v) in row[x0..x0 + w].iter().enumerate() {
                buf[b * st + r] = v;
            }
        }
        for b in 0..w {
            fft.process_with_scratch(&mut buf[b * st..b * st + n], scratch);
        }
        for (r, row) in rows.iter_mut().enumerate() {
            for (b, v) in row[x0..x0 + w].iter_mut().enumerate() {
                *v = buf[b * st + r];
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
    fn r2c_path_matches_direct_sum_on_odd_even_and_non_cubic_grids() {
        // Odd and even sizes on every axis, kernels larger than inputs, flat and tall grids.
        check_against_direct([5, 3, 7], [2, 6, 3], 40);
        check_against_direct([6, 4, 2], [3, 3, 3], 41);
        check_against_direct([1, 5, 4], [4, 1, 2], 42);
        check_against_direct([8, 2, 1], [3, 2, 1], 43);
        check_against_direct([9, 7, 11], [4, 5, 6], 44);
        check_against_direct([3, 12, 5], [7, 2, 9], 45);
        check_against_direct([2, 2, 13], [2, 3, 1], 46);
        check_against_direct([15, 1, 6], [1, 1, 5], 47);
    }

    #[test]
    fn plane_by_plane_passes_match_the_direct_sum() {
        // Enough planes for the plane-parallel x-y passes whatever the thread count, and a
        // window of few planes (the line-parallel inverse).
        let nz = 4 * rayon::current_num_threads() + 1;
        check_against_direct([5, 4, nz], [2, 3, 2], 80);
        check_against_direct([4, 3, nz], [3, 1, nz], 81);
        let (ad, bd) = ([6, 5, nz], [3, 2, 3]);
        let a = noise(ad.iter().product(), 82);
        let b = noise(bd.iter().product(), 83);
        let (slow, f) = convolve_direct(&a, ad, &b, bd).unwrap();
        let w = Convolver::new(&b, bd, ad)
            .unwrap()
            .convolve_window(&a, [1, 1, 2], [4, 3, 2])
            .unwrap();
        for k in 0..2 {
            for j in 0..3 {
                for i in 0..4 {
                    let y = slow[1 + i + f[0] * (1 + j + f[1] * (2 + k))];
                    assert!((w[i + 4 * (j + 3 * k)] - y).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn windows_match_the_direct_sum() {
        for (ad, bd, seed) in [
            ([7, 6, 5], [3, 4, 2], 50),
            ([4, 9, 3], [5, 2, 6], 51),
            ([6, 5, 1], [3, 3, 1], 52),
        ] {
            let a = noise(ad.iter().product(), seed);
            let b = noise(bd.iter().product(), seed + 1);
            let (slow, f) = convolve_direct(&a, ad, &b, bd).unwrap();
            let conv = Convolver::new(&b, bd, ad).unwrap();
            let windows = [
                ([0, 0, 0], f),
                ([1, 2, 0], [f[0] - 2, f[1] - 2, f[2]]),
                ([f[0] - 1, 0, f[2] - 1], [1, f[1], 1]),
                ([2, 1, 1.min(f[2] - 1)], [3, 2, f[2] - 1.min(f[2] - 1)]),
            ];
            for (o, d) in windows {
                let w = conv.convolve_window(&a, o, d).unwrap();
                assert_eq!(w.len(), d.iter().product::<usize>());
                for k in 0..d[2] {
                    for j in 0..d[1] {
                        for i in 0..d[0] {
                            let x = w[i + d[0] * (j + d[1] * k)];
                            let y = slow[o[0] + i + f[0] * (o[1] + j + f[1] * (o[2] + k))];
                            assert!((x - y).abs() < 1e-12, "{ad:?} * {bd:?} window {o:?} {d:?}");
                        }
                    }
                }
            }
            // Centred reads are the window at the centre.
            let c = [bd[0] / 2, bd[1] / 2, bd[2] / 2];
            let w = conv.convolve_centered(&a, c).unwrap();
            assert_eq!(w, conv.convolve_window(&a, c, ad).unwrap());
        }
    }

    /// Brute-force layered valid correlation.
    fn correlate_layers_direct(f: &[f64], fd: [usize; 3], h: &[f64], hd: [usize; 3]) -> Vec<f64> {
        let (ox, oy) = (fd[0] - hd[0] + 1, fd[1] - hd[1] + 1);
        let mut out = vec![0.0; ox * oy];
        for j in 0..oy {
            for i in 0..ox {
                let mut s = 0.0;
                for k in 0..fd[2] {
                    for n in 0..hd[1] {
                        for m in 0..hd[0] {
                            s += h[m + hd[0] * (n + hd[1] * k)]
                                * f[i + m + fd[0] * (j + n + fd[1] * k)];
                        }
                    }
                }
                out[i + ox * j] = s;
            }
        }
        out
    }

    #[test]
    fn layered_correlation_matches_brute_force_and_the_3d_slice() {
        for (fd, hd, seed) in [
            ([9, 7, 4], [3, 2, 4], 60),
            ([10, 8, 3], [10, 1, 3], 61),
            ([5, 6, 1], [2, 6, 1], 62),
            ([13, 11, 6], [4, 5, 6], 63),
            ([1, 4, 2], [1, 3, 2], 64),
            ([8, 8, 5], [1, 1, 5], 65),
        ] {
            let mut f = noise(fd.iter().product(), seed);
            let h = noise(hd.iter().product(), seed + 1);
            // An empty layer of f is skipped and must not matter.
            if fd[2] > 2 {
                f[fd[0] * fd[1]..2 * fd[0] * fd[1]].fill(0.0);
            }
            let (fast, od) = correlate_layers(&f, fd, &h, hd).unwrap();
            assert_eq!(od, [fd[0] - hd[0] + 1, fd[1] - hd[1] + 1]);
            let slow = correlate_layers_direct(&f, fd, &h, hd);
            let scale: f64 =
                f.iter().map(|v| v.abs()).sum::<f64>() * h.iter().map(|v| v.abs()).sum::<f64>();
            for (x, y) in fast.iter().zip(&slow) {
                assert!((x - y).abs() < 1e-12 * scale, "{fd:?} * {hd:?}: {x} vs {y}");
            }
            // The same values as the 3D convolution with the flipped kernel at z = nz - 1.
            let (full, d) = convolve(&f, fd, &flip(&h, hd).unwrap(), hd).unwrap();
            for j in 0..od[1] {
                for i in 0..od[0] {
                    let v = full[i + hd[0] - 1 + d[0] * (j + hd[1] - 1 + d[1] * (hd[2] - 1))];
                    assert!((v - fast[i + od[0] * j]).abs() < 1e-9 * scale);
                }
            }
        }
        // All-zero operands and bad shapes.
        let (z, _) = correlate_layers(&[0.0; 12], [3, 2, 2], &[1.0; 2], [1, 1, 2]).unwrap();
        assert!(z.iter().all(|&v| v == 0.0));
        assert!(correlate_layers(&[0.0; 12], [3, 2, 2], &[1.0; 3], [1, 1, 3]).is_err());
        assert!(correlate_layers(&[0.0; 12], [3, 2, 2], &[1.0; 8], [4, 1, 2]).is_err());
    }

    #[test]
    fn layered_occupancy_counts_are_exact() {
        let (fd, hd) = ([17, 14, 9], [6, 5, 9]);
        let f: Vec<f64> = noise(fd.iter().product(), 70)
            .iter()
            .map(|&v| (v > 0.3) as u8 as f64)
            .collect();
        let h: Vec<f64> = noise(hd.iter().product(), 71)
            .iter()
            .map(|&v| (v > 0.5) as u8 as f64)
            .collect();
        let (fast, _) = correlate_layers(&f, fd, &h, hd).unwrap();
        let slow = correlate_layers_direct(&f, fd, &h, hd);
        for (x, y) in fast.iter().zip(&slow) {
            assert_eq!(x.round(), *y);
            assert_eq!(*x > 0.5, *y > 0.0);
        }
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
