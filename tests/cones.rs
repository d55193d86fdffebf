//! Uncertainty cones on lavapipe against an independent CPU reference of the same solid
//! (exact ray ∩ double cone ∩ box in f64), validation on.

mod common;

use common::frame_along;

use common::*;
use glam::{DMat3, DVec3};
use glyphmarch::{Method, Renderer, Scene, SdfSettings};

const W: u32 = 200;
const H: u32 = 200;

/// Exact first entry t > t_min of the ray into {|(x,z)| cos θ ≤ |y| sin θ} ∩ [−s, s]³, in the
/// cone's frame (x = axes[1], y = axes[0], z = axes[2]).
fn cone_hit(
    center: DVec3,
    axes: [DVec3; 3],
    theta_deg: f64,
    s: f64,
    eye: DVec3,
    dir: DVec3,
    t_min: f64,
) -> Option<f64> {
    let frame = [axes[1], axes[0], axes[2]];
    let to = |v: DVec3| DVec3::new(v.dot(frame[0]), v.dot(frame[1]), v.dot(frame[2]));
    let o = to(eye - center);
    let d = to(dir);
    // Ray ∩ box.
    let (mut t0, mut t1) = (t_min, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if o[k].abs() > s {
                return None;
            }
            continue;
        }
        let (a, b) = ((-s - o[k]) / d[k], (s - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    if t0 > t1 {
        return None;
    }
    let (c2, s2) = (
        theta_deg.to_radians().cos().powi(2),
        theta_deg.to_radians().sin().powi(2),
    );
    let q = |t: f64| {
        let p = o + t * d;
        (p.x * p.x + p.z * p.z) * c2 - p.y * p.y * s2
    };
    let qa = (d.x * d.x + d.z * d.z) * c2 - d.y * d.y * s2;
    let qb = 2.0 * ((o.x * d.x + o.z * d.z) * c2 - o.y * d.y * s2);
    let qc = (o.x * o.x + o.z * o.z) * c2 - o.y * o.y * s2;
    let mut cands = vec![t0];
    let disc = qb * qb - 4.0 * qa * qc;
    if qa.abs() > 1e-300 && disc >= 0.0 {
        let sq = disc.sqrt();
        let r = -(qb + qb.signum() * sq) / 2.0;
        for root in [r / qa, if r != 0.0 { qc / r } else { f64::NAN }] {
            if root > t0 && root < t1 {
                cands.push(root);
            }
        }
    } else if qa.abs() <= 1e-300 && qb != 0.0 {
        let root = -qc / qb;
        if root > t0 && root < t1 {
            cands.push(root);
        }
    }
    cands.sort_by(f64::total_cmp);
    cands.push(t1);
    cands
        .windows(2)
        .find(|w| q(0.5 * (w[0] + w[1])) <= 0.0)
        .map(|w| w[0])
}

fn axes_json(a: [DVec3; 3]) -> String {
    let v = a.map(|v| format!("[{}, {}, {}]", v.x, v.y, v.z));
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}

struct ConeSpec {
    center: DVec3,
    axes: [DVec3; 3],
    theta: f64,
    s: f64,
}

/// Renders cones (and optional ellipsoids given as JSON) and compares with the reference.
fn check(
    name: &str,
    eye: DVec3,
    target: DVec3,
    cones: &[ConeSpec],
    ellipsoids_json: &[String],
) -> f64 {
    check_projected(name, eye, target, cones, ellipsoids_json, false)
}

/// `check`, with the orthographic camera when `orthographic` holds.
fn check_projected(
    name: &str,
    eye: DVec3,
    target: DVec3,
    cones: &[ConeSpec],
    ellipsoids_json: &[String],
    orthographic: bool,
) -> f64 {
    let mut glyphs: Vec<String> = cones
        .iter()
        .map(|c| {
            format!(
                r#"{{"type": "cone", "center": [{}, {}, {}], "axes": {}, "half_angle_deg": {}, "half_size": {}, "color": [0.9, 0.8, 0.2]}}"#,
                c.center.x,
                c.center.y,
                c.center.z,
                axes_json(c.axes),
                c.theta,
                c.s
            )
        })
        .collect();
    glyphs.extend(ellipsoids_json.iter().cloned());
    let json = format!(
        r#"{{"camera": {{"eye": [{}, {}, {}], "target": [{}, {}, {}], "projection": "{}"}}, "glyphs": [{}]}}"#,
        eye.x,
        eye.y,
        eye.z,
        target.x,
        target.y,
        target.z,
        if orthographic {
            "orthographic"
        } else {
            "perspective"
        },
        glyphs.join(", ")
    );
    let scene = Scene::from_json(&json).unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (W, H)).unwrap();
    let camera = scene.camera_or_default();
    let img = renderer
        .render(Method::Sdf(SdfSettings::default()), &camera)
        .unwrap();
    save_for_inspection(&img, &format!("cone_{name}"));
    assert!(renderer
        .built_pipelines()
        .iter()
        .any(|p| p.starts_with("cones")));
    let pin = PinholeCamera::of(&camera);
    let f = pin.forward();
    let mut want = Vec::new();
    let mut depth_wrong = 0;
    let mut checked = 0;
    for j in 0..H {
        for i in 0..W {
            let (o, d) = pin.ray_from(i, j, W, H);
            let t_min = img.near() / d.dot(f);
            let cone_t = cones
                .iter()
                .filter_map(|c| cone_hit(c.center, c.axes, c.theta, c.s, o, d, t_min))
                .fold(f64::INFINITY, f64::min);
            let ell_t = scene
                .ellipsoid_vec()
                .iter()
                .filter_map(|e| intersect(e, o, d, t_min))
                .fold(f64::INFINITY, f64::min);
            let t = cone_t.min(ell_t);
            want.push(t.is_finite());
            // Where cones and ellipsoids both lie on the ray, well apart, the nearer wins.
            if cone_t.is_finite() && ell_t.is_finite() && (cone_t - ell_t).abs() > 0.05 {
                if let Some(gpu) = img.view_depth(i, j) {
                    checked += 1;
                    if (gpu - t * d.dot(f)).abs() > 0.02 {
                        depth_wrong += 1;
                    }
                }
            }
        }
    }
    let got = coverage(&img, scene.background);
    let diff = compare_masks(&got, &want, W, H);
    let n = want.iter().filter(|&&c| c).count();
    eprintln!(
        "{name}: {n} exact px, IoU {:.4}, missing {}, extra {}, off-silhouette {}, depth wrong {depth_wrong}/{checked}",
        diff.iou, diff.missing, diff.extra, diff.interior_mismatches
    );
    assert!(diff.iou >= 0.98, "{name}: {diff:?}");
    assert_eq!(depth_wrong, 0, "{name}: nearer surface must win");
    drop(renderer);
    assert_clean(&ctx);
    diff.iou
}

#[test]
fn cones_from_narrow_to_wide() {
    let axes = frame_along(DVec3::new(0.3, 1.0, 0.2));
    for theta in [0.1, 1.0, 15.0, 45.0, 75.0, 89.9] {
        let name = format!("theta_{theta}");
        let spec = ConeSpec {
            center: DVec3::ZERO,
            axes,
            theta,
            s: 2.0,
        };
        // Narrow cones are thinner than a pixel from afar: look at their wide end up close,
        // so that the cone is many pixels across and IoU means something.
        let (eye, target) = if theta < 5.0 {
            let target = axes[0] * 1.6;
            let dist = 1.6 * theta.to_radians().tan() * 40.0;
            (target + axes[1] * dist, target)
        } else {
            (DVec3::new(1.0, 1.5, 9.0), DVec3::ZERO)
        };
        check(&name, eye, target, &[spec], &[]);
    }
}

#[test]
fn cone_seen_along_its_axis() {
    for theta in [0.1, 10.0, 60.0, 89.9] {
        let spec = ConeSpec {
            center: DVec3::ZERO,
            axes: frame_along(DVec3::new(0.0, 0.0, 1.0)),
            theta,
            s: 1.5,
        };
        check(
            &format!("along_axis_{theta}"),
            DVec3::new(0.0, 0.0, 8.0),
            DVec3::ZERO,
            &[spec],
            &[],
        );
    }
}

/// The orthographic camera: cones from narrow to wide, seen along their axis and cutting an
/// ellipsoid, against the exact ray caster's parallel rays.
#[test]
fn orthographic_cones() {
    let axes = frame_along(DVec3::new(0.3, 1.0, 0.2));
    for theta in [15.0, 45.0, 89.9] {
        let spec = ConeSpec {
            center: DVec3::ZERO,
            axes,
            theta,
            s: 2.0,
        };
        let eye = DVec3::new(1.0, 1.5, 9.0);
        check_projected(
            &format!("ortho_theta_{theta}"),
            eye,
            DVec3::ZERO,
            &[spec],
            &[],
            true,
        );
    }
    let along = ConeSpec {
        center: DVec3::ZERO,
        axes: frame_along(DVec3::Z),
        theta: 30.0,
        s: 1.5,
    };
    let eye = DVec3::new(0.0, 0.0, 8.0);
    check_projected("ortho_along_axis", eye, DVec3::ZERO, &[along], &[], true);
    let ellipsoid = r#"{"type": "ellipsoid", "center": [0.3, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "radii": [1.8, 0.6, 0.4], "color": [0.2, 0.4, 1.0]}"#;
    let spec = ConeSpec {
        center: DVec3::ZERO,
        axes,
        theta: 20.0,
        s: 2.0,
    };
    check_projected(
        "ortho_with_ellipsoid",
        DVec3::new(2.0, 3.0, 8.0),
        DVec3::ZERO,
        &[spec],
        &[ellipsoid.to_string()],
        true,
    );
}

#[test]
fn cones_and_ellipsoids_cut_each_other() {
    let axes = frame_along(DVec3::new(1.0, 0.3, 0.1));
    let m = DMat3::from_cols(axes[0], axes[1], axes[2]);
    let a = [m.x_axis, m.y_axis, m.z_axis];
    let ellipsoid = format!(
        r#"{{"type": "ellipsoid", "center": [0, 0, 0], "axes": {}, "radii": [1.8, 0.6, 0.4], "color": [0.2, 0.4, 1.0]}}"#,
        axes_json(a)
    );
    let spec = ConeSpec {
        center: DVec3::ZERO,
        axes,
        theta: 20.0,
        s: 2.0,
    };
    check(
        "with_ellipsoid",
        DVec3::new(2.0, 3.0, 8.0),
        DVec3::ZERO,
        &[spec],
        &[ellipsoid],
    );
}

#[test]
fn scene_without_cones_builds_no_cone_pipeline() {
    let scene = Scene::from_json(
        r#"{"glyphs": [{"type": "ellipsoid", "center": [0,0,0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": [1,1,1]}]}"#,
    )
    .unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (32, 32)).unwrap();
    renderer
        .render(
            Method::Sdf(SdfSettings::default()),
            &scene.camera_or_default(),
        )
        .unwrap();
    assert!(renderer
        .built_pipelines()
        .iter()
        .all(|p| !p.starts_with("cones")));
    assert_eq!(renderer.cone_count(), 0);
    drop(renderer);
    assert_clean(&ctx);
}
