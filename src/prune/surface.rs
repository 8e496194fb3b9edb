//! The smooth boundary of a maximal element: the zero level of the constraints' combined continuous margin.
//!
//! g(x) = max_i (g*_i(x) + r_i), with r_i the certification radius of constraint i's mode, and
//! the domain's own margin ±h; the exported surface is {g = 0}, second-order accurate where the
//! margins are smooth. The margins are evaluated only in a band of two cells around the
//! boundary of the occupied cells; cells farther in or out take ±3h, so the level set cannot
//! move by more than the band.
//!
//! **What is evaluated.** The surface depends on the sign of g at every cell of the band and on
//! its value only at cells with a lattice neighbour (along an edge of the isosurface's
//! tetrahedra) of the other sign. [`smooth_surface`] therefore decides signs first, by blocks
//! of 8³, 4³ and 2³ cells where bounds of the margins over a ball around the block's centre
//! ([`PointwiseConstraint::margin_bounds`]) leave no doubt, then cell by cell with the margins
//! worked out only as far as the sign needs ([`PointwiseConstraint::margin_until`]), and
//! evaluates the margins in full at the cells next to a sign change only. Constraints whose
//! margin is below −h over a whole block are skipped there (the domain's −h is the larger). The
//! signs are those of the margins in full and the values those of [`smooth_surface_reference`]
//! (which evaluates every margin of every band cell) to within the margins' tolerance of 1e-12
//! of the geometry's size: the two surfaces agree to rounding.
//!
//! **Layout.** The values are kept only at the cells that have one (a bit per cell, and a value
//! found by the rank of its bit), not as a field over the grid; the cells next to a sign change
//! are found a word of 64 cells at a time, comparing the sides' bits with those of the rows of
//! the fourteen lattice neighbours.

use rayon::prelude::*;

use crate::error::Result;
use crate::geom::{self, GridSpec, Occupancy, ScalarField, TriMesh};
use crate::prune::{MarginAt, MaximalElement, Mode, PointwiseConstraint};

/// The zero level of the combined margin of `constraints` around `max`'s occupied cells.
pub fn smooth_surface(
    max: &MaximalElement,
    constraints: &[(Box<dyn PointwiseConstraint>, Mode)],
) -> Result<TriMesh> {
    let spec = max.occupancy.spec;
    let h = spec.spacing;
    let (inside, values) = smooth_sides(max, constraints);
    geom::isosurface::isosurface_of_sides(
        &spec,
        &inside,
        |i| match values.get(i) {
            Some(v) => v,
            None if inside[i] => 3.0 * h,
            None => -3.0 * h,
        },
        0.0,
    )
}

/// [`smooth_surface`] by the first method: every margin of every cell of the band, in full.
#[doc(hidden)]
pub fn smooth_surface_reference(
    max: &MaximalElement,
    constraints: &[(Box<dyn PointwiseConstraint>, Mode)],
) -> Result<TriMesh> {
    let occ = &max.occupancy;
    let spec = occ.spec;
    let h = spec.spacing;
    let boundary = |cells: Vec<bool>| geom::Occupancy { spec, cells }.dilate(2).cells;
    let near = boundary(occ.boundary());
    let outside_near = boundary(occ.complement().boundary());
    let values: Vec<f64> = (0..spec.len())
        .into_par_iter()
        .map(|i| {
            if !(near[i] || outside_near[i]) {
                return if occ.cells[i] { 3.0 * h } else { -3.0 * h };
            }
            let x = spec.center_of(i);
            let mut g: f64 = if max.domain.cells[i] { -h } else { h };
            for ((c, mode), p) in constraints.iter().zip(&max.provenance) {
                let gi = match c.margin(x) {
                    Some(m) => m + mode.radius(&spec),
                    None => {
                        if p.removed[i] {
                            0.5 * h
                        } else {
                            -0.5 * h
                        }
                    }
                };
                g = g.max(gi);
            }
            -g
        })
        .collect();
    geom::isosurface::isosurface(&ScalarField { spec, values }, 0.0)
}

/// Cells as bits, row by row (rows along x of `w` words each).
struct Bits {
    w: usize,
    data: Vec<u64>,
}

impl Bits {
    fn pack(cells: &[bool], nx: usize) -> Bits {
        let w = nx.div_ceil(64);
        let rows = cells.len() / nx.max(1);
        let mut data = vec![0u64; w * rows];
        data.par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(r, out)| {
                for (wi, chunk) in cells[r * nx..(r + 1) * nx].chunks(64).enumerate() {
                    out[wi] = chunk
                        .iter()
                        .enumerate()
                        .fold(0u64, |v, (b, &c)| v | (c as u64) << b);
                }
            });
        Bits { w, data }
    }

    #[inline]
    fn get(&self, row: usize, i: usize) -> bool {
        (self.data[row * self.w + i / 64] >> (i % 64)) & 1 != 0
    }

    /// Bits `i0 .. i0 + n` of `row` (all in one word: `i0 % 64 + n <= 64`).
    #[inline]
    fn span(&self, row: usize, i0: usize, n: usize) -> u64 {
        let v = self.data[row * self.w + i0 / 64] >> (i0 % 64);
        if n >= 64 { v } else { v & ((1u64 << n) - 1) }
    }
}

/// Values at some of the cells of a grid: a bit per cell (by cell index), the number of bits
/// set in the words before each word, and the values in cell order. A value is found by the
/// rank of its bit, so only the cells that have one take memory.
struct Sparse {
    bits: Vec<u64>,
    before: Vec<usize>,
    values: Vec<f64>,
}

impl Sparse {
    /// The values of `entries` (cell, value), in increasing cell order, over `len` cells.
    fn new(len: usize, entries: impl Iterator<Item = (usize, f64)>) -> Sparse {
        let mut bits = vec![0u64; len.div_ceil(64)];
        let mut values = Vec::new();
        for (i, v) in entries {
            bits[i / 64] |= 1 << (i % 64);
            values.push(v);
        }
        let mut before = Vec::with_capacity(bits.len());
        let mut n = 0;
        for w in &bits {
            before.push(n);
            n += w.count_ones() as usize;
        }
        Sparse {
            bits,
            before,
            values,
        }
    }

    /// The value of cell `i`, if it has one.
    #[inline]
    fn get(&self, i: usize) -> Option<f64> {
        let (w, b) = (i / 64, i % 64);
        let word = self.bits[w];
        if (word >> b) & 1 == 0 {
            return None;
        }
        let below = (word & ((1u64 << b) - 1)).count_ones() as usize;
        Some(self.values[self.before[w] + below])
    }
}

/// The union of two lists of (cell, value) in increasing cell order with no cell in both, in
/// increasing cell order.
fn merge_by_cell(
    a: impl Iterator<Item = (usize, f64)>,
    b: impl Iterator<Item = (usize, f64)>,
) -> impl Iterator<Item = (usize, f64)> {
    let (mut a, mut b) = (a.peekable(), b.peekable());
    std::iter::from_fn(move || match (a.peek(), b.peek()) {
        (Some(x), Some(y)) if x.0 < y.0 => a.next(),
        (Some(_), Some(_)) => b.next(),
        (Some(_), None) => a.next(),
        (None, _) => b.next(),
    })
}

/// The band of [`smooth_surface_reference`] as bits: the cells within two face steps (in the
/// grid) of a boundary cell of the occupancy or of its complement, that is of a cell with a face
/// neighbour of the other state or off the grid (z neighbours do not exist on planar grids).
fn band(occ: &Occupancy) -> Bits {
    let spec = occ.spec;
    let [nx, ny, nz] = spec.dims;
    let planar = spec.is_planar();
    let o = Bits::pack(&occ.cells, nx);
    let w = o.w;
    let rows = ny * nz;
    let last = if nx % 64 == 0 {
        !0u64
    } else {
        (1u64 << (nx % 64)) - 1
    };
    // Row shifted one cell up (bit i takes bit i - 1) and down (bit i takes bit i + 1).
    let up = |r: &[u64], wi: usize| (r[wi] << 1) | if wi > 0 { r[wi - 1] >> 63 } else { 0 };
    let down =
        |r: &[u64], wi: usize| (r[wi] >> 1) | if wi + 1 < r.len() { r[wi + 1] << 63 } else { 0 };
    let mut b = vec![0u64; w * rows];
    b.par_chunks_mut(w).enumerate().for_each(|(row, out)| {
        let (j, k) = (row % ny, row / ny);
        let cur = &o.data[row * w..(row + 1) * w];
        let border = j == 0 || j + 1 == ny || (!planar && (k == 0 || k + 1 == nz));
        for wi in 0..w {
            let mask = if wi + 1 == w { last } else { !0 };
            if border {
                out[wi] = mask;
                continue;
            }
            let c = cur[wi];
            let mut d = (c ^ up(cur, wi)) | (c ^ down(cur, wi));
            if wi == 0 {
                d |= 1;
            }
            if wi + 1 == w {
                d |= 1u64 << ((nx - 1) % 64);
            }
            d |= c ^ o.data[(row - 1) * w + wi];
            d |= c ^ o.data[(row + 1) * w + wi];
            if !planar {
                d |= c ^ o.data[(row - ny) * w + wi];
                d |= c ^ o.data[(row + ny) * w + wi];
            }
            out[wi] = d & mask;
        }
    });
    let dilate = |src: &[u64]| -> Vec<u64> {
        let mut out = vec![0u64; w * rows];
        out.par_chunks_mut(w).enumerate().for_each(|(row, out)| {
            let (j, k) = (row % ny, row / ny);
            let cur = &src[row * w..(row + 1) * w];
            for wi in 0..w {
                let mask = if wi + 1 == w { last } else { !0 };
                let mut d = cur[wi] | up(cur, wi) | down(cur, wi);
                if j > 0 {
                    d |= src[(row - 1) * w + wi];
                }
                if j + 1 < ny {
                    d |= src[(row + 1) * w + wi];
                }
                if k > 0 {
                    d |= src[(row - ny) * w + wi];
                }
                if k + 1 < nz {
                    d |= src[(row + ny) * w + wi];
                }
                out[wi] = d & mask;
            }
        });
        out
    };
    Bits {
        w,
        data: dilate(&dilate(&b)),
    }
}

/// The cells marked in `cells` and not in `skip` (bits, rows as [`band`]'s) whose side in `ins`
/// (the same rows) differs from that of a lattice neighbour on the grid along an edge of the isosurface's
/// tetrahedra ([`EDGES`]), in increasing cell order; a word of 64 cells at a time.
fn next_to_a_change(cells: &Bits, skip: &[u64], ins: &Bits, dims: [usize; 3]) -> Vec<usize> {
    let [nx, ny, nz] = dims;
    let w = cells.w;
    let todo_rows: Vec<Vec<usize>> = (0..ny * nz)
        .into_par_iter()
        .map(|row| {
            let (j, k) = (row % ny, row / ny);
            let mut out = Vec::new();
            for wi in 0..w {
                let mut todo = cells.data[row * w + wi] & !skip[row * w + wi];
                if todo == 0 {
                    continue;
                }
                let here = ins.data[row * w + wi];
                let mut change = 0u64;
                for e in EDGES {
                    let (jj, kk) = (j as i64 + e[1], k as i64 + e[2]);
                    if jj < 0 || kk < 0 || jj >= ny as i64 || kk >= nz as i64 {
                        continue;
                    }
                    let r = &ins.data[(jj as usize + ny * kk as usize) * w..][..w];
                    // The neighbours' bits under the cells', and the cells whose neighbour
                    // is off the grid along x.
                    let there = match e[0] {
                        1 => (r[wi] >> 1) | if wi + 1 < w { r[wi + 1] << 63 } else { 0 },
                        -1 => (r[wi] << 1) | if wi > 0 { r[wi - 1] >> 63 } else { 0 },
                        _ => r[wi],
                    };
                    let off = match e[0] {
                        1 if wi + 1 == w => 1u64 << ((nx - 1) % 64),
                        -1 if wi == 0 => 1,
                        _ => 0,
                    };
                    change |= (here ^ there) & !off;
                }
                todo &= change;
                while todo != 0 {
                    let i = wi * 64 + todo.trailing_zeros() as usize;
                    todo &= todo - 1;
                    out.push(row * nx + i);
                }
            }
            out
        })
        .collect();
    todo_rows.concat()
}

/// A block's sign: every band cell in it inside, outside, neither known, or no band cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sign {
    Inside,
    Outside,
    Mixed,
    Empty,
}

/// A block's decision: its sign and the constraints (bits, the first 64) below −h all over it.
#[derive(Clone, Copy, Debug)]
struct Decision {
    sign: Sign,
    skip: u64,
}

/// Block levels: blocks of 2^LEVELS cells a side down to 2.
const LEVELS: u32 = 3;

/// The lattice edges of the isosurface's tetrahedra from a sample (both directions).
const EDGES: [[i64; 3]; 14] = [
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [1, 1, 0],
    [-1, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
    [1, 0, 1],
    [-1, 0, -1],
    [0, 1, 1],
    [0, -1, -1],
    [1, 1, 1],
    [-1, -1, -1],
];

/// [`smooth_surface`]'s field (see the module documentation): the sides of every cell (inside:
/// g <= 0), and −g at the cells that have a value (those of the band next to a sign change, and
/// others where it came out in full); the other cells of a sign change are outside the band, at
/// ±3h by their side.
fn smooth_sides(
    max: &MaximalElement,
    constraints: &[(Box<dyn PointwiseConstraint>, Mode)],
) -> (Vec<bool>, Sparse) {
    let occ = &max.occupancy;
    let spec: GridSpec = occ.spec;
    let [nx, ny, nz] = spec.dims;
    let h = spec.spacing;
    let band = band(occ);
    let dom = Bits::pack(&max.domain.cells, nx);
    let radius: Vec<f64> = constraints.iter().map(|(_, m)| m.radius(&spec)).collect();
    // Whether each constraint has margins (they do everywhere or nowhere); the removed cells
    // stand in for those without.
    let probe = spec.center_of(0);
    let has_margin: Vec<bool> = constraints
        .iter()
        .map(|(c, _)| c.margin_until(probe, f64::NEG_INFINITY).is_some())
        .collect();
    let removed: Vec<&[bool]> = max.provenance.iter().map(|p| &p.removed[..]).collect();
    // Constraints without margins need the removed cells of each block (none: no lists).
    let lists = if has_margin.iter().all(|&m| m) {
        0
    } else {
        constraints.len()
    };
    // The margins' tolerance; 1e-12 of the grid's size stands for that of the geometry.
    let tol = 1e-12 * (spec.max() - spec.origin).max_element().max(h);

    // The g of the cells of a block [lo, hi), from bounds over the ball about its centre.
    let block = |lo: [usize; 3], hi: [usize; 3], inherited: u64| -> Decision {
        let n = hi[0] - lo[0];
        let (mut any, mut all_dom, mut no_dom) = (false, true, true);
        let mut removed_all = vec![true; lists];
        let mut removed_none = vec![true; lists];
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                let row = j + ny * k;
                let b = band.span(row, lo[0], n);
                if b == 0 {
                    continue;
                }
                any = true;
                let d = dom.span(row, lo[0], n) & b;
                all_dom &= d == b;
                no_dom &= d == 0;
                for (ci, r) in removed.iter().enumerate().take(lists) {
                    if has_margin[ci] {
                        continue;
                    }
                    for i in lo[0]..hi[0] {
                        if (b >> (i - lo[0])) & 1 != 0 {
                            let x = r[row * nx + i];
                            removed_all[ci] &= x;
                            removed_none[ci] &= !x;
                        }
                    }
                }
            }
        }
        if !any {
            return Decision {
                sign: Sign::Empty,
                skip: inherited,
            };
        }
        if no_dom {
            return Decision {
                sign: Sign::Outside,
                skip: inherited,
            };
        }
        let pl = spec.center(lo[0], lo[1], lo[2]);
        let ph = spec.center(hi[0] - 1, hi[1] - 1, hi[2] - 1);
        let x = 0.5 * (pl + ph);
        let rho = 0.5 * (ph - pl).length() * (1.0 + 1e-12);
        let mut below = all_dom;
        let mut skip = inherited;
        for (ci, (c, _)) in constraints.iter().enumerate() {
            if ci < 64 && skip & (1 << ci) != 0 {
                continue;
            }
            let r = radius[ci];
            if !has_margin[ci] {
                if removed_all[ci] {
                    return Decision {
                        sign: Sign::Outside,
                        skip,
                    };
                }
                below &= removed_none[ci];
                continue;
            }
            match c.margin_bounds(x, rho, -r + tol, -r - h - 2.0 * tol) {
                Some((lo, hi)) => {
                    if lo + r > tol {
                        return Decision {
                            sign: Sign::Outside,
                            skip,
                        };
                    }
                    if hi + r < -tol {
                        if hi + r < -h - tol && ci < 64 {
                            skip |= 1 << ci;
                        }
                    } else {
                        below = false;
                    }
                }
                None => below = false,
            }
        }
        Decision {
            sign: if below { Sign::Inside } else { Sign::Mixed },
            skip,
        }
    };

    // Decisions level by level, children of decided blocks inheriting them.
    let mut decided: Vec<Decision> = Vec::new();
    let mut parent_dims = [0usize; 2];
    for level in (1..=LEVELS).rev() {
        let s = 1usize << level;
        let bd = [nx.div_ceil(s), ny.div_ceil(s), nz.div_ceil(s)];
        let parent = std::mem::take(&mut decided);
        decided = (0..bd[0] * bd[1] * bd[2])
            .into_par_iter()
            .map(|b| {
                let (bi, bj, bk) = (b % bd[0], (b / bd[0]) % bd[1], b / (bd[0] * bd[1]));
                let mut inherited = 0;
                if !parent.is_empty() {
                    let p = parent[bi / 2 + parent_dims[0] * (bj / 2 + parent_dims[1] * (bk / 2))];
                    if p.sign != Sign::Mixed {
                        return p;
                    }
                    inherited = p.skip;
                }
                let lo = [bi * s, bj * s, bk * s];
                let hi = [
                    (lo[0] + s).min(nx),
                    (lo[1] + s).min(ny),
                    (lo[2] + s).min(nz),
                ];
                block(lo, hi, inherited)
            })
            .collect();
        parent_dims = [bd[0], bd[1]];
    }
    let [dx, dy] = parent_dims;
    let decision = |i: usize, j: usize, k: usize| decided[i / 2 + dx * (j / 2 + dy * (k / 2))];

    // g at a cell: in full (`full`) or as far as its sign needs; whether it came out in full.
    let cell_g = |idx: usize, skip: u64, full: bool| -> (f64, bool) {
        let x = spec.center_of(idx);
        let mut g: f64 = if dom.get(idx / nx, idx % nx) { -h } else { h };
        let mut exact = true;
        for (ci, (c, _)) in constraints.iter().enumerate() {
            if ci < 64 && skip & (1 << ci) != 0 {
                continue;
            }
            let r = radius[ci];
            match c.margin_until(x, if full { f64::INFINITY } else { -r }) {
                Some(MarginAt::Exact(m)) => g = g.max(m + r),
                Some(MarginAt::Above(m)) => {
                    g = g.max(m + r);
                    exact = false;
                }
                Some(MarginAt::AtMost(_)) => exact = false,
                None => g = g.max(if removed[ci][idx] { 0.5 * h } else { -0.5 * h }),
            }
            if !exact && g > 0.0 {
                break; // outside: the sign is known
            }
        }
        (g, exact)
    };

    // Sides of every cell (off the band: the occupancy's), and values where they came out in
    // full, row by row.
    // (The occupancy is copied row by row in parallel into zeroed, not yet touched, memory.)
    let mut inside = vec![false; spec.len()];
    let exact_rows: Vec<Vec<(usize, f64)>> = inside
        .par_chunks_mut(nx)
        .enumerate()
        .map(|(row, ins)| {
            let (j, k) = (row % ny, row / ny);
            ins.copy_from_slice(&occ.cells[row * nx..(row + 1) * nx]);
            let mut exact = Vec::new();
            for (wi, &word) in band.data[row * band.w..(row + 1) * band.w]
                .iter()
                .enumerate()
            {
                let mut bits = word;
                while bits != 0 {
                    let i = wi * 64 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let d = decision(i, j, k);
                    ins[i] = match d.sign {
                        Sign::Empty => continue,
                        Sign::Inside => true,
                        Sign::Outside => false,
                        Sign::Mixed => {
                            let idx = row * nx + i;
                            let (g, full) = cell_g(idx, d.skip, false);
                            if full {
                                exact.push((idx, -g));
                            }
                            -g >= 0.0
                        }
                    };
                }
            }
            exact
        })
        .collect();

    // Values in full at the band cells next to a sign change that have none yet: a cell's
    // lattice neighbours along the tetrahedra's edges on the grid, compared a word of 64 cells
    // at a time (the sides and the cells with values as bits, rows as the band's).
    let ins = Bits::pack(&inside, nx);
    let w = band.w;
    let mut has = vec![0u64; band.data.len()];
    has.par_chunks_mut(w)
        .zip(&exact_rows)
        .enumerate()
        .for_each(|(row, (has, exact))| {
            for &(idx, _) in exact {
                let i = idx - row * nx;
                has[i / 64] |= 1 << (i % 64);
            }
        });
    let todo = next_to_a_change(&band, &has, &ins, spec.dims);
    let full: Vec<f64> = todo
        .par_iter()
        .map(|&idx| {
            let [i, j, k] = spec.coords(idx);
            -cell_g(idx, decision(i, j, k).skip, true).0
        })
        .collect();
    // The side was decided first; a value in full on the other side (within the margins'
    // tolerance of zero) keeps it, at zero.
    let inside_ref = &inside;
    let completed = todo.iter().zip(&full).map(|(&idx, &v)| {
        let v = if (v >= 0.0) == inside_ref[idx] {
            v
        } else if inside_ref[idx] {
            0.0
        } else {
            -f64::MIN_POSITIVE
        };
        (idx, v)
    });
    let values = Sparse::new(
        spec.len(),
        merge_by_cell(exact_rows.iter().flatten().copied(), completed),
    );
    (inside, values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::Problem;

    /// The latch problem at `voxel` (and mode), pruned.
    fn latch(
        file: &str,
        voxel: f64,
        mode: Option<&str>,
    ) -> (MaximalElement, crate::problem::prune::Constraints) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("data")
            .join(file);
        let mut text = std::fs::read_to_string(&path).expect("problem file");
        match mode {
            // A motion without arc bounds: every margin is sphere traced.
            Some("translation") => {
                text = text.replace(
                    "{ kind = \"rotation\", axis = [0, 0, 1], pivot = [6, 6, 0], from_deg = 0, to_deg = -21 }",
                    "{ kind = \"translation\", by = [0.6, 0.3, 0] }",
                );
                assert!(text.contains("translation"));
            }
            Some(m) => text = text.replace("mode = \"inner\"", &format!("mode = \"{m}\"")),
            None => {}
        }
        let mut p = Problem::parse(&text, &path).expect("problem");
        p.file.domain.voxel = voxel;
        p.maximal_element(|_, _, _| {}).expect("prune")
    }

    fn assert_same(a: &TriMesh, b: &TriMesh) {
        assert_eq!(a.triangles, b.triangles);
        assert_eq!(a.vertices.len(), b.vertices.len());
        let d = a
            .vertices
            .iter()
            .zip(&b.vertices)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f64::max);
        assert!(d <= 1e-9, "vertices differ by {d}");
    }

    /// A generator of uniform numbers in [0, 1) (xorshift).
    fn uniform(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn sparse_values_are_found_by_the_rank_of_their_bit() {
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        for len in [1usize, 63, 64, 65, 1000, 4099] {
            let mut dense = vec![None; len];
            let (mut even, mut odd) = (Vec::new(), Vec::new());
            for (i, d) in dense.iter_mut().enumerate() {
                if uniform(&mut seed) < 0.3 {
                    let v = i as f64 * 0.5 - 7.0;
                    *d = Some(v);
                    if i % 2 == 0 {
                        even.push((i, v))
                    } else {
                        odd.push((i, v))
                    }
                }
            }
            let sparse = Sparse::new(len, merge_by_cell(even.into_iter(), odd.into_iter()));
            for (i, d) in dense.iter().enumerate() {
                assert_eq!(sparse.get(i), *d, "cell {i} of {len}");
            }
        }
    }

    #[test]
    fn cells_next_to_a_change_are_those_of_the_neighbour_scan() {
        let mut seed = 0x2545_F491_4F6C_DD1Du64;
        // Rows ending inside a word, at a word's end and across words; a planar grid.
        for dims in [
            [5, 4, 3],
            [64, 3, 2],
            [70, 4, 3],
            [130, 2, 2],
            [128, 3, 3],
            [9, 7, 1],
        ] {
            for density in [0.5, 0.05] {
                let [nx, ny, nz] = dims;
                let n = nx * ny * nz;
                let sides: Vec<bool> = (0..n).map(|_| uniform(&mut seed) < density).collect();
                let marked: Vec<bool> = (0..n).map(|_| uniform(&mut seed) < 0.7).collect();
                let skipped: Vec<bool> = (0..n).map(|_| uniform(&mut seed) < 0.2).collect();
                let got = next_to_a_change(
                    &Bits::pack(&marked, nx),
                    &Bits::pack(&skipped, nx).data,
                    &Bits::pack(&sides, nx),
                    dims,
                );
                let want: Vec<usize> = (0..n)
                    .filter(|&idx| {
                        let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
                        marked[idx]
                            && !skipped[idx]
                            && EDGES.iter().any(|e| {
                                let q = [i as i64 + e[0], j as i64 + e[1], k as i64 + e[2]];
                                q.iter().all(|&c| c >= 0)
                                    && q[0] < nx as i64
                                    && q[1] < ny as i64
                                    && q[2] < nz as i64
                                    && sides
                                        [q[0] as usize + nx * (q[1] as usize + ny * q[2] as usize)]
                                        != sides[idx]
                            })
                    })
                    .collect();
                assert_eq!(got, want, "{dims:?}, density {density}");
            }
        }
    }

    #[test]
    fn band_matches_the_morphology() {
        for (file, voxel) in [("latch.toml", 1.0), ("latch2d.toml", 0.5)] {
            let (max, _) = latch(file, voxel, None);
            let occ = &max.occupancy;
            let spec = occ.spec;
            let near = Occupancy {
                spec,
                cells: occ.boundary(),
            }
            .dilate(2)
            .cells;
            let outside = Occupancy {
                spec,
                cells: occ.complement().boundary(),
            }
            .dilate(2)
            .cells;
            let b = band(occ);
            for idx in 0..spec.len() {
                let nx = spec.dims[0];
                assert_eq!(
                    b.get(idx / nx, idx % nx),
                    near[idx] || outside[idx],
                    "{idx}"
                );
            }
        }
    }

    #[test]
    fn fast_smooth_surface_matches_the_reference() {
        for (file, voxel, mode) in [
            ("latch.toml", 0.5, None),
            ("latch.toml", 0.5, Some("center")),
            ("latch2d.toml", 0.25, None),
            ("latch2d.toml", 0.5, Some("translation")),
        ] {
            let (max, constraints) = latch(file, voxel, mode);
            let fast = smooth_surface(&max, &constraints).expect("fast");
            let reference = smooth_surface_reference(&max, &constraints).expect("reference");
            assert!(!fast.triangles.is_empty());
            assert_same(&fast, &reference);
        }
    }
}
