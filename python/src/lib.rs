//! `glyphmarch._native`: the engine behind the Python package (README, "Python").
//!
//! `glyphmarch/__init__.py` is the public interface: it converts what it is given into numpy
//! arrays of the types these functions take (float64; float32 for a DWI, as `glyphmarch fit`
//! keeps one) and the tensor-field options into the command line's spellings (`"z:15"`,
//! `"max:0.8"`). Here the arrays are copied into the engine's image type in file order (first
//! index fastest) and run through the same engine code as the command line — tensor fields
//! through `scene::field::load_arrays` (the checks, per-voxel policy, placement and report of a
//! field read from files), fits through `fit::fit_arrays` — with the GIL released. Engine
//! errors become the package's exceptions (`glyphmarch._errors`) carrying the engine's
//! message; nothing here panics on bad input.

// No unsafe code of its own: the only unsafe is what PyO3's macros generate (which allow it
// themselves) and what the engine's Vulkan layer holds.
#![deny(unsafe_code)]

mod arrays;
mod bench;
mod context;
mod devices;
mod errors;
mod field;
mod fit;
mod render;

use glyphmarch::scene::field::{DEFAULT_BACKGROUND_FLOOR, DEFAULT_ISOTROPIC_FA};
use glyphmarch::scene::view::VIEW_FOV_DEG;
use glyphmarch::scene::DEFAULT_SIZE;
use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(render::render, m)?)?;
    m.add_function(wrap_pyfunction!(render::info, m)?)?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(bench::run_bench, m)?)?;
    m.add_function(wrap_pyfunction!(devices::device_info, m)?)?;
    m.add_function(wrap_pyfunction!(devices::devices, m)?)?;
    // Defaults from the engine, the one place they are written (the command line's too).
    m.add("DEFAULT_SIZE", DEFAULT_SIZE)?;
    m.add("BENCH_METHODS", glyphmarch::bench::runner::DEFAULT_METHODS)?;
    m.add(
        "BENCH_COUNTS",
        glyphmarch::bench::runner::DEFAULT_COUNTS.to_vec(),
    )?;
    m.add("BENCH_SECONDS", glyphmarch::bench::runner::DEFAULT_SECONDS)?;
    m.add(
        "BENCH_WARMUP_FRAMES",
        glyphmarch::bench::runner::DEFAULT_WARMUP_FRAMES,
    )?;
    m.add("BENCH_SIZE", glyphmarch::bench::runner::DEFAULT_SIZE)?;
    m.add("BENCH_SEED", glyphmarch::bench::runner::DEFAULT_SEED)?;
    m.add("BENCH_ROUNDS", glyphmarch::bench::runner::DEFAULT_ROUNDS)?;
    m.add("DEFAULT_BACKGROUND_FLOOR", DEFAULT_BACKGROUND_FLOOR)?;
    m.add("DEFAULT_ISOTROPIC_FA", DEFAULT_ISOTROPIC_FA)?;
    m.add("VIEW_FOV_DEG", VIEW_FOV_DEG)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
