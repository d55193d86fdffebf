//! The `glyphmarch` binary on good and bad input: bad input gets a clear error naming the
//! problem and a non-zero exit, never a panic.

#[path = "common/binary.rs"]
mod binary;
mod common;

use std::process::Output;

use binary::{assert_fails_with, bin};
use common::output_dir;

fn render(scene_text: &str, name: &str, extra: &[&str]) -> Output {
    let scene = output_dir("cli").join(format!("{name}.json"));
    std::fs::write(&scene, scene_text).unwrap();
    let out = output_dir("cli").join(format!("{name}.png"));
    bin()
        .arg("render")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .arg("--validation")
        .args(extra)
        .output()
        .unwrap()
}

const GOOD: &str = r#"{"camera": {"eye": [0, 0, 12], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 40},
  "background": [0, 0, 0], "size": [64, 64],
  "glyphs": [{"type": "ellipsoid", "center": [0, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
              "radii": [1.5, 0.5, 0.2], "color": [1, 0.6, 0.2]}]}"#;

fn with_glyph(glyph: &str) -> String {
    format!(r#"{{"camera": {{"eye": [0, 0, 12], "target": [0, 0, 0]}}, "glyphs": [{glyph}]}}"#)
}

#[test]
fn good_scene_renders_a_png() {
    let out = render(GOOD, "good", &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("device:"), "device is printed: {stderr}");
    assert!(!stderr.contains("[vulkan validation]"), "{stderr}");
    let png = std::fs::read(output_dir("cli").join("good.png")).unwrap();
    let decoder = png::Decoder::new(&png[..]);
    let reader = decoder.read_info().unwrap();
    assert_eq!((reader.info().width, reader.info().height), (64, 64));
}

#[test]
fn malformed_json() {
    assert_fails_with(
        &render("{\"glyphs\": [", "malformed", &[]),
        "invalid scene JSON",
    );
}

#[test]
fn unknown_field_is_named() {
    let text = GOOD.replace("\"fov_y_deg\"", "\"fov\"");
    assert_fails_with(&render(&text, "unknown", &[]), "unknown field `fov`");
}

#[test]
fn zero_and_negative_radii() {
    for (name, r) in [
        ("zero_radius", "[1, 0, 1]"),
        ("negative_radius", "[1, -0.5, 1]"),
    ] {
        let g = format!(
            r#"{{"type": "ellipsoid", "center": [0,0,0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": {r}}}"#
        );
        assert_fails_with(&render(&with_glyph(&g), name, &[]), "radii");
    }
}

#[test]
fn non_orthonormal_axes() {
    let g = r#"{"type": "ellipsoid", "center": [0,0,0], "axes": [[1,0,0],[0.5,0.5,0],[0,0,1]], "radii": [1,1,1]}"#;
    assert_fails_with(&render(&with_glyph(g), "non_orthonormal", &[]), "glyphs[0]");
    let g = r#"{"type": "ellipsoid", "center": [0,0,0], "axes": [[2,0,0],[0,1,0],[0,0,1]], "radii": [1,1,1]}"#;
    assert_fails_with(&render(&with_glyph(g), "non_unit", &[]), "unit vector");
}

#[test]
fn nan_is_rejected() {
    let g = r#"{"type": "ellipsoid", "center": [NaN,0,0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": [1,1,1]}"#;
    assert_fails_with(&render(&with_glyph(g), "nan", &[]), "NaN");
    let g = r#"{"type": "ellipsoid", "center": [1e999,0,0], "axes": [[1,0,0],[0,1,0],[0,0,1]], "radii": [1,1,1]}"#;
    assert_fails_with(&render(&with_glyph(g), "huge", &[]), "invalid scene JSON");
}

#[test]
fn impossible_sizes() {
    assert_fails_with(
        &render(GOOD, "size_zero", &["--size", "0x64"]),
        "at least 1",
    );
    let text = GOOD.replace("[64, 64]", "[0, 64]");
    assert_fails_with(&render(&text, "size_zero_scene", &[]), "size");
    assert_fails_with(
        &render(GOOD, "size_huge", &["--size", "20000x64"]),
        "exceeds the device limit",
    );
    assert_fails_with(
        &render(GOOD, "size_absurd", &["--size", "100000x64"]),
        "at most 65536",
    );
}

#[test]
fn missing_output_directory() {
    let scene = output_dir("cli").join("missing_dir.json");
    std::fs::write(&scene, GOOD).unwrap();
    let out = bin()
        .arg("render")
        .arg(&scene)
        .args(["--out", "/nonexistent-glyphmarch-dir/x.png"])
        .output()
        .unwrap();
    assert_fails_with(&out, "output directory does not exist");
}

#[test]
fn missing_scene_file() {
    let out = bin()
        .args(["render", "/nonexistent-scene.json", "--out", "x.png"])
        .output()
        .unwrap();
    assert_fails_with(&out, "/nonexistent-scene.json");
}

#[test]
fn unknown_device_lists_what_was_found() {
    let out = render(GOOD, "no_device", &["--device", "no-such-gpu-xyz"]);
    assert_fails_with(&out, "no usable Vulkan device matching \"no-such-gpu-xyz\"");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("llvmpipe") || stderr.contains("("),
        "{stderr}"
    );
}

#[test]
fn unknown_method() {
    assert_fails_with(
        &render(GOOD, "bad_method", &["--method", "voxels"]),
        "unknown method",
    );
}

/// Both API paths, each asked for by `GLYPHMARCH_VULKAN_API` whatever the environment this
/// suite runs in: the path is printed and recorded, the images are byte-identical (sdf and the
/// compute path, validation on), and a bad value is an error naming the variable.
#[test]
fn vulkan_api_paths_draw_the_same_image() {
    let scene = output_dir("cli").join("api.json");
    std::fs::write(&scene, GOOD).unwrap();
    let mut images = Vec::new();
    for path in ["1.3", "1.2"] {
        for method in ["sdf", "splat"] {
            let name = format!("api_{}_{method}", path.replace('.', "_"));
            let png = output_dir("cli").join(format!("{name}.png"));
            let out = bin()
                .env("GLYPHMARCH_VULKAN_API", path)
                .args(["render", "--validation", "--method", method, "--out"])
                .arg(&png)
                .arg(&scene)
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success(), "{path} {method}: {stderr}");
            assert!(
                stderr.contains(&format!("API path {path}")),
                "{path} {method}: {stderr}"
            );
            images.push((format!("{path} {method}"), std::fs::read(&png).unwrap()));
        }
    }
    for m in 0..2 {
        assert!(
            images[m].1 == images[m + 2].1,
            "{} and {} differ",
            images[m].0,
            images[m + 2].0
        );
    }
    // Recorded in result files.
    let dir = output_dir("cli").join("api_bench");
    let out = bin()
        .env("GLYPHMARCH_VULKAN_API", "1.2")
        .args([
            "bench",
            "--methods",
            "sdf",
            "--counts",
            "10",
            "--frames",
            "2",
            "--quiet",
        ])
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    binary::assert_succeeded(&out);
    let summary = common::read_json(&dir.join("summary.json"));
    assert_eq!(summary["device"]["api_path"], "1.2");
    let out = bin()
        .env("GLYPHMARCH_VULKAN_API", "1.4")
        .args(["render", "--out"])
        .arg(output_dir("cli").join("api_bad.png"))
        .arg(&scene)
        .output()
        .unwrap();
    assert_fails_with(&out, "GLYPHMARCH_VULKAN_API");
}

/// `--view` (issue 15): a big glyph at the subject's right (+x) and superior (+z), a small one
/// at the left and inferior; each view must put the big one on the side its convention says,
/// whatever the scene's own camera; `"camera": {"view": …}` in the scene does the same;
/// `--labels` draws letters at the edges.
#[test]
fn anatomical_views_put_right_and_superior_where_the_conventions_say() {
    let scene = r#"{"camera": {"eye": [0, 0, -30], "target": [0, 0, 0], "up": [1, 0, 0]},
      "background": [0, 0, 0], "size": [96, 96],
      "glyphs": [
        {"type": "ellipsoid", "center": [5, 4, 5], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
         "radii": [2, 2, 2], "color": [1, 1, 1]},
        {"type": "ellipsoid", "center": [-5, -4, -5], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
         "radii": [0.6, 0.6, 0.6], "color": [1, 1, 1]}]}"#;
    // (view args, is the big glyph in the right half?, is it in the top half?)
    let cases: [(&[&str], bool, bool); 5] = [
        (&["--view", "axial"], true, true),
        (&["--view", "axial", "--radiological"], false, true),
        (&["--view", "coronal"], true, true),
        (&["--view", "coronal", "--radiological"], false, true),
        // Sagittal, seen from the left: anterior (+y) on the image's left.
        (&["--view", "sagittal"], false, true),
    ];
    let side = |name: &str| {
        let png = common::read_png(&output_dir("cli").join(format!("{name}.png")));
        let (w, h) = (png.width as usize, png.height as usize);
        let (mut right, mut top, mut all) = (0usize, 0usize, 0usize);
        for y in 0..h {
            for x in 0..w {
                if png.rgba[(y * w + x) * 4] > 40 {
                    all += 1;
                    right += (x >= w / 2) as usize;
                    top += (y < h / 2) as usize;
                }
            }
        }
        assert!(all > 50, "{name}: {all} lit pixels");
        (2 * right > all, 2 * top > all)
    };
    for (k, (args, want_right, want_top)) in cases.iter().enumerate() {
        let name = format!("view{k}");
        let out = render(scene, &name, args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(side(&name), (*want_right, *want_top), "{args:?}");
    }
    let in_file = scene.replace(
        r#""camera": {"eye": [0, 0, -30], "target": [0, 0, 0], "up": [1, 0, 0]}"#,
        r#""camera": {"view": "coronal", "radiological": true}"#,
    );
    let out = render(&in_file, "view_in_file", &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(side("view_in_file"), (false, true));
    let both = scene.replace(r#""up": [1, 0, 0]"#, r#""up": [1, 0, 0], "view": "axial""#);
    assert_fails_with(&render(&both, "view_and_eye", &[]), "not both");
    // Labels: light pixels at the middle of the left edge (an "L" in the axial view).
    let out = render(scene, "view_labels", &["--view", "axial", "--labels"]);
    assert!(out.status.success());
    let png = common::read_png(&output_dir("cli").join("view_labels.png"));
    let lit = (40..56)
        .flat_map(|y| (0..10).map(move |x| (x, y)))
        .filter(|&(x, y)| png.rgba[(y * 96 + x) * 4] > 200)
        .count();
    assert!(lit >= 7, "{lit} label pixels at the left edge");
}

/// `--encoding srgb` (issue 15): every colour value is the sRGB transfer function of the linear
/// render's, exactly (a 256-entry table computed here from IEC 61966-2-1), alpha untouched; the
/// linear default is unchanged.
#[test]
fn srgb_encoding_is_the_transfer_function_of_the_linear_image() {
    let lin = render(GOOD, "enc_linear", &[]);
    assert!(lin.status.success());
    let srgb = render(GOOD, "enc_srgb", &["--encoding", "srgb"]);
    assert!(
        srgb.status.success(),
        "{}",
        String::from_utf8_lossy(&srgb.stderr)
    );
    let a = common::read_png(&output_dir("cli").join("enc_linear.png"));
    let b = common::read_png(&output_dir("cli").join("enc_srgb.png"));
    let table: Vec<u8> = (0..256)
        .map(|i| {
            let l = i as f64 / 255.0;
            let s = if l <= 0.0031308 {
                12.92 * l
            } else {
                1.055 * l.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0).round() as u8
        })
        .collect();
    let mut changed = 0;
    for (k, (&x, &y)) in a.rgba.iter().zip(&b.rgba).enumerate() {
        let want = if k % 4 == 3 { x } else { table[x as usize] };
        assert_eq!(y, want, "byte {k}: linear {x}");
        changed += (x != y) as usize;
    }
    assert!(changed > 100, "the glyph's colours changed ({changed})");
}

/// `--effects`, `--light`, the reaches and the penumbra (README, "Effects"): bad lists, methods
/// without effects, bad light directions and out-of-range reaches (options
/// and scene keys) get errors naming the problem; a good request renders and changes the
/// picture, and other reaches change it again.
#[test]
fn effects_options_are_checked() {
    let cases: [(&[&str], &str); 10] = [
        (&["--effects", "aa=1"], "samples per silhouette pixel"),
        (&["--effects", "fog"], "unknown effect \"fog\""),
        (&["--effects", "ao,map=1"], "map resolution"),
        (
            &["--effects", "ao", "--method", "boxes"],
            "applies to the sdf and analytic",
        ),
        (
            &["--effects", "aa", "--method", "poly100"],
            "polygon glyphs have ao and shadows",
        ),
        (
            &["--effects", "shadows", "--light", "0,0,0"],
            "non-zero direction",
        ),
        (&["--effects", "shadows", "--light", "1,2"], "three numbers"),
        (
            &["--effects", "ao", "--ao-reach", "0"],
            "--ao-reach 0 must be",
        ),
        (
            &["--effects", "shadows", "--shadow-reach", "1e9"],
            "--shadow-reach",
        ),
        (&["--effects", "shadows", "--penumbra", "nan"], "--penumbra"),
    ];
    for (k, (extra, needle)) in cases.iter().enumerate() {
        assert_fails_with(&render(GOOD, &format!("effects_bad{k}"), extra), needle);
    }
    let bad_light = GOOD.replace(
        r#""size": [64, 64],"#,
        r#""size": [64, 64], "light": [0, 0, 0],"#,
    );
    assert_fails_with(&render(&bad_light, "effects_bad_light", &[]), "light");
    let bad_reach = GOOD.replace(
        r#""size": [64, 64],"#,
        r#""size": [64, 64], "shadow_reach": -1,"#,
    );
    assert_fails_with(
        &render(&bad_reach, "effects_bad_reach", &[]),
        "shadow_reach -1 must be",
    );
    let two = r#"{"camera": {"eye": [0, 1, 9], "target": [0, 0, 0]}, "size": [64, 64],
      "light": [0, 1, 0.3],
      "glyphs": [{"type": "ellipsoid", "center": [0, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                  "radii": [1.5, 0.3, 1.0]},
                 {"type": "ellipsoid", "center": [0, 0.9, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                  "radii": [0.6, 0.5, 0.6]}]}"#;
    let read = |name: &str| std::fs::read(output_dir("cli").join(format!("{name}.png"))).unwrap();
    for (name, extra) in [
        ("effects_none", &[][..]),
        ("effects_both", &["--effects", "ao,shadows"][..]),
        ("effects_aa", &["--effects", "aa"][..]),
        ("effects_splat_none", &["--method", "splat"][..]),
        (
            "effects_splat",
            &["--method", "splat", "--effects", "aa,ao,shadows"][..],
        ),
        ("effects_all", &["--effects", "aa,ao,shadows"][..]),
        (
            "effects_occlusion",
            &["--effects", "aa,ao,shadows", "--cull", "occlusion"][..],
        ),
        (
            "effects_reaches",
            &[
                "--effects",
                "ao,shadows",
                "--ao-reach",
                "3",
                "--penumbra",
                "2",
            ][..],
        ),
    ] {
        binary::assert_succeeded(&render(two, name, extra));
    }
    assert_ne!(read("effects_none"), read("effects_both"));
    assert_ne!(read("effects_both"), read("effects_reaches"));
    assert_ne!(read("effects_none"), read("effects_aa"));
    assert_ne!(read("effects_splat_none"), read("effects_splat"));
    // Occlusion culling draws the effects as frustum culling does.
    assert_ne!(read("effects_aa"), read("effects_all"));
    assert_eq!(read("effects_all"), read("effects_occlusion"));
}
