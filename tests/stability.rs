//! Numerical stability at the extremes (issue: speed against accuracy). Every case renders
//! with every glyph method (the compute `splat` paths included) on lavapipe, validation on, and asserts: no NaN/Inf in colour, depth
//! or normals; coverage within tolerance of the exact image with every mismatch on the exact
//! silhouette (no holes, no speckles); a bounded number of marching steps.
//!
//! Where a method cannot meet the common tolerance at an extreme, the case states the bound it
//! does meet, so a regression still fails (see README, "Accuracy").

mod common;

use common::{assert_clean, context};
use glam::{DMat3, DQuat, DVec3, Vec3};
use glyphmarch::accuracy::exact::ExactHit;
use glyphmarch::accuracy::{compare, Reference, Truth};
use glyphmarch::render::Attachments;
use glyphmarch::render::SplatMarch;
use glyphmarch::scene::{Cone, Projection};
use glyphmarch::{Camera, Ellipsoid, Method, Renderer, Scene, SdfSettings};

const SIZE: (u32, u32) = (128, 128);

fn glyph(center: DVec3, rotation: DQuat, radii: DVec3) -> Ellipsoid {
    common::rotated_ellipsoid(center, rotation, radii, Vec3::new(0.9, 0.6, 0.3))
}

fn oblique() -> DQuat {
    DQuat::from_euler(glam::EulerRot::XYZ, 0.4, 0.7, 0.2)
}

fn cam(eye: DVec3, target: DVec3, fov: f64) -> Camera {
    Camera::new(eye, target, DVec3::Y, fov).unwrap()
}

/// Tolerances of one case: minimum IoU per method, and the most marching steps on average.
#[derive(Clone, Copy)]
struct Tol {
    sdf_iou: f64,
    analytic_iou: f64,
    poly_iou: f64,
    sdf_mean_steps: f64,
}

const STRICT: Tol = Tol {
    sdf_iou: 0.98,
    analytic_iou: 0.995,
    poly_iou: 0.95,
    sdf_mean_steps: 24.0,
};

struct Case {
    name: &'static str,
    glyphs: Vec<Ellipsoid>,
    cones: Vec<Cone>,
    camera: Camera,
    tol: Tol,
}

fn cases() -> Vec<Case> {
    let mut v = Vec::new();
    let front = |d: f64| cam(DVec3::new(0.0, 0.0, d), DVec3::ZERO, 40.0);
    // Radii ratios 1 … 1e-6: needles and disks, oblique.
    for (i, ratio) in [1.0, 1e-2, 1e-4, 1e-6].into_iter().enumerate() {
        let names = ["needle_1", "needle_1e-2", "needle_1e-4", "needle_1e-6"];
        v.push(Case {
            name: names[i],
            cones: Vec::new(),
            glyphs: vec![glyph(
                DVec3::ZERO,
                oblique(),
                DVec3::new(3.0, 3.0 * ratio, 3.0 * ratio),
            )],
            camera: front(12.0),
            tol: STRICT,
        });
        let names = ["disk_1", "disk_1e-2", "disk_1e-4", "disk_1e-6"];
        v.push(Case {
            name: names[i],
            cones: Vec::new(),
            glyphs: vec![glyph(
                DVec3::ZERO,
                oblique(),
                DVec3::new(3.0 * ratio, 3.0, 3.0),
            )],
            camera: front(12.0),
            tol: STRICT,
        });
    }
    // Absolute scales 1e-4 … 1e4, camera scaled with them.
    for (i, s) in [1e-4, 1e-2, 1e2, 1e4].into_iter().enumerate() {
        let names = ["scale_1e-4", "scale_1e-2", "scale_1e2", "scale_1e4"];
        v.push(Case {
            name: names[i],
            cones: Vec::new(),
            glyphs: vec![
                glyph(DVec3::ZERO, oblique(), DVec3::new(1.0, 0.5, 0.2) * s),
                glyph(
                    DVec3::new(1.5, 0.5, -1.0) * s,
                    DQuat::IDENTITY,
                    DVec3::splat(0.6 * s),
                ),
            ],
            camera: front(10.0 * s),
            tol: STRICT,
        });
    }
    // Mixed scales in one scene: a huge glyph and tiny ones in front of it.
    v.push(Case {
        name: "mixed_scales",
        cones: Vec::new(),
        glyphs: vec![
            glyph(
                DVec3::new(0.0, 0.0, -50.0),
                oblique(),
                DVec3::new(40.0, 30.0, 20.0),
            ),
            glyph(
                DVec3::new(0.5, 0.2, 0.0),
                oblique(),
                DVec3::new(0.8, 0.3, 0.1),
            ),
            glyph(
                DVec3::new(-1.0, -0.5, 2.0),
                DQuat::IDENTITY,
                DVec3::splat(0.05),
            ),
        ],
        camera: front(8.0),
        tol: STRICT,
    });
    // Far from the origin (1e5) with the camera near the glyphs.
    for (name, far) in [
        ("far_1e5", DVec3::new(1e5, -1e5, 1e5)),
        ("far_1e5_x", DVec3::new(1e5, 0.0, 0.0)),
    ] {
        v.push(Case {
            name,
            cones: Vec::new(),
            glyphs: vec![
                glyph(far, oblique(), DVec3::new(1.0, 0.4, 0.2)),
                glyph(
                    far + DVec3::new(1.2, 0.8, -0.5),
                    DQuat::IDENTITY,
                    DVec3::splat(0.4),
                ),
            ],
            camera: cam(far + DVec3::new(1.0, 2.0, 6.0), far, 40.0),
            tol: STRICT,
        });
    }
    // Grazing rays: a thin disk seen almost exactly edge-on, and a needle along the view axis.
    v.push(Case {
        name: "disk_edge_on",
        cones: Vec::new(),
        glyphs: vec![glyph(
            DVec3::ZERO,
            DQuat::from_rotation_x(0.02),
            DVec3::new(3.0, 0.05, 3.0),
        )],
        camera: front(12.0),
        tol: STRICT,
    });
    v.push(Case {
        name: "needle_end_on",
        cones: Vec::new(),
        glyphs: vec![glyph(
            DVec3::ZERO,
            DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2 + 0.01),
            DVec3::new(3.0, 0.2, 0.2),
        )],
        camera: front(12.0),
        tol: STRICT,
    });
    v.push(Case {
        name: "tangent_pair",
        cones: Vec::new(),
        glyphs: vec![
            glyph(
                DVec3::new(-1.0, 0.0, 0.0),
                DQuat::IDENTITY,
                DVec3::splat(1.0),
            ),
            glyph(
                DVec3::new(1.0, 0.0, 0.0),
                DQuat::IDENTITY,
                DVec3::splat(1.0),
            ),
        ],
        camera: front(8.0),
        tol: STRICT,
    });
    // The camera inside a glyph's box, and inside the glyph itself.
    v.push(Case {
        name: "eye_in_box",
        cones: Vec::new(),
        glyphs: vec![
            glyph(DVec3::ZERO, DQuat::IDENTITY, DVec3::splat(1.0)),
            glyph(
                DVec3::new(0.0, 0.0, -4.0),
                oblique(),
                DVec3::new(2.0, 1.0, 0.5),
            ),
        ],
        camera: cam(DVec3::new(0.8, 0.8, 0.1), DVec3::new(0.0, 0.0, -4.0), 60.0),
        tol: STRICT,
    });
    // Polygon glyphs cull back faces, so from inside one they show nothing: the bound they
    // meet there is an empty image, asserted so that it stays at least not wrong.
    let inside = Tol {
        poly_iou: 0.0,
        ..STRICT
    };
    v.push(Case {
        name: "eye_in_glyph",
        cones: Vec::new(),
        glyphs: vec![glyph(DVec3::ZERO, oblique(), DVec3::new(3.0, 2.0, 1.5))],
        camera: cam(DVec3::new(0.2, 0.1, 0.3), DVec3::new(0.0, 0.0, -4.0), 60.0),
        tol: inside,
    });
    v.push(Case {
        name: "eye_in_needle",
        cones: Vec::new(),
        glyphs: vec![glyph(
            DVec3::ZERO,
            DQuat::IDENTITY,
            DVec3::new(0.05, 0.05, 5.0),
        )],
        camera: cam(DVec3::ZERO, DVec3::new(0.0, 0.0, -4.0), 40.0),
        tol: inside,
    });
    // A glyph straddling the near plane: the eye just outside its surface.
    v.push(Case {
        name: "straddles_near_plane",
        cones: Vec::new(),
        glyphs: vec![
            glyph(
                DVec3::new(0.0, 0.0, -1.0),
                DQuat::IDENTITY,
                DVec3::splat(1.0 - 1e-7),
            ),
            glyph(DVec3::new(0.5, 0.0, -6.0), oblique(), DVec3::splat(1.0)),
        ],
        camera: cam(DVec3::ZERO, DVec3::new(0.0, 0.0, -6.0), 60.0),
        tol: STRICT,
    });
    v.push(Case {
        name: "partly_behind_eye",
        cones: Vec::new(),
        glyphs: vec![glyph(
            DVec3::new(0.0, -1.2, 0.0),
            DQuat::IDENTITY,
            DVec3::new(1.0, 1.0, 6.0),
        )],
        camera: cam(DVec3::ZERO, DVec3::new(0.0, 0.0, -10.0), 60.0),
        tol: STRICT,
    });
    // Orthographic-like and very wide fields of view.
    v.push(Case {
        name: "fov_0.01deg",
        cones: Vec::new(),
        glyphs: vec![glyph(DVec3::ZERO, oblique(), DVec3::new(1.0, 0.5, 0.2))],
        camera: cam(DVec3::new(0.0, 0.0, 1.2e4), DVec3::ZERO, 0.01),
        tol: STRICT,
    });
    v.push(Case {
        name: "fov_1deg",
        cones: Vec::new(),
        glyphs: vec![glyph(DVec3::ZERO, oblique(), DVec3::new(1.0, 0.5, 0.2))],
        camera: cam(DVec3::new(0.0, 0.0, 120.0), DVec3::ZERO, 1.0),
        tol: STRICT,
    });
    v.push(Case {
        name: "fov_150deg",
        cones: Vec::new(),
        glyphs: (0..9)
            .map(|k| {
                let a = k as f64 * 0.7;
                glyph(
                    DVec3::new(3.0 * a.cos(), 3.0 * a.sin(), -1.0 - k as f64 * 0.3),
                    oblique(),
                    DVec3::new(0.8, 0.4, 0.3),
                )
            })
            .collect(),
        camera: cam(DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, 0.0, -5.0), 150.0),
        tol: STRICT,
    });
    v.push(Case {
        name: "fov_179deg",
        cones: Vec::new(),
        glyphs: vec![glyph(
            DVec3::new(0.0, 0.0, -1.0),
            oblique(),
            DVec3::new(0.5, 0.3, 0.2),
        )],
        camera: cam(DVec3::ZERO, DVec3::new(0.0, 0.0, -1.0), 179.0),
        tol: STRICT,
    });
    // Real-data-like extremes: λ ratios of 1e7 (DIPY's fit floor 5e-10 next to 5e-3).
    v.push(Case {
        name: "lambda_ratio_1e7",
        cones: Vec::new(),
        glyphs: vec![
            glyph(
                DVec3::ZERO,
                oblique(),
                DVec3::new(0.45, 0.45 * 1e-7, 0.45 * 1e-7),
            ),
            glyph(
                DVec3::new(1.0, 0.0, 0.0),
                oblique(),
                DVec3::new(0.45, 0.45, 0.45 * 1e-7),
            ),
            glyph(
                DVec3::new(0.0, 1.0, 0.0),
                oblique(),
                DVec3::new(0.45, 0.2, 0.45 * 1e-7),
            ),
        ],
        camera: cam(DVec3::new(0.5, 0.5, 4.0), DVec3::new(0.5, 0.5, 0.0), 40.0),
        tol: STRICT,
    });
    // Coincident glyphs (same centre, different shapes) and a dense overlapping cluster.
    v.push(Case {
        name: "coincident",
        cones: Vec::new(),
        glyphs: vec![
            glyph(DVec3::ZERO, DQuat::IDENTITY, DVec3::new(2.0, 0.5, 0.5)),
            glyph(DVec3::ZERO, DQuat::IDENTITY, DVec3::new(0.5, 2.0, 0.5)),
            glyph(DVec3::ZERO, DQuat::IDENTITY, DVec3::new(0.5, 0.5, 2.0)),
        ],
        camera: cam(DVec3::new(3.0, 4.0, 8.0), DVec3::ZERO, 40.0),
        tol: STRICT,
    });
    v.push(Case {
        name: "dense_cluster",
        cones: Vec::new(),
        glyphs: glyphmarch::scene::TensorGrid {
            count: 64,
            seed: 3,
            spacing: 0.5,
            scale: 1.6,
            center: DVec3::ZERO,
        }
        .generate(),
        camera: cam(DVec3::new(2.0, 3.0, 6.0), DVec3::ZERO, 40.0),
        tol: STRICT,
    });
    v.push(Case {
        name: "sub_pixel_glyphs",
        cones: Vec::new(),
        glyphs: glyphmarch::scene::TensorGrid {
            count: 125,
            seed: 5,
            spacing: 0.02,
            scale: 0.9,
            center: DVec3::ZERO,
        }
        .generate(),
        camera: cam(DVec3::new(0.0, 0.0, 10.0), DVec3::ZERO, 40.0),
        tol: STRICT,
    });
    // Cones from 0.01° to 89.99°, oblique; narrow ones seen up close at their wide end, where
    // they are many pixels across.
    for (name, theta) in [
        ("cone_0.01deg", 0.01),
        ("cone_0.1deg", 0.1),
        ("cone_1deg", 1.0),
        ("cone_45deg", 45.0),
        ("cone_89.9deg", 89.9),
        ("cone_89.99deg", 89.99),
    ] {
        let m = DMat3::from_quat(oblique());
        let cone = Cone {
            center: DVec3::ZERO,
            axes: [m.y_axis, m.x_axis, m.z_axis],
            half_angle_deg: theta,
            half_size: 2.0,
            color: Vec3::new(0.9, 0.8, 0.2),
        };
        let camera = if theta < 5.0 {
            let target = m.y_axis * 1.6;
            let dist = 1.6 * f64::to_radians(theta).tan() * 40.0;
            cam(target + m.z_axis * dist, target, 40.0)
        } else {
            front(10.0)
        };
        v.push(Case {
            name,
            glyphs: Vec::new(),
            cones: vec![cone],
            camera,
            tol: STRICT,
        });
    }
    v
}

/// Real-data extremes from the FURY ROI (DIPY fit of a real brain): with `background_floor` 0
/// the fit-floor voxels (all λ ≈ 5e-10) are drawn next to tissue (λ up to 3e-3), and with an
/// absolute scale glyph sizes span 1e7 in one image; voxels with λ3 at the floor are 1e6:1
/// disks. Empty when the data is missing outside CI (common::data_dir says so).
fn roi_cases() -> Vec<Case> {
    let Some(dir) = common::data_dir() else {
        return Vec::new();
    };
    let roi = dir.join("fury-dmri");
    let field = |extra: &str| {
        format!(
            r#"{{"glyphs": [{{"type": "tensor_field", "evals": "{}", "evecs": "{}",
                "background_floor": 0, {extra}}}]}}"#,
            roi.join("roi_evals.nii.gz").display(),
            roi.join("roi_evecs.nii.gz").display()
        )
    };
    let mut v = Vec::new();
    for (name, extra) in [
        (
            "roi_absolute_slice",
            r#""slice": {"axis": "z", "index": 15}, "scale": {"normalize": "absolute", "factor": 300}"#,
        ),
        (
            "roi_absolute_zoom",
            r#""extent": [[0, 5], [0, 5], [14, 16]], "scale": {"normalize": "absolute", "factor": 300}"#,
        ),
        (
            "roi_max_zoom_background",
            r#""extent": [[0, 4], [0, 4], [0, 2]], "scale": {"normalize": "max"}"#,
        ),
    ] {
        let scene = Scene::from_json(&field(extra)).unwrap_or_else(|e| panic!("{name}: {e}"));
        v.push(Case {
            name,
            cones: Vec::new(),
            camera: scene.camera_or_default(),
            glyphs: scene.ellipsoid_vec().into_owned(),
            tol: STRICT,
        });
    }
    v
}

/// Mismatched pixels that are not on a silhouette of the exact image: neither next to a pixel
/// whose centre the exact image sees differently, nor a pixel that the silhouette crosses
/// between sample points (`straddles`: a glyph smaller than a pixel can touch a pixel's square
/// without covering its centre or any neighbour's, and a ray within the SDF's hit tolerance of
/// it is drawn).
fn off_silhouette(
    got: &[bool],
    exact: &[Option<ExactHit>],
    w: u32,
    h: u32,
    straddles: impl Fn(u32, u32) -> bool,
) -> usize {
    let want = |i: i64, j: i64| -> Option<bool> {
        (i >= 0 && j >= 0 && i < w as i64 && j < h as i64)
            .then(|| exact[(j * w as i64 + i) as usize].is_some())
    };
    let mut n = 0;
    for j in 0..h as i64 {
        for i in 0..w as i64 {
            let k = (j * w as i64 + i) as usize;
            let t = exact[k].is_some();
            if got[k] != t {
                let boundary = (-1..=1)
                    .any(|dj| (-1..=1).any(|di| want(i + di, j + dj).is_some_and(|n| n != t)));
                if !boundary && !straddles(i as u32, j as u32) {
                    n += 1;
                }
            }
        }
    }
    n
}

/// Whether the exact coverage changes inside pixel (i, j): 4×4 rays across its square, cast
/// against the ellipsoids with the tests' own f64 caster (`common::intersect`).
fn pixel_straddles(camera: &Camera, glyphs: &[Ellipsoid], i: u32, j: u32) -> bool {
    let mut seen = [false; 2];
    for sj in 0..4 {
        for si in 0..4 {
            let (di, dj) = ((si as f64 - 1.5) / 4.0, (sj as f64 - 1.5) / 4.0);
            let (o, d) = camera.pixel_ray(i as f64 + di, j as f64 + dj, SIZE.0, SIZE.1);
            let hit = glyphs
                .iter()
                .any(|e| common::intersect(e, o, d, 0.0).is_some());
            seen[hit as usize] = true;
        }
    }
    seen[0] && seen[1]
}

#[test]
fn stability_at_the_extremes() {
    let mut cases = cases();
    cases.extend(roi_cases());
    assert!(cases.len() >= 30, "{} cases", cases.len());
    check_cases(&cases);
}

/// The extremes again with the orthographic camera (every case but the field-of-view ones,
/// which mean nothing there): needles and disks edge- and end-on, tiny and huge glyphs, the
/// eye's plane through a glyph, a λ ratio of 1e7, sub-pixel and coincident glyphs.
#[test]
fn orthographic_stability_at_the_extremes() {
    let cases: Vec<Case> = cases()
        .into_iter()
        .filter(|c| !c.name.starts_with("fov_"))
        .map(|c| {
            let camera = c.camera.with_projection(Projection::Orthographic);
            // Where the eye's plane cuts a glyph its inside shows, which polygon glyphs (back
            // faces culled) cannot draw: the bound of the eye-inside cases, as in perspective.
            let (f, _, _) = camera.basis();
            let cut = c.glyphs.iter().any(|e| {
                let z = (e.center - camera.eye).dot(f);
                let reach = (0..3)
                    .map(|k| e.radii[k] * e.axes[k].dot(f).abs())
                    .sum::<f64>();
                z - reach < 0.0
            });
            let tol = if cut {
                Tol {
                    poly_iou: 0.0,
                    ..c.tol
                }
            } else {
                c.tol
            };
            Case { camera, tol, ..c }
        })
        .collect();
    assert!(cases.len() >= 15, "{} cases", cases.len());
    check_cases(&cases);
}

/// Renders every case with every method against the exact CPU reference and fails listing
/// each case and method whose image is off.
fn check_cases(cases: &[Case]) {
    let ctx = context();
    let methods = [
        ("sdf", Method::Sdf(SdfSettings::default())),
        ("sdf:box", "sdf:proxy=box".parse().unwrap()),
        ("analytic", "analytic".parse().unwrap()),
        ("analytic:box", Method::EXACT),
        ("poly200", Method::Poly(200)),
        ("splat", "splat".parse().unwrap()),
        ("splat:sdf", "splat:march=sdf".parse().unwrap()),
    ];
    let mut failures = Vec::new();
    for case in cases {
        let mut scene = Scene::from_json(r#"{"glyphs": []}"#).unwrap();
        scene.camera = Some(case.camera);
        scene.listed = case.glyphs.clone();
        scene.cones = case.cones.clone();
        for e in &scene.listed {
            e.validate(case.name).unwrap();
        }
        let mut renderer =
            Renderer::with_attachments(&ctx, &scene, SIZE, Attachments::ColorAndDebug).unwrap();
        let reference = Reference::new(&mut renderer, &scene, &case.camera, Truth::Cpu).unwrap();
        let eye_dirs: Vec<DVec3> = (0..SIZE.1)
            .flat_map(|j| (0..SIZE.0).map(move |i| (i, j)))
            .map(|(i, j)| case.camera.ray(i as f64, j as f64, SIZE.0, SIZE.1))
            .collect();
        let exact_px = reference.hits.iter().filter(|h| h.is_some()).count();
        for (name, method) in methods {
            let img = renderer.render(method, &case.camera).unwrap();
            let row = compare(method, &img, &reference, scene.background, &eye_dirs);
            let got = img.coverage(scene.background);
            // Cones have no f64 caster here: their mismatches are judged at pixel centres.
            let stray = off_silhouette(&got, &reference.hits, SIZE.0, SIZE.1, |i, j| {
                case.cones.is_empty() && pixel_straddles(&case.camera, &scene.listed, i, j)
            });
            let min_iou = match method {
                Method::Sdf(_) => case.tol.sdf_iou,
                Method::Analytic(_) => case.tol.analytic_iou,
                Method::Splat(s) if s.march == SplatMarch::Sdf => case.tol.sdf_iou,
                Method::Splat(_) => case.tol.analytic_iou,
                _ => case.tol.poly_iou,
            };
            let line = format!(
                "{:22} {:9} exact {:6} px  IoU {:.4}  missing {:4} extra {:4}  off-silhouette {:3}  steps {:.1}/{}  nonfinite {}",
                case.name, name, exact_px, row.iou, row.missing_px, row.extra_px, stray, row.steps.mean, row.steps.max, row.nonfinite_px
            );
            eprintln!("{line}");
            let mut bad = Vec::new();
            if row.nonfinite_px > 0 {
                bad.push("non-finite pixels");
            }
            // Small exact areas make IoU jumpy; there the mismatch count is what matters.
            if exact_px >= 200 && row.iou < min_iou && min_iou > 0.0 {
                bad.push("IoU below tolerance");
            }
            if exact_px < 200 && min_iou > 0.0 && row.missing_px + row.extra_px > 2 + exact_px / 10
            {
                bad.push("too many mismatched pixels for a small glyph");
            }
            // Polygons legitimately miss pixels inside the true silhouette (facets cut the
            // curve); only ray-based methods must keep every mismatch on it.
            if !matches!(method, Method::Poly(_)) && stray > 0 {
                bad.push("holes or speckles off the silhouette");
            }
            if min_iou == 0.0 && row.extra_px > 0 {
                bad.push("draws pixels where it should draw none");
            }
            let marches = matches!(method, Method::Sdf(_))
                || matches!(method, Method::Splat(s) if s.march == SplatMarch::Sdf)
                || !case.cones.is_empty();
            if marches && row.steps.mean > case.tol.sdf_mean_steps {
                bad.push("too many marching steps");
            }
            if !bad.is_empty() {
                failures.push(format!("{line}: {}", bad.join(", ")));
            }
        }
        drop(renderer);
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert_clean(&ctx);
}
