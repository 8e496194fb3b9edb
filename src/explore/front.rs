//! What a trace returns: the Pareto front (one point per accepted step), the kept designs, and why it stopped.
//!
//! A [`Design`] is the superlevel set {φ ≥ τ} of its smoothed nodal field φ inside the start
//! set (frozen elements solid); `density` is the per-element fraction of that set the solve
//! used, and [`Design::mesh`] exports the same set's boundary as a closed mesh.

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
    /// (2 is a good default), outside the start set nothing, frozen elements solid. A planar
    /// (2D) model is extruded to the material thickness.
    pub fn mesh(&self, model: &Model, refine: usize) -> Result<TriMesh> {
        let r = refine.max(1);
        let g = model.grid;
        let lat = model.lattice;
        let dim = lat.dim;
        let dims = [
            g.dims[0] * r,
            g.dims[1] * r,
            if dim == 3 { g.dims[2] * r } else { 1 },
        ];
        let spec = GridSpec::new(g.origin, g.spacing / r as f64, dims)?;
        let nn = lat.nodes_per_elem();
        let mut values = vec![f64::NAN; spec.len()];
        let rz = if dim == 3 { r } else { 1 };
        for e in 0..lat.num_elems() {
            if !self.start[e] {
                continue;
            }
            let [i, j, k] = lat.elem_coords(e);
            let en = lat.elem_nodes(i, j, k);
            for c in 0..rz {
                for b in 0..r {
                    for a in 0..r {
                        let xi = [
                            (a as f64 + 0.5) / r as f64,
                            (b as f64 + 0.5) / r as f64,
                            (c as f64 + 0.5) / r as f64,
                        ];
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
                        if self.frozen[e] {
                            v = v.max(self.tau);
                        }
                        let idx = spec.index(i * r + a, j * r + b, k * rz + c);
                        values[idx] = v;
                    }
                }
            }
        }
        let mut mesh = isosurface::isosurface(&ScalarField { spec, values }, self.tau)?;
        if dim == 2 {
            // Extruded by one sub-cell: stretch to the plate's thickness.
            isosurface::map_z(
                &mut mesh,
                [g.origin.z, g.origin.z + spec.spacing],
                isosurface::plate_z(&g, model.material.thickness),
            );
        }
        Ok(mesh)
    }
}
