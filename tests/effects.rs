//! Ambient occlusion and soft shadows (README, "Effects") on lavapipe, validation on: the
//! device's per-glyph maps against the CPU's exact per-pixel reference (f64, dense sampling),
//! nothing built without an effect, and the extremes free of NaN and dark speckles.

mod common;

use common::{assert_clean, context};
use glam::{DQuat, DVec3, Vec3};
use glyphmarch::accuracy::effects::{effect_error, factor_image};
use glyphmarch::scene::effects::Effects;
use glyphmarch::{Camera, Ellipsoid, Method, RenderedImage, Renderer, Scene};

fn glyph(center: DVec3, rotation: DQuat, radii: DVec3) -> Ellipsoid {
    common::rotated_ellipsoid(center, rotation, radii, Vec3::new(0.9, 0.7, 0.4))
}

/// A 4×4×2 block of touching, variously oriented ellipsoids: every glyph has neighbours
/// within reach, shadows fall across them.
fn cluster() -> Scene {
    let mut glyphs = Vec::new();
    for k in 0..32 {
        let (x, y, z) = ((k % 4) as f64, ((k / 4) % 4) as f64, (k / 16) as f64);
        let rot = DQuat::from_euler(glam::EulerRot::XYZ, 0.3 * k as f64, 0.7 * x, 0.4 * y);
        let radii = DVec3::new(0.55, 0.3 + 0.05 * (k % 3) as f64, 0.22);
        glyphs.push(glyph(DVec3::new(x, y, z) * 1.0, rot, radii));
    }
    let mut scene = Scene::from_json(r#"{"glyphs": []}"#).unwrap();
    scene.listed = glyphs;
    scene.camera = Some(
        Camera::new(
            DVec3::new(1.5, 2.5, 7.5),
            DVec3::new(1.5, 1.5, 0.5),
            DVec3::Y,
            40.0,
        )
        .unwrap(),
    );
    scene.background = [0.0, 0.0, 0.0];
    scene
}

/// A generated tensor grid (seed 7, spacing 1, as `bench` draws them) seen obliquely.
fn tensor_grid(count: usize) -> Scene {
    let mut scene = Scene::from_json(&format!(
        r#"{{"glyphs": [{{"type": "tensor_grid", "count": {count}, "seed": 7}}]}}"#
    ))
    .unwrap();
    let (c, r) = scene.bounding_sphere();
    scene.camera = Some(Camera::new(c + DVec3::new(0.8, 1.1, 2.2) * r, c, DVec3::Y, 40.0).unwrap());
    scene
}

/// Each effect alone, with sdf, analytic and splat, against the exact reference: within 2/255 on
/// average with the default maps on a tensor grid, and on touching glyphs (whose contacts
/// need finer maps) within 1.5/255 at map=32, where the coarse default is measurably worse:
/// the maps' resolution is the approximation, and it converges.
#[test]
fn maps_match_the_exact_reference() {
    let ctx = context();
    let size = (96, 96);
    let mut failures = Vec::new();
    for (name, scene, map, bound) in [
        ("tensor grid", tensor_grid(343), "", 2.0),
        ("touching cluster", cluster(), ",map=32", 1.5),
    ] {
        let camera = scene.camera_or_default();
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        for method in ["analytic", "sdf", "splat", "poly724"] {
            let method: Method = method.parse().unwrap();
            let without = r.render(method, &camera).unwrap();
            for effect in ["ao", "shadows"] {
                let mut errors = Vec::new();
                for list in [format!("{effect}{map}"), format!("{effect},map=8")] {
                    let effects = Effects::parse(&list).unwrap();
                    r.set_effects(&scene, effects).unwrap();
                    let with = r.render(method, &camera).unwrap();
                    r.set_effects(&scene, Effects::NONE).unwrap();
                    let factors = factor_image(&scene, &camera, size, without.near(), effects);
                    let (err, n) = effect_error(&with, &without, &factors, scene.background);
                    eprintln!(
                        "{name} {method} {list}: mean {:.3}/255, p99 {:.3}/255 over {n} px",
                        err.mean, err.p99
                    );
                    assert!(n > 1000, "{name}: {n} px");
                    // The effect does something: many pixels change.
                    let changed = (0..with.rgba.len() / 4)
                        .filter(|&k| with.rgba[4 * k..4 * k + 3] != without.rgba[4 * k..4 * k + 3])
                        .count();
                    assert!(
                        changed > n / 10,
                        "{name} {method} {list}: {changed} px changed"
                    );
                    errors.push(err.mean);
                }
                if errors[0] > bound {
                    failures.push(format!(
                        "{name} {method} {effect}{map}: mean {:.3}/255",
                        errors[0]
                    ));
                }
                if !map.is_empty() && errors[0] >= errors[1] {
                    failures.push(format!(
                        "{name} {method} {effect}: map=8 {errors:?} not worse"
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// A 4×4×2 field at spacing 1 of uncertainty cones (half-angles 6–35°, variously oriented)
/// and, with `ellipsoids`, every third voxel an ellipsoid instead.
fn cone_field(ellipsoids: bool) -> Scene {
    use glyphmarch::scene::Cone;
    let mut scene = Scene::from_json(r#"{"glyphs": []}"#).unwrap();
    let angles = [6.0, 10.0, 15.0, 20.0, 28.0, 35.0];
    for k in 0..32usize {
        let c = DVec3::new((k % 4) as f64, ((k / 4) % 4) as f64, (k / 16) as f64);
        let a = k as f64;
        let axis = DVec3::new(
            (1.7 * a).sin(),
            (0.9 * a + 1.0).cos(),
            (2.3 * a).sin() + 0.3,
        );
        let axes = common::frame_along(axis);
        let color = Vec3::new(0.9, 0.75, 0.35);
        if ellipsoids && k % 3 == 0 {
            scene.listed.push(glyph(
                c,
                DQuat::from_mat3(&glam::DMat3::from_cols(axes[0], axes[1], axes[2])),
                DVec3::new(0.45, 0.25, 0.2),
            ));
        } else {
            scene.cones.push(Cone {
                center: c,
                axes,
                half_angle_deg: angles[k % angles.len()],
                half_size: 0.38,
                color,
            });
        }
    }
    scene.camera = Some(
        Camera::new(
            DVec3::new(1.5, -2.5, 4.5),
            DVec3::new(1.5, 1.5, 0.5),
            DVec3::Z,
            40.0,
        )
        .unwrap(),
    );
    scene.background = [0.0, 0.0, 0.0];
    scene
}

/// Cones receive ambient occlusion and shadows (their own maps over their outline and
/// azimuth) and cast them, on the ellipsoids and on each other, their other nappe on
/// themselves: against the exact reference with the cones in it, on the cone pixels and on the
/// ellipsoid pixels apart, in a field of cones and ellipsoids and one of cones alone, with
/// sdf, analytic and splat for the ellipsoids (the cones are sphere-traced in all). The maps
/// converge: at the default in a scene with cones (24) the errors are smaller than at
/// map=12, the default without cones, whose blur of the contact shading misses the
/// ambient occlusion's 2/255. With antialiasing too
/// the cones keep their effects (the shading pass reads their maps).
#[test]
fn cones_receive_and_cast_the_effects() {
    use glyphmarch::accuracy::exact::exact_image;
    let ctx = context();
    let size = (96, 96);
    let mut failures = Vec::new();
    for (name, scene) in [
        ("cones and ellipsoids", cone_field(true)),
        ("cones alone", cone_field(false)),
    ] {
        let camera = scene.camera_or_default();
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        let methods: &[&str] = match scene.listed.is_empty() {
            true => &["analytic"],
            false => &["analytic", "sdf", "splat"],
        };
        let ellipsoids = scene.ellipsoid_count() as u32;
        for &method in methods {
            let method: Method = method.parse().unwrap();
            r.set_effects(&scene, Effects::NONE).unwrap();
            let without = r.render(method, &camera).unwrap();
            let hits = exact_image(&scene, &camera, size, without.near());
            for effect in ["ao", "shadows"] {
                let mut means = Vec::new();
                for map in [",map=12", ""] {
                    let effects = Effects::parse(&format!("{effect}{map}")).unwrap();
                    r.set_effects(&scene, effects).unwrap();
                    let with = r.render(method, &camera).unwrap();
                    let factors = factor_image(&scene, &camera, size, without.near(), effects);
                    // The cones' pixels and the ellipsoids' apart.
                    let only = |cones: bool| -> Vec<Option<f64>> {
                        factors
                            .iter()
                            .zip(&hits)
                            .map(|(f, h)| {
                                f.filter(|_| h.is_some_and(|h| (h.glyph >= ellipsoids) == cones))
                            })
                            .collect()
                    };
                    let (cone_err, n_cone) =
                        effect_error(&with, &without, &only(true), scene.background);
                    let (ell_err, n_ell) =
                        effect_error(&with, &without, &only(false), scene.background);
                    let changed = (0..with.rgba.len() / 4)
                        .filter(|&k| {
                            hits[k].is_some_and(|h| h.glyph >= ellipsoids)
                                && with.rgba[4 * k..4 * k + 3] != without.rgba[4 * k..4 * k + 3]
                        })
                        .count();
                    eprintln!(
                        "{name} {method} {effect}{map}: cones {:.2}/255 (p99 {:.2}) over {n_cone} px, {changed} changed; ellipsoids {:.2}/255 over {n_ell} px",
                        cone_err.mean, cone_err.p99, ell_err.mean
                    );
                    // Measured 6.40 / 3.23 (ao, map=12), 2.61 / 1.10 (ao, the default 24),
                    // 1.44 / 0.97 (shadows, map=12) on the field of both: glyphs this close
                    // touch, and the cones' rims and tips make sharp contact shading (README,
                    // "Effects": cones).
                    let (cone_bound, ell_bound) = match (effect, map) {
                        ("ao", "") => (3.5, 1.6),
                        ("ao", _) => (8.0, 4.5),
                        _ => (2.0, 1.5),
                    };
                    if n_cone < 800 || changed < n_cone / 10 || cone_err.mean > cone_bound {
                        failures.push(format!("{name} {method} {effect}{map}: cones {n_cone} px, {changed} changed, mean {:.2}", cone_err.mean));
                    }
                    if n_ell > 0 && ell_err.mean > ell_bound {
                        failures.push(format!(
                            "{name} {method} {effect}{map}: ellipsoids mean {:.2}",
                            ell_err.mean
                        ));
                    }
                    means.push(cone_err.mean);
                }
                if means[1] >= means[0] {
                    failures.push(format!(
                        "{name} {method} {effect}: the default {means:?} not better than map=12"
                    ));
                }
            }
            // Antialiased, the interior of the cones keeps its effects: the shading pass
            // shades their silhouettes with their maps, so the image with aa,ao differs from
            // aa's times the factor only on the edges.
            let effects = Effects::parse("aa,ao").unwrap();
            r.set_effects(&scene, Effects::parse("aa").unwrap())
                .unwrap();
            let aa = r.render(method, &camera).unwrap();
            r.set_effects(&scene, effects).unwrap();
            let aa_ao = r.render(method, &camera).unwrap();
            let factors = factor_image(&scene, &camera, size, without.near(), effects);
            let (err, n) = effect_error(&aa_ao, &aa, &factors, scene.background);
            eprintln!(
                "{name} {method} aa,ao against aa: {:.2}/255 over {n} px",
                err.mean
            );
            if err.mean > 6.5 {
                failures.push(format!("{name} {method} aa,ao: mean {:.2}", err.mean));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// The scene's reaches and penumbra (`ao_reach`, `shadow_reach`, `penumbra`) are what the maps
/// are built with: on the tensor grid with a longer AO reach, a shorter shadow reach and softer
/// shadows the device still matches the exact reference made with the same settings (within
/// 2/255 on average), and the picture is not the default settings' one.
#[test]
fn reaches_and_penumbra_are_the_scenes() {
    use glyphmarch::scene::effects::EffectReaches;
    let ctx = context();
    let size = (96, 96);
    let default = tensor_grid(343);
    let mut tuned = default.clone();
    tuned.reaches = EffectReaches {
        ao: 2.0,
        shadow: 1.5,
        penumbra: 3.0,
    };
    let camera = default.camera_or_default();
    let method: Method = "analytic".parse().unwrap();
    for effect in ["ao", "shadows"] {
        let effects = Effects::parse(effect).unwrap();
        let mut images = Vec::new();
        for scene in [&default, &tuned] {
            let mut r = Renderer::new(&ctx, scene, size).unwrap();
            let without = r.render(method, &camera).unwrap();
            r.set_effects(scene, effects).unwrap();
            let with = r.render(method, &camera).unwrap();
            let factors = factor_image(scene, &camera, size, without.near(), effects);
            let (err, n) = effect_error(&with, &without, &factors, scene.background);
            eprintln!(
                "{effect} {:?}: mean {:.3}/255, p99 {:.3}/255 over {n} px",
                scene.reaches, err.mean, err.p99
            );
            assert!(n > 1000, "{effect}: {n} px");
            assert!(
                err.mean <= 2.0,
                "{effect} {:?}: mean {:.3}",
                scene.reaches,
                err.mean
            );
            images.push(with.rgba);
        }
        let moved = (0..images[0].len() / 4)
            .filter(|&k| (0..3).any(|c| images[0][4 * k + c].abs_diff(images[1][4 * k + c]) > 2))
            .count();
        assert!(
            moved > 500,
            "{effect}: {moved} px differ from the default settings'"
        );
    }
    assert_clean(&ctx);
}

/// Without an effect nothing is built for them; with one, the maps and the pipelines that read
/// them, named so.
#[test]
fn effects_are_built_only_when_asked_for() {
    let ctx = context();
    let scene = cluster();
    let camera = scene.camera_or_default();
    let mut r = Renderer::new(&ctx, &scene, (48, 48)).unwrap();
    let sdf: Method = "sdf".parse().unwrap();
    r.render(sdf, &camera).unwrap();
    assert!(r.effect_maps().is_none());
    assert!(
        r.built_pipelines().iter().all(|p| !p.contains("with")),
        "{:?}",
        r.built_pipelines()
    );
    r.set_effects(&scene, Effects::parse("ao,map=4").unwrap())
        .unwrap();
    r.render(sdf, &camera).unwrap();
    let maps = r.effect_maps().expect("maps built");
    // 32 glyphs × 4 × 5 words (each row's pairs of vertices) + the 8-word header.
    assert_eq!(maps.bytes(), (32 * 20 + 8) * 4);
    // The pipeline does not depend on the map's resolution (a push constant).
    assert!(
        r.built_pipelines().iter().any(|p| p.ends_with("with ao")),
        "{:?}",
        r.built_pipelines()
    );
    assert!(
        r.built_pipelines().iter().all(|p| !p.contains("antialias")),
        "{:?}",
        r.built_pipelines()
    );
    // Antialiasing: the glyph pipeline that records, the listing pass and the shading pass.
    r.set_effects(&scene, Effects::parse("aa=4").unwrap())
        .unwrap();
    r.render(sdf, &camera).unwrap();
    for want in [
        "with aa",
        "antialiasing classify",
        "antialiasing shade, 4 samples",
    ] {
        assert!(
            r.built_pipelines().iter().any(|p| p.contains(want)),
            "{want}: {:?}",
            r.built_pipelines()
        );
    }
    // Methods without these effects are refused while they are on (the polygons have no
    // antialiasing, boxes no effect), drawn again once they are off.
    let (poly, boxes) = ("poly100".parse().unwrap(), "boxes".parse().unwrap());
    let refusal = |r: &mut Renderer, m| r.render(m, &camera).unwrap_err().to_string();
    let why = refusal(&mut r, poly);
    assert!(
        why.contains("not poly100 (polygon glyphs have ao and shadows)"),
        "{why}"
    );
    let why = refusal(&mut r, boxes);
    assert!(why.contains("applies to the sdf and analytic"), "{why}");
    r.set_effects(&scene, Effects::NONE).unwrap();
    r.render(poly, &camera).unwrap();
    r.render(boxes, &camera).unwrap();
    assert_clean(&ctx);
}

/// Maps whose vertices one dispatch cannot number in 32 bits (1.02 million glyphs at map=64:
/// 4.31e9 vertices, though their 4.24e9 words are still indexable) are refused with an error
/// naming the option, before any list or buffer is made, and the renderer still draws
/// without them.
#[test]
fn maps_too_many_to_number_are_refused() {
    let ctx = context();
    let scene = tensor_grid(1_020_000);
    let camera = scene.camera_or_default();
    let mut r = Renderer::new(&ctx, &scene, (16, 16)).unwrap();
    let e = r
        .set_effects(&scene, Effects::parse("ao,map=64").unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("map=N") && e.contains("1020000 glyphs"), "{e}");
    assert!(r.effect_maps().is_none());
    r.set_effects(&scene, Effects::NONE).unwrap();
    r.render("analytic".parse().unwrap(), &camera).unwrap();
    assert_clean(&ctx);
}

/// The orthographic camera reads the same maps (they are view-independent).
#[test]
fn orthographic_views_match_the_reference_too() {
    let ctx = context();
    let mut scene = cluster();
    scene.set_projection(glyphmarch::scene::Projection::Orthographic);
    let size = (80, 80);
    let camera = scene.camera_or_default();
    let mut r = Renderer::new(&ctx, &scene, size).unwrap();
    let method: Method = "analytic".parse().unwrap();
    let without = r.render(method, &camera).unwrap();
    let effects = Effects::parse("ao,shadows,map=16").unwrap();
    r.set_effects(&scene, effects).unwrap();
    let with = r.render(method, &camera).unwrap();
    let factors = factor_image(
        &scene,
        &r.drawn_camera(&camera),
        size,
        without.near(),
        effects,
    );
    let (err, n) = effect_error(&with, &without, &factors, scene.background);
    eprintln!(
        "orthographic ao,shadows: mean {:.3}/255, p99 {:.3}/255 over {n} px",
        err.mean, err.p99
    );
    assert!(n > 1500 && err.mean <= 2.0, "{n} px, mean {}", err.mean);
    assert_clean(&ctx);
}

/// The extremes with both effects on: needles, disks, tiny and huge glyphs, a huge glyph beside
/// tiny ones, the eye inside a glyph (sdf, analytic and splat). No non-finite depth or
/// reference value, and no dark speckle: no pixel inside a glyph (its 8 neighbours covered
/// too) darkened by the effects more than 0.15 below every one of its neighbours. The mean error against the exact
/// reference stays within each case's stated bound (as measured with the default maps, 12:
/// where glyphs much thinner than their spacing cast sharp shadows on each other, the maps'
/// resolution is the limit, README "Effects").
#[test]
fn extremes_stay_free_of_nan_and_dark_speckles() {
    let ctx = context();
    // Each case's largest mean error in 1/255.
    let bound = |name: &str| match name {
        "disks" => 19.0,
        "huge beside tiny" => 1.0,
        "eye inside a glyph" => 7.5,
        _ => 3.0,
    };
    let cases = common::extreme_cases();
    let size = (64, 64);
    let effects = Effects::parse("ao,shadows").unwrap();
    let mut failures = Vec::new();
    for (name, glyphs, camera) in cases {
        let bound = bound(name);
        let mut scene = Scene::from_json(r#"{"glyphs": []}"#).unwrap();
        for g in &glyphs {
            g.validate(name).unwrap();
        }
        scene.listed = glyphs;
        scene.camera = Some(camera);
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        for method in ["analytic", "sdf", "splat", "poly200"] {
            let method: Method = method.parse().unwrap();
            r.set_effects(&scene, Effects::NONE).unwrap();
            let without = r.render(method, &camera).unwrap();
            r.set_effects(&scene, effects).unwrap();
            let with = r.render(method, &camera).unwrap();
            assert!(with.depth.iter().all(|d| d.is_finite()), "{name}: depth");
            let factors = factor_image(&scene, &camera, size, without.near(), effects);
            assert!(
                factors.iter().flatten().all(|f| (0.0..=1.0).contains(f)),
                "{name}: reference factors"
            );
            let (err, n) = effect_error(&with, &without, &factors, scene.background);
            let speckles = dark_speckles(&with, &without, scene.background);
            eprintln!(
                "{name} {method}: mean {:.2}/255, p99 {:.2}/255 over {n} px, {speckles} speckles",
                err.mean, err.p99
            );
            // From inside a glyph the polygons show other glyphs (the one around the eye is
            // culled as back faces) where the reference shows its inner side: their factors
            // are of other surfaces, so only finiteness and speckles are checked there.
            let inside_polygon = name == "eye inside a glyph" && matches!(method, Method::Poly(_));
            let bound = if inside_polygon { f64::INFINITY } else { bound };
            if n < 40 || err.mean > bound || speckles > 0 {
                failures.push(format!(
                    "{name} {method}: {n} px, mean {:.2} (bound {bound}), {speckles} speckles",
                    err.mean
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}

/// Pixels inside a glyph (all 8 neighbours covered) whose effect factor (colour with the
/// effects over colour without, where that is bright enough to measure) is more than 0.15 below
/// every neighbour's: isolated dark pixels, which smooth maps cannot make.
fn dark_speckles(with: &RenderedImage, without: &RenderedImage, background: [f32; 3]) -> usize {
    let (w, h) = (with.width as i64, with.height as i64);
    let covered = with.coverage(background);
    let sum = |img: &RenderedImage, k: usize| -> f64 {
        img.rgba[4 * k..4 * k + 3].iter().map(|&v| v as f64).sum()
    };
    let factor = |k: usize| {
        let base = sum(without, k);
        (base >= 30.0).then(|| sum(with, k) / base)
    };
    let mut count = 0;
    for j in 1..h - 1 {
        for i in 1..w - 1 {
            let k = (j * w + i) as usize;
            let Some(f) = factor(k).filter(|_| covered[k]) else {
                continue;
            };
            let mut lowest_neighbour = f64::INFINITY;
            let mut all = true;
            for (di, dj) in [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                let n = ((j + dj) * w + i + di) as usize;
                match factor(n).filter(|_| covered[n]) {
                    Some(g) => lowest_neighbour = lowest_neighbour.min(g),
                    None => all = false,
                }
            }
            if all && f < lowest_neighbour - 0.15 {
                count += 1;
            }
        }
    }
    count
}

/// Cones at the extremes with ambient occlusion and shadows (and antialiasing with both):
/// half-angles of 0.05° and 89.9° side by side, the same fan at 1e-6 and 1e6, seen along the
/// axis, the eye inside a wide cone (whose face cut by the near plane is drawn without
/// effects, in the reference too). Depth and the reference stay finite, no dark speckle, and
/// the mean error against the exact reference stays within 6/255 (measured with the default
/// maps: 4.73 for the fan, whose needles are a few pixels wide).
#[test]
fn extreme_cones_stay_free_of_nan_and_dark_speckles() {
    let ctx = context();
    let size = (64, 64);
    let cases = common::extreme_cone_cases(1.5, 5.5);
    let effects = Effects::parse("ao,shadows").unwrap();
    let mut failures = Vec::new();
    for (name, cones, camera) in cases {
        let mut scene = Scene::from_json(r#"{"glyphs": []}"#).unwrap();
        scene.cones = cones;
        scene.camera = Some(camera);
        scene.background = [0.1, 0.1, 0.12];
        let mut r = Renderer::new(&ctx, &scene, size).unwrap();
        let method: Method = "analytic".parse().unwrap();
        let without = r.render(method, &camera).unwrap();
        let factors = factor_image(&scene, &camera, size, without.near(), effects);
        assert!(
            factors.iter().flatten().all(|f| (0.0..=1.0).contains(f)),
            "{name}: reference factors"
        );
        for list in ["ao,shadows", "aa,ao,shadows"] {
            r.set_effects(&scene, Effects::parse(list).unwrap())
                .unwrap();
            let with = r.render(method, &camera).unwrap();
            r.set_effects(&scene, Effects::NONE).unwrap();
            assert!(with.depth.iter().all(|d| d.is_finite()), "{name}: depth");
            let (err, n) = effect_error(&with, &without, &factors, scene.background);
            let speckles = dark_speckles(&with, &without, scene.background);
            eprintln!(
                "cones {name} {list}: mean {:.2}/255, p99 {:.2}/255 over {n} px, {speckles} \
                 speckles",
                err.mean, err.p99
            );
            // Antialiased, thin cones are all silhouette, blended where the reference casts
            // one ray per pixel: only finiteness and speckles are checked there.
            let bound = if list.starts_with("aa") {
                f64::INFINITY
            } else {
                6.0
            };
            if n < 40 || err.mean > bound || speckles > 0 {
                failures.push(format!(
                    "cones {name} {list}: {n} px, mean {:.2}, {speckles} speckles",
                    err.mean
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_clean(&ctx);
}
