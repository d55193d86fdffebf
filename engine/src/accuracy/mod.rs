//! Speed against accuracy: every method and setting rendered on the same scene and camera,
//! compared with the exact image (coverage, depth, normals), with its marching steps and its
//! GPU frame time.

pub mod antialiasing;
pub mod effects;
pub mod exact;
#[cfg(feature = "reports")]
pub mod report;

use std::sync::Arc;

use glam::DVec3;
use serde::Serialize;

use crate::bench::stats::summarize;
use crate::error::{Error, Result};
use crate::render::{Attachments, Method, RenderedImage, Renderer};
use crate::scene::effects::Effects;
use crate::scene::{Camera, Scene};
use crate::vk::frame::FrameRing;
use crate::vk::Context;
use exact::{exact_image, ExactHit};

/// Where the ground truth comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Truth {
    /// f64 analytic ray casting on the CPU (small scenes).
    Cpu,
    /// The `analytic` method on the device (large scenes).
    DeviceAnalytic,
    /// CPU up to [`CPU_TRUTH_MAX_GLYPHS`] glyphs, the device beyond.
    Auto,
}

/// Up to this many glyphs `Truth::Auto` casts the exact image on the CPU.
pub const CPU_TRUTH_MAX_GLYPHS: usize = 5000;

impl Truth {
    /// The name written in the `truth` column (`auto` resolves before anything is written).
    pub fn label(self) -> &'static str {
        match self {
            Truth::Cpu => "cpu-f64",
            Truth::DeviceAnalytic => "device-analytic",
            Truth::Auto => "auto",
        }
    }
}

/// The methods and settings `accuracy` compares unless told otherwise.
pub const DEFAULT_METHODS: &str = "poly100,poly200,poly724,analytic:proxy=box,analytic,\
sdf:proxy=box,sdf,sdf:bound=directional,sdf:steps=16,sdf:steps=32,sdf:eps=1e-3,sdf:eps=1e-2,sdf:normals=central,sdf:refine=none,sdf:miss=march,\
sdf:bound=lipschitz,sdf:bound=lipschitz:steps=1000,splat,splat:march=sdf,splat:march=sdf:bound=directional,splat:max=1";

/// Mean and maximum of a per-pixel error (0 and 0 over no pixels).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MeanMax {
    /// Mean over the pixels counted.
    pub mean: f64,
    /// Largest value.
    pub max: f64,
}

/// Mean and 99th percentile of a per-pixel error.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MeanP99 {
    /// Mean over the pixels counted.
    pub mean: f64,
    /// 99th percentile.
    pub p99: f64,
}

/// One row of `accuracy.json` / `accuracy.csv`.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyRow {
    /// The method as on the command line (`sdf:steps=16`, `poly724`, …).
    pub method: String,
    /// The values the method ran with (specialisation constants, mesh resolution).
    pub setting: String,
    /// Intersection over union of the covered pixels with the exact image's (1 when neither
    /// covers any).
    pub iou: f64,
    /// Pixels the exact image covers and the method does not.
    pub missing_px: usize,
    /// Pixels the method covers and the exact image does not.
    pub extra_px: usize,
    /// |depth − exact depth| / size of the exact glyph, over pixels both cover where the method
    /// shows the same surface (error below half the glyph size).
    pub depth_err: MeanMax,
    /// Pixels both cover where the method shows another surface than the exact image (depth
    /// off by more than half the glyph size): a glyph missed at its silhouette with another
    /// one behind it, or the wrong glyph winning an intersection.
    pub wrong_surface_px: usize,
    /// Angle between the method's normal and the exact one, degrees, over pixels both cover.
    pub normal_err_deg: MeanP99,
    /// Marching steps per drawn pixel (0 for methods that do not march).
    pub steps: MeanMax,
    /// Median GPU frame time in ms over `timing_frames` frames; `None` without timing.
    pub gpu_ms_p50: Option<f64>,
    /// Pixels whose colour or depth is NaN/Inf (must be 0).
    pub nonfinite_px: usize,
    /// Where the reference came from: `cpu-f64` or `device-analytic`.
    pub truth: String,
    /// Name of the device that rendered the row.
    pub device: String,
    /// Where, with what and when it was measured (fields of the row itself in the JSON).
    #[serde(flatten)]
    pub provenance: Provenance,
    /// With `--effects`, for the methods that have them: each effect's error against the
    /// CPU's exact reference and its cost.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub effects: Vec<EffectRow>,
}

/// One effect of one `accuracy` row (README, "Effects").
#[derive(Debug, Clone, Serialize)]
pub struct EffectRow {
    /// `ao`, `shadows`, `aa` (recast with `samples` per silhouette pixel) or `aa=coverage`
    /// (render::edge_blend).
    pub effect: String,
    /// The map resolution N (ao, shadows; absent for aa).
    #[serde(skip_serializing_if = "is_zero")]
    pub map: u32,
    /// aa: shaded samples per silhouette pixel.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<u32>,
    /// Per pixel, the largest channel difference from the exact reference, in 1/255 of the
    /// linear output (ao, shadows: effects::effect_error over the glyph pixels; aa:
    /// antialiasing::silhouette_error over the silhouette pixels).
    pub err_255: MeanP99,
    /// aa: the same error of the image without antialiasing, over the same pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub err_without_255: Option<MeanP99>,
    /// Pixels compared.
    pub pixels: usize,
    /// Median GPU frame time with the effect, ms (the row's `gpu_ms_p50` is without it).
    pub gpu_ms_p50: Option<f64>,
    /// Wall time to build the maps once (neighbour lists and the compute pass; both effects
    /// at once, so both rows of a method name the same build), ms.
    pub maps_ms: f64,
    /// Bytes of the maps on the device.
    pub maps_bytes: u64,
    /// ao, shadows: the reaches (units ℓ) and the penumbra the maps were built with.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reaches: Option<crate::scene::effects::EffectReaches>,
    /// shadows: the unit world direction towards the light (the scene's `light`, `--light`,
    /// or the default over the camera's shoulder).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub light: Option<[f64; 3]>,
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

/// The device ids, machine, build and date of an `accuracy.json` row (as `summary.json` has
/// them); empty until [`run`] measures the row.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Provenance {
    /// The device's PCI vendor id (as `summary.json`'s `device` has it).
    pub vendor_id: u32,
    /// The vendor's device id.
    pub device_id: u32,
    /// The driver's `driverVersion`.
    pub driver_version: u32,
    /// The machine the row was measured on.
    pub machine: Option<crate::bench::machine::Machine>,
    /// The build that measured it.
    pub build: Option<crate::bench::runner::BuildInfo>,
    /// When, ISO 8601 UTC.
    pub date: String,
}

/// What `accuracy` compares and how.
pub struct AccuracyConfig {
    /// Each method with its name as the user wrote it.
    pub methods: Vec<(String, Method)>,
    /// Image size in pixels (width, height).
    pub size: (u32, u32),
    /// Where the reference comes from.
    pub truth: Truth,
    /// Frames timed per method for `gpu_ms_p50` (0: no timing).
    pub timing_frames: u32,
    /// Effects to measure beside each method that has them (none: today's rows).
    pub effects: Effects,
}

/// The reference every method is compared with, per pixel.
pub struct Reference {
    /// One entry per pixel, row 0 at the top, x fastest; `None` where no glyph is hit.
    pub hits: Vec<Option<ExactHit>>,
    /// Where `hits` came from (`Auto` already resolved to `Cpu` or `DeviceAnalytic`).
    pub truth: Truth,
}

impl Reference {
    /// The reference image for `camera` from `truth`: the CPU caster, or the `analytic` method
    /// read back through the renderer's debug attachment (then `glyph` is 0 for every hit).
    pub fn new(
        renderer: &mut Renderer,
        scene: &Scene,
        camera: &Camera,
        truth: Truth,
    ) -> Result<Self> {
        let truth = match truth {
            Truth::Auto if scene.ellipsoid_count() <= CPU_TRUTH_MAX_GLYPHS => Truth::Cpu,
            Truth::Auto => Truth::DeviceAnalytic,
            t => t,
        };
        let hits = match truth {
            Truth::DeviceAnalytic => {
                let img = renderer.render(Method::EXACT, camera)?;
                let debug = img.debug.as_ref().ok_or_else(|| {
                    Error::Internal("accuracy needs a renderer with the debug attachment".into())
                })?;
                (0..img.depth.len())
                    .map(|k| {
                        let d = img.depth[k];
                        (d > 0.0).then(|| ExactHit {
                            glyph: 0,
                            view_depth: img.depth_map.view_depth(d).unwrap_or(f64::NAN),
                            normal: decode_normal(debug[k]),
                            size: debug[k][3] as f64,
                        })
                    })
                    .collect()
            }
            _ => exact_image(
                scene,
                &renderer.drawn_camera(camera),
                renderer.size(),
                renderer.near_plane(camera),
            ),
        };
        Ok(Reference { hits, truth })
    }
}

/// Inverse of `debug_output()` in shaders/common/shading.glsl (octahedral normal).
pub fn decode_normal(d: [f32; 4]) -> DVec3 {
    let (x, y) = (d[0] as f64, d[1] as f64);
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        ((1.0 - y.abs()) * x.signum(), (1.0 - x.abs()) * y.signum())
    } else {
        (x, y)
    };
    DVec3::new(x, y, z).normalize_or_zero()
}

/// Compares one rendered image (with debug attachment) against the reference.
pub fn compare(
    method: Method,
    img: &RenderedImage,
    reference: &Reference,
    background: [f32; 3],
    eye_dirs: &[DVec3],
) -> AccuracyRow {
    let covered = img.coverage(background);
    let debug = img.debug.as_deref().unwrap_or(&[]);
    let (mut inter, mut union, mut missing, mut extra, mut nonfinite) = (0, 0, 0, 0, 0);
    let mut wrong_surface = 0;
    let mut depth_errs = Vec::new();
    let mut normal_errs = Vec::new();
    let mut steps = Vec::new();
    for (k, exact) in reference.hits.iter().enumerate() {
        let got = covered[k];
        let d = img.depth[k];
        let dbg = debug.get(k).copied().unwrap_or([0.0; 4]);
        if !d.is_finite() || dbg.iter().any(|x| !x.is_finite()) {
            nonfinite += 1;
        }
        if got {
            steps.push(dbg[2] as f64);
        }
        match (got, exact) {
            (true, Some(e)) => {
                inter += 1;
                union += 1;
                if d > 0.0 {
                    let depth = img.depth_map.view_depth(d).unwrap_or(f64::NAN);
                    let err = (depth - e.view_depth).abs() / e.size;
                    if err > 0.5 {
                        wrong_surface += 1;
                        continue;
                    }
                    depth_errs.push(err);
                }
                let mut n = decode_normal(dbg);
                if n != DVec3::ZERO {
                    if n.dot(eye_dirs[k]) > 0.0 {
                        n = -n;
                    }
                    normal_errs.push(n.dot(e.normal).clamp(-1.0, 1.0).acos().to_degrees());
                }
            }
            (true, None) => {
                union += 1;
                extra += 1;
            }
            (false, Some(_)) => {
                union += 1;
                missing += 1;
            }
            (false, None) => {}
        }
    }
    let mean_max = |v: &[f64]| MeanMax {
        mean: if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        },
        max: v.iter().copied().fold(0.0, f64::max),
    };
    let normal = summarize(normal_errs.iter().copied());
    AccuracyRow {
        method: method.name(),
        setting: setting_label(method),
        iou: if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        },
        missing_px: missing,
        extra_px: extra,
        depth_err: mean_max(&depth_errs),
        wrong_surface_px: wrong_surface,
        normal_err_deg: MeanP99 {
            mean: normal.map_or(0.0, |s| s.mean),
            p99: normal.map_or(0.0, |s| s.p99),
        },
        steps: mean_max(&steps),
        gpu_ms_p50: None,
        nonfinite_px: nonfinite,
        truth: reference.truth.label().into(),
        device: String::new(),
        provenance: Provenance::default(),
        effects: Vec::new(),
    }
}

/// The `setting` column: the values `method` runs with (specialisation constants, proxy,
/// mesh resolution).
pub fn setting_label(method: Method) -> String {
    match method {
        Method::Sdf(s) => s.label(),
        Method::Analytic(p) => format!("exact,proxy={}", p.name()),
        Method::Boxes(p) => format!("proxies,proxy={}", p.name()),
        Method::Superquadric { gamma_x100, proxy } => {
            format!("gamma={},proxy={}", gamma_x100 as f64 / 100.0, proxy.name())
        }
        Method::Poly(n) => format!("vertices={n}"),
        Method::PolyAuto => "vertices=auto(~2 px spacing)".into(),
        Method::Splat(s) => s.label(),
    }
}

/// Median GPU time of `frames` frames of `method` from a fixed camera.
pub fn time_method(
    ctx: &Arc<Context>,
    renderer: &mut Renderer,
    method: Method,
    camera: &Camera,
    frames: u32,
) -> Result<Option<f64>> {
    if frames == 0 {
        return Ok(None);
    }
    renderer.prepare(method)?;
    let mut ring = FrameRing::new(ctx, 2, "accuracy timing")?;
    let mut gpu = Vec::new();
    // Two warm-up frames are dropped.
    for i in 0..frames + 2 {
        let (mut rec, done) = ring.begin()?;
        if i >= 4 {
            gpu.extend(done.and_then(|f| f.measurement.gpu_ms));
        }
        renderer.record(&mut rec.encoder(), method, camera);
        rec.submit()?;
    }
    gpu.extend(
        ring.drain()?
            .into_iter()
            .filter_map(|f| f.measurement.gpu_ms),
    );
    Ok(summarize(gpu).map(|s| s.p50))
}

/// [`time_method`] on the timing renderer `timer` (colour only: the images compared come from
/// a renderer with the debug attachment, whose extra outputs, and for `splat` its shading in
/// the resolve, would be timed too) drawing with `effects`, which are turned off again after.
fn time_with_effects(
    ctx: &Arc<Context>,
    timer: &mut Option<Renderer>,
    scene: &Scene,
    effects: Effects,
    method: Method,
    camera: &Camera,
    frames: u32,
) -> Result<Option<f64>> {
    let Some(timer) = timer.as_mut() else {
        return Ok(None);
    };
    timer.set_effects(scene, effects)?;
    let ms = time_method(ctx, timer, method, camera, frames);
    timer.set_effects(scene, Effects::NONE)?;
    ms
}

/// Runs every method of `config` on `scene` and compares it with the reference.
/// `progress` gets one line when the reference is made and one per method measured.
pub fn run(
    ctx: &Arc<Context>,
    scene: &Scene,
    config: &AccuracyConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<AccuracyRow>> {
    if config.methods.is_empty() {
        return Err(Error::Usage("accuracy: no methods given".into()));
    }
    let camera = scene.camera_or_default();
    let mut renderer =
        Renderer::with_attachments(ctx, scene, config.size, Attachments::ColorAndDebug)?;
    // Frames are timed as `bench` draws them: without the debug attachment.
    let mut timer = match config.timing_frames {
        0 => None,
        _ => Some(Renderer::new(ctx, scene, config.size)?),
    };
    let (w, h) = config.size;
    progress(&format!(
        "exact reference of {} glyphs at {w}×{h}…",
        scene.ellipsoid_count()
    ));
    let reference = Reference::new(&mut renderer, scene, &camera, config.truth)?;
    let eye_dirs: Vec<DVec3> = (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| camera.ray(i as f64, j as f64, w, h))
        .collect();
    // Read once: the same for every row (only the date moves on).
    let here = Provenance {
        vendor_id: ctx.info.vendor_id,
        device_id: ctx.info.device_id,
        driver_version: ctx.info.driver_version,
        machine: Some(crate::bench::machine::Machine::current()),
        build: Some(crate::bench::runner::BuildInfo::current()),
        date: String::new(),
    };
    // Each effect alone, its exact factors computed once (the CPU reference, f64) at the exact
    // hits: the reference's own when it is the CPU's, else cast once here.
    let mut effect_refs = Vec::new();
    let drawn = renderer.drawn_camera(&camera);
    let exact_hits = match (config.effects.maps(), reference.truth) {
        (false, _) => None,
        (true, Truth::Cpu) => Some(std::borrow::Cow::Borrowed(&reference.hits)),
        (true, _) => Some(std::borrow::Cow::Owned(exact::exact_image(
            scene,
            &drawn,
            config.size,
            renderer.near_plane(&camera),
        ))),
    };
    let map = config.effects.map;
    let alone = [
        (
            config.effects.ao,
            Effects {
                ao: true,
                shadows: false,
                map,
                aa: None,
            },
        ),
        (
            config.effects.shadows,
            Effects {
                ao: false,
                shadows: true,
                map,
                aa: None,
            },
        ),
    ];
    for (on, effect) in alone {
        if !on {
            continue;
        }
        let name = if effect.ao {
            "ambient occlusion"
        } else {
            "shadows"
        };
        progress(&format!("exact {name} of every pixel at {w}×{h}…"));
        let hits = exact_hits.as_deref().map_or(&[][..], |h| h.as_slice());
        let factors = effects::factors_at(scene, &drawn, config.size, hits, effect);
        effect_refs.push((effect, factors));
    }
    let aa_reference = match config.effects.aa {
        None => None,
        Some(_) => {
            let side = antialiasing::REFERENCE_SIDE;
            progress(&format!(
                "antialiasing reference: {} exact rays per pixel at {w}×{h}…",
                side * side
            ));
            Some(antialiasing::reference_image(
                scene,
                &drawn,
                config.size,
                renderer.near_plane(&camera),
                side,
            ))
        }
    };
    let mut rows = Vec::new();
    for (name, method) in &config.methods {
        let method = *method;
        let img = renderer.render(method, &camera)?;
        let mut row = compare(method, &img, &reference, scene.background, &eye_dirs);
        row.method = name.clone();
        let frames = config.timing_frames;
        row.gpu_ms_p50 = time_with_effects(
            ctx,
            &mut timer,
            scene,
            Effects::NONE,
            method,
            &camera,
            frames,
        )?;
        if Renderer::has_effects(method) {
            // `img` is the method without effects.
            for (effect, factors) in &effect_refs {
                renderer.set_effects(scene, *effect)?;
                let with = renderer.render(method, &camera)?;
                let (err_255, pixels) =
                    effects::effect_error(&with, &img, factors, scene.background);
                let gpu_ms_p50 =
                    time_with_effects(ctx, &mut timer, scene, *effect, method, &camera, frames)?;
                let maps = renderer.effect_maps();
                row.effects.push(EffectRow {
                    effect: if effect.ao { "ao" } else { "shadows" }.into(),
                    map: maps.map_or(0, |m| m.resolution),
                    samples: None,
                    err_255,
                    err_without_255: None,
                    pixels,
                    gpu_ms_p50,
                    maps_ms: maps.map_or(0.0, |m| m.build_ms),
                    maps_bytes: maps.map_or(0, |m| m.bytes()),
                    reaches: Some(scene.reaches),
                    light: effect
                        .shadows
                        .then(|| scene.effect_light().normalize().to_array()),
                });
                renderer.set_effects(scene, Effects::NONE)?;
            }
            let aa = Effects {
                aa: config.effects.aa,
                ..Effects::NONE
            };
            if let (Some(samples), Some(reference), true) = (
                config.effects.aa,
                &aa_reference,
                Renderer::supports_effects(method, aa),
            ) {
                renderer.set_effects(scene, aa)?;
                let with = renderer.render(method, &camera)?;
                let (err_255, pixels) = antialiasing::silhouette_error(&with, reference);
                let (without, _) = antialiasing::silhouette_error(&img, reference);
                let gpu_ms_p50 =
                    time_with_effects(ctx, &mut timer, scene, aa, method, &camera, frames)?;
                let coverage = aa.aa_coverage();
                row.effects.push(EffectRow {
                    effect: if coverage { "aa=coverage" } else { "aa" }.into(),
                    map: 0,
                    samples: (!coverage).then_some(samples),
                    err_255,
                    err_without_255: Some(without),
                    pixels,
                    gpu_ms_p50,
                    maps_ms: 0.0,
                    maps_bytes: 0,
                    reaches: None,
                    light: None,
                });
                renderer.set_effects(scene, Effects::NONE)?;
            }
        }
        row.device = ctx.info.name.clone();
        row.provenance = Provenance {
            date: crate::bench::machine::iso8601_now(),
            ..here.clone()
        };
        progress(&format!(
            "[{}/{}] {}: IoU {:.5}, GPU ms p50 {}",
            rows.len() + 1,
            config.methods.len(),
            row.method,
            row.iou,
            row.gpu_ms_p50
                .map_or("–".to_string(), |g| format!("{g:.2}"))
        ));
        rows.push(row);
    }
    Ok(rows)
}
