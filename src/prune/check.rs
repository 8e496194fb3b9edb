//! Forward verification: densely sample a design and the motion to confirm sweep(M, Ω) ⊆ E.
//!
//! This is the forward problem of containment, independent of how the design was made; it is
//! how every result is re-checked.

use glam::{DAffine3, DVec3};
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

/// Whether `x` is on the wrong side of `envelope` (outside it by more than `eps`) at one of the
/// poses `taus`: the answer of [`wrong_side`] at every pose, with fewer membership tests. A pose
/// whose image `q` is inside at distance `d` from the surface proves every later image within
/// `d` of `q` inside as well (the open ball of radius `d` about `q` meets no surface and is
/// connected), so those are not tested; 720 poses of a swing move a point by a small fraction
/// of its clearance from one to the next. Balls smaller than `1000 eps` are not used (a
/// membership test within rounding of the surface proves nothing about its neighbourhood).
pub fn leaves_at_some_pose(envelope: &MeshSolid, taus: &[DAffine3], x: DVec3, eps: f64) -> bool {
    leaves_with_balls(envelope, taus, x, eps, 1.0 - 1e-9)
}

/// [`leaves_at_some_pose`] with balls of `factor` times the clearance (below 1 to be sound).
fn leaves_with_balls(
    envelope: &MeshSolid,
    taus: &[DAffine3],
    x: DVec3,
    eps: f64,
    factor: f64,
) -> bool {
    let mut ball: Option<(DVec3, f64)> = None;
    for t in taus {
        let q = t.transform_point3(x);
        if let Some((c, r)) = ball
            && (q - c).length() < r
        {
            continue;
        }
        let inside = envelope.contains(q);
        let d = envelope.bvh().distance(q);
        if !inside && d > eps {
            return true;
        }
        ball = (inside && d > 1000.0 * eps).then_some((q, d * factor));
    }
    false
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
        .filter(|(_, x)| leaves_at_some_pose(envelope, &taus, **x, eps))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::pmc::PmcMethod;

    fn hash(i: u64) -> f64 {
        let mut z = i.wrapping_add(0x9e3779b97f4a7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The ball-skipping test gives the answer of testing every pose with `wrong_side`, on
    /// random points over the latch's box (inside, outside and leaving part-way) under three
    /// swings, one of them about an oblique axis. Balls three times too large (a wrong
    /// certificate) miss points that leave.
    #[test]
    fn skipping_poses_inside_clearance_balls_gives_the_every_pose_answer() {
        let m = crate::geom::load_mesh(concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj"))
            .expect("latch");
        let e = MeshSolid::new(&m, PmcMethod::Auto).expect("closed");
        let eps = tie_tolerance(&e);
        let b = e.bounds();
        let motions = [
            Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0),
            Motion::rotation_deg(DVec3::Z, DVec3::new(30.0, 20.0, 0.0), 5.0, 40.0),
            Motion::rotation_deg(
                DVec3::new(0.3, -0.2, 0.9).normalize(),
                DVec3::new(20.0, 10.0, 2.5),
                0.0,
                8.0,
            ),
        ];
        let (mut leave, mut stay, mut missed) = (0, 0, 0);
        for (k, motion) in motions.into_iter().enumerate() {
            let taus = motion.expect("motion").sample(180);
            for i in 0..1500u64 {
                let r = DVec3::new(hash(3 * i), hash(3 * i + 1), hash(3 * i + 2));
                let x = b.min + r * (b.max - b.min);
                let plain = taus
                    .iter()
                    .any(|t| wrong_side(&e, t.transform_point3(x), true, eps));
                let fast = leaves_at_some_pose(&e, &taus, x, eps);
                assert_eq!(fast, plain, "motion {k}, point {x}");
                if plain && !leaves_with_balls(&e, &taus, x, eps, 3.0) {
                    missed += 1;
                }
                if plain {
                    leave += 1;
                } else {
                    stay += 1;
                }
            }
        }
        // Both answers occur, so the comparison sees both kinds of mistake.
        assert!(leave > 500 && stay > 500, "{leave} leave, {stay} stay");
        assert!(missed > 0, "the oversized balls missed no leaving point");
    }
}
