//! The scene contract (README, "Scene JSON") and everything derived from it on the CPU:
//! camera, glyph records and their packing, tensor quantities, the synthetic generator.

pub mod camera;
pub mod cone;
pub mod effects;
pub mod field;
pub mod glyph;
pub mod glyph_grid;
pub mod info;
pub mod synthetic;
pub mod tensor;
pub mod underlay;
pub mod view;

use std::path::Path;

use glam::{DVec3, Vec3};
use serde::Deserialize;

pub use camera::{Camera, DepthMap, FrameConstants, Projection};
pub use cone::{Cone, ConeInstance, CONE_INSTANCE_BYTES};
pub use field::{FieldReport, FieldStats, TensorFieldSpec};
pub use glyph::{Ellipsoid, EllipsoidInstance, ELLIPSOID_INSTANCE_BYTES};
pub use synthetic::TensorGrid;
pub use view::AnatomicalView;

use crate::error::{Error, Result};

/// Image size used when neither the scene nor the command line gives one.
pub const DEFAULT_SIZE: (u32, u32) = (512, 512);
/// Largest glyph count one scene entry may ask for (each costs 32 bytes on the GPU and ~100 on
/// the CPU; this keeps a typo from exhausting memory).
pub const MAX_GENERATED_GLYPHS: usize = 20_000_000;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    camera: Option<CameraFile>,
    background: Option<[f64; 3]>,
    size: Option<[u32; 2]>,
    /// Direction towards the directional light of `--effects shadows` (world).
    light: Option<[f64; 3]>,
    /// The effects' reaches in scene units and the penumbra sharpness (README, "Effects").
    ao_reach: Option<f64>,
    shadow_reach: Option<f64>,
    penumbra: Option<f64>,
    glyphs: Vec<GlyphFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    eye: Option<[f64; 3]>,
    target: Option<[f64; 3]>,
    #[serde(default = "default_up")]
    up: [f64; 3],
    /// Default 40° with eye/target, [`view::VIEW_FOV_DEG`] with a view.
    fov_y_deg: Option<f64>,
    /// An anatomical view instead of eye/target: framed to the scene once it is loaded.
    view: Option<AnatomicalView>,
    #[serde(default)]
    radiological: bool,
    /// "perspective" (default) or "orthographic".
    projection: Option<String>,
}

fn default_up() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}

fn default_fov() -> f64 {
    40.0
}

#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum GlyphFile {
    Ellipsoid {
        center: [f64; 3],
        axes: [[f64; 3]; 3],
        radii: [f64; 3],
        color: Option<[f64; 3]>,
    },
    TensorGrid {
        count: usize,
        #[serde(default)]
        seed: u64,
        #[serde(default = "default_spacing")]
        spacing: f64,
        #[serde(default = "default_scale")]
        scale: f64,
        #[serde(default)]
        center: [f64; 3],
    },
    /// Real tensor data from NIfTI (README, "Real tensor data").
    // Boxed: the spec is large and the other variants are a few numbers.
    TensorField(Box<TensorFieldSpec>),
    /// An uncertainty cone (README, "Uncertainty cones").
    Cone {
        center: [f64; 3],
        axes: [[f64; 3]; 3],
        half_angle_deg: f64,
        half_size: f64,
        color: Option<[f64; 3]>,
    },
}

fn default_spacing() -> f64 {
    1.0
}

fn default_scale() -> f64 {
    0.9
}

/// A validated scene: every glyph finite and well-formed.
#[derive(Debug, Clone)]
pub struct Scene {
    /// `None`: frame the whole scene automatically (see [`Scene::camera_or_default`]).
    pub camera: Option<Camera>,
    /// Background colour, linear RGB in [0, 1].
    pub background: [f32; 3],
    /// Image size in pixels (width, height); `None`: the caller's default.
    pub size: Option<(u32, u32)>,
    /// Ellipsoids listed one by one or read from tensor fields, in file order.
    pub listed: Vec<Ellipsoid>,
    /// Generated grids (`tensor_grid` entries, `bench --counts`). Their glyphs are made when
    /// they are needed, one at a time ([`Scene::ellipsoids`]), never all held on the host: a
    /// 20 M-glyph grid costs its 32-byte GPU records and a bounded working set, not 136 bytes
    /// of f64 per glyph (twice, in the brick sort).
    pub grids: Vec<TensorGrid>,
    /// Uncertainty cones (empty when the scene has none: then no cone pipeline is built).
    pub cones: Vec<Cone>,
    /// One report per `tensor_field` entry: files, affine, drawn and skipped voxels. Empty for
    /// scenes without real data.
    pub fields: Vec<FieldReport>,
    /// Unit direction towards the light of `--effects shadows` (world); `None`: over the
    /// default camera's left shoulder ([`effects::default_light`]).
    pub light: Option<DVec3>,
    /// The effects' reaches (in units of the median largest radius) and penumbra sharpness.
    pub reaches: effects::EffectReaches,
}

impl Scene {
    /// Reads and validates a scene file (README, "Scene format"); relative NIfTI paths in it
    /// resolve against the file's directory.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        // Relative NIfTI paths in the scene resolve against the scene file's directory.
        let base_dir = path.parent().unwrap_or(Path::new(""));
        Scene::from_json_in(&text, base_dir).map_err(|e| match e {
            Error::Scene(m) => Error::input(path, m),
            other => other,
        })
    }

    /// Parses a scene; relative paths (tensor fields) resolve against the current directory.
    pub fn from_json(text: &str) -> Result<Scene> {
        Scene::from_json_in(text, Path::new(""))
    }

    /// Parses a scene whose relative paths resolve against `base_dir`.
    pub fn from_json_in(text: &str, base_dir: &Path) -> Result<Scene> {
        // A UTF-8 byte-order mark (Windows editors write one) is not JSON; skip it.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let file: SceneFile = serde_json::from_str(text).map_err(|e| {
            let hint = if text.contains("NaN") || text.contains("Infinity") {
                " (JSON has no NaN or Infinity; every number must be finite)"
            } else {
                ""
            };
            Error::Scene(format!("invalid scene JSON: {e}{hint}"))
        })?;
        let projection = file
            .camera
            .as_ref()
            .and_then(|c| c.projection.as_deref())
            .map(str::parse::<Projection>)
            .transpose()?;
        let (camera, view) = match file.camera {
            None => (None, None),
            Some(c) => match (c.eye, c.target, c.view) {
                (Some(eye), Some(target), None) => (
                    Some(Camera::new(
                        DVec3::from_array(eye),
                        DVec3::from_array(target),
                        DVec3::from_array(c.up),
                        c.fov_y_deg.unwrap_or_else(default_fov),
                    )?),
                    None,
                ),
                (None, None, Some(view)) => (
                    None,
                    Some((
                        view,
                        c.radiological,
                        c.fov_y_deg.unwrap_or(view::VIEW_FOV_DEG),
                    )),
                ),
                _ => {
                    return Err(Error::Scene(
                        "camera: give eye and target, or a view (axial, coronal, sagittal), \
                         not both"
                            .into(),
                    ))
                }
            },
        };
        let background = match file.background {
            Some(b) if b.iter().all(|x| (0.0..=1.0).contains(x)) => b.map(|x| x as f32),
            Some(b) => {
                return Err(Error::Scene(format!(
                    "background {b:?} must be three numbers in [0, 1]"
                )))
            }
            None => [0.0; 3],
        };
        let size = match file.size {
            Some([w, h]) if w > 0 && h > 0 => Some((w, h)),
            Some([w, h]) => return Err(Error::Scene(format!("size {w}x{h}: both must be > 0"))),
            None => None,
        };
        let mut listed = Vec::new();
        let mut grids = Vec::new();
        let mut cones = Vec::new();
        let mut fields = Vec::new();
        for (i, g) in file.glyphs.into_iter().enumerate() {
            let what = format!("glyphs[{i}]");
            match g {
                GlyphFile::Ellipsoid {
                    center,
                    axes,
                    radii,
                    color,
                } => {
                    let axes = axes.map(DVec3::from_array);
                    let radii = DVec3::from_array(radii);
                    let color = match color {
                        Some(c) => DVec3::from_array(c).as_vec3(),
                        None => default_color(axes[0], radii),
                    };
                    let e = Ellipsoid {
                        center: DVec3::from_array(center),
                        axes,
                        radii,
                        color,
                    };
                    e.validate(&what)?;
                    listed.push(e);
                }
                GlyphFile::Cone {
                    center,
                    axes,
                    half_angle_deg,
                    half_size,
                    color,
                } => {
                    let axes = axes.map(DVec3::from_array);
                    let cone = Cone {
                        center: DVec3::from_array(center),
                        axes,
                        half_angle_deg,
                        half_size,
                        color: match color {
                            Some(c) => DVec3::from_array(c).as_vec3(),
                            None => tensor::direction_color(axes[0], 1.0),
                        },
                    };
                    cone.validate(&what)?;
                    cones.push(cone);
                }
                GlyphFile::TensorGrid {
                    count,
                    seed,
                    spacing,
                    scale,
                    center,
                } => {
                    if count == 0 || count > MAX_GENERATED_GLYPHS {
                        return Err(Error::Scene(format!(
                            "{what}: count {count} must be in 1..={MAX_GENERATED_GLYPHS}"
                        )));
                    }
                    if !(spacing.is_finite() && spacing > 0.0) {
                        return Err(Error::Scene(format!(
                            "{what}: spacing {spacing} must be finite and > 0"
                        )));
                    }
                    if !(scale.is_finite() && scale > 0.0) {
                        return Err(Error::Scene(format!(
                            "{what}: scale {scale} must be finite and > 0"
                        )));
                    }
                    let grid = TensorGrid {
                        count,
                        seed,
                        spacing,
                        scale,
                        center: DVec3::from_array(center),
                    };
                    grid.validate(&what)?;
                    grids.push(grid);
                }
                GlyphFile::TensorField(spec) => {
                    let (glyphs, field_cones, report) = field::load(&spec, base_dir, &what)?;
                    listed.extend(glyphs);
                    cones.extend(field_cones);
                    fields.push(report);
                }
            }
        }
        let light = file
            .light
            .map(|l| effects::check_light("light", l))
            .transpose()?;
        let reaches = effects::EffectReaches::default().checked_over(
            [file.ao_reach, file.shadow_reach, file.penumbra],
            ["ao_reach", "shadow_reach", "penumbra"],
        )?;
        let mut scene = Scene {
            camera,
            background,
            size,
            listed,
            grids,
            cones,
            fields,
            light,
            reaches,
        };
        if scene.ellipsoid_count() > MAX_GENERATED_GLYPHS {
            return Err(Error::Scene(format!(
                "the scene holds {} ellipsoids, more than the limit of {MAX_GENERATED_GLYPHS}",
                scene.ellipsoid_count()
            )));
        }
        if let Some((view, radiological, fov)) = view {
            if !(fov > 0.0 && fov < 180.0) {
                return Err(Error::Scene(format!(
                    "camera: fov_y_deg must be in (0, 180), got {fov}"
                )));
            }
            scene.set_view(view, radiological, fov);
        }
        if let Some(p) = projection {
            scene.set_projection(p);
        }
        Ok(scene)
    }

    /// Draws with `projection` (keeping the camera's framing: the orthographic view shows at
    /// the target what the perspective one does); a scene without a camera gets its default
    /// one with it.
    pub fn set_projection(&mut self, projection: Projection) {
        self.camera = Some(self.camera_or_default().with_projection(projection));
    }

    /// Replaces the camera by `view`'s ([`AnatomicalView::camera`]), framed to the scene's
    /// bounds; a scene with nothing in it keeps its camera.
    pub fn set_view(&mut self, view: AnatomicalView, radiological: bool, fov_y_deg: f64) {
        if let Some(bounds) = self.bounds() {
            self.camera = Some(view.camera(radiological, bounds, fov_y_deg));
        }
    }

    /// A scene of `grid` with an automatic camera (used by `bench` for `--counts`).
    pub fn from_grid(grid: TensorGrid) -> Scene {
        Scene {
            grids: vec![grid],
            ..Scene::empty()
        }
    }

    /// A scene of one tensor field (the command line's `--evals`/`--tensor`), framed
    /// automatically; relative paths resolve against the current directory.
    pub fn from_tensor_field(spec: &TensorFieldSpec) -> Result<Scene> {
        let mut scene = Scene::empty();
        scene.add_tensor_field(spec, Path::new(""), "command line")?;
        Ok(scene)
    }

    /// A scene of one tensor field held in memory (the Python package's arrays), framed
    /// automatically: [`field::load_arrays`], the same checks, per-voxel policy, placement
    /// and report as a field read from files. `what` names the field in errors.
    pub fn from_tensor_arrays(
        spec: &TensorFieldSpec,
        arrays: field::FieldArrays,
        what: &str,
    ) -> Result<Scene> {
        let mut scene = Scene::empty();
        let (glyphs, field_cones, report) = field::load_arrays(spec, arrays, what)?;
        scene.push_field(glyphs, field_cones, report, what)?;
        Ok(scene)
    }

    /// An empty scene with an automatic camera.
    fn empty() -> Scene {
        Scene {
            camera: None,
            background: [0.0; 3],
            size: None,
            listed: Vec::new(),
            grids: Vec::new(),
            cones: Vec::new(),
            fields: Vec::new(),
            light: None,
            reaches: effects::EffectReaches::default(),
        }
    }

    /// Appends a tensor field's glyphs (and its report) to the scene.
    pub fn add_tensor_field(
        &mut self,
        spec: &TensorFieldSpec,
        base_dir: &Path,
        what: &str,
    ) -> Result<()> {
        let (glyphs, field_cones, report) = field::load(spec, base_dir, what)?;
        self.push_field(glyphs, field_cones, report, what)
    }

    /// Appends a loaded field, within the scene's glyph limit.
    fn push_field(
        &mut self,
        glyphs: Vec<Ellipsoid>,
        field_cones: Vec<Cone>,
        report: FieldReport,
        what: &str,
    ) -> Result<()> {
        if self.ellipsoid_count() + glyphs.len() > MAX_GENERATED_GLYPHS {
            return Err(Error::Scene(format!(
                "{what}: the scene would hold more than {MAX_GENERATED_GLYPHS} glyphs"
            )));
        }
        self.listed.extend(glyphs);
        self.cones.extend(field_cones);
        self.fields.push(report);
        Ok(())
    }

    /// Every tensor field's warnings (doubts about the data), for the user.
    pub fn warnings(&self) -> impl Iterator<Item = &str> {
        self.fields
            .iter()
            .flat_map(|f| f.warnings.iter().map(String::as_str))
    }

    /// Drawn/skipped counts and FA/MD of all tensor fields together.
    pub fn field_stats(&self) -> FieldStats {
        let mut s = FieldStats::default();
        for f in &self.fields {
            s.merge(&f.stats);
        }
        s
    }

    /// Number of ellipsoids, listed and generated.
    pub fn ellipsoid_count(&self) -> usize {
        self.listed.len() + self.grids.iter().map(|g| g.count).sum::<usize>()
    }

    /// Every ellipsoid in scene order (the listed ones, then each grid's), generated on the
    /// fly for grids: a stream, not a vector.
    pub fn ellipsoids(&self) -> impl Iterator<Item = Ellipsoid> + '_ {
        self.listed
            .iter()
            .copied()
            .chain(self.grids.iter().flat_map(|g| g.iter()))
    }

    /// The ellipsoids' centres in the same order, without generating the grids' glyphs.
    pub fn ellipsoid_centers(&self) -> impl Iterator<Item = DVec3> + '_ {
        self.listed
            .iter()
            .map(|e| e.center)
            .chain(self.grids.iter().flat_map(|g| g.centers()))
    }

    /// All ellipsoids in one slice, for the CPU paths that index them (the accuracy tool's
    /// exact reference, at most a few thousand glyphs): borrowed when nothing is generated.
    pub fn ellipsoid_vec(&self) -> std::borrow::Cow<'_, [Ellipsoid]> {
        if self.grids.is_empty() {
            std::borrow::Cow::Borrowed(&self.listed)
        } else {
            std::borrow::Cow::Owned(self.ellipsoids().collect())
        }
    }

    /// Axis-aligned bounds of all glyphs, `None` for an empty scene.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        self.ellipsoids()
            .map(|e| e.bounds())
            .chain(self.cones.iter().map(|c| c.bounds()))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    }

    /// Centre and radius of a sphere around all glyphs (unit sphere at the origin if empty).
    pub fn bounding_sphere(&self) -> (DVec3, f64) {
        match self.bounds() {
            Some((lo, hi)) => ((lo + hi) * 0.5, ((hi - lo) * 0.5).length().max(1e-12)),
            None => (DVec3::ZERO, 1.0),
        }
    }

    /// The effects' parameters (README, "Effects"): the scene's reaches in units of the
    /// median largest radius of the ellipsoids, the scene's light or the default one of the camera as it is
    /// now (fixed in the world from then on).
    pub fn effect_params(&self) -> effects::EffectParams {
        // In a scene of cones alone the cones' half-sizes set the unit.
        let unit = effects::median(self.ellipsoids().map(|e| e.radii.max_element()).collect())
            .or_else(|| effects::median(self.cones.iter().map(|c| c.half_size).collect()))
            .unwrap_or(1.0);
        effects::EffectParams::with_reaches(unit, self.effect_light(), self.reaches)
    }

    /// The direction towards the light the effects use (not normalised): the scene's `light`,
    /// else the default over the camera's shoulder.
    pub fn effect_light(&self) -> DVec3 {
        self.light.unwrap_or_else(|| {
            let (f, r, u) = self.camera_or_default().basis();
            effects::default_light(f, r, u)
        })
    }

    /// The scene's camera, or one on +z looking at the centre that frames the bounding sphere.
    pub fn camera_or_default(&self) -> Camera {
        self.camera.unwrap_or_else(|| {
            let (c, r) = self.bounding_sphere();
            let fov: f64 = 40.0;
            let dist = r / (fov.to_radians() * 0.5).sin() * 1.02;
            Camera {
                eye: c + DVec3::Z * dist,
                target: c,
                up: DVec3::Y,
                fov_y_deg: fov,
                projection: Projection::Perspective,
            }
        })
    }
}

/// Colour of an ellipsoid given without one: direction colour with the FA of its radii, as if
/// the radii were eigenvalues.
fn default_color(e1: DVec3, radii: DVec3) -> Vec3 {
    tensor::direction_color(e1, tensor::fractional_anisotropy(radii.to_array()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const ONE: &str = r#"{"camera": {"eye": [0, 0, 12], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 40},
        "background": [0, 0, 0], "size": [64, 48],
        "glyphs": [{"type": "ellipsoid", "center": [0, 0, 0],
                    "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "radii": [1.5, 0.5, 0.2],
                    "color": [1, 0.6, 0.2]},
                   {"type": "tensor_grid", "count": 8, "seed": 7, "spacing": 1.0}]}"#;

    #[test]
    fn parses_the_readme_example() {
        let s = Scene::from_json(ONE).unwrap();
        assert_eq!(s.ellipsoid_vec().len(), 9);
        assert_eq!(s.size, Some((64, 48)));
    }

    fn err(text: &str) -> String {
        Scene::from_json(text).unwrap_err().to_string()
    }

    #[test]
    fn unknown_fields_are_named() {
        let e = err(r#"{"glyphs": [], "colour": 1}"#);
        assert!(e.contains("unknown field `colour`"), "{e}");
        let e = err(
            r#"{"glyphs": [{"type": "ellipsoid", "center": [0,0,0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": [1,1,1], "size": 3}]}"#,
        );
        assert!(e.contains("unknown field `size`"), "{e}");
    }

    #[test]
    fn bad_glyphs_are_named() {
        let e = err(
            r#"{"glyphs": [{"type": "ellipsoid", "center": [0,0,0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": [1,0,1]}]}"#,
        );
        assert!(e.contains("glyphs[0]") && e.contains("radii"), "{e}");
        let e = err(
            r#"{"glyphs": [{"type": "ellipsoid", "center": [0,0,0], "axes": [[1,0,0],[1,0,0],[0,0,1]], "radii": [1,1,1]}]}"#,
        );
        assert!(e.contains("orthogonal"), "{e}");
        let e = err(
            r#"{"glyphs": [{"type": "ellipsoid", "center": [NaN,0,0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": [1,1,1]}]}"#,
        );
        assert!(e.contains("NaN"), "{e}");
    }

    /// `"projection"` with eye/target, with a view, and a wrong name refused by name.
    #[test]
    fn camera_projection() {
        let s = Scene::from_json(&ONE.replace(
            r#""fov_y_deg": 40"#,
            r#""fov_y_deg": 40, "projection": "orthographic""#,
        ))
        .unwrap();
        let c = s.camera.unwrap();
        assert_eq!(c.projection, Projection::Orthographic);
        assert_eq!(c.eye, DVec3::new(0.0, 0.0, 12.0));
        assert_eq!(
            Scene::from_json(ONE).unwrap().camera.unwrap().projection,
            Projection::Perspective
        );
        let v = Scene::from_json(
            r#"{"camera": {"view": "coronal", "projection": "orthographic"}, "glyphs": [
                {"type": "tensor_grid", "count": 8, "seed": 7, "spacing": 1.0}]}"#,
        )
        .unwrap();
        let c = v.camera.unwrap();
        assert_eq!(c.projection, Projection::Orthographic);
        assert!((c.basis().0 - DVec3::Y).length() < 1e-12);
        let e = err(&ONE.replace(r#""fov_y_deg": 40"#, r#""projection": "fisheye""#));
        assert!(e.contains("projection") && e.contains("fisheye"), "{e}");
    }
}
