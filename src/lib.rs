//! `feasible`: explore the feasible design space of a part under heterogeneous constraints.
//!
//! Phase 1 (**prune**) intersects the maximal elements of all pointwise constraints;
//! phase 2 (**explore**) traces the Pareto front of compliance against volume inside it;
//! [`workflow`] classifies every requirement, plans the phases and checks any design.
//! Both stand on the geometry kernel [`geom`]: meshes and their files, robust point membership,
//! voxel grids.
//!
//! ```
//! use feasible::geom::{self, GridSpec, MeshSolid, PmcMethod, Solid};
//! use glam::DVec3;
//!
//! // The latch envelope shipped in data/: closed, so membership is exact ray parity.
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.obj");
//! let mesh = geom::load_mesh(path)?;
//! let solid = MeshSolid::new(&mesh, PmcMethod::Auto)?;
//! assert_eq!(solid.method(), PmcMethod::Parity);
//! assert!(solid.contains(DVec3::new(5.0, 30.0, 2.5)));
//! assert!(!solid.contains(DVec3::new(30.0, 30.0, 2.5)));
//!
//! // Voxelize it at 0.5 and compare the occupied volume with the mesh volume (5300).
//! let b = solid.bounds();
//! let grid = GridSpec::covering(b.min, b.max, 0.5)?;
//! let occupancy = geom::grid::voxelize(&solid, grid);
//! assert!((occupancy.volume() - 5300.0).abs() < 1e-9);
//! # Ok::<(), feasible::Error>(())
//! ```
#![warn(missing_docs)]

pub mod cancel;
pub mod cli;
pub mod dist;
pub mod error;
pub mod explore;
pub mod fea;
pub mod geom;
pub mod memory;
pub mod problem;
pub mod prune;
pub mod report;
pub mod workflow;

pub use error::{Error, Result};
