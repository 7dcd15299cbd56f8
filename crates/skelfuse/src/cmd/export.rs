//! `skelfuse export`: a dataset in another toolkit's format (PYSKL / MMAction2 pickle).

use crate::cli::named;
use anyhow::Result;
use clap::Args;
use clap::ValueEnum;
use skelfuse_data::Selection;
use std::path::PathBuf;

/// Formats `export` writes.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ExportFormatArg {
    /// PYSKL / MMAction2 annotation pickle (keypoint 1 x T x V x C float32, keypoint_score).
    Pyskl,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Output format.
    #[arg(long, value_enum, default_value_t = ExportFormatArg::Pyskl)]
    pub format: ExportFormatArg,
    /// Dataset directory.
    #[arg(long)]
    pub data: PathBuf,
    /// Output file (the class names go to OUT.classes.txt beside it).
    #[arg(long)]
    pub out: PathBuf,
    /// Which body view to write (default: 3D where stored).
    #[arg(long, value_parser = named::<Selection>(&["body3d", "body2d"]))]
    pub select: Option<Selection>,
}

pub fn run(a: ExportArgs) -> Result<()> {
    let ds = super::open(&a.data)?;
    let sel = ds.resolve_selection(a.select, false)?;
    let ExportFormatArg::Pyskl = a.format;
    let n = skelfuse_data::import::pyskl::export(&ds, sel, &a.out)?;
    let mut classes = a.out.as_os_str().to_owned();
    classes.push(".classes.txt");
    let classes = PathBuf::from(classes);
    super::write_atomic(&classes, (ds.manifest.classes.join("\n") + "\n").as_bytes())?;
    println!("wrote {n} clips ({sel}) to {} and the class names to {}", a.out.display(), classes.display());
    Ok(())
}
