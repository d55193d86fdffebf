//! `bench`: the paper's experiment (`glyphmarch bench`), its summary as JSON.

use std::path::PathBuf;

use glyphmarch::bench::{BarProgress, BenchConfig};
use glyphmarch::render::Culling;
use glyphmarch::scene::Projection;
use glyphmarch::{Error, Method, Scene};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::context::{context, validated};
use crate::errors::{engine_error, exception, input_error};
use crate::field::field_of;

/// Runs the bench (the paper's experiment) and returns summary.json's contents; see
/// `glyphmarch.bench`.
#[pyfunction]
#[pyo3(name = "bench", signature = (methods, counts, seconds, frames, warmup_frames, size, seed, rounds, cull, projection, scene, field, out, progress, device))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_bench<'py>(
    py: Python<'py>,
    methods: String,
    counts: Vec<usize>,
    seconds: f64,
    frames: Option<u32>,
    warmup_frames: u32,
    size: (i64, i64),
    seed: u64,
    rounds: u32,
    cull: String,
    projection: Option<String>,
    scene: Option<PathBuf>,
    field: Option<&Bound<'py, PyDict>>,
    out: Option<PathBuf>,
    progress: bool,
    device: Option<String>,
) -> PyResult<String> {
    let methods = Method::parse_list(&methods).map_err(|e| engine_error(py, e))?;
    let cull = Culling::parse(&cull).ok_or_else(|| {
        input_error(
            py,
            format!("cull {cull:?}: expected none, frustum or occlusion"),
        )
    })?;
    let size = match (u32::try_from(size.0), u32::try_from(size.1)) {
        (Ok(w), Ok(h)) if (1..=65_536).contains(&w) && (1..=65_536).contains(&h) => (w, h),
        _ => {
            return Err(input_error(
                py,
                format!(
                    "size ({}, {}): each side must be in 1..=65536 pixels",
                    size.0, size.1
                ),
            ))
        }
    };
    let projection: Option<Projection> = projection
        .map(|p| p.parse())
        .transpose()
        .map_err(|e| engine_error(py, e))?;
    let field = field.map(field_of).transpose()?;
    let summary = py.detach(move || -> Result<_, Error> {
        let mut scene = match (scene, field) {
            (Some(_), Some(_)) => {
                return Err(Error::Usage(
                    "bench: give a scene file or a tensor field, not both".into(),
                ))
            }
            (Some(path), None) => Some((path.display().to_string(), Scene::load(&path)?)),
            (None, Some((spec, arrays))) => Some((
                "arrays".to_string(),
                Scene::from_tensor_arrays(&spec, arrays, "glyphmarch.bench")?,
            )),
            (None, None) => None,
        };
        if let (Some((_, s)), Some(p)) = (&mut scene, projection) {
            s.set_projection(p);
        }
        let config = BenchConfig {
            methods,
            counts,
            seconds,
            warmup_frames,
            size,
            scene,
            seed,
            rounds,
            progress,
            frames_per_cell: frames,
            cull,
            projection,
            ..Default::default()
        };
        // Every number in range before a device is opened or anything allocated.
        config.validate()?;
        let ctx = context(device.as_deref())?;
        validated(&ctx, || {
            let mut bar = BarProgress::new(config.progress);
            let (summary, frames) = glyphmarch::bench::run(&ctx, &config, &mut bar)?;
            if let Some(dir) = &out {
                glyphmarch::bench::report::write_all(dir, &summary, &frames)?;
            }
            Ok(summary)
        })
    });
    let summary = summary.map_err(|e| engine_error(py, e))?;
    serde_json::to_string(&summary)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))
}
