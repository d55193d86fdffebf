//! SDF, analytic and splat ellipsoids on lavapipe against the exact CPU ray caster: coverage, depth, and which
//! surface wins where glyphs intersect. Validation on, zero messages asserted.

mod common;

use common::frame_along;

use common::*;
use glam::DVec3;
use glyphmarch::{Method, Renderer, Scene, SdfSettings};

const W: u32 = 256;
const H: u32 = 256;

fn ellipsoid(center: [f64; 3], axes: [DVec3; 3], radii: [f64; 3], color: [f64; 3]) -> String {
    let a = axes.map(|v| format!("[{}, {}, {}]", v.x, v.y, v.z));
    format!(
        r#"{{"type": "ellipsoid", "center": {center:?}, "axes": [{}, {}, {}], "radii": {radii:?}, "color": {color:?}}}"#,
        a[0], a[1], a[2]
    )
}

fn scene_json(eye: [f64; 3], target: [f64; 3], glyphs: &[String]) -> String {
    format!(
        r#"{{"camera": {{"eye": {eye:?}, "target": {target:?}, "up": [0, 1, 0], "fov_y_deg": 40}},
            "background": [0, 0, 0], "glyphs": [{}]}}"#,
        glyphs.join(", ")
    )
}

/// The same scene seen by the orthographic camera (README, "Camera").
fn orthographic(json: &str) -> String {
    let with = json.replacen(
        r#""camera": {"#,
        r#""camera": {"projection": "orthographic", "#,
        1,
    );
    assert_ne!(with, json, "the scene has a camera");
    with
}

const I3: [DVec3; 3] = [DVec3::X, DVec3::Y, DVec3::Z];

struct Report {
    iou: f64,
}

/// Checks the scene with the SDF method, the exact analytic method (each in both proxies; the
/// SDF also as the paper marches it, `sdf:proxy=box`), and
/// both compute visibility paths (`splat`, `splat:march=sdf`), against the same CPU ray caster.
fn check(name: &str, json: &str) -> Report {
    let sdf = check_method(name, json, Method::Sdf(SdfSettings::default()));
    let analytic = check_method(
        &format!("{name}_analytic"),
        json,
        "analytic".parse().unwrap(),
    );
    // The same march in the box proxy (its default bound is the paper's sphere tracing,
    // checked on its own below).
    let sdf_box = check_method(
        &format!("{name}_sdf_box"),
        json,
        "sdf:proxy=box:bound=segment".parse().unwrap(),
    );
    check_method(
        &format!("{name}_sdf_paper"),
        json,
        "sdf:proxy=box".parse().unwrap(),
    );
    let analytic_box = check_method(&format!("{name}_analytic_box"), json, Method::EXACT);
    // The quad and the box launch the same ray test for every pixel the glyph covers.
    assert!(
        (sdf.iou - sdf_box.iou).abs() <= 1e-3 && (analytic.iou - analytic_box.iou).abs() <= 1e-3,
        "{name}: quad and box proxies disagree (sdf {} vs {}, analytic {} vs {})",
        sdf.iou,
        sdf_box.iou,
        analytic.iou,
        analytic_box.iou
    );
    let splat = check_method(&format!("{name}_splat"), json, "splat".parse().unwrap());
    let splat_sdf = check_method(
        &format!("{name}_splat_sdf"),
        json,
        "splat:march=sdf".parse().unwrap(),
    );
    assert!(
        splat.iou >= analytic.iou - 1e-3,
        "{name}: splat covers worse than analytic ({} vs {})",
        splat.iou,
        analytic.iou
    );
    assert!(
        splat_sdf.iou >= sdf.iou - 2e-3,
        "{name}: splat:march=sdf covers worse than sdf ({} vs {})",
        splat_sdf.iou,
        sdf.iou
    );
    assert!(
        analytic.iou >= sdf.iou - 1e-3,
        "{name}: the exact method covers worse than sdf"
    );
    sdf
}

fn check_method(name: &str, json: &str, method: Method) -> Report {
    let scene = Scene::from_json(json).expect("scene parses");
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (W, H)).expect("renderer");
    let camera = scene.camera_or_default();
    let img = renderer.render(method, &camera).expect("render");
    let path = save_for_inspection(&img, &format!("render_{name}"));
    let pin = PinholeCamera::of(&camera);
    let exact = raycast(&pin, &scene.ellipsoid_vec(), W, H, img.near());
    let want: Vec<bool> = exact.iter().map(|h| h.is_some()).collect();
    let got = coverage(&img, scene.background);
    let diff = compare_masks(&got, &want, W, H);
    let covered = want.iter().filter(|&&c| c).count();
    eprintln!(
        "{name}: {covered} exact pixels, IoU {:.5}, missing {}, extra {}, off-silhouette {} ({})",
        diff.iou,
        diff.missing,
        diff.extra,
        diff.interior_mismatches,
        path.display()
    );
    assert!(
        covered > 200,
        "{name}: test scene covers too little ({covered} px)"
    );
    assert!(
        diff.iou >= 0.99,
        "{name}: IoU {:.5} < 0.99 ({diff:?})",
        diff.iou
    );
    // Every mismatch must sit on the exact silhouette: no holes or speckles inside.
    assert_eq!(diff.interior_mismatches, 0, "{name}: {diff:?}");

    // Depth at the centre of each visible glyph, within 1e-3 of its size.
    for (g, e) in scene.ellipsoid_vec().iter().enumerate() {
        let Some((i, j)) = pin.project(e.center, W, H) else {
            continue;
        };
        let k = (j * W + i) as usize;
        let Some(hit) = exact[k].filter(|h| h.glyph == g) else {
            continue;
        };
        let size = e.radii.max_element();
        let gpu = img
            .view_depth(i, j)
            .unwrap_or_else(|| panic!("{name}: glyph {g} centre pixel ({i}, {j}) not drawn"));
        let err = (gpu - hit.view_depth).abs();
        assert!(
            err <= 1e-3 * size,
            "{name}: glyph {g} centre depth {gpu} vs exact {} (error {err:e}, size {size})",
            hit.view_depth
        );
    }

    // Pixel by pixel, the nearer surface wins: wherever the exact image shows a glyph (away
    // from silhouettes, and from curves where two surfaces are within 1 % of the glyph size),
    // the rendered depth is nearer to the nearest surface than to the one behind it.
    // Alongside, the depth error itself: sphere tracing stops within HIT_EPS of the surface in
    // the glyph's own units, which at grazing angles is a longer way along the ray.
    let mut wrong = 0;
    let mut errors = Vec::new();
    for j in 1..H - 1 {
        for i in 1..W - 1 {
            let k = (j * W + i) as usize;
            let Some(hit) = exact[k] else { continue };
            let size = scene.ellipsoid_vec()[hit.glyph].radii.max_element();
            let interior = [(-1i32, 0i32), (1, 0), (0, -1), (0, 1)]
                .iter()
                .all(|(di, dj)| {
                    let kk = ((j as i32 + dj) as u32 * W + (i as i32 + di) as u32) as usize;
                    exact[kk].is_some_and(|h| h.glyph == hit.glyph)
                });
            if !interior {
                continue;
            }
            let Some(d) = img.view_depth(i, j) else {
                wrong += 1;
                continue;
            };
            errors.push((d - hit.view_depth).abs() / size);
            let gap_view = hit.gap * hit.view_depth / hit.t;
            if hit.gap >= 1e-2 * size && (d - hit.view_depth).abs() >= 0.5 * gap_view {
                if wrong < 5 {
                    eprintln!("{name}: pixel ({i}, {j}) depth {d}, exact {hit:?}");
                }
                wrong += 1;
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let p99 = errors[(errors.len() * 99) / 100];
    let max = errors[errors.len() - 1];
    eprintln!(
        "{name}: depth error / glyph size over {} interior pixels: p99 {p99:.2e}, max {max:.2e}",
        errors.len()
    );
    assert_eq!(
        wrong, 0,
        "{name}: {wrong} interior pixels show a surface that is not the nearest"
    );
    assert!(p99 <= 1e-3, "{name}: p99 depth error {p99:e} of glyph size");
    assert!(max <= 1e-2, "{name}: max depth error {max:e} of glyph size");
    drop(renderer);
    assert_clean(&ctx);
    Report { iou: diff.iou }
}

#[test]
fn spheres() {
    let g = [
        ellipsoid([0.0, 0.0, 0.0], I3, [1.5, 1.5, 1.5], [1.0, 0.6, 0.2]),
        ellipsoid([-3.0, 1.5, -2.0], I3, [0.8, 0.8, 0.8], [0.2, 0.6, 1.0]),
        ellipsoid([2.8, -2.0, 1.0], I3, [0.4, 0.4, 0.4], [0.3, 1.0, 0.3]),
    ];
    check("spheres", &scene_json([0.0, 0.0, 12.0], [0.0; 3], &g));
}

#[test]
fn needle_50_to_1() {
    let axes = frame_along(DVec3::new(1.0, 0.4, 0.3));
    let g = [ellipsoid(
        [0.0; 3],
        axes,
        [3.0, 0.06, 0.06],
        [1.0, 1.0, 1.0],
    )];
    check("needle", &scene_json([0.0, 0.0, 12.0], [0.0; 3], &g));
}

#[test]
fn disk_50_to_1() {
    let axes = frame_along(DVec3::new(0.3, 0.2, 1.0));
    // A disk: two long radii, one short one (along axes[0], tilted towards the camera).
    let g = [ellipsoid([0.0; 3], axes, [0.06, 3.0, 3.0], [0.9, 0.9, 0.2])];
    check("disk", &scene_json([0.0, 0.0, 12.0], [0.0; 3], &g));
}

#[test]
fn oblique_axes() {
    let axes = frame_along(DVec3::new(-0.5, 0.8, 0.33));
    let g = [
        ellipsoid([0.0; 3], axes, [2.5, 1.0, 0.4], [0.8, 0.3, 0.9]),
        ellipsoid(
            [3.0, 2.0, -1.0],
            frame_along(DVec3::new(0.2, -0.1, 0.97)),
            [1.2, 0.7, 0.3],
            [0.2, 0.9, 0.9],
        ),
    ];
    check(
        "oblique",
        &scene_json([2.0, 3.0, 11.0], [0.5, 0.5, 0.0], &g),
    );
}

#[test]
fn intersecting_glyphs_cut_each_other() {
    let g = [
        ellipsoid(
            [0.0; 3],
            frame_along(DVec3::new(1.0, 0.2, 0.0)),
            [3.0, 1.0, 1.0],
            [1.0, 0.1, 0.1],
        ),
        ellipsoid(
            [0.5, 0.0, 0.3],
            frame_along(DVec3::new(0.1, 1.0, 0.5)),
            [2.8, 0.9, 1.2],
            [0.1, 0.2, 1.0],
        ),
        ellipsoid([-1.0, -0.5, 0.6], I3, [1.1, 1.1, 1.1], [0.1, 1.0, 0.2]),
    ];
    check("intersecting", &scene_json([1.0, 2.0, 10.0], [0.0; 3], &g));
}

#[test]
fn glyph_partly_behind_the_camera_plane() {
    // A long ellipsoid along z passes beside and behind the eye at (0, 0, 2).
    let g = [
        ellipsoid([0.0, -1.3, 2.0], I3, [1.0, 1.0, 4.0], [0.9, 0.5, 0.1]),
        ellipsoid([0.5, 0.5, -4.0], I3, [1.0, 0.6, 0.8], [0.2, 0.5, 0.9]),
    ];
    check(
        "behind_camera_plane",
        &scene_json([0.0, 0.0, 2.0], [0.0, 0.0, -10.0], &g),
    );
}

#[test]
fn camera_inside_a_glyph_box() {
    // The eye lies inside the box proxy of a sphere but outside the sphere itself.
    let g = [
        ellipsoid([0.0; 3], I3, [1.0, 1.0, 1.0], [0.9, 0.9, 0.9]),
        ellipsoid([0.0, 0.0, -4.0], I3, [2.0, 2.0, 0.5], [0.3, 0.4, 0.9]),
    ];
    let r = check(
        "inside_box",
        &scene_json([0.75, 0.75, 0.0], [0.0, 0.0, -4.0], &g),
    );
    assert!(r.iou >= 0.99);
}

/// Every method with the orthographic camera against the exact ray caster's parallel rays:
/// thin glyphs, oblique axes, glyphs that cut each other.
#[test]
fn orthographic_camera_thin_oblique_and_intersecting_glyphs() {
    let g = [
        ellipsoid(
            [-2.5, 1.5, 0.0],
            frame_along(DVec3::new(1.0, 0.4, 0.3)),
            [2.0, 0.05, 0.05],
            [1.0, 1.0, 1.0],
        ),
        ellipsoid(
            [2.5, 2.0, -1.0],
            frame_along(DVec3::new(0.3, 0.2, 1.0)),
            [0.05, 1.8, 1.8],
            [0.9, 0.9, 0.2],
        ),
        ellipsoid(
            [0.0, -1.5, 0.0],
            frame_along(DVec3::new(1.0, 0.2, 0.0)),
            [2.5, 0.9, 0.9],
            [1.0, 0.1, 0.1],
        ),
        ellipsoid(
            [0.4, -1.5, 0.3],
            frame_along(DVec3::new(0.1, 1.0, 0.5)),
            [2.2, 0.8, 1.0],
            [0.1, 0.2, 1.0],
        ),
    ];
    let r = check(
        "ortho_mixed",
        &orthographic(&scene_json([2.0, 3.0, 11.0], [0.5, 0.5, 0.0], &g)),
    );
    assert!(r.iou >= 0.99);
}

/// Orthographic rays start on the eye's plane: a glyph that plane cuts shows its inside
/// from the near plane on, and one that lies wholly behind it does not show.
#[test]
fn orthographic_camera_plane_cuts_a_glyph() {
    let g = [
        ellipsoid([0.0, -1.3, 2.0], I3, [1.0, 1.0, 4.0], [0.9, 0.5, 0.1]),
        ellipsoid([0.5, 1.0, -4.0], I3, [1.0, 0.6, 0.8], [0.2, 0.5, 0.9]),
        ellipsoid([-1.5, 1.5, 4.0], I3, [0.7, 0.7, 0.7], [0.2, 0.9, 0.2]),
    ];
    check(
        "ortho_cut_by_eye_plane",
        &orthographic(&scene_json([0.0, 0.0, 2.0], [0.0, 0.0, -10.0], &g)),
    );
}

/// What makes the camera orthographic, measured on the image: equal spheres at different
/// depths are equally wide (and perspective makes the near one wider), and the orthographic
/// view is 2·|target − eye|·tan(fov/2) high.
#[test]
fn orthographic_sizes_do_not_depend_on_depth() {
    let g = [
        ellipsoid([-2.0, 0.0, 6.0], I3, [1.0, 1.0, 1.0], [0.9, 0.9, 0.9]),
        ellipsoid([2.0, 0.0, -6.0], I3, [1.0, 1.0, 1.0], [0.9, 0.9, 0.9]),
    ];
    let json = scene_json([0.0, 0.0, 12.0], [0.0; 3], &g);
    let ctx = context();
    // Widest run of covered pixels on the centre row, left and right half.
    let widths = |json: &str| {
        let scene = Scene::from_json(json).unwrap();
        let mut renderer = Renderer::new(&ctx, &scene, (W, H)).unwrap();
        let img = renderer
            .render(Method::EXACT, &scene.camera_or_default())
            .unwrap();
        let cov = coverage(&img, scene.background);
        let row = |lo: u32, hi: u32| {
            (lo..hi)
                .filter(|&i| cov[((H / 2) * W + i) as usize])
                .count() as f64
        };
        (row(0, W / 2), row(W / 2, W))
    };
    let (near_p, far_p) = widths(&json);
    let (near_o, far_o) = widths(&orthographic(&json));
    eprintln!("perspective widths {near_p} / {far_p}, orthographic {near_o} / {far_o}");
    assert!(near_p > 1.5 * far_p, "perspective: {near_p} vs {far_p}");
    assert!(
        (near_o - far_o).abs() <= 1.0,
        "orthographic: {near_o} vs {far_o}"
    );
    // Diameter 2 in a view 2·12·tan 20° = 8.735 high, 256 pixels: 58.6 pixels.
    let want = 2.0 / (2.0 * 12.0 * 20f64.to_radians().tan()) * H as f64;
    assert!((near_o - want).abs() <= 1.5, "{near_o} px, want {want:.1}");
    assert_clean(&ctx);
}

/// The device's orientation letters (render::label_overlay, what the viewer and `render
/// --labels` draw) are the CPU's (render::labels) pixel for pixel, over glyphs and background,
/// at the sizes where the letters' cells are 1, 3 and 6 pixels.
#[test]
fn device_orientation_letters_equal_the_cpu_ones() {
    let g = [
        ellipsoid([0.0, 0.0, 0.0], I3, [4.0, 3.0, 1.0], [0.2, 0.6, 1.0]),
        ellipsoid([-3.0, 2.0, -1.0], I3, [1.0, 1.0, 1.0], [0.9, 0.9, 0.9]),
    ];
    let json = scene_json([2.0, 3.0, 11.0], [0.0; 3], &g);
    let scene = Scene::from_json(&json).unwrap();
    let camera = scene.camera_or_default();
    let ctx = context();
    for size in [(150, 120), (400, 500), (1000, 960)] {
        let mut renderer = Renderer::new(&ctx, &scene, size).unwrap();
        let mut want = renderer.render(Method::EXACT, &camera).unwrap();
        glyphmarch::render::labels::draw_orientation_labels(&mut want, &camera);
        renderer.set_orientation_labels(true).unwrap();
        let got = renderer.render(Method::EXACT, &camera).unwrap();
        save_for_inspection(&got, &format!("labels_{}x{}", size.0, size.1));
        let differ = (0..want.rgba.len() / 4)
            .filter(|&k| got.rgba[4 * k..4 * k + 3] != want.rgba[4 * k..4 * k + 3])
            .count();
        let ink = (0..got.rgba.len() / 4)
            .filter(|&k| got.rgba[4 * k..4 * k + 3] == [235, 235, 235])
            .count();
        assert!(ink > 4 * 10, "{size:?}: {ink} ink pixels");
        assert_eq!(
            differ, 0,
            "{size:?}: {differ} pixels differ from the CPU letters"
        );
    }
    assert_clean(&ctx);
}

#[test]
fn scene_without_ellipsoids_builds_nothing() {
    let scene =
        Scene::from_json(r#"{"camera": {"eye": [0, 0, 5], "target": [0, 0, 0]}, "glyphs": []}"#)
            .unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (32, 32)).unwrap();
    let img = renderer
        .render(
            Method::Sdf(SdfSettings::default()),
            &scene.camera_or_default(),
        )
        .unwrap();
    assert!(!renderer.has_instance_buffer());
    assert!(renderer.built_pipelines().is_empty());
    assert!(img.coverage(scene.background).iter().all(|&c| !c));
    drop(renderer);
    assert_clean(&ctx);
}
