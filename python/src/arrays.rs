//! numpy arguments and results: dtype and shape checks, grid arrays in (x, y, z) axis order.
//!
//! Inputs go through `numpy.asarray`, so lists and any array-like work; a dtype that is not
//! real (strings, objects, complex, bool for coordinates) is a `TypeError`, a wrong shape a
//! `ValueError`, both naming the argument. Grid arrays (occupancy, density) have shape
//! `(nx, ny, nz)` and are indexed `[i, j, k]` along x, y, z: the library's cell order
//! `i + nx (j + ny k)` is numpy's Fortran order, so results are views of one copy.

use glam::DVec3;
use numpy::{PyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// `obj` as a contiguous numpy array of `dtype` after checking that its dtype kind is one of
/// `kinds` (numpy's letters: `f` float, `i`/`u` integers, `b` bool).
fn coerce<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    kinds: &str,
    dtype: &str,
    what: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj,))?;
    let dt = arr.getattr("dtype")?;
    let kind: String = dt.getattr("kind")?.extract()?;
    if !kinds.contains(kind.as_str()) {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected {what}, got an array of dtype {}",
            dt.str()?
        )));
    }
    np.call_method1("ascontiguousarray", (arr, dtype))
}

/// An `(n, 3)` array of real coordinates as points (`name` in errors).
pub fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<DVec3>> {
    let arr = coerce(
        obj,
        name,
        "fiu",
        "float64",
        "real coordinates (float or int)",
    )?;
    let arr: PyReadonlyArrayDyn<'_, f64> = arr.extract()?;
    let shape = arr.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (n, 3) (one x, y, z row per point), got {shape:?}"
        )));
    }
    let flat = arr
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(flat
        .chunks_exact(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect())
}

/// An `(m, 3)` array of vertex indices below `vertices` as triangles.
pub fn triangles(obj: &Bound<'_, PyAny>, vertices: usize) -> PyResult<Vec<[u32; 3]>> {
    let arr = coerce(obj, "triangles", "iu", "int64", "integer vertex indices")?;
    let arr: PyReadonlyArrayDyn<'_, i64> = arr.extract()?;
    let shape = arr.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "triangles: expected shape (m, 3) (three vertex indices per triangle), got {shape:?}"
        )));
    }
    let flat = arr
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    // One pass for the check, one for the copy: no per-index branch on the way.
    let n = vertices as i64;
    if let Some(pos) = flat.iter().position(|&v| v < 0 || v >= n) {
        let t = pos / 3;
        return Err(PyValueError::new_err(format!(
            "triangles[{t}] = {:?}: vertex index {} is outside 0..{vertices} (the vertices' rows)",
            &flat[3 * t..3 * t + 3],
            flat[pos]
        )));
    }
    Ok(flat
        .chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect())
}

/// A design array on a grid of `dims` cells: bool, or real values (>= 0.5 is solid), of shape
/// `(nx, ny, nz)` (`(nx, ny)` for one layer), indexed `[i, j, k]`; cells in the library order.
pub fn grid_cells(obj: &Bound<'_, PyAny>, name: &str, dims: [usize; 3]) -> PyResult<Vec<bool>> {
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj,))?;
    let dt = arr.getattr("dtype")?;
    let kind: String = dt.getattr("kind")?.extract()?;
    if !"biuf".contains(kind.as_str()) {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a bool or real array (>= 0.5 is solid), got an array of dtype {}",
            dt.str()?
        )));
    }
    let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
    let ok = shape == dims || (dims[2] == 1 && shape == dims[..2]);
    if !ok {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {:?} (nx, ny, nz: the problem's grid, indexed [i, j, k]), got {shape:?}",
            (dims[0], dims[1], dims[2])
        )));
    }
    // Fortran order is the library's cell order.
    let flat = np.call_method1("ravel", (arr, "F"))?;
    let flat = np.call_method1("ascontiguousarray", (flat, "float64"))?;
    let flat: PyReadonlyArrayDyn<'_, f64> = flat.extract()?;
    let values = flat
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: cell {i} (Fortran order) is {}, not a finite value",
            values[i]
        )));
    }
    Ok(values.iter().map(|&v| v >= 0.5).collect())
}

/// A vector of per-cell values as a `(nx, ny, nz)` array indexed `[i, j, k]` (Fortran order).
pub fn grid_array<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    dims: [usize; 3],
) -> PyResult<Bound<'py, PyAny>> {
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("order", "F")?;
    PyArray1::from_vec(py, values).call_method(
        "reshape",
        ((dims[0], dims[1], dims[2]),),
        Some(&kwargs),
    )
}

/// A vector of `n * width` values as an `(n, width)` array (C order).
pub fn rows<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    width: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let n = values.len() / width.max(1);
    PyArray1::from_vec(py, values).call_method1("reshape", ((n, width),))
}
