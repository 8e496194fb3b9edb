//! Long calls without the GIL: progress callbacks and Ctrl-C between the library's steps.
//!
//! A long call runs inside `py.detach` (the GIL released, so other Python threads run). The
//! library calls back between steps (each pruned constraint, each fixed-point iteration of the
//! trace, [`feasible::cancel`]); the callback re-attaches, runs Python's signal handlers
//! (`PyErr_CheckSignals`: Ctrl-C's handler raises `KeyboardInterrupt`) and the user's progress
//! callable with `(phase, fraction)`. Any exception there stops the call at that step; the call
//! then raises that exception and returns nothing (no partial result, nothing written).
//!
//! Invariant: the exception that stopped a call is the one raised; a call that was not stopped
//! raises the library's error, if any.

use std::ops::ControlFlow;

use pyo3::prelude::*;

/// The state of one long call: the user's progress callable and the exception that stopped it.
pub struct Watch {
    progress: Option<Py<PyAny>>,
    stopped: Option<PyErr>,
}

impl Watch {
    /// A watch calling `progress(phase, fraction)` at every step (none: signals only).
    pub fn new(progress: Option<Py<PyAny>>) -> Watch {
        Watch {
            progress,
            stopped: None,
        }
    }

    /// One step of `phase`, `fraction` done (in [0, 1]): run the signal handlers and the
    /// progress callable; `Break` when either raised (the exception is kept).
    pub fn step(&mut self, phase: &str, fraction: f64) -> ControlFlow<()> {
        if self.stopped.is_some() {
            return ControlFlow::Break(());
        }
        Python::attach(|py| {
            let outcome = py.check_signals().and_then(|()| match &self.progress {
                Some(f) => f.call1(py, (phase, fraction)).map(drop),
                None => Ok(()),
            });
            match outcome {
                Ok(()) => ControlFlow::Continue(()),
                Err(e) => {
                    self.stopped = Some(e);
                    ControlFlow::Break(())
                }
            }
        })
    }

    /// The end of `phase`: the progress callable sees fraction 1; its exception (or a pending
    /// Ctrl-C) is raised.
    pub fn done(&mut self, phase: &str) -> PyResult<()> {
        match self.step(phase, 1.0) {
            ControlFlow::Continue(()) => Ok(()),
            ControlFlow::Break(()) => Err(self
                .take()
                .unwrap_or_else(|| pyo3::exceptions::PyKeyboardInterrupt::new_err(""))),
        }
    }

    /// The exception of a stopped call, if it was stopped.
    pub fn take(&mut self) -> Option<PyErr> {
        self.stopped.take()
    }

    /// Map a library result: the exception that stopped the call, else the library's error.
    pub fn finish<T>(&mut self, r: feasible::Result<T>) -> PyResult<T> {
        match r {
            Ok(v) => Ok(v),
            Err(e) => Err(self.take().unwrap_or_else(|| crate::errors::py_err(e))),
        }
    }

    /// As [`Watch::finish`] for the CLI glue's errors.
    pub fn finish_anyhow<T>(&mut self, r: anyhow::Result<T>) -> PyResult<T> {
        match r {
            Ok(v) => Ok(v),
            Err(e) => Err(self.take().unwrap_or_else(|| crate::errors::py_anyhow(e))),
        }
    }
}
