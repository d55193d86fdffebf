//! The effects' exact reference on the CPU (f64): ambient occlusion and soft shadows as
//! `scene::effects` defines them, evaluated at the exact hit of every pixel by dense sampling
//! (AO: 512 midpoint taps along the normal; shadows: 4,096 samples along the light, denser
//! near the surface, then golden-section search around the smallest), over every glyph in
//! reach (a uniform grid, no neighbour lists). The device's maps are judged against it.

use glam::DVec3;

use super::exact::{exact_image, normal, ExactHit};
use super::MeanP99;
use crate::bench::stats::summarize;
use crate::render::RenderedImage;
use crate::scene::effects::{ellipsoid_distance, EffectParams, Effects, SHADOW_STRENGTH};
use crate::scene::glyph_grid::GlyphGrid;
use crate::scene::{Camera, Ellipsoid, Scene};

const AO_TAPS: usize = 512;
const SHADOW_SAMPLES: usize = 4096;
const REFINE_STEPS: usize = 40;

/// The scene's ellipsoids, indexed for the effects' distance queries.
pub struct EffectScene {
    glyphs: Vec<Ellipsoid>,
    grid: GlyphGrid,
    params: EffectParams,
}

impl EffectScene {
    /// The ellipsoids of `scene` (scene order) with its effect parameters.
    pub fn new(scene: &Scene) -> Self {
        Self::with_params(scene.ellipsoid_vec().into_owned(), scene.effect_params())
    }

    /// `glyphs` with `params`.
    pub fn with_params(glyphs: Vec<Ellipsoid>, params: EffectParams) -> Self {
        let spheres: Vec<_> = glyphs
            .iter()
            .map(|g| (g.center, g.radii.max_element()))
            .collect();
        let grid = GlyphGrid::with_median_cells(spheres, params.cap());
        EffectScene {
            glyphs,
            grid,
            params,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &EffectParams {
        &self.params
    }

    /// The scene distance d(x) (capped), leaving out glyph `skip`.
    pub fn distance(&self, x: DVec3, skip: Option<u32>) -> f64 {
        let mut d = self.params.cap();
        for j in self.grid.containing(x) {
            if Some(j) == skip {
                continue;
            }
            let g = &self.glyphs[j as usize];
            let v = x - g.center;
            let y = DVec3::new(v.dot(g.axes[0]), v.dot(g.axes[1]), v.dot(g.axes[2]));
            d = d.min(ellipsoid_distance(y, g.radii));
        }
        d
    }

    /// The AO factor 1 − occ at surface point `p` (unit outward normal `n`) of glyph `owner`.
    pub fn ambient_occlusion(&self, p: DVec3, n: DVec3, owner: u32) -> f64 {
        let reach = self.params.ao_reach;
        let mut occ = 0.0;
        for k in 0..AO_TAPS {
            let h = reach * (k as f64 + 0.5) / AO_TAPS as f64;
            occ += (h - self.distance(p + h * n, Some(owner))).max(0.0);
        }
        occ *= 2.0 / (reach * AO_TAPS as f64);
        1.0 - occ.clamp(0.0, 1.0)
    }

    /// The shadow visibility S at surface point `p`.
    pub fn shadow(&self, p: DVec3) -> f64 {
        let (t_max, k, l) = (
            self.params.shadow_reach,
            self.params.penumbra,
            self.params.light,
        );
        let ratio = |t: f64| k * self.distance(p + t * l, None) / t;
        let at = |m: usize| {
            let q = (m + 1) as f64 / SHADOW_SAMPLES as f64;
            t_max * q * q
        };
        let (mut best, mut best_m) = (f64::INFINITY, 0);
        for m in 0..SHADOW_SAMPLES {
            let r = ratio(at(m));
            if r < best {
                best = r;
                best_m = m;
            }
        }
        let mut lo = if best_m == 0 { 0.0 } else { at(best_m - 1) };
        let mut hi = at((best_m + 1).min(SHADOW_SAMPLES - 1));
        lo = lo.max(1e-9 * t_max);
        const G: f64 = 0.381_966_011_250_105_1;
        let (mut x1, mut x2) = (lo + G * (hi - lo), hi - G * (hi - lo));
        let (mut f1, mut f2) = (ratio(x1), ratio(x2));
        for _ in 0..REFINE_STEPS {
            if f1 < f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = lo + G * (hi - lo);
                f1 = ratio(x1);
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = hi - G * (hi - lo);
                f2 = ratio(x2);
            }
        }
        best.min(f1).min(f2).clamp(0.0, 1.0)
    }

    /// The colour factor `effects` give at `p` on glyph `owner` (the device's
    /// `apply_effects`).
    pub fn factor(&self, effects: Effects, p: DVec3, owner: u32) -> f64 {
        let g = &self.glyphs[owner as usize];
        let n = normal(g, p);
        let mut f = 1.0;
        if effects.ao {
            f *= self.ambient_occlusion(p, n, owner);
        }
        if effects.shadows {
            f *= 1.0 - SHADOW_STRENGTH * (1.0 - self.shadow(p));
        }
        f
    }
}

/// The exact effect factor of every pixel (row-major) whose exact hit is an ellipsoid, `None`
/// elsewhere (background, cones): the factor the device multiplies its shaded colour by.
pub fn factor_image(
    scene: &Scene,
    camera: &Camera,
    size: (u32, u32),
    near: f64,
    effects: Effects,
) -> Vec<Option<f64>> {
    let hits = exact_image(scene, camera, size, near);
    factors_at(scene, camera, size, &hits, effects)
}

/// [`factor_image`] at exact hits already cast (`exact_image`'s, for `camera` and `size`).
pub fn factors_at(
    scene: &Scene,
    camera: &Camera,
    size: (u32, u32),
    hits: &[Option<ExactHit>],
    effects: Effects,
) -> Vec<Option<f64>> {
    let fx = EffectScene::new(scene);
    let (w, _) = size;
    let (f, _, _) = camera.basis();
    let n_ell = scene.ellipsoid_count() as u32;
    let point = |i: usize, hit: &ExactHit| {
        let (x, y) = ((i as u32 % w) as f64, (i as u32 / w) as f64);
        let (origin, dir) = camera.pixel_ray(x, y, w, size.1);
        origin + dir * (hit.view_depth / dir.dot(f))
    };
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(8);
    let chunk = hits.len().div_ceil(threads).max(1);
    let mut out = vec![None; hits.len()];
    std::thread::scope(|s| {
        for (k, (hits, out)) in hits.chunks(chunk).zip(out.chunks_mut(chunk)).enumerate() {
            let fx = &fx;
            s.spawn(move || {
                for (i, (hit, o)) in hits.iter().zip(out.iter_mut()).enumerate() {
                    if let Some(hit) = hit.filter(|h| h.glyph < n_ell) {
                        let p = point(k * chunk + i, &hit);
                        *o = Some(fx.factor(effects, p, hit.glyph));
                    }
                }
            });
        }
    });
    out
}

/// An effect's error on the device: per pixel the largest channel difference (in 1/255 of the
/// linear output) between the device's image with the effect (`with`) and its image without
/// (`without`) times the exact factor, over the pixels both images cover and the exact image
/// shows an ellipsoid at. Also the number of pixels counted and of non-finite reference values.
pub fn effect_error(
    with: &RenderedImage,
    without: &RenderedImage,
    factors: &[Option<f64>],
    background: [f32; 3],
) -> (MeanP99, usize) {
    let covered_with = with.coverage(background);
    let covered_without = without.coverage(background);
    let mut errs = Vec::new();
    for (i, f) in factors.iter().enumerate() {
        let Some(f) = f else { continue };
        if !(covered_with[i] && covered_without[i]) {
            continue;
        }
        let mut e: f64 = 0.0;
        for c in 0..3 {
            let got = with.rgba[4 * i + c] as f64;
            let want = without.rgba[4 * i + c] as f64 * f;
            e = e.max((got - want).abs());
        }
        errs.push(e);
    }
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
