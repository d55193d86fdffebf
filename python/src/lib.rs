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

use std::path::PathBuf;
use std::str::FromStr;
use std::sync::{Arc, Mutex};

use glam::DVec3;
use glyphmarch::bench::{BarProgress, BenchConfig};
use glyphmarch::fit::{FitArrays, Sigma};
use glyphmarch::render::Culling;
use glyphmarch::scene::field::{
    Affine, FieldArrays, TensorArrays, TensorFieldSpec, Volume, DEFAULT_BACKGROUND_FLOOR,
    DEFAULT_ISOTROPIC_FA,
};
use glyphmarch::scene::info::SceneInfo;
use glyphmarch::scene::view::VIEW_FOV_DEG;
use glyphmarch::scene::{AnatomicalView, Camera, Projection, DEFAULT_SIZE};
use glyphmarch::{Context, ContextOptions, Error, Method, Renderer, Scene};
use numpy::ndarray::{Array, IxDyn, ShapeBuilder};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyType};

// ---------------------------------------------------------------------------------------------
// The Vulkan context
// ---------------------------------------------------------------------------------------------

/// A context made for a (device filter, validation) pair.
struct ContextEntry {
    device: Option<String>,
    validation: bool,
    ctx: Arc<Context>,
}

/// The Vulkan contexts made so far, one per (device filter, validation): made by the first call
/// that needs one (loading the Vulkan loader and driver and making a device takes a good part of
/// a small render on lavapipe) and reused by every later call.
///
/// They are leaked on purpose: a static is never dropped, so a context lives until the process
/// exits, and the operating system takes the device down with it. Destroying it from an
/// `atexit` hook instead would run while the interpreter finalizes, possibly after the driver's
/// own exit handlers (Mesa's) and with its worker threads stopping — an ordering no Vulkan
/// driver promises to survive — for no gain, since nothing is left to flush.
static CONTEXTS: Mutex<Vec<ContextEntry>> = Mutex::new(Vec::new());

/// `GLYPHMARCH_VALIDATION` set to 1 or true: the Khronos validation layer watches every call,
/// and any error it reports fails the call (the command line's `--validation`).
fn validation_on() -> bool {
    std::env::var("GLYPHMARCH_VALIDATION").is_ok_and(|v| v == "1" || v == "true")
}

/// The context for `device` (a case-insensitive substring of the device name, as `--device`;
/// `None` picks by type), made on first use.
fn context(device: Option<&str>) -> Result<Arc<Context>, Error> {
    let validation = validation_on();
    // A panic cannot happen while the lock is held (nothing below panics), but a poisoned lock
    // would still hold valid contexts.
    let mut contexts = CONTEXTS.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(e) = contexts
        .iter()
        .find(|e| e.device.as_deref() == device && e.validation == validation)
    {
        return Ok(e.ctx.clone());
    }
    let ctx = Context::new(&ContextOptions {
        device: device.map(str::to_string),
        validation,
        ..Default::default()
    })?;
    contexts.push(ContextEntry {
        device: device.map(str::to_string),
        validation,
        ctx: ctx.clone(),
    });
    Ok(ctx)
}

/// Runs `work` and fails, as the command line does, when the validation layer reported errors
/// on `ctx` meanwhile.
fn validated<T>(ctx: &Context, work: impl FnOnce() -> Result<T, Error>) -> Result<T, Error> {
    let before = ctx.validation().errors();
    let out = work()?;
    let errors = ctx.validation().errors().saturating_sub(before);
    if errors > 0 {
        return Err(Error::Validation(errors));
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// An instance of `glyphmarch._errors.<class>` carrying `message`.
fn exception(py: Python<'_>, class: &str, message: String) -> PyErr {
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
fn input_error(py: Python<'_>, message: impl Into<String>) -> PyErr {
    exception(py, "InputError", message.into())
}

/// An engine error as the package's exception: bad input (`InputError`, a `ValueError`), a file
/// that cannot be read or written (`FileError`, an `OSError`), or the device, driver or
/// environment (`DeviceError`, a `RuntimeError`); the message is the engine's.
fn engine_error(py: Python<'_>, e: Error) -> PyErr {
    let class = match &e {
        Error::Scene(_) | Error::Input { .. } | Error::Usage(_) | Error::Invalid(_) => "InputError",
        Error::Io { .. } => "FileError",
        _ => "DeviceError",
    };
    exception(py, class, e.to_string())
}

// ---------------------------------------------------------------------------------------------
// Arrays
// ---------------------------------------------------------------------------------------------

/// An array's shape and its values in file order (the first index fastest), as the engine's
/// images hold them: the transposed view iterated in its logical order.
fn fortran<T: numpy::Element + Copy>(a: &PyReadonlyArrayDyn<'_, T>) -> (Vec<usize>, Vec<T>) {
    let view = a.as_array();
    (view.shape().to_vec(), view.t().iter().copied().collect())
}

/// Values in file order (the first index fastest) as a C-ordered numpy array of `shape`.
fn numpy_from_fortran<'py, T: numpy::Element + Clone>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<T>,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let array = Array::from_shape_vec(IxDyn(shape).f(), data)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))?;
    Ok(array.as_standard_layout().into_owned().into_pyarray(py))
}

/// A 4×4 affine from a float64 array.
fn affine_of(py: Python<'_>, a: &PyReadonlyArrayDyn<'_, f64>, name: &str) -> PyResult<Affine> {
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

// ---------------------------------------------------------------------------------------------
// Tensor fields
// ---------------------------------------------------------------------------------------------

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
fn field_of(d: &Bound<'_, PyDict>) -> PyResult<(TensorFieldSpec, FieldArrays)> {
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

// ---------------------------------------------------------------------------------------------
// The functions
// ---------------------------------------------------------------------------------------------

/// A camera given as (eye, target, up, vertical field of view in degrees).
type CameraArgs = ([f64; 3], [f64; 3], [f64; 3], f64);

/// Renders a tensor field held in numpy arrays; see `glyphmarch.render`. Returns the (H, W, 3)
/// uint8 image and the field's warnings.
#[pyfunction]
#[pyo3(signature = (field, method, size, view, radiological, camera, projection, background, cull, labels, encoding, device))]
#[allow(clippy::too_many_arguments)]
fn render<'py>(
    py: Python<'py>,
    field: &Bound<'py, PyDict>,
    method: String,
    size: Option<(i64, i64)>,
    view: Option<String>,
    radiological: bool,
    camera: Option<CameraArgs>,
    projection: Option<String>,
    background: Option<[f64; 3]>,
    cull: String,
    labels: bool,
    encoding: String,
    device: Option<String>,
) -> PyResult<(Bound<'py, PyArrayDyn<u8>>, Vec<String>)> {
    // The arguments first, in the command line's order, before any data is looked at.
    let method: Method = method.parse().map_err(|e| engine_error(py, e))?;
    let culling = Culling::parse(&cull).ok_or_else(|| {
        input_error(
            py,
            format!("cull {cull:?}: expected none, frustum or occlusion"),
        )
    })?;
    let view: Option<AnatomicalView> = view
        .map(|v| v.parse())
        .transpose()
        .map_err(|m: String| input_error(py, m))?;
    if radiological && view.is_none() {
        return Err(input_error(
            py,
            "radiological needs a view (axial or coronal)",
        ));
    }
    let camera = match (camera, view) {
        (Some(_), Some(_)) => {
            return Err(input_error(
                py,
                "give a view or a camera, not both (a view places its own camera)",
            ))
        }
        (Some((eye, target, up, fov)), None) => Some(
            Camera::new(
                DVec3::from_array(eye),
                DVec3::from_array(target),
                DVec3::from_array(up),
                fov,
            )
            .map_err(|e| engine_error(py, e))?,
        ),
        (None, _) => None,
    };
    let projection: Option<Projection> = projection
        .map(|p| p.parse())
        .transpose()
        .map_err(|e| engine_error(py, e))?;
    let srgb = match encoding.as_str() {
        "linear" => false,
        "srgb" => true,
        other => {
            return Err(input_error(
                py,
                format!("encoding {other:?}: expected linear or srgb"),
            ))
        }
    };
    let size = match size {
        None => DEFAULT_SIZE,
        Some((w, h)) => match (u32::try_from(w), u32::try_from(h)) {
            (Ok(w), Ok(h)) if (1..=65_536).contains(&w) && (1..=65_536).contains(&h) => (w, h),
            _ => {
                return Err(input_error(
                    py,
                    format!("size ({w}, {h}): each side must be in 1..=65536 pixels"),
                ))
            }
        },
    };
    let background = match background {
        Some(b) if b.iter().all(|x| (0.0..=1.0).contains(x)) => Some(b.map(|x| x as f32)),
        Some(b) => {
            return Err(input_error(
                py,
                format!("background {b:?} must be three numbers in [0, 1]"),
            ))
        }
        None => None,
    };
    let (spec, arrays) = field_of(field)?;
    let rendered = py.detach(move || -> Result<_, Error> {
        let mut scene = Scene::from_tensor_arrays(&spec, arrays, "glyphmarch.render")?;
        if let Some(view) = view {
            scene.set_view(view, radiological, VIEW_FOV_DEG);
        }
        if camera.is_some() {
            scene.camera = camera;
        }
        if let Some(p) = projection {
            scene.set_projection(p);
        }
        if let Some(b) = background {
            scene.background = b;
        }
        let warnings: Vec<String> = scene.warnings().map(str::to_string).collect();
        let ctx = context(device.as_deref())?;
        let image = validated(&ctx, || {
            let mut renderer = Renderer::new(&ctx, &scene, size)?;
            renderer.set_culling(culling)?;
            renderer.set_orientation_labels(labels)?;
            renderer.render(method, &scene.camera_or_default())
        })?;
        let lut = srgb.then(glyphmarch::render::target::srgb_lut);
        let rgb: Vec<u8> = image
            .rgba
            .chunks_exact(4)
            .flat_map(|p| {
                let c = [p[0], p[1], p[2]];
                match &lut {
                    Some(lut) => c.map(|x| lut[x as usize]),
                    None => c,
                }
            })
            .collect();
        Ok((image.width as usize, image.height as usize, rgb, warnings))
    });
    let (w, h, rgb, warnings) = rendered.map_err(|e| engine_error(py, e))?;
    let image = Array::from_shape_vec(IxDyn(&[h, w, 3]), rgb)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))?;
    Ok((image.into_pyarray(py), warnings))
}

/// What a tensor field held in numpy arrays would draw, as `glyphmarch info` prints it (JSON);
/// see `glyphmarch.info`. Returns the JSON and the field's warnings.
#[pyfunction]
#[pyo3(signature = (field))]
fn info(py: Python<'_>, field: &Bound<'_, PyDict>) -> PyResult<(String, Vec<String>)> {
    let (spec, arrays) = field_of(field)?;
    py.detach(move || {
        let scene = Scene::from_tensor_arrays(&spec, arrays, "glyphmarch.info")?;
        let warnings = scene.warnings().map(str::to_string).collect();
        Ok((SceneInfo::of(&scene).to_json(), warnings))
    })
    .map_err(|e| engine_error(py, e))
}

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
fn fit<'py>(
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

/// Runs the bench (the paper's experiment) and returns summary.json's contents; see
/// `glyphmarch.bench`.
#[pyfunction]
#[pyo3(name = "bench", signature = (methods, counts, seconds, frames, warmup_frames, size, seed, rounds, cull, projection, scene, field, out, progress, device))]
#[allow(clippy::too_many_arguments)]
fn run_bench<'py>(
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

/// The device a call with this `device` filter renders on, as result files record it (JSON).
#[pyfunction]
#[pyo3(signature = (device))]
fn device_info(py: Python<'_>, device: Option<String>) -> PyResult<String> {
    let ctx = py
        .detach(move || context(device.as_deref()))
        .map_err(|e| engine_error(py, e))?;
    serde_json::to_string(&ctx.info)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))
}

/// Every Vulkan device the loader reports, as `glyphmarch --list-devices` prints them (JSON).
#[pyfunction]
fn devices(py: Python<'_>) -> PyResult<String> {
    let list = py
        .detach(Context::list_devices)
        .map_err(|e| engine_error(py, e))?;
    serde_json::to_string(&list)
        .map_err(|e| exception(py, "DeviceError", format!("internal error: {e}")))
}

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(info, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(run_bench, m)?)?;
    m.add_function(wrap_pyfunction!(device_info, m)?)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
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
