//! Geometry kernel: meshes and their files, BVH, point membership, primitives and CSG, voxel grids, FFT convolution, isosurfaces.
//!
//! It knows nothing of constraints or physics.

pub mod bvh;
pub mod distance;
pub mod fft;
pub mod grid;
pub mod io;
pub mod isosurface;
pub mod mesh;
pub mod morphology;
pub(crate) mod morton;
pub mod motion;
pub mod planar_sweep;
pub mod pmc;
pub mod polygon;
pub mod solid;
pub mod sweep_margin;
pub mod trajectory;
pub mod validate;

pub use grid::{GridSpec, Occupancy, ScalarField};
pub use io::{load_mesh, save_mesh};
pub use mesh::{Aabb, TriMesh};
pub use pmc::{MeshSolid, PmcMethod};
pub use solid::{Csg, Cuboid, Cylinder, HalfSpace, Solid, Sphere, Transformed};
pub use validate::MeshReport;
