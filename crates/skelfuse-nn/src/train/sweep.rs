//! Sweeps: a grid of models x fusion variants x max learning rates x seeds over one base
//! training config, each an ordinary run directory; and the summary of a directory of runs.
//!
//! Sweep config (TOML):
//! ```text
//! name = "synthetic-small"
//! base = "synthetic-small.toml"     # training config, relative to the sweep file
//! data = "out/demo/dataset"         # optional: overrides the base's data.dir
//! epochs = 3                        # optional: overrides optim.epochs
//! select = "body3d+hands2d"         # optional: overrides data.select (hand views are dropped
//!                                   # for fusions that take none)
//! models = ["resnet18", "stgcn++"] # image models and graph models
//! fusions = ["body", "stacked-s4", "graph-body", "graph-fused"]
//!                                   # body, naive, stacked-sN, multi2, multi3; graph-body,
//!                                   # graph-fused
//! frames = 64                       # optional: the graph encodings' frames (default: the
//!                                   # base's encoding.size)
//! sample = "uniform"                # optional: the graph encodings' encoding.sample and
//! normalize = "pre-normalize"       # encoding.normalize (image runs keep the defaults)
//! max_lrs = [0.001, 0.003]
//! seeds = [0, 1]
//! ```
//! An image model runs with each image fusion, a graph model with each graph encoding.
//! Run ids spell the recipe: `<model>_<fusion>_lr<max_lr>_s<seed>`.

use crate::error::{NnError, Result};
use crate::models::settings::Arch;
use crate::run::config::TrainConfig;
use crate::run::dir::{EpochRecord, Results, RunDir, RunStatus};
use serde::{Deserialize, Serialize};
use skelfuse_core::encode::Fusion;
use skelfuse_core::graph_input::{FrameSampling, GraphNorm};
use skelfuse_data::Selection;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepConfig {
    pub name: String,
    pub base: PathBuf,
    #[serde(default)]
    pub data: Option<PathBuf>,
    #[serde(default)]
    pub epochs: Option<usize>,
    #[serde(default)]
    pub select: Option<Selection>,
    pub models: Vec<Arch>,
    pub fusions: Vec<Fusion>,
    /// The graph encodings' frames (their `encoding.size`); default: the base's size.
    #[serde(default)]
    pub frames: Option<usize>,
    /// The graph encodings' frame sampling (`encoding.sample`); default: the base's.
    #[serde(default)]
    pub sample: Option<FrameSampling>,
    /// The graph encodings' normalization (`encoding.normalize`); default: the base's.
    #[serde(default)]
    pub normalize: Option<GraphNorm>,
    pub max_lrs: Vec<f64>,
    pub seeds: Vec<u64>,
}

/// One run of a sweep.
#[derive(Debug, Clone)]
pub struct SweepRun {
    pub id: String,
    pub config: TrainConfig,
}

impl SweepConfig {
    pub fn from_toml(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
        let mut cfg: Self = toml::from_str(&text).map_err(|e| NnError::File { path: path.to_path_buf(), msg: format!("invalid sweep config: {e}") })?;
        if cfg.base.is_relative() {
            cfg.base = path.parent().unwrap_or(Path::new(".")).join(&cfg.base);
        }
        Ok(cfg)
    }

    /// Every run of the grid, each config validated.
    pub fn expand(&self, data: Option<&Path>) -> Result<Vec<SweepRun>> {
        let base = TrainConfig::from_toml(&self.base)?;
        if self.models.is_empty() || self.fusions.is_empty() || self.max_lrs.is_empty() || self.seeds.is_empty() {
            return Err(NnError::Config("a sweep needs at least one model, fusion, max_lr and seed".into()));
        }
        let mut runs = Vec::new();
        for &model in &self.models {
            // A graph model pairs with the graph encodings, an image model with the images.
            let fusions: Vec<Fusion> = self.fusions.iter().copied().filter(|f| f.is_graph() == model.graph().is_some()).collect();
            if fusions.is_empty() {
                let wanted = if model.graph().is_some() { "graph-body or graph-fused" } else { "an image fusion" };
                return Err(NnError::Config(format!("model {model} has none of its fusions in the sweep ({wanted})")));
            }
            for f in fusions {
                for &lr in &self.max_lrs {
                    for &seed in &self.seeds {
                        let mut c = base.clone();
                        c.model.arch = model;
                        c.encoding.fusion = f;
                        if f.is_graph() {
                            c.encoding.size = self.frames.unwrap_or(c.encoding.size);
                            c.encoding.sample = self.sample.unwrap_or(c.encoding.sample);
                            c.encoding.normalize = self.normalize.unwrap_or(c.encoding.normalize);
                        } else {
                            // MMAction2's preprocessing is the graph encodings' alone.
                            c.encoding.sample = FrameSampling::default();
                            c.encoding.normalize = GraphNorm::default();
                        }
                        if self.select.is_some() {
                            c.data.select = self.select;
                        }
                        if !f.uses_hands() {
                            c.data.select = c.data.select.map(Selection::body_only);
                        }
                        c.optim.schedule.max_lr = lr;
                        c.seed = seed;
                        if let Some(e) = self.epochs {
                            c.optim.epochs = e;
                        }
                        if let Some(d) = data.map(Path::to_path_buf).or_else(|| self.data.clone()) {
                            c.data.dir = d;
                        }
                        let id = format!("{model}_{f}_lr{lr}_s{seed}");
                        c.name = format!("{}_{id}", self.name);
                        c.validate().map_err(|e| NnError::Config(format!("run {id}: {e}")))?;
                        runs.push(SweepRun { id, config: c });
                    }
                }
            }
        }
        Ok(runs)
    }
}

/// A finished run as the report sees it.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub dir: PathBuf,
    /// `<model> <fusion> <input>`.
    pub setup: String,
    pub model: Arch,
    pub fusion: Fusion,
    /// The views the run encoded, e.g. `body3d+hands2d`.
    pub input: Selection,
    pub max_lr: f64,
    pub seed: u64,
    pub results: Results,
    /// `metrics.jsonl`: one record per finished epoch.
    pub history: Vec<EpochRecord>,
}

/// Reads every `*/results.json` (with its `config.toml`, `normalization.json` and
/// `metrics.jsonl`) directly under `runs`.
pub fn collect(runs: &Path) -> Result<Vec<RunSummary>> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(runs).map_err(|e| NnError::Io { path: runs.to_path_buf(), source: e })?;
    let mut dirs: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.join("results.json").exists()).collect();
    dirs.sort();
    for dir in dirs {
        let rd = RunDir::new(&dir);
        let cfg = rd.read_config()?;
        let results = rd.read_results()?.expect("listed for its results.json");
        let enc = rd.read_encoder()?;
        let input = enc.selection;
        let history = rd.read_history()?;
        let (model, fusion) = (cfg.model.arch, cfg.encoding.fusion);
        // A graph run's MMAction2 preprocessing is part of its setup (where not the default).
        let mut setup = format!("{model} {fusion} {input}");
        for (default, name) in [(enc.encode.sample.is_default(), enc.encode.sample.name()), (enc.encode.normalize.is_default(), enc.encode.normalize.name())] {
            if !default {
                setup = format!("{setup} {name}");
            }
        }
        out.push(RunSummary { setup, dir, model, fusion, input, max_lr: cfg.optim.schedule.max_lr, seed: cfg.seed, results, history });
    }
    Ok(out)
}

/// The run of `runs` with the best test mAcc (ties: best top-1); `None` when none has test
/// metrics.
pub fn best_run<'a>(runs: &[&'a RunSummary]) -> Option<&'a RunSummary> {
    runs.iter().copied().filter(|r| r.results.test.is_some()).max_by(|a, b| {
        let (ta, tb) = (a.results.test.as_ref().unwrap(), b.results.test.as_ref().unwrap());
        ta.macc.total_cmp(&tb.macc).then(ta.top1.total_cmp(&tb.top1))
    })
}

/// Runs grouped by setup, in setup order.
pub fn by_setup(runs: &[RunSummary]) -> BTreeMap<&str, Vec<&RunSummary>> {
    let mut groups: BTreeMap<&str, Vec<&RunSummary>> = BTreeMap::new();
    for r in runs {
        groups.entry(&r.setup).or_default().push(r);
    }
    groups
}

/// One row of the Table-1-style summary.
#[derive(Debug, Clone, Serialize)]
pub struct SetupRow {
    pub setup: String,
    /// Test mAcc and top-1 of the run with the best test mAcc (ties: best top-1).
    pub best_macc: Option<f64>,
    pub best_top1: Option<f64>,
    pub median_macc: Option<f64>,
    pub min_macc: Option<f64>,
    pub max_macc: Option<f64>,
    pub runs: usize,
    pub diverged: usize,
}

pub fn table(runs: &[RunSummary]) -> Vec<SetupRow> {
    by_setup(runs)
        .into_iter()
        .map(|(setup, rs)| {
            let mut m: Vec<f64> = rs.iter().filter_map(|r| r.results.test.as_ref().map(|t| t.macc)).collect();
            m.sort_by(f64::total_cmp);
            let best = best_run(&rs).and_then(|r| r.results.test.as_ref()).map(|t| (t.macc, t.top1));
            let median = (!m.is_empty()).then(|| if m.len() % 2 == 1 { m[m.len() / 2] } else { (m[m.len() / 2 - 1] + m[m.len() / 2]) / 2.0 });
            SetupRow {
                setup: setup.to_string(),
                best_macc: best.map(|b| b.0),
                best_top1: best.map(|b| b.1),
                median_macc: median,
                min_macc: m.first().copied(),
                max_macc: m.last().copied(),
                runs: rs.len(),
                diverged: rs.iter().filter(|r| r.results.status == RunStatus::Diverged).count(),
            }
        })
        .collect()
}

/// The table's column headers.
pub const TABLE_HEADERS: [&str; 7] = ["setup", "best mAcc (top-1)", "median mAcc", "min", "max", "runs", "diverged"];

impl SetupRow {
    /// The row's cells under [`TABLE_HEADERS`], mAcc in percent with top-1 in parentheses.
    pub fn cells(&self) -> [String; 7] {
        let pct = |v: Option<f64>| v.map(|x| format!("{:.1}", 100.0 * x)).unwrap_or_else(|| "-".into());
        [
            self.setup.clone(),
            format!("{} ({})", pct(self.best_macc), pct(self.best_top1)),
            pct(self.median_macc),
            pct(self.min_macc),
            pct(self.max_macc),
            self.runs.to_string(),
            self.diverged.to_string(),
        ]
    }
}

/// The table as Markdown, mAcc in percent with top-1 in parentheses, as the paper's Table 1.
pub fn table_markdown(rows: &[SetupRow]) -> String {
    let mut s = format!("| {} |\n|{}\n", TABLE_HEADERS.join(" | "), "---|".repeat(TABLE_HEADERS.len()));
    for r in rows {
        s += &format!("| {} |\n", r.cells().join(" | "));
    }
    s
}
