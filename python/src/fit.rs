//! `fit`: the tensor fit of a DWI held in numpy arrays (`glyphmarch fit`'s numbers).

use glyphmarch::fit::{FitArrays, Sigma};
use numpy::{PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::arrays::{fortran, numpy_from_fortran};
use crate::errors::{engine_error, exception, input_error};

/// Fitted images and the summary JSON.
type FitOut<'py> = (
    Bound<'py, PyArrayDyn<f32>>,
    Bound<'py, PyArrayDyn<f32>>,
    Bound<'py, PyArrayDyn<f32>>,
    Bound<'py, PyArrayDyn<f32>>,
    String,
);

/// Fits tensors and cone angles to a DWI held in numpy arrays; see `glyphmarch.fit`. Returns
/// evals, evecs, FA, cone angles and the summary JSON.
#[pyfunction]
#[pyo3(signature = (dwi, bvals, bvecs, mask, sigma, sigma_from_b0, confidence))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn fit<'py>(
    py: Python<'py>,
    dwi: PyReadonlyArrayDyn<'py, f32>,
    bvals: PyReadonlyArrayDyn<'py, f64>,
    bvecs: PyReadonlyArrayDyn<'py, f64>,
    mask: Option<PyReadonlyArrayDyn<'py, f64>>,
    sigma: Option<f64>,
    sigma_from_b0: bool,
    confidence: f64,
) -> PyResult<FitOut<'py>> {
    let sigma = match (sigma, sigma_from_b0) {
        (Some(_), true) => return Err(input_error(py, "give sigma or sigma_from_b0, not both")),
        (Some(s), false) => Sigma::Given(s),
        (None, true) => Sigma::FromB0,
        (None, false) => Sigma::FromResiduals,
    };
    if bvecs.ndim() != 2 {
        return Err(input_error(
            py,
            format!(
                "bvecs must be 2-D: 3 rows of N values (FSL's layout) or N rows of 3; got shape \
                 {:?}",
                bvecs.shape()
            ),
        ));
    }
    // The b-values in reading order (a file's may be one row or one column); the b-vectors as
    // the rows a .bvec file holds.
    let bvals: Vec<f64> = bvals.as_array().iter().copied().collect();
    let bvecs: Vec<Vec<f64>> = bvecs
        .as_array()
        .outer_iter()
        .map(|row| row.iter().copied().collect())
        .collect();
    let (dims, data) = fortran(&dwi);
    let dwi = glyphmarch::fit::volume::Image::from_array("dwi", &dims, data)
        .map_err(|e| engine_error(py, e))?;
    let mask = match mask {
        Some(m) => {
            let (dims, data) = fortran(&m);
            // f32, as `fit` keeps a mask read from a file.
            let data = data.into_iter().map(|v| v as f32).collect();
            Some(
                glyphmarch::fit::volume::Image::from_array("mask", &dims, data)
                    .map_err(|e| engine_error(py, e))?,
            )
        }
        None => None,
    };
    let input = FitArrays {
        dwi,
        bvals,
        bvecs,
        mask,
        sigma,
        confidence,
    };
    let out = py
        .detach(move || glyphmarch::fit::fit_arrays(input))
        .map_err(|e| engine_error(py, e))?;
    let [x, y, z] = out.dims;
    let summary = serde_json::to_string(&out.summary)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))?;
    Ok((
        numpy_from_fortran(py, &[x, y, z, 3], out.evals)?,
        numpy_from_fortran(py, &[x, y, z, 3, 3], out.evecs)?,
        numpy_from_fortran(py, &[x, y, z], out.fa)?,
        numpy_from_fortran(py, &[x, y, z], out.cone_deg)?,
        summary,
    ))
}
