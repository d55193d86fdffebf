//! `accuracy` outputs: accuracy.json (a list of rows), accuracy.csv (the same columns) and
//! pareto.svg (coverage error against GPU time, the Pareto front marked).

use std::path::Path;

use plotters::prelude::*;

use super::{AccuracyRow, EffectRow};
use crate::error::{Error, Result};
use crate::files::{write_atomic, write_atomic_with};

/// Writes accuracy.json, accuracy.csv and pareto.svg into `dir` (made if missing), each
/// file atomically.
pub fn write_all(dir: &Path, rows: &[AccuracyRow]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let path = dir.join("accuracy.json");
    let text = serde_json::to_string_pretty(rows)
        .map_err(|e| Error::input(&path, format!("serialising: {e}")))?;
    write_atomic(&path, (text + "\n").as_bytes())?;
    write_csv(&dir.join("accuracy.csv"), rows)?;
    write_pareto(&dir.join("pareto.svg"), rows)
}

const COLUMNS: [&str; 29] = [
    "method",
    "setting",
    "iou",
    "missing_px",
    "extra_px",
    "depth_err_mean",
    "depth_err_max",
    "wrong_surface_px",
    "normal_err_deg_mean",
    "normal_err_deg_p99",
    "steps_mean",
    "steps_max",
    "gpu_ms_p50",
    "nonfinite_px",
    "coverage_err",
    "truth",
    "device",
    // Appended with the effects (empty without `--effects`).
    "ao_err_mean_255",
    "ao_err_p99_255",
    "ao_gpu_ms_p50",
    "shadows_err_mean_255",
    "shadows_err_p99_255",
    "shadows_gpu_ms_p50",
    // Appended with antialiasing (README, "Effects").
    "aa_samples",
    "aa_err_mean_255",
    "aa_err_p99_255",
    "aa_without_mean_255",
    "aa_without_p99_255",
    "aa_gpu_ms_p50",
];

/// A Markdown table of the rows, for the terminal and the README.
pub fn markdown_table(rows: &[AccuracyRow]) -> String {
    let mut s = String::from(
        "| method | IoU | missing / extra px | depth err mean / max (× size) | wrong surface px | normal err mean / p99 (°) | steps mean / max | GPU ms p50 |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {:.5} | {} / {} | {:.1e} / {:.1e} | {} | {:.3} / {:.3} | {:.1} / {} | {} |\n",
            r.method,
            r.iou,
            r.missing_px,
            r.extra_px,
            r.depth_err.mean,
            r.depth_err.max,
            r.wrong_surface_px,
            r.normal_err_deg.mean,
            r.normal_err_deg.p99,
            r.steps.mean,
            r.steps.max,
            r.gpu_ms_p50
                .map(|g| format!("{g:.2}"))
                .unwrap_or_else(|| "–".into()),
        ));
    }
    if rows.iter().any(|r| !r.effects.is_empty()) {
        s.push_str(
            "\n| method | effect | map N / samples | error mean / p99 (1/255) | without it | px | GPU ms p50 without / with | maps ms | maps bytes |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        let ms = |g: Option<f64>| g.map_or("–".to_string(), |g| format!("{g:.2}"));
        for r in rows {
            for e in &r.effects {
                let without = e.err_without_255.map_or("–".to_string(), |w| {
                    format!("{:.2} / {:.2}", w.mean, w.p99)
                });
                s.push_str(&format!(
                    "| {} | {} | {} | {:.2} / {:.2} | {} | {} | {} / {} | {:.0} | {} |\n",
                    r.method,
                    e.effect,
                    e.samples.map_or(
                        match e.map {
                            0 => "–".to_string(),
                            n => n.to_string(),
                        },
                        |n| n.to_string()
                    ),
                    e.err_255.mean,
                    e.err_255.p99,
                    without,
                    e.pixels,
                    ms(r.gpu_ms_p50),
                    ms(e.gpu_ms_p50),
                    e.maps_ms,
                    e.maps_bytes,
                ));
            }
        }
    }
    s
}

fn write_csv(path: &Path, rows: &[AccuracyRow]) -> Result<()> {
    write_atomic_with(path, |out| fill_csv(path, out, rows))
}

fn fill_csv(path: &Path, out: &mut dyn std::io::Write, rows: &[AccuracyRow]) -> Result<()> {
    let err = |e: csv::Error| Error::input(path, e.to_string());
    let mut w = csv::Writer::from_writer(out);
    w.write_record(COLUMNS).map_err(err)?;
    for r in rows {
        w.write_record([
            r.method.clone(),
            r.setting.clone(),
            format!("{:.6}", r.iou),
            r.missing_px.to_string(),
            r.extra_px.to_string(),
            format!("{:.3e}", r.depth_err.mean),
            format!("{:.3e}", r.depth_err.max),
            r.wrong_surface_px.to_string(),
            format!("{:.4}", r.normal_err_deg.mean),
            format!("{:.4}", r.normal_err_deg.p99),
            format!("{:.2}", r.steps.mean),
            format!("{}", r.steps.max),
            r.gpu_ms_p50.map(|g| format!("{g:.3}")).unwrap_or_default(),
            r.nonfinite_px.to_string(),
            format!("{:.3e}", coverage_error(r)),
            r.truth.clone(),
            r.device.clone(),
            effect_cell(r, "ao", |e| format!("{:.3}", e.err_255.mean)),
            effect_cell(r, "ao", |e| format!("{:.3}", e.err_255.p99)),
            effect_cell(r, "ao", |e| {
                e.gpu_ms_p50.map(|g| format!("{g:.3}")).unwrap_or_default()
            }),
            effect_cell(r, "shadows", |e| format!("{:.3}", e.err_255.mean)),
            effect_cell(r, "shadows", |e| format!("{:.3}", e.err_255.p99)),
            effect_cell(r, "shadows", |e| {
                e.gpu_ms_p50.map(|g| format!("{g:.3}")).unwrap_or_default()
            }),
            effect_cell(r, "aa", |e| {
                e.samples.map_or("coverage".to_string(), |n| n.to_string())
            }),
            effect_cell(r, "aa", |e| format!("{:.3}", e.err_255.mean)),
            effect_cell(r, "aa", |e| format!("{:.3}", e.err_255.p99)),
            effect_cell(r, "aa", |e| {
                e.err_without_255
                    .map_or(String::new(), |w| format!("{:.3}", w.mean))
            }),
            effect_cell(r, "aa", |e| {
                e.err_without_255
                    .map_or(String::new(), |w| format!("{:.3}", w.p99))
            }),
            effect_cell(r, "aa", |e| {
                e.gpu_ms_p50.map(|g| format!("{g:.3}")).unwrap_or_default()
            }),
        ])
        .map_err(err)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// One effect's value of a row as text, empty when the row has no such effect (`aa` also
/// finds `aa=coverage`: one antialiasing per run).
fn effect_cell(r: &AccuracyRow, effect: &str, f: impl Fn(&EffectRow) -> String) -> String {
    r.effects
        .iter()
        .find(|e| e.effect == effect || (effect == "aa" && e.effect == "aa=coverage"))
        .map(f)
        .unwrap_or_default()
}

/// The error axis of the Pareto plot: 1 − IoU (what a reader sees first: wrong pixels),
/// floored so that exact methods still show on a log axis.
pub fn coverage_error(r: &AccuracyRow) -> f64 {
    (1.0 - r.iou).max(1e-6)
}

/// Indices of rows on the Pareto front of (gpu ms, coverage error): no other row is at least
/// as fast and at least as accurate, and strictly better in one.
pub fn pareto_front(rows: &[AccuracyRow]) -> Vec<usize> {
    let pts: Vec<Option<(f64, f64)>> = rows
        .iter()
        .map(|r| r.gpu_ms_p50.map(|t| (t, coverage_error(r))))
        .collect();
    (0..rows.len())
        .filter(|&i| {
            let Some((ti, ei)) = pts[i] else { return false };
            !pts.iter().enumerate().any(|(j, p)| {
                j != i && p.is_some_and(|(tj, ej)| tj <= ti && ej <= ei && (tj < ti || ej < ei))
            })
        })
        .collect()
}

fn write_pareto(path: &Path, rows: &[AccuracyRow]) -> Result<()> {
    let mut svg = String::new();
    draw_pareto(path, &mut svg, rows)?;
    write_atomic(path, svg.as_bytes())
}

/// A tick label without trailing zeros: 0.5, 2, 10, 250.
fn short_number(x: f64) -> String {
    let s = format!("{x:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Draws pareto.svg into `svg` (`path` only names it in errors).
fn draw_pareto(path: &Path, svg: &mut String, rows: &[AccuracyRow]) -> Result<()> {
    let err = |e: String| Error::input(path, format!("drawing the plot: {e}"));
    let pts: Vec<(usize, f64, f64)> = rows
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.gpu_ms_p50.map(|t| (i, t.max(1e-3), coverage_error(r))))
        .collect();
    if pts.is_empty() {
        return Err(err("no timed rows".into()));
    }
    let front = pareto_front(rows);
    let (tmin, tmax) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let (emin, emax) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.2), a.1.max(p.2)));
    let whole = SVGBackend::with_string(svg, (1040, 560)).into_drawing_area();
    whole.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    // The plot on the left, the numbered list of methods beside it: no legend over the data.
    let (root, side) = whole.split_horizontally(760);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "glyphmarch accuracy: coverage error against GPU time",
            ("sans-serif", 18),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(
            (tmin * 0.8..tmax * 1.25).log_scale(),
            (emin * 0.5..emax * 2.0).log_scale(),
        )
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("GPU ms per frame (p50)")
        .y_desc("1 − IoU against the exact image")
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&|x| short_number(*x))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let mut line: Vec<(f64, f64)> = front
        .iter()
        .filter_map(|&i| {
            rows[i]
                .gpu_ms_p50
                .map(|t| (t.max(1e-3), coverage_error(&rows[i])))
        })
        .collect();
    line.sort_by(|a, b| a.0.total_cmp(&b.0));
    chart
        .draw_series(LineSeries::new(line, RED.stroke_width(2)))
        .map_err(|e| err(e.to_string()))?;
    // Points, each with its number placed where it overlaps no earlier number (four
    // candidate spots around the point, pixel boxes of the text compared).
    let mut placed: Vec<(i32, i32, i32, i32)> = Vec::new();
    let font = ("sans-serif", 12).into_font();
    for (n, &(i, t, e)) in pts.iter().enumerate() {
        let style = if front.contains(&i) {
            RED.filled()
        } else {
            BLUE.filled()
        };
        chart
            .draw_series(std::iter::once(Circle::new((t, e), 4, style)))
            .map_err(|er| err(er.to_string()))?;
        let label = (n + 1).to_string();
        let (px, py) = chart.backend_coord(&(t, e));
        let (w, h) = (7 * label.len() as i32 + 2, 13);
        let spots = [
            (6, -15),
            (6, 3),
            (-6 - w, -15),
            (-6 - w, 3),
            (6, -28),
            (-6 - w, 16),
        ];
        let overlaps = |x: i32, y: i32| {
            placed
                .iter()
                .any(|&(a, b, c, d)| x < c && a < x + w && y < d && b < y + h)
        };
        let (dx, dy) = spots
            .iter()
            .copied()
            .find(|&(dx, dy)| !overlaps(px + dx, py + dy))
            .unwrap_or(spots[0]);
        placed.push((px + dx, py + dy, px + dx + w, py + dy + h));
        root.draw(&Text::new(label, (px + dx, py + dy), font.clone()))
            .map_err(|er| err(er.to_string()))?;
    }
    // The list: number, method; red = on the Pareto front (the line).
    side.draw(&Text::new(
        "red: on the Pareto front".to_string(),
        (6, 20),
        ("sans-serif", 12).into_font().color(&RED),
    ))
    .map_err(|e| err(e.to_string()))?;
    for (n, &(i, _, _)) in pts.iter().enumerate() {
        let color = if front.contains(&i) { RED } else { BLACK };
        side.draw(&Text::new(
            format!("{:>2}  {}", n + 1, rows[i].method),
            (6, 42 + 16 * n as i32),
            ("sans-serif", 12).into_font().color(&color),
        ))
        .map_err(|e| err(e.to_string()))?;
    }
    whole.present().map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accuracy::{MeanMax, MeanP99};

    fn row(method: &str, gpu: f64, iou: f64) -> AccuracyRow {
        let z = MeanMax {
            mean: 0.0,
            max: 0.0,
        };
        AccuracyRow {
            method: method.into(),
            setting: String::new(),
            iou,
            missing_px: 0,
            extra_px: 0,
            depth_err: z,
            wrong_surface_px: 0,
            normal_err_deg: MeanP99 {
                mean: 0.0,
                p99: 0.0,
            },
            steps: z,
            gpu_ms_p50: Some(gpu),
            nonfinite_px: 0,
            truth: "cpu-f64".into(),
            device: String::new(),
            provenance: Default::default(),
            effects: Vec::new(),
        }
    }

    #[test]
    fn effect_columns_are_appended_and_filled_per_effect() {
        let mut r = row("sdf", 2.0, 1.0);
        r.effects.push(crate::accuracy::EffectRow {
            effect: "shadows".into(),
            map: 12,
            samples: None,
            err_255: MeanP99 {
                mean: 0.5,
                p99: 4.0,
            },
            err_without_255: None,
            pixels: 10,
            gpu_ms_p50: Some(2.5),
            maps_ms: 1.0,
            maps_bytes: 100,
            reaches: None,
            light: None,
        });
        let mut out = Vec::new();
        fill_csv(
            Path::new("x.csv"),
            &mut out,
            &[r.clone(), row("poly100", 1.0, 0.9)],
        )
        .unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
        assert_eq!(lines[0].len(), COLUMNS.len());
        // The columns before the effects keep their places (scripts read them by position).
        assert_eq!(lines[0][..17].last(), Some(&"device"));
        let col = |name: &str| lines[0].iter().position(|c| *c == name).unwrap();
        assert_eq!(lines[1][col("shadows_err_mean_255")], "0.500");
        assert_eq!(lines[1][col("shadows_gpu_ms_p50")], "2.500");
        assert_eq!(lines[1][col("ao_err_mean_255")], "");
        assert_eq!(lines[2][col("shadows_err_mean_255")], "");
        let table = markdown_table(&[r]);
        assert!(
            table.contains("| sdf | shadows | 12 | 0.50 / 4.00 | – | 10 | 2.00 / 2.50 |"),
            "{table}"
        );
    }

    /// `(x, y, text)` of every `<text>` element plotters wrote.
    fn texts(svg: &str) -> Vec<(i32, i32, String)> {
        svg.split("<text ")
            .skip(1)
            .filter_map(|t| {
                let attr = |name: &str| {
                    let start = t.find(&format!("{name}=\""))? + name.len() + 2;
                    t[start..].split('"').next()?.parse::<f64>().ok()
                };
                let body = t.split_once('>')?.1.split('<').next()?.trim().to_string();
                Some((attr("x")? as i32, attr("y")? as i32, body))
            })
            .collect()
    }

    #[test]
    fn pareto_numbers_never_overprint_and_the_list_stays_beside_the_plot() {
        // Six methods at exactly the same point (exact methods all land on the floor of the
        // error axis at nearly the same time), and two elsewhere.
        let mut rows: Vec<AccuracyRow> = (0..6)
            .map(|k| row(&format!("exact{k}"), 3.0, 1.0))
            .collect();
        rows.push(row("poly100", 30.0, 0.99));
        rows.push(row("sdf:eps=1e-2", 2.0, 0.995));
        let mut svg = String::new();
        draw_pareto(Path::new("pareto.svg"), &mut svg, &rows).unwrap();
        let all = texts(&svg);
        let numbers: Vec<&(i32, i32, String)> = all
            .iter()
            .filter(|t| t.2.parse::<usize>().is_ok_and(|n| (1..=8).contains(&n)) && t.0 < 760)
            .collect();
        assert_eq!(numbers.len(), 8, "{all:?}");
        for (i, a) in numbers.iter().enumerate() {
            for b in &numbers[i + 1..] {
                let apart = (a.0 - b.0).abs() >= 9 || (a.1 - b.1).abs() >= 13;
                assert!(apart, "labels {a:?} and {b:?} overprint");
            }
        }
        for r in &rows {
            let listed = all.iter().find(|t| t.2.ends_with(&r.method)).unwrap();
            assert!(listed.0 >= 760, "{} listed inside the plot", r.method);
        }
    }
}
