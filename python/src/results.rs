//! The result objects: `Grid`, `Voxels`, `Maximal`, `Analysis`, `Front` and its `Design`s.
//!
//! Each holds the library's value and hands out numpy arrays built on demand (copies: a result
//! stays valid whatever the caller does with an array). Reports are the CLI's JSON reports as
//! dicts: the same serde structs, through `json.loads`.

use std::path::PathBuf;
use std::sync::Arc;

use feasible::explore::ParetoFront;
use feasible::fea::Model;
use feasible::geom::{self, GridSpec, Occupancy};
use feasible::prune::MaximalElement;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{grid_array, rows};
use crate::errors::{ProblemError, py_err};
use crate::mesh::Mesh;

/// A serde value as a Python object (dicts, lists, floats…), through its JSON text.
pub fn to_python<'py>(
    py: Python<'py>,
    value: &impl serde::Serialize,
) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value)
        .map_err(|e| ProblemError::new_err(format!("cannot serialize a report: {e}")))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A voxel grid: cell (i, j, k) spans origin + spacing * [i, i+1] x [j, j+1] x [k, k+1].
#[pyclass(module = "feasible", frozen)]
#[derive(Clone)]
pub struct Grid {
    /// The library's grid.
    pub spec: GridSpec,
}

#[pymethods]
impl Grid {
    /// The minimum corner of cell (0, 0, 0), (x, y, z).
    #[getter]
    fn origin(&self) -> (f64, f64, f64) {
        self.spec.origin.into()
    }

    /// The edge length of a (cubic) cell.
    #[getter]
    fn spacing(&self) -> f64 {
        self.spec.spacing
    }

    /// The number of cells along x, y, z: (nx, ny, nz); a 2D problem has nz = 1.
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        (self.spec.dims[0], self.spec.dims[1], self.spec.dims[2])
    }

    /// True for a 2D (planar) grid: one layer, areas instead of volumes.
    #[getter]
    fn planar(&self) -> bool {
        self.spec.planar
    }

    /// The volume (area in 2D) of one cell.
    #[getter]
    fn cell_volume(&self) -> f64 {
        self.spec.cell_volume()
    }

    /// The cell centres, a float64 array of shape (nx, ny, nz, 3) indexed [i, j, k].
    fn centers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.spec;
        let n = s.len();
        let cols: Vec<Bound<'py, PyAny>> = (0..3)
            .map(|c| {
                let v: Vec<f64> = (0..n).map(|idx| s.center_of(idx)[c]).collect();
                grid_array(py, v, s.dims)
            })
            .collect::<PyResult<_>>()?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("axis", -1)?;
        py.import("numpy")?
            .call_method("stack", (cols,), Some(&kwargs))
    }

    fn __repr__(&self) -> String {
        let s = self.spec;
        format!(
            "Grid(origin={:?}, spacing={}, dims={:?}, planar={})",
            s.origin.to_array(),
            s.spacing,
            s.dims,
            s.planar
        )
    }
}

/// Cells on a grid: `occupancy` (bool, shape (nx, ny, nz), indexed [i, j, k] along x, y, z),
/// `grid`, `volume` and `mesh()` (the closed, manifold boundary of the occupied cells).
#[pyclass(module = "feasible", frozen)]
pub struct Voxels {
    /// The cells.
    pub occupancy: Occupancy,
    /// Cells that must stay (preserved), when known.
    pub preserved: Option<Vec<bool>>,
}

impl Voxels {
    /// Wrap an occupancy.
    pub fn new(occupancy: Occupancy, preserved: Option<Vec<bool>>) -> Voxels {
        Voxels {
            occupancy,
            preserved,
        }
    }
}

/// The boundary mesh of `occ`'s cells, without the GIL.
fn surface(py: Python<'_>, occ: &Occupancy) -> PyResult<Mesh> {
    py.detach(|| geom::isosurface::occupancy_surface(occ))
        .map(Mesh::of)
        .map_err(py_err)
}

#[pymethods]
impl Voxels {
    /// The occupied cells: bool array of shape (nx, ny, nz), indexed [i, j, k] along x, y, z.
    #[getter]
    fn occupancy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        grid_array(py, self.occupancy.cells.clone(), self.occupancy.spec.dims)
    }

    /// The grid of the cells.
    #[getter]
    fn grid(&self) -> Grid {
        Grid {
            spec: self.occupancy.spec,
        }
    }

    /// The volume (area in 2D) of the occupied cells.
    #[getter]
    fn volume(&self) -> f64 {
        self.occupancy.volume()
    }

    /// The closed, manifold boundary of the occupied cells (as `feasible mesh voxelize`).
    fn mesh(&self, py: Python<'_>) -> PyResult<Mesh> {
        surface(py, &self.occupancy)
    }

    /// Write a `.grid` file (readable by `feasible check`, `analyze --design`, `explore --from`).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.occupancy.write_grid(self.preserved.as_deref(), &path))
            .map_err(py_err)
    }

    fn __repr__(&self) -> String {
        format!(
            "Voxels({} of {} cells, volume {})",
            self.occupancy.count(),
            self.occupancy.spec.len(),
            self.occupancy.volume()
        )
    }
}

/// The maximal element of a problem's pointwise constraints (`Problem.prune()`).
///
/// `occupancy`, `preserved` and `domain` are bool arrays of shape (nx, ny, nz) indexed
/// [i, j, k] along x, y, z (2D problems: nz = 1); `report` is the dict of `report.json`.
#[pyclass(module = "feasible", frozen)]
pub struct Maximal {
    /// The library's result.
    pub max: Arc<MaximalElement>,
    /// `report.json` of `feasible prune`, as JSON text.
    pub report: String,
    /// The exported surface (`maximal.stl` of `feasible prune`; a 2D part at its thickness).
    pub surface: geom::TriMesh,
}

#[pymethods]
impl Maximal {
    /// The cells that satisfy every pointwise constraint: bool (nx, ny, nz), indexed [i, j, k].
    #[getter]
    fn occupancy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let o = &self.max.occupancy;
        grid_array(py, o.cells.clone(), o.spec.dims)
    }

    /// The preserved cells (always inside the occupancy): bool (nx, ny, nz), indexed [i, j, k].
    #[getter]
    fn preserved<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        grid_array(py, self.max.preserved.clone(), self.max.occupancy.spec.dims)
    }

    /// The domain's cells before pruning: bool (nx, ny, nz), indexed [i, j, k].
    #[getter]
    fn domain<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = &self.max.domain;
        grid_array(py, d.cells.clone(), d.spec.dims)
    }

    /// The grid (origin, spacing, dims).
    #[getter]
    fn grid(&self) -> Grid {
        Grid {
            spec: self.max.occupancy.spec,
        }
    }

    /// The volume (area in 2D) of the maximal element.
    #[getter]
    fn volume(&self) -> f64 {
        self.max.volume()
    }

    /// The report: the same dict as `feasible prune`'s `report.json` (per-constraint removed
    /// volumes and timings, forward checks, the surface).
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?
            .call_method1("loads", (self.report.as_str(),))
    }

    /// The closed, manifold boundary of the maximal element's cells, as exported: the mesh of
    /// `feasible prune`'s `maximal.stl` (a 2D part extruded to the problem's one thickness).
    fn mesh(&self) -> Mesh {
        Mesh::of(self.surface.clone())
    }

    /// Write `maximal.grid` (with the preserved cells), as `feasible prune` does.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| {
            self.max
                .occupancy
                .write_grid(Some(&self.max.preserved), &path)
        })
        .map_err(py_err)
    }

    fn __repr__(&self) -> String {
        let o = &self.max.occupancy;
        format!(
            "Maximal({} of {} cells, volume {})",
            o.count(),
            o.spec.len(),
            o.volume()
        )
    }
}

/// One linear elastic analysis (`Problem.analyze()`).
///
/// Nodes are numbered i + (nx+1)(j + (ny+1)k) (2D: i + (nx+1)j), elements as cells.
#[pyclass(module = "feasible", frozen)]
pub struct Analysis {
    /// `analysis.json`, as JSON text.
    pub report: String,
    /// The spatial dimension.
    pub dim: usize,
    /// Per load case: name, displacement, von Mises, and the report's reactions.
    pub cases: Vec<feasible::cli::analyze::CaseFields>,
    /// The total compliance (sum over load cases).
    pub compliance: f64,
}

#[pymethods]
impl Analysis {
    /// The compliance (work of the loads), summed over the load cases.
    #[getter]
    fn compliance(&self) -> f64 {
        self.compliance
    }

    /// The nodal displacements of the first load case: float64 (nodes, dim).
    #[getter]
    fn displacement<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows(py, self.cases[0].displacement.to_box().to_vec(), self.dim)
    }

    /// The von Mises stress per element of the first load case: float64 (elements,).
    #[getter]
    fn von_mises<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(numpy::PyArray1::from_vec(py, self.cases[0].von_mises_on_box()).into_any())
    }

    /// The reaction force of each support in the first load case: {support name: [fx, fy(, fz)]}.
    #[getter]
    fn reactions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let report = self.report(py)?;
        let out = PyDict::new(py);
        let cases = report.get_item("cases")?;
        for r in cases.get_item(0)?.get_item("reactions")?.try_iter()? {
            let r = r?;
            out.set_item(r.get_item("support")?, r.get_item("force")?)?;
        }
        Ok(out.into_any())
    }

    /// The load cases' names, in order (index for `case_displacement` and `case_von_mises`).
    #[getter]
    fn case_names(&self) -> Vec<String> {
        self.cases.iter().map(|c| c.name.clone()).collect()
    }

    /// The nodal displacements of load case `case`: float64 (nodes, dim).
    fn case_displacement<'py>(&self, py: Python<'py>, case: usize) -> PyResult<Bound<'py, PyAny>> {
        let c = self.case(case)?;
        rows(py, c.displacement.to_box().to_vec(), self.dim)
    }

    /// The von Mises stress per element of load case `case`: float64 (elements,).
    fn case_von_mises<'py>(&self, py: Python<'py>, case: usize) -> PyResult<Bound<'py, PyAny>> {
        let c = self.case(case)?;
        Ok(numpy::PyArray1::from_vec(py, c.von_mises_on_box()).into_any())
    }

    /// The report: the same dict as `feasible analyze`'s `analysis.json`.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?
            .call_method1("loads", (self.report.as_str(),))
    }

    fn __repr__(&self) -> String {
        format!(
            "Analysis(compliance {}, {} load case(s))",
            self.compliance,
            self.cases.len()
        )
    }
}

impl Analysis {
    fn case(&self, case: usize) -> PyResult<&feasible::cli::analyze::CaseFields> {
        self.cases.get(case).ok_or_else(|| {
            pyo3::exceptions::PyIndexError::new_err(format!(
                "case {case}: the problem has {} load case(s)",
                self.cases.len()
            ))
        })
    }
}

/// The traced Pareto front (`Problem.explore()`): `points`, the kept `designs`, `to_csv`.
#[pyclass(module = "feasible", frozen)]
pub struct Front {
    /// The library's front.
    pub front: Arc<ParetoFront>,
    /// The analysis model (for the designs' meshes).
    pub model: Arc<Model>,
    /// The CSV's limit columns.
    pub limits: feasible::cli::explore::Limits,
    /// Why the trace stopped, in words.
    pub stop: String,
}

impl Front {
    /// The text of `pareto.csv` as `feasible explore` writes it.
    fn csv(&self) -> String {
        feasible::cli::explore::csv_text(&self.front, self.limits, &[], true)
    }
}

/// A CSV cell as a Python value: a bool, a float, or NaN when empty.
fn csv_value(cell: &str) -> CsvCell {
    match cell {
        "true" => CsvCell::Bool(true),
        "false" => CsvCell::Bool(false),
        "" => CsvCell::Float(f64::NAN),
        s => CsvCell::Float(s.parse().unwrap_or(f64::NAN)),
    }
}

enum CsvCell {
    Bool(bool),
    Float(f64),
}

#[pymethods]
impl Front {
    /// The columns of `pareto.csv` as numpy arrays, {column: array} in the CSV's order: float64
    /// (NaN where the CSV is empty), bool for the `converged` and `*_feasible` columns.
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = self.csv();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let body: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        let out = PyDict::new(py);
        for (c, name) in header.iter().enumerate() {
            let cells: Vec<CsvCell> = body
                .iter()
                .map(|r| csv_value(r.get(c).copied().unwrap_or("")))
                .collect();
            let all_bool = !cells.is_empty() && cells.iter().all(|v| matches!(v, CsvCell::Bool(_)));
            if all_bool || name.ends_with("_feasible") || *name == "converged" && !cells.is_empty()
            {
                let v: Vec<bool> = cells
                    .iter()
                    .map(|v| matches!(v, CsvCell::Bool(true)))
                    .collect();
                out.set_item(*name, numpy::PyArray1::from_vec(py, v))?;
            } else {
                let v: Vec<f64> = cells
                    .iter()
                    .map(|v| match v {
                        CsvCell::Float(x) => *x,
                        CsvCell::Bool(b) => *b as u8 as f64,
                    })
                    .collect();
                out.set_item(*name, numpy::PyArray1::from_vec(py, v))?;
            }
        }
        Ok(out.into_any())
    }

    /// The kept designs, in the order traced (volume fraction decreasing).
    #[getter]
    fn designs(&self) -> Vec<Design> {
        (0..self.front.designs.len())
            .map(|index| Design {
                front: self.front.clone(),
                model: self.model.clone(),
                index,
            })
            .collect()
    }

    /// Why the trace stopped, in words (as `feasible explore` prints it).
    #[getter]
    fn stop_reason(&self) -> String {
        self.stop.clone()
    }

    /// The traced points above the mass limit or the displacement bound (not delivered): a
    /// list of dicts, as `undelivered` in `front.json`.
    #[getter]
    fn undelivered<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.front.undelivered)
    }

    /// Write `pareto.csv` (the same columns and values as `feasible explore`).
    fn to_csv(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let text = self.csv();
        py.detach(|| std::fs::write(&path, text))
            .map_err(|e| py_err(feasible::Error::io(&path, e)))
    }

    /// Number of front points.
    fn __len__(&self) -> usize {
        self.front.points.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Front({} points, {} designs; stopped: {})",
            self.front.points.len(),
            self.front.designs.len(),
            self.stop
        )
    }
}

/// A kept design of a front: `density`, `occupancy`, `volume_fraction`, `mesh()`.
#[pyclass(module = "feasible", frozen)]
#[derive(Clone)]
pub struct Design {
    front: Arc<ParetoFront>,
    model: Arc<Model>,
    index: usize,
}

impl Design {
    /// The library's design.
    pub fn design(&self) -> &feasible::explore::Design {
        &self.front.designs[self.index]
    }

    /// The design's cells (fraction >= 1/2) on the model's grid.
    pub fn cells(&self) -> Occupancy {
        Occupancy {
            spec: self.model.grid,
            cells: self.design().density.iter().map(|&x| x >= 0.5).collect(),
        }
    }
}

#[pymethods]
impl Design {
    /// The volume fraction (of the start set).
    #[getter]
    fn volume_fraction(&self) -> f64 {
        self.design().volume_fraction
    }

    /// The material fraction per cell in [0, 1]: float64 (nx, ny, nz), indexed [i, j, k].
    #[getter]
    fn density<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        grid_array(py, self.design().density.clone(), self.model.grid.dims)
    }

    /// The solid cells (density >= 0.5): bool (nx, ny, nz), indexed [i, j, k].
    #[getter]
    fn occupancy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        grid_array(py, self.cells().cells, self.model.grid.dims)
    }

    /// The grid of the design.
    #[getter]
    fn grid(&self) -> Grid {
        Grid {
            spec: self.model.grid,
        }
    }

    /// The design's smoothed, closed and manifold surface (the one `feasible explore` writes).
    fn mesh(&self, py: Python<'_>) -> PyResult<Mesh> {
        py.detach(|| self.design().mesh(&self.model, 2))
            .map(Mesh::of)
            .map_err(py_err)
    }

    /// Write the design's `.grid` file (with its frozen cells), as `feasible explore` does.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let occ = self.cells();
        py.detach(|| occ.write_grid(Some(&self.design().frozen), &path))
            .map_err(py_err)
    }

    fn __repr__(&self) -> String {
        format!(
            "Design(volume_fraction={:.3})",
            self.design().volume_fraction
        )
    }
}
