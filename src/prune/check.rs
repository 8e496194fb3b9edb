//! Forward verification: densely sample a design and the motion to confirm sweep(M, Ω) ⊆ E.
//!
//! This is the forward problem of containment, independent of how the design was made; it is
//! how every result is re-checked.

use glam::DVec3;
use rayon::prelude::*;

use crate::geom::motion::Motion;
use crate::geom::{MeshSolid, Occupancy, Solid};
use crate::prune::Mode;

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

/// The rounding tolerance of a forward check against `solid`: 1e-9 of its box diagonal.
pub fn tie_tolerance(solid: &MeshSolid) -> f64 {
    1e-9 * solid.bvh().bounds().size().length()
}

/// Whether `p` is on the wrong side of `solid` by more than `eps`: `inside` wanted and `p` is
/// outside (or the reverse), farther than `eps` from the surface. Points within rounding of the
/// surface are ties and pass: the constraints are closed sets (touching the envelope is inside).
pub fn wrong_side(solid: &MeshSolid, p: DVec3, inside: bool, eps: f64) -> bool {
    solid.contains(p) != inside && solid.bvh().distance(p) > eps
}

/// Test every point at `poses` evenly spaced poses of `motion`: it must stay inside `envelope`
/// (to [`tie_tolerance`]).
pub fn check_points(
    points: &[DVec3],
    envelope: &MeshSolid,
    motion: &Motion,
    poses: usize,
) -> ContainmentReport {
    let taus = motion.sample(poses);
    let eps = tie_tolerance(envelope);
    let exits: Vec<usize> = points
        .par_iter()
        .enumerate()
        .with_min_len(16)
        .filter(|(_, x)| {
            taus.iter()
                .any(|t| wrong_side(envelope, t.transform_point3(**x), true, eps))
        })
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
pub fn sample_cells(
    design: &Occupancy,
    per_axis: usize,
    only: impl Fn(usize) -> bool + Sync,
) -> Vec<DVec3> {
    let spec = design.spec;
    let n = per_axis.max(1);
    let off = |k: usize| {
        if n == 1 {
            0.0
        } else {
            k as f64 / (n - 1) as f64 - 0.5
        }
    };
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

/// Poses per point of the containment forward check.
pub const CHECK_POSES: usize = 720;

/// At most this many points of boundary cells per forward check (evenly strided beyond it).
pub const CHECK_MAX_POINTS: usize = 100_000;

/// At most this many interior cells per forward check (evenly strided beyond it).
pub const CHECK_MAX_INTERIOR_CELLS: usize = 25_000;

/// The points a forward check tests on a design: the centres (`center`) or the corners
/// (`inner`) of its boundary cells, at most [`CHECK_MAX_POINTS`] (evenly strided), then those of
/// its interior cells, at most [`CHECK_MAX_INTERIOR_CELLS`] cells (evenly strided). The interior
/// matters: a keep-out region or a cavity of an envelope inside the design meets no boundary cell.
pub fn check_points_of(design: &Occupancy, mode: Mode) -> Vec<DVec3> {
    let edge = design.boundary();
    let per_axis = if mode == Mode::Inner { 2 } else { 1 };
    let all = sample_cells(design, per_axis, |i| edge[i]);
    let stride = all.len().div_ceil(CHECK_MAX_POINTS).max(1);
    let mut pts: Vec<DVec3> = all.into_iter().step_by(stride).collect();
    let interior: Vec<usize> = (0..design.spec.len())
        .filter(|&i| design.cells[i] && !edge[i])
        .collect();
    let stride = interior.len().div_ceil(CHECK_MAX_INTERIOR_CELLS).max(1);
    let mut chosen = vec![false; design.spec.len()];
    for &i in interior.iter().step_by(stride) {
        chosen[i] = true;
    }
    pts.extend(sample_cells(design, per_axis, |i| chosen[i]));
    pts
}

/// The outcome of re-checking a design against one constraint by a forward test that is
/// independent of the method that pruned it. `ok` is computed: false when any tested point fails.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Check {
    /// The constraint's name.
    pub constraint: String,
    /// The constraint's kind.
    pub kind: String,
    /// What was tested, and how.
    pub method: String,
    /// Points (or positions) tested.
    pub points: usize,
    /// Points that violate the constraint.
    pub failures: usize,
    /// One violating point, if any.
    pub first_failure: Option<[f64; 3]>,
    /// Whether the check is exact at its points (`true`) or samples a continuum, such as the
    /// poses of a motion (`false`).
    pub exact: bool,
    /// Poses per point, for a check along a motion (sampled evenly in the motion parameter).
    pub poses: Option<usize>,
    /// No failures.
    pub ok: bool,
}

impl Check {
    /// A check of constraint `c` by `method` over `points` points, `bad` of which failed.
    pub fn new(
        c: &dyn crate::prune::PointwiseConstraint,
        method: &str,
        points: usize,
        bad: &[DVec3],
    ) -> Check {
        Check {
            constraint: c.name().to_string(),
            kind: c.kind().to_string(),
            method: method.to_string(),
            points,
            failures: bad.len(),
            first_failure: bad.first().map(|p| p.to_array()),
            exact: true,
            poses: None,
            ok: bad.is_empty(),
        }
    }
}
