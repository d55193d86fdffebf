//! Real tensor data (issue 5): DIPY's fits of a real brain (../shared/data/fury-dmri), the
//! six-component layouts of DIPY, FSL and MRtrix, affines that rotate and flip, the policies for
//! hard voxels, and bad files.
//!
//! The reference numbers here are computed independently of the engine's loader: arrays are
//! read through the nifti crate's ndarray path (not the raw decoding `scene::field` uses) and
//! FA, counts, centres and colours are recomputed from them with the formulas written out.

#[path = "common/binary.rs"]
mod binary;
mod common;

use std::path::{Path, PathBuf};

use common::{assert_clean, context, data_dir, output_dir, save_for_inspection, PinholeCamera};
use glam::{DMat3, DVec3};
use glyphmarch::scene::field::TensorOrder;
use glyphmarch::scene::info::SceneInfo;
use glyphmarch::{Ellipsoid, Method, Renderer, Scene, SdfSettings};
use ndarray::{ArrayD, IxDyn};
use nifti::writer::WriterOptions;
use nifti::{IntoNdArray, NiftiHeader, NiftiObject, ReaderOptions};

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn fury(name: &str) -> Option<PathBuf> {
    data_dir().map(|d| d.join("fury-dmri").join(name))
}

/// An image through the nifti crate's own ndarray conversion (scaling included).
fn read_nd(path: &Path) -> (ArrayD<f64>, NiftiHeader) {
    let obj = ReaderOptions::new()
        .read_file(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = obj.header().clone();
    let data = obj.into_volume().into_ndarray::<f64>().unwrap();
    (data, header)
}

/// world = srow · [i, j, k, 1], straight from the header fields.
fn srow_apply(h: &NiftiHeader, ijk: [usize; 3]) -> DVec3 {
    let p = [ijk[0] as f64, ijk[1] as f64, ijk[2] as f64, 1.0];
    let row = |r: [f32; 4]| (0..4).map(|c| r[c] as f64 * p[c]).sum::<f64>();
    DVec3::new(row(h.srow_x), row(h.srow_y), row(h.srow_z))
}

fn fa(l: [f64; 3]) -> f64 {
    let den = l[0] * l[0] + l[1] * l[1] + l[2] * l[2];
    if den == 0.0 {
        return 0.0;
    }
    (0.5 * ((l[0] - l[1]).powi(2) + (l[1] - l[2]).powi(2) + (l[2] - l[0]).powi(2)) / den).sqrt()
}

/// A header with `affine` (3 rows of 4) as sform (code 2), qform unset.
fn sform_header(affine: [[f64; 4]; 3]) -> NiftiHeader {
    let mut h = NiftiHeader {
        sform_code: 2,
        qform_code: 0,
        ..Default::default()
    };
    h.srow_x = affine[0].map(|x| x as f32);
    h.srow_y = affine[1].map(|x| x as f32);
    h.srow_z = affine[2].map(|x| x as f32);
    let col = |c: usize| (0..3).map(|r| affine[r][c].powi(2)).sum::<f64>().sqrt() as f32;
    h.pixdim = [1.0, col(0), col(1), col(2), 1.0, 1.0, 1.0, 1.0];
    h
}

const IDENTITY: [[f64; 4]; 3] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
];

/// Writes with the nifti crate's writer (gzip when the name ends in .gz); `f32` stores single
/// precision. Names must have no other dots (the writer rewrites extensions).
fn write_nii(path: &Path, data: &ArrayD<f64>, header: &NiftiHeader, f32: bool) {
    let w = WriterOptions::new(path).reference_header(header);
    let r = if f32 {
        w.write_nifti(&data.mapv(|x| x as f32))
    } else {
        w.write_nifti(data)
    };
    r.unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
}

fn patch(path: &Path, offset: usize, bytes: &[u8]) {
    let mut b = std::fs::read(path).unwrap();
    b[offset..offset + bytes.len()].copy_from_slice(bytes);
    std::fs::write(path, b).unwrap();
}

fn scene_of(entry: serde_json::Value) -> glyphmarch::Result<Scene> {
    Scene::from_json(&serde_json::json!({ "glyphs": [entry] }).to_string())
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// The quadratic form Σ r_k² a_k a_kᵀ of a glyph: its shape, free of the eigenvector signs and
/// of the arbitrary basis of repeated eigenvalues.
fn shape_matrix(e: &Ellipsoid) -> DMat3 {
    (0..3).fold(DMat3::ZERO, |m, k| {
        let a = e.axes[k] * e.radii[k];
        m + DMat3::from_cols(a * a.x, a * a.y, a * a.z)
    })
}

fn max_abs(m: DMat3) -> f64 {
    m.to_cols_array().iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

// ---------------------------------------------------------------------------------------------
// The real data
// ---------------------------------------------------------------------------------------------

/// What an independent pass over the arrays finds (policies at their defaults).
#[derive(Debug, Default)]
struct Expected {
    drawn: usize,
    background: usize,
    nonfinite: usize,
    negative: usize,
    isotropic: usize,
    fa_sum: f64,
    fa_min: f64,
    fa_max: f64,
    md_sum: f64,
    /// FA < 0.2 among the drawable voxels, and voxels a checkerboard mask removes.
    below_02: usize,
    masked_out: usize,
    masked_drawn: usize,
    lo: DVec3,
    hi: DVec3,
    /// (i, j, k), centre, e1, radii, FA of every drawn voxel, x fastest.
    glyphs: Vec<([usize; 3], DVec3, DVec3, DVec3, f64)>,
}

fn independent(evals: &ArrayD<f64>, evecs: &ArrayD<f64>, h: &NiftiHeader) -> Expected {
    let s = evals.shape();
    let (nx, ny, nz) = (s[0], s[1], s[2]);
    let mut x = Expected {
        fa_min: f64::INFINITY,
        fa_max: f64::NEG_INFINITY,
        lo: DVec3::splat(f64::INFINITY),
        hi: DVec3::splat(f64::NEG_INFINITY),
        ..Default::default()
    };
    // Half the voxel's shortest side (2 mm in the FURY data): the largest semi-axis.
    let half = 0.5
        * [h.srow_x[0], h.srow_y[1], h.srow_z[2]]
            .iter()
            .map(|v| v.abs() as f64)
            .fold(f64::INFINITY, f64::min);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let l = [0, 1, 2].map(|c| evals[[i, j, k, c].as_slice()]);
                let e = [0, 1, 2].map(|n| {
                    DVec3::new(
                        evecs[[i, j, k, 0, n].as_slice()],
                        evecs[[i, j, k, 1, n].as_slice()],
                        evecs[[i, j, k, 2, n].as_slice()],
                    )
                });
                let masked = (i + j + k) % 2 == 1;
                if masked {
                    x.masked_out += 1;
                }
                if !l.iter().all(|v| v.is_finite()) || !e.iter().all(|v| v.is_finite()) {
                    x.nonfinite += 1;
                    continue;
                }
                if l.iter().all(|v| v.abs() <= 1e-8) {
                    x.background += 1;
                    continue;
                }
                if l.iter().any(|&v| v < 0.0) {
                    x.negative += 1;
                    continue;
                }
                let f = fa(l);
                if !masked {
                    x.masked_drawn += 1;
                }
                if f < 0.2 {
                    x.below_02 += 1;
                }
                x.drawn += 1;
                x.fa_sum += f;
                x.fa_min = x.fa_min.min(f);
                x.fa_max = x.fa_max.max(f);
                x.md_sum += (l[0] + l[1] + l[2]) / 3.0;
                let c = srow_apply(h, [i, j, k]);
                let iso = f < 0.01;
                if iso {
                    x.isotropic += 1;
                }
                // DIPY sorts descending: column 0 is e1.
                let radii = if iso {
                    DVec3::splat(half)
                } else {
                    DVec3::new(half, half * l[1] / l[0], half * l[2] / l[0])
                };
                let axes = if iso {
                    [DVec3::X, DVec3::Y, DVec3::Z]
                } else {
                    e
                };
                let halfext = DVec3::new(
                    (0..3)
                        .map(|n| (radii[n] * axes[n].x).powi(2))
                        .sum::<f64>()
                        .sqrt(),
                    (0..3)
                        .map(|n| (radii[n] * axes[n].y).powi(2))
                        .sum::<f64>()
                        .sqrt(),
                    (0..3)
                        .map(|n| (radii[n] * axes[n].z).powi(2))
                        .sum::<f64>()
                        .sqrt(),
                );
                x.lo = x.lo.min(c - halfext);
                x.hi = x.hi.max(c + halfext);
                x.glyphs.push(([i, j, k], c, e[0], radii, f));
            }
        }
    }
    x
}

/// Writes the checkerboard mask ((i + j + k) odd → 0) beside the test output.
fn checkerboard_mask(dims: [usize; 3], h: &NiftiHeader, path: &Path) {
    let m = ArrayD::from_shape_fn(IxDyn(&dims), |ix| ((ix[0] + ix[1] + ix[2] + 1) % 2) as f64);
    let header = NiftiHeader {
        sform_code: h.sform_code,
        srow_x: h.srow_x,
        srow_y: h.srow_y,
        srow_z: h.srow_z,
        ..Default::default()
    };
    WriterOptions::new(path)
        .reference_header(&header)
        .write_nifti(&m.mapv(|v| v as u8))
        .unwrap();
}

#[test]
fn fury_roi_and_slice_counts_match_an_independent_computation() {
    let Some(dir) = data_dir() else { return };
    let dir = dir.join("fury-dmri");
    for name in ["slice", "roi"] {
        let evals_path = dir.join(format!("{name}_evals.nii.gz"));
        let evecs_path = dir.join(format!("{name}_evecs.nii.gz"));
        let (evals, h) = read_nd(&evals_path);
        let (evecs, _) = read_nd(&evecs_path);
        let want = independent(&evals, &evecs, &h);
        let n = evals.shape()[..3].iter().product::<usize>();

        let scene = scene_of(serde_json::json!({
            "type": "tensor_field", "evals": p(&evals_path), "evecs": p(&evecs_path)
        }))
        .unwrap();
        let info = SceneInfo::of(&scene);
        eprintln!(
            "{name}: {n} voxels, drawn {}, skipped background {} nonfinite {} negative {}, \
             spheres {}, mean FA {:.12} (independent {:.12}), FA [{:.6}, {:.6}], mean MD {:.6e}",
            info.glyphs,
            info.skipped.background,
            info.skipped.nonfinite,
            info.skipped.negative,
            info.adjusted.isotropic,
            info.fa.unwrap().mean,
            want.fa_sum / want.drawn as f64,
            info.fa.unwrap().min,
            info.fa.unwrap().max,
            info.md.unwrap().mean,
        );
        assert_eq!(info.selected, n);
        assert_eq!(info.glyphs, want.drawn);
        assert_eq!(info.skipped.background, want.background);
        assert_eq!(info.skipped.nonfinite, want.nonfinite);
        assert_eq!(info.skipped.negative, want.negative);
        assert_eq!(
            info.skipped.masked + info.skipped.fa_threshold + info.skipped.invalid,
            0
        );
        assert_eq!(info.adjusted.isotropic, want.isotropic);
        assert_eq!(
            info.glyphs + info.skipped.background + info.skipped.nonfinite + info.skipped.negative,
            n
        );
        let fa_info = info.fa.unwrap();
        let rel = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-300);
        assert!(
            rel(fa_info.mean, want.fa_sum / want.drawn as f64),
            "{fa_info:?}"
        );
        assert!(rel(fa_info.min, want.fa_min) && rel(fa_info.max, want.fa_max));
        assert!(rel(info.md.unwrap().mean, want.md_sum / want.drawn as f64));
        assert_eq!(info.bytes_per_glyph, 32);
        let [lo, hi] = info.bounds.unwrap();
        assert!(
            (DVec3::from_array(lo) - want.lo).abs().max_element() < 1e-9,
            "{lo:?}"
        );
        assert!(
            (DVec3::from_array(hi) - want.hi).abs().max_element() < 1e-9,
            "{hi:?}"
        );

        // Glyph by glyph: centre through the affine, e1 along evecs[..., :, 0], the largest
        // semi-axis half a voxel, colour |e1|·FA.
        assert_eq!(scene.ellipsoid_vec().len(), want.glyphs.len());
        for (g, (ijk, c, e1, radii, f)) in scene.ellipsoid_vec().iter().zip(&want.glyphs) {
            assert!(
                (g.center - *c).length() < 1e-12,
                "{ijk:?}: {:?} vs {c:?}",
                g.center
            );
            assert!(
                (g.radii - *radii).abs().max_element() < 1e-12 * radii.x,
                "{ijk:?}"
            );
            if *f >= 0.01 {
                assert!(g.axes[0].dot(*e1).abs() > 1.0 - 1e-12, "{ijk:?}");
            }
            let colour = (e1.abs() * f.clamp(0.0, 1.0)).as_vec3();
            assert!((g.color - colour).abs().max_element() < 1e-6, "{ijk:?}");
        }

        // fa_threshold and mask counts on the same arrays.
        let scene = scene_of(serde_json::json!({
            "type": "tensor_field", "evals": p(&evals_path), "evecs": p(&evecs_path),
            "fa_threshold": 0.2
        }))
        .unwrap();
        let s = scene.field_stats();
        assert_eq!(s.skipped.fa_threshold, want.below_02);
        assert_eq!(s.drawn, want.drawn - want.below_02);
        let mask = output_dir("real_data/fury").join(format!("{name}_checkerboard.nii.gz"));
        let d = evals.shape();
        checkerboard_mask([d[0], d[1], d[2]], &h, &mask);
        let scene = scene_of(serde_json::json!({
            "type": "tensor_field", "evals": p(&evals_path), "evecs": p(&evecs_path),
            "mask": p(&mask)
        }))
        .unwrap();
        let s = scene.field_stats();
        assert_eq!(s.skipped.masked, want.masked_out);
        assert_eq!(s.drawn, want.masked_drawn);
        eprintln!(
            "{name}: fa_threshold 0.2 skips {}, the checkerboard mask {} (drawn {})",
            want.below_02, want.masked_out, want.masked_drawn
        );
    }
}

/// A relative path from directory `from` to `to` (both absolute).
fn relative(from: &Path, to: &Path) -> PathBuf {
    let from = from.canonicalize().unwrap();
    let to = to.canonicalize().unwrap();
    let a: Vec<_> = from.components().collect();
    let b: Vec<_> = to.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut r = PathBuf::new();
    for _ in common..a.len() {
        r.push("..");
    }
    for c in &b[common..] {
        r.push(c.as_os_str());
    }
    r
}

#[test]
fn info_command_on_a_scene_file_with_relative_paths() {
    let Some(evals) = fury("roi_evals.nii.gz") else {
        return;
    };
    let evecs = fury("roi_evecs.nii.gz").unwrap();
    let dir = output_dir("real_data/cli");
    let scene = dir.join("roi_slice.json");
    // Relative to the scene file's directory, not to the working directory.
    std::fs::write(
        &scene,
        serde_json::json!({"glyphs": [{"type": "tensor_field",
            "evals": relative(&dir, &evals), "evecs": relative(&dir, &evecs),
            "slice": {"axis": "z", "index": 15}}]})
        .to_string(),
    )
    .unwrap();
    let out = binary::bin()
        .arg("info")
        .arg(&scene)
        .current_dir("/")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();

    // The same plane, independently.
    let (l, h) = read_nd(&evals);
    let (e, _) = read_nd(&evecs);
    let plane = |a: &ArrayD<f64>| {
        let mut s = a.shape().to_vec();
        s[2] = 1;
        ArrayD::from_shape_fn(IxDyn(&s), |mut ix| {
            ix[2] = 15;
            a[ix]
        })
    };
    let mut h15 = h.clone();
    h15.srow_z[3] += 15.0 * h.srow_z[2];
    let want = independent(&plane(&l), &plane(&e), &h15);
    assert_eq!(v["glyphs"], want.drawn);
    assert_eq!(v["skipped"]["background"], want.background);
    for key in ["nonfinite", "negative", "masked", "fa_threshold"] {
        assert_eq!(v["skipped"][key], 0, "{key}");
    }
    let mean = v["fa"]["mean"].as_f64().unwrap();
    assert!((mean - want.fa_sum / want.drawn as f64).abs() < 1e-12);
    assert_eq!(v["bytes_per_glyph"], 32);
    let lo = v["bounds"][0][2].as_f64().unwrap();
    // z = −60 + 2·15 = −30, glyphs at most 1 mm thick either side.
    assert!((-31.0..-30.0).contains(&lo), "{lo}");
    eprintln!(
        "roi z = 15: drawn {}, background {}, mean FA {mean:.6}",
        want.drawn, want.background
    );
}

#[test]
fn rendered_slice_is_not_blank_and_follows_direction_colour() {
    let Some(evals_path) = fury("slice_evals.nii.gz") else {
        return;
    };
    let evecs_path = fury("slice_evecs.nii.gz").unwrap();
    let scene = scene_of(serde_json::json!({
        "type": "tensor_field", "evals": p(&evals_path), "evecs": p(&evecs_path)
    }))
    .unwrap();
    let (evals, h) = read_nd(&evals_path);
    let (evecs, _) = read_nd(&evecs_path);
    let want = independent(&evals, &evecs, &h);

    let ctx = context();
    let (w, hgt) = (600, 600);
    let mut r = Renderer::new(&ctx, &scene, (w, hgt)).unwrap();
    let cam = scene.camera_or_default();
    let img = r.render(Method::Sdf(SdfSettings::default()), &cam).unwrap();
    let saved = save_for_inspection(&img, "real_data_slice");
    let cov = img.coverage(scene.background);
    let covered = cov.iter().filter(|&&c| c).count();
    let frac = covered as f64 / (w * hgt) as f64;
    assert!(
        frac > 0.05,
        "only {frac:.3} of the image covered ({})",
        saved.display()
    );

    // At each glyph's centre pixel the shaded colour is a·base + b (diffuse and ambient scale
    // the base colour, the headlight's specular adds grey): fit a, b per pixel and require the
    // three channels to agree, i.e. the hue is |e1|·FA's.
    let pin = PinholeCamera::of(&cam);
    let (mut checked, mut good, mut dominant_ok, mut dominant_n) = (0, 0, 0, 0);
    let mut uncovered = 0;
    let mut worst: f64 = 0.0;
    for (_, c, e1, _, f) in &want.glyphs {
        if *f < 0.25 {
            continue; // dark glyphs: quantisation swamps the hue
        }
        let Some((i, j)) = pin.project(*c, w, hgt) else {
            continue;
        };
        if !cov[(j * w + i) as usize] {
            uncovered += 1; // a glyph thinner than a pixel can miss its own centre pixel
            continue;
        }
        let px = img.rgb(i, j).map(|v| v as f64 / 255.0);
        let base = (e1.abs() * *f).to_array();
        // Least squares for px = a·base + b.
        let mb = base.iter().sum::<f64>() / 3.0;
        let mp = px.iter().sum::<f64>() / 3.0;
        let cov: f64 = (0..3).map(|k| (base[k] - mb) * (px[k] - mp)).sum();
        let var: f64 = (0..3).map(|k| (base[k] - mb).powi(2)).sum();
        if var < 1e-4 {
            continue; // a grey base has no hue to follow
        }
        let a = cov / var;
        let b = mp - a * mb;
        let resid = (0..3)
            .map(|k| (px[k] - a * base[k] - b).abs())
            .fold(0.0, f64::max);
        checked += 1;
        if resid < 4.0 / 255.0 && a > 0.2 && (-0.01..0.3).contains(&b) {
            good += 1;
        }
        worst = worst.max(resid);
        // The strongest channel of the pixel is the strongest of |e1| when it clearly leads.
        let mut order = [0usize, 1, 2];
        order.sort_by(|&x, &y| base[y].total_cmp(&base[x]));
        if base[order[0]] > base[order[1]] + 0.1 {
            dominant_n += 1;
            let top = (0..3).max_by(|&x, &y| px[x].total_cmp(&px[y])).unwrap();
            if top == order[0] {
                dominant_ok += 1;
            }
        }
    }
    eprintln!(
        "slice render: {frac:.3} covered; colour fit good at {good}/{checked} glyph centres \
         (worst residual {:.1}/255), dominant channel right at {dominant_ok}/{dominant_n}, \
         {uncovered} centre pixels uncovered",
        worst * 255.0
    );
    assert!(
        uncovered * 20 < checked,
        "{uncovered} glyph centres not drawn"
    );
    assert!(checked > 200, "{checked}");
    assert!(
        good as f64 >= 0.97 * checked as f64,
        "{good}/{checked} ({})",
        saved.display()
    );
    assert!(
        dominant_ok as f64 >= 0.97 * dominant_n as f64,
        "{dominant_ok}/{dominant_n}"
    );
    drop(r);
    assert_clean(&ctx);
}

// ---------------------------------------------------------------------------------------------
// Six-component layouts
// ---------------------------------------------------------------------------------------------

#[test]
fn six_component_orders_round_trip_to_the_same_glyphs() {
    let Some(evals_path) = fury("slice_evals.nii.gz") else {
        return;
    };
    let evecs_path = fury("slice_evecs.nii.gz").unwrap();
    let (evals, h) = read_nd(&evals_path);
    let (evecs, _) = read_nd(&evecs_path);
    let s = evals.shape();
    let (nx, ny, nz) = (s[0], s[1], s[2]);
    // D = E·diag(λ)·Eᵀ of every real voxel.
    let tensor = |i: usize, j: usize, k: usize| {
        let e = DMat3::from_cols(
            DVec3::new(
                evecs[[i, j, k, 0, 0].as_slice()],
                evecs[[i, j, k, 1, 0].as_slice()],
                evecs[[i, j, k, 2, 0].as_slice()],
            ),
            DVec3::new(
                evecs[[i, j, k, 0, 1].as_slice()],
                evecs[[i, j, k, 1, 1].as_slice()],
                evecs[[i, j, k, 2, 1].as_slice()],
            ),
            DVec3::new(
                evecs[[i, j, k, 0, 2].as_slice()],
                evecs[[i, j, k, 1, 2].as_slice()],
                evecs[[i, j, k, 2, 2].as_slice()],
            ),
        );
        let l = DVec3::new(
            evals[[i, j, k, 0].as_slice()],
            evals[[i, j, k, 1].as_slice()],
            evals[[i, j, k, 2].as_slice()],
        );
        e * DMat3::from_diagonal(l) * e.transpose()
    };
    let affine = [
        [
            h.srow_x[0] as f64,
            h.srow_x[1] as f64,
            h.srow_x[2] as f64,
            h.srow_x[3] as f64,
        ],
        [
            h.srow_y[0] as f64,
            h.srow_y[1] as f64,
            h.srow_y[2] as f64,
            h.srow_y[3] as f64,
        ],
        [
            h.srow_z[0] as f64,
            h.srow_z[1] as f64,
            h.srow_z[2] as f64,
            h.srow_z[3] as f64,
        ],
    ];
    let header = sform_header(affine);
    let dir = output_dir("real_data/orders");
    let write = |order: TensorOrder, name: &str, f32: bool, five_d: bool, gain: f64| {
        let shape: Vec<usize> = if five_d {
            vec![nx, ny, nz, 1, 6]
        } else {
            vec![nx, ny, nz, 6]
        };
        let data = ArrayD::from_shape_fn(IxDyn(&shape), |ix| {
            order.components(tensor(ix[0], ix[1], ix[2]))[ix[shape.len() - 1]] * gain
        });
        let mut hd = header.clone();
        if five_d {
            hd.intent_code = 1005; // NIFTI_INTENT_SYMMATRIX
        }
        let path = dir.join(name);
        write_nii(&path, &data, &hd, f32);
        path
    };
    let reference = scene_of(serde_json::json!({
        "type": "tensor_field", "evals": p(&evals_path), "evecs": p(&evecs_path)
    }))
    .unwrap();
    let compare = |scene: &Scene, tol: f64, label: &str| -> f64 {
        assert_eq!(
            scene.ellipsoid_vec().len(),
            reference.ellipsoid_vec().len(),
            "{label}"
        );
        let s = scene.field_stats();
        let r = reference.field_stats();
        assert_eq!(s.skipped, r.skipped, "{label}");
        assert!(
            (s.fa.mean().unwrap() - r.fa.mean().unwrap()).abs() < tol,
            "{label}"
        );
        let mut worst: f64 = 0.0;
        for (a, b) in scene
            .ellipsoid_vec()
            .iter()
            .zip(reference.ellipsoid_vec().iter())
        {
            assert!((a.center - b.center).length() < 1e-9, "{label}");
            let d = max_abs(shape_matrix(a) - shape_matrix(b)) / b.radii.max_element().powi(2);
            worst = worst.max(d);
        }
        assert!(worst < tol, "{label}: shapes differ by {worst:e} of r1²");
        worst
    };
    let cases = [
        (TensorOrder::Dipy, "dipy.nii.gz", false, false),
        (TensorOrder::Fsl, "fsl.nii.gz", false, false),
        (TensorOrder::Mrtrix, "mrtrix.nii.gz", false, false),
        (TensorOrder::Fsl, "fsl_f32.nii", true, false),
        (TensorOrder::Mrtrix, "mrtrix_f32.nii.gz", true, false),
    ];
    for (order, name, f32, five_d) in cases {
        let path = write(order, name, f32, five_d, 1.0);
        let scene = scene_of(serde_json::json!({
            "type": "tensor_field", "tensor": p(&path), "order": order.to_string()
        }))
        .unwrap();
        assert_eq!(scene.warnings().count(), 0, "{name}: read in its own order");
        let tol = if f32 { 1e-5 } else { 1e-9 };
        let worst = compare(&scene, tol, name);
        eprintln!(
            "{name}: {} glyphs, worst shape difference {worst:.2e} of r1²",
            scene.ellipsoid_vec().len()
        );
    }
    // A .hdr/.img pair.
    let path = write(TensorOrder::Dipy, "pair.hdr", false, false, 1.0);
    assert!(dir.join("pair.img").is_file());
    let scene = scene_of(serde_json::json!({
        "type": "tensor_field", "tensor": p(&path), "order": "dipy"
    }))
    .unwrap();
    compare(&scene, 1e-9, "hdr/img pair");
    // The 5-D symmetric-matrix layout needs no order (it is DIPY's).
    let path = write(TensorOrder::Dipy, "symmat5d.nii.gz", false, true, 1.0);
    let scene = scene_of(serde_json::json!({"type": "tensor_field", "tensor": p(&path)})).unwrap();
    compare(&scene, 1e-9, "5-D");
    // scl_slope/scl_inter: values stored ×1000 in f32 with scl_slope = 1e-3 read the same.
    let path = write(TensorOrder::Fsl, "fsl_scaled.nii", true, false, 1e3);
    patch(&path, 112, &1e-3f32.to_le_bytes());
    patch(&path, 116, &0f32.to_le_bytes());
    let scene = scene_of(serde_json::json!({
        "type": "tensor_field", "tensor": p(&path), "order": "fsl"
    }))
    .unwrap();
    compare(&scene, 1e-5, "scl_slope");
    // The test can tell orders apart: FSL's file read as MRtrix's is not the same field.
    let path = dir.join("fsl.nii.gz");
    let wrong = scene_of(serde_json::json!({
        "type": "tensor_field", "tensor": p(&path), "order": "mrtrix"
    }))
    .unwrap();
    let differs = wrong.ellipsoid_vec().len() != reference.ellipsoid_vec().len()
        || wrong
            .ellipsoid_vec()
            .iter()
            .zip(reference.ellipsoid_vec().iter())
            .any(|(a, b)| max_abs(shape_matrix(a) - shape_matrix(b)) > 1e-3 * b.radii.x.powi(2));
    assert!(
        differs,
        "reading FSL's order as MRtrix's should change the glyphs"
    );
    // ... and says so: off-diagonal terms on the diagonal are negative in many voxels, and
    // only FSL's order makes the diagonal positive again.
    let warnings: Vec<&str> = wrong.warnings().collect();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    let out = binary::bin()
        .args(["info", "--tensor", &p(&path), "--order", "mrtrix"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success()
            && stderr.contains("warning: command line: ")
            && stderr.contains("read as fsl"),
        "{stderr}"
    );
    assert!(
        warnings[0].contains("negative diagonal entry in order mrtrix")
            && warnings[0].contains("read as fsl")
            && !warnings[0].contains("dipy ("),
        "{}",
        warnings[0]
    );
}

// ---------------------------------------------------------------------------------------------
// Affines
// ---------------------------------------------------------------------------------------------

/// Angle (degrees, mod 180) of the principal axis, and the centroid, of the pixels in `blob`
/// (x right, y up).
fn blob_axis(pixels: &[(f64, f64)]) -> (f64, (f64, f64)) {
    let n = pixels.len() as f64;
    let (mx, my) = pixels
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for &(x, y) in pixels {
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
        sxy += (x - mx) * (y - my);
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    (angle.to_degrees().rem_euclid(180.0), (mx, my))
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(180.0);
    d.min(180.0 - d)
}

#[test]
fn affine_rotation_and_flip_turn_the_glyphs() {
    // Two voxels along i, each a needle (λ = 1.5, 0.3, 0.3 ×1e-3) at 30° in the voxel x–y plane.
    let t = 30f64.to_radians();
    let e1 = DVec3::new(t.cos(), t.sin(), 0.0);
    let e2 = DVec3::new(-t.sin(), t.cos(), 0.0);
    let d = DMat3::from_cols(e1, e2, DVec3::Z)
        * DMat3::from_diagonal(DVec3::new(1.5e-3, 0.3e-3, 0.3e-3))
        * DMat3::from_cols(e1, e2, DVec3::Z).transpose();
    let data = ArrayD::from_shape_fn(IxDyn(&[2, 1, 1, 6]), |ix| {
        TensorOrder::Dipy.components(d)[ix[3]]
    });
    let dir = output_dir("real_data/affine");
    // 90° about z composed with a mirror of x, 2 mm voxels: voxel x → world −y, voxel y → −x.
    let m = [
        [0.0, -2.0, 0.0, 5.0],
        [-2.0, 0.0, 0.0, 7.0],
        [0.0, 0.0, 2.0, -3.0],
    ];
    let q = DMat3::from_cols(
        DVec3::new(0.0, -1.0, 0.0),
        DVec3::new(-1.0, 0.0, 0.0),
        DVec3::Z,
    );
    write_nii(
        &dir.join("identity.nii.gz"),
        &data,
        &sform_header(IDENTITY),
        false,
    );
    write_nii(
        &dir.join("rotflip_sform.nii.gz"),
        &data,
        &sform_header(m),
        false,
    );
    // The same transform as a qform: rotation R = M·diag(1, 1, −1) (180° about (1, −1, 0)/√2,
    // quaternion (0, 1/√2, −1/√2, 0)) with qfac = −1.
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let qh = NiftiHeader {
        sform_code: 0,
        qform_code: 1,
        quatern_b: s,
        quatern_c: -s,
        quatern_d: 0.0,
        quatern_x: 5.0,
        quatern_y: 7.0,
        quatern_z: -3.0,
        pixdim: [-1.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0, 1.0],
        ..Default::default()
    };
    write_nii(&dir.join("rotflip_qform.nii.gz"), &data, &qh, false);

    let world_angle = |v: DVec3| v.y.atan2(v.x).to_degrees().rem_euclid(180.0);
    let cases = [
        (
            "identity.nii.gz",
            "voxel",
            DMat3::IDENTITY,
            [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ],
        ),
        ("rotflip_sform.nii.gz", "voxel", q, m),
        ("rotflip_qform.nii.gz", "voxel", q, m),
        // Directions already in world axes are not turned again; centres still move.
        ("rotflip_sform.nii.gz", "world", DMat3::IDENTITY, m),
    ];
    let ctx = context();
    let mut angles = Vec::new();
    for (file, frame, rot, aff) in cases {
        let scene = scene_of(serde_json::json!({
            "type": "tensor_field", "tensor": p(&dir.join(file)), "order": "dipy", "frame": frame
        }))
        .unwrap();
        assert_eq!(scene.ellipsoid_vec().len(), 2);
        let centres: Vec<DVec3> = (0..2)
            .map(|i| {
                let a = |r: usize| aff[r][0] * i as f64 + aff[r][3];
                DVec3::new(a(0), a(1), a(2))
            })
            .collect();
        for (g, c) in scene.ellipsoid_vec().iter().zip(&centres) {
            assert!(
                (g.center - *c).length() < 1e-6,
                "{file}: {:?} vs {c:?}",
                g.center
            );
        }
        let (w, h) = (400, 400);
        let mut r = Renderer::new(&ctx, &scene, (w, h)).unwrap();
        let cam = scene.camera_or_default();
        let img = r.render(Method::Sdf(SdfSettings::default()), &cam).unwrap();
        save_for_inspection(
            &img,
            &format!(
                "real_data_affine_{}_{frame}",
                file.trim_end_matches(".nii.gz")
            ),
        );
        let pin = PinholeCamera::of(&cam);
        let proj: Vec<(f64, f64)> = centres
            .iter()
            .map(|c| {
                let (i, j) = pin.project(*c, w, h).unwrap();
                (i as f64, -(j as f64))
            })
            .collect();
        let cov = img.coverage(scene.background);
        let mut blobs = [Vec::new(), Vec::new()];
        for j in 0..h {
            for i in 0..w {
                if cov[(j * w + i) as usize] {
                    let pt = (i as f64, -(j as f64));
                    let d = |c: (f64, f64)| (pt.0 - c.0).powi(2) + (pt.1 - c.1).powi(2);
                    blobs[usize::from(d(proj[1]) < d(proj[0]))].push(pt);
                }
            }
        }
        let expected = world_angle(rot * e1);
        for (b, c) in blobs.iter().zip(&proj) {
            assert!(b.len() > 200, "{file} {frame}: blob of {} pixels", b.len());
            let (angle, centroid) = blob_axis(b);
            assert!(
                angle_diff(angle, expected) < 2.0,
                "{file} {frame}: glyph at {angle:.1}°, expected {expected:.1}°"
            );
            assert!((centroid.0 - c.0).abs() < 2.0 && (centroid.1 - c.1).abs() < 2.0);
            angles.push(angle);
        }
        drop(r);
    }
    eprintln!(
        "glyph angles on screen (identity, rot+flip sform, qform, world frame): {angles:.1?}"
    );
    // The four cases are told apart: 30° without the affine's turn, 60° with it.
    assert!(angle_diff(angles[0], 30.0) < 2.0 && angle_diff(angles[2], 60.0) < 2.0);
    assert!(angle_diff(angles[6], 30.0) < 2.0);
    assert_clean(&ctx);
}

// ---------------------------------------------------------------------------------------------
// Policies
// ---------------------------------------------------------------------------------------------

/// Eight voxels (4 × 2 × 1) of every hard kind, as a DIPY-order f64 tensor image.
fn hard_voxels(dir: &Path) -> PathBuf {
    let diag = |a: f64, b: f64, c: f64| DMat3::from_diagonal(DVec3::new(a, b, c));
    let voxels = [
        diag(1.7e-3, 0.3e-3, 0.2e-3),  // 0 ordinary, e1 = x
        DMat3::ZERO,                   // 1 all zero
        diag(5e-10, 5e-10, 5e-10),     // 2 DIPY's fit floor
        diag(f64::NAN, 1e-3, 1e-3),    // 3 not finite
        diag(1e-3, -0.2e-3, 0.5e-3),   // 4 a negative eigenvalue (along y)
        diag(1e-3, 1.0001e-3, 1e-3),   // 5 isotropic (FA ≈ 5e-5)
        diag(1.0e-3, 0.9e-3, 0.8e-3),  // 6 low FA (≈ 0.1)
        diag(f64::INFINITY, 0.0, 0.0), // 7 not finite
    ];
    let data = ArrayD::from_shape_fn(IxDyn(&[4, 2, 1, 6]), |ix| {
        TensorOrder::Dipy.components(voxels[ix[0] + 4 * ix[1]])[ix[3]]
    });
    let path = dir.join("hard.nii.gz");
    write_nii(&path, &data, &sform_header(IDENTITY), false);
    path
}

#[test]
fn policies_are_explicit_and_counted() {
    let dir = output_dir("real_data/policies");
    let path = hard_voxels(&dir);
    let load = |extra: serde_json::Value| {
        let mut e =
            serde_json::json!({"type": "tensor_field", "tensor": p(&path), "order": "dipy"});
        e.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        scene_of(e).unwrap()
    };
    // Defaults: background 1e-8, negative → highlight (magenta), spheres below FA 0.01.
    let s = load(serde_json::json!({}));
    let st = s.field_stats();
    assert_eq!(
        (
            st.skipped.background,
            st.skipped.nonfinite,
            st.skipped.negative
        ),
        (2, 2, 0)
    );
    assert_eq!(
        (st.drawn, st.adjusted.negative, st.adjusted.isotropic),
        (4, 1, 1)
    );
    let neg = &s.ellipsoid_vec()[1];
    assert_eq!(neg.color, glam::Vec3::new(1.0, 0.0, 1.0));
    // |λ| = (1, 0.5, 0.2)e-3: largest semi-axis 0.5 (half a 1-unit voxel), e1 = x.
    assert!((neg.radii - DVec3::new(0.5, 0.25, 0.1)).abs().max_element() < 1e-12);
    let sphere = &s.ellipsoid_vec()[2];
    assert_eq!(sphere.radii, DVec3::splat(0.5));
    // Skip: counted, not drawn.
    let st = load(serde_json::json!({"negative": "skip"})).field_stats();
    assert_eq!((st.skipped.negative, st.drawn), (1, 3));
    // Clamp: λ2 → 0, drawn with the radius floor (radii must stay > 0).
    let s = load(serde_json::json!({"negative": "clamp"}));
    let st = s.field_stats();
    assert_eq!((st.adjusted.negative, st.adjusted.radius_floor), (1, 1));
    let g = &s.ellipsoid_vec()[1];
    assert!(g.radii.min_element() > 0.0 && g.radii.min_element() < 1e-9 * g.radii.x);
    assert!(
        g.axes[2].dot(DVec3::Y).abs() > 0.999999,
        "the clamped axis is y"
    );
    // Abs: the mirrored shape in the direction colour.
    let s = load(serde_json::json!({"negative": "abs"}));
    assert_ne!(s.ellipsoid_vec()[1].color, glam::Vec3::new(1.0, 0.0, 1.0));
    assert!(
        (s.ellipsoid_vec()[1].radii - DVec3::new(0.5, 0.25, 0.1))
            .abs()
            .max_element()
            < 1e-12
    );
    // Neutral spheres, fa_threshold, isotropic off, min_ratio, absolute size.
    let s = load(serde_json::json!({"isotropic_color": [0.5, 0.5, 0.5]}));
    assert_eq!(s.ellipsoid_vec()[2].color, glam::Vec3::splat(0.5));
    let st = load(serde_json::json!({"fa_threshold": 0.2})).field_stats();
    assert_eq!((st.skipped.fa_threshold, st.drawn), (2, 2));
    let st = load(serde_json::json!({"isotropic_fa": 0.0})).field_stats();
    assert_eq!(st.adjusted.isotropic, 0);
    let s = load(serde_json::json!({"min_ratio": 0.5}));
    assert!(
        (s.ellipsoid_vec()[0].radii - DVec3::new(0.5, 0.25, 0.25))
            .abs()
            .max_element()
            < 1e-12
    );
    let s = load(serde_json::json!({"scale": {"normalize": "absolute", "factor": 1000}}));
    assert!(
        (s.ellipsoid_vec()[0].radii - DVec3::new(1.7, 0.3, 0.2))
            .abs()
            .max_element()
            < 1e-12
    );
    // A floor of 0 draws DIPY's 5e-10 voxel (as a sphere); the all-zero one stays background.
    let st = load(serde_json::json!({"background_floor": 0})).field_stats();
    assert_eq!((st.skipped.background, st.drawn), (1, 5));
    // Slices and boxes.
    let st = load(serde_json::json!({"slice": {"axis": "y", "index": 1}})).field_stats();
    assert_eq!(st.selected, 4);
    let st = load(serde_json::json!({"extent": [[0, 1], [0, 0], [0, 0]]})).field_stats();
    assert_eq!((st.selected, st.drawn, st.skipped.background), (2, 1, 1));
    // The binary: same entry as flags.
    let out = binary::bin()
        .args(["info", "--tensor"])
        .arg(&path)
        .args(["--order", "dipy", "--negative", "skip", "--slice", "y:1"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["skipped"]["negative"], 1);
    assert_eq!(v["skipped"]["nonfinite"], 1);
    assert_eq!(v["glyphs"], 2);
}

// ---------------------------------------------------------------------------------------------
// Bad inputs
// ---------------------------------------------------------------------------------------------

fn expect_err(entry: serde_json::Value, needles: &[&str]) {
    let e = match scene_of(entry.clone()) {
        Ok(_) => panic!("{entry} loaded"),
        Err(e) => e.to_string(),
    };
    for n in needles {
        assert!(e.contains(n), "error {e:?} lacks {n:?}");
    }
}

#[test]
fn bad_inputs_are_clear_errors_naming_the_file() {
    let dir = output_dir("real_data/bad");
    let good = ArrayD::from_shape_fn(IxDyn(&[2, 1, 1, 3]), |ix| [1.5e-3, 0.4e-3, 0.3e-3][ix[3]]);
    let vecs = ArrayD::from_shape_fn(IxDyn(&[2, 1, 1, 3, 3]), |ix| {
        f64::from(u8::from(ix[3] == ix[4]))
    });
    let h = sform_header(IDENTITY);
    let evals = dir.join("evals.nii");
    let evecs = dir.join("evecs.nii.gz");
    write_nii(&evals, &good, &h, false);
    write_nii(&evecs, &vecs, &h, false);
    let ok = serde_json::json!({"type": "tensor_field", "evals": p(&evals), "evecs": p(&evecs)});
    assert_eq!(scene_of(ok).unwrap().ellipsoid_vec().len(), 2);
    let entry = |evals: &Path| serde_json::json!({"type": "tensor_field", "evals": p(evals), "evecs": p(&evecs)});
    let bytes = std::fs::read(&evals).unwrap();

    // Truncated, uncompressed and compressed.
    let f = dir.join("truncated.nii");
    std::fs::write(&f, &bytes[..352 + 20]).unwrap();
    expect_err(entry(&f), &["truncated.nii", "truncated"]);
    let f = dir.join("header_only.nii");
    std::fs::write(&f, &bytes[..200]).unwrap();
    expect_err(entry(&f), &["header_only.nii", "truncated"]);
    let gz = std::fs::read(&evecs).unwrap();
    let f = dir.join("truncated_gz.nii.gz");
    std::fs::write(&f, &gz[..gz.len() / 2]).unwrap();
    expect_err(
        serde_json::json!({"type": "tensor_field", "evals": p(&evals), "evecs": p(&f)}),
        &["truncated_gz.nii.gz"],
    );
    // Not NIfTI at all; gzip under a plain name; a missing file.
    let f = dir.join("text.nii");
    std::fs::write(&f, "this is not a NIfTI image\n".repeat(20)).unwrap();
    expect_err(entry(&f), &["text.nii", "not a NIfTI-1 file"]);
    let f = dir.join("gz_named_plain.nii");
    std::fs::write(&f, &gz).unwrap();
    expect_err(entry(&f), &["gz_named_plain.nii", "gzip"]);
    expect_err(entry(&dir.join("missing.nii")), &["missing.nii"]);
    // evals/evecs that do not fit together.
    let f = dir.join("evals_3x1x1.nii");
    write_nii(
        &f,
        &ArrayD::from_elem(IxDyn(&[3, 1, 1, 3]), 1e-3),
        &h,
        false,
    );
    expect_err(entry(&f), &["evecs.nii.gz", "does not match", "(3, 1, 1)"]);
    expect_err(
        serde_json::json!({"type": "tensor_field", "evals": p(&evals), "evecs": p(&evals)}),
        &["evals.nii", "evecs must be 5-D"],
    );
    // 2-D images, and a 3-D one that is really a 2-D slice.
    let f = dir.join("flat2d.nii");
    write_nii(&f, &ArrayD::from_elem(IxDyn(&[30, 30]), 1e-3), &h, false);
    expect_err(entry(&f), &["flat2d.nii", "must be 4-D", "2-D image"]);
    let f = dir.join("flat3d.nii");
    write_nii(&f, &ArrayD::from_elem(IxDyn(&[30, 30, 3]), 1e-3), &h, false);
    expect_err(entry(&f), &["flat3d.nii", "(30, 30, 3)"]);
    // Wrong component count for the order; a 4-D tensor without an order.
    let f = dir.join("nine.nii");
    write_nii(
        &f,
        &ArrayD::from_elem(IxDyn(&[2, 1, 1, 9]), 1e-3),
        &h,
        false,
    );
    expect_err(
        serde_json::json!({"type": "tensor_field", "tensor": p(&f), "order": "fsl"}),
        &["nine.nii", "9 components", "fsl needs 6"],
    );
    let f = dir.join("six.nii");
    write_nii(
        &f,
        &ArrayD::from_elem(IxDyn(&[2, 1, 1, 6]), 1e-3),
        &h,
        false,
    );
    expect_err(
        serde_json::json!({"type": "tensor_field", "tensor": p(&f)}),
        &["six.nii", "order"],
    );
    // Sizes that overflow, negative sizes, bitpix and datatype lies (header patches).
    let f = dir.join("huge.nii");
    std::fs::write(&f, &bytes).unwrap();
    let mut dims = [7i16, 32767, 32767, 32767, 32767, 32767, 32767, 32767]
        .map(i16::to_le_bytes)
        .concat();
    patch(&f, 40, &dims);
    expect_err(entry(&f), &["huge.nii", "more than"]);
    dims = [4i16, -5, 1, 1, 3, 1, 1, 1].map(i16::to_le_bytes).concat();
    std::fs::write(&f, &bytes).unwrap();
    patch(&f, 40, &dims);
    expect_err(entry(&f), &["huge.nii", "not a positive size"]);
    let f = dir.join("bitpix.nii");
    std::fs::write(&f, &bytes).unwrap();
    patch(&f, 72, &32i16.to_le_bytes());
    expect_err(entry(&f), &["bitpix.nii", "bitpix 32"]);
    let f = dir.join("complex.nii");
    std::fs::write(&f, &bytes).unwrap();
    patch(&f, 70, &32i16.to_le_bytes()); // COMPLEX64, also 64 bits
    expect_err(entry(&f), &["complex.nii", "not supported"]);
    // A mask of the wrong grid.
    let f = dir.join("mask_wrong.nii");
    write_nii(&f, &ArrayD::from_elem(IxDyn(&[3, 1, 1]), 1.0), &h, false);
    expect_err(
        serde_json::json!({"type": "tensor_field", "evals": p(&evals), "evecs": p(&evecs), "mask": p(&f)}),
        &["mask_wrong.nii", "mask must be 3-D"],
    );
    // Scene-entry mistakes name the entry and the field.
    let with = |extra: serde_json::Value| {
        let mut e =
            serde_json::json!({"type": "tensor_field", "evals": p(&evals), "evecs": p(&evecs)});
        e.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        e
    };
    expect_err(
        with(serde_json::json!({"colour": 1})),
        &["unknown field `colour`"],
    );
    expect_err(
        with(serde_json::json!({"negative": "mirror"})),
        &["mirror", "highlight"],
    );
    expect_err(
        with(serde_json::json!({"slice": {"axis": "z", "index": 1}})),
        &["glyphs[0]", "slice index 1"],
    );
    expect_err(
        with(
            serde_json::json!({"slice": {"axis": "z", "index": 0}, "extent": [[0, 1], [0, 0], [0, 0]]}),
        ),
        &["not both"],
    );
    expect_err(
        with(serde_json::json!({"scale": {"normalize": "absolute"}})),
        &["needs a factor"],
    );
    expect_err(
        with(serde_json::json!({"fa_threshold": 2})),
        &["fa_threshold 2"],
    );
    expect_err(
        serde_json::json!({"type": "tensor_field", "evals": p(&evals)}),
        &["evals and evecs, or tensor"],
    );
}

#[test]
fn bad_inputs_through_the_binary_never_panic() {
    let dir = output_dir("real_data/bad_cli");
    let f = dir.join("junk.nii.gz");
    std::fs::write(&f, b"\x1f\x8b\x08\x00garbage that is not deflate").unwrap();
    let scene = dir.join("junk.json");
    std::fs::write(
        &scene,
        serde_json::json!({"glyphs": [{"type": "tensor_field", "tensor": "junk.nii.gz", "order": "dipy"}]}).to_string(),
    )
    .unwrap();
    for args in [
        vec!["info".to_string(), p(&scene)],
        vec![
            "render".to_string(),
            p(&scene),
            "--out".into(),
            p(&dir.join("x.png")),
        ],
        vec![
            "bench".to_string(),
            "--scene".into(),
            p(&scene),
            "--seconds".into(),
            "0.1".into(),
        ],
        vec![
            "info".to_string(),
            "--tensor".into(),
            p(&f),
            "--order".into(),
            "fsl".into(),
        ],
    ] {
        let out = binary::bin().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(stderr.contains("junk.nii.gz"), "{args:?}: {stderr}");
    }
    // Malformed flags are argument errors (exit 2).
    for args in [
        vec!["info", "--evals", "a.nii"],
        vec!["info", "--tensor", "a.nii", "--order", "fsl2"],
        vec!["info", "--tensor", "a.nii", "--slice", "w:3"],
        vec!["info"],
    ] {
        let out = binary::bin().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    }
}

#[test]
fn render_and_bench_run_on_a_real_data_scene() {
    let Some(evals) = fury("slice_evals.nii.gz") else {
        return;
    };
    let evecs = fury("slice_evecs.nii.gz").unwrap();
    let dir = output_dir("real_data/cli_real");
    let scene = dir.join("slice.json");
    std::fs::write(
        &scene,
        serde_json::json!({"glyphs": [{"type": "tensor_field", "evals": p(&evals), "evecs": p(&evecs)}]})
            .to_string(),
    )
    .unwrap();
    let png = dir.join("slice.png");
    let out = binary::bin()
        .arg("render")
        .arg(&scene)
        .args(["--size", "200x200", "--validation", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    let bench = dir.join("bench");
    let out = binary::bin()
        .arg("bench")
        .args(["--evals"])
        .arg(&evals)
        .arg("--evecs")
        .arg(&evecs)
        .args([
            "--methods",
            "sdf",
            "--seconds",
            "0.3",
            "--rounds",
            "1",
            "--warmup-frames",
            "1",
        ])
        .args(["--size", "100x100", "--quiet", "--validation", "--out"])
        .arg(&bench)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bench.join("summary.json")).unwrap()).unwrap();
    let cells = summary["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 1);
    assert_eq!(cells[0]["count"], 812);
}

#[test]
fn corrupt_headers_and_every_truncation_are_errors_not_panics() {
    let dir = output_dir("real_data/fuzz");
    let data = ArrayD::from_shape_fn(IxDyn(&[2, 1, 1, 6]), |ix| {
        [1.5e-3, 0.0, 0.4e-3, 0.0, 0.0, 0.3e-3][ix[3]]
    });
    let good = dir.join("good.nii");
    write_nii(&good, &data, &sform_header(IDENTITY), false);
    let bytes = std::fs::read(&good).unwrap();
    let f = dir.join("mutant.nii");
    let entry = serde_json::json!({"type": "tensor_field", "tensor": p(&f), "order": "dipy"});
    let (mut errors, mut loaded) = (0, 0);
    // Every header byte set to a few hostile values (a panic fails the test).
    for at in 0..352 {
        for v in [0x00u8, 0x01, 0x7f, 0x80, 0xff] {
            let mut b = bytes.clone();
            b[at] = v;
            std::fs::write(&f, &b).unwrap();
            match scene_of(entry.clone()) {
                Ok(_) => loaded += 1,
                Err(e) => {
                    errors += 1;
                    let e = e.to_string();
                    assert!(e.contains("mutant.nii") || e.contains("glyphs[0]"), "{e}");
                }
            }
        }
    }
    // Every truncation.
    for len in 0..bytes.len() {
        std::fs::write(&f, &bytes[..len]).unwrap();
        let e = scene_of(entry.clone()).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains("mutant.nii"), "{len}: {e}");
    }
    eprintln!(
        "{} header mutations: {loaded} still load, {errors} clear errors",
        loaded + errors
    );
}

/// FSL `dtifit` outputs (issue 15): the FURY ROI written as `PREFIX_L1..L3` and
/// `PREFIX_V1..V3` the way dtifit stores them — vectors in FSL's radiological voxel
/// convention, the first component negated when the affine's determinant is positive — load
/// into the same glyphs as the evals/evecs pair, for both signs of the determinant; handing a
/// V1 image to `evecs` names dtifit in its error.
#[test]
fn dtifit_prefix_sets_load_like_evals_and_evecs() {
    let Some(evals_path) = fury("roi_evals.nii.gz") else {
        return;
    };
    let evecs_path = fury("roi_evecs.nii.gz").unwrap();
    let (evals, h) = read_nd(&evals_path);
    let (evecs, _) = read_nd(&evecs_path);
    let dir = output_dir("real_data/dtifit");
    let mirrored = {
        // The same data with the first voxel axis's world direction negated: det < 0.
        let mut m = h.clone();
        m.srow_x[0] = -m.srow_x[0];
        m.srow_y[0] = -m.srow_y[0];
        m.srow_z[0] = -m.srow_z[0];
        m
    };
    for (name, header) in [("positive", &h), ("negative", &mirrored)] {
        let det = {
            let r = |v: [f32; 4]| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
            DMat3::from_cols(r(header.srow_x), r(header.srow_y), r(header.srow_z))
                .transpose()
                .determinant()
        };
        assert_eq!(det > 0.0, name == "positive");
        let prefix = dir.join(format!("dti_{name}"));
        for n in 0..3 {
            let l = evals.index_axis(ndarray::Axis(3), n).to_owned().into_dyn();
            write_nii(
                &dir.join(format!("dti_{name}_L{}.nii.gz", n + 1)),
                &l,
                header,
                true,
            );
            let mut v = evecs.index_axis(ndarray::Axis(4), n).to_owned().into_dyn();
            if det > 0.0 {
                v.index_axis_mut(ndarray::Axis(3), 0).mapv_inplace(|x| -x);
            }
            write_nii(
                &dir.join(format!("dti_{name}_V{}.nii.gz", n + 1)),
                &v,
                header,
                true,
            );
        }
        // The reference: the pair itself, written with this header.
        let pair_l = dir.join(format!("pair_{name}_evals.nii.gz"));
        let pair_v = dir.join(format!("pair_{name}_evecs.nii.gz"));
        write_nii(&pair_l, &evals, header, true);
        write_nii(&pair_v, &evecs, header, true);
        let from_pair = scene_of(
            serde_json::json!({"type": "tensor_field", "evals": p(&pair_l), "evecs": p(&pair_v)}),
        )
        .unwrap();
        let from_dtifit =
            scene_of(serde_json::json!({"type": "tensor_field", "dtifit": p(&prefix)})).unwrap();
        let (a, b): (Vec<Ellipsoid>, Vec<Ellipsoid>) = (
            from_pair.ellipsoids().collect(),
            from_dtifit.ellipsoids().collect(),
        );
        assert!(a.len() > 1000, "{name}: {} glyphs", a.len());
        assert_eq!(a.len(), b.len(), "{name}");
        for (g, e) in a.iter().zip(&b) {
            assert!((g.center - e.center).length() < 1e-9);
            assert!(max_abs(shape_matrix(g) - shape_matrix(e)) < 1e-9 * max_abs(shape_matrix(g)));
        }
        assert_eq!(
            from_dtifit.fields[0].files.len(),
            6,
            "{name}: all six files named"
        );
    }
    let v1 = dir.join("dti_negative_V1.nii.gz");
    let l1 = dir.join("dti_negative_L1.nii.gz");
    let e = scene_of(serde_json::json!({"type": "tensor_field", "evals": p(&l1), "evecs": p(&v1)}))
        .unwrap_err()
        .to_string();
    assert!(e.contains("dtifit") && e.contains("L1"), "{e}");
    let e =
        scene_of(serde_json::json!({"type": "tensor_field", "dtifit": p(&dir.join("nothing"))}))
            .unwrap_err()
            .to_string();
    assert!(
        e.contains("nothing_L1.nii.gz") && e.contains("nothing_L1.nii"),
        "{e}"
    );
}

/// The slice underlay (issue 15). On the FURY ROI's coronal slice: an underlay on its own grid
/// (1 mm voxels, shifted half a voxel, twice the tensor grid's resolution) holding a linear
/// function of world position, f(p) = a·p + c — trilinear interpolation reproduces it exactly,
/// so every texel must equal f at its world position, windowed: the resampling through both
/// affines, checked against the formula. Then the GPU: rendered from the coronal view, every
/// pixel no glyph covers shows the plane's grey where the pixel's ray meets the plane (the
/// bilinear texel value there, within 1/255 + rounding), with zero validation messages.
#[test]
fn underlay_is_resampled_through_both_affines_and_drawn_under_the_glyphs() {
    use glyphmarch::scene::AnatomicalView;
    let Some(evals_path) = fury("roi_evals.nii.gz") else {
        return;
    };
    let evecs_path = fury("roi_evecs.nii.gz").unwrap();
    let (evals, h) = read_nd(&evals_path);
    let s = evals.shape().to_vec();
    let dir = output_dir("real_data/underlay");
    // The ROI's grid: world = A·ijk + t (2 mm voxels, from its sform).
    let row = |r: [f32; 4]| r.map(|x| x as f64);
    let rows = [row(h.srow_x), row(h.srow_y), row(h.srow_z)];
    let a = DMat3::from_cols(
        DVec3::new(rows[0][0], rows[1][0], rows[2][0]),
        DVec3::new(rows[0][1], rows[1][1], rows[2][1]),
        DVec3::new(rows[0][2], rows[1][2], rows[2][2]),
    );
    let t = DVec3::new(rows[0][3], rows[1][3], rows[2][3]);
    // The underlay's grid: half the voxel size, starting half a tensor voxel before it.
    let ua = a * 0.5;
    let ut = t - a * DVec3::splat(0.5) + ua * DVec3::splat(0.5);
    let f = |p: DVec3| p.dot(DVec3::new(0.02, -0.01, 0.03)) + 1.0;
    let (nx, ny, nz) = (2 * s[0], 2 * s[1], 2 * s[2]);
    let data = ArrayD::from_shape_fn(IxDyn(&[nx, ny, nz]), |ix| {
        f(ua * DVec3::new(ix[0] as f64, ix[1] as f64, ix[2] as f64) + ut)
    });
    let affine = [
        [ua.x_axis.x, ua.y_axis.x, ua.z_axis.x, ut.x],
        [ua.x_axis.y, ua.y_axis.y, ua.z_axis.y, ut.y],
        [ua.x_axis.z, ua.y_axis.z, ua.z_axis.z, ut.z],
    ];
    let underlay = dir.join("linear.nii.gz");
    write_nii(&underlay, &data, &sform_header(affine), false);
    let window = [0.0, 2.0];
    let scene = scene_of(serde_json::json!({
        "type": "tensor_field", "evals": p(&evals_path), "evecs": p(&evecs_path),
        "slice": {"axis": "y", "index": 15}, "underlay": p(&underlay),
        "underlay_window": window
    }))
    .unwrap();
    let image = scene.fields[0].underlay.clone().unwrap();
    assert_eq!(image.window, window);
    assert_eq!(
        (image.width, image.height),
        (4 * s[0] as u32, 4 * s[2] as u32)
    );
    for row in 0..image.height {
        for col in 0..image.width {
            let world = image.corner
                + image.edge_u * ((col as f64 + 0.5) / image.width as f64)
                + image.edge_v * ((row as f64 + 0.5) / image.height as f64);
            // Past the outermost voxel centres (within half a voxel) the underlay holds its
            // edge values: clamp the position into the centres' box first.
            let q = ua.inverse() * (world - ut);
            let q = q.clamp(
                DVec3::ZERO,
                DVec3::new(nx as f64, ny as f64, nz as f64) - 1.0,
            );
            let want = ((f(ua * q + ut) - window[0]) / (window[1] - window[0])).clamp(0.0, 1.0);
            let got = image.values[(row * image.width + col) as usize] as f64;
            assert!(
                (got - want).abs() < 1e-5,
                "texel ({col}, {row}): {got} vs {want}"
            );
        }
    }
    // The plane is the slice's: through voxel row y = 15's centres.
    let on_plane = a * DVec3::new(3.0, 15.0, 7.0) + t;
    let normal = image.edge_u.cross(image.edge_v).normalize();
    assert!((on_plane - image.corner).dot(normal).abs() < 1e-9);

    // The ROI's own FA map on its grid (for the README's picture and a look by eye).
    let fa_map = ArrayD::from_shape_fn(IxDyn(&s[..3]), |ix| {
        fa([0, 1, 2].map(|c| evals[[ix[0], ix[1], ix[2], c].as_slice()]))
    });
    write_nii(&dir.join("roi_fa.nii.gz"), &fa_map, &h, true);

    // The GPU: every uncovered pixel shows the plane's grey.
    let mut scene = scene;
    scene.set_view(AnatomicalView::Coronal, false, 30.0);
    let camera = scene.camera_or_default();
    let ctx = context();
    let (w, hgt) = (160u32, 160u32);
    let mut renderer = Renderer::new(&ctx, &scene, (w, hgt)).unwrap();
    let img = renderer
        .render(Method::Sdf(SdfSettings::default()), &camera)
        .unwrap();
    save_for_inspection(&img, "underlay_coronal");
    let texel = |u: f64, v: f64| {
        // The shader's bilinear between texel centres.
        let (tw, th) = (image.width as f64, image.height as f64);
        let x = (u * tw - 0.5).clamp(0.0, tw - 1.0);
        let y = (v * th - 0.5).clamp(0.0, th - 1.0);
        let (x0, y0) = (x.floor(), y.floor());
        let (x1, y1) = ((x0 + 1.0).min(tw - 1.0), (y0 + 1.0).min(th - 1.0));
        let at = |x: f64, y: f64| image.values[(y as u32 * image.width + x as u32) as usize] as f64;
        let (fx, fy) = (x - x0, y - y0);
        (at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx) * (1.0 - fy)
            + (at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx) * fy
    };
    let (mut checked, mut worst) = (0, 0.0f64);
    for j in 0..hgt {
        for i in 0..w {
            if img.depth[(j * w + i) as usize] > 0.0 {
                continue; // a glyph
            }
            let d = camera.ray(i as f64, j as f64, w, hgt);
            let denom = d.dot(normal);
            if denom.abs() < 1e-9 {
                continue;
            }
            let hit = camera.eye + d * ((image.corner - camera.eye).dot(normal) / denom);
            let rel = hit - image.corner;
            let u = rel.dot(image.edge_u) / image.edge_u.length_squared();
            let v = rel.dot(image.edge_v) / image.edge_v.length_squared();
            // Away from the plane's edge and the texel rows' wrap, where the pixel straddles.
            if !(0.01..0.99).contains(&u) || !(0.01..0.99).contains(&v) {
                continue;
            }
            let want = texel(u, v) * 255.0;
            let got = img.rgb(i, j)[0] as f64;
            worst = worst.max((got - want).abs());
            checked += 1;
        }
    }
    assert!(checked > 2000, "{checked} background pixels on the plane");
    assert!(worst <= 1.5, "worst grey difference {worst} of 255");
    assert_clean(&ctx);
}
