//! The pointwise constraints: containment under motion (unsweep), keep-in and keep-out.

use glam::DVec3;

use crate::error::{Error, Result};
use crate::geom::motion::Motion;
use crate::geom::pmc::{MeshSolid, PmcMethod};
use crate::geom::trajectory::{
    ball_stays_inside, has_exact_test, min_signed_distance, trajectory_meets_surface,
};
use crate::geom::{Solid, TriMesh};
use crate::prune::PointwiseConstraint;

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
}

/// A closed mesh as a solid with exact parity, or an error naming `what`.
pub fn closed_solid(mesh: &TriMesh, what: &str) -> Result<MeshSolid> {
    let solid = MeshSolid::new(mesh, PmcMethod::Parity)?;
    let report = solid.report();
    if !report.parity_ok() {
        return Err(Error::Invalid(format!(
            "{what} is not closed ({} boundary edges, {} non-manifold edges): a containment region must be a closed mesh; repair it (fill holes) first",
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
}

impl PointwiseConstraint for ContainmentUnderMotion {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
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
    fn margin(&self, x: DVec3) -> Option<f64> {
        Some(-min_signed_distance(
            &self.envelope,
            &self.motion,
            x,
            self.margin_step,
        ))
    }
}

/// Stay inside a closed region (no motion): x ∈ K.
pub struct KeepIn {
    name: String,
    region: MeshSolid,
}

impl KeepIn {
    /// The constraint for a closed region mesh.
    pub fn new(name: &str, region: &TriMesh) -> Result<Self> {
        Ok(Self {
            name: name.into(),
            region: closed_solid(region, &format!("the region of `{name}`"))?,
        })
    }
}

impl PointwiseConstraint for KeepIn {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> &'static str {
        "keep_in"
    }
    fn description(&self) -> String {
        "inside the region".into()
    }
    fn admits(&self, x: DVec3, r: f64) -> bool {
        self.region.contains(x) && (r == 0.0 || self.region.bvh().distance(x) >= r)
    }
    fn margin(&self, x: DVec3) -> Option<f64> {
        let d = self.region.bvh().distance(x);
        Some(if self.region.contains(x) { -d } else { d })
    }
}

/// Stay out of a closed region: x ∉ K.
pub struct KeepOut {
    name: String,
    region: MeshSolid,
}

impl KeepOut {
    /// The constraint for a closed region mesh.
    pub fn new(name: &str, region: &TriMesh) -> Result<Self> {
        Ok(Self {
            name: name.into(),
            region: closed_solid(region, &format!("the region of `{name}`"))?,
        })
    }
}

impl PointwiseConstraint for KeepOut {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> &'static str {
        "keep_out"
    }
    fn description(&self) -> String {
        "outside the region".into()
    }
    fn admits(&self, x: DVec3, r: f64) -> bool {
        !self.region.contains(x) && (r == 0.0 || self.region.bvh().distance(x) >= r)
    }
    fn margin(&self, x: DVec3) -> Option<f64> {
        let d = self.region.bvh().distance(x);
        Some(if self.region.contains(x) { d } else { -d })
    }
}
