//! The pruning sections of a problem: the domain Ω0, the pointwise constraints with their modes, the preserved cells.

use std::path::PathBuf;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::{Aabb, Cuboid, Occupancy, Solid, TriMesh};
use crate::problem::Problem;
use crate::problem::motion::{build_motion, leaves_plane};
use crate::problem::spec::{BoxSpec, RegionSpec};
use crate::prune::access::{Body, FixtureAccessibility, MinkowskiContainment};
use crate::prune::constraints::{
    ContainmentUnderMotion, KeepRegion, Side, TrajectoryTest, closed_solid,
};
use crate::prune::{Domain, MaximalElement, Mode, PointwiseConstraint, prune_on};

/// The pointwise constraints of a problem, each with its mode.
pub type Constraints = Vec<(Box<dyn PointwiseConstraint>, Mode)>;

impl Problem {
    /// Phase 1 for this problem: the maximal element of its pointwise constraints on the domain
    /// grid (regularized when `[domain] regularize`), and the constraints it was built from.
    /// `on_constraint(i, n, name)` is called before each of the `n` constraints (progress); it
    /// may stop the call ([`crate::cancel`]).
    pub fn maximal_element<R: crate::cancel::Flow>(
        &self,
        on_constraint: impl FnMut(usize, usize, &str) -> R,
    ) -> Result<(MaximalElement, Constraints)> {
        self.maximal_element_on(&crate::dist::Serial, on_constraint)
    }

    /// [`Problem::maximal_element`] by the ranks of `comm` together ([`crate::prune::prune_on`]):
    /// every rank calls it and gets the same result, that of one process.
    pub fn maximal_element_on<R: crate::cancel::Flow>(
        &self,
        comm: &dyn crate::dist::Communicator,
        mut on_constraint: impl FnMut(usize, usize, &str) -> R,
    ) -> Result<(MaximalElement, Constraints)> {
        let spec = self.grid()?;
        let (domain, _) = self.domain()?;
        let cells = domain.cells(spec, self.default_mode());
        if cells.count() == 0 {
            return Err(self.err("the domain holds no whole voxel; use a smaller [domain] voxel"));
        }
        let preserved = self.preserved(&cells)?;
        let constraints = self.constraints()?;
        let n = constraints.len();
        // An infeasible problem stays an infeasible error (named by the file), a stop a stop.
        let mut max = prune_on(
            comm,
            &cells,
            preserved.as_deref(),
            &constraints,
            |i, name| on_constraint(i, n, name),
        )
        .map_err(|e| match e {
            Error::Infeasible(m) => Error::Infeasible(format!("{}: {m}", self.path.display())),
            Error::Cancelled => Error::Cancelled,
            e => self.err(e),
        })?;
        if self.file.domain.regularize {
            max.occupancy = crate::prune::regularize(&max.occupancy, &max.preserved);
        }
        Ok((max, constraints))
    }

    /// The domain Ω0 (a box or a closed mesh) and its voxel size.
    pub fn domain(&self) -> Result<(Domain, f64)> {
        let d = &self.file.domain;
        if !(d.voxel.is_finite() && d.voxel > 0.0) {
            return Err(self.err(format!(
                "[domain] voxel = {} must be a positive number",
                d.voxel
            )));
        }
        let dom = match (&d.bounds, &d.mesh) {
            (Some(b), None) => {
                let (min, max) = self.box_corners(b, "[domain] box")?;
                let axes = b.min.len();
                if let Some(a) = (0..axes).find(|&a| max[a] <= min[a]) {
                    return Err(self.err(format!(
                        "[domain] box has zero extent along {} (min {:?}, max {:?}); a 2D problem gives 2 coordinates per corner, a 3D one a positive thickness",
                        ["x", "y", "z"][a],
                        b.min,
                        b.max
                    )));
                }
                Domain::Box { min, max }
            }
            (None, Some(m)) => Domain::Mesh(Box::new(
                closed_solid(&self.mesh(m, "[domain] mesh")?, "[domain] mesh")
                    .map_err(|e| self.err(e))?,
            )),
            _ => {
                return Err(self.err(
                    "[domain] needs exactly one of `box = { min, max }` or `mesh = \"file\"`",
                ));
            }
        };
        Ok((dom, d.voxel))
    }

    /// The default classification mode of the constraints (`[domain] mode`, else `center`).
    pub fn default_mode(&self) -> Mode {
        self.file.domain.mode.unwrap_or_default()
    }

    /// Box corners from 2 or 3 coordinates (2: a planar problem at z = 0).
    pub fn box_corners(&self, b: &BoxSpec, key: &str) -> Result<(DVec3, DVec3)> {
        let v = |c: &[f64], w: &str| -> Result<DVec3> {
            if c.iter().any(|x| !x.is_finite()) {
                return Err(self.err(format!("{key}.{w} = {c:?} has a non-finite number")));
            }
            match c {
                [x, y] => Ok(DVec3::new(*x, *y, 0.0)),
                [x, y, z] => Ok(DVec3::new(*x, *y, *z)),
                _ => Err(self.err(format!("{key}.{w} = {c:?} needs 2 or 3 numbers"))),
            }
        };
        let (min, max) = (v(&b.min, "min")?, v(&b.max, "max")?);
        if b.min.len() != b.max.len() || max.cmplt(min).any() {
            return Err(self.err(format!(
                "{key}: max {:?} must be at least min {:?} on every axis",
                b.max, b.min
            )));
        }
        Ok((min, max))
    }

    /// A mesh that a 2D problem sections at its plane z = 0 (an envelope, a region, a body),
    /// loaded by [`Problem::mesh`]. In a 2D problem the mesh must reach through the plane:
    /// one that ends at it (a prism extruded from z = 0) or has a face lying in it has no
    /// well-defined section there (cell centres lie on its surface), and is an error.
    pub fn section_mesh(&self, p: &std::path::Path, key: &str) -> Result<TriMesh> {
        let m = self.mesh(p, key)?;
        if self.dim() != 2 {
            return Ok(m);
        }
        let b = m.bounds();
        let tol = 1e-12 * (b.max - b.min).max_element().max(1.0);
        let fix = "this 2D problem is the cross-section z = 0: give a mesh that reaches through that plane (e.g. `feasible mesh extrude --from -1 --to 1`)";
        if b.min.z >= -tol || b.max.z <= tol {
            return Err(self.err(format!(
                "{key}: the mesh spans z = {} .. {}, so it does not reach through the plane z = 0; {fix}",
                crate::report::tidy(b.min.z),
                crate::report::tidy(b.max.z)
            )));
        }
        if let Some(t) =
            (0..m.triangles.len()).find(|&t| m.corners(t).iter().all(|v| v.z.abs() <= tol))
        {
            return Err(self.err(format!(
                "{key}: triangle {} lies in the plane z = 0, where its section is undefined; {fix}",
                t + 1
            )));
        }
        Ok(m)
    }

    /// A volume region (`box` or `mesh`) as a closed mesh.
    pub fn region_mesh(&self, r: &RegionSpec, key: &str) -> Result<TriMesh> {
        if r.face.is_some() || r.point.is_some() {
            return Err(self.err(format!(
                "{key}: `face` and `point` select grid nodes for supports and loads; a volume region needs `box` or `mesh`"
            )));
        }
        match (&r.bounds, &r.mesh) {
            (Some(b), None) => {
                let (mut min, mut max) = self.box_corners(b, &format!("{key}.box"))?;
                if b.min.len() == 2 {
                    // A 2D box is a rectangle in the plane z = 0: as a closed mesh, the prism
                    // over it through the plane (its faces off the plane never meet a 2D cell).
                    let half = (max - min).max_element().max(1.0);
                    (min.z, max.z) = (-half, half);
                }
                Ok(Cuboid::new(min, max)
                    .map_err(|e| self.err(format!("{key}: {e}")))?
                    .mesh())
            }
            (None, Some(m)) => self.section_mesh(m, &format!("{key}.mesh")),
            _ => Err(self.err(format!("{key} needs exactly one of `box` or `mesh`"))),
        }
    }

    /// Cells of the preserved regions on the domain's grid, or `None` without `[[preserve]]`.
    ///
    /// The rule: a cell is preserved when it meets the region. For a `box`, the cell and the box
    /// overlap with positive volume (area in 2D), so a box that only touches a cell's face does
    /// not take it; for a `mesh`, the cell's centre lies inside or the region's surface crosses
    /// the (open) cell. Only domain cells are preserved; a region that meets no domain cell is
    /// an error.
    pub fn preserved(&self, domain: &Occupancy) -> Result<Option<Vec<bool>>> {
        if self.file.preserve.is_empty() {
            return Ok(None);
        }
        let spec = domain.spec;
        let planar = spec.is_planar();
        let h = spec.spacing;
        let half = if planar {
            DVec3::new(0.5 * h, 0.5 * h, 0.0)
        } else {
            DVec3::splat(0.5 * h)
        };
        let axes = if planar { 2 } else { 3 };
        let mut cells = vec![false; spec.len()];
        for (i, p) in self.file.preserve.iter().enumerate() {
            let key = format!(
                "[[preserve]] {}",
                p.name.clone().unwrap_or_else(|| format!("#{}", i + 1))
            );
            let here: Vec<bool> = match (&p.region.bounds, &p.region.mesh) {
                (Some(b), None) if p.region.face.is_none() && p.region.point.is_none() => {
                    let (min, max) = self.box_corners(b, &format!("{key} region.box"))?;
                    (0..spec.len())
                        .into_par_iter()
                        .map(|c| {
                            let x = spec.center_of(c);
                            domain.cells[c]
                                && (0..axes).all(|a| {
                                    (x[a] + half[a]).min(max[a]) > (x[a] - half[a]).max(min[a])
                                })
                        })
                        .collect()
                }
                _ => {
                    let m = self.region_mesh(&p.region, &format!("{key} region"))?;
                    let s = closed_solid(&m, &key).map_err(|e| self.err(e))?;
                    let shrink = 1e-9 * half;
                    (0..spec.len())
                        .into_par_iter()
                        .map(|c| {
                            let x = spec.center_of(c);
                            let cell = Aabb {
                                min: x - half + shrink,
                                max: x + half - shrink,
                            };
                            domain.cells[c] && (s.contains(x) || s.bvh().meets_box(&cell))
                        })
                        .collect()
                }
            };
            if !here.contains(&true) {
                return Err(self.err(format!(
                    "{key}: the region meets no cell of the domain; move it inside [domain] or remove it"
                )));
            }
            for (c, h) in cells.iter_mut().zip(here) {
                *c |= h;
            }
        }
        Ok(Some(cells))
    }

    /// Keys that do not belong to the constraint's kind are errors (they would be ignored):
    /// `poses` without `test = "sampled"`, `envelope` on `keep_in`, and so on.
    fn check_constraint_keys(
        &self,
        c: &crate::problem::spec::ConstraintSpec,
        key: &str,
    ) -> Result<()> {
        let present = [
            ("envelope", c.envelope.is_some()),
            ("motion", c.motion.is_some()),
            ("test", c.test.is_some()),
            ("poses", c.poses.is_some()),
            ("region", c.region.is_some()),
            ("head", c.head.is_some()),
            ("fixtures", c.fixtures.is_some()),
            ("head_rotations_deg", c.head_rotations_deg.is_some()),
            ("body", c.body.is_some()),
            ("radius", c.radius.is_some()),
        ];
        let allowed: &[&str] = match c.kind.as_str() {
            "containment_under_motion" => &["envelope", "motion", "test", "poses"],
            "keep_in" | "keep_out" => &["region"],
            "fixture_accessibility" => &["head", "fixtures", "head_rotations_deg"],
            "minkowski_containment" => &["envelope", "body", "radius"],
            // An unknown kind is reported by the caller.
            _ => return Ok(()),
        };
        if let Some((k, _)) = present.iter().find(|(k, p)| *p && !allowed.contains(k)) {
            return Err(self.err(format!(
                "{key}: `{k}` does not belong to kind `{}` (its keys: name, kind, mode, {}); remove it or change the kind",
                c.kind,
                allowed.join(", ")
            )));
        }
        if c.poses.is_some() && c.test.as_deref() != Some("sampled") {
            return Err(self.err(format!(
                "{key}: `poses` applies only with `test = \"sampled\"` (the exact test checks the whole trajectory); remove `poses` or add `test = \"sampled\"`"
            )));
        }
        if c.poses == Some(0) {
            return Err(self.err(format!(
                "{key}: `poses = 0`; a sampled test needs at least 1 pose"
            )));
        }
        Ok(())
    }

    /// Build every pointwise constraint with its mode.
    pub fn constraints(&self) -> Result<Vec<(Box<dyn PointwiseConstraint>, Mode)>> {
        let default_mode = self.default_mode();
        let mut out: Vec<(Box<dyn PointwiseConstraint>, Mode)> = Vec::new();
        for (i, c) in self.file.constraints.iter().enumerate() {
            let name = c
                .name
                .clone()
                .unwrap_or_else(|| format!("{} #{}", c.kind, i + 1));
            let key = format!("[[constraint]] `{name}`");
            let need = |v: bool, what: &str| -> Result<()> {
                if v {
                    Ok(())
                } else {
                    Err(self.err(format!("{key}: kind `{}` needs `{what}`", c.kind)))
                }
            };
            self.check_constraint_keys(c, &key)?;
            let path = |p: &Option<PathBuf>| p.clone().unwrap_or_default();
            let mode = c.mode.unwrap_or(default_mode);
            let built: Box<dyn PointwiseConstraint> = match c.kind.as_str() {
                "containment_under_motion" => {
                    need(c.envelope.is_some(), "envelope")?;
                    need(c.motion.is_some(), "motion")?;
                    if self.dim() == 2
                        && let Some(why) = c.motion.as_ref().and_then(leaves_plane)
                    {
                        return Err(self.err(format!(
                            "{key} motion: this 2D problem is the cross-section z = 0, and the motion must keep that plane: {why}"
                        )));
                    }
                    let env = self.section_mesh(&path(&c.envelope), &format!("{key} envelope"))?;
                    let motion = build_motion(c.motion.as_ref().ok_or_else(|| self.err("motion"))?)
                        .map_err(|e| self.err(format!("{key} motion: {e}")))?;
                    let test = match c.test.as_deref().unwrap_or("exact") {
                        "exact" => TrajectoryTest::Exact,
                        "sampled" if mode == Mode::Inner => {
                            return Err(self.err(format!(
                                "{key}: `test = \"sampled\"` with `mode = \"inner\"`: a sampled test checks only its poses and cannot certify cells; use `test = \"exact\"` (certified) or `mode = \"center\"`"
                            )));
                        }
                        "sampled" => TrajectoryTest::Sampled(c.poses.unwrap_or(64)),
                        other => {
                            return Err(self.err(format!(
                                "{key}: test = \"{other}\"; use \"exact\" or \"sampled\""
                            )));
                        }
                    };
                    Box::new(
                        ContainmentUnderMotion::new(&name, &env, motion, test)
                            .map_err(|e| self.err(format!("{key}: {e}")))?,
                    )
                }
                "keep_in" | "keep_out" => {
                    let r = c.region.as_ref().ok_or_else(|| {
                        self.err(format!("{key}: kind `{}` needs `region`", c.kind))
                    })?;
                    let m = self.region_mesh(r, &format!("{key} region"))?;
                    let side = if c.kind == "keep_in" {
                        Side::In
                    } else {
                        Side::Out
                    };
                    Box::new(
                        KeepRegion::new(&name, &m, side)
                            .map_err(|e| self.err(format!("{key}: {e}")))?,
                    )
                }
                "fixture_accessibility" => {
                    need(c.head.is_some(), "head")?;
                    need(
                        c.fixtures.as_ref().is_some_and(|f| !f.is_empty()),
                        "fixtures",
                    )?;
                    let head = self.mesh(&path(&c.head), &format!("{key} head"))?;
                    let mut fixtures = Vec::new();
                    for (k, f) in c.fixtures.iter().flatten().enumerate() {
                        fixtures.push(self.mesh(f, &format!("{key} fixtures[{k}]"))?);
                    }
                    let rotations = c.head_rotations_deg.clone().unwrap_or_else(|| vec![0.0]);
                    Box::new(
                        FixtureAccessibility::new(&name, &head, &fixtures, &rotations)
                            .map_err(|e| self.err(format!("{key}: {e}")))?,
                    )
                }
                "minkowski_containment" => {
                    need(c.envelope.is_some(), "envelope")?;
                    let env = self.section_mesh(&path(&c.envelope), &format!("{key} envelope"))?;
                    let body = match (&c.body, c.radius) {
                        (Some(b), None) => {
                            Body::Mesh(self.section_mesh(b, &format!("{key} body"))?)
                        }
                        (None, Some(r)) if r.is_finite() && r > 0.0 => Body::Ball(r),
                        _ => {
                            return Err(self.err(format!(
                                "{key}: give exactly one of `body = \"mesh\"` or `radius = r > 0`"
                            )));
                        }
                    };
                    Box::new(
                        MinkowskiContainment::new(&name, &env, body)
                            .map_err(|e| self.err(format!("{key}: {e}")))?,
                    )
                }
                other => {
                    return Err(self.err(format!(
                        "{key}: unknown kind `{other}`; pointwise kinds are containment_under_motion, keep_in, keep_out, fixture_accessibility, minkowski_containment"
                    )));
                }
            };
            out.push((built, mode));
        }
        Ok(out)
    }
}
