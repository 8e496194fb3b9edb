//! Grid transfers between two sparse levels: trilinear (bilinear) prolongation `P` and its
//! transpose, stored as node lists in both directions.
//!
//! A fine node at coordinates `c` takes the coarse nodes `c / 2` along even axes and both of
//! `(c ± 1) / 2` along odd ones, each with weight `2^-(odd axes)` (so at most 2^dim entries of
//! one weight per fine node). Every coarse node named exists: the fine node is a corner of an
//! active fine element, whose parent is active on the coarse level and has all of them as
//! corners. Fixed fine dofs are masked out of `P` (prolongation leaves them unchanged,
//! restriction ignores them), as on the dense path.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fea::active::level::ActiveLevel;

/// `P` (coarse → fine) and `Pᵀ` of one pair of levels.
pub struct Transfer {
    /// Per fine node, the start of its coarse nodes in `coarse`.
    fine_start: Vec<u32>,
    /// Coarse node indices, by fine node.
    coarse: Vec<u32>,
    /// Per fine node, the weight of each of its entries.
    weight: Vec<f32>,
    /// Per coarse node, the start of its fine nodes in `fine`.
    coarse_start: Vec<u32>,
    /// Fine node indices, by coarse node.
    fine: Vec<u32>,
}

impl Transfer {
    /// The transfer from `coarse` to `fine` (the level below it).
    pub fn new(fine: &ActiveLevel, coarse: &ActiveLevel) -> Result<Self> {
        let d = fine.lat.dim;
        let rows: Vec<([u32; 8], u8, f32)> = fine
            .node_cells
            .par_iter()
            .map(|&c| {
                let mut cand = [[0usize; 2]; 3];
                let mut count = [1usize; 3];
                let mut odd = 0;
                for a in 0..3 {
                    let v = c[a] as usize;
                    if a < d && v % 2 == 1 {
                        cand[a] = [(v - 1) / 2, v.div_ceil(2)];
                        count[a] = 2;
                        odd += 1;
                    } else {
                        cand[a] = [v / 2, v / 2];
                    }
                }
                let mut out = [u32::MAX; 8];
                let mut k = 0;
                for z in 0..count[2] {
                    for y in 0..count[1] {
                        for x in 0..count[0] {
                            let cc = [cand[0][x], cand[1][y], cand[2][z]];
                            out[k] = coarse.nodes.rank(cc).map_or(u32::MAX, |r| r as u32);
                            k += 1;
                        }
                    }
                }
                (out, k as u8, 0.5f32.powi(odd))
            })
            .collect();
        if rows
            .iter()
            .any(|(r, k, _)| r[..*k as usize].contains(&u32::MAX))
        {
            return Err(Error::Numerical(
                "sparse grid: a fine node interpolates from a missing coarse node (internal)"
                    .into(),
            ));
        }
        let mut fine_start = Vec::with_capacity(rows.len() + 1);
        let mut cols = Vec::new();
        let mut weight = Vec::with_capacity(rows.len());
        fine_start.push(0u32);
        for (r, k, w) in &rows {
            cols.extend_from_slice(&r[..*k as usize]);
            fine_start.push(cols.len() as u32);
            weight.push(*w);
        }
        // The transpose by counting.
        let nc = coarse.num_nodes();
        let mut coarse_start = vec![0u32; nc + 1];
        for &c in &cols {
            coarse_start[c as usize + 1] += 1;
        }
        for i in 0..nc {
            coarse_start[i + 1] += coarse_start[i];
        }
        let mut next: Vec<u32> = coarse_start[..nc].to_vec();
        let mut fine_of = vec![0u32; cols.len()];
        for (f, w) in fine_start.windows(2).enumerate() {
            for &c in &cols[w[0] as usize..w[1] as usize] {
                fine_of[next[c as usize] as usize] = f as u32;
                next[c as usize] += 1;
            }
        }
        Ok(Self {
            fine_start,
            coarse: cols,
            weight,
            coarse_start,
            fine: fine_of,
        })
    }

    /// `x_f += P x_c`, leaving `fine_mask`ed dofs unchanged.
    pub fn prolong_add(&self, d: usize, xc: &[f64], xf: &mut [f64], fine_mask: &[bool]) {
        xf.par_chunks_mut(d).enumerate().for_each(|(n, xn)| {
            let w = f64::from(self.weight[n]);
            let r = self.fine_start[n] as usize..self.fine_start[n + 1] as usize;
            for (a, x) in xn.iter_mut().enumerate() {
                if fine_mask[d * n + a] {
                    continue;
                }
                let s: f64 = self.coarse[r.clone()]
                    .iter()
                    .map(|&c| xc[d * c as usize + a])
                    .sum();
                *x += w * s;
            }
        });
    }

    /// `b_c = Pᵀ r_f`, ignoring `fine_mask`ed dofs and zero at `coarse_mask`ed ones.
    pub fn restrict(
        &self,
        d: usize,
        rf: &[f64],
        bc: &mut [f64],
        fine_mask: &[bool],
        coarse_mask: &[bool],
    ) {
        bc.par_chunks_mut(d).enumerate().for_each(|(c, bn)| {
            let r = self.coarse_start[c] as usize..self.coarse_start[c + 1] as usize;
            for (a, b) in bn.iter_mut().enumerate() {
                if coarse_mask[d * c + a] {
                    *b = 0.0;
                    continue;
                }
                *b = self.fine[r.clone()]
                    .iter()
                    .map(|&f| {
                        let i = d * f as usize + a;
                        if fine_mask[i] {
                            0.0
                        } else {
                            f64::from(self.weight[f as usize]) * rf[i]
                        }
                    })
                    .sum();
            }
        });
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        4 * (self.fine_start.len()
            + self.coarse.len()
            + self.weight.len()
            + self.coarse_start.len()
            + self.fine.len())
    }
}
