//! Linear elasticity on voxel grids (2D Q4 / 3D H8): matrix-free operator, geometric multigrid, PCG, direct reference.
//!
//! Build a [`Model`] once per problem (grid, material, supports, loads); then call [`solve`] for
//! each design with per-element stiffness scales, optionally warm-started from the previous
//! [`Solution`]:
//!
//! ```
//! use feasible::fea::{Load, LoadKind, Material, Model, Region, Support, SolverOptions, solve};
//! use feasible::geom::GridSpec;
//! use glam::DVec3;
//!
//! // A 2D cantilever, 16 × 4 voxels, clamped on the left, pulled down at the right.
//! let grid = GridSpec::new(DVec3::ZERO, 1.0, [16, 4, 1]).unwrap();
//! let support = Support { name: "wall".into(), region: Region::Face(feasible::fea::Face::parse("x-").unwrap()), fix: [true; 3] };
//! let load = Load {
//!     name: "tip".into(), case: "default".into(),
//!     region: Region::Face(feasible::fea::Face::parse("x+").unwrap()),
//!     kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
//! };
//! let model = Model::new(grid, Material::default(), &[support], &[load], SolverOptions::default()).unwrap();
//! let scale = model.element_scales(None).unwrap();
//! let sol = solve(&model, &scale, None).unwrap();
//! assert!(sol.compliance() > 0.0);
//! ```

pub mod active;
pub mod adjoint;
pub mod bc;
pub mod cells;
pub mod deflation;
pub mod direct;
pub mod element;
pub mod field;
pub mod islands;
pub mod lattice;
pub mod mechanisms;
pub mod model;
pub mod multigrid;
pub mod operator;
pub mod post;
pub mod solve;
pub mod vtk;

pub use adjoint::solve_rhs;
pub use bc::{Face, Load, LoadKind, Region, Support};
pub use cells::CellList;
pub use element::{Element, Material, Plane};
pub use field::{ActiveNodes, NodalField};
pub use lattice::Lattice;
pub use model::{Layout, Method, Model, SolverOptions};
pub use multigrid::MultigridOptions;
pub use post::{ElementFields, element_fields, element_stress, element_stresses, reactions};
pub use solve::{CaseSolution, Design, Solution, Solver, solve, solve_cells, solve_with};
