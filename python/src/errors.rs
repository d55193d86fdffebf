//! The package's exceptions (`glyphmarch._errors`) from engine errors and argument checks.

use glyphmarch::Error;
use pyo3::prelude::*;
use pyo3::types::PyType;

/// An instance of `glyphmarch._errors.<class>` carrying `message`.
pub(crate) fn exception(py: Python<'_>, class: &str, message: String) -> PyErr {
    let class = py
        .import("glyphmarch._errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
    match class {
        Ok(class) => PyErr::from_type(class, message),
        // The package is incomplete (the module imported alone): still an error with the message.
        Err(_) => pyo3::exceptions::PyRuntimeError::new_err(message),
    }
}

/// A bad argument: `glyphmarch.InputError` (a `ValueError`).
pub(crate) fn input_error(py: Python<'_>, message: impl Into<String>) -> PyErr {
    exception(py, "InputError", message.into())
}

/// An engine error as the package's exception: bad input (`InputError`, a `ValueError`), a file
/// that cannot be read or written (`FileError`, an `OSError`), or the device, driver or
/// environment (`DeviceError`, a `RuntimeError`); the message is the engine's.
pub(crate) fn engine_error(py: Python<'_>, e: Error) -> PyErr {
    let class = match &e {
        Error::Scene(_) | Error::Input { .. } | Error::Usage(_) | Error::Invalid(_) => "InputError",
        Error::Io { .. } => "FileError",
        _ => "DeviceError",
    };
    exception(py, class, e.to_string())
}
