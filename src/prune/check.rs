//! Forward verification: densely sample a design and the motion to confirm sweep(M, Ω) ⊆ E.
//!
//! This is the forward problem of containment, independent of how the design was made; it is
//! how every result is re-checked.

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::motion::Motion;
use crate::geom::{MeshSolid, Occupancy, Solid};

/// What a forward containment check found.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ContainmentReport {
    /// Points of the design tested.
    pub points: usize,
    /// Poses per point.
    pub poses: usize,
    /// Points that leave the envelope at some sampled pose.
    pub exits: usize,
    /// One exiting point, if any.
    pub first_exit: Option<[f64; 3]>,
}

/// Test every point at `poses` evenly spaced poses of `motion`: it must stay inside `envelope`.
pub fn check_points(points: &[DVec3], envelope: &MeshSolid, motion: &Motion, poses: usize) -> ContainmentReport {
    let taus = motion.sample(poses);
    let exits: Vec<usize> = points
        .par_iter()
        .enumerate()
        .with_min_len(16)
        .filter(|(_, x)| taus.iter().any(|t| !envelope.contains(t.transform_point3(**x))))
        .map(|(i, _)| i)
        .collect();
    ContainmentReport {
        points: points.len(),
        poses: taus.len(),
        exits: exits.len(),
        first_exit: exits.first().map(|&i| points[i].to_array()),
    }
}

/// Sample each occupied cell of `design` on a `per_axis`-point lattice spanning the closed cell
/// (corners included), restricted to cells with `only(i)`.
pub fn sample_cells(design: &Occupancy, per_axis: usize, only: impl Fn(usize) -> bool + Sync) -> Vec<DVec3> {
    let spec = design.spec;
    let n = per_axis.max(1);
    let off = |k: usize| if n == 1 { 0.0 } else { k as f64 / (n - 1) as f64 - 0.5 };
    let nz = if spec.is_planar() { 1 } else { n };
    (0..spec.len())
        .into_par_iter()
        .filter(|&i| design.cells[i] && only(i))
        .flat_map_iter(|i| {
            let c = spec.center_of(i);
            let h = spec.spacing;
            (0..n * n * nz).map(move |k| {
                let (a, b, cz) = (k % n, (k / n) % n, k / (n * n));
                let dz = if nz == 1 { 0.0 } else { off(cz) };
                c + DVec3::new(off(a), off(b), dz) * h
            })
        })
        .collect()
}

/// Cells of `occ` with a face neighbour that is empty (or outside the grid).
pub fn boundary_cells(occ: &Occupancy) -> Vec<bool> {
    let s = occ.spec;
    let [nx, ny, nz] = s.dims;
    (0..s.len())
        .into_par_iter()
        .map(|idx| {
            if !occ.cells[idx] {
                return false;
            }
            let [i, j, k] = s.coords(idx);
            let mut nb = vec![];
            if i > 0 { nb.push(idx - 1) } else { return true }
            if i + 1 < nx { nb.push(idx + 1) } else { return true }
            if j > 0 { nb.push(idx - nx) } else { return true }
            if j + 1 < ny { nb.push(idx + nx) } else { return true }
            if nz > 1 {
                if k > 0 { nb.push(idx - nx * ny) } else { return true }
                if k + 1 < nz { nb.push(idx + nx * ny) } else { return true }
            }
            nb.iter().any(|&n| !occ.cells[n])
        })
        .collect()
}
