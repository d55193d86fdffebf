//! A tensor field given as a dict of numpy arrays and options: the engine's
//! `TensorFieldSpec` and `FieldArrays`.

use std::str::FromStr;

use glyphmarch::scene::field::{
    Affine, FieldArrays, TensorArrays, TensorFieldSpec, Volume, DEFAULT_BACKGROUND_FLOOR,
    DEFAULT_ISOTROPIC_FA,
};
use numpy::PyReadonlyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{affine_of, fortran};
use crate::errors::{engine_error, input_error};

/// The keys `glyphmarch/__init__.py` puts in a field dictionary: the arrays, their affines, and
/// the `tensor_field` entry's options in the command line's spellings.
const FIELD_KEYS: [&str; 22] = [
    "evals",
    "evecs",
    "tensor",
    "affine",
    "mask",
    "cones",
    "underlay",
    "underlay_affine",
    "order",
    "slice",
    "extent",
    "scale",
    "negative",
    "negative_color",
    "background_floor",
    "isotropic_fa",
    "isotropic_color",
    "fa_threshold",
    "frame",
    "min_ratio",
    "cone_color",
    "underlay_window",
];

/// `d[key]` extracted as `T`; `None` when missing or `None`.
fn get<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Option<T>> {
    match d.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => v.extract::<T>().map(Some).map_err(|e| {
            let e: PyErr = e.into();
            input_error(d.py(), format!("{key}: {e}"))
        }),
    }
}

/// `d[key]` parsed with the command line's parser of that option (`"z:15"`, `"max:0.8"`, …).
fn parsed<'py, T: FromStr<Err = String>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Option<T>> {
    match get::<String>(d, key)? {
        None => Ok(None),
        Some(s) => s.parse().map(Some).map_err(|m| input_error(d.py(), m)),
    }
}

/// The `tensor_field` entry and the arrays a field dictionary describes.
pub(crate) fn field_of(d: &Bound<'_, PyDict>) -> PyResult<(TensorFieldSpec, FieldArrays)> {
    let py = d.py();
    for key in d.keys() {
        let key: String = key.extract()?;
        if !FIELD_KEYS.contains(&key.as_str()) {
            return Err(input_error(
                py,
                format!("unknown tensor-field option {key:?}"),
            ));
        }
    }
    let affine = match get::<PyReadonlyArrayDyn<f64>>(d, "affine")? {
        Some(a) => Some(affine_of(py, &a, "affine")?),
        None => None,
    };
    let underlay_affine = match get::<PyReadonlyArrayDyn<f64>>(d, "underlay_affine")? {
        Some(a) => Some(affine_of(py, &a, "underlay_affine")?),
        None => affine,
    };
    let volume = |key: &str, affine: Option<Affine>| -> PyResult<Option<Volume>> {
        let Some(a) = get::<PyReadonlyArrayDyn<f64>>(d, key)? else {
            return Ok(None);
        };
        let (dims, data) = fortran(&a);
        Volume::from_array(key, &dims, data, affine)
            .map(Some)
            .map_err(|e| engine_error(py, e))
    };
    let data = match (
        volume("evals", affine)?,
        volume("evecs", affine)?,
        volume("tensor", affine)?,
    ) {
        (Some(evals), Some(evecs), None) => TensorArrays::Eigen { evals, evecs },
        (None, None, Some(tensor)) => TensorArrays::Tensor { tensor },
        _ => {
            return Err(input_error(
                py,
                "give evals and evecs, or tensor (with order)",
            ))
        }
    };
    let arrays = FieldArrays {
        data,
        mask: volume("mask", affine)?,
        cones: volume("cones", affine)?,
        underlay: volume("underlay", underlay_affine)?,
    };
    let defaults = TensorFieldSpec::default();
    let spec = TensorFieldSpec {
        order: parsed(d, "order")?,
        fa_threshold: get(d, "fa_threshold")?,
        slice: parsed(d, "slice")?,
        extent: parsed(d, "extent")?,
        scale: parsed(d, "scale")?.unwrap_or(defaults.scale),
        negative: parsed(d, "negative")?.unwrap_or(defaults.negative),
        negative_color: get(d, "negative_color")?.unwrap_or(defaults.negative_color),
        background_floor: get(d, "background_floor")?.unwrap_or(DEFAULT_BACKGROUND_FLOOR),
        isotropic_fa: get(d, "isotropic_fa")?.unwrap_or(DEFAULT_ISOTROPIC_FA),
        isotropic_color: get(d, "isotropic_color")?,
        frame: parsed(d, "frame")?.unwrap_or(defaults.frame),
        min_ratio: get(d, "min_ratio")?,
        cone_color: get(d, "cone_color")?,
        underlay_window: get(d, "underlay_window")?,
        ..defaults
    };
    Ok((spec, arrays))
}
