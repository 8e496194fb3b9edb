//! Binary morphology on occupancy grids: boundary cells, dilation, erosion, opening (6-neighbourhood).
//!
//! Face neighbours only (6 in 3D, 4 on a planar grid, whose single layer has no z neighbours;
//! a 3D grid of one layer has z neighbours outside the grid).
//! Cells outside the grid count as empty: a cell on the grid's border is a boundary cell, and
//! erosion removes it. Each step is one parallel pass over the cells.

use rayon::prelude::*;

use crate::geom::{GridSpec, Occupancy};

/// The face neighbours of cell `idx` on `spec`: `None` where the neighbour lies outside the
/// grid; z neighbours are absent (not `None`) on a planar grid.
fn neighbours(spec: &GridSpec, idx: usize) -> ([Option<usize>; 6], usize) {
    let [nx, ny, nz] = spec.dims;
    let [i, j, k] = spec.coords(idx);
    let nb = [
        (i > 0).then(|| idx - 1),
        (i + 1 < nx).then(|| idx + 1),
        (j > 0).then(|| idx - nx),
        (j + 1 < ny).then(|| idx + nx),
        (k > 0).then(|| idx - nx * ny),
        (k + 1 < nz).then(|| idx + nx * ny),
    ];
    (nb, if spec.is_planar() { 4 } else { 6 })
}

impl Occupancy {
    /// The complement on the same grid.
    pub fn complement(&self) -> Occupancy {
        Occupancy {
            spec: self.spec,
            cells: self.cells.iter().map(|c| !c).collect(),
        }
    }

    /// Occupied cells with a face neighbour that is empty or outside the grid.
    pub fn boundary(&self) -> Vec<bool> {
        (0..self.spec.len())
            .into_par_iter()
            .map(|idx| {
                if !self.cells[idx] {
                    return false;
                }
                let (nb, n) = neighbours(&self.spec, idx);
                nb[..n].iter().any(|o| o.is_none_or(|o| !self.cells[o]))
            })
            .collect()
    }

    /// Dilation by `steps` face-neighbour steps (cells outside the grid are never added).
    pub fn dilate(&self, steps: usize) -> Occupancy {
        self.repeat(steps, |src, nb| nb.iter().flatten().any(|&o| src[o]), true)
    }

    /// Erosion by `steps` face-neighbour steps (outside the grid counts as empty).
    pub fn erode(&self, steps: usize) -> Occupancy {
        self.repeat(
            steps,
            |src, nb| nb.iter().all(|o| o.is_some_and(|o| src[o])),
            false,
        )
    }

    /// `steps` parallel passes; a cell whose state is `keep_if` stays, others take
    /// `rule(cells, face neighbours)`.
    fn repeat(
        &self,
        steps: usize,
        rule: impl Fn(&[bool], &[Option<usize>]) -> bool + Sync,
        keep_if: bool,
    ) -> Occupancy {
        let mut cur = self.clone();
        for _ in 0..steps {
            let src = &cur.cells;
            let cells = (0..self.spec.len())
                .into_par_iter()
                .map(|idx| {
                    if src[idx] == keep_if {
                        return keep_if;
                    }
                    let (nb, n) = neighbours(&self.spec, idx);
                    rule(src, &nb[..n])
                })
                .collect();
            cur = Occupancy {
                spec: self.spec,
                cells,
            };
        }
        cur
    }

    /// Morphological opening (erode, then dilate, by `steps`): drops features thinner than
    /// `2 steps + 1` cells; the result is a subset of `self`.
    pub fn open(&self, steps: usize) -> Occupancy {
        let opened = self.erode(steps).dilate(steps);
        Occupancy {
            spec: self.spec,
            cells: opened
                .cells
                .iter()
                .zip(&self.cells)
                .map(|(&o, &c)| o && c)
                .collect(),
        }
    }

    /// This occupancy sampled at the cell centres of another grid (cells whose centre falls
    /// outside this grid are empty). The identity when `spec` is this grid.
    pub fn resample(&self, spec: GridSpec) -> Occupancy {
        if spec == self.spec {
            return self.clone();
        }
        let cells = (0..spec.len())
            .into_par_iter()
            .map(|i| {
                self.spec
                    .cell_of(spec.center_of(i))
                    .is_some_and(|[a, b, c]| self.get(a, b, c))
            })
            .collect();
        Occupancy { spec, cells }
    }
}

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use super::*;

    fn brute_boundary(o: &Occupancy) -> Vec<bool> {
        let [nx, ny, nz] = o.spec.dims;
        let mut out = vec![false; o.spec.len()];
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if !o.get(i, j, k) {
                        continue;
                    }
                    let mut offs = vec![(-1i64, 0i64, 0i64), (1, 0, 0), (0, -1, 0), (0, 1, 0)];
                    if nz > 1 {
                        offs.extend([(0, 0, -1), (0, 0, 1)]);
                    }
                    out[o.spec.index(i, j, k)] = offs.iter().any(|&(a, b, c)| {
                        let (u, v, w) = (i as i64 + a, j as i64 + b, k as i64 + c);
                        u < 0
                            || v < 0
                            || w < 0
                            || u >= nx as i64
                            || v >= ny as i64
                            || w >= nz as i64
                            || !o.get(u as usize, v as usize, w as usize)
                    });
                }
            }
        }
        out
    }

    fn random(dims: [usize; 3], seed: u64) -> Occupancy {
        let spec = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
        let mut s = seed;
        let cells = (0..spec.len())
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                !(s >> 33).is_multiple_of(3)
            })
            .collect();
        Occupancy { spec, cells }
    }

    #[test]
    fn boundary_matches_a_brute_force_walk_in_2d_and_3d() {
        for dims in [[9, 7, 1], [6, 5, 4]] {
            let o = random(dims, 7);
            assert_eq!(o.boundary(), brute_boundary(&o));
        }
    }

    #[test]
    fn erosion_is_the_complement_of_dilating_the_complement_inside_the_grid() {
        let o = random([8, 6, 5], 3);
        // Outside the grid counts as empty for erosion; a one-cell frame of empty cells around
        // the grid makes both definitions agree.
        let eroded = o.erode(1);
        let dual = o.complement().dilate(1).complement();
        for idx in 0..o.spec.len() {
            let [i, j, k] = o.spec.coords(idx);
            let border = i == 0 || j == 0 || k == 0 || i == 7 || j == 5 || k == 4;
            if border {
                assert!(!eroded.cells[idx]);
            } else {
                assert_eq!(eroded.cells[idx], dual.cells[idx]);
            }
        }
    }

    #[test]
    fn opening_removes_a_one_cell_sliver_and_keeps_a_block() {
        let spec = GridSpec::new(DVec3::ZERO, 1.0, [12, 8, 1]).unwrap();
        let mut o = Occupancy::filled(spec, false);
        for j in 1..6 {
            for i in 1..6 {
                o.cells[spec.index(i, j, 0)] = true;
            }
        }
        for i in 6..11 {
            o.cells[spec.index(i, 3, 0)] = true;
        }
        let opened = o.open(1);
        // A cross-shaped element: the block keeps its faces but loses its corners.
        assert!(opened.get(3, 3, 0) && opened.get(1, 3, 0) && !opened.get(1, 1, 0));
        assert!((7..11).all(|i| !opened.get(i, 3, 0)));
    }

    #[test]
    fn resampling_onto_the_same_grid_is_the_identity_and_onto_a_finer_grid_keeps_volume() {
        let o = random([6, 4, 3], 11);
        assert_eq!(o.resample(o.spec), o);
        let fine = GridSpec::new(DVec3::ZERO, 0.5, [12, 8, 6]).unwrap();
        assert!((o.resample(fine).volume() - o.volume()).abs() < 1e-12);
    }
}
