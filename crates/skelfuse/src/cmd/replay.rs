//! `skelfuse replay`: a stored clip as a JSON-lines frame stream (what `stream` reads).

use crate::cli::selection;
use anyhow::Result;
use clap::Args;
use skelfuse_data::Selection;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Clip id or #N.
    #[arg(long)]
    pub clip: String,
    /// Frames per second to pace the output at (0: as fast as possible; default: the dataset's).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Views to write (default: the views of --run, else the dataset's first selection).
    #[arg(long, value_parser = selection())]
    pub select: Option<Selection>,
    /// Take the views from this run's selection.
    #[arg(long)]
    pub run: Option<PathBuf>,
}

pub fn run(a: ReplayArgs) -> Result<()> {
    let ds = super::open(&a.data)?;
    let i = ds.find_clip(&a.clip)?;
    let sel = match (a.select, &a.run) {
        (Some(s), _) => s,
        (None, Some(run)) => skelfuse_nn::run_dir::RunDir::new(run).read_encoder()?.selection,
        (None, None) => *ds.selections().first().ok_or_else(|| anyhow::anyhow!("the dataset has no views"))?,
    };
    let keys: Vec<skelfuse_data::ViewKey> = ds.manifest.views.keys().filter(|k| sel.reads(k)).copied().collect();
    let data = ds.clip_data(i)?;
    let views: Vec<_> = keys.iter().map(|k| (*k, &data.views[k])).collect();
    let fps = a.fps.unwrap_or(ds.manifest.fps as f64);
    let frames = ds.manifest.clips[i].frames;
    let t0 = Instant::now();
    let mut out = std::io::stdout().lock();
    for t in 0..frames {
        let ts = t as f64 / if fps > 0.0 { fps } else { ds.manifest.fps.max(1.0) as f64 };
        if fps > 0.0 {
            let due = std::time::Duration::from_secs_f64(t as f64 / fps);
            if let Some(wait) = due.checked_sub(t0.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        if writeln!(out, "{}", skelfuse_nn::stream::frame_line(&views, t, ts)).is_err() {
            break; // the reader went away
        }
        out.flush().ok();
    }
    Ok(())
}
