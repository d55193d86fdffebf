//! Superquadric glyphs against an independent CPU reference: the same implicit surface
//! (Kindlmann 2004, γ = 3) found along each pixel's ray by dense sampling and bisection in f64.

mod common;

use common::*;
use glam::DVec3;
use glyphmarch::{Ellipsoid, Method, Renderer, Scene};

const W: u32 = 160;
const H: u32 = 160;

/// h(q) = ((|a|^(2/α) + |b|^(2/α))^(α/β) + |c|^(2/β))^(β/2), c the axis of revolution.
fn h(q: DVec3, alpha: f64, beta: f64, about_x: bool) -> f64 {
    let (a, b, c) = if about_x {
        (q.y, q.z, q.x)
    } else {
        (q.x, q.y, q.z)
    };
    let r = (a.abs().powf(2.0 / alpha) + b.abs().powf(2.0 / alpha)).powf(alpha / beta);
    (r + c.abs().powf(2.0 / beta)).powf(beta / 2.0)
}

fn shape(radii: [f64; 3]) -> (f64, f64, bool) {
    let mut r = radii;
    r.sort_by(|a, b| b.total_cmp(a));
    let sum = r[0] + r[1] + r[2];
    let (cl, cp) = ((r[0] - r[1]) / sum, 2.0 * (r[1] - r[2]) / sum);
    let g = 3.0;
    let (a, b) = if cl >= cp {
        ((1.0 - cp).powf(g), (1.0 - cl).powf(g))
    } else {
        ((1.0 - cl).powf(g), (1.0 - cp).powf(g))
    };
    (a.clamp(0.02, 1.0), b.clamp(0.02, 1.0), cl >= cp)
}

/// First t where the ray enters the glyph, by sampling 1500 points across its box and
/// bisecting the first sign change of h − 1.
fn hit(e: &Ellipsoid, eye: DVec3, dir: DVec3) -> Option<f64> {
    // Axes sorted by radius, as the engine's records store them.
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| e.radii[j].total_cmp(&e.radii[i]));
    let radii = DVec3::new(e.radii[idx[0]], e.radii[idx[1]], e.radii[idx[2]]);
    let axes = idx.map(|k| e.axes[k]);
    let (alpha, beta, about_x) = shape(radii.to_array());
    let local = |p: DVec3| {
        let v = p - e.center;
        DVec3::new(v.dot(axes[0]), v.dot(axes[1]), v.dot(axes[2])) / radii
    };
    let f = |t: f64| h(local(eye + t * dir), alpha, beta, about_x) - 1.0;
    // Only the span of the ray inside the glyph's box [-r, r]³ can hit (slab test).
    let (o, d) = (local(eye), local(eye + dir) - local(eye));
    let (mut start, mut reach) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if o[k].abs() > 1.02 {
                return None;
            }
            continue;
        }
        let (a, b) = ((-1.02 - o[k]) / d[k], (1.02 - o[k]) / d[k]);
        start = start.max(a.min(b));
        reach = reach.min(a.max(b));
    }
    if start >= reach {
        return None;
    }
    let n = 1500;
    let dt = (reach - start) / n as f64;
    let mut prev = f(start);
    if prev <= 0.0 && start > 0.0 {
        // Box-like glyphs touch their box: the entry point is already on the surface.
        return Some(start);
    }
    for k in 1..=n {
        let t = start + k as f64 * dt;
        let cur = f(t);
        if prev > 0.0 && cur <= 0.0 {
            let (mut lo, mut hi) = (t - dt, t);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if f(mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Some(hi);
        }
        prev = cur;
    }
    None
}

fn glyph(center: [f64; 3], axes: [[f64; 3]; 3], radii: [f64; 3]) -> String {
    format!(
        r#"{{"type": "ellipsoid", "center": {center:?}, "axes": {axes:?}, "radii": {radii:?}, "color": [0.8, 0.6, 0.3]}}"#
    )
}

#[test]
fn superquadrics_match_the_cpu_reference() {
    superquadrics_against_the_cpu("perspective");
}

/// The orthographic camera: the quad proxy's bounds are then the box's parallel projection.
#[test]
fn orthographic_superquadrics_match_the_cpu_reference() {
    superquadrics_against_the_cpu("orthographic");
}

fn superquadrics_against_the_cpu(projection: &str) {
    let i3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let c = 0.6f64.sqrt();
    let s = 0.4f64.sqrt();
    let glyphs = [
        glyph([-3.0, 2.0, 0.0], i3, [1.5, 0.3, 0.3]),
        glyph(
            [0.0, 2.0, 0.0],
            [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]],
            [1.5, 1.4, 0.3],
        ),
        glyph(
            [3.0, 2.0, 0.0],
            [[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]],
            [1.5, 0.9, 0.5],
        ),
        glyph([-3.0, -2.0, 0.0], i3, [1.2, 1.2, 1.2]),
        glyph(
            [0.0, -2.0, 0.0],
            [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
            [1.5, 1.0, 0.2],
        ),
        glyph(
            [3.0, -2.0, 0.0],
            [[c, s, 0.0], [0.0, 0.0, 1.0], [s, -c, 0.0]],
            [1.4, 0.7, 0.6],
        ),
    ];
    let json = format!(
        r#"{{"camera": {{"eye": [1, 2, 14], "target": [0, 0, 0], "projection": "{projection}"}}, "glyphs": [{}]}}"#,
        glyphs.join(", ")
    );
    let scene = Scene::from_json(&json).unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (W, H)).unwrap();
    let camera = scene.camera_or_default();
    // Both proxies: the quad bounds the superquadric's box, not the ellipsoid of its radii.
    for (name, file) in [
        ("superquadric", "superquadrics"),
        ("superquadric:proxy=box", "superquadrics_box"),
    ] {
        let method: Method = name.parse().unwrap();
        let img = renderer.render(method, &camera).unwrap();
        save_for_inspection(&img, &format!("{file}_{projection}"));
        let pin = PinholeCamera::of(&camera);
        let mut want = Vec::new();
        let mut depth_bad = 0;
        for j in 0..H {
            for i in 0..W {
                let (o, d) = pin.ray_from(i, j, W, H);
                let t = scene
                    .ellipsoid_vec()
                    .iter()
                    .filter_map(|e| hit(e, o, d))
                    .fold(f64::INFINITY, f64::min);
                want.push(t.is_finite());
                if let (true, Some(gpu)) = (t.is_finite(), img.view_depth(i, j)) {
                    if (gpu - t * d.dot(pin.forward())).abs() > 0.02 {
                        depth_bad += 1;
                    }
                }
            }
        }
        let got = coverage(&img, scene.background);
        let diff = compare_masks(&got, &want, W, H);
        eprintln!("{name}: {diff:?}, depth off by > 0.02 at {depth_bad} px");
        assert!(diff.iou >= 0.98, "{diff:?}");
        assert_eq!(diff.interior_mismatches, 0, "{diff:?}");
        assert!(depth_bad <= diff.missing + diff.extra + 10, "{depth_bad}");
    }
    drop(renderer);
    assert_clean(&ctx);
}

#[test]
fn an_isotropic_superquadric_is_the_sphere() {
    let scene = Scene::from_json(
        r#"{"camera": {"eye": [0, 0, 6], "target": [0, 0, 0]},
            "glyphs": [{"type": "ellipsoid", "center": [0, 0, 0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": [1, 1, 1]}]}"#,
    )
    .unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (W, H)).unwrap();
    let camera = scene.camera_or_default();
    let sphere = renderer.render(Method::EXACT, &camera).unwrap();
    let sq = renderer
        .render("superquadric".parse().unwrap(), &camera)
        .unwrap();
    let d = compare_masks(
        &coverage(&sq, scene.background),
        &coverage(&sphere, scene.background),
        W,
        H,
    );
    assert!(d.iou >= 0.995, "{d:?}");
    drop(renderer);
    assert_clean(&ctx);
}
