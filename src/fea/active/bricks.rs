//! A sparse set of lattice cells stored as bricks of 64 (4×4×4 in 3D, 8×8 in 2D) in Z-order.
//!
//! The set is a sorted list of brick keys (the Morton code of the brick's coordinates), one
//! 64-bit occupancy mask per brick and the running count of set cells before each brick. A
//! cell's rank (its index among the set's cells) is the brick's count plus the popcount of the
//! mask bits below the cell's bit, so the set's cells are numbered brick by brick in Z-order and,
//! inside a brick, in lexicographic order: neighbours in space are mostly neighbours in memory.
//! Memory is 20 bytes per occupied brick, whatever the size of the box around it (SPGrid,
//! Setaluri et al. 2014, and OpenVDB's leaf masks work the same way).
//!
//! Invariants: keys strictly increasing; every mask non-zero; `counts[i]` the number of set
//! cells in bricks `0..i` (`counts.len() == keys.len() + 1`).

use rayon::prelude::*;

/// A set of cells of a `dim`-dimensional lattice, as Z-ordered bricks of 64 cells.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BrickSet {
    dim: usize,
    keys: Vec<u64>,
    masks: Vec<u64>,
    counts: Vec<u32>,
}

/// Cells per brick edge: 4 in 3D, 8 in 2D (64 cells either way).
#[inline]
pub fn brick_edge(dim: usize) -> usize {
    if dim == 2 { 8 } else { 4 }
}

/// The brick key and the cell's bit inside it.
#[inline]
fn locate(dim: usize, c: [usize; 3]) -> (u64, u32) {
    let b = brick_edge(dim);
    let (sh, m) = if dim == 2 { (3, 7) } else { (2, 3) };
    let key = morton([c[0] >> sh, c[1] >> sh, c[2] >> sh], dim);
    let bit = if dim == 2 {
        (c[0] & m) + b * (c[1] & m)
    } else {
        (c[0] & m) + b * ((c[1] & m) + b * (c[2] & m))
    };
    (key, bit as u32)
}

/// Interleave the low 21 bits of each coordinate (x lowest); in 2D only x and y.
#[inline]
fn morton(c: [usize; 3], dim: usize) -> u64 {
    fn spread3(v: u64) -> u64 {
        let mut x = v & 0x1f_ffff;
        x = (x | (x << 32)) & 0x1f00000000ffff;
        x = (x | (x << 16)) & 0x1f0000ff0000ff;
        x = (x | (x << 8)) & 0x100f00f00f00f00f;
        x = (x | (x << 4)) & 0x10c30c30c30c30c3;
        (x | (x << 2)) & 0x1249249249249249
    }
    fn spread2(v: u64) -> u64 {
        let mut x = v & 0xffff_ffff;
        x = (x | (x << 16)) & 0x0000ffff0000ffff;
        x = (x | (x << 8)) & 0x00ff00ff00ff00ff;
        x = (x | (x << 4)) & 0x0f0f0f0f0f0f0f0f;
        x = (x | (x << 2)) & 0x3333333333333333;
        (x | (x << 1)) & 0x5555555555555555
    }
    if dim == 2 {
        spread2(c[0] as u64) | (spread2(c[1] as u64) << 1)
    } else {
        spread3(c[0] as u64) | (spread3(c[1] as u64) << 1) | (spread3(c[2] as u64) << 2)
    }
}

/// The coordinates of a Morton key (inverse of [`morton`]).
#[inline]
fn unmorton(key: u64, dim: usize) -> [usize; 3] {
    fn compact3(v: u64) -> u64 {
        let mut x = v & 0x1249249249249249;
        x = (x | (x >> 2)) & 0x10c30c30c30c30c3;
        x = (x | (x >> 4)) & 0x100f00f00f00f00f;
        x = (x | (x >> 8)) & 0x1f0000ff0000ff;
        x = (x | (x >> 16)) & 0x1f00000000ffff;
        (x | (x >> 32)) & 0x1f_ffff
    }
    fn compact2(v: u64) -> u64 {
        let mut x = v & 0x5555555555555555;
        x = (x | (x >> 1)) & 0x3333333333333333;
        x = (x | (x >> 2)) & 0x0f0f0f0f0f0f0f0f;
        x = (x | (x >> 4)) & 0x00ff00ff00ff00ff;
        x = (x | (x >> 8)) & 0x0000ffff0000ffff;
        (x | (x >> 16)) & 0xffff_ffff
    }
    if dim == 2 {
        [compact2(key) as usize, compact2(key >> 1) as usize, 0]
    } else {
        [
            compact3(key) as usize,
            compact3(key >> 1) as usize,
            compact3(key >> 2) as usize,
        ]
    }
}

/// The cell offset inside its brick of mask bit `t` (x fastest; the inverse of [`locate`]'s
/// bit).
#[inline]
fn bit_offset(dim: usize, t: usize) -> [usize; 3] {
    let b = brick_edge(dim);
    if dim == 2 {
        [t % b, t / b, 0]
    } else {
        [t % b, (t / b) % b, t / (b * b)]
    }
}

impl BrickSet {
    /// The set of the given cells (any order, duplicates allowed). Coordinates must be below
    /// 2^21 per axis (2^32 in 2D); the third is ignored in 2D.
    pub fn from_cells(dim: usize, cells: impl IntoIterator<Item = [usize; 3]>) -> Self {
        let mut pairs: Vec<(u64, u64)> = cells
            .into_iter()
            .map(|c| {
                let (k, b) = locate(dim, c);
                (k, 1u64 << b)
            })
            .collect();
        Self::from_pairs(dim, &mut pairs)
    }

    /// The set of the cells of `lattice_elems` (cells per axis) flagged in `mask` (lexicographic
    /// cell order, x fastest).
    pub fn from_mask(dim: usize, dims: [usize; 3], mask: &[bool]) -> Self {
        let nz = if dim == 2 { 1 } else { dims[2] };
        let plane = dims[0] * dims[1];
        let mut pairs: Vec<(u64, u64)> = (0..nz * dims[1])
            .into_par_iter()
            .flat_map_iter(|row| {
                let (j, k) = (row % dims[1], row / dims[1]);
                let base = k * plane + j * dims[0];
                (0..dims[0]).filter(move |&i| mask[base + i]).map(move |i| {
                    let (key, b) = locate(dim, [i, j, k]);
                    (key, 1u64 << b)
                })
            })
            .collect();
        Self::from_pairs(dim, &mut pairs)
    }

    /// The set from (brick key, mask) pairs: sorted, and masks of equal keys or-ed.
    pub(crate) fn from_pairs(dim: usize, pairs: &mut [(u64, u64)]) -> Self {
        pairs.par_sort_unstable_by_key(|p| p.0);
        let mut keys = Vec::new();
        let mut masks: Vec<u64> = Vec::new();
        for &(k, m) in pairs.iter() {
            if keys.last() == Some(&k) {
                if let Some(last) = masks.last_mut() {
                    *last |= m;
                }
            } else if m != 0 {
                keys.push(k);
                masks.push(m);
            }
        }
        let mut counts = Vec::with_capacity(keys.len() + 1);
        let mut n = 0u32;
        counts.push(0);
        for m in &masks {
            n += m.count_ones();
            counts.push(n);
        }
        Self {
            dim,
            keys,
            masks,
            counts,
        }
    }

    /// Spatial dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of cells in the set.
    pub fn len(&self) -> usize {
        self.counts.last().copied().unwrap_or(0) as usize
    }

    /// Whether the set has no cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of occupied bricks.
    pub fn num_bricks(&self) -> usize {
        self.keys.len()
    }

    /// The rank of cell `c` among the set's cells, if it is in the set.
    #[inline]
    pub fn rank(&self, c: [usize; 3]) -> Option<usize> {
        let (key, bit) = locate(self.dim, c);
        let i = self.keys.binary_search(&key).ok()?;
        let m = self.masks[i];
        if m >> bit & 1 == 0 {
            return None;
        }
        let below = m & ((1u64 << bit) - 1);
        Some(self.counts[i] as usize + below.count_ones() as usize)
    }

    /// The coordinates of every cell, in rank order.
    pub fn cells(&self) -> Vec<[usize; 3]> {
        let b = brick_edge(self.dim);
        let mut out = Vec::with_capacity(self.len());
        for (&key, &m) in self.keys.iter().zip(&self.masks) {
            let base = unmorton(key, self.dim).map(|v| v * b);
            let mut bits = m;
            while bits != 0 {
                let t = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let l = bit_offset(self.dim, t);
                out.push([base[0] + l[0], base[1] + l[1], base[2] + l[2]]);
            }
        }
        out
    }

    /// The cell ranks of each brick (`start..end`, in key order), split by colour: the parity
    /// of the brick's coordinates, `2^dim` colours. Two bricks of one colour are at least one
    /// brick apart along some axis, so their cells share no corner: the cells of one colour's
    /// bricks can scatter to their corners concurrently without conflicts.
    pub fn colour_ranges(&self) -> Vec<Vec<(u32, u32)>> {
        let mut out = vec![Vec::new(); 1 << self.dim];
        for (i, &key) in self.keys.iter().enumerate() {
            let c = unmorton(key, self.dim);
            let colour = (c[0] & 1) | (c[1] & 1) << 1 | (c[2] & 1) << 2;
            out[colour].push((self.counts[i], self.counts[i + 1]));
        }
        out
    }

    /// The coordinates of the cells of ranks `range`, in rank order (a contiguous piece of the
    /// Z-order, as a rank of a distributed run owns it).
    pub fn cells_in(&self, range: std::ops::Range<usize>) -> Vec<[usize; 3]> {
        let b = brick_edge(self.dim);
        let mut out = Vec::with_capacity(range.len());
        if range.is_empty() {
            return out;
        }
        // The brick holding the first cell: the last one whose count is at most its rank.
        let first = self.counts.partition_point(|&c| c as usize <= range.start) - 1;
        for i in first..self.keys.len() {
            let start = self.counts[i] as usize;
            if start >= range.end {
                break;
            }
            let base = unmorton(self.keys[i], self.dim).map(|v| v * b);
            let mut bits = self.masks[i];
            let mut r = start;
            while bits != 0 {
                let t = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                if range.contains(&r) {
                    let l = bit_offset(self.dim, t);
                    out.push([base[0] + l[0], base[1] + l[1], base[2] + l[2]]);
                }
                r += 1;
            }
        }
        out
    }

    /// The set of the cells' parents (`c / 2` per axis), brick by brick: the parents of one
    /// brick's cells lie in one brick of the coarser lattice.
    pub fn parents(&self) -> Self {
        let b = brick_edge(self.dim);
        let half = b / 2;
        let mut pairs: Vec<(u64, u64)> = self
            .keys
            .iter()
            .zip(&self.masks)
            .map(|(&key, &m)| {
                let bc = unmorton(key, self.dim);
                // The coarse brick and the offset of this brick's parents in it.
                let off = bc.map(|v| (v % 2) * half);
                let ckey = morton(bc.map(|v| v / 2), self.dim);
                let mut mask = 0u64;
                let mut bits = m;
                while bits != 0 {
                    let t = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let l = bit_offset(self.dim, t);
                    let p = [off[0] + l[0] / 2, off[1] + l[1] / 2, off[2] + l[2] / 2];
                    let bit = if self.dim == 2 {
                        p[0] + b * p[1]
                    } else {
                        p[0] + b * (p[1] + b * p[2])
                    };
                    mask |= 1u64 << bit;
                }
                (ckey, mask)
            })
            .collect();
        Self::from_pairs(self.dim, &mut pairs)
    }

    /// The (brick key, mask) pairs of the set, in key order.
    pub(crate) fn pairs(&self) -> Vec<(u64, u64)> {
        self.keys
            .iter()
            .copied()
            .zip(self.masks.iter().copied())
            .collect()
    }

    /// Index memory in bytes (keys, masks and counts).
    pub fn index_bytes(&self) -> usize {
        self.keys.len() * 20 + 4
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Morton codes invert, and ranks number the cells as `cells()` lists them.
    #[test]
    fn ranks_number_cells_in_the_order_they_are_listed() {
        for dim in [2, 3] {
            let dims = [23, 17, if dim == 2 { 1 } else { 9 }];
            let n = dims[0] * dims[1] * dims[2];
            let mask: Vec<bool> = (0..n).map(|i| (i * 7919) % 5 < 2).collect();
            let set = BrickSet::from_mask(dim, dims, &mask);
            assert_eq!(set.len(), mask.iter().filter(|&&m| m).count());
            let cells = set.cells();
            for (r, c) in cells.iter().enumerate() {
                assert_eq!(set.rank(*c), Some(r));
                let e = c[0] + dims[0] * (c[1] + dims[1] * c[2]);
                assert!(mask[e]);
            }
            for e in (0..n).filter(|&e| !mask[e]) {
                let c = [
                    e % dims[0],
                    (e / dims[0]) % dims[1],
                    e / (dims[0] * dims[1]),
                ];
                assert_eq!(set.rank(c), None);
            }
            let again = BrickSet::from_cells(dim, cells.iter().rev().copied());
            assert_eq!(again, set);
            // A piece of the order is the slice of the listed cells; parents brick by brick
            // are the parents cell by cell.
            let n = set.len();
            for range in [0..0, 0..1, 3..40, 17..n, 0..n, n - 1..n] {
                assert_eq!(set.cells_in(range.clone()), cells[range]);
            }
            let parents = BrickSet::from_cells(dim, cells.iter().map(|c| c.map(|v| v / 2)));
            assert_eq!(set.parents(), parents);
        }
    }

    /// The colour ranges partition the ranks, and two bricks of one colour share no corner
    /// of any of their cells (brute force over the cells' corners).
    #[test]
    fn bricks_of_one_colour_share_no_corner() {
        for dim in [2, 3] {
            let dims = [37, 29, if dim == 2 { 1 } else { 19 }];
            let n = dims[0] * dims[1] * dims[2];
            let mask: Vec<bool> = (0..n).map(|i| (i * 7919) % 7 < 3).collect();
            let set = BrickSet::from_mask(dim, dims, &mask);
            let cells = set.cells();
            let colours = set.colour_ranges();
            assert_eq!(colours.len(), 1 << dim);
            let mut seen = vec![0u32; set.len()];
            for ranges in &colours {
                let mut owner = std::collections::HashMap::new();
                for (b, &(s, e)) in ranges.iter().enumerate() {
                    for r in s..e {
                        seen[r as usize] += 1;
                        let c = cells[r as usize];
                        for l in 0..(1 << dim) {
                            let k = [c[0] + (l & 1), c[1] + (l >> 1 & 1), c[2] + (l >> 2 & 1)];
                            let first = *owner.entry(k).or_insert(b);
                            assert_eq!(first, b, "dim {dim}: corner {k:?} shared");
                        }
                    }
                }
            }
            assert!(seen.iter().all(|&s| s == 1));
        }
    }

    /// Morton codes of extreme coordinates invert.
    #[test]
    fn morton_codes_invert_at_the_extremes() {
        for c in [[0, 0, 0], [5, 1 << 20, 77], [(1 << 21) - 1, 3, 1 << 19]] {
            assert_eq!(unmorton(morton(c, 3), 3), c);
        }
        assert_eq!(
            unmorton(morton([1 << 31, 12345, 0], 2), 2),
            [1 << 31, 12345, 0]
        );
    }
}
