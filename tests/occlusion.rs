//! GPU occlusion culling (`--cull occlusion`): the image is the unculled image, bit for bit, on
//! the first frame (no history), in steady state, after a camera jump and with the eye inside
//! the grid, for every raster method; and it does cull (fewer glyphs drawn than exist), with
//! the validation layer on and silent.

mod common;

use common::*;
use glam::DVec3;
use glyphmarch::render::{Culling, RenderedImage};
use glyphmarch::scene::effects::Effects;
use glyphmarch::scene::Projection;
use glyphmarch::{Camera, Method, Renderer, Scene};

fn dense_grid() -> Scene {
    // Glyphs close together so that many hide others; seen along a grid axis.
    Scene::from_json(
        r#"{"glyphs": [{"type": "tensor_grid", "count": 3000, "seed": 3, "spacing": 0.6}]}"#,
    )
    .unwrap()
}

/// Pixels whose colour or depth differ.
fn differing(a: &RenderedImage, b: &RenderedImage) -> usize {
    (0..a.depth.len())
        .filter(|&k| {
            a.rgba[4 * k..4 * k + 4] != b.rgba[4 * k..4 * k + 4]
                || a.depth[k].to_bits() != b.depth[k].to_bits()
        })
        .count()
}

#[test]
fn occlusion_culled_images_equal_unculled_ones() {
    culled_images_equal_unculled_ones(Projection::Perspective);
}

/// The same with the orthographic camera (its own rectangle and affine depth in the test).
#[test]
fn orthographic_occlusion_culled_images_equal_unculled_ones() {
    culled_images_equal_unculled_ones(Projection::Orthographic);
}

/// The test's views of `scene`: a first frame, a jump, the same view again, the eye inside.
fn views(scene: &Scene) -> [(&'static str, Camera); 4] {
    let (c, r) = scene.bounding_sphere();
    [
        (
            "front",
            Camera::new(c + DVec3::new(0.3, 0.4, 2.2 * r), c, DVec3::Y, 40.0).unwrap(),
        ),
        // A jump to the side: last frame's visible set is mostly wrong.
        (
            "jump",
            Camera::new(c + DVec3::new(2.0 * r, 0.5 * r, 0.7 * r), c, DVec3::Y, 40.0).unwrap(),
        ),
        // The same view again: steady state.
        (
            "steady",
            Camera::new(c + DVec3::new(2.0 * r, 0.5 * r, 0.7 * r), c, DVec3::Y, 40.0).unwrap(),
        ),
        // The eye inside the grid: glyphs beside and behind it, some cut by the near plane.
        (
            "inside",
            Camera::new(
                c + DVec3::new(0.1, 0.2, 0.3),
                c + DVec3::new(1.0, 0.3, -4.0),
                DVec3::Y,
                70.0,
            )
            .unwrap(),
        ),
    ]
}

/// Renders `method` from each of `cameras` with `plain` and with the occlusion-culling
/// `culled` renderer: the images must be the same, bit for bit, and no more glyphs drawn than
/// exist. Returns whether the steady view skipped a tenth of the glyphs or more.
fn views_match(
    plain: &mut Renderer,
    culled: &mut Renderer,
    method: Method,
    label: &str,
    cameras: &[(&str, Camera)],
) -> bool {
    let n = culled.glyph_count();
    let mut skipped = false;
    for (view, camera) in cameras {
        let want = plain.render(method, camera).unwrap();
        let got = culled.render(method, camera).unwrap();
        let (early, late) = culled.occlusion_drawn().unwrap().unwrap();
        let bad = differing(&got, &want);
        eprintln!("{label:14} {view:7}: drawn {early} early + {late} late of {n}, {bad} px differ");
        assert_eq!(
            bad, 0,
            "{label} {view}: the culled image differs in {bad} pixels"
        );
        assert!(
            early + late <= n,
            "{label} {view}: more glyphs drawn than exist"
        );
        if *view == "steady" {
            skipped |= early + late < n * 9 / 10;
        }
    }
    skipped
}

fn culled_images_equal_unculled_ones(projection: Projection) {
    let ctx = context();
    let scene = dense_grid();
    let size = (160, 160);
    let cameras = views(&scene).map(|(name, c)| (name, c.with_projection(projection)));
    let mut plain = Renderer::new(&ctx, &scene, size).unwrap();
    plain.set_culling(Culling::None).unwrap();
    plain.set_projection(projection);
    let mut culled = Renderer::new(&ctx, &scene, size).unwrap();
    culled.set_culling(Culling::Occlusion).unwrap();
    culled.set_projection(projection);
    let mut culled_somewhere = false;
    for name in [
        "sdf",
        "sdf:proxy=box",
        "analytic",
        "boxes",
        "superquadric",
        "poly100",
    ] {
        let method: Method = name.parse().unwrap();
        culled_somewhere |= views_match(&mut plain, &mut culled, method, name, &cameras);
    }
    assert!(
        culled_somewhere,
        "occlusion culling never skipped a tenth of the glyphs"
    );
    // The unculled proxies (sdf in quads and in boxes, analytic, boxes, superquadric) pull
    // their records, many per draw; occlusion culling's lists are drawn as instances: the two
    // paths drew the same images above.
    assert_eq!(plain.pulled_pipelines(), 5, "{:?}", plain.built_pipelines());
    assert_eq!(
        culled.pulled_pipelines(),
        0,
        "{:?}",
        culled.built_pipelines()
    );
    // Switching back to frustum culling draws the same image again.
    culled.set_culling(Culling::Frustum).unwrap();
    let camera = &cameras[0].1;
    let a = culled.render(Method::EXACT, camera).unwrap();
    let b = plain.render(Method::EXACT, camera).unwrap();
    assert_eq!(differing(&a, &b), 0);
    drop(plain);
    drop(culled);
    assert_clean(&ctx);
}

#[test]
fn occlusion_culling_of_a_scene_without_ellipsoids_builds_nothing() {
    let ctx = context();
    let scene = Scene::from_json(
        r#"{"glyphs": [{"type": "cone", "center": [0, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
            "half_angle_deg": 15, "half_size": 1.0, "color": [0.9, 0.9, 0.4]}]}"#,
    )
    .unwrap();
    let mut r = Renderer::new(&ctx, &scene, (64, 64)).unwrap();
    r.set_culling(Culling::Occlusion).unwrap();
    let camera = scene.camera_or_default();
    let img = r.render("sdf".parse().unwrap(), &camera).unwrap();
    assert!(img.coverage(scene.background).iter().any(|&c| c));
    assert_eq!(r.occlusion_drawn().unwrap(), None);
    drop(r);
    assert_clean(&ctx);
}

/// Effects under occlusion culling (ambient occlusion, shadows, antialiasing, and all three):
/// each listed copy carries its record index, so its effect map and its antialiasing id are
/// its own; the image is the frustum-culled image with the same effects, bit for bit, in every
/// view (first frame, jump, steady state, eye inside), for sdf and analytic in box and quad
/// proxies and (ao, shadows) the polygons, and it still culls.
#[test]
fn effects_under_occlusion_culling_are_the_unculled_ones() {
    let ctx = context();
    let scene = dense_grid();
    let size = (128, 128);
    let cameras = views(&scene);
    let mut plain = Renderer::new(&ctx, &scene, size).unwrap();
    let mut culled = Renderer::new(&ctx, &scene, size).unwrap();
    culled.set_culling(Culling::Occlusion).unwrap();
    let mut culled_somewhere = false;
    for list in ["aa", "ao,shadows", "aa,ao,shadows"] {
        let effects = Effects::parse(list).unwrap();
        plain.set_effects(&scene, effects).unwrap();
        culled.set_effects(&scene, effects).unwrap();
        let polygons = (!list.contains("aa")).then_some("poly100");
        for name in ["analytic", "sdf", "analytic:proxy=box"]
            .into_iter()
            .chain(polygons)
        {
            let method: Method = name.parse().unwrap();
            let label = format!("{list} {name}");
            culled_somewhere |= views_match(&mut plain, &mut culled, method, &label, &cameras);
        }
    }
    assert!(culled_somewhere, "never skipped a tenth of the glyphs");
    let pipelines = culled.built_pipelines();
    assert!(
        pipelines
            .iter()
            .any(|p| p.ends_with("with aa,ao,shadows, listed")),
        "{pipelines:?}"
    );
    // Antialiasing by coverage is refused under occlusion culling, naming both.
    culled
        .set_effects(&scene, Effects::parse("aa=coverage").unwrap())
        .unwrap();
    let why = culled
        .render("analytic".parse().unwrap(), &cameras[0].1)
        .unwrap_err()
        .to_string();
    assert!(
        why.contains("aa=coverage") && why.contains("occlusion"),
        "{why}"
    );
    // Without effects the culled draws are the plain ones again.
    culled.set_effects(&scene, Effects::NONE).unwrap();
    plain.set_effects(&scene, Effects::NONE).unwrap();
    let camera = &cameras[2].1;
    let method: Method = "analytic".parse().unwrap();
    let a = culled.render(method, camera).unwrap();
    let b = plain.render(method, camera).unwrap();
    assert_eq!(differing(&a, &b), 0);
    drop(plain);
    drop(culled);
    assert_clean(&ctx);
}
