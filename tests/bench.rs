//! The paper's experiment end to end (a very short run) and the polygon/SDF image agreement.
//! No timing thresholds: only that the outputs exist and agree with each other.

#[path = "common/binary.rs"]
mod binary;
mod common;

use common::*;
use glyphmarch::render::Culling;
use glyphmarch::{Method, Renderer, Scene, SdfSettings};

#[test]
fn short_bench_writes_four_consistent_files() {
    let dir = fresh_output_dir("bench-short");
    let out = binary::bin()
        .args([
            "bench",
            "--methods",
            "poly100,sdf",
            "--counts",
            "8,64",
            "--seconds",
            "0.6",
            "--warmup-frames",
            "2",
            "--size",
            "96x80",
            "--rounds",
            "2",
            "--quiet",
            "--validation",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = binary::assert_succeeded(&out);
    assert!(!stderr.contains("[vulkan validation]"), "{stderr}");

    let summary = common::read_json(&dir.join("summary.json"));
    for key in ["name", "type", "driver", "api"] {
        assert!(
            summary["device"][key].is_string(),
            "device.{key} in {summary}"
        );
    }
    for key in ["vendor_id", "device_id", "driver_version"] {
        assert!(summary["device"][key].is_u64(), "device.{key} in {summary}");
    }
    for key in ["cpu", "os", "kernel"] {
        assert!(summary["machine"][key].is_string(), "machine.{key}");
    }
    assert_eq!(summary["build"]["profile"], binary::PROFILE);
    assert_eq!(summary["build"]["commit"].as_str().map(str::len), Some(40));
    let date = summary["date"].as_str().unwrap();
    assert!(
        date.len() == 20 && date.as_bytes()[10] == b'T' && date.ends_with('Z'),
        "{date}"
    );
    assert_eq!(summary["size"], serde_json::json!([96, 80]));
    assert!(summary.get("threads").is_some());
    let cells = summary["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 4, "2 methods × 2 counts");

    let csv_text = std::fs::read_to_string(dir.join("frames.csv")).unwrap();
    let mut rows = csv_text.lines();
    assert_eq!(
        rows.next().unwrap(),
        "method,count,frame,cpu_ms,gpu_ms,fragments,vertices,clipping_primitives,instructions_per_frame"
    );
    let rows: Vec<Vec<String>> = rows
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    for cell in cells {
        let method = cell["method"].as_str().unwrap();
        let count = cell["count"].as_u64().unwrap();
        let mine: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| r[0] == method && r[1] == count.to_string())
            .collect();
        let frames = cell["frames"].as_u64().unwrap() as usize;
        assert!(frames >= 2, "{cell}");
        assert_eq!(mine.len(), frames, "csv rows of {method} × {count}");
        let fps = cell["fps"].as_f64().unwrap();
        let seconds = cell["seconds"].as_f64().unwrap();
        assert!((fps - frames as f64 / seconds).abs() < 1e-9 * fps.max(1.0));
        for stat in ["cpu_ms", "gpu_ms"] {
            for p in ["mean", "p50", "p95", "p99"] {
                assert!(
                    cell[stat][p].as_f64().unwrap() > 0.0,
                    "{stat}.{p} in {cell}"
                );
            }
        }
        for stat in ["cpu_ms", "gpu_ms"] {
            let v = |k: &str| cell[stat][k].as_f64().unwrap();
            let [lo, hi] = [0, 1].map(|i| cell[stat]["ci95"][i].as_f64().unwrap());
            assert!(
                v("min") <= v("p50") && v("p50") <= v("max"),
                "{stat} in {cell}"
            );
            assert!(
                lo <= v("mean") && v("mean") <= hi && v("std") >= 0.0,
                "{stat} in {cell}"
            );
        }
        // The first frames_in_flight − 1 frames of each slice start on an idle ring: no CPU
        // period (an empty field), so none of those recording-only times is in cpu_ms.
        let ramp = summary["frames_in_flight"].as_u64().unwrap() as usize - 1;
        let empty = mine.iter().filter(|r| r[3].is_empty()).count();
        assert_eq!(empty, 2 * ramp, "{method} × {count}: 2 slices");
        // GPU median from the csv equals the summary's (csv has 4 decimals).
        let mut gpu: Vec<f64> = mine.iter().map(|r| r[4].parse().unwrap()).collect();
        gpu.sort_by(f64::total_cmp);
        let n = gpu.len();
        let median = if n % 2 == 1 {
            gpu[n / 2]
        } else {
            0.5 * (gpu[n / 2 - 1] + gpu[n / 2])
        };
        assert!((median - cell["gpu_ms"]["p50"].as_f64().unwrap()).abs() < 1e-3);
        // Counters: the mean of the csv column is the summary's per-frame value.
        let frags: f64 = mine
            .iter()
            .map(|r| r[5].parse::<f64>().unwrap())
            .sum::<f64>()
            / n as f64;
        assert!(
            (frags - cell["fragments_per_frame"].as_f64().unwrap()).abs() < 1e-6 * frags.max(1.0)
        );
        assert!(frags > 0.0);
        assert_eq!(cell["bytes_per_glyph"].as_u64(), Some(32));
        // Every glyph is drawn every frame: an SDF quad has 4 corners, a polygon sphere 100.
        let verts: f64 = mine
            .iter()
            .map(|r| r[6].parse::<f64>().unwrap())
            .sum::<f64>()
            / n as f64;
        let per_glyph = if method == "sdf" { 4.0 } else { 100.0 };
        assert!(
            verts >= per_glyph * count as f64,
            "{method}: {verts} vertices for {count} glyphs"
        );
        assert!(table.contains(&format!("| {count} |")), "{table}");
    }
    assert!(
        table.contains("poly100") && table.contains("sdf"),
        "{table}"
    );
    assert!(
        table.contains("GPU ms per frame: mean ± std (min–max), 95 % CI of the mean"),
        "{table}"
    );
    let svg = std::fs::read_to_string(dir.join("fps.svg")).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("poly100"),
        "plot has a legend"
    );
    // The legend sits beside the plot (x ≥ 700 of 860), and the bars say what they are.
    let legend_x = svg
        .split("<text ")
        .find(|t| t.contains(">\npoly100") || t.contains(">poly100"))
        .and_then(|t| {
            t.split("x=\"")
                .nth(1)?
                .split('"')
                .next()?
                .parse::<f64>()
                .ok()
        })
        .unwrap();
    assert!(legend_x >= 700.0, "legend at x = {legend_x}");
    assert!(svg.contains("5th–95th percentile"), "error bars explained");
}

/// A two-frame bench of `methods` on 64 glyphs at 96×80 with `extra` options, validation on,
/// into a fresh folder `name`: its summary.json and table.md.
fn tiny_bench(name: &str, methods: &str, extra: &[&str]) -> (serde_json::Value, String) {
    let dir = fresh_output_dir(name);
    let out = binary::bin()
        .args([
            "bench",
            "--methods",
            methods,
            "--counts",
            "64",
            "--frames",
            "2",
        ])
        .args([
            "--warmup-frames",
            "1",
            "--size",
            "96x80",
            "--quiet",
            "--validation",
        ])
        .args(extra)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    binary::assert_succeeded(&out);
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    (common::read_json(&dir.join("summary.json")), table)
}

/// `--projection orthographic` benches the grids with the orthographic camera and says so in
/// summary.json and table.md; the default run says perspective.
#[test]
fn bench_with_the_orthographic_camera() {
    let run = |name: &str, extra: &[&str]| tiny_bench(name, "sdf,splat", extra);
    let (ortho, table) = run("bench-ortho", &["--projection", "orthographic"]);
    assert_eq!(ortho["projection"], "orthographic");
    assert!(table.contains("orthographic camera"), "{table}");
    let (persp, table) = run("bench-persp", &[]);
    assert_eq!(persp["projection"], "perspective");
    assert!(!table.contains("camera"), "{table}");
    // The same glyphs seen in parallel cover other pixels than in perspective.
    let covered = |s: &serde_json::Value| s["cells"][0]["covered_px"].as_u64().unwrap();
    assert!(covered(&ortho) > 0 && covered(&persp) > 0);
    assert_ne!(covered(&ortho), covered(&persp));
}

/// `--effects` draws each method with the effects; given twice, with and without them in the
/// same run, one cell each (`sdf@ao+shadows` beside `sdf`), said in summary.json and table.md
/// with the reaches, penumbra and light the maps were built with; a run without says "none" and
/// nothing.
#[test]
fn bench_with_effects() {
    let run = |name: &str, extra: &[&str]| tiny_bench(name, "sdf,analytic", extra);
    let names = |s: &serde_json::Value| -> Vec<(String, String, u64)> {
        s["cells"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                (
                    c["method"].as_str().unwrap().to_string(),
                    c["effects"].as_str().unwrap().to_string(),
                    c["bytes_per_glyph"].as_u64().unwrap(),
                )
            })
            .collect()
    };
    let (both, table) = run(
        "bench-effects",
        &[
            "--effects",
            "none",
            "--effects",
            "ao,shadows",
            "--ao-reach",
            "2",
            "--penumbra",
            "3",
            "--light",
            "0,2,0",
        ],
    );
    assert_eq!(both["effects"], "none; ao,shadows");
    assert_eq!(
        both["effect_reaches"],
        serde_json::json!({"ao": 2.0, "shadow": 4.0, "penumbra": 3.0})
    );
    assert_eq!(both["light"], serde_json::json!([0.0, 1.0, 0.0]));
    assert!(table.contains("effects: none; ao,shadows"), "{table}");
    assert!(table.contains("sdf@ao+shadows"), "{table}");
    let cells = names(&both);
    let s = |x: &str| x.to_string();
    // 32-byte records, and 12 × 13 words of map per glyph with the effects.
    assert_eq!(
        cells,
        vec![
            (s("sdf"), s("none"), 32),
            (s("sdf@ao+shadows"), s("ao,shadows"), 32 + 624),
            (s("analytic"), s("none"), 32),
            (s("analytic@ao+shadows"), s("ao,shadows"), 32 + 624),
        ]
    );
    // The effects change what is drawn, not what is covered.
    let covered: Vec<u64> = both["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["covered_px"].as_u64().unwrap())
        .collect();
    assert!(covered[0] > 0 && covered[0] == covered[1], "{covered:?}");
    let (without, table) = run("bench-no-effects", &[]);
    assert_eq!(without["effects"], "none");
    assert!(without.get("effect_reaches").is_none() && without.get("light").is_none());
    assert!(!table.contains("effects"), "{table}");
    assert_eq!(names(&without)[0].1, "none");
    let failing = binary::bin()
        .args([
            "bench",
            "--methods",
            "boxes",
            "--counts",
            "64",
            "--frames",
            "2",
        ])
        .args(["--effects", "ao", "--quiet", "--out"])
        .arg(fresh_output_dir("bench-effects-boxes"))
        .output()
        .unwrap();
    binary::assert_fails_with(&failing, "applies to the sdf and analytic");
}

#[test]
fn poly724_and_sdf_agree_on_coverage() {
    let scene = Scene::from_json(
        r#"{"camera": {"eye": [2, 3, 9], "target": [0, 0, 0]},
            "glyphs": [{"type": "tensor_grid", "count": 27, "seed": 11, "spacing": 1.0}]}"#,
    )
    .unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (200, 200)).unwrap();
    let camera = scene.camera_or_default();
    let sdf = renderer
        .render(Method::Sdf(SdfSettings::default()), &camera)
        .unwrap();
    let poly = renderer.render(Method::Poly(724), &camera).unwrap();
    save_for_inspection(&sdf, "agree_sdf");
    save_for_inspection(&poly, "agree_poly724");
    let a = coverage(&sdf, scene.background);
    let b = coverage(&poly, scene.background);
    let d = compare_masks(&b, &a, 200, 200);
    eprintln!("poly724 vs sdf: IoU {:.4}, {d:?}", d.iou);
    assert!(d.iou >= 0.97, "{d:?}");
    assert_eq!(renderer.built_pipelines().len(), 2);
    drop(renderer);
    assert_clean(&ctx);
}

#[test]
fn frustum_culling_drops_vertices_and_keeps_the_image() {
    // The eye inside a 20³ grid looking outward: most bricks are behind it.
    let json = r#"{"camera": {"eye": [0, 0, 6], "target": [0, 0, 30]},
        "glyphs": [{"type": "tensor_grid", "count": 8000, "seed": 7, "spacing": 1.0}]}"#;
    let scene_path = fresh_output_dir("cull").join("scene.json");
    std::fs::write(&scene_path, json).unwrap();
    let vertices = |extra: &[&str], name: &str| {
        let dir = fresh_output_dir(name);
        let out = binary::bin()
            .args([
                "bench",
                "--methods",
                "sdf,poly100",
                "--frames",
                "3",
                "--warmup-frames",
                "1",
            ])
            .args([
                "--size",
                "120x120",
                "--rounds",
                "1",
                "--quiet",
                "--validation",
                "--scene",
            ])
            .arg(&scene_path)
            .arg("--out")
            .arg(&dir)
            .args(extra)
            .output()
            .unwrap();
        binary::assert_succeeded(&out);
        let s = common::read_json(&dir.join("summary.json"));
        s["cells"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["vertices_per_frame"].as_f64().unwrap())
            .collect::<Vec<f64>>()
    };
    let culled = vertices(&[], "cull-on");
    let all = vertices(&["--no-cull"], "cull-off");
    eprintln!("vertices per frame, culled {culled:?} vs all {all:?}");
    for (c, a) in culled.iter().zip(&all) {
        assert!(
            *c < 0.5 * a,
            "culling should drop most vertices: {c} vs {a}"
        );
    }
    // Same pixels with and without culling.
    let scene = Scene::from_json(json).unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (120, 120)).unwrap();
    let camera = scene.camera_or_default();
    for method in [Method::Sdf(SdfSettings::default()), Method::Poly(100)] {
        renderer.set_culling(Culling::Frustum).unwrap();
        let a = renderer.render(method, &camera).unwrap();
        renderer.set_culling(Culling::None).unwrap();
        let b = renderer.render(method, &camera).unwrap();
        assert!(a.coverage(scene.background).iter().any(|&c| c));
        assert_eq!(a.rgba, b.rgba, "{method}: culling changed the image");
    }
    drop(renderer);
    assert_clean(&ctx);
}

#[test]
fn polyauto_agrees_with_the_exact_coverage() {
    let scene = Scene::from_json(
        r#"{"camera": {"eye": [2, 3, 9], "target": [0, 0, 0]},
            "glyphs": [{"type": "tensor_grid", "count": 27, "seed": 11, "spacing": 1.0}]}"#,
    )
    .unwrap();
    let ctx = context();
    let mut renderer = Renderer::new(&ctx, &scene, (200, 200)).unwrap();
    let camera = scene.camera_or_default();
    let exact = renderer.render(Method::EXACT, &camera).unwrap();
    let auto = renderer.render(Method::PolyAuto, &camera).unwrap();
    let d = compare_masks(
        &coverage(&auto, scene.background),
        &coverage(&exact, scene.background),
        200,
        200,
    );
    eprintln!("polyauto vs analytic: {d:?}");
    assert!(d.iou >= 0.97, "{d:?}");
    drop(renderer);
    assert_clean(&ctx);
}

/// A run whose stderr is a pipe (as in CI) says what it did cell by cell, and accuracy
/// method by method; `--list-devices` lists lavapipe as usable; accuracy.json rows carry the
/// device ids, machine, build and date.
#[test]
fn piped_runs_report_progress_and_provenance() {
    let dir = fresh_output_dir("bench-piped");
    let out = binary::bin()
        .args([
            "bench",
            "--methods",
            "sdf,splat",
            "--counts",
            "8,16",
            "--seconds",
            "0.2",
            "--size",
            "64x64",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = binary::assert_succeeded(&out);
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("bench: "))
        .collect();
    assert_eq!(lines.len(), 4, "one line per cell: {stderr}");
    assert!(
        lines[0].starts_with("bench: sdf × 8: ") && lines[0].contains("FPS"),
        "{stderr}"
    );

    let scene = dir.join("scene.json");
    std::fs::write(
        &scene,
        r#"{"glyphs": [{"type": "ellipsoid", "center": [0, 0, 0], "radii": [1, 0.5, 0.3], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}]}"#,
    )
    .unwrap();
    let out = binary::bin()
        .arg("accuracy")
        .arg(&scene)
        .args([
            "--methods",
            "sdf,analytic",
            "--size",
            "48x48",
            "--timing-frames",
            "2",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = binary::assert_succeeded(&out);
    assert!(
        stderr.contains("accuracy: exact reference of 1 glyphs"),
        "{stderr}"
    );
    assert!(
        stderr.contains("accuracy: [2/2] analytic: IoU "),
        "{stderr}"
    );
    let rows = common::read_json(&dir.join("accuracy.json"));
    let row = &rows.as_array().unwrap()[0];
    assert!(
        row["vendor_id"].is_u64() && row["machine"]["kernel"].is_string(),
        "{row}"
    );
    assert_eq!(row["build"]["profile"], binary::PROFILE);
    assert!(
        row["date"].as_str().is_some_and(|d| d.ends_with('Z')),
        "{row}"
    );
    // With effects, each ao/shadows entry records the settings its maps were built with.
    let out = binary::bin()
        .arg("accuracy")
        .arg(&scene)
        .args([
            "--methods",
            "analytic",
            "--size",
            "48x48",
            "--timing-frames",
            "1",
            "--effects",
            "ao,shadows",
            "--light",
            "0,2,0",
            "--ao-reach",
            "2",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    binary::assert_succeeded(&out);
    let rows = common::read_json(&dir.join("accuracy.json"));
    let effects = rows[0]["effects"].as_array().unwrap();
    let entry = |name: &str| effects.iter().find(|e| e["effect"] == name).unwrap();
    assert_eq!(entry("ao")["reaches"]["ao"], 2.0, "{effects:?}");
    assert_eq!(entry("shadows")["reaches"]["shadow"], 4.0, "{effects:?}");
    assert_eq!(
        entry("shadows")["light"],
        serde_json::json!([0.0, 1.0, 0.0])
    );
    assert!(entry("ao").get("light").is_none(), "{effects:?}");

    let out = binary::bin().arg("--list-devices").output().unwrap();
    binary::assert_succeeded(&out);
    let devices: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let devices = devices.as_array().unwrap();
    assert!(
        devices.iter().any(
            |d| d["name"].as_str().is_some_and(|n| n.contains("llvmpipe"))
                && d["usable"] == true
                && d["vendor_id"].is_u64()
        ),
        "{devices:?}"
    );
}
