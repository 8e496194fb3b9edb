//! A design from any source on a problem's grid: a `.grid` file, a `.vti`, or a closed mesh (STL, OBJ, glTF/GLB).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::fea::vtk::read_design_vti;
use crate::geom::grid::voxelize;
use crate::geom::{Aabb, GridSpec, MeshSolid, Occupancy, PmcMethod, load_mesh};

/// A design read onto a grid, with what the grid cannot hold.
#[derive(Clone, Debug)]
pub struct DesignInput {
    /// The file it came from.
    pub path: PathBuf,
    /// The design's cells on the grid.
    pub occupancy: Occupancy,
    /// For a mesh design, the mesh's bounding box (the part outside the grid is not in
    /// `occupancy`; `check` tests the box against the domain).
    pub mesh_bounds: Option<Aabb>,
}

impl DesignInput {
    /// A design already on the problem's grid (e.g. a design the tracer just made), named by
    /// `path` in reports.
    pub fn new(path: impl Into<PathBuf>, occupancy: Occupancy) -> DesignInput {
        DesignInput {
            path: path.into(),
            occupancy,
            mesh_bounds: None,
        }
    }
}

/// Read a design file onto `grid`: `.grid` (resampled at the cell centres), `.vti` (the cell
/// array `design`, `density` or `occupancy`, thresholded at 0.5), or a mesh of any supported
/// format (cells whose centre is inside are solid; ray parity for closed meshes, winding
/// numbers otherwise). An error naming the file when the design has no solid cell on the grid.
pub fn read_design(path: &Path, grid: GridSpec) -> Result<DesignInput> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let (occupancy, mesh_bounds) = match ext.as_str() {
        "vti" => (read_design_vti(path, &grid)?, None),
        "grid" => (Occupancy::read_grid(path)?.0.resample(grid), None),
        "stl" | "obj" | "gltf" | "glb" => {
            let mesh = load_mesh(path)?;
            let solid = MeshSolid::new(&mesh, PmcMethod::Auto)
                .map_err(|e| Error::format(path, e.to_string()))?;
            (voxelize(&solid, grid), Some(mesh.bounds()))
        }
        _ => {
            return Err(Error::format(
                path,
                "unknown design format: give a .grid, .vti, .stl, .obj, .gltf or .glb file",
            ));
        }
    };
    if occupancy.count() == 0 {
        return Err(Error::format(
            path,
            format!(
                "the design has no solid cell inside the domain grid {} .. {}; give a design inside the problem's domain (same units and frame)",
                grid.origin,
                grid.max()
            ),
        ));
    }
    Ok(DesignInput {
        path: path.to_path_buf(),
        occupancy,
        mesh_bounds,
    })
}
