//! The report records of `prune` and `analyze` (and the grid block they share), as plain serde structs.

use serde::Serialize;

use crate::geom::GridSpec;
use crate::prune::Mode;
use crate::prune::check::Check;

/// The voxel grid, identical in every report.
#[derive(Clone, Debug, Serialize)]
pub struct GridReport {
    /// Problem dimension (2 or 3).
    pub dim: usize,
    /// Corner of cell (0, 0, 0).
    pub origin: [f64; 3],
    /// Cell edge length.
    pub spacing: f64,
    /// Cells per axis.
    pub dims: [usize; 3],
    /// Number of cells.
    pub cells: usize,
}

impl GridReport {
    /// The block for `spec` in a `dim`-dimensional problem.
    pub fn new(spec: &GridSpec, dim: usize) -> Self {
        GridReport {
            dim,
            origin: spec.origin.to_array(),
            spacing: spec.spacing,
            dims: spec.dims,
            cells: spec.len(),
        }
    }
}

/// One pointwise constraint in `report.json` of `prune`.
#[derive(Clone, Debug, Serialize)]
pub struct ConstraintReport {
    /// Its name.
    pub name: String,
    /// Its kind, as in problem files.
    pub kind: String,
    /// Its class: always "pointwise" for pruned constraints.
    pub class: String,
    /// How cells were classified.
    pub mode: Mode,
    /// What it requires.
    pub description: String,
    /// Volume of the domain cells it removes.
    pub removed_volume: f64,
    /// Wall time of its classification.
    pub seconds: f64,
    /// Domain cells classified per second.
    pub points_per_second: f64,
    /// Which membership test ran (containment under motion: `exact` or `sampled` for centres;
    /// `swept_slab` or `swept_ball` for certified cells); absent for kinds with one method.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub test: Option<String>,
    /// Poses of a `sampled` test.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub poses: Option<usize>,
    /// Certified (`inner`) containment under motion: the volume proved feasible down to
    /// sub-cells of the boundary cells (at least the kept cells' volume).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certified_volume: Option<f64>,
    /// Certified containment under motion: the boundary volume left undecided at the finest
    /// sub-cell level (the exact maximal element lies between `certified_volume` and
    /// `certified_volume + undecided_volume`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub undecided_volume: Option<f64>,
    /// Certified containment under motion: how deep the boundary cells were refined
    /// (`base_levels` for all, then up to `depth_reached` where most volume was undecided) and
    /// the sub-box tests of the first pass, the adaptive budget and what was spent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refinement: Option<crate::prune::certify::Refinement>,
}

/// The exported surface.
#[derive(Clone, Debug, Serialize)]
pub struct SurfaceReport {
    /// Triangles.
    pub triangles: usize,
    /// Enclosed volume.
    pub volume: f64,
    /// Whether it is the smooth zero level of the margins (`--smooth`).
    pub smooth: bool,
}

/// The section image.
#[derive(Clone, Debug, Serialize)]
pub struct SectionReport {
    /// File name in the output folder.
    pub file: String,
    /// The z-layer painted.
    pub layer: usize,
    /// Its height.
    pub z: f64,
}

/// `report.json` of `feasible prune`.
#[derive(Clone, Debug, Serialize)]
pub struct PruneReport {
    /// The problem file.
    pub problem: String,
    /// The grid.
    pub grid: GridReport,
    /// Volume of the domain cells.
    pub domain_volume: f64,
    /// Volume of the maximal element.
    pub maximal_volume: f64,
    /// Volume of the preserved cells.
    pub preserved_volume: f64,
    /// Per constraint.
    pub constraints: Vec<ConstraintReport>,
    /// Forward re-checks of the result, one per constraint that has an independent test.
    pub checks: Vec<Check>,
    /// Whether every check passed.
    pub checks_ok: bool,
    /// The exported surface.
    pub surface: SurfaceReport,
    /// The section image.
    pub section_png: SectionReport,
    /// Wall time of the command.
    pub seconds: f64,
}

/// The force one support takes.
#[derive(Clone, Debug, Serialize)]
pub struct ReactionReport {
    /// The support's name.
    pub support: String,
    /// Total reaction force (`dim` components).
    pub force: Vec<f64>,
}

/// One load case of an analysis.
#[derive(Clone, Debug, Serialize)]
pub struct CaseReport {
    /// Case name.
    pub name: String,
    /// fᵀu.
    pub compliance: f64,
    /// Largest nodal displacement magnitude over the nodes of solid elements.
    pub max_displacement: f64,
    /// CG iterations (0 for a direct solve).
    pub iterations: usize,
    /// Final relative residual.
    pub relative_residual: f64,
    /// Total applied force (`dim` components).
    pub applied_force: Vec<f64>,
    /// Total reaction force (`dim` components).
    pub reaction_force: Vec<f64>,
    /// |applied + reaction|.
    pub force_imbalance: f64,
    /// Per support.
    pub reactions: Vec<ReactionReport>,
    /// Largest element von Mises stress.
    pub max_von_mises: f64,
}

/// `analysis.json` of `feasible analyze`.
#[derive(Clone, Debug, Serialize)]
pub struct AnalysisReport {
    /// The problem file.
    pub problem: String,
    /// The design file, if one was given.
    pub design: Option<String>,
    /// The grid.
    pub grid: GridReport,
    /// Elements (= grid cells).
    pub elements: usize,
    /// Elements of the design that are solid.
    pub solid_elements: usize,
    /// Degrees of freedom.
    pub dofs: usize,
    /// Fixed degrees of freedom.
    pub fixed_dofs: usize,
    /// `multigrid` or `direct`.
    pub method: String,
    /// Multigrid levels (1 for direct).
    pub levels: usize,
    /// CG iterations over all cases.
    pub iterations: usize,
    /// Wall time of the solve.
    pub seconds: f64,
    /// Wall time of the solver set-up (hierarchy or factorisation).
    pub setup_seconds: f64,
    /// Sum of the cases' compliances.
    pub compliance: f64,
    /// Largest displacement over all cases (nodes of solid elements).
    pub max_displacement: f64,
    /// Per load case.
    pub cases: Vec<CaseReport>,
    /// Warnings (model and solve).
    pub warnings: Vec<String>,
    /// Error-level warnings: results that do not describe the part (a material island that
    /// carries load, its share named); the command exits with status 1 after writing them.
    pub errors: Vec<String>,
}

/// The `--stats` line of `feasible mesh classify`.
#[derive(Clone, Debug, Serialize)]
pub struct ClassifyStats {
    /// Points classified.
    pub points: usize,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Point-membership method used.
    pub method: String,
    /// Seconds to load the mesh and build the index.
    pub build_seconds: f64,
    /// Seconds to classify.
    pub classify_seconds: f64,
    /// Points per second of the classification.
    pub points_per_second: f64,
}
