//! The camera contract (README, "Camera"): a pinhole at `eye` looking at `target`, or an
//! orthographic camera on the plane through `eye` facing `target`.
//!
//! forward f = normalize(target − eye), right r = normalize(f × up), true up u = r × f.
//! Pixel (column i, row j; row 0 at the top) shows the ray through its centre:
//! ndc = (2(i + ½)/W − 1, 1 − 2(j + ½)/H), t = tan(fov/2);
//! perspective: origin = eye, dir = normalize(f + ndc.x·t·(W/H)·r + ndc.y·t·u);
//! orthographic: origin = eye + ndc.x·(h/2)·(W/H)·r + ndc.y·(h/2)·u, dir = f, where
//! h = 2·|target − eye|·t is the view's height in world units: the height the perspective
//! camera shows at the target's distance, so switching projection keeps the target's framing.
//! Either way only points at view depth f·(p − eye) ≥ near show.

use glam::{DMat3, DVec3, Mat4, Vec4};

use crate::error::{Error, Result};

/// How pixels map to rays (module docs give both rules).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Projection {
    /// Rays from the eye, spread over the field of view.
    #[default]
    Perspective,
    /// Parallel rays along the view direction from the plane through the eye; the view's
    /// height is [`Camera::ortho_height`].
    Orthographic,
}

impl Projection {
    /// The name the scene JSON and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            Projection::Perspective => "perspective",
            Projection::Orthographic => "orthographic",
        }
    }
}

impl std::str::FromStr for Projection {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "perspective" => Ok(Projection::Perspective),
            "orthographic" | "ortho" => Ok(Projection::Orthographic),
            _ => Err(Error::Scene(format!(
                "camera: unknown projection {s:?} (perspective or orthographic)"
            ))),
        }
    }
}

/// How reversed-Z depth encodes the view depth z = f·(p − eye): perspective
/// depth = near / z (infinite far plane); orthographic depth = (far − z) / (far − near), affine
/// in z as an orthographic rasterizer interpolates it (the far plane bounds the scene). Both
/// map near to 1 and fall with z; 0 is "nothing drawn".
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DepthMap {
    /// depth = near / z.
    Perspective {
        /// Near-plane distance.
        near: f64,
    },
    /// depth = (far − z) / (far − near).
    Orthographic {
        /// Near-plane distance from the eye's plane.
        near: f64,
        /// Far-plane distance (beyond everything in the scene).
        far: f64,
    },
}

impl DepthMap {
    /// The near-plane distance.
    pub fn near(&self) -> f64 {
        match *self {
            DepthMap::Perspective { near } | DepthMap::Orthographic { near, .. } => near,
        }
    }

    /// Reversed-Z depth of view depth `z`.
    pub fn depth(&self, z: f64) -> f64 {
        match *self {
            DepthMap::Perspective { near } => near / z,
            DepthMap::Orthographic { near, far } => (far - z) / (far - near),
        }
    }

    /// View depth of a stored depth; `None` for 0 (nothing drawn).
    pub fn view_depth(&self, depth: f32) -> Option<f64> {
        (depth > 0.0).then(|| match *self {
            DepthMap::Perspective { near } => near / depth as f64,
            DepthMap::Orthographic { near, far } => far - depth as f64 * (far - near),
        })
    }
}

/// A camera in world coordinates (module docs give the pixel-to-ray rules).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Centre of projection.
    pub eye: DVec3,
    /// Point the view direction passes through (only its direction from `eye` matters).
    pub target: DVec3,
    /// Roughly up; any length, not parallel to the view direction (made orthogonal in
    /// [`Camera::basis`]).
    pub up: DVec3,
    /// Vertical field of view in degrees, in (0, 180); the horizontal one follows from the
    /// image's aspect ratio. Orthographic: sets the view's height with the target's distance
    /// ([`Camera::ortho_height`]).
    pub fov_y_deg: f64,
    /// Perspective or orthographic.
    pub projection: Projection,
}

impl Camera {
    /// A checked camera (see [`Camera::validate`]).
    pub fn new(eye: DVec3, target: DVec3, up: DVec3, fov_y_deg: f64) -> Result<Self> {
        let c = Camera {
            eye,
            target,
            up,
            fov_y_deg,
            projection: Projection::Perspective,
        };
        c.validate()?;
        Ok(c)
    }

    /// Errors unless the numbers are finite and eye and target within ±10× the scene's
    /// coordinate limit, eye and target differ, up is neither zero nor parallel to the view,
    /// and fov_y_deg is in (0, 180).
    pub fn validate(&self) -> Result<()> {
        let finite = self.eye.is_finite() && self.target.is_finite() && self.up.is_finite();
        if !finite {
            return Err(Error::Scene(
                "camera: eye, target and up must be finite numbers".into(),
            ));
        }
        // Ten times the scene's coordinate limit, so any scene can be seen from outside it.
        let limit = 10.0 * super::glyph::MAX_COORDINATE;
        if self.eye.abs().max_element() > limit || self.target.abs().max_element() > limit {
            return Err(Error::Scene(format!(
                "camera: eye and target coordinates must be within ±{limit:e}"
            )));
        }
        let f = self.target - self.eye;
        if f.length() <= f64::EPSILON * self.eye.length().max(1.0) {
            return Err(Error::Scene(
                "camera: eye and target are the same point".into(),
            ));
        }
        if f.normalize().cross(self.up).length() < 1e-9 || self.up.length() == 0.0 {
            return Err(Error::Scene(
                "camera: up is zero or parallel to the view direction".into(),
            ));
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(Error::Scene(format!(
                "camera: fov_y_deg must be in (0, 180), got {}",
                self.fov_y_deg
            )));
        }
        Ok(())
    }

    /// The same camera with `projection`.
    pub fn with_projection(self, projection: Projection) -> Camera {
        Camera { projection, ..self }
    }

    /// The orthographic view's height in world units: 2·|target − eye|·tan(fov/2).
    pub fn ortho_height(&self) -> f64 {
        2.0 * (self.target - self.eye).length() * (self.fov_y_deg.to_radians() * 0.5).tan()
    }

    /// Image pixels per world unit, for a length across the view at view depth `z` in an image
    /// `height` pixels tall (orthographic: the same at every depth).
    pub fn pixels_per_unit(&self, z: f64, height: u32) -> f64 {
        let t = (self.fov_y_deg.to_radians() * 0.5).tan();
        match self.projection {
            Projection::Perspective => height as f64 * 0.5 / (t * z),
            Projection::Orthographic => height as f64 / self.ortho_height(),
        }
    }

    /// The depth encoding for a near plane (and, orthographic, a far plane).
    pub fn depth_map(&self, near: f64, far: f64) -> DepthMap {
        match self.projection {
            Projection::Perspective => DepthMap::Perspective { near },
            Projection::Orthographic => DepthMap::Orthographic { near, far },
        }
    }

    /// (forward, right, true up), orthonormal and right-handed.
    pub fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let f = (self.target - self.eye).normalize();
        let r = f.cross(self.up).normalize();
        let u = r.cross(f);
        (f, r, u)
    }

    /// The unit ray direction through the centre of pixel (i, j) of a W×H image (from
    /// [`Camera::ray_origin`]; orthographic: the view direction).
    pub fn ray(&self, i: f64, j: f64, width: u32, height: u32) -> DVec3 {
        self.pixel_ray(i, j, width, height).1
    }

    /// Where the ray through pixel (i, j) starts: the eye, or (orthographic) its point on the
    /// eye's plane.
    pub fn ray_origin(&self, i: f64, j: f64, width: u32, height: u32) -> DVec3 {
        self.pixel_ray(i, j, width, height).0
    }

    /// (origin, unit direction) of the ray through the centre of pixel (i, j) of a W×H image.
    pub fn pixel_ray(&self, i: f64, j: f64, width: u32, height: u32) -> (DVec3, DVec3) {
        let (f, r, u) = self.basis();
        let (w, h) = (width as f64, height as f64);
        let ndc_x = 2.0 * (i + 0.5) / w - 1.0;
        let ndc_y = 1.0 - 2.0 * (j + 0.5) / h;
        let t = (self.fov_y_deg.to_radians() * 0.5).tan();
        match self.projection {
            Projection::Perspective => (
                self.eye,
                (f + ndc_x * t * (w / h) * r + ndc_y * t * u).normalize(),
            ),
            Projection::Orthographic => {
                let half = 0.5 * self.ortho_height();
                (self.eye + ndc_x * half * (w / h) * r + ndc_y * half * u, f)
            }
        }
    }

    /// The view depth f·(p − eye) of a world point.
    pub fn view_depth(&self, p: DVec3) -> f64 {
        (p - self.eye).dot(self.basis().0)
    }

    /// The same camera turned by `angle` radians about the axis `axis` through `pivot`.
    pub fn orbit(&self, pivot: DVec3, axis: DVec3, angle: f64) -> Camera {
        let rot = DMat3::from_axis_angle(axis.normalize(), angle);
        Camera {
            eye: pivot + rot * (self.eye - pivot),
            target: pivot + rot * (self.target - pivot),
            up: rot * self.up,
            fov_y_deg: self.fov_y_deg,
            projection: self.projection,
        }
    }

    /// World (relative to `origin`) → Vulkan clip space, reversed-Z as `depth` says.
    /// Perspective: an infinite far plane, depth = near / (distance along forward): near maps to
    /// 1, infinity to 0, so f32 depth keeps ~7 significant digits at every distance.
    /// Orthographic: clip w = 1 and depth affine from near (1) to far (0). Clip y is negated so
    /// that row 0 is the top of the image, as the contract says.
    pub fn view_proj(&self, origin: DVec3, depth: DepthMap, width: u32, height: u32) -> Mat4 {
        let (f, r, u) = self.basis();
        let eye = self.eye - origin;
        // View space: x = right, y = up, z = −forward (right-handed, looking down −z).
        let view = glam::DMat4::from_cols(
            glam::DVec4::new(r.x, u.x, -f.x, 0.0),
            glam::DVec4::new(r.y, u.y, -f.y, 0.0),
            glam::DVec4::new(r.z, u.z, -f.z, 0.0),
            glam::DVec4::new(-r.dot(eye), -u.dot(eye), f.dot(eye), 1.0),
        );
        let t = (self.fov_y_deg.to_radians() * 0.5).tan();
        let aspect = width as f64 / height as f64;
        let proj = match depth {
            DepthMap::Perspective { near } => {
                let (sx, sy) = (1.0 / (t * aspect), 1.0 / t);
                glam::DMat4::from_cols(
                    glam::DVec4::new(sx, 0.0, 0.0, 0.0),
                    glam::DVec4::new(0.0, -sy, 0.0, 0.0),
                    glam::DVec4::new(0.0, 0.0, 0.0, -1.0),
                    glam::DVec4::new(0.0, 0.0, near, 0.0),
                )
            }
            DepthMap::Orthographic { near, far } => {
                // View z is −(view depth): depth = (far + z_view) / (far − near).
                let half = 0.5 * self.ortho_height();
                let (sx, sy) = (1.0 / (half * aspect), 1.0 / half);
                let span = far - near;
                glam::DMat4::from_cols(
                    glam::DVec4::new(sx, 0.0, 0.0, 0.0),
                    glam::DVec4::new(0.0, -sy, 0.0, 0.0),
                    glam::DVec4::new(0.0, 0.0, 1.0 / span, 0.0),
                    glam::DVec4::new(0.0, 0.0, far / span, 1.0),
                )
            }
        };
        (proj * view).as_mat4()
    }
}

/// Push-constant block shared by every glyph shader (`shaders/common/frame.glsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameConstants {
    /// [`Camera::view_proj`], column-major: world relative to the scene origin → clip space.
    pub view_proj: [[f32; 4]; 4],
    /// xyz: eye relative to the scene origin; w: near-plane distance.
    pub eye_near: [f32; 4],
    /// Unit forward (view) direction.
    pub forward: [f32; 3],
    /// Perspective: pixels per world unit at distance 1 along the view direction
    /// (H/2 / tan(fov/2)): the level of detail by projected size divides by the distance.
    /// Orthographic: pixels per world unit at every depth (H / [`Camera::ortho_height`]).
    pub pixels_per_unit: f32,
    /// rgb: background colour; a: 1.
    pub background: [f32; 4],
}

impl FrameConstants {
    /// The constants of one frame of `camera`, positions relative to `origin` (the scene's
    /// f32 origin), for an image of `size` pixels with depth encoded as `depth` says (its kind
    /// matching the camera's projection).
    pub fn new(
        camera: &Camera,
        origin: DVec3,
        depth: DepthMap,
        size: (u32, u32),
        background: [f32; 3],
    ) -> Self {
        let (f, _, _) = camera.basis();
        let eye = (camera.eye - origin).as_vec3();
        FrameConstants {
            view_proj: camera
                .view_proj(origin, depth, size.0, size.1)
                .to_cols_array_2d(),
            eye_near: Vec4::new(eye.x, eye.y, eye.z, depth.near() as f32).to_array(),
            forward: [f.x as f32, f.y as f32, f.z as f32],
            pixels_per_unit: camera.pixels_per_unit(1.0, size.1) as f32,
            background: [background[0], background[1], background[2], 1.0],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_pixel_looks_forward() {
        let c = Camera::new(DVec3::new(0., 0., 12.), DVec3::ZERO, DVec3::Y, 40.0).unwrap();
        // Even-sized image: the centre lies between pixels; average the four around it.
        let d = (c.ray(255., 255., 512, 512)
            + c.ray(256., 255., 512, 512)
            + c.ray(255., 256., 512, 512)
            + c.ray(256., 256., 512, 512))
        .normalize();
        assert!((d - DVec3::new(0., 0., -1.)).length() < 1e-12);
    }

    /// The push-constant block as `shaders/common/frame.glsl` lays it out (std430): the vec3
    /// `forward` and the float after it share one 16-byte slot; the splat's raster half appends
    /// two addresses and must stay within 128 bytes.
    #[test]
    fn frame_constants_match_the_glsl_block() {
        use std::mem::{offset_of, size_of};
        assert_eq!(offset_of!(FrameConstants, eye_near), 64);
        assert_eq!(offset_of!(FrameConstants, forward), 80);
        assert_eq!(offset_of!(FrameConstants, pixels_per_unit), 92);
        assert_eq!(offset_of!(FrameConstants, background), 96);
        assert_eq!(size_of::<FrameConstants>(), 112);
    }

    /// The splat pushes rows 0, 1 and 3 of the matrix and takes row 3's xyz as the unit
    /// forward direction (clip w = view distance): the frame's `forward`, bit for bit.
    #[test]
    fn clip_w_row_is_the_forward_direction() {
        let c = Camera::new(
            DVec3::new(3., -2., 7.),
            DVec3::new(0.4, 0.1, -1.),
            DVec3::new(0.2, 1., 0.1),
            48.0,
        )
        .unwrap();
        let depth = DepthMap::Perspective { near: 0.05 };
        let k = FrameConstants::new(&c, DVec3::new(1., 1., 1.), depth, (500, 300), [0.; 3]);
        let row3 = Mat4::from_cols_array_2d(&k.view_proj).row(3);
        assert_eq!(
            row3.truncate().to_array(),
            [k.forward[0], k.forward[1], k.forward[2]]
        );
    }

    #[test]
    fn projection_matches_the_ray_contract() {
        let c = Camera::new(
            DVec3::new(1., 2., 9.),
            DVec3::new(0.5, -0.2, 0.),
            DVec3::new(0.1, 1., 0.),
            55.0,
        )
        .unwrap();
        let (w, h) = (320u32, 200u32);
        let m = c
            .view_proj(DVec3::ZERO, DepthMap::Perspective { near: 0.01 }, w, h)
            .as_dmat4();
        for &(i, j) in &[(0.0, 0.0), (319.0, 199.0), (100.0, 37.0)] {
            let p = c.eye + 5.0 * c.ray(i, j, w, h);
            let clip = m * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            // Vulkan framebuffer: x = (ndc.x + 1)/2·W, y = (ndc.y + 1)/2·H (y down).
            let px = (ndc.x + 1.0) * 0.5 * w as f64 - 0.5;
            let py = (ndc.y + 1.0) * 0.5 * h as f64 - 0.5;
            assert!((px - i).abs() < 1e-3 && (py - j).abs() < 1e-3, "{px} {py}");
            let (f, _, _) = c.basis();
            let z = (p - c.eye).dot(f);
            assert!((ndc.z - 0.01 / z).abs() < 1e-9);
        }
    }

    /// The orthographic matrix puts each pixel's ray (origin on the eye's plane, direction f)
    /// on that pixel at every depth, with depth (far − z)/(far − near).
    #[test]
    fn orthographic_projection_matches_the_ray_contract() {
        let c = Camera::new(
            DVec3::new(1., 2., 9.),
            DVec3::new(0.5, -0.2, 0.),
            DVec3::new(0.1, 1., 0.),
            35.0,
        )
        .unwrap()
        .with_projection(Projection::Orthographic);
        let (w, h) = (320u32, 200u32);
        let map = c.depth_map(0.01, 40.0);
        let m = c.view_proj(DVec3::ZERO, map, w, h).as_dmat4();
        let (f, r, u) = c.basis();
        for &(i, j) in &[(0.0, 0.0), (319.0, 199.0), (100.0, 37.0)] {
            let (o, d) = c.pixel_ray(i, j, w, h);
            assert!((d - f).length() < 1e-15);
            assert!((o - c.eye).dot(f).abs() < 1e-12);
            for z in [0.5, 5.0, 30.0] {
                let clip = m * (o + z * d).extend(1.0);
                assert_eq!(clip.w, 1.0);
                let px = (clip.x + 1.0) * 0.5 * w as f64 - 0.5;
                let py = (clip.y + 1.0) * 0.5 * h as f64 - 0.5;
                assert!((px - i).abs() < 1e-3 && (py - j).abs() < 1e-3, "{px} {py}");
                assert!((clip.z - map.depth(z)).abs() < 1e-6);
                assert!((map.view_depth(clip.z as f32).unwrap() - z).abs() < 1e-4 * 40.0);
            }
        }
        // The view's height: the corner rays span it, and the target's framing is the
        // perspective camera's.
        let top = c.ray_origin(0.0, -0.5, w, h);
        let bottom = c.ray_origin(0.0, h as f64 - 0.5, w, h);
        assert!(((top - bottom).dot(u) - c.ortho_height()).abs() < 1e-9);
        assert!((top - bottom).dot(r).abs() < 1e-9);
        let dist = (c.target - c.eye).length();
        let persp = c.with_projection(Projection::Perspective);
        assert!((persp.pixels_per_unit(dist, h) - c.pixels_per_unit(1.0, h)).abs() < 1e-9);
        assert_eq!(map.depth(0.01), 1.0);
        assert_eq!(map.depth(40.0), 0.0);
    }

    #[test]
    fn bad_cameras_are_errors() {
        assert!(Camera::new(DVec3::ONE, DVec3::ONE, DVec3::Y, 40.).is_err());
        assert!(Camera::new(DVec3::Z, DVec3::ZERO, DVec3::Z, 40.).is_err());
        assert!(Camera::new(DVec3::Z, DVec3::ZERO, DVec3::Y, 0.).is_err());
        assert!(Camera::new(DVec3::Z, DVec3::ZERO, DVec3::Y, f64::NAN).is_err());
    }
}
