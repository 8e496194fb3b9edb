//! The problem-file schema (TOML) as typed serde values: one set of sections that every command reads.
//!
//! Unknown keys are errors (`deny_unknown_fields`); the TOML parser's message names the key and
//! its line. Values are checked where they are turned into library values (`problem::prune`,
//! `problem::analysis`), with messages that name the key. Every key is documented in
//! `docs/problem-file.md`.

use std::path::PathBuf;

use serde::Deserialize;

use crate::fea::{Method, Plane};
use crate::prune::Mode;

/// The whole problem file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// A short name for reports and output folders (default: the file's stem).
    #[serde(default)]
    pub name: Option<String>,
    /// The design domain Ω0 and its voxel grid.
    pub domain: DomainSpec,
    /// Pointwise constraints, `[[constraint]]` (pruned by `feasible prune`).
    #[serde(default, rename = "constraint")]
    pub constraints: Vec<ConstraintSpec>,
    /// Regions that must stay material, `[[preserve]]`.
    #[serde(default, rename = "preserve")]
    pub preserve: Vec<PreserveSpec>,
    /// The material: a preset name (`material = "SS304"`) or a table (`[material]`).
    #[serde(default)]
    pub material: Option<MaterialSpec>,
    /// Linear solver settings (all optional).
    #[serde(default)]
    pub solver: SolverSpec,
    /// Supports, `[[support]]`.
    #[serde(default, rename = "support")]
    pub supports: Vec<SupportSpec>,
    /// Loads, `[[load]]`.
    #[serde(default, rename = "load")]
    pub loads: Vec<LoadSpec>,
    /// Exploration settings (`[explore]`, with `[[explore.term]]` and `[[explore.filter]]`),
    /// read by `feasible explore`; every key has a default.
    #[serde(default)]
    pub explore: crate::explore::Settings,
}

/// `[domain]`: a box or a closed mesh, the voxel size, the default classification mode.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSpec {
    /// `box = { min = [..], max = [..] }`: two coordinates per corner make a 2D problem.
    #[serde(rename = "box")]
    pub bounds: Option<BoxSpec>,
    /// `mesh = "stock.obj"`: a closed mesh (a 3D problem).
    pub mesh: Option<PathBuf>,
    /// Voxel edge length.
    pub voxel: f64,
    /// Default classification mode of the constraints: `center` or `inner`.
    #[serde(default)]
    pub mode: Option<Mode>,
    /// Drop slivers thinner than two cells from the maximal element (morphological opening).
    #[serde(default)]
    pub regularize: bool,
}

/// An axis-aligned box: `{ min = [..], max = [..] }` with 2 or 3 coordinates each.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Minimum corner.
    pub min: Vec<f64>,
    /// Maximum corner.
    pub max: Vec<f64>,
}

/// A region: exactly one of `box`, `face`, `point`, `mesh`. Pointwise constraints and preserved
/// regions take `box` or `mesh` (a volume); supports and loads take any (a set of grid nodes).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    /// An axis-aligned box (same number of coordinates as the domain).
    #[serde(rename = "box")]
    pub bounds: Option<BoxSpec>,
    /// A face of the domain box: `x-`, `x+`, `y-`, `y+`, `z-`, `z+` (or `xmin`, `xmax`, …).
    pub face: Option<String>,
    /// The grid node nearest to a point.
    pub point: Option<Vec<f64>>,
    /// A closed mesh file (path relative to the problem file).
    pub mesh: Option<PathBuf>,
}

/// `[[preserve]]`: a named region that must stay material.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreserveSpec {
    /// Name for messages and reports.
    #[serde(default)]
    pub name: Option<String>,
    /// The region (`box` or `mesh`).
    pub region: RegionSpec,
}

/// `motion = { kind = …, … }`.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MotionSpec {
    /// Rotation about `axis` through `pivot` from `from_deg` to `to_deg` (right-hand rule).
    Rotation {
        /// Axis direction.
        axis: [f64; 3],
        /// A point on the axis.
        pivot: [f64; 3],
        /// Start angle, degrees (default 0).
        #[serde(default)]
        from_deg: f64,
        /// End angle, degrees.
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
        /// A point on the axis.
        pivot: [f64; 3],
        /// Start angle, degrees (default 0).
        #[serde(default)]
        from_deg: f64,
        /// End angle, degrees.
        to_deg: f64,
        /// Translation along the axis over the whole motion.
        advance: f64,
    },
    /// Poses `{ rotation_deg = [rx, ry, rz] (XYZ Euler), translation = [..] }`, slerped between.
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
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// XYZ Euler angles, degrees.
    #[serde(default)]
    pub rotation_deg: [f64; 3],
    /// Translation.
    #[serde(default)]
    pub translation: [f64; 3],
}

/// `[[constraint]]`: one pointwise constraint; `kind` says which keys apply.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Name for reports (default "KIND #N").
    pub name: Option<String>,
    /// `containment_under_motion`, `keep_in`, `keep_out`, `fixture_accessibility`,
    /// `minkowski_containment`.
    pub kind: String,
    /// Envelope mesh (containment, Minkowski containment).
    pub envelope: Option<PathBuf>,
    /// The motion (containment).
    pub motion: Option<MotionSpec>,
    /// `exact` (default) or `sampled` (containment).
    pub test: Option<String>,
    /// Poses for `test = "sampled"` (default 64).
    pub poses: Option<usize>,
    /// Region (keep-in, keep-out): `box` or `mesh`.
    pub region: Option<RegionSpec>,
    /// `center` or `inner` (default: the domain's mode, else `center`).
    pub mode: Option<Mode>,
    /// Cutting head mesh (fixture accessibility).
    pub head: Option<PathBuf>,
    /// Fixture meshes (fixture accessibility).
    pub fixtures: Option<Vec<PathBuf>>,
    /// Head rotations about z to try, degrees (fixture accessibility; default [0]).
    pub head_rotations_deg: Option<Vec<f64>>,
    /// Body B of Ω ⊕ B ⊆ E as a mesh (Minkowski containment).
    pub body: Option<PathBuf>,
    /// Body B as a ball of this radius about the origin (Minkowski containment).
    pub radius: Option<f64>,
}

/// `material = "NAME"` (a preset) or a `[material]` table (a preset plus overrides, or all keys).
#[derive(Clone, Debug)]
pub enum MaterialSpec {
    /// A preset by name.
    Preset(String),
    /// A table.
    Table(MaterialTable),
}

impl<'de> Deserialize<'de> for MaterialSpec {
    // By hand rather than `untagged`, so that an unknown key in the table is reported by name.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = MaterialSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a preset name (e.g. \"SS304\") or a [material] table")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<MaterialSpec, E> {
                Ok(MaterialSpec::Preset(v.to_string()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                m: A,
            ) -> Result<MaterialSpec, A::Error> {
                MaterialTable::deserialize(serde::de::value::MapAccessDeserializer::new(m))
                    .map(MaterialSpec::Table)
            }
        }
        d.deserialize_any(V)
    }
}

/// `[material]`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialTable {
    /// A preset to start from (`"SS304"`, `"Al6061"`, `"Ti6Al4V"`, `"PLA"`, `"unit"`); the
    /// other keys override it.
    pub preset: Option<String>,
    /// Young's modulus (required without a preset).
    pub youngs_modulus: Option<f64>,
    /// Poisson's ratio (required without a preset).
    pub poisson_ratio: Option<f64>,
    /// Mass density (gravity loads, mass limits); default 0 without a preset.
    pub density: Option<f64>,
    /// Ersatz stiffness of void relative to solid, default 1e-6.
    pub void_stiffness: Option<f64>,
    /// 2D: `stress` (default) or `strain`.
    pub plane: Option<Plane>,
    /// 2D: thickness, default 1.
    pub thickness: Option<f64>,
}

/// `[solver]`: every key optional.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// `auto` (default), `multigrid` or `direct`.
    pub method: Option<Method>,
    /// Relative residual tolerance, default 1e-8.
    pub tolerance: Option<f64>,
    /// CG iteration limit, default 2000.
    pub max_iterations: Option<usize>,
    /// `chebyshev` (default) or `jacobi`.
    pub smoother: Option<crate::fea::multigrid::Smoother>,
    /// Jacobi sweeps, or the Chebyshev degree, before and after each coarse correction, default 2.
    pub smoothing_sweeps: Option<usize>,
    /// Jacobi damping, default 0.6.
    pub jacobi_omega: Option<f64>,
    /// Coarsest multigrid level size (dofs), default 3000.
    pub max_coarse_dofs: Option<usize>,
    /// `single` (default) or `double`: storage of the sparse layout's coarse element matrices.
    pub coarse_precision: Option<crate::fea::multigrid::Precision>,
    /// Deflate the rigid motions of the design's pieces that no support holds, default false.
    pub deflate_pieces: Option<bool>,
    /// `v` (default), `w` or `k`: the multigrid cycle shape.
    pub cycle: Option<crate::fea::multigrid::Cycle>,
    /// `geometric` (default) or `material`: the sparse layout's coarse space.
    pub coarse_space: Option<crate::fea::multigrid::CoarseSpace>,
    /// `auto` solves directly up to this many dofs, default 5000.
    pub direct_max_dofs: Option<usize>,
    /// `auto` (default: sparse for a mesh domain, dense for a box), `dense` or `sparse`.
    pub layout: Option<crate::fea::model::Layout>,
}

/// `[[support]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportSpec {
    /// Name for messages and reports (default "support N").
    pub name: Option<String>,
    /// Where: grid nodes of a region.
    pub region: RegionSpec,
    /// Fixed axes, a subset of `["x", "y", "z"]`; default all.
    pub fix: Option<Vec<String>>,
}

/// `[[load]]`: exactly one of `force`, `pressure`, `gravity`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// Name for messages and reports (default "load N").
    pub name: Option<String>,
    /// Load case (default "default"); cases are solved one after the other.
    pub case: Option<String>,
    /// Where (not for gravity).
    pub region: Option<RegionSpec>,
    /// Total force, shared equally by the selected nodes.
    pub force: Option<Vec<f64>>,
    /// Pressure on a face region (force per area, positive pushes into the body).
    pub pressure: Option<f64>,
    /// Body acceleration (times the material density).
    pub gravity: Option<Vec<f64>>,
}
