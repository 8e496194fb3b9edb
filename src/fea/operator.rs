//! Matrix-free fine-level stiffness operator: `y = K(s) x` element by element over the grid, in parallel.
//!
//! Every element shares one stiffness matrix scaled by its element scale `s_e`. Work is split
//! into slabs of elements along the last axis; slabs of one parity touch disjoint node layers,
//! so two passes scatter without locks. Fixed dofs act as identity rows and columns.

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
            apply_elements::<2, 8>(self.lat, self.ke, self.scale, x, y);
        } else {
            apply_elements::<3, 24>(self.lat, self.ke, self.scale, x, y);
        }
    }

    /// The diagonal of `K` with fixed dofs set to 1.
    pub fn diagonal(&self) -> Vec<f64> {
        let mut d = vec![0.0; self.lat.num_dofs()];
        let ndof = self.lat.dim << self.lat.dim;
        let diag: Vec<f64> = (0..ndof).map(|r| self.ke[r * ndof + r]).collect();
        for_each_element_scatter(self.lat, self.lat.dim, &mut d, |e, _nodes, out| {
            for (o, k) in out.iter_mut().zip(&diag) {
                *o = self.scale[e] * k;
            }
        });
        for &f in self.fixed {
            d[f] = 1.0;
        }
        d
    }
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
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn element_kernel_avx2<const NE: usize>(
    k: &[[f64; NE]; NE],
    ue: &[f64; NE],
    s: f64,
    out: &mut [f64; NE],
) {
    element_kernel(k, ue, s, out);
}

/// Parallel dot product.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.par_chunks(8192)
        .zip(b.par_chunks(8192))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .sum()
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
