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
//!
//! Distributed ([`LevelSet::find_on`], [`LevelSet::density_on`]): each rank holds the cells of
//! its own elements ([`LevelSet::from_elems`]). Every quantity the bisection decides on is an
//! integer or an extreme, reduced over the ranks ([`Communicator::allreduce_u64`] sums of
//! counts, min/max of the corner extremes), so it is exact and independent of the rank count:
//! the count of samples ≥ τ replaces the sum of fractions (the same number: a fraction is a
//! count over s^dim, and for s^dim a power of two, the default, the f64 sums were exact too).
//! The final quantile is a radix selection on the samples' order-preserving 64-bit keys: eight
//! rounds, each reducing a 256-bucket histogram of the next byte among the remaining
//! candidates, so no rank gathers the samples. The k-th largest sample is one value whatever
//! the order or the ranks that hold them, so τ is the bits of one process on every rank.

use rayon::prelude::*;

use crate::dist::{Communicator, Reduce, Serial};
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
    /// Element `e`'s corner values from `nodal`, with their range.
    fn gather(lat: &Lattice, nodal: &[f64], e: usize) -> Self {
        let nn = lat.nodes_per_elem();
        let [i, j, k] = lat.elem_coords(e);
        let en = lat.elem_nodes(i, j, k);
        let mut v = [0.0; 8];
        for l in 0..nn {
            v[l] = nodal[en[l]];
        }
        let lo = v[..nn].iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v[..nn].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Cell { elem: e, v, lo, hi }
    }

    /// How many of the element's samples are at least `tau` (all, none, or counted).
    #[inline]
    fn above(&self, sub: &SubSamples, tau: f64) -> u64 {
        if self.lo >= tau {
            sub.count() as u64
        } else if self.hi < tau {
            0
        } else {
            sub.values(&self.v).filter(|&x| x >= tau).count() as u64
        }
    }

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
        let cells = (0..lat.num_elems())
            .into_par_iter()
            .filter(|&e| active[e])
            .map(|e| Cell::gather(lat, nodal, e))
            .collect();
        Self {
            cells,
            sub: SubSamples::new(lat.dim, s),
            frozen: frozen.iter().filter(|&&f| f).count(),
        }
    }

    /// The level set over the listed elements `elems` only (this rank's share of the elements
    /// the tracer may change; `nodal` must hold their corners), with `frozen` solid elements
    /// in all (counted once, whichever rank holds them): for [`LevelSet::find_on`].
    pub fn from_elems(
        lat: &Lattice,
        nodal: &[f64],
        elems: &[usize],
        frozen: usize,
        s: usize,
    ) -> Self {
        let cells = elems
            .par_iter()
            .map(|&e| Cell::gather(lat, nodal, e))
            .collect();
        Self {
            cells,
            sub: SubSamples::new(lat.dim, s),
            frozen,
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
    /// samples (a radix selection, O(n)), so the volume meets the target to one sub-cell.
    pub fn find(&self, target: f64) -> Result<f64> {
        self.find_on(&Serial, target)
    }

    /// [`LevelSet::find`] over the cells of every rank of `comm` (each rank holds its own; see
    /// the module doc): every rank returns the same τ, the one of all cells in one process.
    /// Every rank must call it with the same `target`.
    pub fn find_on(&self, comm: &dyn Communicator, target: f64) -> Result<f64> {
        self.find_with(comm, target, 1 << 22)
    }

    /// [`LevelSet::find_on`] with a buffer of `budget` samples (the test of the bisection).
    fn find_with(&self, comm: &dyn Communicator, target: f64, budget: u64) -> Result<f64> {
        let sum = |v: &mut [u64]| comm.allreduce_u64(v, Reduce::Sum);
        let mut n = [self.cells.len() as u64];
        sum(&mut n);
        let full = self.frozen as f64 + n[0] as f64;
        if !(target >= self.frozen as f64 - 1e-9 && target <= full + 1e-9) {
            return Err(Error::Infeasible(format!(
                "target volume {target} elements is outside [{} frozen, {full} start]",
                self.frozen
            )));
        }
        if n[0] == 0 {
            return Ok(0.0);
        }
        let mut ext = [
            self.cells
                .par_iter()
                .map(|c| c.lo)
                .reduce(|| f64::INFINITY, f64::min),
            -self
                .cells
                .par_iter()
                .map(|c| c.hi)
                .reduce(|| f64::NEG_INFINITY, f64::max),
        ];
        comm.allreduce_f64(&mut ext, Reduce::Min);
        let (mut lo, mut hi) = (ext[0], -ext[1]);
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(Error::Numerical(
                "the sensitivity field is not finite; check the loads and the material".into(),
            ));
        }
        let sub = &self.sub;
        let count = sub.count() as u64;
        // For τ in [lo, hi]: `solid` elements are full, `open` ones undecided (`total` of them
        // on all ranks).
        let mut solid = self.frozen as u64;
        let mut open: Vec<&Cell> = self.cells.iter().collect();
        let mut total = n[0];
        while total * count > budget {
            let mid = 0.5 * (lo + hi);
            if !(mid > lo && mid < hi) {
                break;
            }
            let mut above = [open.par_iter().map(|c| c.above(sub, mid)).sum::<u64>()];
            sum(&mut above);
            let v = solid as f64 + above[0] as f64 / count as f64;
            if v >= target {
                lo = mid;
            } else {
                hi = mid;
            }
            // In parallel (the order of `open` is kept: rayon's collect keeps it).
            let mut moved = [open.par_iter().filter(|c| c.lo >= hi).count() as u64, 0];
            open = open
                .into_par_iter()
                .filter(|c| c.lo < hi && c.hi >= lo)
                .collect();
            moved[1] = open.len() as u64;
            sum(&mut moved);
            solid += moved[0];
            total = moved[1];
        }
        let samples: Vec<f64> = open
            .par_iter()
            .flat_map_iter(|c| sub.values(&c.v))
            .collect();
        // The k-th largest sample keeps k samples (ties aside): k = (target − solid) · count.
        let k = ((target - solid as f64) * count as f64).round().max(0.0) as u64;
        let all = total * count;
        Ok(if k == 0 {
            let mut top = [samples.iter().copied().fold(f64::NEG_INFINITY, f64::max)];
            comm.allreduce_f64(&mut top, Reduce::Max);
            if top[0].is_finite() {
                top[0].next_up()
            } else {
                hi
            }
        } else if k >= all {
            let mut least = [samples.iter().copied().fold(lo, f64::min)];
            comm.allreduce_f64(&mut least, Reduce::Min);
            least[0]
        } else {
            kth_largest(comm, &samples, k)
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

    /// [`LevelSet::density`] over the cells of every rank of `comm`: each rank's fractions of
    /// its own cells, all-gathered, so every rank holds the whole design (the same bits).
    pub fn density_on(&self, comm: &dyn Communicator, tau: f64, frozen: &[bool]) -> Vec<f64> {
        if comm.size() == 1 {
            return self.density(tau, frozen);
        }
        let sub = &self.sub;
        let mine: Vec<u8> = self
            .cells
            .par_iter()
            .flat_map_iter(|c| {
                let f = c.fraction(sub, tau);
                (c.elem as u64)
                    .to_le_bytes()
                    .into_iter()
                    .chain(f.to_le_bytes())
            })
            .collect();
        let mut d: Vec<f64> = frozen.iter().map(|&f| f as u8 as f64).collect();
        for part in comm.allgather_bytes(&mine) {
            for pair in part.chunks_exact(16) {
                let word = |at: usize| {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(&pair[at..at + 8]);
                    a
                };
                d[u64::from_le_bytes(word(0)) as usize] = f64::from_le_bytes(word(8));
            }
        }
        d
    }
}

/// The order-preserving key of an f64: ascending keys are ascending [`f64::total_cmp`].
#[inline]
fn key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 { !b } else { b | (1 << 63) }
}

/// The inverse of [`key`].
#[inline]
fn unkey(k: u64) -> f64 {
    f64::from_bits(if k >> 63 == 1 { k & !(1 << 63) } else { !k })
}

/// The `k`-th largest (1-based, in [`f64::total_cmp`] order) of the samples of every rank
/// (`1 ≤ k ≤` their number): a most-significant-byte-first radix selection on [`key`]s. Each
/// round reduces the histogram of the candidates' next byte (256 counts) and keeps the bucket
/// that holds the k-th largest; after eight rounds every byte of its key is known.
fn kth_largest(comm: &dyn Communicator, samples: &[f64], k: u64) -> f64 {
    let mut cand: Vec<u64> = samples.par_iter().map(|&x| key(x)).collect();
    let mut k = k;
    let mut prefix = 0u64;
    for round in 0..8 {
        let shift = 56 - 8 * round;
        // The byte's histogram by chunks in parallel (integer sums: the same whatever the
        // split), then the candidates whose byte is the k-th largest's, in order.
        let mut hist = cand
            .par_chunks(1 << 14)
            .fold(
                || vec![0u64; 256],
                |mut h, chunk| {
                    for &c in chunk {
                        h[((c >> shift) & 255) as usize] += 1;
                    }
                    h
                },
            )
            .reduce(
                || vec![0u64; 256],
                |mut a, b| {
                    a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                    a
                },
            );
        comm.allreduce_u64(&mut hist, Reduce::Sum);
        let mut b = 255;
        while hist[b] < k {
            k -= hist[b];
            b -= 1;
        }
        prefix |= (b as u64) << shift;
        cand = cand
            .into_par_iter()
            .filter(|&c| (c >> shift) & 255 == b as u64)
            .collect();
    }
    unkey(prefix)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::Threads;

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

    /// A rough nodal field with many equal values (ties) and both zeros.
    fn rough(lat: &Lattice) -> Vec<f64> {
        (0..lat.num_nodes())
            .map(|n| match n % 11 {
                0 => 0.0,
                1 => -0.0,
                r => ((n * 7919) % 97) as f64 / 13.0 - 3.0 + r as f64 * 1e-3,
            })
            .collect()
    }

    /// The plain quantile: sort every sample of every cell (the reference of the bisection and
    /// of the radix selection).
    fn sorted_kth(ls: &LevelSet, k: usize) -> f64 {
        let mut all: Vec<f64> = ls.cells.iter().flat_map(|c| ls.sub.values(&c.v)).collect();
        all.sort_by(|a, b| b.total_cmp(a));
        all[k - 1]
    }

    #[test]
    fn the_radix_selection_over_many_parallel_chunks_is_the_sorted_kth_largest() {
        // 100k samples (several histogram chunks), a tenth of them tied at 0.5.
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let samples: Vec<f64> = (0..100_000)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                if i % 10 == 0 {
                    0.5
                } else {
                    (x >> 11) as f64 / (1u64 << 53) as f64 - 0.3
                }
            })
            .collect();
        let mut sorted = samples.clone();
        sorted.sort_by(|a, b| b.total_cmp(a));
        for k in [1, 17, 12_345, 50_000, 99_999, 100_000] {
            let got = kth_largest(&Serial, &samples, k as u64);
            assert_eq!(got.to_bits(), sorted[k - 1].to_bits(), "k = {k}");
        }
    }

    #[test]
    fn the_radix_selection_is_the_sorted_kth_largest_sample_ties_and_signed_zeros_included() {
        let lat = Lattice::new(3, [6, 5, 4]);
        let nodal = rough(&lat);
        let active = vec![true; lat.num_elems()];
        let frozen = vec![false; lat.num_elems()];
        let ls = LevelSet::new(&lat, &nodal, &active, &frozen, 2);
        let samples: Vec<f64> = ls.cells.iter().flat_map(|c| ls.sub.values(&c.v)).collect();
        for k in [
            1,
            2,
            7,
            100,
            samples.len() / 2,
            samples.len() - 1,
            samples.len(),
        ] {
            let got = kth_largest(&Serial, &samples, k as u64);
            assert_eq!(got.to_bits(), sorted_kth(&ls, k).to_bits(), "k = {k}");
        }
        for x in [
            0.0,
            -0.0,
            1.5,
            -2.25,
            f64::MIN_POSITIVE,
            f64::MAX,
            -f64::MAX,
        ] {
            assert_eq!(unkey(key(x)).to_bits(), x.to_bits());
        }
        assert!(key(-0.0) < key(0.0) && key(-1.0) < key(-0.5) && key(0.5) < key(1.0));
    }

    #[test]
    fn tau_on_two_to_four_ranks_is_the_bits_of_one_process_with_and_without_bisection() {
        let lat = Lattice::new(3, [9, 7, 5]);
        let nodal = rough(&lat);
        let ne = lat.num_elems();
        let active: Vec<bool> = (0..ne).map(|e| e % 5 != 0).collect();
        let frozen: Vec<bool> = (0..ne).map(|e| e % 5 == 0 && e % 3 == 0).collect();
        let nf = frozen.iter().filter(|&&f| f).count();
        let cells: Vec<usize> = (0..ne).filter(|&e| active[e]).collect();
        let one = LevelSet::new(&lat, &nodal, &active, &frozen, 4);
        for target in [
            nf as f64 + 0.3,
            100.0,
            171.4,
            250.77,
            cells.len() as f64 + nf as f64,
        ] {
            // A budget of 64 samples makes the bisection run; 2^22 skips it.
            for budget in [64u64, 1 << 22] {
                let serial = one.find_with(&Serial, target, budget).unwrap();
                let d1 = one.density(serial, &frozen);
                for n in 2..=4 {
                    let got = Threads::run(n, |t| {
                        // Rank r holds every n-th cell (not a contiguous range: any split).
                        let mine: Vec<usize> =
                            cells.iter().copied().skip(t.rank()).step_by(n).collect();
                        let ls = LevelSet::from_elems(&lat, &nodal, &mine, nf, 4);
                        let tau = ls.find_with(t, target, budget).unwrap();
                        (tau, ls.density_on(t, tau, &frozen))
                    });
                    for (r, (tau, d)) in got.iter().enumerate() {
                        assert_eq!(
                            tau.to_bits(),
                            serial.to_bits(),
                            "target {target}, budget {budget}, rank {r} of {n}"
                        );
                        assert_eq!(d, &d1, "rank {r} of {n}");
                    }
                }
            }
        }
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
