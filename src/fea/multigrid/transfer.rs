//! Transfer operators between multigrid levels: prolongation `P` by (bi/tri)linear
//! interpolation in index space and restriction by its exact transpose `Pᵀ`.
//!
//! Fine node `i` sits at coarse position `i / 2` along each axis, and coarse lattices have
//! `ceil(n / 2)` elements per axis (a coarse element may reach past the domain; its missing
//! children contribute nothing). Fixed fine dofs are masked out of `P`, and dead coarse dofs out
//! of `Pᵀ`. Each transfer has a row-by-row 2D path, a line-by-line 3D path (combine the
//! neighbouring lines along y and z first, then interpolate along the line) and a
//! dimension-generic reference.

use rayon::prelude::*;

use crate::fea::lattice::Lattice;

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
pub(super) fn prolong_weights(
    c: [usize; 3],
    dim: usize,
    coarse: &Lattice,
) -> ([(usize, f64); 8], usize) {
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
        prolong_add_3d(fine, coarse, xc, xf, mask);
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

/// The coarse lines (index along y and z) that fine line `(j, k)` interpolates from, with
/// weights: up to four.
fn coarse_lines(j: usize, k: usize, cy: usize) -> ([(usize, f64); 4], usize) {
    let (py, ny) = prolong_1d(j);
    let (pz, nz) = prolong_1d(k);
    let mut v = [(0usize, 0.0); 4];
    let mut n = 0;
    for &(kz, wz) in &pz[..nz] {
        for &(ky, wy) in &py[..ny] {
            v[n] = (ky + cy * kz, wy * wz);
            n += 1;
        }
    }
    (v, n)
}

/// [`prolong_add`] in 3D: combine the (up to four) coarse lines around each fine line, then
/// interpolate along the line.
fn prolong_add_3d(fine: &Lattice, coarse: &Lattice, xc: &[f64], xf: &mut [f64], mask: &[bool]) {
    let [fx, fy, fz] = fine.nodes_per_axis();
    let [cx, cy, _] = coarse.nodes_per_axis();
    let (fline, cline) = (3 * fx, 3 * cx);
    let lpt = crate::fea::operator::rows_per_task(fy * fz, 4 * fline);
    xf.par_chunks_mut(fline * lpt)
        .zip(mask.par_chunks(fline * lpt))
        .enumerate()
        .for_each(|(c, (xs, ms))| {
            let mut comb = vec![0.0; cline];
            for (r, (xline, mline)) in xs
                .chunks_exact_mut(fline)
                .zip(ms.chunks_exact(fline))
                .enumerate()
            {
                let l = c * lpt + r;
                let (lines, n) = coarse_lines(l % fy, l / fy, cy);
                comb.fill(0.0);
                for &(q, w) in &lines[..n] {
                    for (o, v) in comb.iter_mut().zip(&xc[q * cline..(q + 1) * cline]) {
                        *o += w * v;
                    }
                }
                for i in 0..fx {
                    for a in 0..3 {
                        let v = if i % 2 == 0 {
                            comb[3 * (i / 2) + a]
                        } else {
                            0.5 * (comb[3 * (i / 2) + a] + comb[3 * (i / 2 + 1) + a])
                        };
                        let g = 3 * i + a;
                        xline[g] = if mline[g] { 0.0 } else { xline[g] + v };
                    }
                }
            }
        });
}

/// The dimension-generic [`prolong_add`] (the reference for the 2D and 3D paths).
#[cfg(test)]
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
        restrict_3d(fine, coarse, rf, sub, rc, mask);
    }
}

/// `out += w (rf − sub)` over `span` of the fine vectors (`sub` absent: zero).
#[inline]
fn add_scaled_span(
    out: &mut [f64],
    w: f64,
    rf: &[f64],
    sub: Option<&[f64]>,
    span: std::ops::Range<usize>,
) {
    match sub {
        Some(ax) => {
            for ((o, v), a) in out.iter_mut().zip(&rf[span.clone()]).zip(&ax[span]) {
                *o += w * (v - a);
            }
        }
        None => {
            for (o, v) in out.iter_mut().zip(&rf[span]) {
                *o += w * v;
            }
        }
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
                    add_scaled_span(&mut comb, w, rf, sub, q * frow..(q + 1) * frow);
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

/// [`restrict`] in 3D (of `rf − sub`): combine the (up to nine) fine lines around each coarse
/// line, then along the line.
fn restrict_3d(
    fine: &Lattice,
    coarse: &Lattice,
    rf: &[f64],
    sub: Option<&[f64]>,
    rc: &mut [f64],
    mask: &[bool],
) {
    let [fx, fy, fz] = fine.nodes_per_axis();
    let [cx, cy, cz] = coarse.nodes_per_axis();
    let (fline, cline) = (3 * fx, 3 * cx);
    let lpt = crate::fea::operator::rows_per_task(cy * cz, 9 * fline);
    rc.par_chunks_mut(cline * lpt)
        .zip(mask.par_chunks(cline * lpt))
        .enumerate()
        .for_each(|(c, (rs, ms))| {
            let mut comb = vec![0.0; fline];
            for (r, (rline, mline)) in rs
                .chunks_exact_mut(cline)
                .zip(ms.chunks_exact(cline))
                .enumerate()
            {
                let l = c * lpt + r;
                let (ry, ny) = restrict_1d(l % cy, fy, false);
                let (rz, nz) = restrict_1d(l / cy, fz, false);
                comb.fill(0.0);
                for &(k, wz) in &rz[..nz] {
                    for &(j, wy) in &ry[..ny] {
                        let (q, w) = (j + fy * k, wy * wz);
                        add_scaled_span(&mut comb, w, rf, sub, q * fline..(q + 1) * fline);
                    }
                }
                for ci in 0..cx {
                    let fi = 2 * ci;
                    for a in 0..3 {
                        let mut v = if fi < fx { comb[3 * fi + a] } else { 0.0 };
                        if fi >= 1 && fi - 1 < fx {
                            v += 0.5 * comb[3 * (fi - 1) + a];
                        }
                        if fi + 1 < fx {
                            v += 0.5 * comb[3 * (fi + 1) + a];
                        }
                        let g = 3 * ci + a;
                        rline[g] = if mline[g] { 0.0 } else { v };
                    }
                }
            }
        });
}

/// The dimension-generic [`restrict`] of `rf − sub` (the reference for the 2D and 3D paths).
#[cfg(test)]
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

    /// The 2D and 3D transfers agree with the dimension-generic ones, for odd element counts
    /// and lattices one element thick too.
    #[test]
    fn planar_and_spatial_transfers_match_the_generic_ones() {
        let planar = [[7, 5, 1], [1, 1, 1], [6, 1, 1], [1, 4, 1], [12, 9, 1]].map(|e| (2, e));
        let spatial = [
            [5, 4, 3],
            [1, 1, 1],
            [6, 1, 1],
            [1, 3, 1],
            [1, 1, 4],
            [8, 7, 9],
        ];
        for (dim, elems) in planar.into_iter().chain(spatial.map(|e| (3, e))) {
            let fine = Lattice::new(dim, elems);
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
            let (mut p0, mut p1) = (x.clone(), x.clone());
            prolong_add_generic(&fine, &coarse, &xc, &mut p0, &mask);
            prolong_add(&fine, &coarse, &xc, &mut p1, &mask);
            assert!(close(&p0, &p1), "{elems:?}: prolongation");
            let (mut r0, mut r1) = (vec![0.0; nc], vec![1.0; nc]);
            restrict_generic(&fine, &coarse, &x, Some(&xs), &mut r0, &cmask);
            restrict_impl(&fine, &coarse, &x, Some(&xs), &mut r1, &cmask);
            assert!(close(&r0, &r1), "{elems:?}: restriction");
        }
    }
}
