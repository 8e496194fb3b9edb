//! The smooth boundary of a maximal element: the zero level of the constraints' combined continuous margin.
//!
//! g(x) = max_i (g*_i(x) + r_i), with r_i the certification radius of constraint i's mode, and
//! the domain's own margin ±h; the exported surface is {g = 0}, second-order accurate where the
//! margins are smooth. The margins are evaluated only in a band of two cells around the
//! boundary of the occupied cells; cells farther in or out take ±3h, so the level set cannot
//! move by more than the band.

use rayon::prelude::*;

use crate::error::Result;
use crate::geom::{self, ScalarField, TriMesh};
use crate::prune::{MaximalElement, Mode, PointwiseConstraint};

/// The zero level of the combined margin of `constraints` around `max`'s occupied cells.
pub fn smooth_surface(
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
