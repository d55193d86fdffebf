//! Bench outputs (README, "bench outputs"): summary.json, frames.csv, table.md, fps.svg.

use std::collections::BTreeSet;
use std::path::Path;

use plotters::prelude::*;

use super::runner::{BenchSummary, FrameSample};
use crate::error::{Error, Result};
use crate::files::{write_atomic, write_atomic_with};

/// Writes summary.json, frames.csv, table.md and fps.svg into `dir` (made if missing),
/// each file atomically.
pub fn write_all(dir: &Path, summary: &BenchSummary, frames: &[FrameSample]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_json(&dir.join("summary.json"), summary)?;
    write_csv(&dir.join("frames.csv"), summary, frames)?;
    let table = markdown_table(summary);
    write_atomic(&dir.join("table.md"), table.as_bytes())?;
    write_plot(&dir.join("fps.svg"), summary, frames)
}

/// The perf gate's result against a stored baseline: compare.json.
pub fn write_comparison(dir: &Path, comparison: &super::compare::Comparison) -> Result<()> {
    write_named_comparison(dir, "compare.json", comparison)
}

/// A gate result under another name (ab.json for an A/B sitting).
pub fn write_named_comparison(
    dir: &Path,
    name: &str,
    comparison: &super::compare::Comparison,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let path = dir.join(name);
    let text = serde_json::to_string_pretty(comparison)
        .map_err(|e| Error::input(&path, format!("serialising: {e}")))?;
    write_atomic(&path, (text + "\n").as_bytes())
}

fn write_json(path: &Path, summary: &BenchSummary) -> Result<()> {
    let text = serde_json::to_string_pretty(summary)
        .map_err(|e| Error::input(path, format!("serialising: {e}")))?;
    write_atomic(path, (text + "\n").as_bytes())
}

/// One row per frame; the last column repeats the frame's cell's `instructions_per_frame`
/// (callgrind counts whole slices of frames, not single frames; empty when not counted).
fn write_csv(path: &Path, summary: &BenchSummary, frames: &[FrameSample]) -> Result<()> {
    write_atomic_with(path, |out| fill_csv(path, out, summary, frames))
}

fn fill_csv(
    path: &Path,
    out: &mut dyn std::io::Write,
    summary: &BenchSummary,
    frames: &[FrameSample],
) -> Result<()> {
    let mut w = csv::Writer::from_writer(out);
    let opt = |v: Option<u64>| v.map(|x| x.to_string()).unwrap_or_default();
    w.write_record([
        "method",
        "count",
        "frame",
        "cpu_ms",
        "gpu_ms",
        "fragments",
        "vertices",
        "clipping_primitives",
        "instructions_per_frame",
    ])
    .map_err(|e| Error::input(path, e.to_string()))?;
    for f in frames {
        w.write_record([
            f.method.clone(),
            f.count.to_string(),
            f.frame.to_string(),
            match f.cpu_ms.is_finite() {
                true => format!("{:.4}", f.cpu_ms),
                false => String::new(),
            },
            f.gpu_ms.map(|g| format!("{g:.4}")).unwrap_or_default(),
            opt(f.fragments),
            opt(f.vertices),
            opt(f.clipping_primitives),
            summary
                .cells
                .iter()
                .find(|c| c.method == f.method && c.count == f.count)
                .and_then(|c| c.instructions_per_frame)
                .map(|i| format!("{i:.0}"))
                .unwrap_or_default(),
        ])
        .map_err(|e| Error::input(path, e.to_string()))?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// The paper's Table 1: rows = glyph counts, columns = methods, mean FPS with GPU ms p50/p95.
pub fn markdown_table(summary: &BenchSummary) -> String {
    // A --frames run times a fixed number of frames, not seconds.
    let per_cell = match summary.frames_per_cell {
        Some(n) => format!("{n} frames per cell"),
        None => format!("{} s per cell", summary.seconds_per_cell),
    };
    // Said only when it is not the paper's (perspective) camera.
    let projection = match summary.projection.as_str() {
        "perspective" => String::new(),
        p => format!(", {p} camera"),
    };
    let projection = match summary.effects.as_str() {
        "none" => projection,
        e => format!("{projection}, effects: {e}"),
    };
    let mut s = format!(
        "Mean FPS (GPU ms p50 / p95) — {} ({}, {}), {}×{}, {per_cell}{projection}\n\n",
        summary.device.name,
        summary.device.kind,
        summary.device.driver,
        summary.size[0],
        summary.size[1],
    );
    s.push_str(&grid(summary, |c| match &c.gpu_ms {
        Some(g) => format!("{:.1} ({:.1} / {:.1})", c.fps, g.p50, g.p95),
        None => format!("{:.1}", c.fps),
    }));
    // Where the time goes: shaded fragment invocations (lavapipe counts 4×4 stamps × 16) per
    // frame against the pixels the glyphs cover, and the vertex invocations.
    if summary
        .cells
        .iter()
        .any(|c| c.fragments_per_frame.is_some() || c.covered_px.is_some())
    {
        s.push_str(
            "\nPer frame: fragment invocations / covered pixels (first view) / vertex invocations\n\n",
        );
        let num = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.0}"));
        s.push_str(&grid(summary, |c| {
            format!(
                "{} / {} / {}",
                num(c.fragments_per_frame),
                num(c.covered_px.map(|p| p as f64)),
                num(c.vertices_per_frame)
            )
        }));
    }
    // The spread behind the medians: per-frame GPU and CPU times.
    let spread = |t: &Option<super::stats::Summary>| match t {
        Some(t) => {
            let ci = t
                .ci95
                .map_or("–".to_string(), |[lo, hi]| format!("{lo:.2}–{hi:.2}"));
            format!(
                "{:.2} ± {:.2} ({:.2}–{:.2}), CI95 {ci}",
                t.mean, t.std, t.min, t.max
            )
        }
        None => "–".to_string(),
    };
    for (what, pick) in [
        (
            "GPU",
            (|c: &super::runner::CellResult| c.gpu_ms) as fn(&_) -> _,
        ),
        ("CPU frame period", |c: &super::runner::CellResult| c.cpu_ms),
    ] {
        if summary.cells.iter().any(|c| pick(c).is_some()) {
            s.push_str(&format!(
                "\n{what} ms per frame: mean ± std (min–max), 95 % CI of the mean\n\n"
            ));
            s.push_str(&grid(summary, |c| spread(&pick(c))));
        }
    }
    s
}

/// A Markdown table, rows glyph counts, columns methods (in run order), `cell` in each.
fn grid(summary: &BenchSummary, cell: impl Fn(&super::runner::CellResult) -> String) -> String {
    let methods = ordered_methods(summary);
    let counts: BTreeSet<usize> = summary.cells.iter().map(|c| c.count).collect();
    let mut s = String::from("| glyphs |");
    for m in &methods {
        s.push_str(&format!(" {m} |"));
    }
    s.push_str("\n|---:|");
    for _ in &methods {
        s.push_str("---:|");
    }
    s.push('\n');
    for n in counts {
        s.push_str(&format!("| {n} |"));
        for m in &methods {
            match summary
                .cells
                .iter()
                .find(|c| c.count == n && &c.method == m)
            {
                Some(c) => s.push_str(&format!(" {} |", cell(c))),
                None => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    s
}

fn ordered_methods(summary: &BenchSummary) -> Vec<String> {
    let mut methods: Vec<String> = Vec::new();
    for c in &summary.cells {
        if !methods.contains(&c.method) {
            methods.push(c.method.clone());
        }
    }
    methods
}

/// FPS against glyph count, log–log, one line per method.
fn write_plot(path: &Path, summary: &BenchSummary, frames: &[FrameSample]) -> Result<()> {
    let mut svg = String::new();
    draw_plot(path, &mut svg, summary, frames)?;
    write_atomic(path, svg.as_bytes())
}

/// The FPS of a cell's per-frame CPU periods at their 95th and 5th percentiles (the slow and
/// the fast end of its frames): the plot's error bar. `None` without two periods.
fn fps_spread(frames: &[FrameSample], method: &str, count: usize) -> Option<(f64, f64)> {
    let mut periods: Vec<f64> = frames
        .iter()
        .filter(|f| f.method == method && f.count == count && f.cpu_ms.is_finite())
        .map(|f| f.cpu_ms)
        .filter(|&p| p > 0.0)
        .collect();
    if periods.len() < 2 {
        return None;
    }
    periods.sort_by(f64::total_cmp);
    let at = |q| super::stats::percentile(&periods, q);
    Some((1e3 / at(95.0), 1e3 / at(5.0)))
}

/// Draws fps.svg into `svg` (`path` only names it in errors): FPS against glyph count, one
/// line per method, each point with a bar over its frames' 5th–95th percentile periods; the
/// legend beside the plot, clear of the data.
fn draw_plot(
    path: &Path,
    svg: &mut String,
    summary: &BenchSummary,
    frames: &[FrameSample],
) -> Result<()> {
    let err = |e: String| Error::input(path, format!("drawing the plot: {e}"));
    let methods = ordered_methods(summary);
    let pts: Vec<(f64, f64)> = summary
        .cells
        .iter()
        .filter(|c| c.fps > 0.0)
        .map(|c| (c.count as f64, c.fps))
        .collect();
    if pts.is_empty() {
        return Err(err("no cells with frames".into()));
    }
    let (xmin, xmax) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let bars: Vec<(f64, f64, f64)> = summary
        .cells
        .iter()
        .filter_map(|c| {
            fps_spread(frames, &c.method, c.count).map(|(lo, hi)| (c.count as f64, lo, hi))
        })
        .collect();
    let (ymin, ymax) = pts
        .iter()
        .map(|p| (p.1, p.1))
        .chain(bars.iter().map(|b| (b.1, b.2)))
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.1)));
    let whole = SVGBackend::with_string(svg, (860, 480)).into_drawing_area();
    whole.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (root, side) = whole.split_horizontally(700);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "glyphmarch bench — {} — {}×{}",
                summary.device.name, summary.size[0], summary.size[1]
            ),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(
            (xmin * 0.8..xmax * 1.25).log_scale(),
            (ymin * 0.7..ymax * 1.4).log_scale(),
        )
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("glyphs")
        .y_desc("frames per second")
        .draw()
        .map_err(|e| err(e.to_string()))?;
    for (i, m) in methods.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let mut line: Vec<(f64, f64)> = summary
            .cells
            .iter()
            .filter(|c| &c.method == m && c.fps > 0.0)
            .map(|c| (c.count as f64, c.fps))
            .collect();
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(m.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(line.into_iter().map(|p| Circle::new(p, 3, color.filled())))
            .map_err(|e| err(e.to_string()))?;
        // Error bars: the frames' spread, with caps.
        for c in summary.cells.iter().filter(|c| &c.method == m) {
            if let Some((lo, hi)) = fps_spread(frames, &c.method, c.count) {
                let x = c.count as f64;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, lo), (x, hi)],
                        color.stroke_width(1),
                    )))
                    .map_err(|e| err(e.to_string()))?;
                let cap = |y: f64| {
                    PathElement::new(vec![(x * 0.97, y), (x / 0.97, y)], color.stroke_width(1))
                };
                chart
                    .draw_series([cap(lo), cap(hi)])
                    .map_err(|e| err(e.to_string()))?;
            }
        }
    }
    draw_side_legend(
        &side,
        &methods,
        "bars: 5th–95th percentile\nof the frames' periods",
    )
    .map_err(err)?;
    whole.present().map_err(|e| err(e.to_string()))
}

/// The methods' colours and names in the panel beside the plot, then `note`.
fn draw_side_legend(
    side: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    methods: &[String],
    note: &str,
) -> std::result::Result<(), String> {
    let font = ("sans-serif", 13).into_font();
    for (i, m) in methods.iter().enumerate() {
        let y = 40 + 20 * i as i32;
        let color = Palette99::pick(i).to_rgba();
        side.draw(&PathElement::new(
            vec![(6, y), (30, y)],
            color.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?;
        side.draw(&Text::new(m.clone(), (36, y - 7), font.clone()))
            .map_err(|e| e.to_string())?;
    }
    let y0 = 50 + 20 * methods.len() as i32;
    for (k, line) in note.lines().enumerate() {
        side.draw(&Text::new(
            line.to_string(),
            (6, y0 + 16 * k as i32),
            ("sans-serif", 11).into_font(),
        ))
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}
