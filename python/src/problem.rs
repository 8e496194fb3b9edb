//! `feasible.Problem` (load, from_dict, to_toml, plan, prune, analyze, explore, check) and
//! `feasible.run`: the CLI's verbs on the library's functions, numpy in and out.
//!
//! A dict is the TOML file's table: it is written as TOML text and parsed by the same code
//! as a file, so the schema, the validation and the messages are the file's. Each verb calls
//! the function the CLI's verb calls (`maximal_element`, `trace`, `Checker`, `run_source`),
//! with the GIL released and Python's signals checked between steps ([`crate::watch`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use feasible::cli;
use feasible::explore::Start;
use feasible::geom::{MeshSolid, Occupancy, PmcMethod};
use feasible::memory::Work;
use feasible::workflow::{Checker, DesignInput, Plan, read_design};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::arrays::grid_cells;
use crate::errors::{NumericalError, ProblemError, py_anyhow, py_err};
use crate::mesh::Mesh;
use crate::results::{Analysis, Design, Front, Maximal, Voxels, to_python};
use crate::watch::Watch;

/// A problem: the TOML file's schema (docs/problem-file.md), read from a file or a dict.
#[pyclass(module = "feasible", frozen)]
pub struct Problem {
    /// The parsed problem.
    pub problem: feasible::problem::Problem,
    /// Its TOML text.
    pub text: String,
    /// It was read from a file (not a dict).
    pub from_file: bool,
}

/// A Python value as a TOML value; `key` names it in errors.
fn toml_value(obj: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        let v: i64 = obj.extract().map_err(|_| {
            PyValueError::new_err(format!("{key}: the integer {obj} does not fit in 64 bits"))
        })?;
        return Ok(toml::Value::Integer(v));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return toml_table(d, key).map(toml::Value::Table);
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, x) in obj.try_iter()?.enumerate() {
            out.push(toml_value(&x?, &format!("{key}[{i}]"))?);
        }
        return Ok(toml::Value::Array(out));
    }
    if let Ok(p) = obj.extract::<PathBuf>() {
        return Ok(toml::Value::String(p.display().to_string()));
    }
    // numpy arrays and scalars: their Python value.
    if obj.hasattr("tolist")? {
        let plain = obj.call_method0("tolist")?;
        if !plain.is(obj) {
            return toml_value(&plain, key);
        }
    }
    let kind = if obj.is_none() {
        "None (TOML has no null: leave the key out)".to_string()
    } else {
        format!("a {}", obj.get_type().name()?)
    };
    Err(PyTypeError::new_err(format!(
        "{key}: {kind} has no TOML value; give a bool, int, float, str, list or dict"
    )))
}

/// A Python dict as a TOML table (string keys only).
fn toml_table(d: &Bound<'_, PyDict>, key: &str) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let name: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("{key}: the key {k:?} is not a string")))?;
        let path = if key.is_empty() {
            name.clone()
        } else {
            format!("{key}.{name}")
        };
        t.insert(name, toml_value(&v, &path)?);
    }
    Ok(t)
}

/// A design argument on `grid`: an array (bool, or real >= 0.5 solid; shape (nx, ny, nz)), a
/// path (.grid, .vti, a mesh), a Mesh, or a result (Voxels, Maximal, Design).
fn design_input(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    grid: feasible::geom::GridSpec,
) -> PyResult<DesignInput> {
    if let Ok(m) = obj.cast::<Mesh>() {
        let mesh = &m.get().mesh;
        let occ = py
            .detach(|| {
                MeshSolid::new(mesh, PmcMethod::Auto)
                    .map(|s| feasible::geom::grid::voxelize(&s, grid))
            })
            .map_err(py_err)?;
        let mut d = DesignInput::new("<Mesh>", occ);
        d.mesh_bounds = Some(mesh.bounds());
        return Ok(d);
    }
    if let Ok(v) = obj.cast::<Voxels>() {
        return Ok(DesignInput::new(
            "<Voxels>",
            v.get().occupancy.resample(grid),
        ));
    }
    if let Ok(m) = obj.cast::<Maximal>() {
        return Ok(DesignInput::new(
            "<Maximal>",
            m.get().max.occupancy.resample(grid),
        ));
    }
    if let Ok(d) = obj.cast::<Design>() {
        return Ok(DesignInput::new("<Design>", d.get().cells().resample(grid)));
    }
    if obj.is_instance_of::<PyString>() || obj.hasattr("__fspath__")? {
        let path: PathBuf = obj.extract()?;
        return py.detach(|| read_design(&path, grid)).map_err(py_err);
    }
    let cells = grid_cells(obj, "design", grid.dims)?;
    Ok(DesignInput::new("<array>", Occupancy { spec: grid, cells }))
}

/// A progress fraction `i / n`.
fn fraction(i: usize, n: usize) -> f64 {
    if n == 0 { 1.0 } else { i as f64 / n as f64 }
}

impl Problem {
    fn check_memory(&self, what: &str, work: Work) -> PyResult<()> {
        self.problem.check_memory(what, work).map_err(py_err)
    }
}

#[pymethods]
impl Problem {
    /// Read a problem file (TOML, docs/problem-file.md). Raises OSError when it cannot be read,
    /// ProblemError (with the key, the line and the fix) when it is malformed.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Problem> {
        let problem = py
            .detach(|| feasible::problem::Problem::read(&path))
            .map_err(py_err)?;
        let text =
            std::fs::read_to_string(&path).map_err(|e| py_err(feasible::Error::io(&path, e)))?;
        Ok(Problem {
            problem,
            text,
            from_file: true,
        })
    }

    /// A problem from a dict with the TOML file's schema ({"domain": {...}, "constraints":
    /// [...], ...}); the same validation and messages as a file (named `<dict>`). Relative
    /// paths start from `base` (default: the current folder).
    #[staticmethod]
    #[pyo3(signature = (d, base = None))]
    fn from_dict(d: &Bound<'_, PyDict>, base: Option<PathBuf>) -> PyResult<Problem> {
        let table = toml_table(d, "")?;
        let text = toml::to_string(&table).map_err(|e| {
            ProblemError::new_err(format!("<dict>: cannot be written as TOML: {e}"))
        })?;
        let path = base.unwrap_or_else(|| PathBuf::from(".")).join("<dict>");
        let problem = feasible::problem::Problem::parse(&text, &path).map_err(py_err)?;
        Ok(Problem {
            problem,
            text,
            from_file: false,
        })
    }

    /// The problem as TOML text (a file's own text; a dict's as written).
    fn to_toml(&self) -> String {
        self.text.clone()
    }

    /// The file the problem came from (`<dict>` under its base for a dict).
    #[getter]
    fn path(&self) -> PathBuf {
        self.problem.path.clone()
    }

    /// The problem's name (`name = ...`, else the file's stem).
    #[getter]
    fn name(&self) -> String {
        self.problem.name()
    }

    /// The spatial dimension, 2 or 3.
    #[getter]
    fn dim(&self) -> usize {
        self.problem.dim()
    }

    /// The plan (as `feasible plan`): every requirement with its class and reason, then the
    /// phases, as a dict.
    fn plan<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let plan = py.detach(|| Plan::new(&self.problem)).map_err(py_err)?;
        to_python(py, &plan)
    }

    /// Phase 1 (as `feasible prune`): the maximal element of the pointwise constraints.
    /// `progress(phase, fraction)` is called before each constraint (phase "prune"). The GIL
    /// is released; Ctrl-C raises KeyboardInterrupt at the next constraint.
    #[pyo3(signature = (progress = None))]
    fn prune(&self, py: Python<'_>, progress: Option<Py<PyAny>>) -> PyResult<Maximal> {
        self.check_memory("prune", Work::Prune)?;
        let mut watch = Watch::new(progress);
        let problem = &self.problem;
        let w = &mut watch;
        let out = py.detach(move || {
            let t0 = Instant::now();
            let (max, constraints) =
                problem.maximal_element(|i, n, _| w.step("prune", fraction(i, n)))?;
            let surface = cli::prune::export_mesh(
                problem,
                feasible::geom::isosurface::occupancy_surface(&max.occupancy)?,
                &max.occupancy.spec,
            );
            let report =
                cli::prune::prune_report(problem, &max, &constraints, &surface, false, t0, |_| {});
            let text = serde_json::to_string(&report)
                .map_err(|e| feasible::Error::Invalid(e.to_string()))?;
            Ok((max, text, surface))
        });
        let (max, report, surface) = watch.finish(out)?;
        watch.done("prune")?;
        Ok(Maximal {
            max: Arc::new(max),
            report,
            surface,
        })
    }

    /// A linear elastic analysis (as `feasible analyze`) of `design`: None (the domain), an
    /// array on the problem's grid (bool, or >= 0.5 solid; shape (nx, ny, nz)), a path (.grid,
    /// .vti, a mesh), a Mesh, Maximal, Voxels or Design. Raises NumericalError when the
    /// analysis does not describe the part (e.g. a load on a floating island).
    #[pyo3(signature = (design = None))]
    fn analyze(&self, py: Python<'_>, design: Option<&Bound<'_, PyAny>>) -> PyResult<Analysis> {
        self.check_memory("analyze", Work::Model)?;
        let problem = &self.problem;
        // With a design, the model holds its cells only (as `feasible analyze --design`).
        let (model, occ, name) = match design {
            None => {
                let model = py.detach(|| problem.model()).map_err(py_err)?;
                let occ = py.detach(|| problem.domain_design()).map_err(py_err)?;
                (model, occ, None)
            }
            Some(d) => {
                let grid = problem.grid().map_err(py_err)?;
                let input = design_input(py, d, grid)?;
                let name = input.path.display().to_string();
                let occ = input.occupancy;
                let model = py
                    .detach(|| problem.model_of_design(&occ))
                    .map_err(py_err)?;
                (model, Some(occ), Some(name))
            }
        };
        problem
            .check_model_memory("analyze", &model, Work::Analyze)
            .map_err(py_err)?;
        let analysed = py
            .detach(|| cli::analyze::analyze(problem, &model, occ.as_ref(), name))
            .map_err(py_anyhow)?;
        if !analysed.report.errors.is_empty() {
            let msg = cli::analyze::errors_message(
                problem,
                analysed.report.errors.len(),
                Path::new("Analysis.report"),
            );
            return Err(NumericalError::new_err(format!(
                "{msg}: {}",
                analysed.report.errors.join("; ")
            )));
        }
        let report = serde_json::to_string(&analysed.report)
            .map_err(|e| ProblemError::new_err(e.to_string()))?;
        Ok(Analysis {
            report,
            dim: model.dim(),
            compliance: analysed.report.compliance,
            cases: analysed.cases,
        })
    }

    /// Phase 2 (as `feasible explore`): trace the Pareto front of compliance against volume.
    /// `start`: None (prune the problem first; the domain when it has no pointwise
    /// constraint), a Maximal, a folder holding a `maximal.grid`, or an array on the grid.
    /// `progress(phase, fraction)` is called at every step ("prune", then "explore"). The GIL
    /// is released; Ctrl-C raises KeyboardInterrupt within one step and returns nothing.
    #[pyo3(signature = (start = None, progress = None))]
    fn explore(
        &self,
        py: Python<'_>,
        start: Option<&Bound<'_, PyAny>>,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Front> {
        self.check_memory("explore", Work::Explore)?;
        let problem = &self.problem;
        let model = py.detach(|| problem.model()).map_err(py_err)?;
        enum From {
            Prune,
            Folder(PathBuf),
            Given(Start),
        }
        let from = match start {
            None => From::Prune,
            Some(s) => {
                if let Ok(m) = s.cast::<Maximal>() {
                    let max = &m.get().max;
                    if max.occupancy.spec != model.grid {
                        return Err(PyValueError::new_err(
                            "start: this Maximal is on another grid than the problem's; prune this problem",
                        ));
                    }
                    From::Given(Start::maximal(max))
                } else if s.is_instance_of::<PyString>() || s.hasattr("__fspath__")? {
                    From::Folder(s.extract()?)
                } else {
                    let cells = grid_cells(s, "start", model.grid.dims)?;
                    let occ = Occupancy {
                        spec: model.grid,
                        cells,
                    };
                    let preserved = problem.preserved(&occ).map_err(py_err)?.unwrap_or_default();
                    From::Given(Start {
                        occupancy: occ,
                        preserved,
                    })
                }
            }
        };
        let settings = cli::explore::settings_of(problem).map_err(py_anyhow)?;
        let mut watch = Watch::new(progress);
        let w = &mut watch;
        let m = &model;
        let s = &settings;
        let front = py.detach(move || {
            let start = match from {
                From::Given(st) => st,
                From::Prune | From::Folder(_) => {
                    let folder = match &from {
                        From::Folder(p) => Some(p.as_path()),
                        _ => None,
                    };
                    cli::explore::start_set(problem, m, folder, || {
                        Ok(problem
                            .maximal_element(|i, n, _| w.step("prune", fraction(i, n)))?
                            .0)
                    })?
                    .0
                }
            };
            let min_vf = s.min_volume_fraction;
            // As the CLI: only the start set's cells are in the system.
            let on_start = problem.model_on(&start.occupancy)?;
            cli::explore::trace_observed(problem, &on_start, &start, s, &mut |p| {
                w.step("explore", cli::explore::done_fraction(p, min_vf))
            })
            .map(|f| (f, on_start))
        });
        let (front, model) = watch.finish_anyhow(front)?;
        watch.done("explore")?;
        let stop = cli::explore::stop_text(&front.stop_reason);
        Ok(Front {
            front: Arc::new(front),
            model: Arc::new(model),
            limits: cli::explore::Limits::of(&settings, true),
            stop,
        })
    }

    /// Check `design` against every requirement (as `feasible check --json`): an array on the
    /// grid, a path (.grid, .vti, a mesh), a Mesh, Maximal, Voxels or Design. Returns the
    /// report dict (`rows`, `all_ok`, ...).
    fn check<'py>(
        &self,
        py: Python<'py>,
        design: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let work = if self.problem.file.loads.is_empty() {
            Work::Prune
        } else {
            Work::Analyze
        };
        self.check_memory("check", work)?;
        let problem = &self.problem;
        // The checker's grid is the problem's (Checker::grid).
        let grid = problem.grid().map_err(py_err)?;
        let input = design_input(py, design, grid)?;
        let report = py
            .detach(|| Checker::new(problem)?.check(&input))
            .map_err(|e| {
                let message = format!("checking {}: {e}", input.path.display());
                crate::errors::from_error(&e, message)
            })?;
        to_python(py, &report)
    }

    fn __repr__(&self) -> String {
        format!(
            "Problem({:?}, {}D)",
            self.problem.path.display().to_string(),
            self.problem.dim()
        )
    }
}

/// The whole workflow (as `feasible run`): plan, prune, explore, check every kept design, and
/// write `out` (default `feasible-out/<name>`; written as `.<out>.partial` and renamed at the
/// end, so an interrupted or failed run leaves nothing). `path_or_problem` is a problem file or
/// a Problem. `progress(phase, fraction)` is called between steps ("prune", "explore",
/// "check"); Ctrl-C raises KeyboardInterrupt within one step. Returns `report.json` as a dict
/// (`all_ok`: every kept design passes every check).
#[pyfunction]
#[pyo3(signature = (path_or_problem, out = None, progress = None))]
pub fn run<'py>(
    py: Python<'py>,
    path_or_problem: &Bound<'py, PyAny>,
    out: Option<PathBuf>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let (text, source) = if let Ok(p) = path_or_problem.cast::<Problem>() {
        let p = p.get();
        (p.text.clone(), p.problem.path.clone())
    } else {
        let path: PathBuf = path_or_problem.extract().map_err(|_| {
            PyTypeError::new_err("path_or_problem: expected a problem file's path or a Problem")
        })?;
        let text =
            std::fs::read_to_string(&path).map_err(|e| py_err(feasible::Error::io(&path, e)))?;
        (text, path)
    };
    let base = source.parent().map(Path::to_path_buf).unwrap_or_default();
    let problem = feasible::problem::Problem::parse(&text, &source).map_err(py_err)?;
    let out = out.unwrap_or_else(|| Path::new("feasible-out").join(problem.name()));
    let o = out.clone();
    let mut watch = Watch::new(progress);
    let w = &mut watch;
    let done = py.detach(move || {
        cli::run::run_source(
            &text,
            &source,
            &base,
            true,
            Some(o),
            true,
            Instant::now(),
            &mut |phase, f| w.step(phase, f),
        )
    });
    watch.finish_anyhow(done)?;
    watch.done("check")?;
    let report = out.join("report.json");
    let json =
        std::fs::read_to_string(&report).map_err(|e| py_err(feasible::Error::io(&report, e)))?;
    py.import("json")?.call_method1("loads", (json,))
}
