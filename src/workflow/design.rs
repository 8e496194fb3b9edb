//! A design from any source on a problem's grid: a `.grid` file, a `.vti` or `.vtu`, or a closed mesh (STL, OBJ, glTF/GLB, 3MF).
//!
//! A mesh design is voxelised at the cell centres for the grid's rows and kept whole for the
//! mesh's own rows ([`crate::workflow::mesh_check`]). For a 2D problem a mesh is a plate: its
//! `z` range [`crate::geom::isosurface::plate_z`] (from the grid's plane up by the part's one
//! thickness, [`crate::problem::Problem::thickness`]) is mapped onto the grid's one layer before
//! voxelising, so that the cells are read at the plate's mid-thickness.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::fea::vtk::{read_design_vti, read_design_vtu};
use crate::geom::grid::voxelize;
use crate::geom::{Aabb, GridSpec, MeshSolid, Occupancy, PmcMethod, TriMesh, load_mesh};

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
    /// The delivered mesh, checked itself against the pointwise constraints.
    pub mesh: Option<DeliveredMesh>,
}

/// A design's mesh as delivered (to a slicer, to CAM), in the problem's frame and units.
#[derive(Clone, Debug)]
pub struct DeliveredMesh {
    /// The mesh file.
    pub path: PathBuf,
    /// The mesh.
    pub mesh: TriMesh,
}

impl DesignInput {
    /// A design already on the problem's grid (e.g. a design the tracer just made), named by
    /// `path` in reports.
    pub fn new(path: impl Into<PathBuf>, occupancy: Occupancy) -> DesignInput {
        DesignInput {
            path: path.into(),
            occupancy,
            mesh_bounds: None,
            mesh: None,
        }
    }

    /// The same design with its delivered mesh (written to `path`), whose own rows the check
    /// adds.
    pub fn with_mesh(mut self, path: impl Into<PathBuf>, mesh: TriMesh) -> DesignInput {
        self.mesh_bounds = Some(mesh.bounds());
        self.mesh = Some(DeliveredMesh {
            path: path.into(),
            mesh,
        });
        self
    }
}

/// Read a design file onto `grid`: `.grid` (resampled at the cell centres), `.vti` (the cell
/// array `design`, `density` or `occupancy`, thresholded at 0.5), `.vtu` (the same array on the
/// cells its `box_cell` array places, [`read_design_vtu`]), or a mesh of any supported
/// format (cells whose centre is inside are solid; ray parity for closed meshes, winding
/// numbers otherwise). An error naming the file when the design has no solid cell on the grid.
pub fn read_design(path: &Path, grid: GridSpec) -> Result<DesignInput> {
    read_design_plate(path, grid, None)
}

/// [`read_design`] for a problem whose 2D part has `thickness` (`None`: 3D, or a planar mesh
/// read as one layer): a mesh's `z` range, the plate [`crate::geom::isosurface::plate_z`], is
/// mapped onto the grid's layer before voxelising. The kept mesh is the file's, unchanged.
pub fn read_design_plate(
    path: &Path,
    grid: GridSpec,
    thickness: Option<f64>,
) -> Result<DesignInput> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let (occupancy, mesh_bounds, mesh) = match ext.as_str() {
        "vti" => (read_design_vti(path, &grid)?, None, None),
        "vtu" => (read_design_vtu(path, &grid)?, None, None),
        "grid" => (Occupancy::read_grid(path)?.0.resample(grid), None, None),
        "stl" | "obj" | "gltf" | "glb" | "3mf" => {
            let mesh = load_mesh(path)?;
            let mut layer = mesh.clone();
            if let (true, Some(t)) = (grid.is_planar(), thickness) {
                crate::geom::isosurface::map_z(
                    &mut layer,
                    crate::geom::isosurface::plate_z(&grid, t),
                    [grid.origin.z, grid.origin.z + grid.spacing],
                );
            }
            let solid = MeshSolid::new(&layer, PmcMethod::Auto)
                .map_err(|e| Error::format(path, e.to_string()))?;
            let bounds = mesh.bounds();
            let delivered = DeliveredMesh {
                path: path.to_path_buf(),
                mesh,
            };
            (voxelize(&solid, grid), Some(bounds), Some(delivered))
        }
        _ => {
            return Err(Error::format(
                path,
                "unknown design format: give a .grid, .vti, .vtu, .stl, .obj, .gltf, .glb or .3mf file",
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
        mesh,
    })
}
