//! The package's exceptions and the mapping of library errors onto them.
//!
//! `feasible.Error` is [`feasible::Error`]: a bad problem, key or value (`Format`, `Invalid`)
//! is a `ProblemError` (a `ValueError`), `Infeasible` an `InfeasibleError`, `Numerical` a
//! `NumericalError` (an `ArithmeticError`), `Io` an `OSError` (`FileNotFoundError` when the
//! file is missing, as Python's own `open`), and `Cancelled` the `KeyboardInterrupt` (or the
//! progress callback's exception) that stopped the call. The message is the CLI's.

use pyo3::exceptions::{
    PyArithmeticError, PyException, PyFileNotFoundError, PyIsADirectoryError, PyKeyboardInterrupt,
    PyOSError, PyPermissionError, PyValueError,
};
use pyo3::prelude::*;

pyo3::create_exception!(
    feasible,
    ProblemError,
    PyValueError,
    "A problem, file or value is invalid: the message names the file, the key and the fix."
);
pyo3::create_exception!(
    feasible,
    InfeasibleError,
    PyException,
    "The input is valid but has no solution (a constraint removes a preserved cell, no design meets the limits)."
);
pyo3::create_exception!(
    feasible,
    NumericalError,
    PyArithmeticError,
    "A numerical method failed (no convergence, breakdown, an analysis that does not describe the part)."
);

/// Add the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ProblemError", py.get_type::<ProblemError>())?;
    m.add("InfeasibleError", py.get_type::<InfeasibleError>())?;
    m.add("NumericalError", py.get_type::<NumericalError>())?;
    Ok(())
}

/// The Python exception of a library error (`message`: its full text).
pub fn from_error(e: &feasible::Error, message: String) -> PyErr {
    use feasible::Error as E;
    match e {
        E::Io { source, .. } => match source.kind() {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(message),
            std::io::ErrorKind::IsADirectory => PyIsADirectoryError::new_err(message),
            _ => PyOSError::new_err(message),
        },
        E::Format { .. } | E::Invalid(_) => ProblemError::new_err(message),
        E::Infeasible(_) => InfeasibleError::new_err(message),
        E::Numerical(_) => NumericalError::new_err(message),
        E::Cancelled => PyKeyboardInterrupt::new_err(message),
    }
}

/// A library error as a Python exception.
pub fn py_err(e: feasible::Error) -> PyErr {
    let message = e.to_string();
    from_error(&e, message)
}

/// An error of the CLI's glue (`anyhow`, with the file as context) as a Python exception:
/// the class of the library error inside, the message of the whole chain (as the CLI prints
/// it); an error with no library error inside (e.g. a folder that cannot be created) is an
/// `OSError` when an I/O error is inside, else a `ProblemError`.
pub fn py_anyhow(e: anyhow::Error) -> PyErr {
    let message = feasible::cli::error_chain(&e);
    if let Some(inner) = e.downcast_ref::<feasible::Error>() {
        return from_error(inner, message);
    }
    if e.chain()
        .any(|c| c.downcast_ref::<std::io::Error>().is_some())
    {
        return PyOSError::new_err(message);
    }
    ProblemError::new_err(message)
}
