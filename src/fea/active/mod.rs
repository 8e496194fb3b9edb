//! The sparse active grid: the stiffness system on the model's active elements only, stored as Z-ordered bricks, with its own multigrid hierarchy.
//!
//! A part that fills a quarter of its box pays a quarter of the box: elements outside the
//! model ([`crate::fea::Model::active`]) and nodes that touch none of its elements are not in
//! the system at all, on any level. The layers:
//!
//! - [`bricks`]: a cell set as 64-cell bricks in Z-order with popcount ranks (the index);
//! - [`level`]: one level's elements, nodes, connectivity and incidence;
//! - [`kernel`]: the matrix-free node-gather operator and diagonal;
//! - [`transfer`]: prolongation and restriction between levels;
//! - [`galerkin`]: element-wise Galerkin coarse operators;
//! - [`hierarchy`]: the V-cycle (Chebyshev–Jacobi or Jacobi, Cholesky at the bottom);
//! - [`material`]: the material-aware coarse space (duplicated coarse elements per material
//!   component; `[solver] coarse_space = "material"`);
//! - [`system`]: a model's compact system, the box↔compact maps, and PCG;
//! - [`distributed`]: the same system split over the ranks of a communicator (levels
//!   decomposed along the Z-order with a ghost layer, the small coarse ones agglomerated on
//!   rank 0).
//!
//! The dense path ([`crate::fea::multigrid`]) solves the same system on the whole box, holding
//! the nodes outside by identity rows; it is the sparse path's reference in the tests
//! (`tests/sparse_grid.rs`). [`crate::fea::Layout`] picks one (`auto`: sparse when the model
//! has an active set). Sources: Setaluri et al., *SPGrid* (SIGGRAPH 2014) for the brick index;
//! Liu et al., *Narrow-band topology optimization on a sparsely populated grid* (SIGGRAPH Asia
//! 2018) for the solver on the active set.

pub mod bricks;
pub mod distributed;
pub mod galerkin;
pub mod hierarchy;
pub mod kernel;
pub mod level;
pub mod material;
pub mod system;
pub mod transfer;

pub use bricks::BrickSet;
pub use distributed::DistributedSystem;
pub use hierarchy::ActiveHierarchy;
pub use level::ActiveLevel;
pub use system::{ActiveSolve, ActiveSystem};
