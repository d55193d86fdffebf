//! Shared test helpers: output folders, a validated device context, a CPU ray caster
//! (analytic ray–ellipsoid in f64, its own implementation of the camera contract), image
//! comparison.
//!
//! Said plainly: the ray–ellipsoid solver below is the same formulation as the engine's exact
//! reference (`accuracy/exact.rs`: unit-sphere frame, solved about the point of closest
//! approach) written a second time, not a different method. It is independent of everything
//! the GPU tests check (shaders, packing, proxies, camera and depth conventions), and the
//! formulation itself is checked against closed-form cases (spheres, axis-aligned rays) in
//! the engine's unit tests; a bug shared by the two copies would not be caught here.
//!
//! These compile in both packages (the engine's GPU tests and the CLI's); what needs the
//! `glyphmarch` binary is in `binary.rs`, which only the CLI's tests include.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::DVec3;
use glyphmarch::{Context, ContextOptions, Ellipsoid, RenderedImage};

/// `target/test-output/PATH` in the workspace, created if missing: where a test writes its
/// inputs and outputs, kept for a person to look at after a failure.
pub fn output_dir(path: impl AsRef<Path>) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/test-output")
        .join(path);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// [`output_dir`], emptied first: for checks that files of an earlier run would fool.
pub fn fresh_output_dir(path: impl AsRef<Path>) -> PathBuf {
    let dir = output_dir(path);
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A JSON file the code under test wrote (`summary.json`, `accuracy.json`).
pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A right-handed orthonormal frame whose first axis is along `d`.
pub fn frame_along(d: DVec3) -> [DVec3; 3] {
    let e1 = d.normalize();
    let helper = if e1.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let e2 = e1.cross(helper).normalize();
    [e1, e2, e1.cross(e2)]
}

/// A device context with the Khronos validation layer on (tests always validate).
pub fn context() -> Arc<Context> {
    Context::new(&ContextOptions {
        validation: true,
        ..Default::default()
    })
    .expect("a Vulkan device with VK_LAYER_KHRONOS_validation (install mesa-vulkan-drivers and vulkan-validationlayers)")
}

/// An ellipsoid at `center` whose axes are `rotation`'s columns.
pub fn rotated_ellipsoid(
    center: DVec3,
    rotation: glam::DQuat,
    radii: DVec3,
    color: glam::Vec3,
) -> Ellipsoid {
    let m = glam::DMat3::from_quat(rotation);
    Ellipsoid {
        center,
        axes: [m.x_axis, m.y_axis, m.z_axis],
        radii,
        color,
    }
}

/// Asserts that the validation layer reported no errors and no warnings during the test.
pub fn assert_clean(ctx: &Context) {
    let v = ctx.validation();
    assert_eq!(
        (v.errors(), v.warnings()),
        (0, 0),
        "validation messages: {:#?}",
        v.messages()
    );
}

/// `../shared/data` from the repository root, or $GLYPHMARCH_DATA. `None` (with a note on
/// stderr) when it is missing outside CI; under CI=true a missing directory fails the test.
pub fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("GLYPHMARCH_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"))
        });
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "test data not found at {} (set GLYPHMARCH_DATA); under CI it must exist",
            dir.display()
        );
    }
    eprintln!(
        "SKIPPED: test data not found at {}; this test did not run",
        dir.display()
    );
    None
}

/// The camera contract (README, "Camera"), written out independently of the engine: a pinhole,
/// or with `orthographic` parallel rays along the view direction from the eye's plane, the
/// view 2·|target − eye|·tan(fov/2) high.
#[derive(Clone, Copy, Debug)]
pub struct PinholeCamera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    pub fov_y_deg: f64,
    pub orthographic: bool,
}

impl PinholeCamera {
    /// The engine camera's numbers (its projection included).
    pub fn of(c: &glyphmarch::Camera) -> Self {
        PinholeCamera {
            eye: c.eye,
            target: c.target,
            up: c.up,
            fov_y_deg: c.fov_y_deg,
            orthographic: c.projection == glyphmarch::scene::Projection::Orthographic,
        }
    }

    /// The unit direction of pixel (i, j)'s ray.
    pub fn ray(&self, i: u32, j: u32, w: u32, h: u32) -> DVec3 {
        self.ray_from(i, j, w, h).1
    }

    /// (origin, unit direction) of pixel (i, j)'s ray.
    pub fn ray_from(&self, i: u32, j: u32, w: u32, h: u32) -> (DVec3, DVec3) {
        let f = (self.target - self.eye).normalize();
        let r = f.cross(self.up).normalize();
        let u = r.cross(f);
        let nx = 2.0 * (i as f64 + 0.5) / w as f64 - 1.0;
        let ny = 1.0 - 2.0 * (j as f64 + 0.5) / h as f64;
        let t = (self.fov_y_deg.to_radians() / 2.0).tan();
        let aspect = w as f64 / h as f64;
        if self.orthographic {
            let half = (self.target - self.eye).length() * t;
            (self.eye + nx * half * aspect * r + ny * half * u, f)
        } else {
            (self.eye, (f + nx * t * aspect * r + ny * t * u).normalize())
        }
    }

    pub fn forward(&self) -> DVec3 {
        (self.target - self.eye).normalize()
    }

    /// Pixel (column, row) where a world point projects, if in front of the camera.
    pub fn project(&self, p: DVec3, w: u32, h: u32) -> Option<(u32, u32)> {
        let f = self.forward();
        let r = f.cross(self.up).normalize();
        let u = r.cross(f);
        let v = p - self.eye;
        let z = v.dot(f);
        if z <= 0.0 {
            return None;
        }
        let t = (self.fov_y_deg.to_radians() / 2.0).tan();
        // Half the view's height at p: z·t, or (orthographic) |target − eye|·t at every depth.
        let half = if self.orthographic {
            (self.target - self.eye).length() * t
        } else {
            z * t
        };
        let nx = v.dot(r) / (half * w as f64 / h as f64);
        let ny = v.dot(u) / half;
        let i = ((nx + 1.0) / 2.0 * w as f64).floor();
        let j = ((1.0 - ny) / 2.0 * h as f64).floor();
        (i >= 0.0 && j >= 0.0 && i < w as f64 && j < h as f64).then_some((i as u32, j as u32))
    }
}

/// First intersection t > t_min of the ray eye + t·dir with an ellipsoid (f64, in the
/// unit-sphere frame, solved about the ray's point of closest approach to the centre so that
/// thin glyphs far away do not cancel b² − ac).
pub fn intersect(e: &Ellipsoid, eye: DVec3, dir: DVec3, t_min: f64) -> Option<f64> {
    let to = |v: DVec3| {
        DVec3::new(
            v.dot(e.axes[0]) / e.radii.x,
            v.dot(e.axes[1]) / e.radii.y,
            v.dot(e.axes[2]) / e.radii.z,
        )
    };
    let o = to(eye - e.center);
    let d = to(dir);
    let a = d.dot(d);
    let s = -o.dot(d) / a;
    let foot = o + s * d;
    let h2 = 1.0 - foot.dot(foot);
    if h2 < 0.0 {
        return None;
    }
    let half = (h2 / a).sqrt();
    let (t0, t1) = (s - half, s + half);
    if t0 > t_min {
        Some(t0)
    } else if t1 > t_min {
        Some(t1)
    } else {
        None
    }
}

/// What the exact ray caster sees at one pixel.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub glyph: usize,
    pub t: f64,
    /// Distance along the view direction (what depth buffers store).
    pub view_depth: f64,
    /// Gap to the second-nearest surface along the ray (∞ when only one).
    pub gap: f64,
}

pub fn raycast(
    cam: &PinholeCamera,
    glyphs: &[Ellipsoid],
    w: u32,
    h: u32,
    near: f64,
) -> Vec<Option<Hit>> {
    let f = cam.forward();
    let mut out = Vec::with_capacity((w * h) as usize);
    for j in 0..h {
        for i in 0..w {
            let (o, d) = cam.ray_from(i, j, w, h);
            let t_min = near / d.dot(f);
            let mut best: Option<Hit> = None;
            for (g, e) in glyphs.iter().enumerate() {
                if let Some(t) = intersect(e, o, d, t_min) {
                    match &mut best {
                        Some(b) if t < b.t => {
                            b.gap = b.t - t;
                            b.glyph = g;
                            b.t = t;
                            b.view_depth = t * d.dot(f);
                        }
                        Some(b) => b.gap = b.gap.min(t - b.t),
                        None => {
                            best = Some(Hit {
                                glyph: g,
                                t,
                                view_depth: t * d.dot(f),
                                gap: f64::INFINITY,
                            })
                        }
                    }
                }
            }
            out.push(best);
        }
    }
    out
}

/// Coverage comparison of a rendered mask against the exact one.
#[derive(Debug)]
pub struct MaskDiff {
    pub iou: f64,
    pub missing: usize,
    pub extra: usize,
    /// Mismatched pixels that are not next to a silhouette of the exact mask.
    pub interior_mismatches: usize,
}

pub fn compare_masks(got: &[bool], want: &[bool], w: u32, h: u32) -> MaskDiff {
    let (mut inter, mut union, mut missing, mut extra, mut interior) = (0, 0, 0, 0, 0);
    let at = |i: i64, j: i64| -> Option<bool> {
        (i >= 0 && j >= 0 && i < w as i64 && j < h as i64)
            .then(|| want[(j * w as i64 + i) as usize])
    };
    for j in 0..h as i64 {
        for i in 0..w as i64 {
            let k = (j * w as i64 + i) as usize;
            let (g, t) = (got[k], want[k]);
            if g && t {
                inter += 1;
            }
            if g || t {
                union += 1;
            }
            if g != t {
                if t {
                    missing += 1;
                } else {
                    extra += 1;
                }
                // A silhouette pixel has a neighbour of the other class in the exact mask.
                let boundary = [
                    (-1, 0),
                    (1, 0),
                    (0, -1),
                    (0, 1),
                    (-1, -1),
                    (1, 1),
                    (-1, 1),
                    (1, -1),
                ]
                .iter()
                .any(|(di, dj)| at(i + di, j + dj).is_some_and(|n| n != t));
                if !boundary {
                    interior += 1;
                }
            }
        }
    }
    MaskDiff {
        iou: if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        },
        missing,
        extra,
        interior_mismatches: interior,
    }
}

/// Where the GPU image covers pixels (colour differs from the background).
pub fn coverage(img: &RenderedImage, background: [f32; 3]) -> Vec<bool> {
    img.coverage(background)
}

/// Saves the image under target/test-output/ for a person to look at when a test fails.
pub fn save_for_inspection(img: &RenderedImage, name: &str) -> PathBuf {
    let path = output_dir("").join(format!("{name}.png"));
    let _ = img.save_png(&path);
    path
}

/// An RGBA8 image read back from a PNG the CLI wrote.
pub struct Png {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

pub fn read_png(path: &Path) -> Png {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgba, "{}", path.display());
    buf.truncate(info.buffer_size());
    Png {
        width: info.width,
        height: info.height,
        rgba: buf,
    }
}

/// The extreme cones every effect is tested on: a fan of half-angles 0.05°, 3°, 30° and 89.9°
/// (`spacing` apart, seen from `distance`), the same fan at 1e-6 and 1e6, a cone seen along its
/// axis, and the eye inside a wide cone. (name, cones, camera), the cones in one colour.
pub fn extreme_cone_cases(
    spacing: f64,
    distance: f64,
) -> Vec<(
    &'static str,
    Vec<glyphmarch::scene::Cone>,
    glyphmarch::Camera,
)> {
    use glyphmarch::scene::Cone;
    let color = glam::Vec3::new(0.9, 0.7, 0.4);
    let cone = |center: DVec3, axis: DVec3, theta: f64, s: f64| {
        let cone = Cone {
            center,
            axes: frame_along(axis),
            half_angle_deg: theta,
            half_size: s,
            color,
        };
        cone.validate("test cone").unwrap();
        cone
    };
    let fan = |scale: f64| -> Vec<Cone> {
        [0.05, 3.0, 30.0, 89.9]
            .iter()
            .enumerate()
            .map(|(k, &theta)| {
                let c = DVec3::new((k as f64 - 1.5) * spacing, 0.2 * k as f64 - 0.3, 0.0) * scale;
                let axis = DVec3::new(0.3 + 0.2 * k as f64, 1.0, 0.4 - 0.3 * k as f64);
                cone(c, axis, theta, 0.5 * scale)
            })
            .collect()
    };
    let cam =
        |eye: DVec3, target: DVec3| glyphmarch::Camera::new(eye, target, DVec3::Y, 40.0).unwrap();
    let eye = DVec3::new(0.5, 1.0, distance);
    vec![
        ("fan", fan(1.0), cam(eye, DVec3::ZERO)),
        ("tiny", fan(1e-6), cam(eye * 1e-6, DVec3::ZERO)),
        ("huge", fan(1e6), cam(eye * 1e6, DVec3::ZERO)),
        (
            "along the axis",
            vec![cone(DVec3::ZERO, DVec3::Z, 25.0, 1.0)],
            cam(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO),
        ),
        (
            "eye inside",
            vec![cone(DVec3::ZERO, DVec3::Z, 60.0, 3.0)],
            cam(DVec3::new(0.0, 0.1, 2.0), DVec3::new(0.3, 0.0, -1.0)),
        ),
    ]
}

/// The extremes every effect is tested on: needles (500:1), disks (10⁴:1), glyphs of 1e-9 and
/// 1e8, a glyph 10⁶ times larger beside tiny ones, the eye inside a glyph. (name, glyphs,
/// camera), the glyphs in one colour.
pub fn extreme_cases() -> Vec<(&'static str, Vec<Ellipsoid>, glyphmarch::Camera)> {
    use glam::{DQuat, Vec3};
    let color = Vec3::new(0.9, 0.7, 0.4);
    let rot = DQuat::from_euler(glam::EulerRot::XYZ, 0.4, 0.7, 0.2);
    let row = |n: usize, step: DVec3, radii: DVec3, scale: f64| -> Vec<Ellipsoid> {
        (0..n)
            .map(|k| {
                let r = DQuat::from_rotation_z(0.3 * k as f64) * rot;
                let c = step * (k as f64 - (n as f64 - 1.0) / 2.0) * scale;
                rotated_ellipsoid(c, r, radii * scale, color)
            })
            .collect()
    };
    let cam =
        |eye: DVec3, target: DVec3| glyphmarch::Camera::new(eye, target, DVec3::Y, 40.0).unwrap();
    let mut mixed = row(
        9,
        DVec3::new(1.0, 0.3, 0.2),
        DVec3::new(0.6, 0.4, 0.3),
        1e-3,
    );
    mixed.push(rotated_ellipsoid(
        DVec3::new(0.0, -1e3, 0.0),
        rot,
        DVec3::splat(999.0),
        color,
    ));
    let mut inside = row(5, DVec3::new(1.2, 0.0, 0.0), DVec3::new(0.5, 0.4, 0.3), 1.0);
    inside.push(rotated_ellipsoid(
        DVec3::new(0.0, 0.0, 2.0),
        DQuat::IDENTITY,
        DVec3::new(3.0, 3.0, 1.0),
        color,
    ));
    vec![
        (
            "needles",
            row(
                7,
                DVec3::new(0.15, 0.03, 0.0),
                DVec3::new(0.5, 1e-3, 1e-3),
                1.0,
            ),
            cam(DVec3::new(0.0, 0.15, 0.9), DVec3::ZERO),
        ),
        (
            "disks",
            row(
                7,
                DVec3::new(0.0, 0.25, 0.1),
                DVec3::new(1.0, 1.0, 1e-4),
                1.0,
            ),
            cam(DVec3::new(0.5, 1.0, 5.0), DVec3::ZERO),
        ),
        (
            "tiny",
            row(
                9,
                DVec3::new(1.0, 0.3, 0.2),
                DVec3::new(0.6, 0.4, 0.3),
                1e-9,
            ),
            cam(DVec3::new(0.0, 1e-9, 9e-9), DVec3::ZERO),
        ),
        (
            "huge",
            row(9, DVec3::new(1.0, 0.3, 0.2), DVec3::new(0.6, 0.4, 0.3), 1e8),
            cam(DVec3::new(0.0, 1e8, 9e8), DVec3::ZERO),
        ),
        (
            "huge beside tiny",
            mixed,
            cam(DVec3::new(0.0, 0.002, 0.012), DVec3::ZERO),
        ),
        (
            "eye inside a glyph",
            inside,
            cam(DVec3::new(0.0, 0.0, 2.2), DVec3::ZERO),
        ),
    ]
}
