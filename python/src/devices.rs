//! `device_info` and `devices`: the Vulkan devices, as JSON.

use glyphmarch::Context;
use pyo3::prelude::*;

use crate::context::context;
use crate::errors::{engine_error, exception};

/// The device a call with this `device` filter renders on, as result files record it (JSON).
#[pyfunction]
#[pyo3(signature = (device))]
pub(crate) fn device_info(py: Python<'_>, device: Option<String>) -> PyResult<String> {
    let ctx = py
        .detach(move || context(device.as_deref()))
        .map_err(|e| engine_error(py, e))?;
    serde_json::to_string(&ctx.info)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))
}

/// Every Vulkan device the loader reports, as `glyphmarch --list-devices` prints them (JSON).
#[pyfunction]
pub(crate) fn devices(py: Python<'_>) -> PyResult<String> {
    let list = py
        .detach(Context::list_devices)
        .map_err(|e| engine_error(py, e))?;
    serde_json::to_string(&list)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))
}
