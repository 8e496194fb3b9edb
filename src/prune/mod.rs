//! Phase 1, design space pruning: pointwise constraints, their maximal elements on the domain
//! grid, and the intersection of all of them (identical in any order).
//!
//! A pointwise constraint is a membership test that depends on the query point alone. Each one
//! is evaluated on the domain's cells independently of the others, so the maximal element
//! Ω*_P = Ω0 ∩ Ω*_1 ∩ … ∩ Ω*_n and the per-constraint provenance do not depend on the order.

pub mod access;
pub mod ball_cover;
pub mod certify;
pub mod check;
pub mod constraints;
pub mod distributed;
pub mod surface;

use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;

use crate::dist::{Communicator, Serial};
use crate::error::{Error, Result};
use crate::geom::{GridSpec, Occupancy};

pub use crate::geom::sweep_margin::MarginAt;
pub use constraints::{ContainmentUnderMotion, KeepRegion, Side, TrajectoryTest};
pub use surface::smooth_surface;

/// How a cell is classified against a constraint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The cell centre satisfies the constraint.
    #[default]
    Center,
    /// Certified: every point of the cell (the ball of its half-diagonal) satisfies it, so any
    /// design made of such cells satisfies the constraint at any resolution.
    Inner,
}

impl Mode {
    /// The certification radius of a cell of `spec` in this mode.
    pub fn radius(&self, spec: &GridSpec) -> f64 {
        match self {
            Mode::Center => 0.0,
            Mode::Inner => spec.half_diagonal(),
        }
    }
}

/// A constraint that can be decided from the query point alone.
pub trait PointwiseConstraint: Send + Sync {
    /// The user's name for it.
    fn name(&self) -> &str;
    /// Its kind, as written in problem files (e.g. `containment_under_motion`).
    fn kind(&self) -> &'static str;
    /// One line saying what it requires.
    fn description(&self) -> String;
    /// Whether every point within distance `r` of `x` satisfies it (`r = 0`: the point itself).
    fn admits(&self, x: DVec3, r: f64) -> bool;
    /// A continuous margin g*(x), ≤ 0 where feasible, whose zero level is the boundary of the
    /// maximal element; `None` where the constraint has none.
    fn margin(&self, _x: DVec3) -> Option<f64> {
        None
    }
    /// [`PointwiseConstraint::margin`], worked out only as far as needed to tell whether it
    /// exceeds `t` (`t = ∞`: in full). [`MarginAt::Exact`] values equal the margin to within
    /// 1e-12 of the constraint's geometry's size. The default evaluates the margin in full.
    fn margin_until(&self, x: DVec3, _t: f64) -> Option<MarginAt> {
        self.margin(x).map(MarginAt::Exact)
    }
    /// Bounds `(lo, hi)` of the margin at every point within `rho` of `x`, where `lo` may stop at
    /// any value above `ceiling` and `hi` need not be worked out below `floor`; `None` (the
    /// default) where there are none.
    fn margin_bounds(
        &self,
        _x: DVec3,
        _rho: f64,
        _ceiling: f64,
        _floor: f64,
    ) -> Option<(f64, f64)> {
        None
    }
    /// Re-check a design against the constraint by a forward test independent of
    /// [`PointwiseConstraint::classify`] (dense sampled poses, direct intersection tests, another
    /// point-membership method), at the points `mode` promises: the centres (`center`) or the
    /// corners (`inner`) of the design's boundary cells. `None` where the constraint has no
    /// independent test.
    fn check(&self, _design: &Occupancy, _mode: Mode) -> Option<check::Check> {
        None
    }
    /// Forward-test arbitrary points (a delivered mesh's vertices and dense surface samples) by
    /// the same test as [`PointwiseConstraint::check`] and, where the pruner has an exact test
    /// that applies (the trajectory test of rotations and translations), by that one too: a
    /// point fails when either test fails it. `None` where the constraint has no forward test.
    fn check_points(&self, _points: &[DVec3]) -> Option<check::Check> {
        None
    }
    /// Which membership test decides cells of `spec` in `mode`, and its pose count where it
    /// samples poses: `("exact", None)`, `("swept_slab", None)`, `("sampled", Some(n))`. `None`
    /// where the constraint has a single method.
    fn test_used(&self, _mode: Mode, _spec: &GridSpec) -> Option<(String, Option<usize>)> {
        None
    }
    /// Classify the cells of `spec` selected by `mask` (unselected cells come out `false`).
    /// The default tests [`PointwiseConstraint::admits`] at every selected cell centre in parallel;
    /// grid-based constraints (convolutions) override it. An error where the mode's guarantee
    /// cannot be kept (never a silent downgrade).
    fn classify(&self, spec: &GridSpec, mode: Mode, mask: &[bool]) -> Result<Vec<bool>> {
        let r = mode.radius(spec);
        Ok(mask
            .par_iter()
            .enumerate()
            .with_min_len(64)
            .map(|(i, &m)| m && self.admits(spec.center_of(i), r))
            .collect())
    }
    /// Whether, in `mode`, [`PointwiseConstraint::classify_volumes`] decides every selected cell
    /// from that cell alone (not from the mask's other cells nor the grid as a whole) and reports
    /// no volumes: then the mask may be split into parts classified apart (by the ranks of a
    /// distributed run, [`distributed`]) and the union is the whole answer. `false` (the
    /// default, always safe) has the whole mask classified at once.
    fn cellwise(&self, _mode: Mode) -> bool {
        false
    }
    /// [`PointwiseConstraint::classify`] with, where the constraint certifies below the cell
    /// (containment under motion in `inner` mode, [`certify`]), the volumes it proved.
    fn classify_volumes(&self, spec: &GridSpec, mode: Mode, mask: &[bool]) -> Result<Classified> {
        Ok(Classified {
            cells: self.classify(spec, mode, mask)?,
            certified_volume: None,
            undecided_volume: None,
            refinement: None,
        })
    }
}

/// Cells of a classification and, for certified results, what was proved below the cell.
#[derive(Clone, Debug)]
pub struct Classified {
    /// The cells that satisfy the constraint (in the mode's sense).
    pub cells: Vec<bool>,
    /// Volume proved to satisfy it, sub-cells of boundary cells included (`inner` only).
    pub certified_volume: Option<f64>,
    /// Volume neither proved feasible nor infeasible at the finest sub-cell level (`inner` only).
    pub undecided_volume: Option<f64>,
    /// How deep the boundary cells were refined, under which budget (`inner` only).
    pub refinement: Option<certify::Refinement>,
}

/// What one constraint did to the domain.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Provenance {
    /// Constraint name.
    pub name: String,
    /// Constraint kind.
    pub kind: String,
    /// Always "pointwise" here (the class decides the solver).
    pub class: &'static str,
    /// What it requires.
    pub description: String,
    /// Domain cells it removes (whether or not another constraint removes them too).
    #[serde(skip)]
    pub removed: Vec<bool>,
    /// Volume of the removed cells.
    pub removed_volume: f64,
    /// Wall time of its classification.
    pub seconds: f64,
    /// How its cells were classified.
    pub mode: Mode,
    /// Which membership test ran ([`PointwiseConstraint::test_used`]), if the kind has several.
    pub test: Option<String>,
    /// Poses of a sampled test.
    pub poses: Option<usize>,
    /// Volume proved feasible down to sub-cells (certified `inner` results only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certified_volume: Option<f64>,
    /// Volume of boundary sub-cells left undecided (certified `inner` results only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub undecided_volume: Option<f64>,
    /// Depth and cost of the boundary cells' refinement (certified `inner` results only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refinement: Option<certify::Refinement>,
}

/// The maximal element of a set of pointwise constraints on a domain grid.
#[derive(Clone, Debug)]
pub struct MaximalElement {
    /// The domain Ω0 as cells.
    pub domain: Occupancy,
    /// Cells that satisfy every constraint: Ω*_P.
    pub occupancy: Occupancy,
    /// Cells that must stay material (preserved regions), all inside `occupancy`.
    pub preserved: Vec<bool>,
    /// Per constraint, in the order given.
    pub provenance: Vec<Provenance>,
}

impl MaximalElement {
    /// Volume of the maximal element.
    pub fn volume(&self) -> f64 {
        self.occupancy.volume()
    }
}

/// Intersect the maximal elements of `constraints` (each with its classification mode) on
/// `domain`. `preserved` marks cells that
/// must remain: if a constraint removes one, the problem is infeasible and the error says which
/// constraint and where. `on_constraint(i, name)` is called before each constraint (progress).
pub fn prune<R: crate::cancel::Flow>(
    domain: &Occupancy,
    preserved: Option<&[bool]>,
    constraints: &[(Box<dyn PointwiseConstraint>, Mode)],
    on_constraint: impl FnMut(usize, &str) -> R,
) -> Result<MaximalElement> {
    prune_on(&Serial, domain, preserved, constraints, on_constraint)
}

/// [`prune`] by the ranks of `comm` together ([`distributed::classify_on`]): every rank calls it
/// with the same arguments and gets the same maximal element, bit for bit that of one process.
pub fn prune_on<R: crate::cancel::Flow>(
    comm: &dyn Communicator,
    domain: &Occupancy,
    preserved: Option<&[bool]>,
    constraints: &[(Box<dyn PointwiseConstraint>, Mode)],
    mut on_constraint: impl FnMut(usize, &str) -> R,
) -> Result<MaximalElement> {
    let spec = domain.spec;
    let mut cells = domain.cells.clone();
    let mut provenance = Vec::with_capacity(constraints.len());
    for (i, (c, mode)) in constraints.iter().enumerate() {
        let mode = *mode;
        crate::cancel::check(on_constraint(i, c.name()).flow())?;
        let t = Instant::now();
        let Classified {
            cells: ok,
            certified_volume,
            undecided_volume,
            refinement,
        } = distributed::classify_on(comm, c.as_ref(), &spec, mode, &domain.cells)?;
        let removed: Vec<bool> = domain
            .cells
            .iter()
            .zip(&ok)
            .map(|(&d, &k)| d && !k)
            .collect();
        for (m, &k) in cells.iter_mut().zip(&ok) {
            *m &= k;
        }
        let n_removed = removed.iter().filter(|&&r| r).count();
        provenance.push(Provenance {
            name: c.name().to_string(),
            kind: c.kind().to_string(),
            class: "pointwise",
            description: c.description(),
            removed,
            removed_volume: n_removed as f64 * spec.cell_volume(),
            seconds: t.elapsed().as_secs_f64(),
            mode,
            test: c.test_used(mode, &spec).map(|t| t.0),
            poses: c.test_used(mode, &spec).and_then(|t| t.1),
            certified_volume,
            undecided_volume,
            refinement,
        });
    }
    let preserved: Vec<bool> = match preserved {
        Some(p) => p.iter().zip(&domain.cells).map(|(&p, &d)| p && d).collect(),
        None => vec![false; spec.len()],
    };
    let mut conflicts = Vec::new();
    for p in &provenance {
        let hit: Vec<usize> = (0..spec.len())
            .filter(|&i| preserved[i] && p.removed[i])
            .collect();
        if let Some(&first) = hit.first() {
            conflicts.push(format!(
                "constraint `{}` ({}) removes {} preserved cells, e.g. the cell at {}",
                p.name,
                p.kind,
                hit.len(),
                spec.center_of(first)
            ));
        }
    }
    if !conflicts.is_empty() {
        return Err(Error::Infeasible(format!(
            "no feasible design exists: {}; relax the constraint or shrink the preserved region",
            conflicts.join("; ")
        )));
    }
    let occupancy = Occupancy { spec, cells };
    if occupancy.count() == 0 {
        let worst = provenance
            .iter()
            .max_by(|a, b| a.removed_volume.total_cmp(&b.removed_volume))
            .map(|p| {
                format!(
                    " (`{}` alone removes {:.6} of {:.6})",
                    p.name,
                    p.removed_volume,
                    domain.volume()
                )
            })
            .unwrap_or_default();
        return Err(Error::Infeasible(format!(
            "no feasible design exists: the constraints leave no material, their intersection with the domain is empty{worst}"
        )));
    }
    Ok(MaximalElement {
        domain: domain.clone(),
        occupancy,
        preserved,
        provenance,
    })
}

/// The initial design domain Ω0: a box or a closed mesh (e.g. the raw stock).
pub enum Domain {
    /// An axis-aligned box.
    Box {
        /// Minimum corner.
        min: DVec3,
        /// Maximum corner.
        max: DVec3,
    },
    /// A closed mesh.
    Mesh(Box<crate::geom::MeshSolid>),
}

impl Domain {
    /// Bounding box of the domain.
    pub fn bounds(&self) -> crate::geom::Aabb {
        match self {
            Domain::Box { min, max } => crate::geom::Aabb {
                min: *min,
                max: *max,
            },
            Domain::Mesh(m) => m.bounds(),
        }
    }

    /// The grid of cell size `voxel` covering the domain: planar (2D) for a box flat in z (a
    /// 2-coordinate box), 3D otherwise, even when one voxel thick.
    pub fn grid(&self, voxel: f64) -> Result<GridSpec> {
        let b = self.bounds();
        GridSpec::covering(b.min, b.max, voxel)
    }

    /// The domain's cells on `spec`: centre inside (`Center`) or whole cell inside (`Inner`).
    pub fn cells(&self, spec: GridSpec, mode: Mode) -> Occupancy {
        let h = 0.5 * spec.spacing;
        let cells = (0..spec.len())
            .into_par_iter()
            .map(|i| {
                let c = spec.center_of(i);
                match (self, mode) {
                    (Domain::Box { min, max }, Mode::Center) => {
                        c.cmpge(*min).all() && c.cmple(*max).all()
                    }
                    (Domain::Box { min, max }, Mode::Inner) => {
                        let half = if spec.is_planar() {
                            DVec3::new(h, h, 0.0)
                        } else {
                            DVec3::splat(h)
                        };
                        let tol = 1e-9 * spec.spacing;
                        (c - half).cmpge(*min - tol).all() && (c + half).cmple(*max + tol).all()
                    }
                    (Domain::Mesh(m), Mode::Center) => crate::geom::Solid::contains(m, c),
                    (Domain::Mesh(m), Mode::Inner) => {
                        crate::geom::Solid::contains(m, c)
                            && m.bvh().distance(c) >= spec.half_diagonal()
                    }
                }
            })
            .collect();
        Occupancy { spec, cells }
    }
}

/// Regularize a maximal element: the morphological opening of its cells (erode, then dilate by
/// one cell, 6-neighbourhood), which drops slivers thinner than two cells. The result is a subset
/// of the input, so it still satisfies every constraint; preserved cells (`keep`) are kept.
pub fn regularize(occ: &Occupancy, keep: &[bool]) -> Occupancy {
    let opened = occ.open(1);
    let cells = opened
        .cells
        .iter()
        .zip(&occ.cells)
        .zip(keep)
        .map(|((&o, &c), &k)| c && (o || k))
        .collect();
    Occupancy {
        spec: occ.spec,
        cells,
    }
}
