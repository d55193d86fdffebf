//! `render` and `info`: a tensor field held in numpy arrays drawn, or reported, as the
//! command line would.

use glam::DVec3;
use glyphmarch::render::Culling;
use glyphmarch::scene::effects::{check_light, EffectReaches, Effects};
use glyphmarch::scene::info::SceneInfo;
use glyphmarch::scene::view::VIEW_FOV_DEG;
use glyphmarch::scene::{AnatomicalView, Camera, Projection, DEFAULT_SIZE};
use glyphmarch::{Error, Method, Renderer, Scene};
use numpy::ndarray::{Array, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::context::{context, validated};
use crate::errors::{engine_error, exception, input_error};
use crate::field::field_of;

/// A camera given as (eye, target, up, vertical field of view in degrees).
type CameraArgs = ([f64; 3], [f64; 3], [f64; 3], f64);

/// Renders a tensor field held in numpy arrays; see `glyphmarch.render`. Returns the (H, W, 3)
/// uint8 image and the field's warnings.
#[pyfunction]
#[pyo3(signature = (field, method, size, view, radiological, camera, projection, background, cull, labels, encoding, device, effects=None, light=None, ao_reach=None, shadow_reach=None, penumbra=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn render<'py>(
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
    effects: Option<String>,
    light: Option<[f64; 3]>,
    ao_reach: Option<f64>,
    shadow_reach: Option<f64>,
    penumbra: Option<f64>,
) -> PyResult<(Bound<'py, PyArrayDyn<u8>>, Vec<String>)> {
    // The arguments first, in the command line's order, before any data is looked at.
    let method: Method = method.parse().map_err(|e| engine_error(py, e))?;
    let effects = match effects {
        Some(e) => Effects::parse(&e).map_err(|e| engine_error(py, e))?,
        None => Effects::NONE,
    };
    let light = light
        .map(|l| check_light("light", l))
        .transpose()
        .map_err(|e| engine_error(py, e))?;
    let reaches = [ao_reach, shadow_reach, penumbra];
    EffectReaches::default()
        .checked_over(reaches, ["ao_reach", "shadow_reach", "penumbra"])
        .map_err(|e| engine_error(py, e))?;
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
        if light.is_some() {
            scene.light = light;
        }
        scene.reaches = scene.reaches.overridden(reaches);
        let warnings: Vec<String> = scene.warnings().map(str::to_string).collect();
        let ctx = context(device.as_deref())?;
        let image = validated(&ctx, || {
            let mut renderer = Renderer::new(&ctx, &scene, size)?;
            renderer.set_culling(culling)?;
            renderer.set_orientation_labels(labels)?;
            renderer.set_effects(&scene, effects)?;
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
pub(crate) fn info(py: Python<'_>, field: &Bound<'_, PyDict>) -> PyResult<(String, Vec<String>)> {
    let (spec, arrays) = field_of(field)?;
    py.detach(move || {
        let scene = Scene::from_tensor_arrays(&spec, arrays, "glyphmarch.info")?;
        let warnings = scene.warnings().map(str::to_string).collect();
        Ok((SceneInfo::of(&scene).to_json(), warnings))
    })
    .map_err(|e| engine_error(py, e))
}
