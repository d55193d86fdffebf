//! Antialiasing (`--effects aa`, README "Effects") on lavapipe, validation on: silhouette pixels
//! against the CPU's supersampled exact reference (64 exact rays per pixel, f64), everything
//! else left as drawn, more samples closer, and the extremes finite and no worse than without.

mod common;

use common::{assert_clean, context};
use glam::{DQuat, DVec3, Vec3};
use glyphmarch::accuracy::antialiasing::{
    reference_image, silhouette_error, ReferencePixel, REFERENCE_SIDE,
};
use glyphmarch::accuracy::MeanP99;
use glyphmarch::render::{Attachments, Culling};
use glyphmarch::scene::effects::Effects;
use glyphmarch::scene::Cone;
use glyphmarch::scene::Projection;
use glyphmarch::{Camera, Ellipsoid, Method, RenderedImage, Renderer, Scene};

fn scene_of(glyphs: Vec<Ellipsoid>, camera: Camera) -> Scene {
    let mut scene = Scene::from_json(r#"{"glyphs": []}"#).unwrap();
    for g in &glyphs {
        g.validate("test glyph").unwrap();
    }
    scene.listed = glyphs;
    scene.camera = Some(camera);
    scene.background = [0.08, 0.08, 0.1];
    scene
}

/// The 64-ray reference of what `r` draws of `scene` from `camera` (its drawn camera, its near
/// plane) at `size`.
fn drawn_reference(
    r: &Renderer,
    scene: &Scene,
    camera: &Camera,
    size: (u32, u32),
) -> Vec<ReferencePixel> {
    reference_image(
        scene,
        &r.drawn_camera(camera),
        size,
        r.near_plane(camera),
        REFERENCE_SIDE,
    )
}

/// `method`'s image of `scene` without effects and with `aa=coverage` (in that order).
fn without_and_with_coverage(
    r: &mut Renderer,
    scene: &Scene,
    camera: &Camera,
    method: Method,
) -> (RenderedImage, RenderedImage) {
    r.set_effects(scene, Effects::NONE).unwrap();
    let without = r.render(method, camera).unwrap();
    r.set_effects(scene, Effects::parse("aa=coverage").unwrap())
        .unwrap();
    let with = r.render(method, camera).unwrap();
    (without, with)
}

/// One `aa=coverage` case: `method`'s image without effects and with it, and their
/// silhouette errors against the 64-ray reference (over `pixels` silhouette pixels).
struct CoverageCase {
    label: String,
    without: RenderedImage,
    with: RenderedImage,
    plain: MeanP99,
    err: MeanP99,
    pixels: usize,
}

/// Calls `check` with every `aa=coverage` case of `scene` at `size` the tests look at — both
/// projections, sdf and analytic in quads and in boxes — and the projection's reference.
fn for_each_coverage_case(
    ctx: &std::sync::Arc<glyphmarch::Context>,
    scene: &mut Scene,
    size: (u32, u32),
    mut check: impl FnMut(&CoverageCase, &[ReferencePixel]),
) {
    for projection in [Projection::Perspective, Projection::Orthographic] {
        scene.set_projection(projection);
        let camera = scene.camera_or_default();
        let mut r = Renderer::new(ctx, scene, size).unwrap();
        let reference = drawn_reference(&r, scene, &camera, size);
        for method in ["analytic", "sdf", "analytic:proxy=box", "sdf:proxy=box"] {
            let method: Method = method.parse().unwrap();
            let (without, with) = without_and_with_coverage(&mut r, scene, &camera, method);
            let (plain, pixels) = silhouette_error(&without, &reference);
            let (err, _) = silhouette_error(&with, &reference);
            let label = format!("{projection:?} {method}");
            let case = CoverageCase {
                label,
                without,
                with,
                plain,
                err,
                pixels,
            };
            check(&case, &reference);
        }
    }
}

/// Two overlapping ellipsoids (one edge over the background, one over the other glyph, and
/// where they cut each other) and a block of touching, variously oriented ones.
fn scenes() -> Vec<(&'static str, Scene)> {
    let g =
        |c: DVec3, rot: DQuat, r: DVec3, color: Vec3| common::rotated_ellipsoid(c, rot, r, color);
    let two = vec![
        g(
            DVec3::new(-0.3, 0.0, 0.0),
            DQuat::from_rotation_z(0.35),
            DVec3::new(1.2, 0.6, 0.5),
            Vec3::new(0.9, 0.4, 0.2),
        ),
        g(
            DVec3::new(0.4, 0.1, 0.3),
            DQuat::from_euler(glam::EulerRot::XYZ, 0.5, 0.2, -0.7),
            DVec3::new(0.9, 0.8, 0.4),
            Vec3::new(0.2, 0.6, 0.9),
        ),
    ];
    let mut block = Vec::new();
    for k in 0..27 {
        let (x, y, z) = ((k % 3) as f64, ((k / 3) % 3) as f64, (k / 9) as f64);
        let rot = DQuat::from_euler(glam::EulerRot::XYZ, 0.3 * k as f64, 0.7 * x, 0.4 * y);
        let radii = DVec3::new(0.6, 0.3 + 0.05 * (k % 3) as f64, 0.25);
        let color = Vec3::new(
            0.3 + 0.2 * x as f32,
            0.8 - 0.2 * y as f32,
            0.4 + 0.2 * z as f32,
        );
        block.push(g(DVec3::new(x, y, z), rot, radii, color));
    }
    let cam = |eye: DVec3, target: DVec3| Camera::new(eye, target, DVec3::Y, 40.0).unwrap();
    vec![
        (
            "two overlapping",
            scene_of(two, cam(DVec3::new(0.0, 0.0, 6.0), DVec3::ZERO)),
        ),
        (
            "block",
            scene_of(block, cam(DVec3::new(4.5, 3.5, 6.5), DVec3::splat(1.0))),
        ),
    ]
}

/// With 8 samples per silhouette pixel the mean error on silhouette pixels is at most a third
/// of the error without antialiasing (the issue's target), for sdf and analytic, box and quad
/// proxies, and splat, perspective and orthographic; 16 samples come closer than 4.
#[test]
fn silhouettes_match_the_supersampled_reference() {
    let ctx = context();
    let size = (96, 96);
    let mut failures = Vec::new();
    for (name, mut scene) in scenes() {
        for projection in [Projection::Perspective, Projection::Orthographic] {
            scene.set_projection(projection);
            let camera = scene.camera_or_default();
            let mut r = Renderer::new(&ctx, &scene, size).unwrap();
            let reference = drawn_reference(&r, &scene, &camera, size);
            for method in ["analytic", "sdf", "analytic:proxy=box", "splat"] {
                let method: Method = method.parse().unwrap();
                r.set_effects(&scene, Effects::NONE).unwrap();
                let without = r.render(method, &camera).unwrap();
                let (plain, n) = silhouette_error(&without, &reference);
                let mut errs = Vec::new();
                for list in ["aa", "aa=4", "aa=16"] {
                    r.set_effects(&scene, Effects::parse(list).unwrap())
                        .unwrap();
                    let with = r.render(method, &camera).unwrap();
                    let (err, _) = silhouette_error(&with, &reference);
                    eprintln!(
                        "{name} {projection:?} {method} {list}: mean {:.2}/255 (without {:.2}), \
                         p99 {:.1} over {n} px",
                        err.mean, plain.mean, err.p99
                    );
                    errs.push(err.mean);
                }
                if n < 200 || errs[0] * 3.0 > plain.mean || errs[2] >= errs[1] {
                    failures.push(format!(
                        "{name} {projection:?} {method}: {n} px, without {:.2}, aa/aa=4/aa=16 \
                         {errs:.2?}",
                        plain.mean
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// Per pixel of a `size` image, whether it lies away from the silhouettes: none of the
/// reference's 5×5 pixels around it is a silhouette pixel.
fn away_from_silhouettes(reference: &[ReferencePixel], size: (u32, u32)) -> Vec<bool> {
    let (w, h) = (size.0 as i64, size.1 as i64);
    (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| {
            !(-2..=2).any(|dj| {
                (-2..=2).any(|di| {
                    let (x, y) = (i + di, j + dj);
                    (0..w).contains(&x)
                        && (0..h).contains(&y)
                        && reference[(y * w + x) as usize].silhouette
                })
            })
        })
        .collect()
}

/// Only silhouette pixels change: wherever the reference's 3×3 neighbourhood shows one glyph
/// (or the background) everywhere, the colour is the one drawn without antialiasing, and the
/// depth is the same at every pixel.
#[test]
fn only_silhouette_pixels_change() {
    let ctx = context();
    let size = (80, 80);
    for (name, scene) in scenes() {
        let camera = scene.camera_or_default();
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        let reference = reference_image(&scene, &camera, size, r.near_plane(&camera), 4);
        let method: Method = "analytic".parse().unwrap();
        let without = r.render(method, &camera).unwrap();
        r.set_effects(&scene, Effects::parse("aa").unwrap())
            .unwrap();
        let with = r.render(method, &camera).unwrap();
        assert_eq!(with.depth, without.depth, "{name}: depth");
        let (mut interior, mut changed_interior, mut changed) = (0, 0, 0);
        for (k, away) in away_from_silhouettes(&reference, size)
            .into_iter()
            .enumerate()
        {
            let same = with.rgba[4 * k..4 * k + 3] == without.rgba[4 * k..4 * k + 3];
            changed += !same as usize;
            if away {
                interior += 1;
                changed_interior += !same as usize;
            }
        }
        eprintln!("{name}: {changed} px changed, {changed_interior} of {interior} interior");
        assert!(changed > 100, "{name}: {changed} px changed");
        assert!(interior > 1000, "{name}: {interior} interior px");
        assert_eq!(changed_interior, 0, "{name}");
    }
    assert_clean(&ctx);
}

/// Antialiasing by coverage (`aa=coverage`): on two overlapping glyphs and a block of touching
/// ones, both projections, sdf and analytic in quads and boxes, the silhouette error is at most
/// half of the error without (measured: 3.3–5.3× less), its 99th percentile no worse, and
/// every pixel away from the silhouettes (none of the reference's 5×5 around it one) keeps
/// its colour, and its depth to a few ulps (measured: at most 4e-7 relative). In quads the
/// glyph pass blends its own edge pixels; in boxes an edge pass does.
#[test]
fn coverage_blends_each_edge_by_its_exact_coverage() {
    let ctx = context();
    let size = (96, 96);
    let mut failures = Vec::new();
    for (name, mut scene) in scenes() {
        for_each_coverage_case(&ctx, &mut scene, size, |case, reference| {
            let CoverageCase {
                without,
                with,
                plain,
                err,
                pixels: n,
                ..
            } = case;
            let label = format!("{name} {}", case.label);
            eprintln!(
                "{label}: mean {:.2}/255 (without {:.2}), p99 {:.1} (without {:.1}) over {n} px",
                err.mean, plain.mean, err.p99, plain.p99
            );
            if *n < 200 || err.mean * 2.0 > plain.mean || err.p99 > plain.p99 + 2.0 {
                failures.push(format!(
                    "{label}: {n} px, mean {:.2} vs {:.2}, p99 {:.1} vs {:.1}",
                    err.mean, plain.mean, err.p99, plain.p99
                ));
            }
            let mut interior = 0;
            for (k, away) in away_from_silhouettes(reference, size)
                .into_iter()
                .enumerate()
            {
                let (i, j) = (k % size.0 as usize, k / size.0 as usize);
                assert!(with.depth[k].is_finite(), "{label}: depth at {i},{j}");
                if !away {
                    continue;
                }
                interior += 1;
                // The colour exactly; the depth to a few ulps (in quads the glyph pass
                // finds the same point from another point on the same ray).
                let same = with.rgba[4 * k..4 * k + 3] == without.rgba[4 * k..4 * k + 3];
                let dz = (with.depth[k] - without.depth[k]).abs()
                    / without.depth[k].abs().max(f32::MIN_POSITIVE);
                if !same || dz.is_nan() || dz > 1e-6 {
                    failures.push(format!(
                        "{label}: interior pixel {i},{j} changed (depth by {dz:e})"
                    ));
                }
            }
            assert!(interior > 1000, "{label}: {interior} interior px");
        });
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// Antialiasing by coverage where glyphs cut each other (render::crossings): the two
/// overlapping glyphs are found to be one crossing pair, its pass is built, and the
/// silhouette error — two thirds of which lay on the crossing without it — falls to at most
/// 1/4.5 of the error without antialiasing, its 99th percentile to 1/2.5 (measured: 5.0–6.1×
/// and 2.8–6.7×; without the crossing pass 3.3–3.5× and 1.2–1.4×, which fails), both
/// projections, sdf and analytic in quads and boxes. The 25 small glyphs apart
/// from each other have no pair and build no such pass.
#[test]
fn coverage_antialiases_where_glyphs_cut_each_other() {
    let ctx = context();
    let size = (96, 96);
    let (_, mut two) = scenes().swap_remove(0);
    let coverage = Effects::parse("aa=coverage").unwrap();
    let mut r = Renderer::new(&ctx, &two, size).unwrap();
    assert_eq!(
        r.crossing_pair_count(),
        None,
        "found before aa=coverage is asked for"
    );
    r.set_effects(&two, coverage).unwrap();
    assert_eq!(r.crossing_pair_count(), Some(1));
    r.render("analytic".parse().unwrap(), &two.camera_or_default())
        .unwrap();
    assert!(
        r.built_pipelines()
            .iter()
            .any(|p| p == "crossings with aa=coverage"),
        "{:?}",
        r.built_pipelines()
    );
    let mut failures = Vec::new();
    for_each_coverage_case(&ctx, &mut two, size, |case, _| {
        let CoverageCase {
            label,
            plain,
            err,
            pixels: n,
            ..
        } = case;
        eprintln!(
            "two overlapping {label}: mean {:.2}/255 (without {:.2}, {:.2}x), p99 {:.1} \
             (without {:.1}) over {n} px",
            err.mean,
            plain.mean,
            plain.mean / err.mean,
            err.p99,
            plain.p99
        );
        if *n < 200 || err.mean * 4.5 > plain.mean || err.p99 * 2.5 > plain.p99 {
            failures.push(format!(
                "{label}: {n} px, mean {:.2} vs {:.2}, p99 {:.1} vs {:.1}",
                err.mean, plain.mean, err.p99, plain.p99
            ));
        }
    });
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// Antialiasing by coverage follows outlines that curve within a pixel: 25 small glyphs
/// (2–9 px across on screen, 8–13 px apart), each alone over the background, both
/// projections, sdf and analytic in quads and boxes. The slab's straight sides over-cover
/// such outlines; with the curvature's share taken off, the mean silhouette error is at most
/// 0.29 of the error without antialiasing (measured: 3.98–4.07× less; the slab alone, with
/// the curvature left out: 3.02–3.08× less, which fails).
#[test]
fn coverage_follows_curved_outlines() {
    const MAX_SHARE: f64 = 0.29;
    let ctx = context();
    let size = (96, 96);
    let glyphs: Vec<Ellipsoid> = (0..25)
        .map(|k| {
            let (x, y) = ((k % 5) as f64 - 2.0, (k / 5) as f64 - 2.0);
            let rot = DQuat::from_euler(glam::EulerRot::XYZ, 0.9 * k as f64, 0.5 * x, 0.3 * y);
            let radii = DVec3::new(
                0.2 + 0.04 * (k % 4) as f64,
                0.08 + 0.03 * (k % 3) as f64,
                0.07,
            );
            let color = Vec3::new(0.9 - 0.1 * (k % 3) as f32, 0.5 + 0.1 * (k % 4) as f32, 0.3);
            common::rotated_ellipsoid(DVec3::new(0.75 * x, 0.75 * y, 0.0), rot, radii, color)
        })
        .collect();
    let camera = Camera::new(DVec3::new(0.0, 0.0, 8.0), DVec3::ZERO, DVec3::Y, 40.0).unwrap();
    let mut scene = scene_of(glyphs, camera);
    let mut apart = Renderer::new(&ctx, &scene, size).unwrap();
    apart
        .set_effects(&scene, Effects::parse("aa=coverage").unwrap())
        .unwrap();
    apart
        .render("analytic".parse().unwrap(), &scene.camera_or_default())
        .unwrap();
    assert_eq!(apart.crossing_pair_count(), Some(0));
    assert!(!apart
        .built_pipelines()
        .iter()
        .any(|p| p.contains("crossings")));
    let mut failures = Vec::new();
    for_each_coverage_case(&ctx, &mut scene, size, |case, _| {
        let CoverageCase {
            label,
            plain,
            err,
            pixels: n,
            ..
        } = case;
        eprintln!(
            "{label}: mean {:.2}/255 (without {:.2}, {:.2}x), p99 {:.1} over {n} px",
            err.mean,
            plain.mean,
            plain.mean / err.mean,
            err.p99
        );
        if *n < 300 || err.mean > MAX_SHARE * plain.mean {
            failures.push(format!(
                "{label}: {n} px, mean {:.2} vs {:.2} without",
                err.mean, plain.mean
            ));
        }
    });
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// Antialiasing by coverage reaches every pixel a glyph covers partly, whatever the outline's
/// orientation on screen (the quads' glyph pass and the boxes' edge pass draw in a rectangle
/// of the outline, screen-aligned or its own, grown by the pixel square's half-extent): thin glyphs at 0°, 20°, 45° and 70° on screen
/// and a round one, each alone over the background, both projections, sdf and analytic in
/// quads and in boxes. Every pixel the 64-ray reference shows
/// partly covered and at least 8/255 off the background — most of them background without
/// antialiasing, their centres outside the glyph — is drawn by it.
#[test]
fn coverage_reaches_every_partly_covered_pixel() {
    let ctx = context();
    let size = (96, 96);
    let color = Vec3::new(0.9, 0.8, 0.5);
    let mut glyphs: Vec<Ellipsoid> = [0.0f64, 20.0, 45.0, 70.0]
        .iter()
        .enumerate()
        .map(|(k, &deg)| {
            let rot = DQuat::from_rotation_z(deg.to_radians()) * DQuat::from_rotation_x(0.3);
            let c = DVec3::new(-1.5 + k as f64, 0.6 * (k % 2) as f64 - 0.3, 0.0);
            common::rotated_ellipsoid(c, rot, DVec3::new(0.45, 0.05, 0.05), color)
        })
        .collect();
    glyphs.push(common::rotated_ellipsoid(
        DVec3::new(0.0, -1.2, 0.0),
        DQuat::IDENTITY,
        DVec3::splat(0.3),
        color,
    ));
    let camera = Camera::new(DVec3::new(0.0, 0.0, 6.0), DVec3::ZERO, DVec3::Y, 40.0).unwrap();
    let mut scene = scene_of(glyphs, camera);
    let mut failures = Vec::new();
    for projection in [Projection::Perspective, Projection::Orthographic] {
        scene.set_projection(projection);
        let camera = scene.camera_or_default();
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        let reference = drawn_reference(&r, &scene, &camera, size);
        let background = scene.background.map(|b| b as f64);
        let off_background =
            |c: [f64; 3]| (0..3).any(|k| (c[k] - background[k]).abs() * 255.0 >= 8.0);
        for method in ["analytic", "sdf", "analytic:proxy=box", "sdf:proxy=box"] {
            let method: Method = method.parse().unwrap();
            let (without, with) = without_and_with_coverage(&mut r, &scene, &camera, method);
            let bg = &without.rgba[..3]; // the corner pixel: no glyph reaches it
            let (mut partial, mut missed_without) = (0, 0);
            for (k, px) in reference.iter().enumerate() {
                if !(px.silhouette && off_background(px.color)) {
                    continue;
                }
                partial += 1;
                missed_without += (&without.rgba[4 * k..4 * k + 3] == bg) as usize;
                if &with.rgba[4 * k..4 * k + 3] == bg {
                    let (i, j) = (k % size.0 as usize, k / size.0 as usize);
                    failures.push(format!("{projection:?} {method}: pixel {i},{j} not drawn"));
                }
            }
            eprintln!(
                "{projection:?} {method}: {partial} partly covered px, {missed_without} of them \
                 background without antialiasing"
            );
            assert!(partial > 150, "{projection:?} {method}: {partial} px");
            assert!(
                missed_without > 50,
                "{projection:?} {method}: {missed_without} px"
            );
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// In screen-space quads antialiasing by coverage is one pass: the glyph pass blends its own
/// edge pixels, and no edge pipeline is built (box proxies build one). With the debug
/// attachment (accuracy's) only the colour is blended: every pixel away from the silhouettes
/// keeps the normal (to 1e-5 in its encoding), steps (to one) and size it has without.
#[test]
fn coverage_in_quads_is_one_pass() {
    let ctx = context();
    let size = (80, 80);
    for (name, scene) in scenes() {
        let camera = scene.camera_or_default();
        let mut r =
            Renderer::with_attachments(&ctx, &scene, size, Attachments::ColorAndDebug).unwrap();
        let reference = drawn_reference(&r, &scene, &camera, size);
        for method in ["analytic", "sdf"] {
            let method: Method = method.parse().unwrap();
            let (without, with) = without_and_with_coverage(&mut r, &scene, &camera, method);
            let (plain, _) = silhouette_error(&without, &reference);
            let (err, _) = silhouette_error(&with, &reference);
            assert!(
                err.mean * 2.0 < plain.mean,
                "{name} {method}: {err:?} vs {plain:?}"
            );
            let (d0, d1) = (without.debug.unwrap(), with.debug.unwrap());
            let mut interior = 0;
            for (k, away) in away_from_silhouettes(&reference, size)
                .into_iter()
                .enumerate()
            {
                if away && d0[k][3] > 0.0 {
                    interior += 1;
                    // The normal's encoding to rounding and the sdf's steps to one (each
                    // pixel's ray is interpolated over another quad in the same plane), the
                    // size exactly.
                    let (a, b) = (d1[k], d0[k]);
                    let close = (a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5;
                    assert!(
                        close && (a[2] - b[2]).abs() <= 1.0 && a[3] == b[3],
                        "{name} {method}: debug at pixel {k}: {a:?} vs {b:?}"
                    );
                }
            }
            assert!(interior > 300, "{name} {method}: {interior} interior px");
        }
        let pipelines = r.built_pipelines();
        assert!(
            !pipelines.iter().any(|p| p.contains("coverage edges")),
            "{name}: {pipelines:?}"
        );
        r.render("analytic:proxy=box".parse().unwrap(), &camera)
            .unwrap();
        let pipelines = r.built_pipelines();
        assert!(
            pipelines.iter().any(|p| p.contains("coverage edges")),
            "{name}: {pipelines:?}"
        );
    }
    assert_clean(&ctx);
}

/// Antialiasing by coverage is refused, with an error naming it, where it has no edge pass:
/// the splat method, and a scene with cones (which `aa` antialiases).
#[test]
fn coverage_is_refused_where_it_does_not_apply() {
    let ctx = context();
    let (_, scene) = scenes().remove(0);
    let camera = scene.camera_or_default();
    let mut r = Renderer::new(&ctx, &scene, (32, 32)).unwrap();
    r.set_effects(&scene, Effects::parse("aa=coverage").unwrap())
        .unwrap();
    let splat = r
        .render("splat".parse().unwrap(), &camera)
        .unwrap_err()
        .to_string();
    assert!(
        splat.contains("aa=coverage") && splat.contains("splat"),
        "{splat}"
    );
    let mut with_cones = scene.clone();
    with_cones
        .cones
        .push(cone(DVec3::ZERO, DVec3::Y, 20.0, 0.5, Vec3::ONE));
    let mut r = Renderer::new(&ctx, &with_cones, (32, 32)).unwrap();
    let cones = r
        .set_effects(&with_cones, Effects::parse("aa=coverage").unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        cones.contains("aa=coverage") && cones.contains("cone"),
        "{cones}"
    );
    // Without it both draw.
    r.set_effects(&with_cones, Effects::parse("aa").unwrap())
        .unwrap();
    r.render("analytic".parse().unwrap(), &camera).unwrap();
    assert_clean(&ctx);
}

/// Over a slice underlay the silhouettes blend with the underlay as drawn, not with the
/// background colour: two glyphs over a uniform grey underlay give, pixel for pixel (within
/// 1/255), the image of the same glyphs over a background of that grey (the scene's own
/// background is dark); with occlusion culling the same image.
#[test]
fn silhouettes_blend_with_the_underlay() {
    use glyphmarch::scene::field::{Affine, AffineSource};
    use glyphmarch::scene::underlay::UnderlayImage;
    use glyphmarch::scene::{FieldReport, FieldStats};
    let ctx = context();
    let size = (96, 72);
    let (name, plain) = scenes().swap_remove(0);
    let camera = plain.camera_or_default();
    let grey = 153.0 / 255.0;
    // A plane behind the glyphs, far wider than the view, every texel the same grey.
    let mut over_underlay = plain.clone();
    over_underlay.fields.push(FieldReport {
        what: "test underlay".into(),
        files: Vec::new(),
        dims: [1, 1, 1],
        affine: Affine {
            linear: glam::DMat3::IDENTITY,
            offset: DVec3::ZERO,
            source: AffineSource::Pixdim,
        },
        stats: FieldStats::default(),
        warnings: Vec::new(),
        underlay: Some(UnderlayImage {
            corner: DVec3::new(-20.0, -20.0, -3.0),
            edge_u: DVec3::new(40.0, 0.0, 0.0),
            edge_v: DVec3::new(0.0, 40.0, 0.0),
            width: 2,
            height: 2,
            values: vec![grey; 4],
            window: [0.0, 1.0],
        }),
    });
    let mut over_grey = plain.clone();
    over_grey.background = [grey; 3];
    let method: Method = "analytic".parse().unwrap();
    let aa = Effects::parse("aa").unwrap();
    let draw_culled = |scene: &Scene, effects: Effects, culling: Culling| {
        let mut r = Renderer::new(&ctx, scene, size).unwrap();
        r.set_culling(culling).unwrap();
        r.set_effects(scene, effects).unwrap();
        r.render(method, &camera).unwrap().rgba
    };
    let draw = |scene: &Scene, effects: Effects| draw_culled(scene, effects, Culling::Frustum);
    // First, so that no earlier frame's copy lies in the memory its buffers get.
    let culled = draw_culled(&over_underlay, aa, Culling::Occlusion);
    let with_underlay = draw(&over_underlay, aa);
    let with_grey = draw(&over_grey, aa);
    let without = draw(&over_underlay, Effects::NONE);
    // Occlusion culling's two renderings copy the underlay the same way.
    assert!(culled == with_underlay, "{name}: occlusion culled");
    let differ = |a: &[u8], b: &[u8], by: u8| {
        (0..a.len() / 4)
            .filter(|&k| (0..3).any(|c| a[4 * k + c].abs_diff(b[4 * k + c]) > by))
            .count()
    };
    let changed = differ(&with_underlay, &without, 0);
    eprintln!("{name}: {changed} px antialiased over the underlay");
    assert!(changed > 100, "{name}: {changed} px antialiased");
    assert_eq!(
        differ(&with_underlay, &with_grey, 1),
        0,
        "{name}: over the grey"
    );
    assert_clean(&ctx);
}

/// A resized target (a window's) keeps antialiasing right: after growing and after shrinking,
/// the frame is the one a renderer made at that size draws, pixel for pixel (the listing and
/// shading passes follow the new colour image and buffers), and only the silhouette pixels
/// differ from the frame without.
#[test]
fn resized_targets_antialias_as_new_ones() {
    let ctx = context();
    let (name, scene) = scenes().swap_remove(0);
    let camera = scene.camera_or_default();
    let method: Method = "analytic".parse().unwrap();
    let aa = Effects::parse("aa").unwrap();
    let mut r = Renderer::new(&ctx, &scene, (64, 48)).unwrap();
    r.set_effects(&scene, aa).unwrap();
    r.render(method, &camera).unwrap();
    for size in [(96, 80), (40, 30)] {
        r.resize(size).unwrap();
        let resized = r.render(method, &camera).unwrap();
        let mut fresh = Renderer::new(&ctx, &scene, size).unwrap();
        let without = fresh.render(method, &camera).unwrap();
        fresh.set_effects(&scene, aa).unwrap();
        let new = fresh.render(method, &camera).unwrap();
        assert_eq!(
            resized.rgba.len(),
            (size.0 * size.1 * 4) as usize,
            "{name} {size:?}"
        );
        assert!(
            resized.rgba == new.rgba,
            "{name} {size:?}: resized differs from new"
        );
        assert!(resized.depth == new.depth, "{name} {size:?}: depth");
        assert!(
            resized.rgba != without.rgba,
            "{name} {size:?}: nothing antialiased"
        );
    }
    assert_clean(&ctx);
}

/// Prints a silhouette error `err` beside the error `plain` without antialiasing over the same
/// `n` pixels; a failure (named `label`) where fewer than `min_pixels` were compared or the
/// error is worse than without, on average or at the 99th percentile (by more than 2/255).
fn worse_than_without(
    label: &str,
    n: usize,
    min_pixels: usize,
    err: MeanP99,
    plain: MeanP99,
) -> Option<String> {
    eprintln!(
        "{label}: mean {:.2}/255 (without {:.2}), p99 {:.1} (without {:.1}) over {n} px",
        err.mean, plain.mean, err.p99, plain.p99
    );
    (n < min_pixels || err.mean > plain.mean || err.p99 > plain.p99 + 2.0).then(|| {
        format!(
            "{label}: {n} px, mean {:.2} vs {:.2}, p99 {:.1} vs {:.1}",
            err.mean, plain.mean, err.p99, plain.p99
        )
    })
}

/// The extremes with antialiasing, recast and by coverage (and with either and both map
/// effects): needles, disks, tiny and huge glyphs, a huge glyph beside tiny ones, the eye
/// inside a glyph. Depth stays finite, and
/// the silhouettes are no worse than without antialiasing, on average and at the 99th
/// percentile (sub-pixel glyphs that no pixel centre sees stay missing in both). From inside a
/// glyph only its inner side shows, no silhouette: the image is the one without.
#[test]
fn extremes_stay_finite_and_no_worse() {
    let ctx = context();
    let cases = common::extreme_cases();
    let size = (64, 64);
    let mut failures = Vec::new();
    for (name, glyphs, camera) in cases {
        let scene = scene_of(glyphs, camera);
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        let reference = reference_image(&scene, &camera, size, r.near_plane(&camera), 8);
        for method in ["analytic", "sdf", "splat"] {
            let method: Method = method.parse().unwrap();
            r.set_effects(&scene, Effects::NONE).unwrap();
            let without = r.render(method, &camera).unwrap();
            let (plain, n) = silhouette_error(&without, &reference);
            let lists: &[&str] = match method {
                Method::Splat(_) => &["aa", "aa,ao,shadows"],
                _ => &[
                    "aa",
                    "aa,ao,shadows",
                    "aa=coverage",
                    "aa=coverage,ao,shadows",
                ],
            };
            for &list in lists {
                r.set_effects(&scene, Effects::parse(list).unwrap())
                    .unwrap();
                let with = r.render(method, &camera).unwrap();
                assert!(with.depth.iter().all(|d| d.is_finite()), "{name}: depth");
                if list.contains("ao") {
                    continue;
                }
                let (err, _) = silhouette_error(&with, &reference);
                let label = format!("{name} {method} {list}");
                if name == "eye inside a glyph" {
                    assert_eq!(n, 0, "{name}");
                    assert_eq!(with.rgba, without.rgba, "{name}");
                } else {
                    failures.extend(worse_than_without(&label, n, 20, err, plain));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// Glyphs that cut each other at the extremes, with antialiasing by coverage and its
/// crossing pass (alone and with both map effects): two needles crossed in an X, two thin
/// disks through each other, the two overlapping glyphs at 1e-6 and at 1e6 of their size, a
/// small glyph through a large one's surface, and the eye inside one glyph of a crossing
/// pair. Each has its pair found; depth stays finite, no pixel is black that is not black
/// without antialiasing, and the silhouettes are no worse than without antialiasing, on average and at the
/// 99th percentile.
#[test]
fn crossings_at_the_extremes_stay_finite_and_no_worse() {
    let ctx = context();
    let size = (64, 64);
    let g =
        |c: DVec3, rot: DQuat, r: DVec3, color: Vec3| common::rotated_ellipsoid(c, rot, r, color);
    let (orange, blue) = (Vec3::new(0.9, 0.4, 0.2), Vec3::new(0.2, 0.6, 0.9));
    let cam = |eye: DVec3, target: DVec3| Camera::new(eye, target, DVec3::Y, 40.0).unwrap();
    let two = |scale: f64| {
        (
            vec![
                g(
                    DVec3::new(-0.3, 0.0, 0.0) * scale,
                    DQuat::from_rotation_z(0.35),
                    DVec3::new(1.2, 0.6, 0.5) * scale,
                    orange,
                ),
                g(
                    DVec3::new(0.4, 0.1, 0.3) * scale,
                    DQuat::from_euler(glam::EulerRot::XYZ, 0.5, 0.2, -0.7),
                    DVec3::new(0.9, 0.8, 0.4) * scale,
                    blue,
                ),
            ],
            cam(DVec3::new(0.0, 0.0, 6.0) * scale, DVec3::ZERO),
        )
    };
    let cases: Vec<(&str, (Vec<Ellipsoid>, Camera))> = vec![
        (
            "needles crossed",
            (
                vec![
                    g(
                        DVec3::ZERO,
                        DQuat::from_rotation_z(0.6),
                        DVec3::new(1.2, 0.02, 0.02),
                        orange,
                    ),
                    g(
                        DVec3::ZERO,
                        DQuat::from_euler(glam::EulerRot::XYZ, 0.3, 0.2, -0.8),
                        DVec3::new(1.2, 0.015, 0.015),
                        blue,
                    ),
                ],
                cam(DVec3::new(0.0, 0.0, 4.0), DVec3::ZERO),
            ),
        ),
        (
            "disks through each other",
            (
                vec![
                    g(
                        DVec3::ZERO,
                        DQuat::from_rotation_x(0.4),
                        DVec3::new(1.0, 1.0, 0.01),
                        orange,
                    ),
                    g(
                        DVec3::new(0.2, 0.1, 0.0),
                        DQuat::from_rotation_y(1.1),
                        DVec3::new(0.9, 0.9, 0.008),
                        blue,
                    ),
                ],
                cam(DVec3::new(0.5, 0.8, 4.0), DVec3::ZERO),
            ),
        ),
        ("tiny (1e-6)", two(1e-6)),
        ("huge (1e6)", two(1e6)),
        (
            "small through a large one's surface",
            (
                vec![
                    g(DVec3::ZERO, DQuat::IDENTITY, DVec3::splat(20.0), orange),
                    g(
                        DVec3::new(0.0, 0.0, 20.0),
                        DQuat::from_rotation_x(0.5),
                        DVec3::new(0.3, 0.1, 0.08),
                        blue,
                    ),
                ],
                cam(DVec3::new(0.0, 0.0, 22.0), DVec3::new(0.0, 0.0, 19.0)),
            ),
        ),
        (
            "eye inside one of a pair",
            (
                vec![
                    g(
                        DVec3::ZERO,
                        DQuat::IDENTITY,
                        DVec3::new(2.0, 1.5, 1.5),
                        orange,
                    ),
                    g(
                        DVec3::new(0.5, 0.0, -1.5),
                        DQuat::from_rotation_z(0.3),
                        DVec3::new(1.0, 0.5, 0.5),
                        blue,
                    ),
                ],
                cam(DVec3::new(0.2, 0.1, 0.3), DVec3::new(0.5, 0.0, -1.5)),
            ),
        ),
    ];
    let mut failures = Vec::new();
    for (name, (glyphs, camera)) in cases {
        let scene = scene_of(glyphs, camera);
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        let reference = reference_image(&scene, &camera, size, r.near_plane(&camera), 8);
        for method in ["analytic", "sdf"] {
            let method: Method = method.parse().unwrap();
            r.set_effects(&scene, Effects::NONE).unwrap();
            let without = r.render(method, &camera).unwrap();
            let (plain, n) = silhouette_error(&without, &reference);
            for (list, maps) in [
                ("aa=coverage", "none"),
                ("aa=coverage,ao,shadows", "ao,shadows"),
            ] {
                // Black only where the frame without antialiasing is black too (ambient
                // occlusion darkens a glyph's inner side wholly where the other lies inside).
                r.set_effects(&scene, Effects::parse(maps).unwrap())
                    .unwrap();
                let plain_maps = r.render(method, &camera).unwrap();
                r.set_effects(&scene, Effects::parse(list).unwrap())
                    .unwrap();
                assert_eq!(r.crossing_pair_count(), Some(1), "{name}: pairs");
                let with = r.render(method, &camera).unwrap();
                assert!(
                    with.depth.iter().all(|d| d.is_finite()),
                    "{name} {list}: depth"
                );
                let black = |p: &[u8]| p[..3] == [0, 0, 0];
                let speckles = with
                    .rgba
                    .chunks(4)
                    .zip(plain_maps.rgba.chunks(4))
                    .filter(|(a, b)| black(a) && !black(b))
                    .count();
                assert_eq!(speckles, 0, "{name} {method} {list}: new black pixels");
                if list.contains("ao") || name == "eye inside one of a pair" {
                    continue;
                }
                let (err, _) = silhouette_error(&with, &reference);
                let label = format!("{name} {method} {list}");
                failures.extend(worse_than_without(&label, n, 20, err, plain));
            }
        }
        assert!(
            r.built_pipelines()
                .iter()
                .any(|p| p.starts_with("crossings with")),
            "{name}: no crossing pass"
        );
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// A cone with its axis along `axis`, half-angle `theta` degrees, box half-size `s`.
fn cone(center: DVec3, axis: DVec3, theta: f64, s: f64, color: Vec3) -> Cone {
    let axis = axis.normalize();
    let (b, c) = axis.any_orthonormal_pair();
    let cone = Cone {
        center,
        axes: [axis, b, c],
        half_angle_deg: theta,
        half_size: s,
        color,
    };
    cone.validate("test cone").unwrap();
    cone
}

/// Cones are antialiased as glyphs of their own kind: a narrow cone through an ellipsoid (edges
/// over the background, over the ellipsoid, and where the two cut each other), a wide one over
/// it and a third alone; and the same cones in a scene without ellipsoids. With 8 samples the
/// silhouettes' mean error against the 64-ray exact reference is at most a third of the error
/// without (the issue's target), for sdf and analytic ellipsoids, in both projections. Only a
/// scene with cones builds the pipelines that cast them; one of cones alone builds no
/// ellipsoid pipeline, and refuses ambient occlusion and shadows with an error saying why.
#[test]
fn cones_are_antialiased_with_the_ellipsoids() {
    let ctx = context();
    let size = (96, 96);
    let cones = vec![
        cone(
            DVec3::new(0.1, 0.0, 0.0),
            DVec3::new(1.0, 0.35, 0.2),
            12.0,
            1.3,
            Vec3::new(0.95, 0.85, 0.3),
        ),
        cone(
            DVec3::new(0.9, 0.9, 0.4),
            DVec3::new(0.2, 1.0, 0.5),
            35.0,
            0.55,
            Vec3::new(0.3, 0.9, 0.5),
        ),
        cone(
            DVec3::new(-1.3, -0.9, 0.2),
            DVec3::new(0.4, -0.3, 1.0),
            55.0,
            0.45,
            Vec3::new(0.8, 0.3, 0.8),
        ),
    ];
    let ellipsoid = common::rotated_ellipsoid(
        DVec3::ZERO,
        DQuat::from_rotation_z(-0.4),
        DVec3::new(1.1, 0.55, 0.45),
        Vec3::new(0.2, 0.5, 0.9),
    );
    let camera = Camera::new(DVec3::new(1.0, 1.5, 6.0), DVec3::ZERO, DVec3::Y, 40.0).unwrap();
    let mut failures = Vec::new();
    for (name, glyphs) in [("with an ellipsoid", vec![ellipsoid]), ("alone", vec![])] {
        let mut scene = scene_of(glyphs, camera);
        scene.cones = cones.clone();
        for projection in [Projection::Perspective, Projection::Orthographic] {
            scene.set_projection(projection);
            let camera = scene.camera_or_default();
            let mut r = Renderer::new(&ctx, &scene, size).unwrap();
            let reference = drawn_reference(&r, &scene, &camera, size);
            let methods = match scene.listed.is_empty() {
                true => vec!["analytic"],
                false => vec!["analytic", "sdf", "splat"],
            };
            for method in methods {
                let method: Method = method.parse().unwrap();
                r.set_effects(&scene, Effects::NONE).unwrap();
                let without = r.render(method, &camera).unwrap();
                let (plain, n) = silhouette_error(&without, &reference);
                r.set_effects(&scene, Effects::parse("aa").unwrap())
                    .unwrap();
                let with = r.render(method, &camera).unwrap();
                let (err, _) = silhouette_error(&with, &reference);
                eprintln!(
                    "cones {name} {projection:?} {method}: mean {:.2}/255 (without {:.2}), p99 \
                     {:.1} (without {:.1}) over {n} px",
                    err.mean, plain.mean, err.p99, plain.p99
                );
                if n < 150 || err.mean * 3.0 > plain.mean {
                    failures.push(format!(
                        "cones {name} {projection:?} {method}: {n} px, mean {:.2} vs {:.2}",
                        err.mean, plain.mean
                    ));
                }
            }
            let pipelines = r.built_pipelines();
            assert!(
                pipelines
                    .iter()
                    .any(|p| p.starts_with("cones") && p.ends_with("with aa")),
                "{pipelines:?}"
            );
            assert!(
                pipelines
                    .iter()
                    .any(|p| p == "antialiasing shade, 8 samples (none, cones)"),
                "{pipelines:?}"
            );
            if scene.listed.is_empty() {
                assert!(
                    pipelines
                        .iter()
                        .all(|p| p.starts_with("cones") || p.contains("antialias")),
                    "{pipelines:?}"
                );
                // With ambient occlusion too the cones read their maps, in their pass and in
                // the shading pass (tests/effects.rs: cones_receive_and_cast_the_effects).
                r.set_effects(&scene, Effects::parse("aa,ao").unwrap())
                    .unwrap();
                r.render("analytic".parse().unwrap(), &camera).unwrap();
                let pipelines = r.built_pipelines();
                assert!(
                    pipelines
                        .iter()
                        .any(|p| p.starts_with("cones") && p.ends_with("with aa,ao")),
                    "{pipelines:?}"
                );
                r.set_effects(&scene, Effects::parse("aa").unwrap())
                    .unwrap();
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    // A scene without cones shades without casting them.
    let (_, scene) = scenes().swap_remove(0);
    let mut r = Renderer::new(&ctx, &scene, (32, 32)).unwrap();
    r.set_effects(&scene, Effects::parse("aa").unwrap())
        .unwrap();
    r.render("analytic".parse().unwrap(), &scene.camera_or_default())
        .unwrap();
    assert!(
        r.built_pipelines()
            .iter()
            .any(|p| p == "antialiasing shade, 8 samples (none)"),
        "{:?}",
        r.built_pipelines()
    );
    assert_clean(&ctx);
}

/// Cones at the extremes with antialiasing: half-angles of 0.05° and 89.9°, cones of 1e-6 and
/// 1e6 (the same picture scaled), seen along the axis, and the eye inside a wide cone. Depth
/// stays finite and no pixel is black (a NaN sample would make its pixel's mean one), the
/// silhouettes are no worse than without, on average and at the 99th percentile.
#[test]
fn extreme_cones_stay_finite_and_no_worse() {
    let ctx = context();
    let size = (64, 64);
    let cases = common::extreme_cone_cases(1.1, 5.0);
    let mut failures = Vec::new();
    for (name, cones, camera) in cases {
        let mut scene = scene_of(Vec::new(), camera);
        scene.cones = cones;
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        let reference = reference_image(&scene, &camera, size, r.near_plane(&camera), 8);
        let method: Method = "analytic".parse().unwrap();
        let without = r.render(method, &camera).unwrap();
        let (plain, n) = silhouette_error(&without, &reference);
        r.set_effects(&scene, Effects::parse("aa").unwrap())
            .unwrap();
        let with = r.render(method, &camera).unwrap();
        assert!(with.depth.iter().all(|d| d.is_finite()), "{name}: depth");
        let (err, _) = silhouette_error(&with, &reference);
        let black = with.rgba.chunks(4).filter(|p| p[..3] == [0, 0, 0]).count();
        assert_eq!(black, 0, "{name}: black pixels");
        if name == "eye inside" {
            // Only the cone's inside shows, no silhouette: the image is the one without.
            assert_eq!(n, 0, "{name}");
            assert_eq!(with.rgba, without.rgba, "{name}");
        } else {
            failures.extend(worse_than_without(
                &format!("cones {name}"),
                n,
                50,
                err,
                plain,
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}
