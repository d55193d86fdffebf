//! The perf-regression gate, tested without relying on the machine's speed.
//!
//! - Exact signals (counters, instructions per frame) trip on doctored baselines and pass
//!   against themselves; instruction counts repeat between runs.
//! - Timing trips on a known slowdown that is large against any noise: a cell compared with a
//!   reference whose timings are those of a method measured ~3× faster in the same run (or the
//!   same sitting, for A/B), with a tolerance far below that factor. A machine twice as fast or
//!   slow, or one with a busy core, slows both sides alike.
//!
//! Exit status 3 means "regression".

#[path = "common/binary.rs"]
mod binary;
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use binary::{bin, output_text, BIN};
use common::{fresh_output_dir, read_json};

/// A bench whose sdf cells cost a few ms per frame at 160×160 (stable medians).
const BENCH: [&str; 12] = [
    "--methods",
    "boxes,sdf",
    "--counts",
    "400",
    "--frames",
    "20",
    "--size",
    "160x160",
    "--warmup-frames",
    "2",
    "--rounds",
    "1",
];

fn bench(out: &Path, extra: &[&str]) -> Output {
    bin()
        .arg("bench")
        .args(BENCH)
        .args(["--quiet", "--validation", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn write_json(path: &Path, v: &serde_json::Value) {
    std::fs::write(path, serde_json::to_string_pretty(v).unwrap()).unwrap();
}

fn cell<'a>(v: &'a mut serde_json::Value, method: &str) -> &'a mut serde_json::Value {
    v["cells"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|c| c["method"] == method)
        .unwrap()
}

/// `glyphmarch compare --baseline B CURRENT…`: exit code, output, compare.json.
fn compare(baseline: &Path, current: &[&Path], extra: &[&str]) -> (i32, String, serde_json::Value) {
    let out_dir = baseline.with_extension("cmp");
    let out = bin()
        .arg("compare")
        .arg("--baseline")
        .arg(baseline)
        .args(current)
        .args(extra)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    let cmp = std::fs::read_to_string(out_dir.join("compare.json"))
        .map(|t| serde_json::from_str(&t).unwrap())
        .unwrap_or(serde_json::Value::Null);
    (out.status.code().unwrap_or(-1), output_text(&out), cmp)
}

#[test]
fn stored_baselines_counters_and_a_known_slowdown() {
    let d = fresh_output_dir("gate/stored");
    let out = bench(&d.join("run"), &[]);
    assert!(out.status.success(), "{}", output_text(&out));
    let run = d.join("run/summary.json");
    let summary = read_json(&run);
    assert!(
        summary["build"]["commit"].is_string(),
        "build.commit in {summary}"
    );

    // Against itself: counters equal, every timing ratio exactly 1.
    let (code, out, cmp) = compare(&run, &[&run], &["--tolerance", "15%"]);
    assert_eq!(code, 0, "{out}");
    assert_eq!(cmp["regressions"], 0);
    for c in cmp["cells"].as_array().unwrap() {
        assert_eq!(c["fragments"], c["baseline_fragments"]);
        assert_eq!(c["ratio_median"], 1.0, "{c}");
    }

    // A known slowdown: the baseline's sdf timings are this run's divided by 3 (every
    // statistic), so the run is 3× slower than it; tolerance 15 %. Made from the run itself,
    // not from another method's timings, so no machine speed or load can change the verdict.
    let mut v = summary.clone();
    let third = |x: &serde_json::Value| serde_json::json!(x.as_f64().unwrap() / 3.0);
    let gpu = &mut cell(&mut v, "sdf")["gpu_ms"];
    for (_, stat) in gpu.as_object_mut().unwrap().iter_mut() {
        *stat = match stat.as_array() {
            Some(bounds) => serde_json::Value::Array(bounds.iter().map(third).collect()),
            None => third(stat),
        };
    }
    let faster = d.join("faster.json");
    write_json(&faster, &v);
    let (code, out, cmp) = compare(&faster, &[&run], &["--tolerance", "15%"]);
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("slower"), "{out}");
    assert_eq!(cmp["regressions"], 1);

    // Fewer fragments in the baseline: the current build does more work (exact counters).
    let mut v = summary.clone();
    let f = cell(&mut v, "sdf")["fragments_per_frame"].as_f64().unwrap();
    cell(&mut v, "sdf")["fragments_per_frame"] = serde_json::json!(f * 0.99);
    let fewer = d.join("fewer.json");
    write_json(&fewer, &v);
    let (code, out, _) = compare(&fewer, &[&run], &[]);
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("more-work"), "{out}");

    // Baselines that cannot gate anything are refused, naming the field.
    let mut v = summary.clone();
    v["cells"] = serde_json::json!([]);
    let empty = d.join("empty.json");
    write_json(&empty, &v);
    let (code, out, _) = compare(&empty, &[&run], &[]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("no cells"), "{out}");
    for (name, bad) in [("zero", 0.0), ("negative", -2.5)] {
        let mut v = summary.clone();
        cell(&mut v, "sdf")["gpu_ms"]["p50"] = serde_json::json!(bad);
        let path = d.join(format!("{name}.json"));
        write_json(&path, &v);
        let (code, out, _) = compare(&path, &[&run], &[]);
        assert_eq!(code, 1, "{name}: {out}");
        assert!(out.contains("gpu_ms.p50"), "{name}: {out}");
    }
    let mut v = summary.clone();
    cell(&mut v, "sdf")["instructions_per_frame"] = serde_json::json!(-1.0);
    let path = d.join("negative-instructions.json");
    write_json(&path, &v);
    let (code, out, _) = compare(&path, &[&run], &[]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("instructions_per_frame"), "{out}");

    // A baseline of another size is not comparable.
    let mut v = summary.clone();
    v["size"] = serde_json::json!([40, 40]);
    let other = d.join("other-size.json");
    write_json(&other, &v);
    let (code, out, _) = compare(&other, &[&run], &[]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("not comparable") && out.contains("size"),
        "{out}"
    );

    // bench --compare runs the current build and gates it the same way.
    let out = bench(
        &d.join("gate"),
        &["--compare", fewer.to_str().unwrap(), "--repeats", "2"],
    );
    assert_eq!(out.status.code(), Some(3), "{}", output_text(&out));
    assert!(
        output_text(&out).contains("more-work"),
        "{}",
        output_text(&out)
    );
}

fn valgrind_available() -> bool {
    let ok = Command::new("valgrind")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var("CI").is_err(),
            "valgrind is missing (bash .ci/setup installs it)"
        );
        eprintln!("NOT RUN: valgrind is not installed (bash .ci/setup installs it)");
    }
    ok
}

/// A tiny bench counted under callgrind.
fn counted(out: &Path) -> serde_json::Value {
    let o = bin()
        .args([
            "bench",
            "--methods",
            "boxes,sdf",
            "--counts",
            "50",
            "--frames",
            "4",
            "--size",
            "64x64",
            "--warmup-frames",
            "1",
            "--rounds",
            "2",
            "--quiet",
            "--count-instructions",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", output_text(&o));
    read_json(&out.join("summary.json"))
}

#[test]
fn instructions_repeat_and_gate_exactly() {
    if !valgrind_available() {
        return;
    }
    let d = fresh_output_dir("gate/instructions");
    let mut first = counted(&d.join("first"));
    let second = counted(&d.join("second"));
    let ipf = |v: &serde_json::Value, m: &str| {
        v["cells"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["method"] == m)
            .unwrap()["instructions_per_frame"]
            .as_f64()
            .unwrap()
    };
    for m in ["boxes", "sdf"] {
        let (a, b) = (ipf(&first, m), ipf(&second, m));
        assert!(a > 0.0);
        // Repeatable within the 3 % the perf gate allows (.ci/perf-gate): the count is a
        // property of the build, not of the moment. Counted runs keep one frame in flight, so
        // the threads' interleaving under Valgrind moves few of Mesa's lock slow paths in and
        // out of the count; with one core busy (`yes > /dev/null`) these tiny 64×64 frames
        // still spread 1.1 % (879,134 … 888,868 per frame for boxes over six counts, at this
        // commit and at f5e031d alike), hence 3 %, not 1 %.
        assert!(
            (a - b).abs() <= 3e-2 * a,
            "{m}: {a} vs {b} instructions per frame"
        );
    }
    assert!(ipf(&first, "sdf") > ipf(&first, "boxes"));
    assert!(first["instructions_environment"]["cpu_model"].is_string());
    let csv = std::fs::read_to_string(d.join("first/frames.csv")).unwrap();
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .ends_with(",instructions_per_frame"));
    let row = csv.lines().nth(1).unwrap();
    assert!(!row.ends_with(','), "a counted run fills the column: {row}");

    let a = d.join("first/summary.json");
    let b = d.join("second/summary.json");
    let (code, out, cmp) = compare(
        &a,
        &[&b],
        &["--tolerance", "900%", "--instructions-tolerance", "3%"],
    );
    assert_eq!(code, 0, "{out}");
    assert!(cmp["instructions_skipped"].is_null(), "{cmp}");

    // 5 % more instructions than a doctored copy of the same run: a regression at 1 %,
    // whatever the timing.
    let sdf = cell(&mut first, "sdf");
    let i = sdf["instructions_per_frame"].as_f64().unwrap();
    sdf["instructions_per_frame"] = serde_json::json!(i / 1.05);
    let fewer = d.join("fewer-instructions.json");
    write_json(&fewer, &first);
    let (code, out, cmp) = compare(&fewer, &[&a], &["--tolerance", "900%"]);
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("instructions +5."), "{out}");
    assert_eq!(cmp["regressions"], 1);

    // Counted on another CPU: not compared, and saying why.
    first["instructions_environment"]["cpu_model"] = serde_json::json!("Some Other CPU");
    let elsewhere = d.join("elsewhere.json");
    write_json(&elsewhere, &first);
    let (code, out, cmp) = compare(&elsewhere, &[&a], &["--tolerance", "900%"]);
    assert_eq!(code, 0, "{out}");
    let why = cmp["instructions_skipped"].as_str().unwrap();
    assert!(why.contains("Some Other CPU"), "{why}");
}

/// A reference that does exactly the same work (this binary, the same arguments) and reports
/// it 3× faster: its summary's GPU times (statistics and the CI's bounds) divided by 3 (awk, on
/// the pretty-printed JSON). The
/// counters stay equal by construction, on any driver, so the gate can only trip on timing.
fn fast_reference(d: &Path) -> PathBuf {
    let script = d.join("fast-reference.sh");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\nset -e\nout=$(printf '%s\\n' \"$@\" | sed -n '/^--out$/{{n;p}}')\n\
             {} \"$@\"\n\
             awk '/\"gpu_ms\": {{/ {{ g = 1; print; next }}\n\
                  g && /\\[/ {{ arr = 1; print; next }}\n\
                  arr && /\\]/ {{ arr = 0; print; next }}\n\
                  arr {{ match($0, /^ */); ind = substr($0, 1, RLENGTH); v = substr($0, RLENGTH + 1);\n\
                        c = \"\"; if (v ~ /,$/) {{ c = \",\"; sub(/,$/, \"\", v) }}\n\
                        printf \"%s%.9g%s\\n\", ind, v / 3, c; next }}\n\
                  g && /}}/ {{ g = 0 }}\n\
                  g && /\":/ {{ split($0, a, \": \"); v = a[2]; c = \"\";\n\
                               if (v ~ /,$/) {{ c = \",\"; sub(/,$/, \"\", v) }}\n\
                               printf \"%s: %.9g%s\\n\", a[1], v / 3, c; next }}\n\
                  {{ print }}' \"$out/summary.json\" > \"$out/summary.scaled\"\n\
             mv \"$out/summary.scaled\" \"$out/summary.json\"\n",
            BIN
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    script
}

fn ab(out: &Path, other: &Path, methods: &str, tolerance: &str) -> (Output, serde_json::Value) {
    let o = bin()
        .args([
            "bench",
            "--methods",
            methods,
            "--counts",
            "400",
            "--frames",
            "20",
            "--size",
            "160x160",
            "--warmup-frames",
            "2",
            "--rounds",
            "1",
            "--quiet",
            "--repeats",
            "4",
            "--tolerance",
            tolerance,
            "--ab",
        ])
        .arg(other)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    let ab = std::fs::read_to_string(out.join("ab.json"))
        .map(|t| serde_json::from_str(&t).unwrap())
        .unwrap_or(serde_json::Value::Null);
    (o, ab)
}

#[test]
fn ab_passes_an_identical_build_and_trips_on_a_slow_one() {
    let d = fresh_output_dir("gate/ab");
    // The same build on both sides: counters equal, no regression (tolerance 50 %: only a
    // slowdown far beyond noise could trip it, and the order alternates every round).
    let (o, rep) = ab(&d.join("same"), Path::new(BIN), "boxes,sdf", "50%");
    assert_eq!(o.status.code(), Some(0), "{}", output_text(&o));
    assert_eq!(rep["kind"], "A/B");
    assert_eq!(rep["runs"], 4);
    for c in rep["cells"].as_array().unwrap() {
        assert_eq!(c["fragments"], c["baseline_fragments"], "{c}");
        assert!(c["ratio_ci"].is_array(), "{c}");
    }
    assert!(d.join("same/summary.json").exists() && d.join("same/frames.csv").exists());

    // Against a reference that reports the same work 3× faster: trips by timing alone.
    let fast = fast_reference(&d);
    let (o, rep) = ab(&d.join("slow"), &fast, "sdf", "50%");
    assert_eq!(o.status.code(), Some(3), "{}", output_text(&o));
    let c = &rep["cells"][0];
    assert_eq!(c["fragments"], c["baseline_fragments"], "{c}");
    assert_eq!(c["vertices"], c["baseline_vertices"], "{c}");
    assert!(c["verdict"].as_str().unwrap().starts_with("slower"), "{c}");

    // A reference that is not a glyphmarch bench fails clearly.
    let (o, _) = ab(&d.join("missing"), &d.join("no-such-binary"), "sdf", "50%");
    assert_eq!(o.status.code(), Some(1));
    assert!(
        output_text(&o).contains("no such program"),
        "{}",
        output_text(&o)
    );
}
