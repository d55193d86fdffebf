//! The effects' exact reference on the CPU (f64): ambient occlusion and soft shadows as
//! `scene::effects` defines them, evaluated at the exact hit of every pixel by dense sampling
//! (AO: 512 midpoint taps along the normal; shadows: 4,096 samples along the light, denser
//! near the surface, then golden-section search around the smallest), over every glyph in
//! reach, ellipsoids and cones (a uniform grid, no neighbour lists). The device's maps are
//! judged against it.

use glam::DVec3;

use super::exact::{exact_image, normal, ExactHit};
use super::MeanP99;
use crate::bench::stats::summarize;
use crate::render::RenderedImage;
use crate::scene::effects::{
    cone_bounding_radius, cone_distance, cone_normal, ellipsoid_distance, EffectParams, Effects,
    SHADOW_STRENGTH,
};
use crate::scene::glyph_grid::GlyphGrid;
use crate::scene::{Camera, Cone, Ellipsoid, Scene};

const AO_TAPS: usize = 512;
const SHADOW_SAMPLES: usize = 4096;
const REFINE_STEPS: usize = 40;

/// A cone in the frame its distance estimate is written in (y: the axis).
struct ConeFrame {
    center: DVec3,
    /// Local x, y (the axis), z in world coordinates.
    frame: [DVec3; 3],
    half_size: f64,
    cos_sin: (f64, f64),
}

impl ConeFrame {
    fn new(c: &Cone) -> Self {
        let th = c.half_angle_deg.to_radians();
        ConeFrame {
            center: c.center,
            frame: [c.axes[1], c.axes[0], c.axes[2]],
            half_size: c.half_size,
            cos_sin: (th.cos(), th.sin()),
        }
    }

    fn local(&self, x: DVec3) -> DVec3 {
        let v = x - self.center;
        DVec3::new(
            v.dot(self.frame[0]),
            v.dot(self.frame[1]),
            v.dot(self.frame[2]),
        )
    }

    fn distance(&self, x: DVec3) -> f64 {
        cone_distance(self.local(x), self.half_size, self.cos_sin)
    }

    /// Whether `p` lies strictly inside the solid (the face the near plane cuts when the eye
    /// is inside the cone), not on its surface.
    fn interior(&self, p: DVec3) -> bool {
        let y = self.local(p);
        let (cos, sin) = self.cos_sin;
        let tol = 1e-9 * self.half_size;
        let fc = (y.x * y.x + y.z * y.z).sqrt() * cos - y.y.abs() * sin;
        fc < -tol && y.abs().max_element() < self.half_size - tol
    }

    fn normal(&self, p: DVec3) -> DVec3 {
        let n = cone_normal(self.local(p), self.half_size, self.cos_sin);
        self.frame[0] * n.x + self.frame[1] * n.y + self.frame[2] * n.z
    }
}

/// The scene's ellipsoids and cones (glyph indices: ellipsoids first, then cones, as
/// `ExactHit::glyph`), indexed for the effects' distance queries.
pub struct EffectScene {
    glyphs: Vec<Ellipsoid>,
    cones: Vec<ConeFrame>,
    grid: GlyphGrid,
    params: EffectParams,
}

impl EffectScene {
    /// The ellipsoids and cones of `scene` (scene order) with its effect parameters.
    pub fn new(scene: &Scene) -> Self {
        Self::with_cones(
            scene.ellipsoid_vec().into_owned(),
            &scene.cones,
            scene.effect_params(),
        )
    }

    /// `glyphs` with `params`.
    pub fn with_params(glyphs: Vec<Ellipsoid>, params: EffectParams) -> Self {
        Self::with_cones(glyphs, &[], params)
    }

    /// `glyphs` and `cones` with `params`.
    pub fn with_cones(glyphs: Vec<Ellipsoid>, cones: &[Cone], params: EffectParams) -> Self {
        let cones: Vec<_> = cones.iter().map(ConeFrame::new).collect();
        let spheres: Vec<_> = glyphs
            .iter()
            .map(|g| (g.center, g.radii.max_element()))
            .chain(
                cones
                    .iter()
                    .map(|c| (c.center, cone_bounding_radius(c.half_size, c.cos_sin.0))),
            )
            .collect();
        let grid = GlyphGrid::with_median_cells(spheres, params.cap());
        EffectScene {
            glyphs,
            cones,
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
        let ellipsoids = self.glyphs.len();
        for j in self.grid.containing(x) {
            if Some(j) == skip {
                continue;
            }
            let Some(g) = self.glyphs.get(j as usize) else {
                d = d.min(self.cones[j as usize - ellipsoids].distance(x));
                continue;
            };
            let v = x - g.center;
            let y = DVec3::new(v.dot(g.axes[0]), v.dot(g.axes[1]), v.dot(g.axes[2]));
            d = d.min(ellipsoid_distance(y, g.radii));
        }
        d
    }

    /// The AO factor 1 − occ at surface point `p` (unit outward normal `n`) of glyph `owner`.
    /// An ellipsoid is convex and left out; a cone is counted whole (its own nappe is convex
    /// and never within h of p + h·n, its other nappe occludes).
    pub fn ambient_occlusion(&self, p: DVec3, n: DVec3, owner: u32) -> f64 {
        let reach = self.params.ao_reach;
        let skip = Some(owner).filter(|&o| (o as usize) < self.glyphs.len());
        let mut occ = 0.0;
        for k in 0..AO_TAPS {
            let h = reach * (k as f64 + 0.5) / AO_TAPS as f64;
            occ += (h - self.distance(p + h * n, skip)).max(0.0);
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
        let n = match self.glyphs.get(owner as usize) {
            Some(g) => normal(g, p),
            None => {
                let cone = &self.cones[owner as usize - self.glyphs.len()];
                // The face the near plane cuts (the eye inside the cone) is no surface of
                // it: drawn without effects.
                if cone.interior(p) {
                    return 1.0;
                }
                cone.normal(p)
            }
        };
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

/// The exact effect factor of every pixel (row-major) whose exact hit is a glyph (ellipsoid or
/// cone), `None` on the background: the factor the device multiplies its shaded colour by.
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
                    if let Some(hit) = hit {
                        let p = point(k * chunk + i, hit);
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
/// shows a glyph at. Also the number of pixels counted and of non-finite reference values.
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
