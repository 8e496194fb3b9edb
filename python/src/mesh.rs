//! `feasible.Mesh`: a triangle mesh with point membership, validation, voxelization and files.
//!
//! Membership is the library's [`MeshSolid`]: watertight ray parity for closed meshes, fast
//! winding numbers for open ones (`method="auto"` picks by the validation report). The index of
//! each method is built on first use and kept, so repeated queries pay for it once.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use feasible::geom::{self, GridSpec, MeshReport, MeshSolid, PmcMethod, Solid, TriMesh};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::arrays;
use crate::errors::py_err;
use crate::results::{Voxels, to_python};

/// A triangle mesh: `Mesh(vertices, triangles)` or `Mesh.load(path)`.
#[pyclass(module = "feasible", frozen)]
pub struct Mesh {
    /// The mesh.
    pub mesh: TriMesh,
    /// The membership index per method (auto, parity, winding), built on first use.
    solids: Mutex<[Option<Arc<MeshSolid>>; 3]>,
}

impl Mesh {
    /// Wrap a library mesh.
    pub fn of(mesh: TriMesh) -> Mesh {
        Mesh {
            mesh,
            solids: Mutex::new([None, None, None]),
        }
    }

    /// The membership index for `method`, built now if needed (without the GIL).
    fn solid(&self, py: Python<'_>, method: PmcMethod) -> PyResult<Arc<MeshSolid>> {
        let slot = match method {
            PmcMethod::Auto => 0,
            PmcMethod::Parity => 1,
            PmcMethod::Winding => 2,
        };
        if let Some(s) = self.lock()[slot].clone() {
            return Ok(s);
        }
        let mesh = &self.mesh;
        let solid = py
            .detach(|| MeshSolid::new(mesh, method))
            .map(Arc::new)
            .map_err(py_err)?;
        self.lock()[slot] = Some(solid.clone());
        Ok(solid)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, [Option<Arc<MeshSolid>>; 3]> {
        // A panic while holding the lock cannot leave a half-built index: slots are written whole.
        self.solids.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// `method` as a [`PmcMethod`]: "auto", "parity" or "winding".
fn method_arg(method: &str) -> PyResult<PmcMethod> {
    method
        .parse()
        .map_err(|_| PyValueError::new_err(format!(
            "method = {method:?}: expected \"auto\" (parity if the mesh is closed, else winding), \"parity\" or \"winding\""
        )))
}

#[pymethods]
impl Mesh {
    /// Mesh(vertices, triangles): vertices (n, 3) real coordinates, triangles (m, 3) integer
    /// indices into the vertices' rows.
    #[new]
    fn new(vertices: &Bound<'_, PyAny>, triangles: &Bound<'_, PyAny>) -> PyResult<Mesh> {
        let vertices = arrays::points(vertices, "vertices")?;
        if let Some(i) = vertices.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "vertices[{i}] = {:?} is not finite",
                vertices[i].to_array()
            )));
        }
        let triangles = arrays::triangles(triangles, vertices.len())?;
        Ok(Mesh::of(TriMesh {
            vertices,
            triangles,
        }))
    }

    /// Read a mesh file (OBJ, STL, glTF/GLB). Raises OSError when the file cannot be read,
    /// ProblemError when its content is malformed.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Mesh> {
        py.detach(|| geom::load_mesh(&path))
            .map(Mesh::of)
            .map_err(py_err)
    }

    /// Write the mesh; the format follows the extension (.stl, .obj, .glb).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| geom::save_mesh(&self.mesh, &path))
            .map_err(py_err)
    }

    /// The vertex positions, an (n, 3) float64 array (a copy).
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = self
            .mesh
            .vertices
            .iter()
            .flat_map(|v| v.to_array())
            .collect();
        arrays::rows(py, flat, 3)
    }

    /// The triangles, an (m, 3) uint32 array of vertex indices (a copy).
    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<u32> = self.mesh.triangles.iter().flatten().copied().collect();
        arrays::rows(py, flat, 3)
    }

    /// Which points are inside: a bool array of length n for points of shape (n, 3).
    /// method: "auto" (ray parity if the mesh is closed, else winding number), "parity"
    /// (exact for closed meshes) or "winding" (inside where the winding number > 0.5).
    /// A point with a NaN or infinite coordinate is outside.
    #[pyo3(signature = (points, method = "auto"))]
    fn contains<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        method: &str,
    ) -> PyResult<Bound<'py, numpy::PyArray1<bool>>> {
        let method = method_arg(method)?;
        let pts = arrays::points(points, "points")?;
        let solid = self.solid(py, method)?;
        let inside = py.detach(|| solid.classify(&pts));
        Ok(numpy::PyArray1::from_vec(py, inside))
    }

    /// The generalized winding number at each point of shape (n, 3): a float64 array (about 1
    /// inside a closed, outward-oriented mesh, 0 outside, fractional near holes).
    fn winding_number<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let pts = arrays::points(points, "points")?;
        let solid = self.solid(py, PmcMethod::Winding)?;
        let w = py.detach(|| solid.winding_numbers(&pts));
        Ok(numpy::PyArray1::from_vec(py, w))
    }

    /// The validation report (the same as `feasible mesh info --json`): counts, bounds,
    /// boundary and non-manifold edges, closed, orientation, volume, area.
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let report = py.detach(|| MeshReport::of(&self.mesh));
        to_python(py, &report)
    }

    /// Voxelize at cell centres on a grid of edge `voxel` covering the mesh's box with one cell
    /// of margin (as `feasible mesh voxelize`): a Voxels with occupancy, grid, volume, mesh().
    #[pyo3(signature = (voxel, method = "auto"))]
    fn voxelize(&self, py: Python<'_>, voxel: f64, method: &str) -> PyResult<Voxels> {
        let method = method_arg(method)?;
        if !(voxel.is_finite() && voxel > 0.0) {
            return Err(PyValueError::new_err(format!(
                "voxel = {voxel}: expected a positive edge length"
            )));
        }
        let solid = self.solid(py, method)?;
        let b = solid.bounds();
        let spec = GridSpec::covering(b.min - voxel, b.max + voxel, voxel).map_err(py_err)?;
        let occupancy = py.detach(|| geom::grid::voxelize(&*solid, spec));
        Ok(Voxels::new(occupancy, None))
    }

    /// Number of triangles.
    fn __len__(&self) -> usize {
        self.mesh.triangles.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh({} vertices, {} triangles)",
            self.mesh.vertices.len(),
            self.mesh.triangles.len()
        )
    }
}
