//! `skelfuse export`: a dataset in another toolkit's format (PYSKL / MMAction2 pickle).

use crate::cli::{ExportArgs, ExportFormatArg};
use anyhow::Result;
use std::path::PathBuf;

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
