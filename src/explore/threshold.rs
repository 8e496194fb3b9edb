//! The level-set design {φ ≥ τ} of a nodal field φ: element fractions by sub-sampling, τ by bisection on the fractional volume.
//!
//! Inside an element φ is the bilinear (2D) or trilinear (3D) interpolant of its corner values.
//! The element's material fraction is the share of its `s^dim` sub-cell centres with φ ≥ τ
//! (exact when the element is not cut: all corners above gives 1, all below 0, since the
//! interpolant lies between its corner extremes). Frozen elements count 1, elements outside
//! the start set 0. The volume V(τ) = Σ fractions is non-increasing in τ; bisection on τ
//! brackets the target between V(lo) ≥ target ≥ V(hi) until the bracket is at round-off
//! width, and keeps the side closer to the target. V is a step function with steps of one
//! sub-cell, so the volume is met to within one sub-cell (1/s^dim of an element).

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

    /// Share of the samples where the interpolant of corner values `v` is at least `tau`.
    #[inline]
    pub fn fraction(&self, v: &[f64], tau: f64) -> f64 {
        let v = &v[..self.corners];
        let above = self
            .weights
            .chunks_exact(self.corners)
            .filter(|w| w.iter().zip(v).map(|(a, b)| a * b).sum::<f64>() >= tau)
            .count();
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

    /// The τ whose volume is closest to `target` (in elements), by bisection.
    pub fn find(&self, target: f64) -> Result<f64> {
        let lo0 = self
            .cells
            .iter()
            .map(|c| c.lo)
            .fold(f64::INFINITY, f64::min);
        let hi0 = self
            .cells
            .iter()
            .map(|c| c.hi)
            .fold(f64::NEG_INFINITY, f64::max);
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
        if !(lo0.is_finite() && hi0.is_finite()) {
            return Err(Error::Numerical(
                "the sensitivity field is not finite; check the loads and the material".into(),
            ));
        }
        let (mut lo, mut hi) = (lo0, hi0 + 1e-12 * hi0.abs().max(1e-300));
        if hi <= hi0 {
            hi = hi0 + f64::EPSILON;
        }
        let (mut vlo, mut vhi) = (full, self.volume(hi));
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if !(mid > lo && mid < hi) {
                break;
            }
            let v = self.volume(mid);
            if v >= target {
                (lo, vlo) = (mid, v);
            } else {
                (hi, vhi) = (mid, v);
            }
        }
        Ok(if vlo - target <= target - vhi { lo } else { hi })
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
