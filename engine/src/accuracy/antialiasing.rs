//! Antialiasing's exact reference (README, "Effects"): each pixel the mean colour of
//! `side`² rays spread over it (a multi-jittered grid: `side` strata per axis, each ray in its
//! own column and row of `side`² sub-strata), every ray cast exactly (f64, all glyphs) and its
//! nearest hit shaded with the device's shading (shading.glsl) or the background where none.
//!
//! The error of an image against it is measured on the silhouette pixels: those whose rays do
//! not all see the same glyph (or all the background), the pixels antialiasing is for.

use glam::DVec3;

use super::exact::{rows_in_parallel, TiledScene};
use super::MeanP99;
use crate::bench::stats::summarize;
use crate::render::RenderedImage;
use crate::scene::{Camera, Scene};

/// Rays per pixel side of the reference: 8 × 8 = 64 per pixel.
pub const REFERENCE_SIDE: u32 = 8;

/// One pixel of the reference.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReferencePixel {
    /// Mean linear colour of its rays.
    pub color: [f64; 3],
    /// Its rays saw more than one glyph, or a glyph and the background.
    pub silhouette: bool,
}

/// The device's colour model (shaders/common/shading.glsl) in f64: Blinn-Phong with a
/// headlight, `base` the glyph's colour as the device stores it (RGBA8), `n` the unit normal,
/// `v` the unit direction towards the eye; kept distinct from the background.
pub fn shade(base: [f64; 3], n: DVec3, v: DVec3, background: [f64; 3]) -> [f64; 3] {
    let n = if n.dot(v) < 0.0 { -n } else { n };
    let diffuse = n.dot(v).max(0.0);
    let specular = diffuse.powi(48);
    let mut c = base.map(|b| (b * (0.25 + 0.75 * diffuse) + 0.25 * specular).clamp(0.0, 1.0));
    if (0..3).all(|k| (c[k] - background[k]).abs() * 255.0 < 1.5) {
        c[1] = if background[1] < 0.5 {
            background[1] + 3.0 / 255.0
        } else {
            background[1] - 3.0 / 255.0
        };
    }
    c
}

/// A colour as the device's records store it: each channel rounded to 1/255.
fn as_stored(c: glam::Vec3) -> [f64; 3] {
    [c.x, c.y, c.z].map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as f64 / 255.0)
}

/// Offsets in the pixel, in (−0.5, 0.5)², of the reference's `side`² rays.
pub fn reference_offsets(side: u32) -> Vec<(f64, f64)> {
    let s = side as f64;
    (0..side)
        .flat_map(|j| (0..side).map(move |i| (i, j)))
        .map(|(i, j)| {
            let x = (i as f64 + (j as f64 + 0.5) / s) / s;
            let y = (j as f64 + (i as f64 + 0.5) / s) / s;
            (x - 0.5, y - 0.5)
        })
        .collect()
}

/// The reference image of `scene` from `camera` at `size` (row-major, row 0 at the top), with
/// `side`² rays per pixel, surfaces closer than `near` along the view direction ignored.
pub fn reference_image(
    scene: &Scene,
    camera: &Camera,
    size: (u32, u32),
    near: f64,
    side: u32,
) -> Vec<ReferencePixel> {
    let (w, h) = size;
    let tiled = TiledScene::new(scene, camera, size, near);
    let (f, _, _) = camera.basis();
    let background = scene.background.map(|x| x as f64);
    let colors: Vec<[f64; 3]> = tiled
        .ellipsoids()
        .iter()
        .map(|e| as_stored(e.color))
        .chain(tiled.cones().iter().map(|c| as_stored(c.color)))
        .collect();
    let offsets = reference_offsets(side);
    let mut out = vec![ReferencePixel::default(); (w * h) as usize];
    rows_in_parallel(w, h, &mut out, |j, row| {
        for (i, px) in row.iter_mut().enumerate() {
            let mut sum = [0.0; 3];
            let mut first: Option<Option<u32>> = None;
            let mut silhouette = false;
            for &(dx, dy) in &offsets {
                let (origin, dir) = camera.pixel_ray(i as f64 + dx, j as f64 + dy, w, h);
                let hit = tiled.nearest((i as u32, j), origin, dir, near / dir.dot(f));
                let seen = hit.map(|(_, g, _, _)| g);
                silhouette |= *first.get_or_insert(seen) != seen;
                let c = match hit {
                    Some((_, g, n, _)) => shade(colors[g as usize], n, -dir, background),
                    None => background,
                };
                for k in 0..3 {
                    sum[k] += c[k];
                }
            }
            let n = offsets.len() as f64;
            *px = ReferencePixel {
                color: sum.map(|s| s / n),
                silhouette,
            };
        }
    });
    out
}

/// An image's error against the reference on its silhouette pixels: per pixel the largest
/// channel difference, in 1/255 of the linear output. Also the number of pixels counted.
pub fn silhouette_error(image: &RenderedImage, reference: &[ReferencePixel]) -> (MeanP99, usize) {
    let errs: Vec<f64> = reference
        .iter()
        .enumerate()
        .filter(|(_, r)| r.silhouette)
        .map(|(i, r)| {
            (0..3)
                .map(|c| (image.rgba[4 * i + c] as f64 - 255.0 * r.color[c]).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    let n = errs.len();
    let s = summarize(errs);
    (
        MeanP99 {
            mean: s.map_or(0.0, |s| s.mean),
            p99: s.map_or(0.0, |s| s.p99),
        },
        n,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every ray in its own stratum of the grid and its own column and row of sub-strata.
    #[test]
    fn reference_rays_are_multi_jittered() {
        let side = 8;
        let o = reference_offsets(side);
        assert_eq!(o.len(), 64);
        let n = (side * side) as f64;
        let mut cols: Vec<usize> = o.iter().map(|p| ((p.0 + 0.5) * n) as usize).collect();
        let mut rows: Vec<usize> = o.iter().map(|p| ((p.1 + 0.5) * n) as usize).collect();
        cols.sort_unstable();
        rows.sort_unstable();
        assert_eq!(cols, (0..64).collect::<Vec<_>>());
        assert_eq!(rows, (0..64).collect::<Vec<_>>());
        let mut cells: Vec<(usize, usize)> = o
            .iter()
            .map(|p| (((p.0 + 0.5) * 8.0) as usize, ((p.1 + 0.5) * 8.0) as usize))
            .collect();
        cells.sort_unstable();
        cells.dedup();
        assert_eq!(cells.len(), 64);
    }

    /// The colour model at its closed-form points: facing the eye, edge-on, background guard.
    #[test]
    fn shading_matches_the_device_model() {
        let v = DVec3::Z;
        let c = shade([0.5, 0.2, 0.0], DVec3::Z, v, [0.0; 3]);
        assert!(
            (c[0] - 0.75).abs() < 1e-12 && (c[1] - 0.45).abs() < 1e-12,
            "{c:?}"
        );
        let c = shade([0.4, 0.4, 0.4], -DVec3::X, v, [0.0; 3]);
        assert!((c[0] - 0.1).abs() < 1e-12, "{c:?}");
        let c = shade([0.0, 0.0, 0.0], DVec3::X, v, [0.0; 3]);
        assert!((c[1] - 3.0 / 255.0).abs() < 1e-12, "{c:?}");
    }
}
