//! The exact image of a scene on the CPU: analytic ray–ellipsoid intersection in f64 for every
//! pixel, with glyphs binned into screen tiles so large scenes stay affordable.

use glam::DVec3;

use crate::scene::{Camera, Cone, Ellipsoid, Scene};

/// What the exact ray caster sees at one pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExactHit {
    /// Index of the glyph hit: ellipsoids first (scene order), then cones.
    pub glyph: u32,
    /// Distance along the view direction (what depth buffers store).
    pub view_depth: f64,
    /// Unit world normal, facing the eye.
    pub normal: DVec3,
    /// Largest radius of the glyph hit.
    pub size: f64,
}

/// First intersection t > t_min of eye + t·dir with `e`: the ray in the unit-sphere frame,
/// solved about its point of closest approach to the centre (Haines et al., "Precision
/// improvements for ray/sphere intersection", Ray Tracing Gems 2019): the textbook
/// discriminant b² − ac cancels catastrophically when the eye is far from a thin glyph in its
/// own units (λ ratios of 1e7 reach 1e30 in both terms).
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
    if a == 0.0 || !a.is_finite() {
        return None;
    }
    let s_closest = -o.dot(d) / a;
    let foot = o + s_closest * d;
    let h2 = 1.0 - foot.dot(foot);
    if h2 < 0.0 {
        return None;
    }
    let half = (h2 / a).sqrt();
    let (t0, t1) = (s_closest - half, s_closest + half);
    if t0 > t_min {
        Some(t0)
    } else if t1 > t_min {
        Some(t1)
    } else {
        None
    }
}

/// First entry t > t_min of eye + t·dir into a cone's solid {|(x,z)| cos θ ≤ |y| sin θ} ∩
/// [−s, s]³ (glyph frame: y = axes[0]), and the unit normal there.
pub fn intersect_cone(c: &Cone, eye: DVec3, dir: DVec3, t_min: f64) -> Option<(f64, DVec3)> {
    let frame = [c.axes[1], c.axes[0], c.axes[2]];
    let to = |v: DVec3| DVec3::new(v.dot(frame[0]), v.dot(frame[1]), v.dot(frame[2]));
    let (o, d, s) = (to(eye - c.center), to(dir), c.half_size);
    let (mut t0, mut t1) = (t_min, f64::INFINITY);
    let mut face = None;
    for k in 0..3 {
        if d[k] == 0.0 {
            if o[k].abs() > s {
                return None;
            }
            continue;
        }
        let (a, b) = ((-s - o[k]) / d[k], (s - o[k]) / d[k]);
        if a.min(b) > t0 {
            t0 = a.min(b);
            face = Some(k);
        }
        t1 = t1.min(a.max(b));
    }
    if t0 > t1 {
        return None;
    }
    let th = c.half_angle_deg.to_radians();
    let (c2, s2) = (th.cos().powi(2), th.sin().powi(2));
    let q = |t: f64| {
        let p = o + t * d;
        (p.x * p.x + p.z * p.z) * c2 - p.y * p.y * s2
    };
    let (qa, qb, qc) = (
        (d.x * d.x + d.z * d.z) * c2 - d.y * d.y * s2,
        2.0 * ((o.x * d.x + o.z * d.z) * c2 - o.y * d.y * s2),
        (o.x * o.x + o.z * o.z) * c2 - o.y * o.y * s2,
    );
    let mut cands = vec![t0];
    let disc = qb * qb - 4.0 * qa * qc;
    if qa != 0.0 && disc >= 0.0 {
        let r = -(qb + qb.signum() * disc.sqrt()) / 2.0;
        cands.extend([r / qa, if r != 0.0 { qc / r } else { f64::NAN }]);
    } else if qa == 0.0 && qb != 0.0 {
        cands.push(-qc / qb);
    }
    cands.retain(|&t| t > t0 && t < t1);
    cands.insert(0, t0);
    cands.sort_by(f64::total_cmp);
    cands.push(t1);
    let t = cands
        .windows(2)
        .find(|w| q(0.5 * (w[0] + w[1])) <= 0.0)
        .map(|w| w[0])?;
    let p = o + t * d;
    let local = match face {
        // Entering through a face of the clipping box (the ray starts inside the cone there).
        Some(k) if t == t0 && q(t) <= 0.0 => {
            let mut n = DVec3::ZERO;
            n[k] = p[k].signum();
            n
        }
        // Entering through the cone's surface: gradient of r cos θ − |y| sin θ.
        _ => {
            let r = (p.x * p.x + p.z * p.z).sqrt().max(1e-300);
            DVec3::new(
                p.x / r * th.cos(),
                -p.y.signum() * th.sin(),
                p.z / r * th.cos(),
            )
        }
    };
    let n = (frame[0] * local.x + frame[1] * local.y + frame[2] * local.z).normalize_or_zero();
    Some((t, n))
}

/// Normal of `e` at surface point `p`: the inverse transpose of R·Λ applied to the sphere's.
pub fn normal(e: &Ellipsoid, p: DVec3) -> DVec3 {
    let v = p - e.center;
    let g = (0..3)
        .map(|k| e.axes[k] * (v.dot(e.axes[k]) / (e.radii[k] * e.radii[k])))
        .fold(DVec3::ZERO, |a, b| a + b);
    g.normalize_or_zero()
}

const TILE: u32 = 16;

/// A scene's glyphs binned into screen tiles of one camera and image size: the candidates of
/// every ray through a pixel (its bounding rectangle has a pixel of margin, so rays anywhere
/// inside the pixel find them too).
pub struct TiledScene<'a> {
    ellipsoids: std::borrow::Cow<'a, [Ellipsoid]>,
    cones: &'a [Cone],
    bins: Vec<Vec<u32>>,
    tiles_x: u32,
}

impl<'a> TiledScene<'a> {
    /// Bins `scene`'s glyphs for `camera` at `size`, surfaces closer than `near` ignored.
    pub fn new(scene: &'a Scene, camera: &Camera, size: (u32, u32), near: f64) -> Self {
        let (w, h) = size;
        let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); (tiles_x * tiles_y) as usize];
        let ellipsoids = scene.ellipsoid_vec();
        let boxes = ellipsoids
            .iter()
            .map(|e| e.bounds())
            .chain(scene.cones.iter().map(|c| c.bounds()));
        for (g, bounds) in boxes.enumerate() {
            let (x0, y0, x1, y1) = screen_rect(camera, bounds, size, near);
            for ty in y0 / TILE..=(y1 / TILE).min(tiles_y - 1) {
                for tx in x0 / TILE..=(x1 / TILE).min(tiles_x - 1) {
                    bins[(ty * tiles_x + tx) as usize].push(g as u32);
                }
            }
        }
        TiledScene {
            ellipsoids,
            cones: &scene.cones,
            bins,
            tiles_x,
        }
    }

    /// The nearest surface along origin + t·dir (unit dir), t > t_min, of the glyphs binned
    /// where pixel (i, j) is: (t, glyph index (ellipsoids first, then cones), unit normal,
    /// largest radius).
    pub fn nearest(
        &self,
        pixel: (u32, u32),
        origin: DVec3,
        dir: DVec3,
        t_min: f64,
    ) -> Option<(f64, u32, DVec3, f64)> {
        let tile = (pixel.1 / TILE) * self.tiles_x + pixel.0 / TILE;
        let mut best: Option<(f64, u32, DVec3, f64)> = None;
        let n_ell = self.ellipsoids.len();
        for &g in &self.bins[tile as usize] {
            let hit = if (g as usize) < n_ell {
                let e = &self.ellipsoids[g as usize];
                intersect(e, origin, dir, t_min)
                    .map(|t| (t, normal(e, origin + t * dir), e.radii.max_element()))
            } else {
                let c = &self.cones[g as usize - n_ell];
                intersect_cone(c, origin, dir, t_min).map(|(t, n)| (t, n, c.half_size))
            };
            if let Some((t, n, size)) = hit {
                if best.is_none_or(|b| t < b.0) {
                    best = Some((t, g, n, size));
                }
            }
        }
        best
    }

    /// The ellipsoids in scene order (glyph indices below their count).
    pub fn ellipsoids(&self) -> &[Ellipsoid] {
        &self.ellipsoids
    }

    /// The cones (glyph index minus the ellipsoid count).
    pub fn cones(&self) -> &[Cone] {
        self.cones
    }
}

/// Runs `f(row, that row's outputs)` for every row of an image `w` wide and `h` high, on up
/// to 8 threads.
pub fn rows_in_parallel<T: Send>(w: u32, h: u32, out: &mut [T], f: impl Fn(u32, &mut [T]) + Sync) {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(8);
    let chunk = (h as usize).div_ceil(threads).max(1);
    std::thread::scope(|s| {
        for (k, pixels) in out.chunks_mut(chunk * w as usize).enumerate() {
            let f = &f;
            s.spawn(move || {
                for (jj, row) in pixels.chunks_mut(w as usize).enumerate() {
                    f((k * chunk + jj) as u32, row);
                }
            });
        }
    });
}

/// The exact hit per pixel (row-major, row 0 at the top) for `camera` at `size` (either
/// projection: each pixel's ray from [`Camera::pixel_ray`]), ignoring surfaces closer than
/// `near` along the view direction (as the device's near plane does).
pub fn exact_image(
    scene: &Scene,
    camera: &Camera,
    size: (u32, u32),
    near: f64,
) -> Vec<Option<ExactHit>> {
    let (w, h) = size;
    let tiled = TiledScene::new(scene, camera, size, near);
    let (f, _, _) = camera.basis();
    let mut out = vec![None; (w * h) as usize];
    rows_in_parallel(w, h, &mut out, |j, row| {
        for (i, px) in row.iter_mut().enumerate() {
            let (origin, dir) = camera.pixel_ray(i as f64, j as f64, w, h);
            let cos = dir.dot(f);
            *px = tiled
                .nearest((i as u32, j), origin, dir, near / cos)
                .map(|(t, g, n, size)| ExactHit {
                    glyph: g,
                    view_depth: t * cos,
                    normal: if n.dot(dir) > 0.0 { -n } else { n },
                    size,
                });
        }
    });
    out
}

/// Conservative pixel rectangle of a glyph: the projection of its bounding box's corners, or
/// the whole image when any corner is not in front of the near plane.
fn screen_rect(
    camera: &Camera,
    bounds: (DVec3, DVec3),
    size: (u32, u32),
    near: f64,
) -> (u32, u32, u32, u32) {
    let (w, h) = size;
    let full = (0, 0, w - 1, h - 1);
    let (f, r, u) = camera.basis();
    // NDC = (c·r, c·u) / (z·t) (perspective) or / (h/2) (orthographic), times 1/aspect in x.
    let t = (camera.fov_y_deg.to_radians() * 0.5).tan();
    let aspect = w as f64 / h as f64;
    let ortho = camera.projection == crate::scene::Projection::Orthographic;
    let half_height = 0.5 * camera.ortho_height();
    let (lo, hi) = bounds;
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for k in 0..8 {
        let c = DVec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        ) - camera.eye;
        let z = c.dot(f);
        if z <= near && !ortho {
            return full;
        }
        let scale = if ortho { half_height } else { z * t };
        let nx = c.dot(r) / scale / aspect;
        let ny = c.dot(u) / scale;
        let px = (nx + 1.0) * 0.5 * w as f64;
        let py = (1.0 - ny) * 0.5 * h as f64;
        x0 = x0.min(px);
        x1 = x1.max(px);
        y0 = y0.min(py);
        y1 = y1.max(py);
    }
    if x1 < 0.0 || y1 < 0.0 || x0 >= w as f64 || y0 >= h as f64 {
        // Off screen: an empty rectangle in the corner tile costs one bin entry at most.
        return (0, 0, 0, 0);
    }
    let clamp = |v: f64, m: u32| (v.floor().max(0.0) as u32).min(m - 1);
    (
        clamp(x0 - 1.0, w),
        clamp(y0 - 1.0, h),
        clamp(x1 + 1.0, w),
        clamp(y1 + 1.0, h),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn ellipsoid(center: DVec3, axes: [DVec3; 3], radii: DVec3) -> Ellipsoid {
        Ellipsoid {
            center,
            axes,
            radii,
            color: Vec3::ONE,
        }
    }

    /// The solver against closed-form cases: spheres, rays along an axis, the second root
    /// past t_min, misses, and a far needle where b² − ac would cancel.
    #[test]
    fn intersections_match_closed_forms() {
        let i3 = [DVec3::X, DVec3::Y, DVec3::Z];
        let s = ellipsoid(DVec3::ZERO, i3, DVec3::ONE);
        let t = intersect(&s, DVec3::new(0.0, 0.0, 5.0), -DVec3::Z, 0.0).unwrap();
        assert!((t - 4.0).abs() < 1e-12, "{t}");
        // Inside: the far root.
        let t = intersect(&s, DVec3::ZERO, DVec3::X, 0.0).unwrap();
        assert!((t - 1.0).abs() < 1e-12, "{t}");
        // Past the near root by t_min: the far one.
        let t = intersect(&s, DVec3::new(0.0, 0.0, 5.0), -DVec3::Z, 4.5).unwrap();
        assert!((t - 6.0).abs() < 1e-12, "{t}");
        // A miss just outside, a hit just inside the silhouette (x = 1 ∓ 1e-9).
        assert!(intersect(&s, DVec3::new(1.0 + 1e-9, 0.0, 5.0), -DVec3::Z, 0.0).is_none());
        assert!(intersect(&s, DVec3::new(1.0 - 1e-9, 0.0, 5.0), -DVec3::Z, 0.0).is_some());
        // A rotated ellipsoid hit along each of its axes: distance minus that semi-axis.
        let q = glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1);
        let axes = [q * DVec3::X, q * DVec3::Y, q * DVec3::Z];
        let c = DVec3::new(1.0, -2.0, 3.0);
        let e = ellipsoid(c, axes, DVec3::new(3.0, 1.5, 0.25));
        for (k, &axis) in axes.iter().enumerate() {
            let eye = c + 10.0 * axis;
            let t = intersect(&e, eye, -axis, 0.0).unwrap();
            assert!((t - (10.0 - e.radii[k])).abs() < 1e-12, "axis {k}: {t}");
        }
        // A 1e6:1 needle 1e5 away, hit at x = 0.5: z = 1e-6·√0.75 in closed form.
        let needle = ellipsoid(DVec3::ZERO, i3, DVec3::new(1.0, 1e-6, 1e-6));
        let t = intersect(&needle, DVec3::new(0.5, 0.0, 1e5), -DVec3::Z, 0.0).unwrap();
        let want = 1e5 - 1e-6 * 0.75f64.sqrt();
        assert!((t - want).abs() < 1e-9, "{t} vs {want}");
        assert!(intersect(&needle, DVec3::new(0.5, 2e-6, 1e5), -DVec3::Z, 0.0).is_none());
    }
}
