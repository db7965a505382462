//! numpy arrays (or anything numpy converts: lists, scalars) in, nalgebra out, and back.

use nalgebra::{DMatrix, DVector};
use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyArrayMethods};
use pyo3::prelude::*;

use crate::errors::invalid;

/// An array's shape and its values in row-major (C) order.
pub(crate) fn values(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<f64>)> {
    // numpy would cast complex values to real ones, silently dropping the imaginary part
    let complex: bool = obj
        .py()
        .import("numpy")?
        .getattr("iscomplexobj")?
        .call1((obj,))?
        .extract()?;
    if complex {
        return Err(invalid(
            name,
            "complex values: steer takes real numbers (the imaginary part would be dropped)",
        ));
    }
    let array: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj
        .extract()
        .map_err(|e| invalid(name, format!("not an array of numbers ({e})")))?;
    let view = array.as_array();
    Ok((view.shape().to_vec(), view.iter().copied().collect()))
}

/// A `rows × cols` matrix; a scalar is accepted for `1 × 1`. Values must be finite.
pub(crate) fn matrix(
    name: &str,
    obj: &Bound<'_, PyAny>,
    rows: usize,
    cols: usize,
) -> PyResult<DMatrix<f64>> {
    let (shape, data) = values(name, obj)?;
    let fits = shape == [rows, cols] || (rows * cols == 1 && shape.iter().product::<usize>() == 1);
    if !fits {
        return Err(invalid(
            name,
            format!("shape {shape:?}, expected ({rows}, {cols})"),
        ));
    }
    finite(name, &data)?;
    Ok(DMatrix::from_row_slice(rows, cols, &data))
}

/// A square matrix whose size is taken from the array.
pub(crate) fn square(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<DMatrix<f64>> {
    let (shape, _) = values(name, obj)?;
    match shape.as_slice() {
        [n, m] if n == m && *n > 0 => matrix(name, obj, *n, *n),
        [] => matrix(name, obj, 1, 1),
        _ => Err(invalid(
            name,
            format!("shape {shape:?}, expected a square matrix"),
        )),
    }
}

/// A vector of length `n` (a scalar for `n = 1`). Values must be finite.
pub(crate) fn vector(name: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<DVector<f64>> {
    let (shape, data) = values(name, obj)?;
    if data.len() != n || shape.len() > 1 {
        return Err(invalid(name, format!("shape {shape:?}, expected ({n},)")));
    }
    finite(name, &data)?;
    Ok(DVector::from_vec(data))
}

/// A state vector given as `(n,)`, filterpy's column `(n, 1)` or a scalar; with `n`, its length
/// is checked. Values must be finite.
pub(crate) fn state(
    name: &str,
    obj: &Bound<'_, PyAny>,
    n: Option<usize>,
) -> PyResult<DVector<f64>> {
    let (shape, data) = values(name, obj)?;
    let column = matches!(shape.as_slice(), [] | [_] | [_, 1]);
    if !column || n.is_some_and(|n| n != data.len()) {
        let want = n.map_or_else(|| "n".to_string(), |n| n.to_string());
        return Err(invalid(
            name,
            format!("shape {shape:?}, expected ({want},) or ({want}, 1)"),
        ));
    }
    finite(name, &data)?;
    Ok(DVector::from_vec(data))
}

/// Rows of width `width` (a 1-D array is a column when `width = 1`), with at least `min_rows`;
/// values are returned as read (NaN kept for the caller to interpret).
pub(crate) fn rows(
    name: &str,
    obj: &Bound<'_, PyAny>,
    width: usize,
    min_rows: usize,
) -> PyResult<Vec<Vec<f64>>> {
    let (shape, data) = values(name, obj)?;
    let n = match shape.as_slice() {
        [n, w] if *w == width => *n,
        [n] if width == 1 => *n,
        _ => {
            return Err(invalid(
                name,
                format!("shape {shape:?}, expected (T, {width})"),
            ));
        }
    };
    if n < min_rows {
        return Err(invalid(
            name,
            format!("{n} rows, at least {min_rows} needed"),
        ));
    }
    Ok(data.chunks(width.max(1)).map(<[f64]>::to_vec).collect())
}

/// Observation rows of width `width` (at least one): a row with a NaN is missing (`None`), an
/// infinite value is refused.
pub(crate) fn observed_rows(
    name: &str,
    obj: &Bound<'_, PyAny>,
    width: usize,
) -> PyResult<Vec<Option<DVector<f64>>>> {
    rows(name, obj, width, 1)?
        .into_iter()
        .enumerate()
        .map(|(k, y)| {
            if y.iter().any(|v| v.is_nan()) {
                Ok(None)
            } else if y.iter().any(|v| v.is_infinite()) {
                Err(invalid(
                    name,
                    format!("row {k} has an infinite value (NaN marks a missing one)"),
                ))
            } else {
                Ok(Some(DVector::from_vec(y)))
            }
        })
        .collect()
}

fn finite(name: &str, data: &[f64]) -> PyResult<()> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(invalid(
            name,
            format!("value {} (at flat index {i}) is not finite", data[i]),
        )),
        None => Ok(()),
    }
}

/// A new numpy array of `shape` from row-major values.
pub(crate) fn array<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data)
        .reshape(shape.to_vec())?
        .into_any())
}

/// A matrix as a 2-D numpy array.
pub(crate) fn matrix_out<'py>(py: Python<'py>, m: &DMatrix<f64>) -> PyResult<Bound<'py, PyAny>> {
    let data: Vec<f64> = m.transpose().iter().copied().collect();
    array(py, data, &[m.nrows(), m.ncols()])
}

/// A vector as a 1-D numpy array.
pub(crate) fn vector_out<'py>(py: Python<'py>, v: &DVector<f64>) -> PyResult<Bound<'py, PyAny>> {
    array(py, v.iter().copied().collect(), &[v.len()])
}
