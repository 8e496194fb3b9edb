//! Geometry kernel: meshes and their files, BVH, point membership, primitives and CSG, voxel grids, FFT convolution, isosurfaces.
//!
//! It knows nothing of constraints or physics.

pub mod fft;
pub mod grid;
pub mod isosurface;
pub mod mesh;
pub mod solid;

pub use grid::{GridSpec, Occupancy, ScalarField};
pub use mesh::{Aabb, TriMesh};
pub use solid::Solid;
