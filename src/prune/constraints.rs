//! The pointwise constraints: containment under motion (unsweep), keep-in / keep-out of a region.

use glam::DVec3;

use crate::error::{Error, Result};
use crate::geom::motion::Motion;
use crate::geom::pmc::{MeshSolid, PmcMethod};
use crate::geom::sweep_margin::{SweepTables, SweptMargin};
use crate::geom::trajectory::{
    ball_stays_inside, has_exact_test, min_signed_distance, trajectory_meets_surface,
};
use crate::geom::{GridSpec, Occupancy, Solid, TriMesh};
use crate::prune::certify::Certifier;
use crate::prune::check::{CHECK_POSES, Check, check_points_of};
use crate::prune::{Classified, MarginAt, Mode, PointwiseConstraint};
use rayon::prelude::*;

/// How containment under a motion is decided for a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrajectoryTest {
    /// Exact for rotations and translations (arc / segment against the envelope's triangles);
    /// certified sphere tracing for other motions and for `inner` cells.
    Exact,
    /// Naive: the point must be inside at `n` evenly spaced poses (for comparison only).
    Sampled(usize),
}

/// Stay inside envelope E while moving by M: x qualifies iff τ x ∈ E for every pose τ ∈ M.
pub struct ContainmentUnderMotion {
    name: String,
    envelope: MeshSolid,
    motion: Motion,
    test: TrajectoryTest,
    margin_step: f64,
    /// What the fast margin reuses, built on its first query.
    tables: std::sync::OnceLock<SweepTables>,
}

/// A closed mesh as a solid with exact parity, or an error naming `what`.
pub fn closed_solid(mesh: &TriMesh, what: &str) -> Result<MeshSolid> {
    let solid = MeshSolid::new(mesh, PmcMethod::Parity)?;
    let report = solid.report();
    if !report.parity_ok() {
        return Err(Error::Invalid(format!(
            "{what} is not closed ({} boundary edges, {} non-manifold edges): it must be a closed mesh (inside and outside are undefined otherwise); repair it (fill holes) first",
            report.boundary_edges, report.non_manifold_edges
        )));
    }
    Ok(solid)
}

impl ContainmentUnderMotion {
    /// The constraint for a closed envelope mesh.
    pub fn new(
        name: &str,
        envelope: &TriMesh,
        motion: Motion,
        test: TrajectoryTest,
    ) -> Result<Self> {
        let envelope = closed_solid(envelope, &format!("the envelope of `{name}`"))?;
        let margin_step = 1e-4 * envelope.bounds().size().max_element();
        Ok(Self {
            name: name.into(),
            envelope,
            motion,
            test,
            margin_step,
            tables: std::sync::OnceLock::new(),
        })
    }

    /// The envelope solid.
    pub fn envelope(&self) -> &MeshSolid {
        &self.envelope
    }

    /// The motion.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// The fast evaluation of [`PointwiseConstraint::margin`] ([`SweptMargin`]).
    fn swept(&self) -> SweptMargin<'_> {
        let tables = self
            .tables
            .get_or_init(|| SweepTables::new(&self.envelope, &self.motion));
        SweptMargin::new(&self.envelope, tables, &self.motion, self.margin_step)
    }
}

impl PointwiseConstraint for ContainmentUnderMotion {
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> &'static str {
        "containment_under_motion"
    }
    fn description(&self) -> String {
        format!("stays inside the envelope under {}", self.motion)
    }
    fn admits(&self, x: DVec3, r: f64) -> bool {
        match self.test {
            TrajectoryTest::Sampled(n) => self.motion.sample(n).iter().all(|p| {
                let y = p.transform_point3(x);
                self.envelope.contains(y) && (r == 0.0 || self.envelope.bvh().distance(y) >= r)
            }),
            TrajectoryTest::Exact if r == 0.0 && has_exact_test(&self.motion) => {
                self.envelope
                    .contains(self.motion.pose(0.0).transform_point3(x))
                    && !trajectory_meets_surface(&self.envelope, &self.motion, x)
            }
            TrajectoryTest::Exact => ball_stays_inside(&self.envelope, &self.motion, x, r),
        }
    }
    fn test_used(&self, mode: Mode, spec: &GridSpec) -> Option<(String, Option<usize>)> {
        Some(match self.test {
            TrajectoryTest::Sampled(n) => ("sampled".into(), Some(n)),
            TrajectoryTest::Exact if mode == Mode::Center && has_exact_test(&self.motion) => {
                ("exact".into(), None)
            }
            TrajectoryTest::Exact => (
                Certifier::test_for(&self.envelope, &self.motion, spec.is_planar()).into(),
                None,
            ),
        })
    }
    /// Centre mode tests each selected cell alone; inner mode's certified octree spends one
    /// refinement budget over all boundary cells, so its cells depend on the whole mask.
    fn cellwise(&self, mode: Mode) -> bool {
        mode == Mode::Center
    }
    fn classify(&self, spec: &GridSpec, mode: Mode, mask: &[bool]) -> Result<Vec<bool>> {
        Ok(self.classify_volumes(spec, mode, mask)?.cells)
    }
    fn classify_volumes(&self, spec: &GridSpec, mode: Mode, mask: &[bool]) -> Result<Classified> {
        if mode == Mode::Inner {
            if let TrajectoryTest::Sampled(_) = self.test {
                return Err(Error::Invalid(format!(
                    "constraint `{}`: `mode = \"inner\"` certifies every point of a cell along the whole motion, which a sampled test cannot; use `test = \"exact\"` or `mode = \"center\"`",
                    self.name
                )));
            }
            let c = Certifier::standard(&self.envelope, &self.motion).classify(spec, mask);
            return Ok(Classified {
                cells: c.cells,
                certified_volume: Some(c.certified_volume),
                undecided_volume: Some(c.undecided_volume),
                refinement: Some(c.refinement),
            });
        }
        Ok(Classified {
            cells: mask
                .par_iter()
                .enumerate()
                .with_min_len(64)
                .map(|(i, &m)| m && self.admits(spec.center_of(i), 0.0))
                .collect(),
            certified_volume: None,
            undecided_volume: None,
            refinement: None,
        })
    }
    fn margin(&self, x: DVec3) -> Option<f64> {
        Some(-min_signed_distance(
            &self.envelope,
            &self.motion,
            x,
            self.margin_step,
        ))
    }
    fn margin_until(&self, x: DVec3, t: f64) -> Option<MarginAt> {
        Some(self.swept().margin_until(x, t))
    }
    fn margin_bounds(&self, x: DVec3, rho: f64, ceiling: f64, floor: f64) -> Option<(f64, f64)> {
        self.swept().bounds(x, rho, ceiling, floor)
    }
    fn check(&self, design: &Occupancy, mode: Mode) -> Option<Check> {
        let pts = check_points_of(design, mode);
        let r = crate::prune::check::check_points(&pts, &self.envelope, &self.motion, CHECK_POSES);
        let mut c = Check::new(
            self,
            &format!(
                "boundary and interior cells (corners for inner) x {CHECK_POSES} evenly spaced poses"
            ),
            r.points,
            &[],
        );
        c.failures = r.exits;
        c.first_failure = r.first_exit;
        c.exact = false;
        c.poses = Some(r.poses);
        c.ok = r.exits == 0;
        Some(c)
    }
    fn check_points(&self, points: &[DVec3]) -> Option<Check> {
        let taus = self.motion.sample(CHECK_POSES);
        let eps = crate::prune::check::tie_tolerance(&self.envelope);
        let exact = has_exact_test(&self.motion);
        let start = self.motion.pose(0.0);
        let bad: Vec<DVec3> = points
            .par_iter()
            .with_min_len(16)
            .filter(|&&x| {
                crate::prune::check::leaves_at_some_pose(&self.envelope, &taus, x, eps)
                    || (exact
                    && (!self.envelope.contains(start.transform_point3(x))
                        || trajectory_meets_surface(&self.envelope, &self.motion, x))
                    // A trajectory that only touches the surface (a point on a face the motion
                    // keeps in its plane) is a tie, inside the closed set: it fails only when
                    // the continuous margin confirms it leaves by more than the tolerance.
                    && match self.swept().margin_until(x, eps) {
                        MarginAt::Exact(g) => g > eps,
                        MarginAt::Above(_) => true,
                        MarginAt::AtMost(_) => false,
                    })
            })
            .copied()
            .collect();
        let method = if exact {
            format!(
                "each point at {CHECK_POSES} evenly spaced poses and by the exact trajectory test the pruner uses (arc / segment against the envelope's triangles; a touching trajectory fails only where the swept margin exceeds the tie tolerance)"
            )
        } else {
            format!("each point at {CHECK_POSES} evenly spaced poses")
        };
        let mut c = Check::new(self, &method, points.len(), &bad);
        c.exact = exact;
        c.poses = Some(taus.len());
        Some(c)
    }
}

/// Which side of a closed region a keep-in / keep-out constraint requires.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Stay inside the region: x ∈ K (`keep_in`).
    In,
    /// Stay outside the region: x ∉ K (`keep_out`).
    Out,
}

/// Keep-in or keep-out of a closed region K (no motion): x ∈ K or x ∉ K. In `inner` mode the
/// whole ball of the cell's half-diagonal must be on the required side (distance to ∂K ≥ r).
pub struct KeepRegion {
    name: String,
    region: MeshSolid,
    /// K by winding numbers, for the forward check (independent of the ray parity that prunes).
    winding: MeshSolid,
    side: Side,
}

impl KeepRegion {
    /// The constraint for a closed region mesh and the side to keep to.
    pub fn new(name: &str, region: &TriMesh, side: Side) -> Result<Self> {
        Ok(Self {
            name: name.into(),
            region: closed_solid(region, &format!("the region of `{name}`"))?,
            winding: MeshSolid::new(region, PmcMethod::Winding)?,
            side,
        })
    }

    /// The region K.
    pub fn region(&self) -> &MeshSolid {
        &self.region
    }

    /// The side required.
    pub fn side(&self) -> Side {
        self.side
    }

    fn on_side(&self, inside: bool) -> bool {
        inside == (self.side == Side::In)
    }
}

impl PointwiseConstraint for KeepRegion {
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> &'static str {
        match self.side {
            Side::In => "keep_in",
            Side::Out => "keep_out",
        }
    }
    fn description(&self) -> String {
        match self.side {
            Side::In => "inside the region".into(),
            Side::Out => "outside the region".into(),
        }
    }
    fn admits(&self, x: DVec3, r: f64) -> bool {
        self.on_side(self.region.contains(x)) && (r == 0.0 || self.region.bvh().distance(x) >= r)
    }
    /// The default classification: [`PointwiseConstraint::admits`] at each selected cell.
    fn cellwise(&self, _mode: Mode) -> bool {
        true
    }
    fn margin(&self, x: DVec3) -> Option<f64> {
        let d = self.region.bvh().distance(x);
        Some(if self.on_side(self.region.contains(x)) {
            -d
        } else {
            d
        })
    }
    fn margin_bounds(&self, x: DVec3, rho: f64, _ceiling: f64, _floor: f64) -> Option<(f64, f64)> {
        // A signed distance: 1-Lipschitz.
        self.margin(x).map(|m| (m - rho, m + rho))
    }
    fn check(&self, design: &Occupancy, mode: Mode) -> Option<Check> {
        Some(self.winding_check(
            &check_points_of(design, mode),
            "boundary and interior cells (corners for inner) against the region by winding numbers",
        ))
    }
    fn check_points(&self, points: &[DVec3]) -> Option<Check> {
        Some(self.winding_check(points, "each point against the region by winding numbers"))
    }
}

impl KeepRegion {
    /// Independent membership at `points`: the generalized winding number instead of the ray
    /// parity that pruned.
    fn winding_check(&self, points: &[DVec3], method: &str) -> Check {
        let winding = &self.winding;
        let eps = crate::prune::check::tie_tolerance(winding);
        let want_inside = self.side == Side::In;
        let bad: Vec<DVec3> = points
            .par_iter()
            .filter(|&&x| crate::prune::check::wrong_side(winding, x, want_inside, eps))
            .copied()
            .collect();
        Check::new(self, method, points.len(), &bad)
    }
}
