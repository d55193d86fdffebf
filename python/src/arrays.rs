//! numpy arrays to and from the engine's images (file order: first index fastest).

use glyphmarch::scene::field::Affine;
use numpy::ndarray::{Array, IxDyn, ShapeBuilder};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::{exception, input_error};

/// An array's shape and its values in file order (the first index fastest), as the engine's
/// images hold them: the transposed view iterated in its logical order.
pub(crate) fn fortran<T: numpy::Element + Copy>(
    a: &PyReadonlyArrayDyn<'_, T>,
) -> (Vec<usize>, Vec<T>) {
    let view = a.as_array();
    (view.shape().to_vec(), view.t().iter().copied().collect())
}

/// Values in file order (the first index fastest) as a C-ordered numpy array of `shape`.
pub(crate) fn numpy_from_fortran<'py, T: numpy::Element + Clone>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<T>,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let array = Array::from_shape_vec(IxDyn(shape).f(), data)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))?;
    Ok(array.as_standard_layout().into_owned().into_pyarray(py))
}

/// A 4×4 affine from a float64 array.
pub(crate) fn affine_of(
    py: Python<'_>,
    a: &PyReadonlyArrayDyn<'_, f64>,
    name: &str,
) -> PyResult<Affine> {
    if a.shape() != [4, 4] {
        return Err(input_error(
            py,
            format!(
                "{name} must be a 4×4 voxel-to-world matrix (nibabel's img.affine); got shape \
                 {:?}",
                a.shape()
            ),
        ));
    }
    let v = a.as_array();
    let rows: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| v[[r, c]]));
    Affine::from_rows(rows).map_err(|m| input_error(py, format!("{name}: {m}")))
}
