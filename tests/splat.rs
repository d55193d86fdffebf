//! The compute visibility path (`splat`) against the exact raster method (`analytic`) on the
//! same scenes: the same image except on silhouette pixels, the same depth, in every regime of
//! the hybrid (all splatted, all rasterised, mixed; the eye inside the grid; a zoomed view),
//! with the validation layer on and silent.

mod common;

use common::*;
use glam::DVec3;
use glyphmarch::render::{Attachments, RenderedImage};
use glyphmarch::scene::camera::Projection;
use glyphmarch::scene::effects::Effects;
use glyphmarch::{Camera, Method, Renderer, Scene};

fn grid(count: usize) -> Scene {
    Scene::from_json(&format!(
        r#"{{"glyphs": [{{"type": "tensor_grid", "count": {count}, "seed": 7, "spacing": 1.0}}]}}"#
    ))
    .unwrap()
}

struct ImageDiff {
    /// Pixels whose colour differs by more than 2/255 in a channel or whose coverage differs.
    differing: usize,
    /// Of those, the ones not next to a silhouette of the reference's coverage.
    off_silhouette: usize,
    covered: usize,
    /// Largest relative depth difference where both cover the pixel away from silhouettes.
    depth_rel: f64,
}

/// Compares `got` with `want` pixel by pixel. A silhouette pixel is one with a neighbour of
/// another surface in `want` (other coverage or a depth step of more than 1 %).
fn diff(got: &RenderedImage, want: &RenderedImage) -> ImageDiff {
    let (w, h) = (want.width as i64, want.height as i64);
    let depth = |img: &RenderedImage, i: i64, j: i64| img.depth[(j * w + i) as usize];
    let mut d = ImageDiff {
        differing: 0,
        off_silhouette: 0,
        covered: 0,
        depth_rel: 0.0,
    };
    for j in 0..h {
        for i in 0..w {
            let k = (j * w + i) as usize;
            let (a, b) = (&got.rgba[4 * k..4 * k + 3], &want.rgba[4 * k..4 * k + 3]);
            let (da, db) = (depth(got, i, j), depth(want, i, j));
            d.covered += (db > 0.0) as usize;
            let silhouette = [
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
            .any(|(di, dj)| {
                let (ii, jj) = (i + di, j + dj);
                if ii < 0 || jj < 0 || ii >= w || jj >= h {
                    return false;
                }
                let dn = depth(want, ii, jj);
                (dn > 0.0) != (db > 0.0) || (dn - db).abs() > 0.01 * db.max(dn)
            });
            let colour_differs = a.iter().zip(b).any(|(x, y)| x.abs_diff(*y) > 2);
            if colour_differs || (da > 0.0) != (db > 0.0) {
                d.differing += 1;
                if !silhouette {
                    d.off_silhouette += 1;
                }
            } else if db > 0.0 && !silhouette {
                d.depth_rel = d.depth_rel.max(((da - db) / db).abs() as f64);
            }
        }
    }
    d
}

fn check(name: &str, scene: &Scene, camera: &Camera, size: (u32, u32), methods: &[&str]) {
    check_with(
        name,
        scene,
        camera,
        size,
        methods,
        Attachments::Color,
        Effects::NONE,
    );
}

/// `check` with `effects` on (both the reference and the splat drawn with them) into a target
/// with `attachments`.
fn check_with(
    name: &str,
    scene: &Scene,
    camera: &Camera,
    size: (u32, u32),
    methods: &[&str],
    attachments: Attachments,
    effects: Effects,
) {
    let ctx = context();
    let mut renderer = Renderer::with_attachments(&ctx, scene, size, attachments).unwrap();
    renderer.set_projection(camera.projection);
    renderer.set_effects(scene, effects).unwrap();
    let want = renderer.render(Method::EXACT, camera).unwrap();
    save_for_inspection(&want, &format!("splat_{name}_analytic"));
    for m in methods {
        let method: Method = m.parse().unwrap();
        let got = renderer.render(method, camera).unwrap();
        save_for_inspection(&got, &format!("splat_{name}_{}", m.replace(':', "_")));
        let d = diff(&got, &want);
        eprintln!(
            "{name} {m}: {} covered, {} differing ({} off the silhouette), depth {:.1e}",
            d.covered, d.differing, d.off_silhouette, d.depth_rel
        );
        assert!(d.covered > 500, "{name}: the scene covers too little");
        assert_eq!(
            d.off_silhouette, 0,
            "{name} {m}: pixels differ off the silhouette"
        );
        assert!(
            d.differing <= d.covered / 200,
            "{name} {m}: {} of {} pixels differ",
            d.differing,
            d.covered
        );
        assert!(
            d.depth_rel < 1e-4,
            "{name} {m}: depth differs by {:e}",
            d.depth_rel
        );
    }
    assert_clean(&ctx);
}

#[test]
fn splat_draws_the_analytic_image() {
    let scene = grid(1000);
    let camera = scene.camera_or_default();
    // All splatted (default), all rasterised (max=1), and a mix.
    check(
        "grid1000",
        &scene,
        &camera,
        (320, 320),
        &["splat", "splat:max=1", "splat:max=150"],
    );
}

#[test]
fn splat_hybrid_when_zoomed_in_and_with_the_eye_inside() {
    let scene = grid(1000);
    let (pivot, radius) = scene.bounding_sphere();
    // Zoomed in: glyphs a hundred pixels across go through the raster half.
    let near = Camera::new(
        pivot + DVec3::new(0.3, 0.2, radius * 0.55),
        pivot,
        DVec3::Y,
        40.0,
    )
    .unwrap();
    check("zoomed", &scene, &near, (256, 256), &["splat"]);
    // The eye among the glyphs: those the near plane cuts are rasterised, the rest splatted.
    check("inside", &scene, &inside(&scene), (256, 256), &["splat"]);
}

/// A camera among the glyphs of `scene`, looking across them.
fn inside(scene: &Scene) -> Camera {
    let (pivot, _) = scene.bounding_sphere();
    Camera::new(
        pivot + DVec3::new(0.5, 0.5, 0.5),
        pivot + DVec3::new(3.0, 1.0, -4.0),
        DVec3::Y,
        70.0,
    )
    .unwrap()
}

#[test]
fn splat_march_matches_the_raster_march() {
    let scene = grid(1000);
    let camera = scene.camera_or_default();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (320, 320)).unwrap();
    let want = renderer.render("sdf".parse().unwrap(), &camera).unwrap();
    let got = renderer
        .render("splat:march=sdf".parse().unwrap(), &camera)
        .unwrap();
    let d = diff(&got, &want);
    eprintln!(
        "splat:march=sdf vs sdf: {} differing of {} ({} off the silhouette), depth {:.1e}",
        d.differing, d.covered, d.off_silhouette, d.depth_rel
    );
    assert_eq!(d.off_silhouette, 0);
    assert!(d.differing <= d.covered / 200);
    // Both march to within HIT_EPS of the surface, from different starting points.
    assert!(d.depth_rel < 1e-3, "depth differs by {:e}", d.depth_rel);
    assert_clean(&ctx);
}

#[test]
fn splat_builds_nothing_for_a_scene_without_ellipsoids() {
    let scene = Scene::from_json(
        r#"{"glyphs": [{"type": "cone", "center": [0, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
            "half_angle_deg": 20, "half_size": 1.0, "color": [0.9, 0.9, 0.4]}]}"#,
    )
    .unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (96, 96)).unwrap();
    let img = renderer
        .render("splat".parse().unwrap(), &scene.camera_or_default())
        .unwrap();
    assert!(
        img.coverage(scene.background).iter().any(|&c| c),
        "the cone is drawn"
    );
    let built = renderer.built_pipelines();
    assert!(
        built.iter().all(|p| !p.starts_with("splat")),
        "no splat pass without ellipsoids: {built:?}"
    );
    assert_clean(&ctx);
}

/// Effects in the splat (README, "Effects"): the analytic method's image with the same
/// effects, in every regime of the hybrid (splatted by the compute pass, by the raster half at
/// max=1 — each listed glyph reading its own record's map and recording its own id — and
/// mixed), with the eye among the glyphs, orthographic, and through the debug attachment's
/// resolve (which shades the pixel itself); antialiasing with and without the map effects.
/// The effects change the picture, so a splat that ignored them would fail.
#[test]
fn splat_with_effects_draws_the_analytic_image() {
    let scene = grid(1000);
    let camera = scene.camera_or_default();
    let inside = inside(&scene);
    let ortho = camera.with_projection(Projection::Orthographic);
    let all = ["splat", "splat:max=1", "splat:max=150"];
    let (color, debug) = (Attachments::Color, Attachments::ColorAndDebug);
    let cases: [(&str, &Camera, &[&str], Attachments, &str); 9] = [
        ("effects", &camera, &all, color, "ao,shadows"),
        ("ao", &camera, &["splat"], color, "ao"),
        ("shadows", &camera, &["splat"], color, "shadows"),
        ("effects inside", &inside, &["splat"], color, "ao,shadows"),
        ("effects ortho", &ortho, &all, color, "ao,shadows"),
        ("effects debug", &camera, &all, debug, "ao,shadows"),
        ("aa", &camera, &all, color, "aa"),
        ("aa ortho", &ortho, &["splat"], color, "aa"),
        ("all effects", &camera, &all, color, "aa,ao,shadows"),
    ];
    for (name, camera, methods, attachments, list) in cases {
        let effects = Effects::parse(list).unwrap();
        check_with(
            name,
            &scene,
            camera,
            (160, 160),
            methods,
            attachments,
            effects,
        );
    }

    // The effects do change the splat's picture.
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (160, 160)).unwrap();
    let splat: Method = "splat".parse().unwrap();
    let plain = renderer.render(splat, &camera).unwrap();
    let mut changed = |effects: &str| {
        renderer
            .set_effects(&scene, Effects::parse(effects).unwrap())
            .unwrap();
        let shaded = renderer.render(splat, &camera).unwrap();
        (0..plain.rgba.len() / 4)
            .filter(|&k| plain.rgba[4 * k..4 * k + 3] != shaded.rgba[4 * k..4 * k + 3])
            .count()
    };
    let (maps, aa) = (changed("ao,shadows"), changed("aa"));
    let covered = plain
        .coverage(scene.background)
        .iter()
        .filter(|&&c| c)
        .count();
    assert!(
        maps > covered / 2,
        "ao,shadows: {maps} of {covered} px changed"
    );
    // Antialiasing changes the silhouette pixels: many, on a grid at this size.
    assert!(aa > covered / 10, "aa: {aa} of {covered} px changed");
    assert_clean(&ctx);
}
