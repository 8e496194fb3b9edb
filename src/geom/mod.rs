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
pub mod planar_motion;
pub mod planar_sweep;
pub mod pmc;
pub mod polar_unsweep;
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

/// Phase timer of the point-membership build (weld, report, BVH, cube cache): with the
/// environment variable `FEASIBLE_PHASES` set, every lap prints its scope, its name and the
/// milliseconds since the previous lap on stderr, for profiling; otherwise it prints nothing.
pub(crate) struct Lap {
    at: std::time::Instant,
    scope: &'static str,
}

impl Lap {
    /// Start timing the phases of `scope`.
    pub(crate) fn new(scope: &'static str) -> Self {
        Lap {
            at: std::time::Instant::now(),
            scope,
        }
    }

    /// End the phase `name` (printing its time when asked to) and start the next.
    pub(crate) fn lap(&mut self, name: &str) {
        static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        if *ON.get_or_init(|| std::env::var_os("FEASIBLE_PHASES").is_some()) {
            let ms = self.at.elapsed().as_secs_f64() * 1e3;
            eprintln!("phase {:>8} {:<16} {ms:8.2} ms", self.scope, name);
        }
        self.at = std::time::Instant::now();
    }
}
