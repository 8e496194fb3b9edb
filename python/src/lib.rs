//! `import feasible`: the Python package of the `feasible` library (PyO3, numpy).
//!
//! The module mirrors the command line's nouns and verbs — [`mesh::Mesh`], [`problem::Problem`]
//! with `prune`, `analyze`, `explore`, `check`, `plan`, and [`problem::run`] — on the library's
//! own functions (the ones the CLI calls), so a result from Python equals the CLI's on the same
//! problem file. Every array crossing the boundary is a numpy array; long calls release the
//! GIL and check Python's signals between steps ([`watch`]), so Ctrl-C raises
//! `KeyboardInterrupt` within one step. Library errors become the exceptions of [`errors`].

mod arrays;
mod errors;
mod mesh;
mod problem;
mod results;
mod watch;

use pyo3::prelude::*;

/// The extension module `feasible._feasible`; `feasible/__init__.py` re-exports it.
#[pymodule]
fn _feasible(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<mesh::Mesh>()?;
    m.add_class::<problem::Problem>()?;
    m.add_class::<results::Grid>()?;
    m.add_class::<results::Voxels>()?;
    m.add_class::<results::Maximal>()?;
    m.add_class::<results::Analysis>()?;
    m.add_class::<results::Front>()?;
    m.add_class::<results::Design>()?;
    m.add_function(wrap_pyfunction!(problem::run, m)?)?;
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
