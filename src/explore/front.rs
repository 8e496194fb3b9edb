//! What a trace returns: the Pareto front (one point per accepted step), the kept designs, and why it stopped.
//!
//! A [`Design`] is the superlevel set {φ ≥ τ} of its smoothed nodal field φ inside the start
//! set (frozen elements solid); `density` is the per-element fraction of that set the solve
//! used, and [`Design::mesh`] exports the same set's boundary as a closed mesh.

use rayon::prelude::*;
use serde::Serialize;

use crate::error::Result;
use crate::fea::Model;
use crate::geom::{GridSpec, ScalarField, TriMesh, isosurface};

/// A term's value at a front point.
#[derive(Clone, Debug, Serialize)]
pub struct TermPoint {
    /// The term's name.
    pub name: String,
    /// The constrained quantity.
    pub value: f64,
    /// Its bound, if any.
    pub limit: Option<f64>,
    /// `value <= limit` (true without a limit).
    pub feasible: bool,
    /// The weight the term had in this step.
    pub weight: f64,
}

/// One point of the front: a converged (or capped) design at a volume fraction.
#[derive(Clone, Debug, Serialize)]
pub struct FrontPoint {
    /// Volume of the design over the start set's volume.
    pub volume_fraction: f64,
    /// Volume of the design (model units; area × thickness in 2D).
    pub volume: f64,
    /// Weighted sum of the load cases' compliances fᵀu.
    pub compliance: f64,
    /// Largest nodal displacement magnitude over the nodes of the design's solid elements
    /// (fraction ≥ ½), over all load cases.
    pub max_displacement: f64,
    /// Fixed-point iterations of this step (its accepted attempt).
    pub inner_iterations: usize,
    /// Whether the inner loop met the tolerance (false: it hit the cap).
    pub converged: bool,
    /// `Some(C_new/C_old)` when this step's compliance jumped and it was accepted at the
    /// smallest step as a topology change (`Settings::max_jump_ratio`).
    pub jump: Option<f64>,
    /// FE solves spent on this point, rejected attempts included.
    pub solves: usize,
    /// CG iterations of those solves.
    pub cg_iterations: usize,
    /// Wall time spent on this point, seconds.
    pub seconds: f64,
    /// Of which FE solves, seconds.
    pub solve_seconds: f64,
    /// Of which multigrid/factorisation setup (part of the solves), seconds.
    pub setup_seconds: f64,
    /// The volume step Δv that led here.
    pub step: f64,
    /// The level τ of the design.
    pub tau: f64,
    /// Per term, in the order given.
    pub terms: Vec<TermPoint>,
    /// Mass of the design's cells of fraction ≥ ½ (what the `.grid` holds and `check`
    /// weighs): material density × their volume; `None` without a material density.
    pub mass: Option<f64>,
    /// Largest nodal displacement of the design's cells of fraction ≥ ½ analysed as a 0/1
    /// design (what `check` analyses), over all load cases; only with a displacement bound.
    pub design_max_displacement: Option<f64>,
}

/// A traced point that is not delivered: a mass or displacement limit that it breaks.
#[derive(Clone, Debug, Serialize)]
pub struct Undelivered {
    /// The traced point.
    pub point: FrontPoint,
    /// Its mass is above `mass_limit`.
    pub above_mass_limit: bool,
    /// Its displacement is above `max_displacement`.
    pub above_max_displacement: bool,
}

/// A kept design.
#[derive(Clone, Debug)]
pub struct Design {
    /// Its volume fraction.
    pub volume_fraction: f64,
    /// Per-element material fraction in [0, 1].
    pub density: Vec<f64>,
    /// The smoothed sensitivity at the nodes (one value per lattice node).
    pub nodal_field: Vec<f64>,
    /// The level: the design is {nodal_field ≥ tau} inside the start set.
    pub tau: f64,
    /// The start set (the design lies inside it).
    pub start: Vec<bool>,
    /// The frozen elements (always solid).
    pub frozen: Vec<bool>,
}

/// Why the trace stopped.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum StopReason {
    /// It reached the smallest volume fraction asked for.
    MinVolumeFraction,
    /// The next step would exceed the displacement bound; the last point is the lightest design meeting it.
    MaxDisplacement {
        /// The displacement the rejected lighter design had.
        exceeded: f64,
    },
    /// No smaller step recovers (compliance jump, disconnection or no convergence at `min_step`).
    CannotRecover {
        /// What went wrong at the smallest step.
        why: String,
    },
    /// Only frozen material is left.
    OnlyFrozenLeft,
}

/// The traced front.
#[derive(Clone, Debug)]
pub struct ParetoFront {
    /// The delivered points, volume fraction decreasing: every accepted step within the mass
    /// limit and the displacement bound (without them, the first is the start set).
    pub points: Vec<FrontPoint>,
    /// The kept designs among the delivered points (the first and the last delivered, those at
    /// `designs_at` and the one at the mass limit), volume fraction decreasing.
    pub designs: Vec<Design>,
    /// Traced points that break the mass limit or the displacement bound: intermediate
    /// iterates, not part of the delivered family (volume fraction decreasing).
    pub undelivered: Vec<Undelivered>,
    /// Why it stopped.
    pub stop_reason: StopReason,
}

impl ParetoFront {
    /// The kept design closest to volume fraction `vf`.
    pub fn design_at(&self, vf: f64) -> Option<&Design> {
        self.designs.iter().min_by(|a, b| {
            (a.volume_fraction - vf)
                .abs()
                .total_cmp(&(b.volume_fraction - vf).abs())
        })
    }

    /// The front point closest to volume fraction `vf`.
    pub fn point_at(&self, vf: f64) -> Option<&FrontPoint> {
        self.points.iter().min_by(|a, b| {
            (a.volume_fraction - vf)
                .abs()
                .total_cmp(&(b.volume_fraction - vf).abs())
        })
    }
}

impl Design {
    /// The design's boundary as a closed, outward-oriented 2-manifold mesh: the isosurface at τ of
    /// the nodal field's bilinear/trilinear interpolant, sampled `refine` times per element edge
    /// (2 is a good default) on a lattice whose planes include every element face, outside the
    /// start set nothing, frozen elements solid. A planar (2D) model is extruded onto the part's
    /// plate ([`isosurface::plate_z`]).
    ///
    /// **The mesh never leaves the start set** (the closed union of its elements): a sample on
    /// the start set's boundary (in the closure of a start element and of an element that is not,
    /// or of the grid's edge) is clamped just below τ, and samples outside are outside. Every
    /// lattice cube, hence every tetrahedron of the isosurface's split, lies in one element; in
    /// an element outside the start set every sample is then outside, so no surface passes
    /// through it. (Samples at element centres, with the start set's boundary between them, let
    /// the split's diagonal cut the corner of an element outside the start set where two start
    /// elements meet only at a corner.)
    pub fn mesh(&self, model: &Model, refine: usize) -> Result<TriMesh> {
        let r = refine.max(1);
        let g = model.grid;
        let lat = model.lattice;
        let dim = lat.dim;
        let hs = g.spacing / r as f64;
        // Sample (I, J, K) sits at g.origin + (I, J, K)·hs: the isosurface's samples are cell
        // centres, so the sample grid starts half a sample before the element grid.
        let dims = [
            g.dims[0] * r + 1,
            g.dims[1] * r + 1,
            if dim == 3 { g.dims[2] * r + 1 } else { 1 },
        ];
        let half = glam::DVec3::new(0.5 * hs, 0.5 * hs, if dim == 3 { 0.5 * hs } else { 0.0 });
        let spec = GridSpec::new(g.origin - half, hs, dims)?;
        let nn = lat.nodes_per_elem();
        let below = self.tau - f64::EPSILON * self.tau.abs().max(1.0);
        // The elements whose closure holds lattice coordinate `c` along an axis of `n` elements
        // (`None`: beyond the grid's edge).
        let owners = |c: usize, n: usize| -> [Option<usize>; 2] {
            let e = c / r;
            let inside = |e: usize| (e < n).then_some(e);
            if c.is_multiple_of(r) {
                [e.checked_sub(1).and_then(inside), inside(e)]
            } else {
                [inside(e), inside(e)]
            }
        };
        let values: Vec<f64> = (0..spec.len())
            .into_par_iter()
            .map(|idx| {
                let [ci, cj, ck] = spec.coords(idx);
                let ox = owners(ci, g.dims[0]);
                let oy = owners(cj, g.dims[1]);
                let oz = if dim == 3 {
                    owners(ck, g.dims[2])
                } else {
                    [Some(0), Some(0)]
                };
                let (mut first, mut boundary, mut frozen) = (None, false, false);
                for ez in oz {
                    for ey in oy {
                        for ex in ox {
                            match (ex, ey, ez) {
                                (Some(i), Some(j), Some(k)) if self.start[lat.elem(i, j, k)] => {
                                    let e = lat.elem(i, j, k);
                                    frozen |= self.frozen[e];
                                    first.get_or_insert([i, j, k]);
                                }
                                _ => boundary = true,
                            }
                        }
                    }
                }
                let Some([i, j, k]) = first else {
                    return f64::NAN;
                };
                let xi = [
                    ci as f64 / r as f64 - i as f64,
                    cj as f64 / r as f64 - j as f64,
                    if dim == 3 {
                        ck as f64 / r as f64 - k as f64
                    } else {
                        0.0
                    },
                ];
                let en = lat.elem_nodes(i, j, k);
                let mut v = 0.0;
                for (l, &n) in en[..nn].iter().enumerate() {
                    let w: f64 = (0..dim)
                        .map(|ax| {
                            if (l >> ax) & 1 == 1 {
                                xi[ax]
                            } else {
                                1.0 - xi[ax]
                            }
                        })
                        .product();
                    v += w * self.nodal_field[n];
                }
                if frozen {
                    v = v.max(self.tau);
                }
                if boundary { v.min(below) } else { v }
            })
            .collect();
        let mut mesh = isosurface::isosurface(&ScalarField { spec, values }, self.tau)?;
        if dim == 2 {
            // Extruded by one sub-cell: stretch to the plate's thickness.
            isosurface::map_z(
                &mut mesh,
                [g.origin.z, g.origin.z + hs],
                isosurface::plate_z(&g, model.material.thickness),
            );
        }
        Ok(mesh)
    }
}
