//! `skelfuse report`: the Table-1-style table, plots and index.html of one or more run folders.

use anyhow::{bail, Result};
use clap::Args;
use skelfuse_nn::train::sweep::{collect, table, table_markdown};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Directory holding run directories (a sweep's OUT/runs); repeat it to report several
    /// sweeps together (e.g. a body-only sweep beside a fusion sweep of the same data).
    #[arg(long, required = true)]
    pub runs: Vec<PathBuf>,
    /// Output directory: table.md, table.json, box plots, learning curves, confusion heatmaps
    /// (PNG and SVG) and index.html that shows them.
    #[arg(long)]
    pub out: PathBuf,
    /// A `skelfuse segment` output folder to show beside the runs: its metrics in a table and its
    /// timelines (repeatable).
    #[arg(long, value_name = "DIR")]
    pub segments: Vec<PathBuf>,
}

pub fn run(a: ReportArgs) -> Result<()> {
    let mut runs = Vec::new();
    for dir in &a.runs {
        let found = collect(dir)?;
        if found.is_empty() {
            bail!("{}: no run directory with a results.json", dir.display());
        }
        runs.extend(found);
    }
    let names: Vec<String> = a.runs.iter().map(|d| d.display().to_string()).collect();
    let files = crate::report::write_report(&runs, &names.join(", "), &a.out, &a.segments)?;
    print!("{}", table_markdown(&table(&runs)));
    if !files.font {
        eprintln!("note: the PNGs were drawn without text (no system font); the SVGs have it");
    }
    println!("wrote {} files into {} (open {})", files.files.len(), a.out.display(), a.out.join("index.html").display());
    Ok(())
}
