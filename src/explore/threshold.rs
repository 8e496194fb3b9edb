//! The level-set design {φ ≥ τ} of a nodal field φ: element fractions by sub-sampling, τ by bisection on the fractional volume.
//!
//! Inside an element φ is the bilinear (2D) or trilinear (3D) interpolant of its corner values.
//! The element's material fraction is the share of its `s^dim` sub-cell centres with φ ≥ τ
//! (exact when the element is not cut: all corners above gives 1, all below 0, since the
//! interpolant lies between its corner extremes). Frozen elements count 1, elements outside
//! the start set 0. The volume V(τ) = Σ fractions is non-increasing in τ; bisection on τ
//! brackets the target between V(lo) ≥ target ≥ V(hi) and drops the elements the bracket
//! decides, until the undecided ones' samples fit a buffer; their exact quantile then gives τ.
//! V is a step function with steps of one sub-cell, so the volume is met to within one
//! sub-cell (1/s^dim of an element; ties of equal samples aside).

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fea::Lattice;

/// Interpolation weights of the sub-cell centres: `[sample][corner]`, corners in lattice order.
#[derive(Clone, Debug)]
pub struct SubSamples {
    corners: usize,
    weights: Vec<f64>,
}

impl SubSamples {
    /// `s` samples per edge in `dim` dimensions.
    pub fn new(dim: usize, s: usize) -> Self {
        let corners = 1usize << dim;
        let count = s.pow(dim as u32);
        let mut weights = Vec::with_capacity(count * corners);
        for p in 0..count {
            let mut xi = [0.0; 3];
            let mut q = p;
            for x in xi.iter_mut().take(dim) {
                *x = ((q % s) as f64 + 0.5) / s as f64;
                q /= s;
            }
            for l in 0..corners {
                let w: f64 = (0..dim)
                    .map(|a| {
                        if (l >> a) & 1 == 1 {
                            xi[a]
                        } else {
                            1.0 - xi[a]
                        }
                    })
                    .product();
                weights.push(w);
            }
        }
        Self { corners, weights }
    }

    /// Number of samples per element.
    pub fn count(&self) -> usize {
        self.weights.len() / self.corners
    }

    /// The interpolant of corner values `v` at every sample, in sample order.
    #[inline]
    pub fn values<'s>(&'s self, v: &'s [f64]) -> impl Iterator<Item = f64> + 's {
        let v = &v[..self.corners];
        self.weights
            .chunks_exact(self.corners)
            .map(move |w| w.iter().zip(v).map(|(a, b)| a * b).sum::<f64>())
    }

    /// Share of the samples where the interpolant of corner values `v` is at least `tau`.
    #[inline]
    pub fn fraction(&self, v: &[f64], tau: f64) -> f64 {
        let above = self.values(v).filter(|&x| x >= tau).count();
        above as f64 / self.count() as f64
    }
}

/// An element's corner values with their extremes.
#[derive(Clone, Copy, Debug)]
struct Cell {
    elem: usize,
    v: [f64; 8],
    lo: f64,
    hi: f64,
}

impl Cell {
    #[inline]
    fn fraction(&self, sub: &SubSamples, tau: f64) -> f64 {
        if self.lo >= tau {
            1.0
        } else if self.hi < tau {
            0.0
        } else {
            sub.fraction(&self.v, tau)
        }
    }
}

/// The level set of a nodal field over the elements the tracer may change.
pub struct LevelSet {
    cells: Vec<Cell>,
    sub: SubSamples,
    frozen: usize,
}

impl LevelSet {
    /// Gather the corner values of each `active` element of `lat` from `nodal`; `frozen` elements
    /// count as solid.
    pub fn new(lat: &Lattice, nodal: &[f64], active: &[bool], frozen: &[bool], s: usize) -> Self {
        let nn = lat.nodes_per_elem();
        let cells = (0..lat.num_elems())
            .into_par_iter()
            .filter(|&e| active[e])
            .map(|e| {
                let [i, j, k] = lat.elem_coords(e);
                let en = lat.elem_nodes(i, j, k);
                let mut v = [0.0; 8];
                for l in 0..nn {
                    v[l] = nodal[en[l]];
                }
                let lo = v[..nn].iter().copied().fold(f64::INFINITY, f64::min);
                let hi = v[..nn].iter().copied().fold(f64::NEG_INFINITY, f64::max);
                Cell { elem: e, v, lo, hi }
            })
            .collect();
        Self {
            cells,
            sub: SubSamples::new(lat.dim, s),
            frozen: frozen.iter().filter(|&&f| f).count(),
        }
    }

    /// Volume of {φ ≥ τ}, in elements (frozen included).
    pub fn volume(&self, tau: f64) -> f64 {
        let sub = &self.sub;
        self.frozen as f64
            + self
                .cells
                .par_iter()
                .map(|c| c.fraction(sub, tau))
                .sum::<f64>()
    }

    /// The τ whose volume is closest to `target` (in elements). Bisection on τ narrows the
    /// bracket, dropping the elements it decides (all corners above or below it), until the
    /// undecided elements' samples fit in a buffer; then τ is the exact quantile of those
    /// samples (a selection, O(n)), so the volume meets the target to one sub-cell.
    pub fn find(&self, target: f64) -> Result<f64> {
        const BUDGET: usize = 1 << 22;
        let full = self.frozen as f64 + self.cells.len() as f64;
        if !(target >= self.frozen as f64 - 1e-9 && target <= full + 1e-9) {
            return Err(Error::Infeasible(format!(
                "target volume {target} elements is outside [{} frozen, {full} start]",
                self.frozen
            )));
        }
        if self.cells.is_empty() {
            return Ok(0.0);
        }
        let mut lo = self
            .cells
            .iter()
            .map(|c| c.lo)
            .fold(f64::INFINITY, f64::min);
        let mut hi = self
            .cells
            .iter()
            .map(|c| c.hi)
            .fold(f64::NEG_INFINITY, f64::max);
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(Error::Numerical(
                "the sensitivity field is not finite; check the loads and the material".into(),
            ));
        }
        let sub = &self.sub;
        let count = sub.count();
        // For τ in [lo, hi]: `solid` elements are full, `open` ones undecided.
        let mut solid = self.frozen as f64;
        let mut open: Vec<&Cell> = self.cells.iter().collect();
        while open.len() * count > BUDGET {
            let mid = 0.5 * (lo + hi);
            if !(mid > lo && mid < hi) {
                break;
            }
            let v = solid + open.par_iter().map(|c| c.fraction(sub, mid)).sum::<f64>();
            if v >= target {
                lo = mid;
            } else {
                hi = mid;
            }
            solid += open.iter().filter(|c| c.lo >= hi).count() as f64;
            open.retain(|c| c.lo < hi && c.hi >= lo);
        }
        let mut samples: Vec<f64> = open
            .par_iter()
            .flat_map_iter(|c| sub.values(&c.v))
            .collect();
        // The k-th largest sample keeps k samples (ties aside): k = (target − solid) · count.
        let k = ((target - solid) * count as f64).round().max(0.0) as usize;
        Ok(if k == 0 {
            let top = samples.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if top.is_finite() { top.next_up() } else { hi }
        } else if k >= samples.len() {
            samples.iter().copied().fold(lo, f64::min)
        } else {
            let (_, kth, _) = samples.select_nth_unstable_by(k - 1, |a, b| b.total_cmp(a));
            *kth
        })
    }

    /// Element material fractions at `tau`: active elements sub-sampled, `frozen` 1, the rest 0.
    pub fn density(&self, tau: f64, frozen: &[bool]) -> Vec<f64> {
        let mut d: Vec<f64> = frozen.iter().map(|&f| f as u8 as f64).collect();
        let sub = &self.sub;
        let vals: Vec<(usize, f64)> = self
            .cells
            .par_iter()
            .map(|c| (c.elem, c.fraction(sub, tau)))
            .collect();
        for (e, f) in vals {
            d[e] = f;
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_linear_field_gives_the_exact_half() {
        // φ = x on a 10 × 4 grid of nodes 0..=10: τ for half the volume is x = 5.
        let lat = Lattice::new(2, [10, 4, 1]);
        let nodal: Vec<f64> = (0..lat.num_nodes())
            .map(|n| lat.node_coords(n)[0] as f64)
            .collect();
        let active = vec![true; lat.num_elems()];
        let frozen = vec![false; lat.num_elems()];
        let ls = LevelSet::new(&lat, &nodal, &active, &frozen, 4);
        let tau = ls.find(20.0).unwrap();
        assert!((ls.volume(tau) - 20.0).abs() < 1e-9);
        // With a 0.25-wide sub-cell, τ lies within the sub-cell boundaries around 5.
        assert!((tau - 5.0).abs() <= 0.25, "{tau}");
        let d = ls.density(tau, &frozen);
        assert!((d.iter().sum::<f64>() - 20.0).abs() < 1e-9);
        assert_eq!(d[lat.elem(9, 0, 0)], 1.0);
        assert_eq!(d[lat.elem(0, 0, 0)], 0.0);
    }

    #[test]
    fn cut_elements_get_their_fraction_and_frozen_stay_solid() {
        let lat = Lattice::new(3, [2, 1, 1]);
        let nodal: Vec<f64> = (0..lat.num_nodes())
            .map(|n| lat.node_coords(n)[0] as f64)
            .collect();
        let active = vec![true, false];
        let frozen = vec![false, true];
        let ls = LevelSet::new(&lat, &nodal, &active, &frozen, 4);
        let d = ls.density(0.5, &frozen);
        assert_eq!(d, vec![0.5, 1.0]);
        assert!(ls.find(5.0).is_err());
    }
}
