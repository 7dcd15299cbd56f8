//! `skelfuse replay`: a stored clip or continuous recording as a JSON-lines frame stream (what
//! `stream` reads).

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
    #[arg(long, required_unless_present = "recording", conflicts_with = "recording")]
    pub clip: Option<String>,
    /// A continuous recording instead (id or #N), whole, as a camera would give it.
    #[arg(long)]
    pub recording: Option<String>,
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
    let sel = match (a.select, &a.run) {
        (Some(s), _) => s,
        (None, Some(run)) => skelfuse_nn::run::dir::RunDir::new(run).read_encoder()?.selection,
        (None, None) => *ds.selections().first().ok_or_else(|| anyhow::anyhow!("the dataset has no views"))?,
    };
    let keys: Vec<skelfuse_data::ViewKey> = ds.manifest.views.keys().filter(|k| sel.reads(k)).copied().collect();
    let (data, frames) = match (&a.clip, &a.recording) {
        (Some(clip), _) => {
            let i = ds.find_clip(clip)?;
            (ds.clip_data(i)?, ds.manifest.clips[i].frames)
        }
        (None, Some(rec)) => {
            let r = find_recording(&ds, &a.data, rec)?;
            (ds.recording_data(r)?, ds.manifest.recordings[r].frames)
        }
        (None, None) => unreachable!("clap requires one"),
    };
    let views: Vec<_> = keys.iter().map(|k| (*k, &data.views[k])).collect();
    let fps = a.fps.unwrap_or(ds.manifest.fps as f64);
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
        if writeln!(out, "{}", skelfuse_nn::infer::stream::frame_line(&views, t, ts)).is_err() {
            break; // the reader went away
        }
        out.flush().ok();
    }
    Ok(())
}

/// The recording `spec` names: its id or `#N` (0-based).
fn find_recording(ds: &skelfuse_data::Dataset, dir: &std::path::Path, spec: &str) -> Result<usize> {
    ds.require_recordings(dir, "replay of a recording")?;
    let n = ds.manifest.recordings.len();
    let found = match spec.strip_prefix('#') {
        Some(k) => k.parse::<usize>().ok().filter(|&k| k < n),
        None => ds.manifest.recordings.iter().position(|r| r.id == spec),
    };
    found.ok_or_else(|| {
        let some: Vec<&str> = ds.manifest.recordings.iter().take(5).map(|r| r.id.as_str()).collect();
        anyhow::anyhow!("{}: no recording {spec:?} (its {n} recordings are #0 to #{}, ids like {})", dir.display(), n - 1, some.join(", "))
    })
}
