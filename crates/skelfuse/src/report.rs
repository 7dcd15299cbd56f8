//! `skelfuse report`: what a directory of runs shows. Writes into OUT
//!
//! - `table.md`, `table.json`: best test mAcc (top-1), median, min, max, runs, diverged per setup;
//! - `runs.json`: every run's model, fusion, input, max LR, seed, status, best epoch, val and test
//!   results;
//! - `boxplot.svg|png`: test mAcc of every run, one box per model and fusion variant, grouped by
//!   input (the views encoded), as the paper's Figures 4 and 5;
//! - `curves-<setup>.svg|png`: training loss and validation mAcc per epoch of every run of a setup;
//! - `confusion-<setup>.svg|png`: test confusion matrix of the best run of a setup (rows: true
//!   class, colour: share of the row, numbers: counts);
//! - `index.html`: all of it on one page.
//!
//! Plots are drawn as SVG with plotters and rendered to PNG with resvg; PNG text needs a system
//! TrueType font (DejaVu Sans, Liberation Sans, Noto Sans, ... as Debian's fonts-dejavu-core).

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use skelfuse_nn::train::sweep::{best_run, by_setup, table, table_markdown, RunSummary, SetupRow, TABLE_HEADERS};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

const FONT: &str = "sans-serif";
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn pe<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing a plot: {e:?}")
}

/// The files a report wrote, relative to its directory.
#[derive(Debug, Default)]
pub struct ReportFiles {
    pub files: Vec<String>,
    /// Whether PNG text could be drawn (a system font was found).
    pub font: bool,
}

/// Every run's recipe and outcome (`runs.json`): the raw numbers behind the table.
fn run_records(runs: &[RunSummary]) -> Vec<serde_json::Value> {
    runs.iter()
        .map(|r| {
            serde_json::json!({
                "run": r.dir.file_name().map(|n| n.to_string_lossy().into_owned()),
                "setup": r.setup, "model": r.model, "fusion": r.fusion, "input": r.input,
                "max_lr": r.max_lr, "seed": r.seed,
                "status": r.results.status, "best_epoch": r.results.best_epoch, "epochs_done": r.results.epochs_done,
                "val": r.results.val, "test": r.results.test,
            })
        })
        .collect()
}

/// Writes the whole report of `runs` (read from `runs_dir`) into `out`, with a section for the
/// `skelfuse segment` outputs `segments` (their metrics and timelines).
pub fn write_report(runs: &[RunSummary], source: &str, out: &Path, segments: &[PathBuf]) -> Result<ReportFiles> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let rows = table(runs);
    let mut files = ReportFiles { font: fonts().1, ..Default::default() };
    let mut put = |name: &str, bytes: &[u8]| -> Result<()> {
        crate::cmd::write_atomic(&out.join(name), bytes)?;
        files.files.push(name.to_string());
        Ok(())
    };
    let md = format!(
        "# {} runs from {}\n\nTest mAcc in percent, top-1 in parentheses; best, median, min and max over the runs of each setup.\n\n{}",
        runs.len(),
        source,
        table_markdown(&rows)
    );
    put("table.md", md.as_bytes())?;
    put("table.json", serde_json::to_string_pretty(&rows)?.as_bytes())?;
    put("runs.json", serde_json::to_string_pretty(&run_records(runs))?.as_bytes())?;

    let svg = boxplot_svg(runs)?;
    put("boxplot.svg", svg.as_bytes())?;
    put("boxplot.png", &svg_to_png(&svg)?)?;
    let groups = by_setup(runs);
    let mut sections = Vec::new();
    for (setup, rs) in &groups {
        let slug = slug(setup);
        let curves = format!("curves-{slug}");
        let svg = curves_svg(setup, rs)?;
        put(&format!("{curves}.svg"), svg.as_bytes())?;
        put(&format!("{curves}.png"), &svg_to_png(&svg)?)?;
        let mut confusion = None;
        if let Some(best) = best_run(rs) {
            if let Some(m) = best.results.test.as_ref().and_then(|t| t.confusion.as_ref()) {
                let name = format!("confusion-{slug}");
                let svg = confusion_svg(&format!("{setup}: {}", run_name(best)), m, &best.results.classes)?;
                put(&format!("{name}.svg"), svg.as_bytes())?;
                put(&format!("{name}.png"), &svg_to_png(&svg)?)?;
                confusion = Some((name, run_name(best)));
            }
        }
        sections.push(((*setup).to_string(), curves, confusion));
    }
    let mut html = index_html(runs, source, &rows, &sections);
    if !segments.is_empty() {
        let section = segmentation_section(segments, &mut put)?;
        let at = html.rfind("<script>").expect("the page ends in its script");
        html.insert_str(at, &section);
    }
    put("index.html", html.as_bytes())?;
    Ok(files)
}

/// The metrics table and the timelines of `skelfuse segment` output folders; their timeline
/// PNGs are copied into the report as `segments-<k>-<recording>.png`.
fn segmentation_section(dirs: &[PathBuf], put: &mut dyn FnMut(&str, &[u8]) -> Result<()>) -> Result<String> {
    let mut h = String::from(
        "<h2>Segmentation</h2>\n<table id=\"segmentation\"><tr><th>output</th><th>run</th><th>split</th><th>mode</th><th>frames</th><th>MoF</th><th>edit</th><th>F1@10</th><th>F1@25</th><th>F1@50</th><th>delay (frames, mean)</th></tr>\n",
    );
    let mut figures = String::new();
    for (k, dir) in dirs.iter().enumerate() {
        let path = dir.join("metrics.json");
        let text = std::fs::read_to_string(&path).with_context(|| format!("{}: not a `skelfuse segment` output (no metrics.json)", dir.display()))?;
        let m: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))?;
        let num = |key: &str| m[key].as_f64().map_or("-".to_string(), |v| format!("{v:.1}"));
        let st = &m["settings"];
        let online = st["online"].as_bool().unwrap_or(false);
        h += &format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            esc(&dir.display().to_string()),
            esc(st["run"].as_str().unwrap_or("")),
            esc(st["split"].as_str().unwrap_or("")),
            if online { "online" } else { "offline" },
            m["frames"].as_u64().map_or("-".into(), |v| v.to_string()),
            num("mof"),
            num("edit"),
            num("f1@10"),
            num("f1@25"),
            num("f1@50"),
            if online { num("delay_mean_frames") } else { "-".into() },
        );
        let mut pngs: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        pngs.sort();
        for png in pngs {
            let stem = png.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let name = format!("segments-{k}-{}.png", slug(&stem));
            put(&name, &std::fs::read(&png).with_context(|| format!("reading {}", png.display()))?)?;
            figures += &format!("<a href=\"{name}\"><img src=\"{name}\" alt=\"timeline of {}\"></a>\n", esc(&stem));
        }
    }
    h += "</table>\n<p>In percent, MS-TCN's definitions with the background left out of the segmental scores; each output's <code>metrics.json</code> has the rest. Timelines: truth above, prediction below.</p>\n";
    Ok(h + &figures)
}

fn run_name(r: &RunSummary) -> String {
    r.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| r.dir.display().to_string())
}

/// File-name form of a setup: `resnet50 stacked-s8 body3d+hands2d` -> `resnet50_stacked-s8_body3d-hands2d`.
pub fn slug(setup: &str) -> String {
    setup
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else if c == ' ' {
                '_'
            } else {
                '-'
            }
        })
        .collect()
}

/// Quartiles by linear interpolation between order statistics (NumPy's default `percentile`).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// Box statistics as matplotlib draws them: quartiles, whiskers at the farthest values within
/// 1.5 IQR of the box, the rest outliers.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub low: f64,
    pub high: f64,
    pub outliers: Vec<f64>,
}

pub fn box_stats(values: &[f64]) -> Option<BoxStats> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let (q1, median, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
    let iqr = q3 - q1;
    let (lim_lo, lim_hi) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
    let inside: Vec<f64> = v.iter().copied().filter(|x| *x >= lim_lo && *x <= lim_hi).collect();
    let outliers = v.iter().copied().filter(|x| *x < lim_lo || *x > lim_hi).collect();
    Some(BoxStats { q1, median, q3, low: inside[0], high: inside[inside.len() - 1], outliers })
}

struct BoxItem {
    label: String,
    model: String,
    values: Vec<f64>,
    diverged: usize,
}

fn boxplot_svg(runs: &[RunSummary]) -> Result<String> {
    // input -> (model fusion) -> runs
    let mut groups: BTreeMap<String, BTreeMap<(String, String), Vec<&RunSummary>>> = BTreeMap::new();
    for r in runs {
        groups.entry(r.input.to_string()).or_default().entry((r.model.to_string(), r.fusion.to_string())).or_default().push(r);
    }
    let mut items: Vec<(f64, BoxItem)> = Vec::new();
    let mut group_spans: Vec<(String, f64, f64)> = Vec::new();
    let mut x = 0.0;
    for (input, boxes) in &groups {
        let start = x;
        for ((model, fusion), rs) in boxes {
            let values = rs.iter().filter_map(|r| r.results.test.as_ref().map(|t| 100.0 * t.macc)).collect();
            let diverged = rs.iter().filter(|r| r.results.status == skelfuse_nn::run::dir::RunStatus::Diverged).count();
            items.push((x, BoxItem { label: format!("{model} {fusion}"), model: model.clone(), values, diverged }));
            x += 1.0;
        }
        group_spans.push((input.clone(), start, x - 1.0));
        x += 0.6;
    }
    let all: Vec<f64> = items.iter().flat_map(|(_, b)| b.values.iter().copied()).collect();
    let (lo, hi) = if all.is_empty() { (0.0, 100.0) } else { (all.iter().copied().fold(f64::MAX, f64::min), all.iter().copied().fold(f64::MIN, f64::max)) };
    let pad = ((hi - lo) * 0.15).max(2.0);
    let (y0, y1) = ((lo - pad).max(0.0), (hi + pad).min(100.0) + 4.0);
    let models: Vec<String> = {
        let mut m: Vec<String> = items.iter().map(|(_, b)| b.model.clone()).collect();
        m.sort();
        m.dedup();
        m
    };
    let longest = items.iter().map(|(_, b)| b.label.len()).max().unwrap_or(8) as u32;
    let width = (160 + 70 * items.len() as u32).clamp(520, 2400);
    let label_h = 20 + 7 * longest;
    let height = 420 + label_h;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(pe)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Test mAcc of every run, per setup (grouped by input)", (FONT, 18))
            .margin(12)
            .x_label_area_size(label_h)
            .y_label_area_size(56)
            .build_cartesian_2d(-0.7..(x - 0.6 - 0.3).max(0.3), y0..y1)
            .map_err(pe)?;
        chart.configure_mesh().disable_x_mesh().light_line_style(WHITE).x_labels(0).y_desc("test mAcc (%)").y_label_style((FONT, 13)).draw().map_err(pe)?;
        for (k, (input, a, b)) in group_spans.iter().enumerate() {
            if k > 0 {
                let sep = a - 0.8;
                chart.draw_series(std::iter::once(PathElement::new(vec![(sep, y0), (sep, y1)], BLACK.mix(0.3)))).map_err(pe)?;
            }
            let (px, py) = chart.backend_coord(&((a + b) / 2.0, y1));
            root.draw(&Text::new(input.clone(), (px, py + 4), TextStyle::from((FONT, 14).into_font()).pos(Pos::new(HPos::Center, VPos::Top)))).map_err(pe)?;
        }
        for (x, b) in &items {
            let color = PALETTE[models.iter().position(|m| *m == b.model).unwrap_or(0) % PALETTE.len()];
            if let Some(s) = box_stats(&b.values) {
                let w = 0.3;
                chart.draw_series(std::iter::once(Rectangle::new([(x - w, s.q1), (x + w, s.q3)], color.mix(0.25).filled()))).map_err(pe)?;
                chart.draw_series(std::iter::once(Rectangle::new([(x - w, s.q1), (x + w, s.q3)], color.stroke_width(2)))).map_err(pe)?;
                let lines = vec![
                    vec![(x - w, s.median), (x + w, s.median)],
                    vec![(*x, s.q3), (*x, s.high)],
                    vec![(*x, s.q1), (*x, s.low)],
                    vec![(x - w / 2.0, s.high), (x + w / 2.0, s.high)],
                    vec![(x - w / 2.0, s.low), (x + w / 2.0, s.low)],
                ];
                for (k, l) in lines.into_iter().enumerate() {
                    chart.draw_series(std::iter::once(PathElement::new(l, color.stroke_width(if k == 0 { 3 } else { 1 })))).map_err(pe)?;
                }
                chart.draw_series(s.outliers.iter().map(|v| Circle::new((*x, *v), 4, color.stroke_width(1)))).map_err(pe)?;
            }
            // Every run as a dot beside its box.
            chart
                .draw_series(b.values.iter().enumerate().map(|(k, v)| Circle::new((x + 0.38 + 0.04 * (k % 3) as f64, *v), 2, BLACK.mix(0.6).filled())))
                .map_err(pe)?;
            let (px, py) = chart.backend_coord(&(*x, y0));
            let style = TextStyle::from((FONT, 12).into_font().transform(FontTransform::Rotate270)).pos(Pos::new(HPos::Right, VPos::Center));
            root.draw(&Text::new(b.label.clone(), (px, py + 6), style)).map_err(pe)?;
            let note = if b.diverged > 0 { format!("n={} ({} div.)", b.values.len(), b.diverged) } else { format!("n={}", b.values.len()) };
            let (px, py) = chart.backend_coord(&(*x, y0));
            root.draw(&Text::new(note, (px, py - 4), TextStyle::from((FONT, 10).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom)))).map_err(pe)?;
        }
        root.present().map_err(pe)?;
    }
    Ok(svg)
}

fn curves_svg(setup: &str, runs: &[&RunSummary]) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1100, 430)).into_drawing_area();
        root.fill(&WHITE).map_err(pe)?;
        let root = root.titled(&format!("{setup}: learning curves"), (FONT, 17)).map_err(pe)?;
        let panels = root.split_evenly((1, 2));
        let epochs = runs.iter().flat_map(|r| r.history.iter().map(|h| h.epoch)).max().unwrap_or(1).max(1);
        // Losses above the divergence threshold would flatten every other curve.
        let losses: Vec<f64> = runs.iter().flat_map(|r| r.history.iter().map(|h| h.train_loss)).filter(|l| l.is_finite() && *l < 100.0).collect();
        let lmax = losses.iter().copied().fold(0.0, f64::max).max(1e-3) * 1.05;
        let series = |r: &RunSummary, f: &dyn Fn(&skelfuse_nn::run::dir::EpochRecord) -> f64, cap: f64| -> Vec<(i32, f64)> {
            r.history.iter().map(|h| (h.epoch as i32, f(h))).filter(|(_, v)| v.is_finite() && *v <= cap).collect()
        };
        draw_lines(&panels[0], "training loss", epochs, 0.0..lmax, runs, &|r| series(r, &|h| h.train_loss, lmax), SeriesLabelPosition::UpperRight)?;
        draw_lines(
            &panels[1],
            "validation mAcc (%)",
            epochs,
            0.0..100.0,
            runs,
            &|r| series(r, &|h| 100.0 * h.val_macc, 100.0),
            SeriesLabelPosition::LowerRight,
        )?;
        root.present().map_err(pe)?;
    }
    Ok(svg)
}

fn draw_lines(
    area: &DrawingArea<SVGBackend, Shift>,
    y_desc: &str,
    epochs: usize,
    y: std::ops::Range<f64>,
    runs: &[&RunSummary],
    points: &dyn Fn(&RunSummary) -> Vec<(i32, f64)>,
    legend: SeriesLabelPosition,
) -> Result<()> {
    let mut chart =
        ChartBuilder::on(area).margin(10).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(1i32..(epochs as i32).max(2), y).map_err(pe)?;
    chart.configure_mesh().x_desc("epoch").y_desc(y_desc).label_style((FONT, 12)).x_labels(epochs.clamp(2, 12)).draw().map_err(pe)?;
    for (k, r) in runs.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        let diverged = if r.results.status == skelfuse_nn::run::dir::RunStatus::Diverged { ", diverged" } else { "" };
        let pts = points(r);
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 2, c.filled()))).map_err(pe)?;
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(pe)?
            .label(format!("lr {} seed {}{diverged}", r.max_lr, r.seed))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(legend)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, 11))
        .draw()
        .map_err(pe)?;
    Ok(())
}

fn confusion_svg(title: &str, m: &[Vec<u64>], classes: &[String]) -> Result<String> {
    let n = m.len();
    let name = |i: usize| classes.get(i).cloned().unwrap_or_else(|| i.to_string());
    let longest = (0..n).map(|i| name(i).chars().count()).max().unwrap_or(4) as u32;
    let cell = if n <= 12 {
        44
    } else if n <= 30 {
        26
    } else {
        14
    };
    let label = 16 + 7 * longest.min(28);
    let side = cell * n as u32;
    let (w, h) = (side + label + 60, side + label + 70);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w.max(420), h)).into_drawing_area();
        root.fill(&WHITE).map_err(pe)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("{title} (test)"), (FONT, 14))
            .margin(10)
            .x_label_area_size(label)
            .y_label_area_size(label)
            .build_cartesian_2d(0f64..n as f64, n as f64..0f64)
            .map_err(pe)?;
        chart.configure_mesh().disable_mesh().x_labels(0).y_labels(0).x_desc("predicted").y_desc("true").draw().map_err(pe)?;
        for (i, row) in m.iter().enumerate() {
            let total: u64 = row.iter().sum();
            for (j, &count) in row.iter().enumerate() {
                let share = if total > 0 { count as f64 / total as f64 } else { 0.0 };
                let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * share).round() as u8;
                let color = RGBColor(mix(247, 8), mix(251, 48), mix(255, 107));
                chart.draw_series(std::iter::once(Rectangle::new([(j as f64, i as f64), (j as f64 + 1.0, i as f64 + 1.0)], color.filled()))).map_err(pe)?;
                if n <= 30 && count > 0 {
                    let text_color = if share > 0.5 { WHITE } else { BLACK };
                    let (px, py) = chart.backend_coord(&(j as f64 + 0.5, i as f64 + 0.5));
                    root.draw(&Text::new(
                        count.to_string(),
                        (px, py),
                        TextStyle::from((FONT, if n <= 12 { 13 } else { 10 }).into_font()).color(&text_color).pos(Pos::new(HPos::Center, VPos::Center)),
                    ))
                    .map_err(pe)?;
                }
            }
        }
        for i in 0..n {
            let label: String = name(i).chars().take(28).collect();
            let (px, py) = chart.backend_coord(&(0.0, i as f64 + 0.5));
            root.draw(&Text::new(label.clone(), (px - 4, py), TextStyle::from((FONT, 11).into_font()).pos(Pos::new(HPos::Right, VPos::Center)))).map_err(pe)?;
            let (px, py) = chart.backend_coord(&(i as f64 + 0.5, n as f64));
            let style = TextStyle::from((FONT, 11).into_font().transform(FontTransform::Rotate270)).pos(Pos::new(HPos::Right, VPos::Center));
            root.draw(&Text::new(label, (px, py + 4), style)).map_err(pe)?;
        }
        root.present().map_err(pe)?;
    }
    Ok(svg)
}

/// System fonts for PNG text, loaded once; the flag says whether any was found.
pub(crate) fn fonts() -> &'static (Arc<resvg::usvg::fontdb::Database>, bool) {
    static DB: OnceLock<(Arc<resvg::usvg::fontdb::Database>, bool)> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = resvg::usvg::fontdb::Database::new();
        db.load_system_fonts();
        let families: Vec<String> = db.faces().flat_map(|f| f.families.iter().map(|(n, _)| n.clone())).collect();
        let preferred = ["DejaVu Sans", "Liberation Sans", "Noto Sans", "FreeSans", "Arial", "Helvetica"];
        let pick = preferred.iter().find(|p| families.iter().any(|f| f == *p)).map(|s| s.to_string()).or_else(|| families.first().cloned());
        let found = pick.is_some();
        if let Some(f) = pick {
            db.set_sans_serif_family(f);
        } else {
            eprintln!("warning: no system font found, so PNG plots have no text (the SVGs do); install one, e.g. Debian's fonts-dejavu-core");
        }
        (Arc::new(db), found)
    })
}

/// Renders an SVG document to PNG bytes at its own size.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>> {
    let opt = resvg::usvg::Options { fontdb: fonts().0.clone(), ..Default::default() };
    let tree = resvg::usvg::Tree::from_str(svg, &opt).map_err(|e| anyhow!("parsing a generated SVG: {e}"))?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| anyhow!("empty plot"))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| anyhow!("encoding a PNG: {e}"))
}

pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A section of the index page: its title, its HTML, and an optional (PNG, SVG) figure pair.
type Section = (String, String, Option<(String, String)>);

fn index_html(runs: &[RunSummary], source: &str, rows: &[SetupRow], sections: &[Section]) -> String {
    let mut h = String::from(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>skelfuse report</title>\n<style>\
         body{font-family:sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse}\
         td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}td:first-child,th:first-child{text-align:left}\
         img{max-width:100%;border:1px solid #ddd;margin:4px 0}h2{margin-top:1.6em}</style></head>\n<body>\n",
    );
    h +=
        &format!("<h1>skelfuse report</h1>\n<p>{} runs from <code>{}</code>; test metrics of each run's best validation epoch.</p>\n", runs.len(), esc(source));
    h += &format!(
        "<h2>Best results per setup</h2>\n<table id=\"results\"><tr>{}</tr>\n",
        TABLE_HEADERS.iter().map(|c| format!("<th>{c}</th>")).collect::<String>()
    );
    for r in rows {
        h += &format!("<tr>{}</tr>\n", r.cells().iter().map(|c| format!("<td>{}</td>", esc(c))).collect::<String>());
    }
    h += "</table>\n<p>mAcc and top-1 in percent. <a href=\"table.md\">table.md</a>, <a href=\"table.json\">table.json</a>.</p>\n";
    h += "<h2>Box plots</h2>\n<a href=\"boxplot.svg\"><img src=\"boxplot.png\" alt=\"box plot of test mAcc per setup\"></a>\n";
    for (setup, curves, confusion) in sections {
        h += &format!("<h2>{}</h2>\n<a href=\"{curves}.svg\"><img src=\"{curves}.png\" alt=\"learning curves of {}\"></a>\n", esc(setup), esc(setup));
        if let Some((name, best)) = confusion {
            h += &format!("<p>Confusion matrix of the best run, <code>{}</code>:</p>\n<a href=\"{name}.svg\"><img src=\"{name}.png\" alt=\"confusion matrix of {}\"></a>\n", esc(best), esc(setup));
        }
    }
    // Marks the page once every image is in, for the headless-browser test and for people.
    h += "<script>\nwindow.addEventListener('load', () => {\n  const imgs = Array.from(document.images);\n  const ok = imgs.filter(i => i.complete && i.naturalWidth > 0).length;\n  document.body.setAttribute('data-images-loaded', String(ok));\n  document.body.setAttribute('data-images-broken', String(imgs.length - ok));\n});\n</script>\n</body></html>\n";
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartiles_match_numpy() {
        // numpy.percentile([1, 2, 3, 4, 10], [25, 50, 75]) = [2, 3, 4]
        let s = box_stats(&[10.0, 1.0, 3.0, 2.0, 4.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (2.0, 3.0, 4.0));
        // IQR 2: whiskers within [-1, 7], so 10 is an outlier.
        assert_eq!((s.low, s.high), (1.0, 4.0));
        assert_eq!(s.outliers, vec![10.0]);
        // numpy.percentile([1, 2, 3, 4], [25, 50, 75]) = [1.75, 2.5, 3.25]
        let s = box_stats(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (1.75, 2.5, 3.25));
        assert!(box_stats(&[f64::NAN]).is_none());
        assert_eq!(box_stats(&[5.0]).unwrap().median, 5.0);
    }

    #[test]
    fn slugs_are_file_names() {
        assert_eq!(slug("resnet50 stacked-s8 body3d+hands2d"), "resnet50_stacked-s8_body3d-hands2d");
    }

    #[test]
    fn svg_renders_to_png() {
        let svg =
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"20\" height=\"10\"><rect x=\"0\" y=\"0\" width=\"10\" height=\"10\" fill=\"#ff0000\"/></svg>";
        let png = svg_to_png(svg).unwrap();
        let img = image::load_from_memory(&png).unwrap().to_rgba8();
        assert_eq!(img.dimensions(), (20, 10));
        assert_eq!(img.get_pixel(2, 2).0, [255, 0, 0, 255]);
        assert_eq!(img.get_pixel(15, 2).0, [255, 255, 255, 255]);
    }
}
