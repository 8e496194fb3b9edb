//! The pruning part of a problem file (TOML): domain, pointwise constraints, preserved regions.
//!
//! Paths are relative to the problem file. Sections read by other commands (`material`,
//! `support`, `load`, `solver`, `explore`) are accepted and left to them.

use std::path::{Path, PathBuf};

use glam::{DAffine3, DQuat, DVec3};
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::geom::motion::Motion;
use crate::geom::{Cuboid, TriMesh, load_mesh};
use crate::prune::constraints::{ContainmentUnderMotion, KeepIn, KeepOut, TrajectoryTest, closed_solid};
use crate::prune::{Domain, Mode, PointwiseConstraint};

/// The whole problem file as pruning reads it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// The design domain and its grid.
    pub domain: DomainSpec,
    /// Pointwise constraints.
    #[serde(default, rename = "constraint")]
    pub constraints: Vec<ConstraintSpec>,
    /// Regions that must stay material.
    #[serde(default, rename = "preserve")]
    pub preserve: Vec<RegionEntry>,
    /// Read by `feasible analyze` / `explore`.
    #[serde(default)]
    pub material: Option<toml::Value>,
    /// Read by `feasible analyze` / `explore`.
    #[serde(default)]
    pub solver: Option<toml::Value>,
    /// Read by `feasible analyze` / `explore`.
    #[serde(default)]
    pub support: Option<toml::Value>,
    /// Read by `feasible analyze` / `explore`.
    #[serde(default)]
    pub load: Option<toml::Value>,
    /// Read by `feasible explore`.
    #[serde(default)]
    pub explore: Option<toml::Value>,
}

/// `[domain]`: a box or a mesh, and the voxel size.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSpec {
    /// `box = { min = [..], max = [..] }` (two coordinates for a 2D problem).
    #[serde(rename = "box")]
    pub bounds: Option<BoxSpec>,
    /// `mesh = "stock.obj"`: a closed mesh.
    pub mesh: Option<PathBuf>,
    /// Voxel edge length.
    pub voxel: f64,
    /// Default classification mode of the constraints: "center" or "inner".
    #[serde(default)]
    pub mode: Option<Mode>,
}

/// An axis-aligned box in a problem file.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Minimum corner (2 or 3 numbers).
    pub min: Vec<f64>,
    /// Maximum corner (2 or 3 numbers).
    pub max: Vec<f64>,
}

/// A region: a box or a closed mesh.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    /// A box.
    #[serde(rename = "box")]
    pub bounds: Option<BoxSpec>,
    /// A closed mesh file.
    pub mesh: Option<PathBuf>,
}

/// `[[preserve]]`: a named region.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionEntry {
    /// Name for messages.
    #[serde(default)]
    pub name: Option<String>,
    /// The region.
    pub region: RegionSpec,
}

/// `motion = { kind = …, … }`.
#[derive(Debug, Deserialize, Clone)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MotionSpec {
    /// Rotation about `axis` through `pivot` from `from_deg` to `to_deg` (right-hand rule).
    Rotation {
        /// Axis direction.
        axis: [f64; 3],
        /// Point on the axis.
        pivot: [f64; 3],
        /// Start angle in degrees.
        #[serde(default)]
        from_deg: f64,
        /// End angle in degrees.
        to_deg: f64,
    },
    /// Straight (`by`) or polyline (`path`, displacements) translation.
    Translation {
        /// Straight translation vector.
        by: Option<[f64; 3]>,
        /// Polyline of displacements (the first usually [0, 0, 0]).
        path: Option<Vec<[f64; 3]>>,
    },
    /// Rotation plus `advance` along the axis.
    Screw {
        /// Axis direction.
        axis: [f64; 3],
        /// Point on the axis.
        pivot: [f64; 3],
        /// Start angle in degrees.
        #[serde(default)]
        from_deg: f64,
        /// End angle in degrees.
        to_deg: f64,
        /// Translation along the axis over the motion.
        advance: f64,
    },
    /// Poses: each `{ rotation_deg = [rx, ry, rz] (XYZ Euler), translation = [..] }`.
    Keyframes {
        /// The poses.
        poses: Vec<PoseSpec>,
    },
    /// The parts one after the other.
    Sequence {
        /// The parts.
        parts: Vec<MotionSpec>,
    },
}

/// A keyframe pose.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// XYZ Euler angles in degrees.
    #[serde(default)]
    pub rotation_deg: [f64; 3],
    /// Translation.
    #[serde(default)]
    pub translation: [f64; 3],
}

/// `[[constraint]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Name for reports.
    pub name: Option<String>,
    /// `containment_under_motion`, `keep_in`, `keep_out`, `fixture_accessibility`, `minkowski_containment`.
    pub kind: String,
    /// Envelope mesh (containment, Minkowski containment).
    pub envelope: Option<PathBuf>,
    /// The motion (containment).
    pub motion: Option<MotionSpec>,
    /// "exact" (default) or "sampled".
    pub test: Option<String>,
    /// Poses for `test = "sampled"`.
    pub poses: Option<usize>,
    /// Region (keep-in, keep-out).
    pub region: Option<RegionSpec>,
    /// "center" or "inner" (default: the domain's mode, else center).
    pub mode: Option<Mode>,
    /// Cutting head mesh (fixture accessibility).
    pub head: Option<PathBuf>,
    /// Fixture meshes (fixture accessibility).
    pub fixtures: Option<Vec<PathBuf>>,
    /// Head rotations about z to try, degrees (fixture accessibility; default [0]).
    pub head_rotations_deg: Option<Vec<f64>>,
    /// Body B of Ω ⊕ B ⊆ E: a mesh (Minkowski containment).
    pub body: Option<PathBuf>,
    /// Body B as a ball of this radius about the origin (Minkowski containment).
    pub radius: Option<f64>,
}

/// A problem read from disk: paths resolved, meshes loaded.
pub struct Problem {
    /// The file it came from.
    pub path: PathBuf,
    /// The parsed file.
    pub file: ProblemFile,
}

impl Problem {
    /// Read and parse a problem file; unknown keys and bad values are errors naming the key.
    pub fn read(path: &Path) -> Result<Problem> {
        if path.is_dir() {
            return Err(Error::format(path, "is a directory, not a problem file"));
        }
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file: ProblemFile = toml::from_str(&text).map_err(|e| Error::format(path, format!("{e}")))?;
        Ok(Problem { path: path.to_path_buf(), file })
    }

    fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }

    fn mesh(&self, p: &Path, key: &str) -> Result<TriMesh> {
        load_mesh(self.resolve(p)).map_err(|e| Error::format(&self.path, format!("{key}: {e}")))
    }

    fn err(&self, m: impl std::fmt::Display) -> Error {
        Error::format(&self.path, m.to_string())
    }

    /// The domain Ω0 and its voxel size.
    pub fn domain(&self) -> Result<(Domain, f64)> {
        let d = &self.file.domain;
        if !(d.voxel.is_finite() && d.voxel > 0.0) {
            return Err(self.err(format!("[domain] voxel = {} must be a positive number", d.voxel)));
        }
        let dom = match (&d.bounds, &d.mesh) {
            (Some(b), None) => {
                let (min, max) = self.box_corners(b, "[domain] box")?;
                Domain::Box { min, max }
            }
            (None, Some(m)) => {
                Domain::Mesh(closed_solid(&self.mesh(m, "[domain] mesh")?, "[domain] mesh").map_err(|e| self.err(e))?)
            }
            _ => return Err(self.err("[domain] needs exactly one of `box = { min, max }` or `mesh = \"file\"`")),
        };
        Ok((dom, d.voxel))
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
            return Err(self.err(format!("{key}: max {:?} must be at least min {:?} on every axis", b.max, b.min)));
        }
        Ok((min, max))
    }

    /// A region as a closed mesh.
    pub fn region_mesh(&self, r: &RegionSpec, key: &str) -> Result<TriMesh> {
        match (&r.bounds, &r.mesh) {
            (Some(b), None) => {
                let (min, max) = self.box_corners(b, &format!("{key}.box"))?;
                Ok(box_mesh(&Cuboid::new(min, max).map_err(|e| self.err(format!("{key}: {e}")))?))
            }
            (None, Some(m)) => self.mesh(m, &format!("{key}.mesh")),
            _ => Err(self.err(format!("{key} needs exactly one of `box` or `mesh`"))),
        }
    }

    /// Cells of the preserved regions on `spec` (a cell is preserved if its centre is inside or the
    /// region's surface passes through it).
    pub fn preserved(&self, spec: &crate::geom::GridSpec) -> Result<Option<Vec<bool>>> {
        if self.file.preserve.is_empty() {
            return Ok(None);
        }
        let mut cells = vec![false; spec.len()];
        for (i, p) in self.file.preserve.iter().enumerate() {
            let key = format!("[[preserve]] {}", p.name.clone().unwrap_or_else(|| format!("#{}", i + 1)));
            let m = self.region_mesh(&p.region, &key)?;
            let s = closed_solid(&m, &key).map_err(|e| self.err(e))?;
            let r = spec.half_diagonal();
            use rayon::prelude::*;
            let here: Vec<bool> = (0..spec.len())
                .into_par_iter()
                .map(|c| {
                    let x = spec.center_of(c);
                    crate::geom::Solid::contains(&s, x) || s.bvh().distance(x) <= r
                })
                .collect();
            for (c, h) in cells.iter_mut().zip(here) {
                *c |= h;
            }
        }
        Ok(Some(cells))
    }

    /// Build every constraint with its mode.
    pub fn constraints(&self) -> Result<Vec<(Box<dyn PointwiseConstraint>, Mode)>> {
        let default_mode = self.file.domain.mode.unwrap_or_default();
        let mut out: Vec<(Box<dyn PointwiseConstraint>, Mode)> = Vec::new();
        for (i, c) in self.file.constraints.iter().enumerate() {
            let name = c.name.clone().unwrap_or_else(|| format!("{} #{}", c.kind, i + 1));
            let key = format!("[[constraint]] `{name}`");
            let need = |v: bool, what: &str| -> Result<()> {
                if v { Ok(()) } else { Err(self.err(format!("{key}: kind `{}` needs `{what}`", c.kind))) }
            };
            let mode = c.mode.unwrap_or(default_mode);
            let built: Box<dyn PointwiseConstraint> = match c.kind.as_str() {
                "containment_under_motion" => {
                    need(c.envelope.is_some(), "envelope")?;
                    need(c.motion.is_some(), "motion")?;
                    let env = self.mesh(c.envelope.as_ref().unwrap_or(&PathBuf::new()), &format!("{key} envelope"))?;
                    let motion = build_motion(c.motion.as_ref().ok_or_else(|| self.err("motion"))?)
                        .map_err(|e| self.err(format!("{key} motion: {e}")))?;
                    let test = match c.test.as_deref().unwrap_or("exact") {
                        "exact" => TrajectoryTest::Exact,
                        "sampled" => TrajectoryTest::Sampled(c.poses.unwrap_or(64)),
                        other => return Err(self.err(format!("{key}: test = \"{other}\"; use \"exact\" or \"sampled\""))),
                    };
                    Box::new(ContainmentUnderMotion::new(&name, &env, motion, test).map_err(|e| self.err(format!("{key}: {e}")))?)
                }
                "keep_in" | "keep_out" => {
                    let r = c.region.as_ref().ok_or_else(|| self.err(format!("{key}: kind `{}` needs `region`", c.kind)))?;
                    let m = self.region_mesh(r, &format!("{key} region"))?;
                    if c.kind == "keep_in" {
                        Box::new(KeepIn::new(&name, &m).map_err(|e| self.err(format!("{key}: {e}")))?)
                    } else {
                        Box::new(KeepOut::new(&name, &m).map_err(|e| self.err(format!("{key}: {e}")))?)
                    }
                }
                "fixture_accessibility" => {
                    need(c.head.is_some(), "head")?;
                    need(c.fixtures.as_ref().is_some_and(|f| !f.is_empty()), "fixtures")?;
                    let head = self.mesh(c.head.as_ref().unwrap_or(&PathBuf::new()), &format!("{key} head"))?;
                    let mut fixtures = Vec::new();
                    for (k, f) in c.fixtures.iter().flatten().enumerate() {
                        fixtures.push(self.mesh(f, &format!("{key} fixtures[{k}]"))?);
                    }
                    let rotations = c.head_rotations_deg.clone().unwrap_or_else(|| vec![0.0]);
                    Box::new(
                        crate::prune::access::FixtureAccessibility::new(&name, &head, &fixtures, &rotations)
                            .map_err(|e| self.err(format!("{key}: {e}")))?,
                    )
                }
                "minkowski_containment" => {
                    need(c.envelope.is_some(), "envelope")?;
                    let env = self.mesh(c.envelope.as_ref().unwrap_or(&PathBuf::new()), &format!("{key} envelope"))?;
                    let body = match (&c.body, c.radius) {
                        (Some(b), None) => crate::prune::access::Body::Mesh(self.mesh(b, &format!("{key} body"))?),
                        (None, Some(r)) if r.is_finite() && r > 0.0 => crate::prune::access::Body::Ball(r),
                        _ => return Err(self.err(format!("{key}: give exactly one of `body = \"mesh\"` or `radius = r > 0`"))),
                    };
                    Box::new(
                        crate::prune::access::MinkowskiContainment::new(&name, &env, body)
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

/// A motion value from its problem-file form.
pub fn build_motion(m: &MotionSpec) -> Result<Motion> {
    let v = |a: &[f64; 3]| DVec3::from_array(*a);
    match m {
        MotionSpec::Rotation { axis, pivot, from_deg, to_deg } => Motion::rotation_deg(v(axis), v(pivot), *from_deg, *to_deg),
        MotionSpec::Screw { axis, pivot, from_deg, to_deg, advance } => {
            Motion::screw_deg(v(axis), v(pivot), *from_deg, *to_deg, *advance)
        }
        MotionSpec::Translation { by, path } => match (by, path) {
            (Some(b), None) => Motion::translation(vec![DVec3::ZERO, v(b)]),
            (None, Some(p)) => Motion::translation(p.iter().map(v).collect()),
            _ => Err(Error::Invalid("a translation needs exactly one of `by` or `path`".into())),
        },
        MotionSpec::Keyframes { poses } => Motion::keyframes(
            poses
                .iter()
                .map(|p| {
                    let r = p.rotation_deg.map(f64::to_radians);
                    DAffine3::from_rotation_translation(
                        DQuat::from_euler(glam::EulerRot::XYZ, r[0], r[1], r[2]),
                        v(&p.translation),
                    )
                })
                .collect(),
        ),
        MotionSpec::Sequence { parts } => {
            if parts.is_empty() {
                return Err(Error::Invalid("a sequence needs at least one part".into()));
            }
            Ok(Motion::Sequence(parts.iter().map(build_motion).collect::<Result<_>>()?))
        }
    }
}

/// A closed, outward-oriented mesh of an axis-aligned box (flat boxes are thickened by 1e-9).
pub fn box_mesh(b: &Cuboid) -> TriMesh {
    let (lo, mut hi) = (b.min, b.max);
    for a in 0..3 {
        if hi[a] == lo[a] {
            hi[a] = lo[a] + 1e-9 * (1.0 + lo[a].abs());
        }
    }
    let v: Vec<DVec3> = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    let t = vec![
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ];
    TriMesh { vertices: v, triangles: t }
}

